"""Tests of the pybullet simulator's physical world (platforms/pybullet_sim/physics.py and
the modules it is built from: arena, robot, motion, visuals, bodies, placement, invariants).

The cheap fault test's oracle test is in test_pybullet_invariants.py.
"""

from __future__ import annotations

import logging
import math
import time

import numpy as np
import pybullet as p
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from platforms.pybullet_sim import arena, bodies, invariants, motion, placement, robot, visuals
from platforms.pybullet_sim.arena import Arena
from platforms.pybullet_sim.physics import PhysicsWorld
from visionmap import geometry, labels


# --------------------------------------------------------------------------- #
# Helpers
# --------------------------------------------------------------------------- #
def _wander(world: PhysicsWorld, rng: np.random.Generator, steps: int) -> None:
    """Every robot drives at full speed with a fresh N(0, 0.5^2) turn each step."""
    for _ in range(steps):
        for k in range(world.n_robots):
            world.set_command(k, 1.0, float(rng.normal(0.0, 0.5)))
        world.step_control()


_TARGETS = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1], [1, 0], [0, 1], [-1, 0], [0, -1]])


def _push_to_walls(world: PhysicsWorld, rng: np.random.Generator, steps: int) -> None:
    """Robots head for points beyond the walls and corners, pushing pucks into them.

    Every robot picks a new wall or corner target every 150 steps and backs up
    for a step now and then, so pucks are pushed, jammed and left against walls.
    """
    targets = _TARGETS * (world.arena_half_width_m + 0.2)
    chosen = rng.integers(0, len(targets), world.n_robots)
    for s in range(steps):
        if s % 150 == 0:
            chosen = rng.integers(0, len(targets), world.n_robots)
        poses = world.robot_poses()
        for k in range(world.n_robots):
            if (s // 20 + k) % 7 == 0:
                world.set_command(k, -1.0, 0.0)
                continue
            d = targets[chosen[k]] - poses[k, :2]
            bearing = (math.atan2(d[1], d[0]) - poses[k, 2] + math.pi) % (2.0 * math.pi) - math.pi
            world.set_command(k, 1.0, float(np.clip(bearing, -1.5, 1.5)))
        world.step_control()


def _min_puck_distance(xy: np.ndarray) -> float:
    d = np.hypot(xy[:, None, 0] - xy[None, :, 0], xy[:, None, 1] - xy[None, :, 1])
    return float((d + np.diag(np.full(len(xy), np.inf))).min())


def _gripper_centres(poses: np.ndarray) -> np.ndarray:
    gx = robot.GRIPPER_CENTRE_XY_M[0]
    return poses[:, :2] + gx * np.column_stack([np.cos(poses[:, 2]), np.sin(poses[:, 2])])


@pytest.fixture
def world():
    with PhysicsWorld(seed=0) as w:
        yield w


# --------------------------------------------------------------------------- #
# Pure helpers
# --------------------------------------------------------------------------- #
def test_command_velocities_match_the_original_law():
    assert motion.command_velocities(1.0, 0.0) == (0.201, 0.0)
    assert motion.command_velocities(-1.0, 0.0) == (-0.201, 0.0)
    speed, rate = motion.command_velocities(1.0, math.pi / 2)
    assert speed == pytest.approx(0.201 * 0.25)  # slowed to the 0.25 floor
    assert rate == pytest.approx(1.46)
    speed, rate = motion.command_velocities(1.0, math.pi / 8)
    assert speed == pytest.approx(0.201 * 0.5)
    assert rate == pytest.approx(1.46 * 0.5)
    assert motion.command_velocities(0.0, -3.0)[1] == pytest.approx(-1.46)
    per_step_m = motion.MAX_FORWARD_SPEED_M_S * motion.CONTROL_STEP_S
    per_step_deg = math.degrees(motion.MAX_TURN_RATE_RAD_S * motion.CONTROL_STEP_S)
    assert abs(per_step_m - 0.043) < 5e-4
    assert abs(per_step_deg - 17.9) < 0.1


@pytest.mark.parametrize(("forward", "turn"), [(1.5, 0.0), (-1.01, 0.0), (math.nan, 0.0)])
def test_command_velocities_rejects_bad_forward(forward, turn):
    with pytest.raises(ValueError, match="forward must be in"):
        motion.command_velocities(forward, turn)


def test_command_velocities_rejects_non_finite_turn():
    with pytest.raises(ValueError, match="turn_rad must be finite"):
        motion.command_velocities(1.0, math.inf)


def test_pucks_per_colour_gives_the_remainder_to_the_first_colours():
    assert placement.pucks_per_colour(40, 2) == (20, 20)
    assert placement.pucks_per_colour(10, 3) == (4, 3, 3)
    assert placement.pucks_per_colour(3, 8) == (1, 1, 1, 0, 0, 0, 0, 0)
    assert sum(placement.pucks_per_colour(97, 7)) == 97


def test_colour_constants_are_immutable_and_complete():
    assert isinstance(visuals.PUCK_COLOURS_RGB, tuple)
    assert len(visuals.PUCK_COLOURS_RGB) == labels.MAX_PUCK_COLOURS == 8
    assert len(visuals.PUCK_COLOUR_NAMES) == 8
    for rgb in visuals.PUCK_COLOURS_RGB:
        assert isinstance(rgb, tuple)
        assert len(rgb) == 3
        assert all(0.0 <= c <= 1.0 for c in rgb)


@settings(max_examples=200, deadline=None)
@given(
    x=st.floats(-3.0, 3.0),
    y=st.floats(-3.0, 3.0),
    half=st.floats(0.2, 2.0),
    share=st.floats(0.0, 1.0),
)
def test_cheap_outside_test_agrees_with_the_signed_distance(x, y, half, share):
    radius = share * half
    point = np.array([[x, y]])
    sdf = arena.rounded_square_sdf(point, half_width_m=half, corner_radius_m=radius)[0]
    outside = Arena(half, radius).outside(point)[0]
    if abs(sdf) > 1e-9:
        assert outside == (sdf > 0.0)


@settings(max_examples=200, deadline=None)
@given(x=st.floats(-3.0, 3.0), y=st.floats(-3.0, 3.0), clearance=st.floats(0.0, 0.1))
def test_push_inside_lands_inside_and_keeps_inner_points(x, y, clearance):
    half, radius = 0.935, 0.155
    point = np.array([[x, y]])
    pushed = Arena(half, radius).push_inside(point, clearance)
    sdf = arena.rounded_square_sdf(pushed, half_width_m=half, corner_radius_m=radius)[0]
    assert sdf <= -clearance + 1e-9
    if arena.rounded_square_sdf(point, half_width_m=half, corner_radius_m=radius)[0] <= -clearance:
        np.testing.assert_allclose(pushed, point)


# --------------------------------------------------------------------------- #
# Construction and argument checks
# --------------------------------------------------------------------------- #
def test_standard_world_has_the_requested_bodies(world):
    ids = world.body_ids()
    assert len(ids.robots) == 4
    assert len(ids.pucks) == 40
    assert len(ids.wall_boxes) == 4 + 4 * arena.CORNER_BOXES
    assert world.puck_positions_m().shape == (40, 2)
    assert world.puck_positions_m().dtype == np.float64
    assert world.robot_poses().shape == (4, 3)
    assert world.puck_tilts_rad().shape == (40,)
    assert np.bincount(world.puck_colours).tolist() == [20, 20]
    assert not world.puck_colours.flags.writeable
    assert world.faults == invariants.FaultCounts(0, 0, 0)
    assert world.physics_dt_s * world.physics_steps_per_control_step == pytest.approx(
        motion.CONTROL_STEP_S
    )


def test_visual_shapes_are_few_and_coloured(world):
    cid = world.client_id
    ids = world.body_ids()
    # Every visual body has one colour, so renderers can hide it with one call.
    robot_visuals = p.getVisualShapeData(ids.robots[0], physicsClientId=cid)
    assert len(robot_visuals) == 1
    assert robot_visuals[0][7][:3] == pytest.approx(visuals.ROBOT_TOP_RGB)
    treads, gripper = ids.robot_parts[0]
    tread_rgb = {v[7][:3] for v in p.getVisualShapeData(treads, physicsClientId=cid)}
    assert tread_rgb == {visuals.TREAD_RGB}
    assert p.getVisualShapeData(gripper, physicsClientId=cid)[0][7][:3] == pytest.approx(
        visuals.GRIPPER_RGB
    )
    puck_visuals = p.getVisualShapeData(ids.pucks[0], physicsClientId=cid)
    assert len(puck_visuals) == 1
    assert puck_visuals[0][7][:3] == pytest.approx(visuals.PUCK_BODY_RGB)
    k = int(world.puck_colours[0])
    dot = p.getVisualShapeData(ids.dots[0], physicsClientId=cid)[0]
    assert dot[7][:3] == pytest.approx(visuals.PUCK_COLOURS_RGB[k], abs=1e-6)
    # The parts follow their bodies when synced for rendering.
    world.sync_visuals()
    rpos = p.getBasePositionAndOrientation(ids.robots[0], physicsClientId=cid)
    assert p.getBasePositionAndOrientation(gripper, physicsClientId=cid)[0] == pytest.approx(
        rpos[0]
    )
    ppos = p.getBasePositionAndOrientation(ids.pucks[0], physicsClientId=cid)[0]
    assert p.getBasePositionAndOrientation(ids.dots[0], physicsClientId=cid)[0][
        :2
    ] == pytest.approx(ppos[:2])
    assert len(p.getVisualShapeData(ids.walls, physicsClientId=cid)) == 1
    assert len(p.getVisualShapeData(ids.floor, physicsClientId=cid)) == 1
    # pybullet's stand-in visual for the tall collision boxes is fully transparent.
    for box in ids.wall_boxes:
        assert all(v[7][3] == 0.0 for v in p.getVisualShapeData(box, physicsClientId=cid))
    # The robot's body stays below a camera 6.6 cm above the robot-frame origin.
    assert visuals.ROBOT_BODY_HEIGHT_M < 0.06
    assert visuals.GRIPPER_HEIGHT_M < visuals.ROBOT_BODY_HEIGHT_M


def test_a_world_without_visuals_has_only_its_physical_bodies():
    """``visuals=False`` leaves out the dot and part bodies that only renders need; the
    rest of the world is the same, and syncing visuals does nothing."""
    with (
        PhysicsWorld(seed=1, visuals=False) as bare,
        PhysicsWorld(seed=1) as full,
    ):
        assert not bare.visuals and full.visuals
        b, f = bare.body_ids(), full.body_ids()
        assert b.dots == () and b.robot_parts == ()
        assert len(f.dots) == 40 and len(f.robot_parts) == 4
        assert (len(b.pucks), len(b.robots)) == (len(f.pucks), len(f.robots))
        n_bare = p.getNumBodies(physicsClientId=bare.client_id)
        n_full = p.getNumBodies(physicsClientId=full.client_id)
        assert n_full - n_bare == 40 + 4 * 2
        assert np.array_equal(bare.puck_positions_m(), full.puck_positions_m())
        bare.sync_visuals()
        for _ in range(5):
            bare.set_command(0, 1.0, 0.3)
            bare.step_control()
        assert bare.faults.total == 0


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"arena_scale": -1.0}, r"arena_scale must be in \(0, 16\], got -1.0"),
        ({"arena_scale": 0.0}, "arena_scale must be in"),
        ({"n_colours": 0}, r"n_colours must be in 1\.\.8, got 0"),
        ({"n_colours": 9}, r"n_colours must be in 1\.\.8, got 9"),
        ({"n_pucks": -1}, "n_pucks must be >= 0"),
        ({"n_robots": 2.5}, "n_robots must be an integer"),
        ({"seed": -3}, "seed must be >= 0"),
        ({"n_pucks": 1000}, r"n_pucks: 1000 pucks are too many to place: at most \d+ pucks fit"),
        (
            {"n_robots": 96},
            r"n_robots: 96 robots are too many to place .* at most \d+ robots fit; "
            r"the smallest arena that fits is arena_scale=1.\d+",
        ),
        ({"physics_steps_per_control_step": 0}, "physics_steps_per_control_step must be in"),
        ({"solver_iterations": 0}, "solver_iterations must be in"),
        ({"contact_erp": 1.5}, "contact_erp must be in"),
        ({"solver_residual": -1e-7}, r"solver_residual must be in \[0, 1\], got -1e-07"),
        ({"solver_residual": float("nan")}, "solver_residual must be in"),
        ({"solver_residual": "small"}, "solver_residual must be a number, got 'small'"),
        ({"modified_puck_placement": 1}, "modified_puck_placement must be True or False"),
        ({"visuals": "yes"}, "visuals must be True or False, got 'yes'"),
        (
            {"n_pucks": 400, "modified_puck_placement": True, "n_colours": 1},
            "too many to place with modified_puck_placement",
        ),
    ],
)
def test_bad_arguments_raise_clear_errors(kwargs, message):
    with pytest.raises(ValueError, match=message):
        PhysicsWorld(**kwargs)


def test_many_pucks_fit_when_the_estimate_allows():
    with PhysicsWorld(n_robots=4, n_pucks=160, n_colours=4, seed=1) as w:
        assert _min_puck_distance(w.puck_positions_m()) >= placement.PUCK_SPACING_M


# --------------------------------------------------------------------------- #
# Placement
# --------------------------------------------------------------------------- #
@pytest.mark.parametrize("seed", [0, 1, 7])
def test_placement_follows_the_reference_rules(seed):
    with PhysicsWorld(seed=seed) as w:
        xy = w.puck_positions_m()
        poses = w.robot_poses()
        half, radius = w.arena_half_width_m, w.arena_corner_radius_m
        puck_sdf = arena.rounded_square_sdf(xy, half_width_m=half, corner_radius_m=radius)
        assert puck_sdf.max() <= -geometry.PUCK_RADIUS_M
        assert _min_puck_distance(xy) >= placement.PUCK_SPACING_M
        # Unlike the original (bug 7), pucks start clear of robots and their pockets.
        assert robot.robot_clearance(xy, poses).min() >= geometry.PUCK_RADIUS_M
        robot_sdf = arena.rounded_square_sdf(
            poses[:, :2], half_width_m=half, corner_radius_m=radius
        )
        assert robot_sdf.max() <= -placement.ROBOT_WALL_CLEARANCE_M
        assert placement.robot_outline_inside(w.arena, poses).all()
        gaps = np.hypot(*(poses[:, None, :2] - poses[None, :, :2]).transpose(2, 0, 1))
        assert (gaps + np.diag(np.full(4, np.inf))).min() >= placement.ROBOT_SPACING_M
        assert np.all(np.abs(poses[:, 2]) <= math.pi)


def test_modified_placement_splits_colour_zero_from_the_rest():
    with PhysicsWorld(n_colours=3, n_pucks=30, modified_puck_placement=True, seed=2) as w:
        xy, colours = w.puck_positions_m(), w.puck_colours
        assert np.all(xy[colours == 0, 0] < 0.0)
        assert np.all(xy[colours != 0, 0] > 0.0)


def test_reset_is_deterministic_and_keeps_body_ids(world):
    first = (world.puck_positions_m(), world.robot_poses(), world.body_ids())
    _wander(world, np.random.default_rng(0), 20)
    world.reset(0)
    assert world.step_count == 0
    np.testing.assert_array_equal(world.puck_positions_m(), first[0])
    np.testing.assert_array_equal(world.robot_poses(), first[1])
    assert world.body_ids() == first[2]
    world.reset(5)
    assert not np.array_equal(world.puck_positions_m(), first[0])
    assert world.seed == 5
    assert world.body_ids() == first[2]


# --------------------------------------------------------------------------- #
# Motion
# --------------------------------------------------------------------------- #
def test_full_forward_is_4_3_cm_per_step_along_the_heading():
    with PhysicsWorld(n_robots=1, n_pucks=0, seed=0) as w:
        w.set_robot_poses(np.array([[-0.6, -0.1, 0.3]]))
        w.set_command(0, 1.0, 0.0)
        track = [w.robot_poses()[0]]
        for _ in range(12):
            w.step_control()
            track.append(w.robot_poses()[0])
        track = np.array(track)
        steps = np.diff(track[:, :2], axis=0)
        # 95 % of the speed within one control step (here 87 % of the distance).
        assert np.hypot(*steps[0]) > 0.8 * 0.043
        steady = np.hypot(steps[3:, 0], steps[3:, 1])
        np.testing.assert_allclose(steady, 0.043, rtol=0.10)
        np.testing.assert_allclose(np.arctan2(steps[3:, 1], steps[3:, 0]), 0.3, atol=1e-3)
        np.testing.assert_allclose(track[:, 2], 0.3, atol=1e-6)


def test_full_turn_is_1_46_rad_per_second():
    with PhysicsWorld(n_robots=1, n_pucks=0, seed=0) as w:
        w.set_robot_poses(np.array([[0.0, 0.0, 0.0]]))
        w.set_command(0, 0.0, math.pi / 2)
        headings = [0.0]
        for _ in range(10):
            w.step_control()
            headings.append(float(w.robot_poses()[0, 2]))
        rates = np.diff(np.unwrap(headings))[3:] / motion.CONTROL_STEP_S
        np.testing.assert_allclose(rates, 1.46, rtol=0.10)
        # It turns about its centre of mass, 2.44 cm behind the camera.
        com = w.robot_poses()[0, :2] + robot.rotate(robot.COM, w.robot_poses()[0, 2])
        np.testing.assert_allclose(com, robot.COM, atol=1e-3)


def test_reverse_and_stop():
    with PhysicsWorld(n_robots=1, n_pucks=0, seed=0) as w:
        w.set_robot_poses(np.array([[0.3, 0.0, 0.0]]))
        w.set_command(0, -1.0, 0.0)
        for _ in range(5):
            w.step_control()
        x = w.robot_poses()[0, 0]
        assert x < 0.3 - 4 * 0.043 * 0.9
        w.set_command(0, 0.0, 0.0)
        for _ in range(3):
            w.step_control()
        before = w.robot_poses()[0]
        w.step_control()
        np.testing.assert_allclose(w.robot_poses()[0], before, atol=1e-4)


def test_bullet_seconds_counts_part_of_each_control_step():
    with PhysicsWorld(n_robots=2, n_pucks=10, seed=0) as w:
        assert w.bullet_seconds == 0.0
        w.set_command(0, 1.0, 0.2)
        t0 = time.perf_counter()
        for _ in range(20):
            w.step_control()
        wall = time.perf_counter() - t0
        first = w.bullet_seconds
        assert 0.0 < first < wall  # pybullet's steps, without the state reads and checks
        w.enforce_invariants()  # reads and checks only
        assert w.bullet_seconds == first
        w.step_control()
        assert w.bullet_seconds > first


def test_set_command_checks_its_arguments(world):
    with pytest.raises(ValueError, match=r"robot_id must be in 0\.\.3, got 4"):
        world.set_command(4, 1.0, 0.0)
    with pytest.raises(ValueError, match="forward must be in"):
        world.set_command(0, 2.0, 0.0)
    with pytest.raises(ValueError, match="robot_id must be an integer"):
        world.set_command(True, 1.0, 0.0)


# --------------------------------------------------------------------------- #
# The passive gripper
# --------------------------------------------------------------------------- #
def test_gripper_carries_a_puck_forward_and_through_gentle_turns_and_leaves_it_backing_up():
    with PhysicsWorld(n_robots=1, n_pucks=1, seed=0) as w:
        w.set_robot_poses(np.array([[-0.5, -0.5, 0.0]]))
        start = np.array([[-0.5 + robot.GRIPPER_CENTRE_XY_M[0] + 0.02, -0.5]])
        w.set_puck_positions_m(start)

        def offset() -> float:
            grip = _gripper_centres(w.robot_poses())[0]
            return float(np.hypot(*(w.puck_positions_m()[0] - grip)))

        w.set_command(0, 1.0, 0.0)
        for _ in range(10):
            w.step_control()
        pocket_play = robot.GRIPPER_INNER_RADIUS_M - geometry.PUCK_RADIUS_M
        assert offset() < pocket_play + 0.003
        assert w.puck_positions_m()[0, 0] - start[0, 0] > 0.3
        w.set_command(0, 1.0, 0.2)  # a gentle left turn
        for _ in range(15):
            w.step_control()
            assert offset() < pocket_play + 0.003
        assert w.robot_poses()[0, 2] > 0.8
        left_at = w.puck_positions_m()[0].copy()
        w.set_command(0, -1.0, 0.0)
        for _ in range(5):
            w.step_control()
        assert offset() > 0.1
        assert np.hypot(*(w.puck_positions_m()[0] - left_at)) < 0.01
        assert w.faults.total == 0


def test_robots_carrying_pucks_head_on_meet_bow_to_bow():
    with PhysicsWorld(n_robots=2, n_pucks=2, seed=0) as w:
        w.set_robot_poses(np.array([[-0.35, 0.0, 0.0], [0.35, 0.01, math.pi]]))
        grips = _gripper_centres(w.robot_poses())
        w.set_puck_positions_m(grips + np.array([[0.01, 0.0], [-0.01, 0.0]]))
        for k in range(2):
            w.set_command(k, 1.0, 0.0)
        for _ in range(25):
            w.step_control()
            xy = w.puck_positions_m()
            # The bows keep the pucks from being pressed together: they may
            # touch, but not squeeze by 1 mm.
            assert np.hypot(*(xy[0] - xy[1])) > placement.PUCK_SPACING_M - 0.001
        poses = w.robot_poses()
        bow_gap = np.hypot(*(poses[0, :2] - poses[1, :2])) - 2 * (
            robot.GRIPPER_CENTRE_XY_M[0] + robot.GRIPPER_OUTER_RADIUS_M
        )
        assert bow_gap < 0.01  # they did drive into each other
        assert w.faults.total == 0
        assert np.abs(w._robot_state[:, 2] - bodies.ROBOT_REST_Z_M).max() < 1e-3


# --------------------------------------------------------------------------- #
# Invariants
# --------------------------------------------------------------------------- #
def test_no_faults_while_wandering():
    with PhysicsWorld(seed=11) as w:
        _wander(w, np.random.default_rng(11), 2500)
        assert w.faults.as_dict() == {"escapes": 0, "flips": 0, "overlaps": 0}
        assert w.puck_tilts_rad().max() < 1e-6
        assert np.abs(w.puck_lifts_m()).max() < 1e-3


def test_no_faults_while_pushing_pucks_into_walls_and_corners():
    with PhysicsWorld(seed=12) as w:
        _push_to_walls(w, np.random.default_rng(12), 2500)
        assert w.faults.as_dict() == {"escapes": 0, "flips": 0, "overlaps": 0}
        xy = w.puck_positions_m()
        sdf = arena.rounded_square_sdf(
            xy, half_width_m=w.arena_half_width_m, corner_radius_m=w.arena_corner_radius_m
        )
        assert sdf.max() < -geometry.PUCK_RADIUS_M + 0.003  # at most 3 mm into a wall
        assert _min_puck_distance(xy) > placement.PUCK_SPACING_M - invariants.MAX_PUCK_OVERLAP_M


def test_no_faults_in_a_crowded_small_arena():
    with PhysicsWorld(n_robots=4, n_pucks=80, arena_scale=0.8, seed=13) as w:
        _push_to_walls(w, np.random.default_rng(13), 1500)
        assert w.faults.total == 0


def test_an_escaped_puck_is_counted_logged_and_put_back(world, caplog):
    bodies.teleport_puck(
        world.client_id, world.body_ids().pucks[3], (world.arena_half_width_m + 0.05, 0.0)
    )
    with caplog.at_level(logging.WARNING, logger=invariants.__name__):
        found = world.enforce_invariants()
    assert found == invariants.FaultCounts(escapes=1)
    assert world.faults.escapes == 1
    assert "puck 3 escaped the arena" in caplog.text
    assert world.inside_arena(world.puck_positions_m(), clearance_m=geometry.PUCK_RADIUS_M).all()
    assert robot.robot_clearance(world.puck_positions_m()[[3]], world.robot_poses())[0] > 0.03
    world.step_control()
    assert world.faults.total == 1


def test_overlapping_pucks_are_counted_and_separated(world, caplog):
    xy = world.puck_positions_m()
    world.set_puck_positions_m(xy[[5]] + [0.03, 0.0], indices=[6])
    with caplog.at_level(logging.WARNING, logger=invariants.__name__):
        found = world.enforce_invariants()
    assert found == invariants.FaultCounts(overlaps=1)
    assert "pucks 5 and 6 overlap" in caplog.text
    xy = world.puck_positions_m()
    assert np.hypot(*(xy[5] - xy[6])) > placement.PUCK_SPACING_M
    assert world.enforce_invariants().total == 0
    assert world.faults.overlaps == 1


def test_a_tilted_puck_is_counted_and_set_upright(world, caplog):
    body = world.body_ids().pucks[2]
    pos, _ = p.getBasePositionAndOrientation(body, physicsClientId=world.client_id)
    tilted = p.getQuaternionFromEuler([0.3, 0.0, 0.5])
    p.resetBasePositionAndOrientation(body, pos, tilted, physicsClientId=world.client_id)
    with caplog.at_level(logging.WARNING, logger=invariants.__name__):
        world.step_control()
    assert world.faults.as_dict() == {"escapes": 0, "flips": 1, "overlaps": 0}
    assert "puck 2 flipped" in caplog.text
    assert world.puck_tilts_rad()[2] < 1e-9


def test_puck_state_from_bounding_boxes_equals_the_exact_state(world):
    """Pucks are read from their bounding boxes: centres equal to rounding, and any
    tilt (even one far below the 5 degree fault) is seen and read exactly."""
    rng = np.random.default_rng(4)
    for _ in range(40):
        for k in range(world.n_robots):
            world.set_command(k, 1.0, float(rng.normal(0.0, 0.6)))
        world.step_control()
    fast = world.puck_positions_m()
    world._read_state(exact=True)
    assert np.abs(world.puck_positions_m() - fast).max() < 1e-12
    body = world.body_ids().pucks[3]
    pos, _ = p.getBasePositionAndOrientation(body, physicsClientId=world.client_id)
    for tilt in (1e-5, 0.01, 0.05):
        p.resetBasePositionAndOrientation(
            body, pos, p.getQuaternionFromEuler([tilt, 0.0, 0.3]), physicsClientId=world.client_id
        )
        assert world.enforce_invariants().total == 0
        assert world.puck_tilts_rad()[3] == pytest.approx(tilt, rel=1e-6)
        assert world.puck_tilts_rad()[np.arange(world.n_pucks) != 3].max() == 0.0


def test_a_lifted_robot_is_counted_as_flipped(world):
    body = world.body_ids().robots[0]
    pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=world.client_id)
    p.resetBasePositionAndOrientation(
        body, [pos[0], pos[1], pos[2] + 0.05], orn, physicsClientId=world.client_id
    )
    assert world.enforce_invariants() == invariants.FaultCounts(flips=1)
    assert world.enforce_invariants().total == 0


@pytest.mark.parametrize("what", ["gripper", "centre", "tilt"])
def test_a_robot_beyond_the_wall_or_tilted_is_a_fault(world, what):
    """The robots' part of the fault check: a robot whose gripper centre or centre of
    mass is beyond the wall is an escape, a tilted one a flip."""
    body = world.body_ids().robots[1]
    cid = world.client_id
    pos, _ = p.getBasePositionAndOrientation(body, physicsClientId=cid)
    edge = world.arena_half_width_m
    if what == "gripper":  # centre of mass inside, gripper centre 1 cm beyond the wall
        reach = robot.GRIPPER_REACH_M
        new, orn = [edge + 0.01 - reach, 0.0, pos[2]], p.getQuaternionFromEuler([0, 0, 0])
    elif what == "centre":  # facing in, centre of mass 1 cm beyond the wall
        new, orn = [edge + 0.01, 0.0, pos[2]], p.getQuaternionFromEuler([0, 0, math.pi])
    else:
        new, orn = list(pos), p.getQuaternionFromEuler([0.2, 0.0, 0.0])
    p.resetBasePositionAndOrientation(body, new, orn, physicsClientId=cid)
    want = invariants.FaultCounts(flips=1) if what == "tilt" else invariants.FaultCounts(escapes=1)
    assert world.enforce_invariants() == want
    assert world.enforce_invariants().total == 0


def test_robot_poses_equal_the_vectorised_formula(world):
    """robot_poses works robot by robot in plain Python; it must give exactly the
    vectorised yaw and camera offset (bit for bit: trials are reproducible)."""
    rng = np.random.default_rng(2)
    for _ in range(60):
        for k in range(world.n_robots):
            world.set_command(k, float(rng.uniform(-1, 1)), float(rng.normal(0.0, 1.0)))
        world.step_control()
        state = world._robot_state
        theta = bodies.quat_yaw(state[:, 3:7])
        camera = np.array(robot.CAMERA_FROM_COM_XY)
        want = np.column_stack([state[:, :2] + robot.rotate(camera, theta), theta])
        assert np.array_equal(world.robot_poses(), want)
        assert world.robot_pose_rows() == [tuple(r) for r in want.tolist()]


def test_set_commands_is_set_command_per_robot():
    """set_commands (one call for every robot) drives the world exactly as one
    set_command per robot, and sets nothing when any command is invalid."""
    rng = np.random.default_rng(5)
    cmds = [
        [(float(rng.uniform(-1, 1)), float(rng.normal(0.0, 1.0))) for _ in range(4)]
        for _ in range(40)
    ]
    with PhysicsWorld(seed=4, visuals=False) as a, PhysicsWorld(seed=4, visuals=False) as b:
        for step in cmds:
            a.set_commands(step)
            for k, (f, t) in enumerate(step):
                b.set_command(k, f, t)
            a.step_control()
            b.step_control()
        assert np.array_equal(a.puck_positions_m(), b.puck_positions_m())
        assert np.array_equal(a.robot_poses(), b.robot_poses())
        before = list(a._speed_m_s), list(a._rate_rad_s)
        with pytest.raises(ValueError, match="forward"):
            a.set_commands([(1.0, 0.0), (0.5, 0.1), (2.0, 0.0), (0.0, 0.0)])
        with pytest.raises(ValueError, match="4 entries"):
            a.set_commands([(1.0, 0.0)])
        assert (list(a._speed_m_s), list(a._rate_rad_s)) == before


def test_a_small_height_drift_is_held_without_a_fault(world):
    """The world is planar: a body whose height drifts by 0.5-5 mm is put back on
    its height, keeping its position, heading and speed in the plane, and that is
    counted as a hold, not as a fault."""
    cid = world.client_id
    puck, robot = world.body_ids().pucks[2], world.body_ids().robots[1]
    for body, dz in ((puck, 0.001), (robot, -0.002)):
        pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=cid)
        p.resetBasePositionAndOrientation(
            body, [pos[0], pos[1], pos[2] + dz], orn, physicsClientId=cid
        )
        p.resetBaseVelocity(body, [0.05, -0.02, 0.01], [0.0, 0.0, 0.3], physicsClientId=cid)
        assert world.enforce_invariants().total == 0
        new_pos, new_orn = p.getBasePositionAndOrientation(body, physicsClientId=cid)
        assert new_pos == pytest.approx((pos[0], pos[1], pos[2]), abs=1e-12)
        assert new_orn == pytest.approx(orn, abs=1e-12)
        linear, angular = p.getBaseVelocity(body, physicsClientId=cid)
        assert linear == pytest.approx((0.05, -0.02, 0.0))
        assert angular == pytest.approx((0.0, 0.0, 0.3))
    assert world.height_holds == 2
    assert world.faults.total == 0
    # A drift below the hold distance is left alone.
    pos, orn = p.getBasePositionAndOrientation(puck, physicsClientId=cid)
    p.resetBasePositionAndOrientation(
        puck, [pos[0], pos[1], pos[2] + 0.0003], orn, physicsClientId=cid
    )
    world.enforce_invariants()
    assert world.height_holds == 2
    world.reset()
    assert world.height_holds == 0


def test_an_escaped_robot_is_put_back(world, caplog):
    bodies.teleport_robot(
        world.client_id, world.body_ids().robots[1], (world.arena_half_width_m + 0.3, 0.0, 0.0)
    )
    with caplog.at_level(logging.WARNING, logger=invariants.__name__):
        assert world.enforce_invariants() == invariants.FaultCounts(escapes=1)
    assert "robot 1 escaped" in caplog.text
    assert placement.robot_outline_inside(world.arena, world.robot_poses()).all()


# --------------------------------------------------------------------------- #
# Determinism, coexistence and lifecycle
# --------------------------------------------------------------------------- #
def test_same_seed_and_commands_give_bit_identical_worlds():
    commands = np.random.default_rng(99).normal(0.0, 0.5, (400, 4))
    results = []
    for _ in range(2):
        with PhysicsWorld(seed=21) as w:
            for turns in commands:
                for k, turn in enumerate(turns):
                    w.set_command(k, 1.0, float(turn))
                w.step_control()
            results.append((w.puck_positions_m(), w.robot_poses(), w.faults))
    np.testing.assert_array_equal(results[0][0], results[1][0])
    np.testing.assert_array_equal(results[0][1], results[1][1])
    assert results[0][2] == results[1][2]


def test_a_reset_world_replays_a_fresh_one_exactly():
    rng_commands = np.random.default_rng(5).normal(0.0, 0.5, (150, 4))

    def run(w: PhysicsWorld) -> np.ndarray:
        for turns in rng_commands:
            for k, turn in enumerate(turns):
                w.set_command(k, 1.0, float(turn))
            w.step_control()
        return np.concatenate([w.puck_positions_m().ravel(), w.robot_poses().ravel()])

    with PhysicsWorld(seed=8) as fresh:
        expected = run(fresh)
    with PhysicsWorld(seed=3) as reused:
        _wander(reused, np.random.default_rng(0), 50)
        reused.reset(8)
        np.testing.assert_array_equal(run(reused), expected)


def test_several_worlds_coexist_in_one_process():
    with PhysicsWorld(seed=1) as a, PhysicsWorld(seed=1) as b:
        assert a.client_id != b.client_id
        rng_a, rng_b = np.random.default_rng(4), np.random.default_rng(4)
        for _ in range(30):
            _wander(a, rng_a, 1)
            _wander(b, rng_b, 1)
        np.testing.assert_array_equal(a.puck_positions_m(), b.puck_positions_m())
        c = PhysicsWorld(seed=2, n_pucks=5, n_robots=1)
        c.close()
        _wander(a, rng_a, 1)  # closing another world leaves this one working


def test_close_is_idempotent_and_a_closed_world_refuses_work():
    w = PhysicsWorld(seed=0, n_pucks=4, n_robots=1)
    cid = w.client_id
    w.close()
    w.close()
    assert w.client_id == -1
    assert not p.isConnected(physicsClientId=cid)
    with pytest.raises(RuntimeError, match="closed"):
        w.step_control()
    with pytest.raises(RuntimeError, match="closed"):
        w.robot_poses()


# --------------------------------------------------------------------------- #
# Moving bodies on request
# --------------------------------------------------------------------------- #
def test_set_puck_positions_validates_its_input(world):
    with pytest.raises(ValueError, match=r"positions_m must have shape \(2, 2\)"):
        world.set_puck_positions_m(np.zeros((3, 2)), indices=[0, 1])
    with pytest.raises(ValueError, match="inside the arena"):
        world.set_puck_positions_m(np.array([[0.93, 0.0]]), indices=[0])
    with pytest.raises(ValueError, match="must not repeat"):
        world.set_puck_positions_m(np.zeros((2, 2)), indices=[1, 1])
    with pytest.raises(ValueError, match=r"indices must lie in 0\.\.39"):
        world.set_puck_positions_m(np.zeros((1, 2)), indices=[40])
    world.set_puck_positions_m(np.array([[0.1, 0.2]]), indices=[0])
    np.testing.assert_allclose(world.puck_positions_m()[0], [0.1, 0.2])


def test_set_robot_poses_moves_the_camera_origin(world):
    world.set_robot_poses(np.array([[0.2, -0.3, 1.0]]), indices=[2])
    np.testing.assert_allclose(world.robot_poses()[2], [0.2, -0.3, 1.0], atol=1e-9)
    with pytest.raises(ValueError, match="inside the arena"):
        world.set_robot_poses(np.array([[0.9, 0.0, 0.0]]), indices=[0])


def test_relocate_pucks_randomly_finds_free_spots(world):
    world.relocate_pucks_randomly(range(40), np.random.default_rng(3))
    xy = world.puck_positions_m()
    assert _min_puck_distance(xy) >= placement.PUCK_SPACING_M
    assert robot.robot_clearance(xy, world.robot_poses()).min() >= geometry.PUCK_RADIUS_M
    with pytest.raises(ValueError, match=r"numpy\.random\.Generator"):
        world.relocate_pucks_randomly([0], rng=0)


def test_a_scaled_arena_has_its_walls_where_the_geometry_says():
    with PhysicsWorld(arena_scale=2.0, n_pucks=20, seed=4) as w:
        half = w.arena_half_width_m
        assert half == pytest.approx(1.87)
        angles = np.linspace(0.0, 2.0 * math.pi, 360, endpoint=False)
        z = 0.1
        starts = [[0.0, 0.0, z]] * len(angles)
        ends = [[3.0 * half * math.cos(a), 3.0 * half * math.sin(a), z] for a in angles]
        hits = p.rayTestBatch(starts, ends, physicsClientId=w.client_id)
        boxes = set(w.body_ids().wall_boxes) | set(w.body_ids().robots) | set(w.body_ids().pucks)
        wall_hits = np.array([h[3][:2] for h in hits if h[0] in set(w.body_ids().wall_boxes)])
        assert all(h[0] in boxes for h in hits)
        sdf = arena.rounded_square_sdf(
            wall_hits, half_width_m=half, corner_radius_m=w.arena_corner_radius_m
        )
        assert np.abs(sdf).max() < 0.002
