"""Sweeps: the sweep file, paired seeds, trials.csv, identity with `cachecons trial`, resume,
refusal of a changed sweep, a Dask cluster, and a SIGKILL in the middle."""

import csv
import json
import logging
import os
import shutil
import signal
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

import pytest
import yaml
from conftest import REPO

from tools.cli import main
from tools.config import ConfigError, flatten
from tools.experiments.sweep import run_sweep
from tools.experiments.sweepfile import FAULT_COLUMNS, load_sweep, sweep_from_dict
from tools.experiments.worker import THREAD_ENV, init_worker
from tools.rundir import trial_state
from tools.trial import run_trial

logging.getLogger("platforms.pybullet_sim").setLevel(logging.ERROR)

STEPS = 300
BASE = {
    "pucks": {"count": 16, "colours": 2},
    "robots": {"count": 2},
    "outputs": {"every": 50, "snapshots": [], "progress": False},
}
SWEEP = {
    "base": "base.yaml",
    "grid": {"behaviour.name": ["probseek", "cachecons"]},
    "conditions": [{"label": "BHD", "behaviour.name": "bhd", "pucks.colours": 1}],
    "trials": 2,
    "steps": STEPS,
}
METRIC_COLUMNS = ["stc", "twc", "final_pc", *FAULT_COLUMNS]
TRIAL_FILES = ("config.yaml", "metrics.csv", "robots.csv", "pucks.csv")


def write_sweep(folder: Path, sweep=None, base=None) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "base.yaml").write_text(yaml.safe_dump(BASE if base is None else base))
    p = folder / "sweep.yaml"
    p.write_text(yaml.safe_dump(SWEEP if sweep is None else sweep, sort_keys=False))
    return p


def read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def header(path: Path) -> list[str]:
    with open(path, newline="") as fh:
        return next(csv.reader(fh))


@pytest.fixture(scope="module")
def local_run(tmp_path_factory):
    """The small sweep run once with a local pool of 2 workers."""
    folder = tmp_path_factory.mktemp("sweep")
    src = write_sweep(folder)
    res = run_sweep(load_sweep(src), folder / "out", jobs=2, progress=False)
    return src, folder / "out", res


# --------------------------------------------------------------------------- the sweep file


def test_conditions_are_the_grid_product_then_the_listed_ones(tmp_path):
    src = write_sweep(
        tmp_path,
        {
            "base": "base.yaml",
            "grid": {"behaviour.name": ["probseek", "cachecons"], "pucks.colours": [2, 4]},
            "conditions": [
                {"behaviour.name": "cachecons", "behaviour.params.separation": "ignore"},
                {"label": "BHD", "behaviour.name": "bhd", "pucks.colours": 1},
            ],
            "trials": 3,
        },
    )
    sw = load_sweep(src)
    assert [c.label for c in sw.conditions] == [
        "probseek pucks.colours=2",
        "probseek pucks.colours=4",
        "cachecons pucks.colours=2",
        "cachecons pucks.colours=4",
        "cachecons separation=ignore",
        "BHD",
    ]
    assert sw.columns == ("behaviour.name", "pucks.colours", "behaviour.params.separation")
    assert sw.trials == 3
    assert sw.steps == 100_000  # the base config's default, as the file says no steps
    ign = sw.conditions[4]
    assert ign.config.behaviour.params == {"separation": "ignore"}
    assert ign.config.pucks.colours == 2  # the base's
    assert sw.config_for(sw.conditions[5], 7).seed == 7
    assert sw.config_for(sw.conditions[5], 7).pucks.colours == 1
    assert load_sweep(src, trials=5, steps=40).trials == 5
    assert load_sweep(src, trials=5, steps=40).config_for(ign, 0).steps == 40


def test_base_may_be_a_mapping_and_alone():
    sw = sweep_from_dict({"base": BASE, "trials": 2, "steps": 10})
    assert [c.label for c in sw.conditions] == ["base"]
    assert sw.conditions[0].config.pucks.count == 16
    assert sw.columns == ()


@pytest.mark.parametrize(
    ("data", "pattern"),
    [
        ({"trails": 2}, r"s\.yaml: trails: unknown key; did you mean 'trials'\?"),
        ({"trials": 0}, r"s\.yaml: trials: must be an int >= 1, got 0"),
        ({"grid": {"pucks.colours": 4}}, r"grid\.pucks\.colours: must be a non-empty list"),
        ({"grid": {"seed": [1, 2]}}, r"grid\.seed: set by the sweep"),
        (
            {"grid": {"pucks.colours": [2, 9]}},
            r"s\.yaml: grid pucks\.colours=9: .*pucks\.colours: must be in 1\.\.8, got 9",
        ),
        (
            {"grid": {"pucks.colors": [2]}},
            r"pucks\.colors: unknown key; did you mean 'colours'",
        ),
        (
            {"conditions": [{"label": "X", "behaviour.name": "cachecon"}]},
            r"conditions\[0\] \(X\): .*behaviour\.name: unknown behaviour 'cachecon'; "
            r"did you mean 'cachecons'",
        ),
        (
            {"conditions": [{"behaviour.params.seperation": "ignore"}]},
            r"behaviour\.params\.seperation: unknown parameter; did you mean 'separation'",
        ),
        (
            {"conditions": [{"label": "A"}, {"label": "A", "pucks.count": 8}]},
            r"conditions\[1\]: the label 'A' is used twice",
        ),
        ({"conditions": {"pucks.count": 8}}, r"conditions: must be a list"),
        ({"base": "missing.yaml"}, r"base: 'missing\.yaml': no such file"),
    ],
)
def test_sweep_errors_name_the_path_before_any_trial(tmp_path, data, pattern):
    (tmp_path / "base.yaml").write_text(yaml.safe_dump(BASE))
    p = tmp_path / "s.yaml"
    p.write_text(yaml.safe_dump({"base": "base.yaml", **data}))
    with pytest.raises(ConfigError, match=pattern):
        load_sweep(p)
    assert main(["sweep", str(p), "--out", str(tmp_path / "out"), "--no-progress"]) == 2
    assert not (tmp_path / "out").exists()  # refused before anything was made


def test_command_reports_sweep_errors(tmp_path, capsys):
    p = write_sweep(tmp_path, {**SWEEP, "grid": {"robots.count": [0]}})
    assert main(["sweep", str(p), "--out", str(tmp_path / "out"), "--no-progress"]) == 2
    assert "robots.count: must be in 1..256, got 0" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


# --------------------------------------------------------------------------- a local sweep


def test_local_sweep_writes_every_trial_and_trials_csv(local_run):
    _, out, res = local_run
    assert res.all_done and res.counts["ran"] == 6 and res.counts["failed"] == 0
    assert header(out / "trials.csv") == [
        "condition",
        "behaviour.name",
        "pucks.colours",
        "seed",
        "steps",
        "stc",
        "twc",
        "final_pc",
        "escapes",
        "flips",
        "overlaps",
        "wall_s",
        "status",
        "dir",
    ]
    rows = read_csv(out / "trials.csv")
    assert [(r["condition"], r["seed"]) for r in rows] == [
        ("probseek", "0"),
        ("probseek", "1"),
        ("cachecons", "0"),
        ("cachecons", "1"),
        ("BHD", "0"),
        ("BHD", "1"),
    ]
    bhd = rows[4]
    assert (bhd["behaviour.name"], bhd["pucks.colours"], bhd["steps"]) == ("bhd", "1", "300")
    assert rows[0]["pucks.colours"] == "2"  # the resolved value, from the base
    for r in rows:
        assert r["status"] == "done"
        s = json.loads((out / r["dir"] / "summary.json").read_text())
        assert (int(r["stc"]), float(r["twc"]), float(r["final_pc"])) == (
            s["stc"],
            s["twc"],
            s["final_pc"],
        )
        assert float(r["wall_s"]) == s["wall_time_s"] > 0
        cfg = yaml.safe_load((out / r["dir"] / "config.yaml").read_text())
        assert cfg["seed"] == int(r["seed"]) and cfg["config"]["steps"] == STEPS
    # paired seeds: the same seed gives the same initial scene in every 2-colour condition
    first = [
        (out / r["dir"] / "pucks.csv").read_text().splitlines()[1:17]
        for r in rows
        if r["seed"] == "0" and r["pucks.colours"] == "2"
    ]
    assert first[0] == first[1]
    stored = yaml.safe_load((out / "sweep.yaml").read_text())
    assert [c["label"] for c in stored["conditions"]] == ["probseek", "cachecons", "BHD"]


def test_a_sweep_trial_is_the_trial_command_file_for_file(local_run, tmp_path):
    _, out, _ = local_run
    cfg = dict(BASE, behaviour={"name": "cachecons"})
    (tmp_path / "c.yaml").write_text(yaml.safe_dump(cfg))
    args = ["trial", str(tmp_path / "c.yaml"), "--seed", "1", "--steps", str(STEPS)]
    assert main([*args, "--out", str(tmp_path / "t"), "--no-progress"]) == 0
    for f in TRIAL_FILES:
        assert (out / "trials/cachecons/seed_001" / f).read_bytes() == (
            tmp_path / "t" / f
        ).read_bytes(), f


def test_rerun_redoes_nothing_and_grown_trials_run_only_the_new_seeds(local_run, tmp_path):
    src, out0, _ = local_run
    out = tmp_path / "out"
    shutil.copytree(out0, out)
    before = {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in out.rglob("summary.json")}
    res = run_sweep(load_sweep(src), out, jobs=2, progress=False)
    assert res.counts["skipped"] == 6 and res.counts["ran"] == 0 and res.all_done
    assert {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in before} == before
    assert read_csv(out / "trials.csv") == read_csv(out0 / "trials.csv")
    res = run_sweep(load_sweep(src, trials=3), out, jobs=2, progress=False)
    assert (res.counts["skipped"], res.counts["ran"]) == (6, 3)
    assert [r["seed"] for r in read_csv(out / "trials.csv")] == ["0", "1", "2"] * 3
    assert {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in before} == before


def test_only_runs_the_matching_conditions_and_lists_every_trial(local_run, tmp_path, capsys):
    src, out0, _ = local_run
    out = tmp_path / "out"
    shutil.copytree(out0, out)
    # Two more seeds for the conditions whose label has "probseek" only.
    res = run_sweep(load_sweep(src, trials=3), out, jobs=2, progress=False, only="probseek")
    assert (res.counts["skipped"], res.counts["ran"]) == (6, 1) and not res.all_done
    rows = read_csv(out / "trials.csv")
    assert len(rows) == 9  # every condition's seeds 0..2
    assert {(r["behaviour.name"], r["seed"]) for r in rows if r["status"] != "done"} == {
        ("cachecons", "2"),
        ("bhd", "2"),
    }
    with pytest.raises(ConfigError, match=r"--only 'nothing': matches none of the conditions"):
        run_sweep(load_sweep(src), out, jobs=1, progress=False, only="nothing")
    assert main(["sweep", str(src), "--out", str(out), "--only", "(", "--no-progress"]) == 2
    assert "--only '(': not a regular expression" in capsys.readouterr().err


def test_a_changed_sweep_is_refused_naming_what_changed(local_run, tmp_path):
    src, out0, _ = local_run
    out = tmp_path / "out"
    shutil.copytree(out0, out)
    with pytest.raises(ConfigError, match=r"steps: 300 -> 200$|steps: 300 -> 200;"):
        run_sweep(load_sweep(src, steps=200), out, progress=False)
    changed = write_sweep(tmp_path / "b", base={**BASE, "robots": {"count": 3}})
    with pytest.raises(ConfigError) as e:
        run_sweep(load_sweep(changed), out, progress=False)
    assert "condition 'probseek': robots.count: 2 -> 3" in str(e.value)
    fewer = write_sweep(tmp_path / "c", {**SWEEP, "conditions": []})
    with pytest.raises(ConfigError, match=r"conditions removed: 'BHD'"):
        run_sweep(load_sweep(fewer), out, progress=False)
    with pytest.raises(ConfigError, match=r"trials: 2 -> 1 \(trials may only grow\)"):
        run_sweep(load_sweep(src, trials=1), out, progress=False)
    assert read_csv(out / "trials.csv") == read_csv(out0 / "trials.csv")


def test_two_sweeps_cannot_share_a_directory(local_run, tmp_path):
    import fcntl

    src, out0, _ = local_run
    out = tmp_path / "out"
    shutil.copytree(out0, out)
    with open(out / ".sweep.lock", "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)  # as a running sweep holds it
        with pytest.raises(ConfigError, match="another sweep is running in this directory"):
            run_sweep(load_sweep(src), out, progress=False)
    assert run_sweep(load_sweep(src), out, progress=False).counts["skipped"] == 6


def test_unfinished_trials_are_resumed_or_run_again_cleanly(local_run, tmp_path):
    src, out0, _ = local_run
    out = tmp_path / "out"
    sw = load_sweep(src)
    # one trial cut short with records on disk (resumable), one with only its config
    cut = out / "trials/cachecons/seed_000"
    with pytest.raises(KeyboardInterrupt):
        run_trial(sw.config_for(sw.conditions[1], 0), cut, progress=False, stop_after=170)
    assert trial_state(cut) == "partial"
    bare = out / "trials/probseek/seed_001"
    bare.mkdir(parents=True)
    (bare / "config.yaml").write_text("config: {}\n")
    assert trial_state(bare) == "started"
    # and one whose records are not this config's: resuming fails, so it starts again
    wrong = out / "trials/bhd/seed_000"
    with pytest.raises(KeyboardInterrupt):
        run_trial(sw.config_for(sw.conditions[1], 0), wrong, progress=False, stop_after=60)
    res = run_sweep(sw, out, jobs=2, progress=False)
    assert res.counts == {"skipped": 0, "ran": 3, "resumed": 1, "restarted": 2, "failed": 0}
    assert res.all_done
    for r in read_csv(out0 / "trials.csv"):
        for f in TRIAL_FILES:
            assert (out / r["dir"] / f).read_bytes() == (out0 / r["dir"] / f).read_bytes()
    a, b = read_csv(out / "trials.csv"), read_csv(out0 / "trials.csv")
    keep = [k for k in b[0] if k != "wall_s"]
    assert [[r[k] for k in keep] for r in a] == [[r[k] for k in keep] for r in b]


def test_workers_are_pinned_to_one_thread():
    with ProcessPoolExecutor(1, mp_context=get_context("spawn"), initializer=init_worker) as ex:
        env, cv_threads = ex.submit(_probe).result()
    assert set(env.values()) == {"1"} and cv_threads == 1


def _probe():
    import cv2

    return {k: os.environ.get(k) for k in THREAD_ENV}, cv2.getNumThreads()


# --------------------------------------------------------------------------- Dask


@pytest.mark.slow  # a scheduler and two worker processes: about 8 s on a quiet machine
@pytest.mark.filterwarnings("ignore::DeprecationWarning")
@pytest.mark.filterwarnings("ignore::ResourceWarning")
@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_dask_local_cluster_gives_the_same_trials(local_run, tmp_path):
    distributed = pytest.importorskip("distributed")
    src, out0, _ = local_run
    with distributed.LocalCluster(
        processes=True,
        n_workers=2,
        threads_per_worker=1,
        host="127.0.0.1",
        dashboard_address=None,
        silence_logs=logging.ERROR,
    ) as cluster:
        res = run_sweep(
            load_sweep(src),
            tmp_path / "out",
            dask_address=cluster.scheduler_address,
            progress=False,
        )
    assert res.all_done and res.counts["ran"] == 6
    a, b = read_csv(tmp_path / "out" / "trials.csv"), read_csv(out0 / "trials.csv")
    keep = [k for k in b[0] if k != "wall_s"]
    assert [[r[k] for k in keep] for r in a] == [[r[k] for k in keep] for r in b]
    for r in b:
        for f in TRIAL_FILES:
            assert (tmp_path / "out" / r["dir"] / f).read_bytes() == (
                out0 / r["dir"] / f
            ).read_bytes()


# --------------------------------------------------------------------------- SIGKILL


@pytest.mark.slow  # two real sweeps in subprocesses: about 10 s on a quiet machine
def test_resume_after_sigkill_in_the_middle(tmp_path):
    src = write_sweep(tmp_path, {**SWEEP, "conditions": [], "trials": 3, "steps": 400})
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "tools.cli", "sweep", str(src), "--out", str(out), "-j", "2"]
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO), env.get("PYTHONPATH")) if p)
    proc = subprocess.Popen(
        [*cmd, "--no-progress"],
        cwd=tmp_path,
        env=env,
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 120
    done: list[dict[str, str]] = []
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if (out / "trials.csv").is_file():
                done = [r for r in read_csv(out / "trials.csv") if r["status"] == "done"]
                if len(done) >= 2:
                    break
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    assert 2 <= len(done) < 6, "the sweep must be killed in the middle"
    rows = read_csv(out / "trials.csv")
    done = [r for r in rows if r["status"] == "done"]
    unfinished = [r for r in rows if r["status"] != "done"]
    assert unfinished
    before = {r["dir"]: (out / r["dir"] / "summary.json").stat().st_mtime_ns for r in done}
    res = subprocess.run(
        cmd + ["--no-progress"], cwd=tmp_path, env=env, capture_output=True, text=True
    )
    assert res.returncode == 0, res.stderr
    assert f"({len(done)} already" in res.stdout
    rows = read_csv(out / "trials.csv")
    assert len(rows) == 6 and all(r["status"] == "done" for r in rows)
    assert {d: (out / d / "summary.json").stat().st_mtime_ns for d in before} == before
    # a trial that was unfinished at the kill is the same as one run cleanly
    sw = load_sweep(src)
    r = unfinished[-1]
    cond = next(c for c in sw.conditions if c.label == r["condition"])
    run_trial(sw.config_for(cond, int(r["seed"])), tmp_path / "clean", progress=False)
    for f in TRIAL_FILES:
        assert (out / r["dir"] / f).read_bytes() == (tmp_path / "clean" / f).read_bytes()


# --------------------------------------------------------------------------- shipped sweeps

EXPERIMENTS = sorted((REPO / "configs" / "experiments").glob("*.yaml"))


@pytest.mark.parametrize("path", EXPERIMENTS, ids=lambda p: p.stem)
def test_every_shipped_sweep_is_valid(path):
    sw = load_sweep(path)  # builds and validates every condition's config
    own_plan = {"scaling": (10, 20_000, 3), "sensor": (10, 3_000, 2)}  # beyond the paper
    if path.stem in own_plan:
        trials, steps, conditions = own_plan[path.stem]
        assert sw.trials >= trials and sw.steps >= steps
    else:
        assert sw.trials == 20 and sw.steps == 100_000
        conditions = 3
    assert len({c.slug for c in sw.conditions}) == len(sw.conditions) >= conditions
    assert sw.description


def test_shipped_sweeps_are_the_papers_experiments():
    def kinds(name):
        sw = load_sweep(REPO / "configs" / "experiments" / f"{name}.yaml")
        return {
            (
                c.config.behaviour.name,
                tuple(sorted(c.config.behaviour.params.items())),
                c.config.pucks.colours,
            )
            for c in sw.conditions
        }

    assert kinds("standard") == {("bhd", (), 1), ("probseek", (), 1), ("cachecons", (), 1)}
    for name, key, values in (
        ("pucks", "pucks.count", {20, 40, 80, 160}),
        ("arena_scale", "arena.scale", {1.0, 2.0, 4.0, 8.0}),
        ("robots", "robots.count", {1, 2, 3, 4, 7, 8, 64}),
    ):
        sw = load_sweep(REPO / "configs" / "experiments" / f"{name}.yaml")
        pairs = {(c.config.behaviour.name, flatten(c.config.to_dict())[key]) for c in sw.conditions}
        assert pairs == {(b, v) for b in ("probseek", "cachecons") for v in values}, name
    ignore = (("separation", "ignore"),)
    assert kinds("colours") == {
        (b, p, c)
        for c in (1, 2, 4, 8)
        for b, p in (("probseek", ()), ("cachecons", ()), ("cachecons", ignore))
    }
    informed = (("n_informed", 4),)
    assert kinds("informed") == {("cachecons", p, c) for c in (2, 4, 8) for p in ((), informed)}
    assert kinds("informed") | {("probseek", (), c) for c in (2, 4, 8)} | {
        ("cachecons", ignore, c) for c in (2, 4, 8)
    } == kinds("colours_informed")
    k2 = load_sweep(REPO / "configs" / "experiments" / "probseek_k2.yaml")
    assert [c.config.behaviour.params["k2"] for c in k2.conditions] == [1, 2, 4, 8, 16]
    assert {c.config.behaviour.name for c in k2.conditions} == {"probseek"}
    dist = load_sweep(REPO / "configs" / "experiments" / "disturbances.yaml")
    got = {
        (
            c.config.disturbances.shift_every,
            c.config.disturbances.shuffle_every,
            c.config.behaviour.params.get("forget_prob", 0.0),
        )
        for c in dist.conditions
        if c.config.behaviour.name == "cachecons"
    }
    assert got == {(10000, 0, 0.0), (10000, 0, 0.001), (0, 10000, 0.0), (0, 10000, 0.001)}
