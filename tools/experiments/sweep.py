"""``cachecons sweep``: blocks of paired trials, on one machine or a Dask cluster.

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

Results in the output directory:

``sweep.yaml``
    the resolved sweep (every condition's full config); a later run with a
    changed sweep is refused, naming what changed (only ``trials`` may grow);
``trials/<condition>/seed_NNN/``
    one trial directory each, as ``cachecons trial`` writes it (file for file
    the same as ``cachecons trial`` with that config and seed);
``trials.csv``
    one row per planned trial: ``condition``, one column per grid or
    condition key (named by its YAML path, holding the trial's resolved
    value), ``seed``, ``steps``, ``stc`` (-1 where 50 % was never reached),
    ``twc``, ``final_pc``, the fault counts, ``wall_s``, ``status`` (``done``
    for a finished trial, else ``pending``, ``interrupted`` or ``failed``) and
    ``dir`` (relative to the output directory); rewritten atomically after
    every finished trial.

Rerunning the same command resumes: finished trials are not run again (their
rows are rebuilt from their files), a trial cut short is resumed where its
files allow it (``run_trial(resume=True)``: deterministic replay up to its last
record) and otherwise started again from scratch.

Execution: a local process pool (``-j N``, one worker per core by default;
each worker a fresh ``spawn`` process with BLAS thread pools and OpenCV pinned
to one thread), or an existing ``dask.distributed`` scheduler (``--dask
ADDRESS``).  With Dask, every worker writes its trial straight into the output
directory, so that directory must be on a filesystem that all workers see at
the same absolute path; the client only writes ``sweep.yaml`` and
``trials.csv``.  Start the workers with one thread each (``dask worker ADDRESS
--nthreads 1 --nworkers N``); the nanny sets ``OMP_NUM_THREADS`` and its kin
to 1 by default (``distributed.nanny.pre-spawn-environ``).
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import itertools
import json
import logging
import multiprocessing
import os
import re
import signal
import sys
import time
import uuid
from collections.abc import Iterator, Mapping
from concurrent.futures import CancelledError, Future, ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, ClassVar

import yaml
from pydantic import BeforeValidator, Field, ValidationError

from tools.config import ConfigError, TrialConfig, config_changes, config_from_dict, load_config
from tools.experiments.worker import THREAD_ENV, init_worker, running_trial
from tools.rundir import (
    SWEEP_LOCK,
    LockedError,
    atomic_write,
    locked,
    read_summary,
    remove_temporaries,
    trial_state,
    trial_status,
    write_trials_csv,
)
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
            cfg = _plain(c.config.to_dict())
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


def _plain(d: Any) -> Any:
    """Plain YAML data: tuples become lists, as they do through a YAML file."""
    if isinstance(d, dict):
        return {k: _plain(v) for k, v in d.items()}
    if isinstance(d, list | tuple):
        return [_plain(v) for v in d]
    return d


def _lookup(d: Any, dotted: str) -> Any:
    for part in dotted.split("."):
        if not isinstance(d, dict) or part not in d:
            return None
        d = d[part]
    return d


def _fmt_value(v: Any) -> str:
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


# --------------------------------------------------------------------------- one trial


def pin_threads() -> None:
    """Pin this process's numerical thread pools to one thread (OpenCV, and BLAS via env).

    The environment variables only take effect in processes started after this
    call (or before numpy is imported here); local workers get them at spawn.
    """
    for k in THREAD_ENV:
        os.environ[k] = "1"
    import cv2

    cv2.setNumThreads(1)


def run_sweep_trial(cfg: TrialConfig, trial_dir: str) -> dict[str, Any]:
    """Run, resume or skip one trial of a sweep; the worker's task.

    Returns ``{"summary": ..., "how": "skipped" | "ran" | "resumed" | "restarted"}``.
    A trial cut short is resumed when its files allow it, else its files are
    replaced by the trial run again from the start (``overwrite``).  A trial
    that another process is running (:class:`tools.rundir.LockedError`) is left
    to it.
    """
    pin_threads()
    with running_trial():
        return _run_or_resume(cfg, Path(trial_dir))


def _run_or_resume(cfg: TrialConfig, d: Path) -> dict[str, Any]:
    from tools.trial import run_trial

    state = trial_state(d)
    if state == "done":
        return {"summary": read_summary(d), "how": "skipped"}
    if state == "partial":
        try:
            res = run_trial(cfg, d, resume=True, progress=False)
            return {"summary": res.summary, "how": "resumed"}
        except (KeyboardInterrupt, LockedError):
            raise
        except Exception as e:  # any unusable partial result: start it again cleanly
            log.warning("%s: cannot resume (%s: %s); running it again", d, type(e).__name__, e)
            state = "started"
    res = run_trial(cfg, d, overwrite=state == "started", progress=False)
    return {"summary": res.summary, "how": "restarted" if state == "started" else "ran"}


# --------------------------------------------------------------------------- trials.csv


def trials_header(sweep: Sweep) -> list[str]:
    """The columns of ``trials.csv``."""
    return [
        "condition",
        *sweep.columns,
        "seed",
        "steps",
        "stc",
        "twc",
        "final_pc",
        *FAULT_COLUMNS,
        "wall_s",
        "status",
        "dir",
    ]


def _row(
    sweep: Sweep, cond: Condition, seed: int, summary: dict[str, Any] | None, status: str
) -> dict[str, Any]:
    cfg = cond.config.to_dict()
    row: dict[str, Any] = {"condition": cond.label}
    for k in sweep.columns:
        v = _lookup(cfg, k)
        row[k] = _fmt_value(v if v is not None else cond.overrides.get(k))
    row.update(seed=seed, steps=sweep.steps, dir=sweep.trial_dir(cond, seed), status=status)
    if summary is not None and status == "done":
        faults = summary.get("faults") or {}
        row.update(
            stc=summary.get("stc"),
            twc=summary.get("twc"),
            final_pc=summary.get("final_pc"),
            wall_s=summary.get("wall_time_s"),
            **{f: faults.get(f, "") for f in FAULT_COLUMNS},
        )
    return row


# --------------------------------------------------------------------------- the sweep


@dataclass
class SweepResult:
    """The outcome of :func:`run_sweep`: counts by what happened to each trial."""

    out_dir: Path
    rows: list[dict[str, Any]]
    counts: dict[str, int] = field(default_factory=dict)

    @property
    def all_done(self) -> bool:
        return all(r["status"] == "done" for r in self.rows)


def _check_stored(out: Path, sweep: Sweep) -> None:
    """Refuse a sweep that differs from the one stored in ``out``; store it if new."""
    new = sweep.resolved()
    stored = out / "sweep.yaml"
    if stored.is_file():
        old = yaml.safe_load(stored.read_text()) or {}
        changes = sweep_changes(old, new)
        if changes:
            raise ConfigError(
                f"{out}: holds a different sweep ({sweep.source} changed, or other options): "
                + "; ".join(changes)
                + "; use another --out"
            )
        if new["trials"] == old.get("trials"):
            return
        log.info("%s: trials %s -> %s", out, old.get("trials"), new["trials"])
    new["version"] = _version()
    atomic_write(stored, yaml.safe_dump(new, sort_keys=False))


def _version() -> str:
    from tools.trial import package_version

    return package_version()


@contextlib.contextmanager
def _pinned_env() -> Iterator[None]:
    old = {k: os.environ.get(k) for k in THREAD_ENV}
    os.environ.update({k: "1" for k in THREAD_ENV})
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def default_jobs() -> int:
    """One worker per core this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def run_sweep(
    sweep: Sweep,
    out_dir: str | Path,
    *,
    jobs: int | None = None,
    dask_address: str | None = None,
    progress: bool = True,
    only: str | None = None,
) -> SweepResult:
    """Run (or resume) every trial of ``sweep`` into ``out_dir``.

    Parameters
    ----------
    sweep : Sweep
    out_dir : path
    jobs : int, optional
        Local worker processes (default: one per core).  Ignored with ``dask_address``.
    dask_address : str, optional
        A ``dask.distributed`` scheduler's address; the workers write into
        ``out_dir``, which must be on a filesystem they share.
    progress : bool
        A progress bar over trials, with an ETA.
    only : str, optional
        A regular expression: run only the conditions whose label it matches
        (``re.search``), for example the cheap ones first.  ``trials.csv``
        still lists every trial; the others keep the status they have.

    Raises
    ------
    ConfigError
        When ``out_dir`` holds a different sweep (before any trial starts).
    KeyboardInterrupt
        After the running trials saved their partial results and
        ``trials.csv`` was written.
    """
    if jobs is not None and jobs < 1:
        raise ValueError(f"jobs must be >= 1, got {jobs}")
    chosen = _chosen_conditions(sweep, only)
    out = Path(out_dir).resolve()
    out.mkdir(parents=True, exist_ok=True)
    with locked(out, SWEEP_LOCK, what="sweep"):  # released by the OS however the process ends
        remove_temporaries(out)
        return _run_sweep(sweep, out, jobs, dask_address, progress, chosen)


def _chosen_conditions(sweep: Sweep, only: str | None) -> set[int]:
    """The indices of the conditions whose label ``only`` matches (all without it)."""
    if only is None:
        return set(range(len(sweep.conditions)))
    try:
        pattern = re.compile(only)
    except re.error as e:
        raise ConfigError(f"--only {only!r}: not a regular expression ({e})") from None
    chosen = {i for i, c in enumerate(sweep.conditions) if pattern.search(c.label)}
    if not chosen:
        labels = ", ".join(repr(c.label) for c in sweep.conditions)
        raise ConfigError(f"--only {only!r}: matches none of the conditions ({labels})")
    return chosen


def _run_sweep(
    sweep: Sweep,
    out: Path,
    jobs: int | None,
    dask_address: str | None,
    progress: bool,
    chosen: set[int],
) -> SweepResult:
    _check_stored(out, sweep)
    header = trials_header(sweep)
    rows, todo, counts = _plan(sweep, out, chosen)
    csv_path = out / "trials.csv"

    def ordered() -> list[dict[str, Any]]:
        return [rows[k] for k in sorted(rows, key=lambda k: (k[0], k[1]))]

    write_trials_csv(csv_path, header, ordered())
    if todo:
        log.info("%s: %d trials to run, %d already done", out, len(todo), counts["skipped"])
    bar = _progress_bar(sweep, counts["skipped"], len(todo)) if progress else None

    def finished(key: tuple[int, int], fut: Future) -> None:
        rows[key], counted = _finished_row(sweep, out, key, fut, counts)
        if not counted:
            return
        write_trials_csv(csv_path, header, ordered())
        if bar is not None:
            bar.update(1)

    try:
        if todo and dask_address:
            _run_dask(sweep, out, todo, dask_address, finished)
        elif todo:
            _run_local(sweep, out, todo, jobs or default_jobs(), finished)
    finally:
        write_trials_csv(csv_path, header, ordered())
        if bar is not None:
            bar.close()
    return SweepResult(out_dir=out, rows=ordered(), counts=counts)


def _plan(
    sweep: Sweep, out: Path, chosen: set[int]
) -> tuple[dict[tuple[int, int], dict[str, Any]], list[tuple[int, int]], dict[str, int]]:
    """Every trial's ``trials.csv`` row as its directory stands, keyed by (condition, seed);
    the trials of the ``chosen`` conditions still to run; the counts, finished ones skipped."""
    rows: dict[tuple[int, int], dict[str, Any]] = {}
    todo: list[tuple[int, int]] = []
    counts = {"skipped": 0, "ran": 0, "resumed": 0, "restarted": 0, "failed": 0}
    for seed in range(sweep.trials):  # seed-major: a partial sweep holds whole pairs
        for ci, cond in enumerate(sweep.conditions):
            d = out / sweep.trial_dir(cond, seed)
            if trial_state(d) == "done":
                _check_trial_config(d, sweep.config_for(cond, seed))
                rows[ci, seed] = _row(sweep, cond, seed, read_summary(d), "done")
                counts["skipped"] += 1
            else:
                st = trial_status(d).status  # "running": another process runs it alone
                status = {"absent": "pending", "running": "pending", "failed": "failed"}.get(
                    st, "interrupted"
                )
                rows[ci, seed] = _row(sweep, cond, seed, None, status)
                if ci in chosen:
                    todo.append((ci, seed))
    return rows, todo, counts


def _progress_bar(sweep: Sweep, done: int, todo: int) -> Any:
    """A progress bar over the sweep's trials (tqdm, on stderr), ``done`` of them already."""
    from tqdm import tqdm

    return tqdm(
        total=done + todo,
        initial=done,
        unit="trial",
        dynamic_ncols=True,
        desc=Path(sweep.source).stem,
        file=sys.stderr,
    )


def _finished_row(
    sweep: Sweep, out: Path, key: tuple[int, int], fut: Future, counts: dict[str, int]
) -> tuple[dict[str, Any], bool]:
    """The ``trials.csv`` row of a trial whose future is done, counted in ``counts``; and
    whether it counts as finished (not when it was interrupted or cancelled, or its worker
    died: the sweep is stopping, and writes ``trials.csv`` once it has stopped)."""
    ci, seed = key
    cond = sweep.conditions[ci]
    try:
        res = fut.result()
    except KeyboardInterrupt:
        return _row(sweep, cond, seed, None, "interrupted"), False
    except LockedError as e:
        log.error("%s seed %d: not run here: %s", cond.label, seed, e)
        row = _row(sweep, cond, seed, None, "pending")
        counts["locked"] = counts.get("locked", 0) + 1
        return row, True
    except CancelledError:  # dask's FutureCancelledError is one too
        return _row(sweep, cond, seed, None, "interrupted"), False
    except BrokenProcessPool as e:
        log.error("%s seed %d: its worker process died (%s)", cond.label, seed, e)
        return _row(sweep, cond, seed, None, "interrupted"), False
    except Exception as e:
        d = out / sweep.trial_dir(cond, seed)
        log.error("%s seed %d failed (%s): %s: %s", cond.label, seed, d, type(e).__name__, e)
        row = _row(sweep, cond, seed, None, "failed")
        counts["failed"] += 1
        return row, True
    s = res["summary"]
    status = "done" if s and s.get("status") == "complete" else str(s.get("status"))
    row = _row(sweep, cond, seed, s, status)
    counts[res["how"]] = counts.get(res["how"], 0) + 1
    return row, True


def _check_trial_config(d: Path, cfg: TrialConfig) -> None:
    try:
        got = (yaml.safe_load((d / "config.yaml").read_text()) or {}).get("config")
    except (OSError, yaml.YAMLError):
        got = None
    changes = config_changes(got, _plain(cfg.to_dict())) if isinstance(got, dict) else ["all"]
    if changes:
        raise ConfigError(
            f"{d}: a finished trial whose config.yaml is not its condition's config "
            f"({'; '.join(changes)}); move it away to run it again"
        )


def _run_local(sweep: Sweep, out: Path, todo: list[tuple[int, int]], jobs: int, finished) -> None:
    ctx = multiprocessing.get_context("spawn")
    stop = ctx.Event()
    interrupted = False
    with _pinned_env():
        ex = ProcessPoolExecutor(
            max_workers=min(jobs, len(todo)),
            mp_context=ctx,
            initializer=init_worker,
            initargs=(stop, os.getpid()),
        )
    futs: dict[Future, tuple[int, int]] = {}
    wait = True
    try:
        with _pinned_env():  # workers start on demand, as tasks arrive
            for ci, seed in todo:
                cond = sweep.conditions[ci]
                f = ex.submit(
                    run_sweep_trial,
                    sweep.config_for(cond, seed),
                    str(out / sweep.trial_dir(cond, seed)),
                )
                futs[f] = (ci, seed)
        for f in as_completed(futs):
            finished(futs.pop(f), f)
    except KeyboardInterrupt:
        interrupted = True
        log.warning("interrupted: waiting for the running trials to save their results")
        stop.set()  # running trials are interrupted, queued ones do not start
        for f in list(futs):
            if f.cancel():
                futs.pop(f)
        try:
            for f, key in list(futs.items()):
                with contextlib.suppress(Exception):
                    f.exception()  # waits for it
                finished(key, f)
        except KeyboardInterrupt:
            log.warning("interrupted again: not waiting for the running trials")
            wait = False
    finally:
        ex.shutdown(wait=wait, cancel_futures=True)
    if interrupted:
        # raised afresh, out of the handler, so that no traceback keeps the pool's
        # semaphores alive until exit (the resource tracker would call them leaked)
        del ex, stop, futs
        raise KeyboardInterrupt


def _run_dask(sweep: Sweep, out: Path, todo: list[tuple[int, int]], address: str, finished) -> None:
    try:
        from distributed import Client
        from distributed import as_completed as dask_completed
    except ImportError:
        raise ConfigError(
            "--dask: needs dask.distributed (pip install 'cachecons[dask]')"
        ) from None
    client = Client(address, set_as_default=False)
    try:
        threads = client.nthreads()
        if any(n > 1 for n in threads.values()):
            log.warning(
                "some Dask workers run %d threads; start them with --nthreads 1 so that "
                "each trial has a core",
                max(threads.values()),
            )
        futs = {}
        for ci, seed in todo:
            cond = sweep.conditions[ci]
            f = client.submit(
                run_sweep_trial,
                sweep.config_for(cond, seed),
                str(out / sweep.trial_dir(cond, seed)),
                key=f"cachecons-trial-{cond.slug}-seed{seed}-{uuid.uuid4().hex[:8]}",
                pure=False,
            )
            futs[f.key] = (f, (ci, seed))
        try:
            for f in dask_completed([f for f, _ in futs.values()], loop=client.loop):
                finished(futs.pop(f.key)[1], f)
        except KeyboardInterrupt:
            client.cancel([f for f, _ in futs.values()])
            raise
    finally:
        client.close()


# --------------------------------------------------------------------------- command line


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sweep",
        help="run a sweep of paired trials (locally or on a Dask cluster)",
        description="Run every condition of a sweep file for seeds 0..trials-1; "
        "rerun the same command to resume.",
    )
    p.add_argument("sweep", help="sweep YAML (see configs/experiments/)")
    p.add_argument("--out", metavar="DIR", help="results directory (default runs/<sweep>)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("-j", "--jobs", type=int, metavar="N", help="local workers (default: cores)")
    g.add_argument("--dask", metavar="ADDRESS", help="an existing dask.distributed scheduler")
    p.add_argument("--trials", type=int, metavar="K", help="override the sweep's trials")
    p.add_argument("--steps", type=int, metavar="N", help="override the sweep's steps")
    p.add_argument("--only", metavar="REGEX", help="run only the conditions whose label matches")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_main)


def _sigterm(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def _main(args: argparse.Namespace) -> int:
    signal.signal(signal.SIGTERM, _sigterm)  # stop like Ctrl-C: running trials save their state
    sweep = load_sweep(args.sweep, trials=args.trials, steps=args.steps)
    out = Path(args.out) if args.out else Path("runs") / Path(args.sweep).stem
    n = len(sweep.conditions) * sweep.trials
    t0 = time.perf_counter()
    try:
        res = run_sweep(
            sweep,
            out,
            jobs=args.jobs,
            dask_address=args.dask,
            progress=not args.no_progress,
            only=args.only,
        )
    except KeyboardInterrupt:
        print(f"interrupted: finished trials are in {out}; rerun the same command to resume")
        return 130
    done = sum(r["status"] == "done" for r in res.rows)
    c = res.counts
    print(
        f"{done} of {n} trials done ({c['skipped']} already, {c['ran']} run, "
        f"{c['resumed']} resumed, {c['restarted']} restarted, {c['failed']} failed"
        + (f", {c['locked']} run by another process" if c.get("locked") else "")
        + ") "
        f"in {time.perf_counter() - t0:.0f} s; results in {out / 'trials.csv'}"
    )
    return 0 if res.all_done else 1
