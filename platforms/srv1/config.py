"""The srv1 platform's YAML: the robots, the overhead camera and the drive.

A trial names it in ``platform.params.config`` (or gives the same mapping
inline as ``platform.params``).  Relative paths in the file are relative to
the file's folder; inline ones to the working directory::

    format: cachecons-srv1/1
    resolution: [320, 240]          # every robot's, unless it says otherwise
    timeout_s: 1.0                  # of every reply (and connect)
    retry: {first_s: 0.5, longest_s: 10.0}   # reconnect back-off
    robots:
      - {id: 113, host: 192.168.0.113, port: 10001, tag: 0,
         calibration: robot113_320x240.npz, palette: srv1,
         tag_offset_m: [-0.03, 0.0], tag_yaw_rad: 0.0}
    overhead:
      source: 0                     # a capture device, a URL, or a folder of images
      timeout_s: 2.0
      tags: {homography: tags.yaml, hold_s: 1.0, size_m: 0.08}
      pucks: {homography: pucks.yaml, palette: srv1}   # optional
    drive: {run_s: 0.075, speed_at_100_m_s: 0.201, track_m: 0.10, wait_for_run: true}
    log_every_s: 10
    lost_after_s: 5.0               # the overhead camera gone, or every robot down: fail

``palette`` is a built-in palette's name (``srv1``, ``sim``) or a path.  A
robot's ``tag_offset_m`` is where its tag's centre is in the robot frame
(x forward, y left, from the point below the camera), and ``tag_yaw_rad``
the angle of the tag's x axis from the robot's heading.

Everything is checked here, once, into frozen dataclasses; messages name the
setting as ``robots[1].calibration: ...``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from platforms.srv1.client import DEFAULT_PORT, RESOLUTION_COMMANDS
from platforms.srv1.drive import DriveMapping
from platforms.srv1.tracker import as_homography
from visionmap import calibration as C
from visionmap.palette import Palette, builtin_palette_path, load_palette
from visionmap.suggest import did_you_mean

FORMAT = "cachecons-srv1/1"


@dataclass(frozen=True, eq=False)
class RobotSpec:
    """One robot of the arena.

    Attributes
    ----------
    id : str
        Its name in logs and timings (the config's ``id``).
    host : str
    port : int
    tag : int
        The tag36h11 id on its top.
    calibration : Calibration
    palette : Palette
    resolution : (int, int)
    tag_offset_m : (float, float)
    tag_yaw_rad : float
    """

    id: str
    host: str
    port: int
    tag: int
    calibration: C.Calibration
    palette: Palette
    resolution: tuple[int, int]
    tag_offset_m: tuple[float, float] = (0.0, 0.0)
    tag_yaw_rad: float = 0.0


@dataclass(frozen=True)
class RetrySpec:
    """Reconnect back-off: the first delay, doubled per failure in a row up to the longest."""

    first_s: float = 0.5
    longest_s: float = 10.0


@dataclass(frozen=True, eq=False)
class TagsSpec:
    """The tags' homography (image to the plane of the robots' tops) and tracking settings."""

    homography: np.ndarray
    hold_s: float = 1.0
    size_m: float | None = None
    quad_decimate: float = 2.0


@dataclass(frozen=True, eq=False)
class PucksSpec:
    """Puck tracking from above: the homography of the pucks' top plane and a palette."""

    homography: np.ndarray
    palette: Palette


@dataclass(frozen=True, eq=False)
class OverheadSpec:
    """The overhead camera: its source and what is tracked in its images.

    ``source`` is an int (an OpenCV capture device), a URL (``http(s)://``
    fetches one image per request; any other scheme is opened by OpenCV as a
    stream) or a folder of images, read in name order.
    """

    source: int | str
    tags: TagsSpec
    pucks: PucksSpec | None = None
    timeout_s: float = 2.0


@dataclass(frozen=True)
class DriveSpec:
    """The drive: the command mapping, and whether each step waits for its run to end."""

    mapping: DriveMapping = field(default_factory=DriveMapping)
    wait_for_run: bool = True


@dataclass(frozen=True, eq=False)
class SRV1Config:
    """The whole srv1 platform config."""

    robots: tuple[RobotSpec, ...]
    overhead: OverheadSpec
    drive: DriveSpec = field(default_factory=DriveSpec)
    timeout_s: float = 1.0
    connect_timeout_s: float = 1.0
    retry: RetrySpec = field(default_factory=RetrySpec)
    log_every_s: float = 10.0
    lost_after_s: float = 5.0
    """How long the overhead camera may give no frame, or every robot be down,
    before the platform stops the robots and the trial fails."""
    source: str = "<inline>"


# --------------------------------------------------------------------------- parsing


class _Reader:
    """Checks one mapping of the config, naming each setting by its path."""

    def __init__(self, data: Any, path: str, base: Path) -> None:
        if not isinstance(data, Mapping):
            raise ValueError(f"{path or 'the config'}: must be a mapping, got {data!r}")
        self.data = data
        self.path = path
        self.base = base

    def where(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def only(self, allowed: tuple[str, ...]) -> None:
        for key in self.data:
            if key not in allowed:
                raise ValueError(
                    f"{self.where(str(key))}: unknown setting{did_you_mean(str(key), allowed)} "
                    f"(allowed: {', '.join(allowed)})"
                )

    def get(self, key: str, default: Any = None) -> Any:
        return self.data.get(key, default)

    def number(
        self, key: str, default: float, *, lo: float = 0.0, hi: float = math.inf, zero: bool = False
    ) -> float:
        """A finite number in ``(lo, hi]`` (``[lo, hi]`` with ``zero``; any with ``lo=-inf``)."""
        v = self.data.get(key, default)
        ok = not isinstance(v, bool) and isinstance(v, int | float) and math.isfinite(v)
        if ok and not (lo <= v <= hi if zero else lo < v <= hi):
            ok = False
        if not ok:
            if not math.isfinite(lo):
                limit = ""
            else:
                limit = (" in [" if zero else " in (") + f"{lo:g}, {hi:g}]"
                if not math.isfinite(hi):
                    limit = f" >= {lo:g}" if zero else f" > {lo:g}"
            raise ValueError(f"{self.where(key)}: must be a number{limit}, got {v!r}")
        return float(v)

    def integer(self, key: str, default: int | None = None, *, lo: int = 0, hi: int = 2**31) -> int:
        v = self.data.get(key, default)
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
            raise ValueError(f"{self.where(key)}: must be an integer in {lo}..{hi}, got {v!r}")
        return v

    def flag(self, key: str, default: bool) -> bool:
        v = self.data.get(key, default)
        if not isinstance(v, bool):
            raise ValueError(f"{self.where(key)}: must be true or false, got {v!r}")
        return v

    def text(self, key: str) -> str:
        v = self.data.get(key)
        if not (isinstance(v, str) and v):
            raise ValueError(f"{self.where(key)}: must be a non-empty string, got {v!r}")
        return v

    def file(self, key: str) -> Path:
        p = Path(self.text(key))
        return p if p.is_absolute() else self.base / p

    def pair(self, key: str, default: tuple[float, float]) -> tuple[float, float]:
        v = self.data.get(key, default)
        if not (
            isinstance(v, list | tuple)
            and len(v) == 2
            and all(
                isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)
                for x in v
            )
        ):
            raise ValueError(f"{self.where(key)}: must be a pair of numbers, got {v!r}")
        return float(v[0]), float(v[1])

    def sub(self, key: str, default: Any = None) -> _Reader:
        return _Reader(
            self.data.get(key, default if default is not None else {}), self.where(key), self.base
        )


def _palette(r: _Reader, key: str, default: str | None = None) -> Palette:
    name = r.get(key, default)
    if not (isinstance(name, str) and name):
        raise ValueError(f"{r.where(key)}: must be a palette name or path, got {name!r}")
    try:
        if "/" in name or name.endswith((".yaml", ".yml")):
            p = Path(name)
            return load_palette(p if p.is_absolute() else r.base / p)
        return load_palette(builtin_palette_path(name))
    except ValueError as e:
        raise ValueError(f"{r.where(key)}: {e}") from None


def _homography(r: _Reader, key: str) -> np.ndarray:
    v = r.get(key)
    try:
        if isinstance(v, str):
            return as_homography(r.file(key))
        return as_homography(v, r.where(key))
    except ValueError as e:
        raise ValueError(f"{r.where(key)}: {e}") from None


def _resolution(r: _Reader, key: str, default: Any) -> tuple[int, int]:
    v = r.get(key, default)
    size = tuple(v) if isinstance(v, list | tuple) else None
    if size not in RESOLUTION_COMMANDS:
        known = ", ".join(f"[{w}, {h}]" for w, h in RESOLUTION_COMMANDS)
        raise ValueError(f"{r.where(key)}: must be one of {known}, got {v!r}")
    return size  # type: ignore[return-value]


_TOP = (
    "format",
    "robots",
    "overhead",
    "drive",
    "resolution",
    "timeout_s",
    "connect_timeout_s",
    "retry",
    "log_every_s",
    "lost_after_s",
    "description",
)
_ROBOT = (
    "id",
    "host",
    "port",
    "tag",
    "calibration",
    "palette",
    "resolution",
    "tag_offset_m",
    "tag_yaw_rad",
)
_OVERHEAD = ("source", "timeout_s", "tags", "pucks")
_TAGS = ("homography", "hold_s", "size_m", "quad_decimate")
_PUCKS = ("homography", "palette")
_DRIVE = tuple(f.name for f in fields(DriveMapping)) + ("wait_for_run",)


def parse_config(data: Any, *, base: str | Path = ".", source: str = "<inline>") -> SRV1Config:
    """Check a config mapping and load what it names (calibrations, palettes, homographies).

    Nothing is connected to.  Raises ``ValueError`` naming the setting."""
    top = _Reader(data, "", Path(base))
    top.only(_TOP)
    fmt = top.get("format", FORMAT)
    if fmt != FORMAT:
        raise ValueError(f"format: must be {FORMAT!r}, got {fmt!r}")
    robots = _robots(top, _resolution(top, "resolution", [320, 240]))
    overhead = _overhead(top)
    drive = _drive(top)
    retry = _retry(top)
    timeout = top.number("timeout_s", 1.0, hi=60.0)
    return SRV1Config(
        robots=robots,
        overhead=overhead,
        drive=drive,
        timeout_s=timeout,
        connect_timeout_s=top.number("connect_timeout_s", timeout, hi=60.0),
        retry=retry,
        log_every_s=top.number("log_every_s", 10.0, hi=1e6),
        lost_after_s=top.number("lost_after_s", 5.0, hi=3600.0),
        source=source,
    )


def _robots(top: _Reader, resolution: tuple[int, int]) -> tuple[RobotSpec, ...]:
    """``robots``: each robot (at ``resolution`` unless it says otherwise), each one distinct."""
    raw = top.get("robots")
    if not (isinstance(raw, list) and raw):
        raise ValueError(f"robots: must be a non-empty list of robots, got {raw!r}")
    robots = tuple(
        _robot(_Reader(r, f"robots[{i}]", top.base), i, resolution) for i, r in enumerate(raw)
    )
    for what, key in (
        ("id", lambda s: s.id),
        ("tag", lambda s: s.tag),
        ("host and port", lambda s: (s.host, s.port)),
    ):
        seen: dict[Any, int] = {}
        for i, s in enumerate(robots):
            k = key(s)
            if k in seen:
                raise ValueError(f"robots[{i}]: the same {what} as robots[{seen[k]}] ({k!r})")
            seen[k] = i
    return robots


def _robot(r: _Reader, i: int, resolution: tuple[int, int]) -> RobotSpec:
    """``robots[i]``, with its calibration loaded and checked against its resolution."""
    r.only(_ROBOT)
    rid = r.get("id", i)
    if isinstance(rid, bool) or not isinstance(rid, int | str) or rid == "":
        raise ValueError(f"robots[{i}].id: must be a number or a name, got {rid!r}")
    size = _resolution(r, "resolution", list(resolution))
    cal_path = r.file("calibration")
    try:
        cal = C.load(cal_path)
    except ValueError as e:
        raise ValueError(f"robots[{i}].calibration: {e}") from None
    if cal.image_size != size:
        raise ValueError(
            f"robots[{i}].calibration: {cal_path} is for "
            f"{cal.image_size[0]}x{cal.image_size[1]}, the robot's resolution is "
            f"{size[0]}x{size[1]}"
        )
    return RobotSpec(
        id=str(rid),
        host=r.text("host"),
        port=r.integer("port", DEFAULT_PORT, lo=1, hi=65535),
        tag=r.integer("tag", lo=0, hi=586),
        calibration=cal,
        palette=_palette(r, "palette", "srv1"),
        resolution=size,
        tag_offset_m=r.pair("tag_offset_m", (0.0, 0.0)),
        tag_yaw_rad=r.number("tag_yaw_rad", 0.0, lo=-math.inf),
    )


def _overhead(top: _Reader) -> OverheadSpec:
    """``overhead``: its source, the tags' tracking and, if given, the pucks'."""
    ov = top.sub("overhead")
    ov.only(_OVERHEAD)
    src = _overhead_source(ov)
    tg = ov.sub("tags")
    tg.only(_TAGS)
    if "homography" not in tg.data:
        raise ValueError("overhead.tags.homography: required (image to the plane of the tags)")
    tags = TagsSpec(
        homography=_homography(tg, "homography"),
        hold_s=tg.number("hold_s", 1.0, zero=True),
        size_m=tg.number("size_m", 0.0) if "size_m" in tg.data else None,
        quad_decimate=tg.number("quad_decimate", 2.0, lo=1.0, zero=True),
    )
    pucks = None
    if ov.get("pucks") is not None:
        pk = ov.sub("pucks")
        pk.only(_PUCKS)
        pucks = PucksSpec(_homography(pk, "homography"), _palette(pk, "palette"))
    return OverheadSpec(src, tags, pucks, ov.number("timeout_s", 2.0, hi=60.0))


def _overhead_source(ov: _Reader) -> int | str:
    """``overhead.source``: a capture device, a URL, or a folder (made absolute)."""
    src = ov.get("source")
    if isinstance(src, bool) or not (
        (isinstance(src, int) and src >= 0) or (isinstance(src, str) and src)
    ):
        raise ValueError(
            f"overhead.source: must be a capture device number, a URL or a folder, got {src!r}"
        )
    if isinstance(src, str) and "://" not in src:
        folder = Path(src) if Path(src).is_absolute() else ov.base / src
        if not folder.is_dir():
            raise ValueError(f"overhead.source: {folder} is not a folder (nor a URL)")
        src = str(folder)
    return src


def _drive(top: _Reader) -> DriveSpec:
    """``drive``: the command mapping and ``wait_for_run``."""
    dr = top.sub("drive")
    dr.only(_DRIVE)
    defaults = DriveMapping()
    values = {
        f.name: dr.number(f.name, getattr(defaults, f.name))
        for f in fields(DriveMapping)
        if f.name in dr.data
    }
    try:
        mapping = DriveMapping(**values)
    except ValueError as e:  # DriveMapping's own ranges, said as "run_s must be ..."
        raise ValueError(f"drive.{e}") from None
    return DriveSpec(mapping, dr.flag("wait_for_run", True))


def _retry(top: _Reader) -> RetrySpec:
    """``retry``: the reconnect back-off, its longest delay no shorter than its first."""
    rt = top.sub("retry")
    rt.only(("first_s", "longest_s"))
    retry = RetrySpec(
        rt.number("first_s", 0.5, hi=600, zero=True), rt.number("longest_s", 10.0, hi=3600)
    )
    if retry.longest_s < retry.first_s:
        raise ValueError(
            f"retry.longest_s: must be >= first_s ({retry.first_s:g}), got {retry.longest_s:g}"
        )
    return retry


def load_config(path: str | Path) -> SRV1Config:
    """Read and check a platform YAML file; relative paths in it are relative to its folder."""
    p = Path(path)
    try:
        text = p.read_text()
    except FileNotFoundError:
        raise ValueError(f"{p}: no such file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ValueError(f"{p}: cannot be read ({e})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise ValueError(f"{p}: not valid YAML: {e}") from None
    try:
        return parse_config(data, base=p.parent, source=str(p))
    except ValueError as e:
        raise ValueError(f"{p}: {e}") from None


def config_from_params(params: Mapping[str, Any]) -> SRV1Config:
    """The config a trial's ``platform.params`` give: ``{config: PATH}`` or the mapping inline.

    Messages start with the trial config's path (``platform.params.config: ...``)."""
    if "config" in params:
        extra = [k for k in params if k != "config"]
        if extra:
            raise ValueError(
                f"platform.params.{extra[0]}: give either 'config' (a file) or the settings "
                "inline, not both"
            )
        path = params["config"]
        if not (isinstance(path, str) and path):
            raise ValueError(f"platform.params.config: must be a file path, got {path!r}")
        try:
            return load_config(path)
        except ValueError as e:
            raise ValueError(f"platform.params.config: {e}") from None
    if not params:
        raise ValueError(
            "platform.params.config: required: the srv1 platform's YAML file "
            "(robots, overhead camera, homography; see docs/hardware.md)"
        )
    try:
        return parse_config(dict(params), source="platform.params")
    except ValueError as e:
        raise ValueError(f"platform.params.{e}") from None


__all__ = [
    "FORMAT",
    "DriveSpec",
    "OverheadSpec",
    "PucksSpec",
    "RetrySpec",
    "RobotSpec",
    "SRV1Config",
    "TagsSpec",
    "config_from_params",
    "load_config",
    "parse_config",
]
