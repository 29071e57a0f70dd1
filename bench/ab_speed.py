"""Side-by-side speed of two builds: this checkout against a baseline checkout.

Runs ``bench/sim_speed.py`` in each checkout, with that checkout's own Python
(its virtual environment), alternating A B A B ..., and prints, for every row,
the fastest steps/s of each build and their ratio.  The host is shared, and
other work only ever slows a run down, so the fastest of alternating runs is
the fairest comparison.

Run:  python bench/ab_speed.py BASELINE_DIR [--pairs 3] [-- sim_speed options]
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
from pathlib import Path

ROW = re.compile(r"^\s*(projected|rendered)\s+(\S+(?: \S+)?)\s+(\d+)\s")


def run_once(checkout: Path, python: Path, extra: list[str]) -> dict[str, float]:
    out = subprocess.run(
        [str(python), "bench/sim_speed.py", "--repeats", "1", *extra],
        cwd=checkout,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    rows = {}
    for line in out.splitlines():
        m = ROW.match(line)
        if m:
            rows[f"{m[1]} {m[2]}"] = float(m[3])
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("baseline", type=Path, help="checkout of the baseline build (with .venv)")
    ap.add_argument("--pairs", type=int, default=3)
    argv = sys.argv[1:]
    cut = argv.index("--") if "--" in argv else len(argv)
    args = ap.parse_args(argv[:cut])
    extra = argv[cut + 1 :]  # options for sim_speed.py
    here = Path(__file__).resolve().parents[1]
    builds = {
        "baseline": (args.baseline.resolve(), args.baseline.resolve() / ".venv" / "bin" / "python"),
        "this": (here, Path(sys.executable)),
    }
    best: dict[str, dict[str, float]] = {"baseline": {}, "this": {}}
    for k in range(args.pairs):
        for name, (checkout, python) in builds.items():
            for row, v in run_once(checkout, python, extra).items():
                best[name][row] = max(v, best[name].get(row, 0.0))
            print(f"pair {k + 1}/{args.pairs}: {name} done", file=sys.stderr)
    print(
        f"{'row':>28} {'baseline':>9} {'this':>9} {'ratio':>6}   (fastest steps/s of {args.pairs})"
    )
    for row, base in best["baseline"].items():
        this = best["this"].get(row, float("nan"))
        print(f"{row:>28} {base:9.0f} {this:9.0f} {this / base:6.3f}")


if __name__ == "__main__":
    main()
