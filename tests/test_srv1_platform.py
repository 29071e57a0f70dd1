"""The srv1 platform's parts that need no robot: its YAML, the drive mapping, overhead sources.

The shipped configs under ``configs/srv1`` are checked here too: the real
robots' example parses once the files it names exist, and the emulator's
platform config matches the emulator's overhead camera.
"""

from __future__ import annotations

import math
import shutil
import time

import cv2
import numpy as np
import pytest
import yaml
from conftest import REPO
from hypothesis import given
from hypothesis import strategies as st

from behaviours import Command
from platforms import WorldSpec, check_platform_spec
from platforms.srv1 import DriveMapping, SRV1Platform, load_homography, save_homography
from platforms.srv1.config import config_from_params, load_config, parse_config
from platforms.srv1.drive import command_for_velocities
from platforms.srv1.emulator import (
    emulator_config_from_dict,
    load_emulator_config,
    overhead_camera,
    sim_calibration_path,
)
from platforms.srv1.overhead import FolderSource, OverheadError, UrlSource, open_source
from tools.config import ConfigError, config_from_dict
from visionmap.geometry import ARENA_WIDTH_M, PUCK_HEIGHT_M

SRV1 = REPO / "configs" / "srv1"
CAL = str(sim_calibration_path((320, 240)))
H = np.array([[0.002, 0.0, -1.0], [0.0, -0.002, 1.0], [0.0, 0.0, 1.0]])


def minimal(**over) -> dict:
    cfg = {
        "robots": [
            {"id": 113, "host": "10.0.0.13", "tag": 0, "calibration": CAL, "palette": "sim"},
            {"id": 114, "host": "10.0.0.14", "tag": 1, "calibration": CAL, "palette": "sim"},
        ],
        "overhead": {"source": "http://127.0.0.1:9/frame.jpg", "tags": {"homography": H.tolist()}},
    }
    cfg.update(over)
    return cfg


# ----------------------------------------------------------------------------- the YAML


def test_a_minimal_config_and_its_defaults():
    c = parse_config(minimal())
    assert [r.id for r in c.robots] == ["113", "114"] and c.robots[0].port == 10001
    assert c.robots[0].resolution == (320, 240) and c.robots[0].calibration.image_size == (320, 240)
    assert c.drive.mapping == DriveMapping() and c.drive.mapping.run_s == 0.075
    assert c.drive.wait_for_run and c.overhead.pucks is None
    assert np.array_equal(c.overhead.tags.homography, H)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"robotz": []}, r"robotz: unknown setting; did you mean 'robots'"),
        ({"robots": []}, r"robots: must be a non-empty list"),
        ({"format": "x/2"}, r"format: must be 'cachecons-srv1/1'"),
        ({"resolution": [640, 400]}, r"resolution: must be one of \[160, 120\]"),
        ({"resolution": [160, 120]}, r"robots\[0\].calibration: .* is for 320x240, the robot's"),
        ({"timeout_s": 0}, r"timeout_s: must be a number in \(0, 60\]"),
        ({"drive": {"run_s": 3.0}}, r"drive.run_s: must be a number in \[0.01, 2.55\], got 3.0"),
        ({"drive": {"run": 0.1}}, r"drive.run: unknown setting; did you mean 'run_s'"),
        (
            {"drive": {"run_s": "fast"}},
            r"^drive.run_s: must be a number in \[0.01, 2.55\], got 'fast'$",
        ),
        ({"retry": {"first_s": 2, "longest_s": 1}}, r"retry.longest_s: must be >= first_s"),
        ({"overhead": {"source": 0}}, r"overhead.tags.homography: required"),
        ({"overhead": {"source": True, "tags": {}}}, r"overhead.source: must be a capture"),
        ({"overhead": {"source": "no/such/dir", "tags": {}}}, r"is not a folder \(nor a URL\)"),
    ],
)
def test_config_errors_name_the_setting(change, message):
    with pytest.raises(ValueError, match=message):
        parse_config(minimal(**change))


@pytest.mark.parametrize(
    ("robot", "message"),
    [
        ({"host": ""}, r"robots\[1\].host: must be a non-empty string"),
        ({"port": 70000}, r"robots\[1\].port: must be an integer in 1..65535"),
        ({"tag": 0}, r"robots\[1\]: the same tag as robots\[0\]"),
        ({"id": 113}, r"robots\[1\]: the same id as robots\[0\]"),
        ({"host": "10.0.0.13"}, r"robots\[1\]: the same host and port as robots\[0\]"),
        ({"calibration": "missing.npz"}, r"robots\[1\].calibration: .*missing.npz: no such file"),
        ({"palette": "nope"}, r"robots\[1\].palette: no built-in palette 'nope'"),
        ({"tag_offset_m": [1]}, r"robots\[1\].tag_offset_m: must be a pair"),
        ({"colour": "red"}, r"robots\[1\].colour: unknown setting"),
    ],
)
def test_robot_errors_name_the_robot(robot, message):
    cfg = minimal()
    cfg["robots"][1] |= robot
    with pytest.raises(ValueError, match=message):
        parse_config(cfg)


def test_homographies_inline_or_from_files(tmp_path):
    save_homography(tmp_path / "h.yaml", H, plane_z_m=0.1)
    cfg = minimal()
    cfg["overhead"]["tags"]["homography"] = "h.yaml"
    assert np.array_equal(parse_config(cfg, base=tmp_path).overhead.tags.homography, H)
    cfg["overhead"]["tags"]["homography"] = [[1, 0], [0, 1]]
    with pytest.raises(ValueError, match=r"^overhead.tags.homography: must be a 3x3 matrix, got"):
        parse_config(cfg)


def test_the_trial_config_names_the_platform_params(tmp_path):
    base = {"platform": {"name": "srv1"}, "robots": {"count": 2}, "pucks": {"count": 10}}
    with pytest.raises(ConfigError, match=r"platform.params.config: required"):
        config_from_dict(base)
    (tmp_path / "p.yaml").write_text(yaml.safe_dump(minimal()))
    ok = base | {"platform": {"name": "srv1", "params": {"config": str(tmp_path / "p.yaml")}}}
    config_from_dict(ok)  # checked without connecting to anything
    with pytest.raises(ConfigError, match=r"robots.count: 4, but .*p.yaml lists 2 robots"):
        config_from_dict(ok | {"robots": {"count": 4}})
    with pytest.raises(ConfigError, match=r"camera.type: the srv1 platform uses the robots' own"):
        config_from_dict(ok | {"camera": {"type": "rendered"}})
    srv1 = minimal()
    for r in srv1["robots"]:
        r["palette"] = "srv1"  # red and green only
    (tmp_path / "q.yaml").write_text(yaml.safe_dump(srv1))
    two = base | {"platform": {"name": "srv1", "params": {"config": str(tmp_path / "q.yaml")}}}
    config_from_dict(two | {"pucks": {"count": 10, "colours": 2}})
    with pytest.raises(ConfigError, match=r"pucks.colours: 3 colours are red, green, yellow"):
        config_from_dict(two | {"pucks": {"count": 10, "colours": 3}})
    bad = ok | {"platform": {"name": "srv1", "params": {"config": "x.yaml", "robots": []}}}
    with pytest.raises(ConfigError, match=r"platform.params.robots: give either 'config'"):
        config_from_dict(bad)
    with pytest.raises(ConfigError, match=r"platform.params.config: .*nope.yaml: no such file"):
        config_from_dict(ok | {"platform": {"name": "srv1", "params": {"config": "nope.yaml"}}})
    inline = ok | {"platform": {"name": "srv1", "params": minimal(timeout_s=-1)}}
    with pytest.raises(ConfigError, match=r"platform.params.timeout_s: must be"):
        config_from_dict(inline)


def test_the_real_robots_example_parses_once_its_files_exist(tmp_path):
    d = tmp_path / "srv1"
    d.mkdir()
    shutil.copy(SRV1 / "robots.yaml", d)
    (d / "calibrations").mkdir()
    for robot in (113, 114, 115, 116):
        shutil.copy(CAL, d / "calibrations" / f"robot{robot}_320x240.npz")
    save_homography(d / "overhead_tags_homography.yaml", H, plane_z_m=0.1)
    save_homography(d / "overhead_pucks_homography.yaml", H, plane_z_m=PUCK_HEIGHT_M)
    c = load_config(d / "robots.yaml")
    assert [r.host for r in c.robots] == [f"192.168.0.11{k}" for k in (3, 4, 5, 6)]
    assert c.overhead.source == 0 and c.drive.mapping.run_s == 0.075 and c.drive.wait_for_run
    check_platform_spec(
        "srv1", WorldSpec(n_robots=4, n_colours=2), {"config": str(d / "robots.yaml")}
    )


def test_the_emulators_platform_config_matches_the_emulator():
    emu = load_emulator_config(SRV1 / "emulator.yaml")
    plat = load_config(SRV1 / "emulator_platform.yaml")
    cam = overhead_camera(emu.overhead, ARENA_WIDTH_M * emu.arena_scale / 2)
    assert np.allclose(plat.overhead.tags.homography, cam.image_to_plane(emu.overhead.tag_height_m))
    assert np.allclose(plat.overhead.pucks.homography, cam.image_to_plane(PUCK_HEIGHT_M))
    assert [(r.port, r.tag) for r in plat.robots] == list(emu.robots)
    assert all(r.tag_offset_m == emu.tag_offset_m for r in plat.robots)
    assert plat.overhead.source == f"http://127.0.0.1:{emu.overhead.port}/frame.jpg"
    trial = yaml.safe_load((SRV1 / "trial_emulator.yaml").read_text())
    assert trial["platform"]["params"]["config"] == "configs/srv1/emulator_platform.yaml"


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"robots": [{"port": 1, "tag": 0}, {"port": 2, "tag": 0}]}, r"its own tag"),
        ({"reply": "later"}, r"reply: must be one of at_once, after_run"),
        ({"faults": [{"robot": 0, "kind": "silence"}]}, r"did you mean 'silent'"),
        (
            {"faults": [{"robot": 5, "kind": "slow"}]},
            r"faults\[0\].robot: must be an integer in 0..1",
        ),
        ({"overhead": {"tilt": 3}}, r"overhead.tilt: unknown setting; did you mean 'tilt_deg'"),
        ({"drive": {"run_s": 9}}, r"drive.run_s: must be a number in \[0.01, 2.55\], got 9.0"),
        (
            {"drive": {"run_s": "fast"}},
            r"^drive.run_s: must be a number in \[0.01, 2.55\], got 'fast'$",
        ),
        ({"drive": {"track_m": 0}}, r"^drive.track_m: must be a number > 0, got 0.0$"),
        ({"tag_offset_m": [0, None]}, r"^tag_offset_m: must be a finite number, got None$"),
    ],
)
def test_emulator_config_errors(change, message):
    base = {"robots": [{"port": 0, "tag": 0}, {"port": 0, "tag": 1}]}
    with pytest.raises(ValueError, match=message):
        emulator_config_from_dict(base | change)


# ----------------------------------------------------------------------------- the drive mapping


def test_the_mapping_uses_the_simulators_motion_law():
    from platforms.pybullet_sim.motion import command_velocities

    m = DriveMapping()
    for fwd, turn in [(1.0, 0.0), (0.5, 0.3), (-1.0, -0.2), (0.0, 1.2), (1.0, math.pi / 4)]:
        assert np.allclose(m.body_velocities(Command(fwd, turn)), command_velocities(fwd, turn))


def test_track_speeds_of_typical_commands():
    m = DriveMapping(speed_at_100_m_s=0.3, track_m=0.12)
    left, right = m.wheel_speeds(Command(1.0, 0.0))
    assert left == right == pytest.approx(100 * 0.201 / 0.3)
    left, right = m.wheel_speeds(Command(-0.5, 0.0))
    assert left == right == pytest.approx(-50 * 0.201 / 0.3)
    left, right = m.wheel_speeds(Command(0.0, -math.pi / 2))  # a spin to the right
    assert left == pytest.approx(-right) and left > 0
    # Beyond 100 both tracks scale down together (the curvature stays).
    fast = DriveMapping(speed_at_100_m_s=0.1)
    left, right = fast.wheel_speeds(Command(1.0, 0.2))
    v, w = fast.body_velocities(Command(1.0, 0.2))
    assert max(abs(left), abs(right)) == pytest.approx(100.0)
    lv, rv = left * 0.001, right * 0.001
    assert (rv - lv) / fast.track_m / (0.5 * (lv + rv)) == pytest.approx(w / v)


@given(
    st.floats(-1.0, 1.0),
    st.floats(-3.0, 3.0),
    st.floats(0.05, 1.0),
    st.floats(0.05, 0.3),
)
def test_the_mapping_stays_in_range_and_the_emulator_inverts_it(fwd, turn, s100, track):
    m = DriveMapping(speed_at_100_m_s=s100, track_m=track)
    left, right = m.wheel_speeds(Command(fwd, turn))
    assert -100.0 <= left <= 100.0 and -100.0 <= right <= 100.0
    v, w = m.velocities(left, right)
    bv, bw = m.body_velocities(Command(fwd, turn))
    big = max(
        abs(x) for x in ((bv - bw * track / 2) * 100 / s100, (bv + bw * track / 2) * 100 / s100)
    )
    scale = min(1.0, 100.0 / big) if big > 0 else 1.0
    assert v == pytest.approx(bv * scale, abs=1e-9) and w == pytest.approx(bw * scale, abs=1e-9)
    if scale == 1.0:  # the emulator's robot gets back the command the behaviour gave
        f2, t2 = command_for_velocities(v, w)
        assert m.body_velocities(Command(f2, t2)) == pytest.approx((bv, bw), abs=1e-9)


def test_bad_mappings_are_refused():
    with pytest.raises(ValueError, match=r"run_s must be in \[0.01, 2.55\]"):
        DriveMapping(run_s=0.0)
    with pytest.raises(ValueError, match=r"track_m must be > 0"):
        DriveMapping(track_m=-1)
    with pytest.raises(TypeError, match=r"command must be a Command"):
        DriveMapping().wheel_speeds((1.0, 0.0))


# ----------------------------------------------------------------------------- overhead sources


def test_a_folder_of_images_in_name_order_then_the_last_again(tmp_path):
    for k in (2, 0, 1):
        cv2.imwrite(str(tmp_path / f"frame_{k}.png"), np.full((4, 6, 3), 10 * k, np.uint8))
    (tmp_path / "notes.txt").write_text("not an image")
    src = open_source(str(tmp_path), timeout_s=1.0)
    assert isinstance(src, FolderSource)
    got = [int(src.grab()[0][0, 0, 0]) for _ in range(5)]
    assert got == [0, 10, 20, 20, 20]
    (tmp_path / "frame_0.png").write_bytes(b"garbage")
    with pytest.raises(OverheadError, match=r"not a decodable image"):
        FolderSource(tmp_path).grab()
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(OverheadError, match=r"no .png or .jpg images"):
        FolderSource(empty)


def test_a_url_nobody_serves_is_an_overhead_error():
    src = open_source("http://127.0.0.1:9/frame.jpg", timeout_s=0.5)
    assert isinstance(src, UrlSource)
    with pytest.raises(OverheadError, match=r"127.0.0.1:9"):
        src.grab()


def test_capture_sources_keep_the_latest_frame(tmp_path):
    path = tmp_path / "v.mp4"
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 25.0, (64, 48))
    for k in range(5):
        w.write(np.full((48, 64, 3), 40 * k, np.uint8))
    w.release()
    src = open_source(f"file://{path}", timeout_s=0.3)
    try:
        first, t1 = src.grab()
        assert first.shape == (48, 64, 3)
        time.sleep(0.3)  # the reader has read to the end of the file
        # No newer frame comes: a grab gives the latest frame read, never an older one.
        last, t2 = src.grab()
        assert t2 >= t1 and abs(int(last.mean()) - 160) < 8
        assert src.grab()[1] == t2
    finally:
        src.close()
        src.close()
    for missing in (99, f"file://{tmp_path / 'none.mp4'}"):
        with pytest.raises(OverheadError, match=r"OpenCV cannot open it"):
            open_source(missing, timeout_s=0.2)


def test_a_platform_without_robots_is_refused_before_connecting():
    with pytest.raises(ValueError, match=r"platform.params.config: required"):
        SRV1Platform.check_spec(WorldSpec(), {})
    with pytest.raises(ValueError, match=r"robots.count: 4, but platform.params lists 2"):
        SRV1Platform.check_spec(WorldSpec(n_robots=4), minimal())
    for camera in ({"type": "rendered"}, {"sensor": "srv1"}, {"sensor_spread": 0.5}, {"lens": 1}):
        with pytest.raises(ValueError, match=r"^camera\.\w+: the srv1 platform uses the robots"):
            SRV1Platform.check_spec(WorldSpec(n_robots=2, camera=camera), minimal())
    SRV1Platform.check_spec(WorldSpec(n_robots=2, camera={"sensor": "none"}), minimal())
    # Perception's settings are the robots' too (touching pucks split by their dot area).
    SRV1Platform.check_spec(WorldSpec(n_robots=2, camera={"dot_area_m2": 0.0027}), minimal())
    with pytest.raises(ValueError, match=r"^camera\.dot_area_m2: dot_area_m2 must be in"):
        SRV1Platform.check_spec(WorldSpec(n_robots=2, camera={"dot_area_m2": 1.0}), minimal())
    assert load_homography  # the public names are there
    config_from_params({"config": str(SRV1 / "emulator_platform.yaml")})
