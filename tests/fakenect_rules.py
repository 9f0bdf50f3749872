"""libfreenect's fakenect, both ends, written from its rules for the interop tests
(``tests/hardware/test_fakenect.py``). Nothing here calls or copies :mod:`hardware.recording`:
it is a second, independent reading of the same format, so a test that passes through both
pins the format rather than one implementation agreeing with itself.

The rules, from OpenKinect/libfreenect at commit 09a1f09 (facts only; no code carried over):

player, ``fakenect/fakenect.c``
    - ``freenect_process_events`` reads ``INDEX.txt`` one line per call (``one_line``: the bytes
      up to ``\\n`` or the end of the file, nothing stripped); an empty line or the end of the
      file ends playback.
    - Each line names a file in the folder; the whole file is read (its size is the file's).
      ``sscanf(line, "%c-%lf-%u-%*s")`` gives the type letter, the recording host's time (a
      double) and the device timestamp (unsigned).
    - ``d``: the samples start after the first ``\\n`` (``skip_line``: the header is one line,
      not parsed); 640 × 480 × 2 bytes are copied as they are, so they are read in the host's
      byte order. 11-bit mode hands them out unchanged; mm mode through ``raw_to_mm_shift``.
    - ``r``: the same, 640 × 480 × 3 bytes of R, G, B.
    - ``a``: used only when the file is exactly ``sizeof(freenect_raw_tilt_state)`` bytes (else a
      warning, once): int16 accelerometer x, y, z, int8 tilt (half degrees), the tilt status enum
      (an int: 0 stopped, 1 at limit, 4 moving), in the host's memory layout (12 bytes on x86).
    - Any other letter is read and ignored (the switch has no default).
    - ``device.json`` (``read_device_info``, at init): parsed with parson; a missing or
      unparsable file is silently skipped. ``reg_info`` (object) holds the registration terms,
      ``reg_info.pad_info`` and ``reg_info.zero_plane_info`` (``dcmos_emitter_distance``,
      ``dcmos_rcmos_distance``, ``reference_distance``, ``reference_pixel_size``, stored in C
      floats); ``const_shift`` is at the top (a double). ``json_object_get_number`` gives 0 for a
      missing key or a value that is not a number.

recorder, ``fakenect/record.c``
    - File names ``sprintf("%c-%f-%u.%s")``: type, ``get_time()`` (s), timestamp, extension
      (pgm, ppm, dump); each name is written to ``INDEX.txt`` with ``\\n`` before its file.
    - ``d``: ``"P5 640 480 65535\\n"`` then the frame buffer as it lies in memory; ``r``:
      ``"P6 640 480 255\\n"`` then RGB; ``a``: the tilt state struct's bytes.
    - ``device.json``: parson's pretty printer (4-space indent, numbers ``%1.17g``) of
      ``{"reg_info": {ax … dydydy_start, "pad_info": {…}, "zero_plane_info": {…}},
      "const_shift": …}``; libfreenect sets ``dcmos_rcmos_dist`` to 2.4 after reading the
      firmware's value (``src/cameras.c``).

raw → mm, ``src/registration.c`` (``freenect_raw_to_mm``, table ``raw_to_mm_shift``)
    for raw 0..2047: x = (raw − 4·const_shift) / 4 − 0.375; m = x · pixel size;
    mm = 10 · (m · ref distance / (emitter distance − m) + ref distance), converted to uint16
    (truncated); raw 2047 → 0 (no value). Mm mode caps the output at 10000.
"""
from __future__ import annotations

import ctypes
import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

WIDTH, HEIGHT = 640, 480
DEPTH_BYTES = WIDTH * HEIGHT * 2
RGB_BYTES = WIDTH * HEIGHT * 3
MM_MAX = 10000            # FREENECT_DEPTH_MM_MAX_VALUE
MM_NO_VALUE = 0           # FREENECT_DEPTH_MM_NO_VALUE
RAW_NO_VALUE = 2047       # FREENECT_DEPTH_RAW_NO_VALUE


class TiltState(ctypes.Structure):
    """freenect_raw_tilt_state with the host C compiler's layout (ctypes lays it out as C does)."""

    _fields_ = [("accelerometer_x", ctypes.c_int16), ("accelerometer_y", ctypes.c_int16),
                ("accelerometer_z", ctypes.c_int16), ("tilt_angle", ctypes.c_int8),
                ("tilt_status", ctypes.c_int)]   # an enum: int-sized


# sscanf("%c-%lf-%u-%*s"): one character, '-', a decimal floating number, '-', digits.
_SCAN = re.compile(r"(?s)(.)-\s*([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)-\s*(\d+)")


@dataclass
class Event:
    """One INDEX.txt line as fakenect's player sees it.

    Attributes
    ----------
    line : str
        The line (a file name).
    type : str
        Its first character: ``d``, ``r``, ``a`` or another (ignored by the player).
    record_time_s : float
        The host time in the name (s, six decimals).
    timestamp : int
        The device timestamp in the name.
    depth : ndarray (480, 640) uint16 or None
        ``d``: the raw samples, host order.
    rgb : ndarray (480, 640, 3) uint8 or None
        ``r``: R, G, B.
    tilt : TiltState or None
        ``a`` of the struct's size: the state; None where the player would warn and skip it.
    """

    line: str
    type: str
    record_time_s: float
    timestamp: int
    depth: np.ndarray | None = None
    rgb: np.ndarray | None = None
    tilt: TiltState | None = None


def _after_first_line(data: bytes, n: int) -> bytes:
    nl = data.find(b"\n")
    if nl < 0:
        raise ValueError("PGM/PPM without a newline: fakenect's player exits here")
    out = data[nl + 1:nl + 1 + n]
    if len(out) != n:
        raise ValueError(f"expected {n} bytes after the header line, found {len(out)}")
    return out


def play(folder) -> list[Event]:
    """Every event fakenect's player would deliver from ``folder``, in order (one pass, no
    looping, no pacing)."""
    folder = Path(folder)
    index = (folder / "INDEX.txt").read_bytes()
    events, pos = [], 0
    while pos < len(index):
        end = index.find(b"\n", pos)
        end = len(index) if end < 0 else end
        raw_line = index[pos:end]
        pos = end + 1
        if not raw_line:          # one_line gives NULL: "No more lines"
            break
        line = raw_line.decode("latin-1")
        data = (folder / line).read_bytes()
        m = _SCAN.match(line)
        if m is None:
            raise ValueError(f"{line!r}: sscanf would leave the time and timestamp unset")
        ev = Event(line, m[1], float(m[2]), int(m[3]) & 0xFFFFFFFF)
        if ev.type == "d":
            ev.depth = np.frombuffer(_after_first_line(data, DEPTH_BYTES), dtype="=u2").reshape(HEIGHT, WIDTH)
        elif ev.type == "r":
            ev.rgb = np.frombuffer(_after_first_line(data, RGB_BYTES), dtype=np.uint8).reshape(HEIGHT, WIDTH, 3)
        elif ev.type == "a" and len(data) == ctypes.sizeof(TiltState):
            ev.tilt = TiltState.from_buffer_copy(data)
        events.append(ev)
    return events


@dataclass
class ZeroPlane:
    """What fakenect's player holds after reading device.json (zeros where it found nothing)."""

    dcmos_emitter_dist: float     # cm   (C float)
    dcmos_rcmos_dist: float       # cm   (C float)
    reference_distance: float     # mm   (C float)
    reference_pixel_size: float   # mm   (C float)
    const_shift: float            # (C double)


def _number(obj, key) -> float:
    """parson's json_object_get_number: the number, else 0."""
    v = obj.get(key) if isinstance(obj, dict) else None
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else 0.0


def read_device_info(folder) -> ZeroPlane | None:
    """device.json as fakenect's player reads it; None where it silently skips the file."""
    p = Path(folder) / "device.json"
    try:
        doc = json.loads(p.read_text())
    except (OSError, ValueError):
        return None
    reg = doc.get("reg_info") if isinstance(doc, dict) else None
    zp = reg.get("zero_plane_info") if isinstance(reg, dict) else None
    f32 = lambda v: float(np.float32(v))   # noqa: E731  (the struct's fields are C floats)
    return ZeroPlane(f32(_number(zp, "dcmos_emitter_distance")), f32(_number(zp, "dcmos_rcmos_distance")),
                     f32(_number(zp, "reference_distance")), f32(_number(zp, "reference_pixel_size")),
                     _number(doc, "const_shift"))


def raw_to_mm_float(zp: ZeroPlane, raw) -> np.ndarray:
    """freenect_raw_to_mm's value before its conversion to uint16 (mm, float64)."""
    r = np.asarray(raw, dtype=np.float64)
    fixed_ref_x = (r - 4.0 * zp.const_shift / 1.0) / 4.0 - 0.375
    metric = fixed_ref_x * zp.reference_pixel_size * 1.0
    with np.errstate(divide="ignore", invalid="ignore"):
        return 10.0 * (metric * zp.reference_distance / (zp.dcmos_emitter_dist - metric) + zp.reference_distance)


def raw_to_mm_table(zp: ZeroPlane) -> np.ndarray:
    """raw_to_mm_shift: (2048,) uint16 mm; the conversion truncates (values outside 0..65535,
    undefined in C, are clipped here; none occur for real parameters within 0..2046)."""
    mm = raw_to_mm_float(zp, np.arange(2048))
    table = np.trunc(np.clip(np.nan_to_num(mm, nan=0.0), 0, 65535)).astype(np.uint16)
    table[RAW_NO_VALUE] = MM_NO_VALUE
    return table


def depth_mm_mode(zp: ZeroPlane, raw: np.ndarray) -> np.ndarray:
    """What fakenect's FREENECT_DEPTH_MM mode hands out for raw samples: (480, 640) uint16 mm."""
    return np.minimum(raw_to_mm_table(zp)[raw], MM_MAX).astype(np.uint16)


# --- the recorder's side --------------------------------------------------------------------------
def _g17(v: float) -> str:
    return "%1.17g" % v   # parson's FLOAT_FORMAT


def device_json_text(reg_info: dict, pad_info: dict, zero_plane: dict, const_shift: float) -> str:
    """device.json as record.c's write_device_info lays it out through parson's pretty printer."""
    def obj(d: dict, level: int, tail=()) -> str:
        pad = "    " * (level + 1)
        items = [f'{pad}"{k}": {_g17(v)}' for k, v in d.items()] + [f'{pad}"{k}": {t}' for k, t in tail]
        return "{\n" + ",\n".join(items) + "\n" + "    " * level + "}"
    reg = obj(reg_info, 1, tail=(("pad_info", obj(pad_info, 2)), ("zero_plane_info", obj(zero_plane, 2))))
    return "{\n" + f'    "reg_info": {reg},\n    "const_shift": {_g17(const_shift)}\n' + "}"


class Recorder:
    """Writes a folder as fakenect's ``record`` does (host order, its names, INDEX.txt, the
    struct bytes, device.json), for the other way round: our reader on libfreenect's output."""

    def __init__(self, folder):
        self.folder = Path(folder)
        self.folder.mkdir()
        self.index = open(self.folder / "INDEX.txt", "wb")

    def _open(self, type_: str, time_s: float, timestamp: int, ext: str):
        name = "%c-%f-%u.%s" % (type_, time_s, timestamp, ext)
        self.index.write(name.encode("ascii") + b"\n")
        return name, open(self.folder / name, "wb")

    def depth(self, time_s: float, timestamp: int, raw: np.ndarray) -> str:
        name, f = self._open("d", time_s, timestamp, "pgm")
        with f:
            f.write(b"P5 %d %d 65535\n" % (WIDTH, HEIGHT))
            f.write(np.ascontiguousarray(raw, dtype="=u2").tobytes())   # the buffer as it lies in memory
        return name

    def rgb(self, time_s: float, timestamp: int, rgb: np.ndarray) -> str:
        name, f = self._open("r", time_s, timestamp, "ppm")
        with f:
            f.write(b"P6 %d %d 255\n" % (WIDTH, HEIGHT))
            f.write(np.ascontiguousarray(rgb, dtype=np.uint8).tobytes())
        return name

    def accel(self, time_s: float, timestamp: int, x: int, y: int, z: int, tilt_half_deg: int, status: int) -> str:
        name, f = self._open("a", time_s, timestamp, "dump")
        with f:
            f.write(bytes(TiltState(x, y, z, tilt_half_deg, status)))
        return name

    def device_info(self, text: str) -> None:
        (self.folder / "device.json").write_text(text)

    def close(self) -> Path:
        self.index.close()
        return self.folder
