"""Calibration files: a Kinect calibration YAML, and per camera a ROS camera_info YAML and an
OpenCV FileStorage YAML (DESIGN.md, Files).

Kinect calibration YAML (schema version 1)::

    # kinectnet Kinect calibration, schema version 1
    kinectnet_kinect_calibration: 1   # schema version, required
    name: K2                          # optional string or null: the sensor's name
    serial: null                      # optional string or null: the device serial
    kinect:                           # required: the whole Kinect model, as in a rig file
      ir:  {width: 640, height: 480, fx_px: ..., fy_px: ..., cx_px: ..., cy_px: ...,
            distortion_k1_k2_p1_p2_k3: [...]}
      rgb: {...same keys as ir...}
      T_rgb_ir: {matrix: 4 rows of 4 numbers}    # or {translation_m, quaternion_wxyz}
      depth: {focal_px: ..., baseline_m: ..., doff: ..., reference_distance_m: ...,
              min_range_m: ..., max_range_m: ..., offset_px: [5.0, 4.0]}
    extra: {...}                      # optional free-form mapping: RMS errors, standard
                                      # deviations, the views used, ...

``kinect`` follows the rig-file rules of ``docs/rig-yaml.md`` (it is read with
:func:`calib.rig_yaml.kinect_from_dict`). Floats are written with ``repr`` precision and
``T_rgb_ir`` in matrix form, so loading what was saved gives back bit-identical float64 values;
``extra`` round-trips too, except that tuples and numpy arrays come back as lists.

ROS camera_info YAML: the layout of ``camera_calibration_parsers`` (``parse_yml.cpp``), the files
``camera_info_manager`` and the ROS ``camera_calibration`` tool write::

    image_width: 640
    image_height: 480
    camera_name: K2_ir
    camera_matrix: {rows: 3, cols: 3, data: [fx, 0, cx, 0, fy, cy, 0, 0, 1]}
    distortion_model: plumb_bob
    distortion_coefficients: {rows: 1, cols: 5, data: [k1, k2, p1, p2, k3]}
    rectification_matrix: {rows: 3, cols: 3, data: identity}
    projection_matrix: {rows: 3, cols: 4, data: K with a zero 4th column}

(each matrix written as a block mapping with its ``data`` on one line, as ROS writes it). On
loading, as ROS does, ``camera_name`` may be missing ("unknown") and so may ``distortion_model``
(plumb_bob). ``rectification_matrix`` and ``projection_matrix`` describe rectification (a
stereo pair); the raw camera's model is K and D alone, so they are checked for shape and numbers
and otherwise not used.

OpenCV FileStorage YAML: ``image_width``, ``image_height`` (integers), ``camera_matrix`` (3×3)
and ``distortion_coefficients`` (1×5) as ``!!opencv-matrix`` nodes, written by
:class:`cv2.FileStorage` (17 significant digits: exact). Loading ignores other keys, so the
output of OpenCV's calibration sample loads too.

Distortion on loading: 5 coefficients (k1 k2 p1 p2 k3); 4 (k3 = 0); or 8, 12 or 14 (OpenCV's
rational / thin-prism / tilted models, ROS ``rational_polynomial``) when those beyond the fifth
are zero — :class:`CameraModel` has no place for them.

Every write is atomic (:mod:`calib.atomic`): an interrupted save leaves an existing file intact.
Every missing or malformed file raises :class:`calib.errors.CalibrationFileError` (a
:class:`RigFileError`) naming the file, the key, what was expected and what was found.
"""
from __future__ import annotations

import numbers
import re
from pathlib import Path

import cv2
import numpy as np
import yaml

from calib.atomic import atomic_write_text, ensure_writable_dir
from calib.camera import CameraModel
from calib.errors import ArgumentError, ArgumentTypeError, CalibrationFileError, ModelError
from calib.kinect import KinectModel
# The rig-file checks (calib.yaml_checks) give the same key paths and wording as rig files.
from calib import yaml_checks as yc
from calib.rig_yaml import kinect_from_dict, kinect_to_dict

__all__ = [
    "KINECT_SCHEMA_VERSION", "ROS_KEYS",
    "save_kinect_calibration", "load_kinect_calibration",
    "save_ros_camera_info", "load_ros_camera_info",
    "save_opencv_camera", "load_opencv_camera",
    "save_kinect_calibration_set",
]

KINECT_SCHEMA_VERSION = 1
_KINECT_REQUIRED = ("kinectnet_kinect_calibration", "kinect")
_KINECT_OPTIONAL = ("name", "serial", "extra")

#: Top-level keys of a ROS camera_info YAML, in the order ROS writes them.
ROS_KEYS = ("image_width", "image_height", "camera_name", "camera_matrix", "distortion_model",
            "distortion_coefficients", "rectification_matrix", "projection_matrix")
_ROS_REQUIRED = ("image_width", "image_height", "camera_matrix", "distortion_coefficients")
_ROS_MATRIX_KEYS = ("rows", "cols", "data")
#: Distortion models a ROS file may name; the rational one only with k4 = k5 = k6 = 0.
_ROS_DISTORTION_MODELS = ("plumb_bob", "rational_polynomial")
_OPENCV_KEYS = ("image_width", "image_height", "camera_matrix", "distortion_coefficients")
#: OpenCV's distortion vector lengths; beyond the fifth the coefficients must be zero.
_DIST_LENGTHS = (4, 5, 8, 12, 14)
_CV_NODE_NAMES = {cv2.FileNode_NONE: "nothing", cv2.FileNode_INT: "an integer",
                  cv2.FileNode_REAL: "a real number", cv2.FileNode_STR: "a string",
                  cv2.FileNode_SEQ: "a sequence", cv2.FileNode_MAP: "a mapping"}


# --- shared -----------------------------------------------------------------------------------

_as_calibration_error = yc.raising(CalibrationFileError)


def _cerr(source: str, key: str, message: str) -> CalibrationFileError:
    return CalibrationFileError(str(yc.err(source, key, message)))


def _check_path(path: Path, what: str) -> None:
    if not path.exists():
        raise CalibrationFileError(f"{path}: no such {what} file")
    if path.is_dir():
        raise CalibrationFileError(f"{path}: is a folder, expected a {what} file")


def _read_yaml(path: Path, what: str):
    """Text → (data, text) with the rig loader's checks: UTF-8, YAML syntax (with the line),
    no duplicate keys."""
    source = str(path)
    _check_path(path, what)
    try:
        raw = path.read_bytes()
    except OSError as e:
        raise CalibrationFileError(f"{source}: cannot read the {what} file ({e.strerror or e})") from e
    data, text = yc.parse_yaml_bytes(raw, source, CalibrationFileError)
    if data is None:
        raise _cerr(source, "", f"expected a {what} mapping, found an empty document")
    return data, text


def _dump(data: dict) -> str:
    # repr precision (PyYAML writes repr(float)); wide lines keep each matrix's data on one line.
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=None, allow_unicode=True,
                          width=4096)


def _dist5(values: list[float], source: str, key: str) -> list[float]:
    """OpenCV / ROS distortion of any supported length → (k1, k2, p1, p2, k3)."""
    n = len(values)
    if n not in _DIST_LENGTHS:
        raise _cerr(source, key, f"expected {' or '.join(map(str, _DIST_LENGTHS))} distortion "
                                 f"coefficients (k1 k2 p1 p2 [k3 ...]), found {n}")
    if n == 4:
        return list(values) + [0.0]
    if any(v != 0.0 for v in values[5:]):
        raise _cerr(source, key, f"expected the coefficients after the fifth (k4 ... of OpenCV's "
                                 f"rational / thin-prism / tilted models) to be zero: this camera "
                                 f"model has only k1 k2 p1 p2 k3; found {list(values[5:])}")
    return list(values[:5])


def _camera_from_K(K: np.ndarray, width: int, height: int, dist, source: str, key: str) -> CameraModel:
    """A camera from a 3×3 K that must have the pinhole form [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]."""
    off = [(0, 1, 0.0), (1, 0, 0.0), (2, 0, 0.0), (2, 1, 0.0), (2, 2, 1.0)]
    for r, c, want in off:
        if K[r, c] != want:
            what = "zero skew" if (r, c) == (0, 1) else f"K[{r}][{c}] = {want:g}"
            raise _cerr(source, key, f"expected a camera matrix [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] "
                                     f"({what}), found {K.tolist()}")
    try:
        return CameraModel(width, height, K[0, 0], K[1, 1], K[0, 2], K[1, 2], dist)
    except ModelError as e:
        raise _cerr(source, key, str(e)) from e


def _check_camera(camera, what: str) -> CameraModel:
    if not isinstance(camera, CameraModel):
        raise ArgumentTypeError(f"{what} needs a CameraModel, got {type(camera).__name__}")
    return camera


def _check_optional_str(v, what: str) -> str | None:
    if v is not None and not isinstance(v, str):
        raise ArgumentTypeError(f"{what} must be a string or None, got {type(v).__name__}")
    return v


def _plain(v, key: str):
    """``extra`` as plain YAML-safe Python (numpy arrays → lists, numpy scalars → numbers)."""
    if isinstance(v, np.ndarray):
        v = v.tolist()
    elif isinstance(v, np.generic):
        v = v.item()
    if v is None or isinstance(v, (bool, str)):
        return v
    if isinstance(v, numbers.Integral):
        return int(v)
    if isinstance(v, numbers.Real):
        return float(v)
    if isinstance(v, dict):
        out = {}
        for k, x in v.items():
            if not isinstance(k, str):
                raise ArgumentTypeError(f"extra: keys must be strings, found {k!r} in {key or 'extra'}")
            out[k] = _plain(x, yc.join(key, k))
        return out
    if isinstance(v, (list, tuple)):
        return [_plain(x, f"{key}[{i}]") for i, x in enumerate(v)]
    raise ArgumentTypeError(f"extra.{key}: expected numbers, strings, booleans, None, lists, numpy arrays "
                            f"or mappings, found a {type(v).__name__}")


# --- Kinect calibration YAML ------------------------------------------------------------------

def _kinect_text(kinect: KinectModel, name, serial, extra) -> str:
    if not isinstance(kinect, KinectModel):
        raise ArgumentTypeError(f"save_kinect_calibration needs a KinectModel, got {type(kinect).__name__}")
    data = {
        "kinectnet_kinect_calibration": KINECT_SCHEMA_VERSION,
        "name": _check_optional_str(name, "name"),
        "serial": _check_optional_str(serial, "serial"),
        "kinect": kinect_to_dict(kinect, "matrix"),
    }
    if extra is not None:
        if not isinstance(extra, dict):
            raise ArgumentTypeError(f"extra must be a mapping, got {type(extra).__name__}")
        data["extra"] = _plain(extra, "")
    return (f"# kinectnet Kinect calibration, schema version {KINECT_SCHEMA_VERSION}: "
            f"see calib/calibration_files.py\n" + _dump(data))


def save_kinect_calibration(path, kinect: KinectModel, *, name: str | None = None,
                            serial: str | None = None, extra: dict | None = None) -> Path:
    """Write a Kinect calibration YAML atomically, creating the folder if needed.

    Parameters
    ----------
    path : str or os.PathLike
        The file to write.
    kinect : KinectModel
        The whole model: IR and RGB cameras with distortion, T_rgb_ir, depth model and offset.
    name, serial : str or None
        The sensor's name and device serial.
    extra : dict or None
        Free-form report (RMS errors, per-parameter standard deviations, the views used):
        string keys; numbers, strings, booleans, None, lists, numpy arrays, nested mappings.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ArgumentTypeError
        (a ``TypeError``) ``kinect`` is not a KinectModel, or ``name`` / ``serial`` / ``extra`` have wrong types.
    OutputError
        The folder cannot be created or written; an existing file is then left untouched.
    """
    path = Path(path)
    text = _kinect_text(kinect, name, serial, extra)
    ensure_writable_dir(path.parent)
    return atomic_write_text(path, text)


@_as_calibration_error
def load_kinect_calibration(path) -> tuple[KinectModel, dict]:
    """Read a Kinect calibration YAML written by :func:`save_kinect_calibration`.

    Returns
    -------
    kinect : KinectModel
    meta : dict
        ``{"name": str or None, "serial": str or None, "extra": dict}`` (``extra`` is ``{}``
        when the file has none).

    Raises
    ------
    CalibrationFileError
        Missing or unreadable file, bad YAML (with the line), or anything off the schema (with
        the key path, e.g. ``kinect.ir.fx_px``).
    """
    path = Path(path)
    source = str(path)
    data, _ = _read_yaml(path, "Kinect calibration")
    data = yc.mapping(data, source, "", "a Kinect calibration with 'kinectnet_kinect_calibration: 1'")
    if "kinectnet_kinect_calibration" not in data:
        hint = " is this a Kinect calibration file?"
        if "kinectnet_rig" in data:
            hint = " this is a rig file (kinectnet_rig): read it with calib.rig_yaml.load_rig"
        elif "camera_matrix" in data:
            hint = " this looks like a ROS camera_info file: read it with load_ros_camera_info"
        raise _cerr(source, "kinectnet_kinect_calibration",
                    f"required key is missing: expected 'kinectnet_kinect_calibration: "
                    f"{KINECT_SCHEMA_VERSION}' (the schema version);{hint}")
    version = data["kinectnet_kinect_calibration"]
    if isinstance(version, bool) or not isinstance(version, numbers.Integral):
        raise _cerr(source, "kinectnet_kinect_calibration",
                    f"expected the integer schema version {KINECT_SCHEMA_VERSION}, found {yc.describe(version)}")
    if version != KINECT_SCHEMA_VERSION:
        raise _cerr(source, "kinectnet_kinect_calibration",
                    f"expected schema version {KINECT_SCHEMA_VERSION} (the only one this reader "
                    f"knows), found {version}")
    yc.check_keys(data, source, "", _KINECT_REQUIRED, _KINECT_OPTIONAL)
    kinect = kinect_from_dict(data["kinect"], source, "kinect")
    extra = data.get("extra")
    if extra is None:
        extra = {}
    extra = yc.mapping(extra, source, "extra", "free-form report")
    meta = {"name": yc.optional_string(data.get("name"), source, "name"),
            "serial": yc.optional_string(data.get("serial"), source, "serial"),
            "extra": extra}
    return kinect, meta


# --- ROS camera_info YAML ---------------------------------------------------------------------

def _ros_matrix(rows: int, cols: int, values) -> dict:
    return {"rows": rows, "cols": cols, "data": [float(x) for x in np.asarray(values, np.float64).ravel()]}


def _ros_text(camera: CameraModel, camera_name: str) -> str:
    _check_camera(camera, "save_ros_camera_info")
    if not isinstance(camera_name, str) or not camera_name:
        raise ArgumentTypeError(f"camera_name must be a non-empty string, got {camera_name!r}")
    K = camera.K
    P = np.hstack([K, np.zeros((3, 1))])
    data = {
        "image_width": camera.width,
        "image_height": camera.height,
        "camera_name": camera_name,
        "camera_matrix": _ros_matrix(3, 3, K),
        "distortion_model": "plumb_bob",
        "distortion_coefficients": _ros_matrix(1, 5, camera.dist),
        "rectification_matrix": _ros_matrix(3, 3, np.eye(3)),
        "projection_matrix": _ros_matrix(3, 4, P),
    }
    # a comment line to ROS's parsers; to kinectnet, the mark of a file it wrote (calib.output_policy)
    return "# kinectnet camera_info (ROS camera_calibration_parsers format)\n" + _dump(data)


def save_ros_camera_info(path, camera: CameraModel, camera_name: str) -> Path:
    """Write one camera as a ROS camera_info YAML, atomically (folder created if needed).

    The layout is ROS's (``camera_calibration_parsers``): image size, ``camera_name``, K,
    ``distortion_model: plumb_bob``, D (1×5), R = identity, P = [K | 0]. Floats with ``repr``
    precision: :func:`load_ros_camera_info` gives back the same numbers bit for bit.

    Parameters
    ----------
    path : str or os.PathLike
    camera : CameraModel
    camera_name : str
        Non-empty; ROS's camera_info_manager checks it against the driver's camera name.

    Raises
    ------
    ArgumentTypeError
        (a ``TypeError``) ``camera`` is not a CameraModel or ``camera_name`` is not a non-empty string.
    OutputError
        The file cannot be written; an existing file is then left untouched.
    """
    path = Path(path)
    text = _ros_text(camera, camera_name)
    ensure_writable_dir(path.parent)
    return atomic_write_text(path, text)


def _read_ros_matrix(d: dict, name: str, rows: int | None, cols: int | None, source: str) -> list[float]:
    """A ``{rows, cols, data}`` entry; ``rows`` / ``cols`` None: any (for D: one row or column)."""
    m = yc.mapping(d[name], source, name, "{rows, cols, data}")
    yc.check_keys(m, source, name, _ROS_MATRIX_KEYS)
    r = yc.integer(m["rows"], source, yc.join(name, "rows"))
    c = yc.integer(m["cols"], source, yc.join(name, "cols"))
    if rows is not None and (r, c) != (rows, cols):
        raise _cerr(source, name, f"expected rows: {rows}, cols: {cols}, found rows: {r}, cols: {c}")
    if rows is None and (min(r, c) < 0 or (r != 1 and c != 1 and r * c != 0)):
        raise _cerr(source, name, f"expected one row (rows: 1, cols: n), found rows: {r}, cols: {c}")
    return yc.numbers(m["data"], r * c, source, yc.join(name, "data"))


def _scalar_text(text: str, key: str) -> str | None:
    """The source text of a top-level scalar: ROS reads camera_name as text, so ``1234`` or
    ``yes`` are names, not numbers or booleans."""
    root = yc.compose(text)
    for k, v in root.value:
        if isinstance(k, yaml.ScalarNode) and k.value == key:
            return v.value if isinstance(v, yaml.ScalarNode) else None
    return None


@_as_calibration_error
def load_ros_camera_info(path) -> tuple[CameraModel, str]:
    """Read a ROS camera_info YAML (written by ROS tools or by :func:`save_ros_camera_info`).

    Returns
    -------
    camera : CameraModel
    camera_name : str
        ``"unknown"`` when the file has none, as ROS reads it.

    Raises
    ------
    CalibrationFileError
        Missing file, bad YAML, missing or unknown keys, matrices of the wrong shape, a K with
        skew, a distortion model other than plumb_bob (or rational_polynomial with k4..k6 = 0).
    """
    path = Path(path)
    source = str(path)
    data, text = _read_yaml(path, "ROS camera_info")
    data = yc.mapping(data, source, "", "a ROS camera_info with image_width, image_height, "
                                      "camera_matrix, distortion_coefficients, ...")
    if "kinectnet_kinect_calibration" in data:
        raise _cerr(source, "", "expected a ROS camera_info file, found a Kinect calibration file "
                                "(kinectnet_kinect_calibration): read it with load_kinect_calibration")
    yc.check_keys(data, source, "", _ROS_REQUIRED, tuple(k for k in ROS_KEYS if k not in _ROS_REQUIRED))
    width = yc.integer(data["image_width"], source, "image_width")
    height = yc.integer(data["image_height"], source, "image_height")

    if "camera_name" in data:
        camera_name = _scalar_text(text, "camera_name")
        if not camera_name:
            raise _cerr(source, "camera_name", f"expected a camera name (text), found "
                                               f"{yc.describe(data['camera_name'])}")
    else:
        camera_name = "unknown"

    model = data.get("distortion_model", "plumb_bob")
    if model not in _ROS_DISTORTION_MODELS:
        raise _cerr(source, "distortion_model", f"expected one of {', '.join(_ROS_DISTORTION_MODELS)} "
                                                f"(OpenCV's k1 k2 p1 p2 k3 model), found {yc.describe(model)}")
    K = np.array(_read_ros_matrix(data, "camera_matrix", 3, 3, source)).reshape(3, 3)
    D = _read_ros_matrix(data, "distortion_coefficients", None, None, source)
    if model == "rational_polynomial" and len(D) != 8:
        raise _cerr(source, "distortion_coefficients",
                    f"expected 8 coefficients for distortion_model rational_polynomial, found {len(D)}")
    dist = _dist5(D, source, "distortion_coefficients.data")
    for name, shape in (("rectification_matrix", (3, 3)), ("projection_matrix", (3, 4))):
        if name in data:
            _read_ros_matrix(data, name, *shape, source)
    camera = _camera_from_K(K, width, height, dist, source, "camera_matrix")
    return camera, camera_name


# --- OpenCV FileStorage YAML ------------------------------------------------------------------

def _opencv_text(camera: CameraModel) -> str:
    _check_camera(camera, "save_opencv_camera")
    fs = cv2.FileStorage("camera.yml", cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_MEMORY
                         | cv2.FILE_STORAGE_FORMAT_YAML)
    fs.write("image_width", int(camera.width))
    fs.write("image_height", int(camera.height))
    fs.write("camera_matrix", camera.K)
    fs.write("distortion_coefficients", camera.dist.reshape(1, 5).copy())
    return fs.releaseAndGetString()


def save_opencv_camera(path, camera: CameraModel) -> Path:
    """Write one camera as an OpenCV FileStorage YAML, atomically (folder created if needed).

    Keys ``image_width``, ``image_height``, ``camera_matrix`` (3×3), ``distortion_coefficients``
    (1×5); read it with ``cv2.FileStorage(path, cv2.FILE_STORAGE_READ)``. :class:`cv2.FileStorage`
    renders the text in memory and :func:`calib.atomic.atomic_write_text` puts it in place
    (temporary file, fsync, ``os.replace``). 17 significant digits: exact round trip.

    Raises
    ------
    ArgumentTypeError
        (a ``TypeError``) ``camera`` is not a CameraModel.
    OutputError
        The file cannot be written; an existing file is then left untouched.
    """
    path = Path(path)
    text = _opencv_text(camera)
    ensure_writable_dir(path.parent)
    return atomic_write_text(path, text)


def _cv_reason(e: BaseException) -> str:
    # A parse error reaches Python as SystemError with the cv2.error as its cause.
    cause = e if isinstance(e, cv2.error) else (e.__cause__ or e)
    lines = [ln for ln in str(cause).strip().splitlines() if ln.strip()]
    text = lines[-1] if lines else type(cause).__name__
    # "OpenCV(5.1.0) .../persistence_yml.cpp:684: error: (-212:Parsing error) parseValue in
    # function '/x.yml(7): Missing , between the elements'" → "line 7: Missing , ..."
    m = re.search(r"in function '.*\((\d+)\): (.*)'$", text)
    if m:
        return f"line {m.group(1)}: {m.group(2)}"
    m = re.search(r"error: \(-?\d+:([^)]*)\) (.*)$", text)
    return f"{m.group(1)}: {m.group(2)}" if m else text


def _cv_matrix(fs, key: str, source: str, hint: str = "") -> np.ndarray:
    node = fs.getNode(key)
    if node.empty() or node.isNone():
        raise _cerr(source, key, f"required key is missing (expected keys: {', '.join(_OPENCV_KEYS)}; "
                                 f"found {', '.join(fs.root().keys()) or 'none'})")
    want = "an !!opencv-matrix (rows, cols, dt, data)"
    if not node.isMap() or not {"rows", "cols", "dt", "data"} <= set(node.keys()):
        found = _CV_NODE_NAMES.get(node.type() & cv2.FileNode_TYPE_MASK, "something else")
        if node.isMap():
            found = f"a mapping with keys {list(node.keys())}"
        raise _cerr(source, key, f"expected {want}, found {found}{hint}")
    rows, cols, data = node.getNode("rows"), node.getNode("cols"), node.getNode("data")
    if not (rows.isInt() and cols.isInt() and data.isSeq()):
        raise _cerr(source, key, f"expected {want} with integer rows and cols and a data sequence")
    n = int(rows.real()) * int(cols.real())
    if data.size() != n:
        raise _cerr(source, yc.join(key, "data"), f"expected rows × cols = {n} numbers, found {data.size()}")
    try:
        m = node.mat()
    except cv2.error as e:
        raise _cerr(source, key, f"expected {want}, found a malformed one: {_cv_reason(e)}") from e
    if m is None:
        raise _cerr(source, key, f"expected {want}, found one OpenCV cannot read")
    m = np.asarray(m, dtype=np.float64)
    if not np.all(np.isfinite(m)):
        raise _cerr(source, key, f"expected finite numbers, found {m.tolist()}")
    return m


def _cv_int(fs, key: str, source: str) -> int:
    node = fs.getNode(key)
    if node.empty() or node.isNone():
        raise _cerr(source, key, f"required key is missing (expected keys: {', '.join(_OPENCV_KEYS)}; "
                                 f"found {', '.join(fs.root().keys()) or 'none'})")
    if not node.isInt():
        found = _CV_NODE_NAMES.get(node.type() & cv2.FileNode_TYPE_MASK, "something else")
        if node.isReal():
            found = f"the real number {node.real()!r}"
        elif node.isString():
            found = f"the string {node.string()!r}"
        raise _cerr(source, key, f"expected an integer, found {found}")
    return int(node.real())


@_as_calibration_error
def load_opencv_camera(path) -> CameraModel:
    """Read an OpenCV FileStorage camera file (from :func:`save_opencv_camera`, or OpenCV's
    calibration sample: other keys are ignored).

    Raises
    ------
    CalibrationFileError
        Missing file, not FileStorage syntax, a missing key, an integer that is not one, a
        matrix of the wrong shape, a K with skew, unsupported distortion.
    """
    path = Path(path)
    source = str(path)
    _check_path(path, "OpenCV FileStorage")
    try:
        empty = path.stat().st_size == 0
    except OSError as e:
        raise CalibrationFileError(f"{source}: cannot read the OpenCV FileStorage file "
                                   f"({e.strerror or e})") from e
    if empty:
        raise CalibrationFileError(f"{source}: not a valid OpenCV FileStorage file: the file is empty")
    try:
        fs = cv2.FileStorage(source, cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError) as e:
        raise CalibrationFileError(f"{source}: not a valid OpenCV FileStorage file: {_cv_reason(e)}") from e
    try:
        if not fs.isOpened():
            raise CalibrationFileError(f"{source}: cannot open it as an OpenCV FileStorage file")
        width = _cv_int(fs, "image_width", source)
        height = _cv_int(fs, "image_height", source)
        ros_hint = (" (a plain mapping: is this a ROS camera_info file? read it with "
                    "load_ros_camera_info)")
        K = _cv_matrix(fs, "camera_matrix", source, ros_hint)
        if K.shape != (3, 3):
            raise _cerr(source, "camera_matrix", f"expected a 3×3 matrix, found shape {K.shape}")
        D = _cv_matrix(fs, "distortion_coefficients", source, ros_hint)
        if D.ndim != 2 or min(D.shape) != 1:
            raise _cerr(source, "distortion_coefficients",
                        f"expected one row or one column of coefficients, found shape {D.shape}")
        dist = _dist5(D.ravel().tolist(), source, "distortion_coefficients")
        return _camera_from_K(K, width, height, dist, source, "camera_matrix")
    finally:
        fs.release()


# --- a whole set ------------------------------------------------------------------------------

def save_kinect_calibration_set(folder, kinect: KinectModel, name: str, *, serial: str | None = None,
                                extra: dict | None = None) -> dict[str, Path]:
    """Write every calibration file of one Kinect into ``folder`` (created if needed).

    Files: ``<name>.yaml`` (Kinect calibration), ``<name>_ir.yaml`` / ``<name>_rgb.yaml`` (ROS
    camera_info, camera names ``<name>_ir`` / ``<name>_rgb``), ``<name>_ir_opencv.yml`` /
    ``<name>_rgb_opencv.yml`` (OpenCV FileStorage). All texts are rendered before anything is
    written, so bad input writes nothing; each file is written atomically, the Kinect
    calibration last.

    Returns
    -------
    dict
        ``{"kinect", "ir_ros", "rgb_ros", "ir_opencv", "rgb_opencv"}`` → Path.

    Raises
    ------
    ArgumentError
        (a ``ValueError``) ``name`` is not usable as a file name (empty, ``.``/``..``, contains a path separator).
    ArgumentTypeError, OutputError
        As for the single-file savers.
    """
    if not isinstance(name, str):
        raise ArgumentTypeError(f"name must be a string, got {type(name).__name__}")
    if not name or name in (".", "..") or any(c in name for c in "/\\\0") or name != name.strip():
        raise ArgumentError(f"name must be usable as a file name (no path separators, not empty, no "
                            f"surrounding spaces), found {name!r}")
    folder = Path(folder)
    kinect_text = _kinect_text(kinect, name, serial, extra)  # type-checks kinect first
    texts = {
        "ir_ros": (f"{name}_ir.yaml", _ros_text(kinect.ir, f"{name}_ir")),
        "rgb_ros": (f"{name}_rgb.yaml", _ros_text(kinect.rgb, f"{name}_rgb")),
        "ir_opencv": (f"{name}_ir_opencv.yml", _opencv_text(kinect.ir)),
        "rgb_opencv": (f"{name}_rgb_opencv.yml", _opencv_text(kinect.rgb)),
        "kinect": (f"{name}.yaml", kinect_text),
    }
    ensure_writable_dir(folder)
    return {k: atomic_write_text(folder / fname, text) for k, (fname, text) in texts.items()}
