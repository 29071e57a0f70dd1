"""The platform contract: the trial loop runs on any platform that meets it.

``tests/plane_platform.py`` is a second platform, kinematic and without
pybullet, that meets the base contract and no capability.
"""

import csv
import json
import subprocess
import sys

import pytest
from conftest import REPO
from plane_platform import PlanePlatform, register

from platforms import WorldSpec, make_platform
from platforms.conformance import check_platform
from tools.config import ConfigError, config_from_dict
from tools.trial import run_trial

register()

PLANE_TRIAL = {
    "platform": {"name": "plane"},
    "steps": 200,
    "pucks": {"count": 8, "colours": 2},
    "robots": {"count": 2},
    "outputs": {"every": 20, "snapshots": [200], "progress": False},
}


def test_the_plane_meets_the_contract():
    check_platform(
        lambda: make_platform("plane", WorldSpec(n_robots=2, n_pucks=6)), steps=5, name="plane"
    )


def test_check_platform_names_what_is_missing():
    class Half(PlanePlatform):
        world_state = None  # type: ignore[assignment]

    with pytest.raises(ValueError, match=r"missing: world_state"):
        check_platform(lambda: Half(WorldSpec(n_robots=1, n_pucks=2)), steps=1, name="half")


def test_check_platform_catches_a_broken_world_state():
    class Wrong(PlanePlatform):
        def world_state(self):
            ws = super().world_state()
            return type(ws)(ws.puck_xy_m, ws.puck_colour, ws.robot_poses[:1], ws.carrying, 0)

    with pytest.raises(ValueError, match=r"one pose and one carrying flag per robot"):
        check_platform(lambda: Wrong(WorldSpec(n_robots=2, n_pucks=2)), steps=1, name="wrong")


def test_a_whole_trial_runs_on_the_plane(tmp_path):
    cfg = config_from_dict(PLANE_TRIAL)
    res = run_trial(cfg, tmp_path / "a")
    assert res.summary["status"] == "complete" and res.summary["steps_done"] == 200
    assert res.summary["faults"] == {}  # the plane does not count faults
    with open(tmp_path / "a" / "metrics.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["step"]) for r in rows] == list(range(0, 201, 20))
    assert "escapes" not in rows[0]
    assert all(0.0 < float(r["pc"]) <= 100.0 for r in rows)
    with open(tmp_path / "a" / "robots.csv") as fh:
        robots = list(csv.DictReader(fh))
    assert len(robots) == 2 * len(rows)
    assert {r["state"] for r in robots} - {"PU_SCAN"}  # the behaviour did more than scan
    assert (tmp_path / "a" / "snapshots" / "step_0000200.png").is_file()
    # Deterministic, like every platform must be.
    run_trial(cfg, tmp_path / "b")
    for name in ("metrics.csv", "robots.csv", "pucks.csv"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()


def test_the_trial_loop_never_imports_the_simulator(tmp_path):
    code = f"""
import sys
sys.path.insert(0, {str(REPO / "tests")!r})
from plane_platform import register
register()
from tools.config import config_from_dict
from tools.trial import run_trial
cfg = config_from_dict({PLANE_TRIAL!r} | {{"steps": 20}})
run_trial(cfg, {str(tmp_path / "t")!r})
print("pybullet" in sys.modules)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "False"
    assert json.loads((tmp_path / "t" / "summary.json").read_text())["status"] == "complete"


def test_disturbances_on_a_platform_without_them_are_refused(tmp_path):
    cfg = config_from_dict(PLANE_TRIAL | {"disturbances": {"shift_every": 100}})
    with pytest.raises(ConfigError, match=r"disturbances: platform 'plane' cannot move pucks"):
        run_trial(cfg, tmp_path / "d")


def test_the_platforms_own_checks_run_at_config_time():
    with pytest.raises(ConfigError, match=r"camera.type: the plane has only the projected"):
        config_from_dict(PLANE_TRIAL | {"camera": {"type": "rendered"}})
    with pytest.raises(ConfigError, match=r"platform.params.x: the plane takes no params"):
        config_from_dict(PLANE_TRIAL | {"platform": {"name": "plane", "params": {"x": 1}}})
