"""Sorting quality: do the behaviours sort like the paper's?

Runs the acceptance trials with the projected camera, seeds 0-4 and
20,000 steps (two trials at a time), and prints STC and TWC per seed with
medians, then checks:

* CACHECONS standard: median STC <= 1,000 and median TWC >= 0.99;
* PROBSEEK: median TWC in 0.6-0.95, and an STC larger than CACHECONS on every seed;
* BHD with 1 colour: a lower TWC than PROBSEEK with 1 colour;
* CACHECONS with 8 colours: still reaches 50 %;
* the rendered camera: CACHECONS standard reaches 50 % within 5,000 steps on seed 0.

For reference, the authors' original simulator run here at the standard
configuration for 20,000 steps gave: CacheCons STC 500-600, TWC 0.998;
ProbSeek STC 4400-4900, TWC 0.72-0.86 (final PC 82-95 %); BHD (2 colours)
STC 8000-11900, TWC 0.39-0.45.

Run:  python bench/sorting_quality.py [--steps 20000] [--seeds 5] [--jobs 2]
"""

from __future__ import annotations

import argparse
import json
import logging
import statistics
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
CONDITIONS = {
    "cachecons": "standard.yaml",
    "probseek": "probseek.yaml",
    "bhd_1colour": "bhd_1colour.yaml",
    "probseek_1colour": "probseek_1colour.yaml",
    "cachecons_8colours": "cachecons_8colours.yaml",
}


def one(args: tuple[str, int, int, str]) -> dict:
    cond, seed, steps, camera = args
    logging.getLogger("platforms.pybullet_sim").setLevel(logging.ERROR)
    from tools.config import load_config
    from tools.trial import run_trial

    name = CONDITIONS[cond]
    cfg = load_config(
        REPO / "configs" / name,
        overrides={
            "steps": steps,
            "seed": seed,
            "camera.type": camera,
            "outputs.snapshots": [],
            "outputs.progress": False,
        },
    )
    with tempfile.TemporaryDirectory() as d:
        res = run_trial(cfg, Path(d) / "trial", progress=False)
    s = res.summary
    return {
        "cond": cond,
        "seed": seed,
        "camera": camera,
        "stc": s["stc"],
        "twc": s["twc"],
        "final_pc": s["final_pc"],
        "steps_per_s": s["steps_per_s"],
        "faults": s["faults"],
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20_000)
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--rendered-steps", type=int, default=5_000)
    ap.add_argument("--json", metavar="OUT", help="also write the results as JSON")
    args = ap.parse_args()
    jobs = [(c, s, args.steps, "projected") for c in CONDITIONS for s in range(args.seeds)]
    jobs.append(("cachecons", 0, args.rendered_steps, "rendered"))
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.jobs) as ex:
        results = list(ex.map(one, jobs))
    wall = time.perf_counter() - t0
    by: dict[str, list[dict]] = {}
    for r in results:
        if r["camera"] == "projected":
            by.setdefault(r["cond"], []).append(r)
    print(f"{args.seeds} seeds, {args.steps} steps, projected camera ({wall / 60:.1f} min)")
    print("STC -1: 50 % never reached within the trial")
    print(
        f"{'condition':>20} | {'STC per seed':>36} | {'med STC':>7} | "
        f"{'TWC per seed':>34} | {'med TWC':>7} | final PC"
    )
    for c, rs in by.items():
        rs.sort(key=lambda r: r["seed"])
        stc = [r["stc"] for r in rs]
        twc = [r["twc"] for r in rs]
        # -1 means 50 % was never reached: it ranks above every step count.
        med_stc = statistics.median(v if v >= 0 else float("inf") for v in stc)
        med_txt = "never" if med_stc == float("inf") else f"{med_stc:.0f}"
        print(
            f"{c:>20} | {' '.join(f'{v:6d}' for v in stc):>36} | {med_txt:>7} | "
            f"{' '.join(f'{v:6.3f}' for v in twc):>34} | {statistics.median(twc):7.3f} | "
            f"{' '.join(str(round(r['final_pc'])) for r in rs)}"
        )
    rend = next(r for r in results if r["camera"] == "rendered")
    print(
        f"rendered camera, CACHECONS seed 0, {args.rendered_steps} steps: STC {rend['stc']}, "
        f"final PC {rend['final_pc']:.1f} %, {rend['steps_per_s']} steps/s"
    )
    faults = sum(sum(r["faults"].values()) for r in results)

    def med(c: str, k: str) -> float:
        return statistics.median(r[k] for r in by[c])

    def stc_or_inf(r: dict) -> float:
        return r["stc"] if r["stc"] >= 0 else float("inf")

    cc = {r["seed"]: r for r in by["cachecons"]}
    checks = [
        ("CACHECONS median STC <= 1000", 0 <= med("cachecons", "stc") <= 1000),
        ("CACHECONS median TWC >= 0.99", med("cachecons", "twc") >= 0.99),
        ("PROBSEEK median TWC in 0.6-0.95", 0.6 <= med("probseek", "twc") <= 0.95),
        (
            "PROBSEEK STC > CACHECONS STC on every seed",
            all(stc_or_inf(r) > stc_or_inf(cc[r["seed"]]) for r in by["probseek"]),
        ),
        (
            "BHD (1 colour) TWC < PROBSEEK (1 colour) TWC",
            med("bhd_1colour", "twc") < med("probseek_1colour", "twc"),
        ),
        ("CACHECONS 8 colours reaches 50 %", all(r["stc"] >= 0 for r in by["cachecons_8colours"])),
        ("rendered CACHECONS reaches 50 % within 5000 steps", 0 <= rend["stc"] <= 5000),
        ("no invariant faults", faults == 0),
    ]
    for name, ok in checks:
        print(f"  [{'ok' if ok else 'FAIL'}] {name}")
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1))
    return 0 if all(ok for _, ok in checks) else 1


if __name__ == "__main__":
    sys.exit(main())
