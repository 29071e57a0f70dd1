"""Overhead localisation: tags drawn by cv2.aruco, seen through a tilted overhead camera.

The images are synthetic with a known truth: tag36h11 markers from
``cv2.aruco.generateImageMarker`` are placed at known poses on the plane of
the robots' tops, warped into the image of a tilted pinhole camera, blurred,
partly covered and JPEG-compressed.  The tracker must give every pose within
1 cm and 2 degrees.  The same camera also measures what a floor-plane
homography costs for tags at the robots' height.
"""

from __future__ import annotations

import gc
import math
import re
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from platforms.srv1 import (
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
from visionmap.geometry import PUCK_DOT_RADIUS_M, PUCK_HEIGHT_M, PUCK_RADIUS_M
from visionmap.palette import builtin_palette_path, load_palette

TAG_SIZE_M = 0.08
TAG_HEIGHT_M = 0.10
ARENA_HALF_M = 0.935
REPO = Path(__file__).resolve().parents[1]


def camera(tilt_deg: float = 10.0) -> PinholeCamera:
    """A camera 2.4 m up, off-centre and tilted, that sees the whole arena at 1280x960."""
    return PinholeCamera.overhead(
        (1280, 960), 1000.0, (0.15, -0.35, 2.4), tilt_rad=math.radians(tilt_deg), yaw_rad=0.2
    )


def marker(tag_id: int, px: int = 80) -> np.ndarray:
    """The tag with a white border of one cell: (px * 10 / 8) square, uint8."""
    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
    m = cv2.aruco.generateImageMarker(d, tag_id, px)
    cell = px // 8
    return cv2.copyMakeBorder(m, cell, cell, cell, cell, cv2.BORDER_CONSTANT, value=255)


def draw_tags(
    cam: PinholeCamera, poses: dict[int, tuple[float, float, float]], *, z_m=TAG_HEIGHT_M
):
    """A grey floor with a white robot-top square and a tag at each pose (x, y, theta)."""
    w, h = cam.image_size
    img = np.full((h, w), 150, np.uint8)
    to_image = cam.plane_to_image(z_m)
    for tid, (x, y, th) in poses.items():
        m = marker(tid)
        p = m.shape[0]
        side = TAG_SIZE_M * 10 / 8  # with its white border
        # Marker pixels (col, row) -> tag frame (x right, y up as printed) -> arena.
        to_tag = np.array([[side / p, 0, -side / 2], [0, -side / p, side / 2], [0, 0, 1]])
        c, s = math.cos(th), math.sin(th)
        to_arena = np.array([[c, -s, x], [s, c, y], [0, 0, 1]])
        # The pixel (0, 0) covers [-0.5, 0.5]: shift by half a pixel.
        half = np.array([[1, 0, 0.5], [0, 1, 0.5], [0, 0, 1]])
        hm = to_image @ to_arena @ to_tag @ half
        warped = cv2.warpPerspective(m, hm, (w, h), flags=cv2.INTER_AREA, borderValue=0)
        inside = cv2.warpPerspective(np.full_like(m, 255), hm, (w, h), flags=cv2.INTER_LINEAR)
        a = inside.astype(float) / 255.0
        img = (img * (1 - a) + warped * a).round().astype(np.uint8)
    return img


def degrade(img: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    img = cv2.GaussianBlur(img, (0, 0), 1.0)
    img = np.clip(img + rng.normal(0, 3.0, img.shape), 0, 255).astype(np.uint8)
    _, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 85])
    return cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE)


def random_poses(rng, ids, half=ARENA_HALF_M - 0.12):
    out: dict[int, tuple[float, float, float]] = {}
    while len(out) < len(ids):
        x, y = rng.uniform(-half, half, 2)
        if all(math.hypot(x - a, y - b) > 0.2 for a, b, _ in out.values()):
            out[ids[len(out)]] = (float(x), float(y), float(rng.uniform(-math.pi, math.pi)))
    return out


def angle_error_deg(a: float, b: float) -> float:
    return abs(math.degrees(math.remainder(a - b, 2 * math.pi)))


def test_poses_within_1_cm_and_2_degrees_under_perspective_blur_and_occlusion():
    cam = camera()
    tracker = TagTracker(cam.image_to_plane(TAG_HEIGHT_M), tag_size_m=TAG_SIZE_M)
    rng = np.random.default_rng(3)
    worst_m, worst_deg, n = 0.0, 0.0, 0
    for trial in range(3):
        truth = random_poses(rng, [0, 1, 2, 3, 7, 12, 25, 586])
        img = draw_tags(cam, truth)
        # A cable across one tag covers some of its cells (the border stays whole).
        uv = cam.project(np.array([[*truth[3][:2], TAG_HEIGHT_M]]))[0]
        cv2.line(img, (int(uv[0]) - 6, int(uv[1]) - 3), (int(uv[0]) + 5, int(uv[1]) + 4), 90, 3)
        # A shadow over half of another.
        uv = cam.project(np.array([[*truth[7][:2], TAG_HEIGHT_M]]))[0]
        shade = img[int(uv[1]) - 30 : int(uv[1]) + 30, int(uv[0]) : int(uv[0]) + 40]
        shade[:] = (shade * 0.7).astype(np.uint8)
        img = degrade(img, rng)
        got = tracker.locate(cv2.cvtColor(img, cv2.COLOR_GRAY2BGR), t_s=float(trial))
        assert sorted(got) == sorted(truth), f"trial {trial}: found {sorted(got)}"
        for tid, (x, y, th) in truth.items():
            p = got[tid]
            assert isinstance(p, TagPose) and p.t_s == float(trial)
            err = math.hypot(p.x_m - x, p.y_m - y)
            assert err < 0.01, f"tag {tid}: {err * 100:.2f} cm off"
            assert angle_error_deg(p.theta_rad, th) < 2.0
            worst_m, worst_deg = max(worst_m, err), max(worst_deg, angle_error_deg(p.theta_rad, th))
            n += 1
    assert n == 24
    # Typically a millimetre and a few tenths of a degree: far inside the bounds.
    assert worst_m < 0.004 and worst_deg < 1.0, (worst_m, worst_deg)


def test_theta_is_the_tags_x_axis_counter_clockwise():
    cam = PinholeCamera.overhead((640, 640), 600.0, (0.0, 0.0, 2.0))
    tracker = TagTracker(cam.image_to_plane(TAG_HEIGHT_M))
    for th in (0.0, math.pi / 2, math.pi, -math.pi / 2, 0.3):
        got = tracker.locate(draw_tags(cam, {5: (0.2, -0.1, th)}), t_s=0.0)[5]
        assert angle_error_deg(got.theta_rad, th) < 0.5
        assert abs(got.x_m - 0.2) < 0.002 and abs(got.y_m + 0.1) < 0.002


def test_sub_pixel_positions_follow_the_tag():
    # Half-pixel steps of the tag must show as half-pixel steps of the pose
    # (and pupil-apriltags' half-pixel offset is taken out).
    cam = PinholeCamera.overhead((640, 640), 600.0, (0.0, 0.0, 2.0))
    tracker = TagTracker(cam.image_to_plane(TAG_HEIGHT_M))
    m_per_px = (2.0 - TAG_HEIGHT_M) / 600.0
    for k in range(4):
        x = 0.1 + k * 0.5 * m_per_px
        got = tracker.locate(draw_tags(cam, {1: (x, 0.05, 0.4)}), t_s=0.0)[1]
        assert abs(got.x_m - x) < 0.15 * m_per_px
        assert abs(got.y_m - 0.05) < 0.15 * m_per_px


def test_an_unseen_tag_is_held_then_dropped():
    cam = PinholeCamera.overhead((640, 640), 600.0, (0.0, 0.0, 2.0))
    tracker = TagTracker(cam.image_to_plane(TAG_HEIGHT_M), hold_s=1.0, tag_ids=[1, 2])
    both = draw_tags(cam, {1: (0.2, 0.2, 0.0), 2: (-0.3, 0.1, 1.0), 9: (0.0, -0.4, 0.0)})
    one = draw_tags(cam, {1: (0.25, 0.2, 0.0)})
    first = tracker.locate(both, t_s=10.0)
    assert sorted(first) == [1, 2]  # tag 9 is not one of ours
    held = tracker.locate(one, t_s=10.6)
    assert held[2] == first[2] and held[2].t_s == 10.0  # kept, with the time it was seen
    assert held[1].t_s == 10.6 and abs(held[1].x_m - 0.25) < 0.002
    assert sorted(tracker.locate(one, t_s=11.0)) == [1, 2]
    assert sorted(tracker.locate(one, t_s=11.01)) == [1]  # more than hold_s: not localised
    tracker.reset()
    assert tracker.locate(np.full((640, 640, 3), 150, np.uint8), t_s=12.0) == {}


def test_a_tag_of_the_wrong_size_is_dropped():
    cam = PinholeCamera.overhead((640, 640), 600.0, (0.0, 0.0, 2.0))
    img = draw_tags(cam, {4: (0.0, 0.0, 0.0)}, z_m=0.6)  # much closer: looks 30 % larger
    assert TagTracker(cam.image_to_plane(TAG_HEIGHT_M)).locate(img, 0.0)
    assert not TagTracker(cam.image_to_plane(TAG_HEIGHT_M), tag_size_m=TAG_SIZE_M).locate(img, 0.0)


# ----------------------------------------------------------------------------- homographies


def test_a_floor_plane_homography_misplaces_tags_at_the_robots_height():
    """What a floor fit costs: d * h / (H - h) for a tag d from below the camera.

    Both fits come from the same 3x3 grid of known points through the tilted
    camera, one grid on the floor, the other on blocks at the tags' height."""
    cam = camera(tilt_deg=10.0)
    grid = np.array([(x, y) for x in (-0.8, 0.0, 0.8) for y in (-0.8, 0.0, 0.8)])
    floor_fit = fit_homography(cam.project(np.c_[grid, np.zeros(9)]), grid)
    tag_fit = fit_homography(cam.project(np.c_[grid, np.full(9, TAG_HEIGHT_M)]), grid)
    rng = np.random.default_rng(0)
    xy = rng.uniform(-0.85, 0.85, (400, 2))
    uv = cam.project(np.c_[xy, np.full(len(xy), TAG_HEIGHT_M)])
    floor_err = np.hypot(*(apply_homography(floor_fit, uv) - xy).T)
    tag_err = np.hypot(*(apply_homography(tag_fit, uv) - xy).T)
    assert tag_err.max() < 1e-6
    # The floor fit's error is the parallax of the tag's height, as the formula says.
    cx, cy, cz = cam.position_m
    d = np.hypot(xy[:, 0] - cx, xy[:, 1] - cy)
    assert np.allclose(floor_err, d * TAG_HEIGHT_M / (cz - TAG_HEIGHT_M), atol=1e-6)
    # Measured here: 0.2 to 6.6 cm over the arena, median 2.9 cm.
    assert 0.045 < floor_err.max() < 0.07 and 0.02 < np.median(floor_err) < 0.04


def test_a_homography_from_tags_at_known_places():
    """docs/hardware.md's procedure: tags at the height of the plane, their centres measured."""
    cam = camera()
    places = {
        tid: (x, y)
        for tid, (x, y) in zip(
            range(20, 29), [(x, y) for x in (-0.8, 0.0, 0.8) for y in (-0.8, 0.0, 0.8)], strict=True
        )
    }
    img = degrade(
        draw_tags(cam, {t: (x, y, 0.7 * t) for t, (x, y) in places.items()}),
        np.random.default_rng(2),
    )
    h = homography_from_tags(img, places)
    xy = np.random.default_rng(1).uniform(-0.9, 0.9, (200, 2))
    uv = cam.project(np.c_[xy, np.full(len(xy), TAG_HEIGHT_M)])
    err = np.hypot(*(apply_homography(h, uv) - xy).T)
    assert err.max() < 0.001  # 0.2 mm here, anywhere in the arena, from nine tag centres
    three = draw_tags(cam, {t: (*places[t], 0.0) for t in (20, 21, 22)})
    with pytest.raises(ValueError, match=r"found 3 of the tags, need 4; not found: 23, 24"):
        homography_from_tags(three, {t: places[t] for t in range(20, 25)})


@pytest.mark.parametrize(
    ("uv", "xy", "message"),
    [
        ([[0, 0], [1, 0], [0, 1]], [[0, 0], [1, 0], [0, 1]], r"at least 4 point pairs, got 3"),
        ([[0, 0], [1, 0], [2, 0], [3, 0]], [[0, 0], [1, 0], [0, 1], [1, 1]], r"collinear"),
        ([[0, 0], [1, 0], [2, 0], [0, 1]], [[0, 0], [1, 0], [0, 1], [1, 1]], r"3 of the 4"),
        ([[0, 0], [1, 0], [1, 0], [0, 1]], [[0, 0], [1, 0], [0, 1], [1, 1]], r"duplicate"),
        ([[0, 0], [1, 0], [1, 1], [0, 1]], [[0, 0], [1, 0], [1, 1]], r"must pair up"),
        ([[0, 0], [1, 0], [1, 1], [0, np.nan]], [[0, 0], [1, 0], [1, 1], [0, 1]], r"finite"),
        ([[0, 0, 0]] * 4, [[0, 0]] * 4, r"\(N, 2\) array"),
        ("abcd", [[0, 0]] * 4, r"array"),
    ],
)
def test_degenerate_homography_input_is_refused(uv, xy, message):
    with pytest.raises(ValueError, match=message):
        fit_homography(uv, xy)


def test_ransac_leaves_out_a_wrong_click():
    cam = camera()
    grid = np.array([(x, y) for x in (-0.8, -0.3, 0.3, 0.8) for y in (-0.8, 0.0, 0.8)], float)
    uv = cam.project(np.c_[grid, np.zeros(len(grid))])
    uv[4] += (25.0, -10.0)  # one point clicked 27 px off
    plain = fit_homography(uv, grid)
    robust = fit_homography(uv, grid, ransac_px=2.0)
    truth = cam.image_to_plane(0.0)
    probe = cam.project(np.c_[grid * 0.9, np.zeros(len(grid))])
    assert np.abs(apply_homography(robust, probe) - apply_homography(truth, probe)).max() < 1e-6
    assert np.abs(apply_homography(plain, probe) - apply_homography(truth, probe)).max() > 0.005


@pytest.mark.parametrize("suffix", [".yaml", ".npy"])
def test_homographies_save_and_load(tmp_path, suffix):
    h = camera().image_to_plane(TAG_HEIGHT_M)
    path = tmp_path / f"h{suffix}"
    save_homography(path, h, plane_z_m=TAG_HEIGHT_M, note="test")
    assert np.array_equal(load_homography(path), h)
    t = TagTracker(path)
    assert np.array_equal(t.image_to_arena, h)


def test_bad_homography_files_are_refused(tmp_path):
    (tmp_path / "a.yaml").write_text("format: other\n")
    (tmp_path / "b.yaml").write_text(
        "format: cachecons-homography/1\nimage_to_arena: [[1, 0, 0], [0, 1, 0], [0, 0, 0]]\n"
    )
    (tmp_path / "e.yaml").write_text(
        "format: cachecons-homography/1\nimage_to_arena: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\n"
        "notes: x\n"
    )
    (tmp_path / "f.yaml").write_text("format: cachecons-homography/1\nplane_z_m: high\n")
    (tmp_path / "g.yaml").write_text("")
    np.save(tmp_path / "c.npy", np.array([object()]), allow_pickle=True)
    np.save(tmp_path / "d.npy", np.eye(2))
    for name, message in [
        ("a.yaml", r"a.yaml: not a homography file \(format: cachecons-homography/1\); got format"),
        ("b.yaml", r"b.yaml: image_to_arena: must be invertible"),
        ("e.yaml", r"e.yaml: notes: unknown key; did you mean 'note'\?"),
        ("f.yaml", r"f.yaml: image_to_arena: required \(the 3x3 matrix"),
        ("g.yaml", r"g.yaml: not a homography file .*; the file is empty"),
        ("c.npy", r"not a readable homography|pickle"),
        ("d.npy", r"3x3"),
        ("missing.yaml", r"no such file"),
    ]:
        with pytest.raises(ValueError, match=message):
            load_homography(tmp_path / name)
    with pytest.raises(ValueError, match=r"3x3"):
        TagTracker(np.eye(2))


# ----------------------------------------------------------------------------- pucks from above


def test_pucks_are_found_by_colour_from_above():
    cam = PinholeCamera.overhead((800, 800), 700.0, (0.0, 0.0, 2.4), tilt_rad=0.1)
    palette = load_palette(builtin_palette_path("sim")).with_colours(2)
    to_image = cam.plane_to_image(PUCK_HEIGHT_M)
    w, h = cam.image_size
    img = np.full((h, w, 3), 235, np.uint8)
    rng = np.random.default_rng(1)
    # A cluster of touching pucks and some alone, in red and green.
    xy = np.r_[
        [[0.3 + 0.063 * i, -0.2] for i in range(4)],
        [[0.3 + 0.063 * i + 0.0315, -0.2 + 0.0546] for i in range(3)],
        rng.uniform(-0.8, 0.8, (6, 2)),
    ]
    colour = np.r_[np.zeros(7, int), np.arange(6) % 2]
    bgr = {0: (0, 0, 230), 1: (0, 230, 0)}
    for (x, y), k in zip(xy, colour, strict=True):
        for radius, fill in ((PUCK_RADIUS_M, (255, 255, 255)), (PUCK_DOT_RADIUS_M, bgr[k])):
            ring = [
                (x + radius * math.cos(a), y + radius * math.sin(a))
                for a in np.linspace(0, 6.28, 48)
            ]
            pts = apply_homography(to_image, ring)
            cv2.fillPoly(img, [np.round(pts * 16).astype(np.int32)], fill, cv2.LINE_AA, shift=4)
    img = cv2.GaussianBlur(img, (0, 0), 0.8)
    found, cols = PuckLocator(cam.image_to_plane(PUCK_HEIGHT_M), palette).locate(img)
    assert len(found) == len(xy)
    for k in (0, 1):
        want, got = xy[colour == k], found[cols == k]
        d = np.hypot(*(want[:, None] - got[None]).transpose(2, 0, 1))
        assert np.all(d.min(axis=1) < 0.005), d.min(axis=1)


# --------------------------------------------------------------------------- detector lifetime


class _CallLog:
    """Forwards attribute access to a ctypes library and records the C functions called."""

    def __init__(self, lib, calls: list[str]) -> None:
        self._lib, self._calls = lib, calls

    def __getattr__(self, name: str):
        fn = getattr(self._lib, name)
        calls = self._calls

        class Recorded:
            def __setattr__(self, attr, value):  # restype, argtypes
                setattr(fn, attr, value)

            def __call__(self, *args):
                calls.append(name)
                return fn(*args)

        return Recorded()


def test_our_detector_detaches_its_families_before_they_are_freed():
    """The real C calls, in order: the detector lets go of the families before they die."""
    from platforms.srv1.apriltag_detector import TagDetector

    det = TagDetector(families="tag36h11", nthreads=1)
    calls: list[str] = []
    det.libc = _CallLog(det.libc, calls)
    del det
    gc.collect()
    assert calls == [
        "apriltag_detector_clear_families",
        "tag36h11_destroy",
        "apriltag_detector_destroy",
    ]


_BUILD_AND_DROP = """
import gc, sys
from pupil_apriltags import Detector
from platforms.srv1.apriltag_detector import TagDetector
cls = {"plain": Detector, "ours": TagDetector}[sys.argv[1]]
for _ in range(2):
    d = cls(families="tag36h11", nthreads=1)
    del d
    gc.collect()
"""


def _apriltag_errors(kind: str) -> list[str]:
    """Memcheck's errors inside libapriltag when ``kind`` detectors are built and dropped."""
    res = subprocess.run(
        [
            "valgrind",
            "--tool=memcheck",
            "--num-callers=6",
            sys.executable,
            "-c",
            _BUILD_AND_DROP,
            kind,
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert res.returncode == 0, res.stderr[-2000:]
    blocks = re.split(r"==\d+== \n", res.stderr)
    return [b for b in blocks if re.search(r"Invalid (read|write|free)", b) and "libapriltag" in b]


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("valgrind") is None, reason="needs valgrind")
def test_memcheck_finds_no_use_after_free_in_our_detector_but_does_in_the_plain_one():
    """pupil-apriltags' own destructor writes to freed memory (pupil-labs/apriltags#65).

    The plain half is the control: it shows that memcheck sees the bug this
    test is about.  If it fails, a release fixed it, and ``TagDetector`` can go.
    """
    assert _apriltag_errors("ours") == []
    plain = _apriltag_errors("plain")
    assert any("Invalid write" in b and "quick_decode_uninit" in b for b in plain), plain
