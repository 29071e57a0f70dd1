"""Overhead localisation: AprilTags on the robots, coloured pucks on the floor.

An overhead camera sees the arena.  Each robot carries a tag36h11 AprilTag
on its top; :class:`TagTracker` finds the tags (pupil-apriltags) and maps
them into the arena frame through a homography, a 3x3 matrix from image
pixels to arena metres.  :class:`PuckLocator` finds the pucks' coloured dots
with a palette and maps them through a homography of its own.

A homography maps one plane.  The tags lie in the plane of the robots' tops
and the pucks' dots in the plane of the pucks' tops (1 cm up), so each needs
its own, fitted at its own height (:func:`fit_homography` from four or more
points of that plane whose arena positions are known; ``docs/hardware.md``
says how).  A floor-plane homography used for the tags places every robot
too far from the point below the camera, by ``d * h / (H - h)`` for a tag
``h`` above the floor, ``d`` from that point, seen from ``H`` up (4 cm at
0.9 m from it with a camera 2.4 m up and tags 10 cm up; see
``tests/test_srv1_tracker.py``).

Homographies are saved as YAML (``format: cachecons-homography/1``) or as a
``.npy`` array; never as pickles.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal

import cv2
import numpy as np
import yaml
from pydantic import BeforeValidator, Field, model_validator
from pydantic.fields import FieldInfo

from visionmap.geometry import PUCK_DOT_RADIUS_M
from visionmap.palette import Palette
from visionmap.schema import SayKind, Schema, check_range, parse

log = logging.getLogger(__name__)

HOMOGRAPHY_FORMAT = "cachecons-homography/1"
TAG_FAMILY = "tag36h11"
MAX_TAG_ID = 586
"""The largest tag id of the family (tag36h11 has 587 tags): a config's ``tag`` is in
``0..MAX_TAG_ID``."""
TRACKER_RANGES: dict[str, FieldInfo] = {
    "hold_s": Field(ge=0),
    "tag_size_m": Field(gt=0),
    "quad_decimate": Field(ge=1),
}
"""The ranges of :class:`TagTracker`'s settings, which it checks and the SRV-1 config's
``overhead.tags`` schema states (``hold_s``, ``size_m``, ``quad_decimate``)."""
MIN_DECIMATED_TAG_PX = 15.0
"""The smallest tag side, in pixels of the image that pupil-apriltags decimates by
``quad_decimate`` to find quads, at which it finds every tag: 30 px at the
default ``quad_decimate`` of 2, 15 px at 1.  In the emulator's overhead images,
at 2, tags of 25 px were all found, of 20 px only some, of 14 px one in 16; at
1, all of them down to 14 px."""


# --------------------------------------------------------------------------- homographies


def _points(name: str, a: Any, dim: int = 2) -> np.ndarray:
    try:
        p = np.asarray(a, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an (N, {dim}) array of numbers") from None
    if p.ndim != 2 or p.shape[1] != dim:
        raise ValueError(f"{name} must be an (N, {dim}) array, got shape {p.shape}")
    if not np.isfinite(p).all():
        raise ValueError(f"{name} must be finite")
    return p


def _matrix(h: Any) -> tuple[np.ndarray | None, str]:
    """``h`` as a ``(3, 3) float64`` matrix and ``""``, or ``None`` and what is wrong with it
    (``must be finite``)."""
    try:
        m = np.array(h, dtype=float)
    except (TypeError, ValueError):
        return None, "must be a 3x3 matrix of numbers"
    if m.shape != (3, 3):
        return None, f"must be a 3x3 matrix, got shape {m.shape}"
    if not np.isfinite(m).all():
        return None, "must be finite"
    scale = np.abs(m).max()
    if scale == 0 or abs(np.linalg.det(m / scale)) < 1e-12:
        return None, "must be invertible (its determinant is 0)"
    return m, ""


def check_homography(h: Any, name: str = "image_to_arena") -> np.ndarray:
    """``h`` as a finite, invertible ``(3, 3) float64`` matrix, or ``ValueError``."""
    m, problem = _matrix(h)
    if m is None:
        raise ValueError(f"{name} {problem}")
    return m


def validate_homography(value: Any) -> np.ndarray:
    """A schema's homography matrix, or a ``ValueError`` saying what is wrong with it
    (``must be finite``), which the formatter puts after the YAML path."""
    m, problem = _matrix(value)
    if m is None:
        raise ValueError(problem)
    return m


HomographyMatrix = Annotated[Any, BeforeValidator(validate_homography)]
"""A schema field holding a homography given as a 3x3 list of lists: a ``(3, 3) float64``
array once validated, finite and invertible."""


class HomographyFile(Schema):
    """The schema of a homography's YAML, as :func:`save_homography` writes it::

        format: cachecons-homography/1
        image_to_arena: [[0.0021, 0.0, -1.076], [0.0, -0.0021, 1.072], [0.0, 6.4e-05, 1.0]]
        plane_z_m: 0.1        # the height of the plane it maps (optional)
        note: 'the tags'' plane'

    A file whose ``format`` is not this one is refused as not a homography file
    before its keys are looked at (a palette given by mistake, say).
    """

    say_kind: ClassVar[SayKind] = "always"

    format: Literal["cachecons-homography/1"]
    image_to_arena: HomographyMatrix = Field(
        description="the 3x3 matrix from image pixels to arena metres"
    )
    plane_z_m: Annotated[float, Field(allow_inf_nan=False)] | None = None
    note: str = ""

    @model_validator(mode="before")
    @classmethod
    def _a_homography(cls, data: Any) -> Any:
        fmt = data.get("format") if isinstance(data, dict) else None
        if fmt != HOMOGRAPHY_FORMAT:
            if data is None:
                got = "the file is empty"
            elif not isinstance(data, dict):
                got = f"got a {type(data).__name__}"
            else:
                got = f"got format {fmt!r}" if "format" in data else "it has no format"
            raise ValueError(f"not a homography file (format: {HOMOGRAPHY_FORMAT}); {got}")
        return data


def _spread(p: np.ndarray) -> tuple[float, float]:
    """The larger and the smaller standard deviation of points along their principal axes."""
    s = np.linalg.svd(p - p.mean(axis=0), compute_uv=False) / math.sqrt(len(p))
    return float(s[0]), float(s[1])


def _general_position(p: np.ndarray, name: str) -> None:
    big, small = _spread(p)
    if big == 0 or small < 1e-3 * big:
        raise ValueError(f"{name}: the points are (nearly) collinear")
    # With exactly 4 points no 3 may be collinear either.
    if len(p) == 4:
        for k in range(4):
            q = np.delete(p, k, axis=0)
            b, s = _spread(q)
            if s < 1e-3 * b:
                raise ValueError(f"{name}: 3 of the 4 points are (nearly) collinear")


def fit_homography(
    image_points_px: np.ndarray, arena_points_m: np.ndarray, *, ransac_px: float | None = None
) -> np.ndarray:
    """Fit the homography from image pixels to arena metres of one plane.

    Parameters
    ----------
    image_points_px : (N, 2) float
        Pixels ``(u, v)`` of N >= 4 points of the plane.
    arena_points_m : (N, 2) float
        Their arena positions (metres, arena frame).
    ransac_px : float, optional
        Fit robustly, leaving out points whose reprojection is off by more
        than this many pixels (needs N >= 5); by default a least-squares fit of all.

    Returns
    -------
    (3, 3) float64
        ``H`` with ``H @ (u, v, 1)`` proportional to ``(x, y, 1)``, ``H[2, 2] == 1``.

    Raises
    ------
    ValueError
        For fewer than 4 pairs, shapes that differ, non-finite or duplicate
        points, points in a line (or 3 of 4 in a line), or a fit that fails.

    Examples
    --------
    >>> uv = [[0, 0], [100, 0], [100, 100], [0, 100]]
    >>> xy = [[-1, 1], [1, 1], [1, -1], [-1, -1]]
    >>> h = fit_homography(uv, xy)
    >>> apply_homography(h, [[50, 50], [100, 0]]).round(6).tolist()
    [[0.0, 0.0], [1.0, 1.0]]
    """
    uv = _points("image_points_px", image_points_px)
    xy = _points("arena_points_m", arena_points_m)
    if len(uv) != len(xy):
        raise ValueError(
            f"image_points_px and arena_points_m must pair up, got {len(uv)} and {len(xy)} points"
        )
    if len(uv) < 4:
        raise ValueError(f"a homography needs at least 4 point pairs, got {len(uv)}")
    for name, p in (("image_points_px", uv), ("arena_points_m", xy)):
        if len(np.unique(p, axis=0)) != len(p):
            raise ValueError(f"{name}: has duplicate points")
        _general_position(p, name)
    if ransac_px is not None:
        if len(uv) < 5 or not (math.isfinite(ransac_px) and ransac_px > 0):
            raise ValueError(f"ransac_px must be > 0 and needs >= 5 points, got {ransac_px!r}")
        h, _ = cv2.findHomography(uv, xy, cv2.RANSAC, ransac_px * _metres_per_px(uv, xy))
    else:
        h, _ = cv2.findHomography(uv, xy, 0)
    if h is None or not np.isfinite(h).all() or abs(h[2, 2]) < 1e-12:
        raise ValueError("the points do not determine a homography")
    h = h / h[2, 2]
    return check_homography(h)


def _metres_per_px(uv: np.ndarray, xy: np.ndarray) -> float:
    return _spread(xy)[0] / max(_spread(uv)[0], 1e-12)


def apply_homography(h: np.ndarray, points: Any) -> np.ndarray:
    """Map ``(N, 2)`` points through a homography; ``(N, 2) float64``."""
    p = np.asarray(points, float).reshape(-1, 2)
    q = np.c_[p, np.ones(len(p))] @ np.asarray(h, float).T
    with np.errstate(divide="ignore", invalid="ignore"):
        return q[:, :2] / q[:, 2:3]


def save_homography(
    path: str | Path, image_to_arena: np.ndarray, *, plane_z_m: float | None = None, note: str = ""
) -> None:
    """Write a homography: ``.npy`` (the array alone) or YAML (with its plane height and a note)."""
    h = check_homography(image_to_arena)
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_name(p.name + ".tmp")
    if p.suffix == ".npy":
        with open(tmp, "wb") as fh:
            np.save(fh, h, allow_pickle=False)
    else:
        doc = {
            "format": HOMOGRAPHY_FORMAT,
            "image_to_arena": [[float(v) for v in row] for row in h],
            "plane_z_m": None if plane_z_m is None else float(plane_z_m),
            "note": note,
        }
        tmp.write_text(yaml.safe_dump(doc, sort_keys=False, default_flow_style=None))
    tmp.replace(p)


def load_homography(path: str | Path) -> np.ndarray:
    """Read a homography written by :func:`save_homography` (``.npy``, or YAML through
    :class:`HomographyFile`)."""
    p = Path(path)
    try:
        if p.suffix == ".npy":
            with open(p, "rb") as fh:
                raw: Any = np.load(fh, allow_pickle=False)
        else:
            doc = yaml.safe_load(p.read_text())
    except FileNotFoundError:
        raise ValueError(f"{p}: no such file") from None
    except (OSError, yaml.YAMLError, UnicodeDecodeError) as e:
        raise ValueError(f"{p}: not a readable homography file ({e})") from None
    if p.suffix != ".npy":
        return parse(HomographyFile, doc, source=str(p)).image_to_arena  # type: ignore[no-any-return]
    try:
        return check_homography(raw, f"{p}: image_to_arena")
    except ValueError as e:
        raise ValueError(str(e)) from None


def as_homography(value: Any, name: str = "image_to_arena") -> np.ndarray:
    """A homography from a matrix or from the path of a saved one."""
    if isinstance(value, str | Path):
        return load_homography(value)
    return check_homography(value, name)


# --------------------------------------------------------------------------- a camera model


@dataclass(frozen=True)
class PinholeCamera:
    """An ideal overhead camera: for synthetic images, the emulator, and error estimates.

    Attributes
    ----------
    image_size : (int, int)
        ``(width, height)`` pixels.
    f_px : float
        Focal length, pixels.
    position_m : (float, float, float)
        The optical centre in the arena frame (z up from the floor).
    rotation : (3, 3) float
        Arena-to-camera rotation (camera x right, y down, z along the view).

    Pixel centres are at integer coordinates, as in OpenCV.
    """

    image_size: tuple[int, int]
    f_px: float
    position_m: tuple[float, float, float]
    rotation: np.ndarray

    @classmethod
    def overhead(
        cls,
        image_size: tuple[int, int],
        f_px: float,
        position_m: tuple[float, float, float],
        *,
        tilt_rad: float = 0.0,
        yaw_rad: float = 0.0,
    ) -> PinholeCamera:
        """A camera at ``position_m`` looking down, tilted ``tilt_rad`` towards the arena's +y.

        With no tilt and no yaw, image columns run along the arena's +x and
        rows along its -y (the arena as seen from above)."""
        down = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
        c, s = math.cos(tilt_rad), math.sin(tilt_rad)
        tilt = np.array([[1.0, 0.0, 0.0], [0.0, c, s], [0.0, -s, c]])
        cy, sy = math.cos(yaw_rad), math.sin(yaw_rad)
        yaw = np.array([[cy, sy, 0.0], [-sy, cy, 0.0], [0.0, 0.0, 1.0]])
        return cls(image_size, float(f_px), tuple(map(float, position_m)), tilt @ down @ yaw)  # type: ignore[arg-type]

    @property
    def intrinsics(self) -> np.ndarray:
        w, h = self.image_size
        return np.array(
            [[self.f_px, 0.0, (w - 1) / 2.0], [0.0, self.f_px, (h - 1) / 2.0], [0, 0, 1.0]]
        )

    def project(self, points_m: np.ndarray) -> np.ndarray:
        """Pixels ``(N, 2)`` of arena points ``(N, 3)`` (NaN behind the camera)."""
        p = np.asarray(points_m, float).reshape(-1, 3) - np.asarray(self.position_m)
        q = p @ np.asarray(self.rotation).T @ self.intrinsics.T
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = q[:, :2] / q[:, 2:3]
        uv[q[:, 2] <= 0] = np.nan
        return uv

    def plane_to_image(self, plane_z_m: float = 0.0) -> np.ndarray:
        """The homography from arena ``(x, y)`` at height ``plane_z_m`` to pixels."""
        r = np.asarray(self.rotation)
        t = -r @ np.asarray(self.position_m)
        m = np.c_[r[:, 0], r[:, 1], r[:, 2] * plane_z_m + t]
        h = self.intrinsics @ m
        return h / h[2, 2]

    def image_to_plane(self, plane_z_m: float = 0.0) -> np.ndarray:
        """The homography from pixels to arena ``(x, y)`` at height ``plane_z_m``."""
        h = np.linalg.inv(self.plane_to_image(plane_z_m))
        return h / h[2, 2]


# --------------------------------------------------------------------------- tags


@dataclass(frozen=True)
class TagPose:
    """Where a tag was, in the arena frame.

    Attributes
    ----------
    x_m, y_m : float
        The tag's centre.
    theta_rad : float
        Direction of the tag's own x axis (left to right as printed),
        counter-clockwise from the arena's x axis, in (-pi, pi].
    t_s : float
        When the image it was seen in was taken (the caller's clock).
    """

    x_m: float
    y_m: float
    theta_rad: float
    t_s: float


@dataclass(frozen=True)
class _Detection:
    tag_id: int
    centre_px: np.ndarray
    corners_px: np.ndarray  # (4, 2): top right, top left, bottom left, bottom right as printed
    margin: float


class TagTracker:
    """Find tag36h11 AprilTags in overhead images and give their arena poses.

    Parameters
    ----------
    image_to_arena : (3, 3) array or path
        Homography from overhead-image pixels to arena metres, of the plane the
        tags lie in (the robots' tops), or the path of a saved one.
    hold_s : float
        A tag not seen in an image keeps its last pose (with that pose's time)
        for this long, then is no longer reported.
    tag_ids : iterable of int, optional
        Report only these tags (others are ignored).
    tag_size_m : float, optional
        The tags' black square's side; detections whose mapped size differs
        from it by more than 25 % are dropped (misreads, tags off the plane).
    quad_decimate : float
        pupil-apriltags' decimation of the image for finding quads (1: none).
        At 2 (the default) detection is 2 to 3 times faster than at 1 and the
        poses as accurate (the edges are refined at full resolution), for
        tags of 30 pixels or more.
    min_margin : float
        Detections with a smaller decision margin are dropped.
    """

    def __init__(
        self,
        image_to_arena: Any,
        *,
        hold_s: float = 1.0,
        tag_ids: Any = None,
        tag_size_m: float | None = None,
        quad_decimate: float = 2.0,
        min_margin: float = 10.0,
    ) -> None:
        self.image_to_arena = as_homography(image_to_arena)
        check_range("hold_s", hold_s, TRACKER_RANGES["hold_s"])
        if tag_size_m is not None:
            check_range("tag_size_m", tag_size_m, TRACKER_RANGES["tag_size_m"])
        check_range("quad_decimate", quad_decimate, TRACKER_RANGES["quad_decimate"])
        self.hold_s = float(hold_s)
        self.tag_ids = None if tag_ids is None else frozenset(int(t) for t in tag_ids)
        self.tag_size_m = tag_size_m
        self.min_margin = float(min_margin)
        from platforms.srv1.apriltag_detector import TagDetector

        self._detector = TagDetector(
            families=TAG_FAMILY,
            nthreads=1,
            quad_decimate=float(quad_decimate),
            refine_edges=True,
        )
        self._last: dict[int, TagPose] = {}

    def reset(self) -> None:
        """Forget every held pose."""
        self._last.clear()

    def detect(self, image: np.ndarray) -> list[_Detection]:
        """The tags in an image (BGR or grey), best detection per id, in id order."""
        a = np.asarray(image)
        if a.dtype != np.uint8 or a.ndim not in (2, 3) or (a.ndim == 3 and a.shape[2] != 3):
            raise ValueError(
                f"image_bgr must be (H, W, 3) or (H, W) uint8, got {a.shape} {a.dtype}"
            )
        grey = cv2.cvtColor(a, cv2.COLOR_BGR2GRAY) if a.ndim == 3 else np.ascontiguousarray(a)
        best: dict[int, _Detection] = {}
        for d in self._detector.detect(grey):
            tid = int(d.tag_id)
            if self.tag_ids is not None and tid not in self.tag_ids:
                continue
            if d.decision_margin < self.min_margin:
                continue
            # pupil-apriltags puts pixel centres at +0.5; ours (OpenCV's) are at integers.
            det = _Detection(
                tid,
                np.asarray(d.center, float) - 0.5,
                np.asarray(d.corners, float) - 0.5,
                float(d.decision_margin),
            )
            if tid not in best or det.margin > best[tid].margin:
                best[tid] = det
        return [best[k] for k in sorted(best)]

    def pose_of(self, det: _Detection, t_s: float) -> TagPose | None:
        """The arena pose of one detection (None if its size is off)."""
        c = apply_homography(self.image_to_arena, det.corners_px)
        centre = apply_homography(self.image_to_arena, det.centre_px[None])[0]
        if not (np.isfinite(c).all() and np.isfinite(centre).all()):
            return None
        # Corners as printed: 0 top right, 1 top left, 2 bottom left, 3 bottom right.
        x_axis = (c[0] + c[3]) - (c[1] + c[2])
        y_axis = (c[0] + c[1]) - (c[2] + c[3])
        if self.tag_size_m is not None:
            side = 0.25 * (np.hypot(*x_axis) + np.hypot(*y_axis))
            if abs(side / self.tag_size_m - 1.0) > 0.25:
                log.debug(
                    "tag %d: mapped size %.3f m, expected %.3f m: dropped",
                    det.tag_id,
                    side,
                    self.tag_size_m,
                )
                return None
        # The x axis and the y axis turned back by 90 degrees, averaged.
        d = x_axis + np.array([y_axis[1], -y_axis[0]])
        theta = math.atan2(d[1], d[0])
        return TagPose(float(centre[0]), float(centre[1]), theta, float(t_s))

    def locate(self, image_bgr: np.ndarray, t_s: float) -> dict[int, TagPose]:
        """Tag poses by id: those seen in this image, and those held (seen within ``hold_s``).

        A held pose keeps the time it was seen at, so ``t_s - pose.t_s`` is its age."""
        seen: dict[int, TagPose] = {}
        for det in self.detect(image_bgr):
            pose = self.pose_of(det, t_s)
            if pose is not None:
                seen[det.tag_id] = pose
        for tid, old in list(self._last.items()):
            if tid not in seen and t_s - old.t_s > self.hold_s:
                del self._last[tid]
        self._last.update(seen)
        return dict(sorted(self._last.items()))


def tag_side_px(image_to_arena: Any, centres_m: Any, size_m: float) -> np.ndarray:
    """The side, in image pixels, of a tag of side ``size_m`` at each arena point.

    Parameters
    ----------
    image_to_arena : (3, 3) array
        The homography of the tags' plane, image pixels to arena metres.
    centres_m : (N, 2) float
        Tag centres in the arena frame, metres.
    size_m : float
        The tags' black square's side, metres.

    Returns
    -------
    (N,) float64
        The mean side of each tag's square in the image (axis-aligned in the
        arena; NaN where a corner maps to infinity, on the horizon).

    Examples
    --------
    >>> h = np.diag([0.01, -0.01, 1.0])  # 1 cm per pixel, rows along -y
    >>> tag_side_px(h, [[0.5, -0.5]], 0.08).round(6).tolist()
    [8.0]
    """
    h = check_homography(image_to_arena)
    c = _points("centres_m", centres_m)
    if not (isinstance(size_m, int | float) and math.isfinite(size_m) and size_m > 0):
        raise ValueError(f"size_m must be > 0, got {size_m!r}")
    half = size_m / 2.0
    square = np.array([[-half, -half], [half, -half], [half, half], [-half, half]])
    corners = (c[:, None, :] + square[None]).reshape(-1, 2)
    uv = apply_homography(np.linalg.inv(h), corners).reshape(len(c), 4, 2)
    return np.linalg.norm(np.roll(uv, -1, axis=1) - uv, axis=2).mean(axis=1)


def homography_from_tags(
    image_bgr: np.ndarray,
    arena_points_m: Any,
    *,
    ransac_px: float | None = None,
    quad_decimate: float = 2.0,
) -> np.ndarray:
    """Fit the homography of the plane that some tags lie in, from one overhead image.

    Put four or more tags (better: six to nine, spread over the arena) flat
    at the height the homography is for (the robots' tags, or the pucks'
    tops), measure their centres' arena positions, take an image, and pass
    the positions by tag id.

    Parameters
    ----------
    image_bgr : (H, W, 3) or (H, W) uint8
    arena_points_m : mapping of int to (x, y)
        Each tag's centre, arena metres.
    ransac_px, quad_decimate
        As for :func:`fit_homography` and :class:`TagTracker`.

    Raises
    ------
    ValueError
        When fewer than 4 of the tags are found (naming the missing ids), and
        as :func:`fit_homography`.
    """
    known = {int(k): tuple(map(float, v)) for k, v in dict(arena_points_m).items()}
    tracker = TagTracker(np.eye(3), tag_ids=known, quad_decimate=quad_decimate)
    found = {d.tag_id: d.centre_px for d in tracker.detect(image_bgr)}
    missing = sorted(set(known) - set(found))
    if len(found) < 4:
        raise ValueError(
            f"homography_from_tags: found {len(found)} of the tags, need 4; "
            f"not found: {', '.join(map(str, missing))}"
        )
    if missing:
        log.warning(
            "homography_from_tags: tags %s not found; fitting the other %d", missing, len(found)
        )
    ids = sorted(found)
    return fit_homography(
        np.array([found[i] for i in ids]), np.array([known[i] for i in ids]), ransac_px=ransac_px
    )


# --------------------------------------------------------------------------- pucks


class PuckLocator:
    """Find pucks from above by their coloured dots.

    Parameters
    ----------
    image_to_arena : (3, 3) array or path
        Homography from overhead-image pixels to arena metres of the pucks'
        top plane (1 cm above the floor).
    palette : Palette
        Colour classes of the overhead camera; its puck colours, by index, are
        the colours reported.
    dot_radius_m : float
        The dots' radius.
    min_fraction, max_fraction : float
        A blob's area in the arena, relative to one dot's, below which it is
        dropped and above which it is split into that many pucks.
    """

    def __init__(
        self,
        image_to_arena: Any,
        palette: Palette,
        *,
        dot_radius_m: float = PUCK_DOT_RADIUS_M,
        min_fraction: float = 0.3,
        max_fraction: float = 1.6,
    ) -> None:
        self.image_to_arena = as_homography(image_to_arena)
        if not isinstance(palette, Palette):
            raise ValueError(f"palette must be a Palette, got {type(palette).__name__}")
        if not 0 < min_fraction < 1 < max_fraction:
            raise ValueError(
                f"need 0 < min_fraction < 1 < max_fraction, got {min_fraction}, {max_fraction}"
            )
        self.palette = palette
        self._det = float(np.linalg.det(self.image_to_arena))
        self.dot_area_m2 = math.pi * dot_radius_m**2
        self.min_fraction = min_fraction
        self.max_fraction = max_fraction

    def locate(self, image_bgr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(xy_m (N, 2) float64, colour (N,) int64)`` of the pucks seen, by colour."""
        img = np.asarray(image_bgr)
        if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3:
            raise ValueError(f"image_bgr must be (H, W, 3) uint8, got {img.shape} {img.dtype}")
        hsv = cv2.cvtColor(img, cv2.COLOR_BGR2HSV)
        xs: list[np.ndarray] = []
        cols: list[int] = []
        for k, cls in enumerate(self.palette.pucks):
            # The puck classes' HSV ranges only: the palette's erosion and minimum
            # areas are for the robots' cameras; here a blob's size in the arena decides.
            mask = np.zeros(hsv.shape[:2], np.uint8)
            for lo, hi in cls.hsv_ranges:
                mask |= cv2.inRange(hsv, np.array(lo, np.uint8), np.array(hi, np.uint8))
            # Outer contours find the blobs (connected-component labelling of the
            # whole image costs 100 times more); each blob's own pixels, from its
            # bounding box, give its area and centroid exactly.
            contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
            for contour in contours:
                x, y, w, h = cv2.boundingRect(contour)
                blob = np.zeros((h, w), np.uint8)
                cv2.drawContours(blob, [contour - (x, y)], -1, 1, cv2.FILLED)
                blob &= mask[y : y + h, x : x + w] > 0
                m = cv2.moments(blob, binaryImage=True)
                if m["m00"] == 0:
                    continue
                centre = np.array([x + m["m10"] / m["m00"], y + m["m01"] / m["m00"]])
                count = m["m00"] * self._m2_per_px(centre) / self.dot_area_m2
                if count < self.min_fraction:
                    continue
                if count <= self.max_fraction:
                    xs.append(centre[None])
                else:
                    vv, uu = np.nonzero(blob)
                    xs.append(_split(np.c_[uu + x, vv + y].astype(float), round(count)))
                cols += [k] * len(xs[-1])
        if not xs:
            return np.zeros((0, 2)), np.zeros(0, np.int64)
        return apply_homography(self.image_to_arena, np.vstack(xs)), np.array(cols, np.int64)

    def _m2_per_px(self, uv: np.ndarray) -> float:
        """Arena area of one pixel at ``uv``: the homography's Jacobian, ``det(H) / w^3``."""
        h = self.image_to_arena
        w = h[2, 0] * uv[0] + h[2, 1] * uv[1] + h[2, 2]
        return float(abs(self._det / w**3))


def _split(pts: np.ndarray, k: int, iterations: int = 10) -> np.ndarray:
    """``k`` centres of a blob's pixels (deterministic k-means from the ends of its long axis)."""
    if k <= 1:
        return pts.mean(axis=0)[None]
    mean = pts.mean(axis=0)
    _, _, vt = np.linalg.svd(pts - mean, full_matrices=False)
    along = (pts - mean) @ vt[0]
    centres = mean + np.outer(np.linspace(along.min(), along.max(), k + 2)[1:-1], vt[0])
    for _ in range(iterations):
        nearest = np.argmin(((pts[:, None] - centres[None]) ** 2).sum(axis=2), axis=1)
        centres = np.array(
            [
                pts[nearest == j].mean(axis=0) if np.any(nearest == j) else centres[j]
                for j in range(k)
            ]
        )
    return centres


__all__ = [
    "MIN_DECIMATED_TAG_PX",
    "TRACKER_RANGES",
    "HomographyFile",
    "HomographyMatrix",
    "PinholeCamera",
    "PuckLocator",
    "TagPose",
    "TagTracker",
    "apply_homography",
    "as_homography",
    "check_homography",
    "fit_homography",
    "homography_from_tags",
    "load_homography",
    "save_homography",
    "tag_side_px",
    "validate_homography",
]
