"""Micro-benchmark: microseconds per VFH+ call, and the speed-up over the reference.

Run ``python bench/vfh_speed.py`` from the repository root.  For each scene set
it times ``VFHPlus.choose_angle`` (the hot path the behaviours use) over a
sequence of plausible grids (``tests/test_vfh.make_scene``), and the slow
reference ``tests/test_vfh.BruteVFH`` on a subset of the same grids.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import time
from pathlib import Path

import numpy as np

from behaviours.vfh import VFHPlus, obstacle_label_set

ROOT = Path(__file__).resolve().parents[1]


def _load_reference():
    spec = importlib.util.spec_from_file_location("_test_vfh", ROOT / "tests" / "test_vfh.py")
    if spec is None or spec.loader is None:
        raise ImportError("cannot load tests/test_vfh.py for the reference implementation")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


SCENE_SETS = {
    "typical 62x37": {},
    "walls 62x37": {"wall_prob": 1.0, "max_robots": 2, "max_pucks": 8},
    "open 62x37": {"wall_prob": 0.0, "max_robots": 1, "max_pucks": 6},
    "large 100x60": {"shape": (100, 60), "cell_m": 0.008, "y_max_m": 0.396, "max_pucks": 16},
}


def bench(n_calls: int, n_reference: int, seed: int) -> list[dict]:
    ref_mod = _load_reference()
    obstacles = obstacle_label_set(pucks=True)
    rows = []
    for name, kwargs in SCENE_SETS.items():
        rng = np.random.default_rng(seed)
        grids = [ref_mod.make_scene(rng, **kwargs) for _ in range(200)]
        targets = rng.normal(0.0, 0.5, size=len(grids)).tolist()
        lut = np.zeros(256, bool)
        lut[list(obstacles)] = True
        n_obst = float(np.mean([np.count_nonzero(lut[g.labels]) for g in grids]))

        vfh = VFHPlus()
        vfh.choose_angle(grids[0], 0.0, obstacle_labels=obstacles)  # build the geometry cache
        best = np.inf
        for _ in range(5):  # best of 5 repeats
            t0 = time.perf_counter()
            for k in range(n_calls):
                i = k % len(grids)
                vfh.choose_angle(grids[i], targets[i], obstacle_labels=obstacles)
            best = min(best, (time.perf_counter() - t0) / n_calls)

        ref = ref_mod.BruteVFH()
        t0 = time.perf_counter()
        for i in range(n_reference):
            ref.step(grids[i], targets[i], obstacles)
        ref_t = (time.perf_counter() - t0) / n_reference
        rows.append(
            {"scenes": name, "obstacle_cells": n_obst, "fast_us": best * 1e6, "ref_us": ref_t * 1e6}
        )
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=5000, help="fast calls per repeat")
    ap.add_argument("--reference-calls", type=int, default=20, help="reference calls")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    rows = bench(args.calls, args.reference_calls, args.seed)
    print(
        f"{'scenes':<16}{'obst. cells':>12}{'fast us/call':>14}{'ref us/call':>14}{'speed-up':>10}"
    )
    for r in rows:
        print(
            f"{r['scenes']:<16}{r['obstacle_cells']:>12.0f}{r['fast_us']:>14.1f}"
            f"{r['ref_us']:>14.0f}{r['ref_us'] / r['fast_us']:>9.0f}x"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
