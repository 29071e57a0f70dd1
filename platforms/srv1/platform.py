"""``SRV1Platform``: real SRV-1 robots and an overhead camera behind the platform contract.

Each control step, for every robot at once (a thread pool, so that a slow
robot costs the step at most its own timeout and never adds to the others'):

* :meth:`SRV1Platform.observe_all` grabs the robot's image (320x240, as in
  the paper), perceives it with the robot's own calibration and palette, and
  takes its pose from the overhead camera's tag of this step;
* the trial loop runs the behaviours and calls :meth:`SRV1Platform.act`;
* :meth:`SRV1Platform.step` sends every robot its drive: the command's track
  speeds (:class:`~platforms.srv1.drive.DriveMapping`) for a short timed run
  (75 ms by default), and, with ``drive.wait_for_run``, waits for the run to
  end so that the next images show the robots at rest.

A robot that does not answer (any :class:`~platforms.srv1.client.SRV1Error`)
is marked down, logged, and tried again each step once its client's back-off
allows, while the trial goes on with the others.  A down robot's observation
is its last image (grey before the first), its overhead pose, and no local
map: every built-in behaviour then returns STOP and changes no memory, and
the platform sends it nothing.  A robot whose tag the overhead camera has
not seen for ``overhead.tags.hold_s`` has no pose (``pose_m_rad`` None):
CACHECONS stops it, the others carry on without.

A platform that loses its world says so: when the overhead camera has given
no frame, or every robot has been down, for longer than ``lost_after_s``
(5 s by default), the step stops every robot and raises :class:`WorldLost`,
one error naming what was lost, and the trial fails.  Until then the world
state holds the last pucks the camera saw, and a failing camera is warned
about once, then counted (the count is in the warning when it comes back,
and in the error).

The world state comes from the overhead camera: the robots' poses from their
tags (the last seen, NaN before the first), the pucks from their dots
(``overhead.pucks``; none when it is not set).  It sees only the pucks that
no robot hides.  ``reset`` moves nothing: place pucks and robots by hand.

Every run is timed, so a robot stops by itself ``drive.run_s`` after its last
command, whatever happens to this process.  ``close()`` (which the trial
loop calls on Ctrl-C and on any error) also stops every robot explicitly,
and so does an error inside a step, before it propagates; it is safe to
call twice, and runs at interpreter exit if nobody called it.

``timings`` holds seconds by part (``overhead``, ``grab``, ``perceive``,
``drive``, ``wait``; ``grab``, ``perceive`` and ``drive`` summed over the
robots, which work at once; and per robot ``robot_<id>_grab``,
``robot_<id>_drive`` and ``robot_<id>_down``); :meth:`SRV1Platform.link_stats`
the round trips (count, mean, most, failures); the step rate and round trips
are logged every ``log_every_s``.
"""

from __future__ import annotations

import concurrent.futures as cf
import logging
import math
import threading
import time
import weakref
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import TracebackType
from typing import Any

import numpy as np

from behaviours.contract import STOP, Command, Observation
from platforms.base import WorldSpec, WorldState
from platforms.srv1.client import SRV1Client, SRV1Error
from platforms.srv1.config import RobotSpec, SRV1Config, config_from_params
from platforms.srv1.overhead import OverheadSource, open_source
from platforms.srv1.tracker import (
    MIN_DECIMATED_TAG_PX,
    PuckLocator,
    TagPose,
    TagTracker,
    tag_side_px,
)
from visionmap.geometry import ARENA_CORNER_RADIUS_M, ARENA_WIDTH_M
from visionmap.labels import DEFAULT_PUCK_COLOURS
from visionmap.perceive import PerceptionParams, perceive
from visionmap.types import LocalMap

log = logging.getLogger(__name__)

_CAMERA_DEFAULTS = {
    "type": "projected",
    "view": "paper",
    "max_range_m": None,
    "face_px": None,
    "sensor": "none",
    "sensor_spread": 0.0,
}
"""The trial config's camera section as its defaults leave it: the only one the robots'
own cameras accept (a setting not listed here is refused, so a new one is not ignored),
except for ``PERCEPTION_SETTINGS``."""
PERCEPTION_SETTINGS = ("dot_area_m2",)
"""The camera settings that are perception's (``PerceptionParams``), which the robots'
images are perceived with."""


def _perception_params(spec: WorldSpec) -> PerceptionParams:
    """The robots' perception settings from the camera section (``PERCEPTION_SETTINGS``),
    refused with the setting's path when out of range."""
    given = {k: spec.camera[k] for k in PERCEPTION_SETTINGS if spec.camera.get(k) is not None}
    try:
        return PerceptionParams(**given)
    except (TypeError, ValueError) as e:
        raise ValueError(f"camera.{', camera.'.join(given)}: {e}") from None


class WorldLost(Exception):
    """The platform has lost its world (the overhead camera, or every robot) for too long."""


@dataclass
class _Outage:
    """A run of failures of one source: warned about once, then counted."""

    since: float | None = None
    count: int = 0
    last: str = ""

    def fail(self, error: BaseException, now: float) -> bool:
        """Count a failure; True for the first of the run (the one to warn about)."""
        first = self.since is None
        if first:
            self.since = now
        self.count += 1
        self.last = str(error)
        return first

    def lasted_s(self, now: float) -> float:
        return now - self.since if self.since is not None else 0.0


@dataclass
class RoundTrips:
    """Round-trip times of one kind of request to one robot, seconds."""

    count: int = 0
    total_s: float = 0.0
    max_s: float = 0.0
    failures: int = 0

    def add(self, dt_s: float) -> None:
        self.count += 1
        self.total_s += dt_s
        self.max_s = max(self.max_s, dt_s)

    @property
    def mean_s(self) -> float:
        return self.total_s / self.count if self.count else math.nan


@dataclass
class _Link:
    """One robot's connection and its state between steps."""

    spec: RobotSpec
    client: SRV1Client
    up: bool = False
    down_since: float | None = None
    down_reason: str = ""
    image: np.ndarray | None = None
    carried: str | None = None
    grab: RoundTrips = field(default_factory=RoundTrips)
    drive: RoundTrips = field(default_factory=RoundTrips)
    downs: int = 0
    down_total_s: float = 0.0  # before down_since


@dataclass(frozen=True)
class _Seen:
    """One robot's result of a step's grab."""

    image: np.ndarray
    local_map: LocalMap
    grab_s: float
    perceive_s: float


class SRV1Platform:
    """SRV-1 robots with an overhead camera; see the module docstring.

    Parameters
    ----------
    config : SRV1Config
    spec : WorldSpec
        The trial's; ``n_robots`` must be the number of robots in ``config``.
    """

    replayable = False
    """Real robots do not repeat a trial's steps: a trial here cannot be resumed."""

    def __init__(self, config: SRV1Config, spec: WorldSpec) -> None:
        self.config = config
        self.spec = spec
        self.n_robots = len(config.robots)
        self.colours = tuple(DEFAULT_PUCK_COLOURS[: spec.n_colours])
        self.arena_half_width_m = ARENA_WIDTH_M * spec.arena_scale / 2.0
        self.arena_corner_radius_m = ARENA_CORNER_RADIUS_M * spec.arena_scale
        self.timings: dict[str, float] = dict.fromkeys(
            ("overhead", "grab", "perceive", "drive", "wait"), 0.0
        )
        for r in config.robots:
            for part in ("grab", "drive", "down"):
                self.timings[f"robot_{r.id}_{part}"] = 0.0
        self._palettes = [r.palette.with_colours(spec.n_colours) for r in config.robots]
        self._perception = _perception_params(spec)
        lo, hi = config.retry.first_s, config.retry.longest_s
        self._links = [
            _Link(
                r,
                SRV1Client(
                    r.host,
                    r.port,
                    timeout_s=config.timeout_s,
                    connect_timeout_s=config.connect_timeout_s,
                    backoff_s=(lo, hi),
                ),
            )
            for r in config.robots
        ]
        ov = config.overhead
        self._tracker = TagTracker(
            ov.tags.homography,
            hold_s=ov.tags.hold_s,
            tag_ids=[r.tag for r in config.robots],
            tag_size_m=ov.tags.size_m,
            quad_decimate=ov.tags.quad_decimate,
        )
        self._warn_if_tags_too_small()
        self._pucks = (
            PuckLocator(ov.pucks.homography, ov.pucks.palette.with_colours(spec.n_colours))
            if ov.pucks is not None
            else None
        )
        self._pool = cf.ThreadPoolExecutor(self.n_robots + 1, thread_name_prefix="srv1")
        self._closed = False
        self._close_lock = threading.Lock()
        self._source: OverheadSource | None = None
        self._commands: list[Command] = [STOP] * self.n_robots
        self._step = 0
        self._obs: list[Observation] | None = None
        self._frame: tuple[dict[int, TagPose], tuple[np.ndarray, np.ndarray] | None] | None = None
        self._last_poses = np.full((self.n_robots, 3), np.nan)
        self._last_pucks: tuple[np.ndarray, np.ndarray] | None = None
        self._overhead_outage = _Outage()
        self._log_t = time.monotonic()
        self._log_step = 0
        # Stop the robots at interpreter exit if close() was never called.
        self._finalizer = weakref.finalize(self, _stop_all, [k.client for k in self._links])
        try:
            self._source = open_source(ov.source, timeout_s=ov.timeout_s)
            self._connect_all()
        except BaseException:
            self.close()
            raise
        self.reset(spec.seed)

    # ------------------------------------------------------------------ contract
    @classmethod
    def check_spec(cls, spec: WorldSpec, params: Mapping[str, Any]) -> None:
        """Refuse, naming the config path, what these robots cannot run (connects to nothing)."""
        cls._check(spec, config_from_params(params))

    @classmethod
    def _check(cls, spec: WorldSpec, cfg: SRV1Config) -> None:
        if len(cfg.robots) != spec.n_robots:
            raise ValueError(
                f"robots.count: {spec.n_robots}, but {cfg.source} lists {len(cfg.robots)} robots"
            )
        _perception_params(spec)
        for key, value in spec.camera.items():
            if key in PERCEPTION_SETTINGS:
                continue
            if key not in _CAMERA_DEFAULTS or value != _CAMERA_DEFAULTS[key]:
                raise ValueError(
                    f"camera.{key}: the srv1 platform uses the robots' own cameras and "
                    f"calibrations; leave the camera section unset (got {value!r})"
                )
        want = tuple(DEFAULT_PUCK_COLOURS[: spec.n_colours])
        palettes = [(f"robots[{i}].palette", r.palette) for i, r in enumerate(cfg.robots)]
        if cfg.overhead.pucks is not None:
            palettes.append(("overhead.pucks.palette", cfg.overhead.pucks.palette))
        for where, pal in palettes:
            if pal.colours[: len(want)] != want:
                raise ValueError(
                    f"pucks.colours: {spec.n_colours} colours are {', '.join(want)}, but "
                    f"{cfg.source}: {where} ({pal.name}) has {', '.join(pal.colours)}"
                )

    @classmethod
    def from_spec(cls, spec: WorldSpec, **params: Any) -> SRV1Platform:
        """The platform for a trial: ``params`` are ``{config: PATH}`` or the config inline."""
        cfg = config_from_params(params)
        cls._check(spec, cfg)
        return cls(cfg, spec)

    def reset(self, seed: int) -> None:
        """Start a new trial: stop the robots, clear what was seen (nothing is moved)."""
        self._check_open()
        log.info(
            "srv1: reset (seed %d): the robots and pucks stay where they are; place them by hand",
            seed,
        )
        self._stop_robots()
        self._commands = [STOP] * self.n_robots
        self._step = 0
        self._obs = None
        self._frame = None
        self._tracker.reset()
        self._last_poses[:] = np.nan
        self._last_pucks = None
        self._overhead_outage = _Outage()
        for k in self._links:
            k.carried = None

    def observe(self, robot_id: int) -> Observation:
        self._check_robot(robot_id)
        return self.observe_all()[robot_id]

    def observe_all(self) -> list[Observation]:
        """Every robot's observation of this step (grabbed and perceived at once, in parallel)."""
        self._check_open()
        if self._obs is None:
            try:
                self._obs = self._sense()
            except BaseException:
                self._stop_robots()
                raise
        return self._obs

    def act(self, robot_id: int, command: Command) -> None:
        self._check_robot(robot_id)
        if not isinstance(command, Command):
            raise TypeError(f"command must be a Command, got {type(command).__name__}")
        self._commands[robot_id] = command

    def step(self) -> None:
        """Send every robot that is up its drive for this step, in parallel."""
        self._check_open()
        try:
            self._drive_all()
        except BaseException:
            self._stop_robots()
            raise
        self._step += 1
        self._obs = None
        self._frame = None
        self._maybe_log()

    def world_state(self) -> WorldState:
        """Robot poses and pucks as the overhead camera sees them now."""
        self._check_open()
        try:
            poses, pucks = self._overhead_frame()
        except BaseException:
            self._stop_robots()
            raise
        self._update_poses(poses)
        xy, colour = pucks if pucks is not None else (np.zeros((0, 2)), np.zeros(0, np.int64))
        return WorldState(
            puck_xy_m=xy,
            puck_colour=colour,
            robot_poses=self._last_poses.copy(),
            carrying=np.array([k.carried is not None for k in self._links]),
            step=self._step,
        )

    def colour_rgb(self) -> list[tuple[float, float, float]]:
        """Display colours of the puck colours (the overhead palette's, else robot 0's)."""
        pal = (
            self.config.overhead.pucks.palette
            if self.config.overhead.pucks is not None
            else self._palettes[0]
        )
        out = []
        for c in pal.pucks[: len(self.colours)]:
            b, g, r = c.display_bgr
            out.append((r / 255.0, g / 255.0, b / 255.0))
        return out

    def close(self) -> None:
        """Stop every robot's motors, then close the connections.  Safe to call twice."""
        with self._close_lock:
            if self._closed:
                return
            self._closed = True
        self._pool.shutdown(wait=False, cancel_futures=True)
        self._stop_robots()
        for k in self._links:
            k.client.close()
        if self._source is not None:
            self._source.close()
        self._finalizer.detach()
        log.info("srv1: closed after %d steps; %s", self._step, self._summary_line())

    def __enter__(self) -> SRV1Platform:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    # ------------------------------------------------------------------ state
    @property
    def step_count(self) -> int:
        return self._step

    def robot_up(self, robot_id: int) -> bool:
        """Whether robot ``robot_id`` answered its last request."""
        self._check_robot(robot_id)
        return self._links[robot_id].up

    def link_stats(self) -> dict[str, dict[str, float]]:
        """Per robot id: grabs and drives (count, mean and max round trip, failures), times down."""
        out = {}
        for k in self._links:
            out[k.spec.id] = {
                "up": float(k.up),
                "downs": float(k.downs),
                "grabs": float(k.grab.count),
                "grab_mean_s": k.grab.mean_s,
                "grab_max_s": k.grab.max_s,
                "grab_failures": float(k.grab.failures),
                "drives": float(k.drive.count),
                "drive_mean_s": k.drive.mean_s,
                "drive_max_s": k.drive.max_s,
                "drive_failures": float(k.drive.failures),
            }
        return out

    # ------------------------------------------------------------------ internals
    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("this SRV1Platform is closed")

    def _check_robot(self, robot_id: int) -> None:
        if not (isinstance(robot_id, int) and 0 <= robot_id < self.n_robots):
            raise ValueError(f"robot_id must be in 0..{self.n_robots - 1}, got {robot_id!r}")

    def _connect_all(self) -> None:
        """Connect to every robot at once and set its resolution; refuse if none answers."""

        def connect(k: _Link) -> str:
            k.client.set_resolution(*k.spec.resolution)
            return k.client.version()

        futures = [self._pool.submit(connect, k) for k in self._links]
        errors = []
        for k, fut in zip(self._links, futures, strict=True):
            try:
                version = fut.result()
            except SRV1Error as e:
                self._mark_down(k, e)
                errors.append(f"robot {k.spec.id}: {e}")
            else:
                k.up = True
                log.info(
                    "srv1: robot %s at %s:%d: %s", k.spec.id, k.spec.host, k.spec.port, version
                )
        if len(errors) == len(self._links):
            raise ValueError(
                f"{self.config.source}: none of the {len(self._links)} robots answered ("
                + "; ".join(errors)
                + ")"
            )

    def _warn_if_tags_too_small(self) -> None:
        """Warn when the tags, where they look smallest in the arena, are too few pixels
        across for the tracker to find them all at ``overhead.tags.quad_decimate``.

        Robots in a bigger arena (more robots need one) seen by the same camera
        have smaller tags, and a tag that is not found leaves its robot without
        a pose."""
        tags = self.config.overhead.tags
        if tags.size_m is None:
            return  # the tags' size is not known
        side_px = smallest_tag_side_px(
            tags.homography,
            tags.size_m,
            half_width_m=self.arena_half_width_m,
            corner_radius_m=self.arena_corner_radius_m,
        )
        if not side_px / tags.quad_decimate < MIN_DECIMATED_TAG_PX:
            return  # big enough, or not known (NaN)
        if side_px >= MIN_DECIMATED_TAG_PX:
            most = side_px / MIN_DECIMATED_TAG_PX
            advice = f"set overhead.tags.quad_decimate to {max(1.0, math.floor(most * 10) / 10):g}"
        else:
            advice = "use a higher overhead resolution, a closer camera or bigger tags"
        log.warning(
            "srv1: %s: overhead.tags: a tag is %.1f px across in the overhead image where it "
            "looks smallest in the arena, %.1f px at quad_decimate %g; the tracker finds "
            "tags from %g px there, so some robots may have no pose: %s",
            self.config.source,
            side_px,
            side_px / tags.quad_decimate,
            tags.quad_decimate,
            MIN_DECIMATED_TAG_PX,
            advice,
        )

    def _mark_down(self, k: _Link, error: BaseException) -> None:
        if k.up or k.down_since is None:
            k.downs += 1
            k.down_since = time.monotonic()
            log.warning(
                "srv1: robot %s is down (%s); the trial goes on without it, retrying",
                k.spec.id,
                error,
            )
        else:
            log.debug("srv1: robot %s still down (%s)", k.spec.id, error)
        k.up = False
        k.down_reason = str(error)

    def _mark_up(self, k: _Link) -> None:
        if not k.up:
            if k.down_since is not None:
                down = time.monotonic() - k.down_since
                k.down_total_s += down
                # Also when no grab saw it down (it went down in a drive and the next
                # grab reached it): the time is counted here, not only in _sense.
                self.timings[f"robot_{k.spec.id}_down"] = k.down_total_s
                log.warning("srv1: robot %s is back after %.1f s down", k.spec.id, down)
            k.up = True
            k.down_since = None

    def _overhead_frame(self) -> tuple[dict[int, TagPose], tuple[np.ndarray, np.ndarray] | None]:
        """This step's overhead result (tags and pucks), taken once per step."""
        if self._frame is None:
            self._frame = self._grab_overhead()
        return self._frame

    def _grab_overhead(self) -> tuple[dict[int, TagPose], tuple[np.ndarray, np.ndarray] | None]:
        """The tags and pucks of a new overhead image; held ones while the camera fails."""
        t0 = time.perf_counter()
        assert self._source is not None
        try:
            image, t_s = self._source.grab()
        except SRV1Error as e:
            now = time.monotonic()
            self._overhead_failed(e, now)
            poses = self._tracker.locate(np.zeros((8, 8), np.uint8), now)
            self.timings["overhead"] += time.perf_counter() - t0
            return poses, self._last_pucks
        self._overhead_back()
        poses = self._tracker.locate(image, t_s)
        pucks = self._pucks.locate(image) if self._pucks is not None else None
        if pucks is not None:
            self._last_pucks = pucks
        self.timings["overhead"] += time.perf_counter() - t0
        return poses, pucks

    def _overhead_failed(self, error: SRV1Error, now: float) -> None:
        """Warn about the first failed grab of a run; fail once the run passes lost_after_s."""
        out = self._overhead_outage
        if out.fail(error, now):
            log.warning(
                "srv1: overhead camera: %s (the robots keep their held poses; the trial "
                "fails if it gives no frame for %g s)",
                error,
                self.config.lost_after_s,
            )
        if out.lasted_s(now) > self.config.lost_after_s:
            raise WorldLost(
                f"{self.config.source}: overhead camera {self.config.overhead.source}: no frame "
                f"for {out.lasted_s(now):.1f} s ({out.count} grabs failed; the last: "
                f"{out.last}); every robot was stopped"
            )

    def _overhead_back(self) -> None:
        out = self._overhead_outage
        if out.since is not None:
            log.warning(
                "srv1: overhead camera is back after %.1f s (%d grabs failed)",
                out.lasted_s(time.monotonic()),
                out.count,
            )
            self._overhead_outage = _Outage()

    def _check_robots_answer(self) -> None:
        """Fail when every robot has been down for longer than lost_after_s."""
        if any(k.up for k in self._links):
            return
        now = time.monotonic()
        since = max(k.down_since if k.down_since is not None else now for k in self._links)
        if now - since <= self.config.lost_after_s:
            return
        reasons = "; ".join(f"robot {k.spec.id}: {k.down_reason}" for k in self._links)
        raise WorldLost(
            f"{self.config.source}: every robot has been down for {now - since:.1f} s "
            f"({reasons}); every robot was stopped"
        )

    def _update_poses(self, poses: dict[int, TagPose]) -> list[tuple[float, float, float] | None]:
        """Robot poses from their tags (None where not localised); keeps the last known."""
        out: list[tuple[float, float, float] | None] = []
        for i, r in enumerate(self.config.robots):
            tp = poses.get(r.tag)
            if tp is None:
                out.append(None)
                continue
            th = math.remainder(tp.theta_rad - r.tag_yaw_rad, 2 * math.pi)
            c, s = math.cos(th), math.sin(th)
            ox, oy = r.tag_offset_m
            pose = (tp.x_m - (c * ox - s * oy), tp.y_m - (s * ox + c * oy), th)
            self._last_poses[i] = pose
            out.append(pose)
        return out

    def _grab_job(self, i: int) -> _Seen:
        k = self._links[i]
        t0 = time.perf_counter()
        try:
            image = k.client.grab_image()
        except SRV1Error:
            k.grab.failures += 1
            raise
        t1 = time.perf_counter()
        lm = perceive(
            image,
            k.spec.calibration,
            self._palettes[i],
            params=self._perception,
            previous_carried=k.carried,
        )
        t2 = time.perf_counter()
        k.grab.add(t1 - t0)
        return _Seen(image, lm, t1 - t0, t2 - t1)

    def _sense(self) -> list[Observation]:
        overhead = self._pool.submit(self._overhead_frame) if self._frame is None else None
        jobs = [self._pool.submit(self._grab_job, i) for i in range(self.n_robots)]
        frame = overhead.result() if overhead is not None else self._overhead_frame()
        poses = self._update_poses(frame[0])
        obs = []
        for i, (k, fut) in enumerate(zip(self._links, jobs, strict=True)):
            seen: _Seen | None = None
            try:
                seen = fut.result()
            except SRV1Error as e:
                self._mark_down(k, e)
            if seen is not None:
                self._mark_up(k)
                k.image = seen.image
                k.carried = seen.local_map.carried
                self.timings["grab"] += seen.grab_s
                self.timings["perceive"] += seen.perceive_s
                self.timings[f"robot_{k.spec.id}_grab"] += seen.grab_s
                obs.append(Observation(seen.image, poses[i], self._step, seen.local_map))
                continue
            down = time.monotonic() - k.down_since if k.down_since is not None else 0.0
            self.timings[f"robot_{k.spec.id}_down"] = k.down_total_s + down
            image = k.image if k.image is not None else self._grey(k)
            obs.append(Observation(image, poses[i], self._step, None))
        self._check_robots_answer()
        return obs

    def _grey(self, k: _Link) -> np.ndarray:
        w, h = k.spec.resolution
        return np.full((h, w, 3), 128, np.uint8)

    def _drive_all(self) -> None:
        mapping = self.config.drive.mapping
        t_start = time.monotonic()

        def drive(i: int, left: float, right: float) -> float:
            k = self._links[i]
            t0 = time.perf_counter()
            try:
                k.client.drive(left, right, mapping.run_s)
            except SRV1Error:
                k.drive.failures += 1
                raise
            dt = time.perf_counter() - t0
            k.drive.add(dt)
            return dt

        jobs = {}
        for i, k in enumerate(self._links):
            if not k.up:
                continue  # a down robot is sent nothing; the next grab retries it
            left, right = mapping.wheel_speeds(self._commands[i])
            jobs[i] = self._pool.submit(drive, i, left, right)
        for i, fut in jobs.items():
            k = self._links[i]
            try:
                dt = fut.result()
            except SRV1Error as e:
                self._mark_down(k, e)
                continue
            self.timings["drive"] += dt
            self.timings[f"robot_{k.spec.id}_drive"] += dt
        if self.config.drive.wait_for_run and jobs:
            left = mapping.run_s - (time.monotonic() - t_start)
            if left > 0:
                time.sleep(left)
                self.timings["wait"] += left

    def _stop_robots(self) -> None:
        """Stop every robot's motors at once (errors are logged, never raised)."""
        _stop_all([k.client for k in self._links])

    def _maybe_log(self) -> None:
        now = time.monotonic()
        if now - self._log_t < self.config.log_every_s:
            return
        rate = (self._step - self._log_step) / (now - self._log_t)
        log.info("srv1: step %d, %.2f steps/s; %s", self._step, rate, self._summary_line())
        self._log_t, self._log_step = now, self._step

    def _summary_line(self) -> str:
        parts = []
        for k in self._links:
            state = "up" if k.up else f"DOWN ({k.down_reason})"
            g, d = k.grab, k.drive
            parts.append(
                f"robot {k.spec.id} {state}: grab {g.mean_s * 1e3:.0f}/{g.max_s * 1e3:.0f} ms"
                f" ({g.failures} failed), drive {d.mean_s * 1e3:.0f}/{d.max_s * 1e3:.0f} ms"
                f" ({d.failures} failed)"
            )
        return "round trips mean/max: " + "; ".join(parts)


def smallest_tag_side_px(
    image_to_arena: np.ndarray, size_m: float, *, half_width_m: float, corner_radius_m: float
) -> float:
    """The side, in overhead-image pixels, of a tag where the tags look smallest in the arena.

    Parameters
    ----------
    image_to_arena : (3, 3) array
        The homography of the tags' plane (``overhead.tags.homography``).
    size_m : float
        The tags' black square's side.
    half_width_m, corner_radius_m : float
        The arena's.

    Returns
    -------
    float
        The smallest over the arena's centre and its corner-most floor points
        (on its diagonals, where a tilted camera sees farthest); NaN where none
        maps into the image.
    """
    r = corner_radius_m
    e = half_width_m - r + r / math.sqrt(2.0)
    points = [(0.0, 0.0), (-e, -e), (-e, e), (e, -e), (e, e)]
    sides = tag_side_px(image_to_arena, points, size_m)
    sides = sides[np.isfinite(sides)]
    return float(sides.min()) if sides.size else math.nan


def _stop_all(clients: list[SRV1Client]) -> None:
    """Send stop to every client at once, each bounded by its timeouts; log failures."""

    def stop(c: SRV1Client) -> None:
        try:
            c.stop()
        except SRV1Error as e:
            log.warning("srv1: could not stop %s: %s", c.name, e)

    threads = [threading.Thread(target=stop, args=(c,), daemon=True) for c in clients]
    for t in threads:
        t.start()
    for t in threads:
        t.join()


__all__ = ["RoundTrips", "SRV1Platform", "WorldLost", "smallest_tag_side_px"]
