"""A third-party behaviour: spin on the spot, backing off when a wall is in view.

It registers through the ``cachecons.behaviours`` entry-point group in this
package's ``pyproject.toml``; ``cachecons`` finds it without importing it by
name.  It uses only public names of ``behaviours`` and ``visionmap``
(``docs/behaviours.md`` walks through it).
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from behaviours import Command, FSMBehaviour, FSMMemory, Handler, Observation, always
from visionmap import LocalMap
from visionmap import labels as L


class SpinState(enum.Enum):
    SPIN = enum.auto()
    BACK = enum.auto()


@dataclass(frozen=True)
class SpinParams:
    """Parameters of the demo.

    Attributes
    ----------
    turn_rad : float
        The turn commanded while spinning.
    back_steps : int
        How long BACK lasts, control steps.
    """

    turn_rad: float = 0.5
    back_steps: int = 3

    def __post_init__(self) -> None:
        if self.back_steps < 1:
            raise ValueError(f"back_steps: must be >= 1, got {self.back_steps}")


class Spin(FSMBehaviour[LocalMap]):
    """Spin left; back off for ``back_steps`` steps when a wall is in the grid."""

    name = "demo_spin"
    Params = SpinParams
    State = SpinState
    params: SpinParams

    def reset(self) -> None:
        self.mem = FSMMemory(state=SpinState.SPIN)

    def prepare(self, observation: Observation, rng: np.random.Generator) -> LocalMap | None:
        return observation.local_map  # None: no local map, and the robot stops

    def handlers(self) -> Mapping[enum.Enum, Handler[LocalMap]]:
        return {
            SpinState.SPIN: Handler(self._leave_spin, self._spin),
            SpinState.BACK: Handler(self._leave_back, always(Command(-1.0, 0.0))),
        }

    def _leave_spin(self, lm: LocalMap, rng: np.random.Generator) -> SpinState:
        wall = bool((lm.grid.labels == L.OBSTACLE).any())
        return SpinState.BACK if wall else SpinState.SPIN

    def _leave_back(self, lm: LocalMap, rng: np.random.Generator) -> SpinState:
        return SpinState.SPIN if self.mem.timer >= self.params.back_steps else SpinState.BACK

    def _spin(self, lm: LocalMap, rng: np.random.Generator) -> Command:
        return Command(0.0, self.params.turn_rad)
