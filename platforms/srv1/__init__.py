"""The ``srv1`` platform: real SRV-1 robots over Wi-Fi, seen by an overhead camera.

* :mod:`platforms.srv1.client`: the SRV-1 Blackfin protocol over TCP
  (:class:`SRV1Client`), and its errors, all subclasses of :class:`SRV1Error`;
* :mod:`platforms.srv1.tracker`: overhead localisation (:class:`TagTracker`,
  :func:`fit_homography`, :class:`PuckLocator`);
* :mod:`platforms.srv1.drive`: a behaviour's command as track speeds for a
  timed run (:class:`DriveMapping`);
* :mod:`platforms.srv1.config`: the platform's YAML;
* :mod:`platforms.srv1.overhead`: overhead image sources;
* :mod:`platforms.srv1.platform`: :class:`SRV1Platform`, the platform.

``docs/hardware.md`` says how to set up real robots, and how to run the
emulator (``cachecons srv1-emulator``) that stands in for them:
:mod:`platforms.srv1.emulator`, which this package does not import (its
world is a pybullet one).

Importing this package imports neither pybullet nor pupil-apriltags (the
tracker loads the latter when it is built).
"""

from platforms.srv1.client import (
    DEFAULT_PORT,
    MAX_FRAME_BYTES,
    SRV1Client,
    SRV1ConnectionError,
    SRV1Error,
    SRV1ProtocolError,
    SRV1Timeout,
)
from platforms.srv1.drive import DriveMapping
from platforms.srv1.platform import SRV1Platform, WorldLost
from platforms.srv1.tracker import (
    PinholeCamera,
    PuckLocator,
    TagPose,
    TagTracker,
    apply_homography,
    fit_homography,
    homography_from_tags,
    load_homography,
    save_homography,
)

__all__ = [
    "DEFAULT_PORT",
    "MAX_FRAME_BYTES",
    "DriveMapping",
    "PinholeCamera",
    "PuckLocator",
    "SRV1Client",
    "SRV1ConnectionError",
    "SRV1Error",
    "SRV1Platform",
    "SRV1ProtocolError",
    "SRV1Timeout",
    "TagPose",
    "TagTracker",
    "WorldLost",
    "apply_homography",
    "fit_homography",
    "homography_from_tags",
    "load_homography",
    "save_homography",
]
