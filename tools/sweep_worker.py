"""The start of a local sweep worker process: light on purpose.

``ProcessPoolExecutor`` runs the initializer before it unpickles the first
task, and importing this module imports nothing numerical, so the thread
limits set here come before numpy, OpenCV and pybullet load in the worker.

It also makes a worker stop cleanly when the sweep is interrupted: Ctrl-C (or
the parent's stop event) interrupts the trial that is running, once, so that
it saves its partial result; an idle worker ignores it, and no new trial
starts once the stop event is set.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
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


def init_worker(stop: Any = None) -> None:
    """Pin the worker to one thread, keep its C-level stdout off the terminal, and watch
    ``stop`` (a ``multiprocessing.Event``) to interrupt a running trial."""
    for k in THREAD_ENV:
        os.environ[k] = "1"
    # pybullet prints its build time on stdout from C; keep the parent's progress bar clean
    with contextlib.suppress(OSError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 1)
        os.close(devnull)
    import logging

    logging.getLogger("platforms.pybullet_sim.physics").setLevel(logging.ERROR)
    import cv2

    cv2.setNumThreads(1)
    signal.signal(signal.SIGINT, _on_sigint)
    if stop is not None:
        _WorkerState.stop = stop
        threading.Thread(target=_watch, args=(stop,), daemon=True).start()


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
