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

The file's schema is :class:`SRV1File` (:mod:`visionmap.schema`); what it
names is then loaded into frozen dataclasses.  Messages name the setting as
``robots[1].calibration: ...``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal

import numpy as np
import yaml
from pydantic import (
    BeforeValidator,
    Field,
    ValidationInfo,
    create_model,
    field_validator,
    model_validator,
)
from pydantic.fields import FieldInfo

from platforms.srv1.client import DEFAULT_PORT, RESOLUTION_COMMANDS
from platforms.srv1.drive import DRIVE_RANGES, DriveMapping
from platforms.srv1.tracker import (
    MAX_TAG_ID,
    TRACKER_RANGES,
    load_homography,
    validate_homography,
)
from visionmap import calibration as C
from visionmap.palette import Palette, builtin_palette_path, load_palette
from visionmap.schema import SayKind, Schema, parse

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


# --------------------------------------------------------------------------- the schema


class _File(Schema):
    """The srv1 config's messages: ``unknown setting``, and numbers told with their range."""

    say_kind: ClassVar[SayKind] = "always"
    key_called: ClassVar[str] = "setting"


def _path(base: Path, name: str) -> Path:
    p = Path(name)
    return p if p.is_absolute() else base / p


def _resolution(value: Any) -> tuple[int, int]:
    size = tuple(value) if isinstance(value, list | tuple) else None
    if size not in RESOLUTION_COMMANDS:
        known = ", ".join(f"[{w}, {h}]" for w, h in RESOLUTION_COMMANDS)
        raise ValueError(f"must be one of {known}, got {value!r}")
    return size  # type: ignore[return-value]


def _non_empty(what: str) -> Any:
    def check(value: Any) -> str:
        if not (isinstance(value, str) and value):
            raise ValueError(f"must be {what}, got {value!r}")
        return value

    return Annotated[str, BeforeValidator(check)]


def _pair(value: Any) -> tuple[float, float]:
    if not (
        isinstance(value, list | tuple)
        and len(value) == 2
        and all(
            isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)
            for x in value
        )
    ):
        raise ValueError(f"must be a pair of numbers, got {value!r}")
    return float(value[0]), float(value[1])


def _source(value: Any, info: ValidationInfo) -> int | str:
    """A capture device, a URL, or a folder (made absolute: the config's ``base``)."""
    if isinstance(value, bool) or not (
        (isinstance(value, int) and value >= 0) or (isinstance(value, str) and value)
    ):
        raise ValueError(f"must be a capture device number, a URL or a folder, got {value!r}")
    if isinstance(value, str) and "://" not in value:
        folder = _path(info.context["base"], value)
        if not folder.is_dir():
            raise ValueError(f"{folder} is not a folder (nor a URL)")
        value = str(folder)
    return value


def _homography(value: Any) -> str | np.ndarray:
    """A homography's file (loaded once the config has passed), or its 3x3 matrix inline."""
    if isinstance(value, str) and value:
        return value
    return validate_homography(value)


def _robot_id(value: Any) -> int | str:
    if isinstance(value, bool) or not isinstance(value, int | str) or value == "":
        raise ValueError(f"must be a number or a name, got {value!r}")
    return value


def _within(bounds: FieldInfo) -> Any:
    """A finite number in ``bounds``: a range stated where what it sets is (the tracker's,
    the drive's)."""
    return Annotated[float, bounds, Field(allow_inf_nan=False)]


Resolution = Annotated[tuple[int, int], BeforeValidator(_resolution)]
Homography = Annotated[Any, BeforeValidator(_homography)]
Seconds = Annotated[float, Field(gt=0, le=60, allow_inf_nan=False)]
_Palette = _non_empty("a palette name or path")
_Real = Annotated[float, Field(allow_inf_nan=False)]


class _RobotFile(_File):
    """``robots[i]``: one robot; ``resolution`` is the config's unless it says otherwise."""

    id: Annotated[int | str, BeforeValidator(_robot_id)] | None = None
    """Its name in logs; its index in ``robots`` by default."""
    host: _non_empty("a non-empty string")  # type: ignore[valid-type]
    port: int = Field(DEFAULT_PORT, ge=1, le=65535)
    tag: int = Field(ge=0, le=MAX_TAG_ID)
    calibration: _non_empty("a non-empty string")  # type: ignore[valid-type]
    palette: _Palette = "srv1"  # type: ignore[valid-type]
    resolution: Resolution | None = None
    tag_offset_m: Annotated[tuple[float, float], BeforeValidator(_pair)] = (0.0, 0.0)
    tag_yaw_rad: _Real = 0.0


class _TagsFile(_File):
    homography: Homography = Field(description="image to the plane of the tags")
    hold_s: _within(TRACKER_RANGES["hold_s"]) = 1.0  # type: ignore[valid-type]
    size_m: _within(TRACKER_RANGES["tag_size_m"]) | None = None  # type: ignore[valid-type]
    quad_decimate: _within(TRACKER_RANGES["quad_decimate"]) = 2.0  # type: ignore[valid-type]


class _PucksFile(_File):
    homography: Homography
    palette: _Palette  # type: ignore[valid-type]


class _OverheadFile(_File):
    source: Annotated[int | str, BeforeValidator(_source)]
    """A capture device, a URL, or a folder of images (relative to the config's folder)."""
    timeout_s: Seconds = 2.0
    tags: _TagsFile
    pucks: _PucksFile | None = None

    @model_validator(mode="before")
    @classmethod
    def _tags(cls, data: Any) -> Any:
        """``tags`` has a required setting: say that one, not ``tags``."""
        return {"tags": {}, **data} if isinstance(data, dict) else data


_DriveFile = create_model(  # type: ignore[call-overload]
    "_DriveFile",
    __base__=_File,
    __doc__="``drive``: :class:`DriveMapping`'s settings (those given) and ``wait_for_run``.",
    wait_for_run=(bool, True),
    **{name: (_within(bounds), None) for name, bounds in DRIVE_RANGES.items()},
)


class _RetryFile(_File):
    first_s: Annotated[float, Field(ge=0, le=600, allow_inf_nan=False)] = 0.5
    longest_s: Annotated[float, Field(gt=0, le=3600, allow_inf_nan=False)] = 10.0

    @field_validator("longest_s")
    @classmethod
    def _no_shorter(cls, value: float, info: ValidationInfo) -> float:
        first = info.data.get("first_s", value)
        if value < first:
            raise ValueError(f"must be >= first_s ({first:g}), got {value:g}")
        return value


class SRV1File(_File):
    """The schema of the srv1 platform's YAML (the module docstring shows one)."""

    format: Literal["cachecons-srv1/1"] = FORMAT
    description: str = ""
    resolution: Resolution = (320, 240)
    robots: list[_RobotFile]
    overhead: _OverheadFile
    drive: _DriveFile = None  # type: ignore[valid-type]
    timeout_s: Seconds = 1.0
    connect_timeout_s: Seconds = None  # type: ignore[assignment]
    """The connect's timeout; ``timeout_s`` by default (a default is not validated)."""
    retry: _RetryFile = _RetryFile()
    log_every_s: Annotated[float, Field(gt=0, le=1e6, allow_inf_nan=False)] = 10.0
    lost_after_s: Annotated[float, Field(gt=0, le=3600, allow_inf_nan=False)] = 5.0

    @field_validator("robots", mode="before")
    @classmethod
    def _some(cls, value: Any) -> Any:
        if not (isinstance(value, list) and value):
            raise ValueError(f"must be a non-empty list of robots, got {value!r}")
        return value


# --------------------------------------------------------------------------- loading


def _palette(where: str, name: str, base: Path) -> Palette:
    try:
        if "/" in name or name.endswith((".yaml", ".yml")):
            return load_palette(_path(base, name))
        return load_palette(builtin_palette_path(name))
    except ValueError as e:
        raise ValueError(f"{where}: {e}") from None


def _load_homography(where: str, value: str | np.ndarray, base: Path) -> np.ndarray:
    """The homography a setting gives: its matrix, or the file it names, loaded."""
    if not isinstance(value, str):
        return value
    try:
        return load_homography(_path(base, value))
    except ValueError as e:
        raise ValueError(f"{where}: {e}") from None


def parse_config(data: Any, *, base: str | Path = ".", source: str = "<inline>") -> SRV1Config:
    """Check a config mapping and load what it names (calibrations, palettes, homographies).

    Nothing is connected to.  Raises ``ValueError`` naming the setting."""
    if not isinstance(data, Mapping):
        raise ValueError(f"the config: must be a mapping, got {data!r}")
    base = Path(base)
    f = parse(SRV1File, dict(data), context={"base": base})
    return SRV1Config(
        robots=_robots(f, base),
        overhead=_overhead(f.overhead, base),
        drive=_drive(f.drive),
        timeout_s=f.timeout_s,
        connect_timeout_s=f.timeout_s if f.connect_timeout_s is None else f.connect_timeout_s,
        retry=RetrySpec(f.retry.first_s, f.retry.longest_s),
        log_every_s=f.log_every_s,
        lost_after_s=f.lost_after_s,
        source=source,
    )


def _robots(f: SRV1File, base: Path) -> tuple[RobotSpec, ...]:
    """``robots``: each robot (at the config's resolution unless it says otherwise), each one
    distinct."""
    robots = tuple(_robot(r, i, f.resolution, base) for i, r in enumerate(f.robots))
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


def _robot(r: _RobotFile, i: int, resolution: tuple[int, int], base: Path) -> RobotSpec:
    """``robots[i]``, with its calibration loaded and checked against its resolution."""
    size = resolution if r.resolution is None else r.resolution
    cal_path = _path(base, r.calibration)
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
        id=str(i if r.id is None else r.id),
        host=r.host,
        port=r.port,
        tag=r.tag,
        calibration=cal,
        palette=_palette(f"robots[{i}].palette", r.palette, base),
        resolution=size,
        tag_offset_m=r.tag_offset_m,
        tag_yaw_rad=r.tag_yaw_rad,
    )


def _overhead(ov: _OverheadFile, base: Path) -> OverheadSpec:
    """``overhead``: its source, the tags' tracking and, if given, the pucks'."""
    tg, pk = ov.tags, ov.pucks
    tags = TagsSpec(
        homography=_load_homography("overhead.tags.homography", tg.homography, base),
        hold_s=tg.hold_s,
        size_m=tg.size_m,
        quad_decimate=tg.quad_decimate,
    )
    pucks = None
    if pk is not None:
        pucks = PucksSpec(
            _load_homography("overhead.pucks.homography", pk.homography, base),
            _palette("overhead.pucks.palette", pk.palette, base),
        )
    return OverheadSpec(ov.source, tags, pucks, ov.timeout_s)


def _drive(dr: Any) -> DriveSpec:
    """``drive``: the command mapping (the settings given) and ``wait_for_run``."""
    if dr is None:
        return DriveSpec()
    values = dr.model_dump(exclude_unset=True)
    wait = values.pop("wait_for_run", True)
    return DriveSpec(DriveMapping(**values), wait)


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
