"""``report.md``: the report's text.

Per condition the mean, SD and 95 % CI of STC and TWC; the clusters at the end;
every test's statistic, degrees of freedom and p value, the tests skipped and
why; the figures embedded.  A report is often committed beside the code, so a
path it names is as given where relative, else only its last part
(:func:`shown_path`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

from tools.experiments.report.clusters import clusters_table
from tools.experiments.report.data import ConditionData, groups_of
from tools.experiments.report.figures import informed_pairs
from tools.experiments.report.statistics import Stats, describe

PAPER_TRIAL_STEPS = 100_000
"""The length of every trial in the paper (section 4)."""


def _num(v: float) -> str:
    if v is None or not math.isfinite(v):
        return "-"
    return f"{v:.0f}" if abs(v) >= 100 else f"{v:.4g}"


def _p(p: float) -> str:
    return "< 0.0001" if p < 1e-4 else f"{p:.4f}"


def trial_length_note(planned_steps: set[Any]) -> str | None:
    """A warning when the trials are not as long as the paper's, else None."""
    other = sorted(s for s in planned_steps if isinstance(s, int) and s != PAPER_TRIAL_STEPS)
    if not other:
        return None
    lengths = " and ".join(f"{s:,}" for s in other)
    return (
        f"Trials of {lengths} steps, not the paper's {PAPER_TRIAL_STEPS:,}: STC compares "
        "with the paper's where no trial is censored, but TWC and final PC are those of "
        "the shorter trials."
    )


def shown_path(path: str | Path) -> str:
    """A path as a committed report names it: as given if relative, else by its name only.

    A report is often committed beside the code; the absolute path of the machine
    that made it means nothing to its readers."""
    p = Path(path)
    return str(p) if not p.is_absolute() and ".." not in p.parts else p.name


def _markdown(
    dirs: Sequence[str | Path],
    conds: Sequence[ConditionData],
    stats: Stats,
    figs: list[tuple[str, Path]],
    out: Path,
    has_cache: bool,
    command: str | None,
) -> str:
    """The whole of ``report.md``: its header, then a section per part of the report."""
    lines = _header(dirs, command)
    lines += ["", "## Conditions", "", *_conditions(conds)]
    lines += ["", "## Clusters at the end", "", *clusters_table(conds)]
    lines += ["", "## Tests", "", *_tests(conds, stats)]
    lines += ["", "## Figures", "", *_figures(conds, figs, out, has_cache)]
    return "\n".join(lines) + "\n"


def _header(dirs: Sequence[str | Path], command: str | None) -> list[str]:
    """The title, a line per sweep directory, the trial-length warning, version and command."""
    from tools.trial import package_version

    lines = ["# Sweep report", ""]
    planned_steps = set()
    for d in map(Path, dirs):
        sw = yaml.safe_load((d / "sweep.yaml").read_text()) or {}
        planned_steps.add(sw.get("steps"))
        lines.append(
            f"- `{shown_path(d)}`: {sw.get('description') or Path(str(sw.get('source', d))).name}; "
            f"{len(sw.get('conditions', []))} conditions, {sw.get('trials')} trials of "
            f"{sw.get('steps')} steps planned (sweep version {sw.get('version', '?')})"
        )
    if note := trial_length_note(planned_steps):
        lines.append(f"- **{note}**")
    lines.append(f"- report made by cachecons {package_version()}")
    if command:
        lines.append(f"- command: `{command}`")
    return lines


def _conditions(conds: Sequence[ConditionData]) -> list[str]:
    """What STC's censoring means here, and a table row per condition."""
    total_cens = sum(c.n_censored for c in conds)
    lines = [
        "STC is the first recorded step with PC >= 50 %. "
        + (
            f"{total_cens} trial(s) never reached 50 %: their STC is censored, and every "
            "statistic below uses the trial's length in its place (so the means are lower "
            "bounds there); the Wilcoxon signed-rank test beside each paired t-test uses "
            "only the ranks of the differences."
            if total_cens
            else "Every trial reached 50 %: no STC is censored."
        )
    ]
    lines += [
        "",
        "| condition | method | trials | censored STC | STC mean | STC SD | STC 95 % CI "
        "| TWC mean | TWC SD | TWC 95 % CI | final PC mean |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in conds:
        s, t = describe(list(c.values("stc").values())), describe(list(c.values("twc").values()))
        fpc = describe([x.final_pc for x in c.trials])
        lines.append(
            f"| {c.label} | {c.method} | {len(c.trials)} | {c.n_censored} "
            f"(at {c.steps}) | {_num(s['mean'])} | {_num(s['sd'])} | "
            f"{_num(s['ci_low'])} to {_num(s['ci_high'])} | {t['mean']:.4f} | "
            f"{_num(t['sd'])} | {_num(t['ci_low'])} to {_num(t['ci_high'])} | "
            f"{_num(fpc['mean'])} |"
            if len(c.trials)
            else f"| {c.label} | {c.method} | 0 | - | - | - | - | - | - | - | - |"
        )
    return lines


def _tests(conds: Sequence[ConditionData], stats: Stats) -> list[str]:
    """The tests run, what their statistics are, the tests skipped and the libraries' warnings."""
    lines: list[str] = []
    if stats.rows:
        lines += [
            "| test | metric | condition a | condition b | n | statistic | df | p |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for r in stats.rows:
            lines.append(
                f"| {r.test} | {r.metric.upper()} | {r.condition_a} | {r.condition_b} | {r.n} "
                f"| {r.statistic:.4g} | {r.df or '-'} | {_p(r.p_value)} |"
            )
        lines += [
            "",
            "normaltest: D'Agostino and Pearson's K² (chi-squared, 2 df); anova_rm: "
            "repeated-measures ANOVA F with the seeds as subjects; tukey_hsd: the studentized "
            "range q of Tukey's HSD and its adjusted p; ttest_rel: paired t; wilcoxon: the "
            "signed-rank statistic W (two-sided). Groups compared by ANOVA and Tukey: "
            + "; ".join(
                f"{g.label or 'all conditions'} ({', '.join(c.label for c in g.conditions)})"
                for g in groups_of(conds)
            )
            + ".",
        ]
    else:
        lines.append("No test could be run.")
    if stats.skipped:
        lines += ["", "### Skipped", ""]
        lines += [f"- {what}: {why}" for what, why in stats.skipped]
    if stats.notes:
        lines += ["", "### Warnings from the statistics libraries", ""]
        lines += [f"- {n}" for n in stats.notes]
    return lines


def _figures(
    conds: Sequence[ConditionData], figs: list[tuple[str, Path]], out: Path, has_cache: bool
) -> list[str]:
    """Why a figure is missing, then each figure embedded under its title."""
    lines: list[str] = []
    if not has_cache:
        lines.append("No condition records cache points, so there is no cache-point variance.\n")
    if not informed_pairs(conds):
        lines.append(
            "No CACHECONS and CACHECONS_INFORMED conditions differing only in that: "
            "no informed comparison.\n"
        )
    for title, p in figs:
        lines += [f"### {title}", "", f"![{title}]({p.relative_to(out)})", ""]
    return lines
