"""The one step loop: the order in which a swarm is stepped, and the observers of a trial.

A step ``k`` of a trial or of a learning episode is, in this order and only
here (:class:`Swarm`):

1. the disturbances due at step ``k`` move pucks (never at step 0, never at
   the last step);
2. every robot observes;
3. every robot's command (its behaviour's, or the agent's action) is given;
4. the platform advances one control step, to step ``k + 1``.

The trial runs it in :class:`StepLoop`, whose observers look at the world at
each step before it is stepped, each when it says it is due: records,
snapshots, video, the viewer's trace, progress.  The learning environments
(:mod:`tools.rl.world`) drive the same :class:`Swarm` one step per action:
their agents decide between 2 and 3, so an environment's step is 3 and 4
(:meth:`Swarm.act`), its measure, then 1 and 2 (:meth:`Swarm.observe`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from typing import Any, Protocol

from behaviours.contract import Command, Observation
from platforms import Disturbances, Platform
from tools.config import DisturbanceConfig

Decide = Callable[[list[Observation]], Iterable[Command]]
"""Each robot's command, in robot order, from every robot's observation."""


def disturb(platform: Disturbances, d: DisturbanceConfig, step: int, rng: Any) -> None:
    """The disturbances due before step ``step`` (never at step 0, unlike the original)."""
    if d.shift_every and step % d.shift_every == 0:
        platform.shift_pucks(d.shift_distance_m, rng)
    if d.shuffle_every and step % d.shuffle_every == 0:
        platform.reinsert_pucks(rng)


class Swarm:
    """A platform stepped in the one order: disturb, observe, act, step.

    Parameters
    ----------
    platform : Platform
    disturbances : DisturbanceConfig
    disturbed : Disturbances or None
        The platform, when the config disturbs it (:func:`tools.trial.check_capabilities`).
    rng : numpy.random.Generator
        The disturbances' generator (:func:`tools.trial.trial_generators`).
    last_step : int
        The step the trial or episode ends at: nothing is disturbed there.
    """

    def __init__(
        self,
        platform: Platform,
        disturbances: DisturbanceConfig,
        disturbed: Disturbances | None,
        rng: Any,
        *,
        last_step: int,
    ) -> None:
        self.platform = platform
        self.disturbances = disturbances
        self.disturbed = disturbed
        self.rng = rng
        self.last_step = last_step
        self.step_count = 0
        self.observations: list[Observation] = []  # the last ones; none before the first

    def reset(self, rng: Any) -> None:
        """Back to step 0 (after the platform's own reset), with a new disturbances' generator."""
        self.rng = rng
        self.step_count = 0
        self.observations = []

    def observe(self) -> list[Observation]:
        """The disturbances due at this step, then every robot's observation."""
        k = self.step_count
        if self.disturbed is not None and 0 < k < self.last_step:
            disturb(self.disturbed, self.disturbances, k, self.rng)
        self.observations = self.platform.observe_all()
        return self.observations

    def act(self, commands: Iterable[Command]) -> None:
        """Give each robot its command, in robot order, and advance one control step."""
        act = self.platform.act
        for i, command in enumerate(commands):
            act(i, command)
        self.platform.step()
        self.step_count += 1

    def step(self, decide: Decide) -> None:
        """One whole step: observe, and act with the commands ``decide`` gives (as it gives
        them, so that each robot's command reaches the platform before the next is made)."""
        self.act(decide(self.observe()))


def behaviours_decide(behaviours: Sequence[Any], rngs: Sequence[Any]) -> Decide:
    """Each robot's command from its behaviour, with its own generator."""

    def decide(observations: list[Observation]) -> Iterable[Command]:
        return map(_step_behaviour, behaviours, observations, rngs)

    return decide


def _step_behaviour(behaviour: Any, observation: Observation, rng: Any) -> Command:
    return behaviour.step(observation, rng)


class Moment:
    """What observers see at one step, before it is stepped: the platform, the robots'
    last observations, and the behaviours' reports (made once, when first asked for)."""

    __slots__ = ("_reports", "behaviours", "observations", "platform", "step")

    def __init__(
        self, step: int, platform: Platform, behaviours: Sequence[Any], observations: list
    ) -> None:
        self.step = step
        self.platform = platform
        self.behaviours = behaviours
        self.observations = observations
        self._reports: list | None = None

    @property
    def reports(self) -> list:
        if self._reports is None:
            self._reports = [b.report() for b in self.behaviours]
        return self._reports


class Observer(Protocol):
    """Looks at the world at each step it says it is due (whoever made it closes it)."""

    def due(self, step: int) -> bool: ...

    def record(self, moment: Moment) -> None: ...


class StepLoop:
    """Steps 0 to ``last_step`` of a swarm driven by behaviours, with observers.

    At each step the observers that are due record, in their order; then, before
    the last step, the swarm is stepped.  ``step`` is the step in progress (the
    steps done, once the loop has stopped)."""

    def __init__(
        self,
        swarm: Swarm,
        behaviours: Sequence[Any],
        rngs: Sequence[Any],
        observers: Sequence[Observer],
    ) -> None:
        self.swarm = swarm
        self.behaviours = behaviours
        self.decide = behaviours_decide(behaviours, rngs)
        self.observers = list(observers)
        self.step = 0

    def run(self) -> None:
        swarm, decide, behaviours, observers = (
            self.swarm,
            self.decide,
            self.behaviours,
            self.observers,
        )
        last = swarm.last_step
        for step in range(last + 1):
            self.step = step
            due = [o for o in observers if o.due(step)]
            if due:
                moment = Moment(step, swarm.platform, behaviours, swarm.observations)
                for o in due:
                    o.record(moment)
            if step < last:
                swarm.step(decide)


__all__ = ["Decide", "Moment", "Observer", "StepLoop", "Swarm", "behaviours_decide", "disturb"]
