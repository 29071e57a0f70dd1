"""VFH+ obstacle avoidance on the occupancy grid (Ulrich and Borenstein 1998).

This follows the original simulator's ``VFHPlus`` (REFERENCE section 5):

1. **Sectors.**  ``N = 73`` sectors of ``alpha = 2.5`` degrees, from +90 degrees
   (index 0, left) to -90 degrees (index 72, right).  ``angle(k) = (36 - k) alpha``
   and ``index(a) = trunc((pi/2 - a) / alpha)`` (truncation towards zero, as
   Java's ``(int)``).
2. **Primary histogram.**  Every obstacle cell at distance ``d`` and bearing
   ``beta`` has magnitude ``m = max(0, 1 - d**2 / R**2)`` with ``R = 100/sqrt(3)``
   cm (the original's ``d**2 / 3333.3`` in cm) and enlargement
   ``gamma = asin(r / d)`` with the robot radius ``r = 2`` cm.  Sectors
   ``index(beta + gamma) .. index(beta - gamma) + 1`` take ``H = max(H, m)``
   (max, not the paper's sum).
3. **Binary histogram with hysteresis.**  ``1`` where ``H > 0.85``, ``0`` where
   ``H < 0.70``, otherwise the value of the previous call (state kept between
   calls).
4. **Masks.**  Turning circles centred at ``(-6.5, +-12.5)`` cm with safety
   radius 17.5 cm.  Each side's limit is the bearing of the obstacle cell with
   the smallest ``|beta|`` inside that side's circle (``0 < beta < pi/2`` on
   the left, ``-pi/2 < beta < 0`` on the right); free sectors beyond a limit
   are blocked.
5. **Candidates.**  For every opening (run of free sectors) of width < 8 its
   middle; otherwise ``left + 4``, ``right - 4`` and the target sector if it lies
   inside.
6. **Cost.**  ``5 |angle - target| + 2 |angle| + 3 |angle - last choice|``; the
   first minimum wins.  No candidate: no direction is safe (``None``).

Fast path
---------
Everything that depends only on the grid geometry (per-cell distance, bearing,
magnitude, enlargement, sector interval, mask limits) is computed once per
``(shape, cell_m, x_min_m, y_max_m)`` and cached in the :class:`VFHPlus`
instance.  A call then selects the obstacle cells (:func:`_obstacle_cell_finder`)
and needs no per-sector ``max``: only the two thresholds matter after step 3,
so each cell carries three precomputed sector bit sets (sectors it covers with
``m >= tau_low``, with ``m > tau_high``, and sectors its turning-circle mask
blocks).  One ``take`` and one ``bitwise_or.reduce`` over the obstacle cells
give "is any such cell covering sector k" for every sector
(:func:`_sector_sets`); hysteresis and masking are then a few Python integer
bit operations on 73-bit sets (bit k = sector k), and the openings are the
runs of set bits of the free set (:func:`_runs_of_set_bits`).

Decisions on the original's bugs and edge cases (REFERENCE section 8)
---------------------------------------------------------------------
* **Bug 2** (the chosen angle is multiplied by pi/2 before the motion law):
  the evident intent is to command the chosen direction itself, so
  :func:`vfh_command` uses ``turn_rad = turn_gain * angle`` with
  ``VFHParams.turn_gain = 1.0``.  It matters (with pi/2 the turn saturates at
  0.5 rad instead of pi/4, and forward speed drops sooner), so it is a
  parameter: ``turn_gain=math.pi / 2`` reproduces the original.  The angle
  returned by :meth:`VFHPlus.choose_angle` is always the raw sector angle
  (BHD compares it with pi/4, as the original does).
* **Bug 5** (two different turning-circle centres): the masks here and
  :func:`behaviours.movement.is_reachable` share one default,
  ``behaviours.movement.TURN_CENTRE_X_M = -6.5`` cm (see that module).
* The target angle is wrapped to [-pi, pi] before its sector is computed; the
  original indexes the raw value, so e.g. a target of ``2 pi - 0.1`` never
  counts as lying inside an opening.  Callers normally pass wrapped angles,
  so this changes nothing for them.
* Cells closer than the robot radius (``d <= r``) get ``gamma = pi/2``; the
  original computes ``asin(r/d) = NaN`` and, through Java's ``(int) NaN == 0``,
  marks only sectors 0 and 1.  Such cells are never filled by the real camera.
* Sector indices are computed with a 1e-9 sector tolerance so that an exact
  sector angle maps back to its own sector despite rounding.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from behaviours.contract import Command
from behaviours.movement import TURN_CENTRE_X_M, TURN_RADIUS_M
from visionmap import labels as L
from visionmap.types import OccupancyGrid

SECTOR_COUNT = 73
"""Default number of sectors: 72 intervals over [-90, +90] degrees, odd so that 0 is a sector."""

WALL_ROBOT_LABELS: frozenset[int] = frozenset({L.OBSTACLE, L.ROBOT})
"""BHD's obstacles: walls and other robots (pucks are invisible to its VFH+)."""

ALL_PUCK_LABELS: frozenset[int] = frozenset(L.PUCK_BASE + k for k in range(L.MAX_PUCK_COLOURS))

_INDEX_TOLERANCE = 1e-9
_GEOMETRY_CACHE_SIZE = 8
_FINDER_CACHE_SIZE = 64


def _put(cache: dict, key: Any, value: Any, size: int) -> None:
    """Store ``value`` under ``key``, dropping the oldest entry of a full cache."""
    if len(cache) >= size:
        del cache[next(iter(cache))]
    cache[key] = value


def obstacle_label_set(
    *, pucks: bool = True, exclude_colour_index: int | None = None
) -> frozenset[int]:
    """Return the grid labels that VFH+ treats as obstacles.

    Parameters
    ----------
    pucks : bool
        Include puck labels.  False gives BHD's set (walls and robots only);
        True gives ProbSeek's and CacheCons' set (walls, robots, all pucks).
    exclude_colour_index : int, optional
        Leave out this puck colour (0-7): CacheCons HOMING ignores the colour it
        carries, so that it does not avoid its own cache cluster.

    Returns
    -------
    frozenset of int

    Examples
    --------
    >>> sorted(obstacle_label_set(pucks=False))
    [1, 2]
    >>> L.puck_label(1) in obstacle_label_set(exclude_colour_index=1)
    False
    """
    if exclude_colour_index is not None and not (0 <= exclude_colour_index < L.MAX_PUCK_COLOURS):
        raise ValueError(
            f"exclude_colour_index must be in 0..{L.MAX_PUCK_COLOURS - 1} or None, "
            f"got {exclude_colour_index}"
        )
    if not pucks:
        return WALL_ROBOT_LABELS
    out = WALL_ROBOT_LABELS | ALL_PUCK_LABELS
    if exclude_colour_index is not None:
        out = out - {L.puck_label(exclude_colour_index)}
    return out


def freer_side(grid: OccupancyGrid) -> int:
    """Return +1 if the left half of the grid is at least as free as the right, else -1.

    Counts OBSTACLE and ROBOT cells (pucks are ignored) in rows
    ``0 .. rows//2 - 1`` (left) and ``rows//2 .. rows - 1`` (right), as the
    original ``LocalMap.getFreeerSide``; with an odd row count the middle row
    belongs to the right half.  Ties turn left.

    Parameters
    ----------
    grid : OccupancyGrid

    Returns
    -------
    int
        +1 (turn left, CCW) or -1 (turn right).

    Examples
    --------
    >>> labels = np.zeros((4, 3), np.uint8)
    >>> labels[0, 0] = L.OBSTACLE
    >>> freer_side(OccupancyGrid(labels, 0.01, 0.0, 0.015))
    -1
    """
    lab = np.asarray(grid.labels)
    if lab.ndim != 2:
        raise ValueError(f"grid.labels must be a 2-D array, got shape {lab.shape}")
    half = lab.shape[0] // 2
    solid = _is_wall_or_robot(lab)
    left = int(np.count_nonzero(solid[:half]))
    right = int(np.count_nonzero(solid[half:]))
    return 1 if left <= right else -1


def _label_run(labels: frozenset[int]) -> tuple[np.uint8, int] | None:
    """``(lo, n)`` when ``labels`` are the consecutive labels ``lo .. lo + n - 1``, else None."""
    values = sorted(labels)
    if values and values[-1] - values[0] + 1 == len(values):
        return np.uint8(values[0]), len(values)
    return None


def _is_wall_or_robot(lab: np.ndarray) -> np.ndarray:
    """``lab`` is OBSTACLE or ROBOT, as a bool array of ``lab``'s shape (:func:`freer_side`).

    A blocked VFH+ call and every turn count these cells on the whole grid.  The
    two labels are consecutive (1 and 2), so one uint8 comparison ``lab - 1 < 2``
    tests both bounds, as :func:`_obstacle_cell_finder` does: a third less time
    than two equality tests and their ``or``.  Labels in uint8 arrays only; other
    integer dtypes take the two equality tests.
    """
    if lab.dtype == np.uint8 and _WALL_ROBOT_RUN is not None:
        lo, count = _WALL_ROBOT_RUN
        return lab - lo < count
    return (lab == L.OBSTACLE) | (lab == L.ROBOT)


_WALL_ROBOT_RUN = _label_run(WALL_ROBOT_LABELS)


@dataclass(frozen=True)
class VFHParams:
    """Parameters of VFH+ (defaults: the original's, converted from cm to m).

    Attributes
    ----------
    sector_count : int
        Number of sectors over [+pi/2, -pi/2], odd, >= 3 (73: 2.5 degree sectors).
    magnitude_range_m : float
        Distance at which a cell's magnitude falls to 0: ``m = max(0, 1 - d**2 /
        magnitude_range_m**2)``; 100/sqrt(3) cm (the original's ``d**2/3333.3``).
    enlargement_m : float
        Robot radius used for the enlargement angle ``asin(r / d)``, 2 cm.
    tau_low, tau_high : float
        Hysteresis thresholds of the binary histogram, 0 <= low <= high.
    turn_centre_x_m, turn_centre_y_m : float
        Turning-circle centres ``(x, +-y)`` of the masks, (-6.5, 12.5) cm.
    mask_radius_m : float
        Safety radius of the masks: turning radius + 5 cm = 17.5 cm.
    wide_opening_sectors : int
        Openings this wide or wider get two border candidates offset by half
        this value (8 and 4), and the target sector; narrower ones their middle.
    weight_target, weight_straight, weight_last : float
        Cost weights mu1, mu2, mu3 (5, 2, 3), >= 0.
    turn_gain : float
        Factor from the chosen angle to ``Command.turn_rad`` (bug 2; 1.0 is the
        evident intent, ``math.pi / 2`` the original).
    blocked_forward : float
        Forward drive when no direction is free (0.5), with a turn of pi/2
        towards the freer side.
    """

    sector_count: int = SECTOR_COUNT
    magnitude_range_m: float = 1.0 / math.sqrt(3.0)
    enlargement_m: float = 0.02
    tau_low: float = 0.70
    tau_high: float = 0.85
    turn_centre_x_m: float = TURN_CENTRE_X_M
    turn_centre_y_m: float = TURN_RADIUS_M
    mask_radius_m: float = TURN_RADIUS_M + 0.05
    wide_opening_sectors: int = 8
    weight_target: float = 5.0
    weight_straight: float = 2.0
    weight_last: float = 3.0
    turn_gain: float = 1.0
    blocked_forward: float = 0.5

    def __post_init__(self) -> None:
        n = self.sector_count
        if not isinstance(n, int) or n < 3 or n % 2 == 0:
            raise ValueError(f"sector_count must be an odd int >= 3, got {n!r}")
        for name in ("magnitude_range_m", "mask_radius_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {v}")
        if not (math.isfinite(self.enlargement_m) and self.enlargement_m >= 0.0):
            raise ValueError(f"enlargement_m must be finite and >= 0, got {self.enlargement_m}")
        if not (0.0 <= self.tau_low <= self.tau_high):
            raise ValueError(
                "tau_low and tau_high must satisfy 0 <= tau_low <= tau_high, "
                f"got {self.tau_low} and {self.tau_high}"
            )
        for name in ("turn_centre_x_m", "turn_centre_y_m", "turn_gain"):
            v = getattr(self, name)
            if not math.isfinite(v):
                raise ValueError(f"{name} must be finite, got {v}")
        w = self.wide_opening_sectors
        if not isinstance(w, int) or w < 1:
            raise ValueError(f"wide_opening_sectors must be an int >= 1, got {w!r}")
        for name in ("weight_target", "weight_straight", "weight_last"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"{name} must be finite and >= 0, got {v}")
        if not 0.0 <= self.blocked_forward <= 1.0:
            raise ValueError(f"blocked_forward must be in [0, 1], got {self.blocked_forward}")

    @property
    def sector_width_rad(self) -> float:
        """Angular width of one sector, radians (pi/72 by default)."""
        return math.pi / (self.sector_count - 1)

    def sector_angles_rad(self) -> np.ndarray:
        """Return ``(sector_count,) float64``: ``angle(k) = (centre - k) * alpha``."""
        half = (self.sector_count - 1) // 2
        return (half - np.arange(self.sector_count)) * self.sector_width_rad


def _unpack(bits: int, n: int) -> np.ndarray:
    """Return ``(n,) bool``: bit ``k`` of ``bits`` as element ``k``."""
    raw = np.frombuffer(bits.to_bytes((n + 7) // 8, "little"), dtype=np.uint8)
    return np.unpackbits(raw, bitorder="little")[:n].astype(bool)


@dataclass
class VFHState:
    """The mutable part of VFH+, carried from one call to the next.

    Attributes
    ----------
    binary_bits : int
        Binary histogram of the previous call (hysteresis memory): bit ``k`` is
        set when sector ``k`` was blocked.
    last_sector : int
        Sector chosen by the last call that found a direction (initially the
        straight-ahead sector, angle 0).
    """

    binary_bits: int
    last_sector: int

    def binary(self, sector_count: int = SECTOR_COUNT) -> np.ndarray:
        """Return the binary histogram as ``(sector_count,) bool`` (True = blocked)."""
        return _unpack(self.binary_bits, sector_count)


@dataclass(frozen=True, eq=False)
class VFHResult:
    """Everything one VFH+ call computed, for diagnostics and tests.

    Attributes
    ----------
    angle_rad : float or None
        Chosen direction (raw sector angle, radians), or None if no direction is free.
    sector : int or None
        Its sector index.
    target_sector : int
        Sector of the (wrapped) target angle; may lie outside ``0..N-1``.
    primary : (N,) float64
        Primary polar histogram ``H``.
    binary : (N,) bool
        Binary histogram after hysteresis (True = blocked).
    masked : (N,) bool
        Masked histogram (True = blocked).
    mask_left_end : int
        Sectors ``0 .. mask_left_end - 1`` are blocked by the left turning circle.
    mask_right_start : int
        Sectors ``mask_right_start .. N-1`` are blocked by the right turning circle.
    candidates : tuple of int
        Candidate sectors, in evaluation order.
    costs : tuple of float
        Their costs.
    """

    angle_rad: float | None
    sector: int | None
    target_sector: int
    primary: np.ndarray
    binary: np.ndarray
    masked: np.ndarray
    mask_left_end: int
    mask_right_start: int
    candidates: tuple[int, ...] = field(default=())
    costs: tuple[float, ...] = field(default=())


@dataclass(frozen=True, eq=False)
class _Geometry:
    """Per-grid-geometry precomputation, indexed by flat C-order cell index.

    ``bits`` holds, per cell, three sector bit sets of ``sectors`` bits each, one
    after the other in one ``3 * sectors``-bit number of ``words`` little-endian
    uint64 words (least significant first): sectors the cell covers with
    ``m >= tau_low`` (bits ``0 .. N-1``), with ``m > tau_high`` (``N .. 2N-1``), and
    sectors its turning-circle mask blocks (``2N .. 3N-1``).  The remaining arrays
    serve :meth:`VFHPlus.evaluate` only.
    """

    sectors: int
    words: int
    bits: np.ndarray  # (words, cells) <u8, C-contiguous
    magnitude: np.ndarray  # (cells,) float64
    first: np.ndarray  # (cells,) intp, first covered sector (clipped)
    last: np.ndarray  # (cells,) intp, last covered sector (clipped)
    covers: np.ndarray  # (cells,) bool, interval not empty
    left_end: np.ndarray  # (cells,) intp, the cell blocks sectors 0..left_end-1
    right_start: np.ndarray  # (cells,) intp, the cell blocks sectors right_start..N-1


def _pack_rows(sets: np.ndarray, words: int) -> np.ndarray:
    """Pack ``(cells, N) bool`` into ``(words, cells) <u8`` (bit k = element k)."""
    cells, n = sets.shape
    padded = np.zeros((cells, 64 * words), dtype=bool)
    padded[:, :n] = sets
    packed = np.packbits(padded, axis=1, bitorder="little")  # (cells, 8 * words) uint8
    return packed.view("<u8").T


def _build_geometry(
    shape: tuple[int, int], cell_m: float, x_min_m: float, y_max_m: float, p: VFHParams
) -> _Geometry:
    rows, cols = shape
    if not (math.isfinite(cell_m) and cell_m > 0.0):
        raise ValueError(f"grid.cell_m must be finite and > 0, got {cell_m}")
    if not (math.isfinite(x_min_m) and math.isfinite(y_max_m)):
        raise ValueError(f"grid.x_min_m and grid.y_max_m must be finite, got {x_min_m}, {y_max_m}")
    n = p.sector_count
    half = (n - 1) // 2
    alpha = p.sector_width_rad
    x = np.broadcast_to(x_min_m + np.arange(cols) * cell_m, (rows, cols)).ravel()
    y = np.broadcast_to((y_max_m - np.arange(rows) * cell_m)[:, None], (rows, cols)).ravel()
    d2 = x * x + y * y
    d = np.sqrt(d2)
    beta = np.arctan2(y, x)
    magnitude = np.maximum(0.0, 1.0 - d2 / (p.magnitude_range_m * p.magnitude_range_m))
    # Fix: cells within the robot radius block the whole half-plane around beta
    # (the original's asin(r/d) is NaN there; see the module docstring).
    ratio = np.ones_like(d)
    outside = d > p.enlargement_m
    ratio[outside] = p.enlargement_m / d[outside]
    gamma = np.arcsin(ratio)
    first = np.trunc(half - (beta + gamma) / alpha + _INDEX_TOLERANCE).astype(np.intp)
    last = np.trunc(half - (beta - gamma) / alpha + _INDEX_TOLERANCE).astype(np.intp) + 1
    first = np.maximum(first, 0)
    last = np.minimum(last, n - 1)
    covers = first <= last

    # Masks.  Left: free sectors with angle > beta are blocked, i.e. the first
    # #{k : angle(k) > beta} sectors.  Right: those with angle < beta, the last
    # #{k : angle(k) < beta}.  Only cells strictly inside the circle with
    # 0 < beta < pi/2 (left) or -pi/2 < beta < 0 (right) count.
    increasing = p.sector_angles_rad()[::-1]
    r2 = p.mask_radius_m * p.mask_radius_m
    dx = x - p.turn_centre_x_m
    dyl = y - p.turn_centre_y_m
    dyr = y + p.turn_centre_y_m
    in_left = (dx * dx + dyl * dyl < r2) & (beta > 0.0) & (beta < math.pi / 2)
    in_right = (dx * dx + dyr * dyr < r2) & (beta < 0.0) & (beta > -math.pi / 2)
    left_end = np.where(in_left, n - np.searchsorted(increasing, beta, side="right"), 0)
    right_start = np.where(in_right, n - np.searchsorted(increasing, beta, side="left"), n)

    k = np.arange(n)
    cover = covers[:, None] & (first[:, None] <= k) & (k <= last[:, None])
    lo = cover & (magnitude >= p.tau_low)[:, None]
    hi = cover & (magnitude > p.tau_high)[:, None]
    mask = (k < left_end[:, None]) | (k >= right_start[:, None])
    words = (3 * n + 63) // 64
    bits = np.ascontiguousarray(_pack_rows(np.concatenate([lo, hi, mask], axis=1), words))
    return _Geometry(
        sectors=n,
        words=words,
        bits=bits,
        magnitude=magnitude,
        first=first,
        last=last,
        covers=covers,
        left_end=left_end.astype(np.intp),
        right_start=right_start.astype(np.intp),
    )


@functools.lru_cache(maxsize=_GEOMETRY_CACHE_SIZE)
def shared_geometry(
    shape: tuple[int, int], cell_m: float, x_min_m: float, y_max_m: float, p: VFHParams
) -> _Geometry:
    """The geometry of one grid and parameter set (:func:`_build_geometry`), built once.

    Every robot of a swarm has the same grid and parameters, so all their
    VFH+ instances read one table, which stays in the CPU caches.  The cache
    belongs to this function (the newest 8 geometries; ``cache_clear()``
    empties it), and the arrays are read-only, so sharing them is safe.
    """
    geo = _build_geometry(shape, cell_m, x_min_m, y_max_m, p)
    for value in vars(geo).values():
        if isinstance(value, np.ndarray):
            value.setflags(write=False)
    return geo


class _Decision(NamedTuple):
    """What one call decided (sector, or None), and what it saw, for :meth:`VFHPlus.evaluate`."""

    sector: int | None
    target_sector: int
    binary_bits: int
    mask_bits: int
    candidates: list[int]
    costs: list[float]
    cells: np.ndarray


def _obstacle_cell_finder(labels: frozenset[int]) -> Callable[[np.ndarray], np.ndarray]:
    """A function from a uint8 label grid to the flat (C-order) indices of its obstacle cells.

    The general test is a 256-entry lookup table.  A run of consecutive labels
    ``lo .. lo + n - 1`` (every set :func:`obstacle_label_set` gives that leaves
    no colour out) is tested instead with ``labels - lo < n`` in uint8 arithmetic,
    where labels below ``lo`` wrap round to 256 or more minus ``lo``, so that one
    comparison checks both bounds: about 10% faster than the table on the
    simulator's grids, for the set that wandering uses every step.
    """
    values = sorted(int(v) for v in labels)
    if any(not 0 <= v <= 255 for v in values):
        raise ValueError(f"obstacle_labels must be labels in 0..255, got {values}")
    run = _label_run(frozenset(values))
    if run is not None:
        lo, count = run

        def in_run(lab: np.ndarray) -> np.ndarray:
            return (lab - lo < count).ravel().nonzero()[0]

        return in_run
    table = np.zeros(256, dtype=bool)
    table[values] = True

    def in_table(lab: np.ndarray) -> np.ndarray:
        return table.take(lab).ravel().nonzero()[0]

    return in_table


def _sector_sets(geo: _Geometry, cells: np.ndarray) -> tuple[int, int, int]:
    """The three sector sets of the obstacle cells ``cells``, as Python ints (bit k = sector k).

    They are: the sectors some cell covers with magnitude ``>= tau_low``, those some
    cell covers with magnitude ``> tau_high``, and the sectors some cell's turning
    circle masks.  Each is the OR over the cells of the sets :func:`_build_geometry`
    packed per cell, so one numpy reduction over the cells replaces the per-sector
    maximum of the primary histogram.

    The three sets of a cell lie end to end in one number (``3 * 73 = 219`` bits,
    four words, where a word boundary per set took six): the gather and the
    reduction, most of a call's numpy time, move a third fewer words.  The OR of the
    words becomes one Python int with ``int.from_bytes``, and shifts split it.
    """
    ors = np.bitwise_or.reduce(geo.bits.take(cells, axis=1), axis=1)
    both = int.from_bytes(ors.tobytes(), "little")
    n = geo.sectors
    full = (1 << n) - 1
    return both & full, (both >> n) & full, both >> (2 * n)


def _runs_of_set_bits(bits: int) -> list[tuple[int, int]]:
    """The runs of consecutive set bits of ``bits``, as ``(first, last)`` bit indices, lowest first.

    With bit k = sector k these are the openings from left to right.  Python's
    integers have no "count trailing zeros" or "count trailing ones", so each
    run is found with the two's-complement idiom ``x & -x`` (only the lowest set
    bit of ``x``): a few operations per run instead of a loop over the sectors.

    Examples
    --------
    >>> _runs_of_set_bits(0b1110_0110)
    [(1, 2), (5, 7)]
    """
    runs = []
    offset = 0
    while bits:
        skip = (bits & -bits).bit_length() - 1  # clear bits below the run
        bits >>= skip
        offset += skip
        width = ((bits + 1) & -(bits + 1)).bit_length() - 1  # set bits in the run
        runs.append((offset, offset + width - 1))
        bits >>= width
        offset += width
    return runs


class VFHPlus:
    """VFH+ with its hysteresis memory: one instance per robot.

    Parameters
    ----------
    params : VFHParams, optional
        Defaults to the original's parameters.

    Notes
    -----
    The binary histogram and the last chosen sector are kept between calls in
    :attr:`state`; :meth:`reset` restores the state after construction.  The
    per-geometry precomputation (up to 8 geometries) is shared by instances with equal
    parameters.

    Examples
    --------
    >>> labels = np.zeros((62, 37), np.uint8)
    >>> grid = OccupancyGrid(labels, 0.01, 0.0, 0.3048)
    >>> vfh = VFHPlus()
    >>> round(vfh.choose_angle(grid, 0.3, obstacle_labels=WALL_ROBOT_LABELS), 4)  # 7 sectors
    0.3054
    >>> labels[:, 5:] = L.OBSTACLE  # a wall 5 cm ahead across the whole view
    >>> vfh.choose_angle(grid, 0.0, obstacle_labels=WALL_ROBOT_LABELS) is None
    True
    >>> vfh.steer(grid, 0.0, obstacle_labels=WALL_ROBOT_LABELS)
    Command(forward=0.5, turn_rad=1.5707963267948966)
    """

    def __init__(self, params: VFHParams | None = None) -> None:
        self.params = VFHParams() if params is None else params
        if not isinstance(self.params, VFHParams):
            raise ValueError(f"params must be a VFHParams, got {type(self.params).__name__}")
        p = self.params
        self._n = p.sector_count
        self._all_sectors = (1 << p.sector_count) - 1
        self._half = (p.sector_count - 1) // 2
        self._alpha = p.sector_width_rad
        self._angles = p.sector_angles_rad().tolist()
        self._geometries: dict[tuple[int, int, float, float, float], _Geometry] = {}
        self._finders: dict[frozenset[int], Callable[[np.ndarray], np.ndarray]] = {}
        self._commands, self._blocked_commands = _steer_commands(p, self._angles)
        self.state = VFHState(binary_bits=0, last_sector=self._half)

    def reset(self) -> None:
        """Forget the hysteresis memory and the last choice (the state after construction)."""
        self.state = VFHState(binary_bits=0, last_sector=self._half)

    # -- caches --------------------------------------------------------------

    def _geometry(self, grid: OccupancyGrid, lab: np.ndarray) -> _Geometry:
        rows, cols = lab.shape
        key = (rows, cols, grid.cell_m, grid.x_min_m, grid.y_max_m)
        geo = self._geometries.get(key)
        if geo is None:
            geo = shared_geometry(
                (rows, cols),
                float(grid.cell_m),
                float(grid.x_min_m),
                float(grid.y_max_m),
                self.params,
            )
            # (The instance's own cache saves hashing the parameters every step.)
            _put(self._geometries, key, geo, _GEOMETRY_CACHE_SIZE)
        return geo

    def _obstacle_cells(self, obstacle_labels: Iterable[int]) -> Callable[[np.ndarray], np.ndarray]:
        """The obstacle-cell finder of a label set (:func:`_obstacle_cell_finder`), cached."""
        key = (
            obstacle_labels
            if isinstance(obstacle_labels, frozenset)
            else frozenset(obstacle_labels)
        )
        finder = self._finders.get(key)
        if finder is None:
            finder = _obstacle_cell_finder(key)
            _put(self._finders, key, finder, _FINDER_CACHE_SIZE)
        return finder

    # -- the algorithm -----------------------------------------------------

    def _run(
        self, grid: OccupancyGrid, target_rad: float, obstacle_labels: Iterable[int]
    ) -> _Decision:
        """Steps 1-6 of the module docstring on sector bit sets (bit k = sector k)."""
        lab = grid.labels
        if lab.ndim != 2 or lab.dtype != np.uint8:
            raise ValueError(
                f"grid.labels must be a 2-D uint8 array, got {lab.dtype} with shape {lab.shape}"
            )
        if not math.isfinite(target_rad):
            raise ValueError(f"target_rad must be finite, got {target_rad}")
        geo = self._geometry(grid, lab)
        cells = self._obstacle_cells(obstacle_labels)(lab)

        # Steps 2-4: the sectors the obstacle cells cover, over each threshold, and mask;
        # blocked where covered over tau_high, or over tau_low and blocked last time.
        low, high, masked = _sector_sets(geo, cells)
        binary = high | (low & self.state.binary_bits)
        free = self._all_sectors & ~(binary | masked)

        # Step 5: the openings (runs of free sectors, left to right) and their candidates.
        target = math.remainder(target_rad, 2.0 * math.pi)
        target_sector = math.trunc(self._half - target / self._alpha + _INDEX_TOLERANCE)
        p = self.params
        wide = p.wide_opening_sectors
        off = wide // 2
        candidates: list[int] = []
        for left, right in _runs_of_set_bits(free):
            if right - left + 1 < wide:
                candidates.append((left + right) // 2)
            else:
                candidates.append(left + off)
                candidates.append(right - off)
                if left <= target_sector <= right:
                    candidates.append(target_sector)

        # Step 6: cost; the first minimum wins.
        angles = self._angles
        last_angle = angles[self.state.last_sector]
        wt, ws, wl = p.weight_target, p.weight_straight, p.weight_last
        costs: list[float] = []
        best: int | None = None
        best_cost = math.inf
        for k in candidates:
            a = angles[k]
            dt = abs(a - target)
            if dt > math.pi:
                dt = 2.0 * math.pi - dt
            c = wt * dt + ws * abs(a) + wl * abs(a - last_angle)
            costs.append(c)
            if c < best_cost:
                best_cost = c
                best = k

        self.state.binary_bits = binary
        if best is not None:
            self.state.last_sector = best
        return _Decision(best, target_sector, binary, masked, candidates, costs, cells)

    def choose_angle(
        self, grid: OccupancyGrid, target_rad: float, *, obstacle_labels: Iterable[int]
    ) -> float | None:
        """Run VFH+ once and return the chosen direction, or None if none is free.

        Updates :attr:`state` (hysteresis and last choice).

        Parameters
        ----------
        grid : OccupancyGrid
            The robot's occupancy grid (uint8 labels, robot frame).
        target_rad : float
            Desired direction relative to the heading, radians, CCW positive.
        obstacle_labels : set of int
            Grid labels that count as obstacles (see :func:`obstacle_label_set`).
            A frozenset is fastest.

        Returns
        -------
        float or None
            The chosen sector's angle in [-pi/2, pi/2], radians (not scaled by
            ``turn_gain``), or None.
        """
        best = self._run(grid, target_rad, obstacle_labels).sector
        return None if best is None else self._angles[best]

    def evaluate(
        self, grid: OccupancyGrid, target_rad: float, *, obstacle_labels: Iterable[int]
    ) -> VFHResult:
        """Like :meth:`choose_angle`, but return every intermediate result.

        Updates :attr:`state` exactly as :meth:`choose_angle` does.  Slower: it
        also builds the primary histogram, which the decision does not need.
        """
        dec = self._run(grid, target_rad, obstacle_labels)
        geo = self._geometry(grid, grid.labels)
        cells = dec.cells
        k = np.arange(self._n)
        cov = (geo.first[cells, None] <= k) & (k <= geo.last[cells, None]) & geo.covers[cells, None]
        primary = np.where(cov, geo.magnitude[cells, None], 0.0).max(axis=0, initial=0.0)
        binary = _unpack(dec.binary_bits, self._n)
        masked = _unpack(dec.binary_bits | dec.mask_bits, self._n)
        for arr in (primary, binary, masked):
            arr.setflags(write=False)
        return VFHResult(
            angle_rad=None if dec.sector is None else self._angles[dec.sector],
            sector=dec.sector,
            target_sector=dec.target_sector,
            primary=primary,
            binary=binary,
            masked=masked,
            mask_left_end=int(geo.left_end[cells].max(initial=0)),
            mask_right_start=int(geo.right_start[cells].min(initial=self._n)),
            candidates=tuple(dec.candidates),
            costs=tuple(dec.costs),
        )

    def steer(
        self, grid: OccupancyGrid, target_rad: float, *, obstacle_labels: Iterable[int]
    ) -> Command:
        """Run VFH+ and turn the result into a Command (:func:`vfh_command`).

        With no free direction the robot creeps forward and turns towards
        :func:`freer_side` of ``grid``.
        """
        best = self._run(grid, target_rad, obstacle_labels).sector
        if best is not None:
            return self._commands[best]
        return self._blocked_commands[freer_side(grid)]


def _steer_commands(
    p: VFHParams, angles: list[float]
) -> tuple[tuple[Command, ...], dict[int, Command]]:
    """Every Command :meth:`VFHPlus.steer` can return: one per sector, and the two blocked ones.

    ``vfh_command`` of a sector's angle, and of None towards either side, made once
    per instance instead of once per call: a frozen dataclass with a check costs
    about 1 us to build, and ``steer`` runs for most robots every step.  Commands are
    immutable, so handing out the same one is safe.  Keyed by sector index and by
    free side (+1, -1).
    """
    kw = {"turn_gain": p.turn_gain, "blocked_forward": p.blocked_forward}
    by_sector = tuple(vfh_command(a, free_side=1, **kw) for a in angles)
    blocked = {side: vfh_command(None, free_side=side, **kw) for side in (1, -1)}
    return by_sector, blocked


def vfh_command(
    angle_rad: float | None,
    *,
    free_side: int,
    turn_gain: float = 1.0,
    blocked_forward: float = 0.5,
) -> Command:
    """Turn a VFH+ decision into a movement command (original ``MovementUtils.applyVFH``).

    Parameters
    ----------
    angle_rad : float or None
        The direction chosen by :meth:`VFHPlus.choose_angle`, or None.
    free_side : {+1, -1}
        Side to turn to when ``angle_rad`` is None (:func:`freer_side`).
    turn_gain : float
        ``turn_rad = turn_gain * angle_rad``.  1.0 commands the chosen direction
        (bug 2 fixed); ``math.pi / 2`` reproduces the original.
    blocked_forward : float
        Forward drive in [0, 1] when ``angle_rad`` is None.

    Returns
    -------
    Command
        ``(1, turn_gain * angle_rad)``, or ``(blocked_forward, free_side * pi/2)``.

    Examples
    --------
    >>> vfh_command(0.2, free_side=1)
    Command(forward=1.0, turn_rad=0.2)
    >>> vfh_command(None, free_side=-1)
    Command(forward=0.5, turn_rad=-1.5707963267948966)
    """
    if free_side not in (-1, 1):
        raise ValueError(f"free_side must be +1 (left) or -1 (right), got {free_side!r}")
    if angle_rad is None:
        return Command(blocked_forward, free_side * (math.pi / 2.0))
    return Command(1.0, turn_gain * angle_rad)
