"""The emulator's YAML (``format: cachecons-srv1-emulator/1``): :class:`EmulatorConfig`.

The settings are described in the package docstring (:mod:`platforms.srv1.emulator`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from platforms.srv1.drive import DriveMapping
from visionmap.suggest import did_you_mean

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


def _check_keys(where: str, d: Any, allowed: tuple[str, ...]) -> Mapping[str, Any]:
    if not isinstance(d, Mapping):
        raise ValueError(f"{where or 'the config'}: must be a mapping, got {d!r}")
    for k in d:
        if k not in allowed:
            path = f"{where}.{k}" if where else str(k)
            raise ValueError(
                f"{path}: unknown setting{did_you_mean(str(k), allowed)} "
                f"(allowed: {', '.join(allowed)})"
            )
    return d


def _num(where: str, v: Any, lo: float = 0.0, hi: float = math.inf) -> float:
    if (
        isinstance(v, bool)
        or not isinstance(v, int | float)
        or not (math.isfinite(v) and lo <= v <= hi)
    ):
        if not math.isfinite(lo):
            what = "a finite number"
        elif not math.isfinite(hi):
            what = f"a number >= {lo:g}"
        else:
            what = f"a number in [{lo:g}, {hi:g}]"
        raise ValueError(f"{where}: must be {what}, got {v!r}")
    return float(v)


def _int(where: str, v: Any, lo: int = 0, hi: int = 2**31) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise ValueError(f"{where}: must be an integer in {lo}..{hi}, got {v!r}")
    return v


def _pair(where: str, v: Any) -> tuple[float, float]:
    if not (isinstance(v, list | tuple) and len(v) == 2):
        raise ValueError(f"{where}: must be a pair of numbers, got {v!r}")
    return _num(where, v[0], -math.inf), _num(where, v[1], -math.inf)


_TOP = (
    "format",
    "description",
    "seed",
    "arena",
    "pucks",
    "robots",
    "host",
    "reply",
    "drive",
    "tag_offset_m",
    "jpeg_quality",
    "overhead",
    "faults",
)


def emulator_config_from_dict(d: Any) -> EmulatorConfig:
    """Check plain data (the YAML) into an :class:`EmulatorConfig`; ``ValueError`` names the key."""
    top = _check_keys("", d, _TOP)
    if top.get("format", FORMAT) != FORMAT:
        raise ValueError(f"format: must be {FORMAT!r}, got {top.get('format')!r}")
    robots = _robots(top.get("robots"))
    arena = _check_keys("arena", top.get("arena", {}), ("scale",))
    pucks = _check_keys("pucks", top.get("pucks", {}), ("count", "colours"))
    reply = _one_of("reply", top.get("reply", "at_once"), REPLIES)
    drive = _drive(top.get("drive", {}))
    overhead = _overhead(top.get("overhead", {}))
    faults = _faults(top.get("faults") or [], len(robots))
    return EmulatorConfig(
        robots=robots,
        seed=_int("seed", top.get("seed", 0)),
        arena_scale=_num("arena.scale", arena.get("scale", 1.0), 0.1, 16.0),
        n_pucks=_int("pucks.count", pucks.get("count", 40), 0, 5000),
        n_colours=_int("pucks.colours", pucks.get("colours", 2), 1, 8),
        host=str(top.get("host", "127.0.0.1")),
        reply=reply,
        drive=drive,
        tag_offset_m=_pair("tag_offset_m", top.get("tag_offset_m", [-0.05, 0.0])),
        jpeg_quality=_int("jpeg_quality", top.get("jpeg_quality", 85), 10, 100),
        overhead=overhead,
        faults=faults,
    )


def _one_of(where: str, v: Any, allowed: tuple[str, ...]) -> str:
    if v not in allowed:
        raise ValueError(
            f"{where}: must be one of {', '.join(allowed)}, got {v!r}"
            f"{did_you_mean(str(v), allowed)}"
        )
    return str(v)


def _robots(raw: Any) -> tuple[tuple[int, int], ...]:
    """``robots``: ``(port, tag)`` per robot, each with its own tag."""
    if not (isinstance(raw, list) and raw):
        raise ValueError(f"robots: must be a non-empty list, got {raw!r}")
    robots = []
    for i, r in enumerate(raw):
        r = _check_keys(f"robots[{i}]", r, ("port", "tag"))
        robots.append(
            (
                _int(f"robots[{i}].port", r.get("port", 0), 0, 65535),
                _int(f"robots[{i}].tag", r.get("tag", i), 0, 586),
            )
        )
    tags = [t for _, t in robots]
    if len(set(tags)) != len(tags):
        raise ValueError(f"robots: every robot needs its own tag, got {tags}")
    return tuple(robots)


def _drive(raw: Any) -> DriveMapping:
    """``drive``: the emulated robots' :class:`DriveMapping`."""
    d = _check_keys("drive", raw, tuple(DriveMapping.__dataclass_fields__))
    values = {k: _num(f"drive.{k}", v) for k, v in d.items()}
    try:
        return DriveMapping(**values)
    except ValueError as e:  # DriveMapping's own ranges, said as "run_s must be ..."
        raise ValueError(f"drive.{e}") from None


def _overhead(raw: Any) -> OverheadSpec:
    """``overhead``: the emulated overhead camera."""
    ov = _check_keys("overhead", raw, tuple(OverheadSpec.__dataclass_fields__))
    o = OverheadSpec()
    size = ov.get("image_size", list(o.image_size))
    if not (isinstance(size, list | tuple) and len(size) == 2):
        raise ValueError(f"overhead.image_size: must be [width, height], got {size!r}")

    def num(key: str, lo: float, hi: float) -> float:
        return _num(f"overhead.{key}", ov.get(key, getattr(o, key)), lo, hi)

    return OverheadSpec(
        port=_int("overhead.port", ov.get("port", o.port), 0, 65535),
        image_size=(
            _int("overhead.image_size", size[0], 64, 8192),
            _int("overhead.image_size", size[1], 64, 8192),
        ),
        height_m=num("height_m", 0.5, 20.0),
        position_xy_m=_pair("overhead.position_xy_m", ov.get("position_xy_m", o.position_xy_m)),
        tilt_deg=num("tilt_deg", -45.0, 45.0),
        yaw_deg=num("yaw_deg", -360.0, 360.0),
        margin_m=num("margin_m", 0.0, 5.0),
        tag_size_m=num("tag_size_m", 0.01, 0.114),
        tag_height_m=num("tag_height_m", 0.0, 0.4),
        jpeg_quality=_int("overhead.jpeg_quality", ov.get("jpeg_quality", o.jpeg_quality), 10, 100),
    )


def _faults(raw: Any, n_robots: int) -> tuple[FaultSpec, ...]:
    """``faults``: the injected faults, each naming one of the ``n_robots`` robots."""
    faults = []
    for i, f in enumerate(raw):
        f = _check_keys(f"faults[{i}]", f, ("robot", "kind", "after", "count", "delay_s"))
        count = f.get("count")
        faults.append(
            FaultSpec(
                kind=_one_of(f"faults[{i}].kind", f.get("kind"), FAULT_KINDS),
                robot=_int(f"faults[{i}].robot", f.get("robot"), 0, n_robots - 1),
                after=_int(f"faults[{i}].after", f.get("after", 0)),
                count=None if count is None else _int(f"faults[{i}].count", count, 1),
                delay_s=_num(f"faults[{i}].delay_s", f.get("delay_s", 0.5), 0.0, 60.0),
            )
        )
    return tuple(faults)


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
