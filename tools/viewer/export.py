"""The viewer's page and the data it is sent.

:func:`frames_payload` packs frames as ``/api/frames`` sends them
(little-endian arrays, gzip'd, base64); :func:`page_html` is the page, served
(its code and style linked) or exported (everything inline);
:func:`export_html` writes a trial's page as one self-contained file.
"""

from __future__ import annotations

import base64
import gzip
import json
from pathlib import Path
from typing import Any

import numpy as np

from tools.rundir import atomic_write
from tools.viewer.source import TrialSource, ViewError
from tools.viewer.trace import Trace

VIEWER_DIR = Path(__file__).parent
"""The page's files (package data, beside this module)."""


def _encode(a: np.ndarray) -> dict[str, Any]:
    """An array for the page: little-endian bytes (f4, i4, i1 or u2), gzip'd, base64."""
    if a.dtype.kind == "f":
        a, name = a.astype("<f4"), "f4"
    elif a.dtype == np.int8:
        name = "i1"
    elif a.dtype.kind == "i":
        a, name = a.astype("<i4"), "i4"
    else:
        a, name = a.astype("<u2"), "u2"
    raw = np.ascontiguousarray(a).tobytes()
    return {
        "dtype": name,
        "shape": list(a.shape),
        "gzip_b64": base64.b64encode(gzip.compress(raw, compresslevel=6, mtime=0)).decode(),
    }


def frames_payload(frames: Trace, start: int = 0, *, generation: str = "") -> dict[str, Any]:
    """Frames ``start`` onwards, as ``/api/frames`` answers them.

    ``arrays`` maps ``steps`` (T,), ``puck_xy_m`` (T, N, 2), ``robot_poses``
    (T, R, 3), ``state`` (T, R) (indices into ``state_names``), ``carried``
    (T, R) (colour index, -1 none, -2 colour unknown), ``cache_points_m``
    (T, R, C, 2) and ``cache_sizes`` (T, R, C) to ``{dtype, shape, gzip_b64}``.
    """
    start = max(0, min(int(start), len(frames)))
    sl = slice(start, None)
    return {
        "start": start,
        "count": len(frames) - start,
        "generation": generation,
        "state_names": list(frames.state_names),
        "arrays": {
            "steps": _encode(frames.steps[sl]),
            "puck_xy_m": _encode(frames.puck_xy_m[sl]),
            "robot_poses": _encode(frames.robot_poses[sl]),
            "state": _encode(frames.state[sl]),
            "carried": _encode(frames.carried[sl]),
            "cache_points_m": _encode(frames.cache_points_m[sl]),
            "cache_sizes": _encode(frames.cache_sizes[sl]),
        },
    }


def _asset(name: str) -> str:
    return (VIEWER_DIR / name).read_text(encoding="utf-8")


def _json_for_script(obj: Any) -> str:
    """JSON that is safe inside a ``<script>`` element."""
    text = json.dumps(obj, separators=(",", ":"), allow_nan=False)
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


def page_html(*, embedded: dict[str, Any] | None = None) -> str:
    """The viewer page: served (assets linked, data fetched) or exported (all inline)."""
    html = _asset("index.html")
    if embedded is None:
        head = '<link rel="stylesheet" href="viewer.css">'
        body = '<script src="viewer.js"></script>'
    else:
        head = "<style>\n" + _asset("viewer.css") + "\n</style>"
        body = (
            '<script id="trial-data" type="application/json">'
            + _json_for_script(embedded)
            + "</script>\n<script>\n"
            + _asset("viewer.js").replace("</script", "<\\/script")
            + "\n</script>"
        )
    return html.replace("<!--HEAD-->", head).replace("<!--BODY-->", body)


def export_html(run_dir: str | Path, out_html: str | Path) -> Path:
    """Write the self-contained page of trial ``run_dir`` to ``out_html``; return its path.

    The file holds the page's code and the trial's data (as it stands: a
    running trial is exported up to its last flush) and loads nothing else.
    """
    src = TrialSource(run_dir)
    info, frames = src.snapshot()
    info = {**info, "exported": True, "files": []}
    data = {
        "trial": info,
        "frames": frames_payload(frames, 0, generation=info["frames"]["generation"]),
    }
    out = Path(out_html)
    if out.is_dir():
        raise ViewError(f"{out}: is a directory; give the file to write, e.g. {out / 'view.html'}")
    if not out.parent.is_dir():
        raise ViewError(f"{out.parent}: no such directory to write {out.name} in")
    return atomic_write(out, page_html(embedded=data))


__all__ = ["VIEWER_DIR", "export_html", "frames_payload", "page_html"]
