"""The RGB camera's pose relative to the IR camera of one Kinect (paper §3.1.2, Eq. 1).

Per synchronised pair, with the board fixed, H = H_RGB · H_IR⁻¹: the board's pose in the RGB
camera times the inverse of its pose in the IR camera is T_rgb_ir. Over all pairs we combine
the per-pair estimates robustly — the rotations by their chordal L2 mean (the rotation nearest
to the sum of the matrices, then refined to the geodesic mean), not by averaging matrix entries
or angles, and the translations by their mean — after dropping pairs far from the rest. The
result is then refined jointly with ``cv2.stereoCalibrate`` on every corner of every pair, the
intrinsics held fixed.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from calib.camera import CameraModel
from calib.errors import NotEnoughViewsError
from calib.transforms import R_from_rotvec, invert_T, make_T, rotation_angle_deg, rotvec_from_R


def rotation_mean(Rs: np.ndarray, iterations: int = 10) -> np.ndarray:
    """Geodesic (Karcher) mean of rotations (M, 3, 3), started from their chordal L2 mean."""
    Rs = np.asarray(Rs, dtype=np.float64)
    U, _, Vt = np.linalg.svd(Rs.sum(axis=0))
    R = U @ np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))]) @ Vt
    for _ in range(iterations):
        step = np.mean([rotvec_from_R(R.T @ Ri) for Ri in Rs], axis=0)
        R = R @ R_from_rotvec(step)
        if np.linalg.norm(step) < 1e-12:
            break
    return R


@dataclass
class RgbIrExtrinsics:
    """T_rgb_ir from Eq. 1, combined over pairs, and its refinement.

    Attributes
    ----------
    T_rgb_ir_eq1 : (4, 4)
        The robust combination of the per-pair Eq. 1 estimates.
    T_rgb_ir : (4, 4)
        After the refinement (``stereoCalibrate``, intrinsics fixed).
    per_pair : dict of pair name → (4, 4)
    rejected : list of str
        Pairs dropped as outliers from the combination.
    spread_mm, spread_deg : float
        RMS distance of the kept per-pair estimates from their combination.
    refined_rms_px : float
        RMS reprojection error of the joint refinement over both cameras.
    """

    T_rgb_ir_eq1: np.ndarray
    T_rgb_ir: np.ndarray
    per_pair: dict[str, np.ndarray]
    rejected: list[str]
    spread_mm: float
    spread_deg: float
    refined_rms_px: float


def combine_pairs(per_pair: dict[str, np.ndarray]) -> tuple[np.ndarray, list[str], float, float]:
    """Robust combination of per-pair T_rgb_ir: (T, rejected names, spread mm, spread deg)."""
    names = list(per_pair)
    keep = list(names)
    for _ in range(3):
        Ts = np.stack([per_pair[n] for n in keep])
        R = rotation_mean(Ts[:, :3, :3])
        t = Ts[:, :3, 3].mean(axis=0)
        ang = np.array([rotation_angle_deg(T[:3, :3], R) for T in Ts])
        dist = np.linalg.norm(Ts[:, :3, 3] - t, axis=1)
        bad = (ang > 3 * np.median(ang) + 0.05) | (dist > 3 * np.median(dist) + 0.001)
        if not bad.any() or len(keep) - bad.sum() < 3:
            break
        keep = [n for n, b in zip(keep, bad) if not b]
    Ts = np.stack([per_pair[n] for n in keep])
    R = rotation_mean(Ts[:, :3, :3])
    t = Ts[:, :3, 3].mean(axis=0)
    spread_deg = float(np.sqrt(np.mean([rotation_angle_deg(T[:3, :3], R) ** 2 for T in Ts])))
    spread_mm = float(np.sqrt(np.mean(np.sum((Ts[:, :3, 3] - t) ** 2, axis=1)))) * 1000
    return make_T(R, t), [n for n in names if n not in keep], spread_mm, spread_deg


def calibrate_rgb_ir(object_points: np.ndarray, ir_corners: dict[str, np.ndarray], rgb_corners: dict[str, np.ndarray],
                     T_ir_board: dict[str, np.ndarray], T_rgb_board: dict[str, np.ndarray],
                     ir: CameraModel, rgb: CameraModel, label: str = "kinect") -> RgbIrExtrinsics:
    """Eq. 1 per synchronised pair, robust combination, then the joint refinement.

    Parameters
    ----------
    object_points : (N, 3)
        Board corners in the board frame (m).
    ir_corners, rgb_corners : dict of pair name → (N, 2)
        Corners in the two images of each pair, numbered alike (``canonical_order``).
    T_ir_board, T_rgb_board : dict of pair name → (4, 4)
        The board's pose in each camera, from their intrinsic calibrations.
    ir, rgb : CameraModel
        The calibrated cameras (held fixed).

    Raises
    ------
    NotEnoughViewsError
        If fewer than 3 pairs have the board in both images.
    """
    pairs = [n for n in ir_corners if n in rgb_corners and n in T_ir_board and n in T_rgb_board]
    if len(pairs) < 3:
        raise NotEnoughViewsError(f"{label}: RGB↔IR extrinsics need at least 3 pairs with the board found in "
                                  f"both images, found {len(pairs)}")
    per_pair = {n: T_rgb_board[n] @ invert_T(T_ir_board[n]) for n in pairs}
    T_eq1, rejected, spread_mm, spread_deg = combine_pairs(per_pair)
    obj = [object_points.astype(np.float32)] * len(pairs)
    p_ir = [ir_corners[n].astype(np.float32).reshape(-1, 1, 2) for n in pairs]
    p_rgb = [rgb_corners[n].astype(np.float32).reshape(-1, 1, 2) for n in pairs]
    # OpenCV 5 starts stereoCalibrate from its own per-view estimate (it no longer takes a guess)
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-12)
    # (copies: OpenCV writes the coefficients it ends with into the arrays it is given)
    rms, *_, R, T, _, _ = cv2.stereoCalibrate(obj, p_ir, p_rgb, ir.K, ir.dist.copy(), rgb.K, rgb.dist.copy(), ir.size,
                                             flags=cv2.CALIB_FIX_INTRINSIC, criteria=crit)
    return RgbIrExtrinsics(T_eq1, make_T(R, T.ravel()), per_pair, rejected, spread_mm, spread_deg, float(rms))


@dataclass
class JointRefinement:
    """Both cameras and T_rgb_ir from one ``stereoCalibrate`` with the intrinsics free."""

    ir: CameraModel
    rgb: CameraModel
    T_rgb_ir: np.ndarray
    rms_px: float
    pairs: list[str]


def joint_refine(object_points: np.ndarray, ir_corners: dict[str, np.ndarray], rgb_corners: dict[str, np.ndarray],
                 pairs: list[str], ir: CameraModel, rgb: CameraModel, label: str = "kinect") -> JointRefinement:
    """Refine both cameras' intrinsics and their relative pose together, starting from the
    separate calibrations ``ir`` and ``rgb``, on the corners of the synchronised ``pairs``."""
    if len(pairs) < 3:
        raise NotEnoughViewsError(f"{label}: the joint refinement needs at least 3 pairs, found {len(pairs)}")
    obj = [object_points.astype(np.float32)] * len(pairs)
    p_ir = [ir_corners[n].astype(np.float32).reshape(-1, 1, 2) for n in pairs]
    p_rgb = [rgb_corners[n].astype(np.float32).reshape(-1, 1, 2) for n in pairs]
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 300, 1e-12)
    # copies: the solve writes the refined coefficients into the arrays it is given (into ``ir``'s and
    # ``rgb``'s own, the separate calibrations' results, before their arrays were read-only)
    rms, K1, D1, K2, D2, R, T, _, _ = cv2.stereoCalibrate(obj, p_ir, p_rgb, ir.K, ir.dist.copy(), rgb.K,
                                                         rgb.dist.copy(), ir.size,
                                                         flags=cv2.CALIB_USE_INTRINSIC_GUESS, criteria=crit)
    return JointRefinement(CameraModel.from_K(K1, ir.width, ir.height, D1.ravel()[:5]),
                           CameraModel.from_K(K2, rgb.width, rgb.height, D2.ravel()[:5]),
                           make_T(R, T.ravel()), float(rms), list(pairs))
