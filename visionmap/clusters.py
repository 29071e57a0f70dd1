"""Puck-graph clustering (paper section 2.2) and the S_j, L_j, S, L selectors (equations 1-4).

An edge joins two pucks of the same colour closer than the link distance, 1.5
puck diameters (9.45 cm); clusters are the connected components of that graph.
The same code serves the robots' local maps and the global map of the arena.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import numpy as np

from visionmap.geometry import PUCK_DIAMETER_M
from visionmap.pairs import near_pairs
from visionmap.types import Cluster, _instance_without_init

LINK_DISTANCE_M = 1.5 * PUCK_DIAMETER_M
"""The paper's cluster link distance: 1.5 puck diameters, 9.45 cm."""


def _components(n: int, edges: list[tuple[int, int]]) -> tuple[list[int], list[int]]:
    """Connected components and node degrees of a graph on ``n`` nodes.

    A tiny union-find: for the handful of pucks a robot sees this is much
    cheaper than building a scipy sparse graph.  Each node gets the lowest
    index in its component as the component's number.
    """
    parent = list(range(n))
    degree = [0] * n
    for a, b in edges:
        degree[a] += 1
        degree[b] += 1
        while parent[a] != a:
            a = parent[a]
        while parent[b] != b:
            b = parent[b]
        if a != b:
            parent[max(a, b)] = min(a, b)
    comp = [0] * n
    for k in range(n):
        r = k
        while parent[r] != r:
            r = parent[r]
        comp[k] = r
    return comp, degree


def find_clusters(
    xy_m: np.ndarray,
    colour_index: np.ndarray,
    *,
    colours: Sequence[str],
    link_distance_m: float = LINK_DISTANCE_M,
    gripper: np.ndarray | None = None,
) -> tuple[Cluster, ...]:
    """Cluster pucks per colour.

    Parameters
    ----------
    xy_m : (N, 2) float
        Puck positions, metres (robot or world frame).
    colour_index : (N,) int
        Palette colour index of each puck.
    colours : sequence of str
        Colour names by index.
    link_distance_m : float
        Two pucks closer than this are linked (default 9.45 cm).
    gripper : (N,) bool, optional
        Marks the puck in the robot's own gripper.

    Returns
    -------
    tuple of Cluster
        Ordered by colour index, then by lowest member index.

    Examples
    --------
    >>> xy = np.array([[0.0, 0.0], [0.09, 0.0], [0.5, 0.5]])
    >>> [c.size for c in find_clusters(xy, np.array([0, 0, 0]), colours=["red"])]
    [2, 1]
    """
    xy, ci = _checked_pucks(xy_m, colour_index, link_distance_m)
    n = len(xy)
    if n == 0:
        return ()
    grip = [False] * n if gripper is None else np.asarray(gripper, bool).tolist()
    xs, ys = xy[:, 0].tolist(), xy[:, 1].tolist()
    cl = ci.tolist()
    edges = _edges(xy, ci, link_distance_m * link_distance_m)
    return _assemble(edges, xs, ys, cl, grip, colours)


def largest_cluster_sizes(
    xy_m: np.ndarray,
    colour_index: np.ndarray,
    *,
    n_colours: int,
    link_distance_m: float = LINK_DISTANCE_M,
) -> np.ndarray:
    """Size of the largest cluster of each colour, ``(n_colours,) int`` (0 for none).

    The same as the largest ``size`` per colour of :func:`find_clusters` (the same
    edges, so the same components), without building the clusters: the global
    map's metrics need only the sizes, and a learning environment measures them
    every step.

    Examples
    --------
    >>> xy = np.array([[0.0, 0.0], [0.09, 0.0], [0.5, 0.5], [0.9, 0.9]])
    >>> largest_cluster_sizes(xy, np.array([0, 0, 1, 1]), n_colours=3).tolist()
    [2, 1, 0]
    """
    xy, ci = _checked_pucks(xy_m, colour_index, link_distance_m)
    out = np.zeros(n_colours, int)
    if len(xy) == 0:
        return out
    comp, _ = _components(len(xy), _edges(xy, ci, link_distance_m * link_distance_m))
    sizes = np.bincount(comp, minlength=len(xy))
    roots = np.flatnonzero(sizes)
    np.maximum.at(out, ci[roots], sizes[roots])
    return out


def _checked_pucks(
    xy_m: np.ndarray, colour_index: np.ndarray, link_distance_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """``(xy (N, 2) float, colour (N,) int)``, or ``ValueError`` naming what is wrong."""
    xy = np.asarray(xy_m, dtype=float).reshape(-1, 2)
    ci = np.asarray(colour_index, dtype=int).reshape(-1)
    if len(ci) != len(xy):
        raise ValueError(
            f"colour_index must have one entry per puck, got {len(ci)} for {len(xy)} pucks"
        )
    if not link_distance_m > 0:
        raise ValueError(f"link_distance_m must be > 0, got {link_distance_m}")
    return xy, ci


ALL_PAIRS_MAX_PUCKS = 40
"""Up to this many pucks (the standard trial's global map), :func:`_edges` tests
all pairs; beyond it only the pairs near each other
(:func:`visionmap.pairs.near_pairs`).  Measured on random pucks: all pairs take
68 us at 40 pucks, 0.67 ms at 160 and 200 ms at 2,560 (with 100 MB of
temporaries); the near pairs 62 us, 95 us and 1.2 ms."""


def _edges(xy: np.ndarray, ci: np.ndarray, link2: float) -> list[tuple[int, int]]:
    """The puck graph's edges ``(i, j)``, ``i < j``: same-colour pucks nearer than ``sqrt(link2)``.

    A few pucks (a robot's view) are cheaper in plain Python, more (the global
    map) in numpy, and many on the near pairs only; each way computes the
    squared distance as it always has, on every pair that can be an edge, so
    the edges of a scene, and their order, never change."""
    n = len(xy)
    if n <= 24:
        return _list_edges(xy[:, 0].tolist(), xy[:, 1].tolist(), ci.tolist(), link2)
    if n <= ALL_PAIRS_MAX_PUCKS or not np.isfinite(xy).all():
        d = xy[:, None, :] - xy[None, :, :]
        adj = (np.einsum("ijk,ijk->ij", d, d) < link2) & (ci[:, None] == ci[None, :])
        ii, jj = np.nonzero(np.triu(adj, 1))
        return list(zip(ii.tolist(), jj.tolist(), strict=True))
    i, j = near_pairs(xy, math.sqrt(link2), all_pairs_up_to=ALL_PAIRS_MAX_PUCKS)
    d = xy[i] - xy[j]
    keep = (np.einsum("ij,ij->i", d, d) < link2) & (ci[i] == ci[j])
    return list(zip(i[keep].tolist(), j[keep].tolist(), strict=True))


def _list_edges(
    xs: list[float], ys: list[float], colour_index: list[int], link2: float
) -> list[tuple[int, int]]:
    """:func:`_edges` for plain lists, with ``(x_i - x_j)^2 + (y_i - y_j)^2`` in that order."""
    n = len(xs)
    edges = []
    for i in range(n):
        x, y, c = xs[i], ys[i], colour_index[i]
        for j in range(i + 1, n):
            if colour_index[j] == c:
                dx, dy = x - xs[j], y - ys[j]
                if dx * dx + dy * dy < link2:
                    edges.append((i, j))
    return edges


def clusters_of(
    xs: list[float],
    ys: list[float],
    colour_index: list[int],
    gripper: list[bool],
    colours: Sequence[str],
    link2: float,
) -> tuple[Cluster, ...]:
    """:func:`find_clusters` for pucks given as plain lists (a robot's few pucks, where
    plain Python beats numpy): an edge wherever two pucks of one colour are closer
    than ``sqrt(link2)``, with ``(x_i - x_j)^2 + (y_i - y_j)^2`` in that order.

    No puck and one puck, the views of most robots in a crowd, take a short cut to
    what ``_assemble`` builds for them (``tests/test_perception_batching.py``)."""
    n = len(xs)
    if n == 0:
        return ()
    if n == 1:
        return (_single(0, xs, ys, colour_index, gripper, colours),)
    return _assemble(
        _list_edges(xs, ys, colour_index, link2), xs, ys, colour_index, gripper, colours
    )


def _assemble(
    edges: list[tuple[int, int]],
    xs: list[float],
    ys: list[float],
    colour_index: list[int],
    gripper: list[bool],
    colours: Sequence[str],
) -> tuple[Cluster, ...]:
    """The clusters (connected components) of the puck graph with ``edges``.

    Without edges (most robots' views) every puck is a cluster of its own: a short
    cut to the same clusters, in the same order (by colour, then index)."""
    n = len(xs)
    if not edges:
        return tuple(
            [
                _single(k, xs, ys, colour_index, gripper, colours)
                for k in sorted(range(n), key=colour_index.__getitem__)
            ]
        )
    comp, degree = _components(n, edges)
    groups: dict[int, list[int]] = {}
    for k in range(n):
        groups.setdefault(comp[k], []).append(k)
    out = []
    # Components are numbered by their lowest member: order by colour, then that.
    for root in sorted(groups, key=lambda g: (colour_index[g], g)):
        members = groups[root]
        m = len(members)
        sx = sy = 0.0
        for k in members:
            sx += xs[k]
            sy += ys[k]
        c = colour_index[root]
        out.append(
            _instance_without_init(
                Cluster,
                {
                    "colour": colours[c],
                    "colour_index": c,
                    "size": m,
                    "centroid_m": (sx / m, sy / m),
                    "members": tuple(members),
                    "degrees": tuple([degree[k] for k in members]),
                    "contains_gripper": any([gripper[k] for k in members]),
                },
            )
        )
    return tuple(out)


def _single(
    k: int,
    xs: list[float],
    ys: list[float],
    colour_index: list[int],
    gripper: list[bool],
    colours: Sequence[str],
) -> Cluster:
    """The cluster of puck ``k`` alone, exactly as ``_assemble`` builds it (the same
    sums from 0.0, divided by a size of 1)."""
    c = colour_index[k]
    return _instance_without_init(
        Cluster,
        {
            "colour": colours[c],
            "colour_index": c,
            "size": 1,
            "centroid_m": ((0.0 + xs[k]) / 1, (0.0 + ys[k]) / 1),
            "members": (k,),
            "degrees": (0,),
            "contains_gripper": any([gripper[k]]),
        },
    )


def _pick(clusters: Iterable[Cluster], colour: str | None, largest: bool) -> Cluster | None:
    best: Cluster | None = None
    for c in clusters:
        if colour is not None and c.colour != colour:
            continue
        if best is None:
            best = c
            continue
        better = c.size > best.size if largest else c.size < best.size
        # Ties go to the cluster closer to straight ahead (smaller |y|), as the original did.
        tie = c.size == best.size and abs(c.centroid_m[1]) < abs(best.centroid_m[1])
        if better or tie:
            best = c
    return best


def smallest_cluster(clusters: Iterable[Cluster], colour: str | None = None) -> Cluster | None:
    """S_j (equation 1) for ``colour``, or S (equation 3) when ``colour`` is None.

    Ties on size go to the smaller ``|centroid y|``.  Returns None when there is no cluster.
    """
    return _pick(clusters, colour, largest=False)


def largest_cluster(clusters: Iterable[Cluster], colour: str | None = None) -> Cluster | None:
    """L_j (equation 2) for ``colour``, or L (equation 4) when ``colour`` is None."""
    return _pick(clusters, colour, largest=True)
