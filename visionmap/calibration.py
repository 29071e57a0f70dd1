"""Pixel-to-ground calibration of a robot's camera from clicked points (paper section 3.3).

Two methods fit the same clicked-point files:

``griddata``
    The paper's method: linear interpolation over the Delaunay triangulation of
    the clicked pixels.  The valid region is their convex hull.
``model`` (default)
    Goes beyond the paper: a fisheye camera (equidistant lens with odd
    polynomial terms, principal point, optional decentring and aspect, and the
    full 6-DoF pose relative to the floor) fitted robustly to the same points.
    The valid region is every pixel whose ray meets the floor within
    ``max_range_m``.  This gives what the paper lacked: the camera pose, and
    which pixels see the ground.

Ground coordinates are metres in the robot frame (x forward, y left, origin on
the floor below the camera).  The original toolchain's CSV files hold
centimetres; they are converted here, once, at the edge.

Examples
--------
Points the model can explain exactly, the calibration grid as an ideal fisheye
sees it, come back to within a micrometre:

>>> from visionmap.synthetic import reference_camera, grid_clicks
>>> camera = reference_camera((160, 120))
>>> uv, xy = grid_clicks(camera, quantize=False)
>>> cal = fit(uv, xy, image_size=(160, 120))
>>> bool(np.allclose(cal.pixel_to_ground(uv), xy, atol=1e-6))
True

Real clicks are whole pixels.  Rounding moves a click by up to 0.71 px, and the
fit's reprojection error stays below a pixel; but a pixel of the grid's far row
spans 3.6 to 5.6 cm of floor, so the ground error there is centimetres (2.5 cm
at most here, against a few millimetres for most points):

>>> uv, xy = grid_clicks(camera)  # rounded to whole pixels
>>> cal = fit(uv, xy, image_size=(160, 120))
>>> bool(cal.residual_px().max() < 1.0)
True
>>> error_m = np.hypot(*(cal.pixel_to_ground(uv) - xy).T)
>>> bool(error_m.max() < 0.03), bool(np.median(error_m) < 0.005)
(True, True)
"""

from __future__ import annotations

import csv
import io
import json
import logging
import math
import os
import re
import zipfile
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import BinaryIO

import numpy as np
import yaml
from scipy.optimize import least_squares
from scipy.spatial import Delaunay, QhullError, cKDTree

from visionmap.camera import FisheyeCamera
from visionmap.errors import InputError
from visionmap.suggest import did_you_mean

log = logging.getLogger(__name__)

METHODS = ("model", "griddata")
MIN_POINTS = 6
FORMAT_VERSION = 1
DEFAULT_MAX_RANGE_M = 1.0
"""How far the ``model`` calibration sees by default, metres from the robot origin."""


class CalibrationInputError(InputError):
    """Bad calibration input; the message names the file and the line or field."""


# --------------------------------------------------------------------------- input

MAX_IMAGE_SIDE_PX = 16384
"""The largest image width or height a calibration accepts."""
MAX_IMAGE_PIXELS = 4096 * 4096
"""The most pixels a calibration accepts: its tables take about 100 bytes a pixel
while they are built, 1.7 GB at this size."""
MAX_POINTS = 10_000
"""The most clicked points a file may hold (a calibration grid has a few dozen)."""
MAX_GROUND_M = 1000.0
"""Ground points further than this from the robot (in x or y) are an error."""
MAX_PIXEL_PX = 1e6
"""Pixel coordinates beyond this (in u or v) are an error, even without an image size."""


def check_image_size(image_size: tuple[int, int], *, name: str = "image_size") -> tuple[int, int]:
    """``(width, height)`` as ints if it is a size a calibration accepts.

    Raises
    ------
    ValueError
        Naming ``name``, for anything but two positive integers, or a size beyond
        ``MAX_IMAGE_SIDE_PX`` a side or ``MAX_IMAGE_PIXELS`` in all (refused before
        any table is allocated).
    """
    return _check_image_size(image_size, name=name)


def _check_image_size(image_size: tuple[int, int], *, name: str = "image_size") -> tuple[int, int]:
    try:
        ok = len(image_size) == 2 and all(
            isinstance(s, int | np.integer) and not isinstance(s, bool) for s in image_size
        )
        w, h = (int(image_size[0]), int(image_size[1])) if ok else (0, 0)
    except TypeError:
        ok, w, h = False, 0, 0
    if not (ok and w > 0 and h > 0):
        raise ValueError(f"{name} must be (width, height) with both > 0, got {image_size!r}")
    if max(w, h) > MAX_IMAGE_SIDE_PX or w * h > MAX_IMAGE_PIXELS:
        raise ValueError(
            f"{name} {w}x{h} is too large: at most {MAX_IMAGE_SIDE_PX} px a side and "
            f"{MAX_IMAGE_PIXELS / 1e6:.1f} megapixels"
        )
    return w, h


def parse_image_size(text: str) -> tuple[int, int]:
    """Parse ``"160x120"`` into ``(160, 120)``.

    Raises
    ------
    ValueError
        For text that is not ``WIDTHxHEIGHT`` with positive integers, or a size
        beyond ``MAX_IMAGE_SIDE_PX`` a side or ``MAX_IMAGE_PIXELS`` in all.

    Examples
    --------
    >>> parse_image_size("320X240")
    (320, 240)
    """
    parts = text.strip().lower().split("x")
    if len(parts) != 2 or not all(p.strip().isdigit() for p in parts):
        raise ValueError(f"image size must look like WIDTHxHEIGHT, e.g. 160x120, got {text!r}")
    return _check_image_size((int(parts[0]), int(parts[1])), name="image size")


def validate_clicks(
    pixels_uv: np.ndarray,
    ground_xy_m: np.ndarray,
    *,
    image_size: tuple[int, int] | None = None,
    source: str = "<arrays>",
    lines: list[int] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Check clicked points and return them as ``(N, 2) float64`` arrays.

    Raises
    ------
    CalibrationInputError
        For shapes that differ, NaN or infinite values, fewer than 6 or more
        than ``MAX_POINTS`` points, values beyond ``MAX_PIXEL_PX`` or
        ``MAX_GROUND_M``, duplicate pixels or ground points, collinear points,
        or pixels outside the image.  The message names ``source`` and, where
        ``lines`` is given, the offending line.
    """
    try:
        uv = np.asarray(pixels_uv, dtype=float)
        xy = np.asarray(ground_xy_m, dtype=float)
    except (TypeError, ValueError) as e:
        raise CalibrationInputError(f"{source}: points must be numbers: {e}") from None
    if uv.ndim != 2 or uv.shape[1] != 2 or xy.shape != uv.shape:
        raise CalibrationInputError(
            f"{source}: pixels_uv and ground_xy_m must both be (N, 2), "
            f"got {uv.shape} and {xy.shape}"
        )
    where = (lambda k: f"line {lines[k]}") if lines is not None else (lambda k: f"point {k}")
    bad = np.flatnonzero(~np.isfinite(uv).all(axis=1) | ~np.isfinite(xy).all(axis=1))
    if len(bad):
        raise CalibrationInputError(f"{source}: {where(bad[0])}: value is NaN or infinite")
    n = len(uv)
    if n < MIN_POINTS:
        raise CalibrationInputError(
            f"{source}: too few points: need at least {MIN_POINTS}, got {n}"
        )
    if n > MAX_POINTS:
        raise CalibrationInputError(f"{source}: too many points: at most {MAX_POINTS}, got {n}")
    for arr, what, limit, unit in (
        (uv, "pixel", MAX_PIXEL_PX, "px"),
        (xy, "ground point", MAX_GROUND_M, "m"),
    ):
        far = np.flatnonzero(np.abs(arr).max(axis=1) > limit)
        if len(far):
            k = far[0]
            raise CalibrationInputError(
                f"{source}: {where(k)}: {what} ({arr[k, 0]:g}, {arr[k, 1]:g}) is beyond "
                f"{limit:g} {unit}"
            )
    for arr, what, tol in ((uv, "pixel", 1e-9), (xy, "ground point", 1e-6)):
        pairs = cKDTree(arr).query_pairs(tol, output_type="ndarray")
        if len(pairs):
            i, j = min(map(tuple, pairs.tolist()))
            raise CalibrationInputError(
                f"{source}: {where(j)}: duplicate {what} (same as {where(i)})"
            )
    for arr, what in ((uv, "pixels"), (xy, "ground points")):
        c = arr - arr.mean(axis=0)
        s = np.linalg.svd(c, compute_uv=False)
        if s[1] <= 1e-6 * max(s[0], 1e-12):
            raise CalibrationInputError(f"{source}: all {what} are collinear")
    if image_size is not None:
        w, h = _check_image_size(image_size)
        out = np.flatnonzero(
            (uv[:, 0] < -0.5) | (uv[:, 1] < -0.5) | (uv[:, 0] > w - 0.5) | (uv[:, 1] > h - 0.5)
        )
        if len(out):
            k = out[0]
            raise CalibrationInputError(
                f"{source}: {where(k)}: pixel ({uv[k, 0]:g}, {uv[k, 1]:g}) is outside the "
                f"{w}x{h} image"
            )
    return uv, xy


def _read_text(path: Path) -> str:
    """A file's text, UTF-8 (a byte-order mark is allowed); other bytes are an error."""
    data = path.read_bytes()
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        line = data[: e.start].count(b"\n") + 1
        raise CalibrationInputError(
            f"{path}: line {line}: not UTF-8 text (byte 0x{data[e.start]:02x} at offset {e.start})"
        ) from None


def _lines(text: str) -> list[str]:
    # Only \n, \r\n and \r end a line, as editors count them (str.splitlines also
    # splits at form feeds and other separators, which would shift line numbers).
    return re.split(r"\r\n|\r|\n", text)


def _load_clicks_csv(path: Path) -> tuple[np.ndarray, np.ndarray, list[int]]:
    return _parse_clicks_csv(_read_text(path), path)


def _parse_clicks_csv(text: str, path: str | Path) -> tuple[np.ndarray, np.ndarray, list[int]]:
    rows = [next(csv.reader([line]), []) for line in _lines(text)]
    while rows and not rows[-1]:
        rows.pop()
    if not rows:
        raise CalibrationInputError(f"{path}: line 1: empty file, expected the header xi,yi,Xr,Yr")
    header = [c.strip().lstrip("#").strip().lower() for c in rows[0]]
    if header != ["xi", "yi", "xr", "yr"]:
        shown = ",".join(rows[0])
        shown = shown if len(shown) <= 60 else shown[:57] + "..."
        raise CalibrationInputError(
            f"{path}: line 1: wrong header {shown!r}, expected xi,yi,Xr,Yr "
            "(pixel column, pixel row, ground x cm, ground y cm)"
        )
    uv, xy, lines = [], [], []
    for lineno, row in enumerate(rows[1:], start=2):
        if not row or all(not c.strip() for c in row):
            continue
        if len(row) != 4:
            raise CalibrationInputError(
                f"{path}: line {lineno}: expected 4 values xi,yi,Xr,Yr, got {len(row)}"
            )
        try:
            vals = [float(c) for c in row]
        except ValueError:
            shown = ",".join(row)
            shown = shown if len(shown) <= 60 else shown[:57] + "..."
            raise CalibrationInputError(
                f"{path}: line {lineno}: not a number in {shown!r}"
            ) from None
        uv.append(vals[:2])
        xy.append([vals[2] / 100.0, vals[3] / 100.0])  # cm -> m, at the edge
        lines.append(lineno)
        if len(uv) > MAX_POINTS:
            break  # validate_clicks says so
    return np.array(uv, float).reshape(-1, 2), np.array(xy, float).reshape(-1, 2), lines


_YAML_GROUND_UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}
CLICKS_FORMAT = "cachecons-clicks/1"


def _number_pair(value: object) -> tuple[float, float] | None:
    """Two numbers from a YAML list, or None.

    Numbers written ``1e3`` are strings to YAML 1.1, so strings that read as
    numbers count; booleans do not.
    """
    if not isinstance(value, list) or len(value) != 2:
        return None
    out = []
    for c in value:
        if isinstance(c, bool) or not isinstance(c, int | float | str):
            return None
        try:
            out.append(float(c))
        except (ValueError, OverflowError):  # not a number, or an integer beyond float's range
            return None
    return out[0], out[1]


def _yaml_mapping_keys(path: Path, node: yaml.Node) -> dict[str, yaml.Node]:
    """The top-level keys of a YAML mapping node and their value nodes; a duplicate is an error."""
    seen: dict[str, yaml.Node] = {}
    lines: dict[str, int] = {}
    for k, v in node.value:
        if not isinstance(k, yaml.ScalarNode):
            raise CalibrationInputError(
                f"{path}: line {k.start_mark.line + 1}: keys must be plain names"
            )
        if k.value in seen:
            raise CalibrationInputError(
                f"{path}: line {k.start_mark.line + 1}: duplicate key {k.value!r} "
                f"(first on line {lines[k.value]})"
            )
        seen[k.value] = v
        lines[k.value] = k.start_mark.line + 1
    return seen


def _load_clicks_yaml(
    path: Path, image_size: tuple[int, int] | None
) -> tuple[np.ndarray, np.ndarray, list[int]]:
    text = _read_text(path)
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
        data = yaml.safe_load(text)
    except (yaml.YAMLError, RecursionError) as e:
        raise CalibrationInputError(f"{path}: not valid YAML: {e}") from None
    if not isinstance(data, dict) or not isinstance(node, yaml.MappingNode):
        raise CalibrationInputError(f"{path}: expected a mapping with keys 'units' and 'points'")
    nodes = _yaml_mapping_keys(path, node)
    allowed = {"format", "units", "image_size", "points", "description"}
    for k in data:
        if k not in allowed:
            raise CalibrationInputError(
                f"{path}: unknown key {k!r}{did_you_mean(str(k), sorted(allowed))}; "
                f"allowed keys are {sorted(allowed)}"
            )
    if "format" in data and data["format"] != CLICKS_FORMAT:
        raise CalibrationInputError(
            f"{path}: format: must be {CLICKS_FORMAT!r}, got {data['format']!r}"
        )
    if "image_size" in data:
        size = _number_pair(data["image_size"])
        if size is None or not all(math.isfinite(s) and s > 0 and s == int(s) for s in size):
            raise CalibrationInputError(
                f"{path}: image_size: must be [width, height] in pixels, got {data['image_size']!r}"
            )
        if image_size is not None and (int(size[0]), int(size[1])) != tuple(image_size):
            raise CalibrationInputError(
                f"{path}: image_size: the file is for {int(size[0])}x{int(size[1])}, "
                f"but the image size is {image_size[0]}x{image_size[1]}"
            )
    units = data.get("units", {})
    if not isinstance(units, dict):
        raise CalibrationInputError(f"{path}: units: must be a mapping like {{ground: cm}}")
    for k in units:
        if k not in ("ground", "pixels"):
            raise CalibrationInputError(
                f"{path}: units.{k}: unknown key{did_you_mean(str(k), ['ground', 'pixels'])}; "
                "allowed keys are ['ground', 'pixels']"
            )
    gu = units.get("ground", "m")
    if not isinstance(gu, str) or gu not in _YAML_GROUND_UNITS:
        raise CalibrationInputError(
            f"{path}: units.ground: must be one of {list(_YAML_GROUND_UNITS)}, got {gu!r}"
        )
    pu = units.get("pixels", "px")
    if pu != "px":
        raise CalibrationInputError(f"{path}: units.pixels: must be 'px', got {pu!r}")
    pts = data.get("points")
    pts_node = nodes.get("points")
    if not isinstance(pts, list) or not isinstance(pts_node, yaml.SequenceNode):
        raise CalibrationInputError(f"{path}: points: must be a list of {{uv: [u, v], xy: [x, y]}}")
    if len(pts) > MAX_POINTS:
        raise CalibrationInputError(
            f"{path}: points: too many points: at most {MAX_POINTS}, got {len(pts)}"
        )
    scale = _YAML_GROUND_UNITS[gu]
    uv, xy, lines = [], [], []
    for k, (p, pn) in enumerate(zip(pts, pts_node.value, strict=True)):
        lineno = pn.start_mark.line + 1
        if not isinstance(p, dict) or set(p) != {"uv", "xy"}:
            raise CalibrationInputError(
                f"{path}: line {lineno}: points[{k}] must have exactly the keys uv and xy"
            )
        puv, pxy = _number_pair(p["uv"]), _number_pair(p["xy"])
        if puv is None or pxy is None:
            raise CalibrationInputError(
                f"{path}: line {lineno}: points[{k}]: uv and xy must be pairs of numbers"
            )
        uv.append(list(puv))
        xy.append([pxy[0] * scale, pxy[1] * scale])
        lines.append(lineno)
    return np.array(uv, float).reshape(-1, 2), np.array(xy, float).reshape(-1, 2), lines


def load_clicks(
    path: str | Path, *, image_size: tuple[int, int] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Read a clicked-point file.

    Two forms are read:

    * the original toolchain's CSV: header ``xi,yi,Xr,Yr``, then one row per
      point: pixel column and row (decimals allowed, as ``calibrate
      --write-clicks`` writes them), ground x forward and y left in
      **centimetres** (robot frame);
    * our YAML form, with explicit units::

          format: cachecons-clicks/1
          units: {pixels: px, ground: cm}   # ground: m, cm or mm
          image_size: [160, 120]            # optional; checked when given
          points:
            - {uv: [43, 62], xy: [35.56, 30.48]}

    Files are UTF-8 text.

    Parameters
    ----------
    path : str or Path
    image_size : (int, int), optional
        When given, pixels outside the image are an error.

    Returns
    -------
    pixels_uv : (N, 2) float64
    ground_xy_m : (N, 2) float64
        Metres.

    Raises
    ------
    CalibrationInputError
        Naming the file and the line, for every malformed file.
    """
    p = Path(path)
    if not p.is_file():
        what = "is a directory, not a clicks file" if p.is_dir() else "no such file"
        raise CalibrationInputError(f"{p}: {what}")
    if image_size is not None:
        image_size = _check_image_size(image_size)
    if p.suffix.lower() in (".yaml", ".yml"):
        uv, xy, lines = _load_clicks_yaml(p, image_size)
    else:
        uv, xy, lines = _load_clicks_csv(p)
    return validate_clicks(uv, xy, image_size=image_size, source=str(p), lines=lines)


def load_clicks_text(
    text: str, *, source: str = "<text>", image_size: tuple[int, int] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Read clicked points from the text of a CSV clicks file, as :func:`load_clicks` would.

    ``source`` names the text in messages.
    """
    if image_size is not None:
        image_size = _check_image_size(image_size)
    uv, xy, lines = _parse_clicks_csv(text, source)
    return validate_clicks(uv, xy, image_size=image_size, source=source, lines=lines)


def save_clicks_csv(
    path: str | Path,
    pixels_uv: np.ndarray,
    ground_xy_m: np.ndarray,
    *,
    pixel_decimals: int | None = None,
) -> None:
    """Write clicked points in the original CSV form (ground in centimetres), atomically.

    Pixels keep up to 6 significant digits, or exactly ``pixel_decimals``
    decimals; :func:`load_clicks` reads either.
    """
    uv = np.asarray(pixels_uv, float)
    xy = np.asarray(ground_xy_m, float) * 100.0
    lines = ["xi,yi,Xr,Yr"]
    for (u, v), (x, y) in zip(uv, xy, strict=True):
        if pixel_decimals is None:
            lines.append(f"{u:g},{v:g},{x:.6g},{y:.6g}")
        else:
            lines.append(f"{u:.{pixel_decimals}f},{v:.{pixel_decimals}f},{x:.6g},{y:.6g}")
    _atomic_write_text(Path(path), "\n".join(lines) + "\n")


def _image_header_size(data: bytes) -> tuple[int, int] | None:
    """``(width, height)`` from a PNG's or a baseline JPEG's header, or None if not found."""
    if data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) >= 24 and data[12:16] == b"IHDR":
        return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    if data[:2] == b"\xff\xd8":
        i = 2
        while i + 9 < len(data):
            if data[i] != 0xFF:
                return None
            marker = data[i + 1]
            if marker == 0xFF:  # fill byte
                i += 1
                continue
            seg = int.from_bytes(data[i + 2 : i + 4], "big")
            if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
                h = int.from_bytes(data[i + 5 : i + 7], "big")
                w = int.from_bytes(data[i + 7 : i + 9], "big")
                return w, h
            i += 2 + seg
    return None


def read_image(
    path: str | Path,
    *,
    image_size: tuple[int, int] | None = None,
    what: str = "image",
    unchanged: bool = False,
) -> np.ndarray:
    """Read an image file (PNG, JPEG or another format OpenCV reads).

    A missing, truncated, undecodable or wrongly sized file is an error naming
    the file; a PNG or JPEG whose header gives the wrong size is refused before
    it is decoded.

    Parameters
    ----------
    path : str or Path
    image_size : (int, int), optional
        The size the image must have.
    what : str
        What the image is, for messages ("image", "mask").
    unchanged : bool
        Keep the file's channels and depth (``cv2.IMREAD_UNCHANGED``); otherwise
        the image is read as 8-bit BGR.

    Returns
    -------
    (H, W, 3) uint8 BGR, or the file's own layout with ``unchanged``

    Raises
    ------
    CalibrationInputError
    """
    import cv2

    p = Path(path)
    if image_size is not None:
        image_size = _check_image_size(image_size)
    if not p.is_file():
        raise CalibrationInputError(
            f"{p}: cannot read the {what}: " + ("is a directory" if p.is_dir() else "no such file")
        )
    data = p.read_bytes()
    truncated = (data[:8] == b"\x89PNG\r\n\x1a\n" and b"IEND" not in data[8:]) or (
        data[:2] == b"\xff\xd8" and data.rfind(b"\xff\xd9") < 2
    )
    if truncated:
        raise CalibrationInputError(f"{p}: cannot read the {what}: the file is truncated")
    head = _image_header_size(data)
    if head is not None:
        if image_size is not None and head != image_size:
            raise CalibrationInputError(
                f"{p}: {what} is {head[0]}x{head[1]}, but the image size is "
                f"{image_size[0]}x{image_size[1]}"
            )
        if max(head) > MAX_IMAGE_SIDE_PX or head[0] * head[1] > MAX_IMAGE_PIXELS:
            raise CalibrationInputError(
                f"{p}: {what} is {head[0]}x{head[1]}: too large (at most "
                f"{MAX_IMAGE_SIDE_PX} px a side and {MAX_IMAGE_PIXELS / 1e6:.1f} megapixels)"
            )
    img = cv2.imdecode(
        np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED if unchanged else cv2.IMREAD_COLOR
    )
    if img is None or img.size == 0:
        raise CalibrationInputError(
            f"{p}: cannot read the {what} (truncated, or not an image OpenCV can decode)"
        )
    if image_size is not None and img.shape[:2] != (image_size[1], image_size[0]):
        raise CalibrationInputError(
            f"{p}: {what} is {img.shape[1]}x{img.shape[0]}, but the image size is "
            f"{image_size[0]}x{image_size[1]}"
        )
    return img


def load_mask(path: str | Path, *, image_size: tuple[int, int]) -> np.ndarray:
    """Read a gripper mask image: a pixel is in the mask where it is non-zero.

    For colour images the blue channel decides, as in the original toolchain.

    Returns
    -------
    (H, W) bool

    Raises
    ------
    CalibrationInputError
        If the file cannot be read as an image or its size differs from ``image_size``.
    """
    img = read_image(path, image_size=image_size, what="mask", unchanged=True)
    chan = img if img.ndim == 2 else img[..., 0]
    return np.asarray(chan > 0)


# --------------------------------------------------------------------------- fitting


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


# --------------------------------------------------------------------------- griddata


@dataclass(frozen=True, eq=False)
class _Triangulation:
    """Piecewise-affine map between clicked pixels and ground points (shared triangles)."""

    uv: np.ndarray
    xy: np.ndarray
    tri: Delaunay

    @classmethod
    def build(cls, uv: np.ndarray, xy: np.ndarray) -> _Triangulation:
        try:
            tri = Delaunay(uv)
        except QhullError as e:
            raise CalibrationInputError(f"cannot triangulate the clicked pixels: {e}") from None
        return cls(uv=uv, xy=xy, tri=tri)

    def forward(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, float).reshape(-1, 2)
        s = self.tri.find_simplex(q, tol=1e-9)
        out = np.full((len(q), 2), np.nan)
        ok = s >= 0
        if ok.any():
            t = self.tri.transform[s[ok]]
            b = np.einsum("nij,nj->ni", t[:, :2, :], q[ok] - t[:, 2, :])
            bary = np.c_[b, 1.0 - b.sum(axis=1)]
            verts = self.tri.simplices[s[ok]]
            out[ok] = np.einsum("nk,nkd->nd", bary, self.xy[verts])
        return out

    def invertible(self, q: np.ndarray) -> np.ndarray:
        """(N,) bool: pixels in triangles whose ground image has an area.

        Three clicked points on one grid row are collinear on the ground but not
        in the fisheye image; pixels in such a triangle map onto a line, so no
        inverse can give them back.
        """
        s = self.tri.find_simplex(np.asarray(q, float).reshape(-1, 2), tol=1e-9)
        ainv, _ = self._inverse_tables
        good = np.isfinite(ainv[:, 0, 0])
        return (s >= 0) & good[np.maximum(s, 0)]

    @cached_property
    def _inverse_tables(self) -> tuple[np.ndarray, np.ndarray]:
        g = self.xy[self.tri.simplices]  # (T, 3, 2)
        a = np.stack([g[:, 0] - g[:, 2], g[:, 1] - g[:, 2]], axis=2)  # (T, 2, 2)
        det = np.linalg.det(a)
        ainv = np.full_like(a, np.nan)
        scale = np.max(np.abs(a).reshape(len(a), -1), axis=1) ** 2
        good = np.abs(det) > 1e-9 * np.maximum(scale, 1e-30)
        ainv[good] = np.linalg.inv(a[good])
        return ainv, g[:, 2]

    def inverse(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, float).reshape(-1, 2)
        ainv, origin = self._inverse_tables
        b = np.einsum("tij,ntj->nti", ainv, q[:, None, :] - origin[None])  # (N, T, 2)
        bary = np.concatenate([b, 1.0 - b.sum(axis=2, keepdims=True)], axis=2)
        inside: np.ndarray = np.all(bary >= -1e-9, axis=2)
        out = np.full((len(q), 2), np.nan)
        hit = inside.any(axis=1)
        if hit.any():
            t = np.argmax(inside[hit], axis=1)
            bb = bary[hit, t]
            verts = self.tri.simplices[t]
            out[hit] = np.einsum("nk,nkd->nd", bb, self.uv[verts])
        return out


# --------------------------------------------------------------------------- calibration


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


def _atomic_write(path: Path, write: Callable[[BinaryIO], object]) -> None:
    """Write a file through a temporary beside it, renamed into place when complete.

    On any failure (a full disk, a directory in the way, Ctrl-C) the temporary is
    removed and ``path`` is left as it was.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as fh:
            write(fh)
        tmp.replace(path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _atomic_write_text(path: Path, text: str) -> None:
    _atomic_write(path, lambda fh: fh.write(text.encode()))


def write_file_atomic(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary renamed into place; on failure the
    temporary is removed and ``path`` is left as it was."""
    _atomic_write(Path(path), lambda fh: fh.write(data))


# --------------------------------------------------------------------------- quality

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
    problems: list[str] = []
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
        lo, hi = FIELD_OF_VIEW_DEG
        if not lo <= fov <= hi:
            problems.append(
                f"focal length {cam.f_px:.3g} px/rad spans {fov:.0f} deg across the {w} px "
                f"width (a real lens: {lo:.0f}-{hi:.0f} deg)"
            )
        if not (0 <= cam.cx_px <= w - 1 and 0 <= cam.cy_px <= h - 1):
            problems.append(
                f"principal point ({cam.cx_px:.1f}, {cam.cy_px:.1f}) px is outside the "
                f"{w}x{h} image"
            )
        z = cam.position_m[2]
        lo, hi = CAMERA_HEIGHT_M
        if not lo <= z <= hi:
            where = "below" if z < 0 else "above"
            problems.append(
                f"camera {abs(z) * 100:.3g} cm {where} the points' plane (a real one: "
                f"{lo * 100:g} cm to {hi:g} m above)"
            )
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
            problems.append(
                f"{_points(int(gone.sum()))} used fall outside the lens's field of view"
            )
        limit = max(RESIDUAL_LIMIT_PX, RESIDUAL_LIMIT_WIDTH_FRACTION * w)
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
    else:
        if cal._tri is None:
            raise ValueError("a griddata calibration needs its triangulation")
        resid[:] = 0.0
        ground[:] = 0.0
        folded, total = _folded_triangles(cal._tri)
        if folded:
            problems.append(
                f"{folded} of {total} triangles of the points fold over (pixels and ground "
                "points are not in the same order, as they are for any real camera)"
            )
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


_ARRAYS = {
    # name: (dtype kinds accepted, what it is)
    "lut": ("f", "float"),
    "gripper_body": ("b", "bool"),
    "gripper_hole": ("b", "bool"),
    "clicks_uv": ("f", "float"),
    "clicks_xy_m": ("f", "float"),
    "inliers": ("b", "bool"),
    "metadata": ("U", "a JSON string"),
}
_META_KEYS = {"format", "version", "image_size", "method", "max_range_m", "source", "camera"}
_CAMERA_KEYS = {
    "image_size",
    "f_px",
    "cx_px",
    "cy_px",
    "radial",
    "tangential",
    "aspect",
    "rotvec",
    "position_m",
    "theta_max_rad",
}


def _real(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _check_camera_dict(p: Path, d: object, size: tuple[int, int]) -> FisheyeCamera:
    where = f"{p}: metadata.camera"
    if not isinstance(d, dict):
        raise CalibrationInputError(f"{where}: must be a mapping of the camera's parameters")
    unknown = sorted(set(d) - _CAMERA_KEYS)
    if unknown:
        raise CalibrationInputError(f"{where}.{unknown[0]}: unknown key")
    for k in ("f_px", "cx_px", "cy_px", "position_m"):
        if k not in d:
            raise CalibrationInputError(f"{where}.{k}: missing")
    lengths = {"image_size": 2, "tangential": 2, "rotvec": 3, "position_m": 3}
    for k, v in d.items():
        if k in lengths:
            ok = isinstance(v, list) and len(v) == lengths[k] and all(map(_real, v))
            shape = f"a list of {lengths[k]} numbers"
        elif k == "radial":
            ok = isinstance(v, list) and len(v) <= 6 and all(map(_real, v))
            shape = "a list of at most 6 numbers"
        else:
            ok = _real(v) or (k == "theta_max_rad" and v is None)
            shape = "a number"
        if not ok:
            raise CalibrationInputError(f"{where}.{k}: must be {shape}, got {v!r}")
    if "image_size" in d and tuple(d["image_size"]) != size:
        raise CalibrationInputError(
            f"{where}.image_size: {d['image_size']} differs from metadata.image_size {list(size)}"
        )
    if not d["f_px"] > 0:
        raise CalibrationInputError(f"{where}.f_px: must be > 0, got {d['f_px']!r}")
    theta = d.get("theta_max_rad")
    if theta is not None and not 0 < theta < math.pi:
        raise CalibrationInputError(f"{where}.theta_max_rad: must be in (0, pi), got {theta!r}")
    try:
        return FisheyeCamera.from_dict({"image_size": list(size), **d})
    except (KeyError, TypeError, ValueError) as e:
        raise CalibrationInputError(f"{where}: {e}") from None


def _read_npz(p: Path) -> dict[str, np.ndarray]:
    try:
        with open(p, "rb") as fh:
            z = np.load(fh, allow_pickle=False)
            if not isinstance(z, np.lib.npyio.NpzFile):
                raise CalibrationInputError(
                    f"{p}: not a calibration file: a single array, not a .npz archive"
                )
            with z:
                unknown = sorted(set(z.files) - set(_ARRAYS))
                if unknown:
                    raise CalibrationInputError(f"{p}: {unknown[0]}: unknown array")
                return {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise CalibrationInputError(f"{p}: no such file") from None
    except IsADirectoryError:
        raise CalibrationInputError(f"{p}: is a directory, not a calibration file") from None
    except CalibrationInputError:
        raise
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError, zlib.error) as e:
        # Pickled data (object arrays, or a pickle instead of an archive) is refused here.
        raise CalibrationInputError(f"{p}: not a readable calibration file ({e})") from None


def load(path: str | Path) -> Calibration:
    """Read a calibration written by :meth:`Calibration.save`.

    Every array and metadata field is checked here, so that a malformed file
    fails at load time, not later inside perception or a simulator.  Pickled
    data is never loaded.

    Raises
    ------
    CalibrationInputError
        If the file is missing, truncated, or not a cachecons calibration; the
        message names the file and the array or metadata field.
    """
    p = Path(path)
    data = _read_npz(p)
    missing = sorted(set(_ARRAYS) - set(data))
    if missing:
        raise CalibrationInputError(f"{p}: missing arrays {missing}")
    for k, (kinds, what) in _ARRAYS.items():
        if data[k].dtype.kind not in kinds:
            raise CalibrationInputError(f"{p}: {k}: must be {what}, got dtype {data[k].dtype}")
    if data["metadata"].shape != ():
        raise CalibrationInputError(f"{p}: metadata: must be one JSON string")
    try:
        meta = json.loads(str(data["metadata"]))
    except (json.JSONDecodeError, RecursionError) as e:
        raise CalibrationInputError(f"{p}: metadata: not valid JSON ({e})") from None
    if not isinstance(meta, dict):
        raise CalibrationInputError(f"{p}: metadata: must be a JSON object")
    unknown = sorted(set(meta) - _META_KEYS)
    if unknown:
        raise CalibrationInputError(f"{p}: metadata.{unknown[0]}: unknown key")
    if meta.get("format") != "cachecons-calibration":
        raise CalibrationInputError(f"{p}: metadata.format is not 'cachecons-calibration'")
    if meta.get("version") != FORMAT_VERSION:
        raise CalibrationInputError(
            f"{p}: metadata.version {meta.get('version')!r} is not supported "
            f"(expected {FORMAT_VERSION})"
        )
    for k in ("image_size", "method", "max_range_m"):
        if k not in meta:
            raise CalibrationInputError(f"{p}: metadata.{k}: missing")
    raw_size = meta["image_size"]
    if not (
        isinstance(raw_size, list)
        and len(raw_size) == 2
        and all(isinstance(s, int) and not isinstance(s, bool) for s in raw_size)
    ):
        raise CalibrationInputError(
            f"{p}: metadata.image_size: must be [width, height] in pixels, got {raw_size!r}"
        )
    try:
        size = _check_image_size((raw_size[0], raw_size[1]))
    except ValueError as e:
        raise CalibrationInputError(f"{p}: metadata.image_size: {e}") from None
    w, h = size
    method = meta["method"]
    if method not in METHODS:
        raise CalibrationInputError(
            f"{p}: metadata.method: must be one of {list(METHODS)}, got {method!r}"
            f"{did_you_mean(str(method), METHODS)}"
        )
    max_range = meta["max_range_m"]
    if not (_real(max_range) and max_range > 0):
        raise CalibrationInputError(
            f"{p}: metadata.max_range_m: must be a number > 0, got {max_range!r}"
        )
    source = meta.get("source", "")
    if not isinstance(source, str):
        raise CalibrationInputError(f"{p}: metadata.source: must be a string, got {source!r}")
    cam = None
    if method == "model":
        if meta.get("camera") is None:
            raise CalibrationInputError(f"{p}: metadata.camera: missing (the model's camera)")
        cam = _check_camera_dict(p, meta["camera"], size)
    elif meta.get("camera") is not None:
        raise CalibrationInputError(f"{p}: metadata.camera: must be null for method 'griddata'")
    shapes = {"lut": (h, w, 2), "gripper_body": (h, w), "gripper_hole": (h, w)}
    for k, shape in shapes.items():
        if data[k].shape != shape:
            raise CalibrationInputError(
                f"{p}: {k} has shape {data[k].shape}, expected {shape} for a {w}x{h} image"
            )
    if np.isinf(data["lut"]).any():
        raise CalibrationInputError(f"{p}: lut: holds infinite values (NaN marks unseen pixels)")
    n = len(data["clicks_uv"])
    for k, shape in (("clicks_uv", (n, 2)), ("clicks_xy_m", (n, 2)), ("inliers", (n,))):
        if data[k].shape != shape:
            raise CalibrationInputError(
                f"{p}: {k} has shape {data[k].shape}, expected {shape} for {n} clicked points"
            )
    uv, xy = validate_clicks(
        data["clicks_uv"].astype(float),
        data["clicks_xy_m"].astype(float),
        image_size=size,
        source=f"{p}: clicks_uv, clicks_xy_m",
    )
    tri = None
    if method == "griddata":
        try:
            tri = _Triangulation.build(uv, xy)
        except CalibrationInputError as e:
            raise CalibrationInputError(f"{p}: clicks_uv: {e}") from None
    lut = data["lut"].astype(np.float32)
    return Calibration(
        image_size=size,
        method=str(method),
        lut=lut,
        gripper_body=data["gripper_body"].astype(bool),
        gripper_hole=data["gripper_hole"].astype(bool),
        clicks_uv=uv,
        clicks_xy_m=xy,
        inliers=data["inliers"].astype(bool),
        camera=cam,
        max_range_m=float(max_range),
        source=source,
        _tri=tri,
    )


def load_phase2(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read an original dense ``phase2`` table: ``(pixels (N, 2) int, ground (N, 2) m)``.

    Raises
    ------
    CalibrationInputError
        For a missing file, text that is not UTF-8, a wrong header, or a row that is
        not four numbers with whole-pixel coordinates; naming the file (and the row).
    """
    p = Path(path)
    if not p.is_file():
        what = "is a directory, not a phase2 table" if p.is_dir() else "no such file"
        raise CalibrationInputError(f"{p}: {what}")
    text = _read_text(p)
    header, _, body = text.partition("\n")
    if header.strip().lower().lstrip("#").strip() != "xi,yi,xr,yr":
        raise CalibrationInputError(f"{p}: line 1: wrong header, expected xi,yi,Xr,Yr")
    try:
        a = np.loadtxt(io.StringIO(body), delimiter=",", ndmin=2)
    except ValueError as e:
        raise CalibrationInputError(f"{p}: not a table of xi,yi,Xr,Yr numbers ({e})") from None
    if a.size == 0:
        a = a.reshape(0, 4)
    if a.shape[1] != 4:
        raise CalibrationInputError(f"{p}: expected 4 values per row, got {a.shape[1]}")
    if not np.isfinite(a).all() or not np.array_equal(a[:, :2], np.round(a[:, :2])):
        raise CalibrationInputError(f"{p}: pixels must be whole numbers and values finite")
    return a[:, :2].astype(int), a[:, 2:] / 100.0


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
