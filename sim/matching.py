"""Depth the way the PS1080 makes it: correlate the IR image against a stored reference.

The chip holds an image of its own pattern on a plane at ``reference_distance_m``. A window of
the live IR image is searched for along the row in that reference (the projector is displaced
along x only); the shift s (px) gives the disparity d = d_ref + s, d_ref = f·b / z_ref, and
the chip reports raw = doff − 8·d, to 1/8 px. Where no shift matches well (projector shadow,
too little returned light, another projector's dots on top of ours), it reports 2047.

Steps here:

1. Rectify: the live image is resampled into the ideal pinhole camera with the same K
   (the reference is held in that geometry), so the search runs exactly along rows. Matching in
   the raw, distorted image instead turns lens distortion into a depth error that grows with
   the shift (≈ 3 mm at 0.6 m for Table 1's K1); ``rectify=False`` simulates such a chip.
2. Integer search: OpenCV's block matcher (SAD over the window, ``search_px`` shifts) on both
   images normalised to zero mean and unit variance per window.
3. Sub-pixel: the exact zero-mean normalised cross-correlation (ZNCC) of the window at the best
   integer shift and its two neighbours, and a three-point Gaussian peak fit (the pattern's dots
   are Gaussian, so is their correlation peak; a parabola would lock to integers).
4. Confidence: a match whose ZNCC is below ``min_zncc`` is no data.
5. Back to the IR image's own (distorted) pixel grid, and quantised to 1/8 px by the encoding.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from calib.camera import CameraModel
from calib.kinect import RAW_INVALID, DepthModel


@dataclass(frozen=True)
class MatcherSettings:
    """Parameters of the simulated correlation.

    Parameters
    ----------
    window_px : int
        Side of the square correlation window (9, as the PS1080).
    search_px : int
        Number of integer shifts searched, a multiple of 16, from the depth model's far limit
        toward the sensor: 80 covers 4 m down to ≈ 0.5 m (the Kinect returns depth from ≈ 0.5 m).
    min_zncc : float
        Matches whose normalised correlation is below this are no data.
    noise_floor : float
        Image-unit std added under the local contrast, so flat dark windows (shadows) do not
        correlate on their noise alone.
    rectify : bool
        Match in the undistorted pinhole geometry (see the module docstring).
    shiftable_px : int
        Each pixel may take the match of a window centred up to this far away that contains it
        (shiftable windows), which keeps depth edges sharp; 0 disables.
    min_signal, signal_window_px : float, int
        A pixel whose own ``signal_window_px``² neighbourhood varies by less than ``min_signal``
        (std, image units) returns too little of the pattern to be measured: no data.
    speckle_window_px, speckle_range_px : int, float
        Connected regions smaller than ``speckle_window_px`` pixels whose shift differs from
        their surroundings by more than ``speckle_range_px`` are dropped as mismatches
        (``cv2.filterSpeckles``); 0 disables.
    """

    window_px: int = 9
    search_px: int = 80
    min_zncc: float = 0.3
    noise_floor: float = 2.0
    rectify: bool = True
    speckle_window_px: int = 60
    shiftable_px: int = 1
    min_signal: float = 2.0
    signal_window_px: int = 5
    speckle_range_px: float = 1.0

    @property
    def pad_px(self) -> int:
        """Columns the reference extends beyond each side of the image."""
        return 2 * self.search_px + self.window_px


def _box(img: np.ndarray, k: int) -> np.ndarray:
    return cv2.boxFilter(img, cv2.CV_32F, (k, k), normalize=True, borderType=cv2.BORDER_CONSTANT)


def _moments(img: np.ndarray, k: int, floor: float):
    f = img.astype(np.float32)
    mu = _box(f, k)
    var = np.maximum(_box(f * f, k) - mu * mu, 0.0) + floor * floor
    return f, mu, np.sqrt(var)


def _to_u8(f: np.ndarray, mu: np.ndarray, sd: np.ndarray) -> np.ndarray:
    return np.clip((f - mu) / sd * 40.0 + 128.0, 0, 255).astype(np.uint8)


class PS1080Matcher:
    """The correlation stage of one Kinect, holding its reference image.

    Parameters
    ----------
    reference : ndarray (H, W + 2·pad) float
        The pattern on the reference plane as the ideal pinhole version of the IR camera sees
        it (``rectify=True``) or as the IR camera itself sees it, ``settings.pad_px`` columns
        wider on each side (the chip's reference covers shifts beyond the image edge).
    camera : CameraModel
        The IR camera (its K and distortion place the live image in the reference's geometry).
    depth : DepthModel
    settings : MatcherSettings
    """

    def __init__(self, reference: np.ndarray, camera: CameraModel, depth: DepthModel,
                 settings: MatcherSettings = MatcherSettings()):
        s = settings
        self.settings, self.depth, self.camera = settings, depth, camera
        self.pad = s.pad_px
        k = s.window_px
        self.ref, self.ref_mu, self.ref_sd = _moments(reference, k, s.noise_floor)
        self.ref_u8 = _to_u8(self.ref, self.ref_mu, self.ref_sd)
        self._ref_padded = np.pad(self.ref, k // 2)
        self.d_ref = float(depth.disparity_from_z(depth.reference_distance_m))
        # The search starts at the farthest depth of the working range.
        self.min_shift = int(np.floor(depth.disparity_from_z(depth.max_range_m) - self.d_ref)) - 1
        self.max_shift = self.min_shift + s.search_px - 1
        self.bm = cv2.StereoBM_create(numDisparities=s.search_px, blockSize=k)
        self.bm.setMinDisparity(self.min_shift)
        self.bm.setPreFilterType(cv2.STEREO_BM_PREFILTER_XSOBEL)
        self.bm.setPreFilterCap(31)
        self.bm.setTextureThreshold(0)
        self.bm.setUniquenessRatio(0)
        self.bm.setSpeckleWindowSize(0)
        self.bm.setDisp12MaxDiff(-1)
        h, w = camera.height, camera.width
        border = np.zeros((h, w), dtype=np.uint8)
        m = k // 2
        border[m:h - m, m:w - m] = 1
        if s.rectify and camera.has_distortion:
            # live (distorted) image → pinhole grid, and each IR pixel's place in that grid
            self._rect_maps = camera.undistort_maps()
            pin = camera.pixels_from_normalized(camera.normalized_from_pixels(camera.pixel_grid()))
            self._back = (np.nan_to_num(pin[..., 0], nan=-1e4).astype(np.float32),
                          np.nan_to_num(pin[..., 1], nan=-1e4).astype(np.float32))
            # windows that reach past the part of the pinhole grid the lens actually covers
            covered = cv2.remap(np.ones((h, w), np.float32), *self._rect_maps, cv2.INTER_LINEAR,
                                borderMode=cv2.BORDER_CONSTANT, borderValue=0) > 0.999
            border &= covered.astype(np.uint8)
        else:
            self._rect_maps = self._back = None
        self._inside = cv2.erode(border, np.ones((k, k), np.uint8)).astype(bool)

    # Shift values wanted by at least this many pixels are correlated with a box filter over the
    # rows they occupy; rarer ones by gathering their windows (cheaper for a few pixels).
    _BOX_MIN_PIXELS = 3000

    def _zncc(self, live, mu, sd, shifts: np.ndarray, want: np.ndarray) -> np.ndarray:
        """Exact window ZNCC (H, W) of the live image against the reference at an integer
        shift per pixel (``shifts`` (H, W) int), computed where ``want`` is True (−1 elsewhere)."""
        h, w = live.shape
        P, k = self.pad, self.settings.window_px
        m = k // 2
        out = np.full((h, w), -1.0, dtype=np.float32)
        ys, xs = np.nonzero(want)
        if ys.size == 0:
            return out
        sv = shifts[ys, xs]
        values, inverse, counts = np.unique(sv, return_inverse=True, return_counts=True)
        rare = counts[inverse] < self._BOX_MIN_PIXELS
        for v, c in zip(values, counts):
            if c < self._BOX_MIN_PIXELS:
                continue
            sel = ~rare & (sv == v)
            yy, xx = ys[sel], xs[sel]
            r0, r1 = max(int(yy.min()) - k, 0), min(int(yy.max()) + k + 1, h)
            c0 = P - int(v)
            cross = _box(live[r0:r1] * self.ref[r0:r1, c0:c0 + w], k)
            z = (cross - mu[r0:r1] * self.ref_mu[r0:r1, c0:c0 + w]) / (sd[r0:r1] * self.ref_sd[r0:r1, c0:c0 + w])
            out[yy, xx] = z[yy - r0, xx]
        if rare.any():
            yy, xx, vv = ys[rare], xs[rare], sv[rare]
            win_live = np.lib.stride_tricks.sliding_window_view(np.pad(live, m), (k, k))
            win_ref = np.lib.stride_tricks.sliding_window_view(self._ref_padded, (k, k))
            for start in range(0, len(yy), 20000):  # bounded memory
                sl = slice(start, start + 20000)
                y, x, v = yy[sl], xx[sl], vv[sl]
                cross = np.einsum("nij,nij->n", win_live[y, x], win_ref[y, x + P - v]) / (k * k)
                out[y, x] = (cross - mu[y, x] * self.ref_mu[y, x + P - v]) / (sd[y, x] * self.ref_sd[y, x + P - v])
        return out

    def shift(self, ir: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Sub-pixel shift s (H, W) float64 against the reference, NaN where no match, and the
        ZNCC (H, W) of the match, both in the IR image's own pixel grid."""
        s = self.settings
        k, P = s.window_px, self.pad
        img = ir.astype(np.float32)
        if self._rect_maps is not None:
            img = cv2.remap(img, *self._rect_maps, cv2.INTER_CUBIC, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        live, mu, sd = _moments(img, k, s.noise_floor)
        u8 = cv2.copyMakeBorder(_to_u8(live, mu, sd), 0, 0, P, P, cv2.BORDER_CONSTANT, value=128)
        disp = self.bm.compute(u8, self.ref_u8)[:, P:P + img.shape[1]]
        searched = disp >= self.min_shift * 16
        k0 = np.where(searched, np.rint(disp / 16.0), 0).astype(np.int64)
        want = searched & self._inside
        c0 = self._zncc(live, mu, sd, k0, want)
        cm = self._zncc(live, mu, sd, k0 - 1, want)
        cp = self._zncc(live, mu, sd, k0 + 1, want)
        # The block matcher's SAD optimum can sit one step off the ZNCC peak: climb once.
        up = (cp > c0) & (cp >= cm) & (k0 < self.max_shift)
        down = (cm > c0) & ~up & (k0 > self.min_shift)
        if up.any() or down.any():
            k0 = k0 + up - down
            c_beyond_up = self._zncc(live, mu, sd, k0 + 1, up)
            c_beyond_down = self._zncc(live, mu, sd, k0 - 1, down)
            cm, c0, cp = (np.where(up, c0, np.where(down, c_beyond_down, cm)),
                          np.where(up, cp, np.where(down, cm, c0)),
                          np.where(up, c_beyond_up, np.where(down, c0, cp)))
        # three-point Gaussian fit on the (positive) correlation peak; parabola where it cannot
        eps = 1e-4
        with np.errstate(divide="ignore", invalid="ignore"):
            lm, l0, lp = (np.log(np.maximum(c, eps)) for c in (cm, c0, cp))
            den = lm - 2 * l0 + lp
            delta = np.where(den < -1e-6, 0.5 * (lm - lp) / den, 0.0)
        peak = (c0 >= cm) & (c0 >= cp)
        sh = k0 + np.clip(delta, -0.5, 0.5)
        score = np.where(want & peak, c0, -1.0).astype(np.float32)
        if s.shiftable_px > 0:
            sh, score = self._shiftable(sh, score, s.shiftable_px)
        # No data where the pixel itself returns too little of the pattern (shadow, dark or
        # grazing surfaces), however well a window reaching into lit surroundings matches.
        _, _, sd_local = _moments(img, s.signal_window_px, 0.0)
        ok = (score >= s.min_zncc) & (sd_local >= s.min_signal)
        sh = np.where(ok, sh, np.nan)
        if s.speckle_window_px > 0:
            # small islands that disagree with everything around them are mismatches: drop them
            fixed = np.where(ok, np.rint((sh - self.min_shift + 1) * 16), 0).astype(np.int16)
            cv2.filterSpeckles(fixed, 0, s.speckle_window_px, int(round(s.speckle_range_px * 16)))
            sh[fixed == 0] = np.nan
        zncc = c0
        if self._back is not None:
            sh, zncc = self._to_ir_grid(sh), cv2.remap(c0, *self._back, cv2.INTER_NEAREST,
                                                       borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        return sh, zncc

    @staticmethod
    def _shiftable(sh: np.ndarray, score: np.ndarray, r: int):
        """Shiftable windows: each pixel takes the shift of the best-scoring window among those
        centred within ±r px that still contain it. Near a depth edge the window that lies on
        one surface wins, so edges stay where they are instead of dissolving into no data."""
        h, w = sh.shape
        best, best_sh = score.copy(), sh.copy()
        for dy in range(-r, r + 1):
            for dx in range(-r, r + 1):
                if dx == 0 and dy == 0:
                    continue
                ys = slice(max(dy, 0), h + min(dy, 0))
                yd = slice(max(-dy, 0), h + min(-dy, 0))
                xs = slice(max(dx, 0), w + min(dx, 0))
                xd = slice(max(-dx, 0), w + min(-dx, 0))
                cand = score[ys, xs]
                better = cand > best[yd, xd]
                best[yd, xd] = np.where(better, cand, best[yd, xd])
                best_sh[yd, xd] = np.where(better, sh[ys, xs], best_sh[yd, xd])
        return best_sh, best

    def _to_ir_grid(self, sh: np.ndarray) -> np.ndarray:
        """Resample a pinhole-grid shift map at each IR pixel's pinhole position: bilinear where
        the four neighbours agree within 0.5 px, nearest across depth edges (no flying pixels)."""
        mx, my = self._back
        f = sh.astype(np.float32)
        lin = cv2.remap(np.nan_to_num(f, nan=0.0), mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        near = cv2.remap(f, mx, my, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=np.nan)
        big = np.where(np.isfinite(f), f, 1e6).astype(np.float32)
        small = np.where(np.isfinite(f), f, -1e6).astype(np.float32)
        hi = cv2.dilate(big, np.ones((2, 2), np.uint8), anchor=(0, 0))
        lo = cv2.erode(small, np.ones((2, 2), np.uint8), anchor=(0, 0))
        x0 = np.clip(np.floor(mx).astype(np.int64), 0, f.shape[1] - 1)
        y0 = np.clip(np.floor(my).astype(np.int64), 0, f.shape[0] - 1)
        spread_max = hi[y0, x0]
        spread_min = lo[y0, x0]
        smooth = (spread_max - spread_min <= 0.5) & (spread_max < 1e5) & (spread_min > -1e5)
        return np.where(smooth, lin, near).astype(np.float64)

    def disparity(self, ir: np.ndarray) -> np.ndarray:
        """Disparity d (H, W) float64 in px, IR-aligned; NaN where there is no data."""
        sh, _ = self.shift(ir)
        return self.d_ref + sh

    def raw(self, ir: np.ndarray) -> np.ndarray:
        """11-bit raw depth (H, W) uint16 aligned with the IR image (no (5, 4) offset yet)."""
        return self.depth.raw_from_disparity(self.disparity(ir))


__all__ = ["MatcherSettings", "PS1080Matcher", "RAW_INVALID"]
