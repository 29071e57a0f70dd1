"""The report's end-of-trial clusters and its swarm-size figure.

Does a swarm agree on one cluster per colour, or settle on several local
ones?  PC alone cannot tell (a PC of 60 % may be one cluster of 60 % and
scattered pucks, or 60 % and a second cluster of 40 %).  At the last record of
``pucks.csv`` the global map's clusters are found as the metrics find them
(pucks of a colour closer than 1.5 puck diameters are linked), and per colour
the clusters that hold at least :data:`MAJOR_SHARE` of that colour's pucks,
and at least :data:`MAJOR_MIN_PUCKS`, are counted: one means consensus, two
or more means rival clusters.

Where a sweep's conditions differ in their robot count, :func:`fig_swarm_size`
plots STC, TWC, final PC and these clusters against the number of robots, one
line per method.
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tools.experiments.report.figures import _plt
from tools.experiments.report.statistics import describe
from tools.metrics import global_clusters

MAJOR_SHARE = 0.1
"""A cluster holding at least this share of its colour's pucks is counted as a rival."""
MAJOR_MIN_PUCKS = 3
"""... and at least this many pucks (with 10 pucks of a colour, 10 % is a lone puck)."""


@dataclass(frozen=True)
class EndClusters:
    """The global map's clusters at a trial's last record."""

    step: int
    major_per_colour: tuple[int, ...]  # clusters of >= MAJOR_SHARE and MAJOR_MIN_PUCKS
    all_per_colour: tuple[int, ...]  # every cluster, singletons included

    @property
    def mean_major(self) -> float:
        return float(np.mean(self.major_per_colour)) if self.major_per_colour else 0.0


def end_clusters(trial_dir: Path, colours: Sequence[str]) -> EndClusters | None:
    """The clusters at the last record of ``trial_dir/pucks.csv`` (None without one)."""
    path = Path(trial_dir) / "pucks.csv"
    if not path.is_file():
        return None
    last: list[dict[str, str]] = []
    with open(path, newline="") as fh:
        for row in csv.DictReader(fh):
            if last and row["step"] != last[0]["step"]:
                last = []
            last.append(row)
    if not last:
        return None
    index = {c: k for k, c in enumerate(colours)}
    xy = np.array([[float(r["x_m"]), float(r["y_m"])] for r in last])
    colour = np.array([index[r["colour"]] for r in last])
    clusters = global_clusters(xy, colour, colours=colours)
    per_colour = np.bincount(colour, minlength=len(colours))
    major = [0] * len(colours)
    every = [0] * len(colours)
    for c in clusters:
        every[c.colour_index] += 1
        need = max(MAJOR_MIN_PUCKS, MAJOR_SHARE * per_colour[c.colour_index])
        major[c.colour_index] += c.size >= need
    return EndClusters(int(last[0]["step"]), tuple(major), tuple(every))


def condition_end_clusters(cond: Any) -> list[EndClusters]:
    """:func:`end_clusters` of every trial of a report condition that has them."""
    from tools.config import config_from_dict

    colours = config_from_dict(cond.config).colour_names()
    got = (end_clusters(t.dir, colours) for t in cond.trials)
    return [g for g in got if g is not None]


def clusters_table(conds: Sequence[Any]) -> list[str]:
    """Markdown lines: per condition, the rival clusters per colour at the end."""
    lines = [
        f"Clusters at each trial's last record, per colour: those holding at least "
        f"{MAJOR_SHARE:.0%} of the colour's pucks and at least {MAJOR_MIN_PUCKS} pucks (1 is "
        "consensus on one cluster), and all clusters, single pucks included.",
        "",
        "| condition | trials | clusters >= 10 % per colour, mean | trials with one per colour "
        "| max | all clusters per colour, mean |",
        "|---|---|---|---|---|---|",
    ]
    for c in conds:
        ends = condition_end_clusters(c)
        if not ends:
            lines.append(f"| {c.label} | 0 | - | - | - | - |")
            continue
        one = sum(all(k == 1 for k in e.major_per_colour) for e in ends)
        lines.append(
            f"| {c.label} | {len(ends)} | {np.mean([e.mean_major for e in ends]):.2f} | "
            f"{one} of {len(ends)} | {max(max(e.major_per_colour) for e in ends)} | "
            f"{np.mean([np.mean(e.all_per_colour) for e in ends]):.1f} |"
        )
    return lines


def _robots(cond: Any) -> int:
    return int(cond.config.get("robots", {}).get("count", 0))


def fig_swarm_size(conds: Sequence[Any], path: Path) -> bool:
    """STC, TWC, final PC and rival clusters against the robot count, per method
    (mean and 95 % CI); False (no figure) unless the conditions differ in robots."""
    if len({_robots(c) for c in conds if c.trials}) < 2:
        return False
    plt = _plt()
    fig, axes = plt.subplots(1, 4, figsize=(16, 4))
    panels = [("stc", "STC (steps)"), ("twc", "TWC"), ("final_pc", "final PC (%)")]
    methods = sorted({c.method for c in conds if c.trials})
    for method in methods:
        mine = sorted((c for c in conds if c.method == method and c.trials), key=_robots)
        xs = [_robots(c) for c in mine]
        for ax, (metric, title) in zip(axes, panels, strict=False):
            d = [describe(list(c.values(metric).values())) for c in mine]
            _errorbar(ax, xs, d, method, title)
        d = [describe([e.mean_major for e in condition_end_clusters(c)]) for c in mine]
        _errorbar(axes[3], xs, d, method, f"clusters >= {MAJOR_SHARE:.0%} per colour")
    for ax in axes:
        ax.set_xscale("log", base=2)
        ax.set_xlabel("robots")
        ax.grid(alpha=0.3)
    axes[0].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


def _errorbar(ax: Any, xs: list[int], d: list[dict[str, float]], label: str, title: str) -> None:
    mean = np.array([x["mean"] for x in d])
    low = mean - np.array([x["ci_low"] for x in d])
    high = np.array([x["ci_high"] for x in d]) - mean
    err = np.nan_to_num(np.vstack([low, high]))
    ax.errorbar(xs, mean, yerr=err, marker="o", capsize=3, label=label)
    ax.set_title(title)
