"""Issue 15, items 1–3: the driver keeps transfers queued, against emulated Kinects that run on the
wall clock (a microframe every 125 µs, a packet that finds no queued transfer is lost). Every
frame delivered is compared with what the device sent, bit for bit; the reader before issue 15
(one synchronous transfer at a time) is run as the negative control: it must lose most frames,
or this test could not fail. The figures with CPU time: bench/bench_hardware.py --streaming.

Real time: `make test` runs this module alone, after the others (a host that streams, not one
whose other core renders: beside the suite's other worker a slower machine's host kept 93–95 %
of frames whole). Run it alone too: `pytest tests/hardware/test_streaming.py`."""
import pytest

from hardware.emulated_rig import single_transfer_reader, streaming_rig
from hardware.iso_transport import PACKETS, TRANSFERS
from hardware.stream_check import stream_check

pytestmark = pytest.mark.slow

#: Issue 15's figure: frames assembled whole, of all the device sent while streaming.
WHOLE_MIN = 0.99


def check(n_devices, seconds, **kw):
    switching = kw.pop("switching", False)
    rig = streaming_rig(n_devices, **kw)
    try:
        reps = stream_check(rig.drivers, ("depth", "rgb_bayer"), seconds, expected=rig.expected,
                            switching={rig.names[-1]: 1.0} if switching else None)
    finally:
        rig.close()
    return reps, rig


def test_two_kinects_stream_depth_and_colour_whole_for_ten_seconds():
    assert TRANSFERS >= 8 and PACKETS >= 8
    reps, rig = check(2, 10.0)
    for r in reps:
        assert not r.errors, (r.device, r.stream, r.errors)
        # 10 s at 30 frames/s: what the device sent, nearly all of it assembled whole …
        assert r.frames_whole + r.frames_incomplete >= 290, r
        assert r.whole_fraction >= WHOLE_MIN, r
        # … and every frame read is the one sent with its timestamp, bit for bit
        assert r.corrupt == 0 and r.frames_read >= 250, r


def test_a_device_switching_its_video_stream_does_not_cost_the_others_frames():
    reps, rig = check(3, 5.0, switching=True)
    for r in reps:
        assert not r.errors and r.corrupt in (0, None), r
    whole = sum(r.frames_whole for r in reps)
    assert whole / (whole + sum(r.frames_incomplete for r in reps)) >= WHOLE_MIN
    assert {r.stream for r in reps if r.device == rig.names[-1]} == {"depth", "rgb_bayer", "ir"}
    steady = [r for r in reps if r.device != rig.names[-1]]
    assert all(r.whole_fraction >= WHOLE_MIN for r in steady), steady


def test_packets_lost_on_the_wire_never_reach_a_delivered_frame():
    """1 % of packets lost: a frame of 242 packets is whole 9 % of the time; those are delivered,
    bit-identical, and the others never."""
    reps, _ = check(2, 4.0, loss_rate=0.01)
    depth = [r for r in reps if r.stream == "depth"]
    assert all(r.corrupt == 0 for r in reps), reps
    assert all(r.frames_incomplete > 5 * r.frames_whole > 0 for r in depth), depth
    assert sum(r.frames_read for r in reps) > 0


def test_the_reader_before_issue_15_loses_most_frames_on_the_wall_clock():
    rig = streaming_rig(1)
    try:
        old = single_transfer_reader(rig, "depth", 3.0)
    finally:
        rig.close()
    assert old["lost_bus"] > 100, old                      # packets sent between two reads
    assert old["whole"] < 0.5 * (old["whole"] + old["incomplete"]), old
