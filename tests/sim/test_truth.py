"""The truth that comes with a frame, against a hand projection: a board 2 m in front of the IR
camera, turned 90° about its normal, its second corner in the world, both images and both poses."""
import numpy as np
import pytest

from calib.camera import CameraModel
from calib.kinect import KinectModel
from calib.transforms import R_from_euler_xyz_deg, invert_T, make_T
from scenes.targets import PAPER_BOARD
from sim.truth import board_corners_truth

K1_DIST = 0.1
KINECT = KinectModel(ir=CameraModel(640, 480, 580.0, 580.0, 320.0, 240.0, [K1_DIST, 0, 0, 0, 0]),
                     rgb=CameraModel(640, 480, 520.0, 520.0, 320.0, 240.0),
                     T_rgb_ir=make_T(np.eye(3), [-0.025, 0.0, 0.0]))
T_WORLD_IR = make_T(np.eye(3), [0.0, 0.0, -1.0])                        # 1 m behind the world origin
T_WORLD_BOARD = make_T(R_from_euler_xyz_deg(0, 0, 90), [0.1, 0.05, 1.0])  # board x along world y


def test_the_second_corner_by_hand_in_the_world_and_both_images():
    tr = board_corners_truth(PAPER_BOARD, T_WORLD_BOARD, KINECT, T_WORLD_IR)
    s = PAPER_BOARD.square_size_m                     # corner 1 is (s, 0, 0) on the board (x fastest)
    assert tr["corners_world_m"].shape == (48, 3)
    assert np.allclose(tr["corners_world_m"][1], [0.1, 0.05 + s, 1.0], atol=1e-12)
    # in the IR camera (0.1, 0.086, 2.0): normalised (0.05, 0.043), radial factor 1 + k1·r²
    x, y = 0.05, (0.05 + s) / 2.0
    f = 1 + K1_DIST * (x * x + y * y)
    assert tr["corners_ir_px"][1] == pytest.approx([580 * x * f + 320, 580 * y * f + 240], abs=1e-9)
    # the colour camera 25 mm to the IR camera's right sees it at x = 0.075 m, without distortion
    assert tr["corners_rgb_px"][1] == pytest.approx([520 * 0.075 / 2 + 320, 520 * y + 240], abs=1e-9)


def test_the_board_poses_map_board_corners_into_each_camera():
    tr = board_corners_truth(PAPER_BOARD, T_WORLD_BOARD, KINECT, T_WORLD_IR)
    assert np.allclose(tr["T_ir_board"], make_T(R_from_euler_xyz_deg(0, 0, 90), [0.1, 0.05, 2.0]), atol=1e-12)
    assert np.allclose(tr["T_rgb_board"], make_T(R_from_euler_xyz_deg(0, 0, 90), [0.075, 0.05, 2.0]), atol=1e-12)
    assert np.allclose(invert_T(tr["T_ir_board"]) @ np.array([0.1, 0.05, 2.0, 1.0]), [0, 0, 0, 1], atol=1e-12)
