"""Crowded starts: robots drawn anywhere, then pushed apart until none overlaps.

The original simulator places robots without an overlap test once its spacing
tries run out, and lets Box2D push the overlapping ones apart on the first
steps (with 64 robots in the standard arena the closest two start 2 cm
apart).  Pushing deep overlaps apart in pybullet would launch robots over
each other, so here the separation is done geometrically before the world is
built: each robot is its convex outline, and overlapping pairs are moved apart
along the axis of least penetration (the separating axis theorem), walls push
robots back inside, and this repeats until no two outlines come closer than a
margin.  Headings do not change.

:func:`separate_robots` is the whole procedure; :func:`outline_penetrations`
is its pair test, which ``tests/test_separation.py`` checks against a slow
point-in-polygon oracle.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull, cKDTree

from platforms.pybullet_sim.arena import Arena
from platforms.pybullet_sim.robot import (
    BOUND_CENTRE,
    BOUND_RADIUS_M,
    GRIPPER_CENTRE,
    GRIPPER_OUTER_RADIUS_M,
    OUTLINE_VERTICES,
    rotate,
)

__all__ = ["CONVEX_OUTLINE", "outline_penetrations", "separate_robots"]


def _convex_outline(sides: int = 16) -> np.ndarray:
    """The convex hull of the outline and of the gripper as a full disc (a polygon
    of ``sides`` sides around its outer circle), counter-clockwise."""
    angle = np.arange(sides) * (2.0 * np.pi / sides)
    radius = GRIPPER_OUTER_RADIUS_M / np.cos(np.pi / sides)
    disc = GRIPPER_CENTRE + radius * np.column_stack([np.cos(angle), np.sin(angle)])
    points = np.vstack([OUTLINE_VERTICES, disc])
    return points[ConvexHull(points).vertices]


CONVEX_OUTLINE = _convex_outline()
"""(V, 2) the convex hull of the robot's outline with the gripper as a full disc,
counter-clockwise, robot frame: it holds the whole robot, pocket included."""
_EDGE = np.roll(CONVEX_OUTLINE, -1, axis=0) - CONVEX_OUTLINE
_NORMALS = np.column_stack([_EDGE[:, 1], -_EDGE[:, 0]]) / np.hypot(*_EDGE.T)[:, None]
"""(V, 2) the outward unit normals of :data:`CONVEX_OUTLINE`'s edges, robot frame."""

MAX_ITERATIONS = 4000
"""Rounds of pushing apart before :func:`separate_robots` gives up."""


def outline_penetrations(poses: np.ndarray, pairs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """How deep each pair of robot outlines overlaps, and along which axis.

    Parameters
    ----------
    poses : (R, 3) float
        Camera poses ``(x, y, theta)``, arena frame.
    pairs : (P, 2) int
        Robot index pairs ``(a, b)``.

    Returns
    -------
    depth : (P,) float
        The separating axis theorem's least overlap of the two convex outlines
        over all their edge normals, metres: positive where they overlap,
        otherwise minus the gap along the best separating axis.
    axis : (P, 2) float
        Unit vector along which ``b`` must move away from ``a`` (by ``depth``).
    """
    if len(pairs) == 0:
        return np.zeros(0), np.zeros((0, 2))
    th = poses[:, 2]
    verts = poses[:, None, :2] + rotate(CONVEX_OUTLINE[None], th[:, None])  # (R, V, 2)
    normals = rotate(_NORMALS[None], th[:, None])  # (R, V, 2)
    a, b = pairs[:, 0], pairs[:, 1]
    axes = np.concatenate([normals[a], normals[b]], axis=1)  # (P, 2V, 2)
    proj_a = np.einsum("pkd,pvd->pkv", axes, verts[a])  # (P, 2V, V)
    proj_b = np.einsum("pkd,pvd->pkv", axes, verts[b])
    # How far b must move along +axis, or along -axis, to clear a on that axis.
    forward = proj_a.max(2) - proj_b.min(2)
    backward = proj_b.max(2) - proj_a.min(2)
    overlap = np.minimum(forward, backward)
    best = overlap.argmin(axis=1)
    rows = np.arange(len(pairs))
    sign = np.where(forward[rows, best] <= backward[rows, best], 1.0, -1.0)
    return overlap[rows, best], sign[:, None] * axes[rows, best]


def _close_pairs(poses: np.ndarray, margin_m: float) -> np.ndarray:
    """(P, 2) index pairs whose bounding circles come within ``margin_m``, sorted."""
    centres = poses[:, :2] + rotate(BOUND_CENTRE, poses[:, 2])
    pairs = cKDTree(centres).query_pairs(2.0 * BOUND_RADIUS_M + margin_m, output_type="ndarray")
    if len(pairs) == 0:
        return np.zeros((0, 2), np.intp)
    return pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]


def _wall_push(arena: Arena, poses: np.ndarray, margin_m: float, origin_m: float) -> np.ndarray:
    """(R, 2) the move that brings each robot's outline ``margin_m`` inside the wall
    and its origin ``origin_m`` inside (the largest of its points' moves)."""
    verts = poses[:, None, :2] + rotate(CONVEX_OUTLINE[None], poses[:, 2, None])
    r, v = verts.shape[:2]
    flat = verts.reshape(-1, 2)
    move = (arena.push_inside(flat, margin_m) - flat).reshape(r, v, 2)
    origin = arena.push_inside(poses[:, :2], origin_m) - poses[:, :2]
    move = np.concatenate([move, origin[:, None]], axis=1)
    worst = np.hypot(move[..., 0], move[..., 1]).argmax(axis=1)
    return move[np.arange(r), worst]


def separate_robots(
    poses: np.ndarray,
    arena: Arena,
    *,
    margin_m: float,
    origin_clearance_m: float,
    max_iterations: int = MAX_ITERATIONS,
) -> np.ndarray | None:
    """Push robots apart until no two outlines overlap and all are inside the wall.

    Each round, every overlapping pair (nearer than ``margin_m``) moves apart
    by half the missing distance each, plus a tenth of a millimetre, along the
    pair's separating axis (all pairs at once, their moves summed), then every
    robot that pokes out is moved back inside.  Headings never change.

    Parameters
    ----------
    poses : (R, 3) float
        Camera poses, arena frame.
    arena : Arena
    margin_m : float
        The gap to leave between outlines, and between an outline and the wall.
    origin_clearance_m : float
        How far inside the wall each robot's origin must be.
    max_iterations : int

    Returns
    -------
    (R, 3) float or None
        The separated poses, or None if ``max_iterations`` rounds did not do it.
    """
    poses = np.array(poses, dtype=np.float64).reshape(-1, 3)
    for _ in range(max_iterations):
        wall = _wall_push(arena, poses, margin_m, origin_clearance_m)
        pairs = _close_pairs(poses, margin_m)
        depth, axis = outline_penetrations(poses, pairs)
        hit = depth > -margin_m
        if not hit.any() and not wall.any():
            return poses
        pairs, step = pairs[hit], (0.5 * (depth[hit] + margin_m) + 1e-4)[:, None] * axis[hit]
        move = np.zeros((len(poses), 2))
        np.add.at(move, pairs[:, 0], -step)
        np.add.at(move, pairs[:, 1], step)
        poses[:, :2] += move
        poses[:, :2] += _wall_push(arena, poses, margin_m, origin_clearance_m)
    return None
