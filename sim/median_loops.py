"""The 5 × 5 median, compiled: :func:`median_5x5` is ``cv2.medianBlur(img, 5)`` of a float32 image
(the matcher's local-gain guide, :func:`sim.matching._local_gain`) at ≈ 0.35 × its time on one
core, and on several. A median selects one of the window's values, so a correct selector gives
OpenCV's bits whatever its order of comparisons (no NaN reaches it).

Per row of the output, each column of 5 is sorted once and read by the 5 windows that hold it; a
window then merges its sorted columns into its 13th value (142 min or max a pixel, over 16 lanes
where the host has them; OpenCV compares each window's 25 values afresh, over 8). The comparators are
:mod:`sim.median_network`'s, which builds and proves them (the 0-1 principle) and writes the two
bodies between the marks below: edit them there, not here (``tests/sim/test_median.py`` compares).
"""
import cv2
import numpy as np

from calib.parallel import in_row_bands
from sim.compiled import loop

__all__ = ["median_5x5", "median_5x5_rows"]

#: The fewest rows a band of the median's work gets (:func:`calib.parallel.in_row_bands`).
MIN_ROWS_PER_BAND = 32


@loop
def median_5x5_rows(p, out, cols, y0, y1):
    """Rows y0 … y1 − 1 of the 5 × 5 median of the image whose border-padded version is ``p``
    (H + 4, W + 4) float32 into ``out`` (H, W) float32; ``cols`` (5, W + 4) float32 scratch: a
    row's columns, each sorted. One scratch per thread."""
    w = out.shape[1]
    for y in range(y0, y1):
        r0, r1, r2, r3, r4 = p[y], p[y + 1], p[y + 2], p[y + 3], p[y + 4]
        for x in range(w + 4):
            v0, v1, v2, v3, v4 = r0[x], r1[x], r2[x], r3[x], r4[x]
            # generated: column sort
            v0, v1 = (v0, v1) if v0 < v1 else (v1, v0)
            v3, v4 = (v3, v4) if v3 < v4 else (v4, v3)
            v2, v4 = (v2, v4) if v2 < v4 else (v4, v2)
            v2, v3 = (v2, v3) if v2 < v3 else (v3, v2)
            v0, v3 = (v0, v3) if v0 < v3 else (v3, v0)
            v0, v2 = (v0, v2) if v0 < v2 else (v2, v0)
            v1, v4 = (v1, v4) if v1 < v4 else (v4, v1)
            v1, v3 = (v1, v3) if v1 < v3 else (v3, v1)
            v1, v2 = (v1, v2) if v1 < v2 else (v2, v1)
            # end generated
            cols[0, x], cols[1, x], cols[2, x], cols[3, x], cols[4, x] = v0, v1, v2, v3, v4
        o = out[y]
        for x in range(w):
            A0, A1, A2, A3, A4 = cols[0, x], cols[1, x], cols[2, x], cols[3, x], cols[4, x]
            B0, B1, B2, B3, B4 = cols[0, x + 1], cols[1, x + 1], cols[2, x + 1], cols[3, x + 1], cols[4, x + 1]
            C0, C1, C2, C3, C4 = cols[0, x + 2], cols[1, x + 2], cols[2, x + 2], cols[3, x + 2], cols[4, x + 2]
            D0, D1, D2, D3, D4 = cols[0, x + 3], cols[1, x + 3], cols[2, x + 3], cols[3, x + 3], cols[4, x + 3]
            E0, E1, E2, E3, E4 = cols[0, x + 4], cols[1, x + 4], cols[2, x + 4], cols[3, x + 4], cols[4, x + 4]
            # generated: a pixel's median
            A0, B0 = (A0, B0) if A0 < B0 else (B0, A0)
            A4, B4 = (A4, B4) if A4 < B4 else (B4, A4)
            A4, B0 = (A4, B0) if A4 < B0 else (B0, A4)
            A2, B2 = (A2, B2) if A2 < B2 else (B2, A2)
            A2, A4 = (A2, A4) if A2 < A4 else (A4, A2)
            B2, B0 = (B2, B0) if B2 < B0 else (B0, B2)
            A1, B1 = (A1, B1) if A1 < B1 else (B1, A1)
            A3, B3 = (A3, B3) if A3 < B3 else (B3, A3)
            A3, B1 = (A3, B1) if A3 < B1 else (B1, A3)
            A1, A2 = (A1, A2) if A1 < A2 else (A2, A1)
            A3, A4 = (A3, A4) if A3 < A4 else (A4, A3)
            B1, B2 = (B1, B2) if B1 < B2 else (B2, B1)
            B3, B0 = (B3, B0) if B3 < B0 else (B0, B3)
            C0, D0 = (C0, D0) if C0 < D0 else (D0, C0)
            C4, D4 = (C4, D4) if C4 < D4 else (D4, C4)
            C4, D0 = (C4, D0) if C4 < D0 else (D0, C4)
            C2, D2 = (C2, D2) if C2 < D2 else (D2, C2)
            C2, C4 = (C2, C4) if C2 < C4 else (C4, C2)
            D2, D0 = (D2, D0) if D2 < D0 else (D0, D2)
            C1, D1 = (C1, D1) if C1 < D1 else (D1, C1)
            C3, D3 = (C3, D3) if C3 < D3 else (D3, C3)
            C3, D1 = (C3, D1) if C3 < D1 else (D1, C3)
            C1, C2 = (C1, C2) if C1 < C2 else (C2, C1)
            C3, C4 = (C3, C4) if C3 < C4 else (C4, C3)
            D1, D2 = (D1, D2) if D1 < D2 else (D2, D1)
            D3, D0 = (D3, D0) if D3 < D0 else (D0, D3)
            A0, E0 = (A0, E0) if A0 < E0 else (E0, A0)
            B0, E0 = (B0, E0) if B0 < E0 else (E0, B0)
            A4, E4 = (A4, E4) if A4 < E4 else (E4, A4)
            A4, B0 = (A4, B0) if A4 < B0 else (B0, A4)
            E4, E0 = (E4, E0) if E4 < E0 else (E0, E4)
            A2, E2 = (A2, E2) if A2 < E2 else (E2, A2)
            B2, E2 = (B2, E2) if B2 < E2 else (E2, B2)
            A2, A4 = (A2, A4) if A2 < A4 else (A4, A2)
            B2, B0 = (B2, B0) if B2 < B0 else (B0, B2)
            E2, E4 = (E2, E4) if E2 < E4 else (E4, E2)
            A1, E1 = (A1, E1) if A1 < E1 else (E1, A1)
            B4, E1 = (B4, E1) if B4 < E1 else (E1, B4)
            B1, B4 = (B1, B4) if B1 < B4 else (B4, B1)
            A3, E3 = (A3, E3) if A3 < E3 else (E3, A3)
            B3, E3 = (B3, E3) if B3 < E3 else (E3, B3)
            A3, B1 = (A3, B1) if A3 < B1 else (B1, A3)
            B3, B4 = (B3, B4) if B3 < B4 else (B4, B3)
            E3, E1 = (E3, E1) if E3 < E1 else (E1, E3)
            A1, A2 = (A1, A2) if A1 < A2 else (A2, A1)
            A3, A4 = (A3, A4) if A3 < A4 else (A4, A3)
            B1, B2 = (B1, B2) if B1 < B2 else (B2, B1)
            B3, B0 = (B3, B0) if B3 < B0 else (B0, B3)
            B4, E2 = (B4, E2) if B4 < E2 else (E2, B4)
            E3, E4 = (E3, E4) if E3 < E4 else (E4, E3)
            E1 = E1 if E1 < E0 else E0
            C0 = C0 if A0 < C0 else A0
            B0 = B0 if B0 < D0 else D0
            C0 = C0 if B0 < C0 else B0
            C4 = C4 if A4 < C4 else A4
            E4 = E4 if E4 < C4 else C4
            E4 = E4 if E4 < C0 else C0
            C2 = C2 if A2 < C2 else A2
            E2 = E2 if E2 < C2 else C2
            B2 = B2 if B2 < D2 else D2
            E2 = E2 if B2 < E2 else B2
            E4 = E4 if E2 < E4 else E2
            C1 = C1 if A1 < C1 else A1
            B4 = B4 if B4 < D4 else D4
            C1 = C1 if B4 < C1 else B4
            D1 = D1 if B1 < D1 else B1
            E1 = E1 if E1 < D1 else D1
            E1 = E1 if E1 < C1 else C1
            C3 = C3 if A3 < C3 else A3
            E3 = E3 if E3 < C3 else C3
            B3 = B3 if B3 < D3 else D3
            E3 = E3 if B3 < E3 else B3
            E3 = E3 if E3 < E1 else E1
            E4 = E4 if E3 < E4 else E3
            m = E4
            # end generated
            o[x] = m


def median_5x5(img: np.ndarray) -> np.ndarray:
    """``cv2.medianBlur(img, 5)`` of a float32 image, the same bits: the 5 × 5 median with the
    image's edge replicated.

    Parameters
    ----------
    img : ndarray (H, W) float32, no NaN

    Returns
    -------
    ndarray (H, W) float32
    """
    img = np.ascontiguousarray(img, dtype=np.float32)
    h, w = img.shape
    p = cv2.copyMakeBorder(img, 2, 2, 2, 2, cv2.BORDER_REPLICATE)
    out = np.empty((h, w), np.float32)
    in_row_bands(lambda y0, y1: median_5x5_rows(p, out, np.empty((5, w + 4), np.float32), y0, y1), np.ones(h),
                 MIN_ROWS_PER_BAND)
    return out
