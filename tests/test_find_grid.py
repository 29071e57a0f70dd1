"""Calibration without clicking: ``find_grid`` and ``cachecons calibrate --find-grid``.

On the committed synthetic and simulated grid views the true camera is known,
so the points found are checked against the projections of the discs' centres;
on the real SRV-1 images (../shared/srv1_data) against the clicked points.
"""

import cv2
import numpy as np
import pytest

from tests.conftest import CALIB_DATA
from tools.calibration.synth import GREEN_BGR, RED_BGR
from tools.cli import main
from visionmap import calibration as C
from visionmap import synthetic as S
from visionmap.geometry import PUCK_HEIGHT_M
from visionmap.gridfind import (
    MAX_GRID_POINTS,
    PAPER_GRID,
    GridLayout,
    GridLayoutError,
    GridNotFoundError,
    find_grid,
    load_grid_layout,
)
from visionmap.palette import builtin_palette_path, load_palette

SIZE = (160, 120)
SRV1 = load_palette(builtin_palette_path("srv1"))
SIM = load_palette(builtin_palette_path("sim"))
SYNTH_IMAGE = CALIB_DATA / "synthetic" / "grid_160x120.png"
SIM_IMAGE = CALIB_DATA / "sim" / "grid_160x120.png"


def _truth_px(camera, xy):
    """Where a camera sees the centres of the discs on top of pucks at ``xy``."""
    return camera.project(np.c_[xy, np.full(len(xy), PUCK_HEIGHT_M)])


def _render(keep=None, extra=()):
    """The synthetic grid view, with only the pucks in ``keep`` and red pucks at ``extra``."""
    grid = S.calibration_grid_m()
    colours = np.array(
        [GREEN_BGR if (i // 7 + i % 7) % 2 else RED_BGR for i in range(28)], np.uint8
    )
    keep = np.ones(28, bool) if keep is None else keep
    xy = np.vstack([grid[keep], np.array(extra, float).reshape(-1, 2)])
    cols = np.vstack([colours[keep], np.array([RED_BGR] * len(extra), np.uint8).reshape(-1, 3)])
    return S.render_pucks(S.reference_camera(SIZE), xy, cols)


def _calibrate(capsys, *args):
    code = main(["calibrate", *map(str, args)])
    out = capsys.readouterr()
    return code, out.out, out.err


# --------------------------------------------------------------------------- stored views


def test_synthetic_grid_is_found_at_sub_pixel_precision():
    found = find_grid(cv2.imread(str(SYNTH_IMAGE)), palette=SRV1)
    assert len(found.used()) == 28 and not found.not_used()
    err = np.linalg.norm(
        found.pixels_uv - _truth_px(S.reference_camera(SIZE), found.ground_xy_m), axis=1
    )
    # Whole-pixel clicks are up to 0.71 px off; these are a few tenths at most.
    assert np.median(err) < 0.25 and err.max() < 0.5
    # Places come row by row, far to near, left to right, as in the clicks files.
    assert np.array_equal(found.ground_xy_m, PAPER_GRID.points_m())


def test_simulated_grid_is_found_with_its_layout():
    from platforms.pybullet_sim.sim import SIM_CAMERA

    layout = load_grid_layout(CALIB_DATA / "sim" / "grid_layout.yaml")
    assert layout.rows_x_m[-1] == pytest.approx(0.0612)  # the simulated gripper's centre
    found = find_grid(cv2.imread(str(SIM_IMAGE)), palette=SIM, layout=layout)
    assert len(found.used()) == 28
    err = np.linalg.norm(found.pixels_uv - _truth_px(SIM_CAMERA, found.ground_xy_m), axis=1)
    assert np.median(err) < 0.3 and err.max() < 1.0


def test_fit_to_found_points_matches_the_true_floor():
    found = find_grid(cv2.imread(str(SYNTH_IMAGE)), palette=SRV1)
    cal = C.fit(found.pixels_uv, found.ground_xy_m, SIZE)
    assert C.assess(cal).ok
    truth = S.reference_camera(SIZE)
    u, v = np.meshgrid(np.arange(160.0), np.arange(120.0))
    g = truth.floor_points(np.c_[u.ravel(), v.ravel()], plane_z_m=PUCK_HEIGHT_M)
    lut = cal.lut.reshape(-1, 2).astype(float)
    both = np.isfinite(g[:, 0]) & np.isfinite(lut[:, 0])
    near = both & (np.hypot(g[:, 0], g[:, 1]) < 0.4)
    err = np.linalg.norm(lut[near] - g[near], axis=1)
    assert near.sum() > 4000
    assert np.median(err) < 0.001  # the committed clicks (whole pixels) give 1.0 mm


# --------------------------------------------------------------------------- what it cannot find


def test_missing_pucks_are_reported_by_their_place_and_the_fit_goes_on():
    keep = np.ones(28, bool)
    keep[[2, 10, 23]] = False  # row 1 col 3, row 2 col 4, row 4 col 3
    found = find_grid(_render(keep), palette=SRV1)
    assert len(found.used()) == 25
    left = {(p.row, p.column): p for p in found.not_used()}
    assert set(left) == {(0, 2), (1, 3), (3, 2)}
    assert all(p.status == "missing" and p.pixel_uv is None for p in left.values())
    lines = found.report_lines()
    assert lines[0] == "grid: 25 of 28 pucks found and paired (4 rows x 7 columns)"
    assert "  not used: row 1, column 3 (x 35.56 cm, y 10.16 cm): missing: " in lines[1]
    err = np.linalg.norm(
        found.pixels_uv - _truth_px(S.reference_camera(SIZE), found.ground_xy_m), axis=1
    )
    assert err.max() < 0.5


def test_distractors_off_the_grid_are_not_used():
    found = find_grid(_render(extra=[(0.30, 0.05), (0.20, 0.45), (0.10, 0.15)]), palette=SRV1)
    assert len(found.used()) >= 26
    err = np.linalg.norm(
        found.pixels_uv - _truth_px(S.reference_camera(SIZE), found.ground_xy_m), axis=1
    )
    assert err.max() < 0.5


def test_a_row_the_image_does_not_show_is_reported():
    layout = GridLayout((0.4572, *S.GRID_X_M), S.GRID_Y_M)  # a fifth row, not laid out
    found = find_grid(cv2.imread(str(SYNTH_IMAGE)), palette=SRV1, layout=layout)
    assert len(found.used()) == 28
    assert {(p.row, p.status) for p in found.not_used()} == {(0, "missing")}


def test_absent_places_and_a_narrow_high_camera():
    camera = S.reference_camera(SIZE, hfov_deg=120.0, height_m=0.25, pitch_deg=35.0)
    grid = S.calibration_grid_m()
    keep = np.ones(28, bool)
    keep[24] = False
    img = S.render_pucks(camera, grid[keep], np.array([RED_BGR] * 27, np.uint8))
    layout = GridLayout(S.GRID_X_M, S.GRID_Y_M, absent=frozenset({(3, 3)}))
    found = find_grid(img, palette=SRV1, layout=layout)
    assert len(found.points) == 27 and len(found.used()) == 27
    err = np.linalg.norm(found.pixels_uv - _truth_px(camera, found.ground_xy_m), axis=1)
    assert err.max() < 0.3


def test_too_few_pucks_is_an_error():
    with pytest.raises(GridNotFoundError, match=r"only 0 discs of the palette's puck colours"):
        find_grid(np.full((120, 160, 3), 200, np.uint8), palette=SRV1)
    keep = np.zeros(28, bool)
    keep[[0, 6, 21, 27]] = True
    with pytest.raises(GridNotFoundError, match=r"only \d+"):
        find_grid(_render(keep), palette=SRV1)


def test_bad_arguments():
    img = cv2.imread(str(SYNTH_IMAGE))
    with pytest.raises(ValueError, match=r"image_bgr must be \(H, W, 3\) uint8"):
        find_grid(img[..., 0], palette=SRV1)
    with pytest.raises(ValueError, match=r"gripper_body must have shape \(120, 160\)"):
        find_grid(img, palette=SRV1, gripper_body=np.zeros((10, 10), bool))


# --------------------------------------------------------------------------- layouts


def test_layout_yaml_round_trip(tmp_path):
    p = tmp_path / "g.yaml"
    layout = GridLayout((0.3, 0.2), (0.1, 0.0, -0.1, -0.2), absent=frozenset({(1, 2)}))
    p.write_text(layout.to_yaml(description="two rows"))
    again = load_grid_layout(p)
    assert again.places() == layout.places() and np.allclose(again.points_m(), layout.points_m())
    p.write_text("format: cachecons-grid/1\nunits: m\nrows: [0.1, 0.2]\ncolumns: [0, 0.1, 0.2]\n")
    assert load_grid_layout(p).points_m().shape == (6, 2)
    paper = tmp_path / "paper.yaml"
    paper.write_text(PAPER_GRID.to_yaml())
    assert np.allclose(load_grid_layout(paper).points_m(), PAPER_GRID.points_m())


@pytest.mark.parametrize(
    ("text", "pattern"),
    [
        ("rows: [1, 2]\n", r"columns: missing"),
        ("rows: [1, 2]\ncolumns: [1, 2, 3]\ncolour: red\n", r"colour: unknown key"),
        ("rowz: [1, 2]\ncolumns: [1, 2, 3]\n", r"rowz: unknown key; did you mean 'rows'\?"),
        ("units: inch\nrows: [1, 2]\ncolumns: [1, 2, 3]\n", r"units: must be one of"),
        ("rows: [1, 2]\ncolumns: [1, 'a', 3]\n", r"columns: must be numbers"),
        ("rows: [1, 1]\ncolumns: [1, 2, 3]\n", r"rows_x_m must be distinct"),
        ("rows: 5\ncolumns: [1, 2, 3]\n", r"rows: must be a list"),
        (
            "rows: [1, 2]\ncolumns: [1, 2, 3]\nabsent: [[3, 1]]\n",
            r"absent place \(row 3, column 1\)",
        ),
        ("rows: [1, 2]\ncolumns: [1, 2, 3]\nabsent: [[1, 1]]\n", r"the grid has 5 pucks"),
        ("rows: [1, 2]\ncolumns: [1, 2, 3]\ndisc_radius: 0\n", r"disc_radius_m must be in"),
        ("rows: [1, 2]\ncolumns: [1, 2, 3]\nformat: grid/9\n", r"format: must be"),
        ("rows: [1, 2]\ncolumns: [1, 2, 3e4]\n", r"columns_y_m must be 1 or more numbers within"),
        ("[1, 2]\n", r"must be a mapping"),
        ("rows: [1, 2\n", r"not valid YAML"),
    ],
)
def test_malformed_layouts(tmp_path, text, pattern):
    p = tmp_path / "g.yaml"
    p.write_text(text if "units" in text or text.startswith("[") else "units: cm\n" + text)
    with pytest.raises(GridLayoutError, match=r"g\.yaml: .*" + pattern):
        load_grid_layout(p)


def test_an_absurd_grid_is_refused_before_anything_is_allocated(tmp_path):
    p = tmp_path / "g.yaml"
    p.write_text(
        "units: cm\nrows: [" + ", ".join(map(str, range(1, 101))) + "]\n"
        "columns: [" + ", ".join(map(str, range(-50, 50))) + "]\n"
    )
    with pytest.raises(
        GridLayoutError, match=rf"100x100 = 10000 places: at most {MAX_GRID_POINTS}"
    ):
        load_grid_layout(p)
    p.write_bytes(b"rows: [1, 2]\n# \xff\n")
    with pytest.raises(GridLayoutError, match=r"g\.yaml: line 2: not UTF-8"):
        load_grid_layout(p)
    with pytest.raises(GridLayoutError, match="no such file"):
        load_grid_layout(tmp_path / "none.yaml")


# --------------------------------------------------------------------------- the command


def test_find_grid_command_writes_clicks_to_correct_and_fit_again(tmp_path, capsys):
    clicks = tmp_path / "found.csv"
    out = tmp_path / "cal.npz"
    code, text, err = _calibrate(
        capsys,
        "--find-grid",
        SYNTH_IMAGE,
        "--image-size",
        "160x120",
        "--write-clicks",
        clicks,
        "--overlay",
        tmp_path / "overlay.png",
        "--no-loo",
        "-o",
        out,
    )
    assert code == 0, err
    assert text.startswith("grid: 28 of 28 pucks found and paired (4 rows x 7 columns)\n")
    assert f"points found: {clicks}" in text and f"saved {out}" in text
    rows = clicks.read_text().splitlines()
    assert rows[0] == "xi,yi,Xr,Yr" and len(rows) == 29
    assert rows[1].split(",")[2:] == ["35.56", "30.48"]
    assert all(len(r.split(",")[0].split(".")[1]) == 3 for r in rows[1:])  # decimal pixels
    cal = C.load(out)
    assert cal.source == f"{SYNTH_IMAGE} (grid found)"
    assert (tmp_path / "overlay.png").stat().st_size > 1000

    # A user corrects one point by hand and fits again from the file.
    u, v, x, y = rows[5].split(",")
    rows[5] = f"{float(u) + 0.5:.3f},{v},{x},{y}"
    clicks.write_text("\n".join(rows) + "\n")
    code, _, err = _calibrate(
        capsys, clicks, "--image-size", "160x120", "--no-loo", "-o", tmp_path / "again.npz"
    )
    assert code == 0, err
    again = C.load(tmp_path / "again.npz")
    assert again.clicks_uv[4, 0] == pytest.approx(cal.clicks_uv[4, 0] + 0.5, abs=1e-3)
    assert np.allclose(
        np.delete(again.clicks_uv, 4, axis=0), np.delete(cal.clicks_uv, 4, axis=0), atol=6e-4
    )


def test_find_grid_command_lists_what_it_left_out(tmp_path, capsys):
    keep = np.ones(28, bool)
    keep[[2, 10]] = False
    img = tmp_path / "grid.png"
    cv2.imwrite(str(img), _render(keep))
    code, text, err = _calibrate(
        capsys, "--find-grid", img, "--image-size", "160x120", "--no-loo", "-o", tmp_path / "c.npz"
    )
    assert code == 0, err
    assert "grid: 26 of 28 pucks found and paired" in text
    assert "  not used: row 1, column 3 (x 35.56 cm, y 10.16 cm): missing" in text
    assert "  not used: row 2, column 4 (x 25.40 cm, y 0.00 cm): missing" in text
    assert len(C.load(tmp_path / "c.npz").clicks_uv) == 26


@pytest.mark.parametrize("ext", ["png", "jpg"])
def test_find_grid_on_a_truncated_image(tmp_path, capsys, ext):
    good = tmp_path / f"grid.{ext}"
    cv2.imwrite(str(good), cv2.imread(str(SYNTH_IMAGE)))
    bad = tmp_path / f"cut.{ext}"
    bad.write_bytes(good.read_bytes()[: len(good.read_bytes()) // 2])
    code, text, err = _calibrate(
        capsys,
        "--find-grid",
        bad,
        "--image-size",
        "160x120",
        "--write-clicks",
        tmp_path / "found.csv",
        "-o",
        tmp_path / "c.npz",
    )
    assert code == 2 and text == ""
    assert (
        err == f"cachecons calibrate: error: {bad}: cannot read the image: the file is truncated\n"
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"cut.{ext}", f"grid.{ext}"]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ["--find-grid", SYNTH_IMAGE, "--image-size", "320x240"],
            "image is 160x120, but the image size is 320x240",
        ),
        (
            ["--find-grid", SYNTH_IMAGE, "--image-size", "160x120", "--palette", "srv2"],
            "srv2: neither a palette file nor a built-in palette (built in: srv1, sim); "
            "did you mean 'srv1'?",
        ),
        (
            ["--find-grid", SYNTH_IMAGE, "--image-size", "160x120", "--grid", "none.yaml"],
            "none.yaml: no such file",
        ),
        (
            ["--find-grid", SYNTH_IMAGE, "--image-size", "160x120", "--palette", "mine.yaml"],
            "mine.yaml: no such file",
        ),
        (["--image-size", "160x120"], "give either a clicks file or --find-grid GRID_IMAGE"),
        (
            [
                CALIB_DATA / "synthetic" / "clicks_160x120.csv",
                "--find-grid",
                SYNTH_IMAGE,
                "--image-size",
                "160x120",
            ],
            "not both",
        ),
        (
            [
                CALIB_DATA / "synthetic" / "clicks_160x120.csv",
                "--image-size",
                "160x120",
                "--write-clicks",
                "w.csv",
            ],
            "--write-clicks needs --find-grid",
        ),
    ],
)
def test_find_grid_command_errors(tmp_path, capsys, monkeypatch, args, message):
    monkeypatch.chdir(tmp_path)
    code, _, err = _calibrate(capsys, *args, "-o", "c.npz")
    assert code == 2
    assert err.startswith("cachecons calibrate: error: ") and err.count("\n") == 1
    assert message in err
    assert list(tmp_path.iterdir()) == []


def test_too_few_found_is_one_line_and_nothing_written(tmp_path, capsys):
    img = tmp_path / "blank.png"
    cv2.imwrite(str(img), np.full((120, 160, 3), 200, np.uint8))
    code, _, err = _calibrate(
        capsys, "--find-grid", img, "--image-size", "160x120", "-o", tmp_path / "c.npz"
    )
    assert code == 2 and "only 0 discs of the palette's puck colours (red, green)" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["blank.png"]


# --------------------------------------------------------------------------- the real robots


@pytest.mark.srv1_data
@pytest.mark.parametrize(
    ("tag", "median_px", "max_px"),
    [("160x120", 0.9, 2.5), ("320x240", 1.3, 4.5), ("640x480", 2.0, 7.0)],
)
@pytest.mark.parametrize("robot", [113, 114, 115])
def test_real_grid_agrees_with_the_clicks(srv1_data, robot, tag, median_px, max_px):
    size = C.parse_image_size(tag)
    d = srv1_data / f"robot{robot}"
    img = C.read_image(d / f"grid_{tag}.jpg", image_size=size)
    body = C.load_mask(d / f"gripperBody_{tag}.png", image_size=size)
    found = find_grid(img, palette=SRV1, gripper_body=body)
    assert len(found.used()) == 28, found.report_lines()
    uv, xy = C.load_clicks(d / f"phase1_{tag}.csv", image_size=size)
    assert np.allclose(xy[:28], found.ground_xy_m)  # the same places, in the same order
    err = np.linalg.norm(found.pixels_uv - uv[:28], axis=1)
    assert np.median(err) < median_px and err.max() < max_px
    assert C.assess(C.fit(found.pixels_uv, found.ground_xy_m, size)).ok
    if tag == "160x120":
        # The leave-one-out error falls below the clicked points' (0.56-0.60 cm median).
        loo_found = C.leave_one_out(found.pixels_uv, found.ground_xy_m, size)
        loo_clicked = C.leave_one_out(uv, xy, size)[:28]
        assert np.median(loo_found) < 0.75 * np.median(loo_clicked)
        assert np.median(loo_found) < 0.0045
