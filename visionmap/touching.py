"""Touching pucks: one blob that holds several dots, split into one puck per dot.

Perception reports one puck per blob (paper section 2.2).  Pucks that touch lie
with their coloured dots 2.1 cm apart (a 6.3 cm puck, a 4.2 cm dot), and a camera
that mixes the colours of neighbouring pixels (blur, chroma subsampling, a palette
that takes in pale edge pixels) joins such dots into one blob.  A cluster then
looks smaller than it is, and the pick-up and deposit rules, which read cluster
sizes, go wrong.

With a camera's *dot area* (the floor area that one puck's dot covers in its
segmented image, in m^2) a blob that covers ``k >= 2`` times it (rounded) is
split into ``k`` pucks: its pixels are grouped by k-means over their ground
points, started from points far apart (deterministic), and each group becomes a
blob of its own (area, centroid, gripper-hole test and ground point as
``visionmap.blobs`` gives them).  A blob's floor area is the sum of its pixels'
(``pixel_ground_areas``).  The dot area is 0 by default: the paper's one puck per
blob.
"""

from __future__ import annotations

import math

import numpy as np

from visionmap.blobs import Blobs, _ground_points

SRV1_DOT_AREA_M2 = 0.0027
"""The dot area of the SRV-1 camera read with the ``srv1`` palette: the largest floor
area of an isolated grid puck's blob in the real robots' grid images (robots 113-115,
160x120: 40.0 cm^2) over 1.5, rounded up, so that no isolated real puck is split
(``bench/sensor_perception.py`` prints those areas)."""

MAX_SPLIT = 12
"""At most this many pucks come from one blob."""
MIN_PART_PX = 3
"""Each part of a split blob has at least this many pixels at 160 px image width
(scaled with the image's area), or the colour's minimum area if that is more: far
away a pixel covers so much floor that a few pixels can seem to hold several dots."""
KMEANS_ITERATIONS = 20


def pixel_ground_areas(lut: np.ndarray) -> np.ndarray:
    """Per pixel of a calibration table ``lut`` (``(H, W, 2)``, ground metres, NaN
    where the floor is not seen), the floor area it covers (m^2): ``|det J|`` of the
    table's derivatives, central differences where both neighbours see the floor,
    else one-sided; 0 where neither does."""
    g = lut.astype(np.float64)

    def derivative(axis: int) -> np.ndarray:
        fwd = np.full_like(g, np.nan)
        bwd = np.full_like(g, np.nan)
        n = g.shape[axis]
        hi = [slice(None)] * 3
        lo = [slice(None)] * 3
        hi[axis], lo[axis] = slice(1, n), slice(0, n - 1)
        diff = g[tuple(hi)] - g[tuple(lo)]
        fwd[tuple(lo)] = diff
        bwd[tuple(hi)] = diff
        central = 0.5 * (fwd + bwd)
        return np.where(np.isnan(central), np.where(np.isnan(fwd), bwd, fwd), central)

    du, dv = derivative(1), derivative(0)
    area = np.abs(du[..., 0] * dv[..., 1] - du[..., 1] * dv[..., 0])
    area[~np.isfinite(area) | ~np.isfinite(g).all(axis=-1)] = 0.0
    return area


def pucks_in_blob(area_m2: float, dot_area_m2: float) -> int:
    """How many dots a blob covering ``area_m2`` of floor holds: ``area / dot_area``
    rounded half up, at least 1 and at most :data:`MAX_SPLIT`."""
    return max(1, min(MAX_SPLIT, int(area_m2 / dot_area_m2 + 0.5)))


def kmeans_groups(points: np.ndarray, k: int) -> np.ndarray:
    """Per point of ``points`` (``(n, 2)``, n >= k), its group ``0..k-1``: Lloyd's
    k-means, started from the point farthest from the mean and then, each in turn,
    the point farthest from the starts chosen (the first of equals).  Groups are
    numbered in the order of their first point."""
    d_mean = np.hypot(*(points - points.mean(axis=0)).T)
    starts = [int(np.argmax(d_mean))]
    nearest = np.hypot(*(points - points[starts[0]]).T)
    for _ in range(1, k):
        starts.append(int(np.argmax(nearest)))
        nearest = np.minimum(nearest, np.hypot(*(points - points[starts[-1]]).T))
    centres = points[starts].copy()
    group = np.full(len(points), -1)
    for _ in range(KMEANS_ITERATIONS):
        d = np.hypot(
            points[:, None, 0] - centres[None, :, 0], points[:, None, 1] - centres[None, :, 1]
        )
        new = np.argmin(d, axis=1)
        if np.array_equal(new, group):
            break
        group = new
        for j in range(k):
            members = group == j
            if members.any():
                centres[j] = points[members].mean(axis=0)
    # Renumber by first point (and drop groups that ended empty).
    _, first = np.unique(group, return_index=True)
    order = np.argsort(first)
    rank = np.empty(group.max() + 1, np.intp)
    rank[np.unique(group)[order]] = np.arange(len(order))
    return rank[group]


def split_touching(
    blobs: Blobs,
    keep: list[bool],
    puck_s: np.ndarray,
    *,
    n_samples: int,
    sample_uv: np.ndarray,
    sample_xy: np.ndarray,
    sample_area: np.ndarray,
    hole_rows: list[list[bool]],
    lut: np.ndarray,
    row0: int,
    dot_area_m2: float,
    min_part_px: list[float],
) -> tuple[Blobs, list[bool]]:
    """``blobs`` with every kept blob (``keep``) that holds several dots split into one
    per dot, and ``keep`` for the blobs returned (a part is kept).

    ``puck_s`` are the puck samples (indices into the batch's stacked samples,
    ``n_samples`` per robot) in the order of ``blobs.pixel_blob``; ``sample_uv``,
    ``sample_xy`` and ``sample_area`` are per sample of one robot its pixel in the
    crop ``(u, v)``, its ground point and its floor area; ``hole_rows``, ``lut`` and
    ``row0`` as ``visionmap.blobs.find_blobs`` takes them; ``min_part_px`` per colour
    the fewest pixels of a part.  Blobs stay in their
    order, each split one replaced by its parts (in the order of their first pixel).
    Returns ``blobs`` and ``keep`` themselves when none is split.
    """
    nb = len(blobs.area)
    if nb == 0 or dot_area_m2 <= 0:
        return blobs, keep
    own = puck_s % n_samples
    area_m2 = np.bincount(blobs.pixel_blob, sample_area[own], nb).tolist()
    ks = [
        max(1, min(pucks_in_blob(a, dot_area_m2), int(n // min_part_px[c]))) if k else 1
        for a, n, c, k in zip(area_m2, blobs.area, blobs.colour, keep, strict=True)
    ]
    if max(ks) < 2:
        return blobs, keep
    groups = {}  # per blob split, its pixels and their parts
    for i, k in enumerate(ks):
        if k >= 2:
            members = np.flatnonzero(blobs.pixel_blob == i)
            groups[i] = members, kmeans_groups(sample_xy[own[members]], k)
    counts = [int(groups[i][1].max()) + 1 if i in groups else 1 for i in range(nb)]
    new_keep = [k for k, n in zip(keep, counts, strict=True) for _ in range(n)]
    split = _with_parts(blobs, groups, counts, sample_uv[own], hole_rows, lut, row0)
    return split, new_keep


_PER_BLOB = Blobs._fields[:7]
"""The per-blob fields of :class:`Blobs` (``colour`` to ``ys``)."""


def _with_parts(
    blobs: Blobs,
    groups: dict[int, tuple[np.ndarray, np.ndarray]],
    counts: list[int],
    puck_uv: np.ndarray,
    hole_rows: list[list[bool]],
    lut: np.ndarray,
    row0: int,
) -> Blobs:
    """``blobs`` with each blob ``i`` in ``groups`` (its puck pixels and their parts)
    replaced by its ``counts[i]`` parts; ``puck_uv`` is per puck pixel its ``(u, v)``."""
    fields: dict[str, list] = {f: [] for f in _PER_BLOB}
    base = np.cumsum([0, *counts[:-1]])
    pixel_blob = base[blobs.pixel_blob]
    last_row, last_col = len(hole_rows) - 1, len(hole_rows[0]) - 1
    parts: list[int] = []  # the new blobs that are parts, whose ground points follow
    for i in range(len(counts)):
        if i not in groups:
            for f in _PER_BLOB:
                fields[f].append(getattr(blobs, f)[i])
            continue
        members, group = groups[i]
        pixel_blob[members] = base[i] + group
        for j in range(counts[i]):
            uv = puck_uv[members[group == j]]
            u, v = (float(c) for c in uv.mean(axis=0))
            in_hole = hole_rows[min(int(v + 0.5), last_row)][min(int(u + 0.5), last_col)]
            part = (blobs.colour[i], len(uv), blobs.robot[i], (u, v), in_hole, math.nan, math.nan)
            parts.append(len(fields["area"]))
            for f, value in zip(_PER_BLOB, part, strict=True):
                fields[f].append(value)
    xs, ys = _ground_points(lut, [fields["uv"][j] for j in parts], row0)
    for j, x, y in zip(parts, xs, ys, strict=True):
        fields["xs"][j], fields["ys"][j] = x, y
    of_robot: list[list[int]] = [[] for _ in blobs.of_robot]
    for j, r in enumerate(fields["robot"]):
        of_robot[r].append(j)
    return Blobs(*(fields[f] for f in _PER_BLOB), of_robot, pixel_blob)
