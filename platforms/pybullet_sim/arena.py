"""The arena's shape in the plane: a rounded square, and its walls' collision boxes.

The arena is a square of inner width :data:`~visionmap.geometry.ARENA_WIDTH_M`
with corners rounded to :data:`~visionmap.geometry.ARENA_CORNER_RADIUS_M`, both
times the arena scale, centred at the origin of the arena frame (REFERENCE
section 1).  This module answers the plane-geometry questions about it: how
far a point is from the wall, whether it is outside, where the nearest point
inside is, how large the arena is, and where the walls' collision boxes go.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from visionmap.geometry import ARENA_CORNER_RADIUS_M, ARENA_WIDTH_M

__all__ = [
    "CORNER_BOXES",
    "CORNER_SEGMENTS",
    "WALL_HEIGHT_M",
    "WALL_THICKNESS_M",
    "Arena",
    "rounded_square_sdf",
    "wall_boxes",
]

CORNER_SEGMENTS = 20
"""Straight segments per rounded corner of the visible walls, as in the original."""
CORNER_BOXES = 10
"""Collision boxes per rounded corner.  Their inner faces, chords of the corner
arc, lie within 0.12 mm of it at scale 1; the original's 20 segments would cost
10-20 % more physics time, paid whenever a robot is in a corner."""
WALL_THICKNESS_M = 0.2
"""Thickness of the wall collision boxes (thick, so nothing is squeezed through)."""
WALL_HEIGHT_M = 0.15
"""Default height of the visible walls (``PhysicsWorld(wall_height_m=...)``)."""


@dataclass(frozen=True)
class Arena:
    """A rounded-square arena centred at the origin, axis aligned.

    Attributes
    ----------
    half_width_m : float
        Half the inner side of the square.
    corner_radius_m : float
        Radius of the rounded corners, in ``[0, half_width_m]``.

    Examples
    --------
    >>> arena = Arena.scaled(1.0)
    >>> arena.half_width_m, arena.corner_radius_m
    (0.935, 0.155)
    >>> arena.outside(np.array([[0.0, 0.0], [0.93, 0.93]])).tolist()
    [False, True]
    """

    half_width_m: float
    corner_radius_m: float

    @classmethod
    def scaled(cls, scale: float) -> Arena:
        """The paper's arena with its width and corner radius times ``scale``."""
        return cls(0.5 * ARENA_WIDTH_M * scale, ARENA_CORNER_RADIUS_M * scale)

    @property
    def core_m(self) -> float:
        """Half the side of the square of the corner arcs' centres."""
        return self.half_width_m - self.corner_radius_m

    def sdf(self, points_m: np.ndarray) -> np.ndarray:
        """Signed distance of points ``(N, 2)`` from the wall: negative inside, metres."""
        return rounded_square_sdf(
            points_m, half_width_m=self.half_width_m, corner_radius_m=self.corner_radius_m
        )

    def outside(self, xy: np.ndarray) -> np.ndarray:
        """True for points ``(N, 2)`` beyond the wall (``sdf > 0``), in fewer operations."""
        beyond = np.maximum(np.abs(xy) - self.core_m, 0.0)
        return (beyond * beyond).sum(axis=1) > self.corner_radius_m * self.corner_radius_m

    def push_inside(self, points_m: np.ndarray, clearance_m: float) -> np.ndarray:
        """Move points ``(N, 2)`` to the nearest point at least ``clearance_m`` inside.

        Points already that far inside stay where they are.
        """
        pts = np.array(points_m, dtype=np.float64).reshape(-1, 2)
        inner_half = self.half_width_m - clearance_m
        inner_radius = max(self.corner_radius_m - clearance_m, 0.0)
        core = inner_half - inner_radius
        clamped = np.clip(pts, -inner_half, inner_half)
        q = np.abs(clamped) - core
        in_corner = (q[:, 0] > 0.0) & (q[:, 1] > 0.0)
        if np.any(in_corner):
            qc = q[in_corner]
            dist = np.hypot(qc[:, 0], qc[:, 1])
            scale = np.minimum(1.0, inner_radius / np.maximum(dist, 1e-12))
            clamped[in_corner] = np.sign(clamped[in_corner]) * (core + qc * scale[:, None])
        return clamped

    def shrunk_area_m2(self, inset_m: float) -> float:
        """Area of the arena shrunk by ``inset_m`` all round (empty once it vanishes)."""
        half = max(self.half_width_m - inset_m, 0.0)
        radius = max(self.corner_radius_m - inset_m, 0.0)
        side = 2.0 * half
        return side * side - (4.0 - math.pi) * radius**2


def rounded_square_sdf(
    points_m: np.ndarray, *, half_width_m: float, corner_radius_m: float
) -> np.ndarray:
    """Signed distance from points to the boundary of a rounded square.

    Parameters
    ----------
    points_m : (N, 2) float
        Points in the square's frame (centred at the origin, axis aligned).
    half_width_m : float
        Half the side of the square.
    corner_radius_m : float
        Radius of the rounded corners, in ``[0, half_width_m]``.

    Returns
    -------
    (N,) float64
        Negative inside, positive outside, metres.

    Examples
    --------
    >>> rounded_square_sdf(np.array([[0.0, 0.0], [1.5, 0.0]]), half_width_m=1.0,
    ...                    corner_radius_m=0.2).round(3)
    array([-1. ,  0.5])
    """
    pts = np.asarray(points_m, dtype=np.float64).reshape(-1, 2)
    q = np.abs(pts) - (half_width_m - corner_radius_m)
    outside = np.hypot(np.maximum(q[:, 0], 0.0), np.maximum(q[:, 1], 0.0))
    inside = np.minimum(np.maximum(q[:, 0], q[:, 1]), 0.0)
    return outside + inside - corner_radius_m


def wall_boxes(arena: Arena) -> list[tuple[tuple[float, float], np.ndarray, float]]:
    """The walls' collision boxes in the plane: ``(half_extents_xy, centre_xy, yaw)``.

    Four straight walls run the full outer length (their faces are supporting
    lines of the convex arena, so the extra length never enters it) and each
    rounded corner is :data:`CORNER_BOXES` boxes whose inner faces are the
    chords of the corner arc, lengthened to overlap behind the joints.  Every
    box is :data:`WALL_THICKNESS_M` thick.
    """
    half_m, corner_m = arena.half_width_m, arena.corner_radius_m
    t = WALL_THICKNESS_M
    core = half_m - corner_m
    boxes = []
    for angle in (0.0, math.pi / 2.0, math.pi, 3.0 * math.pi / 2.0):
        d = np.array([math.cos(angle), math.sin(angle)])
        boxes.append(((t / 2.0, half_m + t), d * (half_m + t / 2.0), angle))
    if corner_m > 0.0:
        step = (math.pi / 2.0) / CORNER_BOXES
        extra = t * math.tan(step / 2.0) + 1e-4
        chord = 2.0 * corner_m * math.sin(step / 2.0)
        for corner in range(4):
            centre = np.array(
                [core if corner in (0, 3) else -core, core if corner in (0, 1) else -core]
            )
            for k in range(CORNER_BOXES):
                mid_angle = corner * math.pi / 2.0 + (k + 0.5) * step
                normal = np.array([math.cos(mid_angle), math.sin(mid_angle)])
                face = centre + normal * corner_m * math.cos(step / 2.0)
                boxes.append(((t / 2.0, chord / 2.0 + extra), face + normal * (t / 2.0), mid_angle))
    return boxes
