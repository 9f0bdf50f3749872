"""``calibrate internal``: every sensor of a capture folder (paper §3.1) — the board, the frames
paired, each sensor calibrated (and its depth, where the capture has depth views), the folder
written whole.
"""
from __future__ import annotations

import math
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path
from typing import Iterable, Sequence

import cv2
import numpy as np

from calib.atomic import atomic_write_text, json_text
from calib.calibration_files import save_kinect_calibration_set
from calib.corners import board_object_points, find_board_corners
from calib.cpu_dispatch import serial_work_threads
from calib.errors import ImageInputError, ImageSetError, ModelError, NotEnoughViewsError
from calib.internal import InternalCalibration, calibrate_internal
from calib.intrinsics import IntrinsicsResult
from calib.output_folder import PartialFolderWriter
from calib.output_policy import prepare_out_dir
from calib.progress import ProgressCallback, notify
from calib.rig import Rig, RigSensor
from calib.rig_yaml import save_rig
from calib.transforms import invert_T
from hardware.capture_folder import CaptureFolder, CaptureFrame, read_capture_folder
from hardware.errors import CaptureFolderError
from kinectnet.calibrate.inputs import (
    REPORT_JSON,
    REPORT_MD,
    RIG_OUT,
    ROBUST_MIN_VIEWS,
    _check_mode,
    _cv_reason,
    _mode_need_text,
    _show,
    views_needed,
)
from kinectnet.calibrate.report import internal_report_dict, internal_report_markdown
from kinectnet.calibrate.results import Board, InternalRun, SensorCalibration, SensorPairs
from kinectnet.errors import CalibrationFailedError


def board_of_capture(capture: CaptureFolder, pattern_size: tuple[int, int] | None = None,
                     square_size_m: float | None = None) -> Board:
    """The board to look for: ``pattern_size`` / ``square_size_m`` when given, else the frames'
    truth (renders), else the capture's scene description (``board_squares``,
    ``board_square_size_m``).

    Raises
    ------
    ImageSetError
        Frames whose truth disagrees about the board.
    ModelError
        Nothing says what the board is: give its corners and square size.
    """
    truth_boards = {(tuple(b.squares), float(b.square_size_m)) for f in capture.frames
                    if f.truth is not None and (b := f.truth.board) is not None}
    if len(truth_boards) > 1 and (pattern_size is None or square_size_m is None):
        raise ImageSetError(f"capture folder {capture.path}: its frames show different boards "
                            f"({sorted(truth_boards)}); calibrate one board at a time")
    found: list[tuple[tuple[int, int] | None, float | None, str]] = []
    if len(truth_boards) == 1:          # several (refused above unless the options settle it): none is taken
        (squares, size), = truth_boards
        found.append(((squares[0] - 1, squares[1] - 1), size, "truth"))
    scene = capture.scene or {}
    sq, size = scene.get("board_squares"), scene.get("board_square_size_m")
    if isinstance(sq, list) and len(sq) == 2 and all(isinstance(n, int) and n >= 4 for n in sq):
        found.append(((sq[0] - 1, sq[1] - 1), float(size) if isinstance(size, (int, float)) and size > 0 else None,
                      "scene"))
    pattern, square, sources = pattern_size, square_size_m, []
    if pattern_size is not None or square_size_m is not None:
        sources.append("options")
    for p, s, where in found:
        if pattern is None and p is not None:
            pattern = p
            sources.append(where)
        if square is None and s is not None:
            square = s
            sources.append(where)
    if pattern is None or square is None:
        raise ModelError(f"capture folder {capture.path}: neither its frames' truth nor its scene description "
                         f"says which board it shows; give the board's inner corners and square size "
                         f"(--corners 8x6 --square-mm 36 for the paper's board)")
    return Board(tuple(pattern), float(square), "+".join(dict.fromkeys(sources)))


def _frame_desc(f: CaptureFrame) -> str:
    return f"{f.id}" + (f" (view {f.view})" if f.view is not None else "")


def pair_frames(capture: CaptureFolder, sensor: str) -> SensorPairs:
    """Pair each lamp-lit IR frame of ``sensor`` with the RGB image of the same view.

    A view is the frames sharing a ``view`` number (a frame without one is a view of its own). In
    each view, the first IR image lit without the projector (``ir_projector: false``: lamps, the
    paper's Fig. 1c) pairs with the colour image of the same frame, or else with the view's first
    colour image (``rgb``, or ``rgb_bayer`` demosaiced). A render with ``--streams ir_lamps,rgb``
    has both in one frame per view.

    Raises
    ------
    CaptureFolderError
        The sensor has no frames, no lamp-lit IR, or no colour image.
    ImageSetError
        IR and RGB do not pair up: lamp-lit IR views without colour, or colour views without
        lamp-lit IR (both named).
    """
    frames = capture.frames_of(sensor)
    others = sorted({f.sensor for f in capture.frames} - {sensor})
    if not frames:
        raise CaptureFolderError(f"sensor {sensor}: capture folder {capture.path} has no frames of it"
                                 + (f" (it has frames of {', '.join(others)})" if others else " (it has no frames)"))

    def is_lamp_ir(f):
        return "ir" in f.files and f.ir_projector is False

    n_lamp = sum(map(is_lamp_ir, frames))
    n_rgb = sum(map(_has_rgb, frames))
    if not n_lamp:
        n_proj = sum(1 for f in frames if "ir" in f.files)
        raise CaptureFolderError(
            f"sensor {sensor}: none of its {len(frames)} frames has a lamp-lit IR image (ir_projector: false) "
            f"to calibrate the IR camera with ({n_proj} have projector-lit IR, where the dots hide the board); "
            f"capture with the projector blocked and lamps lit (kinectnet render --streams ir_lamps,rgb)")
    if not n_rgb:
        raise CaptureFolderError(f"sensor {sensor}: none of its {len(frames)} frames has a colour image (rgb "
                                 f"or rgb_bayer) to pair with its {n_lamp} lamp-lit IR images; capture both "
                                 f"(kinectnet render --streams ir_lamps,rgb)")
    views: dict[tuple, list[CaptureFrame]] = {}
    for f in frames:
        views.setdefault(("view", f.view) if f.view is not None else ("frame", f.id), []).append(f)
    out = SensorPairs(sensor, {})
    ir_alone, rgb_alone = [], []
    for fs in views.values():
        irs = [f for f in fs if is_lamp_ir(f)]
        rgbs = [f for f in fs if _has_rgb(f)]
        if irs and not rgbs:
            ir_alone.append(_frame_desc(irs[0]))
        elif rgbs and not irs and not all(_is_depth_view(f) for f in fs):
            rgb_alone.append(_frame_desc(rgbs[0]))
        if not (irs and rgbs):
            continue
        ir = irs[0]
        rgb = ir if _has_rgb(ir) else sorted(rgbs, key=lambda f: not f.lamps)[0]  # lamp-lit colour first
        name = ir.id if rgb is ir else f"{ir.id}+{rgb.id}"
        out.pairs[name] = (ir, rgb)
        for f in fs:
            if f is ir or f is rgb:
                continue
            why = ("a second lamp-lit IR frame of a view already paired" if is_lamp_ir(f) else
                   "a second colour frame of a view already paired" if _has_rgb(f) else
                   "no lamp-lit IR or colour image" if "ir" not in f.files else "projector-lit IR")
            out.unused[f.id] = why
    for f in frames:
        if not any(f is a or f is b for a, b in out.pairs.values()) and f.id not in out.unused:
            if not is_lamp_ir(f) and not _has_rgb(f) and "depth_raw" not in f.files:
                out.unused[f.id] = "projector-lit IR" if "ir" in f.files else "no lamp-lit IR or colour image"
    if ir_alone or rgb_alone:
        raise ImageSetError(
            f"sensor {sensor}: IR and RGB images must pair up (a lamp-lit IR and a colour image of each view); "
            f"{len(ir_alone)} lamp-lit IR without colour ({_show(ir_alone) or 'none'}), "
            f"{len(rgb_alone)} colour without lamp-lit IR ({_show(rgb_alone) or 'none'}) "
            f"in capture folder {capture.path}")
    out.has_truth = all(a.truth is not None and b.truth is not None for a, b in out.pairs.values())
    return out


def _has_rgb(f: CaptureFrame) -> bool:
    return "rgb" in f.files or "rgb_bayer" in f.files


def _is_depth_view(f: CaptureFrame) -> bool:
    """A depth view of ``kinectnet capture internal``: raw depth (and colour), no IR image."""
    return "depth_raw" in f.files and "ir" not in f.files


def _load_rgb(capture: CaptureFolder, f: CaptureFrame) -> np.ndarray:
    if "rgb" in f.files:
        return capture.load(f, "rgb")
    from sim.bayer import demosaic_grbg
    return demosaic_grbg(capture.load(f, "rgb_bayer"))


def _output_names(sensors: Iterable[str]) -> list[str]:
    names = []
    for s in sensors:
        names += [f"{s}_ir.yaml", f"{s}_rgb.yaml", f"{s}_ir_opencv.yml", f"{s}_rgb_opencv.yml", f"{s}.yaml"]
    return names + [RIG_OUT, REPORT_JSON, REPORT_MD]


class _InternalFolderWriter(PartialFolderWriter):
    """The internal calibration's folder, put in place whole (:mod:`calib.output_folder`)."""

    _what = "output folder"
    _folder = "output folder"
    _a_what = "an internal calibration folder"
    _writer = "calibration writer"
    _kind = "internal calibration"


#: Degree of the disparity distortion fitted with a unit's depth model: the one the views
#: support, none to 3 (calib.depth_calibration.select_distortion_degree): a polynomial the views
#: do not hold up bends the depth of the image regions no board covered.
DEPTH_DISTORTION_DEGREE = "auto"
#: Bootstrap draws behind the depth model's σ.
DEPTH_BOOTSTRAP = 30


def depth_frames_of(capture: CaptureFolder, pairs: SensorPairs) -> tuple[dict[str, CaptureFrame], list[CaptureFrame]]:
    """A sensor's frames with raw depth (projector lit), the first of each view: (per pair name,
    the one of the pair's view; the depth views of ``kinectnet capture internal``, raw depth and
    colour in a view with no lamp-lit IR pair, whose board pose comes from the colour image)."""
    by_view: dict[int, CaptureFrame] = {}
    for f in capture.frames_of(pairs.sensor):
        if f.view is not None and "depth_raw" in f.files and f.ir_projector is not False:
            by_view.setdefault(f.view, f)
    paired = {name: by_view[ir.view] for name, (ir, _) in pairs.pairs.items()
              if ir.view is not None and ir.view in by_view}
    views = {ir.view for ir, _ in pairs.pairs.values()}
    colour = [f for v, f in by_view.items() if v not in views and _is_depth_view(f) and _has_rgb(f)]
    return paired, colour


def focal_scale_sigma(result: IntrinsicsResult) -> float:
    """Relative 1σ of a camera's scale: the mean of σ(fx)/fx and σ(fy)/fy from its calibration's
    covariance (NaN where the calibration has none, e.g. the paper's protocol). A board pose
    through that camera is as far off in distance."""
    if not result.std:
        return math.nan
    c = result.camera
    return 0.5 * (result.std["fx"] / c.fx + result.std["fy"] / c.fy)


def calibrate_sensor_depth(capture: CaptureFolder, pairs: SensorPairs, cal: InternalCalibration, board: Board,
                           seed: Sequence[int] = (0,)):
    """Fit one unit's depth model (and its disparity distortion) to the raw depth of its board
    views with :func:`calib.depth_calibration.calibrate_depth`. Two kinds of view:

    - a projector-lit frame of a view that also has a lamp-lit IR frame (a render: the board does
      not move between the two): the board's pose from the IR corners through the calibrated IR
      camera;
    - a depth view of ``kinectnet capture internal`` (raw depth and colour, no IR: the projector
      of a Kinect 1414 cannot be switched off, so its lamp-lit frames cannot have depth): the
      pose from the colour corners through the calibrated colour camera and T_ir_rgb.

    Returns
    -------
    (DepthCalibration or None, dict of str → str)
        The fit, None when no view has a frame with raw depth or the views cannot make one; and
        the depth frames left out with why — a frame whose board has too few pixels with depth,
        or whose board was not found — and, when there is no fit although there are depth
        frames, why under ``"calibration"`` (fewer than 3 usable views, or boards at too similar
        distances to tell dc0 from dc1: the message names the views' distances).
        A depth image of the wrong size is an error (a bad capture, not a bad view).
    """
    from calib.depth_calibration import calibrate_depth, observation_from_view
    from calib.internal import board_pose, board_poses
    from kinectnet.fidelity import interior_rect, pattern_rect
    frames, colour_frames = depth_frames_of(capture, pairs)
    if not frames and not colour_frames:
        return None, {}
    k = cal.kinect
    obj = board_object_points(board.pattern_size, board.square_size_m)
    poses = board_poses(cal.ir_views, k.ir, obj, {})   # every pose by PnP with the final IR camera
    squares = (board.pattern_size[0] + 1, board.pattern_size[1] + 1)
    region = interior_rect(pattern_rect(squares, board.square_size_m))
    # each view's pose is as far off in scale as the focal of the camera it came through
    ir_scale, rgb_scale = focal_scale_sigma(cal.ir), focal_scale_sigma(cal.rgb)
    views: list[tuple[CaptureFrame, np.ndarray, float]] = []
    skipped = {}
    for name, f in frames.items():
        if name not in poses:
            skipped[f.id] = "the board was not found in the view's lamp-lit IR image"
        else:
            views.append((f, poses[name], ir_scale))
    for f in colour_frames:
        corners = find_board_corners(_load_rgb(capture, f), board.pattern_size)
        T_rgb_board = None if corners is None else board_pose(corners, k.rgb, obj)
        if T_rgb_board is None:
            skipped[f.id] = (f"no {board.pattern_size[0]}×{board.pattern_size[1]} board found in the colour image "
                             f"(the depth view's board pose comes from it)")
        else:
            views.append((f, k.T_ir_rgb @ T_rgb_board, rgb_scale))
    obs, scales = [], []
    for f, T_ir_board, scale in views:
        raw = k.undo_depth_offset(capture.load(f, "depth_raw"))
        try:
            obs.append(observation_from_view(f"sensor {pairs.sensor} frame {f.id}", raw, k.ir, T_ir_board, region,
                                             step_px=4))
            scales.append(scale)
        except ImageInputError as e:
            if "pixels with depth" not in str(e):
                raise
            skipped[f.id] = str(e)
    try:
        return calibrate_depth(obs, DEPTH_DISTORTION_DEGREE, bootstrap=DEPTH_BOOTSTRAP, seed=list(seed),
                               scale_sigma=float(np.mean(scales)) if scales else 0.0), skipped
    except (NotEnoughViewsError, ModelError) as e:
        skipped["calibration"] = f"depth model not calibrated: {e}"
        return None, skipped


def run_internal(capture_dir, out_dir, *, sensors: Sequence[str] | None = None, mode: str = "robust",
                 seed: int = 0, pattern_size: tuple[int, int] | None = None, square_size_m: float | None = None,
                 overwrite: bool = False, progress: ProgressCallback | None = None,
                 truth_rig: Rig | None = None) -> InternalRun:
    """Calibrate every sensor of a capture folder (paper §3.1) and write the results.

    Parameters
    ----------
    capture_dir : str or os.PathLike
        A capture folder (``kinectnet render --streams ir_lamps,rgb``, or a real capture).
    out_dir : str or os.PathLike
        Where to write: per sensor ``<S>.yaml``, ``<S>_ir.yaml``, ``<S>_rgb.yaml`` (ROS),
        ``<S>_ir_opencv.yml``, ``<S>_rgb_opencv.yml``; ``rig.yaml``; ``internal_report.md`` and
        ``internal_report.json``. Created if needed.
    sensors : sequence of str, optional
        Sensors to calibrate; by default every sensor of the capture's rig that has frames
        (those without are skipped and named).
    mode : ``"robust"`` or ``"paper"``
    seed : int
        Seeds the paper protocol's random subsets (per sensor: ``[seed, index in the rig]``).
    pattern_size, square_size_m : optional
        The board; by default from the frames' truth or the capture's scene description.
    overwrite : bool
        Replace files of those names already in ``out_dir``.
    progress : ProgressCallback, optional
        A message (:class:`calib.progress.Progress`, stage ``internal_calibration``, total 0) as
        each sensor starts, and one where its depth model is not calibrated.
    truth_rig : Rig, optional
        The rendered units' true models, where the capture's ``rig.yaml`` holds what the pipeline
        starts from instead (the experiment: factory depth models); the report's truth. Default:
        the capture's rig.

    Raises
    ------
    CaptureFolderError, RigFileError
        A bad capture folder (a file of the wrong size names it), or a named sensor without frames.
    ImageSetError
        IR and RGB that do not pair up (named).
    NotEnoughViewsError
        Fewer pairs, or views with the board found, than the mode needs (names the sensor and
        the counts).
    ModelError
        Unknown sensor, bad mode, no board known.
    OutputError
        The output folder cannot be written or holds files of these names (without ``overwrite``).

    Nothing is written unless every sensor calibrates.
    """
    t0 = time.perf_counter()
    _check_mode(mode)
    out = Path(out_dir)
    capture = read_capture_folder(capture_dir)
    rig = capture.rig
    with_frames = [s for s in rig.names if capture.frames_of(s)]
    skipped: dict[str, str] = {}
    if sensors:
        chosen = list(dict.fromkeys(sensors))
        for s in chosen:
            rig.sensor(s)  # names an unknown sensor
    else:
        chosen = with_frames
        skipped = {s: "no frames in the capture folder" for s in rig.names if s not in with_frames}
        if not chosen:
            raise CaptureFolderError(f"capture folder {capture.path} has no frames of any sensor of rig "
                                     f"'{rig.name}' ({', '.join(rig.names)})")
    board = board_of_capture(capture, pattern_size, square_size_m)
    names = _output_names(chosen)
    prepare_out_dir(out, overwrite=overwrite, inputs=[capture.path],  # before the work, not after
                    marker_kind=_InternalFolderWriter._kind)
    need = views_needed(mode)
    plans = []
    for s in chosen:  # every sensor's input is checked before the first is calibrated
        p = pair_frames(capture, s)
        if len(p.pairs) < need:
            raise NotEnoughViewsError(
                f"sensor {s}: {_mode_need_text(mode)} needs at least {need} IR/RGB pairs with the board "
                f"found; capture folder {capture.path} has {len(p.pairs)} pairs of {s}"
                + (f" (--mode robust needs {ROBUST_MIN_VIEWS})" if mode == "paper" and len(p.pairs) >= ROBUST_MIN_VIEWS
                   else ""))
        plans.append(p)
    def calibrate_one(p) -> SensorCalibration:
        ts = time.perf_counter()
        ir = {n: capture.load(a, "ir") for n, (a, _) in p.pairs.items()}
        rgb = {n: _load_rgb(capture, b) for n, (_, b) in p.pairs.items()}
        truth = (truth_rig or rig).kinect(p.sensor)
        seq = [int(seed), rig.names.index(p.sensor)]
        try:
            cal = calibrate_internal(ir, rgb, board.pattern_size, board.square_size_m, sensor=p.sensor, mode=mode,
                                     depth=rig.kinect(p.sensor).depth, rng=np.random.default_rng(seq))
        except cv2.error as e:
            raise CalibrationFailedError(f"sensor {p.sensor}: OpenCV's calibration failed on {len(p.pairs)} pairs "
                                         f"({_cv_reason(e)}); are the views all alike?") from e
        del ir, rgb
        depth, depth_skipped = calibrate_sensor_depth(capture, p, cal, board, seq)
        if depth is not None:
            cal = replace(cal, kinect=replace(cal.kinect, depth=depth.depth_model(cal.kinect.depth)))
        return SensorCalibration(p.sensor, cal, p, truth if p.has_truth else None, seq,
                                 time.perf_counter() - ts, depth, depth_skipped)

    # Sensors are calibrated on every core at once (calib.cpu_dispatch.serial_work_threads:
    # the image decoding, OpenCV's board search and calibration each run on one core): each from
    # its own frames and its own seed, so the results are those of one after another; reported
    # in order, and the first sensor that fails, in order, is the error.
    done = []
    with ThreadPoolExecutor(max(1, min(serial_work_threads(), len(plans)))) as pool:
        futures = [pool.submit(calibrate_one, p) for p in plans]
        try:
            for i, (p, f) in enumerate(zip(plans, futures)):
                notify(progress, "internal_calibration", message=f"[{i + 1}/{len(plans)}] {p.sensor}: "
                                                                  f"{len(p.pairs)} pairs, {mode} mode")
                sc = f.result()
                if "calibration" in sc.depth_skipped:
                    notify(progress, "internal_calibration", message=f"{p.sensor}: {sc.depth_skipped['calibration']}")
                done.append(sc)
        finally:
            for f in futures:
                f.cancel()
    run = InternalRun(capture.path, out, mode, int(seed), board, rig, capture.source, done, skipped,
                      [out / n for n in names])
    run.total_s = time.perf_counter() - t0
    _write_internal(run, overwrite)
    return run


def estimated_rig(run: InternalRun) -> Rig:
    """The rig of the calibrated sensors: their estimated Kinect models at the capture rig's
    poses, referenced to the capture rig's reference when it was calibrated, else to the first
    calibrated sensor."""
    rig = run.rig
    names = [sc.sensor for sc in run.sensors]
    ref = rig.reference if rig.reference in names else names[0]
    T_ref_old = invert_T(rig.sensor(ref).T_ref_sensor)
    sensors = []
    for sc in run.sensors:
        T = np.eye(4) if sc.sensor == ref else T_ref_old @ rig.sensor(sc.sensor).T_ref_sensor
        sensors.append(RigSensor(sc.sensor, sc.calibration.kinect, T, rig.sensor(sc.sensor).serial))
    return Rig(tuple(sensors), ref, rig.T_world_sensor(ref), name=rig.name)


def _write_internal(run: InternalRun, overwrite: bool) -> None:
    """Write the folder whole, in place of an earlier one only once it is complete."""
    rig = estimated_rig(run)  # built before anything is written: a bad model fails here
    report = internal_report_dict(run)
    texts = {REPORT_JSON: json_text(report),
             REPORT_MD: internal_report_markdown(run, report)}
    with _InternalFolderWriter(run.out, overwrite=overwrite, inputs=[run.capture],
                               marker_info={"capture": str(run.capture), "mode": run.mode}) as w:
        staging = w.partial_path
        for sc in run.sensors:
            save_kinect_calibration_set(staging, sc.calibration.kinect, sc.sensor,
                                        serial=run.rig.sensor(sc.sensor).serial, extra=_extra(sc, run))
        save_rig(rig, staging / RIG_OUT)
        for n, text in texts.items():
            atomic_write_text(staging / n, text)


def _extra(sc: SensorCalibration, run: InternalRun) -> dict:
    """What a sensor's Kinect calibration YAML keeps in ``extra``."""
    cal = sc.calibration

    def cam(r: IntrinsicsResult):
        return {"rms_px": r.rms_px, "std": r.std, "views_used": list(r.views_used),
                "views_rejected": dict(r.views_rejected),
                "trials": [{"rms_px": t.rms_px, "views": list(t.views)} for t in r.trials]}
    ext = cal.extrinsics
    return {
        "method": f"kinectnet calibrate internal, {cal.mode} mode (paper §3.1)",
        "capture": str(run.capture),
        "seed": list(sc.seed),
        "board": {"inner_corners": list(run.board.pattern_size), "square_size_m": run.board.square_size_m},
        "pairs": len(sc.pairs.pairs),
        "ir": cam(cal.ir),
        "rgb": cam(cal.rgb),
        "T_rgb_ir": {"eq1": ext.T_rgb_ir_eq1, "refined_fixed_intrinsics": ext.T_rgb_ir,
                     "eq1_rejected_pairs": list(ext.rejected), "eq1_spread_mm": ext.spread_mm,
                     "eq1_spread_deg": ext.spread_deg, "refined_rms_px": ext.refined_rms_px,
                     "joint_rms_px": None if cal.joint is None else cal.joint.rms_px},
        "depth": "factory constants from the capture rig (internal calibration does not estimate them); "
                 "focal_px = the calibrated IR fx",
    }
