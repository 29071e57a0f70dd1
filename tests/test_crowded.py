"""Swarms of every size the config accepts: crowded placement, its pair test, and short
trials from 7 to 256 robots."""

import csv
import json
import logging
import math

import numpy as np
import pytest

from platforms.pybullet_sim.arena import Arena
from platforms.pybullet_sim.physics import PhysicsWorld
from platforms.pybullet_sim.placement import PLACEMENT_MARGIN_M
from platforms.pybullet_sim.robot import robot_clearance, rotate
from platforms.pybullet_sim.separation import (
    CONVEX_OUTLINE,
    outline_penetrations,
    separate_robots,
)
from tools.config import config_from_dict
from tools.trial import run_trial

logging.getLogger("platforms.pybullet_sim").setLevel(logging.ERROR)


# ------------------------------------------------------------------ the pair test
def _world_outline(pose) -> np.ndarray:
    return np.asarray(pose[:2]) + rotate(CONVEX_OUTLINE, pose[2])


def _inside(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Points strictly inside a convex counter-clockwise polygon, edge by edge."""
    ok = np.ones(len(points), bool)
    for a, b in zip(poly, np.roll(poly, -1, axis=0), strict=True):
        ok &= (b[0] - a[0]) * (points[:, 1] - a[1]) - (b[1] - a[1]) * (points[:, 0] - a[0]) > 0
    return ok


def _overlap_oracle(pa, pb) -> bool:
    """Two convex outlines overlap if points on one's boundary (dense) lie inside the other."""
    a, b = _world_outline(pa), _world_outline(pb)
    t = np.linspace(0.0, 1.0, 60, endpoint=False)[:, None]

    def boundary(poly):
        return np.vstack([p + t * (q - p) for p, q in zip(poly, np.roll(poly, -1, 0), strict=True)])

    return bool(_inside(boundary(a), b).any() or _inside(boundary(b), a).any())


def test_outline_penetrations_agree_with_a_point_in_polygon_oracle():
    rng = np.random.default_rng(5)
    poses = np.column_stack([rng.uniform(-0.25, 0.25, (400, 2)), rng.uniform(-4, 4, 400)])
    pairs = np.arange(400).reshape(-1, 2)
    depth, axis = outline_penetrations(poses, pairs)
    disagree = 0
    for (a, b), d in zip(pairs, depth, strict=True):
        if abs(d) > 1e-3:  # the oracle's boundary samples are ~4 mm apart
            disagree += _overlap_oracle(poses[a], poses[b]) != (d > 0)
    assert disagree == 0
    assert np.allclose(np.hypot(*axis.T), 1.0)


def test_moving_along_the_axis_by_the_depth_just_separates_a_pair():
    rng = np.random.default_rng(6)
    poses = np.column_stack([rng.uniform(-0.1, 0.1, (200, 2)), rng.uniform(-4, 4, 200)])
    pairs = np.arange(200).reshape(-1, 2)
    depth, axis = outline_penetrations(poses, pairs)
    for (a, b), d, u in zip(pairs, depth, axis, strict=True):
        if d <= 2e-3:
            continue
        pb = poses[b].copy()
        pb[:2] += (d + 1e-6) * u
        assert outline_penetrations(np.vstack([poses[a], pb]), np.array([[0, 1]]))[0][0] <= 1e-9
        pb[:2] -= 2e-3 * u
        assert outline_penetrations(np.vstack([poses[a], pb]), np.array([[0, 1]]))[0][0] > 0


# ------------------------------------------------------------------ crowded placement
def _assert_apart(poses: np.ndarray, arena: Arena) -> None:
    """No robot's real outline (hull, shoulders, gripper disc) reaches into another's, and
    every outline is inside the wall."""
    for k, pose in enumerate(poses):
        ring = _world_outline(pose)
        others = np.delete(poses, k, axis=0)
        assert robot_clearance(ring, others).min() > 0.0, k
        assert arena.sdf(ring).max() < 0.0, k


@pytest.mark.parametrize(("n", "scale"), [(64, 1.0), (75, 1.0), (256, 2.0)])
def test_separated_robots_are_apart_and_inside(n, scale):
    arena = Arena.scaled(scale)
    rng = np.random.default_rng(n)
    h = arena.half_width_m
    drawn = np.column_stack([rng.uniform(-h, h, (n, 2)), rng.uniform(0, 2 * math.pi, n)])
    got = separate_robots(drawn, arena, margin_m=PLACEMENT_MARGIN_M, origin_clearance_m=0.11)
    assert got is not None
    assert np.array_equal(got[:, 2], drawn[:, 2])  # headings kept
    _assert_apart(got, arena)
    assert arena.sdf(got[:, :2]).max() <= -0.11 + 1e-9


def test_64_robots_start_apart_in_the_standard_arena_and_the_same_every_time():
    with PhysicsWorld(n_robots=64, n_pucks=40, seed=2, visuals=False) as w:
        poses, pucks = w.robot_poses(), w.puck_positions_m()
        _assert_apart(poses, w.arena)
        assert robot_clearance(pucks, poses).min() > 0.0315
        w.reset(2)
        assert np.array_equal(w.robot_poses(), poses)
        assert np.array_equal(w.puck_positions_m(), pucks)


def test_too_many_robots_name_the_smallest_arena_that_fits():
    pattern = r"n_robots: 256 robots .* at most 75 robots fit; the smallest arena that fits is "
    with pytest.raises(ValueError, match=pattern) as err:
        PhysicsWorld(n_robots=256, n_pucks=40, seed=0, visuals=False)
    scale = float(str(err.value).rsplit("arena_scale=", 1)[1])
    with PhysicsWorld(n_robots=256, n_pucks=40, arena_scale=scale, seed=0, visuals=False) as w:
        _assert_apart(w.robot_poses(), w.arena)
    with pytest.raises(ValueError, match="too many"):
        PhysicsWorld(n_robots=256, n_pucks=40, arena_scale=scale - 0.05, seed=0, visuals=False)


# ------------------------------------------------------------------ short trials
def _trial(tmp_path, n, *, steps=30, scale=1.0, camera="projected", pucks=40, seed=0):
    cfg = config_from_dict(
        {
            "robots": {"count": n},
            "pucks": {"count": pucks, "colours": 2},
            "arena": {"scale": scale},
            "camera": {"type": camera},
            "steps": steps,
            "seed": seed,
            "outputs": {"every": 10, "snapshots": [], "progress": False, "trace_every": 0},
        }
    )
    out = tmp_path / f"r{n}_{camera}_{seed}"
    result = run_trial(cfg, out)
    with open(out / "robots.csv") as fh:
        rows = list(csv.DictReader(fh))
    return result.summary, rows, out


@pytest.mark.parametrize("n", [7, 8, 16, 64])
def test_short_trials_run_at_every_swarm_size(tmp_path, n):
    summary, rows, _ = _trial(tmp_path, n)
    assert summary["status"] == "complete"
    assert summary["steps_done"] == 30
    assert summary["faults"] == {"escapes": 0, "flips": 0, "overlaps": 0}
    assert sorted({int(r["robot"]) for r in rows}) == list(range(n))
    moved = {
        int(r["robot"])
        for r in rows
        if r["step"] == "30"
        and any(
            math.hypot(float(r["x_m"]) - float(s["x_m"]), float(r["y_m"]) - float(s["y_m"])) > 0.005
            for s in rows
            if s["step"] == "0" and s["robot"] == r["robot"]
        )
    }
    assert len(moved) >= n // 2  # the swarm drives, crowded or not


def test_the_rendered_camera_runs_at_8_robots(tmp_path):
    summary, rows, _ = _trial(tmp_path, 8, steps=10, camera="rendered")
    assert summary["status"] == "complete"
    assert summary["faults"] == {"escapes": 0, "flips": 0, "overlaps": 0}
    assert sorted({int(r["robot"]) for r in rows}) == list(range(8))


def test_a_crowded_trial_is_the_same_every_time(tmp_path):
    first = _trial(tmp_path / "a", 64, steps=20)
    again = _trial(tmp_path / "b", 64, steps=20)
    for name in ("metrics.csv", "robots.csv", "pucks.csv"):
        assert (first[2] / name).read_bytes() == (again[2] / name).read_bytes(), name


@pytest.mark.slow
def test_the_config_limit_of_256_robots_runs(tmp_path):
    summary, rows, out = _trial(tmp_path, 256, steps=5, scale=2.0, pucks=80)
    assert summary["status"] == "complete"
    assert summary["faults"] == {"escapes": 0, "flips": 0, "overlaps": 0}
    assert len({r["robot"] for r in rows}) == 256
    assert json.loads((out / "summary.json").read_text())["steps_done"] == 5
