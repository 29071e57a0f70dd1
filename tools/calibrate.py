"""``cachecons calibrate``: fit a calibration from a clicked-point file, with no GUI.

The fit's quality is measured (``visionmap.calibration.assess``: residuals, the
ground error of the points, the valid region and the floor area it sees, and
the leave-one-out error) and a fit that cannot be a real camera is refused,
with its reasons, before anything is written; ``--force`` writes it anyway and
says so.  Every file is written through a temporary renamed into place, so a
failure leaves nothing half-written.
"""

from __future__ import annotations

import argparse
import logging
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from visionmap import calibration as C

log = logging.getLogger(__name__)

MAX_RANGE_LIMITS_M = (0.01, 100.0)
"""The range of ``--max-range``, metres."""


class CalibrationRefused(C.CalibrationInputError):
    """The fit cannot be a real camera; nothing was written.  ``report`` holds what was measured."""

    def __init__(self, message: str, report: CalibrationReport) -> None:
        super().__init__(message)
        self.report = report


@dataclass(frozen=True)
class CalibrationReport:
    """What ``run_calibrate`` measured.

    Attributes
    ----------
    calibration : Calibration
    quality : FitQuality
        Residuals, ground errors, the valid region, and the problems found.
    loo_m : dict of str to (N,) float64
        Leave-one-out ground error per method (empty when skipped or refused).
    forced : bool
        The fit had problems and was written anyway (``force``).
    """

    calibration: C.Calibration
    quality: C.FitQuality
    loo_m: dict[str, np.ndarray]
    forced: bool = False

    @property
    def residual_px(self) -> np.ndarray:
        """(N,) reprojection error of every point (also those left out)."""
        return self.calibration.residual_px()

    def summary_lines(self) -> list[str]:
        cal = self.calibration
        lines = [
            f"calibration: {cal.method}, {cal.image_size[0]}x{cal.image_size[1]}, "
            f"{len(cal.clicks_uv)} clicked points, {int(cal.inliers.sum())} used, "
            f"{cal.n_valid} pixels see the floor",
            *self.quality.summary_lines()[1:],
        ]
        if cal.camera is not None:
            c = cal.camera
            px, py, pz = (v * 100 for v in c.position_m)
            lines.append(
                f"camera: f {c.f_px:.2f} px/rad, centre ({c.cx_px:.1f}, {c.cy_px:.1f}) px, "
                f"radial {tuple(round(k, 5) for k in c.radial)}, position ({px:.2f}, {py:.2f}, "
                f"{pz:.2f}) cm, rotation "
                f"{tuple(round(float(np.degrees(a)), 2) for a in c.rotvec)} deg"
            )
        dropped = np.flatnonzero(~cal.inliers)
        if len(dropped):
            r = self.residual_px
            lines.append(
                "points left out of the fit (off the model): "
                + ", ".join(
                    f"#{i} ({r[i]:.1f} px)" if np.isfinite(r[i]) else f"#{i} (outside the lens)"
                    for i in dropped
                )
            )
        return lines

    def loo_table(self) -> list[str]:
        cal = self.calibration
        methods = list(self.loo_m)
        head = f"{'#':>3} {'u':>7} {'v':>7} {'X cm':>7} {'Y cm':>7} {'used':>4} " + " ".join(
            f"{'LOO ' + m + ' cm':>18}" for m in methods
        )
        out = ["leave-one-out ground error:", head]
        for i, ((u, v), (x, y)) in enumerate(zip(cal.clicks_uv, cal.clicks_xy_m, strict=True)):
            cells = " ".join(
                f"{self.loo_m[m][i] * 100:18.2f}" if np.isfinite(self.loo_m[m][i]) else f"{'-':>18}"
                for m in methods
            )
            out.append(
                f"{i:3d} {u:7.2f} {v:7.2f} {x * 100:7.2f} {y * 100:7.2f} "
                f"{'yes' if cal.inliers[i] else 'no':>4} {cells}"
            )
        for m in methods:
            e = self.loo_m[m] * 100
            ok = np.isfinite(e)
            if ok.any():
                out.append(
                    f"{m}: median {np.median(e[ok]):.2f} cm, max {np.max(e[ok]):.2f} cm "
                    f"over {int(ok.sum())} of {len(e)} points"
                )
            else:
                out.append(f"{m}: no point can be predicted")
        return out


def check_max_range(max_range_m: float) -> float:
    """``max_range_m`` if it is within ``MAX_RANGE_LIMITS_M``; a ValueError naming it otherwise."""
    lo, hi = MAX_RANGE_LIMITS_M
    if not lo <= max_range_m <= hi:  # also refuses NaN
        raise ValueError(f"max_range_m must be in {lo:g}..{hi:g} m, got {max_range_m!r}")
    return float(max_range_m)


def run_calibrate(
    clicks: str | Path,
    *,
    image_size: tuple[int, int],
    out: str | Path,
    method: str = "model",
    gripper_body: str | Path | None = None,
    gripper_hole: str | Path | None = None,
    image: str | Path | None = None,
    overlay: str | Path | None = None,
    phase2: str | Path | None = None,
    max_range_m: float = C.DEFAULT_MAX_RANGE_M,
    loo: bool = True,
    force: bool = False,
) -> CalibrationReport:
    """Fit, assess and save a calibration; optionally draw an overlay and export phase2.

    Every input error raises ``CalibrationInputError`` naming the file.  A fit
    that cannot be a real camera (``visionmap.calibration.assess``) raises
    ``CalibrationRefused``, with nothing written, unless ``force``.
    """
    image_size = C._check_image_size(image_size)
    check_max_range(max_range_m)
    uv, xy = C.load_clicks(clicks, image_size=image_size)
    return _fit_and_save(
        uv,
        xy,
        source=str(clicks),
        image_size=image_size,
        out=out,
        method=method,
        gripper_body=gripper_body,
        gripper_hole=gripper_hole,
        image=image,
        overlay=overlay,
        phase2=phase2,
        max_range_m=max_range_m,
        loo=loo,
        force=force,
    )


def _fit_and_save(
    uv: np.ndarray,
    xy: np.ndarray,
    *,
    source: str,
    image_size: tuple[int, int],
    out: str | Path,
    method: str,
    gripper_body: str | Path | None,
    gripper_hole: str | Path | None,
    image: str | Path | None,
    overlay: str | Path | None,
    phase2: str | Path | None,
    max_range_m: float,
    loo: bool,
    force: bool,
    image_bgr: np.ndarray | None = None,
    body_mask: np.ndarray | None = None,
    before_refusal: Callable[[], None] | None = None,
) -> CalibrationReport:
    if method not in C.METHODS:
        raise ValueError(f"method must be one of {C.METHODS}, got {method!r}")
    if overlay is not None and image is None and image_bgr is None:
        raise C.CalibrationInputError("--overlay needs --image: the picture to draw on")
    body = body_mask
    if gripper_body and body is None:
        body = C.load_mask(gripper_body, image_size=image_size)
    hole = C.load_mask(gripper_hole, image_size=image_size) if gripper_hole else None
    img = image_bgr
    if image is not None:
        img = C.read_image(image, image_size=image_size)
    cal = C.fit(
        uv,
        xy,
        image_size,
        method,
        gripper_body=body,
        gripper_hole=hole,
        max_range_m=max_range_m,
        source=source,
    )
    quality = C.assess(cal)
    if quality.problems and not force:
        if before_refusal is not None:
            before_refusal()
        raise CalibrationRefused(
            f"{source}: the {method} fit cannot be a real camera: "
            + "; ".join(quality.problems)
            + f"; nothing written (--force writes {out} anyway)",
            CalibrationReport(cal, quality, {}),
        )
    loo_m: dict[str, np.ndarray] = {}
    if loo:
        for m in (method, *(x for x in C.METHODS if x != method)):
            loo_m[m] = C.leave_one_out(uv, xy, image_size, m)
        quality = replace(quality, loo_m=loo_m[method])
    if quality.problems:
        log.warning(
            "writing %s although the fit cannot be a real camera (--force): %s",
            out,
            "; ".join(quality.problems),
        )
    cal.save(out)
    if phase2 is not None:
        cal.export_phase2(phase2)
    if overlay is not None and img is not None:
        from tools.overlay import draw_calibration_overlay

        draw_calibration_overlay(img, cal, overlay)
    return CalibrationReport(cal, quality, loo_m, forced=bool(quality.problems))


def read_image(path: str | Path, *, image_size: tuple[int, int] | None = None) -> np.ndarray:
    """Read a BGR image; a missing, truncated or wrongly sized file raises naming the file."""
    return C.read_image(path, image_size=image_size)


def image_size_arg(text: str) -> tuple[int, int]:
    """argparse type for WIDTHxHEIGHT."""
    try:
        return C.parse_image_size(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def bounded(kind: type, lo: float, hi: float) -> Callable[[str], float]:
    """argparse type: a number of ``kind`` (int or float) in ``lo..hi``."""

    def parse(text: str) -> float:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"must be {'an integer' if kind is int else 'a number'} in {lo:g}..{hi:g}, "
                f"got {text!r}"
            ) from None
        if not lo <= value <= hi:  # also refuses NaN
            raise argparse.ArgumentTypeError(f"must be in {lo:g}..{hi:g}, got {text!r}")
        return value

    parse.__name__ = kind.__name__  # argparse names the type in some messages
    return parse


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "calibrate",
        help="fit a pixel-to-ground calibration from a clicked-point file",
        description="Fit a calibration from clicked points (CSV xi,yi,Xr,Yr in cm, or our YAML), "
        "print its quality (residuals, ground error, valid region, leave-one-out table) and "
        "save a .npz.  A fit that cannot be a real camera is refused with its reasons and "
        "nothing is written, unless --force.",
    )
    p.add_argument("clicks", help="clicked-point file (.csv or .yaml)")
    p.add_argument("--image-size", required=True, type=image_size_arg, metavar="WxH")
    p.add_argument("--method", choices=C.METHODS, default="model")
    p.add_argument("--gripper-body", metavar="PNG", help="mask of pixels the gripper hides")
    p.add_argument(
        "--gripper-hole", metavar="PNG", help="mask of pixels where a carried puck shows"
    )
    p.add_argument("--image", metavar="JPG", help="the camera's view of the grid, for --overlay")
    p.add_argument("--overlay", metavar="OUT.png", help="draw points, grid and valid region")
    p.add_argument("--phase2", metavar="OUT.csv", help="also export the original dense table")
    lo, hi = MAX_RANGE_LIMITS_M
    p.add_argument(
        "--max-range",
        type=bounded(float, lo, hi),
        default=C.DEFAULT_MAX_RANGE_M,
        metavar="M",
        help=f"model: how far from the robot a pixel may see the floor (m, {lo:g}..{hi:g}, "
        "default %(default)s)",
    )
    p.add_argument("--no-loo", action="store_true", help="skip the leave-one-out table")
    p.add_argument(
        "--force",
        action="store_true",
        help="write the calibration even if the fit cannot be a real camera (says so)",
    )
    p.add_argument("-o", "--out", required=True, metavar="OUT.npz")
    p.set_defaults(func=_main)


def _print_report(rep: CalibrationReport) -> None:
    for line in rep.summary_lines():
        print(line)
    if rep.loo_m:
        for line in rep.loo_table():
            print(line)


def _main(args: argparse.Namespace) -> int:
    try:
        rep = run_calibrate(
            args.clicks,
            image_size=args.image_size,
            out=args.out,
            method=args.method,
            gripper_body=args.gripper_body,
            gripper_hole=args.gripper_hole,
            image=args.image,
            overlay=args.overlay,
            phase2=args.phase2,
            max_range_m=args.max_range,
            loo=not args.no_loo,
            force=args.force,
        )
    except CalibrationRefused as e:
        _print_report(e.report)
        raise
    _print_report(rep)
    if rep.forced:
        print(f"saved {args.out} although the fit cannot be a real camera (--force)")
    else:
        print(f"saved {args.out}")
    if args.overlay:
        print(f"overlay {args.overlay}")
    if args.phase2:
        print(f"phase2 table {args.phase2}")
    return 0
