"""The matcher's compiled loops (Numba), imported on first use by :mod:`sim.matching`,
:mod:`sim.same_surface`, :mod:`sim.nearest_known` and :mod:`sim.zncc`: module-level functions, so
that Numba's cache on disk finds them again in the next process (a kernel made inside a function
that called another made there was compiled anew in every process, ≈ 3 s each time). Their
options, no fast-math among them (the same bits on every machine), are :mod:`sim.compiled`'s.
"""
import numpy as np

from sim.compiled import inline_loop, loop

__all__ = ["accept_matches", "block_search_rows", "clear_small_regions", "correlate_rows", "drop_speckles",
           "known_shifts", "log_in_place", "nearest_known_values", "pick_resampled", "raw_codes", "same_surface_rows",
           "shiftable_windows", "xsobel_prefilter"]


@inline_loop
def log_in_place(x):
    """log(x) of a float64 array in place, x > 0 finite: the exponent taken off the bits and the
    mantissa's log from its series — plain arithmetic that LLVM vectorises (a call to the C
    library's ``log`` per value was a third of the sub-pixel step), the same bits on every machine.
    Relative error below 1e-12."""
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


@inline_loop
def _window_cross_sum(L, R, y, x_live, x_ref, k, cols):
    """Σ l·r over the k × k window of live column ``x_live`` and reference column ``x_ref`` (top
    row ``y`` of the padded images), float32 in the order :func:`correlate_rows`'s column sums
    add it: each column's rows top to bottom, then the columns left to right. The k column sums
    (``cols``, (≥ k,) float32 work) advance a row at a time side by side: summed one column after
    another, each sum waited on its last addition (81 in a row for the 9 × 9 window)."""
    for dx in range(k):
        cols[dx] = np.float32(0.0)
    for dy in range(k):
        lrow, rrow = L[y + dy, x_live:x_live + k], R[y + dy, x_ref:x_ref + k]
        for dx in range(k):
            cols[dx] += lrow[dx] * rrow[dx]
    total = np.float32(0.0)
    for dx in range(k):
        total += cols[dx]
    return total


@inline_loop
def _zncc(wlr, wl, wll, mr, vr, n, fl2):
    """The ZNCC (float64) of a window from its sums (float32: Σ l·r, Σ l, Σ l²) and the
    reference window's mean and floored variance."""
    ml = wl / n
    vl = max(wll / n - ml * ml, np.float32(0.0)) + fl2
    return (np.float64(wlr / n) - np.float64(ml) * np.float64(mr)) / np.sqrt(np.float64(vl) * np.float64(vr))


#: The sub-pixel step correlates a row's wanted pixels in groups whose integer shifts k0 lie
#: within this many px of each other (:func:`correlate_rows`): at most GROUP_SPAN_PX + 3 shifts'
#: column sums a group.
GROUP_SPAN_PX = 2
#: ... and take in up to this many neighbouring pixels of other shifts that have the group's on
#: both sides (where nothing matches, the search's noise: single pixels of any shift).
GROUP_STRAYS_PX = 4


@inline_loop
def _own_zncc(L, R, mean_r, var_r, y, x_live, corner, k, wl, wll, n, fl2, cols):
    """The ZNCC of the live window at padded column ``x_live`` against the reference's at
    ``corner`` (row ``y``), from the window's own cross sum (:func:`_window_cross_sum`) and its
    live sums ``wl``, ``wll``: for a shift its group's column sums do not hold."""
    wlr = _window_cross_sum(L, R, y, x_live, corner, k, cols)
    return _zncc(wlr, wl, wll, mean_r[y, corner], var_r[y, corner], n, fl2)


@inline_loop
def _column_sums(L, R, y, x, ncol, off, ns, k, col):
    """:func:`correlate_rows`' column sums over the window's k rows ``y`` … ``y`` + k − 1 of the
    padded live image's columns ``x`` … ``x`` + ``ncol`` − 1: Σ l and Σ l² into ``col[0]``,
    ``col[1]``, and Σ l·r at each of the ``ns`` shifts into ``col[2 + i]`` (the reference column
    ``off`` − i to the right of the live one), every sum from 0 adding the rows top to bottom."""
    col[:2 + ns, :ncol] = 0.0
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
        for i in range(ns):
            # live column x + j against the reference column x + j + off − i
            start = x + off - i
            r0 = R[y + dy, start:start + ncol]
            r1 = R[y + dy + 1, start:start + ncol]
            r2 = R[y + dy + 2, start:start + ncol]
            acc = col[2 + i]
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
        for i in range(ns):
            start = x + off - i
            rrow = R[y + dy, start:start + ncol]
            acc = col[2 + i]
            for j in range(ncol):
                acc[j] += lrow[j] * rrow[j]


@inline_loop
def _nine_row_sums(L, R, y, x, ncol, off, ns, col):
    """:func:`_column_sums` for the 9 × 9 window, the same sums in the same order: a sum's nine
    rows in registers, one pass over the columns a sum instead of three (and its array read and
    written once instead of three times)."""
    f32 = np.float32
    l0, l1, l2 = L[y, x:x + ncol], L[y + 1, x:x + ncol], L[y + 2, x:x + ncol]
    l3, l4, l5 = L[y + 3, x:x + ncol], L[y + 4, x:x + ncol], L[y + 5, x:x + ncol]
    l6, l7, l8 = L[y + 6, x:x + ncol], L[y + 7, x:x + ncol], L[y + 8, x:x + ncol]
    c_l = col[0]
    for j in range(ncol):
        a = f32(0.0) + l0[j]
        a += l1[j]
        a += l2[j]
        a += l3[j]
        a += l4[j]
        a += l5[j]
        a += l6[j]
        a += l7[j]
        c_l[j] = a + l8[j]
    # Σ l² is Σ l·r with the live rows for the reference's
    _nine_products(l0, l1, l2, l3, l4, l5, l6, l7, l8, l0, l1, l2, l3, l4, l5, l6, l7, l8, ncol, col[1])
    for i in range(ns):
        start = x + off - i
        r0, r1, r2 = R[y, start:start + ncol], R[y + 1, start:start + ncol], R[y + 2, start:start + ncol]
        r3, r4, r5 = R[y + 3, start:start + ncol], R[y + 4, start:start + ncol], R[y + 5, start:start + ncol]
        r6, r7, r8 = R[y + 6, start:start + ncol], R[y + 7, start:start + ncol], R[y + 8, start:start + ncol]
        _nine_products(l0, l1, l2, l3, l4, l5, l6, l7, l8, r0, r1, r2, r3, r4, r5, r6, r7, r8, ncol, col[2 + i])


@inline_loop
def _nine_products(a0, a1, a2, a3, a4, a5, a6, a7, a8, b0, b1, b2, b3, b4, b5, b6, b7, b8, n, out):
    """``out[j]`` = Σ a_d[j]·b_d[j] over the nine rows d, added top to bottom from 0, j < ``n``."""
    f32 = np.float32
    for j in range(n):
        t = f32(0.0) + a0[j] * b0[j]
        t += a1[j] * b1[j]
        t += a2[j] * b2[j]
        t += a3[j] * b3[j]
        t += a4[j] * b4[j]
        t += a5[j] * b5[j]
        t += a6[j] * b6[j]
        t += a7[j] * b7[j]
        out[j] = t + a8[j] * b8[j]


@inline_loop
def _window_sums(col, win, rows, m, k):
    """``win[i, q]`` = Σ ``col[i, q + dx]`` over dx < k, added left to right from 0, for the first
    ``rows`` rows and ``m`` pixels: each pixel's window sums from :func:`_column_sums`. The default
    window's nine in registers, one pass over the pixels (not nine over the row)."""
    f32 = np.float32
    for i in range(rows):
        src, dst = col[i], win[i]
        if k == 9:
            for q in range(m):
                t = f32(0.0) + src[q]
                t += src[q + 1]
                t += src[q + 2]
                t += src[q + 3]
                t += src[q + 4]
                t += src[q + 5]
                t += src[q + 6]
                t += src[q + 7]
                dst[q] = t + src[q + 8]
        else:
            dst[:m] = 0.0
            for dx in range(k):
                for q in range(m):
                    dst[q] += src[q + dx]


@loop
def correlate_rows(L, R, mean_r, var_r, k0, want, P, floor2, min_shift, max_shift, out_sh, out_score, y0, y1):
    """Rows ``y0 … y1`` of :func:`sim.zncc.subpixel_peaks` (its parameters), written into
    ``out_sh`` and ``out_score``: each wanted pixel correlated at k0 − 1, k0, k0 + 1 (the peak's
    neighbours) from column sums shared by a group of the row's pixels, and a pixel that climbs
    a step (where the block matcher's SAD optimum sits beside the ZNCC peak: ≈ 1 in 5) at the
    one shift beyond, from its group's sums where they hold that shift, else from its own window —
    the same sums in the same order, so the same bits whichever way.

    A group: neighbouring wanted pixels whose k0 lie within :data:`GROUP_SPAN_PX` of each other;
    its column sums are of the live image, its square, and its product with the reference at
    every shift from the group's least k0 − 1 to its largest + 1, over the group's columns and
    the window's width beyond. Segments of equal k0 (most of a surface facing the sensor) are
    joined only where that makes fewer column sums than apart: on a floor seen at a grazing
    angle k0 flips between two values every few pixels (72 segments a row at the bench frame's
    foot, against 7 elsewhere), and each segment alone paid the window's width of columns again
    — the frame's last 66 rows were half of the step."""
    h, w = k0.shape
    k = L.shape[0] - h + 1
    n = np.float32(k * k)
    f32 = np.float32
    fl2 = f32(floor2)
    ncol_max = w + k - 1
    ns_max = GROUP_SPAN_PX + 3
    col = np.empty((2 + ns_max, ncol_max), f32)   # Σ l, Σ l², then Σ l·r at each of the group's shifts
    win = np.empty((2 + ns_max, w), f32)
    group = np.empty((ns_max, w), np.float64)     # the ZNCC at each of the group's shifts
    c = np.empty((5, w), np.float64)              # the ZNCC at k0 − 2 … k0 + 2 (the outer two where needed)
    ratio = np.empty((2, w), np.float64)
    step = np.empty(w, np.float64)
    peak = np.empty(w, np.float64)
    own_cols = np.empty(k, f32)                 # a window's column sums, where its own are summed
    for y in range(y0, y1):
        x = 0
        while x < w:
            if not want[y, x]:
                x += 1
                continue
            kmin = kmax = k0[y, x]
            xb = x + 1
            while True:
                while xb < w and want[y, xb] and kmin <= k0[y, xb] <= kmax:
                    xb += 1
                if xb >= w or not want[y, xb]:
                    break
                # the next segment of equal k0 joins where the shifts stay within the span and the
                # column sums made together are no more than apart (2 + the shifts, each over the
                # pixels and the window's width beyond)
                kn = k0[y, xb]
                xe = xb + 1
                while xe < w and want[y, xe] and k0[y, xe] == kn:
                    xe += 1
                lo, hi = min(kmin, kn), max(kmax, kn)
                apart = (kmax - kmin + 5) * (xb - x + k - 1) + 5 * (xe - xb + k - 1)
                if hi - lo <= GROUP_SPAN_PX and (hi - lo + 5) * (xe - x + k - 1) <= apart:
                    kmin, kmax, xb = lo, hi, xe
                    continue
                # a few pixels of other shifts with the group's on both sides (no match's noise)
                # join as they are: their shifts outside the group's from their own windows
                xo = xb
                while xo < w and want[y, xo] and not (kmin <= k0[y, xo] <= kmax) and xo - xb < GROUP_STRAYS_PX:
                    xo += 1
                if xo < w and want[y, xo] and kmin <= k0[y, xo] <= kmax:
                    xb = xo
                    continue
                break
            m = xb - x
            ncol = m + k - 1
            ns = kmax - kmin + 3                   # shifts kmin − 1 … kmax + 1
            s0 = kmin - 1
            # the column sums (the default window's in registers, one pass a sum)
            if k == 9:
                _nine_row_sums(L, R, y, x, ncol, P - s0, ns, col)
            else:
                _column_sums(L, R, y, x, ncol, P - s0, ns, k, col)
            # each pixel's window: the k column sums it covers
            _window_sums(col, win, 2 + ns, m, k)
            wl, wll = win[0], win[1]
            for i in range(ns):
                # the reference window of pixel x + q at shift s0 + i starts at its column
                corner = x + P - (s0 + i)
                mr, vr = mean_r[y, corner:corner + m], var_r[y, corner:corner + m]
                wlr, co = win[2 + i], group[i]
                for q in range(m):
                    co[q] = _zncc(wlr[q], wl[q], wll[q], mr[q], vr[q], n, fl2)
            # the peak: the middle shift, or one step up or down where a neighbour beats it
            for q in range(m):
                kk = k0[y, x + q]
                at = kk - s0 - 1                    # kk + oi − 2 is the group's shift at + oi − 1
                for oi in range(1, 4):
                    c[oi, q] = (group[at + oi - 1, q] if 0 <= at + oi - 1 < ns else
                                _own_zncc(L, R, mean_r, var_r, y, x + q, x + q + P - kk - (oi - 2), k,
                                          wl[q], wll[q], n, fl2, own_cols))
                up = c[3, q] > c[2, q] and c[3, q] >= c[1, q] and kk < max_shift
                down = (not up) and c[1, q] > c[2, q] and kk > min_shift
                if up or down:
                    oi = 4 if up else 0
                    c[oi, q] = (group[at + oi - 1, q] if 0 <= at + oi - 1 < ns else
                                _own_zncc(L, R, mean_r, var_r, y, x + q, x + q + P - kk - (oi - 2), k,
                                          wl[q], wll[q], n, fl2, own_cols))
                lo = 2 if up else (0 if down else 1)
                cm, c0, cp = max(c[lo, q], 1e-4), max(c[lo + 1, q], 1e-4), max(c[lo + 2, q], 1e-4)
                step[q] = 1.0 if up else (-1.0 if down else 0.0)
                peak[q] = c[lo + 1, q] if (c[lo + 1, q] >= c[lo, q] and c[lo + 1, q] >= c[lo + 2, q]) else -1.0
                ratio[0, q] = cm / c0
                ratio[1, q] = cp / c0
            log_in_place(ratio[0, :m])
            log_in_place(ratio[1, :m])
            # a three-point Gaussian fit: log c is a parabola, its vertex the peak
            for q in range(m):
                a, b = ratio[0, q], ratio[1, q]
                den = a + b
                delta = 0.5 * (a - b) / den if den < -1e-6 else 0.0
                out_sh[y, x + q] = k0[y, x + q] + step[q] + min(max(delta, -0.5), 0.5)
                out_score[y, x + q] = peak[q]
            x = xb


@loop
def same_surface_rows(pg, pv, r, tol, out, y0, y1):
    """Rows ``y0 … y1`` of :func:`sim.same_surface.same_surface_means`: ``pg`` the guide and ``pv``
    (n, H + 2r, W + 2r) the values, padded by ``r``; ``out`` (n, H, W) the means."""
    nv, w = pv.shape[0], out.shape[2]
    k = 2 * r + 1
    zero, one = np.float32(0.0), np.float32(1.0)
    num = np.empty((nv, w), np.float32)
    den = np.empty(w, np.float32)
    same = np.empty(w, np.bool_)
    for y in range(y0, y1):
        num[:] = zero
        den[:] = zero
        centre = pg[y + r, r:r + w]
        for dy in range(k):
            for dx in range(k):
                g = pg[y + dy, dx:dx + w]
                for x in range(w):
                    same[x] = abs(g[x] - centre[x]) < tol
                for x in range(w):
                    den[x] += one if same[x] else zero
                for i in range(nv):
                    p = pv[i, y + dy, dx:dx + w]
                    n = num[i]
                    for x in range(w):
                        n[x] += p[x] if same[x] else zero
        for i in range(nv):
            for x in range(w):
                out[i, y, x] = num[i, x] / den[x]


@loop
def shiftable_windows(sh, score, r, base, key, rowmax, out_sh, out_score):
    """:meth:`sim.matching.PS1080Matcher._shiftable` in one pass: ``sh``, ``score`` (H, W)
    float32 the peaks, ``r`` the reach (px), ``base`` the shift grid's origin; ``key`` and
    ``rowmax`` (H, W) float32 work arrays; writes ``out_sh`` and ``out_score``. Each pixel's key
    orders by the score (11 bits) and carries the shift (13 bits): the same float32 operations
    as the NumPy steps it replaced, in their order, and the window's largest key (the image's edge
    adds nothing, as OpenCV's dilation), a row's maxima then a column's, each loop over a row's
    pixels so that it vectorises."""
    h, w = sh.shape
    f32 = np.float32
    lo, hi, one, zero = f32(-1.0), f32(1.0 - 1e-6), f32(1.0), f32(0.0)
    per_score, per_key, per_px, top = f32(1024.0), f32(8192.0), f32(64.0), f32(8191.0)
    b = f32(base)
    best = np.empty(w, np.float32)
    for y in range(h):
        for x in range(w):
            s = score[y, x]
            s = lo if s < lo else (hi if s > hi else s)
            q_score = np.floor((s + one) * per_score)
            d = sh[y, x] - b
            if np.isnan(d):
                d = zero
            q = np.rint(d * per_px)
            q = zero if q < zero else (top if q > top else q)
            key[y, x] = q_score * per_key + q
        krow, mrow = key[y], rowmax[y]
        for x in range(w):
            mrow[x] = krow[x]
        for d in range(1, r + 1):
            for x in range(w - d):          # the neighbour d to the right
                v = krow[x + d]
                mrow[x] = v if v > mrow[x] else mrow[x]
            for x in range(d, w):           # and d to the left
                v = krow[x - d]
                mrow[x] = v if v > mrow[x] else mrow[x]
    for y in range(h):
        for x in range(w):
            best[x] = rowmax[y, x]
        for yy in range(max(y - r, 0), min(y + r + 1, h)):
            mrow = rowmax[yy]
            for x in range(w):
                v = mrow[x]
                best[x] = v if v > best[x] else best[x]
        krow, srow, crow = key[y], sh[y], score[y]
        orow_sh, orow_score = out_sh[y], out_score[y]
        for x in range(w):
            m = best[x]
            better = m > krow[x]
            q_best = np.floor(m / per_key)
            orow_sh[x] = (m - q_best * per_key) / per_px + b if better else srow[x]
            orow_score[x] = q_best / per_score - one if better else crow[x]


@loop
def accept_matches(sh, score, sd_local, min_zncc, min_signal, min_shift, out_sh, fixed):
    """:meth:`sim.matching.PS1080Matcher._refine`'s acceptance tests in one pass: a pixel keeps
    its shift (``out_sh``) where its ``score`` reaches ``min_zncc`` and its own ``sd_local``
    reaches ``min_signal`` (float32 comparisons, as NumPy's with the settings' floats), NaN
    elsewhere; ``fixed`` (H, W) int16 the kept shifts in 1/16 px from ``min_shift − 1`` for the
    speckle filter, 0 where none."""
    h, w = sh.shape
    f32 = np.float32
    mz, ms, base, one, per_px = f32(min_zncc), f32(min_signal), f32(min_shift), f32(1.0), f32(16.0)
    nan = f32(np.nan)
    for y in range(h):
        for x in range(w):
            if score[y, x] >= mz and sd_local[y, x] >= ms:
                v = sh[y, x]
                out_sh[y, x] = v
                fixed[y, x] = np.int16(np.rint(((v - base) + one) * per_px))
            else:
                out_sh[y, x] = nan
                fixed[y, x] = 0


@inline_loop
def _region_root(parent, a):
    """The root of ``a`` in the union-find forest ``parent``, halving the path on the way."""
    while parent[a] != a:
        parent[a] = parent[parent[a]]
        a = parent[a]
    return a


@loop
def clear_small_regions(img, max_size, max_diff, run_of, parent, size, links):
    """``cv2.filterSpeckles(img, 0, max_size, max_diff)`` in place, ``img`` (H, W) int16: each
    region of 4-connected pixels, none of them 0, whose neighbours differ by at most ``max_diff``
    and that holds at most ``max_size`` pixels set to 0 (OpenCV's definition; its flood fill gives
    each region whole, so any labelling of the same regions gives the same bits).

    A union-find over runs: each row's runs of pixels joined to their left neighbour are labelled
    in raster order, a run joined to a run of the row above where one of its pixels is joined to
    the pixel above (the smaller label the root, so a root precedes its runs), then each region's
    pixels counted at its root. Scratch, written here: ``run_of`` (H, W) int32, ``parent`` and
    ``size`` (H·W,) int32, ``links`` (2, W) bool. Returns the runs' count."""
    h, w = img.shape
    n = 0
    joins_left, joins_up = links[0], links[1]
    for y in range(h):
        row, lab_row = img[y], run_of[y]
        # which pixels join their left and their upper neighbour: a pass without branches
        joins_left[0] = False
        for x in range(1, w):
            a, b = np.int32(row[x]), np.int32(row[x - 1])
            joins_left[x] = (a != 0) & (b != 0) & (abs(a - b) <= max_diff)
        lab = -1
        for x in range(w):
            if row[x] == 0:
                lab_row[x] = -1
            else:
                if not joins_left[x]:
                    lab = n
                    n += 1
                    parent[lab] = lab
                    size[lab] = 0
                lab_row[x] = lab
                size[lab] += 1
        if y > 0:
            up, lab_up = img[y - 1], run_of[y - 1]
            for x in range(w):
                a, b = np.int32(row[x]), np.int32(up[x])
                joins_up[x] = (a != 0) & (b != 0) & (abs(a - b) <= max_diff)
            last_a, last_b = -1, -1
            for x in range(w):
                if joins_up[x]:
                    a, b = lab_up[x], lab_row[x]
                    if a != last_a or b != last_b:      # the pair's runs are joined already
                        ra, rb = _region_root(parent, a), _region_root(parent, b)
                        if ra < rb:
                            parent[rb] = ra
                        elif rb < ra:
                            parent[ra] = rb
                        last_a, last_b = a, b
    # every run to its root (in label order: a parent's label is smaller, so already its root's)
    for lab in range(n):
        parent[lab] = parent[parent[lab]]
    for lab in range(n):
        root = parent[lab]
        if root != lab:
            size[root] += size[lab]
    for y in range(h):
        row, lab_row = img[y], run_of[y]
        for x in range(w):
            lab = lab_row[x]
            if lab >= 0 and size[parent[lab]] <= max_size:
                row[x] = 0
    return n


@loop
def drop_speckles(sh, fixed):
    """NaN in ``sh`` where the speckle filter left ``fixed`` 0, in place."""
    h, w = sh.shape
    nan = np.float32(np.nan)
    for y in range(h):
        for x in range(w):
            if fixed[y, x] == 0:
                sh[y, x] = nan


@loop
def known_shifts(sh, filled, known):
    """:meth:`sim.matching.PS1080Matcher._to_ir_grid`'s inputs to its bilinear resampling:
    ``filled`` the shifts ``sh`` (H, W) float32 with 0 where NaN, ``known`` 1.0 where a shift is
    and 0.0 where none (float32)."""
    h, w = sh.shape
    zero, one = np.float32(0.0), np.float32(1.0)
    for y in range(h):
        src, f, k = sh[y], filled[y], known[y]
        for x in range(w):
            v = src[x]
            ok = not np.isnan(v)
            f[x] = v if ok else zero
            k[x] = one if ok else zero


@loop
def pick_resampled(lin, near, cover, out):
    """:meth:`sim.matching.PS1080Matcher._to_ir_grid`'s choice: the bilinear value ``lin`` where
    all four neighbours had a shift (``cover`` > 0.9999) and it lies within 0.25 px of the nearest
    one ``near``, else ``near`` (all (H, W) float32, compared in float32)."""
    h, w = lin.shape
    full, agree = np.float32(0.9999), np.float32(0.25)
    for y in range(h):
        a, b, c, o = lin[y], near[y], cover[y], out[y]
        for x in range(w):
            o[x] = a[x] if (c[x] > full) & (abs(a[x] - b[x]) <= agree) else b[x]


@inline_loop
def _nearer(dist, val, y, x, step, t0, v0):
    """:func:`nearest_known_values`' step from the neighbour (y, x): its distance plus ``step``
    and its value where that is strictly nearer than ``t0``, else (``t0``, ``v0``)."""
    t = dist[y, x] + step
    return (t, val[y, x]) if t0 > t else (t0, v0)


@loop
def nearest_known_values(sh, known, hv, diag, knight, dist, val, out):
    """Each pixel of ``sh`` (H, W) float32 that is not ``known`` (H, W) bool given the value of
    its nearest known pixel as OpenCV's labelled distance transform picks it
    (``cv2.distanceTransformWithLabels`` of the unknown pixels, ``DIST_L2``, ``DIST_LABEL_PIXEL``:
    the 5 × 5 chamfer, whatever mask size is asked for), into ``out`` (H, W) float32; the known
    pixels keep theirs. :func:`sim.nearest_known.nearest_known`'s loop.

    The chamfer's two passes with OpenCV's integer steps ``hv``, ``diag``, ``knight`` (1, 1.4
    and 2.1969 in 1/65536) and its order: forward (top-left to bottom-right) from the eight
    neighbours (−2, −1), (−2, +1), (−1, −2), (−1, −1), (−1, 0), (−1, +1), (−1, +2), (0, −1);
    backward from their mirror images, only where the forward distance exceeds ``hv``; a
    neighbour replaces the pixel's pick only when strictly nearer (the first of equals stays).
    Each pixel carries its pick's value where OpenCV carries its label, so the gather is done on
    the way. All integers: the same picks on every machine. ``dist`` (H + 4, W + 4) int32 and
    ``val`` (H + 4, W + 4) float32 are work arrays (a border of two beyond the image)."""
    h, w = sh.shape
    far = 536870911                       # OpenCV's INIT_DIST0 (INT_MAX >> 2): beyond the image
    nan = np.float32(np.nan)
    for yy in (0, 1, h + 2, h + 3):
        dist[yy, :] = far
    for yy in range(2, h + 2):
        dist[yy, 0] = dist[yy, 1] = dist[yy, w + 2] = dist[yy, w + 3] = far
    for y in range(h):
        yy = y + 2
        for x in range(w):
            xx = x + 2
            if known[y, x]:
                dist[yy, xx] = 0
                val[yy, xx] = sh[y, x]
                continue
            t0, v0 = far, nan
            t0, v0 = _nearer(dist, val, yy - 2, xx - 1, knight, t0, v0)
            t0, v0 = _nearer(dist, val, yy - 2, xx + 1, knight, t0, v0)
            t0, v0 = _nearer(dist, val, yy - 1, xx - 2, knight, t0, v0)
            t0, v0 = _nearer(dist, val, yy - 1, xx - 1, diag, t0, v0)
            t0, v0 = _nearer(dist, val, yy - 1, xx, hv, t0, v0)
            t0, v0 = _nearer(dist, val, yy - 1, xx + 1, diag, t0, v0)
            t0, v0 = _nearer(dist, val, yy - 1, xx + 2, knight, t0, v0)
            t0, v0 = _nearer(dist, val, yy, xx - 1, hv, t0, v0)
            dist[yy, xx] = t0
            val[yy, xx] = v0
    for y in range(h - 1, -1, -1):
        yy = y + 2
        for x in range(w - 1, -1, -1):
            xx = x + 2
            t0, v0 = dist[yy, xx], val[yy, xx]
            if t0 > hv:
                t0, v0 = _nearer(dist, val, yy + 2, xx + 1, knight, t0, v0)
                t0, v0 = _nearer(dist, val, yy + 2, xx - 1, knight, t0, v0)
                t0, v0 = _nearer(dist, val, yy + 1, xx + 2, knight, t0, v0)
                t0, v0 = _nearer(dist, val, yy + 1, xx + 1, diag, t0, v0)
                t0, v0 = _nearer(dist, val, yy + 1, xx, hv, t0, v0)
                t0, v0 = _nearer(dist, val, yy + 1, xx - 1, diag, t0, v0)
                t0, v0 = _nearer(dist, val, yy + 1, xx - 2, knight, t0, v0)
                t0, v0 = _nearer(dist, val, yy, xx + 1, hv, t0, v0)
                dist[yy, xx] = t0
                val[yy, xx] = v0
            out[y, x] = v0


@loop
def raw_codes(sh, d_ref, doff, lo, hi, invalid, out):
    """The chip's 11-bit codes of the shifts ``sh`` (H, W) float32 (px, NaN: no match) into
    ``out`` (H, W) uint16: ``calib.kinect.DepthModel.raw_from_disparity`` of the disparity
    ``d_ref`` + ``sh`` in one pass instead of five NumPy ones — rint(``doff`` − 8·d) in float64,
    the same operations in the same order, so the same bits; ``invalid`` where NaN or outside
    ``lo`` … ``hi`` (the valid codes of the working range)."""
    h, w = sh.shape
    for y in range(h):
        src, o = sh[y], out[y]
        for x in range(w):
            d = d_ref + np.float64(src[x])
            r = np.rint(doff - 8.0 * d)
            o[x] = np.uint16(r) if (r >= lo) & (r <= hi) else invalid


@loop
def xsobel_prefilter(src, cap, dst):
    """OpenCV's block-matcher prefilter ``PREFILTER_XSOBEL`` of the 8-bit image ``src`` (H, W):
    the horizontal Sobel derivative (rows weighted 1, 2, 1; the rows beyond the top and the
    bottom mirrored, row −1 being row 1) plus ``cap``, clipped to 0 … 2·``cap``; the first and
    the last column ``cap``. Into ``dst`` (H, W) uint8."""
    h, w = src.shape
    c2 = 2 * cap
    for y in range(h):
        ya = y - 1 if y > 0 else min(1, h - 1)
        yb = y + 1 if y < h - 1 else max(h - 2, 0)
        r0, r1, r2, o = src[ya], src[y], src[yb], dst[y]
        o[0] = cap
        o[w - 1] = cap
        for x in range(1, w - 1):
            v = (np.int32(r0[x + 1]) - np.int32(r0[x - 1]) + 2 * (np.int32(r1[x + 1]) - np.int32(r1[x - 1]))
                 + np.int32(r2[x + 1]) - np.int32(r2[x - 1]) + cap)
            o[x] = 0 if v < 0 else (c2 if v > c2 else v)


@loop
def block_search_rows(PL, PR, min_d, ndisp, k, xs0, xs1, y0, y1, k0):
    """:func:`sim.block_search.integer_shifts`' search for rows ``y0 … y1`` and columns
    ``xs0 … xs1`` of the prefiltered live image ``PL`` against the prefiltered reference ``PR``
    (both (H, W) uint8, :func:`xsobel_prefilter`): each pixel's integer shift into ``k0``
    (H, xs1 − xs0) int32. Every window lies inside both images (the caller's bounds).

    For each shift d = ``min_d`` + e, e < ``ndisp``: the sum of absolute differences over the
    k × k window, PL[y', x'] against PR[y', x' − d]; the least sum wins, a tie the larger shift
    (OpenCV's order); then OpenCV's sub-pixel step only as far as it decides the rounding (its
    disparity in 1/16 px is rounded to whole pixels by the caller's ``(disp + 8) // 16``:
    (16·d + ((256·(p − n) / D + 15) >> 4) + 8) >> 4 is d + 1 exactly where 256·(p − n) ≥ 113·D,
    p and n the sums at d − 1 and d + 1, D = p + n − 2·s(d) + |p − n| > 0, not at the search's
    ends), no division.

    Layout: a row's column sums over the window's rows, one row of them per shift, moved down a
    row by adding the row entering and taking off the row leaving; each shift's window sums are
    their sums over k columns. Integers below 2¹⁵ (the caller's bounds), in int16, so exact in
    any order; the absolute differences of bytes as max − min, which keeps LLVM's vectors 16 bits
    wide (Numba widens a difference to 64 bits)."""
    r = k // 2
    nj = xs1 - xs0
    nx = nj + 2 * r
    X0 = xs0 - r
    col = np.zeros((ndisp, nx), np.int16)
    part = np.empty(nx, np.int16)          # sums of three columns (the default window, 9)
    sad = np.empty((ndisp, nj), np.int16)
    least = np.empty(nj, np.int16)
    at = np.empty(nj, np.int16)
    for yy in range(y0 - r, y0 + r + 1):
        lrow = PL[yy, X0:X0 + nx]
        for e in range(ndisp):
            off = X0 - min_d - e
            prow, c = PR[yy, off:off + nx], col[e]
            for i in range(nx):
                a, b = lrow[i], prow[i]
                c[i] += max(a, b) - min(a, b)
    for y in range(y0, y1):
        if y > y0:
            la, ls = PL[y + r, X0:X0 + nx], PL[y - r - 1, X0:X0 + nx]
            for e in range(ndisp):
                off = X0 - min_d - e
                ra, rs, c = PR[y + r, off:off + nx], PR[y - r - 1, off:off + nx], col[e]
                for i in range(nx):
                    a, b, a2, b2 = la[i], ra[i], ls[i], rs[i]
                    c[i] += (max(a, b) - min(a, b)) - (max(a2, b2) - min(a2, b2))
        for j in range(nj):
            least[j] = 32767
            at[j] = 0
        for e in range(ndisp):
            c, srow = col[e], sad[e]
            if k == 9:
                for i in range(nx - 2):
                    part[i] = (c[i] + c[i + 1]) + c[i + 2]
                for j in range(nj):
                    srow[j] = (part[j] + part[j + 3]) + part[j + 6]
            else:
                for j in range(nj):
                    srow[j] = c[j]
                for t in range(1, k):
                    for j in range(nj):
                        srow[j] += c[j + t]
            # shifts in increasing order: an equal sum moves the choice to the larger shift
            ee = np.int16(e)
            for j in range(nj):
                v = srow[j]
                take = v <= least[j]
                least[j] = v if take else least[j]
                at[j] = ee if take else at[j]
        out = k0[y]
        for j in range(nj):
            e = np.int64(at[j])
            up = 0
            if 0 < e < ndisp - 1:
                p, n, s = np.int64(sad[e - 1, j]), np.int64(sad[e + 1, j]), np.int64(sad[e, j])
                D = p + n - 2 * s + abs(p - n)
                up = 1 if D != 0 and 256 * (p - n) >= 113 * D else 0
            out[j] = min_d + e + up
