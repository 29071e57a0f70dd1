"""The whole hardware path without hardware: the srv1 platform against the SRV-1 emulator.

Real sockets on loopback: the emulator (``platforms.srv1.emulator``) serves
emulated robots and an overhead camera from threads of the test process, or
from a ``cachecons srv1-emulator`` subprocess, and the platform talks to them
as it would to robots.  The emulator advances its world per command, so
these runs are deterministic.
"""

from __future__ import annotations

import csv
import json
import logging
import math
import re
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
import yaml
from conftest import REPO

from behaviours import BehaviourContext, Command, make_behaviour
from platforms import PLATFORMS, WorldSpec, make_platform
from platforms.conformance import check_platform
from platforms.srv1 import SRV1Platform, WorldLost
from platforms.srv1.config import parse_config
from platforms.srv1.emulator import (
    Emulator,
    emulator_config_from_dict,
    load_emulator_config,
    make_sim_calibration,
    sim_calibration_path,
)
from tools.config import ConfigError, config_from_dict
from tools.trial import run_trial
from tools.viewer.trace import read_trace
from visionmap import calibration as C

logging.getLogger("platforms.pybullet_sim").setLevel(logging.ERROR)

SMALL = {
    "seed": 0,
    "arena": {"scale": 0.5},
    "pucks": {"count": 10, "colours": 1},
    "robots": [{"port": 0, "tag": 0}, {"port": 0, "tag": 1}],
    "overhead": {"image_size": [512, 512]},
    "drive": {"run_s": 0.21},  # a control step's worth, so that 100 steps sort something
}
"""A small emulated arena: 2 robots, 10 pucks of one colour, half the standard size."""


def small_spec(n_robots: int = 2) -> WorldSpec:
    return WorldSpec(n_robots=n_robots, n_pucks=10, n_colours=1, arena_scale=0.5)


def trial_config(emu: Emulator, steps: int, **platform_overrides) -> dict:
    n = len(emu.robots)
    return {
        "platform": {"name": "srv1", "params": emu.platform_config(**platform_overrides)},
        "steps": steps,
        "arena": {"scale": emu.cfg.arena_scale},
        "pucks": {"count": emu.cfg.n_pucks, "colours": emu.cfg.n_colours},
        "robots": {"count": n},
        "outputs": {"every": 10, "progress": False},
    }


class EmulatedSRV1(SRV1Platform):
    """The srv1 platform with its own emulator, which it stops when it closes."""

    def __init__(self, emulator: Emulator, spec: WorldSpec) -> None:
        self.emulator = emulator
        try:
            super().__init__(parse_config(emulator.platform_config()), spec)
        except BaseException:
            emulator.stop()
            raise

    def close(self) -> None:
        super().close()
        self.emulator.stop()


def test_srv1_is_registered_lazily():
    code = (
        "import sys, platforms; "
        "print('srv1' in platforms.PLATFORMS, 'pupil_apriltags' in sys.modules, "
        "'pybullet' in sys.modules, 'platforms.srv1' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["True", "False", "False", "False"]
    assert PLATFORMS.get("srv1") is SRV1Platform


def test_the_platform_passes_the_conformance_checks_against_the_emulator():
    def make():
        return EmulatedSRV1(Emulator(emulator_config_from_dict(SMALL)).start(), small_spec())

    check_platform(make, steps=5, name="srv1")


def test_cachecons_sorts_through_the_platform_and_the_trial_loop(tmp_path):
    with Emulator(emulator_config_from_dict(SMALL)) as emu:
        cfg = config_from_dict(trial_config(emu, 60))
        res = run_trial(cfg, tmp_path / "t")
    s = res.summary
    assert s["status"] == "complete" and s["steps_done"] == 60
    assert res.pc[-1] > res.pc[0], res.pc  # 30 % -> 50 % here
    # The overhead camera saw every puck and robot: its world state is the emulator's.
    with open(tmp_path / "t" / "pucks.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert {int(r["step"]) for r in rows} == set(range(0, 61, 10))
    assert all(sum(int(r["step"]) == k for r in rows) == 10 for k in range(0, 61, 10))
    with open(tmp_path / "t" / "robots.csv") as fh:
        robots = list(csv.DictReader(fh))
    assert all(math.isfinite(float(r["x_m"])) for r in robots)
    assert {r["state"] for r in robots} - {"PU_SCAN"}
    t = s["timings_s"]
    assert t["grab"] > 0 and t["drive"] > 0 and t["overhead"] > 0
    assert t["robot_0_down"] == 0 and t["robot_1_down"] == 0


def test_the_world_state_is_what_the_emulator_holds():
    with Emulator(emulator_config_from_dict(SMALL)) as emu, EmulatedSRV1(emu, small_spec()) as p:
        for i in range(2):
            p.act(i, Command(1.0, 0.2 * (i + 1)))
        p.step()
        ws = p.world_state()  # looking runs the pending runs first
        xy, colour, poses = emu.arena.state()
        assert np.abs(ws.robot_poses[:, :2] - poses[:, :2]).max() < 0.005
        assert (
            np.abs(
                np.remainder(ws.robot_poses[:, 2] - poses[:, 2] + np.pi, 2 * np.pi) - np.pi
            ).max()
            < 0.03
        )
        d = np.hypot(*(xy[:, None] - ws.puck_xy_m[None]).transpose(2, 0, 1))
        assert len(ws.puck_xy_m) == len(xy) and d.min(axis=1).max() < 0.01
        assert np.array_equal(np.sort(ws.puck_colour), np.sort(colour))
        # Observations: 320x240 images, perceived, and the pose from the tag.
        o = p.observe(0)
        assert o.image.shape == (240, 320, 3) and o.local_map is not None
        assert np.allclose(o.pose_m_rad, ws.robot_poses[0], atol=1e-9)


def test_every_injected_fault_leaves_the_trial_running_and_reported(tmp_path, caplog):
    cfg = emulator_config_from_dict(
        SMALL
        | {
            "arena": {"scale": 0.7},
            "robots": [{"port": 0, "tag": t} for t in range(4)],
            "faults": [
                {"robot": 0, "kind": "silent", "after": 8, "count": 3},
                {"robot": 1, "kind": "slow", "after": 10, "count": 2, "delay_s": 0.5},
                {"robot": 2, "kind": "truncated", "after": 12, "count": 2},
                {"robot": 3, "kind": "wrong_header", "after": 14, "count": 2},
            ],
        }
    )
    with Emulator(cfg) as emu, caplog.at_level(logging.WARNING, "platforms.srv1.platform"):
        trial = trial_config(emu, 24, timeout_s=0.3, retry={"first_s": 0.1, "longest_s": 0.2})
        res = run_trial(config_from_dict(trial), tmp_path / "f")
    s = res.summary
    assert s["status"] == "complete" and s["steps_done"] == 24
    text = caplog.text
    for robot, why in [
        (0, r"reply to b'M'|frame header: got 0 of 10"),  # silence: a timeout
        (1, r"got 0 of"),  # too slow: a timeout
        (2, r"not a whole JPEG"),
        (3, r"does not start with b'##IMJ'"),
    ]:
        assert re.search(rf"robot {robot} is down \(.*({why})", text), f"robot {robot}: {text}"
        assert f"robot {robot} is back after" in text
        assert s["timings_s"][f"robot_{robot}_down"] > 0
    summary = json.loads((tmp_path / "f" / "summary.json").read_text())
    assert summary["status"] == "complete"


def test_a_robot_that_never_answers_is_down_and_the_others_go_on(tmp_path, caplog):
    import socket

    dead = socket.create_server(("127.0.0.1", 0))
    port = dead.getsockname()[1]
    dead.close()  # nobody listens there
    with Emulator(emulator_config_from_dict(SMALL)) as emu:
        params = emu.platform_config(timeout_s=0.3, retry={"first_s": 0.1, "longest_s": 0.2})
        params["robots"][1]["port"] = port
        with caplog.at_level(logging.WARNING, "platforms.srv1.platform"):
            p = SRV1Platform(parse_config(params), small_spec())
        with p:
            assert "robot 1 is down" in caplog.text
            for _ in range(3):
                obs = p.observe_all()
                assert obs[0].local_map is not None
                # A down robot: a grey image (none received yet), no local map; it stops.
                assert obs[1].local_map is None and obs[1].image.shape == (240, 320, 3)
                assert obs[1].pose_m_rad is not None  # the overhead camera still sees it
                b = make_behaviour("cachecons", context=BehaviourContext(("red",)))
                assert b.step(obs[1], np.random.default_rng(0)) == Command(0.0, 0.0)
                for i in range(2):
                    p.act(i, Command(1.0, 0.0))
                p.step()
            assert not p.robot_up(1) and p.robot_up(0)
            assert p.link_stats()["0"]["drives"] == 3 and p.link_stats()["1"]["drives"] == 0
        p.close()  # twice is fine


def test_one_slow_robot_does_not_add_to_the_others():
    # Requests 0-2 are the resolution, the version and reset's stop; 3 is the first grab.
    slow = [{"robot": i, "kind": "slow", "after": 3, "count": 1, "delay_s": 0.5} for i in (0, 1)]
    emu = Emulator(emulator_config_from_dict(SMALL | {"faults": slow})).start()
    with EmulatedSRV1(emu, small_spec()) as p:
        t = time.perf_counter()
        obs = p.observe_all()  # both grabs are half a second late, at once
        dt = time.perf_counter() - t
    assert all(o.local_map is not None for o in obs)
    assert 0.5 <= dt < 0.9, dt  # one robot after the other would take over 1 s


def test_an_overhead_camera_that_fails_is_logged_and_the_robots_go_on(caplog):
    with Emulator(emulator_config_from_dict(SMALL)) as emu:
        params = emu.platform_config()
        params["overhead"]["source"] = "http://127.0.0.1:9/frame.jpg"  # nobody serves it
        params["overhead"]["timeout_s"] = 0.3
        with (
            caplog.at_level(logging.WARNING, "platforms.srv1.platform"),
            SRV1Platform(parse_config(params), small_spec()) as p,
        ):
            obs = p.observe_all()
            ws = p.world_state()
    assert "overhead camera: http://127.0.0.1:9/frame.jpg" in caplog.text
    assert all(o.local_map is not None and o.pose_m_rad is None for o in obs)
    assert len(ws.puck_xy_m) == 0 and np.isnan(ws.robot_poses).all()


def test_frames_at_160x120_and_320x240_with_their_calibrations():
    from platforms.srv1 import SRV1Client
    from visionmap import load_palette, perceive
    from visionmap.palette import builtin_palette_path

    palette = load_palette(builtin_palette_path("sim")).with_colours(1)
    emu = Emulator(emulator_config_from_dict(SMALL)).start()
    with emu, SRV1Client("127.0.0.1", emu.ports[0], timeout_s=2.0) as c:
        assert c.version().startswith("Version - SRV-1 Blackfin")
        for size in ((160, 120), (320, 240)):
            c.set_resolution(*size)
            img = c.grab_image()
            assert img.shape == (size[1], size[0], 3)
            lm = perceive(img, C.load(sim_calibration_path(size)), palette)
            assert lm.grid is not None


def test_none_answering_is_refused():
    with Emulator(emulator_config_from_dict(SMALL)) as emu:
        params = emu.platform_config(timeout_s=0.2)
        for k, r in enumerate(params["robots"]):
            r["port"] = k + 1  # nobody listens on ports 1 and 2
    with pytest.raises(ValueError, match=r"none of the 2 robots answered"):
        SRV1Platform(parse_config(params), small_spec())


def test_an_interrupted_trial_stops_every_robot(tmp_path):
    with Emulator(emulator_config_from_dict(SMALL)) as emu:
        with pytest.raises(KeyboardInterrupt):
            run_trial(config_from_dict(trial_config(emu, 50)), tmp_path / "i", stop_after=5)
        # The last thing each robot got: close()'s stop (zero speeds, no time limit;
        # the trial's drives all last 21 units of 10 ms).
        assert [r.last_drive for r in emu.robots] == [(0, 0, 0), (0, 0, 0)]
        assert all(r.requests > 12 for r in emu.robots)  # 5 steps of grabs and drives
    assert json.loads((tmp_path / "i" / "summary.json").read_text())["status"] == "interrupted"


def _metrics_pc(run_dir) -> list[float]:
    with open(run_dir / "metrics.csv") as fh:
        return [float(r["pc"]) for r in csv.DictReader(fh)]


def test_an_overhead_camera_lost_mid_trial_stops_the_robots_and_fails_the_trial(tmp_path, caplog):
    out = tmp_path / "lost"
    with Emulator(emulator_config_from_dict(SMALL)) as emu:
        cfg = config_from_dict(trial_config(emu, 3000, lost_after_s=0.5))
        cut = threading.Timer(1.5, emu.cut_overhead)
        cut.start()
        with (
            caplog.at_level(logging.WARNING, "platforms.srv1.platform"),
            pytest.raises(WorldLost, match=r"overhead camera http://\S+: no frame for 0\.\d s"),
        ):
            run_trial(cfg, out)
        cut.join()
        # The robots were stopped (zero speeds, no time limit), not left to their last run.
        assert [r.last_drive for r in emu.robots] == [(0, 0, 0), (0, 0, 0)]
    said = [r.getMessage() for r in caplog.records if "overhead camera" in r.getMessage()]
    assert len(said) == 1, said  # one warning, then a count (in the error)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and "overhead camera" in summary["reason"], summary
    pc = _metrics_pc(out)
    assert len(pc) >= 2 and min(pc) > 0  # the pucks last seen are held, not dropped to 0 %
    trace = read_trace(out)
    assert len(trace.steps) >= 2 and np.isfinite(trace.puck_xy_m).all()
    # Real robots cannot replay the trial: no resume, and no refusal that suggests one.
    with pytest.raises(ConfigError, match=r"srv1 platform cannot be resumed.*--overwrite"):
        run_trial(cfg, out, resume=True)
    with pytest.raises(ConfigError, match="already holds a trial") as refused:
        run_trial(cfg, out)
    assert "--resume" not in str(refused.value)


def test_every_robot_lost_mid_trial_fails_the_trial_naming_them(tmp_path, caplog):
    with Emulator(emulator_config_from_dict(SMALL)) as emu:
        params = {"timeout_s": 0.2, "retry": {"first_s": 0.05, "longest_s": 0.1}}
        cfg = config_from_dict(trial_config(emu, 3000, lost_after_s=0.5, **params))
        cut = threading.Timer(1.5, emu.cut_robots)
        cut.start()
        with (
            caplog.at_level(logging.WARNING, "platforms.srv1.platform"),
            pytest.raises(WorldLost, match=r"every robot has been down for 0\.\d s \(robot 0: "),
        ):
            run_trial(cfg, tmp_path / "gone")
        cut.join()
    downs = [r.getMessage() for r in caplog.records if " is down " in r.getMessage()]
    assert len(downs) <= 4, downs  # once per robot going down, not once per step
    summary = json.loads((tmp_path / "gone" / "summary.json").read_text())
    assert summary["status"] == "failed" and "every robot has been down" in summary["reason"]
    assert len(read_trace(tmp_path / "gone").steps) >= 2


def test_lost_after_s_is_checked():
    with Emulator(emulator_config_from_dict(SMALL)) as emu:
        with pytest.raises(ValueError, match=r"lost_after_s: must be a number in \(0, 3600\]"):
            parse_config(emu.platform_config(lost_after_s=0))
        assert parse_config(emu.platform_config()).lost_after_s == 5.0


def test_the_same_behaviour_instance_runs_on_both_platforms():
    ctx = BehaviourContext(("red",), arena_width_m=0.935, robot_index=0)
    b = make_behaviour("cachecons", context=ctx)
    rng = np.random.default_rng(0)
    states = []
    spec = WorldSpec(
        n_robots=2, n_pucks=10, n_colours=1, arena_scale=0.5, camera={"type": "rendered"}
    )
    with make_platform("pybullet_sim", spec) as sim:
        for _ in range(5):
            sim.act(0, b.step(sim.observe(0), rng))
            sim.step()
            states.append(b.report().state)
    with Emulator(emulator_config_from_dict(SMALL)) as emu, EmulatedSRV1(emu, small_spec()) as p:
        for _ in range(5):
            o = p.observe(0)
            assert o.image.shape == (240, 320, 3)  # the robots' 320x240, the simulator's 160x120
            p.act(0, b.step(o, rng))
            p.step()
            states.append(b.report().state)
    assert len(states) == 10 and b.report().cache_points_m.shape == (1, 2)


def test_the_stored_320x240_calibration_is_the_simulated_cameras():
    stored = C.load(sim_calibration_path((320, 240)))
    fresh = make_sim_calibration((320, 240))
    assert np.array_equal(stored.gripper_body, fresh.gripper_body)
    assert np.array_equal(stored.gripper_hole, fresh.gripper_hole)
    both = np.isfinite(stored.lut[..., 0]) & np.isfinite(fresh.lut[..., 0])
    assert np.array_equal(both, np.isfinite(stored.lut[..., 0]))
    assert np.abs(stored.lut[both] - fresh.lut[both]).max() < 1e-4


def test_the_cli_emulator_and_its_configs(tmp_path):
    """``cachecons srv1-emulator`` in a subprocess, the platform config it writes, a short trial."""
    emu_cfg = yaml.safe_load((REPO / "configs" / "srv1" / "emulator.yaml").read_text())
    load_emulator_config(REPO / "configs" / "srv1" / "emulator.yaml")  # the shipped one loads
    emu_cfg["robots"] = [{"port": 0, "tag": r["tag"]} for r in emu_cfg["robots"]]
    emu_cfg["overhead"]["port"] = 0
    (tmp_path / "emu.yaml").write_text(yaml.safe_dump(emu_cfg))
    out = tmp_path / "platform.yaml"
    command = [sys.executable, "-m", "tools.cli", "srv1-emulator", str(tmp_path / "emu.yaml")]
    command += ["--write-platform-config", str(out), "--for-seconds", "120"]
    with (
        open(tmp_path / "stderr.txt", "w") as err,
        subprocess.Popen(command, cwd=REPO, stdout=subprocess.PIPE, stderr=err, text=True) as proc,
    ):
        try:
            line = proc.stdout.readline()
            assert line.startswith("platform config:"), line + (tmp_path / "stderr.txt").read_text()
            assert proc.stdout.readline().startswith("srv1 emulator: 4 robots")
            trial = yaml.safe_load((REPO / "configs" / "srv1" / "trial_emulator.yaml").read_text())
            trial["platform"]["params"]["config"] = str(out)
            trial |= {"steps": 3, "outputs": {"every": 1, "progress": False}}
            res = run_trial(config_from_dict(trial), tmp_path / "t")
            assert res.summary["status"] == "complete"
            assert len(res.pc) == 4 and res.pc[0] > 0
        finally:
            proc.terminate()


EIGHT = SMALL | {
    "arena": {"scale": 1.0},  # 8 robots need more room than SMALL's half-size arena
    "robots": [{"port": 0, "tag": t} for t in (3, 5, 8, 13, 21, 34, 55, 89)],
    "overhead": {"image_size": [512, 512]},  # tags of about 20 px: quad_decimate 2 misses some
}
"""8 robots whose tags are not their indices, in the standard arena seen by a small camera."""


def test_eight_robots_each_get_their_commands_are_seen_and_move(caplog):
    cfg = emulator_config_from_dict(EIGHT)
    spec = WorldSpec(n_robots=8, n_pucks=10, n_colours=1, arena_scale=1.0)
    with (
        Emulator(cfg) as emu,
        caplog.at_level(logging.WARNING, "platforms.srv1.platform"),
        EmulatedSRV1(emu, spec) as p,
    ):
        assert emu.quad_decimate() == 1.0 and emu.tag_side_px() < 30
        assert p.config.overhead.tags.quad_decimate == 1.0
        assert len(set(emu.ports)) == 8
        start = p.world_state().robot_poses
        _, _, truth = emu.arena.state()
        assert np.isfinite(start).all()  # the overhead camera found all 8 tags
        assert np.abs(start[:, :2] - truth[:, :2]).max() < 0.01
        # Robot i turns by (i - 3.5) / 10: each its own command.
        for _ in range(3):
            obs = p.observe_all()
            assert len(obs) == 8 and all(o.local_map is not None for o in obs)
            assert all(o.pose_m_rad is not None for o in obs)
            for i in range(8):
                p.act(i, Command(1.0, (i - 3.5) / 10))
            p.step()
        end = p.world_state().robot_poses
        _, _, truth = emu.arena.state()
        assert [r.last_drive[2] for r in emu.robots] == [21] * 8
        left_minus_right = [r.last_drive[0] - r.last_drive[1] for r in emu.robots]
        assert left_minus_right == sorted(left_minus_right, reverse=True)  # turning left with i
        assert len(set(left_minus_right)) == 8
        moved_m = np.hypot(*(end[:, :2] - start[:, :2]).T)
        assert (moved_m > 0.04).all(), moved_m
        turned = np.remainder(end[:, 2] - start[:, 2] + np.pi, 2 * np.pi) - np.pi
        assert (np.sign(turned) == np.sign(np.arange(8) - 3.5)).all(), turned
        assert np.abs(end[:, :2] - truth[:, :2]).max() < 0.01
        assert all(s["drives"] == 3 and s["up"] == 1.0 for s in p.link_stats().values())
    assert "overhead.tags" not in caplog.text and "is down" not in caplog.text


def test_eight_robots_run_a_trial(tmp_path):
    with Emulator(emulator_config_from_dict(EIGHT)) as emu:
        res = run_trial(config_from_dict(trial_config(emu, 6) | {"seed": 0}), tmp_path / "t")
        assert all(r.requests > 8 for r in emu.robots)  # 6 steps of grabs and drives each
    s = res.summary
    assert s["status"] == "complete" and s["steps_done"] == 6
    assert all(s["timings_s"][f"robot_{i}_down"] == 0 for i in range(8))
    with open(tmp_path / "t" / "robots.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert {(int(r["step"]), int(r["robot"])) for r in rows} == {
        (k, i) for k in (0, 6) for i in range(8)
    }
    assert all(math.isfinite(float(r["x_m"])) for r in rows)
    assert len({(r["x_m"], r["y_m"]) for r in rows if r["step"] == "0"}) == 8


def test_robots_that_do_not_fit_the_emulators_arena_are_refused_naming_the_setting():
    cfg = emulator_config_from_dict(SMALL | {"robots": [{"port": 0} for _ in range(200)]})
    with pytest.raises(ValueError, match=r"^robots: 200 robots are too many"):
        Emulator(cfg)


def test_tags_too_small_for_the_trackers_decimation_are_warned_about(caplog):
    with Emulator(emulator_config_from_dict(EIGHT)) as emu:
        params = emu.platform_config()
        params["overhead"]["tags"]["quad_decimate"] = 2.0  # what the emulator did not choose
        spec = WorldSpec(n_robots=8, n_pucks=10, n_colours=1, arena_scale=1.0)
        with (
            caplog.at_level(logging.WARNING, "platforms.srv1.platform"),
            SRV1Platform(parse_config(params), spec) as p,
        ):
            poses = p.world_state().robot_poses
    assert re.search(r"a tag is 1\d\.\d px across .* 9\.\d px at quad_decimate 2", caplog.text)
    assert "set overhead.tags.quad_decimate to 1.2" in caplog.text
    assert not np.isfinite(poses).all()  # and so it is: some robots are not found
