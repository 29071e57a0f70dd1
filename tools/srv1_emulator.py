"""``cachecons srv1-emulator``: emulated SRV-1 robots and an overhead camera, on loopback.

It serves N emulated robots, each on a TCP port of its own, speaking the
SRV-1 Blackfin protocol as :mod:`platforms.srv1.client` does (``V``,
``a``/``b``/``c``/``A``, ``I``, ``M``), and an overhead camera over HTTP
(``GET /frame.jpg``: one JPEG per request).  Behind them is one pybullet
world (:class:`~platforms.pybullet_sim.physics.PhysicsWorld`), built from the
emulator's config as a simulated trial builds it:

* a frame grab renders the robot's fisheye view with the simulator's
  rendered camera at the resolution last set (160x120 and 320x240, each
  with a simulator calibration in ``calib_data/sim``; other sizes render
  too), JPEG-encoded;
* ``M`` gives the robot its track speeds for the run's duration, through the
  emulated robot's drive (:class:`~platforms.srv1.drive.DriveMapping`, the
  config's ``drive``);
* the overhead camera is an ideal pinhole camera above the arena
  (:class:`~platforms.srv1.tracker.PinholeCamera`, tilted as the config
  says) that sees the floor, the walls, the pucks in their colours and each
  robot's blue top with its tag36h11 tag, each at its own height, with the
  parallax that gives.  :meth:`Emulator.homographies` gives its exact
  image-to-arena homographies of the tags' plane and the pucks' top plane.

Time advances per command, not with the clock: the world stands still until
something looks at it (a robot's frame grab or the overhead camera); then it
first runs every robot's pending run together, in control steps of the
simulator (0.214 s), each robot driven at its run's speeds scaled by the part
of each control step its run covers (a 75 ms run is a third of a control
step at its speed).  A run replaces the one still pending for that robot;
an indefinite run (duration 0) lasts for every advance until replaced.  The
same commands therefore give the same images whatever the timing, which
makes the emulator deterministic (the platform conformance check runs on
it).  With ``reply: after_run`` the ``#M`` reply comes after the run's
duration of wall time, as on firmware that answers at the end of the run.

Faults are injected by config, per robot, counting that robot's requests
(every command is one): ``silent`` reads and never answers, ``slow`` answers
``delay_s`` late, ``truncated`` sends frames whose JPEG is cut short, and
``wrong_header`` frames whose header is not ``##IMJ``; each from request
``after`` on, for ``count`` requests (all, if not given).

The config (YAML, ``format: cachecons-srv1-emulator/1``)::

    seed: 0
    arena: {scale: 1.0}
    pucks: {count: 40, colours: 2}
    robots: [{port: 10101, tag: 0}, {port: 10102, tag: 1}]
    host: 127.0.0.1
    reply: at_once                    # or after_run
    drive: {speed_at_100_m_s: 0.201, track_m: 0.10}
    tag_offset_m: [-0.05, 0.0]        # the tag's centre in the robot frame
    overhead: {port: 10100, image_size: [1024, 1024], height_m: 2.4, tilt_deg: 4.0,
               tag_size_m: 0.08, tag_height_m: 0.10}
    faults: [{robot: 1, kind: silent, after: 40, count: 20}]

``cachecons srv1-emulator CONFIG --write-platform-config OUT.yaml`` writes the
srv1 platform config that drives it (the robots' ports and tags, the overhead
URL, the homographies beside it, and the tag tracker's ``quad_decimate``: 1
where the tags are too small in the overhead image for the default 2).
"""

from __future__ import annotations

import argparse
import contextlib
import http.server
import logging
import math
import os
import socket
import struct
import threading
import time
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

from platforms.srv1.client import FRAME_RESOLUTIONS, RESOLUTION_COMMANDS
from platforms.srv1.drive import DriveMapping, command_for_velocities
from platforms.srv1.platform import smallest_tag_side_px
from platforms.srv1.tracker import MIN_DECIMATED_TAG_PX, PinholeCamera, save_homography
from visionmap.geometry import (
    ARENA_CORNER_RADIUS_M,
    ARENA_WIDTH_M,
    PUCK_DOT_RADIUS_M,
    PUCK_HEIGHT_M,
    PUCK_RADIUS_M,
)
from visionmap.suggest import did_you_mean

log = logging.getLogger(__name__)

FORMAT = "cachecons-srv1-emulator/1"
VERSION_LINE = b"##Version - SRV-1 Blackfin w/picoC 0.91 (cachecons emulator)\r\n"
FAULT_KINDS = ("silent", "slow", "truncated", "wrong_header")
REPLIES = ("at_once", "after_run")
_RESOLUTION_CHARS = {size: c for c, size in FRAME_RESOLUTIONS.items()}
_COMMAND_SIZES = {c: size for size, c in RESOLUTION_COMMANDS.items()}


# --------------------------------------------------------------------------- config


@dataclass(frozen=True)
class FaultSpec:
    """A fault injected into one robot's replies; see the module docstring."""

    robot: int
    kind: str
    after: int = 0
    count: int | None = None
    delay_s: float = 0.5

    def active(self, request: int) -> bool:
        """Whether this fault hits the robot's request number ``request`` (from 0)."""
        return request >= self.after and (self.count is None or request < self.after + self.count)


@dataclass(frozen=True)
class OverheadSpec:
    """The emulated overhead camera: where it is and what it sees."""

    port: int = 0
    image_size: tuple[int, int] = (1024, 1024)
    height_m: float = 2.4
    position_xy_m: tuple[float, float] = (0.0, 0.0)
    tilt_deg: float = 4.0
    yaw_deg: float = 0.0
    margin_m: float = 0.1
    tag_size_m: float = 0.08
    tag_height_m: float = 0.10
    jpeg_quality: int = 90


@dataclass(frozen=True)
class EmulatorConfig:
    """The whole emulator; see the module docstring for the YAML."""

    robots: tuple[tuple[int, int], ...]  # (port, tag) per robot
    seed: int = 0
    arena_scale: float = 1.0
    n_pucks: int = 40
    n_colours: int = 2
    host: str = "127.0.0.1"
    reply: str = "at_once"
    drive: DriveMapping = field(default_factory=DriveMapping)
    tag_offset_m: tuple[float, float] = (-0.05, 0.0)
    jpeg_quality: int = 85
    overhead: OverheadSpec = field(default_factory=OverheadSpec)
    faults: tuple[FaultSpec, ...] = ()


def _check_keys(where: str, d: Any, allowed: tuple[str, ...]) -> Mapping[str, Any]:
    if not isinstance(d, Mapping):
        raise ValueError(f"{where or 'the config'}: must be a mapping, got {d!r}")
    for k in d:
        if k not in allowed:
            path = f"{where}.{k}" if where else str(k)
            raise ValueError(
                f"{path}: unknown setting{did_you_mean(str(k), allowed)} "
                f"(allowed: {', '.join(allowed)})"
            )
    return d


def _num(where: str, v: Any, lo: float = 0.0, hi: float = math.inf) -> float:
    if (
        isinstance(v, bool)
        or not isinstance(v, int | float)
        or not (math.isfinite(v) and lo <= v <= hi)
    ):
        raise ValueError(f"{where}: must be a number in [{lo:g}, {hi:g}], got {v!r}")
    return float(v)


def _int(where: str, v: Any, lo: int = 0, hi: int = 2**31) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise ValueError(f"{where}: must be an integer in {lo}..{hi}, got {v!r}")
    return v


def _pair(where: str, v: Any) -> tuple[float, float]:
    if not (isinstance(v, list | tuple) and len(v) == 2):
        raise ValueError(f"{where}: must be a pair of numbers, got {v!r}")
    return _num(where, v[0], -math.inf), _num(where, v[1], -math.inf)


def emulator_config_from_dict(d: Any) -> EmulatorConfig:
    """Check plain data (the YAML) into an :class:`EmulatorConfig`; ``ValueError`` names the key."""
    top = _check_keys(
        "",
        d,
        (
            "format",
            "description",
            "seed",
            "arena",
            "pucks",
            "robots",
            "host",
            "reply",
            "drive",
            "tag_offset_m",
            "jpeg_quality",
            "overhead",
            "faults",
        ),
    )
    if top.get("format", FORMAT) != FORMAT:
        raise ValueError(f"format: must be {FORMAT!r}, got {top.get('format')!r}")
    robots_raw = top.get("robots")
    if not (isinstance(robots_raw, list) and robots_raw):
        raise ValueError(f"robots: must be a non-empty list, got {robots_raw!r}")
    robots = []
    for i, r in enumerate(robots_raw):
        r = _check_keys(f"robots[{i}]", r, ("port", "tag"))
        robots.append(
            (
                _int(f"robots[{i}].port", r.get("port", 0), 0, 65535),
                _int(f"robots[{i}].tag", r.get("tag", i), 0, 586),
            )
        )
    tags = [t for _, t in robots]
    if len(set(tags)) != len(tags):
        raise ValueError(f"robots: every robot needs its own tag, got {tags}")
    arena = _check_keys("arena", top.get("arena", {}), ("scale",))
    pucks = _check_keys("pucks", top.get("pucks", {}), ("count", "colours"))
    reply = top.get("reply", "at_once")
    if reply not in REPLIES:
        raise ValueError(
            f"reply: must be one of {', '.join(REPLIES)}, got {reply!r}"
            f"{did_you_mean(str(reply), REPLIES)}"
        )
    drive_raw = _check_keys("drive", top.get("drive", {}), tuple(DriveMapping.__dataclass_fields__))
    try:
        drive = DriveMapping(**{k: _num(f"drive.{k}", v) for k, v in drive_raw.items()})
    except ValueError as e:
        raise ValueError(f"drive.{e}") from None
    ov_raw = _check_keys(
        "overhead", top.get("overhead", {}), tuple(OverheadSpec.__dataclass_fields__)
    )
    o = OverheadSpec()
    size = ov_raw.get("image_size", list(o.image_size))
    if not (isinstance(size, list | tuple) and len(size) == 2):
        raise ValueError(f"overhead.image_size: must be [width, height], got {size!r}")
    overhead = OverheadSpec(
        port=_int("overhead.port", ov_raw.get("port", o.port), 0, 65535),
        image_size=(
            _int("overhead.image_size", size[0], 64, 8192),
            _int("overhead.image_size", size[1], 64, 8192),
        ),
        height_m=_num("overhead.height_m", ov_raw.get("height_m", o.height_m), 0.5, 20.0),
        position_xy_m=_pair("overhead.position_xy_m", ov_raw.get("position_xy_m", o.position_xy_m)),
        tilt_deg=_num("overhead.tilt_deg", ov_raw.get("tilt_deg", o.tilt_deg), -45.0, 45.0),
        yaw_deg=_num("overhead.yaw_deg", ov_raw.get("yaw_deg", o.yaw_deg), -360.0, 360.0),
        margin_m=_num("overhead.margin_m", ov_raw.get("margin_m", o.margin_m), 0.0, 5.0),
        tag_size_m=_num("overhead.tag_size_m", ov_raw.get("tag_size_m", o.tag_size_m), 0.01, 0.114),
        tag_height_m=_num(
            "overhead.tag_height_m", ov_raw.get("tag_height_m", o.tag_height_m), 0.0, 0.4
        ),
        jpeg_quality=_int(
            "overhead.jpeg_quality", ov_raw.get("jpeg_quality", o.jpeg_quality), 10, 100
        ),
    )
    faults = []
    for i, f in enumerate(top.get("faults") or []):
        f = _check_keys(f"faults[{i}]", f, ("robot", "kind", "after", "count", "delay_s"))
        kind = f.get("kind")
        if kind not in FAULT_KINDS:
            raise ValueError(
                f"faults[{i}].kind: must be one of {', '.join(FAULT_KINDS)}, got {kind!r}"
                f"{did_you_mean(str(kind), FAULT_KINDS)}"
            )
        count = f.get("count")
        faults.append(
            FaultSpec(
                robot=_int(f"faults[{i}].robot", f.get("robot"), 0, len(robots) - 1),
                kind=kind,
                after=_int(f"faults[{i}].after", f.get("after", 0)),
                count=None if count is None else _int(f"faults[{i}].count", count, 1),
                delay_s=_num(f"faults[{i}].delay_s", f.get("delay_s", 0.5), 0.0, 60.0),
            )
        )
    return EmulatorConfig(
        robots=tuple(robots),
        seed=_int("seed", top.get("seed", 0)),
        arena_scale=_num("arena.scale", arena.get("scale", 1.0), 0.1, 16.0),
        n_pucks=_int("pucks.count", pucks.get("count", 40), 0, 5000),
        n_colours=_int("pucks.colours", pucks.get("colours", 2), 1, 8),
        host=str(top.get("host", "127.0.0.1")),
        reply=reply,
        drive=drive,
        tag_offset_m=_pair("tag_offset_m", top.get("tag_offset_m", [-0.05, 0.0])),
        jpeg_quality=_int("jpeg_quality", top.get("jpeg_quality", 85), 10, 100),
        overhead=overhead,
        faults=tuple(faults),
    )


def load_emulator_config(path: str | Path) -> EmulatorConfig:
    """Read an emulator config YAML; errors name the file and the key."""
    p = Path(path)
    try:
        data = yaml.safe_load(p.read_text())
    except FileNotFoundError:
        raise ValueError(f"{p}: no such file") from None
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as e:
        raise ValueError(f"{p}: cannot be read as YAML ({e})") from None
    try:
        return emulator_config_from_dict(data)
    except ValueError as e:
        raise ValueError(f"{p}: {e}") from None


# --------------------------------------------------------------------------- calibrations


def sim_calibration_path(size: tuple[int, int]) -> Path:
    """The stored simulator calibration for ``size`` (``calib_data/sim``)."""
    import calib_data

    return Path(calib_data.__file__).parent / "sim" / f"calibration_{size[0]}x{size[1]}.npz"


def make_sim_calibration(size: tuple[int, int], *, face_px: int = 256) -> Any:
    """The simulated camera's calibration at ``size``, from its known model.

    The clicks are what a perfect clicker would click on the paper's 4x7
    grid: the pucks' disc centres (1 cm up) projected through
    ``SIM_CAMERA.scaled(size)`` (``visionmap.synthetic.grid_clicks``),
    paired with their floor positions, as the simulator's 160x120
    calibration pairs them (``cachecons sim-calibrate``).  The gripper masks
    come from the renderer's segmentation, as there: the robot's own pixels
    grown by ``size[0] / 160`` pixels, and the pixels that see a puck in the
    pocket.  ``calib_data/sim/calibration_320x240.npz`` was made by
    ``make_sim_calibration((320, 240)).save(...)``.
    """
    from platforms.pybullet_sim.cameras import RenderedCamera
    from platforms.pybullet_sim.physics import PhysicsWorld
    from platforms.pybullet_sim.robot import GRIPPER_CENTRE_XY_M
    from platforms.pybullet_sim.sim import SIM_CAMERA
    from visionmap import calibration as C
    from visionmap import synthetic as S

    cam = SIM_CAMERA.scaled(size)
    uv, xy = S.grid_clicks(cam, plane_z_m=PUCK_HEIGHT_M, quantize=False, robot_points=False)
    grow = max(1, round(size[0] / 160))
    with PhysicsWorld(n_robots=1, n_pucks=1, n_colours=1, seed=0) as world:
        world.set_robot_poses(np.array([[0.0, 0.0, 0.0]]))
        world.set_puck_positions_m(np.array([[-0.6, 0.6]]), indices=[0])
        world.sync_visuals()
        rc = RenderedCamera(world.client_id, cam, face_px=face_px, floor_only=False)
        seg = rc.segmentation((0.0, 0.0, 0.0))
        ids = world.body_ids()
        body = np.isin(seg, [ids.robots[0], *ids.robot_parts[0]])
        k = np.ones((2 * grow + 1, 2 * grow + 1), np.uint8)
        body = cv2.dilate(body.astype(np.uint8), k) > 0
        hole = np.zeros_like(body)
        for dx in (0.0, -0.004, 0.004):
            for dy in (-0.004, 0.0, 0.004):
                world.set_puck_positions_m(
                    np.array([[GRIPPER_CENTRE_XY_M[0] + dx, dy]]), indices=[0]
                )
                world.sync_visuals([0])
                s = rc.segmentation((0.0, 0.0, 0.0))
                hole |= (s == ids.pucks[0]) | (s == ids.dots[0])
        hole &= ~body
    return C.fit(
        uv,
        xy,
        size,
        "model",
        gripper_body=body,
        gripper_hole=hole,
        max_range_m=C.DEFAULT_MAX_RANGE_M,
        source=f"tools.srv1_emulator.make_sim_calibration({size}): the SIM_CAMERA model",
    )


# --------------------------------------------------------------------------- the overhead view


def _marker(tag_id: int, cell_px: int = 8) -> np.ndarray:
    """A tag36h11 tag with a white border of one cell, (10 cells)^2 uint8."""
    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
    m = cv2.aruco.generateImageMarker(d, tag_id, 8 * cell_px)
    return cv2.copyMakeBorder(m, cell_px, cell_px, cell_px, cell_px, cv2.BORDER_CONSTANT, value=255)


class OverheadRenderer:
    """Draws what the emulated overhead camera sees; see the module docstring.

    Everything is drawn into a raster of the floor, each thing at its height
    moved to where the camera's ray through it meets the floor (a scaling
    about the point below the camera), in order of height; one perspective
    warp of the raster makes the image.  That is exact for a pinhole camera
    and flat things at known heights.
    """

    WALL_BGR = (20, 20, 20)
    FLOOR_BGR = (235, 235, 235)
    ROBOT_BGR = (200, 60, 20)

    def __init__(
        self,
        camera: PinholeCamera,
        *,
        half_width_m: float,
        corner_radius_m: float,
        tags: list[int],
        colours_bgr: list[tuple[int, int, int]],
        tag_size_m: float,
        tag_height_m: float,
        tag_offset_m: tuple[float, float],
        extent_m: float,
    ) -> None:
        from platforms.pybullet_sim.arena import Arena
        from platforms.pybullet_sim.robot import ROBOT_HULL_XY_M, ROBOT_SHOULDERS_XY_M

        self.camera = camera
        self.tags = [_marker(t) for t in tags]
        self.colours_bgr = colours_bgr
        self.tag_size_m = tag_size_m
        self.tag_height_m = tag_height_m
        self.tag_offset_m = tag_offset_m
        self.outline = [np.array(ROBOT_HULL_XY_M), *(np.array(s) for s in ROBOT_SHOULDERS_XY_M)]
        cz = camera.position_m[2]
        self.raster_m = max(0.0008, 0.7 * cz / camera.f_px)
        self.extent_m = extent_m  # the raster covers |x|, |y| <= extent_m
        n = math.ceil(2 * self.extent_m / self.raster_m)
        s, e = self.raster_m, self.extent_m
        self.to_raster = np.array([[1 / s, 0, e / s - 0.5], [0, -1 / s, e / s - 0.5], [0, 0, 1.0]])
        self.warp = camera.plane_to_image(0.0) @ np.linalg.inv(self.to_raster)
        c = (np.arange(n) + 0.5) * s - e
        xx, yy = np.meshgrid(c, -c)
        arena = Arena(half_width_m, corner_radius_m)
        outside = arena.outside(np.c_[xx.ravel(), yy.ravel()]).reshape(n, n)
        self.background = np.empty((n, n, 3), np.uint8)
        self.background[:] = self.FLOOR_BGR
        self.background[outside] = self.WALL_BGR

    def _shadow(self, xy: np.ndarray, height_m: float) -> tuple[np.ndarray, float]:
        """Where the camera's rays through points at ``height_m`` meet the floor, and the scale."""
        cx, cy, cz = self.camera.position_m
        k = cz / (cz - height_m)
        return np.array([cx, cy]) + (np.asarray(xy, float) - (cx, cy)) * k, k

    def _px(self, xy: np.ndarray) -> np.ndarray:
        q = np.c_[np.asarray(xy, float).reshape(-1, 2), np.ones(len(np.atleast_2d(xy)))]
        return (q @ self.to_raster.T)[:, :2]

    def render(
        self, puck_xy: np.ndarray, puck_colour: np.ndarray, robot_poses: np.ndarray
    ) -> np.ndarray:
        """The overhead image ``(H, W, 3) uint8`` BGR of this state (arena frame)."""
        img = self.background.copy()
        shift = 4
        f = float(1 << shift)
        if len(puck_xy):
            centres, k = self._shadow(puck_xy, PUCK_HEIGHT_M)
            px = self._px(centres)
            for (u, v), col in zip(px.tolist(), np.asarray(puck_colour).tolist(), strict=True):
                centre = (round(u * f), round(v * f))
                for radius, bgr in (
                    (PUCK_RADIUS_M, (255, 255, 255)),
                    (PUCK_DOT_RADIUS_M, self.colours_bgr[col]),
                ):
                    r = round(radius * k / self.raster_m * f)
                    cv2.circle(img, centre, r, bgr, -1, cv2.LINE_AA, shift)
        h = self.tag_height_m
        for i, (x, y, th) in enumerate(np.asarray(robot_poses, float).tolist()):
            c, s = math.cos(th), math.sin(th)
            rot = np.array([[c, -s], [s, c]])
            for part in self.outline:
                world = part @ rot.T + (x, y)
                pts = self._px(self._shadow(world, h)[0])
                cv2.fillPoly(
                    img, [np.round(pts * f).astype(np.int32)], self.ROBOT_BGR, cv2.LINE_AA, shift
                )
            centre = np.array([x, y]) + rot @ np.asarray(self.tag_offset_m)
            self._draw_tag(img, self.tags[i], centre, th, h)
        w, hh = self.camera.image_size
        return cv2.warpPerspective(
            img, self.warp, (w, hh), flags=cv2.INTER_LINEAR, borderValue=self.WALL_BGR
        )

    def _draw_tag(
        self, img: np.ndarray, marker: np.ndarray, centre: np.ndarray, th: float, height_m: float
    ) -> None:
        p = marker.shape[0]
        side = self.tag_size_m * 10 / 8
        c, s = math.cos(th), math.sin(th)
        # Marker pixel (col, row) -> tag frame (x right, y up as printed), metres.
        to_tag = np.array(
            [
                [side / p, 0, side * (0.5 / p - 0.5)],
                [0, -side / p, side * (0.5 - 0.5 / p)],
                [0, 0, 1],
            ]
        )
        _, k = self._shadow(centre, height_m)
        sc = self._shadow(centre, height_m)[0]
        to_floor = np.array([[k * c, -k * s, sc[0]], [k * s, k * c, sc[1]], [0, 0, 1]])
        a = self.to_raster @ to_floor @ to_tag
        corners = (
            np.array(
                [[-0.5, -0.5, 1], [p - 0.5, -0.5, 1], [p - 0.5, p - 0.5, 1], [-0.5, p - 0.5, 1]]
            )
            @ a.T
        )
        u0, v0 = np.floor(corners[:, :2].min(axis=0)).astype(int) - 1
        u1, v1 = np.ceil(corners[:, :2].max(axis=0)).astype(int) + 2
        n = img.shape[0]
        u0, v0, u1, v1 = max(u0, 0), max(v0, 0), min(u1, n), min(v1, n)
        if u1 <= u0 or v1 <= v0:
            return
        m = (np.array([[1, 0, -u0], [0, 1, -v0], [0, 0, 1.0]]) @ a)[:2]
        size = (u1 - u0, v1 - v0)
        tag = cv2.warpAffine(marker, m, size, flags=cv2.INTER_LINEAR, borderValue=0)
        alpha = cv2.warpAffine(
            np.full_like(marker, 255), m, size, flags=cv2.INTER_LINEAR, borderValue=0
        )
        roi = img[v0:v1, u0:u1]
        a3 = (alpha.astype(np.float32) / 255.0)[:, :, None]
        roi[:] = (roi * (1 - a3) + tag[:, :, None] * a3).round().astype(np.uint8)


def overhead_camera(spec: OverheadSpec, half_width_m: float) -> PinholeCamera:
    """The emulated overhead camera.

    It is ``height_m`` up, tilted by ``tilt_deg`` and placed so that its optical
    axis meets the floor at ``position_xy_m``; its focal length makes the arena
    and ``margin_m`` around it fill the image."""
    w, h = spec.image_size
    t, yaw = math.radians(spec.tilt_deg), math.radians(spec.yaw_deg)
    back = spec.height_m * math.tan(t)  # the tilt looks towards R(yaw) (0, 1)
    x0, y0 = spec.position_xy_m
    pos = (x0 + back * math.sin(yaw), y0 - back * math.cos(yaw), spec.height_m)
    unit = PinholeCamera.overhead(
        (w, h), 1.0, pos, tilt_rad=math.radians(spec.tilt_deg), yaw_rad=math.radians(spec.yaw_deg)
    )
    e = half_width_m + spec.margin_m
    corners = np.array([[x, y, 0.0] for x in (-e, e) for y in (-e, e)])
    q = unit.project(corners) - ((w - 1) / 2, (h - 1) / 2)
    f = 0.98 * min((w / 2) / np.abs(q[:, 0]).max(), (h / 2) / np.abs(q[:, 1]).max())
    return PinholeCamera.overhead(
        (w, h), f, pos, tilt_rad=math.radians(spec.tilt_deg), yaw_rad=math.radians(spec.yaw_deg)
    )


# --------------------------------------------------------------------------- the world


@dataclass
class _Run:
    speed_m_s: float
    rate_rad_s: float
    duration_s: float  # 0: until replaced


_WORLD_ARGUMENTS = {
    "n_robots": "robots",
    "n_pucks": "pucks.count",
    "n_colours": "pucks.colours",
    "arena_scale": "arena.scale",
}
"""The physics world's arguments, by the emulator config's settings they come from."""


def _with_config_path(message: str) -> str:
    """A physics world's refusal, prefixed with the emulator setting it names first.

    Examples
    --------
    >>> _with_config_path("n_robots=8 is too many to place in an arena of arena_scale=0.5")
    'robots: n_robots=8 is too many to place in an arena of arena_scale=0.5'
    """
    named = [(message.find(arg), path) for arg, path in _WORLD_ARGUMENTS.items() if arg in message]
    return f"{min(named)[1]}: {message}" if named else message


class EmulatedArena:
    """The pybullet world behind the emulated robots, advanced per command (module docstring)."""

    def __init__(self, cfg: EmulatorConfig) -> None:
        import pybullet as p

        from platforms.pybullet_sim.motion import CONTROL_STEP_S
        from platforms.pybullet_sim.physics import PUCK_COLOURS_RGB, PhysicsWorld

        self.cfg = cfg
        self.control_step_s = CONTROL_STEP_S
        # pybullet is not thread-safe: every call into it runs on this one thread
        # (the robots' connections are served on threads of their own).
        self._pybullet = ThreadPoolExecutor(1, thread_name_prefix="srv1-emulator pybullet")
        try:
            self.world = self._pybullet.submit(
                PhysicsWorld,
                n_robots=len(cfg.robots),
                n_pucks=cfg.n_pucks,
                n_colours=cfg.n_colours,
                arena_scale=cfg.arena_scale,
                seed=cfg.seed,
            ).result()
        except ValueError as e:  # what does not fit: name the emulator config's settings
            self._pybullet.shutdown()
            raise ValueError(_with_config_path(str(e))) from None
        except BaseException:
            self._pybullet.shutdown()
            raise
        ids = self.world.body_ids()
        # The floor is white like the renderer's background: leave it out of every render.
        self._pybullet.submit(
            p.changeVisualShape,
            ids.floor,
            -1,
            rgbaColor=[1.0, 1.0, 1.0, 0.0],
            physicsClientId=self.world.client_id,
        ).result()
        self.lock = threading.RLock()
        self._cameras: dict[tuple[int, int], Any] = {}
        self._pending: list[_Run | None] = [None] * len(cfg.robots)
        self._visuals_stale = True
        self.advances = 0
        self.closed = False
        half = ARENA_WIDTH_M * cfg.arena_scale / 2
        self.camera = overhead_camera(cfg.overhead, half)
        self.overhead = OverheadRenderer(
            self.camera,
            half_width_m=half,
            corner_radius_m=ARENA_CORNER_RADIUS_M * cfg.arena_scale,
            tags=[t for _, t in cfg.robots],
            colours_bgr=[tuple(round(255 * v) for v in rgb[::-1]) for rgb in PUCK_COLOURS_RGB],  # type: ignore[misc]
            tag_size_m=cfg.overhead.tag_size_m,
            tag_height_m=cfg.overhead.tag_height_m,
            tag_offset_m=cfg.tag_offset_m,
            extent_m=half + cfg.overhead.margin_m + 0.05,
        )

    def close(self) -> None:
        with self.lock:
            if not self.closed:
                self.closed = True
                self._pybullet.submit(self.world.close).result()
                self._pybullet.shutdown()

    def _check_open(self) -> None:
        if self.closed:
            raise ConnectionAbortedError("the emulator has stopped")

    def drive(self, robot: int, left: int, right: int, duration_s: float) -> None:
        """Robot ``robot``'s next run (it replaces a pending one)."""
        v, w = self.cfg.drive.velocities(left, right)
        with self.lock:
            self._pending[robot] = _Run(v, w, duration_s)

    def _advance(self) -> None:
        """Run the pending runs together (see the module docstring)."""
        runs = self._pending
        moving = [r for r in runs if r is not None and (r.speed_m_s or r.rate_rad_s)]
        if not moving:
            self._pending = [r if r is not None and r.duration_s == 0 else None for r in runs]
            return
        from platforms.pybullet_sim.motion import MAX_FORWARD_SPEED_M_S, MAX_TURN_RATE_RAD_S

        t = self.control_step_s
        longest = max((r.duration_s for r in moving if r.duration_s > 0), default=t)
        for j in range(max(1, math.ceil(longest / t - 1e-9))):
            for i, r in enumerate(runs):
                if r is None:
                    self.world.set_command(i, 0.0, 0.0)
                    continue
                cover = 1.0 if r.duration_s == 0 else min(max((r.duration_s - j * t) / t, 0.0), 1.0)
                fwd, turn = command_for_velocities(
                    r.speed_m_s * cover,
                    r.rate_rad_s * cover,
                    max_speed_m_s=MAX_FORWARD_SPEED_M_S,
                    max_turn_rate_rad_s=MAX_TURN_RATE_RAD_S,
                )
                self.world.set_command(i, fwd, turn)
            self.world.step_control()
        for i in range(len(runs)):
            self.world.set_command(i, 0.0, 0.0)
        self._pending = [r if r is not None and r.duration_s == 0 else None for r in runs]
        self._visuals_stale = True
        self.advances += 1

    def robot_image(self, robot: int, size: tuple[int, int]) -> np.ndarray:
        """Robot ``robot``'s fisheye view at ``size`` after the pending runs."""
        from platforms.pybullet_sim.cameras import RenderedCamera
        from platforms.pybullet_sim.sim import SIM_CAMERA

        def render() -> np.ndarray:
            self._advance()
            if self._visuals_stale:
                self.world.sync_visuals()
                self._visuals_stale = False
            cam = self._cameras.get(size)
            if cam is None:
                face = min(512, max(16, 2 * round(32 * size[0] / 160)))
                cam = self._cameras[size] = RenderedCamera(
                    self.world.client_id, SIM_CAMERA.scaled(size), face_px=face
                )
            return cam.render(self.world.robot_pose_rows()[robot])

        with self.lock:
            self._check_open()
            return self._pybullet.submit(render).result()

    def overhead_image(self) -> np.ndarray:
        """The overhead camera's view after the pending runs."""

        def read() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            self._advance()
            return (
                self.world.puck_positions_m(),
                self.world.puck_colours,
                self.world.robot_poses(),
            )

        with self.lock:
            self._check_open()
            xy, colour, poses = self._pybullet.submit(read).result()
        return self.overhead.render(xy, colour, poses)

    def state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(puck_xy_m, puck_colour, robot_poses)`` now (pending runs not yet run)."""

        def read() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            return (
                self.world.puck_positions_m(),
                self.world.puck_colours.copy(),
                self.world.robot_poses(),
            )

        with self.lock:
            self._check_open()
            return self._pybullet.submit(read).result()


# --------------------------------------------------------------------------- the servers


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


# --------------------------------------------------------------------------- command line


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


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "srv1-emulator",
        help="serve emulated SRV-1 robots and an overhead camera, backed by the simulator",
        description="Serve emulated SRV-1 robots (TCP, the Blackfin protocol) and an overhead "
        "camera (HTTP), backed by the pybullet simulator, on loopback, until Ctrl-C.",
    )
    p.add_argument("config", help="emulator config YAML (see configs/srv1/)")
    p.add_argument(
        "--write-platform-config",
        metavar="OUT.yaml",
        help="write the srv1 platform config that drives this emulator (and its homographies)",
    )
    p.add_argument("--for-seconds", type=float, metavar="S", help="stop after S seconds")
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    cfg = load_emulator_config(args.config)
    return run_emulator(
        cfg, for_s=args.for_seconds, write_platform_config=args.write_platform_config
    )


__all__ = [
    "Emulator",
    "EmulatorConfig",
    "FaultSpec",
    "OverheadRenderer",
    "emulator_config_from_dict",
    "load_emulator_config",
    "make_sim_calibration",
    "run_emulator",
]
