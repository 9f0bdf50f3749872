"""Reading a recording: ``INDEX.txt``, ``kinectnet.yaml`` and every listed file checked up front
(:func:`read_recording`).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from calib import yaml_checks as yc
from hardware.device import STREAMS, AccelReading
from hardware.errors import RecordingError
from hardware.recording.device_json import _read_device_json
from hardware.recording.entries import RecordedAccel, RecordedFrame, Recording, _read_dump
from hardware.recording.names import (FORMAT_VERSION, INDEX_NAME, META_NAME, _FAKENECT_LETTERS, _MOTOR_STATES, _UNKNOWN,
                                      _parse_name, _pnm_header)


# --- reading ------------------------------------------------------------------------------------
def _read_index(folder: Path) -> list[tuple[str, int]]:
    """INDEX.txt's file names with their 1-based line numbers (blank lines skipped)."""
    p = folder / INDEX_NAME
    if not p.is_file():
        raise RecordingError(f"{folder}: not a recording: expected {INDEX_NAME} (fakenect's index), "
                             f"found {'a folder' if p.is_dir() else 'none'}")
    try:
        text = p.read_bytes().decode("utf-8")
    except OSError as e:
        raise RecordingError(f"{p}: cannot read ({e.strerror or e})") from e
    except UnicodeDecodeError as e:
        raise RecordingError(f"{p}: expected text, one file name a line; found undecodable bytes at byte "
                             f"{e.start}") from e
    out = []
    for n, line in enumerate(text.split("\n"), start=1):
        name = line.strip()
        if not name:
            continue
        if "/" in name or "\\" in name:
            raise RecordingError(f"{p} line {n}: expected a file name in the folder, found a path {name!r}")
        out.append((name, n))
    return out


class _Meta:
    """Checks of kinectnet.yaml, each error naming the file and key path."""

    TOP_REQUIRED = ("kinectnet_recording", "files")
    TOP_OPTIONAL = ("serial", "sensor", "model", "calibration", "calibration_source", "pgm_byte_order")
    FRAME_KEYS = ("file", "host_time_s", "sequence", "projector", "projector_covered", "lamps", "accel")
    ACCEL_KEYS = ("file", "host_time_s", "accel")

    def __init__(self, path: Path):
        self.source = str(path)

    def err(self, key: str, msg: str) -> RecordingError:
        """The error for ``key`` of this index file, its message prefixed by file and key path."""
        return RecordingError(f"{self.source}: {key or '(top level)'}: {msg}")

    def keys(self, d, key: str, required, optional=()) -> dict:
        """``d`` as a mapping with every required key and no unknown one; raises RecordingError."""
        if not isinstance(d, dict):
            raise self.err(key, f"expected a mapping, found {yc.describe(d)}")
        missing = [k for k in required if k not in d]
        unknown = [k for k in d if k not in required and k not in optional]
        if missing or unknown:
            raise self.err(key, (f"missing key(s) {missing}" if missing else f"unknown key(s) {unknown}")
                           + f"; expected keys {list(required) + list(optional)}")
        return d

    def opt_str(self, v, key: str) -> str | None:
        """``v`` as a string or None; raises RecordingError."""
        if v is not None and not isinstance(v, str):
            raise self.err(key, f"expected a string or null, found {yc.describe(v)} (quote it)")
        return v

    def opt_bool(self, v, key: str) -> bool | None:
        """``v`` as true, false or None; raises RecordingError."""
        if v is not None and not isinstance(v, bool):
            raise self.err(key, f"expected true, false or null, found {yc.describe(v)}")
        return v

    def number(self, v, key: str) -> float:
        """``v`` as a finite float (not a bool); raises RecordingError."""
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise self.err(key, f"expected a finite number, found {yc.describe(v)}")
        return float(v)

    def count(self, v, key: str) -> int:
        """``v`` as an integer ≥ 0 (not a bool); raises RecordingError."""
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise self.err(key, f"expected an integer ≥ 0, found {yc.describe(v)}")
        return v

    def accel(self, v, key: str, allow_none: bool) -> AccelReading | None:
        """``v`` as an AccelReading (three int16 counts, tilt in degrees, motor state) or None where allowed;
        raises RecordingError."""
        if v is None and allow_none:
            return None
        d = self.keys(v, key, ("counts",), ("tilt_deg", "motor_status"))
        c = d["counts"]
        if (not isinstance(c, list) or len(c) != 3
                or not all(isinstance(x, int) and not isinstance(x, bool) and -32768 <= x <= 32767 for x in c)):
            raise self.err(f"{key}.counts", f"expected three int16 counts [x, y, z], found {yc.describe(c)}")
        tilt = d.get("tilt_deg")
        tilt = float("nan") if tilt is None else self.number(tilt, f"{key}.tilt_deg")
        status = d.get("motor_status", _UNKNOWN)
        if status not in _MOTOR_STATES:
            raise self.err(f"{key}.motor_status", f"expected one of {list(_MOTOR_STATES)}, found "
                                                  f"{yc.describe(status)}")
        return AccelReading(np.array(c, dtype=np.int64), tilt, status)




def _load_yaml(raw: bytes, path: Path):
    return yc.parse_yaml_bytes(raw, str(path), RecordingError)[0]


def _read_meta(folder: Path) -> dict | None:
    p = folder / META_NAME
    if not p.exists():
        return None
    m = _Meta(p)
    try:
        raw = p.read_bytes()
    except OSError as e:
        raise RecordingError(f"{p}: cannot read ({e.strerror or e})") from e
    data = _load_yaml(raw, p)
    d = m.keys(data, "", m.TOP_REQUIRED, m.TOP_OPTIONAL)
    v = d["kinectnet_recording"]
    if v != FORMAT_VERSION or isinstance(v, bool):
        raise m.err("kinectnet_recording", f"expected format version {FORMAT_VERSION}, found {yc.describe(v)}"
                    + (" (written by a newer kinectnet?)" if isinstance(v, int) and v > FORMAT_VERSION else ""))
    out = {k: m.opt_str(d.get(k), k) for k in ("serial", "sensor", "model", "calibration", "calibration_source")}
    cal = out["calibration"]
    if cal is not None and (not cal or "/" in cal or "\\" in cal or cal in (".", "..")):
        raise m.err("calibration", f"expected the name of a file in the recording folder, found {cal!r}")
    order = d.get("pgm_byte_order")
    if order not in (None, "big", "little"):
        raise m.err("pgm_byte_order", f"expected big, little or null, found {yc.describe(order)}")
    out["pgm_byte_order"] = order
    files = d["files"]
    if not isinstance(files, list):
        raise m.err("files", f"expected a list of file entries, found {yc.describe(files)}")
    entries, seen = [], set()
    for i, e in enumerate(files):
        key = f"files[{i}]"
        name = e.get("file") if isinstance(e, dict) else None
        if not isinstance(name, str):
            raise m.err(f"{key}.file", f"expected a file name, found {yc.describe(name)}")
        kind, _, _ = _parse_name(name, f"{m.source}: {key}")
        if name in seen:
            raise m.err(key, f"file {name!r} is listed twice")
        seen.add(name)
        if kind.stream is None:
            m.keys(e, key, m.ACCEL_KEYS)
            entries.append({"file": name, "host_time_s": m.number(e["host_time_s"], f"{key}.host_time_s"),
                            "accel": m.accel(e["accel"], f"{key}.accel", allow_none=False)})
        else:
            m.keys(e, key, ("file", "host_time_s", "sequence"), m.FRAME_KEYS[3:])
            entries.append({"file": name, "host_time_s": m.number(e["host_time_s"], f"{key}.host_time_s"),
                            "sequence": m.count(e["sequence"], f"{key}.sequence"),
                            **{k: m.opt_bool(e.get(k), f"{key}.{k}") for k in ("projector", "projector_covered",
                                                                               "lamps")},
                            "accel": m.accel(e.get("accel"), f"{key}.accel", allow_none=True)})
    out["files"] = entries
    return out


def read_recording(path) -> Recording:
    """Read a recording folder and check it whole: ``INDEX.txt``, ``kinectnet.yaml`` (if any),
    and every listed file's presence, header and size; accelerometer dumps are decoded, images
    are decoded later (:meth:`RecordedFrame.load`).

    Parameters
    ----------
    path : str or os.PathLike
        The folder.

    Returns
    -------
    Recording

    Raises
    ------
    RecordingError
        No such folder or no ``INDEX.txt``; a line of ``INDEX.txt`` that is not a known file
        type, names a missing file, or is listed twice; a file with a bad header or the wrong
        size; ``kinectnet.yaml`` off its schema or disagreeing with ``INDEX.txt``; a listed
        calibration file missing; ``device.json`` (where there is one) not JSON or without its
        depth parameters, or with parameters out of range. Each message names the file and the
        line or key.
    """
    folder = Path(path)
    if not folder.is_dir():
        raise RecordingError(f"{folder}: expected a recording folder, found "
                             f"{'a file' if folder.exists() else 'nothing'}")
    index = _read_index(folder)
    meta = _read_meta(folder)
    depth_parameters = _read_device_json(folder)
    line_of = {}
    for name, n in index:
        where = f"{folder / INDEX_NAME} line {n}"
        _parse_name(name, where)
        if name in line_of:
            raise RecordingError(f"{where}: {name!r} is listed twice (first at line {line_of[name]})")
        line_of[name] = n

    if meta is None:
        listing = [(name, f"{folder / INDEX_NAME} line {n}", None) for name, n in index]
    else:
        meta_names = [e["file"] for e in meta["files"]]
        without_ir = [n for n in meta_names if n[0] in _FAKENECT_LETTERS]
        names = [name for name, _ in index]
        if names != without_ir and names != meta_names:
            raise RecordingError(_index_mismatch(folder, index, without_ir))
        listing = [(e["file"], (f"{folder / INDEX_NAME} line {line_of[e['file']]}" if e["file"] in line_of
                                else f"{folder / META_NAME} files[{i}]"), e) for i, e in enumerate(meta["files"])]

    default_order = meta["pgm_byte_order"] if meta is not None and meta["pgm_byte_order"] else "little"
    entries, per_stream = [], {s: 0 for s in STREAMS}
    for i, (name, where, e) in enumerate(listing):
        kind, t, ts = _parse_name(name, where)
        p = folder / name
        if not p.is_file():
            raise RecordingError(f"{where}: {name} is listed but {'is a folder' if p.is_dir() else 'missing'} "
                                 f"in {folder}")
        host_time = e["host_time_s"] if e is not None else t
        if kind.stream is None:
            reading = _read_dump(p, where)
            if e is not None:
                if not np.array_equal(e["accel"].counts, reading.counts):
                    raise RecordingError(f"{where}: {name}: the dump holds counts {reading.counts.tolist()}, "
                                         f"{META_NAME} says {e['accel'].counts.tolist()}")
                reading = e["accel"]
            entries.append(RecordedAccel(name, i, where, host_time, ts, reading))
            continue
        offset = _pnm_header(p, kind, where)
        seq = per_stream[kind.stream]
        per_stream[kind.stream] += 1
        if e is not None:
            flags = dict(projector=e["projector"], projector_covered=e["projector_covered"], lamps=e["lamps"],
                         accel=e["accel"])
            seq = e["sequence"]
        else:
            # fakenect recorded depth with the projector on (depth needs it); nothing else is known.
            flags = dict(projector=True if kind.stream == "depth" else None)
        entries.append(RecordedFrame(name, kind.stream, i, where, host_time, ts, seq, path=p,
                                     _offset=offset, _default_order=default_order, **flags))

    calibration = None
    if meta is not None and meta["calibration"] is not None:
        calibration = folder / meta["calibration"]
        if not calibration.is_file():
            raise RecordingError(f"{folder / META_NAME}: calibration: lists {meta['calibration']!r}, "
                                 f"which is missing in {folder}")
    get = (lambda k: meta[k]) if meta is not None else (lambda k: None)
    return Recording(folder, get("serial") or _UNKNOWN, get("model") or _UNKNOWN, get("sensor"), calibration,
                     tuple(entries), meta is not None, get("pgm_byte_order"), depth_parameters)


def _index_mismatch(folder: Path, index, without_ir) -> str:
    for (name, n), want in zip(index, without_ir):
        if name != want:
            return (f"{folder / INDEX_NAME} line {n}: lists {name!r} where {META_NAME}'s files give {want!r} "
                    f"(INDEX.txt must list {META_NAME}'s files in the same order, without or with the i- files)")
    return (f"{folder / INDEX_NAME} lists {len(index)} files, {META_NAME}'s files without the i- files are "
            f"{len(without_ir)}: they must be the same list in the same order")
