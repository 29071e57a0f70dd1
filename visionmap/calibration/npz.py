"""Reading a calibration's ``.npz`` file back, every array and metadata field checked."""

from __future__ import annotations

import json
import math
import zipfile
import zlib
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal

import numpy as np
from pydantic import BeforeValidator, Field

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
from visionmap.schema import SayKind, Schema, parse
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


def _real(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _reals(n: int, *, at_most: bool = False) -> Any:
    """A list of ``n`` (or at most ``n``) finite numbers, kept as written."""
    shape = f"a list of {'at most ' if at_most else ''}{n} numbers"

    def check(v: Any) -> Any:
        if not (
            isinstance(v, list) and (len(v) <= n if at_most else len(v) == n) and all(map(_real, v))
        ):
            raise ValueError(f"must be {shape}, got {v!r}")
        return v

    return Annotated[list[Any], BeforeValidator(check)]


_Finite = Annotated[float, Field(allow_inf_nan=False)]


class CameraMetadata(Schema):
    """``metadata.camera``: the ``model`` calibration's camera (:meth:`FisheyeCamera.to_dict`)."""

    say_kind: ClassVar[SayKind] = "for a wrong type"

    # A key left out takes the camera's default; written, it must be a value (not null).
    image_size: _reals(2) = None  # type: ignore[valid-type]
    f_px: Annotated[float, Field(gt=0, allow_inf_nan=False)]
    cx_px: _Finite
    cy_px: _Finite
    radial: _reals(6, at_most=True) = None  # type: ignore[valid-type]
    tangential: _reals(2) = None  # type: ignore[valid-type]
    aspect: _Finite = None  # type: ignore[assignment]
    rotvec: _reals(3) = None  # type: ignore[valid-type]
    position_m: _reals(3)  # type: ignore[valid-type]
    theta_max_rad: Annotated[float, Field(gt=0, lt=math.pi, allow_inf_nan=False)] | None = None


def _image_size(value: Any) -> tuple[int, int]:
    if not (
        isinstance(value, list)
        and len(value) == 2
        and all(isinstance(s, int) and not isinstance(s, bool) for s in value)
    ):
        raise ValueError(f"must be [width, height] in pixels, got {value!r}")
    return _check_image_size((value[0], value[1]))


class CalibrationMetadata(Schema):
    """The schema of a calibration file's ``metadata``: a JSON object.

    ``format`` and ``version`` say which file this is, and are checked first.
    """

    say_kind: ClassVar[SayKind] = "for a wrong type"

    format: str
    version: int
    image_size: Annotated[tuple[int, int], BeforeValidator(_image_size)]
    method: Literal[METHODS]  # type: ignore[valid-type]
    max_range_m: Annotated[float, Field(gt=0, allow_inf_nan=False)]
    source: str = ""
    camera: CameraMetadata | None = None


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


def _read_metadata(p: Path, data: dict[str, np.ndarray]) -> CalibrationMetadata:
    """The metadata: a JSON object of this format and version, of the schema's fields."""
    if data["metadata"].shape != ():
        raise CalibrationInputError(f"{p}: metadata: must be one JSON string")
    try:
        meta = json.loads(str(data["metadata"]))
    except (json.JSONDecodeError, RecursionError) as e:
        raise CalibrationInputError(f"{p}: metadata: not valid JSON ({e})") from None
    if not isinstance(meta, dict):
        raise CalibrationInputError(f"{p}: metadata: must be a JSON object")
    unknown = sorted(set(meta) - set(CalibrationMetadata.model_fields))
    if unknown:  # before the format: a misspelt key is not another format
        raise CalibrationInputError(
            f"{p}: metadata.{unknown[0]}: unknown key"
            f"{did_you_mean(unknown[0], CalibrationMetadata.model_fields)}"
        )
    if meta.get("format") != "cachecons-calibration":
        raise CalibrationInputError(f"{p}: metadata.format is not 'cachecons-calibration'")
    if meta.get("version") != FORMAT_VERSION:
        raise CalibrationInputError(
            f"{p}: metadata.version {meta.get('version')!r} is not supported "
            f"(expected {FORMAT_VERSION})"
        )
    return parse(
        CalibrationMetadata, meta, error=CalibrationInputError, source=str(p), prefix="metadata"
    )


def _check_metadata(p: Path, meta: CalibrationMetadata, raw: dict) -> FisheyeCamera | None:
    """The camera the metadata's method needs (the model's), checked against its image."""
    where = f"{p}: metadata.camera"
    if meta.method != "model":
        if meta.camera is not None:
            raise CalibrationInputError(f"{where}: must be null for method {meta.method!r}")
        return None
    if meta.camera is None:
        raise CalibrationInputError(f"{where}: missing (the model's camera)")
    size = meta.image_size
    if meta.camera.image_size is not None and tuple(meta.camera.image_size) != size:
        raise CalibrationInputError(
            f"{where}.image_size: {meta.camera.image_size} differs from metadata.image_size "
            f"{list(size)}"
        )
    try:  # from the values as written, as the camera saved them
        return FisheyeCamera.from_dict({"image_size": list(size), **raw["camera"]})
    except (KeyError, TypeError, ValueError) as e:
        raise CalibrationInputError(f"{where}: {e}") from None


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
    meta = _read_metadata(p, data)
    camera = _check_metadata(p, meta, json.loads(str(data["metadata"])))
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
        camera=camera,
        max_range_m=meta.max_range_m,
        source=meta.source,
        _tri=tri,
    )
