"""``cachecons trial``: run one sorting trial from a YAML config.

The trial loop owns the world side: it builds the platform and one behaviour
per robot, steps them, and records metrics, robot states and cache points
every ``outputs.every`` steps, snapshots at chosen steps and, on request, an
MP4.  Results go to one directory:

``config.yaml``
    the resolved config, with its seed and the package version;
``metrics.csv``
    step, PC, the largest cluster per colour, the cache-point variance per
    colour and its mean, and the invariant fault counts;
``robots.csv``
    step, robot, pose, state, carrying, and its cache points and sizes;
``pucks.csv``
    step, puck, position and colour;
``summary.json``
    final PC, STC, TWC, wall time (``wall_time_s``, of which ``setup_s``
    built the platform), steps/s (of the loop, without the setup), fault
    counts, and whether the trial is complete;
``snapshots/step_NNNNNNN.png`` and ``video.mp4``.

Files are written atomically (a temporary file renamed into place), at least
every ``outputs.flush_every_s`` (5 s) and when the trial ends.  Ctrl-C leaves a consistent partial
result marked incomplete; ``--resume`` continues it: the trial is replayed
deterministically up to the last recorded step (checking that it reproduces
the recorded metrics) and goes on from there.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import io
import json
import logging
import math
import shlex
import signal
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

from behaviours import BehaviourContext, make_behaviour
from platforms import Disturbances, FaultCounting, Platform, make_platform
from tools.config import (
    ConfigError,
    DisturbanceConfig,
    TrialConfig,
    config_changes,
    config_from_dict,
    load_config,
)
from tools.metrics import (
    cache_point_variance,
    percentage_completion,
    steps_to_completion,
    time_weighted_completion,
)
from tools.trace import start_trace
from visionmap.geometry import ARENA_WIDTH_M

log = logging.getLogger(__name__)


def package_version() -> str:
    try:
        return metadata.version("cachecons")
    except metadata.PackageNotFoundError:
        return "unknown"


def _atomic_write(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file renamed into place.

    A failed write (a full disk, say) removes the temporary file and leaves
    the old ``path`` as it was."""
    tmp = path.with_name(path.name + ".tmp")
    try:
        tmp.write_text(text)
        tmp.replace(path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _csv_text(header: list[str], rows: list[list[Any]]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    w.writerows(rows)
    return buf.getvalue()


class ReplayMismatch(RuntimeError):
    """A resumed trial did not reproduce its recorded metrics."""


@dataclass
class TrialResult:
    """The outcome of ``run_trial``."""

    out_dir: Path
    summary: dict[str, Any]
    steps: list[int] = field(default_factory=list)
    pc: list[float] = field(default_factory=list)


def make_platform_for(cfg: TrialConfig) -> Platform:
    """Build the platform a config asks for, by its name in the platform registry.

    A platform refuses what it cannot build with a ``ValueError`` that names the
    config path (``pucks.count: ...``); that becomes a :class:`ConfigError`."""
    try:
        return make_platform(cfg.platform.name, cfg.world_spec(), **cfg.platform.params)
    except ValueError as e:
        raise ConfigError(str(e)) from None


def make_behaviours(cfg: TrialConfig) -> list:
    """One behaviour per robot of ``cfg``, each told the colours, the arena's width
    and its own index."""
    colours = cfg.colour_names()
    arena_w = ARENA_WIDTH_M * cfg.arena.scale
    return [
        make_behaviour(
            cfg.behaviour.name,
            cfg.behaviour.params,
            context=BehaviourContext(colours=colours, arena_width_m=arena_w, robot_index=i),
        )
        for i in range(cfg.robots.count)
    ]


def trial_generators(
    seed: int, n_robots: int
) -> tuple[list[np.random.Generator], np.random.Generator]:
    """The random generators of a trial with ``seed``: one per robot's behaviour, and
    one for the disturbances (all spawned from ``SeedSequence(seed)``).

    The learning environments and ``tools.rl.behaviour_policy`` use the same, so that
    an episode can reproduce a trial exactly."""
    children = np.random.SeedSequence(seed).spawn(n_robots + 1)
    return [np.random.default_rng(s) for s in children[:-1]], np.random.default_rng(children[-1])


def check_capabilities(cfg: TrialConfig, platform: Platform) -> Disturbances | None:
    """Refuse a config that asks for what the platform cannot do.

    Returns the platform, as the :class:`Disturbances` to pass to :func:`disturb`,
    when the config disturbs it, else None.  Loops test that, once resolved,
    instead of ``isinstance`` against the Protocol, which looks up each of its
    members (about 8 us, about 1 % of a step).
    """
    d = cfg.disturbances
    if not (d.shift_every or d.shuffle_every):
        return None
    if not isinstance(platform, Disturbances):
        raise ConfigError(
            f"disturbances: platform {cfg.platform.name!r} cannot move pucks "
            "(no shift_pucks/reinsert_pucks); set shift_every and shuffle_every to 0"
        )
    return platform


def disturb(
    platform: Disturbances, d: DisturbanceConfig, step: int, rng: np.random.Generator
) -> None:
    """The disturbances due before step ``step`` (never at step 0, unlike the original)."""
    if d.shift_every and step % d.shift_every == 0:
        platform.shift_pucks(d.shift_distance_m, rng)
    if d.shuffle_every and step % d.shuffle_every == 0:
        platform.reinsert_pucks(rng)


def fault_counts(platform: Platform) -> dict[str, int]:
    """The platform's invariant fault counts, or none where it does not count them."""
    return platform.fault_counts() if isinstance(platform, FaultCounting) else {}


class _Recorder:
    """Holds the recorded rows and writes the result files atomically."""

    def __init__(self, out: Path, colours: tuple[str, ...], fault_names: list[str]) -> None:
        self.out = out
        self.colours = colours
        self.metrics_header = (
            ["step", "pc"]
            + [f"largest_{c}" for c in colours]
            + [f"cache_var_{c}" for c in colours]
            + ["cache_var_mean", *fault_names]
        )
        self.robots_header = ["step", "robot", "x_m", "y_m", "theta_rad", "state", "carrying"]
        for c in colours:
            self.robots_header += [f"cache_x_{c}", f"cache_y_{c}", f"cache_size_{c}"]
        self.pucks_header = ["step", "puck", "x_m", "y_m", "colour"]
        self.metrics: list[list[Any]] = []
        self.robots: list[list[Any]] = []
        self.pucks: list[list[Any]] = []
        self.last_flush = time.monotonic()

    def flush(self, summary: dict[str, Any]) -> None:
        _atomic_write(self.out / "metrics.csv", _csv_text(self.metrics_header, self.metrics))
        _atomic_write(self.out / "robots.csv", _csv_text(self.robots_header, self.robots))
        _atomic_write(self.out / "pucks.csv", _csv_text(self.pucks_header, self.pucks))
        _atomic_write(
            self.out / "summary.json", json.dumps(summary, indent=2, sort_keys=True) + "\n"
        )
        self.last_flush = time.monotonic()


def _fmt(v: float) -> str:
    return "nan" if not math.isfinite(v) else f"{v:.6g}"


def run_trial(
    cfg: TrialConfig,
    out_dir: str | Path,
    *,
    resume: bool = False,
    overwrite: bool = False,
    progress: bool | None = None,
    stop_after: int | None = None,
) -> TrialResult:
    """Run (or resume) a trial and write its results into ``out_dir``.

    Nothing is written until the config has been accepted and the platform
    built, so a refused trial leaves no output directory behind.

    Parameters
    ----------
    cfg : TrialConfig
    out_dir : path
    resume : bool
        Continue an incomplete trial in ``out_dir`` (its config must match).
        A directory with nothing to replay (a trial killed during its setup,
        or no directory at all) starts the trial cleanly.
    overwrite : bool
        Replace the trial that ``out_dir`` holds (its files only).
    progress : bool, optional
        Show a progress bar (default: ``cfg.outputs.progress``).
    stop_after : int, optional
        Stop as if interrupted once this many steps are done (for tests).

    Raises
    ------
    KeyboardInterrupt
        After writing a consistent partial result, when interrupted (SIGINT,
        or SIGTERM, which the trial turns into an interrupt while it runs).
    ConfigError
        When the config, the output directory or the platform refuse the trial.

    Notes
    -----
    OpenCV runs single-threaded during the trial (its setting is restored
    afterwards).  Its thread pool splits even a 160x120 image across cores, and
    waking the pool costs more than it saves: in the trial loop,
    ``connectedComponents`` takes about 35 us per step single-threaded and
    about 95 us with 2 threads.  Trials in parallel use the cores better.
    """
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        with _sigterm_as_interrupt():
            return _run_trial(
                cfg,
                out_dir,
                resume=resume,
                overwrite=overwrite,
                progress=progress,
                stop_after=stop_after,
            )
    finally:
        cv2.setNumThreads(threads)


@contextlib.contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """While the trial runs, SIGTERM interrupts it as Ctrl-C does (results are kept)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def _run_trial(
    cfg: TrialConfig,
    out_dir: str | Path,
    *,
    resume: bool,
    overwrite: bool,
    progress: bool | None,
    stop_after: int | None,
) -> TrialResult:
    out = Path(out_dir)
    done_before = _check_out_dir(out, cfg, resume=resume, overwrite=overwrite)
    colours = cfg.colour_names()
    rngs, dist_rng = trial_generators(cfg.seed, cfg.robots.count)
    behaviours = make_behaviours(cfg)
    t_start = time.perf_counter()
    sim = make_platform_for(cfg)
    try:
        disturbed = check_capabilities(cfg, sim)
        if overwrite:
            _remove_trial_files(out)
        out.mkdir(parents=True, exist_ok=True)
        resolved = {"config": cfg.to_dict(), "seed": cfg.seed, "version": package_version()}
        _atomic_write(out / "config.yaml", yaml.safe_dump(resolved, sort_keys=False))
        (out / "snapshots").mkdir(exist_ok=True)
        trace = start_trace(out, cfg, sim)
    except BaseException:
        sim.close()
        raise
    replay_until = int(done_before[-1][0]) if done_before else -1
    expected = {int(r[0]): r for r in done_before}
    steps_l: list[int] = []
    pc_l: list[float] = []
    show = cfg.outputs.progress if progress is None else progress
    video = None
    status = "running"
    step = 0
    obs: list = []  # the robots' last observations (the trace takes carried colours from them)
    rec = _Recorder(out, colours, list(fault_counts(sim)))
    t_loop = time.perf_counter()  # set again once the progress bar and video are made
    bar = None
    try:
        if show:
            from tqdm import tqdm

            bar = tqdm(total=cfg.steps, unit="step", dynamic_ncols=True, desc=cfg.behaviour.name)
        if cfg.outputs.video:
            video = _Video(out / "video.mp4", sim)
        t_loop = time.perf_counter()
        for step in range(cfg.steps + 1):
            replaying = step <= replay_until
            record = step % cfg.outputs.every == 0 or step == cfg.steps
            snap = step in cfg.outputs.snapshots and not replaying
            frame = video is not None and step % cfg.outputs.video_every == 0
            traced = trace is not None and trace.due(step)
            reports = [b.report() for b in behaviours] if record or snap or frame or traced else []
            if traced:
                trace.record(step, sim.world_state(), reports, obs)
            if record:
                got = _record(rec, sim, reports, step, colours)
                steps_l.append(step)
                pc_l.append(float(got[1]))
                if replaying and step in expected:
                    want = expected[step]
                    if got != want:
                        raise ReplayMismatch(
                            f"{out}: resuming, step {step} gave {got[:4]}..., "
                            f"the record says {want[:4]}..."
                        )
                if bar is not None:
                    bar.set_postfix(pc=f"{pc_l[-1]:.1f}", refresh=False)
            if snap:
                _snapshot(out, sim, reports, step, cfg)
            if frame:
                video.frame(sim, reports, step)
            if step == cfg.steps:
                break
            if stop_after is not None and step >= stop_after:
                raise KeyboardInterrupt
            if step > 0 and disturbed is not None:
                disturb(disturbed, cfg.disturbances, step, dist_rng)
            obs = sim.observe_all()
            for i, b in enumerate(behaviours):
                sim.act(i, b.step(obs[i], rngs[i]))
            sim.step()
            if bar is not None:
                bar.update(1)
            if not replaying and time.monotonic() - rec.last_flush > cfg.outputs.flush_every_s:
                rec.flush(_summary(rec, sim, steps_l, pc_l, step, t_start, t_loop, "running", cfg))
        status = "complete"
    except KeyboardInterrupt:
        status = "interrupted"
        raise
    finally:
        if bar is not None:
            bar.close()
        if video is not None:
            video.close()
        summary = _summary(rec, sim, steps_l, pc_l, step, t_start, t_loop, status, cfg)
        rec.flush(summary)
        if trace is not None:
            trace.close()
        sim.close()
    return TrialResult(out_dir=out, summary=summary, steps=steps_l, pc=pc_l)


TRIAL_FILES = ("config.yaml", "metrics.csv", "robots.csv", "pucks.csv", "summary.json", "video.mp4")
"""The files a trial directory holds (beside ``snapshots/``)."""


def _check_out_dir(
    out: Path, cfg: TrialConfig, *, resume: bool, overwrite: bool
) -> list[list[str]]:
    """Check what ``out`` holds before anything is written; return the metrics rows to replay."""
    if out.exists() and not out.is_dir():
        raise ConfigError(f"{out}: exists and is not a directory; choose another --out")
    held = [f for f in TRIAL_FILES if (out / f).exists()]
    if resume:
        return _read_for_resume(out, cfg) if held else []
    if held and not overwrite:
        status = _read_summary(out).get("status", "unknown")
        raise ConfigError(
            f"{out}: already holds a trial (status {status}); use --resume to continue it, "
            "--overwrite to replace it, or another --out"
        )
    return []


def _remove_trial_files(out: Path) -> None:
    """Remove a trial's own files from ``out`` (nothing else that lives there)."""
    for name in TRIAL_FILES:
        (out / name).unlink(missing_ok=True)
    for tmp in out.glob("*.tmp*"):
        tmp.unlink()
    snaps = out / "snapshots"
    if snaps.is_dir():
        for png in snaps.glob("step_*.png"):
            png.unlink()


def _read_summary(out: Path) -> dict[str, Any]:
    try:
        summ = json.loads((out / "summary.json").read_text())
    except (OSError, ValueError):
        return {}
    return summ if isinstance(summ, dict) else {}


def _read_for_resume(out: Path, cfg: TrialConfig) -> list[list[str]]:
    if not (out / "config.yaml").is_file():
        raise ConfigError(
            f"{out}: holds trial files but no config.yaml, so it cannot be resumed; "
            "use --overwrite to start it again"
        )
    try:
        old = yaml.safe_load((out / "config.yaml").read_text())
        old_cfg = old["config"]
    except (OSError, UnicodeDecodeError, yaml.YAMLError, KeyError, TypeError):
        raise ConfigError(
            f"{out}/config.yaml: unreadable, so the trial cannot be resumed; "
            "use --overwrite to start it again"
        ) from None
    differ = config_changes(old_cfg, cfg.to_dict())
    if differ:
        raise ConfigError(
            f"{out}: cannot resume: the config differs from the trial's in "
            + ", ".join(differ)
            + " (give the same config and --steps/--seed, or use --overwrite)"
        )
    if _read_summary(out).get("status") == "complete":
        raise ConfigError(f"{out}: the trial is already complete")
    try:
        with open(out / "metrics.csv", newline="") as fh:
            return list(csv.reader(fh))[1:]
    except FileNotFoundError:
        return []  # killed before the first flush: start cleanly


def _record(
    rec: _Recorder, sim: Platform, reports: list, step: int, colours: tuple[str, ...]
) -> list[str]:
    """Record one step's rows; return the metrics row as written."""
    ws = sim.world_state()
    n_c = len(colours)
    pc, largest = percentage_completion(ws.puck_xy_m, ws.puck_colour, n_colours=n_c)
    cps = np.stack([r.cache_points_m for r in reports]) if reports else np.zeros((0, n_c, 2))
    var = cache_point_variance(cps) if len(reports) else np.full(n_c, np.nan)
    mean_var = float(np.nanmean(var)) if np.isfinite(var).any() else float("nan")
    row: list[Any] = [step, f"{pc:.4f}", *largest.tolist(), *[_fmt(v) for v in var], _fmt(mean_var)]
    row += fault_counts(sim).values()
    rec.metrics.append([str(x) for x in row])
    for i, (pose, carrying, r) in enumerate(zip(ws.robot_poses, ws.carrying, reports, strict=True)):
        rr: list[Any] = [
            step,
            i,
            f"{pose[0]:.5f}",
            f"{pose[1]:.5f}",
            f"{pose[2]:.5f}",
            r.state,
            int(carrying),
        ]
        for k in range(n_c):
            rr += [
                _fmt(r.cache_points_m[k, 0]),
                _fmt(r.cache_points_m[k, 1]),
                _fmt(r.cache_sizes[k]),
            ]
        rec.robots.append(rr)
    for j, ((x, y), c) in enumerate(
        zip(ws.puck_xy_m.tolist(), ws.puck_colour.tolist(), strict=True)
    ):
        rec.pucks.append([step, j, f"{x:.5f}", f"{y:.5f}", colours[c]])
    return rec.metrics[-1]


def _summary(
    rec: _Recorder,
    sim: Platform,
    steps: list[int],
    pc: list[float],
    step: int,
    t_start: float,
    t_loop: float,
    status: str,
    cfg: TrialConfig,
) -> dict[str, Any]:
    """The summary so far: the trial started at ``t_start`` and its loop at ``t_loop``."""
    now = time.perf_counter()
    wall, loop = now - t_start, now - t_loop
    return {
        "status": status,
        "complete": status == "complete",
        "steps_done": step,
        "steps_planned": cfg.steps,
        "final_pc": pc[-1] if pc else None,
        "stc": steps_to_completion(steps, pc) if pc else -1,
        "twc": time_weighted_completion(steps, pc) if pc else None,
        "wall_time_s": round(wall, 3),
        "setup_s": round(wall - loop, 3),
        "steps_per_s": round(step / loop, 2) if loop > 0 else None,
        "faults": fault_counts(sim),
        "timings_s": {k: round(v, 3) for k, v in sim.timings.items()},
        "seed": cfg.seed,
        "version": package_version(),
    }


def _scene(sim: Platform, reports: list) -> dict[str, Any]:
    """What an overhead picture shows: the world state, arena and cache points."""
    ws = sim.world_state()
    return {
        "puck_xy_m": ws.puck_xy_m,
        "puck_colour": ws.puck_colour,
        "colour_rgb": sim.colour_rgb(),
        "robot_poses": ws.robot_poses,
        "carrying": ws.carrying.tolist(),
        "cache_points_m": np.stack([r.cache_points_m for r in reports]) if reports else None,
        "half_width_m": sim.arena_half_width_m,
        "corner_radius_m": sim.arena_corner_radius_m,
    }


def _snapshot(out: Path, sim: Platform, reports: list, step: int, cfg: TrialConfig) -> Path:
    from tools.snapshot import draw_snapshot

    scene = _scene(sim, reports)
    pc, _ = percentage_completion(
        scene["puck_xy_m"], scene["puck_colour"], n_colours=cfg.pucks.colours
    )
    return draw_snapshot(
        out / "snapshots" / f"step_{step:07d}.png",
        title=f"{cfg.behaviour.name}, step {step}, PC {pc:.1f} %",
        colour_names=cfg.colour_names(),
        **scene,
    )


class _Video:
    """An overhead MP4 of the trial, drawn with OpenCV."""

    def __init__(self, path: Path, sim: Platform, size_px: int = 480) -> None:
        import cv2

        self.path = path
        self.size = size_px
        self.tmp = path.with_name(path.name + ".tmp.mp4")
        self.writer = cv2.VideoWriter(
            str(self.tmp), cv2.VideoWriter_fourcc(*"mp4v"), 25.0, (size_px, size_px)
        )
        if not self.writer.isOpened():
            raise OSError(f"{path}: OpenCV cannot write MP4 here")

    def frame(self, sim: Platform, reports: list, step: int) -> None:
        from tools.snapshot import draw_frame

        img = draw_frame(self.size, text=f"step {step}", **_scene(sim, reports))
        self.writer.write(img)

    def close(self) -> None:
        self.writer.release()
        if self.tmp.exists():
            self.tmp.replace(self.path)


# --------------------------------------------------------------------------- command line


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("trial", help="run one sorting trial from a YAML config")
    p.add_argument("config", help="trial config YAML (see configs/)")
    p.add_argument("--steps", type=int, help="override steps")
    p.add_argument("--seed", type=int, help="override seed")
    p.add_argument("--camera", choices=("rendered", "projected"), help="override camera.type")
    p.add_argument(
        "--out",
        metavar="DIR",
        help="results directory (default runs/<config>_seed<S>, relative to the working directory)",
    )
    p.add_argument("--video", action="store_true", help="also write an overhead MP4")
    p.add_argument("--snapshots", metavar="0,1000,...", help="steps to draw overhead snapshots at")
    p.add_argument("--resume", action="store_true", help="continue an interrupted trial in --out")
    p.add_argument(
        "--overwrite", action="store_true", help="replace the trial that --out already holds"
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_main)


def _overrides(args: argparse.Namespace) -> dict[str, Any]:
    over: dict[str, Any] = {}
    if args.steps is not None:
        over["steps"] = args.steps
    if args.seed is not None:
        over["seed"] = args.seed
    if args.camera is not None:
        over["camera.type"] = args.camera
    if args.video:
        over["outputs.video"] = True
    if args.snapshots is not None:
        try:
            over["outputs.snapshots"] = [int(s) for s in args.snapshots.split(",") if s.strip()]
        except ValueError:
            raise ConfigError(
                f"--snapshots: must be step numbers like 0,1000,5000, got {args.snapshots!r}"
            ) from None
    return over


def resume_command(args: argparse.Namespace, out: Path) -> str:
    """The exact command that resumes this trial: the same config and overrides."""
    words = ["cachecons", "trial", args.config]
    for flag in ("steps", "seed", "camera", "snapshots"):
        value = getattr(args, flag)
        if value is not None:
            words += [f"--{flag}", str(value)]
    if args.video:
        words.append("--video")
    words += ["--out", str(out), "--resume"]
    return shlex.join(words)


def _main(args: argparse.Namespace) -> int:
    cfg = load_config(args.config, overrides=_overrides(args))
    out = Path(args.out) if args.out else Path("runs") / f"{Path(args.config).stem}_seed{cfg.seed}"
    try:
        res = run_trial(
            cfg,
            out,
            resume=args.resume,
            overwrite=args.overwrite,
            progress=not args.no_progress and cfg.outputs.progress,
        )
    except KeyboardInterrupt:
        if (out / "config.yaml").is_file():
            print(
                f"interrupted: partial results in {out} (status interrupted); "
                f"continue with: {resume_command(args, out)}"
            )
        else:
            print("interrupted before the trial started: nothing was written")
        return 130
    s = res.summary
    print(
        f"{cfg.behaviour.name}: {s['steps_done']} steps, final PC {s['final_pc']:.1f} %, "
        f"STC {s['stc']}, TWC {s['twc']:.3f}, {s['steps_per_s']} steps/s, faults {s['faults']}"
    )
    print(f"results in {out}")
    return 0


__all__ = [
    "TrialResult",
    "check_capabilities",
    "config_from_dict",
    "disturb",
    "fault_counts",
    "load_config",
    "make_platform_for",
    "run_trial",
    "trial_generators",
]
