"""``cachecons sweep``: blocks of paired trials, on one machine or a Dask cluster.

The sweep file and its conditions are :mod:`tools.experiments.sweepfile`.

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
import logging
import multiprocessing
import os
import re
import signal
import sys
import time
import uuid
from collections.abc import Iterator
from concurrent.futures import CancelledError, Future, ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from tools.config import ConfigError, TrialConfig, config_changes
from tools.experiments.sweepfile import (
    FAULT_COLUMNS,
    Condition,
    Sweep,
    column_value,
    load_sweep,
    plain,
    sweep_changes,
)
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

log = logging.getLogger(__name__)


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
    row: dict[str, Any] = {"condition": cond.label}
    for k in sweep.columns:
        row[k] = column_value(cond, k)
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
    changes = config_changes(got, plain(cfg.to_dict())) if isinstance(got, dict) else ["all"]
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
