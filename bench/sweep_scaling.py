"""Sweep throughput: trials per minute with 2 local workers against 1, in one run.

Runs the same small sweep (CACHECONS in the standard configuration, seeds
0..trials-1) with ``-j 1`` and ``-j 2`` into fresh directories, alternating
the two when ``--repeats`` > 1, and prints trials per minute for each (the
best of the repeats: the host is shared and noisy) and their ratio.  The wall
time includes starting the worker processes, as a user's sweep does.  The
target on a 2-core machine is a ratio of at least 1.8.

    python bench/sweep_scaling.py [--trials 4] [--steps 4000] [--repeats 1]
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from tools.experiments.sweep import run_sweep  # noqa: E402
from tools.experiments.sweepfile import sweep_from_dict  # noqa: E402

TARGET = 1.8


def one_run(jobs: int, trials: int, steps: int, root: Path, k: int) -> tuple[float, float]:
    """Run the sweep once with ``jobs`` workers; (wall seconds, mean trial steps/s)."""
    sweep = sweep_from_dict(
        {
            "base": str(REPO / "configs" / "standard.yaml"),
            "conditions": [{"label": "CACHECONS", "outputs.snapshots": []}],
            "trials": trials,
            "steps": steps,
        },
        source="sweep_scaling",
    )
    out = root / f"j{jobs}_{k}"
    t0 = time.perf_counter()
    res = run_sweep(sweep, out, jobs=jobs, progress=False)
    wall = time.perf_counter() - t0
    if not res.all_done:
        raise RuntimeError(f"{out}: not every trial finished: {res.counts}")
    speeds = [
        json.loads((out / r["dir"] / "summary.json").read_text())["steps_per_s"] for r in res.rows
    ]
    return wall, sum(speeds) / len(speeds)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--trials", type=int, default=4, help="trials per sweep (default 4)")
    ap.add_argument("--steps", type=int, default=4000, help="steps per trial (default 4000)")
    ap.add_argument("--repeats", type=int, default=1, help="alternating runs of each (best kept)")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    print(f"cores available: {len(os.sched_getaffinity(0))}; load average {os.getloadavg()[0]:.2f}")
    best: dict[int, tuple[float, float]] = {}
    with tempfile.TemporaryDirectory(prefix="sweep_scaling_") as tmp:
        for k in range(args.repeats):
            for jobs in (1, 2):
                wall, sps = one_run(jobs, args.trials, args.steps, Path(tmp), k)
                print(
                    f"  -j {jobs}: {args.trials} trials of {args.steps} steps in {wall:.1f} s "
                    f"({60 * args.trials / wall:.2f} trials/min; trial loops {sps:.0f} steps/s)"
                )
                if jobs not in best or wall < best[jobs][0]:
                    best[jobs] = (wall, sps)
    rate = {j: 60 * args.trials / w for j, (w, _) in best.items()}
    ratio = rate[2] / rate[1]
    print(
        f"trials/min: 1 worker {rate[1]:.2f}, 2 workers {rate[2]:.2f}; "
        f"ratio {ratio:.2f}x (target >= {TARGET}x: {'met' if ratio >= TARGET else 'NOT met'}); "
        f"load average now {os.getloadavg()[0]:.2f}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
