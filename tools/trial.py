"""``cachecons trial``: run one sorting trial from a YAML config.

The trial loop owns the world side: it builds the platform and one behaviour
per robot, steps them, and records metrics, robot states and cache points
every ``outputs.every`` steps, snapshots at chosen steps and, on request, an
MP4.  It steps them with :class:`tools.steploop.StepLoop`, whose observers
are the records, flushing, snapshots, video, the viewer's trace and progress
(the learning environments step the same :class:`tools.steploop.Swarm`).
Results go to one directory:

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
    counts, and the ``status``: ``running``, ``complete``, ``interrupted`` or
    ``failed``, with its ``reason``;
``snapshots/step_NNNNNNN.png`` and ``video.mp4``.

:mod:`tools.rundir` owns the directory: files are written atomically (a
temporary file renamed into place), at least every ``outputs.flush_every_s``
(5 s) and when the trial ends, and the trial holds the directory's lock while
it runs (a second trial there is refused).  Ctrl-C, SIGTERM or SIGHUP leave a
consistent partial result marked ``interrupted``; an error (a behaviour that
raises, a full disk) marks it ``failed`` with the reason.  ``--resume``
continues either: the trial is replayed deterministically up to the last
recorded step (checking that it reproduces the recorded metrics) and goes on
from there.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import math
import shlex
import signal
import sys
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
from platforms import PLATFORMS, Disturbances, FaultCounting, Platform, make_platform
from platforms.base import replayable
from tools.config import (
    ConfigError,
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
from tools.rundir import (
    CONFIG,
    METRICS,
    PUCKS,
    ROBOTS,
    SNAPSHOTS,
    SUMMARY,
    TRIAL_FILES,
    DirLock,
    atomic_write,
    commit,
    csv_text,
    read_config,
    read_rows,
    read_summary,
    remove_temporaries,
    remove_trial_files,
    temp_path,
    trial_status,
    write_json,
)
from tools.steploop import Moment, Observer, StepLoop, Swarm, disturb
from tools.viewer.trace import TRACE_DIR, start_trace
from visionmap.geometry import ARENA_WIDTH_M

log = logging.getLogger(__name__)


def package_version() -> str:
    try:
        return metadata.version("cachecons")
    except metadata.PackageNotFoundError:
        return "unknown"


class ReplayMismatch(RuntimeError):
    """A resumed trial did not reproduce its recorded metrics."""


class TrialInterrupted(KeyboardInterrupt):
    """The trial was stopped by a signal (or ``stop_after``); ``reason`` says which."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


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
        atomic_write(self.out / METRICS, csv_text(self.metrics_header, self.metrics))
        atomic_write(self.out / ROBOTS, csv_text(self.robots_header, self.robots))
        atomic_write(self.out / PUCKS, csv_text(self.pucks_header, self.pucks))
        write_json(self.out / SUMMARY, summary)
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

    The trial holds ``out_dir``'s lock (:class:`tools.rundir.DirLock`) while
    it runs.  Nothing else is written until the config has been accepted and
    the platform built, so a refused trial leaves no output directory behind.

    Parameters
    ----------
    cfg : TrialConfig
    out_dir : path
    resume : bool
        Continue an interrupted or failed trial in ``out_dir`` (its config must
        match).  A directory with nothing to replay (a trial killed during its
        setup, or no directory at all) starts the trial cleanly.
    overwrite : bool
        Replace the trial that ``out_dir`` holds (its files only).  Not with
        ``resume``.
    progress : bool, optional
        Show a progress bar (default: ``cfg.outputs.progress``).
    stop_after : int, optional
        Stop as if interrupted once this many steps are done (for tests).

    Raises
    ------
    KeyboardInterrupt
        After writing a consistent partial result (status ``interrupted``),
        when interrupted (SIGINT, or SIGTERM or SIGHUP, which the trial turns
        into an interrupt while it runs).
    tools.rundir.LockedError
        When another live process runs a trial in ``out_dir``.
    ConfigError
        When the config, the output directory or the platform refuse the trial.
    Exception
        Whatever ended the trial early (a behaviour's error, an ``OSError``
        naming the file that could not be written), after the status
        ``failed`` and its reason were written where the disk allowed.

    Notes
    -----
    OpenCV runs single-threaded during the trial (its setting is restored
    afterwards).  Its thread pool splits even a 160x120 image across cores, and
    waking the pool costs more than it saves: in the trial loop,
    ``connectedComponents`` takes about 35 us per step single-threaded and
    about 95 us with 2 threads.  Trials in parallel use the cores better.
    """
    if resume and overwrite:
        raise ConfigError(
            "--resume and --overwrite together: --resume continues the trial in --out, "
            "--overwrite replaces it; give one"
        )
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        with _signals_as_interrupt():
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
def _signals_as_interrupt() -> Iterator[None]:
    """While the trial runs, SIGTERM and SIGHUP interrupt it as Ctrl-C does (results are
    kept); once: a second one does not cut the saving short.  A SIGHUP that is ignored
    (``nohup``) stays ignored."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    fired = []

    def interrupt(signum: int, frame: object) -> None:
        if not fired:
            fired.append(signum)
            raise TrialInterrupted(f"interrupted by {signal.Signals(signum).name}")

    old = {}
    for sig in (signal.SIGTERM, getattr(signal, "SIGHUP", None)):
        if sig is not None and signal.getsignal(sig) is not signal.SIG_IGN:
            old[sig] = signal.signal(sig, interrupt)
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)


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
    with DirLock(out, what="trial"):
        remove_temporaries(out, subdirs=(SNAPSHOTS, TRACE_DIR))  # a killed run's
        done_before = _check_out_dir(out, cfg, resume=resume, overwrite=overwrite)
        behaviours = make_behaviours(cfg)
        t_start = time.perf_counter()
        sim = make_platform_for(cfg)
        try:
            disturbed = check_capabilities(cfg, sim)
            if overwrite:
                remove_trial_files(out)
            resolved = {"config": cfg.to_dict(), "seed": cfg.seed, "version": package_version()}
            atomic_write(out / CONFIG, yaml.safe_dump(resolved, sort_keys=False))
            (out / SNAPSHOTS).mkdir(exist_ok=True)
            trace = start_trace(out, cfg, sim)
        except BaseException:
            sim.close()
            raise
        loop = _Loop(cfg, out, sim, trace, behaviours, disturbed, t_start)
        show = cfg.outputs.progress if progress is None else progress
        return loop.run(done_before, show=show, stop_after=stop_after)


def _reason(e: BaseException) -> str:
    return f"{type(e).__name__}: {e}" if str(e) else type(e).__name__


class _Loop:
    """One trial's step loop (:class:`tools.steploop.StepLoop`, with its records,
    snapshots, video, trace and progress as observers) and its ending, which writes
    the status it can."""

    def __init__(
        self,
        cfg: TrialConfig,
        out: Path,
        sim: Platform,
        trace: Any,
        behaviours: list,
        disturbed: Disturbances | None,
        t_start: float,
    ) -> None:
        self.cfg, self.out, self.sim, self.trace = cfg, out, sim, trace
        self.rec = _Recorder(out, cfg.colour_names(), list(fault_counts(sim)))
        self.steps: list[int] = []
        self.pc: list[float] = []
        rngs, dist_rng = trial_generators(cfg.seed, cfg.robots.count)
        swarm = Swarm(sim, cfg.disturbances, disturbed, dist_rng, last_step=cfg.steps)
        self.loop = StepLoop(swarm, behaviours, rngs, observers=())
        self.t_start = t_start
        self.t_loop = time.perf_counter()  # set again once the progress bar and video are made
        self.bar: Any = None
        self.video: _Video | None = None

    def run(self, done_before: list[list[str]], *, show: bool, stop_after: int | None):
        status, reason = "running", None
        try:
            self._steps(done_before, show, stop_after)
            status = "complete"
        except KeyboardInterrupt as e:
            status = "interrupted"
            reason = e.reason if isinstance(e, TrialInterrupted) else "interrupted (Ctrl-C)"
            raise
        except BaseException as e:
            status, reason = "failed", _reason(e)
            raise
        finally:
            summary = self._end(status, reason)
        return TrialResult(out_dir=self.out, summary=summary, steps=self.steps, pc=self.pc)

    def _steps(self, done_before: list[list[str]], show: bool, stop_after: int | None) -> None:
        cfg = self.cfg
        if show:
            from tqdm import tqdm

            self.bar = tqdm(
                total=cfg.steps, unit="step", dynamic_ncols=True, desc=cfg.behaviour.name
            )
        if cfg.outputs.video:
            self.video = _Video(self.out / "video.mp4", every=cfg.outputs.video_every)
        self.loop.observers = self._observers(done_before, stop_after)
        self.t_loop = time.perf_counter()
        self.loop.run()

    def _observers(self, done_before: list[list[str]], stop_after: int | None) -> list[Observer]:
        """The observers, in the order they record at a step: progress, flushing (of the
        steps before), the trace, the records, snapshots, video, and ``stop_after``."""
        cfg = self.cfg
        replay_until = int(done_before[-1][0]) if done_before else -1
        progress = None if self.bar is None else _Progress(self.bar)
        records = _Records(self, {int(r[0]): r for r in done_before}, replay_until, progress)
        observers: list[Any] = [
            progress,
            _Flush(self, replay_until),
            None if self.trace is None else _TraceObserver(self.trace),
            records,
            _Snapshots(self.out, cfg, replay_until),
            self.video,
            None if stop_after is None else _StopAfter(stop_after, cfg.steps),
        ]
        return [o for o in observers if o is not None]

    def _end(self, status: str, reason: str | None) -> dict[str, Any]:
        """Close everything and write the results with ``status``; return the summary.

        Each part is closed even when another fails.  When the trial ran to its
        end, a failure here makes it ``failed`` and is raised; when it ended
        early, the error that ended it is the one raised, and this one is logged."""
        errors: list[Exception] = []
        for part in (self.bar, self.video, self.trace):
            if part is not None:
                try:
                    part.close()
                except Exception as e:
                    errors.append(e)
        ran_to_end = status == "complete"
        if errors and ran_to_end:
            status, reason = "failed", _reason(errors[0])
        summary = self._summary(status, reason)
        try:
            self.rec.flush(summary)
        except OSError as e:
            errors.append(e)
            if ran_to_end and status == "complete":
                status, reason = "failed", _reason(e)
                summary = self._summary(status, reason)
            with contextlib.suppress(OSError):  # the small file may still fit
                write_json(self.out / SUMMARY, summary)
        try:
            self.sim.close()
        except Exception as e:
            errors.append(e)
        if errors and ran_to_end:
            raise errors[0]
        for e in errors:
            log.warning("%s: while saving the trial's results: %s", self.out, _reason(e))
        return summary

    def _summary(
        self, status: str, reason: str | None, *, steps_done: int | None = None
    ) -> dict[str, Any]:
        return _summary(
            self.rec,
            self.sim,
            self.steps,
            self.pc,
            self.loop.step if steps_done is None else steps_done,
            self.t_start,
            self.t_loop,
            status,
            self.cfg,
            reason,
        )


def _check_out_dir(
    out: Path, cfg: TrialConfig, *, resume: bool, overwrite: bool
) -> list[list[str]]:
    """Check what ``out`` holds before anything is written; return the metrics rows to replay.

    The caller holds ``out``'s lock, so no live trial runs there."""
    held = [f for f in TRIAL_FILES if (out / f).exists()]
    can_resume = replayable(PLATFORMS.get(cfg.platform.name))
    if resume and held and not can_resume:
        raise ConfigError(
            f"{out}: --resume: a trial on the {cfg.platform.name} platform cannot be resumed "
            "(it would be replayed, and real robots do not repeat their steps); start it "
            "again with --overwrite"
        )
    if resume:
        return _read_for_resume(out, cfg) if held else []
    if held and not overwrite:
        st = trial_status(out, probe=False)
        what = "--overwrite to replace it"
        if not st.complete and can_resume:
            what = "--resume to continue it, " + what
        raise ConfigError(
            f"{out}: already holds a trial (status {st.describe()}); use {what}, or another --out"
        )
    return []


def _read_for_resume(out: Path, cfg: TrialConfig) -> list[list[str]]:
    if not (out / CONFIG).is_file():
        raise ConfigError(
            f"{out}: holds trial files but no config.yaml, so it cannot be resumed; "
            "use --overwrite to start it again"
        )
    try:
        old = yaml.safe_load((out / CONFIG).read_text())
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
    if (read_summary(out) or {}).get("status") == "complete":
        raise ConfigError(f"{out}: the trial is already complete")
    return read_rows(out / METRICS)[1:]  # none when killed before the first flush: start cleanly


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
    reason: str | None = None,
) -> dict[str, Any]:
    """The summary so far: the trial started at ``t_start`` and its loop at ``t_loop``;
    ``reason`` says why an ``interrupted`` or ``failed`` trial ended."""
    now = time.perf_counter()
    wall, loop = now - t_start, now - t_loop
    return {
        "status": status,
        "reason": reason,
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
    """An overhead MP4 of the trial, drawn with OpenCV: an observer, due every
    ``outputs.video_every`` steps."""

    def __init__(self, path: Path, *, every: int, size_px: int = 480) -> None:
        import cv2

        self.path = path
        self.every = every
        self.size = size_px
        self.tmp = temp_path(path, suffix=".mp4")
        self.writer = cv2.VideoWriter(
            str(self.tmp), cv2.VideoWriter_fourcc(*"mp4v"), 25.0, (size_px, size_px)
        )
        if not self.writer.isOpened():
            raise OSError(f"{path}: OpenCV cannot write MP4 here")

    def due(self, step: int) -> bool:
        return step % self.every == 0

    def record(self, moment: Moment) -> None:
        from tools.snapshot import draw_frame

        scene = _scene(moment.platform, moment.reports)
        self.writer.write(draw_frame(self.size, text=f"step {moment.step}", **scene))

    def close(self) -> None:
        self.writer.release()
        if self.tmp.exists():
            commit(self.tmp, self.path)


# --------------------------------------------------------------------------- observers


class _Progress:
    """The progress bar: one tick per step done, and the PC recorded last."""

    def __init__(self, bar: Any) -> None:
        self.bar = bar

    def due(self, step: int) -> bool:
        return step > 0

    def record(self, moment: Moment) -> None:
        self.bar.update(1)

    def show_pc(self, pc: float) -> None:
        self.bar.set_postfix(pc=f"{pc:.1f}", refresh=False)


class _Flush:
    """Writes the results so far at least every ``outputs.flush_every_s`` (not while a
    resumed trial is replayed), after each step done."""

    def __init__(self, loop: _Loop, replay_until: int) -> None:
        self.loop = loop
        self.rec = loop.rec
        self.replay_until = replay_until
        self.every_s = loop.cfg.outputs.flush_every_s

    def due(self, step: int) -> bool:
        return (
            step - 1 > self.replay_until and time.monotonic() - self.rec.last_flush > self.every_s
        )

    def record(self, moment: Moment) -> None:
        self.rec.flush(self.loop._summary("running", None, steps_done=moment.step - 1))


class _TraceObserver:
    """The viewer's trace (:class:`tools.viewer.trace.TraceWriter`), at the steps it is due."""

    def __init__(self, trace: Any) -> None:
        self.trace = trace
        self.due = trace.due

    def record(self, moment: Moment) -> None:
        sim = moment.platform
        self.trace.record(moment.step, sim.world_state(), moment.reports, moment.observations)


class _Records:
    """The rows of ``metrics.csv``, ``robots.csv`` and ``pucks.csv`` every ``outputs.every``
    steps and at the last; while a resumed trial is replayed, checked against its record."""

    def __init__(
        self,
        loop: _Loop,
        expected: dict[int, list[str]],
        replay_until: int,
        progress: _Progress | None,
    ) -> None:
        self.rec, self.out, self.steps, self.pc = loop.rec, loop.out, loop.steps, loop.pc
        self.colours = loop.cfg.colour_names()
        self.every, self.last = loop.cfg.outputs.every, loop.cfg.steps
        self.expected, self.replay_until, self.progress = expected, replay_until, progress

    def due(self, step: int) -> bool:
        return step % self.every == 0 or step == self.last

    def record(self, moment: Moment) -> None:
        step = moment.step
        got = _record(self.rec, moment.platform, moment.reports, step, self.colours)
        self.steps.append(step)
        self.pc.append(float(got[1]))
        if step <= self.replay_until and step in self.expected and got != self.expected[step]:
            raise ReplayMismatch(
                f"{self.out}: resuming, step {step} gave {got[:4]}..., "
                f"the record says {self.expected[step][:4]}..."
            )
        if self.progress is not None:
            self.progress.show_pc(self.pc[-1])


class _Snapshots:
    """Overhead pictures at ``outputs.snapshots`` (not of the steps a resumed trial replays)."""

    def __init__(self, out: Path, cfg: TrialConfig, replay_until: int) -> None:
        self.out, self.cfg = out, cfg
        self.at = cfg.outputs.snapshots
        self.replay_until = replay_until

    def due(self, step: int) -> bool:
        return step in self.at and step > self.replay_until

    def record(self, moment: Moment) -> None:
        _snapshot(self.out, moment.platform, moment.reports, moment.step, self.cfg)


class _StopAfter:
    """Stops the trial as if interrupted once ``stop_after`` steps are done (for tests)."""

    def __init__(self, stop_after: int, last_step: int) -> None:
        self.stop_after, self.last_step = stop_after, last_step

    def due(self, step: int) -> bool:
        return self.stop_after <= step < self.last_step

    def record(self, moment: Moment) -> None:
        raise TrialInterrupted(f"stopped after step {self.stop_after} (stop_after)")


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


def _failed_message(args: argparse.Namespace, out: Path, e: Exception) -> str:
    """What the command says of a trial that an error ended: where it stands, and what next."""
    st = trial_status(out)
    at = (st.summary or {}).get("steps_done")
    where = f"{out}: the trial stopped" + (f" at step {at}" if at is not None else "")
    where += f" (status {st.status} in {out / SUMMARY})"
    if isinstance(e, ReplayMismatch):
        return f"{where}; it cannot be resumed: start it again with --overwrite"
    if not _resumable(out):
        return f"{where}; once the cause is fixed, start it again with --overwrite"
    return f"{where}; once the cause is fixed, continue with: {resume_command(args, out)}"


def _resumable(out: Path) -> bool:
    """Whether the trial in ``out`` (its config.yaml) ran on a replayable platform."""
    try:
        name = read_config(out)["config"]["platform"]["name"]
        return replayable(PLATFORMS.get(name))
    except (ConfigError, LookupError, TypeError):  # unreadable: as for a simulated trial
        return True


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
        if (out / CONFIG).is_file():
            then = (
                f"continue with: {resume_command(args, out)}"
                if _resumable(out)
                else "start it again with --overwrite"
            )
            print(f"interrupted: partial results in {out} (status interrupted); {then}")
        else:
            print("interrupted before the trial started: nothing was written")
        return 130
    except ConfigError:
        raise  # refused before it started: the message says why
    except Exception as e:
        if (out / CONFIG).is_file():
            print(_failed_message(args, out, e), file=sys.stderr)
        raise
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
