"""Overhead snapshots of the arena, as in the paper's Figs. 8, 10 and 12.

Pucks are drawn in their colours, robots as their outline with a dot where
they carry a puck, and each robot's cache points as filled squares in the
colour of the puck type, outlined in the robot's own colour.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from tools.rundir import atomic_write
from visionmap.geometry import PUCK_RADIUS_M

ROBOT_OUTLINE_RGB = ((0.1, 0.1, 0.1), (0.35, 0.35, 0.9), (0.9, 0.5, 0.1), (0.2, 0.6, 0.6))
DEFAULT_ROBOT_OUTLINE_M = (
    (-0.126, 0.0),
    (-0.116, 0.057),
    (0.025, 0.057),
    (0.076, 0.033),
    (0.076, -0.033),
    (0.025, -0.057),
    (-0.116, -0.057),
)
"""The robot's outline in its own frame (m) where the caller gives none."""


def draw_snapshot(
    path: str | Path,
    *,
    puck_xy_m: np.ndarray,
    puck_colour: np.ndarray,
    colour_rgb: Sequence[Sequence[float]],
    robot_poses: np.ndarray,
    carrying: Sequence[bool] | None = None,
    cache_points_m: np.ndarray | None = None,
    half_width_m: float,
    corner_radius_m: float,
    title: str = "",
    robot_outline_m: np.ndarray | None = None,
    puck_radius_m: float = PUCK_RADIUS_M,
    dpi: int = 100,
    colour_names: Sequence[str] | None = None,
    legend: bool = True,
) -> Path:
    """Write an overhead PNG of the arena and return its path.

    With ``legend`` (the default), a legend below the arena names the puck
    colours (``colour_names``, else by index) and the marks: a robot's outline
    (its edge colour tells robots apart), its carried puck, and a cache point
    (a square filled with the puck colour, edged in the robot's colour).

    Parameters
    ----------
    puck_xy_m : (N, 2) float
    puck_colour : (N,) int
    colour_rgb : sequence of (r, g, b) in 0-1, by colour index
    robot_poses : (R, 3) float
        ``(x, y, theta)`` of each robot's frame origin.
    carrying : sequence of bool, optional
    cache_points_m : (R, C, 2) float, optional
        NaN where a robot has no cache for a colour.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    hw = half_width_m
    fig, ax = plt.subplots(figsize=(5, 5.9 if legend else 5), dpi=dpi)
    _draw_arena(ax, hw, corner_radius_m)
    _draw_pucks(ax, puck_xy_m, puck_colour, colour_rgb, puck_radius_m)
    poses = np.asarray(robot_poses, float).reshape(-1, 3)
    carry = list(carrying) if carrying is not None else [False] * len(poses)
    outline = np.asarray(
        robot_outline_m if robot_outline_m is not None else DEFAULT_ROBOT_OUTLINE_M, float
    )
    _draw_robots(ax, poses, carry, outline)
    if cache_points_m is not None:
        _draw_cache_points(ax, np.asarray(cache_points_m, float), colour_rgb)
    m = hw * 1.05
    ax.set_xlim(-m, m)
    ax.set_ylim(-m, m)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    if title:
        ax.set_title(title, fontsize=9)
    if legend:
        handles = _legend_handles(colour_rgb, colour_names)
        fig.legend(handles=handles, loc="lower center", ncol=3, fontsize=7, frameon=False)
        fig.tight_layout(rect=(0, 0.02 + 0.03 * math.ceil(len(handles) / 3), 1, 1))
    else:
        fig.tight_layout()
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    try:
        atomic_write(p, lambda fh: fig.savefig(fh, format="png"))
    finally:
        plt.close(fig)
    return p


def _draw_arena(ax: Any, half_width_m: float, corner_radius_m: float) -> None:
    """The arena's wall: a square of half width ``half_width_m`` with rounded corners."""
    from matplotlib.patches import FancyBboxPatch

    hw = half_width_m
    ax.add_patch(
        FancyBboxPatch(
            (-hw + corner_radius_m, -hw + corner_radius_m),
            2 * (hw - corner_radius_m),
            2 * (hw - corner_radius_m),
            boxstyle=f"round,pad={corner_radius_m}",
            fill=False,
            lw=2.0,
            ec="black",
        )
    )


def _draw_pucks(
    ax: Any,
    puck_xy_m: np.ndarray,
    puck_colour: np.ndarray,
    colour_rgb: Sequence[Sequence[float]],
    puck_radius_m: float,
) -> None:
    """Each puck as a disc in its colour."""
    from matplotlib.patches import Circle

    xy = np.asarray(puck_xy_m, float).reshape(-1, 2)
    for (x, y), k in zip(xy.tolist(), np.asarray(puck_colour).tolist(), strict=True):
        ax.add_patch(Circle((x, y), puck_radius_m, fc=colour_rgb[k], ec="0.3", lw=0.4))


def _draw_robots(ax: Any, poses: np.ndarray, carry: list[bool], outline: np.ndarray) -> None:
    """Each robot as its outline edged in its own colour, a heading tick, a dot if it carries."""
    from matplotlib.patches import Circle, Polygon

    for r, (x, y, th) in enumerate(poses.tolist()):
        c, s = np.cos(th), np.sin(th)
        pts = np.c_[
            x + c * outline[:, 0] - s * outline[:, 1], y + s * outline[:, 0] + c * outline[:, 1]
        ]
        col = ROBOT_OUTLINE_RGB[r % len(ROBOT_OUTLINE_RGB)]
        ax.add_patch(Polygon(pts, closed=True, fc=(0.75, 0.8, 1.0), ec=col, lw=1.2, alpha=0.9))
        ax.plot([x, x + 0.08 * c], [y, y + 0.08 * s], color=col, lw=1.0)
        if carry[r]:
            ax.add_patch(Circle((x + 0.061 * c, y + 0.061 * s), 0.02, fc="black", ec="none"))


def _draw_cache_points(
    ax: Any, cache_points_m: np.ndarray, colour_rgb: Sequence[Sequence[float]]
) -> None:
    """Each robot's cache points: squares in the puck colour, edged in the robot's colour."""
    cp = cache_points_m
    for r in range(cp.shape[0]):
        col = ROBOT_OUTLINE_RGB[r % len(ROBOT_OUTLINE_RGB)]
        for k in range(cp.shape[1]):
            if np.isfinite(cp[r, k]).all():
                ax.plot(
                    cp[r, k, 0],
                    cp[r, k, 1],
                    marker="s",
                    ms=7,
                    mfc=colour_rgb[k],
                    mec=col,
                    mew=1.5,
                )


def _legend_handles(
    colour_rgb: Sequence[Sequence[float]], colour_names: Sequence[str] | None
) -> list[Any]:
    """The legend's entries: one per puck colour, then the robot, a carried puck, a cache point."""
    from matplotlib.lines import Line2D

    names = list(colour_names) if colour_names is not None else []
    handles = [
        Line2D(
            [],
            [],
            ls="",
            marker="o",
            ms=7,
            mfc=colour_rgb[k],
            mec="0.3",
            label=f"puck: {names[k] if k < len(names) else f'colour {k}'}",
        )
        for k in range(len(colour_rgb))
    ]
    handles += [
        Line2D(
            [],
            [],
            ls="",
            marker="p",
            ms=9,
            mfc=(0.75, 0.8, 1.0),
            mec="0.1",
            label="robot (edge colour: which)",
        ),
        Line2D([], [], ls="", marker="o", ms=5, mfc="black", mec="none", label="carried puck"),
        Line2D(
            [],
            [],
            ls="",
            marker="s",
            ms=7,
            mfc="white",
            mec="0.1",
            mew=1.5,
            label="cache point (fill: puck colour)",
        ),
    ]
    return handles


def draw_frame(
    size_px: int,
    *,
    puck_xy_m: np.ndarray,
    puck_colour: np.ndarray,
    colour_rgb: Sequence[Sequence[float]],
    robot_poses: np.ndarray,
    carrying: Sequence[bool] | None = None,
    cache_points_m: np.ndarray | None = None,
    half_width_m: float,
    corner_radius_m: float,
    text: str = "",
    puck_radius_m: float = PUCK_RADIUS_M,
) -> np.ndarray:
    """A fast overhead frame ``(size, size, 3) uint8`` BGR, drawn with OpenCV (for videos)."""
    import cv2

    img = np.full((size_px, size_px, 3), 255, np.uint8)
    m = half_width_m * 1.05
    s = size_px / (2 * m)

    def px(x: float, y: float) -> tuple[int, int]:
        return (round((x + m) * s), round((m - y) * s))

    hw, cr = half_width_m, corner_radius_m
    cv2.rectangle(img, px(-hw + cr, hw), px(hw - cr, -hw), (0, 0, 0), 2)
    cv2.rectangle(img, px(-hw, hw - cr), px(hw, -hw + cr), (0, 0, 0), 2)
    inner = img.copy()
    cv2.rectangle(inner, px(-hw + cr, hw - 0.01), px(hw - cr, -hw + 0.01), (255, 255, 255), -1)
    cv2.rectangle(inner, px(-hw + 0.01, hw - cr), px(hw - 0.01, -hw + cr), (255, 255, 255), -1)
    for cx, cy in (
        (hw - cr, hw - cr),
        (-hw + cr, hw - cr),
        (hw - cr, -hw + cr),
        (-hw + cr, -hw + cr),
    ):
        cv2.circle(img, px(cx, cy), round(cr * s), (0, 0, 0), 2)
        cv2.circle(inner, px(cx, cy), round((cr - 0.01) * s), (255, 255, 255), -1)
    img = np.where(inner == 255, inner, img)
    for (x, y), k in zip(
        np.asarray(puck_xy_m).reshape(-1, 2).tolist(), np.asarray(puck_colour).tolist(), strict=True
    ):
        if not (math.isfinite(x) and math.isfinite(y)):
            continue
        r, g, b = (int(255 * v) for v in colour_rgb[k])
        cv2.circle(img, px(x, y), max(1, round(puck_radius_m * s)), (b, g, r), -1, cv2.LINE_AA)
    poses = np.asarray(robot_poses, float).reshape(-1, 3)
    carry = list(carrying) if carrying is not None else [False] * len(poses)
    for i, (x, y, th) in enumerate(poses.tolist()):
        if not all(map(math.isfinite, (x, y, th))):
            continue  # a robot the platform has not localised
        col = tuple(int(255 * v) for v in ROBOT_OUTLINE_RGB[i % len(ROBOT_OUTLINE_RGB)][::-1])
        cv2.circle(
            img, px(x - 0.04 * math.cos(th), y - 0.04 * math.sin(th)), round(0.08 * s), col, 2
        )
        cv2.line(img, px(x, y), px(x + 0.08 * math.cos(th), y + 0.08 * math.sin(th)), col, 2)
        if carry[i]:
            cv2.circle(
                img, px(x + 0.061 * math.cos(th), y + 0.061 * math.sin(th)), 3, (0, 0, 0), -1
            )
    if cache_points_m is not None:
        cp = np.asarray(cache_points_m, float)
        for i in range(cp.shape[0]):
            col = tuple(int(255 * v) for v in ROBOT_OUTLINE_RGB[i % len(ROBOT_OUTLINE_RGB)][::-1])
            for k in range(cp.shape[1]):
                if np.isfinite(cp[i, k]).all():
                    r, g, b = (int(255 * v) for v in colour_rgb[k])
                    c = px(*cp[i, k])
                    cv2.rectangle(img, (c[0] - 4, c[1] - 4), (c[0] + 4, c[1] + 4), (b, g, r), -1)
                    cv2.rectangle(img, (c[0] - 4, c[1] - 4), (c[0] + 4, c[1] + 4), col, 1)
    if text:
        cv2.putText(img, text, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    return img
