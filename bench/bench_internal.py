"""Benchmark (not a test): how long one sensor's internal calibration (paper §3.1) takes.

Sensor K1 of the paper's rig, 100 synchronised lamp-lit IR / RGB pairs of the 9×7 board
(``kinectnet render --sensor K1 --views 100 --streams ir_lamps,rgb``), rendered first and not
timed. Timed, for the paper's protocol (10 trials of 30 views, least RMS kept, T_rgb_ir by Eq. 1
refined with the intrinsics fixed) and for the robust mode (all views, outliers rejected, joint
refinement), split into the stages of :func:`calib.internal.calibrate_internal`:

* corner detection — :func:`calib.intrinsics.detect_board_views` on the 100 IR and 100 RGB images;
* intrinsics — :func:`calib.intrinsics.calibrate_intrinsics` of both cameras;
* extrinsics — :func:`calib.extrinsics_rgb_ir.calibrate_rgb_ir` (Eq. 1 per pair, rotation
  averaging, ``stereoCalibrate`` with the intrinsics fixed) and, in the robust mode,
  :func:`~calib.extrinsics_rgb_ir.joint_refine`;

then ``calibrate_internal`` called whole (the stages' sum, checked to give the same model), and
``kinectnet calibrate internal`` end to end (:func:`kinectnet.calibrate.run_internal`: reading
the capture folder and decoding its PNGs, calibrating, writing the files and reports). The
issue's aim: ≤ 20 s for the paper protocol. Each figure is the median of ``--repeat`` runs.

Run: ``python bench/bench_internal.py [--views 100] [--repeat 1] [--capture DIR]``.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from calib.corners import board_object_points, forget_board_searches
from calib.evaluation import camera_errors, transform_errors
from calib.extrinsics_rgb_ir import calibrate_rgb_ir, joint_refine
from calib.internal import calibrate_internal
from calib.intrinsics import calibrate_intrinsics, detect_board_views
from hardware.capture_folder import CaptureWriter, read_capture_folder
from kinectnet.calibrate import board_of_capture, pair_frames, run_internal
from kinectnet.scenarios import BoardScenario, ShotRenderer, plan_shots
from scenes.paper_rig import paper_rig

SENSOR = "K1"
GOAL_S = 20.0


def render_capture(out: Path, views: int, seed: int) -> float:
    """Render ``views`` lamp-lit IR + RGB pairs of K1 into ``out``; returns the seconds."""
    t0 = time.perf_counter()
    rig = paper_rig()
    scenario = BoardScenario()
    shots = plan_shots(rig, [SENSOR], views, seed, ("ir_lamps", "rgb"), scenario)
    renderer = ShotRenderer(rig)
    with CaptureWriter(out, rig, scene=scenario.describe()) as w:
        for shot in shots:
            frame, _ = renderer.render(shot)
            w.add_kinect_frame(frame, seed=shot.seed, view=shot.view, board=shot.board,
                               T_world_board=shot.T_world_board)
    return time.perf_counter() - t0


def staged(ir, rgb, board, mode: str, depth, seq):
    """calibrate_internal's steps one by one, timed: (seconds per stage, (ir, rgb, T_rgb_ir))."""
    obj = board_object_points(board.pattern_size, board.square_size_m)
    rng = np.random.default_rng(seq)
    t = {}
    forget_board_searches()     # time the searches, not the kept results of an earlier run's
    t0 = time.perf_counter()
    ir_views = detect_board_views(ir, board.pattern_size, f"sensor {SENSOR} IR")
    rgb_views = detect_board_views(rgb, board.pattern_size, f"sensor {SENSOR} RGB")
    t["corners"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    r_ir = calibrate_intrinsics(ir_views, obj, mode, rng)
    r_rgb = calibrate_intrinsics(rgb_views, obj, mode, rng)
    t["intrinsics"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    ext = calibrate_rgb_ir(obj, ir_views.corners, rgb_views.corners, r_ir.T_cam_board, r_rgb.T_cam_board,
                           r_ir.camera, r_rgb.camera, f"sensor {SENSOR}")
    model = (r_ir.camera, r_rgb.camera, ext.T_rgb_ir)
    if mode == "robust":
        pairs = [n for n in r_ir.views_used if n in set(r_rgb.views_used)]
        j = joint_refine(obj, ir_views.corners, rgb_views.corners, pairs, r_ir.camera, r_rgb.camera, f"sensor {SENSOR}")
        model = (j.ir, j.rgb, j.T_rgb_ir)
    t["extrinsics"] = time.perf_counter() - t0
    return t, model


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--views", type=int, default=100, help="pairs to render (default 100)")
    ap.add_argument("--repeat", type=int, default=1, help="timed runs per row, median (default 1)")
    ap.add_argument("--seed", type=int, default=0, help="render and protocol seed (default 0)")
    ap.add_argument("--capture", metavar="DIR", help="use this capture folder instead of rendering one")
    args = ap.parse_args(argv)
    n = max(args.repeat, 1)

    with tempfile.TemporaryDirectory(prefix="bench_internal_") as tmp:
        tmp = Path(tmp)
        if args.capture:
            cap_path = Path(args.capture)
            print(f"capture: {cap_path} (given)")
        else:
            cap_path = tmp / "cap"
            s = render_capture(cap_path, args.views, args.seed)
            print(f"capture: {args.views} pairs of {SENSOR} rendered in {s:.1f} s (not timed)")
        capture = read_capture_folder(cap_path)
        board = board_of_capture(capture)
        pairs = pair_frames(capture, SENSOR)
        t0 = time.perf_counter()
        ir = {k: capture.load(a, "ir") for k, (a, _) in pairs.pairs.items()}
        rgb = {k: capture.load(b, "rgb") for k, (_, b) in pairs.pairs.items()}
        load_s = time.perf_counter() - t0
        truth = capture.rig.kinect(SENSOR)
        seq = [args.seed, capture.rig.names.index(SENSOR)]

        rows, acc = [], []
        for mode in ("paper", "robust"):
            stages, whole, e2e = [], [], []
            for i in range(n):
                t, model = staged(ir, rgb, board, mode, truth.depth, seq)
                stages.append(t)
                forget_board_searches()
                t0 = time.perf_counter()
                cal = calibrate_internal(ir, rgb, board.pattern_size, board.square_size_m, SENSOR, mode,
                                         truth.depth, np.random.default_rng(seq))
                whole.append(time.perf_counter() - t0)
                same = (cal.kinect.ir.fx == model[0].fx and cal.kinect.rgb.fx == model[1].fx
                        and np.array_equal(cal.kinect.T_rgb_ir, model[2]))
                forget_board_searches()
                t0 = time.perf_counter()
                run_internal(cap_path, tmp / f"cal_{mode}_{i}", sensors=[SENSOR], mode=mode, seed=args.seed)
                e2e.append(time.perf_counter() - t0)
            med = {k: statistics.median(t[k] for t in stages) for k in stages[0]}
            rows.append((mode, med["corners"], med["intrinsics"], med["extrinsics"], sum(med.values()),
                         statistics.median(whole), statistics.median(e2e), same))
            ei = camera_errors(cal.kinect.ir, truth.ir)
            er = camera_errors(cal.kinect.rgb, truth.rgb)
            et = transform_errors(cal.kinect.T_rgb_ir, truth.T_rgb_ir)
            acc.append((mode, ei, er, et))

    print(f"\ninternal calibration of one sensor ({SENSOR}, {len(pairs.pairs)} pairs), seconds "
          f"(median of {n}); {os.cpu_count()} CPU cores; decoding the {2 * len(pairs.pairs)} PNGs: {load_s:.2f} s\n")
    head = ("mode", "corners", "intrinsics", "extrinsics", "sum", "calibrate_internal", "CLI end to end", "≤ 20 s")
    print(f"{head[0]:<8}{head[1]:>9}{head[2]:>12}{head[3]:>12}{head[4]:>8}{head[5]:>20}{head[6]:>16}{head[7]:>8}")
    for mode, c, i, e, s, w, x, same in rows:
        label = "paper" if mode == "paper" else "robust"
        verdict = ("yes" if w <= GOAL_S else "NO") if mode == "paper" else ""
        print(f"{label:<8}{c:9.2f}{i:12.2f}{e:12.2f}{s:8.2f}{w:20.2f}{x:16.2f}{verdict:>8}"
              + ("" if same else "   (staged result differs from calibrate_internal!)"))
    print("\n(paper: 10 trials of 30 views, least RMS kept, Eq. 1 + stereoCalibrate with the intrinsics fixed; "
          "robust: all views, outliers rejected, joint stereoCalibrate. CLI end to end adds reading the "
          "capture, decoding the PNGs, the report and writing the files.)")
    print("\naccuracy against the truth (the same runs):")
    print(f"{'mode':<8}{'IR fx %':>9}{'IR dist px':>12}{'RGB fx %':>10}{'RGB dist px':>13}{'T mm':>8}{'R deg':>8}")
    for mode, ei, er, et in acc:
        print(f"{mode:<8}{ei['fx_pct']:+9.3f}{ei['distortion_px']:12.3f}{er['fx_pct']:+10.3f}"
              f"{er['distortion_px']:13.3f}{et['translation_mm']:8.3f}{et['rotation_deg']:8.4f}")
    print("(dist px: the distortion's effect, max over a grid of the whole image; T, R: T_rgb_ir's errors)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
