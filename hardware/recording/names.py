"""File names, stream kinds and PNM headers of a recording: the letters fakenect uses, the name
``<letter>-<host time>-<timestamp>.<ext>``, the one-line PGM/PPM header and the byte order of
16-bit PGMs (docs/hardware.md, "Recordings").
"""
from __future__ import annotations

import re
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from calib.errors import ArgumentError
from hardware.device import STREAMS
from hardware.errors import RecordingError



FORMAT_VERSION = 1
INDEX_NAME = "INDEX.txt"
META_NAME = "kinectnet.yaml"
CALIBRATION_NAME = "calibration.yaml"
DEVICE_NAME = "device.json"   # fakenect's: record.c write_device_info, fakenect.c read_device_info

# freenect_raw_tilt_state as fakenect's record dumps it (x86 / ARM): 3 × int16, int8, pad, int32.
_ACCEL_DUMP = struct.Struct("<3hbxi")
ACCEL_DUMP_SIZE = _ACCEL_DUMP.size   # 12
_MOTOR_CODES = {"stopped": 0, "at_limit": 1, "moving": 4}
_MOTOR_NAMES = {v: k for k, v in _MOTOR_CODES.items()}
_MOTOR_STATES = ("stopped", "at_limit", "moving", "unknown")
_U32_MAX = 2 ** 32 - 1
_UNKNOWN = "unknown"


@dataclass(frozen=True)
class _Kind:
    """One type of data file: its letter, extension, stream, and PNM magic / size."""

    letter: str
    extension: str
    stream: str | None           # None: accelerometer
    magic: bytes | None = None   # P5 or P6
    channels: int = 0
    bytes_per_sample: int = 0

    def shape(self) -> tuple[int, int]:
        """(rows, columns) of this kind's stream, in pixels."""
        return STREAMS[self.stream].shape


_KINDS = {k.letter: k for k in (
    _Kind("d", "pgm", "depth", b"P5", 1, 2),
    _Kind("r", "ppm", "rgb_bayer", b"P6", 3, 1),
    _Kind("i", "pgm", "ir", b"P5", 1, 2),
    _Kind("a", "dump", None),
)}
_LETTER_OF_STREAM = {k.stream: k.letter for k in _KINDS.values() if k.stream}
_FAKENECT_LETTERS = ("d", "r", "a")   # what INDEX.txt lists: fakenect's own types
_NAME = re.compile(r"(?P<letter>[A-Za-z])-(?P<time>[0-9]+(?:\.[0-9]*)?)-(?P<ts>[0-9]+)\.(?P<ext>[A-Za-z0-9]+)")
_KNOWN_TYPES = "d-…pgm (depth), r-…ppm (colour), a-…dump (accelerometer) or i-…pgm (IR)"


def file_name(letter: str, host_time_s: float, timestamp: int) -> str:
    """The fakenect file name of a data file: ``<letter>-<host time, %f>-<timestamp, %u>.<ext>``."""
    return f"{letter}-{host_time_s:f}-{timestamp:d}.{_KINDS[letter].extension}"


def _parse_name(name: str, where: str) -> tuple[_Kind, float, int]:
    m = _NAME.fullmatch(name)
    if m is None:
        raise RecordingError(f"{where}: file name {name!r}: expected <type>-<host time>-<timestamp>.<extension> "
                             f"as fakenect's record writes, one of {_KNOWN_TYPES}")
    kind = _KINDS.get(m["letter"])
    if kind is None:
        raise RecordingError(f"{where}: {name!r}: unknown file type {m['letter']!r}; expected {_KNOWN_TYPES}")
    if m["ext"] != kind.extension:
        raise RecordingError(f"{where}: {name!r}: a type {kind.letter!r} file must be .{kind.extension}, "
                             f"found .{m['ext']}")
    ts = int(m["ts"])
    if ts > _U32_MAX:
        raise RecordingError(f"{where}: {name!r}: the device timestamp must fit 32 bits (≤ {_U32_MAX}), found {ts}")
    return kind, float(m["time"]), ts


# --- PNM headers and 16-bit byte order ----------------------------------------------------------
def _pnm_header(path: Path, kind: _Kind, where: str) -> int:
    """Check a PGM/PPM's header and size against ``kind``; returns the samples' byte offset."""
    try:
        size = path.stat().st_size
        with open(path, "rb") as f:
            head = f.read(512)
    except OSError as e:
        raise RecordingError(f"{where}: cannot read {path} ({e.strerror or e})") from e
    want_desc = (f"{kind.magic.decode()} {kind.shape()[1]} {kind.shape()[0]} "
                 f"{'65535' if kind.bytes_per_sample == 2 else '255'}")
    if head[:2] != kind.magic:
        raise RecordingError(f"{where}: {path.name}: bad header: expected a {kind.magic.decode()} "
                             f"{'PGM' if kind.channels == 1 else 'PPM'} header like '{want_desc}', "
                             f"found {head[:16]!r}")
    fields, pos = [], 2
    while len(fields) < 3:
        # Whitespace and '#' comments may separate the header's fields (the PNM standard).
        while pos < len(head) and (head[pos:pos + 1].isspace() or head[pos:pos + 1] == b"#"):
            if head[pos:pos + 1] == b"#":
                end = head.find(b"\n", pos)
                pos = len(head) if end < 0 else end + 1
            else:
                pos += 1
        start = pos
        while pos < len(head) and head[pos:pos + 1].isdigit():
            pos += 1
        if pos == start:
            raise RecordingError(f"{where}: {path.name}: bad header: expected '{want_desc}' (width, height, "
                                 f"largest value), found {head[:max(pos + 1, 16)]!r}")
        fields.append(int(head[start:pos]))
    if pos >= len(head) or not head[pos:pos + 1].isspace():
        raise RecordingError(f"{where}: {path.name}: bad header: expected one whitespace byte after the "
                             f"largest value, found {head[:pos + 1]!r}")
    offset = pos + 1
    w, h, maxval = fields
    if (h, w) != kind.shape():
        raise RecordingError(f"{where}: {path.name}: expected a {kind.shape()[1]} × {kind.shape()[0]} image "
                             f"({kind.stream}), found {w} × {h} in the header")
    two_bytes = maxval > 255
    if not 0 < maxval <= 65535 or two_bytes != (kind.bytes_per_sample == 2):
        wanted = "of 256..65535 (16-bit samples)" if kind.bytes_per_sample == 2 else "of 1..255 (8-bit samples)"
        raise RecordingError(f"{where}: {path.name}: expected a largest value {wanted}, found {maxval}")
    want = h * w * kind.channels * kind.bytes_per_sample
    if size - offset != want:
        raise RecordingError(f"{where}: {path.name}: wrong size: expected {want} bytes of samples after the "
                             f"{offset}-byte header ({offset + want} in all), found {size - offset}"
                             f"{' (truncated)' if size - offset < want else ''}")
    return offset


@dataclass(frozen=True)
class PgmByteOrder:
    """How the 16-bit samples of one PGM were read.

    Attributes
    ----------
    order : str
        ``big`` or ``little``.
    over_big, over_little : int
        Samples above the stream's largest value when read big- / little-endian.
    ambiguous : bool
        Both readings were in range (or equally out of range): ``order`` is the default.
    reason : str
        Why ``order`` was taken, in words.
    """

    order: str
    over_big: int
    over_little: int
    ambiguous: bool
    reason: str


def detect_pgm_byte_order(samples, max_value: int, default: str = "big") -> PgmByteOrder:
    """Decide the byte order of 16-bit PGM samples holding values 0..``max_value``.

    Parameters
    ----------
    samples : bytes-like or ndarray of uint8
        The samples, 2 bytes each (the file after its header).
    max_value : int
        The largest valid value (2047 for raw depth, 1023 for IR).
    default : str
        ``big`` or ``little``: the order taken when the counts do not decide.

    Returns
    -------
    PgmByteOrder
        The order with fewer samples above ``max_value``; ``default`` on a tie.
    """
    if default not in ("big", "little"):
        raise ArgumentError(f"default: expected 'big' or 'little', found {default!r}")
    b = (np.ascontiguousarray(samples, dtype=np.uint8).reshape(-1) if isinstance(samples, np.ndarray)
         else np.frombuffer(samples, dtype=np.uint8))
    if b.size % 2:
        raise RecordingError(f"16-bit samples: expected an even number of bytes, found {b.size}")
    big = b.view(">u2")
    over_big = int(np.count_nonzero(big > max_value))
    over_little = int(np.count_nonzero(b.view("<u2") > max_value))
    if over_big != over_little:
        order = "big" if over_big < over_little else "little"
        reason = (f"{min(over_big, over_little)} samples above {max_value} read {order}-endian, "
                  f"{max(over_big, over_little)} read the other way")
        return PgmByteOrder(order, over_big, over_little, False, reason)
    reason = (f"every sample is ≤ {max_value} read either way" if over_big == 0
              else f"{over_big} samples above {max_value} read either way")
    return PgmByteOrder(default, over_big, over_little, True, f"{reason}: took the default, {default}-endian")
