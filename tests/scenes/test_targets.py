"""The 9×7-square board on A3 and the 60×25 cm target."""
import numpy as np
import pytest

from scenes.targets import A3_MM, PAPER_BOARD, Checkerboard, PlanarTarget


def test_board_fits_a3_with_margins():
    b = PAPER_BOARD
    assert b.squares == (9, 7) and b.pattern_size == (8, 6)
    w_mm, h_mm = 9 * b.square_size_m * 1000, 7 * b.square_size_m * 1000
    assert (w_mm, h_mm) == pytest.approx((324.0, 252.0))
    assert b.sheet_m == pytest.approx((A3_MM[0] / 1000, A3_MM[1] / 1000))
    assert (A3_MM[0] - w_mm) / 2 > 20 and (A3_MM[1] - h_mm) / 2 > 20, "white border too thin for detection"
    with pytest.raises(ValueError, match="do not fit"):
        Checkerboard(square_size_m=0.05)


def test_corner_order_and_spacing():
    c = PAPER_BOARD.corners()
    assert c.shape == (48, 3)
    np.testing.assert_allclose(c[0], 0)
    np.testing.assert_allclose(c[1] - c[0], [0.036, 0, 0])     # x fastest (OpenCV row-major)
    np.testing.assert_allclose(c[8] - c[0], [0, 0.036, 0])
    np.testing.assert_allclose(c[-1], [7 * 0.036, 5 * 0.036, 0])


def test_texture_pattern():
    b = PAPER_BOARD
    s = b.square_size_m
    # the four outer squares are black (odd × odd board), the squares diagonal to corner 0 white
    pts = np.array([[-s / 2, -s / 2, 0], [8 * s - s / 2, -s / 2, 0], [-s / 2, 6 * s - s / 2, 0],
                    [8 * s - s / 2, 6 * s - s / 2, 0], [s / 2, -s / 2, 0], [s / 2, s / 2, 0],
                    [-s * 1.5, 0.0, 0], [s / 2, -s * 1.2, 0]])
    ink = b.is_ink(pts)
    assert ink.tolist() == [True, True, True, True, False, True, False, False]
    nir, rgb = b.texture()(pts)
    assert nir[0] == b.ink.nir_albedo and nir[4] == b.paper.nir_albedo
    assert rgb.shape == (8, 3)


def test_sheet_object_is_centred_on_pattern():
    obj = PAPER_BOARD.scene_object(np.eye(4))
    np.testing.assert_allclose(obj.T_world_obj[:3, 3], PAPER_BOARD.center_m)
    assert obj.shape.width_m == pytest.approx(0.420) and obj.shape.height_m == pytest.approx(0.297)
    # its texture works in board coordinates: the rectangle's own origin is the pattern centre
    nir, _ = obj.texture(np.array([[-PAPER_BOARD.center_m[0] - 0.018, -PAPER_BOARD.center_m[1] - 0.018, 0]]))
    assert nir[0] == PAPER_BOARD.ink.nir_albedo


def test_planar_target():
    t = PlanarTarget()
    assert (t.width_m, t.height_m) == (0.60, 0.25)
    o = t.outline()
    assert np.ptp(o[:, 0]) == pytest.approx(0.60) and np.ptp(o[:, 1]) == pytest.approx(0.25)
