"""Sorting behaviours as finite-state machines, and the platform-behaviour contract.

Behaviours are chosen by name from a registry::

    from behaviours import make_behaviour, BehaviourContext
    ctx = BehaviourContext(("red", "green"))
    b = make_behaviour("cachecons", {"separation": "ignore"}, context=ctx)

Third-party behaviours register under the entry-point group ``cachecons.behaviours``;
``docs/behaviours.md`` describes the interface, with a complete example.
"""

from behaviours.base import (
    BEHAVIOURS,
    Behaviour,
    BehaviourContext,
    BehaviourReport,
    FSMBehaviour,
    FSMMemory,
    Handler,
    always,
    check_behaviour,
    get_behaviour,
    params_from_dict,
    register,
)
from behaviours.contract import STOP, Command, Observation

# Built-in behaviours register themselves on import.
from behaviours import bhd as _bhd  # noqa: F401  isort: skip
from behaviours import cachecons as _cachecons  # noqa: F401  isort: skip
from behaviours import probseek as _probseek  # noqa: F401  isort: skip


def make_behaviour(
    name: str, params: dict | None = None, *, context: BehaviourContext
) -> Behaviour:
    """Build the behaviour registered as ``name`` with params from plain data."""
    cls = get_behaviour(name)
    p = params_from_dict(cls.Params, params or {}, where="behaviour.params") if params else None
    return cls(p, context=context)


__all__ = [
    "BEHAVIOURS",
    "STOP",
    "Behaviour",
    "BehaviourContext",
    "BehaviourReport",
    "Command",
    "FSMBehaviour",
    "FSMMemory",
    "Handler",
    "Observation",
    "always",
    "check_behaviour",
    "get_behaviour",
    "make_behaviour",
    "params_from_dict",
    "register",
]
