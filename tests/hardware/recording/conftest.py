"""Shared by the tests of hardware.recording: a short synthetic session (no renders), the writer that
records it, the recording it makes, and a fakenect folder made by hand (no RecordingWriter).
The helpers are imported from here: ``from tests.hardware.recording.conftest import ...``."""
import json
import struct

import numpy as np
import pytest

from calib.calibration_files import save_kinect_calibration
from hardware.device import AccelReading, Frame
from hardware.protocol import DepthParameters
from hardware.recording import DEVICE_NAME, INDEX_NAME, RecordedFrame, RecordingWriter

SERIAL = "A00366A08793039A"


def _depth(rng):
    """Random 11-bit raw depth with 10 % no-data (2047) pixels."""
    d = rng.integers(0, 2048, (480, 640), dtype=np.uint16)
    d[rng.random((480, 640)) < 0.1] = 2047
    return d


def _session(seed=0):
    """A short synthetic session: (kind, payload) in capture order; kind 'frame' or 'accel'."""
    rng = np.random.default_rng(seed)
    level = AccelReading(np.array([3, 819, -12]), 0.0, "stopped")
    out = []
    t, ts = 1_700_000_000.123456789, 4_000_000_000
    for i in range(3):
        out.append(("frame", Frame("depth", _depth(rng), ts + 100 * i, t + i / 30, i, SERIAL, "K1",
                                   projector=True, projector_covered=False, lamps=None,
                                   accel=level if i == 1 else None)))
        out.append(("accel", (AccelReading(np.array([3 + i, 819, -12]), 1.5 * i, "moving" if i else "stopped"),
                              t + i / 30 + 0.004, ts + 100 * i)))
    for i in range(2):
        out.append(("frame", Frame("ir", rng.integers(0, 1024, (488, 640), dtype=np.uint16), 1000 + i,
                                   t + 1 + i / 30, i, SERIAL, "K1", projector=False, projector_covered=True,
                                   lamps=True)))
        out.append(("frame", Frame("rgb_bayer", rng.integers(0, 256, (480, 640), dtype=np.uint8), 2000 + i,
                                   t + 2 + i / 30, i, SERIAL, "K1")))
    out.append(("accel", (AccelReading(np.array([-5, 800, 30])), t + 3, 2001)))   # no motor: tilt NaN
    return out


def _write(path, session, **kw):
    kw.setdefault("serial", SERIAL)
    kw.setdefault("sensor", "K1")
    kw.setdefault("model", "1414")
    with RecordingWriter(path, **kw) as w:
        for kind, p in session:
            w.add(p) if kind == "frame" else w.add_accel(*p)
    return path


@pytest.fixture(scope="module")
def session():
    return _session()


@pytest.fixture(scope="module")
def calibration_file(tmp_path_factory, k1):
    return save_kinect_calibration(tmp_path_factory.mktemp("cal") / "k1_calibration.yaml", k1, name="K1",
                                   serial=SERIAL)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory, session, calibration_file):
    return _write(tmp_path_factory.mktemp("rec") / "session", session, calibration_file=calibration_file)


def _assert_same_frame(rf: RecordedFrame, f: Frame):
    assert rf.stream == f.stream
    a = rf.load()
    assert a.dtype == f.data.dtype and a.shape == f.data.shape
    np.testing.assert_array_equal(a, f.data)
    assert (rf.timestamp, rf.host_time_s, rf.sequence) == (f.timestamp, f.host_time_s, f.sequence)
    assert (rf.projector, rf.projector_covered, rf.lamps) == (f.projector, f.projector_covered, f.lamps)
    if f.accel is None:
        assert rf.accel is None
    else:
        assert rf.accel.counts.tolist() == f.accel.counts.tolist()
        assert (rf.accel.tilt_deg, rf.accel.motor_status) == (f.accel.tilt_deg, f.accel.motor_status)


# --- a plain fakenect recording -----------------------------------------------------------------
def _fakenect_folder(path, depth=None, header=b"P5 640 480 65535\n", seed=1):
    """A folder as fakenect's record writes it, made by hand (no RecordingWriter): host-order
    (little-endian) depth, an RGB PPM, accelerometer dumps with their padding byte.
    Returns (path, depth array, rgb array)."""
    rng = np.random.default_rng(seed)
    path.mkdir()
    d = _depth(rng)
    rgb = rng.integers(0, 256, (480, 640, 3), dtype=np.uint8)
    files = {
        "a-100.400000-0.dump": struct.pack("<3hbBi", -20, 830, 40, -4, 0xAB, 4),   # padding byte is junk
        "d-100.500000-77.pgm": header + (d.astype("<u2").tobytes() if depth is None else depth),
        "r-100.510000-78.ppm": b"P6 640 480 255\n" + rgb.tobytes(),
        "a-100.520000-78.dump": struct.pack("<3hbBi", -21, 831, 41, -6, 0, 0),
    }
    for name, data in files.items():
        (path / name).write_bytes(data)
    (path / INDEX_NAME).write_text("".join(n + "\n" for n in files))
    (path / DEVICE_NAME).write_text(json.dumps(FAKENECT_DEVICE_JSON, indent=4))
    return path, d, rgb


# device.json as fakenect's record writes it (record.c write_device_info): registration terms,
# pad_info and zero_plane_info inside reg_info, const_shift at the top; C floats printed %1.17g.
FAKENECT_DEVICE_JSON = {
    "reg_info": {"ax": -1211, "bx": 7, "cx": 2, "dx": 2, "ay": -86, "by": 1, "cy": 0, "dy": 39,
                 "dx_start": 1523, "dy_start": 3076, "dx_beta_start": 9408, "dy_beta_start": 3106,
                 "dx_beta_inc": 372, "dy_beta_inc": 157, "dxdx_start": 5432, "dxdy_start": -10,
                 "dydx_start": 2, "dydy_start": 5488, "dxdxdx_start": 144, "dydxdx_start": 8,
                 "dxdxdy_start": 1, "dydxdy_start": 0, "dydydx_start": 2, "dydydy_start": 0,
                 "pad_info": {"start_lines": 0, "end_lines": 0, "cropping_lines": 0},
                 "zero_plane_info": {"dcmos_emitter_distance": 7.5, "dcmos_rcmos_distance": 2.4000000953674316,
                                     "reference_distance": 120, "reference_pixel_size": 0.10419999808073044}},
    "const_shift": 200}


FAKENECT_PARAMETERS = DepthParameters(7.5, 2.4000000953674316, 120.0, 0.10419999808073044, 200)
