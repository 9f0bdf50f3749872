"""The sub-pixel step's sums (``sim.matcher_loops``: ``_column_sums``, ``_nine_row_sums``,
``_window_sums``) against their definition, bit for bit.

The numerics fingerprint stores the depth these sums made, and the 9 × 9 window (the PS1080's,
the default) has loops of its own that keep a sum in registers over the window's rows or
columns: they must add the same float32 terms in the same order as the general loops — each
column's rows top to bottom from 0, then each window's columns left to right from 0. The
definition is written out here in NumPy in that order; both windows' loops (9, and 7 for the
general one) must equal it exactly, on images whose values span the magnitudes the matcher's
scaled images hold (rounding then depends on the order).
"""
import numpy as np
import pytest

from sim.matcher_loops import _column_sums, _nine_row_sums, _window_sums
from tests import seeds


def _images(seed, k, width=90):
    rng = seeds.rng(seed)
    L = (rng.lognormal(0.0, 1.2, (k + 6, width + k + 20)) * 3).astype(np.float32)
    R = (rng.lognormal(0.0, 1.2, (k + 6, width + k + 40)) * 3).astype(np.float32)
    return L, R


def _column_definition(L, R, y, x, ncol, off, ns, k):
    col = np.zeros((2 + ns, ncol), np.float32)
    for dy in range(k):
        lrow = L[y + dy, x:x + ncol]
        col[0] = col[0] + lrow
        col[1] = col[1] + lrow * lrow
        for i in range(ns):
            start = x + off - i
            col[2 + i] = col[2 + i] + lrow * R[y + dy, start:start + ncol]
    return col


@pytest.mark.parametrize("k", [9, 7])
def test_the_column_sums_add_each_columns_rows_in_order(k):
    L, R = _images(1 + k, k)
    y, x, ncol, off, ns = 3, 5, 60 + k - 1, 17, 5
    want = _column_definition(L, R, y, x, ncol, off, ns, k)
    col = np.full((2 + ns + 1, ncol + 4), np.nan, np.float32)
    (_nine_row_sums(L, R, y, x, ncol, off, ns, col) if k == 9 else _column_sums(L, R, y, x, ncol, off, ns, k, col))
    assert np.array_equal(col[:2 + ns, :ncol].view(np.uint32), want.view(np.uint32)), (
        f"{int((col[:2 + ns, :ncol] != want).sum())} column sums differ from the rows added in order")
    if k == 9:
        general = np.full_like(col, np.nan)
        _column_sums(L, R, y, x, ncol, off, ns, k, general)
        assert np.array_equal(general[:2 + ns, :ncol].view(np.uint32), want.view(np.uint32))


@pytest.mark.parametrize("k", [9, 7])
def test_the_window_sums_add_each_windows_columns_in_order(k):
    rng = seeds.rng(20 + k)
    rows, m = 6, 57
    col = (rng.lognormal(0.0, 1.5, (rows + 1, m + k + 3)) * 50).astype(np.float32)
    want = np.zeros((rows, m), np.float32)
    for dx in range(k):
        want = want + col[:rows, dx:dx + m]
    win = np.full((rows + 1, m + 2), np.nan, np.float32)
    _window_sums(col, win, rows, m, k)
    assert np.array_equal(win[:rows, :m].view(np.uint32), want.view(np.uint32)), (
        f"{int((win[:rows, :m] != want).sum())} window sums differ from the columns added in order")
    assert np.isnan(win[:rows, m:]).all() and np.isnan(win[rows]).all()     # nothing beyond written
