"""Synthetic fisheye views with known ground truth, for tests, examples and teaching.

A reference camera modelled on the SRV-1's (equidistant lens with a 187 degree
horizontal field of view, about 6.6 cm above the floor, pitched a few degrees
down, as fits of the real clicked points give), the paper's 4x7 calibration
grid, and a small ray tracer that draws pucks (white cylinders with a coloured
disc on top) on a white floor.
"""

from __future__ import annotations

import math

import numpy as np

from visionmap.camera import FisheyeCamera
from visionmap.geometry import PUCK_DOT_RADIUS_M, PUCK_HEIGHT_M, PUCK_RADIUS_M

GRID_X_M = (0.3556, 0.2540, 0.1524, 0.0508)
"""Rows of the calibration grid, far to near (REFERENCE section 7)."""
GRID_Y_M = (0.3048, 0.2032, 0.1016, 0.0, -0.1016, -0.2032, -0.3048)
"""Columns of the calibration grid, left to right."""
ROBOT_POINTS_M = ((0.0254, 0.03175), (0.0254, -0.03175))
"""The two clicked points on the robot in the original files."""


def reference_camera(
    image_size: tuple[int, int] = (160, 120),
    *,
    hfov_deg: float = 187.0,
    height_m: float = 0.066,
    pitch_deg: float = 4.0,
    x_m: float = 0.0,
) -> FisheyeCamera:
    """An ideal equidistant fisheye like the SRV-1's.

    Parameters
    ----------
    image_size : (int, int)
    hfov_deg : float
        Horizontal field of view across the image width.
    height_m : float
        Optical centre above the floor.
    pitch_deg : float
        Downward tilt of the optical axis.
    x_m : float
        Optical centre ahead of the robot-frame origin.
    """
    w, h = image_size
    f = (w / 2.0) / math.radians(hfov_deg / 2.0)
    return FisheyeCamera(
        image_size=(w, h),
        f_px=f,
        cx_px=(w - 1) / 2.0,
        cy_px=(h - 1) / 2.0,
        rotvec=(math.radians(pitch_deg), 0.0, 0.0),
        position_m=(x_m, 0.0, height_m),
        theta_max_rad=math.radians(max(hfov_deg / 2.0 + 2.5, 90.0)),
    )


def calibration_grid_m() -> np.ndarray:
    """(28, 2) ground points of the 4x7 calibration grid, far to near, left to right."""
    return np.array([(x, y) for x in GRID_X_M for y in GRID_Y_M], dtype=float)


def grid_clicks(
    camera: FisheyeCamera,
    *,
    plane_z_m: float = 0.0,
    quantize: bool = True,
    robot_points: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """Clicked points a careful user would make on the calibration grid.

    Parameters
    ----------
    camera : FisheyeCamera
    plane_z_m : float
        Height of the clicked points (use the puck height to click puck tops).
    quantize : bool
        Round pixels to integers, as clicks are.
    robot_points : bool
        Append the two robot points where the camera sees them.

    Returns
    -------
    pixels_uv : (N, 2) float64
    ground_xy_m : (N, 2) float64
    """
    xy = calibration_grid_m()
    if robot_points:
        xy = np.vstack([xy, np.array(ROBOT_POINTS_M)])
    uv = camera.project(np.c_[xy, np.full(len(xy), plane_z_m)])
    w, h = camera.image_size
    ok = np.isfinite(uv).all(axis=1)
    ok &= (uv[:, 0] >= 0) & (uv[:, 1] >= 0) & (uv[:, 0] <= w - 1) & (uv[:, 1] <= h - 1)
    uv, xy = uv[ok], xy[ok]
    if quantize:
        uv = np.round(uv)
    return uv, xy


def render_pucks(
    camera: FisheyeCamera,
    pucks_xy_m: np.ndarray,
    disc_bgr: np.ndarray,
    *,
    floor_bgr: tuple[int, int, int] = (225, 230, 232),
    puck_bgr: tuple[int, int, int] = (245, 245, 245),
    side_bgr: tuple[int, int, int] = (200, 200, 205),
    sky_bgr: tuple[int, int, int] = (120, 120, 120),
    puck_height_m: float = PUCK_HEIGHT_M,
    supersample: int = 2,
) -> np.ndarray:
    """Ray-trace pucks on a floor as the camera sees them.

    Parameters
    ----------
    camera : FisheyeCamera
    pucks_xy_m : (N, 2) float
        Puck centres on the floor, robot frame.
    disc_bgr : (N, 3) uint8
        Colour of each puck's top disc.
    supersample : int
        Rays per pixel along each axis (anti-aliasing).

    Returns
    -------
    (H, W, 3) uint8 BGR
    """
    w, h = camera.image_size
    s = int(supersample)
    if s < 1:
        raise ValueError(f"supersample must be >= 1, got {supersample}")
    off = (np.arange(s) + 0.5) / s - 0.5
    u = np.arange(w)[None, :, None, None] + off[None, None, None, :]
    v = np.arange(h)[:, None, None, None] + off[None, None, :, None]
    uu = np.broadcast_to(u, (h, w, s, s)).ravel()
    vv = np.broadcast_to(v, (h, w, s, s)).ravel()
    d = camera.rays(np.stack([uu, vv], axis=1))
    c = np.asarray(camera.position_m)
    n = len(d)
    img = np.tile(np.asarray(sky_bgr, float), (n, 1))
    t_best = np.full(n, np.inf)
    ok = np.isfinite(d).all(axis=1)
    down = ok & (d[:, 2] < 0)
    t_floor = np.where(down, -c[2] / np.where(down, d[:, 2], -1.0), np.inf)
    img[down] = floor_bgr
    t_best[down] = t_floor[down]
    pucks = np.asarray(pucks_xy_m, float).reshape(-1, 2)
    discs = np.asarray(disc_bgr, float).reshape(-1, 3)
    for (px, py), col in zip(pucks, discs, strict=True):
        # Top face at z = puck height.
        with np.errstate(divide="ignore", invalid="ignore"):
            t_top = (puck_height_m - c[2]) / d[:, 2]
        hx = c[0] + t_top * d[:, 0] - px
        hy = c[1] + t_top * d[:, 1] - py
        r2 = hx * hx + hy * hy
        top = ok & (t_top > 0) & (r2 <= PUCK_RADIUS_M**2) & (t_top < t_best)
        img[top] = np.where((r2[top] <= PUCK_DOT_RADIUS_M**2)[:, None], col, puck_bgr)
        t_best[top] = t_top[top]
        # Side wall of the cylinder.
        ox, oy = c[0] - px, c[1] - py
        a = d[:, 0] ** 2 + d[:, 1] ** 2
        b = 2 * (ox * d[:, 0] + oy * d[:, 1])
        cc = ox * ox + oy * oy - PUCK_RADIUS_M**2
        disc = b * b - 4 * a * cc
        with np.errstate(invalid="ignore", divide="ignore"):
            t_side = (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a)
        z = c[2] + t_side * d[:, 2]
        side = ok & (disc > 0) & (t_side > 0) & (z >= 0) & (z <= puck_height_m) & (t_side < t_best)
        img[side] = side_bgr
        t_best[side] = t_side[side]
    img = img.reshape(h, w, s * s, 3).mean(axis=2)
    return np.clip(np.round(img), 0, 255).astype(np.uint8)
