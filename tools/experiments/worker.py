"""The start of a local sweep worker process: light on purpose.

``ProcessPoolExecutor`` runs the initializer before it unpickles the first
task, and importing this module imports nothing numerical, so the thread
limits set here come before numpy, OpenCV and pybullet load in the worker.

It also makes a worker stop cleanly when the sweep is interrupted: Ctrl-C (or
the parent's stop event) interrupts the trial that is running, once, so that
it saves its partial result; an idle worker ignores it, and no new trial
starts once the stop event is set.

And a worker dies with its sweep, however the sweep dies (``kill -9``
included): on Linux the kernel sends it SIGTERM when its parent ends
(``prctl(PR_SET_PDEATHSIG)``), and everywhere a thread watches
``os.getppid()``.  A running trial saves its partial result (SIGTERM
interrupts it), then the worker exits; orphaned workers would otherwise run
the queued trials, racing a resumed sweep, and then wait forever.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator
from typing import Any

THREAD_ENV = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "BLIS_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
    "NUMEXPR_NUM_THREADS",
)
"""Environment variables that size numerical libraries' thread pools; workers set them to 1."""


class _WorkerState:
    """This worker process's stop event and whether a trial is running (one per process)."""

    stop: Any = None
    busy = threading.Event()
    interrupted = False


ORPHAN_SAVE_S = 30.0
"""How long an orphaned worker lets its running trial save its partial result."""


def init_worker(stop: Any = None, parent_pid: int | None = None) -> None:
    """Pin the worker to one thread, keep its C-level stdout off the terminal, watch
    ``stop`` (a ``multiprocessing.Event``) to interrupt a running trial, and die with
    the process ``parent_pid`` (the sweep)."""
    if parent_pid is not None:
        _die_with_parent(parent_pid)
    for k in THREAD_ENV:
        os.environ[k] = "1"
    # pybullet prints its build time on stdout from C; keep the parent's progress bar clean
    with contextlib.suppress(OSError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 1)
        os.close(devnull)
    import logging

    logging.getLogger("platforms.pybullet_sim").setLevel(logging.ERROR)
    import cv2

    cv2.setNumThreads(1)
    signal.signal(signal.SIGINT, _on_sigint)
    if stop is not None:
        _WorkerState.stop = stop
        threading.Thread(target=_watch, args=(stop,), daemon=True).start()


def _die_with_parent(parent_pid: int) -> None:
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            import ctypes

            pr_set_pdeathsig = 1
            ctypes.CDLL(None, use_errno=True).prctl(pr_set_pdeathsig, int(signal.SIGTERM), 0, 0, 0)
    if os.getppid() != parent_pid:  # it died before the line above
        os._exit(1)
    threading.Thread(target=_watch_parent, args=(parent_pid,), daemon=True).start()


def _watch_parent(parent_pid: int) -> None:
    while os.getppid() == parent_pid:
        time.sleep(0.5)
    if _WorkerState.busy.is_set() and not _WorkerState.interrupted:
        os.kill(os.getpid(), signal.SIGTERM)  # where no prctl sent it: the trial saves
    deadline = time.monotonic() + ORPHAN_SAVE_S
    while _WorkerState.busy.is_set() and time.monotonic() < deadline:
        time.sleep(0.1)
    os._exit(1)


def _on_sigint(signum: int, frame: object) -> None:
    # interrupt a running trial once; later signals must not cut its saving short
    if _WorkerState.busy.is_set() and not _WorkerState.interrupted:
        _WorkerState.interrupted = True
        raise KeyboardInterrupt


def _watch(stop: Any) -> None:
    stop.wait()
    if _WorkerState.busy.is_set():
        os.kill(os.getpid(), signal.SIGINT)


def stopping() -> bool:
    """Whether the sweep that started this worker is stopping (False outside local workers)."""
    return _WorkerState.stop is not None and _WorkerState.stop.is_set()


@contextlib.contextmanager
def running_trial() -> Iterator[None]:
    """Mark a trial as running in this worker; refuse to start one once stopping."""
    if stopping():
        raise KeyboardInterrupt
    _WorkerState.busy.set()
    try:
        yield
    finally:
        _WorkerState.busy.clear()
