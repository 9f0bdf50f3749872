"""The compiled 5 × 5 median (``sim.median_loops``) against OpenCV's ``medianBlur``, whose bits
the matcher's local gain had (the numerics fingerprint stores the depth made with them), and its
comparator network (``sim.median_network``) by the 0-1 principle.

A median is exact (one of the window's values), so every comparison here is of bits: images of
random floats, of few distinct values (ties everywhere), of 0s and 1s, at the sizes where the
replicated border is all of a window (1 × 1, one row, one column, 4 × 4) and at the frame's.
The kernel itself on every 0-1 window whose columns are sorted (what its first stage leaves) and
on a million random 0-1 windows: with the network's own proof, a median of every real window.
"""
import re
from pathlib import Path

import cv2
import numpy as np
import pytest

from sim.median_loops import median_5x5, median_5x5_rows
from sim.median_network import SORT5, loop_body, median_networks, merge, selects
from tests import seeds

SIZES = [(1, 1), (1, 9), (9, 1), (2, 3), (4, 4), (5, 5), (6, 17), (37, 64), (480, 640)]


@pytest.mark.parametrize("h, w", SIZES)
def test_the_median_is_opencvs(h, w):
    rng = seeds.rng(h * 1000 + w)
    images = [rng.standard_normal((h, w)).astype(np.float32) * 100,
              rng.integers(0, 3, (h, w)).astype(np.float32),                  # ties in every window
              (rng.random((h, w)) < 0.5).astype(np.float32),
              np.full((h, w), 7.25, np.float32)]
    for i, img in enumerate(images):
        got, want = median_5x5(img), cv2.medianBlur(img, 5)
        assert got.dtype == np.float32 and got.shape == (h, w)
        assert np.array_equal(got, want), (f"image {i} of {h} × {w}: {int((got != want).sum())} pixels differ "
                                           f"from cv2.medianBlur")


def test_the_median_of_a_strided_image_and_of_float64_is_of_its_float32_values():
    img = seeds.rng(3).standard_normal((60, 90)) * 50
    assert np.array_equal(median_5x5(img[:, ::2]), cv2.medianBlur(np.ascontiguousarray(img[:, ::2], np.float32), 5))


def _windows(bits: np.ndarray) -> np.ndarray:
    """0-1 windows (n, 5, 5) side by side as the kernel's padded input (5, 5n + 4): the output's
    pixel 5k is window k's median."""
    n = bits.shape[0]
    p = np.zeros((5, 5 * n + 4), np.float32)
    p[:, :5 * n] = bits.transpose(1, 0, 2).reshape(5, 5 * n)
    return p


def _kernel_medians(bits: np.ndarray) -> np.ndarray:
    p = _windows(bits)
    out = np.empty((1, p.shape[1] - 4), np.float32)
    median_5x5_rows(p, out, np.empty((5, p.shape[1]), np.float32), 0, 1)
    return out[0, ::5]


def test_the_kernel_selects_the_13th_of_every_0_1_window_with_sorted_columns():
    # each column k zeros then ones: 6^5 windows, every input its merging stages can be given
    zeros = np.array(np.meshgrid(*[np.arange(6)] * 5, indexing="ij")).reshape(5, -1).T      # (7776, 5)
    bits = (np.arange(5)[None, :, None] >= zeros[:, None, :]).astype(np.float32)           # (n, row, col)
    got = _kernel_medians(bits)
    want = (bits.reshape(len(bits), -1).sum(1) >= 13).astype(np.float32)
    assert np.array_equal(got, want), f"{int((got != want).sum())} of {len(bits)} windows"


def test_the_kernel_selects_the_13th_of_random_0_1_windows():
    bits = (seeds.rng(11).random((1 << 20, 5, 5)) < 0.5).astype(np.float32)
    got = _kernel_medians(bits)
    want = (bits.reshape(len(bits), -1).sum(1) >= 13).astype(np.float32)
    assert np.array_equal(got, want), f"{int((got != want).sum())} of {len(bits)} windows"


def test_the_networks_sort_merge_and_select():
    cols = [[f"x{i}"] for i in range(5)]
    sort = [(f"x{i}", f"x{j}") for i, j in SORT5]
    for k in range(1, 6):
        assert selects(sort, cols, f"x{k - 1}", k)
    pair, pair_out, final, median = median_networks()
    for k, wire in enumerate(pair_out, start=1):
        assert selects(pair, [[f"p{i}" for i in range(5)], [f"q{i}" for i in range(5)]], wire, k)
    groups = [[f"a{i}" for i in range(10)], [f"c{i}" for i in range(10)], [f"e{i}" for i in range(5)]]
    assert selects(final, groups, median, 13)
    # the final stage reads every output of both pairs (so none of the pair's comparators is idle)
    read = {w for c in final for w in c[:2]}
    assert all(f"a{i}" in read and f"c{i}" in read for i in range(10))
    # a merge of two sorted lists sorts them, pads and all
    ces, out = merge(["u0", "u1", "u2"], ["w0", "w1"], 4)
    for k, wire in enumerate(out, start=1):
        assert selects(ces, [["u0", "u1", "u2"], ["w0", "w1"]], wire, k)


def test_the_loop_holds_the_network_it_is_written_from():
    text = (Path(__file__).parents[2] / "sim" / "median_loops.py").read_text(encoding="utf-8")
    blocks = re.findall(r"# generated: [^\n]*\n(.*?)\n\s*# end generated", text, re.S)
    sort, pixel = loop_body()
    assert blocks == ["\n".join(sort), "\n".join(pixel)], (
        "sim/median_loops.py's generated bodies differ from sim.median_network.loop_body(): "
        "write them from `python -m sim.median_network`")
