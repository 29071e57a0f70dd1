"""Where robots and pucks start, and random free spots for moving them later.

Placement follows REFERENCE section 1 with these changes, all for physical
validity:

- robots are placed first and pucks are kept clear of them (the original's
  bug 7), including out of the grippers' pockets;
- besides its origin being at least :data:`ROBOT_WALL_CLEARANCE_M` from the
  wall, a robot's whole outline must lie inside the arena (the original
  could start a robot's tail inside the wall);
- robots keep the original's :data:`ROBOT_SPACING_M` if
  :data:`ROBOT_SPACING_TRIES` tries allow it; after that the spacing is
  relaxed to non-overlapping outlines, instead of keeping an overlapping
  last try;
- all placement distances get a :data:`PLACEMENT_MARGIN_M` margin, so that
  nothing starts in contact;
- more robots than one-by-one placement can be relied on to fit (the
  authors ran 64 in the standard arena) are drawn anywhere, as the original
  draws them once its spacing tries run out, and then pushed apart until
  none overlaps (:mod:`platforms.pybullet_sim.separation`), instead of being
  left overlapping for the physics to push apart.

Candidates are drawn uniformly from the arena's bounding square in batches
and the first that fits is taken, so a seed gives the same placement every
time.  Before drawing, :func:`check_capacity` refuses counts that a random
placement could not be relied on to fit.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence

import numpy as np

from platforms.pybullet_sim.arena import Arena
from platforms.pybullet_sim.robot import (
    BOUND_CENTRE,
    BOUND_RADIUS_M,
    FOOTPRINT_AREA_M2,
    FOOTPRINT_PERIMETER_M,
    OUTLINE_VERTICES,
    polygon_area,
    robot_clearance,
    rotate,
)
from platforms.pybullet_sim.separation import (
    CONVEX_OUTLINE,
    outline_penetrations,
    separate_robots,
)
from visionmap.geometry import PUCK_RADIUS_M

__all__ = [
    "PLACEMENT_MARGIN_M",
    "PUCK_SPACING_M",
    "ROBOT_SPACING_M",
    "ROBOT_WALL_CLEARANCE_M",
    "check_capacity",
    "free_puck_spot",
    "free_robot_pose",
    "place_pucks",
    "place_robots",
    "puck_sides",
    "pucks_per_colour",
    "robot_outline_inside",
]

# Reports go out under the physics world's logger name, which users see in log
# lines and by which tools and benches filter them.
logger = logging.getLogger("platforms.pybullet_sim.physics")

PUCK_SPACING_M = 2.0 * PUCK_RADIUS_M
"""Minimum distance between puck centres at placement (touching is allowed)."""
PLACEMENT_MARGIN_M = 0.002
"""Extra clearance on every placement distance, so that nothing starts in contact."""
ROBOT_WALL_CLEARANCE_M = 0.11
"""Minimum distance of a robot-frame origin from the wall at placement."""
ROBOT_SPACING_M = 0.44
"""Preferred minimum distance between robot-frame origins at placement."""
ROBOT_SPACING_TRIES = 1000
"""Tries to meet :data:`ROBOT_SPACING_M` before it is dropped, as in the original."""
MAX_PLACEMENT_TRIES = 200_000
"""Candidate positions drawn for one body before placement gives up."""
PACKING_FRACTION = 0.35
"""Largest share of the free area that random placement is asked to fill."""
CROWDED_FRACTION = 0.5
"""Largest share of the arena's area that crowded robots' convex outlines may
cover (64 robots in the standard arena cover 42 %)."""
MAX_ARENA_SCALE = 16.0
"""The largest arena scale that placement suggests (the config's limit)."""


def pucks_per_colour(n_pucks: int, n_colours: int) -> tuple[int, ...]:
    """Return how many pucks of each colour a world of ``n_pucks`` pucks holds.

    Each colour gets ``n_pucks // n_colours`` pucks, as in the original.  The
    remainder, which the original dropped, goes one each to colours 0, 1, ...,
    so that the world holds exactly ``n_pucks`` pucks.

    Examples
    --------
    >>> pucks_per_colour(40, 2)
    (20, 20)
    >>> pucks_per_colour(10, 3)
    (4, 3, 3)
    """
    if n_colours < 1:
        raise ValueError(f"n_colours must be >= 1, got {n_colours}")
    if n_pucks < 0:
        raise ValueError(f"n_pucks must be >= 0, got {n_pucks}")
    base, extra = divmod(n_pucks, n_colours)
    return tuple(base + (1 if k < extra else 0) for k in range(n_colours))


def puck_sides(colours: Sequence[int], *, modified_puck_placement: bool) -> tuple[int, ...]:
    """Half of the arena (-1: x < 0, 1: x > 0, 0: any) where each puck is placed.

    With ``modified_puck_placement`` (the original's ``modifiedPuckPlacement``)
    colour 0 goes in ``x < 0`` and all other colours in ``x > 0``.
    """
    if not modified_puck_placement:
        return (0,) * len(colours)
    return tuple(-1 if colour == 0 else 1 for colour in colours)


# --------------------------------------------------------------------------- #
# Capacity
# --------------------------------------------------------------------------- #
def _puck_capacity(arena: Arena, n_robots: int, area_share: float) -> int:
    """Conservative number of pucks that random placement fits in a share of the arena."""
    inset = PUCK_RADIUS_M + PLACEMENT_MARGIN_M
    area = area_share * arena.shrunk_area_m2(inset)
    grow = PUCK_RADIUS_M + PLACEMENT_MARGIN_M
    robot_area = FOOTPRINT_AREA_M2 + FOOTPRINT_PERIMETER_M * grow + math.pi * grow**2
    blocked = n_robots * robot_area
    if n_robots > _robot_capacity(arena) and area > 0.0:
        # Crowded robots' grown outlines overlap each other: count the share of
        # the area that independent shapes of this total area would cover.
        blocked = area * (1.0 - math.exp(-blocked / area))
    area -= blocked
    per_puck = math.pi * (PUCK_RADIUS_M + PLACEMENT_MARGIN_M / 2.0) ** 2
    return max(int(PACKING_FRACTION * area / per_puck), 0)


def _robot_capacity(arena: Arena) -> int:
    """Conservative number of robots that one-by-one random placement fits in the arena."""
    inset = BOUND_RADIUS_M + PLACEMENT_MARGIN_M
    if arena.half_width_m <= inset:
        return 0
    area = arena.shrunk_area_m2(inset)
    per_robot = math.pi * (BOUND_RADIUS_M + PLACEMENT_MARGIN_M / 2.0) ** 2
    return int(PACKING_FRACTION * area / per_robot)


def _crowded_robot_capacity(arena: Arena) -> int:
    """Number of robots that crowded placement (drawn, then pushed apart) fits."""
    if arena.half_width_m <= ROBOT_WALL_CLEARANCE_M + BOUND_RADIUS_M:
        return _robot_capacity(arena)
    fit = int(CROWDED_FRACTION * arena.shrunk_area_m2(0.0) / polygon_area(CONVEX_OUTLINE))
    return max(fit, _robot_capacity(arena))


def smallest_fitting_scale(fits, scale: float) -> float | None:
    """The smallest arena scale above ``scale``, in steps of 0.05, for which
    ``fits(Arena.scaled(s))`` holds, up to :data:`MAX_ARENA_SCALE` (None beyond)."""
    s = math.floor(scale * 20.0) / 20.0
    while s < MAX_ARENA_SCALE:
        s = round(s + 0.05, 2)
        if fits(Arena.scaled(s)):
            return s
    return None


def _scale_hint(fits, scale: float) -> str:
    got = smallest_fitting_scale(fits, scale)
    if got is None:
        return f"no arena up to arena_scale={MAX_ARENA_SCALE:g} fits them"
    return f"the smallest arena that fits is arena_scale={got:g}"


def check_capacity(
    arena: Arena,
    *,
    n_robots: int,
    colour_counts: Sequence[int],
    modified_puck_placement: bool,
    arena_scale: float,
) -> None:
    """Raise ValueError if random placement cannot be relied on to fit these bodies.

    Parameters
    ----------
    arena : Arena
        The arena.
    n_robots : int
        Number of robots.
    colour_counts : sequence of int
        Number of pucks of each colour (:func:`pucks_per_colour`).
    modified_puck_placement : bool
        Whether colour 0 goes in ``x < 0`` and the other colours in ``x > 0``.
    arena_scale : float
        The arena's scale, for the messages.
    """
    if n_robots > 0:
        fit = _crowded_robot_capacity(arena)
        if n_robots > fit:
            hint = _scale_hint(lambda a: _crowded_robot_capacity(a) >= n_robots, arena_scale)
            raise ValueError(
                f"n_robots={n_robots} is too many to place in an arena of "
                f"arena_scale={arena_scale:g}: at most {fit} robots fit; {hint}"
            )
    n_pucks = sum(colour_counts)
    if n_pucks == 0:
        return
    if modified_puck_placement:
        left = colour_counts[0]
        right = n_pucks - left
        fit = _puck_capacity(arena, n_robots, 0.5)
        if max(left, right) > fit:
            side = "x < 0 (colour 0)" if left >= right else "x > 0 (colours 1 and up)"
            hint = _scale_hint(
                lambda a: _puck_capacity(a, n_robots, 0.5) >= max(left, right), arena_scale
            )
            raise ValueError(
                f"n_pucks={n_pucks} is too many to place with "
                f"modified_puck_placement: {max(left, right)} pucks go in {side}, where at "
                f"most {fit} fit with arena_scale={arena_scale:g} and n_robots={n_robots}; "
                f"{hint}"
            )
    else:
        fit = _puck_capacity(arena, n_robots, 1.0)
        if n_pucks > fit:
            hint = _scale_hint(lambda a: _puck_capacity(a, n_robots, 1.0) >= n_pucks, arena_scale)
            raise ValueError(
                f"n_pucks={n_pucks} is too many to place: at most {fit} pucks fit "
                f"in an arena of arena_scale={arena_scale:g} with n_robots={n_robots}; {hint}"
            )


# --------------------------------------------------------------------------- #
# Candidate tests
# --------------------------------------------------------------------------- #
def _uniform_points(rng: np.random.Generator, arena: Arena, n: int, x_side: int = 0) -> np.ndarray:
    """``n`` points uniform in the arena's bounding square, or in its half ``x_side``."""
    h = arena.half_width_m
    x_lo, x_hi = {0: (-h, h), -1: (-h, 0.0), 1: (0.0, h)}[x_side]
    return np.column_stack([rng.uniform(x_lo, x_hi, n), rng.uniform(-h, h, n)])


def robot_outline_inside(arena: Arena, poses: np.ndarray) -> np.ndarray:
    """True for poses ``(M, 3)`` whose whole robot outline is inside the arena."""
    verts = poses[:, None, :2] + rotate(OUTLINE_VERTICES[None], poses[:, None, 2])
    sdf = arena.sdf(verts.reshape(-1, 2)).reshape(len(poses), -1)
    return np.all(sdf <= -PLACEMENT_MARGIN_M, axis=1)


def _robot_spots_ok(
    arena: Arena, cand: np.ndarray, placed: np.ndarray, *, spaced: bool
) -> np.ndarray:
    """True for candidate poses clear of the wall and of the robots ``placed``."""
    ok = (arena.sdf(cand[:, :2]) <= -ROBOT_WALL_CLEARANCE_M) & robot_outline_inside(arena, cand)
    if placed.shape[0]:
        cb = cand[:, :2] + rotate(BOUND_CENTRE, cand[:, 2])
        pb = placed[:, :2] + rotate(BOUND_CENTRE, placed[:, 2])
        d = np.hypot(*np.moveaxis(cb[:, None, :] - pb[None, :, :], -1, 0))
        ok &= np.all(d >= 2.0 * BOUND_RADIUS_M + PLACEMENT_MARGIN_M, axis=1)
        if spaced:
            d0 = np.hypot(*np.moveaxis(cand[:, None, :2] - placed[None, :, :2], -1, 0))
            ok &= np.all(d0 >= ROBOT_SPACING_M, axis=1)
    return ok


def _outline_spots_ok(arena: Arena, cand: np.ndarray, placed: np.ndarray) -> np.ndarray:
    """True for candidate poses clear of the wall whose convex outlines keep
    :data:`PLACEMENT_MARGIN_M` from those of the robots ``placed``."""
    ok = (arena.sdf(cand[:, :2]) <= -ROBOT_WALL_CLEARANCE_M) & robot_outline_inside(arena, cand)
    if not (ok.any() and placed.shape[0]):
        return ok
    both = np.vstack([cand, placed])
    m = len(cand)
    pairs = np.stack(np.meshgrid(np.arange(m), m + np.arange(len(placed)), indexing="ij"), -1)
    depth, _ = outline_penetrations(both, pairs.reshape(-1, 2))
    return ok & (depth.reshape(m, -1) <= -PLACEMENT_MARGIN_M).all(axis=1)


def _puck_spots_ok(
    arena: Arena, cand: np.ndarray, pucks: np.ndarray, robot_poses: np.ndarray
) -> np.ndarray:
    """True for candidate puck centres clear of the wall, the ``pucks`` and the robots."""
    ok = arena.sdf(cand) <= -(PUCK_RADIUS_M + PLACEMENT_MARGIN_M)
    if pucks.shape[0]:
        dx = cand[:, None, 0] - pucks[None, :, 0]
        dy = cand[:, None, 1] - pucks[None, :, 1]
        ok &= np.all(dx * dx + dy * dy >= (PUCK_SPACING_M + PLACEMENT_MARGIN_M) ** 2, axis=1)
    return ok & (robot_clearance(cand, robot_poses) >= PUCK_RADIUS_M + PLACEMENT_MARGIN_M)


# --------------------------------------------------------------------------- #
# Placing
# --------------------------------------------------------------------------- #
def place_robots(
    rng: np.random.Generator, arena: Arena, n_robots: int, *, arena_scale: float
) -> np.ndarray:
    """Camera poses ``(n_robots, 3)`` of robots placed one after another at random.

    More robots than one-by-one placement can be relied on to fit are placed
    crowded (:func:`_place_crowded`).  Raises ValueError naming ``n_robots``
    (and ``arena_scale``) if some robot finds no place.
    """
    if n_robots > _robot_capacity(arena):
        return _place_crowded(rng, arena, n_robots, arena_scale=arena_scale)
    placed = np.zeros((0, 3))
    batch = 64
    for k in range(n_robots):
        tries = 0
        chosen = None
        spaced = True
        while tries < MAX_PLACEMENT_TRIES:
            cand = np.column_stack(
                [_uniform_points(rng, arena, batch), rng.uniform(0.0, 2.0 * math.pi, batch)]
            )
            spaced = tries < ROBOT_SPACING_TRIES
            if spaced:
                cand = cand[: ROBOT_SPACING_TRIES - tries]
            ok = _robot_spots_ok(arena, cand, placed, spaced=spaced)
            tries += len(cand)
            if np.any(ok):
                chosen = cand[int(np.argmax(ok))]
                break
        if chosen is None:
            raise ValueError(
                f"could not place robot {k} of n_robots={n_robots} in an arena of "
                f"arena_scale={arena_scale:g} after {MAX_PLACEMENT_TRIES} tries; "
                f"use fewer robots or a larger arena"
            )
        if not spaced:
            logger.info(
                "robot %d placed closer than %.2f m to another robot after %d tries",
                k,
                ROBOT_SPACING_M,
                ROBOT_SPACING_TRIES,
            )
        placed = np.vstack([placed, chosen])
    return placed


def _place_crowded(
    rng: np.random.Generator, arena: Arena, n_robots: int, *, arena_scale: float
) -> np.ndarray:
    """Camera poses ``(n_robots, 3)``: origins and headings drawn uniformly, each
    inside the wall as the original requires, but not apart from each other; then
    pushed apart until no two outlines overlap
    (:func:`platforms.pybullet_sim.separation.separate_robots`)."""
    drawn = np.zeros((0, 3))
    for _ in range(MAX_PLACEMENT_TRIES // 256):
        cand = np.column_stack(
            [_uniform_points(rng, arena, 256), rng.uniform(0.0, 2.0 * math.pi, 256)]
        )
        ok = (arena.sdf(cand[:, :2]) <= -ROBOT_WALL_CLEARANCE_M) & robot_outline_inside(arena, cand)
        drawn = np.vstack([drawn, cand[ok]])
        if len(drawn) >= n_robots:
            break
    placed = separate_robots(
        drawn[:n_robots],
        arena,
        margin_m=PLACEMENT_MARGIN_M,
        origin_clearance_m=ROBOT_WALL_CLEARANCE_M,
    )
    if len(drawn) < n_robots or placed is None:
        raise ValueError(
            f"could not push n_robots={n_robots} apart in an arena of "
            f"arena_scale={arena_scale:g}; use fewer robots or a larger arena"
        )
    logger.info("%d robots drawn without spacing and pushed apart", n_robots)
    return placed


def free_puck_spot(
    rng: np.random.Generator,
    arena: Arena,
    pucks: np.ndarray,
    robot_poses: np.ndarray,
    x_side: int = 0,
) -> np.ndarray | None:
    """A uniform random spot where a puck touches nothing, or None if none was found.

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of the candidates.
    arena : Arena
        The arena.
    pucks : (M, 2) float
        Centres of the pucks to keep clear of.
    robot_poses : (R, 3) float
        Camera poses of the robots to keep clear of, pockets included.
    x_side : int
        -1 for ``x < 0``, 1 for ``x > 0``, 0 anywhere (see :func:`puck_sides`).
    """
    batch = 128
    for _ in range(MAX_PLACEMENT_TRIES // batch):
        cand = _uniform_points(rng, arena, batch, x_side)
        ok = _puck_spots_ok(arena, cand, pucks, robot_poses)
        if np.any(ok):
            return cand[int(np.argmax(ok))]
    return None


def place_pucks(
    rng: np.random.Generator,
    arena: Arena,
    robot_poses: np.ndarray,
    sides: Sequence[int],
    *,
    arena_scale: float,
) -> np.ndarray:
    """Centres ``(len(sides), 2)`` of pucks placed one after another at random.

    Puck ``k`` goes in the half ``sides[k]`` of the arena (:func:`puck_sides`),
    clear of the walls, the robots at ``robot_poses`` and the pucks before it.
    Raises ValueError naming ``n_pucks`` (and ``arena_scale``) if some puck
    finds no place.
    """
    n_pucks = len(sides)
    placed = np.zeros((n_pucks, 2))
    for k in range(n_pucks):
        spot = free_puck_spot(rng, arena, placed[:k], robot_poses, sides[k])
        if spot is None:
            raise ValueError(
                f"could not place puck {k} of n_pucks={n_pucks} in an arena of "
                f"arena_scale={arena_scale:g} with n_robots={len(robot_poses)}; "
                f"use fewer pucks or a larger arena"
            )
        placed[k] = spot
    return placed


def free_robot_pose(
    rng: np.random.Generator, arena: Arena, k: int, poses: np.ndarray, pucks: np.ndarray
) -> np.ndarray:
    """A random pose for robot ``k``, keeping its heading, clear of walls, robots and pucks.

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of the candidates.
    arena : Arena
        The arena.
    k : int
        The robot to move.
    poses : (R, 3) float
        Camera poses of all robots (row ``k`` gives the heading to keep).
    pucks : (N, 2) float
        Centres of the pucks to keep clear of.

    Raises RuntimeError if no spot was found.
    """
    others = np.delete(poses, k, axis=0)
    batch = 64
    for _ in range(MAX_PLACEMENT_TRIES // batch):
        cand = np.column_stack([_uniform_points(rng, arena, batch), np.full(batch, poses[k, 2])])
        ok = _robot_spots_ok(arena, cand, others, spaced=False)
        if not ok.any():
            # A crowded arena has few spots clear of every bounding circle: test the
            # outlines themselves.
            ok = _outline_spots_ok(arena, cand, others)
        for c in np.flatnonzero(ok).tolist():
            clear = robot_clearance(pucks, cand[c][None]).min() if len(pucks) else np.inf
            if clear >= PUCK_RADIUS_M + PLACEMENT_MARGIN_M:
                return cand[c]
    raise RuntimeError(f"no free spot found for robot {k}: the arena is too full")
