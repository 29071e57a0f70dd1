"""Swarm scaling: speed, memory and where a step's time goes, by swarm size.

Each size is the trial loop as ``cachecons trial`` runs it: CACHECONS (its
default parameters), the projected camera (``--camera rendered`` for the
other), the platform, behaviours and random generators built as
``tools/trial.py`` builds them, and per step ``obs = sim.observe_all()``, every
behaviour's ``step`` and ``act``, then ``sim.step()``.  After ``--warmup``
steps, ``--steps`` steps are timed.  The sizes run in turn, repeated
(``--repeats`` 3: A B C, A B C, A B C), each run on a freshly built platform
with the same seed (so the same work), and the fastest run of each size is
kept, as timeit does: the host is shared, and other work only slows a run.

For each size it prints robots, pucks and arena scale; steps/s and
robot-steps/s (steps/s times robots); the peak memory; and the step's split,
in ms per step and in % of it:

- camera, perception: ``sim.timings`` (drawing or rendering the images, and
  the local maps made from them);
- behaviours: the behaviour loop (every robot's ``step`` and ``act``);
- physics: the platform's step less pybullet itself (setting the drives,
  reading the state back, checking the invariants);
- pybullet: ``stepSimulation`` and the force application
  (``PhysicsWorld.bullet_seconds``);
- rest: the loop less all of these (reading the poses and making the
  observations in ``observe_all``, and the loop itself).

Peak memory is per size: ``ru_maxrss`` is the whole process's peak, so each
size is measured once in a child process (this script with a hidden option)
that imports what the trial needs, builds the size, runs the warm-up and
``--memory-steps`` steps of the loop and reports its ``ru_maxrss``; "imports"
is the child's ``ru_maxrss`` before building anything (0 robots and pucks).

Series and targets, as ratios of figures from the same run:

- crowding: 64 robots against 4, both with 40 pucks in the scale-1 arena.
  Robot-steps/s at 64 at least 2.0x that at 4.
- density: 4, 16 and 64 robots with 10 pucks per robot in arenas of scale 1,
  2 and 4 (the area grows with the robots).  The cost per robot-step (ms) at
  64 at most 1.25x that at 4.
- memory, for each series: peak memory grows at most linearly with robots
  plus pucks.  Going from the imports (0 bodies) through the series' sizes
  in order of robots plus pucks, each step's growth of the peak per added
  robot or puck (MB) is at most 1.25x the largest of the earlier steps'.
  Linear growth keeps it constant (the first step also carries the fixed cost
  of a simulator); faster growth makes it rise.  Sizes that were not run are
  left out; with fewer than 2 sizes left it is not judged.

BLAS and OpenMP run on one thread, as under ``cachecons trial`` and in sweep
workers (``tools.cli.pin_numerical_threads``), unless the environment sets
their thread counts; the header line reports them.

A size that cannot be built prints "not run: <error>", and the targets that
need it say so.  ``--sizes R:P:S,...`` replaces the sizes of the one series
named with ``--series`` (its targets then compare its last size against its
first).  ``--json PATH`` writes every figure, so that documents can be remade.

Run:  python bench/scale.py [--series crowding,density] [--steps 500] [--warmup 100]
          [--repeats 3] [--camera projected|rendered] [--memory-steps 100]
          [--sizes R:P:S,...] [--json PATH]
"""

from __future__ import annotations

import argparse
import itertools
import json
import logging
import os
import resource
import statistics
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tools.cli import pin_numerical_threads

pin_numerical_threads()  # before numpy loads, as the cachecons command does

import cv2  # noqa: E402

from tools.config import ConfigError, TrialConfig, config_from_dict  # noqa: E402
from tools.experiments.worker import THREAD_ENV  # noqa: E402
from tools.trial import (  # noqa: E402
    fault_counts,
    make_behaviours,
    make_platform_for,
    trial_generators,
)

MEMORY_GROWTH_LIMIT = 1.25
"""Largest allowed rise of the peak's growth per added robot or puck, step to step."""

METRIC_NAMES = {"robot_steps_per_s": "robot-steps/s", "ms_per_robot_step": "ms per robot-step"}
SPLIT = ("camera", "perception", "behaviours", "physics", "pybullet", "rest")
CHILD_TAG = "SCALE_MEMORY "
"""Prefix of the memory child's result line (pybullet writes its own lines to stdout)."""


@dataclass(frozen=True)
class Size:
    """One swarm size: robots and pucks (2 colours) in an arena of ``scale``."""

    robots: int
    pucks: int
    scale: float

    @property
    def bodies(self) -> int:
        return self.robots + self.pucks

    @property
    def key(self) -> str:
        return f"{self.robots}:{self.pucks}:{self.scale:g}"

    def describe(self) -> str:
        return f"{self.robots} robots, {self.pucks} pucks, scale {self.scale:g}"


@dataclass(frozen=True)
class Series:
    """Sizes run side by side, and the speed target comparing the last with the first."""

    name: str
    sizes: tuple[Size, ...]
    metric: str  # "robot_steps_per_s" or "ms_per_robot_step"
    op: str  # ">=" or "<="
    limit: float


SERIES = {
    "crowding": Series(
        "crowding", (Size(4, 40, 1.0), Size(64, 40, 1.0)), "robot_steps_per_s", ">=", 2.0
    ),
    "density": Series(
        "density",
        (Size(4, 40, 1.0), Size(16, 160, 2.0), Size(64, 640, 4.0)),
        "ms_per_robot_step",
        "<=",
        1.25,
    ),
}


def parse_sizes(text: str) -> tuple[Size, ...]:
    """``"4:40:1,16:40:1"`` as sizes (robots:pucks:scale)."""
    sizes = []
    for item in text.split(","):
        parts = item.strip().split(":")
        if len(parts) != 3:
            raise argparse.ArgumentTypeError(f"--sizes: {item!r} is not robots:pucks:scale")
        try:
            sizes.append(Size(int(parts[0]), int(parts[1]), float(parts[2])))
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"--sizes: {item!r} is not robots:pucks:scale"
            ) from None
    return tuple(sizes)


def trial_config(size: Size, camera: str, seed: int) -> TrialConfig:
    """The config of a trial of ``size``, otherwise the defaults (CACHECONS)."""
    return config_from_dict(
        {
            "robots": {"count": size.robots},
            "pucks": {"count": size.pucks, "colours": 2},
            "arena": {"scale": size.scale},
            "camera": {"type": camera},
            "seed": seed,
        },
        source="bench/scale.py",
    )


def build(cfg: TrialConfig) -> tuple[Any, list, list]:
    """The platform, behaviours and generators of ``cfg``, as ``tools/trial.py`` makes them.

    Raises ConfigError when the platform refuses the size."""
    rngs, _ = trial_generators(cfg.seed, cfg.robots.count)
    behaviours = make_behaviours(cfg)
    return make_platform_for(cfg), behaviours, rngs


def run_steps(sim: Any, behaviours: list, rngs: list, steps: int) -> float:
    """Run ``steps`` steps of the trial loop; the seconds spent in the behaviour loop."""
    clock = time.perf_counter
    in_behaviours = 0.0
    for _ in range(steps):
        obs = sim.observe_all()
        t = clock()
        for i, b in enumerate(behaviours):
            sim.act(i, b.step(obs[i], rngs[i]))
        in_behaviours += clock() - t
        sim.step()
    return in_behaviours


def time_size(size: Size, *, camera: str, steps: int, warmup: int, seed: int) -> dict:
    """One timed run of ``size``: steps/s, the split (ms per step), build time, faults."""
    t_build = time.perf_counter()
    try:
        sim, behaviours, rngs = build(trial_config(size, camera, seed))
    except ConfigError as e:
        return {"error": str(e)}
    build_s = time.perf_counter() - t_build
    try:
        run_steps(sim, behaviours, rngs, warmup)
        timings0 = dict(sim.timings)
        bullet0 = sim.world.bullet_seconds
        faults0 = sum(fault_counts(sim).values())
        t0 = time.perf_counter()
        in_behaviours = run_steps(sim, behaviours, rngs, steps)
        wall = time.perf_counter() - t0
        d = {k: sim.timings[k] - timings0[k] for k in ("camera", "perception", "physics")}
        bullet = sim.world.bullet_seconds - bullet0
        faults = sum(fault_counts(sim).values()) - faults0
    finally:
        sim.close()
    split_s = {
        "camera": d["camera"],
        "perception": d["perception"],
        "behaviours": in_behaviours,
        "physics": d["physics"] - bullet,
        "pybullet": bullet,
    }
    split_s["rest"] = wall - sum(split_s.values())
    return {
        "steps_per_s": steps / wall,
        "robot_steps_per_s": steps * size.robots / wall,
        "ms_per_step": wall / steps * 1e3,
        "ms_per_robot_step": wall / (steps * size.robots) * 1e3,
        "split_ms": {k: v / steps * 1e3 for k, v in split_s.items()},
        "split_pct": {k: 100 * v / wall for k, v in split_s.items()},
        "build_s": build_s,
        "faults": faults,
    }


def thread_limits() -> dict[str, str]:
    """The environment's limits on numerical libraries' thread pools (those set)."""
    return {k: os.environ[k] for k in THREAD_ENV if k in os.environ}


def _max_rss_mb() -> float:
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return rss / 2**20 if sys.platform == "darwin" else rss / 2**10  # bytes there, KiB here


def memory_child(size: Size, *, camera: str, warmup: int, steps: int, seed: int) -> None:
    """In the child process: build ``size``, run it, print the peak memory (MB)."""
    imports_mb = _max_rss_mb()
    try:
        sim, behaviours, rngs = build(trial_config(size, camera, seed))
    except ConfigError as e:
        print(CHILD_TAG + json.dumps({"error": str(e)}), flush=True)
        return
    try:
        run_steps(sim, behaviours, rngs, warmup + steps)
    finally:
        sim.close()
    out = {"imports_mb": imports_mb, "peak_mb": _max_rss_mb()}
    print(CHILD_TAG + json.dumps(out), flush=True)


def measure_memory(size: Size, args: argparse.Namespace) -> dict:
    """Run the memory child for ``size``: its peak and post-import memory, or an error."""
    cmd = [sys.executable, str(Path(__file__).resolve()), "--memory-child", size.key]
    cmd += ["--camera", args.camera, "--warmup", str(args.warmup), "--seed", str(args.seed)]
    cmd += ["--memory-steps", str(args.memory_steps)]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    for line in proc.stdout.splitlines():
        if line.startswith(CHILD_TAG):
            return json.loads(line[len(CHILD_TAG) :])
    tail = (proc.stderr.strip().splitlines() or ["no output"])[-1]
    return {"error": f"memory child failed (exit {proc.returncode}): {tail}"}


def run_sizes(sizes: list[Size], args: argparse.Namespace) -> dict[str, dict]:
    """Every size, in turn, ``args.repeats`` times; the fastest run of each, with all runs."""
    runs: dict[str, list[dict]] = {s.key: [] for s in sizes}
    for k in range(max(1, args.repeats)):
        for s in sizes:
            if runs[s.key] and "error" in runs[s.key][0]:
                continue  # refused once, refused again
            r = time_size(
                s, camera=args.camera, steps=args.steps, warmup=args.warmup, seed=args.seed
            )
            runs[s.key].append(r)
            what = r.get("error") or f"{r['steps_per_s']:.1f} steps/s"
            print(f"  repeat {k + 1}: {s.describe()}: {what}", file=sys.stderr, flush=True)
    best = {}
    for s in sizes:
        rs = runs[s.key]
        if "error" in rs[0]:
            best[s.key] = {"error": rs[0]["error"]}
            continue
        b = dict(max(rs, key=lambda r: r["steps_per_s"]))
        b["runs_steps_per_s"] = [r["steps_per_s"] for r in rs]
        b["median_steps_per_s"] = statistics.median(b["runs_steps_per_s"])
        best[s.key] = b
    return best


def speed_target(series: Series, best: dict[str, dict]) -> dict:
    """The series' speed target: its last size against its first."""
    first, last = series.sizes[0], series.sizes[-1]
    name = METRIC_NAMES[series.metric]
    out: dict[str, Any] = {
        "series": series.name,
        "what": f"{name} at {last.describe()} / at {first.describe()}",
        "target": f"{series.op} {series.limit:g}x",
    }
    missing = [s.describe() for s in (first, last) if "error" in best[s.key]]
    if missing:
        return out | {"ratio": None, "verdict": "NOT RUN", "why": "; ".join(missing) + " not run"}
    ratio = best[last.key][series.metric] / best[first.key][series.metric]
    ok = ratio >= series.limit if series.op == ">=" else ratio <= series.limit
    return out | {"ratio": ratio, "verdict": "PASS" if ok else "FAIL"}


def memory_target(series: Series, memory: dict[str, dict]) -> dict:
    """The memory criterion over a series' sizes (see the module docstring)."""
    out: dict[str, Any] = {
        "series": series.name,
        "what": "peak memory growth per added robot or puck, step by step from the imports",
        "target": f"each step <= {MEMORY_GROWTH_LIMIT:g}x the largest earlier step",
    }
    missing = [s.describe() for s in series.sizes if "error" in memory[s.key]]
    if missing:
        out["why"] = "judged without " + "; ".join(missing) + " (not run)"
    sizes = sorted(
        (s for s in series.sizes if "error" not in memory[s.key]), key=lambda s: s.bodies
    )
    if len(sizes) < 2:
        return out | {"steps": [], "verdict": "NOT RUN", "why": "; ".join(missing) + " not run"}
    imports_mb = min(memory[s.key]["imports_mb"] for s in sizes)
    points = [("imports", 0, imports_mb)]
    points += [(s.describe(), s.bodies, memory[s.key]["peak_mb"]) for s in sizes]
    steps, worst, ok = [], 0.0, True
    for (_, n0, mb0), (label, n1, mb1) in itertools.pairwise(points):
        if n1 == n0:
            continue  # no bodies added: nothing to divide by
        growth = (mb1 - mb0) / (n1 - n0)
        limit = MEMORY_GROWTH_LIMIT * worst if steps else None
        if limit is not None and growth > limit:
            ok = False
        steps.append({"to": label, "mb_per_body": growth, "limit_mb_per_body": limit})
        worst = max(worst, growth)
    return out | {"steps": steps, "verdict": "PASS" if ok else "FAIL"}


def print_tables(sizes: list[Size], best: dict[str, dict], memory: dict[str, dict]) -> None:
    """The per-size table of speed and memory, and the table of the step's split."""
    print(
        f"{'robots':>6} {'pucks':>5} {'scale':>5} | {'steps/s':>8} {'median':>8} "
        f"{'robot-steps/s':>13} {'ms/robot-step':>13} | {'peak MB':>7} {'imports':>7} | "
        f"{'build s':>7} faults"
    )
    for s in sizes:
        head = f"{s.robots:6d} {s.pucks:5d} {s.scale:5g} | "
        b, m = best[s.key], memory[s.key]
        mem = "   (not run)  " if "error" in m else f"{m['peak_mb']:7.0f} {m['imports_mb']:7.0f}"
        if "error" in b:
            print(head + f"not run: {b['error']}")
            continue
        print(
            head + f"{b['steps_per_s']:8.1f} {b['median_steps_per_s']:8.1f} "
            f"{b['robot_steps_per_s']:13.0f} {b['ms_per_robot_step']:13.4f} | {mem} | "
            f"{b['build_s']:7.2f} {b['faults']}"
        )
    print()
    print(f"{'robots':>6} {'pucks':>5} {'scale':>5} | split of a step, ms (% of the step)")
    print(" " * 19 + "| " + " ".join(f"{k:>14}" for k in (*SPLIT, "total")))
    for s in sizes:
        b = best[s.key]
        head = f"{s.robots:6d} {s.pucks:5d} {s.scale:5g} | "
        if "error" in b:
            print(head + "not run")
            continue
        cells = [f"{b['split_ms'][k]:7.3f} ({b['split_pct'][k]:3.0f}%)" for k in SPLIT]
        cells.append(f"{b['ms_per_step']:7.3f} (100%)")
        print(head + " ".join(f"{c:>14}" for c in cells))


def print_targets(targets: list[dict]) -> None:
    for t in targets:
        if "steps" in t:  # the memory criterion
            print(f"memory ({t['series']}): {t['what']}; target: {t['target']}")
            for st in t["steps"]:
                lim = st["limit_mb_per_body"]
                lim_s = "(first step)" if lim is None else f"(limit {lim:.3f})"
                print(f"    to {st['to']}: {st['mb_per_body']:.3f} MB per body {lim_s}")
            print(f"    {t['verdict']}" + (f": {t['why']}" if "why" in t else ""))
            continue
        ratio = "-" if t["ratio"] is None else f"{t['ratio']:.2f}x"
        why = f" ({t['why']})" if "why" in t else ""
        print(f"{t['series']}: {t['what']}: {ratio} (target {t['target']}) {t['verdict']}{why}")


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--series", default="crowding,density", help="crowding,density")
    ap.add_argument("--sizes", type=parse_sizes, help="R:P:S,...: the one series' sizes instead")
    ap.add_argument("--steps", type=int, default=500, help="timed steps per run (500)")
    ap.add_argument("--warmup", type=int, default=100, help="steps before timing (100)")
    ap.add_argument("--repeats", type=int, default=3, help="runs of each size; fastest kept (3)")
    ap.add_argument("--camera", choices=("projected", "rendered"), default="projected")
    ap.add_argument("--memory-steps", type=int, default=100, help="steps of the memory child")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path, help="write every figure to this JSON file")
    ap.add_argument("--memory-child", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    names = [n.strip() for n in args.series.split(",") if n.strip()]
    for n in names:
        if n not in SERIES:
            ap.error(f"--series: unknown series {n!r} (known: {', '.join(SERIES)})")
    if args.sizes is not None and len(names) != 1:
        ap.error("--sizes replaces the sizes of one series: name exactly one with --series")
    args.series_list = [SERIES[n] for n in names]
    if args.sizes is not None:
        s = args.series_list[0]
        args.series_list = [Series(s.name, args.sizes, s.metric, s.op, s.limit)]
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    # Fault warnings would flood the output; they are counted in the table instead.
    logging.getLogger("platforms.pybullet_sim").setLevel(logging.ERROR)
    cv2.setNumThreads(1)  # as run_trial does
    if args.memory_child is not None:
        (size,) = parse_sizes(args.memory_child)
        memory_child(
            size, camera=args.camera, warmup=args.warmup, steps=args.memory_steps, seed=args.seed
        )
        return 0
    sizes = list(dict.fromkeys(s for series in args.series_list for s in series.sizes))
    load0 = os.getloadavg()[0]
    print(
        f"CACHECONS, {args.camera} camera, seed {args.seed}: {args.steps} steps timed after "
        f"{args.warmup} warm-up steps, fastest of {args.repeats} runs of each size "
        f"(run in turn); {len(os.sched_getaffinity(0))} cores, load average {load0:.2f}"
    )
    limits = thread_limits()
    print(
        "thread pools: "
        + (", ".join(f"{k}={v}" for k, v in limits.items()) or "no limit set (BLAS: every core)")
        + "; OpenCV 1 thread, as run_trial sets"
    )
    print(
        "peak MB: ru_maxrss of a child process that builds the size and runs "
        f"{args.warmup} + {args.memory_steps} steps; imports: that child's before building"
    )
    memory = {s.key: measure_memory(s, args) for s in sizes}
    best = run_sizes(sizes, args)
    print()
    print_tables(sizes, best, memory)
    targets = [speed_target(s, best) for s in args.series_list]
    targets += [memory_target(s, memory) for s in args.series_list]
    print()
    print_targets(targets)
    print(f"load average now {os.getloadavg()[0]:.2f}")
    if args.json is not None:
        write_json(args, sizes, best, memory, targets, load0)
    return 0


def write_json(
    args: argparse.Namespace,
    sizes: list[Size],
    best: dict[str, dict],
    memory: dict[str, dict],
    targets: list[dict],
    load0: float,
) -> None:
    """Every figure of the run, for remaking documents."""
    doc = {
        "settings": {
            "behaviour": "cachecons",
            "camera": args.camera,
            "steps": args.steps,
            "warmup": args.warmup,
            "repeats": args.repeats,
            "memory_steps": args.memory_steps,
            "seed": args.seed,
        },
        "host": {
            "cores": len(os.sched_getaffinity(0)),
            "thread_limits": thread_limits(),
            "load_average_before": load0,
            "load_average_after": os.getloadavg()[0],
        },
        "memory_method": (
            "ru_maxrss (MB) of a child process that builds the size and runs the warm-up "
            "and memory_steps steps; imports_mb is its ru_maxrss before building"
        ),
        "series": {
            s.name: [{"robots": z.robots, "pucks": z.pucks, "scale": z.scale} for z in s.sizes]
            for s in args.series_list
        },
        "sizes": [
            {"robots": s.robots, "pucks": s.pucks, "scale": s.scale}
            | best[s.key]
            | {"memory": memory[s.key]}
            for s in sizes
        ],
        "targets": targets,
    }
    args.json.write_text(json.dumps(doc, indent=2) + "\n")


if __name__ == "__main__":
    sys.exit(main())
