"""The matcher's joint box filter (:mod:`sim.same_surface`) at the radii it runs at, its taps written
out: the loops below are :func:`sim.same_surface.unrolled_loop_source`'s, which writes them (edit
it, not them: ``tests/sim/test_same_surface.py`` compares). At radius 2 on the bench's frame
0.36 ms against the generic loop's 1.06 on one core, at 3 (two values, one after the other)
1.5 against 3.1: a pixel's sum and count stay in registers over the window's taps. Module-level
functions, so that Numba's cache on disk finds them again in the next process.
"""
import numpy as np

from sim.compiled import loop

__all__ = ["same_surface_rows_r2", "same_surface_rows_r3"]


@loop
def same_surface_rows_r2(pg, pv, tol, out, y0, y1):
    """:func:`sim.matcher_loops.same_surface_rows` at radius 2 of one value: ``pg``, ``pv``
    (H + 4, W + 4) the guide and the value padded by 2, ``out`` (H, W) its means."""
    w = out.shape[1]
    zero, one = np.float32(0.0), np.float32(1.0)
    for y in range(y0, y1):
        g0, p0 = pg[y + 0], pv[y + 0]
        g1, p1 = pg[y + 1], pv[y + 1]
        g2, p2 = pg[y + 2], pv[y + 2]
        g3, p3 = pg[y + 3], pv[y + 3]
        g4, p4 = pg[y + 4], pv[y + 4]
        c, o = pg[y + 2, 2:], out[y]
        for x in range(w):
            cx = c[x]
            n = zero
            d = zero
            s = abs(g0[x + 0] - cx) < tol
            d += one if s else zero
            n += p0[x + 0] if s else zero
            s = abs(g0[x + 1] - cx) < tol
            d += one if s else zero
            n += p0[x + 1] if s else zero
            s = abs(g0[x + 2] - cx) < tol
            d += one if s else zero
            n += p0[x + 2] if s else zero
            s = abs(g0[x + 3] - cx) < tol
            d += one if s else zero
            n += p0[x + 3] if s else zero
            s = abs(g0[x + 4] - cx) < tol
            d += one if s else zero
            n += p0[x + 4] if s else zero
            s = abs(g1[x + 0] - cx) < tol
            d += one if s else zero
            n += p1[x + 0] if s else zero
            s = abs(g1[x + 1] - cx) < tol
            d += one if s else zero
            n += p1[x + 1] if s else zero
            s = abs(g1[x + 2] - cx) < tol
            d += one if s else zero
            n += p1[x + 2] if s else zero
            s = abs(g1[x + 3] - cx) < tol
            d += one if s else zero
            n += p1[x + 3] if s else zero
            s = abs(g1[x + 4] - cx) < tol
            d += one if s else zero
            n += p1[x + 4] if s else zero
            s = abs(g2[x + 0] - cx) < tol
            d += one if s else zero
            n += p2[x + 0] if s else zero
            s = abs(g2[x + 1] - cx) < tol
            d += one if s else zero
            n += p2[x + 1] if s else zero
            s = abs(g2[x + 2] - cx) < tol
            d += one if s else zero
            n += p2[x + 2] if s else zero
            s = abs(g2[x + 3] - cx) < tol
            d += one if s else zero
            n += p2[x + 3] if s else zero
            s = abs(g2[x + 4] - cx) < tol
            d += one if s else zero
            n += p2[x + 4] if s else zero
            s = abs(g3[x + 0] - cx) < tol
            d += one if s else zero
            n += p3[x + 0] if s else zero
            s = abs(g3[x + 1] - cx) < tol
            d += one if s else zero
            n += p3[x + 1] if s else zero
            s = abs(g3[x + 2] - cx) < tol
            d += one if s else zero
            n += p3[x + 2] if s else zero
            s = abs(g3[x + 3] - cx) < tol
            d += one if s else zero
            n += p3[x + 3] if s else zero
            s = abs(g3[x + 4] - cx) < tol
            d += one if s else zero
            n += p3[x + 4] if s else zero
            s = abs(g4[x + 0] - cx) < tol
            d += one if s else zero
            n += p4[x + 0] if s else zero
            s = abs(g4[x + 1] - cx) < tol
            d += one if s else zero
            n += p4[x + 1] if s else zero
            s = abs(g4[x + 2] - cx) < tol
            d += one if s else zero
            n += p4[x + 2] if s else zero
            s = abs(g4[x + 3] - cx) < tol
            d += one if s else zero
            n += p4[x + 3] if s else zero
            s = abs(g4[x + 4] - cx) < tol
            d += one if s else zero
            n += p4[x + 4] if s else zero
            o[x] = n / d


@loop
def same_surface_rows_r3(pg, pv, tol, out, y0, y1):
    """:func:`sim.matcher_loops.same_surface_rows` at radius 3 of one value: ``pg``, ``pv``
    (H + 6, W + 6) the guide and the value padded by 3, ``out`` (H, W) its means."""
    w = out.shape[1]
    zero, one = np.float32(0.0), np.float32(1.0)
    for y in range(y0, y1):
        g0, p0 = pg[y + 0], pv[y + 0]
        g1, p1 = pg[y + 1], pv[y + 1]
        g2, p2 = pg[y + 2], pv[y + 2]
        g3, p3 = pg[y + 3], pv[y + 3]
        g4, p4 = pg[y + 4], pv[y + 4]
        g5, p5 = pg[y + 5], pv[y + 5]
        g6, p6 = pg[y + 6], pv[y + 6]
        c, o = pg[y + 3, 3:], out[y]
        for x in range(w):
            cx = c[x]
            n = zero
            d = zero
            s = abs(g0[x + 0] - cx) < tol
            d += one if s else zero
            n += p0[x + 0] if s else zero
            s = abs(g0[x + 1] - cx) < tol
            d += one if s else zero
            n += p0[x + 1] if s else zero
            s = abs(g0[x + 2] - cx) < tol
            d += one if s else zero
            n += p0[x + 2] if s else zero
            s = abs(g0[x + 3] - cx) < tol
            d += one if s else zero
            n += p0[x + 3] if s else zero
            s = abs(g0[x + 4] - cx) < tol
            d += one if s else zero
            n += p0[x + 4] if s else zero
            s = abs(g0[x + 5] - cx) < tol
            d += one if s else zero
            n += p0[x + 5] if s else zero
            s = abs(g0[x + 6] - cx) < tol
            d += one if s else zero
            n += p0[x + 6] if s else zero
            s = abs(g1[x + 0] - cx) < tol
            d += one if s else zero
            n += p1[x + 0] if s else zero
            s = abs(g1[x + 1] - cx) < tol
            d += one if s else zero
            n += p1[x + 1] if s else zero
            s = abs(g1[x + 2] - cx) < tol
            d += one if s else zero
            n += p1[x + 2] if s else zero
            s = abs(g1[x + 3] - cx) < tol
            d += one if s else zero
            n += p1[x + 3] if s else zero
            s = abs(g1[x + 4] - cx) < tol
            d += one if s else zero
            n += p1[x + 4] if s else zero
            s = abs(g1[x + 5] - cx) < tol
            d += one if s else zero
            n += p1[x + 5] if s else zero
            s = abs(g1[x + 6] - cx) < tol
            d += one if s else zero
            n += p1[x + 6] if s else zero
            s = abs(g2[x + 0] - cx) < tol
            d += one if s else zero
            n += p2[x + 0] if s else zero
            s = abs(g2[x + 1] - cx) < tol
            d += one if s else zero
            n += p2[x + 1] if s else zero
            s = abs(g2[x + 2] - cx) < tol
            d += one if s else zero
            n += p2[x + 2] if s else zero
            s = abs(g2[x + 3] - cx) < tol
            d += one if s else zero
            n += p2[x + 3] if s else zero
            s = abs(g2[x + 4] - cx) < tol
            d += one if s else zero
            n += p2[x + 4] if s else zero
            s = abs(g2[x + 5] - cx) < tol
            d += one if s else zero
            n += p2[x + 5] if s else zero
            s = abs(g2[x + 6] - cx) < tol
            d += one if s else zero
            n += p2[x + 6] if s else zero
            s = abs(g3[x + 0] - cx) < tol
            d += one if s else zero
            n += p3[x + 0] if s else zero
            s = abs(g3[x + 1] - cx) < tol
            d += one if s else zero
            n += p3[x + 1] if s else zero
            s = abs(g3[x + 2] - cx) < tol
            d += one if s else zero
            n += p3[x + 2] if s else zero
            s = abs(g3[x + 3] - cx) < tol
            d += one if s else zero
            n += p3[x + 3] if s else zero
            s = abs(g3[x + 4] - cx) < tol
            d += one if s else zero
            n += p3[x + 4] if s else zero
            s = abs(g3[x + 5] - cx) < tol
            d += one if s else zero
            n += p3[x + 5] if s else zero
            s = abs(g3[x + 6] - cx) < tol
            d += one if s else zero
            n += p3[x + 6] if s else zero
            s = abs(g4[x + 0] - cx) < tol
            d += one if s else zero
            n += p4[x + 0] if s else zero
            s = abs(g4[x + 1] - cx) < tol
            d += one if s else zero
            n += p4[x + 1] if s else zero
            s = abs(g4[x + 2] - cx) < tol
            d += one if s else zero
            n += p4[x + 2] if s else zero
            s = abs(g4[x + 3] - cx) < tol
            d += one if s else zero
            n += p4[x + 3] if s else zero
            s = abs(g4[x + 4] - cx) < tol
            d += one if s else zero
            n += p4[x + 4] if s else zero
            s = abs(g4[x + 5] - cx) < tol
            d += one if s else zero
            n += p4[x + 5] if s else zero
            s = abs(g4[x + 6] - cx) < tol
            d += one if s else zero
            n += p4[x + 6] if s else zero
            s = abs(g5[x + 0] - cx) < tol
            d += one if s else zero
            n += p5[x + 0] if s else zero
            s = abs(g5[x + 1] - cx) < tol
            d += one if s else zero
            n += p5[x + 1] if s else zero
            s = abs(g5[x + 2] - cx) < tol
            d += one if s else zero
            n += p5[x + 2] if s else zero
            s = abs(g5[x + 3] - cx) < tol
            d += one if s else zero
            n += p5[x + 3] if s else zero
            s = abs(g5[x + 4] - cx) < tol
            d += one if s else zero
            n += p5[x + 4] if s else zero
            s = abs(g5[x + 5] - cx) < tol
            d += one if s else zero
            n += p5[x + 5] if s else zero
            s = abs(g5[x + 6] - cx) < tol
            d += one if s else zero
            n += p5[x + 6] if s else zero
            s = abs(g6[x + 0] - cx) < tol
            d += one if s else zero
            n += p6[x + 0] if s else zero
            s = abs(g6[x + 1] - cx) < tol
            d += one if s else zero
            n += p6[x + 1] if s else zero
            s = abs(g6[x + 2] - cx) < tol
            d += one if s else zero
            n += p6[x + 2] if s else zero
            s = abs(g6[x + 3] - cx) < tol
            d += one if s else zero
            n += p6[x + 3] if s else zero
            s = abs(g6[x + 4] - cx) < tol
            d += one if s else zero
            n += p6[x + 4] if s else zero
            s = abs(g6[x + 5] - cx) < tol
            d += one if s else zero
            n += p6[x + 5] if s else zero
            s = abs(g6[x + 6] - cx) < tol
            d += one if s else zero
            n += p6[x + 6] if s else zero
            o[x] = n / d
