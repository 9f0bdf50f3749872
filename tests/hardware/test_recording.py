"""hardware.recording: fakenect-layout recordings written and read, byte orders, our extras, and
ReplayDevice playing them through the Device interface. Synthetic arrays only (no renders)."""
import json
import math
import os
import struct
import sys

import numpy as np
import pytest
import yaml

from calib.calibration_files import save_kinect_calibration
from calib.errors import CalibrationFileError, OutputError
from calib.kinect import DepthModel
from hardware.device import AccelReading, Frame
from hardware.errors import FrameTimeout, RecordingError, StreamError
from hardware.protocol import DepthParameters
from hardware.recording import (CALIBRATION_NAME, DEVICE_NAME, INDEX_NAME, META_NAME, RecordedAccel, RecordedFrame,
                                RecordingWriter, ReplayDevice, depth_parameters_of, detect_pgm_byte_order,
                                read_recording)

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


def test_colour_files_hold_rgb_whose_samples_are_the_mosaic(recorded, session):
    rec = read_recording(recorded)
    rf = rec.frames_of("rgb_bayer")[0]
    rgb = rf.load_rgb()
    bayer = [p for k, p in session if k == "frame" and p.stream == "rgb_bayer"][0].data
    assert rgb.shape == (480, 640, 3)
    np.testing.assert_array_equal(rgb[0::2, 0::2, 1], bayer[0::2, 0::2])   # G on even rows
    np.testing.assert_array_equal(rgb[0::2, 1::2, 0], bayer[0::2, 1::2])   # R
    np.testing.assert_array_equal(rgb[1::2, 0::2, 2], bayer[1::2, 0::2])   # B
    assert rgb[0::2, 0::2, 0].any()   # the other channels are interpolated, not left empty
    with pytest.raises(StreamError):
        rf.byte_order()
    with pytest.raises(StreamError):
        rec.frames_of("depth")[0].load_rgb()


def test_iter_frames_gives_frames_in_order(recorded, session):
    rec = read_recording(recorded)
    frames = list(rec.iter_frames())
    want = [p for k, p in session if k == "frame"]
    assert [(f.stream, f.timestamp) for f in frames] == [(f.stream, f.timestamp) for f in want]
    assert all(f.serial == SERIAL and f.sensor == "K1" for f in frames)
    assert [f.sequence for f in rec.iter_frames("depth")] == [0, 1, 2]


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


def test_hand_byte_swapped_file_read_right(tmp_path, session):
    out = _write(tmp_path / "swapped", session, pgm_byte_order="big")
    rec = read_recording(out)
    d0, d1 = rec.frames_of("depth")[:2]
    p = out / d0.file
    raw = p.read_bytes()
    header = raw[:17]
    p.write_bytes(header + np.frombuffer(raw[17:], ">u2").astype("<u2").tobytes())   # as fakenect's record would
    rec = read_recording(out)
    d0, d1 = rec.frames_of("depth")[:2]
    assert d0.byte_order().order == "little" and d1.byte_order().order == "big"
    np.testing.assert_array_equal(d0.load(), session[0][1].data)
    np.testing.assert_array_equal(d1.load(), session[2][1].data)


def test_byte_order_rule():
    # All no-data (2047 = 07 FF) is not ambiguous: swapped it reads 65287.
    be = np.full(100, 2047, ">u2").tobytes()
    assert detect_pgm_byte_order(be, 2047).order == "big"
    assert detect_pgm_byte_order(np.full(100, 2047, "<u2").tobytes(), 2047, default="big").order == "little"
    # Bytes 01 02 read 258 one way and 513 the other: both 11-bit, so the default decides, and says so.
    amb = detect_pgm_byte_order(bytes([1, 2]) * 50, 2047, default="little")
    assert amb.ambiguous and amb.order == "little" and "default" in amb.reason
    # The likelier order wins even when it has a few bad samples.
    v = np.arange(1000, dtype=np.uint16) % 2048
    v[:3] = 4000
    bo = detect_pgm_byte_order(v.astype(">u2").tobytes(), 2047, default="little")
    assert (bo.order, bo.over_big, bo.ambiguous) == ("big", 3, False)


def test_ambiguous_image_takes_the_recordings_order(tmp_path):
    frame = Frame("depth", np.full((480, 640), 0x0102, np.uint16), 1, 1.0, 0, SERIAL)
    out = tmp_path / "amb"
    with RecordingWriter(out, serial=SERIAL, pgm_byte_order="big") as w:
        w.add(frame)
    rf = read_recording(out).frames[0]
    assert rf.byte_order().ambiguous and rf.byte_order().order == "big"     # the writer's, from kinectnet.yaml
    np.testing.assert_array_equal(rf.load(), frame.data)
    # Without kinectnet.yaml (a fakenect folder) the same bytes are taken as fakenect's little-endian.
    (out / META_NAME).unlink()
    rf = read_recording(out).frames[0]
    assert rf.byte_order().order == "little"
    assert int(rf.load()[0, 0]) == 0x0201


def test_out_of_range_in_both_orders_is_refused(tmp_path):
    out, _, _ = _fakenect_folder(tmp_path / "bad", depth=np.full((480, 640), 0xFFFF, "<u2").tobytes())
    rf = read_recording(out).frames_of("depth")[0]
    with pytest.raises(RecordingError, match=r"d-100\.500000-77\.pgm: expected depth values 0\.\.2047"):
        rf.load()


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


def test_fakenect_folder_without_metadata_reads(tmp_path):
    out, d, rgb = _fakenect_folder(tmp_path / "fake")
    rec = read_recording(out)
    assert (rec.serial, rec.model, rec.sensor, rec.has_metadata, rec.calibration_file) == \
        ("unknown", "unknown", None, False, None)
    assert [type(e).__name__ for e in rec.entries] == ["RecordedAccel", "RecordedFrame", "RecordedFrame",
                                                      "RecordedAccel"]
    a0, df, rf, a1 = rec.entries
    np.testing.assert_array_equal(df.load(), d)
    assert (df.timestamp, df.host_time_s, df.sequence, df.projector, df.lamps) == (77, 100.5, 0, True, None)
    assert df.where.endswith("INDEX.txt line 2")
    np.testing.assert_array_equal(rf.load_rgb(), rgb)
    bayer = rf.load()
    assert bayer.shape == (480, 640) and bayer.dtype == np.uint8
    assert bayer[0, 0] == rgb[0, 0, 1] and bayer[0, 1] == rgb[0, 1, 0] and bayer[1, 0] == rgb[1, 0, 2]
    assert rf.projector is None
    assert a0.reading.counts.tolist() == [-20, 830, 40]
    assert (a0.reading.tilt_deg, a0.reading.motor_status, a0.timestamp) == (-2.0, "moving", 0)
    assert (a1.reading.tilt_deg, a1.reading.motor_status) == (-3.0, "stopped")
    assert rec.depth_parameters == FAKENECT_PARAMETERS


def test_pnm_header_with_newlines_and_comment(tmp_path):
    out, d, _ = _fakenect_folder(tmp_path / "hdr", header=b"P5\n# a comment\n640 480\n65535\n")
    np.testing.assert_array_equal(read_recording(out).frames[0].load(), d)


# --- ReplayDevice -------------------------------------------------------------------------------
def test_replay_plays_each_stream_in_order(recorded, session):
    dev = ReplayDevice(recorded)
    assert (dev.info.serial, dev.info.model, dev.info.backend, dev.sensor) == (SERIAL, "1414", "replay", "K1")
    want = {s: [p for k, p in session if k == "frame" and p.stream == s] for s in ("depth", "ir", "rgb_bayer")}
    with dev:
        dev.start("depth")
        got = [dev.read_frame("depth") for _ in range(3)]
        for n, (g, w) in enumerate(zip(got, want["depth"])):
            np.testing.assert_array_equal(g.data, w.data)
            assert (g.stream, g.timestamp, g.host_time_s, g.sequence, g.serial) == \
                ("depth", w.timestamp, w.host_time_s, n, SERIAL)
        with pytest.raises(FrameTimeout, match=r"has no more depth frames \(3 in it, 3 played"):
            dev.read_frame("depth")
        assert dev.counters["depth"].frames == 3
        dev.start("ir")
        assert [dev.read_frame("ir").timestamp for _ in range(2)] == [w.timestamp for w in want["ir"]]
        dev.stop("ir")
        dev.start("rgb_bayer")
        np.testing.assert_array_equal(dev.read_frame("rgb_bayer").data, want["rgb_bayer"][0].data)


def test_replay_loops_when_asked(recorded):
    with ReplayDevice(recorded, loop=True, sensor="K9", serial="X") as dev:
        dev.start("ir")
        frames = [dev.read_frame("ir") for _ in range(5)]
        assert [f.timestamp for f in frames] == [1000, 1001, 1000, 1001, 1000]
        assert [f.sequence for f in frames] == [0, 1, 2, 3, 4]
        assert frames[0].sensor == "K9" and frames[0].serial == "X"


def test_replay_accelerometer_is_the_latest_reading_at_or_before_the_frame(recorded):
    with ReplayDevice(recorded) as dev:
        assert dev.accelerometer().counts.tolist() == [3, 819, -12]        # before any frame: the first reading
        dev.start("depth")
        dev.read_frame("depth")                                            # entry 0; reading entry 1 comes after it
        assert dev.accelerometer().counts.tolist() == [3, 819, -12]
        f = dev.read_frame("depth")                                        # entry 2 carries its own reading
        assert f.accel.counts.tolist() == [3, 819, -12]
        dev.read_frame("depth")                                            # entry 4, after the dump at entry 3
        r = dev.accelerometer()
        assert r.counts.tolist() == [4, 819, -12] and r.tilt_deg == 1.5 and r.motor_status == "moving"
        dev.stop("depth")
        dev.start("rgb_bayer")
        dev.read_frame("rgb_bayer")
        dev.read_frame("rgb_bayer")                                        # entry 9, before the last dump
        assert dev.accelerometer().counts.tolist() == [5, 819, -12]
    with ReplayDevice(recorded) as dev:                                   # open() rewinds
        dev.start("depth")
        assert dev.read_frame("depth").sequence == 0


def test_replay_motor_led_and_missing_streams(tmp_path, recorded):
    with ReplayDevice(recorded) as dev:
        dev.set_led("red")
        assert dev.led == "red"
        dev.set_tilt(0.0)              # the recording's tilt: nothing to move
        with pytest.raises(StreamError, match="cannot move its motor"):
            dev.set_tilt(10.0)
    out = tmp_path / "depth_only"
    with RecordingWriter(out, serial=SERIAL) as w:
        w.add(Frame("depth", np.zeros((480, 640), np.uint16), 1, 1.0, 0, SERIAL))
    with ReplayDevice(out) as dev:
        with pytest.raises(StreamError, match=r"has no ir frames; it has \['depth'\]"):
            dev.start("ir")
        with pytest.raises(StreamError, match="no accelerometer readings"):
            dev.accelerometer()
        with pytest.raises(StreamError, match="cannot move its motor"):
            dev.set_tilt(0.0)


# --- device.json: the device's depth parameters ---------------------------------------------------
def test_device_json_written_and_read_back(tmp_path, session):
    p = DepthParameters.from_depth_model(584.2, 0.0751, 1091.5, 0.0248, 201)   # no C-float values
    out = _write(tmp_path / "dp", session[:2], depth_parameters=p)
    doc = json.loads((out / DEVICE_NAME).read_text())
    # record.c's structure: zero_plane_info inside reg_info, const_shift at the top; what we do not
    # know (the registration table's terms, pad_info) is left out, not written as zeros.
    assert doc == {"reg_info": {"zero_plane_info": {
        "dcmos_emitter_distance": p.dcmos_emitter_dist_cm, "dcmos_rcmos_distance": p.dcmos_rcmos_dist_cm,
        "reference_distance": p.reference_distance_mm, "reference_pixel_size": p.reference_pixel_size_mm}},
        "const_shift": 201}
    rec = read_recording(out)
    assert rec.depth_parameters == p                                   # exact: the doubles as written
    raw = np.array([400, 700, 1000, 2047])
    with ReplayDevice(rec) as dev:
        assert dev.depth_parameters == p and depth_parameters_of(dev) == p
        mm = dev.depth_mm(raw)
    np.testing.assert_array_equal(mm, p.raw_to_mm(raw))
    assert np.isnan(mm[3]) and np.all(np.diff(mm[:3]) > 0)
    # The equivalent inverse-disparity model, focal length kept (base's), f·b and doff the device's.
    model = rec.depth_model()
    assert model.focal_px == 580.0
    np.testing.assert_allclose(1000.0 * model.z_from_raw(raw[:3]), mm[:3], rtol=1e-12)
    m2 = rec.depth_model(DepthModel(focal_px=590.0))
    assert m2.focal_px == 590.0 and m2.fb == pytest.approx(model.fb, rel=1e-12) and m2.doff == model.doff


def test_no_device_json_means_unknown_depth_parameters(recorded):
    rec = read_recording(recorded)
    assert rec.depth_parameters is None
    with pytest.raises(RecordingError, match=r"has no device\.json"):
        rec.depth_model()
    with ReplayDevice(rec) as dev:
        assert depth_parameters_of(dev) is None
        with pytest.raises(StreamError, match=r"has no device\.json: .*cannot be given in mm"):
            dev.depth_mm(np.zeros(3))


def _zp(**kw):
    d = json.loads(json.dumps(FAKENECT_DEVICE_JSON))
    d["reg_info"]["zero_plane_info"].update(kw)
    return json.dumps(d)


@pytest.mark.parametrize("text, message", [
    ("{", r"device\.json: not valid JSON at line 1, column 2"),
    ('{"const_shift": 200, "const_shift": 201}', r"device\.json: not valid JSON: duplicate key 'const_shift'"),
    (_zp(reference_pixel_size=float("nan")), r"device\.json: not valid JSON: NaN is not a JSON number"),
    ("[1, 2]", r"device\.json: \(top level\): expected a JSON object, found a list of 2 items"),
    ('{"const_shift": 200}', r"device\.json: reg_info: missing; expected libfreenect's record layout"),
    ('{"reg_info": {}, "const_shift": 200}', r"device\.json: reg_info\.zero_plane_info: missing"),
    ('{"reg_info": {"zero_plane_info": 3}, "const_shift": 200}',
     r"reg_info\.zero_plane_info: expected a JSON object, found the integer 3"),
    (json.dumps({"reg_info": FAKENECT_DEVICE_JSON["reg_info"]}), r"device\.json: const_shift: missing"),
    (_zp(reference_pixel_size=None), r"reg_info\.zero_plane_info\.reference_pixel_size: expected a finite "
                                     r"number, found null"),
    (_zp(reference_distance=0), r"reg_info\.zero_plane_info\.reference_distance: expected a number > 0 "
                                r"\(raw → mm divides by it\), found the integer 0"),
    (_zp(dcmos_rcmos_distance="2.4"), r"zero_plane_info\.dcmos_rcmos_distance: expected a finite number, "
                                      r"found the string '2\.4'"),
    (json.dumps({**FAKENECT_DEVICE_JSON, "const_shift": 200.5}),
     r"device\.json: const_shift: expected an integer 0\.\.65535 .*found the number 200\.5"),
])
def test_malformed_device_json_is_refused(tmp_path, text, message):
    out, _, _ = _fakenect_folder(tmp_path / "dj")
    (out / DEVICE_NAME).write_text(text)
    with pytest.raises(RecordingError, match=message):
        read_recording(out)
    # without it, the same folder reads (older recordings have none)
    (out / DEVICE_NAME).unlink()
    assert read_recording(out).depth_parameters is None


def test_writer_checks_depth_parameters(tmp_path):
    with pytest.raises(RecordingError, match=r"depth_parameters must be hardware\.protocol\.DepthParameters, "
                                             r"found dict"):
        RecordingWriter(tmp_path / "x", depth_parameters={"const_shift": 200})
    with pytest.raises(RecordingError, match=r"depth_parameters\.reference_pixel_size_mm: expected a number > 0"):
        RecordingWriter(tmp_path / "x", depth_parameters=DepthParameters(7.5, 2.4, 120.0, 0.0, 200))
    with pytest.raises(RecordingError, match=r"depth_parameters\.const_shift: expected an integer 0\.\.65535"):
        RecordingWriter(tmp_path / "x", depth_parameters=DepthParameters(7.5, 2.4, 120.0, 0.1, -1))


def test_depth_parameters_of_a_device_that_reports_none():
    class Plain:
        pass
    class NotOpened:
        depth_parameters = None
    assert depth_parameters_of(Plain()) is None and depth_parameters_of(NotOpened()) is None


# --- bad recordings -----------------------------------------------------------------------------
def test_missing_listed_file(tmp_path):
    out, _, _ = _fakenect_folder(tmp_path / "missing")
    (out / "d-100.500000-77.pgm").unlink()
    with pytest.raises(RecordingError, match=r"INDEX\.txt line 2: d-100\.500000-77\.pgm is listed but missing"):
        read_recording(out)


def test_truncated_pgm(tmp_path):
    out, _, _ = _fakenect_folder(tmp_path / "trunc")
    p = out / "d-100.500000-77.pgm"
    p.write_bytes(p.read_bytes()[:-1000])
    with pytest.raises(RecordingError, match=r"line 2: d-100\.500000-77\.pgm: wrong size: expected 614400 bytes "
                                             r".*found 613400 \(truncated\)"):
        read_recording(out)


@pytest.mark.parametrize("header, message", [
    (b"P6 640 480 65535\n", r"bad header: expected a P5 PGM header like 'P5 640 480 65535'"),
    (b"P5 640 488 65535\n", r"expected a 640 × 480 image \(depth\), found 640 × 488"),
    (b"P5 640 480 255\n", r"expected a largest value of 256\.\.65535 \(16-bit samples\), found 255"),
    (b"P5 640 x480 65535\n", r"bad header: expected 'P5 640 480 65535' \(width, height, largest value\)"),
])
def test_bad_header(tmp_path, header, message):
    out, _, _ = _fakenect_folder(tmp_path / "hdr", header=header)
    with pytest.raises(RecordingError, match=r"d-100\.500000-77\.pgm: " + message):
        read_recording(out)


def test_bad_index_lines(tmp_path):
    out, _, _ = _fakenect_folder(tmp_path / "idx")
    lines = (out / INDEX_NAME).read_text().splitlines()
    (out / "x-1.000000-2.bin").write_bytes(b"")
    (out / INDEX_NAME).write_text("\n".join(lines[:1] + ["x-1.000000-2.bin"] + lines[1:]) + "\n")
    with pytest.raises(RecordingError, match=r"INDEX\.txt line 2: 'x-1\.000000-2\.bin': unknown file type 'x'"):
        read_recording(out)
    (out / INDEX_NAME).write_text("\n".join(lines + ["d-100.500000-77.ppm"]))
    with pytest.raises(RecordingError, match=r"line 5: .*must be \.pgm, found \.ppm"):
        read_recording(out)
    (out / INDEX_NAME).write_text("\n".join(lines + [lines[1]]))
    with pytest.raises(RecordingError, match=r"line 5: .*listed twice \(first at line 2\)"):
        read_recording(out)
    (out / INDEX_NAME).write_text("notes.txt\n")
    with pytest.raises(RecordingError, match=r"line 1: file name 'notes\.txt': expected <type>-<host time>"):
        read_recording(out)
    (out / INDEX_NAME).unlink()
    with pytest.raises(RecordingError, match=r"not a recording: expected INDEX\.txt"):
        read_recording(out)
    with pytest.raises(RecordingError, match="expected a recording folder, found nothing"):
        read_recording(tmp_path / "nowhere")


def test_bad_dump(tmp_path):
    out, _, _ = _fakenect_folder(tmp_path / "dump")
    (out / "a-100.400000-0.dump").write_bytes(bytes(10))
    with pytest.raises(RecordingError, match=r"line 1: a-100\.400000-0\.dump: wrong size: expected 12 bytes"):
        read_recording(out)


def test_metadata_must_agree_and_follow_its_schema(tmp_path, session):
    out = _write(tmp_path / "meta", session[:4])
    index = (out / INDEX_NAME).read_text().splitlines()
    (out / INDEX_NAME).write_text("\n".join([index[1], index[0]] + index[2:]) + "\n")
    with pytest.raises(RecordingError, match=r"INDEX\.txt line 1: lists 'a-.*' where kinectnet\.yaml's files give 'd-"):
        read_recording(out)
    (out / INDEX_NAME).write_text("\n".join(index) + "\n")
    meta_text = (out / META_NAME).read_text()
    (out / META_NAME).write_text(meta_text.replace("sequence: 1", "sequence: -1"))
    with pytest.raises(RecordingError, match=r"kinectnet\.yaml: files\[2\]\.sequence: expected an integer ≥ 0"):
        read_recording(out)
    (out / META_NAME).write_text(meta_text.replace("lamps: null", "lamp: null", 1))
    with pytest.raises(RecordingError, match=r"files\[0\]: missing key|files\[0\]: unknown key"):
        read_recording(out)
    (out / META_NAME).write_text(meta_text.replace("kinectnet_recording: 1", "kinectnet_recording: 2"))
    with pytest.raises(RecordingError, match="written by a newer kinectnet"):
        read_recording(out)
    (out / META_NAME).write_text(meta_text + "serial: other\n")
    with pytest.raises(RecordingError,
                       match=r"kinectnet\.yaml: serial: duplicate key: first at line 2, again at line \d+"):
        read_recording(out)
    (out / META_NAME).write_text(meta_text.replace("counts: [3, 819, -12]", "counts: [9, 819, -12]", 1))
    with pytest.raises(RecordingError,
                       match=r"line 2: a-.*dump holds counts \[3, 819, -12\], kinectnet\.yaml says \[9"):
        read_recording(out)


# --- the writer's checks ------------------------------------------------------------------------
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
