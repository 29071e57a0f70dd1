"""Images and gripper masks read for a calibration, with their sizes checked."""

from __future__ import annotations

import io
import struct
import warnings
from pathlib import Path

import numpy as np

from visionmap.calibration.common import (
    MAX_IMAGE_PIXELS,
    MAX_IMAGE_SIDE_PX,
    CalibrationInputError,
    _check_image_size,
)


def _header_size(data: bytes) -> tuple[int, int] | None:
    """``(width, height)`` from an image file's header, read by Pillow without decoding
    the pixels; None for a file Pillow does not recognise."""
    from PIL import Image, UnidentifiedImageError

    with warnings.catch_warnings():
        # Pillow warns beyond about 90 megapixels, far above MAX_IMAGE_PIXELS, which
        # read_image applies itself, with the size in its message.
        warnings.simplefilter("ignore", Image.DecompressionBombWarning)
        try:
            with Image.open(io.BytesIO(data)) as im:
                return im.size
        except Image.DecompressionBombError:
            return _header_size_unchecked(data)
        except (UnidentifiedImageError, OSError, SyntaxError, ValueError, struct.error):
            return None


def _header_size_unchecked(data: bytes) -> tuple[int, int] | None:
    """The size in the header of a file beyond Pillow's decompression-bomb limit.

    ``Image.open`` refuses such a file without saying its size; the format's own
    plugin, which ``Image.open`` calls first, reads the header without that check.
    """
    from PIL import Image

    Image.init()
    for fmt in Image.ID:
        factory, accept = Image.OPEN[fmt]
        ok = accept is None or accept(data[:16])
        if not ok or isinstance(ok, str):
            continue
        try:
            with factory(io.BytesIO(data)) as im:
                return im.size
        except (SyntaxError, IndexError, TypeError, ValueError, OSError, struct.error):
            continue
    return None


def read_image(
    path: str | Path,
    *,
    image_size: tuple[int, int] | None = None,
    what: str = "image",
    unchanged: bool = False,
) -> np.ndarray:
    """Read an image file (PNG, JPEG or another format OpenCV reads).

    A missing, truncated, undecodable or wrongly sized file is an error naming
    the file; a file whose header (read by Pillow) gives the wrong size, or a size
    beyond ``MAX_IMAGE_SIDE_PX`` or ``MAX_IMAGE_PIXELS``, is refused before it is
    decoded.

    Parameters
    ----------
    path : str or Path
    image_size : (int, int), optional
        The size the image must have.
    what : str
        What the image is, for messages ("image", "mask").
    unchanged : bool
        Keep the file's channels and depth (``cv2.IMREAD_UNCHANGED``); otherwise
        the image is read as 8-bit BGR.

    Returns
    -------
    (H, W, 3) uint8 BGR, or the file's own layout with ``unchanged``

    Raises
    ------
    CalibrationInputError
    """
    import cv2

    p = Path(path)
    if image_size is not None:
        image_size = _check_image_size(image_size)
    if not p.is_file():
        raise CalibrationInputError(
            f"{p}: cannot read the {what}: " + ("is a directory" if p.is_dir() else "no such file")
        )
    data = p.read_bytes()
    truncated = (data[:8] == b"\x89PNG\r\n\x1a\n" and b"IEND" not in data[8:]) or (
        data[:2] == b"\xff\xd8" and data.rfind(b"\xff\xd9") < 2
    )
    if truncated:
        raise CalibrationInputError(f"{p}: cannot read the {what}: the file is truncated")
    head = _header_size(data)
    if head is not None:
        if image_size is not None and head != image_size:
            raise CalibrationInputError(
                f"{p}: {what} is {head[0]}x{head[1]}, but the image size is "
                f"{image_size[0]}x{image_size[1]}"
            )
        if max(head) > MAX_IMAGE_SIDE_PX or head[0] * head[1] > MAX_IMAGE_PIXELS:
            raise CalibrationInputError(
                f"{p}: {what} is {head[0]}x{head[1]}: too large (at most "
                f"{MAX_IMAGE_SIDE_PX} px a side and {MAX_IMAGE_PIXELS / 1e6:.1f} megapixels)"
            )
    img = cv2.imdecode(
        np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED if unchanged else cv2.IMREAD_COLOR
    )
    if img is None or img.size == 0:
        raise CalibrationInputError(
            f"{p}: cannot read the {what} (truncated, or not an image OpenCV can decode)"
        )
    if image_size is not None and img.shape[:2] != (image_size[1], image_size[0]):
        raise CalibrationInputError(
            f"{p}: {what} is {img.shape[1]}x{img.shape[0]}, but the image size is "
            f"{image_size[0]}x{image_size[1]}"
        )
    return img


def load_mask(path: str | Path, *, image_size: tuple[int, int]) -> np.ndarray:
    """Read a gripper mask image: a pixel is in the mask where it is non-zero.

    For colour images the blue channel decides, as in the original toolchain.

    Returns
    -------
    (H, W) bool

    Raises
    ------
    CalibrationInputError
        If the file cannot be read as an image or its size differs from ``image_size``.
    """
    img = read_image(path, image_size=image_size, what="mask", unchanged=True)
    chan = img if img.ndim == 2 else img[..., 0]
    return np.asarray(chan > 0)
