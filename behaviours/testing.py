"""Hand-made local maps and observations, for conformance checks and tests of behaviours."""

from __future__ import annotations

import math

import numpy as np

from behaviours.contract import Observation
from visionmap import labels as L
from visionmap.clusters import find_clusters
from visionmap.types import LocalMap, OccupancyGrid, Puck

COLOURS = ("red", "green")
GRID_SHAPE = (62, 37)
X_MIN_M = 0.0
Y_MAX_M = 0.305


def empty_grid(
    *, wall_x_m: float | None = None, shape: tuple[int, int] = GRID_SHAPE
) -> OccupancyGrid:
    """A floor grid like the original's 62x37 one (x 0-0.36 m, y +-0.305 m), with an
    optional wall across at ``wall_x_m``."""
    lab = np.full(shape, L.FLOOR, np.uint8)
    if wall_x_m is not None:
        j = round((wall_x_m - X_MIN_M) / 0.01)
        lab[:, max(j, 0) :] = L.OBSTACLE
    return OccupancyGrid(labels=lab, cell_m=0.01, x_min_m=X_MIN_M, y_max_m=Y_MAX_M)


def local_map(
    pucks: list[tuple[float, float, int]] = (),  # type: ignore[assignment]
    *,
    carried: int | None = None,
    grid: OccupancyGrid | None = None,
    colours: tuple[str, ...] = COLOURS,
) -> LocalMap:
    """A local map with pucks ``(x, y, colour_index)``; ``carried`` puts a puck of that
    colour in the gripper (at x = 6.12 cm)."""
    g = grid or empty_grid()
    ps = [Puck(xy_m=(x, y), colour=colours[k], colour_index=k) for x, y, k in pucks]
    if carried is not None:
        ps.append(
            Puck(xy_m=(0.0612, 0.0), colour=colours[carried], colour_index=carried, in_gripper=True)
        )
    xy = np.array([p.xy_m for p in ps], float).reshape(-1, 2)
    ci = np.array([p.colour_index for p in ps], int)
    grip = np.array([p.in_gripper for p in ps], bool)
    lab = g.labels.copy()
    for p in ps:
        if not p.in_gripper:
            i, j = g.index_of(np.array([p.xy_m]))[0]
            if 0 <= i < lab.shape[0] and 0 <= j < lab.shape[1]:
                lab[max(i - 2, 0) : i + 3, max(j - 2, 0) : j + 3] = L.PUCK_BASE + p.colour_index
    grid2 = OccupancyGrid(labels=lab, cell_m=g.cell_m, x_min_m=g.x_min_m, y_max_m=g.y_max_m)
    return LocalMap(
        grid=grid2,
        pucks=tuple(ps),
        clusters=find_clusters(xy, ci, colours=colours, gripper=grip),
        carried=None if carried is None else colours[carried],
        hole_fraction=0.6 if carried is not None else 0.0,
        colours=colours,
    )


def observation_sequence(n: int, *, seed: int = 0) -> list[Observation]:
    """A varied, deterministic sequence: empty views, scattered pucks, clusters, walls,
    carrying, on a robot driving in a circle."""
    rng = np.random.default_rng(seed)
    out = []
    for t in range(n):
        kind = t % 6
        if kind == 0:
            lm = local_map()
        elif kind == 1:
            lm = local_map([(0.2, 0.05, 0), (0.25, -0.1, 1)], grid=empty_grid(wall_x_m=0.33))
        elif kind == 2:
            lm = local_map([(0.15, 0.0, 0), (0.22, 0.0, 0), (0.29, 0.0, 0), (0.2, 0.2, 1)])
        elif kind == 3:
            lm = local_map([(0.11, 0.0, 0)], carried=0)
        elif kind == 4:
            lm = local_map([(0.3, -0.2, 1)], carried=1, grid=empty_grid(wall_x_m=0.2))
        else:
            xs = rng.uniform(0.08, 0.34, 4)
            ys = rng.uniform(-0.25, 0.25, 4)
            lm = local_map(
                [
                    (float(x), float(y), int(k))
                    for x, y, k in zip(xs, ys, rng.integers(0, 2, 4), strict=True)
                ]
            )
        a = 0.05 * t
        pose = (0.5 * math.cos(a), 0.5 * math.sin(a), a + math.pi / 2)
        out.append(Observation(image=None, pose_m_rad=pose, step=t, local_map=lm))
    return out
