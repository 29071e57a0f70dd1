"""What a learning policy observes: a robot's own perception, encoded as fixed-size arrays.

Everything here comes from a robot's :class:`behaviours.contract.Observation`,
the one a behaviour gets in the trial loop; nothing comes from the world.  Per
robot, the observation is a ``Dict`` of ``Box`` es:

``map`` : (2 + C, rows, cols) float32 in [0, 1] (``obs_type: map``)
    The local map as an egocentric grid in the robot frame (x forward, y left):
    cell ``(i, j)`` covers ``x`` in ``[j, j + 1) * cell_m`` and ``y`` in
    ``side_m - [i + 1, i) * cell_m``, so row 0 is the left-most strip, as in
    :class:`visionmap.types.OccupancyGrid`.  Channels:

    0. obstacle: the share of the cell's occupancy-grid cells that hold a wall
       or another robot;
    1. seen: the share that the camera sees (any label but ``UNSEEN``);
    2 + k. puck colour k: 1 where a perceived puck of colour k has its centre in
       the cell (pucks held by other robots are already removed by perception;
       the robot's own carried puck is not drawn: ``carrying`` says it).

``image`` : (H, W, 3) or (H, W) uint8 (``obs_type: image``, instead of ``map``)
    The raw camera image: BGR, or a label image (``visionmap.labels``) for the
    simulator's projected camera.
``carrying`` : (C,) float32 in {0, 1}
    One-hot colour of the carried puck; all zeros when the gripper is empty.
``pose`` : (5,) float32 in [-1, 1]
    ``x / h, y / h, cos(theta), sin(theta), known``, with ``h`` the arena's half
    width: the robot's pose in the arena frame where the platform localises it
    (as CACHECONS uses it for its cache points), and ``known = 1``; all zeros
    where the platform does not localise.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import lru_cache

import numpy as np
from gymnasium import spaces

from behaviours.contract import Observation
from tools.rl.config import MapConfig
from visionmap import labels as L


def map_channels(n_colours: int) -> tuple[str, ...]:
    """Names of the map observation's channels, in order.

    Examples
    --------
    >>> map_channels(2)
    ('obstacle', 'seen', 'puck_0', 'puck_1')
    """
    return ("obstacle", "seen", *(f"puck_{k}" for k in range(n_colours)))


def robot_space(
    n_colours: int, grid: MapConfig, *, image_shape: tuple[int, ...] | None = None
) -> spaces.Dict:
    """The observation space of one robot: ``map`` (or ``image`` where ``image_shape`` is
    given), ``carrying`` and ``pose``."""
    first: dict[str, spaces.Space] = {}
    if image_shape is None:
        rows, cols = grid.shape
        first["map"] = spaces.Box(0.0, 1.0, (2 + n_colours, rows, cols), np.float32)
    else:
        first["image"] = spaces.Box(0, 255, image_shape, np.uint8)
    return spaces.Dict(
        {
            **first,
            "carrying": spaces.Box(0.0, 1.0, (n_colours,), np.float32),
            "pose": spaces.Box(-1.0, 1.0, (5,), np.float32),
        }
    )


def stacked_space(space: spaces.Dict, n_robots: int) -> spaces.Dict:
    """``space`` with a leading robot axis on every field (one policy for all robots)."""
    out = {}
    for key, box in space.spaces.items():
        if not isinstance(box, spaces.Box):
            raise TypeError(f"space[{key!r}]: must be a Box, got {type(box).__name__}")
        out[key] = spaces.Box(
            np.broadcast_to(box.low, (n_robots, *box.shape)).copy(),
            np.broadcast_to(box.high, (n_robots, *box.shape)).copy(),
            (n_robots, *box.shape),
            box.dtype,  # type: ignore[arg-type]
        )
    return spaces.Dict(out)


def encode_maps(observations: Sequence[Observation], grid: MapConfig, n_colours: int) -> np.ndarray:
    """The ``map`` field of every robot's observation: ``(R, 2 + n_colours, rows, cols) float32``.

    One call for all robots (each numpy call then serves every robot).  A robot
    whose platform does not perceive (no ``local_map``) gets an empty map."""
    rows, cols = grid.shape
    n_cells = rows * cols
    out = np.zeros((len(observations), 2 + n_colours, rows, cols), np.float32)
    for geometry, robots in _by_geometry(observations).items():
        cell, inside, inverse_count = _cell_index(geometry, grid)
        labels = np.stack([observations[r].local_map.grid.labels.ravel()[inside] for r in robots])
        slots = cell + n_cells * np.arange(len(robots))[:, None]
        for channel, table in ((0, _OBSTACLE), (1, _SEEN)):
            share = np.bincount(
                slots.ravel(), weights=table[labels].ravel(), minlength=len(robots) * n_cells
            )
            out[robots, channel] = (share.reshape(len(robots), n_cells) * inverse_count).reshape(
                len(robots), rows, cols
            )
    for r, obs in enumerate(observations):
        if obs.local_map is None:
            continue
        for p in obs.local_map.pucks:
            if p.in_gripper:
                continue
            x, y = p.xy_m
            j = math.floor(x / grid.cell_m)
            i = math.floor((grid.side_m - y) / grid.cell_m)
            if 0 <= i < rows and 0 <= j < cols:
                out[r, 2 + p.colour_index, i, j] = 1.0
    return out


_OBSTACLE = np.zeros(256)
_OBSTACLE[[L.OBSTACLE, L.ROBOT]] = 1.0
_OBSTACLE.flags.writeable = False
_SEEN = np.ones(256)
_SEEN[L.UNSEEN] = 0.0
_SEEN.flags.writeable = False


def _by_geometry(
    observations: Sequence[Observation],
) -> dict[tuple[int, int, float, float, float], list[int]]:
    """The robots that perceive, grouped by their occupancy grid's geometry."""
    groups: dict[tuple[int, int, float, float, float], list[int]] = {}
    for r, obs in enumerate(observations):
        if obs.local_map is not None:
            g = obs.local_map.grid
            groups.setdefault((*g.shape, g.cell_m, g.x_min_m, g.y_max_m), []).append(r)
    return groups


@lru_cache(maxsize=16)
def _cell_index(
    geometry: tuple[int, int, float, float, float], grid: MapConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Which observation cell each occupancy-grid cell falls in.

    Returns ``(cell, inside, inverse_count)``: ``inside`` is a boolean mask over
    the flattened occupancy grid (the cells whose centre falls inside the
    observation grid), ``cell`` the flat observation-cell index of each of
    those, and ``inverse_count`` one over the number of occupancy-grid cells in
    each observation cell (0 where none).  The occupancy grid's geometry is the
    platform's and does not change during an episode, so this is computed once
    per geometry."""
    g_rows, g_cols, g_cell, x_min, y_max = geometry
    rows, cols = grid.shape
    x = x_min + np.arange(g_cols) * g_cell
    y = y_max - np.arange(g_rows) * g_cell
    j = np.floor(x / grid.cell_m).astype(int)
    i = np.floor((grid.side_m - y) / grid.cell_m).astype(int)
    ii, jj = np.meshgrid(i, j, indexing="ij")
    inside = (ii >= 0) & (ii < rows) & (jj >= 0) & (jj < cols)
    cell = (ii * cols + jj)[inside]
    count = np.bincount(cell, minlength=rows * cols).astype(float)
    inverse_count = np.divide(1.0, count, out=np.zeros_like(count), where=count > 0)
    for a in (cell, inside, inverse_count):
        a.flags.writeable = False
    return cell, inside.ravel(), inverse_count


def encode_carrying(obs: Observation, colours: tuple[str, ...]) -> np.ndarray:
    """The ``carrying`` field: one-hot colour of the carried puck, ``(C,) float32``."""
    out = np.zeros(len(colours), np.float32)
    lm = obs.local_map
    if lm is not None and lm.carried is not None:
        out[colours.index(lm.carried)] = 1.0
    return out


def encode_pose(obs: Observation, half_width_m: float) -> np.ndarray:
    """The ``pose`` field: ``x / h, y / h, cos, sin, known``, ``(5,) float32``."""
    if obs.pose_m_rad is None:
        return np.zeros(5, np.float32)
    x, y, theta = obs.pose_m_rad
    x, y = (min(max(v / half_width_m, -1.0), 1.0) for v in (x, y))
    return np.array([x, y, math.cos(theta), math.sin(theta), 1.0], np.float32)


def encode_image(obs: Observation, shape: tuple[int, ...]) -> np.ndarray:
    """The ``image`` field: the camera image, checked against the space's shape."""
    if obs.image is None or obs.image.shape != shape or obs.image.dtype != np.uint8:
        got = None if obs.image is None else (obs.image.shape, str(obs.image.dtype))
        raise ValueError(f"obs_type image: the platform gave {got}, the space is {shape} uint8")
    return obs.image


__all__ = [
    "encode_carrying",
    "encode_image",
    "encode_maps",
    "encode_pose",
    "map_channels",
    "robot_space",
    "stacked_space",
]
