"""Calibration fitting, mapping, persistence and leave-one-out, on synthetic data."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from visionmap import calibration as C
from visionmap import synthetic as S

SIZE = (160, 120)


@pytest.fixture(scope="module")
def truth():
    return S.reference_camera(SIZE)


@pytest.fixture(scope="module")
def exact_clicks(truth):
    return S.grid_clicks(truth, quantize=False)


@pytest.fixture(scope="module")
def model_cal(exact_clicks):
    uv, xy = exact_clicks
    return C.fit(uv, xy, SIZE, "model")


@pytest.fixture(scope="module")
def grid_cal(exact_clicks):
    uv, xy = exact_clicks
    return C.fit(uv, xy, SIZE, "griddata")


def test_model_recovers_the_true_camera(model_cal, truth):
    cam = model_cal.camera
    assert cam.f_px == pytest.approx(truth.f_px, rel=1e-4)
    assert np.allclose(cam.position_m, truth.position_m, atol=1e-4)
    assert np.allclose(cam.rotvec, truth.rotvec, atol=1e-4)
    assert model_cal.inliers.all()


def test_model_lut_matches_true_floor_points(model_cal, truth):
    u, v = np.meshgrid(np.arange(160.0), np.arange(120.0))
    g = truth.floor_points(np.c_[u.ravel(), v.ravel()], max_range_m=C.DEFAULT_MAX_RANGE_M)
    lut = model_cal.lut.reshape(-1, 2)
    both = np.isfinite(g[:, 0]) & np.isfinite(lut[:, 0])
    assert both.sum() > 5000
    assert np.abs(lut[both] - g[both]).max() < 2e-3
    # Validity agrees except right at the range limit.
    assert (np.isfinite(g[:, 0]) != np.isfinite(lut[:, 0])).sum() < 30


def test_valid_region_of_the_model_extends_beyond_the_clicks(model_cal, grid_cal):
    assert model_cal.n_valid > 1.3 * grid_cal.n_valid


def test_griddata_valid_region_is_the_convex_hull(grid_cal, exact_clicks):
    from scipy.spatial import Delaunay

    uv, _ = exact_clicks
    tri = Delaunay(uv)
    u, v = np.meshgrid(np.arange(160.0), np.arange(120.0))
    inside = tri.find_simplex(np.c_[u.ravel(), v.ravel()]) >= 0
    assert np.array_equal(inside.reshape(120, 160), grid_cal.valid)


def test_quantised_clicks_still_fit_well(truth):
    uv, xy = S.grid_clicks(truth)  # integer pixels, like real clicks
    cal = C.fit(uv, xy, SIZE)
    assert np.median(cal.residual_px()[cal.inliers]) < 0.5
    err = C.leave_one_out(uv, xy, SIZE)
    assert np.median(err) < 0.01
    gerr = C.leave_one_out(uv, xy, SIZE, "griddata")
    assert np.isnan(gerr).sum() > 0  # the hull's corners cannot be predicted
    assert np.nanmedian(gerr) > 2 * np.median(err)


def test_outliers_are_left_out(truth):
    uv, xy = S.grid_clicks(truth, quantize=False)
    bad = uv.copy()
    bad[3] += (9.0, -7.0)
    cal = C.fit(bad, xy, SIZE)
    assert not cal.inliers[3]
    assert cal.inliers.sum() == len(uv) - 1
    assert np.allclose(cal.camera.position_m, truth.position_m, atol=1e-3)


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(u=st.floats(0, 159), v=st.floats(50, 119))
def test_pixel_ground_pixel_round_trip_model(model_cal, u, v):
    g = model_cal.pixel_to_ground(np.array([[u, v]]))
    if np.isnan(g).any():
        return
    back = model_cal.ground_to_pixel(g)
    assert np.allclose(back, [[u, v]], atol=1e-6)


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(u=st.floats(0, 159), v=st.floats(50, 119))
def test_pixel_ground_pixel_round_trip_griddata(grid_cal, u, v):
    g = grid_cal.pixel_to_ground(np.array([[u, v]]))
    if np.isnan(g).any() or not grid_cal._tri.invertible(np.array([[u, v]]))[0]:
        return  # outside the hull, or in a triangle that is a line on the ground
    back = grid_cal.ground_to_pixel(g)
    assert np.allclose(back, [[u, v]], atol=1e-6)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_griddata_maps_its_nodes_onto_themselves(seed):
    rng = np.random.default_rng(seed)
    uv = rng.uniform([0, 0], [159, 119], size=(12, 2))
    xy = rng.uniform(-0.4, 0.4, size=(12, 2))
    try:
        cal = C.fit(uv, xy, SIZE, "griddata")
    except C.CalibrationInputError:
        return  # degenerate draw
    assert np.allclose(cal.pixel_to_ground(uv), xy, atol=1e-9)


def test_model_maps_its_nodes_within_the_residual(model_cal):
    g = model_cal.pixel_to_ground(model_cal.clicks_uv)
    assert np.nanmax(np.linalg.norm(g - model_cal.clicks_xy_m, axis=1)) < 1e-4


def test_body_mask_hides_pixels(exact_clicks):
    uv, xy = exact_clicks
    body = np.zeros((120, 160), bool)
    body[100:, 60:100] = True
    cal = C.fit(uv, xy, SIZE, gripper_body=body)
    assert np.isnan(cal.lut[body]).all()
    assert np.isnan(cal.pixel_to_ground(np.array([[80.0, 110.0]]))).all()
    g = C.fit(uv, xy, SIZE).pixel_to_ground(np.array([[80.0, 110.0]]))
    assert np.isnan(cal.ground_to_pixel(g)).all()


@pytest.mark.parametrize("method", C.METHODS)
def test_save_and_load_round_trip(tmp_path, exact_clicks, method):
    uv, xy = exact_clicks
    hole = np.zeros((120, 160), bool)
    hole[110:, 70:90] = True
    cal = C.fit(uv, xy, SIZE, method, gripper_hole=hole, source="test")
    p = tmp_path / "cal.npz"
    cal.save(p)
    again = C.load(p)
    assert again.method == method
    assert np.array_equal(again.lut, cal.lut, equal_nan=True)
    assert np.array_equal(again.gripper_hole, hole)
    q = np.array([[80.0, 90.0], [30.0, 70.0]])
    assert np.allclose(again.pixel_to_ground(q), cal.pixel_to_ground(q), equal_nan=True)
    # Never pickled: the file loads with pickles forbidden.
    with np.load(p, allow_pickle=False) as z:
        assert "metadata" in z.files


def test_load_rejects_garbage(tmp_path):
    p = tmp_path / "bad.npz"
    p.write_bytes(b"PK\x03\x04 truncated")
    with pytest.raises(C.CalibrationInputError, match=r"bad\.npz"):
        C.load(p)
    with pytest.raises(C.CalibrationInputError, match="no such file"):
        C.load(tmp_path / "missing.npz")


def test_phase2_export_reads_back(tmp_path, grid_cal):
    p = tmp_path / "phase2.csv"
    n = grid_cal.export_phase2(p)
    assert n == grid_cal.n_valid
    pix, g = C.load_phase2(p)
    assert len(pix) == n
    assert np.allclose(g, grid_cal.lut[pix[:, 1], pix[:, 0]], atol=1e-6)
    assert p.read_text().splitlines()[0] == "xi,yi,Xr,Yr"


def test_clicks_csv_and_yaml_agree(tmp_path, exact_clicks):
    uv, xy = exact_clicks
    csv_path = tmp_path / "c.csv"
    C.save_clicks_csv(csv_path, uv, xy)
    uv2, xy2 = C.load_clicks(csv_path)
    assert np.allclose(uv2, uv, atol=1e-4) and np.allclose(xy2, xy, atol=1e-7)
    lines = ["format: cachecons-clicks/1", "units: {pixels: px, ground: cm}", "points:"]
    lines += [
        f"  - {{uv: [{u!r}, {v!r}], xy: [{x * 100!r}, {y * 100!r}]}}"
        for (u, v), (x, y) in zip(uv.tolist(), xy.tolist(), strict=True)
    ]
    yml = tmp_path / "c.yaml"
    yml.write_text("\n".join(lines) + "\n")
    uv3, xy3 = C.load_clicks(yml)
    assert np.allclose(uv3, uv) and np.allclose(xy3, xy)


def test_fit_argument_errors(exact_clicks):
    uv, xy = exact_clicks
    with pytest.raises(ValueError, match="method"):
        C.fit(uv, xy, SIZE, "cubic")
    with pytest.raises(ValueError, match="image_size"):
        C.fit(uv, xy, (0, 120))
    with pytest.raises(ValueError, match="gripper_body"):
        C.fit(uv, xy, SIZE, gripper_body=np.zeros((10, 10), bool))
    with pytest.raises(ValueError, match="max_range_m"):
        C.fit(uv, xy, SIZE, max_range_m=0)
