"""Perception on the states of real trials: the clean render against the SRV-1 model.

``bench/sensor_perception.py`` scores perception on staged scenes, where most pucks
stand alone.  In a trial the pucks gather into clusters and touch.  This bench runs
clean CACHECONS trials with the rendered camera (the standard configuration, its
``sim`` palette), and at every ``--every``-th record of their traces puts the pucks and
robots back where they were, renders each robot's view and reads it twice:

(a) the clean render with the ``sim`` palette (what the trial itself saw);
(b) the render through the SRV-1 sensor model with the real robots' ``srv1`` palette;
(c) the clean render with the ``srv1`` palette (which of (b)'s losses come from the
    palette alone);
(d) (b) with perception's dot area (``--dot-area-m2``, the SRV-1 camera's by default):
    blobs that hold several touching pucks are split (``visionmap.touching``);
(e) (a) with the same dot area.

A puck the render shows (its dot in the segmentation, inside the calibrated view) is
found when perception reports one of its colour within 3 cm (``sensor_perception``'s
matching, one puck at a time).  Recall is printed by the distance from the puck to
its nearest shown neighbour (a puck touches one below 6.6 cm: the pucks are 6.3 cm
across) and by range; and the false reports and the carried colour over all images.

Run:  python bench/sensor_trial_perception.py [--seeds 0 1 2] [--steps 3000] [--every 3]
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import sensor_perception as SP

from platforms.pybullet_sim.cameras import FACE_PX_DEFAULT, RenderedCamera
from platforms.pybullet_sim.robot import GRIPPER_CENTRE_XY_M
from platforms.pybullet_sim.sensor import builtin_sensor_path, load_sensor
from platforms.pybullet_sim.sim import SIM_CAMERA
from tools.config import load_config
from tools.trial import make_platform_for, run_trial
from visionmap.palette import builtin_palette_path, load_palette
from visionmap.perceive import PerceptionParams
from visionmap.touching import SRV1_DOT_AREA_M2

STANDARD = Path(__file__).resolve().parents[1] / "configs" / "standard.yaml"
NEIGHBOUR_BANDS_M = ((0.0, 0.066), (0.066, 0.12), (0.12, math.inf))
RANGE_BANDS_M = ((0.0, 0.15), (0.15, 0.30), (0.30, math.inf))
HELD_M = 0.012
"""A puck this close to a robot's gripper centre is the one it carries."""
PIPELINES = (
    "(a) clean, sim palette",
    "(b) SRV-1 model, srv1 palette",
    "(c) clean, srv1 palette",
    "(d) SRV-1 model, srv1, dot area",
    "(e) clean, sim palette, dot area",
)


def clean_trial(seed: int, steps: int, out: Path):
    """Run the clean rendered-camera CACHECONS trial of ``seed``; its config and directory."""
    overrides = {"seed": seed, "steps": steps, "camera": {"type": "rendered"}}
    overrides["outputs"] = {"progress": False}
    cfg = load_config(STANDARD, overrides=overrides)
    d = out / f"seed_{seed:03d}"
    run_trial(cfg, d)
    return cfg, d


def views(sim, rc, dots, in_view, xy_m, poses):
    """Each robot's clean image and truth in the world state ``xy_m``, ``poses``; None
    when the recorded state cannot be set back (a body rounded into a wall)."""
    world = sim.world
    try:
        world.set_puck_positions_m(xy_m.astype(np.float64))
        world.set_robot_poses(poses.astype(np.float64))
    except ValueError:
        return None
    world.sync_visuals()
    xy, colours = world.puck_positions_m()[:, :2], world.puck_colours
    images, truths = [], []
    for pose in world.robot_pose_rows():
        images.append(rc.render(pose))
        seen = np.isin(dots, np.unique(rc.segmentation(pose)[in_view]))
        local = SP._to_robot(pose, xy)
        gx, gy = GRIPPER_CENTRE_XY_M
        held = np.flatnonzero(np.hypot(local[:, 0] - gx, local[:, 1] - gy) < HELD_M)
        seen[held] = False
        carried = int(colours[held[0]]) if held.size else None
        truths.append(SP.Truth(local[seen], colours[seen], carried))
    return images, truths


def score_pucks(
    truth, lm, pipeline: int, colours: tuple[str, ...], rows: list, tally: dict
) -> None:
    """Append ``(pipeline, neighbour m, range m, found)`` per shown puck; count the rest."""
    reported, found, _ = SP._match(truth, lm)
    tally["false", pipeline] = tally.get(("false", pipeline), 0) + reported - found
    want = None if truth.carried is None else colours[truth.carried]
    tally["carried", pipeline] = tally.get(("carried", pipeline), 0) + (lm.carried != want)
    for q in range(len(truth.xy)):
        d = np.hypot(*(truth.xy - truth.xy[q]).T)
        neighbour = float(np.sort(d)[1]) if len(d) > 1 else math.inf
        one = SP.Truth(truth.xy[q : q + 1], truth.colour[q : q + 1], None)
        rows.append((pipeline, neighbour, float(np.hypot(*truth.xy[q])), SP._match(one, lm)[1]))


def band_table(rows: np.ndarray, column: int, bands, title: str) -> None:
    print(f"\nrecall by {title}")
    head = " ".join(f"{f'{lo:.3g}-{hi:.3g} m':>16}" for lo, hi in bands)
    print(f"{'':32} {head}")
    for p, name in enumerate(PIPELINES):
        cells = []
        for lo, hi in bands:
            x = rows[:, column]
            sel = (rows[:, 0] == p) & (x >= lo) & ((x < hi) | (hi == math.inf))
            cells.append(f"{rows[sel, 3].mean():.3f} ({int(sel.sum())})" if sel.any() else "-")
        print(f"{name:32} " + " ".join(f"{c:>16}" for c in cells))


def score_trial(
    sim, trial_dir: Path, every: int, model, srv1, split, rows: list, tally: dict
) -> int:
    """Score the pipelines on every ``every``-th state of a trial's trace (``split``:
    the perception settings with the dot area); the number of images read per pipeline."""
    rc = RenderedCamera(sim.world.client_id, SIM_CAMERA, face_px=FACE_PX_DEFAULT)
    dots = np.asarray(sim.world.body_ids().dots)
    in_view = np.isfinite(sim.calibration.lut).all(axis=-1)
    n_images = 0
    for chunk in sorted((trial_dir / "trace").glob("*.npz")):
        z = np.load(chunk)
        for k in range(0, len(z["steps"]), every):
            got = views(sim, rc, dots, in_view, z["puck_xy_m"][k], z["robot_poses"][k])
            if got is None:
                continue
            images, truths = got
            noise_seed = sim.world.seed * 1_000_000 + int(z["steps"][k])
            modelled = SP._modelled(images, model, noise_seed)
            inputs = (
                (images, sim.palette, None),
                (modelled, srv1, None),
                (images, srv1, None),
                (modelled, srv1, split),
                (images, sim.palette, split),
            )
            for pi, (imgs, pal, params) in enumerate(inputs):
                maps = SP._perceive(imgs, sim.calibration, pal, params)
                for t, lm in zip(truths, maps, strict=True):
                    score_pucks(t, lm, pi, pal.colours, rows, tally)
            n_images += len(images)
    return n_images


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--steps", type=int, default=3000)
    p.add_argument("--every", type=int, default=3, help="every Nth trace record")
    p.add_argument(
        "--dot-area-m2",
        type=float,
        default=SRV1_DOT_AREA_M2,
        help="perception's dot area for (d) and (e) (default: the SRV-1 camera's)",
    )
    args = p.parse_args(argv)
    split = PerceptionParams(dot_area_m2=args.dot_area_m2)
    model = load_sensor(builtin_sensor_path("srv1"))
    srv1 = load_palette(builtin_palette_path("srv1")).with_colours(2)
    rows: list = []
    tally: dict = {}
    n_images = 0
    with tempfile.TemporaryDirectory() as tmp:
        for seed in args.seeds:
            cfg, d = clean_trial(seed, args.steps, Path(tmp))
            sim = make_platform_for(cfg)
            try:
                n_images += score_trial(sim, d, args.every, model, srv1, split, rows, tally)
            finally:
                sim.close()
    r = np.array(rows, float)
    print(f"{len(args.seeds)} clean trials of {args.steps} steps, {n_images} images per pipeline")
    band_table(r, 1, NEIGHBOUR_BANDS_M, "the distance to the nearest shown puck")
    band_table(r, 2, RANGE_BANDS_M, "range")
    print(f"\n{'':32} {'recall':>8} {'false reports':>14} {'carried wrong':>14}")
    for pi, name in enumerate(PIPELINES):
        sel = r[:, 0] == pi
        print(
            f"{name:32} {r[sel, 3].mean():8.3f} {tally.get(('false', pi), 0):14d} "
            f"{tally.get(('carried', pi), 0):14d}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
