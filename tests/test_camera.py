import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from visionmap.camera import FisheyeCamera, rotvec_to_matrix
from visionmap.synthetic import reference_camera


def test_rotvec_matches_rodrigues_properties():
    r = rotvec_to_matrix(np.array([0.1, -0.2, 0.3]))
    assert np.allclose(r @ r.T, np.eye(3))
    assert np.isclose(np.linalg.det(r), 1.0)
    # Rotating the axis leaves it unchanged.
    a = np.array([0.1, -0.2, 0.3])
    assert np.allclose(r @ a, a)


def test_optical_axis_projects_to_principal_point():
    cam = reference_camera((160, 120), pitch_deg=0.0)
    uv = cam.project(np.array([[1.0, 0.0, cam.position_m[2]]]))
    assert np.allclose(uv, [[cam.cx_px, cam.cy_px]])


def test_field_of_view_beyond_180_degrees():
    cam = reference_camera((160, 120), pitch_deg=0.0, hfov_deg=187.0)
    # A point 93.5 deg to the left of the axis lands on the image's left edge.
    a = math.radians(93.5)
    p = np.array([[math.cos(a), math.sin(a), cam.position_m[2]]])
    u = cam.project(p)[0, 0]
    assert u == pytest.approx(cam.cx_px - 80.0, abs=1e-6)
    # ... and its ray points slightly backwards.
    d = cam.rays(cam.project(p))[0]
    assert d[0] < 0


@settings(max_examples=50, deadline=None)
@given(
    u=st.floats(0, 159),
    v=st.floats(0, 119),
    k1=st.floats(-0.05, 0.05),
    pitch=st.floats(-10, 30),
)
def test_rays_invert_project(u, v, k1, pitch):
    cam = FisheyeCamera(
        image_size=(160, 120),
        f_px=50.0,
        cx_px=79.5,
        cy_px=59.5,
        radial=(k1,),
        tangential=(0.001, -0.002),
        aspect=0.01,
        rotvec=(math.radians(pitch), 0.02, -0.01),
        position_m=(0.01, 0.0, 0.066),
    )
    d = cam.rays(np.array([[u, v]]))
    if not np.isfinite(d).all():
        return
    back = cam.project(cam.position_m + d)
    assert np.allclose(back, [[u, v]], atol=1e-6)


def test_floor_points_respect_range_and_horizon():
    cam = reference_camera((160, 120))
    top = cam.floor_points(np.array([[80.0, 0.0]]))
    assert np.isnan(top).all()  # above the horizon
    near = cam.floor_points(np.array([[80.0, 110.0]]), max_range_m=0.5)
    assert np.isfinite(near).all()
    assert np.isnan(cam.floor_points(np.array([[80.0, 62.0]]), max_range_m=0.3)).all()


def test_scaled_camera_maps_the_same_points():
    cam = reference_camera((160, 120))
    big = cam.scaled((320, 240))
    pts = np.array([[0.3, 0.1, 0.0], [0.1, -0.2, 0.0]])
    a = cam.project(pts)
    b = big.project(pts)
    assert np.allclose((b + 0.5) / 2 - 0.5, a, atol=1e-9)


def test_dict_round_trip():
    cam = reference_camera((320, 240))
    again = FisheyeCamera.from_dict(cam.to_dict())
    pts = np.array([[0.3, 0.1, 0.0]])
    assert np.allclose(again.project(pts), cam.project(pts))


def test_bad_camera_values():
    with pytest.raises(ValueError, match="image_size"):
        FisheyeCamera(image_size=(0, 120), f_px=50, cx_px=0, cy_px=0)
    with pytest.raises(ValueError, match="f_px"):
        FisheyeCamera(image_size=(160, 120), f_px=-1, cx_px=0, cy_px=0)
