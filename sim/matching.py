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
   images normalised to zero mean and unit variance per window — its shifts, computed by the
   compiled search of :mod:`sim.block_search`.
3. Sub-pixel: the exact zero-mean normalised cross-correlation (ZNCC) of the window at the best
   integer shift and its two neighbours, and a three-point Gaussian peak fit (the pattern's dots
   are Gaussian, so is their correlation peak; a parabola would lock to integers).
4. Confidence: a match whose ZNCC is below ``min_zncc`` is no data.
5. Back to the IR image's own (distorted) pixel grid, and quantised to 1/8 px by the encoding.
"""
from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import NamedTuple

import cv2
import numpy as np

from calib.camera import CameraModel
from calib.kinect import RAW_INVALID, DepthModel
from calib.parallel import beside, in_halves, map_beside
from sim import block_search
from sim.median_loops import median_5x5
from sim.nearest_known import nearest_known
from sim.same_surface import same_surface_means
from sim.zncc import reference_window_moments, subpixel_peaks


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
    local_gain_radius_px, local_gain_floor, local_gain_tolerance : int, float, float
        Before matching, each pixel is divided by its surface's local brightness plus
        ``local_gain_floor`` (image units): the mean over the (2r + 1)² window of the pixels on
        the same surface as the centre (:func:`_local_gain`; ``local_gain_tolerance`` tells
        surfaces apart, in log units of the 5 × 5 median), and the block matcher reads that
        image as it is (no second per-window normalisation). The pattern's contrast, not the
        surface's reflectance, is then matched, so a window that straddles a printed edge (paper
        and toner, 8 : 1) weighs the dots on both sides alike. Without it a window's ZNCC is
        dominated by the reflectance step, which correlates with whatever reference window has
        more dots on its bright side: the exact integer ZNCC search puts 34–44 % of the toner
        pixels of a square-on board more than 1.5 px off at no haze, 11–28 % under a 0.2 glow
        with a plain 3 × 3 mean, 0.1–2 % with this one (radius 2–3; a local z-score, a dot
        envelope, a Kuwahara or median mean, a morphological opening, binarising and a dot-peak
        map are all worse). A real Kinect's depth shows no trace of the squares
        (``docs/fidelity.md``). The floor keeps pure noise from being raised to the pattern's
        contrast. 0 disables.
    albedo_passes, albedo_radius_px : int, int
        Passes that match again with the surface's reflectance divided out (needs the local
        gain): each pixel's reflectance is estimated from the live image over the reference
        pattern at the shift just matched (:meth:`PS1080Matcher._albedo`), the image divided by
        it where the pixel has a match, then gained and matched again where the reflectance
        varies within a window (found on a plain box estimate, a pixel without a match — a toner
        square that lost its depth — taken at its nearest matched neighbour's shift; only
        windows on one surface, not across a depth edge; the pass then works in the boxes around
        those windows, on a board view the board). The
        local gain alone normalises the two sides of a printed edge over different pixel sets,
        unlike the reference's full windows, and the window's correlation carries that step: on
        the paper board turned 35° at 2.5 m (36 mm squares ≈ 7 px: every 9 px window straddles
        edges) the disparity errs by 0.165 / 0.156 px RMS on toner / paper pixels against
        0.080 / 0.077 on the same sheet unprinted (3 seeds); with no noise at all 0.129 against
        0.056, and dividing by the true reflectance gives 0.059 — all of the excess is the
        reflectance under the dots. One pass: 0.121 / 0.119; two: 0.109 / 0.101, with 0.97–0.98
        of the pixels matched (0.91 with none). A real Kinect's depth shows no trace of the
        squares (``docs/fidelity.md``): against Herrera's real views one pass brings the board's
        plane-fit σ within × 1.3 of the real one in 4 of 5 distance bands (1 of 5 without) and its
        interior with depth to 0.986–1.000 (0.935–0.999), at ≈ 40 ms a board frame. Each pass
        runs the integer search again (the sub-pixel step alone, around the last peak, kept 0.92
        of the pixels instead of 0.97–0.98). ``albedo_radius_px``: the same-surface window of
        the estimate. 0 passes: the single-pass matcher.

    The thresholds in image units (``noise_floor``, ``min_signal``, ``local_gain_floor``) are set
    against the IR camera's noise (``sim.noise.IR_NOISE``: read σ 0.45 counts): each is about
    1.3 × the read noise, so they scale with the camera's gain, not with the scene.
    """

    window_px: int = 9
    search_px: int = 80
    min_zncc: float = 0.3
    noise_floor: float = 0.6
    rectify: bool = True
    speckle_window_px: int = 60
    shiftable_px: int = 1
    min_signal: float = 0.6
    signal_window_px: int = 5
    speckle_range_px: float = 1.0
    local_gain_radius_px: int = 2
    local_gain_floor: float = 0.6
    local_gain_tolerance: float = 0.5
    albedo_passes: int = 1
    albedo_radius_px: int = 3

    @property
    def pad_px(self) -> int:
        """Columns the reference extends beyond each side of the image."""
        return 2 * self.search_px + self.window_px


def _box(img: np.ndarray, k: int) -> np.ndarray:
    return cv2.boxFilter(img, cv2.CV_32F, (k, k), normalize=True, borderType=cv2.BORDER_CONSTANT)


def _spread(img: np.ndarray, window: np.ndarray) -> np.ndarray:
    """The grey dilation less the grey erosion of ``img`` (H, W) float32 over ``window`` (a
    uint8 mask): how far its values spread over each pixel's window. The two side by side
    (:func:`calib.parallel.map_beside`): OpenCV runs each on one core (0.25 ms a frame)."""
    hi, lo = map_beside(lambda op: op(img, window), (cv2.dilate, cv2.erode))
    return hi - lo


def _moments(img: np.ndarray, k: int, floor: float):
    f = img.astype(np.float32)
    mu = _box(f, k)
    var = np.maximum(_box(f * f, k) - mu * mu, 0.0) + floor * floor
    return f, mu, np.sqrt(var)


def _local_gain(img: np.ndarray, radius: int, floor: float, tolerance: float = 0.5,
                clipped: bool = False) -> np.ndarray:
    """``img`` (float32) over its surface's local brightness plus ``floor``, in units of 100.

    The local brightness is the mean over the (2·radius + 1)² window of the pixels that lie on
    the same surface as the centre, told apart by a guide that does not see the dots: the 5 × 5
    median (dots cover about a quarter of any window, so the median is the light under and
    between them — the projector's glow and the lamps — times the surface's reflectance, with the
    printed edges kept sharp). A neighbour is on the centre's surface when its guide is within a
    factor e^``tolerance`` of the centre's (paper : toner is 8–16 : 1; the dots' own effect on the
    median well under 1.6 : 1). A cross (joint) filter with a box kernel: a plain box mean mixes
    the two sides of a printed edge into ridges the correlation locks onto.

    ``clipped``: ``img`` is already a C-contiguous float32 image clipped at 0 (the matcher's live
    image and its reflectance-flattened one), and the clip, which would return it as it is, is
    left out.
    """
    # the rectifying remap's cubic kernel undershoots beside bright dots: no light is negative
    f = img if clipped else np.maximum(np.ascontiguousarray(img, dtype=np.float32), np.float32(0.0))
    guide = np.log(median_5x5(f) + np.float32(floor))
    (mean,) = same_surface_means([f], guide, radius, tolerance)
    return f * (np.float32(100.0) / (mean + np.float32(floor)))


def _clear_small_regions(img: np.ndarray, max_size: int, max_diff: int) -> None:
    """``cv2.filterSpeckles(img, 0, max_size, max_diff)`` in place (``img`` (H, W) int16, 0: no
    data): each region of 4-connected pixels whose neighbours differ by at most ``max_diff`` and
    that holds at most ``max_size`` pixels set to 0. Compiled
    (:func:`sim.matcher_loops.clear_small_regions`, a union-find over each row's runs: the same
    regions, so the same bits, at ≈ 0.6 × OpenCV's flood fill on the bench's frame)."""
    from sim.matcher_loops import clear_small_regions
    h, w = img.shape
    clear_small_regions(img, int(max_size), int(max_diff), np.empty((h, w), np.int32), np.empty(h * w, np.int32),
                        np.empty(h * w, np.int32), np.empty((2, w), np.bool_))


def _filter_speckles(fixed: np.ndarray, max_size: int, max_diff: int) -> np.ndarray:
    """``cv2.filterSpeckles(fixed, 0, max_size, max_diff)`` of ``fixed`` (H, W) int16 (0: no
    data), a new image, by :func:`_clear_small_regions`.

    The top and the bottom half run side by side (:func:`calib.parallel.in_halves`), each cut
    from the image with ``max_size`` + 4 rows beyond the half: a pixel that far from a cut has
    the region of the whole image's filter (a region of at most ``max_size`` pixels lies within
    ``max_size`` − 1 steps of each of its pixels, so it is whole in the cut-out; a larger one cut
    short still holds a path to the cut of more than ``max_size`` pixels), so the same bits."""

    def filtered(rows):
        part = rows.astype(np.int16, order="C", copy=True)
        _clear_small_regions(part, max_size, max_diff)
        return part

    return in_halves(filtered, fixed, int(max_size) + 4)


#: The local gain's floor on an image with its reflectance divided out (reference units, where
#: the pattern's dots are tens to hundreds): the camera's noise floor is already held by the
#: acceptance tests on the live image, so here only a guard against 0 / 0.
ALBEDO_GAIN_FLOOR = 1e-3
#: Reflectance estimates below this (relative to the reference plane's) are taken as this: a
#: pixel that returns nothing of the pattern is not raised to it.
ALBEDO_MIN = 1e-3


def _gain_u8(g: np.ndarray) -> np.ndarray:
    """A local-gain image (mean 100, dots up to ≈ 400) as the block matcher's 8-bit input."""
    return np.clip(g * np.float32(0.6), 0, 255).astype(np.uint8)


def _to_u8(f: np.ndarray, mu: np.ndarray, sd: np.ndarray) -> np.ndarray:
    return np.clip((f - mu) / sd * 40.0 + 128.0, 0, 255).astype(np.uint8)


class _Peaks(NamedTuple):
    """One pass's matches before its acceptance tests (:meth:`PS1080Matcher._refine`): the
    (shift, score) (H, W) float32 of each pixel's own window's peak, and ``shifted``, the
    (shift, score) after the shiftable windows."""

    sh: np.ndarray
    score: np.ndarray
    shifted: tuple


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
        # the pattern itself, for the reflectance estimate of the albedo passes
        self._ref_signal = (np.maximum(np.asarray(reference, dtype=np.float32), np.float32(0.0))
                            if s.albedo_passes > 0 else None)
        if s.local_gain_radius_px > 0:
            reference = _local_gain(reference, s.local_gain_radius_px, s.local_gain_floor, s.local_gain_tolerance)
        self.ref = np.asarray(reference).astype(np.float32)
        self.ref_u8 = self._bm_u8(self.ref)
        self._ref_padded = np.pad(self.ref, k // 2)
        self._scale = 1.0 / max(float(np.mean(reference)), 1e-6)
        self._ref_scaled = np.ascontiguousarray(self._ref_padded * np.float32(self._scale), dtype=np.float32)
        self._floor2 = (s.noise_floor * self._scale) ** 2
        self._ref_moments = reference_window_moments(self._ref_scaled, k, self._floor2)
        self.d_ref = float(depth.disparity_from_z(depth.reference_distance_m))
        self._output_codes = depth.output_codes()
        # The search starts at the farthest depth of the working range.
        self.min_shift = int(np.floor(depth.disparity_from_z(depth.max_range_m) - self.d_ref)) - 1
        self.max_shift = self.min_shift + s.search_px - 1
        w_img = camera.width
        self._bm_pad = block_search.padding(self.min_shift, s.search_px, k)
        pl, pr = self._bm_pad
        self._ref_u8_bm = np.ascontiguousarray(self.ref_u8[:, self.pad - pl:self.pad + w_img + pr])
        # the compiled search's reference, prefiltered once (OpenCV's matcher filters it each call)
        self._ref_pf = (block_search.prefiltered(self._ref_u8_bm)
                        if block_search.supported(k, s.search_px) else None)
        self._threads = threading.local()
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
        # a window and the windows the shiftable step may give its pixel: what a pixel's match reads
        self._reach = np.ones((k + 2 * s.shiftable_px,) * 2, np.uint8)
        # the reference's columns (each pixel's own, less its shift: :meth:`_ref_at`) and rows
        self._ref_grid = (np.arange(w, dtype=np.float32)[None, :] + np.float32(self.pad),
                          np.ascontiguousarray(np.broadcast_to(np.arange(h, dtype=np.float32)[:, None], (h, w))))

    @property
    def bm(self):
        """OpenCV's block matcher, one per thread: ``StereoBM.compute`` keeps its work buffers in
        the object, so two threads sharing one corrupt each other's disparities (frames rendered
        at once by ``sim.batch.render_frames`` lost or moved depth on up to 5 000 pixels). The
        integer search's definition: :mod:`sim.block_search` computes the same shifts, and this
        one runs where a window or search is beyond it."""
        bm = getattr(self._threads, "bm", None)
        if bm is None:
            bm = self._threads.bm = block_search.opencv_block_matcher(self.min_shift, self.settings.search_px,
                                                                      self.settings.window_px)
        return bm

    def _bm_u8(self, img: np.ndarray) -> np.ndarray:
        """The block matcher's 8-bit input of a (float32) image: normalised per window, or, after
        the local gain (already a normalisation), as it is."""
        s = self.settings
        if s.local_gain_radius_px > 0:
            return _gain_u8(img)
        _, mu, sd = _moments(img, s.window_px, s.noise_floor)
        return _to_u8(img, mu, sd)

    def _match_kernel(self, img: np.ndarray, k0: np.ndarray, want: np.ndarray,
                      others: tuple | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Sub-pixel shift and its score (both (H, W) float32) from the integer search: the exact
        window ZNCC of each wanted pixel's own window against the reference at shifts
        k0 − 2 … k0 + 2, a climb of one step where the block matcher's SAD optimum sits beside the
        ZNCC peak, and a three-point Gaussian fit on the peak (the dots are Gaussian, so is their
        correlation peak; a parabola would lock to integers) — :func:`sim.zncc.subpixel_peaks`.
        Score −1 where there is no peak, shift NaN and score −1 where ``want`` is False (only the
        wanted pixels are computed), or there ``others`` (shift, score) where given."""
        k = self.settings.window_px
        # window sums in units of the reference's mean keep float32 exact enough
        m = k // 2
        L = np.zeros((img.shape[0] + 2 * m, img.shape[1] + 2 * m), np.float32)    # (np.pad: 3 copies)
        np.multiply(img, np.float32(self._scale), out=L[m:L.shape[0] - m, m:L.shape[1] - m])
        return subpixel_peaks(L, self._ref_scaled, self._ref_moments, k0, want, self.pad, self._floor2,
                              (self.min_shift, self.max_shift), others)

    def shift(self, ir: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Sub-pixel shift s (H, W) float32 against the reference, NaN where no match, and the
        ZNCC (H, W) of the match (−1: none, or not correlated: the pixel returns too little of the
        pattern), both in the IR image's own pixel grid."""
        sh, score = self._pinhole_shift(ir)
        if self._back is not None:
            score = cv2.remap(score, *self._back, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=-1)
        return self._to_ir_grid(sh), score

    def _ir_grid_shift(self, ir: np.ndarray) -> np.ndarray:
        """:meth:`shift`'s shift alone (the depth needs no score: its resampling, 0.2 ms, left out)."""
        return self._to_ir_grid(self._pinhole_shift(ir)[0])

    def _pinhole_shift(self, ir: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`shift`'s shift and score in the grid it matches in (the pinhole grid where
        ``settings.rectify``, else the IR image's own)."""
        s = self.settings
        img = ir.astype(np.float32)
        if self._rect_maps is not None:
            img = cv2.remap(img, *self._rect_maps, cv2.INTER_CUBIC, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        signal = img
        # how much of the pattern each pixel itself returns: the same in every pass (found beside
        # the local gain)
        moments = beside(_moments, signal, s.signal_window_px, 0.0)
        gain = s.local_gain_radius_px > 0
        passes = s.albedo_passes if gain else 0
        if gain:
            live = np.maximum(signal, np.float32(0.0))
            img = _local_gain(live, s.local_gain_radius_px, s.local_gain_floor, s.local_gain_tolerance, clipped=True)
        k0, want = self._integer_search(img)
        _, _, sd_local = moments.result()
        # A pixel that returns too little of the pattern is no data whatever its window matches;
        # its window's match is still wanted where the shiftable step may hand it to a pixel
        # that does. The others (shadow, sky, beyond the range: half of a vehicle scan's
        # image) are not correlated at all; the depth is the same bit for bit.
        want &= self._within_reach(sd_local >= s.min_signal)
        sh, score, peaks = self._refine(img, k0, want, sd_local)
        for _ in range(passes):
            # Only windows on one surface over a printed or painted edge can change: found on a
            # cheap estimate of the reflectance, the pass works in the bands of rows around them
            # (on a board view, the board), with a margin that keeps their inputs whole.
            matched = np.isfinite(sh)
            # the large holes (a labelling on one core) found beside the nearest shifts (another)
            near_holes = beside(self._near_large_holes, matched)
            # a pixel that lost its match (a toner square) has its neighbours' surface and so, to
            # within a pixel, their shift: each takes its nearest matched pixel's
            filled = nearest_known(sh)
            if filled is None:
                near_holes.result()
                break
            ref = self._ref_at(filled)
            products = (live * ref, ref * ref)     # I·R and R²: both reflectance estimates sum them
            edges = (want & self._reflectance_varies(self._box_albedo(*products))
                     & self._one_surface(filled, near_holes.result()))
            boxes = self._boxes_around(edges)
            if not boxes:
                break
            sh, score, peaks, img = self._albedo_pass(live, ref, products, img, edges, boxes, sd_local, peaks,
                                                        matched)
        return sh, score

    #: Pixels kept between an albedo pass's box and the windows it matches again: a window
    #: (4) and the shiftable step (1) read the re-gained image, whose gain (2) and guide (2) read
    #: the reflectance-flattened image, whose estimate reads 3 more; the block matcher's
    #: prefilter 1. 16 ≥ 13.
    PASS_MARGIN_PX = 16

    def _boxes_around(self, mask: np.ndarray) -> list[tuple[int, int, int, int]]:
        """Boxes (y0, y1, x0, x1) that together hold every pixel of ``mask`` at least
        :attr:`PASS_MARGIN_PX` from their edges (or at the image's edge): one per band of rows
        that ``mask`` occupies (bands closer than two margins are one), spanning that band's
        columns. Empty where ``mask`` is."""
        m = self.PASS_MARGIN_PX
        h, w = mask.shape
        rows = mask.any(1)
        # a band's rows, grown by the margin on each side; overlapping bands merge
        grown = np.convolve(rows.astype(np.int32), np.ones(2 * m + 1, np.int32), mode="same") > 0
        edges = np.flatnonzero(np.diff(np.r_[0, grown.astype(np.int8), 0]))
        boxes = []
        for y0, y1 in zip(edges[::2], edges[1::2]):
            cols = np.flatnonzero(mask[y0:y1].any(0))
            boxes.append((int(y0), int(y1), max(int(cols[0]) - m, 0), min(int(cols[-1]) + 1 + m, w)))
        return boxes

    def _albedo_pass(self, live, ref, products, img, edges, boxes, sd_local, peaks, matched):
        """One albedo pass (``MatcherSettings.albedo_passes``) in each of ``boxes`` (y0, y1, x0,
        x1): the reflectance (:meth:`_albedo`, against ``ref``, the reference at each pixel's
        shift) divided out where the pixel is ``matched``, the image gained and searched again,
        and the windows in ``edges`` whose reflectance varies matched again (``products``: I·R and
        R² of ``live`` and ``ref``). Returns (shift, score, peaks, image)."""
        s = self.settings

        def in_box(box):
            y0, y1, x0, x1 = box
            ys, xs = slice(y0, y1), slice(x0, x1)
            albedo = self._albedo(live[ys, xs], ref[ys, xs], *(p[ys, xs] for p in products))
            # A pixel without a match keeps its last image: its albedo, at its neighbour's shift,
            # may be another surface's (beyond a roof's edge, the background; dividing by it made
            # flying pixels 40 mm above a van's roof); a toner square's pixels are matched again
            # from the windows they share with the paper around them.
            m = matched[ys, xs]
            flat = (live[ys, xs] / np.maximum(np.where(m, albedo, np.float32(1.0)), ALBEDO_MIN)).astype(np.float32)
            gained = np.where(m, _local_gain(flat, s.local_gain_radius_px, ALBEDO_GAIN_FLOOR, s.local_gain_tolerance,
                                             clipped=True), img[ys, xs])
            k0_box, searched = self._integer_search(gained, box)
            return gained, k0_box, edges[ys, xs] & searched & self._reflectance_varies(albedo)

        # the boxes are bands of rows apart: each reads and writes its own pixels alone, so they
        # are matched side by side (a board view's board and the wall's foot are two)
        img = img.copy()
        k0 = np.zeros(img.shape, np.int32)
        again = np.zeros_like(edges)
        for (y0, y1, x0, x1), (gained, k0_box, again_box) in zip(boxes, map_beside(in_box, boxes)):
            img[y0:y1, x0:x1], k0[y0:y1, x0:x1], again[y0:y1, x0:x1] = gained, k0_box, again_box
        sh, score, peaks = self._refine(img, k0, again, sd_local, prior=peaks, boxes=boxes)
        return sh, score, peaks, img

    def _ref_at(self, sh: np.ndarray) -> np.ndarray:
        """The reference pattern (its signal, not gained) at each pinhole-grid pixel's shift
        ``sh`` (H, W) px (no NaN): what the pixel would see on the reference plane."""
        x_ref, y_ref = self._ref_grid
        mx = np.subtract(x_ref, sh, dtype=np.float32)
        return cv2.remap(self._ref_signal, mx, y_ref, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)

    def _box_albedo(self, ir: np.ndarray, rr: np.ndarray) -> np.ndarray:
        """A cheap reflectance estimate (float32): Σ I·R / Σ R² over the plain
        (2·albedo_radius_px + 1)² window, which blurs printed edges but finds them (``ir``,
        ``rr``: the products I·R and R², (H, W) float32)."""
        s = self.settings
        k = 2 * s.albedo_radius_px + 1
        fl = np.float32(s.local_gain_floor)
        # the two box filters side by side: OpenCV runs each on one core (0.3 ms a frame)
        ir_sum, rr_sum = map_beside(lambda p: _box(p, k), (ir, rr))
        return ir_sum / (rr_sum + fl * fl)

    def _integer_search(self, img: np.ndarray, box=None) -> tuple[np.ndarray, np.ndarray]:
        """The block matcher's integer shift k0 (H, W) int32 of the (gained) pinhole-grid image,
        and where it is one to refine (searched, window inside the covered image). With ``box``
        (y0, y1, x0, x1), ``img`` is that part of the image and so are the results."""
        s = self.settings
        pl, pr = self._bm_pad
        y0, y1, x0, x1 = box if box is not None else (0, img.shape[0], 0, img.shape[1])
        # the block matcher needs only as much reference as its search reaches past the image
        u8 = cv2.copyMakeBorder(self._bm_u8(img), 0, 0, pl, pr, cv2.BORDER_CONSTANT, value=128)
        ref_u8 = self._ref_u8_bm if box is None else self._ref_u8_bm[y0:y1, x0:x1 + pl + pr]
        if self._ref_pf is not None:
            # a box's reference is filtered as a box, as OpenCV's matcher filters what it is given
            ref_pf = self._ref_pf if box is None else block_search.prefiltered(ref_u8)
            k0, searched = block_search.integer_shifts(u8, ref_pf, self.min_shift, s.search_px, s.window_px,
                                                       (pl, pl + img.shape[1]))
        else:
            k0, searched = block_search.opencv_shifts(self.bm, u8, ref_u8, self.min_shift)
            k0, searched = k0[:, pl:pl + img.shape[1]], searched[:, pl:pl + img.shape[1]]
        return k0, searched & self._inside[y0:y1, x0:x1]

    def _refine(self, img: np.ndarray, k0: np.ndarray, want: np.ndarray, sd_local: np.ndarray,
                prior: "_Peaks | None" = None, boxes=None):
        """Sub-pixel shift (NaN: no data) and score in the pinhole grid from the integer search:
        the ZNCC peak, shiftable windows, the acceptance tests (``sd_local``: the live image's
        std over each pixel's ``signal_window_px`` window) and the speckle filter. With
        ``prior`` (a previous pass's :class:`_Peaks`) only the ``want`` pixels' peaks are found
        again, the others kept; ``boxes`` (y0, y1, x0, x1), which hold every ``want`` pixel, then
        bound where the shiftable windows can change (:meth:`_shiftable_in`). Returns (shift,
        score, peaks)."""
        s = self.settings
        sh, score = self._match_kernel(img, k0, want, None if prior is None else (prior.sh, prior.score))
        peaks = (sh, score)
        if s.shiftable_px > 0:
            if prior is None or boxes is None:
                sh, score = self._shiftable(sh, score, s.shiftable_px, self.min_shift - 2)
            else:
                sh, score = self._shiftable_in(boxes, sh, score, prior.shifted)
        shifted = (sh, score)
        # No data where the pixel itself returns too little of the pattern (shadow, dark or
        # grazing surfaces), however well a window reaching into lit surroundings matches.
        from sim.matcher_loops import accept_matches, drop_speckles
        kept, fixed = np.empty(sh.shape, np.float32), np.empty(sh.shape, np.int16)
        accept_matches(np.ascontiguousarray(sh, dtype=np.float32), np.ascontiguousarray(score, dtype=np.float32),
                       np.ascontiguousarray(sd_local, dtype=np.float32), s.min_zncc, s.min_signal, self.min_shift,
                       kept, fixed)
        sh = kept
        if s.speckle_window_px > 0:
            # small islands that disagree with everything around them are mismatches: drop them
            # (``fixed``: the kept shifts in 1/16 px, 0 where none)
            drop_speckles(sh, _filter_speckles(fixed, s.speckle_window_px, int(round(s.speckle_range_px * 16))))
        return sh, score, _Peaks(*peaks, shifted)

    def _shiftable_in(self, boxes, sh: np.ndarray, score: np.ndarray, before: tuple) -> tuple:
        """:meth:`_shiftable` of the peaks ``sh``, ``score`` (H, W) float32 that differ from the
        last pass's only inside ``boxes`` (y0, y1, x0, x1), ``before`` that pass's result
        (shift, score): a pixel's result reads the peaks within r = ``shiftable_px`` of it, so it
        can change only within r of a box; there it is made from the box grown by 2r (all that
        those pixels read, and the image's own edges where the box reaches them), elsewhere it
        is ``before`` — the same function of the same peaks, so the same bits. In the albedo
        pass the boxes are the board's rows (a quarter of a board view), and this step was a
        whole image's."""
        r = self.settings.shiftable_px
        h, w = sh.shape
        out_sh, out_score = before[0].copy(), before[1].copy()
        for y0, y1, x0, x1 in boxes:
            ky0, ky1, kx0, kx1 = max(y0 - r, 0), min(y1 + r, h), max(x0 - r, 0), min(x1 + r, w)
            ry0, ry1, rx0, rx1 = max(y0 - 2 * r, 0), min(y1 + 2 * r, h), max(x0 - 2 * r, 0), min(x1 + 2 * r, w)
            a, b = self._shiftable(sh[ry0:ry1, rx0:rx1], score[ry0:ry1, rx0:rx1], r, self.min_shift - 2)
            keep = (slice(ky0 - ry0, ky1 - ry0), slice(kx0 - rx0, kx1 - rx0))
            out_sh[ky0:ky1, kx0:kx1], out_score[ky0:ky1, kx0:kx1] = a[keep], b[keep]
        return out_sh, out_score

    def _within_reach(self, mask: np.ndarray) -> np.ndarray:
        """``mask`` (H, W) bool grown by the shiftable step's reach (``shiftable_px``)."""
        r = self.settings.shiftable_px
        if r <= 0:
            return mask
        return cv2.dilate(mask.view(np.uint8), np.ones((2 * r + 1, 2 * r + 1), np.uint8)).view(bool)

    #: A window whose shifts (the last pass's, the nearest matched one's where it had none)
    #: spread over more than this (px) straddles a depth edge, not just a print: a board turned
    #: 60° at 1 m spreads ≈ 1.4 px over a window and its shiftable reach.
    ONE_SURFACE_SPREAD_PX = 2.0
    #: A patch without a match up to this many pixels (4-connected) is a hole in the surface
    #: around it — a toner square that lost its depth (36 mm squares are ≈ 50 px at 2.5 m,
    #: ≈ 1200 px at 0.6 m; a checkerboard's squares touch only at their corners); a larger one
    #: is another surface, or none (beyond a roof's edge).
    HOLE_MAX_PX = 1500

    def _one_surface(self, filled: np.ndarray, near_holes: np.ndarray) -> np.ndarray:
        """Pixels (H, W) bool whose window and shiftable reach lie on one surface: not
        ``near_holes`` (:meth:`_near_large_holes`), and shifts ``filled`` (the nearest matched
        one's where a pixel has none) spread over at most :attr:`ONE_SURFACE_SPREAD_PX`. The
        albedo pass leaves the others as they were: at a roof's edge against the floor behind, a
        window with both sides' reflectance divided out weighs the two surfaces alike and put
        points between them, above the roof."""
        f = np.asarray(filled, dtype=np.float32)     # (a float32 map as it is: no copy)
        return (_spread(f, self._reach) <= self.ONE_SURFACE_SPREAD_PX) & ~near_holes

    def _near_large_holes(self, matched: np.ndarray) -> np.ndarray:
        """Pixels (H, W) bool whose window or shiftable reach holds a pixel of a patch without a
        match (``matched`` False, 4-connected) larger than :attr:`HOLE_MAX_PX`: another surface
        beyond an edge, or none."""
        # the patches without a match of at most HOLE_MAX_PX cleared: what is left, the large ones
        # (OpenCV's labelling with its statistics took 1.3 ms; this step is 0.7 ms in all)
        holes = (~matched).astype(np.int16)
        _clear_small_regions(holes, self.HOLE_MAX_PX, 0)
        if not holes.any():
            return np.zeros(matched.shape, bool)
        return cv2.dilate(holes.astype(np.uint8), self._reach).view(bool)

    def _reflectance_varies(self, albedo: np.ndarray) -> np.ndarray:
        """Pixels (H, W) bool whose window, or a window the shiftable step may give them, holds
        reflectances (``albedo``, float32 > 0) more than e^``local_gain_tolerance`` apart."""
        la = np.log(np.maximum(albedo, np.float32(ALBEDO_MIN)))
        return _spread(la, self._reach) > self.settings.local_gain_tolerance

    def _albedo(self, live: np.ndarray, ref: np.ndarray, ir: np.ndarray, rr: np.ndarray) -> np.ndarray:
        """Each pinhole-grid pixel's reflectance relative to the reference plane's (float32): the
        live image ``live`` (rectified, clipped at 0) over the reference pattern ``ref`` at the
        pixel's shift (:meth:`_ref_at`), as the least-squares gain Σ I·R / Σ R² over the pixels
        of the same surface in a (2·albedo_radius_px + 1)² window, the surface told by each
        pixel's own ratio I / R (a printed edge is then where the print is, not where a median's
        majority puts it). ``ir``, ``rr``: the products I·R and R². All four may be the same box
        of the image."""
        s = self.settings
        fl = np.float32(s.local_gain_floor)
        guide = np.log((live + fl) / (ref + fl))
        ir_sum, rr_sum = same_surface_means([ir, rr], guide, s.albedo_radius_px,
                                             s.local_gain_tolerance)
        return (ir_sum / (rr_sum + fl * fl)).astype(np.float32)

    @staticmethod
    def _shiftable(sh: np.ndarray, score: np.ndarray, r: int, base: float):
        """Shiftable windows: each pixel takes the shift of the best-scoring window among those
        centred within ±r px that still contain it. Near a depth edge the window that lies on
        one surface wins, so edges stay where they are instead of dissolving into no data.

        ``base`` (px) is the lowest shift the search can return (a constant of the matcher, the
        search's first shift less the sub-pixel climb's reach): the shifts carried are rounded
        on a grid that starts there. Not the image's own lowest shift, which would make every
        pixel's rounding depend on what the rest of the image holds (another projector lighting
        one corner would move depth everywhere by a count).

        One grey dilation on a float32 key that orders by score (11 bits, 1/1024) and carries the
        shift in its low 13 bits (1/64 px over 128 px): 24 bits, exact in float32. Compiled
        (:func:`sim.matcher_loops.shiftable_windows`: one pass instead of a dozen NumPy ones, the
        same bits)."""
        from sim.matcher_loops import shiftable_windows
        sh = np.ascontiguousarray(sh, dtype=np.float32)
        score = np.ascontiguousarray(score, dtype=np.float32)
        key, rowmax = np.empty_like(sh), np.empty_like(sh)
        out_sh, out_score = np.empty_like(sh), np.empty_like(sh)
        shiftable_windows(sh, score, int(r), float(base), key, rowmax, out_sh, out_score)
        return out_sh, out_score

    def _to_ir_grid(self, sh: np.ndarray) -> np.ndarray:
        """Resample a pinhole-grid shift map (float32) at each IR pixel's pinhole position:
        bilinear where its four neighbours all have data and agree (the bilinear value is
        within 0.25 px of the nearest one), the nearest value across depth edges, so no
        flying pixels appear between surfaces. Without rectification the grids are one: ``sh``
        as it is."""
        from sim.matcher_loops import known_shifts, pick_resampled
        if self._back is None:
            return sh
        mx, my = self._back
        sh = np.ascontiguousarray(sh, dtype=np.float32)
        filled, known = np.empty_like(sh), np.empty_like(sh)
        known_shifts(sh, filled, known)
        lin = cv2.remap(filled, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        cover = cv2.remap(known, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        near = cv2.remap(sh, mx, my, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=np.nan)
        out = np.empty_like(lin)
        pick_resampled(lin, near, cover, out)
        return out

    def disparity(self, ir: np.ndarray) -> np.ndarray:
        """Disparity d (H, W) float64 in px, IR-aligned; NaN where there is no data."""
        return self.d_ref + self._ir_grid_shift(ir).astype(np.float64)

    def raw(self, ir: np.ndarray) -> np.ndarray:
        """11-bit raw depth (H, W) uint16 aligned with the IR image (no (5, 4) offset yet):
        ``depth.raw_from_disparity(self.disparity(ir))``, compiled
        (:func:`sim.matcher_loops.raw_codes`, the same bits)."""
        from sim.matcher_loops import raw_codes
        sh = self._ir_grid_shift(ir)
        lo, hi = self._output_codes
        out = np.empty(sh.shape, np.uint16)
        raw_codes(np.ascontiguousarray(sh, dtype=np.float32), float(self.d_ref), float(self.depth.doff),
                  float(lo), float(hi), RAW_INVALID, out)
        return out


__all__ = ["MatcherSettings", "PS1080Matcher", "RAW_INVALID"]
