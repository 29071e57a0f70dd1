"""Sensor model speed: milliseconds per frame of the SRV-1 sensor model, beside the
rendered camera's own milliseconds per frame, measured in the same run.

For each image size (160x120, the simulator's, and 320x240) it builds the
standard world (40 pucks of 2 colours, 4 robots, placed by seed 0), renders
robot 0's view with the rendered camera as the simulator does (floor only,
the default cube-face resolution scaled with the image), then passes that
image through ``calib_data/sensors/srv1.yaml`` (``SensorModel.apply``, one
generator per run).  Each figure is the fastest of ``--repeats`` runs of
``--frames`` frames, with the median beside it: the machines are shared, and
other work only ever slows a run down.  The last column is the model's cost
as a share of the render's.

Run:  python bench/sensor_speed.py [--frames N] [--repeats R]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from platforms.pybullet_sim.cameras import FACE_PX_DEFAULT, RenderedCamera
from platforms.pybullet_sim.physics import PhysicsWorld
from platforms.pybullet_sim.sensor import builtin_sensor_path, load_sensor
from platforms.pybullet_sim.sim import IMAGE_SIZE, SIM_CAMERA

SIZES = ((160, 120), (320, 240))


def _ms_per_frame(work, frames: int, repeats: int) -> tuple[float, float]:
    """``(fastest, median)`` milliseconds per call of ``work(k)`` over ``frames`` calls."""
    runs = []
    for _ in range(repeats):
        t = time.perf_counter()
        for k in range(frames):
            work(k)
        runs.append((time.perf_counter() - t) * 1000.0 / frames)
    return min(runs), float(np.median(runs))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=50)
    p.add_argument("--repeats", type=int, default=5)
    args = p.parse_args()
    model = load_sensor(builtin_sensor_path("srv1"))
    print(f"{'size':>8} {'render ms':>16} {'sensor ms':>16} {'sensor/render':>14}")
    with PhysicsWorld(n_robots=4, n_pucks=40, n_colours=2, seed=0) as world:
        pose = tuple(float(x) for x in world.robot_poses()[0])
        for size in SIZES:
            face = FACE_PX_DEFAULT * size[0] // IMAGE_SIZE[0]
            cam = RenderedCamera(world.client_id, SIM_CAMERA.scaled(size), face_px=face)
            image = cam.render(pose)
            model.gain(size)  # made once per size, as a camera would
            render = _ms_per_frame(lambda _k, c=cam: c.render(pose), args.frames, args.repeats)
            rng = np.random.default_rng(0)
            sensor = _ms_per_frame(
                lambda _k, im=image, g=rng: model.apply(im, g), args.frames, args.repeats
            )
            tag = f"{size[0]}x{size[1]}"
            print(
                f"{tag:>8} {render[0]:7.2f} ({render[1]:6.2f}) {sensor[0]:7.2f} "
                f"({sensor[1]:6.2f}) {sensor[0] / render[0]:13.2f}x"
            )


if __name__ == "__main__":
    main()
