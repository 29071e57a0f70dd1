"""Shared fixtures: paths to the project's data and to the real SRV-1 data beside it."""

from __future__ import annotations

import os

# One BLAS thread per process, set before numpy loads, as the sweep's workers
# do: the tests run many threads of their own (the srv1 platform's pool, the
# emulator's connections), and OpenBLAS's own thread pool on top of them
# aborted a clean-clone run inside a small matrix product.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from pathlib import Path  # noqa: E402

import pytest  # noqa: E402
from hypothesis import HealthCheck, settings  # noqa: E402

# CI hosts are shared and often loaded: generating examples slowly is no failure.
settings.register_profile("cachecons", suppress_health_check=[HealthCheck.too_slow])
settings.load_profile("cachecons")

REPO = Path(__file__).resolve().parents[1]
CALIB_DATA = REPO / "calib_data"
SRV1_DATA = Path(os.environ.get("CACHECONS_SRV1_DATA", REPO.parent / "shared" / "srv1_data"))
ROBOTS = (113, 114, 115)


@pytest.fixture(scope="session")
def srv1_data() -> Path:
    """The real SRV-1 camera data, read in place; tests that need it skip without it."""
    if not (SRV1_DATA / "robot113" / "phase1_320x240.csv").is_file():
        pytest.skip(
            f"real SRV-1 data not found at {SRV1_DATA} "
            "(put ../shared/srv1_data beside the repository or set CACHECONS_SRV1_DATA)"
        )
    return SRV1_DATA


@pytest.fixture(scope="session")
def synthetic_dir() -> Path:
    return CALIB_DATA / "synthetic"
