"""Trial configuration: one YAML file, parsed once into typed frozen dataclasses.

Every section has embedded defaults, so a file only says what differs::

    behaviour:
      name: cachecons
      params: {separation: ignore}
    pucks: {count: 40, colours: 2}
    robots: {count: 4}
    steps: 100000
    seed: 0

Errors name the YAML path and the allowed values; an unknown key gets a
"did you mean".  Units: metres and steps.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from platforms.base import WorldSpec
from visionmap.errors import InputError
from visionmap.labels import DEFAULT_PUCK_COLOURS, MAX_PUCK_COLOURS
from visionmap.suggest import did_you_mean


class ConfigError(InputError):
    """A configuration value is missing, unknown or out of range; names the YAML path."""


@dataclass(frozen=True)
class ArenaConfig:
    """``arena``: the rounded-square arena, 1.87 m times ``scale``."""

    scale: float = 1.0


@dataclass(frozen=True)
class PuckConfig:
    """``pucks``: how many, and how many colours (or their names, from the sim palette)."""

    count: int = 40
    colours: int = 2
    modified_placement: bool = False


@dataclass(frozen=True)
class RobotConfig:
    """``robots``: how many."""

    count: int = 4


@dataclass(frozen=True)
class BehaviourConfig:
    """``behaviour``: a registered behaviour and its parameters."""

    name: str = "cachecons"
    params: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class PlatformConfig:
    """``platform``: a registered platform and its own parameters.

    ``pybullet_sim`` (the default) takes ``calibration`` and ``palette``, the
    paths of a camera calibration ``.npz`` and a palette ``.yaml`` to use
    instead of the simulator's stored ones.  The platform checks its params.
    """

    name: str = "pybullet_sim"
    params: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class CameraConfig:
    """``camera``: ``projected`` (the paper's) or ``rendered`` (pybullet fisheye images).

    ``view`` is ``paper`` (the original's calibrated region, 2.5-35.6 cm ahead
    and +-30.5 cm to the sides) or ``range`` (everything within ``max_range_m``).
    ``face_px`` is the rendered camera's cube-face resolution.  The platform
    checks these settings; unset (null) ones take the platform's defaults.
    """

    type: str = "projected"
    view: str = "paper"
    max_range_m: float | None = None
    face_px: int | None = None


@dataclass(frozen=True)
class DisturbanceConfig:
    """``disturbances``: cluster shift and random reinsertion every N steps (0: off).

    Unlike the original, neither fires at step 0.
    """

    shift_every: int = 0
    shift_distance_m: float = 1.0
    shuffle_every: int = 0


@dataclass(frozen=True)
class OutputConfig:
    """``outputs``: what the trial writes."""

    every: int = 100
    snapshots: tuple[int, ...] = ()
    video: bool = False
    video_every: int = 20
    progress: bool = True
    flush_every_s: float = 5.0
    """How often the partial results are written while the trial runs."""
    trace_every: int = 10
    """Steps between the records of the viewer's trace (``trace/``; 0: no trace)."""


@dataclass(frozen=True)
class TrialConfig:
    """A whole trial."""

    platform: PlatformConfig = PlatformConfig()
    seed: int = 0
    steps: int = 100_000
    arena: ArenaConfig = ArenaConfig()
    pucks: PuckConfig = PuckConfig()
    robots: RobotConfig = RobotConfig()
    behaviour: BehaviourConfig = BehaviourConfig()
    camera: CameraConfig = CameraConfig()
    disturbances: DisturbanceConfig = DisturbanceConfig()
    outputs: OutputConfig = OutputConfig()
    description: str = ""

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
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
            camera=dataclasses.asdict(self.camera),
            modified_puck_placement=self.pucks.modified_placement,
        )


_SECTIONS = {
    "platform": PlatformConfig,
    "arena": ArenaConfig,
    "pucks": PuckConfig,
    "robots": RobotConfig,
    "behaviour": BehaviourConfig,
    "camera": CameraConfig,
    "disturbances": DisturbanceConfig,
    "outputs": OutputConfig,
}


def _unknown(path: str, key: str, allowed: list[str]) -> ConfigError:
    where = f"{path}.{key}" if path else key
    return ConfigError(
        f"{where}: unknown key{did_you_mean(key, allowed)} (allowed: {', '.join(sorted(allowed))})"
    )


def _typed(path: str, value: Any, want: str) -> Any:
    if want.endswith(" | None"):
        return None if value is None else _typed(path, value, want.removesuffix(" | None"))
    if want == "bool":
        if isinstance(value, bool):
            return value
    elif want == "int":
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    elif want == "float":
        if isinstance(value, int | float) and not isinstance(value, bool):
            return float(value)
    elif want == "str":
        if isinstance(value, str):
            return value
    elif want.startswith("tuple"):
        if isinstance(value, list | tuple) and all(
            isinstance(v, int) and not isinstance(v, bool) for v in value
        ):
            return tuple(value)
        if isinstance(value, str):
            try:
                return tuple(int(v) for v in value.split(",") if v.strip())
            except ValueError:
                pass
        raise ConfigError(f"{path}: must be a list of step numbers, got {value!r}")
    elif want.startswith("dict"):
        if isinstance(value, dict):
            return dict(value)
        raise ConfigError(f"{path}: must be a mapping, got {value!r}")
    raise ConfigError(f"{path}: must be {want}, got {value!r}")


def parse_section(path: str, cls: type, data: Any) -> Any:
    """One config section (``None``: its defaults) as the frozen dataclass ``cls``.

    Unknown keys get a "did you mean", wrong types name ``path.key``; the ranges
    are for the caller to check."""
    if data is None:
        return cls()
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: must be a mapping, got {data!r}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    kw = {}
    for k, v in data.items():
        if k not in fields:
            raise _unknown(path, str(k), list(fields))
        kw[k] = _typed(f"{path}.{k}", v, str(fields[k].type))
    return cls(**kw)


def _check(ok: bool, path: str, msg: str, value: Any) -> None:
    if not ok:
        raise ConfigError(f"{path}: {msg}, got {value!r}")


def validate(cfg: TrialConfig) -> TrialConfig:
    """Range checks of a whole config; returns it unchanged."""
    from behaviours import BEHAVIOURS, get_behaviour, params_from_dict
    from platforms import PLATFORMS, check_platform_spec

    if cfg.platform.name not in PLATFORMS:
        names = PLATFORMS.names()
        raise ConfigError(
            f"platform.name: unknown platform {cfg.platform.name!r}"
            f"{did_you_mean(cfg.platform.name, names)} (allowed: {', '.join(names)})"
        )
    _check(cfg.seed >= 0, "seed", "must be >= 0", cfg.seed)
    _check(cfg.steps >= 0, "steps", "must be >= 0", cfg.steps)
    _check(0 < cfg.arena.scale <= 16, "arena.scale", "must be in (0, 16]", cfg.arena.scale)
    _check(0 <= cfg.pucks.count <= 5000, "pucks.count", "must be in 0..5000", cfg.pucks.count)
    _check(
        1 <= cfg.pucks.colours <= MAX_PUCK_COLOURS,
        "pucks.colours",
        f"must be in 1..{MAX_PUCK_COLOURS}",
        cfg.pucks.colours,
    )
    _check(1 <= cfg.robots.count <= 256, "robots.count", "must be in 1..256", cfg.robots.count)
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
    d = cfg.disturbances
    _check(d.shift_every >= 0, "disturbances.shift_every", "must be >= 0 (0: off)", d.shift_every)
    _check(
        d.shuffle_every >= 0, "disturbances.shuffle_every", "must be >= 0 (0: off)", d.shuffle_every
    )
    _check(
        0 < d.shift_distance_m <= 10,
        "disturbances.shift_distance_m",
        "must be in (0, 10]",
        d.shift_distance_m,
    )
    o = cfg.outputs
    _check(o.every >= 1, "outputs.every", "must be >= 1", o.every)
    _check(o.video_every >= 1, "outputs.video_every", "must be >= 1", o.video_every)
    _check(o.trace_every >= 0, "outputs.trace_every", "must be >= 0 (0: off)", o.trace_every)
    _check(
        0 < o.flush_every_s <= 3600,
        "outputs.flush_every_s",
        "must be in (0, 3600]",
        o.flush_every_s,
    )
    for s in o.snapshots:  # steps past the end are simply never reached
        _check(s >= 0, "outputs.snapshots", "steps must be >= 0", s)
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
    top = {f.name: f for f in dataclasses.fields(TrialConfig)}
    kw: dict[str, Any] = {}
    for k, v in data.items():
        if k not in top:
            raise _unknown("", str(k), list(top))
        if k in _SECTIONS:
            kw[k] = parse_section(k, _SECTIONS[k], v)
        else:
            kw[k] = _typed(k, v, str(top[k].type))
    return validate(TrialConfig(**kw))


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
