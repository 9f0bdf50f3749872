"""Fixtures of the calib tests: a three-sensor rig with full-mantissa values (the rig file's
round trips and the rig's own checks), and the covariances they give its sensors."""
import numpy as np
import pytest

from calib.camera import CameraModel
from calib.kinect import DepthModel, KinectModel
from calib.rig import Rig, RigSensor
from calib.transforms import R_from_rotvec, look_at, make_T


def make_camera(rng, fx):
    """A camera with full-mantissa random values, so that any loss of precision shows."""
    return CameraModel(640, 480, fx + rng.uniform(-3, 3), fx + rng.uniform(-3, 3),
                       319.5 + rng.uniform(-8, 8), 239.5 + rng.uniform(-8, 8),
                       [rng.uniform(-0.2, 0.2), rng.uniform(-0.6, 0.6), rng.uniform(-2e-3, 2e-3),
                        rng.uniform(-2e-3, 2e-3), rng.uniform(-1, 1)])


@pytest.fixture
def rig():
    rng = np.random.default_rng(2024)
    sensors = []
    poses = {"K0": look_at([-1.7, 0.4, 0.3], [0.2, 3.1, -0.9]),
             "K1": np.eye(4),
             "K2": make_T(R_from_rotvec([0.3, -1.1, 0.2]), [2.2, -0.3, 0.05])}
    for i, (name, T) in enumerate(poses.items()):
        kin = KinectModel(
            ir=make_camera(rng, 584.0), rgb=make_camera(rng, 522.0),
            T_rgb_ir=make_T(R_from_rotvec(rng.normal(0, 0.003, 3)), [-0.025 + rng.normal(0, 1e-3), 1e-4, -3e-4]),
            depth=DepthModel(focal_px=580.0 + rng.uniform(-4, 4), baseline_m=0.075 + rng.normal(0, 1e-4),
                             doff=1090.0 + rng.uniform(-5, 5), reference_distance_m=1.2,
                             min_range_m=0.5, max_range_m=4.0, offset_px=(5.0, 4.0 + 0.25 * i)))
        sensors.append(RigSensor(name, kin, T, serial=None if i == 1 else f"A00{i}36{i}A0860204{i}A"))
    return Rig(tuple(sensors), reference="K1", T_world_ref=look_at([0, -3.0, 1.5], [0.1, 2.0, 0.8]), name="test-rig")


def random_covariance(rng, rank=6):
    """A full-mantissa PSD covariance, ~1 mrad and ~mm, exactly symmetric."""
    A = rng.normal(size=(6, rank)) * np.array([1e-3, 2e-3, 5e-4, 1e-3, 3e-3, 2e-3])[:, None]
    C = A @ A.T
    return 0.5 * (C + C.T)  # addition commutes: bit-exact symmetry whatever BLAS did
