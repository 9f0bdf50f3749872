"""Each Kinect's depth calibrated from board views with depth (the paper does not).

A unit's depth model is 1/z = dc0 + dc1·d (z in m along the depth camera's axis, d the raw
11-bit value in Kinect disparity units, kdu) — equivalently :class:`calib.kinect.DepthModel`'s
f·b = −1 / (8·dc1) and doff = −dc0 / dc1. Units differ: Herrera's published unit has
dc = (3.1216, −0.002855), libfreenect's nominal model (3.3309, −0.0030711): 2 % apart at 2.7 m.

On top of it a real unit has a fixed disparity distortion that fades with distance (Herrera,
Kannala, Heikkilä 2012): the chip's d at pixel (u, v) is off by β(u, v)·exp(α0 − α1·d), and
the corrected d + β·exp(α0 − α1·d) follows the model. Herrera estimate β per pixel (300 000
unknowns), which needs many views covering every pixel at near range. Here β is a bivariate
polynomial in the normalised image coordinates (``distortion_degree`` 3: ten coefficients):
the published map is smooth over the image (a bowl with a tilt; its per-pixel detail is below
the quantisation), so ten coefficients fitted to a dozen views stand where 300 000 would be
fitted to noise; α1 is shared, α0 is absorbed in β's scale (fixed at α0 = α1·d_ref, so β is
the distortion in kdu at d_ref = 600 kdu, ≈ 1.3 m).

Observations: for each view, the board's pose in the depth camera (from the colour corners on
a real set, the truth on a render) gives at every board pixel the z its ray meets the board
plane at; with the raw d measured there, that is one (d, z) pair per pixel. The fit
(:func:`calibrate_depth`) minimises the residual in kdu (the chip's own unit and noise), with
robust rejection of wrong matches and board-edge pixels, and its uncertainty comes from a
bootstrap over views (pixels of one view share that view's pose error, so they are not
independent samples).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from calib.camera import CameraModel
from calib.errors import ImageInputError, ModelError, NotEnoughViewsError
from calib.kinect import DISTORTION_D_REF_KDU as D_REF_KDU
from calib.kinect import RAW_INVALID, DepthModel, DisparityDistortion, distortion_terms

__all__ = ["BoardDepthObservation", "DepthCalibration", "board_plane_depth", "observation_from_view",
           "calibrate_depth", "select_distortion_degree", "MIN_PIXELS_PER_VIEW", "MIN_INVERSE_DEPTH_SPAN",
           "AUTO_DEGREES", "AUTO_MIN_GAIN"]

#: A view contributes only with at least this many board pixels with depth.
MIN_PIXELS_PER_VIEW = 200
#: dc0 and dc1 separate only when the views' boards lie at different distances: the spread
#: (max − min) of the views' 1/z must reach this (1/m): 0.25 is e.g. 1.0 m and 1.33 m.
MIN_INVERSE_DEPTH_SPAN = 0.25
_REJECT_SIGMAS = 4.0


def board_plane_depth(camera: CameraModel, T_cam_board: np.ndarray):
    """Where each pixel's ray meets the board plane.

    Parameters
    ----------
    camera : CameraModel
        The depth image's camera (its distortion is undone for the rays).
    T_cam_board : (4, 4)
        Board frame → camera frame (m); the board is its z = 0 plane.

    Returns
    -------
    z : (H, W) float64
        z (m) of the meeting point, NaN where the ray misses the plane (parallel or behind).
    xb, yb : (H, W) float64
        The meeting point in the board frame (m).
    rays : (H, W, 3) float64
        Each pixel's undistorted ray scaled to z = 1.
    """
    rays = camera.pixel_rays()
    T = np.asarray(T_cam_board, dtype=np.float64)
    R, t = T[:3, :3], T[:3, 3]
    n = R[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        s = float(n @ t) / (rays @ n)
    s = np.where(np.isfinite(s) & (s > 0), s, np.nan)
    pts = rays * s[..., None] - t
    return s, pts @ R[:, 0], pts @ R[:, 1], rays


@dataclass(frozen=True)
class BoardDepthObservation:
    """One view's board pixels: raw d and the z of the board plane there.

    Attributes
    ----------
    name : str
        The view (a file or frame name), for messages.
    raw : (N,) float64
        Raw d (kdu) at the pixels.
    z_board : (N,) float64
        z (m) where each pixel's ray meets the board plane.
    uv : (N, 2) float64
        The pixels (column, row).
    image_size : (int, int)
        (width, height) of the depth image, for the distortion's normalised coordinates.
    """

    name: str
    raw: np.ndarray
    z_board: np.ndarray
    uv: np.ndarray
    image_size: tuple[int, int]

    @property
    def distance_m(self) -> float:
        """Median z of the board pixels (m)."""
        return float(np.median(self.z_board))


def observation_from_view(name: str, raw: np.ndarray, camera: CameraModel, T_cam_board: np.ndarray,
                          region_m: tuple[float, float, float, float], step_px: int = 2) -> BoardDepthObservation:
    """The board pixels of one view with depth.

    Parameters
    ----------
    name : str
        The view, for messages.
    raw : (H, W) integer array
        Raw d (kdu) on ``camera``'s grid (the depth image's own camera: the (5, 4) px offset
        of a Kinect's stream undone), 2047 = no data.
    camera : CameraModel
    T_cam_board : (4, 4)
    region_m : (x_min, x_max, y_min, y_max)
        The part of the board plane to use, in the board frame (m): the printed pattern shrunk
        away from the sheet's edge, where the depth edge's own errors live.
    step_px : int
        Every ``step_px``-th pixel along both axes (neighbours share their matching window, so
        they add little; 2 keeps a quarter).

    Raises
    ------
    ImageInputError
        If ``raw`` is not (H, W) of ``camera``, or holds values outside 0..2047, or the board
        region has fewer than :data:`MIN_PIXELS_PER_VIEW` pixels with depth (names the view
        and the counts).
    """
    r = np.asarray(raw)
    if r.shape != (camera.height, camera.width):
        raise ImageInputError(f"{name}: depth image of shape {r.shape} does not match the depth camera "
                              f"({camera.height}, {camera.width}) (rows, cols)")
    if r.dtype.kind not in "ui" or (r.size and (r.min() < 0 or r.max() > RAW_INVALID)):
        raise ImageInputError(f"{name}: expected 11-bit raw depth (integers 0..2047), found dtype {r.dtype}, "
                              f"range {r.min() if r.size else '-'}..{r.max() if r.size else '-'}")
    z, xb, yb, _ = board_plane_depth(camera, T_cam_board)
    x0, x1, y0, y1 = region_m
    with np.errstate(invalid="ignore"):
        inside = (xb >= x0) & (xb <= x1) & (yb >= y0) & (yb <= y1) & np.isfinite(z)
    sub = np.zeros_like(inside)
    sub[::step_px, ::step_px] = True
    inside &= sub
    has = inside & (r < RAW_INVALID)
    n = int(has.sum())
    if n < MIN_PIXELS_PER_VIEW // (step_px * step_px):
        raise ImageInputError(f"{name}: the board has {n} pixels with depth of {int(inside.sum())} in its region "
                              f"(every {step_px}th pixel), expected at least "
                              f"{MIN_PIXELS_PER_VIEW // (step_px * step_px)}: is the board in the depth image, "
                              f"and is its pose the depth camera's?")
    vv, uu = np.nonzero(has)
    return BoardDepthObservation(name, r[has].astype(np.float64), z[has], np.stack([uu, vv], 1).astype(np.float64),
                                 (camera.width, camera.height))


@dataclass(frozen=True)
class DepthCalibration:
    """A unit's fitted depth model, its disparity distortion, and how well they are known.

    Attributes
    ----------
    dc : (2,) float64
        (dc0 (1/m), dc1 (1/(m·kdu))): 1/z = dc0 + dc1·d.
    dc_sigma : (2,) float64
        1σ of ``dc``: the bootstrap over views (``dc_sigma_views``) and the board distances'
        common scale (``scale_sigma``) in quadrature.
    distortion : DisparityDistortion or None
        The fitted disparity distortion (β, α1), as a depth model holds it; None when none was
        fitted (``distortion_degree`` −1).
    residual_kdu : float
        Robust σ (1.4826·MAD) of the kept residuals (kdu).
    views : tuple of str
        The views used.
    pixels : int
        Pixels kept after rejection.
    bootstrap : int
        Resamplings behind ``dc_sigma``.
    held_out_kdu : dict of int → float, optional
        With ``distortion_degree="auto"``: per degree tried (−1: none), the held-out residual
        (kdu, RMS over views of each left-out view's RMS) that chose the degree.
    dc_sigma_views : (2,) float64, optional
        1σ of ``dc`` from the bootstrap over views alone (NaN without one).
    scale_sigma : float
        Relative 1σ of the board distances' common scale that ``dc_sigma`` includes (see
        :func:`calibrate_depth`); 0 where the poses are exact, NaN where it is not known.
    """

    dc: np.ndarray
    dc_sigma: np.ndarray
    distortion: DisparityDistortion | None
    residual_kdu: float
    views: tuple[str, ...]
    pixels: int
    image_size: tuple[int, int]
    bootstrap: int = 0
    held_out_kdu: dict | None = None
    dc_sigma_views: np.ndarray | None = None
    scale_sigma: float = 0.0

    @property
    def fb(self) -> float:
        """focal × baseline (px·m) of the fitted model."""
        return -1.0 / (8.0 * float(self.dc[1]))

    @property
    def doff(self) -> float:
        """The raw encoding's disparity offset (kdu)."""
        return -float(self.dc[0]) / float(self.dc[1])

    @property
    def distortion_degree(self) -> int:
        """Degree of β's polynomial; −1 when no distortion was fitted."""
        return -1 if self.distortion is None else self.distortion.degree

    @property
    def alpha1(self) -> float:
        """Decay of the distortion with d (1/kdu); 0 without one."""
        return 0.0 if self.distortion is None else self.distortion.alpha1

    def depth_model(self, base: DepthModel) -> DepthModel:
        """``base`` (its focal, range and offset) with this fit's f·b, doff and distortion."""
        return DepthModel(focal_px=base.focal_px, baseline_m=self.fb / base.focal_px, doff=self.doff,
                          reference_distance_m=base.reference_distance_m, min_range_m=base.min_range_m,
                          max_range_m=base.max_range_m, offset_px=base.offset_px, distortion=self.distortion)

    def beta_at(self, uv: np.ndarray) -> np.ndarray:
        """β (kdu at d = 600) at pixels (N, 2); zeros without a fitted distortion."""
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        return np.zeros(len(uv)) if self.distortion is None else self.distortion.beta_at(uv)

    def corrected_disparity(self, raw: np.ndarray) -> np.ndarray:
        """d + β(u, v)·exp(−α1·(d − 600)) (H, W) float64 of a raw image, NaN for no data."""
        r = np.asarray(raw)
        h, w = r.shape
        if (w, h) != tuple(self.image_size):
            raise ImageInputError(f"depth image of shape {r.shape} does not match the calibration's "
                                  f"{self.image_size[1]} × {self.image_size[0]} (rows × cols)")
        d = np.where(r < RAW_INVALID, r.astype(np.float64), np.nan)
        return d if self.distortion is None else self.distortion.corrected(d)

    def z_from_raw(self, raw: np.ndarray) -> np.ndarray:
        """z (m) of a raw image with this calibration; NaN for no data and z ≤ 0."""
        d = self.corrected_disparity(raw)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = self.dc[0] + self.dc[1] * d
            return np.where(inv > 0, 1.0 / inv, np.nan)


def _robust_lstsq(A: np.ndarray, y: np.ndarray, scale: float, keep: np.ndarray, rounds: int = 3):
    """Least squares of y ≈ A·p over ``keep``, rejecting residuals (in units of ``scale``) beyond
    :data:`_REJECT_SIGMAS` robust σ and fitting again. Returns (p, σ, keep)."""
    for _ in range(rounds):
        p = np.linalg.lstsq(A[keep], y[keep], rcond=None)[0]
        res = (y - A @ p) / scale
        med = np.median(res[keep])
        sig = 1.4826 * float(np.median(np.abs(res[keep] - med)))
        keep = np.abs(res - med) <= _REJECT_SIGMAS * max(sig, 0.5)
    return p, sig, keep


def _fit(obs: Sequence[BoardDepthObservation], degree: int, alpha1: float | None = None):
    """One fit: (dc, beta coefficients, alpha1, residual σ kdu, pixels kept); ``alpha1`` given:
    that decay, no search.

    For a fixed α1 the model is linear: 1/z = dc0 + dc1·d + Σ_k (dc1·c_k)·m_k(u, v)·e(d), with
    e(d) = exp(−α1·(d − 600)); so α1 is found by a bounded scalar search over linear fits,
    each with robust rejection (residuals in kdu: Δ(1/z) / |dc1|)."""
    from scipy.optimize import minimize_scalar
    raw = np.concatenate([o.raw for o in obs])
    inv_z = 1.0 / np.concatenate([o.z_board for o in obs])
    A0 = np.stack([np.ones_like(raw), raw], 1)
    keep0 = np.ones(len(raw), bool)
    dc, sig, keep0 = _robust_lstsq(A0, inv_z, 1.0, keep0, rounds=1)
    dc, sig, keep0 = _robust_lstsq(A0, inv_z, abs(dc[1]), keep0, rounds=4)
    if degree < 0:
        return dc, np.zeros(0), 0.0, float(sig), int(keep0.sum())
    P = np.concatenate([distortion_terms(o.uv, obs[0].image_size, degree) for o in obs])
    scale = abs(dc[1])

    def solve(a1):
        e = np.exp(-a1 * (raw - D_REF_KDU))
        A = np.concatenate([A0, P * e[:, None]], 1)
        return _robust_lstsq(A, inv_z, scale, keep0.copy(), rounds=3)

    def cost(a1):
        p, s, k = solve(a1)
        return s

    if alpha1 is None:
        alpha1 = minimize_scalar(cost, bounds=(0.0, 0.012), method="bounded", options={"xatol": 5e-5}).x
    a1 = float(alpha1)
    p, sig, keep = solve(a1)
    return p[:2].copy(), p[2:] / p[1], a1, float(sig), int(keep.sum())


#: Degrees of the distortion polynomial ``distortion_degree="auto"`` chooses among (−1: none).
AUTO_DEGREES = (-1, 1, 2, 3)
#: A higher degree is chosen only when it lowers the held-out residual by more than this share.
AUTO_MIN_GAIN = 0.03


def _held_out_rms(o: BoardDepthObservation, dc, beta, a1: float, degree: int) -> float:
    """RMS residual (kdu) of one view's pixels under a fit it was not part of (4σ outliers of
    the view, wrong matches at its edges, left out as the fit leaves them out)."""
    d = o.raw.astype(np.float64)
    if degree >= 1:
        d = d + (distortion_terms(o.uv, o.image_size, degree) @ beta) * np.exp(-a1 * (d - D_REF_KDU))
    r = (1.0 / o.z_board - (dc[0] + dc[1] * d)) / abs(dc[1])
    mad = 1.4826 * float(np.median(np.abs(r - np.median(r))))
    keep = np.abs(r - np.median(r)) <= _REJECT_SIGMAS * max(mad, 1e-6)
    return float(np.sqrt(np.mean(r[keep] ** 2)))


def select_distortion_degree(observations: Sequence[BoardDepthObservation], degrees=AUTO_DEGREES):
    """The distortion degree the views support, by leaving each view out in turn.

    A polynomial β fitted where the boards lay is extrapolated to the rest of the image: on a
    unit with little distortion, a degree-3 fit to ten views put up to 30–45 mm into the image
    corners at 2.5 m. Each degree is fitted without one view and judged on that view (a board
    elsewhere in the image, at another distance); the lowest degree within
    :data:`AUTO_MIN_GAIN` of the best wins.

    Returns
    -------
    (int, dict of int → float)
        The degree (−1: no distortion) and each degree's held-out residual (kdu).
    """
    obs = list(observations)
    scores = {}
    for degree in degrees:
        per_view = []
        for i, o in enumerate(obs):
            rest = obs[:i] + obs[i + 1:]
            inv = [1.0 / r.distance_m for r in rest]
            if len(rest) < 3 or np.ptp(inv) < MIN_INVERSE_DEPTH_SPAN / 2:
                continue
            dc, beta, a1, _, _ = _fit(rest, degree)
            per_view.append(_held_out_rms(o, dc, beta, a1, degree))
        if per_view:
            scores[int(degree)] = float(np.sqrt(np.mean(np.square(per_view))))
    if not scores:
        return -1, scores
    best = min(scores.values())
    return min(d for d, v in scores.items() if v <= best * (1.0 + AUTO_MIN_GAIN)), scores


def calibrate_depth(observations: Sequence[BoardDepthObservation], distortion_degree: int | str = 3,
                    bootstrap: int = 100, seed: int = 0, scale_sigma: float = 0.0) -> DepthCalibration:
    """Fit a unit's depth model (and its disparity distortion) to board views with depth.

    Parameters
    ----------
    observations : sequence of BoardDepthObservation
        One per view, all of the same depth camera.
    distortion_degree : int or "auto"
        Degree of the distortion polynomial β(u, v) (module docstring); −1: the depth model only;
        ``"auto"``: the degree the views support (:func:`select_distortion_degree`).
    bootstrap : int
        Resamplings of the views (with replacement) behind ``dc_sigma`` (each with the full fit's
        α1); 0: none (σ NaN).
    seed : int
        Seeds the bootstrap.
    scale_sigma : float
        Relative 1σ of a scale common to every view's board distance: that of the focal of the
        camera the board poses come from (a focal 0.2 % long puts every board 0.2 % farther, and
        dc0 and dc1 both 0.2 % low, since 1/z scales them alike). The bootstrap over views cannot
        see it; it is added in quadrature to ``dc_sigma``. Calibrated from 16 board views, the
        IR focal's σ is 0.17–0.24 % and dominates (renders, ``tests/kinectnet/test_calibrate_depth.py``).
        NaN: not known (a calibration without parameter σs); ``dc_sigma`` is then the views' alone.

    Raises
    ------
    NotEnoughViewsError
        Fewer than 3 views (2 without distortion).
    ModelError
        If the views' distances do not separate dc0 from dc1: the spread of their 1/z is below
        :data:`MIN_INVERSE_DEPTH_SPAN` (names the distances found), or the observations come
        from depth images of different sizes.
    """
    obs = list(observations)
    auto = distortion_degree == "auto"
    if not auto and not isinstance(distortion_degree, (int, np.integer)):
        raise ModelError(f"depth calibration: distortion_degree must be an integer or 'auto', found "
                         f"{distortion_degree!r}")
    need = 3 if auto or distortion_degree >= 0 else 2
    if len(obs) < need:
        raise NotEnoughViewsError(f"depth calibration: {len(obs)} board view(s) with depth, expected at least {need}")
    sizes = {o.image_size for o in obs}
    if len(sizes) > 1:
        raise ModelError(f"depth calibration: the views come from depth images of different sizes {sorted(sizes)}; "
                         f"expected one camera's")
    inv = np.array([1.0 / o.distance_m for o in obs])
    span = float(inv.max() - inv.min())
    if span < MIN_INVERSE_DEPTH_SPAN:
        dist = ", ".join(f"{o.name} {o.distance_m:.2f} m" for o in obs)
        raise ModelError(f"depth calibration: the boards lie at too similar distances to separate dc0 from dc1 "
                         f"(1/z spreads over {span:.3f} 1/m, expected ≥ {MIN_INVERSE_DEPTH_SPAN}; e.g. one view "
                         f"at 1 m and one at 1.33 m or farther): {dist}")
    held_out = None
    if auto:
        distortion_degree, held_out = select_distortion_degree(obs)
    dc, beta, a1, sig, n = _fit(obs, distortion_degree)
    dc_sigma = np.full(2, math.nan)
    if bootstrap > 0:
        rng = np.random.default_rng(seed)
        draws = []
        for _ in range(bootstrap):
            pick = rng.integers(0, len(obs), len(obs))
            sample = [obs[i] for i in pick]
            if (len({obs[i].name for i in pick}) < need
                    or np.ptp([1 / o.distance_m for o in sample]) < MIN_INVERSE_DEPTH_SPAN / 2):
                continue
            # the decay kept at the full fit's: the bootstrap is for dc, and 25 searches a draw
            # would make it the calibration's slowest part
            draws.append(_fit(sample, distortion_degree, alpha1=a1)[0])
        if len(draws) >= 10:
            dc_sigma = np.std(np.array(draws), axis=0, ddof=1)
    if not scale_sigma >= 0 and not math.isnan(scale_sigma):
        raise ModelError(f"depth calibration: scale_sigma must be a relative σ ≥ 0 (NaN: unknown), found "
                         f"{scale_sigma!r}")
    views_sigma = dc_sigma
    if not math.isnan(scale_sigma):
        dc_sigma = np.hypot(views_sigma, np.abs(dc) * scale_sigma)
    distortion = (None if distortion_degree < 1 else
                  DisparityDistortion(distortion_degree, tuple(beta), a1, obs[0].image_size))
    return DepthCalibration(dc, dc_sigma, distortion, sig, tuple(o.name for o in obs), n, obs[0].image_size,
                            bootstrap, held_out, views_sigma, float(scale_sigma))
