"""Calibration without clicking: find the calibration grid's pucks in the robot's own image.

The paper's calibration (section 3.3) starts with a person clicking the 28
pucks of a 4x7 grid laid out in front of the robot.  ``find_grid`` finds them
instead, at sub-pixel precision, and pairs each with its place in the layout:

1. **Colours.**  The image is segmented with a palette (``perceive.segment``);
   every puck colour's 8-connected components are candidate discs.
2. **A first camera.**  An ideal equidistant fisheye (field of view across the
   width, height above the discs, pitch, horizontal principal point) is
   searched on a coarse grid of 9120 poses, each scored by how many layout
   points land within 0.35 of their neighbour spacing of a distinct disc, and
   the best three are refined (Nelder-Mead on the same score, softened).
3. **Pairing.**  The layout is projected through the camera and each point
   is paired with a disc by an optimal one-to-one assignment within 0.4 of
   the spacing (``scipy.optimize.linear_sum_assignment``); the camera is
   refitted to the pairs (``calibration.fit_camera``; with fewer than 12
   pairs, without the radial and aspect terms) and the pairing repeated until
   it no longer changes.
4. **Sub-pixel points.**  Each disc is measured where the camera predicts it
   (its outline: a circle of ``disc_radius_m`` around the place, projected):
   the centroid of the pixels of its colour within 1.5 px + 10 % of its size
   of that outline, weighted by saturation (full weight from 3/4 of the disc's
   own 90th-percentile saturation, none below 1/4; the pocket of the gripper
   and blurred edges are less saturated).  The centroid of a projected disc is
   not the projection of its centre (the near half looks larger), and a disc
   cut by the image's edge or the gripper body has its centroid moved; both
   are corrected by the same offset measured on the predicted outline,
   rasterised 8x8 per pixel and clipped to what is visible.  Measuring and
   refitting repeat three times.
5. **Confidence.**  A place is left out, and reported by its row, column and
   ground position, when its disc projects outside the lens or the image,
   less than half of it is in view, no pixel of a puck colour is near it, its
   coloured area is under half or over twice what the other discs' areas
   predict (merged with something, or hidden), or the final fit leaves it out
   as off the model.

The points are the projections of the discs' centres on the plane of the
discs (the tops of the pucks), as careful clicks are; the layout gives their
ground positions.  On the real SRV-1 images they agree with the clicked
points to 0.5-0.7 px (median) at 160x120, and their leave-one-out error is
about half the clicks' (``bench/calibration_accuracy.py``).

Examples
--------
The committed synthetic grid view, rendered through a known camera:

>>> from pathlib import Path
>>> import calib_data, cv2
>>> from visionmap.palette import builtin_palette_path, load_palette
>>> img = cv2.imread(str(Path(calib_data.__file__).parent / "synthetic" / "grid_160x120.png"))
>>> found = find_grid(img, palette=load_palette(builtin_palette_path("srv1")))
>>> len(found.pixels_uv), len(found.not_used())
(28, 0)

Every place is reported, found or not; the paper's grid lists its rows far to near:

>>> p = found.points[0]
>>> found.layout.describe(p.row, p.column), p.status
('row 1, column 1 (x 35.56 cm, y 30.48 cm)', 'found')
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal

import cv2
import numpy as np
from pydantic import BeforeValidator, ValidationInfo, field_validator
from scipy.optimize import linear_sum_assignment, minimize
from scipy.spatial import cKDTree

from visionmap import calibration as C
from visionmap import labels as L
from visionmap.camera import FisheyeCamera
from visionmap.errors import InputError
from visionmap.geometry import PUCK_DOT_RADIUS_M
from visionmap.palette import Palette
from visionmap.schema import SayKind, Schema, parse
from visionmap.synthetic import GRID_X_M, GRID_Y_M
from visionmap.textfile import read_yaml_file

MAX_GRID_POINTS = 400
"""The most places a layout may have (the paper's has 28)."""
MAX_GRID_EXTENT_M = 10.0
"""Layout coordinates beyond this (in x or y) are an error."""
LAYOUT_FORMAT = "cachecons-grid/1"


class GridLayoutError(InputError):
    """A grid layout (or its YAML file) is malformed; the message names the file and field."""


class GridNotFoundError(InputError):
    """Too few of the grid's pucks were found and paired with confidence to calibrate."""


# --------------------------------------------------------------------------- layout


@dataclass(frozen=True)
class GridLayout:
    """Where the calibration grid's pucks lie, in the robot frame.

    Attributes
    ----------
    rows_x_m : tuple of float
        Each row's distance ahead of the robot (ground x), in the order rows are
        numbered (the paper's: far to near).
    columns_y_m : tuple of float
        Each column's ground y (left positive), in the order columns are numbered
        (the paper's: left to right).
    absent : frozenset of (int, int)
        Places ``(row, column)`` (0-based) without a puck.
    disc_radius_m : float
        Radius of the coloured disc on each puck's top.
    """

    rows_x_m: tuple[float, ...]
    columns_y_m: tuple[float, ...]
    absent: frozenset[tuple[int, int]] = frozenset()
    disc_radius_m: float = PUCK_DOT_RADIUS_M

    def __post_init__(self) -> None:
        for name, values in (("rows_x_m", self.rows_x_m), ("columns_y_m", self.columns_y_m)):
            if not values or not all(
                isinstance(v, int | float) and math.isfinite(v) and abs(v) <= MAX_GRID_EXTENT_M
                for v in values
            ):
                raise GridLayoutError(
                    f"{name} must be 1 or more numbers within {MAX_GRID_EXTENT_M:g} m, "
                    f"got {values!r}"
                )
            if len(set(values)) != len(values):
                raise GridLayoutError(f"{name} must be distinct, got {values!r}")
        n_rows, n_cols = len(self.rows_x_m), len(self.columns_y_m)
        if n_rows * n_cols > MAX_GRID_POINTS:
            raise GridLayoutError(
                f"the grid has {n_rows}x{n_cols} = {n_rows * n_cols} places: at most "
                f"{MAX_GRID_POINTS}"
            )
        for r, c in self.absent:
            if not (0 <= r < n_rows and 0 <= c < n_cols):
                raise GridLayoutError(
                    f"absent place (row {r + 1}, column {c + 1}) is not in the "
                    f"{n_rows}x{n_cols} grid"
                )
        if len(self.places()) < C.MIN_POINTS:
            raise GridLayoutError(
                f"the grid has {len(self.places())} pucks: at least {C.MIN_POINTS} are needed"
            )
        if not (isinstance(self.disc_radius_m, int | float) and 0.001 <= self.disc_radius_m <= 0.5):
            raise GridLayoutError(
                f"disc_radius_m must be in 0.001..0.5 m, got {self.disc_radius_m!r}"
            )

    def places(self) -> tuple[tuple[int, int], ...]:
        """``(row, column)`` of every puck, 0-based, row by row."""
        return tuple(
            (r, c)
            for r in range(len(self.rows_x_m))
            for c in range(len(self.columns_y_m))
            if (r, c) not in self.absent
        )

    def points_m(self) -> np.ndarray:
        """(N, 2) float64 ground points of the places, in ``places()`` order."""
        return np.array(
            [(self.rows_x_m[r], self.columns_y_m[c]) for r, c in self.places()], dtype=float
        ).reshape(-1, 2)

    def to_yaml(self, *, description: str = "") -> str:
        """The layout as the YAML that :func:`load_grid_layout` reads (centimetres)."""
        lines = [f"format: {LAYOUT_FORMAT}"]
        if description:
            lines.append(f"description: {json.dumps(description)}")
        lines += [
            "units: cm",
            "rows: [" + ", ".join(f"{x * 100:.6g}" for x in self.rows_x_m) + "]",
            "columns: [" + ", ".join(f"{y * 100:.6g}" for y in self.columns_y_m) + "]",
        ]
        if self.absent:
            lines.append(
                "absent: [" + ", ".join(f"[{r + 1}, {c + 1}]" for r, c in sorted(self.absent)) + "]"
            )
        lines.append(f"disc_radius: {self.disc_radius_m * 100:.6g}")
        return "\n".join(lines) + "\n"

    def describe(self, row: int, column: int) -> str:
        """A place as a user reads it: 1-based row and column, and its ground position."""
        return (
            f"row {row + 1}, column {column + 1} (x {self.rows_x_m[row] * 100:.2f} cm, "
            f"y {self.columns_y_m[column] * 100:.2f} cm)"
        )


PAPER_GRID = GridLayout(GRID_X_M, GRID_Y_M)
"""The paper's grid: rows 35.56, 25.40, 15.24 and 5.08 cm ahead (far to near), columns
every 10.16 cm from 30.48 cm left to 30.48 cm right (REFERENCE section 7)."""

_UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}


def _numbers(value: Any, info: ValidationInfo) -> tuple[float, ...]:
    """``rows`` or ``columns``: a list of numbers (numbers written 1e3 are strings to
    YAML 1.1: strings that read as numbers count)."""
    unit = info.data.get("units", "m")
    if not isinstance(value, list) or not value or len(value) > MAX_GRID_POINTS:
        raise ValueError(f"must be a list of 1 to {MAX_GRID_POINTS} numbers ({unit})")
    try:
        if any(isinstance(x, bool) or not isinstance(x, int | float | str) for x in value):
            raise ValueError
        return tuple(float(x) for x in value)
    except (ValueError, OverflowError):
        raise ValueError(f"must be numbers ({unit}), got {value!r}") from None


class GridLayoutFile(Schema):
    """The schema of a grid layout YAML file (:func:`load_grid_layout` shows one).

    Lengths are in ``units``; rows and columns of ``absent`` count from 1.
    """

    say_kind: ClassVar[SayKind] = "always"

    format: Literal["cachecons-grid/1"] = LAYOUT_FORMAT
    description: str = ""
    units: Literal["m", "cm", "mm"] = "m"
    rows: Annotated[tuple[float, ...], BeforeValidator(_numbers)]
    columns: Annotated[tuple[float, ...], BeforeValidator(_numbers)]
    absent: tuple[tuple[int, int], ...] = ()
    disc_radius: float | None = None
    """The coloured disc's radius; :data:`PUCK_DOT_RADIUS_M` by default."""

    @field_validator("absent", mode="before")
    @classmethod
    def _pairs(cls, value: Any) -> tuple[tuple[int, int], ...]:
        if not isinstance(value, list) or not all(
            isinstance(a, list)
            and len(a) == 2
            and all(isinstance(i, int) and not isinstance(i, bool) for i in a)
            for a in value
        ):
            raise ValueError("must be a list of [row, column] pairs (from 1)")
        return tuple((a[0], a[1]) for a in value)

    @field_validator("disc_radius", mode="before")
    @classmethod
    def _radius(cls, value: Any, info: ValidationInfo) -> Any:
        if value is not None and (isinstance(value, bool) or not isinstance(value, int | float)):
            raise ValueError(f"must be a number ({info.data.get('units', 'm')}), got {value!r}")
        return value

    def layout(self) -> GridLayout:
        """The layout in metres, 0-based (its own checks raise without the file's name)."""
        scale = _UNITS[self.units]
        return GridLayout(
            rows_x_m=tuple(x * scale for x in self.rows),
            columns_y_m=tuple(y * scale for y in self.columns),
            absent=frozenset((r - 1, c - 1) for r, c in self.absent),
            disc_radius_m=(
                PUCK_DOT_RADIUS_M if self.disc_radius is None else self.disc_radius * scale
            ),
        )


def load_grid_layout(path: str | Path) -> GridLayout:
    """Read a grid layout from YAML.

    The form, with the paper's grid as the example::

        format: cachecons-grid/1
        units: cm                              # m, cm or mm
        rows: [35.56, 25.40, 15.24, 5.08]       # ground x of each row, ahead
        columns: [30.48, 20.32, 10.16, 0, -10.16, -20.32, -30.48]  # ground y, left +
        absent: [[4, 4]]                        # optional: [row, column] without a
                                                # puck, counted from 1
        disc_radius: 2.1                        # optional: the coloured disc's radius

    Rows and columns are numbered in the order given; the clicks file that
    ``calibrate --write-clicks`` writes lists the places in that order.

    Raises
    ------
    GridLayoutError
        Naming the file and the field.
    """
    p = Path(path)
    d = read_yaml_file(p, what="a grid layout", error=GridLayoutError)
    if not isinstance(d, dict):
        raise GridLayoutError(f"{p}: must be a mapping with keys 'rows' and 'columns'")
    layout_file = parse(GridLayoutFile, d, error=GridLayoutError, source=str(p))
    try:
        return layout_file.layout()
    except GridLayoutError as e:
        raise GridLayoutError(f"{p}: {e}") from None


# --------------------------------------------------------------------------- result


@dataclass(frozen=True)
class GridPoint:
    """One place of the grid and what was found there.

    Attributes
    ----------
    row, column : int
        0-based, in the layout's order.
    ground_xy_m : (float, float)
    pixel_uv : (float, float) or None
        The disc's centre, sub-pixel; None where it was not measured.
    status : str
        ``"found"`` (used), or why not: ``"outside"`` (projects outside the lens
        or the image), ``"hidden"`` (less than half of the disc in view),
        ``"missing"`` (no puck colour near it), ``"unsure"`` (its coloured area
        does not match), ``"off-model"`` (the fit leaves it out).
    detail : str
        The reason, for people.
    """

    row: int
    column: int
    ground_xy_m: tuple[float, float]
    pixel_uv: tuple[float, float] | None
    status: str
    detail: str = ""


@dataclass(frozen=True)
class GridFinding:
    """The pucks ``find_grid`` found and paired.

    Attributes
    ----------
    image_size : (int, int)
    layout : GridLayout
    points : tuple of GridPoint
        Every place of the layout, in ``layout.places()`` order.
    camera : FisheyeCamera
        The finder's own fit to the points it used.
    """

    image_size: tuple[int, int]
    layout: GridLayout
    points: tuple[GridPoint, ...]
    camera: FisheyeCamera = field(repr=False)

    def used(self) -> list[GridPoint]:
        """The places found with confidence."""
        return [p for p in self.points if p.status == "found"]

    def not_used(self) -> list[GridPoint]:
        """The places left out, each with its reason."""
        return [p for p in self.points if p.status != "found"]

    @property
    def pixels_uv(self) -> np.ndarray:
        """(K, 2) float64 pixels of the places used."""
        return np.array([p.pixel_uv for p in self.used()], float).reshape(-1, 2)

    @property
    def ground_xy_m(self) -> np.ndarray:
        """(K, 2) float64 ground points of the places used, metres."""
        return np.array([p.ground_xy_m for p in self.used()], float).reshape(-1, 2)

    def report_lines(self) -> list[str]:
        """What was found, and each place left out with its reason."""
        lay = self.layout
        lines = [
            f"grid: {len(self.used())} of {len(self.points)} pucks found and paired "
            f"({len(lay.rows_x_m)} rows x {len(lay.columns_y_m)} columns)"
        ]
        for p in self.not_used():
            lines.append(f"  not used: {lay.describe(p.row, p.column)}: {p.status}: {p.detail}")
        return lines


# --------------------------------------------------------------------------- finding

_SEARCH_FOV_DEG = (110.0, 130.0, 150.0, 170.0, 190.0, 210.0)
_SEARCH_HEIGHT_M = tuple(np.geomspace(0.02, 1.0, 16).tolist())
_SEARCH_PITCH_DEG = tuple(np.arange(-20.0, 71.0, 5.0).tolist())
_SEARCH_CX = (-0.08, -0.04, 0.0, 0.04, 0.08)
"""The first camera's search grid: fields of view across the width, heights above the
discs, downward pitches, and horizontal principal-point offsets (fractions of the width)."""
_THETA_MAX_RAD = math.radians(96.0)
_MATCH_GATE = 0.35
_PAIR_GATE = 0.4
_SUPERSAMPLE = 8


def _project_nominal(
    size: tuple[int, int],
    fov_deg: np.ndarray,
    height_m: np.ndarray,
    pitch_deg: np.ndarray,
    cx_frac: np.ndarray,
    xy: np.ndarray,
) -> np.ndarray:
    """(H, N, 2) pixels of the layout through H ideal equidistant cameras (NaN off the lens).

    The same maths as ``FisheyeCamera.project`` for ``rotvec = (pitch, 0, 0)``, at the
    robot-frame origin, ``height_m`` above the discs, vectorised over the cameras.
    """
    w, h = size
    f = w / np.radians(fov_deg)
    c, s = np.cos(np.radians(pitch_deg))[:, None], np.sin(np.radians(pitch_deg))[:, None]
    xc = np.broadcast_to(-xy[None, :, 1], (len(f), len(xy)))
    y0 = np.broadcast_to(height_m[:, None], (len(f), len(xy)))
    z0 = np.broadcast_to(xy[None, :, 0], (len(f), len(xy)))
    yc = c * y0 - s * z0
    zc = s * y0 + c * z0
    r = np.hypot(xc, yc)
    th = np.arctan2(r, zc)
    k = th / np.maximum(r, 1e-12)
    u = f[:, None] * xc * k + (w - 1) / 2 + cx_frac[:, None] * w
    v = f[:, None] * yc * k + (h - 1) / 2
    uv = np.stack([u, v], axis=-1)
    uv[th > _THETA_MAX_RAD] = np.nan
    return uv


def _nearest_spacing(uv: np.ndarray) -> np.ndarray:
    """(..., N) distance from each point to its nearest other point (inf if none)."""
    d = np.linalg.norm(uv[..., :, None, :] - uv[..., None, :, :], axis=-1)
    n = uv.shape[-2]
    d[..., np.arange(n), np.arange(n)] = np.inf
    d = np.where(np.isnan(d), np.inf, d)
    return np.asarray(d.min(axis=-1))


def _inside(uv: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    w, h = size
    with np.errstate(invalid="ignore"):
        return np.asarray(
            np.isfinite(uv).all(axis=-1)
            & (uv[..., 0] > -0.5)
            & (uv[..., 0] < w - 0.5)
            & (uv[..., 1] > -0.5)
            & (uv[..., 1] < h - 0.5)
        )


def _match_scores(
    uv: np.ndarray, tree: cKDTree, size: tuple[int, int]
) -> tuple[np.ndarray, np.ndarray]:
    """Per camera: distinct discs within ``_MATCH_GATE`` spacings of a point, and their cost."""
    n_cam, n = uv.shape[:2]
    inside = _inside(uv, size)
    masked = np.where(inside[..., None], uv, np.nan)
    s = _nearest_spacing(masked)
    q = np.where(inside[..., None], uv, 1e9).reshape(-1, 2)
    dist, j = tree.query(q)
    dist, j = dist.reshape(n_cam, n), j.reshape(n_cam, n)
    match = inside & np.isfinite(s) & (dist < _MATCH_GATE * np.where(np.isfinite(s), s, 0.0))
    jm = np.sort(np.where(match, j, -1), axis=1)
    distinct = ((jm[:, 1:] != jm[:, :-1]) & (jm[:, 1:] >= 0)).sum(axis=1) + (jm[:, 0] >= 0)
    cost = np.where(match, dist / np.where(match, s, 1.0), 0.0).sum(axis=1)
    return distinct, cost


def _first_camera(
    size: tuple[int, int], centres: np.ndarray, xy: np.ndarray
) -> tuple[FisheyeCamera, int]:
    """The best ideal camera of the search grid, refined; and how many discs it matches."""
    w, h = size
    tree = cKDTree(centres)
    grids = np.meshgrid(
        np.array(_SEARCH_FOV_DEG),
        np.array(_SEARCH_HEIGHT_M),
        np.array(_SEARCH_PITCH_DEG),
        np.array(_SEARCH_CX),
        indexing="ij",
    )
    fov, hgt, pitch, cx = (g.ravel() for g in grids)
    count = np.zeros(len(fov), int)
    cost = np.zeros(len(fov))
    step = max(1, 40_000 // max(len(xy), 1))
    for a in range(0, len(fov), step):
        sl = slice(a, a + step)
        uv = _project_nominal(size, fov[sl], hgt[sl], pitch[sl], cx[sl], xy)
        count[sl], cost[sl] = _match_scores(uv, tree, size)
    order = np.lexsort((cost, -count))

    def params_uv(p: np.ndarray) -> np.ndarray:
        return _project_nominal(
            size,
            np.array([p[0]]),
            np.array([math.exp(p[1])]),
            np.array([p[2]]),
            np.array([p[3]]),
            xy,
        )

    def soft(p: np.ndarray) -> float:
        uv = params_uv(p)[0]
        ok = _inside(uv, size)
        if ok.sum() < C.MIN_POINTS:
            return 1e6
        s = _nearest_spacing(uv[ok])
        d, _ = tree.query(uv[ok])
        return float((np.minimum(d / s, 0.5) ** 2).sum() + 0.25 * (len(xy) - ok.sum()))

    best: tuple[tuple[int, float], np.ndarray] | None = None
    for i in order[:3]:
        start = np.array([fov[i], math.log(hgt[i]), pitch[i], cx[i]])
        res = minimize(
            soft,
            start,
            method="Nelder-Mead",
            options={"xatol": 1e-3, "fatol": 1e-4, "maxiter": 600},
        )
        c, k = _match_scores(params_uv(res.x), tree, size)
        key = (int(c[0]), -float(k[0]))
        if best is None or key > best[0]:
            best = (key, res.x)
    assert best is not None  # the search grid is never empty
    p = best[1]
    cam = FisheyeCamera(
        image_size=size,
        f_px=w / math.radians(float(np.clip(p[0], 20.0, 340.0))),
        cx_px=(w - 1) / 2 + float(p[3]) * w,
        cy_px=(h - 1) / 2,
        rotvec=(math.radians(float(p[2])), 0.0, 0.0),
        position_m=(0.0, 0.0, math.exp(float(np.clip(p[1], -6.0, 3.0)))),
        theta_max_rad=_THETA_MAX_RAD,
    )
    return cam, best[0][0]


def _pair(
    cam: FisheyeCamera, centres: np.ndarray, xy: np.ndarray, size: tuple[int, int]
) -> np.ndarray:
    """(N,) index of the disc paired with each place (-1: none), one-to-one."""
    uv = cam.project(np.c_[xy, np.zeros(len(xy))])
    inside = _inside(uv, size)
    s = np.full(len(xy), np.inf)
    if inside.sum() >= 2:
        s[inside] = _nearest_spacing(uv[inside])
    gate = np.where(np.isfinite(s), _PAIR_GATE * s, 0.0)
    d = np.linalg.norm(np.where(inside[:, None], uv, 1e9)[:, None, :] - centres[None], axis=2)
    within = d < gate[:, None]
    out = -np.ones(len(xy), int)
    if not within.any():
        return out
    big = 1e6
    cost = np.where(within, (d / np.where(gate > 0, gate, 1.0)[:, None]) ** 2, big)
    r, c = linear_sum_assignment(cost)
    keep = cost[r, c] < big
    out[r[keep]] = c[keep]
    return out


def _fit(uv: np.ndarray, xy: np.ndarray, size: tuple[int, int]) -> C.ModelFit:
    opts = (
        C.ModelOptions()
        if len(uv) >= C.MIN_MODEL_INLIERS
        else C.ModelOptions(radial_terms=0, aspect=False)
    )
    return C.fit_camera(uv, xy, image_size=size, options=opts)


@dataclass(frozen=True)
class _Disc:
    centre_uv: np.ndarray  # corrected (projection of the disc's centre), or NaN
    area_px: float  # weighted coloured area
    predicted_px: float  # predicted visible area
    visible: float  # fraction of the predicted disc in view
    status: str
    detail: str


def _disc_outline(cam: FisheyeCamera, xy: np.ndarray, radius_m: float, n: int = 48) -> np.ndarray:
    a = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    pts = np.c_[xy[0] + radius_m * np.cos(a), xy[1] + radius_m * np.sin(a), np.zeros(n)]
    return cam.project(pts)


def _polygon_area(p: np.ndarray) -> float:
    x, y = p[:, 0], p[:, 1]
    return float(0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def _measure(
    cam: FisheyeCamera,
    xy: np.ndarray,
    radius_m: float,
    labels: np.ndarray,
    saturation: np.ndarray,
    visible: np.ndarray,
    components: np.ndarray,
    component_area: np.ndarray,
) -> _Disc:
    """Measure one disc where ``cam`` predicts it; see the module docstring, step 4."""
    h, w = labels.shape
    nan2 = np.full(2, np.nan)
    centre = cam.project(np.array([[xy[0], xy[1], 0.0]]))[0]
    outline = _disc_outline(cam, xy, radius_m)
    if not (np.isfinite(outline).all() and _inside(centre, (w, h))):
        return _Disc(nan2, 0.0, 0.0, 0.0, "outside", "it projects outside the lens or the image")
    extent = np.ptp(outline, axis=0)
    grow = 1.5 + 0.1 * float(min(extent))
    lo = np.maximum(np.floor(outline.min(axis=0) - grow - 1).astype(int), 0)
    hi = np.minimum(np.ceil(outline.max(axis=0) + grow + 2).astype(int), [w, h])
    if (hi <= lo).any():
        return _Disc(nan2, 0.0, 0.0, 0.0, "outside", "it projects outside the image")
    ww, hh = hi - lo
    ss = _SUPERSAMPLE
    fine = np.zeros((hh * ss, ww * ss), np.uint8)
    cv2.fillPoly(fine, [np.round((outline - lo + 0.5) * ss - 0.5).astype(np.int32)], (1,))
    cover = fine.reshape(hh, ss, ww, ss).mean(axis=(1, 3))
    seen = cover * visible[lo[1] : hi[1], lo[0] : hi[0]]
    full = _polygon_area(outline)
    frac = float(seen.sum()) / full if full > 0 else 0.0
    if frac < 0.5:
        return _Disc(
            nan2,
            0.0,
            float(seen.sum()),
            frac,
            "hidden",
            f"only {100 * frac:.0f} % of it is in view",
        )
    near = cv2.distanceTransform((cover <= 0).astype(np.uint8), cv2.DIST_L2, 3) <= grow
    lab = labels[lo[1] : hi[1], lo[0] : hi[0]]
    comp = components[lo[1] : hi[1], lo[0] : hi[0]]
    puck = near & (lab >= L.PUCK_BASE) & (lab < L.UNSEEN)
    # A component with most of its pixels away from here is another disc's (or a
    # distractor's) edge: its pixels do not count.
    ids, inside_count = np.unique(comp[puck], return_counts=True)
    foreign = ids[inside_count < 0.5 * component_area[ids]]
    puck &= ~np.isin(comp, foreign)
    if not puck.any():
        return _Disc(nan2, 0.0, float(seen.sum()), frac, "missing", "no puck colour near it")
    inside_labels = lab[(cover > 0.5) & puck]
    colour = int(np.bincount(inside_labels if len(inside_labels) else lab[puck]).argmax())
    mine = puck & (lab == colour)
    s = saturation[lo[1] : hi[1], lo[0] : hi[0]]
    s90 = float(np.percentile(s[mine], 90))
    weight = np.clip((s - 0.25 * s90) / max(0.5 * s90, 1e-9), 0.0, 1.0) * mine
    total = float(weight.sum())
    if total <= 0:
        return _Disc(nan2, 0.0, float(seen.sum()), frac, "missing", "no puck colour near it")
    vv, uu = np.mgrid[lo[1] : hi[1], lo[0] : hi[0]]
    observed = np.array([(weight * uu).sum(), (weight * vv).sum()]) / total
    predicted = np.array([(seen * uu).sum(), (seen * vv).sum()]) / float(seen.sum())
    return _Disc(observed - (predicted - centre), total, float(seen.sum()), frac, "found", "")


@dataclass(frozen=True, eq=False)
class _Scene:
    """What the image shows, for measuring discs.

    ``labels`` is the segmented image; ``saturation`` its HSV saturation,
    ``(H, W) float``; ``visible`` 1 where a pixel is in view and 0 behind the
    gripper, ``(H, W) float``; ``components`` numbers each pixel's candidate disc
    (0: none) across colours, ``(H, W) int32``; ``component_area`` their areas by
    number, ``(K + 1,) float``; ``centres`` the candidates large enough to count,
    ``(M, 2) float``.
    """

    labels: np.ndarray
    saturation: np.ndarray
    visible: np.ndarray
    components: np.ndarray
    component_area: np.ndarray
    centres: np.ndarray


def _scene(img: np.ndarray, palette: Palette, visible: np.ndarray) -> _Scene:
    """Step 1: segment the image; every puck colour's components are candidate discs."""
    from visionmap.perceive import segment

    h, w = img.shape[:2]
    labels = segment(img, palette)
    saturation = cv2.cvtColor(img, cv2.COLOR_BGR2HSV)[..., 1].astype(float)
    centres_l: list[np.ndarray] = []
    areas_l: list[np.ndarray] = []
    comps = np.zeros((h, w), np.int32)
    base = 0
    for k in range(len(palette.pucks)):
        mask = (labels == L.puck_label(k)).astype(np.uint8)
        count, comp_k, stats, cents = cv2.connectedComponentsWithStats(mask, connectivity=8)
        comps[comp_k > 0] = comp_k[comp_k > 0] + base
        base += count - 1
        centres_l.append(cents[1:count])
        areas_l.append(stats[1:count, cv2.CC_STAT_AREA])
    centres = np.concatenate(centres_l).reshape(-1, 2)
    areas = np.concatenate(areas_l)
    comp_area = np.concatenate([[0], areas]).astype(float)  # by component number
    min_area = max(2.0, 2.0 * (w / 160.0) ** 2)
    centres = centres[areas >= min_area]
    if len(centres) < C.MIN_POINTS:
        raise GridNotFoundError(
            f"only {len(centres)} discs of the palette's puck colours "
            f"({', '.join(palette.colours)}) in the image: is it the grid, and the right palette?"
        )
    return _Scene(labels, saturation, visible, comps, comp_area, centres)


def _settle_pairs(
    cam: FisheyeCamera, centres: np.ndarray, xy: np.ndarray, size: tuple[int, int]
) -> tuple[FisheyeCamera, np.ndarray]:
    """Step 3: pair the places with discs and refit the camera until the pairs settle.

    Returns the camera and the ``(N,)`` disc index of each place (-1: none).
    """
    n = len(xy)
    pairs = -np.ones(n, int)
    for it in range(12):
        new = _pair(cam, centres, xy, size)
        m = new >= 0
        if m.sum() < C.MIN_POINTS:
            raise GridNotFoundError(
                f"only {int(m.sum())} of the grid's {n} pucks could be paired with discs in the "
                f"image (need {C.MIN_POINTS}): is the layout right?"
            )
        cam = _fit(centres[new[m]], xy[m], size).camera
        if it > 0 and np.array_equal(new, pairs):
            break
        pairs = new
    return cam, pairs


def _mark_unsure(discs: list[_Disc]) -> list[_Disc]:
    """Step 5, in part: a found disc whose coloured area is under half or over twice what
    the other discs' areas predict is unsure."""
    used = np.array([d.status == "found" for d in discs])
    if used.sum() < 3:
        return discs
    ratio = np.array([d.area_px / d.predicted_px if d.predicted_px > 0 else 0.0 for d in discs])
    typical = float(np.median(ratio[used]))
    out = list(discs)
    for i in np.flatnonzero(used):
        rel = ratio[i] / typical
        if not 0.5 <= rel <= 2.0:
            d = out[i]
            out[i] = _Disc(
                d.centre_uv,
                d.area_px,
                d.predicted_px,
                d.visible,
                "unsure",
                f"its colour covers {rel:.2f} times the area the other discs predict "
                "(merged with something, or partly hidden)",
            )
    return out


def _refine(
    cam: FisheyeCamera,
    pairs: np.ndarray,
    xy: np.ndarray,
    radius_m: float,
    scene: _Scene,
    size: tuple[int, int],
) -> tuple[FisheyeCamera, list[_Disc], np.ndarray]:
    """Step 4: measure the paired discs where the camera predicts them and refit, thrice.

    Returns the camera, each place's disc, and the ``(N,) bool`` places the last fit
    kept.
    """
    n = len(xy)
    discs: list[_Disc] = []
    inliers = np.zeros(n, bool)
    paired = pairs >= 0
    for _ in range(3):
        discs = [
            _measure(
                cam,
                xy[i],
                radius_m,
                scene.labels,
                scene.saturation,
                scene.visible,
                scene.components,
                scene.component_area,
            )
            if paired[i]
            else _Disc(
                np.full(2, np.nan), 0.0, 0.0, 0.0, "missing", "no disc where the fit puts it"
            )
            for i in range(n)
        ]
        discs = _mark_unsure(discs)
        used = np.array([d.status == "found" for d in discs])
        if used.sum() < C.MIN_POINTS:
            break
        uv_used = np.array([discs[i].centre_uv for i in np.flatnonzero(used)])
        fit = _fit(uv_used, xy[used], size)
        cam = fit.camera
        inliers = np.zeros(n, bool)
        inliers[np.flatnonzero(used)[fit.inliers]] = True
    return cam, discs, inliers


def _grid_points(
    cam: FisheyeCamera,
    layout: GridLayout,
    xy: np.ndarray,
    discs: list[_Disc],
    inliers: np.ndarray,
) -> tuple[GridPoint, ...]:
    """Step 5: the places, and why any is left out."""
    n = len(xy)
    resid = np.linalg.norm(
        cam.project(np.c_[xy, np.zeros(n)])
        - np.array([d.centre_uv if d.status == "found" else (np.nan, np.nan) for d in discs]),
        axis=1,
    )
    points = []
    for k, ((row, col), d) in enumerate(zip(layout.places(), discs, strict=True)):
        status, detail = d.status, d.detail
        if status == "found" and not inliers[k]:
            status = "off-model"
            detail = (
                f"{resid[k]:.1f} px from where the fit to the others puts it"
                if np.isfinite(resid[k])
                else "the fit to the others puts it outside the lens"
            )
        uv = (
            None
            if not np.isfinite(d.centre_uv).all()
            else (float(d.centre_uv[0]), float(d.centre_uv[1]))
        )
        points.append(
            GridPoint(
                row=row,
                column=col,
                ground_xy_m=(float(xy[k, 0]), float(xy[k, 1])),
                pixel_uv=uv,
                status=status,
                detail=detail,
            )
        )
    return tuple(points)


def find_grid(
    image_bgr: np.ndarray,
    *,
    palette: Palette,
    layout: GridLayout = PAPER_GRID,
    gripper_body: np.ndarray | None = None,
) -> GridFinding:
    """Find the calibration grid's pucks in a robot's image and pair them with the layout.

    Parameters
    ----------
    image_bgr : (H, W, 3) uint8
        The robot's view of the grid.
    palette : Palette
        Its puck colours are the colours of the grid's discs.
    layout : GridLayout
        Where the pucks lie (default: the paper's 4x7 grid).
    gripper_body : (H, W) bool, optional
        Pixels the robot's own gripper hides: discs behind it are measured on what
        is left in view.

    Returns
    -------
    GridFinding

    Raises
    ------
    ValueError
        For an image that is not ``(H, W, 3) uint8`` or a mask of another size.
    GridNotFoundError
        When fewer than ``calibration.MIN_POINTS`` places can be paired.
    """
    img = np.asarray(image_bgr)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
        raise ValueError(f"image_bgr must be (H, W, 3) uint8, got {img.shape} {img.dtype}")
    h, w = img.shape[:2]
    size = C.check_image_size((w, h))
    visible = np.ones((h, w))
    if gripper_body is not None:
        body = np.asarray(gripper_body, bool)
        if body.shape != (h, w):
            raise ValueError(f"gripper_body must have shape {(h, w)}, got {body.shape}")
        visible = (~body).astype(float)
    scene = _scene(img, palette, visible)
    xy = layout.points_m()
    cam, _ = _first_camera(size, scene.centres, xy)
    cam, pairs = _settle_pairs(cam, scene.centres, xy, size)
    cam, discs, inliers = _refine(cam, pairs, xy, layout.disc_radius_m, scene, size)
    points = _grid_points(cam, layout, xy, discs, inliers)
    finding = GridFinding(image_size=size, layout=layout, points=points, camera=cam)
    if len(finding.used()) < C.MIN_POINTS:
        raise GridNotFoundError(
            f"only {len(finding.used())} of the grid's {len(xy)} pucks were found with "
            f"confidence (need {C.MIN_POINTS}): " + "; ".join(finding.report_lines()[1:])
        )
    return finding
