"""The SRV-1 emulator: emulated SRV-1 robots and an overhead camera, on loopback.

It serves N emulated robots, each on a TCP port of its own, speaking the
SRV-1 Blackfin protocol as :mod:`platforms.srv1.client` does (``V``,
``a``/``b``/``c``/``A``, ``I``, ``M``), and an overhead camera over HTTP
(``GET /frame.jpg``: one JPEG per request).  Behind them is one pybullet
world (:class:`~platforms.pybullet_sim.physics.PhysicsWorld`), built from the
emulator's config as a simulated trial builds it:

* a frame grab renders the robot's fisheye view with the simulator's
  rendered camera at the resolution last set (160x120 and 320x240, each
  with a simulator calibration in ``calib_data/sim``; other sizes render
  too), JPEG-encoded;
* ``M`` gives the robot its track speeds for the run's duration, through the
  emulated robot's drive (:class:`~platforms.srv1.drive.DriveMapping`, the
  config's ``drive``);
* the overhead camera is an ideal pinhole camera above the arena
  (:class:`~platforms.srv1.tracker.PinholeCamera`, tilted as the config
  says) that sees the floor, the walls, the pucks in their colours and each
  robot's blue top with its tag36h11 tag, each at its own height, with the
  parallax that gives.  :meth:`Emulator.homographies` gives its exact
  image-to-arena homographies of the tags' plane and the pucks' top plane.

Time advances per command, not with the clock: the world stands still until
something looks at it (a robot's frame grab or the overhead camera); then it
first runs every robot's pending run together, in control steps of the
simulator (0.214 s), each robot driven at its run's speeds scaled by the part
of each control step its run covers (a 75 ms run is a third of a control
step at its speed).  A run replaces the one still pending for that robot;
an indefinite run (duration 0) lasts for every advance until replaced.  The
same commands therefore give the same images whatever the timing, which
makes the emulator deterministic (the platform conformance check runs on
it).  With ``reply: after_run`` the ``#M`` reply comes after the run's
duration of wall time, as on firmware that answers at the end of the run.

Faults are injected by config, per robot, counting that robot's requests
(every command is one): ``silent`` reads and never answers, ``slow`` answers
``delay_s`` late, ``truncated`` sends frames whose JPEG is cut short, and
``wrong_header`` frames whose header is not ``##IMJ``; each from request
``after`` on, for ``count`` requests (all, if not given).

The config (YAML, ``format: cachecons-srv1-emulator/1``)::

    seed: 0
    arena: {scale: 1.0}
    pucks: {count: 40, colours: 2}
    robots: [{port: 10101, tag: 0}, {port: 10102, tag: 1}]
    host: 127.0.0.1
    reply: at_once                    # or after_run
    drive: {speed_at_100_m_s: 0.201, track_m: 0.10}
    tag_offset_m: [-0.05, 0.0]        # the tag's centre in the robot frame
    overhead: {port: 10100, image_size: [1024, 1024], height_m: 2.4, tilt_deg: 4.0,
               tag_size_m: 0.08, tag_height_m: 0.10}
    faults: [{robot: 1, kind: silent, after: 40, count: 20}]

``cachecons srv1-emulator CONFIG --write-platform-config OUT.yaml`` writes the
srv1 platform config that drives it (the robots' ports and tags, the overhead
URL, the homographies beside it, and the tag tracker's ``quad_decimate``: 1
where the tags are too small in the overhead image for the default 2).

The parts:

* :mod:`platforms.srv1.emulator.config`: the YAML above (:class:`EmulatorConfig`);
* :mod:`platforms.srv1.emulator.world`: the pybullet world (:class:`EmulatedArena`),
  the overhead camera and its renderer, and the simulated camera's calibrations;
* :mod:`platforms.srv1.emulator.servers`: the robots' TCP ports, the overhead
  camera's HTTP server and :class:`Emulator`, which serves them.

``cachecons srv1-emulator`` (``tools/srv1_emulator.py``) runs it.  Importing
this package imports neither pybullet nor pupil-apriltags, and
``platforms.srv1`` does not import it.
"""

from platforms.srv1.emulator.config import (
    FAULT_KINDS,
    FORMAT,
    REPLIES,
    EmulatorConfig,
    FaultSpec,
    OverheadSpec,
    emulator_config_from_dict,
    load_emulator_config,
)
from platforms.srv1.emulator.servers import VERSION_LINE, Emulator, run_emulator
from platforms.srv1.emulator.world import (
    EmulatedArena,
    OverheadRenderer,
    make_sim_calibration,
    overhead_camera,
    sim_calibration_path,
)

__all__ = [
    "FAULT_KINDS",
    "FORMAT",
    "REPLIES",
    "VERSION_LINE",
    "EmulatedArena",
    "Emulator",
    "EmulatorConfig",
    "FaultSpec",
    "OverheadRenderer",
    "OverheadSpec",
    "emulator_config_from_dict",
    "load_emulator_config",
    "make_sim_calibration",
    "overhead_camera",
    "run_emulator",
    "sim_calibration_path",
]
