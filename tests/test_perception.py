"""Perception on synthetic label images and synthetic fisheye views with known truth."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import visionmap
from visionmap import calibration as C
from visionmap import labels as L
from visionmap import synthetic as S
from visionmap.palette import PaletteError, load_palette, palette_from_dict
from visionmap.perceive import PerceptionParams, erode_mask, perceive, perceive_labels, segment

SIZE = (160, 120)


@pytest.fixture(scope="module")
def cal():
    cam = S.reference_camera(SIZE)
    uv, xy = S.grid_clicks(cam, quantize=False)
    hole = np.zeros((120, 160), bool)
    u, v = np.meshgrid(np.arange(160.0), np.arange(120.0))
    g = cam.floor_points(np.c_[u.ravel(), v.ravel()]).reshape(120, 160, 2)
    with np.errstate(invalid="ignore"):
        hole = np.hypot(g[..., 0] - 0.0612, g[..., 1]) < 0.025
    return C.fit(uv, xy, SIZE, gripper_hole=hole, max_range_m=0.6)


def project_scene(cal, pucks, colours, robots=()):
    """A label image like the paper's projected camera: each pixel reads its floor point."""
    g = cal.lut.reshape(-1, 2).astype(float)
    lab = np.full(len(g), L.FLOOR, np.uint8)
    for (x, y), k in zip(pucks, colours, strict=True):
        with np.errstate(invalid="ignore"):
            lab[np.hypot(g[:, 0] - x, g[:, 1] - y) < 0.021] = L.puck_label(k)
    for x0, x1, y0, y1 in robots:
        with np.errstate(invalid="ignore"):
            lab[(g[:, 0] > x0) & (g[:, 0] < x1) & (g[:, 1] > y0) & (g[:, 1] < y1)] = L.ROBOT
    return lab.reshape(120, 160)


def test_pucks_are_found_where_they_are(cal):
    pucks = [(0.20, 0.10), (0.30, -0.12), (0.15, -0.05), (0.33, 0.20)]
    lm = perceive_labels(project_scene(cal, pucks, [0, 1, 0, 1]), cal)
    assert len(lm.pucks) == 4
    for x, y in pucks:
        d = np.min(np.hypot(lm.pucks_xy_m()[:, 0] - x, lm.pucks_xy_m()[:, 1] - y))
        assert d < 0.01
    assert lm.carried is None
    assert {p.colour for p in lm.pucks} == {"red", "green"}


def test_clusters_link_within_one_and_a_half_diameters(cal):
    pucks = [(0.20, 0.00), (0.20, 0.09), (0.20, 0.18), (0.35, -0.15), (0.35, 0.10)]
    lm = perceive_labels(project_scene(cal, pucks, [0, 0, 0, 0, 1]), cal)
    sizes = sorted((c.colour, c.size) for c in lm.clusters)
    assert sizes == [("green", 1), ("red", 1), ("red", 3)]
    big = visionmap.largest_cluster(lm.clusters)
    assert big.size == 3 and big.centroid_m[1] == pytest.approx(0.09, abs=0.01)
    assert visionmap.smallest_cluster(lm.clusters, "red").size == 1
    assert visionmap.largest_cluster(lm.clusters, "green").colour == "green"
    assert visionmap.largest_cluster((), "green") is None


def test_other_colours_never_join_a_cluster(cal):
    pucks = [(0.20, 0.00), (0.20, 0.07)]
    lm = perceive_labels(project_scene(cal, pucks, [0, 1]), cal)
    assert sorted(c.size for c in lm.clusters) == [1, 1]


def test_carried_puck_and_hysteresis(cal):
    lab = project_scene(cal, [(0.0612, 0.0), (0.25, 0.1)], [1, 0])
    lm = perceive_labels(lab, cal)
    assert lm.carried == "green"
    assert lm.hole_fraction > 0.4
    gp = lm.gripper_puck
    assert gp is not None and gp.colour == "green" and gp.xy_m[0] == pytest.approx(0.0612, abs=0.01)
    assert lm.carried_cluster is not None and lm.carried_cluster.size == 1
    # A puck half out of the pocket: carried only if it was carried before.
    lab2 = project_scene(cal, [(0.0612 + 0.03, 0.0)], [1])
    frac = perceive_labels(lab2, cal).hole_fraction
    assert 0.1 < frac < 0.4
    assert perceive_labels(lab2, cal).carried is None
    assert perceive_labels(lab2, cal, previous_carried="green").carried == "green"
    # A different colour cannot take over while held (the original's bug 4).
    assert perceive_labels(lab2, cal, previous_carried="red").carried is None


def test_pucks_next_to_other_robots_are_removed(cal):
    robot = (0.26, 0.40, -0.06, 0.06)  # a robot body ahead
    pucks = [(0.22, 0.0), (0.20, 0.25)]  # one in its gripper, one far from it
    lm = perceive_labels(project_scene(cal, pucks, [0, 0], robots=[robot]), cal)
    assert lm.removed_near_robot == 1
    assert len(lm.pucks) == 1 and lm.pucks[0].xy_m[1] == pytest.approx(0.25, abs=0.01)
    assert (lm.grid.labels == L.ROBOT).sum() > 20


def test_robot_pixels_on_the_own_body_edge_are_not_another_robot():
    """A robot-coloured pixel next to the robot's own body (gripper_body) is the
    edge of that body, mixed with the floor: it removes no puck."""
    cam = S.reference_camera(SIZE)
    uv, xy = S.grid_clicks(cam, quantize=False)
    plain = C.fit(uv, xy, SIZE, max_range_m=0.6)
    lab = project_scene(plain, [(0.20, 0.10)], [0])
    rows, cols = np.nonzero(lab == L.puck_label(0))
    v0, v1, c1 = rows.min(), rows.max() + 1, cols.max()
    body = np.zeros((120, 160), bool)
    body[v0 - 2 : v1 + 2, c1 + 3 : c1 + 9] = True
    lab[v0:v1, c1 + 2] = L.ROBOT  # 2 px from the blob, and touching the body
    assert perceive_labels(lab, plain).removed_near_robot == 1
    with_body = C.fit(uv, xy, SIZE, gripper_body=body, max_range_m=0.6)
    lm = perceive_labels(lab, with_body)
    assert lm.removed_near_robot == 0 and len(lm.pucks) == 1
    lab[v0:v1, c1 + 2] = L.FLOOR
    lab[v0:v1, c1 + 1] = L.ROBOT  # now a pixel away from the body: another robot
    assert perceive_labels(lab, with_body).removed_near_robot == 1


def test_occupancy_grid_geometry(cal):
    lab = project_scene(cal, [], [], robots=[(0.30, 0.34, 0.10, 0.14)])
    lm = perceive_labels(lab, cal)
    g = lm.grid
    assert g.cell_m == 0.01
    pts = g.points_with([L.ROBOT])
    assert len(pts) >= 4
    assert np.all((pts[:, 0] > 0.29) & (pts[:, 0] < 0.35) & (pts[:, 1] > 0.09) & (pts[:, 1] < 0.15))
    ij = g.index_of(pts[:1])[0]
    assert g.labels[ij[0], ij[1]] == L.ROBOT
    assert (g.labels == L.UNSEEN).any() and (g.labels == L.FLOOR).any()


def test_perceive_on_a_rendered_fisheye_view():
    cam = S.reference_camera(SIZE)
    uv, xy = S.grid_clicks(cam, plane_z_m=S.PUCK_HEIGHT_M, quantize=False)
    cal = C.fit(uv, xy, SIZE)
    pal = load_palette(visionmap.builtin_palette_path("sim"))
    truth = np.array([(0.25, 0.05), (0.18, -0.15), (0.40, 0.20), (0.12, 0.12)])
    cols = np.array([pal.pucks[k].display_bgr for k in (0, 1, 0, 1)], np.uint8)
    img = S.render_pucks(cam, truth, cols)
    lm = perceive(img, cal, pal)
    found = lm.pucks_xy_m()
    assert len(found) == 4
    d = np.linalg.norm(found[:, None] - truth[None], axis=2).min(axis=0)
    near = np.hypot(truth[:, 0], truth[:, 1]) < 0.3
    assert d[near].max() < 0.01
    assert d.max() < 0.03  # 45 cm away a pixel spans several cm of floor


def test_erosion_defaults_keep_far_pucks():
    cam = S.reference_camera(SIZE)
    pal = load_palette(visionmap.builtin_palette_path("sim"))
    img = S.render_pucks(
        cam, np.array([[0.45, 0.0]]), np.array([pal.pucks[0].display_bgr], np.uint8)
    )
    lab = segment(img, pal)
    assert (lab == L.puck_label(0)).sum() >= 2
    # A 3x3 erosion would have wiped it out.
    assert erode_mask(lab == L.puck_label(0), radius_px=1).sum() == 0


@settings(max_examples=60, deadline=None)
@given(mask=arrays(np.uint8, (12, 15), elements=st.sampled_from([0, 255])), r=st.integers(0, 3))
def test_erosion_never_adds_pixels(mask, r):
    out = erode_mask(mask, radius_px=r)
    assert not np.any((out > 0) & (mask == 0))


@settings(max_examples=60, deadline=None)
@given(
    xy=arrays(np.float64, st.tuples(st.integers(1, 25), st.just(2)), elements=st.floats(-0.5, 0.5)),
    seed=st.integers(0, 100),
)
def test_clusters_match_a_brute_force_graph(xy, seed):
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial.distance import cdist

    col = np.random.default_rng(seed).integers(0, 3, len(xy))
    got = visionmap.find_clusters(xy, col, colours=["a", "b", "c"])
    adj = (cdist(xy, xy) < visionmap.LINK_DISTANCE_M) & (col[:, None] == col[None, :])
    n, comp = connected_components(adj, directed=False)
    want = sorted(sorted(np.flatnonzero(comp == c).tolist()) for c in range(n))
    assert sorted(sorted(c.members) for c in got) == want
    for c in got:
        assert c.size == len(c.members)
        assert np.allclose(c.centroid_m, xy[list(c.members)].mean(axis=0))


@settings(max_examples=80, deadline=None)
@given(
    image=arrays(
        np.uint8,
        st.tuples(st.integers(1, 40), st.integers(1, 12)),
        elements=st.sampled_from([0, 0, 0, 0, 3, 3, 4, 5]),
    )
)
def test_blobs_match_a_plain_labelling_of_each_colour(image):
    """The blob finder labels all colours at once and splits mixed components; that must
    give exactly the 8-connected components of each colour, numbered in raster order of
    their first pixel."""
    import cv2

    from visionmap.blobs import _blobs_core

    h, w = image.shape
    flat = image.ravel()
    pix = np.flatnonzero(flat >= L.PUCK_BASE)
    colour, area, cent, got_pix, blob = _blobs_core(pix, flat[pix], h, w)
    want = []  # (first pixel, colour, pixels) per component
    for k in np.unique(flat[pix]).tolist():
        _, comp = cv2.connectedComponents((image == k).astype(np.uint8), connectivity=8)
        for c in range(1, int(comp.max()) + 1):
            members = np.flatnonzero(comp.ravel() == c)
            want.append((int(members[0]), k - L.PUCK_BASE, members))
    want.sort(key=lambda b: b[0])
    assert np.array_equal(got_pix, pix)
    assert colour == [b[1] for b in want]
    for i, (_, _, members) in enumerate(want):
        assert np.array_equal(pix[blob == i], members)
        assert area[i] == len(members)
        assert cent[i] == (np.mean(members % w), np.mean(members // w))


def test_bad_inputs_to_perceive(cal):
    pal = load_palette(visionmap.builtin_palette_path("sim"))
    with pytest.raises(ValueError, match="label_image must be uint8"):
        perceive_labels(np.zeros((120, 160), np.int32), cal)
    with pytest.raises(ValueError, match="label_image is 80x60 but the calibration is for 160x120"):
        perceive_labels(np.zeros((60, 80), np.uint8), cal)
    with pytest.raises(ValueError, match=r"image_bgr must have shape \(H, W, 3\)"):
        perceive(np.zeros((120, 160), np.uint8), cal, pal)
    with pytest.raises(ValueError, match="carry_hold_fraction"):
        PerceptionParams(carry_on_fraction=0.1, carry_hold_fraction=0.3)


def test_palette_errors_name_the_field(tmp_path):
    ok = {
        "obstacle": {"hsv": [[[0, 0, 0], [179, 255, 50]]]},
        "robot": {"hsv": [[[100, 100, 40], [130, 255, 255]]]},
        "pucks": [{"name": "red", "hsv": [[[0, 80, 80], [10, 255, 255]]]}],
    }
    assert palette_from_dict(ok).colours == ("red",)
    bad = dict(ok, pucks=[{"name": "red", "hsv": [[[0, 80, 80], [200, 255, 255]]]}])
    with pytest.raises(PaletteError, match=r"pucks\[0\].hsv\[0\]: channel h must satisfy"):
        palette_from_dict(bad, source="p.yaml")
    with pytest.raises(PaletteError, match="did you mean 'robot'"):
        palette_from_dict(dict(ok, robto={}), source="p.yaml")
    with pytest.raises(PaletteError, match=r"pucks\[0\].erode_px"):
        palette_from_dict(
            dict(ok, pucks=[{"name": "r", "hsv": ok["pucks"][0]["hsv"], "erode_px": -1}])
        )
    p = tmp_path / "p.yaml"
    p.write_text("pucks: [\n")
    with pytest.raises(PaletteError, match=r"p\.yaml: not valid YAML"):
        load_palette(p)


@pytest.mark.parametrize("name", ["srv1", "sim"])
def test_shipped_palettes_load(name):
    pal = load_palette(visionmap.builtin_palette_path(name))
    assert len(pal.pucks) >= 2
    with pytest.raises(ValueError, match="did you mean 'green'"):
        pal.colour_index("gren")


def test_batched_perception_equals_one_by_one(cal):
    import importlib

    P = importlib.import_module("visionmap.perceive")
    rng = np.random.default_rng(4)
    scenes, prev = [], []
    for k in range(6):
        n = int(rng.integers(0, 9))
        pucks = [
            (float(x), float(y))
            for x, y in zip(rng.uniform(0.05, 0.45, n), rng.uniform(-0.3, 0.3, n), strict=True)
        ]
        if k % 2:
            pucks.append((0.0612, 0.0))
        robots = [(0.2, 0.3, -0.1, 0.05)] if k % 3 == 0 else []
        scenes.append(
            project_scene(cal, pucks, rng.integers(0, 3, len(pucks)).tolist(), robots=robots)
        )
        prev.append(["red", None, "green"][k % 3])
    batch = P.perceive_labels_batch(np.stack(scenes), cal, previous_carried=prev)
    for img, p, lm in zip(scenes, prev, batch, strict=True):
        one = perceive_labels(img, cal, previous_carried=p)
        assert [(q.colour, q.area_px, q.in_gripper) for q in one.pucks] == [
            (q.colour, q.area_px, q.in_gripper) for q in lm.pucks
        ]
        assert np.allclose(one.pucks_xy_m(), lm.pucks_xy_m(), atol=1e-9)
        assert [(c.colour, c.members) for c in one.clusters] == [
            (c.colour, c.members) for c in lm.clusters
        ]
        assert one.carried == lm.carried
        assert np.array_equal(one.grid.labels, lm.grid.labels)
    pal = load_palette(visionmap.builtin_palette_path("sim"))
    cam = S.reference_camera(SIZE)
    imgs = np.stack(
        [
            S.render_pucks(
                cam,
                np.array([[0.2, 0.1 * k], [0.3, -0.1]]),
                np.array([pal.pucks[0].display_bgr, pal.pucks[1].display_bgr], np.uint8),
            )
            for k in range(3)
        ]
    )
    for img, lm in zip(imgs, P.perceive_batch(imgs, cal, pal), strict=True):
        assert np.allclose(perceive(img, cal, pal).pucks_xy_m(), lm.pucks_xy_m(), atol=1e-9)


def test_bilinear_lookup_falls_back_to_the_nearest_pixel():
    """Where a neighbour of a sub-pixel point does not see the floor (NaN), the ground
    point is the nearest pixel's (NaN when that does not see the floor either)."""
    import cv2

    from visionmap.blobs import _ground_points

    rng = np.random.default_rng(3)
    lut = rng.uniform(-0.3, 0.3, (12, 16, 2)).astype(np.float32)
    lut[4:6, 5:8] = np.nan
    uv = [(float(u), float(v)) for u, v in rng.uniform(0, 15, (300, 2)) * [1.0, 11 / 15]]
    xs, ys = _ground_points(lut, uv, 0)
    m = np.array(uv, np.float32).reshape(1, -1, 2)
    lin = cv2.remap(lut, m, None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)[0]
    near = cv2.remap(lut, m, None, cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE)[0]
    want = np.where(np.isnan(lin[:, :1]), near, lin)
    assert np.isnan(lin[:, 0]).any() and not np.isnan(want[:, 0]).all()
    assert np.array_equal(np.c_[xs, ys], want.astype(float), equal_nan=True)
    assert _ground_points(lut, [], 0) == ([], [])


def test_results_built_without_init_equal_the_constructors(cal):
    """The hot path builds its results without running their __init__
    (types._instance_without_init): every field is set, and the objects equal what the
    constructors make from the same fields (the result types validate nothing)."""
    import dataclasses

    from visionmap.types import Cluster, LocalMap, OccupancyGrid, Puck

    for cls in (Puck, Cluster, OccupancyGrid, LocalMap):
        assert not hasattr(cls, "__post_init__"), cls
    lab = project_scene(cal, [(0.0612, 0.0), (0.20, 0.0), (0.20, 0.09), (0.3, -0.1)], [0, 0, 0, 1])
    lm = perceive_labels(lab, cal)
    assert len(lm.pucks) == 4 and any(c.size == 2 for c in lm.clusters)
    for obj in (lm, lm.grid, *lm.pucks, *lm.clusters):
        fields = {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)}
        assert vars(obj) == fields  # every field, nothing else
        again = type(obj)(**fields)
        for name, value in fields.items():
            got = getattr(again, name)
            assert got is value or got == value
