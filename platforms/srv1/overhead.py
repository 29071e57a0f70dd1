"""Sources of overhead images: a capture device, a URL, or a folder of images.

:func:`open_source` picks one from the config's ``overhead.source``:

* an int: an OpenCV capture device (``cv2.VideoCapture(index)``);
* an ``http://`` or ``https://`` URL: one image (JPEG or PNG) per request, as
  IP cameras' snapshot URLs and the emulator serve them;
* any other URL (``rtsp://``, ...): a stream opened by OpenCV;
* a folder: its ``.png``, ``.jpg`` and ``.jpeg`` files in name order, one per
  grab, the last one again once they run out (for replaying a recording).

Capture devices and streams are read by a thread of their own that keeps
only the latest frame, so that a grab never returns one from the camera's
queue of old frames.  Every failure raises :class:`OverheadError` (an
:class:`~platforms.srv1.client.SRV1Error`).
"""

from __future__ import annotations

import logging
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

import cv2
import numpy as np

from platforms.srv1.client import SRV1Error

log = logging.getLogger(__name__)

MAX_IMAGE_BYTES = 32 * 1024 * 1024
"""The largest image a URL may send."""
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")


class OverheadError(SRV1Error):
    """The overhead camera gave no usable image."""


class OverheadSource:
    """A source of overhead images."""

    name = "overhead camera"

    def grab(self) -> tuple[np.ndarray, float]:
        """``(image_bgr (H, W, 3) uint8, t_s)``: the latest image and when it was taken
        (``time.monotonic()``)."""
        raise NotImplementedError

    def close(self) -> None:
        """Release the source (safe to call twice)."""


def _decode(data: bytes, what: str) -> np.ndarray:
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if img is None:
        raise OverheadError(f"{what}: not a decodable image ({len(data)} bytes)")
    return img


class UrlSource(OverheadSource):
    """One image per HTTP(S) request."""

    def __init__(self, url: str, *, timeout_s: float) -> None:
        self.url = url
        self.name = url
        self.timeout_s = timeout_s

    def grab(self) -> tuple[np.ndarray, float]:
        t = time.monotonic()
        try:
            with urllib.request.urlopen(self.url, timeout=self.timeout_s) as resp:
                data = resp.read(MAX_IMAGE_BYTES + 1)
        except (urllib.error.URLError, OSError, ValueError) as e:
            raise OverheadError(f"{self.url}: {getattr(e, 'reason', e)}") from None
        if len(data) > MAX_IMAGE_BYTES:
            raise OverheadError(f"{self.url}: image larger than {MAX_IMAGE_BYTES} bytes")
        return _decode(data, self.url), t


class FolderSource(OverheadSource):
    """The images of a folder, in name order, one per grab (then the last one again)."""

    def __init__(self, folder: str | Path) -> None:
        self.folder = Path(folder)
        self.name = str(self.folder)
        self.files = sorted(p for p in self.folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not self.files:
            raise OverheadError(f"{self.folder}: no .png or .jpg images")
        self.index = 0

    def grab(self) -> tuple[np.ndarray, float]:
        t = time.monotonic()
        path = self.files[min(self.index, len(self.files) - 1)]
        if self.index == len(self.files):
            log.info("%s: no more images; repeating %s", self.folder, path.name)
        self.index = min(self.index + 1, len(self.files) + 1)
        try:
            data = path.read_bytes()
        except OSError as e:
            raise OverheadError(f"{path}: {e.strerror or e}") from None
        return _decode(data, str(path)), t


class CaptureSource(OverheadSource):
    """An OpenCV capture device or stream, read continuously by its own thread."""

    def __init__(self, source: int | str, *, timeout_s: float) -> None:
        self.source = source
        self.name = f"capture {source}"
        self.timeout_s = timeout_s
        self._cap = cv2.VideoCapture(source)
        if not self._cap.isOpened():
            self._cap.release()
            raise OverheadError(f"{self.name}: OpenCV cannot open it")
        self._latest: tuple[np.ndarray, float] | None = None
        self._new = threading.Condition()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._read, name=f"srv1 {self.name}", daemon=True)
        self._thread.start()

    def _read(self) -> None:
        while not self._stop.is_set():
            ok, frame = self._cap.read()
            t = time.monotonic()
            if not ok or frame is None:
                time.sleep(0.01)
                continue
            with self._new:
                self._latest = (frame, t)
                self._new.notify_all()

    def grab(self) -> tuple[np.ndarray, float]:
        deadline = time.monotonic() + self.timeout_s
        with self._new:
            since = self._latest[1] if self._latest is not None else -1.0
            # A frame taken after this call began, or the newest one if none comes in time.
            while self._latest is None or self._latest[1] <= since:
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                self._new.wait(left)
            if self._latest is None:
                raise OverheadError(f"{self.name}: no frame within {self.timeout_s:g} s")
            return self._latest

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(1.0)
        self._cap.release()


def open_source(source: int | str, *, timeout_s: float) -> OverheadSource:
    """The overhead source that ``source`` names; see the module docstring."""
    if isinstance(source, int):
        return CaptureSource(source, timeout_s=timeout_s)
    if source.startswith(("http://", "https://")):
        return UrlSource(source, timeout_s=timeout_s)
    if "://" in source:
        return CaptureSource(source, timeout_s=timeout_s)
    return FolderSource(source)


__all__ = [
    "CaptureSource",
    "FolderSource",
    "OverheadError",
    "OverheadSource",
    "UrlSource",
    "open_source",
]
