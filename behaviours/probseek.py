"""PROBSEEK: probabilistic seeking of small clusters to pick up and large ones to
deposit at (paper section 2.5, Fig. 5a; REFERENCE section 4).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from behaviours.base import BehaviourReport, FSMBehaviour, FSMMemory, register
from behaviours.common import (
    contacted_cluster,
    filter_clusters,
    pickup_puck,
    track_cluster,
    track_puck,
)
from behaviours.contract import STOP, Command, Observation
from behaviours.deneubourg import deposit_probability, pick_up_probability
from behaviours.movement import (
    BACKUP,
    PUSH,
    approach_command,
    turn_command,
    turn_duration_steps,
    wander_angle,
)
from behaviours.vfh import VFHParams, VFHPlus, freer_side, obstacle_label_set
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


class ScanTargetMixin:
    """Wandering and target tracking shared by PROBSEEK and CACHECONS."""

    vfh: VFHPlus
    mem: FSMMemory
    params: ProbSeekParams

    def _wander(self, lm: LocalMap, rng: np.random.Generator) -> Command:
        goal = wander_angle(rng, sigma_rad=self.params.wander_sigma_rad)
        return self.vfh.steer(lm.grid, goal, obstacle_labels=obstacle_label_set(pucks=True))

    def _steer_to(self, lm: LocalMap, bearing: float, exclude_colour: int | None) -> Command:
        labels = obstacle_label_set(pucks=True, exclude_colour_index=exclude_colour)
        return self.vfh.steer(lm.grid, bearing, obstacle_labels=labels)

    def _turn(self, lm: LocalMap, rng: np.random.Generator) -> None:
        self.mem.turn_side = freer_side(lm.grid)
        self.mem.turn_steps = turn_duration_steps(
            rng, min_steps=self.params.turn_min_steps, extra_steps=self.params.turn_extra_steps
        )


@register("probseek")
class ProbSeek(ScanTargetMixin, FSMBehaviour):
    """The PROBSEEK finite-state machine."""

    Params = ProbSeekParams
    State = ProbSeekState

    def reset(self) -> None:
        self.mem = FSMMemory(state=ProbSeekState.PU_SCAN)
        self.vfh = VFHPlus(VFHParams(turn_gain=self.params.vfh_turn_gain))

    def report(self) -> BehaviourReport:
        return self._no_caches()

    def step(self, observation: Observation, rng: np.random.Generator) -> Command:
        lm = observation.local_map
        if lm is None:
            return STOP
        m, p = self.mem, self.params
        S = ProbSeekState
        carrying = lm.carried is not None
        s = m.state
        if s is S.PU_SCAN:
            if carrying:
                self._enter(S.DE_SCAN)
            else:
                c = smallest_cluster(filter_clusters(lm))
                if c is not None and rng.random() < pick_up_probability(c.size, k1=p.k1):
                    puck = pickup_puck(c, lm.pucks)
                    if puck is not None:
                        m.target_xy_m = puck.xy_m
                        self._enter(S.PU_TARGET)
        elif s is S.PU_TARGET:
            if carrying:
                self._enter(S.DE_SCAN)
            else:
                now = track_puck(lm, m.target_xy_m) if m.target_xy_m else None
                if now is None or m.timer > p.pu_target_steps:
                    self._enter(S.PU_SCAN)
                else:
                    m.target_xy_m = now
        elif s is S.DE_SCAN:
            if not carrying:
                self._enter(S.PU_SCAN)
            else:
                c = largest_cluster(filter_clusters(lm), lm.carried)
                if c is not None and rng.random() < deposit_probability(c.size, k2=p.k2):
                    m.target_xy_m = c.centroid_m
                    self._enter(S.DE_TARGET)
        elif s is S.DE_TARGET:
            if not carrying:
                self._enter(S.PU_SCAN)
            elif contacted_cluster(lm):
                self._enter(S.DE_PUSH)
            else:
                now = track_cluster(lm, m.target_xy_m) if m.target_xy_m else None
                if now is None or m.timer > p.de_target_steps:
                    self._enter(S.DE_SCAN)
                else:
                    m.target_xy_m = now
        elif s is S.DE_PUSH:
            if m.timer >= p.push_steps:
                self._enter(S.DE_BACKUP)
        elif s is S.DE_BACKUP:
            if m.timer >= p.backup_steps:
                self._enter(S.DE_TURN)
                self._turn(lm, rng)
        elif s is S.DE_TURN and m.timer >= m.turn_steps:
            self._enter(S.PU_SCAN)
        m.timer += 1
        return self._act(lm, rng)

    def _act(self, lm: LocalMap, rng: np.random.Generator) -> Command:
        S = ProbSeekState
        s = self.mem.state
        if s in (S.PU_SCAN, S.DE_SCAN):
            return self._wander(lm, rng)
        if s in (S.PU_TARGET, S.DE_TARGET):
            assert self.mem.target_xy_m is not None
            return approach_command(self.mem.target_xy_m)
        if s is S.DE_PUSH:
            return PUSH
        if s is S.DE_BACKUP:
            return BACKUP
        return turn_command(self.mem.turn_side)
