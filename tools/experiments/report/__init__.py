"""``cachecons report``: the paper's figures and statistics (section 4) from any sweep.

Reads one or more sweep directories (``cachecons sweep``'s ``sweep.yaml``,
``trials.csv`` and trial directories; only finished trials count) and writes
into the report directory:

``report.md``
    per condition the mean, SD and 95 % CI of STC and TWC; every test's
    statistic, degrees of freedom and p value, the tests skipped and why;
    the figures embedded;
``stats.csv``
    one row per test run: ``test, metric, condition_a, condition_b, n,
    statistic, df, p_value`` (the conditions are ``trials.csv``'s labels;
    ``condition_b`` is empty for a one-group test, both are empty for a test
    across a group, whose scope the test's name gives in brackets);
``fig_pc.png``
    percentage completion against step, the mean and a ±1.96 SE band per
    condition, one panel per colour count (Fig. 7);
``fig_box.png``
    box plots of TWC and STC per condition, whiskers to the extremes (Fig. 9);
``fig_cache_var.png``
    the cache-point variance (``metrics.csv``'s ``cache_var_mean``) over time
    (Fig. 11);
``fig_informed.png``
    CACHECONS against CACHECONS_INFORMED, where a sweep has both (Fig. 12);
``fig_snapshots*.png``
    overhead snapshots, drawn from the recorded positions, of the first two
    trials of each condition at chosen steps, one grid per colour count
    (Figs. 8 and 10).

Statistics (scipy.stats and statsmodels):

- D'Agostino and Pearson's normality test (``scipy.stats.normaltest``) on TWC
  and STC per condition (it needs 8 trials);
- a repeated-measures ANOVA on STC (``statsmodels`` ``AnovaRM``, subjects the
  seeds) and Tukey's HSD (``pairwise_tukeyhsd``) across the conditions of
  each group.  A group is a set of conditions that differ only in their
  behaviour (the methods compared at one colour count, say); where no two
  conditions differ only in behaviour, the whole sweep is one group;
- paired t-tests on STC (``scipy.stats.ttest_rel``), each with a Wilcoxon
  signed-rank test beside it (``scipy.stats.wilcoxon``): PROBSEEK against
  CACHECONS, CACHECONS against CACHECONS_INFORMED and CACHECONS against
  CacheCons_Ignore in every group that has both, and the two conditions of
  any group of two.

Censoring: a trial that never reached 50 % has STC -1.  Its STC is censored
at the trial's length: every statistic uses the trial length in its place,
the report says how many there were, and the rank-based Wilcoxon test beside
each t-test does not depend on the substituted value's size.
The report is made in steps, a module each: :mod:`.data` reads the sweep
directories (``trials.csv`` through :mod:`tools.rundir`, and each trial's
directory) into conditions and their groups, :mod:`.statistics` runs the tests
and writes ``stats.csv``, :mod:`.figures` draws the figures, :mod:`.clusters`
counts the clusters at the end and draws the swarm-size figure, and
:mod:`.markdown` writes ``report.md``.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from tools.config import ConfigError
from tools.experiments.report.clusters import fig_swarm_size
from tools.experiments.report.data import (
    ConditionData,
    Group,
    TrialData,
    groups_of,
    load_results,
    method_name,
)
from tools.experiments.report.figures import (
    SNAPSHOT_STEPS,
    fig_box,
    fig_informed,
    fig_pc,
    fig_snapshots,
    informed_pairs,
    snapshot_steps,
)
from tools.experiments.report.markdown import (
    PAPER_TRIAL_STEPS,
    _markdown,
    shown_path,
    trial_length_note,
)
from tools.experiments.report.statistics import (
    NORMALTEST_MIN_N,
    SPECIAL_PAIRS,
    STATS_COLUMNS,
    StatRow,
    Stats,
    compute_stats,
    describe,
    write_stats_csv,
)

__all__ = [
    "NORMALTEST_MIN_N",
    "PAPER_TRIAL_STEPS",
    "SNAPSHOT_STEPS",
    "SPECIAL_PAIRS",
    "STATS_COLUMNS",
    "ConditionData",
    "Group",
    "ReportResult",
    "StatRow",
    "Stats",
    "TrialData",
    "add_parser",
    "compute_stats",
    "describe",
    "fig_box",
    "fig_informed",
    "fig_pc",
    "fig_snapshots",
    "groups_of",
    "informed_pairs",
    "load_results",
    "make_report",
    "method_name",
    "shown_path",
    "snapshot_steps",
    "trial_length_note",
    "write_stats_csv",
]


@dataclass(frozen=True)
class ReportResult:
    out_dir: Path
    stats: Stats
    figures: tuple[Path, ...]


def make_report(
    dirs: Sequence[str | Path],
    out_dir: str | Path | None = None,
    *,
    snapshot_steps_: Sequence[int] | None = None,
    command: str | None = None,
) -> ReportResult:
    """Write ``report.md``, ``stats.csv`` and the figures for one or more sweep directories.

    Parameters
    ----------
    dirs : sequence of path
        Sweep output directories.
    out_dir : path, optional
        Default ``<first dir>/report``.
    snapshot_steps_ : sequence of int, optional
        Steps of the snapshot grids (default 0, 2000, 10000 and the last, where recorded).
    command : str, optional
        The command line, for the report's header.
    """
    if not dirs:
        raise ValueError("dirs must name at least one sweep directory")
    conds = load_results(dirs)
    out = Path(out_dir) if out_dir is not None else Path(dirs[0]) / "report"
    out.mkdir(parents=True, exist_ok=True)
    stats = compute_stats(conds)
    write_stats_csv(out / "stats.csv", stats.rows)
    figs: list[tuple[str, Path]] = []
    if fig_pc(conds, out / "fig_pc.png"):
        figs.append(("Percentage completion (Fig. 7)", out / "fig_pc.png"))
    if fig_box(conds, out / "fig_box.png"):
        figs.append(("TWC and STC (Fig. 9)", out / "fig_box.png"))
    has_cache = fig_pc(conds, out / "fig_cache_var.png", column="cache_var_mean")
    if has_cache:
        figs.append(("Cache-point variance (Fig. 11)", out / "fig_cache_var.png"))
    if fig_informed(conds, out / "fig_informed.png"):
        figs.append(("CACHECONS against CACHECONS_INFORMED (Fig. 12)", out / "fig_informed.png"))
    if fig_swarm_size(conds, out / "fig_swarm_size.png"):
        figs.append(("Against the number of robots", out / "fig_swarm_size.png"))
    for p in fig_snapshots(conds, out, snapshot_steps_):
        figs.append(("Overhead snapshots (Figs. 8 and 10)", p))
    md = _markdown(dirs, conds, stats, figs, out, has_cache, command)
    (out / "report.md").write_text(md)
    return ReportResult(out_dir=out, stats=stats, figures=tuple(p for _, p in figs))


# --------------------------------------------------------------------------- command line


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "report", help="figures and statistics (paper section 4) from one or more sweeps"
    )
    p.add_argument("dirs", nargs="+", metavar="DIR", help="sweep output directories")
    p.add_argument("--out", metavar="REPORT_DIR", help="default DIR/report")
    p.add_argument(
        "--snapshot-steps",
        metavar="0,2000,...",
        help="steps of the snapshot grids (default 0, 2000, 10000 and the last)",
    )
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    import shlex

    steps = None
    if args.snapshot_steps:
        try:
            steps = [int(s) for s in args.snapshot_steps.split(",") if s.strip()]
        except ValueError:
            raise ConfigError(
                f"--snapshot-steps: must be step numbers like 0,2000, got {args.snapshot_steps!r}"
            ) from None
    res = make_report(
        args.dirs,
        args.out,
        snapshot_steps_=steps,
        command=shlex.join(
            ["cachecons", "report", *map(shown_path, args.dirs)]
            + (["--out", shown_path(args.out)] if args.out else [])
            + (["--snapshot-steps", args.snapshot_steps] if args.snapshot_steps else [])
        ),
    )
    print(
        f"{len(res.stats.rows)} tests ({len(res.stats.skipped)} skipped), "
        f"{len(res.figures)} figures; report in {res.out_dir / 'report.md'}"
    )
    return 0
