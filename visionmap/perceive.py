"""From an image to the local map (paper section 2.2).

``perceive`` segments a colour image with a palette and hands the label image
to ``perceive_labels``, which simulators call directly.  The steps:

1. pixels the calibration marks as not seeing the floor become ``UNSEEN``;
2. the occupancy grid is filled from every seeing pixel outside the gripper hole;
3. per puck colour, 8-connected blobs, their centroids and ground positions;
4. the blob in the gripper hole is the gripper puck, and fragments near it are dropped;
5. pucks next to another robot in the image are removed (they may be held by it);
6. the carried colour, from the gripper-hole fraction with hysteresis;
7. clusters of the remaining pucks.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from visionmap import labels as L
from visionmap.calibration import Calibration
from visionmap.clusters import LINK_DISTANCE_M, clusters_of
from visionmap.palette import Palette
from visionmap.types import LocalMap, OccupancyGrid, Puck, _new


@dataclass(frozen=True)
class PerceptionParams:
    """Settings of the perception pipeline that are not colours.

    Attributes
    ----------
    cell_m : float
        Occupancy-grid cell size.
    link_distance_m : float
        Cluster link distance (1.5 puck diameters).
    robot_clearance_px : float
        Pucks whose blob comes this close to a robot pixel in the image are
        removed, at 160 px image width (scaled with the image).  Robot pixels
        next to the robot's own body (``gripper_body``) are its own edge and
        do not count.
    carry_on_fraction, carry_hold_fraction : float
        Hysteresis on the gripper-hole fraction: a puck becomes carried above
        ``carry_on_fraction`` and stays carried while above ``carry_hold_fraction``.
    gripper_fragment_m : float
        Other blobs within this ground distance of the gripper puck are
        fragments of it and are dropped (the disc diameter, 4.2 cm).
    fragment_m, fragment_area_ratio : float
        A blob is a fragment of a puck (a highlight, a sliver of disc seen past
        the rim) and is dropped when a blob of the same colour at least
        ``fragment_area_ratio`` times larger lies within ``fragment_m``.  Two
        real pucks are never closer than one diameter (6.3 cm).
    """

    cell_m: float = 0.01
    link_distance_m: float = LINK_DISTANCE_M
    robot_clearance_px: float = 2.0
    carry_on_fraction: float = 0.4
    carry_hold_fraction: float = 0.1
    gripper_fragment_m: float = 0.042
    fragment_m: float = 0.055
    fragment_area_ratio: float = 2.0

    def __post_init__(self) -> None:
        if not 0.001 <= self.cell_m <= 0.2:
            raise ValueError(f"cell_m must be in [0.001, 0.2], got {self.cell_m}")
        if not self.link_distance_m > 0:
            raise ValueError(f"link_distance_m must be > 0, got {self.link_distance_m}")
        if self.robot_clearance_px < 0:
            raise ValueError(f"robot_clearance_px must be >= 0, got {self.robot_clearance_px}")
        if not 0 <= self.carry_hold_fraction <= self.carry_on_fraction <= 1:
            raise ValueError(
                "need 0 <= carry_hold_fraction <= carry_on_fraction <= 1, got "
                f"{self.carry_hold_fraction} and {self.carry_on_fraction}"
            )


DEFAULT_PARAMS = PerceptionParams()


@dataclass(frozen=True, eq=False)
class _Tables:
    """Per-calibration lookup tables, built once.

    "Samples" are the labels of the pixels that see the floor, in the order of
    ``np.flatnonzero(cal.valid)``.
    """

    rows: slice  # image rows that hold seeing pixels
    valid_pix: np.ndarray  # flat full-image indices of the seeing pixels
    valid_cropped: np.ndarray  # their flat indices in the cropped view
    grid_sample: np.ndarray  # samples that fill the grid (not in the hole)
    grid_cell: np.ndarray  # their flat grid-cell indices
    grid_shape: tuple[int, int]
    x_min_m: float
    y_max_m: float
    hole_sample: np.ndarray  # samples in the gripper hole
    own_edge: np.ndarray  # (n,) bool: samples next to the robot's own body
    hole_rows: list[list[bool]]  # (h', w) the gripper hole, cropped, as Python lists
    lut: np.ndarray  # (h' + 1, w, 2) float32: cropped, and the row below (which sees no floor)


def tables(cal: Calibration, cell_m: float) -> _Tables:
    """Lookup tables of ``cal`` for grid cells of ``cell_m``; cached on the calibration."""
    cache = cal.__dict__.setdefault("_perception_tables", {})
    t = cache.get(cell_m)
    if t is not None:
        return t
    valid = cal.valid
    rows_any = np.flatnonzero(valid.any(axis=1))
    if len(rows_any) == 0:
        raise ValueError(f"calibration {cal.source!r} has no pixel that sees the floor")
    rows = slice(int(rows_any[0]), int(rows_any[-1]) + 1)
    w = cal.image_size[0]
    valid_pix = np.flatnonzero(valid.ravel())
    g = cal.lut.reshape(-1, 2)[valid_pix].astype(float)
    in_hole = cal.hole.ravel()[valid_pix]
    fill = np.flatnonzero(~in_hole)
    x_min = np.floor(g[:, 0].min() / cell_m) * cell_m
    x_max = np.ceil(g[:, 0].max() / cell_m) * cell_m
    y_min = np.floor(g[:, 1].min() / cell_m) * cell_m
    y_max = np.ceil(g[:, 1].max() / cell_m) * cell_m
    cols = round((x_max - x_min) / cell_m) + 1
    nrows = round((y_max - y_min) / cell_m) + 1
    j = np.floor(0.5 + (g[fill, 0] - x_min) / cell_m).astype(np.int64)
    i = np.floor(0.5 + (y_max - g[fill, 1]) / cell_m).astype(np.int64)
    t = _Tables(
        rows=rows,
        valid_pix=valid_pix,
        valid_cropped=valid_pix - rows.start * w,
        grid_sample=fill,
        grid_cell=i * cols + j,
        grid_shape=(nrows, cols),
        x_min_m=float(x_min),
        y_max_m=float(y_max),
        hole_sample=np.flatnonzero(in_hole),
        own_edge=_own_edge(cal)[valid_pix],
        hole_rows=cal.hole[rows].tolist(),
        lut=cal.lut[rows.start : rows.stop + 1],
    )
    cache[cell_m] = t
    return t


def _own_edge(cal: Calibration) -> np.ndarray:
    """(H*W,) bool: pixels 8-adjacent to the robot's own body (``gripper_body``).

    Their colour mixes the robot's own body with the floor, so a robot-coloured
    pixel there is the robot's own edge, not another robot."""
    body = cal.gripper_body.astype(np.uint8)
    return ((cv2.dilate(body, np.ones((3, 3), np.uint8)) > 0) & ~cal.gripper_body).ravel()


def segment(image_bgr: np.ndarray, palette: Palette) -> np.ndarray:
    """Colour segmentation with per-class erosion and minimum area.

    Parameters
    ----------
    image_bgr : (H, W, 3) uint8
    palette : Palette

    Returns
    -------
    (H, W) uint8
        Labels: ``FLOOR``, ``OBSTACLE``, ``ROBOT`` or ``PUCK_BASE + k``.  Where
        classes overlap, pucks win over robots, and robots over obstacles.
    """
    img = _check_image(image_bgr, "image_bgr", ndim=3)
    h, w = img.shape[:2]
    hsv = cv2.cvtColor(img, cv2.COLOR_BGR2HSV)
    lin, area = palette.scale((w, h))
    out = np.zeros((h, w), np.uint8)
    for cls in reversed(palette.classes()):  # lowest precedence first
        mask: np.ndarray = np.zeros((h, w), np.uint8)
        for lo, hi in cls.hsv_ranges:
            mask = cv2.bitwise_or(
                mask, cv2.inRange(hsv, np.array(lo, np.uint8), np.array(hi, np.uint8))
            )
        mask = erode_mask(mask, radius_px=round(cls.erode_px * lin))
        min_area = cls.min_area_px * area
        if min_area > 1 and not L.is_puck_label(cls.label):
            mask = remove_small(mask, min_area_px=min_area)
        out[mask > 0] = cls.label
    return out


def erode_mask(mask: np.ndarray, *, radius_px: int = 1) -> np.ndarray:
    """Morphological erosion with a ``(2r+1)`` square; never adds pixels.

    Parameters
    ----------
    mask : (H, W) uint8 or bool
    radius_px : int
        0 returns the mask unchanged.

    Returns
    -------
    (H, W) uint8
        0 or 255.

    Examples
    --------
    >>> m = np.zeros((5, 5), np.uint8); m[1:4, 1:4] = 255
    >>> int(erode_mask(m, radius_px=1).sum() // 255)
    1
    """
    if radius_px < 0:
        raise ValueError(f"radius_px must be >= 0, got {radius_px}")
    m = np.where(np.asarray(mask) > 0, 255, 0).astype(np.uint8)
    if radius_px == 0:
        return m
    k = np.ones((2 * radius_px + 1, 2 * radius_px + 1), np.uint8)
    return cv2.erode(m, k, borderType=cv2.BORDER_CONSTANT, borderValue=0)


def remove_small(mask: np.ndarray, *, min_area_px: float) -> np.ndarray:
    """Drop 8-connected components smaller than ``min_area_px`` from a uint8 mask."""
    _, lab, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    small = np.flatnonzero(stats[:, cv2.CC_STAT_AREA] < min_area_px)
    small = small[small > 0]
    if len(small) == 0:
        return mask
    out = mask.copy()
    out[np.isin(lab, small)] = 0
    return out


def _check_image(image: np.ndarray, name: str, *, ndim: int) -> np.ndarray:
    a = np.asarray(image)
    if a.dtype != np.uint8:
        raise ValueError(f"{name} must be uint8, got {a.dtype}")
    if a.ndim != ndim or (ndim == 3 and a.shape[2] != 3):
        want = "(H, W, 3)" if ndim == 3 else "(H, W)"
        raise ValueError(f"{name} must have shape {want}, got {a.shape}")
    return a


def perceive(
    image_bgr: np.ndarray,
    cal: Calibration,
    palette: Palette,
    *,
    params: PerceptionParams = DEFAULT_PARAMS,
    previous_carried: str | None = None,
) -> LocalMap:
    """Perceive a colour camera image.

    Parameters
    ----------
    image_bgr : (H, W, 3) uint8
        Must match ``cal.image_size``.
    cal : Calibration
    palette : Palette
    params : PerceptionParams
    previous_carried : str or None
        The carried colour of the previous step, for the carry hysteresis.

    Returns
    -------
    LocalMap
    """
    img = _check_image(image_bgr, "image_bgr", ndim=3)
    _check_size(img, cal, "image_bgr")
    return perceive_labels(
        segment(img, palette), cal, palette, params=params, previous_carried=previous_carried
    )


def perceive_batch(
    images_bgr: np.ndarray,
    cal: Calibration,
    palette: Palette,
    *,
    params: PerceptionParams = DEFAULT_PARAMS,
    previous_carried: list[str | None] | None = None,
) -> list[LocalMap]:
    """Perceive the colour images of several robots that share one calibration.

    The same result as ``perceive`` on each image (up to erosion at the top and
    bottom rows of the region that sees the floor), but the rows that see the
    floor are cut out, stacked and segmented in one pass.

    Parameters
    ----------
    images_bgr : (R, H, W, 3) uint8
    """
    imgs = np.asarray(images_bgr)
    if imgs.dtype != np.uint8 or imgs.ndim != 4 or imgs.shape[3] != 3:
        raise ValueError(f"images_bgr must be (R, H, W, 3) uint8, got {imgs.shape} {imgs.dtype}")
    _check_size(imgs[0], cal, "images_bgr")
    t = tables(cal, params.cell_m)
    nr, _, w, _ = imgs.shape
    hr = t.rows.stop - t.rows.start
    # A grey separator row (no class matches it) keeps the robots' pixels apart.
    stacked = np.full((nr, hr + 1, w, 3), 128, np.uint8)
    stacked[:, :hr] = imgs[:, t.rows]
    lab = segment(stacked.reshape(nr * (hr + 1), w, 3), palette).reshape(nr, -1)
    cropped = lab[:, t.valid_cropped]
    return _perceive_samples(cropped, t, cal, palette, params, previous_carried, None)


def _check_size(img: np.ndarray, cal: Calibration, name: str) -> None:
    w, h = cal.image_size
    if img.shape[:2] != (h, w):
        raise ValueError(
            f"{name} is {img.shape[1]}x{img.shape[0]} but the calibration is for {w}x{h}"
        )


def _blobs_core(
    pix: np.ndarray, labels: np.ndarray, h: int, w: int
) -> tuple[list[int], list[int], list[tuple[float, float]], np.ndarray, np.ndarray]:
    """8-connected blobs of each puck colour, given the flat indices ``pix``
    (ascending) of the puck pixels of a label image of ``h`` rows and ``w``
    columns, and their ``labels``.

    Returns ``(colour, area, centroid, pixel_index, pixel_blob)``: per blob (lists)
    its colour index, area and centroid ``(u, v)``, and for every puck pixel (arrays)
    its flat index and blob number.

    One labelling pass runs over all puck colours together, which is exact
    whenever discs of different colours do not touch in the image; a component
    that holds two colours is split by labelling those colours separately.
    """
    if len(pix) == 0:
        z = np.zeros(0, np.int64)
        return [], [], [], z, z
    mask = np.zeros(h * w, np.uint8)
    mask[pix] = 1
    n, comp = cv2.connectedComponents(mask.reshape(h, w), connectivity=8, ltype=cv2.CV_32S)
    blob = comp.take(pix) - 1
    nb = n - 1
    first = _first_index(blob, nb)
    colour = labels[first]
    other = labels != colour[blob]  # pixels unlike their component's first pixel
    if other.any():
        # Relabel the pixels of mixed components colour by colour, in the rows they span.
        bad = np.isin(blob, blob[other])
        rows = pix[bad] // w
        r0, r1 = int(rows.min()), int(rows.max()) + 1
        nxt = nb
        for k in np.unique(labels[bad]).tolist():
            sel = bad & (labels == k)
            m = np.zeros(((r1 - r0) * w), np.uint8)
            m[pix[sel] - r0 * w] = 1
            nk, ck = cv2.connectedComponents(
                m.reshape(r1 - r0, w), connectivity=8, ltype=cv2.CV_32S
            )
            blob[sel] = ck.ravel()[pix[sel] - r0 * w] - 1 + nxt
            nxt += nk - 1
        _, blob = np.unique(blob, return_inverse=True)
        nb = int(blob.max()) + 1
        first = _first_index(blob, nb)
        colour = labels[first]
    # Number the blobs in raster order of their first pixel, so that the result does
    # not depend on the labelling algorithm, or on which blobs were split (OpenCV's
    # numbering is mostly in that order already).
    if nb > 1 and not (first[1:] > first[:-1]).all():
        order = np.argsort(first)
        rank = np.empty(nb, np.intp)
        rank[order] = np.arange(nb)
        blob = rank[blob]
        colour = colour[order]
    row, col = np.divmod(pix, w)
    area = np.bincount(blob, minlength=nb).tolist()
    # Centroids: exact integer sums, divided per blob (as numpy divides).
    sum_u = np.bincount(blob, col, nb).tolist()
    sum_v = np.bincount(blob, row, nb).tolist()
    cent = [(su / a, sv / a) for su, sv, a in zip(sum_u, sum_v, area, strict=True)]
    return [c - L.PUCK_BASE for c in colour.tolist()], area, cent, pix, blob


def _first_index(blob: np.ndarray, nb: int) -> np.ndarray:
    """Per blob number ``0..nb-1``, the index of its first element in ``blob``."""
    first = np.full(nb, len(blob), np.intp)
    np.minimum.at(first, blob, np.arange(len(blob)))
    return first


assert L.ROBOT == L.PUCK_BASE - 1  # robot and puck samples are found in one pass


def _bilinear_all(lut: np.ndarray, uv: list, row0: int = 0) -> tuple[list[float], list[float]]:
    """Bilinear ground lookup ``(x, y)`` at sub-pixel points ``uv`` (a list of ``(u, v)``)
    in ``lut``, the calibration's rows from ``row0`` on; where a neighbour does not see
    the floor, the nearest pixel's value (NaN when that does not see it either), with
    halves rounded to even in image rows, as OpenCV's nearest-neighbour lookup rounds."""
    if not uv:
        return [], []
    # One two-channel map (the same lookups as separate x and y maps).
    m = np.array(uv, np.float32).reshape(1, -1, 2)
    out = cv2.remap(lut, m, None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    flat = out.ravel().tolist()  # (float32 to float, exactly)
    xs, ys = flat[0::2], flat[1::2]
    for i, x in enumerate(xs):
        if math.isnan(x):
            u, v = uv[i]
            xs[i], ys[i] = lut[round(v + row0) - row0, round(u)].tolist()
    return xs, ys


def perceive_labels(
    label_image: np.ndarray,
    cal: Calibration,
    palette: Palette | None = None,
    *,
    params: PerceptionParams = DEFAULT_PARAMS,
    previous_carried: str | None = None,
    colours: tuple[str, ...] | None = None,
) -> LocalMap:
    """Perceive a label image, as a simulator's label camera gives.

    Parameters
    ----------
    label_image : (H, W) uint8
        Values from ``visionmap.labels``.
    cal : Calibration
    palette : Palette, optional
        Supplies puck colour names and minimum blob areas.
    params : PerceptionParams
    previous_carried : str or None
        Carried colour of the previous step (hysteresis).
    colours : tuple of str, optional
        Colour names by index when no palette is given.

    Returns
    -------
    LocalMap
    """
    lab = _check_image(label_image, "label_image", ndim=2)
    _check_size(lab, cal, "label_image")
    return perceive_labels_batch(
        lab[None],
        cal,
        palette,
        params=params,
        previous_carried=[previous_carried],
        colours=colours,
    )[0]


def _palette_tables(
    palette: Palette | None, colours: tuple[str, ...] | None, width: int
) -> tuple[tuple[str, ...], list[float] | None, float]:
    """The puck colour names, with a palette the minimum blob area per colour, and the
    linear scale of pixel sizes, at image ``width`` (cached on the palette)."""
    if palette is None:
        return tuple(colours or L.DEFAULT_PUCK_COLOURS), None, width / 160
    cache = palette.__dict__.setdefault("_perception_tables", {})
    got = cache.get(width)
    if got is None:
        lin = width / palette.reference_size[0]
        got = cache[width] = (
            palette.colours,
            (np.array([c.min_area_px for c in palette.pucks]) * lin**2).tolist(),
            lin,
        )
    return got


def _per_batch(t: _Tables, key: tuple, make: Callable[[], Any]) -> Any:
    """``make()``, cached on ``t`` under ``key`` (tables for one batch size)."""
    cache = t.__dict__.setdefault("_batch_cache", {})
    got = cache.get(key)
    if got is None:
        got = cache[key] = make()
    return got


def _flat(
    t: _Tables, name: str, nr: int, stride_in: int, stride_out: int
) -> tuple[np.ndarray, np.ndarray]:
    """Absolute flat indices for a batch of ``nr``: the ``(source, target)`` index pairs of
    table ``name`` repeated per robot with the given strides (cached per batch size)."""

    def make() -> tuple[np.ndarray, np.ndarray]:
        src, dst = {
            "valid": (t.valid_pix, np.arange(len(t.valid_pix))),
            "seen": (np.arange(len(t.valid_pix)), t.valid_cropped),
        }[name]
        r = np.arange(nr)[:, None]
        return (src[None, :] + r * stride_in).ravel(), (dst[None, :] + r * stride_out).ravel()

    return _per_batch(t, (name, nr, stride_in, stride_out), make)


def _hole_codes(t: _Tables, nr: int, n_col: int) -> np.ndarray:
    """Per sample of ``nr`` stacked robots, the offset that turns its puck label into a
    bin of ``bincount``: ``robot * n_col + colour`` in the gripper hole, ``nr * n_col +
    colour`` elsewhere (cached per batch size and colour count)."""

    def make() -> np.ndarray:
        codes = np.full((nr, len(t.valid_pix)), nr * n_col - L.PUCK_BASE, np.intp)
        codes[:, t.hole_sample] = (np.arange(nr) * n_col - L.PUCK_BASE)[:, None]
        return codes.ravel()

    return _per_batch(t, ("hole_codes", nr, n_col), make)


@functools.cache
def _square(size: int) -> np.ndarray:
    """A ``size`` x ``size`` structuring element of ones (cached; do not modify)."""
    return np.ones((size, size), np.uint8)


def _own_edge_view(t: _Tables, nr: int, ns: int, band: int) -> np.ndarray:
    """The stacked-view index of every own-edge sample of ``nr`` stacked robots (cached
    per batch size)."""

    def make() -> np.ndarray:
        _, to_view = _flat(t, "seen", nr, ns, band)
        return to_view[np.tile(t.own_edge, nr)]

    return _per_batch(t, ("own_edge_view", nr, ns, band), make)


_UNSEEN_1 = np.array([L.UNSEEN], np.uint8)
_ROBOT_U8 = np.uint8(L.ROBOT)


def _grid_gather(t: _Tables, nr: int, ns: int) -> np.ndarray:
    """Per grid cell of ``nr`` stacked grids, the index of the sample that fills it
    among ``nr * ns`` stacked samples, or ``nr * ns`` (the sentinel) if none does
    (cached per batch size)."""

    def make() -> np.ndarray:
        n_cells = t.grid_shape[0] * t.grid_shape[1]
        last = np.full(n_cells, -1, np.intp)
        np.maximum.at(last, t.grid_cell, t.grid_sample)  # the last sample per cell
        r = np.arange(nr)[:, None]
        return np.where(last[None, :] >= 0, last[None, :] + r * ns, nr * ns).ravel()

    return _per_batch(t, ("grid", nr, ns), make)


def perceive_labels_batch(
    label_images: np.ndarray,
    cal: Calibration,
    palette: Palette | None = None,
    *,
    params: PerceptionParams = DEFAULT_PARAMS,
    previous_carried: list[str | None] | None = None,
    colours: tuple[str, ...] | None = None,
) -> list[LocalMap]:
    """Perceive the label images of several robots that share one calibration.

    The same result as calling ``perceive_labels`` on each image, but every
    step runs once over the stack: masking, the grid fill, one labelling pass,
    and the per-blob rules vectorised over all robots' blobs together.

    Parameters
    ----------
    label_images : (R, H, W) uint8
    previous_carried : list of (str or None), optional
        One per image.
    """
    stack = np.asarray(label_images)
    if stack.dtype != np.uint8 or stack.ndim != 3:
        raise ValueError(f"label_images must be (R, H, W) uint8, got {stack.shape} {stack.dtype}")
    _check_size(stack[0], cal, "label_images")
    t = tables(cal, params.cell_m)
    nr, h, w = stack.shape
    src, _ = _flat(t, "valid", nr, h * w, len(t.valid_pix))
    samples = stack.reshape(-1)[src].reshape(nr, -1)
    return _perceive_samples(samples, t, cal, palette, params, previous_carried, colours)


def perceive_samples_batch(
    samples: np.ndarray,
    cal: Calibration,
    palette: Palette | None = None,
    *,
    params: PerceptionParams = DEFAULT_PARAMS,
    previous_carried: list[str | None] | None = None,
    colours: tuple[str, ...] | None = None,
) -> list[LocalMap]:
    """Like ``perceive_labels_batch``, for label cameras that sample only the pixels
    that see the floor: ``samples`` is ``(R, n)`` uint8, the labels of the pixels
    ``np.flatnonzero(cal.valid)``, in that order."""
    t = tables(cal, params.cell_m)
    s = np.asarray(samples)
    if s.dtype != np.uint8 or s.ndim != 2 or s.shape[1] != len(t.valid_pix):
        raise ValueError(
            f"samples must be (R, {len(t.valid_pix)}) uint8 (one label per floor pixel), got "
            f"{s.shape} {s.dtype}"
        )
    return _perceive_samples(s, t, cal, palette, params, previous_carried, colours)


def _perceive_samples(
    samples: np.ndarray,
    t: _Tables,
    cal: Calibration,
    palette: Palette | None,
    params: PerceptionParams,
    previous_carried: list[str | None] | None,
    colours: tuple[str, ...] | None,
) -> list[LocalMap]:
    nr = samples.shape[0]
    prev = previous_carried if previous_carried is not None else [None] * nr
    if len(prev) != nr:
        raise ValueError(f"previous_carried must have {nr} entries, got {len(prev)}")
    w = cal.image_size[0]
    names, min_area, lin_scale = _palette_tables(palette, colours, w)
    n_col = len(names)
    hr = t.rows.stop - t.rows.start
    band = (hr + 1) * w  # each robot's cropped view plus a blank separator row
    ns = samples.shape[1]
    flat_s = samples.reshape(-1)
    # Each grid cell takes the label of the last sample that falls in it (in
    # raster order, as the original's pixel loop wrote them), or UNSEEN: one
    # gather from the samples with an UNSEEN sentinel appended.
    grids = (
        np.concatenate((flat_s, _UNSEEN_1)).take(_grid_gather(t, nr, ns)).reshape(nr, *t.grid_shape)
    )

    # Blobs, from the puck samples only: their positions in the stacked view.
    _, to_view = _flat(t, "seen", nr, ns, band)
    # Robot and puck samples in one pass (uint8 arithmetic wraps the other labels past
    # n_col), then blobs of the puck samples, scattered into the stacked view.
    sel = (flat_s - _ROBOT_U8 <= n_col).nonzero()[0]  # (flat_s is 1-D)
    sel_labels = flat_s[sel]
    is_puck = sel_labels != L.ROBOT
    ip = sel[is_puck]
    puck_labels = sel_labels[is_puck]
    col_b, area_b, cent, pix, blob = _blobs_core(to_view[ip], puck_labels, nr * (hr + 1), w)
    nb = len(col_b)
    near_b = [False] * nb
    if nb and params.robot_clearance_px > 0:
        # Robot pixels, except the robot's own edge (see _own_edge): the robot samples
        # scattered into the stacked view, then the own-edge pixels cleared (every
        # view pixel is one sample's).
        rs = sel[~is_puck]
        if len(rs):
            r = max(1, round(params.robot_clearance_px * lin_scale))
            # The robot pixels in a view whose robots are r rows apart, so that the
            # dilation by r never reaches from one robot into the next.
            band_r = (hr + r) * w
            to_robot = to_view if r == 1 else _flat(t, "seen", nr, ns, band_r)[1]
            robot = np.zeros(nr * band_r, np.uint8)
            robot[to_robot[rs]] = 1
            own = _own_edge_view(t, nr, ns, band_r)
            if len(own):
                robot[own] = 0
            grown = cv2.dilate(robot.reshape(nr * (hr + r), w), _square(2 * r + 1))
            at = pix if r == 1 else to_robot[ip]
            for i in blob[grown.take(at) > 0].tolist():
                near_b[i] = True
    # Each blob's robot, from its centroid's row in the stacked view; the centroid in
    # that robot's cropped view; and whether the centroid's pixel is in the gripper hole.
    rows_per_robot = hr + 1
    which_b = []
    uv_b = []
    hole_b = []
    blobs_of: list[list[int]] = [[] for _ in range(nr)]
    hole_rows = t.hole_rows
    last_row, last_col = hr - 1, w - 1
    for i, (u, v) in enumerate(cent):
        r = int(v // rows_per_robot)
        v -= r * rows_per_robot
        which_b.append(r)
        uv_b.append((u, v))
        blobs_of[r].append(i)
        hole_b.append(hole_rows[min(int(v + 0.5), last_row)][min(int(u + 0.5), last_col)])
    xs, ys = _bilinear_all(t.lut, uv_b, t.rows.start)

    # The rules per blob run in plain Python, robot by robot: a step has a few blobs
    # per robot, where whole-array numpy calls cost more than the work they do.
    # (Squared distances are (x_i - x_j)^2 + (y_i - y_j)^2 throughout, in this order.)
    # Blobs below the minimum area, or centred where the floor is not seen (x is
    # NaN, the one value unequal to itself), go.
    if min_area is None:
        keep_b = [x == x for x in xs]
    else:
        keep_b = [a >= min_area[c] and x == x for a, c, x in zip(area_b, col_b, xs, strict=True)]
    if nb > 1 and params.fragment_m > 0:
        # A blob next to a much larger blob of its colour is part of that puck.
        f2 = params.fragment_m**2
        ratio = params.fragment_area_ratio
        frag = []
        for i in range(nb):
            x, y, ci, a = xs[i], ys[i], col_b[i], ratio * area_b[i]
            hit = False
            for j in blobs_of[which_b[i]]:
                if j != i and keep_b[j] and col_b[j] == ci and area_b[j] >= a:
                    dx, dy = x - xs[j], y - ys[j]
                    if dx * dx + dy * dy < f2:
                        hit = True
                        break
            frag.append(hit)
        keep_b = [k and not g for k, g in zip(keep_b, frag, strict=True)]
    # Per robot, the largest blob centred in its gripper hole (the first of equals) is
    # its gripper puck; its other hole blobs, and blobs within a disc of it, are
    # fragments of it, and it is never held by another robot.
    gripper_b = [False] * nb
    gf2 = params.gripper_fragment_m**2
    removed = [0] * nr
    for r, blobs in enumerate(blobs_of):
        g = -1
        for i in blobs:
            if keep_b[i] and hole_b[i] and (g < 0 or area_b[i] > area_b[g]):
                g = i
        if g >= 0:
            gripper_b[g] = True
            near_b[g] = False
            for i in blobs:
                if i != g:
                    dx, dy = xs[i] - xs[g], ys[i] - ys[g]
                    if hole_b[i] or dx * dx + dy * dy < gf2:
                        keep_b[i] = False
        for i in blobs:
            if keep_b[i] and near_b[i]:
                removed[r] += 1
                keep_b[i] = False

    # Carried colour, with hysteresis (fixes the original's bug 4: the hold test
    # uses the previous step's state and colour, so no other colour can take over).
    nh = len(t.hole_sample)
    if nh:
        # Per robot and colour, the puck samples in the hole (the others count in a
        # spare row).
        code = _hole_codes(t, nr, n_col).take(ip) + puck_labels
        counts = np.bincount(code, minlength=(nr + 1) * n_col).tolist()
        frac_l = [[c / nh for c in counts[r * n_col : (r + 1) * n_col]] for r in range(nr)]
    else:
        frac_l = [[0.0] * n_col for _ in range(nr)]
    best = [f.index(max(f)) for f in frac_l]  # the first largest, as argmax
    carried: list[str | None] = []
    for r in range(nr):
        c: str | None = None
        pc = prev[r]
        if (
            pc is not None
            and pc in names
            and frac_l[r][names.index(pc)] > params.carry_hold_fraction
        ):
            c = pc
        if c is None and frac_l[r][best[r]] > params.carry_on_fraction:
            c = names[best[r]]
        carried.append(c)

    # Pucks and clusters, robot by robot (the kept blobs, in order).
    link2 = params.link_distance_m**2
    off = float(t.rows.start)
    per_pucks: list[tuple] = []
    per_clusters: list[tuple] = []
    for blobs in blobs_of:
        kept = [i for i in blobs if keep_b[i]]
        per_pucks.append(
            tuple(
                [
                    _new(
                        Puck,
                        {
                            "xy_m": (xs[i], ys[i]),
                            "colour": names[col_b[i]],
                            "colour_index": col_b[i],
                            "uv_px": (uv_b[i][0], uv_b[i][1] + off),
                            "area_px": area_b[i],
                            "in_gripper": gripper_b[i],
                        },
                    )
                    for i in kept
                ]
            )
        )
        per_clusters.append(
            clusters_of(
                [xs[i] for i in kept],
                [ys[i] for i in kept],
                [col_b[i] for i in kept],
                [gripper_b[i] for i in kept],
                names,
                link2,
            )
        )
    return [
        _new(
            LocalMap,
            {
                "grid": _new(
                    OccupancyGrid,
                    {
                        "labels": grids[r],
                        "cell_m": params.cell_m,
                        "x_min_m": t.x_min_m,
                        "y_max_m": t.y_max_m,
                    },
                ),
                "pucks": per_pucks[r],
                "clusters": per_clusters[r],
                "carried": carried[r],
                "hole_fraction": frac_l[r][best[r]],
                "removed_near_robot": removed[r],
                "colours": names,
            },
        )
        for r in range(nr)
    ]
