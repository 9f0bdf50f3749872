"""Board poses in the overlap of two sensors, and their frames with both projectors on."""
import cv2
import numpy as np
import pytest

from calib.transforms import invert_T, transform_points

from calib.errors import KinectnetError
from kinectnet.pair_views import pair_board_poses, render_pair
from planner.overlap import sees_whole
from scenes.paper_rig import PAPER_PAIRS, paper_rig
from scenes.targets import PAPER_BOARD


@pytest.fixture(scope="module")
def rig():
    return paper_rig()


@pytest.mark.parametrize("pair", PAPER_PAIRS)
def test_every_paper_pair_has_room_for_the_board(rig, pair):
    a, b = pair
    poses = pair_board_poses(rig, a, b, 3, np.random.default_rng(1))
    for T in poses:
        assert sees_whole(rig, a, PAPER_BOARD, T) and sees_whole(rig, b, PAPER_BOARD, T)


def test_non_neighbours_share_no_place(rig):
    with pytest.raises(KinectnetError, match=r"pair \(K3, K4\).*no overlap"):
        pair_board_poses(rig, "K3", "K4", 1, np.random.default_rng(0), max_tries=300)


def test_both_frames_see_the_board_with_depth(rig):
    T = pair_board_poses(rig, "K1", "K2", 1, np.random.default_rng(2))[0]
    frames = render_pair(rig, "K1", "K2", T, seed=3)
    for s, f in frames.items():
        k = rig.kinect(s)
        corners = k.ir.project(transform_points(invert_T(rig.T_world_sensor(s)) @ T, PAPER_BOARD.sheet_outline()))
        board_px = np.zeros(f.raw_depth.shape, np.uint8)
        cv2.fillConvexPoly(board_px, np.rint(corners).astype(np.int32), 1)
        board_px = cv2.erode(board_px, np.ones((9, 9), np.uint8)).astype(bool)
        assert board_px.sum() > 2000, s
        raw = k.undo_depth_offset(f.raw_depth)
        # black toner squares return too little IR at 2 m; the white ones carry the depth
        assert np.mean(raw[board_px] < 2047) > 0.3, f"{s}: the board has almost no depth"
