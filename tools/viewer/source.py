"""A trial directory as the viewer sees it, reread as its files change.

:class:`TrialSource` reads the trial's config, summary and status, its PC
curve (``metrics.csv``), the scene (arena, puck colours, robot outline) and
its frames: the trace (:mod:`tools.viewer.trace`) where there is one, else
``robots.csv`` and ``pucks.csv`` at the metric interval.  :func:`trial_info`
is what ``/api/trial`` answers.
"""

from __future__ import annotations

import csv
import logging
import math
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from tools import rundir
from tools.config import ConfigError
from tools.viewer.trace import (
    CARRIED_NONE,
    CARRIED_UNKNOWN,
    TRACE_DIR,
    Trace,
    TraceError,
    TraceReader,
    robot_shape_m,
)
from visionmap.errors import InputError
from visionmap.geometry import ARENA_CORNER_RADIUS_M, ARENA_WIDTH_M, PUCK_RADIUS_M

log = logging.getLogger(__name__)

VIEW_FORMAT = "cachecons-view/1"
"""The ``format`` of ``/api/trial`` and of the data an exported page holds."""
_TRACE_SCENE_KEYS = (
    "half_width_m",
    "corner_radius_m",
    "puck_radius_m",
    "colours",
    "colour_rgb",
    "puck_colour",
    "n_pucks",
    "n_robots",
    "robot_shape_m",
)
"""What the page's scene takes from the trace's ``meta.json``."""
_SUMMARY_KEYS = (
    "status",
    "final_pc",
    "stc",
    "twc",
    "steps_done",
    "steps_planned",
    "steps_per_s",
    "wall_time_s",
    "faults",
)
"""What the page shows of ``summary.json``."""


class ViewError(InputError):
    """The view cannot start: not a trial directory, a port in use, an unwritable export."""


def check_trial_dir(run_dir: str | Path) -> Path:
    """Return ``run_dir`` if it is a trial directory, else raise :class:`ViewError` saying why.

    A trial directory holds the ``config.yaml`` that ``cachecons trial`` writes
    (a mapping with a ``config`` section).
    """
    d = Path(run_dir)
    if not d.exists():
        raise ViewError(f"{d}: no such directory")
    if not d.is_dir():
        raise ViewError(f"{d}: not a directory (give the trial's results directory)")
    if not (d / "config.yaml").is_file():
        hint = ""
        if (d / "sweep.yaml").is_file() or (d / "trials").is_dir():
            seeds = sorted((d / "trials").glob("*/seed_*")) if (d / "trials").is_dir() else []
            example = f", e.g. {seeds[0]}" if seeds else ""
            hint = f"; it looks like a sweep: view one of its trials{example}"
        raise ViewError(
            f"{d}: not a trial directory (no config.yaml; `cachecons trial --out DIR` "
            f"writes one){hint}"
        )
    try:
        _plain_config(_read_config(d))
    except (TypeError, ValueError, AttributeError) as e:
        if isinstance(e, ViewError):
            raise
        raise ViewError(f"{d / 'config.yaml'}: not a trial's config ({e})") from None
    return d


def _read_config(d: Path) -> dict[str, Any]:
    try:
        return rundir.read_config(d)
    except ConfigError as e:
        raise ViewError(str(e)) from None


def _section(cfg: dict[str, Any], key: str) -> dict[str, Any]:
    v = cfg.get(key)
    return v if isinstance(v, dict) else {}


def _plain_config(data: dict[str, Any]) -> dict[str, Any]:
    """What the page shows of a trial's config."""
    from visionmap.labels import DEFAULT_PUCK_COLOURS

    cfg = data["config"]
    pucks, robots = _section(cfg, "pucks"), _section(cfg, "robots")
    behaviour, outputs = _section(cfg, "behaviour"), _section(cfg, "outputs")
    n_colours = int(pucks.get("colours", 2))
    dist = _section(cfg, "disturbances")
    return {
        "behaviour": str(behaviour.get("name", "?")),
        "params": behaviour.get("params") or {},
        "colours": list(DEFAULT_PUCK_COLOURS[:n_colours]),
        "pucks": int(pucks.get("count", 0)),
        "robots": int(robots.get("count", 0)),
        "seed": data.get("seed", cfg.get("seed")),
        "steps": int(cfg.get("steps", 0)),
        "arena_scale": float(_section(cfg, "arena").get("scale", 1.0)),
        "camera": str(_section(cfg, "camera").get("type", "?")),
        "platform": str(_section(cfg, "platform").get("name", "?")),
        "every": int(outputs.get("every", 100)),
        "trace_every": outputs.get("trace_every"),
        "flush_every_s": float(outputs.get("flush_every_s", 5.0)),
        "shift_every": int(dist.get("shift_every", 0)),
        "shuffle_every": int(dist.get("shuffle_every", 0)),
        "description": str(cfg.get("description", "")),
        "version": str(data.get("version", "")),
    }


def _csv_rows(path: Path) -> tuple[list[str], list[list[str]]]:
    try:
        rows = rundir.read_rows(path)
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        log.warning("%s: unreadable (%s)", path, e)
        return [], []
    return (rows[0], rows[1:]) if rows else ([], [])


def _metrics(d: Path) -> dict[str, Any]:
    header, rows = _csv_rows(d / rundir.METRICS)
    steps: list[int] = []
    pc: list[float] = []
    if "step" in header and "pc" in header:
        i, j = header.index("step"), header.index("pc")
        for row in rows:
            try:
                s, v = int(row[i]), float(row[j])
            except (IndexError, ValueError):
                break  # a damaged row: keep what came before
            steps.append(s)
            pc.append(v)
    return {"step": steps, "pc": pc}


def _finite(v: Any) -> Any:
    return v if not isinstance(v, float) or math.isfinite(v) else None


def _display_rgb(palette: Any, n_colours: int) -> list[list[float]]:
    """The puck display colours without a trace: those of the trial's palette.

    ``palette`` is the config's ``platform.params.palette`` (a path), else the
    simulator's own palette (whose display colours the simulator draws with)."""
    from visionmap.palette import builtin_palette_path, load_palette

    try:
        pal = load_palette(palette if isinstance(palette, str) else builtin_palette_path("sim"))
    except ValueError:
        pal = load_palette(builtin_palette_path("sim"))
    rgb = [[round(c / 255.0, 4) for c in reversed(cc.display_bgr)] for cc in pal.pucks]
    return [rgb[k % len(rgb)] for k in range(n_colours)]


def _csv_frames(
    d: Path, config: dict[str, Any], shape: dict[str, Any] | None
) -> tuple[Trace, list[int]]:
    """Frames from ``robots.csv`` and ``pucks.csv`` (at the metric interval), and puck colours.

    ``robots.csv`` says whether a robot carries, not what: where the robot's
    ``shape`` is known, the carried colour is that of the puck whose centre
    lies in the gripper's pocket (else :data:`CARRIED_UNKNOWN`)."""
    colours = config["colours"]
    c = len(colours)
    pucks, puck_colour, puck_stop = _csv_pucks(d / "pucks.csv", colours)
    robots, robot_stop = _csv_robots(d / "robots.csv", colours)
    stop = robot_stop if robot_stop is not None else puck_stop
    n_p, n_r = config["pucks"], config["robots"]
    steps = [s for s in sorted(pucks) if len(pucks[s]) == n_p and len(robots.get(s, ())) == n_r]
    states: list[str] = []
    st_index: dict[str, int] = {}
    t = len(steps)
    puck_xy = np.zeros((t, n_p, 2), np.float32)
    poses = np.zeros((t, n_r, 3), np.float32)
    state = np.zeros((t, n_r), np.uint16)
    carried = np.full((t, n_r), CARRIED_NONE, np.int8)
    cache_xy = np.full((t, n_r, c, 2), np.nan, np.float32)
    cache_size = np.full((t, n_r, c), np.nan, np.float32)
    for i, s in enumerate(steps):
        puck_xy[i] = pucks[s]
        for r, (x, y, th, name, carrying, cache) in enumerate(robots[s]):
            poses[i, r] = (x, y, th)
            if name not in st_index:
                st_index[name] = len(states)
                states.append(name)
            state[i, r] = st_index[name]
            carried[i, r] = CARRIED_NONE
            if carrying:
                carried[i, r] = _carried_colour(puck_xy[i], puck_colour, (x, y, th), shape)
            cache_xy[i, r] = [cc[:2] for cc in cache]
            cache_size[i, r] = [cc[2] for cc in cache]
    if stop is not None:
        stop = f"{stop}: the records stop at step {steps[-1]}" if steps else stop
    frames = Trace(
        meta={},
        steps=np.array(steps, np.int64),
        puck_xy_m=puck_xy,
        robot_poses=poses,
        state=state,
        state_names=tuple(states),
        carried=carried,
        cache_points_m=cache_xy,
        cache_sizes=cache_size,
        chunks=0,
        stop=stop,
    )
    return frames, puck_colour


def _csv_pucks(
    path: Path, colours: list[str]
) -> tuple[dict[int, list[list[float]]], list[int], str | None]:
    """``pucks.csv``: positions by step, each puck's colour at the first step, and why it stops.

    The reading stops at the first damaged row (the third value says so; None
    when every row was read)."""
    index = {name: k for k, name in enumerate(colours)}
    ph, prows = _csv_rows(path)
    pucks: dict[int, list[list[float]]] = {}
    puck_colour: list[int] = []
    try:
        ps, pj, px, py, pcol = (ph.index(k) for k in ("step", "puck", "x_m", "y_m", "colour"))
        for row in prows:
            s, j = int(row[ps]), int(row[pj])
            pucks.setdefault(s, []).append([float(row[px]), float(row[py])])
            if len(pucks) == 1 and j == len(puck_colour):
                puck_colour.append(index.get(row[pcol], 0))
    except (ValueError, IndexError):
        return pucks, puck_colour, "pucks.csv has a damaged row"
    return pucks, puck_colour, None


def _csv_robots(path: Path, colours: list[str]) -> tuple[dict[int, list[list[Any]]], str | None]:
    """``robots.csv`` by step: each robot's ``[x, y, theta, state, carrying, caches]``.

    ``caches`` holds ``[x, y, size]`` per colour.  The reading stops at the
    first damaged row (the second value says so; None when every row was read)."""
    rh, rrows = _csv_rows(path)
    robots: dict[int, list[list[Any]]] = {}
    try:
        cols = ["step", "x_m", "y_m", "theta_rad", "state", "carrying"]
        rs, rx, ry, rt, rst, rc = (rh.index(k) for k in cols)
        cache_cols = [
            [rh.index(f"cache_x_{n}"), rh.index(f"cache_y_{n}"), rh.index(f"cache_size_{n}")]
            for n in colours
        ]
        for row in rrows:
            cache = [[float(row[a]), float(row[b]), float(row[s])] for a, b, s in cache_cols]
            robots.setdefault(int(row[rs]), []).append(
                [float(row[rx]), float(row[ry]), float(row[rt]), row[rst], int(row[rc]), cache]
            )
    except (ValueError, IndexError):
        return robots, "robots.csv has a damaged row"
    return robots, None


def _carried_colour(
    puck_xy_m: np.ndarray, puck_colour: list[int], pose: tuple[float, float, float], shape: Any
) -> int:
    """The colour of the puck in the pocket of a robot at ``pose``, or CARRIED_UNKNOWN."""
    if shape is None or len(puck_colour) != len(puck_xy_m) or not len(puck_xy_m):
        return CARRIED_UNKNOWN
    x, y, th = pose
    gx, gy = shape["gripper_centre"]
    centre = np.array(
        [x + gx * math.cos(th) - gy * math.sin(th), y + gx * math.sin(th) + gy * math.cos(th)]
    )
    dist = np.hypot(*(puck_xy_m - centre).T)
    j = int(np.argmin(dist))
    return puck_colour[j] if dist[j] <= shape["gripper_inner_radius"] else CARRIED_UNKNOWN


def _status(st: rundir.TrialStatus) -> str:
    """The page's status: ``starting`` (running, no records yet), ``running``,
    ``finished``, ``interrupted`` (a ``running`` summary with no live process says
    so too) or ``failed``."""
    if st.status == "running" and st.summary is None:
        return "starting"
    return {"complete": "finished"}.get(st.status, st.status)


def _mtime_ns(p: Path) -> int:
    try:
        return p.stat().st_mtime_ns
    except OSError:
        return 0


class TrialSource:
    """One trial directory as the page sees it, reread as its files change.

    Thread-safe: the server's request threads share one.
    """

    def __init__(self, run_dir: str | Path) -> None:
        self.dir = check_trial_dir(run_dir)
        self._reader = TraceReader(self.dir)
        self._lock = threading.Lock()
        self._csv_cache: tuple[tuple[int, int], tuple[Trace, list[int]]] | None = None

    def snapshot(self) -> tuple[dict[str, Any], Trace]:
        """``(info, frames)``: what :func:`trial_info` says, and the frames it counts."""
        with self._lock:
            return self._snapshot()

    def _snapshot(self) -> tuple[dict[str, Any], Trace]:
        data = _read_config(self.dir)
        config = _plain_config(data)
        palette = _section(_section(data["config"], "platform"), "params").get("palette")
        status = rundir.trial_status(self.dir)
        notes: list[str] = []
        frames = self._trace(notes)
        if frames is not None:
            source, every = "trace", int(frames.meta["every"])
            scene = {k: frames.meta.get(k) for k in _TRACE_SCENE_KEYS}
            generation = f"trace:{_mtime_ns(self.dir / TRACE_DIR / 'meta.json')}"
        else:
            source, every = "csv", config["every"]
            frames, scene = self._csv_replay(config, palette, notes)
            generation = f"csv:{_mtime_ns(self.dir / 'config.yaml')}"
        info = {
            "format": VIEW_FORMAT,
            "name": self.dir.resolve().name,
            "config": config,
            "summary": _summary(status),
            "status": _status(status),
            "updated_s_ago": self._updated_s_ago(),
            "metrics": _metrics(self.dir),
            "scene": scene,
            "frames": _frames_info(frames, source, every, generation),
            "notes": notes,
            "files": self.files(),
        }
        return info, frames

    def _trace(self, notes: list[str]) -> Trace | None:
        """The trace's frames; None without one, or where it cannot be read (said in ``notes``)."""
        if not self._reader.exists():
            return None
        try:
            return self._reader.read()
        except TraceError as e:
            notes.append(f"{e}; showing the CSV records instead")
            return None

    def _csv_replay(
        self, config: dict[str, Any], palette: Any, notes: list[str]
    ) -> tuple[Trace, dict[str, Any]]:
        """Frames and scene from the CSV records (reread only when they change), with a note."""
        key = (_mtime_ns(self.dir / "pucks.csv"), _mtime_ns(self.dir / "robots.csv"))
        shape = robot_shape_m(config["platform"])
        if self._csv_cache is None or self._csv_cache[0] != key:
            self._csv_cache = (key, _csv_frames(self.dir, config, shape))
        frames, puck_colour = self._csv_cache[1]
        if config["trace_every"] == 0:
            notes.append("no trace (outputs.trace_every: 0): replaying the CSV records")
        else:
            every = config["every"]
            notes.append(f"no trace: replaying robots.csv and pucks.csv, every {every} steps")
        return frames, _csv_scene(config, palette, puck_colour, shape)

    def _updated_s_ago(self) -> float:
        """Seconds since the trial last wrote its summary, metrics, config or trace."""
        newest = max(
            [_mtime_ns(self.dir / f) for f in ("summary.json", "metrics.csv", "config.yaml")]
            + [_mtime_ns(p) for p in (self.dir / TRACE_DIR).glob("*")]
        )
        return round(max(0.0, time.time() - newest / 1e9), 1)

    def files(self) -> list[str]:
        """The trial's own files, relative to its directory (what ``/files/`` serves)."""
        names = [f for f in rundir.TRIAL_FILES if (self.dir / f).is_file()]
        snaps = self.dir / "snapshots"
        if snaps.is_dir():
            names += [f"snapshots/{p.name}" for p in sorted(snaps.glob("step_*.png"))]
        return names


def _csv_scene(
    config: dict[str, Any], palette: Any, puck_colour: list[int], shape: dict[str, Any] | None
) -> dict[str, Any]:
    """The scene without a trace: the arena from the config, the palette's display colours."""
    scale = config["arena_scale"]
    return {
        "half_width_m": ARENA_WIDTH_M * scale / 2,
        "corner_radius_m": ARENA_CORNER_RADIUS_M * scale,
        "puck_radius_m": PUCK_RADIUS_M,
        "colours": config["colours"],
        "colour_rgb": _display_rgb(palette, len(config["colours"])),
        "puck_colour": puck_colour,
        "n_pucks": config["pucks"],
        "n_robots": config["robots"],
        "robot_shape_m": shape,
    }


def _summary(status: rundir.TrialStatus) -> dict[str, Any] | None:
    """What the page shows of the summary, with the trial's status; None before the first flush."""
    summary = status.summary
    if summary is None:
        return None
    summ = {k: _finite(summary.get(k)) for k in _SUMMARY_KEYS}
    summ.update(status=status.status, reason=status.reason or None)
    return summ


def _frames_info(frames: Trace, source: str, every: int, generation: str) -> dict[str, Any]:
    """The ``frames`` entry of ``/api/trial``: where they come from, how many, which steps."""
    return {
        "source": source,
        "every": every,
        "count": len(frames),
        "first_step": int(frames.steps[0]) if len(frames) else None,
        "last_step": int(frames.steps[-1]) if len(frames) else None,
        "stop": frames.stop,
        "generation": generation,
    }


def trial_info(run_dir: str | Path) -> dict[str, Any]:
    """What ``/api/trial`` answers for trial directory ``run_dir``.

    Keys: ``format``, ``name``, ``config`` (behaviour, params, colours, pucks,
    robots, seed, steps, ...), ``summary`` (STC, TWC, final PC, status and its
    reason, ... or None before the first flush), ``status`` ("running",
    "finished", "interrupted", "failed", "starting"; a trial whose summary says
    running but whose process is gone is "interrupted", see
    :func:`tools.rundir.trial_status`), ``updated_s_ago``, ``metrics`` (``step`` and
    ``pc`` lists from ``metrics.csv``), ``scene`` (arena, colours, puck
    colours, counts, robot outline), ``frames`` (source "trace" or "csv",
    interval, count, first and last step, where a cut trace stops, a
    generation that changes when the trial starts again), ``notes``, ``files``.
    """
    return TrialSource(run_dir).snapshot()[0]


__all__ = ["VIEW_FORMAT", "TrialSource", "ViewError", "check_trial_dir", "trial_info"]
