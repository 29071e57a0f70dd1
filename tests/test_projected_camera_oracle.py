"""The projected camera's raster redraw and sampling against slow, obvious references.

``ProjectedCamera.draw`` redraws its world raster incrementally (it erases only
what it drew last time, stamps all discs with one precomputed set of offsets and
fills all hulls in one OpenCV call).  The references here draw each state from
scratch, puck by puck and cell by cell, robot by robot, from the rules in
``draw``'s docstring; and look up each pixel's ground point in the raster.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from platforms.pybullet_sim.arena import rounded_square_sdf
from platforms.pybullet_sim.cameras import ProjectedCamera, ViewRegion, floor_raster, restrict
from platforms.pybullet_sim.robot import ROBOT_HULL_XY_M
from platforms.pybullet_sim.sim import default_calibration_path
from visionmap import calibration as C
from visionmap import labels as L
from visionmap.geometry import ARENA_CORNER_RADIUS_M, ARENA_WIDTH_M, PUCK_DOT_RADIUS_M

HALF_M = ARENA_WIDTH_M / 2


@pytest.fixture(scope="module")
def cal() -> C.Calibration:
    return restrict(C.load(default_calibration_path()), ViewRegion())


def _camera(cal: C.Calibration, half_m: float = HALF_M) -> ProjectedCamera:
    return ProjectedCamera(cal, half_width_m=half_m, corner_radius_m=ARENA_CORNER_RADIUS_M)


def cell_centres(cam: ProjectedCamera) -> tuple[np.ndarray, np.ndarray]:
    """``(x, y)`` of every cell centre, ``(n, n)`` each: cell ``(i, j)`` is centred at
    ``x = (j + 0.5) * cell - origin``, ``y = origin - (i + 0.5) * cell``."""
    k = np.arange(cam.raster_n)
    x = (k + 0.5) * cam.cell_m - cam.origin_m
    return np.broadcast_to(x[None, :], (len(k),) * 2), np.broadcast_to(-x[:, None], (len(k),) * 2)


def arena_distance_m(x: np.ndarray, y: np.ndarray, half_m: float, corner_m: float) -> np.ndarray:
    """Signed distance from the arena's boundary (> 0 outside): a square of half width
    ``half_m`` whose corners are rounded to ``corner_m``."""
    inner = half_m - corner_m
    ax, ay = np.abs(x) - inner, np.abs(y) - inner
    outside = np.hypot(np.maximum(ax, 0), np.maximum(ay, 0))
    return outside + np.minimum(np.maximum(ax, ay), 0) - corner_m


def reference_raster(
    cam: ProjectedCamera, puck_xy_m, puck_colour, robot_poses, disc_radius_m: float
) -> np.ndarray:
    """The raster drawn from scratch: the base raster, each puck's disc cell by cell
    (the cells whose offsets from the puck's own cell are within the radius), then
    each robot's hull on its own."""
    n, cell, o = cam.raster_n, cam.cell_m, cam.origin_m
    raster = cam.base.copy()
    k = math.ceil(disc_radius_m / cell) + 1
    for (x, y), c in zip(
        np.asarray(puck_xy_m).tolist(), np.asarray(puck_colour).tolist(), strict=True
    ):
        pi, pj = math.floor((o - y) / cell), math.floor((x + o) / cell)
        for i in range(pi - k, pi + k + 1):
            for j in range(pj - k, pj + k + 1):
                di, dj = i - pi, j - pj
                if 0 <= i < n and 0 <= j < n and (di * di + dj * dj) * cell**2 <= disc_radius_m**2:
                    raster[i, j] = L.PUCK_BASE + c
    for x, y, th in np.asarray(robot_poses, float).reshape(-1, 3).tolist():
        c, s = math.cos(th), math.sin(th)
        vertices = []
        for hx, hy in ROBOT_HULL_XY_M:
            wx, wy = x + c * hx - s * hy, y + s * hx + c * hy
            vertices.append(((wx + o) / cell - 0.5, (o - wy) / cell - 0.5))  # cells
        fixed = np.round(np.array(vertices) * 16).astype(np.int32)  # 4 fractional bits
        cv2.fillPoly(raster, [fixed], L.ROBOT, cv2.LINE_8, 4)
    return raster


def test_the_base_raster_is_the_arena(cal):
    cam = _camera(cal)
    x, y = cell_centres(cam)
    d = arena_distance_m(x, y, HALF_M, ARENA_CORNER_RADIUS_M)
    want = np.where(d > 0, L.OBSTACLE, L.FLOOR)
    differ = cam.base != want
    assert np.all(np.abs(d[differ]) < 1e-12)  # only on the boundary itself
    assert (cam.base == L.OBSTACLE).any() and (cam.base == L.FLOOR).mean() > 0.8


@pytest.mark.parametrize(
    ("half_m", "corner_m", "cell_m"),
    [
        (HALF_M, ARENA_CORNER_RADIUS_M, 0.003),  # the simulator's
        (4 * HALF_M, 4 * ARENA_CORNER_RADIUS_M, 0.003),  # arena scale 4
        (0.3 * HALF_M, 0.3 * ARENA_CORNER_RADIUS_M, 0.0071),
        (1.0, 0.25, 0.05),  # cell centres on the corner arcs' centres' lines
        (1.0, 0.0, 0.01),  # square corners
        (1.0, 1.0, 0.01),  # a disc
    ],
)
def test_the_base_raster_is_every_cells_distance_test(half_m, corner_m, cell_m):
    """``floor_raster`` computes distances only in the corner blocks: the same labels,
    cell for cell, as ``rounded_square_sdf`` of every cell centre."""
    o = half_m + 0.05
    n = math.ceil(2 * o / cell_m)
    c = (np.arange(n) + 0.5) * cell_m - o
    xx, yy = np.meshgrid(c, -c)
    sdf = rounded_square_sdf(
        np.c_[xx.ravel(), yy.ravel()], half_width_m=half_m, corner_radius_m=corner_m
    ).reshape(n, n)
    want = np.where(sdf > 0, L.OBSTACLE, L.FLOOR).astype(np.uint8)
    got = floor_raster(c, half_width_m=half_m, corner_radius_m=corner_m)
    assert got.dtype == np.uint8
    assert np.array_equal(got, want)


def _spread_poses(rng: np.random.Generator, n: int, reach_m: float) -> np.ndarray:
    """Up to ``n`` robot poses whose hulls cannot overlap (centres 0.3 m apart)."""
    poses: list[tuple[float, float, float]] = []
    for _ in range(4000):
        if len(poses) == n:
            break
        x, y = rng.uniform(-reach_m, reach_m, 2)
        if all(math.hypot(x - p[0], y - p[1]) > 0.3 for p in poses):
            poses.append((float(x), float(y), float(rng.uniform(-4, 4))))
    return np.array(poses).reshape(-1, 3)


def _random_state(rng: np.random.Generator, n_colours: int):
    """Pucks anywhere in the raster and a little beyond (over the walls and past the
    raster's edge now and then, discs overlapping sometimes), robots apart."""
    n = int(rng.integers(0, 41))
    reach = rng.choice([HALF_M - 0.03, HALF_M + 0.05, HALF_M + 0.2])
    xy = rng.uniform(-reach, reach, (n, 2))
    if n > 1 and rng.random() < 0.3:
        xy[1] = xy[0] + rng.uniform(-0.03, 0.03, 2)  # overlapping discs
    colour = rng.integers(0, n_colours, n)
    poses = _spread_poses(rng, int(rng.integers(0, 7)), HALF_M + 0.1)
    return xy, colour, poses


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_colours=st.integers(1, 8))
def test_redraws_match_drawing_from_scratch(cal, seed, n_colours):
    """A sequence of draws on one camera: after each, its raster is the reference's."""
    rng = np.random.default_rng(seed)
    cam = _camera(cal)
    for _ in range(6):
        xy, colour, poses = _random_state(rng, n_colours)
        radius = float(rng.choice([PUCK_DOT_RADIUS_M, PUCK_DOT_RADIUS_M, 0.01, 0.0315]))
        as_list = rng.random() < 0.5  # the simulator passes poses as a list of rows
        cam.draw(xy, colour, poses.tolist() if as_list else poses, disc_radius_m=radius)
        assert np.array_equal(cam.raster, reference_raster(cam, xy, colour, poses, radius))


def test_discs_stamp_the_cells_around_their_centres(cal):
    """The disc rule itself, against the geometry: a disc covers every cell whose
    centre lies within the radius less a cell's half-diagonal, and none whose centre
    lies beyond the radius plus one."""
    cam = _camera(cal)
    rng = np.random.default_rng(5)
    xy = rng.uniform(-0.8, 0.8, (30, 2))
    cam.draw(xy, np.zeros(30, int), [], disc_radius_m=PUCK_DOT_RADIUS_M)
    x, y = cell_centres(cam)
    near = np.full(x.shape, np.inf)
    for px, py in xy:
        near = np.minimum(near, np.hypot(x - px, y - py))
    slack = cam.cell_m * math.sqrt(2)
    drawn = cam.raster == L.PUCK_BASE
    assert drawn[near < PUCK_DOT_RADIUS_M - slack].all()
    assert not drawn[near > PUCK_DOT_RADIUS_M + slack].any()


@pytest.mark.xfail(
    strict=True,
    reason="draw fills all hulls in one fillPoly call, whose even-odd rule leaves the "
    "overlap of two hulls unfilled; kept so that trials stay identical",
)
def test_overlapping_hulls_are_both_filled(cal):
    cam = _camera(cal)
    poses = np.array([[0.0, 0.0, 0.0], [0.05, 0.02, 0.3]])  # pressed into each other
    cam.draw(np.zeros((0, 2)), np.zeros(0, int), poses, disc_radius_m=PUCK_DOT_RADIUS_M)
    assert np.array_equal(
        cam.raster, reference_raster(cam, np.zeros((0, 2)), [], poses, PUCK_DOT_RADIUS_M)
    )


def reference_samples(cam: ProjectedCamera, robot_poses) -> tuple[np.ndarray, np.ndarray]:
    """What each sensing pixel of each robot sees: its ground point turned into the
    arena frame, the raster cell that holds it (``OBSTACLE`` beyond the raster), and
    floor where the point lies on the robot's own hull.  Also, per sample, how close
    the point is to a cell edge, in cells (float rounding may go either way there)."""
    g = cam.cal.lut.reshape(-1, 2)[cam.pix].astype(float)
    hull = np.array(ROBOT_HULL_XY_M)
    edges = np.roll(hull, -1, axis=0) - hull
    cross = edges[None, :, 0] * (g[:, None, 1] - hull[None, :, 1]) - edges[None, :, 1] * (
        g[:, None, 0] - hull[None, :, 0]
    )
    own = np.all(cross >= 0, axis=1) | np.all(cross <= 0, axis=1)
    out, margin = [], []
    n, cell, o = cam.raster_n, cam.cell_m, cam.origin_m
    for x, y, th in np.asarray(robot_poses, float).reshape(-1, 3):
        c, s = math.cos(th), math.sin(th)
        wx = x + c * g[:, 0] - s * g[:, 1]
        wy = y + s * g[:, 0] + c * g[:, 1]
        col, row = (wx + o) / cell, (o - wy) / cell
        i, j = np.floor(row).astype(int), np.floor(col).astype(int)
        inside = (i >= 0) & (i < n) & (j >= 0) & (j < n)
        seen = np.full(len(g), L.OBSTACLE, np.uint8)
        seen[inside] = cam.raster[i[inside], j[inside]]
        seen[own] = L.FLOOR
        out.append(seen)
        frac = np.minimum(np.abs(col - np.round(col)), np.abs(row - np.round(row)))
        margin.append(np.where(own, np.inf, frac))
    return np.array(out), np.array(margin)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_samples_read_the_raster_at_each_pixels_ground_point(cal, seed):
    rng = np.random.default_rng(seed)
    cam = _camera(cal)
    xy, colour, poses = _random_state(rng, 2)
    if not len(poses):
        poses = np.array([[0.0, 0.0, 0.0]])
    cam.draw(xy, colour, poses, disc_radius_m=PUCK_DOT_RADIUS_M)
    got = cam.samples(poses)
    want, margin = reference_samples(cam, poses)
    differ = got != want
    # The camera works in float32: it may round the other way within 1e-3 cells of an edge.
    assert np.all(margin[differ] < 1e-3), margin[differ]
    assert differ.mean() < 1e-3
    full = cam.images(got)
    assert np.array_equal(full.reshape(len(poses), -1)[:, cam.pix], got)
    assert (np.delete(full.reshape(len(poses), -1), cam.pix, axis=1) == L.UNSEEN).all()


def test_a_crowd_of_hulls_and_its_samples_match_robot_by_robot(cal):
    """64 robots, as the crowded experiments run: all hulls in one batch of array
    operations give the raster and the samples of drawing and reading robot by robot."""
    rng = np.random.default_rng(64)
    cam = _camera(cal, half_m=4.0)
    poses = _spread_poses(rng, 64, 3.8)
    assert len(poses) == 64
    xy = rng.uniform(-3.9, 3.9, (40, 2))
    colour = rng.integers(0, 2, 40)
    for rows in (poses, poses.tolist()):
        cam.draw(xy, colour, rows, disc_radius_m=PUCK_DOT_RADIUS_M)
        want = reference_raster(cam, xy, colour, poses, PUCK_DOT_RADIUS_M)
        assert np.array_equal(cam.raster, want)
    got = cam.samples(poses)
    ref, margin = reference_samples(cam, poses)
    assert np.all(margin[got != ref] < 1e-3)
