"""The PyUSB driver against the emulated Kinect: the protocol in the loop, faults and all.

What the issue asks, measured here:
- 300 frames of each stream reassembled bit-exactly equal to what the emulated device sent (the
  simulator's renders, a few of each cycled: rendering 900 frames would take minutes);
- 1 % of packets lost at random: no corrupted frame delivered, the incomplete ones counted;
- unplugged mid-stream: DeviceDisconnected, the frames before it delivered;
- permission denied / busy / no device: each a message saying what to do.
"""
import struct

import numpy as np
import pytest

from calib.kinect import DepthModel
from hardware.device import StreamCounters
from hardware.errors import (DeviceBusyError, DeviceDisconnected, DeviceError, DevicePermissionError, FrameTimeout,
                             NoDeviceError, ProtocolError, StreamError)
from hardware.protocol import (LAYOUTS, DepthParameters, Opcode, decode_command, decode_reply, encode_command,
                               encode_reply, pack_packet_header, parse_packet_headers)
from hardware.pyusb_driver import KinectUSB, list_kinects
from hardware.reassembly import FrameAssembler
from hardware.usb_emulator import ArrayDevice, EmulatedKinect, EmulatorBackend, Faults

N_FRAMES = 300


@pytest.fixture(scope="module")
def rendered():
    """Three frames of each stream as the simulated device renders them (the paper rig's K1 and a car)."""
    from hardware.sim_device import SimulatedDevice
    from scenes.paper_rig import paper_rig
    from scenes.vehicles import CAR, scan_scene
    rig = paper_rig()
    out = {}
    with SimulatedDevice(rig, "K1", scan_scene(CAR), seed=5) as dev:
        for streams in (("depth", "rgb_bayer"), ("ir",)):
            for s in streams:
                dev.start(s)
            for s in streams:
                out[s] = [dev.read_frame(s).data for _ in range(3)]
            for s in streams:
                dev.stop(s)
    return out


def emulated(frames, serial="A00366A08793039A", **kw):
    emu = EmulatedKinect(ArrayDevice(frames, serial=serial), keep_frames=True, **kw)
    return emu, EmulatorBackend([emu])


# --- protocol ------------------------------------------------------------------------------------------
def test_commands_and_replies_round_trip_and_are_checked():
    cmd = encode_command(Opcode.WRITE_REGISTER, 7, struct.pack("<2H", 0x06, 2))
    assert cmd[:2] == b"GM" and struct.unpack_from("<HHH", cmd, 2) == (2, Opcode.WRITE_REGISTER, 7)
    hdr, payload = decode_command(cmd)
    assert (hdr.cmd, hdr.tag, payload) == (Opcode.WRITE_REGISTER, 7, struct.pack("<2H", 0x06, 2))
    reply = encode_reply(Opcode.WRITE_REGISTER, 7, b"\x00\x00")
    assert decode_reply(reply, Opcode.WRITE_REGISTER, 7) == b"\x00\x00"
    with pytest.raises(ProtocolError, match="tag 8: it answers command 0x03 tag 7"):
        decode_reply(reply, Opcode.WRITE_REGISTER, 8)
    with pytest.raises(ProtocolError, match="magic b'XB'"):
        decode_reply(b"XB" + reply[2:], Opcode.WRITE_REGISTER, 7)
    with pytest.raises(ProtocolError, match="even number of bytes"):
        encode_command(Opcode.READ_REGISTER, 0, b"\x01")


def test_packet_headers_parse_as_the_notes_say():
    h = pack_packet_header(0x75, 300, 1144, 0xDEADBEEF)
    assert h[:2] == b"RB" and h[3] == 0x75 and h[5] == 300 % 256
    assert h[6:8] == (1144).to_bytes(2, "big") and h[8:12] == (0xDEADBEEF).to_bytes(4, "little")
    p = parse_packet_headers(np.frombuffer(h, np.uint8)[None])
    assert p["magic_ok"][0] and p["flag"][0] == 0x75 and p["seq"][0] == 44 and p["size"][0] == 1144
    assert p["timestamp"][0] == 0xDEADBEEF
    assert [LAYOUTS[s].packets for s in ("depth", "ir", "rgb_bayer")] == [242, 205, 162]
    assert [LAYOUTS[s].last_payload_bytes for s in ("depth", "ir", "rgb_bayer")] == [1132, 1168, 12]


def test_the_firmware_depth_formula_reproduces_the_depth_model():
    """libfreenect's raw → mm with the parameters the emulator reports equals the sensor's own
    inverse-disparity model (to float32 rounding of the parameters: < 0.01 mm within 4 m)."""
    m = DepthModel(focal_px=585.3, baseline_m=0.0748, doff=1092.5)
    p = DepthParameters.from_depth_model(m.focal_px, m.baseline_m, m.doff)
    b = bytearray(8)
    struct.pack_into("<H", b, 2, p.const_shift)
    p32 = DepthParameters.from_replies(p.fixed_params_payload(), bytes(b))   # through float32, as on the wire
    lo, hi = m.raw_range()
    raw = np.arange(lo, hi + 1)
    np.testing.assert_allclose(p32.raw_to_mm(raw), 1000 * m.z_from_raw(raw), atol=0.01)
    assert np.isnan(p32.raw_to_mm(2047))
    fb, doff = p32.depth_model_terms()
    assert fb == pytest.approx(m.fb, rel=1e-6) and doff == pytest.approx(m.doff, abs=1e-3)


# --- reassembly ------------------------------------------------------------------------------------------
def _packets(frame_bytes: bytes, layout, seq0=0, ts=1000):
    out = []
    for k in range(layout.packets):
        pay = frame_bytes[k * layout.payload_bytes:(k + 1) * layout.payload_bytes]
        flag = layout.sof if k == 0 else layout.eof if k == layout.packets - 1 else layout.mof
        out.append(pack_packet_header(flag, seq0 + k, 12 + len(pay), ts + k) + pay)
    return out


def _slots(pkts):
    buf = bytearray(1920 * len(pkts))
    for i, p in enumerate(pkts):
        buf[i * 1920:i * 1920 + len(p)] = p
    return bytes(buf)


def test_reassembly_drops_frames_with_lost_or_bad_packets_and_counts_them():
    L = LAYOUTS["rgb_bayer"]
    rng = np.random.default_rng(1)
    frames = [rng.integers(0, 256, L.frame_bytes, dtype=np.uint8).tobytes() for _ in range(5)]
    pkts = []
    for i, f in enumerate(frames):
        pkts += _packets(f, L, seq0=i * L.packets, ts=10_000 * i)
    del pkts[1 * L.packets + 40]                              # frame 1: a packet lost
    bad = bytearray(pkts[3 * L.packets - 1 + 7])              # frame 3: bad magic (index shifted by the deletion)
    bad[:2] = b"XX"
    pkts[3 * L.packets - 1 + 7] = bytes(bad)
    c = StreamCounters()
    got = FrameAssembler(L, c).feed(_slots(pkts))
    assert [g.data for g in got] == [frames[0], frames[2], frames[4]]
    assert [g.timestamp for g in got] == [10_000 * i + L.packets - 1 for i in (0, 2, 4)]
    # the bad packet, dropped, also leaves a gap in the sequence: lost 2 (one of them the bad one)
    assert (c.frames, c.frames_incomplete, c.packets_lost, c.packets_bad) == (3, 2, 2, 1)


def test_reassembly_resyncs_after_a_long_gap_and_waits_for_a_start():
    L = LAYOUTS["rgb_bayer"]
    f = bytes(range(256)) * (L.frame_bytes // 256)
    head = _packets(f, L, 0)[100:]                     # joins mid-frame: skipped up to a start
    b = _packets(f, L, 2 * L.packets)
    b = b[:60] + b[110:]                               # 50 lost mid-frame: > 5, resync
    c = StreamCounters()
    got = FrameAssembler(L, c).feed(_slots(head + _packets(f, L, L.packets) + b + _packets(f, L, 3 * L.packets)))
    assert [g.data for g in got] == [f, f]
    assert [g.timestamp for g in got] == [1000 + L.packets - 1] * 2
    assert (c.frames, c.frames_incomplete, c.packets_lost) == (2, 1, 50)


# --- the driver against the emulated device ----------------------------------------------------------------
def _check_stream_exact(k, emu, stream, n):
    for i in range(n):
        f = k.read_frame(stream, timeout_s=5.0)
        sent = emu.sent_frames[stream][f.timestamp]
        assert f.data.dtype == sent.dtype and np.array_equal(f.data, sent), (stream, i)
        assert f.sequence == i and f.sensor == "K1" and f.serial == k.serial


def test_300_frames_of_each_stream_arrive_bit_exact(rendered):
    emu, be = emulated(rendered)
    with KinectUSB(backend=be, sensor="K1") as k:
        k.start("depth")
        k.start("rgb_bayer")
        _check_stream_exact(k, emu, "depth", N_FRAMES)
        _check_stream_exact(k, emu, "rgb_bayer", N_FRAMES)
        k.stop("rgb_bayer")
        with pytest.raises(StreamError, match="not running"):
            k.read_frame("rgb_bayer")
        k.start("ir")
        _check_stream_exact(k, emu, "ir", N_FRAMES)
        with pytest.raises(StreamError, match="share the camera's video endpoint"):
            k.start("rgb_bayer")
        for s in ("depth", "ir"):
            c = k.counters[s]
            assert c.packets_lost == 0 and c.packets_bad == 0 and c.frames_incomplete == 0, (s, c)
    # the driver spoke the protocol: the start sequence the notes give, tags in order
    writes = [struct.unpack("<2H", p) for cmd, p in emu.commands if cmd == Opcode.WRITE_REGISTER]
    assert writes[:7] == [(0x105, 0), (0x06, 0), (0x12, 3), (0x13, 1), (0x14, 30), (0x06, 2), (0x17, 0)]
    assert emu.registers[0x06] == 0 and emu.registers[0x05] == 0           # stopped on close


def test_with_1_percent_of_packets_lost_no_corrupted_frame_is_delivered(rendered):
    emu, be = emulated(rendered, faults=Faults(loss_rate=0.01, bad_magic_rate=0.002, seed=3))
    with KinectUSB(backend=be, sensor="K1") as k:
        k.start("rgb_bayer")       # 162 packets a frame: 20 % of frames whole at 1 % loss
        _check_stream_exact(k, emu, "rgb_bayer", 20)
        c = k.counters["rgb_bayer"]
    assert c.frames_incomplete > 20 and c.packets_lost > 0 and c.packets_bad > 0, c
    # every frame the device finished was either delivered whole or counted as incomplete
    assert len(emu.sent_frames["rgb_bayer"]) >= c.frames + c.frames_incomplete


def test_a_sequence_jump_costs_one_frame(rendered):
    emu, be = emulated(rendered, faults=Faults(seq_jump_after=300, seq_jump=2))
    with KinectUSB(backend=be, sensor="K1") as k:
        k.start("depth")
        _check_stream_exact(k, emu, "depth", 5)
        assert k.counters["depth"].frames_incomplete == 1 and k.counters["depth"].packets_lost == 2


def test_unplugged_mid_stream_is_a_clear_error_after_the_frames_before_it(rendered):
    emu, be = emulated(rendered, faults=Faults(unplug_after=242 * 10 + 100))
    with KinectUSB(backend=be, sensor="K1") as k:
        k.start("depth")
        got = []
        with pytest.raises(DeviceDisconnected, match=r"K1.*disconnected while reading the depth stream"):
            while True:
                got.append(k.read_frame("depth", timeout_s=5.0))
    assert len(got) == 10
    assert all(np.array_equal(f.data, emu.sent_frames["depth"][f.timestamp]) for f in got)


def test_a_stalled_device_times_out_naming_what_arrived(rendered):
    emu, be = emulated(rendered, faults=Faults(stall_after=242 * 2))
    with KinectUSB(backend=be, sensor="K1") as k:
        k.start("depth")
        k.read_frame("depth")
        k.read_frame("depth")
        with pytest.raises(FrameTimeout, match=r"no whole depth frame within 0.3 s \(2 delivered"):
            k.read_frame("depth", timeout_s=0.3)


@pytest.mark.parametrize("fault, error, says", [
    ("permission", DevicePermissionError, "udev rule"),
    ("busy", DeviceBusyError, "another program holds it"),
])
def test_opening_errors_say_what_to_do(rendered, fault, error, says):
    _, be = emulated(rendered, faults=Faults(open_error=fault))
    with pytest.raises(error, match=says):
        KinectUSB(backend=be).open()


def test_no_device_and_unknown_serials_are_named(rendered):
    with pytest.raises(NoDeviceError, match="no Kinect for Xbox 360.*power adapter"):
        KinectUSB(backend=EmulatorBackend([]))
    a = EmulatedKinect(ArrayDevice(rendered, serial="A00366A08793039A"))
    b = EmulatedKinect(ArrayDevice(rendered, serial="B00367707435043B"), hub_port=2)
    be = EmulatorBackend([a, b])
    assert [i.serial for i in list_kinects(be)] == ["A00366A08793039A", "B00367707435043B"]
    assert all(i.model == "1414" for i in list_kinects(be))
    with pytest.raises(NoDeviceError,
                       match=r"no Kinect with serial 'C1'; attached: A00366A08793039A, B00367707435043B"):
        KinectUSB("C1", backend=be)
    with pytest.raises(DeviceError, match="2 Kinects are attached"):
        KinectUSB(backend=be)
    with KinectUSB("B00367707435043B", backend=be) as k:     # each camera finds its own motor
        k.set_led("red")
        k.set_tilt(-12.5)
        acc = k.accelerometer()
    assert b.source.led == "red" and a.source.led == "green"
    assert b.source.tilt_deg == -12.5 and acc.tilt_deg == -12.5
    np.testing.assert_array_equal(acc.counts, [0, 819, 0])


def test_depth_in_mm_uses_the_devices_own_parameters(rendered):
    from scenes.paper_rig import paper_rig
    k1 = paper_rig().kinect("K1")
    src = ArrayDevice(rendered)
    src.kinect = k1                       # the emulator reports the parameters of this model
    be = EmulatorBackend([EmulatedKinect(src)])
    with KinectUSB(backend=be) as k:
        raw = rendered["depth"][0]
        ok = raw < 2047
        np.testing.assert_allclose(k.depth_mm(raw)[ok], 1000 * k1.depth.z_from_raw(raw[ok]), atol=0.01)


def test_a_stream_being_stopped_is_not_running_to_a_reader_on_another_thread(rendered, monkeypatch):
    """While stop() tears a stream down, a read_frame on another thread is told the stream is
    not running (StreamError), never what the half-torn-down reader would raise (a KeyError once
    its reader was gone): the stream check's readers stop cleanly when a video stream switches."""
    from hardware.errors import StreamError
    emu, be = emulated(rendered)
    with KinectUSB(backend=be, sensor="K1") as k:
        k.start("depth")
        k.read_frame("depth", timeout_s=5.0)
        seen = {}
        real_stop = type(k)._stop

        def stop(self, stream):
            seen["running"] = stream in self.running
            try:
                self.read_frame(stream, timeout_s=0.1)
            except Exception as e:       # what a reader thread would get at this moment
                seen["read"] = type(e)
            real_stop(self, stream)

        monkeypatch.setattr(type(k), "_stop", stop)
        k.stop("depth")
    assert seen == {"running": False, "read": StreamError}
