"""Clicked points: checking them, and reading and writing clicks files and the
original dense ``phase2`` tables.

Ground coordinates are metres in the robot frame; the original toolchain's CSV
files hold centimetres, converted here, once, at the edge.
"""

from __future__ import annotations

import csv
import io
import math
import re
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import yaml
from pydantic import BeforeValidator, Field, ValidationError, field_validator
from scipy.spatial import cKDTree

from visionmap.calibration.common import (
    MAX_GROUND_M,
    MAX_PIXEL_PX,
    MAX_POINTS,
    MIN_POINTS,
    CalibrationInputError,
    _atomic_write_text,
    _check_image_size,
)
from visionmap.schema import Schema, first_error, format_error
from visionmap.textfile import read_utf8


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


def _lines(text: str) -> list[str]:
    # Only \n, \r\n and \r end a line, as editors count them (str.splitlines also
    # splits at form feeds and other separators, which would shift line numbers).
    return re.split(r"\r\n|\r|\n", text)


def _load_clicks_csv(path: Path) -> tuple[np.ndarray, np.ndarray, list[int]]:
    return _parse_clicks_csv(read_utf8(path, error=CalibrationInputError), path)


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


def _pair(value: Any) -> tuple[float, float]:
    pair = _number_pair(value)
    if pair is None:
        raise ValueError(f"must be a pair of numbers, got {value!r}")
    return pair


def _image_size(value: Any) -> tuple[int, int]:
    size = _number_pair(value)
    if size is None or not all(math.isfinite(s) and s > 0 and s == int(s) for s in size):
        raise ValueError(f"must be [width, height] in pixels, got {value!r}")
    return int(size[0]), int(size[1])


_Pair = Annotated[tuple[float, float], BeforeValidator(_pair)]


class _ClickPoint(Schema):
    """``points[k]``: one clicked point; ``xy`` in the file's ``units.ground``."""

    uv: _Pair = Field(description="the pixel, [column, row]")
    xy: _Pair = Field(description="the ground point, [x forward, y left] in units.ground")


class _ClickUnits(Schema):
    ground: Literal["m", "cm", "mm"] = "m"
    pixels: Literal["px"] = "px"


class ClicksFile(Schema):
    """The schema of a clicks file's YAML form (:func:`load_clicks` shows one).

    Infinite values pass here, for :func:`validate_clicks` to name their line.
    """

    format: Literal["cachecons-clicks/1"] = CLICKS_FORMAT
    description: str = ""
    units: _ClickUnits = _ClickUnits()
    image_size: Annotated[tuple[int, int], BeforeValidator(_image_size)] | None = None
    points: list[_ClickPoint] = Field(description="a list of {uv: [u, v], xy: [x, y]}")

    @field_validator("points", mode="before")
    @classmethod
    def _points(cls, value: Any) -> Any:
        if not isinstance(value, list):
            raise ValueError(f"must be a list of {{uv: [u, v], xy: [x, y]}}, got {value!r}")
        if len(value) > MAX_POINTS:
            raise ValueError(f"too many points: at most {MAX_POINTS}, got {len(value)}")
        return value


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
    """The points of a clicks file's YAML form (through :class:`ClicksFile`) and their lines;
    a problem in a point names its line (``c.yaml: line 5: points[1].uv: ...``)."""
    text = read_utf8(path, error=CalibrationInputError)
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
        data = yaml.safe_load(text)
    except (yaml.YAMLError, RecursionError) as e:
        raise CalibrationInputError(f"{path}: not valid YAML: {e}") from None
    if not isinstance(data, dict) or not isinstance(node, yaml.MappingNode):
        raise CalibrationInputError(f"{path}: expected a mapping with keys 'units' and 'points'")
    pts_node = _yaml_mapping_keys(path, node).get("points")
    point_lines = (
        [pn.start_mark.line + 1 for pn in pts_node.value]
        if isinstance(pts_node, yaml.SequenceNode)
        else []
    )
    try:
        f = ClicksFile.model_validate(data)
    except ValidationError as e:
        loc = first_error(e)["loc"]
        where = str(path)
        if len(loc) > 1 and loc[0] == "points" and isinstance(loc[1], int):
            where += f": line {point_lines[loc[1]]}"
        raise CalibrationInputError(format_error(e, ClicksFile, source=where)) from None
    if image_size is not None and f.image_size is not None and f.image_size != tuple(image_size):
        raise CalibrationInputError(
            f"{path}: image_size: the file is for {f.image_size[0]}x{f.image_size[1]}, "
            f"but the image size is {image_size[0]}x{image_size[1]}"
        )
    scale = _YAML_GROUND_UNITS[f.units.ground]
    uv = [list(p.uv) for p in f.points]
    xy = [[p.xy[0] * scale, p.xy[1] * scale] for p in f.points]
    return (
        np.array(uv, float).reshape(-1, 2),
        np.array(xy, float).reshape(-1, 2),
        point_lines,
    )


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
    text = read_utf8(p, error=CalibrationInputError)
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
