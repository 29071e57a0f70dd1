"""Platforms: the simulated arena and real robots behind one contract.

Platforms are looked up by name in a registry and imported lazily, so that
importing ``platforms`` does not import pybullet::

    from platforms import WorldSpec, make_platform
    with make_platform("pybullet_sim", WorldSpec(n_robots=4, seed=0)) as sim:
        obs = sim.observe(0)

Third-party platforms register under the entry-point group ``cachecons.platforms``.
The contract is in :mod:`platforms.base`; :func:`platforms.conformance.check_platform`
checks a platform against it.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from behaviours.registry import Registry
from platforms.base import Disturbances, FaultCounting, Platform, WorldSpec, WorldState

PLATFORMS: Registry[Any] = Registry("platform", "cachecons.platforms")
PLATFORMS.register("pybullet_sim", "platforms.pybullet_sim:PyBulletSim")
PLATFORMS.register("srv1", "platforms.srv1:SRV1Platform")


def make_platform(name: str, spec: WorldSpec | None = None, **params: Any) -> Platform:
    """Build the platform registered as ``name`` for ``spec`` with its own ``params``."""
    return PLATFORMS.get(name).from_spec(spec or WorldSpec(), **params)


def check_platform_spec(name: str, spec: WorldSpec, params: Mapping[str, Any]) -> None:
    """Raise ``ValueError`` if platform ``name`` cannot be built from ``spec`` and ``params``."""
    PLATFORMS.get(name).check_spec(spec, params)


__all__ = [
    "PLATFORMS",
    "Disturbances",
    "FaultCounting",
    "Platform",
    "WorldSpec",
    "WorldState",
    "check_platform_spec",
    "make_platform",
]
