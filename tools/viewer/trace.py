"""The trial's trace: what the viewer replays, recorded every ``outputs.trace_every`` steps.

A trace is a ``trace/`` folder in the trial directory:

``trace/meta.json``
    what does not change during the trial: the format, the interval, the
    arena (half width and corner radius), the puck colours (names, display
    RGB, each puck's colour), the robot's outline and the planned steps;
``trace/chunk_NNNNNN.npz``
    :data:`CHUNK_RECORDS` records each (the last one fewer while it fills),
    compressed: the steps, puck positions, robot poses, states (indices into
    the chunk's ``state_names``), carried colours and cache points and sizes,
    positions as float32.

Each record holds the world at that step before the robots act, as
``metrics.csv`` does.  Its pucks fill the slots of ``meta.json``'s
``puck_colour`` (the pucks at the start).  A platform that sees only some
pucks (the srv1 platform's overhead camera misses those a robot hides, so
their number changes from step to step) has each colour's pucks of the step
in that colour's slots, in order, and NaN in the slots left over; pucks
beyond a colour's slots are left out, with a warning.

Chunks are written atomically (a temporary file renamed into place) when
they fill, at least every ``outputs.flush_every_s`` while one fills, and when
the trial ends, so a reader sees whole chunks only; the files hold no times,
so a resumed trial (replayed from step 0) writes the same bytes as an
uninterrupted one.  A trial starts its trace afresh: it
removes the trace files a directory held before.

:class:`TraceReader` reads a trace back, chunk by chunk in order, up to the
first chunk that is missing, unreadable or inconsistent, and says where it
stopped and why.
"""

from __future__ import annotations

import contextlib
import io
import json
import logging
import time
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tools.rundir import atomic_write
from visionmap.errors import InputError
from visionmap.geometry import PUCK_RADIUS_M

log = logging.getLogger(__name__)

TRACE_DIR = "trace"
"""The trace's folder inside a trial directory."""
TRACE_FORMAT = "cachecons-trace/1"
"""The ``format`` of ``meta.json``."""
CHUNK_RECORDS = 100
"""Records per chunk file (1000 steps at the default interval)."""
CARRIED_NONE = -1
"""``carried`` of a robot that carries nothing."""
CARRIED_UNKNOWN = -2
"""``carried`` of a robot that carries a puck of a colour not recorded."""

_CHUNK_ARRAYS = (
    "steps",
    "puck_xy_m",
    "robot_poses",
    "state",
    "state_names",
    "carried",
    "cache_points_m",
    "cache_sizes",
)


class TraceError(InputError):
    """A trace that cannot be read at all (its ``meta.json``); names the file."""


def chunk_name(index: int) -> str:
    """The file name of chunk ``index``.

    Examples
    --------
    >>> chunk_name(12)
    'chunk_000012.npz'
    """
    return f"chunk_{index:06d}.npz"


def remove_trace(out: Path) -> None:
    """Remove the trace files of the trial directory ``out`` (nothing else)."""
    d = Path(out) / TRACE_DIR
    if not d.is_dir():
        return
    for p in [d / "meta.json", *d.glob("chunk_*.npz"), *d.glob("*.tmp*")]:
        p.unlink(missing_ok=True)
    with contextlib.suppress(OSError):
        d.rmdir()  # only when empty: anything else the user put there stays


def robot_shape_m(platform_name: str) -> dict[str, Any] | None:
    """The robot's outline in its own frame (metres), for drawing; None if unknown.

    The simulator's SRV-1: a hull pentagon, two shoulder triangles and the
    gripper's pocket (its centre and inner radius).
    """
    if platform_name != "pybullet_sim":
        return None
    from platforms.pybullet_sim import robot

    return {
        "hull": [list(p) for p in robot.ROBOT_HULL_XY_M],
        "shoulders": [[list(p) for p in s] for s in robot.ROBOT_SHOULDERS_XY_M],
        "gripper_centre": list(robot.GRIPPER_CENTRE_XY_M),
        "gripper_inner_radius": robot.GRIPPER_INNER_RADIUS_M,
        "gripper_outer_radius": robot.GRIPPER_OUTER_RADIUS_M,
        "gripper_open_half_angle_rad": robot.GRIPPER_OPENING_HALF_ANGLE_RAD,
    }


class TraceWriter:
    """Records a trial's trace; the trial loop calls :meth:`record` where :meth:`due`.

    Parameters
    ----------
    out : path
        The trial directory (``trace/`` is made in it).
    meta : dict
        What ``meta.json`` holds (see :func:`trace_meta`); needs ``every``,
        ``steps_planned``, ``colours``.
    flush_every_s : float
        The partial chunk is written at least this often.
    chunk_records : int
        Records per chunk file.
    """

    def __init__(
        self,
        out: str | Path,
        meta: dict[str, Any],
        *,
        flush_every_s: float = 5.0,
        chunk_records: int = CHUNK_RECORDS,
    ) -> None:
        every = int(meta["every"])
        if every < 1:
            raise ValueError(f"meta['every'] must be >= 1, got {every}")
        if chunk_records < 1:
            raise ValueError(f"chunk_records must be >= 1, got {chunk_records}")
        self.dir = Path(out) / TRACE_DIR
        self.every = every
        self.last_step = int(meta["steps_planned"])
        self.colours = tuple(meta["colours"])
        self._colour_index = {c: k for k, c in enumerate(self.colours)}
        self.chunk_records = chunk_records
        self.flush_every_s = flush_every_s
        self.meta = {**meta, "format": TRACE_FORMAT, "chunk_records": chunk_records}
        self.state_names: list[str] = []
        self._state_index: dict[str, int] = {}
        self._puck_colour = np.asarray(meta.get("puck_colour", []), np.int64)
        self._left_out_logged = False
        self._rows: list[tuple[Any, ...]] = []
        self._chunk = 0
        self._dirty = False
        self._last_write = time.monotonic()
        self.dir.mkdir(parents=True, exist_ok=True)
        text = json.dumps(self.meta, indent=1, sort_keys=True) + "\n"
        atomic_write(self.dir / "meta.json", text.encode())

    def due(self, step: int) -> bool:
        """Whether step ``step`` is recorded: every ``every`` steps, and the last one."""
        return step % self.every == 0 or step == self.last_step

    def record(
        self,
        step: int,
        world: Any,
        reports: Sequence[Any],
        observations: Sequence[Any] = (),
    ) -> None:
        """Add one record.

        Parameters
        ----------
        step : int
        world : platforms.base.WorldState
            The world at ``step`` (``puck_xy_m``, ``robot_poses``, ``carrying``).
        reports : sequence of behaviours.BehaviourReport
            One per robot: ``state``, ``cache_points_m`` (C, 2), ``cache_sizes`` (C,).
        observations : sequence of behaviours.Observation, optional
            The robots' last observations, whose local maps name the carried
            colour (the one ``world.carrying`` comes from); empty at step 0.
        """
        carried = np.full(len(reports), CARRIED_NONE, np.int8)
        for i, carrying in enumerate(np.asarray(world.carrying, bool).tolist()):
            if not carrying:
                continue
            lm = observations[i].local_map if i < len(observations) else None
            name = getattr(lm, "carried", None)
            carried[i] = self._colour_index.get(name, CARRIED_UNKNOWN)
        states = np.empty(len(reports), np.uint16)
        for i, r in enumerate(reports):
            k = self._state_index.get(r.state)
            if k is None:
                k = self._state_index[r.state] = len(self.state_names)
                self.state_names.append(r.state)
            states[i] = k
        self._rows.append(
            (
                step,
                self._puck_slots(step, world.puck_xy_m, world.puck_colour),
                np.asarray(world.robot_poses, np.float32).reshape(-1, 3),
                states,
                carried,
                np.array([r.cache_points_m for r in reports], np.float32).reshape(
                    len(reports), len(self.colours), 2
                ),
                np.array([r.cache_sizes for r in reports], np.float32).reshape(
                    len(reports), len(self.colours)
                ),
            )
        )
        self._dirty = True
        if len(self._rows) == self.chunk_records:
            self._write()
            self._rows = []
            self._chunk += 1
        elif time.monotonic() - self._last_write > self.flush_every_s:
            self._write()

    def _puck_slots(self, step: int, xy_m: Any, colour: Any) -> np.ndarray:
        """The pucks of a record in the slots of ``meta["puck_colour"]``, ``(N, 2) float32``."""
        xy = np.asarray(xy_m, np.float32).reshape(-1, 2)
        colour = np.asarray(colour, np.int64).reshape(-1)
        if np.array_equal(colour, self._puck_colour):
            return xy  # the same pucks as at the start (the simulator's, always)
        out = np.full((len(self._puck_colour), 2), np.nan, np.float32)
        left_out = 0
        for k in np.union1d(colour, self._puck_colour).tolist():
            seen, slots = xy[colour == k], np.flatnonzero(self._puck_colour == k)
            n = min(len(seen), len(slots))
            out[slots[:n]] = seen[:n]
            left_out += len(seen) - n
        if left_out and not self._left_out_logged:
            self._left_out_logged = True
            log.warning(
                "%s: step %d: %d pucks more of a colour than at the start; the trace leaves "
                "them out (this is logged once)",
                self.dir,
                step,
                left_out,
            )
        return out

    def _write(self) -> None:
        cols = list(zip(*self._rows, strict=True))
        arrays = {
            "steps": np.array(cols[0], np.int64),
            "puck_xy_m": np.stack(cols[1]),
            "robot_poses": np.stack(cols[2]),
            "state": np.stack(cols[3]),
            "state_names": np.array(self.state_names, dtype=np.str_),
            "carried": np.stack(cols[4]),
            "cache_points_m": np.stack(cols[5]),
            "cache_sizes": np.stack(cols[6]),
        }
        buf = io.BytesIO()
        np.savez_compressed(buf, **arrays)  # type: ignore[arg-type]
        atomic_write(self.dir / chunk_name(self._chunk), buf.getvalue())
        self._dirty = False
        self._last_write = time.monotonic()

    def close(self) -> None:
        """Write the partial chunk, if any records wait."""
        if self._dirty and self._rows:
            self._write()


def trace_meta(cfg: Any, sim: Any) -> dict[str, Any]:
    """The ``meta.json`` of a trial: config ``cfg`` run on platform ``sim``."""
    colours = list(cfg.colour_names())
    ws = sim.world_state()
    return {
        "every": cfg.outputs.trace_every,
        "steps_planned": cfg.steps,
        "colours": colours,
        "colour_rgb": [[round(float(v), 4) for v in rgb] for rgb in sim.colour_rgb()],
        "puck_colour": np.asarray(ws.puck_colour).astype(int).tolist(),
        "n_pucks": len(ws.puck_colour),
        "n_robots": len(ws.robot_poses),
        "half_width_m": float(sim.arena_half_width_m),
        "corner_radius_m": float(sim.arena_corner_radius_m),
        "puck_radius_m": PUCK_RADIUS_M,
        "robot_shape_m": robot_shape_m(cfg.platform.name),
    }


def start_trace(out: str | Path, cfg: Any, sim: Any) -> TraceWriter | None:
    """Start a trial's trace in ``out`` (removing an older one); None when it is off.

    ``cfg`` is the :class:`tools.config.TrialConfig`, ``sim`` the built platform.
    """
    remove_trace(Path(out))
    if cfg.outputs.trace_every == 0:
        return None
    return TraceWriter(out, trace_meta(cfg, sim), flush_every_s=cfg.outputs.flush_every_s)


# --------------------------------------------------------------------------- reading


@dataclass(frozen=True, eq=False)
class Trace:
    """A trace as read back, up to where it stops.

    Attributes
    ----------
    meta : dict
        ``meta.json``.
    steps : (T,) int64
    puck_xy_m : (T, N, 2) float32
        In the slots of ``meta["puck_colour"]``; NaN where a platform saw fewer
        pucks of a colour than at the start.
    robot_poses : (T, R, 3) float32
        ``(x, y, theta)`` of each robot-frame origin.
    state : (T, R) uint16
        Indices into ``state_names``.
    state_names : tuple of str
    carried : (T, R) int8
        Colour index, :data:`CARRIED_NONE` or :data:`CARRIED_UNKNOWN`.
    cache_points_m : (T, R, C, 2) float32
        NaN where a robot has no cache point for a colour.
    cache_sizes : (T, R, C) float32
    chunks : int
        The whole chunks read.
    stop : str or None
        Where and why reading stopped before the last chunk file, else None.
    """

    meta: dict[str, Any]
    steps: np.ndarray
    puck_xy_m: np.ndarray
    robot_poses: np.ndarray
    state: np.ndarray
    state_names: tuple[str, ...]
    carried: np.ndarray
    cache_points_m: np.ndarray
    cache_sizes: np.ndarray
    chunks: int
    stop: str | None

    def __len__(self) -> int:
        return len(self.steps)


def _read_meta(path: Path) -> dict[str, Any]:
    try:
        meta = json.loads(path.read_text())
    except FileNotFoundError:
        raise TraceError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError, ValueError) as e:
        raise TraceError(f"{path}: unreadable ({e})") from None
    if not isinstance(meta, dict) or meta.get("format") != TRACE_FORMAT:
        got = meta.get("format") if isinstance(meta, dict) else type(meta).__name__
        raise TraceError(f"{path}: not a trace (format {got!r}, want {TRACE_FORMAT!r})")
    for key in ("every", "n_pucks", "n_robots", "colours", "puck_colour", "chunk_records"):
        if key not in meta:
            raise TraceError(f"{path}: no {key!r}")
    return meta


class TraceReader:
    """Reads the trace of one trial directory, again and again as it grows.

    Whole chunks are kept between reads (by file name, size and modification
    time), so following a running trial rereads only the chunk that fills.
    """

    def __init__(self, run_dir: str | Path) -> None:
        self.dir = Path(run_dir) / TRACE_DIR
        self._cache: dict[str, tuple[tuple[int, int], dict[str, np.ndarray] | str]] = {}

    def exists(self) -> bool:
        """Whether the directory has a trace (its ``meta.json``)."""
        return (self.dir / "meta.json").is_file()

    def read(self) -> Trace:
        """The trace as it stands; raises :class:`TraceError` if ``meta.json`` is bad."""
        meta = _read_meta(self.dir / "meta.json")
        n, r, c = int(meta["n_pucks"]), int(meta["n_robots"]), len(meta["colours"])
        k_max = int(meta["chunk_records"])
        present = sorted(p.name for p in self.dir.glob("chunk_*.npz"))
        parts: list[dict[str, np.ndarray]] = []
        stop = None
        names: tuple[str, ...] = ()
        last_step = -1
        for i in range(len(present)):
            name = chunk_name(i)
            if name not in present:
                stop = f"{TRACE_DIR}/{name} is missing"
                break
            got = self._chunk(self.dir / name, n, r, c)
            if isinstance(got, str):
                stop = f"{TRACE_DIR}/{name} {got}"
                break
            steps = got["steps"]
            if steps[0] <= last_step:
                stop = f"{TRACE_DIR}/{name} does not follow the chunk before it"
                break
            if len(steps) > k_max or (len(steps) < k_max and i < len(present) - 1):
                stop = f"{TRACE_DIR}/{name} holds {len(steps)} records, not {k_max}"
                break
            parts.append(got)
            last_step = int(steps[-1])
            names = tuple(got["state_names"].tolist())
        if stop is not None:
            stop = f"the trace stops at step {last_step}: {stop}" if parts else stop
            log.warning("%s: %s", self.dir, stop)

        def cat(key: str, shape: tuple[int, ...], dtype: Any) -> np.ndarray:
            if not parts:
                return np.zeros((0, *shape), dtype)
            return np.concatenate([p[key] for p in parts])

        return Trace(
            meta=meta,
            steps=cat("steps", (), np.int64),
            puck_xy_m=cat("puck_xy_m", (n, 2), np.float32),
            robot_poses=cat("robot_poses", (r, 3), np.float32),
            state=cat("state", (r,), np.uint16),
            state_names=names,
            carried=cat("carried", (r,), np.int8),
            cache_points_m=cat("cache_points_m", (r, c, 2), np.float32),
            cache_sizes=cat("cache_sizes", (r, c), np.float32),
            chunks=len(parts),
            stop=stop,
        )

    def _chunk(self, path: Path, n: int, r: int, c: int) -> dict[str, np.ndarray] | str:
        """A chunk's arrays, or what is wrong with it."""
        try:
            st = path.stat()
        except OSError:
            return "is missing"
        key = (st.st_size, st.st_mtime_ns)
        hit = self._cache.get(path.name)
        if hit is not None and hit[0] == key:
            return hit[1]
        got = _load_chunk(path, n, r, c)
        self._cache[path.name] = (key, got)
        return got


def _load_chunk(path: Path, n: int, r: int, c: int) -> dict[str, np.ndarray] | str:
    try:
        data = path.read_bytes()  # one read: a chunk replaced meanwhile is seen whole
    except OSError:
        return "is missing"
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            arrays = {k: z[k] for k in _CHUNK_ARRAYS}
    except KeyError as e:
        return f"lacks the array {e}"
    except (OSError, ValueError, EOFError, zipfile.BadZipFile):
        return "is unreadable (truncated or half-written)"
    t = len(arrays["steps"])
    want = {
        "puck_xy_m": (t, n, 2),
        "robot_poses": (t, r, 3),
        "state": (t, r),
        "carried": (t, r),
        "cache_points_m": (t, r, c, 2),
        "cache_sizes": (t, r, c),
    }
    if t == 0 or arrays["steps"].ndim != 1:
        return "holds no records"
    for k, shape in want.items():
        if arrays[k].shape != shape:
            return f"has {k} of shape {arrays[k].shape}, not {shape}"
    if np.any(np.diff(arrays["steps"]) <= 0):
        return "has steps out of order"
    if arrays["state"].size and int(arrays["state"].max()) >= len(arrays["state_names"]):
        return "has a state index past its state names"
    return arrays


def read_trace(run_dir: str | Path) -> Trace:
    """The trace of trial directory ``run_dir`` (see :class:`TraceReader`)."""
    return TraceReader(run_dir).read()


def trace_size_bytes(run_dir: str | Path) -> int:
    """The bytes the trace files of ``run_dir`` take."""
    d = Path(run_dir) / TRACE_DIR
    return sum(p.stat().st_size for p in d.iterdir() if p.is_file()) if d.is_dir() else 0


__all__ = [
    "CARRIED_NONE",
    "CARRIED_UNKNOWN",
    "CHUNK_RECORDS",
    "TRACE_DIR",
    "TRACE_FORMAT",
    "Trace",
    "TraceError",
    "TraceReader",
    "TraceWriter",
    "chunk_name",
    "read_trace",
    "remove_trace",
    "robot_shape_m",
    "start_trace",
    "trace_meta",
    "trace_size_bytes",
]
