"""The physical world of the pybullet simulator: arena, pucks and SRV-1 robots.

:class:`PhysicsWorld` owns one pybullet client (``p.DIRECT``) that holds a
rounded square arena with black walls and a white floor, white pucks with a
coloured dot, and SRV-1 robots with a passive C-shaped gripper.  It advances
the world one control step (:data:`CONTROL_STEP_S`) at a time, reads the
state back and after every control step checks the world's invariants: no
body outside the arena, no tilted or lifted puck, no overlapping pucks.
Every violation is counted in :attr:`PhysicsWorld.faults`, logged and
corrected.

The original simulator (JBox2D) is two-dimensional, and so in effect is this
one, although every body is a 3-D pybullet body that a camera can render.
The world's parts each have a module of their own in this package:

- ``arena``: the rounded square (distances, inside tests, wall boxes);
- ``robot``: the robot's outline, gripper and centre of mass;
- ``motion``: control step, masses, damping and the drive law;
- ``visuals``: colours, visible sizes and meshes;
- ``bodies``: collision proxies, dynamics, building the bodies;
- ``placement``: initial placement and random free spots;
- ``invariants``: faults (the cheap test, the exact checks, the fixes);
- this module: the world (building, stepping, commands, reading the state back).

``docs/design/physics.md`` explains the model and the solver settings, with
the measurements behind them.

Frames and units
----------------
Arena frame: metres, origin at the arena centre, z up, the floor at ``z = 0``.
Robot frame: x forward, y left, origin on the floor below the camera (as in the
original calibration files).  A robot pose is ``(x, y, theta)`` of that origin.
"""

from __future__ import annotations

import math
import shutil
import tempfile
import time
import weakref
from collections.abc import Sequence
from types import TracebackType

import numpy as np
import pybullet as p

from platforms.pybullet_sim.arena import (
    WALL_HEIGHT_M,
    Arena,
)
from platforms.pybullet_sim.bodies import (
    CONTACT_BREAKING_THRESHOLD,
    PUCK_REST_Z_M,
    BodyIds,
    build_bodies,
    quat_tilt,
    teleport_puck,
    teleport_robot,
)
from platforms.pybullet_sim.invariants import (
    FaultCounts,
    any_fault,
    correct_faults,
)
from platforms.pybullet_sim.motion import (
    CONTROL_STEP_S,
    command_velocities,
    drive_gains,
)
from platforms.pybullet_sim.placement import (
    PuckSpotFinder,
    check_capacity,
    place_pucks,
    place_robots,
    puck_sides,
    pucks_per_colour,
    robot_outline_inside,
)
from platforms.pybullet_sim.robot import (
    camera_pose_rows,
)
from visionmap.geometry import (
    ARENA_SCALE_MAX,
    PUCK_HEIGHT_M,
    PUCK_RADIUS_M,
)
from visionmap.labels import MAX_PUCK_COLOURS

SOLVER_RESIDUAL = 1e-7
"""Default early-exit threshold of the constraint solver, (m/s)^2 (see PhysicsWorld)."""
_NO_FAULTS = FaultCounts()
"""What a check that finds nothing returns (frozen, so one instance serves every step)."""


# --------------------------------------------------------------------------- #
# Reading pucks from their bounding boxes
# --------------------------------------------------------------------------- #
_BOX_TOLERANCE_M = 1e-9
"""Rounding allowance on the size of a puck capsule's bounding box."""
_UPRIGHT_BOX_LOW = np.array([0.0, 0.0, 2.0 * PUCK_REST_Z_M - _BOX_TOLERANCE_M])
"""Smallest size (x, y, z) of the bounding box of an upright puck capsule (its foot
is at the floor, so it is ``2 PUCK_REST_Z_M`` high)."""
_UPRIGHT_BOX_HIGH = np.array(
    [2.0 * math.sqrt(2.0) * PUCK_RADIUS_M + _BOX_TOLERANCE_M] * 2
    + [2.0 * PUCK_REST_Z_M + _BOX_TOLERANCE_M]
)
"""Largest size (x, y, z) of the bounding box of an upright puck capsule."""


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
        Factor on the arena's width and corner radius, in ``(0, ARENA_SCALE_MAX]`` (16).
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
        [0, 1]; default 1e-7, pybullet's own).  See ``docs/design/physics.md``
        for what larger values save and cost.
    contact_erp : float
        Error reduction parameter of contacts, in (0, 1] (default 1).  It must
        be high, or robots pushing pucks into walls sink them in.
    wall_height_m : float
        Height of the visible walls, in (0, 10].
    visuals : bool
        Build the visual-only bodies that only renders need: each puck's
        coloured dot and each robot's treads and gripper (default True).
        Without them a physics step costs less (pybullet still updates and
        pairs bodies that have no collision shape); the puck and robot bodies
        themselves look the same, plain white pucks and blue robots.

    The physics defaults keep every fault count at zero, and the worst puck
    overlap under 1 mm, over 100,000 control steps each of robots wandering
    and of robots pushing pucks into walls, corners and each other (see
    ``docs/design/physics.md``).  Fewer steps or iterations are faster and
    let pucks overlap by more, up to 2 mm or more now and then.

    Other solver settings are fixed: contact ERP and warm starting 1 (a
    sustained push converges over steps), cone friction off, resting pucks
    may sleep, robots never do, and pairs are ordered deterministically, so
    that the same seed and commands give a bit-identical run.

    Notes
    -----
    Placement follows REFERENCE section 1, with the changes for physical
    validity listed in :mod:`platforms.pybullet_sim.placement`.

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
        self._scale = _check_float("arena_scale", arena_scale, 0.0, ARENA_SCALE_MAX)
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

        self._arena = Arena.scaled(self._scale)
        colour_counts = pucks_per_colour(self._n_pucks, self._n_colours)
        check_capacity(
            self._arena,
            n_robots=self._n_robots,
            colour_counts=colour_counts,
            modified_puck_placement=self._modified,
            arena_scale=self._scale,
        )

        self._dt_s = CONTROL_STEP_S / self._substeps
        self._force_per_speed, self._torque_per_rate = drive_gains(self._dt_s)
        self._colours = np.repeat(np.arange(self._n_colours), colour_counts).astype(np.int64)
        self._colours.setflags(write=False)
        self._sides = puck_sides(self._colours.tolist(), modified_puck_placement=self._modified)
        # The state of all pucks and robots upright at the origin, which the
        # read-back fills in.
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

        robot_poses = place_robots(rng, self._arena, self._n_robots, arena_scale=self._scale)
        puck_xy = place_pucks(rng, self._arena, robot_poses, self._sides, arena_scale=self._scale)
        self._build(robot_poses, puck_xy)

        self._speed_m_s = [0.0] * self._n_robots
        self._rate_rad_s = [0.0] * self._n_robots
        self._update_drives()
        self._step_count = 0
        self._faults = FaultCounts()
        self._height_holds = 0
        self._read_state()

    def _build(self, robot_poses: np.ndarray, puck_xy: np.ndarray) -> None:
        """Reset the pybullet client, set the engine up and create every body."""
        cid = self._client
        p.resetSimulation(physicsClientId=cid)
        p.setGravity(0.0, 0.0, 0.0, physicsClientId=cid)  # planar: see bodies.py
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
            contactBreakingThreshold=CONTACT_BREAKING_THRESHOLD,
            physicsClientId=cid,
        )
        self._body_ids = build_bodies(
            cid,
            arena=self._arena,
            wall_height_m=self._wall_height_m,
            puck_xy=puck_xy,
            puck_colours=self._colours.tolist(),
            n_colours=self._n_colours,
            robot_poses=robot_poses,
            mesh_dir=self._mesh_dir,
            visuals=self._visuals,
        )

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
        self._check_invariants()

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
        return self._check_invariants()

    def _check_invariants(self) -> FaultCounts:
        """Read the state back, test it cheaply and, if that finds anything, exactly.

        The exact checks read the state again exactly (with the pucks' yaw,
        which the corrections keep), correct what they find, and the state is
        read back once more.  Returns the faults found.
        """
        self._read_state()
        if not any_fault(
            self._puck_state,
            self._robot_state,
            pucks_upright=self._pucks_upright,
            arena=self._arena,
        ):
            return _NO_FAULTS
        self._read_state(exact=True)
        found, holds = correct_faults(
            self._client,
            self._body_ids,
            self._puck_state,
            self._robot_state,
            arena=self._arena,
            rng=self._fault_rng,
            puck_sides=self._sides,
            step=self._step_count,
        )
        self._faults += found
        self._height_holds += holds
        self._read_state()
        return found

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
        yaw 0 (pucks are round; the exact read for fault corrections gets
        their yaw).

        Sets ``_state`` (rows ``(x, y, z, qx, qy, qz, qw)``, pucks then robots'
        centres of mass), its views ``_puck_state`` and ``_robot_state``, and
        ``_pucks_upright``: whether every puck's orientation is known to be
        exactly upright (then the fault test need not look at it).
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
        self._pucks_upright = False
        if exact:
            state = raw.reshape(n + self._n_robots, 7)
        else:
            boxes = raw[: 6 * n].reshape(n, 2, 3)  # per puck: the low and the high corner
            low, high = boxes[:, 0], boxes[:, 1]
            state = self._upright_state.copy()
            state[:n, :3] = 0.5 * (low + high)
            state[n:] = raw[6 * n :].reshape(self._n_robots, 7)
            tilted = _tilted_capsules(high - low)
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
        return quat_tilt(self._puck_state[:, 3:7])

    def puck_lifts_m(self) -> np.ndarray:
        """Height of each puck above its resting height on the floor: (n_pucks,) float64."""
        self._require_open()
        return self._puck_state[:, 2] - PUCK_REST_Z_M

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
        return camera_pose_rows(self._robot_state.tolist())

    def robot_tilts_rad(self) -> np.ndarray:
        """Angle of each robot's z axis from the vertical, radians: (n_robots,) float64."""
        self._require_open()
        return quat_tilt(self._robot_state[:, 3:7])

    @property
    def faults(self) -> FaultCounts:
        """Invariant faults found (and corrected) since the last reset."""
        return self._faults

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
    def arena(self) -> Arena:
        """The arena's shape."""
        return self._arena

    @property
    def arena_half_width_m(self) -> float:
        """Half the inner width of the arena (0.935 m times the scale)."""
        return self._arena.half_width_m

    @property
    def arena_corner_radius_m(self) -> float:
        """Radius of the arena's rounded corners (0.155 m times the scale)."""
        return self._arena.corner_radius_m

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
        return self._arena.sdf(pts) <= -clearance_m

    # ------------------------------------------------------------------ #
    # Moving bodies (disturbances, calibration layouts)
    # ------------------------------------------------------------------ #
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
            teleport_puck(self._client, self._body_ids.pucks[k], xy)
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
        bad = ~robot_outline_inside(self._arena, arr) if len(arr) else np.zeros(0, dtype=bool)
        if np.any(bad):
            raise ValueError(
                f"poses must keep each robot inside the arena; rows "
                f"{np.flatnonzero(bad).tolist()} put part of a robot in or beyond the wall"
            )
        for k, pose in zip(idx.tolist(), arr, strict=True):
            teleport_robot(self._client, self._body_ids.robots[k], pose)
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
        spots = PuckSpotFinder(self._arena, self._puck_state[keep, :2], poses)
        for k in idx.tolist():
            spot = spots.find(rng, self._sides[k])
            if spot is None:
                raise RuntimeError(f"no free spot found for puck {k}: the arena is too full")
            teleport_puck(self._client, self._body_ids.pucks[k], spot)
            spots.add(spot)
        self._read_state()


def _release(client: int, mesh_dir: str) -> None:
    """Disconnect a world's pybullet client and remove its mesh files."""
    if client >= 0 and p.isConnected(physicsClientId=client):
        p.disconnect(physicsClientId=client)
    shutil.rmtree(mesh_dir, ignore_errors=True)
