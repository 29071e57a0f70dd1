"""The viewer's trace: recorded every outputs.trace_every steps, read back, resumed, cut short."""

import csv
import json
import logging

import numpy as np
import pytest

from behaviours.base import BehaviourReport
from behaviours.contract import Observation
from platforms.base import WorldState
from tools.config import ConfigError, config_from_dict
from tools.trial import run_trial
from tools.viewer.trace import (
    CARRIED_NONE,
    CARRIED_UNKNOWN,
    TRACE_DIR,
    TraceError,
    TraceReader,
    TraceWriter,
    chunk_name,
    read_trace,
)
from visionmap.geometry import ARENA_CORNER_RADIUS_M, ARENA_WIDTH_M
from visionmap.types import LocalMap, OccupancyGrid

logging.getLogger("platforms.pybullet_sim").setLevel(logging.ERROR)


def small(**outputs):
    return config_from_dict(
        {
            "steps": 250,
            "pucks": {"count": 16, "colours": 2},
            "robots": {"count": 2},
            "outputs": {"every": 50, "progress": False, **outputs},
        }
    )


@pytest.fixture(scope="module")
def trial(tmp_path_factory):
    out = tmp_path_factory.mktemp("trace") / "t"
    run_trial(small(trace_every=5), out)
    return out


def _csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_trace_records_every_interval_and_the_last_step(trial):
    t = read_trace(trial)
    assert t.stop is None
    assert t.steps.tolist() == list(range(0, 251, 5))
    meta = t.meta
    assert meta["every"] == 5 and meta["n_pucks"] == 16 and meta["n_robots"] == 2
    assert meta["half_width_m"] == pytest.approx(ARENA_WIDTH_M / 2)
    assert meta["corner_radius_m"] == pytest.approx(ARENA_CORNER_RADIUS_M)
    assert meta["colours"] == ["red", "green"] and len(meta["colour_rgb"]) == 2
    assert t.puck_xy_m.shape == (51, 16, 2) and t.puck_xy_m.dtype == np.float32
    assert t.cache_points_m.shape == (51, 2, 2, 2)


def test_trace_agrees_with_the_csv_records(trial):
    """At the metric steps the trace holds what robots.csv and pucks.csv hold."""
    t = read_trace(trial)
    at = {int(s): i for i, s in enumerate(t.steps)}
    meta = t.meta
    for row in _csv(trial / "pucks.csv"):
        i, j = at[int(row["step"])], int(row["puck"])
        assert t.puck_xy_m[i, j] == pytest.approx([float(row["x_m"]), float(row["y_m"])], abs=1e-5)
        assert meta["colours"][meta["puck_colour"][j]] == row["colour"]
    carried_some = False
    for row in _csv(trial / "robots.csv"):
        i, k = at[int(row["step"])], int(row["robot"])
        want = [float(row[c]) for c in ("x_m", "y_m", "theta_rad")]
        assert t.robot_poses[i, k] == pytest.approx(want, abs=1e-5)
        assert t.state_names[t.state[i, k]] == row["state"]
        assert (t.carried[i, k] != CARRIED_NONE) == (row["carrying"] == "1")
        carried_some |= row["carrying"] == "1"
        for c, name in enumerate(meta["colours"]):
            x = float(row[f"cache_x_{name}"])
            got = float(t.cache_points_m[i, k, c, 0])
            assert (np.isnan(x) and np.isnan(got)) or got == pytest.approx(x, abs=1e-5)
    assert carried_some  # the comparison above saw a carried puck
    # a carried puck has its colour, not "unknown"
    assert set(np.unique(t.carried)) <= {CARRIED_NONE, 0, 1}


def test_resume_gives_the_same_trace_as_an_uninterrupted_run(tmp_path):
    # every 2 steps: 126 records, two chunks; cut inside the first one
    cfg = small(trace_every=2, flush_every_s=0.05)
    run_trial(cfg, tmp_path / "whole")
    cut = tmp_path / "cut"
    with pytest.raises(KeyboardInterrupt):
        run_trial(cfg, cut, stop_after=120)
    partial = read_trace(cut)
    assert partial.stop is None and partial.steps[-1] == 120
    run_trial(cfg, cut, resume=True)
    whole_files = sorted(p.name for p in (tmp_path / "whole" / TRACE_DIR).iterdir())
    assert whole_files == ["chunk_000000.npz", "chunk_000001.npz", "meta.json"]
    assert sorted(p.name for p in (cut / TRACE_DIR).iterdir()) == whole_files
    for name in whole_files:
        a = (tmp_path / "whole" / TRACE_DIR / name).read_bytes()
        assert (cut / TRACE_DIR / name).read_bytes() == a, name


def test_trace_off_and_overwrite_removes_the_old_trace(tmp_path):
    out = tmp_path / "t"
    run_trial(config_from_dict({"steps": 20, "outputs": {"progress": False}}), out)
    assert read_trace(out).steps.tolist() == [0, 10, 20]
    off = config_from_dict({"steps": 20, "outputs": {"progress": False, "trace_every": 0}})
    run_trial(off, out, overwrite=True)
    assert not (out / TRACE_DIR).exists()


def test_trace_every_is_range_checked():
    with pytest.raises(ConfigError, match=r"outputs.trace_every: must be >= 0 \(0: off\), got -1"):
        config_from_dict({"outputs": {"trace_every": -1}})
    with pytest.raises(ConfigError, match=r"outputs\.trace_every: must be int"):
        config_from_dict({"outputs": {"trace_every": 2.5}})
    assert config_from_dict({}).outputs.trace_every == 10


# --------------------------------------------------------------------------- the writer alone


def _meta(**over):
    return {
        "every": 1,
        "steps_planned": 100,
        "colours": ["red", "green"],
        "colour_rgb": [[1, 0, 0], [0, 1, 0]],
        "puck_colour": [0, 1, 1],
        "n_pucks": 3,
        "n_robots": 2,
        "half_width_m": 0.935,
        "corner_radius_m": 0.155,
        **over,
    }


def _record(w, s, rng):
    ws = WorldState(
        puck_xy_m=rng.uniform(-0.9, 0.9, (3, 2)),
        puck_colour=np.array([0, 1, 1]),
        robot_poses=rng.uniform(-0.9, 0.9, (2, 3)),
        carrying=np.array([s % 2 == 1, s % 3 == 2]),
        step=s,
    )
    reports = [
        BehaviourReport(f"S{s % 3}", np.full((2, 2), float(s)), np.array([1.0, np.nan])),
        BehaviourReport.without_caches("FORWARD", 2),
    ]
    # robot 0 perceives a green puck; robot 1 has no local map to say its colour
    grid = OccupancyGrid(np.zeros((1, 1), np.uint8), 0.01, 0.0, 0.0)
    seen = LocalMap(grid=grid, pucks=(), clusters=(), carried="green")
    obs = [Observation(None, None, s, seen), Observation(None, None, s, None)]
    w.record(s, ws, reports, obs)


def _write(out, n_records, *, chunk_records=4):
    w = TraceWriter(out, _meta(), chunk_records=chunk_records, flush_every_s=1e9)
    rng = np.random.default_rng(1)
    for s in range(n_records):
        _record(w, s, rng)
    w.close()
    return w


def test_writer_chunks_states_and_carried_colours(tmp_path):
    _write(tmp_path, 10)
    names = sorted(p.name for p in (tmp_path / TRACE_DIR).glob("chunk_*"))
    assert names == [chunk_name(0), chunk_name(1), chunk_name(2)]
    t = read_trace(tmp_path)
    assert t.steps.tolist() == list(range(10)) and t.chunks == 3 and t.stop is None
    assert [t.state_names[k] for k in t.state[:4, 0]] == ["S0", "S1", "S2", "S0"]
    assert t.state_names[t.state[5, 1]] == "FORWARD"
    assert t.carried[:4, 0].tolist() == [CARRIED_NONE, 1, CARRIED_NONE, 1]
    assert t.carried[:4, 1].tolist() == [CARRIED_NONE, CARRIED_NONE, CARRIED_UNKNOWN, -1]
    assert t.cache_points_m[7, 0].tolist() == [[7, 7], [7, 7]]
    assert np.isnan(t.cache_points_m[7, 1]).all()


def test_a_truncated_chunk_stops_the_trace_and_says_where(tmp_path):
    _write(tmp_path, 10)
    c1 = tmp_path / TRACE_DIR / chunk_name(1)
    c1.write_bytes(c1.read_bytes()[:-60])
    t = read_trace(tmp_path)
    assert t.steps.tolist() == [0, 1, 2, 3]
    assert t.stop == (
        "the trace stops at step 3: "
        "trace/chunk_000001.npz is unreadable (truncated or half-written)"
    )


def test_a_missing_or_inconsistent_chunk_stops_the_trace(tmp_path):
    _write(tmp_path, 10)
    (tmp_path / TRACE_DIR / chunk_name(1)).unlink()
    t = read_trace(tmp_path)
    assert len(t) == 4 and "trace/chunk_000001.npz is missing" in t.stop
    # chunk 0 copied into 1's place: it does not go on from chunk 0
    d = tmp_path / TRACE_DIR
    (d / chunk_name(1)).write_bytes((d / chunk_name(0)).read_bytes())
    t = read_trace(tmp_path)
    assert t.steps.tolist() == [0, 1, 2, 3]
    assert t.stop == (
        "the trace stops at step 3: trace/chunk_000001.npz does not follow the chunk before it"
    )
    # a short chunk before the last one
    _write(tmp_path, 10, chunk_records=5)  # chunks of 5 records...
    meta = json.loads((d / "meta.json").read_text())
    (d / "meta.json").write_text(json.dumps({**meta, "chunk_records": 6}))  # ...said to hold 6
    assert read_trace(tmp_path).stop == "trace/chunk_000000.npz holds 5 records, not 6"


def test_a_half_written_first_chunk_leaves_an_empty_trace(tmp_path):
    _write(tmp_path, 3)
    (tmp_path / TRACE_DIR / chunk_name(0)).write_bytes(b"PK\x03\x04 not a whole zip")
    t = read_trace(tmp_path)
    assert len(t) == 0 and t.puck_xy_m.shape == (0, 3, 2)
    assert t.stop == "trace/chunk_000000.npz is unreadable (truncated or half-written)"


def test_bad_meta_is_a_trace_error_naming_the_file(tmp_path):
    with pytest.raises(TraceError, match=r"meta.json: no such file"):
        read_trace(tmp_path)
    _write(tmp_path, 2)
    meta = tmp_path / TRACE_DIR / "meta.json"
    meta.write_text("{not json")
    with pytest.raises(TraceError, match=r"meta.json: unreadable"):
        read_trace(tmp_path)
    meta.write_text(json.dumps({"format": "something/9"}))
    with pytest.raises(TraceError, match=r"not a trace \(format 'something/9'"):
        read_trace(tmp_path)


def test_reader_follows_a_growing_trace_and_keeps_whole_chunks(tmp_path):
    w = _write(tmp_path, 5)  # chunk 0 whole, chunk 1 holds step 4
    reader = TraceReader(tmp_path)
    assert reader.read().steps.tolist() == [0, 1, 2, 3, 4]
    first = reader._cache[chunk_name(0)][1]
    rng = np.random.default_rng(2)
    for s in (5, 6):  # the same writer goes on: chunk 1 grows, chunk 0 stays
        _record(w, s, rng)
    w.close()
    t = reader.read()
    assert t.steps.tolist() == list(range(7)) and t.stop is None
    assert reader._cache[chunk_name(0)][1] is first


def test_due_every_interval_and_at_the_last_step(tmp_path):
    w = TraceWriter(tmp_path, _meta(every=3, steps_planned=7))
    assert [s for s in range(8) if w.due(s)] == [0, 3, 6, 7]
    with pytest.raises(ValueError, match=r"meta\['every'\] must be >= 1, got 0"):
        TraceWriter(tmp_path, _meta(every=0))
