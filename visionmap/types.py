"""Result types of the perception pipeline: pucks, clusters, the occupancy grid, the local map.

All ground coordinates are metres in the robot frame: x forward, y left, origin
on the floor below the camera.  Pixel coordinates are ``(u, v) = (column, row)``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from visionmap import labels as L


def _instance_without_init(cls: type, fields: dict) -> Any:
    """An instance of the frozen dataclass ``cls`` holding ``fields``, made without
    running its ``__init__``.

    For perception's hot path only.  A frozen dataclass's ``__init__`` sets each field
    through ``object.__setattr__``, which makes a ``Puck`` or a ``Cluster`` cost about
    1.5 us more than filling its ``__dict__`` does; a control step of 4 robots builds
    50 to 100 of them, 5 to 10 % of the step.  Safe only for the result types of this
    module, which have no ``__post_init__``, and only with every field given
    (``tests/test_perception.py`` checks both against the real constructors).
    """
    o: Any = object.__new__(cls)
    o.__dict__.update(fields)
    return o


@dataclass(frozen=True)
class Puck:
    """One perceived puck.

    Attributes
    ----------
    xy_m : (float, float)
        Ground position in the robot frame, metres.
    colour : str
        Colour name from the palette.
    colour_index : int
        Index of the colour in the palette's puck list (label ``PUCK_BASE + index``).
    uv_px : (float, float)
        Blob centroid in the image.
    area_px : int
        Blob area in pixels.
    in_gripper : bool
        True for the blob that sits in the robot's own gripper hole.
    """

    xy_m: tuple[float, float]
    colour: str
    colour_index: int
    uv_px: tuple[float, float] = (float("nan"), float("nan"))
    area_px: int = 0
    in_gripper: bool = False


@dataclass(frozen=True)
class Cluster:
    """A connected component of the puck graph of one colour.

    Attributes
    ----------
    colour, colour_index
        The colour shared by every member.
    size : int
        Number of pucks (the paper's ``size(G)``); single pucks are clusters of size 1.
    centroid_m : (float, float)
        Mean position of the members, in the frame of the pucks (robot or world).
    members : tuple of int
        Indices of the member pucks in the list the clusters were built from.
    degrees : tuple of int
        Graph degree of each member, in the order of ``members``.
    contains_gripper : bool
        True when a member is the puck in the robot's own gripper.
    """

    colour: str
    colour_index: int
    size: int
    centroid_m: tuple[float, float]
    members: tuple[int, ...] = ()
    degrees: tuple[int, ...] = ()
    contains_gripper: bool = False


@dataclass(frozen=True, eq=False)
class OccupancyGrid:
    """Occupancy grid in the robot frame, one integer label per cell.

    Cell ``(i, j)`` has its centre at ``x = x_min_m + j * cell_m`` and
    ``y = y_max_m - i * cell_m``: row 0 is the left-most strip, as in the
    original LocalMap.  Cells that no pixel fills hold ``labels.UNSEEN``.

    Attributes
    ----------
    labels : (rows, cols) uint8
    cell_m : float
    x_min_m, y_max_m : float
        Centre of cell ``(0, 0)``.
    """

    labels: np.ndarray
    cell_m: float
    x_min_m: float
    y_max_m: float

    @property
    def shape(self) -> tuple[int, int]:
        return self.labels.shape  # type: ignore[return-value]

    def cell_centres_m(self) -> tuple[np.ndarray, np.ndarray]:
        """Return ``(x, y)``, each ``(rows, cols) float64``, the cell centres in metres."""
        rows, cols = self.labels.shape
        x = self.x_min_m + np.arange(cols) * self.cell_m
        y = self.y_max_m - np.arange(rows) * self.cell_m
        return np.broadcast_to(x, (rows, cols)), np.broadcast_to(y[:, None], (rows, cols))

    def index_of(self, xy_m: np.ndarray) -> np.ndarray:
        """Return ``(N, 2) int`` cell indices ``(i, j)`` of ground points ``(N, 2)`` m.

        Indices may fall outside the grid; compare against ``shape`` before use.
        """
        xy = np.asarray(xy_m, dtype=float).reshape(-1, 2)
        j = np.floor(0.5 + (xy[:, 0] - self.x_min_m) / self.cell_m).astype(int)
        i = np.floor(0.5 + (self.y_max_m - xy[:, 1]) / self.cell_m).astype(int)
        return np.stack([i, j], axis=1)

    def points_with(self, label_set: Sequence[int]) -> np.ndarray:
        """Return ``(N, 2) float64`` centres of the cells whose label is in ``label_set``."""
        mask = np.isin(self.labels, np.asarray(label_set, dtype=np.uint8))
        i, j = np.nonzero(mask)
        return np.stack([self.x_min_m + j * self.cell_m, self.y_max_m - i * self.cell_m], axis=1)


@dataclass(frozen=True, eq=False)
class LocalMap:
    """What one robot perceives in one image: the paper's local map (section 2.2).

    Attributes
    ----------
    grid : OccupancyGrid
    pucks : tuple of Puck
        Visible pucks, after removing those held by other robots.  The puck in the
        robot's own gripper is included (``in_gripper=True``) whenever it is seen.
    clusters : tuple of Cluster
        Clusters of ``pucks`` (indices in ``Cluster.members`` refer to ``pucks``).
    carried : str or None
        Colour name of the carried puck, or None.
    hole_fraction : float
        Fraction of gripper-hole pixels covered by the best puck colour.
    removed_near_robot : int
        How many pucks were dropped because they lie next to another robot.
    colours : tuple of str
        The palette's puck colour names, by index.
    """

    grid: OccupancyGrid
    pucks: tuple[Puck, ...]
    clusters: tuple[Cluster, ...]
    carried: str | None = None
    hole_fraction: float = 0.0
    removed_near_robot: int = 0
    colours: tuple[str, ...] = field(default=L.DEFAULT_PUCK_COLOURS)

    @property
    def carried_cluster(self) -> Cluster | None:
        """The cluster that holds the gripper puck while carrying, else None."""
        if self.carried is None:
            return None
        for c in self.clusters:
            if c.contains_gripper:
                return c
        return None

    @property
    def gripper_puck(self) -> Puck | None:
        """The puck seen in the gripper hole, if any."""
        for p in self.pucks:
            if p.in_gripper:
                return p
        return None

    def pucks_xy_m(self) -> np.ndarray:
        """Return ``(N, 2) float64`` puck positions."""
        if not self.pucks:
            return np.zeros((0, 2))
        return np.array([p.xy_m for p in self.pucks], dtype=float)
