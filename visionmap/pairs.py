"""Close pairs among many points without testing every pair.

Two places compare every puck with every other: the physics world's overlap
test after each control step, and the global map's cluster edges.  For a few
dozen pucks all pairs are cheapest; for hundreds, the ``(N, N)`` arrays leave
the CPU caches and cost grows with the square of the count.  :func:`near_pairs`
then asks a k-d tree for the pairs that can be close, and the caller runs its
own distance test on those only, so that it finds exactly what it finds on all
pairs (``tests/test_pybullet_invariants.py`` and ``tests/test_metrics.py``
check both uses against all pairs).
"""

from __future__ import annotations

import numpy as np

NEAR_PAIRS_SLACK = 1e-6
"""Relative widening of :func:`near_pairs`' search radius, far above the rounding
of any distance (about 1e-16 relative), so that the tree's distances, computed
differently from the caller's, cannot leave out a pair that the caller's test
would find close."""


def near_pairs(
    xy: np.ndarray, within_m: float, *, all_pairs_up_to: int
) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs ``(i, j)``, ``i < j``, of points that hold every pair closer than ``within_m``.

    Parameters
    ----------
    xy : (N, 2) float64
        The points.
    within_m : float
        The distance below which a pair must be included.
    all_pairs_up_to : int
        Up to this many points, and wherever a coordinate is not finite, all
        pairs (``np.triu_indices(N, k=1)``).  Beyond it the pairs that a k-d
        tree finds within ``within_m`` widened by :data:`NEAR_PAIRS_SLACK`: a
        few more than those closer than ``within_m``, never fewer.

    Returns
    -------
    i, j : (K,) intp
        The pairs, in the order of ``np.triu_indices`` (by ``i``, then ``j``).

    Examples
    --------
    >>> xy = np.array([[0.0, 0.0], [5.0, 0.0], [0.05, 0.0], [5.0, 0.01]])
    >>> i, j = near_pairs(xy, 0.1, all_pairs_up_to=2)
    >>> list(zip(i.tolist(), j.tolist()))
    [(0, 2), (1, 3)]
    >>> len(near_pairs(xy, 0.1, all_pairs_up_to=4)[0])  # all 6 pairs
    6
    """
    n = len(xy)
    if n <= all_pairs_up_to or not np.isfinite(xy).all():
        return np.triu_indices(n, k=1)
    from scipy.spatial import cKDTree

    pairs = cKDTree(xy).query_pairs(within_m * (1.0 + NEAR_PAIRS_SLACK), output_type="ndarray")
    pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]  # i < j in each pair already
    return pairs[:, 0], pairs[:, 1]
