"""The Kinect v1 model: IR camera, RGB camera, their extrinsics, and the PS1080 depth model.

The sensor frame of a Kinect is its IR camera's optical frame. The projector sits
``baseline_m`` along the IR camera's +x axis, with the IR camera's orientation (the PS1080
matches along image rows). The RGB camera is ≈ 2.5 cm along +x as well (between the IR camera
and the projector, as on the device).

Depth (PS1080): the chip measures the disparity ``d`` (px) of the dot pattern against a stored
reference and reports an 11-bit value ``raw = doff − 8·d``; 2047 means no data. Then

    z = b · f / d,   d = (doff − raw) / 8,

with b the baseline (m), f the focal length the chip assumes (px). ``z`` is along the optical
axis, not along the ray.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from calib.camera import CameraModel
from calib.errors import ImageInputError, ModelError
from calib.transforms import check_T, invert_T, make_T

RAW_INVALID = 2047
#: The factory depth model's projector–camera baseline (m) and raw offset (ROS, libfreenect).
NOMINAL_BASELINE_M = 0.075
NOMINAL_DOFF = 1090.0
RAW_MAX_VALID = 2046
#: The disparity at which a distortion's β is stated (kdu, ≈ 1.3 m on a typical unit).
DISTORTION_D_REF_KDU = 600.0


def distortion_terms(uv: np.ndarray, image_size: tuple[int, int], degree: int) -> np.ndarray:
    """(N, T) monomials x^i·y^j, 0 < i + j ≤ ``degree``, of pixels (N, 2) with their coordinates
    scaled to [−1, 1] over an image of ``image_size`` (width, height). No constant term: a
    distortion even over the image is a change of the depth model's own doff and f·b."""
    w, h = image_size
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    x = (uv[:, 0] - (w - 1) / 2) / ((w - 1) / 2)
    y = (uv[:, 1] - (h - 1) / 2) / ((h - 1) / 2)
    return np.stack([x ** i * y ** j for i in range(degree + 1) for j in range(degree + 1 - i) if i + j > 0], 1)


@dataclass(frozen=True, eq=False)
class DisparityDistortion:
    """A unit's fixed disparity distortion (Herrera et al. 2012's model with a smooth map): the
    chip's raw value d at pixel (u, v) is corrected to d + β(u, v)·exp(−α1·(d − 600)), and the
    corrected value follows the depth model. β is a polynomial (:func:`distortion_terms`).

    Parameters
    ----------
    degree : int
        Degree of β's polynomial (≥ 1).
    beta : sequence of float
        Its coefficients (kdu at d = 600), in :func:`distortion_terms`' order.
    alpha1 : float
        Decay with d (1/kdu).
    image_size : (int, int)
        (width, height) of the depth image on the IR camera's grid (the (5, 4) px offset undone).
    """

    degree: int
    beta: tuple
    alpha1: float
    image_size: tuple[int, int] = (640, 480)

    def __post_init__(self):
        beta = tuple(float(b) for b in np.asarray(self.beta, dtype=np.float64).ravel())
        n = self.coefficient_count(self.degree)
        if self.degree < 1 or len(beta) != n:
            raise ModelError(f"disparity distortion of degree {self.degree} needs {n} coefficients, found {len(beta)}"
                             if self.degree >= 1 else f"disparity distortion degree must be ≥ 1, found {self.degree}")
        if not (np.all(np.isfinite(beta)) and np.isfinite(self.alpha1)):
            raise ModelError(f"disparity distortion: coefficients must be finite, found {beta}, α1 {self.alpha1}")
        object.__setattr__(self, "beta", beta)
        object.__setattr__(self, "image_size", tuple(int(v) for v in self.image_size))

    @staticmethod
    def coefficient_count(degree: int) -> int:
        """Coefficients of a β of this degree: the monomials with 0 < i + j ≤ degree."""
        return (degree + 1) * (degree + 2) // 2 - 1

    def beta_at(self, uv: np.ndarray) -> np.ndarray:
        """β (kdu at d = 600) at pixels (N, 2)."""
        return distortion_terms(uv, self.image_size, self.degree) @ np.asarray(self.beta)

    def beta_map(self) -> np.ndarray:
        """β over the whole image, (height, width) float64 (made once)."""
        m = self.__dict__.get("_map")
        if m is None:
            w, h = self.image_size
            vv, uu = np.mgrid[0:h, 0:w]
            m = self.beta_at(np.stack([uu.ravel(), vv.ravel()], 1)).reshape(h, w)
            object.__setattr__(self, "_map", m)
        return m

    def corrected(self, raw: np.ndarray) -> np.ndarray:
        """d + β·exp(−α1·(d − 600)) (float64) of a raw image of ``image_size``; NaN stays NaN."""
        d = np.asarray(raw, dtype=np.float64)
        w, h = self.image_size
        if d.shape != (h, w):
            raise ImageInputError(f"the depth model's disparity distortion is for {w} × {h} depth images "
                                  f"(IR-aligned), found an array of shape {d.shape}")
        with np.errstate(over="ignore", invalid="ignore"):
            return d + self.beta_map() * np.exp(-self.alpha1 * (d - DISTORTION_D_REF_KDU))

    def distorted(self, ideal: np.ndarray, iterations: int = 4) -> np.ndarray:
        """The chip's raw value (float64) whose :meth:`corrected` value is ``ideal`` (a raw image
        of ``image_size`` that follows the depth model): what a unit with this distortion
        reports (the simulator's side). Fixed-point iterations: the correction changes by
        α1·β ≈ 0.01 kdu per kdu, so each one gains two digits. NaN stays NaN."""
        t = np.asarray(ideal, dtype=np.float64)
        d = t.copy()
        for _ in range(iterations):
            d = t - (self.corrected(d) - d)
        return d


@dataclass(frozen=True, eq=False)
class DepthModel:
    """Disparity ↔ raw ↔ depth of one Kinect, plus its working range and its depth offset.

    Parameters
    ----------
    focal_px : float
        Focal length the depth computation uses (px); the IR camera's fx on a calibrated unit.
    baseline_m : float
        Projector–IR-camera distance along the IR x axis (m), ≈ 0.075.
    doff : float
        Disparity offset of the raw encoding, raw = doff − 8·d (≈ 1090, ROS).
    reference_distance_m : float
        Distance of the plane on which the chip's reference pattern was recorded (m).
    min_range_m, max_range_m : float
        Working range: depth outside it is reported as no data (m).
    offset_px : (float, float)
        Shift (dx, dy) of the IR image relative to the depth image, paper Eq. 2:
        depth(x, y) = depth_o(x − dx, y − dy). (5, 4) on the Kinect v1.
    distortion : DisparityDistortion, optional
        The unit's calibrated disparity distortion (``calib.depth_calibration``); applied by
        :meth:`z_from_raw` to whole IR-aligned depth images. None: none (the factory model).
    """

    focal_px: float = 580.0
    baseline_m: float = NOMINAL_BASELINE_M
    doff: float = NOMINAL_DOFF
    reference_distance_m: float = 1.2
    min_range_m: float = 0.5
    max_range_m: float = 4.0
    offset_px: tuple[float, float] = (5.0, 4.0)
    distortion: DisparityDistortion | None = None

    def __post_init__(self):
        if not (self.focal_px > 0 and self.baseline_m > 0):
            raise ModelError(f"depth model needs focal_px > 0 and baseline_m > 0, found "
                             f"{self.focal_px}, {self.baseline_m}")
        if not (0 < self.min_range_m < self.max_range_m):
            raise ModelError(f"depth range must satisfy 0 < min < max, found "
                             f"[{self.min_range_m}, {self.max_range_m}] m")
        if self.disparity_from_z(self.min_range_m) * 8 > self.doff:
            raise ModelError(f"min_range_m {self.min_range_m} m needs raw < 0 with doff {self.doff}")
        object.__setattr__(self, "offset_px", tuple(float(v) for v in self.offset_px))

    @property
    def fb(self) -> float:
        """focal × baseline (px·m): disparity d = fb / z."""
        return self.focal_px * self.baseline_m

    @property
    def dc(self) -> tuple[float, float]:
        """The model as (dc0, dc1) of 1/z = dc0 + dc1·raw (Herrera's and libfreenect's form):
        dc0 = doff / (8·f·b), dc1 = −1 / (8·f·b)."""
        return (self.doff / (8.0 * self.fb), -1.0 / (8.0 * self.fb))

    @classmethod
    def from_dc(cls, dc0: float, dc1: float, focal_px: float, **kwargs) -> "DepthModel":
        """The model of 1/z = dc0 + dc1·raw for a camera of focal ``focal_px``: f·b = −1 / (8·dc1),
        doff = −dc0 / dc1; ``kwargs``: the other parameters."""
        fb = -1.0 / (8.0 * float(dc1))
        return cls(focal_px=focal_px, baseline_m=fb / focal_px, doff=-float(dc0) / float(dc1), **kwargs)

    def nominal(self) -> "DepthModel":
        """The factory model of a unit with this focal length and range: baseline 0.075 m, doff
        1090, no disparity distortion — what the pipeline has for a unit before its depth is
        calibrated (``calib.depth_calibration``)."""
        return replace(self, baseline_m=NOMINAL_BASELINE_M, doff=NOMINAL_DOFF, distortion=None)

    def disparity_from_z(self, z_m):
        """Disparity (px) of a point at depth ``z_m`` (metres, along the optical axis)."""
        with np.errstate(divide="ignore"):
            return self.fb / np.asarray(z_m, dtype=np.float64)

    def z_from_disparity(self, d_px):
        """Depth z (m) from disparity (px); NaN where d ≤ 0."""
        d = np.asarray(d_px, dtype=np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(d > 0, self.fb / d, np.nan)

    def raw_from_disparity(self, d_px) -> np.ndarray:
        """11-bit raw values (uint16) from disparity (px), rounded to 1/8 px as the chip does;
        2047 where the result is out of range or the input is NaN."""
        d = np.asarray(d_px, dtype=np.float64)
        return self.encode_raw(self.doff - 8.0 * d)

    def encode_raw(self, raw) -> np.ndarray:
        """Raw values (float, any shape) as the chip outputs them: rounded to whole codes,
        uint16, 2047 where NaN or outside the working range."""
        raw = np.rint(np.asarray(raw, dtype=np.float64))
        lo, hi = self.output_codes()
        with np.errstate(invalid="ignore"):
            ok = (raw >= lo) & (raw <= hi)
        return np.where(ok, raw, RAW_INVALID).astype(np.uint16)

    def raw_from_z(self, z_m) -> np.ndarray:
        """11-bit raw values (uint16) of depths in metres (2047 outside the working range)."""
        return self.raw_from_disparity(self.disparity_from_z(z_m))

    def disparity_from_raw(self, raw) -> np.ndarray:
        """Disparity (px) of raw values; NaN for 2047."""
        r = np.asarray(raw, dtype=np.float64)
        return np.where(r < RAW_INVALID, (self.doff - r) / 8.0, np.nan)

    def z_from_raw_float(self, raw) -> np.ndarray:
        """z (m) of raw values taken as real numbers (no 2047 check, no distortion): f·b / ((doff − raw) / 8), NaN
        where that disparity is ≤ 0.
        """
        r = np.asarray(raw, dtype=np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            d = (self.doff - r) / 8.0
            return np.where(d > 0, self.fb / d, np.nan)

    def z_from_raw(self, raw) -> np.ndarray:
        """Depth z (m, float64) of raw values; NaN for 2047 (no data). With a
        :attr:`distortion`, ``raw`` must be a whole IR-aligned depth image (the distortion is a
        function of the pixel), and its correction is applied first."""
        r = np.asarray(raw)
        valid = r < RAW_INVALID
        if self.distortion is not None:
            d = self.distortion.corrected(np.where(valid, r, np.nan))
            return np.where(valid, self.z_from_raw_float(d), np.nan)
        return np.where(valid, self.z_from_raw_float(r), np.nan)

    def quantization_step_m(self, z_m):
        """Distance (m) between neighbouring raw levels at depth z: ≈ z² / (8·f·b)."""
        z = np.asarray(z_m, dtype=np.float64)
        d = self.disparity_from_z(z)
        return self.fb / (d - 0.0625) - self.fb / (d + 0.0625)

    @staticmethod
    def sigma_z_m(z_m):
        """Random depth error (1σ, m) at depth z: Khoshelham & Elberink 2012, 1.425e-3·z²."""
        z = np.asarray(z_m, dtype=np.float64)
        return 1.425e-3 * z * z

    def raw_range(self) -> tuple[int, int]:
        """Smallest and largest valid raw value within the working range."""
        return int(np.ceil(self.doff - 8 * self.disparity_from_z(self.min_range_m))), \
            int(np.floor(self.doff - 8 * self.disparity_from_z(self.max_range_m)))

    def output_codes(self) -> tuple[int, int]:
        """The first and last code :meth:`encode_raw` outputs for a depth (the others are
        2047): the working range's codes (z grows with raw, so it is a range of codes) within
        0 … ``RAW_MAX_VALID``."""
        lo, hi = self.raw_range()
        return max(lo, 0), min(hi, RAW_MAX_VALID)


def shift_image(image: np.ndarray, dx: int, dy: int, fill) -> np.ndarray:
    """out(x, y) = image(x − dx, y − dy); pixels shifted in from outside get ``fill``."""
    out = np.full_like(image, fill)
    h, w = image.shape[:2]
    xs_out = slice(max(dx, 0), w + min(dx, 0))
    xs_in = slice(max(-dx, 0), w + min(-dx, 0))
    ys_out = slice(max(dy, 0), h + min(dy, 0))
    ys_in = slice(max(-dy, 0), h + min(-dy, 0))
    out[ys_out, xs_out] = image[ys_in, xs_in]
    return out


@dataclass(frozen=True, eq=False)
class KinectModel:
    """One Kinect v1: IR camera (the sensor frame), RGB camera, T_rgb_ir and depth model.

    Parameters
    ----------
    ir, rgb : CameraModel
        Intrinsics of the IR and the colour camera (640×480 each).
    T_rgb_ir : ndarray, shape (4, 4)
        Maps points in the IR camera frame to the RGB camera frame (metres).
    depth : DepthModel
        The PS1080 depth model, with the (5, 4) px offset of paper Eq. 2.
    """

    ir: CameraModel
    rgb: CameraModel
    T_rgb_ir: np.ndarray = field(default_factory=lambda: make_T(np.eye(3), [-0.025, 0, 0]))
    depth: DepthModel = field(default_factory=DepthModel)

    def __post_init__(self):
        object.__setattr__(self, "T_rgb_ir", check_T(self.T_rgb_ir, "T_rgb_ir"))

    @property
    def T_ir_rgb(self) -> np.ndarray:
        """(4, 4) pose of the colour camera in the IR camera's frame: the inverse of ``T_rgb_ir``."""
        return invert_T(self.T_rgb_ir)

    @property
    def baseline_m(self) -> float:
        """Projector–IR camera baseline (m) of the depth model."""
        return self.depth.baseline_m

    @property
    def T_ir_projector(self) -> np.ndarray:
        """The projector's frame: the IR camera's orientation, ``baseline_m`` along its +x."""
        return make_T(np.eye(3), [self.depth.baseline_m, 0.0, 0.0])

    def with_(self, **changes) -> "KinectModel":
        """A copy with the given fields replaced (``ir``, ``rgb``, ``T_rgb_ir``, ``depth``, …)."""
        return replace(self, **changes)

    def undo_depth_offset(self, raw_o: np.ndarray) -> np.ndarray:
        """Paper Eq. 2: the raw depth image (H, W) aligned with the IR image,
        depth(x, y) = depth_o(x − 5, y − 4); pixels with no source get 2047."""
        dx, dy = (int(round(v)) for v in self.depth.offset_px)
        return shift_image(raw_o, dx, dy, RAW_INVALID)

    def apply_depth_offset(self, raw: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`undo_depth_offset`: what the sensor outputs from IR-aligned raw."""
        dx, dy = (int(round(v)) for v in self.depth.offset_px)
        return shift_image(raw, -dx, -dy, RAW_INVALID)
