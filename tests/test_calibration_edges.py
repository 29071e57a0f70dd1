"""Malformed calibration, palette, clicks and image files fail at load time with the
module's own error, naming the file and the field; pickled data is never loaded."""

import json
import pickle
import zlib

import cv2
import numpy as np
import pytest

from tools.cli import main
from visionmap import calibration as C
from visionmap import synthetic as S
from visionmap.palette import PaletteError, builtin_palette_path, load_palette

SIZE = (160, 120)


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """A good calibration file and its arrays, for each method."""
    uv, xy = S.grid_clicks(S.reference_camera(SIZE), quantize=False)
    out = {}
    for method in C.METHODS:
        p = tmp_path_factory.mktemp(method) / "good.npz"
        C.fit(uv, xy, SIZE, method).save(p)
        with np.load(p, allow_pickle=False) as z:
            out[method] = (p, {k: z[k] for k in z.files})
    return out


def _write(tmp_path, arrays, name="bad.npz"):
    p = tmp_path / name
    np.savez(p, **arrays)
    return p


def _meta(arrays):
    return json.loads(str(arrays["metadata"]))


def _with_meta(arrays, **changes):
    meta = _meta(arrays)
    for k, v in changes.items():
        if v is _DELETE:
            meta.pop(k)
        else:
            meta[k] = v
    return {**arrays, "metadata": np.array(json.dumps(meta))}


_DELETE = object()


def test_good_files_load(saved):
    for method, (p, _) in saved.items():
        assert C.load(p).method == method


@pytest.mark.parametrize("keep", [0.0, 0.1, 0.5, 0.9, 0.99])
def test_truncated_file(tmp_path, saved, keep):
    p, _ = saved["model"]
    data = p.read_bytes()
    bad = tmp_path / "cut.npz"
    bad.write_bytes(data[: int(len(data) * keep)])
    with pytest.raises(C.CalibrationInputError, match=r"cut\.npz: "):
        C.load(bad)


H, W = SIZE[1], SIZE[0]


def _cam(arrays):
    return _meta(arrays)["camera"]


CASES = [
    (
        "missing lut",
        lambda arrays: {k: v for k, v in arrays.items() if k != "lut"},
        r"missing arrays \['lut'\]",
    ),
    (
        "missing metadata",
        lambda arrays: {k: v for k, v in arrays.items() if k != "metadata"},
        r"missing arrays \['metadata'\]",
    ),
    ("extra array", lambda arrays: {**arrays, "extra": np.zeros(3)}, r"extra: unknown array"),
    (
        "lut of ints",
        lambda arrays: {**arrays, "lut": np.zeros((H, W, 2), np.int32)},
        r"lut: must be float",
    ),
    (
        "mask of floats",
        lambda arrays: {**arrays, "gripper_body": np.zeros((H, W))},
        r"gripper_body: must be bool, got dtype float64",
    ),
    (
        "mask of the wrong shape",
        lambda arrays: {**arrays, "gripper_hole": np.zeros((10, 10), bool)},
        r"gripper_hole has shape \(10, 10\), expected \(120, 160\)",
    ),
    (
        "lut of the wrong shape",
        lambda arrays: {**arrays, "lut": np.zeros((H, W, 3), np.float32)},
        r"lut has shape \(120, 160, 3\), expected \(120, 160, 2\)",
    ),
    (
        "infinite lut",
        lambda arrays: {**arrays, "lut": np.full((H, W, 2), np.inf, np.float32)},
        r"lut: holds infinite values",
    ),
    (
        "inliers of the wrong length",
        lambda arrays: {**arrays, "inliers": np.ones(3, bool)},
        r"inliers has shape \(3,\), expected \(\d+,\)",
    ),
    (
        "NaN click",
        lambda arrays: {
            **arrays,
            "clicks_uv": np.where(np.arange(2) == 0, np.nan, arrays["clicks_uv"]),
        },
        r"clicks_uv, clicks_xy_m: point 0: value is NaN",
    ),
    (
        "metadata not JSON",
        lambda arrays: {**arrays, "metadata": np.array("{not json")},
        r"metadata: not valid JSON",
    ),
    (
        "metadata a number",
        lambda arrays: {**arrays, "metadata": np.array(3.0)},
        r"metadata: must be a JSON",
    ),
    (
        "metadata a list",
        lambda arrays: {**arrays, "metadata": np.array("[1, 2]")},
        r"metadata: must be a JSON",
    ),
    (
        "unknown method",
        lambda arrays: _with_meta(arrays, method="modle"),
        r"metadata.method: .*'model'\?",
    ),
    (
        "method a number",
        lambda arrays: _with_meta(arrays, method=3),
        r"metadata.method: must be one of",
    ),
    ("no method", lambda arrays: _with_meta(arrays, method=_DELETE), r"metadata.method: missing"),
    (
        "no image size",
        lambda arrays: _with_meta(arrays, image_size=_DELETE),
        r"metadata.image_size: missing",
    ),
    (
        "image size a string",
        lambda arrays: _with_meta(arrays, image_size="160x120"),
        r"metadata.image_size: must be \[width, height\]",
    ),
    (
        "absurd image size",
        lambda arrays: _with_meta(arrays, image_size=[99999999, 99999999]),
        r"metadata.image_size: .*too large",
    ),
    (
        "image size unlike the tables",
        lambda arrays: _with_meta(
            arrays, image_size=[80, 60], camera={**_cam(arrays), "image_size": [80, 60]}
        ),
        r"lut has shape \(120, 160, 2\), expected \(60, 80, 2\)",
    ),
    ("wrong format", lambda arrays: _with_meta(arrays, format="npz"), r"metadata.format"),
    ("wrong version", lambda arrays: _with_meta(arrays, version=99), r"metadata.version 99"),
    (
        "range negative",
        lambda arrays: _with_meta(arrays, max_range_m=-1),
        r"metadata.max_range_m: must be",
    ),
    (
        "range a string",
        lambda arrays: _with_meta(arrays, max_range_m="far"),
        r"metadata.max_range_m: must be",
    ),
    (
        "source a list",
        lambda arrays: _with_meta(arrays, source=[1]),
        r"metadata.source: must be a string",
    ),
    (
        "unknown key",
        lambda arrays: _with_meta(arrays, colour="red"),
        r"metadata.colour: unknown key",
    ),
    ("camera missing", lambda arrays: _with_meta(arrays, camera=None), r"metadata.camera: missing"),
    (
        "camera a list",
        lambda arrays: _with_meta(arrays, camera=[1, 2]),
        r"metadata.camera: must be a mapping",
    ),
    (
        "camera without focal length",
        lambda arrays: _with_meta(
            arrays, camera={k: v for k, v in _cam(arrays).items() if k != "f_px"}
        ),
        r"metadata.camera.f_px: missing",
    ),
    (
        "camera focal length a string",
        lambda arrays: _with_meta(arrays, camera={**_cam(arrays), "f_px": "wide"}),
        r"metadata.camera.f_px: must be a number",
    ),
    (
        "camera focal length negative",
        lambda arrays: _with_meta(arrays, camera={**_cam(arrays), "f_px": -3.0}),
        r"metadata.camera.f_px: must be > 0",
    ),
    (
        "camera position too short",
        lambda arrays: _with_meta(arrays, camera={**_cam(arrays), "position_m": [0.0, 0.1]}),
        r"metadata.camera.position_m: must be a list of 3 numbers",
    ),
    (
        "camera unknown key",
        lambda arrays: _with_meta(arrays, camera={**_cam(arrays), "zoom": 2}),
        r"metadata.camera.zoom: unknown key",
    ),
    (
        "camera for another size",
        lambda arrays: _with_meta(arrays, camera={**_cam(arrays), "image_size": [320, 240]}),
        r"metadata.camera.image_size: \[320, 240\] differs",
    ),
]


@pytest.mark.parametrize(("make", "pattern"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_malformed_model_calibration(tmp_path, saved, make, pattern):
    _, arrays = saved["model"]
    p = _write(tmp_path, make(arrays))
    with pytest.raises(C.CalibrationInputError, match=r"bad\.npz: " + pattern):
        C.load(p)


def test_malformed_griddata_calibration(tmp_path, saved):
    _, arrays = saved["griddata"]
    assert C.load(_write(tmp_path, arrays, "ok.npz")).method == "griddata"
    meta = _meta(arrays)
    cam = _meta(saved["model"][1])["camera"]
    with pytest.raises(C.CalibrationInputError, match=r"metadata.camera: must be null"):
        C.load(_write(tmp_path, _with_meta(arrays, camera=cam)))
    line = np.tile(np.arange(30.0)[:, None], (1, 2))  # collinear clicks cannot be triangulated
    bad = {**arrays, "clicks_uv": line, "clicks_xy_m": line / 100, "inliers": np.ones(30, bool)}
    with pytest.raises(C.CalibrationInputError, match=r"bad\.npz: clicks_uv.*collinear"):
        C.load(_write(tmp_path, bad))
    assert meta["method"] == "griddata"


def test_pickles_are_never_loaded(tmp_path, saved):
    _, arrays = saved["model"]
    p = tmp_path / "bad.npz"
    np.savez(p, **{**arrays, "metadata": np.array([{"format": "x"}], dtype=object)})
    with pytest.raises(C.CalibrationInputError, match=r"bad\.npz: not a readable.*pickle"):
        C.load(p)
    p.write_bytes(pickle.dumps({"lut": 1}))
    with pytest.raises(C.CalibrationInputError, match=r"bad\.npz: not a readable.*pickle"):
        C.load(p)


def test_not_an_archive(tmp_path):
    p = tmp_path / "bad.npz"
    np.save(p.with_suffix(".npy"), np.zeros(3))
    p.write_bytes(p.with_suffix(".npy").read_bytes())
    with pytest.raises(C.CalibrationInputError, match=r"bad\.npz: .*single array"):
        C.load(p)
    p.write_text("hello")
    with pytest.raises(C.CalibrationInputError, match=r"bad\.npz: not a readable"):
        C.load(p)
    with pytest.raises(C.CalibrationInputError, match=r"is a directory"):
        C.load(tmp_path)


def test_load_keeps_what_was_saved(saved):
    p, arrays = saved["model"]
    cal = C.load(p)
    assert np.array_equal(cal.lut, arrays["lut"], equal_nan=True)
    assert np.array_equal(cal.clicks_uv, arrays["clicks_uv"])
    assert cal.camera.to_dict() == _meta(arrays)["camera"]


# --------------------------------------------------------------------------- palettes


@pytest.mark.parametrize(
    ("text", "pattern"),
    [
        ("pucks: []\npucks: []\n", r"duplicate key 'pucks' \(lines 1 and 2\)"),
        ("[1, 2]", r"must be a mapping"),
        ("reference_size: {w: 1}\nobstacle: {}\nrobot: {}\npucks: []\n", r"reference_size"),
        ("name: [1]\nobstacle: {}\nrobot: {}\npucks: []\n", r"name: must be a string"),
        ("a: [[[[" * 10, r"not valid YAML"),
    ],
)
def test_malformed_palette_text(tmp_path, text, pattern):
    p = tmp_path / "p.yaml"
    p.write_text(text)
    with pytest.raises(PaletteError, match=r"p\.yaml: .*" + pattern):
        load_palette(p)


def test_palette_not_utf8_or_a_directory(tmp_path):
    p = tmp_path / "p.yaml"
    p.write_bytes(builtin_palette_path("srv1").read_bytes() + b"\n# caf\xe9\n")
    with pytest.raises(PaletteError, match=r"p\.yaml: line \d+: not UTF-8 text \(byte 0xe9"):
        load_palette(p)
    with pytest.raises(PaletteError, match=r"is a directory"):
        load_palette(tmp_path)


@pytest.mark.parametrize(
    ("field", "value", "pattern"),
    [
        ("hsv", [["0", "1", "2"], [3, 4, 5]], r"hsv\[0\]: must be \[\[h, s, v\], \[h, s, v\]\]"),
        ("hsv", [{"low": 1, "high": 2}], r"hsv\[0\]: must be"),
        ("hsv", [[[0.5, 1, 2], [3, 4, 5]]], r"hsv\[0\]: must be"),
        ("erode_px", True, r"erode_px: must be an integer"),
        ("min_area_px", float("nan"), r"min_area_px: must be a number >= 0"),
        ("display_bgr", {"b": 1, "g": 2, "r": 3}, r"display_bgr: must be \[b, g, r\]"),
        ("display_bgr", "red", r"display_bgr: must be \[b, g, r\]"),
    ],
)
def test_malformed_palette_fields(tmp_path, field, value, pattern):
    import yaml

    d = yaml.safe_load(builtin_palette_path("srv1").read_text())
    d["pucks"][0][field] = value
    p = tmp_path / "p.yaml"
    p.write_text(yaml.safe_dump(d))
    with pytest.raises(PaletteError, match=r"p\.yaml: pucks\[0\]\." + pattern):
        load_palette(p)


# --------------------------------------------------------------------------- clicks and images


def test_clicks_not_utf8(tmp_path):
    p = tmp_path / "c.csv"
    p.write_bytes(b"xi,yi,Xr,Yr\n1,2,3,4\n\xff\xfe,2,3,4\n")
    with pytest.raises(C.CalibrationInputError, match=r"c\.csv: line 3: not UTF-8 text"):
        C.load_clicks(p)


def test_clicks_with_a_byte_order_mark_and_decimals(tmp_path):
    rows = "".join(f"{10.25 + 7 * i},{20.5 + 3 * (i % 3)},{i},{2 * (i % 4)}\n" for i in range(8))
    p = tmp_path / "c.csv"
    p.write_bytes(("\ufeffxi,yi,Xr,Yr\r\n" + rows.replace("\n", "\r\n")).encode())
    uv, xy = C.load_clicks(p)
    assert uv[0].tolist() == [10.25, 20.5] and xy[1].tolist() == [0.01, 0.02]


def test_clicks_yaml_edges(tmp_path):
    p = tmp_path / "c.yaml"
    head = "format: cachecons-clicks/1\nunits: {ground: cm}\n"
    pts = "".join(
        f"  - {{uv: [{3 + 9 * i}, {50 + i * i}], xy: [{i}, {i * i}]}}\n" for i in range(7)
    )
    p.write_text(head + "image_size: [160, 120]\npoints:\n" + pts)
    assert len(C.load_clicks(p, image_size=SIZE)[0]) == 7
    for extra, pattern in [
        ("image_size: [320, 240]\n", r"image_size: the file is for 320x240"),
        ("image_size: [1.5, 2]\n", r"image_size: must be \[width, height\]"),
        ("points: []\n", r"line \d+: duplicate key 'points' \(first on line \d+\)"),
        ("unitz: {}\n", r"unitz: unknown key; did you mean 'units'\?"),
    ]:
        p.write_text(head + extra + "points:\n" + pts)
        with pytest.raises(C.CalibrationInputError, match=r"c\.yaml: " + pattern):
            C.load_clicks(p, image_size=SIZE)
    p.write_text("format: clicks/2\npoints:\n" + pts)
    with pytest.raises(C.CalibrationInputError, match=r"format: must be 'cachecons-clicks/1'"):
        C.load_clicks(p)
    p.write_text(head + "points:\n  - {uv: '12', xy: [1, 2]}\n" + pts)
    with pytest.raises(
        C.CalibrationInputError,
        match=r"line 4: points\[0\]\.uv: must be a pair of numbers, got '12'",
    ):
        C.load_clicks(p)
    p.write_text(head + "points:\n  - {uv: [1, 2], xy: [1e400, 2]}\n" + pts)
    with pytest.raises(C.CalibrationInputError, match=r"line 4: value is NaN or infinite"):
        C.load_clicks(p)
    p.write_text(head + "points:\n  - {uv: [1, 2], xy: [1e200, 2]}\n" + pts)
    with pytest.raises(C.CalibrationInputError, match=r"line 4: ground point .* is beyond 1000 m"):
        C.load_clicks(p)


def test_too_many_clicks(tmp_path):
    p = tmp_path / "c.csv"
    rows = [f"{i % 100},{i // 100},{i % 100},{i // 100}" for i in range(C.MAX_POINTS + 5)]
    p.write_text("xi,yi,Xr,Yr\n" + "\n".join(rows))
    with pytest.raises(C.CalibrationInputError, match=r"too many points: at most 10000"):
        C.load_clicks(p)


def _image_files(tmp_path):
    img = (np.arange(120 * 160 * 3) % 251).astype(np.uint8).reshape(120, 160, 3)
    out = {}
    for ext in ("png", "jpg"):
        p = tmp_path / f"ok.{ext}"
        assert cv2.imwrite(str(p), img)
        out[ext] = p
    return out


@pytest.mark.parametrize("ext", ["png", "jpg"])
@pytest.mark.parametrize("keep", [0.02, 0.5, 0.97])
def test_truncated_images(tmp_path, ext, keep):
    good = _image_files(tmp_path)[ext]
    assert C.read_image(good, image_size=SIZE).shape == (120, 160, 3)
    data = good.read_bytes()
    bad = tmp_path / f"cut.{ext}"
    bad.write_bytes(data[: int(len(data) * keep)])
    with pytest.raises(C.CalibrationInputError, match=rf"cut\.{ext}: cannot read the image"):
        C.read_image(bad, image_size=SIZE)
    with pytest.raises(C.CalibrationInputError, match=rf"cut\.{ext}: cannot read the mask"):
        C.load_mask(bad, image_size=SIZE)


def test_image_of_the_wrong_size_is_refused_from_its_header(tmp_path):
    p = _image_files(tmp_path)["jpg"]
    with pytest.raises(C.CalibrationInputError, match=r"ok\.jpg: image is 160x120, but the image"):
        C.read_image(p, image_size=(320, 240))
    p = tmp_path / "huge.png"
    # A PNG header claiming 100000 x 100000 pixels: refused before anything is decoded.
    # (Its checksum is right: Pillow, which reads the header, checks it.)
    ihdr = b"IHDR" + (100000).to_bytes(4, "big") * 2 + b"\x08\x02\x00\x00\x00"
    p.write_bytes(
        b"\x89PNG\r\n\x1a\n\x00\x00\x00\r"
        + ihdr
        + zlib.crc32(ihdr).to_bytes(4, "big")
        + b"\x00\x00\x00\x00IEND"
    )
    with pytest.raises(
        C.CalibrationInputError, match=r"huge\.png: image is 100000x100000: too large"
    ):
        C.read_image(p)


def test_cli_truncated_image_for_overlay(tmp_path, capsys, synthetic_dir):
    good = _image_files(tmp_path)["jpg"]
    bad = tmp_path / "cut.jpg"
    bad.write_bytes(good.read_bytes()[:500])
    out = tmp_path / "o.npz"
    code = main(
        [
            "calibrate",
            str(synthetic_dir / "clicks_160x120.csv"),
            "--image-size",
            "160x120",
            "--image",
            str(bad),
            "--overlay",
            str(tmp_path / "ov.png"),
            "--no-loo",
            "-o",
            str(out),
        ]
    )
    err = capsys.readouterr().err
    assert code == 2
    assert (
        err.strip()
        == f"cachecons calibrate: error: {bad}: cannot read the image: the file is truncated"
    )
    assert sorted(q.name for q in tmp_path.iterdir()) == ["cut.jpg", "ok.jpg", "ok.png"]


# --------------------------------------------------------------------------- phase2 tables


@pytest.mark.parametrize(
    ("data", "pattern"),
    [
        (b"u,v,x,y\n1,2,3,4\n", r"line 1: wrong header"),
        (b"xi,yi,Xr,Yr\n1,2,3\n4,5,6,7\n", r"not a table of xi,yi,Xr,Yr numbers"),
        (b"xi,yi,Xr,Yr\n1,2,3,abc\n", r"not a table of xi,yi,Xr,Yr numbers"),
        (b"xi,yi,Xr,Yr\n1.5,2,3,4\n", r"pixels must be whole numbers"),
        (b"xi,yi,Xr,Yr\n1,2,3,4\n\xff\n", r"line 3: not UTF-8 text"),
    ],
)
def test_malformed_phase2_tables(tmp_path, data, pattern):
    p = tmp_path / "p2.csv"
    p.write_bytes(data)
    with pytest.raises(C.CalibrationInputError, match=r"p2\.csv: " + pattern):
        C.load_phase2(p)
    with pytest.raises(C.CalibrationInputError, match=r"no such file"):
        C.load_phase2(tmp_path / "none.csv")
