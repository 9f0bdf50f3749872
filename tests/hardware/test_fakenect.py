"""Interop with libfreenect's fakenect, both ways: a recording written by
:class:`hardware.recording.RecordingWriter` played by the rules of fakenect's player, and a
folder laid out as fakenect's ``record`` writes it read by :func:`hardware.recording.read_recording`
and :class:`hardware.recording.ReplayDevice`. The fakenect side is ``tests/fakenect_rules.py``,
written from libfreenect's rules, independent of our reader. Synthetic arrays; no renders."""
import math

import numpy as np
import pytest

from hardware.device import AccelReading, Frame
from hardware.protocol import DepthParameters
from hardware.recording import (DEVICE_NAME, INDEX_NAME, META_NAME, RecordingWriter, ReplayDevice,
                                depth_parameters_of, read_recording)
from sim.bayer import demosaic_grbg
from tests import fakenect_rules as fk

SERIAL = "A00366A08793039A"
# The relative error of a C float (what fakenect's player keeps the zero-plane numbers in):
# 2⁻²⁴ per number, a few of them in the formula.
FLOAT32_RTOL = 1e-6
# A firmware's parameters that are exact C floats (as a real device reports them), so that
# fakenect's float storage changes nothing and integer mm can be compared exactly.
DEVICE = DepthParameters(7.5, 2.299999952316284, 120.0, 0.10419999808073044, 200)
TILT_STATUS = {"stopped": 0, "at_limit": 1, "moving": 4}


def _realistic_raw(rng, shape=(480, 640)):
    """Raw depth a Kinect gives (≈ 0.45–8.8 m with DEVICE: below fakenect's 10 m cap in mm mode
    and doff ≈ 1090) with 10 % no data."""
    d = rng.integers(300, 1050, shape, dtype=np.uint16)
    d[rng.random(shape) < 0.1] = 2047
    return d


def _session(rng):
    """(kind, payload) in capture order: depth over the whole 11-bit range, colour, IR (which
    fakenect does not know) and accelerometer readings, a tilt, a NaN tilt, each motor state."""
    t, ts = 1_700_000_000.123456789, 4_294_967_000     # near the u32 end: %u must not go negative
    out = []
    for i in range(2):
        out.append(("frame", Frame("depth", rng.integers(0, 2048, (480, 640), dtype=np.uint16), ts + i,
                                   t + i / 30, i, SERIAL, projector=True)))
        out.append(("accel", (AccelReading(np.array([-3 - i, 819, 12 * i]), (-1.5, 7.0)[i], ("moving", "at_limit")[i]),
                              t + i / 30 + 0.002, ts + i)))
        out.append(("frame", Frame("rgb_bayer", rng.integers(0, 256, (480, 640), dtype=np.uint8), 77 + i,
                                   t + i / 30 + 0.01, i, SERIAL)))
        out.append(("frame", Frame("ir", rng.integers(0, 1024, (488, 640), dtype=np.uint16), 500 + i,
                                   t + 1 + i / 30, i, SERIAL, projector=False)))
    out.append(("accel", (AccelReading(np.array([30, -800, 5])), t + 2, 78)))   # no motor: NaN tilt, unknown
    return out


# --- ours → fakenect's player ---------------------------------------------------------------------
def test_our_recording_plays_by_fakenects_rules(tmp_path):
    rng = np.random.default_rng(21)
    session = _session(rng)
    out = tmp_path / "ours"
    with RecordingWriter(out, serial=SERIAL, depth_parameters=DEVICE) as w:
        for kind, p in session:
            w.add(p) if kind == "frame" else w.add_accel(*p)

    events = fk.play(out)
    # The player sees fakenect's types only, in capture order: the IR frames stay ours.
    want = [(k, p) for k, p in session if k == "accel" or p.stream != "ir"]
    assert [e.type for e in events] == [("a" if k == "accel" else {"depth": "d", "rgb_bayer": "r"}[p.stream])
                                       for k, p in want]
    for e, (kind, p) in zip(events, want):
        if kind == "accel":
            reading, host_time, ts = p
            assert (e.timestamp, e.record_time_s) == (ts, round(host_time, 6))
            s = e.tilt
            assert s is not None, f"{e.line}: not the size of freenect_raw_tilt_state"
            assert [s.accelerometer_x, s.accelerometer_y, s.accelerometer_z] == reading.counts.tolist()
            # Half degrees in the int8; a NaN tilt (no motor) goes in as 0.
            assert s.tilt_angle == (0 if math.isnan(reading.tilt_deg) else round(2 * reading.tilt_deg))
            assert s.tilt_status == TILT_STATUS.get(reading.motor_status, 0)
            continue
        assert (e.timestamp, e.record_time_s) == (p.timestamp, round(p.host_time_s, 6))
        if p.stream == "depth":
            # Read in the host's order, as the player copies the bytes: exactly the frame.
            np.testing.assert_array_equal(e.depth, p.data)
        else:
            # RGB, each pixel's own mosaic sample in its channel, the others interpolated.
            bayer = p.data
            rgb = demosaic_grbg(bayer)
            rgb[0::2, 0::2, 1], rgb[0::2, 1::2, 0] = bayer[0::2, 0::2], bayer[0::2, 1::2]
            rgb[1::2, 0::2, 2], rgb[1::2, 1::2, 1] = bayer[1::2, 0::2], bayer[1::2, 1::2]
            np.testing.assert_array_equal(e.rgb, rgb)

    # device.json: the player holds the device's own numbers, and converts to mm as it would.
    zp = fk.read_device_info(out)
    assert zp is not None, "fakenect would skip device.json"
    assert (zp.dcmos_emitter_dist, zp.dcmos_rcmos_dist, zp.reference_distance, zp.reference_pixel_size,
            zp.const_shift) == (DEVICE.dcmos_emitter_dist_cm, DEVICE.dcmos_rcmos_dist_cm,
                                DEVICE.reference_distance_mm, DEVICE.reference_pixel_size_mm, DEVICE.const_shift)
    raw = np.arange(300, 1050)
    np.testing.assert_array_equal(fk.raw_to_mm_table(zp)[raw], np.trunc(DEVICE.raw_to_mm(raw)).astype(np.uint16))


def test_a_simulated_devices_parameters_reach_fakenect(tmp_path):
    """A simulated device's depth parameters are those of its true depth model: fakenect's mm
    conversion of its recording gives the model's depth."""
    from hardware.sim_device import SimulatedDevice
    from scenes.paper_rig import paper_rig
    from scenes.vehicles import CAR, scan_scene
    rig = paper_rig()
    dev = SimulatedDevice(rig, "K1", scan_scene(CAR), seed=5)   # nothing rendered: no frame read
    p = depth_parameters_of(dev)
    assert p is not None
    with RecordingWriter(tmp_path / "sim", serial=dev.serial, depth_parameters=p) as w:
        w.add(Frame("depth", np.full((480, 640), 2047, np.uint16), 1, 1.0, 0, dev.serial))
    zp = fk.read_device_info(tmp_path / "sim")
    raw = np.arange(300, 1050)
    truth_mm = 1000.0 * rig.kinect("K1").depth.z_from_raw(raw)
    np.testing.assert_allclose(fk.raw_to_mm_float(zp, raw), truth_mm, rtol=FLOAT32_RTOL)
    # Replaying it, and recording the replay, carries the same parameters on.
    replay = ReplayDevice(tmp_path / "sim")
    assert depth_parameters_of(replay) == p == read_recording(tmp_path / "sim").depth_parameters


def test_a_kinect_on_usb_reports_what_goes_into_device_json(tmp_path):
    """KinectUSB reads the parameters when it opens (the emulated device's firmware answers):
    those are what the recording's device.json holds, exactly."""
    from hardware.pyusb_driver import KinectUSB
    from hardware.usb_emulator import ArrayDevice, EmulatedKinect, EmulatorBackend
    rng = np.random.default_rng(3)
    depth = _realistic_raw(rng)
    emu = EmulatedKinect(ArrayDevice({"depth": [depth]}, serial=SERIAL), depth_parameters=DEVICE)
    with KinectUSB(backend=EmulatorBackend([emu])) as k:
        p = depth_parameters_of(k)
        with RecordingWriter(tmp_path / "usb", serial=k.serial, depth_parameters=p) as w:
            k.start("depth")
            w.add(k.read_frame("depth", timeout_s=5.0))
    assert p == DEVICE
    zp = fk.read_device_info(tmp_path / "usb")
    (e,) = fk.play(tmp_path / "usb")
    np.testing.assert_array_equal(e.depth, depth)
    valid = depth < 2047
    np.testing.assert_array_equal(fk.depth_mm_mode(zp, e.depth)[valid], np.trunc(k.depth_mm(depth)[valid]))


# --- fakenect's record → ours ---------------------------------------------------------------------
REG_INFO = {k: v for k, v in zip(
    ("ax", "bx", "cx", "dx", "ay", "by", "cy", "dy", "dx_start", "dy_start", "dx_beta_start", "dy_beta_start",
     "dx_beta_inc", "dy_beta_inc", "dxdx_start", "dxdy_start", "dydx_start", "dydy_start", "dxdxdx_start",
     "dydxdx_start", "dxdxdy_start", "dydxdy_start", "dydydx_start", "dydydy_start"),
    (-1211, 7, 2, 2, -86, 1, 0, 39, 1523, 3076, 9408, 3106, 372, 157, 5432, -10, 2, 5488, 144, 8, 1, 0, 2, 0))}
PAD_INFO = {"start_lines": 0, "end_lines": 0, "cropping_lines": 0}
# libfreenect writes dcmos_rcmos_dist as 2.4 whatever the firmware said (src/cameras.c), in a C float.
ZERO_PLANE = {"dcmos_emitter_distance": 7.5, "dcmos_rcmos_distance": float(np.float32(2.4)),
              "reference_distance": 120.0, "reference_pixel_size": float(np.float32(0.1042))}


@pytest.fixture(scope="module")
def libfreenect_folder(tmp_path_factory):
    """A recording as libfreenect's ``record`` writes it: no kinectnet.yaml, host order, its
    device.json. Returns (folder, depth frames, rgb frames, tilt states)."""
    rng = np.random.default_rng(8)
    rec = fk.Recorder(tmp_path_factory.mktemp("lf") / "session")
    rec.device_info(fk.device_json_text(REG_INFO, PAD_INFO, ZERO_PLANE, 200.0))
    depth = [_realistic_raw(rng) for _ in range(2)]
    rgb = [rng.integers(0, 256, (480, 640, 3), dtype=np.uint8) for _ in range(2)]
    tilt = [(-20, 830, 40, -4, 4), (-21, 831, 41, -6, 0)]
    t = 1_600_000_000.25
    rec.depth(t, 1000, depth[0])
    rec.accel(t + 0.001, 1000, *tilt[0])
    rec.rgb(t + 0.01, 1500, rgb[0])
    rec.depth(t + 0.033, 1033, depth[1])
    rec.accel(t + 0.034, 1033, *tilt[1])
    rec.rgb(t + 0.043, 1533, rgb[1])
    return rec.close(), depth, rgb, tilt


def test_a_libfreenect_recording_reads_right(libfreenect_folder):
    folder, depth, rgb, tilt = libfreenect_folder
    assert not (folder / META_NAME).exists()
    rec = read_recording(folder)
    assert not rec.has_metadata
    assert [f.stream for f in rec.frames] == ["depth", "rgb_bayer", "depth", "rgb_bayer"]
    for rf, d in zip(rec.frames_of("depth"), depth):
        np.testing.assert_array_equal(rf.load(), d)
    for rf, c in zip(rec.frames_of("rgb_bayer"), rgb):
        np.testing.assert_array_equal(rf.load_rgb(), c)
    assert [f.timestamp for f in rec.frames] == [1000, 1500, 1033, 1533]
    assert rec.frames[0].host_time_s == 1_600_000_000.25
    for ra, (x, y, z, half_deg, status) in zip(rec.accel, tilt):
        assert ra.reading.counts.tolist() == [x, y, z]
        assert ra.reading.tilt_deg == half_deg / 2
        assert ra.reading.motor_status == {0: "stopped", 1: "at_limit", 4: "moving"}[status]
    # Its device.json, with the units fakenect's player gives them (cm, cm, mm, mm).
    assert rec.depth_parameters == DepthParameters(7.5, ZERO_PLANE["dcmos_rcmos_distance"], 120.0,
                                                   ZERO_PLANE["reference_pixel_size"], 200)


def test_replaying_a_libfreenect_recording_gives_its_devices_mm(libfreenect_folder):
    folder, depth, _, _ = libfreenect_folder
    zp = fk.read_device_info(folder)
    with ReplayDevice(folder) as dev:
        dev.start("depth")
        for d in depth:
            f = dev.read_frame("depth")
            mm = dev.depth_mm(f.data)
            valid = d < 2047
            assert np.isnan(mm[~valid]).all()
            # The same formula in the same order on the same doubles: equal to the bit, and
            # fakenect's integer mm mode is its truncation.
            np.testing.assert_array_equal(mm[valid], fk.raw_to_mm_float(zp, d)[valid])
            np.testing.assert_array_equal(np.trunc(mm[valid]), fk.depth_mm_mode(zp, d)[valid])
    # The recording's depth model (inverse disparity, f·b and doff from device.json) agrees.
    model = read_recording(folder).depth_model()
    raw = np.arange(300, 1050)
    np.testing.assert_allclose(1000.0 * model.z_from_raw(raw), fk.raw_to_mm_float(zp, raw), rtol=1e-12)
    assert (folder / DEVICE_NAME).is_file() and (folder / INDEX_NAME).is_file()
