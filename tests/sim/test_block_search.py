"""sim.block_search: the compiled integer search gives OpenCV's block matcher's shifts, rounded
as the matcher rounds them, and the same region searched — bit for bit (integers), so no
tolerance:

* on a rendered projector frame of the board, as the matcher searches it (the whole image, and
  a box of it, whose reference is filtered as a box);
* on images made to match (the reference moved by whole and half pixels, with noise), on pure
  noise, and on flat images (every shift ties: the larger one wins), with the search starting
  below and above zero, windows 9 (the matcher's) and 5, 7, 11 (the general path), 16 and 80
  shifts;
* the prefilter equals its definition written with OpenCV's Sobel filter;
* columns whose windows would need OpenCV's repeated edge columns are refused, by name.
"""
import cv2
import numpy as np
import pytest

from calib.errors import ArgumentError
from calib.transforms import make_T
from kinectnet.scenarios import board_scene_objects
from scenes.paper_rig import paper_rig
from scenes.scene import Scene, lamps_beside
from scenes.targets import PAPER_BOARD
from sim import block_search
from sim.matching import _local_gain
from tests import seeds


@pytest.fixture(scope="module")
def board_frame_ir(renderer_k1):
    """The bench's frame (bench/bench_render.py): the board 1.5 m ahead of K1, floor, wall, lamps."""
    T = paper_rig().T_world_sensor("K1")
    Tb = make_T(np.eye(3), np.array([0, 0, 1.5]) - PAPER_BOARD.center_m)
    scene = Scene(board_scene_objects(T, T @ Tb, PAPER_BOARD), lamps_beside(T))
    return renderer_k1.render_ir(scene, T, True, rng=seeds.rng(3))[0]


def _opencv(live: np.ndarray, ref: np.ndarray, min_shift: int, search_px: int, window_px: int):
    """OpenCV's block matcher set up as the matcher sets it up: its shifts rounded as the matcher
    rounds them, and where it searched."""
    return block_search.opencv_shifts(block_search.opencv_block_matcher(min_shift, search_px, window_px), live, ref,
                                      min_shift)


def _compare(live, ref, min_shift, search_px, window_px, width):
    pl, _ = block_search.padding(min_shift, search_px, window_px)
    want_k0, want_searched = _opencv(live, ref, min_shift, search_px, window_px)
    k0, searched = block_search.integer_shifts(live, block_search.prefiltered(ref), min_shift, search_px, window_px,
                                               (pl, pl + width))
    np.testing.assert_array_equal(searched, want_searched[:, pl:pl + width])
    assert searched.mean() > 0.5
    bad = np.flatnonzero(k0 != want_k0[:, pl:pl + width])
    assert bad.size == 0, (f"{bad.size} of {k0.size} shifts differ from OpenCV's (min_shift {min_shift}, "
                           f"{search_px} shifts, window {window_px}); first at {np.unravel_index(bad[0], k0.shape)}")
    return k0


def test_rendered_board_frame_as_the_matcher_searches_it(renderer_k1, board_frame_ir):
    """The matcher's own call on the whole image and on a box: OpenCV's shifts."""
    m = renderer_k1.matcher
    s = m.settings
    img = cv2.remap(board_frame_ir.astype(np.float32), *m._rect_maps, cv2.INTER_CUBIC,
                    borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    gained = _local_gain(np.maximum(img, 0), s.local_gain_radius_px, s.local_gain_floor, s.local_gain_tolerance)
    for box in (None, (100, 260, 150, 470)):
        part = gained if box is None else gained[box[0]:box[1], box[2]:box[3]]
        k0, searched = m._integer_search(part, box)
        ref_pf = m._ref_pf
        try:
            m._ref_pf = None            # the matcher's OpenCV path
            want_k0, want_searched = m._integer_search(part, box)
        finally:
            m._ref_pf = ref_pf
        np.testing.assert_array_equal(searched, want_searched)
        np.testing.assert_array_equal(k0, want_k0)
        assert searched.mean() > 0.8


@pytest.mark.parametrize("min_shift, search_px, window_px", [(-27, 80, 9), (3, 80, 9), (-8, 16, 9), (-27, 80, 5),
                                                             (0, 16, 7), (-5, 32, 11)])
def test_matched_noise_and_flat_images(min_shift, search_px, window_px):
    rng = seeds.rng(60 + window_px + search_px)
    h, width = 96, 160
    pl, pr = block_search.padding(min_shift, search_px, window_px)
    w = pl + width + pr
    ref = rng.integers(0, 256, (h, w), dtype=np.uint8)
    # the reference moved by shifts of the search, whole and half pixels, in bands of rows, noised
    live = np.empty_like(ref)
    xs = np.arange(w, dtype=np.float32)
    for y0 in range(0, h, 16):
        shift = rng.uniform(min_shift, min_shift + search_px - 1)
        shift = np.round(shift * 2) / 2
        rows = slice(y0, y0 + 16)
        moved = cv2.remap(ref[rows].astype(np.float32), np.broadcast_to(xs - shift, (16, w)).astype(np.float32),
                          np.broadcast_to(np.arange(16, dtype=np.float32)[:, None], (16, w)).astype(np.float32),
                          cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
        live[rows] = np.clip(moved + rng.normal(0, 6, moved.shape), 0, 255).astype(np.uint8)
    k0 = _compare(live, ref, min_shift, search_px, window_px, width)
    assert len(np.unique(k0)) > 3
    _compare(rng.integers(0, 256, (h, w), dtype=np.uint8), ref, min_shift, search_px, window_px, width)
    flat = np.full((h, w), 90, np.uint8)
    k0 = _compare(flat, flat, min_shift, search_px, window_px, width)
    inner = k0[window_px:-window_px]
    assert np.all(inner == min_shift + search_px - 1), "a tie goes to the larger shift"


def test_prefilter_is_opencvs():
    """The prefilter against its definition written with OpenCV's Sobel filter (the searches above
    hold it to OpenCV's matcher end to end): the x derivative with the rows mirrored at the
    edges, plus the cap, clipped to 0 … 2·cap, the first and last columns the cap."""
    rng = seeds.rng(71)
    img = rng.integers(0, 256, (37, 53), dtype=np.uint8)
    sobel = cv2.Sobel(img, cv2.CV_16S, 1, 0, ksize=3, borderType=cv2.BORDER_REFLECT_101)
    want = np.clip(sobel + block_search.PREFILTER_CAP, 0, 2 * block_search.PREFILTER_CAP)
    want[:, 0] = want[:, -1] = block_search.PREFILTER_CAP
    np.testing.assert_array_equal(block_search.prefiltered(img), want)


def test_the_doctors_check():
    assert block_search.differences_from_opencv(seeds.rng(72)) == 0


def test_columns_beyond_the_plain_windows_are_refused():
    img = np.zeros((40, 120), np.uint8)
    with pytest.raises(ArgumentError, match=r"columns 0…120 of a 120-column image .* pad the image"):
        block_search.integer_shifts(img, block_search.prefiltered(img), -4, 16, 9, (0, 120))
