"""Platforms: the simulated arena and real robots behind one small interface.

Platforms are looked up by name in a registry and imported lazily, so that
importing ``platforms`` does not import pybullet::

    from platforms import make_platform
    with make_platform("pybullet_sim", n_robots=4, seed=0) as sim:
        obs = sim.observe(0)

Third-party platforms register under the entry-point group ``cachecons.platforms``.
"""

from __future__ import annotations

from typing import Any

from behaviours.registry import Registry
from platforms.base import Platform

PLATFORMS: Registry[Any] = Registry("platform", "cachecons.platforms")
PLATFORMS.register("pybullet_sim", "platforms.pybullet_sim:PyBulletSim")


def make_platform(name: str, **kwargs: Any) -> Platform:
    """Build the platform registered as ``name`` with its keyword arguments."""
    return PLATFORMS.get(name)(**kwargs)


__all__ = ["PLATFORMS", "Platform", "make_platform"]
