"""Trial configuration: one YAML file, parsed once into typed frozen models.

Every section has embedded defaults, so a file only says what differs::

    behaviour:
      name: cachecons
      params: {separation: ignore}
    pucks: {count: 40, colours: 2}
    robots: {count: 4}
    steps: 100000
    seed: 0

The sections are the file's schema (:mod:`visionmap.schema`): each key's type,
range and default is declared once, in its field.  Errors name the YAML path
and the allowed values; an unknown key gets a "did you mean".  What the
registries decide (the behaviour and its params, the platform and what it can
build) is checked after the schema, by the behaviour and the platform.
Units: metres and steps.
"""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Annotated, Any

import yaml
from pydantic import Field, field_validator, model_validator

from platforms.base import WorldSpec
from visionmap.errors import InputError
from visionmap.geometry import ARENA_SCALE_MAX, MAX_PUCKS
from visionmap.labels import DEFAULT_PUCK_COLOURS, MAX_PUCK_COLOURS
from visionmap.schema import Note, Schema, parse
from visionmap.suggest import did_you_mean


class ConfigError(InputError):
    """A configuration value is missing, unknown or out of range; names the YAML path."""


class ArenaConfig(Schema):
    """``arena``: the rounded-square arena, 1.87 m times ``scale``."""

    scale: float = Field(1.0, gt=0, le=ARENA_SCALE_MAX)


class PuckConfig(Schema):
    """``pucks``: how many, and how many colours (or their names, from the sim palette)."""

    count: int = Field(40, ge=0, le=MAX_PUCKS)
    colours: int = Field(2, ge=1, le=MAX_PUCK_COLOURS)
    modified_placement: bool = False


class RobotConfig(Schema):
    """``robots``: how many."""

    count: int = Field(4, ge=1, le=256)


class BehaviourConfig(Schema):
    """``behaviour``: a registered behaviour and its parameters (its ``Params`` checks them)."""

    name: str = "cachecons"
    params: dict[str, Any] = Field(default_factory=dict)


class PlatformConfig(Schema):
    """``platform``: a registered platform and its own parameters.

    ``pybullet_sim`` (the default) takes ``calibration`` and ``palette``, the
    paths of a camera calibration ``.npz`` and a palette ``.yaml`` to use
    instead of the simulator's stored ones.  The platform checks its params.
    """

    name: str = "pybullet_sim"
    params: dict[str, Any] = Field(default_factory=dict)


class CameraConfig(Schema):
    """``camera``: ``projected`` (the paper's) or ``rendered`` (pybullet fisheye images).

    ``view`` is ``paper`` (the original's calibrated region, 2.5-35.6 cm ahead
    and +-30.5 cm to the sides) or ``range`` (everything within ``max_range_m``).
    ``face_px`` is the rendered camera's cube-face resolution.  ``sensor`` is
    what a real camera does to the rendered image: ``none`` (the clean render),
    a built-in sensor model's name (``srv1``) or the path of a sensor model
    YAML file; ``sensor_spread`` above 0 draws each trial's sensor parameters
    around the model's (0: the model as fitted).  ``dot_area_m2`` above 0 is the
    floor area one puck's dot covers in the camera's segmented image: perception then
    splits a blob covering ``k >= 2`` times it into ``k`` touching pucks (0: one puck
    per blob, as the paper; ``visionmap.touching``).  The platform checks these
    settings' values (which cameras and sensor models it has); unset (null)
    ones take the platform's defaults.
    """

    type: str = "projected"
    view: str = "paper"
    max_range_m: float | None = None
    face_px: int | None = None
    sensor: str = "none"
    sensor_spread: Annotated[float, Field(ge=0, allow_inf_nan=False), Note("0: as fitted")] = 0.0
    dot_area_m2: Annotated[float, Field(ge=0, allow_inf_nan=False), Note("0: off")] = 0.0

    @field_validator("sensor")
    @classmethod
    def _sensor(cls, value: str) -> str:
        """A name or a path: not empty (the platform checks what it names)."""
        if not value.strip():
            raise ValueError(
                f"must be none, a built-in sensor model's name or a sensor YAML file's path, "
                f"got {value!r}"
            )
        return value


class DisturbanceConfig(Schema):
    """``disturbances``: cluster shift and random reinsertion every N steps (0: off).

    Unlike the original, neither fires at step 0.
    """

    shift_every: Annotated[int, Field(ge=0), Note("0: off")] = 0
    shift_distance_m: float = Field(1.0, gt=0, le=10)
    shuffle_every: Annotated[int, Field(ge=0), Note("0: off")] = 0


class OutputConfig(Schema):
    """``outputs``: what the trial writes."""

    every: int = Field(100, ge=1)
    snapshots: tuple[int, ...] = ()
    video: bool = False
    video_every: int = Field(20, ge=1)
    progress: bool = True
    flush_every_s: float = Field(5.0, gt=0, le=3600)
    """How often the partial results are written while the trial runs."""
    trace_every: Annotated[int, Field(ge=0), Note("0: off")] = 10
    """Steps between the records of the viewer's trace (``trace/``; 0: no trace)."""

    @field_validator("snapshots", mode="before")
    @classmethod
    def _steps(cls, value: Any) -> tuple[int, ...]:
        """A list of steps, or a comma-separated string of them (as ``--snapshots`` gives)."""
        steps: Any = None
        if isinstance(value, list | tuple) and all(
            isinstance(v, int) and not isinstance(v, bool) for v in value
        ):
            steps = tuple(value)
        elif isinstance(value, str):
            with contextlib.suppress(ValueError):
                steps = tuple(int(v) for v in value.split(",") if v.strip())
        if steps is None:
            raise ValueError(f"must be a list of step numbers, got {value!r}")
        for s in steps:  # steps past the end are simply never reached
            if s < 0:
                raise ValueError(f"steps must be >= 0, got {s!r}")
        return steps


_SECTIONS = (
    "platform",
    "arena",
    "pucks",
    "robots",
    "behaviour",
    "camera",
    "disturbances",
    "outputs",
)


class TrialConfig(Schema):
    """A whole trial: the schema of a trial config file."""

    platform: PlatformConfig = PlatformConfig()
    seed: int = Field(0, ge=0)
    steps: int = Field(100_000, ge=0)
    arena: ArenaConfig = ArenaConfig()
    pucks: PuckConfig = PuckConfig()
    robots: RobotConfig = RobotConfig()
    behaviour: BehaviourConfig = BehaviourConfig()
    camera: CameraConfig = CameraConfig()
    disturbances: DisturbanceConfig = DisturbanceConfig()
    outputs: OutputConfig = OutputConfig()
    description: str = ""

    @model_validator(mode="before")
    @classmethod
    def _empty_sections(cls, data: Any) -> Any:
        """An empty section (``pucks:`` and nothing under it) takes its defaults."""
        if isinstance(data, dict):
            return {k: ({} if v is None and k in _SECTIONS else v) for k, v in data.items()}
        return data

    def to_dict(self) -> dict[str, Any]:
        d = self.model_dump()
        d["outputs"]["snapshots"] = list(self.outputs.snapshots)
        return d

    def colour_names(self) -> tuple[str, ...]:
        return tuple(DEFAULT_PUCK_COLOURS[: self.pucks.colours])

    def world_spec(self) -> WorldSpec:
        """What this trial asks of its platform."""
        return WorldSpec(
            n_robots=self.robots.count,
            n_pucks=self.pucks.count,
            n_colours=self.pucks.colours,
            arena_scale=self.arena.scale,
            seed=self.seed,
            camera=self.camera.model_dump(),
            modified_puck_placement=self.pucks.modified_placement,
        )


def _check_plugins(cfg: TrialConfig) -> TrialConfig:
    """What the registries decide: the behaviour, its params, the platform and its world."""
    from behaviours import BEHAVIOURS, get_behaviour, params_from_dict
    from platforms import PLATFORMS, check_platform_spec

    if cfg.platform.name not in PLATFORMS:
        names = PLATFORMS.names()
        raise ConfigError(
            f"platform.name: unknown platform {cfg.platform.name!r}"
            f"{did_you_mean(cfg.platform.name, names)} (allowed: {', '.join(names)})"
        )
    if cfg.behaviour.name not in BEHAVIOURS:
        names = BEHAVIOURS.names()
        raise ConfigError(
            f"behaviour.name: unknown behaviour {cfg.behaviour.name!r}"
            f"{did_you_mean(cfg.behaviour.name, names)} (allowed: {', '.join(names)})"
        )
    try:
        params_from_dict(
            get_behaviour(cfg.behaviour.name).Params, cfg.behaviour.params, where="behaviour.params"
        )
    except (ValueError, TypeError) as e:
        raise ConfigError(str(e)) from None
    try:
        check_platform_spec(cfg.platform.name, cfg.world_spec(), cfg.platform.params)
    except (ValueError, TypeError) as e:
        raise ConfigError(str(e)) from None
    return cfg


def config_from_dict(data: Any, *, source: str = "<config>") -> TrialConfig:
    """Parse and validate plain data into a :class:`TrialConfig`.

    ``{}`` is the standard configuration; anything but a mapping is refused.
    """
    if not isinstance(data, dict):
        raise ConfigError(
            f"{source}: the top level must be a mapping of sections (like 'steps: 1000'), "
            f"got {type(data).__name__}"
        )
    return _check_plugins(parse(TrialConfig, data, error=ConfigError))


def flatten(data: Any, prefix: str = "") -> dict[str, Any]:
    """A nested mapping as ``{dotted YAML path: value}`` (an empty mapping is kept as a value).

    Examples
    --------
    >>> flatten({"pucks": {"count": 40}, "behaviour": {"params": {}}})
    {'pucks.count': 40, 'behaviour.params': {}}
    """
    if isinstance(data, dict) and data:
        out: dict[str, Any] = {}
        for k, v in data.items():
            out.update(flatten(v, f"{prefix}.{k}" if prefix else str(k)))
        return out
    return {prefix: data}


def config_changes(old: dict[str, Any], new: dict[str, Any]) -> list[str]:
    """What differs between two resolved configs (``TrialConfig.to_dict()``), one path each.

    A setting that the old config does not have (it was written before the
    setting existed) counts only if the new config sets it to other than its
    default, so results of an older version can still be resumed.

    Examples
    --------
    >>> old = TrialConfig().to_dict()
    >>> config_changes(old, TrialConfig(seed=3).to_dict())
    ['seed (0 before, 3 now)']
    >>> del old["outputs"]["flush_every_s"]
    >>> config_changes(old, TrialConfig().to_dict())
    []
    """
    a, b = flatten(old), flatten(new)
    defaults = flatten(TrialConfig().to_dict())
    out = []
    for path in sorted(set(a) | set(b)):
        if path not in a and path in defaults and b.get(path) == defaults[path]:
            continue
        if a.get(path) != b.get(path):
            out.append(f"{path} ({a.get(path)!r} before, {b.get(path)!r} now)")
    return out


class _UniqueKeyLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses a mapping with a repeated key (PyYAML keeps the last)."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
        seen: dict[Any, int] = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)  # type: ignore[no-untyped-call]
            line = key_node.start_mark.line + 1
            if key in seen:
                raise ConfigError(f"line {line}: duplicate key {key!r} (first at line {seen[key]})")
            seen[key] = line
        return super().construct_mapping(node, deep=deep)


def read_yaml(path: str | Path, *, what: str = "config") -> Any:
    """The data of a YAML file, read strictly: UTF-8, no duplicate keys, not empty.

    Raises :class:`ConfigError` naming the file (and the line, where there is one).
    """
    p = Path(path)
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        raise ConfigError(f"{p}: no such {what} file") from None
    except IsADirectoryError:
        raise ConfigError(f"{p}: is a directory, not a {what} file") from None
    except OSError as e:
        raise ConfigError(f"{p}: cannot read: {e.strerror}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ConfigError(f"{p}: not UTF-8 text (byte {e.start} is {raw[e.start]:#04x})") from None
    try:
        data = yaml.load(text, Loader=_UniqueKeyLoader)
    except ConfigError as e:
        raise ConfigError(f"{p}: {e}") from None
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        problem = getattr(e, "problem", None) or str(e).splitlines()[0]
        raise ConfigError(f"{p}: not valid YAML{where}: {problem}") from None
    if data is None:
        raise ConfigError(f"{p}: the {what} file is empty; write at least one key")
    return data


def load_config(path: str | Path, *, overrides: dict[str, Any] | None = None) -> TrialConfig:
    """Read a trial config YAML file, apply ``overrides`` and validate.

    ``overrides`` maps dotted paths to values, e.g. ``{"steps": 500, "camera.type": "rendered"}``.
    """
    p = Path(path)
    data = read_yaml(p)
    if not isinstance(data, dict):
        raise ConfigError(
            f"{p}: the top level must be a mapping of sections (like 'steps: 1000'), "
            f"got {type(data).__name__}"
        )
    for dotted, value in (overrides or {}).items():
        node = data
        parts = dotted.split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ConfigError(f"{p}: {dotted}: cannot set inside a non-mapping")
        node[parts[-1]] = value
    try:
        return config_from_dict(data, source=str(p))
    except ConfigError as e:
        raise ConfigError(f"{p}: {e}") from None
