"""The trial launcher: configs, outputs, determinism, interrupt and resume, every shipped config."""

import csv
import json
import logging
from pathlib import Path

import pytest
import yaml
from conftest import REPO

from tools.cli import main
from tools.config import ConfigError, TrialConfig, config_from_dict, load_config
from tools.trial import run_trial

logging.getLogger("platforms.pybullet_sim").setLevel(logging.ERROR)
CONFIGS = sorted((REPO / "configs").glob("*.yaml"))


def small(**over) -> TrialConfig:
    d = {
        "steps": 250,
        "pucks": {"count": 16, "colours": 2},
        "robots": {"count": 2},
        "outputs": {"every": 50, "snapshots": [0, 200], "progress": False},
    }
    d.update(over)
    return config_from_dict(d)


@pytest.mark.parametrize(
    ("data", "pattern"),
    [
        ({"behavior": {"name": "bhd"}}, r"behavior: unknown key; did you mean 'behaviour'\?"),
        ({"steps": "many"}, r"steps: must be int, got 'many'"),
        ({"pucks": {"colours": 9}}, r"pucks.colours: must be in 1..8, got 9"),
        ({"pucks": {"colors": 2}}, r"pucks.colors: unknown key; did you mean 'colours'"),
        ({"arena": {"scale": -1}}, r"arena.scale: must be in \(0, 16\], got -1.0"),
        (
            {"behaviour": {"name": "cachecon"}},
            r"behaviour.name: unknown behaviour 'cachecon'; did you mean 'cachecons'",
        ),
        (
            {"behaviour": {"name": "cachecons", "params": {"seperation": "x"}}},
            r"behaviour.params.seperation: unknown parameter; did you mean 'separation'",
        ),
        (
            {"behaviour": {"name": "cachecons", "params": {"separation": "x"}}},
            r"behaviour.params.separation: must be one of "
            r"\['ignore', 'nullify_old', 'accept_isolated', 'accept_larger'\]",
        ),
        (
            {"camera": {"type": "fisheye"}},
            r"camera.type: must be one of projected, rendered, got 'fisheye'",
        ),
        (
            {"platform": {"name": "pybullet"}},
            r"platform.name: unknown platform 'pybullet'; did you mean 'pybullet_sim'",
        ),
        ({"platform": "pybullet_sim"}, r"platform: must be a mapping, got 'pybullet_sim'"),
        (
            {"platform": {"params": {"calibraton": "x.npz"}}},
            r"platform.params.calibraton: unknown parameter; did you mean 'calibration'",
        ),
        ({"camera": {"face_px": 4}}, r"camera.face_px: must be in 8..512, got 4"),
        ({"camera": {"max_range_m": 9}}, r"camera.max_range_m: must be in \(0, 5\], got 9"),
        ({"outputs": {"every": 0}}, r"outputs.every: must be >= 1, got 0"),
    ],
)
def test_config_errors_name_the_path(data, pattern):
    with pytest.raises(ConfigError, match=pattern):
        config_from_dict(data)


def test_config_file_errors(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("steps: [1, 2\n")
    with pytest.raises(ConfigError, match=r"bad\.yaml: not valid YAML"):
        load_config(p)
    p.write_text("robots: {count: 0}\n")
    with pytest.raises(ConfigError, match=r"bad\.yaml: robots.count: must be in 1..256, got 0"):
        load_config(p)
    with pytest.raises(ConfigError, match="no such config file"):
        load_config(tmp_path / "missing.yaml")


def test_defaults_are_the_standard_configuration():
    c = config_from_dict({})
    assert (c.behaviour.name, c.pucks.count, c.pucks.colours, c.robots.count, c.steps) == (
        "cachecons",
        40,
        2,
        4,
        100_000,
    )
    assert (
        load_config(REPO / "configs" / "standard.yaml").to_dict()["pucks"] == c.to_dict()["pucks"]
    )


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.reader(fh))


def test_end_to_end_trial_writes_its_results(tmp_path):
    res = run_trial(small(), tmp_path / "t")
    out = tmp_path / "t"
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "complete" and s["steps_done"] == 250
    assert set(s) >= {"final_pc", "stc", "twc", "wall_time_s", "setup_s", "steps_per_s", "faults"}
    assert 0 < s["setup_s"] < s["wall_time_s"]
    loop_s = s["steps_done"] / s["steps_per_s"]
    assert loop_s == pytest.approx(s["wall_time_s"] - s["setup_s"], abs=0.01)
    assert s["faults"] == {"escapes": 0, "flips": 0, "overlaps": 0}
    m = _rows(out / "metrics.csv")
    assert m[0][:4] == ["step", "pc", "largest_red", "largest_green"]
    assert [r[0] for r in m[1:]] == ["0", "50", "100", "150", "200", "250"]
    robots = _rows(out / "robots.csv")
    assert len(robots) == 1 + 6 * 2 and "cache_x_red" in robots[0]
    assert len(_rows(out / "pucks.csv")) == 1 + 6 * 16
    cfg = yaml.safe_load((out / "config.yaml").read_text())
    assert cfg["seed"] == 0 and cfg["version"] and cfg["config"]["steps"] == 250
    assert (out / "snapshots" / "step_0000200.png").is_file()
    assert res.pc[0] == float(m[1][1])


def test_same_config_and_seed_same_results(tmp_path):
    run_trial(small(), tmp_path / "a")
    run_trial(small(), tmp_path / "b")
    for f in ("metrics.csv", "robots.csv", "pucks.csv"):
        assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes()
    run_trial(small(seed=1), tmp_path / "c")
    assert (tmp_path / "a" / "pucks.csv").read_bytes() != (
        tmp_path / "c" / "pucks.csv"
    ).read_bytes()


def test_trial_runs_opencv_single_threaded_and_restores_its_setting(tmp_path, monkeypatch):
    import cv2

    import tools.trial as T

    inner = T._run_trial
    seen = []

    def spy(*a, **k):
        seen.append(cv2.getNumThreads())
        return inner(*a, **k)

    monkeypatch.setattr(T, "_run_trial", spy)
    before = cv2.getNumThreads()
    try:
        cv2.setNumThreads(2)
        run_trial(small(steps=5, outputs={"snapshots": [], "progress": False}), tmp_path / "t")
        assert seen == [1] and cv2.getNumThreads() == 2
    finally:
        cv2.setNumThreads(before)


def test_interrupt_then_resume(tmp_path):
    cfg = small()
    run_trial(cfg, tmp_path / "whole")
    out = tmp_path / "cut"
    with pytest.raises(KeyboardInterrupt):
        run_trial(cfg, out, stop_after=120)
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "interrupted" and not s["complete"]
    m = _rows(out / "metrics.csv")
    assert [r[0] for r in m[1:]] == ["0", "50", "100"]  # consistent: whole records only
    assert not list(out.glob("*.tmp"))
    with pytest.raises(ConfigError, match="already holds a trial"):
        run_trial(cfg, out)
    with pytest.raises(ConfigError, match="config differs"):
        run_trial(small(steps=300), out, resume=True)
    run_trial(cfg, out, resume=True)
    assert json.loads((out / "summary.json").read_text())["status"] == "complete"
    for f in ("metrics.csv", "robots.csv", "pucks.csv"):
        assert (out / f).read_bytes() == (tmp_path / "whole" / f).read_bytes()


def test_command_line(tmp_path, capsys):
    cfg = REPO / "configs" / "standard.yaml"
    code = main(
        [
            "trial",
            str(cfg),
            "--steps",
            "30",
            "--out",
            str(tmp_path / "r"),
            "--no-progress",
            "--snapshots",
            "0,30",
        ]
    )
    assert code == 0
    assert "final PC" in capsys.readouterr().out
    assert (tmp_path / "r" / "snapshots" / "step_0000030.png").is_file()
    bad = tmp_path / "bad.yaml"
    bad.write_text("pucks: {count: 40, colours: 12}\n")
    assert main(["trial", str(bad), "--out", str(tmp_path / "x")]) == 2
    assert "pucks.colours: must be in 1..8, got 12" in capsys.readouterr().err


def test_video(tmp_path):
    run_trial(
        small(steps=60, outputs={"every": 30, "video": True, "video_every": 5, "progress": False}),
        tmp_path / "v",
    )
    assert (tmp_path / "v" / "video.mp4").stat().st_size > 1000


@pytest.mark.parametrize("path", CONFIGS, ids=[p.stem for p in CONFIGS])
def test_every_shipped_config_runs(path, tmp_path):
    cfg = load_config(
        path, overrides={"steps": 4, "outputs.snapshots": [], "outputs.progress": False}
    )
    res = run_trial(cfg, tmp_path / Path(path).stem)
    assert res.summary["status"] == "complete"
