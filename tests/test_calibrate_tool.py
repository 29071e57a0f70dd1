"""The calibrate tool, run as a user would, on the committed synthetic clicks."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tools.calibration.calibrate import run_calibrate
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
    from tools.calibration.synth import make_synthetic_grid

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


# --------------------------------------------------------------------------- nonsense fits


def _random_clicks(tmp_path, n=20, seed=0):
    rng = np.random.default_rng(seed)
    uv = rng.uniform([0, 0], [159, 119], (n, 2)).round()
    xy = rng.uniform(-40, 40, (n, 2))
    p = tmp_path / "random.csv"
    p.write_text(
        "xi,yi,Xr,Yr\n"
        + "".join(
            f"{u:.0f},{v:.0f},{x:.2f},{y:.2f}\n" for (u, v), (x, y) in zip(uv, xy, strict=True)
        )
    )
    return p


def _six_sparse_clicks(tmp_path, synthetic_dir):
    rows = (synthetic_dir / "clicks_160x120.csv").read_text().splitlines()
    p = tmp_path / "six.csv"
    p.write_text("\n".join([rows[0]] + [rows[i] for i in (1, 7, 11, 22, 25, 28)]) + "\n")
    return p


def _calibrate(capsys, *args):
    code = main(["calibrate", *map(str, args)])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_random_points_are_refused(tmp_path, capsys):
    clicks = _random_clicks(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    code, text, err = _calibrate(
        capsys, clicks, "--image-size", "160x120", "-o", out / "c.npz", "--phase2", out / "p.csv"
    )
    assert code == 2
    line = err.strip()
    assert "\n" not in line
    assert line.startswith(
        f"cachecons calibrate: error: {clicks}: the model fit cannot be a real camera: "
    )
    assert "reprojected within" in line and "not within 2 px" in line
    assert line.endswith(f"nothing written (--force writes {out / 'c.npz'} anyway)")
    assert "not a real camera:" in text and "fit residual: rms" in text  # the report is shown
    assert list(out.iterdir()) == []  # no calibration, no phase2 table, no temporary


def test_random_points_with_griddata_fold_over(tmp_path, capsys):
    clicks = _random_clicks(tmp_path, seed=1)
    code, _, err = _calibrate(
        capsys, clicks, "--image-size", "160x120", "--method", "griddata", "-o", tmp_path / "c.npz"
    )
    assert code == 2 and "triangles of the points fold over" in err
    assert not (tmp_path / "c.npz").exists()


def test_six_sparse_points_are_refused(tmp_path, capsys, synthetic_dir):
    clicks = _six_sparse_clicks(tmp_path, synthetic_dir)
    code, _, err = _calibrate(capsys, clicks, "--image-size", "160x120", "-o", tmp_path / "c.npz")
    assert code == 2
    assert "only 6 points used: the model's 12 unknowns need at least 12 points" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["six.csv"]


def test_force_writes_a_refused_fit_and_says_so(tmp_path, capsys, synthetic_dir, caplog):
    clicks = _six_sparse_clicks(tmp_path, synthetic_dir)
    out = tmp_path / "c.npz"
    code, text, _ = _calibrate(
        capsys, clicks, "--image-size", "160x120", "--force", "--no-loo", "-o", out
    )
    assert code == 0
    assert f"saved {out} although the fit cannot be a real camera (--force)" in text
    assert "not a real camera: " in text and "only 6 points used" in text
    assert any("--force" in r.getMessage() for r in caplog.records)
    assert C.load(out).method == "model"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.npz", "six.csv"]


@pytest.mark.parametrize("method", C.METHODS)
@pytest.mark.parametrize("name", ["synthetic", "sim"])
def test_stored_clicks_are_accepted(name, method):
    from tests.conftest import CALIB_DATA

    uv, xy = C.load_clicks(CALIB_DATA / name / "clicks_160x120.csv", image_size=(160, 120))
    q = C.assess(C.fit(uv, xy, (160, 120), method))
    assert q.ok, q.problems
    assert q.valid_fraction > 0.15 and q.ground_area_m2 > 0.1


@pytest.mark.srv1_data
@pytest.mark.parametrize("method", C.METHODS)
@pytest.mark.parametrize("tag", ["160x120", "320x240", "640x480"])
@pytest.mark.parametrize("robot", [113, 114, 115])
def test_every_real_click_file_is_accepted(srv1_data, robot, tag, method):
    size = C.parse_image_size(tag)
    uv, xy = C.load_clicks(srv1_data / f"robot{robot}" / f"phase1_{tag}.csv", image_size=size)
    q = C.assess(C.fit(uv, xy, size, method))
    assert q.ok, q.problems
    if method == "model":
        # Far from every limit: a 170-180 degree lens, 6.5-7.2 cm up, within 2 px mostly.
        assert 165 < q.field_of_view_deg < 185
        assert np.quantile(q.residual_px[np.isfinite(q.residual_px)], 0.8) < 0.6 * max(
            2.0, size[0] / 100
        )
        assert q.n_inliers >= 27


def test_no_numpy_warnings_on_nonsense(tmp_path):
    # pytest turns warnings into errors: a fit of nonsense must not warn either.
    rng = np.random.default_rng(5)
    for n, method in ((9, "model"), (14, "griddata")):
        uv = rng.uniform([0, 0], [159, 119], (n, 2))
        xy = rng.uniform(-0.4, 0.4, (n, 2))
        q = C.assess(C.fit(uv, xy, (160, 120), method))
        assert not q.ok
        assert all(isinstance(p, str) for p in q.problems)
        q.summary_lines()


# --------------------------------------------------------------------------- ranges and paths


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["calibrate", "c.csv", "--image-size", "99999999x99999999", "-o", "c.npz"], "too large"),
        (["calibrate", "c.csv", "--image-size", "0x120", "-o", "c.npz"], "both > 0"),
        (
            ["calibrate", "c.csv", "--image-size", "160x120", "--max-range", "0", "-o", "c.npz"],
            "in 0.01..100",
        ),
        (
            ["calibrate", "c.csv", "--image-size", "160x120", "--max-range", "nan", "-o", "c.npz"],
            "in 0.01..100",
        ),
        (
            ["calibrate", "c.csv", "--image-size", "160x120", "--max-range", "far", "-o", "c.npz"],
            "must be a number",
        ),
        (["synth-grid", "--image-size", "2000x2000", "-o", "d"], "too large for synth-grid"),
        (["sim-calibrate", "--click-scale", "0"], "--click-scale: must be in 1..8, got '0'"),
        (["sim-calibrate", "--click-scale", "1.5"], "must be an integer in 1..8"),
        (["sim-calibrate", "--face-px", "100000"], "--face-px: must be in 32..512"),
    ],
)
def test_numeric_options_have_ranges(tmp_path, capsys, monkeypatch, argv, message):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2
    assert message in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_library_ranges():
    from tools.calibration.sim_calibrate import run_sim_calibrate
    from tools.calibration.synth import make_synthetic_grid

    with pytest.raises(ValueError, match=r"click_scale must be an integer in 1\.\.8, got 0"):
        run_sim_calibrate("never", click_scale=0)
    with pytest.raises(ValueError, match=r"max_range_m must be in 0\.01\.\.100 m, got 0\.0"):
        run_sim_calibrate("never", max_range_m=0.0)
    with pytest.raises(ValueError, match="image_size 99999999x99999999 is too large"):
        make_synthetic_grid((99999999, 99999999), "never")
    with pytest.raises(ValueError, match="max_range_m must be in"):
        run_calibrate("c.csv", image_size=(160, 120), out="c.npz", max_range_m=0.0)
    assert not Path("never").exists()


def test_sim_calibrate_renders_no_face_the_renderer_refuses():
    from platforms.pybullet_sim import cameras
    from tools.calibration import sim_calibrate

    assert sim_calibrate.FACE_PX_RANGE[1] == cameras.FACE_PX_RANGE[1]
    assert sim_calibrate.FACE_PX_RANGE[0] >= cameras.FACE_PX_RANGE[0]


def test_sim_calibrate_writes_under_the_working_directory_by_default():
    from tools.cli import build_parser

    args = build_parser().parse_args(["sim-calibrate"])
    assert args.out == Path("calib_data") / "sim" and not args.out.is_absolute()
    help_text = build_parser()._subparsers._group_actions[0].choices["sim-calibrate"].format_help()
    assert "relative to the working directory" in help_text


@pytest.mark.slow
def test_sim_calibrate_cli_in_a_fresh_directory(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["sim-calibrate"]) == 0
    made = sorted(p.name for p in (tmp_path / "calib_data" / "sim").iterdir())
    assert made == [
        "calibration_160x120.npz",
        "clicks_160x120.csv",
        "grid_160x120.png",
        "grid_layout.yaml",
        "gripper_body_160x120.png",
        "gripper_hole_160x120.png",
    ]
    assert "calibration: calib_data/sim/calibration_160x120.npz" in capsys.readouterr().out
    # The grid it rendered calibrates again without its clicks, from its layout.
    sim = "calib_data/sim/"
    argv = [
        "calibrate",
        "--find-grid",
        sim + "grid_160x120.png",
        "--grid",
        sim + "grid_layout.yaml",
    ]
    argv += ["--palette", "sim", "--image-size", "160x120", "--no-loo", "-o", "found.npz"]
    assert main(argv) == 0
    assert "grid: 28 of 28 pucks found" in capsys.readouterr().out


def test_output_path_errors_leave_nothing(tmp_path, capsys, synthetic_dir):
    clicks = synthetic_dir / "clicks_160x120.csv"
    blocker = tmp_path / "afile"
    blocker.write_text("x")
    code, _, err = _calibrate(
        capsys, clicks, "--image-size", "160x120", "--no-loo", "-o", blocker / "c.npz"
    )
    assert code == 2 and err.startswith(f"cachecons calibrate: error: {blocker}")
    (tmp_path / "adir.npz").mkdir()
    code, _, err = _calibrate(
        capsys, clicks, "--image-size", "160x120", "--no-loo", "-o", tmp_path / "adir.npz"
    )
    assert code == 2 and "adir.npz" in err and "Is a directory" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["adir.npz", "afile"]
    assert list((tmp_path / "adir.npz").iterdir()) == []


@pytest.mark.parametrize("fault", [OSError(28, "No space left on device"), KeyboardInterrupt()])
def test_a_failed_write_removes_its_temporary(tmp_path, monkeypatch, synthetic_dir, fault):
    # A full disk or Ctrl-C half-way through writing the archive (fault injection at
    # the numpy call that writes it): the temporary goes, the old file stays.
    out = tmp_path / "c.npz"
    out.write_bytes(b"old")

    def failing(fh, **arrays):
        fh.write(b"PK\x03\x04partial")
        raise fault

    monkeypatch.setattr(np, "savez_compressed", failing)
    with pytest.raises(type(fault)):
        run_calibrate(
            synthetic_dir / "clicks_160x120.csv", image_size=(160, 120), out=out, loo=False
        )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.npz"]
    assert out.read_bytes() == b"old"
