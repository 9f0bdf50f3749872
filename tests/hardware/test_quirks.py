"""libfreenect's quirks in the PyUSB driver, each played by the emulated Kinect (issue 15, item 4).

- A register write answered with a non-zero status ([0005 0001], as real 1414 units answer while
  streaming normally) is counted and logged, not fatal: the device opens, streams and delivers
  whole frames, bit for bit.
- A Kinect for Windows (045E:02BF) streams only in interface 0's alternate setting 1: the driver
  selects it; a driver that does not gets the emulator's refusal, said plainly.
- A model 1473 / Kinect for Windows reports an all-zero camera serial and is known by its audio
  device's serial (the audio device behind the same hub); without one, the zero serial stays
  and says so.
- Two attached Kinects with one serial: an error naming the serial, both places on USB, and
  what to do.
"""
import dataclasses
import logging

import numpy as np
import pytest

from calib.errors import KinectnetError
from calib.rig import Rig
from hardware.errors import DeviceError, DuplicateSerialError, NoDeviceError, StreamError
from hardware.protocol import ZERO_SERIAL
from hardware.pyusb_driver import KinectUSB, list_kinects
from hardware.iso_transport import TRANSFERS
from hardware.usb_emulator import ArrayDevice, EmulatedIsoTransport, EmulatedKinect, EmulatorBackend, Faults

SERIAL_A = "A00366A08793039A"
SERIAL_B = "B00367707435043B"
NONZERO_STATUS = (0x0005, 0x0001)    # what some real 1414s answer a register write with
START_DEPTH_WRITES = 7               # the register writes that start depth (notes §2)


@pytest.fixture(scope="module")
def frames():
    """Two distinct frames of each stream (random values in each stream's range)."""
    rng = np.random.default_rng(15)
    return {"depth": [rng.integers(0, 2047, (480, 640)).astype(np.uint16) for _ in range(2)],
            "rgb_bayer": [rng.integers(0, 256, (480, 640)).astype(np.uint8) for _ in range(2)]}


def kinect(frames, serial=SERIAL_A, **kw) -> EmulatedKinect:
    return EmulatedKinect(ArrayDevice(frames, serial=serial), keep_frames=True, **kw)


def whole_frames(dev: KinectUSB, emu: EmulatedKinect, stream: str, n: int) -> None:
    """``n`` frames, each bit-identical to the one the emulated device sent with its timestamp."""
    for _ in range(n):
        f = dev.read_frame(stream, timeout_s=5.0)
        np.testing.assert_array_equal(f.data, emu.sent_frames[stream][f.timestamp])
    c = dev.counters[stream]
    assert c.frames_incomplete == 0 and c.packets_lost == 0 and c.packets_bad == 0, c


# --- 1. a non-zero write status ---------------------------------------------------------------------
def test_a_nonzero_register_write_status_is_counted_and_logged_not_fatal(frames, caplog):
    emu = kinect(frames, faults=Faults(write_status_reply=NONZERO_STATUS))
    caplog.set_level(logging.DEBUG, logger="hardware.pyusb_driver")
    with KinectUSB(backend=EmulatorBackend([emu]), sensor="K1") as k:
        k.start("depth")
        whole_frames(k, emu, "depth", 3)
        assert k.write_status_warnings == START_DEPTH_WRITES
        assert k.counters["depth"].write_status_warnings == START_DEPTH_WRITES
        assert f"{START_DEPTH_WRITES} register write(s) answered with a non-zero status" in k.describe()
        k.stop("depth")
        assert k.write_status_warnings == START_DEPTH_WRITES + 1          # the stop's write too
    assert emu.registers[0x06] == 0                                       # it was written all the same
    records = [r for r in caplog.records if r.name == "hardware.pyusb_driver"]
    warnings = [r for r in records if r.levelno == logging.WARNING]
    # one warning for the kind of reply (then debug: a capture writes these at every start)
    assert len(warnings) == 1 and len(records) == START_DEPTH_WRITES + 1, [r.getMessage() for r in records]
    assert "K1" in warnings[0].getMessage() and "answered [0005 0001], not [0000]" in warnings[0].getMessage()


def test_a_bare_ack_is_no_warning(frames, caplog):
    emu = kinect(frames)
    caplog.set_level(logging.DEBUG, logger="hardware.pyusb_driver")
    with KinectUSB(backend=EmulatorBackend([emu])) as k:
        k.start("depth")
        whole_frames(k, emu, "depth", 1)
        assert k.write_status_warnings == 0 and k.counters["depth"].write_status_warnings == 0
        assert "non-zero status" not in k.describe()
    assert not [r for r in caplog.records if r.name == "hardware.pyusb_driver"]


# --- 2. the Kinect for Windows' alternate setting -----------------------------------------------------
def test_a_kinect_for_windows_streams_in_alternate_setting_1(frames):
    emu = kinect(frames, serial=SERIAL_B, model="K4W")
    be = EmulatorBackend([emu])
    (info,) = list_kinects(be)
    assert (info.serial, info.model) == (SERIAL_B, "K4W")              # its audio device's serial
    with KinectUSB(SERIAL_B, backend=be) as k:
        assert emu.altsetting == 1
        k.start("depth")
        k.start("rgb_bayer")
        whole_frames(k, emu, "depth", 3)
        whole_frames(k, emu, "rgb_bayer", 3)


def test_a_driver_that_skips_the_alternate_setting_gets_the_emulators_refusal(frames, monkeypatch):
    emu = kinect(frames, model="K4W")
    monkeypatch.setattr(KinectUSB, "_select_k4w_alt_setting", lambda self: None)
    with KinectUSB(backend=EmulatorBackend([emu])) as k:
        with pytest.raises(DeviceError, match=r"starting the depth stream: .*endpoint 0x82 is not in its camera's "
                                              r"interface 0 alternate setting 0.*alternate setting 1") as e:
            k.start("depth")
        assert k.running == () and not k._readers                     # nothing left half-started
    assert getattr(e.value.__cause__, "errno", None) == 5               # EIO, as libusb reports it on Linux
    assert emu.altsetting == 0 and emu.streams[0x82] is None           # the device never streamed


def test_transfers_the_host_refuses_are_an_error_at_start_not_a_timeout(frames, monkeypatch):
    # what a real host's libusb does to a K4W left in setting 0: every submission refused
    def refuse(self, t):
        raise OSError(5, "libusb_submit_transfer: error -1")
    monkeypatch.setattr(EmulatedIsoTransport, "_submit", refuse)
    with KinectUSB(backend=EmulatorBackend([kinect(frames)])) as k:
        with pytest.raises(StreamError, match=rf"the host refused all {TRANSFERS} isochronous transfers of the "
                                              rf"depth stream on endpoint 0x82"):
            k.start("depth")


# --- 3. serials of 1473s and Kinects for Windows --------------------------------------------------------
def test_a_1473_is_known_by_its_own_audio_devices_serial(frames):
    c1, c2 = "C00000000000473A", "C00000000000473B"
    a = kinect(frames, serial=c1, model="1473", hub_port=1)
    b = kinect(frames, serial=SERIAL_A, model="1414", hub_port=2)     # its audio device has a serial of its own
    c = kinect(frames, serial=c2, model="1473", hub_port=3)
    be = EmulatorBackend([a, b, c])
    infos = list_kinects(be)
    assert [(i.serial, i.model) for i in infos] == [(c1, "1473"), (SERIAL_A, "1414"), (c2, "1473")]
    assert "serial of its audio device 045E:02AD" in infos[0].describe() and infos[1].note == ""
    with KinectUSB(c2, backend=be) as k:                               # opened by that serial
        assert (k.info.bus, k.info.address) == (infos[2].bus, infos[2].address)
        k.start("depth")
        whole_frames(k, c, "depth", 2)
        with pytest.raises(StreamError, match="no motor device"):      # a 1473 has none of its own
            k.set_led("red")


def test_a_1473_without_its_audio_device_keeps_the_zero_serial_and_says_so(frames):
    emu = kinect(frames, model="1473", audio=False)
    be = EmulatorBackend([emu])
    (info,) = list_kinects(be)
    assert info.serial == ZERO_SERIAL
    assert "no audio device (045E:02AD" in info.describe() and "cannot be told apart" in info.describe()
    with KinectUSB(ZERO_SERIAL, backend=be) as k:
        assert "no audio device" in k.describe()
        k.start("depth")
        whole_frames(k, emu, "depth", 1)


# --- 4. one serial, two Kinects -----------------------------------------------------------------------
def one_sensor_rig(serial: str) -> Rig:
    from scenes.paper_rig import paper_rig
    full = paper_rig()
    ref = dataclasses.replace(full.sensor(full.reference), serial=serial)
    return Rig((ref,), full.reference, full.T_world_ref, name="dup")


def test_two_kinects_with_one_serial_are_named_with_what_to_do(frames):
    from kinectnet.rig_capture import open_rig_devices, rig_serials
    be = EmulatorBackend([kinect(frames, bus=1), kinect(frames, bus=2)])
    rig = one_sensor_rig(SERIAL_A)
    says = (rf"two attached Kinects report serial {SERIAL_A} \(bus 1 address 11, bus 2 address 14\): kinectnet "
            rf"chooses a Kinect by its serial, so it cannot tell these apart: unplug all but one")
    with pytest.raises(DuplicateSerialError, match=rf"rig 'dup': sensor {rig.reference}: {says}"):
        rig_serials(rig, list_kinects(be))
    with pytest.raises(DuplicateSerialError, match=says) as e:
        open_rig_devices(rig, backend=be)
    assert isinstance(e.value, KinectnetError) and "\n" not in str(e.value)   # the command line's one line
    with pytest.raises(DuplicateSerialError, match=says):
        KinectUSB(SERIAL_A, backend=be)
    assert all("the same serial as the Kinect at bus" in i.note for i in list_kinects(be))


def test_two_1473s_without_audio_devices_are_told_why_they_share_the_zero_serial(frames):
    be = EmulatorBackend([kinect(frames, model="1473", audio=False, hub_port=1),
                          kinect(frames, model="1473", audio=False, hub_port=2)])
    with pytest.raises(DuplicateSerialError, match=rf"two attached Kinects report serial {ZERO_SERIAL} \(bus 1 "
                                                   rf"address 11, bus 1 address 14\): their cameras report the "
                                                   rf"all-zero serial of a model 1473.*udev rule"):
        KinectUSB(ZERO_SERIAL, backend=be)
    with pytest.raises(NoDeviceError, match="no Kinect with serial"):     # nor is any other serial theirs
        KinectUSB(SERIAL_A, backend=be)
