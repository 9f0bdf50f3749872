"""hardware.recording.writer: RecordingWriter's files follow fakenect, read back identical in either
byte order, and its checks (bad frames, byte order, depth parameters, all or nothing)."""
import math
import os
import struct
import sys

import numpy as np
import pytest
import yaml

from calib.errors import CalibrationFileError, OutputError
from hardware.device import AccelReading, Frame
from hardware.errors import RecordingError
from hardware.protocol import DepthParameters
from hardware.recording import (CALIBRATION_NAME, DEVICE_NAME, INDEX_NAME, META_NAME, RecordedAccel, RecordedFrame,
                                RecordingWriter, read_recording)
from tests.hardware.recording.conftest import SERIAL, _assert_same_frame, _write


def _assert_same_accel(ra: RecordedAccel, payload, exact_tilt=True):
    reading, host_time, ts = payload
    assert ra.reading.counts.tolist() == reading.counts.tolist()
    assert (ra.host_time_s, ra.timestamp) == (host_time, ts)
    if math.isnan(reading.tilt_deg):
        assert math.isnan(ra.reading.tilt_deg)
    else:
        assert ra.reading.tilt_deg == reading.tilt_deg
    assert ra.reading.motor_status == reading.motor_status


# --- written and read back ----------------------------------------------------------------------
def test_round_trip_is_identical(recorded, session, calibration_file):
    rec = read_recording(recorded)
    assert (rec.serial, rec.sensor, rec.model, rec.has_metadata) == (SERIAL, "K1", "1414", True)
    assert len(rec.entries) == len(session)
    for e, (kind, p) in zip(rec.entries, session):
        if kind == "frame":
            assert isinstance(e, RecordedFrame)
            _assert_same_frame(e, p)
        else:
            assert isinstance(e, RecordedAccel)
            _assert_same_accel(e, p)
    assert [e.index for e in rec.entries] == list(range(len(session)))
    assert rec.streams == ("depth", "ir", "rgb_bayer")
    assert [f.stream for f in rec.frames_of("ir")] == ["ir", "ir"]
    # The calibration was copied in and loads.
    assert rec.calibration_file == recorded / CALIBRATION_NAME
    assert rec.calibration_file.read_bytes() == calibration_file.read_bytes()
    kinect, meta = rec.load_calibration()
    assert meta["serial"] == SERIAL
    # No partial folder is left beside it.
    assert [p.name for p in recorded.parent.iterdir()] == [recorded.name]


def test_files_follow_fakenect(recorded, session):
    index = (recorded / INDEX_NAME).read_text().splitlines()
    # INDEX.txt: fakenect's own types only (d, r, a), in capture order.
    assert [n[0] for n in index] == ["d", "a", "d", "a", "d", "a", "r", "r", "a"]
    first = session[0][1]
    assert index[0] == f"d-{first.host_time_s:f}-{first.timestamp}.pgm" == "d-1700000000.123457-4000000000.pgm"
    d = (recorded / index[0]).read_bytes()
    assert d.startswith(b"P5 640 480 65535\n") and len(d) == 17 + 640 * 480 * 2
    # The host's byte order, as fakenect's record writes (and its player reads) them.
    np.testing.assert_array_equal(np.frombuffer(d[17:], "<u2" if sys.byteorder == "little" else ">u2")
                                  .reshape(480, 640), first.data)
    r = (recorded / index[6]).read_bytes()
    assert r.startswith(b"P6 640 480 255\n") and len(r) == 15 + 640 * 480 * 3
    a = (recorded / index[1]).read_bytes()
    assert struct.unpack("<3hbxi", a) == (3, 819, -12, 0, 0)      # freenect_raw_tilt_state, 12 bytes
    assert struct.unpack("<3hbxi", (recorded / index[3]).read_bytes()) == (4, 819, -12, 3,
                                                                           4)  # 1.5° = 3 half-degrees, moving
    # The IR frames are listed in kinectnet.yaml, in their place in the capture order.
    meta = yaml.safe_load((recorded / META_NAME).read_text())
    names = [e["file"] for e in meta["files"]]
    assert [n for n in names if not n.startswith("i-")] == index
    assert [n[0] for n in names] == ["d", "a", "d", "a", "d", "a", "i", "r", "i", "r", "a"]
    i = (recorded / names[6]).read_bytes()
    assert i.startswith(b"P5 640 488 65535\n") and len(i) == 17 + 640 * 488 * 2
    assert meta["pgm_byte_order"] == sys.byteorder and meta["calibration_source"] == "k1_calibration.yaml"
    assert not (recorded / DEVICE_NAME).exists()   # no depth parameters given: no device.json


# --- byte order ---------------------------------------------------------------------------------
@pytest.mark.parametrize("order", ["little", "big"])
def test_either_byte_order_written_reads_right(tmp_path, session, order):
    out = _write(tmp_path / order, session, pgm_byte_order=order)
    rec = read_recording(out)
    assert rec.pgm_byte_order == order
    d = rec.frames_of("depth")[0]
    raw = (out / d.file).read_bytes()
    assert raw.startswith(b"P5 640 480 65535\n")
    assert int.from_bytes(raw[17:19], order) == session[0][1].data[0, 0]
    bo = d.byte_order()
    other = {"little": bo.over_big, "big": bo.over_little}[order]
    assert bo.order == order and not bo.ambiguous and other > 0
    assert (bo.over_little if order == "little" else bo.over_big) == 0
    assert rec.frames_of("ir")[0].byte_order().order == order
    for rf, f in zip(rec.frames, [p for k, p in session if k == "frame"]):
        _assert_same_frame(rf, f)


def test_writer_refuses_an_unknown_byte_order(tmp_path):
    with pytest.raises(RecordingError, match=r"pgm_byte_order must be 'big' or 'little', found 'native'"):
        RecordingWriter(tmp_path / "x", pgm_byte_order="native")


# --- the writer's checks ------------------------------------------------------------------------
def test_writer_checks_depth_parameters(tmp_path):
    with pytest.raises(RecordingError, match=r"depth_parameters must be hardware\.protocol\.DepthParameters, "
                                             r"found dict"):
        RecordingWriter(tmp_path / "x", depth_parameters={"const_shift": 200})
    with pytest.raises(RecordingError, match=r"depth_parameters\.reference_pixel_size_mm: expected a number > 0"):
        RecordingWriter(tmp_path / "x", depth_parameters=DepthParameters(7.5, 2.4, 120.0, 0.0, 200))
    with pytest.raises(RecordingError, match=r"depth_parameters\.const_shift: expected an integer 0\.\.65535"):
        RecordingWriter(tmp_path / "x", depth_parameters=DepthParameters(7.5, 2.4, 120.0, 0.1, -1))


def test_writer_rejects_bad_frames(tmp_path):
    good = np.zeros((480, 640), np.uint16)
    with RecordingWriter(tmp_path / "w", serial=SERIAL) as w:
        with pytest.raises(RecordingError, match=r"expected a uint16 array \(480, 640\), found float64"):
            w.add(Frame("depth", good.astype(float), 1, 1.0, 0, SERIAL))
        with pytest.raises(RecordingError, match=r"expected a uint16 array \(488, 640\)"):
            w.add(Frame("ir", good, 1, 1.0, 0, SERIAL))
        with pytest.raises(RecordingError, match=r"values must be ≤ 1023, found 2000"):
            w.add(Frame("ir", np.full((488, 640), 2000, np.uint16), 1, 1.0, 0, SERIAL))
        with pytest.raises(RecordingError, match="expected serial A00366A08793039A, found B"):
            w.add(Frame("depth", good, 1, 1.0, 0, "B"))
        with pytest.raises(RecordingError, match="host time must be a finite number"):
            w.add(Frame("depth", good, 1, -1.0, 0, SERIAL))
        with pytest.raises(RecordingError, match="timestamp must be an integer"):
            w.add(Frame("depth", good, 2 ** 32, 1.0, 0, SERIAL))
        with pytest.raises(RecordingError, match="counts must fit int16"):
            w.add_accel(AccelReading(np.array([0, 40000, 0])), 1.0, 1)
        w.add(Frame("depth", good, 1, 1.0, 0, SERIAL))
        with pytest.raises(RecordingError, match="file name d-1.000000-1.pgm is taken"):
            w.add(Frame("depth", good, 1, 1.0000001, 1, SERIAL))
    assert len(read_recording(tmp_path / "w")) == 1   # the rejected frames left nothing behind


def test_writer_is_all_or_nothing(tmp_path, session):
    out = tmp_path / "rec"
    with pytest.raises(KeyError):
        with RecordingWriter(out, serial=SERIAL) as w:
            w.add(session[0][1])
            raise KeyError("interrupted")
    assert not out.exists() and os.listdir(tmp_path) == []
    _write(out, session[:2])
    with pytest.raises(OutputError, match="exists and is not empty"):
        RecordingWriter(out, serial=SERIAL).open()
    _write(out, session[:4], overwrite=True)
    assert len(read_recording(out).entries) == 4
    assert sorted(os.listdir(tmp_path)) == ["rec"]
    with pytest.raises(CalibrationFileError):
        RecordingWriter(tmp_path / "other", calibration_file=tmp_path / "no_such.yaml")
