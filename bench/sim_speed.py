"""Simulator speed: control steps per second for the standard configuration.

40 pucks, 2 colours, 4 robots.  For each camera it runs robots that only
wander (VFH+ towards a random direction each step, as PU_SCAN does) and, with
the projected camera, the whole trial loop with CACHECONS.  It prints steps
per second with a breakdown into physics, camera, perception and the rest
(behaviours and the loop), with the part of physics spent inside pybullet's
own physics steps ("bullet": driving the robots and ``stepSimulation``; the
rest of physics is reading the state back and checking the invariants), and a
reference workload timed in the same run, so that figures compare across
machines: "ref units" is steps/s times the reference's milliseconds.

The "trial loop" rows are the whole ``run_trial`` loop of ``configs/standard.yaml``
(CACHECONS, recording every 100 steps), as its summary's steps/s counts it
(without building the platform, ``setup_s``, about 0.2 s): over the first
``--steps`` (3000), which are mostly the sorting itself (clusters form by
step 600-800, and scattered pucks make more blobs to perceive), and over
``--trial-steps`` (20,000, the length of the acceptance trials), which is
mostly what a trial does once sorted.  Speed is judged as a ratio, side by
side: against the authors' Java simulator, whose simulation loop runs about
142 steps/s for one trial on this kind of machine (REFERENCE section 9; the
"x orig" column divides by it), and against an earlier build of this code
(``bench/ab_speed.py BASELINE_DIR`` runs this bench in both, alternating).

Each row is run ``--repeats`` times (the same seed, so the same work) and
shows the fastest run, as timeit does, with the median beside it: the machines
are shared, and other work only ever slows a run down.

Run:  python bench/sim_speed.py [--steps N] [--repeats R]
"""

from __future__ import annotations

import argparse
import logging
import time

import cv2
import numpy as np

from behaviours import BehaviourContext, make_behaviour
from behaviours.movement import wander_angle
from behaviours.vfh import VFHPlus, obstacle_label_set
from platforms.pybullet_sim import PyBulletSim

ORIGINAL_STEPS_PER_S = 142.0
"""The original simulator's loop, one trial alone (REFERENCE section 9)."""


class Wander:
    """The stub behaviour: wander with VFH+ (what PU_SCAN does every step)."""

    def __init__(self) -> None:
        self.vfh = VFHPlus()
        self.labels = obstacle_label_set(pucks=True)

    def step(self, obs, rng):
        return self.vfh.steer(obs.local_map.grid, wander_angle(rng), obstacle_labels=self.labels)


def reference_ms(repeats: int = 5) -> float:
    """A fixed CPU workload (numpy and Python), best of ``repeats``, in ms."""
    rng = np.random.default_rng(0)
    a = rng.random((200, 200))
    best = np.inf
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(20):
            b = a @ a
            np.sort(b, axis=1)
        s = 0
        for i in range(200_000):
            s += i * i % 7
        best = min(best, time.perf_counter() - t)
    return best * 1e3


def run(camera: str, behaviour: str, steps: int, seed: int = 0) -> dict:
    sim = PyBulletSim(n_robots=4, n_pucks=40, n_colours=2, camera=camera, seed=seed)
    if behaviour == "wander":
        bs = [Wander() for _ in range(4)]
    else:
        bs = [
            make_behaviour(behaviour, context=BehaviourContext(sim.colours, robot_index=i))
            for i in range(4)
        ]
    rngs = [np.random.default_rng([seed, i]) for i in range(4)]
    warm = min(50, steps // 10)
    for _ in range(warm):
        obs = sim.observe_all()
        for i, b in enumerate(bs):
            sim.act(i, b.step(obs[i], rngs[i]))
        sim.step()
    for k in sim.timings:
        sim.timings[k] = 0.0
    bullet0 = sim.world.bullet_seconds
    t0 = time.perf_counter()
    for _ in range(steps):
        obs = sim.observe_all()
        for i, b in enumerate(bs):
            sim.act(i, b.step(obs[i], rngs[i]))
        sim.step()
    wall = time.perf_counter() - t0
    faults = sim.faults.total
    bullet = (sim.world.bullet_seconds - bullet0) / steps * 1e3
    sim.close()
    per = {k: v / steps * 1e3 for k, v in sim.timings.items()}
    per["rest"] = wall / steps * 1e3 - sum(per.values())
    return {"steps_per_s": steps / wall, "ms": per, "bullet_ms": bullet, "faults": faults}


def run_trial_loop(steps: int) -> dict:
    """The whole trial loop of ``configs/standard.yaml``, recording every 100 steps."""
    import tempfile
    from pathlib import Path

    from tools.config import load_config
    from tools.trial import run_trial

    cfg = load_config(
        Path(__file__).resolve().parents[1] / "configs" / "standard.yaml",
        overrides={"steps": steps, "outputs.snapshots": [], "outputs.progress": False},
    )
    with tempfile.TemporaryDirectory() as d:
        res = run_trial(cfg, Path(d) / "t", progress=False)
    s = res.summary
    per = {k: v / steps * 1e3 for k, v in s["timings_s"].items()}
    # The loop's time, as steps_per_s counts it (without building the platform).
    per["rest"] = (s["wall_time_s"] - s["setup_s"]) / steps * 1e3 - sum(per.values())
    return {
        "steps_per_s": s["steps_per_s"],
        "ms": per,
        "bullet_ms": None,  # (the trial's summary does not split its physics time)
        "faults": sum(s["faults"].values()),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=3000, help="steps for the projected camera")
    ap.add_argument("--trial-steps", type=int, default=20000, help="steps of the long trial row")
    ap.add_argument("--rendered-steps", type=int, default=300)
    ap.add_argument("--repeats", type=int, default=3, help="runs per row; the fastest is shown")
    args = ap.parse_args()
    logging.getLogger("platforms.pybullet_sim").setLevel(logging.ERROR)
    # As run_trial does: OpenCV's thread pool costs more than it saves on 160x120
    # images (connectedComponents about 95 us per step with 2 threads, 35 us with 1).
    cv2.setNumThreads(1)
    ref = reference_ms()
    print(f"reference workload: {ref:.1f} ms (best of 5)")
    print(
        f"{'camera':>10} {'behaviour':>10} {'steps/s':>8} {'median':>7} {'x orig':>7} "
        f"{'ref units':>9} | {'physics':>8} {'(bullet)':>8} {'camera':>8} {'percept':>8} "
        f"{'rest':>8} ms/step | faults"
    )
    for camera, behaviour, steps in (
        ("projected", "wander", args.steps),
        ("projected", "cachecons", args.steps),
        ("projected", "trial loop", args.steps),
        ("projected", "trial loop", args.trial_steps),
        ("rendered", "wander", args.rendered_steps),
        ("rendered", "cachecons", args.rendered_steps),
    ):
        runs = [
            run_trial_loop(steps) if behaviour == "trial loop" else run(camera, behaviour, steps)
            for _ in range(max(1, args.repeats))
        ]
        if behaviour == "trial loop":
            behaviour = f"trial {steps // 1000}k" if steps % 1000 == 0 else f"trial {steps}"
        r = max(runs, key=lambda x: x["steps_per_s"])
        median = float(np.median([x["steps_per_s"] for x in runs]))
        m = r["ms"]
        bullet = "-" if r["bullet_ms"] is None else f"{r['bullet_ms']:.3f}"
        print(
            f"{camera:>10} {behaviour:>10} {r['steps_per_s']:8.0f} {median:7.0f} "
            f"{r['steps_per_s'] / ORIGINAL_STEPS_PER_S:7.1f} "
            f"{r['steps_per_s'] * ref / 1000:9.1f} | "
            f"{m['physics']:8.3f} {bullet:>8} {m['camera']:8.3f} {m['perception']:8.3f} "
            f"{m['rest']:8.3f}"
            f"         | {sum(x['faults'] for x in runs)}"
        )


if __name__ == "__main__":
    main()
