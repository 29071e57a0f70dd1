"""A third-party behaviour: spin on the spot, backing off when anything is close.

It registers through the ``cachecons.behaviours`` entry-point group in this
package's ``pyproject.toml``; ``cachecons`` finds it without importing it by name.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from behaviours import Behaviour, BehaviourContext, Command, Observation
from behaviours.base import FSMMemory
from visionmap import labels as L


class SpinState(enum.Enum):
    SPIN = enum.auto()
    BACK = enum.auto()


@dataclass(frozen=True)
class SpinParams:
    turn_rad: float = 0.5
    back_steps: int = 3


class Spin(Behaviour):
    """Spin left; back off for a few steps when an obstacle is in the grid."""

    name = "demo_spin"
    Params = SpinParams
    State = SpinState

    def __init__(self, params: SpinParams | None = None, *, context: BehaviourContext) -> None:
        super().__init__(params, context=context)

    def reset(self) -> None:
        self.mem = FSMMemory(state=SpinState.SPIN)

    @property
    def state_name(self) -> str:
        return self.mem.state.name

    def report(self):
        return self._no_caches()

    def step(self, observation: Observation, rng: np.random.Generator) -> Command:
        lm = observation.local_map
        if lm is None:
            return Command()
        blocked = bool((lm.grid.labels == L.OBSTACLE).any())
        if self.mem.state is SpinState.SPIN and blocked:
            self.mem.state, self.mem.timer = SpinState.BACK, 0
        elif self.mem.state is SpinState.BACK and self.mem.timer >= self.params.back_steps:
            self.mem.state, self.mem.timer = SpinState.SPIN, 0
        self.mem.timer += 1
        if self.mem.state is SpinState.BACK:
            return Command(-1.0, 0.0)
        return Command(0.0, self.params.turn_rad)
