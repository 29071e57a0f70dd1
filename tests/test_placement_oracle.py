"""Puck placement against a slow, obvious reference that tests against every body.

``placement.PuckSpotFinder`` tests a candidate spot only against the pucks and
robots near it (in cells around it).  The reference here tests each candidate
against every puck, one at a time, and against every robot's outline, as
placement did before; both must take the same candidate, and so place every
puck at the same spot and draw the same random numbers.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from platforms.pybullet_sim import placement as pl
from platforms.pybullet_sim.arena import Arena
from platforms.pybullet_sim.robot import (
    GRIPPER_CENTRE,
    GRIPPER_OUTER_RADIUS_M,
    HULL,
    robot_clearance,
    rotate,
)
from visionmap.geometry import PUCK_RADIUS_M

_GAP_M = 2.0 * PUCK_RADIUS_M + pl.PLACEMENT_MARGIN_M  # between puck centres
_CLEAR_M = PUCK_RADIUS_M + pl.PLACEMENT_MARGIN_M  # from the wall and from robots


def _reference_free(arena: Arena, point: np.ndarray, pucks: np.ndarray, poses: np.ndarray) -> bool:
    """Whether a puck centred at ``point (2,)`` is clear of the wall, of every puck and of
    every robot, each tested in turn."""
    if not arena.sdf(point[None])[0] <= -_CLEAR_M:
        return False
    x, y = point.tolist()
    for px, py in pucks.tolist():
        if not (x - px) ** 2 + (y - py) ** 2 >= _GAP_M**2:
            return False
    return bool(robot_clearance(point[None], poses)[0] >= _CLEAR_M)


def _reference_mask(arena: Arena, cand: np.ndarray, pucks: np.ndarray, poses: np.ndarray):
    """:func:`_reference_free` of a batch of candidates ``(B, 2)`` at once, every
    candidate against every puck and robot."""
    ok = arena.sdf(cand) <= -_CLEAR_M
    d2 = (cand[:, None, 0] - pucks[None, :, 0]) ** 2 + (cand[:, None, 1] - pucks[None, :, 1]) ** 2
    ok &= np.all(d2 >= _GAP_M**2, axis=1)
    return ok & (robot_clearance(cand, poses) >= _CLEAR_M)


def _reference_spot(rng, arena, pucks, poses, x_side):
    """``free_puck_spot`` by the reference: batches of 128, the first free candidate."""
    for _ in range(pl.MAX_PLACEMENT_TRIES // 128):
        cand = pl._uniform_points(rng, arena, 128, x_side)
        ok = _reference_mask(arena, cand, pucks, poses)
        if ok.any():
            return cand[int(np.argmax(ok))]
    return None


def _scene(rng: np.random.Generator, arena: Arena, n_robots: int, n_pucks: int):
    """Robots anywhere (overlapping now and then) and pucks anywhere, some of them on the
    finder's cell boundaries."""
    h = arena.half_width_m
    poses = np.column_stack(
        [rng.uniform(-h, h, (n_robots, 2)), rng.uniform(-math.pi, math.pi, n_robots)]
    )
    pucks = rng.uniform(-h, h, (n_pucks, 2))
    cell = _GAP_M + pl._CELL_SLACK_M
    on_edge = rng.random(n_pucks) < 0.2
    pucks[on_edge] = np.round(pucks[on_edge] / cell) * cell
    return poses, pucks


def _candidates_at_the_limits(rng, arena, poses, pucks, n: int) -> np.ndarray:
    """Uniform candidates, and candidates a puck gap from a puck or a clearance from a
    robot's gripper disc or hull edge (then a few floating-point steps either way)."""
    h = arena.half_width_m
    out = [rng.uniform(-h, h, (n, 2))]
    for _ in range(n):
        a = rng.uniform(-math.pi, math.pi)
        u = np.array([math.cos(a), math.sin(a)])
        kind = rng.integers(3)
        if kind == 0 and len(pucks):
            point = pucks[rng.integers(len(pucks))] + _GAP_M * u
        elif kind == 1 and len(poses):
            pose = poses[rng.integers(len(poses))]
            local = GRIPPER_CENTRE + (GRIPPER_OUTER_RADIUS_M + _CLEAR_M) * u
            point = pose[:2] + rotate(local, pose[2])
        elif len(poses):
            pose = poses[rng.integers(len(poses))]
            k = rng.integers(len(HULL))
            a0, a1 = HULL[k], HULL[(k + 1) % len(HULL)]
            edge = a1 - a0
            outward = np.array([edge[1], -edge[0]]) / np.hypot(*edge)  # CCW hull
            local = a0 + rng.random() * edge + _CLEAR_M * outward
            point = pose[:2] + rotate(local, pose[2])
        else:
            continue
        for _ in range(int(rng.integers(0, 3))):
            point = np.nextafter(point, point + rng.choice([-1.0, 1.0], 2))
        out.append(point[None])
    return np.vstack(out)


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n_robots=st.sampled_from([0, 1, 16, 64]),
    n_pucks=st.sampled_from([0, 1, 30, 300]),
    scale=st.sampled_from([1.0, 2.0]),
)
def test_each_candidate_is_free_exactly_when_the_reference_says(seed, n_robots, n_pucks, scale):
    """Candidate by candidate, near pucks and robots at the limits and anywhere."""
    rng = np.random.default_rng(seed)
    arena = Arena.scaled(scale)
    poses, pucks = _scene(rng, arena, n_robots, n_pucks)
    finder = pl.PuckSpotFinder(arena, pucks, poses)
    cand = _candidates_at_the_limits(rng, arena, poses, pucks, 40)
    got = [finder._first_free(cand[c : c + 1]) == 0 for c in range(len(cand))]
    want = [_reference_free(arena, cand[c], pucks, poses) for c in range(len(cand))]
    assert got == want
    # And over the whole batch: the first free candidate.
    first = finder._first_free(cand)
    assert first == (want.index(True) if any(want) else -1)
    assert want == _reference_mask(arena, cand, pucks, poses).tolist()


@pytest.mark.parametrize(
    ("n_robots", "n_pucks", "scale", "modified"),
    [(4, 40, 1.0, False), (16, 160, 2.0, True), (64, 200, 4.0, False)],
)
def test_pucks_are_placed_where_the_reference_places_them(n_robots, n_pucks, scale, modified):
    """``place_pucks`` (one finder, told about each puck it places) against the reference
    placing puck after puck: the same spots, and the same random numbers drawn."""
    arena = Arena.scaled(scale)
    rng = np.random.default_rng(7)
    poses = pl.place_robots(rng, arena, n_robots, arena_scale=scale)
    sides = pl.puck_sides([k % 2 for k in range(n_pucks)], modified_puck_placement=modified)
    state = rng.bit_generator.state
    got = pl.place_pucks(rng, arena, poses, sides, arena_scale=scale)
    got_next = rng.random()
    rng.bit_generator.state = state
    want = np.zeros((n_pucks, 2))
    for k, side in enumerate(sides):
        want[k] = _reference_spot(rng, arena, want[:k], poses, side)
    assert np.array_equal(got, want)
    assert got_next == rng.random()


def test_a_finder_with_a_broken_centre_tests_against_everything():
    """A NaN centre (a broken physics step) fails every candidate, as testing all pucks
    did; an infinite or huge one fails none.  Either way the spots are the reference's,
    also when such a puck is added later."""
    arena = Arena.scaled(1.0)
    rng = np.random.default_rng(3)
    poses, pucks = _scene(rng, arena, 2, 6)
    for broken, value in ((pucks, np.inf), (poses, np.inf), (pucks, np.nan), (pucks, 1e308)):
        saved = broken[1].copy()
        broken[1, 0] = value
        with np.errstate(invalid="ignore", over="ignore"):  # as testing all pucks warned
            got = pl.free_puck_spot(np.random.default_rng(5), arena, pucks, poses)
            want = _reference_spot(np.random.default_rng(5), arena, pucks, poses, 0)
        assert (got is None) == (want is None)
        if got is not None:
            assert np.array_equal(got, want)
        broken[1] = saved


def test_adding_a_broken_centre_later_tests_against_everything():
    arena = Arena.scaled(1.0)
    poses, pucks = _scene(np.random.default_rng(4), arena, 3, 10)
    finder = pl.PuckSpotFinder(arena, pucks[:5], poses)
    for xy in pucks[5:]:
        finder.add(xy)
    finder.add(np.array([np.inf, 0.0]))
    with np.errstate(invalid="ignore"):
        got = finder.find(np.random.default_rng(6))
    added = np.vstack([pucks, [np.inf, 0.0]])
    assert np.array_equal(got, _reference_spot(np.random.default_rng(6), arena, added, poses, 0))
