"""The ``griddata`` method, the paper's: linear interpolation over the Delaunay
triangulation of the clicked pixels."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.spatial import Delaunay, QhullError

from visionmap.calibration.common import CalibrationInputError


@dataclass(frozen=True, eq=False)
class _Triangulation:
    """Piecewise-affine map between clicked pixels and ground points (shared triangles)."""

    uv: np.ndarray
    xy: np.ndarray
    tri: Delaunay

    @classmethod
    def build(cls, uv: np.ndarray, xy: np.ndarray) -> _Triangulation:
        try:
            tri = Delaunay(uv)
        except QhullError as e:
            raise CalibrationInputError(f"cannot triangulate the clicked pixels: {e}") from None
        return cls(uv=uv, xy=xy, tri=tri)

    def forward(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, float).reshape(-1, 2)
        s = self.tri.find_simplex(q, tol=1e-9)
        out = np.full((len(q), 2), np.nan)
        ok = s >= 0
        if ok.any():
            t = self.tri.transform[s[ok]]
            b = np.einsum("nij,nj->ni", t[:, :2, :], q[ok] - t[:, 2, :])
            bary = np.c_[b, 1.0 - b.sum(axis=1)]
            verts = self.tri.simplices[s[ok]]
            out[ok] = np.einsum("nk,nkd->nd", bary, self.xy[verts])
        return out

    def invertible(self, q: np.ndarray) -> np.ndarray:
        """(N,) bool: pixels in triangles whose ground image has an area.

        Three clicked points on one grid row are collinear on the ground but not
        in the fisheye image; pixels in such a triangle map onto a line, so no
        inverse can give them back.
        """
        s = self.tri.find_simplex(np.asarray(q, float).reshape(-1, 2), tol=1e-9)
        ainv, _ = self._inverse_tables
        good = np.isfinite(ainv[:, 0, 0])
        return (s >= 0) & good[np.maximum(s, 0)]

    @cached_property
    def _inverse_tables(self) -> tuple[np.ndarray, np.ndarray]:
        g = self.xy[self.tri.simplices]  # (T, 3, 2)
        a = np.stack([g[:, 0] - g[:, 2], g[:, 1] - g[:, 2]], axis=2)  # (T, 2, 2)
        det = np.linalg.det(a)
        ainv = np.full_like(a, np.nan)
        scale = np.max(np.abs(a).reshape(len(a), -1), axis=1) ** 2
        good = np.abs(det) > 1e-9 * np.maximum(scale, 1e-30)
        ainv[good] = np.linalg.inv(a[good])
        return ainv, g[:, 2]

    def inverse(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, float).reshape(-1, 2)
        ainv, origin = self._inverse_tables
        b = np.einsum("tij,ntj->nti", ainv, q[:, None, :] - origin[None])  # (N, T, 2)
        bary = np.concatenate([b, 1.0 - b.sum(axis=2, keepdims=True)], axis=2)
        inside: np.ndarray = np.all(bary >= -1e-9, axis=2)
        out = np.full((len(q), 2), np.nan)
        hit = inside.any(axis=1)
        if hit.any():
            t = np.argmax(inside[hit], axis=1)
            bb = bary[hit, t]
            verts = self.tri.simplices[t]
            out[hit] = np.einsum("nk,nkd->nd", bb, self.uv[verts])
        return out
