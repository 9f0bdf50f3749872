"""hardware.device: the Device interface's own checks (stream names, open, the shared video
endpoint, tilt and LED ranges, close), played by a stub that records what reaches it; the
streams' table, accelerometer readings, DeviceInfo lines and counters."""
import math

import numpy as np
import pytest

from hardware.device import STREAMS, AccelReading, Device, DeviceInfo, Frame, StreamCounters
from hardware.errors import StreamError


class Stub(Device):
    """A Device whose implementation only records the calls that reach it."""

    def __init__(self, fail_stop=False):
        super().__init__(DeviceInfo("A00366A08793039A", "1414"), sensor="K1")
        self.calls = []
        self.fail_stop = fail_stop

    def _open_device(self):
        self.calls.append("open")

    def _close_device(self):
        self.calls.append("close")

    def _start(self, stream):
        self.calls.append(("start", stream))

    def _stop(self, stream):
        self.calls.append(("stop", stream))
        if self.fail_stop:
            raise OSError("gone")

    def _read_frame(self, stream, timeout_s):
        self.calls.append(("read", stream, timeout_s))
        return Frame(stream, np.zeros(STREAMS[stream].shape, STREAMS[stream].dtype), 0, 0.0, 0, self.serial)

    def _accelerometer(self):
        return AccelReading(np.array([0, 819, 0]))

    def _set_tilt(self, degrees):
        self.calls.append(("tilt", degrees))

    def _set_led(self, state):
        self.calls.append(("led", state))


def test_the_streams_are_the_kinects():
    """Depth 640 × 480 11-bit (2047 = no data), IR 640 × 488 10-bit, Bayer 640 × 480 8-bit (notes §4)."""
    assert {s: (v.shape, v.dtype, v.max_value) for s, v in STREAMS.items()} == {
        "depth": ((480, 640), np.uint16, 2047), "ir": ((488, 640), np.uint16, 1023),
        "rgb_bayer": ((480, 640), np.uint8, 255)}


def test_a_device_must_be_open_and_streams_known():
    d = Stub()
    with pytest.raises(StreamError, match=r"Kinect A00366A08793039A \(K1\): the device is not open"):
        d.start("depth")
    with pytest.raises(StreamError, match="not open"):
        d.accelerometer()
    with d:
        assert d.is_open and d.calls == ["open"]
        with pytest.raises(StreamError, match=r"unknown stream 'rgb'; expected one of \['depth', 'ir', 'rgb_bayer'\]"):
            d.start("rgb")
        with pytest.raises(StreamError, match=r"stream 'depth' is not running; start it first \(running: none\)"):
            d.read_frame("depth")
        assert d.accelerometer().g.tolist() == [0.0, 1.0, 0.0]
    assert not d.is_open and d.calls == ["open", "close"]


def test_ir_and_colour_exclude_each_other_and_start_restarts_the_counters():
    with Stub() as d:
        d.start("rgb_bayer")
        d.counters["rgb_bayer"].frames = 5
        d.start("rgb_bayer")                           # running already: nothing happens
        assert d.counters["rgb_bayer"].frames == 5 and d.calls.count(("start", "rgb_bayer")) == 1
        with pytest.raises(StreamError, match=r"cannot start 'ir' while 'rgb_bayer' runs: .*stop 'rgb_bayer' first"):
            d.start("ir")
        d.start("depth")                               # depth has an endpoint of its own
        assert d.running == ("depth", "rgb_bayer")
        d.read_frame("depth")
        d.read_frame("depth", timeout_s=0.5)
        assert d.calls[-2:] == [("read", "depth", 2.0), ("read", "depth", 0.5)]   # frame_timeout_s by default
        d.stop("rgb_bayer")
        d.stop("rgb_bayer")                            # not running: nothing happens
        assert d.calls.count(("stop", "rgb_bayer")) == 1
        d.start("ir")
        assert d.counters["ir"] == StreamCounters() and d.running == ("depth", "ir")
        d.stop("ir")
        d.start("rgb_bayer")
        assert d.counters["rgb_bayer"].frames == 0     # a start counts from 0 again


def test_close_stops_every_stream_even_when_a_stop_fails():
    d = Stub(fail_stop=True)
    d.open()
    d.start("depth")
    d.start("ir")
    d.close()
    assert sorted(c for c in d.calls if c[0] == "stop") == [("stop", "depth"), ("stop", "ir")]
    assert d.calls[-1] == "close" and not d.is_open and d.running == ()
    d.close()                                          # twice: nothing more
    assert d.calls.count("close") == 1


@pytest.mark.parametrize("degrees", [31.5, -40.0, float("nan"), float("inf")])
def test_tilt_beyond_the_motors_31_degrees_is_refused(degrees):
    with Stub() as d:
        with pytest.raises(StreamError, match=r"tilt .*°: expected a number within ±31° \(the motor's range\)"):
            d.set_tilt(degrees)
        d.set_tilt(31.0)
        d.set_tilt(-31)
        assert [c for c in d.calls if c[0] == "tilt"] == [("tilt", 31.0), ("tilt", -31.0)]


def test_led_states_are_checked():
    with Stub() as d:
        d.set_led("blink_red_yellow")
        with pytest.raises(StreamError, match=r"LED state 'blue': expected one of \['off', 'green', 'red'"):
            d.set_led("blue")
    assert [c for c in d.calls if c[0] == "led"] == [("led", "blink_red_yellow")]


def test_an_accelerometer_reading_in_g_and_its_gravity_direction():
    r = AccelReading(np.array([0, 819, -819]))           # 819 counts per g (notes §5)
    np.testing.assert_allclose(r.g, [0.0, 1.0, -1.0])
    np.testing.assert_allclose(r.gravity, [0.0, math.sqrt(0.5), -math.sqrt(0.5)])
    assert math.isnan(r.tilt_deg) and r.motor_status == "unknown"
    assert np.isnan(AccelReading(np.zeros(3)).gravity).all()    # no reading: no direction


def test_device_info_lines():
    on_usb = DeviceInfo("A00366A08793039A", "1414", bus=1, address=11)
    assert on_usb.describe() == "A00366A08793039A  model 1414  bus 001 device 011"
    sim = DeviceInfo("SIM0001", "simulated", backend="sim", note="a simulated sensor")
    assert sim.describe() == "SIM0001  model simulated  sim   (a simulated sensor)"


def test_counters_as_a_dict():
    c = StreamCounters(packets=10, packets_lost=2, frames=1)
    d = c.as_dict()
    assert d == {"packets": 10, "packets_lost": 2, "packets_bad": 0, "frames": 1, "frames_incomplete": 0,
                 "write_status_warnings": 0}
    d["frames"] = 9                                      # a copy: the counters stay
    assert c.frames == 1
