"""The report's clusters at the end of a trial, and its figure against the robot count."""

import csv
from pathlib import Path

import numpy as np

from tools.experiments.report import ConditionData, TrialData
from tools.experiments.report.clusters import clusters_table, end_clusters, fig_swarm_size


def _write_pucks(d: Path, records: dict[int, list[tuple[float, float, str]]]) -> Path:
    d.mkdir(parents=True, exist_ok=True)
    with open(d / "pucks.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["step", "puck", "x_m", "y_m", "colour"])
        for step, pucks in records.items():
            for k, (x, y, c) in enumerate(pucks):
                w.writerow([step, k, x, y, c])
    return d


def _row(n, x0, y0, colour):
    return [(x0 + 0.07 * k, y0, colour) for k in range(n)]


def test_rival_clusters_are_counted_at_the_last_record(tmp_path):
    scattered = [(0.3 * k - 0.9, 0.5 * (k % 2), "red") for k in range(10)]
    last = (
        _row(5, -0.8, 0.0, "red")  # two rival red clusters of 5 of 11
        + _row(5, 0.3, 0.0, "red")
        + [(0.0, 0.8, "red")]  # one lone red puck: under 10 %, not a rival
        + _row(10, -0.5, -0.6, "green")  # green agrees on one
    )
    d = _write_pucks(tmp_path / "t", {0: scattered, 500: last})
    got = end_clusters(d, ["red", "green"])
    assert got.step == 500
    assert got.major_per_colour == (2, 1)
    assert got.all_per_colour == (3, 1)
    assert got.mean_major == 1.5
    assert end_clusters(tmp_path / "missing", ["red"]) is None


def _cond(label, robots, method, dirs):
    return ConditionData(
        label=label,
        config={
            "behaviour": {"name": method},
            "robots": {"count": robots},
            "pucks": {"count": 10, "colours": 1},
        },
        steps=500,
        trials=[
            TrialData(seed=k, stc=100 * (k + 1), twc=0.5, final_pc=80.0, dir=d)
            for k, d in enumerate(dirs)
        ],
        method=method.upper(),
    )


def test_the_table_and_the_figure_against_the_robot_count(tmp_path):
    one = _write_pucks(tmp_path / "a", {500: _row(10, 0.0, 0.0, "red")})
    two = _write_pucks(tmp_path / "b", {500: _row(5, -0.8, 0.0, "red") + _row(5, 0.3, 0.0, "red")})
    conds = [
        _cond("4 robots", 4, "cachecons", [one, two]),
        _cond("16 robots", 16, "cachecons", [one, one]),
    ]
    lines = clusters_table(conds)
    assert "| 4 robots | 2 | 1.50 | 1 of 2 | 2 | 1.5 |" in lines
    assert "| 16 robots | 2 | 1.00 | 2 of 2 | 1 | 1.0 |" in lines
    assert fig_swarm_size(conds, tmp_path / "fig.png")
    assert (tmp_path / "fig.png").stat().st_size > 10_000
    assert not fig_swarm_size(conds[:1], tmp_path / "none.png")
    assert not (tmp_path / "none.png").exists()
    assert np.isfinite(end_clusters(one, ["red"]).mean_major)


def test_a_lone_puck_is_no_rival_even_where_it_is_a_tenth_of_its_colour(tmp_path):
    last = _row(8, -0.8, 0.0, "red") + [(0.5, 0.5, "red"), (0.5, -0.5, "red")]
    got = end_clusters(_write_pucks(tmp_path / "t", {100: last}), ["red"])
    assert got.major_per_colour == (1,)
    assert got.all_per_colour == (3,)
