"""``calibrate intrinsics``: one camera from image files (PNG, JPG; 8- or 16-bit; grey or colour;
renders or real photos) → Zhang's method → a ROS camera_info YAML.
"""
from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import cv2
import numpy as np

from calib.calibration_files import save_ros_camera_info
from calib.camera import CameraModel
from calib.corners import board_object_points, to_gray_u8
from calib.errors import ImageSetError, ModelError, NotEnoughViewsError
from calib.intrinsics import IntrinsicsResult, calibrate_intrinsics, detect_board_views
from calib.progress import ProgressCallback, notify
from kinectnet.calibrate.inputs import (
    _check_mode,
    _cv_reason,
    _mode_need_text,
    _show,
    image_kind,
    read_image,
    views_needed,
)
from kinectnet.errors import CalibrationFailedError


# --- one camera from image files ------------------------------------------------------------------
@dataclass
class ImageCalibration:
    """One camera calibrated from image files.

    Attributes
    ----------
    result : IntrinsicsResult
        The camera, its RMS, the views used and rejected (view names are the paths as given).
    paths : list of str
        Every image given, in order.
    image_size : (int, int)
        (width, height).
    bit_depths : dict of str → int
        Per image, 8 or 16.
    pattern_size : (int, int)
    square_size_m : float
    mode : str
    seed : int
    seconds : float
    """

    result: IntrinsicsResult
    paths: list[str]
    image_size: tuple[int, int]
    bit_depths: dict[str, int]
    pattern_size: tuple[int, int]
    square_size_m: float
    mode: str
    seed: int
    seconds: float

    @property
    def camera(self) -> CameraModel:
        """The calibrated camera (the result's ``CameraModel``)."""
        return self.result.camera


def calibrate_image_files(paths: Sequence, pattern_size: tuple[int, int], square_size_m: float, *,
                          mode: str = "robust", seed: int = 0, label: str = "camera",
                          progress: ProgressCallback | None = None) -> ImageCalibration:
    """Calibrate one camera from image files of a checkerboard.

    Parameters
    ----------
    paths : sequence of str or os.PathLike
        The images (PNG or JPG, 8- or 16-bit, grey or colour), all of one camera and one size.
    pattern_size : (int, int)
        Inner corners (columns, rows): (8, 6) for a 9×7-square board.
    square_size_m : float
        Side of one square (metres); it scales the board poses, not the intrinsics.
    mode : ``"robust"`` or ``"paper"`` (see :mod:`calib.intrinsics`)
    seed : int
        Seeds the paper protocol's random subsets.
    label : str
        Names the camera in messages.
    progress : ProgressCallback, optional
        A :class:`calib.progress.Progress` (stage ``read images``, the image's path) after each
        image read.

    Raises
    ------
    ImageFileError
        An image cannot be read (names it).
    ImageSetError
        No images, one given twice, or images of different sizes.
    NotEnoughViewsError
        Fewer views with the board found than the mode needs (with the counts).
    ModelError
        A bad mode, board or square size.
    """
    _check_mode(mode)
    if not (isinstance(square_size_m, (int, float)) and math.isfinite(square_size_m) and square_size_m > 0):
        raise ModelError(f"square size must be a positive number of metres, found {square_size_m!r}")
    names = [str(p) for p in paths]
    if not names:
        raise ImageSetError(f"{label}: no images given")
    seen, twice = set(), []
    for n in names:
        key = os.path.realpath(n)
        if key in seen:
            twice.append(n)
        seen.add(key)
    if twice:
        raise ImageSetError(f"{label}: each image may be given once; given twice: {', '.join(twice[:6])}")
    t0 = time.perf_counter()
    images, depths, kinds = {}, {}, {}
    for i, n in enumerate(names):
        img = read_image(n)
        depths[n] = 16 if img.dtype == np.uint16 else 8
        kinds.setdefault(image_kind(img), []).append(n)
        # Keep the 8-bit grey image the detector works on (what find_board_corners makes of it):
        # a set of 12-megapixel colour photos would otherwise take gigabytes.
        images[n] = to_gray_u8(img)
        notify(progress, "read images", i + 1, len(names), str(n))
    if len(kinds) > 1:
        # IR and colour images of one Kinect have the same size: only their content tells them
        # apart, and one camera calibrated from both is neither
        what = "; ".join(f"{len(v)} {k} ({_show(v, 2)})" for k, v in sorted(kinds.items(), key=lambda kv: -len(kv[1])))
        raise ImageSetError(f"{label}: the images are of more than one camera: {what}; calibrate each camera "
                            f"from its own images (a Kinect's IR and colour images have the same size and are "
                            f"told apart by their content: colour has 3 channels that differ, IR one)")
    views = detect_board_views(images, pattern_size, label)  # ImageSetError for mixed sizes
    need = views_needed(mode)
    if len(views.corners) < need:
        raise NotEnoughViewsError(
            f"{label}: {_mode_need_text(mode)} needs at least {need} images with the board "
            f"({pattern_size[0]}x{pattern_size[1]} inner corners) found; found it in {len(views.corners)} of "
            f"{len(names)}" + (f" (not found: "
                               f"{', '.join(views.missing[:6])}{' …' if len(views.missing) > 6 else ''})"
                               if views.missing else ""))
    try:
        result = calibrate_intrinsics(views, board_object_points(pattern_size, square_size_m), mode,
                                      np.random.default_rng(seed))
    except cv2.error as e:
        raise CalibrationFailedError(f"{label}: OpenCV's calibration failed on {len(views.corners)} views "
                                     f"({_cv_reason(e)}); are the views all alike?") from e
    return ImageCalibration(result, names, views.image_size, depths, tuple(pattern_size), float(square_size_m),
                            mode, int(seed), time.perf_counter() - t0)


def format_image_calibration(cal: ImageCalibration, out: str | None = None) -> str:
    """The report of :func:`calibrate_image_files` for a terminal: the camera, the RMS, every
    image used (with its own RMS) or rejected (with the reason), the paper mode's trials."""
    r = cal.result
    c = r.camera
    w, h = cal.image_size
    lines = [f"camera calibrated from {len(cal.paths)} image(s) of {w}×{h} px "
             f"({', '.join(sorted({f'{d}-bit' for d in cal.bit_depths.values()}))}), board "
             f"{cal.pattern_size[0]}x{cal.pattern_size[1]} inner corners of {cal.square_size_m * 1000:g} mm, "
             f"{cal.mode} mode, {cal.seconds:.1f} s"]
    std = r.std or {}

    def par(name, v, digits):
        s = f"{name} {v:.{digits}f}"
        return s + (f" ± {std[name]:.{digits}f}" if name in std else "")
    lines.append("  " + "   ".join(par(n, v, 2) for n, v in (("fx", c.fx), ("fy", c.fy), ("cx", c.cx), ("cy", c.cy))))
    lines.append("  " + "   ".join(par(n, float(v), 4) for n, v in zip(("k1", "k2", "p1", "p2", "k3"), c.dist)))
    lines.append(f"RMS reprojection error {r.rms_px:.3f} px over {len(r.views_used)} view(s) used; "
                 f"{len(r.views_rejected)} rejected")
    width = max(len(n) for n in cal.paths)
    used = set(r.views_used)
    for n in cal.paths:
        if n in used:
            e = r.per_view_rms_px.get(n)
            lines.append(f"  used      {n:<{width}}  {e:.3f} px" if e is not None else f"  used      {n}")
        elif n in r.views_rejected:
            lines.append(f"  rejected  {n:<{width}}  {r.views_rejected[n]}")
        else:  # the paper mode keeps one trial's views
            lines.append(f"  unused    {n:<{width}}  not in the kept trial")
    if r.mode == "paper":
        best = min(range(len(r.trials)), key=lambda i: r.trials[i].rms_px)
        lines.append(f"paper protocol: {len(r.trials)} trials of {len(r.trials[0].views)} views, RMS (px): "
                     + " ".join(f"{t.rms_px:.3f}{'*' if i == best else ''}" for i, t in enumerate(r.trials))
                     + "  (* kept: the least RMS)")
    if out is not None:
        lines.append(f"wrote {out} (ROS camera_info)")
    return "\n".join(lines)


def write_image_calibration(cal: ImageCalibration, out, camera_name: str) -> Path:
    """Write the camera as a ROS camera_info YAML (atomic). Raises OutputError."""
    return save_ros_camera_info(out, cal.camera, camera_name)
