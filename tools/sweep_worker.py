"""The start of a local sweep worker process: light on purpose.

``ProcessPoolExecutor`` runs the initializer before it unpickles the first
task, and importing this module imports nothing numerical, so the thread
limits set here come before numpy, OpenCV and pybullet load in the worker.
"""

from __future__ import annotations

import contextlib
import os

THREAD_ENV = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "BLIS_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
    "NUMEXPR_NUM_THREADS",
)
"""Environment variables that size numerical libraries' thread pools; workers set them to 1."""


def init_worker() -> None:
    """Pin the worker to one thread and keep its C-level stdout off the terminal."""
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
