"""Pixel-to-ground calibration of a robot's camera from clicked points (paper section 3.3).

Two methods fit the same clicked-point files:

``griddata``
    The paper's method: linear interpolation over the Delaunay triangulation of
    the clicked pixels.  The valid region is their convex hull.
``model`` (default)
    Goes beyond the paper: a fisheye camera (equidistant lens with odd
    polynomial terms, principal point, optional decentring and aspect, and the
    full 6-DoF pose relative to the floor) fitted robustly to the same points.
    The valid region is every pixel whose ray meets the floor within
    ``max_range_m``.  This gives what the paper lacked: the camera pose, and
    which pixels see the ground.

Ground coordinates are metres in the robot frame (x forward, y left, origin on
the floor below the camera).  The original toolchain's CSV files hold
centimetres; they are converted here, once, at the edge.

The package is split by job: :mod:`~visionmap.calibration.clicks` (clicked points
and their files), :mod:`~visionmap.calibration.images` (images and masks),
:mod:`~visionmap.calibration.model` and :mod:`~visionmap.calibration.griddata`
(the two methods), :mod:`~visionmap.calibration.table` (the :class:`Calibration`
and :func:`fit`), :mod:`~visionmap.calibration.npz` (reading its file back) and
:mod:`~visionmap.calibration.quality` (assessment).  Its public names are all here.

Examples
--------
Points the model can explain exactly, the calibration grid as an ideal fisheye
sees it, come back to within a micrometre:

>>> import numpy as np
>>> from visionmap.synthetic import reference_camera, grid_clicks
>>> camera = reference_camera((160, 120))
>>> uv, xy = grid_clicks(camera, quantize=False)
>>> cal = fit(uv, xy, image_size=(160, 120))
>>> bool(np.allclose(cal.pixel_to_ground(uv), xy, atol=1e-6))
True

Real clicks are whole pixels.  Rounding moves a click by up to 0.71 px, and the
fit's reprojection error stays below a pixel; but a pixel of the grid's far row
spans 3.6 to 5.6 cm of floor, so the ground error there is centimetres (2.5 cm
at most here, against a few millimetres for most points):

>>> uv, xy = grid_clicks(camera)  # rounded to whole pixels
>>> cal = fit(uv, xy, image_size=(160, 120))
>>> bool(cal.residual_px().max() < 1.0)
True
>>> error_m = np.hypot(*(cal.pixel_to_ground(uv) - xy).T)
>>> bool(error_m.max() < 0.03), bool(np.median(error_m) < 0.005)
(True, True)
"""

from visionmap.calibration.clicks import (
    CLICKS_FORMAT,
    load_clicks,
    load_clicks_text,
    load_phase2,
    save_clicks_csv,
    validate_clicks,
)
from visionmap.calibration.common import (
    DEFAULT_MAX_RANGE_M,
    FORMAT_VERSION,
    MAX_GROUND_M,
    MAX_IMAGE_PIXELS,
    MAX_IMAGE_SIDE_PX,
    MAX_PIXEL_PX,
    MAX_POINTS,
    METHODS,
    MIN_POINTS,
    CalibrationInputError,
    check_image_size,
    parse_image_size,
    write_file_atomic,
)
from visionmap.calibration.images import load_mask, read_image
from visionmap.calibration.model import ModelFit, ModelOptions, fit_camera
from visionmap.calibration.npz import load
from visionmap.calibration.quality import (
    CAMERA_HEIGHT_M,
    FIELD_OF_VIEW_DEG,
    MIN_INLIER_FRACTION,
    MIN_MODEL_INLIERS,
    MIN_VALID_FRACTION,
    RESIDUAL_LIMIT_PX,
    RESIDUAL_LIMIT_WIDTH_FRACTION,
    RESIDUAL_QUANTILE,
    FitQuality,
    assess,
    leave_one_out,
)
from visionmap.calibration.table import Calibration, fit

__all__ = [
    "CAMERA_HEIGHT_M",
    "CLICKS_FORMAT",
    "DEFAULT_MAX_RANGE_M",
    "FIELD_OF_VIEW_DEG",
    "FORMAT_VERSION",
    "MAX_GROUND_M",
    "MAX_IMAGE_PIXELS",
    "MAX_IMAGE_SIDE_PX",
    "MAX_PIXEL_PX",
    "MAX_POINTS",
    "METHODS",
    "MIN_INLIER_FRACTION",
    "MIN_MODEL_INLIERS",
    "MIN_POINTS",
    "MIN_VALID_FRACTION",
    "RESIDUAL_LIMIT_PX",
    "RESIDUAL_LIMIT_WIDTH_FRACTION",
    "RESIDUAL_QUANTILE",
    "Calibration",
    "CalibrationInputError",
    "FitQuality",
    "ModelFit",
    "ModelOptions",
    "assess",
    "check_image_size",
    "fit",
    "fit_camera",
    "leave_one_out",
    "load",
    "load_clicks",
    "load_clicks_text",
    "load_mask",
    "load_phase2",
    "parse_image_size",
    "read_image",
    "save_clicks_csv",
    "validate_clicks",
    "write_file_atomic",
]
