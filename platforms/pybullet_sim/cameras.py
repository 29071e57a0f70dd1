"""The simulator's two cameras and the region a robot sees.

``projected``
    The paper's own simulator camera (the original GridCamera): every
    calibrated pixel reports what lies on the floor at its ground point.  A
    world label raster is drawn once per control step and sampled for all
    robots in one remap.  The result is a label image for
    ``visionmap.perceive_labels``.
``rendered``
    The design's camera: pybullet's TinyRenderer draws the faces of a level
    cube map around the camera, and one precomputed remap turns them into an
    equidistant fisheye image (187 degrees across, BGR).  It is perceived
    exactly as a real robot's image is, with the sim palette.

Both cameras use the simulator's stored calibration (``calib_data/sim``),
made by the same procedure as a real robot's (``cachecons sim-calibrate``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import cv2
import numpy as np
import pybullet as p

from visionmap import labels as L
from visionmap.calibration import Calibration
from visionmap.camera import FisheyeCamera

RASTER_CELL_M = 0.003
"""Cell size of the projected camera's world label raster."""
FACE_PX_RANGE = (8, 512)
"""Allowed cube-face resolutions of the rendered camera (``face_px``), inclusive."""
FACE_PX_DEFAULT = 64
"""The rendered camera's default cube-face resolution."""
FEW_ROBOTS = 12
"""Up to this many robots the projected camera turns their poses in plain Python;
beyond it, in one batch of array operations (the same values, bit for bit)."""


@dataclass(frozen=True)
class ViewRegion:
    """Which calibrated pixels a simulated robot senses.

    ``mode="paper"`` (the default, for reproducing the paper) keeps the
    pixels whose ground point lies in the original simulator's calibrated
    region: ``x_min_m <= x <= x_max_m`` ahead and ``|y| <= y_abs_max_m`` to
    the sides (2.5-35.6 cm and +-30.5 cm).  ``mode="range"`` keeps every pixel
    whose ground point is within ``max_range_m`` of the robot, as far as the
    calibration reaches (the model calibration sees much further).

    Attributes
    ----------
    mode : {"paper", "range"}
    x_min_m, x_max_m, y_abs_max_m : float
    max_range_m : float
    """

    mode: str = "paper"
    x_min_m: float = 0.0252
    x_max_m: float = 0.3557
    y_abs_max_m: float = 0.3048
    max_range_m: float = 0.6

    def __post_init__(self) -> None:
        if self.mode not in ("paper", "range"):
            raise ValueError(f"view mode must be 'paper' or 'range', got {self.mode!r}")
        if not self.max_range_m > 0:
            raise ValueError(f"view max_range_m must be > 0, got {self.max_range_m}")
        if not self.x_max_m > self.x_min_m:
            raise ValueError(
                f"view x_max_m must exceed x_min_m, got {self.x_min_m}..{self.x_max_m}"
            )
        if not self.y_abs_max_m > 0:
            raise ValueError(f"view y_abs_max_m must be > 0, got {self.y_abs_max_m}")

    def mask(self, cal: Calibration) -> np.ndarray:
        """(H, W) bool: the pixels of ``cal`` that this region senses (the hole always)."""
        g = cal.lut.astype(float)
        ok = cal.valid.copy()
        with np.errstate(invalid="ignore"):
            if self.mode == "paper":
                inside = (
                    (g[..., 0] >= self.x_min_m)
                    & (g[..., 0] <= self.x_max_m)
                    & (np.abs(g[..., 1]) <= self.y_abs_max_m)
                )
            else:
                inside = np.hypot(g[..., 0], g[..., 1]) <= self.max_range_m
        return ok & (inside | cal.hole)

    def reach_m(self) -> float:
        """How far from the robot anything it senses can be.

        Examples
        --------
        >>> round(ViewRegion().reach_m(), 4)  # the paper's region's far corners
        0.4684
        >>> ViewRegion(mode="range", max_range_m=0.5).reach_m()
        0.5
        """
        if self.mode == "paper":
            return math.hypot(self.x_max_m, self.y_abs_max_m)
        return self.max_range_m


def restrict(cal: Calibration, view: ViewRegion) -> Calibration:
    """A copy of ``cal`` whose lut is NaN outside ``view``."""
    from dataclasses import replace

    lut = cal.lut.copy()
    lut[~view.mask(cal)] = np.nan
    return replace(cal, lut=lut)


# --------------------------------------------------------------------------- projected


def _hull_polygon_m() -> np.ndarray:
    from platforms.pybullet_sim.robot import ROBOT_HULL_XY_M

    return np.asarray(ROBOT_HULL_XY_M, dtype=float)


class _Drawn(NamedTuple):
    """What one ``ProjectedCamera.draw`` drew, for the next one to erase."""

    cells: np.ndarray  # the flat raster cells of the discs
    boxes: list[tuple[int, int, int, int]]  # per robot: rows r0:r1, columns c0:c1
    on_floor: bool  # whether all those disc cells are floor in the base raster


class _Stamp(NamedTuple):
    """A disc as the cells around its centre's cell (``ProjectedCamera._stamp``)."""

    offsets: np.ndarray  # (k,) flat raster offsets
    rows: np.ndarray  # (k,) the same as row offsets
    cols: np.ndarray  # and column offsets
    floor_around: np.ndarray  # (n * n,) bool: a disc centred in this cell covers only floor


def floor_raster(
    centres_m: np.ndarray, *, half_width_m: float, corner_radius_m: float
) -> np.ndarray:
    """The base raster of cells whose centres are ``(x, y) = (centres_m[j], -centres_m[i])``:
    ``OBSTACLE`` where ``rounded_square_sdf`` of the centre is > 0, else ``FLOOR``.

    Why: the raster holds the whole arena (5,000 x 5,000 cells at arena scale 8),
    and the signed distance of every cell centre took 3 s and 1.5 GB of float
    temporaries to build.  The distance is computed only in the four corner
    blocks, the cells beyond the corner arcs' centres in both x and y.  Elsewhere
    the rounded square's distance does not depend on the other coordinate
    (beside a straight wall it is ``(|x| - core) - r``, in the core square at most
    ``-r``), so it is that of the same column in the row ``y = 0``, or of the
    same row in the column ``x = 0``: the same floating-point operations on the
    same numbers give the same labels (``tests/test_projected_camera_oracle.py``
    checks them against every cell's distance).

    Parameters
    ----------
    centres_m : (n,) float64
        Cell centres along x (columns); rows have ``y = -centres_m[i]``.
    half_width_m, corner_radius_m : float
        The arena's rounded square.

    Returns
    -------
    (n, n) uint8
    """
    from platforms.pybullet_sim.arena import rounded_square_sdf

    def outside(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        points = np.column_stack([x, y])
        sdf = rounded_square_sdf(points, half_width_m=half_width_m, corner_radius_m=corner_radius_m)
        return sdf > 0

    c = np.asarray(centres_m, dtype=np.float64)
    x, y = c, -c
    zero = np.zeros_like(c)
    col_out, row_out = outside(x, zero), outside(zero, y)
    base = np.full((len(c), len(c)), L.FLOOR, np.uint8)
    base[row_out, :] = L.OBSTACLE
    base[:, col_out] = L.OBSTACLE
    core = half_width_m - corner_radius_m
    rows, cols = np.flatnonzero(np.abs(y) - core > 0), np.flatnonzero(np.abs(x) - core > 0)
    if len(rows) and len(cols):
        xx, yy = np.meshgrid(x[cols], y[rows])
        corner = outside(xx.ravel(), yy.ravel()).reshape(len(rows), len(cols))
        base[np.ix_(rows, cols)] = np.where(corner, L.OBSTACLE, L.FLOOR)
    return base


class ProjectedCamera:
    """The original GridCamera: each pixel looks up the floor at its ground point.

    Parameters
    ----------
    cal : Calibration
        The camera's calibration, already restricted to the view region.
    half_width_m, corner_radius_m : float
        The arena's rounded square; outside it a pixel sees ``OBSTACLE``.
    cell_m : float
        Raster cell size.
    """

    def __init__(
        self,
        cal: Calibration,
        *,
        half_width_m: float,
        corner_radius_m: float,
        cell_m: float = RASTER_CELL_M,
    ) -> None:
        self.cal = cal
        self.cell_m = cell_m
        self.half_width_m = half_width_m
        w, h = cal.image_size
        self.shape = (h, w)
        sense = cal.valid
        self.pix = np.flatnonzero(sense.ravel())
        pts = cal.lut.reshape(-1, 2)[self.pix].astype(np.float64)
        # The robot's own hull is never seen from its own camera (the original
        # skipped its own body); those pixels see what lies below: floor.
        hull = _hull_polygon_m()
        self._own_pix = np.flatnonzero(_points_in_convex_polygon(pts, hull))
        # C order: the matrix product in samples() is twice as fast as with the
        # transposed layout (the same values).
        self._pts_h = np.ascontiguousarray(np.vstack([pts.T, np.ones(len(pts))]), np.float32)
        margin = 0.05
        n = math.ceil(2 * (half_width_m + margin) / cell_m)
        self.raster_n = n
        self.origin_m = half_width_m + margin
        # Base raster: the arena floor, walls outside it.
        c = (np.arange(n) + 0.5) * cell_m - self.origin_m
        self.base = floor_raster(c, half_width_m=half_width_m, corner_radius_m=corner_radius_m)
        self.raster = self.base.copy()
        self._hull_xy = [tuple(v) for v in _hull_polygon_m().tolist()]
        self._hull_arrays = tuple(_hull_polygon_m().T[:, None, :])  # hx, hy: (1, V) each
        self._drawn = _Drawn(np.zeros(0, np.intp), [], True)  # what the last draw() drew
        self._labels: tuple[tuple[bytes, int], np.ndarray] | None = None
        self._stamps: dict[float, _Stamp] = {}  # per disc radius
        self._flat_pix: dict[int, np.ndarray] = {}  # image indices, per robot count

    def draw(
        self,
        puck_xy_m: np.ndarray,
        puck_colour: np.ndarray,
        robot_poses: np.ndarray | list,
        *,
        disc_radius_m: float,
    ) -> None:
        """Redraw the world raster: the base raster (the arena's floor, walls outside
        it), each puck's disc on it in turn, then every robot's hull on top.

        Cell ``(i, j)`` has its centre at ``x = (j + 0.5) * cell_m - origin_m`` and
        ``y = origin_m - (i + 0.5) * cell_m``.  A disc is the cells whose offsets
        ``(di, dj)`` from the cell that holds the puck's centre have ``(di**2 +
        dj**2) * cell_m**2 <= disc_radius_m**2`` (3 mm cells, a third of a pixel's
        footprint at 20 cm); a hull is filled by OpenCV's ``fillPoly`` with its
        vertices at 4 bits of sub-cell precision, cell centres at integer
        coordinates.  Nothing is drawn beyond the raster.

        Parameters
        ----------
        puck_xy_m : (P, 2) float
            Puck centres, arena frame.
        puck_colour : (P,) int
            Colour index per puck.
        robot_poses : (R, 3) float, or a list of ``(x, y, theta)`` rows
        disc_radius_m : float
            Radius of the coloured disc that the camera sees on a puck.
        """
        # Only the cells drawn last time are reset, not the whole 0.4 MB raster,
        # whose copy also evicts the perception tables from the CPU caches.
        self._erase(self._drawn)
        cells, on_floor = self._draw_discs(puck_xy_m, puck_colour, disc_radius_m)
        boxes = self._draw_hulls(robot_poses)
        self._drawn = _Drawn(cells, boxes, on_floor)

    def _erase(self, drawn: _Drawn) -> None:
        """Reset what ``drawn`` drew to the base raster: its disc cells (to floor,
        without reading the base raster, where they all were floor in it), then the
        boxes around its hulls."""
        raster, base = self.raster, self.base
        cells, boxes, on_floor = drawn
        if on_floor:
            raster.reshape(-1)[cells] = L.FLOOR
        else:
            raster.reshape(-1)[cells] = base.reshape(-1)[cells]
        for r0, r1, c0, c1 in boxes:
            raster[r0:r1, c0:c1] = base[r0:r1, c0:c1]

    def _draw_discs(
        self, puck_xy_m: np.ndarray, puck_colour: np.ndarray, radius_m: float
    ) -> tuple[np.ndarray, bool]:
        """Stamp every puck's disc, puck by puck (a later one covers an earlier one);
        return the flat cells drawn, and whether they all are floor in the base raster."""
        xy = np.asarray(puck_xy_m, dtype=np.float64).reshape(-1, 2)
        if not len(xy):
            return np.zeros(0, np.intp), True
        stamp = self._stamp(radius_m)
        labels = self._stamp_labels(puck_colour, stamp.offsets.size)
        n = self.raster_n
        inv = 1.0 / self.cell_m
        o = self.origin_m
        # (40 pucks: plain Python beats a dozen small numpy calls.)
        flat_xy = xy.ravel().tolist()
        if max(map(abs, flat_xy)) > o - radius_m - 2.0 * self.cell_m:
            cells, labels = self._clipped_discs(flat_xy, stamp, labels)
            on_floor = False
        else:
            # Every disc lies inside the raster (an arena's pucks always do): the
            # stamp's flat offsets around each puck's cell.
            cell = np.array(
                [
                    int((o - y) * inv) * n + int((x + o) * inv)
                    for x, y in zip(flat_xy[0::2], flat_xy[1::2], strict=True)
                ],
                np.intp,
            )
            cells = (cell[:, None] + stamp.offsets[None, :]).ravel()
            on_floor = bool(stamp.floor_around.take(cell).all())
        self.raster.reshape(-1)[cells] = labels
        return cells, on_floor

    def _clipped_discs(
        self, flat_xy: list[float], stamp: _Stamp, labels: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The flat cells and labels of discs near or beyond the raster's edge: only
        their cells inside the raster."""
        n = self.raster_n
        inv = 1.0 / self.cell_m
        o = self.origin_m
        xs, ys = flat_xy[0::2], flat_xy[1::2]
        rows = np.array([math.floor((o - y) * inv) for y in ys])[:, None] + stamp.rows
        cols = np.array([math.floor((x + o) * inv) for x in xs])[:, None] + stamp.cols
        inside = (rows >= 0) & (rows < n) & (cols >= 0) & (cols < n)
        return (rows * n + cols)[inside].astype(np.intp), labels.reshape(len(xs), -1)[inside]

    def _draw_hulls(self, robot_poses: np.ndarray | list) -> list[tuple[int, int, int, int]]:
        """Fill every robot's hull with ``ROBOT``; return per robot the box of cells
        (rows ``r0:r1``, columns ``c0:c1``) that its fill may have drawn.

        All hulls go to one ``fillPoly`` call, which fills by the even-odd rule: where
        two hulls overlap (robots pressed together), the overlap stays unfilled.
        (Filling them one by one would change trials; see
        ``tests/test_projected_camera_oracle.py``.)
        """
        poses = _pose_rows(robot_poses)
        if not poses:
            return []
        if len(poses) <= FEW_ROBOTS:
            pts, boxes = self._hulls_few(poses)
        else:
            us, vs = self._hull_vertices(poses)
            n = self.raster_n
            # The hulls' bounding boxes in cells, widened by what fillPoly may round to.
            r0 = np.clip((vs.min(axis=1) >> 4) - 2, 0, n).tolist()
            r1 = np.clip((vs.max(axis=1) >> 4) + 3, 0, n).tolist()
            c0 = np.clip((us.min(axis=1) >> 4) - 2, 0, n).tolist()
            c1 = np.clip((us.max(axis=1) >> 4) + 3, 0, n).tolist()
            pts = np.stack([us, vs], axis=-1).astype(np.int32)
            boxes = list(zip(r0, r1, c0, c1, strict=True))
        # One (R, V, 2) array: OpenCV takes each row as a polygon (the stubs ask for a
        # sequence of arrays, which costs a conversion per robot).
        cv2.fillPoly(self.raster, pts, L.ROBOT, cv2.LINE_8, 4)  # type: ignore[call-overload]
        return boxes

    def _hulls_few(self, poses: list) -> tuple[np.ndarray, list[tuple[int, int, int, int]]]:
        """The hull vertices ``(R, V, 2) int32`` and boxes of :meth:`_draw_hulls`, robot
        by robot in plain Python, which beats small numpy calls for a few robots of a
        few vertices each (the values of :meth:`_hull_vertices`)."""
        n = self.raster_n
        inv = 1.0 / self.cell_m
        o = self.origin_m
        boxes: list[tuple[int, int, int, int]] = []
        polys = []
        hull = self._hull_xy
        for x, y, th in poses:
            c, s = math.cos(th), math.sin(th)
            us = [round(((x + c * hx - s * hy + o) * inv - 0.5) * 16.0) for hx, hy in hull]
            vs = [round(((o - (y + s * hx + c * hy)) * inv - 0.5) * 16.0) for hx, hy in hull]
            polys.append(list(zip(us, vs, strict=True)))
            boxes.append(
                (
                    min(max((min(vs) >> 4) - 2, 0), n),
                    min(max((max(vs) >> 4) + 3, 0), n),
                    min(max((min(us) >> 4) - 2, 0), n),
                    min(max((max(us) >> 4) + 3, 0), n),
                )
            )
        return np.array(polys, np.int32), boxes

    def _hull_vertices(self, poses: list) -> tuple[np.ndarray, np.ndarray]:
        """Every robot's hull vertices in raster cells with 4 fractional bits
        (fillPoly's sub-cell precision), as ``(R, V)`` int64 columns ``us`` and rows ``vs``.

        All robots in one set of array operations, each term in the order of the
        per-robot formula ``round(((x + c hx - s hy + o) / cell - 0.5) * 16)``, so
        the vertices are those of drawing robot by robot, bit for bit (``np.rint``
        rounds halves to even as Python's ``round`` does; cos and sin come from
        ``math``, as in :func:`platforms.pybullet_sim.robot.camera_pose_rows`).
        """
        inv = 1.0 / self.cell_m
        o = self.origin_m
        x, y, th = (np.array(col, np.float64)[:, None] for col in zip(*poses, strict=True))
        c = np.array([math.cos(t) for t in th[:, 0].tolist()])[:, None]
        s = np.array([math.sin(t) for t in th[:, 0].tolist()])[:, None]
        hx, hy = self._hull_arrays
        us = np.rint(((x + c * hx - s * hy + o) * inv - 0.5) * 16.0).astype(np.int64)
        vs = np.rint(((o - (y + s * hx + c * hy)) * inv - 0.5) * 16.0).astype(np.int64)
        return us, vs

    def _stamp_labels(self, puck_colour: np.ndarray, size: int) -> np.ndarray:
        """The label of every stamped cell, ``size`` per puck (kept while the colour list
        stays the same: it does for a whole trial)."""
        key = (np.asarray(puck_colour).tobytes(), size)
        got = self._labels
        if got is None or got[0] != key:
            lab = (L.PUCK_BASE + np.asarray(puck_colour, np.intp)).astype(np.uint8)
            got = (key, np.repeat(lab, size))
            self._labels = got
        return got[1]

    def _stamp(self, radius_m: float) -> _Stamp:
        """The disc of ``radius_m`` as offsets from its centre's cell (made once per
        radius)."""
        got = self._stamps.get(radius_m)
        if got is None:
            k = math.ceil(radius_m / self.cell_m) + 1
            off = np.arange(-k, k + 1)
            dr, dc = np.meshgrid(off, off, indexing="ij")
            inside = (dr**2 + dc**2) * self.cell_m**2 <= radius_m**2
            # The disc is symmetric: an erosion by it is the minimum over its cells.
            floor_around = cv2.erode(
                (self.base == L.FLOOR).astype(np.uint8),
                inside.astype(np.uint8),
                borderType=cv2.BORDER_CONSTANT,
                borderValue=0,
            )
            got = _Stamp(
                offsets=(dr[inside] * self.raster_n + dc[inside]).astype(np.intp),
                rows=dr[inside],
                cols=dc[inside],
                floor_around=floor_around.reshape(-1) > 0,
            )
            self._stamps[radius_m] = got
        return got

    def samples(self, robot_poses: np.ndarray | list) -> np.ndarray:
        """What every sensing pixel of every robot sees: ``(R, n) uint8`` labels of the
        pixels ``np.flatnonzero(cal.valid)``, from the current raster (one remap)."""
        poses = _pose_rows(robot_poses)
        nr = len(poses)
        inv = 1.0 / self.cell_m
        o = self.origin_m
        # Raster coordinates are an affine map of the robot-frame points: one matmul.
        # Rows 0..R-1 give raster columns, rows R..2R-1 raster rows, so that both
        # halves of the product are contiguous maps.  (cos and sin from math, as
        # everywhere the poses are turned; math's are numpy's.  A few robots: the
        # rows are built in plain Python, which beats small numpy calls.)
        if nr <= FEW_ROBOTS:
            cols, rows = [], []
            for x, y, th in poses:
                c, s = math.cos(th), math.sin(th)
                cols.append((c * inv, -s * inv, (x + o) * inv - 0.5))
                rows.append((-s * inv, -c * inv, (o - y) * inv - 0.5))
            m = np.array(cols + rows, np.float32).reshape(2 * nr, 3)
        else:
            x, y, th = (np.array(col, np.float64) for col in zip(*poses, strict=True))
            c = np.array([math.cos(t) for t in th.tolist()])
            s = np.array([math.sin(t) for t in th.tolist()])
            cols_a = np.column_stack([c * inv, -s * inv, (x + o) * inv - 0.5])
            rows_a = np.column_stack([-s * inv, -c * inv, (o - y) * inv - 0.5])
            m = np.vstack([cols_a, rows_a]).astype(np.float32)
        q = m @ self._pts_h  # (2R, n)
        # One map row per robot: cv2.remap takes maps of fewer than 32,767 columns
        # (SHRT_MAX), and a single row of R * n pixels passes that from 7 robots.
        got = cv2.remap(
            self.raster,
            q[:nr],
            q[nr:],
            cv2.INTER_NEAREST,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=L.OBSTACLE,
        )
        if len(self._own_pix):
            got[:, self._own_pix] = L.FLOOR
        return got

    def images(self, samples: np.ndarray) -> np.ndarray:
        """Full label images ``(R, H, W)`` from ``samples`` (UNSEEN where a pixel sees no floor)."""
        nr = samples.shape[0]
        h, w = self.shape
        idx = self._flat_pix.get(nr)
        if idx is None:
            idx = (self.pix[None, :] + h * w * np.arange(nr)[:, None]).ravel()
            self._flat_pix[nr] = idx
        out = np.full(nr * h * w, L.UNSEEN, np.uint8)
        out[idx] = samples.reshape(-1)
        return out.reshape(nr, h, w)


def _pose_rows(robot_poses: Any) -> list:
    """Robot poses ``(R, 3)`` as a list of ``(x, y, theta)`` rows (a list is taken as is)."""
    if isinstance(robot_poses, list):
        return robot_poses
    return np.asarray(robot_poses, dtype=np.float64).reshape(-1, 3).tolist()


def _points_in_convex_polygon(pts: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """(N,) bool: points inside a convex polygon given counter-clockwise or clockwise
    (on the same side of every edge).

    Examples
    --------
    >>> square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    >>> _points_in_convex_polygon(np.array([[0.5, 0.5], [1.5, 0.5]]), square).tolist()
    [True, False]
    """
    a = poly
    b = np.roll(poly, -1, axis=0)
    cross = (b[None, :, 0] - a[None, :, 0]) * (pts[:, None, 1] - a[None, :, 1]) - (
        b[None, :, 1] - a[None, :, 1]
    ) * (pts[:, None, 0] - a[None, :, 0])
    return np.all(cross >= 0, axis=1) | np.all(cross <= 0, axis=1)


# --------------------------------------------------------------------------- rendered


def _place(atlas: np.ndarray, img: np.ndarray, x0: int) -> None:
    """Put a face image at column ``x0``, row 1 of the atlas, with a 1-pixel border
    that repeats its edge pixels."""
    h, w = img.shape[:2]
    atlas[1 : h + 1, x0 : x0 + w] = img
    atlas[0, x0 : x0 + w] = img[0]
    atlas[h + 1, x0 : x0 + w] = img[-1]
    atlas[0 : h + 2, x0 - 1] = atlas[0 : h + 2, x0]
    atlas[0 : h + 2, x0 + w] = atlas[0 : h + 2, x0 + w - 1]


# Cube faces in the robot frame: (forward, up) unit vectors.  The cube turns
# with the robot's heading but stays level.
FACES = {
    "front": ((1.0, 0.0, 0.0), (0.0, 0.0, 1.0)),
    "left": ((0.0, 1.0, 0.0), (0.0, 0.0, 1.0)),
    "right": ((0.0, -1.0, 0.0), (0.0, 0.0, 1.0)),
    "down": ((0.0, 0.0, -1.0), (1.0, 0.0, 0.0)),
    "up": ((0.0, 0.0, 1.0), (-1.0, 0.0, 0.0)),
    "back": ((-1.0, 0.0, 0.0), (0.0, 0.0, 1.0)),
}


_SHADING = {
    "flags": p.ER_NO_SEGMENTATION_MASK,
    "shadow": 0,
    "lightDirection": [0.3, 0.2, 1.0],
    "lightAmbientCoeff": 0.75,
    "lightDiffuseCoeff": 0.3,
    "lightSpecularCoeff": 0.0,
}
"""getCameraImage options of the rendered camera's colour images."""


def _best_face_dot(rays: np.ndarray, ok: np.ndarray, names: list[str]) -> np.ndarray:
    """Per ray, its largest dot product with the axes of the faces ``names``: every
    output pixel takes the face whose axis is closest to its ray (-inf where the
    ray is not ``ok``)."""
    best = np.full(len(rays), -np.inf)
    for nm in names:
        dot = rays @ np.array(FACES[nm][0])
        take = ok & (dot > best)
        best[take] = dot[take]
    return best


@dataclass(frozen=True)
class _Face:
    name: str
    forward: np.ndarray
    up: np.ndarray
    size: int  # of the full face, square
    x0: int  # column offset in the atlas
    cols: tuple[int, int]  # the window of the full face that is rendered:
    rows: tuple[int, int]  # columns and rows [start, stop)
    projection: tuple[float, ...]

    @property
    def width(self) -> int:
        return self.cols[1] - self.cols[0]

    @property
    def height(self) -> int:
        return self.rows[1] - self.rows[0]


class RenderedCamera:
    """A fisheye view rendered with TinyRenderer from a level cube map.

    Parameters
    ----------
    client : int
        pybullet client id.
    camera : FisheyeCamera
        The simulated lens and its mount on the robot (robot frame).
    face_px : int
        Resolution of the front cube face (square, 90 degrees).  The side faces
        get ``side_fraction`` of it and the down face, which sees only the
        gripper, ``down_fraction``.  The sides see the floor beside the robot
        as obliquely as the front sees it ahead, so they get the same
        resolution by default: at 0.75 the pucks beside the robot blurred, and
        10 % of the pucks within 35 cm were reported by this camera or the
        projected one only, against 3 % at 1.0 (24 random scenes).
    floor_only : bool
        Render only what lies below the horizon (the lower halves of the
        side faces, and the down face): everything perception uses, at about
        half the cost.  The rest of the image is a flat grey.
    cull : callable, optional
        Called before each robot's render as ``cull(robot_index)`` to hide
        shapes that cannot appear in its view.
    """

    SKY_BGR = (150, 150, 150)

    def __init__(
        self,
        client: int,
        camera: FisheyeCamera,
        *,
        face_px: int = FACE_PX_DEFAULT,
        floor_only: bool = True,
        side_fraction: float = 1.0,
        down_fraction: float = 0.5,
        near_m: float = 0.004,
        far_m: float = 3.0,
    ) -> None:
        lo, hi = FACE_PX_RANGE
        if not (isinstance(face_px, int) and lo <= face_px <= hi):
            raise ValueError(f"face_px must be in {lo}..{hi}, got {face_px!r}")
        self.client = client
        self.camera = camera
        self.near_m = near_m
        self.far_m = far_m
        self.floor_only = floor_only
        self.interpolation = cv2.INTER_LINEAR
        w, h = camera.image_size
        self.image_size = (w, h)
        u, v = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
        rays = camera.rays(np.c_[u.ravel(), v.ravel()])  # robot frame
        names = ["front", "left", "right", "down"] + ([] if floor_only else ["up", "back"])
        ok = np.isfinite(rays).all(axis=1)
        best = _best_face_dot(rays, ok, names)
        mx = np.full(len(rays), -1.0, np.float32)
        my = np.full(len(rays), -1.0, np.float32)
        faces: list[_Face] = []
        x0 = 0
        for nm in names:
            frac = {"front": 1.0, "down": down_fraction}.get(nm, side_fraction)
            size = max(8, 2 * round(face_px * frac / 2))
            lower = floor_only and nm in ("front", "left", "right", "back")
            placed = self._place_face(nm, size, lower, rays, ok, best, x0)
            if placed is None:
                continue  # the lens sees nothing through this face (the back one)
            fc, sel, col, row = placed
            faces.append(fc)
            mx[sel] = col - fc.cols[0] + fc.x0
            my[sel] = row - fc.rows[0]
            x0 += fc.width + 2
        self.faces = faces
        self.atlas_w = x0
        self.atlas_h = max(fc.height for fc in faces) + 2
        self.map_x = mx.reshape(h, w)
        self.map_y = my.reshape(h, w)

    def _place_face(
        self,
        name: str,
        size: int,
        lower: bool,
        rays: np.ndarray,
        ok: np.ndarray,
        best: np.ndarray,
        x0: int,
    ) -> tuple[_Face, np.ndarray, np.ndarray, np.ndarray] | None:
        """The cube face ``name`` (``size`` pixels square, its lower half only if
        ``lower``) placed in the atlas at column ``x0``: the face, the output pixels
        it serves, and their columns and rows in the full face; None if the lens
        sees nothing through it."""
        f, up = (np.array(a) for a in FACES[name])
        right = np.cross(f, up)
        dot = rays @ f
        sel = np.flatnonzero(ok & (dot >= best - 1e-12) & (dot > 0))
        tx = (rays[sel] @ right) / dot[sel]
        ty = (rays[sel] @ up) / dot[sel]
        if lower:
            sel, tx, ty = sel[ty <= 0], tx[ty <= 0], ty[ty <= 0]  # above: not rendered
        if len(sel) == 0:
            return None
        # Full-face pixel coordinates.  TinyRenderer samples pixel (i, j) at
        # viewport coordinate (i, j), not (i + 0.5, j + 0.5), and flips rows as
        # size - 1 - y (measured); the atlas border adds the other half pixel.
        col = (tx + 1.0) * 0.5 * size
        row = (1.0 - ty) * 0.5 * size
        # Render only the window of the face that the lens uses (the sides beyond
        # the lens's 93.5 degrees, and the sky of the lower-only faces, are left
        # out): a window of whole pixels, so its pixels are the full face's.
        c0 = min(max(math.floor(col.min()) - 1, 0), size - 1)
        c1 = min(math.floor(col.max()) + 2, size)
        r0 = size // 2 if lower else min(max(math.floor(row.min()) - 1, 0), size - 1)
        r1 = min(math.floor(row.max()) + 2, size)
        n = self.near_m
        projection = p.computeProjectionMatrix(
            n * (-1.0 + 2.0 * c0 / size),
            n * (-1.0 + 2.0 * c1 / size),
            n * (1.0 - 2.0 * r1 / size),
            n * (1.0 - 2.0 * r0 / size),
            self.near_m,
            self.far_m,
            physicsClientId=self.client,
        )
        # Each face sits in the atlas with a 1-pixel border that repeats its own
        # edge, so that interpolation at a face's edge never reads its neighbour.
        return _Face(name, f, up, size, x0 + 1, (c0, c1), (r0, r1), projection), sel, col, row

    def _face_images(self, pose: tuple[float, float, float], **options):
        """Per cube face of a robot at ``pose``: ``(face, getCameraImage(...) of its window)``."""
        x, y, th = pose
        c, s = math.cos(th), math.sin(th)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        eye = np.array([x, y, 0.0]) + rot @ np.asarray(self.camera.position_m, float)
        for fc in self.faces:
            view = p.computeViewMatrix(
                eye.tolist(),
                (eye + rot @ fc.forward).tolist(),
                (rot @ fc.up).tolist(),
                physicsClientId=self.client,
            )
            yield (
                fc,
                p.getCameraImage(
                    fc.width,
                    fc.height,
                    view,
                    fc.projection,
                    renderer=p.ER_TINY_RENDERER,
                    physicsClientId=self.client,
                    **options,
                ),
            )

    def render(self, pose: tuple[float, float, float]) -> np.ndarray:
        """The BGR fisheye image ``(H, W, 3) uint8`` of a robot at ``pose`` (arena frame)."""
        atlas = np.empty((self.atlas_h, self.atlas_w, 3), np.uint8)
        atlas[:] = self.SKY_BGR
        for fc, (_, _, rgba, _, _) in self._face_images(pose, **_SHADING):
            img = np.asarray(rgba, np.uint8).reshape(fc.height, fc.width, 4)
            _place(atlas, img[:, :, 2::-1], fc.x0)
        return cv2.remap(
            atlas,
            self.map_x,
            self.map_y,
            self.interpolation,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=self.SKY_BGR,
        )

    def segmentation(self, pose: tuple[float, float, float]) -> np.ndarray:
        """The pybullet body id seen by every fisheye pixel ``(H, W) int32`` (-1: none)."""
        atlas = np.full((self.atlas_h, self.atlas_w), -1, np.int32)
        for fc, (_, _, _, _, seg) in self._face_images(pose):
            seg = np.asarray(seg, np.int32).reshape(fc.height, fc.width)
            body = np.where(seg >= 0, seg & ((1 << 24) - 1), -1)
            _place(atlas, body, fc.x0)
        out = cv2.remap(
            atlas.astype(np.float32),
            self.map_x,
            self.map_y,
            cv2.INTER_NEAREST,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=-1,
        )
        return out.astype(np.int32)
