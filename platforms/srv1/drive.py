"""From a behaviour's command to an SRV-1 drive: two track speeds for a short timed run.

The paper's control software uploaded, every control step, "a movement
command to be executed for 75 ms" (section 3.1).  :class:`DriveMapping`
makes that command from a behaviour's ``Command(forward, turn_rad)`` in
three steps, every constant a setting of the platform's YAML (``drive:``):

1. the simulator's motion law (REFERENCE section 1) gives the speed and the
   turn rate the behaviour asks for::

       v = max_speed_m_s * forward * clip((pi/4 - |turn|) / (pi/4), 0.25, 1)
       w = max_turn_rate_rad_s * clip(4 turn / pi, -1, 1)

2. a differential drive turns them into track speeds, ``v -+ w * track_m / 2``
   (left, right);
3. ``100 / speed_at_100_m_s`` turns metres per second into the firmware's
   -100..100.  Where a track would exceed 100, both are scaled down
   together, which keeps the curvature.

The run lasts ``run_s`` (75 ms by default; the firmware counts 10 ms units).
The defaults make full forward drive both tracks at 100; measure your robots'
``speed_at_100_m_s`` and ``track_m`` (``docs/hardware.md``) so that the
commanded speeds are the real ones.

:meth:`DriveMapping.velocities` and :func:`command_for_velocities` go back
the other way, for the emulator.

Examples
--------
>>> from behaviours.contract import Command
>>> m = DriveMapping()
>>> m.wheel_speeds(Command(forward=1.0, turn_rad=0.0))
(100.0, 100.0)
>>> left, right = m.wheel_speeds(Command(forward=0.0, turn_rad=math.pi / 4))
>>> round(left, 1), round(right, 1)
(-36.3, 36.3)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pydantic import Field
from pydantic.fields import FieldInfo

from behaviours.contract import Command
from visionmap.schema import check_range

QUARTER_TURN_RAD = math.pi / 4.0

DRIVE_RANGES: dict[str, FieldInfo] = {
    "run_s": Field(ge=0.01, le=2.55),  # the firmware counts 1..255 units of 10 ms
    "max_speed_m_s": Field(gt=0),
    "max_turn_rate_rad_s": Field(gt=0),
    "track_m": Field(gt=0),
    "speed_at_100_m_s": Field(gt=0),
}
"""The range of each :class:`DriveMapping` setting, which it checks and the platform's and
the emulator's YAML schemas (``drive:``) state."""


@dataclass(frozen=True)
class DriveMapping:
    """How a :class:`~behaviours.contract.Command` becomes track speeds; see the module docstring.

    Attributes
    ----------
    run_s : float
        Duration of each step's run, in [0.01, 2.55] s (each setting's range is
        in ``DRIVE_RANGES``; the others are > 0).
    max_speed_m_s : float
        Speed asked for by ``forward = 1`` (the simulator's 0.201 m/s).
    max_turn_rate_rad_s : float
        Turn rate asked for by ``|turn_rad| >= pi/4`` (the simulator's 1.46 rad/s).
    track_m : float
        Effective distance between the tracks (skid steering makes it more
        than the geometric one).
    speed_at_100_m_s : float
        A track's speed at the firmware's 100.
    """

    run_s: float = 0.075
    max_speed_m_s: float = 0.201
    max_turn_rate_rad_s: float = 1.46
    track_m: float = 0.10
    speed_at_100_m_s: float = 0.201

    def __post_init__(self) -> None:
        for name, bounds in DRIVE_RANGES.items():
            check_range(name, getattr(self, name), bounds)

    def body_velocities(self, command: Command) -> tuple[float, float]:
        """The speed (m/s) and turn rate (rad/s) ``command`` asks for (step 1)."""
        if not isinstance(command, Command):
            raise TypeError(f"command must be a Command, got {type(command).__name__}")
        turn = command.turn_rad
        slow = min(max((QUARTER_TURN_RAD - abs(turn)) / QUARTER_TURN_RAD, 0.25), 1.0)
        rate = min(max(turn / QUARTER_TURN_RAD, -1.0), 1.0)
        return self.max_speed_m_s * command.forward * slow, self.max_turn_rate_rad_s * rate

    def wheel_speeds(self, command: Command) -> tuple[float, float]:
        """``(left, right)`` firmware speeds in -100..100 for ``command`` (steps 1-3)."""
        v, w = self.body_velocities(command)
        half = 0.5 * w * self.track_m
        k = 100.0 / self.speed_at_100_m_s
        left, right = (v - half) * k, (v + half) * k
        big = max(abs(left), abs(right))
        if big > 100.0:
            left, right = left * 100.0 / big, right * 100.0 / big
        left, right = min(max(left, -100.0), 100.0), min(max(right, -100.0), 100.0)
        return left + 0.0, right + 0.0  # no -0.0

    def velocities(self, left: float, right: float) -> tuple[float, float]:
        """The speed (m/s) and turn rate (rad/s) of tracks driven at ``left`` and ``right``."""
        k = self.speed_at_100_m_s / 100.0
        return 0.5 * (left + right) * k, (right - left) * k / self.track_m


def command_for_velocities(
    speed_m_s: float,
    turn_rate_rad_s: float,
    *,
    max_speed_m_s: float = 0.201,
    max_turn_rate_rad_s: float = 1.46,
) -> tuple[float, float]:
    """The ``(forward, turn_rad)`` whose motion law comes closest to a speed and a turn rate.

    The inverse of :meth:`DriveMapping.body_velocities` where the law can
    reach the speeds; otherwise the turn rate is met and the speed clipped.

    Examples
    --------
    >>> m = DriveMapping()
    >>> v, w = m.body_velocities(Command(forward=0.5, turn_rad=0.3))
    >>> f, t = command_for_velocities(v, w)
    >>> round(f, 9), round(t, 9)
    (0.5, 0.3)
    """
    rate = min(max(turn_rate_rad_s / max_turn_rate_rad_s, -1.0), 1.0)
    turn = rate * QUARTER_TURN_RAD
    slow = min(max((QUARTER_TURN_RAD - abs(turn)) / QUARTER_TURN_RAD, 0.25), 1.0)
    forward = min(max(speed_m_s / (max_speed_m_s * slow), -1.0), 1.0)
    return forward + 0.0, turn + 0.0


__all__ = ["DRIVE_RANGES", "DriveMapping", "command_for_velocities"]
