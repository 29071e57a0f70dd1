"""The learning environments' configuration: a trial config's world sections, and a few more.

An environment takes the sections of a trial config that describe the world
(``platform``, ``seed``, ``arena``, ``pucks``, ``robots``, ``camera``,
``disturbances``), with the trial's own checks and messages, plus its own:

``max_steps``
    Steps per episode (the episode is truncated there; default 1000).
``obs_type``
    ``map`` (the egocentric local map, default) or ``image`` (the raw camera image).
``reward``
    ``kind``: ``pc`` (the change of percentage completion per step over 100,
    default) or ``colour`` (the change of the mean, over colours, of the share of
    each colour's pucks in its largest cluster); ``break_penalty``: a factor
    ``lambda >= 0`` that makes every loss count ``1 + lambda`` times (a penalty
    for breaking clusters; 0 by default).
``map``
    The egocentric grid of ``obs_type: map``: ``cell_m`` (0.02), ``forward_m``
    (0.4: the grid covers ``0 <= x < forward_m`` ahead) and ``side_m`` (0.32: it
    covers ``-side_m <= y < side_m``).

The behaviour and the outputs of a trial are not environment settings (the
policy drives the robots; the environment writes nothing), nor is ``steps``
(``max_steps`` is).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal

from pydantic import Field, create_model, field_validator, model_validator

from tools.config import ConfigError, TrialConfig, config_from_dict
from visionmap.schema import PartError, SayKind, Schema, parse

WORLD_KEYS = ("platform", "seed", "arena", "pucks", "robots", "camera", "disturbances")
"""The trial config's sections that an environment takes, with the trial's checks."""

NOT_ENV_KEYS = {
    "behaviour": "the policy drives the robots (tools.rl.behaviour_policy runs a behaviour)",
    "outputs": "an environment writes no results",
    "steps": "use max_steps",
    "description": "an environment has no description",
}

MAX_MAP_CELLS = 512
"""The most cells along either side of the map observation's grid."""


class RewardConfig(Schema):
    """``reward``: what the robots are rewarded for (shared by all robots)."""

    kind: Literal["pc", "colour"] = "pc"
    break_penalty: float = Field(0.0, ge=0, le=100)


class MapConfig(Schema):
    """``map``: the egocentric grid of the map observation, in the robot frame."""

    cell_m: float = Field(0.02, gt=0, le=0.2)
    forward_m: float = Field(0.4, gt=0, le=4.0)
    side_m: float = Field(0.32, gt=0, le=4.0)

    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, cols)``: rows run along y (row 0 the left-most), columns along x."""
        return round(2 * self.side_m / self.cell_m), round(self.forward_m / self.cell_m)

    @model_validator(mode="after")
    def _cells(self) -> MapConfig:
        rows, cols = self.shape
        if not (1 <= rows <= MAX_MAP_CELLS and 1 <= cols <= MAX_MAP_CELLS):
            raise ValueError(
                f"{rows} x {cols} cells; each side must be 1..{MAX_MAP_CELLS} cells "
                f"(2 * side_m / cell_m and forward_m / cell_m)"
            )
        return self


class EnvSettings(Schema):
    """An environment's own settings (``ENV_KEYS``), as the module docstring says."""

    say_kind: ClassVar[SayKind] = "always"

    max_steps: int = Field(1000, ge=1)
    obs_type: Literal["map", "image"] = "map"
    reward: RewardConfig = RewardConfig()
    map: MapConfig = MapConfig()

    @field_validator("reward", "map", mode="before")
    @classmethod
    def _default(cls, value: Any) -> Any:
        """An empty section (``reward:`` alone) is the default one."""
        return {} if value is None else value

    @model_validator(mode="before")
    @classmethod
    def _not_env(cls, data: Any) -> Any:
        """A trial's setting that an environment has no use for is refused, saying why (in
        the order given: an unknown key before it is the unknown key's error)."""
        for key in data if isinstance(data, dict) else ():
            if key in NOT_ENV_KEYS:
                raise PartError((key,), f"not an environment setting: {NOT_ENV_KEYS[key]}")
            if key not in cls.model_fields:
                break
        return data


EnvFile = create_model(  # type: ignore[call-overload]
    "EnvFile",
    __base__=EnvSettings,
    __doc__="The schema of an environment's config: its own settings, and the trial config's "
    "world sections (``WORLD_KEYS``), which the trial's schema checks.",
    **{key: (Any, None) for key in WORLD_KEYS},
)
ENV_KEYS = tuple(EnvSettings.model_fields)
"""The environment's own settings: ``max_steps``, ``obs_type``, ``reward``, ``map``."""


@dataclass(frozen=True)
class EnvConfig:
    """A learning environment's whole configuration.

    Attributes
    ----------
    trial : TrialConfig
        The world, as a trial with ``steps = max_steps`` would build it.
    max_steps, obs_type, reward, map
        As the module docstring says.
    """

    trial: TrialConfig
    max_steps: int = 1000
    obs_type: str = "map"
    reward: RewardConfig = field(default_factory=RewardConfig)
    map: MapConfig = field(default_factory=MapConfig)


def env_config(config: Mapping[str, Any] | None = None, *, source: str = "config") -> EnvConfig:
    """Parse and check an environment config (keyword arguments or a mapping).

    The environment's settings go through :class:`EnvFile`, then the world sections
    through the trial config's schema.  Errors are :class:`tools.config.ConfigError`,
    naming the key as a trial's do.

    Examples
    --------
    >>> cfg = env_config({"pucks": {"count": 10, "colours": 1}, "max_steps": 50})
    >>> cfg.trial.pucks.count, cfg.max_steps, cfg.map.shape
    (10, 50, (32, 20))
    >>> env_config({"steps": 500})
    Traceback (most recent call last):
    ...
    tools.config.ConfigError: steps: not an environment setting: use max_steps
    """
    data = dict(config or {})
    f = parse(EnvFile, data, error=ConfigError)
    world = {key: value for key, value in data.items() if key in WORLD_KEYS}
    trial = config_from_dict({**world, "steps": f.max_steps}, source=source)
    return EnvConfig(
        trial=trial, max_steps=f.max_steps, obs_type=f.obs_type, reward=f.reward, map=f.map
    )


__all__ = [
    "ENV_KEYS",
    "WORLD_KEYS",
    "EnvConfig",
    "EnvFile",
    "EnvSettings",
    "MapConfig",
    "RewardConfig",
    "env_config",
]
