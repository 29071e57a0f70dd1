"""The learning environments: the checkers of Gymnasium and PettingZoo, determinism,
exactness against the trial loop, the observation encoding against a slow
reference, and the trial's errors for bad configs."""

from __future__ import annotations

import csv
import math
import subprocess
import sys
import warnings

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")
pytest.importorskip("pettingzoo")

from pettingzoo.test import parallel_api_test  # noqa: E402

from behaviours.contract import Command, Observation  # noqa: E402
from tools.config import ConfigError, config_from_dict  # noqa: E402
from tools.rl import (  # noqa: E402
    ENV_ID,
    SortingEnv,
    SortingParallelEnv,
    action_from_command,
    behaviour_policy,
    command_from_action,
)
from tools.rl.config import MapConfig  # noqa: E402
from tools.trial import run_trial  # noqa: E402
from visionmap import labels as L  # noqa: E402

SMALL = {"pucks": {"count": 10, "colours": 2}, "robots": {"count": 2}}


def test_gymnasium_env_checker_passes():
    from gymnasium.utils.env_checker import check_env

    env = gymnasium.make(ENV_ID, **SMALL, max_steps=30).unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env, skip_render_check=False)
    env.close()


def test_pettingzoo_parallel_api_test_passes():
    env = SortingParallelEnv(**SMALL, max_steps=30)
    parallel_api_test(env, num_cycles=40)
    env.close()


def test_the_id_resolves_in_a_fresh_process_through_the_module_prefix():
    code = (
        "import gymnasium\n"
        "env = gymnasium.make('tools.rl:cachecons/Sorting-v0', robots={'count': 3}, max_steps=5)\n"
        "print(env.observation_space['map'].shape, env.action_space.shape)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split("\n")[0] == "(3, 4, 32, 20) (3, 2)"


def run_actions(env, seed, actions):
    obs, _ = env.reset(seed=seed)
    frames, rewards = [obs], []
    for a in actions:
        obs, r, _, _, _ = env.step(a)
        frames.append(obs)
        rewards.append(r)
    return frames, rewards


def test_the_same_seed_and_actions_give_the_same_episode_bit_for_bit():
    rng = np.random.default_rng(7)
    actions = rng.uniform(-1, 1, (40, 2, 2))
    a, b = SortingEnv(**SMALL, max_steps=40), SortingEnv(**SMALL, max_steps=40)
    fa, ra = run_actions(a, 3, actions)
    fb, rb = run_actions(b, 3, actions)
    fc, rc = run_actions(a, 3, actions)  # the same environment, reset again
    for x, y, z in zip(fa, fb, fc, strict=True):
        for k in x:
            assert x[k].tobytes() == y[k].tobytes() == z[k].tobytes()
    assert ra == rb == rc
    fd, _ = run_actions(a, 4, actions)
    assert any(x["pose"].tobytes() != d["pose"].tobytes() for x, d in zip(fa, fd, strict=True))
    a.close()
    b.close()


def test_reset_without_a_seed_uses_the_config_seed_first_and_then_is_deterministic():
    def seeds(env):
        return [env.reset()[1]["seed"] for _ in range(3)]

    a, b = SortingEnv(**SMALL, seed=5, max_steps=5), SortingEnv(**SMALL, seed=5, max_steps=5)
    sa, sb = seeds(a), seeds(b)
    assert sa[0] == 5 and sa == sb and len(set(sa)) == 3
    p = SortingParallelEnv(**SMALL, seed=5, max_steps=5)
    assert p.reset()[1]["robot_0"]["seed"] == 5
    for env in (a, b, p):
        env.close()


def trial_metrics(world, steps, seed, behaviour, params=None):
    cfg = config_from_dict(
        {
            **world,
            "steps": steps,
            "seed": seed,
            "behaviour": {"name": behaviour, "params": params or {}},
            "outputs": {"every": 25, "progress": False, "trace_every": 0},
        }
    )
    import tempfile

    with tempfile.TemporaryDirectory() as out:
        run_trial(cfg, out, progress=False)
        with open(f"{out}/metrics.csv", newline="") as fh:
            return {int(r["step"]): r["pc"] for r in csv.DictReader(fh)}


@pytest.mark.parametrize(
    ("behaviour", "params", "world"),
    [
        ("cachecons", {}, {**SMALL, "robots": {"count": 3}, "disturbances": {"shift_every": 60}}),
        ("probseek", {}, {"pucks": {"count": 12, "colours": 1}, "robots": {"count": 2}}),
        ("cachecons", {"n_informed": 1}, {"pucks": {"count": 12, "colours": 2}}),
    ],
    ids=["cachecons-disturbed", "probseek", "cachecons-informed"],
)
def test_behaviour_policy_reproduces_the_trial_exactly(behaviour, params, world):
    steps, seed = 250, 4
    want = trial_metrics(world, steps, seed, behaviour, params)
    env = SortingParallelEnv(**world, max_steps=steps)  # built with seed 0, reset to 4
    policy = behaviour_policy(env, behaviour, **params)
    obs, infos = env.reset(seed=seed)
    got = {0: f"{infos['robot_0']['pc']:.4f}"}
    while env.agents:
        obs, _, _, _, infos = env.step(policy(obs, infos))
        got[infos["robot_0"]["step"]] = f"{infos['robot_0']['pc']:.4f}"
    assert {s: got[s] for s in want} == want
    assert len(want) == steps // 25 + 1
    env.close()


def test_the_gymnasium_env_is_the_parallel_env_with_a_robot_axis():
    rng = np.random.default_rng(1)
    actions = rng.uniform(-1, 1, (30, 2, 2))
    g = SortingEnv(**SMALL, max_steps=30)
    p = SortingParallelEnv(**SMALL, max_steps=30)
    fg, rg = run_actions(g, 2, actions)
    obs, _ = p.reset(seed=2)
    fp, rp = [obs], []
    for a in actions:
        obs, r, _, _, _ = p.step({"robot_0": a[0], "robot_1": a[1]})
        fp.append(obs)
        rp.append(r["robot_0"])
    for x, y in zip(fg, fp, strict=True):
        for k in x:
            assert np.array_equal(x[k], np.stack([y["robot_0"][k], y["robot_1"][k]]))
    assert rg == rp
    g.close()
    p.close()


def test_the_rewards_of_an_episode_sum_to_the_change_of_pc():
    env = SortingParallelEnv(**SMALL, max_steps=120)
    policy = behaviour_policy(env, "cachecons")
    obs, infos = env.reset(seed=1)
    first, total = infos["robot_0"]["pc"], 0.0
    while env.agents:
        obs, rewards, terms, truncs, infos = env.step(policy(obs, infos))
        assert len(set(rewards.values())) == 1  # shared
        assert not any(terms.values())
        total += rewards["robot_0"]
        assert set(infos["robot_0"]) >= {"pc", "faults", "step", "seed", "observation"}
        assert set(infos["robot_0"]["faults"]) == {"escapes", "flips", "overlaps"}
    assert all(truncs.values()) and env.agents == []
    assert math.isclose(total, (infos["robot_0"]["pc"] - first) / 100, abs_tol=1e-12)
    with pytest.raises(RuntimeError, match="call reset"):
        env.step({})
    env.close()


def test_the_break_penalty_counts_losses_more_and_the_colour_reward_weights_colours():
    env = SortingEnv(**SMALL, max_steps=5, reward={"break_penalty": 2.0})
    assert env.world._reward(-0.1) == pytest.approx(-0.3)
    assert env.world._reward(0.1) == pytest.approx(0.1)
    env.close()
    env = SortingEnv(pucks={"count": 9, "colours": 2}, max_steps=5, reward={"kind": "colour"})
    env.reset(seed=0)
    ws = env.world.platform.world_state()
    counts = np.bincount(ws.puck_colour, minlength=2)
    from tools.metrics import percentage_completion

    _, largest = percentage_completion(ws.puck_xy_m, ws.puck_colour, n_colours=2)
    assert env.world._value == pytest.approx(np.mean(largest / counts))
    env.close()


def test_actions_map_to_commands_that_move_the_robot_as_the_behaviour_would():
    from platforms.pybullet_sim.motion import command_velocities

    rng = np.random.default_rng(0)
    for _ in range(2000):
        c = Command(float(rng.uniform(-1, 1)), float(rng.normal(0, 1.5)))
        back = command_from_action(action_from_command(c))
        assert back.forward == c.forward
        assert command_velocities(back.forward, back.turn_rad) == command_velocities(
            c.forward, c.turn_rad
        )
    assert command_from_action([3.0, -3.0]) == Command(1.0, -1.0)
    with pytest.raises(ValueError, match="finite"):
        command_from_action([math.nan, 0.0])
    with pytest.raises(ValueError, match="shape"):
        command_from_action([0.1, 0.2, 0.3])


def reference_map(obs: Observation, grid: MapConfig, n_colours: int) -> np.ndarray:
    """Slow and plain: each occupancy-grid cell goes to the observation cell its centre is in."""
    rows, cols = grid.shape
    occ = obs.local_map.grid
    hits = np.zeros((rows, cols))
    obstacle = np.zeros((rows, cols))
    seen = np.zeros((rows, cols))
    for gi in range(occ.shape[0]):
        for gj in range(occ.shape[1]):
            x = occ.x_min_m + gj * occ.cell_m
            y = occ.y_max_m - gi * occ.cell_m
            j, i = math.floor(x / grid.cell_m), math.floor((grid.side_m - y) / grid.cell_m)
            if 0 <= i < rows and 0 <= j < cols:
                label = occ.labels[gi, gj]
                hits[i, j] += 1
                obstacle[i, j] += label in (L.OBSTACLE, L.ROBOT)
                seen[i, j] += label != L.UNSEEN
    out = np.zeros((2 + n_colours, rows, cols), np.float32)
    with np.errstate(invalid="ignore", divide="ignore"):
        out[0] = np.where(hits > 0, obstacle / hits, 0)
        out[1] = np.where(hits > 0, seen / hits, 0)
    for p in obs.local_map.pucks:
        j, i = (
            math.floor(p.xy_m[0] / grid.cell_m),
            math.floor((grid.side_m - p.xy_m[1]) / grid.cell_m),
        )
        if not p.in_gripper and 0 <= i < rows and 0 <= j < cols:
            out[2 + p.colour_index, i, j] = 1
    return out


@pytest.mark.parametrize("grid", [MapConfig(), MapConfig(cell_m=0.03, forward_m=0.3, side_m=0.2)])
def test_the_map_encoding_matches_a_slow_reference(grid):
    env = SortingParallelEnv(
        pucks={"count": 40, "colours": 3}, robots={"count": 4}, max_steps=60, map=vars(grid)
    )
    policy = behaviour_policy(env, "cachecons")
    obs, infos = env.reset(seed=2)
    pucks_seen = 0
    while env.agents:
        for agent in env.agents:
            raw = infos[agent]["observation"]
            want = reference_map(raw, grid, 3)
            np.testing.assert_allclose(obs[agent]["map"], want, rtol=0, atol=1e-6)
            pucks_seen += int(want[2:].sum())
        obs, _, _, _, infos = env.step(policy(obs, infos))
    assert pucks_seen > 50  # the scenes held pucks to encode
    env.close()


def test_carrying_and_pose_are_the_robots_own():
    env = SortingParallelEnv(**SMALL, max_steps=200)
    policy = behaviour_policy(env, "cachecons")
    obs, infos = env.reset(seed=0)
    carried = 0
    while env.agents:
        for agent in env.agents:
            raw = infos[agent]["observation"]
            x, y, theta = raw.pose_m_rad
            h = env.world.platform.arena_half_width_m
            np.testing.assert_allclose(
                obs[agent]["pose"], [x / h, y / h, np.cos(theta), np.sin(theta), 1], atol=1e-6
            )
            c = raw.local_map.carried
            want = np.zeros(2, np.float32)
            if c is not None:
                want[env.world.colours.index(c)] = 1
                carried += 1
            assert obs[agent]["carrying"].tolist() == want.tolist()
        obs, _, _, _, infos = env.step(policy(obs, infos))
    assert carried > 0
    env.close()


def test_the_image_observation_is_the_camera_image():
    env = SortingEnv(**SMALL, max_steps=3, obs_type="image")
    obs, _ = env.reset(seed=0)
    assert "map" not in obs
    assert obs["image"].shape == (2, 120, 160) and obs["image"].dtype == np.uint8
    assert np.array_equal(obs["image"][1], env.world.observations[1].image)
    assert env.observation_space.contains(obs)
    env.close()


def test_render_gives_an_overhead_rgb_frame():
    env = SortingEnv(**SMALL, max_steps=3, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (480, 480, 3) and frame.dtype == np.uint8
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 3
    env.close()


@pytest.mark.parametrize(
    ("config", "message"),
    [
        ({"pucks": {"count": -1}}, r"pucks.count: must be in 0..5000, got -1"),
        ({"pucks": {"cuont": 3}}, r"pucks.cuont: unknown key; did you mean 'count'\?"),
        ({"robts": {"count": 2}}, r"robts: unknown key; did you mean 'robots'\?"),
        ({"behaviour": {"name": "bhd"}}, r"behaviour: not an environment setting"),
        ({"steps": 5}, r"steps: not an environment setting: use max_steps"),
        ({"max_steps": 0}, r"max_steps: must be an integer >= 1, got 0"),
        (
            {"obs_type": "imge"},
            r"obs_type: must be one of map, image, got 'imge'; did you mean 'image'\?",
        ),
        ({"reward": {"kind": "pcc"}}, r"reward.kind: must be one of pc, colour"),
        ({"reward": {"break_penalty": -1}}, r"reward.break_penalty: must be in \[0, 100\]"),
        ({"map": {"cell_m": 0}}, r"map.cell_m: must be in \(0, 0.2\], got 0.0"),
        ({"camera": {"type": "fisheye"}}, r"camera.type: must be one of"),
        ({"platform": {"name": "pybulet_sim"}}, r"did you mean 'pybullet_sim'"),
    ],
)
def test_bad_configs_get_the_trials_clear_errors(config, message):
    with pytest.raises(ConfigError, match=message):
        SortingParallelEnv(**config)
    with pytest.raises(ConfigError, match=message):
        gymnasium.make(ENV_ID, **config)


def test_bad_actions_and_seeds_are_refused():
    env = SortingEnv(**SMALL, max_steps=5)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action: must have shape \(2, 2\)"):
        env.step(np.zeros(2))
    with pytest.raises(ValueError, match="seed: must be an integer >= 0"):
        env.reset(seed=-1)
    env.close()
    p = SortingParallelEnv(**SMALL, max_steps=5)
    p.reset(seed=0)
    with pytest.raises(ValueError, match=r"missing \['robot_1'\]"):
        p.step({"robot_0": np.zeros(2)})
    with pytest.raises(KeyError, match="unknown agent 'robot_9'"):
        p.observation_space("robot_9")
    p.close()


def test_behaviour_policy_refuses_what_a_trial_config_refuses():
    env = SortingParallelEnv(**SMALL, max_steps=5)
    with pytest.raises(ConfigError, match=r"behaviour\.name: unknown behaviour 'cachecon'"):
        behaviour_policy(env, "cachecon")
    with pytest.raises(ConfigError, match=r"behaviour\.params"):
        behaviour_policy(env, "cachecons", separation="sometimes")
    env.close()


def test_the_environment_runs_on_a_platform_without_pybullet():
    from plane_platform import register

    register()
    env = SortingParallelEnv(platform={"name": "plane"}, **SMALL, max_steps=20)
    policy = behaviour_policy(env, "cachecons")
    obs, infos = env.reset(seed=0)
    while env.agents:
        obs, _, _, _, infos = env.step(policy(obs, infos))
    assert infos["robot_0"]["faults"] == {}  # the plane does not count faults
    env.close()
    with pytest.raises(ConfigError, match="disturbances: platform 'plane' cannot move pucks"):
        SortingParallelEnv(platform={"name": "plane"}, disturbances={"shift_every": 10})


def test_run_episode_records_pc_every_n_steps_and_scores_it_as_a_trial():
    from tools.metrics import steps_to_completion, time_weighted_completion
    from tools.rl.evaluate import RandomPolicy, run_episode

    env = SortingParallelEnv(**SMALL, max_steps=95)
    ep = run_episode(env, behaviour_policy(env, "cachecons"), 2, every=10)
    assert ep.steps.tolist() == [*range(0, 100, 10)[:10], 95]
    assert ep.stc == steps_to_completion(ep.steps.tolist(), ep.pc.tolist())
    assert ep.twc == time_weighted_completion(ep.steps.tolist(), ep.pc.tolist())
    random = RandomPolicy(env)
    a, b = run_episode(env, random, 3), run_episode(env, random, 3)
    assert a.pc.tolist() == b.pc.tolist()  # the generator restarts from the episode's seed
    env.close()


def test_every_robot_is_one_slot_of_a_stable_baselines3_vec_env():
    pytest.importorskip("stable_baselines3")
    from tools.rl.sb3 import WORLD_SEED_STRIDE, RobotsVecEnv

    venv = RobotsVecEnv(2, seed_base=100, **SMALL, max_steps=4)
    assert venv.num_envs == 4
    obs = venv.reset()
    assert obs["map"].shape == (4, 4, 32, 20)
    seeds = [w.world.seed for w in venv.worlds]
    assert seeds == [100, 100 + WORLD_SEED_STRIDE]
    for _ in range(4):
        venv.step_async(np.zeros((4, 2)))
        obs, rewards, dones, infos = venv.step_wait()
        assert rewards.shape == (4,) and len(infos) == 4
    assert dones.all()
    assert all(i["TimeLimit.truncated"] and "terminal_observation" in i for i in infos)
    assert [w.world.seed for w in venv.worlds] == [101, 101 + WORLD_SEED_STRIDE]
    assert [w.world.step_count for w in venv.worlds] == [0, 0]  # the next episode began
    venv.close()
