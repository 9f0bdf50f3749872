"""hardware.stream_check: what stream_check reports — frames read, the driver's counts, frames that
differ from what was sent, a failing stream's error — and a device switching its video stream,
against quick fake devices (no USB, no wall-clock streaming: those are tests/hardware/test_streaming.py)."""
import time

import numpy as np
import pytest

from hardware.device import STREAMS, AccelReading, Device, DeviceInfo, Frame
from hardware.errors import DeviceDisconnected
from hardware.stream_check import StreamReport, stream_check


class Quick(Device):
    """Frames every 2 ms: each read counts one whole frame and, every fourth, one incomplete one
    and a lost packet, as a driver's counters would; ``fail`` raises from the reads of that stream."""

    def __init__(self, serial, fail=None):
        super().__init__(DeviceInfo(serial, "fake", backend="fake"), sensor=serial)
        self.fail = fail
        self.seq = {}

    def _open_device(self): pass

    def _close_device(self): pass

    def _start(self, stream):
        self.seq[stream] = 0

    def _stop(self, stream): pass

    def _read_frame(self, stream, timeout_s):
        time.sleep(0.002)
        if stream == self.fail:
            raise DeviceDisconnected(f"{self.serial} disconnected while reading the {stream} stream")
        n = self.seq[stream]
        self.seq[stream] += 1
        c = self.counters[stream]
        c.frames += 1
        c.packets += 10
        if n % 4 == 3:
            c.frames_incomplete += 1
            c.packets_lost += 1
        return Frame(stream, np.full(STREAMS[stream].shape, n % 2, STREAMS[stream].dtype), n, time.monotonic(), n,
                     self.serial)

    def _accelerometer(self):
        return AccelReading(np.array([0, 819, 0]))

    def _set_tilt(self, degrees): pass

    def _set_led(self, state): pass


def sent_as_read_except_every_third(dev, stream, frame):
    """What 'the device sent': the frame itself, but for every third sequence number another."""
    return frame.data if frame.sequence % 3 else frame.data + 1


def test_each_stream_is_reported_with_the_drivers_counts_and_the_frames_that_differ():
    devs = {"K0": Quick("K0").open(), "K1": Quick("K1").open()}
    reps = stream_check(devs, ("depth", "rgb_bayer"), 0.3, expected=sent_as_read_except_every_third)
    assert sorted((r.device, r.stream) for r in reps) == [("K0", "depth"), ("K0", "rgb_bayer"),
                                                          ("K1", "depth"), ("K1", "rgb_bayer")]
    for r in reps:
        assert not r.errors and r.frames_read >= 5, r
        assert r.corrupt == len(range(0, r.frames_read, 3)), r       # sequence 0, 3, 6, …
        # the counts are the driver's, taken as the check ends (a read under way may finish after)
        assert r.frames_whole in (r.frames_read - 1, r.frames_read), r
        assert r.frames_incomplete == r.frames_whole // 4 and r.packets_lost == r.frames_incomplete, r
        assert r.packets == 10 * r.frames_whole, r
    assert all(d.running == () for d in devs.values())              # every stream stopped after
    plain = stream_check({"K0": devs["K0"]}, ("depth",), 0.1)
    assert plain[0].corrupt is None and plain[0].frames_read > 0   # nothing to compare with


def test_a_stream_that_fails_is_reported_not_raised():
    dev = Quick("K0", fail="rgb_bayer").open()
    reps = {r.stream: r for r in stream_check({"K0": dev}, ("depth", "rgb_bayer"), 0.2)}
    assert reps["rgb_bayer"].errors == ["DeviceDisconnected: K0 disconnected while reading the rgb_bayer stream"]
    assert reps["rgb_bayer"].frames_read == 0 and not reps["depth"].errors and reps["depth"].frames_read > 0


def test_a_switching_device_reports_both_video_streams_and_its_readers_stop_cleanly():
    devs = {"K0": Quick("K0").open(), "K1": Quick("K1").open()}
    reps = stream_check(devs, ("depth", "rgb_bayer"), 0.5, switching={"K1": 0.12})
    assert {(r.device, r.stream) for r in reps} == {("K0", "depth"), ("K0", "rgb_bayer"), ("K1", "depth"),
                                                    ("K1", "rgb_bayer"), ("K1", "ir")}
    assert all(not r.errors for r in reps), [r.errors for r in reps]
    k1 = {r.stream: r for r in reps if r.device == "K1"}
    # colour and IR took turns, each more than once: the driver's counts of every run added up
    # (a read under way as a run ends may be read but not counted: one a run at most)
    assert k1["rgb_bayer"].frames_whole >= k1["rgb_bayer"].frames_read - 3 > 0
    assert k1["ir"].frames_whole >= k1["ir"].frames_read - 3
    assert k1["ir"].frames_read > 0 and k1["depth"].frames_read > k1["rgb_bayer"].frames_read


@pytest.mark.parametrize("whole, incomplete, fraction", [(3, 1, 0.75), (0, 4, 0.0), (5, 0, 1.0)])
def test_the_whole_fraction(whole, incomplete, fraction):
    assert StreamReport("K0", "depth", frames_whole=whole, frames_incomplete=incomplete).whole_fraction == fraction


def test_no_frames_is_no_fraction():
    assert np.isnan(StreamReport("K0", "depth").whole_fraction)
