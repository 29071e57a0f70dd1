"""``cachecons synth-grid``: a synthetic calibration-grid view with its clicked points.

It renders the paper's 4x7 puck grid through the reference SRV-1-like fisheye
camera (``visionmap.synthetic``), with a green puck in a blue gripper, and
writes what a user would have after clicking: the image, the clicked-point
CSV in the original format, and the gripper masks.  The files committed in
``calib_data/synthetic/`` were made by this tool.

With ``--sensor``, it also writes the simulator's render of the same grid
scene (``sim-calibrate``'s, the robot's own camera) through a camera sensor
model (``platforms.pybullet_sim.sensor``), to hold against a real robot's grid
image: ``grid_<model>_WxH.png``, its noise drawn from ``--seed``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from platforms.pybullet_sim.sensor import SensorModel, load_sensor
from tools.calibration.calibrate import image_size_arg
from visionmap import calibration as C
from visionmap import synthetic as S

GRIPPER_CENTRE_M = (0.0508, 0.0)
HOLE_RADIUS_M = 0.033
BODY_RADIUS_M = 0.052
RED_BGR = (60, 60, 230)
GREEN_BGR = (70, 200, 70)
BLUE_BGR = (160, 60, 20)


def _ring_masks(cam: S.FisheyeCamera) -> tuple[np.ndarray, np.ndarray]:
    w, h = cam.image_size
    u, v = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    g = cam.floor_points(np.c_[u.ravel(), v.ravel()], plane_z_m=S.PUCK_HEIGHT_M)
    d = np.hypot(g[:, 0] - GRIPPER_CENTRE_M[0], g[:, 1] - GRIPPER_CENTRE_M[1]).reshape(h, w)
    d = np.where(np.isfinite(d), d, np.inf)
    hole = d <= HOLE_RADIUS_M
    near_body = (d > HOLE_RADIUS_M) & (d <= BODY_RADIUS_M)
    # The gripper hides everything below it in the image, down to the bottom row.
    below = np.maximum.accumulate(near_body | hole, axis=0)
    body = (near_body | (below & ~hole)) & ~hole
    return body, hole


MAX_PIXELS = 1280 * 960
"""The largest view ``synth-grid`` renders: its ray tracer takes about 1 kB of memory
and 15 us per pixel (330 MB and 7 s at 640x480)."""


def check_synth_size(image_size: tuple[int, int]) -> tuple[int, int]:
    """``image_size`` if the ray tracer can render it; a ValueError naming it otherwise."""
    w, h = C.check_image_size(image_size)
    if w * h > MAX_PIXELS:
        raise ValueError(
            f"image_size {w}x{h} is too large for synth-grid: at most {MAX_PIXELS} pixels "
            "(1280x960)"
        )
    return w, h


def make_synthetic_grid(image_size: tuple[int, int], out_dir: str | Path) -> dict[str, Path]:
    """Render the synthetic grid view and write image, clicks and masks; return the paths.

    Each file is written through a temporary renamed into place.
    """
    w, h = check_synth_size(image_size)
    cam = S.reference_camera((w, h))
    grid = S.calibration_grid_m()
    # Colours alternate along rows and columns; the near middle puck (in the gripper) is green.
    colours = np.array(
        [GREEN_BGR if (i // 7 + i % 7) % 2 == 1 else RED_BGR for i in range(len(grid))], np.uint8
    )
    img = S.render_pucks(cam, grid, colours)
    body, hole = _ring_masks(cam)
    img[body] = BLUE_BGR
    uv, xy = S.grid_clicks(cam, plane_z_m=S.PUCK_HEIGHT_M)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    tag = f"{w}x{h}"
    paths = {
        "image": out / f"grid_{tag}.png",
        "clicks": out / f"clicks_{tag}.csv",
        "gripper_body": out / f"gripper_body_{tag}.png",
        "gripper_hole": out / f"gripper_hole_{tag}.png",
    }
    for key, arr in (
        ("image", img),
        ("gripper_body", body.astype(np.uint8) * 255),
        ("gripper_hole", hole.astype(np.uint8) * 255),
    ):
        ok, png = cv2.imencode(".png", arr)
        if not ok:
            raise ValueError(f"{paths[key]}: could not encode the image")
        C.write_file_atomic(paths[key], png.tobytes())
    C.save_clicks_csv(paths["clicks"], uv, xy)
    return paths


def write_sensor_grid(
    image_size: tuple[int, int], out_dir: str | Path, model: SensorModel, *, seed: int = 0
) -> Path:
    """Write the simulator's grid scene at ``image_size`` through ``model``; its path.

    The scene is the one the sensor model is fitted against
    (:func:`tools.calibration.sensor_fit.sim_view`), and the noise comes from
    ``numpy.random.default_rng(seed)``, so the same seed writes the same file.
    """
    from tools.calibration.sensor_fit import sim_view

    w, h = check_synth_size(image_size)
    image = model.apply(sim_view((w, h)).image, np.random.default_rng(seed))
    path = Path(out_dir) / f"grid_{model.name}_{w}x{h}.png"
    path.parent.mkdir(parents=True, exist_ok=True)
    ok, png = cv2.imencode(".png", image)
    if not ok:
        raise ValueError(f"{path}: could not encode the image")
    C.write_file_atomic(path, png.tobytes())
    return path


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "synth-grid",
        help="render a synthetic calibration-grid view and write its clicked points and masks",
        description="Render the paper's 4x7 puck grid through a typical SRV-1 fisheye lens and "
        "write grid_WxH.png, its clicks (clicks_WxH.csv) and gripper masks.  With --sensor, also "
        "write the simulator's render of the grid scene through a camera sensor model, "
        "grid_<model>_WxH.png (the simulated robot's camera: the clicks do not apply to it), to "
        "hold against a real robot's grid image.",
    )
    p.add_argument(
        "--image-size",
        type=_synth_size_arg,
        default=(160, 120),
        metavar="WxH",
        help=f"at most {MAX_PIXELS} pixels, e.g. 1280x960 (default 160x120)",
    )
    p.add_argument("-o", "--out", required=True, metavar="DIR")
    p.add_argument(
        "--sensor",
        type=_sensor_arg,
        metavar="NAME|PATH",
        help="also write the simulator's grid scene through this sensor model: a built-in "
        "one's name (srv1) or a sensor YAML file",
    )
    p.add_argument(
        "--seed",
        type=_seed_arg,
        default=0,
        metavar="S",
        help="the seed of the sensor model's noise (default 0)",
    )
    p.set_defaults(func=_main)


def _sensor_arg(text: str) -> SensorModel:
    from platforms.pybullet_sim.sim import sensor_path

    try:
        path = sensor_path(text)
        if path is None:
            raise ValueError("none is no sensor model; leave --sensor out for no modelled image")
        return load_sensor(path)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def _seed_arg(text: str) -> int:
    try:
        seed = int(text)
    except ValueError:
        seed = -1
    if seed < 0:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0, got {text!r}")
    return seed


def _synth_size_arg(text: str) -> tuple[int, int]:
    size = image_size_arg(text)
    try:
        return check_synth_size(size)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def _main(args: argparse.Namespace) -> int:
    for k, v in make_synthetic_grid(args.image_size, args.out).items():
        print(f"{k}: {v}")
    if args.sensor is not None:
        path = write_sensor_grid(args.image_size, args.out, args.sensor, seed=args.seed)
        print(f"sensor_image: {path}")
    return 0
