"""``cachecons calibrate``: fit a calibration from a clicked-point file, with no GUI,
or from the robot's own image of the calibration grid (``--find-grid``), with no clicks.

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
from visionmap.gridfind import (
    PAPER_GRID,
    GridFinding,
    GridLayout,
    find_grid,
    load_grid_layout,
)
from visionmap.palette import Palette, PaletteError, builtin_palette_path, load_palette
from visionmap.suggest import did_you_mean

log = logging.getLogger(__name__)

MAX_RANGE_LIMITS_M = (0.01, 100.0)
"""The range of ``--max-range``, metres."""


class CalibrationRefused(C.CalibrationInputError):
    """The fit cannot be a real camera; nothing was written.  ``report`` holds what was measured."""

    def __init__(
        self, message: str, report: CalibrationReport, finding: GridFinding | None = None
    ) -> None:
        super().__init__(message)
        self.report = report
        self.finding = finding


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
            f"{len(cal.clicks_uv)} points, {int(cal.inliers.sum())} used, "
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
    image_size = C.check_image_size(image_size)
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


@dataclass(frozen=True)
class FoundGridReport:
    """What ``run_find_grid`` found, and the calibration fitted to it."""

    finding: GridFinding
    calibration: CalibrationReport


def resolve_palette(name_or_path: str | Path) -> Palette:
    """A palette by built-in name (``srv1``, ``sim``) or from a YAML file."""
    p = Path(name_or_path)
    if p.suffix.lower() in (".yaml", ".yml") or p.exists():
        return load_palette(p)
    try:
        return load_palette(builtin_palette_path(str(name_or_path)))
    except ValueError:
        raise PaletteError(
            f"{name_or_path}: neither a palette file nor a built-in palette "
            f"(built in: srv1, sim){did_you_mean(str(name_or_path), ['srv1', 'sim'])}"
        ) from None


def run_find_grid(
    grid_image: str | Path,
    *,
    image_size: tuple[int, int],
    out: str | Path,
    layout: str | Path | GridLayout | None = None,
    palette: str | Path | Palette = "srv1",
    write_clicks: str | Path | None = None,
    method: str = "model",
    gripper_body: str | Path | None = None,
    gripper_hole: str | Path | None = None,
    image: str | Path | None = None,
    overlay: str | Path | None = None,
    phase2: str | Path | None = None,
    max_range_m: float = C.DEFAULT_MAX_RANGE_M,
    loo: bool = True,
    force: bool = False,
) -> FoundGridReport:
    """Find the grid's pucks in ``grid_image``, then fit, assess and save as from clicks.

    ``write_clicks`` receives the points found, in the clicks CSV form (pixels to
    3 decimals), before the fit, so that it is there to correct even when the
    fit is refused.  The overlay is drawn on ``image``, or on the grid image.

    Raises
    ------
    CalibrationInputError, PaletteError, GridLayoutError
        For a bad image, palette or layout file, naming it.
    GridNotFoundError
        When too few pucks are found with confidence.
    CalibrationRefused
        When the fit cannot be a real camera (unless ``force``).
    """
    image_size = C.check_image_size(image_size)
    check_max_range(max_range_m)
    if isinstance(layout, GridLayout):
        lay = layout
    elif layout is None:
        lay = PAPER_GRID
    else:
        lay = load_grid_layout(layout)
    pal = palette if isinstance(palette, Palette) else resolve_palette(palette)
    img = C.read_image(grid_image, image_size=image_size)
    body = C.load_mask(gripper_body, image_size=image_size) if gripper_body else None
    finding = find_grid(img, palette=pal, layout=lay, gripper_body=body)
    if write_clicks is not None:
        C.save_clicks_csv(write_clicks, finding.pixels_uv, finding.ground_xy_m, pixel_decimals=3)
    rep = _fit_and_save(
        finding.pixels_uv,
        finding.ground_xy_m,
        source=f"{grid_image} (grid found)",
        image_size=image_size,
        out=out,
        method=method,
        gripper_body=None,
        gripper_hole=gripper_hole,
        image=image,
        overlay=overlay,
        phase2=phase2,
        max_range_m=max_range_m,
        loo=loo,
        force=force,
        image_bgr=img,
        body_mask=body,
        finding=finding,
    )
    return FoundGridReport(finding, rep)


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
    finding: GridFinding | None = None,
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
        raise CalibrationRefused(
            f"{source}: the {method} fit cannot be a real camera: "
            + "; ".join(quality.problems)
            + f"; nothing written (--force writes {out} anyway)",
            CalibrationReport(cal, quality, {}),
            finding,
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
        from tools.calibration.overlay import draw_calibration_overlay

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
        help="fit a pixel-to-ground calibration from clicked points, or from the grid's image",
        description="Fit a calibration from clicked points (CSV xi,yi,Xr,Yr in cm, or our YAML), "
        "or find the calibration grid's pucks in the robot's own image (--find-grid) and fit "
        "to them; print the fit's quality (residuals, ground error, valid region, "
        "leave-one-out table) and save a .npz.  A fit that cannot be a real camera is refused "
        "with its reasons and nothing is written, unless --force.",
    )
    p.add_argument("clicks", nargs="?", help="clicked-point file (.csv or .yaml)")
    p.add_argument(
        "--find-grid",
        metavar="GRID_IMAGE",
        help="instead of clicks: find the grid's pucks in this image of it (sub-pixel), pair "
        "them with the layout and fit; places not found with confidence are listed",
    )
    p.add_argument(
        "--grid",
        metavar="LAYOUT.yaml",
        help="--find-grid: the grid's layout (default: the paper's 4x7 grid, rows 5.08-35.56 "
        "cm ahead, columns every 10.16 cm from 30.48 cm left to right)",
    )
    p.add_argument(
        "--palette",
        default="srv1",
        metavar="NAME|YAML",
        help="--find-grid: the pucks' colours, a built-in palette (srv1, sim) or a file "
        "(default %(default)s)",
    )
    p.add_argument(
        "--write-clicks",
        metavar="CLICKS.csv",
        help="--find-grid: also write the points found as a clicks file (xi,yi,Xr,Yr; pixels "
        "with decimals), to check, correct and fit again; written even if the fit is refused",
    )
    p.add_argument("--image-size", required=True, type=image_size_arg, metavar="WxH")
    p.add_argument("--method", choices=C.METHODS, default="model")
    p.add_argument("--gripper-body", metavar="PNG", help="mask of pixels the gripper hides")
    p.add_argument(
        "--gripper-hole", metavar="PNG", help="mask of pixels where a carried puck shows"
    )
    p.add_argument(
        "--image",
        metavar="JPG",
        help="the camera's view of the grid, for --overlay (default with --find-grid: its image)",
    )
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
    if (args.clicks is None) == (args.find_grid is None):
        raise C.CalibrationInputError(
            "give either a clicks file or --find-grid GRID_IMAGE"
            if args.clicks is None
            else "give either a clicks file or --find-grid GRID_IMAGE, not both"
        )
    if args.find_grid is None:
        for flag, value in (("--grid", args.grid), ("--write-clicks", args.write_clicks)):
            if value is not None:
                raise C.CalibrationInputError(f"{flag} needs --find-grid")
        return _main_clicks(args)
    try:
        found = run_find_grid(
            args.find_grid,
            layout=args.grid,
            palette=args.palette,
            write_clicks=args.write_clicks,
            **_fit_options(args),
        )
    except CalibrationRefused as e:
        _print_finding(e.finding, args.write_clicks)
        _print_report(e.report)
        raise
    _print_finding(found.finding, args.write_clicks)
    _finish(args, found.calibration)
    return 0


def _fit_options(args: argparse.Namespace) -> dict:
    """The options that a fit from clicks and a fit from a found grid share."""
    return {
        "image_size": args.image_size,
        "out": args.out,
        "method": args.method,
        "gripper_body": args.gripper_body,
        "gripper_hole": args.gripper_hole,
        "image": args.image,
        "overlay": args.overlay,
        "phase2": args.phase2,
        "max_range_m": args.max_range,
        "loo": not args.no_loo,
        "force": args.force,
    }


def _print_finding(finding, write_clicks) -> None:
    """What ``--find-grid`` found, and where its points were written."""
    if finding is not None:
        for line in finding.report_lines():
            print(line)
    if write_clicks:
        print(f"points found: {write_clicks}")


def _main_clicks(args: argparse.Namespace) -> int:
    try:
        rep = run_calibrate(args.clicks, **_fit_options(args))
    except CalibrationRefused as e:
        _print_report(e.report)
        raise
    _finish(args, rep)
    return 0


def _finish(args: argparse.Namespace, rep: CalibrationReport) -> None:
    _print_report(rep)
    if rep.forced:
        print(f"saved {args.out} although the fit cannot be a real camera (--force)")
    else:
        print(f"saved {args.out}")
    if args.overlay:
        print(f"overlay {args.overlay}")
    if args.phase2:
        print(f"phase2 table {args.phase2}")
