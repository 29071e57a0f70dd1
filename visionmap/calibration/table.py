"""The :class:`Calibration`, a camera's pixel-to-ground table with its gripper masks,
and :func:`fit`, which makes one from clicked points by either method."""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from visionmap.calibration.clicks import validate_clicks
from visionmap.calibration.common import (
    DEFAULT_MAX_RANGE_M,
    FORMAT_VERSION,
    METHODS,
    _atomic_write,
    _atomic_write_text,
    _check_image_size,
)
from visionmap.calibration.griddata import _Triangulation
from visionmap.calibration.model import ModelOptions, fit_camera
from visionmap.camera import FisheyeCamera

log = logging.getLogger(__name__)


def _pixel_grid(image_size: tuple[int, int]) -> np.ndarray:
    w, h = image_size
    u, v = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    return np.stack([u.ravel(), v.ravel()], axis=1)


@dataclass(frozen=True, eq=False)
class Calibration:
    """A camera's pixel-to-ground mapping, with its gripper masks.

    Attributes
    ----------
    image_size : (int, int)
        ``(width, height)``.
    method : str
        ``"model"`` or ``"griddata"``.
    lut : (H, W, 2) float32
        Ground point (metres, robot frame) per pixel; NaN where the pixel does
        not see the floor, including pixels the gripper body hides.
    gripper_body : (H, W) bool
        Pixels hidden by the robot's own gripper.
    gripper_hole : (H, W) bool
        Pixels where a carried puck shows.
    clicks_uv, clicks_xy_m : (N, 2) float64
        The clicked points the calibration was fitted to.
    inliers : (N,) bool
        The points the fit kept (all of them for ``griddata``).
    camera : FisheyeCamera or None
        The fitted camera (``model`` only).
    max_range_m : float
        Valid-region limit of the ``model`` method.
    source : str
        Where the clicked points came from.
    """

    image_size: tuple[int, int]
    method: str
    lut: np.ndarray
    gripper_body: np.ndarray
    gripper_hole: np.ndarray
    clicks_uv: np.ndarray
    clicks_xy_m: np.ndarray
    inliers: np.ndarray
    camera: FisheyeCamera | None = None
    max_range_m: float = DEFAULT_MAX_RANGE_M
    source: str = ""
    _tri: _Triangulation | None = field(default=None, repr=False)

    # ---- derived tables
    @cached_property
    def valid(self) -> np.ndarray:
        """(H, W) bool: pixels that see the floor (not hidden by the gripper body)."""
        return np.isfinite(self.lut[..., 0])

    @cached_property
    def hole(self) -> np.ndarray:
        """(H, W) bool: gripper-hole pixels that see the floor."""
        return self.gripper_hole & self.valid

    @property
    def n_valid(self) -> int:
        return int(self.valid.sum())

    def _visible_pixels(self, uv: np.ndarray) -> np.ndarray:
        w, h = self.image_size
        iu = np.floor(uv[:, 0] + 0.5)
        iv = np.floor(uv[:, 1] + 0.5)
        inside = np.isfinite(uv).all(axis=1) & (iu >= 0) & (iv >= 0) & (iu < w) & (iv < h)
        ok = np.zeros(len(uv), bool)
        ok[inside] = ~self.gripper_body[iv[inside].astype(int), iu[inside].astype(int)]
        return ok

    # ---- the mapping
    def pixel_to_ground(self, uv: np.ndarray) -> np.ndarray:
        """Ground points seen by pixels.

        Parameters
        ----------
        uv : (N, 2) float
            Pixel coordinates ``(column, row)``; sub-pixel values are fine.

        Returns
        -------
        (N, 2) float64
            Metres, robot frame; NaN where the pixel does not see the floor.
        """
        q = np.asarray(uv, float).reshape(-1, 2)
        if self.method == "model":
            assert self.camera is not None
            out = self.camera.floor_points(q, max_range_m=self.max_range_m)
        else:
            assert self._tri is not None
            out = self._tri.forward(q)
        out[~self._visible_pixels(q)] = np.nan
        return out

    def ground_to_pixel(self, xy_m: np.ndarray) -> np.ndarray:
        """Pixels that see ground points.

        Parameters
        ----------
        xy_m : (N, 2) float
            Metres, robot frame.

        Returns
        -------
        (N, 2) float64
            Pixels; NaN where the point is not visible.
        """
        q = np.asarray(xy_m, float).reshape(-1, 2)
        if self.method == "model":
            assert self.camera is not None
            out = self.camera.project(np.c_[q, np.zeros(len(q))])
            far = np.hypot(q[:, 0], q[:, 1]) > self.max_range_m
            out[far] = np.nan
        else:
            assert self._tri is not None
            out = self._tri.inverse(q)
        out[~self._visible_pixels(out)] = np.nan
        return out

    # ---- persistence
    def metadata(self) -> dict:
        return {
            "format": "cachecons-calibration",
            "version": FORMAT_VERSION,
            "image_size": list(self.image_size),
            "method": self.method,
            "max_range_m": self.max_range_m,
            "source": self.source,
            "camera": self.camera.to_dict() if self.camera is not None else None,
        }

    def save(self, path: str | Path) -> None:
        """Write a ``.npz`` file with the tables and JSON metadata (no pickles), atomically."""
        p = Path(path)
        arrays = {
            "lut": self.lut.astype(np.float32),
            "gripper_body": self.gripper_body.astype(bool),
            "gripper_hole": self.gripper_hole.astype(bool),
            "clicks_uv": self.clicks_uv,
            "clicks_xy_m": self.clicks_xy_m,
            "inliers": self.inliers,
            "metadata": np.array(json.dumps(self.metadata(), sort_keys=True)),
        }
        _atomic_write(p, lambda fh: np.savez_compressed(fh, **arrays))  # type: ignore[arg-type]

    def export_phase2(self, path: str | Path) -> int:
        """Write the dense table in the original ``phase2`` CSV form (cm); return the row count.

        One row ``xi,yi,Xr,Yr`` per pixel that sees the floor, row by row; other
        pixels are absent, which old tools read as hidden.
        """
        vv, uu = np.nonzero(self.valid)
        g = (self.lut[vv, uu].astype(float) * 100.0).tolist()
        rows = ["xi,yi,Xr,Yr"]
        rows += [
            f"{u},{v},{x!r},{y!r}" for u, v, (x, y) in zip(uu.tolist(), vv.tolist(), g, strict=True)
        ]
        _atomic_write_text(Path(path), "\n".join(rows) + "\n")
        return len(uu)

    # ---- quality
    def residual_px(self) -> np.ndarray:
        """(N,) reprojection error of the clicked points, pixels.

        Purely geometric: the gripper masks do not hide points here.  Zero for
        ``griddata``, which interpolates its nodes exactly.
        """
        xy = self.clicks_xy_m
        if self.method == "model":
            assert self.camera is not None
            pred = self.camera.project(np.c_[xy, np.zeros(len(xy))])
        else:
            assert self._tri is not None
            pred = self._tri.inverse(xy)
        return np.linalg.norm(pred - self.clicks_uv, axis=1)


def _check_mask(mask: np.ndarray | None, name: str, size: tuple[int, int]) -> np.ndarray:
    w, h = size
    if mask is None:
        return np.zeros((h, w), bool)
    m = np.asarray(mask)
    if m.shape != (h, w):
        raise ValueError(f"{name} must have shape (height, width) = {(h, w)}, got {m.shape}")
    return m.astype(bool)


def fit(
    pixels_uv: np.ndarray,
    ground_xy_m: np.ndarray,
    image_size: tuple[int, int],
    method: str = "model",
    *,
    gripper_body: np.ndarray | None = None,
    gripper_hole: np.ndarray | None = None,
    max_range_m: float = DEFAULT_MAX_RANGE_M,
    options: ModelOptions | None = None,
    source: str = "<arrays>",
) -> Calibration:
    """Fit a calibration to clicked points.

    Parameters
    ----------
    pixels_uv : (N, 2) float
        Clicked pixels ``(column, row)``.
    ground_xy_m : (N, 2) float
        Their ground points, metres, robot frame.
    image_size : (int, int)
        ``(width, height)``.
    method : {"model", "griddata"}
    gripper_body, gripper_hole : (H, W) bool, optional
        Gripper masks; body pixels are hidden, hole pixels show a carried puck.
    max_range_m : float
        ``model`` only: pixels whose floor point is further than this are invalid.
    options : ModelOptions, optional
        ``model`` only.
    source : str
        Name of the input, for messages and metadata.

    Returns
    -------
    Calibration
    """
    size = _check_image_size(image_size)
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if not max_range_m > 0:
        raise ValueError(f"max_range_m must be > 0, got {max_range_m}")
    uv, xy = validate_clicks(pixels_uv, ground_xy_m, image_size=size, source=source)
    body = _check_mask(gripper_body, "gripper_body", size)
    hole = _check_mask(gripper_hole, "gripper_hole", size)
    w, h = size
    grid = _pixel_grid(size)
    cam: FisheyeCamera | None = None
    tri: _Triangulation | None = None
    if method == "model":
        mf = fit_camera(uv, xy, image_size=size, options=options)
        cam, inliers = mf.camera, mf.inliers
        lut = cam.floor_points(grid, max_range_m=max_range_m)
        log.info(
            "model fit of %s: %d/%d inliers, camera height %.2f cm",
            source,
            inliers.sum(),
            len(uv),
            cam.position_m[2] * 100,
        )
    else:
        tri = _Triangulation.build(uv, xy)
        inliers = np.ones(len(uv), bool)
        lut = tri.forward(grid)
    lut = lut.reshape(h, w, 2).astype(np.float32)
    lut[body] = np.nan
    return Calibration(
        image_size=size,
        method=method,
        lut=lut,
        gripper_body=body,
        gripper_hole=hole,
        clicks_uv=uv,
        clicks_xy_m=xy,
        inliers=inliers,
        camera=cam,
        max_range_m=float(max_range_m),
        source=source,
        _tri=tri,
    )
