"""Internal calibration of one Kinect (paper §3.1): both cameras' intrinsics and T_rgb_ir.

From synchronised pairs of images of the board — the IR image with the projector blocked and
lamps lit, and the RGB image — taken at the same instant: corners in both, each camera by
Zhang's method (``calib.intrinsics``), then the RGB camera's pose relative to the IR camera by
Eq. 1 and its refinement (``calib.extrinsics_rgb_ir``). In the robust mode a last joint solve
refines both cameras and T_rgb_ir together; the paper mode stops at Eq. 1 and its refinement
with the intrinsics fixed, as the paper does.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Mapping

import numpy as np

from calib.corners import board_object_points
from calib.errors import ImageSetError
from calib.extrinsics_rgb_ir import JointRefinement, RgbIrExtrinsics, calibrate_rgb_ir, joint_refine
from calib.intrinsics import BoardViews, IntrinsicsResult, calibrate_intrinsics, detect_board_views
from calib.kinect import DepthModel, KinectModel


@dataclass
class InternalCalibration:
    """The estimated Kinect model of one sensor and the reports behind it."""

    sensor: str
    kinect: KinectModel
    ir: IntrinsicsResult
    rgb: IntrinsicsResult
    extrinsics: RgbIrExtrinsics
    ir_views: BoardViews
    rgb_views: BoardViews
    joint: JointRefinement | None = None
    mode: str = "robust"


def check_pairs(ir_images: Mapping[str, np.ndarray], rgb_images: Mapping[str, np.ndarray], sensor: str) -> None:
    """IR and RGB images must come in synchronised pairs with the same names."""
    only_ir = sorted(set(ir_images) - set(rgb_images))
    only_rgb = sorted(set(rgb_images) - set(ir_images))
    if only_ir or only_rgb:
        def show(v):
            return (", ".join(v[:6]) + (" …" if len(v) > 6 else "")) or "none"
        raise ImageSetError(f"sensor {sensor}: IR and RGB images must pair up (same view names); "
                            f"{len(only_ir)} IR without RGB ({show(only_ir)}), "
                            f"{len(only_rgb)} RGB without IR ({show(only_rgb)})")


def board_pose(corners: np.ndarray, camera, object_points: np.ndarray) -> np.ndarray | None:
    """The board's pose T_cam_board (4, 4) from its detected corners (N, 2) px through a
    calibrated camera (``cv2.solvePnP``); None if PnP fails."""
    import cv2
    from calib.transforms import R_from_rotvec, make_T
    ok, r, t = cv2.solvePnP(object_points, np.asarray(corners, dtype=np.float64).reshape(-1, 1, 2), camera.K,
                            camera.dist, flags=cv2.SOLVEPNP_ITERATIVE)
    return make_T(R_from_rotvec(r.ravel()), t.ravel()) if ok else None


def board_poses(views: BoardViews, camera, object_points: np.ndarray, known: dict) -> dict:
    """The board's pose (4, 4) in every view where it was found: ``known`` ones as given, the
    others by :func:`board_pose` through the calibrated camera."""
    out = dict(known)
    for name, c in views.corners.items():
        if name in out:
            continue
        T = board_pose(c, camera, object_points)
        if T is not None:
            out[name] = T
    return out


def calibrate_internal(ir_images: Mapping[str, np.ndarray], rgb_images: Mapping[str, np.ndarray],
                       pattern_size: tuple[int, int], square_size_m: float, sensor: str = "kinect",
                       mode: str = "robust", depth: DepthModel | None = None,
                       rng: np.random.Generator | None = None, views=None) -> InternalCalibration:
    """Calibrate one Kinect from synchronised IR/RGB pairs.

    Parameters
    ----------
    ir_images, rgb_images : dict of view name → image
        Lamp-lit IR (projector blocked; 8/16-bit) and RGB images, paired by name.
    pattern_size : (int, int)
        Inner corners (8, 6) for the paper's 9×7 board.
    square_size_m : float
    sensor : str
        For messages and reports.
    mode : ``"robust"`` or ``"paper"`` (see ``calib.intrinsics``)
    depth : DepthModel, optional
        The device's depth model (its factory constants: internal calibration does not
        estimate them); its focal length is set to the calibrated IR fx.
    rng : numpy.random.Generator
        For the paper protocol's random subsets.
    views : InternalCalibration, optional
        An earlier calibration of these same images (in another mode): its detected corners are
        used instead of searching the images again (the search does not depend on the mode,
        and is most of the time a calibration takes).
    """
    check_pairs(ir_images, rgb_images, sensor)
    rng = rng if rng is not None else np.random.default_rng(0)
    obj = board_object_points(pattern_size, square_size_m)
    if views is not None:
        seen = {cam: set(v.names) | set(v.missing) for cam, v in (("IR", views.ir_views), ("RGB", views.rgb_views))}
        if seen["IR"] != set(ir_images) or seen["RGB"] != set(rgb_images):
            raise ImageSetError(f"sensor {sensor}: the earlier calibration's views are not these images' "
                                f"({len(seen['IR'])} IR and {len(seen['RGB'])} RGB views, "
                                f"{len(ir_images)} and {len(rgb_images)} images given)")
        ir_views, rgb_views = views.ir_views, views.rgb_views
    else:
        ir_views = detect_board_views(ir_images, pattern_size, f"sensor {sensor} IR")
        rgb_views = detect_board_views(rgb_images, pattern_size, f"sensor {sensor} RGB")
    ir = calibrate_intrinsics(ir_views, obj, mode, rng)
    rgb = calibrate_intrinsics(rgb_views, obj, mode, rng)
    # Eq. 1 uses every synchronised pair: board poses for the views a calibration did not use
    # (the paper protocol keeps 30 of 100) come from PnP with the calibrated camera.
    T_ir_board = board_poses(ir_views, ir.camera, obj, ir.T_cam_board)
    T_rgb_board = board_poses(rgb_views, rgb.camera, obj, rgb.T_cam_board)
    ext = calibrate_rgb_ir(obj, ir_views.corners, rgb_views.corners, T_ir_board, T_rgb_board,
                           ir.camera, rgb.camera, f"sensor {sensor}")
    joint = None
    cam_ir, cam_rgb, T_rgb_ir = ir.camera, rgb.camera, ext.T_rgb_ir
    if mode == "robust":
        pairs = [n for n in ir.views_used if n in set(rgb.views_used)]
        joint = joint_refine(obj, ir_views.corners, rgb_views.corners, pairs, ir.camera, rgb.camera, f"sensor {sensor}")
        cam_ir, cam_rgb, T_rgb_ir = joint.ir, joint.rgb, joint.T_rgb_ir
    depth = replace(depth or DepthModel(), focal_px=cam_ir.fx)
    kinect = KinectModel(ir=cam_ir, rgb=cam_rgb, T_rgb_ir=T_rgb_ir, depth=depth)
    return InternalCalibration(sensor, kinect, ir, rgb, ext, ir_views, rgb_views, joint, mode)
