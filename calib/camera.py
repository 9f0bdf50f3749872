"""The pinhole camera with OpenCV's 5-coefficient lens distortion (k1, k2, p1, p2, k3).

Pixel coordinates follow OpenCV: the centre of pixel (column i, row j) is at (u, v) = (i, j);
the image spans [−0.5, width − 0.5] × [−0.5, height − 0.5]. Camera frame: x right, y down, z
forward. Normalised coordinates are (x/z, y/z) before distortion.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from calib.errors import ModelError

DISTORTION_NAMES = ("k1", "k2", "p1", "p2", "k3")


def _as_dist(dist) -> np.ndarray:
    """The model's own copy of ``dist``, read-only: a frozen model's coefficients cannot change
    under it (OpenCV writes a refined solve's coefficients into the arrays it is given — a
    ``stereoCalibrate`` with the intrinsics free rewrote the separate calibrations' distortion —
    and refuses a read-only one, so such a call now fails loudly instead)."""
    d = np.zeros(5) if dist is None else np.array(dist, dtype=np.float64).ravel()
    if d.shape != (5,):
        raise ModelError(f"distortion must have 5 coefficients (k1 k2 p1 p2 k3), found {d.size}")
    if not np.all(np.isfinite(d)):
        raise ModelError(f"distortion coefficients must be finite, found {d.tolist()}")
    d.setflags(write=False)
    return d


@dataclass(frozen=True, eq=False)
class CameraModel:
    """Intrinsics of one camera.

    Parameters
    ----------
    width, height : int
        Image size in pixels.
    fx, fy : float
        Focal lengths in pixels.
    cx, cy : float
        Principal point in pixels (OpenCV convention: pixel centres at integers).
    dist : array_like, shape (5,)
        OpenCV distortion (k1, k2, p1, p2, k3); zeros for an ideal pinhole.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    dist: np.ndarray = field(default_factory=lambda: np.zeros(5))

    def __post_init__(self):
        object.__setattr__(self, "dist", _as_dist(self.dist))
        for name in ("width", "height"):
            v = getattr(self, name)
            if int(v) != v or v <= 0:
                raise ModelError(f"camera {name} must be a positive integer, found {v!r}")
            object.__setattr__(self, name, int(v))
        for name in ("fx", "fy", "cx", "cy"):
            v = float(getattr(self, name))
            if not np.isfinite(v):
                raise ModelError(f"camera {name} must be finite, found {v!r}")
            object.__setattr__(self, name, v)
        if self.fx <= 0 or self.fy <= 0:
            raise ModelError(f"focal lengths must be positive, found fx={self.fx}, fy={self.fy}")

    # --- views -------------------------------------------------------------------------
    @property
    def K(self) -> np.ndarray:
        """3×3 camera matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) in pixels, as OpenCV wants it."""
        return (self.width, self.height)

    @property
    def has_distortion(self) -> bool:
        """Whether any distortion coefficient is non-zero."""
        return bool(np.any(self.dist != 0))

    @property
    def max_radius2(self) -> float:
        """Largest squared normalised radius r² where the radial distortion is still one-to-one.

        Beyond the first zero of d(r·radial(r))/dr the polynomial folds back, so points far
        outside the field of view would land inside the image; :meth:`project` returns NaN for
        them. ``inf`` when the model never folds.
        """
        k1, k2, _, _, k3 = self.dist
        # d/dr [r (1 + k1 r² + k2 r⁴ + k3 r⁶)] = 1 + 3 k1 u + 5 k2 u² + 7 k3 u³, u = r²
        roots = np.roots([7 * k3, 5 * k2, 3 * k1, 1.0]) if (k1 or k2 or k3) else np.array([])
        real = roots[np.abs(roots.imag) < 1e-12].real
        pos = real[real > 0]
        return float(pos.min()) if pos.size else float("inf")

    def without_distortion(self) -> "CameraModel":
        """The same camera with its distortion set to zero (the ideal pinhole)."""
        return replace(self, dist=np.zeros(5))

    @classmethod
    def from_K(cls, K: np.ndarray, width: int, height: int, dist=None) -> "CameraModel":
        """A camera from a 3 × 3 matrix K (px), the image size (px) and distortion (k1, k2, p1, p2, k3).

        Raises
        ------
        ModelError
            If K is not 3 × 3.
        """
        K = np.asarray(K, dtype=np.float64)
        if K.shape != (3, 3):
            raise ModelError(f"camera matrix must be 3×3, found shape {K.shape}")
        return cls(width, height, K[0, 0], K[1, 1], K[0, 2], K[1, 2], dist)

    def fov_deg(self) -> tuple[float, float]:
        """Horizontal and vertical field of view of the pinhole part, in degrees."""
        h = np.degrees(np.arctan((self.cx + 0.5) / self.fx) + np.arctan((self.width - 0.5 - self.cx) / self.fx))
        v = np.degrees(np.arctan((self.cy + 0.5) / self.fy) + np.arctan((self.height - 0.5 - self.cy) / self.fy))
        return float(h), float(v)

    def __eq__(self, other) -> bool:
        return (isinstance(other, CameraModel) and self.size == other.size
                and np.allclose([self.fx, self.fy, self.cx, self.cy], [other.fx, other.fy, other.cx, other.cy],
                                rtol=0, atol=1e-12)
                and np.allclose(self.dist, other.dist, rtol=0, atol=1e-15))

    # --- distortion in normalised coordinates --------------------------------------------
    def distort_normalized(self, xy: np.ndarray) -> np.ndarray:
        """Apply the distortion model to normalised coordinates (..., 2) → distorted (..., 2)."""
        k1, k2, p1, p2, k3 = self.dist
        xy = np.asarray(xy, dtype=np.float64)
        x, y = xy[..., 0], xy[..., 1]
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
        yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
        return np.stack([xd, yd], axis=-1)

    def undistort_normalized(self, xy_d: np.ndarray, iterations: int = 30) -> np.ndarray:
        """Invert :meth:`distort_normalized` (..., 2) by Newton's method on the exact model.

        Converges to ~1e-12 within the image for Kinect-like lenses; points where the model
        folds over (far outside the image) come back NaN rather than as a wrong value.
        """
        xy_d = np.asarray(xy_d, dtype=np.float64)
        if not self.has_distortion:
            return xy_d.copy()
        k1, k2, p1, p2, k3 = self.dist
        xd, yd = xy_d[..., 0], xy_d[..., 1]
        x, y = xd.copy(), yd.copy()
        for it in range(iterations):
            if it and it % 4 == 0:  # stop once every point has converged
                res = self.distort_normalized(np.stack([x, y], -1)) - xy_d
                if not np.nanmax(np.abs(res), initial=0.0) > 1e-13:
                    break
            r2 = x * x + y * y
            radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
            dradial = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)  # d radial / d r2
            fx = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x) - xd
            fy = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y - yd
            # Jacobian of the distortion map
            a = radial + x * dradial * 2 * x + 2 * p1 * y + p2 * 6 * x
            b = x * dradial * 2 * y + 2 * p1 * x + p2 * 2 * y
            c = y * dradial * 2 * x + p1 * 2 * x + 2 * p2 * y
            d = radial + y * dradial * 2 * y + p1 * 6 * y + 2 * p2 * x
            det = a * d - b * c
            with np.errstate(divide="ignore", invalid="ignore"):
                x = x - (d * fx - b * fy) / det
                y = y - (-c * fx + a * fy) / det
        res = self.distort_normalized(np.stack([x, y], -1)) - xy_d
        bad = ~(np.abs(res).max(axis=-1) < 1e-9)
        out = np.stack([x, y], axis=-1)
        out[bad] = np.nan
        return out

    # --- projection ----------------------------------------------------------------------
    def project(self, points_cam: np.ndarray, distort: bool = True) -> np.ndarray:
        """Project points (..., 3) in the camera frame (metres) to pixels (..., 2).

        Points at or behind the camera (z ≤ 0), and points so far outside the field of view
        that the distortion polynomial folds back (see :attr:`max_radius2`), give NaN.
        """
        p = np.asarray(points_cam, dtype=np.float64)
        z = p[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            xy = np.where((z > 0)[..., None], p[..., :2] / z[..., None], np.nan)
        if distort and self.has_distortion:
            r2 = np.sum(xy * xy, axis=-1)
            with np.errstate(invalid="ignore"):
                folded = ~(r2 <= self.max_radius2)
            xy = self.distort_normalized(xy)
            xy[folded] = np.nan
        return self.pixels_from_normalized(xy)

    def pixels_from_normalized(self, xy: np.ndarray) -> np.ndarray:
        """Pixels (..., 2) (px) of undistorted normalised coordinates (..., 2): u = fx·x + cx, v = fy·y + cy."""
        xy = np.asarray(xy, dtype=np.float64)
        return np.stack([self.fx * xy[..., 0] + self.cx, self.fy * xy[..., 1] + self.cy], axis=-1)

    def normalized_from_pixels(self, uv: np.ndarray, undistort: bool = True) -> np.ndarray:
        """Pixels (..., 2) → normalised undistorted coordinates (..., 2)."""
        uv = np.asarray(uv, dtype=np.float64)
        xy = np.stack([(uv[..., 0] - self.cx) / self.fx, (uv[..., 1] - self.cy) / self.fy], axis=-1)
        if undistort and self.has_distortion:
            xy = self.undistort_normalized(xy)
        return xy

    def rays(self, uv: np.ndarray, undistort: bool = True, normalize: bool = True) -> np.ndarray:
        """Viewing directions (..., 3) in the camera frame through pixels (..., 2).

        With ``normalize`` the rays are unit vectors, else they have z = 1.
        """
        xy = self.normalized_from_pixels(uv, undistort)
        d = np.concatenate([xy, np.ones(xy.shape[:-1] + (1,))], axis=-1)
        if normalize:
            d /= np.linalg.norm(d, axis=-1, keepdims=True)
        return d

    def pixel_rays(self) -> np.ndarray:
        """The undistorted rays (height, width, 3) float64 of every pixel centre, scaled to z = 1:
        ``rays(pixel_grid(), normalize=False)``, made once per camera (undistorting 300 000 pixels
        takes ≈ 0.2 s) and read-only."""
        r = self.__dict__.get("_pixel_rays")
        if r is None:
            r = self.rays(self.pixel_grid(), undistort=True, normalize=False)
            r.setflags(write=False)
            object.__setattr__(self, "_pixel_rays", r)
        return r

    def backproject(self, uv: np.ndarray, z: np.ndarray, undistort: bool = True) -> np.ndarray:
        """Points (..., 3) in the camera frame at depth ``z`` (..., metres along the optical axis)
        seen at pixels ``uv`` (..., 2)."""
        return self.rays(uv, undistort, normalize=False) * np.asarray(z, dtype=np.float64)[..., None]

    def pixel_grid(self) -> np.ndarray:
        """(height, width, 2) pixel-centre coordinates (u, v)."""
        u, v = np.meshgrid(np.arange(self.width, dtype=np.float64), np.arange(self.height, dtype=np.float64))
        return np.stack([u, v], axis=-1)

    def contains(self, uv: np.ndarray, margin_px: float = 0.0) -> np.ndarray:
        """Boolean mask (...,): pixel coordinates inside the image, ``margin_px`` from the border."""
        uv = np.asarray(uv, dtype=np.float64)
        m = margin_px - 0.5
        with np.errstate(invalid="ignore"):
            return ((uv[..., 0] >= m) & (uv[..., 0] <= self.width - 1 - m)
                    & (uv[..., 1] >= m) & (uv[..., 1] <= self.height - 1 - m))

    def undistort_maps(self) -> tuple[np.ndarray, np.ndarray]:
        """``cv2.remap`` maps (float32, (height, width)) that undistort an image of this camera
        into the same camera without distortion (same K)."""
        return cv2.initUndistortRectifyMap(self.K, self.dist, None, self.K, self.size, cv2.CV_32FC1)

    def scaled(self, factor: float) -> "CameraModel":
        """The same camera at ``factor`` × the resolution (pixel centres kept consistent)."""
        w, h = round(self.width * factor), round(self.height * factor)
        return CameraModel(w, h, self.fx * factor, self.fy * factor,
                           (self.cx + 0.5) * factor - 0.5, (self.cy + 0.5) * factor - 0.5, self.dist)
