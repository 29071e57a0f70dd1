"""Synthetic scenes for the perception benchmarks: label images as a projected camera sees."""

from __future__ import annotations

import numpy as np

from visionmap import calibration as C
from visionmap import labels as L
from visionmap import synthetic as S
from visionmap.geometry import PUCK_DOT_RADIUS_M


def sim_like_calibration(size=(160, 120), max_range_m=0.6) -> C.Calibration:
    cam = S.reference_camera(size)
    uv, xy = S.grid_clicks(cam, quantize=False)
    w, h = size
    u, v = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    g = cam.floor_points(np.c_[u.ravel(), v.ravel()]).reshape(h, w, 2)
    with np.errstate(invalid="ignore"):
        d = np.hypot(g[..., 0] - 0.0612, g[..., 1])
    hole = d < 0.025
    body = (d >= 0.025) & (d < 0.04)
    return C.fit(uv, xy, size, gripper_body=body, gripper_hole=hole, max_range_m=max_range_m)


def _spaced(rng, k, xr, yr, min_d=0.064):
    pts: list[tuple[float, float]] = []
    for _ in range(2000):
        if len(pts) == k:
            break
        p = (rng.uniform(*xr), rng.uniform(*yr))
        if all(np.hypot(p[0] - q[0], p[1] - q[1]) >= min_d for q in pts):
            pts.append(p)
    return np.array(pts).reshape(-1, 2)


def random_scenes(cal: C.Calibration, n_colours: int, n: int, seed: int = 0) -> list[np.ndarray]:
    """Label images with 6-14 pucks in view, a wall and sometimes a robot."""
    rng = np.random.default_rng(seed)
    g = cal.lut.reshape(-1, 2).astype(float)
    ok = np.isfinite(g[:, 0])
    out = []
    for _ in range(n):
        lab = np.full(len(g), L.FLOOR, np.uint8)
        wall_x = rng.uniform(0.3, 0.6)
        with np.errstate(invalid="ignore"):
            lab[ok & (g[:, 0] > wall_x)] = L.OBSTACLE
            k = rng.integers(6, 15)
            xy = _spaced(rng, k, (0.05, wall_x), (-0.3, 0.3))
            col = rng.integers(0, n_colours, k)
            for (x, y), c in zip(xy, col, strict=True):
                lab[ok & (np.hypot(g[:, 0] - x, g[:, 1] - y) < PUCK_DOT_RADIUS_M)] = L.puck_label(
                    int(c)
                )
            if rng.random() < 0.5:
                rx, ry = rng.uniform(0.15, 0.35), rng.uniform(-0.25, 0.25)
                box = ok & (np.abs(g[:, 0] - rx) < 0.06) & (np.abs(g[:, 1] - ry) < 0.05)
                lab[box] = L.ROBOT
        out.append(lab.reshape(cal.lut.shape[:2]))
    return out
