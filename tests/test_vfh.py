"""VFH+ (behaviours.vfh) against a slow, obvious reference, plus hand-made cases.

``BruteVFH`` below is a line-by-line reading of REFERENCE section 5 (the
original ``VFHPlus.java``): loops over cells and sectors, a real primary
histogram with ``max``, the limit-angle masks, the opening scan and the cost.
The fast implementation precomputes everything per geometry and never builds
the primary histogram, so agreement on many random grids is a strong check.
The bench (``bench/vfh_speed.py``) imports ``BruteVFH`` and ``make_scene``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from behaviours.contract import Command
from behaviours.vfh import (
    ALL_PUCK_LABELS,
    WALL_ROBOT_LABELS,
    VFHParams,
    VFHPlus,
    freer_side,
    obstacle_label_set,
    vfh_command,
)
from visionmap import labels as L
from visionmap.types import OccupancyGrid

ALL_OBSTACLES = obstacle_label_set(pucks=True)
TYPICAL_GEOMETRY = {"cell_m": 0.01, "x_min_m": 0.0, "y_max_m": 0.3048}
"""Robot .114's grid: 62 x 37 cells of 1 cm."""
HAND_GEOMETRY = {"cell_m": 0.01, "x_min_m": 0.0, "y_max_m": 0.30}
"""61 x 37 cells with centres on whole centimetres (row 30 is y = 0), for hand-made cases."""
HAND_SHAPE = (61, 37)


# ---------------------------------------------------------------------------
# The reference
# ---------------------------------------------------------------------------


class BruteVFH:
    """Slow, obvious VFH+ written straight from REFERENCE section 5."""

    def __init__(self, params: VFHParams | None = None) -> None:
        self.p = VFHParams() if params is None else params
        self.n = self.p.sector_count
        self.half = (self.n - 1) // 2
        self.alpha = math.pi / (self.n - 1)
        self.binary = [0] * self.n
        self.last_angle = 0.0

    def angle(self, k: int) -> float:
        return (self.half - k) * self.alpha

    def index(self, a: float) -> int:
        # int((pi/2 - a) / alpha), truncating towards zero, with a 1e-9 sector tolerance.
        return math.trunc(self.half - a / self.alpha + 1e-9)

    @staticmethod
    def angular_difference(a: float, b: float) -> float:
        def constrain(x: float) -> float:
            while x > math.pi:
                x -= 2 * math.pi
            while x <= -math.pi:
                x += 2 * math.pi
            return x

        err = abs(constrain(a) - constrain(b))
        if err > math.pi:
            err = abs(err - 2 * math.pi)
        return err

    def step(self, grid: OccupancyGrid, target: float, obstacles) -> dict:
        p = self.p
        n = self.n
        rows, cols = grid.labels.shape
        cells = []
        for i in range(rows):
            for j in range(cols):
                if int(grid.labels[i, j]) in obstacles:
                    cells.append((grid.x_min_m + j * grid.cell_m, grid.y_max_m - i * grid.cell_m))

        # Primary histogram, max not sum.
        primary = [0.0] * n
        for x, y in cells:
            d2 = x * x + y * y
            d = math.sqrt(d2)
            m = max(0.0, 1.0 - d2 / (p.magnitude_range_m * p.magnitude_range_m))
            beta = math.atan2(y, x)
            gamma = math.asin(p.enlargement_m / d) if d > p.enlargement_m else math.pi / 2
            for k in range(self.index(beta + gamma), self.index(beta - gamma) + 2):
                if 0 <= k < n:
                    primary[k] = max(primary[k], m)

        # Binary histogram with hysteresis.
        for k in range(n):
            if primary[k] > p.tau_high:
                self.binary[k] = 1
            elif primary[k] < p.tau_low:
                self.binary[k] = 0

        # Masks.
        left_limit, right_limit = math.pi / 2, -math.pi / 2
        r2 = p.mask_radius_m * p.mask_radius_m
        cx, cy = p.turn_centre_x_m, p.turn_centre_y_m
        for x, y in cells:
            b = math.atan2(y, x)
            dx = x - cx
            if right_limit < b < 0 and dx * dx + (y + cy) * (y + cy) < r2:
                right_limit = b
            if 0 < b < left_limit and dx * dx + (y - cy) * (y - cy) < r2:
                left_limit = b
        masked = [0] * n
        for k in range(n):
            a = self.angle(k)
            if self.binary[k] == 1 or a > left_limit or a < right_limit:
                masked[k] = 1

        # Openings and candidates.
        target_w = math.remainder(target, 2 * math.pi)
        ts = self.index(target_w)
        candidates: list[int] = []

        def add(left: int, right: int) -> None:
            if right - left + 1 < p.wide_opening_sectors:
                candidates.append((left + right) // 2)
            else:
                candidates.append(left + p.wide_opening_sectors // 2)
                candidates.append(right - p.wide_opening_sectors // 2)
                if left <= ts <= right:
                    candidates.append(ts)

        opening = masked[0] == 0
        left = 0
        for k in range(1, n):
            if opening:
                if masked[k - 1] == 0 and masked[k] == 1:
                    add(left, k - 1)
                    opening = False
            elif masked[k - 1] == 1 and masked[k] == 0:
                left = k
                opening = True
        if opening and masked[n - 1] == 0:
            add(left, n - 1)

        costs = [
            p.weight_target * self.angular_difference(self.angle(k), target)
            + p.weight_straight * self.angular_difference(self.angle(k), 0.0)
            + p.weight_last * self.angular_difference(self.angle(k), self.last_angle)
            for k in candidates
        ]
        best = None
        for k, c in zip(candidates, costs, strict=True):
            if best is None or c < costs[candidates.index(best)]:
                best = k
        if best is not None:
            self.last_angle = self.angle(best)
        return {
            "primary": np.array(primary),
            "binary": np.array(self.binary, dtype=bool),
            "masked": np.array(masked, dtype=bool),
            "candidates": tuple(candidates),
            "costs": np.array(costs),
            "sector": best,
            "angle": None if best is None else self.angle(best),
            "target_sector": ts,
        }


def assert_same(fast, ref: dict) -> None:
    np.testing.assert_array_equal(fast.binary, ref["binary"])
    np.testing.assert_array_equal(fast.masked, ref["masked"])
    np.testing.assert_allclose(fast.primary, ref["primary"], rtol=0, atol=1e-12)
    assert fast.target_sector == ref["target_sector"]
    assert fast.candidates == ref["candidates"]
    np.testing.assert_allclose(fast.costs, ref["costs"], rtol=1e-12, atol=1e-12)
    assert fast.sector == ref["sector"]
    assert fast.angle_rad == ref["angle"]


# ---------------------------------------------------------------------------
# Scenes
# ---------------------------------------------------------------------------


def make_scene(
    rng: np.random.Generator,
    *,
    shape: tuple[int, int] = (62, 37),
    cell_m: float = 0.01,
    x_min_m: float = 0.0,
    y_max_m: float = 0.3048,
    wall_prob: float = 0.6,
    max_robots: int = 2,
    max_pucks: int = 8,
) -> OccupancyGrid:
    """A plausible robot-frame grid: a camera fan, maybe a wall, robots and pucks."""
    rows, cols = shape
    x = x_min_m + np.arange(cols) * cell_m
    y = y_max_m - np.arange(rows) * cell_m
    xx, yy = np.meshgrid(x, y)
    visible = (xx >= 0.025) & (np.abs(yy) <= 0.05 + 1.5 * xx) & (np.hypot(xx, yy) < 0.6)
    visible &= ~((xx < 0.10) & (np.abs(yy) < 0.035))  # the gripper body is hidden
    lab = np.full(shape, L.FLOOR, dtype=np.uint8)
    if rng.random() < wall_prob:
        theta = rng.uniform(-math.pi / 2, math.pi / 2)
        c = rng.uniform(0.06, 0.45)
        lab[xx * math.cos(theta) + yy * math.sin(theta) > c] = L.OBSTACLE
    for _ in range(int(rng.integers(0, max_robots + 1))):
        cx, cy, h = rng.uniform(0.05, 0.5), rng.uniform(-0.3, 0.3), rng.uniform(0, 2 * math.pi)
        u = (xx - cx) * math.cos(h) + (yy - cy) * math.sin(h)
        v = -(xx - cx) * math.sin(h) + (yy - cy) * math.cos(h)
        lab[(np.abs(u) < 0.075) & (np.abs(v) < 0.057)] = L.ROBOT
    for _ in range(int(rng.integers(0, max_pucks + 1))):
        cx, cy = rng.uniform(0.0, 0.45), rng.uniform(-0.3, 0.3)
        lab[np.hypot(xx - cx, yy - cy) < 0.021] = L.puck_label(int(rng.integers(0, 4)))
    lab[~visible] = L.UNSEEN
    return OccupancyGrid(lab, cell_m, x_min_m, y_max_m)


def empty_grid(shape=HAND_SHAPE, **geometry) -> OccupancyGrid:
    g = {**HAND_GEOMETRY, **geometry}
    return OccupancyGrid(np.zeros(shape, dtype=np.uint8), g["cell_m"], g["x_min_m"], g["y_max_m"])


def grid_with_points(points_m, label=L.OBSTACLE, shape=HAND_SHAPE) -> OccupancyGrid:
    """A hand-geometry grid with the cells containing ``points_m`` set to ``label``."""
    grid = empty_grid(shape)
    idx = grid.index_of(np.asarray(points_m, dtype=float))
    lab = grid.labels.copy()
    for i, j in idx:
        assert 0 <= i < shape[0]
        assert 0 <= j < shape[1]
        lab[i, j] = label
    return OccupancyGrid(lab, grid.cell_m, grid.x_min_m, grid.y_max_m)


# ---------------------------------------------------------------------------
# Oracle tests
# ---------------------------------------------------------------------------

LABEL_VALUES = [L.FLOOR, L.OBSTACLE, L.ROBOT, L.puck_label(0), L.puck_label(1), L.UNSEEN]


@st.composite
def grid_sequences(draw):
    rows = draw(st.integers(1, 30))
    cols = draw(st.integers(1, 25))
    cell_m = draw(st.floats(0.004, 0.03))
    x_min_m = draw(st.floats(-0.08, 0.06))
    y_max_m = draw(st.floats(-0.05, 0.35))
    steps = draw(st.integers(1, 4))
    density = draw(st.floats(0.0, 0.4))
    grids, targets = [], []
    for _ in range(steps):
        noise = draw(arrays(np.float64, (rows, cols), elements=st.floats(0.0, 1.0)))
        kinds = draw(arrays(np.uint8, (rows, cols), elements=st.sampled_from(LABEL_VALUES)))
        lab = np.where(noise < density, kinds, L.FLOOR).astype(np.uint8)
        grids.append(OccupancyGrid(lab, cell_m, x_min_m, y_max_m))
        targets.append(draw(st.floats(-7.0, 7.0)))
    obstacles = draw(
        st.sampled_from(
            [WALL_ROBOT_LABELS, ALL_OBSTACLES, frozenset({L.OBSTACLE, L.puck_label(1)})]
        )
    )
    return grids, targets, obstacles


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(grid_sequences())
def test_matches_reference_on_random_grids(case):
    grids, targets, obstacles = case
    fast, ref = VFHPlus(), BruteVFH()
    for grid, target in zip(grids, targets, strict=True):
        assert_same(
            fast.evaluate(grid, target, obstacle_labels=obstacles),
            ref.step(grid, target, obstacles),
        )


def test_matches_reference_on_realistic_scene_sequences():
    """Full-size scenes, 40 steps per robot, so the hysteresis memory is exercised."""
    rng = np.random.default_rng(12345)
    n_blocked = 0
    n_masked = 0
    for _ in range(5):
        fast, ref = VFHPlus(), BruteVFH()
        for _ in range(40):
            grid = make_scene(rng)
            target = (
                float(rng.normal(0.0, 0.5)) if rng.random() < 0.7 else float(rng.uniform(-4, 4))
            )
            obstacles = ALL_OBSTACLES if rng.random() < 0.7 else WALL_ROBOT_LABELS
            fast_res = fast.evaluate(grid, target, obstacle_labels=obstacles)
            assert_same(fast_res, ref.step(grid, target, obstacles))
            n_blocked += fast_res.angle_rad is None
            n_masked += fast_res.mask_left_end > 0 or fast_res.mask_right_start < 73
    # The scenes must exercise the interesting branches, or this test proves little.
    assert n_blocked > 0
    assert n_masked > 10


@pytest.mark.parametrize("sector_count", [37, 181])  # one and three 64-bit words per set
def test_matches_reference_on_large_grid_and_other_params(sector_count):
    rng = np.random.default_rng(7)
    params = VFHParams(sector_count=sector_count, wide_opening_sectors=5, tau_low=0.5, tau_high=0.9)
    fast, ref = VFHPlus(params), BruteVFH(params)
    for _ in range(6):
        grid = make_scene(rng, shape=(100, 60), cell_m=0.008, y_max_m=0.396, max_pucks=20)
        target = float(rng.normal(0.0, 0.7))
        assert_same(
            fast.evaluate(grid, target, obstacle_labels=ALL_OBSTACLES),
            ref.step(grid, target, ALL_OBSTACLES),
        )


def test_choose_angle_and_evaluate_agree_and_share_state():
    rng = np.random.default_rng(3)
    scenes = [(make_scene(rng), float(rng.normal(0, 0.5))) for _ in range(30)]
    a, b = VFHPlus(), VFHPlus()
    for grid, target in scenes:
        angle = a.choose_angle(grid, target, obstacle_labels=ALL_OBSTACLES)
        res = b.evaluate(grid, target, obstacle_labels=ALL_OBSTACLES)
        assert angle == res.angle_rad
        assert a.state.binary_bits == b.state.binary_bits
        assert a.state.last_sector == b.state.last_sector


def test_geometry_cache_handles_changing_geometry():
    """Alternate two geometries in one instance; each must match its own reference."""
    rng = np.random.default_rng(11)
    fast, ref = VFHPlus(), BruteVFH()
    for step in range(12):
        if step % 2:
            grid = make_scene(rng)
        else:
            grid = make_scene(rng, shape=(50, 30), cell_m=0.012, x_min_m=0.01, y_max_m=0.29)
        assert_same(
            fast.evaluate(grid, 0.1, obstacle_labels=ALL_OBSTACLES),
            ref.step(grid, 0.1, ALL_OBSTACLES),
        )


def test_instances_with_the_same_parameters_share_one_geometry():
    """Robots of a swarm read one geometry table (built once); other parameters get
    their own, and each instance still matches the reference."""
    rng = np.random.default_rng(12)
    grid = make_scene(rng)
    a, b = VFHPlus(), VFHPlus()
    other = VFHPlus(VFHParams(enlargement_m=0.03))
    for v in (a, b, other):
        v.evaluate(grid, 0.1, obstacle_labels=ALL_OBSTACLES)
    (ga,), (gb,), (go,) = (list(v._geometries.values()) for v in (a, b, other))
    assert ga is gb and go is not ga
    fresh, ref = VFHPlus(VFHParams(enlargement_m=0.03)), BruteVFH(VFHParams(enlargement_m=0.03))
    assert_same(
        fresh.evaluate(grid, -0.2, obstacle_labels=ALL_OBSTACLES),
        ref.step(grid, -0.2, ALL_OBSTACLES),
    )


# ---------------------------------------------------------------------------
# Hand-made cases
# ---------------------------------------------------------------------------


def test_open_field_follows_target_sector():
    vfh = VFHPlus()
    res = vfh.evaluate(empty_grid(), 0.3, obstacle_labels=ALL_OBSTACLES)
    # index(0.3) = trunc(36 - 0.3 / 2.5deg) = trunc(29.1) = 29, angle 7 * 2.5 deg.
    assert res.target_sector == 29
    assert res.candidates == (4, 68, 29)
    assert res.sector == 29
    assert res.angle_rad == pytest.approx(math.radians(17.5))
    assert not res.masked.any()


def test_target_behind_gives_border_candidates_and_ties_go_left():
    vfh = VFHPlus()
    res = vfh.evaluate(empty_grid(), math.pi, obstacle_labels=ALL_OBSTACLES)
    assert res.candidates == (4, 68)  # the target sector lies outside every opening
    assert res.costs[0] == pytest.approx(res.costs[1])
    assert res.sector == 4  # first minimum wins
    # The last choice now pulls the next decision to the same side.
    res2 = vfh.evaluate(empty_grid(), math.pi, obstacle_labels=ALL_OBSTACLES)
    assert res2.costs[0] < res2.costs[1]


def test_target_angle_is_wrapped():
    vfh = VFHPlus()
    res = vfh.evaluate(empty_grid(), 2 * math.pi - 0.3, obstacle_labels=ALL_OBSTACLES)
    unwrapped = VFHPlus().evaluate(empty_grid(), -0.3, obstacle_labels=ALL_OBSTACLES)
    assert res.target_sector == unwrapped.target_sector == 42  # trunc(36 + 0.3 / (pi / 72))
    assert res.sector == res.target_sector


def test_histogram_uses_max_not_sum():
    # Many cells at ~25 cm (m = 0.81 each) in one direction: a sum would exceed
    # tau_high, the max must stay in the hysteresis band (not blocked from zero).
    pts = [(0.25 * math.cos(a), 0.25 * math.sin(a)) for a in np.linspace(-0.02, 0.02, 5)]
    pts += [(0.252, 0.0), (0.248, 0.0)]
    res = VFHPlus().evaluate(grid_with_points(pts), 0.0, obstacle_labels=ALL_OBSTACLES)
    assert 0.70 < res.primary.max() < 0.85
    assert not res.binary.any()


def test_hysteresis_keeps_previous_value_until_reset():
    near = grid_with_points([(0.20, 0.0)])  # m = 1 - 0.04 * 3 = 0.88 > 0.85
    band = grid_with_points([(0.27, 0.0)])  # m = 0.78: inside the band
    far = grid_with_points([(0.32, 0.0)])  # m = 0.69 < 0.70
    vfh = VFHPlus()
    centre = 36
    assert not vfh.evaluate(band, 0.0, obstacle_labels=WALL_ROBOT_LABELS).binary[centre]
    assert vfh.evaluate(near, 0.0, obstacle_labels=WALL_ROBOT_LABELS).binary[centre]
    kept = vfh.evaluate(band, 0.0, obstacle_labels=WALL_ROBOT_LABELS)
    assert kept.binary[centre]
    assert kept.sector != centre  # straight ahead is still considered blocked
    assert not vfh.evaluate(far, 0.0, obstacle_labels=WALL_ROBOT_LABELS).binary[centre]
    vfh.evaluate(near, 0.0, obstacle_labels=WALL_ROBOT_LABELS)
    vfh.reset()
    assert vfh.state.binary_bits == 0
    assert not vfh.state.binary().any()
    assert vfh.state.last_sector == centre
    assert not vfh.evaluate(band, 0.0, obstacle_labels=WALL_ROBOT_LABELS).binary[centre]


def test_enlarged_sector_range():
    # One cell straight ahead at 20 cm: gamma = asin(2/20) = 5.74 deg.
    res = VFHPlus().evaluate(grid_with_points([(0.20, 0.0)]), 0.0, obstacle_labels=ALL_OBSTACLES)
    covered = np.flatnonzero(res.primary > 0)
    # index(+5.74deg) = trunc(36 - 2.30) = 33 ... index(-5.74deg) + 1 = trunc(38.3) + 1 = 39.
    assert covered.tolist() == list(range(33, 40))
    assert res.primary[33] == pytest.approx(1 - 0.04 * 3)


def test_left_mask_uses_smallest_positive_bearing_in_the_circle():
    # p1 and p2 lie inside the left circle (centre (-6.5, 12.5) cm, radius 17.5 cm),
    # p3 has a smaller bearing but lies outside it.  p2's bearing sets the limit.
    p1 = (0.06, 0.06)  # beta = 45 deg, 14.1 cm from the centre
    p2 = (0.05, 0.02)  # beta = 21.8 deg, 15.6 cm from the centre
    p3 = (0.15, 0.01)  # beta = 3.8 deg, 21.7 cm from the centre
    grid = grid_with_points([p1, p2, p3])
    res = VFHPlus().evaluate(grid, 0.0, obstacle_labels=ALL_OBSTACLES)
    beta = math.atan2(0.02, 0.05)
    angles = VFHParams().sector_angles_rad()
    expected_left_end = int(np.count_nonzero(angles > beta))
    assert res.mask_left_end == expected_left_end
    assert res.masked[:expected_left_end].all()
    assert res.mask_right_start == 73  # nothing in the right circle
    assert res.angle_rad is not None
    assert res.angle_rad < beta


def test_mask_ignores_cells_outside_the_circle_and_other_labels():
    # (0.12, 0.12): distance to (-0.065, 0.125) is 18.5 cm > 17.5 cm.
    outside = VFHPlus().evaluate(
        grid_with_points([(0.12, 0.12)]), 0.0, obstacle_labels=ALL_OBSTACLES
    )
    assert outside.mask_left_end == 0
    # A puck cell inside the right circle masks only when pucks are obstacles.
    puck = grid_with_points([(0.08, -0.05)], label=L.puck_label(2))
    with_pucks = VFHPlus().evaluate(puck, 0.0, obstacle_labels=ALL_OBSTACLES)
    without = VFHPlus().evaluate(puck, 0.0, obstacle_labels=WALL_ROBOT_LABELS)
    assert with_pucks.mask_right_start < 73
    assert without.mask_right_start == 73
    assert not without.masked.any()
    carried = VFHPlus().evaluate(
        puck, 0.0, obstacle_labels=obstacle_label_set(exclude_colour_index=2)
    )
    assert not carried.masked.any()


def test_narrow_opening_gives_its_middle():
    # Block everything except sectors 30..34 with a hand-made binary state, and
    # keep it with a ring of cells at 27 cm, whose magnitudes (0.74-0.81) lie in
    # the hysteresis band.
    vfh = VFHPlus()
    vfh.state.binary_bits = ((1 << 73) - 1) & ~(0b11111 << 30)
    assert np.flatnonzero(~vfh.state.binary()).tolist() == [30, 31, 32, 33, 34]
    ring = [(0.27 * math.cos(a), 0.27 * math.sin(a)) for a in np.linspace(-1.5, 1.5, 200)]
    grid = grid_with_points(ring)
    res = vfh.evaluate(grid, 0.0, obstacle_labels=WALL_ROBOT_LABELS)
    assert res.candidates == (32,)
    assert res.sector == 32


def test_fully_blocked_returns_none_and_keeps_last_choice():
    lab = np.zeros((62, 37), np.uint8)
    lab[:, 5:] = L.OBSTACLE
    grid = OccupancyGrid(lab, **TYPICAL_GEOMETRY)
    vfh = VFHPlus()
    vfh.choose_angle(empty_grid(), 0.5, obstacle_labels=WALL_ROBOT_LABELS)
    last = vfh.state.last_sector
    assert last != 36
    res = vfh.evaluate(grid, 0.0, obstacle_labels=WALL_ROBOT_LABELS)
    assert res.angle_rad is None
    assert res.sector is None
    assert res.candidates == ()
    assert vfh.state.last_sector == last
    assert vfh.steer(grid, 0.0, obstacle_labels=WALL_ROBOT_LABELS) == Command(0.5, math.pi / 2)


def test_steer_turns_to_freer_side_when_blocked():
    lab = np.zeros((62, 37), np.uint8)
    lab[:, 5:] = L.OBSTACLE
    lab[31:, 30:] = L.FLOOR  # fewer solid cells on the right
    grid = OccupancyGrid(lab, **TYPICAL_GEOMETRY)
    assert freer_side(grid) == -1
    assert VFHPlus().steer(grid, 0.0, obstacle_labels=WALL_ROBOT_LABELS) == Command(
        0.5, -math.pi / 2
    )


def test_steer_applies_turn_gain():
    grid = empty_grid()
    angle = VFHPlus().choose_angle(grid, 0.3, obstacle_labels=ALL_OBSTACLES)
    assert VFHPlus().steer(grid, 0.3, obstacle_labels=ALL_OBSTACLES) == Command(1.0, angle)
    original = VFHPlus(VFHParams(turn_gain=math.pi / 2))
    cmd = original.steer(grid, 0.3, obstacle_labels=ALL_OBSTACLES)
    assert cmd.turn_rad == pytest.approx(angle * math.pi / 2)


def test_vfh_command():
    assert vfh_command(0.25, free_side=-1) == Command(1.0, 0.25)
    assert vfh_command(0.25, free_side=1, turn_gain=2.0) == Command(1.0, 0.5)
    assert vfh_command(None, free_side=1) == Command(0.5, math.pi / 2)
    assert vfh_command(None, free_side=-1, blocked_forward=0.0) == Command(0.0, -math.pi / 2)
    with pytest.raises(ValueError, match="free_side"):
        vfh_command(None, free_side=0)


def test_freer_side_counts_walls_and_robots_only():
    lab = np.zeros((5, 4), np.uint8)
    assert freer_side(OccupancyGrid(lab, 0.01, 0.0, 0.02)) == 1  # tie -> left
    lab[0, :] = L.puck_label(0)  # pucks do not count
    lab[4, 0] = L.ROBOT
    assert freer_side(OccupancyGrid(lab, 0.01, 0.0, 0.02)) == 1
    lab[1, :2] = L.OBSTACLE
    assert freer_side(OccupancyGrid(lab, 0.01, 0.0, 0.02)) == -1
    # With 5 rows the middle row (2) belongs to the right half.
    lab[2, :] = L.OBSTACLE
    assert freer_side(OccupancyGrid(lab, 0.01, 0.0, 0.02)) == 1


def test_obstacle_label_set():
    assert obstacle_label_set(pucks=False) == {L.OBSTACLE, L.ROBOT}
    assert obstacle_label_set() == {L.OBSTACLE, L.ROBOT} | ALL_PUCK_LABELS
    homing = obstacle_label_set(exclude_colour_index=3)
    assert L.puck_label(3) not in homing
    assert L.puck_label(2) in homing
    assert L.UNSEEN not in homing
    assert L.FLOOR not in homing
    with pytest.raises(ValueError, match="exclude_colour_index"):
        obstacle_label_set(exclude_colour_index=8)


def test_obstacle_labels_accept_any_iterable():
    rng = np.random.default_rng(5)
    grid = make_scene(rng)
    a = VFHPlus().evaluate(grid, 0.1, obstacle_labels=[L.OBSTACLE, L.ROBOT])
    b = VFHPlus().evaluate(grid, 0.1, obstacle_labels=WALL_ROBOT_LABELS)
    np.testing.assert_array_equal(a.masked, b.masked)
    assert a.angle_rad == b.angle_rad


@given(st.integers(min_value=0, max_value=(1 << 200) - 1))
def test_runs_of_set_bits_against_a_loop_over_the_bits(bits):
    from behaviours.vfh import _runs_of_set_bits

    flags = [(bits >> k) & 1 for k in range(bits.bit_length() + 1)]
    runs = []
    for k, f in enumerate(flags):
        if f and (k == 0 or not flags[k - 1]):
            runs.append([k, k])
        elif f:
            runs[-1][1] = k
    assert _runs_of_set_bits(bits) == [tuple(r) for r in runs]


@given(
    st.sets(st.integers(0, 255), max_size=12),
    arrays(np.uint8, (7, 5), elements=st.integers(0, 255)),
)
def test_obstacle_cell_finder_against_isin(labels, lab):
    from behaviours.vfh import _obstacle_cell_finder

    expected = np.flatnonzero(np.isin(lab, sorted(labels)))
    np.testing.assert_array_equal(_obstacle_cell_finder(frozenset(labels))(lab), expected)
    for start in (0, 3, 256 - len(labels)):  # consecutive labels: the one-comparison test
        run = frozenset(range(start, start + len(labels)))
        expected = np.flatnonzero(np.isin(lab, sorted(run)))
        np.testing.assert_array_equal(_obstacle_cell_finder(run)(lab), expected)


@given(arrays(np.uint8, (7, 5), elements=st.integers(0, 255)))
def test_wall_or_robot_test_against_equality(lab):
    from behaviours.vfh import _is_wall_or_robot

    expected = (lab == L.OBSTACLE) | (lab == L.ROBOT)
    np.testing.assert_array_equal(_is_wall_or_robot(lab), expected)
    wide = lab.astype(np.int64) - 3  # other dtypes (negative labels too) take the slow test
    np.testing.assert_array_equal(_is_wall_or_robot(wide), (wide == 1) | (wide == 2))


@pytest.mark.parametrize("sector_count", [37, 73, 181])
def test_sector_sets_against_a_loop_over_the_cells(sector_count):
    """The packed per-cell sets, ORed over random obstacle cells, against sets built
    cell by cell from the geometry's own intervals, magnitudes and mask limits."""
    from behaviours.vfh import _sector_sets

    p = VFHParams(sector_count=sector_count)
    grid = empty_grid(**TYPICAL_GEOMETRY, shape=(62, 37))
    geo = VFHPlus(p)._geometry(grid, grid.labels)
    n = sector_count
    rng = np.random.default_rng(sector_count)
    for count in (0, 1, 5, 60, 600, grid.labels.size):
        cells = np.sort(rng.choice(grid.labels.size, count, replace=False))
        low = high = masked = 0
        for c in cells.tolist():
            if geo.covers[c]:
                interval = sum(1 << k for k in range(geo.first[c], geo.last[c] + 1))
                low |= interval if geo.magnitude[c] >= p.tau_low else 0
                high |= interval if geo.magnitude[c] > p.tau_high else 0
            masked |= sum(
                1 << k for k in range(n) if k < geo.left_end[c] or k >= geo.right_start[c]
            )
        assert _sector_sets(geo, cells) == (low, high, masked)


def test_steer_commands_are_vfh_command_of_every_sector_and_side():
    from behaviours.vfh import _steer_commands

    for p in (VFHParams(), VFHParams(turn_gain=math.pi / 2, blocked_forward=0.25)):
        vfh = VFHPlus(p)
        angles = p.sector_angles_rad().tolist()
        by_sector, blocked = _steer_commands(p, angles)
        kw = {"turn_gain": p.turn_gain, "blocked_forward": p.blocked_forward}
        assert by_sector == tuple(vfh_command(a, free_side=1, **kw) for a in angles)
        assert blocked == {s: vfh_command(None, free_side=s, **kw) for s in (1, -1)}
        assert vfh._commands == by_sector


def test_steer_is_vfh_command_of_choose_angle_on_scenes():
    """steer's precomputed Commands against the plain composition it replaces."""
    rng = np.random.default_rng(21)
    a, b = VFHPlus(VFHParams(turn_gain=1.3)), VFHPlus(VFHParams(turn_gain=1.3))
    for _ in range(60):
        grid = make_scene(rng)
        target = float(rng.normal(0.0, 0.8))
        angle = a.choose_angle(grid, target, obstacle_labels=ALL_OBSTACLES)
        side = 1 if angle is not None else freer_side(grid)
        expected = vfh_command(angle, free_side=side, turn_gain=1.3)
        assert b.steer(grid, target, obstacle_labels=ALL_OBSTACLES) == expected


def test_result_arrays_are_read_only_and_state_is_independent():
    vfh = VFHPlus()
    res = vfh.evaluate(grid_with_points([(0.2, 0.0)]), 0.0, obstacle_labels=ALL_OBSTACLES)
    with pytest.raises(ValueError, match="read-only"):
        res.binary[0] = True
    vfh.reset()  # changing the state must not change the result
    assert res.binary[36]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"sector_count": 72}, "sector_count"),
        ({"tau_low": 0.9, "tau_high": 0.8}, "tau_low"),
        ({"magnitude_range_m": 0.0}, "magnitude_range_m"),
        ({"mask_radius_m": -1.0}, "mask_radius_m"),
        ({"weight_last": -1.0}, "weight_last"),
        ({"wide_opening_sectors": 0}, "wide_opening_sectors"),
        ({"blocked_forward": 2.0}, "blocked_forward"),
        ({"turn_gain": math.inf}, "turn_gain"),
    ],
)
def test_params_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        VFHParams(**kwargs)


def test_input_validation():
    vfh = VFHPlus()
    grid = empty_grid()
    with pytest.raises(ValueError, match="target_rad"):
        vfh.choose_angle(grid, math.nan, obstacle_labels=ALL_OBSTACLES)
    bad = OccupancyGrid(np.zeros((4, 4), np.int64), 0.01, 0.0, 0.0)
    with pytest.raises(ValueError, match="uint8"):
        vfh.choose_angle(bad, 0.0, obstacle_labels=ALL_OBSTACLES)
    with pytest.raises(ValueError, match="cell_m"):
        vfh.choose_angle(empty_grid(cell_m=0.0), 0.0, obstacle_labels=ALL_OBSTACLES)
    with pytest.raises(ValueError, match="obstacle_labels"):
        vfh.choose_angle(grid, 0.0, obstacle_labels={300})
    with pytest.raises(ValueError, match="params"):
        VFHPlus({"turn_gain": 1.0})  # type: ignore[arg-type]


def test_doctests():
    import doctest

    import behaviours.vfh

    assert doctest.testmod(behaviours.vfh).failed == 0


def test_default_params_are_the_originals_in_metres():
    p = VFHParams()
    assert p.sector_count == 73
    assert math.degrees(p.sector_width_rad) == pytest.approx(2.5)
    assert p.magnitude_range_m**2 * 1e4 == pytest.approx(3333.33, rel=1e-5)  # cm^2
    assert p.enlargement_m == pytest.approx(0.02)
    assert (p.tau_low, p.tau_high) == (0.70, 0.85)
    assert (p.turn_centre_x_m, p.turn_centre_y_m) == (-0.065, 0.125)
    assert p.mask_radius_m == pytest.approx(0.175)
    assert p.wide_opening_sectors == 8
    assert (p.weight_target, p.weight_straight, p.weight_last) == (5.0, 2.0, 3.0)
    assert p.turn_gain == 1.0  # bug 2: the original's pi/2 is not the default
    assert p.blocked_forward == 0.5
