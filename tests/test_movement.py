"""Movement primitives (behaviours.movement)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from behaviours.contract import Command
from behaviours.movement import (
    BACKUP,
    PUSH,
    TURN_CENTRE_X_M,
    TURN_RADIUS_M,
    approach_command,
    is_reachable,
    spit_out_command,
    turn_command,
    turn_duration_steps,
    wander_angle,
)
from behaviours.vfh import VFHParams


def test_constant_commands():
    assert Command(1.0, 0.0) == PUSH
    assert Command(-1.0, 0.0) == BACKUP


def test_wander_angle_is_normal_with_sigma_half():
    rng = np.random.default_rng(42)
    draws = np.array([wander_angle(rng) for _ in range(20000)])
    assert abs(draws.mean()) < 0.02
    assert draws.std() == pytest.approx(0.5, rel=0.03)
    assert wander_angle(np.random.default_rng(0), sigma_rad=0.0) == 0.0


def test_wander_angle_uses_only_the_given_generator():
    a = [wander_angle(np.random.default_rng(7)) for _ in range(3)]
    assert a[0] == a[1] == a[2]
    # Exactly one variate is consumed per call.
    r1, r2 = np.random.default_rng(9), np.random.default_rng(9)
    wander_angle(r1)
    r2.normal()
    assert r1.normal() == r2.normal()


def test_approach_command():
    assert approach_command((0.2, 0.0)) == Command(1.0, 0.0)
    assert approach_command(np.array([0.0, 0.1])).turn_rad == pytest.approx(math.pi / 2)
    assert approach_command((-0.1, -0.1)).turn_rad == pytest.approx(-3 * math.pi / 4)
    with pytest.raises(ValueError, match="target_xy_m"):
        approach_command((0.1, math.nan))
    with pytest.raises(ValueError, match="target_xy_m"):
        approach_command((0.1, 0.2, 0.3))


def test_turn_command():
    assert turn_command(1) == Command(0.0, math.pi / 2)
    assert turn_command(-1) == Command(0.0, -math.pi / 2)
    with pytest.raises(ValueError, match="side"):
        turn_command(0)


def test_turn_duration_covers_5_to_10_uniformly():
    rng = np.random.default_rng(3)
    draws = np.array([turn_duration_steps(rng) for _ in range(6000)])
    assert draws.min() == 5
    assert draws.max() == 10
    counts = np.bincount(draws)[5:]
    assert len(counts) == 6
    assert counts.min() > 850
    assert turn_duration_steps(rng, min_steps=3, extra_steps=0) == 3
    with pytest.raises(ValueError, match="min_steps"):
        turn_duration_steps(rng, min_steps=-1)


def test_spit_out_command_reverses_with_random_turn():
    cmd = spit_out_command(np.random.default_rng(5))
    assert cmd.forward == -1.0
    assert cmd.turn_rad == wander_angle(np.random.default_rng(5))


def test_reachability_known_points():
    # The circles (radius 12.5 cm) sit at (-6.5, +-12.5) cm: points just ahead are reachable,
    # points beside the robot are not.
    assert is_reachable((0.2, 0.0))
    assert is_reachable((0.05, 0.0))
    assert not is_reachable((-0.065, 0.125))  # a centre
    assert not is_reachable((0.0, 0.15))
    assert not is_reachable((0.0, -0.15))
    # On the circle counts as unreachable, as in the original (distance > radius is reachable).
    assert not is_reachable((TURN_CENTRE_X_M + TURN_RADIUS_M, TURN_RADIUS_M))
    # The original's circles at x = 0 are reproducible.
    assert is_reachable((0.08, 0.12))
    assert not is_reachable((0.08, 0.12), centre_x_m=0.0)


def test_reachability_uses_the_same_circles_as_vfh():
    p = VFHParams()
    assert p.turn_centre_x_m == TURN_CENTRE_X_M
    assert p.turn_centre_y_m == TURN_RADIUS_M


@given(st.floats(-0.5, 0.5), st.floats(-0.5, 0.5))
def test_reachability_matches_direct_circle_test(x, y):
    inside = any(
        math.hypot(x - TURN_CENTRE_X_M, y - s * TURN_RADIUS_M) <= TURN_RADIUS_M for s in (1, -1)
    )
    assert is_reachable((x, y)) == (not inside)
    assert is_reachable((x, -y)) == is_reachable((x, y))  # mirror symmetry


def test_reachability_vectorised():
    pts = np.array([[0.2, 0.0], [0.0, 0.15], [0.05, -0.01]])
    out = is_reachable(pts)
    assert isinstance(out, np.ndarray)
    assert out.dtype == bool
    assert out.tolist() == [is_reachable(tuple(p)) for p in pts]
    assert is_reachable(np.zeros((0, 2))).shape == (0,)
    with pytest.raises(ValueError, match="xy_m"):
        is_reachable(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="turn_radius_m"):
        is_reachable((0.1, 0.1), turn_radius_m=0.0)


def test_doctests():
    import doctest

    import behaviours.movement

    assert doctest.testmod(behaviours.movement).failed == 0
