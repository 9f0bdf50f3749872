"""How close rendered (or captured) images come to the truth: board corners and depth.

Corner accuracy is what the issue's "geometry is exact" figure measures: OpenCV's
``findChessboardCorners`` + ``cornerSubPix`` on the lamp-lit IR image and on the colour image,
against the true corners projected through the exact lens model. Depth accuracy compares the
raw depth, turned into z by the sensor's own model and moved back onto the IR pixel grid (paper
Eq. 2), with the true z, on the pixels where the board is seen.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from calib.camera import CameraModel
from calib.checks import check_points
from calib.corners import find_board_corners
from calib.kinect import KinectModel
from calib.transforms import transform_points

__all__ = ["OUTLIER_PX", "CornerResult", "DepthResult", "corner_accuracy", "board_mask", "depth_accuracy", "pooled_rms"]

#: A detected corner this far (px) from the truth counts as misplaced by the detector.
OUTLIER_PX = 1.0


@dataclass(frozen=True)
class CornerResult:
    """Detected corners against the truth, for one image.

    Attributes
    ----------
    found : bool
    errors_px : (N,) float64
        Distance of each detected corner from its true position (px); empty when not found.
    reversed : bool
        The detector returned the corners in reverse order (a board with an odd number of
        squares both ways looks the same turned by 180°); they were matched that way.
    """

    found: bool
    errors_px: np.ndarray
    reversed: bool = False

    @property
    def rms_px(self) -> float:
        """RMS corner error (px); NaN when not found."""
        return float(np.sqrt(np.mean(self.errors_px ** 2))) if self.found else float("nan")

    def n_outliers(self, threshold_px: float = 1.0) -> int:
        """Corners farther than ``threshold_px`` from the truth: the detector misplaced them
        (a corner seeded on the wrong side of an edge, which ``cornerSubPix`` cannot pull back)."""
        return int(np.sum(self.errors_px > threshold_px))


def corner_accuracy(image: np.ndarray, truth_px: np.ndarray, pattern_size: tuple[int, int]) -> CornerResult:
    """Detect a board's corners in ``image`` (:func:`calib.corners.find_board_corners`:
    ``findChessboardCorners``, then ``cornerSubPix``) and compare them with ``truth_px``.

    Parameters
    ----------
    image : (H, W) uint8 / uint16 or (H, W, 3) uint8 (R, G, B)
        A 10-bit IR image, a grey or a colour image.
    truth_px : (N, 2) float
        True corner positions (px), OpenCV order, N = pattern_size[0]·pattern_size[1].
    pattern_size : (int, int)
        Inner corners (columns, rows), e.g. (8, 6).

    Returns
    -------
    CornerResult
        Matched in the order (as given or reversed) that fits better.
    """
    n = pattern_size[0] * pattern_size[1]
    truth_px = check_points(truth_px, (n, 2), what="truth corners", where=f"pattern {pattern_size}")
    found = find_board_corners(image, pattern_size)
    if found is None:
        return CornerResult(False, np.zeros(0))
    e_fwd = np.linalg.norm(found - truth_px, axis=1)
    e_rev = np.linalg.norm(found - truth_px[::-1], axis=1)
    if np.sum(e_rev ** 2) < np.sum(e_fwd ** 2):
        return CornerResult(True, e_rev, reversed=True)
    return CornerResult(True, e_fwd)


def pooled_rms(results) -> float:
    """RMS over all corners of all images where the board was found; NaN if none was."""
    errs = [r.errors_px for r in results if r.found]
    if not errs:
        return float("nan")
    e = np.concatenate(errs)
    return float(np.sqrt(np.mean(e ** 2)))


def board_mask(camera: CameraModel, T_cam_board: np.ndarray, board, z_true: np.ndarray,
               erode_px: int = 4, tol_m: float = 2e-3) -> np.ndarray:
    """Pixels (H, W) bool whose centre ray sees the board's sheet, ``erode_px`` in from its
    outline.

    A pixel is on the board when its ray meets the sheet's plane inside the sheet and the
    true z there equals the plane's (within ``tol_m``: nothing in front). Eroding keeps the
    correlation window (9 × 9 px) of a depth pixel wholly on the board.

    Parameters
    ----------
    camera : CameraModel
        The IR camera (rays through its exact lens model).
    T_cam_board : (4, 4)
        The board's pose in the camera frame.
    board : scenes.targets.Checkerboard
    z_true : (H, W) float
        True z (m) of each pixel, NaN where nothing.
    """
    from sim.raycast import camera_rays  # cached per camera: the renderer's own rays
    unit = camera_rays(camera, 1)[0][0].astype(np.float64).reshape(camera.height, camera.width, 3)
    rays = unit / unit[..., 2:3]  # z = 1
    R, t = T_cam_board[:3, :3], T_cam_board[:3, 3]
    n = R[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        z_plane = (n @ t) / (rays @ n)  # ray p = z·(x, y, 1) meets n·p = n·t
        p_board = transform_points(np.linalg.inv(T_cam_board), rays * z_plane[..., None])
    lo, hi = board.sheet_outline()[[0, 2], :2]
    inside = ((p_board[..., 0] >= lo[0]) & (p_board[..., 0] <= hi[0])
              & (p_board[..., 1] >= lo[1]) & (p_board[..., 1] <= hi[1]) & (z_plane > 0))
    with np.errstate(invalid="ignore"):
        seen = inside & (np.abs(z_true - z_plane) < tol_m)
    if erode_px > 0:
        k = np.ones((2 * erode_px + 1, 2 * erode_px + 1), np.uint8)
        seen = cv2.erode(seen.astype(np.uint8), k, borderValue=0).astype(bool)
    return seen


@dataclass(frozen=True)
class DepthResult:
    """Depth against the truth on a set of pixels.

    Attributes
    ----------
    n_pixels : int
        Pixels in the set.
    valid_fraction : float
        Share of them with depth data (raw ≠ 2047); NaN for an empty set.
    abs_errors_m : (M,) float64
        |z − z_true| (m) of the valid ones.
    """

    n_pixels: int
    valid_fraction: float
    abs_errors_m: np.ndarray

    @property
    def median_abs_error_mm(self) -> float:
        """Median |z − z_true| of the valid pixels (mm); NaN when none is valid."""
        return float(np.median(self.abs_errors_m) * 1e3) if self.abs_errors_m.size else float("nan")


def depth_accuracy(kinect: KinectModel, raw_depth: np.ndarray, z_true: np.ndarray, mask: np.ndarray) -> DepthResult:
    """Compare raw depth with true z on ``mask``.

    Parameters
    ----------
    kinect : KinectModel
        The model whose depth offset and raw → z conversion to apply.
    raw_depth : (H, W) uint16
        Raw depth as the sensor outputs it (with the (5, 4) px offset; 2047 no data).
    z_true : (H, W) float
        True z (m) on the IR pixel grid.
    mask : (H, W) bool
        The pixels to compare (IR pixel grid).
    """
    z = kinect.depth.z_from_raw(kinect.undo_depth_offset(raw_depth))
    m = np.asarray(mask, dtype=bool)
    n = int(m.sum())
    if n == 0:
        return DepthResult(0, float("nan"), np.zeros(0))
    valid = m & np.isfinite(z)
    return DepthResult(n, float(valid.sum() / n), np.abs(z[valid] - z_true[valid]).astype(np.float64))
