"""The SRV-1 client, byte by byte, against a scripted robot on a real loopback socket.

Each test gives the scripted robot what it must receive and what it answers,
connection by connection, and checks what the client returns or raises: the
good replies, and the malformed ones (wrong header, oversize length,
truncated JPEG, garbage, silence, a closed connection).
"""

from __future__ import annotations

import logging
import socket
import struct
import threading
import time

import cv2
import numpy as np
import pytest

from platforms.srv1 import (
    MAX_FRAME_BYTES,
    SRV1Client,
    SRV1ConnectionError,
    SRV1Error,
    SRV1ProtocolError,
    SRV1Timeout,
)

VERSION = b"##Version - SRV-1 Blackfin w/picoC 0.91 (c) 2009 Surveyor Corporation\r\n"


class ScriptedRobot:
    """A TCP server on loopback that plays one script per connection it accepts.

    A script is a list of steps: ``("expect", bytes)`` reads exactly those
    bytes (anything else is recorded as a mismatch), ``("send", bytes)``,
    ``("sleep", seconds)``, ``("close",)``, and ``("hold",)``, which keeps the
    connection open and silent until the client goes.  What each connection
    received is kept in ``received``.
    """

    def __init__(self, *scripts: list[tuple]) -> None:
        self.scripts = list(scripts)
        self.received: list[bytes] = []
        self.mismatches: list[str] = []
        self.connections = 0
        self.server = socket.create_server(("127.0.0.1", 0))
        self.port = self.server.getsockname()[1]
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self) -> None:
        self.server.settimeout(0.05)
        while not self._stop.is_set() and self.scripts:
            try:
                conn, _ = self.server.accept()
            except TimeoutError:
                continue
            self.connections += 1
            script = self.scripts.pop(0)
            got = bytearray()
            self.received.append(b"")
            with conn:
                for step in script:
                    if not self._play(conn, step, got):
                        break
                self.received[-1] = bytes(got)

    def _play(self, conn: socket.socket, step: tuple, got: bytearray) -> bool:
        kind = step[0]
        if kind == "expect":
            want = step[1]
            data = _read(conn, len(want), self._stop)
            got += data
            self.received[-1] = bytes(got)
            if data != want:
                self.mismatches.append(f"expected {want!r}, got {data!r}")
                return False
        elif kind == "send":
            conn.sendall(step[1])
        elif kind == "sleep":
            time.sleep(step[1])
        elif kind == "close":
            return False
        elif kind == "hold":
            got += _read(conn, 1 << 20, self._stop, until_closed=True)
        return True

    def close(self) -> None:
        self._stop.set()
        self.thread.join(2.0)
        self.server.close()


def _read(conn: socket.socket, n: int, stop: threading.Event, until_closed=False) -> bytes:
    out = bytearray()
    conn.settimeout(0.05)
    while len(out) < n and not stop.is_set():
        try:
            chunk = conn.recv(n - len(out))
        except TimeoutError:
            continue
        except OSError:
            break
        if not chunk:
            break
        out += chunk
        if not until_closed and len(out) >= n:
            break
    return bytes(out)


@pytest.fixture
def robot():
    made: list[ScriptedRobot] = []

    def make(*scripts):
        r = ScriptedRobot(*scripts)
        made.append(r)
        return r

    yield make
    for r in made:
        r.close()
        assert not r.mismatches, r.mismatches


def client(robot: ScriptedRobot, **kw) -> SRV1Client:
    kw = {"timeout_s": 0.3, "backoff_s": (0.0, 0.0), "drain_s": 0.0, **kw}
    return SRV1Client("127.0.0.1", robot.port, **kw)


def jpeg(width=320, height=240, seed=0) -> bytes:
    rng = np.random.default_rng(seed)
    img = rng.integers(0, 255, (height, width, 3), dtype=np.uint8)
    ok, buf = cv2.imencode(".jpg", img)
    assert ok
    return buf.tobytes()


def frame(data: bytes, res: bytes = b"5", size: int | None = None) -> bytes:
    return b"##IMJ" + res + struct.pack("<I", len(data) if size is None else size) + data


# ----------------------------------------------------------------------------- good replies


def test_version_resolution_frame_and_drive_bytes(robot):
    j = jpeg()
    r = robot(
        [
            ("expect", b"V"),
            ("send", VERSION),
            ("expect", b"b"),
            ("send", b"#b"),
            ("expect", b"I"),
            ("send", frame(j)),
            ("expect", b"M" + bytes([50, 256 - 30, 8])),
            ("send", b"#M"),
            ("expect", b"M\x00\x00\x00"),
            ("send", b"#M"),
        ]
    )
    with client(r) as c:
        assert c.version() == "Version - SRV-1 Blackfin w/picoC 0.91 (c) 2009 Surveyor Corporation"
        c.set_resolution(320, 240)
        got = c.grab_image()
        assert got.shape == (240, 320, 3) and got.dtype == np.uint8
        want = cv2.imdecode(np.frombuffer(j, np.uint8), cv2.IMREAD_COLOR)
        assert np.array_equal(got, want)
        c.drive(50, -30, 0.075)  # 7.5 units of 10 ms: 8 (rounded half to even)
        c.stop()
    assert r.connections == 1


def test_every_resolution_command(robot):
    sizes = {(160, 120): b"a", (320, 240): b"b", (640, 480): b"c", (1280, 1024): b"A"}
    script = []
    for c in sizes.values():
        script += [("expect", c), ("send", b"#" + c)]
    r = robot(script)
    with client(r) as c:
        for w, h in sizes:
            c.set_resolution(w, h)
            assert c.resolution == (w, h)
        with pytest.raises(ValueError, match=r"resolution must be one of 160x120"):
            c.set_resolution(80, 64)


def test_grab_jpeg_returns_the_bytes_checked(robot):
    j = jpeg(160, 120)
    r = robot([("expect", b"I"), ("send", frame(j, b"3"))])
    with client(r) as c:
        assert c.grab_jpeg() == j


def test_an_empty_frame_is_asked_for_again(robot):
    j = jpeg()
    r = robot(
        [
            ("expect", b"I"),
            ("send", frame(b"")),
            ("expect", b"I"),
            ("send", frame(j)),
        ]
    )
    with client(r) as c:
        assert c.grab_jpeg() == j


def test_a_camera_that_stays_busy_is_an_error(robot):
    r = robot([step for _ in range(3) for step in (("expect", b"I"), ("send", frame(b"")))])
    with client(r, busy_retries=2) as c, pytest.raises(SRV1Timeout, match=r"stayed busy"):
        c.grab_jpeg()


def test_the_reply_to_drive_may_come_after_the_run(robot):
    r = robot([("expect", b"M\x64\x64\x32"), ("sleep", 0.5), ("send", b"#M")])
    with client(r, timeout_s=0.2) as c:
        t = time.monotonic()
        c.drive(100, 100, 0.5)  # the reply after 0.5 s is within the run plus the timeout
        assert 0.45 < time.monotonic() - t < 0.7


def test_drive_never_waits_longer_than_the_run_plus_the_timeout(robot):
    r = robot([("expect", b"M\x00\x00\x0a"), ("hold",)])
    with client(r, timeout_s=0.2) as c:
        t = time.monotonic()
        with pytest.raises(SRV1Timeout):
            c.drive(0, 0, 0.1)
        assert 0.25 < time.monotonic() - t < 0.5


def test_speeds_are_clamped_and_logged(robot, caplog):
    r = robot([("expect", b"M" + struct.pack("<bbB", 100, -100, 7)), ("send", b"#M")])
    with client(r) as c, caplog.at_level(logging.WARNING, "platforms.srv1.client"):
        c.drive(140.2, -300, 0.07)
    assert "left speed 140.2 clamped to 100" in caplog.text
    assert "right speed -300 clamped to -100" in caplog.text


@pytest.mark.parametrize("duration", [-0.1, 2.6, 0.004, float("nan"), float("inf")])
def test_impossible_durations_are_refused_before_sending(duration):
    c = SRV1Client("127.0.0.1", 1)  # never connects: the check comes first
    with pytest.raises(ValueError, match=r"duration_s must be 0 .* or in \[0.01, 2.55\]"):
        c.drive(10, 10, duration)


@pytest.mark.parametrize("speed", [float("nan"), "fast", None, True])
def test_non_numeric_speeds_are_refused(speed):
    with pytest.raises(ValueError, match=r"left must be"):
        SRV1Client("127.0.0.1", 1).drive(speed, 0, 0.1)


def test_the_longest_run_is_255_units(robot):
    r = robot([("expect", b"M\x01\x01\xff"), ("send", b"#M")])
    with client(r) as c:
        c.drive(1, 1, 2.55)  # the reply at once: no waiting for the run


def test_a_banner_on_connecting_is_dropped(robot):
    r = robot([("send", VERSION), ("expect", b"V"), ("send", VERSION)])
    with client(r, drain_s=0.1) as c:
        assert c.version().startswith("Version - SRV-1")


# ----------------------------------------------------------------------------- malformed replies


@pytest.mark.parametrize(
    ("reply", "error", "message"),
    [
        (b"##IMX5" + struct.pack("<I", 10) + b"0123456789", SRV1ProtocolError, r"does not start"),
        (b"#IMJ5" + b"\x10\x00\x00\x00\x00", SRV1ProtocolError, r"does not start"),
        (b"##IMJ4" + struct.pack("<I", 10), SRV1ProtocolError, r"unknown resolution character"),
        (frame(b"", size=MAX_FRAME_BYTES + 1), SRV1ProtocolError, r"more than the 2097152"),
        (frame(b"", size=0xFFFFFFFF), SRV1ProtocolError, r"declares 4294967295 bytes"),
        (frame(jpeg()[:-200]), SRV1ProtocolError, r"not a whole JPEG"),
        (frame(b"\xff\xd8\xff" + bytes(300) + b"\xff\xd9"), SRV1ProtocolError, r"does not decode"),
        (frame(jpeg(160, 120)), SRV1ProtocolError, r"the JPEG is 160x120, the header says 320x240"),
        (frame(jpeg(160, 120), b"3"), SRV1ProtocolError, r"frame is 160x120, the resolution set"),
        (bytes(range(256)) * 4, SRV1ProtocolError, r"does not start with"),
        (frame(jpeg())[:500], SRV1Timeout, r"frame: got 490 of \d+ bytes"),
        (b"##IM", SRV1Timeout, r"frame header: got 4 of 10 bytes"),
        (b"", SRV1Timeout, r"frame header: got 0 of 10 bytes"),
    ],
    ids=[
        "wrong-header",
        "short-hash",
        "bad-resolution",
        "oversize",
        "huge",
        "truncated-jpeg",
        "garbage-jpeg",
        "wrong-size-jpeg",
        "wrong-resolution",
        "garbage",
        "truncated-frame",
        "truncated-header",
        "silence",
    ],
)
def test_malformed_frames_raise_and_drop_the_connection(robot, reply, error, message):
    j = jpeg()
    r = robot(
        [("expect", b"b"), ("send", b"#b"), ("expect", b"I"), ("send", reply), ("hold",)],
        # The next grab reconnects, sets the resolution again and gets a good frame.
        [("expect", b"b"), ("send", b"#b"), ("expect", b"I"), ("send", frame(j))],
    )
    with client(r, timeout_s=0.25) as c:
        c.set_resolution(320, 240)
        t = time.monotonic()
        with pytest.raises(error, match=message) as e:
            c.grab_image()
        assert isinstance(e.value, SRV1Error)
        assert time.monotonic() - t < 0.6  # never hangs
        assert not c.connected and c.failures == 1
        assert c.grab_jpeg() == j
        assert c.failures == 0
    assert r.connections == 2


def test_an_oversize_frame_is_not_read(robot):
    r = robot([("expect", b"I"), ("send", frame(b"", size=MAX_FRAME_BYTES + 1)), ("hold",)])
    with client(r) as c, pytest.raises(SRV1ProtocolError):
        c.grab_jpeg()


@pytest.mark.parametrize(
    ("reply", "error"),
    [
        (b"#X", SRV1ProtocolError),
        (b"#", SRV1Timeout),
        (b"", SRV1Timeout),
        (b"\xff\x00", SRV1ProtocolError),
    ],
)
def test_bad_replies_to_commands(robot, reply, error):
    r = robot([("expect", b"a"), ("send", reply), ("hold",)])
    with client(r, timeout_s=0.2) as c, pytest.raises(error):
        c.set_resolution(160, 120)
    assert c.resolution is None  # not set, so not set again on reconnecting


@pytest.mark.parametrize(
    "reply",
    [b"garbage\r\n", b"##Version \x01\x02\r\n", b"##Version" + b"x" * 400, b"##Vers"],
    ids=["not-version", "binary", "endless", "cut"],
)
def test_bad_version_lines(robot, reply):
    r = robot([("expect", b"V"), ("send", reply), ("hold",)])
    with client(r, timeout_s=0.2) as c, pytest.raises(SRV1Error):
        c.version()


def test_a_closed_connection_mid_frame(robot):
    r = robot([("expect", b"I"), ("send", frame(jpeg())[:300]), ("close",)])
    with client(r) as c, pytest.raises(SRV1ConnectionError, match=r"closed the connection after"):
        c.grab_jpeg()


# ----------------------------------------------------------------------------- connections


def test_nobody_listening_is_a_connection_error():
    s = socket.create_server(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    c = SRV1Client("127.0.0.1", port, timeout_s=0.2, backoff_s=(0.3, 1.0))
    with pytest.raises(SRV1ConnectionError, match=r"cannot connect"):
        c.version()
    # Within the back-off the client does not even try.
    t = time.monotonic()
    with pytest.raises(SRV1ConnectionError, match=r"not reconnecting for another 0\.\d+ s"):
        c.version()
    assert time.monotonic() - t < 0.05
    time.sleep(0.32)
    with pytest.raises(SRV1ConnectionError, match=r"cannot connect"):
        c.version()
    # The delay doubles with each failure in a row.
    with pytest.raises(SRV1ConnectionError, match=r"another 0\.[56]\d* s \(after 2 failures"):
        c.version()


def test_a_connect_that_hangs_times_out():
    # A listening socket with a full backlog never completes new handshakes.
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen(0)
    port = s.getsockname()[1]
    fillers = []
    try:
        for _ in range(8):
            f = socket.socket()
            f.setblocking(False)
            f.connect_ex(("127.0.0.1", port))
            fillers.append(f)
        c = SRV1Client("127.0.0.1", port, timeout_s=0.2)
        t = time.monotonic()
        with pytest.raises(SRV1Error):
            c.version()
        assert time.monotonic() - t < 0.6
    finally:
        for f in fillers:
            f.close()
        s.close()


def test_close_is_safe_twice_and_refuses_later_commands(robot):
    r = robot([("expect", b"V"), ("send", VERSION)])
    c = client(r)
    c.version()
    c.close()
    c.close()
    with pytest.raises(SRV1ConnectionError, match=r"closed"):
        c.version()


def test_close_from_another_thread_wakes_a_waiting_reader(robot):
    r = robot([("expect", b"I"), ("hold",)])
    c = client(r, timeout_s=5.0)
    errors = []

    def grab():
        try:
            c.grab_jpeg()
        except SRV1Error as e:
            errors.append(e)

    t = threading.Thread(target=grab)
    t.start()
    time.sleep(0.1)
    t0 = time.monotonic()
    c.close()
    t.join(2.0)
    assert not t.is_alive() and time.monotonic() - t0 < 1.0
    assert isinstance(errors[0], SRV1ConnectionError)


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        ({"host": ""}, r"host must be"),
        ({"port": 0}, r"port must be in 1..65535"),
        ({"timeout_s": 0}, r"timeout_s must be a number > 0"),
        ({"max_frame_bytes": MAX_FRAME_BYTES + 1}, r"max_frame_bytes must be in"),
        ({"backoff_s": (2.0, 1.0)}, r"backoff_s must be"),
        ({"busy_retries": -1}, r"busy_retries must be"),
    ],
)
def test_bad_client_arguments(kw, message):
    with pytest.raises(ValueError, match=message):
        SRV1Client(**{"host": "127.0.0.1", **kw})
