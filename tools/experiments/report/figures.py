"""The report's figures, matplotlib with the Agg backend (the package's notes list them).

The swarm-size figure is :func:`tools.experiments.report.clusters.fig_swarm_size`.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from tools.experiments.report.data import ConditionData, TrialData, groups_of
from tools.rundir import read_records
from visionmap.geometry import ARENA_CORNER_RADIUS_M, ARENA_WIDTH_M

SNAPSHOT_STEPS = (0, 2000, 10000)
"""Default snapshot steps (the trial's last step is added), kept where recorded."""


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
