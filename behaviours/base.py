"""The behaviour contract: finite-state machines chosen by name.

A behaviour (as in ARGoS's foraging controller) has an ``enum.Enum`` of
states, a frozen params dataclass and a mutable memory dataclass.  Its
``step(observation, rng)`` dispatches to one method per state and returns a
:class:`Command`; ``reset()`` brings back exactly the memory it had after
construction.  It gets only what a robot could know: its local map, its own
pose where the platform gives one, the step count and its own timers and
memory.  It never sees the world.

Timers count control steps.  A transition resets the timer, and the new state
acts in the same step (as in the original).
"""

from __future__ import annotations

import dataclasses
import enum
import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from behaviours.contract import STOP, Command, Observation
from behaviours.registry import Registry
from visionmap.geometry import ARENA_WIDTH_M
from visionmap.suggest import did_you_mean

BEHAVIOURS: Registry[type[Behaviour]] = Registry("behaviour", "cachecons.behaviours")


def register(name: str) -> Callable[[type[Behaviour]], type[Behaviour]]:
    """Class decorator: ``@register("cachecons")`` adds a behaviour to the registry."""

    def deco(cls: type[Behaviour]) -> type[Behaviour]:
        BEHAVIOURS.register(name, cls)
        cls.name = name
        return cls

    return deco


def get_behaviour(name: str) -> type[Behaviour]:
    """The behaviour class registered as ``name`` (raises with a "did you mean")."""
    return BEHAVIOURS.get(name)


@dataclass(frozen=True)
class BehaviourContext:
    """What every robot knows about the task before it starts.

    Attributes
    ----------
    colours : tuple of str
        Puck colour names, by index.
    arena_width_m : float
        Side of the arena (the informed variant places its caches from it);
        the paper's 1.87 m (``visionmap.geometry.ARENA_WIDTH_M``) by default.
    robot_index : int
        This robot's index in the swarm (the informed variant's first robots).
    """

    colours: tuple[str, ...]
    arena_width_m: float = ARENA_WIDTH_M
    robot_index: int = 0

    @property
    def n_colours(self) -> int:
        return len(self.colours)


@dataclass(frozen=True)
class BehaviourReport:
    """What a behaviour tells the trial loop after a step (for logs and metrics).

    Attributes
    ----------
    state : str
        Name of the current FSM state.
    cache_points_m : (C, 2) float64
        Cache point per colour in the arena frame, NaN where none.
    cache_sizes : (C,) float64
        Remembered cache sizes, NaN where none.
    """

    state: str
    cache_points_m: np.ndarray
    cache_sizes: np.ndarray


def params_from_dict(cls: type, values: dict[str, Any], *, where: str = "params") -> Any:
    """Build a frozen params dataclass from plain data, with errors naming the field.

    Unknown keys get a "did you mean".  Values are converted to the field's
    type (int, float, bool, str); the dataclass's own ``__post_init__`` checks ranges.
    """
    names = {f.name: f for f in dataclasses.fields(cls)}
    kw: dict[str, Any] = {}
    for k, v in values.items():
        if k not in names:
            raise ValueError(
                f"{where}.{k}: unknown parameter{did_you_mean(k, names)} (known: {sorted(names)})"
            )
        ftype = names[k].type
        ftype = ftype if isinstance(ftype, str) else getattr(ftype, "__name__", str(ftype))
        try:
            if ftype == "bool":
                if not isinstance(v, bool):
                    raise TypeError
            elif ftype == "int":
                if isinstance(v, bool) or not isinstance(v, int):
                    raise TypeError
            elif ftype == "float":
                if isinstance(v, bool) or not isinstance(v, int | float):
                    raise TypeError
                v = float(v)
            elif ftype == "str" and not isinstance(v, str):
                raise TypeError
        except TypeError:
            raise ValueError(f"{where}.{k}: must be {ftype}, got {v!r}") from None
        kw[k] = v
    try:
        return cls(**kw)
    except ValueError as e:
        raise ValueError(f"{where}.{e}") from None


class Behaviour(ABC):
    """Base class of all sorting behaviours.

    Subclasses define ``Params`` (a frozen dataclass with defaults), ``State``
    (an Enum), ``reset()`` (which builds the memory, ``self.mem``), ``step()``,
    ``report()`` and ``state_name``.  Finite-state machines whose memory is an
    :class:`FSMMemory` derive from :class:`FSMBehaviour`, which supplies
    ``state_name`` and ``_enter``.
    """

    name: ClassVar[str] = ""
    Params: ClassVar[type]
    State: ClassVar[type[enum.Enum]]

    def __init__(self, params: Any = None, *, context: BehaviourContext) -> None:
        self.params = params if params is not None else self.Params()
        if not isinstance(self.params, self.Params):
            raise TypeError(
                f"params must be {self.Params.__name__}, got {type(self.params).__name__}"
            )
        self.context = context
        self.reset()

    # ---- the contract
    @abstractmethod
    def reset(self) -> None:
        """Bring back the memory the behaviour had after construction."""

    @abstractmethod
    def step(self, observation: Observation, rng: np.random.Generator) -> Command:
        """Decide the command for this control step."""

    @abstractmethod
    def report(self) -> BehaviourReport:
        """The current state and cache points, for the trial loop's logs."""

    # ---- helpers for subclasses
    def _no_caches(self) -> BehaviourReport:
        n = self.context.n_colours
        return BehaviourReport(
            state=self.state_name,
            cache_points_m=np.full((n, 2), np.nan),
            cache_sizes=np.full(n, np.nan),
        )

    @property
    @abstractmethod
    def state_name(self) -> str:
        """Name of the current state."""


@dataclass
class FSMMemory:
    """Memory shared by every FSM here: state, timer and a target."""

    state: enum.Enum
    timer: int = 0
    target_xy_m: tuple[float, float] | None = None
    turn_steps: int = 0
    turn_side: int = 1
    carried: str | None = None
    extra: dict[str, Any] = field(default_factory=dict)


class FSMBehaviour(Behaviour):
    """A behaviour whose memory ``mem`` is an :class:`FSMMemory`."""

    mem: FSMMemory

    @property
    def state_name(self) -> str:
        return self.mem.state.name

    def _enter(self, state: enum.Enum) -> None:
        """Switch state and restart the state timer."""
        self.mem.state = state
        self.mem.timer = 0


def check_behaviour(cls: type[Behaviour], *, steps: int = 60, seed: int = 0) -> None:
    """Conformance checks every registered behaviour must pass (like Gymnasium's env checker).

    * it has a frozen ``Params`` dataclass with defaults and an ``Enum`` of states;
    * it steps on empty, cluttered and pose-less observations and returns valid Commands;
    * ``reset()`` restores the memory it had after construction;
    * the same observations and seed give the same commands (determinism);
    * its report has one cache point and size per colour.

    Raises ``ValueError`` with a message naming the behaviour.
    """
    from behaviours.testing import observation_sequence

    name = cls.name or cls.__name__

    def fail(msg: str) -> None:
        raise ValueError(f"behaviour {name!r}: {msg}")

    if not dataclasses.is_dataclass(cls.Params):
        fail("Params must be a dataclass")
    if not cls.Params.__dataclass_params__.frozen:  # type: ignore[attr-defined]
        fail("Params must be a frozen dataclass")
    cls.Params()  # every parameter has a default
    if not (isinstance(cls.State, type) and issubclass(cls.State, enum.Enum)):
        fail("State must be an Enum")
    ctx = BehaviourContext(colours=("red", "green"))
    obs_seq = observation_sequence(steps, seed=seed)

    def run() -> list[Command]:
        b = cls(context=ctx)
        rng = np.random.default_rng(seed)
        out = []
        for obs in obs_seq:
            c = b.step(obs, rng)
            if not isinstance(c, Command):
                fail(f"step returned {type(c).__name__}, not a Command")
            if not (math.isfinite(c.forward) and math.isfinite(c.turn_rad)):
                fail(f"step returned a non-finite command {c}")
            rep = b.report()
            if rep.state not in {s.name for s in cls.State}:
                fail(f"report().state {rep.state!r} is not one of its states")
            if rep.cache_points_m.shape != (2, 2) or rep.cache_sizes.shape != (2,):
                fail("report() must give (colours, 2) cache points and (colours,) sizes")
            out.append(c)
        return out

    first = run()
    if run() != first:
        fail("the same observations and seed gave different commands")
    b = cls(context=ctx)
    fresh = repr(_memory_of(b))
    rng = np.random.default_rng(seed)
    for obs in obs_seq[: steps // 2]:
        b.step(obs, rng)
    b.reset()
    if repr(_memory_of(b)) != fresh:
        fail("reset() did not restore the memory it had after construction")
    # A pose-less observation must not crash (the robot may stop).
    b.step(dataclasses.replace(obs_seq[0], pose_m_rad=None), np.random.default_rng(seed))
    if STOP.forward != 0.0:
        fail("internal: STOP changed")


def _memory_of(b: Behaviour) -> Any:
    mem = getattr(b, "mem", None)
    if mem is None:
        raise ValueError(f"behaviour {b.name!r} keeps no 'mem' memory dataclass")
    if dataclasses.is_dataclass(mem) and not isinstance(mem, type):
        return dataclasses.asdict(mem)
    return mem
