"""``cachecons sim-calibrate``: calibrate the simulated camera exactly as a real one.

It lays out the paper's 4x7 puck grid in front of a simulated robot (the
gripper centred on the middle puck of the nearest row, which is green, as in
the real grid pictures), renders the robot's fisheye view, finds the pucks
with visionmap's segmentation and blobs, and writes what a person would after
clicking: a clicked-point CSV in the original format (``clicks_160x120.csv``,
ground in cm).  It also finds the gripper masks from the renderer's
segmentation (the pixels that see the robot itself, and those that see a puck
in the pocket), fits the ``model`` calibration and saves everything, with the grid's
layout (``grid_layout.yaml``, for ``calibrate --find-grid --grid``), in the
output directory (``-o``; by default ``calib_data/sim`` under the working
directory), once the fit has passed ``visionmap.calibration.assess``.  Both
simulated cameras use the copy of these files shipped in the package's
``calib_data/sim/``, which this tool made.
"""

from __future__ import annotations

import argparse
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from visionmap import calibration as C
from visionmap import synthetic as S
from visionmap.gridfind import GridLayout
from visionmap.palette import builtin_palette_path, load_palette
from visionmap.perceive import segment

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SimCalibrationReport:
    """What ``run_sim_calibrate`` made and measured."""

    calibration: C.Calibration
    paths: dict[str, Path]
    loo_m: np.ndarray
    lut_error_m: np.ndarray  # against the simulator's true camera, per valid pixel
    found: int


def _grid_world(gripper_x_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Grid puck positions (robot frame, far to near, left to right) and colours."""
    xs = [gripper_x_m + k * 0.1016 for k in (3, 2, 1, 0)]
    ys = S.GRID_Y_M
    xy = np.array([(x, y) for x in xs for y in ys])
    # Alternate colours; the near middle puck (in the gripper) is green (colour 1).
    col = np.array([(i // 7 + i % 7 + 1) % 2 for i in range(28)])
    return xy, col


def run_sim_calibrate(
    out_dir: str | Path, *, face_px: int = 128, max_range_m: float = 1.0, click_scale: int = 4
) -> SimCalibrationReport:
    """Make the simulator's calibration files in ``out_dir``; see the module docstring.

    The pucks are found in a view rendered at ``click_scale`` times the camera's
    resolution, as a careful person would click on a zoomed picture, so that
    the clicks are sub-pixel exact at 160x120.
    """
    from platforms.pybullet_sim.robot import GRIPPER_CENTRE_XY_M
    from platforms.pybullet_sim.sim import IMAGE_SIZE

    _check_options(face_px=face_px, click_scale=click_scale, max_range_m=max_range_m)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    xy, col = _grid_world(GRIPPER_CENTRE_XY_M[0])
    pal = load_palette(builtin_palette_path("sim")).with_colours(2)
    image, big, body, hole = _render_grid(xy, col, face_px=face_px, click_scale=click_scale)
    uv = _click_pucks(big, pal, xy, col, click_scale=click_scale)
    found = np.isfinite(uv[:, 0])
    if found.sum() < 20:
        raise ValueError(
            f"sim-calibrate found only {int(found.sum())} of 28 grid pucks in the rendered view "
            f"(face_px {face_px}, click_scale {click_scale}); a larger --face-px shows more"
        )
    paths = _output_paths(out, IMAGE_SIZE)
    clicks_text = _clicks_text(uv[found], xy[found])
    # The fit reads the clicks as written (3 decimals), exactly as `cachecons calibrate`
    # would read the file.
    uv2, xy2 = C.load_clicks_text(clicks_text, source=str(paths["clicks"]), image_size=IMAGE_SIZE)
    cal = C.fit(
        uv2,
        xy2,
        IMAGE_SIZE,
        "model",
        gripper_body=body,
        gripper_hole=hole,
        max_range_m=max_range_m,
        source=f"cachecons sim-calibrate ({paths['clicks'].name})",
    )
    quality = C.assess(cal)
    if quality.problems:
        raise ValueError(
            "sim-calibrate: the fit cannot be a real camera: " + "; ".join(quality.problems)
        )
    _write_outputs(paths, image=image, body=body, hole=hole, clicks_text=clicks_text, xy=xy)
    cal.save(paths["calibration"])
    loo = C.leave_one_out(uv2, xy2, IMAGE_SIZE, "model")
    return SimCalibrationReport(cal, paths, loo, _error_against_truth(cal), int(found.sum()))


def _check_options(*, face_px: int, click_scale: int, max_range_m: float) -> None:
    """Raise ``ValueError`` naming the first option out of its range (``max_range_m``'s is
    ``cachecons calibrate``'s)."""
    from tools.calibration.calibrate import check_max_range

    lo, hi = FACE_PX_RANGE
    if not (isinstance(face_px, int) and lo <= face_px <= hi):
        raise ValueError(f"face_px must be an integer in {lo}..{hi}, got {face_px!r}")
    lo, hi = CLICK_SCALE_RANGE
    if not (isinstance(click_scale, int) and lo <= click_scale <= hi):
        raise ValueError(f"click_scale must be an integer in {lo}..{hi}, got {click_scale!r}")
    check_max_range(max_range_m)


def _render_grid(
    xy: np.ndarray, col: np.ndarray, *, face_px: int, click_scale: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The grid laid out before a simulated robot, seen: ``(image, big, body, hole)``.

    ``image`` is the camera's view, ``big`` the floor and pucks rendered
    ``click_scale`` times larger (to find the pucks in), ``body`` and ``hole``
    the gripper masks (bool, the camera's size).
    """
    from platforms.pybullet_sim.cameras import FACE_PX_RANGE as RENDERED_FACE_PX_RANGE
    from platforms.pybullet_sim.cameras import RenderedCamera
    from platforms.pybullet_sim.physics import PhysicsWorld
    from platforms.pybullet_sim.sim import IMAGE_SIZE, SIM_CAMERA

    with PhysicsWorld(n_robots=1, n_pucks=29, n_colours=2, seed=0) as world:
        world.set_robot_poses(np.array([[0.0, 0.0, 0.0]]))
        order = _lay_out_grid(world, xy, col)
        cam = RenderedCamera(world.client_id, SIM_CAMERA, face_px=face_px, floor_only=False)
        image = cam.render((0.0, 0.0, 0.0))
        seg = cam.segmentation((0.0, 0.0, 0.0))
        big_size = (IMAGE_SIZE[0] * click_scale, IMAGE_SIZE[1] * click_scale)
        big_cam = RenderedCamera(
            world.client_id,
            SIM_CAMERA.scaled(big_size),
            face_px=min(RENDERED_FACE_PX_RANGE[1], face_px * click_scale),
            floor_only=True,
        )
        big = big_cam.render((0.0, 0.0, 0.0))
        body, hole = _gripper_masks(world, cam, seg, order, xy)
    return image, big, body, hole


def _lay_out_grid(world: Any, xy: np.ndarray, col: np.ndarray) -> np.ndarray:
    """Give every grid slot a puck of its colour (the spare puck far behind); the pucks' order."""
    colours = world.puck_colours
    order = np.empty(28, int)
    free = {k: list(np.flatnonzero(colours == k)) for k in (0, 1)}
    for i in range(28):
        order[i] = free[int(col[i])].pop(0)
    spare = [k for v in free.values() for k in v]
    world.set_puck_positions_m(xy, indices=order)
    world.set_puck_positions_m(np.array([[-0.6, 0.6]] * len(spare)), indices=spare)
    world.sync_visuals()
    return order


def _gripper_masks(
    world: Any, cam: Any, seg: np.ndarray, order: np.ndarray, xy: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``(body, hole)``: the pixels that see the robot itself, and a puck in its pocket."""
    from platforms.pybullet_sim.robot import GRIPPER_CENTRE_XY_M

    ids = world.body_ids()
    body = np.isin(seg, [ids.robots[0], *ids.robot_parts[0]])
    # Grown by a pixel: edge pixels mix the robot's colours with the floor's and
    # would read as a wall, a robot or a puck sliver right beside the robot.
    # (Perception also ignores robot pixels on the body's edge; see
    # visionmap.perceive._own_edge.)
    body = cv2.dilate(body.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    # Hole: pixels that see a puck in the pocket, at the centre and pushed back.
    hole = np.zeros_like(body)
    grip_puck = order[27 - 3]  # nearest row, middle column
    for dx in (0.0, -0.004, 0.004):
        for dy in (-0.004, 0.0, 0.004):
            world.set_puck_positions_m(
                np.array([[GRIPPER_CENTRE_XY_M[0] + dx, dy]]), indices=[grip_puck]
            )
            world.sync_visuals([grip_puck])
            seg_h = cam.segmentation((0.0, 0.0, 0.0))
            ids = world.body_ids()
            hole |= (seg_h == ids.pucks[grip_puck]) | (seg_h == ids.dots[grip_puck])
    hole &= ~body
    world.set_puck_positions_m(xy[24:25], indices=[grip_puck])
    return body, hole


def _click_pucks(
    big: np.ndarray, pal: Any, xy: np.ndarray, col: np.ndarray, *, click_scale: int
) -> np.ndarray:
    """The pucks as a person would click them: blob centroids of the discs in ``big``.

    Returns ``(28, 2)`` pixels of the camera's own size, NaN for a puck not found.
    """
    from platforms.pybullet_sim.sim import SIM_CAMERA

    lab = segment(big, pal)
    expect = SIM_CAMERA.project(np.c_[xy, np.full(28, S.PUCK_HEIGHT_M)])
    uv = np.full((28, 2), np.nan)
    for k in (0, 1):
        n, _, stats, cents = cv2.connectedComponentsWithStats(
            (lab == 3 + k).astype(np.uint8), connectivity=8
        )
        best_area = np.zeros(28)
        for b in range(1, n):
            area = stats[b, cv2.CC_STAT_AREA]
            if area < 2 * click_scale:
                continue
            c = (cents[b] + 0.5) / click_scale - 0.5  # in 160x120 pixels
            d = np.hypot(*(expect - c).T)
            d[col != k] = np.inf
            i = int(np.argmin(d))
            if d[i] < 6.0 and area > best_area[i]:
                uv[i] = c
                best_area[i] = area
    return uv


def _output_paths(out: Path, image_size: tuple[int, int]) -> dict[str, Path]:
    tag = f"{image_size[0]}x{image_size[1]}"
    return {
        "image": out / f"grid_{tag}.png",
        "clicks": out / f"clicks_{tag}.csv",
        "gripper_body": out / f"gripper_body_{tag}.png",
        "gripper_hole": out / f"gripper_hole_{tag}.png",
        "calibration": out / f"calibration_{tag}.npz",
        "grid_layout": out / "grid_layout.yaml",
    }


def _clicks_text(uv: np.ndarray, xy: np.ndarray) -> str:
    """The clicked-point CSV in the original format (pixels; ground in cm)."""
    lines = ["xi,yi,Xr,Yr"] + [
        f"{u:.3f},{v:.3f},{x * 100:.4f},{y * 100:.4f}"
        for (u, v), (x, y) in zip(uv, xy, strict=True)
    ]
    return "\n".join(lines) + "\n"


def _write_outputs(
    paths: dict[str, Path],
    *,
    image: np.ndarray,
    body: np.ndarray,
    hole: np.ndarray,
    clicks_text: str,
    xy: np.ndarray,
) -> None:
    """Write the grid image, the gripper masks, the clicks and the grid's layout."""
    for key, arr in (
        ("image", image),
        ("gripper_body", body.astype(np.uint8) * 255),
        ("gripper_hole", hole.astype(np.uint8) * 255),
    ):
        C.write_file_atomic(paths[key], _png(arr, paths[key]))
    C.write_file_atomic(paths["clicks"], clicks_text.encode())
    layout = GridLayout(tuple(float(x) for x in xy[::7, 0]), tuple(float(y) for y in xy[:7, 1]))
    C.write_file_atomic(
        paths["grid_layout"],
        layout.to_yaml(
            description="the grid sim-calibrate lays out: the paper's, with the nearest row "
            "on the simulated gripper's centre"
        ).encode(),
    )


def _error_against_truth(cal: C.Calibration) -> np.ndarray:
    """Ground error (m) of ``cal`` per valid pixel within 40 cm, against the true camera.

    The truth is the puck-top plane seen through the simulator's own camera.
    """
    from platforms.pybullet_sim.sim import IMAGE_SIZE, SIM_CAMERA

    w, h = IMAGE_SIZE
    uu, vv = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    truth = SIM_CAMERA.floor_points(np.c_[uu.ravel(), vv.ravel()], plane_z_m=S.PUCK_HEIGHT_M)
    ours = cal.lut.reshape(-1, 2).astype(float)
    both = np.isfinite(truth[:, 0]) & np.isfinite(ours[:, 0])
    with np.errstate(invalid="ignore"):
        near = np.hypot(ours[:, 0], ours[:, 1]) < 0.4
    return np.linalg.norm(ours[both & near] - truth[both & near], axis=1)


def _png(arr: np.ndarray, path: Path) -> bytes:
    ok, data = cv2.imencode(".png", arr)
    if not ok:
        raise ValueError(f"{path}: could not encode the image")
    return bytes(data.tobytes())


DEFAULT_OUT = Path("calib_data") / "sim"
"""Where ``sim-calibrate`` writes without ``-o``: relative to the working directory."""
FACE_PX_RANGE = (32, 512)
"""The range of ``--face-px``: at least 32 pixels a cube face, and at most the renderer's
largest (``platforms.pybullet_sim.cameras.FACE_PX_RANGE``, which this module cannot import
before the command runs: it imports pybullet; a test holds the two equal)."""
CLICK_SCALE_RANGE = (1, 8)
"""The range of ``--click-scale``."""


def add_parser(sub: argparse._SubParsersAction) -> None:
    from tools.calibration.calibrate import bounded

    p = sub.add_parser(
        "sim-calibrate",
        help="calibrate the simulated camera from a rendered view of the puck grid",
        description="Render the 4x7 puck grid in front of a simulated robot, find the pucks, "
        "and write the grid image, the clicked points, the gripper masks and the fitted "
        "calibration into DIR.  The simulator reads the copy shipped in the package's "
        "calib_data/sim; a trial uses another where its config names it "
        "(platform: {params: {calibration: PATH}}).",
    )
    p.add_argument(
        "-o",
        "--out",
        default=DEFAULT_OUT,
        type=Path,
        metavar="DIR",
        help="output directory, relative to the working directory (default: %(default)s)",
    )
    p.add_argument(
        "--face-px",
        type=bounded(int, *FACE_PX_RANGE),
        default=128,
        metavar="N",
        help=f"cube-face resolution of the render, {FACE_PX_RANGE[0]}..{FACE_PX_RANGE[1]} "
        "(default %(default)s)",
    )
    p.add_argument(
        "--click-scale",
        type=bounded(int, *CLICK_SCALE_RANGE),
        default=4,
        metavar="K",
        help=f"find the pucks in a view K times larger, {CLICK_SCALE_RANGE[0]}.."
        f"{CLICK_SCALE_RANGE[1]} (default %(default)s)",
    )
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    out = args.out
    rep = run_sim_calibrate(out, face_px=args.face_px, click_scale=args.click_scale)
    e = rep.loo_m * 100
    print(f"found {rep.found} of 28 grid pucks in the rendered view")
    print(f"leave-one-out ground error: median {np.median(e):.2f} cm, max {np.max(e):.2f} cm")
    le = rep.lut_error_m * 100
    print(
        f"calibration against the true camera within 40 cm: median {np.median(le):.2f} cm, "
        f"95% {np.percentile(le, 95):.2f} cm, max {np.max(le):.2f} cm"
    )
    for k, v in rep.paths.items():
        print(f"{k}: {v}")
    return 0
