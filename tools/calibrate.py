"""``cachecons calibrate``: fit a calibration from a clicked-point file, with no GUI."""

from __future__ import annotations

import argparse
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from visionmap import calibration as C

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class CalibrationReport:
    """What ``run_calibrate`` measured."""

    calibration: C.Calibration
    residual_px: np.ndarray
    loo_m: dict[str, np.ndarray]

    def summary_lines(self) -> list[str]:
        cal = self.calibration
        r = self.residual_px
        inl = cal.inliers & np.isfinite(r)
        lines = [
            f"calibration: {cal.method}, {cal.image_size[0]}x{cal.image_size[1]}, "
            f"{len(r)} clicked points, {int(cal.inliers.sum())} used, "
            f"{cal.n_valid} pixels see the floor",
            f"fit residual: rms {np.sqrt(np.mean(r[inl] ** 2)):.3f} px, "
            f"median {np.median(r[inl]):.3f} px, max {np.max(r[inl]):.3f} px (points used)",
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
            lines.append(
                "points left out of the fit (off the model): "
                + ", ".join(f"#{i} ({r[i]:.1f} px)" for i in dropped)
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
                f"{i:3d} {u:7.1f} {v:7.1f} {x * 100:7.2f} {y * 100:7.2f} "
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
) -> CalibrationReport:
    """Fit, evaluate and save a calibration; optionally draw an overlay and export phase2.

    Every input error raises ``CalibrationInputError`` naming the file.
    """
    uv, xy = C.load_clicks(clicks, image_size=image_size)
    body = C.load_mask(gripper_body, image_size=image_size) if gripper_body else None
    hole = C.load_mask(gripper_hole, image_size=image_size) if gripper_hole else None
    img = None
    if overlay is not None and image is None:
        raise C.CalibrationInputError("--overlay needs --image: the picture to draw on")
    if image is not None:
        img = read_image(image, image_size=image_size)
    cal = C.fit(
        uv,
        xy,
        image_size,
        method,
        gripper_body=body,
        gripper_hole=hole,
        max_range_m=max_range_m,
        source=str(clicks),
    )
    resid = cal.residual_px()
    loo_m: dict[str, np.ndarray] = {}
    if loo:
        for m in (method, *(x for x in C.METHODS if x != method)):
            loo_m[m] = C.leave_one_out(uv, xy, image_size, m)
    cal.save(out)
    if phase2 is not None:
        cal.export_phase2(phase2)
    if overlay is not None and img is not None:
        from tools.overlay import draw_calibration_overlay

        draw_calibration_overlay(img, cal, overlay)
    return CalibrationReport(calibration=cal, residual_px=resid, loo_m=loo_m)


def read_image(path: str | Path, *, image_size: tuple[int, int] | None = None) -> np.ndarray:
    """Read a BGR image; a missing, truncated or wrongly sized file raises naming the file."""
    return C.read_image(path, image_size=image_size)


def image_size_arg(text: str) -> tuple[int, int]:
    """argparse type for WIDTHxHEIGHT."""
    try:
        return C.parse_image_size(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "calibrate",
        help="fit a pixel-to-ground calibration from a clicked-point file",
        description="Fit a calibration from clicked points (CSV xi,yi,Xr,Yr in cm, or our YAML), "
        "print the fit residual and a leave-one-out table, and save a .npz.",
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
    p.add_argument(
        "--max-range",
        type=float,
        default=C.DEFAULT_MAX_RANGE_M,
        metavar="M",
        help="model: how far from the robot a pixel may see the floor (m, default %(default)s)",
    )
    p.add_argument("--no-loo", action="store_true", help="skip the leave-one-out table")
    p.add_argument("-o", "--out", required=True, metavar="OUT.npz")
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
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
    )
    for line in rep.summary_lines():
        print(line)
    if rep.loo_m:
        for line in rep.loo_table():
            print(line)
    print(f"saved {args.out}")
    if args.overlay:
        print(f"overlay {args.overlay}")
    if args.phase2:
        print(f"phase2 table {args.phase2}")
    return 0
