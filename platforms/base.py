"""The platform contract: what the trial loop needs from every platform.

A platform hides its device (the simulator, or real robots with an overhead
camera) behind :class:`Platform`.  The trial loop, the sweeps and the learning
environments use nothing else, so any platform that meets this contract runs
every trial.

What only some platforms can do is a separate, small capability that callers
check for with ``isinstance``:

* :class:`Disturbances`: move pucks on purpose (cluster shift and random
  reinsertion, REFERENCE section 6);
* :class:`FaultCounting`: count the invariant faults the platform found and
  corrected (escaped, flipped and overlapping pucks).

A platform class is registered by name (``platforms.PLATFORMS``) and built from
a :class:`WorldSpec` and its own keyword parameters by its ``from_spec``
classmethod; ``check_spec`` validates both without building anything, so
that a config is refused before any output is written.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from behaviours.contract import Command, Observation


@dataclass(frozen=True)
class WorldSpec:
    """What a trial asks of a platform's world, whatever the platform.

    Attributes
    ----------
    n_robots, n_pucks, n_colours : int
    arena_scale : float
        The arena's width is ``visionmap.geometry.ARENA_WIDTH_M`` times this.
    seed : int
        Decides the initial placement (on platforms that place things).
    camera : mapping
        The trial config's ``camera`` section (``type``, ``view``,
        ``max_range_m``, ``face_px``).  Each platform checks the settings it
        understands in ``check_spec``.
    modified_puck_placement : bool
        Colour 0 in x < 0, the others in x > 0 (an option of the original).
    """

    n_robots: int = 4
    n_pucks: int = 40
    n_colours: int = 2
    arena_scale: float = 1.0
    seed: int = 0
    camera: Mapping[str, Any] = field(default_factory=dict)
    modified_puck_placement: bool = False


@dataclass(frozen=True, eq=False)
class WorldState:
    """The world as the trial loop sees it (never given to behaviours).

    Attributes
    ----------
    puck_xy_m : (N, 2) float64
        Arena frame.
    puck_colour : (N,) int
        Colour index of each puck.
    robot_poses : (R, 3) float64
        ``(x, y, theta)`` of each robot-frame origin, arena frame.
    carrying : (R,) bool
        Whether each robot's perception reports a carried puck (at the last observation).
    step : int
    """

    puck_xy_m: np.ndarray
    puck_colour: np.ndarray
    robot_poses: np.ndarray
    carrying: np.ndarray
    step: int


def replayable(platform_cls: type) -> bool:
    """Whether a trial on this platform class replays the same from the same seed.

    A simulator does; real robots do not.  Only a replayable trial can be
    resumed (the trial loop replays it up to where it stopped)."""
    return bool(getattr(platform_cls, "replayable", True))


@runtime_checkable
class Platform(Protocol):
    """A world of robots that can be observed and driven, one control step at a time.

    A platform is a context manager; ``close()`` releases its device or simulator.

    Attributes
    ----------
    n_robots : int
    colours : tuple of str
        Puck colour names, by colour index.
    arena_half_width_m, arena_corner_radius_m : float
        The rounded-square arena, centred at the arena origin.
    timings : dict of str to float
        Seconds spent so far in each part of the platform's work (for
        reports; any keys).

    A platform class may set ``replayable = False`` (see :func:`replayable`):
    the same commands do not give the same world again (real robots), so a
    trial on it cannot be resumed by replaying it.
    """

    n_robots: int
    colours: tuple[str, ...]
    arena_half_width_m: float
    arena_corner_radius_m: float
    timings: dict[str, float]

    @classmethod
    def check_spec(cls, spec: WorldSpec, params: Mapping[str, Any]) -> None:
        """Raise ``ValueError`` if this platform cannot be built from ``spec`` and ``params``.

        Messages start with the config path of the setting (``camera.face_px: ...``,
        ``platform.params.calibration: ...``)."""

    @classmethod
    def from_spec(cls, spec: WorldSpec, **params: Any) -> Platform:
        """Build the platform for ``spec``, with this platform's own ``params``."""

    def reset(self, seed: int) -> None:
        """Start a new trial from the state that ``seed`` determines."""

    def observe(self, robot_id: int) -> Observation:
        """Return robot ``robot_id``'s observation of this step."""

    def observe_all(self) -> list[Observation]:
        """Every robot's observation of this step, by robot id."""

    def act(self, robot_id: int, command: Command) -> None:
        """Set the command that robot ``robot_id`` executes during the next step."""

    def step(self) -> None:
        """Advance the world by one control step (0.214 s)."""

    def world_state(self) -> WorldState:
        """Where every puck and robot is: for metrics and pictures, never for behaviours.

        The simulator always knows; a real arena sees it through its overhead camera."""

    def colour_rgb(self) -> list[tuple[float, float, float]]:
        """Display colour (0-1 RGB) of each puck colour, by colour index."""

    def close(self) -> None:
        """Release all resources; the platform cannot be used afterwards."""

    def __enter__(self) -> Platform: ...

    def __exit__(self, *exc: object) -> None: ...


@runtime_checkable
class Disturbances(Protocol):
    """The capability to move pucks on purpose (REFERENCE section 6)."""

    def shift_pucks(self, distance_m: float, rng: np.random.Generator) -> None:
        """Move every puck ``distance_m`` along ``-(sum of positions) / |sum|``; pucks that
        land outside the arena or on a robot are placed randomly instead."""

    def reinsert_pucks(self, rng: np.random.Generator) -> None:
        """Re-place every puck uniformly at random."""


@runtime_checkable
class FaultCounting(Protocol):
    """The capability to count the invariant faults found (and corrected) so far."""

    def fault_counts(self) -> dict[str, int]:
        """Counts by kind, in a fixed order (the simulator: escapes, flips, overlaps)."""


__all__ = ["Disturbances", "FaultCounting", "Platform", "WorldSpec", "WorldState"]
