"""The truth that comes with every frame: poses, the board's corners, the sensor model."""
from __future__ import annotations

import numpy as np

from calib.kinect import KinectModel
from calib.transforms import invert_T, transform_points
from scenes.targets import Checkerboard


def board_corners_truth(board: Checkerboard, T_world_board: np.ndarray, kinect: KinectModel,
                        T_world_ir: np.ndarray) -> dict:
    """The board's inner corners in the world and in both images.

    Returns
    -------
    dict with
        ``corners_world_m`` (N, 3), ``corners_ir_px`` (N, 2), ``corners_rgb_px`` (N, 2) — image
        positions through the exact lens models, distortion included, OpenCV corner order;
        ``T_ir_board``, ``T_rgb_board`` (4, 4).
    """
    T_ir_board = invert_T(T_world_ir) @ T_world_board
    T_rgb_board = kinect.T_rgb_ir @ T_ir_board
    c = board.corners()
    return {
        "corners_world_m": transform_points(T_world_board, c),
        "corners_ir_px": kinect.ir.project(transform_points(T_ir_board, c)),
        "corners_rgb_px": kinect.rgb.project(transform_points(T_rgb_board, c)),
        "T_ir_board": T_ir_board,
        "T_rgb_board": T_rgb_board,
    }
