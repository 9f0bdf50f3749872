"""hardware.emulated_rig: the streaming figures' rig, built and taken down without streaming (the
wall-clock streaming through it, and single_transfer_reader, are tests/hardware/test_streaming.py:
they run alone, in real time)."""
import numpy as np

from hardware.device import STREAMS, Frame
from hardware.emulated_rig import cycle_frames, streaming_rig


def test_cycle_frames_are_distinct_frames_in_each_streams_range():
    a, b = cycle_frames(0), cycle_frames(1)
    for s, spec in STREAMS.items():
        assert len(a[s]) == 3
        for f in a[s]:
            assert f.shape == spec.shape and f.dtype == spec.dtype, s
            assert 0 <= f.min() and f.max() <= spec.max_value, s
        assert not np.array_equal(a[s][0], a[s][1]) and not np.array_equal(a[s][0], b[s][0]), s
    assert all(f.max() < 2047 for f in a["depth"])                    # no "no data" pixels: every one compared
    assert len(cycle_frames(0, n=5)["ir"]) == 5
    np.testing.assert_array_equal(cycle_frames(0)["depth"][2], a["depth"][2])   # the seed decides


def test_a_streaming_rig_opens_a_driver_on_each_emulated_kinect_and_closes_them():
    rig = streaming_rig(3)
    try:
        assert rig.names == ["K0", "K1", "K2"]
        serials = [rig.drivers[n].serial for n in rig.names]
        assert serials == [rig.kinects[n].serial for n in rig.names] and len(set(serials)) == 3
        assert all(rig.drivers[n].is_open and rig.drivers[n].sensor == n for n in rig.names)
        assert all(rig.kinects[n].clock == "wall" and rig.kinects[n].keep_frames for n in rig.names)
        assert rig.lost_no_transfer() == {"K0": 0, "K1": 0, "K2": 0}
        # what the device sent is found by the frame's timestamp, as the device's 32 bits
        sent = np.zeros((480, 640), np.uint16)
        rig.kinects["K1"].sent_frames["depth"] = {7: sent}
        frame = Frame("depth", sent, 7 + 2 ** 32, 0.0, 0, serials[1])
        assert rig.expected(rig.drivers["K1"], "depth", frame) is sent
        assert rig.expected(rig.drivers["K0"], "depth", frame) is None
        assert rig.expected(rig.drivers["K1"], "ir", frame) is None
    finally:
        rig.close()
    assert not any(d.is_open for d in rig.drivers.values())
