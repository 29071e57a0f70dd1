"""What every part of the calibration shares: its input error, its limits, the
image size check, and atomic file writes."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

import numpy as np

from visionmap.errors import InputError

METHODS = ("model", "griddata")
MIN_POINTS = 6
FORMAT_VERSION = 1
DEFAULT_MAX_RANGE_M = 1.0
"""How far the ``model`` calibration sees by default, metres from the robot origin."""


class CalibrationInputError(InputError):
    """Bad calibration input; the message names the file and the line or field."""


MAX_IMAGE_SIDE_PX = 16384
"""The largest image width or height a calibration accepts."""
MAX_IMAGE_PIXELS = 4096 * 4096
"""The most pixels a calibration accepts: its tables take about 100 bytes a pixel
while they are built, 1.7 GB at this size."""
MAX_POINTS = 10_000
"""The most clicked points a file may hold (a calibration grid has a few dozen)."""
MAX_GROUND_M = 1000.0
"""Ground points further than this from the robot (in x or y) are an error."""
MAX_PIXEL_PX = 1e6
"""Pixel coordinates beyond this (in u or v) are an error, even without an image size."""


def check_image_size(image_size: tuple[int, int], *, name: str = "image_size") -> tuple[int, int]:
    """``(width, height)`` as ints if it is a size a calibration accepts.

    Raises
    ------
    ValueError
        Naming ``name``, for anything but two positive integers, or a size beyond
        ``MAX_IMAGE_SIDE_PX`` a side or ``MAX_IMAGE_PIXELS`` in all (refused before
        any table is allocated).
    """
    return _check_image_size(image_size, name=name)


def _check_image_size(image_size: tuple[int, int], *, name: str = "image_size") -> tuple[int, int]:
    try:
        ok = len(image_size) == 2 and all(
            isinstance(s, int | np.integer) and not isinstance(s, bool) for s in image_size
        )
        w, h = (int(image_size[0]), int(image_size[1])) if ok else (0, 0)
    except TypeError:
        ok, w, h = False, 0, 0
    if not (ok and w > 0 and h > 0):
        raise ValueError(f"{name} must be (width, height) with both > 0, got {image_size!r}")
    if max(w, h) > MAX_IMAGE_SIDE_PX or w * h > MAX_IMAGE_PIXELS:
        raise ValueError(
            f"{name} {w}x{h} is too large: at most {MAX_IMAGE_SIDE_PX} px a side and "
            f"{MAX_IMAGE_PIXELS / 1e6:.1f} megapixels"
        )
    return w, h


def parse_image_size(text: str) -> tuple[int, int]:
    """Parse ``"160x120"`` into ``(160, 120)``.

    Raises
    ------
    ValueError
        For text that is not ``WIDTHxHEIGHT`` with positive integers, or a size
        beyond ``MAX_IMAGE_SIDE_PX`` a side or ``MAX_IMAGE_PIXELS`` in all.

    Examples
    --------
    >>> parse_image_size("320X240")
    (320, 240)
    """
    parts = text.strip().lower().split("x")
    if len(parts) != 2 or not all(p.strip().isdigit() for p in parts):
        raise ValueError(f"image size must look like WIDTHxHEIGHT, e.g. 160x120, got {text!r}")
    return _check_image_size((int(parts[0]), int(parts[1])), name="image size")


def _atomic_write(path: Path, write: Callable[[BinaryIO], object]) -> None:
    """Write a file through a temporary beside it, renamed into place when complete.

    On any failure (a full disk, a directory in the way, Ctrl-C) the temporary is
    removed and ``path`` is left as it was.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as fh:
            write(fh)
        tmp.replace(path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _atomic_write_text(path: Path, text: str) -> None:
    _atomic_write(path, lambda fh: fh.write(text.encode()))


def write_file_atomic(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary renamed into place; on failure the
    temporary is removed and ``path`` is left as it was."""
    _atomic_write(Path(path), lambda fh: fh.write(data))
