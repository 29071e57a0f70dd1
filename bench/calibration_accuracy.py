"""Leave-one-out accuracy of the calibration methods, from clicked points and from found grids.

For every robot (113-115) and resolution (160x120, 320x240, 640x480) of the
real SRV-1 data it prints:

* **clicked**: the leave-one-out ground error over the 28 grid points of the
  ``model`` fit to the clicked points, and of ``griddata`` (the paper's
  method, which cannot predict points on the hull), and, for context, the
  error a perfect model would still show because clicks are whole pixels (the
  "quantisation floor", from exact projections of the fitted camera rounded
  to integers);
* **found**: ``find_grid`` on the robot's own image of the grid (no clicks):
  how many of the 28 pucks it found, how far its points lie from the clicked
  ones (median and max, and the mean offset found - clicked), and the
  leave-one-out error of the ``model`` fit to them.

Then, where the true camera is known (the committed synthetic and simulated
views), how far the clicked and the found points lie from the true
projections of the discs' centres, and how far each fit's floor is from the
true floor within 40 cm.

Reads ../shared/srv1_data in place (or $CACHECONS_SRV1_DATA).

Run:  python bench/calibration_accuracy.py
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from visionmap import calibration as C
from visionmap import synthetic as S
from visionmap.geometry import PUCK_HEIGHT_M
from visionmap.gridfind import PAPER_GRID, find_grid, load_grid_layout
from visionmap.palette import builtin_palette_path, load_palette

REPO = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("CACHECONS_SRV1_DATA", REPO.parent / "shared" / "srv1_data"))
SIZES = ((160, 120), (320, 240), (640, 480))


def quantisation_floor(cam, xy: np.ndarray, size, seed: int) -> float:
    rng = np.random.default_rng(seed)
    uv = cam.project(np.c_[xy, np.zeros(len(xy))])
    meds = []
    for _ in range(3):
        q = np.round(uv + rng.uniform(-0.5, 0.5, 2))
        meds.append(np.median(C.leave_one_out(q, xy, size, "model")))
    return float(np.mean(meds))


def real_robots() -> list[dict]:
    pal = load_palette(builtin_palette_path("srv1"))
    print("real SRV-1 grids: leave-one-out ground error over the 28 grid points, cm")
    print(
        f"{'robot':>5} {'size':>8} | clicked: {'model':>5} {'max':>5} | {'griddata':>8} "
        f"{'max':>5} {'n':>2} | {'floor':>5} || found: {'n':>2} {'vs clicks px':>12} "
        f"{'max':>5} {'offset px':>12} | {'model':>5} {'max':>5} | {'find s':>6}"
    )
    rows = []
    for size in SIZES:
        for robot in (113, 114, 115):
            tag = f"{size[0]}x{size[1]}"
            d = DATA / f"robot{robot}"
            uv, xy = C.load_clicks(d / f"phase1_{tag}.csv", image_size=size)
            m = C.leave_one_out(uv, xy, size, "model")[:28] * 100
            g = C.leave_one_out(uv, xy, size, "griddata")[:28] * 100
            cam = C.fit(uv, xy, size).camera
            floor = quantisation_floor(cam, xy[:28], size, robot) * 100
            img = C.read_image(d / f"grid_{tag}.jpg", image_size=size)
            body = C.load_mask(d / f"gripperBody_{tag}.png", image_size=size)
            t = time.perf_counter()
            found = find_grid(img, palette=pal, gripper_body=body)
            dt = time.perf_counter() - t
            used = [i for i, p in enumerate(found.points) if p.status == "found"]
            diff = found.pixels_uv - uv[:28][used]
            dist = np.linalg.norm(diff, axis=1)
            fl = C.leave_one_out(found.pixels_uv, found.ground_xy_m, size, "model") * 100
            off = diff.mean(axis=0)
            print(
                f"{robot:5d} {tag:>8} | clicked: {np.median(m):5.2f} {m.max():5.2f} | "
                f"{np.nanmedian(g):8.2f} {np.nanmax(g):5.2f} {np.isfinite(g).sum():2d} | "
                f"{floor:5.2f} || found: {len(used):2d} {np.median(dist):12.2f} {dist.max():5.2f} "
                f"({off[0]:+5.2f},{off[1]:+5.2f}) | {np.median(fl):5.2f} {fl.max():5.2f} | "
                f"{dt:6.2f}"
            )
            rows.append(
                {
                    "robot": robot,
                    "size": tag,
                    "clicked_loo_median_cm": float(np.median(m)),
                    "found_loo_median_cm": float(np.median(fl)),
                    "found": len(used),
                    "agreement_median_px": float(np.median(dist)),
                }
            )
    return rows


def known_cameras() -> None:
    from platforms.pybullet_sim.sim import SIM_CAMERA

    print()
    print("where the true camera is known: distance to the true projections of the disc centres")
    print("(px) and the fitted floor's error within 40 cm of the robot (cm), clicked vs found")
    print(
        f"{'view':>10} | {'clicked px':>10} {'max':>5} {'floor cm':>8} | "
        f"{'found px':>8} {'max':>5} {'floor cm':>8}"
    )
    cases = (
        ("synthetic", S.reference_camera((160, 120)), PAPER_GRID, "srv1"),
        ("sim", SIM_CAMERA, load_grid_layout(REPO / "calib_data/sim/grid_layout.yaml"), "sim"),
    )
    u, v = np.meshgrid(np.arange(160.0), np.arange(120.0))
    for name, truth, layout, palette in cases:
        d = REPO / "calib_data" / name
        true_floor = truth.floor_points(np.c_[u.ravel(), v.ravel()], plane_z_m=PUCK_HEIGHT_M)
        near = np.isfinite(true_floor[:, 0]) & (np.hypot(*true_floor.T) < 0.4)
        cells = []
        uv_c, xy_c = C.load_clicks(d / "clicks_160x120.csv", image_size=(160, 120))
        grid = np.isin(np.round(xy_c[:, 0], 4), np.round(layout.rows_x_m, 4))
        img = cv2.imread(str(d / "grid_160x120.png"))
        found = find_grid(img, palette=load_palette(builtin_palette_path(palette)), layout=layout)
        for uv, xy in ((uv_c[grid], xy_c[grid]), (found.pixels_uv, found.ground_xy_m)):
            px = np.linalg.norm(
                uv - truth.project(np.c_[xy, np.full(len(xy), PUCK_HEIGHT_M)]), axis=1
            )
            lut = C.fit(uv, xy, (160, 120)).lut.reshape(-1, 2).astype(float)
            ok = near & np.isfinite(lut[:, 0])
            err = np.linalg.norm(lut[ok] - true_floor[ok], axis=1) * 100
            cells.append(f"{np.median(px):{8}.2f} {px.max():5.2f} {np.median(err):8.2f}")
        print(f"{name:>10} | {cells[0]:>25} | {cells[1]}")


def main() -> int:
    if not DATA.is_dir():
        print(f"no SRV-1 data at {DATA}; set CACHECONS_SRV1_DATA", file=sys.stderr)
        return 1
    rows = real_robots()
    print("targets: model median <= 0.4 cm at 320x240 with max <= 2.5 cm; <= 0.6 cm at 160x120")
    small = [r for r in rows if r["size"] == "160x120"]
    print(
        "at 160x120 the found grid's leave-one-out median is "
        f"{min(r['found_loo_median_cm'] for r in small):.2f}-"
        f"{max(r['found_loo_median_cm'] for r in small):.2f} cm against the clicked points' "
        f"{min(r['clicked_loo_median_cm'] for r in small):.2f}-"
        f"{max(r['clicked_loo_median_cm'] for r in small):.2f} cm"
    )
    known_cameras()
    return 0


if __name__ == "__main__":
    sys.exit(main())
