"""The simulated platform: conformance, invariants, cameras, calibration, determinism."""

import logging

import numpy as np
import pytest

from behaviours import BehaviourContext, Command, make_behaviour
from platforms import PLATFORMS, WorldSpec, make_platform
from platforms.conformance import check_platform
from platforms.pybullet_sim import PyBulletSim
from visionmap import labels as L

logging.getLogger("platforms.pybullet_sim").setLevel(logging.ERROR)


# srv1 needs robots, or its emulator: tests/test_srv1_emulator.py checks it there.
@pytest.mark.parametrize("name", [n for n in PLATFORMS.names() if n != "srv1"])
@pytest.mark.parametrize("camera", ["projected", "rendered"])
def test_platform_conformance(name, camera):
    spec = WorldSpec(n_robots=2, n_pucks=10, camera={"type": camera})
    try:
        PLATFORMS.get(name).check_spec(spec, {})
    except ValueError as e:  # e.g. the tests' plane has no rendered camera
        pytest.skip(f"{name} does not offer this: {e}")
    check_platform(lambda: make_platform(name, spec), steps=6, name=name)


def test_importing_platforms_does_not_import_pybullet():
    import subprocess
    import sys

    code = "import sys, platforms, behaviours, visionmap; print('pybullet' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


@pytest.mark.parametrize("camera", ["projected", "rendered"])
def test_observation_shapes(camera):
    with PyBulletSim(n_robots=4, n_pucks=40, n_colours=2, camera=camera, seed=0) as sim:
        obs = sim.observe(0)
        if camera == "rendered":
            assert obs.image.shape == (120, 160, 3)
        else:
            assert obs.image.shape == (120, 160)
            assert set(np.unique(obs.image)) <= {L.FLOOR, L.OBSTACLE, L.ROBOT, L.UNSEEN, 3, 4}
        assert obs.image.dtype == np.uint8
        assert len(obs.pose_m_rad) == 3
        assert obs.local_map is not None
        sim.act(0, Command(forward=1.0, turn_rad=0.2))
        sim.step()
        st = sim.world_state()
        assert st.puck_xy_m.shape == (40, 2) and st.robot_poses.shape == (4, 3)
        assert np.bincount(st.puck_colour).tolist() == [20, 20]
        assert sim.faults.as_dict() == {"escapes": 0, "flips": 0, "overlaps": 0}


def _run(sim, steps, seed=0):
    colours = sim.colours
    bs = [
        make_behaviour("cachecons", context=BehaviourContext(colours, robot_index=i))
        for i in range(sim.n_robots)
    ]
    rngs = [np.random.default_rng([seed, i]) for i in range(sim.n_robots)]
    poses = []
    for _ in range(steps):
        obs = sim.observe_all()
        for i, b in enumerate(bs):
            sim.act(i, b.step(obs[i], rngs[i]))
        sim.step()
        poses.append(sim.world_state().robot_poses.copy())
    return np.array(poses)


def test_invariants_hold_over_a_sorting_run():
    with PyBulletSim(n_robots=4, n_pucks=40, n_colours=2, seed=3) as sim:
        _run(sim, 2500)
        assert sim.faults.as_dict() == {"escapes": 0, "flips": 0, "overlaps": 0}
        st = sim.world_state()
        inside = sim.world.inside_arena(st.puck_xy_m)
        assert inside.all()
        # The swarm sorts: the largest cluster of each colour has grown.
        from tools.metrics import percentage_completion

        assert percentage_completion(st.puck_xy_m, st.puck_colour, n_colours=2)[0] > 40


def test_same_seed_same_trajectory():
    runs = []
    for _ in range(2):
        with PyBulletSim(n_robots=4, n_pucks=40, n_colours=2, seed=11) as sim:
            runs.append(_run(sim, 300))
    assert np.array_equal(runs[0], runs[1])
    with PyBulletSim(n_robots=4, n_pucks=40, n_colours=2, seed=12) as sim:
        other = _run(sim, 300)
    assert not np.array_equal(runs[0], other)


def test_same_seed_same_rendered_images():
    imgs = []
    for _ in range(2):
        with PyBulletSim(n_robots=2, n_pucks=20, n_colours=2, camera="rendered", seed=5) as sim:
            for _ in range(5):
                for i in range(2):
                    sim.act(i, Command(1.0, 0.3))
                sim.step()
            imgs.append(np.stack([o.image for o in sim.observe_all()]))
    assert np.array_equal(imgs[0], imgs[1])


def test_rendered_and_projected_cameras_agree():
    """For random scenes, the pucks that both cameras report within 35 cm match
    within 2 cm.  Only pucks cut by the view's edge (2.5-35.6 cm ahead, +-30.5 cm)
    can be reported by one camera alone: there the visible slivers differ."""
    rend = PyBulletSim(n_robots=4, n_pucks=40, n_colours=2, camera="rendered", seed=0)
    proj = PyBulletSim(n_robots=4, n_pucks=40, n_colours=2, camera="projected", seed=0)
    dist, alone = [], []
    try:
        for seed in range(12):
            rend.reset(seed)
            proj.reset(seed)
            for a, b in zip(rend.observe_all(), proj.observe_all(), strict=True):
                ra, pb = a.local_map.pucks_xy_m(), b.local_map.pucks_xy_m()
                for src, dst in ((pb, ra), (ra, pb)):
                    for q in src:
                        if np.hypot(*q) > 0.35:
                            continue
                        d = np.min(np.hypot(*(dst - q).T)) if len(dst) else np.inf
                        if d < 0.02:
                            dist.append(d)
                        else:
                            alone.append(q)
    finally:
        rend.close()
        proj.close()
    assert len(dist) > 150
    assert len(alone) / (len(dist) + len(alone)) < 0.06
    for x, y in alone:  # within 4.5 cm of the view's edge
        assert x < 0.075 or x > 0.29 or abs(y) > 0.25, (x, y)
    assert np.median(dist) < 0.01


def test_view_region_is_a_setting():
    with (
        PyBulletSim(n_robots=1, n_pucks=1, n_colours=1, seed=0) as paper,
        PyBulletSim(
            n_robots=1, n_pucks=1, n_colours=1, seed=0, view="range", max_range_m=0.8
        ) as far,
    ):
        g = paper.calibration.lut.reshape(-1, 2)
        ok = np.isfinite(g[:, 0])
        assert g[ok, 0].max() < 0.36 and np.abs(g[ok, 1]).max() < 0.31
        gf = far.calibration.lut.reshape(-1, 2)
        okf = np.isfinite(gf[:, 0])
        assert np.hypot(gf[okf, 0], gf[okf, 1]).max() > 0.6
        assert okf.sum() > ok.sum()
        for sim in (paper, far):
            sim.world.set_robot_poses(np.array([[0.0, 0.0, 0.0]]))
            sim.world.set_puck_positions_m(np.array([[0.40, 0.0]]))
        assert len(paper.observe(0).local_map.pucks) == 0
        assert len(far.observe(0).local_map.pucks) == 1


def test_carrying_is_perceived():
    with PyBulletSim(n_robots=1, n_pucks=1, n_colours=1, seed=0) as sim:
        sim.world.set_robot_poses(np.array([[0.0, 0.0, 0.0]]))
        sim.world.set_puck_positions_m(np.array([[0.3, 0.0]]))
        carried = []
        for _ in range(12):
            sim.act(0, Command(1.0, 0.0))
            sim.step()
            carried.append(sim.observe(0).local_map.carried)
        assert carried[-1] == "red"
        for _ in range(8):
            sim.act(0, Command(-1.0, 0.0))
            sim.step()
        assert sim.observe(0).local_map.carried is None


def test_disturbances():
    with PyBulletSim(n_robots=4, n_pucks=40, n_colours=1, seed=2) as sim:
        rng = np.random.default_rng(0)
        before = sim.world_state().puck_xy_m
        sim.shift_pucks(1.0, rng)
        after = sim.world_state().puck_xy_m
        assert not np.allclose(before, after)
        assert sim.world.inside_arena(after, clearance_m=0.03).all()
        d = -before.sum(axis=0) / np.linalg.norm(before.sum(axis=0))
        moved = np.linalg.norm(after - before, axis=1)
        shifted = np.isclose(moved, 1.0, atol=1e-6)
        assert shifted.any()
        assert np.allclose((after - before)[shifted], d, atol=1e-6)
        sim.reinsert_pucks(rng)
        assert not np.allclose(after, sim.world_state().puck_xy_m)
        sim.step()
        assert sim.faults.total == 0


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"arena_scale": -1.0}, r"arena_scale must be in \(0, 16\]"),
        ({"n_pucks": 5000}, "pucks"),
        ({"n_colours": 9}, "n_colours must be in 1..8"),
        ({"camera": "fisheye"}, "camera must be one of"),
        ({"view": "everything"}, "view mode must be 'paper' or 'range'"),
    ],
)
def test_bad_configuration_values(kwargs, message):
    with pytest.raises(ValueError, match=message):
        PyBulletSim(**kwargs)


def test_self_calibration_round_trip(tmp_path):
    from tools.calibration.sim_calibrate import run_sim_calibrate

    rep = run_sim_calibrate(tmp_path)
    assert rep.found == 28
    assert np.max(rep.loo_m) < 0.01  # leave-one-out under 1 cm
    assert np.median(rep.lut_error_m) < 0.005  # against the simulator's true camera
    assert rep.calibration.gripper_hole.sum() > 100 and rep.calibration.gripper_body.sum() > 500
    from platforms.pybullet_sim.sim import default_calibration_path
    from visionmap import calibration as C

    stored = C.load(default_calibration_path())
    assert np.allclose(stored.lut, rep.calibration.lut, equal_nan=True, atol=1e-5)


def test_projected_raster_redraw_matches_a_fresh_draw():
    """The raster is reset incrementally (only last step's cells); that must equal
    drawing the same state onto a fresh base."""
    from platforms.pybullet_sim.cameras import ProjectedCamera

    with PyBulletSim(n_robots=4, n_pucks=40, n_colours=2, camera="projected", seed=3) as sim:
        cam = sim._projected
        rng = np.random.default_rng(0)
        for _ in range(30):
            for i in range(4):
                sim.act(i, Command(forward=1.0, turn_rad=float(rng.normal(0, 0.5))))
            sim.observe_all()
            sim.step()
            xy = sim.world.puck_positions_m()
            poses = sim.world.robot_poses()
            cam.draw(xy, sim.world.puck_colours, poses, disc_radius_m=0.021)
            fresh = ProjectedCamera(
                cam.cal, half_width_m=cam.half_width_m, corner_radius_m=sim.arena_corner_radius_m
            )
            fresh.draw(xy, sim.world.puck_colours, poses, disc_radius_m=0.021)
            assert np.array_equal(cam.raster, fresh.raster)
            # Poses as the list of rows the simulator passes: the same raster and samples.
            rows = sim.world.robot_pose_rows()
            listed = ProjectedCamera(
                cam.cal, half_width_m=cam.half_width_m, corner_radius_m=sim.arena_corner_radius_m
            )
            listed.draw(xy, sim.world.puck_colours, rows, disc_radius_m=0.021)
            assert np.array_equal(listed.raster, fresh.raster)
            assert np.array_equal(listed.samples(rows), fresh.samples(poses))


def test_projected_raster_redraw_restores_walls_under_discs():
    """A disc drawn over the wall (not only floor in the base raster) is reset from the
    base raster, not to floor, when it moves on."""
    from platforms.pybullet_sim.cameras import ProjectedCamera

    with PyBulletSim(n_robots=1, n_pucks=2, n_colours=2, camera="projected", seed=0) as sim:
        cam = sim._projected
        half = cam.half_width_m
        poses = np.array([[0.0, 0.0, 0.0]])
        colours = np.array([0, 1])
        wall = np.array([[half - 0.005, 0.0], [0.3, 0.3]])  # the first disc over the wall
        inside = np.array([[0.2, 0.0], [0.3, 0.3]])
        for a, b in ((inside, wall), (wall, inside), (wall, wall)):
            cam.draw(a, colours, poses, disc_radius_m=0.021)
            cam.draw(b, colours, poses, disc_radius_m=0.021)
            fresh = ProjectedCamera(
                cam.cal, half_width_m=half, corner_radius_m=sim.arena_corner_radius_m
            )
            fresh.draw(b, colours, poses, disc_radius_m=0.021)
            assert np.array_equal(cam.raster, fresh.raster)
        # And the wall cells under the first disc hold the wall again once it has gone.
        cam.draw(inside, colours, poses, disc_radius_m=0.021)
        assert np.array_equal(cam.raster == L.OBSTACLE, cam.base == L.OBSTACLE)


def test_perception_does_not_depend_on_opencv_threads():
    """Blobs are renumbered in raster order, so OpenCV's parallel labelling (which
    numbers components differently) gives the same local maps as its serial one."""
    import cv2

    before = cv2.getNumThreads()
    maps = {}
    try:
        for threads in (1, 2):
            cv2.setNumThreads(threads)
            with PyBulletSim(n_robots=4, n_pucks=40, n_colours=2, seed=7) as sim:
                got = []
                for _ in range(40):
                    obs = sim.observe_all()
                    got.append([(o.local_map.pucks, o.local_map.clusters) for o in obs])
                    for i in range(4):
                        sim.act(i, Command(forward=1.0, turn_rad=0.3 * (i - 1.5)))
                    sim.step()
                maps[threads] = got
    finally:
        cv2.setNumThreads(before)
    assert maps[1] == maps[2]
    assert sum(len(p) for step in maps[1] for p, _ in step) > 100


def test_projected_label_images_are_built_on_demand_and_behave_as_observations():
    """The projected camera's label image is built only when read; it equals the
    camera's samples laid out as an image, and the observation copies, pickles and
    ``dataclasses.replace``s like any other."""
    import dataclasses
    import pickle

    from behaviours.contract import Observation

    with PyBulletSim(n_robots=3, n_pucks=20, n_colours=2, camera="projected", seed=2) as sim:
        obs = sim.observe_all()
        assert all("_image" not in o.__dict__ for o in obs)  # nothing built yet
        cam = sim._projected
        want = cam.images(cam.samples(sim.world.robot_poses()))
        for r, o in enumerate(obs):
            assert isinstance(o, Observation) and o.is_labels
            assert np.array_equal(o.image, want[r])
            assert o.image is o.image  # built once
        o = obs[1]
        for other in (pickle.loads(pickle.dumps(o)), dataclasses.replace(o, pose_m_rad=None)):
            assert np.array_equal(other.image, o.image) and other.step == o.step
        assert dataclasses.replace(o, pose_m_rad=None).pose_m_rad is None
        with pytest.raises(dataclasses.FrozenInstanceError):
            o.step = 5  # type: ignore[misc]


def test_only_the_rendered_camera_builds_visual_only_bodies():
    with PyBulletSim(n_robots=2, n_pucks=10, camera="projected", seed=0) as sim:
        assert not sim.world.visuals
    with PyBulletSim(n_robots=2, n_pucks=10, camera="rendered", seed=0) as sim:
        assert sim.world.visuals
    with PyBulletSim(
        n_robots=2, n_pucks=10, camera="projected", seed=0, physics={"visuals": True}
    ) as sim:
        assert sim.world.visuals


def test_the_lazy_label_observation_has_exactly_the_fields_of_observation():
    # _LabelObservation.make fills the instance's __dict__ itself (no dataclass __init__):
    # a field added to Observation must be added there too, or behaviours would miss it.
    import dataclasses
    import inspect
    import pickle

    from behaviours.contract import Observation
    from platforms.pybullet_sim.sim import _LabelObservation

    names = [f.name for f in dataclasses.fields(Observation)]
    assert list(inspect.signature(_LabelObservation.__init__).parameters)[1:] == names
    made = list(inspect.signature(_LabelObservation.make).parameters)
    assert made[:2] == ["source", "robot"] and ["image", *made[2:]] == names

    class Labels:
        def image(self, robot):
            return np.full((2, 3), robot, np.uint8)

    o = _LabelObservation.make(Labels(), 5, (0.1, 0.2, 0.3), 7, None)
    assert {n: getattr(o, n) is not None for n in names} == {
        "image": True,
        "pose_m_rad": True,
        "step": True,
        "local_map": False,
    }
    assert o.image.tolist() == [[5, 5, 5], [5, 5, 5]] and o.step == 7
    moved = dataclasses.replace(o, step=8)
    assert moved.step == 8 and moved.image.tolist() == o.image.tolist()
    copy = pickle.loads(pickle.dumps(o))
    assert type(copy) is Observation and copy.pose_m_rad == (0.1, 0.2, 0.3)
