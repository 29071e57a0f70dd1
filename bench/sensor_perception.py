"""Perception on modelled frames: recall and position error against the ground truth.

Perception (``visionmap.perceive``, batched as the simulator runs it) is scored on
three kinds of image, side by side:

(a) the simulator's clean render, with the ``sim`` palette (today's default);
(b) the same render through the SRV-1 sensor model (``calib_data/sensors/srv1.yaml``),
    with the real robots' ``srv1`` palette;
(c) the real robots' grid images (robots 113-115), with the ``srv1`` palette and each
    robot's calibration fitted to its clicked points, which are the ground truth of
    its 28 grid pucks.

The arena scenes are the standard world (40 pucks of 2 colours, 4 robots) placed by
each of ``SEEDS``, with a cluster of 3 pucks of one colour put 20 cm ahead of every
robot (where it fits inside the arena) and a puck put in the grippers of robots 0 and
1, rendered with
``platforms.pybullet_sim.cameras.RenderedCamera`` as the simulator does.  The truth
there is the simulator's: a puck should be seen when its dot shows in the render's
segmentation inside the calibrated view.  The grid scene (the one the sensor model is
fitted against, ``tools.calibration.sensor_fit.sim_view``) is scored too, with the
grid's 28 places as its truth, so that (a), (b) and (c) meet on one scene.

A puck is found when perception reports one of its colour within ``MATCH_M`` (3 cm)
of it (each report matches one puck at most, nearest first); the position error is
the median distance of the found.  A cluster (2 or more pucks of one colour linked as
perception links them) is found when a reported cluster of its colour and size has
its centroid within ``MATCH_M``.  The carried puck is right when the reported carried
colour is the colour in the gripper (or none, for an empty gripper).  On the grid, the floor area
of each isolated puck's blob is printed for (a), (b) and (c): the real robots' give
the dot area with which perception splits touching pucks (``visionmap.touching``)
and no isolated real puck.  The last table
is (b)'s recall as the sensor model's randomisation spread widens
(``SensorModel.randomised``, one draw per scene and robot).

Run:  python bench/sensor_perception.py [--seeds 0 1 ...] [--data ../shared/srv1_data]
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from platforms.pybullet_sim.cameras import FACE_PX_DEFAULT, RenderedCamera
from platforms.pybullet_sim.robot import GRIPPER_CENTRE_XY_M
from platforms.pybullet_sim.sensor import SensorModel, builtin_sensor_path, load_sensor
from platforms.pybullet_sim.sim import SIM_CAMERA, PyBulletSim
from visionmap import calibration as C
from visionmap import labels as L
from visionmap.clusters import clusters_of
from visionmap.geometry import PUCK_DOT_RADIUS_M, PUCK_RADIUS_M
from visionmap.palette import Palette, builtin_palette_path, load_palette
from visionmap.perceive import PerceptionParams, perceive_batch, segment
from visionmap.touching import SRV1_DOT_AREA_M2, pixel_ground_areas
from visionmap.types import LocalMap

SEEDS = tuple(range(10))
SPREADS = (0.0, 0.5, 1.0, 2.0)
MATCH_M = 0.03
ROBOTS = (113, 114, 115)
CLUSTER_AHEAD_M = 0.20
CLUSTER_STEP_M = 0.07
"""The cluster put ahead of each robot: 3 pucks 7 cm apart (linked: under 1.5 diameters)."""


@dataclass(frozen=True)
class Truth:
    """What one robot's image shows: its pucks (robot frame, m), their colours, the
    colour in its gripper (None: empty)."""

    xy: np.ndarray  # (N, 2)
    colour: np.ndarray  # (N,) int
    carried: int | None


@dataclass
class Score:
    """Counts summed over images; ``errors`` the found pucks' distances (m)."""

    truth: int = 0
    reported: int = 0
    found: int = 0
    clusters: int = 0
    clusters_found: int = 0
    carried: int = 0
    carried_right: int = 0
    images: int = 0
    errors: list[float] | None = None

    def row(self) -> str:
        e = np.array(self.errors or [np.nan]) * 100.0
        cl = f"{self.clusters_found}/{self.clusters}" if self.clusters else "-"
        return (
            f"{self.found / max(self.truth, 1):6.3f} {self.found / max(self.reported, 1):9.3f} "
            f"{np.median(e):10.2f} {np.percentile(e, 90):8.2f} {cl:>9} "
            f"{self.carried_right}/{self.carried:<5} {self.truth:6d}"
        )


HEADER = (
    f"{'':38} {'recall':>6} {'precision':>9} {'median cm':>10} {'p90 cm':>8} "
    f"{'clusters':>9} {'carried':7} {'pucks':>6}"
)


def _match(t: Truth, lm: LocalMap) -> tuple[int, int, list[float]]:
    """``(reported, found, distances)``: each truth puck paired with the nearest report
    of its colour within ``MATCH_M``, nearest pairs first, each report used once."""
    rep = [p for p in lm.pucks if not p.in_gripper]
    if not len(t.xy) or not rep:
        return len(rep), 0, []
    xy = np.array([p.xy_m for p in rep])
    col = np.array([p.colour_index for p in rep])
    d = np.hypot(t.xy[:, None, 0] - xy[None, :, 0], t.xy[:, None, 1] - xy[None, :, 1])
    d[t.colour[:, None] != col[None, :]] = np.inf
    used_t, used_r, dist = set(), set(), []
    for k in np.argsort(d, axis=None):
        i, j = np.unravel_index(k, d.shape)
        if d[i, j] > MATCH_M:
            break
        if i in used_t or j in used_r:
            continue
        used_t.add(i)
        used_r.add(j)
        dist.append(float(d[i, j]))
    return len(rep), len(dist), dist


def _clusters(t: Truth, lm: LocalMap, colours: tuple[str, ...]) -> tuple[int, int]:
    """``(truth clusters of 2 or more, found)``."""
    link2 = PerceptionParams().link_distance_m ** 2
    n = len(t.xy)
    truth = clusters_of(
        list(t.xy[:, 0]), list(t.xy[:, 1]), [int(c) for c in t.colour], [False] * n, colours, link2
    )
    truth = [c for c in truth if c.size >= 2]
    found = 0
    for c in truth:
        found += any(
            r.colour_index == c.colour_index
            and r.size == c.size
            and math.dist(r.centroid_m, c.centroid_m) <= MATCH_M
            for r in lm.clusters
        )
    return len(truth), found


def score(truths: list[Truth], maps: list[LocalMap], colours: tuple[str, ...]) -> Score:
    """The summed :class:`Score` of perception's ``maps`` against ``truths``."""
    s = Score(errors=[])
    for t, lm in zip(truths, maps, strict=True):
        reported, found, dist = _match(t, lm)
        nc, fc = _clusters(t, lm, colours)
        s.truth += len(t.xy)
        s.reported += reported
        s.found += found
        s.errors += dist  # type: ignore[operator]
        s.clusters += nc
        s.clusters_found += fc
        if t.carried is not None or lm.carried is not None:
            s.carried += 1
            want = None if t.carried is None else colours[t.carried]
            s.carried_right += lm.carried == want
        s.images += 1
    return s


def _to_world(pose: tuple[float, float, float], xy: np.ndarray) -> np.ndarray:
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    return np.c_[x + c * xy[:, 0] - s * xy[:, 1], y + s * xy[:, 0] + c * xy[:, 1]]


def _to_robot(pose: tuple[float, float, float], xy: np.ndarray) -> np.ndarray:
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    dx, dy = xy[:, 0] - x, xy[:, 1] - y
    return np.c_[c * dx + s * dy, -s * dx + c * dy]


def _stage(sim: PyBulletSim) -> dict[int, int]:
    """Put a 3-puck cluster ahead of every robot (where it fits in the arena) and a puck
    in robots 0 and 1's grippers;
    return ``{robot: puck in its gripper}``."""
    world = sim.world
    poses = world.robot_pose_rows()
    xy = world.puck_positions_m()[:, :2].copy()
    colours = world.puck_colours
    free = {c: list(np.flatnonzero(colours == c)) for c in (0, 1)}
    ahead = np.array([[CLUSTER_AHEAD_M, (j - 1) * CLUSTER_STEP_M] for j in range(3)])
    carried = {}
    for r, pose in enumerate(poses):
        spot = _to_world(pose, ahead)
        if world.inside_arena(spot, clearance_m=2 * PUCK_RADIUS_M).all():
            idx = [free[r % 2].pop() for _ in range(3)]
            xy[idx] = spot
    for r in (0, 1):
        i = int(free[1 - r % 2].pop())
        xy[i] = _to_world(poses[r], np.array([GRIPPER_CENTRE_XY_M]))[0]
        carried[r] = i
    world.set_puck_positions_m(xy)
    world.sync_visuals()
    return carried


def arena_scene(seed: int) -> tuple[PyBulletSim, list[np.ndarray], list[Truth]]:
    """The staged standard world of ``seed``: its clean renders and their truths."""
    sim = PyBulletSim(n_robots=4, n_pucks=40, n_colours=2, camera="rendered", seed=seed)
    carried = _stage(sim)
    world = sim.world
    rc = RenderedCamera(world.client_id, SIM_CAMERA, face_px=FACE_PX_DEFAULT)
    dots = np.asarray(world.body_ids().dots)
    in_view = np.isfinite(sim.calibration.lut).all(axis=-1)
    xy, colours = world.puck_positions_m()[:, :2], world.puck_colours
    images, truths = [], []
    for r, pose in enumerate(world.robot_pose_rows()):
        images.append(rc.render(pose))
        seg = rc.segmentation(pose)
        seen = np.isin(dots, np.unique(seg[in_view]))
        if r in carried:
            seen[carried[r]] = False
        truths.append(
            Truth(
                _to_robot(pose, xy[seen]),
                colours[seen],
                int(colours[carried[r]]) if r in carried else None,
            )
        )
    return sim, images, truths


def _perceive(
    images: list[np.ndarray],
    cal: C.Calibration,
    palette: Palette,
    params: PerceptionParams | None = None,
) -> list[LocalMap]:
    return perceive_batch(
        np.stack(images),
        cal,
        palette,
        params=params or PerceptionParams(),
        previous_carried=[None] * len(images),
    )


def _modelled(
    images: list[np.ndarray], model: SensorModel, seed: int, spread: float = 0.0
) -> list[np.ndarray]:
    """``images`` through ``model``, each robot's own generator (and draw, for a spread)."""
    out = []
    for r, img in enumerate(images):
        rng = np.random.default_rng([seed, r, 0x5E_2503])
        out.append(model.randomised(rng, spread).apply(img, rng))
    return out


GRID_ROW_M = 0.1016
"""The grid's rows are 10.16 cm apart."""

GRIPPER_PUCK = 24
"""The grid's near middle puck, the one in the gripper (green): the carried puck's truth."""


def _grid(xy: np.ndarray, colour: np.ndarray) -> Truth:
    keep = np.arange(len(xy)) != GRIPPER_PUCK
    return Truth(xy[keep], colour[keep], int(colour[GRIPPER_PUCK]))


def grid_truth() -> Truth:
    """The rendered grid scene's pucks (robot frame) and colours (sim-calibrate's layout)."""
    from tools.calibration.sim_calibrate import _grid_world

    xy, colour = _grid_world(GRIPPER_CENTRE_XY_M[0])
    return _grid(xy, np.asarray(colour))


def real_grid(
    data: Path, robot: int, size: tuple[int, int]
) -> tuple[np.ndarray, C.Calibration, Truth]:
    """A robot's grid image, its calibration fitted to its clicks, and the clicks as truth."""
    from tools.calibration.sim_calibrate import _grid_world

    folder, tag = data / f"robot{robot}", f"{size[0]}x{size[1]}"
    uv, xy = C.load_clicks(folder / f"phase1_{tag}.csv", image_size=size)
    cal = C.fit(
        uv,
        xy,
        size,
        gripper_body=C.load_mask(folder / f"gripperBody_{tag}.png", image_size=size),
        gripper_hole=C.load_mask(folder / f"gripperHole_{tag}.png", image_size=size),
    )
    image = C.read_image(folder / f"grid_{tag}.jpg", image_size=size)
    return image, cal, _grid(xy[:28], np.asarray(_grid_world(0.0)[1]))


def _line(name: str, s: Score) -> None:
    print(f"{name:38} {s.row()}")


def grid_table(data: Path | None, model: SensorModel, seeds: tuple[int, ...]) -> None:
    """(a), (b) and (c) on the grid scene at 160x120."""
    from platforms.pybullet_sim.sim import default_calibration_path
    from tools.calibration.sensor_fit import sim_view

    sim_pal = load_palette(builtin_palette_path("sim")).with_colours(2)
    srv1_pal = load_palette(builtin_palette_path("srv1")).with_colours(2)
    cal = C.load(default_calibration_path())
    clean = sim_view(SIM_CAMERA.image_size).image
    truth = grid_truth()
    print(f"\nThe grid scene (28 pucks), {SIM_CAMERA.image_size[0]}x{SIM_CAMERA.image_size[1]}")
    print(HEADER)
    _line(
        "(a) clean render, sim palette",
        score([truth], _perceive([clean], cal, sim_pal), sim_pal.colours),
    )
    imgs = [model.apply(clean, np.random.default_rng(s)) for s in seeds]
    _line(
        f"(b) modelled render, srv1 ({len(seeds)} seeds)",
        score([truth] * len(imgs), _perceive(imgs, cal, srv1_pal), srv1_pal.colours),
    )
    areas = {"(a) clean, sim palette": blob_areas([truth], _perceive([clean], cal, sim_pal))}
    areas[f"(b) modelled, srv1 ({len(seeds)} seeds)"] = blob_areas(
        [truth] * len(imgs), _perceive(imgs, cal, srv1_pal)
    )
    if data is None:
        print("(c) real grid images: no SRV-1 data (--data)")
    else:
        for robot in ROBOTS:
            image, rcal, t = real_grid(data, robot, SIM_CAMERA.image_size)
            maps = perceive_batch(image[None], rcal, srv1_pal, previous_carried=[None])
            _line(f"(c) real robot {robot}, srv1 palette", score([t], maps, srv1_pal.colours))
            areas[f"(c) real robot {robot}, srv1"] = blob_areas([t], maps)
    dot_area_table(data, model, seeds)
    rows = sorted({x for a in areas.values() for x in a})
    print("\nMean blob area (px) of the grid's found pucks, by row (0: nearest, 10.16 cm apart)")
    print(f"{'':38} " + " ".join(f"{f'row {x}':>9}" for x in rows))
    for name, a in areas.items():
        cells = (f"{np.mean(a[x]):9.1f}" if x in a else f"{'-':>9}" for x in rows)
        print(f"{name:38} " + " ".join(cells))


def dot_floor_areas(image: np.ndarray, cal: C.Calibration, palette: Palette, t: Truth) -> list:
    """The floor area (m^2, ``touching.pixel_ground_areas``) of each blob of ``image``
    that holds exactly one of the truth's pucks (a pixel within a dot's radius of it)."""
    labels = segment(image, palette)
    pixel_area = pixel_ground_areas(cal.lut)
    out = []
    for c in range(len(palette.colours)):
        mask = ((labels == L.puck_label(c)) & cal.valid & ~cal.hole).astype(np.uint8)
        n, comp = cv2.connectedComponents(mask, connectivity=8)
        centres = t.xy[t.colour == c]
        for b in range(1, n):
            sel = comp == b
            g = cal.lut[sel]
            if not len(centres):
                continue
            d = np.hypot(centres[:, None, 0] - g[None, :, 0], centres[:, None, 1] - g[None, :, 1])
            if (d.min(axis=1) < PUCK_DOT_RADIUS_M).sum() == 1:
                out.append(float(pixel_area[sel].sum()))
    return out


def dot_area_table(data: Path | None, model: SensorModel, seeds: tuple[int, ...]) -> None:
    """The floor area of the grid's isolated pucks' blobs, and the dot area at which
    none of the real ones would be split (``visionmap.touching.SRV1_DOT_AREA_M2``)."""
    from platforms.pybullet_sim.sim import default_calibration_path
    from tools.calibration.sensor_fit import sim_view

    sim_pal = load_palette(builtin_palette_path("sim")).with_colours(2)
    srv1_pal = load_palette(builtin_palette_path("srv1")).with_colours(2)
    cal = C.load(default_calibration_path())
    clean = sim_view(SIM_CAMERA.image_size).image
    truth = grid_truth()
    sources = {"(a) clean render, sim palette": dot_floor_areas(clean, cal, sim_pal, truth)}
    sources[f"(b) modelled render, srv1 ({len(seeds)} seeds)"] = [
        a
        for s in seeds
        for a in dot_floor_areas(model.apply(clean, np.random.default_rng(s)), cal, srv1_pal, truth)
    ]
    real: list[float] = []
    if data is not None:
        for robot in ROBOTS:
            image, rcal, t = real_grid(data, robot, SIM_CAMERA.image_size)
            sources[f"(c) real robot {robot}, srv1 palette"] = dot_floor_areas(
                image, rcal, srv1_pal, t
            )
            real += sources[f"(c) real robot {robot}, srv1 palette"]
    print("\nFloor area (cm^2) of the blob of each isolated grid puck (its dot: 13.9 cm^2)")
    print(f"{'':38} {'blobs':>6} {'median':>7} {'p90':>7} {'max':>7}")
    for name, a in sources.items():
        v = np.array(a) * 1e4
        print(
            f"{name:38} {len(v):6d} {np.median(v):7.1f} {np.percentile(v, 90):7.1f} {v.max():7.1f}"
        )
    if real:
        print(
            f"dot area that splits none of the real ones (max / 1.5): {max(real) / 1.5 * 1e4:.1f} "
            f"cm^2; visionmap.touching.SRV1_DOT_AREA_M2 = {SRV1_DOT_AREA_M2 * 1e4:.1f} cm^2"
        )


def blob_areas(truths: list[Truth], maps: list[LocalMap]) -> dict[int, list[int]]:
    """The blob area of each truth puck's nearest report of its colour within ``MATCH_M``,
    by the puck's grid row (0: the nearest; the simulated and real grids' robot frames
    put the same rows about 1 cm apart)."""
    out: dict[int, list[int]] = {}
    for t, lm in zip(truths, maps, strict=True):
        rep = [p for p in lm.pucks if not p.in_gripper]
        for xy, colour in zip(t.xy, t.colour, strict=True):
            near = [(math.dist(xy, p.xy_m), p.area_px) for p in rep if p.colour_index == colour]
            d, area = min(near, default=(math.inf, 0))
            if d <= MATCH_M:
                row = round((float(xy[0]) - t.xy[:, 0].min()) / GRID_ROW_M)
                out.setdefault(row, []).append(area)
    return out


def arena_tables(model: SensorModel, seeds: tuple[int, ...]) -> None:
    """(a) and (b) on the staged arena scenes, then (b) as the spread widens."""
    srv1_pal = load_palette(builtin_palette_path("srv1")).with_colours(2)
    clean_s, model_s = Score(errors=[]), Score(errors=[])
    spread_s = {s: Score(errors=[]) for s in SPREADS}
    for seed in seeds:
        sim, images, truths = arena_scene(seed)
        try:
            cal, sim_pal = sim.calibration, sim.palette
            _add(clean_s, score(truths, _perceive(images, cal, sim_pal), sim_pal.colours))
            _add(
                model_s,
                score(
                    truths,
                    _perceive(_modelled(images, model, seed), cal, srv1_pal),
                    srv1_pal.colours,
                ),
            )
            for spread in SPREADS:
                imgs = _modelled(images, model, seed + 1000, spread)
                _add(
                    spread_s[spread],
                    score(truths, _perceive(imgs, cal, srv1_pal), srv1_pal.colours),
                )
        finally:
            sim.close()
    n = len(seeds)
    print(f"\nThe arena: 40 pucks, 4 robots, {n} seeds ({4 * n} images), 160x120")
    print(HEADER)
    _line("(a) clean render, sim palette", clean_s)
    _line("(b) modelled render, srv1 palette", model_s)
    print("\n(b) as the sensor model's randomisation spread widens")
    print(HEADER.replace(f"{'':38}", f"{'spread':38}"))
    for spread, s in spread_s.items():
        _line(f"{spread:g}", s)


def _add(total: Score, s: Score) -> None:
    for f in ("truth", "reported", "found", "clusters", "clusters_found", "carried"):
        setattr(total, f, getattr(total, f) + getattr(s, f))
    total.carried_right += s.carried_right
    total.images += s.images
    total.errors += s.errors  # type: ignore[operator]


def main(argv: list[str] | None = None) -> int:
    """Print the tables (see the module docstring)."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seeds", type=int, nargs="+", default=list(SEEDS), metavar="N")
    p.add_argument("--data", type=Path, default=Path("../shared/srv1_data"), metavar="DIR")
    args = p.parse_args(argv)
    model = load_sensor(builtin_sensor_path("srv1"))
    seeds = tuple(args.seeds)
    grid_table(args.data if (args.data / "robot113").is_dir() else None, model, seeds)
    arena_tables(model, seeds)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
