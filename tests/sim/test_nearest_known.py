"""The compiled nearest-known fill (``sim.nearest_known``) against its definition, OpenCV's
labelled distance transform and the gather of the labelled pixels' values, whose picks the
matcher's albedo pass had (the numerics fingerprint stores the depth made with them).

Every comparison is of bits. The picks turn on the chamfer's order wherever two known pixels
are equally near, so the images hold many such ties: holes of every size from one pixel to
nearly the whole image, on random values, in images from one pixel to a frame, and the cases
where the passes' borders decide (a single known pixel in a corner, a single row or column).
"""
import cv2
import numpy as np
import pytest

from sim.nearest_known import CHAMFER_STEPS, differences_from_opencv, nearest_known, opencv_nearest_known
from tests import seeds


def _bits(a):
    return a.view(np.uint32)


def _with_holes(rng, h, w, fraction):
    sh = rng.uniform(-20.0, 40.0, (h, w)).astype(np.float32)
    blocks = cv2.resize((rng.random((max(h // 8, 1), max(w // 8, 1))) < fraction).astype(np.uint8), (w, h),
                        interpolation=cv2.INTER_NEAREST).astype(bool)
    sh[blocks | (rng.random((h, w)) < fraction / 3)] = np.nan
    return sh


@pytest.mark.parametrize("h, w", [(1, 1), (1, 13), (13, 1), (2, 2), (5, 7), (37, 64), (120, 160), (480, 640)])
@pytest.mark.parametrize("fraction", [0.01, 0.2, 0.6, 0.95])
def test_the_fill_is_opencvs(h, w, fraction):
    for k in range(3):
        sh = _with_holes(seeds.rng(h * 7919 + w * 31 + k), h, w, fraction)
        got, want = nearest_known(sh), opencv_nearest_known(sh)
        if want is None or want is sh:
            assert got is want, f"{h} x {w}, {fraction}, image {k}"
            continue
        assert got.dtype == np.float32 and np.array_equal(_bits(got), _bits(want)), f"{h} x {w}, {fraction}, image {k}"
        known = np.isfinite(sh)
        assert np.array_equal(_bits(got[known]), _bits(sh[known])) and np.isfinite(got).all()


@pytest.mark.parametrize("corner", [(0, 0), (0, -1), (-1, 0), (-1, -1), (20, 31)])
def test_one_known_pixel_fills_the_image(corner):
    """A single known pixel reaches every pixel through both passes and the image's borders."""
    sh = np.full((41, 63), np.nan, np.float32)
    sh[corner] = 3.5
    assert np.array_equal(nearest_known(sh), np.full(sh.shape, 3.5, np.float32))


def test_equally_near_pixels_are_picked_as_opencv_picks():
    """A hole ringed by known pixels of distinct values: most of its pixels have two or more
    equally near ones, and which is taken is the chamfer's order."""
    for size in (3, 4, 7, 12):
        sh = np.arange(30 * 30, dtype=np.float32).reshape(30, 30)
        sh[8:8 + size, 9:9 + size] = np.nan
        sh[20, 5:25:2] = np.nan                              # a dotted row: ties left and right
        assert np.array_equal(_bits(nearest_known(sh)), _bits(opencv_nearest_known(sh))), f"hole {size}"


def test_no_known_pixel_and_every_pixel_known():
    assert nearest_known(np.full((3, 4), np.nan, np.float32)) is None
    full = np.ones((3, 4), np.float32)
    assert nearest_known(full) is full


def test_the_steps_and_the_doctors_check():
    """OpenCV's fixed-point steps for 1, 1.4 and 2.1969 (its L2 5 × 5 mask), and the check
    ``kinectnet doctor`` runs finding no difference."""
    assert CHAMFER_STEPS == (65536, 91750, 143976)
    assert differences_from_opencv(np.random.default_rng(2)) == 0
