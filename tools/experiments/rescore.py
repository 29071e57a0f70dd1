"""``cachecons rescore``: a trial's metrics again, from its recorded puck positions alone.

The trial loop scores every record online (``metrics.csv``, ``summary.json``)
from the simulator's exact positions.  This recomputes PC, STC, TWC and the
clusters from ``pucks.csv`` with the same functions (:mod:`tools.metrics`,
:func:`visionmap.clusters.find_clusters`), optionally with another cluster
link distance, to answer "what if" after the fact.

``pucks.csv`` holds positions rounded to a few decimals (5: 10 um).  Where a
pair of same-coloured pucks lies closer to the link distance than that
rounding can move it, the rounded positions cannot tell on which side the
exact ones were; such records are counted as ``uncertain_records`` (0 means
the result is exactly what the exact positions give).  PC is rounded to 4
decimals, as ``metrics.csv`` records it, before STC and TWC are computed from
it, as the trial does.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tools import rundir
from tools.config import ConfigError, config_from_dict
from tools.metrics import (
    global_clusters,
    percentage_completion,
    steps_to_completion,
    time_weighted_completion,
)
from visionmap.clusters import LINK_DISTANCE_M

LOSSLESS_DECIMALS = 15
"""Positions with this many decimals or more are taken as written losslessly (``repr``)."""
PC_DECIMALS = 4
"""The trial records PC with 4 decimals (``metrics.csv``) and computes STC, TWC and the
final PC from the recorded values; rescoring rounds the same way to give the same numbers."""


@dataclass(frozen=True)
class Rescore:
    """Metrics recomputed from recorded positions.

    Attributes
    ----------
    steps : (T,) int
        The recorded steps.
    pc : (T,) float
        Percentage completion at each, rounded to 4 decimals as the trial records it.
    largest : (T, C) int
        Size of the largest cluster of each colour at each.
    clusters : (T, C) int
        Number of clusters (singletons included) of each colour at each.
    colours : tuple of str
    link_distance_m : float
    uncertain_records : int
        Records where a same-coloured pair lies within the positions' rounding
        of the link distance (see the module's notes).
    position_decimals : int
    """

    steps: np.ndarray
    pc: np.ndarray
    largest: np.ndarray
    clusters: np.ndarray
    colours: tuple[str, ...]
    link_distance_m: float
    uncertain_records: int
    position_decimals: int

    @property
    def stc(self) -> int:
        """Steps to 50 % completion; -1 if never."""
        return steps_to_completion(self.steps.tolist(), self.pc.tolist())

    @property
    def twc(self) -> float:
        """Time-weighted completion."""
        return time_weighted_completion(self.steps.tolist(), self.pc.tolist())

    def as_dict(self) -> dict[str, Any]:
        """The JSON summary: stc, twc, final_pc, and the final clusters per colour."""
        last = len(self.steps) - 1
        return {
            "stc": self.stc,
            "twc": self.twc,
            "final_pc": float(self.pc[last]) if last >= 0 else None,
            "final_largest": {c: int(self.largest[last, k]) for k, c in enumerate(self.colours)}
            if last >= 0
            else {},
            "final_clusters": {c: int(self.clusters[last, k]) for k, c in enumerate(self.colours)}
            if last >= 0
            else {},
            "link_distance_m": self.link_distance_m,
            "records": len(self.steps),
            "last_step": int(self.steps[last]) if last >= 0 else None,
            "uncertain_records": self.uncertain_records,
            "position_decimals": self.position_decimals,
        }


def _colours(trial_dir: Path) -> tuple[str, ...]:
    data = rundir.read_config(trial_dir)
    return config_from_dict(data["config"], source=str(trial_dir / rundir.CONFIG)).colour_names()


def _decimals(s: str) -> int:
    return len(s) - s.index(".") - 1 if "." in s else 0


def rescore(trial_dir: str | Path, *, link_distance_m: float = LINK_DISTANCE_M) -> Rescore:
    """Recompute a trial's completion metrics from its ``pucks.csv``.

    Parameters
    ----------
    trial_dir : path
        A directory written by ``cachecons trial`` (or a sweep).
    link_distance_m : float
        The cluster link distance (default the paper's, 9.45 cm).

    Returns
    -------
    Rescore
    """
    if not (isinstance(link_distance_m, int | float) and link_distance_m > 0):
        raise ValueError(f"link_distance_m must be > 0, got {link_distance_m!r}")
    d = Path(trial_dir)
    colours = _colours(d)
    index = {c: k for k, c in enumerate(colours)}
    p = d / rundir.PUCKS
    if not p.is_file():
        raise ConfigError(f"{d}: no pucks.csv")
    by_step: dict[int, tuple[list[tuple[float, float]], list[int]]] = {}
    decimals, most = 99, 0
    with open(p, newline="") as fh:
        for row in csv.DictReader(fh):
            xy, ci = by_step.setdefault(int(row["step"]), ([], []))
            xy.append((float(row["x_m"]), float(row["y_m"])))
            if row["colour"] not in index:
                raise ConfigError(f"{p}: colour {row['colour']!r} is not one of {colours}")
            ci.append(index[row["colour"]])
            dx, dy = _decimals(row["x_m"]), _decimals(row["y_m"])
            decimals, most = min(decimals, dx, dy), max(most, dx, dy)
    if most >= LOSSLESS_DECIMALS:  # written with repr(): the exact doubles
        decimals, slack = most, 0.0
    else:  # rounding moves a pair's distance by up to 2 * sqrt(2) * half a unit in the last place
        decimals = 0 if decimals == 99 else decimals
        slack = 2.0 * math.sqrt(2.0) * 0.5 * 10.0**-decimals
    n_c = len(colours)
    steps = sorted(by_step)
    pc = np.zeros(len(steps))
    largest = np.zeros((len(steps), n_c), int)
    n_clusters = np.zeros((len(steps), n_c), int)
    uncertain = 0
    for t, s in enumerate(steps):
        xy_l, ci_l = by_step[s]
        xy, ci = np.asarray(xy_l, float).reshape(-1, 2), np.asarray(ci_l, int)
        v, largest[t] = percentage_completion(
            xy, ci, n_colours=n_c, link_distance_m=link_distance_m
        )
        pc[t] = float(f"{v:.{PC_DECIMALS}f}")  # as metrics.csv records it
        for c in global_clusters(xy, ci, colours=colours, link_distance_m=link_distance_m):
            n_clusters[t, c.colour_index] += 1
        if len(xy) > 1:
            dist = np.linalg.norm(xy[:, None, :] - xy[None, :, :], axis=2)
            near = (np.abs(dist - link_distance_m) <= slack) & (ci[:, None] == ci[None, :])
            if np.triu(near, 1).any():
                uncertain += 1
    return Rescore(
        steps=np.asarray(steps, int),
        pc=pc,
        largest=largest,
        clusters=n_clusters,
        colours=colours,
        link_distance_m=float(link_distance_m),
        uncertain_records=uncertain,
        position_decimals=decimals,
    )


# --------------------------------------------------------------------------- command line


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "rescore",
        help="recompute a trial's PC, STC, TWC and clusters from its recorded positions",
    )
    p.add_argument("trial_dir", metavar="TRIAL_DIR", help="a trial's results directory")
    p.add_argument(
        "--link-distance-m",
        type=float,
        default=LINK_DISTANCE_M,
        metavar="D",
        help=f"cluster link distance in metres (default {LINK_DISTANCE_M:g}, the paper's)",
    )
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    res = rescore(args.trial_dir, link_distance_m=args.link_distance_m)
    print(json.dumps(res.as_dict(), sort_keys=False))
    return 0
