"""Rigid transforms, rotations and their conversions.

Conventions (DESIGN.md): ``T_a_b`` is a 4×4 homogeneous matrix mapping points in frame ``b`` to
frame ``a``; compose ``T_a_c = T_a_b @ T_b_c``. Quaternions are (w, x, y, z). Angles are radians
unless the name says ``_deg``.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from calib.errors import ModelError


def make_T(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """4×4 transform from a rotation (3, 3) and a translation (3,) in metres."""
    R = np.asarray(R, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64).reshape(3)
    if R.shape != (3, 3):
        raise ModelError(f"rotation must be 3×3, found shape {R.shape}")
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


def check_T(T: np.ndarray, what: str = "transform", tol: float = 1e-6) -> np.ndarray:
    """Return ``T`` as float64 (4, 4) after checking it is a proper rigid transform.

    Raises
    ------
    ModelError
        If the shape is not 4×4, the last row is not (0, 0, 0, 1), or the rotation block is not
        orthonormal with determinant +1 (within ``tol``). ``what`` names the transform.
    """
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4):
        raise ModelError(f"{what}: expected a 4×4 matrix, found shape {T.shape}")
    if not np.all(np.isfinite(T)):
        raise ModelError(f"{what}: contains NaN or infinity")
    if np.abs(T[3] - [0, 0, 0, 1]).max() > tol:
        raise ModelError(f"{what}: last row must be [0, 0, 0, 1], found {T[3].tolist()}")
    R = T[:3, :3]
    err = np.abs(R.T @ R - np.eye(3)).max()
    if err > tol or np.linalg.det(R) < 0:
        raise ModelError(f"{what}: rotation block is not a proper rotation "
                         f"(|RᵀR − I| = {err:.2e}, det = {np.linalg.det(R):.6f})")
    return T


def invert_T(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid transform: ``T_b_a`` from ``T_a_b`` (exact, no general inverse)."""
    R = T[:3, :3]
    Ti = np.eye(4)
    Ti[:3, :3] = R.T
    Ti[:3, 3] = -R.T @ T[:3, 3]
    return Ti


def transform_points(T_a_b: np.ndarray, points_b: np.ndarray) -> np.ndarray:
    """Map points (..., 3) in frame b to frame a."""
    p = np.asarray(points_b, dtype=np.float64)
    return p @ T_a_b[:3, :3].T + T_a_b[:3, 3]


def rotate_vectors(T_a_b: np.ndarray, vectors_b: np.ndarray) -> np.ndarray:
    """Rotate direction vectors (..., 3) from frame b to frame a (no translation)."""
    return np.asarray(vectors_b, dtype=np.float64) @ T_a_b[:3, :3].T


def R_from_quaternion(q_wxyz) -> np.ndarray:
    """Rotation matrix (3, 3) from a quaternion (w, x, y, z); it is normalised first."""
    q = np.asarray(q_wxyz, dtype=np.float64).reshape(4)
    n = np.linalg.norm(q)
    if not np.isfinite(n) or n < 1e-12:
        raise ModelError(f"quaternion (w, x, y, z) must be non-zero, found {q.tolist()}")
    return Rotation.from_quat(q[[1, 2, 3, 0]] / n).as_matrix()


def quaternion_from_R(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z), w ≥ 0, from a rotation matrix (3, 3)."""
    x, y, z, w = Rotation.from_matrix(np.asarray(R, dtype=np.float64)).as_quat()
    q = np.array([w, x, y, z])
    return -q if q[0] < 0 else q


def R_from_axis_angle(axis, angle: float) -> np.ndarray:
    """Rotation (3, 3) of ``angle`` radians about ``axis`` (3,), which is normalised first."""
    a = np.asarray(axis, dtype=np.float64).reshape(3)
    n = np.linalg.norm(a)
    if n < 1e-12:
        if abs(angle) < 1e-12:
            return np.eye(3)
        raise ModelError("rotation axis must be non-zero for a non-zero angle")
    return Rotation.from_rotvec(a / n * angle).as_matrix()


def axis_angle_from_R(R: np.ndarray) -> tuple[np.ndarray, float]:
    """(unit axis (3,), angle in [0, π] radians) of a rotation; axis is +x for the identity."""
    rv = Rotation.from_matrix(np.asarray(R, dtype=np.float64)).as_rotvec()
    angle = float(np.linalg.norm(rv))
    if angle < 1e-15:
        return np.array([1.0, 0.0, 0.0]), 0.0
    return rv / angle, angle


def R_from_rotvec(rvec) -> np.ndarray:
    """Rotation (3, 3) from a rotation vector (3,) (axis × angle, radians), as OpenCV's rvec."""
    return Rotation.from_rotvec(np.asarray(rvec, dtype=np.float64).reshape(3)).as_matrix()


def rotvec_from_R(R: np.ndarray) -> np.ndarray:
    """Rotation vector (3,) (axis × angle, radians) of a rotation matrix."""
    return Rotation.from_matrix(np.asarray(R, dtype=np.float64)).as_rotvec()


def R_from_euler_xyz_deg(rx_deg, ry_deg, rz_deg) -> np.ndarray:
    """R = Rz · Ry · Rx: rotations about the fixed x, then y, then z axes, in degrees: (3, 3) of
    three numbers, (N, 3, 3) of three arrays (N,) (each the matrix of its own angles)."""
    if np.ndim(rx_deg) == np.ndim(ry_deg) == np.ndim(rz_deg) == 0:     # one rotation: the common case, kept quick
        return Rotation.from_euler("xyz", [rx_deg, ry_deg, rz_deg], degrees=True).as_matrix()
    angles = np.stack(np.broadcast_arrays(rx_deg, ry_deg, rz_deg), axis=-1)
    return Rotation.from_euler("xyz", angles, degrees=True).as_matrix()


def euler_xyz_deg_from_R(R: np.ndarray) -> np.ndarray:
    """Inverse of :func:`R_from_euler_xyz_deg`: (rx, ry, rz) in degrees."""
    return Rotation.from_matrix(np.asarray(R, dtype=np.float64)).as_euler("xyz", degrees=True)


def rotation_angle_deg(R_a: np.ndarray, R_b: np.ndarray) -> float:
    """Angle in degrees of the rotation taking ``R_b`` to ``R_a`` (geodesic distance)."""
    R = np.asarray(R_a)[:3, :3] @ np.asarray(R_b)[:3, :3].T
    c = np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)
    return float(np.degrees(np.arccos(c)))


def pose_error(T_est: np.ndarray, T_true: np.ndarray) -> tuple[float, float]:
    """(translation error in metres, rotation error in degrees) between two transforms."""
    dt = float(np.linalg.norm(np.asarray(T_est)[:3, 3] - np.asarray(T_true)[:3, 3]))
    return dt, rotation_angle_deg(T_est, T_true)


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """``T_world_cam`` of an OpenCV camera (x right, y down, z forward) at ``eye`` looking at
    ``target``, with image "up" (−y) as close as possible to world ``up``."""
    eye = np.asarray(eye, dtype=np.float64)
    z = np.asarray(target, dtype=np.float64) - eye
    nz = np.linalg.norm(z)
    if nz < 1e-12:
        raise ModelError("look_at: eye and target coincide")
    z /= nz
    up = np.asarray(up, dtype=np.float64)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:
        raise ModelError("look_at: viewing direction is parallel to 'up'")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return make_T(np.stack([x, y, z], axis=1), eye)
