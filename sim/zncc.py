"""The matcher's sub-pixel step, compiled: the exact window ZNCC at the integer search's shift and
its neighbours, and the Gaussian peak fit (:meth:`sim.matching.PS1080Matcher._match_kernel`).

Each wanted pixel's 9 × 9 window is correlated with the reference at shifts k0 − 2 … k0 + 2. The
pixels of a row that are wanted and share k0 (a segment: most of any surface; 426 px on average,
weighted by pixels, on the bench's board frame) share their window columns: the segment's column
sums over the window's rows — of the live image, its square, and its product with the reference
at each of the five shifts — are made once, three rows at a time, and each pixel's window sums are
the nine column sums it covers: ≈ 125 multiply-adds a pixel instead of 567, from contiguous rows
that Numba vectorises. The rows are split among the cores by their wanted pixels
(:func:`calib.parallel.in_row_bands`). The sums are float32 (the images in units of the
reference's mean, as before: 81 terms of order one), the correlation and the peak fit float64, the
fit's logarithm the kernel's own arithmetic (:func:`_log_kernel`: a C library call per value was a
third of the step). No fast-math: every machine computes the same bits, whatever its vector width.
A pixel's result does not depend on which other pixels are correlated.

Why not Dr.Jit, as the renderer and the kernel this replaces: its pool's worker thread busy-waits
20 ms after each kernel (nanothread's ``NANOTHREAD_MAX_IDLE_MS``), and on two cores that wait took
the second core from the block matcher and the other OpenCV steps after the kernel (the block
matcher 5.1 ms after a pause, 9.1 ms right after a kernel). These threads sleep on a condition.
On the bench's board frame the step is 10.4 → 5.6 ms on 2 cores, and the depth stage 48 → 36 ms.
"""
from __future__ import annotations

import numpy as np

from calib.parallel import in_row_bands

__all__ = ["SHIFT_OFFSETS", "reference_window_moments", "subpixel_peaks"]

#: The shifts correlated around the integer search's, px: the peak's neighbours, and one more on
#: each side for the climb where the block matcher's SAD optimum sits beside the ZNCC peak.
SHIFT_OFFSETS = (-2, -1, 0, 1, 2)

_KERNEL = None
_LOG = None


def _log_kernel():
    """log(x) of a float64 array in place, x > 0 finite: the exponent taken off the bits and the
    mantissa's log from its series — plain arithmetic that LLVM vectorises (a call to the C
    library's ``log`` per value was a third of the sub-pixel step), the same bits on every machine.
    Relative error below 1e-12."""
    global _LOG
    if _LOG is None:
        import numba

        @numba.njit(nogil=True, cache=True, fastmath=False, error_model="numpy", boundscheck=False, inline="always")
        def log_in_place(x):
            bits = x.view(np.int64)
            ln2 = 0.6931471805599453
            for i in range(x.size):
                b = bits[i]
                e = ((b >> 52) & 0x7FF) - 1023
                m_bits = (b & 0x000FFFFFFFFFFFFF) | 0x3FF0000000000000
                bits[i] = m_bits
                mant = x[i]                       # in [1, 2)
                big = mant > 1.4142135623730951   # to [√½, √2): the series' z within ±0.172
                mant = mant * 0.5 if big else mant
                ef = float(e + 1) if big else float(e)
                z = (mant - 1.0) / (mant + 1.0)
                z2 = z * z
                s = 1.0 + z2 * (1.0 / 3 + z2 * (1.0 / 5 + z2 * (1.0 / 7 + z2 * (1.0 / 9 + z2 * (
                    1.0 / 11 + z2 * (1.0 / 13 + z2 * (1.0 / 15)))))))
                x[i] = ef * ln2 + 2.0 * z * s
        _LOG = log_in_place
    return _LOG


def _kernel():
    """The compiled row kernel (compiled on first use, then from Numba's cache on disk)."""
    global _KERNEL
    if _KERNEL is None:
        import numba

        _log_in_place = _log_kernel()

        @numba.njit(nogil=True, cache=True, fastmath=False, error_model="numpy", boundscheck=False)
        def rows(L, R, mean_r, var_r, k0, want, P, floor2, min_shift, max_shift, out_sh, out_score, y0, y1):
            h, w = k0.shape
            k = L.shape[0] - h + 1
            n = np.float32(k * k)
            f32 = np.float32
            fl2 = f32(floor2)
            ncol_max = w + k - 1
            col = np.empty((7, ncol_max), f32)       # Σ l, Σ l², Σ l·r at the five shifts
            win = np.empty((7, w), f32)
            c = np.empty((5, w), np.float64)
            ratio = np.empty((2, w), np.float64)
            step = np.empty(w, np.float64)
            peak = np.empty(w, np.float64)
            for y in range(y0, y1):
                x = 0
                while x < w:
                    if not want[y, x]:
                        x += 1
                        continue
                    kk = k0[y, x]
                    xb = x + 1
                    while xb < w and want[y, xb] and k0[y, xb] == kk:
                        xb += 1
                    m = xb - x
                    ncol = m + k - 1
                    col[:, :ncol] = 0.0
                    # the window's rows three at a time (each sum still adds them in order): a
                    # column's sums are read and written a third as often
                    for dy in range(0, k - k % 3, 3):
                        l0, l1, l2 = L[y + dy, x:x + ncol], L[y + dy + 1, x:x + ncol], L[y + dy + 2, x:x + ncol]
                        c_l, c_ll = col[0], col[1]
                        for j in range(ncol):
                            a, b = c_l[j], c_ll[j]
                            a += l0[j]
                            b += l0[j] * l0[j]
                            a += l1[j]
                            b += l1[j] * l1[j]
                            a += l2[j]
                            b += l2[j] * l2[j]
                            c_l[j], c_ll[j] = a, b
                        for oi in range(5):
                            # live column x + j against the reference column x + j + P − (kk + o)
                            start = x + P - kk - (oi - 2)
                            r0 = R[y + dy, start:start + ncol]
                            r1 = R[y + dy + 1, start:start + ncol]
                            r2 = R[y + dy + 2, start:start + ncol]
                            acc = col[2 + oi]
                            for j in range(ncol):
                                a = acc[j]
                                a += l0[j] * r0[j]
                                a += l1[j] * r1[j]
                                a += l2[j] * r2[j]
                                acc[j] = a
                    for dy in range(k - k % 3, k):
                        lrow = L[y + dy, x:x + ncol]
                        c_l, c_ll = col[0], col[1]
                        for j in range(ncol):
                            v = lrow[j]
                            c_l[j] += v
                            c_ll[j] += v * v
                        for oi in range(5):
                            start = x + P - kk - (oi - 2)
                            rrow = R[y + dy, start:start + ncol]
                            acc = col[2 + oi]
                            for j in range(ncol):
                                acc[j] += lrow[j] * rrow[j]
                    # each pixel's window: the k column sums it covers
                    win[:, :m] = 0.0
                    for i in range(7):
                        src, dst = col[i], win[i]
                        for dx in range(k):
                            for q in range(m):
                                dst[q] += src[q + dx]
                    wl, wll = win[0], win[1]
                    for oi in range(5):
                        # the reference window of pixel x + q at shift kk + o starts at its column
                        corner = x + P - kk - (oi - 2)
                        mr, vr = mean_r[y, corner:corner + m], var_r[y, corner:corner + m]
                        wlr, co = win[2 + oi], c[oi]
                        for q in range(m):
                            ml = wl[q] / n
                            vl = max(wll[q] / n - ml * ml, f32(0.0)) + fl2
                            co[q] = (np.float64(wlr[q] / n) - np.float64(ml) * np.float64(mr[q])) / np.sqrt(
                                np.float64(vl) * np.float64(vr[q]))
                    # the peak: the middle shift, or one step up or down where a neighbour beats it
                    for q in range(m):
                        up = c[3, q] > c[2, q] and c[3, q] >= c[1, q] and kk < max_shift
                        down = (not up) and c[1, q] > c[2, q] and kk > min_shift
                        lo = 2 if up else (0 if down else 1)
                        cm, c0, cp = max(c[lo, q], 1e-4), max(c[lo + 1, q], 1e-4), max(c[lo + 2, q], 1e-4)
                        step[q] = 1.0 if up else (-1.0 if down else 0.0)
                        peak[q] = c[lo + 1, q] if (c[lo + 1, q] >= c[lo, q] and c[lo + 1, q] >= c[lo + 2, q]) else -1.0
                        ratio[0, q] = cm / c0
                        ratio[1, q] = cp / c0
                    _log_in_place(ratio[0, :m])
                    _log_in_place(ratio[1, :m])
                    # a three-point Gaussian fit: log c is a parabola, its vertex the peak
                    for q in range(m):
                        a, b = ratio[0, q], ratio[1, q]
                        den = a + b
                        delta = 0.5 * (a - b) / den if den < -1e-6 else 0.0
                        out_sh[y, x + q] = kk + step[q] + min(max(delta, -0.5), 0.5)
                        out_score[y, x + q] = peak[q]
                    x = xb

        _KERNEL = rows
    return _KERNEL


def reference_window_moments(ref_padded: np.ndarray, k: int, floor2: float) -> tuple[np.ndarray, np.ndarray]:
    """The mean and the floored variance of the reference's window at every place a window can
    take, once per matcher (the reference never changes).

    Parameters
    ----------
    ref_padded : ndarray (H + k − 1, Wr) float32
        The gained reference padded by k // 2, in units of its mean.
    k : int
        The window's side (px).
    floor2 : float
        The noise floor's square in the same units, added to each variance.

    Returns
    -------
    (mean, var) : ndarray (H, Wr − k + 1) float32 each
        At each window's top-left corner; ``var`` = max(E[r²] − mean², 0) + ``floor2``, from
        float64 sums (integral images).
    """
    r = ref_padded.astype(np.float64)
    h, wm = r.shape[0] - k + 1, r.shape[1] - k + 1

    def window_sums(a):
        s = np.zeros((a.shape[0] + 1, a.shape[1] + 1))
        s[1:, 1:] = a.cumsum(0).cumsum(1)
        return s[k:k + h, k:k + wm] - s[:h, k:k + wm] - s[k:k + h, :wm] + s[:h, :wm]

    n = float(k * k)
    mean = window_sums(r) / n
    var = np.maximum(window_sums(r * r) / n - mean * mean, 0.0) + floor2
    return mean.astype(np.float32), var.astype(np.float32)


def subpixel_peaks(L: np.ndarray, R: np.ndarray, moments: tuple[np.ndarray, np.ndarray], k0: np.ndarray,
                   want: np.ndarray, pad: int, floor2: float,
                   shift_range: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Sub-pixel shift and score of each wanted pixel (see the module docstring).

    Parameters
    ----------
    L : ndarray (H + k − 1, W + k − 1) float32
        The live (gained, pinhole-grid) image padded by k // 2, in units of the reference's mean.
    R : ndarray (H + k − 1, Wr) float32
        The reference likewise; its column c + ``pad`` lies under live column c at shift 0.
    moments : (mean, var)
        :func:`reference_window_moments` of ``R``.
    k0 : ndarray (H, W) int
        The integer search's shift (px).
    want : ndarray (H, W) bool
        The pixels to correlate.
    pad : int
        The reference's extra columns on each side.
    floor2 : float
        The noise floor squared (``R``'s units), added to the live window's variance.
    shift_range : (int, int)
        The search's lowest and highest shift: the climb does not leave it.

    Returns
    -------
    (shift, score) : ndarray (H, W) float32 each
        The shift (px; NaN where not wanted) and the ZNCC at the peak (−1 where there is no peak,
        or not wanted).
    """
    h, w = k0.shape
    sh = np.full((h, w), np.nan, np.float32)
    score = np.full((h, w), -1.0, np.float32)
    kernel = _kernel()
    mean_r, var_r = moments
    k0 = np.ascontiguousarray(k0, dtype=np.int32)
    want = np.ascontiguousarray(want, dtype=np.bool_)
    in_row_bands(lambda y0, y1: kernel(L, R, mean_r, var_r, k0, want, int(pad), float(floor2), int(shift_range[0]),
                                   int(shift_range[1]), sh, score, y0, y1),
                 np.count_nonzero(want, axis=1))
    return sh, score
