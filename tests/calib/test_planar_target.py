"""The planar-target experiment (paper §4.2 / Fig. 6) against rendered truth.

The 60 × 25 cm target 60 cm in front of each of K0–K4, square to the IR optical axis and
turned 2° about it (a hand-placed target is never aligned with the pixel rows to a fraction of
a degree; the turn lets the edge fits resolve sub-pixel positions), a room wall 1.5 m away.

Tolerances, where a reader sees them:
- EXACT_DEPTH_TOL_MM: with a perfect depth silhouette (the true surface through the chip's own
  raw quantisation) and the calibrated (true) model, width and height within 1 mm;
- EDGE_TOL_PX: from the simulated PS1080's raw depth, under two pixels per edge (5 px at 60 cm
  ≈ 5 mm): the chip's correlation window lends depth to pixels just outside the target and
  loses some just inside, a bias no depth-only measurement can undo. With issue 16's sensor (the
  projector's glow under the dots, the surface-aware gain) the target comes out narrower: over
  7 seeds × 5 sensors (bench/seed_spread.py) the width −1.7 … −3.9 mm (K0 the worst: the edges
  along the matching direction, where the glow's brightness step at the target's outline meets
  the projector's shadow on one side), the height within 1.2 mm; before it the worst was 1.90 px.
  Real Kinects: the paper (§4.2, Fig. 6) finds the calibrated size "approximately the same" as
  the target; Herrera's set has no outline to measure the edge on (docs/fidelity.md);
- ROLL_TOL_DEG: the target's turn about the optical axis from the depth edges: worst 0.31° over
  7 seeds × 5 sensors (0.25° before issue 16's sensor);
- DIFF_TOL_MM: the change from calibrated to OpenNI-default intrinsics is what the two lens
  models predict for the target's edges, within 0.3 mm.
"""
import numpy as np
import pytest

from calib.camera import CameraModel
from calib.errors import ImageInputError
from calib.planar_target import (OPENNI_DEFAULT_DEPTH_INTRINSICS, OPENNI_DEFAULT_FOCAL_PX, fit_plane,
                                 measure_planar_target, planar_target_experiment)
from calib.transforms import R_from_euler_xyz_deg, make_T, transform_points
from scenes.geometry import wall
from scenes.paper_rig import SENSOR_NAMES, paper_kinect
from scenes.scene import Scene
from scenes.targets import PlanarTarget
from tests import seeds

DISTANCE_M = 0.60
ROLL_DEG = 2.0
EXACT_DEPTH_TOL_MM = 1.0
EDGE_TOL_PX = 5.0
ROLL_TOL_DEG = 0.4
DIFF_TOL_MM = 0.3
TARGET = PlanarTarget()


def test_openni_defaults():
    c = OPENNI_DEFAULT_DEPTH_INTRINSICS
    assert abs(OPENNI_DEFAULT_FOCAL_PX - 575.8157) < 1e-4
    assert (c.width, c.height) == (640, 480)
    assert c.fx == c.fy == OPENNI_DEFAULT_FOCAL_PX
    assert (c.cx, c.cy) == (319.5, 239.5)      # width/2 − 0.5, width·3/8 − 0.5 (ROS drivers)
    assert not c.has_distortion


def predicted_change_mm(kinect):
    """(width, height) change (mm) from the calibrated to the OpenNI intrinsics, from the lens
    models alone: the true edges (central 60 %) through the true model give pixels; the default
    pinhole model maps those pixel spans back at the same depth."""
    c, f = kinect.ir, OPENNI_DEFAULT_FOCAL_PX
    w, h = TARGET.width_m / 2, TARGET.height_m / 2
    s = np.linspace(-0.6, 0.6, 25)
    z = np.full(25, DISTANCE_M)
    span_u = c.project(np.stack([+w + 0 * s, s * h, z], 1))[:, 0] - c.project(np.stack([-w + 0 * s, s * h, z], 1))[:, 0]
    span_v = c.project(np.stack([s * w, +h + 0 * s, z], 1))[:, 1] - c.project(np.stack([s * w, -h + 0 * s, z], 1))[:, 1]
    return (np.mean(span_u) * DISTANCE_M / f - 2 * w) * 1e3, (np.mean(span_v) * DISTANCE_M / f - 2 * h) * 1e3


@pytest.fixture(scope="module")
def scene():
    T = make_T(R_from_euler_xyz_deg(0, 0, ROLL_DEG), [0.0, 0.0, DISTANCE_M])
    return Scene((TARGET.scene_object(T), wall([0, 0, 1.5], [0, 0, -1], 8, 8)))


@pytest.mark.parametrize("name", SENSOR_NAMES)
def test_planar_target_calibrated_vs_openni(name, scene, request):
    from sim.renderer import KinectRenderer
    kinect = paper_kinect(name)
    renderer = request.getfixturevalue("renderer_k1") if name == "K1" else KinectRenderer(kinect, name=name)
    frame = renderer.render(scene, np.eye(4), streams=("depth",), seed=seeds.seed(1))
    res = planar_target_experiment(frame.raw_depth, kinect, max_range_m=1.0)
    # the same target seen by a perfect chip: the true surface, quantised to raw as the chip does
    exact_raw = kinect.apply_depth_offset(kinect.depth.raw_from_z(frame.z_true.astype(np.float64)))
    exact = planar_target_experiment(exact_raw, kinect, max_range_m=1.0)
    pred_w, pred_h = predicted_change_mm(kinect)
    print(f"\n{res.table_row(name)}   (perfect depth: calibrated W {exact.calibrated_width_error_mm:+.2f} "
          f"H {exact.calibrated_height_error_mm:+.2f}; predicted OpenNI change W {pred_w:+.2f} H {pred_h:+.2f})")

    assert abs(res.calibrated.roll_deg - ROLL_DEG) < ROLL_TOL_DEG
    for what, err in (("width", exact.calibrated_width_error_mm), ("height", exact.calibrated_height_error_mm)):
        assert abs(err) <= EXACT_DEPTH_TOL_MM, f"{name}: {what} from perfect depth off by {err:+.2f} mm"
    edge_tol = {"width": EDGE_TOL_PX * DISTANCE_M / kinect.ir.fx * 1e3,
                "height": EDGE_TOL_PX * DISTANCE_M / kinect.ir.fy * 1e3}
    for what, err in (("width", res.calibrated_width_error_mm), ("height", res.calibrated_height_error_mm)):
        assert abs(err) <= edge_tol[what], f"{name}: calibrated {what} off by {err:+.2f} mm > {edge_tol[what]:.2f} mm"

    d_w = res.openni_width_mm - res.calibrated_width_mm
    d_h = res.openni_height_mm - res.calibrated_height_mm
    assert abs(d_w - pred_w) <= DIFF_TOL_MM, f"{name}: OpenNI width change {d_w:+.2f} mm, lens models say {pred_w:+.2f}"
    assert abs(d_h - pred_h) <= DIFF_TOL_MM, \
        f"{name}: OpenNI height change {d_h:+.2f} mm, lens models say {pred_h:+.2f}"
    # Where the default model is wrong by more than 1 % at the target's edges, the size changes
    # by more than 1 mm. That is the focal length *with* the lens distortion: K4's fx is 1.02 %
    # above 575.8 px, but its barrel distortion at the edges takes back 0.86 %, and its width
    # changes by < 1 mm.
    for d, pred, size in ((d_w, pred_w, TARGET.width_m), (d_h, pred_h, TARGET.height_m)):
        if abs(pred) > 0.01 * size * 1e3:
            assert abs(d) > 1.0, f"{name}: OpenNI defaults change the size by only {d:+.2f} mm"


# --- the measurement on synthetic points -----------------------------------------------------
def synthetic_target(camera: CameraModel, T_cam_target, width=0.60, height=0.25):
    """Exact points of a rectangle seen at every pixel centre of ``camera`` (no quantisation)."""
    uv = camera.pixel_grid().reshape(-1, 2)
    d = camera.rays(uv, normalize=False)
    n, o = T_cam_target[:3, 2], T_cam_target[:3, 3]
    t = (n @ o) / (d @ n)
    P = d * t[:, None]
    local = transform_points(np.linalg.inv(T_cam_target), P)
    inside = (np.abs(local[:, 0]) <= width / 2) & (np.abs(local[:, 1]) <= height / 2)
    return P[inside], uv[inside]


@pytest.mark.parametrize("roll_deg,yaw_deg,z", [(3.0, 0.0, 0.62), (-4.0, 15.0, 0.8)])
def test_measure_is_robust_to_edge_outliers(roll_deg, yaw_deg, z):
    cam = paper_kinect("K3").ir
    T = make_T(R_from_euler_xyz_deg(0, yaw_deg, roll_deg), [0.01, -0.02, z])
    P, uv = synthetic_target(cam, T)
    rng = seeds.rng(4)
    # flying points: 1 % of the points pushed 5–30 cm off the plane
    fly = rng.random(len(P)) < 0.01
    P = P.copy()
    P[fly] *= (1 + rng.uniform(0.1, 0.5, fly.sum()))[:, None]
    # ragged edge: 5 % of the rows run on 4 px beyond the right edge, in the target's plane
    rows = np.unique(uv[:, 1])
    spill_rows = rng.choice(rows, len(rows) // 20, replace=False)
    extra_P, extra_uv = [], []
    n, o = T[:3, 2], T[:3, 3]
    for r in spill_rows:
        u_end = uv[uv[:, 1] == r, 0].max()
        e_uv = np.stack([u_end + np.arange(1, 5), np.full(4, r)], 1).astype(float)
        d = cam.rays(e_uv, normalize=False)
        extra_P.append(d * ((n @ o) / (d @ n))[:, None])
        extra_uv.append(e_uv)
    P = np.concatenate([P] + extra_P)
    uv = np.concatenate([uv] + extra_uv)
    s = measure_planar_target(P, uv, image_size=cam.size)
    assert abs(s.width_m - 0.60) < 0.3e-3, f"width {s.width_m * 1e3:.2f} mm"
    assert abs(s.height_m - 0.25) < 0.3e-3, f"height {s.height_m * 1e3:.2f} mm"
    assert abs(abs(s.roll_deg) - abs(roll_deg)) < 0.2
    assert not s.plane.inliers[np.nonzero(fly)[0]].any()
    np.testing.assert_allclose(abs(s.plane.normal @ T[:3, 2]), 1.0, atol=1e-9)


def test_target_cut_by_the_image_border():
    cam = paper_kinect("K3").ir
    P, uv = synthetic_target(cam, make_T(np.eye(3), [0.08, 0.0, 0.6]))      # right edge out of view
    with pytest.raises(ImageInputError, match="right edge on the image border"):
        measure_planar_target(P, uv, image_size=cam.size)


def test_fit_plane_rejects_outliers():
    rng = seeds.rng(1)
    xy = rng.uniform(-0.3, 0.3, (2000, 2))
    P = np.c_[xy, 0.8 + 0.1 * xy[:, 0] - 0.2 * xy[:, 1] + rng.normal(0, 3e-4, 2000)]
    P[:40, 2] += 0.05
    fit = fit_plane(P)
    n_true = np.array([0.1, -0.2, -1.0]) / np.linalg.norm([0.1, -0.2, -1.0])
    assert abs(abs(fit.normal @ n_true) - 1) < 1e-5 and fit.normal @ fit.centre < 0
    assert not fit.inliers[:40].any() and fit.inliers[40:].mean() > 0.99
    assert fit.rms_m < 4e-4


def test_bad_input():
    with pytest.raises(ImageInputError, match=r"points \(N, 3\) and pixels \(N, 2\)"):
        measure_planar_target(np.zeros((10, 3)), np.zeros((9, 2)))
    with pytest.raises(ImageInputError, match="at least 3 finite points"):
        fit_plane(np.full((5, 3), np.nan))
    k = paper_kinect("K0")
    with pytest.raises(ImageInputError, match="found 0 depth points"):
        planar_target_experiment(np.full((480, 640), 2047, np.uint16), k)
    with pytest.raises(ImageInputError, match="dtype float64"):
        planar_target_experiment(np.zeros((480, 640)), k)
