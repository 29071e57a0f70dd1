"""Bad trial configs are refused before anything runs, naming the file and the YAML path."""

from __future__ import annotations

import pytest
from conftest import REPO

from tools.cli import main

SYNTHETIC = REPO / "calib_data" / "synthetic"


def _trial(capsys, tmp_path, text: str) -> tuple[int, str]:
    cfg = tmp_path / "my.yaml"
    cfg.write_text(text)
    code = main(["trial", str(cfg), "--steps", "2", "--out", str(tmp_path / "out")])
    assert not (tmp_path / "out").exists()  # refused before anything is written
    return code, capsys.readouterr().err.strip().splitlines()[-1]


@pytest.mark.parametrize("value", [".nan", ".inf", "-.inf"])
def test_a_behaviour_parameter_that_is_not_finite(capsys, tmp_path, value):
    code, err = _trial(
        capsys, tmp_path, f"behaviour: {{name: cachecons, params: {{k1: {value}}}}}\n"
    )
    assert code == 2
    assert f"{tmp_path / 'my.yaml'}: behaviour.params.k1: must be a finite number, got" in err


def test_robots_that_do_not_fit_name_the_file_and_the_count(capsys, tmp_path):
    code, err = _trial(capsys, tmp_path, "robots: {count: 200}\n")
    assert code == 2
    assert err.startswith(f"cachecons trial: error: {tmp_path / 'my.yaml'}: robots.count: ")
    assert "at most 75 robots fit; the smallest arena that fits is arena.scale=" in err


def test_a_missing_calibration_or_palette_file(capsys, tmp_path):
    for key in ("calibration", "palette"):
        text = f"platform: {{name: pybullet_sim, params: {{{key}: nowhere/x.npz}}}}\n"
        code, err = _trial(capsys, tmp_path, text)
        assert code == 2
        assert f"my.yaml: platform.params.{key}: nowhere/x.npz: " in err


def test_a_calibration_of_another_camera_is_refused_with_the_reason(capsys, tmp_path):
    # cachecons synth-grid's camera is not the simulated robot's: its gripper hole sees the
    # floor 2 cm behind where the simulated gripper holds a puck, so no robot would ever
    # see one carried (it ran with PC 15-22 % and no pick-up before this check).
    cal = tmp_path / "synth.npz"
    code = main(
        [
            "calibrate",
            str(SYNTHETIC / "clicks_160x120.csv"),
            "--image-size",
            "160x120",
            "--gripper-body",
            str(SYNTHETIC / "gripper_body_160x120.png"),
            "--gripper-hole",
            str(SYNTHETIC / "gripper_hole_160x120.png"),
            "--no-loo",
            "-o",
            str(cal),
        ]
    )
    assert code == 0
    capsys.readouterr()
    text = f"platform: {{name: pybullet_sim, params: {{calibration: {cal}}}}}\n"
    code, err = _trial(capsys, tmp_path, text)
    assert code == 2
    assert f"platform.params.calibration: {cal}: its gripper masks do not match" in err
    assert "perception needs 40% to see a puck carried" in err


def test_the_simulators_own_calibrations_pass_the_gripper_check():
    from platforms.pybullet_sim.sim import carried_dot_fraction, default_calibration_path
    from visionmap import calibration as C

    assert carried_dot_fraction(C.load(default_calibration_path())) > 0.5


def test_more_colours_than_the_palette_has_are_refused_naming_pucks_colours(capsys, tmp_path):
    import yaml

    from visionmap.palette import builtin_palette_path

    palette = yaml.safe_load(builtin_palette_path("sim").read_text())
    palette["pucks"] = palette["pucks"][:1]
    (tmp_path / "one.yaml").write_text(yaml.safe_dump(palette))
    text = f"pucks: {{colours: 2}}\nplatform: {{params: {{palette: {tmp_path / 'one.yaml'}}}}}\n"
    code, err = _trial(capsys, tmp_path, text)
    assert code == 2
    assert "my.yaml: pucks.colours: must be in 1..1 (the colours of platform.params.palette" in err
