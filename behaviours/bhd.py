"""BHD: Beckers, Holland and Deneubourg clustering (paper section 2.4, Fig. 4).

The robot drives straight ahead.  Contact with a cluster (the gripper puck
within the link distance of another puck) triggers PUSH, BACKUP and TURN; an
obstacle ahead (VFH+ with pucks invisible finds no way, or only one more than
45 degrees off) triggers TURN.  Pucks are invisible to its obstacle avoidance.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from behaviours.base import BehaviourReport, FSMBehaviour, FSMMemory, register
from behaviours.common import contacted_cluster
from behaviours.contract import STOP, Command, Observation
from behaviours.movement import BACKUP, PUSH, turn_command, turn_duration_steps
from behaviours.vfh import WALL_ROBOT_LABELS, VFHParams, VFHPlus, freer_side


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


@register("bhd")
class BHD(FSMBehaviour):
    """The BHD finite-state machine."""

    Params = BHDParams
    State = BHDState

    def reset(self) -> None:
        self.mem = FSMMemory(state=BHDState.FORWARD)
        self.vfh = VFHPlus(VFHParams(turn_gain=self.params.vfh_turn_gain))

    def report(self) -> BehaviourReport:
        return self._no_caches()

    def step(self, observation: Observation, rng: np.random.Generator) -> Command:
        lm = observation.local_map
        if lm is None:
            return STOP
        m, p = self.mem, self.params
        m.carried = lm.carried
        s = m.state
        if s is BHDState.FORWARD:
            if contacted_cluster(lm):
                self._enter(BHDState.PUSH)
            else:
                angle = self.vfh.choose_angle(lm.grid, 0.0, obstacle_labels=WALL_ROBOT_LABELS)
                if angle is None or abs(angle) > p.obstacle_angle_rad:
                    self._start_turn(lm, rng)
        elif s is BHDState.PUSH:
            if m.timer >= p.push_steps:
                self._enter(BHDState.BACKUP)
        elif s is BHDState.BACKUP:
            if m.timer >= p.backup_steps:
                self._start_turn(lm, rng)
        elif s is BHDState.TURN and m.timer >= m.turn_steps:
            self._enter(BHDState.FORWARD)
        m.timer += 1
        s = m.state
        if s is BHDState.FORWARD:
            return PUSH  # full speed ahead
        if s is BHDState.PUSH:
            return PUSH
        if s is BHDState.BACKUP:
            return BACKUP
        return turn_command(m.turn_side)

    def _start_turn(self, lm, rng: np.random.Generator) -> None:
        self._enter(BHDState.TURN)
        self.mem.turn_side = freer_side(lm.grid)
        self.mem.turn_steps = turn_duration_steps(
            rng, min_steps=self.params.turn_min_steps, extra_steps=self.params.turn_extra_steps
        )
