"""The world's invariants: what is a fault, the cheap test, and the exact checks and fixes.

Three things must never happen in the world: a puck or robot outside the
arena (an *escape*), a puck or robot tilted past :data:`MAX_TILT_RAD` or more
than :data:`MAX_LIFT_M` off its resting height (a *flip*), and two pucks
overlapping by more than :data:`MAX_PUCK_OVERLAP_M` (an *overlap*).  The
physics is built so that they do not (``docs/design/physics.md``); these
checks make sure, and every fault is counted, logged as a warning and
corrected.  A body whose height has only drifted, by :data:`HOLD_Z_M` to
:data:`MAX_LIFT_M`, is put back on its height too; that is a *hold*, not a
fault.

After every control step the world runs :func:`any_fault`, a cheap test on
the state it has just read back, and only if that finds something does it
read the state exactly and run :func:`correct_faults`, the exact per-body
checks and their fixes.  The cheap test must therefore find everything the
exact checks would; ``tests/test_pybullet_invariants.py`` checks that against
a slow reference.

A state here is an array of rows ``(x, y, z, qx, qy, qz, qw)``: a body's
position (a robot's centre of mass) in the arena frame and its orientation
quaternion, as pybullet reports them.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pybullet as p

from platforms.pybullet_sim.arena import Arena
from platforms.pybullet_sim.bodies import (
    PUCK_REST_Z_M,
    ROBOT_REST_Z_M,
    BodyIds,
    quat_tilt,
    quat_yaw,
    teleport_puck,
    teleport_robot,
    yaw_quat,
)
from platforms.pybullet_sim.placement import PUCK_SPACING_M, free_puck_spot, free_robot_pose
from platforms.pybullet_sim.robot import GRIPPER_CENTRE, GRIPPER_REACH_M, camera_poses, rotate
from visionmap.geometry import PUCK_RADIUS_M
from visionmap.pairs import near_pairs

__all__ = [
    "HOLD_Z_M",
    "MAX_LIFT_M",
    "MAX_PUCK_OVERLAP_M",
    "MAX_TILT_RAD",
    "FaultCounts",
    "any_fault",
    "correct_faults",
]

# Reports go out under the physics world's logger name, which users see in log
# lines and by which tools and benches filter them.
logger = logging.getLogger(__name__)

MAX_TILT_RAD = math.radians(5.0)
"""A puck or robot tilted further than this has flipped."""
MAX_LIFT_M = 0.005
"""A puck or robot more than this above (or below) its resting height has also flipped."""
MAX_PUCK_OVERLAP_M = 0.002
"""Two pucks whose discs overlap by more than this are a fault."""
HOLD_Z_M = 0.0005
"""A puck or robot this far off its resting height is put back on it (a hold)."""
MIN_PUCK_DISTANCE_M = PUCK_SPACING_M - MAX_PUCK_OVERLAP_M
"""Two puck centres closer than this overlap by more than :data:`MAX_PUCK_OVERLAP_M`."""
CORRECTION_SPACING_M = 2.0 * PUCK_RADIUS_M + 0.0005
"""Distance to which overlapping pucks are pushed apart."""
MAX_TILT_QUAT_XY2 = (1.0 - math.cos(MAX_TILT_RAD)) / 2.0
"""Largest ``qx^2 + qy^2`` of a unit quaternion whose z axis is tilted by at most
:data:`MAX_TILT_RAD` (the z axis's vertical component is ``1 - 2 (qx^2 + qy^2)``)."""
ALL_PAIRS_MAX_PUCKS = 160
"""Up to this many pucks, puck pairs are tested all against all; beyond it, only
the pairs a k-d tree finds near (:func:`visionmap.pairs.near_pairs`).  Measured
on random pucks: all pairs take 11 us at 40 pucks and 70 us at 160, the tree
37 us and 65 us; at 240 pucks the (P, P) arrays leave the CPU caches and all
pairs take 0.7 ms, the tree 0.09 ms (44 ms and 1 ms at 2,560)."""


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

    def __add__(self, other: FaultCounts) -> FaultCounts:
        """Counts of both, added field by field."""
        return FaultCounts(
            escapes=self.escapes + other.escapes,
            flips=self.flips + other.flips,
            overlaps=self.overlaps + other.overlaps,
        )


# --------------------------------------------------------------------------- #
# The cheap test, after every control step
# --------------------------------------------------------------------------- #
def any_fault(
    puck_state: np.ndarray,
    robot_state: np.ndarray,
    *,
    pucks_upright: bool,
    arena: Arena,
) -> bool:
    """Whether the state may hold a fault or a height to hold, cheaply.

    A few whole-array numpy operations on the pucks (on near pairs only for
    the overlaps, :func:`_pucks_overlap`), and plain Python on the robots.  It
    tests what :func:`correct_faults` tests, in squared distances and
    quaternion components instead of angles and square roots.

    Parameters
    ----------
    puck_state : (N, 7) float64
        The pucks' state rows.
    robot_state : (R, 7) float64
        The robots' state rows (centres of mass).
    pucks_upright : bool
        True if every puck is known to be exactly upright, so that its tilt
        need not be tested (the world's read-back knows this for free).
    arena : Arena
        The arena.

    Returns
    -------
    bool
        False only if there is certainly nothing for :func:`correct_faults` to do.
    """
    core = arena.core_m
    corner2 = arena.corner_radius_m**2
    if len(puck_state):
        # Flipped: tilted, or off its height (also a mere drift to hold).
        if not pucks_upright:
            quat_xy = puck_state[:, 3:5]
            if (quat_xy * quat_xy).sum(axis=1).max() > MAX_TILT_QUAT_XY2:
                return True
        if np.abs(puck_state[:, 2] - PUCK_REST_Z_M).max() > HOLD_Z_M:
            return True
        # Escaped: the centre beyond the wall (Arena.outside, in place).
        beyond = np.abs(puck_state[:, :2]) - core
        np.maximum(beyond, 0.0, out=beyond)
        if (beyond * beyond).sum(axis=1).max() > corner2:
            return True
        if _pucks_overlap(puck_state[:, :2]):
            return True
    reach = GRIPPER_REACH_M
    for x, y, z, qx, qy, qz, qw in robot_state.tolist():
        if qx * qx + qy * qy > MAX_TILT_QUAT_XY2:
            return True
        if abs(z - ROBOT_REST_Z_M) > HOLD_Z_M:
            return True
        # Escaped: the centre of mass, or the gripper centre, beyond the wall.
        # The gripper centre is `reach` ahead along the heading: the body x
        # axis's horizontal part, (1 - 2 (qy^2 + qz^2), 2 (qw qz + qx qy)).
        heading_x = 1.0 - 2.0 * (qy * qy + qz * qz)
        heading_y = 2.0 * (qw * qz + qx * qy)
        ahead = reach / math.hypot(heading_x, heading_y)  # nonzero: tilted by 5 degrees at most
        grip = (x + ahead * heading_x, y + ahead * heading_y)
        for px, py in ((x, y), grip):
            bx = max(abs(px) - core, 0.0)
            by = max(abs(py) - core, 0.0)
            if bx * bx + by * by > corner2:
                return True
    return False


def _pucks_overlap(xy: np.ndarray) -> bool:
    """Whether some two puck centres ``xy (N, 2)`` are closer than :data:`MIN_PUCK_DISTANCE_M`.

    Squared distances, ``(xi - xj)^2 + (yi - yj)^2 < MIN_PUCK_DISTANCE_M^2``.  Up
    to :data:`ALL_PAIRS_MAX_PUCKS` pucks (or with a non-finite centre, where the
    NaN minimum of all pairs says no) the closest two of all pairs; beyond it
    the same test on the :func:`~visionmap.pairs.near_pairs` only, which hold
    every pair that it can be true of, so the answer is the same.  All pairs of
    2,560 pucks (6.5 M) took 44 ms a control step.
    """
    n = len(xy)
    if n < 2:
        return False
    limit2 = MIN_PUCK_DISTANCE_M**2
    x, y = xy[:, 0], xy[:, 1]
    if n <= ALL_PAIRS_MAX_PUCKS or not np.isfinite(xy).all():
        # The closest two centres, in place; no puck counts as overlapping itself.
        d2 = x[:, None] - x[None, :]
        d2 *= d2
        dy = y[:, None] - y[None, :]
        dy *= dy
        d2 += dy
        d2.flat[:: n + 1] = np.inf
        return bool(d2.min() < limit2)
    i, j = near_pairs(xy, MIN_PUCK_DISTANCE_M, all_pairs_up_to=ALL_PAIRS_MAX_PUCKS)
    d2 = x[i] - x[j]
    d2 *= d2
    dy = y[i] - y[j]
    dy *= dy
    d2 += dy
    return bool((d2 < limit2).any())


# --------------------------------------------------------------------------- #
# The exact checks and their fixes
# --------------------------------------------------------------------------- #
def correct_faults(
    client: int,
    bodies: BodyIds,
    puck_state: np.ndarray,
    robot_state: np.ndarray,
    *,
    arena: Arena,
    rng: np.random.Generator,
    puck_sides: Sequence[int],
    step: int,
) -> tuple[FaultCounts, int]:
    """Find, count, log and correct every fault in an exactly read state.

    In this order, each on the state the one before left:

    - a puck or robot tilted past :data:`MAX_TILT_RAD`, or more than
      :data:`MAX_LIFT_M` off its resting height, is set upright on the floor
      at rest; one only :data:`HOLD_Z_M` or more off its height is put back
      on it, keeping its speed in the plane (a hold);
    - a puck whose centre, or a robot whose centre of mass or gripper centre,
      is beyond the wall is moved to a random free spot (a robot keeps its
      heading);
    - two pucks overlapping by more than :data:`MAX_PUCK_OVERLAP_M` are
      pushed apart to :data:`CORRECTION_SPACING_M`, and kept inside.

    Parameters
    ----------
    client : int
        The pybullet client.
    bodies : BodyIds
        The world's bodies.
    puck_state, robot_state : (N, 7), (R, 7) float64
        The state just read, pucks with their yaw; updated in place to what
        the fixes leave.
    arena : Arena
        The arena.
    rng : numpy.random.Generator
        Source of the free spots (and of the push direction of two pucks at
        the same centre).
    puck_sides : sequence of int
        Half of the arena where each puck belongs (``placement.puck_sides``).
    step : int
        The control step, for the log.

    Returns
    -------
    found : FaultCounts
        The faults found.
    holds : int
        The bodies put back on their height without a fault.
    """
    puck_flips, puck_holds = _fix_flips(client, "puck", bodies.pucks, puck_state, step)
    robot_flips, robot_holds = _fix_flips(client, "robot", bodies.robots, robot_state, step)
    escapes = _fix_puck_escapes(
        client, bodies.pucks, puck_state, robot_state, arena, rng, puck_sides, step
    )
    escapes += _fix_robot_escapes(client, bodies.robots, puck_state, robot_state, arena, rng, step)
    overlaps = _fix_overlaps(client, bodies.pucks, puck_state, arena, rng, step)
    found = FaultCounts(escapes=escapes, flips=puck_flips + robot_flips, overlaps=overlaps)
    return found, puck_holds + robot_holds


def _fix_flips(
    client: int, kind: str, bodies: Sequence[int], state: np.ndarray, step: int
) -> tuple[int, int]:
    """Set flipped bodies upright and put drifted ones back on their height.

    Returns the numbers of flips and of holds.
    """
    if not bodies:
        return 0, 0
    rest_z = PUCK_REST_Z_M if kind == "puck" else ROBOT_REST_Z_M
    tilt = quat_tilt(state[:, 3:7])
    lift = state[:, 2] - rest_z
    flipped = (tilt > MAX_TILT_RAD) | (np.abs(lift) > MAX_LIFT_M)
    held = ~flipped & (np.abs(lift) > HOLD_Z_M)
    flips = holds = 0
    for k in np.flatnonzero(flipped | held).tolist():
        if flipped[k]:
            flips += 1
            logger.warning(
                "step %d: %s %d flipped (tilt %.2f deg, %.4f m off the floor); set upright",
                step,
                kind,
                k,
                math.degrees(float(tilt[k])),
                lift[k],
            )
            orientation = yaw_quat(float(quat_yaw(state[k, 3:7])))
            linear, angular = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
        else:
            holds += 1
            logger.debug(
                "step %d: %s %d drifted %.5f m off its height; put back", step, kind, k, lift[k]
            )
            orientation = tuple(state[k, 3:7].tolist())
            # Read the speed first: resetting the position zeroes it.
            (vx, vy, _), angular = p.getBaseVelocity(bodies[k], physicsClientId=client)
            linear = (vx, vy, 0.0)
        p.resetBasePositionAndOrientation(
            bodies[k],
            [float(state[k, 0]), float(state[k, 1]), rest_z],
            orientation,
            physicsClientId=client,
        )
        p.resetBaseVelocity(bodies[k], linear, angular, physicsClientId=client)
        state[k, 2] = rest_z
        state[k, 3:7] = orientation
    return flips, holds


def _fix_puck_escapes(
    client: int,
    bodies: Sequence[int],
    puck_state: np.ndarray,
    robot_state: np.ndarray,
    arena: Arena,
    rng: np.random.Generator,
    puck_sides: Sequence[int],
    step: int,
) -> int:
    """Move every puck whose centre is beyond the wall to a random free spot."""
    if not bodies:
        return 0
    puck_xy = puck_state[:, :2]
    escapes = 0
    for k in np.flatnonzero(arena.outside(puck_xy)).tolist():
        escapes += 1
        old = puck_xy[k].copy()
        others = np.delete(puck_xy, k, axis=0)
        spot = free_puck_spot(rng, arena, others, camera_poses(robot_state), puck_sides[k])
        if spot is None:  # pragma: no cover - only in an arena packed full
            spot = arena.push_inside(old, PUCK_RADIUS_M)[0]
        teleport_puck(client, bodies[k], spot)
        puck_xy[k] = spot
        logger.warning(
            "step %d: puck %d escaped the arena at (%.4f, %.4f) m; moved to (%.4f, %.4f) m",
            step,
            k,
            old[0],
            old[1],
            spot[0],
            spot[1],
        )
    return escapes


def _fix_robot_escapes(
    client: int,
    bodies: Sequence[int],
    puck_state: np.ndarray,
    robot_state: np.ndarray,
    arena: Arena,
    rng: np.random.Generator,
    step: int,
) -> int:
    """Move every robot whose centre of mass or gripper centre is beyond the wall."""
    if not bodies:
        return 0
    poses = camera_poses(robot_state)
    grip = poses[:, :2] + rotate(GRIPPER_CENTRE, poses[:, 2])
    out = arena.outside(robot_state[:, :2]) | arena.outside(grip)
    escapes = 0
    for k in np.flatnonzero(out).tolist():
        escapes += 1
        new_pose = free_robot_pose(rng, arena, k, poses, puck_state[:, :2])
        teleport_robot(client, bodies[k], new_pose)
        logger.warning(
            "step %d: robot %d escaped the arena at (%.4f, %.4f) m; moved to (%.4f, %.4f) m",
            step,
            k,
            poses[k, 0],
            poses[k, 1],
            new_pose[0],
            new_pose[1],
        )
        poses[k] = new_pose
    return escapes


def _fix_overlaps(
    client: int,
    bodies: Sequence[int],
    puck_state: np.ndarray,
    arena: Arena,
    rng: np.random.Generator,
    step: int,
) -> int:
    """Push every pair of pucks that overlap too much apart, keeping them inside."""
    if len(bodies) < 2:
        return 0
    xy = puck_state[:, :2]
    i_all, j_all = near_pairs(xy, MIN_PUCK_DISTANCE_M, all_pairs_up_to=ALL_PAIRS_MAX_PUCKS)
    d = np.hypot(xy[i_all, 0] - xy[j_all, 0], xy[i_all, 1] - xy[j_all, 1])
    bad = np.flatnonzero(d < MIN_PUCK_DISTANCE_M)
    if bad.size == 0:
        return 0
    pos = xy.copy()
    moved: set[int] = set()
    for pair in bad.tolist():
        i, j = int(i_all[pair]), int(j_all[pair])
        logger.warning(
            "step %d: pucks %d and %d overlap by %.4f m; pushed apart",
            step,
            i,
            j,
            PUCK_SPACING_M - d[pair],
        )
        delta = pos[j] - pos[i]
        dist = math.hypot(delta[0], delta[1])
        if dist < 1e-9:
            angle = rng.uniform(0.0, 2.0 * math.pi)
            direction = np.array([math.cos(angle), math.sin(angle)])
        else:
            direction = delta / dist
        push = 0.5 * (CORRECTION_SPACING_M - dist)
        if push > 0.0:
            pos[i] -= direction * push
            pos[j] += direction * push
            moved.update((i, j))
    pos = arena.push_inside(pos, PUCK_RADIUS_M)
    for k in sorted(moved):
        teleport_puck(client, bodies[k], pos[k], float(quat_yaw(puck_state[k, 3:7])))
    return len(bad)
