"""``PyBulletSim``: the simulated platform every experiment runs on.

It joins the physical world (:mod:`platforms.pybullet_sim.physics`), the two
cameras (:mod:`platforms.pybullet_sim.cameras`), the rendered camera's sensor
model (:mod:`platforms.pybullet_sim.sensor`, ``camera.sensor``) and perception
(:mod:`visionmap`) behind the platform interface.  All robots are sensed in
one batch the first time any of them is observed in a control step, as the
original sensed every robot on the same physics step.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections.abc import Mapping
from pathlib import Path
from types import TracebackType
from typing import Annotated, Any, ClassVar, Literal

import numpy as np
from pydantic import BeforeValidator, Field

from behaviours.contract import Command, Observation
from platforms.base import WorldSpec, WorldState
from platforms.pybullet_sim.arena import Arena
from platforms.pybullet_sim.cameras import (
    FACE_PX_DEFAULT,
    FACE_PX_RANGE,
    ProjectedCamera,
    RenderedCamera,
    ViewRegion,
    restrict,
)
from platforms.pybullet_sim.invariants import FaultCounts
from platforms.pybullet_sim.physics import PhysicsWorld
from platforms.pybullet_sim.placement import check_capacity, pucks_per_colour
from platforms.pybullet_sim.robot import GRIPPER_CENTRE_XY_M
from platforms.pybullet_sim.sensor import SensorModel, builtin_sensor_path, load_sensor
from platforms.pybullet_sim.visuals import PUCK_COLOURS_RGB
from visionmap import calibration as C
from visionmap.errors import InputError
from visionmap.geometry import PUCK_DIAMETER_M, PUCK_DOT_RADIUS_M, PUCK_RADIUS_M
from visionmap.palette import Palette, builtin_palette_path, load_palette
from visionmap.perceive import (
    MAX_DOT_AREA_M2,
    PerceptionParams,
    perceive_batch,
    perceive_samples_batch,
)
from visionmap.schema import Schema, parse
from visionmap.suggest import did_you_mean
from visionmap.synthetic import reference_camera
from visionmap.types import LocalMap

log = logging.getLogger(__name__)

CAMERAS = ("projected", "rendered")
VIEWS = ("paper", "range")
MAX_RANGE_LIMIT_M = 5.0
"""The farthest ``camera.max_range_m`` a trial may ask for."""
TRIAL_PATHS = {
    "n_colours": "pucks.colours",
    "n_robots": "robots.count",
    "n_pucks": "pucks.count",
    "arena_scale": "arena.scale",
    "modified_puck_placement": "pucks.modified_placement",
}
"""The trial config's path of each world setting, for the messages of what does not fit."""
NO_SENSOR = "none"
"""``camera.sensor``'s value for the clean render."""
SENSOR_STREAM = 0x5E_2503
"""The seed stream of the sensor models' noise: each robot's generator is spawned from
``SeedSequence([seed, SENSOR_STREAM])``, apart from every other generator of a trial."""
SENSOR_DRAW_STREAM = 0x5E_2504
"""The seed stream from which ``camera.sensor_spread`` draws a trial's sensor parameters."""


def _builtins(folder: str) -> list[str]:
    """The names of the built-in files in ``calib_data/<folder>`` (``sensors``, ``palettes``)."""
    import calib_data

    return sorted(p.stem for p in (Path(calib_data.__file__).parent / folder).glob("*.yaml"))


def _is_path(value: str) -> bool:
    return "/" in value or "\\" in value or value.endswith((".yaml", ".yml"))


def sensor_path(value: str | Path) -> Path | None:
    """The sensor model file that a ``camera.sensor`` setting names; None for ``none``.

    A bare name is a built-in model's (``srv1``, in ``calib_data/sensors``);
    anything with a ``/`` or a ``.yaml`` suffix is a path, relative to the
    working directory as ``platform.params``' files are.  An unknown name is
    an :class:`InputError` listing the built-in ones.
    """
    if isinstance(value, Path) or _is_path(value):
        return Path(value)
    if value == NO_SENSOR:
        return None
    names = _builtins("sensors")
    if value not in names:
        raise InputError(
            f"unknown sensor model {value!r}{did_you_mean(value, [NO_SENSOR, *names])} "
            f"(allowed: {', '.join([NO_SENSOR, *names])}, or a sensor YAML file's path)"
        )
    return builtin_sensor_path(value)


def palette_path(value: str | Path) -> Path:
    """The palette file that a ``platform.params.palette`` setting names.

    A file of that name wins; otherwise a bare name is a built-in palette's
    (``sim``, ``srv1``, in ``calib_data/palettes``).
    """
    p = Path(value)
    if (
        p.is_file()
        or isinstance(value, Path)
        or _is_path(value)
        or value not in _builtins("palettes")
    ):
        return p
    return builtin_palette_path(value)


def _sensor_model(
    sensor: str | Path | SensorModel | None, camera: str, spread: float
) -> SensorModel | None:
    """The sensor model a camera's settings name, loaded; refuse what cannot be used.

    A sensor model acts on rendered images, so the projected camera takes none;
    ``spread`` draws its parameters and needs a model to draw from.
    """
    if not (math.isfinite(spread) and spread >= 0):
        raise ValueError(f"camera.sensor_spread: must be >= 0, got {spread!r}")
    if isinstance(sensor, SensorModel):
        model: SensorModel | None = sensor
    else:
        path = None if sensor is None else sensor_path(sensor)
        model = None if path is None else load_sensor(path)
    if model is None:
        if spread > 0:
            raise ValueError(
                f"camera.sensor_spread: {spread:g} draws a sensor model's parameters, but "
                "camera.sensor is none; name a sensor model (srv1) or set sensor_spread: 0"
            )
        return None
    if camera != "rendered":
        raise ValueError(
            f"camera.sensor: {sensor if isinstance(sensor, str) else model.name}: a sensor "
            f"model acts on the rendered camera's images, and camera.type is {camera}; set "
            "camera.type: rendered, or camera.sensor: none"
        )
    return model


def _file_path(value: Any) -> str:
    if not (isinstance(value, str) and value):
        raise ValueError(f"must be a file path, got {value!r}")
    return value


class SimCamera(Schema):
    """The trial config's ``camera`` section, as the simulator takes it (unset: its defaults)."""

    key_called: ClassVar[str] = "setting"

    type: Literal[CAMERAS] = "projected"  # type: ignore[valid-type]
    view: Literal[VIEWS] = "paper"  # type: ignore[valid-type]
    max_range_m: Annotated[float, Field(gt=0, le=MAX_RANGE_LIMIT_M)] | None = None
    face_px: Annotated[int, Field(ge=FACE_PX_RANGE[0], le=FACE_PX_RANGE[1])] | None = None
    sensor: str = NO_SENSOR
    sensor_spread: Annotated[float, Field(ge=0, allow_inf_nan=False)] = 0.0
    dot_area_m2: Annotated[float, Field(ge=0, le=MAX_DOT_AREA_M2, allow_inf_nan=False)] = 0.0


class SimParams(Schema):
    """The platform's own config parameters (``platform.params``): the paths of the camera
    calibration (``.npz``) and of the palette (``.yaml``, or a built-in palette's name:
    ``sim``, ``srv1``) to use instead of the simulator's stored ones."""

    key_called: ClassVar[str] = "parameter"

    calibration: Annotated[str, BeforeValidator(_file_path)] | None = None
    palette: Annotated[str, BeforeValidator(_file_path)] | None = None


PARAMS = tuple(SimParams.model_fields)
"""The names of :class:`SimParams`."""
IMAGE_SIZE = (160, 120)
SIM_CAMERA = reference_camera(IMAGE_SIZE, x_m=0.02, height_m=0.066, pitch_deg=4.0)
"""The simulated lens and mount: equidistant, 187 degrees across, 6.6 cm above the
floor, pitched 4 degrees down and 2 cm ahead of the robot-frame origin, as the fits
of the real robots' clicked points place their cameras."""


class _LabelImages:
    """The projected camera's label images of one step, built from its samples when
    first asked for (behaviours work from the local map; the trial loop never looks)."""

    def __init__(self, camera: ProjectedCamera, samples: np.ndarray) -> None:
        self._camera = camera
        self._samples = samples
        self._images: np.ndarray | None = None

    def image(self, robot: int) -> np.ndarray:
        if self._images is None:
            self._images = self._camera.images(self._samples)
        return self._images[robot]


class _LabelObservation(Observation):
    """An :class:`Observation` whose label image is built on first access.

    Why: the projected camera's robots are perceived from their samples
    directly, and behaviours read only the local map, so the full label images
    are almost never looked at; building them every step (one ``(R, H, W)``
    scatter) would cost a fifth of a control step.  ``make`` is the one place
    that builds such an observation, without the dataclass's ``__init__``,
    holding where its image comes from instead of the image.

    Otherwise it is an ordinary, frozen Observation: ``image`` reads as the
    array, ``dataclasses.replace`` works, and copies and pickles are plain
    Observations."""

    def __init__(
        self,
        image: np.ndarray | None,
        pose_m_rad: tuple[float, float, float] | None,
        step: int,
        local_map: LocalMap | None = None,
    ) -> None:
        # What dataclasses.replace calls: the image is given.
        self.__dict__.update(_image=image, pose_m_rad=pose_m_rad, step=step, local_map=local_map)

    def __reduce__(self) -> tuple:
        return (Observation, (self.image, self.pose_m_rad, self.step, self.local_map))

    @property  # type: ignore[override]
    def image(self) -> np.ndarray | None:
        d = self.__dict__
        if "_image" not in d:
            d["_image"] = d["_source"].image(d["_robot"])
        return d["_image"]

    @classmethod
    def make(
        cls,
        source: _LabelImages,
        robot: int,
        pose_m_rad: tuple[float, float, float],
        step: int,
        local_map: LocalMap,
    ) -> _LabelObservation:
        o = object.__new__(cls)
        o.__dict__.update(
            _source=source, _robot=robot, pose_m_rad=pose_m_rad, step=step, local_map=local_map
        )
        return o


def default_calibration_path() -> Path:
    """The simulator's stored calibration (``calib_data/sim``).

    ``cachecons sim-calibrate`` makes it."""
    import calib_data

    return Path(calib_data.__file__).parent / "sim" / "calibration_160x120.npz"


def carried_dot_fraction(cal: C.Calibration) -> float:
    """The part of ``cal``'s gripper-hole pixels that see a carried puck's coloured dot.

    A pixel sees what lies on the floor at its ground point; the gripper holds
    a puck centred at :data:`GRIPPER_CENTRE_XY_M`, whose dot has radius
    :data:`PUCK_DOT_RADIUS_M`.  Perception calls a puck carried when at least
    ``carry_on_fraction`` of the hole's pixels show one colour, so a
    calibration below that never sees a puck carried.  NaN without hole pixels.
    """
    ground = cal.lut[cal.hole]
    if len(ground) == 0:
        return math.nan
    gx, gy = GRIPPER_CENTRE_XY_M
    on_dot = np.hypot(ground[:, 0] - gx, ground[:, 1] - gy) <= PUCK_DOT_RADIUS_M
    return float(on_dot.mean())


def check_calibration(cal: C.Calibration, perception: PerceptionParams) -> None:
    """Refuse a calibration the simulated robots cannot use, with the reason.

    Its image must be the simulated camera's size, and its gripper masks must
    match its ground mapping: enough of the gripper hole must see the puck
    that the simulated gripper holds (:func:`carried_dot_fraction`), or no
    robot would ever see that it carries a puck, and none would sort.
    """
    if cal.image_size != IMAGE_SIZE:
        raise ValueError(f"calibration is {cal.image_size}, the simulated camera is {IMAGE_SIZE}")
    seen, need = carried_dot_fraction(cal), perception.carry_on_fraction
    if not seen >= need:
        gx, gy = GRIPPER_CENTRE_XY_M
        raise ValueError(
            "its gripper masks do not match its ground mapping: "
            + (
                "the gripper hole has no pixel that sees the floor"
                if math.isnan(seen)
                else f"{seen:.0%} of the gripper hole's pixels see the floor where the simulated "
                f"gripper holds a puck (its dot of radius {PUCK_DOT_RADIUS_M * 100:g} cm, centred "
                f"at ({gx:g}, {gy:g}) m in the robot frame)"
            )
            + f"; perception needs {need:.0%} to see a puck carried, so no robot would ever "
            "pick one up (a calibration of another camera, such as cachecons synth-grid's, "
            "does not fit the simulated robot)"
        )


def _warn_sim_palette(model: SensorModel) -> None:
    log.warning(
        "camera.sensor %s with the sim palette, which is fitted to clean renders: "
        "pair a sensor model with its camera's palette (platform.params.palette: srv1)",
        model.name,
    )


def _trial_palette(palette: Palette | None, n_colours: int) -> Palette:
    """``palette`` (the built-in ``sim`` one by default) cut to the trial's first
    ``n_colours`` puck colours; refuse more colours than it has."""
    base = palette or load_palette(builtin_palette_path("sim"))
    if n_colours > len(base.pucks):
        raise ValueError(
            f"n_colours must be in 1..{len(base.pucks)} (colours of the palette), got {n_colours}"
        )
    return base.with_colours(n_colours)


class PyBulletSim:
    """The pybullet arena with SRV-1 robots, pucks and a camera per robot.

    Parameters
    ----------
    n_robots, n_pucks, n_colours : int
    arena_scale : float
        The arena is ``ARENA_WIDTH_M`` (1.87 m) square times this.
    camera : {"projected", "rendered"}
    seed : int
    view : ViewRegion or {"paper", "range"}
        Which calibrated pixels a robot senses (the paper's region by default).
    max_range_m : float
        With ``view="range"``: how far a robot sees.
    calibration : path or Calibration, optional
        Defaults to the stored ``calib_data/sim`` calibration.
    palette : Palette, optional
        For the rendered camera; defaults to ``calib_data/palettes/sim.yaml``.
    perception : PerceptionParams
    face_px : int
        Cube-face resolution of the rendered camera.
    sensor : "none", a built-in name, path or SensorModel, optional
        What a real camera does to the rendered images (:func:`sensor_path`);
        ``None`` or ``"none"``: the clean render.  Each robot's noise comes from
        its own generator, spawned from the seed's :data:`SENSOR_STREAM`.
    sensor_spread : float
        Above 0, the sensor's parameters are drawn around the model's once per
        seed (``SensorModel.randomised``, from :data:`SENSOR_DRAW_STREAM`).
    dot_area_m2 : float
        Perception's dot area (``PerceptionParams.dot_area_m2``; overrides
        ``perception``'s): above 0, blobs that hold several touching pucks' dots
        are split.  0: one puck per blob.
    modified_puck_placement : bool
        Colour 0 in x < 0, the others in x > 0 (an option of the original).
    physics : dict, optional
        Extra keyword arguments for :class:`PhysicsWorld`.
    """

    def __init__(
        self,
        n_robots: int = 4,
        n_pucks: int = 40,
        n_colours: int = 2,
        arena_scale: float = 1.0,
        camera: str = "projected",
        seed: int = 0,
        *,
        view: ViewRegion | str = "paper",
        max_range_m: float = ViewRegion.max_range_m,
        calibration: str | Path | C.Calibration | None = None,
        palette: Palette | None = None,
        perception: PerceptionParams | None = None,
        face_px: int = FACE_PX_DEFAULT,
        sensor: str | Path | SensorModel | None = None,
        sensor_spread: float = 0.0,
        dot_area_m2: float = 0.0,
        modified_puck_placement: bool = False,
        physics: dict | None = None,
    ) -> None:
        # A library user reaches this without a config: the camera is checked here, the
        # counts and the arena's scale by PhysicsWorld (their ranges stated once, there).
        if camera not in CAMERAS:
            raise ValueError(f"camera must be one of {CAMERAS}, got {camera!r}")
        self.view = (
            view if isinstance(view, ViewRegion) else ViewRegion(mode=view, max_range_m=max_range_m)
        )
        cal = (
            calibration
            if isinstance(calibration, C.Calibration)
            else C.load(calibration or default_calibration_path())
        )
        check_calibration(cal, perception or PerceptionParams())
        self._fitted_sensor = _sensor_model(sensor, camera, sensor_spread)
        self._sensor_spread = float(sensor_spread)
        if self._fitted_sensor is not None and palette is None:
            _warn_sim_palette(self._fitted_sensor)
        self.calibration = restrict(cal, self.view)
        self.palette = _trial_palette(palette, n_colours)
        self.colours = self.palette.colours
        self.perception = perception or PerceptionParams()
        if dot_area_m2:
            self.perception = dataclasses.replace(self.perception, dot_area_m2=dot_area_m2)
        self.world = PhysicsWorld(
            n_robots=n_robots,
            n_pucks=n_pucks,
            n_colours=n_colours,
            arena_scale=arena_scale,
            seed=seed,
            modified_puck_placement=modified_puck_placement,
            # Only renders need the visual-only bodies (they cost physics time).
            **{"visuals": camera == "rendered", **(physics or {})},
        )
        self.n_robots = n_robots
        self.arena_half_width_m = self.world.arena_half_width_m
        self.arena_corner_radius_m = self.world.arena_corner_radius_m
        self._projected: ProjectedCamera | None = None
        self._rendered: RenderedCamera | None = None
        if camera == "projected":
            self._projected = ProjectedCamera(
                self.calibration,
                half_width_m=self.arena_half_width_m,
                corner_radius_m=self.arena_corner_radius_m,
            )
        else:
            self._rendered = RenderedCamera(self.world.client_id, SIM_CAMERA, face_px=face_px)
            self._setup_culling()
        self._seed_sensor(seed)
        self._commands = [Command()] * n_robots
        self._cache: list[Observation] | None = None
        self._carried: list[str | None] = [None] * n_robots
        self.timings = {"physics": 0.0, "camera": 0.0, "perception": 0.0}
        self._step = 0

    # ------------------------------------------------------------------ contract
    @classmethod
    def check_spec(cls, spec: WorldSpec, params: Mapping[str, Any]) -> None:
        """Refuse, with a ``ValueError`` naming the trial config's path, what cannot be
        simulated: the camera section and the params (:class:`SimCamera`, :class:`SimParams`),
        what does not fit the arena, and files that cannot be used."""
        camera = parse(SimCamera, dict(spec.camera), prefix="camera")
        files = parse(SimParams, dict(params), prefix="platform.params")
        try:
            _sensor_model(camera.sensor, camera.type, camera.sensor_spread)
        except (ValueError, OSError) as e:
            message = str(e) if isinstance(e, ValueError) else f"{camera.sensor}: {e.strerror}"
            raise ValueError(
                message if message.startswith("camera.") else f"camera.sensor: {message}"
            ) from None
        check_capacity(
            Arena.scaled(spec.arena_scale),
            n_robots=spec.n_robots,
            colour_counts=pucks_per_colour(spec.n_pucks, spec.n_colours),
            modified_puck_placement=spec.modified_puck_placement,
            arena_scale=spec.arena_scale,
            names=TRIAL_PATHS,
        )
        for key, load in (("palette", load_palette), ("calibration", C.load)):
            path = getattr(files, key)
            if path is None:
                continue
            try:
                loaded = load(palette_path(path) if key == "palette" else path)
                if key == "calibration":
                    check_calibration(loaded, PerceptionParams())
            except (ValueError, OSError) as e:
                message = str(e) if isinstance(e, ValueError) else f"{path}: {e.strerror}"
                if path not in message:
                    message = f"{path}: {message}"
                raise ValueError(f"platform.params.{key}: {message}") from None
            if key == "palette" and spec.n_colours > len(loaded.pucks):
                raise ValueError(
                    f"{TRIAL_PATHS['n_colours']}: must be in 1..{len(loaded.pucks)} (the colours "
                    f"of platform.params.palette, {path}), got {spec.n_colours}"
                )

    @classmethod
    def from_spec(cls, spec: WorldSpec, **params: Any) -> PyBulletSim:
        """The simulator for a trial: ``spec``, and ``params`` as :class:`SimParams` lists."""
        cls.check_spec(spec, params)
        cam = {k: v for k, v in spec.camera.items() if v is not None}
        palette = params.get("palette")
        if palette is not None and palette_path(palette) == builtin_palette_path("sim"):
            palette = None  # the same palette, and the sensor's warning knows it
        return cls(
            n_robots=spec.n_robots,
            n_pucks=spec.n_pucks,
            n_colours=spec.n_colours,
            arena_scale=spec.arena_scale,
            camera=cam.pop("type", "projected"),
            seed=spec.seed,
            calibration=params.get("calibration"),
            palette=load_palette(palette_path(palette)) if palette else None,
            modified_puck_placement=spec.modified_puck_placement,
            **cam,  # view, max_range_m, face_px, sensor, dot_area_m2: the defaults where unset
        )

    def reset(self, seed: int) -> None:
        """Place pucks and robots anew from ``seed``."""
        self.world.reset(seed)
        self._seed_sensor(seed)
        if self._rendered is not None:
            self._setup_culling()  # the rebuilt world shows every shape again
        self._commands = [Command()] * self.n_robots
        self._cache = None
        self._carried = [None] * self.n_robots
        self._step = 0

    def observe(self, robot_id: int) -> Observation:
        """Robot ``robot_id``'s image (BGR, or labels for ``projected``), pose and local map."""
        self._check_robot(robot_id)
        return self.observe_all()[robot_id]

    def observe_all(self) -> list[Observation]:
        """Every robot's observation for this step (sensed once per step, in one batch)."""
        if self._cache is None:
            self._cache = self._sense()
        return self._cache

    def act(self, robot_id: int, command: Command) -> None:
        """Set robot ``robot_id``'s command for the next step."""
        self._check_robot(robot_id)
        if not isinstance(command, Command):
            raise TypeError(f"command must be a Command, got {type(command).__name__}")
        self._commands[robot_id] = command

    def step(self) -> None:
        """Advance one control step (0.214 s)."""
        t = time.perf_counter()
        self.world.set_commands([(c.forward, c.turn_rad) for c in self._commands])
        self.world.step_control()
        self.timings["physics"] += time.perf_counter() - t
        self._cache = None
        self._step += 1

    def close(self) -> None:
        """Disconnect the simulator."""
        self.world.close()

    def __enter__(self) -> PyBulletSim:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    # ------------------------------------------------------------------ world side
    @property
    def faults(self) -> FaultCounts:
        """Counts of escapes, flips and overlaps found (and corrected) so far."""
        return self.world.faults

    def fault_counts(self) -> dict[str, int]:
        """The :class:`platforms.base.FaultCounting` capability: escapes, flips, overlaps."""
        return self.world.faults.as_dict()

    @property
    def step_count(self) -> int:
        return self._step

    def world_state(self) -> WorldState:
        """Puck positions and colours, robot poses: for metrics, never for behaviours."""
        return WorldState(
            puck_xy_m=self.world.puck_positions_m(),
            puck_colour=self.world.puck_colours,
            robot_poses=self.world.robot_poses(),
            carrying=np.array([c is not None for c in self._carried]),
            step=self._step,
        )

    def colour_rgb(self) -> list[tuple[float, float, float]]:
        """Display colour of each puck colour (0-1 RGB)."""
        return [tuple(PUCK_COLOURS_RGB[k]) for k in range(len(self.colours))]  # type: ignore[misc]

    def shift_pucks(self, distance_m: float, rng: np.random.Generator) -> None:
        """Cluster shift (REFERENCE section 6): move every puck ``distance_m`` along
        ``-(sum of positions) / |sum|``; pucks that land outside the arena or on a robot
        are placed randomly instead."""
        xy = self.world.puck_positions_m()
        s = xy.sum(axis=0)
        n = float(np.hypot(*s))
        d = -s / n if n > 1e-9 else np.array([1.0, 0.0])
        new = xy + distance_m * d
        ok = self.world.inside_arena(new, clearance_m=PUCK_RADIUS_M)
        ok &= ~self._near_robots(new, PUCK_DIAMETER_M)
        self.world.set_puck_positions_m(new[ok], indices=np.flatnonzero(ok))
        bad = np.flatnonzero(~ok)
        if len(bad):
            self.world.relocate_pucks_randomly(bad.tolist(), rng)
        self._cache = None

    def reinsert_pucks(self, rng: np.random.Generator) -> None:
        """Random reinsertion: re-place every puck uniformly (REFERENCE section 6, shuffle)."""
        self.world.relocate_pucks_randomly(list(range(self.world.n_pucks)), rng)
        self._cache = None

    def _near_robots(self, xy: np.ndarray, dist_m: float) -> np.ndarray:
        poses = self.world.robot_poses()
        if len(poses) == 0:
            return np.zeros(len(xy), bool)
        d = np.hypot(xy[:, None, 0] - poses[None, :, 0], xy[:, None, 1] - poses[None, :, 1])
        return (d < dist_m + 0.1).any(axis=1)

    # ------------------------------------------------------------------ sensing
    def _check_robot(self, robot_id: int) -> None:
        if not (isinstance(robot_id, int) and 0 <= robot_id < self.n_robots):
            raise ValueError(f"robot_id must be in 0..{self.n_robots - 1}, got {robot_id!r}")

    def _sense(self) -> list[Observation]:
        pose_l = self.world.robot_pose_rows()
        if self.n_robots == 0:
            return []
        t0 = time.perf_counter()
        if self._projected is not None:
            self._projected.draw(
                self.world.puck_positions_m(),
                self.world.puck_colours,
                pose_l,
                disc_radius_m=PUCK_DOT_RADIUS_M,
            )
            samples = self._projected.samples(pose_l)
            source = _LabelImages(self._projected, samples)
            t1 = time.perf_counter()
            maps = perceive_samples_batch(
                samples,
                self.calibration,
                self.palette,
                params=self.perception,
                previous_carried=self._carried,
            )
        else:
            assert self._rendered is not None
            images = []
            poses = np.array(pose_l)
            self.world.sync_visuals()
            for r in range(self.n_robots):
                self._cull_for(r, poses)
                image = self._rendered.render(pose_l[r])
                if self._sensor is not None:
                    image = self._sensor.apply(image, self._sensor_rngs[r])
                images.append(image)
            t1 = time.perf_counter()
            maps = perceive_batch(
                np.stack(images),
                self.calibration,
                self.palette,
                params=self.perception,
                previous_carried=self._carried,
            )
        t2 = time.perf_counter()
        self.timings["camera"] += t1 - t0
        self.timings["perception"] += t2 - t1
        self._carried = [m.carried for m in maps]
        if self._projected is not None:
            return [
                _LabelObservation.make(source, r, pose_l[r], self._step, lm)
                for r, lm in enumerate(maps)
            ]
        return [
            Observation(image=img, pose_m_rad=pose, step=self._step, local_map=lm)
            for img, pose, lm in zip(images, pose_l, maps, strict=True)
        ]

    def _seed_sensor(self, seed: int) -> None:
        """Each robot's generator of sensor noise, and the trial's sensor, for ``seed``.

        They come from their own seed streams, never from the trial's other
        generators, so a clean render's trial draws exactly what it drew
        without them and a sensor's images depend only on the seed."""
        self._sensor: SensorModel | None = self._fitted_sensor
        self._sensor_rngs: list[np.random.Generator] = []
        if self._fitted_sensor is None:
            return
        streams = np.random.SeedSequence([seed, SENSOR_STREAM]).spawn(self.n_robots)
        self._sensor_rngs = [np.random.default_rng(s) for s in streams]
        if self._sensor_spread > 0:
            draw = np.random.default_rng(np.random.SeedSequence([seed, SENSOR_DRAW_STREAM]))
            self._sensor = self._fitted_sensor.randomised(draw, self._sensor_spread)

    @property
    def sensor(self) -> SensorModel | None:
        """The sensor model this seed's images go through (None: the clean render)."""
        return self._sensor

    # ------------------------------------------------------------------ culling
    def _setup_culling(self) -> None:
        """Prepare rendering: TinyRenderer skips fully transparent shapes and otherwise
        pays for every visual shape in every face, so before each robot's render the
        pucks (white bodies and their dot bodies) it cannot see are made transparent.
        The floor is white like the renderer's background and is left out of every render."""
        import pybullet as p

        ids = self.world.body_ids()
        cid = self.world.client_id
        self._rgba: dict[int, list[float]] = {}
        parts = [b for pair in ids.robot_parts for b in pair]
        for b in (*ids.pucks, *ids.dots, *ids.robots, *parts):
            self._rgba[b] = list(p.getVisualShapeData(b, physicsClientId=cid)[0][7])
        p.changeVisualShape(ids.floor, -1, rgbaColor=[1.0, 1.0, 1.0, 0.0], physicsClientId=cid)
        self._visible = np.ones(len(ids.pucks), bool)
        self._robot_visible = np.ones(len(ids.robots), bool)
        self._reach = self.view.reach_m() + 0.12

    def _set_visible(self, k: int, on: bool) -> None:
        ids = self.world.body_ids()
        self._show((ids.pucks[k], ids.dots[k]), on)

    def _show(self, bodies: tuple[int, ...], on: bool) -> None:
        import pybullet as p

        cid = self.world.client_id
        for b in bodies:
            rgba = self._rgba[b]
            p.changeVisualShape(
                b, -1, rgbaColor=[*rgba[:3], rgba[3] if on else 0.0], physicsClientId=cid
            )

    def _cull_for(self, r: int, poses: np.ndarray) -> None:
        """Show exactly the pucks that robot ``r`` could see (within reach, not behind it)."""
        x, y, th = poses[r]
        c, s = math.cos(th), math.sin(th)
        pucks = self.world.puck_positions_m()
        dx, dy = pucks[:, 0] - x, pucks[:, 1] - y
        fwd = c * dx + s * dy
        want = (np.hypot(dx, dy) < self._reach) & (fwd > -0.1)
        for k in np.flatnonzero(want != self._visible).tolist():
            self._set_visible(k, bool(want[k]))
        self._visible = want
        ids = self.world.body_ids()
        rdx, rdy = poses[:, 0] - x, poses[:, 1] - y
        rwant = (np.hypot(rdx, rdy) < self._reach + 0.15) & (c * rdx + s * rdy > -0.2)
        rwant[r] = True
        for j in np.flatnonzero(rwant != self._robot_visible).tolist():
            self._show((ids.robots[j], *ids.robot_parts[j]), bool(rwant[j]))
        self._robot_visible = rwant
