"""The run directory: a trial's files, the one atomic write, the lock, the status, reading back.

Every tool reads and writes a trial directory through this module: the trial
loop, sweeps and their workers, ``report``, ``rescore`` and ``view`` (the
learning environments run the trial loop but write no directory).  A trial
directory holds:

``config.yaml``, ``metrics.csv``, ``robots.csv``, ``pucks.csv``, ``summary.json``
    (:data:`TRIAL_FILES`, with ``video.mp4``), ``snapshots/`` and ``trace/``;
``.trial.lock``
    while a trial runs: the file its process holds an OS lock on
    (``fcntl.flock``), holding that process's id and command.

Writes
    :func:`atomic_write` writes a temporary file beside its target and renames
    it into place, so that a reader (or a process killed mid-write) sees the
    old file or the new one, never half of one.  A failed write (a full disk)
    removes the temporary file, leaves the old one as it was, and raises an
    ``OSError`` that names the file.

The lock
    :class:`DirLock` holds ``.trial.lock`` (or a sweep's ``.sweep.lock``) for
    as long as a trial (a sweep) runs; a second one is refused with
    :class:`LockedError`, naming the holder.  The kernel releases the lock when
    its process ends, however it ends (even ``kill -9``), so a lock never
    outlives its process and a killed trial can be resumed at once.

The status
    ``summary.json``'s ``status`` is ``running``, ``complete``,
    ``interrupted`` (Ctrl-C, SIGTERM, SIGHUP) or ``failed`` (with its
    ``reason``).  A killed process cannot write anything, so
    :func:`trial_status` reads ``running`` with no live lock holder as
    ``interrupted``.

``trials.csv``
    :func:`read_sweep_table` reads a sweep's table strictly: a line that does
    not parse, a row missing, or a row that disagrees with its trial directory
    is an error naming the line.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import shlex
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import yaml

from tools.config import ConfigError

CONFIG = "config.yaml"
METRICS = "metrics.csv"
ROBOTS = "robots.csv"
PUCKS = "pucks.csv"
SUMMARY = "summary.json"
VIDEO = "video.mp4"
SNAPSHOTS = "snapshots"
TRIAL_FILES = (CONFIG, METRICS, ROBOTS, PUCKS, SUMMARY, VIDEO)
"""The files a trial directory holds (beside ``snapshots/`` and ``trace/``)."""
TRIAL_LOCK = ".trial.lock"
SWEEP_LOCK = ".sweep.lock"
SWEEP_FILE = "sweep.yaml"
TRIALS_CSV = "trials.csv"

STATUSES = ("running", "complete", "interrupted", "failed")
"""The statuses ``summary.json`` records."""
ROW_STATUSES = ("done", "pending", "interrupted", "failed")
"""The statuses of a ``trials.csv`` row."""


class LockedError(ConfigError):
    """The directory is locked by a live process (a running trial or sweep); names it."""


class TrialsCsvError(ConfigError):
    """A ``trials.csv`` that does not parse or disagrees with its trial directories."""


# --------------------------------------------------------------------------- writing


def temp_path(path: str | Path, *, suffix: str = "") -> Path:
    """The temporary file that :func:`atomic_write` (or a writer that needs a path, such
    as OpenCV's video writer) fills before :func:`commit` renames it onto ``path``.

    It is unique to this process, so two processes never write the same one."""
    p = Path(path)
    return p.with_name(f"{p.name}.{os.getpid()}.tmp{suffix}")


def commit(tmp: str | Path, path: str | Path) -> Path:
    """Rename the filled temporary file ``tmp`` onto ``path`` (atomic on one filesystem)."""
    os.replace(tmp, path)
    return Path(path)


def atomic_write(path: str | Path, data: str | bytes | Callable[[IO[bytes]], object]) -> Path:
    """Write ``data`` to ``path`` through a temporary file renamed into place.

    Parameters
    ----------
    path : path
    data : str, bytes or callable
        The content (a ``str`` is written as UTF-8), or a function that writes
        it to the binary file object it is given (``np.savez``, ``fig.savefig``).

    Raises
    ------
    OSError
        When the write fails (a full disk, say).  The temporary file is gone,
        ``path`` is as it was, and the error names ``path``.
    """
    p = Path(path)
    tmp = temp_path(p)
    try:
        with open(tmp, "wb") as fh:
            if callable(data):
                data(fh)
            else:
                fh.write(data.encode() if isinstance(data, str) else data)
        commit(tmp, p)
    except BaseException as e:
        with contextlib.suppress(OSError):
            tmp.unlink()
        if isinstance(e, OSError) and e.filename != str(p):
            raise OSError(e.errno, e.strerror or str(e), str(p)) from e
        raise
    return p


def write_json(path: str | Path, data: Any) -> Path:
    """``data`` as indented JSON with sorted keys, atomically."""
    return atomic_write(path, json.dumps(data, indent=2, sort_keys=True) + "\n")


def csv_text(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """A CSV table with ``\\n`` line ends, as every results file is written."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    w.writerows(rows)
    return buf.getvalue()


def remove_temporaries(directory: str | Path, *, subdirs: Sequence[str] = ()) -> None:
    """Remove the temporary files that a killed writer left in ``directory`` (and in its
    ``subdirs``).  Only for the holder of the directory's lock: no live writer is left."""
    d = Path(directory)
    for folder in (d, *(d / s for s in subdirs)):
        for tmp in folder.glob("*.tmp*"):
            with contextlib.suppress(OSError):
                tmp.unlink()


def remove_trial_files(out: str | Path) -> None:
    """Remove a trial's own files from ``out`` (nothing else that lives there)."""
    d = Path(out)
    for name in TRIAL_FILES:
        (d / name).unlink(missing_ok=True)
    remove_temporaries(d)
    snaps = d / SNAPSHOTS
    if snaps.is_dir():
        for png in snaps.glob("step_*.png"):
            png.unlink()


# --------------------------------------------------------------------------- the lock


@dataclass(frozen=True)
class LockHolder:
    """The process that holds a directory's lock, as it wrote itself into the lock file."""

    pid: int | None
    command: str = ""

    def __str__(self) -> str:
        if self.pid is None:
            return "another process"
        return f"process {self.pid}" + (f" ({self.command})" if self.command else "")


def _read_holder(fd: int) -> LockHolder:
    try:
        text = os.pread(fd, 4096, 0).decode(errors="replace")
    except OSError:
        text = ""
    first, _, rest = text.partition("\n")
    pid = int(first) if first.strip().isdigit() else None
    return LockHolder(pid=pid, command=rest.strip())


def lock_holder(directory: str | Path, name: str = TRIAL_LOCK) -> LockHolder | None:
    """The live process that holds ``directory``'s lock, or None when none does.

    A lock file left by a dead process is not held: the kernel released its lock."""
    import fcntl

    try:
        fd = os.open(Path(directory) / name, os.O_RDONLY)
    except OSError:
        return None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return _read_holder(fd)
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)


def _own_command() -> str:
    words = [Path(sys.argv[0]).name if sys.argv and sys.argv[0] else "python", *sys.argv[1:]]
    return shlex.join(words)[:400]


class DirLock:
    """An exclusive OS lock on ``directory/name``, held from :meth:`acquire` to :meth:`release`.

    Parameters
    ----------
    directory : path
        Made (with its parents) if missing; what was made is removed again on
        release when it is still empty, so a refused trial leaves nothing behind.
    name : str
        The lock file's name (``.trial.lock``, ``.sweep.lock``).
    what : str
        What holds it, for the refusal ("trial", "sweep").
    """

    def __init__(self, directory: str | Path, name: str = TRIAL_LOCK, *, what: str = "trial"):
        self.dir = Path(directory)
        self.path = self.dir / name
        self.what = what
        self._fd: int | None = None
        self._made: list[Path] = []

    def acquire(self, *, wait_s: float = 0.5) -> DirLock:
        """Take the lock, or raise :class:`LockedError` naming its holder.

        Waits up to ``wait_s`` for a reader's brief probe (:func:`lock_holder`) to end."""
        import fcntl

        if self.dir.exists() and not self.dir.is_dir():
            raise ConfigError(f"{self.dir}: exists and is not a directory; choose another --out")
        missing = [p for p in (self.dir, *self.dir.parents) if not p.exists()]
        self.dir.mkdir(parents=True, exist_ok=True)
        self._made = missing
        deadline = time.monotonic() + wait_s
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = _read_holder(fd)
                os.close(fd)
                if time.monotonic() < deadline:
                    time.sleep(0.05)
                    continue
                self._remove_made()
                raise LockedError(self._refusal(holder)) from None
            if self._same_file(fd):
                break
            os.close(fd)  # a holder removed the file as we opened it: lock the new one
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n{_own_command()}\n".encode())
        self._fd = fd
        return self

    def _same_file(self, fd: int) -> bool:
        try:
            a, b = os.fstat(fd), os.stat(self.path)
        except FileNotFoundError:
            return False
        return (a.st_dev, a.st_ino) == (b.st_dev, b.st_ino)

    def _refusal(self, holder: LockHolder) -> str:
        if self.what == "sweep":
            return (
                f"{self.dir}: another sweep is running in this directory ({holder}); "
                "wait for it to end or use another --out"
            )
        return (
            f"{self.dir}: a trial is running in this directory ({holder}); "
            "wait for it to end, stop it, or use another --out"
        )

    def release(self) -> None:
        """Remove the lock file and let the lock go; remove the directories made, if empty."""
        if self._fd is None:
            return
        with contextlib.suppress(OSError):
            self.path.unlink()
        os.close(self._fd)
        self._fd = None
        self._remove_made()

    def _remove_made(self) -> None:
        for p in self._made:  # deepest first
            try:
                p.rmdir()
            except OSError:
                break
        self._made = []

    def __enter__(self) -> DirLock:
        return self.acquire() if self._fd is None else self

    def __exit__(self, *exc: object) -> None:
        self.release()


# --------------------------------------------------------------------------- reading back


def read_summary(trial_dir: str | Path) -> dict[str, Any] | None:
    """A trial's ``summary.json``, or None when missing or unreadable."""
    try:
        s = json.loads((Path(trial_dir) / SUMMARY).read_text())
    except (OSError, ValueError):
        return None
    return s if isinstance(s, dict) else None


def read_config(trial_dir: str | Path) -> dict[str, Any]:
    """A trial's ``config.yaml`` (``config``, ``seed``, ``version``).

    Raises
    ------
    ConfigError
        Naming the file: missing, unreadable, or without a ``config`` mapping.
    """
    p = Path(trial_dir) / CONFIG
    if not p.is_file():
        raise ConfigError(f"{trial_dir}: not a trial directory (no {CONFIG})")
    try:
        data = yaml.safe_load(p.read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as e:
        raise ConfigError(f"{p}: unreadable ({type(e).__name__})") from None
    if not isinstance(data, dict) or not isinstance(data.get("config"), dict):
        raise ConfigError(f"{p}: not a trial's config (no 'config' section)")
    return data


def read_rows(path: str | Path) -> list[list[str]]:
    """The rows of a results CSV (its header first); ``[]`` when the file is missing."""
    try:
        with open(path, newline="") as fh:
            return list(csv.reader(fh))
    except FileNotFoundError:
        return []


def read_records(path: str | Path) -> list[dict[str, str]]:
    """The rows of a results CSV as mappings by its header (the file must exist)."""
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def read_metrics(trial_dir: str | Path) -> tuple[list[str], list[list[str]]]:
    """``(header, rows)`` of a trial's ``metrics.csv``; empty when it has none yet."""
    rows = read_rows(Path(trial_dir) / METRICS)
    return (rows[0], rows[1:]) if rows else ([], [])


@dataclass(frozen=True)
class TrialStatus:
    """What a trial directory's status is, read honestly (see :func:`trial_status`)."""

    status: str
    """``absent``, ``running``, ``complete``, ``interrupted`` or ``failed``."""
    reason: str = ""
    holder: LockHolder | None = None
    summary: dict[str, Any] | None = None

    @property
    def complete(self) -> bool:
        return self.status == "complete"

    def describe(self) -> str:
        """The status in words: ``running: process 12 (cachecons trial ...)``,
        ``interrupted: its process ended without saving (killed?)``, ``complete``."""
        if self.holder is not None:
            return f"running: {self.holder}"
        return f"{self.status}: {self.reason}" if self.reason else self.status


def trial_status(trial_dir: str | Path, *, probe: bool = True) -> TrialStatus:
    """The status of the trial in ``trial_dir``.

    ``probe=False`` when the caller holds the directory's lock itself: then
    no other process runs the trial.

    A live lock holder means ``running``, whatever ``summary.json`` says (a
    resumed trial rewrites it once its replay is done).  ``running`` in the
    summary with no live holder means the process died without saying so
    (``kill -9``, a crash, the machine): ``interrupted``.  Trial files without a
    summary mean it was stopped before its first records: ``interrupted`` too.
    """
    d = Path(trial_dir)
    holder = lock_holder(d) if probe else None
    summary = read_summary(d)
    if holder is not None:
        return TrialStatus("running", holder=holder, summary=summary)
    if summary is None:
        if any((d / f).exists() for f in TRIAL_FILES):
            return TrialStatus("interrupted", reason="stopped before its first records")
        return TrialStatus("absent")
    status = str(summary.get("status", "unknown"))
    if status == "running":
        return TrialStatus(
            "interrupted", reason="its process ended without saving (killed?)", summary=summary
        )
    return TrialStatus(status, reason=str(summary.get("reason") or ""), summary=summary)


def trial_state(trial_dir: str | Path) -> str:
    """What a sweep does with ``trial_dir``: ``done`` (complete), ``partial`` (resumable
    files), ``started`` (to start again) or ``absent``."""
    d = Path(trial_dir)
    if not d.is_dir():
        return "absent"
    s = read_summary(d)
    if s is not None and s.get("status") == "complete":
        return "done"
    if (d / CONFIG).is_file() and (d / METRICS).is_file():
        return "partial"
    return "started"


@contextlib.contextmanager
def locked(directory: str | Path, name: str, *, what: str) -> Iterator[DirLock]:
    """Hold ``directory/name`` for the ``with`` block (see :class:`DirLock`)."""
    lock = DirLock(directory, name, what=what).acquire()
    try:
        yield lock
    finally:
        lock.release()


# --------------------------------------------------------------------------- trials.csv


def write_trials_csv(path: str | Path, header: Sequence[str], rows: Sequence[dict]) -> Path:
    """Write a sweep's ``trials.csv`` atomically."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(header), lineterminator="\n", restval="")
    w.writeheader()
    w.writerows(rows)
    return atomic_write(path, buf.getvalue())


TRIALS_NEEDED = ("condition", "seed", "stc", "twc", "final_pc", "status", "dir")
"""The ``trials.csv`` columns a reader needs."""


def read_trials_csv(path: str | Path) -> list[tuple[int, dict[str, str]]]:
    """The rows of a ``trials.csv``, each with its line number, read strictly.

    Raises
    ------
    TrialsCsvError
        Naming the file and line: a line cut short or not CSV, a wrong number of
        fields, a missing column, an unknown status, a seed or a done trial's
        STC, TWC or final PC that is not a number.
    """
    p = Path(path)
    try:
        text = p.read_text()
    except UnicodeDecodeError as e:
        raise TrialsCsvError(f"{p}: not text ({e.reason})") from None
    if text and not text.endswith("\n"):
        n = text.count("\n") + 1
        raise TrialsCsvError(f"{p}: line {n}: cut short (no end of line)" + _REBUILD)
    reader = csv.reader(io.StringIO(text, newline=""))
    try:
        header = next(reader, None)
        if header is None:
            raise TrialsCsvError(f"{p}: empty")
        missing = [c for c in TRIALS_NEEDED if c not in header]
        if missing:
            raise TrialsCsvError(f"{p}: line 1: no column {', '.join(missing)}" + _REBUILD)
        out = []
        for fields in reader:
            n = reader.line_num
            if len(fields) != len(header):
                raise TrialsCsvError(
                    f"{p}: line {n}: {len(fields)} fields, the header has {len(header)}" + _REBUILD
                )
            row = dict(zip(header, fields, strict=True))
            _check_row(p, n, row)
            out.append((n, row))
    except csv.Error as e:
        raise TrialsCsvError(f"{p}: line {reader.line_num}: not CSV ({e})" + _REBUILD) from None
    return out


_REBUILD = "; rerun the sweep's command to rebuild trials.csv from the trial directories"


def _check_row(p: Path, n: int, row: dict[str, str]) -> None:
    where = f"{p}: line {n}"
    if row["status"] not in ROW_STATUSES:
        raise TrialsCsvError(
            f"{where}: status {row['status']!r} is not one of {', '.join(ROW_STATUSES)}" + _REBUILD
        )
    checks: list[tuple[str, Callable[[str], object]]] = [("seed", int)]
    if row["status"] == "done":
        checks += [("stc", int), ("twc", float), ("final_pc", float)]
    for key, kind in checks:
        try:
            kind(row[key])
        except ValueError:
            raise TrialsCsvError(
                f"{where}: {key} {row[key]!r} is not a number" + _REBUILD
            ) from None


def _cell(v: Any) -> str:
    return "" if v is None else str(v)


@dataclass(frozen=True)
class SweepTable:
    """A sweep directory's ``sweep.yaml`` and its ``trials.csv`` rows, checked."""

    sweep: dict[str, Any]
    rows: list[dict[str, str]]


def read_sweep_table(sweep_dir: str | Path) -> SweepTable:
    """Read a sweep directory's ``sweep.yaml`` and ``trials.csv``, and check them.

    ``trials.csv`` must hold one row per planned trial (every condition of
    ``sweep.yaml`` times its ``trials``), each once; a ``done`` row's trial
    directory must be complete with the row's STC, TWC and final PC; a row not
    done must not have a complete trial directory.  A sweep writes its table
    from the trial directories when it starts, so rerunning its command
    rebuilds a damaged one.

    Raises
    ------
    ConfigError
        Not a sweep directory.
    TrialsCsvError
        Naming the line that does not parse or disagrees.
    """
    d = Path(sweep_dir)
    sw_p, tr_p = d / SWEEP_FILE, d / TRIALS_CSV
    if not sw_p.is_file() or not tr_p.is_file():
        raise ConfigError(f"{d}: not a sweep directory (no {SWEEP_FILE} and {TRIALS_CSV})")
    try:
        sweep = yaml.safe_load(sw_p.read_text()) or {}
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as e:
        raise ConfigError(f"{sw_p}: unreadable ({type(e).__name__})") from None
    if not isinstance(sweep, dict) or not isinstance(sweep.get("conditions"), list):
        raise ConfigError(f"{sw_p}: not a sweep (no conditions list)")
    labels = [str(c.get("label")) for c in sweep["conditions"] if isinstance(c, dict)]
    n_trials = int(sweep.get("trials", 0) or 0)
    numbered = read_trials_csv(tr_p)
    seen: dict[tuple[str, int], int] = {}
    for n, row in numbered:
        key = (row["condition"], int(row["seed"]))
        if row["condition"] not in labels:
            raise TrialsCsvError(
                f"{tr_p}: line {n}: condition {row['condition']!r} is not in {sw_p}" + _REBUILD
            )
        if key in seen:
            raise TrialsCsvError(
                f"{tr_p}: line {n}: {key[0]} seed {key[1]} again (line {seen[key]})" + _REBUILD
            )
        seen[key] = n
        _check_against_dir(tr_p, n, row, d / row["dir"])
    planned = len(labels) * n_trials
    if len(numbered) != planned:
        last = numbered[-1][0] if numbered else 1
        raise TrialsCsvError(
            f"{tr_p}: line {last}: {len(numbered)} trials, {sw_p} plans {planned} "
            f"({len(labels)} conditions x {n_trials}); cut short?" + _REBUILD
        )
    return SweepTable(sweep=sweep, rows=[row for _, row in numbered])


def _check_against_dir(tr_p: Path, n: int, row: dict[str, str], trial_dir: Path) -> None:
    where = f"{tr_p}: line {n} ({row['condition']} seed {row['seed']})"
    st = trial_status(trial_dir)
    if row["status"] != "done":
        if st.complete:
            raise TrialsCsvError(
                f"{where}: says {row['status']}, but {trial_dir} holds a complete trial" + _REBUILD
            )
        return
    if not st.complete or st.summary is None:
        raise TrialsCsvError(f"{where}: says done, but {trial_dir} is {st.describe()}" + _REBUILD)
    for key, want in (("stc", "stc"), ("twc", "twc"), ("final_pc", "final_pc")):
        if _cell(st.summary.get(want)) != row[key]:
            raise TrialsCsvError(
                f"{where}: {key} {row[key]!r}, but {trial_dir / SUMMARY} says "
                f"{_cell(st.summary.get(want))!r}" + _REBUILD
            )
