"""From an image to the local map (paper section 2.2).

``perceive`` segments a colour image with a palette (``segment``) and perceives
the label image; ``perceive_labels`` perceives a label image, as a simulator's
label camera gives.  The ``_batch`` functions do the same for several robots
that share one calibration, each step once for all of them (``_perceive_samples``).
The steps, with the rules each one applies:

1. Only the pixels that the calibration marks as seeing the floor are read (the
   "samples"); the others are ``UNSEEN``.
2. The occupancy grid: square cells of ``cell_m`` in the robot frame, from
   ``x_min_m = cell_m * floor(min x / cell_m)`` to ``cell_m * ceil(max x / cell_m)``
   and likewise in y, over the ground points of all pixels that see the floor.
   Every such pixel outside the gripper hole writes its label into the cell of its
   ground point, in raster order (the last one wins); cells no pixel writes stay
   ``UNSEEN``.
3. Blobs: per puck colour, the 8-connected components of its pixels, in raster
   order of their first pixel, each with its area, its centroid (the mean pixel)
   and its ground point: OpenCV's bilinear lookup in the calibration table at the
   centroid or, where one of the four pixels around it does not see the floor, the
   nearest pixel's entry (halves rounded to even, as OpenCV rounds).  Blobs below
   their colour's minimum area (the palette's, scaled with the image area), or
   whose ground point is NaN, are dropped; so is a fragment of a puck: a blob
   within ``fragment_m`` of another remaining blob of its colour that is at least
   ``fragment_area_ratio`` times larger.  Then, with a dot area (``dot_area_m2``
   above 0), a remaining blob whose pixels cover ``k >= 2`` times that much floor
   (rounded) is split into ``k`` touching pucks (``visionmap.touching``).
4. The gripper puck: of the remaining blobs whose centroid's pixel (rounded half
   up) is in the gripper hole, the largest (the first of equals).  The other blobs
   centred in the hole, and all blobs within ``gripper_fragment_m`` of it, are
   fragments of it and are dropped.
5. Pucks next to another robot, which may be holding them: a remaining blob other
   than the gripper puck with a pixel within ``r`` rows and columns of a ``ROBOT``
   pixel is dropped, and counted in ``removed_near_robot``.  ``r = max(1,
   round(robot_clearance_px * width / reference_width))``, with the palette's
   reference width (160 px without a palette); robot pixels 8-adjacent to the
   robot's own body (``gripper_body``) are its own edge and do not count.
6. The carried colour: per colour, the fraction of the gripper hole's pixels with
   its label.  The previous step's colour stays carried while its fraction exceeds
   ``carry_hold_fraction``; otherwise the colour of the largest fraction (the first
   of equals) is carried if that exceeds ``carry_on_fraction``.
7. The local map: the remaining blobs as pucks, in blob order, and their clusters.

Ground distances are compared squared, ``dx * dx + dy * dy < d**2`` with ``dx = x_i
- x_j`` and ``dy = y_i - y_j``, everywhere (clusters too).
"""

from __future__ import annotations

import functools
import itertools
import math
from dataclasses import dataclass

import cv2
import numpy as np

from visionmap import labels as L
from visionmap.blobs import Blobs, find_blobs
from visionmap.calibration import Calibration
from visionmap.clusters import LINK_DISTANCE_M, clusters_of
from visionmap.palette import Palette
from visionmap.touching import MIN_PART_PX, pixel_ground_areas, split_touching
from visionmap.types import LocalMap, OccupancyGrid, Puck, _instance_without_init

MAX_DOT_AREA_M2 = 0.01
"""The largest dot area that perception takes (a dot 11 cm across)."""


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
        Pucks whose blob comes this close to a robot pixel in the image (in rows
        and columns, at least 1 px) are removed, at 160 px image width (scaled
        with the image); 0 turns the rule off.  Robot pixels next to the robot's
        own body (``gripper_body``) are its own edge and do not count.
    carry_on_fraction, carry_hold_fraction : float
        Hysteresis on the gripper-hole fraction: a puck becomes carried above
        ``carry_on_fraction`` and stays carried while above ``carry_hold_fraction``.
    gripper_fragment_m : float
        Other blobs within this ground distance of the gripper puck are
        fragments of it and are dropped (the disc diameter, 4.2 cm).
    fragment_m, fragment_area_ratio : float
        A blob is a fragment of a puck (a highlight, a sliver of disc seen past
        the rim) and is dropped when another blob of the same colour at least
        ``fragment_area_ratio`` times larger lies within ``fragment_m``.  Two
        real pucks are never closer than one diameter (6.3 cm).
    dot_area_m2 : float
        The floor area one puck's dot covers in the camera's segmented image; above
        0, a blob covering ``k >= 2`` times it (rounded) is split into ``k`` touching
        pucks (``visionmap.touching``).  0, the default: one puck per blob.
    """

    cell_m: float = 0.01
    link_distance_m: float = LINK_DISTANCE_M
    robot_clearance_px: float = 2.0
    carry_on_fraction: float = 0.4
    carry_hold_fraction: float = 0.1
    gripper_fragment_m: float = 0.042
    fragment_m: float = 0.055
    fragment_area_ratio: float = 2.0
    dot_area_m2: float = 0.0

    def __post_init__(self) -> None:
        if not 0.001 <= self.cell_m <= 0.2:
            raise ValueError(f"cell_m must be in [0.001, 0.2], got {self.cell_m}")
        if not self.link_distance_m > 0:
            raise ValueError(f"link_distance_m must be > 0, got {self.link_distance_m}")
        if not 0 <= self.dot_area_m2 <= MAX_DOT_AREA_M2:
            raise ValueError(
                f"dot_area_m2 must be in [0, {MAX_DOT_AREA_M2}], got {self.dot_area_m2}"
            )
        if self.robot_clearance_px < 0:
            raise ValueError(f"robot_clearance_px must be >= 0, got {self.robot_clearance_px}")
        if not 0 <= self.carry_hold_fraction <= self.carry_on_fraction <= 1:
            raise ValueError(
                "need 0 <= carry_hold_fraction <= carry_on_fraction <= 1, got "
                f"{self.carry_hold_fraction} and {self.carry_on_fraction}"
            )


DEFAULT_PARAMS = PerceptionParams()


# --------------------------------------------------------------------------- tables


@dataclass(frozen=True, eq=False)
class _Tables:
    """Lookup tables of one calibration for one grid cell size (``_tables``).

    "Samples" are the labels of the pixels that see the floor, in the order of
    ``np.flatnonzero(cal.valid)``; "the crop" is the image rows ``rows``, which hold
    every such pixel.
    """

    width: int  # of the image
    n_pixels: int  # of the image
    rows: slice  # the crop
    valid_pix: np.ndarray  # per sample, its flat index in the image
    valid_cropped: np.ndarray  # per sample, its flat index in the crop
    grid_sample: np.ndarray  # the samples that fill the grid (not in the hole), ascending
    grid_cell: np.ndarray  # their flat grid-cell indices
    grid_shape: tuple[int, int]
    x_min_m: float
    y_max_m: float
    hole_sample: np.ndarray  # the samples in the gripper hole
    own_edge_sample: np.ndarray  # the samples 8-adjacent to the robot's own body
    hole: np.ndarray  # (h', w) bool: the gripper hole in the crop
    hole_rows: list[list[bool]]  # the same as Python lists
    lut: np.ndarray  # (h' + 1, w, 2) float32: the crop's ground points and the row below


@functools.lru_cache(maxsize=8)
def _tables(cal: Calibration, cell_m: float) -> _Tables:
    """The lookup tables of ``cal`` for grid cells of ``cell_m``.

    Memoised (calibrations compare by identity): every control step perceives with
    the same calibration, and building the tables takes milliseconds.
    """
    valid = cal.valid
    rows_any = np.flatnonzero(valid.any(axis=1))
    if len(rows_any) == 0:
        raise ValueError(f"calibration {cal.source!r} has no pixel that sees the floor")
    rows = slice(int(rows_any[0]), int(rows_any[-1]) + 1)
    w, h = cal.image_size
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
    return _Tables(
        width=w,
        n_pixels=w * h,
        rows=rows,
        valid_pix=valid_pix,
        valid_cropped=valid_pix - rows.start * w,
        grid_sample=fill,
        grid_cell=i * cols + j,
        grid_shape=(nrows, cols),
        x_min_m=float(x_min),
        y_max_m=float(y_max),
        hole_sample=np.flatnonzero(in_hole),
        own_edge_sample=np.flatnonzero(_own_edge(cal).ravel()[valid_pix]),
        hole=cal.hole[rows],
        hole_rows=cal.hole[rows].tolist(),
        lut=cal.lut[rows.start : rows.stop + 1],
    )


def _own_edge(cal: Calibration) -> np.ndarray:
    """(H, W) bool: the pixels 8-adjacent to the robot's own body (``gripper_body``).

    Their colour mixes the robot's own body with the floor, so a robot-coloured
    pixel there is the robot's own edge, not another robot."""
    body = cal.gripper_body.astype(np.uint8)
    return (cv2.dilate(body, np.ones((3, 3), np.uint8)) > 0) & ~cal.gripper_body


@dataclass(frozen=True, eq=False)
class _View:
    """The crops of a batch of robots, stacked one above the other into one image.

    Robot ``k``'s crop (its image rows ``_Tables.rows``, ``h'`` of them) is the rows
    ``k * rows_per_robot`` to ``k * rows_per_robot + h' - 1`` of the stack, and the
    ``rows_per_robot - h'`` rows below it are blank (no robot's pixels): a blob
    never runs from one robot into the next, and neither does a dilation by fewer
    rows than that.  The stack is ``nr * rows_per_robot`` rows of the image's width.
    """

    rows_per_robot: int
    to_view: np.ndarray  # (R * n,) per sample of each robot in turn, its flat index
    own_edge: np.ndarray  # the flat indices of every robot's own-edge samples


@functools.lru_cache(maxsize=32)
def _stacked_view(t: _Tables, nr: int, gap_rows: int) -> _View:
    """The stacked view of ``nr`` robots with ``gap_rows`` blank rows after each crop
    (memoised: the same few batch sizes come every step)."""
    rows_per_robot = t.rows.stop - t.rows.start + gap_rows
    robot = np.arange(nr)[:, None]
    to_view = (t.valid_cropped[None, :] + robot * (rows_per_robot * t.width)).ravel()
    own_edge = to_view.reshape(nr, -1)[:, t.own_edge_sample].ravel()
    return _View(rows_per_robot, to_view, own_edge)


@functools.lru_cache(maxsize=32)
def _image_samples(t: _Tables, nr: int) -> np.ndarray:
    """Per sample of ``nr`` stacked images (robot by robot), its flat index in the
    stack of full images (memoised)."""
    return (t.valid_pix[None, :] + np.arange(nr)[:, None] * t.n_pixels).ravel()


@functools.lru_cache(maxsize=32)
def _grid_gather(t: _Tables, nr: int) -> np.ndarray:
    """Per grid cell of ``nr`` stacked grids, the index of the sample that fills it
    among the ``nr * n`` stacked samples (the last one in raster order), or
    ``nr * n``, one past them, where none does (memoised)."""
    ns = len(t.valid_pix)
    last = np.full(t.grid_shape[0] * t.grid_shape[1], -1, np.intp)
    np.maximum.at(last, t.grid_cell, t.grid_sample)
    robot = np.arange(nr)[:, None]
    return np.where(last[None, :] >= 0, last[None, :] + robot * ns, nr * ns).ravel()


@functools.lru_cache(maxsize=32)
def _hole_bins(t: _Tables, nr: int, n_col: int) -> np.ndarray:
    """Per sample of ``nr`` stacked robots, what turns its puck label into a bin of one
    ``bincount``: ``robot * n_col + colour`` in the gripper hole, ``nr * n_col +
    colour`` (a spare robot) elsewhere (memoised)."""
    bins = np.full((nr, len(t.valid_pix)), nr * n_col - L.PUCK_BASE, np.intp)
    bins[:, t.hole_sample] = (np.arange(nr) * n_col - L.PUCK_BASE)[:, None]
    return bins.ravel()


# --------------------------------------------------------------------------- the pipeline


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

    Only the rows that see the floor are segmented, all robots' at once (stacked,
    with a grey row between robots that no class matches).  The result is
    ``perceive`` on each image with everything outside those rows left out of the
    segmentation: the same, except where an erosion or a minimum area would have
    counted pixels beyond them.

    Parameters
    ----------
    images_bgr : (R, H, W, 3) uint8
    previous_carried : list of (str or None), optional
        One per image.
    """
    imgs = np.asarray(images_bgr)
    if imgs.dtype != np.uint8 or imgs.ndim != 4 or imgs.shape[3] != 3:
        raise ValueError(f"images_bgr must be (R, H, W, 3) uint8, got {imgs.shape} {imgs.dtype}")
    _check_size(imgs[0], cal, "images_bgr")
    t = _tables(cal, params.cell_m)
    nr, _, w, _ = imgs.shape
    view = _stacked_view(t, nr, 1)
    stacked = np.full((nr, view.rows_per_robot, w, 3), 128, np.uint8)
    stacked[:, : view.rows_per_robot - 1] = imgs[:, t.rows]
    lab = segment(stacked.reshape(nr * view.rows_per_robot, w, 3), palette)
    samples = lab.reshape(-1).take(view.to_view).reshape(nr, -1)
    return _perceive_samples(samples, t, palette, params, previous_carried, None)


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
    and the per-blob rules over all robots' blobs together.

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
    t = _tables(cal, params.cell_m)
    nr = stack.shape[0]
    samples = stack.reshape(-1).take(_image_samples(t, nr)).reshape(nr, -1)
    return _perceive_samples(samples, t, palette, params, previous_carried, colours)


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
    t = _tables(cal, params.cell_m)
    s = np.asarray(samples)
    if s.dtype != np.uint8 or s.ndim != 2 or s.shape[1] != len(t.valid_pix):
        raise ValueError(
            f"samples must be (R, {len(t.valid_pix)}) uint8 (one label per floor pixel), got "
            f"{s.shape} {s.dtype}"
        )
    return _perceive_samples(s, t, palette, params, previous_carried, colours)


def _perceive_samples(
    samples: np.ndarray,
    t: _Tables,
    palette: Palette | None,
    params: PerceptionParams,
    previous_carried: list[str | None] | None,
    colours: tuple[str, ...] | None,
) -> list[LocalMap]:
    """The steps of the module docstring, each once for the whole batch: ``samples``
    is ``(R, n)``, robot by robot the labels of the pixels that see the floor (step 1)."""
    nr = samples.shape[0]
    prev: list[str | None] = [None] * nr if previous_carried is None else previous_carried
    if len(prev) != nr:
        raise ValueError(f"previous_carried must have {nr} entries, got {len(prev)}")
    names, min_area, lin_scale = _palette_rules(palette, colours, t.width)
    flat = samples.reshape(-1)
    # Step 2: the occupancy grids.
    grids = _fill_grids(flat, t, nr)
    # Step 3: the blobs, their ground points, and the rules on size and fragments.
    if nr < MANY_ROBOTS:
        robot_s, puck_s, puck_labels = _robot_and_puck_samples(flat, len(names))
    else:
        robot_s = None  # (_near_other_robots marks them from ``flat``)
        puck_s, puck_labels = _puck_samples(flat, len(names))
    blobs = _find_blobs(puck_s, puck_labels, t, nr)
    keep = _keep_large_and_seen(blobs, min_area)
    keep = _drop_fragments(blobs, keep, params)
    if params.dot_area_m2 > 0:
        min_part = [max(MIN_PART_PX * lin_scale**2, a) for a in min_area or [0.0] * len(names)]
        blobs, keep = _split_touching(blobs, keep, puck_s, t, params.dot_area_m2, min_part)
    # Step 4: the gripper pucks.
    gripper, keep = _gripper_pucks(blobs, keep, params)
    # Step 5: pucks next to other robots.
    near = _near_other_robots(blobs, flat, robot_s, puck_s, t, nr, params, lin_scale)
    keep, removed = _drop_near_robots(blobs, keep, near, gripper)
    # Step 6: the carried colours.
    fractions = _hole_fractions(puck_s, puck_labels, t, nr, len(names))
    carried = _carried(fractions, prev, names, params)
    # Step 7: the local maps.
    return _local_maps(blobs, keep, gripper, grids, fractions, carried, removed, names, t, params)


# --------------------------------------------------------------------------- the steps


def _palette_rules(
    palette: Palette | None, colours: tuple[str, ...] | None, width: int
) -> tuple[tuple[str, ...], list[float] | None, float]:
    """The puck colour names, the minimum blob area per colour (None without a palette)
    and the linear scale of pixel sizes, at image ``width``."""
    if palette is None:
        return tuple(colours or L.DEFAULT_PUCK_COLOURS), None, width / 160
    lin = width / palette.reference_size[0]
    return palette.colours, [c.min_area_px * lin**2 for c in palette.pucks], lin


_UNSEEN_ONLY = np.full(1, L.UNSEEN, np.uint8)
_UNSEEN_ONLY.flags.writeable = False
_ROBOT_U8 = np.uint8(L.ROBOT)
_PUCK_BASE_U8 = np.uint8(L.PUCK_BASE)


def _fill_grids(flat: np.ndarray, t: _Tables, nr: int) -> np.ndarray:
    """Step 2: the ``(R, rows, cols) uint8`` occupancy grids of ``nr`` robots' stacked
    samples ``flat``, in one gather from the samples with ``UNSEEN`` appended."""
    with_unseen = np.concatenate((flat, _UNSEEN_ONLY))
    return with_unseen.take(_grid_gather(t, nr)).reshape(nr, *t.grid_shape)


MANY_ROBOTS = 16
"""From this many robots in a batch on, perception finds the puck samples alone and
marks the robot samples in the view by one scatter of the whole batch's ``ROBOT``
mask (``_puck_samples``, ``_robot_view``); below it, one pass finds both kinds of
samples and the robot samples are scattered one by one (``_robot_and_puck_samples``),
which is cheaper for a few robots.  At 64 robots in a crowd, with some 68,000 robot
samples of 300,000, the whole-mask way takes about 0.75 of the time."""


def _robot_and_puck_samples(
    flat: np.ndarray, n_col: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The indices in ``flat`` of its ``ROBOT`` samples and of its puck samples of the
    first ``n_col`` colours, and those puck samples' labels.

    For batches below ``MANY_ROBOTS``.  One pass over the batch's samples (about 19,000
    a step for 4 robots) finds both; two would cost twice as much: ``ROBOT`` and the
    puck labels are one range of labels (``labels.PUCK_BASE`` follows ``labels.ROBOT``),
    and uint8 subtraction wraps the labels below it past the top of that range, so one
    comparison tests the range.
    """
    sel = (flat - _ROBOT_U8 <= n_col).nonzero()[0]
    sel_labels = flat[sel]
    is_puck = sel_labels != L.ROBOT
    return sel[~is_puck], sel[is_puck], sel_labels[is_puck]


def _puck_samples(flat: np.ndarray, n_col: int) -> tuple[np.ndarray, np.ndarray]:
    """The indices in ``flat`` of its puck samples of the first ``n_col`` colours, and
    their labels (as ``_robot_and_puck_samples`` finds them: uint8 subtraction wraps
    the labels below ``labels.PUCK_BASE`` past the top of the range)."""
    puck_s = np.flatnonzero(flat - _PUCK_BASE_U8 < n_col)
    return puck_s, flat[puck_s]


def _find_blobs(puck_s: np.ndarray, puck_labels: np.ndarray, t: _Tables, nr: int) -> Blobs:
    """Step 3: the blobs of the puck samples ``puck_s`` (stacked-sample indices,
    ascending) with labels ``puck_labels``: labelled in the stacked view of the batch,
    then each given to the robot whose rows hold its centroid (``blobs.find_blobs``)."""
    view = _stacked_view(t, nr, 1)
    return find_blobs(
        view.to_view[puck_s],
        puck_labels,
        nr,
        view.rows_per_robot,
        w=t.width,
        hole=t.hole,
        hole_rows=t.hole_rows,
        lut=t.lut,
        row0=t.rows.start,
    )


@functools.lru_cache(maxsize=8)
def _sample_geometry(t: _Tables) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per sample of one robot, its pixel ``(u, v)`` in the crop, its ground point and
    the floor area it covers (``touching.pixel_ground_areas``) (memoised)."""
    v, u = np.divmod(t.valid_cropped, t.width)
    area = pixel_ground_areas(t.lut)
    return np.c_[u, v].astype(np.float64), t.lut[v, u].astype(np.float64), area[v, u]


def _split_touching(
    blobs: Blobs,
    keep: list[bool],
    puck_s: np.ndarray,
    t: _Tables,
    dot_area_m2: float,
    min_part_px: list[float],
) -> tuple[Blobs, list[bool]]:
    """Step 3: ``blobs`` with the kept ones that hold several dots split into one per
    dot, and ``keep`` for them (``touching.split_touching``)."""
    uv, xy, area = _sample_geometry(t)
    return split_touching(
        blobs,
        keep,
        puck_s,
        n_samples=len(t.valid_pix),
        sample_uv=uv,
        sample_xy=xy,
        sample_area=area,
        hole_rows=t.hole_rows,
        lut=t.lut,
        row0=t.rows.start,
        dot_area_m2=dot_area_m2,
        min_part_px=min_part_px,
    )


# The rules per blob run in plain Python, robot by robot: a step has a few blobs per
# robot, where whole-array numpy calls cost more than the work they do.


def _keep_large_and_seen(blobs: Blobs, min_area: list[float] | None) -> list[bool]:
    """Step 3: per blob, whether it is at least its colour's minimum area and its ground
    point is not NaN (its centroid is where the floor is seen)."""
    isnan = math.isnan
    if min_area is None:
        return [not isnan(x) for x in blobs.xs]
    return [
        a >= min_area[c] and not isnan(x)
        for a, c, x in zip(blobs.area, blobs.colour, blobs.xs, strict=True)
    ]


def _drop_fragments(blobs: Blobs, keep: list[bool], params: PerceptionParams) -> list[bool]:
    """Step 3: ``keep`` without the fragments, the blobs within ``fragment_m`` of another
    kept blob of their colour at least ``fragment_area_ratio`` times larger."""
    nb = len(keep)
    if nb < 2 or params.fragment_m <= 0:
        return keep
    f2 = params.fragment_m**2
    ratio = params.fragment_area_ratio
    xs, ys, colour, area, robot = blobs.xs, blobs.ys, blobs.colour, blobs.area, blobs.robot
    out = []
    for i in range(nb):
        x, y, ci, a = xs[i], ys[i], colour[i], ratio * area[i]
        fragment = False
        for j in blobs.of_robot[robot[i]]:
            if area[j] >= a and colour[j] == ci and keep[j] and j != i:
                dx, dy = x - xs[j], y - ys[j]
                if dx * dx + dy * dy < f2:
                    fragment = True
                    break
        out.append(keep[i] and not fragment)
    return out


def _gripper_pucks(
    blobs: Blobs, keep: list[bool], params: PerceptionParams
) -> tuple[list[bool], list[bool]]:
    """Step 4: per blob, whether it is its robot's gripper puck (the largest kept blob
    centred in the hole, the first of equals), and ``keep`` without that puck's
    fragments (the robot's other blobs centred in the hole or within
    ``gripper_fragment_m`` of it)."""
    gripper = [False] * len(keep)
    keep = keep.copy()
    gf2 = params.gripper_fragment_m**2
    xs, ys, area, in_hole = blobs.xs, blobs.ys, blobs.area, blobs.in_hole
    for of_robot in blobs.of_robot:
        g = -1
        for i in of_robot:
            if keep[i] and in_hole[i] and (g < 0 or area[i] > area[g]):
                g = i
        if g < 0:
            continue
        gripper[g] = True
        for i in of_robot:
            if i != g:
                dx, dy = xs[i] - xs[g], ys[i] - ys[g]
                if in_hole[i] or dx * dx + dy * dy < gf2:
                    keep[i] = False
    return gripper, keep


def _near_other_robots(
    blobs: Blobs,
    flat: np.ndarray,
    robot_s: np.ndarray | None,
    puck_s: np.ndarray,
    t: _Tables,
    nr: int,
    params: PerceptionParams,
    lin_scale: float,
) -> list[bool]:
    """Step 5: per blob, whether one of its pixels lies within ``r`` rows and columns of
    a robot pixel that is not on the robot's own edge: the robot samples (``robot_s``,
    or where ``flat`` is ``ROBOT`` when that is None) marked in a stacked view with
    ``r`` blank rows between robots, dilated by ``r`` and read at the puck samples
    ``puck_s``."""
    nb = len(blobs.area)
    near = [False] * nb
    if not nb or params.robot_clearance_px <= 0:
        return near
    r = max(1, round(params.robot_clearance_px * lin_scale))
    view = _stacked_view(t, nr, r)
    robot = _robot_view(flat, robot_s, view, nr * view.rows_per_robot * t.width)
    if robot is None:
        return near
    if len(view.own_edge):
        robot[view.own_edge] = 0  # (each pixel of the view is at most one sample's)
    grown = cv2.dilate(robot.reshape(-1, t.width), _square(2 * r + 1))
    for i in blobs.pixel_blob[grown.take(view.to_view[puck_s]) > 0].tolist():
        near[i] = True
    return near


def _robot_view(
    flat: np.ndarray, robot_s: np.ndarray | None, view: _View, size: int
) -> np.ndarray | None:
    """The flat ``(size,) uint8`` stacked view with 1 at every ``ROBOT`` sample, 0
    elsewhere, or None without robot samples: from the robot samples ``robot_s``
    one by one, or (None, ``MANY_ROBOTS``) by one scatter of the whole mask."""
    if robot_s is not None:
        if not len(robot_s):
            return None
        robot = np.zeros(size, np.uint8)
        robot[view.to_view[robot_s]] = 1
        return robot
    is_robot = flat == _ROBOT_U8
    if not is_robot.any():
        return None
    robot = np.zeros(size, np.uint8)
    robot[view.to_view] = is_robot.view(np.uint8)
    return robot


@functools.cache
def _square(size: int) -> np.ndarray:
    """A ``size`` x ``size`` structuring element of ones (memoised; do not modify)."""
    return np.ones((size, size), np.uint8)


def _drop_near_robots(
    blobs: Blobs, keep: list[bool], near: list[bool], gripper: list[bool]
) -> tuple[list[bool], list[int]]:
    """Step 5: ``keep`` without the kept blobs near another robot, except gripper pucks,
    and per robot how many it drops."""
    removed = [0] * len(blobs.of_robot)
    keep = keep.copy()
    robot = blobs.robot
    for i, k in enumerate(keep):
        if k and near[i] and not gripper[i]:
            keep[i] = False
            removed[robot[i]] += 1
    return keep, removed


def _hole_fractions(
    puck_s: np.ndarray, puck_labels: np.ndarray, t: _Tables, nr: int, n_col: int
) -> list[list[float]]:
    """Step 6: per robot and colour, the fraction of the gripper hole's pixels with the
    colour's label, from one ``bincount`` of the puck samples."""
    nh = len(t.hole_sample)
    if not nh:
        return [[0.0] * n_col for _ in range(nr)]
    counts = np.bincount(
        _hole_bins(t, nr, n_col).take(puck_s) + puck_labels, minlength=(nr + 1) * n_col
    ).tolist()
    return [[c / nh for c in counts[r * n_col : (r + 1) * n_col]] for r in range(nr)]


def _carried(
    fractions: list[list[float]],
    previous: list[str | None],
    names: tuple[str, ...],
    params: PerceptionParams,
) -> list[str | None]:
    """Step 6: per robot, the carried colour, with hysteresis.  (The hold test reads the
    previous step's colour, which fixes the original's bug 4: no other colour can take
    over while a puck is held.)"""
    carried: list[str | None] = []
    for frac, pc in zip(fractions, previous, strict=True):
        c: str | None = None
        if pc is not None and pc in names and frac[names.index(pc)] > params.carry_hold_fraction:
            c = pc
        if c is None:
            best = frac.index(max(frac))  # the first largest
            if frac[best] > params.carry_on_fraction:
                c = names[best]
        carried.append(c)
    return carried


def _local_maps(
    blobs: Blobs,
    keep: list[bool],
    gripper: list[bool],
    grids: np.ndarray,
    fractions: list[list[float]],
    carried: list[str | None],
    removed: list[int],
    names: tuple[str, ...],
    t: _Tables,
    params: PerceptionParams,
) -> list[LocalMap]:
    """Step 7: per robot, its local map: the kept blobs as pucks, their clusters."""
    link2 = params.link_distance_m**2
    pucks, ends = _kept_pucks(blobs, keep, gripper, names, float(t.rows.start))
    kx, ky, kc, kg = (
        [p.xy_m[0] for p in pucks],
        [p.xy_m[1] for p in pucks],
        [p.colour_index for p in pucks],
        [p.in_gripper for p in pucks],
    )
    # (The hot path's result objects are built without their __init__; see
    # types._instance_without_init.)
    new = _instance_without_init
    out = []
    a = 0
    for r, b in enumerate(ends):
        frac = fractions[r]
        grid = new(
            OccupancyGrid,
            {
                "labels": grids[r],
                "cell_m": params.cell_m,
                "x_min_m": t.x_min_m,
                "y_max_m": t.y_max_m,
            },
        )
        out.append(
            new(
                LocalMap,
                {
                    "grid": grid,
                    "pucks": tuple(pucks[a:b]),
                    "clusters": clusters_of(kx[a:b], ky[a:b], kc[a:b], kg[a:b], names, link2),
                    "carried": carried[r],
                    "hole_fraction": max(frac),
                    "removed_near_robot": removed[r],
                    "colours": names,
                },
            )
        )
        a = b
    return out


def _kept_pucks(
    blobs: Blobs, keep: list[bool], gripper: list[bool], names: tuple[str, ...], row0: float
) -> tuple[list[Puck], list[int]]:
    """Step 7: the kept blobs of the whole batch as pucks, in blob order (robot by
    robot), and per robot the end of its pucks in that list.  (One pass over the
    batch: the same pucks as robot by robot, without a pass per robot.)"""
    xs, ys, colour, area, uv, robot = (
        blobs.xs,
        blobs.ys,
        blobs.colour,
        blobs.area,
        blobs.uv,
        blobs.robot,
    )
    new = _instance_without_init
    kept = [i for i, k in enumerate(keep) if k]
    pucks = [
        new(
            Puck,
            {
                "xy_m": (xs[i], ys[i]),
                "colour": names[colour[i]],
                "colour_index": colour[i],
                "uv_px": (uv[i][0], uv[i][1] + row0),
                "area_px": area[i],
                "in_gripper": gripper[i],
            },
        )
        for i in kept
    ]
    ends = [0] * len(blobs.of_robot)
    for i in kept:
        ends[robot[i]] += 1
    return pucks, list(itertools.accumulate(ends))


# --------------------------------------------------------------------------- colours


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


def _check_size(img: np.ndarray, cal: Calibration, name: str) -> None:
    w, h = cal.image_size
    if img.shape[:2] != (h, w):
        raise ValueError(
            f"{name} is {img.shape[1]}x{img.shape[0]} but the calibration is for {w}x{h}"
        )
