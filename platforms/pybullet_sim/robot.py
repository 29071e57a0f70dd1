"""The SRV-1 robot's shape in the plane (REFERENCE section 2).

Robot frame: x forward, y left, metres, origin on the floor below the camera.
The robot is a hull pentagon, two shoulder triangles and a C-shaped gripper
arc open at the front, whose pocket holds one puck.  This module holds that
outline, what is derived from it (a bounding circle, the footprint's area,
the signed distance of points from a robot, the collision boxes of shoulders
and arc) and the conversions between a robot's camera pose and its centre of
mass, about which it turns.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "GRIPPER_CENTRE_XY_M",
    "GRIPPER_INNER_RADIUS_M",
    "GRIPPER_OPENING_HALF_ANGLE_RAD",
    "GRIPPER_OUTER_RADIUS_M",
    "GRIPPER_SEGMENTS",
    "GRIPPER_THICKNESS_M",
    "ROBOT_COM_XY_M",
    "ROBOT_HULL_XY_M",
    "ROBOT_SHOULDERS_XY_M",
    "camera_pose_rows",
    "camera_poses",
    "camera_to_com",
    "convex_polygon_sdf",
    "offset_convex_polygon",
    "robot_clearance",
    "robot_collision_boxes",
    "rotate",
]

ROBOT_HULL_XY_M: tuple[tuple[float, float], ...] = (
    (-0.1258, 0.0),
    (-0.1158, -0.057),
    (0.0252, -0.057),
    (0.0252, 0.057),
    (-0.1158, 0.057),
)
"""Hull pentagon, counter-clockwise, robot frame."""
ROBOT_SHOULDERS_XY_M: tuple[tuple[tuple[float, float], ...], ...] = (
    ((0.0252, 0.045), (0.0252, 0.057), (0.0762, 0.0329)),
    ((0.0252, -0.057), (0.0252, -0.045), (0.0762, -0.0329)),
)
"""Left and right shoulder triangles, counter-clockwise, robot frame."""
GRIPPER_CENTRE_XY_M = (0.0612, 0.0)
"""Centre of the gripper's pocket, robot frame (6.12 cm ahead of the camera)."""
GRIPPER_INNER_RADIUS_M = 0.036
"""Inner radius of the C-shaped gripper arc (a 7.2 cm pocket for a 6.3 cm puck)."""
GRIPPER_THICKNESS_M = 0.006
"""Thickness of the gripper arc (collision and visual)."""
GRIPPER_OUTER_RADIUS_M = GRIPPER_INNER_RADIUS_M + GRIPPER_THICKNESS_M
"""Outer radius of the gripper arc."""
GRIPPER_OPENING_HALF_ANGLE_RAD = math.radians(65.0)
"""The arc runs from +65 to +295 degrees about the pocket centre: open at the front."""
GRIPPER_SEGMENTS = 10
"""Straight segments of the gripper arc, as in the original."""
ROBOT_COM_XY_M = (-0.0244, 0.0)
"""Centre of mass in the robot frame; the robot turns about this point."""

# The same outline as arrays, for placement, clearance tests and meshes.
HULL = np.array(ROBOT_HULL_XY_M)
"""(5, 2) hull pentagon."""
SHOULDERS = tuple(np.array(s) for s in ROBOT_SHOULDERS_XY_M)
"""Two (3, 2) shoulder triangles."""
GRIPPER_CENTRE = np.array(GRIPPER_CENTRE_XY_M)
"""(2,) centre of the gripper's pocket."""
COM = np.array(ROBOT_COM_XY_M)
"""(2,) centre of mass."""
ARC_ANGLES = np.linspace(
    GRIPPER_OPENING_HALF_ANGLE_RAD,
    2.0 * math.pi - GRIPPER_OPENING_HALF_ANGLE_RAD,
    GRIPPER_SEGMENTS + 1,
)
"""Angles about the pocket centre of the gripper arc's segment ends."""
ARC_STEP_RAD = float(ARC_ANGLES[1] - ARC_ANGLES[0])
"""Angle spanned by one gripper segment."""


def rotate(xy: np.ndarray, theta) -> np.ndarray:
    """Rotate points ``(..., 2)`` by angles ``theta`` broadcastable to ``(...)``."""
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([c * xy[..., 0] - s * xy[..., 1], s * xy[..., 0] + c * xy[..., 1]], axis=-1)


def convex_polygon_sdf(points: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """Signed distance from points ``(..., 2)`` to a convex CCW polygon ``(V, 2)``."""
    a = vertices
    edge = np.roll(vertices, -1, axis=0) - a  # (V, 2)
    rel = points[..., None, :] - a  # (..., V, 2)
    length2 = (edge * edge).sum(axis=1)
    t = np.clip((rel * edge).sum(axis=-1) / length2, 0.0, 1.0)
    closest = rel - t[..., None] * edge
    dist = np.sqrt((closest * closest).sum(axis=-1).min(axis=-1))
    cross = edge[:, 0] * rel[..., 1] - edge[:, 1] * rel[..., 0]
    inside = np.all(cross >= 0.0, axis=-1)
    return np.where(inside, -dist, dist)


def polygon_area(vertices: np.ndarray) -> float:
    """Area of a CCW polygon ``(V, 2)``."""
    x, y = vertices[:, 0], vertices[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def polygon_perimeter(vertices: np.ndarray) -> float:
    """Perimeter of a polygon ``(V, 2)``."""
    return float(np.sum(np.hypot(*(np.roll(vertices, -1, axis=0) - vertices).T)))


def offset_convex_polygon(vertices: np.ndarray, inset: float) -> np.ndarray:
    """Shrink a convex CCW polygon ``(V, 2)`` by moving every edge ``inset`` inwards."""
    a = vertices
    b = np.roll(vertices, -1, axis=0)
    edge = b - a
    normal = np.column_stack([-edge[:, 1], edge[:, 0]]) / np.hypot(edge[:, 0], edge[:, 1])[:, None]
    a = a + inset * normal  # points on the moved edge lines (normals point inwards for CCW)
    out = []
    for k in range(len(vertices)):
        j = k - 1  # the edge before vertex k
        # Intersect line j (a[j] + s edge[j]) with line k (a[k] + t edge[k]).
        m = np.column_stack([edge[j], -edge[k]])
        s_t = np.linalg.solve(m, a[k] - a[j])
        out.append(a[j] + s_t[0] * edge[j])
    return np.array(out)


_ARC_OUTER = GRIPPER_CENTRE + (
    GRIPPER_OUTER_RADIUS_M / math.cos(ARC_STEP_RAD / 2.0)
) * np.column_stack([np.cos(ARC_ANGLES), np.sin(ARC_ANGLES)])
OUTLINE_VERTICES = np.vstack([HULL, *SHOULDERS, _ARC_OUTER])
"""Points whose convex pieces make up the robot's outline (the arc's outer points
are pushed out so that their chords enclose the arc's outer circle)."""
_X_MIN = float(OUTLINE_VERTICES[:, 0].min())
_X_MAX = GRIPPER_CENTRE_XY_M[0] + GRIPPER_OUTER_RADIUS_M
BOUND_CENTRE = np.array([0.5 * (_X_MIN + _X_MAX), 0.0])
"""(2,) centre of :data:`BOUND_RADIUS_M`'s circle, robot frame."""
BOUND_RADIUS_M = float(
    max(
        np.hypot(*(OUTLINE_VERTICES - BOUND_CENTRE).T).max(),
        np.hypot(*(GRIPPER_CENTRE - BOUND_CENTRE)) + GRIPPER_OUTER_RADIUS_M,
    )
)
"""Radius of a circle about :data:`BOUND_CENTRE` (robot frame) that holds the whole robot."""
FOOTPRINT_AREA_M2 = (
    polygon_area(HULL)
    + sum(polygon_area(s) for s in SHOULDERS)
    + math.pi * GRIPPER_OUTER_RADIUS_M**2
)
"""Area of the robot's outline with the gripper as a full disc (an upper bound)."""
FOOTPRINT_PERIMETER_M = polygon_perimeter(HULL) + 2.0 * math.pi * GRIPPER_OUTER_RADIUS_M
"""Perimeter of hull and gripper disc (an upper bound on the outline's)."""
CAMERA_FROM_COM_XY = (float(-COM[0]), float(-COM[1]))
"""The camera (robot-frame origin) relative to the centre of mass, in the robot's frame."""
GRIPPER_REACH_M = float((GRIPPER_CENTRE - COM)[0])
"""How far ahead of the centre of mass the gripper centre lies (on the robot's x axis)."""


def robot_clearance(points_m: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """Smallest signed distance from world points ``(M, 2)`` to robots at ``poses (R, 3)``.

    The gripper counts as a full disc, so a point in a pocket is inside the robot.
    """
    if poses.shape[0] == 0:
        return np.full(points_m.shape[0], np.inf)
    rel = points_m[:, None, :] - poses[None, :, :2]
    local = rotate(rel, -poses[None, :, 2])  # (M, R, 2) in each robot's frame
    d = convex_polygon_sdf(local, HULL)
    for shoulder in SHOULDERS:
        d = np.minimum(d, convex_polygon_sdf(local, shoulder))
    grip = local - GRIPPER_CENTRE
    d = np.minimum(d, np.hypot(grip[..., 0], grip[..., 1]) - GRIPPER_OUTER_RADIUS_M)
    return d.min(axis=1)


def camera_to_com(pose: np.ndarray) -> np.ndarray:
    """World (x, y) of the centre of mass of a robot whose camera pose is ``pose``."""
    return pose[:2] + rotate(COM, pose[2])


def camera_poses(com_state: np.ndarray) -> np.ndarray:
    """:func:`camera_pose_rows` as an ``(R, 3)`` float64 array."""
    return np.array(camera_pose_rows(com_state.tolist()), dtype=np.float64).reshape(-1, 3)


def camera_pose_rows(com_state: list[list[float]]) -> list[tuple[float, float, float]]:
    """Camera poses ``(x, y, theta)`` of robots from their state rows.

    Parameters
    ----------
    com_state : list of rows ``(x, y, z, qx, qy, qz, qw)``
        Each robot's centre of mass and orientation, as pybullet reports them.

    Returns
    -------
    list of (float, float, float)
        The robot-frame origin of each robot and its heading in ``(-pi, pi]``.
        Plain Python for a few robots, with numpy's arctan2 for the heading
        (math.atan2's results differ from it in the last bit) and math's cos
        and sin (the same as numpy's), so the poses equal, bit for bit, those
        of the vectorised yaw ``arctan2(2 (w z + x y), 1 - 2 (y^2 + z^2))``
        and :func:`rotate`.
    """
    theta = np.arctan2(
        [2.0 * (w * z + x * y) for *_, x, y, z, w in com_state],
        [1.0 - 2.0 * (y * y + z * z) for *_, x, y, z, w in com_state],
    ).tolist()
    cx, cy = CAMERA_FROM_COM_XY
    poses = []
    for (px, py, *_), th in zip(com_state, theta, strict=True):
        c, s = math.cos(th), math.sin(th)
        poses.append((px + (c * cx - s * cy), py + (s * cx + c * cy), th))
    return poses


def _edge_box(a, b, depth: float, towards, extend_a: float = 0.0, extend_b: float = 0.0):
    """2-D box with one face on segment a-b and ``depth`` deep towards point ``towards``.

    Returns ``(half_extents_xy, centre_xy, yaw)``.
    """
    a, b = np.asarray(a, float), np.asarray(b, float)
    u = (b - a) / np.hypot(*(b - a))
    n = np.array([-u[1], u[0]])
    if np.dot(n, np.asarray(towards, float) - a) < 0.0:
        n = -n
    a2, b2 = a - u * extend_a, b + u * extend_b
    centre = 0.5 * (a2 + b2) + n * depth / 2.0
    return (float(np.hypot(*(b2 - a2))) / 2.0, depth / 2.0), centre, math.atan2(u[1], u[0])


def robot_collision_boxes() -> list[tuple[tuple[float, float], np.ndarray, float]]:
    """The shoulder and gripper boxes in the plane: ``(half_extents_xy, centre_xy, yaw)``.

    Robot frame.  Each shoulder is a box along its outer edge, short enough to
    stay out of the pocket; the gripper arc is 10 boxes whose inner faces are
    the chords of the 3.6 cm circle, overlapping behind the joints.  (The
    hull is a convex mesh, built in :mod:`platforms.pybullet_sim.bodies`.)
    """
    boxes = []
    for shoulder in SHOULDERS:
        corner = shoulder[0] if abs(shoulder[0][1]) > abs(shoulder[1][1]) else shoulder[1]
        tip = shoulder[2]
        u = (tip - corner) / np.hypot(*(tip - corner))
        boxes.append(_edge_box(corner, corner + 0.030 * u, 0.0105, (0.0, 0.0)))
    overlap = GRIPPER_THICKNESS_M * math.tan(ARC_STEP_RAD / 2.0) + 1e-4
    inner = GRIPPER_CENTRE + GRIPPER_INNER_RADIUS_M * np.column_stack(
        [np.cos(ARC_ANGLES), np.sin(ARC_ANGLES)]
    )
    for k in range(GRIPPER_SEGMENTS):
        mid = 0.5 * (inner[k] + inner[k + 1])
        boxes.append(
            _edge_box(
                inner[k],
                inner[k + 1],
                GRIPPER_THICKNESS_M,
                2.0 * mid - GRIPPER_CENTRE,  # a point beyond the chord
                extend_a=overlap if k > 0 else 0.0,
                extend_b=overlap if k < GRIPPER_SEGMENTS - 1 else 0.0,
            )
        )
    return boxes
