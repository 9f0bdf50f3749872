"""``kinectnet fuse``: a scan capture, a calibrated rig and the empty bay's floor → the vehicle
measured, with the uncertainty the rig's calibration implies.

The technician's last command (docs/hardware.md): after ``capture scan`` (the vehicle, slot by
slot) and ``capture floor`` (the empty bay), the scan's depth and colour frames are fused in the
reference sensor's frame with the calibrated rig (:func:`fusion.cloud.fuse_frames`), the floor
is fitted to the empty bay's frames with the same rig (:func:`fusion.floor_file.calibrate_floor`)
— or read from a floor file fitted with it before — and the vehicle is measured from it
(:func:`fusion.measure.measure_vehicle`): height, length, wheelbase.

The uncertainty. The rig file's ``T_ref_sensor_covariance`` (the network calibration's joint
solve) says how far each sensor's pose may be from the truth. ``draws`` poses are drawn for
every sensor from it (``R = Exp(δr)·R``, ``t = t + δt``, δ ~ N(0, C): the convention of
:class:`calib.rig.RigSensor`), the scan's points and the empty bay's floor points are moved with
them, the floor plane moved as a least-squares plane through its points moves, and the vehicle
measured again: the spread of the results (1σ) is what
the calibration's uncertainty does to each dimension. The rig file holds each sensor's own
covariance, not those between sensors, so the draws are independent per sensor. Not included:
the depth noise of the one scan (it is in the measured value, not in the spread), and the floor's
own uncertainty where the floor comes from a file (it is then held fixed; say so).

Everything goes to one output folder, written whole or not at all (:mod:`calib.output_folder`):
the fused cloud ``<name>.ply``, the TSDF mesh ``<name>_mesh.ply``, ``floor.yaml`` (the floor used:
a fusion of another scan with the same rig can take it), ``measurement.json``, ``report.md`` and
its pictures under ``figures/``.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from calib.errors import ModelError
from calib.output_folder import PartialFolderWriter
from calib.progress import ProgressCallback, notify
from calib.rig import Rig
from calib.transforms import R_from_rotvec, make_T
from kinectnet.errors import ScanError

__all__ = ["FusionWriter", "FuseRun", "FloorSource", "scan_frames", "floor_source", "pose_draws",
           "measurement_spread", "run_fuse", "DEFAULT_DRAWS", "QUANTITIES"]

#: Draws of the rig's poses for the uncertainty: the 1σ of 30 draws is within ±26 % of the
#: true spread (95 %: a χ² with 29 degrees of freedom); enough to tell 1 mm from 5.
DEFAULT_DRAWS = 30
QUANTITIES = ("height", "length", "wheelbase")
#: Scene kinds a scan capture may have (``frames.yaml``'s ``scene.kind``): what ``capture scan``
#: and the experiment write.
SCAN_KINDS = ("scan", "vehicle")
#: A draw further than this many σ from the median is an outlier: counted and listed, not in the σ.
OUTLIER_SIGMAS = 5.0
#: The empty bay's points within this of the floor plane are its floor points (the draws move
#: them): the depth levels' staircase at 4 m spans ± 3 cm.
FLOOR_BAND_M = 0.05


class FusionWriter(PartialFolderWriter):
    """The fusion's output folder, put in place whole (:class:`calib.output_folder.PartialFolderWriter`)."""

    _what = "fusion folder"
    _folder = "fusion folder"
    _a_what = "a fusion folder"
    _writer = "fusion writer"
    _kind = "fusion"


@dataclass
class FloorSource:
    """The floor the vehicle is measured from.

    Attributes
    ----------
    calibration : fusion.floor_file.FloorCalibration
    cloud : FusedCloud or None
        The empty bay's floor points (reference frame) where the floor was fitted here: the
        uncertainty's draws move them and fit the plane again; None for a floor file (held
        fixed).
    described : str
        Where it came from, for the report.
    """

    calibration: object
    cloud: object | None
    described: str


@dataclass
class FuseRun:
    """What :func:`run_fuse` did.

    Attributes
    ----------
    out : Path
    measurement : dict
        ``measurement.json``'s content.
    files : list of Path
        What it wrote (relative to ``out``).
    seconds : float
    """

    out: Path
    measurement: dict
    files: list = field(default_factory=list)
    seconds: float = 0.0


def _check_same_kinects(cap, rig: Rig, what: str) -> None:
    """A capture's sensors are the rig's, each by the same Kinect (serial) where both say."""
    unknown = sorted({f.sensor for f in cap.frames} - set(rig.names))
    if unknown:
        raise ModelError(f"{what} {cap.path}: sensor(s) {unknown} are not in rig '{rig.name}' (it has "
                         f"{rig.names}): a capture of another rig? expected frames of the rig's sensors only")
    for s in sorted({f.sensor for f in cap.frames}):
        a = cap.rig.sensor(s).serial if s in cap.rig.names else None
        b = rig.sensor(s).serial
        if a and b and a != b:
            raise ModelError(f"{what} {cap.path}: sensor {s} was captured by the Kinect with serial {a!r}, but "
                             f"rig '{rig.name}' calibrated serial {b!r} as {s}: a capture of another rig, or "
                             f"Kinects swapped since the calibration")


def scan_frames(cap, rig: Rig) -> dict:
    """The scan's frames per sensor, ``{sensor: (raw depth (480, 640) uint16, RGB (480, 640, 3)
    uint8 or None)}``, checked against the rig.

    Raises
    ------
    ModelError
        The capture is a floor (or a calibration) capture, a sensor the rig does not know or a
        Kinect other than the calibrated one, a sensor with several frames, a frame without
        depth — each naming the folder and the sensor or frame.
    """
    kind = (cap.scene or {}).get("kind")
    if kind is not None and kind not in SCAN_KINDS:
        hint = " (give it to --floor)" if kind == "empty bay" else ""
        raise ModelError(f"scan capture {cap.path}: its scene is {kind!r}{hint}; expected a scan capture "
                         f"(kinectnet capture scan), scene kind one of {list(SCAN_KINDS)}")
    _check_same_kinects(cap, rig, "scan capture")
    out = {}
    for f in cap.frames:
        if f.sensor in out:
            raise ModelError(f"scan capture {cap.path}: sensor {f.sensor} has several frames ({out[f.sensor][2]} "
                             f"and {f.id}); expected one per sensor, as capture scan writes")
        if "depth_raw" not in f.streams:
            raise ModelError(f"scan capture {cap.path}: frame {f.id} of sensor {f.sensor} has no depth "
                             f"(streams {list(f.streams)}); expected raw depth from every sensor")
        rgb = cap.load(f, "rgb") if "rgb" in f.streams else None
        out[f.sensor] = (cap.load(f, "depth_raw"), rgb, f.id)
    if not out:
        raise ModelError(f"scan capture {cap.path}: no frames")
    return {s: (d, c) for s, (d, c, _) in out.items()}


def floor_source(path, rig: Rig) -> FloorSource:
    """The floor from ``path``: a floor capture folder (``kinectnet capture floor``; fitted here
    with ``rig``) or a floor file (``floor.yaml``, fitted with this very rig before).

    Raises
    ------
    ModelError, CalibrationFileError, CaptureFolderError
        Not a floor capture (another scene), sensors or Kinects the rig does not know, frames
        without depth; a floor file fitted for another rig or calibration; no floor found.
    """
    from fusion.cloud import depth_cloud
    from fusion.floor_file import calibrate_floor, load_floor
    from hardware.capture_folder import read_capture_folder
    from kinectnet.rig_capture import EMPTY_BAY
    path = Path(path)
    if path.is_file():
        fc = load_floor(path, rig=rig)
        return FloorSource(fc, None, f"the floor file {path} ({fc.plane.inliers} points, RMS "
                                     f"{1000 * fc.plane.rms_m:.1f} mm; held fixed in the uncertainty's draws)")
    if not path.is_dir():
        raise ModelError(f"--floor {path}: not found; expected a floor capture folder (kinectnet capture floor) or "
                         f"a floor file (floor.yaml of an earlier fusion with this rig)")
    cap = read_capture_folder(path)
    kind = (cap.scene or {}).get("kind")
    if kind != EMPTY_BAY:
        raise ModelError(f"--floor {path}: its scene is {kind!r}; expected a capture of the empty bay "
                         f"(scene kind {EMPTY_BAY!r}, kinectnet capture floor)")
    _check_same_kinects(cap, rig, "floor capture")
    frames: dict[str, list] = {}
    for f in cap.frames:
        if "depth_raw" not in f.streams:
            raise ModelError(f"floor capture {path}: frame {f.id} of sensor {f.sensor} has no depth "
                             f"(streams {list(f.streams)})")
        frames.setdefault(f.sensor, []).append(cap.load(f, "depth_raw"))
    cloud = depth_cloud(frames, rig)
    fc = calibrate_floor(frames, rig, cloud=cloud)
    per = ", ".join(f"{s} {n}" for s, n in fc.floor_points.items())
    return FloorSource(fc, cloud.select(np.abs(fc.plane.distance(cloud.points)) < FLOOR_BAND_M),
                       f"the empty bay {path}: {sum(fc.frames.values())} depth frames, {fc.plane.inliers} floor "
                       f"points ({per}), RMS {1000 * fc.plane.rms_m:.1f} mm, fitted with this rig")


def pose_draws(rig: Rig, n: int, seed: int = 0) -> list[dict]:
    """``n`` sets of poses drawn from the rig's pose covariances.

    Returns
    -------
    list of dict str → ndarray (4, 4)
        Per draw, every sensor with a covariance: ``T_ref_sensor`` moved by δ ~ N(0, C),
        ``R = Exp(δr)·R``, ``t = t + δt`` (reference-frame axes, radians and metres). Sensors
        without one (the reference) keep their pose (absent from the dicts).
    """
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        draw = {}
        for s in rig:
            C = s.pose_covariance
            if C is None or not np.any(C):
                continue
            d = rng.multivariate_normal(np.zeros(6), C, method="eigh")
            T = s.T_ref_sensor
            draw[s.name] = make_T(R_from_rotvec(d[:3]) @ T[:3, :3], T[:3, 3] + d[3:])
        out.append(draw)
    return out


def _moved_floor(floor: FloorSource, poses: dict):
    """The floor plane after the floor points moved with ``poses``: the nominal plane shifted
    and tilted as a least-squares plane through those points moves (the floor's own fit,
    :func:`fusion.floor.floor_plane`, costs half a second a draw; to first order in the pose
    errors both move alike)."""
    from fusion.floor import Plane
    nominal = floor.calibration.plane
    if floor.cloud is None:
        return nominal
    before, after = floor.cloud.points, floor.cloud.with_poses(poses).points
    (n0, d0), (n1, d1) = _lsq_plane(before, nominal.normal), _lsq_plane(after, nominal.normal)
    n = nominal.normal + (n1 - n0)
    n /= np.linalg.norm(n)
    c = before.mean(axis=0)
    # the nominal plane moved, at the floor points' centre, as the least-squares plane moved there
    shift = (n1 @ c + d1) - (n0 @ c + d0)
    foot = c - nominal.distance(c[None])[0] * nominal.normal
    return Plane(n, float(-(n @ foot) + shift), nominal.inliers, nominal.rms_m)


def _lsq_plane(points: np.ndarray, up: np.ndarray) -> tuple[np.ndarray, float]:
    """The least-squares plane (normal towards ``up``, offset) through points (N, 3) m."""
    c = points.mean(axis=0)
    n = np.linalg.svd(points - c, full_matrices=False)[2][2]
    n = n if n @ up > 0 else -n
    return n, float(-(n @ c))


def _values(m) -> dict:
    return {"height": m.height_mm, "length": m.length_mm, "wheelbase": m.wheelbase_mm}


def measurement_spread(cloud, floor: FloorSource, rig: Rig, draws: int, seed: int = 0,
                       progress: ProgressCallback | None = None) -> dict:
    """The 1σ of each dimension over ``draws`` poses drawn from the rig's covariances.

    ``progress`` (:class:`calib.progress.Progress`, stage ``uncertainty``) as each draw starts.

    Returns
    -------
    dict
        ``{quantity: {"sigma_mm", "draws", "outlier_draws", "outliers_mm", "values_mm"}}``
        (:func:`_spread`; sigma None where fewer than 3 draws measured it) and ``"failed"``: the
        draws nothing could be measured in, with why.
    """
    from fusion.errors import MeasurementError
    from fusion.measure import measure_vehicle
    values = {q: [] for q in QUANTITIES}
    failed = []
    for i, poses in enumerate(pose_draws(rig, draws, seed)):
        notify(progress, "uncertainty", i + 1, draws, f"uncertainty: draw {i + 1}/{draws}")
        moved = cloud.with_poses(poses)
        try:
            m = measure_vehicle(moved, require_wheelbase=False, floor=_moved_floor(floor, poses))
        except MeasurementError as e:
            failed.append(f"draw {i + 1}: {' '.join(str(e).split())}")
            continue
        for q, v in _values(m).items():
            if np.isfinite(v):
                values[q].append(float(v))
    out = {}
    for q, v in values.items():
        out[q] = _spread(np.asarray(v))
    out["failed"] = failed
    return out


def _spread(v: np.ndarray) -> dict:
    """The 1σ of draws (mm): 1.4826 × their median absolute deviation — the standard deviation
    of a normal spread, which one draw that found the wrong wheel arch (seen: 574 mm among
    2556–2599 mm, σ 632 mm by the plain formula) does not blow up. Draws further than
    ``OUTLIER_SIGMAS`` of it from the median are counted and listed, not hidden."""
    if len(v) < 3:
        return {"sigma_mm": None, "draws": int(len(v)), "outlier_draws": 0, "values_mm": [float(x) for x in v]}
    med = float(np.median(v))
    sigma = 1.4826 * float(np.median(np.abs(v - med)))
    far = np.abs(v - med) > OUTLIER_SIGMAS * max(sigma, 1e-9)
    return {"sigma_mm": sigma, "draws": int(len(v)), "outlier_draws": int(far.sum()),
            "outliers_mm": [float(x) for x in v[far]], "values_mm": [float(x) for x in v]}


def _name(cap) -> str:
    v = (cap.scene or {}).get("vehicle")
    return v if isinstance(v, str) and v.isidentifier() else "vehicle"


def run_fuse(scan, rig_file, floor, out, *, mesh: bool = True, draws: int = DEFAULT_DRAWS, seed: int = 0,
             overwrite: bool = False, progress: ProgressCallback | None = None) -> FuseRun:
    """Fuse a scan capture with a calibrated rig, measure the vehicle from the floor, write it all.

    Parameters
    ----------
    scan : path
        Scan capture folder (``kinectnet capture scan``).
    rig_file : path
        Calibrated rig YAML (``kinectnet calibrate network``), with pose covariances for the
        uncertainty (without: no uncertainty, and the report says so).
    floor : path
        Floor capture folder (``kinectnet capture floor``) or floor file.
    out : path
        Output folder (the output policy: new, or ``overwrite`` of an earlier kinectnet folder).
    mesh : bool
        The TSDF mesh (a few seconds).
    draws : int
        Pose draws for the uncertainty (0: none).
    progress : ProgressCallback, optional
        Messages (:class:`calib.progress.Progress`, stage ``fuse``, total 0) as each step starts,
        and the uncertainty's draws (:func:`measurement_spread`).

    Raises
    ------
    KinectnetError
        Bad input (named: which folder, sensor, frame, file), or nothing to measure; nothing is
        written then, and an earlier folder at ``out`` is as it was.
    """
    from calib.output_policy import prepare_out_dir
    from calib.rig_yaml import load_rig
    from fusion.cloud import fuse_frames, write_fused_ply
    from fusion.errors import MeasurementError
    from fusion.floor_file import save_floor
    from fusion.measure import measure_vehicle
    from hardware.capture_folder import read_capture_folder
    from kinectnet.fuse_report import measurement_doc, write_fusion_report

    t0 = time.perf_counter()
    def say(message: str) -> None:
        notify(progress, "fuse", message=message)

    inputs = [scan, rig_file, floor]
    prepare_out_dir(out, overwrite=overwrite, inputs=inputs, marker_kind="fusion")    # before the work
    rig = load_rig(rig_file)
    cap = read_capture_folder(scan)
    frames = scan_frames(cap, rig)
    say(f"floor: {floor}")
    fl = floor_source(floor, rig)
    say(f"fusing {len(frames)} sensors' frames of {scan}")
    cloud = fuse_frames(frames, rig)
    try:
        m = measure_vehicle(cloud, require_wheelbase=False, floor=fl.calibration.plane)
    except MeasurementError as e:
        raise ScanError(f"scan capture {scan}: the vehicle could not be measured: {' '.join(str(e).split())}; "
                             f"is the vehicle in view of the sensors, the floor capture of this bay?") from e
    has_cov = [s.name for s in rig if s.pose_covariance is not None and np.any(s.pose_covariance)]
    spread = None
    if draws and has_cov:
        spread = measurement_spread(cloud, fl, rig, draws, seed, progress=progress)
    name = _name(cap)
    files = []
    with FusionWriter(out, overwrite=overwrite, inputs=inputs,
                      marker_info={"command": "fuse", "scan": str(scan), "rig": str(rig_file), "floor": str(floor),
                                   "draws": draws, "seed": seed}) as w:
        part = w.partial_path
        write_fused_ply(part / f"{name}.ply", cloud)
        files.append(f"{name}.ply")
        save_floor(fl.calibration, part / "floor.yaml")
        files.append("floor.yaml")
        mesh_info = None
        if mesh:
            from fusion.mesh import TSDF_VOXEL_M, tsdf_mesh, write_mesh_ply
            say("TSDF mesh")
            mm = tsdf_mesh(cloud, rig)
            write_mesh_ply(part / f"{name}_mesh.ply", mm)
            files.append(f"{name}_mesh.ply")
            mesh_info = {"ply": f"{name}_mesh.ply", "vertices": len(mm.vertices), "triangles": len(mm.faces),
                         "voxel_m": TSDF_VOXEL_M}
        doc = measurement_doc(name, m, cloud, rig, cap, fl, spread, has_cov, draws, mesh_info,
                              inputs={"scan": str(scan), "rig": str(rig_file), "floor": str(floor)})
        doc["seconds"] = time.perf_counter() - t0
        files += write_fusion_report(part, doc, m, cloud, rig)
    return FuseRun(Path(out), doc, files, time.perf_counter() - t0)
