"""How robots and pucks move: the control step, masses, damping and the drive law.

Robots move by the original's force and torque law (REFERENCE section 1)
under the original's damping: every physics step a force along the heading
and a yaw torque are applied, and linear and angular damping of rate
:data:`DAMPING_RATE_PER_S` act on robots and pucks alike.  The force and
torque are scaled (:func:`drive_gains`) so that the steady speeds are exactly
:func:`command_velocities`; they are reached with a first-order lag, 97.7 %
within one control step.  Because a robot's push is a finite force, a robot
jammed against pucks and walls stalls instead of squeezing them through.
"""

from __future__ import annotations

import math

__all__ = [
    "CONTROL_STEP_S",
    "DAMPING_RATE_PER_S",
    "MAX_FORWARD_SPEED_M_S",
    "MAX_TURN_RATE_RAD_S",
    "PUCK_MASS_KG",
    "ROBOT_INERTIA_KG_M2",
    "ROBOT_MASS_KG",
    "command_velocities",
    "drive_gains",
]

CONTROL_STEP_S = 0.214
"""Simulated time of one control step (one perceive-decide-act cycle), seconds."""
MAX_FORWARD_SPEED_M_S = 0.201
"""Steady speed at full forward drive (4.3 cm per control step)."""
MAX_TURN_RATE_RAD_S = 1.46
"""Steady turn rate at full turn (17.9 degrees per control step)."""
DAMPING_RATE_PER_S = -14.0 * math.log(1.0 - 10.0 / 14.0)
"""Velocity decay rate of robots and pucks (17.5/s): the original's damping 10
under the Box2D 2.1 rule is a factor 0.2857 per 1/14 s physics step."""

PUCK_MASS_KG = 0.225
"""Puck mass: the original's (Box2D density 5 per cm^2) times 1e-3."""
ROBOT_MASS_KG = 1.066
"""Robot mass: the original's, times 1e-3 as for pucks."""
ROBOT_INERTIA_KG_M2 = 4.6507e-3
"""Robot yaw inertia about its centre of mass (the original's 46507, in kg m^2)."""


def command_velocities(forward: float, turn_rad: float) -> tuple[float, float]:
    """Return the steady speed and turn rate of a movement command.

    This is the original's force and torque law (REFERENCE section 1) in terms
    of the speeds it reaches: a speed along the heading of
    ``0.201 m/s * forward * clip((pi/4 - |turn|) / (pi/4), 0.25, 1)`` and a
    turn rate of ``1.46 rad/s * clip(4 turn / pi, -1, 1)``.

    Parameters
    ----------
    forward : float
        Forward drive in [-1, 1].
    turn_rad : float
        Desired turn, radians, counter-clockwise positive.

    Returns
    -------
    speed_m_s : float
        Speed along the robot's x axis (negative when reversing).
    turn_rate_rad_s : float
        Yaw rate, counter-clockwise positive.

    Examples
    --------
    >>> command_velocities(1.0, 0.0)
    (0.201, 0.0)
    >>> speed, rate = command_velocities(1.0, math.pi / 2)
    >>> round(speed, 4), round(rate, 2)
    (0.0503, 1.46)
    """
    if not (math.isfinite(forward) and -1.0 <= forward <= 1.0):
        raise ValueError(f"forward must be in [-1, 1], got {forward}")
    if not math.isfinite(turn_rad):
        raise ValueError(f"turn_rad must be finite, got {turn_rad}")
    quarter = math.pi / 4.0
    slow = min(max((quarter - abs(turn_rad)) / quarter, 0.25), 1.0)
    rate = min(max(turn_rad / quarter, -1.0), 1.0)
    return MAX_FORWARD_SPEED_M_S * forward * slow, MAX_TURN_RATE_RAD_S * rate


def drive_gains(dt_s: float) -> tuple[float, float]:
    """Force per unit of commanded speed and torque per unit of turn rate.

    With the damping applied first in each physics step of ``dt_s`` seconds,
    ``v' = decay * v + F dt / m`` settles at ``F dt / (m (1 - decay))``, so a
    force of ``speed * force_per_speed`` holds the robot at ``speed``.

    Returns
    -------
    force_per_speed : float
        N per (m/s).
    torque_per_rate : float
        N m per (rad/s).
    """
    decay = math.exp(-DAMPING_RATE_PER_S * dt_s)
    return ROBOT_MASS_KG * (1.0 - decay) / dt_s, ROBOT_INERTIA_KG_M2 * (1.0 - decay) / dt_s
