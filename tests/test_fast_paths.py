"""The behaviours' scalar fast paths against the slow general code they stand in for.

Each fast path (plain floats instead of 0-d or one-point arrays, one loop instead
of ``max`` with a key) must give the same value bit for bit as the general code,
which is what the behaviours ran before: a trial's trace hash depends on it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from behaviours.cachecons import largest_overall
from behaviours.contract import Command
from behaviours.deneubourg import (
    absolute_cache_probability,
    deposit_probability,
    pick_up_probability,
)
from behaviours.movement import TURN_CENTRE_X_M, TURN_RADIUS_M, approach_command, is_reachable
from visionmap.types import Cluster

sizes = st.one_of(st.integers(0, 10_000), st.floats(0.0, 1e4))
ks = st.one_of(st.floats(0.01, 1e3), st.floats(-1e3, -0.01))


def _bits(x: float) -> bytes:
    return np.float64(x).tobytes()


# ---------------------------------------------------------------- deneubourg


@given(sizes, ks)
def test_plain_probabilities_match_the_0d_array_path(size, k):
    """A plain int or float takes the fast path; np.float64 of it takes the array path
    (``np.asarray`` of a 0-d value), which is what plain numbers took before."""
    slow = np.float64(size)
    assert _bits(pick_up_probability(size, k1=k)) == _bits(pick_up_probability(slow, k1=k))
    assert _bits(deposit_probability(size, k2=k)) == _bits(deposit_probability(slow, k2=k))
    assert _bits(absolute_cache_probability(size, k=k)) == _bits(
        absolute_cache_probability(slow, k=k)
    )
    assert type(pick_up_probability(size, k1=k)) is float


def test_plain_probabilities_cover_every_cluster_size():
    """Every size a cluster can have, with the paper's constants, bit for bit."""
    for s in range(0, 2000):
        assert _bits(pick_up_probability(s)) == _bits(pick_up_probability(np.float64(s)))
        assert _bits(deposit_probability(s)) == _bits(deposit_probability(np.float64(s)))


@pytest.mark.parametrize("bad", [-1, -0.5, math.inf, math.nan])
def test_plain_probabilities_reject_what_the_array_path_rejects(bad):
    for f in (pick_up_probability, deposit_probability, absolute_cache_probability):
        with pytest.raises(ValueError, match="size must be finite and >= 0"):
            f(bad)
        with pytest.raises(ValueError, match="size must be finite and >= 0"):
            f(np.float64(bad))
    with pytest.raises(ValueError, match="k1"):
        pick_up_probability(1, k1=0)


# ---------------------------------------------------------------- movement


def _points(rng: np.random.Generator) -> np.ndarray:
    """Random points, and points on and next to both turning circles."""
    th = rng.uniform(0.0, 2.0 * math.pi, 20_000)
    on = np.stack([TURN_RADIUS_M * np.cos(th), TURN_RADIUS_M * np.sin(th)], axis=1)
    left = on + [TURN_CENTRE_X_M, TURN_RADIUS_M]
    right = on + [TURN_CENTRE_X_M, -TURN_RADIUS_M]
    near = np.concatenate([left, right]) * (1.0 + rng.normal(0.0, 1e-15, (40_000, 1)))
    return np.concatenate([rng.uniform(-0.5, 0.7, (20_000, 2)), left, right, near])


def test_reachable_point_matches_the_array_code():
    pts = _points(np.random.default_rng(0))
    batch = is_reachable(pts)
    fast = [is_reachable((x, y)) for x, y in pts.tolist()]
    assert fast == batch.tolist()
    for x, y in pts[::50].tolist():  # the single-point array path itself
        assert is_reachable((x, y)) is is_reachable(np.array([x, y]))
    assert is_reachable((0.05, 0.12), centre_x_m=0.0) is False
    assert is_reachable((math.nan, 0.0)) is bool(is_reachable(np.array([math.nan, 0.0])))


def test_approach_command_fast_path_matches_the_array_code():
    rng = np.random.default_rng(1)
    for x, y in rng.normal(0.0, 0.3, (5000, 2)).tolist() + [(0.0, 0.0), (-0.0, -0.0)]:
        assert approach_command((x, y)) == approach_command(np.array([x, y]))
    assert approach_command((1, 1)) == Command(1.0, math.pi / 4)  # ints: the general path
    for bad in [(math.nan, 0.0), (0.0, math.inf)]:
        with pytest.raises(ValueError, match="target_xy_m"):
            approach_command(bad)


# ---------------------------------------------------------------- cachecons


def _cluster(size: int, y: float, tag: int) -> Cluster:
    return Cluster("red", 0, size, (0.1 * tag, y), members=(tag,))


@given(
    st.lists(
        st.tuples(st.integers(1, 4), st.sampled_from([-0.1, -0.05, 0.0, -0.0, 0.05])),
        min_size=1,
        max_size=12,
    )
)
def test_largest_overall_is_max_with_the_key(specs):
    clusters = [_cluster(s, y, i) for i, (s, y) in enumerate(specs)]
    expected = max(clusters, key=lambda c: (c.size, -abs(c.centroid_m[1])))
    assert largest_overall(clusters) is expected
    assert largest_overall(tuple(clusters)) is expected


# ---------------------------------------------------------------- dispatch and label sets


def test_puck_obstacles_are_the_label_sets_they_stand_for():
    from behaviours.common import _puck_obstacles
    from behaviours.vfh import obstacle_label_set

    assert _puck_obstacles(None) == obstacle_label_set(pucks=True)
    for k in range(8):
        assert _puck_obstacles(k) == obstacle_label_set(pucks=True, exclude_colour_index=k)
    for bad in (-1, 8):
        with pytest.raises(ValueError, match="exclude_colour_index"):
            _puck_obstacles(bad)


@pytest.mark.parametrize("name", ["cachecons", "probseek", "bhd"])
def test_dispatch_by_identity_is_the_handler_table(name):
    from behaviours import BehaviourContext, get_behaviour
    from behaviours.base import handlers_by_identity

    b = get_behaviour(name)(context=BehaviourContext(colours=("red", "green")))
    table = b.handlers()
    by_id = handlers_by_identity(table)
    assert len(by_id) == len(table) == len(b.State)
    for state in b.State:
        assert by_id[id(state)] == table[state]
