"""The matcher's integer search: OpenCV's block matcher (``cv2.StereoBM``, as
:class:`sim.matching.PS1080Matcher` sets it up) computed again, compiled, to the same integer
shifts.

What OpenCV's matcher computes for the matcher's settings (prefilter ``XSOBEL`` with cap 31, no
texture or uniqueness test, no speckle filter, no left-right check): both images prefiltered
(:func:`sim.matcher_loops.xsobel_prefilter`), for each pixel of its valid region and each shift
d of the search the sum of absolute differences over the window, the least sum (a tie to the
larger shift), and a sub-pixel step in 1/16 px that the matcher rounds back to whole pixels. All
of it integer arithmetic, so a loop that sums in another order gets the same shifts: the
compiled search (:func:`sim.matcher_loops.block_search_rows`) gives, for every pixel, the shift
``(disp + 8) // 16`` of OpenCV's ``disp`` and the same region searched
(``tests/sim/test_block_search.py`` compares the two on rendered frames, boxes and noise).

Why not OpenCV's own: on the bench's board frame it is a fifth of the depth stage, and on two
cores it ran 1.3 × as fast as on one. Here the reference is prefiltered once per matcher
(OpenCV filters both images each call), only the image's own columns are searched (OpenCV
searches the columns the matcher pads the image with too), the rounding is decided without the
sub-pixel division, and the rows are split among the cores as the other compiled steps'
(:func:`calib.parallel.in_row_bands`).
"""
from __future__ import annotations

import cv2
import numpy as np

from calib.errors import ArgumentError
from calib.parallel import in_row_bands

__all__ = ["PREFILTER_CAP", "differences_from_opencv", "integer_shifts", "opencv_block_matcher", "opencv_shifts",
           "padding", "prefiltered", "supported"]

#: OpenCV's ``preFilterCap`` as the matcher sets it.
PREFILTER_CAP = 31
#: Rows a band of the search gets at least: each band sums its first window's rows afresh.
MIN_ROWS_PER_BAND = 64


def padding(min_shift: int, search_px: int, window_px: int) -> tuple[int, int]:
    """The columns (left, right) an image is padded with so that every window of its own columns
    lies inside the image and the reference at every shift ``min_shift`` … ``min_shift`` +
    ``search_px`` − 1 (the columns :func:`integer_shifts` takes), with a window to spare."""
    max_shift = min_shift + search_px - 1
    return max(max_shift, 0) + window_px, max(-min_shift, 0) + window_px


def opencv_block_matcher(min_shift: int, search_px: int, window_px: int):
    """OpenCV's block matcher as the matcher sets it up (the definition the compiled search
    reproduces): ``search_px`` shifts from ``min_shift``, a ``window_px`` window, the XSOBEL
    prefilter with cap :data:`PREFILTER_CAP`, no texture, uniqueness, speckle or left-right test.
    ``compute`` keeps its work buffers in the object: one per thread."""
    bm = cv2.StereoBM_create(numDisparities=search_px, blockSize=window_px)
    bm.setMinDisparity(min_shift)
    bm.setPreFilterType(cv2.STEREO_BM_PREFILTER_XSOBEL)
    bm.setPreFilterCap(PREFILTER_CAP)
    bm.setTextureThreshold(0)
    bm.setUniquenessRatio(0)
    bm.setSpeckleWindowSize(0)
    bm.setDisp12MaxDiff(-1)
    return bm


def opencv_shifts(bm, live_u8: np.ndarray, ref_u8: np.ndarray, min_shift: int) -> tuple[np.ndarray, np.ndarray]:
    """OpenCV's matcher ``bm``'s shifts (H, W) int32 rounded to whole pixels as the matcher rounds
    them (0 where not searched), and where it searched (H, W) bool."""
    disp = bm.compute(live_u8, np.ascontiguousarray(ref_u8))
    searched = disp >= min_shift * 16
    return np.where(searched, (disp + 8) // 16, 0).astype(np.int32), searched


def differences_from_opencv(rng: np.random.Generator) -> int:
    """How many pixels' shifts or searched flags of the compiled search differ from OpenCV's, on a
    small random image made to match (``kinectnet doctor``: an OpenCV that matches another way is
    named there)."""
    min_shift, search_px, window_px, width = -4, 16, 9, 48
    pl, pr = padding(min_shift, search_px, window_px)
    ref = rng.integers(0, 256, (32, pl + width + pr), dtype=np.uint8)
    live = np.clip(np.roll(ref, 5, axis=1) + rng.integers(-8, 9, ref.shape), 0, 255).astype(np.uint8)
    bm = opencv_block_matcher(min_shift, search_px, window_px)
    want, want_searched = (a[:, pl:pl + width] for a in opencv_shifts(bm, live, ref, min_shift))
    k0, searched = integer_shifts(live, prefiltered(ref), min_shift, search_px, window_px, (pl, pl + width))
    return int(np.count_nonzero(k0 != want) + np.count_nonzero(searched != want_searched))


def supported(window_px: int, search_px: int) -> bool:
    """Whether the compiled search covers a window of ``window_px`` and ``search_px`` shifts: a
    window's sum (at most window² · 2 · cap) and the shift's index in int16."""
    return 1 <= search_px < 2 ** 15 and window_px % 2 == 1 and window_px ** 2 * 2 * PREFILTER_CAP < 2 ** 15


def prefiltered(img_u8: np.ndarray) -> np.ndarray:
    """OpenCV's XSOBEL prefilter of an 8-bit image (H, W), (H, W) uint8."""
    from sim.matcher_loops import xsobel_prefilter
    src = np.ascontiguousarray(img_u8, dtype=np.uint8)
    out = np.empty(src.shape, np.uint8)
    xsobel_prefilter(src, PREFILTER_CAP, out)
    return out


def integer_shifts(live_u8: np.ndarray, ref_pf: np.ndarray, min_shift: int, search_px: int, window_px: int,
                   cols: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """The integer shift of each pixel of columns ``cols`` of ``live_u8``, as OpenCV's block
    matcher rounds it, and where it searched.

    Parameters
    ----------
    live_u8 : ndarray (H, W) uint8
        The live image as the block matcher reads it (padded with the columns its search
        reaches past the image).
    ref_pf : ndarray (H, W) uint8
        The reference of the same rows and columns, :func:`prefiltered`.
    min_shift, search_px, window_px : int
        OpenCV's ``minDisparity``, ``numDisparities`` and ``blockSize``.
    cols : (int, int)
        The columns x0 … x1 of ``live_u8`` wanted (the image inside its padding).

    Returns
    -------
    k0 : ndarray (H, x1 − x0) int32
        The shift (px) where searched, 0 elsewhere.
    searched : ndarray (H, x1 − x0) bool
        OpenCV's valid region: windows inside the image, and inside the reference at every
        shift of the search.
    """
    from sim.matcher_loops import block_search_rows
    h, w = live_u8.shape
    x0, x1 = cols
    r = window_px // 2
    max_shift = min_shift + search_px - 1
    # OpenCV's valid region (getValidDisparityROI), within the columns wanted
    vx0, vx1 = max(max_shift + r, x0), min(min(w, w - min_shift) - r, x1)
    vy0, vy1 = r, h - r
    k0 = np.zeros((h, x1 - x0), np.int32)
    searched = np.zeros((h, x1 - x0), bool)
    if vx1 <= vx0 or vy1 <= vy0 or window_px >= min(h, w):
        return k0, searched
    if vx0 < r + max(max_shift, 0) or vx1 > w - r + min(min_shift, 0):
        # there OpenCV repeats the images' edge columns in the window: not what is computed here
        raise ArgumentError(f"block search: columns {x0}…{x1} of a {w}-column image need windows beyond its edges "
                            f"at shifts {min_shift}…{max_shift} (window {window_px} px); expected columns within "
                            f"{r + max(max_shift, 0)}…{w - r + min(min_shift, 0)}: pad the image")
    live_pf = prefiltered(live_u8)
    part = k0[:, vx0 - x0:vx1 - x0]
    found = np.empty((h, vx1 - vx0), np.int32)

    def band(y0, y1):
        y0, y1 = max(y0, vy0), min(y1, vy1)
        if y1 > y0:
            block_search_rows(live_pf, ref_pf, int(min_shift), int(search_px), int(window_px), int(vx0), int(vx1),
                              int(y0), int(y1), found)

    in_row_bands(band, np.r_[np.zeros(vy0), np.ones(vy1 - vy0), np.zeros(h - vy1)], MIN_ROWS_PER_BAND)
    part[vy0:vy1] = found[vy0:vy1]
    searched[vy0:vy1, vx0 - x0:vx1 - x0] = True
    return k0, searched
