"""Conformance checks every platform must pass, like Gymnasium's environment checker."""

from __future__ import annotations

from collections.abc import Callable
from typing import NoReturn

import numpy as np

from behaviours.contract import Command, Observation
from platforms.base import Disturbances, FaultCounting, Platform, WorldState


def _fail(name: str, msg: str) -> NoReturn:
    raise ValueError(f"platform {name!r}: {msg}")


def check_platform(make: Callable[[], Platform], *, steps: int = 20, name: str = "") -> None:
    """Check a platform factory against the whole contract of :mod:`platforms.base`.

    ``make`` builds a fresh platform each call (two are built, to compare runs).

    * the interface: ``check_spec`` and ``from_spec`` on the class; ``reset``,
      ``observe``, ``observe_all``, ``act``, ``step``, ``world_state``,
      ``colour_rgb`` and ``close``; the attributes ``n_robots``, ``colours``,
      ``arena_half_width_m``, ``arena_corner_radius_m`` and ``timings``; and the
      platform is a context manager;
    * observations hold a uint8 image (BGR or labels), a finite pose when the
      platform localises, and the step count, which advances with ``step()``;
      ``observe_all()`` gives the same observations as ``observe(i)``;
    * the world state has the shapes the trial loop reads, puck colours within
      ``colours`` and one pose per robot;
    * bad robot ids and non-Command actions are refused with clear errors;
    * the same seed and commands give identical observations and world states
      (determinism);
    * the capabilities the platform claims: :class:`~platforms.base.FaultCounting`
      counts are non-negative integers that never decrease;
      :class:`~platforms.base.Disturbances` moves pucks, keeps their number and
      colours, and is deterministic for the same generator.

    Raises ``ValueError`` naming the platform and what failed.
    """
    label = name or "platform"

    def run(p: Platform) -> list[tuple]:
        p.reset(7)
        trace: list[tuple] = []
        last_faults: dict[str, int] = {}
        for t in range(steps):
            all_obs = p.observe_all()
            if len(all_obs) != p.n_robots:
                _fail(label, f"observe_all() gave {len(all_obs)} observations for {p.n_robots}")
            for i in range(p.n_robots):
                o = p.observe(i)
                _check_observation(label, o, t)
                if all_obs[i] is not o and not _same_observation(all_obs[i], o):
                    _fail(label, f"observe_all()[{i}] differs from observe({i})")
                trace.append((i, o.pose_m_rad, np.asarray(o.image).tobytes()))
                p.act(
                    i, Command(forward=1.0 if (t + i) % 3 else -0.5, turn_rad=0.3 * ((t % 5) - 2))
                )
            ws = p.world_state()
            _check_world_state(label, p, ws)
            trace.append((ws.puck_xy_m.tobytes(), ws.robot_poses.tobytes()))
            if isinstance(p, FaultCounting):
                last_faults = _check_faults(label, p.fault_counts(), last_faults)
            p.step()
        return trace

    with make() as a:
        _check_interface(label, a)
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
        if isinstance(a, Disturbances):
            first.append(_run_disturbances(label, a))
    with make() as b:
        second = run(b)
        if isinstance(b, Disturbances):
            second.append(_run_disturbances(label, b))
    if first != second:
        _fail(label, "the same seed and commands gave different observations or world states")


def _check_interface(label: str, p: object) -> None:
    if not isinstance(p, Platform):
        missing = [m for m in _MEMBERS if getattr(p, m, None) is None]
        _fail(label, f"does not implement the Platform interface (missing: {', '.join(missing)})")
    for m in ("check_spec", "from_spec"):
        if not callable(getattr(type(p), m, None)):
            _fail(label, f"the platform class needs a {m}() classmethod")
    if p.n_robots < 1:
        _fail(label, "must have at least one robot for the checks")
    if not (p.colours and all(isinstance(c, str) for c in p.colours)):
        _fail(label, f"colours must be a non-empty tuple of names, got {p.colours!r}")
    rgb = p.colour_rgb()
    if len(rgb) != len(p.colours) or not all(
        len(c) == 3 and all(0.0 <= v <= 1.0 for v in c) for c in rgb
    ):
        _fail(label, f"colour_rgb() must give one 0-1 RGB triple per colour, got {rgb!r}")
    if not p.arena_half_width_m > 0 or not 0 <= p.arena_corner_radius_m <= p.arena_half_width_m:
        _fail(
            label,
            f"arena half width {p.arena_half_width_m!r} and corner radius "
            f"{p.arena_corner_radius_m!r} do not make a rounded square",
        )
    if not isinstance(p.timings, dict):
        _fail(label, "timings must be a dict of seconds by part")


_MEMBERS = (
    "n_robots",
    "colours",
    "arena_half_width_m",
    "arena_corner_radius_m",
    "timings",
    "reset",
    "observe",
    "observe_all",
    "act",
    "step",
    "world_state",
    "colour_rgb",
    "close",
)


def _check_observation(label: str, o: object, t: int) -> None:
    if not isinstance(o, Observation):
        _fail(label, f"observe() returned {type(o).__name__}, not an Observation")
    if o.step != t:
        _fail(label, f"observation step is {o.step}, expected {t}")
    if o.image is None or o.image.dtype != np.uint8 or o.image.ndim not in (2, 3):
        _fail(label, "observation image must be a uint8 (H, W) or (H, W, 3) array")
    if o.pose_m_rad is not None and not np.all(np.isfinite(o.pose_m_rad)):
        _fail(label, f"pose must be finite, got {o.pose_m_rad}")


def _same_observation(a: Observation, b: Observation) -> bool:
    return (
        a.step == b.step
        and a.pose_m_rad == b.pose_m_rad
        and np.array_equal(np.asarray(a.image), np.asarray(b.image))
    )


def _check_world_state(label: str, p: Platform, ws: object) -> None:
    if not isinstance(ws, WorldState):
        _fail(label, f"world_state() returned {type(ws).__name__}, not a WorldState")
    n = len(ws.puck_xy_m)
    if ws.puck_xy_m.shape != (n, 2) or ws.puck_colour.shape != (n,):
        _fail(label, "world_state() puck arrays must be (N, 2) positions and (N,) colours")
    if n and not (ws.puck_colour.min() >= 0 and ws.puck_colour.max() < len(p.colours)):
        _fail(label, "world_state() puck colours must index colours")
    if ws.robot_poses.shape != (p.n_robots, 3) or ws.carrying.shape != (p.n_robots,):
        _fail(label, f"world_state() needs one pose and one carrying flag per robot ({p.n_robots})")
    if not np.all(np.isfinite(ws.puck_xy_m)):
        _fail(label, "world_state() puck positions must be finite")


def _check_faults(label: str, counts: object, last: dict[str, int]) -> dict[str, int]:
    if not (
        isinstance(counts, dict)
        and all(isinstance(k, str) and isinstance(v, int) and v >= 0 for k, v in counts.items())
    ):
        _fail(label, f"fault_counts() must be a dict of non-negative ints, got {counts!r}")
    if last and (list(counts) != list(last) or any(counts[k] < last[k] for k in last)):
        _fail(label, f"fault counts must keep their kinds and never decrease: {last} -> {counts}")
    return dict(counts)


def _run_disturbances(label: str, p: Platform) -> tuple:
    if not isinstance(p, Disturbances):
        _fail(label, "does not have the Disturbances capability")
    before = p.world_state()
    p.shift_pucks(0.3, np.random.default_rng(3))
    shifted = p.world_state()
    p.reinsert_pucks(np.random.default_rng(4))
    reinserted = p.world_state()
    for what, ws in (("shift_pucks", shifted), ("reinsert_pucks", reinserted)):
        if len(ws.puck_xy_m) != len(before.puck_xy_m) or not np.array_equal(
            ws.puck_colour, before.puck_colour
        ):
            _fail(label, f"{what}() must keep every puck and its colour")
        if len(before.puck_xy_m) and np.array_equal(ws.puck_xy_m, before.puck_xy_m):
            _fail(label, f"{what}() moved no puck")
    return (shifted.puck_xy_m.tobytes(), reinserted.puck_xy_m.tobytes())
