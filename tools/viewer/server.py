"""``cachecons view``: replay a trial (or watch a running one) in the browser.

``cachecons view RUN_DIR`` serves one page on a local port (127.0.0.1 by
default) and opens the browser; ``--export OUT.html`` writes the same page as
one self-contained file instead (data and code inside; it needs no network).

The page (``index.html``, ``viewer.css`` and ``viewer.js`` beside this module:
HTML, CSS and JavaScript on a canvas, no libraries) draws the arena to scale,
the pucks in the simulator's display colours, each robot with its heading and
its carried puck, and each robot's cache points (squares in the colour they
belong to, edged in the robot's colour); beside it, PC against step with a
cursor at the shown step, the trial's STC, TWC and final PC, and the config.
It replays the trial's trace (``trace/``, every ``outputs.trace_every``
steps, see :mod:`tools.viewer.trace`); a trial directory without one replays
``robots.csv`` and ``pucks.csv`` at the metric interval.  Served against a
running trial the page polls the server and follows the files as they grow.

The server answers GET and HEAD only, and only these paths:

``/``, ``/viewer.js``, ``/viewer.css``
    the page;
``/api/trial``
    the trial as JSON: config, summary, status, PC curve, the scene, and how
    many frames there are (see :func:`trial_info`);
``/api/frames?start=I``
    frames ``I`` onwards (see :func:`frames_payload`);
``/files/PATH``
    a file of the trial directory, read-only.  A path that leaves the
    directory (``..``, an absolute path, an encoded ``%2e%2e``, a symlink
    pointing out) or names anything but a regular file gets 404.
"""

from __future__ import annotations

import argparse
import base64
import contextlib
import csv
import errno
import gzip
import http.server
import ipaddress
import json
import logging
import math
import socket
import socketserver
import threading
import time
import urllib.parse
from pathlib import Path
from typing import Any

import numpy as np

from tools import rundir
from tools.config import ConfigError
from tools.rundir import atomic_write
from tools.viewer.trace import (
    CARRIED_NONE,
    CARRIED_UNKNOWN,
    TRACE_DIR,
    Trace,
    TraceError,
    TraceReader,
)
from visionmap.errors import InputError
from visionmap.geometry import ARENA_CORNER_RADIUS_M, ARENA_WIDTH_M, PUCK_RADIUS_M

log = logging.getLogger(__name__)

VIEW_FORMAT = "cachecons-view/1"
"""The ``format`` of ``/api/trial`` and of the data an exported page holds."""
DEFAULT_PORT = 8765
"""The port ``cachecons view`` serves on unless told otherwise."""
VIEWER_DIR = Path(__file__).parent
"""The page's files (package data, beside this module)."""
_STATIC = {
    "/viewer.js": ("viewer.js", "text/javascript; charset=utf-8"),
    "/viewer.css": ("viewer.css", "text/css; charset=utf-8"),
}
_CSP = (
    "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' data:; "
    "connect-src 'self'; base-uri 'none'; form-action 'none'; frame-ancestors 'none'"
)


class ViewError(InputError):
    """The view cannot start: not a trial directory, a port in use, an unwritable export."""


# --------------------------------------------------------------------------- reading a trial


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
    index = {name: k for k, name in enumerate(colours)}
    ph, prows = _csv_rows(d / "pucks.csv")
    rh, rrows = _csv_rows(d / "robots.csv")
    stop = None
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
        stop = "pucks.csv has a damaged row"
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
        stop = "robots.csv has a damaged row"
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
        summary = status.summary
        notes: list[str] = []
        frames: Trace | None = None
        scene: dict[str, Any] | None = None
        if self._reader.exists():
            try:
                frames = self._reader.read()
            except TraceError as e:
                notes.append(f"{e}; showing the CSV records instead")
        if frames is not None:
            meta = frames.meta
            source, every = "trace", int(meta["every"])
            scene = {
                k: meta.get(k)
                for k in (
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
            }
            generation = f"trace:{_mtime_ns(self.dir / TRACE_DIR / 'meta.json')}"
        else:
            source, every = "csv", config["every"]
            key = (_mtime_ns(self.dir / "pucks.csv"), _mtime_ns(self.dir / "robots.csv"))
            from tools.viewer.trace import robot_shape_m

            shape = robot_shape_m(config["platform"])
            if self._csv_cache is None or self._csv_cache[0] != key:
                self._csv_cache = (key, _csv_frames(self.dir, config, shape))
            frames, puck_colour = self._csv_cache[1]
            if config["trace_every"] == 0:
                notes.append("no trace (outputs.trace_every: 0): replaying the CSV records")
            else:
                notes.append(f"no trace: replaying robots.csv and pucks.csv, every {every} steps")
            scale = config["arena_scale"]
            scene = {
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
            generation = f"csv:{_mtime_ns(self.dir / 'config.yaml')}"
        newest = max(
            [_mtime_ns(self.dir / f) for f in ("summary.json", "metrics.csv", "config.yaml")]
            + [_mtime_ns(p) for p in (self.dir / TRACE_DIR).glob("*")]
        )
        summ = None
        if summary is not None:
            summ = {
                k: _finite(summary.get(k))
                for k in (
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
            }
            summ.update(status=status.status, reason=status.reason or None)
        info = {
            "format": VIEW_FORMAT,
            "name": self.dir.resolve().name,
            "config": config,
            "summary": summ,
            "status": _status(status),
            "updated_s_ago": round(max(0.0, time.time() - newest / 1e9), 1),
            "metrics": _metrics(self.dir),
            "scene": scene,
            "frames": {
                "source": source,
                "every": every,
                "count": len(frames),
                "first_step": int(frames.steps[0]) if len(frames) else None,
                "last_step": int(frames.steps[-1]) if len(frames) else None,
                "stop": frames.stop,
                "generation": generation,
            },
            "notes": notes,
            "files": self.files(),
        }
        return info, frames

    def files(self) -> list[str]:
        """The trial's own files, relative to its directory (what ``/files/`` serves)."""
        names = [f for f in rundir.TRIAL_FILES if (self.dir / f).is_file()]
        snaps = self.dir / "snapshots"
        if snaps.is_dir():
            names += [f"snapshots/{p.name}" for p in sorted(snaps.glob("step_*.png"))]
        return names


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


def _encode(a: np.ndarray) -> dict[str, Any]:
    """An array for the page: little-endian bytes (f4, i4, i1 or u2), gzip'd, base64."""
    if a.dtype.kind == "f":
        a, name = a.astype("<f4"), "f4"
    elif a.dtype == np.int8:
        name = "i1"
    elif a.dtype.kind == "i":
        a, name = a.astype("<i4"), "i4"
    else:
        a, name = a.astype("<u2"), "u2"
    raw = np.ascontiguousarray(a).tobytes()
    return {
        "dtype": name,
        "shape": list(a.shape),
        "gzip_b64": base64.b64encode(gzip.compress(raw, compresslevel=6, mtime=0)).decode(),
    }


def frames_payload(frames: Trace, start: int = 0, *, generation: str = "") -> dict[str, Any]:
    """Frames ``start`` onwards, as ``/api/frames`` answers them.

    ``arrays`` maps ``steps`` (T,), ``puck_xy_m`` (T, N, 2), ``robot_poses``
    (T, R, 3), ``state`` (T, R) (indices into ``state_names``), ``carried``
    (T, R) (colour index, -1 none, -2 colour unknown), ``cache_points_m``
    (T, R, C, 2) and ``cache_sizes`` (T, R, C) to ``{dtype, shape, gzip_b64}``.
    """
    start = max(0, min(int(start), len(frames)))
    sl = slice(start, None)
    return {
        "start": start,
        "count": len(frames) - start,
        "generation": generation,
        "state_names": list(frames.state_names),
        "arrays": {
            "steps": _encode(frames.steps[sl]),
            "puck_xy_m": _encode(frames.puck_xy_m[sl]),
            "robot_poses": _encode(frames.robot_poses[sl]),
            "state": _encode(frames.state[sl]),
            "carried": _encode(frames.carried[sl]),
            "cache_points_m": _encode(frames.cache_points_m[sl]),
            "cache_sizes": _encode(frames.cache_sizes[sl]),
        },
    }


# --------------------------------------------------------------------------- the page


def _asset(name: str) -> str:
    return (VIEWER_DIR / name).read_text(encoding="utf-8")


def _json_for_script(obj: Any) -> str:
    """JSON that is safe inside a ``<script>`` element."""
    text = json.dumps(obj, separators=(",", ":"), allow_nan=False)
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


def page_html(*, embedded: dict[str, Any] | None = None) -> str:
    """The viewer page: served (assets linked, data fetched) or exported (all inline)."""
    html = _asset("index.html")
    if embedded is None:
        head = '<link rel="stylesheet" href="viewer.css">'
        body = '<script src="viewer.js"></script>'
    else:
        head = "<style>\n" + _asset("viewer.css") + "\n</style>"
        body = (
            '<script id="trial-data" type="application/json">'
            + _json_for_script(embedded)
            + "</script>\n<script>\n"
            + _asset("viewer.js").replace("</script", "<\\/script")
            + "\n</script>"
        )
    return html.replace("<!--HEAD-->", head).replace("<!--BODY-->", body)


def export_html(run_dir: str | Path, out_html: str | Path) -> Path:
    """Write the self-contained page of trial ``run_dir`` to ``out_html``; return its path.

    The file holds the page's code and the trial's data (as it stands: a
    running trial is exported up to its last flush) and loads nothing else.
    """
    src = TrialSource(run_dir)
    info, frames = src.snapshot()
    info = {**info, "exported": True, "files": []}
    data = {
        "trial": info,
        "frames": frames_payload(frames, 0, generation=info["frames"]["generation"]),
    }
    out = Path(out_html)
    if out.is_dir():
        raise ViewError(f"{out}: is a directory; give the file to write, e.g. {out / 'view.html'}")
    if not out.parent.is_dir():
        raise ViewError(f"{out.parent}: no such directory to write {out.name} in")
    return atomic_write(out, page_html(embedded=data))


# --------------------------------------------------------------------------- the server


def resolve_trial_file(root: Path, raw: str) -> Path | None:
    """The file that ``/files/<raw>`` names inside ``root``, or None (404).

    ``raw`` is the URL path after ``/files/``, still percent-encoded; it is
    decoded once.  Refused: empty parts, ``.`` and ``..``, absolute paths,
    backslashes, NUL, anything that resolves (symlinks followed) outside
    ``root``, and anything but a regular file.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as d:
    ...     root = Path(d)
    ...     _ = (root / "metrics.csv").write_text("step,pc\\n")
    ...     inside = resolve_trial_file(root, "metrics.csv") == (root / "metrics.csv").resolve()
    ...     outside = [resolve_trial_file(root, p) for p in ("../x", "%2e%2e/x", "/etc/passwd")]
    >>> inside, outside
    (True, [None, None, None])
    """
    rel = urllib.parse.unquote(raw, errors="strict")
    if not rel or "\x00" in rel or "\\" in rel or rel.startswith("/"):
        return None
    parts = rel.split("/")
    if any(p in ("", ".", "..") for p in parts):
        return None
    base = root.resolve()
    try:
        real = base.joinpath(*parts).resolve(strict=True)
    except (OSError, RuntimeError):
        return None
    if not real.is_relative_to(base) or not real.is_file():
        return None
    return real


def _is_loopback(host: str) -> bool:
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return host == "localhost"


class _Handler(http.server.BaseHTTPRequestHandler):
    server: ViewServer
    protocol_version = "HTTP/1.1"
    server_version = "cachecons-view"
    sys_version = ""

    def log_message(self, format: str, *args: Any) -> None:
        log.debug("%s %s", self.address_string(), format % args)

    def do_HEAD(self) -> None:
        self._answer(head=True)

    def do_GET(self) -> None:
        self._answer(head=False)

    def _refuse(self) -> None:
        self._send(
            405, b"read-only: GET and HEAD only\n", "text/plain", extra={"Allow": "GET, HEAD"}
        )

    do_POST = do_PUT = do_DELETE = do_PATCH = do_OPTIONS = _refuse

    def _send(
        self,
        code: int,
        body: bytes,
        ctype: str,
        *,
        head: bool = False,
        extra: dict[str, str] | None = None,
    ) -> None:
        self.send_response(code)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.send_header("X-Content-Type-Options", "nosniff")
        self.send_header("Referrer-Policy", "no-referrer")
        for k, v in (extra or {}).items():
            self.send_header(k, v)
        self.end_headers()
        if not head:
            self.wfile.write(body)

    def _not_found(self, head: bool) -> None:
        self._send(404, b"not found\n", "text/plain; charset=utf-8", head=head)

    def _json(self, obj: Any, head: bool) -> None:
        body = json.dumps(obj, separators=(",", ":"), allow_nan=False).encode()
        self._send(200, body, "application/json", head=head)

    def _answer(self, *, head: bool) -> None:
        if not self.server.host_allowed(self.headers.get("Host", "")):
            self._send(421, b"unexpected Host header\n", "text/plain", head=head)
            return
        url = urllib.parse.urlsplit(self.path)
        path = url.path
        try:
            if path in ("/", "/index.html"):
                body = page_html().encode()
                self._send(
                    200,
                    body,
                    "text/html; charset=utf-8",
                    head=head,
                    extra={"Content-Security-Policy": _CSP},
                )
            elif path in _STATIC:
                name, ctype = _STATIC[path]
                self._send(200, (VIEWER_DIR / name).read_bytes(), ctype, head=head)
            elif path == "/api/trial":
                self._json(self.server.source.snapshot()[0], head)
            elif path == "/api/frames":
                query = urllib.parse.parse_qs(url.query)
                try:
                    start = int(query.get("start", ["0"])[0])
                except ValueError:
                    self._send(400, b"start must be an integer\n", "text/plain", head=head)
                    return
                info, frames = self.server.source.snapshot()
                gen = info["frames"]["generation"]
                self._json(frames_payload(frames, start, generation=gen), head)
            elif path.startswith("/files/"):
                try:
                    real = resolve_trial_file(self.server.source.dir, path[len("/files/") :])
                except UnicodeDecodeError:
                    real = None
                if real is None:
                    self._not_found(head)
                    return
                ctype = {
                    ".csv": "text/csv; charset=utf-8",
                    ".json": "application/json",
                    ".yaml": "text/plain; charset=utf-8",
                    ".png": "image/png",
                    ".mp4": "video/mp4",
                }.get(real.suffix, "application/octet-stream")
                self._send(200, real.read_bytes(), ctype, head=head)
            elif path == "/favicon.ico":
                self._send(204, b"", "image/x-icon", head=head)
            else:
                self._not_found(head)
        except (BrokenPipeError, ConnectionResetError):
            pass
        except Exception as e:  # a bug or a file that changed shape: say so, keep serving
            log.exception("%s: %s", self.path, e)
            self._send(500, f"{type(e).__name__}: {e}\n".encode(), "text/plain", head=head)


class ViewServer(http.server.ThreadingHTTPServer):
    """The viewer's HTTP server for one trial directory (see the module docstring)."""

    daemon_threads = True

    def __init__(self, source: TrialSource, host: str, port: int) -> None:
        self.source = source
        self.host = host
        if ":" in host:
            self.address_family = socket.AF_INET6
        try:
            super().__init__((host, port), _Handler)
        except OSError as e:
            if e.errno == errno.EADDRINUSE:
                raise ViewError(
                    f"port {port} on {host} is in use (another viewer, or another program); "
                    f"choose a free one with --port, e.g. --port {port + 1}, or --port 0 for any"
                ) from None
            if e.errno == errno.EACCES:
                raise ViewError(
                    f"port {port} on {host}: permission denied; "
                    "choose a port above 1023 with --port"
                ) from None
            raise ViewError(f"cannot serve on {host} port {port}: {e.strerror}") from None

    def server_bind(self) -> None:
        # HTTPServer.server_bind looks the host's name up (getfqdn): no need, and slow offline
        socketserver.TCPServer.server_bind(self)
        self.server_name = self.host
        self.server_port = self.server_address[1]

    @property
    def port(self) -> int:
        return int(self.server_address[1])

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"

    def host_allowed(self, header: str) -> bool:
        """On a loopback address, only a loopback Host (a guard against DNS rebinding)."""
        if not _is_loopback(self.host):
            return True
        name = header.rsplit(":", 1)[0] if not header.endswith("]") else header
        name = name.strip("[]").lower()
        return _is_loopback(name)


def make_server(
    run_dir: str | Path, *, host: str = "127.0.0.1", port: int = DEFAULT_PORT
) -> ViewServer:
    """A :class:`ViewServer` for ``run_dir``, bound but not yet serving.

    Raises :class:`ViewError` for a directory that is not a trial, or a port
    that is in use."""
    return ViewServer(TrialSource(run_dir), host, port)


@contextlib.contextmanager
def serving(run_dir: str | Path, *, host: str = "127.0.0.1", port: int = 0):
    """Serve ``run_dir`` in a background thread for the ``with`` block; yields the server."""
    server = make_server(run_dir, host=host, port=port)
    thread = threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.1})
    thread.daemon = True
    thread.start()
    try:
        yield server
    finally:
        server.shutdown()
        server.server_close()
        thread.join(timeout=5)


# --------------------------------------------------------------------------- command line


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "view",
        help="replay a trial in the browser (or export it as one HTML file)",
        description="Serve the view of one trial directory on a local port and open the "
        "browser, or write it as one self-contained HTML file with --export.",
    )
    p.add_argument("run_dir", metavar="RUN_DIR", help="a trial's results directory")
    p.add_argument(
        "--port",
        type=int,
        default=DEFAULT_PORT,
        help=f"port to serve on (default {DEFAULT_PORT}; 0: any free one)",
    )
    p.add_argument(
        "--host", default="127.0.0.1", help="address to bind (default 127.0.0.1: this machine only)"
    )
    p.add_argument("--no-browser", action="store_true", help="do not open a browser")
    p.add_argument(
        "--export", metavar="OUT.html", help="write one self-contained HTML file instead of serving"
    )
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    if args.export:
        out = export_html(args.run_dir, args.export)
        print(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB): open it in any browser")
        return 0
    if not 0 <= args.port <= 65535:
        raise ViewError(f"--port must be in 0..65535, got {args.port}")
    server = make_server(args.run_dir, host=args.host, port=args.port)
    if not _is_loopback(args.host):
        log.warning("serving on %s: anyone who can reach this machine can see the trial", args.host)
    print(f"serving {args.run_dir} at {server.url} (Ctrl-C stops)", flush=True)
    if not args.no_browser:
        import webbrowser

        webbrowser.open(server.url)
    try:
        server.serve_forever(poll_interval=0.25)
    except KeyboardInterrupt:
        print("stopped")
    finally:
        server.server_close()
    return 0


__all__ = [
    "DEFAULT_PORT",
    "TrialSource",
    "ViewError",
    "ViewServer",
    "check_trial_dir",
    "export_html",
    "frames_payload",
    "make_server",
    "page_html",
    "resolve_trial_file",
    "serving",
    "trial_info",
]
