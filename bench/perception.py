"""Perception speed: milliseconds from a 160x120 label image to its LocalMap.

Prints ms per image for 2 and 8 puck colours, for ``perceive_labels`` (one
image), ``perceive_labels_batch`` (4 robots at once, per image) and a
straightforward per-colour reference measured in the same run, with the
ratio against it.  Target: <= 0.3 ms per image.

Run:  python bench/perception.py [--images N]
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time
from pathlib import Path

import cv2
import numpy as np
from scipy.sparse.csgraph import connected_components
from scipy.spatial.distance import cdist

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _scenes import random_scenes, sim_like_calibration

from visionmap import labels as L
from visionmap.clusters import LINK_DISTANCE_M

P = importlib.import_module("visionmap.perceive")


def reference_perceive(lab: np.ndarray, cal, n_colours: int) -> dict:
    """The obvious implementation: per colour, connected components with stats, then scipy."""
    valid = cal.valid
    seen = np.where(valid, lab, L.UNSEEN).astype(np.uint8)
    g = cal.lut
    rows, cols = np.nonzero(valid & ~cal.hole)
    pts = g[rows, cols]
    x0, y1 = np.nanmin(g[..., 0]), np.nanmax(g[..., 1])
    j = np.floor(0.5 + (pts[:, 0] - x0) / 0.01).astype(int)
    i = np.floor(0.5 + (y1 - pts[:, 1]) / 0.01).astype(int)
    grid = np.full((i.max() + 1, j.max() + 1), L.UNSEEN, np.uint8)
    grid[i, j] = seen[rows, cols]
    robot_dist = cv2.distanceTransform(
        np.where(seen == L.ROBOT, 0, 255).astype(np.uint8), cv2.DIST_L2, 3
    )
    pucks = []
    for k in range(n_colours):
        mask = (seen == L.puck_label(k)).astype(np.uint8)
        n, comp, _, cents = cv2.connectedComponentsWithStats(mask, connectivity=8)
        for b in range(1, n):
            u, v = cents[b]
            xy = g[int(v + 0.5), int(u + 0.5)]
            if np.isnan(xy[0]):
                continue
            if robot_dist[comp == b].min() <= 2:
                continue
            pucks.append(
                (float(xy[0]), float(xy[1]), k, bool(cal.hole[int(v + 0.5), int(u + 0.5)]))
            )
    clusters = []
    if pucks:
        a = np.array(pucks)
        for k in np.unique(a[:, 2]):
            sel = a[a[:, 2] == k]
            adj = cdist(sel[:, :2], sel[:, :2]) < LINK_DISTANCE_M
            n, comp = connected_components(adj, directed=False)
            for c in range(n):
                m = sel[comp == c]
                clusters.append((int(k), len(m), m[:, :2].mean(axis=0)))
    hole = seen[cal.hole]
    frac = [(hole == L.puck_label(k)).mean() if hole.size else 0.0 for k in range(n_colours)]
    return {"grid": grid, "pucks": pucks, "clusters": clusters, "frac": frac}


def best_ms(fn, items, repeats: int = 5) -> float:
    fn(items[0])
    best = np.inf
    for _ in range(repeats):
        t = time.perf_counter()
        for it in items:
            fn(it)
        best = min(best, (time.perf_counter() - t) / len(items))
    return best * 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--images", type=int, default=400)
    args = ap.parse_args()
    cal = sim_like_calibration()
    print(f"perception of 160x120 label images ({cal.n_valid} pixels see the floor), best of 5")
    print(
        f"{'colours':>7} {'reference ms':>13} {'single ms':>10} {'batch/img ms':>13} "
        f"{'speed-up':>9}"
    )
    for nc in (2, 8):
        scenes = random_scenes(cal, nc, args.images, seed=nc)
        ref = best_ms(lambda s, nc=nc: reference_perceive(s, cal, nc), scenes)
        one = best_ms(lambda s: P.perceive_labels(s, cal), scenes)
        stacks = [np.stack(scenes[i : i + 4]) for i in range(0, len(scenes) - 3, 4)]
        batch = best_ms(lambda st: P.perceive_labels_batch(st, cal), stacks) / 4
        print(f"{nc:7d} {ref:13.3f} {one:10.3f} {batch:13.3f} {ref / one:8.1f}x")
    print("target: <= 0.3 ms per image (single)")


if __name__ == "__main__":
    main()
