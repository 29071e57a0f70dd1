"""Touching pucks: blobs that hold several dots are split by their floor area
(``visionmap.touching``, ``PerceptionParams.dot_area_m2``)."""

import itertools

import numpy as np
import pytest

from visionmap import calibration as C
from visionmap import labels as L
from visionmap import synthetic as S
from visionmap import touching as T
from visionmap.perceive import PerceptionParams, perceive_labels

SIZE = (160, 120)
DOT_M = 0.021


@pytest.fixture(scope="module")
def cal():
    cam = S.reference_camera(SIZE)
    uv, xy = S.grid_clicks(cam, quantize=False)
    u, v = np.meshgrid(np.arange(160.0), np.arange(120.0))
    g = cam.floor_points(np.c_[u.ravel(), v.ravel()]).reshape(120, 160, 2)
    with np.errstate(invalid="ignore"):
        hole = np.hypot(g[..., 0] - 0.0612, g[..., 1]) < 0.025
    return C.fit(uv, xy, SIZE, gripper_hole=hole, max_range_m=0.6)


def touching_scene(cal, centres, bridge_m=0.0):
    """A label image of red dots at ``centres``, each pair of neighbours joined by a
    band ``bridge_m`` wide (what a camera's colour mixing makes of touching pucks)."""
    g = cal.lut.reshape(-1, 2).astype(float)
    red = np.zeros(len(g), bool)
    with np.errstate(invalid="ignore"):
        for x, y in centres:
            red |= np.hypot(g[:, 0] - x, g[:, 1] - y) < DOT_M
        for (x0, y0), (x1, y1) in itertools.pairwise(centres):
            d = np.array([x1 - x0, y1 - y0])
            t = ((g[:, 0] - x0) * d[0] + (g[:, 1] - y0) * d[1]) / (d @ d)
            across = np.abs((g[:, 0] - x0) * d[1] - (g[:, 1] - y0) * d[0]) / np.hypot(*d)
            red |= (t >= 0) & (t <= 1) & (across < bridge_m / 2)
    lab = np.full(len(g), L.FLOOR, np.uint8)
    lab[red] = L.puck_label(0)
    return lab.reshape(SIZE[1], SIZE[0])


def same(a, b):
    """Whether two local maps report the same (their grids compared as arrays)."""
    return (
        a.pucks == b.pucks
        and a.clusters == b.clusters
        and a.carried == b.carried
        and np.array_equal(a.grid.labels, b.grid.labels)
    )


def test_ground_area_of_an_affine_table_is_its_determinant():
    u, v = np.meshgrid(np.arange(8.0), np.arange(6.0))
    lut = np.stack([0.01 * u + 0.002 * v, -0.003 * u + 0.02 * v], axis=-1).astype(np.float32)
    lut[0, 0] = np.nan
    area = T.pixel_ground_areas(lut)
    want = abs(0.01 * 0.02 - 0.002 * -0.003)
    assert area[0, 0] == 0
    assert np.allclose(area[1:, 1:], want, rtol=1e-4)
    assert np.allclose(area[0, 1:], want, rtol=1e-4)  # one-sided next to the hole


def test_pucks_in_blob_rounds_half_up_within_bounds():
    assert [T.pucks_in_blob(a, 1.0) for a in (0.1, 1.49, 1.5, 2.6, 100.0)] == [1, 1, 2, 3, 12]


def test_kmeans_groups_two_clouds_numbered_by_first_point():
    rng = np.random.default_rng(3)
    a = rng.normal((0.3, 0.1), 0.005, (40, 2))
    b = rng.normal((0.3, 0.16), 0.005, (30, 2))
    pts = np.r_[b[:5], a, b[5:]]
    g = T.kmeans_groups(pts, 2)
    assert g[0] == 0 and set(g[5:45]) == {1} and set(g[:5]) == set(g[45:]) == {0}
    assert np.array_equal(g, T.kmeans_groups(pts.copy(), 2))


@pytest.mark.parametrize(
    "centres",
    [
        [(0.20, -0.0315), (0.20, 0.0315)],  # side by side
        [(0.18, 0.05), (0.243, 0.05)],  # one behind the other
        [(0.22, -0.063), (0.22, 0.0), (0.22, 0.063)],  # a row of three
    ],
)
def test_a_merged_blob_is_split_into_its_pucks(cal, centres):
    lab = touching_scene(cal, centres, bridge_m=0.012)
    one = perceive_labels(lab, cal)
    assert len(one.pucks) == 1  # joined: the paper's one puck per blob
    dot_area = np.pi * DOT_M**2 * 1.1
    lm = perceive_labels(lab, cal, params=PerceptionParams(dot_area_m2=dot_area))
    got = lm.pucks_xy_m()
    assert len(got) == len(centres)
    for x, y in centres:
        assert np.min(np.hypot(got[:, 0] - x, got[:, 1] - y)) < 0.012
    assert [c.size for c in lm.clusters] == [len(centres)]
    assert sum(p.area_px for p in lm.pucks) == one.pucks[0].area_px


def test_separate_pucks_and_the_default_are_left_alone(cal):
    centres = [(0.20, -0.05), (0.26, 0.08)]
    lab = touching_scene(cal, centres)
    params = PerceptionParams(dot_area_m2=np.pi * DOT_M**2 * 1.1)
    assert same(perceive_labels(lab, cal, params=params), perceive_labels(lab, cal))
    merged = touching_scene(cal, [(0.20, -0.0315), (0.20, 0.0315)], bridge_m=0.012)
    off = PerceptionParams(dot_area_m2=0.0)
    assert same(perceive_labels(merged, cal), perceive_labels(merged, cal, params=off))


def test_dot_area_out_of_range_is_refused():
    with pytest.raises(ValueError, match="dot_area_m2"):
        PerceptionParams(dot_area_m2=-0.001)
    with pytest.raises(ValueError, match="dot_area_m2"):
        PerceptionParams(dot_area_m2=0.5)


def test_the_trial_config_sets_the_dot_area_and_refuses_one_out_of_range(tmp_path):
    from platforms.base import WorldSpec
    from platforms.pybullet_sim.sim import PyBulletSim

    spec = WorldSpec(n_robots=1, n_pucks=4, camera={"dot_area_m2": 0.0027})
    sim = PyBulletSim.from_spec(spec)
    try:
        assert sim.perception.dot_area_m2 == 0.0027
    finally:
        sim.close()
    with pytest.raises(ValueError, match=r"camera\.dot_area_m2"):
        PyBulletSim.check_spec(WorldSpec(camera={"dot_area_m2": 0.02}), {})
