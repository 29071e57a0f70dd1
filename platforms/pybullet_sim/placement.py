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
time.  A puck's candidates are tested only against the pucks and robots near
them (:class:`PuckSpotFinder`), which gives the same spots as testing them
against all.  Before drawing, :func:`check_capacity` refuses counts that a random
placement could not be relied on to fit.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence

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
from visionmap.geometry import ARENA_SCALE_MAX, PUCK_RADIUS_M

__all__ = [
    "PLACEMENT_MARGIN_M",
    "PUCK_SPACING_M",
    "ROBOT_SPACING_M",
    "ROBOT_WALL_CLEARANCE_M",
    "PuckSpotFinder",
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
logger = logging.getLogger(__name__)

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
LIBRARY_NAMES = {
    "n_robots": "n_robots",
    "n_pucks": "n_pucks",
    "arena_scale": "arena_scale",
    "modified_puck_placement": "modified_puck_placement",
}
"""How :func:`check_capacity`'s messages name the counts, the scale and the placement by
default: as the constructors' arguments.  A config passes its own paths (``robots.count``)."""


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
    ``fits(Arena.scaled(s))`` holds, up to ``visionmap.geometry.ARENA_SCALE_MAX`` (None
    beyond)."""
    s = math.floor(scale * 20.0) / 20.0
    while s < ARENA_SCALE_MAX:
        s = round(s + 0.05, 2)
        if fits(Arena.scaled(s)):
            return s
    return None


def _scale_hint(fits, scale: float, name: str) -> str:
    got = smallest_fitting_scale(fits, scale)
    if got is None:
        return f"no arena up to {name}={ARENA_SCALE_MAX:g} fits them"
    return f"the smallest arena that fits is {name}={got:g}"


def check_capacity(
    arena: Arena,
    *,
    n_robots: int,
    colour_counts: Sequence[int],
    modified_puck_placement: bool,
    arena_scale: float,
    names: Mapping[str, str] = LIBRARY_NAMES,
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
    names : mapping
        What the messages call ``n_robots``, ``n_pucks``, ``arena_scale`` and
        ``modified_puck_placement`` (:data:`LIBRARY_NAMES`, or a config's paths); a
        message starts with the name of the count that does not fit.

    Examples
    --------
    >>> check_capacity(Arena.scaled(0.5), n_robots=40, colour_counts=(0,),  # doctest: +ELLIPSIS
    ...     modified_puck_placement=False, arena_scale=0.5,
    ...     names={"n_robots": "robots.count", "n_pucks": "pucks.count",
    ...            "arena_scale": "arena.scale", "modified_puck_placement": "pucks.modified"})
    Traceback (most recent call last):
    ...
    ValueError: robots.count: 40 robots are too many ... is arena.scale=0.75
    """
    robots, pucks, scale = names["n_robots"], names["n_pucks"], names["arena_scale"]
    if n_robots > 0:
        fit = _crowded_robot_capacity(arena)
        if n_robots > fit:
            hint = _scale_hint(lambda a: _crowded_robot_capacity(a) >= n_robots, arena_scale, scale)
            raise ValueError(
                f"{robots}: {n_robots} robots are too many to place in an arena of "
                f"{scale}={arena_scale:g}: at most {fit} robots fit; {hint}"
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
                lambda a: _puck_capacity(a, n_robots, 0.5) >= max(left, right), arena_scale, scale
            )
            raise ValueError(
                f"{pucks}: {n_pucks} pucks are too many to place with "
                f"{names['modified_puck_placement']}: {max(left, right)} pucks go in {side}, "
                f"where at most {fit} fit with {scale}={arena_scale:g} and {n_robots} robots; "
                f"{hint}"
            )
    else:
        fit = _puck_capacity(arena, n_robots, 1.0)
        if n_pucks > fit:
            hint = _scale_hint(
                lambda a: _puck_capacity(a, n_robots, 1.0) >= n_pucks, arena_scale, scale
            )
            raise ValueError(
                f"{pucks}: {n_pucks} pucks are too many to place: at most {fit} pucks fit "
                f"in an arena of {scale}={arena_scale:g} with {n_robots} robots; {hint}"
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


_PUCK_GAP_M = PUCK_SPACING_M + PLACEMENT_MARGIN_M
"""Least distance of a new puck's centre from another puck's at placement."""
_PUCK_CLEARANCE_M = PUCK_RADIUS_M + PLACEMENT_MARGIN_M
"""Least :func:`robot_clearance` of a new puck's centre, and its least distance
inside the wall, at placement."""
_CELL_SLACK_M = 1e-6
"""Widening of :class:`_CellGrid` cells past the distances they are searched for,
far above the rounding of any distance (about 1e-15 m), so that no rounding
puts a point that a test could fail on outside the cells searched."""
_MAX_FILED_M = 1e9
"""Largest coordinate that :class:`PuckSpotFinder` files in cells; beyond it, or
not finite (a broken physics step), it tests against everything."""


def _fileable(values: np.ndarray) -> bool:
    """Whether all ``values`` are finite and at most :data:`_MAX_FILED_M` in size."""
    return bool(np.all(np.abs(values) <= _MAX_FILED_M))  # False for NaN too


def _puck_spots_ok(
    arena: Arena, cand: np.ndarray, pucks: np.ndarray, robot_poses: np.ndarray
) -> np.ndarray:
    """True for candidate puck centres clear of the wall, the ``pucks`` and the robots.

    Every candidate against every puck and robot: :class:`PuckSpotFinder` uses
    this only where a coordinate is not finite.
    """
    ok = arena.sdf(cand) <= -_PUCK_CLEARANCE_M
    if pucks.shape[0]:
        dx = cand[:, None, 0] - pucks[None, :, 0]
        dy = cand[:, None, 1] - pucks[None, :, 1]
        ok &= np.all(dx * dx + dy * dy >= _PUCK_GAP_M**2, axis=1)
    return ok & (robot_clearance(cand, robot_poses) >= _PUCK_CLEARANCE_M)


class _CellGrid:
    """Ids of points by the square cell of side ``cell_m`` that holds them, so that
    the points within ``cell_m`` of a point are found in its cell and the 8 around."""

    def __init__(self, cell_m: float) -> None:
        self._per_m = 1.0 / cell_m
        self._cells: dict[tuple[int, int], list[int]] = {}

    def _cell(self, x: float, y: float) -> tuple[int, int]:
        return math.floor(x * self._per_m), math.floor(y * self._per_m)

    def add(self, ident: int, x: float, y: float) -> None:
        """File point ``ident`` at ``(x, y)``."""
        self._cells.setdefault(self._cell(x, y), []).append(ident)

    def near(self, x: float, y: float) -> list[int]:
        """The ids of the points in the 3 x 3 cells around ``(x, y)``."""
        i, j = self._cell(x, y)
        cells = self._cells
        around = ((i + di, j + dj) for di in (-1, 0, 1) for dj in (-1, 0, 1))
        return [k for cell in around for k in cells.get(cell, ())]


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


class PuckSpotFinder:
    """Random free spots for pucks, among pucks that it is told about and robots.

    Each spot is the first candidate of a batch of uniform random ones that keeps
    :data:`PLACEMENT_MARGIN_M` from the wall, from every puck (centres
    :data:`PUCK_SPACING_M` apart) and from every robot's outline, pockets
    included (:func:`robot_clearance`), as :func:`_puck_spots_ok` tests them.

    Why: testing every candidate against every puck and every robot's outline
    made placing 640 pucks among 64 robots (arena scale 4) take 8 s, and 2,560
    among 256 robots over 100 s, nearly all of it in :func:`robot_clearance`.
    A test can only fail on a puck within :data:`_PUCK_GAP_M` of a candidate, or
    a robot whose bounding circle (:data:`BOUND_RADIUS_M` about
    :data:`BOUND_CENTRE`) comes within :data:`_PUCK_CLEARANCE_M` of it: the pucks
    and the robots' bounding centres are filed in cells of those sizes
    (:class:`_CellGrid`), and a candidate is tested, by the same arithmetic,
    against those in the cells around it only.  The candidates are tested in
    order and the first that passes is taken, so the spots, and the random
    numbers drawn, are those of testing against all
    (``tests/test_placement_oracle.py``).  With a coordinate that is not finite
    or huge (a broken physics step) the finder tests against all, as before.

    Parameters
    ----------
    arena : Arena
        The arena.
    pucks : (M, 2) float
        Centres of the pucks to keep clear of (:meth:`add` adds more).
    robot_poses : (R, 3) float
        Camera poses of the robots to keep clear of.
    """

    def __init__(self, arena: Arena, pucks: np.ndarray, robot_poses: np.ndarray) -> None:
        self._arena = arena
        self._poses = np.asarray(robot_poses, dtype=np.float64).reshape(-1, 3)
        pucks = np.asarray(pucks, dtype=np.float64).reshape(-1, 2)
        self._all_pairs = not (_fileable(pucks) and _fileable(self._poses))
        self._pucks: list[list[float]] = pucks.tolist()
        self._puck_cells = _CellGrid(_PUCK_GAP_M + _CELL_SLACK_M)
        self._robot_cells = _CellGrid(BOUND_RADIUS_M + _PUCK_CLEARANCE_M + _CELL_SLACK_M)
        if self._all_pairs:
            return
        for k, (x, y) in enumerate(self._pucks):
            self._puck_cells.add(k, x, y)
        centres = self._poses[:, :2] + rotate(BOUND_CENTRE, self._poses[:, 2])
        for k, (x, y) in enumerate(centres.tolist()):
            self._robot_cells.add(k, x, y)

    def add(self, xy: np.ndarray) -> None:
        """Keep later spots clear of a puck at ``xy (2,)`` too."""
        xy = np.asarray(xy, dtype=np.float64).reshape(2)
        x, y = xy.tolist()
        if _fileable(xy):
            self._puck_cells.add(len(self._pucks), x, y)
        else:
            self._all_pairs = True
        self._pucks.append([x, y])

    def find(self, rng: np.random.Generator, x_side: int = 0) -> np.ndarray | None:
        """A free spot ``(2,)``, or None if :data:`MAX_PLACEMENT_TRIES` candidates found none.

        ``x_side`` is -1 for ``x < 0``, 1 for ``x > 0``, 0 anywhere (see :func:`puck_sides`).
        """
        batch = 128
        for _ in range(MAX_PLACEMENT_TRIES // batch):
            cand = _uniform_points(rng, self._arena, batch, x_side)
            k = self._first_free(cand)
            if k >= 0:
                return cand[k]
        return None

    def _first_free(self, cand: np.ndarray) -> int:
        """Index of the first of the candidates ``(B, 2)`` that is free, or -1."""
        if self._all_pairs:
            pucks = np.array(self._pucks, dtype=np.float64).reshape(-1, 2)
            ok = _puck_spots_ok(self._arena, cand, pucks, self._poses)
            return int(np.argmax(ok)) if ok.any() else -1
        inside = self._arena.sdf(cand) <= -_PUCK_CLEARANCE_M
        for c in np.flatnonzero(inside).tolist():
            x, y = cand[c].tolist()
            if self._clear_of_pucks(x, y) and self._clear_of_robots(cand[c : c + 1]):
                return c
        return -1

    def _clear_of_pucks(self, x: float, y: float) -> bool:
        """Whether ``(x, y)`` is :data:`_PUCK_GAP_M` or more from every puck's centre."""
        gap2 = _PUCK_GAP_M**2
        pucks = self._pucks
        for k in self._puck_cells.near(x, y):
            px, py = pucks[k]
            dx, dy = x - px, y - py
            if dx * dx + dy * dy < gap2:
                return False
        return True

    def _clear_of_robots(self, point: np.ndarray) -> bool:
        """Whether the :func:`robot_clearance` of ``point (1, 2)`` is :data:`_PUCK_CLEARANCE_M`
        or more (from the robots whose bounding circles come that close; the others are
        further)."""
        near = self._robot_cells.near(float(point[0, 0]), float(point[0, 1]))
        if not near:
            return True
        return bool(robot_clearance(point, self._poses[near])[0] >= _PUCK_CLEARANCE_M)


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

    See :class:`PuckSpotFinder`, which finds several spots one after another.
    """
    return PuckSpotFinder(arena, pucks, robot_poses).find(rng, x_side)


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
    finder = PuckSpotFinder(arena, placed[:0], robot_poses)
    for k in range(n_pucks):
        spot = finder.find(rng, sides[k])
        if spot is None:
            raise ValueError(
                f"could not place puck {k} of n_pucks={n_pucks} in an arena of "
                f"arena_scale={arena_scale:g} with n_robots={len(robot_poses)}; "
                f"use fewer pucks or a larger arena"
            )
        placed[k] = spot
        finder.add(spot)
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
