"""Instructions per control step of two builds, counted by valgrind: load cannot skew them.

Timings on a shared host follow the other tenants' load; instruction counts do
not.  For each checkout (this one and ``BASELINE_DIR``), with that checkout's
own Python, this runs ``bench/sim_speed.py``'s workloads under
``valgrind --tool=callgrind`` twice, for ``--steps`` and for twice as many
steps, and takes the difference: the instructions of ``--steps`` control steps,
without the imports and the setup.  The same seed gives both builds the same
trajectories, so the same work.  It prints instructions per step of each
build and the ratio baseline / this build (above 1: this build does less).

Instructions are not time (caches, branch prediction and memory differ), but
for changes to the Python around the same numpy, OpenCV and pybullet calls
they track it closely.  One run of a row takes a few minutes.

Run:  python bench/ab_instructions.py BASELINE_DIR [--steps 500] [--rows wander,cachecons,trial]
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
from pathlib import Path

COLLECTED = re.compile(r"Collected : (\d+)")

ROWS = {
    "wander": "sim_speed.run('projected', 'wander', {n})",
    "cachecons": "sim_speed.run('projected', 'cachecons', {n})",
    "trial": "sim_speed.run_trial_loop({n})",
}
"""Each row's call of ``bench/sim_speed.py`` (present in both builds), for ``n`` steps."""


def instructions(checkout: Path, python: Path, call: str) -> int:
    """Instructions that valgrind counts for one process running ``call`` in ``checkout``."""
    code = f"import sys; sys.path.insert(0, 'bench'); import sim_speed; {call}"
    env = {**os.environ, "PYTHONHASHSEED": "0", "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    out = subprocess.run(
        ["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null", str(python), "-c", code],
        cwd=checkout,
        capture_output=True,
        text=True,
        env=env,
        check=True,
    )
    m = COLLECTED.search(out.stderr)
    if m is None:
        raise RuntimeError(f"{checkout}: valgrind printed no count:\n{out.stderr[-2000:]}")
    return int(m[1])


def per_step(checkout: Path, python: Path, row: str, steps: int) -> float:
    short = instructions(checkout, python, ROWS[row].format(n=steps))
    long = instructions(checkout, python, ROWS[row].format(n=2 * steps))
    return (long - short) / steps


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("baseline", type=Path, help="checkout of the baseline build, with its .venv")
    ap.add_argument("--steps", type=int, default=500, help="steps of the shorter run (>= 500)")
    ap.add_argument("--rows", default="wander,cachecons,trial", help="rows, comma-separated")
    args = ap.parse_args()
    if args.steps < 500:
        ap.error("--steps must be >= 500 (sim_speed warms up for min(50, steps / 10) steps)")
    here = Path(__file__).resolve().parents[1]
    builds = {"this": here, "baseline": args.baseline.resolve()}
    pythons = {k: d / ".venv" / "bin" / "python" for k, d in builds.items()}
    for k, p in pythons.items():
        if not p.is_file():
            ap.error(f"{builds[k]}: no .venv/bin/python")
    rows = [r.strip() for r in args.rows.split(",") if r.strip()]
    for r in rows:
        if r not in ROWS:
            ap.error(f"--rows: unknown row {r!r} (rows: {', '.join(ROWS)})")
    print(f"instructions per step, from {args.steps} and {2 * args.steps}-step runs")
    print(f"{'row':>10} {'this':>14} {'baseline':>14} {'baseline/this':>14}")
    for r in rows:
        got = {k: per_step(builds[k], pythons[k], r, args.steps) for k in builds}
        ratio = got["baseline"] / got["this"]
        print(f"{r:>10} {got['this']:14,.0f} {got['baseline']:14,.0f} {ratio:14.4f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
