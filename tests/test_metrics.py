"""World-side metrics and overhead pictures."""

import math

import numpy as np
import pytest

from tools.metrics import (
    cache_point_variance,
    global_clusters,
    percentage_completion,
    steps_to_completion,
    time_weighted_completion,
)
from tools.snapshot import draw_frame, draw_snapshot
from visionmap.clusters import LINK_DISTANCE_M


def test_percentage_completion_uses_the_largest_cluster_per_colour():
    # colour 0: a chain of 3 (links < 9.45 cm) and a single; colour 1: two singles
    xy = np.array([[0, 0], [0.09, 0], [0.18, 0], [0.5, 0.5], [-0.5, 0.5], [-0.5, -0.5]], float)
    col = np.array([0, 0, 0, 0, 1, 1])
    pc, largest = percentage_completion(xy, col, n_colours=2)
    assert largest.tolist() == [3, 1]
    assert pc == pytest.approx(100 * 4 / 6)
    assert [c.size for c in global_clusters(xy, col, colours=("a", "b"))] == [3, 1, 1, 1]
    # 9.5 cm apart is just over the link distance: the chain breaks after the first.
    xy2 = xy.copy()
    xy2[1, 0] = 0.095
    assert percentage_completion(xy2, col, n_colours=2)[1].tolist() == [2, 1]


def test_stc_and_twc():
    steps = [0, 100, 200, 300]
    pc = [10.0, 40.0, 60.0, 45.0]
    assert steps_to_completion(steps, pc) == 200
    assert steps_to_completion(steps, [1.0, 2.0, 3.0, 4.0]) == -1
    twc = time_weighted_completion(steps, pc)
    assert twc == pytest.approx((100 * 40 + 200 * 60 + 300 * 45) / 100 / 600)
    assert time_weighted_completion([0, 1], [100.0, 100.0]) == pytest.approx(1.0)


def test_cache_point_variance():
    cp = np.full((4, 2, 2), np.nan)
    cp[:, 0] = [[0, 0], [0, 0], [0, 0], [0, 0]]  # converged
    cp[0, 1], cp[1, 1] = [1, 0], [-1, 0]  # two robots, symmetric
    v = cache_point_variance(cp)
    assert v[0] == 0.0
    assert v[1] == pytest.approx(0.0)  # both 1 m from the centroid
    cp[2, 1] = [0, 0]
    assert cache_point_variance(cp)[1] > 0
    assert np.isnan(cache_point_variance(np.full((3, 1, 2), np.nan))[0])
    with pytest.raises(ValueError, match="robots, colours, 2"):
        cache_point_variance(np.zeros((3, 2)))


def test_snapshot_and_frame(tmp_path):
    kw = dict(
        puck_xy_m=np.array([[0.1, 0.2], [-0.3, 0.4]]),
        puck_colour=np.array([0, 1]),
        colour_rgb=[(1, 0, 0), (0, 1, 0)],
        robot_poses=np.array([[0.0, 0.0, 0.5], [0.5, -0.5, 2.0]]),
        carrying=[True, False],
        cache_points_m=np.array([[[0.2, 0.2], [np.nan, np.nan]], [[0.3, 0.1], [-0.4, 0.4]]]),
        half_width_m=0.935,
        corner_radius_m=0.155,
    )
    p = draw_snapshot(tmp_path / "s.png", title="t", **kw)
    assert p.stat().st_size > 2000
    img = draw_frame(240, text="step 1", **kw)
    assert img.shape == (240, 240, 3)
    # A red puck and a green cache square are drawn.
    assert ((img[..., 2] > 200) & (img[..., 1] < 80)).sum() > 5
    assert ((img[..., 1] > 200) & (img[..., 2] < 80)).sum() > 5


def reference_largest(xy, colour, n_colours, link_m):
    """Slow and plain: grow each cluster by breadth-first search over every pair."""
    n = len(xy)
    seen = [False] * n
    largest = [0] * n_colours
    for start in range(n):
        if seen[start]:
            continue
        seen[start], queue, size = True, [start], 0
        while queue:
            i = queue.pop()
            size += 1
            for j in range(n):
                near = np.hypot(*(xy[i] - xy[j])) < link_m
                if not seen[j] and colour[j] == colour[i] and near:
                    seen[j] = True
                    queue.append(j)
        largest[colour[start]] = max(largest[colour[start]], size)
    return largest


@pytest.mark.parametrize("n", [0, 1, 5, 24, 25, 60])
def test_largest_cluster_sizes_match_the_clusters_and_a_slow_reference(n):
    from visionmap.clusters import find_clusters, largest_cluster_sizes

    rng = np.random.default_rng(n)
    for _ in range(30):
        n_c = int(rng.integers(1, 4))
        # clumps, so that clusters of every size occur, and pucks near the link distance
        centres = rng.uniform(-0.5, 0.5, (3, 2))
        xy = centres[rng.integers(0, 3, n)] + rng.normal(0, 0.06, (n, 2))
        colour = rng.integers(0, n_c, n)
        got = largest_cluster_sizes(xy, colour, n_colours=n_c)
        want = [0] * n_c
        for c in find_clusters(xy, colour, colours=[str(k) for k in range(n_c)]):
            want[c.colour_index] = max(want[c.colour_index], c.size)
        assert got.tolist() == want
        # The reference's hypot can differ from the squared distance in the last bit.
        gaps = np.hypot(*(xy[:, None] - xy[None]).T)
        if n and not np.any(np.abs(gaps - LINK_DISTANCE_M) < 1e-12):
            assert got.tolist() == reference_largest(xy, colour, n_c, LINK_DISTANCE_M)


def _all_pairs_edges(xy, colour, link2):
    """The cluster edges of every pair at once, as ``_edges`` made them for any count:
    same colour and ``einsum`` squared distance below ``link2``, by ``i`` then ``j``."""
    d = xy[:, None, :] - xy[None, :, :]
    adj = (np.einsum("ijk,ijk->ij", d, d) < link2) & (colour[:, None] == colour[None, :])
    ii, jj = np.nonzero(np.triu(adj, 1))
    return list(zip(ii.tolist(), jj.tolist(), strict=True))


@pytest.mark.parametrize("n", [41, 200, 900])
def test_the_edges_of_many_pucks_are_those_of_all_pairs(n):
    """Beyond ``ALL_PAIRS_MAX_PUCKS`` the edges come from the near pairs only: the same
    edges in the same order, also for pucks at the link distance (a few floating-point
    steps either way) and with a NaN position."""
    from visionmap.clusters import ALL_PAIRS_MAX_PUCKS, _edges

    assert n > ALL_PAIRS_MAX_PUCKS
    rng = np.random.default_rng(n)
    for trial in range(20):
        centres = rng.uniform(-2.0, 2.0, (6, 2))
        xy = centres[rng.integers(0, 6, n)] + rng.normal(0, 0.1, (n, 2))
        colour = rng.integers(0, 1 + trial % 3, n)
        for _ in range(10):  # pairs at the link distance
            a, b = rng.choice(n, 2, replace=False)
            angle = rng.choice([0.0, 0.5 * math.pi, 0.25 * math.pi, rng.uniform(0, 7)])
            xy[b] = xy[a] + LINK_DISTANCE_M * np.array([math.cos(angle), math.sin(angle)])
            for _ in range(int(rng.integers(0, 3))):
                xy[b] = np.nextafter(xy[b], xy[b] + rng.choice([-1.0, 1.0], 2))
            colour[b] = colour[a]
        if trial % 5 == 4:
            xy[rng.integers(n), rng.integers(2)] = np.nan
        link2 = LINK_DISTANCE_M * LINK_DISTANCE_M
        with np.errstate(invalid="ignore"):
            want = _all_pairs_edges(xy, colour, link2)
        assert _edges(xy, colour, link2) == want
