"""The calibrate tool, run as a user would, on the committed synthetic clicks."""

import subprocess
import sys

import numpy as np

from tools.cli import main
from visionmap import calibration as C


def test_calibrate_synthetic_end_to_end(tmp_path, capsys, synthetic_dir):
    out = tmp_path / "cal.npz"
    code = main(
        [
            "calibrate",
            str(synthetic_dir / "clicks_160x120.csv"),
            "--image-size",
            "160x120",
            "--gripper-body",
            str(synthetic_dir / "gripper_body_160x120.png"),
            "--gripper-hole",
            str(synthetic_dir / "gripper_hole_160x120.png"),
            "--image",
            str(synthetic_dir / "grid_160x120.png"),
            "--overlay",
            str(tmp_path / "overlay.png"),
            "--phase2",
            str(tmp_path / "phase2.csv"),
            "-o",
            str(out),
        ]
    )
    text = capsys.readouterr().out
    assert code == 0
    assert "fit residual: rms" in text and "leave-one-out ground error:" in text
    assert "model: median" in text and "griddata: median" in text
    cal = C.load(out)
    assert cal.gripper_hole.sum() > 50 and cal.gripper_body.sum() > 50
    assert (tmp_path / "overlay.png").stat().st_size > 1000
    pix, _ = C.load_phase2(tmp_path / "phase2.csv")
    assert len(pix) == cal.n_valid
    # The camera it finds is the one that rendered the view (clicks are on puck tops).
    from visionmap.synthetic import PUCK_HEIGHT_M, reference_camera

    truth = reference_camera((160, 120))
    assert abs(cal.camera.position_m[2] - (truth.position_m[2] - PUCK_HEIGHT_M)) < 0.003


def test_committed_synthetic_files_are_reproducible(tmp_path, synthetic_dir):
    from tools.synth import make_synthetic_grid

    paths = make_synthetic_grid((160, 120), tmp_path)
    for key, p in paths.items():
        committed = synthetic_dir / p.name
        assert committed.read_bytes() == p.read_bytes(), f"{committed} differs from a fresh {key}"


def test_console_script_runs(tmp_path, synthetic_dir):
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "tools.cli",
            "calibrate",
            str(synthetic_dir / "clicks_160x120.csv"),
            "--image-size",
            "160x120",
            "--no-loo",
            "-o",
            str(tmp_path / "c.npz"),
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    assert r.returncode == 0, r.stderr
    assert np.isfinite(C.load(tmp_path / "c.npz").lut).any()
