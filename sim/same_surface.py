"""The matcher's joint (cross) box filter, compiled: the mean of images over the pixels of a
window that lie on the centre's surface.

:func:`same_surface_means` runs on every projector-on frame: the local gain of the live image (a
5 × 5 window) and of each albedo box, and the reflectance estimate of the albedo pass (7 × 7, two
images). As 25 or 49 whole-image OpenCV passes per image (a shifted difference, a compare, a
masked add each) it was ≈ 8 ms of a 55 ms depth frame, bound by the passes' memory traffic. One
compiled pass over the rows (Numba, no fast-math) reads each window from the cache, ≈ 3.5 ×
faster on 2 cores, and gives the same bits: each pixel's sums are the same float32 additions in
the same order (taps row by row, columns inner), a tap off the surface adds nothing (+0.0 leaves a
sum that starts at +0.0 as it is), and the mean is the same float32 division. LLVM vectorises the
loop across a row's pixels, never across a pixel's sum, so the host's vector width changes nothing.

At the radii the matcher runs at (:data:`UNROLLED_RADII`) the loop is written out tap by tap
(:mod:`sim.same_surface_loops`, from :func:`unrolled_loop_source`): a pixel's sum and count stay
in registers over the window instead of in arrays passed over three times a tap, the same
additions in the same order, ≈ 3 × (radius 2) and 2 × (radius 3) faster on the bench's frame.

The rows are split among the cores (:func:`calib.parallel.in_row_bands`: the kernel releases
Python's lock); a row's result does not depend on which thread makes it. The loops
(:func:`sim.matcher_loops.same_surface_rows`, :mod:`sim.same_surface_loops`) are compiled on
their first use on a machine (seconds) and then read from Numba's cache.
"""
from __future__ import annotations

import cv2
import numpy as np

from calib.errors import ArgumentError
from calib.parallel import in_row_bands

__all__ = ["UNROLLED_RADII", "same_surface_means", "unrolled_loop_source"]

#: The fewest rows a band of the filter's work gets (:func:`calib.parallel.in_row_bands`): an image
#: of fewer than twice as many (an albedo box of a few rows) is filtered on the calling thread
#: alone, which costs less than handing half of it to another.
MIN_ROWS_PER_BAND = 32


#: The radii whose loops are written out tap by tap (:mod:`sim.same_surface_loops`): the matcher's
#: local gain (2) and reflectance estimate (3).
UNROLLED_RADII = (2, 3)


def same_surface_means(values, guide: np.ndarray, radius: int, tolerance: float) -> list[np.ndarray]:
    """Mean of each of ``values`` over the (2·radius + 1)² window of the pixels whose ``guide``
    is within ``tolerance`` of the centre's (the same surface): a cross (joint) filter with a
    box kernel, the image's edge replicated.

    Parameters
    ----------
    values : sequence of ndarray (H, W) float32
    guide : ndarray (H, W) float32
        What tells the surfaces apart (the matcher's: a log brightness, so ``tolerance`` is a
        ratio's log).
    radius : int
        Window half-side (px).
    tolerance : float
        A neighbour is on the centre's surface where ``|guide − guide_centre| < tolerance``.

    Returns
    -------
    list of ndarray (H, W) float32
        One mean image per value (NaN only where the guide is NaN at the centre).
    """
    guide = np.ascontiguousarray(guide, dtype=np.float32)
    h, w = guide.shape
    for i, v in enumerate(values):
        if v.shape != guide.shape:
            raise ArgumentError(f"same_surface_means: value {i} is {v.shape}, expected the guide's {guide.shape}")
    r = int(radius)
    pg = cv2.copyMakeBorder(guide, r, r, r, r, cv2.BORDER_REPLICATE)
    padded = [cv2.copyMakeBorder(np.ascontiguousarray(v, dtype=np.float32), r, r, r, r, cv2.BORDER_REPLICATE)
              for v in values]
    out = np.empty((len(values), h, w), np.float32)
    tol = np.float32(tolerance)
    # imported here: Numba loads (and on a machine's first use compiles) the loops then
    if r in UNROLLED_RADII:
        from sim import same_surface_loops
        unrolled = getattr(same_surface_loops, f"same_surface_rows_r{r}")

        def band(y0, y1):
            for pv, o in zip(padded, out):
                unrolled(pg, pv, tol, o, y0, y1)
    else:
        from sim.matcher_loops import same_surface_rows
        pv = np.stack(padded)           # the generic loop reads the values as one array

        def band(y0, y1):
            same_surface_rows(pg, pv, r, tol, out, y0, y1)
    in_row_bands(band, np.ones(h), MIN_ROWS_PER_BAND)
    return list(out)


def unrolled_loop_source(radius: int) -> str:
    """The source of :mod:`sim.same_surface_loops`' loop for ``radius``: one value image, every
    tap of the (2r + 1)² window written out in the generic loop's order (rows, then columns), so
    that a pixel's sum and count stay in registers over the taps and the loop over a row's pixels
    vectorises (the generic loop keeps them in arrays and passes over the row three times a
    tap). The same float32 additions in the same order: the same bits."""
    r = int(radius)
    k = 2 * r + 1
    q = '"' * 3
    lines = ["@loop", f"def same_surface_rows_r{r}(pg, pv, tol, out, y0, y1):",
             f"    {q}:func:`sim.matcher_loops.same_surface_rows` at radius {r} of one value: ``pg``, ``pv``",
             f"    (H + {2 * r}, W + {2 * r}) the guide and the value padded by {r}, ``out`` (H, W) its means.{q}",
             "    w = out.shape[1]",
             "    zero, one = np.float32(0.0), np.float32(1.0)",
             "    for y in range(y0, y1):"]
    lines += [f"        g{dy}, p{dy} = pg[y + {dy}], pv[y + {dy}]" for dy in range(k)]
    lines += [f"        c, o = pg[y + {r}, {r}:], out[y]",
              "        for x in range(w):",
              "            cx = c[x]",
              "            n = zero",
              "            d = zero"]
    for dy in range(k):
        for dx in range(k):
            lines += [f"            s = abs(g{dy}[x + {dx}] - cx) < tol",
                      "            d += one if s else zero",
                      f"            n += p{dy}[x + {dx}] if s else zero"]
    lines.append("            o[x] = n / d")
    return "\n".join(lines) + "\n"
