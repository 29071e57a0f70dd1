"""The sweep report: statistics against scipy and hand computation, and a tiny real sweep's
report with every file, exact stats.csv columns and the skipped tests stated."""

import csv
import logging
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy import stats

from tools.cli import main
from tools.experiments.report import (
    STATS_COLUMNS,
    ConditionData,
    TrialData,
    compute_stats,
    groups_of,
    load_results,
    make_report,
    trial_length_note,
)
from tools.experiments.sweep import run_sweep
from tools.experiments.sweepfile import load_sweep

logging.getLogger("platforms.pybullet_sim").setLevel(logging.ERROR)


def cond(label, behaviour, stc, twc=None, colours=1, steps=1000, **params):
    twc = twc if twc is not None else [0.5] * len(stc)
    return ConditionData(
        label=label,
        config={
            "behaviour": {"name": behaviour, "params": params},
            "pucks": {"count": 40, "colours": colours},
            "steps": steps,
        },
        steps=steps,
        trials=[
            TrialData(seed=k, stc=s, twc=t, final_pc=90.0, dir=Path("."))
            for k, (s, t) in enumerate(zip(stc, twc, strict=True))
        ],
        method="",
    )


def with_methods(conds):
    from tools.experiments.report import method_name

    for c in conds:
        c.method = method_name(c.config["behaviour"])
    return conds


def rows_by(res, test):
    return [r for r in res.rows if r.test == test]


@pytest.fixture
def three_methods():
    rng = np.random.default_rng(1)
    n = 10
    base = rng.normal(0, 150, n)  # a per-seed effect: the pairing matters
    return with_methods(
        [
            cond(
                "BHD",
                "bhd",
                (9000 + base + rng.normal(0, 400, n)).astype(int).tolist(),
                rng.uniform(0.3, 0.5, n).tolist(),
            ),
            cond(
                "PROBSEEK",
                "probseek",
                (3000 + base + rng.normal(0, 300, n)).astype(int).tolist(),
                rng.uniform(0.6, 0.8, n).tolist(),
            ),
            cond(
                "CACHECONS",
                "cachecons",
                (600 + base + rng.normal(0, 100, n)).astype(int).tolist(),
                rng.uniform(0.95, 1.0, n).tolist(),
            ),
        ]
    )


def test_normaltest_is_scipys(three_methods):
    res = compute_stats(three_methods)
    got = {(r.condition_a, r.metric): r for r in rows_by(res, "normaltest")}
    assert len(got) == 6
    for c in three_methods:
        for metric in ("twc", "stc"):
            want = stats.normaltest(list(c.values(metric).values()))
            r = got[c.label, metric]
            assert (r.statistic, r.p_value, r.n, r.df, r.condition_b) == (
                pytest.approx(want.statistic),
                pytest.approx(want.pvalue),
                10,
                "2",
                "",
            )


def test_repeated_measures_anova_is_the_textbook_one(three_methods):
    res = compute_stats(three_methods)
    (r,) = rows_by(res, "anova_rm")
    y = np.array([list(c.values("stc").values()) for c in three_methods])  # (k, n)
    k, n = y.shape
    grand = y.mean()
    ss_cond = n * ((y.mean(axis=1) - grand) ** 2).sum()
    ss_subj = k * ((y.mean(axis=0) - grand) ** 2).sum()
    ss_err = ((y - grand) ** 2).sum() - ss_cond - ss_subj
    f = (ss_cond / (k - 1)) / (ss_err / ((k - 1) * (n - 1)))
    assert r.statistic == pytest.approx(f)
    assert r.df == f"{k - 1}, {(k - 1) * (n - 1)}"
    assert r.p_value == pytest.approx(stats.f.sf(f, k - 1, (k - 1) * (n - 1)))
    assert (r.n, r.condition_a, r.condition_b, r.metric) == (n, "", "", "stc")


def test_tukey_gives_the_studentized_range_statistic(three_methods):
    res = compute_stats(three_methods)
    rows = rows_by(res, "tukey_hsd")
    assert {(r.condition_a, r.condition_b) for r in rows} == {
        ("BHD", "CACHECONS"),
        ("BHD", "PROBSEEK"),
        ("CACHECONS", "PROBSEEK"),
    }
    vals = {c.label: np.array(list(c.values("stc").values())) for c in three_methods}
    mse = np.mean([v.var(ddof=1) for v in vals.values()])  # equal group sizes
    for r in rows:
        q = abs(vals[r.condition_a].mean() - vals[r.condition_b].mean()) / np.sqrt(mse / 10)
        assert r.statistic == pytest.approx(q)
        assert r.df == "27" and r.n == 30
        # statsmodels' p is its own approximation of the studentized range distribution
        assert r.p_value == pytest.approx(stats.studentized_range.sf(q, 3, 27), abs=2e-3)


def test_paired_tests_are_scipys_and_censored_stc_is_the_trial_length():
    steps = 1000
    pro = [800, -1, 900, 700, -1]
    cc = [300, 400, 350, 300, 500]
    conds = with_methods(
        [cond("PROBSEEK", "probseek", pro, steps=steps), cond("CACHECONS", "cachecons", cc)]
    )
    res = compute_stats(conds)
    x = [s if s >= 0 else steps for s in pro]
    (t,) = rows_by(res, "ttest_rel")
    (w,) = rows_by(res, "wilcoxon")
    want_t, want_w = stats.ttest_rel(x, cc), stats.wilcoxon(x, cc)
    assert (t.statistic, t.p_value, t.df, t.n) == (
        pytest.approx(want_t.statistic),
        pytest.approx(want_t.pvalue),
        "4",
        5,
    )
    assert (w.statistic, w.p_value, w.df) == (
        pytest.approx(want_w.statistic),
        pytest.approx(want_w.pvalue),
        "",
    )
    assert (t.condition_a, t.condition_b) == ("PROBSEEK", "CACHECONS")
    assert conds[0].n_censored == 2
    # 5 trials: normaltest is skipped, saying why
    assert ("normaltest STC PROBSEEK", "needs at least 8 trials, has 5") in res.skipped


def test_groups_are_the_conditions_that_differ_only_in_behaviour():
    rng = np.random.default_rng(2)
    conds = with_methods(
        [
            cond(f"{m} {k}", b, rng.integers(300, 3000, 4).tolist(), colours=k, **p)
            for k in (2, 4, 8)
            for m, b, p in (
                ("PROBSEEK", "probseek", {}),
                ("CACHECONS", "cachecons", {}),
                ("IGNORE", "cachecons", {"separation": "ignore"}),
                ("INFORMED", "cachecons", {"n_informed": 4}),
            )
        ]
    )
    groups = groups_of(conds)
    assert [g.label for g in groups] == ["2 colours", "4 colours", "8 colours"]
    assert [c.method for c in groups[0].conditions] == [
        "PROBSEEK",
        "CACHECONS",
        "CACHECONS_IGNORE",
        "CACHECONS_INFORMED",
    ]
    res = compute_stats(conds)
    pairs = {(r.condition_a, r.condition_b) for r in rows_by(res, "ttest_rel")}
    assert pairs == {
        (f"{a} {k}", f"{b} {k}")
        for k in (2, 4, 8)
        for a, b in (("PROBSEEK", "CACHECONS"), ("CACHECONS", "INFORMED"), ("CACHECONS", "IGNORE"))
    }
    assert {r.test for r in rows_by(res, "anova_rm [2 colours]")} == {"anova_rm [2 colours]"}
    # one condition per context (a scale sweep, say): the whole sweep is one group
    scales = [cond(f"s{s}", "cachecons", [500, 700]) for s in (1, 2)]
    for c, s in zip(scales, (1, 2), strict=True):
        c.config["arena"] = {"scale": s}
    assert [len(g.conditions) for g in groups_of(with_methods(scales))] == [2]


# --------------------------------------------------------------------------- a real sweep


@pytest.fixture(scope="module")
def tiny_sweep(tmp_path_factory):
    folder = tmp_path_factory.mktemp("report")
    (folder / "s.yaml").write_text(
        yaml.safe_dump(
            {
                "base": {
                    "pucks": {"count": 12, "colours": 1},
                    "robots": {"count": 3},
                    "outputs": {"every": 25, "snapshots": [], "progress": False},
                },
                "conditions": [
                    {"label": "PROBSEEK", "behaviour.name": "probseek"},
                    {"label": "CACHECONS", "behaviour.name": "cachecons"},
                    {
                        "label": "CACHECONS_INFORMED",
                        "behaviour.name": "cachecons",
                        "behaviour.params.n_informed": 3,
                    },
                ],
                "trials": 3,
                "steps": 400,
            }
        )
    )
    out = folder / "out"
    res = run_sweep(load_sweep(folder / "s.yaml"), out, jobs=2, progress=False)
    assert res.all_done
    return out


def test_report_of_a_tiny_real_sweep(tiny_sweep, tmp_path, capsys):
    rep = tmp_path / "rep"
    assert (
        main(["report", str(tiny_sweep), "--out", str(rep), "--snapshot-steps", "0,200,400"]) == 0
    )
    assert "report in" in capsys.readouterr().out
    for f in (
        "report.md",
        "stats.csv",
        "fig_pc.png",
        "fig_box.png",
        "fig_cache_var.png",
        "fig_informed.png",
        "fig_snapshots.png",
    ):
        assert (rep / f).is_file() and (rep / f).stat().st_size > 0, f
    with open(rep / "stats.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert tuple(rows[0]) == STATS_COLUMNS
    tests = {r[0] for r in rows[1:]}
    assert {"anova_rm", "tukey_hsd", "ttest_rel", "wilcoxon"} <= tests
    assert "normaltest" not in tests
    with open(tiny_sweep / "trials.csv", newline="") as fh:
        trials = list(csv.DictReader(fh))
    labels = {r["condition"] for r in trials}
    for r in rows[1:]:
        assert r[2] in labels | {""} and r[3] in labels | {""}
        assert 0 <= float(r[7]) <= 1
    md = (rep / "report.md").read_text()
    assert "normaltest STC PROBSEEK: needs at least 8 trials, has 3" in md
    assert "![CACHECONS against CACHECONS_INFORMED (Fig. 12)](fig_informed.png)" in md
    for c in ("PROBSEEK", "CACHECONS", "CACHECONS_INFORMED"):
        assert f"| {c} | {c} | 3 |" in md
    # PROBSEEK never reached 50 % in 400 steps here: its STC is censored, and the report says so
    n_cens = sum(r["stc"] == "-1" for r in trials)
    assert n_cens > 0 and f"{n_cens} trial(s) never reached 50 %" in md
    assert len(list((rep / "snapshots").glob("*.png"))) == 3 * 2 * 3


def test_report_merges_sweep_directories(tiny_sweep):
    one = compute_stats(load_results([tiny_sweep]))
    two = compute_stats(load_results([tiny_sweep, tiny_sweep]))
    assert one.rows == two.rows and one.rows


def test_degenerate_data_is_skipped_with_its_reason_not_given_a_bogus_f():
    censored = with_methods(
        [cond("PROBSEEK", "probseek", [-1, -1, -1]), cond("CACHECONS", "cachecons", [-1, -1, -1])]
    )
    res = compute_stats(censored)
    assert not res.rows
    assert ("repeated-measures ANOVA STC", "all 6 STC values are equal") in res.skipped
    # exactly additive: condition and seed effects, no residual, so F is undefined
    additive = with_methods(
        [
            cond("BHD", "bhd", [900, 1000, 1200]),
            cond("PROBSEEK", "probseek", [400, 500, 700]),
            cond("CACHECONS", "cachecons", [100, 200, 400]),
        ]
    )
    res = compute_stats(additive)
    assert not rows_by(res, "anova_rm")
    assert (
        "repeated-measures ANOVA STC",
        "the STC values leave no residual variance (F is undefined)",
    ) in res.skipped


def test_trials_shorter_than_the_papers_are_said_plainly(tiny_sweep, tmp_path):
    assert trial_length_note({100_000}) is None
    assert trial_length_note({20_000}).startswith("Trials of 20,000 steps, not the paper's 100,000")
    assert "20,000 and 50,000 steps" in trial_length_note({50_000, 20_000, 100_000})
    rep = tmp_path / "rep"
    assert main(["report", str(tiny_sweep), "--out", str(rep), "--snapshot-steps", "0"]) == 0
    assert "- **Trials of 400 steps, not the paper's 100,000" in (rep / "report.md").read_text()


# --------------------------------------------------------------------------- a damaged trials.csv


def _garbage(text: str) -> str:
    lines = text.splitlines(keepends=True)
    return "".join([*lines[:3], "garbage\n", *lines[3:]])


def _one_trial_pending(text: str) -> str:
    return text.replace(",done,trials/", ",pending,trials/", 1)


def _rows_lost(text: str) -> str:
    return "".join(text.splitlines(keepends=True)[:6])


@pytest.mark.parametrize(
    ("edit", "says"),
    [
        (lambda t: t[: t.index("\n", len(t) // 2) - 5], r"trials.csv: line 6: cut short"),
        (_garbage, r"trials.csv: line 4: 1 fields, the header has 14"),
        (_one_trial_pending, r"line 2 \(PROBSEEK seed 0\): says pending, but .* complete trial"),
        (_rows_lost, r"line 6: 5 trials, .*sweep.yaml plans 9 \(3 conditions x 3\)"),
    ],
    ids=["cut-mid-line", "garbage-line", "disagrees-with-its-trial", "rows-lost"],
)
def test_a_damaged_trials_csv_is_refused_naming_the_line(tiny_sweep, tmp_path, capsys, edit, says):
    import re
    import shutil

    d = tmp_path / "sweep"
    shutil.copytree(tiny_sweep, d)
    p = d / "trials.csv"
    p.write_text(edit(p.read_text()))
    code = main(["report", str(d), "--out", str(tmp_path / "rep")])
    err = capsys.readouterr().err
    assert code == 2 and re.search(says, err), err
    assert "rerun the sweep's command to rebuild trials.csv" in err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "rep").exists()  # nothing made of partial data


def test_a_partial_sweep_reports_its_finished_trials_without_numpy_warnings(tiny_sweep, tmp_path):
    import json
    import shutil

    d = tmp_path / "sweep"
    shutil.copytree(tiny_sweep, d)
    p = d / "trials.csv"
    text = p.read_text()
    for _ in range(2):  # PROBSEEK keeps one trial: one curve, no spread
        text = _one_trial_pending(text)
    p.write_text(text)
    for seed in (0, 1):
        s = d / "trials" / "probseek" / f"seed_{seed:03d}" / "summary.json"
        s.write_text(json.dumps(json.loads(s.read_text()) | {"status": "interrupted"}))
    # pytest turns any warning into an error here
    res = make_report([d], tmp_path / "rep", snapshot_steps_=[0])
    assert "| PROBSEEK | PROBSEEK | 1 |" in (res.out_dir / "report.md").read_text()


def test_a_committed_report_names_no_local_path():
    from tools.experiments.report import shown_path

    assert shown_path("/home/someone/runs/pucks") == "pucks"
    assert shown_path("runs/pucks") == "runs/pucks"
    assert shown_path("../elsewhere/pucks") == "pucks"


def test_a_sweep_with_a_condition_not_yet_run_reports_without_numpy_warnings(tiny_sweep, tmp_path):
    import json
    import shutil

    d = tmp_path / "sweep"
    shutil.copytree(tiny_sweep, d)
    p = d / "trials.csv"
    text = p.read_text()
    for _ in range(3):  # none of PROBSEEK's trials done: its group's ANOVA has no seeds
        text = _one_trial_pending(text)
    p.write_text(text)
    for seed in (0, 1, 2):
        s = d / "trials" / "probseek" / f"seed_{seed:03d}" / "summary.json"
        s.write_text(json.dumps(json.loads(s.read_text()) | {"status": "interrupted"}))
    res = make_report([d], tmp_path / "rep", snapshot_steps_=[0])  # warnings are errors here
    assert "| PROBSEEK | PROBSEEK | 0 |" in (res.out_dir / "report.md").read_text()
