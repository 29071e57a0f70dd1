"""The emulator's YAML (``format: cachecons-srv1-emulator/1``): :class:`EmulatorConfig`.

The settings are described in the package docstring (:mod:`platforms.srv1.emulator`);
their schema is :class:`EmulatorFile` (:mod:`visionmap.schema`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal

import yaml
from pydantic import BeforeValidator, Field, create_model, field_validator

from platforms.srv1.drive import DRIVE_RANGES, DriveMapping
from platforms.srv1.tracker import MAX_TAG_ID
from visionmap.geometry import ARENA_SCALE_MAX, MAX_PUCKS
from visionmap.labels import MAX_PUCK_COLOURS
from visionmap.schema import SayKind, Schema, parse

FORMAT = "cachecons-srv1-emulator/1"
FAULT_KINDS = ("silent", "slow", "truncated", "wrong_header")
REPLIES = ("at_once", "after_run")


@dataclass(frozen=True)
class FaultSpec:
    """A fault injected into one robot's replies; see :mod:`platforms.srv1.emulator`."""

    robot: int
    kind: str
    after: int = 0
    count: int | None = None
    delay_s: float = 0.5

    def active(self, request: int) -> bool:
        """Whether this fault hits the robot's request number ``request`` (from 0)."""
        return request >= self.after and (self.count is None or request < self.after + self.count)


@dataclass(frozen=True)
class OverheadSpec:
    """The emulated overhead camera: where it is and what it sees."""

    port: int = 0
    image_size: tuple[int, int] = (1024, 1024)
    height_m: float = 2.4
    position_xy_m: tuple[float, float] = (0.0, 0.0)
    tilt_deg: float = 4.0
    yaw_deg: float = 0.0
    margin_m: float = 0.1
    tag_size_m: float = 0.08
    tag_height_m: float = 0.10
    jpeg_quality: int = 90


@dataclass(frozen=True)
class EmulatorConfig:
    """The whole emulator; see :mod:`platforms.srv1.emulator` for the YAML."""

    robots: tuple[tuple[int, int], ...]  # (port, tag) per robot
    seed: int = 0
    arena_scale: float = 1.0
    n_pucks: int = 40
    n_colours: int = 2
    host: str = "127.0.0.1"
    reply: str = "at_once"
    drive: DriveMapping = field(default_factory=DriveMapping)
    tag_offset_m: tuple[float, float] = (-0.05, 0.0)
    jpeg_quality: int = 85
    overhead: OverheadSpec = field(default_factory=OverheadSpec)
    faults: tuple[FaultSpec, ...] = ()


# --------------------------------------------------------------------------- the schema


class _File(Schema):
    """The emulator config's messages, as the srv1 config's: ``unknown setting``, and
    numbers told with their range."""

    say_kind: ClassVar[SayKind] = "always"
    key_called: ClassVar[str] = "setting"


def _finite_pair(value: Any) -> tuple[float, float]:
    if not (isinstance(value, list | tuple) and len(value) == 2):
        raise ValueError(f"must be a pair of numbers, got {value!r}")
    for v in value:
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise ValueError(f"must be a finite number, got {v!r}")
    return float(value[0]), float(value[1])


def _image_size(value: Any) -> tuple[int, int]:
    if not (isinstance(value, list | tuple) and len(value) == 2):
        raise ValueError(f"must be [width, height], got {value!r}")
    for v in value:
        if isinstance(v, bool) or not isinstance(v, int) or not 64 <= v <= 8192:
            raise ValueError(f"must be an integer in 64..8192, got {v!r}")
    return value[0], value[1]


Pair = Annotated[tuple[float, float], BeforeValidator(_finite_pair)]
Port = Annotated[int, Field(ge=0, le=65535)]
Quality = Annotated[int, Field(ge=10, le=100)]


def _number(lo: float = 0.0, hi: float = math.inf) -> Any:
    """A finite number in ``[lo, hi]``."""
    bounds = {"ge": lo} | ({"le": hi} if math.isfinite(hi) else {})
    return Annotated[float, Field(allow_inf_nan=False, **bounds)]


class _RobotFile(_File):
    port: Port = 0
    tag: int = Field(None, ge=0, le=MAX_TAG_ID)  # type: ignore[assignment]
    """The robot's tag; its index in ``robots`` by default."""


class _ArenaFile(_File):
    """``arena``: its scale, in the trial config's range (an arena too small for the robots
    and pucks is refused when the world is built, saying so)."""

    scale: float = Field(1.0, gt=0, le=ARENA_SCALE_MAX)


class _PucksFile(_File):
    count: int = Field(40, ge=0, le=MAX_PUCKS)
    colours: int = Field(2, ge=1, le=MAX_PUCK_COLOURS)


class _OverheadFile(_File):
    port: Port = 0
    image_size: Annotated[tuple[int, int], BeforeValidator(_image_size)] = (1024, 1024)
    height_m: _number(0.5, 20.0) = 2.4  # type: ignore[valid-type]
    position_xy_m: Pair = (0.0, 0.0)
    tilt_deg: _number(-45.0, 45.0) = 4.0  # type: ignore[valid-type]
    yaw_deg: _number(-360.0, 360.0) = 0.0  # type: ignore[valid-type]
    margin_m: _number(0.0, 5.0) = 0.1  # type: ignore[valid-type]
    tag_size_m: _number(0.01, 0.114) = 0.08  # type: ignore[valid-type]
    tag_height_m: _number(0.0, 0.4) = 0.10  # type: ignore[valid-type]
    jpeg_quality: Quality = 90


class _FaultFile(_File):
    robot: int = Field(ge=0)
    """One of the robots, by index (checked against ``robots``)."""
    kind: Literal[FAULT_KINDS]  # type: ignore[valid-type]
    after: int = Field(0, ge=0, le=2**31)
    count: int | None = Field(None, ge=1, le=2**31)
    delay_s: _number(0.0, 60.0) = 0.5  # type: ignore[valid-type]


_DriveFile = create_model(  # type: ignore[call-overload]
    "_DriveFile",
    __base__=_File,
    __doc__="``drive``: the emulated robots' :class:`DriveMapping` (the settings given).",
    **{
        name: (Annotated[float, bounds, Field(allow_inf_nan=False)], None)
        for name, bounds in DRIVE_RANGES.items()
    },
)


class EmulatorFile(_File):
    """The schema of the emulator's YAML (:mod:`platforms.srv1.emulator` describes it)."""

    format: Literal[FORMAT] = FORMAT  # type: ignore[valid-type]
    description: str = ""
    seed: int = Field(0, ge=0, le=2**31)
    arena: _ArenaFile = _ArenaFile()
    pucks: _PucksFile = _PucksFile()
    robots: list[_RobotFile]
    host: str = "127.0.0.1"
    reply: Literal[REPLIES] = "at_once"  # type: ignore[valid-type]
    drive: _DriveFile = None  # type: ignore[valid-type]
    tag_offset_m: Pair = (-0.05, 0.0)
    jpeg_quality: Quality = 85
    overhead: _OverheadFile = _OverheadFile()
    faults: list[_FaultFile] = Field(default_factory=list)

    @field_validator("robots", mode="before")
    @classmethod
    def _some(cls, value: Any) -> Any:
        if not (isinstance(value, list) and value):
            raise ValueError(f"must be a non-empty list, got {value!r}")
        return value

    @field_validator("faults", mode="before")
    @classmethod
    def _none(cls, value: Any) -> Any:
        return [] if value is None else value


# --------------------------------------------------------------------------- the config


def emulator_config_from_dict(d: Any) -> EmulatorConfig:
    """Check plain data (the YAML) into an :class:`EmulatorConfig`; ``ValueError`` names the key."""
    if not isinstance(d, Mapping):
        raise ValueError(f"the config: must be a mapping, got {d!r}")
    f = parse(EmulatorFile, dict(d))
    robots = tuple((r.port, i if r.tag is None else r.tag) for i, r in enumerate(f.robots))
    tags = [t for _, t in robots]
    if len(set(tags)) != len(tags):
        raise ValueError(f"robots: every robot needs its own tag, got {tags}")
    for i, fault in enumerate(f.faults):
        if fault.robot >= len(robots):
            raise ValueError(
                f"faults[{i}].robot: must be an integer in 0..{len(robots) - 1}, got {fault.robot}"
            )
    drive = DriveMapping(**({} if f.drive is None else f.drive.model_dump(exclude_unset=True)))
    return EmulatorConfig(
        robots=robots,
        seed=f.seed,
        arena_scale=f.arena.scale,
        n_pucks=f.pucks.count,
        n_colours=f.pucks.colours,
        host=f.host,
        reply=f.reply,
        drive=drive,
        tag_offset_m=f.tag_offset_m,
        jpeg_quality=f.jpeg_quality,
        overhead=OverheadSpec(**f.overhead.model_dump()),
        faults=tuple(FaultSpec(**fault.model_dump()) for fault in f.faults),
    )


def load_emulator_config(path: str | Path) -> EmulatorConfig:
    """Read an emulator config YAML; errors name the file and the key."""
    p = Path(path)
    try:
        data = yaml.safe_load(p.read_text())
    except FileNotFoundError:
        raise ValueError(f"{p}: no such file") from None
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as e:
        raise ValueError(f"{p}: cannot be read as YAML ({e})") from None
    try:
        return emulator_config_from_dict(data)
    except ValueError as e:
        raise ValueError(f"{p}: {e}") from None


__all__ = [
    "FAULT_KINDS",
    "FORMAT",
    "REPLIES",
    "EmulatorConfig",
    "FaultSpec",
    "OverheadSpec",
    "emulator_config_from_dict",
    "load_emulator_config",
]
