"""The contract between platforms and behaviours: Observation in, Command out."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from visionmap.types import LocalMap


@dataclass(frozen=True)
class Command:
    """A movement command for one control step.

    Attributes
    ----------
    forward : float
        Forward drive in [-1, 1]; 1 is full speed ahead (20.1 cm/s on the
        original platform), -1 full reverse.
    turn_rad : float
        Desired turn, radians, counter-clockwise positive.  As in the original
        motion law, the turn rate saturates at full rate for ``|turn_rad| >= pi/4``
        and forward speed is reduced while turning sharply.
    """

    forward: float = 0.0
    turn_rad: float = 0.0

    def __post_init__(self) -> None:
        if not -1.0 <= self.forward <= 1.0 or math.isnan(self.forward):
            raise ValueError(f"forward must be in [-1, 1], got {self.forward}")
        if not math.isfinite(self.turn_rad):
            raise ValueError(f"turn_rad must be finite, got {self.turn_rad}")


STOP = Command(0.0, 0.0)


@dataclass(frozen=True, eq=False)
class Observation:
    """What a platform gives a robot in one control step.

    Attributes
    ----------
    image : (H, W, 3) uint8 BGR, or (H, W) uint8 label image, or None
        The camera image.  Label cameras (the simulator's ``projected`` camera)
        give a label image of ``visionmap.labels`` values instead.
    pose_m_rad : (x, y, theta) or None
        The robot's pose in the arena frame where the platform localises it
        (metres, radians; the camera origin and heading), else None.
    step : int
        Control step count.
    local_map : LocalMap or None
        The perceived local map of this image, when the platform perceives.
    """

    image: np.ndarray | None
    pose_m_rad: tuple[float, float, float] | None
    step: int
    local_map: LocalMap | None = None

    @property
    def is_labels(self) -> bool:
        """True when ``image`` is a label image rather than a colour image."""
        return self.image is not None and self.image.ndim == 2
