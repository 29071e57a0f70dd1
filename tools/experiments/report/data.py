"""The report's data: the conditions of one or more sweep directories, their finished
trials, and the groups of conditions that the report compares.

A sweep directory's ``trials.csv`` is read through :mod:`tools.rundir` (strictly) and
each finished trial's directory is where the figures read its records.  A group is a
set of conditions that differ only in their behaviour (the methods compared at one
colour count, say); where no two conditions differ only in behaviour, the whole sweep
is one group.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tools.rundir import read_sweep_table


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
