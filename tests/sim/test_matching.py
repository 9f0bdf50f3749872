"""The PS1080 correlation stage on its own: known shifts of the reference come back."""
import cv2
import numpy as np
import pytest

from sim.matching import PS1080Matcher
from sim.noise import IR_NOISE
from tests import seeds


@pytest.fixture(scope="module")
def ref_and_matcher(renderer_k1, k1):
    m = renderer_k1.matcher
    pin = k1.ir.without_distortion()
    return m.ref, PS1080Matcher(m.ref, pin, k1.depth, m.settings), pin


@pytest.mark.parametrize("shift", [-20.25, -3.6, 0.0, 7.125, 30.4])
def test_recovers_a_uniform_shift(ref_and_matcher, shift):
    """A live image that is the reference moved by s px matches at shift s (± 0.05 px)."""
    ref, m, pin = ref_and_matcher
    P = m.pad
    xs, ys = np.meshgrid(np.arange(pin.width, dtype=np.float32) + P - shift, np.arange(pin.height, dtype=np.float32))
    live = cv2.remap(ref.astype(np.float32), xs, ys, cv2.INTER_CUBIC)
    sh, zncc = m.shift(live * 300.0 + 5.0)  # brightness and offset do not matter
    c = sh[20:-20, 20:-20]
    assert np.isfinite(c).mean() > 0.99
    assert abs(np.nanmedian(c) - shift) < 0.05, f"median shift {np.nanmedian(c):.3f} px, expected {shift}"
    assert np.nanpercentile(np.abs(c - shift), 95) < 0.15


def test_no_pattern_no_data(ref_and_matcher):
    _, m, pin = ref_and_matcher
    # a dim flat field: the camera's read noise and no pattern
    flat = seeds.rng(0).normal(6.0, IR_NOISE.read_sigma, (pin.height, pin.width))
    sh, _ = m.shift(flat)
    assert np.isfinite(sh).mean() < 0.01


def test_raw_encoding_round_trip(ref_and_matcher, k1):
    _, m, pin = ref_and_matcher
    d = np.array([[m.d_ref, 40.0, np.nan]])
    raw = k1.depth.raw_from_disparity(d)
    assert raw[0, 2] == 2047
    np.testing.assert_allclose(k1.depth.disparity_from_raw(raw)[0, :2], np.round(d[0, :2] * 8) / 8, atol=1e-9)


@pytest.mark.parametrize("seed", [0, 1])
def test_shiftable_windows_in_boxes_are_those_of_the_whole_image(ref_and_matcher, seed):
    """The albedo pass's shiftable step made only around its boxes (``_shiftable_in``) is the
    whole image's (``_shiftable``), bit for bit, where the peaks changed only inside the boxes:
    one box in the middle, one along the image's left edge and the bottom, one a pixel from the
    right edge (peaks of random shifts and scores, NaN where none)."""
    _, m, pin = ref_and_matcher
    h, w = pin.height, pin.width
    rng = seeds.rng(seed)

    def peaks():
        sh = rng.uniform(m.min_shift, m.max_shift, (h, w)).astype(np.float32)
        sh[rng.random((h, w)) < 0.2] = np.nan
        return sh, rng.uniform(-1.0, 1.0, (h, w)).astype(np.float32)
    r = m.settings.shiftable_px
    base = m.min_shift - 2
    before_sh, before_score = peaks()
    before = m._shiftable(before_sh, before_score, r, base)
    boxes = [(100, 180, 200, 330), (400, h, 0, 90), (30, 60, w - 41, w - 1)]
    new_sh, new_score = peaks()
    inside = np.zeros((h, w), bool)
    for y0, y1, x0, x1 in boxes:
        inside[y0:y1, x0:x1] = True
    sh, score = np.where(inside, new_sh, before_sh), np.where(inside, new_score, before_score)
    whole = m._shiftable(sh, score, r, base)
    part = m._shiftable_in(boxes, sh, score, before)
    assert not np.array_equal(whole[1], before[1])     # the boxes changed something
    for a, b in zip(whole, part):
        assert a.dtype == b.dtype and np.array_equal(a, b, equal_nan=True)
