"""hardware.pyusb_driver: the PyUSB driver against the emulated Kinect: the protocol in the loop, faults and all.

What the issue asks, measured here:
- 300 frames of each stream reassembled bit-exactly equal to what the emulated device sent (the
  simulator's renders, a few of each cycled: rendering 900 frames would take minutes);
- 1 % of packets lost at random: no corrupted frame delivered, the incomplete ones counted;
- unplugged mid-stream: DeviceDisconnected, the frames before it delivered;
- permission denied / busy / no device: each a message saying what to do.
"""
import struct
from types import SimpleNamespace

import numpy as np
import pytest

from hardware.errors import (DeviceBusyError, DeviceDisconnected, DeviceError, DevicePermissionError, FrameTimeout,
                             NoDeviceError, StreamError)
from hardware.protocol import Opcode
from hardware.pyusb_driver import KinectUSB, list_kinects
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


# --- a camera's audio device (its serial) -----------------------------------------------------------------
def test_an_audio_serial_is_never_borrowed_from_another_kinect():
    # no port numbers (a platform that gives none): a hub cannot pair them, and with two cameras
    # on the bus the only audio device could be either's — libfreenect would lend it to both
    from hardware.pyusb_driver import _sibling
    cam1, cam2 = (SimpleNamespace(bus=1, address=a, port_numbers=None) for a in (4, 7))
    audio = SimpleNamespace(bus=1, address=5, port_numbers=None)
    assert _sibling(cam1, [audio], [cam1, cam2]) is None and _sibling(cam2, [audio], [cam1, cam2]) is None
    assert _sibling(cam1, [audio], [cam1]) is audio                    # alone, it is the camera's
    hubbed = SimpleNamespace(bus=1, address=6, port_numbers=(2, 2))
    assert _sibling(SimpleNamespace(bus=1, address=8, port_numbers=(2, 3)), [audio, hubbed], [cam1, cam2]) is hubbed
