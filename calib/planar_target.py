"""The planar-target experiment of paper §4.2 / Fig. 6: how much the intrinsics matter.

A flat 60 × 25 cm target is held 60 cm in front of a Kinect, parallel to the IR image plane
(at 60 cm one raw step is < 1 mm of depth). Its depth is back-projected with Eqs. 3–5 twice —
with the sensor's calibrated intrinsics and with the defaults OpenNI uses when a device has no
calibration — and the reconstructed width and height are compared with the true size. The
paper saw the defaults enlarge the target by 8.6 mm in height and 6.2 mm in width.

The OpenNI defaults (:data:`OPENNI_DEFAULT_DEPTH_INTRINSICS`). The ROS drivers for the Kinect
(ros-drivers/openni_camera, ``src/nodelets/driver.cpp`` ``getDefaultCameraInfo``, and
ros-drivers/openni2_camera, ``src/openni2_driver.cpp``, same function) publish, for an
uncalibrated device: no distortion (plumb bob, D = 0), square pixels fx = fy = f, and the
principal point at the image centre, cx = width/2 − 0.5 = 319.5, cy = width·3/8 − 0.5 = 239.5
at 640 × 480 (OpenCV/ROS convention: pixel centres at integers). The focal length f is the
PS1080's own: openni_camera's ``OpenNIDevice::Init`` (``src/openni_device.cpp``) reads the
zero-plane distance ZPD = 120 mm and the zero-plane pixel size ZPPS = 0.1042 mm (at SXGA) and
sets f_SXGA = ZPD / ZPPS = 1151.63 px, i.e. f = 575.8157 px at VGA — the "575.8157" found
throughout ROS code for the Kinect's depth camera. Those drivers publish the *depth* image's
camera_info with the principal point moved by the (5, 4) px depth–IR offset (``depth_ir_offset_x/y``
= 5, 4 in ``cfg/OpenNI.cfg``): (314.5, 235.5) on the raw depth image. That is the same camera
as (319.5, 239.5) on the IR-aligned image after paper Eq. 2, which is the convention used here:
:func:`calib.registration.depth_points` removes the offset first, for both models alike.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.camera import CameraModel
from calib.checks import check_points
from calib.errors import ImageInputError
from calib.kinect import KinectModel
from calib.registration import depth_points

__all__ = ["OPENNI_DEFAULT_FOCAL_PX", "OPENNI_DEFAULT_DEPTH_INTRINSICS", "PAPER_TARGET_SIZE_MM",
           "PlaneFit", "fit_plane", "TargetSize", "measure_planar_target", "PlanarTargetResult",
           "planar_target_experiment", "with_openni_defaults"]

OPENNI_DEFAULT_FOCAL_PX = 120.0 / 0.1042 / 2.0
"""575.8157 px: the PS1080's ZPD / ZPPS (120 mm / 0.1042 mm at 1280 px) at 640 px."""

OPENNI_DEFAULT_DEPTH_INTRINSICS = CameraModel(640, 480, OPENNI_DEFAULT_FOCAL_PX, OPENNI_DEFAULT_FOCAL_PX,
                                              319.5, 239.5, np.zeros(5))
"""OpenNI/ROS default Kinect depth (IR) camera at 640 × 480: fx = fy = 575.8157 px,
(cx, cy) = (319.5, 239.5) on the IR-aligned depth image (after Eq. 2), no distortion."""

PAPER_TARGET_SIZE_MM = (600.0, 250.0)
"""(width, height) of the paper's planar target (§4.2)."""


@dataclass(frozen=True)
class PlaneFit:
    """A plane n·p = n·centre fitted to points (orthogonal distances).

    Attributes
    ----------
    centre : (3,) m
        Centroid of the inliers.
    normal : (3,)
        Unit normal, pointing towards the camera (n·centre < 0).
    inliers : (N,) bool
    rms_m : float
        RMS orthogonal distance of the inliers.
    """

    centre: np.ndarray
    normal: np.ndarray
    inliers: np.ndarray
    rms_m: float


def _plane(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centroid and unit normal of the orthogonal-distance plane through points (N, 3): the
    eigenvector of the scatter matrix with the smallest eigenvalue (the same as the last
    right singular vector of the centred points, for a fraction of the cost)."""
    c = p.mean(axis=0)
    q = p - c
    _, vecs = np.linalg.eigh(q.T @ q)
    return c, vecs[:, 0]


def fit_plane(points: np.ndarray, min_threshold_m: float = 0.002, k_sigma: float = 4.0,
              iterations: int = 5) -> PlaneFit:
    """Orthogonal-distance plane fit (paper Eq. 9 solved as ODR, by SVD), with outliers
    rejected: points farther than max(``min_threshold_m``, ``k_sigma`` · 1.4826 · MAD) are
    dropped and the plane refitted. Depth-edge "flying" points (wrong depth where the
    correlation window straddles the target's edge) go this way.

    Parameters
    ----------
    points : ndarray (N, 3), m
    min_threshold_m : float
        Smallest rejection distance (the quantisation step keeps inliers ≈ 1 mm apart at 0.6 m).
    k_sigma, iterations : float, int

    Raises
    ------
    ImageInputError
        Fewer than 3 finite points.
    """
    p = check_points(points, where="plane fit")
    keep = np.isfinite(p).all(axis=1)
    if keep.sum() < 3:
        raise ImageInputError(f"plane fit needs at least 3 finite points, found {int(keep.sum())}")
    inl = keep.copy()
    for _ in range(iterations):
        c, n = _plane(p[inl])
        d = np.where(keep, (p - c) @ n, np.inf)
        mad = np.median(np.abs(d[inl] - np.median(d[inl])))
        thr = max(min_threshold_m, k_sigma * 1.4826 * mad)
        new = keep & (np.abs(d) <= thr)
        if new.sum() < 3 or np.array_equal(new, inl):
            break
        inl = new
    c, n = _plane(p[inl])
    n = n if n @ c < 0 else -n
    rms = float(np.sqrt(np.mean(((p[inl] - c) @ n) ** 2)))
    return PlaneFit(c, n, inl, rms)


@dataclass(frozen=True)
class TargetSize:
    """Measured size of a flat rectangular target.

    Attributes
    ----------
    width_m, height_m : float
        Distance between the fitted left and right (top and bottom) edges, measured across
        them, in the target's plane.
    roll_deg : float
        Angle of the target's sides to the image axes, about the plane normal (degrees).
    plane : PlaneFit
    edge_points : int
        Boundary samples that entered the four edge-line fits (after outlier rejection).
    edge_rms_m : float
        RMS residual of those samples about their lines: how ragged the depth edges are.
    """

    width_m: float
    height_m: float
    roll_deg: float
    plane: PlaneFit
    edge_points: int
    edge_rms_m: float


def _line_extremes(line: np.ndarray, along: np.ndarray, keep: np.ndarray):
    """Per image line (row or column) among ``keep``: indices of the points with the smallest
    and the largest position ``along`` it, and their pixel distance."""
    idx = np.nonzero(keep)[0]
    order = idx[np.lexsort((along[idx], line[idx]))]
    ln = line[order]
    starts = np.r_[0, np.nonzero(np.diff(ln))[0] + 1]
    ends = np.r_[starts[1:], len(ln)] - 1
    lo, hi = order[starts], order[ends]
    return lo, hi, (along[hi] - along[lo]).astype(np.float64)


def _robust_line(s: np.ndarray, t: np.ndarray, k_sigma: float = 3.0, floor: float = 0.0, iterations: int = 6):
    """Fit t = α + β·s by least squares, dropping samples beyond max(floor, k·1.4826·MAD)
    of the line and refitting. Returns (α, β, inlier mask)."""
    inl = np.isfinite(s) & np.isfinite(t)
    if inl.sum() < 2:
        return np.nan, np.nan, inl
    for _ in range(iterations):
        beta, alpha = np.polyfit(s[inl], t[inl], 1)
        r = t - (alpha + beta * s)
        mad = np.median(np.abs(r[inl] - np.median(r[inl])))
        new = inl & (np.abs(r) <= max(floor, k_sigma * 1.4826 * mad))
        if new.sum() < 2 or np.array_equal(new, inl):
            break
        inl = new
    beta, alpha = np.polyfit(s[inl], t[inl], 1)
    return float(alpha), float(beta), inl


def measure_planar_target(points_ir: np.ndarray, pixels: np.ndarray, central_fraction: float = 0.6,
                          image_size: tuple[int, int] | None = None, **plane_kw) -> TargetSize:
    """Width and height of a flat rectangular target from its depth points.

    1. A robust orthogonal plane fit (:func:`fit_plane`) drops depth-edge outliers (flying
       points whose depth belongs to neither surface).
    2. In-plane axes aligned with the image: e_x is the camera's x axis projected onto the
       plane, e_y the camera's y axis projected and made orthogonal to e_x; each inlier gets
       in-plane coordinates (a, b).
    3. Edge samples: every image row in the central part of the target gives its leftmost
       and rightmost point, every central column its topmost and bottommost one. The points
       are pixel centres, and the edge lies between the last centre on the target and the
       first one off it, so each sample is moved outward by half the local pixel pitch (the
       row's or column's span divided by its number of pixel steps).
    4. A straight line is fitted to each edge's samples by least squares with outlier
       rejection (3 × the MAD-based σ), and the size is the distance between opposite lines
       at the target's centre, measured across them — so a target turned about its normal
       (roll) is measured along its own sides, not along the image axes.

    Why edge lines, and not the extremes of all points, percentiles or a min-area rectangle:
    a single spill point beyond the edge (depth edges are ragged by a pixel or two) moves a
    global extreme or the min-area rectangle by its whole error; a percentile of all points is
    biased inward by construction and still moves with the density of spill points. Every
    central row samples the left and right edge once, ≈ 150 rows and ≈ 350 columns in all, and
    the line fit rejects rows whose ends are wrong. Sub-pixel accuracy comes from the rows
    crossing the edge at different phases of the pixel grid, which happens when the sides are
    not exactly parallel to the pixel rows: an edge aligned with the grid to a small fraction
    of a degree carries no information finer than one pixel (±½ px per edge, ≈ ±0.5 mm at
    60 cm), whatever the estimator. Lens distortion curves the edges in the image, not in the
    plane, where they are fitted.

    What no estimator on depth alone can remove is the sensor's own bias at depth edges: the
    PS1080's correlation window lends the target's depth to pixels a pixel or two outside it
    when nothing is behind it (edge "fattening"), and loses pixels where the window straddles
    a strong edge.

    Parameters
    ----------
    points_ir : ndarray (N, 3), m
        Points of the target (and possibly outliers), e.g. from
        :func:`calib.registration.depth_points`.
    pixels : ndarray (N, 2)
        Their IR image pixels (u, v), integer pixel centres.
    central_fraction : float
        Rows (columns) within this central fraction of the target's extent in the image give
        left/right (top/bottom) samples; the rest run into the corners.
    image_size : (width, height) or None
        The depth image's size: with it, a target that runs out of the image (an edge sample
        on the image's first or last row or column) is an error instead of a short size.
    **plane_kw
        Passed to :func:`fit_plane`.

    Returns
    -------
    TargetSize

    Raises
    ------
    ImageInputError
        Mismatched or malformed arrays, too few points to fit a plane or its edges, or (with
        ``image_size``) a target that is cut by the image border.
    """
    p = np.asarray(points_ir, dtype=np.float64)
    px = np.asarray(pixels)
    if p.ndim != 2 or p.shape[1] != 3 or px.shape != (len(p), 2):
        raise ImageInputError(f"expected points (N, 3) and pixels (N, 2), found {p.shape} and {px.shape}")
    if not 0 < central_fraction <= 1:
        raise ImageInputError(f"central_fraction must be in (0, 1], found {central_fraction}")
    plane = fit_plane(p, **plane_kw)
    n = plane.normal
    ex = np.array([1.0, 0.0, 0.0]) - n * n[0]
    ex /= np.linalg.norm(ex)
    ey = np.array([0.0, 1.0, 0.0]) - n * n[1] - ex * ex[1]
    ey /= np.linalg.norm(ey)
    q = p - plane.centre
    a, b = q @ ex, q @ ey
    u = np.rint(px[:, 0]).astype(np.int64)
    v = np.rint(px[:, 1]).astype(np.int64)
    inl = plane.inliers

    def central(x):
        lo, hi = np.percentile(x[inl], [0.5, 99.5])
        m = (hi - lo) * (1 - central_fraction) / 2
        return inl & (x >= lo + m) & (x <= hi - m)

    # left/right edges from rows (samples move along a), top/bottom from columns (along b)
    lo_r, hi_r, npx_r = _line_extremes(v, u, central(v))
    lo_c, hi_c, npx_c = _line_extremes(u, v, central(u))
    ok_r, ok_c = npx_r > 0, npx_c > 0
    lo_r, hi_r, npx_r = lo_r[ok_r], hi_r[ok_r], npx_r[ok_r]
    lo_c, hi_c, npx_c = lo_c[ok_c], hi_c[ok_c], npx_c[ok_c]
    if len(lo_r) < 5 or len(lo_c) < 5:
        raise ImageInputError(f"planar target: expected a rectangle crossing many rows and columns, "
                              f"found {len(lo_r)} rows and {len(lo_c)} columns")
    if image_size is not None:
        w_img, h_img = image_size
        for side, pos, limit in (("left", u[lo_r], 0), ("right", u[hi_r], w_img - 1),
                                 ("top", v[lo_c], 0), ("bottom", v[hi_c], h_img - 1)):
            cut = float(np.mean(pos == limit))
            if cut > 0.05:
                raise ImageInputError(f"planar target: expected it wholly inside the {w_img}×{h_img} image, "
                                      f"found its {side} edge on the image border in {cut:.0%} of the lines")
    half_r = 0.5 * (a[hi_r] - a[lo_r]) / npx_r
    half_c = 0.5 * (b[hi_c] - b[lo_c]) / npx_c
    pitch = float(np.median(np.r_[half_r, half_c])) * 2
    # a = α + β·b for the left and right edges, b = γ + δ·a for the top and bottom ones
    fits = [
        _robust_line(b[lo_r], a[lo_r] - half_r, floor=0.5 * pitch),
        _robust_line(b[hi_r], a[hi_r] + half_r, floor=0.5 * pitch),
        _robust_line(a[lo_c], b[lo_c] - half_c, floor=0.5 * pitch),
        _robust_line(a[hi_c], b[hi_c] + half_c, floor=0.5 * pitch),
    ]
    (aL, bL, iL), (aR, bR, iR), (gT, dT, iT), (gB, dB, iB) = fits
    # the target's centre in (a, b) from the four lines, then the distances across at it
    b0 = float(np.mean(np.r_[b[lo_r][iL], b[hi_r][iR]]))
    a0 = float(np.mean(np.r_[a[lo_c][iT], a[hi_c][iB]]))
    slope_v = 0.5 * (bL + bR)          # da/db of the left/right sides
    slope_h = 0.5 * (dT + dB)          # db/da of the top/bottom sides
    width = ((aR + bR * b0) - (aL + bL * b0)) / np.sqrt(1 + slope_v ** 2)
    height = ((gB + dB * a0) - (gT + dT * a0)) / np.sqrt(1 + slope_h ** 2)
    roll = np.degrees(0.5 * (np.arctan(slope_h) - np.arctan(slope_v)))
    res = np.r_[(a[lo_r] - half_r - (aL + bL * b[lo_r]))[iL], (a[hi_r] + half_r - (aR + bR * b[hi_r]))[iR],
                (b[lo_c] - half_c - (gT + dT * a[lo_c]))[iT], (b[hi_c] + half_c - (gB + dB * a[hi_c]))[iB]]
    return TargetSize(float(width), float(height), float(roll), plane, int(res.size),
                      float(np.sqrt(np.mean(res ** 2))))


@dataclass(frozen=True)
class PlanarTargetResult:
    """The two reconstructions of the planar target (mm) and their errors against the truth.

    ``*_error_mm`` = measured − true (positive: the reconstruction is larger).
    """

    true_width_mm: float
    true_height_mm: float
    calibrated_width_mm: float
    calibrated_height_mm: float
    openni_width_mm: float
    openni_height_mm: float
    calibrated: TargetSize
    openni: TargetSize

    @property
    def calibrated_width_error_mm(self) -> float:
        """Width measured with the calibrated models minus the true width (mm)."""
        return self.calibrated_width_mm - self.true_width_mm

    @property
    def calibrated_height_error_mm(self) -> float:
        """Height measured with the calibrated models minus the true height (mm)."""
        return self.calibrated_height_mm - self.true_height_mm

    @property
    def openni_width_error_mm(self) -> float:
        """Width measured with OpenNI's default intrinsics minus the true width (mm)."""
        return self.openni_width_mm - self.true_width_mm

    @property
    def openni_height_error_mm(self) -> float:
        """Height measured with OpenNI's default intrinsics minus the true height (mm)."""
        return self.openni_height_mm - self.true_height_mm

    def table_row(self, name: str = "") -> str:
        """One line as in Fig. 6(c): errors (mm) with the calibrated and the default model."""
        return (f"{name:>4}  calibrated W {self.calibrated_width_error_mm:+6.2f}  H "
                f"{self.calibrated_height_error_mm:+6.2f}"
                f"   OpenNI default W {self.openni_width_error_mm:+6.2f}  H {self.openni_height_error_mm:+6.2f}  mm")


def with_openni_defaults(kinect: KinectModel, intrinsics: CameraModel = OPENNI_DEFAULT_DEPTH_INTRINSICS) -> KinectModel:
    """The same Kinect with its IR intrinsics replaced by OpenNI's defaults.

    Only where pixels go changes: the depth values stay the sensor's own (OpenNI reports the
    chip's depth in mm, computed with the chip's parameters, whatever intrinsics the user then
    back-projects with), and the (5, 4) px offset is handled as for the calibrated model.
    """
    if intrinsics.size != kinect.ir.size:
        raise ImageInputError(f"default intrinsics are {intrinsics.width}×{intrinsics.height}, the "
                              f"sensor's IR camera is {kinect.ir.width}×{kinect.ir.height}")
    return kinect.with_(ir=intrinsics)


def planar_target_experiment(raw_o: np.ndarray, kinect_calibrated: KinectModel,
                             true_size_mm: tuple[float, float] = PAPER_TARGET_SIZE_MM,
                             default_intrinsics: CameraModel = OPENNI_DEFAULT_DEPTH_INTRINSICS,
                             max_range_m: float | None = None, **measure_kw) -> PlanarTargetResult:
    """Paper §4.2 / Fig. 6: the target's size reconstructed with the calibrated intrinsics and
    with the OpenNI defaults, from the same raw depth image.

    Parameters
    ----------
    raw_o : ndarray (480, 640) uint16
        Raw depth as delivered (with the (5, 4) px offset) of the target alone in view, or with
        only farther things behind it (see ``max_range_m``).
    kinect_calibrated : KinectModel
        The sensor's calibration; its depth model converts raw to z for both reconstructions.
    true_size_mm : (float, float)
        (width, height) of the target; 600 × 250 mm in the paper.
    default_intrinsics : CameraModel
        The uncalibrated model to compare with (OpenNI's by default).
    max_range_m : float or None
        Keep only points nearer than this (z, m), to cut away a background behind the target.
    **measure_kw
        Passed to :func:`measure_planar_target`.

    Returns
    -------
    PlanarTargetResult

    Raises
    ------
    ImageInputError
        Malformed raw depth, or too few points on the target.
    """
    sizes = []
    for model, undistort in ((kinect_calibrated, True), (with_openni_defaults(kinect_calibrated, default_intrinsics),
                                                         False)):
        pts, pix = depth_points(raw_o, model, undistort=undistort)
        if max_range_m is not None:
            near = pts[:, 2] < max_range_m
            pts, pix = pts[near], pix[near]
        if len(pts) < 100:
            raise ImageInputError(f"planar target: expected the target to fill a good part of the depth "
                                  f"image, found {len(pts)} depth points")
        measure_kw.setdefault("image_size", model.ir.size)
        sizes.append(measure_planar_target(pts, pix, **measure_kw))
    cal, dflt = sizes
    return PlanarTargetResult(float(true_size_mm[0]), float(true_size_mm[1]),
                              cal.width_m * 1e3, cal.height_m * 1e3, dflt.width_m * 1e3, dflt.height_m * 1e3,
                              cal, dflt)
