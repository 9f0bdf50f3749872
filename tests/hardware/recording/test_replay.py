"""hardware.recording.replay: ReplayDevice plays a recording through the Device interface."""
import numpy as np
import pytest

from hardware.device import Frame
from hardware.errors import FrameTimeout, StreamError
from hardware.recording import RecordingWriter, ReplayDevice
from tests.hardware.recording.conftest import SERIAL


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
