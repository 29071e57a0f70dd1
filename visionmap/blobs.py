"""Blobs: the 8-connected components of each puck colour (step 3 of ``visionmap.perceive``).

Perception labels the puck pixels of a whole batch of robots at once, in the stacked
view of their crops (``perceive._View``), then gives each blob to the robot whose rows
hold it and looks up its ground point.  This module does that work; the rules per
blob stay in ``visionmap.perceive``.

Two steps here are speed tricks for large batches, each with a plain reference that
``tests/test_perception_batching.py`` checks it against:

- ``compact_rows``: the labelling runs on the rows that hold puck pixels only, with
  one blank row wherever rows were left out.  In a batch of 64 robots three rows in
  four hold no puck pixel, and the labelling's cost is its image's size.
- ``_place_blobs_batched``: above ``FEW_BLOBS`` blobs, each blob's robot, centroid in
  its robot's crop, gripper-hole test and ground point come from a few array
  operations over all blobs instead of a Python loop per blob.  The same float
  operations in the same order, so the same numbers.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import cv2
import numpy as np

from visionmap import labels as L

FEW_BLOBS = 24
"""Up to this many blobs in a batch (a few robots), ``place_blobs`` gives them to their
robots in a plain Python loop; beyond it in array operations over all of them (the
loop costs about 1 us per blob, the array operations about 25 us in all)."""


class Blobs(NamedTuple):
    """The blobs of a batch, numbered in raster order of the stacked view (``_View``):
    robot by robot, and within a robot in raster order of their first pixel.  Per blob
    (Python lists, which the rules per blob read faster than arrays).  (A named tuple:
    immutable, and built in a quarter of a frozen dataclass's 2.6 us, every batch.)"""

    colour: list[int]  # colour index
    area: list[int]  # pixels
    robot: list[int]  # whose image it is in
    uv: list[tuple[float, float]]  # centroid in its robot's crop
    in_hole: list[bool]  # whether the centroid's pixel is in the gripper hole
    xs: list[float]  # ground point, metres (NaN where the floor is not seen)
    ys: list[float]
    of_robot: list[list[int]]  # per robot, its blobs
    pixel_blob: np.ndarray  # per puck sample (in the order of the puck samples), its blob


NO_BLOBS_PIXELS = np.zeros(0, np.intp)
NO_BLOBS_PIXELS.flags.writeable = False


def compact_rows(rows: np.ndarray, n_rows: int) -> tuple[np.ndarray, int]:
    """The rows of an image without its rows that hold no pixel of interest, with
    one blank row kept after each run of rows that do.

    Why: 8-connected components never cross a blank row, and two rows that were
    adjacent stay adjacent, so labelling the compacted image finds the same
    components, in the same raster order, as labelling the whole image, at the cost
    of the rows that hold pixels.

    Parameters
    ----------
    rows : (N,) int
        The row of each pixel of interest, each in ``0..n_rows - 1``.
    n_rows : int
        The image's height.

    Returns
    -------
    new_rows : (N,) intp
        Each pixel's row in the compacted image.
    height : int
        The compacted image's height.

    Examples
    --------
    >>> new_rows, height = compact_rows(np.array([2, 2, 3, 7, 9]), 10)
    >>> new_rows.tolist(), height
    ([0, 0, 1, 3, 5], 6)
    """
    occupied = np.zeros(n_rows, bool)
    occupied[rows] = True
    keep = occupied.copy()
    keep[1:] |= occupied[:-1]  # the first blank row after each run
    new_row = np.cumsum(keep) - 1
    return new_row[rows], int(new_row[-1]) + 1


def label_blobs(
    row: np.ndarray, col: np.ndarray, labels: np.ndarray, h: int, w: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """8-connected blobs of each puck colour, given the rows ``row`` and columns ``col``
    of the puck pixels (in raster order) of a label image of ``h`` rows and ``w``
    columns, and their ``labels``.

    Returns ``(colour_label, pixel_blob, first)``: per blob (arrays) its label and the
    index of its first pixel, and per pixel its blob number.  Blobs are numbered in
    raster order of their first pixel, which makes the result independent of the
    labelling algorithm and of which blobs were split.

    One labelling pass runs over all puck colours together, in the compacted rows
    (``compact_rows``); a component that holds two colours is split by labelling
    those colours separately, in the compacted rows of those components.
    """
    crow, hc = compact_rows(row, h)
    cpix = crow * w + col
    mask = np.zeros(hc * w, np.uint8)
    mask[cpix] = 1
    n, comp = cv2.connectedComponents(mask.reshape(hc, w), connectivity=8, ltype=cv2.CV_32S)
    blob = comp.take(cpix) - 1
    nb = n - 1
    first = _first_index(blob, nb)
    colour = labels[first]
    other = labels != colour[blob]  # pixels unlike their component's first pixel
    if other.any():
        # Relabel the pixels of mixed components colour by colour.
        bad = np.isin(blob, blob[other])
        brow, hb = compact_rows(crow[bad], hc)
        bpix = brow * w + col[bad]
        blab = labels[bad]
        sub = blob[bad]
        nxt = nb
        for k in np.unique(blab).tolist():
            sel = blab == k
            m = np.zeros(hb * w, np.uint8)
            m[bpix[sel]] = 1
            nk, ck = cv2.connectedComponents(m.reshape(hb, w), connectivity=8, ltype=cv2.CV_32S)
            sub[sel] = ck.ravel()[bpix[sel]] - 1 + nxt
            nxt += nk - 1
        blob[bad] = sub
        used = np.zeros(nxt, bool)
        used[blob] = True
        renumber = np.cumsum(used) - 1  # the numbers in use, densely in their order
        blob = renumber[blob]
        nb = int(renumber[-1]) + 1
        first = _first_index(blob, nb)
        colour = labels[first]
    # Number the blobs in raster order of their first pixel (OpenCV's numbering is
    # mostly in that order already).
    if nb > 1 and not (first[1:] > first[:-1]).all():
        order = np.argsort(first)
        rank = np.empty(nb, np.intp)
        rank[order] = np.arange(nb)
        blob = rank[blob]
        colour = colour[order]
        first = first[order]
    return colour, blob, first


def _blobs_core(
    pix: np.ndarray, labels: np.ndarray, h: int, w: int
) -> tuple[list[int], list[int], list[tuple[float, float]], np.ndarray, np.ndarray]:
    """8-connected blobs of each puck colour, given the flat indices ``pix``
    (ascending) of the puck pixels of a label image of ``h`` rows and ``w``
    columns, and their ``labels`` (``label_blobs``).

    Returns ``(colour, area, centroid, pixel_index, pixel_blob)``: per blob (lists)
    its colour index, area and centroid ``(u, v)``, and for every puck pixel (arrays)
    its flat index and blob number.
    """
    if len(pix) == 0:
        z = np.zeros(0, np.int64)
        return [], [], [], z, z
    row, col = np.divmod(pix, w)
    colour, blob, _ = label_blobs(row, col, labels, h, w)
    area, sum_u, sum_v = _blob_sums(blob, row, col, len(colour))
    cent = [
        (su / a, sv / a) for su, sv, a in zip(sum_u.tolist(), sum_v.tolist(), area, strict=True)
    ]
    return [c - L.PUCK_BASE for c in colour.tolist()], area, cent, pix, blob


def _blob_sums(
    blob: np.ndarray, row: np.ndarray, col: np.ndarray, nb: int
) -> tuple[list[int], np.ndarray, np.ndarray]:
    """Per blob its area (a list) and the sums of its pixels' columns and rows (exact
    integer sums, in float64 arrays, from which centroids are divided as numpy and
    Python divide, correctly rounded)."""
    area = np.bincount(blob, minlength=nb).tolist()
    return area, np.bincount(blob, col, nb), np.bincount(blob, row, nb)


def _first_index(blob: np.ndarray, nb: int) -> np.ndarray:
    """Per blob number ``0..nb-1``, the index of its first element in ``blob``."""
    first = np.full(nb, len(blob), np.intp)
    np.minimum.at(first, blob, np.arange(len(blob)))
    return first


def find_blobs(
    pix: np.ndarray,
    labels: np.ndarray,
    nr: int,
    rows_per_robot: int,
    *,
    w: int,
    hole: np.ndarray,
    hole_rows: list[list[bool]],
    lut: np.ndarray,
    row0: int,
) -> Blobs:
    """The blobs of the puck pixels ``pix`` (flat indices in a stacked view of ``nr``
    crops of ``rows_per_robot`` rows and ``w`` columns, ascending) with labels
    ``labels``, each given to the robot whose rows hold it.

    ``hole`` is the gripper hole in the crop, ``(h', w) bool`` (``hole_rows`` the same
    as Python lists), and ``lut`` the calibration table's rows from image row ``row0``
    on, ``(h' + 1, w, 2) float32``.
    """
    if len(pix) == 0:
        return Blobs([], [], [], [], [], [], [], [[] for _ in range(nr)], NO_BLOBS_PIXELS)
    row, col = np.divmod(pix, w)
    colour_label, blob, first = label_blobs(row, col, labels, nr * rows_per_robot, w)
    nb = len(colour_label)
    colour = (colour_label - L.PUCK_BASE).tolist()
    area, sum_u, sum_v = _blob_sums(blob, row, col, nb)
    if nb <= FEW_BLOBS:
        return _place_blobs(
            colour, area, sum_u, sum_v, blob, nr, rows_per_robot, hole_rows, lut, row0
        )
    return _place_blobs_batched(
        colour, area, sum_u, sum_v, blob, row[first], nr, rows_per_robot, hole, lut, row0
    )


def _place_blobs(
    colour: list[int],
    area: list[int],
    sum_u: np.ndarray,
    sum_v: np.ndarray,
    blob: np.ndarray,
    nr: int,
    rows_per_robot: int,
    hole_rows: list[list[bool]],
    lut: np.ndarray,
    row0: int,
) -> Blobs:
    """``find_blobs`` after the labelling, blob by blob in plain Python: each blob's
    centroid, the robot whose rows hold it, the centroid in that robot's crop, whether
    its pixel (rounded half up) is in the gripper hole, and its ground point."""
    robot = []
    uv = []
    in_hole = []
    of_robot: list[list[int]] = [[] for _ in range(nr)]
    last_row, last_col = rows_per_robot - 2, len(hole_rows[0]) - 1
    for i, (su, sv, a) in enumerate(zip(sum_u.tolist(), sum_v.tolist(), area, strict=True)):
        u, v = su / a, sv / a
        r = int(v // rows_per_robot)
        v -= r * rows_per_robot
        robot.append(r)
        uv.append((u, v))
        of_robot[r].append(i)
        in_hole.append(hole_rows[min(int(v + 0.5), last_row)][min(int(u + 0.5), last_col)])
    xs, ys = _ground_points(lut, uv, row0)
    return Blobs(colour, area, robot, uv, in_hole, xs, ys, of_robot, blob)


def _place_blobs_batched(
    colour: list[int],
    area: list[int],
    sum_u: np.ndarray,
    sum_v: np.ndarray,
    blob: np.ndarray,
    first_row: np.ndarray,
    nr: int,
    rows_per_robot: int,
    hole: np.ndarray,
    lut: np.ndarray,
    row0: int,
) -> Blobs:
    """``_place_blobs`` in array operations over all blobs, for many blobs (why: the
    loop costs about 1 us a blob, 64 robots see about 170).  The same numbers:

    - the centroid, ``sum / area``, is the same correctly rounded division;
    - the robot is its first pixel's row over ``rows_per_robot``: the centroid's row
      is a mean of that robot's rows, so ``v // rows_per_robot`` is the same;
    - the crop's row ``v - robot * rows_per_robot`` is the same float subtraction,
      and ``int(x + 0.5)`` of a non-negative ``x`` is ``astype(intp)`` of it;
    - the ground points: the same remap of the same float32 points.
    """
    n = np.asarray(area)
    u = sum_u / n
    robot_a = first_row // rows_per_robot
    v = sum_v / n - robot_a * rows_per_robot
    iv = np.minimum((v + 0.5).astype(np.intp), rows_per_robot - 2)
    iu = np.minimum((u + 0.5).astype(np.intp), hole.shape[1] - 1)
    in_hole = hole[iv, iu].tolist()
    ul, vl = u.tolist(), v.tolist()
    uv = list(zip(ul, vl, strict=True))
    ends = np.cumsum(np.bincount(robot_a, minlength=nr)).tolist()
    of_robot = [list(range(a, b)) for a, b in zip([0, *ends[:-1]], ends, strict=True)]
    m = np.empty((1, len(ul), 2), np.float32)
    m[0, :, 0] = u
    m[0, :, 1] = v
    xs, ys = _ground_points_of_map(lut, m, uv, row0)
    return Blobs(colour, area, robot_a.tolist(), uv, in_hole, xs, ys, of_robot, blob)


def _ground_points(lut: np.ndarray, uv: list, row0: int) -> tuple[list[float], list[float]]:
    """The ground points ``(xs, ys)`` at the sub-pixel points ``uv`` (a list of ``(u,
    v)``) of ``lut``, the calibration table's rows from image row ``row0`` on: OpenCV's
    bilinear lookup or, where a neighbour does not see the floor, the nearest pixel's
    entry (NaN when that does not see it either), halves rounded to even in image rows,
    as OpenCV's nearest-neighbour lookup rounds."""
    if not uv:
        return [], []
    # One two-channel map (the same lookups as separate x and y maps).
    return _ground_points_of_map(lut, np.array(uv, np.float32).reshape(1, -1, 2), uv, row0)


def _ground_points_of_map(
    lut: np.ndarray, m: np.ndarray, uv: list, row0: int
) -> tuple[list[float], list[float]]:
    """``_ground_points`` with the points also given as a ``(1, N, 2) float32`` map."""
    out = cv2.remap(lut, m, None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    flat = out.ravel().tolist()  # (float32 to float, exactly)
    xs, ys = flat[0::2], flat[1::2]
    for i, x in enumerate(xs):
        if math.isnan(x):
            u, v = uv[i]
            xs[i], ys[i] = lut[round(v + row0) - row0, round(u)].tolist()
    return xs, ys
