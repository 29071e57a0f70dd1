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

from dataclasses import dataclass

import cv2
import numpy as np

from visionmap import labels as L
from visionmap.calibration import Calibration
from visionmap.clusters import LINK_DISTANCE_M, find_clusters
from visionmap.palette import Palette
from visionmap.types import LocalMap, OccupancyGrid, Puck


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
        removed, at 160 px image width (scaled with the image).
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
    """Per-calibration lookup tables, built once."""

    rows: slice  # image rows that hold seeing pixels
    valid: np.ndarray  # (h', w) bool, cropped to rows
    grid_pix: np.ndarray  # flat indices (cropped image) of pixels that fill the grid
    grid_cell: np.ndarray  # their flat grid-cell indices
    grid_shape: tuple[int, int]
    x_min_m: float
    y_max_m: float
    hole_pix: np.ndarray  # flat indices (cropped image) of hole pixels
    hole_mask: np.ndarray  # (h', w) bool
    lut: np.ndarray  # (h', w, 2) float32, cropped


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
    v = valid[rows]
    lut = cal.lut[rows]
    hole = cal.hole[rows]
    fill = v & ~hole
    g = lut[fill].astype(float)
    x_min = np.floor(np.nanmin(lut[v][:, 0]) / cell_m) * cell_m
    x_max = np.ceil(np.nanmax(lut[v][:, 0]) / cell_m) * cell_m
    y_min = np.floor(np.nanmin(lut[v][:, 1]) / cell_m) * cell_m
    y_max = np.ceil(np.nanmax(lut[v][:, 1]) / cell_m) * cell_m
    cols = round((x_max - x_min) / cell_m) + 1
    nrows = round((y_max - y_min) / cell_m) + 1
    j = np.floor(0.5 + (g[:, 0] - x_min) / cell_m).astype(np.int64)
    i = np.floor(0.5 + (y_max - g[:, 1]) / cell_m).astype(np.int64)
    t = _Tables(
        rows=rows,
        valid=v,
        grid_pix=np.flatnonzero(fill),
        grid_cell=i * cols + j,
        grid_shape=(nrows, cols),
        x_min_m=float(x_min),
        y_max_m=float(y_max),
        hole_pix=np.flatnonzero(hole),
        hole_mask=hole,
        lut=lut,
    )
    cache[cell_m] = t
    return t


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


def _check_size(img: np.ndarray, cal: Calibration, name: str) -> None:
    w, h = cal.image_size
    if img.shape[:2] != (h, w):
        raise ValueError(
            f"{name} is {img.shape[1]}x{img.shape[0]} but the calibration is for {w}x{h}"
        )


def _blobs(
    seen: np.ndarray, n_colours: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """8-connected blobs of each puck colour in a label image.

    Returns ``(colour, area, centroid (B, 2), pixel_index, pixel_blob)``: per
    blob its colour index, area and centroid ``(u, v)``, and for every puck
    pixel its flat index and blob number.

    One labelling pass runs over all puck colours together, which is exact
    whenever discs of different colours do not touch in the image; a component
    that holds two colours is split by labelling those colours separately.
    """
    h, w = seen.shape
    flat = seen.ravel()
    pix = np.flatnonzero((flat >= L.PUCK_BASE) & (flat < L.PUCK_BASE + n_colours))
    if len(pix) == 0:
        z = np.zeros(0, np.int64)
        return z, z, np.zeros((0, 2)), z, z
    mask = np.zeros(h * w, np.uint8)
    mask[pix] = 1
    n, comp = cv2.connectedComponents(mask.reshape(h, w), connectivity=8, ltype=cv2.CV_32S)
    blob = comp.ravel()[pix].astype(np.intp) - 1
    lab = flat[pix].astype(float)
    nb = n - 1
    area = np.bincount(blob, minlength=nb)
    s1 = np.bincount(blob, lab, nb)
    mixed = np.flatnonzero(np.bincount(blob, lab * lab, nb) * area != s1 * s1)
    if len(mixed):
        # Relabel the pixels of mixed components colour by colour.
        bad = np.isin(blob, mixed)
        nxt = nb
        for k in np.unique(lab[bad]).tolist():
            sel = bad & (lab == k)
            m = np.zeros(h * w, np.uint8)
            m[pix[sel]] = 1
            nk, ck = cv2.connectedComponents(m.reshape(h, w), connectivity=8, ltype=cv2.CV_32S)
            blob[sel] = ck.ravel()[pix[sel]] - 1 + nxt
            nxt += nk - 1
        _, blob = np.unique(blob, return_inverse=True)
        nb = int(blob.max()) + 1
        area = np.bincount(blob, minlength=nb)
        s1 = np.bincount(blob, lab, nb)
    lo = np.rint(s1 / area).astype(np.int64)
    cent = np.empty((nb, 2))
    cent[:, 0] = np.bincount(blob, pix % w, nb) / area
    cent[:, 1] = np.bincount(blob, pix // w, nb) / area
    return lo - L.PUCK_BASE, area, cent, pix, blob


def _lookup(lut: np.ndarray, u: float, v: float) -> tuple[float, float]:
    """Bilinear ground lookup at a sub-pixel point; the nearest pixel where a neighbour is NaN."""
    h, w = lut.shape[:2]
    u = min(max(u, 0.0), w - 1.0)
    v = min(max(v, 0.0), h - 1.0)
    u0 = min(int(u), w - 2)
    v0 = min(int(v), h - 2)
    fu, fv = u - u0, v - v0
    q = lut[v0 : v0 + 2, u0 : u0 + 2].tolist()
    (a, b), (c, d) = q
    x = (a[0] * (1 - fu) + b[0] * fu) * (1 - fv) + (c[0] * (1 - fu) + d[0] * fu) * fv
    if x == x:  # not NaN
        y = (a[1] * (1 - fu) + b[1] * fu) * (1 - fv) + (c[1] * (1 - fu) + d[1] * fu) * fv
        return x, y
    p = lut[int(v + 0.5), int(u + 0.5)].tolist()
    return p[0], p[1]


def _assemble(
    t: _Tables,
    params: PerceptionParams,
    names: tuple[str, ...],
    grid: np.ndarray,
    hole_labels: np.ndarray,
    col: list[int],
    area: list[int],
    cent: list[list[float]],
    near: list[bool],
    previous_carried: str | None,
    v_offset: int,
) -> LocalMap:
    """Turn one image's blobs into its local map (plain Python: a robot sees a handful)."""
    lut = t.lut
    hole = t.hole_mask
    n = len(col)
    xy: list[tuple[float, float]] = []
    keep: list[bool] = []
    in_hole: list[bool] = []
    for u, v in cent:
        g = _lookup(lut, u, v)
        xy.append(g)
        keep.append(g[0] == g[0])  # blobs centred where the floor is not seen are dropped
        in_hole.append(bool(hole[int(v + 0.5), int(u + 0.5)]))
    # Fragments: a blob next to a much larger blob of its own colour is part of that puck.
    fr2 = params.fragment_m**2
    ratio = params.fragment_area_ratio
    if params.fragment_m > 0 and n > 1:
        frag = [False] * n
        for i in range(n):
            if not keep[i]:
                continue
            xi, yi = xy[i]
            for j in range(n):
                if (
                    j != i
                    and keep[j]
                    and col[j] == col[i]
                    and area[j] >= ratio * area[i]
                    and (xy[j][0] - xi) ** 2 + (xy[j][1] - yi) ** 2 < fr2
                ):
                    frag[i] = True
                    break
        keep = [k and not f for k, f in zip(keep, frag, strict=True)]
    gripper = -1
    cands = [i for i in range(n) if keep[i] and in_hole[i]]
    if cands:
        gripper = max(cands, key=lambda i: area[i])
        gx, gy = xy[gripper]
        r2 = params.gripper_fragment_m**2
        for i in range(n):
            if (
                i != gripper
                and keep[i]
                and (in_hole[i] or (xy[i][0] - gx) ** 2 + (xy[i][1] - gy) ** 2 < r2)
            ):
                keep[i] = False
    removed = 0
    for i in range(n):
        if keep[i] and near[i] and i != gripper:  # our own gripper puck is never another's
            keep[i] = False
            removed += 1

    # Carried colour, with hysteresis (fixes the original's bug 4: the hold test
    # uses the previous step's state and colour, so no other colour can take over).
    n_col = len(names)
    nh = len(hole_labels)
    if nh:
        counts = np.bincount(hole_labels, minlength=L.PUCK_BASE + n_col)
        frac = (counts[L.PUCK_BASE : L.PUCK_BASE + n_col] / nh).tolist()
    else:
        frac = [0.0] * n_col
    best = max(range(n_col), key=frac.__getitem__)
    carried: str | None = None
    if (
        previous_carried is not None
        and previous_carried in names
        and frac[names.index(previous_carried)] > params.carry_hold_fraction
    ):
        carried = previous_carried
    if carried is None and frac[best] > params.carry_on_fraction:
        carried = names[best]

    idx = [i for i in range(n) if keep[i]]
    pucks = tuple(
        Puck(
            xy_m=xy[i],
            colour=names[col[i]],
            colour_index=col[i],
            uv_px=(cent[i][0], cent[i][1] + v_offset),
            area_px=area[i],
            in_gripper=i == gripper,
        )
        for i in idx
    )
    clusters = find_clusters(
        np.array([xy[i] for i in idx], float).reshape(-1, 2),
        np.array([col[i] for i in idx], int),
        colours=names,
        link_distance_m=params.link_distance_m,
        gripper=np.array([i == gripper for i in idx], bool),
    )
    return LocalMap(
        grid=OccupancyGrid(labels=grid, cell_m=params.cell_m, x_min_m=t.x_min_m, y_max_m=t.y_max_m),
        pucks=pucks,
        clusters=clusters,
        carried=carried,
        hole_fraction=float(frac[best]),
        removed_near_robot=removed,
        colours=tuple(names),
    )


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

    The same result as calling ``perceive_labels`` on each image, but the
    masking, the grid fill and the blob labelling run once over the stack.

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
    nr = stack.shape[0]
    prev = previous_carried if previous_carried is not None else [None] * nr
    if len(prev) != nr:
        raise ValueError(f"previous_carried must have {nr} entries, got {len(prev)}")
    names = palette.colours if palette is not None else (colours or L.DEFAULT_PUCK_COLOURS)
    t = tables(cal, params.cell_m)
    w = cal.image_size[0]
    hr = t.rows.stop - t.rows.start
    # Crop to the rows that see the floor; a blank separator row keeps robots apart.
    seen = np.full((nr, hr + 1, w), L.UNSEEN, np.uint8)
    seen[:, :hr] = np.where(t.valid, stack[:, t.rows], np.uint8(L.UNSEEN))
    flat = seen.reshape(nr, -1)

    cells = np.full((nr, t.grid_shape[0] * t.grid_shape[1]), L.UNSEEN, np.uint8)
    cells[:, t.grid_cell] = flat[:, t.grid_pix]
    grids = cells.reshape(nr, *t.grid_shape)
    holes = flat[:, t.hole_pix]

    lin_scale = w / (palette.reference_size[0] if palette is not None else 160)
    big_view = seen.reshape(nr * (hr + 1), w)
    col, area, cent, pix, blob = _blobs(big_view, len(names))
    near = np.zeros(len(col), bool)
    if len(col) and params.robot_clearance_px > 0:
        robot = (big_view == L.ROBOT).view(np.uint8)
        if robot.any():
            r = max(1, round(params.robot_clearance_px * lin_scale))
            grown = cv2.dilate(robot, np.ones((2 * r + 1, 2 * r + 1), np.uint8))
            near[np.unique(blob[grown.ravel()[pix] > 0])] = True
    if palette is not None and len(col):
        min_area = np.array([c.min_area_px for c in palette.pucks]) * lin_scale**2
        ok = area >= min_area[col]
        col, area, cent, near = col[ok], area[ok], cent[ok], near[ok]
    which = (cent[:, 1] // (hr + 1)).astype(int)
    cent[:, 1] -= which * (hr + 1)
    col_l, area_l, cent_l, near_l, which_l = (
        col.tolist(),
        area.tolist(),
        cent.tolist(),
        near.tolist(),
        which.tolist(),
    )
    out = []
    for r in range(nr):
        sel = [i for i, k in enumerate(which_l) if k == r]
        out.append(
            _assemble(
                t,
                params,
                tuple(names),
                grids[r],
                holes[r],
                [col_l[i] for i in sel],
                [area_l[i] for i in sel],
                [cent_l[i] for i in sel],
                [near_l[i] for i in sel],
                prev[r],
                t.rows.start,
            )
        )
    return out
