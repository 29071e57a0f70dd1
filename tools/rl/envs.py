"""The Gymnasium and PettingZoo environments over :class:`tools.rl.world.SortingWorld`.

* :class:`SortingEnv` (``gymnasium.make("cachecons/Sorting-v0", **config)``): one
  policy drives every robot with shared weights; observations and actions carry
  a leading robot axis.
* :class:`SortingParallelEnv`: a PettingZoo ``ParallelEnv`` with one agent per
  robot (``robot_0``, ``robot_1``, ...).

Both take the same ``config`` (:mod:`tools.rl.config`), observe what
:mod:`tools.rl.observations` documents, act with ``(forward, turn)`` in
[-1, 1]^2 per robot (:func:`tools.rl.world.command_from_action`), and reward
the change of percentage completion over 100, shared by every robot.  ``info``
holds ``pc``, ``faults``, ``step`` and ``seed`` every step.  PettingZoo's
``infos[agent]["observation"]`` is also the robot's platform
:class:`~behaviours.contract.Observation`, which :func:`tools.rl.behaviour_policy`
reads as a behaviour would (Gymnasium's ``info`` stays plain data, as its
checker wants; ``env.unwrapped.world.observations`` holds them there).

Seeding: ``reset(seed=s)`` starts the episode that ``cachecons trial`` with
seed ``s`` starts.  The first ``reset()`` without a seed uses the config's
``seed``; later ones draw a seed from the environment's generator.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

import gymnasium
import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from behaviours.contract import Observation
from tools.config import ConfigError
from tools.rl.config import EnvConfig, env_config
from tools.rl.observations import (
    encode_carrying,
    encode_image,
    encode_maps,
    encode_pose,
    robot_space,
    stacked_space,
)
from tools.rl.world import SortingWorld, command_from_action

RENDER_MODES = ("rgb_array",)
RENDER_SIZE_PX = 480


class _Robots:
    """The part both environments share: the world, the spaces and the encoding."""

    def __init__(self, config: Mapping[str, Any], render_mode: str | None) -> None:
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(
                f"render_mode: must be one of {RENDER_MODES} or None, got {render_mode!r}"
            )
        self.cfg: EnvConfig = env_config(config)
        self.world = SortingWorld(self.cfg)
        self.n_robots = self.world.n_robots
        self.colours = self.world.colours
        image_shape = None
        if self.cfg.obs_type == "image":
            first = self.world.platform.observe_all()[0].image
            if first is None or first.dtype != np.uint8:
                self.world.close()
                raise ConfigError(
                    f"obs_type: image: platform {self.cfg.trial.platform.name!r} gives no "
                    "uint8 camera image"
                )
            image_shape = first.shape
        self.robot_space = robot_space(len(self.colours), self.cfg.map, image_shape=image_shape)

    def episode_seed(self, seed: int | None, rng: np.random.Generator | None) -> int:
        """The platform seed of an episode: ``seed``, else one drawn from ``rng``."""
        if seed is None:
            if rng is None:
                raise ValueError("seed: none given and no generator to draw one from")
            return int(rng.integers(0, 2**31 - 1))
        if not (isinstance(seed, int | np.integer) and not isinstance(seed, bool) and seed >= 0):
            raise ValueError(f"seed: must be an integer >= 0, got {seed!r}")
        return int(seed)

    def encode(self, observations: list[Observation]) -> dict[str, np.ndarray]:
        """Every robot's observation as the fields of :attr:`robot_space`, with a robot axis."""
        shapes = self.robot_space.spaces
        first = (
            {"image": np.stack([encode_image(o, shapes["image"].shape) for o in observations])}
            if "image" in shapes
            else {"map": encode_maps(observations, self.cfg.map, len(self.colours))}
        )
        half_width = self.world.platform.arena_half_width_m
        return {
            **first,
            "carrying": np.stack([encode_carrying(o, self.colours) for o in observations]),
            "pose": np.stack([encode_pose(o, half_width) for o in observations]),
        }

    def render(self) -> np.ndarray:
        """An overhead RGB picture of the world, ``(480, 480, 3) uint8``."""
        from tools.snapshot import draw_frame

        text = f"step {self.world.step_count}, PC {self.world.pc:.1f} %"
        return draw_frame(RENDER_SIZE_PX, text=text, **self.world.world_scene())[..., ::-1].copy()


class _EnvParts:
    """What both environment classes read from their :class:`_Robots`."""

    _robots: _Robots
    render_mode: str | None

    @property
    def world(self) -> SortingWorld:
        return self._robots.world

    @property
    def config(self) -> EnvConfig:
        """The parsed configuration."""
        return self._robots.cfg

    def render(self) -> np.ndarray | None:
        return self._robots.render() if self.render_mode == "rgb_array" else None

    def close(self) -> None:
        self.world.close()


class SortingEnv(_EnvParts, gymnasium.Env):
    """Sorting as one Gymnasium environment: every robot, one shared policy.

    Parameters
    ----------
    render_mode : "rgb_array" or None
    **config
        As :mod:`tools.rl.config` describes (the world sections of a trial
        config, ``max_steps``, ``obs_type``, ``reward``, ``map``).

    Notes
    -----
    Observation: the fields of :func:`tools.rl.observations.robot_space` with a
    leading robot axis (``map``: ``(R, 2 + C, rows, cols)``).  Action: ``(R, 2)``
    float64 in [-1, 1], ``(forward, turn)`` per robot.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": list(RENDER_MODES), "render_fps": 4}

    def __init__(self, render_mode: str | None = None, **config: Any) -> None:
        self._robots = _Robots(config, render_mode)
        self.render_mode = render_mode
        n = self._robots.n_robots
        self.observation_space = stacked_space(self._robots.robot_space, n)
        self.action_space = spaces.Box(-1.0, 1.0, (n, 2), np.float64)
        self._seeded = False

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        if seed is None and not self._seeded:
            seed = self._robots.cfg.trial.seed
        platform_seed = self._robots.episode_seed(seed, self.np_random if seed is None else None)
        super().reset(seed=seed)
        self._seeded = True
        obs, info = self.world.reset(platform_seed)
        return self._stack(obs), info

    def step(
        self, action: np.ndarray
    ) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (self._robots.n_robots, 2):
            raise ValueError(f"action: must have shape ({self._robots.n_robots}, 2), got {a.shape}")
        out = self.world.step([command_from_action(row) for row in a])
        return self._stack(out.observations), out.reward, False, out.truncated, out.info

    def _stack(self, obs: list[Observation]) -> dict[str, np.ndarray]:
        return self._robots.encode(obs)


class SortingParallelEnv(_EnvParts, ParallelEnv):
    """Sorting as a PettingZoo ``ParallelEnv``: one agent per robot.

    Parameters
    ----------
    render_mode : "rgb_array" or None
    **config
        As for :class:`SortingEnv`.

    Notes
    -----
    Each agent observes :func:`tools.rl.observations.robot_space` and acts with
    a ``(2,)`` float64 Box in [-1, 1].  Every agent gets the same reward.  When
    the episode is truncated at ``max_steps``, ``agents`` becomes empty.
    """

    metadata: ClassVar[dict[str, Any]] = {
        "name": "cachecons_sorting_v0",
        "render_modes": list(RENDER_MODES),
        "render_fps": 4,
    }

    def __init__(self, render_mode: str | None = None, **config: Any) -> None:
        self._robots = _Robots(config, render_mode)
        self.render_mode = render_mode
        self.possible_agents = [f"robot_{i}" for i in range(self._robots.n_robots)]
        self.agents: list[str] = []
        self._action_space = spaces.Box(-1.0, 1.0, (2,), np.float64)
        self._rng: np.random.Generator | None = None

    def observation_space(self, agent: str) -> spaces.Dict:
        self._check_agent(agent)
        return self._robots.robot_space

    def action_space(self, agent: str) -> spaces.Box:
        self._check_agent(agent)
        return self._action_space

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, dict[str, np.ndarray]], dict[str, dict[str, Any]]]:
        if seed is None and self._rng is None:
            seed = self._robots.cfg.trial.seed
        platform_seed = self._robots.episode_seed(seed, self._rng)
        if seed is not None:
            self._rng = np.random.default_rng(platform_seed)
        obs, info = self.world.reset(platform_seed)
        self.agents = list(self.possible_agents)
        return self._per_agent(obs), self._infos(obs, info)

    def step(
        self, actions: Mapping[str, np.ndarray]
    ) -> tuple[
        dict[str, dict[str, np.ndarray]],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        if not self.agents:
            raise RuntimeError("the episode has ended (no agents); call reset() first")
        missing = [a for a in self.agents if a not in actions]
        unknown = [a for a in actions if a not in self.possible_agents]
        if missing or unknown:
            raise ValueError(f"actions: need one per agent; missing {missing}, unknown {unknown}")
        out = self.world.step([command_from_action(actions[a]) for a in self.agents])
        agents = list(self.agents)
        rewards = dict.fromkeys(agents, out.reward)
        terminations = dict.fromkeys(agents, False)
        truncations = dict.fromkeys(agents, out.truncated)
        obs, infos = self._per_agent(out.observations), self._infos(out.observations, out.info)
        if out.truncated:
            self.agents = []
        return obs, rewards, terminations, truncations, infos

    def _per_agent(self, obs: list[Observation]) -> dict[str, dict[str, np.ndarray]]:
        batch = self._robots.encode(obs)
        return {a: {k: v[i] for k, v in batch.items()} for i, a in enumerate(self.possible_agents)}

    def _infos(self, obs: list[Observation], info: dict[str, Any]) -> dict[str, dict[str, Any]]:
        return {
            a: {**info, "observation": o} for a, o in zip(self.possible_agents, obs, strict=True)
        }

    def _check_agent(self, agent: str) -> None:
        if agent not in self.possible_agents:
            raise KeyError(f"unknown agent {agent!r} (agents: {', '.join(self.possible_agents)})")


__all__ = ["SortingEnv", "SortingParallelEnv"]
