"""The run directory under things happening at once and parts failing: the lock, the status,
a full disk, a behaviour that raises, a killed sweep's workers, and a soak of kills and resumes."""

import contextlib
import errno
import io
import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from conftest import REPO

from tools import trial as trial_module
from tools.cli import main
from tools.config import load_config
from tools.trial import run_trial

SMALL = {
    "steps": 60,
    "pucks": {"count": 10, "colours": 2},
    "robots": {"count": 2},
    "outputs": {"every": 20, "progress": False, "flush_every_s": 0.2},
}
RESULT_FILES = ("config.yaml", "metrics.csv", "robots.csv", "pucks.csv")


def write_config(folder: Path, data=SMALL, name="small.yaml") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    p = folder / name
    p.write_text(yaml.safe_dump(data))
    return p


def run_cli(capsys, *args):
    code = main([str(a) for a in args])
    out = capsys.readouterr()
    return code, out.out, out.err


def summary(out: Path) -> dict:
    try:
        return json.loads((out / "summary.json").read_text())
    except (OSError, ValueError):
        return {}


def start(args, cwd=REPO, log: Path | None = None):
    """``cachecons ARGS`` in its own session (so that its processes can be counted); its
    stderr goes to ``log``."""
    with open(log or os.devnull, "a") as err:
        return subprocess.Popen(
            [sys.executable, "-m", "tools.cli", *map(str, args)],
            cwd=cwd,
            env=dict(os.environ, PYTHONPATH=str(REPO)),
            stdout=subprocess.DEVNULL,
            stderr=err,
            start_new_session=True,
        )


def wait_until(what, timeout_s=120.0, every_s=0.05):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if what():
            return
        time.sleep(every_s)
    raise AssertionError(f"timed out waiting for {what}")


def session_processes(sid: int) -> list[int]:
    """The live (not zombie) processes of session ``sid``, from /proc."""
    found = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2 :].split()
        if fields[0] != "Z" and int(fields[3]) == sid:
            found.append(int(d.name))
    return found


def cmdline(pid: int) -> str:
    try:
        return (Path("/proc") / str(pid) / "cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return "?"


def assert_no_process_left(sids, timeout_s=15.0):
    deadline = time.monotonic() + timeout_s
    while any(session_processes(s) for s in sids) and time.monotonic() < deadline:
        time.sleep(0.2)
    left = [p for s in sids for p in session_processes(s)]
    assert not left, [cmdline(p) for p in left]


def kill_sessions(sids):
    for s in sids:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(s, signal.SIGKILL)


# ----------------------------------------------------------------------------- the lock


def test_resume_and_overwrite_together_are_refused(tmp_path, capsys):
    p = write_config(tmp_path)
    code, _, err = run_cli(capsys, "trial", p, "--out", tmp_path / "o", "--resume", "--overwrite")
    assert code == 2 and "--resume and --overwrite together" in err
    assert not (tmp_path / "o").exists()


def test_two_trials_started_at_once_on_one_out_one_runs_the_other_is_refused(tmp_path):
    import threading

    from tools.config import config_from_dict

    out = tmp_path / "out"
    cfgs = [config_from_dict(SMALL | {"steps": 100, "seed": seed}) for seed in (0, 1)]
    ready = threading.Barrier(2)
    results: list = [None, None]

    def run(i):
        ready.wait()
        try:
            results[i] = run_trial(cfgs[i], out, progress=False)
        except Exception as e:
            results[i] = e

    threads = [threading.Thread(target=run, args=(i,)) for i in (0, 1)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=300)
    ran = [i for i, r in enumerate(results) if not isinstance(r, Exception)]
    assert len(ran) == 1, results  # the other is refused, not mixed in nor lost silently
    refused = str(results[1 - ran[0]])
    assert "a trial is running in this directory" in refused or "already holds" in refused
    s = summary(out)  # the winner's, whole: no chimera
    assert s["status"] == "complete" and s["seed"] == ran[0] and s["steps_done"] == 100
    assert yaml.safe_load((out / "config.yaml").read_text())["seed"] == ran[0]
    run_trial(cfgs[ran[0]], tmp_path / "ref", progress=False)
    _same_results(out, tmp_path / "ref")


@pytest.mark.slow  # a real trial in a subprocess, refused three ways, killed and resumed
def test_a_running_trial_holds_its_directory_and_a_killed_one_resumes(tmp_path, capsys):
    from tools.viewer.source import trial_info

    p = write_config(tmp_path, SMALL | {"steps": 100_000})
    out = tmp_path / "out"
    proc = start(["trial", p, "--out", out, "--no-progress"])
    try:
        wait_until(lambda: summary(out).get("status") == "running")
        for extra in ([], ["--seed", "1"], ["--overwrite", "--seed", "1"], ["--resume"]):
            code, _, err = run_cli(capsys, "trial", p, "--out", out, "--no-progress", *extra)
            assert code == 2, (extra, err)
            assert "a trial is running in this directory" in err, err
            assert f"process {proc.pid} (" in err and "--resume" not in err, err
        assert (
            summary(out)["seed"] == 0
            and yaml.safe_load((out / "config.yaml").read_text())["seed"] == 0
        )  # nothing of the refused trials was written
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    assert summary(out)["status"] == "running"  # kill -9 wrote nothing: the reader says
    assert trial_info(out)["status"] == "interrupted"
    code, _, err = run_cli(capsys, "trial", p, "--out", out, "--no-progress")
    assert code == 2 and "status interrupted" in err and "--resume to continue it" in err
    # a killed trial resumes at once: its lock died with it
    last = int((out / "metrics.csv").read_text().splitlines()[-1].split(",")[0])
    with pytest.raises(KeyboardInterrupt):
        run_trial(load_config(p), out, resume=True, progress=False, stop_after=last + 40)
    s = summary(out)
    assert s["status"] == "interrupted" and s["steps_done"] == last + 40
    assert s["reason"] == f"stopped after step {last + 40} (stop_after)"


# ----------------------------------------------------------------------------- ending early


def _reference(tmp_path, p) -> Path:
    ref = tmp_path / "ref"
    run_trial(load_config(p), ref, progress=False)
    return ref


def _same_results(a: Path, b: Path) -> None:
    for f in RESULT_FILES:
        assert (a / f).read_bytes() == (b / f).read_bytes(), f


def _resume_printed(err: str) -> list[str]:
    line = next(ln for ln in err.splitlines() if "continue with: " in ln)
    return line.split("continue with: ")[1].split()[1:]


def test_a_behaviour_that_raises_fails_the_trial_naming_the_resume(tmp_path, capsys, monkeypatch):
    p = write_config(tmp_path, SMALL | {"outputs": SMALL["outputs"] | {"flush_every_s": 0.001}})
    out = tmp_path / "out"
    real = trial_module.make_behaviours

    def jamming(cfg):
        behaviours = real(cfg)
        first, calls = behaviours[0], []

        def step(obs, rng):
            calls.append(1)
            if len(calls) > 30:
                raise RuntimeError("gripper jammed")
            return type(first).step(first, obs, rng)

        first.step = step
        return behaviours

    monkeypatch.setattr(trial_module, "make_behaviours", jamming)
    try:
        code = main(["trial", str(p), "--out", str(out), "--no-progress"])
    except RuntimeError:
        code = None  # a command that lets a bug's traceback through
    err = capsys.readouterr().err
    assert code != 0
    s = summary(out)
    assert s["status"] == "failed" and s["reason"] == "RuntimeError: gripper jammed", s
    assert f"{out}: the trial stopped at step 30 (status failed in {out / 'summary.json'})" in err
    resume = _resume_printed(err)
    assert resume[-1] == "--resume"
    monkeypatch.undo()
    assert main([*resume, "--no-progress"]) == 0
    _same_results(out, _reference(tmp_path, p))


def test_a_full_disk_fails_the_trial_naming_the_file_and_the_resume(tmp_path, capsys, monkeypatch):
    p = write_config(tmp_path, SMALL | {"outputs": SMALL["outputs"] | {"flush_every_s": 0.001}})
    out = tmp_path / "out"
    real_open, opened = io.open, []

    def full_disk(file, mode="r", *a, **k):  # the disk fills up under metrics.csv
        name = os.path.basename(os.fspath(file)) if isinstance(file, str | os.PathLike) else ""
        if "w" in mode and name.startswith("metrics.csv") and ".tmp" in name:
            opened.append(name)
            if len(opened) > 20:
                raise OSError(errno.ENOSPC, "No space left on device")
        return real_open(file, mode, *a, **k)

    monkeypatch.setattr("builtins.open", full_disk)
    monkeypatch.setattr(io, "open", full_disk)
    code, _, err = run_cli(capsys, "trial", p, "--out", out, "--no-progress")
    monkeypatch.undo()
    assert code == 2
    assert f"{out / 'metrics.csv'}: No space left on device" in err, err
    s = summary(out)  # the small summary still fitted
    assert s["status"] == "failed" and "No space left on device" in s["reason"], s
    assert not list(out.glob("*.tmp*"))
    assert main([*_resume_printed(err), "--no-progress"]) == 0
    _same_results(out, _reference(tmp_path, p))


# ----------------------------------------------------------------------------- sweeps


def write_sweep(folder: Path, steps: int, trials: int = 1) -> Path:
    write_config(folder, {k: v for k, v in SMALL.items() if k != "steps"}, name="base.yaml")
    sweep = {
        "base": "base.yaml",
        "grid": {"behaviour.name": ["probseek", "cachecons"]},
        "trials": trials,
        "steps": steps,
    }
    p = folder / "sweep.yaml"
    p.write_text(yaml.safe_dump(sweep, sort_keys=False))
    return p


@pytest.mark.slow  # a sweep with 2 workers in a subprocess, killed
def test_a_killed_sweeps_workers_stop_and_save_their_trials(tmp_path):
    src = write_sweep(tmp_path, steps=100_000)
    out = tmp_path / "out"
    dirs = [out / "trials" / c / "seed_000" for c in ("probseek", "cachecons")]
    proc = start(["sweep", src, "--out", out, "-j", "2", "--no-progress"], cwd=tmp_path)
    try:
        wait_until(lambda: all(summary(d).get("status") == "running" for d in dirs))
        assert len(session_processes(proc.pid)) >= 3  # the sweep and its 2 workers
        os.kill(proc.pid, signal.SIGKILL)  # the sweep alone
        proc.wait()
        assert_no_process_left([proc.pid], timeout_s=15)
    finally:
        kill_sessions([proc.pid])
    for d in dirs:  # each worker saved its trial on the way out
        assert summary(d)["status"] == "interrupted", d


def _kill_at_their_moments(procs, kills, sweep_delay_s, own, timeout_s=120.0):
    """Send each process its signal at its moment (seconds from now); a moment of None: the
    sweep's, ``sweep_delay_s`` after a trial only it runs (in ``own``) has started."""
    t0 = time.monotonic()
    due = [None if at is None else t0 + at for at, _ in kills]
    left = set(range(len(procs)))
    while left and time.monotonic() < t0 + timeout_s:
        now = time.monotonic()
        if due[-1] is None and any(summary(d).get("status") == "running" for d in own):
            due[-1] = now + sweep_delay_s
        for i in sorted(left):
            if due[i] is not None and now >= due[i]:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(procs[i].pid, kills[i][1])  # the process alone, not its workers
                left.discard(i)
        time.sleep(0.02)
    assert not left, "a process was never killed"


@pytest.mark.slow  # about a minute: 3 trials and a sweep, killed twice at random and resumed
def test_soak_trials_and_a_sweep_killed_at_random_then_resumed(tmp_path):
    rng = random.Random(25)
    steps = 600
    src = write_sweep(tmp_path, steps=steps, trials=2)
    out = tmp_path / "sweep"
    base = yaml.safe_load((tmp_path / "base.yaml").read_text())
    for name in ("probseek", "cachecons"):
        write_config(tmp_path, base | {"behaviour": {"name": name}}, name=f"{name}.yaml")

    def trial(name, seed):  # the same trial as the sweep's, into the sweep's directory
        d = out / "trials" / name / f"seed_{seed:03d}"
        return ["trial", tmp_path / f"{name}.yaml", "--steps", steps, "--seed", seed, "--out", d]

    commands = [
        [*trial("probseek", 0), "--resume", "--no-progress"],
        [*trial("cachecons", 1), "--resume", "--no-progress"],
        [*trial("probseek", 0), "--resume", "--no-progress"],  # the same directory again
        ["sweep", src, "--out", out, "-j", "2", "--no-progress"],
    ]
    sessions: list[int] = []
    signals = [signal.SIGKILL, signal.SIGKILL, signal.SIGTERM]
    sweep_only = [out / "trials" / c for c in ("probseek/seed_001", "cachecons/seed_000")]
    sweep_delay_s = 0.0

    logs = [tmp_path / f"stderr_{i}.txt" for i in range(len(commands))]

    def launch():
        procs = [start(c, cwd=tmp_path, log=log) for c, log in zip(commands, logs, strict=True)]
        sessions.extend(p.pid for p in procs)
        return procs

    try:
        for round_ in range(2):  # started at once, each killed (or stopped) at a random moment
            procs = launch()
            kills = [(rng.uniform(2.5, 7.5), rng.choice(signals)) for _ in procs]
            if round_ == 0:  # the sweep by kill -9 once, while its workers run its own trials
                kills[-1] = (None, signal.SIGKILL)
                sweep_delay_s = rng.uniform(0.0, 1.0)
            _kill_at_their_moments(procs, kills, sweep_delay_s, own=sweep_only)
            codes = [p.wait(timeout=120) for p in procs]
            with open(tmp_path / "rounds.txt", "a") as fh:  # for a failure's post-mortem
                print("killed", codes, file=fh)
            assert_no_process_left([p.pid for p in procs], timeout_s=4)  # no orphan races on
        for _ in range(4):  # then resumed until every trial is done
            procs = launch()
            codes = [p.wait(timeout=300) for p in procs]
            with open(tmp_path / "rounds.txt", "a") as fh:
                print("resumed", codes, file=fh)
            assert all(c in (0, 1, 2) for c in codes), [log.read_text() for log in logs]
            if codes[-1] == 0:
                break
        assert codes[-1] == 0, logs[-1].read_text()
        assert_no_process_left(sessions)
    finally:
        kill_sessions(sessions)
    ref = tmp_path / "ref"
    for name in ("probseek", "cachecons"):
        for seed in (0, 1):
            rel = Path("trials") / name / f"seed_{seed:03d}"
            cfg = load_config(tmp_path / f"{name}.yaml", overrides={"steps": steps, "seed": seed})
            run_trial(cfg, ref / rel, progress=False)
            assert summary(out / rel)["status"] == "complete"
            _same_results(out / rel, ref / rel)
            for f in sorted((ref / rel / "trace").iterdir()):
                assert (out / rel / "trace" / f.name).read_bytes() == f.read_bytes(), f
