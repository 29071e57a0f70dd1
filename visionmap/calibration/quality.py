"""How good a calibration is: residuals, ground error, the valid region, physical
plausibility, and leave-one-out error."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from visionmap.calibration.clicks import validate_clicks
from visionmap.calibration.common import (
    METHODS,
    MIN_POINTS,
    CalibrationInputError,
    _check_image_size,
)
from visionmap.calibration.griddata import _Triangulation
from visionmap.calibration.model import ModelOptions, fit_camera
from visionmap.calibration.table import Calibration
from visionmap.camera import FisheyeCamera

MIN_MODEL_INLIERS = 12
"""A ``model`` fit has 12 unknowns (focal length, principal point, one radial term,
aspect, and the 6-DoF pose); with fewer points than unknowns its residual cannot
show that it is wrong (six points are fitted exactly by almost any camera)."""
FIELD_OF_VIEW_DEG = (10.0, 360.0)
"""The span across the image width, ``width / f_px`` radians, of a real lens: from a
narrow lens to a circular fisheye whose image circle covers half the width."""
CAMERA_HEIGHT_M = (0.005, 5.0)
"""The camera's height above the plane of the points (the floor or the pucks' tops)."""
RESIDUAL_QUANTILE = 0.8
RESIDUAL_LIMIT_PX = 2.0
RESIDUAL_LIMIT_WIDTH_FRACTION = 0.01
"""Most points used (``RESIDUAL_QUANTILE`` of them) must be reprojected within
``max(RESIDUAL_LIMIT_PX, RESIDUAL_LIMIT_WIDTH_FRACTION * width)`` pixels: a click is
good to a pixel or two, or to a hundredth of the width of a large image."""
MIN_INLIER_FRACTION = 0.5
"""A fit that has to leave out more than half of the points explains none of them."""
MIN_VALID_FRACTION = 0.02
"""At least this fraction of the image must see the floor."""


@dataclass(frozen=True)
class FitQuality:
    """How well a calibration explains its points, and whether it can be a real camera.

    Attributes
    ----------
    method : str
    n_points, n_inliers : int
        The points given, and those the fit kept.
    residual_px : (N,) float64
        Reprojection error per point (NaN where a point does not project).
    ground_error_m : (N,) float64
        Distance from each point's ground position to where its pixel sees the floor
        (NaN where the pixel's ray misses the floor).
    valid_pixels : int
        Pixels that see the floor.
    valid_fraction : float
        The same, as a fraction of the image.
    ground_area_m2 : float
        The floor area those pixels see (the sum of their footprints).
    field_of_view_deg : float or None
        ``model``: the span across the image width, ``width / f_px``.
    loo_m : (N,) float64 or None
        Leave-one-out ground error, where computed.
    problems : tuple of str
        Why the result cannot be a real camera; empty when it can.
    """

    method: str
    n_points: int
    n_inliers: int
    residual_px: np.ndarray
    ground_error_m: np.ndarray
    valid_pixels: int
    valid_fraction: float
    ground_area_m2: float
    field_of_view_deg: float | None
    loo_m: np.ndarray | None
    problems: tuple[str, ...]

    @property
    def ok(self) -> bool:
        """True when nothing says the result cannot be a real camera."""
        return not self.problems

    def summary_lines(self) -> list[str]:
        """The quality report, a few lines of text."""
        inl = np.isfinite(self.residual_px)
        lines = [f"points: {self.n_points} given, {self.n_inliers} used"]
        if self.method == "model" and inl.any():
            r = self.residual_px[inl]
            lines.append(
                f"fit residual: rms {np.sqrt(np.mean(r**2)):.3f} px, median {np.median(r):.3f} "
                f"px, max {np.max(r):.3f} px (points used)"
            )
        g = self.ground_error_m[np.isfinite(self.ground_error_m)] * 100
        if self.method == "model" and len(g):
            lines.append(
                f"ground error of the points used: median {np.median(g):.2f} cm, "
                f"max {np.max(g):.2f} cm"
            )
        lines.append(
            f"valid region: {self.valid_pixels} pixels ({100 * self.valid_fraction:.1f} % of the "
            f"image) see {self.ground_area_m2:.2f} m^2 of floor"
        )
        if self.loo_m is not None:
            e = self.loo_m[np.isfinite(self.loo_m)] * 100
            lines.append(
                f"leave-one-out: median {np.median(e):.2f} cm, max {np.max(e):.2f} cm over "
                f"{len(e)} of {len(self.loo_m)} points"
                if len(e)
                else "leave-one-out: no point can be predicted"
            )
        if self.problems:
            lines.append("not a real camera: " + "; ".join(self.problems))
        return lines


def _points(k: int) -> str:
    return f"{k} point" if k == 1 else f"{k} points"


def _ground_area_m2(lut: np.ndarray) -> float:
    """Floor area seen by the finite pixels of a ground table: the sum of pixel footprints."""
    g = lut.astype(float)
    if not np.isfinite(g).any() or min(g.shape[:2]) < 2:
        return 0.0
    dxu = np.gradient(g[..., 0], axis=1)
    dxv = np.gradient(g[..., 0], axis=0)
    dyu = np.gradient(g[..., 1], axis=1)
    dyv = np.gradient(g[..., 1], axis=0)
    det = np.abs(dxu * dyv - dxv * dyu)
    return float(det[np.isfinite(det)].sum())


def _folded_triangles(tri: _Triangulation) -> tuple[int, int]:
    """``(folded, total)`` non-degenerate triangles whose ground image is mirrored
    against the majority: a real camera's pixel-to-floor map never folds."""
    s = tri.tri.simplices

    def signed(p: np.ndarray) -> np.ndarray:
        a, b = p[s[:, 1]] - p[s[:, 0]], p[s[:, 2]] - p[s[:, 0]]
        return a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]

    su, sx = signed(tri.uv), signed(tri.xy)
    size = np.abs(sx)
    solid = size > 1e-6 * max(float(np.median(size)), 1e-30)
    sign = np.sign(su[solid] * sx[solid])
    if not len(sign):
        return 0, 0
    minority = min(int((sign > 0).sum()), int((sign < 0).sum()))
    return minority, len(sign)


def _camera_problems(cam: FisheyeCamera, fov_deg: float, image_size: tuple[int, int]) -> list[str]:
    """Why a ``model`` fit's camera cannot be a real one: its lens, centre and height."""
    w, h = image_size
    problems = []
    lo, hi = FIELD_OF_VIEW_DEG
    if not lo <= fov_deg <= hi:
        problems.append(
            f"focal length {cam.f_px:.3g} px/rad spans {fov_deg:.0f} deg across the {w} px "
            f"width (a real lens: {lo:.0f}-{hi:.0f} deg)"
        )
    if not (0 <= cam.cx_px <= w - 1 and 0 <= cam.cy_px <= h - 1):
        problems.append(
            f"principal point ({cam.cx_px:.1f}, {cam.cy_px:.1f}) px is outside the {w}x{h} image"
        )
    z = cam.position_m[2]
    lo, hi = CAMERA_HEIGHT_M
    if not lo <= z <= hi:
        where = "below" if z < 0 else "above"
        problems.append(
            f"camera {abs(z) * 100:.3g} cm {where} the points' plane (a real one: "
            f"{lo * 100:g} cm to {hi:g} m above)"
        )
    return problems


def _point_problems(
    inl: np.ndarray, r_all: np.ndarray, resid: np.ndarray, ground: np.ndarray, width: int
) -> list[str]:
    """Why a ``model`` fit does not explain its points: too few used, reprojected too far,
    or not seen on the floor.

    ``inl`` are the points used, ``r_all`` every point's reprojection error, and
    ``resid`` and ``ground`` the points' reprojection and ground errors (NaN where
    not used).
    """
    n = len(inl)
    problems = []
    k = int(inl.sum())
    if k < MIN_MODEL_INLIERS:
        problems.append(
            f"only {k} points used: the model's 12 unknowns need at least "
            f"{MIN_MODEL_INLIERS} points to show whether they fit"
        )
    if k < MIN_INLIER_FRACTION * n:
        problems.append(f"the fit left out {n - k} of the {n} points (more than half)")
    gone = inl & ~np.isfinite(r_all)
    if gone.any():
        problems.append(f"{_points(int(gone.sum()))} used fall outside the lens's field of view")
    limit = max(RESIDUAL_LIMIT_PX, RESIDUAL_LIMIT_WIDTH_FRACTION * width)
    fin = resid[np.isfinite(resid)]
    if len(fin):
        q = float(np.quantile(fin, RESIDUAL_QUANTILE))
        if q > limit:
            problems.append(
                f"{100 * RESIDUAL_QUANTILE:.0f} % of the points used are reprojected within "
                f"{q:.1f} px, not within {limit:g} px"
            )
    missed = inl & np.isfinite(r_all) & ~np.isfinite(ground)
    if missed.any():
        k = int(missed.sum())
        problems.append(
            f"{_points(k)} used: "
            + ("its pixel's ray misses" if k == 1 else "their pixels' rays miss")
            + " the floor"
        )
    return problems


def _griddata_problems(tri: _Triangulation) -> list[str]:
    folded, total = _folded_triangles(tri)
    if not folded:
        return []
    return [
        f"{folded} of {total} triangles of the points fold over (pixels and ground "
        "points are not in the same order, as they are for any real camera)"
    ]


def assess(cal: Calibration, *, loo_m: np.ndarray | None = None) -> FitQuality:
    """Measure a calibration's quality and say why it cannot be a real camera, if so.

    The criteria are physical (module constants): for ``model``, a field of view
    (``FIELD_OF_VIEW_DEG``), a principal point inside the image, a height above
    the points (``CAMERA_HEIGHT_M``), at least ``MIN_MODEL_INLIERS`` points used and
    ``MIN_INLIER_FRACTION`` of them, most of them reprojected within a few pixels
    (``RESIDUAL_LIMIT_PX``), and every point used seen on the floor; for
    ``griddata``, no folded triangles; for both, a valid region of at least
    ``MIN_VALID_FRACTION`` of the image.

    Parameters
    ----------
    cal : Calibration
    loo_m : (N,) float, optional
        Leave-one-out errors to report with the rest.

    Returns
    -------
    FitQuality
    """
    w, h = cal.image_size
    n = len(cal.clicks_uv)
    inl = cal.inliers.copy()
    fov = None
    resid = np.full(n, np.nan)
    ground = np.full(n, np.nan)
    if cal.method == "model":
        cam = cal.camera
        if cam is None:
            raise ValueError("a model calibration needs its camera")
        r_all = cal.residual_px()
        resid[inl] = r_all[inl]
        seen = cam.floor_points(cal.clicks_uv[inl])
        ground[inl] = np.linalg.norm(seen - cal.clicks_xy_m[inl], axis=1)
        fov = math.degrees(w / cam.f_px)
        problems = _camera_problems(cam, fov, (w, h))
        problems += _point_problems(inl, r_all, resid, ground, w)
    else:
        if cal._tri is None:
            raise ValueError("a griddata calibration needs its triangulation")
        resid[:] = 0.0
        ground[:] = 0.0
        problems = _griddata_problems(cal._tri)
    valid = cal.n_valid
    if valid < MIN_VALID_FRACTION * w * h:
        problems.append(
            f"only {valid} pixels ({100 * valid / (w * h):.1f} % of the image) see the floor; "
            f"a real camera: at least {100 * MIN_VALID_FRACTION:g} %"
        )
    return FitQuality(
        method=cal.method,
        n_points=n,
        n_inliers=int(inl.sum()),
        residual_px=resid,
        ground_error_m=ground,
        valid_pixels=valid,
        valid_fraction=valid / (w * h),
        ground_area_m2=_ground_area_m2(cal.lut),
        field_of_view_deg=fov,
        loo_m=None if loo_m is None else np.asarray(loo_m, float),
        problems=tuple(problems),
    )


def leave_one_out(
    pixels_uv: np.ndarray,
    ground_xy_m: np.ndarray,
    image_size: tuple[int, int],
    method: str = "model",
    *,
    options: ModelOptions | None = None,
) -> np.ndarray:
    """Leave-one-out ground error of each clicked point.

    Each point in turn is left out, the calibration is fitted to the others, and
    the left-out pixel is mapped to the ground.

    Returns
    -------
    (N,) float64
        Ground error in metres; NaN where the method cannot predict the point
        (``griddata`` outside the convex hull of the others).
    """
    size = _check_image_size(image_size)
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    uv, xy = validate_clicks(pixels_uv, ground_xy_m, image_size=size)
    n = len(uv)
    err = np.full(n, np.nan)
    full = (
        fit_camera(uv, xy, image_size=size, options=options).camera if method == "model" else None
    )
    for i in range(n):
        keep = np.arange(n) != i
        if keep.sum() < MIN_POINTS:
            continue
        if method == "model":
            # Warm start from the full fit: removing one point moves the optimum little.
            cam = fit_camera(
                uv[keep], xy[keep], image_size=size, options=options, start=full
            ).camera
            pred = cam.floor_points(uv[i : i + 1])
        else:
            try:
                pred = _Triangulation.build(uv[keep], xy[keep]).forward(uv[i : i + 1])
            except CalibrationInputError:  # the others alone are collinear
                continue
        err[i] = float(np.linalg.norm(pred[0] - xy[i]))
    return err
