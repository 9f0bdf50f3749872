"""Rig files: a :class:`calib.rig.Rig` to and from YAML (schema version 1).

The full description, with a complete example, is in ``docs/rig-yaml.md``. In short::

    kinectnet_rig: 1            # schema version, required
    name: paper                 # optional, default "rig"
    reference: K1               # required: the sensor whose IR frame is the rig's frame
    T_world_ref:                # optional (identity): pose of the reference sensor in the world
      translation_m: [0.0, -3.0, 1.5]
      quaternion_wxyz: [0.5, -0.5, 0.5, -0.5]
    sensors:                    # required mapping name -> sensor; file order is the rig's order
      K0:
        serial: null            # optional string: the device serial this name maps to
        T_ref_sensor: {matrix: [[1.0, 0.0, 0.0, 0.0], [...], [...], [0.0, 0.0, 0.0, 1.0]]}
        T_ref_sensor_sigma: {rotation_deg: [sx, sy, sz], translation_mm: [sx, sy, sz]}   # optional
        T_ref_sensor_covariance: {order: [rx, ry, rz, tx, ty, tz], units: [rad, rad, rad, m, m, m],
                                  matrix: 6 rows of 6 numbers}                        # optional
        ir:  {width: 640, height: 480, fx_px: 584.2, fy_px: 582.6, cx_px: 326.7, cy_px: 233.5,
              distortion_k1_k2_p1_p2_k3: [-0.12, 0.58, 0.0011, 0.0037, -0.87]}
        rgb: {...same keys as ir...}
        T_rgb_ir: {translation_m: [-0.025, 0.0, 0.0], quaternion_wxyz: [1.0, 0.0, 0.0, 0.0]}
        depth: {focal_px: 584.2, baseline_m: 0.075, doff: 1090.0, reference_distance_m: 1.2,
                min_range_m: 0.5, max_range_m: 4.0, offset_px: [5.0, 4.0]}

Rules
-----
* A transform ``T_a_b`` (maps points in frame b to frame a, metres) is written either as
  ``{translation_m: [x, y, z], quaternion_wxyz: [w, x, y, z]}`` — the quaternion must have unit
  norm within ``QUATERNION_NORM_TOL`` and is normalised on reading — or as ``{matrix: 4 rows of
  4 numbers}``, whose rotation block must be orthonormal with det +1 within
  ``MATRIX_ROTATION_TOL`` and is kept exactly as written.
* ``T_ref_sensor`` may be omitted only for the reference sensor (identity); if given there it
  must be the identity.
* ``T_ref_sensor_covariance`` (optional) is the 6×6 covariance of the sensor's pose, order
  (δr, δt) as :attr:`calib.rig.RigSensor.pose_covariance` defines it; ``order`` and ``units``
  must be exactly as shown, the matrix symmetric and positive semi-definite. The reference
  sensor's must be zero. ``T_ref_sensor_sigma`` is its per-axis 1σ (degrees, millimetres),
  written for people: it is checked against the covariance's diagonal (``SIGMA_RTOL`` relative +
  ``SIGMA_ATOL`` absolute) and may not appear without the covariance.
* ``depth`` may be omitted, and any of its keys may be: missing values are
  :class:`calib.kinect.DepthModel`'s defaults, except ``focal_px``, which defaults to the IR
  camera's ``fx_px``.
* Every other key shown is required; unknown keys are errors (typo protection), and so are
  duplicate keys.
* Numbers must be YAML numbers, finite. Beware YAML 1.1: ``1e-5`` (no decimal point) is a
  string; write ``1.0e-5``.

:func:`save_rig` writes every float with ``repr`` precision and transforms in matrix form by
default, so ``load_rig(save_rig(rig))`` gives back bit-identical float64 values. The quaternion
form (``transform_form="quaternion"``) is easier to read but round-trips only to ~1e-16.

Every malformed input raises :class:`calib.errors.RigFileError`, whose message names the file,
the key path (``sensors.K2.ir.fx_px``), what was expected and what was found.
"""
from __future__ import annotations

import numbers
from pathlib import Path

import numpy as np
import yaml

from calib.atomic import atomic_write_text, ensure_writable_dir
from calib.camera import CameraModel
from calib import yaml_checks as yc
from calib.errors import ArgumentError, ModelError, RigFileError
from calib.kinect import DepthModel, DisparityDistortion, KinectModel
from calib.rig import POSE_COVARIANCE_ORDER, Rig, RigSensor, pose_covariance_problem
from calib.transforms import check_T, make_T, quaternion_from_R, R_from_quaternion

__all__ = [
    "SCHEMA_VERSION", "QUATERNION_NORM_TOL", "MATRIX_ROTATION_TOL", "SIGMA_RTOL", "SIGMA_ATOL",
    "load_rig", "save_rig", "rig_to_dict", "rig_from_dict",
    "kinect_to_dict", "kinect_from_dict", "camera_to_dict", "camera_from_dict",
    "depth_to_dict", "depth_from_dict", "transform_to_dict", "transform_from_dict",
    "pose_covariance_to_dict", "pose_covariance_from_dict", "pose_sigma_to_dict",
]

SCHEMA_VERSION = 1
#: A written quaternion may be off unit norm by this much (hand-typed 0.7071 is fine).
QUATERNION_NORM_TOL = 1e-3
#: |RᵀR − I| allowed for the rotation block of a transform in matrix form.
MATRIX_ROTATION_TOL = 1e-6
#: ``T_ref_sensor_sigma`` must match sqrt(diag) of ``T_ref_sensor_covariance`` within
#: ``SIGMA_ATOL + SIGMA_RTOL·|σ|`` (degrees or millimetres): about seven typed digits.
SIGMA_RTOL = 1e-6
SIGMA_ATOL = 1e-9

_CAMERA_KEYS = ("width", "height", "fx_px", "fy_px", "cx_px", "cy_px", "distortion_k1_k2_p1_p2_k3")
_DEPTH_KEYS = ("focal_px", "baseline_m", "doff", "reference_distance_m", "min_range_m",
               "max_range_m", "offset_px", "distortion")
_KINECT_REQUIRED = ("ir", "rgb", "T_rgb_ir")
_KINECT_OPTIONAL = ("depth",)
_SENSOR_EXTRA = ("serial", "T_ref_sensor", "T_ref_sensor_sigma", "T_ref_sensor_covariance")
_COVARIANCE_KEYS = ("order", "units", "matrix")
_COVARIANCE_ORDER = list(POSE_COVARIANCE_ORDER)
_COVARIANCE_UNITS = ["rad", "rad", "rad", "m", "m", "m"]
_SIGMA_KEYS = ("rotation_deg", "translation_mm")
_RIG_REQUIRED = ("kinectnet_rig", "reference", "sensors")
_RIG_OPTIONAL = ("name", "T_world_ref")
_TRANSFORM_FORMS = ("matrix", "quaternion")


# --- error helpers --------------------------------------------------------------------------

def transform_to_dict(T: np.ndarray, form: str = "matrix") -> dict:
    """A rigid transform (4, 4) as a YAML-ready mapping.

    Parameters
    ----------
    T : ndarray, shape (4, 4)
        ``T_a_b``, translation in metres.
    form : {"matrix", "quaternion"}
        ``"matrix"``: ``{matrix: 4 rows}``, exact. ``"quaternion"``: ``{translation_m: [x, y, z],
        quaternion_wxyz: [w, x, y, z]}`` with w ≥ 0, exact only to ~1e-16.
    """
    T = check_T(T, "transform_to_dict")
    if form == "matrix":
        return {"matrix": [yc.floats(row) for row in T]}
    if form == "quaternion":
        return {"translation_m": yc.floats(T[:3, 3]), "quaternion_wxyz": yc.floats(quaternion_from_R(T[:3, :3]))}
    raise ArgumentError(f"transform form must be one of {_TRANSFORM_FORMS}, found {form!r}")


def transform_from_dict(d, source: str = "<dict>", key: str = "transform") -> np.ndarray:
    """Read a transform written by :func:`transform_to_dict` (either form) → (4, 4) float64.

    Raises
    ------
    RigFileError
        Wrong keys or types, a quaternion that is zero or not of unit norm within
        ``QUATERNION_NORM_TOL``, or a matrix that is not a rigid transform within
        ``MATRIX_ROTATION_TOL``. The message names ``source`` and ``key``.
    """
    d = yc.mapping(d, source, key, "{translation_m: [x, y, z], quaternion_wxyz: [w, x, y, z]} "
                                 "or {matrix: 4 rows of 4 numbers}")
    if "matrix" in d:
        if len(d) > 1:
            others = [k for k in d if k != "matrix"]
            raise yc.err(source, key, f"expected either 'matrix' or 'translation_m' + "
                                    f"'quaternion_wxyz', found 'matrix' together with {others}")
        rows = d["matrix"]
        mkey = yc.join(key, "matrix")
        if isinstance(rows, np.ndarray):
            rows = rows.tolist()
        if not isinstance(rows, (list, tuple)) or len(rows) != 4:
            raise yc.err(source, mkey, f"expected 4 rows of 4 numbers, found {yc.describe(rows)}")
        T = np.array([yc.numbers(r, 4, source, f"{mkey}[{i}]") for i, r in enumerate(rows)])
        try:
            return check_T(T, "matrix", tol=MATRIX_ROTATION_TOL)
        except ModelError as e:
            raise yc.err(source, mkey, f"expected a rigid transform (orthonormal rotation with "
                                     f"det +1 within {MATRIX_ROTATION_TOL:g}, last row 0 0 0 1); {e}") from e
    yc.check_keys(d, source, key, ("translation_m", "quaternion_wxyz"), ("matrix",))
    t = yc.numbers(d["translation_m"], 3, source, yc.join(key, "translation_m"))
    qkey = yc.join(key, "quaternion_wxyz")
    q = np.array(yc.numbers(d["quaternion_wxyz"], 4, source, qkey))
    norm = float(np.linalg.norm(q))
    if abs(norm - 1.0) > QUATERNION_NORM_TOL:
        raise yc.err(source, qkey, f"expected a unit quaternion (w, x, y, z) (norm 1 within "
                                 f"{QUATERNION_NORM_TOL:g}), found {q.tolist()} with norm {norm:.6g}")
    return make_T(R_from_quaternion(q), t)


# --- cameras, depth, Kinects ----------------------------------------------------------------

def camera_to_dict(camera: CameraModel) -> dict:
    """A :class:`CameraModel` as a YAML-ready mapping (keys as in ``docs/rig-yaml.md``)."""
    return {
        "width": int(camera.width), "height": int(camera.height),
        "fx_px": float(camera.fx), "fy_px": float(camera.fy),
        "cx_px": float(camera.cx), "cy_px": float(camera.cy),
        "distortion_k1_k2_p1_p2_k3": yc.floats(camera.dist),
    }


def camera_from_dict(d, source: str = "<dict>", key: str = "camera") -> CameraModel:
    """Read a camera written by :func:`camera_to_dict`; all keys are required.

    Raises
    ------
    RigFileError
        Missing / unknown keys, wrong types, non-finite numbers, or values that
        :class:`CameraModel` rejects (non-positive size or focal length).
    """
    d = yc.mapping(d, source, key, "camera intrinsics")
    yc.check_keys(d, source, key, _CAMERA_KEYS)
    args = dict(
        width=yc.integer(d["width"], source, yc.join(key, "width")),
        height=yc.integer(d["height"], source, yc.join(key, "height")),
        fx=yc.number(d["fx_px"], source, yc.join(key, "fx_px")),
        fy=yc.number(d["fy_px"], source, yc.join(key, "fy_px")),
        cx=yc.number(d["cx_px"], source, yc.join(key, "cx_px")),
        cy=yc.number(d["cy_px"], source, yc.join(key, "cy_px")),
        dist=yc.numbers(d["distortion_k1_k2_p1_p2_k3"], 5, source, yc.join(key, "distortion_k1_k2_p1_p2_k3")),
    )
    try:
        return CameraModel(**args)
    except ModelError as e:
        raise yc.err(source, key, str(e)) from e


def depth_to_dict(depth: DepthModel) -> dict:
    """A :class:`DepthModel` as a YAML-ready mapping."""
    return {
        "focal_px": float(depth.focal_px), "baseline_m": float(depth.baseline_m),
        "doff": float(depth.doff), "reference_distance_m": float(depth.reference_distance_m),
        "min_range_m": float(depth.min_range_m), "max_range_m": float(depth.max_range_m),
        "offset_px": yc.floats(depth.offset_px),
        **({} if depth.distortion is None else {"distortion": {
            "degree": int(depth.distortion.degree), "beta_kdu": yc.floats(depth.distortion.beta),
            "alpha1_per_kdu": float(depth.distortion.alpha1),
            "image_size": [int(v) for v in depth.distortion.image_size]}}),
    }


def distortion_from_dict(d, source: str, key: str) -> DisparityDistortion:
    """Read a depth model's ``distortion`` block (:class:`calib.kinect.DisparityDistortion`).

    Raises
    ------
    RigFileError
        Missing or unknown keys, wrong types, a coefficient count that is not the degree's.
    """
    d = yc.mapping(d, source, key, "disparity distortion: degree, beta_kdu, alpha1_per_kdu, image_size")
    yc.check_keys(d, source, key, ("degree", "beta_kdu", "alpha1_per_kdu"), ("image_size",))
    degree = yc.integer(d["degree"], source, yc.join(key, "degree"))
    n = DisparityDistortion.coefficient_count(degree)
    beta = yc.numbers(d["beta_kdu"], max(n, 0), source, yc.join(key, "beta_kdu"))
    alpha1 = yc.number(d["alpha1_per_kdu"], source, yc.join(key, "alpha1_per_kdu"))
    size = tuple(int(v) for v in yc.numbers(d.get("image_size", [640, 480]), 2, source, yc.join(key, "image_size")))
    try:
        return DisparityDistortion(degree, tuple(beta), alpha1, size)
    except ModelError as e:
        raise yc.err(source, key, str(e)) from e


def depth_from_dict(d, source: str = "<dict>", key: str = "depth",
                    default_focal_px: float | None = None) -> DepthModel:
    """Read a depth model; missing keys take :class:`DepthModel`'s defaults, ``focal_px``
    ``default_focal_px`` when that is given (the IR camera's fx in a Kinect).

    Raises
    ------
    RigFileError
        Unknown keys, wrong types, non-finite numbers, or values that :class:`DepthModel`
        rejects.
    """
    d = yc.mapping(d, source, key, "depth model")
    yc.check_keys(d, source, key, (), _DEPTH_KEYS)
    args = {}
    for k in _DEPTH_KEYS:
        if k not in d:
            continue
        if k == "offset_px":
            args[k] = tuple(yc.numbers(d[k], 2, source, yc.join(key, k)))
        elif k == "distortion":
            args[k] = distortion_from_dict(d[k], source, yc.join(key, k))
        else:
            args[k] = yc.number(d[k], source, yc.join(key, k))
    if "focal_px" not in args and default_focal_px is not None:
        args["focal_px"] = float(default_focal_px)
    try:
        return DepthModel(**args)
    except ModelError as e:
        raise yc.err(source, key, str(e)) from e


def kinect_to_dict(kinect: KinectModel, transform_form: str = "matrix") -> dict:
    """A :class:`KinectModel` as a YAML-ready mapping: ``ir``, ``rgb``, ``T_rgb_ir``, ``depth``."""
    return {
        "ir": camera_to_dict(kinect.ir),
        "rgb": camera_to_dict(kinect.rgb),
        "T_rgb_ir": transform_to_dict(kinect.T_rgb_ir, transform_form),
        "depth": depth_to_dict(kinect.depth),
    }


def _kinect_from_mapping(d: dict, source: str, key: str, extra_keys=()) -> KinectModel:
    yc.check_keys(d, source, key, _KINECT_REQUIRED, _KINECT_OPTIONAL + tuple(extra_keys))
    ir = camera_from_dict(d["ir"], source, yc.join(key, "ir"))
    rgb = camera_from_dict(d["rgb"], source, yc.join(key, "rgb"))
    T_rgb_ir = transform_from_dict(d["T_rgb_ir"], source, yc.join(key, "T_rgb_ir"))
    if "depth" in d:
        depth = depth_from_dict(d["depth"], source, yc.join(key, "depth"), default_focal_px=ir.fx)
    else:
        try:
            depth = DepthModel(focal_px=ir.fx)
        except ModelError as e:
            raise yc.err(source, yc.join(key, "depth"), f"the default depth model does not fit: {e}") from e
    try:
        return KinectModel(ir=ir, rgb=rgb, T_rgb_ir=T_rgb_ir, depth=depth)
    except ModelError as e:
        raise yc.err(source, key, str(e)) from e


def kinect_from_dict(d, source: str = "<dict>", key: str = "kinect") -> KinectModel:
    """Read a Kinect written by :func:`kinect_to_dict`; ``depth`` may be omitted.

    Raises
    ------
    RigFileError
        Anything malformed, with ``key`` prefixed to the key path.
    """
    d = yc.mapping(d, source, key, "a Kinect: ir, rgb, T_rgb_ir, depth")
    return _kinect_from_mapping(d, source, key)


# --- pose uncertainty -----------------------------------------------------------------------

def pose_covariance_to_dict(C: np.ndarray) -> dict:
    """A pose covariance (6, 6) as ``{order, units, matrix}``, floats with ``repr`` precision."""
    C = np.asarray(C, dtype=np.float64)
    return {"order": list(_COVARIANCE_ORDER), "units": list(_COVARIANCE_UNITS),
            "matrix": [yc.floats(row) for row in C]}


def pose_sigma_to_dict(sensor: RigSensor) -> dict | None:
    """``{rotation_deg, translation_mm}``: the sensor's 1σ per axis, or None without a covariance."""
    sigma = sensor.pose_sigma()
    if sigma is None:
        return None
    return {"rotation_deg": yc.floats(sigma[0]), "translation_mm": yc.floats(sigma[1])}


def _exact_list(v, expected: list, source: str, key: str, what: str) -> None:
    if isinstance(v, (list, tuple)) and list(v) == expected and all(isinstance(x, str) for x in v):
        return
    found = f"{list(v)}" if isinstance(v, (list, tuple)) else yc.describe(v)
    raise yc.err(source, key, f"expected exactly [{', '.join(expected)}] ({what}), found {found}")


def pose_covariance_from_dict(d, source: str = "<dict>", key: str = "T_ref_sensor_covariance") -> np.ndarray:
    """Read a covariance written by :func:`pose_covariance_to_dict` → (6, 6) float64.

    Raises
    ------
    RigFileError
        Wrong keys, ``order`` or ``units`` other than exactly the lists written, a matrix that is
        not 6 rows of 6 finite numbers, not symmetric or not positive semi-definite. The message
        names ``source`` and ``key``.
    """
    d = yc.mapping(d, source, key, f"a pose covariance: order [{', '.join(_COVARIANCE_ORDER)}], "
                                   f"units [{', '.join(_COVARIANCE_UNITS)}], matrix of 6 rows of 6 numbers")
    yc.check_keys(d, source, key, _COVARIANCE_KEYS)
    _exact_list(d["order"], _COVARIANCE_ORDER, source, yc.join(key, "order"),
                "rotation vector, then translation")
    _exact_list(d["units"], _COVARIANCE_UNITS, source, yc.join(key, "units"),
                "radians for rotation, metres for translation")
    mkey = yc.join(key, "matrix")
    rows = d["matrix"]
    if isinstance(rows, np.ndarray):
        rows = rows.tolist()
    if not isinstance(rows, (list, tuple)) or len(rows) != 6:
        raise yc.err(source, mkey, f"expected 6 rows of 6 numbers, found {yc.describe(rows)}")
    C = np.array([yc.numbers(r, 6, source, f"{mkey}[{i}]") for i, r in enumerate(rows)], dtype=np.float64)
    problem = pose_covariance_problem(C)
    if problem is not None:
        raise yc.err(source, mkey, problem)
    return C


def _check_sigma(d, C: np.ndarray, source: str, key: str, ckey: str) -> None:
    """``T_ref_sensor_sigma`` must say what the covariance says."""
    d = yc.mapping(d, source, key, "1σ per axis: {rotation_deg: [x, y, z], translation_mm: [x, y, z]}")
    yc.check_keys(d, source, key, _SIGMA_KEYS)
    sigma = np.sqrt(np.clip(np.diag(C), 0.0, None))
    expected = {"rotation_deg": np.degrees(sigma[:3]), "translation_mm": sigma[3:] * 1000.0}
    for k, unit in (("rotation_deg", "deg"), ("translation_mm", "mm")):
        skey = yc.join(key, k)
        found = np.array(yc.numbers(d[k], 3, source, skey))
        want = expected[k]
        off = np.abs(found - want) > SIGMA_ATOL + SIGMA_RTOL * np.abs(want)
        if off.any():
            i = int(np.argmax(off))
            raise yc.err(source, skey, f"disagrees with {ckey}: sqrt of the covariance's diagonal gives "
                                       f"{want.tolist()} {unit}, found {found.tolist()} {unit} (axis {i}: "
                                       f"{float(want[i])!r} vs {float(found[i])!r}, tolerance {SIGMA_RTOL:g} relative "
                                       f"+ "
                                       f"{SIGMA_ATOL:g}); the covariance is what is read: edit it and "
                                       f"rewrite the sigma from it, or delete the sigma")


# --- rigs -----------------------------------------------------------------------------------

def rig_to_dict(rig: Rig, transform_form: str = "matrix") -> dict:
    """A :class:`Rig` as a YAML-ready mapping (schema version 1, sensors in rig order)."""
    sensors = {}
    for s in rig.sensors:
        entry = {"serial": s.serial, "T_ref_sensor": transform_to_dict(s.T_ref_sensor, transform_form)}
        if s.pose_covariance is not None:
            entry["T_ref_sensor_sigma"] = pose_sigma_to_dict(s)
            entry["T_ref_sensor_covariance"] = pose_covariance_to_dict(s.pose_covariance)
        entry.update(kinect_to_dict(s.kinect, transform_form))
        sensors[s.name] = entry
    return {
        "kinectnet_rig": SCHEMA_VERSION,
        "name": rig.name,
        "reference": rig.reference,
        "T_world_ref": transform_to_dict(rig.T_world_ref, transform_form),
        "sensors": sensors,
    }


def rig_from_dict(d, source: str = "<dict>") -> Rig:
    """Build a :class:`Rig` from a mapping in the rig-file schema.

    Parameters
    ----------
    d : dict
        As :func:`yaml.safe_load` returns it for a rig file.
    source : str
        Names the origin (file path) in error messages.

    Raises
    ------
    RigFileError
        Anything malformed; the message names ``source``, the key path, what was expected and
        what was found.
    """
    if d is None:
        raise yc.err(source, "", "expected a mapping with 'kinectnet_rig: 1', found an empty document")
    d = yc.mapping(d, source, "", "a rig file with 'kinectnet_rig: 1'")
    if "kinectnet_rig" not in d:
        raise yc.err(source, "kinectnet_rig", f"required key is missing: expected 'kinectnet_rig: "
                                            f"{SCHEMA_VERSION}' (the schema version); is this a rig file?")
    version = d["kinectnet_rig"]
    if isinstance(version, bool) or not isinstance(version, numbers.Integral):
        raise yc.err(source, "kinectnet_rig", f"expected the integer schema version {SCHEMA_VERSION}, "
                                            f"found {yc.describe(version)}")
    if version != SCHEMA_VERSION:
        raise yc.err(source, "kinectnet_rig", f"expected schema version {SCHEMA_VERSION} (the only "
                                            f"one this reader knows), found {version}")
    yc.check_keys(d, source, "", _RIG_REQUIRED, _RIG_OPTIONAL)

    name = d.get("name", "rig")
    if not isinstance(name, str):
        raise yc.err(source, "name", f"expected a string, found {yc.describe(name)}")
    sensors_d = yc.mapping(d["sensors"], source, "sensors", "sensor name -> sensor")
    if not sensors_d:
        raise yc.err(source, "sensors", "expected at least one sensor, found an empty mapping")
    for sname in sensors_d:
        if not isinstance(sname, str) or not sname:
            raise yc.err(source, "sensors", f"expected sensor names to be non-empty strings, found "
                                          f"{yc.describe(sname)} (quote names YAML reads as "
                                          f"numbers or booleans)")
    reference = d["reference"]
    if not isinstance(reference, str):
        raise yc.err(source, "reference", f"expected the name of a sensor (a string), found "
                                        f"{yc.describe(reference)}")
    if reference not in sensors_d:
        raise yc.err(source, "reference", f"expected one of the sensors {list(sensors_d)}, "
                                        f"found {reference!r}")
    T_world_ref = (transform_from_dict(d["T_world_ref"], source, "T_world_ref")
                   if "T_world_ref" in d else np.eye(4))

    sensors = []
    for sname, sd in sensors_d.items():
        key = f"sensors.{sname}"
        sd = yc.mapping(sd, source, key, "a sensor: serial, T_ref_sensor, ir, rgb, T_rgb_ir, depth")
        kinect = _kinect_from_mapping(sd, source, key, _SENSOR_EXTRA)
        serial = yc.optional_string(sd.get("serial"), source, yc.join(key, "serial"))
        tkey = yc.join(key, "T_ref_sensor")
        if "T_ref_sensor" in sd:
            T_ref_sensor = transform_from_dict(sd["T_ref_sensor"], source, tkey)
        elif sname == reference:
            T_ref_sensor = np.eye(4)
        else:
            raise yc.err(source, tkey, f"required key is missing (only the reference sensor "
                                     f"{reference!r} may omit it)")
        if sname == reference and np.abs(T_ref_sensor - np.eye(4)).max() > 1e-9:
            raise yc.err(source, tkey, f"expected the identity for the reference sensor {reference!r} "
                                     f"(or omit the key), found translation "
                                     f"{T_ref_sensor[:3, 3].tolist()} m and rotation "
                                     f"{T_ref_sensor[:3, :3].tolist()}")
        ckey, skey = yc.join(key, "T_ref_sensor_covariance"), yc.join(key, "T_ref_sensor_sigma")
        covariance = None
        if "T_ref_sensor_covariance" in sd:
            covariance = pose_covariance_from_dict(sd["T_ref_sensor_covariance"], source, ckey)
            if sname == reference and np.any(covariance != 0):
                raise yc.err(source, ckey, f"expected zeros for the reference sensor {reference!r} (its "
                                         f"pose defines the rig's frame; or omit the key), found a largest "
                                         f"|entry| of {np.abs(covariance).max():.6g}")
        if "T_ref_sensor_sigma" in sd:
            if covariance is None:
                raise yc.err(source, skey, f"given without {ckey}: the sigma is a readable summary "
                                         f"of the covariance, which is what is read; give the covariance "
                                         f"or delete the sigma")
            _check_sigma(sd["T_ref_sensor_sigma"], covariance, source, skey, ckey)
        try:
            sensors.append(RigSensor(name=sname, kinect=kinect, T_ref_sensor=T_ref_sensor, serial=serial,
                                     pose_covariance=covariance))
        except ModelError as e:
            raise yc.err(source, key, str(e)) from e
    try:
        return Rig(sensors=tuple(sensors), reference=reference, T_world_ref=T_world_ref, name=name)
    except ModelError as e:
        raise yc.err(source, "", str(e)) from e


# --- files ----------------------------------------------------------------------------------

def load_rig(path) -> Rig:
    """Read a rig file (schema in ``docs/rig-yaml.md``).

    Raises
    ------
    RigFileError
        The file is missing or unreadable, not UTF-8, not YAML (the message gives the line), or
        does not follow the schema (the message gives the key path).
    """
    path = Path(path)
    source = str(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError as e:
        raise RigFileError(f"{source}: no such rig file") from e
    except IsADirectoryError as e:
        raise RigFileError(f"{source}: is a folder, expected a rig file") from e
    except OSError as e:
        raise RigFileError(f"{source}: cannot read the rig file ({e.strerror or e})") from e
    data, _ = yc.parse_yaml_bytes(raw, source)
    return rig_from_dict(data, source)


def save_rig(rig: Rig, path, transform_form: str = "matrix") -> Path:
    """Write ``rig`` to ``path`` atomically, creating the folder if needed.

    Floats are written with ``repr`` precision; with ``transform_form="matrix"`` (the default)
    :func:`load_rig` gives back bit-identical values. A sensor with a ``pose_covariance`` gets
    ``T_ref_sensor_sigma`` and ``T_ref_sensor_covariance`` (exact in either form).

    Raises
    ------
    OutputError
        The folder cannot be created or written; an existing file is then left untouched.
    """
    path = Path(path)
    ensure_writable_dir(path.parent)
    text = ("# kinectnet rig file, schema version 1: see docs/rig-yaml.md\n"
            + yaml.safe_dump(rig_to_dict(rig, transform_form), sort_keys=False,
                             default_flow_style=None, allow_unicode=True, width=120))
    return atomic_write_text(path, text)
