"""kinectnet.accuracy: corner and depth accuracy against the truth, on images whose truth is exact."""
import cv2
import numpy as np
import pytest

from calib.kinect import RAW_INVALID
from calib.transforms import make_T
from kinectnet.accuracy import board_mask, corner_accuracy, depth_accuracy, pooled_rms
from scenes.paper_rig import paper_kinect
from scenes.targets import PAPER_BOARD

SQUARE_PX = 30
X0, Y0 = 150, 120  # top-left of the pattern (px)


def drawn_board() -> tuple[np.ndarray, np.ndarray]:
    """A 9×7-square board drawn on pixel boundaries, and its inner corners (48, 2) in OpenCV order.

    Square k covers pixels X0 + 30k … X0 + 30k + 29, so its edges lie at u = X0 + 30k − 0.5
    (pixel centres are at integers)."""
    img = np.full((480, 640), 230, np.uint8)
    for j in range(7):
        for i in range(9):
            if (i + j) % 2 == 0:
                img[Y0 + SQUARE_PX * j:Y0 + SQUARE_PX * (j + 1), X0 + SQUARE_PX * i:X0 + SQUARE_PX * (i + 1)] = 20
    img = cv2.GaussianBlur(img, (0, 0), 1.0)  # an optics-like blur keeps the corners sub-pixel exact
    i, j = np.meshgrid(np.arange(1, 9), np.arange(1, 7))
    corners = np.stack([X0 + SQUARE_PX * i.ravel() - 0.5, Y0 + SQUARE_PX * j.ravel() - 0.5], 1).astype(float)
    return img, corners


def test_corners_match_either_order():
    img, truth = drawn_board()
    fwd = corner_accuracy(img, truth, (8, 6))
    rev = corner_accuracy(img, truth[::-1], (8, 6))
    assert fwd.found and rev.found
    assert fwd.reversed != rev.reversed, "the same detection matched once as given, once reversed"
    assert fwd.rms_px < 0.05 and rev.rms_px == pytest.approx(fwd.rms_px)
    assert fwd.n_outliers() == 0


def test_half_pixel_error_is_seen():
    img, truth = drawn_board()
    r = corner_accuracy(img, truth + [0.5, 0.0], (8, 6))
    assert r.rms_px == pytest.approx(0.5, abs=0.05)


def test_not_found_and_bad_truth():
    blank = np.full((480, 640), 128, np.uint8)
    r = corner_accuracy(blank, np.zeros((48, 2)), (8, 6))
    assert not r.found and np.isnan(r.rms_px)
    assert np.isnan(pooled_rms([r]))
    with pytest.raises(ValueError, match=r"\(48, 2\)"):
        corner_accuracy(blank, np.zeros((40, 2)), (8, 6))


def test_pooled_rms_weights_every_corner():
    img, truth = drawn_board()
    a = corner_accuracy(img, truth, (8, 6))
    b = corner_accuracy(img, truth + [0.3, 0.4], (8, 6))
    e = np.concatenate([a.errors_px, b.errors_px])
    assert pooled_rms([a, b]) == pytest.approx(np.sqrt(np.mean(e ** 2)))


# --- the board's pixels and depth on them -------------------------------------------------------
K1 = paper_kinect("K1")
T_IR_BOARD = make_T(np.eye(3), np.array([0.0, 0.0, 1.0]) - PAPER_BOARD.center_m)  # square on, 1 m


def test_board_mask_is_the_seen_sheet():
    ir = K1.ir
    z = np.ones((ir.height, ir.width), np.float32)  # the board fills its pixels at z = 1 m
    m0 = board_mask(ir, T_IR_BOARD, PAPER_BOARD, z, erode_px=0)
    # The sheet (420 × 297 mm at 1 m) covers about fx·0.42 × fy·0.297 px (distortion is small here).
    assert m0.sum() == pytest.approx(ir.fx * 0.42 * ir.fy * 0.297, rel=0.03)
    u, v = np.round(ir.project(np.array([0.0, 0.0, 1.0]))).astype(int)
    assert m0[v, u] and not m0[0, 0]
    m4 = board_mask(ir, T_IR_BOARD, PAPER_BOARD, z, erode_px=4)
    assert m4.sum() < m0.sum() and not (m4 & ~m0).any()
    # Something in front of the board (z smaller) or nothing there (NaN) is not the board.
    z[v - 20:v + 20, u - 20:u + 20] = 0.8
    z[v - 60, u] = np.nan
    m = board_mask(ir, T_IR_BOARD, PAPER_BOARD, z, erode_px=0)
    assert not m[v, u] and not m[v - 60, u] and m0.sum() - m.sum() == 40 * 40 + 1


def test_depth_accuracy_of_an_exact_plane():
    ir = K1.ir
    z = np.ones((ir.height, ir.width), np.float32)
    raw = K1.apply_depth_offset(K1.depth.raw_from_z(z))  # as the sensor outputs it
    mask = board_mask(ir, T_IR_BOARD, PAPER_BOARD, z)
    r = depth_accuracy(K1, raw, z, mask)
    assert r.n_pixels == mask.sum() and r.valid_fraction == 1.0
    assert r.median_abs_error_mm <= 0.5 * K1.depth.quantization_step_m(1.0) * 1e3
    # No data on the left half of the board, in the sensor's output (offset) pixels.
    xs = np.nonzero(K1.apply_depth_offset(mask.astype(np.uint16)) == 1)[1]
    raw2 = raw.copy()
    mid = (xs.min() + xs.max()) // 2
    raw2[:, :mid] = RAW_INVALID
    r2 = depth_accuracy(K1, raw2, z, mask)
    # Output column x shows IR column x + 5 (paper Eq. 2), so IR columns < mid + 5 lost their data;
    # comparing without undoing the offset would give a 2 % different share.
    dx = int(K1.depth.offset_px[0])
    assert r2.valid_fraction == pytest.approx(np.mean(np.nonzero(mask)[1] >= mid + dx), abs=1e-12)
    empty = depth_accuracy(K1, raw, z, np.zeros_like(mask))
    assert empty.n_pixels == 0 and np.isnan(empty.valid_fraction) and np.isnan(empty.median_abs_error_mm)
