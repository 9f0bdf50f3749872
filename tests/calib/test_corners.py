"""Board corner detection: found, sub-pixel, and a kinked grid is never returned."""
import numpy as np

from calib.corners import find_board_corners, grid_is_regular, to_gray_u8
from calib.transforms import make_T
from scenes.geometry import wall
from scenes.scene import Scene, lamps_beside
from scenes.targets import PAPER_BOARD
from sim.truth import board_corners_truth
from tests import seeds

#: RMS distance (px) of the detected corners from the true ones, lamp-lit IR and colour, the board
#: 1.1 m ahead: issue 2's bound. 11 seeds (bench/seed_spread.py): 0.129–0.138 px, the test's own
#: 0.133 px — every seed within it, the worst using 92 % of it (less than the 25 % to spare the
#: suite's other tolerances keep: the issue's figure is kept rather than widened).
CORNER_RMS_PX = 0.15


def test_regular_grid_check():
    i, j = np.meshgrid(np.arange(8), np.arange(6))
    grid = np.stack([30 + 20 * i + 0.4 * i * i, 40 + 18 * j], -1).reshape(-1, 2).astype(float)
    assert grid_is_regular(grid, (8, 6))          # perspective-like bending is fine
    bad = grid.copy()
    bad[19] += [9.0, 0.0]                          # one corner 9 px off
    assert not grid_is_regular(bad, (8, 6))


def test_gray_conversion():
    ir = np.zeros((4, 4), np.uint16)
    ir[0, 0] = 1023
    g = to_gray_u8(ir)
    assert g.dtype == np.uint8 and g[0, 0] == 255 and g[1, 1] == 0
    rgb = np.zeros((4, 4, 3), np.uint8)
    rgb[..., 1] = 200
    assert to_gray_u8(rgb).shape == (4, 4)


def test_finds_rendered_boards_and_nothing_in_blank_images(renderer_k1, k1):
    T = make_T(np.eye(3), [-0.13, -0.09, 1.1])
    scene = Scene((PAPER_BOARD.scene_object(T), wall([0, 0, 3.0], [0, 0, -1], 8, 8)), lamps_beside(np.eye(4)))
    f = renderer_k1.render(scene, np.eye(4), streams=("ir_lamps", "rgb"), seed=seeds.seed(4))
    tr = board_corners_truth(PAPER_BOARD, T, k1, np.eye(4))
    for img, key in ((f.ir, "corners_ir_px"), (f.rgb, "corners_rgb_px")):
        c = find_board_corners(img, PAPER_BOARD.pattern_size)
        assert c is not None and c.shape == (48, 2)
        t = tr[key]
        if np.linalg.norm(c[0] - t[0]) > np.linalg.norm(c[0] - t[-1]):
            c = c[::-1]
        assert np.sqrt(np.mean(np.sum((c - t) ** 2, 1))) < CORNER_RMS_PX
    assert find_board_corners(np.full((480, 640), 90, np.uint8), (8, 6)) is None
