"""The sweep file: a base trial config, the conditions to run it under, trials and steps.

A sweep file names a base trial config and the conditions to run it under::

    base: ../standard.yaml        # a trial config: a path relative to this file, or a mapping
    grid:                         # YAML path -> values; the conditions are their product
      behaviour.name: [probseek, cachecons]
      pucks.colours: [2, 4, 8]
    conditions:                   # more conditions, one override mapping each
      - {label: BHD, behaviour.name: bhd, pucks.colours: 1}
    trials: 20                    # seeds 0..19 for every condition
    steps: 100000                 # default: the base config's

The conditions are the grid's product followed by the ``conditions:`` entries
(either may be left out; with neither there is one condition, the base).  A
condition's optional ``label`` replaces its generated one.  Trial k of every
condition uses seed k, so conditions are paired by seed.  Every condition's
config is built and validated before any trial starts; errors name the sweep
file, the condition and the YAML path.

:func:`load_sweep` reads one into a :class:`Sweep` (every condition's config
built and checked); :func:`sweep_changes` says how two resolved sweeps differ.
"""

from __future__ import annotations

import copy
import itertools
import json
import logging
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, ClassVar

import yaml
from pydantic import BeforeValidator, Field, ValidationError

from tools.config import ConfigError, TrialConfig, config_from_dict, load_config
from visionmap.schema import PartError, SayKind, Schema, format_error, parse

log = logging.getLogger(__name__)


SWEEP_FORMAT = "cachecons-sweep/1"
DEFAULT_TRIALS = 20
FAULT_COLUMNS = ("escapes", "flips", "overlaps")
"""The platform's fault counts, in ``summary.json["faults"]`` (pybullet_sim's names)."""
RESERVED_PATHS = ("seed", "steps")


# --------------------------------------------------------------------------- the sweep file


@dataclass(frozen=True)
class Condition:
    """One condition of a sweep: overrides of the base config, and its label."""

    label: str
    slug: str
    overrides: dict[str, Any]
    config: TrialConfig
    """The condition's config with seed 0 (trial k uses ``config_for(k)``)."""


@dataclass(frozen=True)
class Sweep:
    """A parsed, validated sweep file."""

    source: str
    base: str | dict[str, Any]
    """The base config's absolute path, or the mapping itself."""
    conditions: tuple[Condition, ...]
    columns: tuple[str, ...]
    """The grid's and conditions' YAML paths, in order: one ``trials.csv`` column each."""
    trials: int
    steps: int
    description: str = ""

    def config_for(self, condition: Condition, seed: int) -> TrialConfig:
        """The trial config of ``condition`` with ``seed``, built as ``cachecons trial`` would."""
        return _build(self.base, {**condition.overrides, "steps": self.steps, "seed": seed})

    def trial_dir(self, condition: Condition, seed: int) -> str:
        """A trial's directory, relative to the sweep's output directory."""
        return f"trials/{condition.slug}/seed_{seed:03d}"

    def resolved(self) -> dict[str, Any]:
        """The resolved sweep as plain data (what ``sweep.yaml`` holds)."""
        conds = []
        for c in self.conditions:
            cfg = plain(c.config.to_dict())
            cfg.pop("seed", None)
            conds.append({"label": c.label, "overrides": dict(c.overrides), "config": cfg})
        return {
            "format": SWEEP_FORMAT,
            "source": self.source,
            "description": self.description,
            "trials": self.trials,
            "steps": self.steps,
            "columns": list(self.columns),
            "conditions": conds,
        }


def _set_path(data: dict[str, Any], dotted: str, value: Any) -> None:
    node = data
    parts = dotted.split(".")
    for part in parts[:-1]:
        node = node.setdefault(part, {})
        if not isinstance(node, dict):
            raise ConfigError(f"{dotted}: cannot set inside a non-mapping")
    node[parts[-1]] = value


def _build(base: str | dict[str, Any], overrides: dict[str, Any]) -> TrialConfig:
    """A trial config from the base and dotted-path overrides.

    A base file goes through :func:`tools.config.load_config`, exactly as
    ``cachecons trial`` reads it.
    """
    if isinstance(base, str):
        return load_config(base, overrides=overrides)
    data = copy.deepcopy(base)
    for dotted, value in overrides.items():
        _set_path(data, dotted, value)
    return config_from_dict(data, source="base")


def plain(d: Any) -> Any:
    """Plain YAML data: tuples become lists, as they do through a YAML file."""
    if isinstance(d, dict):
        return {k: plain(v) for k, v in d.items()}
    if isinstance(d, list | tuple):
        return [plain(v) for v in d]
    return d


def _lookup(d: Any, dotted: str) -> Any:
    for part in dotted.split("."):
        if not isinstance(d, dict) or part not in d:
            return None
        d = d[part]
    return d


def _fmt_value(v: Any) -> str:
    """A value as a trials.csv cell (and in a generated label)."""
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str | int | float):
        return str(v)
    return json.dumps(v, sort_keys=True)


def condition_label(overrides: dict[str, Any]) -> str:
    """A readable label for a condition from its overrides.

    ``behaviour.name`` gives its value alone, ``behaviour.params.K`` gives
    ``K=value``, any other path ``path=value``.

    Examples
    --------
    >>> condition_label({"behaviour.name": "cachecons", "behaviour.params.separation": "ignore",
    ...                  "pucks.colours": 4})
    'cachecons separation=ignore pucks.colours=4'
    >>> condition_label({"behaviour": {"name": "probseek", "params": {"k2": 4}}})
    'probseek k2=4'
    >>> condition_label({})
    'base'
    """
    flat: dict[str, Any] = {}
    for k, v in overrides.items():
        flat.update(_flatten(v, k) if isinstance(v, dict) and v else {k: v})
    parts = []
    for k, v in flat.items():
        if k == "behaviour.name":
            parts.append(_fmt_value(v))
        elif k.startswith("behaviour.params."):
            parts.append(f"{k.removeprefix('behaviour.params.')}={_fmt_value(v)}")
        else:
            parts.append(f"{k}={_fmt_value(v)}")
    return " ".join(parts) or "base"


def _slug(label: str) -> str:
    s = re.sub(r"[^a-z0-9.]+", "_", label.lower()).strip("_.")
    return s or "condition"


_PATH_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$")


def _check_path(key: Any, at: tuple[str | int, ...] = ()) -> str:
    """``key``, a trial config's YAML path that the sweep may set (``at``: where it is)."""
    if not isinstance(key, str) or not _PATH_RE.match(key):
        raise PartError(at, f"{key!r} is not a YAML path like pucks.colours")
    if key in RESERVED_PATHS:
        what = "trial k uses seed k" if key == "seed" else "use the sweep's steps: key"
        raise PartError((*at, key), f"set by the sweep ({what})")
    return key


def _base(value: Any) -> str | dict[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, str | dict):
        raise ValueError(f"must be a config file's path or a mapping, got {value!r}")
    return value


def _grid(value: Any) -> dict[str, list[Any]]:
    """``grid``: YAML path -> a non-empty list of values (empty or null: no grid)."""
    if not value:
        return {}
    if not isinstance(value, dict):
        raise ValueError(f"must be a mapping of YAML paths to lists, got {value!r}")
    for k, vals in value.items():
        _check_path(k)
        if not isinstance(vals, list) or not vals:
            raise PartError((k,), f"must be a non-empty list of values, got {vals!r}")
    return value


def _conditions(value: Any) -> list[dict[str, Any]]:
    """``conditions``: override mappings, each with an optional ``label`` (null: none)."""
    if not value:
        return []
    if not isinstance(value, list):
        raise ValueError(f"must be a list of override mappings, got {value!r}")
    for i, c in enumerate(value):
        if not isinstance(c, dict):
            raise PartError((i,), f"must be a mapping of YAML paths to values, got {c!r}")
        label = c.get("label")
        if label is not None and (not isinstance(label, str) or not label.strip()):
            raise PartError((i, "label"), f"must be a non-empty string, got {label!r}")
        for k in c:
            if k != "label":
                _check_path(k, (i,))
    return value


class SweepFile(Schema):
    """The schema of a sweep file (the module docstring shows one).

    The conditions' trial configs are each checked by the trial's own schema, once
    built from ``base`` and their overrides.
    """

    say_kind: ClassVar[SayKind] = "always"
    kind_names: ClassVar[Mapping[type, str]] = {**Schema.kind_names, int: "an int"}

    base: Annotated[str | dict[str, Any], BeforeValidator(_base)] = Field(default_factory=dict)
    """A trial config: a path relative to the sweep file, or a mapping."""
    grid: Annotated[dict[str, list[Any]], BeforeValidator(_grid)] = Field(default_factory=dict)
    conditions: Annotated[list[dict[str, Any]], BeforeValidator(_conditions)] = Field(
        default_factory=list
    )
    trials: int = Field(DEFAULT_TRIALS, ge=1)
    steps: int = Field(None, ge=0)  # type: ignore[assignment]
    """Every trial's steps; the base config's by default (a default is not validated)."""
    description: str = ""


def sweep_from_dict(
    data: Any,
    *,
    source: str = "<sweep>",
    base_dir: str | Path = ".",
    trials: int | None = None,
    steps: int | None = None,
) -> Sweep:
    """Parse and validate a sweep (plain YAML data) and every condition's config.

    Parameters
    ----------
    data : mapping
        The sweep file's content.
    source : str
        Names the sweep in error messages.
    base_dir : path
        A relative ``base:`` path is relative to this directory.
    trials, steps : int, optional
        Override the file's ``trials`` and ``steps``.

    Raises
    ------
    ConfigError
        Naming the source, the condition and the YAML path.
    """
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: the top level must be a mapping")
    f = parse(SweepFile, data, error=ConfigError, source=source)
    try:
        return _parse(f, source, Path(base_dir), trials, steps)
    except ConfigError as e:
        raise ConfigError(f"{source}: {e}") from None


def _option(name: str, value: Any) -> int:
    """A command-line option's count (``--trials``, ``--steps``), checked by the file's key of
    the same name (its range is stated once, in :class:`SweepFile`)."""
    key = name.removeprefix("--")
    try:
        SweepFile.model_validate({key: value})
    except ValidationError as e:
        problem = format_error(e, SweepFile).removeprefix(f"{key}: ")
        raise ConfigError(f"{name}: {problem}") from None
    return int(value)


def _resolve_base(base: str | dict[str, Any], base_dir: Path) -> str | dict[str, Any]:
    """A base file's absolute path (it must exist), or the base mapping."""
    if not isinstance(base, str):
        return dict(base)
    p = Path(base)
    p = p if p.is_absolute() else base_dir / p
    if not p.is_file():
        raise ConfigError(f"base: {base!r}: no such file (relative to {base_dir})")
    return str(p.resolve())


def _parse(
    f: SweepFile, source: str, base_dir: Path, trials: int | None, steps: int | None
) -> Sweep:
    base = _resolve_base(f.base, base_dir)
    n_trials = _option("--trials", trials) if trials is not None else f.trials
    raw: list[tuple[str | None, dict[str, Any], str]] = []
    if f.grid:
        keys = list(f.grid)
        for combo in itertools.product(*(f.grid[k] for k in keys)):
            ov = dict(zip(keys, combo, strict=True))
            raw.append(
                (None, ov, "grid " + ", ".join(f"{k}={_fmt_value(v)}" for k, v in ov.items()))
            )
    for i, c in enumerate(f.conditions):
        raw.append(
            (c.get("label"), {k: v for k, v in c.items() if k != "label"}, f"conditions[{i}]")
        )
    if not raw:
        raw.append((None, {}, "base"))

    # the steps: the sweep's, else the base config's (which no condition may change)
    n_steps: int | None = _option("--steps", steps) if steps is not None else f.steps

    columns: list[str] = []
    conditions: list[Condition] = []
    labels: set[str] = set()
    slugs: set[str] = set()
    for label, ov, where in raw:
        from_grid = where.startswith("grid")
        for k in ov:
            if k not in columns:
                columns.append(k)
        name = label if label is not None else condition_label(ov)
        if name in labels:
            raise ConfigError(f"{where}: the label {name!r} is used twice; give it a label:")
        labels.add(name)
        slug = _slug(name)
        if slug in slugs:
            k = 2
            while f"{slug}_{k}" in slugs:
                k += 1
            slug = f"{slug}_{k}"
        slugs.add(slug)
        try:
            steps_ov = {} if n_steps is None else {"steps": n_steps}
            cfg = _build(base, {**ov, **steps_ov, "seed": 0})
            n_steps = cfg.steps
        except ConfigError as e:
            raise ConfigError(f"{where}: {e}" if from_grid else f"{where} ({name}): {e}") from None
        conditions.append(Condition(label=name, slug=slug, overrides=ov, config=cfg))
    seen: dict[str, str] = {}
    for c in conditions:
        key = json.dumps(c.config.to_dict(), sort_keys=True)
        if key in seen:
            log.warning("conditions %r and %r have the same config", seen[key], c.label)
        seen[key] = c.label
    return Sweep(
        source=source,
        base=base,
        conditions=tuple(conditions),
        columns=tuple(columns),
        trials=n_trials,
        steps=cfg.steps,
        description=f.description,
    )


def load_sweep(path: str | Path, *, trials: int | None = None, steps: int | None = None) -> Sweep:
    """Read and validate a sweep file (``yaml.safe_load``); see :func:`sweep_from_dict`."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"{p}: no such file")
    try:
        data = yaml.safe_load(p.read_text())
    except yaml.YAMLError as e:
        raise ConfigError(f"{p}: not valid YAML: {e}") from None
    return sweep_from_dict(
        data, source=str(p), base_dir=p.resolve().parent, trials=trials, steps=steps
    )


def _flatten(d: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(d, dict):
        out: dict[str, Any] = {}
        for k, v in d.items():
            out.update(_flatten(v, f"{prefix}.{k}" if prefix else str(k)))
        if not d and prefix:
            out[prefix] = {}
        return out
    return {prefix: d}


_DEFAULTS = _flatten(TrialConfig().to_dict())


def sweep_changes(old: dict[str, Any], new: dict[str, Any]) -> list[str]:
    """What differs between two resolved sweeps (``Sweep.resolved()``), one line each.

    A grown ``trials`` is not a change: more seeds can be added to a sweep.
    Nor is a setting that the stored sweep does not have (it was written by an
    older version) when the new one leaves it at its default.

    Examples
    --------
    >>> a = {"steps": 100, "trials": 2, "conditions": [{"label": "x", "config": {"k": 1}}]}
    >>> sweep_changes(a, {**a, "steps": 200, "trials": 3})
    ['steps: 100 -> 200']
    >>> cfg = {"k": 1, "outputs": {"trace_every": 10}}
    >>> newer = {**a, "conditions": [{"label": "x", "config": cfg}]}
    >>> sweep_changes(a, newer)  # a setting added since, at its default
    []
    """
    out = []
    if new.get("trials", 0) < old.get("trials", 0):
        out.append(f"trials: {old.get('trials')} -> {new.get('trials')} (trials may only grow)")
    if old.get("steps") != new.get("steps"):
        out.append(f"steps: {old.get('steps')} -> {new.get('steps')}")
    oc = {c["label"]: c for c in old.get("conditions", [])}
    nc = {c["label"]: c for c in new.get("conditions", [])}
    gone = [k for k in oc if k not in nc]
    added = [k for k in nc if k not in oc]
    if gone:
        out.append("conditions removed: " + ", ".join(repr(k) for k in gone))
    if added:
        out.append("conditions added: " + ", ".join(repr(k) for k in added))
    for k in oc:
        if k not in nc:
            continue
        a, b = _flatten(oc[k].get("config", {})), _flatten(nc[k].get("config", {}))
        for p in sorted(set(a) | set(b)):
            if p == "steps" and old.get("steps") != new.get("steps"):
                continue  # said once above
            if p not in a and p in _DEFAULTS and b.get(p) == _DEFAULTS[p]:
                continue  # a setting newer than the stored sweep, at its default
            if a.get(p, "<unset>") != b.get(p, "<unset>"):
                out.append(
                    f"condition {k!r}: {p}: {a.get(p, '<unset>')!r} -> {b.get(p, '<unset>')!r}"
                )
    if [c["label"] for c in old.get("conditions", [])] != [
        c["label"] for c in new.get("conditions", [])
    ] and not (gone or added):
        out.append("the conditions' order changed")
    return out


def column_value(cond: Condition, key: str) -> str:
    """The trials.csv cell of ``cond`` under the column ``key`` (a YAML path): the
    value in its resolved config, or else its override."""
    v = _lookup(cond.config.to_dict(), key)
    return _fmt_value(v if v is not None else cond.overrides.get(key))
