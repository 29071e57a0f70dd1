"""The behaviour contract: finite-state machines chosen by name.

A behaviour (as in ARGoS's foraging controller) has an ``enum.Enum`` of
states, a frozen params dataclass and a mutable memory dataclass.  Its
``step(observation, rng)`` returns a :class:`Command`; ``reset()`` brings back
exactly the memory it had after construction.  It gets only what a robot could
know: its local map, its own pose where the platform gives one, the step count
and its own timers and memory.  It never sees the world.

Finite-state machines derive from :class:`FSMBehaviour`, whose ``step`` is one
dispatch: the per-step bookkeeping every state shares (:meth:`FSMBehaviour.prepare`),
then a table from state to :class:`Handler`.  Timers count control steps.  A
transition resets the timer, and the new state acts in the same step (as in the
original).  ``docs/behaviours.md`` describes the interface for plugin authors.
"""

from __future__ import annotations

import dataclasses
import enum
import functools
import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Annotated, Any, ClassVar, Generic, TypeVar

import numpy as np
from pydantic import Field, create_model

from behaviours.contract import STOP, Command, Observation
from behaviours.registry import Registry
from visionmap.geometry import ARENA_WIDTH_M
from visionmap.schema import Schema, parse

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

    @classmethod
    def without_caches(cls, state: str, n_colours: int) -> BehaviourReport:
        """The report of a behaviour that keeps no caches: NaN points and sizes.

        Examples
        --------
        >>> r = BehaviourReport.without_caches("FORWARD", 2)
        >>> r.cache_points_m.shape, r.cache_sizes.shape
        ((2, 2), (2,))
        """
        return cls(
            state=state,
            cache_points_m=np.full((n_colours, 2), np.nan),
            cache_sizes=np.full(n_colours, np.nan),
        )


class _ParamsSchema(Schema):
    """The base of a params dataclass's schema: its keys are ``parameters`` in messages."""

    key_called: ClassVar[str] = "parameter"


_PLAIN_TYPES: dict[str, Any] = {
    "bool": bool,
    "int": int,
    "float": Annotated[float, Field(allow_inf_nan=False)],
    "str": str,
}


@functools.cache
def params_schema(cls: type) -> type[Schema]:
    """The schema of a params dataclass as YAML gives it (:mod:`visionmap.schema`).

    Its ``bool``, ``int``, ``float`` (finite) and ``str`` fields are typed strictly,
    any other field is passed on as YAML gives it; the dataclass's own
    ``__post_init__`` checks the ranges.
    """
    fields: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        name = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", str(f.type))
        fields[f.name] = (_PLAIN_TYPES.get(name, Any), None)  # the dataclass has the defaults
    return create_model(  # type: ignore[call-overload, no-any-return]
        f"{cls.__name__}Schema", __base__=_ParamsSchema, **fields
    )


def params_from_dict(cls: type, values: dict[str, Any], *, where: str = "params") -> Any:
    """Build a frozen params dataclass from plain data, with errors naming the field.

    The values go through :func:`params_schema` (an unknown key gets a "did you
    mean", a wrong type names the field and the type), then the dataclass's own
    ``__post_init__`` checks ranges; its ``ValueError`` gets ``where`` in front.
    """
    given = parse(params_schema(cls), dict(values), prefix=where).model_dump(exclude_unset=True)
    try:
        return cls(**given)
    except ValueError as e:
        raise ValueError(f"{where}.{e}") from None


class Behaviour(ABC):
    """Base class of all sorting behaviours.

    Subclasses define ``Params`` (a frozen dataclass with defaults), ``State``
    (an Enum), ``reset()`` (which builds the memory, ``self.mem``), ``step()``
    and ``state_name``; ``report()`` defaults to one without caches.
    Finite-state machines derive from :class:`FSMBehaviour`, which supplies
    ``step`` and ``state_name``.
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

    def report(self) -> BehaviourReport:
        """The current state and cache points, for the trial loop's logs.

        This default is for behaviours that keep no caches.
        """
        return BehaviourReport.without_caches(self.state_name, self.context.n_colours)

    @property
    @abstractmethod
    def state_name(self) -> str:
        """Name of the current state."""


@dataclass
class FSMMemory:
    """The memory every finite-state machine has; behaviours add their own fields.

    Attributes
    ----------
    state : Enum
        The current state.
    timer : int
        Steps acted in the current state: 0 on entering it, and the dispatch adds
        1 before each action, so the action in the step a state is entered sees 1,
        and so do its exit rules in the next step.
    """

    state: enum.Enum
    timer: int = 0


View = TypeVar("View")
"""What a behaviour's handlers read each step, made by its ``prepare``."""


@dataclass(frozen=True, slots=True)
class Handler(Generic[View]):
    """What one state does in a control step.

    Attributes
    ----------
    next_state : callable ``(view, rng) -> State``
        The state's exit rules: the state to be in this step (its own state to
        stay).  It may store what the next state needs (a target, a turn).
    act : callable ``(view, rng) -> Command``
        The state's action, run every step the robot is in the state, including
        the step it is entered.
    """

    next_state: Callable[[View, np.random.Generator], enum.Enum]
    act: Callable[[View, np.random.Generator], Command]


def always(command: Command) -> Callable[[Any, np.random.Generator], Command]:
    """An action that returns ``command`` whatever it sees, e.g. ``Handler(..., always(PUSH))``.

    Examples
    --------
    >>> always(STOP)(None, None)
    Command(forward=0.0, turn_rad=0.0)
    """

    def act(view: Any, rng: np.random.Generator) -> Command:
        return command

    return act


class FSMBehaviour(Behaviour, Generic[View]):
    """A finite-state machine: per-step bookkeeping, then one table dispatch.

    Subclasses define ``reset()`` (building ``self.mem``, an :class:`FSMMemory`
    or a subclass of it), :meth:`prepare` and :meth:`handlers`, and may define
    :meth:`forced_state`.  Each control step, :meth:`step`

    1. calls ``prepare(observation, rng)``: the bookkeeping every state shares,
       returning the view the handlers read (or None: the robot stops);
    2. asks ``forced_state(view)`` for a rule that holds in every state; if it
       names a state, that state is entered afresh (its timer restarts, even if
       the robot is already in it) and the current state's exits are not checked;
    3. otherwise calls the current state's ``next_state(view, rng)``; a
       different state is entered (its timer restarts);
    4. adds one to the timer and returns the (new) state's ``act(view, rng)``.
    """

    mem: FSMMemory

    def __init__(self, params: Any = None, *, context: BehaviourContext) -> None:
        super().__init__(params, context=context)
        self._handlers: Mapping[enum.Enum, Handler[View]] = self.handlers()
        missing = [s.name for s in self.State if s not in self._handlers]
        if missing:
            raise TypeError(f"{type(self).__name__}.handlers() has no handler for {missing}")
        self._by_id = handlers_by_identity(self._handlers)

    @abstractmethod
    def prepare(self, observation: Observation, rng: np.random.Generator) -> View | None:
        """The per-step bookkeeping every state shares, before the dispatch.

        Returns what the handlers read this step (often the local map), or
        None when the robot cannot act (no local map, no pose): it stops.
        """

    @abstractmethod
    def handlers(self) -> Mapping[enum.Enum, Handler[View]]:
        """The dispatch table: a :class:`Handler` for every state (built once)."""

    def forced_state(self, view: View) -> enum.Enum | None:
        """A rule that holds in every state: the state to enter afresh now, or None."""
        return None

    def step(self, observation: Observation, rng: np.random.Generator) -> Command:
        """One control step: :meth:`prepare`, the transition, the state's action."""
        view = self.prepare(observation, rng)
        if view is None:
            return STOP
        m = self.mem
        by_id = self._by_id
        forced = self.forced_state(view)
        if forced is not None:
            self._enter(forced)
            handler = by_id[id(forced)]
        else:
            handler = by_id[id(m.state)]
            following = handler.next_state(view, rng)
            if following is not m.state:
                self._enter(following)
                handler = by_id[id(following)]
        m.timer += 1
        return handler.act(view, rng)

    @property
    def state_name(self) -> str:
        return self.mem.state.name

    def _enter(self, state: enum.Enum) -> None:
        """Switch state and restart the state timer."""
        self.mem.state = state
        self.mem.timer = 0


def handlers_by_identity(handlers: Mapping[enum.Enum, Handler[View]]) -> dict[int, Handler[View]]:
    """The dispatch table keyed by ``id(state)``, for :meth:`FSMBehaviour.step`.

    ``Enum.__hash__`` is a Python function (``hash(self._name_)``), so every lookup
    by state runs one more Python frame; ``step`` looks up one or two states a robot
    per control step.  Enum members are singletons that live as long as their class,
    so their ids are stable and equal exactly when the members are identical, which
    is how ``step`` compares states.  A state with no handler raises ``KeyError``
    either way (the constructor has checked that every state has one).
    """
    return {id(state): handler for state, handler in handlers.items()}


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


def _memory_of(b: Behaviour) -> Any:
    mem = getattr(b, "mem", None)
    if mem is None:
        raise ValueError(f"behaviour {b.name!r} keeps no 'mem' memory dataclass")
    if dataclasses.is_dataclass(mem) and not isinstance(mem, type):
        return dataclasses.asdict(mem)
    return mem
