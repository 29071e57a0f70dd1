"""Swarms of 8 robots (and 16 for the learning environment): the learning environments,
a trial with the rendered camera, the trace, and the SRV-1 emulator path.

8 robots once broke the projected camera (a ``cv2.remap`` map wider than
``SHRT_MAX``); these tests keep the other paths honest at that size.  The
emulator's end-to-end cases are in ``tests/srv1_emulator_cases.py`` and run
in a pytest process of their own, as ``tests/test_srv1_emulator.py`` says why.
"""

from __future__ import annotations

import csv
import logging
import math
import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO

gymnasium = pytest.importorskip("gymnasium")
pytest.importorskip("pettingzoo")

from behaviours import BehaviourReport  # noqa: E402
from platforms.base import WorldState  # noqa: E402
from platforms.srv1.emulator import OverheadSpec, overhead_camera  # noqa: E402
from platforms.srv1.platform import smallest_tag_side_px  # noqa: E402
from platforms.srv1.tracker import MIN_DECIMATED_TAG_PX  # noqa: E402
from tools.config import config_from_dict  # noqa: E402
from tools.rl import SortingEnv, SortingParallelEnv, behaviour_policy  # noqa: E402
from tools.trial import run_trial  # noqa: E402
from tools.viewer.trace import TraceWriter, read_trace  # noqa: E402
from visionmap.geometry import ARENA_CORNER_RADIUS_M, ARENA_WIDTH_M  # noqa: E402

WORLD = {"pucks": {"count": 20, "colours": 2}}
FAULTS = {"escapes": 0, "flips": 0, "overlaps": 0}


@pytest.mark.parametrize("n", [8, 16])
def test_the_gymnasium_env_gives_each_robot_its_own_observation_and_action(n):
    env = SortingEnv(**WORLD, robots={"count": n}, max_steps=3)
    obs, info = env.reset(seed=3)
    assert obs["map"].shape == (n, 4, 32, 20) and env.action_space.shape == (n, 2)
    assert obs["carrying"].shape == (n, 2) and obs["pose"].shape == (n, 5)
    assert env.observation_space.contains(obs)
    start = env.world.platform.world_state().robot_poses
    h = env.world.platform.arena_half_width_m
    assert (obs["pose"][:, 4] == 1).all()  # every robot localised, each at its own pose
    assert np.abs(obs["pose"][:, :2] * h - start[:, :2]).max() < 1e-5
    assert len(np.unique(obs["pose"][:, :2].round(4), axis=0)) == n
    # Only robot k drives: its action is its own and nobody else's.
    k = n - 3
    action = np.zeros((n, 2))
    action[k, 0] = 1.0
    for step in range(1, 4):
        obs, reward, terminated, truncated, info = env.step(action)
        assert isinstance(reward, float) and not terminated and truncated == (step == 3)
        assert info["step"] == step and info["faults"] == FAULTS
    moved_m = np.hypot(*(env.world.platform.world_state().robot_poses - start)[:, :2].T)
    assert moved_m[k] > 0.05 and np.delete(moved_m, k).max() < 0.005, moved_m
    env.close()


def test_the_parallel_env_has_an_agent_per_robot_and_a_behaviour_drives_all_8():
    env = SortingParallelEnv(**WORLD, robots={"count": 8}, max_steps=4)
    agents = [f"robot_{i}" for i in range(8)]
    assert env.possible_agents == agents
    policy = behaviour_policy(env, "cachecons")
    obs, infos = env.reset(seed=1)
    assert list(obs) == agents and list(infos) == agents
    poses = [infos[a]["observation"].pose_m_rad for a in agents]
    assert len({p[:2] for p in poses}) == 8  # each agent's own robot
    steps = 0
    while env.agents:
        actions = policy(obs, infos)
        assert list(actions) == agents
        obs, rewards, terms, truncs, infos = env.step(actions)
        steps += 1
        for d in (obs, rewards, terms, truncs, infos):
            assert list(d) == agents
        assert all(env.observation_space(a).contains(obs[a]) for a in agents)
        assert len(set(rewards.values())) == 1 and not any(terms.values())
        assert all(infos[a]["step"] == steps and infos[a]["faults"] == FAULTS for a in agents)
        assert all(infos[a]["observation"].local_map is not None for a in agents)
    assert steps == 4 and all(truncs.values()) and env.agents == []
    assert len(policy.reports()) == 8
    env.close()


def test_image_observations_of_8_robots_with_the_rendered_camera():
    env = SortingEnv(**WORLD, robots={"count": 8}, camera={"type": "rendered"}, obs_type="image")
    obs, _ = env.reset(seed=0)
    assert obs["image"].shape == (8, 120, 160, 3) and obs["image"].dtype == np.uint8
    assert len({img.tobytes() for img in obs["image"]}) == 8  # 8 views, not one repeated
    obs, _, _, _, info = env.step(np.zeros((8, 2)))
    assert env.observation_space.contains(obs) and info["faults"] == FAULTS
    env.close()


def test_a_short_trial_with_the_rendered_camera_at_8_robots(tmp_path):
    cfg = config_from_dict(
        {
            **WORLD,
            "robots": {"count": 8},
            "camera": {"type": "rendered"},
            "steps": 10,
            "seed": 2,
            "outputs": {"every": 5, "trace_every": 5, "progress": False},
        }
    )
    res = run_trial(cfg, tmp_path, progress=False)
    s = res.summary
    assert s["status"] == "complete" and s["complete"] is True
    assert s["steps_done"] == s["steps_planned"] == 10
    assert s["faults"] == FAULTS and s["timings_s"]["camera"] > 0
    assert len(res.pc) == 3
    with open(tmp_path / "robots.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert {(int(r["step"]), int(r["robot"])) for r in rows} == {
        (k, i) for k in (0, 5, 10) for i in range(8)
    }
    assert len(rows) == 24 and all(math.isfinite(float(r["x_m"])) for r in rows)
    assert len({(r["x_m"], r["y_m"]) for r in rows if r["step"] == "0"}) == 8
    trace = read_trace(tmp_path)
    assert trace.robot_poses.shape == (3, 8, 3) and trace.puck_xy_m.shape == (3, 20, 2)


def test_the_trace_keeps_puck_slots_by_colour_when_a_platform_sees_fewer_or_more(tmp_path, caplog):
    """The srv1 platform's overhead camera misses the pucks that robots hide, so its
    world has fewer pucks at some steps (with 8 robots, at most of them)."""
    meta = {
        "every": 1,
        "steps_planned": 3,
        "colours": ["red", "green"],
        "colour_rgb": [[1, 0, 0], [0, 1, 0]],
        "puck_colour": [0, 0, 1, 1, 1],
        "n_pucks": 5,
        "n_robots": 1,
    }
    w = TraceWriter(tmp_path, meta, flush_every_s=1e9)
    report = [BehaviourReport.without_caches("PU_SCAN", 2)]

    def world(xy, colour):
        xy = np.asarray(xy, float).reshape(-1, 2)
        return WorldState(xy, np.array(colour), np.zeros((1, 3)), np.array([False]), 0)

    all_five = np.arange(10).reshape(5, 2) / 10
    w.record(0, world(all_five, [0, 0, 1, 1, 1]), report)
    w.record(1, world([[1, 1], [2, 2], [3, 3]], [0, 1, 1]), report)
    with caplog.at_level(logging.WARNING, "tools.viewer.trace"):
        w.record(2, world(np.arange(14).reshape(7, 2), [0, 0, 0, 1, 1, 1, 1]), report)
    w.close()
    t = read_trace(tmp_path)
    assert t.puck_xy_m.shape == (3, 5, 2)
    assert np.array_equal(t.puck_xy_m[0], all_five.astype(np.float32))
    nan = [np.nan, np.nan]
    assert np.array_equal(t.puck_xy_m[1], [[1, 1], nan, [2, 2], [3, 3], nan], equal_nan=True)
    assert t.puck_xy_m[2].tolist() == [[0, 1], [2, 3], [6, 7], [8, 9], [10, 11]]
    assert "step 2: 2 pucks more of a colour than at the start" in caplog.text


@pytest.mark.parametrize(("scale", "size"), [(0.5, 512), (1.0, 512), (1.0, 1024), (1.5, 1024)])
def test_the_smallest_tag_side_is_what_the_overhead_camera_sees(scale, size):
    spec = OverheadSpec(image_size=(size, size))
    half_m, r_m = ARENA_WIDTH_M * scale / 2, ARENA_CORNER_RADIUS_M * scale
    cam = overhead_camera(spec, half_m)
    got = smallest_tag_side_px(
        cam.image_to_plane(spec.tag_height_m),
        spec.tag_size_m,
        half_width_m=half_m,
        corner_radius_m=r_m,
    )
    # The reference: project tag squares at the arena's corner-most points.
    e, s = half_m - r_m + r_m / math.sqrt(2), spec.tag_size_m / 2
    sides = []
    for cx, cy in [(0, 0), (-e, -e), (-e, e), (e, -e), (e, e)]:
        square = [[cx - s, cy - s], [cx + s, cy - s], [cx + s, cy + s], [cx - s, cy + s]]
        uv = cam.project(np.c_[square, np.full(4, spec.tag_height_m)])
        sides.append(np.linalg.norm(np.roll(uv, -1, axis=0) - uv, axis=1).mean())
    assert got == pytest.approx(min(sides), rel=1e-9)
    # The far corner (the camera tilts towards +y) sees the smallest tags.
    assert min(sides) in sides[2::2]
    # 8 robots need the standard arena; a 512 px camera then sees tags too small for
    # the tracker's default quad_decimate of 2, which the emulator then sets to 1.
    assert (got >= 2 * MIN_DECIMATED_TAG_PX) == ((scale, size) in [(0.5, 512), (1.0, 1024)])


def test_the_srv1_emulator_at_8_robots_in_a_process_of_its_own():
    cases = REPO / "tests" / "srv1_emulator_cases.py"
    run = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(cases)]
        + ["-k", "eight_robots or do_not_fit or too_small"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stdout[-4000:] + run.stderr[-2000:]
    assert "4 passed" in run.stdout.splitlines()[-1]
