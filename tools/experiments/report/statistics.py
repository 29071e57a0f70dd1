"""The report's tests and ``stats.csv`` (the package's notes list the tests).

A test without enough trials, or whose statistic the data leave undefined, is
skipped with its reason; the statistics libraries' warnings are kept as notes.
"""

from __future__ import annotations

import csv
import io
import itertools
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from tools.experiments.report.data import ConditionData, Group, groups_of

STATS_COLUMNS = (
    "test",
    "metric",
    "condition_a",
    "condition_b",
    "n",
    "statistic",
    "df",
    "p_value",
)
NORMALTEST_MIN_N = 8
"""scipy's ``normaltest`` (its skewness test) needs at least 8 observations."""
SPECIAL_PAIRS = (
    ("PROBSEEK", "CACHECONS"),
    ("CACHECONS", "CACHECONS_INFORMED"),
    ("CACHECONS", "CACHECONS_IGNORE"),
)


@dataclass(frozen=True)
class StatRow:
    test: str
    metric: str
    condition_a: str
    condition_b: str
    n: int
    statistic: float
    df: str
    p_value: float


@dataclass
class Stats:
    rows: list[StatRow] = field(default_factory=list)
    skipped: list[tuple[str, str]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def skip(self, what: str, why: str) -> None:
        self.skipped.append((what, why))


def _warned(stats: Stats, what: str, caught: list[warnings.WarningMessage]) -> None:
    for w in caught:
        msg = f"{what}: {w.category.__name__}: {w.message}"
        if msg not in stats.notes:
            stats.notes.append(msg)


def _scope(group: Group, n_groups: int) -> str:
    return f" [{group.label}]" if n_groups > 1 and group.label else ""


def compute_stats(conds: Sequence[ConditionData]) -> Stats:
    """Every test of the report; a test without enough trials is skipped with its reason."""
    from scipy import stats as st

    out = Stats()
    for c in conds:
        for metric in ("twc", "stc"):
            what = f"normaltest {metric.upper()} {c.label}"
            v = np.array(list(c.values(metric).values()))
            if len(v) < NORMALTEST_MIN_N:
                out.skip(what, f"needs at least {NORMALTEST_MIN_N} trials, has {len(v)}")
                continue
            if np.ptp(v) == 0:
                out.skip(what, f"all {len(v)} values are equal")
                continue
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                r = st.normaltest(v)
            _warned(out, what, caught)
            out.rows.append(
                StatRow(
                    "normaltest",
                    metric,
                    c.label,
                    "",
                    len(v),
                    float(r.statistic),
                    "2",
                    float(r.pvalue),
                )
            )
    groups = groups_of(conds)
    for g in groups:
        _group_tests(out, g, _scope(g, len(groups)))
    done: set[tuple[str, str]] = set()
    for g in groups:
        by_method: dict[str, list[ConditionData]] = {}
        for c in g.conditions:
            by_method.setdefault(c.method, []).append(c)
        pairs = []
        for a, b in SPECIAL_PAIRS:
            if len(by_method.get(a, [])) == 1 and len(by_method.get(b, [])) == 1:
                pairs.append((by_method[a][0], by_method[b][0]))
        if len(g.conditions) == 2:
            pairs.append((g.conditions[0], g.conditions[1]))
        for a, b in pairs:
            if (a.label, b.label) in done:
                continue
            done.add((a.label, b.label))
            _paired_tests(out, a, b, "stc")
    return out


def _group_tests(out: Stats, g: Group, scope: str) -> None:
    """A group's repeated-measures ANOVA and Tukey HSD on STC; neither where the group
    has fewer than 2 conditions or fewer than 2 seeds finished in every condition."""
    conds = g.conditions
    what = f"repeated-measures ANOVA STC{scope}"
    if len(conds) < 2:
        out.skip(what, f"needs at least 2 conditions, the group has {len(conds)}")
        return
    vals = [c.values("stc") for c in conds]
    seeds = sorted(set.intersection(*(set(v) for v in vals)))
    if len(seeds) < 2:
        out.skip(what, f"needs at least 2 seeds done in every condition, has {len(seeds)}")
        return
    _anova_rm(out, conds, vals, seeds, scope)
    _tukey_hsd(out, conds, scope)


def _anova_rm(
    out: Stats,
    conds: Sequence[ConditionData],
    vals: list[dict[int, float]],
    seeds: list[int],
    scope: str,
) -> None:
    """The repeated-measures ANOVA on STC over ``seeds`` (the subjects), unless F is undefined."""
    what = f"repeated-measures ANOVA STC{scope}"
    y = np.array([[v[s] for s in seeds] for v in vals])  # (conditions, seeds)
    resid = y - y.mean(axis=1, keepdims=True) - y.mean(axis=0, keepdims=True) + y.mean()
    if np.ptp(y) == 0:
        out.skip(what, f"all {y.size} STC values are equal")
        return
    if float((resid**2).sum()) <= 1e-12 * float(((y - y.mean()) ** 2).sum()):
        out.skip(what, "the STC values leave no residual variance (F is undefined)")
        return
    import pandas as pd
    from statsmodels.stats.anova import AnovaRM

    df = pd.DataFrame(
        [
            {"seed": s, "condition": c.label, "stc": v[s]}
            for c, v in zip(conds, vals, strict=True)
            for s in seeds
        ]
    )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        table = AnovaRM(df, depvar="stc", subject="seed", within=["condition"]).fit()
    t = table.anova_table.iloc[0]
    f, p = float(t["F Value"]), float(t["Pr > F"])
    if not (math.isfinite(f) and math.isfinite(p)):
        out.skip(what, "the STC values leave no residual variance (F is undefined)")
        return
    _warned(out, what, caught)
    out.rows.append(
        StatRow(
            f"anova_rm{scope}",
            "stc",
            "",
            "",
            len(seeds),
            f,
            f"{t['Num DF']:g}, {t['Den DF']:g}",
            p,
        )
    )


def _tukey_hsd(out: Stats, conds: Sequence[ConditionData], scope: str) -> None:
    """Tukey's HSD on STC across the conditions, every trial of each."""
    what = f"Tukey HSD STC{scope}"
    sizes = [len(c.trials) for c in conds]
    if min(sizes) < 2:
        out.skip(what, f"needs at least 2 trials per condition, has {min(sizes)}")
        return
    endog = np.concatenate([list(c.values("stc").values()) for c in conds])
    labels = np.concatenate([[c.label] * len(c.trials) for c in conds])
    pooled = sum(
        np.var(list(c.values("stc").values()), ddof=1) * (len(c.trials) - 1) for c in conds
    )
    if pooled == 0:
        out.skip(what, "the STC values have no variance within the conditions")
        return
    from statsmodels.stats.multicomp import pairwise_tukeyhsd

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = pairwise_tukeyhsd(endog, labels)
    _warned(out, what, caught)
    names = list(res.groupsunique)
    q = np.abs(res.meandiffs) / res.std_pairs
    for k, (i, j) in enumerate(itertools.combinations(range(len(names)), 2)):
        out.rows.append(
            StatRow(
                "tukey_hsd",
                "stc",
                str(names[i]),
                str(names[j]),
                len(endog),
                float(q[k]),
                f"{float(res.df_total):g}",
                float(res.pvalues[k]),
            )
        )


def _paired_tests(out: Stats, a: ConditionData, b: ConditionData, metric: str) -> None:
    from scipy import stats as st

    va, vb = a.values(metric), b.values(metric)
    seeds = sorted(set(va) & set(vb))
    x = np.array([va[s] for s in seeds])
    y = np.array([vb[s] for s in seeds])
    name = f"{metric.upper()} {a.label} vs {b.label}"
    if len(seeds) < 2:
        out.skip(f"paired t-test {name}", f"needs at least 2 paired trials, has {len(seeds)}")
        out.skip(
            f"Wilcoxon signed-rank {name}", f"needs at least 2 paired trials, has {len(seeds)}"
        )
        return
    d = x - y
    if np.ptp(d) == 0:
        out.skip(f"paired t-test {name}", "the differences have no variance (t is undefined)")
    else:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            r = st.ttest_rel(x, y)
        _warned(out, f"paired t-test {name}", caught)
        out.rows.append(
            StatRow(
                "ttest_rel",
                metric,
                a.label,
                b.label,
                len(seeds),
                float(r.statistic),
                str(len(seeds) - 1),
                float(r.pvalue),
            )
        )
    if not np.any(d != 0):
        out.skip(f"Wilcoxon signed-rank {name}", "every difference is zero")
        return
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        w = st.wilcoxon(x, y)
    _warned(out, f"Wilcoxon signed-rank {name}", caught)
    out.rows.append(
        StatRow(
            "wilcoxon",
            metric,
            a.label,
            b.label,
            len(seeds),
            float(w.statistic),
            "",
            float(w.pvalue),
        )
    )


def describe(values: Sequence[float]) -> dict[str, float]:
    """n, mean, SD (ddof 1) and the 95 % t confidence interval of the mean (NaN where n < 2).

    Examples
    --------
    >>> {k: round(v, 3) for k, v in describe([1.0, 2.0, 3.0]).items()}
    {'n': 3, 'mean': 2.0, 'sd': 1.0, 'ci_low': -0.484, 'ci_high': 4.484}
    """
    from scipy import stats as st

    v = np.asarray(values, float)
    n = len(v)
    mean = float(v.mean()) if n else math.nan
    sd = float(v.std(ddof=1)) if n > 1 else math.nan
    half = float(st.t.ppf(0.975, n - 1) * sd / math.sqrt(n)) if n > 1 else math.nan
    return {"n": n, "mean": mean, "sd": sd, "ci_low": mean - half, "ci_high": mean + half}


def write_stats_csv(path: Path, rows: Sequence[StatRow]) -> None:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(STATS_COLUMNS)
    for r in rows:
        w.writerow(
            [
                r.test,
                r.metric,
                r.condition_a,
                r.condition_b,
                r.n,
                repr(r.statistic),
                r.df,
                repr(r.p_value),
            ]
        )
    path.write_text(buf.getvalue())
