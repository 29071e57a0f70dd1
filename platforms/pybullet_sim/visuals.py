"""What the world looks like: colours, the visible parts' sizes, and their meshes.

Only visual shapes are meant to be seen: walls (one black mesh), floor (a
white box), pucks (white body and coloured dot) and robots (black treads,
blue top, grey gripper).  The physics' collision shapes are tall proxies
(:mod:`platforms.pybullet_sim.bodies`) that never show.  The functions here
build the meshes as vertex lists or Wavefront OBJ files; the bodies that
carry them are made in :mod:`platforms.pybullet_sim.bodies`.
"""

from __future__ import annotations

import math

import numpy as np

from platforms.pybullet_sim.arena import CORNER_SEGMENTS, WALL_THICKNESS_M, Arena
from platforms.pybullet_sim.robot import (
    ARC_ANGLES,
    GRIPPER_CENTRE,
    GRIPPER_INNER_RADIUS_M,
    GRIPPER_OUTER_RADIUS_M,
    GRIPPER_SEGMENTS,
    SHOULDERS,
)
from visionmap.labels import DEFAULT_PUCK_COLOURS

__all__ = [
    "FLOOR_RGB",
    "GRIPPER_HEIGHT_M",
    "GRIPPER_RGB",
    "PUCK_BODY_RGB",
    "PUCK_COLOURS_RGB",
    "PUCK_COLOUR_NAMES",
    "ROBOT_BODY_HEIGHT_M",
    "ROBOT_TOP_RGB",
    "TREAD_RGB",
    "WALL_RGB",
    "disc_mesh",
    "gripper_faces",
    "prism_faces",
    "wall_mesh",
    "write_obj",
]

PUCK_COLOUR_NAMES: tuple[str, ...] = tuple(DEFAULT_PUCK_COLOURS)
"""Names of puck colours 0-7 (``visionmap.labels.DEFAULT_PUCK_COLOURS``)."""
PUCK_COLOURS_RGB: tuple[tuple[float, float, float], ...] = (
    (0.9216, 0.0902, 0.0902),  # red
    (0.0902, 0.9216, 0.0902),  # green
    (0.9216, 0.8667, 0.0902),  # yellow
    (0.9216, 0.0902, 0.6431),  # magenta
    (0.0902, 0.9216, 0.9216),  # cyan
    (0.9216, 0.4510, 0.0902),  # orange
    (0.6980, 0.0902, 0.9216),  # purple
    (0.5333, 0.9216, 0.0902),  # lime
)
"""RGB in [0, 1] of the coloured disc of puck colours 0-7, in the order of
:data:`PUCK_COLOUR_NAMES`: the display colours of ``calib_data/palettes/sim.yaml``
(full-saturation hues that the sim palette segments)."""
PUCK_BODY_RGB = (1.0, 1.0, 1.0)
"""RGB of the puck body (white)."""
ROBOT_TOP_RGB = (0.0, 0.0, 1.0)
"""RGB of the robot's top (blue: the robot colour)."""
TREAD_RGB = (0.0, 0.0, 0.0)
"""RGB of the treads (black)."""
GRIPPER_RGB = (0.45, 0.45, 0.45)
"""RGB of the gripper and shoulders: an unsaturated mid grey that no palette
class claims, like the original's hidden gripper fixtures."""
WALL_RGB = (0.0, 0.0, 0.0)
"""RGB of the walls (black)."""
FLOOR_RGB = (1.0, 1.0, 1.0)
"""RGB of the floor (white)."""

ROBOT_BODY_HEIGHT_M = 0.05
"""Height of the top of the robot's visual body.  Nothing of the robot is
higher, so a camera 6.6 cm above the robot-frame origin looks over it."""
ROBOT_TREAD_WIDTH_M = 0.017
"""Width of each visual tread, at the sides of the hull."""
ROBOT_TREAD_HEIGHT_M = 0.03
"""Height of the visual treads."""
ROBOT_TOP_BOTTOM_M = 0.02
"""Height of the underside of the blue top; below it the treads show at the sides."""
GRIPPER_HEIGHT_M = 0.02
"""Height of the visual gripper (arc and shoulders)."""


def prism_faces(ring: np.ndarray, z0: float, z1: float) -> list:
    """Faces ``(vertex loop, outward normal)`` of a prism over a convex CCW polygon."""
    faces = []
    n = len(ring)
    faces.append(([(float(x), float(y), z1) for x, y in ring], (0.0, 0.0, 1.0)))
    faces.append(([(float(x), float(y), z0) for x, y in ring[::-1]], (0.0, 0.0, -1.0)))
    for i in range(n):
        (ax, ay), (bx, by) = ring[i], ring[(i + 1) % n]
        length = math.hypot(bx - ax, by - ay)
        normal = ((by - ay) / length, -(bx - ax) / length, 0.0)
        faces.append(([(ax, ay, z0), (bx, by, z0), (bx, by, z1), (ax, ay, z1)], normal))
    return faces


def disc_mesh(radius_m: float, z0: float, z1: float, sides: int = 16) -> tuple[list, list, list]:
    """Vertices, indices and normals of a low-poly upright prism (top and sides only).

    A 16-sided prism: pybullet's cylinder meshes cost TinyRenderer about three
    times as much per render.
    """
    a = np.linspace(0.0, 2.0 * math.pi, sides, endpoint=False)
    ring = np.c_[radius_m * np.cos(a), radius_m * np.sin(a)]
    verts: list = []
    norms: list = []
    idx: list = []
    verts.append((0.0, 0.0, z1))  # top fan
    norms.append((0.0, 0.0, 1.0))
    for x, y in ring.tolist():
        verts.append((x, y, z1))
        norms.append((0.0, 0.0, 1.0))
    for i in range(sides):
        idx += [0, 1 + i, 1 + (i + 1) % sides]
    for i in range(sides):  # sides, with their own vertices for flat shading
        (ax, ay), (bx, by) = ring[i].tolist(), ring[(i + 1) % sides].tolist()
        nx, ny = math.cos(a[i] + math.pi / sides), math.sin(a[i] + math.pi / sides)
        base = len(verts)
        for v in ((ax, ay, z0), (bx, by, z0), (bx, by, z1), (ax, ay, z1)):
            verts.append(v)
            norms.append((nx, ny, 0.0))
        idx += [base, base + 1, base + 2, base, base + 2, base + 3]
    return verts, idx, norms


def write_obj(path: str, faces: list) -> None:
    """Write faces (vertex loops with a normal each) as a Wavefront OBJ with flat normals."""
    lines = []
    count = 0
    for k, (loop, normal) in enumerate(faces, start=1):
        lines.append(f"vn {normal[0]:.6f} {normal[1]:.6f} {normal[2]:.6f}")
        lines.extend(f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in loop)
        idx = [count + i + 1 for i in range(len(loop))]
        count += len(loop)
        lines.extend(
            f"f {idx[0]}//{k} {idx[i]}//{k} {idx[i + 1]}//{k}" for i in range(1, len(idx) - 1)
        )
    with open(path, "w", encoding="ascii") as fh:
        fh.write("\n".join(lines) + "\n")


def gripper_faces(z_floor: float) -> list:
    """Faces of the visual gripper arc and shoulders, robot frame, floor at ``z_floor``."""
    z1 = z_floor + GRIPPER_HEIGHT_M
    directions = np.column_stack([np.cos(ARC_ANGLES), np.sin(ARC_ANGLES)])
    inner = GRIPPER_CENTRE + GRIPPER_INNER_RADIUS_M * directions
    outer = GRIPPER_CENTRE + GRIPPER_OUTER_RADIUS_M * directions
    faces: list = []
    for k in range(GRIPPER_SEGMENTS):
        quad = np.array([inner[k], outer[k], outer[k + 1], inner[k + 1]])
        faces.extend(prism_faces(quad, z_floor, z1))
    for shoulder in SHOULDERS:
        faces.extend(prism_faces(shoulder, z_floor, z1))
    return faces


def wall_mesh(arena: Arena, height_m: float):
    """Vertices, triangle indices and normals of the visible walls (arena frame).

    The inner face follows the rounded square with :data:`CORNER_SEGMENTS`
    segments per corner; the top reaches out to the collision boxes' outer
    edge.  Faces point into the arena and up.
    """
    half_m, corner_m = arena.half_width_m, arena.corner_radius_m
    core = half_m - corner_m
    inner, outer, inward = [], [], []
    for corner in range(4):
        centre = np.array(
            [core if corner in (0, 3) else -core, core if corner in (0, 1) else -core]
        )
        for k in range(CORNER_SEGMENTS + 1):
            ang = corner * math.pi / 2.0 + k * (math.pi / 2.0) / CORNER_SEGMENTS
            d = np.array([math.cos(ang), math.sin(ang)])
            inner.append(centre + corner_m * d)
            outer.append(centre + (corner_m + WALL_THICKNESS_M) * d)
            inward.append(-d)
    vertices: list[list[float]] = []
    normals: list[list[float]] = []
    indices: list[int] = []

    def quad(corners, normal) -> None:
        base = len(vertices)
        for v in corners:
            vertices.append([float(c) for c in v])
            normals.append([float(c) for c in normal])
        indices.extend([base, base + 1, base + 2, base, base + 2, base + 3])

    n = len(inner)
    for i in range(n):
        j = (i + 1) % n
        a, b, oa, ob = inner[i], inner[j], outer[i], outer[j]
        summed = inward[i] + inward[j]
        normal = summed / math.hypot(*summed)
        quad(
            [(b[0], b[1], 0.0), (a[0], a[1], 0.0), (a[0], a[1], height_m), (b[0], b[1], height_m)],
            (normal[0], normal[1], 0.0),
        )
        quad(
            [
                (a[0], a[1], height_m),
                (oa[0], oa[1], height_m),
                (ob[0], ob[1], height_m),
                (b[0], b[1], height_m),
            ],
            (0.0, 0.0, 1.0),
        )
    return vertices, indices, normals
