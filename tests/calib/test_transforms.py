"""calib.transforms: rigid transforms, rotation conversions, pose errors, look_at."""
import cv2
import numpy as np
import pytest

from calib.errors import ModelError
from calib.transforms import (
    R_from_axis_angle, R_from_euler_xyz_deg, R_from_quaternion, R_from_rotvec, axis_angle_from_R,
    check_T, euler_xyz_deg_from_R, invert_T, look_at, make_T, pose_error, quaternion_from_R,
    rotate_vectors, rotation_angle_deg, rotvec_from_R, transform_points,
)

EXACT = 1e-12  # tolerance for algebraic identities in float64 (dimensionless / metres)


def random_T(rng):
    return make_T(R_from_rotvec(rng.uniform(-np.pi / 2, np.pi / 2, 3)), rng.uniform(-3, 3, 3))


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


def test_make_T_layout():
    R = R_from_axis_angle([0, 0, 1], np.pi / 2)
    T = make_T(R, [1.0, 2.0, 3.0])
    assert T.shape == (4, 4)
    assert np.array_equal(T[3], [0, 0, 0, 1])
    assert np.array_equal(T[:3, 3], [1.0, 2.0, 3.0])
    # a point on +x rotates onto +y, then translates
    assert np.allclose(transform_points(T, [1.0, 0.0, 0.0]), [1.0, 3.0, 3.0], atol=EXACT), \
        f"T maps (1,0,0) to (1,3,3) within {EXACT} m"
    with pytest.raises(ModelError):
        make_T(np.eye(2), [0, 0, 0])


def test_invert_and_compose_round_trip(rng):
    for _ in range(20):
        T_a_b, T_b_c = random_T(rng), random_T(rng)
        assert np.allclose(T_a_b @ invert_T(T_a_b), np.eye(4), atol=EXACT), f"T·T⁻¹ = I within {EXACT}"
        assert np.allclose(invert_T(T_a_b), np.linalg.inv(T_a_b), atol=EXACT), \
            f"rigid inverse equals the general inverse within {EXACT}"
        T_a_c = T_a_b @ T_b_c
        p_c = rng.uniform(-2, 2, (10, 3))
        via_b = transform_points(T_a_b, transform_points(T_b_c, p_c))
        assert np.allclose(transform_points(T_a_c, p_c), via_b, atol=EXACT), \
            f"T_a_c = T_a_b @ T_b_c maps c to a within {EXACT} m"
        back = transform_points(invert_T(T_a_c), transform_points(T_a_c, p_c))
        assert np.allclose(back, p_c, atol=EXACT), f"points round-trip through T and T⁻¹ within {EXACT} m"


def test_rotate_vectors_ignores_translation(rng):
    T = random_T(rng)
    v = rng.normal(size=(5, 3))
    assert np.allclose(rotate_vectors(T, v), v @ T[:3, :3].T, atol=EXACT)
    assert not np.allclose(rotate_vectors(T, v), transform_points(T, v), atol=1e-3), \
        "a direction must not pick up the translation"


def test_quaternion_order_pinned_by_known_case():
    c = np.cos(np.radians(45))
    Rz90 = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    assert np.allclose(quaternion_from_R(Rz90), [c, 0.0, 0.0, c], atol=EXACT), \
        f"90° about z is (w, x, y, z) = (cos45°, 0, 0, sin45°) within {EXACT}"
    assert np.allclose(R_from_quaternion([c, 0.0, 0.0, c]), Rz90, atol=EXACT)
    # not normalised on input: scaled quaternion gives the same rotation
    assert np.allclose(R_from_quaternion([2 * c, 0.0, 0.0, 2 * c]), Rz90, atol=EXACT)


def test_quaternion_round_trip_and_sign(rng):
    for _ in range(50):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        q_back = quaternion_from_R(R_from_quaternion(q))
        assert q_back[0] >= 0, "quaternion_from_R returns w ≥ 0"
        assert np.allclose(q_back, q if q[0] >= 0 else -q, atol=1e-12), "q → R → q within 1e-12"
    with pytest.raises(ModelError):
        R_from_quaternion([0, 0, 0, 0])
    with pytest.raises(ModelError):
        R_from_quaternion([np.nan, 0, 0, 1])


def test_axis_angle(rng):
    R = R_from_axis_angle([0, 0, 2.0], np.pi / 2)  # axis normalised first
    assert np.allclose(R @ [1, 0, 0], [0, 1, 0], atol=EXACT), "90° about z maps x to y"
    for _ in range(20):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = rng.uniform(0.01, np.pi - 0.01)
        a, th = axis_angle_from_R(R_from_axis_angle(axis, angle))
        assert abs(th - angle) < 1e-12, f"angle round-trips within 1e-12 rad ({th} vs {angle})"
        assert np.allclose(a, axis, atol=1e-10), "axis round-trips within 1e-10"
    a, th = axis_angle_from_R(np.eye(3))
    assert th == 0.0 and np.array_equal(a, [1.0, 0.0, 0.0]), "identity: angle 0, axis +x"
    assert np.array_equal(R_from_axis_angle([0, 0, 0], 0.0), np.eye(3))
    with pytest.raises(ModelError):
        R_from_axis_angle([0, 0, 0], 0.3)


def test_rotvec_matches_cv2_rodrigues(rng):
    for _ in range(20):
        rv = rng.uniform(-2, 2, 3)
        R_cv, _ = cv2.Rodrigues(rv)
        assert np.allclose(R_from_rotvec(rv), R_cv, atol=1e-12), "R_from_rotvec = cv2.Rodrigues within 1e-12"
        rv_cv, _ = cv2.Rodrigues(R_from_rotvec(rv))
        assert np.allclose(rotvec_from_R(R_cv), rv_cv.ravel(), atol=1e-10), \
            "rotvec_from_R = cv2.Rodrigues within 1e-10"


def test_euler_xyz_is_Rz_Ry_Rx():
    # known case: rx = 90°, then rz = 90° (fixed axes): x → x → y, y → z → z, z → −y → x
    R = R_from_euler_xyz_deg(90.0, 0.0, 90.0)
    assert np.allclose(R @ [1, 0, 0], [0, 1, 0], atol=EXACT)
    assert np.allclose(R @ [0, 1, 0], [0, 0, 1], atol=EXACT)
    assert np.allclose(R @ [0, 0, 1], [1, 0, 0], atol=EXACT)
    # general case against the explicit product Rz·Ry·Rx
    rx, ry, rz = 10.0, -25.0, 40.0
    Rx = R_from_axis_angle([1, 0, 0], np.radians(rx))
    Ry = R_from_axis_angle([0, 1, 0], np.radians(ry))
    Rz = R_from_axis_angle([0, 0, 1], np.radians(rz))
    assert np.allclose(R_from_euler_xyz_deg(rx, ry, rz), Rz @ Ry @ Rx, atol=EXACT), \
        f"R = Rz·Ry·Rx within {EXACT}"
    assert np.allclose(euler_xyz_deg_from_R(Rz @ Ry @ Rx), [rx, ry, rz], atol=1e-10), \
        "euler angles round-trip within 1e-10°"


def test_rotation_angle_and_pose_error():
    R = R_from_axis_angle([1, 1, 0], np.radians(17.0))
    assert abs(rotation_angle_deg(R, np.eye(3)) - 17.0) < 1e-9, "17° rotation measured within 1e-9°"
    assert abs(rotation_angle_deg(np.eye(3), R) - 17.0) < 1e-9, "symmetric"
    assert rotation_angle_deg(np.eye(3), np.eye(3)) == 0.0
    assert abs(rotation_angle_deg(R_from_axis_angle([0, 0, 1], np.pi), np.eye(3)) - 180.0) < 1e-6, \
        "180° within 1e-6°"
    T_true = make_T(np.eye(3), [1.0, 2.0, 3.0])
    T_est = make_T(R_from_axis_angle([0, 0, 1], np.radians(2.0)), [1.0, 2.03, 2.96])
    dt, dr = pose_error(T_est, T_true)
    assert abs(dt - 0.05) < 1e-12, f"translation error 0.05 m within 1e-12 m, got {dt}"
    assert abs(dr - 2.0) < 1e-9, f"rotation error 2° within 1e-9°, got {dr}"


def test_look_at_pinned_case():
    T = look_at([0, 0, 0], [0, 5, 0], up=(0, 0, 1))
    assert np.allclose(T[:3, 0], [1, 0, 0], atol=EXACT), "camera x = world +x"
    assert np.allclose(T[:3, 1], [0, 0, -1], atol=EXACT), "camera y (down) = world −z"
    assert np.allclose(T[:3, 2], [0, 1, 0], atol=EXACT), "camera z (forward) = world +y"
    check_T(T)


def test_look_at_target_on_axis(rng):
    eye, target = np.array([2.0, -3.0, 1.5]), np.array([0.3, 0.2, 0.4])
    T = look_at(eye, target)
    p_cam = transform_points(invert_T(T), target)
    assert np.allclose(p_cam[:2], 0.0, atol=1e-12) and p_cam[2] > 0, "target lies on the +z axis"
    assert abs(p_cam[2] - np.linalg.norm(target - eye)) < 1e-12
    assert T[:3, 1] @ [0, 0, 1] < 0, "image down points away from world up"
    with pytest.raises(ModelError):
        look_at([0, 0, 0], [0, 0, 0])
    with pytest.raises(ModelError):
        look_at([0, 0, 0], [0, 0, 3], up=(0, 0, 1))


@pytest.mark.parametrize("bad, why", [
    (np.eye(3), "not 4×4"),
    (np.diag([1.0, 1.0, 1.0, 2.0]), "last row"),
    (make_T(np.diag([1.0, 1.0, -1.0]), [0, 0, 0]), "reflection"),
    (make_T(np.eye(3) * 1.01, [0, 0, 0]), "scaled"),
    (make_T(np.array([[1.0, 0.1, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]), [0, 0, 0]), "sheared"),
    (np.full((4, 4), np.nan), "NaN"),
])
def test_check_T_rejects(bad, why):
    with pytest.raises(ModelError, match="my_T"):
        check_T(bad, "my_T")


def test_check_T_accepts_rigid(rng):
    T = random_T(rng)
    out = check_T(T.astype(np.float32).astype(np.float64), tol=1e-6)
    assert out.dtype == np.float64 and out.shape == (4, 4)
