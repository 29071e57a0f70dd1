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
"""

from __future__ import annotations

import argparse
import csv
import io
import itertools
import json
import logging
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from tools.config import ConfigError
from tools.report_clusters import clusters_table, fig_swarm_size
from tools.rundir import read_records, read_sweep_table
from visionmap.geometry import ARENA_CORNER_RADIUS_M, ARENA_WIDTH_M

log = logging.getLogger(__name__)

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
SNAPSHOT_STEPS = (0, 2000, 10000)
"""Default snapshot steps (the trial's last step is added), kept where recorded."""
PAPER_TRIAL_STEPS = 100_000
"""The length of every trial in the paper (section 4)."""
SPECIAL_PAIRS = (
    ("PROBSEEK", "CACHECONS"),
    ("CACHECONS", "CACHECONS_INFORMED"),
    ("CACHECONS", "CACHECONS_IGNORE"),
)


# --------------------------------------------------------------------------- data


@dataclass(frozen=True)
class TrialData:
    """One finished trial of a condition."""

    seed: int
    stc: int
    twc: float
    final_pc: float
    dir: Path


@dataclass
class ConditionData:
    """A condition of a sweep and its finished trials."""

    label: str
    config: dict[str, Any]
    steps: int
    trials: list[TrialData] = field(default_factory=list)
    method: str = ""

    @property
    def colours(self) -> int:
        return int(self.config.get("pucks", {}).get("colours", 0))

    @property
    def n_censored(self) -> int:
        return sum(t.stc < 0 for t in self.trials)

    def values(self, metric: str) -> dict[int, float]:
        """Seed -> value; STC censored at the trial length where 50 % was never reached."""
        if metric == "stc":
            return {t.seed: float(t.stc if t.stc >= 0 else self.steps) for t in self.trials}
        return {t.seed: float(getattr(t, metric)) for t in self.trials}


def method_name(behaviour: dict[str, Any]) -> str:
    """The paper's name for a behaviour config, with any other non-default parameters.

    Examples
    --------
    >>> method_name({"name": "cachecons", "params": {"separation": "ignore"}})
    'CACHECONS_IGNORE'
    >>> method_name({"name": "cachecons", "params": {"n_informed": 4}})
    'CACHECONS_INFORMED'
    >>> method_name({"name": "probseek", "params": {"k2": 4, "k1": 1.0}})
    'PROBSEEK k2=4'
    >>> method_name({"name": "not_installed", "params": {"a": 1}})
    'NOT_INSTALLED a=1'
    """
    name = str(behaviour.get("name", "?"))
    params = dict(behaviour.get("params") or {})
    from behaviours import BEHAVIOURS, get_behaviour

    if name in BEHAVIOURS:  # else a plugin not installed here: show every parameter
        defaults = get_behaviour(name).Params()
        params = {k: v for k, v in params.items() if getattr(defaults, k, object()) != v}
    out = name.upper()
    if name == "cachecons" and params.get("separation") == "ignore":
        out += "_IGNORE"
        params.pop("separation")
    if name == "cachecons" and int(params.get("n_informed", 0) or 0) > 0:
        out += "_INFORMED"
        params.pop("n_informed")
    extra = " ".join(f"{k}={v}" for k, v in sorted(params.items()))
    return f"{out} {extra}" if extra else out


def load_results(dirs: Sequence[str | Path]) -> list[ConditionData]:
    """The conditions and finished trials of one or more sweep directories.

    A label found in several directories with the same config is one condition
    (its seeds are merged, the first directory's trial winning); with another
    config it is renamed ``label (directory name)``.  Each directory's
    ``trials.csv`` is read strictly (:func:`tools.rundir.read_sweep_table`): a
    line that does not parse or disagrees with its trial directory is refused.
    """
    out: dict[str, ConditionData] = {}
    for d in map(Path, dirs):
        table = read_sweep_table(d)
        sw = table.sweep
        rename: dict[str, str] = {}
        for c in sw.get("conditions", []):
            label = c["label"]
            if label in out and out[label].config != c["config"]:
                rename[label] = f"{label} ({d.name})"
            key = rename.get(label, label)
            if key not in out:
                out[key] = ConditionData(
                    label=key,
                    config=c["config"],
                    steps=int(sw.get("steps", c["config"].get("steps", 0))),
                    method=method_name(c["config"].get("behaviour", {})),
                )
        for r in table.rows:
            if r["status"] != "done":
                continue
            cond = out[rename.get(r["condition"], r["condition"])]
            if any(t.seed == int(r["seed"]) for t in cond.trials):
                continue
            cond.trials.append(
                TrialData(
                    seed=int(r["seed"]),
                    stc=int(r["stc"]),
                    twc=float(r["twc"]),
                    final_pc=float(r["final_pc"]),
                    dir=d / r["dir"],
                )
            )
    for c in out.values():
        c.trials.sort(key=lambda t: t.seed)
    return list(out.values())


def _flat(d: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(d, dict) and d:
        out: dict[str, Any] = {}
        for k, v in d.items():
            out.update(_flat(v, f"{prefix}.{k}" if prefix else str(k)))
        return out
    return {prefix: json.dumps(d, sort_keys=True) if isinstance(d, dict | list) else d}


def _context(c: ConditionData) -> dict[str, Any]:
    """Everything of a condition's config but its behaviour and outputs."""
    return {
        k: v
        for k, v in _flat(c.config).items()
        if not k.startswith(("behaviour.", "outputs.")) and k not in ("description", "seed")
    }


def _short(path: str, v: Any) -> str:
    if path == "pucks.colours":
        return f"{v} colour" + ("" if v == 1 else "s")
    return f"{path}={v}"


@dataclass(frozen=True)
class Group:
    """Conditions compared with each other: they differ only in their behaviour."""

    label: str
    conditions: tuple[ConditionData, ...]


def groups_of(conds: Sequence[ConditionData]) -> list[Group]:
    """The comparison groups (see the module's notes)."""
    ctx = [_context(c) for c in conds]
    keys = [json.dumps(x, sort_keys=True, default=str) for x in ctx]
    by: dict[str, list[int]] = {}
    for i, k in enumerate(keys):
        by.setdefault(k, []).append(i)
    if all(len(v) == 1 for v in by.values()):
        return [Group(label="", conditions=tuple(conds))] if conds else []
    paths = sorted({p for x in ctx for p in x})
    varying = [p for p in paths if len({json.dumps(x.get(p), default=str) for x in ctx}) > 1]
    varying.sort(key=lambda p: (p != "pucks.colours", p))
    out = []
    for idx in by.values():
        x = ctx[idx[0]]
        label = ", ".join(_short(p, x.get(p)) for p in varying)
        out.append(Group(label=label, conditions=tuple(conds[i] for i in idx)))
    return out


# --------------------------------------------------------------------------- statistics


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
    conds = g.conditions
    what = f"repeated-measures ANOVA STC{scope}"
    if len(conds) < 2:
        out.skip(what, f"needs at least 2 conditions, the group has {len(conds)}")
        return
    vals = [c.values("stc") for c in conds]
    seeds = sorted(set.intersection(*(set(v) for v in vals)))
    y = np.array([[v[s] for s in seeds] for v in vals])  # (conditions, seeds)
    if len(seeds) < 2:
        out.skip(what, f"needs at least 2 seeds done in every condition, has {len(seeds)}")
        return
    resid = y - y.mean(axis=1, keepdims=True) - y.mean(axis=0, keepdims=True) + y.mean()
    if np.ptp(y) == 0:
        out.skip(what, f"all {y.size} STC values are equal")
    elif float((resid**2).sum()) <= 1e-12 * float(((y - y.mean()) ** 2).sum()):
        out.skip(what, "the STC values leave no residual variance (F is undefined)")
    else:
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
        else:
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


# --------------------------------------------------------------------------- figures


def _curves(c: ConditionData, column: str) -> tuple[np.ndarray, np.ndarray]:
    """(steps, values (trials, steps)) of a metrics.csv column over the condition's trials."""
    per: list[dict[int, float]] = []
    for t in c.trials:
        rows = read_records(t.dir / "metrics.csv")
        per.append({int(r["step"]): float(r[column]) for r in rows if column in r})
    if not per:
        return np.zeros(0, int), np.zeros((0, 0))
    steps = sorted(set.intersection(*(set(p) for p in per)))
    return np.asarray(steps, int), np.array([[p[s] for s in steps] for p in per])


def _band(ax: Any, steps: np.ndarray, vals: np.ndarray, label: str, color: Any) -> bool:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns
        mean = np.nanmean(vals, axis=0)
        n = np.sum(np.isfinite(vals), axis=0)
        sd = np.nanstd(vals, axis=0, ddof=1) if vals.shape[0] > 1 else np.zeros_like(mean)
    if not np.isfinite(mean).any():
        return False
    se = np.where(n > 1, sd / np.sqrt(np.maximum(n, 1)), 0.0)
    ax.plot(steps, mean, lw=2, color=color, label=f"{label} (n={vals.shape[0]})")
    ax.fill_between(steps, mean - 1.96 * se, mean + 1.96 * se, color=color, alpha=0.25, lw=0)
    return True


def _panels(conds: Sequence[ConditionData]) -> dict[int, list[ConditionData]]:
    out: dict[int, list[ConditionData]] = {}
    for c in sorted(conds, key=lambda c: c.colours):
        if c.trials:
            out.setdefault(c.colours, []).append(c)
    return out


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _grid(n: int) -> tuple[int, int]:
    cols = min(n, 2)
    return math.ceil(n / cols), cols


def _colour_title(k: int) -> str:
    return f"{k} colour" + ("" if k == 1 else "s")


def fig_pc(conds: Sequence[ConditionData], path: Path, column: str = "pc") -> bool:
    """PC (or another metrics.csv column) against step, mean ±1.96 SE, a panel per colour count."""
    plt = _plt()
    panels = _panels(conds)
    if not panels:
        return False
    rows, cols = _grid(len(panels))
    fig, axes = plt.subplots(rows, cols, figsize=(6.4 * cols, 4.2 * rows), squeeze=False)
    drew = False
    for ax, (k, cs) in zip(axes.flat, panels.items(), strict=False):
        any_here = False
        for i, c in enumerate(cs):
            steps, vals = _curves(c, column)
            if len(steps):
                any_here |= _band(ax, steps, vals, c.label, f"C{i % 10}")
        if column == "pc":
            ax.set_ylim(0, 102)
            ax.set_ylabel("percentage completion (%)")
        else:
            ax.set_ylabel("cache-point distance variance (m²)")
        ax.set_xlabel("step")
        ax.set_title(_colour_title(k))
        ax.grid(alpha=0.3)
        if any_here:
            ax.legend(fontsize=8, loc="lower right" if column == "pc" else "upper right")
        else:
            ax.text(0.5, 0.5, "no data", ha="center", va="center", transform=ax.transAxes)
        drew |= any_here
    for ax in list(axes.flat)[len(panels) :]:
        ax.set_visible(False)
    fig.suptitle(
        "Percentage completion, mean ±1.96 SE"
        if column == "pc"
        else "Cache-point variance, mean over colours, mean ±1.96 SE over trials"
    )
    fig.tight_layout()
    if drew:
        fig.savefig(path, dpi=100)
    plt.close(fig)
    return drew


def fig_box(conds: Sequence[ConditionData], path: Path) -> bool:
    """Box plots of TWC and STC per condition; whiskers to the extremes (Fig. 9)."""
    plt = _plt()
    cs = [c for c in conds if c.trials]
    if not cs:
        return False
    width = max(6.4, 0.9 * len(cs) + 2)
    fig, axes = plt.subplots(1, 2, figsize=(2 * width, 4.8))
    for ax, metric in zip(axes, ("twc", "stc"), strict=True):
        data = [list(c.values(metric).values()) for c in cs]
        ax.boxplot(data, whis=(0, 100))
        ax.set_xticks(
            range(1, len(cs) + 1), [c.label for c in cs], rotation=30, ha="right", fontsize=8
        )
        if metric == "twc":
            ax.set_ylabel("TWC")
            ax.set_title("Time-weighted completion")
        else:
            cens = sum(c.n_censored for c in cs)
            ax.set_ylabel("STC (steps)")
            ax.set_title(
                "Steps to 50 % completion"
                + (f" ({cens} censored at the trial length)" if cens else "")
            )
        ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return True


def informed_pairs(conds: Sequence[ConditionData]) -> list[tuple[ConditionData, ConditionData]]:
    """(CACHECONS, CACHECONS_INFORMED) pairs of conditions that differ only in that."""
    out = []
    for g in groups_of(conds):
        cc = [c for c in g.conditions if c.method == "CACHECONS" and c.trials]
        ci = [c for c in g.conditions if c.method == "CACHECONS_INFORMED" and c.trials]
        if len(cc) == 1 and len(ci) == 1:
            out.append((cc[0], ci[0]))
    return out


def fig_informed(conds: Sequence[ConditionData], path: Path) -> bool:
    """CACHECONS against CACHECONS_INFORMED: PC curves, a panel per pair (Fig. 12)."""
    pairs = informed_pairs(conds)
    if not pairs:
        return False
    plt = _plt()
    rows, cols = _grid(len(pairs))
    fig, axes = plt.subplots(rows, cols, figsize=(6.4 * cols, 4.2 * rows), squeeze=False)
    for ax, (a, b) in zip(axes.flat, sorted(pairs, key=lambda p: p[0].colours), strict=False):
        for i, c in enumerate((a, b)):
            steps, vals = _curves(c, "pc")
            _band(ax, steps, vals, c.label, f"C{i}")
        ax.set_ylim(0, 102)
        ax.set_xlabel("step")
        ax.set_ylabel("percentage completion (%)")
        ax.set_title(f"CACHECONS vs CACHECONS_INFORMED, {_colour_title(a.colours)}")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="lower right")
    for ax in list(axes.flat)[len(pairs) :]:
        ax.set_visible(False)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return True


def _scene_at(trial: TrialData, step: int, config: dict[str, Any]) -> dict[str, Any] | None:
    """What an overhead snapshot shows at ``step``, from pucks.csv and robots.csv."""
    from matplotlib.colors import to_rgb

    from visionmap.labels import DEFAULT_PUCK_COLOURS

    n_c = int(config.get("pucks", {}).get("colours", 1))
    colours = list(DEFAULT_PUCK_COLOURS[:n_c])
    pucks = [r for r in read_records(trial.dir / "pucks.csv") if int(r["step"]) == step]
    robots = [r for r in read_records(trial.dir / "robots.csv") if int(r["step"]) == step]
    if not pucks and not robots:
        return None
    scale = float(config.get("arena", {}).get("scale", 1.0))
    cps = np.array(
        [[[float(r[f"cache_x_{c}"]), float(r[f"cache_y_{c}"])] for c in colours] for r in robots]
    ).reshape(len(robots), n_c, 2)
    return {
        "puck_xy_m": np.array([[float(r["x_m"]), float(r["y_m"])] for r in pucks]).reshape(-1, 2),
        "puck_colour": np.array([colours.index(r["colour"]) for r in pucks], int),
        "colour_rgb": [to_rgb(c) for c in colours],
        "robot_poses": np.array(
            [[float(r["x_m"]), float(r["y_m"]), float(r["theta_rad"])] for r in robots]
        ).reshape(-1, 3),
        "carrying": [r["carrying"] == "1" for r in robots],
        "cache_points_m": cps if len(robots) else None,
        "half_width_m": ARENA_WIDTH_M / 2 * scale,
        "corner_radius_m": ARENA_CORNER_RADIUS_M * scale,
    }


def snapshot_steps(c: ConditionData, wanted: Sequence[int] | None) -> list[int]:
    """The snapshot steps that the condition's first trial recorded."""
    if not c.trials:
        return []
    recorded = {int(r["step"]) for r in read_records(c.trials[0].dir / "metrics.csv")}
    want = list(wanted) if wanted is not None else [*SNAPSHOT_STEPS, max(recorded, default=0)]
    return sorted({s for s in want if s in recorded})


def fig_snapshots(
    conds: Sequence[ConditionData], out_dir: Path, steps: Sequence[int] | None = None
) -> list[Path]:
    """A grid of overhead snapshots per colour count: rows the first two trials of each
    condition, columns the chosen steps (Figs. 8 and 10).  Cells are drawn by
    :func:`tools.snapshot.draw_snapshot` from the recorded positions."""
    from tools.snapshot import draw_snapshot

    plt = _plt()
    cells_dir = out_dir / "snapshots"
    written = []
    panels = _panels(conds)
    for k, cs in panels.items():
        cols = snapshot_steps(cs[0], steps)
        rows = [(c, t) for c in cs for t in c.trials[:2]]
        if not cols or not rows:
            continue
        fig, axes = plt.subplots(
            len(rows), len(cols), figsize=(2.4 * len(cols), 2.5 * len(rows)), squeeze=False
        )
        for i, (c, t) in enumerate(rows):
            for j, s in enumerate(cols):
                ax = axes[i, j]
                ax.set_xticks([])
                ax.set_yticks([])
                scene = _scene_at(t, s, c.config)
                if scene is None:
                    ax.set_axis_off()
                    continue
                cell = draw_snapshot(
                    cells_dir / f"{_slug(c.label)}_seed{t.seed:03d}_step{s:07d}.png",
                    **scene,
                    dpi=60,
                    legend=False,  # one legend for the whole grid, below
                )
                ax.imshow(plt.imread(cell))
                for sp in ax.spines.values():
                    sp.set_visible(False)
                if i == 0:
                    ax.set_title(f"step {s}", fontsize=9)
                if j == 0:
                    ax.set_ylabel(f"{c.label}\nseed {t.seed}", fontsize=8)
        fig.suptitle(f"Overhead snapshots, {_colour_title(k)}")
        fig.text(
            0.5,
            0.005,
            "discs: pucks in their colours; outlines: robots (edge colour tells them apart); "
            "black dot: a carried puck; squares: cache points (fill: puck colour, edge: robot)",
            ha="center",
            va="bottom",
            fontsize=7,
        )
        fig.tight_layout(rect=(0, 0.02, 1, 1))
        name = "fig_snapshots.png" if len(panels) == 1 else f"fig_snapshots_{k}colours.png"
        fig.savefig(out_dir / name, dpi=100)
        plt.close(fig)
        written.append(out_dir / name)
    return written


def _slug(label: str) -> str:
    import re

    return re.sub(r"[^a-z0-9.]+", "_", label.lower()).strip("_.") or "condition"


# --------------------------------------------------------------------------- the report


def _num(v: float) -> str:
    if v is None or not math.isfinite(v):
        return "-"
    return f"{v:.0f}" if abs(v) >= 100 else f"{v:.4g}"


def _p(p: float) -> str:
    return "< 0.0001" if p < 1e-4 else f"{p:.4f}"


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
    lines += ["", "## Conditions", ""]
    total_cens = sum(c.n_censored for c in conds)
    lines.append(
        "STC is the first recorded step with PC >= 50 %. "
        + (
            f"{total_cens} trial(s) never reached 50 %: their STC is censored, and every "
            "statistic below uses the trial's length in its place (so the means are lower "
            "bounds there); the Wilcoxon signed-rank test beside each paired t-test uses "
            "only the ranks of the differences."
            if total_cens
            else "Every trial reached 50 %: no STC is censored."
        )
    )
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
    lines += ["", "## Clusters at the end", "", *clusters_table(conds)]
    lines += ["", "## Tests", ""]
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
    lines += ["", "## Figures", ""]
    if not has_cache:
        lines.append("No condition records cache points, so there is no cache-point variance.\n")
    if not informed_pairs(conds):
        lines.append(
            "No CACHECONS and CACHECONS_INFORMED conditions differing only in that: "
            "no informed comparison.\n"
        )
    for title, p in figs:
        lines += [f"### {title}", "", f"![{title}]({p.relative_to(out)})", ""]
    return "\n".join(lines) + "\n"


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
