"""Train PPO to sort, then compare it with random actions and CACHECONS on unseen seeds.

The task is small: 2 robots, 10 pucks of one colour, an arena half the paper's
width (0.935 m), the paper's projected camera.  One PPO policy (stable-baselines3,
CPU, its default hyperparameters except ``n_steps``) drives both robots with
shared weights: every robot of ``--worlds`` worlds is one slot of the learner's
batch (:class:`tools.rl.sb3.RobotsVecEnv`).  Training episodes are 500 steps
and use seeds from 10000 up; the evaluation uses seeds 0..19, which the
training never saw, with ``--eval-steps``-step episodes, for three policies:

* ``ppo``: the learned policy (deterministic actions);
* ``random``: uniform random actions;
* ``cachecons``: the paper's method, through ``tools.rl.behaviour_policy``.

It writes to ``--out``: ``results.md`` (the command, the task, the training's
numbers, and the mean and 95 % CI of STC and TWC per policy), ``pc.png`` (PC
against step, mean and a +-1.96 SE band, beside the training curve),
``episodes.csv`` (one row per evaluated episode) and ``training.csv``.  The
model goes to ``--model`` (not committed).

    pip install '.[rl]'
    python examples/train_ppo.py --out docs/results/rl [--timesteps 300000]

Nothing here is tuned to make a result look good.
"""

from __future__ import annotations

import argparse
import csv
import os
import platform
import shlex
import sys
import time
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

TASK = {
    "robots": {"count": 2},
    "pucks": {"count": 10, "colours": 1},
    "arena": {"scale": 0.5},
}
TRAIN_MAX_STEPS = 500
TRAIN_SEED_BASE = 10_000
POLICIES = ("ppo", "random", "cachecons")


def train(args: argparse.Namespace):
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecMonitor

    from tools.rl.sb3 import RobotsVecEnv

    torch.set_num_threads(1)
    venv = VecMonitor(
        RobotsVecEnv(args.worlds, seed_base=TRAIN_SEED_BASE, **TASK, max_steps=TRAIN_MAX_STEPS)
    )
    model = PPO("MultiInputPolicy", venv, n_steps=512, seed=args.seed, device="cpu", verbose=0)
    curve: list[tuple[int, float, int]] = []

    class Curve(BaseCallback):
        """Mean episode return (= (final PC - first PC) / 100) after each rollout."""

        def _on_step(self) -> bool:
            return True

        def _on_rollout_end(self) -> None:
            buf = self.model.ep_info_buffer
            if buf:
                curve.append((self.num_timesteps, float(np.mean([e["r"] for e in buf])), len(buf)))

    t0 = time.perf_counter()
    model.learn(args.timesteps, callback=Curve())
    wall = time.perf_counter() - t0
    venv.close()
    return model, curve, wall


class LearnedPolicy:
    """The PPO model acting for every agent from its own observation."""

    def __init__(self, model, agents):
        self.model, self.agents = model, list(agents)

    def __call__(self, observations, infos):
        live = [a for a in self.agents if a in observations]
        batch = {k: np.stack([observations[a][k] for a in live]) for k in observations[live[0]]}
        actions, _ = self.model.predict(batch, deterministic=True)
        return {a: np.asarray(actions[i], np.float64) for i, a in enumerate(live)}


def evaluate(model, args: argparse.Namespace):
    from tqdm import tqdm

    from tools.rl import SortingParallelEnv, behaviour_policy
    from tools.rl.evaluate import RandomPolicy, run_episode

    env = SortingParallelEnv(**TASK, max_steps=args.eval_steps)
    makers = {
        "ppo": lambda: LearnedPolicy(model, env.possible_agents),
        "random": lambda: RandomPolicy(env),
        "cachecons": lambda: behaviour_policy(env, "cachecons"),
    }
    episodes = {}
    bar = tqdm(total=len(POLICIES) * args.eval_seeds, unit="episode", desc="evaluation")
    for name in POLICIES:
        policy = makers[name]()
        episodes[name] = []
        for seed in range(args.eval_seeds):
            episodes[name].append(run_episode(env, policy, seed, every=10))
            bar.update(1)
    bar.close()
    env.close()
    return episodes


def write_results(args, argv, curve, wall, episodes) -> None:
    """Write the episodes and the training curve (CSV), the figure and results.md."""
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    _write_tables(out, curve, episodes)
    _plot(out, curve, episodes)
    (out / "results.md").write_text("\n".join(_results_lines(args, argv, wall, episodes)))
    print((out / "results.md").read_text())


def _write_tables(out: Path, curve, episodes) -> None:
    """episodes.csv (one row per policy and seed) and training.csv (the curve)."""
    with open(out / "episodes.csv", "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["policy", "seed", "stc", "twc", "first_pc", "final_pc"])
        for name, eps in episodes.items():
            for e in eps:
                w.writerow(
                    [name, e.seed, e.stc, f"{e.twc:.6f}", f"{e.pc[0]:.4f}", f"{e.pc[-1]:.4f}"]
                )
    with open(out / "training.csv", "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["timesteps", "mean_episode_return", "episodes_in_window"])
        w.writerows([[t, f"{r:.6f}", n] for t, r, n in curve])


def _plot(out: Path, curve, episodes) -> None:
    """pc.png: PC against step per policy (mean, 1.96 SE) beside the training curve."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = {"ppo": "tab:blue", "random": "tab:grey", "cachecons": "tab:red"}
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    for name, eps in episodes.items():
        steps = eps[0].steps
        pcs = np.stack([e.pc for e in eps])
        mean = pcs.mean(axis=0)
        se = pcs.std(axis=0, ddof=1) / np.sqrt(len(eps)) if len(eps) > 1 else 0 * mean
        ax.plot(steps, mean, color=colours[name], label=f"{name} (n={len(eps)})")
        ax.fill_between(steps, mean - 1.96 * se, mean + 1.96 * se, color=colours[name], alpha=0.2)
    ax.set_xlabel("step")
    ax.set_ylabel("percentage completion (%)")
    ax.set_ylim(0, 102)
    ax.set_title("Evaluation on unseen seeds: mean, ±1.96 SE")
    ax.legend(loc="lower right")
    if curve:
        t, r, _ = zip(*curve, strict=True)
        ax2.plot(np.array(t) / 1000, r, color=colours["ppo"], marker="o", ms=3)
    ax2.axhline(0, color="k", lw=0.5)
    ax2.set_xlabel("training transitions (thousands; one per robot and step)")
    ax2.set_ylabel("mean episode return = ΔPC / 100")
    ax2.set_title(f"PPO training ({TRAIN_MAX_STEPS}-step episodes)")
    fig.tight_layout()
    fig.savefig(out / "pc.png", dpi=110)
    plt.close(fig)


def _results_lines(args, argv, wall, episodes) -> list[str]:
    """The lines of results.md: the command, the task and the results table."""
    from tools.experiments.report import describe

    n_steps = args.eval_steps
    lines = [
        "# A learned sorting policy beside CACHECONS",
        "",
        "Made by this command, from the repository root:",
        "",
        "```sh",
        shlex.join(["python", "examples/train_ppo.py", *argv]),
        "```",
        "",
        "## Task",
        "",
        f"- World: {TASK['robots']['count']} robots, {TASK['pucks']['count']} pucks of "
        f"{TASK['pucks']['colours']} colour, arena scale {TASK['arena']['scale']} "
        "(0.935 m wide), projected camera; the observation is each robot's local map "
        "(32 x 20 cells of 2 cm), what it carries and its pose (`docs/rl.md`).",
        f"- Training: PPO (stable-baselines3, `MultiInputPolicy`, defaults but "
        f"`n_steps=512`), seed {args.seed}, {args.timesteps} transitions from "
        f"{args.worlds} worlds ({args.worlds * TASK['robots']['count']} robot slots), "
        f"{TRAIN_MAX_STEPS}-step episodes, seeds from {TRAIN_SEED_BASE}.",
        f"- Training took {wall / 60:.1f} min ({args.timesteps / wall:.0f} transitions/s) on "
        f"this machine ({platform.machine()}, {os.cpu_count()} cores, shared), with one "
        "torch thread.",
        f"- Evaluation: seeds 0..{args.eval_seeds - 1} (never used in training), "
        f"{n_steps}-step episodes, PC recorded every 10 steps; the same seeds for every "
        "policy, so the starting layouts are paired.",
        "",
        "## Results",
        "",
        f"STC is the first recorded step with PC >= 50 %; an episode that never got "
        f"there counts as {n_steps} steps (censored) and is counted in the last column. "
        "CI: the 95 % t interval of the mean.",
        "",
        "| policy | STC mean | STC 95 % CI | TWC mean | TWC 95 % CI | final PC mean | censored |",
        "|---|---:|---|---:|---|---:|---:|",
    ]
    for name, eps in episodes.items():
        stc = [e.stc if e.stc >= 0 else n_steps for e in eps]
        d_s, d_t = describe(stc), describe([e.twc for e in eps])
        final = float(np.mean([e.pc[-1] for e in eps]))
        censored = sum(e.stc < 0 for e in eps)
        lines.append(
            f"| {name} | {d_s['mean']:.0f} | {d_s['ci_low']:.0f} to {d_s['ci_high']:.0f} | "
            f"{d_t['mean']:.3f} | {d_t['ci_low']:.3f} to {d_t['ci_high']:.3f} | "
            f"{final:.1f} | {censored} of {len(eps)} |"
        )
    lines += ["", "![PC against step, and the training curve](pc.png)", ""]
    return lines


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="docs/results/rl", help="results directory")
    ap.add_argument("--model", default="runs/rl/ppo_sorting.zip", help="where the model goes")
    ap.add_argument("--timesteps", type=int, default=300_000, help="training transitions")
    ap.add_argument("--worlds", type=int, default=2, help="worlds trained side by side")
    ap.add_argument("--seed", type=int, default=0, help="PPO's seed")
    ap.add_argument("--eval-seeds", type=int, default=20, help="evaluation seeds 0..N-1")
    ap.add_argument("--eval-steps", type=int, default=1000, help="steps per evaluation episode")
    args = ap.parse_args(argv)
    model, curve, wall = train(args)
    Path(args.model).parent.mkdir(parents=True, exist_ok=True)
    model.save(args.model)
    episodes = evaluate(model, args)
    write_results(args, argv, curve, wall, episodes)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
