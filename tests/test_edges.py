"""Every edge a user meets in the trial launcher: files, kills, configs, resume.

Each test checks the exit code, the message and what the output directory
holds afterwards.
"""

import contextlib
import csv
import errno
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from conftest import REPO
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tools.cli import main
from tools.config import ConfigError, load_config
from tools.rundir import atomic_write
from tools.trial import run_trial

SMALL = {
    "steps": 60,
    "pucks": {"count": 10, "colours": 2},
    "robots": {"count": 2},
    "outputs": {"every": 20, "progress": False},
}


def write_config(tmp_path: Path, data=SMALL, name="small.yaml") -> Path:
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data))
    return p


def run_cli(capsys, *args):
    code = main([str(a) for a in args])
    out = capsys.readouterr()
    return code, out.out, out.err


# ----------------------------------------------------------------------------- configs
@pytest.mark.parametrize(
    ("raw", "pattern"),
    [
        (b"", r"c.yaml: the config file is empty"),
        (b"# only a comment\n", r"c.yaml: the config file is empty"),
        (b"- 1\n- 2\n", r"c.yaml: the top level must be a mapping .*got list"),
        (b"42\n", r"c.yaml: the top level must be a mapping .*got int"),
        (
            b"steps: 5\nseed: 1\nsteps: 7\n",
            r"c.yaml: line 3: duplicate key 'steps' \(first at line 1\)",
        ),
        (
            b"pucks:\n  count: 5\n  colours: 2\n  count: 6\n",
            r"c.yaml: line 4: duplicate key 'count' \(first at line 2\)",
        ),
        (b"steps: 10\nseed: \xff\xfe\n", r"c.yaml: not UTF-8 text \(byte 16 is 0xff\)"),
        (b"steps: [1,\n", r"c.yaml: not valid YAML at line 2"),
    ],
)
def test_bad_config_files(tmp_path, capsys, raw, pattern):
    p = tmp_path / "c.yaml"
    p.write_bytes(raw)
    with pytest.raises(ConfigError, match=pattern):
        load_config(p)
    code, _, err = run_cli(capsys, "trial", p, "--out", tmp_path / "out")
    assert code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_a_config_that_is_a_directory_or_missing(tmp_path, capsys):
    code, _, err = run_cli(capsys, "trial", tmp_path, "--out", tmp_path / "o")
    assert code == 2 and "is a directory, not a config file" in err
    code, _, err = run_cli(capsys, "trial", tmp_path / "nope.yaml")
    assert code == 2 and "nope.yaml: no such config file" in err


@pytest.mark.parametrize(
    ("over", "pattern"),
    [
        ({"pucks": {"count": 3000}}, r"pucks.count: 3000 pucks are too many to place"),
        ({"robots": {"count": 200}}, r"robots.count: 200 robots are too many to place"),
    ],
)
def test_world_building_errors_name_the_yaml_path_and_leave_nothing(
    tmp_path, capsys, over, pattern
):
    p = write_config(tmp_path, SMALL | over)
    code, _, err = run_cli(capsys, "trial", p, "--out", tmp_path / "out")
    assert code == 2
    assert re.search(pattern, err), err
    assert not (tmp_path / "out").exists()


# ----------------------------------------------------------------------------- files
def test_an_output_path_that_is_a_file(tmp_path, capsys):
    p = write_config(tmp_path)
    f = tmp_path / "afile"
    f.write_text("keep me")
    code, _, err = run_cli(capsys, "trial", p, "--out", f)
    assert code == 2 and f"{f}: exists and is not a directory" in err
    code, _, err = run_cli(capsys, "trial", p, "--out", f / "sub")
    assert code == 2 and "Traceback" not in err and str(f) in err
    assert f.read_text() == "keep me"


def test_an_output_path_that_cannot_be_made(tmp_path, capsys):
    p = write_config(tmp_path)
    code, _, err = run_cli(capsys, "trial", p, "--out", "/proc/cachecons-test/out")
    assert code == 2 and "/proc/cachecons-test" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


def test_a_failed_atomic_write_leaves_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    target = tmp_path / "metrics.csv"
    target.write_text("old")

    def full_disk(fh):
        fh.write(b"half")  # the first bytes reach the disk
        raise OSError(errno.ENOSPC, "No space left on device")

    with pytest.raises(OSError, match="No space left") as e:
        atomic_write(target, full_disk)
    assert e.value.filename == str(target)  # the error names the file
    assert target.read_text() == "old"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["metrics.csv"]


def test_running_twice_needs_overwrite_or_resume(tmp_path, capsys):
    p = write_config(tmp_path)
    out = tmp_path / "out"
    assert run_cli(capsys, "trial", p, "--out", out, "--no-progress")[0] == 0
    first = (out / "metrics.csv").read_bytes()
    (out / "notes.txt").write_text("mine")
    code, _, err = run_cli(capsys, "trial", p, "--out", out, "--no-progress")
    assert code == 2
    assert "already holds a trial (status complete)" in err and "--overwrite" in err
    code, _, _ = run_cli(capsys, "trial", p, "--out", out, "--no-progress", "--overwrite", "-v")
    assert code == 0
    assert (out / "metrics.csv").read_bytes() == first
    assert (out / "notes.txt").read_text() == "mine"  # only the trial's own files are replaced


# ----------------------------------------------------------------------------- resume
def test_resume_from_nothing_but_the_config_starts_cleanly(tmp_path):
    cfg = load_config(write_config(tmp_path))
    whole = run_trial(cfg, tmp_path / "whole", progress=False)
    assert whole.summary["status"] == "complete"
    killed = tmp_path / "killed"
    killed.mkdir()
    (killed / "config.yaml").write_bytes((tmp_path / "whole" / "config.yaml").read_bytes())
    res = run_trial(cfg, killed, resume=True, progress=False)
    assert res.summary["status"] == "complete"
    for name in ("metrics.csv", "robots.csv", "pucks.csv"):
        assert (killed / name).read_bytes() == (tmp_path / "whole" / name).read_bytes()
    # And from no directory at all.
    res = run_trial(cfg, tmp_path / "fresh", resume=True, progress=False)
    assert res.summary["status"] == "complete"


def test_a_refused_resume_names_the_keys_that_differ(tmp_path, capsys):
    p = write_config(tmp_path)
    out = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt):
        run_trial(load_config(p), out, stop_after=20, progress=False)
    code, _, err = run_cli(
        capsys, "trial", p, "--out", out, "--resume", "--seed", "3", "--steps", "80"
    )
    assert code == 2
    assert "seed (0 before, 3 now)" in err and "steps (60 before, 80 now)" in err


def _default_sigint() -> None:
    # A job started in the background by a non-interactive shell (a CI runner,
    # nohup ... &) ignores SIGINT, and so would the child: Ctrl-C as a terminal
    # delivers it needs the default disposition back.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _start(args, cwd):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen(
        [sys.executable, "-m", "tools.cli", *map(str, args)],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        preexec_fn=_default_sigint,
    )


@pytest.mark.slow
def test_sigterm_mid_trial_then_the_printed_command_resumes_it(tmp_path):
    p = write_config(tmp_path, SMALL | {"outputs": {"every": 20, "flush_every_s": 0.2}})
    out = tmp_path / "out"
    proc = _start(
        ["trial", p, "--steps", "6000", "--seed", "2", "--out", out, "--no-progress"], REPO
    )
    deadline = time.monotonic() + 120
    while not (out / "metrics.csv").exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    proc.send_signal(signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr
    assert json.loads((out / "summary.json").read_text())["status"] == "interrupted"
    hint = stdout.strip().splitlines()[-1].split("continue with: ")[1]
    assert hint == f"cachecons trial {p} --steps 6000 --seed 2 --out {out} --resume"
    args = hint.split()[1:]
    assert main(args + ["--no-progress"]) == 0
    ref = run_trial(
        load_config(p, overrides={"steps": 6000, "seed": 2}), tmp_path / "ref", progress=False
    )
    assert ref.summary["status"] == "complete"
    for name in ("metrics.csv", "robots.csv", "pucks.csv"):
        assert (out / name).read_bytes() == (tmp_path / "ref" / name).read_bytes()


@pytest.mark.parametrize("delay_s", [0.5, 1.5, 4.0])
def test_ctrl_c_at_any_moment_is_one_line(tmp_path, delay_s):
    """During the imports, the setup or the loop (not the interpreter's own start-up)."""
    p = write_config(tmp_path, SMALL | {"steps": 100000})
    proc = _start(["trial", p, "--out", tmp_path / "out", "--no-progress"], REPO)
    time.sleep(delay_s)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "Traceback" not in stdout
    said = [ln for ln in (stdout + stderr).splitlines() if not ln.startswith("pybullet build")]
    assert len(said) == 1, said
    # Whatever was written can be resumed or holds nothing.
    if (tmp_path / "out" / "config.yaml").exists():
        assert "--resume" in said[0]


@pytest.mark.slow
def test_sigkill_during_setup_then_resume(tmp_path):
    p = write_config(tmp_path)
    out = tmp_path / "out"
    for delay_s in (0.5, 1.5, 3.0):
        proc = _start(["trial", p, "--out", out, "--no-progress"], REPO)
        time.sleep(delay_s)
        proc.kill()
        proc.communicate(timeout=30)
        code = main(["trial", str(p), "--out", str(out), "--no-progress", "--resume"])
        if code == 2:  # the killed run had finished: nothing to resume
            assert json.loads((out / "summary.json").read_text())["status"] == "complete"
        else:
            assert code == 0
        with open(out / "metrics.csv") as fh:
            assert [int(r["step"]) for r in csv.DictReader(fh)] == [0, 20, 40, 60]
        for f in out.iterdir():
            assert not f.name.endswith(".tmp"), f
        for f in list(out.iterdir()):
            if f.is_file():
                f.unlink()


# ----------------------------------------------------------------------------- fuzz
# tmp_path is reused (each example overwrites its file); a loaded CI host may be slow.
FIXTURE_OK = [HealthCheck.function_scoped_fixture, HealthCheck.too_slow]


@settings(max_examples=150, deadline=None, suppress_health_check=FIXTURE_OK)
@given(raw=st.binary(max_size=300))
def test_random_bytes_give_only_config_errors(tmp_path, raw):
    p = tmp_path / "fuzz.yaml"
    p.write_bytes(raw)
    with contextlib.suppress(ConfigError):
        load_config(p)


yaml_values = st.recursive(
    st.none() | st.booleans() | st.integers(-(10**6), 10**6) | st.floats() | st.text(max_size=8),
    lambda inner: (
        st.lists(inner, max_size=3)
        | st.dictionaries(
            st.sampled_from(
                [
                    "steps",
                    "seed",
                    "pucks",
                    "count",
                    "colours",
                    "camera",
                    "type",
                    "behaviour",
                    "name",
                    "params",
                    "platform",
                    "x",
                ]
            ),
            inner,
            max_size=4,
        )
    ),
    max_leaves=12,
)


@settings(max_examples=200, deadline=None, suppress_health_check=FIXTURE_OK)
@given(data=yaml_values)
def test_random_yaml_gives_only_config_errors(tmp_path, data):
    p = tmp_path / "fuzz.yaml"
    p.write_text(yaml.safe_dump(data))
    with contextlib.suppress(ConfigError):
        load_config(p)


# ----------------------------------------------------------------------------- behaviours
def test_behaviours_lists_every_behaviour_and_its_parameters(capsys):
    import dataclasses

    from behaviours import BEHAVIOURS, get_behaviour

    code, out, _ = run_cli(capsys, "behaviours")
    assert code == 0
    for name in BEHAVIOURS.names():
        assert f"\n{name}: " in "\n" + out
        for f in dataclasses.fields(get_behaviour(name).Params):
            assert f"  {f.name} " in out
    code, out, _ = run_cli(capsys, "behaviours", "cachecons")
    assert code == 0 and out.startswith("cachecons: ")
    assert "separation                'accept_larger'" in out and "probseek" not in out
    code, _, err = run_cli(capsys, "behaviours", "cachecon")
    assert code == 2 and "did you mean 'cachecons'" in err


def test_a_trial_with_a_calibration_file_of_ones_own(tmp_path, capsys):
    # The simulated camera's clicks and gripper masks, as `cachecons sim-calibrate` writes them.
    cal = tmp_path / "my_robot.npz"
    sim = REPO / "calib_data" / "sim"
    masks = ["--gripper-body", str(sim / "gripper_body_160x120.png")]
    masks += ["--gripper-hole", str(sim / "gripper_hole_160x120.png")]
    args = [str(sim / "clicks_160x120.csv"), "--image-size", "160x120", *masks, "-o", str(cal)]
    assert main(["calibrate", *args]) == 0
    data = SMALL | {"platform": {"name": "pybullet_sim", "params": {"calibration": str(cal)}}}
    p = write_config(tmp_path, data)
    code, _, err = run_cli(capsys, "trial", p, "--out", tmp_path / "out", "--no-progress")
    assert code == 0, err
    saved = yaml.safe_load((tmp_path / "out" / "config.yaml").read_text())
    assert saved["config"]["platform"]["params"]["calibration"] == str(cal)
    p = write_config(tmp_path, data | {"platform": {"params": {"calibration": "nope.npz"}}})
    code, _, err = run_cli(capsys, "trial", p, "--out", tmp_path / "out2")
    assert code == 2 and "nope.npz" in err and not (tmp_path / "out2").exists()


def test_a_trial_of_an_older_version_resumes_with_newer_settings_at_their_defaults(tmp_path):
    cfg = load_config(write_config(tmp_path))
    out = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt):
        run_trial(cfg, out, stop_after=20, progress=False)
    saved = yaml.safe_load((out / "config.yaml").read_text())
    del saved["config"]["outputs"]["trace_every"]  # as a version before the trace wrote it
    (out / "config.yaml").write_text(yaml.safe_dump(saved, sort_keys=False))
    assert run_trial(cfg, out, resume=True, progress=False).summary["status"] == "complete"


def test_video_frames_skip_robots_that_are_not_localised():
    import numpy as np

    from tools.snapshot import draw_frame

    img = draw_frame(
        120,
        puck_xy_m=np.array([[0.1, 0.1], [np.nan, np.nan]]),
        puck_colour=np.array([0, 0]),
        colour_rgb=[(1.0, 0.0, 0.0)],
        robot_poses=np.array([[0.0, 0.0, 0.0], [np.nan, np.nan, np.nan]]),
        carrying=[True, False],
        half_width_m=0.935,
        corner_radius_m=0.155,
    )
    assert img.shape == (120, 120, 3)
