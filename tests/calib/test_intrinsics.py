"""Corner numbering, Zhang calibration modes, and their bad input (Eq. 1: test_extrinsics_rgb_ir.py)."""
import numpy as np
import pytest

from calib.corners import board_object_points, canonical_order
from calib.errors import ImageSetError, NotEnoughViewsError
from calib.evaluation import camera_errors
from calib.intrinsics import BoardViews, calibrate_intrinsics, detect_board_views
from calib.internal import check_pairs
from calib.transforms import rotation_angle_deg, transform_points
from scenes.board_poses import sample_board_poses
from scenes.paper_rig import paper_kinect
from scenes.targets import PAPER_BOARD
from tests import seeds

OBJ = board_object_points((8, 6), 0.036)


def projected_views(camera, poses, noise_px=0.0, seed=0):
    rng = seeds.rng(seed)
    v = BoardViews("test camera", camera.size)
    for i, T in enumerate(poses):
        v.corners[f"v{i:03d}"] = camera.project(transform_points(T, OBJ)) + rng.normal(0, noise_px, (48, 2))
    return v


def test_canonical_order_undoes_opencvs_180_degree_ambiguity():
    k = paper_kinect("K1")
    for T in sample_board_poses(30, PAPER_BOARD, k.ir, seeds.rng(2)):
        truth = k.ir.project(transform_points(T, OBJ))
        np.testing.assert_allclose(canonical_order(truth, (8, 6)), truth)          # upright: kept
        np.testing.assert_allclose(canonical_order(truth[::-1], (8, 6)), truth)    # reversed: fixed
        # the RGB camera of the same pair numbers the board the same way
        rgb = k.rgb.project(transform_points(k.T_rgb_ir @ T, OBJ))
        np.testing.assert_allclose(canonical_order(rgb[::-1], (8, 6)), rgb)


def test_a_wrong_order_would_ruin_eq1():
    """Why the numbering matters: one reversed RGB view turns its Eq. 1 estimate by 180°."""
    k = paper_kinect("K1")
    T = sample_board_poses(1, PAPER_BOARD, k.ir, seeds.rng(4))[0]
    import cv2
    rgb = k.rgb.project(transform_points(k.T_rgb_ir @ T, OBJ))
    ok, r, t = cv2.solvePnP(OBJ, rgb[::-1].copy(), k.rgb.K, k.rgb.dist)
    from calib.transforms import R_from_rotvec
    assert rotation_angle_deg(R_from_rotvec(r.ravel()), (k.T_rgb_ir @ T)[:3, :3]) > 170


def test_zhang_on_exact_corners_recovers_the_model():
    k = paper_kinect("K3")
    poses = sample_board_poses(40, PAPER_BOARD, k.ir, seeds.rng(1))
    res = calibrate_intrinsics(projected_views(k.ir, poses), OBJ, "robust")
    e = camera_errors(res.camera, k.ir)
    assert abs(e["fx_pct"]) < 1e-4 and abs(e["cx_px"]) < 1e-3 and e["mapping_px"] < 1e-3
    assert res.rms_px < 1e-4 and len(res.views_used) == 40 and res.std is not None


def test_robust_mode_rejects_a_bad_view_and_paper_mode_reports_trials():
    k = paper_kinect("K0")
    poses = sample_board_poses(40, PAPER_BOARD, k.ir, seeds.rng(3))
    v = projected_views(k.ir, poses, noise_px=0.05)
    v.corners["v007"] = v.corners["v007"] + seeds.rng(9).normal(0, 3.0, (48, 2))  # a misdetection
    res = calibrate_intrinsics(v, OBJ, "robust")
    assert "v007" in res.views_rejected and "v007" not in res.views_used
    assert "reprojection error" in res.views_rejected["v007"]
    paper = calibrate_intrinsics(v, OBJ, "paper", seeds.rng(0), n_trials=4, n_views=30)
    assert len(paper.trials) == 4 and all(len(t.views) == 30 for t in paper.trials)
    assert paper.rms_px == min(t.rms_px for t in paper.trials)


def test_not_enough_views_names_camera_and_counts():
    v = BoardViews("sensor K2 IR", (640, 480), {}, ["a.png", "b.png"])
    with pytest.raises(NotEnoughViewsError, match=r"sensor K2 IR.*at least 8 views.*0 of 2.*not found: a.png, b.png"):
        calibrate_intrinsics(v, OBJ, "robust")
    k = paper_kinect("K2")
    few = projected_views(k.ir, sample_board_poses(12, PAPER_BOARD, k.ir, seeds.rng(1)))
    with pytest.raises(NotEnoughViewsError, match=r"10 trials of 30.*at least 30 views.*found it in 12 of 12"):
        calibrate_intrinsics(few, OBJ, "paper")


def test_images_without_a_board_are_named_and_mixed_sizes_refused():
    blank = np.full((480, 640), 100, np.uint8)
    v = detect_board_views({"empty_1": blank, "empty_2": blank}, (8, 6), "K1 ir")
    assert v.missing == ["empty_1", "empty_2"] and not v.corners
    with pytest.raises(ImageSetError, match=r"different sizes.*640×480: a.*1280×1024: b"):
        detect_board_views({"a": blank, "b": np.zeros((1024, 1280), np.uint8)}, (8, 6), "K1 ir")


def test_unpaired_ir_and_rgb_sets_are_refused():
    img = np.zeros((4, 4), np.uint8)
    with pytest.raises(ImageSetError, match=r"sensor K4.*1 IR without RGB \(v2\).*1 RGB without IR \(v9\)"):
        check_pairs({"v1": img, "v2": img}, {"v1": img, "v9": img}, "K4")
