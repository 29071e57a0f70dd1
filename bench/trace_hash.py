"""Trace hash: one digest of everything a trial's loop computes, step by step.

For refactors that must not change behaviour: run it on two checkouts and
compare the digests.  For each camera and behaviour it steps the standard
configuration (40 pucks, 2 colours, 4 robots) and hashes, every step, the
world state (puck positions, robot poses), every robot's local map (grid,
pucks, clusters, carried colour, hole fraction), every behaviour's report and
command, and the fault counts.  Any difference at any step changes the digest.

Run:  python bench/trace_hash.py [--steps N] [--cameras projected,rendered]
          [--robots 4] [--pucks 40] [--scale 1]   (64 robots: a crowded arena)
"""

from __future__ import annotations

import argparse
import hashlib

import numpy as np

from behaviours import BehaviourContext, make_behaviour
from platforms.pybullet_sim import PyBulletSim
from visionmap.geometry import ARENA_WIDTH_M


def _local_map_bytes(lm) -> bytes:
    parts = [np.asarray(lm.grid.labels).tobytes(), repr(lm.carried).encode()]
    parts.append(repr(float(lm.hole_fraction)).encode())
    for p in lm.pucks:
        parts.append(repr((p.xy_m, p.colour_index, p.in_gripper)).encode())
    for c in lm.clusters:
        parts.append(repr((c.colour_index, c.size, c.centroid_m, c.members)).encode())
    return b"|".join(parts)


def trace_digest(
    camera: str,
    behaviour: str,
    steps: int,
    seed: int = 0,
    *,
    robots: int = 4,
    pucks: int = 40,
    scale: float = 1.0,
) -> str:
    """The hex digest of ``steps`` control steps of one configuration."""
    h = hashlib.sha256()
    with PyBulletSim(
        n_robots=robots, n_pucks=pucks, n_colours=2, arena_scale=scale, camera=camera, seed=seed
    ) as sim:
        colours = tuple(sim.colours)
        bs = [
            make_behaviour(
                behaviour,
                {},
                context=BehaviourContext(
                    colours=colours, arena_width_m=ARENA_WIDTH_M * scale, robot_index=i
                ),
            )
            for i in range(sim.n_robots)
        ]
        rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(robots)]
        for _ in range(steps):
            ws = sim.world_state()
            h.update(ws.puck_xy_m.tobytes())
            h.update(np.asarray(ws.robot_poses).tobytes())
            obs = [sim.observe(i) for i in range(sim.n_robots)]
            for i, (o, b) in enumerate(zip(obs, bs, strict=True)):
                h.update(_local_map_bytes(o.local_map))
                cmd = b.step(o, rngs[i])
                r = b.report()
                h.update(repr((cmd.forward, cmd.turn_rad, r.state)).encode())
                h.update(np.asarray(r.cache_points_m).tobytes())
                sim.act(i, cmd)
            sim.step()
            h.update(repr(sim.faults).encode())
    return h.hexdigest()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--cameras", default="projected,rendered")
    ap.add_argument("--behaviours", default="cachecons,probseek,bhd")
    ap.add_argument("--robots", type=int, default=4, help="e.g. 64 for a crowded arena")
    ap.add_argument("--pucks", type=int, default=40)
    ap.add_argument("--scale", type=float, default=1.0)
    args = ap.parse_args()
    size = {"robots": args.robots, "pucks": args.pucks, "scale": args.scale}
    for cam in args.cameras.split(","):
        n = args.steps if cam == "projected" else max(1, args.steps // 10)
        for b in args.behaviours.split(","):
            print(f"{cam:9s} {b:9s} {n:6d} steps  {trace_digest(cam, b, n, **size)}")


if __name__ == "__main__":
    main()
