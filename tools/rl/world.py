"""The world under both learning environments: the trial's swarm, one step per action.

:class:`SortingWorld` steps the platform with :class:`tools.steploop.Swarm`,
the trial loop's own stepping, with the same random generators, and adds only
the reward: so an episode whose commands are a behaviour's is that
behaviour's trial.  Per step ``k`` (given the robots' commands of step ``k - 1``):

1. the robots act and the platform advances one control step
   (:meth:`~tools.steploop.Swarm.act`);
2. percentage completion of the world is measured (the trial's ``metrics.csv``
   records this value at its recorded steps), and the reward is its change;
3. the disturbances due at step ``k`` move pucks (never at step 0, never at
   the last step) and every robot observes (:meth:`~tools.steploop.Swarm.observe`).

The world side (puck positions, PC, fault counts) goes only into ``info``
and the reward, never into an observation.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from behaviours.contract import Command, Observation
from platforms import FaultCounting, Platform
from tools.metrics import percentage_completion
from tools.rl.config import EnvConfig
from tools.steploop import Swarm
from tools.trial import (
    check_capabilities,
    make_platform_for,
    trial_generators,
)

MOTION_TURN_LIMIT_RAD = 1.0
"""Turn commands are clipped to +-1 rad: the motion law already turns at full rate
from +-pi/4 and slows forward speed to a quarter from 0.75 * pi/4, so the clip
changes no robot's motion, and an action's turn is a command's ``turn_rad`` exactly."""


def command_from_action(action: Sequence[float] | np.ndarray) -> Command:
    """One robot's action ``(forward, turn)`` in [-1, 1]^2 as a :class:`Command`.

    ``forward`` is the fraction of full speed (20.1 cm/s), ``turn`` the command's
    ``turn_rad`` (full turn rate, 1.46 rad/s, from ``|turn| >= pi/4``).  Values
    outside [-1, 1] are clipped; a NaN is refused.

    Examples
    --------
    >>> command_from_action([0.5, -2.0])
    Command(forward=0.5, turn_rad=-1.0)
    """
    a = np.asarray(action, dtype=np.float64).reshape(-1)
    if a.shape != (2,):
        raise ValueError(f"an action must be (forward, turn), got shape {np.shape(action)}")
    if not np.isfinite(a).all():
        raise ValueError(f"an action must be finite, got {a.tolist()}")
    forward = min(max(float(a[0]), -1.0), 1.0)
    turn = min(max(float(a[1]), -MOTION_TURN_LIMIT_RAD), MOTION_TURN_LIMIT_RAD)
    return Command(forward, turn)


def action_from_command(command: Command) -> np.ndarray:
    """The action ``(forward, turn)`` that :func:`command_from_action` turns into a command
    that moves the robot exactly as ``command`` does ((2,) float64)."""
    turn = min(max(command.turn_rad, -MOTION_TURN_LIMIT_RAD), MOTION_TURN_LIMIT_RAD)
    return np.array([command.forward, turn], dtype=np.float64)


@dataclass(frozen=True)
class StepOutcome:
    """What one world step gives the environments."""

    observations: list[Observation]
    reward: float
    truncated: bool
    info: dict[str, Any]


class SortingWorld:
    """A platform built from an :class:`EnvConfig`, stepped as the trial loop steps it.

    Parameters
    ----------
    cfg : EnvConfig

    Raises
    ------
    tools.config.ConfigError
        When the platform refuses the config (as a trial's would), or the config
        asks for disturbances the platform cannot make.
    """

    def __init__(self, cfg: EnvConfig) -> None:
        self.cfg = cfg
        self.platform: Platform = make_platform_for(cfg.trial)
        try:
            disturbed = check_capabilities(cfg.trial, self.platform)
        except BaseException:
            self.platform.close()
            raise
        # Checked once, as check_capabilities does for disturbances: isinstance
        # against a Protocol costs about 8 us, and info() runs every step.
        self._fault_counts: Callable[[], dict[str, int]] = (
            self.platform.fault_counts if isinstance(self.platform, FaultCounting) else dict
        )
        self.colours: tuple[str, ...] = tuple(self.platform.colours)
        self.n_robots = self.platform.n_robots
        self.seed = cfg.trial.seed
        self.swarm = Swarm(
            self.platform,
            cfg.trial.disturbances,
            disturbed,
            trial_generators(self.seed, self.n_robots)[1],
            last_step=cfg.max_steps,
        )
        self._value = 0.0
        self.pc = 0.0
        self._closed = False

    def reset(self, seed: int) -> tuple[list[Observation], dict[str, Any]]:
        """Start an episode from ``seed`` (the trial with ``seed`` starts from the same state)."""
        self.platform.reset(seed)
        self.seed = seed
        self.swarm.reset(trial_generators(seed, self.n_robots)[1])
        self._measure()
        return self.swarm.observe(), self.info()

    def step(self, commands: Sequence[Command]) -> StepOutcome:
        """Drive every robot with its command for one control step."""
        if len(commands) != self.n_robots:
            raise ValueError(f"need one command per robot ({self.n_robots}), got {len(commands)}")
        if self.step_count >= self.cfg.max_steps:
            raise RuntimeError(
                f"the episode ended at max_steps={self.cfg.max_steps}; call reset() first"
            )
        self.swarm.act(commands)
        before = self._value
        self._measure()
        reward = self._reward(self._value - before)
        truncated = self.step_count >= self.cfg.max_steps
        return StepOutcome(self.swarm.observe(), reward, truncated, self.info())

    @property
    def step_count(self) -> int:
        """The steps done in this episode."""
        return self.swarm.step_count

    @property
    def observations(self) -> list[Observation]:
        """Every robot's last observation."""
        return self.swarm.observations

    def info(self) -> dict[str, Any]:
        """The world side of this step: ``step``, ``seed``, ``pc`` and the fault counts."""
        return {
            "step": self.step_count,
            "seed": self.seed,
            "pc": self.pc,
            "faults": self._fault_counts(),
        }

    def _measure(self) -> None:
        """PC of the world now, and the value that the reward is the change of."""
        ws = self.platform.world_state()
        n_c = len(self.colours)
        self.pc, largest = percentage_completion(ws.puck_xy_m, ws.puck_colour, n_colours=n_c)
        if self.cfg.reward.kind == "pc":
            self._value = self.pc / 100.0
        else:  # colour: each colour's share in its largest cluster, colours weighted equally
            counts = np.bincount(ws.puck_colour, minlength=n_c)[:n_c]
            present = counts > 0
            self._value = float(np.mean(largest[present] / counts[present])) if present.any() else 0
        self._value = float(self._value)

    def _reward(self, change: float) -> float:
        """The change, with every loss counted ``1 + break_penalty`` times."""
        return change - self.cfg.reward.break_penalty * max(0.0, -change)

    def world_scene(self) -> dict[str, Any]:
        """What an overhead picture of the world shows (for ``render``)."""
        ws = self.platform.world_state()
        return {
            "puck_xy_m": ws.puck_xy_m,
            "puck_colour": ws.puck_colour,
            "colour_rgb": self.platform.colour_rgb(),
            "robot_poses": ws.robot_poses,
            "carrying": ws.carrying.tolist(),
            "half_width_m": self.platform.arena_half_width_m,
            "corner_radius_m": self.platform.arena_corner_radius_m,
        }

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self.platform.close()


__all__ = [
    "MOTION_TURN_LIMIT_RAD",
    "SortingWorld",
    "StepOutcome",
    "action_from_command",
    "command_from_action",
]
