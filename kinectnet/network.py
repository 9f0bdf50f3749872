"""Network calibration, end to end: board placements in every overlap of a rig (rendered, or a
capture folder from the real rig), both methods, the rig calibration file, and the report.

The overlap graph comes from the rig: a pair of sensors is an edge when a board can stand
where both see it whole, within range and not grazing (:func:`overlap_pairs`). A placement is
kept only when both sensors find the board in their colour images — the check an operator makes
on the live view before leaving the board there.

Capture folder (``hardware.capture_folder``, format 1): each placement is a ``view``; its frames
are the sensors that saw it, each with the projector-on IR image, the raw depth and the colour
image, both projectors of the pair on. ``frames.yaml``'s ``scene`` says ``kind: network`` and
the board; renders carry the truth (``rig.yaml`` is then the true rig).
"""
from __future__ import annotations

import dataclasses
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from calib.board_network import TWO_SIGMA_CHI2_6, mahalanobis2, pose_error_vector
from calib.errors import KinectnetError, PlacementError
from calib.memo import BoundedMemo
from calib.network_calibration import NetworkCalibration, PlacementView, calibrate_network, find_placement_corners
from calib.progress import ProgressCallback, notify
from calib.rig import Rig, RigSensor
from calib.transforms import euler_xyz_deg_from_R, pose_error
from kinectnet.pair_views import pair_board_poses
from scenes.geometry import floor
from scenes.scene import Scene
from scenes.targets import PAPER_BOARD, Checkerboard
from sim.batch import FrameJob, render_frames
from hardware.errors import CaptureFolderError

__all__ = ["NETWORK_STREAMS", "TWO_SIGMA_CHI2_6", "overlap_pairs", "RenderedPlacement", "render_placements",
           "placement_views",
           "write_network_capture", "read_network_views", "NetworkRun", "run_network", "format_network_report",
           "calibrated_rig", "intrinsics_sigma_from_calibration"]

NETWORK_STREAMS = ("ir_projector", "depth", "rgb")
#: Held boards are tilted up to this much (degrees) about both in-plane axes: tilt is what makes
#: the board's orientation, and so the pair's rotation, observable at 2–3 m.
PLACEMENT_TILT_DEG = 35.0


_OVERLAPS: dict[bytes, list] = {}


def overlap_pairs(rig: Rig, board: Checkerboard = PAPER_BOARD, need: int = 3, tries: int = 1500) -> list[tuple[str,
                                                                                                               str]]:
    """The rig's overlap graph: pairs (in rig order) where the board fits in both views at
    ``need`` distinct poses among ``tries`` draws (fixed seed: the graph is the rig's, not a
    run's; one lucky pose at the edge of an overlap is not an overlap).

    Kept per rig geometry in this process (a pair with no overlap costs its ``tries`` draws: ≈ 10 s
    for the paper's rig, and a run asks for it at each stage that renders)."""
    import hashlib
    import pickle
    key = hashlib.sha256(pickle.dumps((rig.names, [rig.T_world_sensor(s) for s in rig.names],
                                       [rig.kinect(s).ir for s in rig.names], board, need, tries))).digest()
    if key not in _OVERLAPS:
        _OVERLAPS[key] = _overlap_pairs(rig, board, need, tries)
    return list(_OVERLAPS[key])


def _overlap_pairs(rig: Rig, board: Checkerboard, need: int, tries: int) -> list[tuple[str, str]]:
    names = rig.names
    out = []
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            try:
                pair_board_poses(rig, a, b, need, np.random.default_rng(0), board=board, max_tries=tries)
            except KinectnetError:
                continue
            out.append((a, b))
    return out


@dataclass
class RenderedPlacement:
    """One placement: the pair, the board's world pose, each sensor's frame and seed, and the
    colour corners the live check found (None without colour)."""

    index: int
    pair: tuple[str, str]
    T_world_board: np.ndarray
    frames: dict
    seeds: dict[str, int]
    rgb_corners: dict = dataclasses.field(default_factory=dict)


def render_placements(rig: Rig, per_pair: int, seed: int = 0, board: Checkerboard = PAPER_BOARD,
                      pairs=None, streams=NETWORK_STREAMS, settings=None, progress: ProgressCallback | None = None,
                      max_draws_factor: int = 4, lit_per_pair: int | None = None) -> list[RenderedPlacement]:
    """Render ``per_pair`` placements for each overlapping pair, both projectors on.

    A drawn pose is kept when both sensors find the board in their colour images (if colour is
    rendered); otherwise another is drawn, up to ``max_draws_factor``·``per_pair`` draws.

    ``lit_per_pair``: only each pair's first this many placements are rendered with the
    projector-lit streams of ``streams`` (IR, depth), the rest with colour alone — what the
    paper's method reads is its first ``paper_max_tried`` placements of a pair
    (:func:`calib.network_calibration.paper_pair`), the exact method the colour of all. The
    colour images are the same either way (their noise has its own stream of the seed). None:
    every placement with every stream.

    ``progress`` (:class:`calib.progress.Progress`, stage ``network_capture``) counts the
    placements kept, of ``per_pair`` per pair.

    Raises
    ------
    KinectnetError
        A pair where too few placements could be kept (names the pair).
    """
    from sim.renderer import KinectRenderer, RenderSettings
    settings = settings or RenderSettings()
    pairs = list(pairs) if pairs is not None else overlap_pairs(rig, board)
    renderers = {s: KinectRenderer(rig.kinect(s), settings, name=s) for s in rig.names}
    rng = np.random.default_rng(seed)
    lit = "ir_projector" in streams or "depth" in streams
    drawn: list = []      # per pair reached: its drawn poses, or the error drawing them raised

    def poses_of(pi: int):
        # drawn when the pair is first reached, in pair order: the same draws whatever is kept
        while len(drawn) <= pi:
            a, b = pairs[len(drawn)]
            try:
                drawn.append(pair_board_poses(rig, a, b, per_pair * max_draws_factor, rng, board=board,
                                              tilt_deg=PLACEMENT_TILT_DEG))
            except KinectnetError as e:
                drawn.append(e)
        return drawn[pi]

    def at(pi: int, qi: int, kept: int):
        """The candidate (pair pi, its pose qi, placements kept of that pair before it), None
        past the last pair, or the error the capture stops with there."""
        if pi == len(pairs):
            return None
        poses = poses_of(pi)
        if isinstance(poses, Exception):
            return poses
        if qi == len(poses):
            a, b = pairs[pi]
            return PlacementError(f"pair ({a}, {b}): only {kept} of {per_pair} placements had the board found "
                                  f"by both sensors in {len(poses)} drawn poses")
        return pi, qi, kept

    def after(c, kept_it: bool):
        pi, qi, kept = c
        kept += int(kept_it)
        return at(pi + 1, 0, 0) if kept == per_pair else at(pi, qi + 1, kept)

    colour_only = tuple(s for s in streams if s not in ("ir_projector", "depth"))
    # A candidate's scene, kept for the next few renders: a pose rendered as a guess and then
    # again under its own placement number (the live check refused the one before it) is the
    # same scene object, so the renderers answer it from their kept noise-free views and draw
    # only its noise and depth anew (the same bits as rendering it afresh).
    scenes = BoundedMemo(4)

    def scene_of(pi: int, qi: int) -> Scene:
        scene = scenes.get((pi, qi))
        if scene is None:
            scene = Scene((board.scene_object(drawn[pi][qi]), floor()))
            scenes.put((pi, qi), scene)
        return scene

    def render(c, index: int):
        """Both sensors' frames of candidate ``c`` as placement ``index`` (its seeds)."""
        pi, qi, kept = c
        a, b = pairs[pi]
        scene = scene_of(pi, qi)
        these = (colour_only if lit_per_pair is not None and kept >= lit_per_pair and "rgb" in colour_only
                 else tuple(streams))
        seeds, jobs = {}, []
        for k, (s, other) in enumerate(((a, b), (b, a))):
            seeds[s] = int(seed) * 1_000_003 + index * 2 + k
            proj = renderers[other].projector(rig.T_world_sensor(other))
            jobs.append(FrameJob(renderers[s], scene, rig.T_world_sensor(s), these, seeds[s],
                                 (proj,) if lit and these is not colour_only else ()))
        return list(render_frames(jobs)), seeds

    def check(rendered):
        if "rgb" not in streams:
            return [None] * len(rendered)
        return find_placement_corners([f.rgb for f in rendered], board.pattern_size)

    # The live check (OpenCV's board search in both colour images: one core each, 150–450 ms
    # where the board is small) runs beside the rendering of the next candidate, rendered as if
    # this one is kept; when it is not, that frame had the wrong placement number (its seeds),
    # and the candidate is rendered again. The placements kept, their numbers and their frames
    # are those of checking each before rendering the next.
    out: list[RenderedPlacement] = []
    cur = at(0, 0, 0)
    if isinstance(cur, Exception):
        raise cur
    if cur is None:
        return out
    frames_cur = render(cur, 0)
    with ThreadPoolExecutor(1, thread_name_prefix="kinectnet-live-check") as pool:
        while True:
            searching = pool.submit(check, frames_cur[0])
            guess = after(cur, True)
            frames_guess = None
            if isinstance(guess, tuple):
                try:
                    frames_guess = render(guess, len(out) + 1)
                except Exception as e:      # raised only if the guess comes true (it may never be rendered)
                    frames_guess = e
            found = searching.result()
            pi, qi, kept = cur
            if all(c is not None for c in found) or "rgb" not in streams:
                a, b = pairs[pi]
                rendered, seeds = frames_cur
                out.append(RenderedPlacement(len(out), (a, b), drawn[pi][qi],
                                             {s: f.replaced(z_true=None) for s, f in zip((a, b), rendered)},
                                             seeds, dict(zip((a, b), found))))
                notify(progress, "network_capture", len(out), len(pairs) * per_pair,
                       f"pair ({a}, {b}): placement {kept + 1}/{per_pair}")
                cur, frames_cur = guess, frames_guess
            else:
                cur = after(cur, False)
                frames_cur = render(cur, len(out)) if isinstance(cur, tuple) else None
            if cur is None:
                return out
            if isinstance(cur, Exception):
                raise cur
            if isinstance(frames_cur, Exception):
                raise frames_cur


def placement_views(placements: list[RenderedPlacement]) -> list[PlacementView]:
    """Rendered placements as the views calibration takes (with the live check's corners)."""
    return [PlacementView(s, f"{p.index:03d}", rgb=f.rgb, ir=f.ir, raw_depth=f.raw_depth, source=f"placement "
                                                                                                 f"{p.index}",
                          rgb_corners=p.rgb_corners.get(s)) for p in placements for s, f in p.frames.items()]


def write_network_capture(out, rig: Rig, placements: list[RenderedPlacement], board: Checkerboard = PAPER_BOARD,
                          overwrite: bool = False, inputs=()) -> Path:
    """Write rendered placements as a capture folder (all or nothing)."""
    from hardware.capture_folder import CaptureWriter
    scene = {"kind": "network", "squares": list(board.squares), "square_size_m": board.square_size_m,
             "pairs": [list(p) for p in dict.fromkeys(pl.pair for pl in placements)]}
    with CaptureWriter(out, rig, overwrite=overwrite, scene=scene, inputs=inputs) as w:
        for p in placements:
            for s, f in p.frames.items():
                w.add_kinect_frame(f, seed=p.seeds[s], view=p.index, board=board, T_world_board=p.T_world_board)
    return Path(out)


def read_network_views(capture_dir) -> tuple[list[PlacementView], "object", tuple[tuple[int, int], float]]:
    """The placements of a capture folder as views, the folder, and the board (pattern size,
    square size) from its scene description or its frames' truth.

    Raises
    ------
    CaptureFolderError, KinectnetError
        Unreadable folder; frames without a view number; no board description.
    """
    from hardware.capture_folder import read_capture_folder
    cap = read_capture_folder(capture_dir)
    scene = cap.scene or {}
    kind = scene.get("kind")
    if kind is not None and kind != "network":
        raise CaptureFolderError(f"{capture_dir}: this capture has no network placements (its scene is '{kind}': "
                             f"each view is seen by one sensor alone); the network calibration needs board "
                             f"placements seen by two sensors at once: kinectnet render --scene network, or "
                             f"kinectnet capture network")
    squares = scene.get("squares")
    square = scene.get("square_size_m")
    if squares is None:
        truth = next((f.truth.board for f in cap.frames if f.truth and f.truth.board), None)
        if truth is None:
            raise CaptureFolderError(f"{capture_dir}: frames.yaml's scene names no board (squares, square_size_m) "
                                 f"and no frame has board truth; give --corners and --square-mm")
        squares, square = truth.squares, truth.square_size_m
    pattern = (int(squares[0]) - 1, int(squares[1]) - 1)
    views = []
    for f in cap.frames:
        if f.view is None:
            raise CaptureFolderError(f"{capture_dir}: frame {f.id} (sensor {f.sensor}) has no view number; network "
                                 f"calibration needs every frame to name its board placement")

        def get(stream):
            return cap.load(f, stream) if stream in f.files else None  # noqa: B023 (called within this iteration)
        views.append(PlacementView(f.sensor, f"{f.view:03d}", rgb=get("rgb"), ir=get("ir"), raw_depth=get("depth_raw"),
                                   source=", ".join(f.files[k] for k in ("rgb", "ir", "depth_raw") if k in f.files)))
    return views, cap, (pattern, float(square))


def intrinsics_sigma_from_calibration(meta: dict, sensor: str) -> tuple[float, float, float, float] | None:
    """(σ_fx, σ_fy, σ_cx, σ_cy) px of the colour camera from a Kinect calibration file's
    metadata (``extra.rgb.std``, written by ``kinectnet calibrate internal``), or None."""
    try:
        st = meta["extra"]["rgb"]["std"]
        v = tuple(float(st[k]) for k in ("fx", "fy", "cx", "cy"))
    except (KeyError, TypeError, ValueError):
        return None
    return v if all(np.isfinite(x) and x > 0 for x in v) else None


def check_internal_folder(folder, option: str = "--internal") -> Path:
    """``folder`` as a Path, if it is a folder (of ``kinectnet calibrate internal``'s files).

    Raises
    ------
    CalibrationFileError
        It is a file or missing (names the option).
    """
    from calib.errors import CalibrationFileError
    folder = Path(folder)
    if not folder.is_dir():
        what = "a file" if folder.exists() else "missing"
        raise CalibrationFileError(f"{option} {folder} is {what}; expected the folder of <sensor>.yaml Kinect "
                                   f"calibrations that kinectnet calibrate internal writes")
    return folder


def load_internal_calibrations(folder, rig: Rig, *, option: str = "--internal") -> tuple[dict, dict]:
    """Every sensor's Kinect calibration from ``folder/<sensor>.yaml`` (``kinectnet calibrate
    internal``), each checked to be that sensor's: the file's own sensor name, and its serial where
    both it and the rig give one, must match the sensor it is used for.

    Returns
    -------
    kinects : dict
        sensor → KinectModel.
    sigma : dict
        (sensor, "rgb") → (σ_fx, σ_fy, σ_cx, σ_cy) px of the colour intrinsics, where the file has them.

    Raises
    ------
    CalibrationFileError
        ``folder`` is not a folder, a sensor's file is missing or unreadable, or it is another
        sensor's (names the file, the sensor and what it says).
    """
    from calib.calibration_files import load_kinect_calibration
    from calib.errors import CalibrationFileError
    folder = check_internal_folder(folder, option)
    kinects, sigma = {}, {}
    for s in rig.names:
        f = folder / f"{s}.yaml"
        if not f.is_file():
            raise CalibrationFileError(f"sensor {s}: no Kinect calibration {f} in {option} {folder} "
                                       f"(expected <sensor>.yaml from kinectnet calibrate internal)")
        kinects[s], meta = load_kinect_calibration(f)
        name, serial, want = meta.get("name"), meta.get("serial"), rig.sensor(s).serial
        if name is not None and name != s:
            raise CalibrationFileError(f"sensor {s}: {f} is the calibration of sensor {name!r}, not of {s} "
                                       f"(its 'name'); give each sensor its own file")
        if serial is not None and want is not None and serial != want:
            raise CalibrationFileError(f"sensor {s}: {f} is the calibration of the Kinect with serial {serial}, "
                                       f"but the rig maps {s} to serial {want}; give each sensor its own file")
        sig = intrinsics_sigma_from_calibration(meta, s)
        if sig is not None:
            sigma[(s, "rgb")] = sig
    return kinects, sigma


def calibrated_rig(rig: Rig, kinects: dict, cal: NetworkCalibration, name: str | None = None) -> Rig:
    """The rig file's content: every sensor's Kinect model (with its colour camera as the
    joint solve refined it, when it did) and its joint-solve pose with its covariance; the
    world placement is kept from ``rig`` (calibration does not know it)."""
    sol = cal.joint
    sensors = []
    for s in rig.names:
        C = sol.covariance[s]
        C = None if s == cal.reference else 0.5 * (C + C.T)
        k = kinects[s]
        if (s, "rgb") in sol.cameras:
            k = dataclasses.replace(k, rgb=sol.cameras[(s, "rgb")])
        sensors.append(RigSensor(s, k, sol.T_ref_sensor[s], rig.sensor(s).serial, pose_covariance=C))
    return Rig(tuple(sensors), cal.reference, rig.T_world_ref, name=name or f"{rig.name}-calibrated")


@dataclass
class NetworkRun:
    """One ``calibrate network`` run: the calibration, the rig written, the truth if known."""

    calibration: NetworkCalibration
    rig: Rig
    truth: Rig | None
    out: Path | None
    seconds: float


def run_network(views, kinects: dict, reference: str, pattern_size, square_size_m: float, rig: Rig,
                truth: Rig | None = None, out=None, overwrite: bool = False, intrinsics_sigma: dict | None = None,
                paper_max_tried: int = 10, progress: ProgressCallback | None = None, inputs=()) -> NetworkRun:
    """Calibrate and (when ``out`` is given) write the rig calibration YAML atomically; an
    existing file is replaced only with ``overwrite``, only if kinectnet wrote it and it is not
    one of ``inputs`` (:func:`calib.output_policy.check_file_target`), and is untouched on any
    failure. ``progress``: :func:`calib.network_calibration.calibrate_network`'s messages."""
    from calib.output_policy import check_file_target
    from calib.rig_yaml import save_rig
    t0 = time.perf_counter()
    if out is not None:
        out = Path(out)
        check_file_target(out, overwrite=overwrite, what="rig calibration file", inputs=inputs)
    cal = calibrate_network(views, kinects, reference, pattern_size, square_size_m,
                            intrinsics_sigma=intrinsics_sigma, paper_max_tried=paper_max_tried, progress=progress)
    result = calibrated_rig(rig, kinects, cal)
    if out is not None:
        check_file_target(out, overwrite=overwrite, what="rig calibration file", inputs=inputs)  # it may have appeared
        save_rig(result, out)
    return NetworkRun(cal, result, truth, out, time.perf_counter() - t0)


def _err(T, T_true):
    if T is None:
        return "—"
    dt, dr = pose_error(T, T_true)
    return f"{1000 * dt:6.2f} mm {dr:6.3f}°"


def format_network_report(run: NetworkRun) -> str:
    """Per pair and per sensor: the estimates' 1σ and, with a truth, the errors of the paper's
    method and of the exact method side by side; the loops' residuals."""
    cal, truth = run.calibration, run.truth
    lines = [f"network calibration, reference {cal.reference}: {len(cal.pairs)} pairs, "
             f"{len(cal.joint.T_ref_board)} placements, corner noise "
             f"{cal.joint.sigma_px.get('rgb', float('nan')):.3f} px "
             f"(colour, from the residuals)", "", "pairs (T_a_b):"]
    head = f"  {'pair':10} {'n':>3}  {'exact 1σ (rot°, mm)':>22}"
    if truth is not None:
        head += f"  {'exact error':>20}  {'paper frame error':>20}  {'paper normals error':>20}"
    lines.append(head + "  paper placements used")
    for (a, b), pp in cal.pairs.items():
        sig = np.sqrt(np.clip(np.diag(pp.covariance), 0, None))
        row = (f"  ({a}, {b}){'':{max(0, 8 - len(a) - len(b))}} {len(cal.pair_placements[(a, b)]):3d}  "
               f"{np.degrees(np.linalg.norm(sig[:3])):9.4f}° {1000 * np.linalg.norm(sig[3:]):8.2f} mm")
        paper = cal.paper[(a, b)]
        if truth is not None:
            T_true = truth.T_a_b(a, b)
            row += (f"  {_err(pp.T_a_b, T_true):>20}  {_err(paper.T_frame, T_true):>20}  "
                    f"{_err(paper.T_normals, T_true):>20}")
        row += f"  {len(paper.per_placement)}/{len(cal.pair_placements[(a, b)])}"
        lines.append(row)
    lines += ["", f"sensors in {cal.reference}'s frame (joint solve; chain = pairs composed along the tree):"]
    head = f"  {'sensor':7} {'joint 1σ (rot°, mm)':>22}"
    if truth is not None:
        head += f"  {'joint error':>20}  {'chain error':>20}  {'paper chain error':>20}  {'χ²₆':>6}"
    lines.append(head + "  chain")
    for s in run.rig.names:
        rd, tm = cal.joint.sigma(s)
        row = f"  {s:7} {np.linalg.norm(rd):9.4f}° {np.linalg.norm(tm):8.2f} mm"
        if truth is not None:
            T_true = truth.T_a_b(cal.reference, s)
            m2 = 0.0 if s == cal.reference else mahalanobis2(pose_error_vector(cal.joint.T_ref_sensor[s], T_true),
                                                             cal.joint.covariance[s])
            row += (f"  {_err(cal.joint.T_ref_sensor[s], T_true):>20}  {_err(cal.chain_T[s], T_true):>20}  "
                    f"{_err(cal.paper_chain_T.get(s), T_true):>20}  {m2:6.1f}")
        lines.append(row + "  " + " → ".join(cal.chain_paths[s]))
    lines += ["", f"poses in {cal.reference}'s frame (joint solve): translation ± 1σ (mm); rotation as x-y-z Euler "
              f"angles (°), 1σ about {cal.reference}'s x, y, z axes (°):"]
    for s in run.rig.names:
        T = cal.joint.T_ref_sensor[s]
        rd, tm = cal.joint.sigma(s)
        t = 1000 * T[:3, 3]
        e = euler_xyz_deg_from_R(T[:3, :3])
        lines.append(f"  {s:7} t = ({t[0]:9.2f}, {t[1]:9.2f}, {t[2]:9.2f}) ± ({tm[0]:.2f}, {tm[1]:.2f}, {tm[2]:.2f}) "
                     f"mm   "
                     f"R = ({e[0]:8.3f}, {e[1]:8.3f}, {e[2]:8.3f})° ± ({rd[0]:.4f}, {rd[1]:.4f}, {rd[2]:.4f})°")
    if cal.joint.cameras:
        lines += ["",
                  "colour intrinsics refined under their internal-calibration prior (fx, fy, cx, cy px, value ± 1σ):"]
        for (s, cam), c in cal.joint.cameras.items():
            lines.append(f"  {s} {cam}: ({c.fx:.2f}, {c.fy:.2f}, {c.cx:.2f}, {c.cy:.2f}) ± "
                         f"({', '.join(f'{x:.2f}' for x in cal.joint.camera_sigma[(s, cam)])})")
    else:
        lines += ["", "intrinsics held fixed: the 1σ above do not include their uncertainty"]
    if cal.loops:
        lines += ["", "loops (pair poses composed around each cycle; 0 if perfect):"]
        for L in cal.loops:
            lines.append(f"  {' → '.join(L.cycle)}: {L.translation_mm:.2f} mm, {L.rotation_deg:.4f}° "
                         f"(1σ expected {L.sigma_mm:.2f} mm, {L.sigma_deg:.4f}°)")
    else:
        lines += ["", "loops: none (the overlap graph is a tree)"]
    skipped = {(a, b): p.skipped for (a, b), p in cal.paper.items() if p.skipped}
    if skipped:
        lines += ["", "paper's method, placements it could not use:"]
        for (a, b), reasons in skipped.items():
            first = next(iter(reasons.items()))
            lines.append(f"  ({a}, {b}): {len(reasons)} — e.g. placement {first[0]}: {first[1]}")
    if truth is not None:
        lines += ["", "errors: translation mm, rotation degrees, against the truth in the capture's rig.yaml; "
                  f"χ²₆ = eᵀΣ⁻¹e of the joint pose (within the reported 2σ when < {TWO_SIGMA_CHI2_6:.2f})"]
    return "\n".join(lines)
