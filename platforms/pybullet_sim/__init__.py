"""The pybullet simulator platform: arena, pucks, SRV-1 robots and their cameras."""

from platforms.pybullet_sim.sim import CAMERAS, SIM_CAMERA, PyBulletSim, WorldState

__all__ = ["CAMERAS", "SIM_CAMERA", "PyBulletSim", "WorldState"]
