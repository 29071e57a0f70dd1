"""Learning-environment speed: environment steps per second against the trial loop, in one run.

Three loops over the same world (the standard configuration unless told
otherwise: 4 robots, 40 pucks, 2 colours, the projected camera), alternating,
each timed over its steps only (not the platform's setup):

* ``trial``: ``run_trial`` with CACHECONS (its loop's steps/s, recording every
  100 steps as a trial does);
* ``env+policy``: :class:`tools.rl.SortingParallelEnv` driven by
  ``behaviour_policy(env, "cachecons")``, the same work plus the environment's
  observations, reward and infos;
* ``env``: the same environment with constant actions (what a learner with a
  cheap policy pays per step).

It prints steps/s for each (the best of ``--repeats``: the host is shared and
noisy) and ``env+policy / trial``; the target is at least 0.8.  OpenCV runs
single-threaded in all three, as ``run_trial`` makes it for its trials (on a
loaded host, OpenCV's thread pool can borrow a core that a trial would not
get, which would favour the environment).

    python bench/env_speed.py [--steps 2000] [--repeats 3] [--camera projected]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from tools.config import config_from_dict  # noqa: E402
from tools.rl import SortingParallelEnv, behaviour_policy  # noqa: E402
from tools.trial import run_trial  # noqa: E402

TARGET = 0.8


def trial_speed(world: dict, steps: int, seed: int) -> float:
    cfg = config_from_dict(
        {
            **world,
            "steps": steps,
            "seed": seed,
            "behaviour": {"name": "cachecons"},
            "outputs": {"progress": False, "trace_every": 0},
        }
    )
    with tempfile.TemporaryDirectory() as out:
        return float(run_trial(cfg, out, progress=False).summary["steps_per_s"])


def env_speed(world: dict, steps: int, seed: int, *, policy: bool) -> float:
    env = SortingParallelEnv(**world, max_steps=steps)
    try:
        pol = behaviour_policy(env, "cachecons") if policy else None
        still = {a: np.array([0.5, 0.2]) for a in env.possible_agents}
        obs, infos = env.reset(seed=seed)
        t0 = time.perf_counter()
        while env.agents:
            actions = pol(obs, infos) if pol is not None else still
            obs, _, _, _, infos = env.step(actions)
        return steps / (time.perf_counter() - t0)
    finally:
        env.close()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=2000, help="steps per run (default 2000)")
    ap.add_argument("--repeats", type=int, default=3, help="alternating runs of each (best kept)")
    ap.add_argument("--camera", choices=("projected", "rendered"), default="projected")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    cv2.setNumThreads(1)
    world = {"camera": {"type": args.camera}}
    best = {"trial": 0.0, "env+policy": 0.0, "env": 0.0}
    for k in range(args.repeats):
        runs = {
            "trial": lambda: trial_speed(world, args.steps, args.seed),
            "env+policy": lambda: env_speed(world, args.steps, args.seed, policy=True),
            "env": lambda: env_speed(world, args.steps, args.seed, policy=False),
        }
        order = list(runs) if k % 2 == 0 else list(reversed(runs))
        for name in order:
            speed = runs[name]()
            best[name] = max(best[name], speed)
            print(f"  run {k + 1} {name:>10}: {speed:7.1f} steps/s", flush=True)
    ratio = best["env+policy"] / best["trial"]
    print(f"camera {args.camera}, {args.steps} steps, best of {args.repeats}:")
    for name, speed in best.items():
        print(f"  {name:>10}: {speed:7.1f} steps/s")
    verdict = "meets" if ratio >= TARGET else "misses"
    print(f"env+policy / trial = {ratio:.3f} ({verdict} the target {TARGET})")
    print(f"env / trial = {best['env'] / best['trial']:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
