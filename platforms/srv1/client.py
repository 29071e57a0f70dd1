"""A client for the Surveyor SRV-1 Blackfin firmware protocol, over TCP.

The firmware listens on TCP port 10001.  Every command is an ASCII letter,
some followed by raw bytes; the client speaks four of them:

``V``
    Version.  The reply is one line, ``##Version - SRV-1 Blackfin ...`` and
    CR LF.
``a``, ``b``, ``c``, ``A``
    Set the capture resolution to 160x120, 320x240, 640x480 or 1280x1024.
    The reply is ``#`` and the letter.
``I``
    Grab a frame.  The reply is a 10-byte header, ``##IMJ``, a resolution
    character (``1`` 80x64, ``3`` 160x120, ``5`` 320x240, ``7`` 640x480,
    ``9`` 1280x1024) and the JPEG's size as 4 bytes little-endian, then the
    JPEG itself.
``M`` and 3 raw bytes
    Drive: the left and the right speed, each a signed int8 in -100..100,
    then the duration as a uint8 in 10 ms units (0: until the next ``M``).
    The reply is ``#M``, at once or after the run, depending on the firmware.

Nothing from the network is trusted.  Every read has a deadline, a frame may
declare at most :data:`MAX_FRAME_BYTES`, its header must be ``##IMJ`` with a
known resolution (the one last set, once one is set), the JPEG must start
and end with its markers and decode to an image of that resolution.  Any
failure closes the connection, so that a late or partial reply can never be
read as the answer to the next command, and raises a subclass of
:class:`SRV1Error`.  The next command reconnects, but not before a back-off
delay that doubles with each failure in a row (from ``backoff_s[0]`` to
``backoff_s[1]``) and resets after a success; the resolution last set is set
again on every new connection.

A frame header that declares 0 bytes is taken as the firmware's empty reply
while the camera is busy: the client asks again, up to ``busy_retries``
times.  Silence is a timeout.
"""

from __future__ import annotations

import contextlib
import logging
import math
import socket
import struct
import threading
import time
from types import TracebackType

import cv2
import numpy as np

log = logging.getLogger(__name__)

DEFAULT_PORT = 10001
MAX_FRAME_BYTES = 2 * 1024 * 1024
"""The largest JPEG a frame header may declare (2 MiB); larger ones are refused unread."""
FRAME_HEADER = b"##IMJ"
FRAME_HEADER_BYTES = 10
"""``##IMJ``, the resolution character and the 4-byte size."""
FRAME_RESOLUTIONS: dict[bytes, tuple[int, int]] = {
    b"1": (80, 64),
    b"3": (160, 120),
    b"5": (320, 240),
    b"7": (640, 480),
    b"9": (1280, 1024),
}
"""Frame header resolution characters and their ``(width, height)``."""
RESOLUTION_COMMANDS: dict[tuple[int, int], bytes] = {
    (160, 120): b"a",
    (320, 240): b"b",
    (640, 480): b"c",
    (1280, 1024): b"A",
}
"""The command that sets each capture resolution."""
MAX_SPEED = 100
"""Wheel speeds are clamped to -100..100."""
DURATION_UNIT_S = 0.01
MAX_DURATION_S = 2.55
"""The longest timed run (255 units of 10 ms); longer ones are refused."""
MAX_VERSION_BYTES = 256


class SRV1Error(Exception):
    """A protocol or network failure talking to an SRV-1 (timeouts included)."""


class SRV1Timeout(SRV1Error):
    """The robot did not answer (connect or reply) in time."""


class SRV1ConnectionError(SRV1Error):
    """No connection: refused, reset, closed by the robot, or a reconnect not yet due."""


class SRV1ProtocolError(SRV1Error):
    """The robot answered with bytes that do not follow the protocol."""


class SRV1Client:
    """One SRV-1 robot over TCP; see the module docstring for the protocol.

    Parameters
    ----------
    host : str
    port : int
    timeout_s : float
        Deadline of every reply, seconds (a drive's reply may also take the run's
        duration).  Also the connect timeout unless ``connect_timeout_s`` is given.
    connect_timeout_s : float, optional
    max_frame_bytes : int
        The largest JPEG a frame may declare.
    backoff_s : (float, float)
        First and longest delay before reconnecting after a failure.
    busy_retries : int
        How many times an empty frame (camera busy) is asked for again.
    drain_s : float
        After connecting, bytes that arrive within this time (a power-up
        banner) are read and dropped.

    The client is safe to share between threads (one command at a time).
    Connecting is lazy: the first command connects.
    """

    def __init__(
        self,
        host: str,
        port: int = DEFAULT_PORT,
        timeout_s: float = 1.0,
        *,
        connect_timeout_s: float | None = None,
        max_frame_bytes: int = MAX_FRAME_BYTES,
        backoff_s: tuple[float, float] = (0.5, 10.0),
        busy_retries: int = 3,
        drain_s: float = 0.02,
    ) -> None:
        if not (isinstance(host, str) and host):
            raise ValueError(f"host must be a non-empty string, got {host!r}")
        if isinstance(port, bool) or not isinstance(port, int) or not 0 < port < 65536:
            raise ValueError(f"port must be in 1..65535, got {port!r}")
        _check_positive("timeout_s", timeout_s)
        if connect_timeout_s is not None:
            _check_positive("connect_timeout_s", connect_timeout_s)
        if isinstance(max_frame_bytes, bool) or not isinstance(max_frame_bytes, int):
            raise ValueError(f"max_frame_bytes must be an int, got {max_frame_bytes!r}")
        if not 0 < max_frame_bytes <= MAX_FRAME_BYTES:
            raise ValueError(
                f"max_frame_bytes must be in 1..{MAX_FRAME_BYTES}, got {max_frame_bytes}"
            )
        lo, hi = backoff_s
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo <= hi):
            raise ValueError(
                f"backoff_s must be (first, longest) with 0 <= first <= longest, got {backoff_s!r}"
            )
        if isinstance(busy_retries, bool) or not isinstance(busy_retries, int) or busy_retries < 0:
            raise ValueError(f"busy_retries must be an int >= 0, got {busy_retries!r}")
        if not (math.isfinite(drain_s) and drain_s >= 0):
            raise ValueError(f"drain_s must be >= 0, got {drain_s!r}")
        self.host = host
        self.port = port
        self.timeout_s = float(timeout_s)
        self.connect_timeout_s = float(connect_timeout_s or timeout_s)
        self.max_frame_bytes = max_frame_bytes
        self.backoff_s = (float(lo), float(hi))
        self.busy_retries = busy_retries
        self.drain_s = float(drain_s)
        self.resolution: tuple[int, int] | None = None
        """The capture resolution last set (set again on every new connection)."""
        self.failures = 0
        """Failures in a row (0 after a success)."""
        self._sock: socket.socket | None = None
        self._lock = threading.RLock()
        self._retry_at = 0.0
        self._closed = False

    @property
    def name(self) -> str:
        return f"SRV-1 {self.host}:{self.port}"

    @property
    def connected(self) -> bool:
        return self._sock is not None

    # ------------------------------------------------------------------ commands
    def version(self) -> str:
        """The firmware's version line, without ``##`` and the line end."""
        with self._lock:
            line = self._run(self._version)
        return line

    def set_resolution(self, width: int, height: int) -> None:
        """Set the capture resolution: 160x120, 320x240, 640x480 or 1280x1024."""
        size = (width, height)
        if size not in RESOLUTION_COMMANDS:
            known = ", ".join(f"{w}x{h}" for w, h in RESOLUTION_COMMANDS)
            raise ValueError(f"resolution must be one of {known}, got {width}x{height}")
        with self._lock:
            self._run(lambda: self._set_resolution(size))
            self.resolution = size

    def grab_jpeg(self) -> bytes:
        """Grab a frame: the JPEG bytes, checked (markers, size, and that it decodes)."""
        with self._lock:
            return self._run(lambda: self._grab(decode=True))[0]

    def grab_image(self) -> np.ndarray:
        """Grab a frame: the decoded ``(H, W, 3) uint8`` BGR image."""
        with self._lock:
            image = self._run(lambda: self._grab(decode=True))[1]
        assert image is not None
        return image

    def drive(self, left: float, right: float, duration_s: float) -> None:
        """Drive the tracks at ``left`` and ``right`` (-100..100) for ``duration_s``.

        Speeds outside -100..100 are clamped, with a warning in the log, and
        rounded to whole numbers.  ``duration_s`` is 0 for "until the next
        drive" or in [0.01, 2.55] seconds (10 ms units; longer runs are
        refused with ``ValueError``, since the firmware cannot time them).
        The reply is awaited for the run plus ``timeout_s``.
        """
        lv = self._speed("left", left)
        rv = self._speed("right", right)
        units = _duration_units(duration_s)
        payload = b"M" + struct.pack("<bbB", lv, rv, units)
        with self._lock:
            self._run(lambda: self._command(payload, b"#M", extra_s=units * DURATION_UNIT_S))

    def stop(self) -> None:
        """Stop both tracks (``M`` with zero speeds), reconnecting at once if needed."""
        with self._lock:
            self._retry_at = 0.0
            self.drive(0, 0, 0)

    def close(self) -> None:
        """Close the connection.  Safe to call twice, and from another thread."""
        self._closed = True
        sock = self._sock
        if sock is not None:
            with contextlib.suppress(OSError):
                sock.shutdown(socket.SHUT_RDWR)  # wakes a reader in another thread
        with self._lock:
            self._drop()

    def __enter__(self) -> SRV1Client:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    # ------------------------------------------------------------------ internals
    def _speed(self, side: str, value: float) -> int:
        if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
            raise ValueError(f"{side} must be a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise ValueError(f"{side} must be finite, got {value!r}")
        if abs(value) > MAX_SPEED:
            clamped = max(-MAX_SPEED, min(MAX_SPEED, value))
            log.warning("%s: %s speed %g clamped to %d", self.name, side, value, clamped)
            value = clamped
        return round(value)

    def _run(self, op):
        """Run ``op`` on a connection; on any failure drop it, count it, and raise."""
        if self._closed:
            raise SRV1ConnectionError(f"{self.name}: the client is closed")
        wait = self._retry_at - time.monotonic()
        if self._sock is None and wait > 0:  # not a new failure: the back-off stays
            raise SRV1ConnectionError(
                f"{self.name}: not reconnecting for another {wait:.2f} s "
                f"(after {self.failures} failure{'s' if self.failures != 1 else ''} in a row)"
            )
        try:
            self._ensure_connected()
            out = op()
        except SRV1Error as e:
            self._failed(e)
            raise
        except OSError as e:  # anything the socket raised that we did not name
            err = SRV1ConnectionError(f"{self.name}: {e.strerror or e}")
            self._failed(err)
            raise err from None
        self.failures = 0
        return out

    def _failed(self, e: SRV1Error) -> None:
        self._drop()
        lo, hi = self.backoff_s
        delay = min(hi, lo * 2.0**self.failures)
        self.failures += 1
        self._retry_at = time.monotonic() + delay
        log.debug("%s: %s (reconnect in %.2f s at the earliest)", self.name, e, delay)

    def _drop(self) -> None:
        sock, self._sock = self._sock, None
        if sock is not None:
            with contextlib.suppress(OSError):
                sock.close()

    def _ensure_connected(self) -> None:
        if self._sock is not None:
            return
        try:
            sock = socket.create_connection((self.host, self.port), timeout=self.connect_timeout_s)
        except TimeoutError:
            raise SRV1Timeout(
                f"{self.name}: no connection within {self.connect_timeout_s:g} s"
            ) from None
        except OSError as e:
            raise SRV1ConnectionError(f"{self.name}: cannot connect ({e.strerror or e})") from None
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._sock = sock
        if self.drain_s > 0:
            self._drain(self.drain_s)
        if self.resolution is not None:
            self._set_resolution(self.resolution)
        log.debug("%s: connected", self.name)

    def _drain(self, wait_s: float) -> None:
        """Read and drop what arrives within ``wait_s`` (a banner), at most 64 KiB."""
        assert self._sock is not None
        deadline = time.monotonic() + wait_s
        dropped = 0
        while dropped < 65536:
            left = deadline - time.monotonic()
            if left <= 0:
                break
            self._sock.settimeout(left)
            try:
                chunk = self._sock.recv(4096)
            except TimeoutError:
                break
            if not chunk:
                raise SRV1ConnectionError(
                    f"{self.name}: closed by the robot right after connecting"
                )
            dropped += len(chunk)
        if dropped:
            log.debug("%s: dropped %d bytes sent on connecting", self.name, dropped)

    def _send(self, payload: bytes) -> None:
        assert self._sock is not None
        self._sock.settimeout(self.timeout_s)
        try:
            self._sock.sendall(payload)
        except TimeoutError:
            raise SRV1Timeout(f"{self.name}: could not send within {self.timeout_s:g} s") from None

    def _recv_exact(self, n: int, deadline: float, what: str) -> bytes:
        """Exactly ``n`` bytes before ``deadline`` (monotonic seconds)."""
        assert self._sock is not None
        out = bytearray(n)
        view = memoryview(out)
        got = 0
        while got < n:
            left = deadline - time.monotonic()
            if left <= 0:
                raise SRV1Timeout(f"{self.name}: {what}: got {got} of {n} bytes in time")
            self._sock.settimeout(left)
            try:
                k = self._sock.recv_into(view[got:], n - got)
            except TimeoutError:
                raise SRV1Timeout(f"{self.name}: {what}: got {got} of {n} bytes in time") from None
            if k == 0:
                raise SRV1ConnectionError(
                    f"{self.name}: {what}: the robot closed the connection after {got} of {n} bytes"
                )
            got += k
        return bytes(out)

    def _command(self, payload: bytes, expect: bytes, *, extra_s: float = 0.0) -> None:
        self._send(payload)
        deadline = time.monotonic() + extra_s + self.timeout_s
        reply = self._recv_exact(len(expect), deadline, f"reply to {payload[:1]!r}")
        if reply != expect:
            raise SRV1ProtocolError(
                f"{self.name}: reply to {payload[:1]!r} was {reply!r}, expected {expect!r}"
            )

    def _set_resolution(self, size: tuple[int, int]) -> None:
        c = RESOLUTION_COMMANDS[size]
        self._command(c, b"#" + c)

    def _version(self) -> str:
        assert self._sock is not None
        self._send(b"V")
        deadline = time.monotonic() + self.timeout_s
        line = bytearray()
        while not line.endswith(b"\n"):
            if len(line) >= MAX_VERSION_BYTES:
                raise SRV1ProtocolError(
                    f"{self.name}: version line longer than {MAX_VERSION_BYTES} bytes"
                )
            line += self._recv_exact(1, deadline, "version line")
        text = bytes(line).rstrip(b"\r\n")
        if not text.startswith(b"##Version") or not all(32 <= b < 127 for b in text):
            raise SRV1ProtocolError(f"{self.name}: not a version line: {bytes(line[:60])!r}")
        return text[2:].decode("ascii")

    def _grab(self, *, decode: bool) -> tuple[bytes, np.ndarray | None]:
        for attempt in range(self.busy_retries + 1):
            self._send(b"I")
            deadline = time.monotonic() + self.timeout_s
            header = self._recv_exact(FRAME_HEADER_BYTES, deadline, "frame header")
            if header[:5] != FRAME_HEADER:
                raise SRV1ProtocolError(
                    f"{self.name}: frame header {header!r} does not start with {FRAME_HEADER!r}"
                )
            size = FRAME_RESOLUTIONS.get(header[5:6])
            if size is None:
                raise SRV1ProtocolError(
                    f"{self.name}: unknown resolution character {header[5:6]!r} in the frame header"
                )
            if self.resolution is not None and size != self.resolution:
                raise SRV1ProtocolError(
                    f"{self.name}: frame is {size[0]}x{size[1]}, the resolution set is "
                    f"{self.resolution[0]}x{self.resolution[1]}"
                )
            (n,) = struct.unpack("<I", header[6:10])
            if n > self.max_frame_bytes:
                raise SRV1ProtocolError(
                    f"{self.name}: frame declares {n} bytes, "
                    f"more than the {self.max_frame_bytes} allowed"
                )
            if n == 0:
                log.debug("%s: empty frame (camera busy), attempt %d", self.name, attempt + 1)
                continue
            jpeg = self._recv_exact(n, deadline, "frame")
            return jpeg, (decode_jpeg(jpeg, size, name=self.name) if decode else None)
        raise SRV1Timeout(
            f"{self.name}: the camera stayed busy (empty frames) for {self.busy_retries + 1} grabs"
        )


def decode_jpeg(jpeg: bytes, size: tuple[int, int], *, name: str = "frame") -> np.ndarray:
    """Decode a JPEG that must be a ``size`` (width, height) colour image.

    Raises :class:`SRV1ProtocolError` for missing start or end markers, data
    that does not decode, or another size."""
    if not (jpeg[:3] == b"\xff\xd8\xff" and jpeg.rstrip(b"\x00")[-2:] == b"\xff\xd9"):
        raise SRV1ProtocolError(f"{name}: not a whole JPEG (start or end marker missing)")
    image = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
    if image is None:
        raise SRV1ProtocolError(f"{name}: the JPEG does not decode")
    w, h = size
    if image.shape != (h, w, 3):
        raise SRV1ProtocolError(
            f"{name}: the JPEG is {image.shape[1]}x{image.shape[0]}, the header says {w}x{h}"
        )
    return image


def _check_positive(name: str, value: object) -> None:
    if (
        isinstance(value, bool)
        or not isinstance(value, int | float)
        or not (math.isfinite(value) and value > 0)
    ):
        raise ValueError(f"{name} must be a number > 0, got {value!r}")


def _duration_units(duration_s: float) -> int:
    """A run's duration in the firmware's 10 ms units (0: until the next drive)."""
    if isinstance(duration_s, bool) or not isinstance(duration_s, int | float):
        raise ValueError(f"duration_s must be a number, got {duration_s!r}")
    if duration_s == 0:
        return 0
    units = round(duration_s / DURATION_UNIT_S) if math.isfinite(duration_s) else -1
    if not 1 <= units <= 255:
        raise ValueError(
            f"duration_s must be 0 (until the next drive) or in [0.01, {MAX_DURATION_S}] s, "
            f"got {duration_s!r}"
        )
    return units


__all__ = [
    "DEFAULT_PORT",
    "MAX_FRAME_BYTES",
    "SRV1Client",
    "SRV1ConnectionError",
    "SRV1Error",
    "SRV1ProtocolError",
    "SRV1Timeout",
    "decode_jpeg",
]
