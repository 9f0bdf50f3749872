"""The rig's own checks: a sensor's pose covariance (shape, finite, symmetric, PSD, copied) and
its σ in degrees and mm, the reference's zero covariance and identity pose, names unique and
known, and the poses between sensors on a rig of known geometry."""
from dataclasses import replace as _replace

import numpy as np
import pytest

from calib.errors import ModelError
from calib.rig import Rig, RigSensor
from calib.transforms import R_from_euler_xyz_deg, make_T
from tests.calib.conftest import random_covariance


def test_pose_sigma_units(rig):
    C = np.diag([1e-6, 4e-6, 2.25e-6, 1e-6, 2.25e-6, 4e-6])  # 1, 2, 1.5 mrad; 1, 1.5, 2 mm
    s = _replace(rig.sensor("K2"), pose_covariance=C)
    rot_deg, t_mm = s.pose_sigma()
    assert np.allclose(rot_deg, [0.057295779513082325, 0.11459155902616465, 0.08594366926962348], rtol=1e-12, atol=0)
    assert np.allclose(t_mm, [1.0, 1.5, 2.0], rtol=1e-12, atol=0)
    assert rig.sensor("K2").pose_sigma() is None


def test_rig_sensor_covariance_validation(rig):
    s = rig.sensor("K2")
    C = random_covariance(np.random.default_rng(5))
    bad = {
        "shape": (np.eye(3), "expected a 6×6 matrix, found shape (3, 3)"),
        "nan": (np.where(np.eye(6) > 0, np.nan, 0.0), "finite"),
        "inf": (np.diag([np.inf] + [1.0] * 5), "finite"),
        "non-symmetric": (C + np.triu(np.full((6, 6), 1e-11 * np.abs(C).max()), 1), "symmetric"),
        "negative definite": (-C, "positive semi-definite"),
        "indefinite": (np.diag([1e-6, 1e-6, 1e-6, 1e-6, 1e-6, -1e-12]), "positive semi-definite"),
    }
    for what, (M, fragment) in bad.items():
        with pytest.raises(ModelError) as e:
            _replace(s, pose_covariance=M)
        assert str(e.value).startswith("sensor K2: pose_covariance: "), f"{what}: names the sensor: {e.value}"
        assert fragment in str(e.value), f"{what}: says {fragment!r}: {e.value}"
    with pytest.raises(ModelError, match="sensor K0: pose_covariance"):
        RigSensor("K0", s.kinect, pose_covariance=[[1.0, 2.0]])


def test_rig_sensor_covariance_accepts_rounding_and_copies(rig):
    s = rig.sensor("K2")
    # rank-deficient (a direction the calibration cannot see): eigenvalues a few ulp below zero pass
    Z = random_covariance(np.random.default_rng(11), rank=2)
    w = np.linalg.eigvalsh(Z)
    assert abs(w[0]) < 1e-15 * w[-1], "singular to rounding, as the case needs"
    assert np.array_equal(_replace(s, pose_covariance=Z).pose_covariance, Z)
    # asymmetry below 1e-12 relative passes (stored as given), above it fails (see the test above)
    C = random_covariance(np.random.default_rng(11))
    A = C.copy()
    A[0, 1] += 1e-13 * np.abs(C).max()
    assert np.array_equal(_replace(s, pose_covariance=A).pose_covariance, A)
    # stored as a float64 copy: later changes to the caller's array do not reach the sensor
    ints = np.diag([1, 1, 1, 0, 0, 0])
    t = _replace(s, pose_covariance=ints)
    assert t.pose_covariance.dtype == np.float64
    ints[0, 0] = 7
    M = C.copy()
    u = _replace(s, pose_covariance=M)
    M[0, 0] = 1.0
    assert t.pose_covariance[0, 0] == 1.0 and u.pose_covariance[0, 0] == C[0, 0]
    assert s.pose_covariance is None, "replace made a new sensor; the old one is unchanged"


def test_rig_reference_covariance_zero_or_none(rig):
    ref = rig.sensor("K1")
    zero = rig.with_sensor(_replace(ref, pose_covariance=np.zeros((6, 6))))
    assert zero.sensor("K1").pose_sigma()[1].tolist() == [0.0] * 3
    with pytest.raises(ModelError, match="reference sensor 'K1'.*pose_covariance must be None or zero"):
        rig.with_sensor(_replace(ref, pose_covariance=np.eye(6) * 1e-8))
    # with_sensor keeps the others' covariances
    C = random_covariance(np.random.default_rng(3))
    r = rig.with_sensor(_replace(rig.sensor("K0"), pose_covariance=C)).with_sensor(_replace(rig.sensor("K2")))
    assert np.array_equal(r.sensor("K0").pose_covariance, C) and r.sensor("K2").pose_covariance is None


def test_poses_between_sensors_on_a_rig_of_known_geometry(rig):
    """Sensor B 2 m along the reference's x, turned 90° about its z; the rig 1 m up in the world."""
    k = rig.kinect("K1")
    T_ref_b = make_T(R_from_euler_xyz_deg(0, 0, 90), [2.0, 0.0, 0.0])
    r = Rig((RigSensor("A", k), RigSensor("B", k, T_ref_b)), "A", make_T(np.eye(3), [0.0, 0.0, 1.0]), "known")
    # a point 1 m along B's x is 1 m along A's y from B's origin
    p_b = np.array([1.0, 0.0, 0.0, 1.0])
    assert np.allclose(r.T_a_b("A", "B") @ p_b, [2.0, 1.0, 0.0, 1.0], atol=1e-12)
    assert np.allclose(r.T_a_b("B", "A") @ np.array([2.0, 1.0, 0.0, 1.0]), p_b, atol=1e-12)
    assert np.allclose(r.T_world_sensor("B")[:3, 3], [2.0, 0.0, 1.0], atol=1e-12)
    assert r.names == ["A", "B"] and len(r) == 2 and [s.name for s in r] == ["A", "B"]


def test_a_rig_refuses_no_sensors_repeated_names_and_a_reference_it_lacks_or_that_moved(rig):
    k = rig.kinect("K1")
    with pytest.raises(ModelError, match=r"rig 'empty' has no sensors"):
        Rig((), "A", name="empty")
    with pytest.raises(ModelError, match=r"rig 'twice': sensor names must be unique, repeated: \['A'\]"):
        Rig((RigSensor("A", k), RigSensor("B", k), RigSensor("A", k)), "A", name="twice")
    with pytest.raises(ModelError, match=r"rig 'r': reference sensor 'C' is not one of \['A', 'B'\]"):
        Rig((RigSensor("A", k), RigSensor("B", k)), "C", name="r")
    moved = make_T(np.eye(3), [0.0, 0.0, 1e-6])
    with pytest.raises(ModelError, match=r"rig 'r': the reference sensor 'B' must have T_ref_sensor = identity"):
        Rig((RigSensor("A", k), RigSensor("B", k, moved)), "B", name="r")


def test_an_unknown_sensor_name_lists_the_rigs_sensors(rig):
    with pytest.raises(ModelError, match=r"rig 'test-rig' has no sensor 'K9'; its sensors are \['K0', 'K1', 'K2'\]"):
        rig.kinect("K9")
