"""The on-disk format of a folder of captures: rendered frames and real Kinect captures alike.

Layout (format version 1)::

    <out>/rig.yaml                     the rig (calib.rig_yaml); for renders, the truth
    <out>/frames.yaml                  the index: one entry per frame (below)
    <out>/<sensor>/<id>_ir.png         IR, 16-bit PNG holding 10-bit values (0..1023)
    <out>/<sensor>/<id>_depth_raw.png  raw depth, 16-bit PNG, 11-bit values as the sensor outputs
                                       them: with the (5, 4) px offset of paper Eq. 2, 2047 = no data
    <out>/<sensor>/<id>_rgb_bayer.png  colour as the sensor's Bayer mosaic, 8-bit, GRBG
    <out>/<sensor>/<id>_rgb.png        colour demosaiced, 8-bit, a normal RGB PNG
    <out>/<sensor>/<id>_z_true.npy     renders only: true z (float32, metres, along the IR
                                       optical axis) at each IR pixel centre, NaN = nothing hit

IR, depth and z images have the IR camera's size, colour images the colour camera's (both
640 × 480 on a Kinect v1); the sizes are checked against ``rig.yaml``.

``frames.yaml``::

    kinectnet_capture: 1          # format version
    rig: rig.yaml
    source: render                # or: kinect (a real device)
    scene: {kind: board, ...}     # free-form description of what was in front (optional)
    frames:
    - id: '00000'                 # unique in the folder; names the files
      sensor: K1                  # a sensor of rig.yaml
      view: 0                     # frames of one view share the scene pose (optional)
      seed: 1234                  # renders: the seed that reproduces the frame (else null)
      ir_projector: false         # the IR image was lit by the projector (null: no IR image)
      lamps: true                 # lamps were lit
      accel_counts: [0, 819, 0]   # the accelerometer with the frame (optional; 819 per g, IR axes)
      files: {ir: K1/00000_ir.png, rgb_bayer: K1/00000_rgb_bayer.png, ...}
      truth:                      # renders only
        T_world_ir: [[...], [...], [...], [0, 0, 0, 1]]    # 4 rows; maps IR-frame points to the world (m)
        T_world_rgb: [[...], ...]
        board:                    # when a checkerboard is in the scene
          squares: [9, 7]
          square_size_m: 0.036
          T_world_board: [[...], ...]
          corners_ir_px: [[u, v], ...]    # inner corners, OpenCV order, distortion included
          corners_rgb_px: [[u, v], ...]

Writing is all or nothing: :class:`CaptureWriter` fills a hidden sibling folder
``.<name>.partial-XXXX`` and renames it into place only when the run succeeds, so an interrupted
run never leaves a half-written folder and never damages an existing one (the life cycle is
:mod:`calib.output_folder`'s, shared with recordings). Reading
(:func:`read_capture_folder`) checks the index and every file's presence, size and type up front
(from the PNG and ``.npy`` headers, without decoding), and decodes arrays only when asked.
"""
from __future__ import annotations

import os
import re
import struct
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import cv2
import numpy as np

from calib.atomic import atomic_write_text
from calib import yaml_checks as yc
from calib.errors import OutputError
from calib.kinect import RAW_INVALID
from calib.rig import Rig
from calib.rig_yaml import load_rig, save_rig
from hardware.errors import CaptureFolderError
from calib.output_folder import PartialFolderWriter, os_reason as _reason
from calib.cpu_dispatch import serial_work_threads
from sim.renderer import IR_MAX  # the Kinect's IR stream is 10-bit

__all__ = [
    "FORMAT_VERSION", "INDEX_NAME", "RIG_NAME", "STREAMS", "StreamSpec",
    "BoardTruth", "FrameTruth", "CaptureFrame", "CaptureFolder", "CaptureWriter",
    "read_capture_folder",
]

FORMAT_VERSION = 1
INDEX_NAME = "frames.yaml"
RIG_NAME = "rig.yaml"


@dataclass(frozen=True)
class StreamSpec:
    """One kind of image in a capture folder.

    Parameters
    ----------
    name : str
        Key in a frame's ``files``.
    suffix : str
        File name after the frame id.
    camera : str
        ``ir`` or ``rgb``: whose image size the array has.
    dtype : numpy dtype
    channels : int
        1 (array (H, W)) or 3 (array (H, W, 3), R, G, B order).
    max_value : int or None
        Largest value allowed (checked on loading); None for float data.
    """

    name: str
    suffix: str
    camera: str
    dtype: type
    channels: int
    max_value: int | None

    def shape(self, rig: Rig, sensor: str) -> tuple[int, ...]:
        """The array shape this stream has for ``sensor`` of ``rig``."""
        cam = getattr(rig.kinect(sensor), self.camera)
        return (cam.height, cam.width) if self.channels == 1 else (cam.height, cam.width, self.channels)


STREAMS: dict[str, StreamSpec] = {s.name: s for s in (
    StreamSpec("ir", "_ir.png", "ir", np.uint16, 1, IR_MAX),
    StreamSpec("depth_raw", "_depth_raw.png", "ir", np.uint16, 1, RAW_INVALID),
    StreamSpec("rgb_bayer", "_rgb_bayer.png", "rgb", np.uint8, 1, 255),
    StreamSpec("rgb", "_rgb.png", "rgb", np.uint8, 3, 255),
    StreamSpec("z_true", "_z_true.npy", "ir", np.float32, 1, None),
)}

# Sensor names become folder names: keep them to characters every file system takes.
_SAFE_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]*")


# --- the index's types ------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class BoardTruth:
    """Where a checkerboard was, for one frame.

    Parameters
    ----------
    squares : (int, int)
        Squares along the board's x and y (9, 7 for the paper's board).
    square_size_m : float
    T_world_board : (4, 4) float64
        Maps board-frame points (origin at the first inner corner) to the world, metres.
    corners_ir_px, corners_rgb_px : (N, 2) float64
        The inner corners in the IR and colour images (OpenCV order, lens distortion included),
        N = (squares[0] − 1)·(squares[1] − 1).
    """

    squares: tuple[int, int]
    square_size_m: float
    T_world_board: np.ndarray
    corners_ir_px: np.ndarray
    corners_rgb_px: np.ndarray


@dataclass(frozen=True, eq=False)
class FrameTruth:
    """The exact poses a rendered frame was made with.

    Parameters
    ----------
    T_world_ir, T_world_rgb : (4, 4) float64
        Poses of the IR and colour cameras in the world (metres).
    board : BoardTruth or None
    """

    T_world_ir: np.ndarray
    T_world_rgb: np.ndarray
    board: BoardTruth | None = None


@dataclass(frozen=True, eq=False)
class CaptureFrame:
    """One entry of ``frames.yaml``.

    Attributes
    ----------
    id : str
    sensor : str
    files : dict of str → str
        Stream name (see :data:`STREAMS`) → file path relative to the folder.
    ir_projector : bool or None
        The IR image was lit by the projector; None when there is no IR image.
    lamps : bool
    seed : int or None
    view : int or None
    truth : FrameTruth or None
    accel_counts : tuple of 3 int, or None
        The sensor's accelerometer when the frame was taken (819 counts per g along the IR
        camera's x, y, z: which way is down; ``hardware.device.AccelReading``).
    """

    id: str
    sensor: str
    files: dict
    ir_projector: bool | None = None
    lamps: bool = False
    seed: int | None = None
    view: int | None = None
    truth: FrameTruth | None = None
    accel_counts: tuple | None = None

    @property
    def streams(self) -> tuple[str, ...]:
        """The streams this frame has files for."""
        return tuple(self.files)


# --- YAML helpers -----------------------------------------------------------------------------
def _matrix_to_list(T) -> list:
    return [[float(v) for v in row] for row in np.asarray(T, dtype=np.float64)]


def _points_to_list(p) -> list:
    return [[float(v) for v in row] for row in np.asarray(p, dtype=np.float64)]


def _frame_to_dict(f: CaptureFrame) -> dict:
    d = {"id": f.id, "sensor": f.sensor, "view": f.view, "seed": f.seed,
         "ir_projector": f.ir_projector, "lamps": f.lamps, "files": dict(f.files)}
    if f.accel_counts is not None:
        d["accel_counts"] = [int(c) for c in f.accel_counts]
    if f.truth is not None:
        t = {"T_world_ir": _matrix_to_list(f.truth.T_world_ir),
             "T_world_rgb": _matrix_to_list(f.truth.T_world_rgb)}
        b = f.truth.board
        if b is not None:
            t["board"] = {"squares": [int(b.squares[0]), int(b.squares[1])],
                          "square_size_m": float(b.square_size_m),
                          "T_world_board": _matrix_to_list(b.T_world_board),
                          "corners_ir_px": _points_to_list(b.corners_ir_px),
                          "corners_rgb_px": _points_to_list(b.corners_rgb_px)}
        d["truth"] = t
    return d


class _Reader:
    """Checks one parsed ``frames.yaml`` value by value; every error names file and key path."""

    def __init__(self, source: str):
        self.source = source

    def err(self, key: str, msg: str) -> CaptureFolderError:
        """The error for ``key`` of this file, its message prefixed by file and key path."""
        return CaptureFolderError(f"{self.source}: {key}: {msg}")

    @staticmethod
    def found(v) -> str:
        """What was found, for a message: type and value (a mapping or list by its type only)."""
        return f"found {type(v).__name__} {v!r}" if not isinstance(v, (dict, list)) else f"found a {type(v).__name__}"

    def mapping(self, v, key, required=(), optional=()) -> dict:
        """``v`` as a mapping with every required key and no unknown one; raises CaptureFolderError."""
        if not isinstance(v, dict):
            raise self.err(key, f"expected a mapping, {self.found(v)}")
        missing = [k for k in required if k not in v]
        if missing:
            raise self.err(key, f"missing key(s) {missing}; expected keys {list(required) + list(optional)}")
        unknown = [k for k in v if k not in required and k not in optional]
        if unknown:
            raise self.err(key, f"unknown key(s) {unknown}; allowed keys {list(required) + list(optional)}")
        return v

    def boolean(self, v, key, allow_none=False):
        """``v`` as true or false (or None where allowed); raises CaptureFolderError."""
        if v is None and allow_none:
            return None
        if not isinstance(v, bool):
            raise self.err(key, f"expected true or false{' or null' if allow_none else ''}, {self.found(v)}")
        return v

    def integer(self, v, key, allow_none=False):
        """``v`` as an integer, not a bool (or None where allowed); raises CaptureFolderError."""
        if v is None and allow_none:
            return None
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.err(key, f"expected an integer{' or null' if allow_none else ''}, {self.found(v)}")
        return v

    def array(self, v, key, shape) -> np.ndarray:
        """``v`` as a float64 array of ``shape`` (None: any length); raises CaptureFolderError."""
        try:
            a = np.asarray(v, dtype=np.float64)
        except (TypeError, ValueError):
            raise self.err(key, f"expected numbers in shape {shape}, found {v!r:.80}") from None
        if a.ndim != len(shape) or any(s is not None and s != n for s, n in zip(shape, a.shape)):
            want = " × ".join("N" if s is None else str(s) for s in shape)
            raise self.err(key, f"expected an array {want}, found shape {a.shape}")
        return a

    def transform(self, v, key) -> np.ndarray:
        """``v`` as a rigid 4 × 4 transform (orthonormal rotation, last row 0 0 0 1); raises CaptureFolderError."""
        T = self.array(v, key, (4, 4))
        if not np.allclose(T[3], [0, 0, 0, 1]) or not np.allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-6):
            raise self.err(key, "expected a rigid 4×4 transform (orthonormal rotation, last row 0 0 0 1)")
        return T


def _truth_from_dict(r: _Reader, d, key: str) -> FrameTruth:
    d = r.mapping(d, key, ("T_world_ir", "T_world_rgb"), ("board",))
    board = None
    if d.get("board") is not None:
        bk = f"{key}.board"
        b = r.mapping(d["board"], bk, ("squares", "square_size_m", "T_world_board", "corners_ir_px",
                                       "corners_rgb_px"))
        sq = b["squares"]
        if (not isinstance(sq, list) or len(sq) != 2
                or not all(isinstance(n, int) and not isinstance(n, bool) and n >= 3 for n in sq)):
            raise r.err(f"{bk}.squares", f"expected two integers ≥ 3, found {sq!r}")
        s = b["square_size_m"]
        if isinstance(s, bool) or not isinstance(s, (int, float)) or not s > 0:
            raise r.err(f"{bk}.square_size_m", f"expected a positive number of metres, found {s!r}")
        n = (sq[0] - 1) * (sq[1] - 1)
        board = BoardTruth((sq[0], sq[1]), float(s), r.transform(b["T_world_board"], f"{bk}.T_world_board"),
                           r.array(b["corners_ir_px"], f"{bk}.corners_ir_px", (n, 2)),
                           r.array(b["corners_rgb_px"], f"{bk}.corners_rgb_px", (n, 2)))
    return FrameTruth(r.transform(d["T_world_ir"], f"{key}.T_world_ir"),
                      r.transform(d["T_world_rgb"], f"{key}.T_world_rgb"), board)


# --- file headers: size and type without decoding -----------------------------------------------
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_PNG_COLOUR_CHANNELS = {0: 1, 2: 3}  # grey, RGB (PNG colour types we write)


def _file_header(path: Path, spec: StreamSpec) -> tuple[tuple[int, ...], np.dtype]:
    """(shape, dtype) a file will decode to, read from its header; raises CaptureFolderError."""
    try:
        with open(path, "rb") as f:
            if spec.suffix.endswith(".png"):
                head = f.read(33)
                if len(head) < 33 or head[:8] != _PNG_SIGNATURE or head[12:16] != b"IHDR":
                    raise CaptureFolderError(f"{path}: expected a PNG file ({spec.name}), found no PNG header")
                w, h, depth, colour = struct.unpack(">IIBB", head[16:26])
                channels = _PNG_COLOUR_CHANNELS.get(colour)
                if channels is None or depth not in (8, 16):
                    raise CaptureFolderError(f"{path}: expected an 8- or 16-bit grey or RGB PNG, found "
                                             f"PNG colour type {colour}, bit depth {depth}")
                shape = (h, w) if channels == 1 else (h, w, channels)
                return shape, np.dtype(np.uint8 if depth == 8 else np.uint16)
            version = np.lib.format.read_magic(f)
            if version == (1, 0):
                shape, _, dtype = np.lib.format.read_array_header_1_0(f)
            else:
                shape, _, dtype = np.lib.format.read_array_header_2_0(f)
            return tuple(shape), dtype
    except FileNotFoundError:
        raise CaptureFolderError(f"{path}: missing; the index lists it as the {spec.name} image") from None
    except CaptureFolderError:
        raise
    except (OSError, ValueError) as e:
        raise CaptureFolderError(f"{path}: cannot read the {spec.name} file's header ({e})") from e


def _check_shape(path, spec: StreamSpec, shape, dtype, expected_shape) -> None:
    if tuple(shape) != tuple(expected_shape) or np.dtype(dtype) != np.dtype(spec.dtype):
        raise CaptureFolderError(f"{path}: expected the {spec.name} image of shape {tuple(expected_shape)} "
                                 f"{np.dtype(spec.dtype).name}, found shape {tuple(shape)} {np.dtype(dtype).name}")


def _load_file(path: Path, spec: StreamSpec, expected_shape) -> np.ndarray:
    if spec.suffix.endswith(".png"):
        img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if img is None:
            raise CaptureFolderError(f"{path}: missing or not a decodable PNG ({spec.name})")
        if spec.channels == 3 and img.ndim == 3:
            img = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)  # OpenCV decodes colour as B, G, R
    else:
        try:
            img = np.load(path, allow_pickle=False)
        except FileNotFoundError:
            raise CaptureFolderError(f"{path}: missing ({spec.name})") from None
        except (OSError, ValueError) as e:
            raise CaptureFolderError(f"{path}: not a readable .npy array ({e})") from e
    _check_shape(path, spec, img.shape, img.dtype, expected_shape)
    if spec.max_value is not None and img.size and int(img.max()) > spec.max_value:
        raise CaptureFolderError(f"{path}: {spec.name} values must be ≤ {spec.max_value}, found {int(img.max())}")
    return img


def _encode(spec: StreamSpec, arr: np.ndarray) -> bytes:
    if spec.suffix.endswith(".npy"):
        import io
        buf = io.BytesIO()
        np.save(buf, arr, allow_pickle=False)
        return buf.getvalue()
    if spec.channels == 3:
        arr = cv2.cvtColor(arr, cv2.COLOR_RGB2BGR)  # OpenCV encodes colour from B, G, R
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(arr))
    if not ok:
        raise CaptureFolderError(f"cannot encode the {spec.name} image (shape {arr.shape}, {arr.dtype}) as PNG")
    return buf.tobytes()


# --- reading -----------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class CaptureFolder:
    """A capture folder read back: its rig, its index, and the arrays on demand.

    Attributes
    ----------
    path : Path
    rig : Rig
        From ``rig.yaml``.
    frames : tuple of CaptureFrame
        In the order of ``frames.yaml``.
    source : str
        ``render`` or the name of a device backend.
    scene : dict or None
        The writer's description of the scene.
    """

    path: Path
    rig: Rig
    frames: tuple[CaptureFrame, ...]
    source: str = "render"
    scene: dict | None = None
    _by_id: dict = field(default_factory=dict, repr=False)

    def frame(self, frame_id: str) -> CaptureFrame:
        """The frame with id ``frame_id``; CaptureFolderError if there is none."""
        try:
            return self._by_id[frame_id]
        except KeyError:
            raise CaptureFolderError(f"{self.path}: no frame with id {frame_id!r}; "
                                     f"it has {len(self.frames)} frames") from None

    def frames_of(self, sensor: str) -> list[CaptureFrame]:
        """The frames of one sensor, in index order."""
        return [f for f in self.frames if f.sensor == sensor]

    def load(self, frame: CaptureFrame | str, stream: str) -> np.ndarray:
        """Decode one array of one frame.

        Parameters
        ----------
        frame : CaptureFrame or str (its id)
        stream : str
            One of the frame's ``streams``: ``ir`` (H, W) uint16 10-bit; ``depth_raw`` (H, W)
            uint16 11-bit with the (5, 4) px offset, 2047 no data; ``rgb_bayer`` (H, W) uint8
            GRBG; ``rgb`` (H, W, 3) uint8 in R, G, B order; ``z_true`` (H, W) float32 metres,
            NaN nothing.

        Raises
        ------
        CaptureFolderError
            If the frame has no such stream, or the file is missing, undecodable, of the wrong
            shape or type, or holds values out of range.
        """
        f = self.frame(frame) if isinstance(frame, str) else frame
        if stream not in f.files:
            raise CaptureFolderError(f"{self.path}: frame {f.id} (sensor {f.sensor}) has no {stream!r} "
                                     f"image; it has {list(f.files)}")
        spec = STREAMS[stream]
        return _load_file(self.path / f.files[stream], spec, spec.shape(self.rig, f.sensor))

    def loader(self, frame: CaptureFrame | str, stream: str) -> Callable[[], np.ndarray]:
        """A function of no arguments that decodes ``stream`` of ``frame`` when called."""
        return lambda: self.load(frame, stream)


def read_capture_folder(path) -> CaptureFolder:
    """Read a capture folder's rig and index and check every file it lists.

    Each listed file must exist and its header must give the stream's shape (from the rig's
    camera sizes) and type; arrays themselves are decoded later, by :meth:`CaptureFolder.load`.

    Parameters
    ----------
    path : str or os.PathLike
        The folder (the one given to :class:`CaptureWriter`).

    Returns
    -------
    CaptureFolder

    Raises
    ------
    CaptureFolderError
        For a missing folder, ``frames.yaml`` or listed file, a malformed index (naming the
        key), a file of the wrong shape or type (naming the file).
    RigFileError
        For a missing or malformed ``rig.yaml``.
    """
    path = Path(path)
    if not path.is_dir():
        raise CaptureFolderError(f"capture folder {path}: {'is not a folder' if path.exists() else 'does not exist'}")
    index = path / INDEX_NAME
    try:
        raw = index.read_bytes()
    except FileNotFoundError:
        raise CaptureFolderError(f"{index}: missing; expected the frame index of a capture folder") from None
    except OSError as e:
        raise CaptureFolderError(f"{index}: cannot read ({e})") from e
    doc, _ = yc.parse_yaml_bytes(raw, str(index), CaptureFolderError)
    r = _Reader(str(index))
    doc = r.mapping(doc, "top level", ("kinectnet_capture", "rig", "frames"), ("source", "scene"))
    if doc["kinectnet_capture"] != FORMAT_VERSION:
        raise r.err("kinectnet_capture", f"expected format version {FORMAT_VERSION}, "
                                         f"found {doc['kinectnet_capture']!r}")
    rig_name = doc["rig"]
    if not isinstance(rig_name, str) or not _is_inside(rig_name):
        raise r.err("rig", f"expected a file name inside the folder, found {rig_name!r}")
    rig = load_rig(path / rig_name)
    if not isinstance(doc["frames"], list):
        raise r.err("frames", f"expected a list of frames, {r.found(doc['frames'])}")
    scene = doc.get("scene")
    if scene is not None and not isinstance(scene, dict):
        raise r.err("scene", f"expected a mapping or null, {r.found(scene)}")
    source = doc.get("source", "render")
    if not isinstance(source, str):
        raise r.err("source", f"expected a string, {r.found(source)}")

    frames, by_id = [], {}
    for i, fd in enumerate(doc["frames"]):
        key = f"frames[{i}]"
        fd = r.mapping(fd, key, ("id", "sensor", "files"), ("view", "seed", "ir_projector", "lamps", "truth",
                                                            "accel_counts"))
        fid = fd["id"]
        if not isinstance(fid, str) or not fid:
            raise r.err(f"{key}.id", f"expected a non-empty string, {r.found(fid)}")
        if fid in by_id:
            raise r.err(f"{key}.id", f"frame id {fid!r} is used twice")
        sensor = fd["sensor"]
        if sensor not in rig.names:
            raise r.err(f"{key}.sensor", f"expected one of the rig's sensors {rig.names}, found {sensor!r}")
        files = r.mapping(fd["files"], f"{key}.files", (), tuple(STREAMS))
        for stream, rel in files.items():
            fk = f"{key}.files.{stream}"
            if not isinstance(rel, str) or not _is_inside(rel):
                raise r.err(fk, f"expected a file path inside the folder, found {rel!r}")
            spec = STREAMS[stream]
            shape, dtype = _file_header(path / rel, spec)
            _check_shape(path / rel, spec, shape, dtype, spec.shape(rig, sensor))
        ir_projector = r.boolean(fd.get("ir_projector"), f"{key}.ir_projector", allow_none=True)
        if "ir" in files and ir_projector is None:
            raise r.err(f"{key}.ir_projector", "expected true or false: the frame has an IR image")
        truth = _truth_from_dict(r, fd["truth"], f"{key}.truth") if fd.get("truth") is not None else None
        accel = fd.get("accel_counts")
        if accel is not None:
            if not isinstance(accel, list) or len(accel) != 3:
                raise r.err(f"{key}.accel_counts", f"expected a list of 3 integers (accelerometer counts), "
                                                   f"{r.found(accel)}")
            accel = tuple(r.integer(c, f"{key}.accel_counts[{j}]") for j, c in enumerate(accel))
        frame = CaptureFrame(fid, sensor, dict(files), ir_projector,
                             r.boolean(fd.get("lamps", False), f"{key}.lamps"),
                             r.integer(fd.get("seed"), f"{key}.seed", allow_none=True),
                             r.integer(fd.get("view"), f"{key}.view", allow_none=True), truth, accel)
        frames.append(frame)
        by_id[fid] = frame
    return CaptureFolder(path, rig, tuple(frames), source, scene, by_id)


def _is_inside(rel: str) -> bool:
    """A relative path that stays inside the folder (no absolute paths, no '..')."""
    p = Path(rel)
    return bool(rel) and not p.is_absolute() and ".." not in p.parts


# --- writing -----------------------------------------------------------------------------------
class CaptureWriter(PartialFolderWriter):
    """Writes a capture folder all at once or not at all.

    Use as a context manager::

        with CaptureWriter("out/run1", rig) as w:
            w.add_kinect_frame(frame, seed=7, view=0, board=PAPER_BOARD, T_world_board=T)

    On entering, the target is checked (a non-empty folder is refused unless ``overwrite``) and
    a hidden sibling ``.<name>.partial-XXXX`` is created; every file goes there. On a clean exit
    the index is written and the partial folder is renamed to the target (an existing target is
    moved aside first and removed only after the rename succeeded). On an exception — including
    KeyboardInterrupt — the partial folder and any parent folders the writer created are removed
    and an existing target is left untouched. That life cycle is
    :class:`calib.output_folder.PartialFolderWriter`'s.

    Parameters
    ----------
    out : str or os.PathLike
        The capture folder to create.
    rig : Rig
        Written to ``rig.yaml``; every frame's sensor must be one of its sensors, and image
        sizes must match its cameras.
    overwrite : bool
        Replace an existing non-empty folder (only once the new one is complete).
    source : str
        ``render`` or a device backend's name.
    scene : dict or None
        A description of the scene for ``frames.yaml`` (plain YAML types).

    Attributes
    ----------
    frames : list of CaptureFrame
        The frames added, in order (the index's entries).
    dropped : list of str
        Frames left out by :meth:`close_beside` because a file of theirs could not be written,
        each with its error.

    Raises
    ------
    OutputError
        On entering: the target is a file, or a non-empty folder and ``overwrite`` is False, or
        its parent cannot be created or written. On writing or closing: any failed write (the
        frames' files are written behind the caller: :meth:`add`).
    """

    # How the messages name this writer's output (PartialFolderWriter).
    _what = "output folder"
    _folder = "output folder"
    _a_what = "a capture folder"
    _writer = "capture writer"
    _kind = "capture"

    def __init__(self, out, rig: Rig, *, overwrite: bool = False, source: str = "render",
                 scene: dict | None = None, inputs=()):
        super().__init__(out, overwrite=overwrite, inputs=inputs)
        self.rig = rig
        self.source = source
        self.scene = scene
        self.frames: list[CaptureFrame] = []
        self._extra: set[str] = set()
        self._next_id = 0
        # the frames whose files are still being encoded and written: (frame, its files' futures)
        self._pending: deque = deque()
        self._pool: ThreadPoolExecutor | None = None
        self._keeping = False        # closing with what was written (close_beside)
        self.dropped: list[str] = []
        for name in rig.names:
            if not _SAFE_NAME.fullmatch(name):
                raise CaptureFolderError(f"sensor name {name!r} of rig '{rig.name}' cannot be a folder name; "
                                         f"expected letters, digits, '_', '.', '-'")

    # --- life cycle: the partial folder's first and last files ---------------------------------
    def _fill(self, partial: Path) -> None:
        save_rig(self.rig, partial / RIG_NAME)

    def _finish(self, partial: Path) -> None:
        # every frame's files are on disk before the index names them; closing with what was
        # written (close_beside) leaves out a frame whose files could not be written instead of
        # losing the others
        self._settle(0, strict=not self._keeping)
        self._stop_writing()
        doc = {"kinectnet_capture": FORMAT_VERSION, "rig": RIG_NAME, "source": self.source,
               "scene": self.scene, "frames": [_frame_to_dict(f) for f in self.frames]}
        atomic_write_text(partial / INDEX_NAME,
                          yc.safe_dump_remembered(doc, sort_keys=False, default_flow_style=None, width=100))

    def close_beside(self, label: str = "interrupted") -> Path:
        """Keep what was written so far (:meth:`PartialFolderWriter.close_beside`); a frame whose
        files could not be written is left out of the index (its error in :attr:`dropped`)."""
        self._keeping = True
        return super().close_beside(label)

    def wait(self) -> None:
        """Return once every frame added is on disk.

        Raises
        ------
        OutputError
            A file of a frame could not be written; that frame is no longer in :attr:`frames`
            (the others are, and :meth:`close_beside` keeps them).
        """
        self._require_open()
        self._settle(0)

    def abort(self) -> None:
        """Remove the partial folder once no file is being written into it."""
        self._stop_writing()
        super().abort()

    # --- writing behind -----------------------------------------------------------------------
    #: Frames whose files may still be being encoded and written when :meth:`add` returns: the
    #: caller renders (or reads) the next frame meanwhile — zlib runs on one core, 1.5–6 ms a
    #: 640 × 480 PNG (raw depth to colour), with an fsync each — and no more than this many
    #: frames' images are held.
    PENDING_FRAMES = 2

    def _writer_pool(self) -> ThreadPoolExecutor:
        if self._pool is None:
            self._pool = ThreadPoolExecutor(max(serial_work_threads(), 1), thread_name_prefix="kinectnet-capture")
        return self._pool

    def _encode_and_write(self, rel: str, spec: StreamSpec, arr: np.ndarray) -> None:
        self._write(rel, _encode(spec, arr))

    def _settle(self, keep: int, strict: bool = True) -> None:
        """Wait for the oldest pending frames' files until at most ``keep`` frames are pending.

        A frame one of whose files could not be written is taken out of :attr:`frames` (the index
        never names a file that is not there) and its other files removed; with ``strict`` its
        error is raised, else it is noted in :attr:`dropped` and the next frames are waited for."""
        while len(self._pending) > keep:
            frame, futures = self._pending.popleft()
            errors = []
            for f in futures:
                try:
                    f.result()
                except Exception as e:        # noqa: BLE001 — reported below, with its frame
                    errors.append(e)
            if not errors:
                continue
            self.frames.remove(frame)
            for rel in frame.files.values():
                try:
                    (self.partial_path / rel).unlink(missing_ok=True)
                except OSError:
                    pass            # the folder is incomplete either way: the error says why
            if strict:
                raise errors[0]
            self.dropped.append(f"frame {frame.id} of sensor {frame.sensor}: {errors[0]}")

    def _stop_writing(self) -> None:
        """Wait for every file still being written (their errors no longer matter: the caller is
        closing or removing the folder) and stop the writer's threads."""
        for _, futures in self._pending:
            for f in futures:
                try:
                    f.result()
                except Exception:             # noqa: BLE001, S110 — see the docstring
                    pass
        self._pending.clear()
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None

    # --- adding -----------------------------------------------------------------------------
    def _write(self, rel: str, data: bytes) -> None:
        p = self.partial_path / rel
        try:
            p.parent.mkdir(exist_ok=True)
            with open(p, "wb") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
        except OSError as e:
            raise OutputError(f"cannot write {rel} of the output folder {self.path} "
                              f"(in {self.partial_path}): {_reason(e)}") from e

    def add(self, sensor: str, *, ir: np.ndarray | None = None, ir_projector: bool | None = None,
            lamps: bool = False, depth_raw: np.ndarray | None = None, rgb_bayer: np.ndarray | None = None,
            rgb: np.ndarray | None = None, z_true: np.ndarray | None = None, seed: int | None = None,
            view: int | None = None, truth: FrameTruth | None = None, accel_counts=None) -> CaptureFrame:
        """Add one frame of one sensor.

        Parameters
        ----------
        sensor : str
            A sensor of the rig.
        ir : (H, W) uint16, optional
            10-bit IR image (IR camera size).
        ir_projector : bool
            Required with ``ir``: whether the projector lit it.
        lamps : bool
        depth_raw : (H, W) uint16, optional
            11-bit raw depth with the sensor's (5, 4) px offset, 2047 = no data.
        rgb_bayer : (H, W) uint8, optional
            GRBG mosaic (colour camera size).
        rgb : (H, W, 3) uint8, optional
            Demosaiced colour, R, G, B order.
        z_true : (H, W) float32, optional
            True z in metres, NaN = nothing.
        seed, view : int, optional
        truth : FrameTruth, optional
        accel_counts : sequence of 3 int, optional
            The sensor's accelerometer reading with the frame (819 counts per g).

        Returns
        -------
        CaptureFrame
            The index entry (its ``id`` names the files).

        Raises
        ------
        CaptureFolderError
            Unknown sensor, no image at all, an array of the wrong shape, type or range, or IR
            without ``ir_projector``.
        OutputError
            If a file of an earlier frame could not be written (that frame is no longer in the
            index). The frame's files are encoded and written while the caller goes on (at most
            :attr:`PENDING_FRAMES` frames behind); a file of the last frames that cannot be
            written is reported by the next ``add`` or by closing.
        """
        self._require_open()
        self._settle(self.PENDING_FRAMES - 1)
        where = f"frame {self._next_id} of sensor {sensor}"
        if sensor not in self.rig.names:
            raise CaptureFolderError(f"{where}: expected one of the rig's sensors {self.rig.names}, found {sensor!r}")
        arrays = {"ir": ir, "depth_raw": depth_raw, "rgb_bayer": rgb_bayer, "rgb": rgb, "z_true": z_true}
        arrays = {k: v for k, v in arrays.items() if v is not None}
        if not arrays:
            raise CaptureFolderError(f"{where}: no image given; expected some of {list(STREAMS)}")
        if ir is not None and not isinstance(ir_projector, bool):
            raise CaptureFolderError(f"{where}: an IR image needs ir_projector=True or False, found {ir_projector!r}")
        for name, a in arrays.items():
            spec = STREAMS[name]
            a = np.asarray(a)
            _check_shape(f"{where}, {name}", spec, a.shape, a.dtype, spec.shape(self.rig, sensor))
            if spec.max_value is not None and a.size and int(a.max()) > spec.max_value:
                raise CaptureFolderError(f"{where}, {name}: values must be ≤ {spec.max_value}, found {int(a.max())}")
            arrays[name] = a
        if accel_counts is not None:
            accel_counts = tuple(int(c) for c in np.asarray(accel_counts).reshape(-1))
            if len(accel_counts) != 3:
                raise CaptureFolderError(f"{where}: accel_counts: expected 3 integers, found {len(accel_counts)}")
        fid = f"{self._next_id:05d}"
        files = {name: f"{sensor}/{fid}{STREAMS[name].suffix}" for name in arrays}
        frame = CaptureFrame(fid, sensor, files, ir_projector if ir is not None else None, bool(lamps),
                             None if seed is None else int(seed), None if view is None else int(view), truth,
                             accel_counts)
        pool = self._writer_pool()
        # copies: the caller may reuse its buffers (a device's) before the files are written
        futures = [pool.submit(self._encode_and_write, files[name], STREAMS[name], np.array(a, copy=True))
                   for name, a in arrays.items()]
        self._next_id += 1
        self.frames.append(frame)
        self._pending.append((frame, futures))
        return frame

    def add_kinect_frame(self, frame, *, seed: int | None = None, view: int | None = None,
                         board=None, T_world_board: np.ndarray | None = None) -> CaptureFrame:
        """Add a rendered :class:`sim.renderer.KinectFrame` with its truth.

        Parameters
        ----------
        frame : KinectFrame
        seed : int, optional
            The seed it was rendered with.
        view : int, optional
        board : scenes.targets.Checkerboard, optional
            The board in the scene; its corners' truth is computed from ``T_world_board``
            through the rig's model of the sensor.
        T_world_board : (4, 4), optional
            Required with ``board``.
        """
        board_truth = None
        if board is not None:
            if T_world_board is None:
                raise CaptureFolderError(f"frame of sensor {frame.sensor}: a board needs T_world_board")
            from sim.truth import board_corners_truth
            t = board_corners_truth(board, T_world_board, self.rig.kinect(frame.sensor), frame.T_world_ir)
            board_truth = BoardTruth(tuple(board.squares), board.square_size_m, np.asarray(T_world_board, float),
                                     t["corners_ir_px"], t["corners_rgb_px"])
        truth = FrameTruth(np.asarray(frame.T_world_ir, float), np.asarray(frame.T_world_rgb, float), board_truth)
        return self.add(frame.sensor, ir=frame.ir, ir_projector=frame.ir_projector if frame.ir is not None else None,
                        lamps=frame.lamps, depth_raw=frame.raw_depth, rgb_bayer=frame.bayer, rgb=frame.rgb,
                        z_true=frame.z_true, seed=seed, view=view, truth=truth)

    def add_file(self, name: str, data: bytes | str) -> Path:
        """Add a file at the top of the folder (a report, a summary). Returns its final path.

        Raises
        ------
        CaptureFolderError
            If ``name`` is not a plain file name or clashes with the format's own files.
        """
        self._require_open()
        reserved = {INDEX_NAME, RIG_NAME, *self.rig.names}
        if not _SAFE_NAME.fullmatch(name) or name in reserved or name in self._extra:
            raise CaptureFolderError(f"extra file {name!r}: expected a new plain file name, not one of "
                                     f"{sorted(reserved | self._extra)}")
        self._write(name, data.encode("utf-8") if isinstance(data, str) else bytes(data))
        self._extra.add(name)
        return self.path / name
