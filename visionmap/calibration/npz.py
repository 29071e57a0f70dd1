"""Reading a calibration's ``.npz`` file back, every array and metadata field checked."""

from __future__ import annotations

import json
import math
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from visionmap.calibration.clicks import validate_clicks
from visionmap.calibration.common import (
    FORMAT_VERSION,
    METHODS,
    CalibrationInputError,
    _check_image_size,
)
from visionmap.calibration.griddata import _Triangulation
from visionmap.calibration.table import Calibration
from visionmap.camera import FisheyeCamera
from visionmap.suggest import did_you_mean

_ARRAYS = {
    # name: (dtype kinds accepted, what it is)
    "lut": ("f", "float"),
    "gripper_body": ("b", "bool"),
    "gripper_hole": ("b", "bool"),
    "clicks_uv": ("f", "float"),
    "clicks_xy_m": ("f", "float"),
    "inliers": ("b", "bool"),
    "metadata": ("U", "a JSON string"),
}


_META_KEYS = {"format", "version", "image_size", "method", "max_range_m", "source", "camera"}
_CAMERA_KEYS = {
    "image_size",
    "f_px",
    "cx_px",
    "cy_px",
    "radial",
    "tangential",
    "aspect",
    "rotvec",
    "position_m",
    "theta_max_rad",
}


def _real(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _check_camera_dict(p: Path, d: object, size: tuple[int, int]) -> FisheyeCamera:
    where = f"{p}: metadata.camera"
    if not isinstance(d, dict):
        raise CalibrationInputError(f"{where}: must be a mapping of the camera's parameters")
    unknown = sorted(set(d) - _CAMERA_KEYS)
    if unknown:
        raise CalibrationInputError(f"{where}.{unknown[0]}: unknown key")
    for k in ("f_px", "cx_px", "cy_px", "position_m"):
        if k not in d:
            raise CalibrationInputError(f"{where}.{k}: missing")
    lengths = {"image_size": 2, "tangential": 2, "rotvec": 3, "position_m": 3}
    for k, v in d.items():
        if k in lengths:
            ok = isinstance(v, list) and len(v) == lengths[k] and all(map(_real, v))
            shape = f"a list of {lengths[k]} numbers"
        elif k == "radial":
            ok = isinstance(v, list) and len(v) <= 6 and all(map(_real, v))
            shape = "a list of at most 6 numbers"
        else:
            ok = _real(v) or (k == "theta_max_rad" and v is None)
            shape = "a number"
        if not ok:
            raise CalibrationInputError(f"{where}.{k}: must be {shape}, got {v!r}")
    if "image_size" in d and tuple(d["image_size"]) != size:
        raise CalibrationInputError(
            f"{where}.image_size: {d['image_size']} differs from metadata.image_size {list(size)}"
        )
    if not d["f_px"] > 0:
        raise CalibrationInputError(f"{where}.f_px: must be > 0, got {d['f_px']!r}")
    theta = d.get("theta_max_rad")
    if theta is not None and not 0 < theta < math.pi:
        raise CalibrationInputError(f"{where}.theta_max_rad: must be in (0, pi), got {theta!r}")
    try:
        return FisheyeCamera.from_dict({"image_size": list(size), **d})
    except (KeyError, TypeError, ValueError) as e:
        raise CalibrationInputError(f"{where}: {e}") from None


def _read_npz(p: Path) -> dict[str, np.ndarray]:
    try:
        with open(p, "rb") as fh:
            z = np.load(fh, allow_pickle=False)
            if not isinstance(z, np.lib.npyio.NpzFile):
                raise CalibrationInputError(
                    f"{p}: not a calibration file: a single array, not a .npz archive"
                )
            with z:
                unknown = sorted(set(z.files) - set(_ARRAYS))
                if unknown:
                    raise CalibrationInputError(f"{p}: {unknown[0]}: unknown array")
                return {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise CalibrationInputError(f"{p}: no such file") from None
    except IsADirectoryError:
        raise CalibrationInputError(f"{p}: is a directory, not a calibration file") from None
    except CalibrationInputError:
        raise
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError, zlib.error) as e:
        # Pickled data (object arrays, or a pickle instead of an archive) is refused here.
        raise CalibrationInputError(f"{p}: not a readable calibration file ({e})") from None


def _check_arrays(p: Path, data: dict[str, np.ndarray]) -> None:
    """Every array is there, with its dtype."""
    missing = sorted(set(_ARRAYS) - set(data))
    if missing:
        raise CalibrationInputError(f"{p}: missing arrays {missing}")
    for k, (kinds, what) in _ARRAYS.items():
        if data[k].dtype.kind not in kinds:
            raise CalibrationInputError(f"{p}: {k}: must be {what}, got dtype {data[k].dtype}")


def _read_metadata(p: Path, data: dict[str, np.ndarray]) -> dict:
    """The metadata, a JSON object of known keys, of this format and version."""
    if data["metadata"].shape != ():
        raise CalibrationInputError(f"{p}: metadata: must be one JSON string")
    try:
        meta = json.loads(str(data["metadata"]))
    except (json.JSONDecodeError, RecursionError) as e:
        raise CalibrationInputError(f"{p}: metadata: not valid JSON ({e})") from None
    if not isinstance(meta, dict):
        raise CalibrationInputError(f"{p}: metadata: must be a JSON object")
    unknown = sorted(set(meta) - _META_KEYS)
    if unknown:
        raise CalibrationInputError(f"{p}: metadata.{unknown[0]}: unknown key")
    if meta.get("format") != "cachecons-calibration":
        raise CalibrationInputError(f"{p}: metadata.format is not 'cachecons-calibration'")
    if meta.get("version") != FORMAT_VERSION:
        raise CalibrationInputError(
            f"{p}: metadata.version {meta.get('version')!r} is not supported "
            f"(expected {FORMAT_VERSION})"
        )
    for k in ("image_size", "method", "max_range_m"):
        if k not in meta:
            raise CalibrationInputError(f"{p}: metadata.{k}: missing")
    return meta


@dataclass(frozen=True)
class _Metadata:
    """The metadata's fields, checked."""

    image_size: tuple[int, int]
    method: str
    max_range_m: float
    source: str
    camera: FisheyeCamera | None


def _metadata_image_size(p: Path, raw_size: object) -> tuple[int, int]:
    if not (
        isinstance(raw_size, list)
        and len(raw_size) == 2
        and all(isinstance(s, int) and not isinstance(s, bool) for s in raw_size)
    ):
        raise CalibrationInputError(
            f"{p}: metadata.image_size: must be [width, height] in pixels, got {raw_size!r}"
        )
    try:
        return _check_image_size((raw_size[0], raw_size[1]))
    except ValueError as e:
        raise CalibrationInputError(f"{p}: metadata.image_size: {e}") from None


def _check_metadata(p: Path, meta: dict) -> _Metadata:
    size = _metadata_image_size(p, meta["image_size"])
    method = meta["method"]
    if method not in METHODS:
        raise CalibrationInputError(
            f"{p}: metadata.method: must be one of {list(METHODS)}, got {method!r}"
            f"{did_you_mean(str(method), METHODS)}"
        )
    max_range = meta["max_range_m"]
    if not (_real(max_range) and max_range > 0):
        raise CalibrationInputError(
            f"{p}: metadata.max_range_m: must be a number > 0, got {max_range!r}"
        )
    source = meta.get("source", "")
    if not isinstance(source, str):
        raise CalibrationInputError(f"{p}: metadata.source: must be a string, got {source!r}")
    cam = None
    if method == "model":
        if meta.get("camera") is None:
            raise CalibrationInputError(f"{p}: metadata.camera: missing (the model's camera)")
        cam = _check_camera_dict(p, meta["camera"], size)
    elif meta.get("camera") is not None:
        raise CalibrationInputError(f"{p}: metadata.camera: must be null for method 'griddata'")
    return _Metadata(
        image_size=size,
        method=str(method),
        max_range_m=float(max_range),
        source=source,
        camera=cam,
    )


def _check_shapes(p: Path, data: dict[str, np.ndarray], size: tuple[int, int]) -> None:
    """The tables have the image's shape, the clicked points one shape, and no table is
    infinite."""
    w, h = size
    shapes = {"lut": (h, w, 2), "gripper_body": (h, w), "gripper_hole": (h, w)}
    for k, shape in shapes.items():
        if data[k].shape != shape:
            raise CalibrationInputError(
                f"{p}: {k} has shape {data[k].shape}, expected {shape} for a {w}x{h} image"
            )
    if np.isinf(data["lut"]).any():
        raise CalibrationInputError(f"{p}: lut: holds infinite values (NaN marks unseen pixels)")
    n = len(data["clicks_uv"])
    for k, shape in (("clicks_uv", (n, 2)), ("clicks_xy_m", (n, 2)), ("inliers", (n,))):
        if data[k].shape != shape:
            raise CalibrationInputError(
                f"{p}: {k} has shape {data[k].shape}, expected {shape} for {n} clicked points"
            )


def load(path: str | Path) -> Calibration:
    """Read a calibration written by :meth:`Calibration.save`.

    Every array and metadata field is checked here, so that a malformed file
    fails at load time, not later inside perception or a simulator.  Pickled
    data is never loaded.

    Raises
    ------
    CalibrationInputError
        If the file is missing, truncated, or not a cachecons calibration; the
        message names the file and the array or metadata field.
    """
    p = Path(path)
    data = _read_npz(p)
    _check_arrays(p, data)
    meta = _check_metadata(p, _read_metadata(p, data))
    _check_shapes(p, data, meta.image_size)
    uv, xy = validate_clicks(
        data["clicks_uv"].astype(float),
        data["clicks_xy_m"].astype(float),
        image_size=meta.image_size,
        source=f"{p}: clicks_uv, clicks_xy_m",
    )
    tri = None
    if meta.method == "griddata":
        try:
            tri = _Triangulation.build(uv, xy)
        except CalibrationInputError as e:
            raise CalibrationInputError(f"{p}: clicks_uv: {e}") from None
    lut = data["lut"].astype(np.float32)
    return Calibration(
        image_size=meta.image_size,
        method=meta.method,
        lut=lut,
        gripper_body=data["gripper_body"].astype(bool),
        gripper_hole=data["gripper_hole"].astype(bool),
        clicks_uv=uv,
        clicks_xy_m=xy,
        inliers=data["inliers"].astype(bool),
        camera=meta.camera,
        max_range_m=meta.max_range_m,
        source=meta.source,
        _tri=tri,
    )
