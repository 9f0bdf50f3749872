"""The stages of :func:`kinectnet.experiment.run_experiment`, one function each.

Every stage reads what earlier stages wrote (from disk, so a resumed run and a fresh one do the
same), writes its outputs atomically, and returns nothing; :mod:`kinectnet.experiment.run`
records it as done.
"""
from __future__ import annotations

import dataclasses
import functools
import shutil
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from calib.cpu_dispatch import serial_work_threads
from calib.errors import KinectnetError
from calib.rig import Rig, RigSensor
from calib.rig_yaml import load_rig, save_rig
from calib.transforms import transform_points
from fusion.cloud import fuse_frames, write_fused_ply
from fusion.errors import MeasurementError
from fusion.floor_file import calibrate_floor, load_floor, save_floor
from fusion.icp import refine_poses_icp
from fusion.measure import measure_vehicle
from fusion.mesh import tsdf_mesh, TSDF_VOXEL_M, write_mesh_ply
from hardware.capture_folder import CaptureWriter, read_capture_folder
from kinectnet import figures
from kinectnet.accuracy import corner_accuracy, OUTLIER_PX, pooled_rms
from kinectnet.acquisition import time_slots
from kinectnet.calibrate import run_internal
from kinectnet.experiment.context import Context
from kinectnet.experiment.records import (DIMENSIONS, CornerCheck, DepthLosses, Dimension, ExactPoseError, FloorFit,
                                          FloorRecord, FusedMethod, FusionRecord, IcpPair, IcpPoseErrors, IcpRecord,
                                          InterferenceRecord, LoopRecord, MeshRecord, NetworkRecord, PairRecord,
                                          PaperPairError, PoseError, RenderCheck, ScanRecord, ScheduleRecord,
                                          SensorPoseRecord, SlotTime, SurfaceRecord, VehicleTruth, write_record)
from kinectnet.experiment.report import write_report
from kinectnet.network import (load_internal_calibrations, overlap_pairs, read_network_views, render_placements,
                               run_network, write_network_capture)
from kinectnet.scan_accuracy import surface_agreement
from kinectnet.scan_capture import (capture_alone, capture_scan, depth_fraction, interference_pairs,
                                    interference_slots, measured_interference, scan_interference, scan_renderers)
from kinectnet.scenarios import BoardScenario, plan_shots, ShotRenderer
from scenes.vehicles import scan_scene
from sim.batch import render_frames
from sim.interference import depth_loss, InterferenceReport
from sim.seeds import derive_seed

__all__ = ["Context", "internal_capture", "internal_calibration", "network_capture", "network_calibration",
           "floor_calibration", "scan", "fusion", "report"]


# --- 1–2: internal calibration -------------------------------------------------------------------
#: Views per sensor whose board corners (OpenCV's, as the calibration finds them) are checked
#: against the renders' truth: how exact the images the calibration starts from are.
RENDER_CHECK_VIEWS = 10


def internal_capture(ctx: Context) -> None:
    """Lamp-lit IR and colour views of the board, per sensor (what ``kinectnet render --streams
    ir_lamps,rgb`` writes; the colour as its Bayer mosaic alone unless the folder is kept); true z
    left out (internal calibration does not use it). The first
    ``RENDER_CHECK_VIEWS`` views' detected corners are checked against the truth
    (``render_check.json``)."""

    scenario = BoardScenario()
    nd = ctx.settings.depth_views
    streams = ("ir_lamps", "rgb", "depth") if nd else ("ir_lamps", "rgb")
    shots = plan_shots(ctx.rig, ctx.rig.names, ctx.settings.internal_views, ctx.settings.seed, streams, scenario)
    if nd:
        depth_views = _spread_in_inverse_depth(shots, nd)
        shots = [s for s in shots if "depth" not in s.streams or s.view in depth_views[s.sensor]]
    renderer = ShotRenderer(ctx.rig)
    checks = {s: {"ir": [], "rgb": []} for s in ctx.rig.names}
    # A folder removed after the calibration read it holds the Bayer mosaic alone: a frame's colour
    # image is that mosaic demosaiced (sim.renderer, sim.bayer.demosaic_grbg), which is what the
    # calibration makes of a frame without one (kinectnet.calibrate.internal._load_rgb) — the same
    # bytes, one PNG a shot fewer to encode and decode (≈ 10 + 5 ms of 67). A kept folder has both.
    written = {} if ctx.settings.keep_internal_capture else {"rgb": None}
    # the capture's rig holds the units' factory depth models, as a real capture's would: the
    # pipeline learns a unit's own depth only from its depth views
    with CaptureWriter(ctx.internal_capture_dir, nominal_depth_rig(ctx.rig), overwrite=True,
                       scene=scenario.describe()) as w, \
            ThreadPoolExecutor(serial_work_threads(), thread_name_prefix="kinectnet-render-check") as pool:
        # the shots render in one batch (sim.batch: on worker threads where the machine has the
        # cores); the frames are the same, written in order. The render check's board searches
        # (one core each, 150 ms where the board is small) run beside the next shots' renders,
        # their results read in the shots' order at the end
        frames = render_frames(functools.partial(renderer.render, shot) for shot in shots)
        for i, (shot, (frame, _)) in enumerate(zip(shots, frames)):
            entry = w.add_kinect_frame(frame.replaced(z_true=None, **written), seed=shot.seed, view=shot.view,
                                       board=shot.board, T_world_board=shot.T_world_board)
            if shot.view < RENDER_CHECK_VIEWS and "ir_lamps" in shot.streams:
                truth = entry.truth.board
                checks[shot.sensor]["ir"].append(pool.submit(corner_accuracy, frame.ir, truth.corners_ir_px,
                                                             shot.board.pattern_size))
                checks[shot.sensor]["rgb"].append(pool.submit(corner_accuracy, frame.rgb, truth.corners_rgb_px,
                                                              shot.board.pattern_size))
            ctx.progress("internal_capture", f"{shot.sensor} view {shot.view + 1}", i + 1, len(shots))
        checks = {s: {cam: [f.result() for f in fs] for cam, fs in c.items()} for s, c in checks.items()}
    write_record(ctx.out / "render_check.json", RenderCheck(
        min(RENDER_CHECK_VIEWS, ctx.settings.internal_views),
        {s: {cam: CornerCheck(sum(r.found for r in rs), len(rs), pooled_rms(rs), sum(r.n_outliers(OUTLIER_PX)
                                                                                  for r in rs))
             for cam, rs in c.items()} for s, c in checks.items()}))


def _spread_in_inverse_depth(shots, n: int) -> dict[str, set]:
    """Per sensor, the ``n`` views whose boards spread most evenly over 1/z (the depth model is
    linear in it; the first views may all stand at one distance): the views sorted by their
    board's distance, every (V − 1)/(n − 1)-th."""
    out = {}
    for sensor in dict.fromkeys(s.sensor for s in shots):
        dist = {}
        for s in shots:
            if s.sensor == sensor and s.T_ir_board is not None:
                dist[s.view] = float(s.T_ir_board[2, 3])
        order = sorted(dist, key=lambda v: 1.0 / dist[v])
        picks = np.unique(np.rint(np.linspace(0, len(order) - 1, min(n, len(order)))).astype(int))
        out[sensor] = {order[i] for i in picks}
    return out


def nominal_depth_rig(rig: Rig) -> Rig:
    """``rig`` with every unit's depth model the factory one (:meth:`calib.kinect.DepthModel.nominal`)."""
    out = rig
    for s in rig:
        out = out.with_sensor(dataclasses.replace(s, kinect=s.kinect.with_(depth=s.kinect.depth.nominal())))
    return out


def internal_calibration(ctx: Context) -> None:
    """``kinectnet calibrate internal`` on the internal capture (robust mode)."""
    run_internal(ctx.internal_capture_dir, ctx.internal_dir, seed=ctx.settings.seed, overwrite=True,
                 progress=ctx.reporter("internal_calibration"), truth_rig=ctx.rig)
    if not ctx.settings.keep_internal_capture:
        shutil.rmtree(ctx.internal_capture_dir, ignore_errors=True)


def _internal_models(ctx: Context) -> tuple[dict, dict]:
    """(sensor → calibrated KinectModel, (sensor, "rgb") → colour intrinsics 1σ) from the files."""
    return load_internal_calibrations(ctx.internal_dir, ctx.rig, option="the internal calibration stage's folder")


# --- 3–4: network calibration --------------------------------------------------------------------
def network_capture(ctx: Context) -> None:
    """Board placements in every overlap (``kinectnet render --scene network``); the projector-lit
    IR and depth only of the placements the paper's method tries (each pair's first
    ``paper_tries``), colour of all."""
    pairs = overlap_pairs(ctx.rig)
    placements = render_placements(ctx.rig, ctx.settings.per_pair, ctx.settings.seed, pairs=pairs,
                                   progress=ctx.reporter("network_capture"), lit_per_pair=ctx.settings.paper_tries)
    write_network_capture(ctx.network_capture_dir, ctx.rig, placements, overwrite=True)


def paper_rig_from(cal, kinects: dict, rig: Rig) -> tuple[Rig, list[str]]:
    """The rig of the paper's method: the internal models at the paper's chained poses; sensors
    whose chain has a pair the paper's method could not calibrate are left out (named)."""
    sensors, missing = [], []
    for s in rig.names:
        T = np.eye(4) if s == cal.reference else cal.paper_chain_T.get(s)
        if T is None:
            missing.append(s)
            continue
        sensors.append(RigSensor(s, kinects[s], T, rig.sensor(s).serial))
    return Rig(tuple(sensors), cal.reference, rig.T_world_ref, name=f"{rig.name}-paper-method"), missing


def network_calibration(ctx: Context) -> None:
    """Both methods on the network capture; the rigs and their figures."""
    views, cap, (pattern, square) = read_network_views(ctx.network_capture_dir)
    kinects, isig = _internal_models(ctx)
    run = run_network(views, kinects, ctx.rig.reference, pattern, square, ctx.rig, truth=ctx.rig,
                      out=ctx.rig_file("exact"), overwrite=True, intrinsics_sigma=isig or None,
                      paper_max_tried=ctx.settings.paper_tries,
                      progress=ctx.reporter("network_calibration"))
    cal = run.calibration
    paper, missing = paper_rig_from(cal, kinects, ctx.rig)
    save_rig(paper, ctx.rig_file("paper"))
    if ctx.settings.depth_views:
        # the exact poses with the units' factory depth: Table 3 without the depth calibration
        save_rig(nominal_depth_rig(load_rig(ctx.rig_file("exact"))), ctx.rig_file("exact_nominal_depth"))
    ref = cal.reference
    pairs, sensors = {}, {}
    for (a, b), pp in cal.pairs.items():
        T_true = ctx.rig.T_a_b(a, b)
        paper_pair = cal.paper[(a, b)]
        pairs[f"{a}-{b}"] = PairRecord(len(cal.pair_placements[(a, b)]), PoseError.of(pp.T_a_b, T_true),
                                       PaperPairError(*_pose(paper_pair.T_frame, T_true),
                                                      placements_used=len(paper_pair.per_placement)))
    for s in ctx.rig.names:
        T_true = ctx.rig.T_a_b(ref, s)
        rd, tm = cal.joint.sigma(s)
        sensors[s] = SensorPoseRecord(
            ExactPoseError(*_pose(cal.joint.T_ref_sensor[s], T_true), sigma_mm=float(np.linalg.norm(tm)),
                           sigma_deg=float(np.linalg.norm(rd))),
            PoseError.of(np.eye(4) if s == ref else cal.paper_chain_T.get(s), T_true), " → ".join(cal.chain_paths[s]))
    write_record(ctx.network_json, NetworkRecord(
        ref, [list(p) for p in cap.scene["pairs"]], pairs, sensors, missing,
        [LoopRecord(list(L.cycle), L.translation_mm, L.rotation_deg) for L in cal.loops],
        cal.joint.sigma_px.get("rgb"), run.seconds))


def _pose(T, T_true) -> tuple[float, float]:
    """(translation mm, rotation °) of ``T`` against ``T_true`` (NaN, NaN: no estimate)."""
    e = PoseError.of(T, T_true)
    return e.translation_mm, e.rotation_deg


def calibrated_rigs(ctx: Context) -> dict[str, Rig]:
    """``{"exact": Rig, "paper": Rig}`` as the network stage wrote them, and
    ``"exact_nominal_depth"`` where it wrote one (``settings.depth_views``)."""
    out = {m: load_rig(ctx.rig_file(m)) for m in ("exact", "paper")}
    if ctx.settings.depth_views and ctx.rig_file("exact_nominal_depth").is_file():
        out["exact_nominal_depth"] = load_rig(ctx.rig_file("exact_nominal_depth"))
    return out


# --- 4½: the floor of the empty bay -----------------------------------------------------------------
#: Run seed of the empty bay's frame k: apart from every scan's (whose run seed is the settings').
def _floor_seed(seed: int, k: int) -> int:
    return derive_seed(seed, 10_000 + k)


def floor_calibration(ctx: Context) -> None:
    """The empty bay, ``settings.floor_frames`` depth frames per sensor (each alone: no other
    projector), and the floor fitted to them with each method's rig (:mod:`fusion.floor_file`):
    ``calibration/floor_<method>.yaml``, from which every scan is measured, and ``floor.json``
    with the fit against the truth (the world floor z = 0)."""
    stage, rig, n = "floor", ctx.rig, ctx.settings.floor_frames
    scene = scan_scene([])
    renderers = scan_renderers(rig)
    frames = {s: [] for s in rig.names}
    with CaptureWriter(ctx.floor_capture_dir, rig, overwrite=True, scene={"kind": "empty bay"}) as w:
        for k in range(n):
            cap = capture_alone(rig, scene, streams=("depth",), seed=_floor_seed(ctx.settings.seed, k),
                                renderers=renderers,
                                progress=ctx.reporter(stage, k * len(rig), n * len(rig),
                                                      prefix=f"empty bay, frame {k + 1}/{n}: "))
            for s, f in cap.frames.items():
                w.add_kinect_frame(f, seed=cap.seeds[s], view=k)
                frames[s].append(f.raw_depth)
    fits = {}
    for method, rig_m in calibrated_rigs(ctx).items():
        usable = {s: v for s, v in frames.items() if s in rig_m.names}
        try:
            fc = calibrate_floor(usable, rig_m)
        except KinectnetError as e:     # the scans are then measured from their own floor points
            fits[method] = FloorFit(error=" ".join(str(e).split()))
            ctx.floor_file(method).unlink(missing_ok=True)
            continue
        save_floor(fc, ctx.floor_file(method))
        # truth: the world floor z = 0, in the true reference frame (the calibration's frame);
        # its offset at the world origin: the bay's centre, where the vehicle stands
        T = rig.T_world_sensor(rig.reference)
        n_true = T[:3, :3].T @ np.array([0.0, 0.0, 1.0])
        origin = transform_points(np.linalg.inv(T), np.zeros((1, 3)))
        fits[method] = FloorFit(
            ctx.floor_file(method).name, int(fc.plane.inliers), {k: int(v) for k, v in fc.floor_points.items()},
            rms_mm=1000 * fc.plane.rms_m,
            tilt_error_deg=float(np.degrees(np.arccos(np.clip(fc.plane.normal @ n_true, -1.0, 1.0)))),
            # > 0: the true floor lies above the plane (heights come out that much too large)
            offset_error_at_origin_mm=1000 * float(fc.plane.distance(origin)[0]))
    write_record(ctx.out / "floor.json", FloorRecord(n, fits))


def calibrated_floor(ctx: Context, method: str):
    """The floor plane the floor stage fitted with ``method``'s rig, or None (it found none)."""
    path = ctx.floor_file(method)
    return load_floor(path, ctx.rig.reference).plane if path.is_file() else None


# --- 5: the vehicles' capture ---------------------------------------------------------------------
#: Parts of a procedural vehicle whose depth the report gives (object-name suffixes after
#: ``<vehicle>_``): the glass, the lamps, the tyres and the body.
PARTS = {"windshield": ("windshield",), "side windows": ("window_",), "rear window": ("rear_window",),
         "lamps": ("headlamp", "rear_lamp"), "tyres": ("tyre_",), "body": ("body",)}


def _write_scan(path: Path, rig: Rig, capture, scene_desc: dict) -> None:
    with CaptureWriter(path, rig, overwrite=True, scene=scene_desc) as w:
        for s, f in capture.frames.items():
            w.add_kinect_frame(f, seed=capture.seeds[s], view=0)


def scan(ctx: Context, vehicle) -> None:
    """The vehicle captured slot by slot (the paper's §4.4), and — to measure what slots save —
    alone and with every projector on, all with the same frame seeds.

    The slots: the paper's come from the overlap graph (calibration neighbours apart); this run
    also measures how much depth each sensor loses to each other projector and keeps apart every
    pair that interferes measurably (:func:`kinectnet.scan_capture.interference_slots`). The
    capture fused is the one in those slots; the paper's slots are captured too, for the figure.
    """
    stage = f"scan_{vehicle.name}"
    rig, seed = ctx.rig, ctx.settings.seed
    scene = scan_scene(list(vehicle.objects))
    renderers = scan_renderers(rig)
    edges = ctx.overlap_pairs
    paper_slots = time_slots(rig.names, edges)
    n = len(rig)
    loss = measured_interference(rig, scene, seed=seed, renderers=renderers,
                                 progress=ctx.reporter(stage, 0, n * n + 4 * n))
    slots = interference_slots(rig, edges, loss)
    si = scan_interference(rig, scene, slots, edges=edges, streams=("depth", "rgb"), seed=seed, renderers=renderers,
                           progress=ctx.reporter(stage, n * n, n * n + 4 * n))
    paper_cap = capture_scan(rig, scene, paper_slots, edges=edges, streams=("depth",), seed=seed, renderers=renderers,
                             progress=ctx.reporter(stage, n * n + 3 * n, n * n + 4 * n))
    paper_rep = InterferenceReport(tuple(depth_loss(rig.kinect(s), si.alone.frames[s].raw_depth,
                                                    paper_cap.frames[s].raw_depth, si.regions[s], s)
                                         for s in rig.names))
    desc = {"kind": "vehicle", "vehicle": vehicle.name, "source": vehicle.source,
            "truth_mm": vehicle.truth.by_dimension()}
    _write_scan(ctx.scan_dir(vehicle.name), rig, si.slotted_capture, desc | {"slots": [list(x) for x in slots]})
    _write_scan(ctx.scan_dir(vehicle.name, all_on=True), rig, si.all_on_capture, desc | {"all_on": True})
    parts, absent = {}, []
    for part, suffixes in PARTS.items():
        prefixes = tuple(f"{vehicle.name}_{x}" for x in suffixes)
        if not any(o.name.startswith(prefixes) for o in vehicle.objects):
            absent.append(part)     # a mesh without named parts: no glass, no tyres of its own
            continue
        px, frac = depth_fraction(si.slotted_capture, rig, prefixes)
        if px:
            parts[part] = frac
    sched = si.slotted_capture.schedule
    interference = InterferenceRecord(
        si.all_on.lost_fraction, si.slotted.lost_fraction, paper_rep.lost_fraction, si.slotted_frame.lost_fraction,
        {f"{b} by {a}": f for (a, b), f in loss.items()}, [list(p) for p in interference_pairs(loss)],
        DepthLosses.of(si.all_on), DepthLosses.of(si.slotted), DepthLosses.of(paper_rep))
    schedule = ScheduleRecord(sched.total_s, [SlotTime(list(x), [float(t) for t in sched.capture_window(i)])
                                              for i, x in enumerate(slots)])
    write_record(ctx.out / f"scan_{vehicle.name}.json", ScanRecord(
        vehicle.name, [list(x) for x in slots], [list(x) for x in paper_slots], interference, parts, absent, schedule))



# --- 6: fusion and measurement ---------------------------------------------------------------------
def _measure(cloud, truth: VehicleTruth, floor=None) -> tuple[object, dict[str, Dimension], Dimension | None,
                                                               str | None]:
    """The vehicle measured from ``cloud``: (the measurement or None, Table 3's entries, the
    wheelbase from the tyres' outlines, what could not be measured)."""
    try:
        m = measure_vehicle(cloud, require_wheelbase=False, floor=floor)
    except MeasurementError as e:
        return None, {d: Dimension.of(None, truth.mm(d)) for d in DIMENSIONS}, None, " ".join(str(e).split())
    dims = {d: Dimension.of(getattr(m, f"{d}_mm"), truth.mm(d)) for d in DIMENSIONS}
    return m, dims, Dimension.of(m.tyre_wheelbase_mm, truth.mm("wheelbase")), "; ".join(m.notes) or None


def fusion(ctx: Context, vehicle) -> None:
    """Both methods' calibrations applied to the slotted capture: fused clouds (PLY), Table 3,
    the surface agreement with the truth, optional ICP and TSDF mesh, the pictures."""
    stage = f"fusion_{vehicle.name}"
    cap = read_capture_folder(ctx.scan_dir(vehicle.name))
    frames = {f.sensor: (cap.load(f, "depth_raw"), cap.load(f, "rgb")) for f in cap.frames}
    methods, kept = {}, {}
    for method, rig in calibrated_rigs(ctx).items():
        ctx.progress(stage, f"fusing with the {method} method's calibration")
        usable = {s: fr for s, fr in frames.items() if s in rig.names}
        missing = [s for s in frames if s not in rig.names]
        cloud = fuse_frames(usable, rig)
        ply = ctx.out / (f"{vehicle.name}.ply" if method == "exact" else f"{vehicle.name}_{method}.ply")
        write_fused_ply(ply, cloud)
        floor = calibrated_floor(ctx, method)
        m, dims, tyres, error = _measure(cloud, vehicle.truth, floor)
        methods[method] = FusedMethod(dims, "empty bay" if floor is not None else "the scan's own", ply.name,
                                      len(cloud), list(cloud.sensor_names), missing, tyres, error)
        kept[method] = (cloud, m)
    cloud, m = kept["exact"]
    body = next((o.name for o in vehicle.objects if o.name.endswith("_body")), vehicle.objects[0].name)
    truth_objects = scan_scene(list(vehicle.objects)).objects
    agree = surface_agreement(cloud.points, cloud.z_sensor_m, ctx.rig.T_world_sensor(ctx.rig.reference),
                              truth_objects, body)
    surface = SurfaceRecord(body, int(agree.points), int(agree.within), agree.fraction, agree.median_mm, agree.p95_mm)
    icp = _icp(ctx, cloud, vehicle, stage, truth_objects, body, agree) if ctx.settings.icp else None
    mesh = _mesh(ctx, cloud, vehicle, stage) if ctx.settings.mesh else None
    if m is not None:
        P = m.uwh[m.vehicle_mask]
        figures.fused_views(P, cloud.colours[m.vehicle_mask], ctx.figures / f"{vehicle.name}_fused.png",
                            title=f"{vehicle.name}: fused cloud (exact method), {len(cloud)} points")
        figures.measurement_view(P[:, [0, 2]], ctx.figures / f"{vehicle.name}_measurement.png",
                                 height_m=m.height_mm / 1000, length_ends_m=tuple(m.ends_u_m),
                                 wheel_centres_xz=[(w.u_m, w.h_m) for w in m.wheels],
                                 wheel_radii_m=[w.radius_m for w in m.wheels],
                                 title=f"{vehicle.name}: measured from the fused cloud")
    write_record(ctx.out / f"fusion_{vehicle.name}.json", FusionRecord(vehicle.name, methods, surface, icp, mesh))


def _icp(ctx: Context, cloud, vehicle, stage: str, truth_objects, body: str, agree_before) -> IcpRecord:
    """ICP on the exact method's cloud along the overlap graph (the paper tried it: "did not
    significantly improve the registration"), with its effect on the poses' errors, on the
    surface agreement (``agree_before``: the cloud's before ICP, whose points of the sensors ICP
    left in place are not queried again) and on Table 3."""
    ctx.progress(stage, "ICP refinement along the overlap graph")
    ref = ctx.rig.reference
    icp = refine_poses_icp(cloud, ctx.overlap_pairs)
    moved = icp.cloud
    agree = surface_agreement(moved.points, moved.z_sensor_m, ctx.rig.T_world_sensor(ref), truth_objects, body,
                              earlier=agree_before)
    _, dims_after, _, _ = _measure(moved, vehicle.truth, calibrated_floor(ctx, "exact"))
    return IcpRecord(
        bool(icp.helped), icp.verdict,
        [IcpPair(p.target, p.source, p.status, int(p.overlap_points), p.median_before_mm, p.median_after_mm,
                 p.rms_before_mm, p.rms_after_mm, p.translation_mm, p.rotation_deg, p.message) for p in icp.pairs],
        {s: IcpPoseErrors(PoseError.of(cloud.T_ref_sensor[s], ctx.rig.T_a_b(ref, s)),
                          PoseError.of(icp.T_ref_sensor[s], ctx.rig.T_a_b(ref, s))) for s in cloud.sensor_names},
        agree.fraction, dims_after)


def _mesh(ctx: Context, cloud, vehicle, stage: str) -> MeshRecord:
    """The optional TSDF mesh of the exact method's cloud: ``<vehicle>_mesh.ply``."""
    ctx.progress(stage, "TSDF mesh")
    mesh = tsdf_mesh(cloud, load_rig(ctx.rig_file("exact")))
    path = ctx.out / f"{vehicle.name}_mesh.ply"
    write_mesh_ply(path, mesh)
    return MeshRecord(path.name, len(mesh.vertices), len(mesh.faces), TSDF_VOXEL_M)


def report(ctx: Context) -> None:
    """The report stage: ``results.json`` and ``report.md`` (:func:`kinectnet.experiment.report.write_report`).

    Raises
    ------
    OutputError
        When a file cannot be written.
    """
    write_report(ctx)
