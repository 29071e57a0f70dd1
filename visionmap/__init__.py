"""visionmap: from a robot's camera image to its local map.

Calibration of a fisheye camera against the floor, colour segmentation,
blobs and pucks, the occupancy grid, gripper state and puck clusters.
"""

from visionmap import calibration, labels
from visionmap.clusters import LINK_DISTANCE_M, find_clusters, largest_cluster, smallest_cluster
from visionmap.geometry import PUCK_DIAMETER_M
from visionmap.palette import Palette, builtin_palette_path, load_palette
from visionmap.perceive import PerceptionParams, perceive, perceive_labels, segment
from visionmap.types import Cluster, LocalMap, OccupancyGrid, Puck

__all__ = [
    "LINK_DISTANCE_M",
    "PUCK_DIAMETER_M",
    "Cluster",
    "LocalMap",
    "OccupancyGrid",
    "Palette",
    "PerceptionParams",
    "Puck",
    "builtin_palette_path",
    "calibration",
    "find_clusters",
    "labels",
    "largest_cluster",
    "load_palette",
    "perceive",
    "perceive_labels",
    "segment",
    "smallest_cluster",
]
