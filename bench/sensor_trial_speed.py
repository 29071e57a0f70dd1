"""Sensor model in trials: steps per second of the rendered camera with ``sensor: srv1``
beside ``sensor: none``, side by side in one run.

Both run the whole trial loop of ``configs/standard.yaml`` (CACHECONS, 40
pucks of 2 colours, 4 robots, seed 0) with the rendered camera for
``--steps`` steps: ``none`` with the sim palette, ``srv1`` with the srv1
palette, as each is meant to be used.  The two alternate, ``--repeats``
times each, so that other work on the machine slows both alike; each figure
is the fastest run (other work only ever slows a run down), with the median
beside it, as the trial's summary counts steps/s (without building the
platform).  The per-step breakdown (camera, perception, the rest) is the
fastest run's.  The target: the sensor costs at most 1.3x the clean
render's time per step.

Run:  python bench/sensor_trial_speed.py [--steps N] [--repeats R]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from tools.config import load_config
from tools.trial import run_trial

ROOT = Path(__file__).resolve().parents[1]
CASES = {"none": "sim", "srv1": "srv1"}
"""Each sensor, and the palette it runs with."""
TARGET = 1.3
"""The most time per step the sensor may cost, against the clean render's."""


def _run(sensor: str, steps: int, out: Path) -> dict:
    cfg = load_config(
        ROOT / "configs" / "standard.yaml",
        overrides={
            "camera.type": "rendered",
            "camera.sensor": sensor,
            "platform.params": {"palette": CASES[sensor]},
            "steps": steps,
            "outputs.progress": False,
            "outputs.snapshots": [],
        },
    )
    return run_trial(cfg, out).summary


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=300)
    p.add_argument("--repeats", type=int, default=3)
    args = p.parse_args()
    runs: dict[str, list[dict]] = {s: [] for s in CASES}
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.repeats):
            for sensor in CASES:
                runs[sensor].append(_run(sensor, args.steps, Path(tmp) / f"{sensor}_{k}"))
    print(f"{args.steps} steps, best of {args.repeats} (median), alternating")
    print(f"{'sensor':>7} {'steps/s':>16} {'physics':>8} {'camera':>8} {'percep':>8} {'rest':>8}")
    best = {}
    for sensor, summaries in runs.items():
        rates = [s["steps_per_s"] for s in summaries]
        fastest = summaries[int(np.argmax(rates))]
        best[sensor] = max(rates)
        ms = {k: 1000.0 * v / args.steps for k, v in fastest["timings_s"].items()}
        rest = 1000.0 / max(rates) - sum(ms.values())
        print(
            f"{sensor:>7} {max(rates):7.1f} ({np.median(rates):6.1f}) {ms['physics']:8.2f} "
            f"{ms['camera']:8.2f} {ms['perception']:8.2f} {rest:8.2f}  ms/step"
        )
    ratio = best["none"] / best["srv1"]
    verdict = "within" if ratio <= TARGET else "over"
    print(f"srv1 costs {ratio:.2f}x the clean render's time per step ({verdict} {TARGET}x)")


if __name__ == "__main__":
    main()
