"""PROBSEEK: probabilistic seeking of small clusters to pick up and large ones to
deposit at (paper section 2.5, Fig. 5a; REFERENCE section 4).
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from behaviours.base import FSMBehaviour, FSMMemory, Handler, always, register
from behaviours.common import (
    Turn,
    contacted_cluster,
    draw_turn,
    filter_clusters,
    pickup_puck,
    track_cluster,
    track_puck,
    wander,
)
from behaviours.contract import Command, Observation
from behaviours.deneubourg import deposit_probability, pick_up_probability
from behaviours.movement import BACKUP, PUSH, approach_command, turn_command
from behaviours.vfh import VFHParams, VFHPlus
from visionmap.clusters import largest_cluster, smallest_cluster
from visionmap.types import LocalMap


class ProbSeekState(enum.Enum):
    PU_SCAN = enum.auto()
    PU_TARGET = enum.auto()
    DE_SCAN = enum.auto()
    DE_TARGET = enum.auto()
    DE_PUSH = enum.auto()
    DE_BACKUP = enum.auto()
    DE_TURN = enum.auto()


@dataclass(frozen=True)
class ProbSeekParams:
    """Parameters of PROBSEEK (REFERENCE section 4; k1 = 1, k2 = 8 as in the paper).

    Attributes
    ----------
    k1, k2 : float
        Deneubourg pick-up and deposit constants (a negative value means probability 1).
    pu_target_steps, de_target_steps : int
        Give up a pick-up target after more than 20 steps, a deposit target after 40.
    push_steps, backup_steps, turn_min_steps, turn_extra_steps : int
        DE_PUSH 1, DE_BACKUP 5, DE_TURN 5 + U{0..5}.
    wander_sigma_rad : float
        Standard deviation of the wandering goal direction.
    vfh_turn_gain : float
        See ``VFHParams.turn_gain``.
    """

    k1: float = 1.0
    k2: float = 8.0
    pu_target_steps: int = 20
    de_target_steps: int = 40
    push_steps: int = 1
    backup_steps: int = 5
    turn_min_steps: int = 5
    turn_extra_steps: int = 5
    wander_sigma_rad: float = 0.5
    vfh_turn_gain: float = 1.0

    def __post_init__(self) -> None:
        for k in (
            "pu_target_steps",
            "de_target_steps",
            "push_steps",
            "backup_steps",
            "turn_min_steps",
        ):
            if getattr(self, k) < 1:
                raise ValueError(f"{k}: must be >= 1, got {getattr(self, k)}")
        if self.k1 == 0 or self.k2 == 0:
            raise ValueError(f"k1 and k2: must be non-zero, got {self.k1} and {self.k2}")
        if self.wander_sigma_rad < 0:
            raise ValueError(f"wander_sigma_rad: must be >= 0, got {self.wander_sigma_rad}")


@dataclass
class ProbSeekMemory(FSMMemory):
    """PROBSEEK's memory: the state, its timer, the target and the current turn.

    Attributes
    ----------
    target_xy_m : (x, y) or None
        The tracked pick-up puck or deposit cluster centroid, robot frame.
    turn : Turn
        DE_TURN's side and length.
    """

    target_xy_m: tuple[float, float] | None = None
    turn: Turn = field(default_factory=Turn)


@register("probseek")
class ProbSeek(FSMBehaviour[LocalMap]):
    """The PROBSEEK finite-state machine.  Its handlers read the local map."""

    Params = ProbSeekParams
    State = ProbSeekState
    params: ProbSeekParams
    mem: ProbSeekMemory

    def reset(self) -> None:
        self.mem = ProbSeekMemory(state=ProbSeekState.PU_SCAN)
        self.vfh = VFHPlus(VFHParams(turn_gain=self.params.vfh_turn_gain))

    def prepare(self, observation: Observation, rng: np.random.Generator) -> LocalMap | None:
        return observation.local_map

    def handlers(self) -> Mapping[enum.Enum, Handler[LocalMap]]:
        S = ProbSeekState
        return {
            S.PU_SCAN: Handler(self._leave_pu_scan, self._wander),
            S.PU_TARGET: Handler(self._leave_pu_target, self._approach),
            S.DE_SCAN: Handler(self._leave_de_scan, self._wander),
            S.DE_TARGET: Handler(self._leave_de_target, self._approach),
            S.DE_PUSH: Handler(self._leave_de_push, always(PUSH)),
            S.DE_BACKUP: Handler(self._leave_de_backup, always(BACKUP)),
            S.DE_TURN: Handler(self._leave_de_turn, self._turn),
        }

    # ---- exit rules, one per state
    def _leave_pu_scan(self, lm: LocalMap, rng: np.random.Generator) -> ProbSeekState:
        if lm.carried is not None:
            return ProbSeekState.DE_SCAN
        c = smallest_cluster(filter_clusters(lm))
        if c is not None and rng.random() < pick_up_probability(c.size, k1=self.params.k1):
            puck = pickup_puck(c, lm.pucks)
            if puck is not None:
                self.mem.target_xy_m = puck.xy_m
                return ProbSeekState.PU_TARGET
        return ProbSeekState.PU_SCAN

    def _leave_pu_target(self, lm: LocalMap, rng: np.random.Generator) -> ProbSeekState:
        m = self.mem
        if lm.carried is not None:
            return ProbSeekState.DE_SCAN
        now = track_puck(lm, m.target_xy_m) if m.target_xy_m is not None else None
        if now is None or m.timer > self.params.pu_target_steps:
            return ProbSeekState.PU_SCAN
        m.target_xy_m = now
        return ProbSeekState.PU_TARGET

    def _leave_de_scan(self, lm: LocalMap, rng: np.random.Generator) -> ProbSeekState:
        if lm.carried is None:
            return ProbSeekState.PU_SCAN
        c = largest_cluster(filter_clusters(lm), lm.carried)
        if c is not None and rng.random() < deposit_probability(c.size, k2=self.params.k2):
            self.mem.target_xy_m = c.centroid_m
            return ProbSeekState.DE_TARGET
        return ProbSeekState.DE_SCAN

    def _leave_de_target(self, lm: LocalMap, rng: np.random.Generator) -> ProbSeekState:
        m = self.mem
        if lm.carried is None:
            return ProbSeekState.PU_SCAN
        if contacted_cluster(lm):
            return ProbSeekState.DE_PUSH
        now = track_cluster(lm, m.target_xy_m) if m.target_xy_m is not None else None
        if now is None or m.timer > self.params.de_target_steps:
            return ProbSeekState.DE_SCAN
        m.target_xy_m = now
        return ProbSeekState.DE_TARGET

    def _leave_de_push(self, lm: LocalMap, rng: np.random.Generator) -> ProbSeekState:
        if self.mem.timer >= self.params.push_steps:
            return ProbSeekState.DE_BACKUP
        return ProbSeekState.DE_PUSH

    def _leave_de_backup(self, lm: LocalMap, rng: np.random.Generator) -> ProbSeekState:
        p = self.params
        if self.mem.timer >= p.backup_steps:
            self.mem.turn = draw_turn(
                lm.grid, rng, min_steps=p.turn_min_steps, extra_steps=p.turn_extra_steps
            )
            return ProbSeekState.DE_TURN
        return ProbSeekState.DE_BACKUP

    def _leave_de_turn(self, lm: LocalMap, rng: np.random.Generator) -> ProbSeekState:
        if self.mem.timer >= self.mem.turn.steps:
            return ProbSeekState.PU_SCAN
        return ProbSeekState.DE_TURN

    # ---- actions
    def _wander(self, lm: LocalMap, rng: np.random.Generator) -> Command:
        return wander(self.vfh, lm, rng, sigma_rad=self.params.wander_sigma_rad)

    def _approach(self, lm: LocalMap, rng: np.random.Generator) -> Command:
        if self.mem.target_xy_m is None:
            raise RuntimeError("internal: a target state without a target")
        return approach_command(self.mem.target_xy_m)

    def _turn(self, lm: LocalMap, rng: np.random.Generator) -> Command:
        return turn_command(self.mem.turn.side)
