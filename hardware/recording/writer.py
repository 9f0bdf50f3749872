"""Writing a recording, all or nothing (:class:`RecordingWriter`; docs/hardware.md, "Recordings").
"""
from __future__ import annotations

import math
import os
import shutil
import sys
from pathlib import Path

import numpy as np

from calib import yaml_checks as yc
from calib.atomic import fsync_dir
from calib.errors import OutputError
from hardware.device import STREAMS, AccelReading, Frame
from hardware.errors import RecordingError
from hardware.protocol import DepthParameters
from calib.output_folder import PartialFolderWriter, os_reason as _reason
from sim.bayer import demosaic_grbg
from hardware.recording.device_json import _ZERO_PLANE_KEYS, _checked_depth_parameters, _device_json
from hardware.recording.names import (CALIBRATION_NAME, DEVICE_NAME, FORMAT_VERSION, INDEX_NAME, META_NAME, _ACCEL_DUMP,
                                      _FAKENECT_LETTERS, _LETTER_OF_STREAM, _MOTOR_CODES, _MOTOR_STATES, _U32_MAX,
                                      _UNKNOWN, file_name)


# --- writing ------------------------------------------------------------------------------------
def _encode_accel(reading: AccelReading, where: str) -> tuple[bytes, dict]:
    """(dump bytes, kinectnet.yaml mapping) of a reading; RecordingError if it cannot be stored."""
    if not isinstance(reading, AccelReading):
        raise RecordingError(f"{where}: expected an AccelReading, found {type(reading).__name__}")
    c = np.asarray(reading.counts)
    if c.shape != (3,) or not (np.issubdtype(c.dtype, np.integer) or np.all(np.mod(c, 1) == 0)):
        raise RecordingError(f"{where}: expected three integer accelerometer counts, found {c!r}")
    counts = [int(v) for v in c]
    if not all(-32768 <= v <= 32767 for v in counts):
        raise RecordingError(f"{where}: accelerometer counts must fit int16, found {counts}")
    status = reading.motor_status
    if status not in _MOTOR_STATES:
        raise RecordingError(f"{where}: motor status must be one of {list(_MOTOR_STATES)}, found {status!r}")
    tilt = float(reading.tilt_deg)
    # The dump holds half degrees in an int8; NaN (no motor) and anything else it cannot hold go
    # in as 0, with the exact value in kinectnet.yaml.
    raw_tilt = int(round(2 * tilt)) if math.isfinite(tilt) and -128 <= round(2 * tilt) <= 127 else 0
    dump = _ACCEL_DUMP.pack(*counts, raw_tilt, _MOTOR_CODES.get(status, 0))
    return dump, {"counts": counts, "tilt_deg": tilt if math.isfinite(tilt) else None, "motor_status": status}


class RecordingWriter(PartialFolderWriter):
    """Writes one device's recording, all or nothing. Use as a context manager::

        with RecordingWriter(out, serial=dev.serial, sensor="K1", model=dev.model,
                             depth_parameters=depth_parameters_of(dev)) as rec:
            rec.add(device.read_frame("depth"))
            rec.add_accel(device.accelerometer(), time.monotonic(), last_timestamp)

    On leaving the ``with`` block normally the folder is put in place; on an exception (Ctrl-C
    included: catch KeyboardInterrupt inside the block to keep a recording stopped that way) the
    partial folder is removed and an existing folder is untouched. That life cycle is
    :class:`calib.output_folder.PartialFolderWriter`'s.

    Parameters
    ----------
    path : str or os.PathLike
        The recording folder to create.
    serial : str, optional
        The device's serial; by default the first frame's. Every frame must have it.
    sensor : str, optional
        The rig's name for the device; by default the first frame's that has one.
    model : str
        ``1414``, ``1473``, ``K4W``, … (``unknown`` by default).
    calibration_file : str or os.PathLike, optional
        A Kinect calibration YAML (:mod:`calib.calibration_files`), copied in as
        ``calibration.yaml`` after it has been checked.
    pgm_byte_order : str, optional
        ``little`` or ``big``: how 16-bit PGM samples are written. Default: the host's
        (``sys.byteorder``), as fakenect's ``record`` writes and its player reads them; ``big``
        is the PGM standard's, for other PGM readers (fakenect's player on x86 would then see
        every sample byte-swapped). ``kinectnet.yaml`` says which was used.
    depth_parameters : hardware.protocol.DepthParameters, optional
        The device's depth parameters (:func:`depth_parameters_of`), written to ``device.json``
        as fakenect's ``record`` writes them; without them there is no ``device.json``.
    overwrite : bool
        Replace an existing non-empty folder (else OutputError).

    Raises
    ------
    OutputError
        On opening: the target is a file or a non-empty folder (without ``overwrite``), or
        cannot be created. On writing or closing: a failed write.
    calib.errors.CalibrationFileError
        ``calibration_file`` is missing or not a Kinect calibration YAML.
    RecordingError
        A ``pgm_byte_order`` other than ``big`` / ``little``, or ``depth_parameters`` that are
        not DepthParameters or out of range (what the reader would refuse).
    """

    # How the messages name this writer's output (PartialFolderWriter).
    _what = "recording"
    _folder = "recording folder"
    _a_what = "a recording"
    _writer = "recording writer"
    _kind = "recording"

    def __init__(self, path, *, serial: str | None = None, sensor: str | None = None, model: str = _UNKNOWN,
                 calibration_file=None, pgm_byte_order: str | None = None,
                 depth_parameters: DepthParameters | None = None, overwrite: bool = False):
        super().__init__(path, overwrite=overwrite, inputs=() if calibration_file is None else (calibration_file,))
        for name, v in (("serial", serial), ("sensor", sensor)):
            if v is not None and not isinstance(v, str):
                raise RecordingError(f"recording {self.path}: {name} must be a string, found {v!r}")
        if not isinstance(model, str):
            raise RecordingError(f"recording {self.path}: model must be a string, found {model!r}")
        self.serial = serial
        self.sensor = sensor
        self.model = model
        self.calibration_file = None if calibration_file is None else Path(calibration_file)
        if self.calibration_file is not None:
            from calib.calibration_files import load_kinect_calibration
            load_kinect_calibration(self.calibration_file)   # refuse a bad file before recording
        order = sys.byteorder if pgm_byte_order is None else pgm_byte_order
        if order not in ("big", "little"):
            raise RecordingError(f"recording {self.path}: pgm_byte_order must be 'big' or 'little', found {order!r}")
        self.pgm_byte_order = order
        if depth_parameters is not None:
            if not isinstance(depth_parameters, DepthParameters):
                raise RecordingError(f"recording {self.path}: depth_parameters must be "
                                     f"hardware.protocol.DepthParameters, found {type(depth_parameters).__name__}")
            # The checks the reader makes, so that what is written reads back.
            _checked_depth_parameters({f: getattr(depth_parameters, f) for _, f in _ZERO_PLANE_KEYS},
                                      depth_parameters.const_shift, f"recording {self.path}",
                                      lambda f: f"depth_parameters.{f}")
        self.depth_parameters = depth_parameters
        self.entries: list[dict] = []
        self._names: set[str] = set()
        self._written: list[Path] = []
        self._index = None

    # --- life cycle (PartialFolderWriter), with INDEX.txt open from start to end -------------
    def open(self) -> "RecordingWriter":
        """Check the target and create the partial folder (called by ``with``)."""
        if self.partial_path is not None:
            return self
        if self._closed:
            raise OutputError(f"recording writer for {self.path} is already closed")
        super().open()
        return self

    def _fill(self, partial: Path) -> None:
        try:
            self._index = open(partial / INDEX_NAME, "w", encoding="ascii", newline="\n")
            if self.depth_parameters is not None:
                # At the start, as record.c does once the device is open: what a crash leaves
                # is a fakenect recording that converts to mm.
                (partial / DEVICE_NAME).write_bytes(_device_json(self.depth_parameters))
                self._written.append(partial / DEVICE_NAME)
            if self.calibration_file is not None:
                shutil.copyfile(self.calibration_file, partial / CALIBRATION_NAME)
                self._written.append(partial / CALIBRATION_NAME)
        except OSError as e:
            raise OutputError(f"cannot write the recording {self.path} (in {partial}): {_reason(e)}") from e

    def abort(self) -> None:
        """Remove the partial folder (and parents the writer created); the target is untouched."""
        if self._index is not None:
            try:
                self._index.close()
            except OSError:
                pass
            self._index = None
        super().abort()

    def close(self) -> Path:
        """Write ``kinectnet.yaml``, make every file durable and put the folder in place.

        Returns
        -------
        Path
            The recording's path.
        """
        try:
            return super().close()
        except OutputError:
            raise
        except OSError as e:   # the partial folder is gone already (PartialFolderWriter.close)
            raise OutputError(f"cannot finish the recording {self.path}: {_reason(e)}") from e

    def _finish(self, partial: Path) -> None:
        self._index.close()
        self._index = None
        meta = {"kinectnet_recording": FORMAT_VERSION, "serial": self.serial, "sensor": self.sensor,
                "model": self.model,
                "calibration": CALIBRATION_NAME if self.calibration_file is not None else None,
                "calibration_source": self.calibration_file.name if self.calibration_file is not None else None,
                "pgm_byte_order": self.pgm_byte_order,
                "files": self.entries}
        text = yc.safe_dump(meta, sort_keys=False, default_flow_style=None, width=200,
                         allow_unicode=True)
        self._write(META_NAME, text.encode("utf-8"))
        # fsync'ed once here rather than per frame, so that recording keeps up with the streams.
        for p in [*self._written, partial / INDEX_NAME]:
            fd = os.open(p, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        fsync_dir(partial)

    # --- adding -----------------------------------------------------------------------------
    def _write(self, name: str, data: bytes) -> None:
        p = self.partial_path / name
        try:
            with open(p, "wb") as f:
                f.write(data)
        except OSError as e:
            raise OutputError(f"cannot write {name} of the recording {self.path} (in {self.partial_path}): "
                              f"{_reason(e)}") from e
        self._written.append(p)

    def _name(self, letter: str, host_time_s, timestamp, where: str) -> str:
        if isinstance(host_time_s, bool) or not isinstance(host_time_s, (int, float, np.floating, np.integer)) \
                or not math.isfinite(host_time_s) or host_time_s < 0:
            raise RecordingError(f"{where}: host time must be a finite number of seconds ≥ 0 (it goes in "
                                 f"the file name), found {host_time_s!r}")
        if isinstance(timestamp, bool) or not isinstance(timestamp, (int, np.integer)) \
                or not 0 <= int(timestamp) <= _U32_MAX:
            raise RecordingError(f"{where}: timestamp must be an integer 0..{_U32_MAX} (the device's u32), "
                                 f"found {timestamp!r}")
        name = file_name(letter, float(host_time_s), int(timestamp))
        if name in self._names:
            raise RecordingError(f"{where}: its file name {name} is taken by an earlier entry (same type, host "
                                 f"time to the µs and timestamp); fakenect names cannot tell them apart")
        return name

    def _list(self, name: str, entry: dict) -> None:
        if name[0] in _FAKENECT_LETTERS:   # INDEX.txt: fakenect's types only
            try:
                self._index.write(name + "\n")
                self._index.flush()
            except OSError as e:
                raise OutputError(f"cannot write {INDEX_NAME} of the recording {self.path}: {_reason(e)}") from e
        self._names.add(name)
        self.entries.append(entry)

    def add(self, frame: Frame) -> str:
        """Add one frame.

        Parameters
        ----------
        frame : hardware.device.Frame
            ``depth`` (480, 640) uint16 ≤ 2047, ``ir`` (488, 640) uint16 ≤ 1023 or ``rgb_bayer``
            (480, 640) uint8 GRBG; ``host_time_s`` ≥ 0; ``timestamp`` 0..2³²−1.

        Returns
        -------
        str
            The file name it was written as.

        Raises
        ------
        RecordingError
            An unknown stream, an array of the wrong shape, dtype or range, another device's
            serial, a bad time or timestamp, or a file name already taken.
        OutputError
            A failed write.
        """
        self._require_open()
        where = f"recording {self.path}, entry {len(self.entries)}"
        if not isinstance(frame, Frame):
            raise RecordingError(f"{where}: expected a hardware.device.Frame, found {type(frame).__name__}")
        where = f"{where} ({frame.stream} frame {frame.sequence})"
        if frame.stream not in STREAMS:
            raise RecordingError(f"{where}: unknown stream {frame.stream!r}; expected one of {list(STREAMS)}")
        spec = STREAMS[frame.stream]
        a = frame.data
        if not isinstance(a, np.ndarray) or a.shape != spec.shape or a.dtype != spec.dtype:
            found = f"{a.dtype} {a.shape}" if isinstance(a, np.ndarray) else type(a).__name__
            raise RecordingError(f"{where}: expected a {np.dtype(spec.dtype)} array {spec.shape}, found {found}")
        if a.size and int(a.max()) > spec.max_value:
            raise RecordingError(f"{where}: values must be ≤ {spec.max_value}, found {int(a.max())}")
        if self.serial is None:
            self.serial = frame.serial
        elif frame.serial != self.serial:
            raise RecordingError(f"{where}: a recording holds one device: expected serial {self.serial}, "
                                 f"found {frame.serial}")
        if self.sensor is None and frame.sensor is not None:
            self.sensor = frame.sensor
        for k in ("projector", "projector_covered", "lamps"):
            v = getattr(frame, k)
            if v is not None and not isinstance(v, (bool, np.bool_)):
                raise RecordingError(f"{where}: {k} must be True, False or None, found {v!r}")
        accel = None if frame.accel is None else _encode_accel(frame.accel, f"{where}, accel")[1]
        if isinstance(frame.sequence, bool) or not isinstance(frame.sequence, (int, np.integer)) or frame.sequence < 0:
            raise RecordingError(f"{where}: sequence must be an integer ≥ 0, found {frame.sequence!r}")
        letter = _LETTER_OF_STREAM[frame.stream]
        name = self._name(letter, frame.host_time_s, frame.timestamp, where)
        w, h = spec.shape[1], spec.shape[0]
        if frame.stream == "rgb_bayer":
            rgb = demosaic_grbg(a)
            # Keep each pixel's own sample in its channel, so the mosaic comes back bit for bit.
            rgb[0::2, 0::2, 1] = a[0::2, 0::2]
            rgb[0::2, 1::2, 0] = a[0::2, 1::2]
            rgb[1::2, 0::2, 2] = a[1::2, 0::2]
            rgb[1::2, 1::2, 1] = a[1::2, 1::2]
            data = f"P6 {w} {h} 255\n".encode("ascii") + rgb.tobytes()
        else:
            data = (f"P5 {w} {h} 65535\n".encode("ascii")
                    + a.astype("<u2" if self.pgm_byte_order == "little" else ">u2").tobytes())
        self._write(name, data)
        self._list(name, {"file": name, "host_time_s": float(frame.host_time_s), "sequence": int(frame.sequence),
                          **{k: (None if getattr(frame, k) is None else bool(getattr(frame, k)))
                             for k in ("projector", "projector_covered", "lamps")},
                          "accel": accel})
        return name

    def add_accel(self, reading: AccelReading, host_time_s: float, timestamp: int) -> str:
        """Add an accelerometer reading (an ``a`` dump).

        Parameters
        ----------
        reading : AccelReading
            Counts must fit int16; the tilt is stored in half degrees in the dump (exact, NaN
            included, in ``kinectnet.yaml``).
        host_time_s : float
            When it was read (s, ≥ 0).
        timestamp : int
            The device timestamp of the last frame before it (fakenect's convention), 0..2³²−1.

        Returns
        -------
        str
            The file name it was written as.
        """
        self._require_open()
        where = f"recording {self.path}, entry {len(self.entries)} (accelerometer)"
        dump, accel = _encode_accel(reading, where)
        name = self._name("a", host_time_s, timestamp, where)
        self._write(name, dump)
        self._list(name, {"file": name, "host_time_s": float(host_time_s), "accel": accel})
        return name
