"""The ``kinectnet`` command line.

    kinectnet doctor
    kinectnet render --rig paper --sensor K1 --views 4 --seed 0 --streams ir_lamps,depth --out DIR
    kinectnet demo --out DIR [--quick] [--rig FILE.yaml] [--vehicle car|van|MESH] [--resume]
    kinectnet calibrate intrinsics IMAGE... --corners 8x6 --square-mm 36 --out FILE.yaml [--mode robust|paper]
    kinectnet plan --rig RIG.yaml --vehicle car [--out DIR]        (layout analysis and report)
    kinectnet plan search --vehicle car --sensors 5 [--scheduler ADDRESS] [--out DIR]
    kinectnet calibrate internal CAPTURE_DIR --out OUT_DIR [--mode robust|paper] [--sensor K1 ...] [--seed S]
    kinectnet capture internal|network|scan|floor --rig RIG.yaml --out DIR [--simulate [--usb] | --replay K1=REC ...]
    kinectnet capture network --rig RIG.yaml --placements PLAN_DIR|plan.json --out DIR   (the planner's placements)
    kinectnet fuse SCAN_DIR --rig CAL_RIG.yaml --floor FLOOR_DIR|FLOOR.yaml --out DIR [--no-mesh] [--draws N]

The commands that render (doctor, render, demo, capture, plan) take ``--variant auto|llvm_ad_rgb|cuda_ad_rgb``:
it sets ``KINECTNET_VARIANT`` before anything renders (``sim.mitsuba_backend``; docs/numerics.md).

Errors of ours (``KinectnetError``: a bad rig file, an unknown sensor, an output folder that
cannot be written, a sensor that sees nothing) are printed as one line, ``kinectnet: error: …``,
on stderr, with exit status 2; so are usage errors (argparse). ``doctor`` exits 1 when a
required check fails. Ctrl-C exits 130; the capture writer has then removed its partial folder.

Each command imports what it runs inside its own function, on purpose: building the parser loads
neither Mitsuba/Dr.Jit nor Open3D nor PyUSB, so ``kinectnet doctor`` starts on a machine where one
of them cannot load (the libLLVM and libusb traps it diagnoses) and ``--help`` does not wait for them.
"""
from __future__ import annotations

import argparse
import functools
import sys
import time

from calib.errors import KinectnetError, ModelError
from calib.progress import Progress, ProgressCallback, notify
# argument types (argparse turns ArgumentTypeError into a usage error, exit 2)
from kinectnet.arg_types import corners as _corners, positive_float as _positive_float, positive_int as _positive_int
from kinectnet.arg_types import file_inputs as _file_inputs, seed as _seed, streams as _streams
from kinectnet.arg_types import count as _count, replay as _replay

__all__ = ["main", "build_parser"]

EXIT_USAGE = 2
EXIT_DOCTOR_FAILED = 1
EXIT_INTERRUPTED = 130


def build_parser() -> argparse.ArgumentParser:
    """The ``kinectnet`` argument parser: every command as a sub-parser whose ``func`` default runs it
    (``plan`` and ``fidelity`` added by their own modules). Builds without loading Mitsuba, Open3D or PyUSB."""
    from kinectnet.scenarios import SCENARIOS, STREAMS, WALL_DISTANCE_M
    p = argparse.ArgumentParser(prog="kinectnet", description="Simulated network of Kinect v1 sensors: "
                                "render, check, calibrate.")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    d = sub.add_parser("doctor", help="check that the dependencies load and run")
    d.set_defaults(func=_cmd_doctor)

    r = sub.add_parser("render", help="render frames of a rig into a capture folder",
                       description="Render views of a scene for the chosen sensors of a rig and write them, "
                                   "with their truth, as a capture folder (all at once or not at all).")
    r.add_argument("--rig", default="paper", help="'paper' (the built-in rig) or a rig YAML file (default: paper)")
    r.add_argument("--sensor", action="extend", nargs="+", metavar="NAME",
                   help="sensor(s) to render (default: all of the rig's)")
    r.add_argument("--views", type=_positive_int, default=4, help="views per sensor (default: 4)")
    r.add_argument("--seed", type=_seed, default=0, help="seeds board poses and noise (default: 0)")
    r.add_argument("--streams", type=_streams, default=STREAMS,
                   help=f"comma-separated, of {','.join(STREAMS)} (default: all); ir_lamps and "
                        f"ir_projector are rendered as two frames of the same view")
    r.add_argument("--scene", choices=SCENARIOS + ("network",), default="board",
                   help=f"board: a 9×7 board held in front (0.6–2.5 m), the floor, a wall at "
                        f"{WALL_DISTANCE_M} m; plane: a flat white wall at --distance; "
                        f"floor: the bare floor; network: --views board placements in every overlap of "
                        f"two sensors, seen by both with both projectors on (for calibrate network) "
                        f"(default: board)")
    r.add_argument("--distance", type=_positive_float, default=None, metavar="M",
                   help="--scene plane only: distance of the plane, metres, within the sensors' depth range "
                        "(default: 1.5)")
    r.add_argument("--out", required=True, metavar="DIR", help="capture folder to write")
    r.add_argument("--overwrite", action="store_true",
                   help="replace DIR if it holds an earlier capture (a folder kinectnet wrote, holding nothing "
                        "else), once the new one is complete")
    r.set_defaults(func=_cmd_render)

    m = sub.add_parser("demo", help="the paper's whole experiment in simulation: calibrate, scan, fuse, measure",
                       description="The paper's experiment (§3–4) on a simulated rig: internal calibration of every "
                                   "sensor (Tables 1, 2), network calibration by the paper's method and the exact "
                                   "method, a slotted capture of each vehicle, fusion in the reference's frame, the "
                                   "vehicle measured (Table 3, truth beside estimate and the paper's figures). "
                                   "Writes calibration files, <vehicle>.ply, results.json and report.md (with "
                                   "pictures) to --out.")
    m.add_argument("--out", required=True, metavar="DIR", help="the run's folder")
    m.add_argument("--quick", action="store_true",
                   help="fewer views (16 per sensor, 3 placements per pair, no mesh): about 2–3 minutes")
    m.add_argument("--rig", default="paper", help="'paper' (built in), 'paper-real-units' (the same with units whose "
                                                  ""
                                                  "depth differs from the factory model), 'ring', or a rig YAML file "
                                                  "(default: paper)")
    m.add_argument("--vehicle", action="append", metavar="NAME|FILE",
                   help="car, van (the paper's) or a mesh file (OBJ/PLY/GLB/STL, x along the length, z up, metres); "
                        "repeat for several (default: car and van)")
    m.add_argument("--seed", type=_seed, default=0, help="seeds every render and random choice (default: 0)")
    m.add_argument("--internal-views", type=_positive_int, metavar="N",
                   help="board views per sensor for the internal calibration (default: 100; 16 with --quick)")
    m.add_argument("--per-pair", type=_positive_int, metavar="N",
                   help="board placements per overlapping pair (default: 16; 3 with --quick)")
    m.add_argument("--depth-views", type=_count, default=None, metavar="N",
                   help="of each sensor's internal views, N spread over distance also with a projector-lit depth "
                        "frame: each "
                        "unit's depth model calibrated, and Table 3 also without it (default: 0; try it with "
                        "--rig paper-real-units, whose units differ from the factory model as real ones do)")
    m.add_argument("--no-icp", action="store_true", help="skip the ICP refinement")
    m.add_argument("--no-mesh", action="store_true", help="skip the TSDF mesh")
    g = m.add_mutually_exclusive_group()
    g.add_argument("--overwrite", action="store_true",
                   help="replace an earlier run in DIR (a folder kinectnet wrote, holding nothing else), once the "
                        "new run is complete")
    g.add_argument("--resume", action="store_true",
                   help="finish an interrupted run in DIR (same settings), reusing the stages it finished whose "
                        "files are still as they were written")
    m.set_defaults(func=_cmd_demo)

    dv = sub.add_parser("devices", help="list the Kinects attached on USB (serial, model, bus)",
                        description="List the Kinect for Xbox 360 cameras on USB: serial (what a rig file maps "
                                    "sensor names to), model, bus and address. Says so when there are none.")
    dv.set_defaults(func=_cmd_devices)

    cp = sub.add_parser("capture", help="capture a rig's Kinects into a capture folder (internal, network, scan, "
                                        "floor)",
                        description="Capture with the rig's Kinects, mapped to its sensors by the serials in the "
                                    "rig file: 'internal' guides the operator sensor by sensor (cover the "
                                    "projector, lamps on, move the board) and keeps the views whose board is found "
                                    "in the IR and colour images; 'network' takes board placements in every "
                                    "overlapping pair, both projectors on; 'scan' runs the time slots; 'floor' "
                                    "takes --frames depth frames of the empty bay from each sensor alone. The "
                                    "folder goes to `kinectnet calibrate internal|network` and `kinectnet fuse` as "
                                    "rendered captures do. --simulate runs the same capture on the rig's simulated "
                                    "sensors (with --usb, through the PyUSB driver and emulated USB Kinects on the "
                                    "wall clock), the operator's part done by the simulation; --replay plays "
                                    "each sensor from a recording (kinectnet's or libfreenect's fakenect).")
    cp.add_argument("what", choices=("internal", "network", "scan", "floor"))
    cp.add_argument("--rig", required=True,
                    help="rig YAML file (sensors with their serials), or 'paper' with --simulate")
    cp.add_argument("--out", required=True, metavar="DIR", help="capture folder to write")
    cp.add_argument("--views", type=_positive_int, default=None,
                    help="internal: views to accept per sensor (default: 20)")
    cp.add_argument("--depth-views", type=_count, default=None, metavar="N",
                    help="internal: after the lamp-lit views, depth views per sensor with the projector uncovered, "
                         "the board from 0.7 m to 3 m, for the unit's depth model (default: 10; 0: none)")
    cp.add_argument("--per-pair", type=_positive_int, default=None,
                    help="network: placements per pair (default: 4; with --placements, every planned one)")
    cp.add_argument("--placements", metavar="PLAN", default=None,
                    help="network: hold the board where a plan says (the plan.json of kinectnet plan, or its "
                         "folder): its calibrated pairs, each at its recommended placements in turn; the operator "
                         "is told where (\"pair (K1, K2), placement 3/12: hold the board at x=… y=… …\"), a "
                         "simulated rig puts the board there")
    cp.add_argument("--sensor", action="extend", nargs="+", metavar="NAME", help="internal, floor: only these "
                                                                                 "sensors")
    cp.add_argument("--frames", type=_positive_int, default=None,
                    help="floor: depth frames per sensor (default: 8)")
    cp.add_argument("--replay", type=_replay, action="append", metavar="SENSOR=DIR",
                    help="play sensor SENSOR from the recording folder DIR instead of its Kinect (repeat for each "
                         "sensor the capture needs); the operator is not asked anything")
    cp.add_argument("--simulate", action="store_true", help="the rig's sensors simulated (no hardware)")
    cp.add_argument("--usb", action="store_true",
                    help="with --simulate: through the PyUSB driver and emulated USB Kinects")
    cp.add_argument("--vehicle", default=None, help="scan with --simulate: car or van (default: car)")
    cp.add_argument("--seed", type=_seed, default=None, help="with --simulate: seeds the frames and board poses")
    cp.add_argument("--overwrite", action="store_true",
                    help="replace DIR if it holds an earlier capture (a folder kinectnet wrote, holding nothing "
                         "else), "
                         "once the new one is complete; an interrupted capture is kept beside it as DIR.interrupted")
    cp.set_defaults(func=_cmd_capture)

    from kinectnet.fuse import DEFAULT_DRAWS
    fu = sub.add_parser("fuse", help="fuse a scan capture with a calibrated rig and measure the vehicle",
                        description="Fuse a scan capture (kinectnet capture scan) in the reference sensor's frame "
                                    "with "
                                    "a calibrated rig (kinectnet calibrate network), fit the floor to the empty bay "
                                    "(kinectnet capture floor) with the same rig, and measure the vehicle: height, "
                                    "length, wheelbase, each with the 1σ the rig's pose covariance implies (the "
                                    "poses drawn --draws times, the measurement repeated). Writes the fused cloud "
                                    "(<vehicle>.ply), the TSDF mesh, floor.yaml, measurement.json and report.md with "
                                    ""
                                    ""
                                    "pictures to --out.")
    fu.add_argument("scan", metavar="SCAN_DIR", help="scan capture folder")
    fu.add_argument("--rig", required=True, metavar="RIG.yaml", help="calibrated rig file (with pose covariances)")
    fu.add_argument("--floor", required=True, metavar="FLOOR_DIR|FLOOR.yaml",
                    help="floor capture folder of the empty bay (fitted here with --rig), or the floor.yaml of an "
                         "earlier fusion with this rig")
    fu.add_argument("--out", required=True, metavar="DIR", help="folder to write")
    fu.add_argument("--no-mesh", action="store_true", help="skip the TSDF mesh")
    fu.add_argument("--draws", type=_count, default=DEFAULT_DRAWS, metavar="N",
                    help=f"pose draws for the uncertainty; 0: none (default: {DEFAULT_DRAWS})")
    fu.add_argument("--seed", type=_seed, default=0, help="seeds the draws (default: 0)")
    fu.add_argument("--overwrite", action="store_true",
                    help="replace DIR if it holds an earlier fusion (a folder kinectnet wrote, holding nothing else), "
                         ""
                         ""
                         "once the new one is complete")
    fu.set_defaults(func=_cmd_fuse)

    from kinectnet.plan_cli import add_plan_parser
    add_plan_parser(sub)
    from kinectnet.fidelity_cli import add_fidelity_parser
    add_fidelity_parser(sub)
    for name in _RENDERING_COMMANDS:
        _add_variant_option(sub.choices[name])

    c = sub.add_parser("calibrate", help="calibrate cameras and Kinects from images (paper §3.1)",
                       description="Calibrate one camera from image files, or every Kinect of a capture "
                                   "folder (both cameras and T_rgb_ir).")
    csub = c.add_subparsers(dest="what", required=True, metavar="WHAT")
    ci = csub.add_parser("intrinsics", help="one camera from image files of a checkerboard → ROS camera_info YAML",
                         description="Calibrate one camera by Zhang's method from image files of a checkerboard "
                                     "(PNG or JPG, 8- or 16-bit, grey or colour, real photos too; read as stored, "
                                     "without EXIF rotation) and write a ROS camera_info YAML. Prints the RMS "
                                     "reprojection error, the images used and those rejected, with the reason.")
    ci.add_argument("images", nargs="+", metavar="IMAGE", help="image files of one camera, all of one size")
    ci.add_argument("--corners", type=_corners, required=True, metavar="CxR",
                    help="inner corners, columns x rows (8x6 for the paper's 9×7-square board)")
    ci.add_argument("--square-mm", type=_positive_float, required=True, metavar="S",
                    help="side of one square, millimetres")
    ci.add_argument("--out", required=True, metavar="FILE.yaml", help="ROS camera_info YAML to write")
    ci.add_argument("--overwrite", action="store_true", help="replace FILE.yaml if kinectnet wrote it")
    ci.add_argument("--mode", choices=("robust", "paper"), default="robust",
                    help="robust: all views, outliers rejected, standard deviations; paper: the paper's "
                         "10 trials of 30 random views, least RMS kept (default: robust)")
    ci.add_argument("--name", metavar="NAME", help="camera_name in the file (default: the file's name without .yaml)")
    ci.add_argument("--seed", type=_seed, default=0, help="seeds the paper mode's random subsets (default: 0)")
    ci.set_defaults(func=_cmd_calibrate_intrinsics)

    cn = csub.add_parser("internal", help="every Kinect of a capture folder: intrinsics, T_rgb_ir (Tables 1, 2)",
                         description="The internal calibration of paper §3.1 for every sensor of a capture "
                                     "folder: each sensor's lamp-lit IR images paired with the colour images of "
                                     "the same views, both cameras by Zhang's method, T_rgb_ir by Eq. 1 and its "
                                     "refinement; where the same views also have a projector-lit frame with raw "
                                     "depth (kinectnet render --streams ir_lamps,rgb,depth), each unit's depth "
                                     "model and disparity distortion too (calib.depth_calibration). Writes per "
                                     "sensor a Kinect calibration YAML, ROS camera_info and OpenCV files, a rig YAML "
                                     ""
                                     "of the estimated sensors, internal_report.md and "
                                     "internal_report.json; prints Tables 1 and 2 in the paper's layout, with the "
                                     "truth and the error beside each estimate when the capture is a render.")
    cn.add_argument("capture", metavar="CAPTURE_DIR",
                    help="capture folder (e.g. kinectnet render --streams ir_lamps,rgb --views 100)")
    cn.add_argument("--out", required=True, metavar="OUT_DIR", help="folder to write the calibration files to")
    cn.add_argument("--mode", choices=("robust", "paper"), default="robust",
                    help="robust: all views, outliers rejected, joint refinement; paper: the paper's protocol, "
                         "10 trials of 30 views, least RMS kept, needs ≥ 30 pairs (default: robust)")
    cn.add_argument("--sensor", action="extend", nargs="+", metavar="NAME",
                    help="sensor(s) to calibrate (default: every sensor with frames in the folder)")
    cn.add_argument("--seed", type=_seed, default=0, help="seeds the paper mode's random subsets (default: 0)")
    cn.add_argument("--corners", type=_corners, metavar="CxR",
                    help="the board's inner corners (default: from the capture's truth or scene description)")
    cn.add_argument("--square-mm", type=_positive_float, metavar="S",
                    help="the board's square side, millimetres (default: as --corners)")
    cn.add_argument("--overwrite", action="store_true",
                    help="replace OUT_DIR if it holds an earlier calibration (a folder kinectnet wrote, holding "
                         "nothing else)")
    cn.set_defaults(func=_cmd_calibrate_internal)

    cw = csub.add_parser("network", help="every sensor's pose in the reference's frame (paper §3.2, §4.3)",
                         description="External calibration of the network from a capture folder of board "
                                     "placements (kinectnet render --scene network): per pair the paper's "
                                     "best-fit-plane method and the exact method (bundle adjustment of the colour "
                                     "corners), the chain from the reference, one joint solve over every placement, "
                                     "each loop's closure residual. Writes the rig calibration YAML (every sensor's "
                                     "Kinect model, T_ref_sensor and its covariance, from the joint solve) and "
                                     "prints per pair and per sensor the 1σ, and the errors of both methods when "
                                     "the capture is a render.")
    cw.add_argument("capture", metavar="CAPTURE_DIR",
                    help="capture folder of board placements (frames name their view)")
    cw.add_argument("--out", required=True, metavar="FILE.yaml", help="rig calibration YAML to write")
    cw.add_argument("--internal", metavar="DIR",
                    help="folder of <sensor>.yaml Kinect calibrations (kinectnet calibrate internal); default: "
                         "the models in the capture's rig.yaml")
    cw.add_argument("--reference", metavar="NAME", help="reference sensor (default: the capture rig's)")
    cw.add_argument("--fix-intrinsics", action="store_true",
                    help="hold the --internal colour intrinsics fixed instead of refining them under their "
                         "calibrated 1σ (the poses' σ then leave their uncertainty out)")
    cw.add_argument("--paper-tries", type=_count, default=10, metavar="N",
                    help="placements per pair the paper's method tries (it uses up to 5; a failed board search "
                         "in a projector-lit IR image costs 1–3 s); 0: the exact method only, the paper's "
                         "left out (the rig file is the exact method's either way) (default: 10)")
    cw.add_argument("--overwrite", action="store_true", help="replace FILE.yaml if kinectnet wrote it")
    cw.set_defaults(func=_cmd_calibrate_network)
    return p


#: The commands that render (or cast rays: doctor's test ray, plan's coverage), each with --variant.
_RENDERING_COMMANDS = ("doctor", "render", "demo", "capture", "plan")


def _add_variant_option(parser: argparse.ArgumentParser) -> None:
    from sim.mitsuba_backend import VARIANT_CHOICES, VARIANT_ENV   # imports neither Mitsuba nor Dr.Jit
    parser.add_argument("--variant", choices=VARIANT_CHOICES, default=None,
                        help=f"Mitsuba variant to render with: llvm_ad_rgb (the CPU), cuda_ad_rgb (a GPU; an error "
                             f"where Dr.Jit finds none) or auto (cuda_ad_rgb where there is a CUDA device, else "
                             f"llvm_ad_rgb); sets {VARIANT_ENV} (default: {VARIANT_ENV}, else auto)")


# --- commands ------------------------------------------------------------------------------------
def _cmd_doctor(args) -> int:
    from kinectnet.doctor import run_checks
    checks = run_checks()
    width = max(len(c.name) for c in checks)
    for c in checks:
        status = "ok" if c.ok else ("FAIL" if c.required else "warn")
        print(f"{status:<4}  {c.name:<{width}}  {c.detail}")
    failed = [c.name for c in checks if c.required and not c.ok]
    if failed:
        print(f"kinectnet doctor: {len(failed)} required check(s) failed: {', '.join(failed)}", file=sys.stderr)
        return EXIT_DOCTOR_FAILED
    return 0


def _progress_bar(total: int, desc: str, unit: str = "frame"):
    from tqdm import tqdm
    return tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, dynamic_ncols=True)


def _say(command: str) -> ProgressCallback:
    """A progress callback that prints each report's message on stderr (``<command>: <message>``)."""
    def progress(p: Progress) -> None:
        print(f"{command}: {p.message}", file=sys.stderr, flush=True)
    return progress


def _cmd_render_network(args) -> int:
    from kinectnet.network import overlap_pairs, render_placements, write_network_capture
    from scenes.rigs import get_rig

    t0 = time.perf_counter()
    rig = get_rig(args.rig)
    if args.sensor:
        raise ModelError("--scene network renders every overlapping pair of the rig; --sensor does not apply")
    _check_distance(args, rig, rig.names)
    from calib.output_policy import prepare_out_dir
    prepare_out_dir(args.out, overwrite=args.overwrite, inputs=_file_inputs(args.rig),  # before the renders
                    marker_kind="capture")
    pairs = overlap_pairs(rig)
    bar = _progress_bar(len(pairs) * args.views, "render", unit="placement")
    try:
        placements = render_placements(rig, args.views, args.seed, pairs=pairs,
                                       progress=lambda p: bar.update(1))
    finally:
        bar.close()
    write_network_capture(args.out, rig, placements, overwrite=args.overwrite, inputs=_file_inputs(args.rig))
    print(f"wrote {len(placements)} placements ({args.views} per pair of "
          f"{', '.join(f'({a}, {b})' for a, b in pairs)}), "
          f"{sum(len(p.frames) for p in placements)} frames, of rig '{rig.name}' to {args.out} in "
          f"{time.perf_counter() - t0:.1f} s")
    return 0


def _cmd_calibrate_network(args) -> int:
    from kinectnet.network import (check_internal_folder, format_network_report, load_internal_calibrations,
                                   read_network_views, run_network)

    progress = _say("calibrate")

    from calib.output_policy import check_file_target
    check_file_target(args.out, overwrite=args.overwrite, what="rig calibration file",  # before any work
                      inputs=[args.capture, args.internal])
    if args.internal:
        check_internal_folder(args.internal)
    views, cap, (pattern, square) = read_network_views(args.capture)
    rig = cap.rig
    reference = args.reference or rig.reference
    rig.sensor(reference)
    if args.internal:
        kinects, isig = load_internal_calibrations(args.internal, rig)
        if args.fix_intrinsics:
            isig = {}
        notify(progress, "calibrate", message=f"internal calibration from {args.internal}"
               + (f"; colour intrinsics refined under their 1σ for {', '.join(g[0] for g in isig)}" if isig else ""))
    else:
        kinects, isig = {s: rig.kinect(s) for s in rig.names}, {}
        notify(progress, "calibrate", message=f"internal calibration: the models in {args.capture}/rig.yaml"
               + (" (the truth: this capture is a render)" if cap.source == "render" else ""))
    truth = rig if cap.source == "render" else None
    run = run_network(views, kinects, reference, pattern, square, rig, truth=truth, out=args.out,
                      overwrite=args.overwrite, intrinsics_sigma=isig or None, paper_max_tried=args.paper_tries,
                      progress=progress, inputs=[args.capture, args.internal])
    print(format_network_report(run))
    print(f"wrote {args.out} in {run.seconds:.1f} s")
    return 0


def _check_distance(args, rig, sensors) -> float:
    """``--distance``: only with ``--scene plane``, and within every chosen sensor's depth range
    (outside it every pixel would be 2047, no data)."""
    if args.distance is None:
        return 1.5
    if args.scene != "plane":
        raise ModelError(f"--distance applies to --scene plane only (the plane's distance); --scene {args.scene} "
                         f"places its objects itself")
    for s in sensors:
        d = rig.kinect(s).depth
        if not d.min_range_m <= args.distance <= d.max_range_m:
            raise ModelError(f"--distance {args.distance:g} m: outside sensor {s}'s depth range "
                             f"({d.min_range_m:g}–{d.max_range_m:g} m), where every pixel would be 2047 (no data); "
                             f"expected a distance within it")
    return args.distance


def _cmd_render(args) -> int:
    from hardware.capture_folder import CaptureWriter
    if args.scene == "network":
        return _cmd_render_network(args)
    from kinectnet.scenarios import ShotRenderer, make_scenario, plan_shots
    from scenes.rigs import get_rig
    from calib.cpu_dispatch import worker_threads
    from sim.batch import render_frames

    t0 = time.perf_counter()
    rig = get_rig(args.rig)
    sensors = list(dict.fromkeys(args.sensor)) if args.sensor else rig.names
    for s in sensors:
        rig.sensor(s)  # an unknown name fails here, before anything is written
    scenario = make_scenario(args.scene, _check_distance(args, rig, sensors))
    shots = plan_shots(rig, sensors, args.views, args.seed, args.streams, scenario)
    renderer = ShotRenderer(rig)
    per_sensor = {s: 0 for s in sensors}
    workers = worker_threads()
    t_render = time.perf_counter()
    with CaptureWriter(args.out, rig, overwrite=args.overwrite, scene=scenario.describe(),
                       inputs=_file_inputs(args.rig)) as writer, \
            _progress_bar(len(shots), "render") as bar:
        # the frames render `workers` at a time (sim.batch) and are written in order
        for shot, (frame, _) in zip(shots, render_frames((functools.partial(renderer.render, shot) for shot in shots),
                                                         workers)):
            writer.add_kinect_frame(frame, seed=shot.seed, view=shot.view, board=shot.board,
                                    T_world_board=shot.T_world_board)
            per_sensor[shot.sensor] += 1
            bar.update(1)
    counts = ", ".join(f"{s}: {n}" for s, n in per_sensor.items())
    per_frame = (time.perf_counter() - t_render) / max(len(shots), 1)
    print(f"wrote {len(shots)} frames of {len(sensors)} sensor(s) ({counts}) of rig '{rig.name}', "
          f"scene {args.scene}, to {args.out} in {time.perf_counter() - t0:.1f} s "
          f"({per_frame:.2f} s per frame written, {workers} rendering at a time)")
    return 0


def _cmd_demo(args) -> int:
    import dataclasses

    from kinectnet.experiment import FULL, QUICK, run_experiment
    from kinectnet.experiment.report import format_tables

    settings = QUICK if args.quick else FULL
    changes = {"seed": args.seed}
    if args.internal_views:
        changes["internal_views"] = args.internal_views
    if args.per_pair:
        changes["per_pair"] = args.per_pair
    if args.depth_views is not None:
        changes["depth_views"] = args.depth_views
    if args.no_icp:
        changes["icp"] = False
    if args.no_mesh:
        changes["mesh"] = False
    settings = dataclasses.replace(settings, **changes)
    bars = {}

    def progress(p: Progress) -> None:
        if p.total:
            bar = bars.get(p.stage)
            if bar is None:
                bar = bars[p.stage] = _progress_bar(p.total, p.stage, unit="step")
            bar.n = p.done
            bar.set_postfix_str(p.message, refresh=True)
            if p.done >= p.total:
                bar.close()
        elif p.message:
            print(f"demo: {p.stage}: {p.message}", file=sys.stderr, flush=True)

    try:
        result = run_experiment(args.out, rig=args.rig, vehicles=args.vehicle or ("car", "van"), settings=settings,
                                overwrite=args.overwrite, resume=args.resume, progress=progress)
    finally:
        for bar in bars.values():
            bar.close()
    print(format_tables(result.results))
    reused = f" ({len(result.stages_reused)} stages reused from the earlier run)" if result.stages_reused else ""
    print(f"wrote {args.out} (report.md, results.json, calibration/, "
          f"{', '.join(v + '.ply' for v in result.results['vehicles'])}) in {result.seconds:.1f} s{reused}")
    return 0


def _cmd_devices(args) -> int:
    from hardware.pyusb_driver import default_backend, list_kinects
    backend = default_backend()
    if backend is None:
        print("no USB access: PyUSB found no libusb (install the libusb-package wheel, or libusb-1.0)")
        return 1
    found = list_kinects(backend)
    if not found:
        print("no Kinect attached (looked for 045E:02AE and 045E:02BF on USB): check the USB cable and that the "
              "Kinect's own power adapter is plugged in")
        return 1
    for d in found:
        print(d.describe() + ("   (serial unreadable: permissions?)" if d.serial == "?" else ""))
    return 0


def _check_capture_flags(args) -> None:
    """Refuse the flags that do not apply to ``capture <what>`` or to a real rig: a flag that
    would be ignored silently is a mistake the technician should hear about."""
    from scenes.vehicles import VEHICLES
    only = {"--views": (args.views, ("internal",)), "--depth-views": (args.depth_views, ("internal",)),
            "--per-pair": (args.per_pair, ("network",)), "--placements": (args.placements, ("network",)),
            "--sensor": (args.sensor, ("internal", "floor")), "--frames": (args.frames, ("floor",))}
    for flag, (value, what) in only.items():
        if value is not None and args.what not in what:
            raise ModelError(f"capture {args.what}: {flag} applies to capture {' and '.join(what)} only"
                             + (" (capture network takes every overlapping pair, capture scan every slot)"
                                if flag == "--sensor" else ""))
    if args.replay and args.simulate:
        raise ModelError(f"capture {args.what}: --replay and --simulate exclude each other (a sensor is played "
                         f"from a recording, or simulated)")
    if not args.simulate:
        for flag, value in (("--usb", args.usb or None), ("--vehicle", args.vehicle), ("--seed", args.seed)):
            if value is not None:
                raise ModelError(f"capture {args.what}: {flag} applies to a simulated rig only (with --simulate); "
                                 f"a real rig captures what stands in front of it")
    if args.vehicle is not None:
        if args.what != "scan":
            raise ModelError(f"capture {args.what}: --vehicle applies to capture scan only")
        if args.vehicle not in VEHICLES:
            raise ModelError(f"capture scan: unknown vehicle {args.vehicle!r}; expected one of {sorted(VEHICLES)}")


def _replay_devices(rig, replays, needed) -> dict:
    """``--replay SENSOR=DIR``: a ReplayDevice per sensor the capture needs, each from its
    recording (every needed sensor given once, each a sensor of the rig)."""
    from hardware.recording import ReplayDevice, read_recording
    given: dict[str, str] = {}
    for name, folder in replays:
        rig.sensor(name)                # a sensor the rig does not have fails here, named
        if name in given:
            raise ModelError(f"--replay {name}: given twice ({given[name]} and {folder}); expected one recording "
                             f"per sensor")
        given[name] = folder
    missing = [s for s in needed if s not in given]
    if missing:
        raise ModelError(f"--replay: no recording for sensor(s) {missing}, which this capture needs (given for "
                         f"{sorted(given)}); add --replay {missing[0]}=DIR")
    return {name: ReplayDevice(read_recording(folder), sensor=name, serial=rig.sensor(name).serial)
            for name, folder in given.items() if name in needed}


def _cmd_capture(args) -> int:
    from kinectnet import rig_capture as rc
    from kinectnet.acquisition import time_slots
    from kinectnet.network import overlap_pairs
    from scenes.rigs import get_rig
    _check_capture_flags(args)
    t0 = time.perf_counter()
    rig = get_rig(args.rig)
    for s in args.sensor or ():
        rig.sensor(s)  # an unknown name fails here, before any device is opened
    planned = None
    if args.placements is not None:
        from planner.placements import check_placements_for_rig, placements_file, read_placements
        planned = read_placements(args.placements)   # a bad plan fails here, naming the file and the key
        check_placements_for_rig(planned, rig, placements_file(args.placements))
    from calib.output_policy import prepare_out_dir
    replays = [folder for _, folder in args.replay or ()]
    prepare_out_dir(args.out, overwrite=args.overwrite,
                    inputs=_file_inputs(args.rig, *replays, *([args.placements] if args.placements else [])),
                    # before the devices
                    marker_kind="capture")
    if planned is not None:
        pairs = list(planned)
    else:
        pairs = overlap_pairs(rig) if args.what in ("network", "scan") else []
    needed = (list(dict.fromkeys(args.sensor)) if args.sensor else rig.names) if args.what in ("internal", "floor") \
        else sorted({s for p in pairs for s in p}) if args.what == "network" else rig.names
    scene = None
    if args.simulate:
        from kinectnet.experiment import resolve_vehicle
        from kinectnet.sim_rig import SimulatedOperator, emulated_rig, simulated_rig
        from scenes.vehicles import scan_scene
        seed = args.seed or 0
        sims = simulated_rig(rig, seed=seed)
        # through USB, the emulated Kinects run on the wall clock as real ones do
        devices = emulated_rig(sims, clock="wall")[0] if args.usb else sims
        if args.what == "scan":
            vehicle = resolve_vehicle(args.vehicle or "car")
            scene = {"kind": "vehicle", "vehicle": vehicle.name, "source": vehicle.source,
                     "truth_mm": vehicle.truth.by_dimension()}
        operator = SimulatedOperator(sims, rig, seed=seed,
                                     scan_scene=scan_scene(list(vehicle.objects)) if args.what == "scan" else None)
        source = "render"
    elif args.replay:
        devices, operator, source = _replay_devices(rig, args.replay, needed), rc.Operator(), "replay"
    else:
        devices, operator, source = rc.open_rig_devices(rig), rc.ConsoleOperator(), "kinect"

    def progress(p: Progress) -> None:    # p.stage: the sensor, pair or slot
        print(f"capture: {p.stage}: {p.done}/{p.total} {p.message}", file=sys.stderr, flush=True)

    try:
        for d in devices.values():
            d.open()
        if args.what == "internal":
            depth_views = rc.DEPTH_VIEWS if args.depth_views is None else args.depth_views
            path = rc.capture_internal(devices, rig, args.out, args.views or 20, operator, sensors=args.sensor,
                                       overwrite=args.overwrite, source=source, progress=progress,
                                       depth_views=depth_views)
        elif args.what == "network":
            per_pair = args.per_pair if planned is not None else (args.per_pair or 4)
            path = rc.capture_network(devices, rig, args.out, pairs, per_pair, operator,
                                      overwrite=args.overwrite, source=source, progress=progress, placements=planned)
        elif args.what == "scan":
            path = rc.capture_scan(devices, rig, args.out, time_slots(rig.names, pairs), operator,
                                   overwrite=args.overwrite, source=source, scene=scene, progress=progress)
        else:
            path = rc.capture_floor(devices, rig, args.out, args.frames or rc.FLOOR_FRAMES, operator,
                                    sensors=args.sensor, overwrite=args.overwrite, source=source, progress=progress)
    finally:
        for d in devices.values():
            d.close()
    print(f"wrote {path} in {time.perf_counter() - t0:.1f} s")
    return 0


def _cmd_fuse(args) -> int:
    from kinectnet.fuse import run_fuse
    from kinectnet.fuse_report import measurement_lines

    run = run_fuse(args.scan, args.rig, args.floor, args.out, mesh=not args.no_mesh, draws=args.draws,
                   seed=args.seed, overwrite=args.overwrite, progress=_say("fuse"))
    print("\n".join(measurement_lines(run.measurement)))
    print(f"wrote {args.out} ({', '.join(run.files[:3])}, … {len(run.files)} files) in {run.seconds:.1f} s")
    return 0


def _cmd_calibrate_intrinsics(args) -> int:
    from pathlib import Path

    from calib.output_policy import check_file_target
    from kinectnet.calibrate import calibrate_image_files, format_image_calibration, write_image_calibration

    out = Path(args.out)
    # before the work, not after; and again just before writing (it may have appeared meanwhile)
    check_file_target(out, overwrite=args.overwrite, what="output file", inputs=args.images)
    name = args.name if args.name is not None else (out.stem or "camera")
    if not name.strip():
        raise ModelError(f"camera name must not be empty, found {name!r}")
    cal = calibrate_image_files(args.images, args.corners, args.square_mm / 1000.0, mode=args.mode, seed=args.seed,
                                label=f"camera {name}")
    check_file_target(out, overwrite=args.overwrite, what="output file", inputs=args.images)
    write_image_calibration(cal, out, name)
    print(format_image_calibration(cal, str(out)))
    return 0


def _cmd_calibrate_internal(args) -> int:
    from kinectnet.calibrate import format_internal_report, run_internal

    progress = _say("calibrate")

    from calib.output_policy import prepare_out_dir
    prepare_out_dir(args.out, overwrite=args.overwrite, inputs=[args.capture],  # before reading the capture
                    marker_kind="internal calibration")
    run = run_internal(args.capture, args.out, sensors=args.sensor, mode=args.mode, seed=args.seed,
                       pattern_size=args.corners,
                       square_size_m=None if args.square_mm is None else args.square_mm / 1000.0,
                       overwrite=args.overwrite, progress=progress)
    print(format_internal_report(run))
    print(f"wrote {len(run.files)} files to {args.out} ({', '.join(p.name for p in run.files[-3:])}, and per "
          f"sensor its calibration set) in {run.total_s:.1f} s")
    return 0


def main(argv=None) -> int:
    """Run the command line with ``argv`` (default: ``sys.argv[1:]``); returns the exit status."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # argparse exits on usage errors and --help; return its status instead
        return e.code if isinstance(e.code, int) else (0 if e.code is None else EXIT_USAGE)
    try:
        if getattr(args, "variant", None) is not None:
            from sim.mitsuba_backend import request_variant
            request_variant(args.variant)   # before anything renders, and inherited by worker processes
        return args.func(args)
    except KinectnetError as e:
        note = getattr(e, "kinectnet_note", None)
        print(f"kinectnet: error: {' '.join(str(e).split())}" + (f" ({note})" if note else ""), file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt as e:
        # a writer that kept something says what and where (kinectnet_note); otherwise nothing
        # half-written exists and every earlier output is as it was
        note = getattr(e, "kinectnet_note", None)
        print("kinectnet: interrupted; " + (note or "nothing half-written was left, and earlier outputs are as "
                                             "they were"), file=sys.stderr)
        return EXIT_INTERRUPTED
