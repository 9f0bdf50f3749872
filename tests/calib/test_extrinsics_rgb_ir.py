"""T_rgb_ir from Eq. 1: the rotation mean, the robust combination over pairs, the refinement on
exact corners, and too few pairs refused."""
import numpy as np
import pytest

from calib.corners import board_object_points
from calib.errors import NotEnoughViewsError
from calib.extrinsics_rgb_ir import calibrate_rgb_ir, combine_pairs, joint_refine, rotation_mean
from calib.transforms import R_from_euler_xyz_deg, make_T, pose_error, rotation_angle_deg, transform_points
from scenes.board_poses import sample_board_poses
from scenes.paper_rig import paper_kinect
from scenes.targets import PAPER_BOARD
from tests import seeds

OBJ = board_object_points((8, 6), 0.036)


def test_rotation_mean_and_robust_combination():
    rng = seeds.rng(0)
    R0 = R_from_euler_xyz_deg(3, -2, 10)
    Rs = [R0 @ R_from_euler_xyz_deg(*rng.normal(0, 0.05, 3)) for _ in range(50)]
    # 50 rotations 0.05° apart per axis: the mean's error over 11 seeds (bench/seed_spread.py)
    # 0.002–0.022°, the test's own 0.018°; was < 0.02°
    assert rotation_angle_deg(rotation_mean(np.stack(Rs)), R0) < 0.03
    per_pair = {f"p{i}": make_T(R, [0.025, 0, 0] + rng.normal(0, 1e-4, 3)) for i, R in enumerate(Rs)}
    per_pair["bad"] = make_T(R0 @ R_from_euler_xyz_deg(0, 0, 180), [0.3, 0.1, 0])  # a flipped board
    T, rejected, spread_mm, spread_deg = combine_pairs(per_pair)
    assert rejected == ["bad"]
    assert rotation_angle_deg(T, R0) < 0.03 and np.linalg.norm(T[:3, 3] - [0.025, 0, 0]) < 1e-4
    assert spread_mm < 0.5 and spread_deg < 0.2


def _exact_pairs(k, n, seed):
    """n board poses in the IR camera and the corners both cameras see of them, exact."""
    ir, rgb, T_ir, T_rgb = {}, {}, {}, {}
    for i, T in enumerate(sample_board_poses(n, PAPER_BOARD, k.ir, seeds.rng(seed))):
        name = f"p{i:02d}"
        T_ir[name], T_rgb[name] = T, k.T_rgb_ir @ T
        ir[name] = k.ir.project(transform_points(T, OBJ))
        rgb[name] = k.rgb.project(transform_points(T_rgb[name], OBJ))
    return ir, rgb, T_ir, T_rgb


def test_exact_corners_give_the_true_T_rgb_ir_before_and_after_the_refinement():
    k = paper_kinect("K1")
    ext = calibrate_rgb_ir(OBJ, *_exact_pairs(k, 8, seed=5), k.ir, k.rgb, "K1")
    assert ext.rejected == [] and ext.spread_mm < 1e-9 and ext.spread_deg < 1e-4
    dt, dr = pose_error(ext.T_rgb_ir_eq1, k.T_rgb_ir)
    assert dt < 1e-12 and dr < 1e-4     # Eq. 1 is exact on exact poses (m; degrees, arccos's floor ≈ 2e-6)
    dt, dr = pose_error(ext.T_rgb_ir, k.T_rgb_ir)
    assert dt < 1e-6 and dr < 1e-4 and ext.refined_rms_px < 1e-3   # stereoCalibrate on exact corners


def test_fewer_than_three_pairs_in_both_cameras_are_refused_naming_the_sensor_and_count():
    k = paper_kinect("K1")
    ir, rgb, T_ir, T_rgb = _exact_pairs(k, 4, seed=5)
    del rgb["p00"], T_ir["p01"]                  # two pairs lack one camera's half: 2 left
    with pytest.raises(NotEnoughViewsError, match=r"K7: RGB↔IR extrinsics need at least 3 pairs .* found 2"):
        calibrate_rgb_ir(OBJ, ir, rgb, T_ir, T_rgb, k.ir, k.rgb, "K7")
    with pytest.raises(NotEnoughViewsError, match=r"K7: the joint refinement needs at least 3 pairs, found 2"):
        joint_refine(OBJ, ir, rgb, ["p02", "p03"], k.ir, k.rgb, "K7")


def test_the_refinements_leave_the_cameras_they_start_from_as_they_were():
    """OpenCV's stereoCalibrate writes the coefficients it ends with into the arrays it is given:
    the joint refinement (intrinsics free) once rewrote the separate calibrations' distortion,
    which the report then showed as Zhang's. The models' coefficients are read-only, and both
    refinements start from copies. Made to fail by passing the models' own arrays (OpenCV then
    refuses them) and, with them writable again, by the joint refinement changing them."""
    k = paper_kinect("K1")
    ir, rgb, T_ir, T_rgb = _exact_pairs(k, 8, seed=5)
    rng = seeds.rng(6)
    noisy = {c: {n: v + rng.normal(0, 0.1, v.shape) for n, v in d.items()} for c, d in (("ir", ir), ("rgb", rgb))}
    # start away from the truth, so that the joint solve moves the coefficients
    start_ir = type(k.ir)(k.ir.width, k.ir.height, k.ir.fx, k.ir.fy, k.ir.cx, k.ir.cy, k.ir.dist * 0.8)
    start_rgb = type(k.rgb)(k.rgb.width, k.rgb.height, k.rgb.fx, k.rgb.fy, k.rgb.cx, k.rgb.cy, k.rgb.dist * 1.2)
    before = (start_ir.dist.copy(), start_rgb.dist.copy())
    calibrate_rgb_ir(OBJ, noisy["ir"], noisy["rgb"], T_ir, T_rgb, start_ir, start_rgb, "K1")
    joint = joint_refine(OBJ, noisy["ir"], noisy["rgb"], sorted(ir), start_ir, start_rgb, "K1")
    assert not np.array_equal(joint.ir.dist, before[0]) and not np.array_equal(joint.rgb.dist, before[1])
    assert np.array_equal(start_ir.dist, before[0]) and np.array_equal(start_rgb.dist, before[1])
    with pytest.raises(ValueError, match="read-only"):
        start_ir.dist[0] = 0.0
