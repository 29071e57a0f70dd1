"""Pieces shared by the sorting behaviours: motion, cluster filtering, targets and frames.

The rules are the original simulator's (REFERENCE sections 3 and 4), with its
bugs fixed where noted.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from behaviours.contract import Command
from behaviours.movement import is_reachable, turn_duration_steps, wander_angle
from behaviours.vfh import VFHPlus, freer_side, obstacle_label_set
from visionmap import labels as L
from visionmap.clusters import LINK_DISTANCE_M
from visionmap.types import Cluster, LocalMap, OccupancyGrid, Puck

TARGET_MATCH_M = 0.10
"""A tracked target must reappear within this distance of where it was."""


PUCK_OBSTACLES = obstacle_label_set(pucks=True)
"""What PROBSEEK and CACHECONS avoid: walls, robots and pucks of every colour."""

_PUCK_OBSTACLES_BUT: tuple[frozenset[int], ...] = tuple(
    obstacle_label_set(pucks=True, exclude_colour_index=k) for k in range(L.MAX_PUCK_COLOURS)
)
"""``obstacle_label_set(pucks=True, exclude_colour_index=k)`` by ``k`` (:func:`_puck_obstacles`)."""


def wander(vfh: VFHPlus, lm: LocalMap, rng: np.random.Generator, *, sigma_rad: float) -> Command:
    """Wander (PU_SCAN, DE_SCAN): VFH+ towards a fresh ``N(0, sigma_rad**2)`` direction,
    avoiding walls, robots and every puck.  One normal variate is drawn."""
    goal = wander_angle(rng, sigma_rad=sigma_rad)
    return vfh.steer(lm.grid, goal, obstacle_labels=PUCK_OBSTACLES)


def steer_towards(
    vfh: VFHPlus, lm: LocalMap, bearing_rad: float, *, ignore_colour_index: int | None = None
) -> Command:
    """VFH+ towards ``bearing_rad``, avoiding walls, robots and pucks, except those of
    ``ignore_colour_index`` (CACHECONS' HOMING does not avoid its own cache cluster)."""
    return vfh.steer(lm.grid, bearing_rad, obstacle_labels=_puck_obstacles(ignore_colour_index))


def _puck_obstacles(ignore_colour_index: int | None) -> frozenset[int]:
    """``obstacle_label_set(pucks=True, exclude_colour_index=ignore_colour_index)``, made once.

    HOMING and EXILE steer every step; building the set anew (two frozenset
    operations) and hashing the new set in VFH+'s finder cache cost about 1.5 us
    a call, where these sets are constants.  Out-of-range indices still raise.
    """
    if ignore_colour_index is None:
        return PUCK_OBSTACLES
    if type(ignore_colour_index) is int and 0 <= ignore_colour_index < len(_PUCK_OBSTACLES_BUT):
        return _PUCK_OBSTACLES_BUT[ignore_colour_index]
    return obstacle_label_set(pucks=True, exclude_colour_index=ignore_colour_index)


@dataclass(frozen=True)
class Turn:
    """A turn on the spot (BHD's TURN, PROBSEEK's DE_TURN).

    Attributes
    ----------
    side : {+1, -1}
        +1 turns left (CCW), -1 right.
    steps : int
        How many control steps it lasts.
    """

    side: int = 1
    steps: int = 0


def draw_turn(
    grid: OccupancyGrid, rng: np.random.Generator, *, min_steps: int, extra_steps: int
) -> Turn:
    """A turn towards the freer side of ``grid`` lasting ``min_steps + U{0..extra_steps}``
    steps (one integer is drawn)."""
    side = freer_side(grid)
    return Turn(side, turn_duration_steps(rng, min_steps=min_steps, extra_steps=extra_steps))


def to_world(pose: tuple[float, float, float], xy_m: tuple[float, float]) -> tuple[float, float]:
    """Robot-frame point to the arena frame (``pose`` is the robot's ``(x, y, theta)``)."""
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    return (x + c * xy_m[0] - s * xy_m[1], y + s * xy_m[0] + c * xy_m[1])


def to_robot(pose: tuple[float, float, float], xy_m: tuple[float, float]) -> tuple[float, float]:
    """Arena-frame point to the robot frame."""
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    dx, dy = xy_m[0] - x, xy_m[1] - y
    return (c * dx + s * dy, -s * dx + c * dy)


def _reachable(xy: tuple[float, float]) -> bool:
    return bool(is_reachable(xy))


def filter_clusters(
    lm: LocalMap,
    *,
    clusters: Sequence[Cluster] | None = None,
    link_distance_m: float = LINK_DISTANCE_M,
) -> list[Cluster]:
    """The clusters a robot may target (REFERENCE section 3, "Filtering").

    Removes the carried cluster, clusters whose centroid is unreachable, and,
    while carrying, clusters of other colours and clusters that neighbour a
    cluster of another colour.  Pucks next to other robots were already
    removed by perception.  ``clusters`` (some of ``lm.clusters``, in their
    order) are filtered instead of all of ``lm.clusters`` when given.
    """
    out: list[Cluster] = []
    pucks = lm.pucks
    carrying = lm.carried
    r2 = link_distance_m * link_distance_m
    for c in lm.clusters if clusters is None else clusters:
        if c.contains_gripper or not _reachable(c.centroid_m):
            continue
        if carrying is not None:
            if c.colour != carrying:
                continue
            if _neighbours_other_colour(c, pucks, r2):
                continue
        out.append(c)
    return out


def _neighbours_other_colour(c: Cluster, pucks: Sequence[Puck], r2: float) -> bool:
    for i in c.members:
        xi, yi = pucks[i].xy_m
        for p in pucks:
            if (
                p.colour_index != c.colour_index
                and (p.xy_m[0] - xi) ** 2 + (p.xy_m[1] - yi) ** 2 < r2
            ):
                return True
    return False


def pickup_puck(c: Cluster, pucks: Sequence[Puck]) -> Puck | None:
    """The puck to take from cluster ``c``: the left- or right-most, whichever has the lower
    degree (the left on a tie); None if it is unreachable."""
    if not c.members:
        return None
    deg = dict(zip(c.members, c.degrees, strict=True)) if c.degrees else dict.fromkeys(c.members, 0)
    left = max(c.members, key=lambda i: pucks[i].xy_m[1])
    right = min(c.members, key=lambda i: pucks[i].xy_m[1])
    pick = right if deg[right] < deg[left] else left
    p = pucks[pick]
    return p if _reachable(p.xy_m) else None


def track_puck(lm: LocalMap, previous_xy_m: tuple[float, float]) -> tuple[float, float] | None:
    """Where the tracked pick-up target is now: the closest puck of any colour, if it is
    within ``TARGET_MATCH_M`` of the previous position and reachable (no ego-motion
    correction, as in the original); None if lost."""
    return _track((p.xy_m for p in lm.pucks if not p.in_gripper), previous_xy_m)


def track_cluster(lm: LocalMap, previous_xy_m: tuple[float, float]) -> tuple[float, float] | None:
    """Where the tracked deposit target is now: the closest cluster centroid other than the
    carried cluster, within ``TARGET_MATCH_M`` and reachable; None if lost."""
    return _track((c.centroid_m for c in lm.clusters if not c.contains_gripper), previous_xy_m)


def _track(
    points: Iterable[tuple[float, float]], previous_xy_m: tuple[float, float]
) -> tuple[float, float] | None:
    """The first point closest to ``previous_xy_m``, if it is within ``TARGET_MATCH_M``
    and reachable; else None."""
    best = None
    bd = TARGET_MATCH_M**2
    px, py = previous_xy_m
    for xy in points:
        d = (xy[0] - px) ** 2 + (xy[1] - py) ** 2
        if d < bd:
            bd, best = d, xy
    if best is None or not _reachable(best):
        return None
    return best


def contacted_cluster(lm: LocalMap) -> bool:
    """True when the gripper puck is part of a cluster of more than one puck."""
    c = lm.carried_cluster
    return c is not None and c.size > 1


def wrap_angle(a: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def cluster_near_point(
    lm: LocalMap,
    pose: tuple[float, float, float],
    colour: str,
    point_world_m: tuple[float, float],
    threshold_m: float,
) -> Cluster | None:
    """The cluster of ``colour`` closest to a world point with a puck within ``threshold_m``
    of it (the paper's C_j, the robot's view of its cache cluster), or None."""
    q = to_robot(pose, point_world_m)
    best: Cluster | None = None
    bd = threshold_m * threshold_m
    for c in lm.clusters:
        if c.colour != colour:
            continue
        for i in c.members:
            x, y = lm.pucks[i].xy_m
            d = (x - q[0]) ** 2 + (y - q[1]) ** 2
            if d < bd:
                bd, best = d, c
    return best
