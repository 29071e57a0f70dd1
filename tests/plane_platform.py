"""A second, minimal platform for the tests: pucks and robots on a plane, no pybullet.

It exists to prove that the trial loop depends only on the platform contract
(``platforms.base``): it meets the base contract and nothing more (no
disturbances, no fault counts).  Its world is kinematic and small:

* robots are discs of radius ``ROBOT_RADIUS_M`` that drive as unicycles at the
  original's speeds (20.1 cm/s, 1.46 rad/s) and stay inside the arena;
* a puck whose centre is in a robot's gripper pocket moves with the robot
  while it drives forward, and is left behind when it reverses;
* pucks a robot's body overlaps are pushed out of it.

Its camera is the paper's kind: every calibrated pixel of the simulator's stored
calibration reads the label of what lies on the floor at its ground point, and
``visionmap.perceive_labels`` makes the local map.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

import calib_data
from behaviours.contract import Command, Observation
from platforms import PLATFORMS
from platforms.base import WorldSpec, WorldState
from visionmap import calibration as C
from visionmap import labels as L
from visionmap.geometry import ARENA_CORNER_RADIUS_M, ARENA_WIDTH_M, PUCK_DOT_RADIUS_M
from visionmap.perceive import perceive_labels

STEP_S = 0.214
SPEED_M_S = 0.201
TURN_RATE_RAD_S = 1.46
ROBOT_RADIUS_M = 0.07
POCKET_XY_M = (0.06, 0.0)
POCKET_RADIUS_M = 0.03
COLOURS = ("red", "green", "yellow", "magenta", "cyan", "orange", "purple", "lime")


class PlanePlatform:
    """Pucks and disc robots on a plane; see the module docstring."""

    def __init__(self, spec: WorldSpec) -> None:
        self.spec = spec
        self.n_robots = spec.n_robots
        self.colours = COLOURS[: spec.n_colours]
        self.arena_half_width_m = ARENA_WIDTH_M * spec.arena_scale / 2.0
        self.arena_corner_radius_m = ARENA_CORNER_RADIUS_M * spec.arena_scale
        self.timings: dict[str, float] = {}
        path = Path(calib_data.__file__).parent / "sim" / "calibration_160x120.npz"
        self.cal = C.load(path)
        w, h = self.cal.image_size
        v, u = np.mgrid[0:h, 0:w]
        self._ground = self.cal.pixel_to_ground(np.c_[u.ravel(), v.ravel()].astype(float))
        self.reset(spec.seed)

    # ------------------------------------------------------------------ contract
    @classmethod
    def check_spec(cls, spec: WorldSpec, params: Mapping[str, Any]) -> None:
        if params:
            raise ValueError(f"platform.params.{next(iter(params))}: the plane takes no params")
        if spec.camera.get("type", "projected") != "projected":
            raise ValueError("camera.type: the plane has only the projected camera")

    @classmethod
    def from_spec(cls, spec: WorldSpec, **params: Any) -> PlanePlatform:
        cls.check_spec(spec, params)
        return cls(spec)

    def reset(self, seed: int) -> None:
        rng = np.random.default_rng(seed)
        lim = self.arena_half_width_m - 0.15
        n = self.spec.n_pucks
        self.puck_xy = rng.uniform(-lim, lim, (n, 2))
        self.puck_colour = np.arange(n) % self.spec.n_colours
        self.poses = np.c_[
            rng.uniform(-lim, lim, (self.n_robots, 2)),
            rng.uniform(0, 2 * math.pi, self.n_robots),
        ]
        self.commands = [Command()] * self.n_robots
        self.carried: list[str | None] = [None] * self.n_robots
        self.step_count = 0
        self._obs: list[Observation] | None = None

    def observe(self, robot_id: int) -> Observation:
        if not (isinstance(robot_id, int) and 0 <= robot_id < self.n_robots):
            raise ValueError(f"robot_id must be in 0..{self.n_robots - 1}, got {robot_id!r}")
        return self.observe_all()[robot_id]

    def observe_all(self) -> list[Observation]:
        if self._obs is None:
            self._obs = [self._sense(r) for r in range(self.n_robots)]
        return self._obs

    def act(self, robot_id: int, command: Command) -> None:
        if not (isinstance(robot_id, int) and 0 <= robot_id < self.n_robots):
            raise ValueError(f"robot_id must be in 0..{self.n_robots - 1}, got {robot_id!r}")
        if not isinstance(command, Command):
            raise TypeError(f"command must be a Command, got {type(command).__name__}")
        self.commands[robot_id] = command

    def step(self) -> None:
        lim = self.arena_half_width_m - ROBOT_RADIUS_M
        for r, cmd in enumerate(self.commands):
            x, y, th = self.poses[r]
            held = self._in_pocket(r) if cmd.forward > 0 else np.zeros(len(self.puck_xy), bool)
            th += max(-1.0, min(1.0, 4 * cmd.turn_rad / math.pi)) * TURN_RATE_RAD_S * STEP_S
            d = cmd.forward * SPEED_M_S * STEP_S
            x = min(lim, max(-lim, x + d * math.cos(th)))
            y = min(lim, max(-lim, y + d * math.sin(th)))
            self.poses[r] = (x, y, math.remainder(th, 2 * math.pi))
            c, s = math.cos(th), math.sin(th)
            pocket = (x + c * POCKET_XY_M[0], y + s * POCKET_XY_M[0])
            self.puck_xy[held] = pocket
            off = self.puck_xy - (x, y)
            dist = np.hypot(off[:, 0], off[:, 1])
            push = (dist < ROBOT_RADIUS_M) & ~held & (dist > 0)
            self.puck_xy[push] = (x, y) + off[push] / dist[push, None] * ROBOT_RADIUS_M
        edge = self.arena_half_width_m - 0.0315
        np.clip(self.puck_xy, -edge, edge, out=self.puck_xy)
        self.step_count += 1
        self._obs = None

    def world_state(self) -> WorldState:
        return WorldState(
            puck_xy_m=self.puck_xy.copy(),
            puck_colour=self.puck_colour.copy(),
            robot_poses=self.poses.copy(),
            carrying=np.array([c is not None for c in self.carried]),
            step=self.step_count,
        )

    def colour_rgb(self) -> list[tuple[float, float, float]]:
        return [(1.0, 0.1, 0.1), (0.1, 0.9, 0.1), (0.9, 0.9, 0.1), (0.9, 0.1, 0.6)][
            : len(self.colours)
        ] + [(0.5, 0.5, 0.5)] * max(0, len(self.colours) - 4)

    def close(self) -> None:
        self._obs = None

    def __enter__(self) -> PlanePlatform:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ the camera
    def _in_pocket(self, r: int) -> np.ndarray:
        x, y, th = self.poses[r]
        px = x + math.cos(th) * POCKET_XY_M[0]
        py = y + math.sin(th) * POCKET_XY_M[0]
        return np.hypot(self.puck_xy[:, 0] - px, self.puck_xy[:, 1] - py) < POCKET_RADIUS_M

    def _sense(self, r: int) -> Observation:
        x, y, th = self.poses[r]
        c, s = math.cos(th), math.sin(th)
        g = self._ground
        wx = x + c * g[:, 0] - s * g[:, 1]
        wy = y + s * g[:, 0] + c * g[:, 1]
        lab = np.full(len(g), L.FLOOR, np.uint8)
        lab[np.isnan(wx)] = L.UNSEEN
        outside = (np.abs(wx) > self.arena_half_width_m) | (np.abs(wy) > self.arena_half_width_m)
        lab[outside] = L.OBSTACLE
        for j, (ox, oy, _) in enumerate(self.poses):
            if j != r:
                lab[np.hypot(wx - ox, wy - oy) < ROBOT_RADIUS_M] = L.ROBOT
        for (px, py), k in zip(self.puck_xy, self.puck_colour, strict=True):
            lab[np.hypot(wx - px, wy - py) < PUCK_DOT_RADIUS_M] = L.PUCK_BASE + int(k)
        w, h = self.cal.image_size
        image = lab.reshape(h, w)
        lm = perceive_labels(
            image, self.cal, previous_carried=self.carried[r], colours=self.colours
        )
        self.carried[r] = lm.carried
        return Observation(
            image=image,
            pose_m_rad=(float(x), float(y), float(th)),
            step=self.step_count,
            local_map=lm,
        )


def register() -> None:
    """Register the plane as platform ``plane`` (once per process)."""
    if "plane" not in PLATFORMS:
        PLATFORMS.register("plane", PlanePlatform)
