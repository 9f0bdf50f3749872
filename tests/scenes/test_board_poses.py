"""Board poses as a person moves the board: 0.6–2.5 m, tilts ≤ 45°, the whole image covered."""
import numpy as np
import pytest

from calib.transforms import transform_points
from scenes.board_poses import PoseRanges, sample_board_poses
from scenes.paper_rig import paper_kinect
from scenes.targets import PAPER_BOARD


@pytest.fixture(scope="module")
def poses():
    k = paper_kinect("K0")
    return k, sample_board_poses(60, PAPER_BOARD, k.ir, np.random.default_rng(5), k.T_ir_rgb, k.rgb)


def test_ranges(poses):
    k, ps = poses
    for T in ps:
        centre = transform_points(T, PAPER_BOARD.center_m)
        assert 0.6 - 1e-9 <= np.linalg.norm(centre) <= 2.5 + 1e-9
        # tilt: angle between the board normal and the line of sight, ≤ 45° tilt + 15° roll has
        # no effect on it; two 45° tilts combine to at most ≈ 60°
        normal = T[:3, 2]
        los = centre / np.linalg.norm(centre)
        assert np.degrees(np.arccos(abs(normal @ los))) <= 61.0


def test_whole_sheet_in_both_images(poses):
    k, ps = poses
    for T in ps:
        pts = transform_points(T, PAPER_BOARD.sheet_outline())
        assert k.ir.contains(k.ir.project(pts)).all()
        p_rgb = transform_points(k.T_rgb_ir, pts)
        assert k.rgb.contains(k.rgb.project(p_rgb)).all()


def test_coverage_of_the_image(poses):
    """Over the set, board corners land in every cell of an 8×6 grid of the image."""
    k, ps = poses
    hits = np.zeros((6, 8), dtype=int)
    for T in ps:
        uv = k.ir.project(transform_points(T, PAPER_BOARD.corners()))
        i = np.clip((uv[:, 0] / 640 * 8).astype(int), 0, 7)
        j = np.clip((uv[:, 1] / 480 * 6).astype(int), 0, 5)
        np.add.at(hits, (j, i), 1)
    assert (hits > 0).all(), f"cells never covered:\n{hits}"


def test_deterministic_and_impossible():
    k = paper_kinect("K1")
    a = sample_board_poses(5, PAPER_BOARD, k.ir, np.random.default_rng(1))
    b = sample_board_poses(5, PAPER_BOARD, k.ir, np.random.default_rng(1))
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    from calib.errors import KinectnetError
    with pytest.raises(KinectnetError, match="no board pose"):
        sample_board_poses(1, PAPER_BOARD, k.ir, np.random.default_rng(1),
                           ranges=PoseRanges(distance_m=(0.05, 0.06)), max_tries=20)
