"""The emulator's servers: one TCP port per robot (the SRV-1 protocol), the overhead camera over
HTTP, and :class:`Emulator`, which serves them from one :class:`EmulatedArena`.

See :mod:`platforms.srv1.emulator` for the protocol, the faults and the timing.
"""

from __future__ import annotations

import contextlib
import http.server
import logging
import math
import os
import socket
import struct
import threading
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

from platforms.srv1.client import FRAME_RESOLUTIONS, RESOLUTION_COMMANDS
from platforms.srv1.emulator.config import EmulatorConfig, FaultSpec
from platforms.srv1.emulator.world import EmulatedArena, sim_calibration_path
from platforms.srv1.platform import smallest_tag_side_px
from platforms.srv1.tracker import MIN_DECIMATED_TAG_PX, save_homography
from visionmap.geometry import ARENA_CORNER_RADIUS_M, ARENA_WIDTH_M, PUCK_HEIGHT_M

log = logging.getLogger(__name__)

VERSION_LINE = b"##Version - SRV-1 Blackfin w/picoC 0.91 (cachecons emulator)\r\n"
_RESOLUTION_CHARS = {size: c for c, size in FRAME_RESOLUTIONS.items()}
_COMMAND_SIZES = {c: size for size, c in RESOLUTION_COMMANDS.items()}


def _listen(bind: Any, host: str, port: int) -> Any:
    """``bind()``, with an address in use (or any other refusal) said as ``host:port``."""
    try:
        return bind()
    except OSError as e:
        raise OSError(e.errno, e.strerror or str(e), f"{host}:{port}") from None


class _RobotServer:
    """One emulated robot's TCP port: the protocol, and its faults."""

    def __init__(self, emulator: Emulator, index: int, port: int) -> None:
        self.emulator = emulator
        self.index = index
        self.sock = _listen(
            lambda: socket.create_server((emulator.cfg.host, port)), emulator.cfg.host, port
        )
        self.port = self.sock.getsockname()[1]
        self.resolution = (320, 240)
        self.requests = 0
        self.last_drive: tuple[int, int, int] | None = None
        """The last ``M`` received: left, right, duration units."""
        self.faults = [f for f in emulator.cfg.faults if f.robot == index]
        self.thread = threading.Thread(
            target=self._accept, name=f"srv1-emulator robot {index}", daemon=True
        )
        self._conns: list[socket.socket] = []
        self._serving: list[threading.Thread] = []

    def _accept(self) -> None:
        self.sock.settimeout(0.1)
        while not self.emulator.stopping.is_set():
            try:
                conn, _ = self.sock.accept()
            except TimeoutError:
                continue
            except OSError:
                break
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self._conns.append(conn)
            serving = threading.Thread(target=self._serve, args=(conn,), daemon=True)
            self._serving.append(serving)
            serving.start()

    def close(self) -> None:
        """Close the port and its connections, and wait for their threads to end, so that
        none is still inside pybullet when the world closes (that aborted the process)."""
        self.sock.close()
        for c in self._conns:
            with contextlib.suppress(OSError):
                c.shutdown(socket.SHUT_RDWR)
            c.close()
        for serving in self._serving:
            serving.join(10.0)

    def _read(self, conn: socket.socket, n: int) -> bytes | None:
        out = b""
        while len(out) < n:
            if self.emulator.stopping.is_set():
                return None
            try:
                chunk = conn.recv(n - len(out))
            except TimeoutError:
                continue
            except OSError:
                return None
            if not chunk:
                return None
            out += chunk
        return out

    def _serve(self, conn: socket.socket) -> None:
        conn.settimeout(0.1)
        with conn:
            while True:
                cmd = self._read(conn, 1)
                if cmd is None:
                    return
                payload = b""
                if cmd == b"M":
                    more = self._read(conn, 3)
                    if more is None:
                        return
                    payload = more
                request = self.requests
                self.requests += 1
                active = {f.kind: f for f in self.faults if f.active(request)}
                if "silent" in active:
                    log.debug("robot %d: request %d %r: silent (fault)", self.index, request, cmd)
                    continue
                if "slow" in active:
                    time.sleep(active["slow"].delay_s)
                try:
                    reply = self._reply(cmd, payload, active)
                    if reply:
                        conn.sendall(reply)
                except OSError:
                    return

    def _reply(self, cmd: bytes, payload: bytes, active: dict[str, FaultSpec]) -> bytes:
        emu = self.emulator
        if cmd == b"V":
            return VERSION_LINE
        if cmd in _COMMAND_SIZES:
            self.resolution = _COMMAND_SIZES[cmd]
            return b"#" + cmd
        if cmd == b"I":
            image = emu.arena.robot_image(self.index, self.resolution)
            _, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, emu.cfg.jpeg_quality])
            jpeg = buf.tobytes()
            if "truncated" in active:
                jpeg = jpeg[: len(jpeg) // 2]
            head = b"##IMX" if "wrong_header" in active else b"##IMJ"
            return head + _RESOLUTION_CHARS[self.resolution] + struct.pack("<I", len(jpeg)) + jpeg
        if cmd == b"M":
            left, right, units = struct.unpack("<bbB", payload)
            self.last_drive = (left, right, units)
            left, right = max(-100, min(100, left)), max(-100, min(100, right))
            emu.arena.drive(self.index, left, right, units * 0.01)
            if emu.cfg.reply == "after_run":
                time.sleep(units * 0.01)
            return b"#M"
        log.debug("robot %d: unknown command %r ignored", self.index, cmd)
        return b""


class _OverheadHandler(http.server.BaseHTTPRequestHandler):
    server: _OverheadServer

    def do_GET(self) -> None:
        if self.path.split("?")[0] not in ("/", "/frame.jpg"):
            self.send_error(404, "the overhead camera serves /frame.jpg")
            return
        emu = self.server.emulator
        image = emu.arena.overhead_image()
        _, buf = cv2.imencode(
            ".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, emu.cfg.overhead.jpeg_quality]
        )
        data = buf.tobytes()
        self.send_response(200)
        self.send_header("Content-Type", "image/jpeg")
        self.send_header("Content-Length", str(len(data)))
        self.send_header("Cache-Control", "no-store")
        self.end_headers()
        self.wfile.write(data)

    def log_message(self, format: str, *args: Any) -> None:
        log.debug("overhead: " + format, *args)


class _OverheadServer(http.server.ThreadingHTTPServer):
    daemon_threads = True

    def __init__(self, emulator: Emulator, port: int) -> None:
        self.emulator = emulator
        _listen(
            lambda: super(_OverheadServer, self).__init__(
                (emulator.cfg.host, port), _OverheadHandler
            ),
            emulator.cfg.host,
            port,
        )


class Emulator:
    """The emulated robots and overhead camera; a context manager (``start`` on enter).

    Parameters
    ----------
    cfg : EmulatorConfig
        Ports 0 get free ports (see :attr:`ports`, :attr:`overhead_url`).
    """

    def __init__(self, cfg: EmulatorConfig) -> None:
        self.cfg = cfg
        self.stopping = threading.Event()
        self.arena = EmulatedArena(cfg)
        self.robots: list[_RobotServer] = []
        self._http: _OverheadServer | None = None
        self._http_thread: threading.Thread | None = None
        try:
            self.robots = [_RobotServer(self, i, port) for i, (port, _) in enumerate(cfg.robots)]
            self._http = _OverheadServer(self, cfg.overhead.port)
        except BaseException:
            self.stop()
            raise
        self._started = False

    @property
    def ports(self) -> list[int]:
        return [r.port for r in self.robots]

    @property
    def overhead_url(self) -> str:
        assert self._http is not None
        return f"http://{self.cfg.host}:{self._http.server_address[1]}/frame.jpg"

    def start(self) -> Emulator:
        if not self._started:
            self._started = True
            for r in self.robots:
                r.thread.start()
            assert self._http is not None
            self._http_thread = threading.Thread(
                target=self._http.serve_forever,
                kwargs={"poll_interval": 0.05},
                name="srv1-emulator overhead",
                daemon=True,
            )
            self._http_thread.start()
            log.info(
                "srv1 emulator: %d robots on %s ports %s; overhead camera %s",
                len(self.robots),
                self.cfg.host,
                ", ".join(map(str, self.ports)),
                self.overhead_url,
            )
        return self

    def stop(self) -> None:
        """Stop serving and close the world (safe to call twice)."""
        if self.stopping.is_set():
            return
        self.stopping.set()
        self.cut_overhead()
        self.cut_robots()
        self.arena.close()

    def cut_overhead(self) -> None:
        """Stop serving the overhead camera, as a pulled cable would (safe to call twice)."""
        if self._http is not None:
            if self._http_thread is not None:
                self._http.shutdown()
            self._http.server_close()
            self._http = None

    def cut_robots(self) -> None:
        """Stop serving every robot and close their connections, as robots switched off."""
        for r in self.robots:
            r.close()
            if r.thread.is_alive():
                r.thread.join(1.0)

    def __enter__(self) -> Emulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def homographies(self) -> tuple[np.ndarray, np.ndarray]:
        """The overhead camera's exact image-to-arena homographies: tag plane, puck tops."""
        cam = self.arena.camera
        return cam.image_to_plane(self.cfg.overhead.tag_height_m), cam.image_to_plane(PUCK_HEIGHT_M)

    def tag_side_px(self) -> float:
        """The side, in overhead pixels, of a tag where the tags look smallest in the arena."""
        return smallest_tag_side_px(
            self.homographies()[0],
            self.cfg.overhead.tag_size_m,
            half_width_m=ARENA_WIDTH_M * self.cfg.arena_scale / 2,
            corner_radius_m=ARENA_CORNER_RADIUS_M * self.cfg.arena_scale,
        )

    def quad_decimate(self) -> float:
        """The tracker's ``quad_decimate`` for this overhead camera: 2 (the default, faster)
        where every tag is big enough for it, else 1 (a bigger arena in the same image, as
        more robots need, makes the tags smaller: at 2 some would not be found)."""
        return 2.0 if self.tag_side_px() >= 2.0 * MIN_DECIMATED_TAG_PX else 1.0

    def platform_config(
        self,
        *,
        resolution: tuple[int, int] = (320, 240),
        relative_to: str | Path | None = None,
        **overrides: Any,
    ) -> dict[str, Any]:
        """The srv1 platform config (inline form) that drives this emulator.

        Homographies are inline matrices; the calibration path is absolute, or
        relative to the folder ``relative_to``; ``overrides`` replace top-level
        settings (``timeout_s``, ``retry``, ...)."""
        tags_h, pucks_h = self.homographies()
        cal = sim_calibration_path(resolution)
        cal_text = os.path.relpath(cal, relative_to) if relative_to is not None else str(cal)
        d = self.cfg.drive
        cfg: dict[str, Any] = {
            "format": "cachecons-srv1/1",
            "resolution": list(resolution),
            "timeout_s": 1.0,
            "retry": {"first_s": 0.5, "longest_s": 5.0},
            "robots": [
                {
                    "id": i,
                    "host": self.cfg.host,
                    "port": port,
                    "tag": tag,
                    "calibration": cal_text,
                    "palette": "sim",
                    "tag_offset_m": list(self.cfg.tag_offset_m),
                }
                for i, (port, (_, tag)) in enumerate(zip(self.ports, self.cfg.robots, strict=True))
            ],
            "overhead": {
                "source": self.overhead_url,
                "timeout_s": 2.0,
                "tags": {
                    "homography": tags_h.tolist(),
                    "hold_s": 1.0,
                    "size_m": self.cfg.overhead.tag_size_m,
                    "quad_decimate": self.quad_decimate(),
                },
                "pucks": {"homography": pucks_h.tolist(), "palette": "sim"},
            },
            "drive": {
                "run_s": d.run_s,
                "speed_at_100_m_s": d.speed_at_100_m_s,
                "track_m": d.track_m,
                "wait_for_run": False,
            },
        }
        cfg.update(overrides)
        return cfg

    def write_platform_config(self, path: str | Path) -> Path:
        """Write :meth:`platform_config` as YAML, with the homographies in files beside it."""
        out = Path(path)
        cfg = self.platform_config(relative_to=out.resolve().parent)
        tags_h, pucks_h = self.homographies()
        stem = out.stem
        save_homography(
            out.with_name(f"{stem}_tags_homography.yaml"),
            tags_h,
            plane_z_m=self.cfg.overhead.tag_height_m,
            note="srv1 emulator: its overhead camera's tag plane",
        )
        save_homography(
            out.with_name(f"{stem}_pucks_homography.yaml"),
            pucks_h,
            plane_z_m=PUCK_HEIGHT_M,
            note="srv1 emulator: its overhead camera's puck-top plane",
        )
        cfg["overhead"]["tags"]["homography"] = f"{stem}_tags_homography.yaml"
        cfg["overhead"]["pucks"]["homography"] = f"{stem}_pucks_homography.yaml"
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(
            "# srv1 platform config for the emulator"
            " (cachecons srv1-emulator --write-platform-config)\n"
            + yaml.safe_dump(cfg, sort_keys=False, default_flow_style=None)
        )
        return out


def run_emulator(
    cfg: EmulatorConfig, *, for_s: float | None = None, write_platform_config: str | None = None
) -> int:
    """Serve until interrupted (or for ``for_s`` s); write the platform config first if asked."""
    with Emulator(cfg) as emu:
        if write_platform_config:
            path = emu.write_platform_config(write_platform_config)
            print(f"platform config: {path}")
        print(
            f"srv1 emulator: {len(emu.robots)} robots on {cfg.host} ports "
            f"{', '.join(map(str, emu.ports))}; overhead camera {emu.overhead_url}",
            flush=True,
        )
        deadline = math.inf if for_s is None else time.monotonic() + for_s
        try:
            while time.monotonic() < deadline:
                time.sleep(min(0.2, max(0.0, deadline - time.monotonic())))
        except KeyboardInterrupt:
            print("srv1 emulator: stopped")
    return 0


__all__ = ["VERSION_LINE", "Emulator", "run_emulator"]
