"""A camera sensor model: what a real camera does to the image the renderer forms.

The rendered camera draws a clean, schematic view.  A real SRV-1 frame differs
from it in five ways, each modelled by one small, pure stage, applied in this
order to a rendered BGR image:

``lens``
    the vignette, a gain ``1 + a rho^2 + b rho^4`` falling off with ``rho``, the
    distance from the image circle's centre over its radius, and the fisheye's
    black border: a soft-edged circle (``edge_px`` wide) outside which no light
    arrives;
``light``
    the colour response: the image is decoded with ``gamma``
    (``lin = (x / 255) ** gamma``), mixed by a 3x3 ``matrix`` whose rows sum to
    1, scaled per channel by the ``white_balance`` gains, lifted by the
    ``black`` level (linear, 0..1) and encoded again with ``1 / gamma``;
``noise``
    shot and read noise: Gaussian, independent per pixel and channel, of
    variance ``read_dn**2 + shot_dn * level`` in digital numbers (DN, 0..255)
    at the pixel's level, drawn from the ``numpy.random.Generator`` passed in;
``blur``
    a Gaussian of ``blur_px`` across the image (u) and ``blur_y_px`` down it (v;
    ``blur_px`` if not given): the optics, the sensor's demosaicing and its
    scaler.  The SRV-1's images are softer across than down (the fit measures the
    sharpness along each axis), so one sigma would blur its rows into each other;
``jpeg``
    encoding and decoding at the firmware's JPEG ``quality`` and chroma
    ``sampling`` (``4:2:2`` halves the colour's horizontal resolution, as the
    SRV-1's firmware does; ``4:2:0`` both ways; ``4:4:4`` keeps it) with OpenCV.

Channels are in BGR order throughout, as OpenCV's images are.  Lengths in
pixels (the circle's centre and radius, its edge, the blur) are given at the
model's ``reference_size`` and scale with the image's width, as a palette's
radii do; the vignette is in units of the circle's radius, and the colour
response and the JPEG quality are the same at every size.  The noise (per
pixel, in DN) and the blur are not a matter of scale: a camera makes its
smaller images by binning or resampling its sensor's, which changes the noise
and changes the blur, so they are fitted at each size the camera gives and
listed under ``sizes`` (the blur there in that size's own pixels); at a size
not listed, the ``noise`` and ``blur`` sections hold (the blur scaled by width).

A model is read from YAML (``calib_data/sensors/srv1.yaml``, made by
``tools.calibration.sensor_fit`` from the real robots' grid images)::

    format: cachecons-sensor/1
    name: srv1
    reference_size: [160, 120]
    lens: {centre_px: [80.0, 60.0], radius_px: 78.0, edge_px: 1.5, vignette: [-0.3, 0.0]}
    light:
      matrix: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
      white_balance: [1, 1, 1]
      black: [0.0, 0.0, 0.0]
      gamma: 1.0
    noise: {read_dn: 1.0, shot_dn: 0.02}
    blur: {sigma_px: 0.5, sigma_y_px: 0.3}
    jpeg: {quality: 95, sampling: "4:2:2"}
    sizes:
      - {size: [320, 240], read_dn: 2.0, shot_dn: 0.03, blur_px: 0.6, blur_y_px: 0.4}

The same image and the same generator state give the same output, bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from statistics import NormalDist
from typing import Annotated, Any, ClassVar, Literal

import cv2
import numpy as np
import yaml
from pydantic import Field, field_validator

from visionmap.errors import InputError
from visionmap.schema import SayKind, Schema, parse
from visionmap.textfile import read_yaml_file

FORMAT = "cachecons-sensor/1"
"""The ``format`` a sensor file names."""


class SensorError(InputError):
    """A sensor model file is malformed; the message names the file and the field."""


# --- the stages --------------------------------------------------------------------------


def lens_gain(
    image_size: tuple[int, int],
    *,
    centre_px: tuple[float, float],
    radius_px: float,
    edge_px: float,
    vignette: tuple[float, float],
) -> np.ndarray:
    """The lens's gain per pixel, ``(H, W) float32``: vignette inside the circle, 0 outside.

    ``rho`` is a pixel's distance from ``centre_px`` over ``radius_px``; the
    vignette is ``1 + a rho^2 + b rho^4`` for ``vignette = (a, b)``, and the
    circle's edge falls from 1 to 0 linearly over ``edge_px`` centred on the radius.

    Examples
    --------
    >>> g = lens_gain((9, 9), centre_px=(4, 4), radius_px=4, edge_px=1, vignette=(-0.5, 0))
    >>> float(g[4, 4]), float(g[4, 0]), float(g[0, 0])
    (1.0, 0.25, 0.0)
    """
    w, h = image_size
    if not (radius_px > 0 and edge_px >= 0):
        raise ValueError(f"radius_px must be > 0 and edge_px >= 0, got {radius_px}, {edge_px}")
    u = np.arange(w, dtype=np.float64) - centre_px[0]
    v = np.arange(h, dtype=np.float64) - centre_px[1]
    d = np.hypot(u[None, :], v[:, None])
    rho2 = (d / radius_px) ** 2
    a, b = vignette
    gain = 1.0 + a * rho2 + b * rho2 * rho2
    if edge_px > 0:
        inside = np.clip((radius_px - d) / edge_px + 0.5, 0.0, 1.0)
    else:
        inside = (d <= radius_px).astype(np.float64)
    return (np.clip(gain, 0.0, None) * inside).astype(np.float32)


def lens(image: np.ndarray, *, gain: np.ndarray) -> np.ndarray:
    """``image (H, W, 3)`` times the lens's ``gain (H, W)`` (see :func:`lens_gain`), float32."""
    return image.astype(np.float32) * gain[:, :, None]


def _mix(
    matrix: np.ndarray,
    white_balance: tuple[float, float, float],
    black: tuple[float, float, float],
    gamma: float,
) -> np.ndarray:
    """:func:`light`'s ``(3, 4)`` transform, the white-balanced matrix beside the black
    level; refuse a gamma that is not positive."""
    if not gamma > 0:
        raise ValueError(f"gamma must be > 0, got {gamma}")
    a = np.asarray(white_balance, np.float64)[:, None] * np.asarray(matrix, np.float64)
    return np.c_[a, np.asarray(black, np.float64)]


def light(
    image: np.ndarray,
    *,
    matrix: np.ndarray,
    white_balance: tuple[float, float, float],
    black: tuple[float, float, float],
    gamma: float,
) -> np.ndarray:
    """The colour response: ``255 * (wb * (M @ (x/255)**gamma) + black) ** (1/gamma)``.

    ``image (H, W, 3)`` holds BGR values in 0..255 (any dtype); the result is
    float32 in 0..255.  ``matrix (3, 3)`` mixes the decoded channels (row ``i``
    makes output channel ``i``), ``white_balance`` scales them and ``black``
    (linear, 0..1) is the level no light gives.
    """
    mix = _mix(matrix, white_balance, black, gamma)
    x = np.asarray(image, np.float32) * np.float32(1.0 / 255.0)
    # OpenCV's pow and transform: the same arithmetic as numpy's, several times faster.
    lin = cv2.pow(np.clip(x, 0.0, 1.0), float(gamma))
    y = cv2.transform(lin, mix)
    return cv2.pow(np.clip(y, 0.0, 1.0), 1.0 / float(gamma)) * np.float32(255.0)


@dataclass(frozen=True)
class FramePlan:
    """What :func:`lens_light_u8` needs at one image size, made once per size
    (:meth:`SensorModel.plan`)."""

    decode: np.ndarray
    """``(256,) float32``: ``(k / 255) ** gamma``."""
    gain_gamma: np.ndarray
    """``(H, W, 3) float32``: the lens's gain raised to ``gamma``, per channel."""
    gain_above_one: bool
    """Whether the gain exceeds 1 anywhere (so that the decoded level needs its clip)."""
    mix: np.ndarray
    """``(3, 4)``: the white-balanced matrix beside the black level."""
    inv_gamma: float


def frame_plan(
    gain: np.ndarray,
    *,
    matrix: np.ndarray,
    white_balance: tuple[float, float, float],
    black: tuple[float, float, float],
    gamma: float,
) -> FramePlan:
    """The :class:`FramePlan` of a lens ``gain (H, W)`` and :func:`light`'s parameters."""
    mix = _mix(matrix, white_balance, black, gamma)
    g = np.power(np.asarray(gain, np.float64), gamma).astype(np.float32)
    return FramePlan(
        decode=np.power(np.arange(256) / 255.0, gamma).astype(np.float32),
        gain_gamma=np.ascontiguousarray(np.repeat(g[:, :, None], 3, axis=2)),
        gain_above_one=bool(np.max(gain) > 1.0),
        mix=mix,
        inv_gamma=1.0 / float(gamma),
    )


def lens_light_u8(image: np.ndarray, plan: FramePlan) -> np.ndarray:
    """:func:`lens` then :func:`light` on a ``uint8`` image, in one pass; float32 0..255.

    Why: these two stages were half the model's cost per frame.  For a gain
    ``g >= 0``, ``clip(x g / 255, 0, 1) ** gamma == min((x / 255) ** gamma * g ** gamma, 1)``,
    so the decode is a 256-entry table on the render's bytes and the gain is raised
    to ``gamma`` once per image size (:class:`FramePlan`); the mix, the black level
    and the encode are :func:`light`'s.  ``tests/test_sensor.py`` holds it to
    ``light(lens(image))``.
    """
    lin = cv2.multiply(cv2.LUT(image, plan.decode), plan.gain_gamma)
    if plan.gain_above_one:
        np.minimum(lin, 1.0, out=lin)
    y = cv2.transform(lin, plan.mix)
    np.clip(y, 0.0, 1.0, out=y)
    return cv2.pow(y, plan.inv_gamma) * np.float32(255.0)


def _unit_normal_quantiles(levels: int = 256) -> np.ndarray:
    """The standard normal's quantiles at ``(k + 0.5) / levels``, scaled to unit variance."""
    q = np.array([NormalDist().inv_cdf((k + 0.5) / levels) for k in range(levels)])
    return (q / q.std()).astype(np.float32)


NORMAL_QUANTILES = _unit_normal_quantiles()
"""The table :func:`standard_normal_bytes` draws from (256 float32 values)."""


def standard_normal_bytes(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """Normal noise of unit variance, ``shape`` float32: one random byte per value, read
    through the normal's 256 quantiles (:data:`NORMAL_QUANTILES`).

    Why: an image's worth of ``Generator.standard_normal`` was most of the model's
    cost per frame; random bytes and a table lookup cost about a fifth.  The draws
    are the normal's quantiles at 256 equally likely levels: the same variance, and
    no value beyond 2.9 standard deviations (0.4 % of a true normal's lie there, a
    few DN at the SRV-1's noise levels).
    """
    n = int(np.prod(shape))
    raw = np.frombuffer(rng.bytes(n), dtype=np.uint8).reshape(n, 1)
    return cv2.LUT(raw, NORMAL_QUANTILES).reshape(shape)


def noise(
    image: np.ndarray, rng: np.random.Generator, *, read_dn: float, shot_dn: float
) -> np.ndarray:
    """``image`` (0..255) plus Gaussian noise of variance ``read_dn**2 + shot_dn * level``.

    The noise is drawn from ``rng`` (:func:`standard_normal_bytes`, one value per
    pixel and channel); no other random state is used.
    """
    if read_dn < 0 or shot_dn < 0:
        raise ValueError(f"read_dn and shot_dn must be >= 0, got {read_dn}, {shot_dn}")
    x = np.asarray(image, np.float32)
    if read_dn == 0 and shot_dn == 0:
        return x.copy()
    # One channel of H x (W * channels): OpenCV applies a scalar to every value then.
    level = x.reshape(x.shape[0], -1)
    var = cv2.addWeighted(cv2.max(level, 0.0), float(shot_dn), level, 0.0, read_dn * read_dn)
    z = standard_normal_bytes(rng, level.shape)
    return cv2.add(level, cv2.multiply(cv2.sqrt(var), z)).reshape(x.shape)


def blur(image: np.ndarray, *, sigma_px: float, sigma_y_px: float | None = None) -> np.ndarray:
    """``image`` smoothed by a Gaussian of ``sigma_px`` across and ``sigma_y_px`` down
    (``sigma_px`` if None; 0: unchanged along that axis), float32."""
    sy = sigma_px if sigma_y_px is None else sigma_y_px
    if sigma_px < 0 or sy < 0:
        raise ValueError(f"sigma_px and sigma_y_px must be >= 0, got {sigma_px}, {sy}")
    x = np.asarray(image, np.float32)
    if sigma_px == 0 and sy == 0:
        return x
    kx = 2 * int(np.ceil(3.0 * sigma_px)) + 1
    ky = 2 * int(np.ceil(3.0 * sy)) + 1
    # A 1-tap kernel leaves its axis unchanged whatever the sigma OpenCV gives it.
    return cv2.GaussianBlur(x, (kx, ky), sigma_px, sigmaY=sy, borderType=cv2.BORDER_REFLECT)


JPEG_SAMPLINGS = {
    "4:4:4": cv2.IMWRITE_JPEG_SAMPLING_FACTOR_444,
    "4:2:2": cv2.IMWRITE_JPEG_SAMPLING_FACTOR_422,
    "4:2:0": cv2.IMWRITE_JPEG_SAMPLING_FACTOR_420,
}
"""The chroma samplings :func:`jpeg` writes, by name."""


def jpeg(image: np.ndarray, *, quality: int, sampling: str = "4:2:0") -> np.ndarray:
    """``image`` rounded to uint8, JPEG-encoded at ``quality`` (1..100) with the chroma
    ``sampling`` (a key of ``JPEG_SAMPLINGS``) and decoded."""
    if not (isinstance(quality, int | np.integer) and 1 <= quality <= 100):
        raise ValueError(f"quality must be an integer in 1..100, got {quality!r}")
    if sampling not in JPEG_SAMPLINGS:
        raise ValueError(f"sampling must be one of {', '.join(JPEG_SAMPLINGS)}, got {sampling!r}")
    x = np.clip(np.rint(np.asarray(image, np.float32)), 0, 255).astype(np.uint8)
    options = [cv2.IMWRITE_JPEG_QUALITY, int(quality)]
    options += [cv2.IMWRITE_JPEG_SAMPLING_FACTOR, JPEG_SAMPLINGS[sampling]]
    ok, data = cv2.imencode(".jpg", x, options)
    if not ok:
        raise ValueError("could not JPEG-encode the image")
    return cv2.imdecode(data, cv2.IMREAD_COLOR)


# --- the model ---------------------------------------------------------------------------

RANDOMISATION_SD: dict[str, tuple[float, ...]] = {
    "centre_px": (0.10, 0.51),
    "radius_px": (0.27,),
    "edge_px": (0.41,),
    "vignette_edge": (0.030,),
    "gamma": (0.26,),
    "log_white_balance": (0.042, 0.080, 0.068),
    "black": (0.0016, 0.0083, 0.0061),
    "read_rel": (0.11,),
    "shot_rel": (0.71,),
    "blur_px": (0.041,),
    "jpeg_quality": (3.0,),
}
"""The standard deviation of each parameter at ``spread = 1`` (see
:meth:`SensorModel.randomised`): the spread of the SRV-1 model fitted to each of
robots 113, 114 and 115 alone (lengths in pixels at 160x120), except the JPEG
quality, which the three robots' firmware sets alike (94) and which is given 3."""

_SQRT3 = float(np.sqrt(3.0))
_DRAWS = sum(len(v) for v in RANDOMISATION_SD.values())


@dataclass(frozen=True)
class SizeNoise:
    """The noise and blur fitted at one image size (the blur in its own pixels: across,
    and down, ``blur_y_px``, which is ``blur_px`` when None)."""

    image_size: tuple[int, int]
    read_dn: float
    shot_dn: float
    blur_px: float
    blur_y_px: float | None = None


@dataclass(frozen=True)
class SensorModel:
    """One camera's sensor model; the module docstring says what each field does.

    Attributes
    ----------
    name : str
    reference_size : (int, int)
        The image size the pixel lengths are given at.
    centre_px : (float, float)
    radius_px, edge_px : float
    vignette : (float, float)
    matrix : ((float, float, float), ...)
        3x3, BGR; rows sum to 1.
    white_balance, black : (float, float, float)
    gamma : float
    read_dn, shot_dn : float
    blur_px, blur_y_px : float
        Across and down (``blur_y_px`` None: as ``blur_px``), at the reference size;
        used at sizes ``sizes`` does not list.
    jpeg_quality : int
    jpeg_sampling : str
        ``4:4:4``, ``4:2:2`` or ``4:2:0``.
    sizes : tuple of SizeNoise
        The noise and blur at each size they were fitted at.
    """

    name: str
    reference_size: tuple[int, int] = (160, 120)
    centre_px: tuple[float, float] = (79.5, 59.5)
    radius_px: float = 80.0
    edge_px: float = 1.0
    vignette: tuple[float, float] = (0.0, 0.0)
    matrix: tuple[tuple[float, float, float], ...] = ((1, 0, 0), (0, 1, 0), (0, 0, 1))
    white_balance: tuple[float, float, float] = (1.0, 1.0, 1.0)
    black: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gamma: float = 1.0
    read_dn: float = 0.0
    shot_dn: float = 0.0
    blur_px: float = 0.0
    blur_y_px: float | None = None
    jpeg_quality: int = 95
    jpeg_sampling: str = "4:2:0"
    sizes: tuple[SizeNoise, ...] = ()
    _gains: dict = field(default_factory=dict, init=False, repr=False, compare=False)
    _plans: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def scale(self, image_size: tuple[int, int]) -> float:
        """The factor from the reference size to ``image_size`` (by width)."""
        return image_size[0] / self.reference_size[0]

    def gain(self, image_size: tuple[int, int]) -> np.ndarray:
        """The lens's gain at ``image_size`` (:func:`lens_gain`), computed once per size."""
        key = (int(image_size[0]), int(image_size[1]))
        if key not in self._gains:
            s = self.scale(key)
            g = lens_gain(
                key,
                centre_px=(
                    (self.centre_px[0] + 0.5) * s - 0.5,
                    (self.centre_px[1] + 0.5) * s - 0.5,
                ),
                radius_px=self.radius_px * s,
                edge_px=self.edge_px * s,
                vignette=self.vignette,
            )
            g.setflags(write=False)
            self._gains[key] = g
        return self._gains[key]

    def noise_at(self, image_size: tuple[int, int]) -> SizeNoise:
        """The noise and blur at ``image_size``: its entry in ``sizes``, else the defaults."""
        for n in self.sizes:
            if n.image_size == tuple(image_size):
                return n
        s = self.scale(image_size)
        by = None if self.blur_y_px is None else self.blur_y_px * s
        return SizeNoise(tuple(image_size), self.read_dn, self.shot_dn, self.blur_px * s, by)  # type: ignore[arg-type]

    def plan(self, image_size: tuple[int, int]) -> FramePlan:
        """The lens and the light at ``image_size`` (:func:`frame_plan`), made once per size."""
        key = (int(image_size[0]), int(image_size[1]))
        if key not in self._plans:
            self._plans[key] = frame_plan(
                self.gain(key),
                matrix=np.asarray(self.matrix),
                white_balance=self.white_balance,
                black=self.black,
                gamma=self.gamma,
            )
        return self._plans[key]

    def apply(self, image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """``image (H, W, 3) uint8`` BGR as this camera would see it: lens, light,
        noise, blur, JPEG; ``(H, W, 3) uint8``.

        The lens and the light run fused (:func:`lens_light_u8`); the stages'
        own functions are its oracle.
        """
        if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
            raise ValueError(
                f"image must be (H, W, 3) uint8 BGR, got shape {image.shape} {image.dtype}"
            )
        h, w = image.shape[:2]
        x = lens_light_u8(np.ascontiguousarray(image), self.plan((w, h)))
        n = self.noise_at((w, h))
        x = noise(x, rng, read_dn=n.read_dn, shot_dn=n.shot_dn)
        x = blur(x, sigma_px=n.blur_px, sigma_y_px=n.blur_y_px)
        return jpeg(x, quality=self.jpeg_quality, sampling=self.jpeg_sampling)

    def randomised(self, rng: np.random.Generator, spread: float) -> SensorModel:
        """A model drawn around this one for domain randomisation; ``spread = 0`` gives self.

        Each parameter is drawn uniformly from a range centred on its value whose
        standard deviation is ``spread`` times its entry in ``RANDOMISATION_SD``
        (half-width ``sqrt(3) * spread * sd``).  At ``spread = 1`` each stage varies
        as the model fitted to robot 113, 114 or 115 alone does:

        - lens: the circle's centre by 0.10 px (u) and 0.51 px (v), its radius by
          0.27 px and its edge by 0.41 px (at 160x120); the vignette's gain at the
          circle's edge, ``1 + a + b``, by 0.030 (``a`` moves);
        - light: the gamma by 0.26; each white-balance gain by a factor
          ``exp(d)``, ``d`` of 0.042 (B), 0.080 (G), 0.068 (R); the black level
          by 0.0016, 0.0083, 0.0061.  The matrix is kept: fitted per robot it
          trades off against the gamma, and the white balance carries the cast;
        - noise: ``read_dn`` by 11 % and ``shot_dn`` by 71 % of their values;
        - blur: by 0.041 px, across and down alike (at 160x120, scaled by width at
          each size);
        - JPEG: the quality by 3 (the robots agree, at 94; 3 is a choice, not a
          measurement); the chroma sampling is kept.

        The same draws scale the noise and blur at every size in ``sizes``.  Draws
        are clipped to the values the sensor file allows (radius > 0, gains > 0,
        black in [0, 1), gamma in (0, 10], noise 0..255 DN, blur 0..100 px, quality
        1..100).
        Only ``rng`` is used: ``spread = 0`` draws nothing, any other spread the same
        number of draws whatever the model, so the same generator state gives the
        same model.
        """
        if not (np.isfinite(spread) and spread >= 0):
            raise ValueError(f"spread must be a finite number >= 0, got {spread!r}")
        if spread == 0:
            return self
        z = rng.uniform(-_SQRT3, _SQRT3, _DRAWS)
        d, i = {}, 0
        for key, sd in RANDOMISATION_SD.items():
            d[key] = z[i : i + len(sd)] * np.asarray(sd) * float(spread)
            i += len(sd)
        read = max(0.0, 1.0 + float(d["read_rel"][0]))
        shot = max(0.0, 1.0 + float(d["shot_rel"][0]))
        blur = float(d["blur_px"][0])

        def moved(b: float | None, s: float) -> float | None:
            return None if b is None else min(100.0, max(0.0, b + blur * s))

        def at(n: SizeNoise) -> SizeNoise:
            s = self.scale(n.image_size)
            return SizeNoise(
                n.image_size,
                min(255.0, n.read_dn * read),
                min(255.0, n.shot_dn * shot),
                float(moved(n.blur_px, s)),  # type: ignore[arg-type]
                moved(n.blur_y_px, s),
            )

        t3 = lambda a: (float(a[0]), float(a[1]), float(a[2]))  # noqa: E731
        return replace(
            self,
            centre_px=(
                float(self.centre_px[0] + d["centre_px"][0]),
                float(self.centre_px[1] + d["centre_px"][1]),
            ),
            radius_px=float(max(1e-3, self.radius_px + d["radius_px"][0])),
            edge_px=float(max(0.0, self.edge_px + d["edge_px"][0])),
            vignette=(self.vignette[0] + float(d["vignette_edge"][0]), self.vignette[1]),
            gamma=float(np.clip(self.gamma + d["gamma"][0], 0.05, 10.0)),
            white_balance=t3(np.asarray(self.white_balance) * np.exp(d["log_white_balance"])),
            black=t3(np.clip(np.asarray(self.black) + d["black"], 0.0, 0.999)),
            read_dn=min(255.0, self.read_dn * read),
            shot_dn=min(255.0, self.shot_dn * shot),
            blur_px=float(moved(self.blur_px, 1.0)),  # type: ignore[arg-type]
            blur_y_px=moved(self.blur_y_px, 1.0),
            jpeg_quality=int(np.clip(round(self.jpeg_quality + d["jpeg_quality"][0]), 1, 100)),
            sizes=tuple(at(n) for n in self.sizes),
        )

    def to_yaml(self, *, description: str = "", residuals: dict[str, float] | None = None) -> str:
        """The model as a sensor YAML file (``description`` and fit ``residuals`` kept in it)."""
        r = lambda x: round(float(x), 5)  # noqa: E731
        d: dict[str, Any] = {"format": FORMAT, "name": self.name}
        if description:
            d["description"] = description
        d["reference_size"] = list(self.reference_size)
        d["lens"] = {
            "centre_px": [r(x) for x in self.centre_px],
            "radius_px": r(self.radius_px),
            "edge_px": r(self.edge_px),
            "vignette": [r(x) for x in self.vignette],
        }
        d["light"] = {
            "matrix": [[r(x) for x in row] for row in self.matrix],
            "white_balance": [r(x) for x in self.white_balance],
            "black": [r(x) for x in self.black],
            "gamma": r(self.gamma),
        }
        d["noise"] = {"read_dn": r(self.read_dn), "shot_dn": r(self.shot_dn)}
        d["blur"] = {"sigma_px": r(self.blur_px)}
        if self.blur_y_px is not None:
            d["blur"]["sigma_y_px"] = r(self.blur_y_px)
        d["jpeg"] = {"quality": int(self.jpeg_quality), "sampling": self.jpeg_sampling}
        if self.sizes:
            d["sizes"] = [
                {
                    "size": list(n.image_size),
                    "read_dn": r(n.read_dn),
                    "shot_dn": r(n.shot_dn),
                    "blur_px": r(n.blur_px),
                    **({} if n.blur_y_px is None else {"blur_y_px": r(n.blur_y_px)}),
                }
                for n in self.sizes
            ]
        if residuals:
            d["residuals"] = {k: r(v) for k, v in residuals.items()}
        return yaml.safe_dump(d, sort_keys=False, default_flow_style=None, width=100)


# --- the file ----------------------------------------------------------------------------

Finite = Annotated[float, Field(allow_inf_nan=False)]
Triple = Annotated[list[Finite], Field(min_length=3, max_length=3)]


class _Lens(Schema):
    say_kind: ClassVar[SayKind] = "for a wrong type"
    centre_px: Annotated[list[Finite], Field(min_length=2, max_length=2)]
    radius_px: float = Field(gt=0, le=16384, allow_inf_nan=False)
    edge_px: float = Field(0.0, ge=0, le=16384, allow_inf_nan=False)
    vignette: Annotated[list[Finite], Field(min_length=2, max_length=2)] = Field(
        default_factory=lambda: [0.0, 0.0]
    )


class _Light(Schema):
    say_kind: ClassVar[SayKind] = "for a wrong type"
    matrix: Annotated[list[Triple], Field(min_length=3, max_length=3)]
    white_balance: Triple = Field(default_factory=lambda: [1.0, 1.0, 1.0])
    black: Triple = Field(default_factory=lambda: [0.0, 0.0, 0.0])
    gamma: float = Field(1.0, gt=0, le=10, allow_inf_nan=False)

    @field_validator("white_balance")
    @classmethod
    def _positive(cls, value: list[float]) -> list[float]:
        if min(value) <= 0:
            raise ValueError(f"must be 3 gains > 0, got {value}")
        return value

    @field_validator("black")
    @classmethod
    def _level(cls, value: list[float]) -> list[float]:
        if not all(0 <= x < 1 for x in value):
            raise ValueError(f"must be 3 levels in [0, 1), got {value}")
        return value


class _Noise(Schema):
    say_kind: ClassVar[SayKind] = "for a wrong type"
    read_dn: float = Field(0.0, ge=0, le=255, allow_inf_nan=False)
    shot_dn: float = Field(0.0, ge=0, le=255, allow_inf_nan=False)


class _Blur(Schema):
    say_kind: ClassVar[SayKind] = "for a wrong type"
    sigma_px: float = Field(0.0, ge=0, le=100, allow_inf_nan=False)
    sigma_y_px: float | None = Field(None, ge=0, le=100, allow_inf_nan=False)


class _Jpeg(Schema):
    say_kind: ClassVar[SayKind] = "for a wrong type"
    quality: int = Field(95, ge=1, le=100)
    sampling: Literal["4:4:4", "4:2:2", "4:2:0"] = "4:2:0"


class _Size(Schema):
    say_kind: ClassVar[SayKind] = "for a wrong type"
    size: Annotated[list[int], Field(min_length=2, max_length=2)]
    read_dn: float = Field(ge=0, le=255, allow_inf_nan=False)
    shot_dn: float = Field(ge=0, le=255, allow_inf_nan=False)
    blur_px: float = Field(ge=0, le=100, allow_inf_nan=False)
    blur_y_px: float | None = Field(None, ge=0, le=100, allow_inf_nan=False)

    @field_validator("size")
    @classmethod
    def _size(cls, value: list[int]) -> list[int]:
        if min(value) <= 0 or max(value) > 16384:
            raise ValueError(f"must be [width, height] > 0 in pixels, got {value!r}")
        return value


class SensorFile(Schema):
    """The schema of a sensor model YAML file (the module docstring shows one)."""

    say_kind: ClassVar[SayKind] = "for a wrong type"

    format: str
    name: str | None = None
    """The model's name; the file's stem by default."""
    description: str = ""
    reference_size: Annotated[list[int], Field(min_length=2, max_length=2)] = Field(
        default_factory=lambda: [160, 120]
    )
    lens: _Lens
    light: _Light
    noise: _Noise = _Noise()
    blur: _Blur = _Blur()
    jpeg: _Jpeg = _Jpeg()
    sizes: list[_Size] = Field(default_factory=list)
    residuals: dict[str, Finite] = Field(default_factory=dict)
    """What the fit left unexplained (its figure's caption says the same)."""

    @field_validator("format")
    @classmethod
    def _format(cls, value: str) -> str:
        if value != FORMAT:
            raise ValueError(f"must be {FORMAT!r}, got {value!r}")
        return value

    @field_validator("reference_size")
    @classmethod
    def _size(cls, value: list[int]) -> list[int]:
        if min(value) <= 0 or max(value) > 16384:
            raise ValueError(f"must be [width, height] > 0 in pixels, got {value!r}")
        return value

    @field_validator("sizes")
    @classmethod
    def _once(cls, value: list[_Size]) -> list[_Size]:
        seen = [tuple(n.size) for n in value]
        if len(set(seen)) != len(seen):
            raise ValueError(f"each size at most once, got {[list(x) for x in seen]}")
        return value


def sensor_from_dict(d: object, *, source: str = "<dict>") -> SensorModel:
    """Build a sensor model from parsed YAML; errors name ``source`` and the field."""
    if not isinstance(d, dict):
        raise SensorError(
            f"{source}: must be a mapping with keys {sorted(SensorFile.model_fields)}"
        )
    f = parse(SensorFile, d, error=SensorError, source=source)
    return SensorModel(
        name=Path(source).stem if f.name is None else f.name,
        reference_size=(f.reference_size[0], f.reference_size[1]),
        centre_px=(f.lens.centre_px[0], f.lens.centre_px[1]),
        radius_px=f.lens.radius_px,
        edge_px=f.lens.edge_px,
        vignette=(f.lens.vignette[0], f.lens.vignette[1]),
        matrix=tuple((row[0], row[1], row[2]) for row in f.light.matrix),
        white_balance=(
            f.light.white_balance[0],
            f.light.white_balance[1],
            f.light.white_balance[2],
        ),
        black=(f.light.black[0], f.light.black[1], f.light.black[2]),
        gamma=f.light.gamma,
        read_dn=f.noise.read_dn,
        shot_dn=f.noise.shot_dn,
        blur_px=f.blur.sigma_px,
        blur_y_px=f.blur.sigma_y_px,
        jpeg_quality=f.jpeg.quality,
        jpeg_sampling=f.jpeg.sampling,
        sizes=tuple(
            SizeNoise((n.size[0], n.size[1]), n.read_dn, n.shot_dn, n.blur_px, n.blur_y_px)
            for n in f.sizes
        ),
    )


def load_sensor(path: str | Path) -> SensorModel:
    """Read a sensor model YAML file.

    Raises
    ------
    SensorError
        Naming the file and the field.
    """
    d = read_yaml_file(path, what="a sensor model", error=SensorError)
    return sensor_from_dict(d, source=str(Path(path)))


def builtin_sensor_path(name: str) -> Path:
    """Path of a sensor model shipped in ``calib_data/sensors`` (``"srv1"``)."""
    import calib_data

    p = Path(calib_data.__file__).parent / "sensors" / f"{name}.yaml"
    if not p.is_file():
        raise ValueError(f"no built-in sensor model {name!r} (looked for {p})")
    return p


__all__ = [
    "FORMAT",
    "JPEG_SAMPLINGS",
    "RANDOMISATION_SD",
    "FramePlan",
    "SensorError",
    "SensorFile",
    "SensorModel",
    "SizeNoise",
    "blur",
    "builtin_sensor_path",
    "frame_plan",
    "jpeg",
    "lens",
    "lens_gain",
    "lens_light_u8",
    "light",
    "load_sensor",
    "noise",
    "sensor_from_dict",
]
