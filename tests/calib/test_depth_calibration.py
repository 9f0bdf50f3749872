"""calib.depth_calibration: a unit's depth model and disparity distortion from board views.

Three levels of truth: synthetic observations drawn from a known model (the estimator alone),
renders of a sensor whose depth model differs from the nominal one (the estimator on the
simulator's depth, poses from the truth), and Herrera's real set against its published model
(skipped without it, ``bench/fetch_real_kinect.py``).
"""
import dataclasses
import os
from pathlib import Path

import numpy as np
import pytest

from calib.depth_calibration import (D_REF_KDU, BoardDepthObservation, calibrate_depth, observation_from_view)
from calib.errors import ImageInputError, ModelError, NotEnoughViewsError
from tests import seeds

DC = np.array([3.1216, -0.002855])       # Herrera's unit
ALPHA1 = 0.0029
SIZE = (640, 480)


def _beta(uv):
    """A distortion of real magnitude (kdu at d = 600): a bowl with a tilt, ≈ 2 kdu at the corners."""
    x = (uv[:, 0] - 319.5) / 319.5
    y = (uv[:, 1] - 239.5) / 239.5
    return 1.5 * (x * x + y * y) - 0.6 * x + 0.3 * y


def _synthetic(seed, dists=(0.7, 0.9, 1.2, 1.6, 2.0, 2.5, 3.0), noise_kdu=0.6):
    rng = seeds.rng(seed)
    obs = []
    for i, z in enumerate(dists):
        uv = np.stack([rng.uniform(0, 639, 4000), rng.uniform(0, 479, 4000)], 1)
        zz = z * (1 + rng.uniform(-0.1, 0.1, len(uv)))           # a tilted board's spread of z
        d_true = (1 / zz - DC[0]) / DC[1]
        d = d_true - _beta(uv) * np.exp(-ALPHA1 * (d_true - D_REF_KDU))
        obs.append(BoardDepthObservation(f"v{i}", np.round(d + rng.normal(0, noise_kdu, len(d))), zz, uv, SIZE))
    return obs


@pytest.mark.parametrize("seed", [0, 1])
def test_recovers_a_known_model_and_distortion(seed):
    """Observations drawn from a known dc, distortion and decay (noise 0.6 kdu, quantised).
    Over seeds 0–5: dc within 0.021 %, β at the corners within 0.19 kdu, α1 0.0025–0.0032
    (true 0.0029). Bounds with margin: 0.05 %, 0.4 kdu, ±30 %."""
    c = calibrate_depth(_synthetic(seeds.seed(seed)), 3, bootstrap=0)
    assert np.all(np.abs(c.dc / DC - 1) < 5e-4), f"dc {c.dc}, true {DC}"
    corners = np.array([[0, 0], [639, 0], [0, 479], [639, 479], [320, 240]], float)
    assert np.max(np.abs(c.beta_at(corners) - _beta(corners))) < 0.4
    assert abs(c.alpha1 / ALPHA1 - 1) < 0.3


def test_a_common_distance_scale_is_in_dc_sigma():
    """Boards whose poses came through a focal 0.2 % long lie 0.2 % too far: dc comes out ≈ 0.2 %
    low, which the bootstrap over views cannot see (its σ ≈ 0.02 %); given that focal's σ as the
    scale's, dc_sigma holds it (and keeps the bootstrap's part apart)."""
    scale = 0.002
    obs = [dataclasses.replace(o, z_board=o.z_board * (1 + scale)) for o in _synthetic(seeds.seed(0))]
    plain = calibrate_depth(obs, 3, bootstrap=30)
    c = calibrate_depth(obs, 3, bootstrap=30, scale_sigma=scale)
    err = np.abs(c.dc / DC - 1)
    assert np.all(err > 0.5 * scale) and np.all(np.abs(plain.dc - DC) > 3 * plain.dc_sigma), (err, plain.dc_sigma)
    np.testing.assert_allclose(c.dc_sigma, np.hypot(plain.dc_sigma, np.abs(c.dc) * scale))
    np.testing.assert_array_equal(c.dc_sigma_views, plain.dc_sigma)
    assert np.all(np.abs(c.dc - DC) < 2 * c.dc_sigma) and c.scale_sigma == scale
    assert np.array_equal(calibrate_depth(obs, 3, bootstrap=30, scale_sigma=float("nan")).dc_sigma, plain.dc_sigma)
    with pytest.raises(ModelError, match="scale_sigma"):
        calibrate_depth(obs, 3, bootstrap=0, scale_sigma=-0.1)


def test_without_distortion_the_model_alone_takes_the_distortion_into_dc():
    """The same observations fitted with the depth model only: the distortion's depth
    dependence goes into dc (−0.18 % on seed 0, against −0.012 % with the distortion fitted) —
    the reason to fit it."""
    obs = _synthetic(seeds.seed(0))
    with_d = calibrate_depth(obs, 3, bootstrap=0)
    without = calibrate_depth(obs, -1, bootstrap=0)
    assert np.max(np.abs(without.dc / DC - 1)) > 5 * np.max(np.abs(with_d.dc / DC - 1))


@pytest.fixture(scope="module")
def rendered_unit():
    """A paper-rig sensor whose unit has f·b 2 % above nominal and doff 4 kdu higher, seven
    board views at 0.7–3.0 m tilted up to 20°, poses from the truth."""
    from calib.kinect import DepthModel
    from calib.transforms import R_from_rotvec, make_T
    from kinectnet.fidelity import interior_rect, pattern_rect
    from kinectnet.scenarios import board_scene_objects
    from scenes.rigs import get_rig
    from scenes.scene import Scene
    from scenes.targets import Checkerboard
    from sim.renderer import KinectRenderer
    rig = get_rig("paper")
    k = rig.kinect("K1")
    Tw = rig.T_world_sensor("K1")
    d0 = k.depth
    true = DepthModel(focal_px=d0.focal_px, baseline_m=d0.baseline_m * 1.02, doff=d0.doff + 4.0)
    unit = dataclasses.replace(k, depth=true)
    r = KinectRenderer(unit, name="K1")
    board = Checkerboard()
    region = interior_rect(pattern_rect(board.squares, board.square_size_m))
    rng = seeds.rng(0)
    obs, noise = [], []
    for i, dist in enumerate((0.7, 0.9, 1.2, 1.5, 1.9, 2.4, 3.0)):
        R = R_from_rotvec(np.radians([rng.uniform(-20, 20), rng.uniform(-20, 20), 0.0]))
        T_ir_b = make_T(R, np.array([0.0, 0.0, dist]) - R @ board.center_m)
        f = r.render(Scene(board_scene_objects(Tw, Tw @ T_ir_b, board), ()), Tw, ("depth",), seed=seeds.seed(100 + i))
        o = observation_from_view(f"K1/{i}", unit.undo_depth_offset(f.raw_depth), unit.ir, T_ir_b, region)
        obs.append(o)
        # against the true model, unquantised: the floor holds the 11-bit step as the fit's residual does
        noise.append(o.raw - (true.doff - 8.0 * true.disparity_from_z(o.z_board)))
    res = np.concatenate(noise)
    floor = 1.4826 * np.median(np.abs(res - np.median(res)))
    tdc = np.array([true.doff / (8 * true.fb), -1 / (8 * true.fb)])
    return obs, tdc, floor


def test_renders_recover_the_units_depth_model(rendered_unit):
    """On renders of a unit 2 % off the nominal model. Over seeds 0–2 (views and noise), with
    issue 16's sensor: dc within 0.003–0.038 %, bootstrap σ 0.02–0.03 %, the residual 0.99–1.00 ×
    the noise floor (the true model's); before it 0.04–0.13 %, σ 0.09–0.21 %. Bounds: 0.25 %, the
    error within 3σ, the residual ≤ 1.2× the floor."""
    obs, tdc, floor = rendered_unit
    c = calibrate_depth(obs, 3, bootstrap=20)
    rel = np.abs(c.dc / tdc - 1)
    print(f"\ndc error {100 * (c.dc / tdc - 1)} %, bootstrap σ {100 * c.dc_sigma / np.abs(tdc)} %, "
          f"residual {c.residual_kdu:.2f} kdu, noise floor {floor:.2f} kdu")
    assert np.all(rel < 2.5e-3), f"dc {c.dc}, true {tdc}: {rel * 100} %"
    assert np.all(np.abs(c.dc - tdc) <= 3 * c.dc_sigma + 1e-4 * np.abs(tdc)), (c.dc, tdc, c.dc_sigma)
    assert c.residual_kdu <= 1.2 * floor, f"residual {c.residual_kdu:.2f} kdu, noise floor {floor:.2f} kdu"
    nominal = np.array([3.3309495161, -0.0030711016])
    assert np.all(np.abs(nominal / tdc - 1) > 5 * rel)     # the unit is far from nominal: there is something to find


REAL_DIR = os.environ.get("KINECTNET_REAL_KINECT_DIR")


@pytest.mark.skipif(not REAL_DIR or not (Path(REAL_DIR) / "small_set.yml").is_file(),
                    reason="real Kinect v1 subset not present: clone github.com/PyojinKim/Kinect_calibration_toolbox, "
                           "run `python bench/fetch_real_kinect.py CLONE` and set KINECTNET_REAL_KINECT_DIR")
def test_real_subset_gives_the_published_model():
    """Herrera's 12-view subset: the depth model alone within 0.32 % / 0.26 % of the published dc
    (bound 1 %); with the distortion, z at the image centre within 0.27 % of the published model
    (with its per-pixel map) up to 1.8 m (bound 0.5 %)."""
    from hardware.herrera_set import read_herrera_set
    from kinectnet.fidelity import interior_rect, views_from_herrera_set
    hs = read_herrera_set(REAL_DIR)
    cal = hs.calibration
    views, _ = views_from_herrera_set(hs)
    obs = []
    for v in views:
        obs.append(observation_from_view(v.name, hs.view(v.name.split(":", 1)[1]).raw(), cal.depth_camera,
                                         v.T_cam_board, interior_rect(v.pattern_rect_m)))
    alone = calibrate_depth(obs, -1, bootstrap=0)
    assert np.all(np.abs(alone.dc / np.asarray(cal.dc) - 1) < 0.01), (alone.dc, cal.dc)
    full = calibrate_depth(obs, 3, bootstrap=0)
    w, h = cal.depth_camera.size
    img = np.full((h, w), 2047, np.uint16)
    for d in (500, 700, 900):
        img[h // 2, w // 2] = d
        z_pub = cal.z_from_raw(img, undistort=True)[h // 2, w // 2]
        z_fit = full.z_from_raw(img)[h // 2, w // 2]
        assert abs(z_fit / z_pub - 1) < 0.005, (d, z_fit, z_pub)


# --- bad input ---------------------------------------------------------------------------------
def _camera():
    from calib.camera import CameraModel
    return CameraModel(640, 480, 580.0, 580.0, 319.5, 239.5)


def _facing(z):
    from calib.transforms import make_T
    return make_T(np.eye(3), [-0.2, -0.15, z])


def test_a_depth_image_of_the_wrong_size_names_the_view():
    with pytest.raises(ImageInputError, match=r"view 7.*\(480, 632\).*\(480, 640\)"):
        observation_from_view("view 7", np.zeros((480, 632), np.uint16), _camera(), _facing(1.0), (0, 0.4, 0, 0.3))


def test_a_board_without_depth_names_the_view_and_the_counts():
    with pytest.raises(ImageInputError, match=r"view 3: the board has 0 pixels with depth of \d+"):
        observation_from_view("view 3", np.full((480, 640), 2047, np.uint16), _camera(), _facing(1.0), (0, 0.4, 0, 0.3))


def test_views_at_one_distance_cannot_separate_dc0_from_dc1():
    obs = _synthetic(seeds.seed(0), dists=(1.5, 1.55, 1.6))
    with pytest.raises(ModelError, match=r"too similar distances.*v0 1\.5\d m"):
        calibrate_depth(obs, 3, bootstrap=0)


def test_too_few_views():
    with pytest.raises(NotEnoughViewsError, match="2 board view"):
        calibrate_depth(_synthetic(seeds.seed(0), dists=(0.8, 2.5)), 3)


# --- the calibration in the depth model and the rig YAML ---------------------------------------
def test_the_fitted_model_and_distortion_go_into_the_depth_model_and_the_rig_yaml():
    """The depth model made from a fit gives the fit's z on a whole image, and the rig YAML's
    depth block keeps it (to its written digits)."""
    import yaml
    from calib.kinect import DepthModel
    from calib.rig_yaml import depth_from_dict, depth_to_dict
    c = calibrate_depth(_synthetic(seeds.seed(0)), 3, bootstrap=0)
    dm = c.depth_model(DepthModel(focal_px=585.0))
    rng = seeds.rng(1)
    img = rng.integers(480, 1000, (480, 640)).astype(np.uint16)
    img[::7, ::5] = 2047
    z_fit, z_dm = c.z_from_raw(img), dm.z_from_raw(img)
    assert np.array_equal(np.isnan(z_fit), img == 2047)
    assert np.nanmax(np.abs(z_dm / z_fit - 1)) < 1e-12
    back = depth_from_dict(yaml.safe_load(yaml.safe_dump(depth_to_dict(dm))), "rig.yaml", "sensors.K1.depth")
    assert back.distortion is not None and back.distortion.degree == 3
    assert np.nanmax(np.abs(back.z_from_raw(img) / z_dm - 1)) < 1e-9
    without = DepthModel(focal_px=585.0)
    assert "distortion" not in depth_to_dict(without)                 # the factory model writes none


def test_a_distorted_model_needs_the_whole_image():
    from calib.kinect import DepthModel
    c = calibrate_depth(_synthetic(seeds.seed(0)), 3, bootstrap=0)
    dm = c.depth_model(DepthModel())
    with pytest.raises(ImageInputError, match=r"640 × 480 depth images.*\(3,\)"):
        dm.z_from_raw(np.array([600, 700, 800]))


def test_a_distortion_block_with_the_wrong_coefficient_count_names_the_key():
    from calib.errors import RigFileError
    from calib.rig_yaml import depth_from_dict
    block = {"distortion": {"degree": 3, "beta_kdu": [0.1, 0.2, 0.3, 0.4, 0.5], "alpha1_per_kdu": 0.003}}
    with pytest.raises(RigFileError, match=r"sensors\.K2\.depth\.distortion\.beta_kdu.*9 numbers.*list of 5"):
        depth_from_dict(block, "rig.yaml", "sensors.K2.depth")
