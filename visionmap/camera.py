"""A fisheye camera model that covers more than 180 degrees, posed above the floor.

The lens is equidistant with odd polynomial terms,
``rho(theta) = theta + k1 theta^3 + k2 theta^5 + ...``, where ``theta`` is the
angle between a ray and the optical axis, computed as ``atan2(r, z)`` so that
rays beyond 90 degrees (this lens sees 187 degrees) stay well defined.  An
optional decentring (tangential) term and an aspect ratio follow, then the
principal point.  OpenCV's ``cv2.fisheye`` cannot represent this field of view.

Frames: the robot frame is x forward, y left, z up, metres, origin on the floor
below the nominal camera position.  The camera frame is x right, y down, z
along the optical axis.  ``rotvec`` is a rotation vector applied in the camera
frame after the nominal "looking forward" rotation.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

# World (robot frame) to the nominal camera frame looking along +x:
# camera x = -world y, camera y = -world z, camera z = world x.
R_NOMINAL = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])


def rotvec_to_matrix(rotvec: np.ndarray) -> np.ndarray:
    """Rodrigues' formula: rotation vector (3,) to a (3, 3) rotation matrix."""
    r = np.asarray(rotvec, dtype=float)
    angle = float(np.linalg.norm(r))
    if angle < 1e-12:
        k = np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])
        return np.eye(3) + k
    a = r / angle
    k = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * (k @ k)


@dataclass(frozen=True, eq=False)
class FisheyeCamera:
    """A calibrated fisheye camera on a robot.

    Attributes
    ----------
    image_size : (int, int)
        ``(width, height)`` in pixels.
    f_px : float
        Focal length: pixels per radian of ``rho``.
    cx_px, cy_px : float
        Principal point.
    radial : tuple of float
        Coefficients of ``theta^3, theta^5, ...``.
    tangential : (float, float)
        Decentring coefficients ``(p1, p2)`` (Brown-Conrady form on the distorted point).
    aspect : float
        ``fy = f_px * (1 + aspect)``.
    rotvec : (float, float, float)
        Rotation vector, camera frame, applied after ``R_NOMINAL``.
    position_m : (float, float, float)
        Optical centre in the robot frame.
    theta_max_rad : float
        Rays further than this from the optical axis are outside the lens.
    """

    image_size: tuple[int, int]
    f_px: float
    cx_px: float
    cy_px: float
    radial: tuple[float, ...] = ()
    tangential: tuple[float, float] = (0.0, 0.0)
    aspect: float = 0.0
    rotvec: tuple[float, float, float] = (0.0, 0.0, 0.0)
    position_m: tuple[float, float, float] = (0.0, 0.0, 0.066)
    theta_max_rad: float = float(np.deg2rad(100.0))
    _rotation: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        w, h = self.image_size
        if w <= 0 or h <= 0:
            raise ValueError(
                f"image_size must be (width, height) with both > 0, got {self.image_size}"
            )
        if not self.f_px > 0:
            raise ValueError(f"f_px must be > 0, got {self.f_px}")
        rot = rotvec_to_matrix(np.asarray(self.rotvec)) @ R_NOMINAL
        object.__setattr__(self, "_rotation", rot)
        # Keep theta_max inside the range where rho(theta) increases, so that
        # unprojection is unique.
        th = np.linspace(0.0, self.theta_max_rad, 2000)
        d = np.diff(self.rho(th))
        bad = np.flatnonzero(d <= 0)
        if len(bad):
            object.__setattr__(self, "theta_max_rad", float(th[bad[0]]))

    @property
    def rotation(self) -> np.ndarray:
        """(3, 3) rotation from the robot frame to the camera frame."""
        return self._rotation

    def rho(self, theta: np.ndarray) -> np.ndarray:
        """Lens mapping ``rho(theta)`` (radians to normalised image radius)."""
        theta = np.asarray(theta, dtype=float)
        out = theta.copy()
        p = theta * theta
        t = theta * p
        for k in self.radial:
            out = out + k * t
            t = t * p
        return out

    def _drho(self, theta: np.ndarray) -> np.ndarray:
        out = np.ones_like(theta)
        p = theta * theta
        t = p
        for n, k in enumerate(self.radial):
            out = out + (3 + 2 * n) * k * t
            t = t * p
        return out

    def project(self, points_m: np.ndarray) -> np.ndarray:
        """Project points in the robot frame to pixels.

        Parameters
        ----------
        points_m : (N, 3) float
            Points, metres, robot frame.

        Returns
        -------
        (N, 2) float64
            ``(u, v)`` pixels; NaN for points outside the lens's field of view.
        """
        pts = np.asarray(points_m, dtype=float).reshape(-1, 3)
        pc = (pts - np.asarray(self.position_m)) @ self._rotation.T
        x, y, z = pc[:, 0], pc[:, 1], pc[:, 2]
        r = np.hypot(x, y)
        theta = np.arctan2(r, z)
        rho = self.rho(theta)
        with np.errstate(invalid="ignore", divide="ignore"):
            s = np.where(r > 1e-15, rho / r, 1.0)
        xd, yd = x * s, y * s
        xd, yd = self._decentre(xd, yd)
        u = self.f_px * xd + self.cx_px
        v = self.f_px * (1.0 + self.aspect) * yd + self.cy_px
        uv = np.stack([u, v], axis=1)
        uv[theta > self.theta_max_rad] = np.nan
        return uv

    def _decentre(self, xd: np.ndarray, yd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p1, p2 = self.tangential
        if p1 == 0.0 and p2 == 0.0:
            return xd, yd
        r2 = xd * xd + yd * yd
        return (
            xd + 2.0 * p1 * xd * yd + p2 * (r2 + 2.0 * xd * xd),
            yd + p1 * (r2 + 2.0 * yd * yd) + 2.0 * p2 * xd * yd,
        )

    def rays(self, uv_px: np.ndarray) -> np.ndarray:
        """Unit ray directions in the robot frame for pixels.

        Parameters
        ----------
        uv_px : (N, 2) float

        Returns
        -------
        (N, 3) float64
            NaN for pixels outside the lens's image circle.
        """
        uv = np.asarray(uv_px, dtype=float).reshape(-1, 2)
        xd = (uv[:, 0] - self.cx_px) / self.f_px
        yd = (uv[:, 1] - self.cy_px) / (self.f_px * (1.0 + self.aspect))
        if self.tangential != (0.0, 0.0):
            x0, y0 = xd.copy(), yd.copy()
            for _ in range(20):
                ex, ey = self._decentre(xd, yd)
                xd, yd = xd - (ex - x0), yd - (ey - y0)
        rho = np.hypot(xd, yd)
        theta = rho.copy()
        for _ in range(30):
            step = (self.rho(theta) - rho) / self._drho(theta)
            theta = theta - step
            if np.all(np.abs(step) < 1e-13):
                break
        with np.errstate(invalid="ignore", divide="ignore"):
            s = np.where(rho > 1e-15, np.sin(theta) / rho, 0.0)
        dc = np.stack([xd * s, yd * s, np.cos(theta)], axis=1)
        dw = dc @ self._rotation
        bad = (theta > self.theta_max_rad) | (theta < 0) | ~np.isfinite(theta)
        dw[bad] = np.nan
        return dw

    def floor_points(
        self, uv_px: np.ndarray, *, plane_z_m: float = 0.0, max_range_m: float = np.inf
    ) -> np.ndarray:
        """Ground points seen by pixels.

        Parameters
        ----------
        uv_px : (N, 2) float
        plane_z_m : float
            Height of the plane to intersect (0 is the floor).
        max_range_m : float
            Points further than this from the robot-frame origin are NaN.

        Returns
        -------
        (N, 2) float64
            ``(x, y)`` metres, NaN where the ray does not meet the plane within range.
        """
        d = self.rays(uv_px)
        c = np.asarray(self.position_m)
        with np.errstate(invalid="ignore", divide="ignore"):
            t = (plane_z_m - c[2]) / d[:, 2]
            xy = c[:2] + t[:, None] * d[:, :2]
        bad = ~(t > 0) | ~np.isfinite(t) | (np.hypot(xy[:, 0], xy[:, 1]) > max_range_m)
        xy[bad] = np.nan
        return xy

    def scaled(self, image_size: tuple[int, int]) -> FisheyeCamera:
        """The same lens and pose for an image resampled to ``image_size``."""
        sx = image_size[0] / self.image_size[0]
        sy = image_size[1] / self.image_size[1]
        return FisheyeCamera(
            image_size=image_size,
            f_px=self.f_px * sx,
            cx_px=(self.cx_px + 0.5) * sx - 0.5,
            cy_px=(self.cy_px + 0.5) * sy - 0.5,
            radial=self.radial,
            tangential=self.tangential,
            aspect=(1.0 + self.aspect) * sy / sx - 1.0,
            rotvec=self.rotvec,
            position_m=self.position_m,
            theta_max_rad=self.theta_max_rad,
        )

    def to_dict(self) -> dict:
        """Plain-data description (for metadata and YAML)."""
        return {
            "image_size": list(self.image_size),
            "f_px": self.f_px,
            "cx_px": self.cx_px,
            "cy_px": self.cy_px,
            "radial": list(self.radial),
            "tangential": list(self.tangential),
            "aspect": self.aspect,
            "rotvec": list(self.rotvec),
            "position_m": list(self.position_m),
            "theta_max_rad": self.theta_max_rad,
        }

    @classmethod
    def from_dict(cls, d: dict) -> FisheyeCamera:
        return cls(
            image_size=(int(d["image_size"][0]), int(d["image_size"][1])),
            f_px=float(d["f_px"]),
            cx_px=float(d["cx_px"]),
            cy_px=float(d["cy_px"]),
            radial=tuple(float(k) for k in d.get("radial", ())),
            tangential=tuple(float(k) for k in d.get("tangential", (0.0, 0.0))),  # type: ignore[arg-type]
            aspect=float(d.get("aspect", 0.0)),
            rotvec=tuple(float(k) for k in d.get("rotvec", (0.0, 0.0, 0.0))),  # type: ignore[arg-type]
            position_m=tuple(float(k) for k in d["position_m"]),  # type: ignore[arg-type]
            theta_max_rad=float(d.get("theta_max_rad") or np.deg2rad(100.0)),
        )
