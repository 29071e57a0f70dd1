"""The emulator's world: the pybullet arena behind the robots, and the overhead camera's view.

:class:`EmulatedArena` advances one :class:`~platforms.pybullet_sim.physics.PhysicsWorld`
per command, as :mod:`platforms.srv1.emulator` says; :class:`OverheadRenderer`
draws what the overhead camera (:func:`overhead_camera`) sees; and
:func:`make_sim_calibration` makes the simulated camera's calibrations that the
emulated robots' images go with (``calib_data/sim``).
"""

from __future__ import annotations

import math
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from platforms.srv1.drive import command_for_velocities
from platforms.srv1.emulator.config import EmulatorConfig, OverheadSpec
from platforms.srv1.tracker import PinholeCamera
from visionmap.geometry import (
    ARENA_CORNER_RADIUS_M,
    ARENA_WIDTH_M,
    PUCK_DOT_RADIUS_M,
    PUCK_HEIGHT_M,
    PUCK_RADIUS_M,
)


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
        source=f"platforms.srv1.emulator.make_sim_calibration({size}): the SIM_CAMERA model",
    )


def _marker(tag_id: int, cell_px: int = 8) -> np.ndarray:
    """A tag36h11 tag with a white border of one cell, (10 cells)^2 uint8."""
    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
    m = cv2.aruco.generateImageMarker(d, tag_id, 8 * cell_px)
    return cv2.copyMakeBorder(m, cell_px, cell_px, cell_px, cell_px, cv2.BORDER_CONSTANT, value=255)


class OverheadRenderer:
    """Draws what the emulated overhead camera sees; see :mod:`platforms.srv1.emulator`.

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


@dataclass
class _Run:
    speed_m_s: float
    rate_rad_s: float
    duration_s: float  # 0: until replaced


EMULATOR_PATHS = {
    "n_robots": "robots",
    "n_pucks": "pucks.count",
    "arena_scale": "arena.scale",
    "modified_puck_placement": "modified_puck_placement",
}
"""The emulator config's name of each world setting, for the messages of what does not fit
(its pucks are never placed the modified way)."""


class EmulatedArena:
    """The pybullet world behind the emulated robots, advanced per command.

    See :mod:`platforms.srv1.emulator`.
    """

    def __init__(self, cfg: EmulatorConfig) -> None:
        import pybullet as p

        from platforms.pybullet_sim.arena import Arena
        from platforms.pybullet_sim.motion import CONTROL_STEP_S
        from platforms.pybullet_sim.physics import PhysicsWorld
        from platforms.pybullet_sim.placement import check_capacity, pucks_per_colour
        from platforms.pybullet_sim.visuals import PUCK_COLOURS_RGB

        self.cfg = cfg
        self.control_step_s = CONTROL_STEP_S
        # pybullet is not thread-safe: every call into it runs on this one thread
        # (the robots' connections are served on threads of their own).
        # What does not fit, named by the emulator config's settings.
        check_capacity(
            Arena.scaled(cfg.arena_scale),
            n_robots=len(cfg.robots),
            colour_counts=pucks_per_colour(cfg.n_pucks, cfg.n_colours),
            modified_puck_placement=False,
            arena_scale=cfg.arena_scale,
            names=EMULATOR_PATHS,
        )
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
        """Run the pending runs together (see :mod:`platforms.srv1.emulator`)."""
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


__all__ = [
    "EmulatedArena",
    "OverheadRenderer",
    "make_sim_calibration",
    "overhead_camera",
    "sim_calibration_path",
]
