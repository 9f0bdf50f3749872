"""Checkerboard corner detection with OpenCV, sub-pixel, robust to small boards.

``cv2.findChessboardCorners`` misses boards whose squares are under ~10 px (a 36 mm square at
2 m in the Kinect's RGB camera is 9 px). When it fails on the image itself we look again on the
image upscaled 2× and map the corners back; either way ``cv2.cornerSubPix`` refines them on the
original pixels. It also, rarely, places one corner several pixels off (the grid then kinks);
such a grid is rejected and the board is looked for again with ``findChessboardCornersSB``.
"""
from __future__ import annotations

import cv2
import numpy as np

_FIND_FLAGS = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
_SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-4)


def to_gray_u8(image: np.ndarray) -> np.ndarray:
    """An 8-bit grey image from 8- or 16-bit grey or colour (RGB order) input, contrast
    stretched for 16-bit data (a 10-bit IR image uses only the bottom of the 16-bit range)."""
    img = np.asarray(image)
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY) if img.shape[2] == 3 else img[..., 0]
    if img.dtype == np.uint8:
        return img
    return cv2.normalize(img.astype(np.float32), None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)


def find_board_corners(image: np.ndarray, pattern_size: tuple[int, int], subpix_win: int = 4) -> np.ndarray | None:
    """Inner corners (N, 2) in pixels (OpenCV convention), in OpenCV's order, or None.

    Parameters
    ----------
    image : (H, W) or (H, W, 3) array, 8- or 16-bit
    pattern_size : (columns, rows) of inner corners, (8, 6) for a 9×7-square board.
    subpix_win : half-size of the ``cornerSubPix`` search window (px).
    """
    g = to_gray_u8(image)
    ok, c = cv2.findChessboardCorners(g, pattern_size, _FIND_FLAGS)
    if not ok:
        up = cv2.resize(g, None, fx=2, fy=2, interpolation=cv2.INTER_LINEAR)
        ok, c = cv2.findChessboardCorners(up, pattern_size, _FIND_FLAGS)
        if ok:
            # resize maps pixel centre i to 2i + 0.5
            c = ((c - 0.5) / 2.0).astype(np.float32)
    if ok:
        c = cv2.cornerSubPix(g, c, (subpix_win, subpix_win), (-1, -1), _SUBPIX_CRITERIA)
        if grid_is_regular(c.reshape(-1, 2), pattern_size):
            return c.reshape(-1, 2).astype(np.float64)
    ok, c = cv2.findChessboardCornersSB(g, pattern_size, cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_ACCURACY)
    if not ok:
        return None
    c = cv2.cornerSubPix(g, c.astype(np.float32), (subpix_win, subpix_win), (-1, -1), _SUBPIX_CRITERIA)
    return c.reshape(-1, 2).astype(np.float64) if grid_is_regular(c.reshape(-1, 2), pattern_size) else None


def grid_is_regular(corners: np.ndarray, pattern_size: tuple[int, int], max_kink: float = 0.25) -> bool:
    """Whether detected corners (N, 2) form a smooth grid: along every row and column the
    second difference stays below ``max_kink`` × the local corner spacing. Perspective and
    lens distortion bend a grid by a few percent of a square; a misplaced corner kinks it by
    tens of percent."""
    nx, ny = pattern_size
    c = np.asarray(corners, dtype=np.float64).reshape(ny, nx, 2)
    for grid in (c, c.transpose(1, 0, 2)):
        if grid.shape[1] < 3:
            continue
        d2 = np.linalg.norm(grid[:, 2:] - 2 * grid[:, 1:-1] + grid[:, :-2], axis=-1)
        spacing = 0.5 * (np.linalg.norm(grid[:, 2:] - grid[:, 1:-1], axis=-1)
                         + np.linalg.norm(grid[:, 1:-1] - grid[:, :-2], axis=-1))
        if np.any(d2 > max_kink * spacing):
            return False
    return True
