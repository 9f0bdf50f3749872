"""The matcher's sub-pixel step, compiled: the exact window ZNCC at the integer search's shift and
its neighbours, and the Gaussian peak fit (:meth:`sim.matching.PS1080Matcher._match_kernel`).

Each wanted pixel's 9 × 9 window is correlated with the reference at shifts k0 − 1 … k0 + 1, and
a pixel whose peak is not at k0 (≈ 1 in 5: the block matcher's SAD optimum beside the ZNCC peak)
at the one shift beyond, k0 ± 2, to climb a step. Neighbouring wanted pixels of a row share
their window columns: a group's column sums over the window's rows — of the live image, its
square, and its product with the reference at each shift from the group's least k0 − 1 to its
largest + 1 — are made once (for the 9 × 9 window each sum's nine rows in registers, one pass;
other windows three rows at a time), and each pixel's window sums are the column sums it
covers, from contiguous rows that Numba vectorises. A group is a segment of equal k0 (most
of any surface; 426 px on average, weighted by pixels, on the bench's board frame), joined to the
next where their shifts lie within two px and that makes fewer column sums (a floor at a grazing
angle, where k0 flips between two values every few pixels), and taking in a few strays of other
shifts between its pixels (where nothing matches: the search's noise). A shift a pixel needs that
its group's sums do not hold (a stray's, a climb beyond the group's) is summed from its own window
in the same order: the same bits as from column sums, whichever pixels share them. The rows are
split among the cores by their wanted pixels (:func:`calib.parallel.in_row_bands`). The sums are
float32 (the images in units of the reference's mean, as before: 81 terms of order one), the
correlation and the peak fit float64, the fit's logarithm the kernel's own arithmetic
(:func:`sim.matcher_loops.log_in_place`: a C library call per value was a third of the step). No
fast-math: every machine computes the same bits, whatever its vector width. A pixel's result does
not depend on which other pixels are correlated.

Why not Dr.Jit, as the renderer and the kernel this replaces: its pool's worker thread busy-waits
20 ms after each kernel (nanothread's ``NANOTHREAD_MAX_IDLE_MS``), and on two cores that wait took
the second core from the block matcher and the other OpenCV steps after the kernel (the block
matcher 5.1 ms after a pause, 9.1 ms right after a kernel). These threads sleep on a condition.
On the bench's board frame the step is 10.4 → 5.6 ms on 2 cores, and the depth stage 48 → 36 ms.
"""
from __future__ import annotations

import numpy as np

from calib.parallel import in_row_bands

__all__ = ["reference_window_moments", "subpixel_peaks"]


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
                   want: np.ndarray, pad: int, floor2: float, shift_range: tuple[int, int],
                   others: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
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
    others : (shift, score), optional
        (H, W) float32 each: what the pixels not wanted get (a previous pass's peaks), instead of
        NaN and −1. The kernel writes every wanted pixel and no other, so this is
        ``np.where(want, result, others)`` without the two passes over the image.

    Returns
    -------
    (shift, score) : ndarray (H, W) float32 each
        The shift (px; NaN where not wanted) and the ZNCC at the peak (−1 where there is no peak,
        or not wanted).
    """
    h, w = k0.shape
    if others is None:
        sh = np.full((h, w), np.nan, np.float32)
        score = np.full((h, w), -1.0, np.float32)
    else:
        sh, score = (np.array(a, dtype=np.float32, order="C", copy=True) for a in others)
    # imported here: Numba loads (and on a machine's first use compiles) the loops then
    from sim.matcher_loops import correlate_rows as kernel
    mean_r, var_r = moments
    k0 = np.ascontiguousarray(k0, dtype=np.int32)
    want = np.ascontiguousarray(want, dtype=np.bool_)
    in_row_bands(lambda y0, y1: kernel(L, R, mean_r, var_r, k0, want, int(pad), float(floor2), int(shift_range[0]),
                                   int(shift_range[1]), sh, score, y0, y1),
                 np.count_nonzero(want, axis=1))
    return sh, score
