"""Bad calibration input gets a clear error naming the file and the line or field."""

import contextlib

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tools.cli import main
from visionmap import calibration as C

GOOD = """xi,yi,Xr,Yr
43,62,35.56,30.48
53,62,35.56,20.32
65,63,35.56,10.16
81,63,35.56,0.0
34,64,25.4,30.48
45,65,25.4,20.32
59,67,25.4,10.16
81,68,25.4,0.0
"""


def write(tmp_path, text, name="clicks.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


def run_cli(capsys, *args):
    code = main(["calibrate", *map(str, args)])
    return code, capsys.readouterr().err


@pytest.mark.parametrize(
    ("text", "pattern"),
    [
        (
            "xi,yi,Xr,Yr\n43,62,35.56,30.48\n53,62,35.56,20.32\n",
            r"clicks.csv: too few points: need at least 6, got 2",
        ),
        (
            GOOD.replace("45,65,25.4,20.32", "43,62,25.4,20.32"),
            r"clicks.csv: line 7: duplicate pixel \(same as line 2\)",
        ),
        (
            GOOD.replace("45,65,25.4,20.32", "45,65,35.56,30.48"),
            r"clicks.csv: line 7: duplicate ground point",
        ),
        (GOOD.replace("53,62,35.56,20.32", "53,62,nan,20.32"), r"clicks.csv: line 3: value is NaN"),
        (GOOD.replace("xi,yi,Xr,Yr", "u,v,x,y"), r"clicks.csv: line 1: wrong header 'u,v,x,y'"),
        (
            GOOD.replace("65,63,35.56,10.16", "65,63,35.56"),
            r"clicks.csv: line 4: expected 4 values",
        ),
        (
            GOOD.replace("65,63,35.56,10.16", "65,abc,35.56,10.16"),
            r"clicks.csv: line 4: not a number",
        ),
        (
            GOOD.replace("81,68,25.4,0.0", "181,68,25.4,0.0"),
            r"clicks.csv: line 9: pixel \(181, 68\) is outside the 160x120 image",
        ),
        (
            "xi,yi,Xr,Yr\n" + "".join(f"{10 + 5 * i},{20 + 3 * i},{i},{2 * i}\n" for i in range(8)),
            r"clicks.csv: all pixels are collinear",
        ),
        ("", r"clicks.csv: line 1: empty file"),
    ],
)
def test_bad_click_files(tmp_path, capsys, text, pattern):
    p = write(tmp_path, text)
    with pytest.raises(C.CalibrationInputError, match=pattern):
        C.load_clicks(p, image_size=(160, 120))
    code, err = run_cli(capsys, p, "--image-size", "160x120", "-o", tmp_path / "o.npz", "--no-loo")
    assert code == 2
    assert "clicks.csv" in err
    assert not (tmp_path / "o.npz").exists()  # nothing half-written


def test_collinear_ground_points(tmp_path):
    text = "xi,yi,Xr,Yr\n" + "".join(
        f"{10 + 5 * i},{20 + (i % 3) * 7},{i},{2 * i}\n" for i in range(8)
    )
    with pytest.raises(C.CalibrationInputError, match="all ground points are collinear"):
        C.load_clicks(write(tmp_path, text))


def test_yaml_errors_name_the_line(tmp_path):
    text = (
        "format: cachecons-clicks/1\nunits: {pixels: px, ground: cm}\npoints:\n"
        "  - {uv: [1, 2], xy: [3, 4]}\n  - {uv: [1], xy: [3, 4]}\n"
    )
    with pytest.raises(C.CalibrationInputError, match=r"c.yaml: line 5: points\[1\]"):
        C.load_clicks(write(tmp_path, text, "c.yaml"))
    with pytest.raises(C.CalibrationInputError, match=r"units.ground: must be one of"):
        C.load_clicks(write(tmp_path, "units: {ground: inch}\npoints: []\n", "c.yaml"))
    with pytest.raises(
        C.CalibrationInputError, match=r"pionts: unknown key; did you mean 'points'\?"
    ):
        C.load_clicks(write(tmp_path, "units: {ground: m}\npionts: []\n", "c.yaml"))


def test_unreadable_image_and_masks(tmp_path, capsys):
    good = write(tmp_path, GOOD)
    broken = tmp_path / "broken.png"
    broken.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00")  # truncated
    code, err = run_cli(
        capsys, good, "--image-size", "160x120", "-o", tmp_path / "o.npz", "--gripper-body", broken
    )
    assert code == 2 and "broken.png: cannot read the mask" in err
    code, err = run_cli(
        capsys,
        good,
        "--image-size",
        "160x120",
        "-o",
        tmp_path / "o.npz",
        "--image",
        broken,
        "--overlay",
        tmp_path / "ov.png",
    )
    assert code == 2 and "broken.png: cannot read the image" in err
    import cv2

    small = tmp_path / "small.png"
    cv2.imwrite(str(small), np.zeros((60, 80), np.uint8))
    code, err = run_cli(
        capsys, good, "--image-size", "160x120", "-o", tmp_path / "o.npz", "--gripper-hole", small
    )
    assert code == 2 and "small.png: mask is 80x60, but the image size is 160x120" in err
    assert not (tmp_path / "o.npz").exists()


def test_bad_image_size_argument(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["calibrate", str(write(tmp_path, GOOD)), "--image-size", "160by120", "-o", "x.npz"])
    assert "WIDTHxHEIGHT" in capsys.readouterr().err


@settings(
    max_examples=150,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(raw=st.binary(max_size=300) | st.text(alphabet="0123456789,.-xiyXrY\n #e", max_size=300))
def test_random_click_files_give_only_calibration_errors(tmp_path, raw):
    for name in ("fuzz.csv", "fuzz.yaml"):
        p = tmp_path / name
        if isinstance(raw, bytes):
            p.write_bytes(raw)
        else:
            p.write_text(raw)
        with contextlib.suppress(C.CalibrationInputError):
            C.load_clicks(p, image_size=(160, 120))
