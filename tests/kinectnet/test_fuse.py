"""kinectnet.fuse: the pieces of the uncertainty, on numbers with known answers (the whole command
runs in tests/kinectnet/test_technician_path.py)."""
from types import SimpleNamespace

import numpy as np
import pytest

from calib.rig import Rig, RigSensor
from calib.transforms import make_T, R_from_rotvec
from fusion.floor import Plane
from kinectnet.fuse import _moved_floor, _spread, pose_draws
from scenes.paper_rig import paper_kinect


def test_the_spread_is_the_draws_sigma_and_an_outlier_is_counted_not_in_it():
    rng = np.random.default_rng(1)
    v = rng.normal(2550.0, 6.0, 300)
    plain = _spread(v)
    # the MAD's σ of 300 normal draws: within ±15 % at 3 of its standard errors (≈ 5 %)
    assert plain["sigma_mm"] == pytest.approx(6.0, rel=0.15) and plain["outlier_draws"] == 0
    # one draw that found the wrong arch (as seen: 574 mm among 2556–2599 mm)
    bad = _spread(np.append(v[:-1], 574.0))
    assert bad["sigma_mm"] == pytest.approx(plain["sigma_mm"], rel=0.15)
    assert bad["outlier_draws"] == 1 and bad["outliers_mm"] == [574.0]
    assert _spread(np.array([1.0, 2.0]))["sigma_mm"] is None


def test_pose_draws_follow_the_rigs_covariance():
    k = paper_kinect("K1")
    C = np.diag([1e-6, 4e-6, 9e-6, 1e-5, 4e-5, 9e-6])
    T = make_T(R_from_rotvec([0.0, 0.3, 0.0]), [1.0, 0.0, 0.5])
    rig = Rig((RigSensor("A", k), RigSensor("B", k, T, pose_covariance=C)), "A")
    draws = pose_draws(rig, 4000, seed=3)
    assert all(set(d) == {"B"} for d in draws)       # the reference keeps its pose
    dt = np.array([d["B"][:3, 3] - T[:3, 3] for d in draws])
    from scipy.spatial.transform import Rotation
    dr = np.array([Rotation.from_matrix(d["B"][:3, :3] @ T[:3, :3].T).as_rotvec() for d in draws])
    np.testing.assert_allclose(np.var(np.c_[dr, dt], axis=0), np.diag(C), rtol=0.1)


def test_the_floor_moves_as_its_points_move():
    rng = np.random.default_rng(0)
    P = np.c_[rng.uniform(-2, 2, 800), 1.0 + rng.normal(0, 0.005, 800), rng.uniform(2, 4, 800)]
    nominal = Plane(np.array([0.0, -1.0, 0.0]), 1.0, 800, 0.005)        # y = 1 m, "up" is −y

    class Cloud:
        def __init__(self, p):
            self.points = p

        def with_poses(self, poses):
            return Cloud(poses["move"](self.points))

    floor = SimpleNamespace(calibration=SimpleNamespace(plane=nominal), cloud=Cloud(P))
    up_1cm = _moved_floor(floor, {"move": lambda p: p + [0.0, -0.01, 0.0]})
    np.testing.assert_allclose(up_1cm.normal, nominal.normal, atol=1e-9)
    assert up_1cm.distance(np.array([[0.0, 0.99, 3.0]]))[0] == pytest.approx(0.0, abs=1e-6)
    # tilted by 0.5° about the z axis through the points' centre: the plane tilts with them
    c = P.mean(axis=0)
    Tz = make_T(R_from_rotvec([0.0, 0.0, np.radians(0.5)]), [0, 0, 0])
    tilt = _moved_floor(floor, {"move": lambda p: (p - c) @ Tz[:3, :3].T + c})
    angle = np.degrees(np.arccos(tilt.normal @ nominal.normal))
    assert angle == pytest.approx(0.5, abs=0.02)
    assert tilt.distance(c[None])[0] == pytest.approx(nominal.distance(c[None])[0], abs=1e-6)
    # a floor file's plane is held fixed
    fixed = SimpleNamespace(calibration=SimpleNamespace(plane=nominal), cloud=None)
    assert _moved_floor(fixed, {"move": None}) is nominal
