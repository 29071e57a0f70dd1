"""The pipeline on real SRV-1 calibration-grid images (../shared/srv1_data, read in place)."""

import cv2
import numpy as np
import pytest

import visionmap
from visionmap import calibration as C

pytestmark = pytest.mark.srv1_data
ROBOTS = (113, 114, 115)


def _cal(srv1_data, robot, size, method="model"):
    tag = f"{size[0]}x{size[1]}"
    d = srv1_data / f"robot{robot}"
    uv, xy = C.load_clicks(d / f"phase1_{tag}.csv", image_size=size)
    body = C.load_mask(d / f"gripperBody_{tag}.png", image_size=size)
    hole = C.load_mask(d / f"gripperHole_{tag}.png", image_size=size)
    return C.fit(uv, xy, size, method, gripper_body=body, gripper_hole=hole), uv, xy


@pytest.fixture(scope="module")
def palette():
    return visionmap.load_palette(visionmap.builtin_palette_path("srv1"))


@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize(("size", "rows"), [((320, 240), 4), ((160, 120), 3)])
def test_grid_pucks_found_and_placed(srv1_data, palette, robot, size, rows):
    cal, _, xy = _cal(srv1_data, robot, size)
    img = cv2.imread(str(srv1_data / f"robot{robot}" / f"grid_{size[0]}x{size[1]}.jpg"))
    lm = visionmap.perceive(img, cal, palette)
    found = lm.pucks_xy_m()
    # Rows come far to near; the nearest `rows` rows must all be found within 3 cm.
    want = xy[28 - 7 * rows : 28]
    d = np.linalg.norm(found[None, :, :] - want[:, None, :], axis=2)
    nearest = d.min(axis=1)
    assert np.all(nearest < 0.03), f"misplaced or missing: {np.round(nearest * 100, 2)} cm"
    # Each grid puck is matched by a different detection, and each is its own cluster.
    assert len(set(d.argmin(axis=1))) == len(want)
    sizes = {lm.clusters[k].size for k in range(len(lm.clusters))}
    assert sizes == {1}
    assert lm.carried == "green"
    gp = lm.gripper_puck
    assert gp is not None and gp.colour == "green"
    assert np.hypot(gp.xy_m[0] - 0.0508, gp.xy_m[1]) < 0.03


@pytest.mark.parametrize("robot", ROBOTS)
def test_model_leave_one_out_beats_griddata(srv1_data, robot):
    out = {}
    for size in ((320, 240), (160, 120)):
        tag = f"{size[0]}x{size[1]}"
        uv, xy = C.load_clicks(srv1_data / f"robot{robot}" / f"phase1_{tag}.csv")
        model = C.leave_one_out(uv, xy, size, "model")[:28]
        grid = C.leave_one_out(uv, xy, size, "griddata")[:28]
        out[tag] = (model, grid)
        assert np.isfinite(model).all()
        assert np.nanmedian(grid) > 4 * np.median(model)
    m320, _ = out["320x240"]
    m160, _ = out["160x120"]
    assert np.median(m320) <= 0.004
    assert np.max(m320) <= 0.025
    assert np.median(m160) <= 0.006


@pytest.mark.parametrize(
    ("robot", "tag"),
    [(113, "160x120"), (114, "160x120"), (114, "320x240"), (115, "320x240"), (114, "640x480")],
)
def test_griddata_reproduces_the_original_tables(srv1_data, robot, tag):
    size = C.parse_image_size(tag)
    uv, xy = C.load_clicks(srv1_data / f"robot{robot}" / f"phase1_{tag}.csv")
    pix, g = C.load_phase2(srv1_data / f"robot{robot}" / f"phase2_{tag}.csv")
    cal = C.fit(uv, xy, size, "griddata")
    ours = cal.lut[pix[:, 1], pix[:, 0]]
    ok = np.isfinite(ours[:, 0])
    assert ok.mean() > 0.99  # the original covers the hull minus a few boundary pixels
    assert np.median(np.linalg.norm(ours[ok] - g[ok], axis=1)) <= 0.005


def test_fitted_camera_is_where_the_real_one_is(srv1_data):
    for robot in ROBOTS:
        cal, _, _ = _cal(srv1_data, robot, (320, 240))
        cam = cal.camera
        assert 0.060 < cam.position_m[2] < 0.075  # about 6.6 cm above the click plane
        assert 0 < np.degrees(cam.rotvec[0]) < 10  # pitched a few degrees down
        # The two robot points are not on the floor: the fit leaves them out.
        assert not cal.inliers[28:].any()
        assert cal.inliers[:28].sum() >= 27


@pytest.mark.parametrize("robot", ROBOTS)
def test_no_isolated_real_puck_is_split(srv1_data, palette, robot):
    """The grid images (pucks 10 cm apart) read with the SRV-1 camera's dot area
    (``visionmap.touching``) give the same pucks as without it."""
    from visionmap.perceive import PerceptionParams
    from visionmap.touching import SRV1_DOT_AREA_M2

    size = (160, 120)
    cal, _, _ = _cal(srv1_data, robot, size)
    img = C.read_image(srv1_data / f"robot{robot}" / "grid_160x120.jpg", image_size=size)
    pal = palette.with_colours(2)
    plain = visionmap.perceive(img, cal, pal)
    split = visionmap.perceive(img, cal, pal, params=PerceptionParams(dot_area_m2=SRV1_DOT_AREA_M2))
    assert len(plain.pucks) >= 27
    assert split.pucks == plain.pucks and split.clusters == plain.clusters
