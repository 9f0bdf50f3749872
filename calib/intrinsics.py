"""Intrinsic calibration of one camera by Zhang's method (OpenCV ``calibrateCameraExtended``).

Two modes:

* ``paper`` — the paper's protocol (§3.1.1): from the views (100 in the paper), 10 trials of 30
  views drawn at random, each calibrated; the trial with the least RMS reprojection error is
  kept, and every trial is reported.
* ``robust`` — ours: every view in one solve, then views whose own reprojection error is far
  above the others' (a misdetected or blurred board) are dropped and the solve repeated; the
  result carries each parameter's standard deviation from the solve's covariance. Using all
  views constrains the distortion over the whole image; choosing the least-RMS subset, as the
  paper does, favours easy views and says nothing about accuracy. Against the simulator's truth
  the robust mode is the more accurate (see ``tests/calib/test_internal.py`` and
  ``bench/bench_internal.py``).

Distortion is OpenCV's five coefficients k1 k2 p1 p2 k3, as in the paper's Table 1.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import cv2
import numpy as np

from calib.camera import CameraModel
from calib.corners import canonical_order, find_boards_corners
from calib.errors import ArgumentError, ImageSetError, NotEnoughViewsError
from calib.transforms import R_from_rotvec, make_T

PARAMETER_NAMES = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3")
_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-12)


@dataclass
class BoardViews:
    """The board's corners found in the views of one camera.

    Attributes
    ----------
    label : str
        Which camera ("K1 ir"), for messages.
    image_size : (int, int)
        (width, height) of every image.
    corners : dict of view name → (N, 2) array
        Sub-pixel corners in :func:`calib.corners.canonical_order`, for the views where the
        board was found.
    missing : list of str
        Views where it was not found.
    """

    label: str
    image_size: tuple[int, int]
    corners: dict[str, np.ndarray] = field(default_factory=dict)
    missing: list[str] = field(default_factory=list)

    @property
    def names(self) -> list[str]:
        """The views whose board was found, in order."""
        return list(self.corners)


def detect_board_views(images: Mapping[str, np.ndarray], pattern_size: tuple[int, int], label: str) -> BoardViews:
    """Find the board in each image (8- or 16-bit, grey or RGB).

    Raises
    ------
    ImageSetError
        If the images are not all the same size (the message lists the sizes and which views
        have each).
    """
    if not images:
        raise NotEnoughViewsError(f"{label}: no images given")
    sizes: dict[tuple[int, int], list[str]] = {}
    for name, img in images.items():
        sizes.setdefault((int(img.shape[1]), int(img.shape[0])), []).append(name)
    if len(sizes) > 1:
        desc = "; ".join(f"{w}×{h}: {', '.join(v[:4])}{' …' if len(v) > 4 else ''} ({len(v)})" for (w, h),
                         v in sizes.items())
        raise ImageSetError(f"{label}: images of different sizes cannot calibrate one camera: {desc}")
    out = BoardViews(label, next(iter(sizes)))
    # the images searched on every core at once (OpenCV's search runs on one), in their order
    for name, c in zip(images, find_boards_corners(list(images.values()), pattern_size)):
        if c is None:
            out.missing.append(name)
        else:
            out.corners[name] = canonical_order(c, pattern_size)
    return out


@dataclass
class Trial:
    """One Zhang solve on a set of views."""

    views: list[str]
    rms_px: float
    camera: CameraModel


@dataclass
class IntrinsicsResult:
    """A calibrated camera and how it was obtained.

    Attributes
    ----------
    camera : CameraModel
    rms_px : float
        RMS reprojection error over every corner of the views used (px).
    views_used : list of str
    views_rejected : dict of view name → reason
        Board not found, or an outlier reprojection error.
    per_view_rms_px : dict of view name → float
    std : dict of parameter name → float, or None
        1σ of fx, fy, cx, cy (px) and k1 … k3 from the solve's covariance (robust mode).
    T_cam_board : dict of view name → (4, 4)
        The board's pose in each view used.
    trials : list of Trial
        Every trial of the paper's protocol (one entry in robust mode).
    mode : str
    """

    camera: CameraModel
    rms_px: float
    views_used: list[str]
    views_rejected: dict[str, str]
    per_view_rms_px: dict[str, float]
    std: dict[str, float] | None
    T_cam_board: dict[str, np.ndarray]
    trials: list[Trial]
    mode: str


def _solve(views: BoardViews, names: list[str], object_points: np.ndarray):
    obj = [object_points.astype(np.float32)] * len(names)
    img = [views.corners[n].astype(np.float32).reshape(-1, 1, 2) for n in names]
    rms, K, dist, rvecs, tvecs, std_intr, _, per_view = cv2.calibrateCameraExtended(
        obj, img, views.image_size, None, None, flags=0, criteria=_CRITERIA)
    w, h = views.image_size
    cam = CameraModel.from_K(K, w, h, dist.ravel()[:5])
    poses = {n: make_T(R_from_rotvec(r.ravel()), t.ravel()) for n, r, t in zip(names, rvecs, tvecs)}
    return float(rms), cam, poses, std_intr.ravel(), per_view.ravel()


def _check_enough(views: BoardViews, need: int, why: str) -> None:
    if len(views.corners) < need:
        raise NotEnoughViewsError(
            f"{views.label}: {why} needs at least {need} views with the board found; found it in "
            f"{len(views.corners)} of {len(views.corners) + len(views.missing)}"
            + (f" (not found: {', '.join(views.missing[:8])}{' …' if len(views.missing) > 8 else ''})"
               if views.missing else ""))


def calibrate_intrinsics(views: BoardViews, object_points: np.ndarray, mode: str = "robust",
                         rng: np.random.Generator | None = None, n_trials: int = 10, n_views: int = 30,
                         min_views: int = 8) -> IntrinsicsResult:
    """Calibrate one camera from its board views.

    Parameters
    ----------
    views : BoardViews
    object_points : (N, 3) array
        The board's inner corners in its own frame (metres), in OpenCV order.
    mode : ``"robust"`` or ``"paper"`` (see the module docstring)
    rng : numpy.random.Generator
        Draws the paper protocol's random subsets.
    n_trials, n_views : int
        The paper protocol's 10 trials of 30 views.
    min_views : int
        Robust mode needs at least this many views.

    Raises
    ------
    NotEnoughViewsError
        Naming the camera, the views needed and the views found.
    """
    rejected = {n: "board not found" for n in views.missing}
    if mode == "paper":
        _check_enough(views, n_views, f"the paper's protocol ({n_trials} trials of {n_views})")
        rng = rng if rng is not None else np.random.default_rng(0)
        names = views.names
        trials, best = [], None
        for _ in range(n_trials):
            pick = [names[i] for i in sorted(rng.choice(len(names), n_views, replace=False))]
            rms, cam, poses, std, per_view = _solve(views, pick, object_points)
            trials.append(Trial(pick, rms, cam))
            if best is None or rms < best[0]:
                best = (rms, cam, poses, pick, per_view)
        rms, cam, poses, pick, per_view = best
        return IntrinsicsResult(cam, rms, pick, rejected, dict(zip(pick, map(float, per_view))), None, poses,
                                trials, "paper")
    if mode != "robust":
        raise ArgumentError(f"mode must be 'robust' or 'paper', found {mode!r}")
    _check_enough(views, min_views, "calibration")
    names = views.names
    for _ in range(5):
        rms, cam, poses, std, per_view = _solve(views, names, object_points)
        med = float(np.median(per_view))
        mad = float(np.median(np.abs(per_view - med))) * 1.4826
        limit = max(3.0 * med, med + 5.0 * mad)
        out = [n for n, e in zip(names, per_view) if e > limit]
        if not out or len(names) - len(out) < min_views:
            break
        for n, e in zip(names, per_view):
            if e > limit:
                rejected[n] = f"reprojection error {e:.3f} px > {limit:.3f} px (3× the median view's)"
        names = [n for n in names if n not in out]
    std_d = {p: float(v) for p, v in zip(PARAMETER_NAMES, np.concatenate([std[:4], std[4:9]]))}
    return IntrinsicsResult(cam, rms, names, rejected, dict(zip(names, map(float, per_view))), std_d, poses,
                            [Trial(names, rms, cam)], "robust")
