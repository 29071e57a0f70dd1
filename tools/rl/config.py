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
from typing import Any, Literal

from pydantic import Field

from tools.config import ConfigError, TrialConfig, config_from_dict
from visionmap.schema import Schema, parse
from visionmap.suggest import did_you_mean

WORLD_KEYS = ("platform", "seed", "arena", "pucks", "robots", "camera", "disturbances")
"""The trial config's sections that an environment takes, with the trial's checks."""

ENV_KEYS = ("max_steps", "obs_type", "reward", "map")
"""The environment's own settings."""

NOT_ENV_KEYS = {
    "behaviour": "the policy drives the robots (tools.rl.behaviour_policy runs a behaviour)",
    "outputs": "an environment writes no results",
    "steps": "use max_steps",
    "description": "an environment has no description",
}

OBS_TYPES = ("map", "image")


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

    Errors are :class:`tools.config.ConfigError`, naming the key as a trial's do.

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
    allowed = [*WORLD_KEYS, *ENV_KEYS]
    for key in data:
        if key in NOT_ENV_KEYS:
            raise ConfigError(f"{key}: not an environment setting: {NOT_ENV_KEYS[key]}")
        if key not in allowed:
            raise ConfigError(
                f"{key}: unknown key{did_you_mean(str(key), allowed)} "
                f"(allowed: {', '.join(sorted(allowed))})"
            )
    max_steps = data.pop("max_steps", 1000)
    if not (isinstance(max_steps, int) and not isinstance(max_steps, bool) and max_steps >= 1):
        raise ConfigError(f"max_steps: must be an integer >= 1, got {max_steps!r}")
    obs_type = data.pop("obs_type", "map")
    if obs_type not in OBS_TYPES:
        raise ConfigError(
            f"obs_type: must be one of {', '.join(OBS_TYPES)}"
            f"{did_you_mean(str(obs_type), OBS_TYPES)}, got {obs_type!r}"
        )
    reward, grid = (
        parse(cls, {} if section is None else section, error=ConfigError, prefix=key)
        for key, cls, section in (
            ("reward", RewardConfig, data.pop("reward", None)),
            ("map", MapConfig, data.pop("map", None)),
        )
    )
    rows, cols = grid.shape
    if not (1 <= rows <= 512 and 1 <= cols <= 512):
        raise ConfigError(
            f"map: {rows} x {cols} cells; each side must be 1..512 cells "
            f"(2 * side_m / cell_m and forward_m / cell_m)"
        )
    trial = config_from_dict({**data, "steps": max_steps}, source=source)
    return EnvConfig(trial=trial, max_steps=max_steps, obs_type=obs_type, reward=reward, map=grid)


__all__ = ["ENV_KEYS", "WORLD_KEYS", "EnvConfig", "MapConfig", "RewardConfig", "env_config"]
