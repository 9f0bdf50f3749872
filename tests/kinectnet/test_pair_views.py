"""Board poses in the overlap of two sensors, and their frames with both projectors on."""
import cv2
import numpy as np
import pytest

from calib.transforms import R_from_euler_xyz_deg, invert_T, make_T, transform_points

from calib.errors import KinectnetError
from kinectnet.pair_views import pair_board_poses, render_pair
from planner.overlap import SheetChecks, sees_whole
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


def _one_draw_at_a_time(rig, a, b, n, rng, board=PAPER_BOARD, tilt_deg=20.0, max_tries=4000):
    """The draws as the specification has them, one at a time (what pair_board_poses did before
    it checked its draws in chunks): the reference the chunked draws must equal."""
    Ta, Tb = rig.T_world_sensor(a), rig.T_world_sensor(b)
    view = Ta[:3, 2] + Tb[:3, 2]
    view /= np.linalg.norm(view)
    mid = (Ta[:3, 3] + Tb[:3, 3]) / 2
    lateral = np.cross([0.0, 0.0, 1.0], view)
    x = np.cross([0.0, 0.0, -1.0], view)
    x /= np.linalg.norm(x)
    facing = np.stack([x, np.cross(view, x), view], 1)
    checks = SheetChecks([(s, rig.kinect(s).ir, rig.T_world_sensor(s)) for s in (a, b)])
    out = []
    for _ in range(max_tries):
        if len(out) == n:
            break
        d = rng.uniform(1.2, 3.2)
        c = mid + view * d + lateral * rng.uniform(-0.4, 0.4) + np.array([0, 0, rng.uniform(-0.25, 0.25)])
        R = facing @ R_from_euler_xyz_deg(*rng.uniform(-tilt_deg, tilt_deg, 2), rng.uniform(-10, 10))
        T = make_T(R, c - R @ board.center_m)
        if checks.codes(transform_points(T, board.sheet_outline())[None], transform_points(T, board.center_m)[None],
                        -T[None, :3, 2])[0] == 0:
            out.append(T)
    return out


@pytest.mark.parametrize("pair, n, chunk", [(("K0", "K1"), 16, None), (("K1", "K2"), 5, 3), (("K2", "K3"), 64, 1),
                                            (("K0", "K1"), 40, 7)])
def test_draws_checked_in_chunks_are_those_drawn_one_at_a_time(rig, pair, n, chunk):
    """The same poses bit for bit, and the generator left in the same state: the next pair's
    draws from a shared generator (the network capture's) are the same too."""
    ref_rng, rng = np.random.default_rng(11), np.random.default_rng(11)
    ref = _one_draw_at_a_time(rig, *pair, n, ref_rng)
    got = pair_board_poses(rig, *pair, n, rng, chunk=chunk)
    assert len(got) == len(ref) == n
    for T, T_ref in zip(got, ref):
        np.testing.assert_array_equal(T, T_ref)
    assert rng.bit_generator.state == ref_rng.bit_generator.state


def test_a_pair_with_no_overlap_tries_every_draw_in_chunks(rig):
    rng, ref_rng = np.random.default_rng(5), np.random.default_rng(5)
    with pytest.raises(KinectnetError, match=r"found 0 of 1 board poses .* after 300 draws"):
        pair_board_poses(rig, "K3", "K4", 1, rng, max_tries=300, chunk=64)
    ref_rng.uniform(size=300 * 6)
    assert rng.bit_generator.state == ref_rng.bit_generator.state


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
