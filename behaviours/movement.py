"""Movement primitives shared by the sorting behaviours (REFERENCE section 4).

Everything here is pure: randomness comes from a ``numpy.random.Generator``
that the caller passes in, never from a global generator.  Ground points are
metres in the robot frame (x forward, y left, origin at the camera).

Turning-circle geometry (REFERENCE section 8, bug 5)
----------------------------------------------------
The original uses two different turning circles.  ``LocalMap.isReachable``
centres them at ``(0, +-12.5)`` cm while ``VFHPlus``'s masks centre them at
``(-6.5, +-12.5)`` cm, and both carry the comment "camera lies 6.5 cm forward
of the robot's centre".  We use the evident intent, ``x = -6.5`` cm, in both
places: :data:`TURN_CENTRE_X_M` is the single default for :func:`is_reachable`
and for :class:`behaviours.vfh.VFHParams`.  Pass ``centre_x_m=0.0`` to
:func:`is_reachable` to reproduce the original filter exactly.
"""

from __future__ import annotations

import math

import numpy as np

from behaviours.contract import Command

TURN_RADIUS_M = 0.125
"""Approximate turning radius of the SRV-1 (12.5 cm): the circles' radius and |y| centre."""
TURN_CENTRE_X_M = -0.065
"""x of both turning-circle centres: the robot's centre, 6.5 cm behind the camera (bug 5)."""
WANDER_SIGMA_RAD = 0.5
"""Standard deviation of the wander target angle (original ``ST_DEV``)."""
TURN_MIN_STEPS = 5
"""Shortest TURN, control steps."""
TURN_EXTRA_STEPS = 5
"""TURN lasts ``TURN_MIN_STEPS + U{0..TURN_EXTRA_STEPS}`` control steps."""

PUSH = Command(1.0, 0.0)
"""Drive straight ahead at full speed (PUSH / DE_PUSH, BHD's FORWARD)."""
BACKUP = Command(-1.0, 0.0)
"""Reverse straight at full speed (BACKUP / DE_BACKUP)."""


def wander_angle(rng: np.random.Generator, *, sigma_rad: float = WANDER_SIGMA_RAD) -> float:
    """Draw a wander target angle ``theta ~ N(0, sigma_rad**2)``, radians.

    The original draws a fresh angle every control step and hands it to VFH+ as
    the target direction.

    Parameters
    ----------
    rng : numpy.random.Generator
        The robot's generator; exactly one normal variate is drawn.
    sigma_rad : float
        Standard deviation, radians, >= 0 (default 0.5).

    Returns
    -------
    float
        Target angle relative to the current heading, radians, CCW positive.

    Examples
    --------
    >>> a = wander_angle(np.random.default_rng(0))
    >>> a == wander_angle(np.random.default_rng(0))
    True
    """
    if not (sigma_rad >= 0.0 and math.isfinite(sigma_rad)):
        raise ValueError(f"sigma_rad must be finite and >= 0, got {sigma_rad}")
    return float(rng.normal(0.0, sigma_rad))


def approach_command(target_xy_m: tuple[float, float] | np.ndarray) -> Command:
    """Steer straight at a target with no obstacle avoidance: ``(1, atan2(y, x))``.

    Parameters
    ----------
    target_xy_m : (2,) float
        Target position in the robot frame, metres.

    Returns
    -------
    Command
        Full forward drive and the bearing of the target as the desired turn.

    Examples
    --------
    >>> approach_command((0.1, 0.1))
    Command(forward=1.0, turn_rad=0.7853981633974483)
    """
    plain = _plain_point(target_xy_m)
    if plain is not None and math.isfinite(plain[0]) and math.isfinite(plain[1]):
        return Command(1.0, math.atan2(plain[1], plain[0]))
    xy = np.asarray(target_xy_m, dtype=float)
    if xy.shape != (2,) or not np.all(np.isfinite(xy)):
        raise ValueError(f"target_xy_m must be a finite (x, y) pair in metres, got {target_xy_m!r}")
    return Command(1.0, math.atan2(float(xy[1]), float(xy[0])))


def _plain_point(xy_m: object) -> tuple[float, float] | None:
    """``xy_m`` itself when it is a tuple of two floats (as perception gives points), else None.

    The scalar fast path of :func:`approach_command` and :func:`is_reachable`:
    behaviours test one point at a time, several times a step, and an array of
    one point costs some 10 us of numpy calls where float arithmetic costs about
    one.  The same IEEE operations run in the same order either way
    (``tests/test_fast_paths.py`` checks both paths against each other).
    """
    if type(xy_m) is tuple and len(xy_m) == 2:
        x, y = xy_m
        if isinstance(x, float) and isinstance(y, float):
            return xy_m
    return None


def _check_side(side: int) -> int:
    if side not in (-1, 1):
        raise ValueError(f"side must be +1 (left) or -1 (right), got {side!r}")
    return int(side)


def turn_command(side: int) -> Command:
    """Turn on the spot towards ``side``: ``(0, side * pi/2)``.

    Parameters
    ----------
    side : {+1, -1}
        +1 turns left (CCW), -1 right; normally ``behaviours.vfh.freer_side(grid)``.

    Returns
    -------
    Command

    Examples
    --------
    >>> turn_command(-1)
    Command(forward=0.0, turn_rad=-1.5707963267948966)
    """
    return Command(0.0, _check_side(side) * (math.pi / 2.0))


def turn_duration_steps(
    rng: np.random.Generator,
    *,
    min_steps: int = TURN_MIN_STEPS,
    extra_steps: int = TURN_EXTRA_STEPS,
) -> int:
    """Draw the length of a TURN: ``min_steps + U{0..extra_steps}`` control steps.

    With the defaults this is 5-10 steps; at the original's full turn rate
    (17.9 degrees per step) that is the paper's random angle in [pi/2, pi].

    Parameters
    ----------
    rng : numpy.random.Generator
        One integer is drawn.
    min_steps : int
        Shortest turn, >= 0.
    extra_steps : int
        Largest random addition (inclusive), >= 0.

    Returns
    -------
    int

    Examples
    --------
    >>> 5 <= turn_duration_steps(np.random.default_rng(1)) <= 10
    True
    """
    if min_steps < 0 or extra_steps < 0:
        raise ValueError(
            f"min_steps and extra_steps must be >= 0, got {min_steps} and {extra_steps}"
        )
    return int(min_steps) + int(rng.integers(0, int(extra_steps) + 1))


def spit_out_command(rng: np.random.Generator, *, sigma_rad: float = WANDER_SIGMA_RAD) -> Command:
    """Reverse with a random turn, as CacheCons' SPIT_OUT: ``(-1, N(0, sigma_rad**2))``.

    Parameters
    ----------
    rng : numpy.random.Generator
        One normal variate is drawn.
    sigma_rad : float
        Standard deviation of the turn, radians, >= 0.

    Returns
    -------
    Command
    """
    return Command(-1.0, wander_angle(rng, sigma_rad=sigma_rad))


def is_reachable(
    xy_m: tuple[float, float] | np.ndarray,
    *,
    turn_radius_m: float = TURN_RADIUS_M,
    centre_x_m: float = TURN_CENTRE_X_M,
) -> bool | np.ndarray:
    """Test whether ground points lie outside both turning circles.

    A point is unreachable when it lies inside or on either circle of radius
    ``turn_radius_m`` centred at ``(centre_x_m, +-turn_radius_m)`` (REFERENCE
    section 3).  The original uses ``centre_x_m = 0`` here but ``-6.5`` cm in
    VFH+; we default to ``-6.5`` cm in both (module docstring, bug 5).

    Parameters
    ----------
    xy_m : (2,) or (N, 2) float
        Points in the robot frame, metres.
    turn_radius_m : float
        Circle radius and |y| of the centres, metres, > 0.
    centre_x_m : float
        x of both centres, metres.

    Returns
    -------
    bool or (N,) bool
        True where the point is reachable; a scalar bool for a single point.

    Examples
    --------
    >>> is_reachable((0.2, 0.0))
    True
    >>> is_reachable((-0.065, 0.1))
    False
    >>> is_reachable(np.array([[0.05, 0.12], [0.3, 0.0]]), centre_x_m=0.0).tolist()
    [False, True]
    """
    if not (turn_radius_m > 0.0 and math.isfinite(turn_radius_m)):
        raise ValueError(f"turn_radius_m must be finite and > 0, got {turn_radius_m}")
    if not math.isfinite(centre_x_m):
        raise ValueError(f"centre_x_m must be finite, got {centre_x_m}")
    plain = _plain_point(xy_m)
    if plain is not None:
        # The array code below for one point: min of two non-NaN floats is np.minimum,
        # and np.hypot of floats runs the same C hypot.
        dx = plain[0] - centre_x_m
        dy = min(abs(turn_radius_m - plain[1]), abs(turn_radius_m + plain[1]))
        return bool(np.hypot(dx, dy) > turn_radius_m)
    xy = np.asarray(xy_m, dtype=float)
    single = xy.shape == (2,)
    if not (single or (xy.ndim == 2 and xy.shape[1] == 2)):
        raise ValueError(f"xy_m must have shape (2,) or (N, 2), got {xy.shape}")
    pts = xy.reshape(-1, 2)
    dx = pts[:, 0] - centre_x_m
    # Distance to the nearer of the two centres (the original's min over |y -+ r|).
    dy = np.minimum(np.abs(turn_radius_m - pts[:, 1]), np.abs(turn_radius_m + pts[:, 1]))
    reachable = np.hypot(dx, dy) > turn_radius_m
    if single:
        return bool(reachable[0])
    return reachable
