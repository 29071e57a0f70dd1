"""Integer labels shared by label images, the occupancy grid and simulators.

A label image is an ``(H, W) uint8`` array with one of these values per pixel.
Puck colour ``k`` (its index in the palette's puck list, 0-7) has the label
``PUCK_BASE + k``.
"""

from __future__ import annotations

FLOOR = 0
"""Floor, or nothing of interest (the original's NOTHING)."""
OBSTACLE = 1
"""Walls and anything black (the original's WALL)."""
ROBOT = 2
"""Another robot's visible body."""
PUCK_BASE = ROBOT + 1
"""Label of puck colour 0 (3); colour ``k`` is ``PUCK_BASE + k``.  It follows ``ROBOT``,
so that the labels of robots and pucks are one range (perception finds both at once)."""
MAX_PUCK_COLOURS = 8
UNSEEN = 255
"""A pixel that does not see the floor, or a grid cell that no pixel fills."""

DEFAULT_PUCK_COLOURS = ("red", "green", "yellow", "magenta", "cyan", "orange", "purple", "lime")
"""Puck colour names, in index order, used when no palette names them."""


def puck_label(colour_index: int) -> int:
    """Return the label of puck colour ``colour_index`` (0-7).

    Examples
    --------
    >>> puck_label(1)
    4
    """
    if not 0 <= colour_index < MAX_PUCK_COLOURS:
        raise ValueError(f"colour_index must be in 0..{MAX_PUCK_COLOURS - 1}, got {colour_index}")
    return PUCK_BASE + colour_index


def is_puck_label(label: int) -> bool:
    """Return True when ``label`` is a puck colour label."""
    return PUCK_BASE <= label < PUCK_BASE + MAX_PUCK_COLOURS
