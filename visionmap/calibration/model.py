"""The ``model`` method: a fisheye camera and its pose fitted robustly to clicked points."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from visionmap.calibration.common import MIN_POINTS, _check_image_size
from visionmap.camera import FisheyeCamera


@dataclass(frozen=True)
class ModelOptions:
    """Options of the ``model`` fit.

    Attributes
    ----------
    radial_terms : int
        Number of odd polynomial lens terms (theta^3, theta^5, ...).
    tangential : bool
        Fit decentring coefficients.
    aspect : bool
        Fit a pixel aspect ratio.

    The defaults (one radial term and an aspect ratio, 12 parameters with the
    pose) gave the lowest leave-one-out error on the real SRV-1 clicks; more
    radial or decentring terms overfit 28 integer-pixel points (see
    ``bench/calibration_accuracy.py``).
    loss_scale_px : float
        Soft-L1 scale of the robust first pass, in pixels of a 320-wide image.
    reject_sigma : float
        After the robust pass, points whose residual exceeds this many robust
        standard deviations (and ``min_reject_px``) are dropped and the fit is redone.
    min_reject_px : float
        Never reject a point closer than this (320-wide pixels).
    theta_max_deg : float
        Half field of view of the lens: rays further from the axis are invisible.
    """

    radial_terms: int = 1
    tangential: bool = False
    aspect: bool = True
    loss_scale_px: float = 1.0
    reject_sigma: float = 4.0
    min_reject_px: float = 2.0
    theta_max_deg: float = 96.0

    def __post_init__(self) -> None:
        if not 0 <= self.radial_terms <= 6:
            raise ValueError(f"radial_terms must be in 0..6, got {self.radial_terms}")
        if not self.loss_scale_px > 0:
            raise ValueError(f"loss_scale_px must be > 0, got {self.loss_scale_px}")
        if not self.reject_sigma > 0:
            raise ValueError(f"reject_sigma must be > 0, got {self.reject_sigma}")
        if not 0 < self.theta_max_deg < 180:
            raise ValueError(f"theta_max_deg must be in (0, 180), got {self.theta_max_deg}")


def _unpack(p: np.ndarray, opts: ModelOptions, image_size: tuple[int, int]) -> FisheyeCamera:
    i = 3
    radial = tuple(p[i : i + opts.radial_terms].tolist())
    i += opts.radial_terms
    tang = (0.0, 0.0)
    if opts.tangential:
        tang = (float(p[i]), float(p[i + 1]))
        i += 2
    asp = 0.0
    if opts.aspect:
        asp = float(p[i])
        i += 1
    return FisheyeCamera(
        image_size=image_size,
        f_px=float(abs(p[0])),
        cx_px=float(p[1]),
        cy_px=float(p[2]),
        radial=radial,
        tangential=tang,
        aspect=asp,
        rotvec=(float(p[i]), float(p[i + 1]), float(p[i + 2])),
        position_m=(float(p[i + 3]), float(p[i + 4]), float(p[i + 5])),
        theta_max_rad=math.radians(opts.theta_max_deg),
    )


def _pack(cam: FisheyeCamera, opts: ModelOptions) -> np.ndarray:
    radial = list(cam.radial) + [0.0] * opts.radial_terms
    parts = [cam.f_px, cam.cx_px, cam.cy_px, *radial[: opts.radial_terms]]
    if opts.tangential:
        parts += list(cam.tangential)
    if opts.aspect:
        parts.append(cam.aspect)
    parts += list(cam.rotvec) + list(cam.position_m)
    return np.array(parts, dtype=float)


def _project_params(
    p: np.ndarray, pts3: np.ndarray, opts: ModelOptions, image_size: tuple[int, int]
) -> np.ndarray:
    # A cheap projection for the optimiser: the same maths as FisheyeCamera.project,
    # without the dataclass construction on every residual evaluation.
    from visionmap.camera import R_NOMINAL, rotvec_to_matrix

    i = 3 + opts.radial_terms
    radial = p[3:i]
    p1 = p2 = 0.0
    if opts.tangential:
        p1, p2 = p[i], p[i + 1]
        i += 2
    asp = 0.0
    if opts.aspect:
        asp = p[i]
        i += 1
    rot = rotvec_to_matrix(p[i : i + 3]) @ R_NOMINAL
    pc = (pts3 - p[i + 3 : i + 6]) @ rot.T
    x, y, z = pc[:, 0], pc[:, 1], pc[:, 2]
    r = np.hypot(x, y)
    th = np.arctan2(r, z)
    rho = th.copy()
    t = th**3
    for k in radial:
        rho = rho + k * t
        t = t * th * th
    s = rho / np.maximum(r, 1e-15)
    xd, yd = x * s, y * s
    if opts.tangential:
        r2 = xd * xd + yd * yd
        xd, yd = (
            xd + 2 * p1 * xd * yd + p2 * (r2 + 2 * xd * xd),
            yd + p1 * (r2 + 2 * yd * yd) + 2 * p2 * xd * yd,
        )
    f = abs(p[0])
    return np.stack([f * xd + p[1], f * (1 + asp) * yd + p[2]], axis=1)


_MAX_NFEV = 500
"""Evaluations allowed per least-squares pass.  Fits of real and synthetic grids take
5 to 30; points that no camera explains would take thousands before they stop."""


def _solve(
    p0: np.ndarray,
    uv: np.ndarray,
    xy: np.ndarray,
    opts: ModelOptions,
    image_size: tuple[int, int],
    loss: str,
) -> tuple[np.ndarray, float]:
    pts3 = np.c_[xy, np.zeros(len(xy))]
    unit = image_size[0] / 320.0  # residuals in 320-wide pixels: resolution-free scales

    def res(p: np.ndarray) -> np.ndarray:
        return ((_project_params(p, pts3, opts, image_size) - uv) / unit).ravel()

    r = least_squares(
        res,
        p0,
        loss=loss,
        f_scale=opts.loss_scale_px,
        x_scale="jac",
        max_nfev=_MAX_NFEV,
        method="trf",
    )
    return r.x, float(r.cost)


def _initial_guesses(image_size: tuple[int, int], opts: ModelOptions) -> list[np.ndarray]:
    w, h = image_size
    out = []
    for pitch_deg in (5.0, 25.0, -15.0):
        cam = FisheyeCamera(
            image_size=image_size,
            f_px=(w / 2) / math.radians(93.5),
            cx_px=(w - 1) / 2,
            cy_px=(h - 1) / 2,
            radial=(0.0,) * opts.radial_terms,
            rotvec=(math.radians(pitch_deg), 0.0, 0.0),
            position_m=(0.0, 0.0, 0.07),
        )
        out.append(_pack(cam, opts))
    return out


@dataclass(frozen=True)
class ModelFit:
    """The result of a ``model`` fit."""

    camera: FisheyeCamera
    inliers: np.ndarray
    residual_px: np.ndarray


def fit_camera(
    pixels_uv: np.ndarray,
    ground_xy_m: np.ndarray,
    *,
    image_size: tuple[int, int],
    options: ModelOptions | None = None,
    start: FisheyeCamera | None = None,
) -> ModelFit:
    """Fit a fisheye camera and its pose to clicked points, robustly.

    A soft-L1 fit from several starting pitches is followed by rejection of
    points far off the model (for example the two clicked points on the robot,
    which do not lie on the floor) and a least-squares refit of the inliers.

    Returns
    -------
    ModelFit
        The camera, the inlier mask ``(N,) bool`` and per-point residuals ``(N,)`` px.
    """
    opts = options or ModelOptions()
    size = _check_image_size(image_size)
    uv = np.asarray(pixels_uv, float)
    xy = np.asarray(ground_xy_m, float)
    starts = [_pack(start, opts)] if start is not None else _initial_guesses(size, opts)
    best: tuple[np.ndarray, float] | None = None
    for p0 in starts:
        cand = _solve(p0, uv, xy, opts, size, "soft_l1")
        if best is None or cand[1] < best[1]:
            best = cand
    assert best is not None
    # A redescending loss exposes gross outliers that soft-L1 still partly absorbs.
    p, _ = _solve(best[0], uv, xy, opts, size, "cauchy")
    pts3 = np.c_[xy, np.zeros(len(xy))]
    unit = size[0] / 320.0
    inl = np.ones(len(uv), bool)
    for _ in range(3):
        r = np.linalg.norm(_project_params(p, pts3, opts, size) - uv, axis=1) / unit
        sigma = float(np.median(r[inl])) / 1.1774  # Rayleigh: median = 1.1774 sigma
        thr = max(opts.reject_sigma * sigma, opts.min_reject_px)
        new = r <= thr
        if new.sum() < MIN_POINTS:
            new = r <= np.sort(r)[MIN_POINTS - 1]
        p, _ = _solve(p, uv[new], xy[new], opts, size, "linear")
        if np.array_equal(new, inl):
            break
        inl = new
    cam = _unpack(p, opts, size)
    resid = np.linalg.norm(cam.project(pts3) - uv, axis=1)
    return ModelFit(camera=cam, inliers=inl, residual_px=resid)
