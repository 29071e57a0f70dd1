"""Drawings of a calibration on its image: clicked points, reprojected grid, valid region."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from visionmap.calibration import Calibration, write_file_atomic

GRID_STEP_M = 0.1016


def draw_calibration_overlay(
    image_bgr: np.ndarray, cal: Calibration, out: str | Path, *, scale: int | None = None
) -> np.ndarray:
    """Draw the calibration on its image and write it as PNG.

    * the valid region (pixels that see the floor) tinted and outlined in cyan,
      the gripper body in dark red and the hole in magenta;
    * floor grid lines every 10.16 cm, reprojected through the calibration, in yellow;
    * clicked points as green crosses (red for points the fit left out), and
      the reprojection of their ground points as small blue circles.

    Returns the drawn image.
    """
    w, h = cal.image_size
    s = scale or max(1, round(640 / w))
    img = cv2.resize(image_bgr, (w * s, h * s), interpolation=cv2.INTER_NEAREST)
    valid = cv2.resize(cal.valid.astype(np.uint8), (w * s, h * s), interpolation=cv2.INTER_NEAREST)
    tint = img.copy()
    tint[valid > 0] = (0.75 * tint[valid > 0] + 0.25 * np.array([255, 255, 0])).astype(np.uint8)
    for mask, colour in ((cal.gripper_body, (0, 0, 140)), (cal.gripper_hole, (200, 0, 200))):
        m = cv2.resize(mask.astype(np.uint8), (w * s, h * s), interpolation=cv2.INTER_NEAREST)
        tint[m > 0] = (0.5 * tint[m > 0] + 0.5 * np.array(colour)).astype(np.uint8)
    img = cv2.addWeighted(img, 0.3, tint, 0.7, 0)
    contours, _ = cv2.findContours(valid, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    cv2.drawContours(img, contours, -1, (255, 255, 0), 1)

    xy = cal.clicks_xy_m
    lo = np.floor(xy.min(axis=0) / GRID_STEP_M) * GRID_STEP_M - GRID_STEP_M
    hi = np.ceil(xy.max(axis=0) / GRID_STEP_M) * GRID_STEP_M + GRID_STEP_M
    t = np.linspace(0, 1, 200)
    for x in np.arange(lo[0], hi[0] + 1e-9, GRID_STEP_M / 2):
        _polyline(img, cal, np.c_[np.full_like(t, x), lo[1] + t * (hi[1] - lo[1])], s)
    for y in np.arange(lo[1], hi[1] + 1e-9, GRID_STEP_M / 2):
        _polyline(img, cal, np.c_[lo[0] + t * (hi[0] - lo[0]), np.full_like(t, y)], s)

    if cal.method == "model" and cal.camera is not None:
        proj = cal.camera.project(np.c_[xy, np.zeros(len(xy))])
    else:
        proj = cal.ground_to_pixel(xy)
    for (u, v), (pu, pv), ok in zip(cal.clicks_uv, proj, cal.inliers, strict=True):
        c = (round((u + 0.5) * s), round((v + 0.5) * s))
        cv2.drawMarker(img, c, (0, 220, 0) if ok else (0, 0, 255), cv2.MARKER_CROSS, 3 * s, 1)
        if np.isfinite(pu):
            cv2.circle(img, (round((pu + 0.5) * s), round((pv + 0.5) * s)), s, (255, 80, 0), 1)
    ok, png = cv2.imencode(".png", img)
    if not ok:
        raise ValueError(f"{out}: could not encode the overlay image")
    write_file_atomic(Path(out), png.tobytes())
    return img


def _polyline(img: np.ndarray, cal: Calibration, xy: np.ndarray, s: int) -> None:
    if cal.method == "model" and cal.camera is not None:
        uv = cal.camera.project(np.c_[xy, np.zeros(len(xy))])
        far = np.hypot(xy[:, 0], xy[:, 1]) > cal.max_range_m
        uv[far] = np.nan
    else:
        uv = cal.ground_to_pixel(xy)
    ok = np.isfinite(uv).all(axis=1)
    # Draw each run of visible points as its own polyline.
    idx = np.flatnonzero(ok)
    if len(idx) < 2:
        return
    breaks = np.flatnonzero(np.diff(idx) > 1) + 1
    for run in np.split(idx, breaks):
        if len(run) > 1:
            pts = np.round((uv[run] + 0.5) * s).astype(np.int32)
            cv2.polylines(img, [pts], False, (0, 230, 255), 1, cv2.LINE_AA)
