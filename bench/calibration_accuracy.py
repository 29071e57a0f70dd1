"""Leave-one-out accuracy of both calibration methods on the real SRV-1 clicks.

For every robot (113-115) and resolution (160x120, 320x240, 640x480) it prints
the leave-one-out ground error over the 28 grid points, for ``model`` and for
``griddata`` (the paper's method, which cannot predict points on the hull),
and, for context, the error a perfect model would still show because clicks
are whole pixels: the "quantisation floor", from exact projections of the
fitted camera rounded to integers.

Reads ../shared/srv1_data in place (or $CACHECONS_SRV1_DATA).

Run:  python bench/calibration_accuracy.py
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np

from visionmap import calibration as C

DATA = Path(
    os.environ.get(
        "CACHECONS_SRV1_DATA", Path(__file__).resolve().parents[2] / "shared" / "srv1_data"
    )
)
SIZES = ((160, 120), (320, 240), (640, 480))


def quantisation_floor(cam, xy: np.ndarray, size, seed: int) -> float:
    rng = np.random.default_rng(seed)
    uv = cam.project(np.c_[xy, np.zeros(len(xy))])
    meds = []
    for _ in range(3):
        q = np.round(uv + rng.uniform(-0.5, 0.5, 2))
        meds.append(np.median(C.leave_one_out(q, xy, size, "model")))
    return float(np.mean(meds))


def main() -> int:
    if not DATA.is_dir():
        print(f"no SRV-1 data at {DATA}; set CACHECONS_SRV1_DATA", file=sys.stderr)
        return 1
    print("leave-one-out ground error over the 28 grid points, cm")
    print(
        f"{'robot':>5} {'size':>8} | {'model med':>9} {'max':>6} | {'griddata med':>12} "
        f"{'max':>6} {'n':>3} | {'floor med':>9} | {'fit s':>5}"
    )
    for size in SIZES:
        for robot in (113, 114, 115):
            tag = f"{size[0]}x{size[1]}"
            f = DATA / f"robot{robot}" / f"phase1_{tag}.csv"
            uv, xy = C.load_clicks(f, image_size=size)
            t = time.perf_counter()
            m = C.leave_one_out(uv, xy, size, "model")[:28] * 100
            dt = time.perf_counter() - t
            g = C.leave_one_out(uv, xy, size, "griddata")[:28] * 100
            cam = C.fit(uv, xy, size).camera
            floor = quantisation_floor(cam, xy[:28], size, robot) * 100
            print(
                f"{robot:5d} {tag:>8} | {np.median(m):9.2f} {m.max():6.2f} | "
                f"{np.nanmedian(g):12.2f} {np.nanmax(g):6.2f} {np.isfinite(g).sum():3d} | "
                f"{floor:9.2f} | {dt:5.2f}"
            )
    print(
        "targets (issue 2): model median <= 0.4 cm at 320x240 with max <= 2.5 cm; "
        "<= 0.6 cm at 160x120"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
