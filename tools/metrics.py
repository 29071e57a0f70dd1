"""World-side metrics of a sorting trial (paper section 3.4, Fig. 11).

These use the global map: clusters of the pucks' world positions, made by the
same cluster code as the robots' local maps.  Behaviours never see them.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from visionmap.clusters import LINK_DISTANCE_M, find_clusters, largest_cluster_sizes
from visionmap.types import Cluster


def global_clusters(
    puck_xy_m: np.ndarray,
    puck_colour: np.ndarray,
    *,
    colours: Sequence[str],
    link_distance_m: float = LINK_DISTANCE_M,
) -> tuple[Cluster, ...]:
    """Clusters of the global map, in the arena frame."""
    return find_clusters(puck_xy_m, puck_colour, colours=colours, link_distance_m=link_distance_m)


def percentage_completion(
    puck_xy_m: np.ndarray,
    puck_colour: np.ndarray,
    *,
    n_colours: int,
    link_distance_m: float = LINK_DISTANCE_M,
) -> tuple[float, np.ndarray]:
    """PC (equation 6): ``100 * sum_j size(A_j) / n``.

    Returns
    -------
    pc : float
        Percentage completion, 0-100.
    largest : (n_colours,) int
        Size of the largest cluster of each colour.

    Examples
    --------
    >>> xy = np.array([[0.0, 0.0], [0.07, 0.0], [0.5, 0.5], [0.9, 0.9]])
    >>> percentage_completion(xy, np.array([0, 0, 1, 1]), n_colours=2)[0]
    75.0
    """
    xy = np.asarray(puck_xy_m, float).reshape(-1, 2)
    n = len(xy)
    if n == 0:
        return 0.0, np.zeros(n_colours, int)
    largest = largest_cluster_sizes(
        xy, puck_colour, n_colours=n_colours, link_distance_m=link_distance_m
    )
    return 100.0 * float(largest.sum()) / n, largest


def steps_to_completion(
    steps: Sequence[int], pc: Sequence[float], *, threshold: float = 50.0
) -> int:
    """STC: the first stored step at which PC reaches ``threshold``; -1 if never."""
    for s, v in zip(steps, pc, strict=True):
        if v >= threshold:
            return int(s)
    return -1


def time_weighted_completion(steps: Sequence[int], pc: Sequence[float]) -> float:
    """TWC (equation 7): ``sum_t t * PC_t / 100 / sum_t t`` over the stored steps.

    Examples
    --------
    >>> time_weighted_completion([0, 100, 200], [0.0, 50.0, 100.0])
    0.8333333333333334
    """
    t = np.asarray(steps, float)
    v = np.asarray(pc, float)
    den = t.sum()
    if den <= 0:
        return float(v[-1] / 100.0) if len(v) else 0.0
    return float((t * v).sum() / 100.0 / den)


def cache_point_variance(cache_points_m: np.ndarray) -> np.ndarray:
    """Convergence of cache points per colour (Fig. 11).

    For each colour, the variance of the distances of the robots' cache points
    from their centroid.  Robots without a cache for a colour are left out.

    Parameters
    ----------
    cache_points_m : (R, C, 2) float
        Every robot's cache point of every colour, NaN where it has none.

    Returns
    -------
    (C,) float64
        NaN for a colour with fewer than two cache points.
    """
    cp = np.asarray(cache_points_m, float)
    if cp.ndim != 3 or cp.shape[2] != 2:
        raise ValueError(f"cache_points_m must be (robots, colours, 2), got {cp.shape}")
    out = np.full(cp.shape[1], np.nan)
    for k in range(cp.shape[1]):
        pts = cp[:, k]
        pts = pts[np.isfinite(pts).all(axis=1)]
        if len(pts) >= 2:
            d = np.linalg.norm(pts - pts.mean(axis=0), axis=1)
            out[k] = float(d.var())
    return out
