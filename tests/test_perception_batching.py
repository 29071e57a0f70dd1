"""Perception's speed tricks for large batches against slow, obvious references.

Each trick (``visionmap.blobs`` and ``visionmap.perceive`` say why it exists) has a
plain counterpart: the labelling of the whole image, the loop per blob, the
pipeline one image at a time (``test_perception_oracle.reference_perceive``).  The
tests here run the tricks where they switch on (tall, sparse stacks; many blobs;
batches of dozens of robots) and ask for exactly the same result.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from test_perception_oracle import (
    CALIBRATIONS,
    PALETTE,
    assert_same_map,
    random_scene,
    reference_perceive,
)

from visionmap import blobs as B
from visionmap import labels as L
from visionmap.clusters import LINK_DISTANCE_M, clusters_of
from visionmap.perceive import (
    PerceptionParams,
    _puck_samples,
    _robot_and_puck_samples,
    _robot_view,
    _stacked_view,
    _tables,
    perceive_samples_batch,
)


def _sparse_image(rows: np.ndarray, keep_rows: np.ndarray) -> np.ndarray:
    """``rows`` with the rows not in ``keep_rows`` blanked (0)."""
    out = rows.copy()
    out[~keep_rows] = 0
    return out


_SPARSE = st.tuples(
    arrays(
        np.uint8,
        st.tuples(st.integers(1, 60), st.integers(1, 10)),
        elements=st.sampled_from([0, 0, 0, 3, 3, 4, 5]),
    ),
    st.integers(0, 2**32 - 1),
).map(lambda a: _sparse_image(a[0], np.random.default_rng(a[1]).random(a[0].shape[0]) < 0.4))


@settings(max_examples=100, deadline=None)
@given(image=_SPARSE)
def test_compact_rows_keeps_the_components_and_their_order(image):
    """Labelling the compacted rows gives the components of the whole image, each
    with the same pixels (OpenCV's numbers may differ: compared in raster order of
    each component's first pixel)."""
    h, w = image.shape
    pix = np.flatnonzero(image.ravel())
    if len(pix) == 0:
        return
    row, col = np.divmod(pix, w)
    new_row, height = B.compact_rows(row, h)
    assert height <= h and new_row.max() < height
    # Adjacent rows stay adjacent; rows further apart end up exactly 2 apart.
    occupied = np.unique(row)
    new_of = dict(zip(row.tolist(), new_row.tolist(), strict=True))
    for a, b in zip(occupied[:-1].tolist(), occupied[1:].tolist(), strict=True):
        assert new_of[b] - new_of[a] == (1 if b - a == 1 else 2)
    whole = np.zeros((h, w), np.uint8)
    whole.ravel()[pix] = 1
    _, want = cv2.connectedComponents(whole, connectivity=8, ltype=cv2.CV_32S)
    small = np.zeros((height, w), np.uint8)
    small.ravel()[new_row * w + col] = 1
    _, got = cv2.connectedComponents(small, connectivity=8, ltype=cv2.CV_32S)
    assert np.array_equal(
        _in_raster_order(want.ravel()[pix]), _in_raster_order(got.ravel()[new_row * w + col])
    )


def _in_raster_order(numbers: np.ndarray) -> np.ndarray:
    """Component numbers (of pixels in raster order) renumbered 0, 1, ... in the order
    of each component's first pixel."""
    _, first, inverse = np.unique(numbers, return_index=True, return_inverse=True)
    rank = np.empty(len(first), np.intp)
    rank[np.argsort(first)] = np.arange(len(first))
    return rank[inverse]


@settings(max_examples=100, deadline=None)
@given(image=_SPARSE)
def test_label_blobs_on_sparse_images_is_a_plain_labelling_of_each_colour(image):
    """Tall images with empty rows and touching colours: each colour's 8-connected
    components, numbered in raster order of their first pixel."""
    h, w = image.shape
    flat = image.ravel()
    pix = np.flatnonzero(flat >= L.PUCK_BASE)
    if len(pix) == 0:
        return
    row, col = np.divmod(pix, w)
    colour, blob, first = B.label_blobs(row, col, flat[pix], h, w)
    want = []  # (first pixel, label, pixels) per component
    for k in np.unique(flat[pix]).tolist():
        _, comp = cv2.connectedComponents((image == k).astype(np.uint8), connectivity=8)
        for c in range(1, int(comp.max()) + 1):
            members = np.flatnonzero(comp.ravel() == c)
            want.append((int(members[0]), k, members))
    want.sort(key=lambda b: b[0])
    assert colour.tolist() == [b[1] for b in want]
    assert pix[first].tolist() == [b[0] for b in want]
    for i, (_, _, members) in enumerate(want):
        assert np.array_equal(pix[blob == i], members)


def _stack(seed: int, n_robots: int, n_col: int) -> np.ndarray:
    cal = CALIBRATIONS["sim"]
    rng = np.random.default_rng(seed)
    labs = np.stack([random_scene(rng, cal, n_col) for _ in range(n_robots)])
    return labs.reshape(n_robots, -1)[:, np.flatnonzero(cal.valid)]


def _same_floats(a: list[float], b: list[float]) -> bool:
    """Equal lists of floats, NaN equal to NaN, bit for bit otherwise."""
    return len(a) == len(b) and all(
        (math.isnan(x) and math.isnan(y)) or (x == y and math.copysign(1, x) == math.copysign(1, y))
        for x, y in zip(a, b, strict=True)
    )


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_robots=st.integers(1, 24), n_col=st.integers(1, 4))
def test_batched_placement_is_the_loop_per_blob(seed, n_robots, n_col):
    """``_place_blobs_batched`` gives every field of every blob exactly as the plain
    loop ``_place_blobs`` does (robots, crop centroids, hole tests, ground points,
    NaN where the floor is not seen)."""
    cal = CALIBRATIONS["sim"]
    t = _tables(cal, 0.01)
    samples = _stack(seed, n_robots, n_col).reshape(-1)
    sel = np.flatnonzero((samples >= L.PUCK_BASE) & (samples < L.PUCK_BASE + n_col))
    view = _stacked_view(t, n_robots, 1)
    pix, labels = view.to_view[sel], samples[sel]
    if len(pix) == 0:
        return
    w, rpr = t.width, view.rows_per_robot
    row, col = np.divmod(pix, w)
    colour_label, blob, first = B.label_blobs(row, col, labels, n_robots * rpr, w)
    colour = (colour_label - L.PUCK_BASE).tolist()
    area, sum_u, sum_v = B._blob_sums(blob, row, col, len(colour))
    args = (colour, area, sum_u, sum_v, blob)
    want = B._place_blobs(*args, n_robots, rpr, t.hole_rows, t.lut, t.rows.start)
    got = B._place_blobs_batched(*args, row[first], n_robots, rpr, t.hole, t.lut, t.rows.start)
    assert (got.colour, got.area, got.robot, got.in_hole, got.of_robot) == (
        want.colour,
        want.area,
        want.robot,
        want.in_hole,
        want.of_robot,
    )
    assert _same_floats([u for u, _ in got.uv], [u for u, _ in want.uv])
    assert _same_floats([v for _, v in got.uv], [v for _, v in want.uv])
    assert _same_floats(got.xs, want.xs) and _same_floats(got.ys, want.ys)
    assert got.pixel_blob is want.pixel_blob


@settings(max_examples=12, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n_robots=st.integers(20, 48),
    n_col=st.integers(1, 4),
    clearance=st.sampled_from([1.0, 2.0, 3.5]),
)
def test_large_batches_match_the_reference_image_by_image(seed, n_robots, n_col, clearance):
    """Batches of dozens of robots (every batched step switched on) give, robot by
    robot, exactly the reference's local map of that robot's image."""
    cal = CALIBRATIONS["sim"]
    rng = np.random.default_rng(seed)
    labs = np.stack([random_scene(rng, cal, n_col) for _ in range(n_robots)])
    pal = PALETTE.with_colours(n_col)
    params = PerceptionParams(robot_clearance_px=clearance)
    prev = [[None, "red", "green"][int(k)] for k in rng.integers(0, 3, n_robots)]
    samples = labs.reshape(n_robots, -1)[:, np.flatnonzero(cal.valid)]
    got = perceive_samples_batch(samples, cal, pal, params=params, previous_carried=prev)
    assert sum(len(g.pucks) for g in got) > B.FEW_BLOBS
    for g, lab, p in zip(got, labs, prev, strict=True):
        assert_same_map(g, reference_perceive(lab, cal, pal, params=params, previous_carried=p))


def reference_clusters_of(xs, ys, colour_index, gripper, colours, link2):
    """Clusters the plain way: per puck, a search through its colour's pucks nearer
    than ``sqrt(link2)``; members in index order, centroids summed from 0.0 in that
    order; by colour, then lowest member."""
    n = len(xs)

    def linked(i, j):
        dx, dy = xs[i] - xs[j], ys[i] - ys[j]
        return i != j and colour_index[i] == colour_index[j] and dx * dx + dy * dy < link2

    seen, out = set(), []
    for start in range(n):
        if start in seen:
            continue
        members, todo = {start}, [start]
        while todo:
            i = todo.pop()
            for j in range(n):
                if j not in members and linked(i, j):
                    members.add(j)
                    todo.append(j)
        seen |= members
        ms = sorted(members)
        sx = sy = 0.0
        for k in ms:
            sx += xs[k]
            sy += ys[k]
        degrees = tuple(sum(linked(k, j) for j in range(n)) for k in ms)
        c = colour_index[start]
        out.append(
            (colours[c], c, len(ms), (sx / len(ms), sy / len(ms)), tuple(ms), degrees)
            + (any(gripper[k] for k in ms),)
        )
    return sorted(out, key=lambda c: (c[1], c[4][0]))


_COORD = st.sampled_from([0.0, -0.0, 0.05, -0.05, 0.1]) | st.floats(-0.3, 0.3)


@settings(max_examples=300, deadline=None)
@given(pucks=st.lists(st.tuples(_COORD, _COORD, st.integers(0, 2), st.booleans()), max_size=7))
def test_clusters_of_few_pucks_is_the_plain_search(pucks):
    """``clusters_of``, with its short cuts for no puck, one puck and no edges, gives
    exactly the clusters of a plain search (signed zeros too)."""
    xs, ys, ci, grip = ([p[k] for p in pucks] for k in range(4))
    link2 = LINK_DISTANCE_M**2
    got = clusters_of(xs, ys, ci, grip, ("r", "g", "b"), link2)
    want = reference_clusters_of(xs, ys, ci, grip, ("r", "g", "b"), link2)
    as_tuples = [
        (c.colour, c.colour_index, c.size, c.centroid_m, c.members, c.degrees)
        + (c.contains_gripper,)
        for c in got
    ]
    assert repr(as_tuples) == repr(want)
    assert all(type(c.contains_gripper) is bool for c in got)


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n_robots=st.integers(1, 20),
    n_col=st.integers(1, 8),
    robot_share=st.sampled_from([0.0, 0.001, 0.3]),
)
def test_the_many_robots_way_finds_the_same_samples(seed, n_robots, n_col, robot_share):
    """``_puck_samples`` and ``_robot_view`` from the whole ``ROBOT`` mask give the
    puck samples and the marked view that ``_robot_and_puck_samples`` and the robot
    samples one by one give (every label value, including the ones that wrap)."""
    cal = CALIBRATIONS["sim"]
    t = _tables(cal, 0.01)
    rng = np.random.default_rng(seed)
    flat = rng.integers(0, 256, n_robots * len(t.valid_pix)).astype(np.uint8)
    flat[rng.random(len(flat)) < robot_share] = L.ROBOT
    if robot_share == 0.0:
        flat[flat == L.ROBOT] = L.FLOOR
    robot_s, puck_s, puck_labels = _robot_and_puck_samples(flat, n_col)
    got_s, got_labels = _puck_samples(flat, n_col)
    assert np.array_equal(got_s, puck_s) and np.array_equal(got_labels, puck_labels)
    assert np.array_equal(robot_s, np.flatnonzero(flat == L.ROBOT))
    view = _stacked_view(t, n_robots, 2)
    size = n_robots * view.rows_per_robot * t.width
    want = _robot_view(flat, robot_s, view, size)
    got = _robot_view(flat, None, view, size)
    if want is None:
        assert got is None and robot_share == 0.0
    else:
        assert got is not None and np.array_equal(got, want)
        assert want.sum() == len(robot_s)
