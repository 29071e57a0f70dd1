"""The physical world of the pybullet simulator: arena, pucks and SRV-1 robots.

:class:`PhysicsWorld` owns one pybullet client (``p.DIRECT``) that holds a
rounded square arena with black walls and a white floor, white pucks with a
coloured dot, and SRV-1 robots with a passive C-shaped gripper.  It advances
the world one control step (:data:`CONTROL_STEP_S`) at a time and after every
control step checks the world's invariants: no body outside the arena, no
tilted or lifted puck, no overlapping pucks.  Every violation is counted in
:attr:`PhysicsWorld.faults`, logged and corrected.

Model
-----
The original simulator (JBox2D) is two-dimensional, and so in effect is this
one, although every body is a 3-D pybullet body that a camera can render:

- The world is planar.  There is no gravity and the floor has no collision
  shape (it is only seen), so nothing has floor friction (robots cannot
  crawl or drift, pucks cannot creep) and no physics time goes on resting
  contacts.  (Earlier versions had a frictionless floor under gravity; with
  sleeping static bodies and fewer corner boxes, see below, the planar world
  takes 36 % fewer physics instructions at the same solver iterations, for
  wandering robots over 1050 control steps, measured with the bow layer at
  1.10 m.)  Roll and pitch are locked
  (zero inverse inertia about x and y; the limit of "1000 times the
  inertia"), so nothing tips over, and friction acts only in the plane
  (anisotropic friction, 1/1000 along z), so contacts between the vertical
  faces of pucks, robots and walls push nothing up or down, except by
  rounding: a body whose height drifts by more than 0.5 mm is put back on
  its height, counted in :attr:`PhysicsWorld.height_holds` (0 to 4 times in
  100,000 control steps of the stress runs).
- Collision shapes are *proxies* that differ from the visible bodies out of
  the plane; in the plane they are exactly the original's shapes.  Every
  puck is a vertical capsule of the puck's radius with its foot at the floor,
  1.06 m tall.  Walls are boxes 1.4 m high and 20 cm thick.  A robot is a
  compound of two layers: the hull (a convex prism), shoulders
  and 10-segment gripper arc from 6 to 16 cm, which pucks meet, and a *bow
  layer* from 1.20 to 1.30 m, well above the pucks, with a copy of the hull and a
  solid disc filling the gripper.  As with the original's bow fixture,
  robots meet other robots and walls with it, so grippers cannot hook into
  each other (a 6 mm arc would tunnel through another in one physics step)
  and two robots carrying pucks head-on meet bow to bow before the pucks
  touch.  Pucks and walls are tall because Bullet scales its
  speculative-contact distance with a shape's size: at this height every
  puck contact is predicted about 2 cm ahead, more than any body travels in
  one physics step, so pucks do not sink into walls or each other before a
  contact exists.
- Each wall box is a separate static rigid body, and pucks are single
  capsules, because Bullet gives no speculative contacts to the children of a
  compound shape.  (A robot has to be a compound; its contacts with pucks
  start on touching, which costs at most a few millimetres of overlap for one
  step.)  Static bodies are sent to sleep, as Bullet's own ``addRigidBody``
  does (pybullet's does not), so that they cost little in a physics step
  until something touches them.
- Robots move by the original's force and torque law (REFERENCE section 1)
  under the original's damping: every physics step a force along the heading
  and a yaw torque are applied, and linear and angular damping of rate
  17.5/s (the Box2D 2.1 factor 0.2857 per 1/14 s) act on robots and pucks
  alike.  The force and torque are scaled so that the steady speeds are
  exactly :func:`command_velocities`; they are reached with a first-order lag,
  97.7 % within one control step.  Because a robot's push is a finite force,
  a robot jammed against pucks and walls stalls instead of squeezing them
  through.
- Contacts use friction 0.2 and restitution 0, as in the original.

Solver settings (defaults of :class:`PhysicsWorld`) and why
------------------------------------------------------------
- 3 physics steps of 71.3 ms per 0.214 s control step, and up to 40 solver
  iterations.  A robot moves at most 1.5 cm per physics step, within the
  speculative-contact distance.  A robot pushing pucks into walls, corners
  or another robot is a chain of contacts between a heavy body (the robot,
  4.7 times a puck) and light ones, which Gauss-Seidel solves slowly; most
  islands (a robot and what it touches) stop iterating early, after about 5
  iterations on average, so the iteration limit costs time only in those
  chains.  Robots pushing pucks into walls and corners, 32 seeds of 5000
  control steps, in the planar world: the worst puck overlap was 0.83 mm
  with 40 iterations (no step above 1 mm), 1.31 mm with 30 (1 step) and
  1.70 mm with 25 (8 steps); the earlier world with a floor under gravity,
  at 25 iterations, had 1.30 mm (5 steps).  (These runs had the bow layer
  at 1.10 m; with it at 1.20 m and 40 iterations, the same 32 seeds: worst
  0.90 mm, no step above 1 mm.)  40 iterations cost 3 % more instructions than 25 in the
  CACHECONS trial loop.  With the final settings, six 100,000-step runs of
  wandering, mixed and pushing robots had no fault, a worst puck overlap of
  0.55-0.69 mm and a worst wall penetration of 0.32-0.54 mm.
  With 3 steps of 15 iterations (and a floor), robots pushing pucks into
  walls overlapped two pucks by 2-3 mm 5 times in 100,000 control steps;
  without the bow layer, 4 steps of 15 iterations did so about once per
  100,000 steps.  2 steps of 35 overlapped two pucks by 2.1 mm once in
  100,000 mixed steps.
- Sorting does not depend on these settings beyond the seed-to-seed spread:
  CACHECONS's TWC over 20,000 steps, seeds 0-25, had a median of 0.9956
  with 3 x 25 against 0.9945 with 4 x 20, in the world with a floor (any
  small change moves a seed's TWC by up to 0.03).
- The solver's early exit stays at pybullet's 1e-7 (``solver_residual``).
  1e-5 saves 10-25 % of the physics time (wandering robots 0.92 -> 0.68 ms
  per control step, mixed 0.64 -> 0.57; 2 % of the CACHECONS trial loop's
  instructions) and kept every fault count at zero over 100,000 steps each
  of wandering (seeds 0 and 1), mixed and pushing (seeds 0 and 1) robots and
  over the 100,000-step standard trial, but the worst puck overlap seen rose
  from 0.6-1.1 mm to 2.0 mm, at the fault limit: Gauss-Seidel converges
  slowly along a heavy robot's chain of pushed pucks, in small steps that an
  early exit takes for convergence.  (Measured in the world with a floor.)
- Contact ERP 1.0 and warm-starting factor 1.0: full warm starting carries
  the last step's impulses over, so a sustained push converges over steps.
- Cone friction off; resting pucks may sleep (threshold 5 mm/s); robots never
  sleep; deterministic pair ordering, so the same seed and commands give a
  bit-identical run.

Rendering
---------
Only the visual shapes are meant to be seen: walls (one black mesh), floor
(a white box), pucks (white body and coloured dot) and robots (black treads,
blue top, grey gripper).  The tall collision proxies never show: pucks and
robots have their own visuals, and the wall boxes' automatic stand-in
visuals are fully transparent, which TinyRenderer skips at no cost.  The
dots, treads and gripper are bodies of their own, kept in place by
:meth:`PhysicsWorld.sync_visuals`; a world built with ``visuals=False`` (the
projected camera's, which renders nothing) leaves them out, since pybullet
updates every body in every physics step, and shows plain white pucks and
blue robots.

Frames and units
----------------
Arena frame: metres, origin at the arena centre, z up, the floor at ``z = 0``.
Robot frame: x forward, y left, origin on the floor below the camera (as in the
original calibration files).  A robot pose is ``(x, y, theta)`` of that origin.
"""

from __future__ import annotations

import logging
import math
import os
import shutil
import tempfile
import time
import weakref
from collections.abc import Sequence
from dataclasses import dataclass
from types import TracebackType

import numpy as np
import pybullet as p

from visionmap.labels import DEFAULT_PUCK_COLOURS, MAX_PUCK_COLOURS

__all__ = [
    "ARENA_CORNER_RADIUS_M",
    "ARENA_WIDTH_M",
    "CONTROL_STEP_S",
    "CORNER_BOXES",
    "CORNER_SEGMENTS",
    "DAMPING_RATE_PER_S",
    "FLOOR_RGB",
    "GRIPPER_CENTRE_XY_M",
    "GRIPPER_HEIGHT_M",
    "GRIPPER_INNER_RADIUS_M",
    "GRIPPER_OPENING_HALF_ANGLE_RAD",
    "GRIPPER_OUTER_RADIUS_M",
    "GRIPPER_RGB",
    "GRIPPER_SEGMENTS",
    "GRIPPER_THICKNESS_M",
    "MAX_FORWARD_SPEED_M_S",
    "MAX_LIFT_M",
    "MAX_PUCK_COLOURS",
    "MAX_PUCK_OVERLAP_M",
    "MAX_TILT_RAD",
    "MAX_TURN_RATE_RAD_S",
    "PUCK_BODY_RGB",
    "PUCK_COLOURS_RGB",
    "PUCK_COLOUR_NAMES",
    "PUCK_DOT_RADIUS_M",
    "PUCK_HEIGHT_M",
    "PUCK_MASS_KG",
    "PUCK_RADIUS_M",
    "PUCK_SPACING_M",
    "ROBOT_BODY_HEIGHT_M",
    "ROBOT_COM_XY_M",
    "ROBOT_HULL_XY_M",
    "ROBOT_INERTIA_KG_M2",
    "ROBOT_MASS_KG",
    "ROBOT_SHOULDERS_XY_M",
    "ROBOT_SPACING_M",
    "ROBOT_TOP_RGB",
    "ROBOT_WALL_CLEARANCE_M",
    "SOLVER_RESIDUAL",
    "TREAD_RGB",
    "WALL_HEIGHT_M",
    "WALL_RGB",
    "WALL_THICKNESS_M",
    "BodyIds",
    "FaultCounts",
    "PhysicsWorld",
    "command_velocities",
    "pucks_per_colour",
    "rounded_square_sdf",
]

logger = logging.getLogger(__name__)

# --------------------------------------------------------------------------- #
# Time and motion (REFERENCE section 1)
# --------------------------------------------------------------------------- #
CONTROL_STEP_S = 0.214
"""Simulated time of one control step (one perceive-decide-act cycle), seconds."""
MAX_FORWARD_SPEED_M_S = 0.201
"""Steady speed at full forward drive (4.3 cm per control step)."""
MAX_TURN_RATE_RAD_S = 1.46
"""Steady turn rate at full turn (17.9 degrees per control step)."""
DAMPING_RATE_PER_S = -14.0 * math.log(1.0 - 10.0 / 14.0)
"""Velocity decay rate of robots and pucks (17.5/s): the original's damping 10
under the Box2D 2.1 rule is a factor 0.2857 per 1/14 s physics step."""

# --------------------------------------------------------------------------- #
# Arena (REFERENCE section 1); lengths are for arena_scale = 1
# --------------------------------------------------------------------------- #
ARENA_WIDTH_M = 1.87
"""Inner width of the square arena at scale 1."""
ARENA_CORNER_RADIUS_M = 0.155
"""Radius of the arena's rounded corners at scale 1."""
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

# --------------------------------------------------------------------------- #
# Pucks (REFERENCE sections 1-2)
# --------------------------------------------------------------------------- #
PUCK_RADIUS_M = 0.0315
"""Puck radius (6.3 cm diameter)."""
PUCK_HEIGHT_M = 0.01
"""Puck height."""
PUCK_DOT_RADIUS_M = 0.021
"""Radius of the coloured disc on top of a puck (4.2 cm across)."""
PUCK_MASS_KG = 0.225
"""Puck mass: the original's (Box2D density 5 per cm^2) times 1e-3."""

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

# --------------------------------------------------------------------------- #
# SRV-1 robot (REFERENCE section 2), robot frame: origin at the camera
# --------------------------------------------------------------------------- #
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
ROBOT_MASS_KG = 1.066
"""Robot mass: the original's, times 1e-3 as for pucks."""
ROBOT_INERTIA_KG_M2 = 4.6507e-3
"""Robot yaw inertia about its centre of mass (the original's 46507, in kg m^2)."""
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

# --------------------------------------------------------------------------- #
# Placement (REFERENCE section 1) and invariants
# --------------------------------------------------------------------------- #
PUCK_SPACING_M = 2.0 * PUCK_RADIUS_M
"""Minimum distance between puck centres at placement (touching is allowed)."""
PLACEMENT_MARGIN_M = 0.002
"""Extra clearance on every placement distance, so that nothing starts in contact."""
ROBOT_WALL_CLEARANCE_M = 0.11
"""Minimum distance of a robot-frame origin from the wall at placement."""
ROBOT_SPACING_M = 0.44
"""Preferred minimum distance between robot-frame origins at placement."""
ROBOT_SPACING_TRIES = 1000
"""Tries to meet :data:`ROBOT_SPACING_M` before it is dropped, as in the original."""
MAX_PLACEMENT_TRIES = 200_000
"""Candidate positions drawn for one body before placement gives up."""
PACKING_FRACTION = 0.35
"""Largest share of the free area that random placement is asked to fill."""

MAX_TILT_RAD = math.radians(5.0)
"""A puck or robot tilted further than this has flipped."""
MAX_LIFT_M = 0.005
"""A puck or robot more than this above (or below) its resting height has also flipped."""
MAX_PUCK_OVERLAP_M = 0.002
"""Two pucks whose discs overlap by more than this are a fault."""

# --------------------------------------------------------------------------- #
# Physics model (private)
# --------------------------------------------------------------------------- #
_FRICTION_SQRT = math.sqrt(0.2)
"""Per-body friction; Bullet multiplies the two bodies' values, giving the original's 0.2."""
_PLANAR_FRICTION = (1.0, 1.0, 0.001)
"""Anisotropic friction of pucks and robots: almost none along their (vertical) z
axis.  Without it, Bullet's second friction direction is vertical, and a robot
wedged hard between pucks and another robot can be held up by friction and
climb.  (Exactly zero makes Bullet produce NaNs.)"""
_CONTACT_BREAKING_THRESHOLD = 0.04
"""pybullet ``contactBreakingThreshold``: the bounding-box margin (m) and, times a
shape's size (about 0.5 m for the tall proxies), its speculative-contact distance."""
_PUCK_PROXY_LENGTH_M = 1.0
"""Length of the cylindrical part of a puck's collision capsule."""
_PUCK_PROXY_Z_M = PUCK_RADIUS_M + _PUCK_PROXY_LENGTH_M / 2.0
"""Height of the centre of a puck's capsule (and of its body frame) when it rests on the floor."""
_ROBOT_BOX_BOTTOM_M = 0.06
"""Bottom of the robot's collision layer: above the puck capsule's rounded end, and
further above the floor than the robot's speculative margin reaches."""
_ROBOT_BOX_TOP_M = 0.16
"""Top of the robot's collision layer (hull, shoulders and gripper arc)."""
_BOW_BOTTOM_M = 1.20
"""Bottom of the robot's *bow layer*, 14 cm above the puck capsules' tops (1.063 m):
far enough that no puck's bounding box reaches the bow's shapes, which would
cost a closest-point test per nearby puck and child shape in every physics
step (8 % of the physics instructions at 1.10 m)."""
_BOW_TOP_M = 1.30
"""Top of the robot's bow layer."""
_ROBOT_FRAME_Z_M = 0.01
"""Height of a robot's body frame (and centre of mass) above the floor."""
_HOLD_Z_M = 0.0005
"""A puck or robot this far off its height is put back on it (PhysicsWorld.step_control)."""
_MESH_MARGIN_M = 0.001
"""Collision margin pybullet puts around convex mesh shapes; hull meshes are shrunk by it."""
_WALL_BOX_BOTTOM_M = 0.0
"""Bottom of the wall collision boxes."""
_WALL_BOX_TOP_M = 1.4
"""Top of the wall collision boxes (above the robots' bow layer)."""
_WALL_BOX_THICKNESS_M = WALL_THICKNESS_M
"""Thickness of the wall collision boxes."""
SOLVER_RESIDUAL = 1e-7
"""Default early-exit threshold of the constraint solver, (m/s)^2 (see PhysicsWorld)."""
_SLEEP_THRESHOLD = 0.005
"""Speed (m/s and rad/s) below which a puck counts as resting and may fall asleep."""
_MAX_COMPOUND_CHILDREN = 16
"""pybullet keeps at most this many shapes of a createCollisionShapeArray (silently)."""
_CORRECTION_SPACING_M = 2.0 * PUCK_RADIUS_M + 0.0005
"""Distance to which overlapping pucks are pushed apart."""
_COS_MAX_TILT_HALF = (1.0 - math.cos(MAX_TILT_RAD)) / 2.0
"""Bound on qx^2 + qy^2 of a unit quaternion whose z axis is tilted by MAX_TILT_RAD."""


# --------------------------------------------------------------------------- #
# Small result types
# --------------------------------------------------------------------------- #
@dataclass(frozen=True)
class FaultCounts:
    """Counts of invariant violations since the last reset.

    Each count is the number of bodies (or puck pairs) found violating an
    invariant after a control step, before the violation was corrected.

    Attributes
    ----------
    escapes : int
        Pucks or robots found outside the arena.
    flips : int
        Pucks or robots tilted past :data:`MAX_TILT_RAD`, or more than
        :data:`MAX_LIFT_M` off their resting height.
    overlaps : int
        Puck pairs overlapping by more than :data:`MAX_PUCK_OVERLAP_M`.
    """

    escapes: int = 0
    flips: int = 0
    overlaps: int = 0

    @property
    def total(self) -> int:
        """Sum of all counts."""
        return self.escapes + self.flips + self.overlaps

    def as_dict(self) -> dict[str, int]:
        """Return ``{"escapes": ..., "flips": ..., "overlaps": ...}``."""
        return {"escapes": self.escapes, "flips": self.flips, "overlaps": self.overlaps}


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


# --------------------------------------------------------------------------- #
# Pure helpers
# --------------------------------------------------------------------------- #
def command_velocities(forward: float, turn_rad: float) -> tuple[float, float]:
    """Return the steady speed and turn rate of a movement command.

    This is the original's force and torque law (REFERENCE section 1) in terms
    of the speeds it reaches: a speed along the heading of
    ``0.201 m/s * forward * clip((pi/4 - |turn|) / (pi/4), 0.25, 1)`` and a
    turn rate of ``1.46 rad/s * clip(4 turn / pi, -1, 1)``.

    Parameters
    ----------
    forward : float
        Forward drive in [-1, 1].
    turn_rad : float
        Desired turn, radians, counter-clockwise positive.

    Returns
    -------
    speed_m_s : float
        Speed along the robot's x axis (negative when reversing).
    turn_rate_rad_s : float
        Yaw rate, counter-clockwise positive.

    Examples
    --------
    >>> command_velocities(1.0, 0.0)
    (0.201, 0.0)
    >>> speed, rate = command_velocities(1.0, math.pi / 2)
    >>> round(speed, 4), round(rate, 2)
    (0.0503, 1.46)
    """
    if not (math.isfinite(forward) and -1.0 <= forward <= 1.0):
        raise ValueError(f"forward must be in [-1, 1], got {forward}")
    if not math.isfinite(turn_rad):
        raise ValueError(f"turn_rad must be finite, got {turn_rad}")
    quarter = math.pi / 4.0
    slow = min(max((quarter - abs(turn_rad)) / quarter, 0.25), 1.0)
    rate = min(max(turn_rad / quarter, -1.0), 1.0)
    return MAX_FORWARD_SPEED_M_S * forward * slow, MAX_TURN_RATE_RAD_S * rate


def pucks_per_colour(n_pucks: int, n_colours: int) -> tuple[int, ...]:
    """Return how many pucks of each colour a world of ``n_pucks`` pucks holds.

    Each colour gets ``n_pucks // n_colours`` pucks, as in the original.  The
    remainder, which the original dropped, goes one each to colours 0, 1, ...,
    so that the world holds exactly ``n_pucks`` pucks.

    Examples
    --------
    >>> pucks_per_colour(40, 2)
    (20, 20)
    >>> pucks_per_colour(10, 3)
    (4, 3, 3)
    """
    if n_colours < 1:
        raise ValueError(f"n_colours must be >= 1, got {n_colours}")
    if n_pucks < 0:
        raise ValueError(f"n_pucks must be >= 0, got {n_pucks}")
    base, extra = divmod(n_pucks, n_colours)
    return tuple(base + (1 if k < extra else 0) for k in range(n_colours))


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


def _outside_rounded_square(xy: np.ndarray, core_m: float, radius_m: float) -> np.ndarray:
    """Cheap ``sdf > 0`` test for points ``(N, 2)``; ``core_m`` is half width minus radius."""
    beyond = np.maximum(np.abs(xy) - core_m, 0.0)
    return (beyond * beyond).sum(axis=1) > radius_m * radius_m


def _push_inside(points_m: np.ndarray, clearance_m: float, half_m: float, corner_m: float):
    """Clamp points into the rounded square shrunk by ``clearance_m``."""
    pts = np.array(points_m, dtype=np.float64).reshape(-1, 2)
    inner_half = half_m - clearance_m
    inner_radius = max(corner_m - clearance_m, 0.0)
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


def _convex_polygon_sdf(points: np.ndarray, vertices: np.ndarray) -> np.ndarray:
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


def _quat_yaw(quat: np.ndarray) -> np.ndarray:
    """Yaw (rad) of quaternions ``(..., 4)`` in pybullet's (x, y, z, w) order."""
    x, y, z, w = quat[..., 0], quat[..., 1], quat[..., 2], quat[..., 3]
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _quat_tilt(quat: np.ndarray) -> np.ndarray:
    """Angle (rad) between the body z axis and the world z axis of quaternions ``(..., 4)``."""
    x, y = quat[..., 0], quat[..., 1]
    return np.arccos(np.clip(1.0 - 2.0 * (x * x + y * y), -1.0, 1.0))


_BOX_TOLERANCE_M = 1e-9
"""Rounding allowance on the size of a puck capsule's bounding box."""
_UPRIGHT_BOX_LOW = np.array([0.0, 0.0, 2.0 * _PUCK_PROXY_Z_M - _BOX_TOLERANCE_M])
"""Smallest size (x, y, z) of the bounding box of an upright puck capsule."""
_UPRIGHT_BOX_HIGH = np.array(
    [2.0 * math.sqrt(2.0) * PUCK_RADIUS_M + _BOX_TOLERANCE_M] * 2
    + [2.0 * _PUCK_PROXY_Z_M + _BOX_TOLERANCE_M]
)
"""Largest size (x, y, z) of the bounding box of an upright puck capsule."""
_BOX_TO_CENTRE_SIZE = np.block([[0.5 * np.eye(3), -np.eye(3)], [0.5 * np.eye(3), np.eye(3)]])
"""Maps bounding boxes ``(low, high)`` (rows of 6) to ``(centre, size)``, exactly
(every product is by a power of two and each sum has one nonzero term besides)."""


def _tilted_capsules(sizes: np.ndarray) -> list[int]:
    """Indices of the puck capsules that are not upright, from their bounding boxes'
    sizes ``(N, 3)``.

    Bullet bounds a capsule of radius r and half-length h (along its z axis)
    rotated by R with half-sizes ``|R| (r, r, r + h)``.  Upright at any yaw
    the box is ``2 (r + h)`` high and at most ``2 sqrt(2) r`` wide and deep.
    Tilted by t (|cos t| = |R_zz|), it is at least ``2 (r sin t + (r + h)
    |cos t|)`` high, more than ``2 (r + h)`` while ``sin t < 2 r (r + h) / (r^2
    + (r + h)^2)`` (up to 6.8 degrees for a puck), and its width or depth is
    at least ``2 (r cos t' + (r + h) sin t')`` with ``sin t' = sin t /
    sqrt(2)``, more than ``2 sqrt(2) r`` from 2 degrees on.  So, with the
    rounding tolerance, every tilt except those within about 1e-7 rad of 0 or
    pi shows.  (Upside down is the one pose a box cannot tell; no physics
    step tilts a puck at all, since roll and pitch are locked.)
    """
    upright = (sizes >= _UPRIGHT_BOX_LOW) & (sizes <= _UPRIGHT_BOX_HIGH)
    if upright.all():  # the usual case, in fewer numpy calls
        return []
    return np.flatnonzero(~upright.all(axis=1)).tolist()


_MOVING_BODY_DYNAMICS = {
    "lateralFriction": _FRICTION_SQRT,
    "anisotropicFriction": _PLANAR_FRICTION,
    "spinningFriction": 0.0,
    "rollingFriction": 0.0,
    "restitution": 0.0,
    # pybullet's damping is the fraction of velocity lost per second.
    "linearDamping": 1.0 - math.exp(-DAMPING_RATE_PER_S),
    "angularDamping": 1.0 - math.exp(-DAMPING_RATE_PER_S),
}
"""Contact and damping settings shared by pucks and robots."""


def _yaw_quat(yaw: float) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of a pure yaw."""
    return (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))


def _rotate(xy: np.ndarray, theta) -> np.ndarray:
    """Rotate points ``(..., 2)`` by angles ``theta`` broadcastable to ``(...)``."""
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([c * xy[..., 0] - s * xy[..., 1], s * xy[..., 0] + c * xy[..., 1]], axis=-1)


def _polygon_area(vertices: np.ndarray) -> float:
    x, y = vertices[:, 0], vertices[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _polygon_perimeter(vertices: np.ndarray) -> float:
    return float(np.sum(np.hypot(*(np.roll(vertices, -1, axis=0) - vertices).T)))


def _offset_convex_polygon(vertices: np.ndarray, inset: float) -> np.ndarray:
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


def _rounded_square_area(half_width_m: float, corner_radius_m: float) -> float:
    side = 2.0 * half_width_m
    return side * side - (4.0 - math.pi) * corner_radius_m**2


# Robot outline, for placement and clearance tests.
_HULL = np.array(ROBOT_HULL_XY_M)
_SHOULDERS = tuple(np.array(s) for s in ROBOT_SHOULDERS_XY_M)
_GRIPPER_CENTRE = np.array(GRIPPER_CENTRE_XY_M)
_COM = np.array(ROBOT_COM_XY_M)
_ARC_ANGLES = np.linspace(
    GRIPPER_OPENING_HALF_ANGLE_RAD,
    2.0 * math.pi - GRIPPER_OPENING_HALF_ANGLE_RAD,
    GRIPPER_SEGMENTS + 1,
)
_ARC_STEP = float(_ARC_ANGLES[1] - _ARC_ANGLES[0])
_ARC_OUTER = _GRIPPER_CENTRE + (
    GRIPPER_OUTER_RADIUS_M / math.cos(_ARC_STEP / 2.0)
) * np.column_stack([np.cos(_ARC_ANGLES), np.sin(_ARC_ANGLES)])
_OUTLINE_VERTICES = np.vstack([_HULL, *_SHOULDERS, _ARC_OUTER])
"""Points whose convex pieces make up the robot's outline (the arc's outer points
are pushed out so that their chords enclose the arc's outer circle)."""
_X_MIN = float(_OUTLINE_VERTICES[:, 0].min())
_X_MAX = GRIPPER_CENTRE_XY_M[0] + GRIPPER_OUTER_RADIUS_M
_BOUND_CENTRE = np.array([0.5 * (_X_MIN + _X_MAX), 0.0])
_BOUND_RADIUS_M = float(
    max(
        np.hypot(*(_OUTLINE_VERTICES - _BOUND_CENTRE).T).max(),
        np.hypot(*(_GRIPPER_CENTRE - _BOUND_CENTRE)) + GRIPPER_OUTER_RADIUS_M,
    )
)
"""Radius of a circle about ``_BOUND_CENTRE`` (robot frame) that holds the whole robot."""
_FOOTPRINT_AREA_M2 = (
    _polygon_area(_HULL)
    + sum(_polygon_area(s) for s in _SHOULDERS)
    + math.pi * GRIPPER_OUTER_RADIUS_M**2
)
_FOOTPRINT_PERIMETER_M = _polygon_perimeter(_HULL) + 2.0 * math.pi * GRIPPER_OUTER_RADIUS_M
_GRIPPER_FROM_COM = _GRIPPER_CENTRE - _COM
_CAMERA_FROM_COM = -_COM
_CAMERA_FROM_COM_XY = (float(_CAMERA_FROM_COM[0]), float(_CAMERA_FROM_COM[1]))
_GRIPPER_REACH_M = float(_GRIPPER_FROM_COM[0])
"""How far ahead of the centre of mass the gripper centre lies (on the robot's x axis)."""


def _robot_clearance(points_m: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """Smallest signed distance from world points ``(M, 2)`` to robots at ``poses (R, 3)``.

    The gripper counts as a full disc, so a point in a pocket is inside the robot.
    """
    if poses.shape[0] == 0:
        return np.full(points_m.shape[0], np.inf)
    rel = points_m[:, None, :] - poses[None, :, :2]
    local = _rotate(rel, -poses[None, :, 2])  # (M, R, 2) in each robot's frame
    d = _convex_polygon_sdf(local, _HULL)
    for shoulder in _SHOULDERS:
        d = np.minimum(d, _convex_polygon_sdf(local, shoulder))
    grip = local - _GRIPPER_CENTRE
    d = np.minimum(d, np.hypot(grip[..., 0], grip[..., 1]) - GRIPPER_OUTER_RADIUS_M)
    return d.min(axis=1)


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


def _robot_collision_boxes() -> list[tuple[tuple[float, float], np.ndarray, float]]:
    """The shoulder and gripper boxes in the plane: ``(half_extents_xy, centre_xy, yaw)``.

    Robot frame.  Each shoulder is a box along its outer edge, short enough to
    stay out of the pocket; the gripper arc is 10 boxes whose inner faces are
    the chords of the 3.6 cm circle, overlapping behind the joints.  (The
    hull is a convex mesh, see ``PhysicsWorld._build_robots``.)
    """
    boxes = []
    for shoulder in _SHOULDERS:
        corner = shoulder[0] if abs(shoulder[0][1]) > abs(shoulder[1][1]) else shoulder[1]
        tip = shoulder[2]
        u = (tip - corner) / np.hypot(*(tip - corner))
        boxes.append(_edge_box(corner, corner + 0.030 * u, 0.0105, (0.0, 0.0)))
    overlap = GRIPPER_THICKNESS_M * math.tan(_ARC_STEP / 2.0) + 1e-4
    inner = _GRIPPER_CENTRE + GRIPPER_INNER_RADIUS_M * np.column_stack(
        [np.cos(_ARC_ANGLES), np.sin(_ARC_ANGLES)]
    )
    for k in range(GRIPPER_SEGMENTS):
        mid = 0.5 * (inner[k] + inner[k + 1])
        boxes.append(
            _edge_box(
                inner[k],
                inner[k + 1],
                GRIPPER_THICKNESS_M,
                2.0 * mid - _GRIPPER_CENTRE,  # a point beyond the chord
                extend_a=overlap if k > 0 else 0.0,
                extend_b=overlap if k < GRIPPER_SEGMENTS - 1 else 0.0,
            )
        )
    return boxes


def _wall_boxes(
    half_m: float, corner_m: float
) -> list[tuple[tuple[float, float], np.ndarray, float]]:
    """The walls' collision boxes in the plane: ``(half_extents_xy, centre_xy, yaw)``.

    Four straight walls run the full outer length (their faces are supporting
    lines of the convex arena, so the extra length never enters it) and each
    rounded corner is :data:`CORNER_BOXES` boxes whose inner faces are the
    chords of the corner arc, lengthened to overlap behind the joints.
    """
    t = _WALL_BOX_THICKNESS_M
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


# --------------------------------------------------------------------------- #
# Visual meshes
# --------------------------------------------------------------------------- #
def _prism_faces(ring: np.ndarray, z0: float, z1: float) -> list:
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


def _disc_mesh(radius_m: float, z0: float, z1: float, sides: int = 16) -> tuple[list, list, list]:
    """Vertices, indices and normals of a low-poly upright prism (top and sides only)."""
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


def _write_obj(path: str, faces: list) -> None:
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


def _gripper_faces(z_floor: float) -> list:
    """Faces of the visual gripper arc and shoulders, robot frame, floor at ``z_floor``."""
    z1 = z_floor + GRIPPER_HEIGHT_M
    directions = np.column_stack([np.cos(_ARC_ANGLES), np.sin(_ARC_ANGLES)])
    inner = _GRIPPER_CENTRE + GRIPPER_INNER_RADIUS_M * directions
    outer = _GRIPPER_CENTRE + GRIPPER_OUTER_RADIUS_M * directions
    faces: list = []
    for k in range(GRIPPER_SEGMENTS):
        quad = np.array([inner[k], outer[k], outer[k + 1], inner[k + 1]])
        faces.extend(_prism_faces(quad, z_floor, z1))
    for shoulder in _SHOULDERS:
        faces.extend(_prism_faces(shoulder, z_floor, z1))
    return faces


def _wall_mesh(half_m: float, corner_m: float, height_m: float):
    """Vertices, triangle indices and normals of the visible walls (arena frame).

    The inner face follows the collision boxes' polygon; the top reaches out to
    the boxes' outer edge.  Faces point into the arena and up.
    """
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


# --------------------------------------------------------------------------- #
# Argument checks
# --------------------------------------------------------------------------- #
def _check_int(name: str, value: object, lo: int, hi: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    value = int(value)
    if value < lo or (hi is not None and value > hi):
        allowed = f"in {lo}..{hi}" if hi is not None else f">= {lo}"
        raise ValueError(f"{name} must be {allowed}, got {value}")
    return value


def _check_float(name: str, value: object, lo: float, hi: float) -> float:
    """Check ``lo < value <= hi``."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ValueError(f"{name} must be a number, got {value!r}")
    value = float(value)
    if not (math.isfinite(value) and lo < value <= hi):
        raise ValueError(f"{name} must be in ({lo:g}, {hi:g}], got {value}")
    return value


# --------------------------------------------------------------------------- #
# The world
# --------------------------------------------------------------------------- #
class PhysicsWorld:
    """The arena, pucks and robots of the pybullet simulator.

    Parameters
    ----------
    n_robots : int
        Number of robots, >= 0.
    n_pucks : int
        Number of pucks, >= 0; see :func:`pucks_per_colour` for their colours.
    n_colours : int
        Number of puck colours, 1..8.
    arena_scale : float
        Factor on the arena's width and corner radius, > 0.
    seed : int
        Seed of the initial placement, >= 0 (see :meth:`reset`).
    modified_puck_placement : bool
        Place colour 0 in ``x < 0`` and all other colours in ``x > 0``
        (the original's ``modifiedPuckPlacement``).
    physics_steps_per_control_step : int
        Physics steps per control step, 1..100 (default 3).  The physics time
        step is ``CONTROL_STEP_S / physics_steps_per_control_step``.
    solver_iterations : int
        Most constraint-solver iterations per physics step, 1..1000 (default 40).
    solver_residual : float
        The solver stops iterating early once the squared velocity change of an
        iteration, summed over all contact rows, is at most this ((m/s)^2, in
        [0, 1]; default 1e-7, pybullet's own).  See the module docstring for
        what larger values save and cost.
    contact_erp : float
        Error reduction parameter of contacts, in (0, 1] (default 1).  It must
        be high, or robots pushing pucks into walls sink them in.
    wall_height_m : float
        Height of the visible walls, in (0, 10].
    visuals : bool
        Build the visual-only bodies that only renders need: each puck's
        coloured dot and each robot's treads and gripper (default True).
        Without them a physics step costs about 8 % less (measured with the
        earlier floor; pybullet still updates and pairs bodies that have no
        collision shape); the puck and
        robot bodies themselves look the same.

    The physics defaults keep every fault count at zero, and the worst puck
    overlap under 1 mm, over 100,000 control steps each of robots wandering
    and of robots pushing pucks into walls, corners and each other; see the
    module docstring.  Fewer steps or iterations are faster and let pucks
    overlap by more, up to 2 mm or more now and then.

    Notes
    -----
    Placement follows REFERENCE section 1 with these changes, all for
    physical validity:

    - robots are placed first and pucks are kept clear of them (the
      original's bug 7), including out of the grippers' pockets;
    - besides its origin being at least 11 cm from the wall, a robot's whole
      outline must lie inside the arena (the original could start a robot's
      tail inside the wall);
    - robots keep the original's 44 cm spacing if 1000 tries allow it; after
      that the spacing is relaxed to non-overlapping outlines, instead of
      keeping an overlapping last try;
    - all placement distances get a 2 mm margin, so that nothing starts in
      contact.

    Examples
    --------
    >>> with PhysicsWorld(n_robots=2, n_pucks=10, n_colours=2, seed=1) as world:
    ...     world.set_command(0, forward=1.0, turn_rad=0.0)
    ...     world.step_control()
    ...     world.puck_positions_m().shape, world.robot_poses().shape
    ((10, 2), (2, 3))
    """

    def __init__(
        self,
        *,
        n_robots: int = 4,
        n_pucks: int = 40,
        n_colours: int = 2,
        arena_scale: float = 1.0,
        seed: int = 0,
        modified_puck_placement: bool = False,
        physics_steps_per_control_step: int = 3,
        solver_iterations: int = 40,
        solver_residual: float = SOLVER_RESIDUAL,
        contact_erp: float = 1.0,
        wall_height_m: float = WALL_HEIGHT_M,
        visuals: bool = True,
    ) -> None:
        self._client = -1
        self._n_robots = _check_int("n_robots", n_robots, 0)
        self._n_pucks = _check_int("n_pucks", n_pucks, 0)
        self._n_colours = _check_int("n_colours", n_colours, 1, MAX_PUCK_COLOURS)
        self._scale = _check_float("arena_scale", arena_scale, 0.0, 1000.0)
        if not isinstance(modified_puck_placement, bool):
            raise ValueError(
                f"modified_puck_placement must be True or False, got {modified_puck_placement!r}"
            )
        self._modified = modified_puck_placement
        if not isinstance(visuals, bool):
            raise ValueError(f"visuals must be True or False, got {visuals!r}")
        self._visuals = visuals
        self._substeps = _check_int(
            "physics_steps_per_control_step", physics_steps_per_control_step, 1, 100
        )
        self._solver_iterations = _check_int("solver_iterations", solver_iterations, 1, 1000)
        if isinstance(solver_residual, bool) or not isinstance(solver_residual, int | float):
            raise ValueError(f"solver_residual must be a number, got {solver_residual!r}")
        if not 0.0 <= solver_residual <= 1.0:
            raise ValueError(f"solver_residual must be in [0, 1], got {solver_residual}")
        self._solver_residual = float(solver_residual)
        self._contact_erp = _check_float("contact_erp", contact_erp, 0.0, 1.0)
        self._wall_height_m = _check_float("wall_height_m", wall_height_m, 0.0, 10.0)
        self._seed = _check_int("seed", seed, 0)

        self._half_m = 0.5 * ARENA_WIDTH_M * self._scale
        self._corner_m = ARENA_CORNER_RADIUS_M * self._scale
        self._check_capacity()

        self._dt_s = CONTROL_STEP_S / self._substeps
        decay = math.exp(-DAMPING_RATE_PER_S * self._dt_s)
        # Force and torque per unit of commanded speed: with the damping applied
        # first each step, v' = decay * v + F dt / m settles at F dt / (m (1 - decay)).
        self._force_per_speed = ROBOT_MASS_KG * (1.0 - decay) / self._dt_s
        self._torque_per_rate = ROBOT_INERTIA_KG_M2 * (1.0 - decay) / self._dt_s
        self._colours = np.repeat(
            np.arange(self._n_colours), pucks_per_colour(self._n_pucks, self._n_colours)
        ).astype(np.int64)
        self._colours.setflags(write=False)
        self._pairs = np.triu_indices(self._n_pucks, k=1)
        self._self_pairs = np.diag(np.full(self._n_pucks, np.inf))  # masks i == j
        self._overlap_limit2 = (PUCK_SPACING_M - MAX_PUCK_OVERLAP_M) ** 2
        self._upright_state = np.zeros((self._n_pucks + self._n_robots, 7))
        self._upright_state[:, 6] = 1.0
        self._pucks_upright = False
        self.bullet_seconds = 0.0
        """Time spent in pybullet's physics steps (driving the robots and
        ``stepSimulation``) by :meth:`step_control` since construction, s: the part
        of a control step that only the physics settings change."""

        self._mesh_dir = tempfile.mkdtemp(prefix="cachecons_physics_")
        client = p.connect(p.DIRECT)
        if client < 0:
            shutil.rmtree(self._mesh_dir, ignore_errors=True)
            raise RuntimeError("could not connect to pybullet (p.DIRECT)")
        self._client = client
        self._finalizer = weakref.finalize(self, _release, client, self._mesh_dir)
        self.reset(self._seed)

    # ------------------------------------------------------------------ #
    # Lifecycle
    # ------------------------------------------------------------------ #
    def close(self) -> None:
        """Disconnect from pybullet; the world cannot be used afterwards.  Idempotent."""
        if self._client >= 0:
            self._finalizer()
            self._client = -1

    def __enter__(self) -> PhysicsWorld:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def _require_open(self) -> None:
        if self._client < 0:
            raise RuntimeError("this PhysicsWorld is closed")

    def reset(self, seed: int | None = None) -> None:
        """Rebuild the world and place robots and pucks afresh.

        The pybullet simulation is reset (``resetSimulation``) and every body
        is created again in the same order, so body ids stay the same and the
        same seed gives a bit-identical world, whatever happened before.
        Anything else added to this world's pybullet client is removed.
        Commands are set to stop, the step count and the fault counts to zero.

        Parameters
        ----------
        seed : int, optional
            Seed, >= 0; by default the seed of the previous reset.  Placement
            draws from ``SeedSequence(seed).spawn(2)[0]``; random re-placement
            after an escape draws from the second child.
        """
        self._require_open()
        if seed is not None:
            self._seed = _check_int("seed", seed, 0)
        place_seq, fault_seq = np.random.SeedSequence(self._seed).spawn(2)
        self._fault_rng = np.random.default_rng(fault_seq)
        rng = np.random.default_rng(place_seq)

        robot_poses = self._place_robots(rng)
        puck_xy = self._place_pucks(rng, robot_poses)
        self._build(robot_poses, puck_xy)

        self._speed_m_s = [0.0] * self._n_robots
        self._rate_rad_s = [0.0] * self._n_robots
        self._update_drives()
        self._step_count = 0
        self._escapes = 0
        self._flips = 0
        self._overlaps = 0
        self._height_holds = 0
        self._read_state()

    # ------------------------------------------------------------------ #
    # Construction
    # ------------------------------------------------------------------ #
    def _build(self, robot_poses: np.ndarray, puck_xy: np.ndarray) -> None:
        cid = self._client
        p.resetSimulation(physicsClientId=cid)
        p.setGravity(0.0, 0.0, 0.0, physicsClientId=cid)  # planar: see the module docstring
        p.setPhysicsEngineParameter(
            fixedTimeStep=self._dt_s,
            numSubSteps=0,
            numSolverIterations=self._solver_iterations,
            solverResidualThreshold=self._solver_residual,
            erp=self._contact_erp,
            contactERP=self._contact_erp,
            frictionERP=self._contact_erp,
            enableConeFriction=0,
            deterministicOverlappingPairs=1,
            warmStartingFactor=1.0,
            contactBreakingThreshold=_CONTACT_BREAKING_THRESHOLD,
            physicsClientId=cid,
        )
        floor = self._build_floor()
        walls, wall_boxes = self._build_walls()
        pucks = self._build_pucks(puck_xy)
        robots = self._build_robots(robot_poses)
        dots = self._build_dots(puck_xy) if self._visuals else []
        parts = self._build_robot_parts(robot_poses) if self._visuals else []
        self._body_ids = BodyIds(
            robots=tuple(robots),
            pucks=tuple(pucks),
            walls=walls,
            wall_boxes=wall_boxes,
            floor=floor,
            dots=tuple(dots),
            robot_parts=tuple(parts),
        )

    def _build_dots(self, puck_xy: np.ndarray) -> list[int]:
        """One static, visual-only body per puck: its coloured dot, just above its top."""
        cid = self._client
        if self._n_pucks == 0:
            return []
        vertices, indices, normals = _disc_mesh(PUCK_DOT_RADIUS_M, 0.0, 0.0005)
        shapes = [
            p.createVisualShape(
                p.GEOM_MESH,
                vertices=vertices,
                indices=indices,
                normals=normals,
                rgbaColor=[*PUCK_COLOURS_RGB[colour], 1.0],
                physicsClientId=cid,
            )
            for colour in range(self._n_colours)
        ]
        return [
            p.createMultiBody(
                baseMass=0.0,
                baseCollisionShapeIndex=-1,
                baseVisualShapeIndex=shapes[int(self._colours[k])],
                basePosition=[float(puck_xy[k, 0]), float(puck_xy[k, 1]), PUCK_HEIGHT_M],
                useMaximalCoordinates=True,
                physicsClientId=cid,
            )
            for k in range(self._n_pucks)
        ]

    def _build_robot_parts(self, poses: np.ndarray) -> list[tuple[int, int]]:
        """Visual-only bodies for each robot's treads and gripper (see _robot_visuals)."""
        cid = self._client
        out = []
        for pose in poses:
            pair = []
            for visual in getattr(self, "_part_visuals", ()):
                pair.append(
                    p.createMultiBody(
                        baseMass=0.0,
                        baseCollisionShapeIndex=-1,
                        baseVisualShapeIndex=visual,
                        basePosition=[float(pose[0]), float(pose[1]), _ROBOT_FRAME_Z_M],
                        baseOrientation=_yaw_quat(float(pose[2])),
                        # The same inertial frame as the robot, so that the same
                        # base pose places the parts where the robot's are.
                        baseInertialFramePosition=[ROBOT_COM_XY_M[0], ROBOT_COM_XY_M[1], 0.0],
                        useMaximalCoordinates=True,
                        physicsClientId=cid,
                    )
                )
            out.append(tuple(pair))
        return out

    def sync_visuals(self, indices: Sequence[int] | None = None) -> None:
        """Move the dot bodies onto their pucks (before rendering; physics never needs it).

        Parameters
        ----------
        indices : sequence of int, optional
            Only these pucks (default: all).
        """
        self._require_open()
        if not self._visuals:
            return
        cid = self._client
        dots = self._body_ids.dots
        xy = self._puck_state[:, :2].tolist()
        reset = p.resetBasePositionAndOrientation
        z = PUCK_HEIGHT_M
        for k in range(self._n_pucks) if indices is None else indices:
            x, y = xy[k]
            reset(dots[k], (x, y, z), (0.0, 0.0, 0.0, 1.0), physicsClientId=cid)
        for parts, st in zip(self._body_ids.robot_parts, self._robot_state.tolist(), strict=True):
            for b in parts:
                reset(b, st[:3], st[3:], physicsClientId=cid)

    def _build_floor(self) -> int:
        """The floor: only a visual box, since nothing rests on it (see the module docstring)."""
        cid = self._client
        half = self._half_m + WALL_THICKNESS_M
        body = p.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=-1,
            baseVisualShapeIndex=p.createVisualShape(
                p.GEOM_BOX,
                halfExtents=[half, half, 0.0005],
                visualFramePosition=[0.0, 0.0, -0.0005],
                rgbaColor=[*FLOOR_RGB, 1.0],
                physicsClientId=cid,
            ),
            useMaximalCoordinates=True,
            physicsClientId=cid,
        )
        _sleep(body, cid)
        return body

    def _build_walls(self) -> tuple[int, tuple[int, ...]]:
        """Create the visible walls and one static body per wall collision box."""
        cid = self._client
        vertices, indices, normals = _wall_mesh(self._half_m, self._corner_m, self._wall_height_m)
        visual = p.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=-1,
            baseVisualShapeIndex=p.createVisualShape(
                p.GEOM_MESH,
                vertices=vertices,
                indices=indices,
                normals=normals,
                rgbaColor=[*WALL_RGB, 1.0],
                physicsClientId=cid,
            ),
            useMaximalCoordinates=True,
            physicsClientId=cid,
        )
        _sleep(visual, cid)
        shapes: dict[tuple[float, float], int] = {}
        boxes = []
        half_z = (_WALL_BOX_TOP_M - _WALL_BOX_BOTTOM_M) / 2.0
        centre_z = (_WALL_BOX_TOP_M + _WALL_BOX_BOTTOM_M) / 2.0
        for (hx, hy), centre, yaw in _wall_boxes(self._half_m, self._corner_m):
            key = (round(hx, 12), round(hy, 12))
            if key not in shapes:
                shapes[key] = p.createCollisionShape(
                    p.GEOM_BOX, halfExtents=[hx, hy, half_z], physicsClientId=cid
                )
            body = p.createMultiBody(
                baseMass=0.0,
                baseCollisionShapeIndex=shapes[key],
                baseVisualShapeIndex=-1,
                basePosition=[float(centre[0]), float(centre[1]), centre_z],
                baseOrientation=_yaw_quat(yaw),
                useMaximalCoordinates=True,
                physicsClientId=cid,
            )
            p.changeDynamics(
                body, -1, lateralFriction=_FRICTION_SQRT, restitution=0.0, physicsClientId=cid
            )
            _sleep(body, cid)
            # pybullet renders a body without a visual shape by its collision shape;
            # a fully transparent colour keeps these tall boxes out of camera images.
            p.changeVisualShape(body, -1, rgbaColor=[0.0, 0.0, 0.0, 0.0], physicsClientId=cid)
            boxes.append(body)
        return visual, tuple(boxes)

    def _build_pucks(self, puck_xy: np.ndarray) -> list[int]:
        cid = self._client
        if self._n_pucks == 0:
            return []
        # The body frame is the capsule's centre: an offset collision frame would
        # turn the capsule into a compound shape, which gets no speculative contacts.
        collision = p.createCollisionShape(
            p.GEOM_CAPSULE, radius=PUCK_RADIUS_M, height=_PUCK_PROXY_LENGTH_M, physicsClientId=cid
        )
        # A 16-sided prism: pybullet's cylinder meshes cost TinyRenderer about three
        # times as much per render.  The coloured dot is a body of its own (_build_dots).
        vertices, indices, normals = _disc_mesh(
            PUCK_RADIUS_M, -_PUCK_PROXY_Z_M, PUCK_HEIGHT_M - _PUCK_PROXY_Z_M
        )
        white = p.createVisualShape(
            p.GEOM_MESH,
            vertices=vertices,
            indices=indices,
            normals=normals,
            rgbaColor=[*PUCK_BODY_RGB, 1.0],
            physicsClientId=cid,
        )
        visuals = [white] * self._n_colours
        yaw_inertia = 0.5 * PUCK_MASS_KG * PUCK_RADIUS_M**2
        ids = []
        for k in range(self._n_pucks):
            body = p.createMultiBody(
                baseMass=PUCK_MASS_KG,
                baseCollisionShapeIndex=collision,
                baseVisualShapeIndex=visuals[int(self._colours[k])],
                basePosition=[float(puck_xy[k, 0]), float(puck_xy[k, 1]), _PUCK_PROXY_Z_M],
                useMaximalCoordinates=True,
                physicsClientId=cid,
            )
            p.changeDynamics(
                body,
                -1,
                # pybullet zeroes the mass unless it comes with the inertia; zero
                # roll and pitch inertia lock those axes (Bullet inverts 0 to 0).
                mass=PUCK_MASS_KG,
                localInertiaDiagonal=[0.0, 0.0, yaw_inertia],
                activationState=p.ACTIVATION_STATE_ENABLE_SLEEPING,
                sleepThreshold=_SLEEP_THRESHOLD,
                **_MOVING_BODY_DYNAMICS,
                physicsClientId=cid,
            )
            ids.append(body)
        return ids

    def _robot_visuals(self) -> tuple[int, int, int]:
        """Create the visual shapes shared by all robots: ``(top, treads, gripper)``.

        Each is one colour, so that a renderer can hide and show it with one
        ``changeVisualShape`` call (pybullet recolours every shape of a link at once).
        The top is the robot body's own visual; the treads and the gripper are
        visual-only bodies that :meth:`sync_visuals` keeps on the robot."""
        cid = self._client
        z_floor = -_ROBOT_FRAME_Z_M  # the floor, in the robot body's frame
        top_obj = os.path.join(self._mesh_dir, "robot_top.obj")
        gripper_obj = os.path.join(self._mesh_dir, "robot_gripper.obj")
        if not os.path.exists(gripper_obj):
            _write_obj(
                top_obj,
                _prism_faces(_HULL, z_floor + ROBOT_TOP_BOTTOM_M, z_floor + ROBOT_BODY_HEIGHT_M),
            )
            _write_obj(gripper_obj, _gripper_faces(z_floor))
        (_, _), (back_x, back_y), (front_x, _) = ROBOT_HULL_XY_M[:3]
        tread = [(front_x - back_x) / 2.0, ROBOT_TREAD_WIDTH_M / 2.0, ROBOT_TREAD_HEIGHT_M / 2.0]
        tread_x = (front_x + back_x) / 2.0
        tread_y = -back_y - ROBOT_TREAD_WIDTH_M / 2.0
        tread_z = z_floor + ROBOT_TREAD_HEIGHT_M / 2.0
        top = p.createVisualShape(
            p.GEOM_MESH, fileName=top_obj, rgbaColor=[*ROBOT_TOP_RGB, 1.0], physicsClientId=cid
        )
        treads = p.createVisualShapeArray(
            shapeTypes=[p.GEOM_BOX, p.GEOM_BOX],
            halfExtents=[tread, tread],
            rgbaColors=[[*TREAD_RGB, 1.0], [*TREAD_RGB, 1.0]],
            visualFramePositions=[[tread_x, tread_y, tread_z], [tread_x, -tread_y, tread_z]],
            physicsClientId=cid,
        )
        gripper = p.createVisualShape(
            p.GEOM_MESH, fileName=gripper_obj, rgbaColor=[*GRIPPER_RGB, 1.0], physicsClientId=cid
        )
        return top, treads, gripper

    def _build_robots(self, poses: np.ndarray) -> list[int]:
        """Create the robots: one rigid body each, with a compound collision shape.

        The compound has two layers.  The lower one (6 to 16 cm above the
        floor) holds the hull, the shoulders and the 10 arc boxes that pucks
        meet.  The upper *bow layer*, above the pucks' tall capsules, holds a
        copy of the hull and a solid disc filling the gripper, so that robots
        meet robots and walls with their bows, as in the original: grippers
        cannot hook into each other or into hulls (a 6 mm arc would tunnel
        through another in one physics step), and two robots carrying pucks
        head-on meet bow to bow before the pucks touch.
        """
        cid = self._client
        if self._n_robots == 0:
            return []
        boxes = _robot_collision_boxes()
        hull = _offset_convex_polygon(_HULL, _MESH_MARGIN_M)
        low_obj = os.path.join(self._mesh_dir, "robot_hull_low.obj")
        high_obj = os.path.join(self._mesh_dir, "robot_hull_high.obj")
        frame_z = _ROBOT_FRAME_Z_M
        if not os.path.exists(low_obj):
            _write_obj(
                low_obj,
                _prism_faces(hull, _ROBOT_BOX_BOTTOM_M - frame_z, _ROBOT_BOX_TOP_M - frame_z),
            )
            _write_obj(high_obj, _prism_faces(hull, _BOW_BOTTOM_M - frame_z, _BOW_TOP_M - frame_z))
        half_z = (_ROBOT_BOX_TOP_M - _ROBOT_BOX_BOTTOM_M) / 2.0
        box_z = (_ROBOT_BOX_TOP_M + _ROBOT_BOX_BOTTOM_M) / 2.0 - frame_z
        bow_z = (_BOW_TOP_M + _BOW_BOTTOM_M) / 2.0 - frame_z
        n = len(boxes)
        shape_types = [p.GEOM_MESH, p.GEOM_MESH] + [p.GEOM_BOX] * n + [p.GEOM_CYLINDER]
        if len(shape_types) > _MAX_COMPOUND_CHILDREN:  # pragma: no cover - a bad geometry edit
            raise RuntimeError(
                f"a robot needs {len(shape_types)} collision shapes; pybullet keeps 16"
            )
        zero = [0.0, 0.0, 0.0]
        identity = [0.0, 0.0, 0.0, 1.0]
        collision = p.createCollisionShapeArray(
            shapeTypes=shape_types,
            fileNames=[low_obj, high_obj] + [""] * (n + 1),
            meshScales=[[1.0, 1.0, 1.0]] * (n + 3),
            halfExtents=[zero, zero] + [[hx, hy, half_z] for (hx, hy), _, _ in boxes] + [zero],
            radii=[0.0] * (n + 2) + [GRIPPER_OUTER_RADIUS_M],
            lengths=[0.0] * (n + 2) + [_BOW_TOP_M - _BOW_BOTTOM_M],
            collisionFramePositions=[zero, zero]
            + [[float(c[0]), float(c[1]), box_z] for _, c, _ in boxes]
            + [[GRIPPER_CENTRE_XY_M[0], GRIPPER_CENTRE_XY_M[1], bow_z]],
            collisionFrameOrientations=[identity, identity]
            + [list(_yaw_quat(yaw)) for _, _, yaw in boxes]
            + [identity],
            physicsClientId=cid,
        )
        visual, treads, gripper = self._robot_visuals()
        self._part_visuals = (treads, gripper)
        ids = []
        for pose in poses:
            body = p.createMultiBody(
                baseMass=ROBOT_MASS_KG,
                baseCollisionShapeIndex=collision,
                baseVisualShapeIndex=visual,
                # createMultiBody places the link frame (the camera origin); reset
                # and get calls use the centre of mass (see _teleport_robot).
                basePosition=[float(pose[0]), float(pose[1]), _ROBOT_FRAME_Z_M],
                baseOrientation=_yaw_quat(float(pose[2])),
                baseInertialFramePosition=[ROBOT_COM_XY_M[0], ROBOT_COM_XY_M[1], 0.0],
                useMaximalCoordinates=True,
                physicsClientId=cid,
            )
            p.changeDynamics(
                body,
                -1,
                mass=ROBOT_MASS_KG,  # see _build_pucks
                localInertiaDiagonal=[0.0, 0.0, ROBOT_INERTIA_KG_M2],
                activationState=p.ACTIVATION_STATE_DISABLE_SLEEPING,
                **_MOVING_BODY_DYNAMICS,
                physicsClientId=cid,
            )
            ids.append(body)
        return ids

    # ------------------------------------------------------------------ #
    # Placement
    # ------------------------------------------------------------------ #
    def _puck_capacity(self, area_share: float) -> int:
        """Conservative number of pucks that random placement fits in a share of the arena."""
        inset = PUCK_RADIUS_M + PLACEMENT_MARGIN_M
        area = area_share * _rounded_square_area(
            max(self._half_m - inset, 0.0), max(self._corner_m - inset, 0.0)
        )
        grow = PUCK_RADIUS_M + PLACEMENT_MARGIN_M
        robot_area = _FOOTPRINT_AREA_M2 + _FOOTPRINT_PERIMETER_M * grow + math.pi * grow**2
        area -= self._n_robots * robot_area
        per_puck = math.pi * (PUCK_RADIUS_M + PLACEMENT_MARGIN_M / 2.0) ** 2
        return max(int(PACKING_FRACTION * area / per_puck), 0)

    def _robot_capacity(self) -> int:
        """Conservative number of robots that random placement fits in the arena."""
        inset = _BOUND_RADIUS_M + PLACEMENT_MARGIN_M
        if self._half_m <= inset:
            return 0
        area = _rounded_square_area(self._half_m - inset, max(self._corner_m - inset, 0.0))
        per_robot = math.pi * (_BOUND_RADIUS_M + PLACEMENT_MARGIN_M / 2.0) ** 2
        return int(PACKING_FRACTION * area / per_robot)

    def _check_capacity(self) -> None:
        if self._n_robots > 0:
            fit = self._robot_capacity()
            if self._n_robots > fit:
                raise ValueError(
                    f"n_robots={self._n_robots} is too many to place in an arena of "
                    f"arena_scale={self._scale:g}: at most {fit} robots fit"
                )
        if self._n_pucks == 0:
            return
        if self._modified:
            left = pucks_per_colour(self._n_pucks, self._n_colours)[0]
            right = self._n_pucks - left
            fit = self._puck_capacity(0.5)
            if max(left, right) > fit:
                side = "x < 0 (colour 0)" if left >= right else "x > 0 (colours 1 and up)"
                raise ValueError(
                    f"n_pucks={self._n_pucks} is too many to place with "
                    f"modified_puck_placement: {max(left, right)} pucks go in {side}, where at "
                    f"most {fit} fit with arena_scale={self._scale:g} and n_robots={self._n_robots}"
                )
        else:
            fit = self._puck_capacity(1.0)
            if self._n_pucks > fit:
                raise ValueError(
                    f"n_pucks={self._n_pucks} is too many to place: at most {fit} pucks fit "
                    f"in an arena of arena_scale={self._scale:g} with n_robots={self._n_robots}"
                )

    def _uniform_points(self, rng: np.random.Generator, n: int, x_side: int = 0) -> np.ndarray:
        """``n`` points uniform in the arena's bounding square, or in its half ``x_side``."""
        h = self._half_m
        x_lo, x_hi = {0: (-h, h), -1: (-h, 0.0), 1: (0.0, h)}[x_side]
        return np.column_stack([rng.uniform(x_lo, x_hi, n), rng.uniform(-h, h, n)])

    def _robot_outline_inside(self, poses: np.ndarray) -> np.ndarray:
        """True for poses ``(M, 3)`` whose whole robot outline is inside the arena."""
        verts = poses[:, None, :2] + _rotate(_OUTLINE_VERTICES[None], poses[:, None, 2])
        sdf = rounded_square_sdf(
            verts.reshape(-1, 2), half_width_m=self._half_m, corner_radius_m=self._corner_m
        ).reshape(len(poses), -1)
        return np.all(sdf <= -PLACEMENT_MARGIN_M, axis=1)

    def _robot_spots_ok(self, cand: np.ndarray, placed: np.ndarray, *, spaced: bool) -> np.ndarray:
        sdf = rounded_square_sdf(
            cand[:, :2], half_width_m=self._half_m, corner_radius_m=self._corner_m
        )
        ok = (sdf <= -ROBOT_WALL_CLEARANCE_M) & self._robot_outline_inside(cand)
        if placed.shape[0]:
            cb = cand[:, :2] + _rotate(_BOUND_CENTRE, cand[:, 2])
            pb = placed[:, :2] + _rotate(_BOUND_CENTRE, placed[:, 2])
            d = np.hypot(*np.moveaxis(cb[:, None, :] - pb[None, :, :], -1, 0))
            ok &= np.all(d >= 2.0 * _BOUND_RADIUS_M + PLACEMENT_MARGIN_M, axis=1)
            if spaced:
                d0 = np.hypot(*np.moveaxis(cand[:, None, :2] - placed[None, :, :2], -1, 0))
                ok &= np.all(d0 >= ROBOT_SPACING_M, axis=1)
        return ok

    def _place_robots(self, rng: np.random.Generator) -> np.ndarray:
        placed = np.zeros((0, 3))
        batch = 64
        for k in range(self._n_robots):
            tries = 0
            chosen = None
            spaced = True
            while tries < MAX_PLACEMENT_TRIES:
                cand = np.column_stack(
                    [self._uniform_points(rng, batch), rng.uniform(0.0, 2.0 * math.pi, batch)]
                )
                spaced = tries < ROBOT_SPACING_TRIES
                if spaced:
                    cand = cand[: ROBOT_SPACING_TRIES - tries]
                ok = self._robot_spots_ok(cand, placed, spaced=spaced)
                tries += len(cand)
                if np.any(ok):
                    chosen = cand[int(np.argmax(ok))]
                    break
            if chosen is None:
                raise ValueError(
                    f"could not place robot {k} of n_robots={self._n_robots} in an arena of "
                    f"arena_scale={self._scale:g} after {MAX_PLACEMENT_TRIES} tries; "
                    f"use fewer robots or a larger arena"
                )
            if not spaced:
                logger.info(
                    "robot %d placed closer than %.2f m to another robot after %d tries",
                    k,
                    ROBOT_SPACING_M,
                    ROBOT_SPACING_TRIES,
                )
            placed = np.vstack([placed, chosen])
        return placed

    def _puck_spots_ok(
        self, cand: np.ndarray, pucks: np.ndarray, robot_poses: np.ndarray
    ) -> np.ndarray:
        sdf = rounded_square_sdf(cand, half_width_m=self._half_m, corner_radius_m=self._corner_m)
        ok = sdf <= -(PUCK_RADIUS_M + PLACEMENT_MARGIN_M)
        if pucks.shape[0]:
            dx = cand[:, None, 0] - pucks[None, :, 0]
            dy = cand[:, None, 1] - pucks[None, :, 1]
            ok &= np.all(dx * dx + dy * dy >= (PUCK_SPACING_M + PLACEMENT_MARGIN_M) ** 2, axis=1)
        return ok & (_robot_clearance(cand, robot_poses) >= PUCK_RADIUS_M + PLACEMENT_MARGIN_M)

    def _free_puck_spot(
        self, rng: np.random.Generator, pucks: np.ndarray, robot_poses: np.ndarray, x_side: int
    ) -> np.ndarray | None:
        """A uniform random spot where a puck touches nothing, or None if none was found."""
        batch = 128
        for _ in range(MAX_PLACEMENT_TRIES // batch):
            cand = self._uniform_points(rng, batch, x_side)
            ok = self._puck_spots_ok(cand, pucks, robot_poses)
            if np.any(ok):
                return cand[int(np.argmax(ok))]
        return None

    def _puck_side(self, k: int) -> int:
        """Half of the arena (-1: x < 0, 1: x > 0, 0: any) where puck ``k`` is placed."""
        if not self._modified:
            return 0
        return -1 if self._colours[k] == 0 else 1

    def _place_pucks(self, rng: np.random.Generator, robot_poses: np.ndarray) -> np.ndarray:
        placed = np.zeros((self._n_pucks, 2))
        for k in range(self._n_pucks):
            spot = self._free_puck_spot(rng, placed[:k], robot_poses, self._puck_side(k))
            if spot is None:
                raise ValueError(
                    f"could not place puck {k} of n_pucks={self._n_pucks} in an arena of "
                    f"arena_scale={self._scale:g} with n_robots={self._n_robots}; "
                    f"use fewer pucks or a larger arena"
                )
            placed[k] = spot
        return placed

    # ------------------------------------------------------------------ #
    # Commands and stepping
    # ------------------------------------------------------------------ #
    def _check_robot_id(self, robot_id: int) -> int:
        if isinstance(robot_id, bool) or not isinstance(robot_id, int | np.integer):
            raise ValueError(f"robot_id must be an integer, got {robot_id!r}")
        if not 0 <= robot_id < self._n_robots:
            raise ValueError(f"robot_id must be in 0..{self._n_robots - 1}, got {robot_id}")
        return int(robot_id)

    def set_command(self, robot_id: int, forward: float, turn_rad: float) -> None:
        """Set the movement command that a robot executes from the next control step on.

        The command stays in force until it is replaced.  The robot then
        approaches the speeds of :func:`command_velocities` with the
        original's first-order lag (97.7 % within one control step).

        Parameters
        ----------
        robot_id : int
            Robot index, ``0 <= robot_id < n_robots``.
        forward : float
            Forward drive in [-1, 1].
        turn_rad : float
            Desired turn, radians, counter-clockwise positive.
        """
        self._require_open()
        k = self._check_robot_id(robot_id)
        self._speed_m_s[k], self._rate_rad_s[k] = command_velocities(
            float(forward), float(turn_rad)
        )
        self._drives_stale = True

    def set_commands(self, commands: Sequence[tuple[float, float]]) -> None:
        """Set every robot's command at once, as :meth:`set_command` does for one.

        Parameters
        ----------
        commands : sequence of (forward, turn_rad)
            One pair per robot, in robot order.  Nothing is set if any is invalid.
        """
        self._require_open()
        if len(commands) != self._n_robots:
            raise ValueError(f"commands must have {self._n_robots} entries, got {len(commands)}")
        speeds, rates = [], []
        for forward, turn_rad in commands:
            v, w = command_velocities(float(forward), float(turn_rad))
            speeds.append(v)
            rates.append(w)
        self._speed_m_s, self._rate_rad_s = speeds, rates
        self._drives_stale = True

    def _update_drives(self) -> None:
        """Prepare the pybullet calls that drive the robots in every physics step.

        A robot's force along its heading and its yaw torque are applied as
        one force (``LINK_FRAME``) at a point ``torque / force`` to the right
        of the heading line through the centre of mass, which has the same
        moment: one pybullet call per robot and physics step instead of two.
        A robot that only turns gets the torque alone, a stopped robot nothing.
        """
        self._forces: list[tuple[int, tuple[float, float, float], tuple[float, float, float]]] = []
        self._torques: list[tuple[int, tuple[float, float, float]]] = []
        for body, v, w in zip(
            self._body_ids.robots, self._speed_m_s, self._rate_rad_s, strict=True
        ):
            force = v * self._force_per_speed
            torque = w * self._torque_per_rate
            if force != 0.0:
                self._forces.append((body, (force, 0.0, 0.0), (0.0, -torque / force, 0.0)))
            elif torque != 0.0:
                self._torques.append((body, (0.0, 0.0, torque)))
        self._drives_stale = False

    def step_control(self) -> None:
        """Advance the world by one control step and enforce the invariants.

        Runs ``physics_steps_per_control_step`` physics steps; before each,
        every robot gets the force along its heading and the yaw torque of
        its command.  Afterwards the state is read back and checked.  Every
        fault is counted in :attr:`faults`, logged as a warning and corrected:

        - a puck or robot outside the arena (a robot whose centre of mass or
          gripper centre is beyond the wall) is moved to a random free spot;
        - a puck or robot tilted past 5 degrees, or more than 5 mm off its
          resting height, is set upright on the floor;
        - two pucks that overlap by more than 2 mm are pushed apart.

        A puck or robot whose height has only drifted, by 0.5 to 5 mm, is put
        back on its height with its vertical speed zeroed; that is not a fault
        (see :attr:`height_holds`).
        """
        self._require_open()
        cid = self._client
        apply_force = p.applyExternalForce
        apply_torque = p.applyExternalTorque
        step = p.stepSimulation
        link_frame = p.LINK_FRAME
        world_frame = p.WORLD_FRAME
        if self._drives_stale:
            self._update_drives()
        forces, torques = self._forces, self._torques
        t0 = time.perf_counter()
        # Positional arguments: pybullet parses keywords several times slower.
        for _ in range(self._substeps):
            for body, force, position in forces:
                apply_force(body, -1, force, position, link_frame, cid)
            for body, torque in torques:
                apply_torque(body, -1, torque, world_frame, cid)
            step(cid)
        self.bullet_seconds += time.perf_counter() - t0
        self._step_count += 1
        self._read_state()
        if self._any_fault():
            self._correct_faults()

    def enforce_invariants(self) -> FaultCounts:
        """Check the invariants now, and count, log and correct every fault found.

        :meth:`step_control` does this after every control step.  Call it after
        moving bodies by hand (:meth:`set_puck_positions_m`,
        :meth:`set_robot_poses`) to have the result checked at once.

        Returns
        -------
        FaultCounts
            The faults found by this check alone (they are also added to
            :attr:`faults`).
        """
        self._require_open()
        before = self.faults
        self._read_state()
        if self._any_fault():
            self._correct_faults()
        after = self.faults
        return FaultCounts(
            escapes=after.escapes - before.escapes,
            flips=after.flips - before.flips,
            overlaps=after.overlaps - before.overlaps,
        )

    # ------------------------------------------------------------------ #
    # State
    # ------------------------------------------------------------------ #
    def _read_state(self, *, exact: bool = False) -> None:
        """Read every puck's and robot's position and orientation, in one pass.

        Robots are read with ``getBasePositionAndOrientation``, pucks (unless
        ``exact``) with ``getAABB``, which costs a third as much (pybullet
        copies a 30 kB state record for every state request): the centre of a
        capsule's bounding box is its centre, to rounding, and the box of an
        upright capsule is ``2 (r + L/2)`` high and at most ``2 sqrt(2) r``
        wide and deep, which the box of no capsule tilted by more than about
        1e-7 rad is (:func:`_tilted_capsules`).  A puck whose box is
        not upright is read exactly; the others are recorded upright and at
        yaw 0 (pucks are round; :meth:`_correct_faults` reads their yaw).
        """
        cid = self._client
        get = p.getBasePositionAndOrientation
        n = self._n_pucks
        values: list[float] = []
        extend = values.extend
        pucks = self._body_ids.pucks
        if exact:
            for body in pucks:
                position, orientation = get(body, cid)
                extend(position)
                extend(orientation)
        else:
            aabb = p.getAABB
            for body in pucks:
                low, high = aabb(body, -1, cid)
                extend(low)
                extend(high)
        for body in self._body_ids.robots:
            position, orientation = get(body, cid)
            extend(position)
            extend(orientation)
        raw = np.array(values)
        # Whether every puck's orientation is known to be exactly upright (then the
        # fault check need not look at it).
        self._pucks_upright = False
        if exact:
            state = raw.reshape(n + self._n_robots, 7)
        else:
            centre_size = raw[: 6 * n].reshape(n, 6) @ _BOX_TO_CENTRE_SIZE
            state = self._upright_state.copy()
            state[:n, :3] = centre_size[:, :3]
            state[n:] = raw[6 * n :].reshape(self._n_robots, 7)
            tilted = _tilted_capsules(centre_size[:, 3:])
            self._pucks_upright = not tilted
            for k in tilted:
                position, orientation = get(pucks[k], cid)
                state[k] = (*position, *orientation)
        self._state = state
        self._puck_state = state[:n]
        self._robot_state = state[n:]

    def puck_positions_m(self) -> np.ndarray:
        """Puck centres in the arena frame.

        Returns
        -------
        (n_pucks, 2) float64
            A new array; x and y in metres.
        """
        self._require_open()
        return self._puck_state[:, :2].copy()

    def puck_tilts_rad(self) -> np.ndarray:
        """Angle of each puck's axis from the vertical, radians: (n_pucks,) float64."""
        self._require_open()
        return _quat_tilt(self._puck_state[:, 3:7])

    def puck_lifts_m(self) -> np.ndarray:
        """Height of each puck above its resting height on the floor: (n_pucks,) float64."""
        self._require_open()
        return self._puck_state[:, 2] - _PUCK_PROXY_Z_M

    @property
    def puck_colours(self) -> np.ndarray:
        """(n_pucks,) int64, read-only: the colour index (0..n_colours-1) of each puck."""
        return self._colours

    def robot_poses(self) -> np.ndarray:
        """Robot poses in the arena frame.

        Returns
        -------
        (n_robots, 3) float64
            ``(x, y, theta)`` of each robot-frame origin (the point on the
            floor below the camera) and its heading in ``(-pi, pi]``; metres
            and radians.
        """
        return np.array(self.robot_pose_rows(), dtype=np.float64).reshape(-1, 3)

    def robot_pose_rows(self) -> list[tuple[float, float, float]]:
        """:meth:`robot_poses` as a list of ``(x, y, theta)`` tuples (for a few robots,
        cheaper to build and to read than an array)."""
        self._require_open()
        # A few robots: plain Python, with numpy's arctan2 (as _quat_yaw; its results
        # differ from math.atan2's in the last bit) and math's cos and sin (the same
        # as numpy's).
        rows = self._robot_state.tolist()
        theta = np.arctan2(
            [2.0 * (w * z + x * y) for *_, x, y, z, w in rows],
            [1.0 - 2.0 * (y * y + z * z) for *_, x, y, z, w in rows],
        ).tolist()
        cx, cy = _CAMERA_FROM_COM_XY
        poses = []
        for (px, py, *_), th in zip(rows, theta, strict=True):
            c, s = math.cos(th), math.sin(th)
            poses.append((px + (c * cx - s * cy), py + (s * cx + c * cy), th))
        return poses

    def robot_tilts_rad(self) -> np.ndarray:
        """Angle of each robot's z axis from the vertical, radians: (n_robots,) float64."""
        self._require_open()
        return _quat_tilt(self._robot_state[:, 3:7])

    @property
    def faults(self) -> FaultCounts:
        """Invariant faults found (and corrected) since the last reset."""
        return FaultCounts(escapes=self._escapes, flips=self._flips, overlaps=self._overlaps)

    @property
    def height_holds(self) -> int:
        """How often a puck or robot drifted more than 0.5 mm off its height and was
        put back on it since the last reset (not a fault; see :meth:`step_control`)."""
        return self._height_holds

    def body_ids(self) -> BodyIds:
        """pybullet body ids of the robots, pucks, walls and floor (see :class:`BodyIds`)."""
        self._require_open()
        return self._body_ids

    @property
    def client_id(self) -> int:
        """The pybullet ``physicsClientId`` of this world (-1 once closed)."""
        return self._client

    @property
    def n_robots(self) -> int:
        """Number of robots."""
        return self._n_robots

    @property
    def n_pucks(self) -> int:
        """Number of pucks."""
        return self._n_pucks

    @property
    def n_colours(self) -> int:
        """Number of puck colours."""
        return self._n_colours

    @property
    def arena_scale(self) -> float:
        """Factor on the arena's width and corner radius."""
        return self._scale

    @property
    def arena_half_width_m(self) -> float:
        """Half the inner width of the arena (0.935 m times the scale)."""
        return self._half_m

    @property
    def arena_corner_radius_m(self) -> float:
        """Radius of the arena's rounded corners (0.155 m times the scale)."""
        return self._corner_m

    @property
    def visuals(self) -> bool:
        """Whether the visual-only bodies (puck dots, robot treads and grippers) exist."""
        return self._visuals

    @property
    def modified_puck_placement(self) -> bool:
        """Whether colour 0 is placed in ``x < 0`` and the others in ``x > 0``."""
        return self._modified

    @property
    def seed(self) -> int:
        """Seed of the last reset."""
        return self._seed

    @property
    def step_count(self) -> int:
        """Control steps since the last reset."""
        return self._step_count

    @property
    def physics_dt_s(self) -> float:
        """Physics time step, seconds."""
        return self._dt_s

    @property
    def physics_steps_per_control_step(self) -> int:
        """Physics steps per control step."""
        return self._substeps

    def inside_arena(self, points_m: np.ndarray, *, clearance_m: float = 0.0) -> np.ndarray:
        """True for points at least ``clearance_m`` inside the arena's walls.

        Parameters
        ----------
        points_m : (N, 2) float
            Points in the arena frame.
        clearance_m : float
            Required distance from the wall, >= 0.

        Returns
        -------
        (N,) bool
        """
        if not (math.isfinite(clearance_m) and clearance_m >= 0.0):
            raise ValueError(f"clearance_m must be >= 0, got {clearance_m}")
        pts = np.asarray(points_m, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise ValueError(f"points_m must have shape (N, 2), got {pts.shape}")
        sdf = rounded_square_sdf(pts, half_width_m=self._half_m, corner_radius_m=self._corner_m)
        return sdf <= -clearance_m

    # ------------------------------------------------------------------ #
    # Moving bodies (disturbances, calibration layouts, corrections)
    # ------------------------------------------------------------------ #
    def _teleport_puck(self, k: int, xy, yaw: float = 0.0) -> None:
        cid = self._client
        body = self._body_ids.pucks[k]
        p.resetBasePositionAndOrientation(
            body, [float(xy[0]), float(xy[1]), _PUCK_PROXY_Z_M], _yaw_quat(yaw), physicsClientId=cid
        )
        p.resetBaseVelocity(body, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], physicsClientId=cid)

    def _teleport_robot(self, k: int, pose) -> None:
        cid = self._client
        body = self._body_ids.robots[k]
        pose = np.asarray(pose, dtype=np.float64)
        com = _camera_to_com(pose)
        p.resetBasePositionAndOrientation(
            body,
            [float(com[0]), float(com[1]), _ROBOT_FRAME_Z_M],
            _yaw_quat(float(pose[2])),
            physicsClientId=cid,
        )
        p.resetBaseVelocity(body, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], physicsClientId=cid)

    @staticmethod
    def _check_indices(indices, count: int) -> np.ndarray:
        idx = np.arange(count) if indices is None else np.asarray(indices)
        if idx.ndim != 1 or (idx.size and not np.issubdtype(idx.dtype, np.integer)):
            raise ValueError("indices must be a 1-D sequence of integers")
        if idx.size and (idx.min() < 0 or idx.max() >= count):
            raise ValueError(f"indices must lie in 0..{count - 1}, got {idx.tolist()}")
        if len(np.unique(idx)) != len(idx):
            raise ValueError(f"indices must not repeat, got {idx.tolist()}")
        return idx

    def set_puck_positions_m(
        self, positions_m: np.ndarray, *, indices: Sequence[int] | np.ndarray | None = None
    ) -> None:
        """Move pucks to new positions, at rest and upright (e.g. for a disturbance).

        Nothing checks that the new positions are free; :meth:`enforce_invariants`
        counts and separates overlapping pucks (and the physics pushes them
        apart during the next control step).

        Parameters
        ----------
        positions_m : (M, 2) float
            New centres in the arena frame, each with the puck clear of the walls.
        indices : sequence of int, optional
            The pucks to move (default: all, in order).
        """
        self._require_open()
        idx = self._check_indices(indices, self._n_pucks)
        pos = np.asarray(positions_m, dtype=np.float64)
        if pos.shape != (len(idx), 2):
            raise ValueError(f"positions_m must have shape ({len(idx)}, 2), got {pos.shape}")
        if not np.all(np.isfinite(pos)):
            raise ValueError("positions_m must be finite")
        bad = ~self.inside_arena(pos, clearance_m=PUCK_RADIUS_M * (1.0 - 1e-9))
        if np.any(bad):
            raise ValueError(
                f"positions_m must keep each puck inside the arena, its centre at least "
                f"{PUCK_RADIUS_M} m from the wall; rows {np.flatnonzero(bad).tolist()} do not"
            )
        for k, xy in zip(idx.tolist(), pos, strict=True):
            self._teleport_puck(k, xy)
        self._read_state()

    def set_robot_poses(self, poses: np.ndarray, *, indices: Sequence[int] | None = None) -> None:
        """Move robots to new poses, at rest (e.g. to lay out a calibration scene).

        Parameters
        ----------
        poses : (M, 3) float
            ``(x, y, theta)`` of each robot-frame origin, arena frame; each
            robot's outline must lie inside the arena.
        indices : sequence of int, optional
            The robots to move (default: all, in order).
        """
        self._require_open()
        idx = self._check_indices(indices, self._n_robots)
        arr = np.asarray(poses, dtype=np.float64)
        if arr.shape != (len(idx), 3):
            raise ValueError(f"poses must have shape ({len(idx)}, 3), got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError("poses must be finite")
        bad = ~self._robot_outline_inside(arr) if len(arr) else np.zeros(0, dtype=bool)
        if np.any(bad):
            raise ValueError(
                f"poses must keep each robot inside the arena; rows "
                f"{np.flatnonzero(bad).tolist()} put part of a robot in or beyond the wall"
            )
        for k, pose in zip(idx.tolist(), arr, strict=True):
            self._teleport_robot(k, pose)
        self._read_state()

    def relocate_pucks_randomly(self, indices: Sequence[int], rng: np.random.Generator) -> None:
        """Move pucks to random free spots, like the original's random re-placement.

        The pucks move one after another, each to a uniform random spot where
        it touches no wall, no other puck and no robot (the placement rules of
        REFERENCE section 1, keeping the colour halves of
        ``modified_puck_placement``).

        Parameters
        ----------
        indices : sequence of int
            The pucks to move.
        rng : numpy.random.Generator
            Source of the random spots.
        """
        self._require_open()
        idx = self._check_indices(indices, self._n_pucks)
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        poses = self.robot_poses()
        keep = np.ones(self._n_pucks, dtype=bool)
        keep[idx] = False
        fixed = self._puck_state[keep, :2]
        for k in idx.tolist():
            spot = self._free_puck_spot(rng, fixed, poses, self._puck_side(k))
            if spot is None:
                raise RuntimeError(f"no free spot found for puck {k}: the arena is too full")
            self._teleport_puck(k, spot)
            fixed = np.vstack([fixed, spot])
        self._read_state()

    # ------------------------------------------------------------------ #
    # Invariants
    # ------------------------------------------------------------------ #
    def _any_fault(self) -> bool:
        """Cheap check of all invariants on the state just read.

        A few whole-array numpy operations on the pucks, and plain Python on
        the few robots; the exact, per-body tests run only when this finds
        something.
        """
        core = self._half_m - self._corner_m
        corner2 = self._corner_m**2
        if self._n_pucks:
            pucks = self._puck_state
            if not self._pucks_upright:
                quat_xy = pucks[:, 3:5]
                if (quat_xy * quat_xy).sum(axis=1).max() > _COS_MAX_TILT_HALF:
                    return True
            if np.abs(pucks[:, 2] - _PUCK_PROXY_Z_M).max() > _HOLD_Z_M:
                return True  # a flip, or only a drift to hold (_fix_flips)
            beyond = np.abs(pucks[:, :2]) - core
            np.maximum(beyond, 0.0, out=beyond)
            if (beyond * beyond).sum(axis=1).max() > corner2:
                return True
            if self._n_pucks > 1:
                x, y = pucks[:, 0], pucks[:, 1]
                d2 = x[:, None] - x[None, :]
                d2 *= d2
                dy = y[:, None] - y[None, :]
                dy *= dy
                d2 += dy
                d2 += self._self_pairs
                if d2.min() < self._overlap_limit2:
                    return True
        reach = _GRIPPER_REACH_M
        for x, y, z, qx, qy, qz, qw in self._robot_state.tolist():
            if qx * qx + qy * qy > _COS_MAX_TILT_HALF:
                return True
            if abs(z - _ROBOT_FRAME_Z_M) > _HOLD_Z_M:
                return True
            # The centre of mass, and the gripper centre (yaw quaternion: cos = 1 - 2
            # qz^2, sin = 2 qz qw).
            grip = (x + (reach - 2.0 * reach * qz * qz), y + 2.0 * reach * qz * qw)
            for px, py in ((x, y), grip):
                bx = max(abs(px) - core, 0.0)
                by = max(abs(py) - core, 0.0)
                if bx * bx + by * by > corner2:
                    return True
        return False

    def _correct_faults(self) -> None:
        """Count, log and correct every fault in the state just read, then re-read it."""
        self._read_state(exact=True)  # with the pucks' yaw, which corrections keep
        self._fix_flips()
        self._fix_escapes()
        self._fix_overlaps()
        self._read_state()

    def _fix_flips(self) -> None:
        cid = self._client
        groups = (
            ("puck", self._body_ids.pucks, self._puck_state, _PUCK_PROXY_Z_M),
            ("robot", self._body_ids.robots, self._robot_state, _ROBOT_FRAME_Z_M),
        )
        for kind, bodies, state, rest_z in groups:
            if not bodies:
                continue
            tilt = _quat_tilt(state[:, 3:7])
            lift = state[:, 2] - rest_z
            flipped = (tilt > MAX_TILT_RAD) | (np.abs(lift) > MAX_LIFT_M)
            held = ~flipped & (np.abs(lift) > _HOLD_Z_M)
            for k in np.flatnonzero(flipped | held).tolist():
                if flipped[k]:
                    self._flips += 1
                    logger.warning(
                        "step %d: %s %d flipped (tilt %.2f deg, %.4f m off the floor); set upright",
                        self._step_count,
                        kind,
                        k,
                        math.degrees(float(tilt[k])),
                        lift[k],
                    )
                    orientation = _yaw_quat(float(_quat_yaw(state[k, 3:7])))
                    linear, angular = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
                else:
                    self._height_holds += 1
                    logger.debug(
                        "step %d: %s %d drifted %.5f m off its height; put back",
                        self._step_count,
                        kind,
                        k,
                        lift[k],
                    )
                    orientation = tuple(state[k, 3:7].tolist())
                    # Read the speed first: resetting the position zeroes it.
                    (vx, vy, _), angular = p.getBaseVelocity(bodies[k], physicsClientId=cid)
                    linear = (vx, vy, 0.0)
                p.resetBasePositionAndOrientation(
                    bodies[k],
                    [float(state[k, 0]), float(state[k, 1]), rest_z],
                    orientation,
                    physicsClientId=cid,
                )
                p.resetBaseVelocity(bodies[k], linear, angular, physicsClientId=cid)
                state[k, 2] = rest_z
                state[k, 3:7] = orientation

    def _fix_escapes(self) -> None:
        core = self._half_m - self._corner_m
        if self._n_pucks:
            puck_xy = self._puck_state[:, :2]
            for k in np.flatnonzero(
                _outside_rounded_square(puck_xy, core, self._corner_m)
            ).tolist():
                self._escapes += 1
                old = puck_xy[k].copy()
                others = np.delete(puck_xy, k, axis=0)
                spot = self._free_puck_spot(
                    self._fault_rng, others, self.robot_poses(), self._puck_side(k)
                )
                if spot is None:  # pragma: no cover - only in an arena packed full
                    spot = _push_inside(old, PUCK_RADIUS_M, self._half_m, self._corner_m)[0]
                self._teleport_puck(k, spot)
                puck_xy[k] = spot
                logger.warning(
                    "step %d: puck %d escaped the arena at (%.4f, %.4f) m; moved to (%.4f, %.4f) m",
                    self._step_count,
                    k,
                    old[0],
                    old[1],
                    spot[0],
                    spot[1],
                )
        if self._n_robots:
            poses = self.robot_poses()
            com = self._robot_state[:, :2]
            grip = poses[:, :2] + _rotate(_GRIPPER_CENTRE, poses[:, 2])
            out = _outside_rounded_square(com, core, self._corner_m) | _outside_rounded_square(
                grip, core, self._corner_m
            )
            for k in np.flatnonzero(out).tolist():
                self._escapes += 1
                new_pose = self._free_robot_pose(k, poses)
                self._teleport_robot(k, new_pose)
                logger.warning(
                    "step %d: robot %d escaped the arena at (%.4f, %.4f) m; "
                    "moved to (%.4f, %.4f) m",
                    self._step_count,
                    k,
                    poses[k, 0],
                    poses[k, 1],
                    new_pose[0],
                    new_pose[1],
                )
                poses[k] = new_pose

    def _free_robot_pose(self, k: int, poses: np.ndarray) -> np.ndarray:
        """A random pose for robot ``k``, keeping its heading, clear of walls, robots and pucks."""
        others = np.delete(poses, k, axis=0)
        pucks = self._puck_state[:, :2]
        batch = 64
        for _ in range(MAX_PLACEMENT_TRIES // batch):
            cand = np.column_stack(
                [self._uniform_points(self._fault_rng, batch), np.full(batch, poses[k, 2])]
            )
            ok = self._robot_spots_ok(cand, others, spaced=False)
            for c in np.flatnonzero(ok).tolist():
                clear = _robot_clearance(pucks, cand[c][None]).min() if len(pucks) else np.inf
                if clear >= PUCK_RADIUS_M + PLACEMENT_MARGIN_M:
                    return cand[c]
        raise RuntimeError(f"no free spot found for robot {k}: the arena is too full")

    def _fix_overlaps(self) -> None:
        if self._n_pucks < 2:
            return
        xy = self._puck_state[:, :2]
        i_all, j_all = self._pairs
        d = np.hypot(xy[i_all, 0] - xy[j_all, 0], xy[i_all, 1] - xy[j_all, 1])
        bad = np.flatnonzero(d < PUCK_SPACING_M - MAX_PUCK_OVERLAP_M)
        if bad.size == 0:
            return
        pos = xy.copy()
        moved: set[int] = set()
        for pair in bad.tolist():
            i, j = int(i_all[pair]), int(j_all[pair])
            self._overlaps += 1
            logger.warning(
                "step %d: pucks %d and %d overlap by %.4f m; pushed apart",
                self._step_count,
                i,
                j,
                PUCK_SPACING_M - d[pair],
            )
            delta = pos[j] - pos[i]
            dist = math.hypot(delta[0], delta[1])
            if dist < 1e-9:
                angle = self._fault_rng.uniform(0.0, 2.0 * math.pi)
                direction = np.array([math.cos(angle), math.sin(angle)])
            else:
                direction = delta / dist
            push = 0.5 * (_CORRECTION_SPACING_M - dist)
            if push > 0.0:
                pos[i] -= direction * push
                pos[j] += direction * push
                moved.update((i, j))
        pos = _push_inside(pos, PUCK_RADIUS_M, self._half_m, self._corner_m)
        for k in sorted(moved):
            self._teleport_puck(k, pos[k], float(_quat_yaw(self._puck_state[k, 3:7])))


def _camera_to_com(pose: np.ndarray) -> np.ndarray:
    """World (x, y) of the centre of mass of a robot whose camera pose is ``pose``."""
    return pose[:2] + _rotate(_COM, pose[2])


def _sleep(body: int, client: int) -> None:
    """Send a static body to sleep, as Bullet's own ``addRigidBody`` does and pybullet's not.

    An awake static body has its bounding box renewed and its transform
    reported in every physics step (with 84 wall boxes, 20 per corner, 8 % of
    the physics instructions), and pairs with every sleeping puck near it.  Asleep, it
    still stops everything that moves.
    """
    p.changeDynamics(body, -1, activationState=p.ACTIVATION_STATE_SLEEP, physicsClientId=client)


def _release(client: int, mesh_dir: str) -> None:
    """Disconnect a world's pybullet client and remove its mesh files."""
    if client >= 0 and p.isConnected(physicsClientId=client):
        p.disconnect(physicsClientId=client)
    shutil.rmtree(mesh_dir, ignore_errors=True)
