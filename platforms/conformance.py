"""Conformance checks every platform must pass, like Gymnasium's environment checker."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from behaviours.contract import Command, Observation
from platforms.base import Platform


def _fail(name: str, msg: str) -> None:
    raise ValueError(f"platform {name!r}: {msg}")


def check_platform(make: Callable[[], Platform], *, steps: int = 20, name: str = "") -> None:
    """Check a platform factory: interface, observations, commands, determinism, close.

    ``make`` builds a fresh platform each call (two are built, to compare runs).

    * ``reset(seed)``, ``observe(i)``, ``act(i, Command)``, ``step()`` and
      ``close()`` exist and work, and the platform is a context manager;
    * observations hold a uint8 image (BGR or labels), a finite pose when the
      platform localises, and the step count, which advances with ``step()``;
    * bad robot ids and non-Command actions are refused with clear errors;
    * the same seed and commands give identical observations (determinism).

    Raises ``ValueError`` naming the platform and what failed.
    """
    label = name or "platform"

    def run(p: Platform) -> list[tuple]:
        p.reset(7)
        trace = []
        for t in range(steps):
            for i in range(p.n_robots):
                o = p.observe(i)
                if not isinstance(o, Observation):
                    _fail(label, f"observe() returned {type(o).__name__}, not an Observation")
                if o.step != t:
                    _fail(label, f"observation step is {o.step}, expected {t}")
                if o.image is None or o.image.dtype != np.uint8 or o.image.ndim not in (2, 3):
                    _fail(label, "observation image must be a uint8 (H, W) or (H, W, 3) array")
                if o.pose_m_rad is not None and not np.all(np.isfinite(o.pose_m_rad)):
                    _fail(label, f"pose must be finite, got {o.pose_m_rad}")
                assert o.image is not None  # checked above
                trace.append((i, o.pose_m_rad, o.image.tobytes()))
                p.act(
                    i, Command(forward=1.0 if (t + i) % 3 else -0.5, turn_rad=0.3 * ((t % 5) - 2))
                )
            p.step()
        return trace

    with make() as a:
        if not isinstance(a, Platform):
            _fail(label, "does not implement the Platform interface")
        if a.n_robots < 1:
            _fail(label, "must have at least one robot for the checks")
        for bad in (-1, a.n_robots):
            try:
                a.observe(bad)
            except ValueError:
                pass
            else:
                _fail(label, f"observe({bad}) must raise ValueError")
        try:
            a.act(0, (1.0, 0.0))  # type: ignore[arg-type]
        except TypeError:
            pass
        else:
            _fail(label, "act() with a tuple must raise TypeError")
        first = run(a)
    with make() as b:
        second = run(b)
    if first != second:
        _fail(label, "the same seed and commands gave different observations")
