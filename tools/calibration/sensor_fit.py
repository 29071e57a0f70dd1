"""Fit a camera's sensor model (``platforms.pybullet_sim.sensor``) to its grid images.

A real robot's grid image (the paper's 4x7 puck grid, with its clicked points)
is held against the simulator's render of the same scene
(``tools.calibration.sim_calibrate`` lays it out), and each stage of the model
is fitted to what the real camera shows:

- the image circle: a circle fitted to the edge of the lit region, the
  points where dark scene parts touch the edge left out, its edge width the
  mean 10-90 % rise.  The render's camera is not the real one, so the circle
  is carried over by angle: the mean angle from the optical axis at which the
  robots' lenses stop seeing (each robot's camera fitted to its clicks) is put
  at the render's radius for that angle, around the render's principal point
  moved as the real circles' centres are from theirs;
- the vignette: the real floor's level against the distance from the circle's
  centre (least squares of its two terms);
- the colour response: a least-squares fit of the gamma, the 3x3 matrix, the
  white balance and the black level, such that the modelled colour of each
  sample of the render matches the real image's: the puck tops (at the clicked
  points), the floor between them (the centre of each cell of 4 pucks and the
  midpoint of each pair in a row), the wall behind the grid (the dark band
  above the far row), the blue of the robot's own body (inside its gripper
  mask) and the black border.  Each class (``CLASSES``) weighs the same;
- the noise: the median local standard deviation in flat regions, dark and
  bright, of the real image, matched by the modelled render's (after blur and
  JPEG, which lower it);
- the blur: the sharpness along each axis (mean absolute second difference
  over mean absolute first difference of the grey level, across and down) of
  the grid's region, matched the same way, across and down apart: the real
  images are softer across than down, and a blur alike both ways, matched to
  their mean sharpness, blurred the far rows' pucks into each other;
- the JPEG quality and chroma sampling: read from the real files' quantisation
  tables (the IJG quality whose tables they are) and frame headers; the
  blockiness of real and modelled images is reported beside them.

The real images are read where they lie and never copied.
"""

from __future__ import annotations

import argparse
import logging
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import cv2
import numpy as np
from scipy.optimize import least_squares

from platforms.pybullet_sim.sensor import SensorModel, SizeNoise
from visionmap import calibration as C
from visionmap.camera import FisheyeCamera

log = logging.getLogger(__name__)

ROBOTS = (113, 114, 115)
"""The robots whose grid images the shipped model is fitted to."""
FIT_SIZE = (320, 240)
"""The image size the fit is made at (the model's lengths are stated at 160x120)."""
REFERENCE_SIZE = (160, 120)
SIZES = ((160, 120), (320, 240), (640, 480))
"""The sizes the SRV-1 gives, at each of which the noise and the blur are fitted."""
SAMPLE_RADIUS_PX = 1.0
"""Radius, at the reference size, of the disc whose median is a sample's colour."""
CLASSES = ("red", "green", "floor", "wall", "robot", "border")
NEAR_PUCKS = slice(14, 28)
"""The pucks whose tops the colour fit uses: the two nearest rows.  Further tops are a
few pixels across, and the blur and JPEG's halved chroma resolution mix them with
the pucks' white sides (in the real images and in the modelled renders alike)."""
GAMMA_PRIOR_DN = 25.0
"""The colour fit's pull of the gamma toward 1, DN of residual per unit."""
GAMMA_RANGE = (0.8, 2.5)
"""The gammas the colour fit chooses from."""
BLACK_MAX = 0.3
"""The highest black level (linear, 0..1) the colour fit allows."""


@dataclass(frozen=True)
class GridView:
    """One image of the grid scene and where its colour samples lie.

    Attributes
    ----------
    image : (H, W, 3) uint8
        BGR.
    puck_uv : (28, 2) float
        Each puck top's centre, far to near, left to right.
    puck_colour : (28,) int
        0 red, 1 green.
    puck_bgr : (28, 3) float
        Each puck top's colour (NaN where not seen).
    floor_uv : (M, 2) float
        Floor points between the pucks, the same points in every view.
    wall : (H, W) bool
        The wall's pixels.
    robot : (H, W) bool
        The blue pixels of the robot's own body.
    grid : (H, W) bool
        The grid's region (for sharpness).
    """

    image: np.ndarray
    puck_uv: np.ndarray
    puck_colour: np.ndarray
    puck_bgr: np.ndarray
    floor_uv: np.ndarray
    wall: np.ndarray
    robot: np.ndarray
    grid: np.ndarray


@dataclass(frozen=True)
class SensorFit:
    """A fitted model and what it left unexplained (``residuals``, by name)."""

    model: SensorModel
    residuals: dict[str, float]


# --- measures on one image ---------------------------------------------------------------

_IJG_LUMA = np.array(
    [
        [16, 11, 10, 16, 24, 40, 51, 61],
        [12, 12, 14, 19, 26, 58, 60, 55],
        [14, 13, 16, 24, 40, 57, 69, 56],
        [14, 17, 22, 29, 51, 87, 80, 62],
        [18, 22, 37, 56, 68, 109, 103, 77],
        [24, 35, 55, 64, 81, 104, 113, 92],
        [49, 64, 78, 87, 103, 121, 120, 101],
        [72, 92, 95, 98, 112, 100, 103, 99],
    ]
)


def _zigzag() -> np.ndarray:
    """The natural-order index of each zigzag position of an 8x8 block."""
    order = sorted(((i, j) for i in range(8) for j in range(8)), key=lambda p: _zig_key(*p))
    return np.array([i * 8 + j for i, j in order])


def _zig_key(i: int, j: int) -> tuple[int, int]:
    s = i + j
    return s, (j if s % 2 == 0 else i)


def _jpeg_segments(data: bytes) -> dict[int, bytes]:
    """A JPEG file's header segments before its scan, by marker (the first of each kind)."""
    if data[:2] != b"\xff\xd8":
        raise ValueError("not JPEG data (no start-of-image marker)")
    out: dict[int, bytes] = {}
    k = 2
    while k + 4 <= len(data) and data[k] == 0xFF:
        marker, length = data[k + 1], int.from_bytes(data[k + 2 : k + 4], "big")
        out.setdefault(marker, data[k + 4 : k + 2 + length])
        if marker == 0xDA:  # start of scan: the entropy-coded data follows
            break
        k += 2 + length
    return out


def jpeg_quality_of(data: bytes) -> int:
    """The IJG quality (1..100) whose luminance table a JPEG file's bytes carry.

    Raises ``ValueError`` for bytes without an 8-bit luminance table.
    """
    dqt = _jpeg_segments(data).get(0xDB, b"")
    if len(dqt) < 65 or dqt[0] != 0:
        raise ValueError("no 8-bit luminance quantisation table (DQT 0) in the JPEG data")
    table = np.frombuffer(dqt[1:65], np.uint8).astype(int)
    std = _IJG_LUMA.ravel()[_zigzag()]
    best, err = 0, np.inf
    for q in range(1, 101):
        scale = 5000 // q if q < 50 else 200 - 2 * q
        t = np.clip((std * scale + 50) // 100, 1, 255)
        e = np.abs(t - table).sum()
        if e < err:
            best, err = q, e
    return best


def jpeg_sampling_of(data: bytes) -> str:
    """The chroma sampling (``4:4:4``, ``4:2:2`` or ``4:2:0``) of a JPEG file's bytes, read
    from its frame header's luma sampling factors."""
    seg = _jpeg_segments(data)
    sof = next((seg[m] for m in (0xC0, 0xC1, 0xC2) if m in seg), None)
    if sof is None or len(sof) < 9:
        raise ValueError("no JPEG frame header (SOF0, SOF1 or SOF2) in the data")
    h, v = sof[7] >> 4, sof[7] & 15
    names = {(1, 1): "4:4:4", (2, 1): "4:2:2", (2, 2): "4:2:0"}
    if (h, v) not in names:
        raise ValueError(f"unsupported JPEG luma sampling {h}x{v}")
    return names[(h, v)]


def blockiness(image: np.ndarray) -> float:
    """Mean step across 8x8 block edges over the mean step inside blocks (1: none)."""
    g = image.astype(np.float32).mean(axis=2)
    dx = np.abs(np.diff(g, axis=1))
    at_edge = (np.arange(dx.shape[1]) % 8) == 7
    return float(dx[:, at_edge].mean() / max(dx[:, ~at_edge].mean(), 1e-6))


def _kasa(points: np.ndarray) -> tuple[np.ndarray, float]:
    a = np.c_[2 * points, np.ones(len(points))]
    c = np.linalg.lstsq(a, (points**2).sum(axis=1), rcond=None)[0]
    return c[:2], float(np.sqrt(c[2] + c[0] ** 2 + c[1] ** 2))


def image_circle(image: np.ndarray) -> tuple[float, float, float, float, float]:
    """The fisheye's image circle: ``(cx_px, cy_px, radius_px, edge_px, rms_px)``.

    The lit region is the image above a quarter of the way from the corners'
    black to the median level; a circle is fitted to its outer edge inside the
    image, dropping, round by round, edge points well inside the circle (where
    a dark part of the scene meets the border).  ``edge_px`` is the 10-90 %
    rise of the level across the circle, ``rms_px`` the fit's residual.
    """
    g = image.astype(np.float32).mean(axis=2)
    h, w = g.shape
    c = max(2, w // 50)
    black = float(np.median(np.r_[g[:c, :c], g[:c, -c:], g[-c:, :c], g[-c:, -c:]]))
    lit = cv2.GaussianBlur(g, (0, 0), w / 320) > black + 0.25 * (np.median(g) - black)
    n, lab, stats, _ = cv2.connectedComponentsWithStats(lit.astype(np.uint8))
    if n < 2:
        raise ValueError("no lit region in the image")
    big = (lab == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))).astype(np.uint8)
    contours, _ = cv2.findContours(big, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    pts = max(contours, key=len).reshape(-1, 2).astype(float)
    pts = pts[(pts[:, 0] > 1) & (pts[:, 0] < w - 2) & (pts[:, 1] > 1) & (pts[:, 1] < h - 2)]
    keep = np.ones(len(pts), bool)
    for _ in range(8):
        centre, r = _kasa(pts[keep])
        res = np.hypot(*(pts - centre).T) - r
        keep = res > -1.5 * w / REFERENCE_SIZE[0]
    edge = _edge_width(g, centre, r, black)
    return float(centre[0]), float(centre[1]), r, edge, float(np.sqrt(np.mean(res[keep] ** 2)))


def _edge_width(g: np.ndarray, centre: np.ndarray, r: float, black: float) -> float:
    """The 10-90 % rise (px) of the median level against the distance from the circle."""
    h, w = g.shape
    d = np.hypot(*np.meshgrid(np.arange(w) - centre[0], np.arange(h) - centre[1])) - r
    steps = np.arange(-6.0, 6.0, 0.5) * w / REFERENCE_SIZE[0]
    prof = np.array([np.median(g[(d >= s) & (d < s + 0.5)]) for s in steps])
    prof = (prof - black) / max(prof[0] - black, 1e-6)
    cross = [
        steps[np.flatnonzero(prof < t)[0]] if (prof < t).any() else steps[-1] for t in (0.9, 0.1)
    ]
    return float(max(cross[1] - cross[0], 0.0))


def flat_noise(image: np.ndarray, *, bright_dn: float = 120.0) -> tuple[float, float]:
    """Median local standard deviation (DN) in the flat dark and flat bright regions.

    A pixel is flat where the gradient of the smoothed image is in its lowest
    30 %; its noise is the standard deviation over the 5x5 pixels around it,
    averaged over the channels; dark is a level within 20 DN of the darkest
    flat pixel's, bright above ``bright_dn``.
    """
    x = image.astype(np.float32)
    mu = cv2.blur(x, (5, 5))
    sd = np.sqrt(np.clip(cv2.blur(x * x, (5, 5)) - mu * mu, 0, None)).mean(axis=2)
    smooth = cv2.GaussianBlur(x, (0, 0), 2.0)
    grad = np.hypot(cv2.Sobel(smooth, cv2.CV_32F, 1, 0), cv2.Sobel(smooth, cv2.CV_32F, 0, 1))
    grad = grad.max(axis=2)
    flat = grad < np.percentile(grad, 30)
    level = mu.mean(axis=2)
    darkest = float(level[flat].min()) if flat.any() else 0.0
    dark, bright = flat & (level < darkest + 20), flat & (level > bright_dn)
    return (
        float(np.median(sd[dark])) if dark.sum() > 20 else float("nan"),
        float(np.median(sd[bright])) if bright.sum() > 20 else float("nan"),
    )


def sharpness(image: np.ndarray, region: np.ndarray) -> tuple[float, float]:
    """The sharpness across (u) and down (v) inside ``region``: along each axis, the
    mean absolute second difference of the grey level over its mean absolute first
    difference (higher: sharper; a blur lowers it, noise raises it)."""
    g = image.astype(np.float32).mean(axis=2)
    out = []
    for axis in (1, 0):
        d1 = np.abs(np.diff(g, axis=axis))
        d2 = np.abs(np.diff(g, 2, axis=axis))
        m1 = region[:, :-1] if axis else region[:-1]
        m2 = region[:, 1:-1] if axis else region[1:-1]
        out.append(float(d2[m2].mean() / max(float(d1[m1].mean()), 1e-6)))
    return out[0], out[1]


def sample_colours(image: np.ndarray, uv: np.ndarray, radius_px: float) -> np.ndarray:
    """``(N, 3)`` median BGR over the disc of ``radius_px`` around each ``uv`` (NaN outside)."""
    h, w = image.shape[:2]
    r = int(np.ceil(radius_px))
    dv, du = np.mgrid[-r : r + 1, -r : r + 1]
    disc = du**2 + dv**2 <= radius_px**2 + 1e-9
    out = np.full((len(uv), 3), np.nan)
    for k, (u, v) in enumerate(np.nan_to_num(np.rint(uv), nan=-(10**6)).astype(int)):
        uu, vv = u + du[disc], v + dv[disc]
        ok = (uu >= 0) & (uu < w) & (vv >= 0) & (vv < h)
        if ok.sum() >= max(1, disc.sum() // 2):
            out[k] = np.median(image[vv[ok], uu[ok]].astype(float), axis=0)
    return out


# --- the grid scene's views --------------------------------------------------------------


def floor_points(puck_points: np.ndarray) -> np.ndarray:
    """Points between the 4x7 grid's pucks (any coordinates, far to near, left to right):
    the centre of each cell of 4 and the midpoint of each pair in a row, ``(42, 2)``."""
    g = np.asarray(puck_points, float).reshape(4, 7, 2)
    cells = 0.25 * (g[:-1, :-1] + g[:-1, 1:] + g[1:, :-1] + g[1:, 1:])
    pairs = 0.5 * (g[:, :-1] + g[:, 1:])
    return np.r_[cells.reshape(-1, 2), pairs.reshape(-1, 2)]


def _wall_band(image: np.ndarray, puck_uv: np.ndarray, floor_level: float) -> np.ndarray:
    """The dark band behind the far row: the wall, as the real grid images show it."""
    h, w = image.shape[:2]
    g = image.astype(np.float32).mean(axis=2)
    far = puck_uv[:7]
    u0, u1 = int(far[:, 0].min()), int(far[:, 0].max()) + 1
    v1 = int(far[:, 1].min())
    v0 = max(0, v1 - int(0.2 * h))
    win = np.zeros((h, w), bool)
    win[v0:v1, u0:u1] = True
    lo = float(np.percentile(g[win], 5))
    dark = (win & (g < lo + 0.3 * (floor_level - lo))).astype(np.uint8)
    n, lab, stats, _ = cv2.connectedComponentsWithStats(dark)
    if n < 2:
        return np.zeros((h, w), bool)
    return lab == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))


def _blue(image: np.ndarray) -> np.ndarray:
    """The pixels of a saturated blue (the robot's body)."""
    hsv = cv2.cvtColor(image, cv2.COLOR_BGR2HSV)
    return (hsv[:, :, 0] >= 100) & (hsv[:, :, 0] <= 130) & (hsv[:, :, 1] >= 100)


def _hull_mask(size: tuple[int, int], uv: np.ndarray) -> np.ndarray:
    m = np.zeros((size[1], size[0]), np.uint8)
    cv2.fillConvexPoly(m, cv2.convexHull(np.rint(uv).astype(np.int32)), 1)
    return m > 0


def real_view(folder: Path, image_size: tuple[int, int]) -> tuple[GridView, bytes]:
    """A robot's stored grid image and clicks as a :class:`GridView`, with the JPEG's bytes."""
    from tools.calibration.sim_calibrate import _grid_world

    tag = f"{image_size[0]}x{image_size[1]}"
    path = folder / f"grid_{tag}.jpg"
    image = C.read_image(path, image_size=image_size)
    uv, _ = C.load_clicks(folder / f"phase1_{tag}.csv", image_size=image_size)
    puck_uv = uv[:28]
    s = image_size[0] / REFERENCE_SIZE[0]
    floor_uv = floor_points(puck_uv)
    level = float(np.nanmedian(sample_colours(image, floor_uv, SAMPLE_RADIUS_PX * s)))
    view = GridView(
        image=image,
        puck_uv=puck_uv,
        puck_colour=_grid_world(0.0)[1],
        puck_bgr=sample_colours(image, puck_uv, SAMPLE_RADIUS_PX * s),
        floor_uv=floor_uv,
        wall=_wall_band(image, puck_uv, level),
        robot=_blue(image) & C.load_mask(folder / f"gripperBody_{tag}.png", image_size=image_size),
        grid=_hull_mask(image_size, puck_uv),
    )
    return view, path.read_bytes()


def sim_view(image_size: tuple[int, int], *, face_px: int | None = None) -> GridView:
    """The simulator's clean render of the grid scene (sim-calibrate's) as a :class:`GridView`."""
    from platforms.pybullet_sim.cameras import RenderedCamera
    from platforms.pybullet_sim.physics import PhysicsWorld
    from platforms.pybullet_sim.robot import GRIPPER_CENTRE_XY_M
    from platforms.pybullet_sim.sim import SIM_CAMERA
    from tools.calibration.sim_calibrate import _grid_world, _lay_out_grid

    cam = SIM_CAMERA.scaled(image_size)
    face = face_px or min(512, 128 * image_size[0] // REFERENCE_SIZE[0])
    xy, col = _grid_world(GRIPPER_CENTRE_XY_M[0])
    with PhysicsWorld(n_robots=1, n_pucks=29, n_colours=2, seed=0) as world:
        world.set_robot_poses(np.array([[0.0, 0.0, 0.0]]))
        order = _lay_out_grid(world, xy, col)
        rc = RenderedCamera(world.client_id, cam, face_px=face, floor_only=False)
        image = rc.render((0.0, 0.0, 0.0))
        seg = rc.segmentation((0.0, 0.0, 0.0))
        ids = world.body_ids()
    puck_uv, puck_bgr = np.full((28, 2), np.nan), np.full((28, 3), np.nan)
    for i in range(28):
        dot = seg == ids.dots[order[i]]
        if dot.any():
            vv, uu = np.nonzero(dot)
            puck_uv[i] = uu.mean(), vv.mean()
            puck_bgr[i] = np.median(image[dot].astype(float), axis=0)
    floor_uv = cam.project(np.c_[floor_points(xy), np.zeros(42)])
    # A floor point hidden behind a puck in this view is no floor sample.
    at = np.rint(floor_uv).astype(int)
    near = [seg[max(v - 1, 0) : v + 2, max(u - 1, 0) : u + 2] for u, v in at]
    floor_uv[[not (n == ids.floor).all() for n in near]] = np.nan
    return GridView(
        image=image,
        puck_uv=puck_uv,
        puck_colour=col,
        puck_bgr=puck_bgr,
        floor_uv=floor_uv,
        wall=np.isin(seg, [ids.walls, *ids.wall_boxes]),
        robot=_blue(image) & np.isin(seg, [ids.robots[0], *ids.robot_parts[0]]),
        grid=_hull_mask(image_size, puck_uv[np.isfinite(puck_uv[:, 0])]),
    )


# --- the fit -----------------------------------------------------------------------------


@dataclass(frozen=True)
class _Samples:
    """Paired colour samples: the render's ``clean``, the camera's ``real``, in BGR."""

    clean: np.ndarray  # (N, 3)
    real: np.ndarray  # (N, 3)
    rho: np.ndarray  # (N,) distance from the real circle's centre over its radius
    cls: np.ndarray  # (N,) index into CLASSES


def _view_samples(real: GridView, clean: GridView, circle: tuple[float, float, float]) -> _Samples:
    """The colour samples of one pair of views (the real one's circle for ``rho``)."""
    s = real.image.shape[1] / REFERENCE_SIZE[0]
    sc = clean.image.shape[1] / REFERENCE_SIZE[0]
    cx, cy, r = circle
    parts = [
        (
            clean.puck_bgr[NEAR_PUCKS],
            real.puck_bgr[NEAR_PUCKS],
            real.puck_uv[NEAR_PUCKS],
            real.puck_colour[NEAR_PUCKS],
        ),
        (
            sample_colours(clean.image, clean.floor_uv, SAMPLE_RADIUS_PX * sc),
            sample_colours(real.image, real.floor_uv, SAMPLE_RADIUS_PX * s),
            real.floor_uv,
            np.full(len(real.floor_uv), 2),
        ),
    ]
    h, w = real.image.shape[:2]
    d = np.hypot(*np.meshgrid(np.arange(w) - cx, np.arange(h) - cy))
    outside = d > r + 4 * s  # beyond the circle's soft edge: the lens's gain there is 0
    if outside.sum() > 20:
        parts.append(
            (
                np.zeros((1, 3)),
                np.median(real.image[outside].astype(float), axis=0)[None],
                np.array([[cx, cy]]),
                np.array([5]),
            )
        )
    for k, name in ((3, "wall"), (4, "robot")):
        a, b = getattr(clean, name), getattr(real, name)
        if a.any() and b.any():
            uv = np.argwhere(b)[:, ::-1].mean(axis=0)
            parts.append(
                (
                    np.median(clean.image[a].astype(float), axis=0)[None],
                    np.median(real.image[b].astype(float), axis=0)[None],
                    uv[None],
                    np.array([k]),
                )
            )
    a, b, uv, k = (np.concatenate(x) for x in zip(*parts, strict=True))
    ok = np.isfinite(a).all(axis=1) & np.isfinite(b).all(axis=1)
    rho = np.hypot(uv[:, 0] - cx, uv[:, 1] - cy) / r
    return _Samples(a[ok], b[ok], rho[ok], k[ok].astype(int))


def _response(p: np.ndarray, clean: np.ndarray, rho: np.ndarray) -> np.ndarray:
    """The modelled colour of ``clean`` samples at ``rho`` under parameters ``p``."""
    return _encoded(_mixed(p, _lensed(clean, rho, p[13:15])), p[0])


def _lensed(clean: np.ndarray, rho: np.ndarray, vignette: np.ndarray) -> np.ndarray:
    """``clean`` samples at ``rho`` through the vignette, 0..1."""
    g = 1.0 + vignette[0] * rho**2 + vignette[1] * rho**4
    return np.clip(clean * g[:, None] / 255.0, 0.0, 1.0)


def _mixed(p: np.ndarray, lensed: np.ndarray) -> np.ndarray:
    """The linear colour after the mix and the black level, before its clip."""
    return lensed ** p[0] @ p[1:10].reshape(3, 3).T + p[10:13]


def _encoded(mixed: np.ndarray, gamma: float) -> np.ndarray:
    return 255.0 * np.clip(mixed, 1e-9, 1.0) ** (1.0 / gamma)


def fit_vignette(samples: _Samples) -> tuple[float, float]:
    """The vignette ``(a, b)`` of the real floor's level against ``rho``, by least squares.

    The floor is one material under the lab's light, so its fall-off toward the
    circle's edge is the lens's: ``level = L0 (1 + a rho^2 + b rho^4)``.
    """
    floor = samples.cls == CLASSES.index("floor")
    level, r2 = samples.real[floor].mean(axis=1), samples.rho[floor] ** 2
    c = np.linalg.lstsq(np.c_[np.ones_like(r2), r2, r2 * r2], level, rcond=None)[0]
    return float(c[1] / c[0]), float(c[2] / c[0])


NO_CLIP_WEIGHT = 1000.0
"""Residual (DN-like units) per unit of a mixed colour below 0 in :func:`fit_light`."""


def fit_light(
    samples: _Samples, vignette: tuple[float, float]
) -> tuple[np.ndarray, dict[str, float]]:
    """Least squares for gamma, the 3x3 matrix (with the white balance) and the black
    level, the clean samples seen through the ``vignette``: ``(params, rms DN per class)``,
    each class weighing the same.

    The render has few distinct colours, and the residual changes little with the
    gamma (by 7 % from 0.4 to 2.2 on the SRV-1 images), so the gamma is held in
    ``GAMMA_RANGE`` and pulled weakly toward 1 (``GAMMA_PRIOR_DN`` of residual per
    unit, each class weighing 1).

    No colour of the render may need the clip at 0 after the mix (a penalty of
    ``NO_CLIP_WEIGHT`` per unit below 0): a free fit makes the red channel
    ``2.3 R - 1.3 B``, which clips the render's blue-and-white edge pixels to a
    saturated cyan that the real camera never shows and that palettes call green."""
    counts = np.bincount(samples.cls, minlength=len(CLASSES)).astype(float)
    w = 1.0 / np.sqrt(np.maximum(counts[samples.cls], 1.0))
    vig = np.asarray(vignette, float)

    lensed = _lensed(samples.clean, samples.rho, vig)

    def residuals(p: np.ndarray) -> np.ndarray:
        mixed = _mixed(p, lensed)
        d = _encoded(mixed, p[0]) - samples.real
        unclipped = NO_CLIP_WEIGHT * np.minimum(mixed, 0.0).ravel()
        return np.r_[(d * w[:, None]).ravel(), GAMMA_PRIOR_DN * (p[0] - 1.0), unclipped]

    p0 = np.r_[1.0, 0.6 * np.eye(3).ravel(), np.zeros(3)]  # unsaturated: every gradient alive
    lo = np.r_[GAMMA_RANGE[0], np.full(9, -5.0), np.zeros(3)]
    hi = np.r_[GAMMA_RANGE[1], np.full(9, 5.0), np.full(3, BLACK_MAX)]
    sol = least_squares(residuals, p0, bounds=(lo, hi), x_scale="jac")
    p = np.r_[sol.x, vig]
    d = _response(p, samples.clean, samples.rho) - samples.real
    rms = {
        f"colour_{name}_dn": float(np.sqrt(np.mean(d[samples.cls == k] ** 2)))
        for k, name in enumerate(CLASSES)
        if (samples.cls == k).any()
    }
    return p, rms


def _with_light(model: SensorModel, p: np.ndarray) -> SensorModel:
    a = p[1:10].reshape(3, 3)
    wb = a.sum(axis=1)
    if not (wb > 0).all():
        raise ValueError(f"the fitted colour matrix has a channel with no gain: {a.tolist()}")
    m = a / wb[:, None]
    return replace(
        model,
        gamma=float(p[0]),
        matrix=tuple(tuple(float(x) for x in row) for row in m),  # type: ignore[arg-type]
        white_balance=tuple(float(x) for x in wb),  # type: ignore[arg-type]
        black=tuple(float(x) for x in p[10:13]),  # type: ignore[arg-type]
        vignette=(float(p[13]), float(p[14])),
    )


def _modelled(model: SensorModel, clean: Sequence[GridView], seed: int) -> list[np.ndarray]:
    return [model.apply(v.image, np.random.default_rng(seed)) for v in clean]


def _mean_stats(images: Sequence[np.ndarray], regions: Sequence[np.ndarray]) -> np.ndarray:
    """Mean over images of ``(dark noise, bright noise, sharpness across, sharpness down,
    blockiness)``."""
    rows = [
        (*flat_noise(im), *sharpness(im, reg), blockiness(im))
        for im, reg in zip(images, regions, strict=True)
    ]
    return np.nanmean(np.array(rows, float), axis=0)


def fit_noise_blur(
    model: SensorModel, real: Sequence[GridView], clean: Sequence[GridView], *, seed: int = 0
) -> tuple[SensorModel, np.ndarray, np.ndarray]:
    """Noise and blur such that the modelled renders' flat-region noise and sharpness match
    the real images'; ``(model, real stats, modelled stats)`` (see :func:`_mean_stats`)."""
    target = _mean_stats([v.image for v in real], [v.grid for v in real])
    dark_dn = 255.0 * float(np.mean(model.black)) ** (1.0 / model.gamma)
    for _ in range(3):
        for _ in range(3):
            got = _mean_stats(_modelled(model, clean, seed), [v.grid for v in clean])
            sd = max(model.read_dn, 0.3) * target[0] / max(got[0], 1e-3)
            bright_level = 150.0
            sb = np.sqrt(model.read_dn**2 + model.shot_dn * bright_level)
            sb = max(sb, 0.3) * target[1] / max(got[1], 1e-3)
            shot = max(sb**2 - sd**2, 0.0) / (bright_level - dark_dn)
            model = replace(model, read_dn=float(sd), shot_dn=float(shot))
        model = _best_blur(model, clean, target[2:4], seed)
    got = _mean_stats(_modelled(model, clean, seed), [v.grid for v in clean])
    return model, target, got


def _best_blur(
    model: SensorModel, clean: Sequence[GridView], target: np.ndarray, seed: int
) -> SensorModel:
    """The model with the blur across and down (reference px, in steps of 0.05) whose
    modelled sharpness along each axis is nearest ``target`` (across, down): each axis
    searched in turn, the other held, twice over."""
    sigmas = np.arange(0.0, 1.51, 0.05)
    regions = [v.grid for v in clean]
    by = model.blur_px if model.blur_y_px is None else model.blur_y_px
    bx = model.blur_px
    for _ in range(2):
        for k in (0, 1):
            errs = []
            for s in sigmas:
                trial = (float(s), by) if k == 0 else (bx, float(s))
                m = replace(model, blur_px=trial[0], blur_y_px=trial[1])
                errs.append(abs(_mean_stats(_modelled(m, clean, seed), regions)[2 + k] - target[k]))
            best = float(sigmas[int(np.argmin(errs))])
            bx, by = (best, by) if k == 0 else (bx, best)
    return replace(model, blur_px=bx, blur_y_px=by)


def fit_circle(real: Sequence[GridView]) -> tuple[list[tuple[float, float, float]], dict]:
    """Each real view's image circle (native px) and their mean at the reference size."""
    found = [image_circle(v.image) for v in real]
    scale = [REFERENCE_SIZE[0] / v.image.shape[1] for v in real]
    ref = np.array(
        [
            [(c[0] + 0.5) * s - 0.5, (c[1] + 0.5) * s - 0.5, c[2] * s, c[3] * s, c[4] * s]
            for c, s in zip(found, scale, strict=True)
        ]
    )
    mean = ref.mean(axis=0)
    out = {
        "centre_px": (float(mean[0]), float(mean[1])),
        "radius_px": float(mean[2]),
        "edge_px": float(mean[3]),
        "circle_rms_px": float(np.sqrt(np.mean(ref[:, 4] ** 2))),
        "circle_centre_spread_px": float(np.hypot(*ref[:, :2].std(axis=0))),
        "circle_radius_spread_px": float(ref[:, 2].std()),
    }
    return [(c[0], c[1], c[2]) for c in found], out


def circle_in_render(
    circles: Sequence[tuple[float, float, float]],
    real_cameras: Sequence[FisheyeCamera],
    render_camera: FisheyeCamera,
) -> tuple[tuple[float, float], float, np.ndarray]:
    """The real image circles carried into the render's lens: ``(centre_px, radius_px,
    edge angles)``, the centre and radius at the reference size, the angles in radians.

    The circle is where the lens stops seeing: a ray at an angle from the optical
    axis.  Each real circle's edge angle comes from that robot's calibrated camera,
    and the render's camera puts the mean angle at its radius, around its own
    principal point moved by the mean offset of the real circles' centres from
    their principal points (in the render's focal lengths).
    """
    angles, offsets = [], []
    for (cx, cy, r), cam in zip(circles, real_cameras, strict=True):
        th = np.linspace(0.0, cam.theta_max_rad, 4000)
        angles.append(float(np.interp(r, cam.f_px * cam.rho(th), th)))
        offsets.append(((cx - cam.cx_px) / cam.f_px, (cy - cam.cy_px) / cam.f_px))
    rc = render_camera
    s = REFERENCE_SIZE[0] / rc.image_size[0]
    off = np.mean(offsets, axis=0) * rc.f_px
    centre = ((rc.cx_px + off[0] + 0.5) * s - 0.5, (rc.cy_px + off[1] + 0.5) * s - 0.5)
    radius = float(rc.f_px * rc.rho(np.array([np.mean(angles)]))[0]) * s
    return (float(centre[0]), float(centre[1])), radius, np.array(angles)


def fit_sensor(
    real: Sequence[GridView],
    clean: Sequence[GridView],
    jpeg_files: Sequence[bytes],
    *,
    cameras: tuple[Sequence[FisheyeCamera], FisheyeCamera] | None = None,
    name: str = "srv1",
    seed: int = 0,
) -> SensorFit:
    """Fit a sensor model to real grid views against clean renders of the same scene.

    ``real[i]`` and ``clean[i]`` are the same scene (the clean renders may be one
    render repeated); ``jpeg_files`` are the real images' files, whose tables give
    the JPEG quality.  The module docstring says what each stage is fitted to.
    Where the real and rendered cameras differ, ``cameras`` gives them (the real
    views' calibrated cameras, the render's) and the image circle is carried into
    the render's lens by angle (:func:`circle_in_render`); without them the circle
    is the real images' own.
    """
    circles, circle = fit_circle(real)
    if cameras is not None:
        centre, radius, angles = circle_in_render(circles, *cameras)
        circle = {**circle, "centre_px": centre, "radius_px": radius}
        circle["circle_edge_angle_deg"] = float(np.degrees(angles.mean()))
        circle["circle_edge_angle_spread_deg"] = float(np.degrees(angles.std()))
    samples = [_view_samples(r, c, k) for r, c, k in zip(real, clean, circles, strict=True)]
    both = _Samples(*(np.concatenate([getattr(s, f) for s in samples]) for f in _FIELDS))
    p, rms = fit_light(both, fit_vignette(both))
    quality = int(np.median([jpeg_quality_of(d) for d in jpeg_files]))
    samplings = sorted({jpeg_sampling_of(d) for d in jpeg_files})
    if len(samplings) != 1:
        raise ValueError(f"the real images' JPEG chroma samplings differ: {samplings}")
    model = SensorModel(
        name=name,
        reference_size=REFERENCE_SIZE,
        centre_px=circle["centre_px"],
        radius_px=circle["radius_px"],
        edge_px=circle["edge_px"],
        jpeg_quality=quality,
        jpeg_sampling=samplings[0],
        blur_px=0.5,
    )
    model = _with_light(model, p)
    model, target, got = fit_noise_blur(model, real, clean, seed=seed)
    residuals = {
        **{k: v for k, v in circle.items() if k.startswith("circle")},
        **rms,
        "noise_dark_real_dn": target[0],
        "noise_dark_model_dn": got[0],
        "noise_bright_real_dn": target[1],
        "noise_bright_model_dn": got[1],
        "sharpness_u_real": target[2],
        "sharpness_u_model": got[2],
        "sharpness_v_real": target[3],
        "sharpness_v_model": got[3],
        "blockiness_real": target[4],
        "blockiness_model": got[4],
    }
    return SensorFit(model, {k: float(v) for k, v in residuals.items()})


_FIELDS = ("clean", "real", "rho", "cls")


def _real_camera(folder: Path, image_size: tuple[int, int]) -> FisheyeCamera:
    """A robot's camera, fitted to its clicked points (``visionmap.calibration``'s model)."""
    tag = f"{image_size[0]}x{image_size[1]}"
    uv, xy = C.load_clicks(folder / f"phase1_{tag}.csv", image_size=image_size)
    return C.fit_camera(uv, xy, image_size=image_size).camera


def fit_srv1(
    data_dir: Path,
    *,
    robots: Sequence[int] = ROBOTS,
    image_size: tuple[int, int] = FIT_SIZE,
    noise_sizes: Sequence[tuple[int, int]] = (),
) -> tuple[SensorFit, list[GridView], GridView]:
    """Fit the SRV-1 model to the stored grid images of ``robots`` under ``data_dir``.

    The lens and the light are fitted at ``image_size``; the noise and the blur
    also at each of ``noise_sizes``, which the model lists in its ``sizes``
    (the residuals there are named with the size: ``noise_dark_real_dn_160x120``).
    Returns the fit, the real views and the clean render at ``image_size``.
    """
    from platforms.pybullet_sim.sim import SIM_CAMERA

    views = [real_view(data_dir / f"robot{r}", image_size) for r in robots]
    clean = sim_view(image_size)
    cams = [_real_camera(data_dir / f"robot{r}", image_size) for r in robots]
    fit = fit_sensor(
        [v for v, _ in views],
        [clean] * len(views),
        [d for _, d in views],
        cameras=(cams, SIM_CAMERA.scaled(image_size)),
    )
    sizes, residuals = [], dict(fit.residuals)
    for size in noise_sizes:
        real = [real_view(data_dir / f"robot{r}", size)[0] for r in robots]
        at = fit_noise_blur(fit.model, real, [sim_view(size)] * len(real))
        s = size[0] / REFERENCE_SIZE[0]
        by = at[0].blur_px if at[0].blur_y_px is None else at[0].blur_y_px
        sizes.append(SizeNoise(size, at[0].read_dn, at[0].shot_dn, at[0].blur_px * s, by * s))
        tag = f"{size[0]}x{size[1]}"
        for k, (want, got) in enumerate(zip(at[1], at[2], strict=True)):
            name = ("noise_dark", "noise_bright", "sharpness_u", "sharpness_v", "blockiness")[k]
            unit = "_dn" if k < 2 else ""
            residuals[f"{name}_real{unit}_{tag}"] = float(want)
            residuals[f"{name}_model{unit}_{tag}"] = float(got)
    model = replace(fit.model, sizes=tuple(sizes))
    return SensorFit(model, residuals), [v for v, _ in views], clean


def _caption(fit: SensorFit) -> str:
    r = fit.residuals
    colours = ", ".join(f"{k} {r[f'colour_{k}_dn']:.1f}" for k in CLASSES if f"colour_{k}_dn" in r)
    return (
        f"colour RMS (DN): {colours}.  Image circle: RMS {r['circle_rms_px']:.2f} px, "
        f"centres spread {r['circle_centre_spread_px']:.1f} px over the robots (at 160x120)"
        + (
            f", edge at {r['circle_edge_angle_deg']:.1f} +- "
            f"{r['circle_edge_angle_spread_deg']:.1f} deg from the axis.\n"
            if "circle_edge_angle_deg" in r
            else ".\n"
        )
        + f"Flat-region noise (DN) real/modelled: dark {r['noise_dark_real_dn']:.2f}/"
        f"{r['noise_dark_model_dn']:.2f}, bright {r['noise_bright_real_dn']:.2f}/"
        f"{r['noise_bright_model_dn']:.2f}; sharpness across {r['sharpness_u_real']:.3f}/"
        f"{r['sharpness_u_model']:.3f}, down {r['sharpness_v_real']:.3f}/"
        f"{r['sharpness_v_model']:.3f}; blockiness {r['blockiness_real']:.3f}/"
        f"{r['blockiness_model']:.3f}; JPEG quality {fit.model.jpeg_quality}, "
        f"{fit.model.jpeg_sampling}."
        + "".join(_size_caption(r, n.image_size) for n in fit.model.sizes)
    )


def _size_caption(r: dict[str, float], size: tuple[int, int]) -> str:
    t = f"{size[0]}x{size[1]}"
    return (
        f"\nAt {t}, real/modelled: noise dark {r[f'noise_dark_real_dn_{t}']:.2f}/"
        f"{r[f'noise_dark_model_dn_{t}']:.2f}, bright {r[f'noise_bright_real_dn_{t}']:.2f}/"
        f"{r[f'noise_bright_model_dn_{t}']:.2f} DN; sharpness across "
        f"{r[f'sharpness_u_real_{t}']:.3f}/{r[f'sharpness_u_model_{t}']:.3f}, down "
        f"{r[f'sharpness_v_real_{t}']:.3f}/{r[f'sharpness_v_model_{t}']:.3f}; blockiness "
        f"{r[f'blockiness_real_{t}']:.3f}/"
        f"{r[f'blockiness_model_{t}']:.3f}."
    )


def write_figure(
    path: Path, fit: SensorFit, real: Sequence[GridView], clean: GridView, robots: Sequence[int]
) -> None:
    """The side-by-side figure: per robot, real | clean render | modelled render."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(real), 3, figsize=(9.6, 2.55 * len(real) + 0.9), squeeze=False)
    modelled = fit.model.apply(clean.image, np.random.default_rng(0))
    for i, (view, robot) in enumerate(zip(real, robots, strict=True)):
        for j, (im, title) in enumerate(
            ((view.image, f"robot {robot}"), (clean.image, "clean render"), (modelled, "modelled"))
        ):
            axes[i, j].imshow(im[:, :, ::-1], interpolation="nearest")
            axes[i, j].set_title(title, fontsize=9)
            axes[i, j].axis("off")
    fig.text(0.01, 0.01, _caption(fit), fontsize=7, va="bottom", wrap=True)
    fig.tight_layout(rect=(0, 0.1, 1, 1))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80, metadata={"Software": None})
    plt.close(fig)


DESCRIPTION = (
    "Fit the SRV-1 sensor model to the stored grid images of robots 113-115 against the "
    "simulator's render of the same grid, and write the model's YAML and a side-by-side "
    "figure (real | clean render | modelled render)."
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The fit's options, for :func:`main` and for ``cachecons fit-sensor``."""
    p.add_argument(
        "--data",
        type=Path,
        default=Path("../shared/srv1_data"),
        metavar="DIR",
        help="the real SRV-1 data, read in place (default: %(default)s)",
    )
    p.add_argument(
        "--yaml",
        type=Path,
        default=Path("calib_data/sensors/srv1.yaml"),
        metavar="PATH",
        help="where the model goes (default: %(default)s)",
    )
    p.add_argument(
        "--figure",
        type=Path,
        default=Path("docs/camera_srv1.png"),
        metavar="PATH",
        help="where the figure goes (default: %(default)s)",
    )
    p.add_argument(
        "--robots",
        type=int,
        nargs="+",
        default=list(ROBOTS),
        metavar="N",
        help="the robots whose folders (DIR/robotN/) hold the grid images, clicks and gripper "
        "masks (default: %(default)s)",
    )
    p.add_argument("--name", default="srv1", help="the model's name (default: %(default)s)")


def main(argv: Sequence[str] | None = None) -> int:
    """Fit the SRV-1 sensor model and write its YAML and figure (see ``--help``)."""
    p = argparse.ArgumentParser(prog="sensor-fit", description=DESCRIPTION)
    add_arguments(p)
    return run(p.parse_args(argv), p)


def run(args: argparse.Namespace, p: argparse.ArgumentParser) -> int:
    """Fit with the options parsed by ``p`` (which reports a bad one) and write the outputs."""
    robots = tuple(args.robots)
    for r in robots:
        if not (args.data / f"robot{r}").is_dir():
            p.error(f"no camera data at {args.data} (robot{r}/ missing)")
    fit, real, clean = fit_srv1(args.data, robots=robots, noise_sizes=SIZES)
    fit = SensorFit(replace(fit.model, name=args.name), fit.residuals)
    text = fit.model.to_yaml(
        description=f"The {args.name} camera, fitted by tools.calibration.sensor_fit to the "
        f"grid images of robots {', '.join(map(str, robots))} at {FIT_SIZE[0]}x{FIT_SIZE[1]} "
        "against the simulator's render of the same grid.",
        residuals=fit.residuals,
    )
    args.yaml.parent.mkdir(parents=True, exist_ok=True)
    C.write_file_atomic(args.yaml, text.encode())
    write_figure(args.figure, fit, real, clean, robots)
    print(_caption(fit))
    print(f"model: {args.yaml}\nfigure: {args.figure}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
