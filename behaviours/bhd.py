"""BHD: Beckers, Holland and Deneubourg clustering (paper section 2.4, Fig. 4).

The robot drives straight ahead.  Contact with a cluster (the gripper puck
within the link distance of another puck) triggers PUSH, BACKUP and TURN; an
obstacle ahead (VFH+ with pucks invisible finds no way, or only one more than
45 degrees off) triggers TURN.  Pucks are invisible to its obstacle avoidance.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from behaviours.base import FSMBehaviour, FSMMemory, Handler, always, register
from behaviours.common import Turn, contacted_cluster, draw_turn
from behaviours.contract import Command, Observation
from behaviours.movement import BACKUP, PUSH, turn_command
from behaviours.vfh import WALL_ROBOT_LABELS, VFHParams, VFHPlus
from visionmap.types import LocalMap


class BHDState(enum.Enum):
    FORWARD = enum.auto()
    PUSH = enum.auto()
    BACKUP = enum.auto()
    TURN = enum.auto()


@dataclass(frozen=True)
class BHDParams:
    """Parameters of BHD (REFERENCE section 4).

    Attributes
    ----------
    push_steps, backup_steps : int
        Durations of PUSH (1) and BACKUP (5).
    turn_min_steps, turn_extra_steps : int
        TURN lasts ``turn_min_steps + U{0..turn_extra_steps}`` steps at full turn
        rate (5-10 steps: a random angle in [pi/2, pi], as the paper says).
    obstacle_angle_rad : float
        VFH+ choosing a direction further off than this counts as an obstacle ahead.
    vfh_turn_gain : float
        See ``VFHParams.turn_gain``.
    """

    push_steps: int = 1
    backup_steps: int = 5
    turn_min_steps: int = 5
    turn_extra_steps: int = 5
    obstacle_angle_rad: float = math.pi / 4
    vfh_turn_gain: float = 1.0

    def __post_init__(self) -> None:
        for k in ("push_steps", "backup_steps", "turn_min_steps"):
            if getattr(self, k) < 1:
                raise ValueError(f"{k}: must be >= 1, got {getattr(self, k)}")
        if self.turn_extra_steps < 0:
            raise ValueError(f"turn_extra_steps: must be >= 0, got {self.turn_extra_steps}")
        if not 0 < self.obstacle_angle_rad <= math.pi / 2:
            raise ValueError(
                f"obstacle_angle_rad: must be in (0, pi/2], got {self.obstacle_angle_rad}"
            )


@dataclass
class BHDMemory(FSMMemory):
    """BHD's memory: the state, its timer and the current turn."""

    turn: Turn = field(default_factory=Turn)


@register("bhd")
class BHD(FSMBehaviour[LocalMap]):
    """The BHD finite-state machine.  Its handlers read the local map."""

    Params = BHDParams
    State = BHDState
    params: BHDParams
    mem: BHDMemory

    def reset(self) -> None:
        self.mem = BHDMemory(state=BHDState.FORWARD)
        self.vfh = VFHPlus(VFHParams(turn_gain=self.params.vfh_turn_gain))

    def prepare(self, observation: Observation, rng: np.random.Generator) -> LocalMap | None:
        return observation.local_map

    def handlers(self) -> Mapping[enum.Enum, Handler[LocalMap]]:
        S = BHDState
        return {
            S.FORWARD: Handler(self._leave_forward, always(PUSH)),  # full speed ahead
            S.PUSH: Handler(self._leave_push, always(PUSH)),
            S.BACKUP: Handler(self._leave_backup, always(BACKUP)),
            S.TURN: Handler(self._leave_turn, self._turn),
        }

    def _leave_forward(self, lm: LocalMap, rng: np.random.Generator) -> BHDState:
        if contacted_cluster(lm):
            return BHDState.PUSH
        angle = self.vfh.choose_angle(lm.grid, 0.0, obstacle_labels=WALL_ROBOT_LABELS)
        if angle is None or abs(angle) > self.params.obstacle_angle_rad:
            return self._start_turn(lm, rng)
        return BHDState.FORWARD

    def _leave_push(self, lm: LocalMap, rng: np.random.Generator) -> BHDState:
        return BHDState.BACKUP if self.mem.timer >= self.params.push_steps else BHDState.PUSH

    def _leave_backup(self, lm: LocalMap, rng: np.random.Generator) -> BHDState:
        if self.mem.timer >= self.params.backup_steps:
            return self._start_turn(lm, rng)
        return BHDState.BACKUP

    def _leave_turn(self, lm: LocalMap, rng: np.random.Generator) -> BHDState:
        return BHDState.FORWARD if self.mem.timer >= self.mem.turn.steps else BHDState.TURN

    def _start_turn(self, lm: LocalMap, rng: np.random.Generator) -> BHDState:
        p = self.params
        self.mem.turn = draw_turn(
            lm.grid, rng, min_steps=p.turn_min_steps, extra_steps=p.turn_extra_steps
        )
        return BHDState.TURN

    def _turn(self, lm: LocalMap, rng: np.random.Generator) -> Command:
        return turn_command(self.mem.turn.side)
