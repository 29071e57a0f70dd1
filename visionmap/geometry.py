"""The physical dimensions of the paper's world: pucks and the arena.

Defined once here, at the bottom layer, so that perception, behaviours,
platforms and tools all import the same numbers (REFERENCE sections 1-2).
Lengths are metres; the arena's are at scale 1.
"""

from __future__ import annotations

PUCK_RADIUS_M = 0.0315
"""Puck radius (6.3 cm diameter)."""
PUCK_DIAMETER_M = 2.0 * PUCK_RADIUS_M
"""Puck diameter, 6.3 cm: the unit of the paper's cluster link distance."""
PUCK_HEIGHT_M = 0.01
"""Puck height."""
PUCK_DOT_RADIUS_M = 0.021
"""Radius of the coloured disc on top of a puck (4.2 cm across)."""

ARENA_WIDTH_M = 1.87
"""Inner width of the square arena at scale 1."""
ARENA_CORNER_RADIUS_M = 0.155
"""Radius of the arena's rounded corners at scale 1."""
ARENA_SCALE_MAX = 16.0
"""The largest arena scale (16 times 1.87 m across): a config's ``arena.scale`` is in
``(0, ARENA_SCALE_MAX]``, and placement looks for a fitting arena up to it."""
MAX_PUCKS = 5000
"""The most pucks a config may ask for (``pucks.count``)."""
