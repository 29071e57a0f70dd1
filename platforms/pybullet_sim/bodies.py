"""The world's bodies in pybullet: collision proxies, dynamics, and building them.

Every function takes the pybullet ``client`` it works in.  The world is
planar: there is no gravity and the floor has no collision shape, roll and
pitch are locked (zero inverse inertia about x and y) and friction acts only
in the plane.  Collision shapes are *proxies* that differ from the visible
bodies out of the plane but are exactly the original's shapes in it:

- a puck is a vertical capsule of the puck's radius with its foot at the
  floor, 1.06 m tall;
- walls are static boxes 1.4 m high and 20 cm thick, one body each;
- a robot is a compound of two layers: the hull (a convex prism),
  shoulders and 10-segment gripper arc from 6 to 16 cm, which pucks meet,
  and a *bow layer* from 1.20 to 1.30 m, above the pucks, with a copy of the
  hull and a solid disc filling the gripper, which robots and walls meet.

Why the shapes are tall and separate: Bullet scales its speculative-contact
distance with a shape's size, and gives none to the children of a compound
shape.  At this height every puck contact is predicted about 2 cm ahead, more
than any body travels in one physics step, so pucks do not sink into walls or
each other before a contact exists.  The bow layer keeps grippers from
hooking into each other (a 6 mm arc would tunnel through another in one
physics step) and makes two robots carrying pucks head-on meet bow to bow
before the pucks touch.  ``docs/design/physics.md`` has the measurements
behind these choices.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pybullet as p

from platforms.pybullet_sim.arena import WALL_THICKNESS_M, Arena, wall_boxes
from platforms.pybullet_sim.motion import (
    DAMPING_RATE_PER_S,
    PUCK_MASS_KG,
    ROBOT_INERTIA_KG_M2,
    ROBOT_MASS_KG,
)
from platforms.pybullet_sim.robot import (
    GRIPPER_CENTRE_XY_M,
    GRIPPER_OUTER_RADIUS_M,
    HULL,
    ROBOT_COM_XY_M,
    ROBOT_HULL_XY_M,
    camera_to_com,
    offset_convex_polygon,
    robot_collision_boxes,
)
from platforms.pybullet_sim.visuals import (
    FLOOR_RGB,
    GRIPPER_RGB,
    PUCK_BODY_RGB,
    PUCK_COLOURS_RGB,
    ROBOT_BODY_HEIGHT_M,
    ROBOT_TOP_BOTTOM_M,
    ROBOT_TOP_RGB,
    ROBOT_TREAD_HEIGHT_M,
    ROBOT_TREAD_WIDTH_M,
    TREAD_RGB,
    WALL_RGB,
    disc_mesh,
    gripper_faces,
    prism_faces,
    wall_mesh,
    write_obj,
)
from visionmap.geometry import PUCK_DOT_RADIUS_M, PUCK_HEIGHT_M, PUCK_RADIUS_M

__all__ = [
    "CONTACT_BREAKING_THRESHOLD",
    "PUCK_REST_Z_M",
    "ROBOT_REST_Z_M",
    "BodyIds",
    "build_bodies",
    "quat_tilt",
    "quat_yaw",
    "teleport_puck",
    "teleport_robot",
    "yaw_quat",
]

CONTACT_BREAKING_THRESHOLD = 0.04
"""pybullet ``contactBreakingThreshold``: the bounding-box margin (m) and, times a
shape's size (about 0.5 m for the tall proxies), its speculative-contact distance."""
PUCK_PROXY_LENGTH_M = 1.0
"""Length of the cylindrical part of a puck's collision capsule."""
PUCK_REST_Z_M = PUCK_RADIUS_M + PUCK_PROXY_LENGTH_M / 2.0
"""Height of the centre of a puck's capsule (and of its body frame) when it rests on the floor."""
ROBOT_REST_Z_M = 0.01
"""Height of a robot's body frame (and centre of mass) above the floor."""
ROBOT_BOX_BOTTOM_M = 0.06
"""Bottom of the robot's collision layer: above the puck capsule's rounded end, and
further above the floor than the robot's speculative margin reaches."""
ROBOT_BOX_TOP_M = 0.16
"""Top of the robot's collision layer (hull, shoulders and gripper arc)."""
BOW_BOTTOM_M = 1.20
"""Bottom of the robot's *bow layer*, 14 cm above the puck capsules' tops (1.063 m):
far enough that no puck's bounding box reaches the bow's shapes, which would
cost a closest-point test per nearby puck and child shape in every physics
step."""
BOW_TOP_M = 1.30
"""Top of the robot's bow layer."""
WALL_BOX_BOTTOM_M = 0.0
"""Bottom of the wall collision boxes."""
WALL_BOX_TOP_M = 1.4
"""Top of the wall collision boxes (above the robots' bow layer)."""
MESH_MARGIN_M = 0.001
"""Collision margin pybullet puts around convex mesh shapes; hull meshes are shrunk by it."""
MAX_COMPOUND_CHILDREN = 16
"""pybullet keeps at most this many shapes of a createCollisionShapeArray (silently)."""

FRICTION_SQRT = math.sqrt(0.2)
"""Per-body friction; Bullet multiplies the two bodies' values, giving the original's 0.2."""
PLANAR_FRICTION = (1.0, 1.0, 0.001)
"""Anisotropic friction of pucks and robots: almost none along their (vertical) z
axis.  Without it, Bullet's second friction direction is vertical, and a robot
wedged hard between pucks and another robot can be held up by friction and
climb.  (Exactly zero makes Bullet produce NaNs.)"""
SLEEP_THRESHOLD = 0.005
"""Speed (m/s and rad/s) below which a puck counts as resting and may fall asleep."""
MOVING_BODY_DYNAMICS = {
    "lateralFriction": FRICTION_SQRT,
    "anisotropicFriction": PLANAR_FRICTION,
    "spinningFriction": 0.0,
    "rollingFriction": 0.0,
    "restitution": 0.0,
    # pybullet's damping is the fraction of velocity lost per second.
    "linearDamping": 1.0 - math.exp(-DAMPING_RATE_PER_S),
    "angularDamping": 1.0 - math.exp(-DAMPING_RATE_PER_S),
}
"""Contact and damping settings shared by pucks and robots."""


@dataclass(frozen=True)
class BodyIds:
    """pybullet body unique ids of a world, for rendering and hiding shapes.

    The ids are the same after every :meth:`PhysicsWorld.reset`.

    Attributes
    ----------
    robots : tuple of int
        One body per robot, in robot order.  Its visual shapes, in order: left
        tread, right tread (black), top (blue), gripper and shoulders (grey).
    pucks : tuple of int
        One body per puck, in puck order.  Visual shapes: body (white), dot.
    walls : int
        The visible walls: one black mesh, no collision shape.
    wall_boxes : tuple of int
        The walls' static collision boxes, one body each.  They have no visual
        shape of their own; the stand-in that pybullet derives from the
        collision shape is fully transparent, so renderers skip it.
    floor : int
        The floor: a white visual box with its top at ``z = 0``, without a
        collision shape (the world is planar).
    dots : tuple of int
        One visual-only body per puck: its coloured dot (none without
        ``visuals``).  Cameras move them onto
        their pucks with :meth:`PhysicsWorld.sync_visuals` before rendering, so
        that a puck's white body and its dot can be shown or hidden separately.
    robot_parts : tuple of (int, int)
        Per robot, visual-only bodies of its treads (black) and its gripper and
        shoulders (grey), kept on the robot by :meth:`PhysicsWorld.sync_visuals`
        (none without ``visuals``).
        The robot body itself shows only its blue top.
    """

    robots: tuple[int, ...]
    pucks: tuple[int, ...]
    walls: int
    wall_boxes: tuple[int, ...]
    floor: int
    dots: tuple[int, ...] = ()
    robot_parts: tuple[tuple[int, ...], ...] = ()


def yaw_quat(yaw: float) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of a pure yaw."""
    return (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))


def quat_yaw(quat: np.ndarray) -> np.ndarray:
    """Yaw (rad) of quaternions ``(..., 4)`` in pybullet's (x, y, z, w) order."""
    x, y, z, w = quat[..., 0], quat[..., 1], quat[..., 2], quat[..., 3]
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def quat_tilt(quat: np.ndarray) -> np.ndarray:
    """Angle (rad) between the body z axis and the world z axis of quaternions ``(..., 4)``."""
    x, y = quat[..., 0], quat[..., 1]
    return np.arccos(np.clip(1.0 - 2.0 * (x * x + y * y), -1.0, 1.0))


def build_bodies(
    client: int,
    *,
    arena: Arena,
    wall_height_m: float,
    puck_xy: np.ndarray,
    puck_colours: Sequence[int],
    n_colours: int,
    robot_poses: np.ndarray,
    mesh_dir: str,
    visuals: bool,
) -> BodyIds:
    """Create every body of a world, always in the same order (so the same ids).

    Parameters
    ----------
    client : int
        The pybullet client, freshly reset.
    arena : Arena
        The arena's shape.
    wall_height_m : float
        Height of the visible walls.
    puck_xy : (N, 2) float
        Puck centres.
    puck_colours : sequence of int
        Colour index of each puck.
    n_colours : int
        Number of puck colours (one dot shape each).
    robot_poses : (R, 3) float
        Camera poses ``(x, y, theta)`` of the robots.
    mesh_dir : str
        A directory of this world's own, where the robots' OBJ meshes are
        written once and reused by later builds.
    visuals : bool
        Also build the visual-only bodies (puck dots, robot treads and grippers).
    """
    floor = _build_floor(client, arena)
    walls, boxes = _build_walls(client, arena, wall_height_m)
    pucks = _build_pucks(client, puck_xy)
    robots, part_visuals = _build_robots(client, robot_poses, mesh_dir)
    dots = _build_dots(client, puck_xy, puck_colours, n_colours) if visuals else []
    parts = _build_robot_parts(client, robot_poses, part_visuals) if visuals else []
    return BodyIds(
        robots=tuple(robots),
        pucks=tuple(pucks),
        walls=walls,
        wall_boxes=boxes,
        floor=floor,
        dots=tuple(dots),
        robot_parts=tuple(parts),
    )


def teleport_puck(client: int, body: int, xy, yaw: float = 0.0) -> None:
    """Put a puck at rest, upright on the floor, at ``xy`` with heading ``yaw``."""
    p.resetBasePositionAndOrientation(
        body, [float(xy[0]), float(xy[1]), PUCK_REST_Z_M], yaw_quat(yaw), physicsClientId=client
    )
    p.resetBaseVelocity(body, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], physicsClientId=client)


def teleport_robot(client: int, body: int, pose) -> None:
    """Put a robot at rest, upright on the floor, with its camera at ``pose (x, y, theta)``."""
    pose = np.asarray(pose, dtype=np.float64)
    com = camera_to_com(pose)
    p.resetBasePositionAndOrientation(
        body,
        [float(com[0]), float(com[1]), ROBOT_REST_Z_M],
        yaw_quat(float(pose[2])),
        physicsClientId=client,
    )
    p.resetBaseVelocity(body, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], physicsClientId=client)


def _sleep(body: int, client: int) -> None:
    """Send a static body to sleep, as Bullet's own ``addRigidBody`` does and pybullet's not.

    An awake static body has its bounding box renewed and its transform
    reported in every physics step, and pairs with every sleeping puck near
    it.  Asleep, it still stops everything that moves.
    """
    p.changeDynamics(body, -1, activationState=p.ACTIVATION_STATE_SLEEP, physicsClientId=client)


def _build_floor(client: int, arena: Arena) -> int:
    """The floor: only a visual box, since nothing rests on it (the world is planar)."""
    half = arena.half_width_m + WALL_THICKNESS_M
    body = p.createMultiBody(
        baseMass=0.0,
        baseCollisionShapeIndex=-1,
        baseVisualShapeIndex=p.createVisualShape(
            p.GEOM_BOX,
            halfExtents=[half, half, 0.0005],
            visualFramePosition=[0.0, 0.0, -0.0005],
            rgbaColor=[*FLOOR_RGB, 1.0],
            physicsClientId=client,
        ),
        useMaximalCoordinates=True,
        physicsClientId=client,
    )
    _sleep(body, client)
    return body


def _build_walls(client: int, arena: Arena, height_m: float) -> tuple[int, tuple[int, ...]]:
    """Create the visible walls and one static body per wall collision box."""
    vertices, indices, normals = wall_mesh(arena, height_m)
    visual = p.createMultiBody(
        baseMass=0.0,
        baseCollisionShapeIndex=-1,
        baseVisualShapeIndex=p.createVisualShape(
            p.GEOM_MESH,
            vertices=vertices,
            indices=indices,
            normals=normals,
            rgbaColor=[*WALL_RGB, 1.0],
            physicsClientId=client,
        ),
        useMaximalCoordinates=True,
        physicsClientId=client,
    )
    _sleep(visual, client)
    shapes: dict[tuple[float, float], int] = {}
    boxes = []
    half_z = (WALL_BOX_TOP_M - WALL_BOX_BOTTOM_M) / 2.0
    centre_z = (WALL_BOX_TOP_M + WALL_BOX_BOTTOM_M) / 2.0
    for (hx, hy), centre, yaw in wall_boxes(arena):
        key = (round(hx, 12), round(hy, 12))
        if key not in shapes:
            shapes[key] = p.createCollisionShape(
                p.GEOM_BOX, halfExtents=[hx, hy, half_z], physicsClientId=client
            )
        body = p.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=shapes[key],
            baseVisualShapeIndex=-1,
            basePosition=[float(centre[0]), float(centre[1]), centre_z],
            baseOrientation=yaw_quat(yaw),
            useMaximalCoordinates=True,
            physicsClientId=client,
        )
        p.changeDynamics(
            body, -1, lateralFriction=FRICTION_SQRT, restitution=0.0, physicsClientId=client
        )
        _sleep(body, client)
        # pybullet renders a body without a visual shape by its collision shape;
        # a fully transparent colour keeps these tall boxes out of camera images.
        p.changeVisualShape(body, -1, rgbaColor=[0.0, 0.0, 0.0, 0.0], physicsClientId=client)
        boxes.append(body)
    return visual, tuple(boxes)


def _build_pucks(client: int, puck_xy: np.ndarray) -> list[int]:
    """One rigid capsule per puck, showing a white disc (its dot is a body of its own)."""
    if len(puck_xy) == 0:
        return []
    # The body frame is the capsule's centre: an offset collision frame would
    # turn the capsule into a compound shape, which gets no speculative contacts.
    collision = p.createCollisionShape(
        p.GEOM_CAPSULE, radius=PUCK_RADIUS_M, height=PUCK_PROXY_LENGTH_M, physicsClientId=client
    )
    vertices, indices, normals = disc_mesh(
        PUCK_RADIUS_M, -PUCK_REST_Z_M, PUCK_HEIGHT_M - PUCK_REST_Z_M
    )
    white = p.createVisualShape(
        p.GEOM_MESH,
        vertices=vertices,
        indices=indices,
        normals=normals,
        rgbaColor=[*PUCK_BODY_RGB, 1.0],
        physicsClientId=client,
    )
    yaw_inertia = 0.5 * PUCK_MASS_KG * PUCK_RADIUS_M**2
    ids = []
    for x, y in puck_xy:
        body = p.createMultiBody(
            baseMass=PUCK_MASS_KG,
            baseCollisionShapeIndex=collision,
            baseVisualShapeIndex=white,
            basePosition=[float(x), float(y), PUCK_REST_Z_M],
            useMaximalCoordinates=True,
            physicsClientId=client,
        )
        p.changeDynamics(
            body,
            -1,
            # pybullet zeroes the mass unless it comes with the inertia; zero
            # roll and pitch inertia lock those axes (Bullet inverts 0 to 0).
            mass=PUCK_MASS_KG,
            localInertiaDiagonal=[0.0, 0.0, yaw_inertia],
            activationState=p.ACTIVATION_STATE_ENABLE_SLEEPING,
            sleepThreshold=SLEEP_THRESHOLD,
            **MOVING_BODY_DYNAMICS,
            physicsClientId=client,
        )
        ids.append(body)
    return ids


def _build_dots(
    client: int, puck_xy: np.ndarray, puck_colours: Sequence[int], n_colours: int
) -> list[int]:
    """One static, visual-only body per puck: its coloured dot, just above its top."""
    if len(puck_xy) == 0:
        return []
    vertices, indices, normals = disc_mesh(PUCK_DOT_RADIUS_M, 0.0, 0.0005)
    shapes = [
        p.createVisualShape(
            p.GEOM_MESH,
            vertices=vertices,
            indices=indices,
            normals=normals,
            rgbaColor=[*PUCK_COLOURS_RGB[colour], 1.0],
            physicsClientId=client,
        )
        for colour in range(n_colours)
    ]
    return [
        p.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=-1,
            baseVisualShapeIndex=shapes[int(colour)],
            basePosition=[float(x), float(y), PUCK_HEIGHT_M],
            useMaximalCoordinates=True,
            physicsClientId=client,
        )
        for (x, y), colour in zip(puck_xy, puck_colours, strict=True)
    ]


def _robot_visuals(client: int, mesh_dir: str) -> tuple[int, int, int]:
    """Create the visual shapes shared by all robots: ``(top, treads, gripper)``.

    Each is one colour, so that a renderer can hide and show it with one
    ``changeVisualShape`` call (pybullet recolours every shape of a link at once).
    The top is the robot body's own visual; the treads and the gripper are
    visual-only bodies that :meth:`PhysicsWorld.sync_visuals` keeps on the robot.
    """
    z_floor = -ROBOT_REST_Z_M  # the floor, in the robot body's frame
    top_obj = os.path.join(mesh_dir, "robot_top.obj")
    gripper_obj = os.path.join(mesh_dir, "robot_gripper.obj")
    if not os.path.exists(gripper_obj):
        write_obj(
            top_obj,
            prism_faces(HULL, z_floor + ROBOT_TOP_BOTTOM_M, z_floor + ROBOT_BODY_HEIGHT_M),
        )
        write_obj(gripper_obj, gripper_faces(z_floor))
    (_, _), (back_x, back_y), (front_x, _) = ROBOT_HULL_XY_M[:3]
    tread = [(front_x - back_x) / 2.0, ROBOT_TREAD_WIDTH_M / 2.0, ROBOT_TREAD_HEIGHT_M / 2.0]
    tread_x = (front_x + back_x) / 2.0
    tread_y = -back_y - ROBOT_TREAD_WIDTH_M / 2.0
    tread_z = z_floor + ROBOT_TREAD_HEIGHT_M / 2.0
    top = p.createVisualShape(
        p.GEOM_MESH, fileName=top_obj, rgbaColor=[*ROBOT_TOP_RGB, 1.0], physicsClientId=client
    )
    treads = p.createVisualShapeArray(
        shapeTypes=[p.GEOM_BOX, p.GEOM_BOX],
        halfExtents=[tread, tread],
        rgbaColors=[[*TREAD_RGB, 1.0], [*TREAD_RGB, 1.0]],
        visualFramePositions=[[tread_x, tread_y, tread_z], [tread_x, -tread_y, tread_z]],
        physicsClientId=client,
    )
    gripper = p.createVisualShape(
        p.GEOM_MESH, fileName=gripper_obj, rgbaColor=[*GRIPPER_RGB, 1.0], physicsClientId=client
    )
    return top, treads, gripper


def _robot_collision_shape(client: int, mesh_dir: str) -> int:
    """The robots' compound collision shape (see :func:`_build_robots`): the two
    hull prisms (their meshes written to ``mesh_dir`` once), the arc boxes and the
    bow layer's gripper disc."""
    boxes = robot_collision_boxes()
    hull = offset_convex_polygon(HULL, MESH_MARGIN_M)
    low_obj = os.path.join(mesh_dir, "robot_hull_low.obj")
    high_obj = os.path.join(mesh_dir, "robot_hull_high.obj")
    frame_z = ROBOT_REST_Z_M
    if not os.path.exists(low_obj):
        write_obj(
            low_obj,
            prism_faces(hull, ROBOT_BOX_BOTTOM_M - frame_z, ROBOT_BOX_TOP_M - frame_z),
        )
        write_obj(high_obj, prism_faces(hull, BOW_BOTTOM_M - frame_z, BOW_TOP_M - frame_z))
    half_z = (ROBOT_BOX_TOP_M - ROBOT_BOX_BOTTOM_M) / 2.0
    box_z = (ROBOT_BOX_TOP_M + ROBOT_BOX_BOTTOM_M) / 2.0 - frame_z
    bow_z = (BOW_TOP_M + BOW_BOTTOM_M) / 2.0 - frame_z
    n = len(boxes)
    shape_types = [p.GEOM_MESH, p.GEOM_MESH] + [p.GEOM_BOX] * n + [p.GEOM_CYLINDER]
    if len(shape_types) > MAX_COMPOUND_CHILDREN:  # pragma: no cover - a bad geometry edit
        raise RuntimeError(f"a robot needs {len(shape_types)} collision shapes; pybullet keeps 16")
    zero = [0.0, 0.0, 0.0]
    identity = [0.0, 0.0, 0.0, 1.0]
    collision = p.createCollisionShapeArray(
        shapeTypes=shape_types,
        fileNames=[low_obj, high_obj] + [""] * (n + 1),
        meshScales=[[1.0, 1.0, 1.0]] * (n + 3),
        halfExtents=[zero, zero] + [[hx, hy, half_z] for (hx, hy), _, _ in boxes] + [zero],
        radii=[0.0] * (n + 2) + [GRIPPER_OUTER_RADIUS_M],
        lengths=[0.0] * (n + 2) + [BOW_TOP_M - BOW_BOTTOM_M],
        collisionFramePositions=[zero, zero]
        + [[float(c[0]), float(c[1]), box_z] for _, c, _ in boxes]
        + [[GRIPPER_CENTRE_XY_M[0], GRIPPER_CENTRE_XY_M[1], bow_z]],
        collisionFrameOrientations=[identity, identity]
        + [list(yaw_quat(yaw)) for _, _, yaw in boxes]
        + [identity],
        physicsClientId=client,
    )
    return collision


def _build_robots(
    client: int, poses: np.ndarray, mesh_dir: str
) -> tuple[list[int], tuple[int, ...]]:
    """Create the robots: one rigid body each, with a compound collision shape.

    The compound has two layers.  The lower one (6 to 16 cm above the
    floor) holds the hull, the shoulders and the 10 arc boxes that pucks
    meet.  The upper *bow layer*, above the pucks' tall capsules, holds a
    copy of the hull and a solid disc filling the gripper, so that robots
    meet robots and walls with their bows, as in the original.

    Returns
    -------
    robots : list of int
        The robot bodies.
    part_visuals : tuple of int
        The visual shapes of the treads and the gripper, for
        :func:`_build_robot_parts` (empty without robots).
    """
    if len(poses) == 0:
        return [], ()
    collision = _robot_collision_shape(client, mesh_dir)
    visual, treads, gripper = _robot_visuals(client, mesh_dir)
    ids = []
    for pose in poses:
        body = p.createMultiBody(
            baseMass=ROBOT_MASS_KG,
            baseCollisionShapeIndex=collision,
            baseVisualShapeIndex=visual,
            # createMultiBody places the link frame (the camera origin); reset
            # and get calls use the centre of mass (see teleport_robot).
            basePosition=[float(pose[0]), float(pose[1]), ROBOT_REST_Z_M],
            baseOrientation=yaw_quat(float(pose[2])),
            baseInertialFramePosition=[ROBOT_COM_XY_M[0], ROBOT_COM_XY_M[1], 0.0],
            useMaximalCoordinates=True,
            physicsClientId=client,
        )
        p.changeDynamics(
            body,
            -1,
            mass=ROBOT_MASS_KG,  # see _build_pucks
            localInertiaDiagonal=[0.0, 0.0, ROBOT_INERTIA_KG_M2],
            activationState=p.ACTIVATION_STATE_DISABLE_SLEEPING,
            **MOVING_BODY_DYNAMICS,
            physicsClientId=client,
        )
        ids.append(body)
    return ids, (treads, gripper)


def _build_robot_parts(
    client: int, poses: np.ndarray, part_visuals: tuple[int, ...]
) -> list[tuple[int, ...]]:
    """Visual-only bodies for each robot's treads and gripper (see _robot_visuals)."""
    out = []
    for pose in poses:
        out.append(
            tuple(
                p.createMultiBody(
                    baseMass=0.0,
                    baseCollisionShapeIndex=-1,
                    baseVisualShapeIndex=visual,
                    basePosition=[float(pose[0]), float(pose[1]), ROBOT_REST_Z_M],
                    baseOrientation=yaw_quat(float(pose[2])),
                    # The same inertial frame as the robot, so that the same
                    # base pose places the parts where the robot's are.
                    baseInertialFramePosition=[ROBOT_COM_XY_M[0], ROBOT_COM_XY_M[1], 0.0],
                    useMaximalCoordinates=True,
                    physicsClientId=client,
                )
                for visual in part_visuals
            )
        )
    return out
