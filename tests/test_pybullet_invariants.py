"""Oracle tests of the physics world's fault test against a slow reference.

After every control step the world reads its state back cheaply (pucks from
their bounding boxes) and runs a cheap test of every invariant
(``invariants.any_fault``); only if that finds something do the exact
per-body checks and fixes run (``invariants.correct_faults``).  So the cheap
test must never say "no fault" where the exact checks would find one.  These
tests build scenes with escaped, tilted, lifted, drifted and overlapping
pucks and robots, most of them near a limit, by moving bodies through
pybullet directly (as a wild physics step could), and compare the cheap test
and the exact checks with a slow reference written one body at a time from
the definitions of the faults.
"""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from platforms.pybullet_sim.invariants import (
    ALL_PAIRS_MAX_PUCKS,
    MIN_PUCK_DISTANCE_M,
    _pucks_overlap,
    any_fault,
)
from platforms.pybullet_sim.physics import PhysicsWorld
from platforms.pybullet_sim.robot import GRIPPER_CENTRE_XY_M, ROBOT_COM_XY_M
from visionmap.geometry import PUCK_DIAMETER_M
from visionmap.pairs import near_pairs

# The definitions of the faults (PhysicsWorld.step_control's docstring).
_MAX_TILT_RAD = math.radians(5.0)  # tilted further: a flip
_MAX_LIFT_M = 0.005  # further off the resting height: a flip
_HOLD_M = 0.0005  # further off the resting height: put back (a hold), also a job for the fixes
_MIN_GAP_M = PUCK_DIAMETER_M - 0.002  # puck centres closer: an overlap
_REACH_M = GRIPPER_CENTRE_XY_M[0] - ROBOT_COM_XY_M[0]  # gripper centre ahead of the centre of mass
_ROUNDING = 1e-9
"""Within this (m or rad) of a limit the reference calls a case borderline: the
world's fast and exact code may round either way there."""


def _beyond_wall(x: float, y: float, half: float, corner: float) -> float:
    """Signed distance of a point beyond the rounded square's wall (negative inside)."""
    core = half - corner
    if abs(x) > core and abs(y) > core:  # by a corner: from the corner arc's centre
        return math.hypot(abs(x) - core, abs(y) - core) - corner
    return max(abs(x), abs(y)) - half


def _tilt_and_heading(orientation) -> tuple[float, float]:
    """Angle of the body z axis from the vertical, and the heading of its x axis."""
    m = np.array(p.getMatrixFromQuaternion(orientation)).reshape(3, 3)
    return math.acos(min(max(m[2, 2], -1.0), 1.0)), math.atan2(m[1, 0], m[0, 0])


def _reference(world: PhysicsWorld, rest_z: dict[str, float]) -> tuple[list[str], list[str]]:
    """Every fault (or height to hold) in the world now, one body at a time.

    Returns the certain ones, beyond a limit by more than :data:`_ROUNDING`,
    and the borderline ones, within it.
    """
    cid = world.client_id
    ids = world.body_ids()
    half, corner = world.arena_half_width_m, world.arena_corner_radius_m
    checks: list[tuple[str, float]] = []  # (what, how far past its limit)
    centres = []
    for kind, bodies in (("puck", ids.pucks), ("robot", ids.robots)):
        for k, body in enumerate(bodies):
            (x, y, z), orientation = p.getBasePositionAndOrientation(body, physicsClientId=cid)
            tilt, heading = _tilt_and_heading(orientation)
            if kind == "puck" and tilt > math.pi - 1e-6:
                # Upside down, to within about 1e-7 rad, is the one pose a puck
                # capsule's bounding box cannot tell: the world's read-back relies
                # on no physics step rotating a puck about x or y, as none can.
                checks.append((f"puck {k} upside down", 0.0))
            else:
                checks.append((f"{kind} {k} tilted {tilt:.6f} rad", tilt - _MAX_TILT_RAD))
            checks.append(
                (
                    f"{kind} {k} off its height by {z - rest_z[kind]:.6f} m",
                    abs(z - rest_z[kind]) - _HOLD_M,
                )
            )
            checks.append((f"{kind} {k} at ({x:.5f}, {y:.5f})", _beyond_wall(x, y, half, corner)))
            if kind == "puck":
                centres.append((x, y))
            else:
                gx, gy = x + _REACH_M * math.cos(heading), y + _REACH_M * math.sin(heading)
                checks.append(
                    (
                        f"robot {k} gripper at ({gx:.5f}, {gy:.5f})",
                        _beyond_wall(gx, gy, half, corner),
                    )
                )
    for i in range(len(centres)):
        for j in range(i + 1, len(centres)):
            gap = math.dist(centres[i], centres[j])
            checks.append((f"pucks {i} and {j} {gap:.6f} m apart", _MIN_GAP_M - gap))
    certain = [what for what, past in checks if past > _ROUNDING]
    borderline = [what for what, past in checks if abs(past) <= _ROUNDING]
    return certain, borderline


# --------------------------------------------------------------------------- #
# Scenes
# --------------------------------------------------------------------------- #
def _offset(a: float, b: float, span: float) -> float:
    """An offset from a limit: uniform in +-span, or (when ``b >= 0.5``) within +-span/1e4."""
    return (2.0 * a - 1.0) * span * (1.0 if b < 0.5 else 1e-4)


def _orientation(tilt: float, tilt_axis: float, yaw: float):
    """A yaw, then a tilt about a horizontal axis at angle ``tilt_axis``."""
    tilt_q = p.getQuaternionFromAxisAngle((math.cos(tilt_axis), math.sin(tilt_axis), 0.0), tilt)
    yaw_q = p.getQuaternionFromEuler([0.0, 0.0, yaw])
    return p.multiplyTransforms([0, 0, 0], tilt_q, [0, 0, 0], yaw_q)[1]


def _at_wall(half: float, corner: float, angle: float, depth: float) -> tuple[float, float]:
    """The point ``depth`` beyond the wall (negative: inside) along the ray at ``angle``."""
    d = (math.cos(angle), math.sin(angle))
    lo, hi = 0.0, 2.0 * half  # bisect along the ray for the wall
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _beyond_wall(mid * d[0], mid * d[1], half, corner) <= 0 else (lo, mid)
    # Off the wall along its normal there (radial in a corner, axial on a side).
    x, y = lo * d[0], lo * d[1]
    core = half - corner
    if abs(x) > core and abs(y) > core:
        nx, ny = math.copysign(abs(x) - core, x), math.copysign(abs(y) - core, y)
        n = math.hypot(nx, ny)
        return x + depth * nx / n, y + depth * ny / n
    return (
        (x + math.copysign(depth, x), y) if abs(x) >= abs(y) else (x, y + math.copysign(depth, y))
    )


_KINDS = ["puck_wall", "puck_tilt", "puck_lift", "puck_overlap"]
_KINDS += ["robot_wall", "robot_tilt", "robot_lift"]
_EVENT = st.tuples(
    st.sampled_from(_KINDS), st.floats(0.0, 1.0, exclude_max=True), *[st.floats(0.0, 1.0)] * 6
)
"""One disturbance: its kind, which body (a fraction of the count), six shape numbers."""


def _apply(world: PhysicsWorld, event) -> None:
    kind, which, a, b, c, d, e, f = event
    cid = world.client_id
    ids = world.body_ids()
    half, corner = world.arena_half_width_m, world.arena_corner_radius_m
    bodies = ids.pucks if kind.startswith("puck") else ids.robots
    body = bodies[int(which * len(bodies))]
    (x, y, z), orientation = p.getBasePositionAndOrientation(body, physicsClientId=cid)
    if kind == "puck_wall":  # the centre near the wall, on either side
        x, y = _at_wall(half, corner, 2.0 * math.pi * a, _offset(b, c, 0.05))
    elif kind in ("puck_tilt", "robot_tilt"):  # near the limit, or any tilt at all
        tilt = _MAX_TILT_RAD + _offset(a, b, _MAX_TILT_RAD) if c < 0.7 else math.pi * a
        orientation = _orientation(tilt, 2.0 * math.pi * d, 2.0 * math.pi * e)
    elif kind in ("puck_lift", "robot_lift"):  # near the hold or the flip height, up or down
        limit = _HOLD_M if c < 0.5 else _MAX_LIFT_M
        z += math.copysign(limit + _offset(a, b, limit), d - 0.5)
    elif kind == "puck_overlap":  # near another puck, near the overlap limit
        other = ids.pucks[min(int(d * len(ids.pucks)), len(ids.pucks) - 1)]
        (ox, oy, _), _ = p.getBasePositionAndOrientation(other, physicsClientId=cid)
        gap = max(_MIN_GAP_M + _offset(a, b, 0.03), 0.0)
        x, y = ox + gap * math.cos(2.0 * math.pi * c), oy + gap * math.sin(2.0 * math.pi * c)
    elif kind == "robot_wall":
        # The centre of mass (d < 0.3) or the gripper centre near the wall, at
        # any heading, upright or tilted by less than the limit.
        tilt = _MAX_TILT_RAD * (1.0 - 1e-6) * f if f < 0.9 else 0.0
        orientation = _orientation(tilt, 2.0 * math.pi * c, 2.0 * math.pi * e)
        _, heading = _tilt_and_heading(orientation)
        x, y = _at_wall(half, corner, 2.0 * math.pi * a, _offset(b, c, 0.05))
        if d >= 0.3:
            x, y = x - _REACH_M * math.cos(heading), y - _REACH_M * math.sin(heading)
    p.resetBasePositionAndOrientation(body, [x, y, z], orientation, physicsClientId=cid)


def _scene(n_robots: int, n_pucks: int, seed: int, arena_scale: float = 1.0):
    """A world and the state of its bodies at rest, without faults, to start each scene from."""
    with PhysicsWorld(
        n_robots=n_robots, n_pucks=n_pucks, seed=seed, arena_scale=arena_scale, visuals=False
    ) as world:
        cid = world.client_id
        ids = world.body_ids()
        start = [
            (b, p.getBasePositionAndOrientation(b, physicsClientId=cid))
            for b in (*ids.pucks, *ids.robots)
        ]
        rest_z = {"puck": start[0][1][0][2], "robot": start[-1][1][0][2]}
        assert _reference(world, rest_z) == ([], [])
        yield world, start, rest_z


@pytest.fixture(scope="module")
def scene_world():
    yield from _scene(4, 24, 3)


@pytest.fixture(scope="module")
def crowded_world():
    """64 robots in the standard arena, as the authors ran them."""
    yield from _scene(64, 40, 1)


@pytest.fixture(scope="module")
def many_pucks_world():
    """More pucks than the overlap test compares all against all (ALL_PAIRS_MAX_PUCKS)."""
    yield from _scene(16, 400, 2, arena_scale=3.0)


def _check_scene(scene, events) -> None:
    world, start, rest_z = scene
    cid = world.client_id
    for body, (position, orientation) in start:
        p.resetBasePositionAndOrientation(body, position, orientation, physicsClientId=cid)
        p.resetBaseVelocity(body, [0.0] * 3, [0.0] * 3, physicsClientId=cid)
    for event in events:
        _apply(world, event)
    certain, borderline = _reference(world, rest_z)
    # The cheap read-back and test, as after every control step.
    world._read_state()
    cheap = any_fault(
        world._puck_state,
        world._robot_state,
        pucks_upright=world._pucks_upright,
        arena=world.arena,
    )
    assert cheap or not certain, certain
    # The exact checks behind it find something exactly when the reference does.
    holds = world.height_holds
    found = world.enforce_invariants()
    if found.total == 0 and world.height_holds == holds:
        assert not certain
    else:
        assert certain or borderline, (found, world.height_holds - holds)


@settings(
    max_examples=600, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(events=st.lists(_EVENT, min_size=0, max_size=3))
def test_the_cheap_fault_test_misses_nothing_the_exact_checks_find(scene_world, events):
    _check_scene(scene_world, events)


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(events=st.lists(_EVENT, min_size=0, max_size=3))
def test_the_cheap_fault_test_misses_nothing_in_a_crowded_arena(crowded_world, events):
    """The same with 64 robots: escaped robots are re-placed among the crowd."""
    _check_scene(crowded_world, events)


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(events=st.lists(_EVENT, min_size=0, max_size=3))
def test_the_cheap_fault_test_misses_nothing_among_many_pucks(many_pucks_world, events):
    """The same with 400 pucks, whose overlaps are tested on near pairs only."""
    assert many_pucks_world[0].n_pucks > ALL_PAIRS_MAX_PUCKS
    _check_scene(many_pucks_world, events)


# --------------------------------------------------------------------------- #
# Near pairs against all pairs
# --------------------------------------------------------------------------- #
def _all_pairs_overlap(xy: np.ndarray) -> bool:
    """The overlap test on all pairs, as any_fault made it: the smallest squared distance
    between two different pucks, ``(xi - xj)^2 + (yi - yj)^2``, below the limit (a NaN
    smallest distance is not)."""
    x, y = xy[:, 0], xy[:, 1]
    d2 = (x[:, None] - x[None, :]) ** 2 + (y[:, None] - y[None, :]) ** 2
    d2 += np.diag(np.full(len(xy), np.inf))
    return bool(d2.min() < MIN_PUCK_DISTANCE_M**2)


def _pucks_near_the_limit(rng: np.random.Generator, n: int, spread_m: float) -> np.ndarray:
    """``n`` centres, a few of them paired at the overlap limit (along an axis or a
    diagonal, then a few floating-point steps nearer or further): random within
    ``spread_m`` of the origin, or (``spread_m`` 0) on a jittered lattice 0.2 m apart,
    where only those pairs can overlap."""
    if spread_m > 0:
        xy = rng.uniform(-spread_m, spread_m, (n, 2))
    else:
        side = math.ceil(math.sqrt(n))
        lattice = 0.2 * np.stack(np.divmod(rng.permutation(side * side)[:n], side), axis=1)
        xy = lattice + rng.uniform(-0.001, 0.001, (n, 2))
    for _ in range(int(rng.integers(0, 4))):
        a, b = rng.choice(n, 2, replace=False)
        direction = [(1.0, 0.0), (0.0, -1.0), (math.sqrt(0.5), math.sqrt(0.5))][rng.integers(3)]
        xy[b] = xy[a] + MIN_PUCK_DISTANCE_M * np.array(direction)
        for _ in range(int(rng.integers(0, 3))):
            toward = xy[a] if rng.random() < 0.5 else xy[a] + 2.0 * (xy[b] - xy[a])
            xy[b] = np.nextafter(xy[b], toward)
    return xy


@settings(max_examples=120, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.sampled_from([0, 1, 2, 40, ALL_PAIRS_MAX_PUCKS, ALL_PAIRS_MAX_PUCKS + 1, 400, 900]),
    spread_m=st.sampled_from([0.0, 0.3, 1.0, 3.0]),
    broken=st.booleans(),
)
def test_the_overlap_test_is_that_of_all_pairs(seed, n, spread_m, broken):
    """``_pucks_overlap`` (all pairs for few pucks, near pairs for many) says what all
    pairs say, also with pucks at the limit and with a NaN centre."""
    rng = np.random.default_rng(seed)
    xy = _pucks_near_the_limit(rng, n, spread_m) if n >= 2 else rng.uniform(-1, 1, (n, 2))
    if broken and n:
        xy[rng.integers(n), rng.integers(2)] = np.nan
    want = _all_pairs_overlap(xy) if n >= 2 else False
    assert _pucks_overlap(xy) == want


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.sampled_from([2, 40, ALL_PAIRS_MAX_PUCKS + 1, 400, 900]),
    spread_m=st.sampled_from([0.0, 0.3, 1.0, 3.0]),
)
def test_near_pairs_hold_every_close_pair_in_order(seed, n, spread_m):
    """The overlapping pairs among ``near_pairs`` (as the fixes find them, with
    ``np.hypot``) are those among all pairs, in the same order."""
    xy = _pucks_near_the_limit(np.random.default_rng(seed), n, spread_m)

    def close(i, j):
        d = np.hypot(xy[i, 0] - xy[j, 0], xy[i, 1] - xy[j, 1])
        keep = d < MIN_PUCK_DISTANCE_M
        return i[keep].tolist(), j[keep].tolist(), d[keep].tolist()

    i, j = near_pairs(xy, MIN_PUCK_DISTANCE_M, all_pairs_up_to=ALL_PAIRS_MAX_PUCKS)
    assert np.all(i < j)
    assert close(i, j) == close(*np.triu_indices(n, k=1))


def test_a_robot_tilted_below_the_limit_with_its_gripper_just_beyond_the_wall_is_found():
    """The cheap test's gripper centre comes from the heading of the full orientation,
    not of its yaw part alone (which puts it up to 0.4 mm off for a 5 degree tilt)."""
    with PhysicsWorld(n_robots=1, n_pucks=0, seed=0, visuals=False) as world:
        body = world.body_ids().robots[0]
        cid = world.client_id
        (_, _, z), _ = p.getBasePositionAndOrientation(body, physicsClientId=cid)
        half, corner = world.arena_half_width_m, world.arena_corner_radius_m
        missed = 0
        for k in range(200):
            orientation = _orientation(0.99 * _MAX_TILT_RAD, 0.1 * k, 0.37 * k)
            _, heading = _tilt_and_heading(orientation)
            gx, gy = _at_wall(half, corner, 0.031 * k, 5e-5)  # 0.05 mm beyond the wall
            x, y = gx - _REACH_M * math.cos(heading), gy - _REACH_M * math.sin(heading)
            p.resetBasePositionAndOrientation(body, [x, y, z], orientation, physicsClientId=cid)
            found = world.enforce_invariants()
            missed += found.escapes == 0
        assert missed == 0
        assert world.faults.escapes == 200
