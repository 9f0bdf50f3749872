"""kinectnet.rig_capture.capture_floor and the captures on the wall clock (issue 15, item 6).

Two sensors of the paper's rig (K1, K0), the empty bay, 2 depth frames each: through emulated
USB Kinects on the wall clock (a microframe every 125 µs, each frame rendered once and sent when
ready) the frames are the ones the simulated devices render on demand, bit for bit — so no frame
rendered before its sensor's stream (or its slot's other projector) started was kept. And the
failures a technician meets half-way: a Kinect unplugged mid-scan, a stream that stalls on the
floor; each names the device, keeps the frames before it, and leaves an earlier capture as it was.
"""
from __future__ import annotations

import numpy as np
import pytest

from calib.rig import Rig
from hardware.capture_folder import read_capture_folder
from hardware.usb_emulator import Faults
from kinectnet.rig_capture import EMPTY_BAY, CaptureInterrupted, capture_floor, capture_scan
from kinectnet.sim_rig import SimulatedOperator, emulated_rig, simulated_rig
from scenes.paper_rig import paper_rig

FRAMES = 2
DEPTH_PACKETS = 242          # one depth frame on the wire


def two_sensor_rig() -> Rig:
    full = paper_rig()
    return Rig(tuple(full.sensor(n) for n in ("K1", "K0")), "K1", full.T_world_ref, name="paper-K1-K0")


def _run(path: str, what, out, faults=None, frame_timeout_s=None, slots=(("K1", "K0"),), **kw):
    rig = two_sensor_rig()
    sims = simulated_rig(rig, seed=3)
    devices = sims if path == "sim" else emulated_rig(sims, faults, clock="wall")[0]
    for d in devices.values():
        d.frame_timeout_s = frame_timeout_s or d.frame_timeout_s
    op = SimulatedOperator(sims, rig, seed=5)
    for d in devices.values():
        d.open()
    try:
        if what == "floor":
            return capture_floor(devices, rig, out, FRAMES, op, source="render", **kw)
        return capture_scan(devices, rig, out, slots, op, streams=("depth",), source="render", **kw)
    finally:
        for d in devices.values():
            d.close()


@pytest.fixture(scope="module")
def floors(tmp_path_factory):
    root = tmp_path_factory.mktemp("floor")
    return {p: read_capture_folder(_run(p, "floor", root / p)) for p in ("sim", "usb")}


def test_the_floor_is_each_sensor_alone_frames_of_depth_only(floors):
    cap = floors["usb"]
    assert cap.scene["kind"] == EMPTY_BAY and cap.scene["frames_per_sensor"] == FRAMES
    assert [f.sensor for f in cap.frames] == ["K1"] * FRAMES + ["K0"] * FRAMES
    assert all(f.streams == ("depth_raw",) for f in cap.frames)


def test_the_wall_clock_usb_rig_delivers_the_frames_rendered_on_demand_bit_for_bit(floors):
    a, b = floors["sim"], floors["usb"]
    valid = 0
    for fa, fb in zip(a.frames, b.frames, strict=True):
        da, db = a.load(fa, "depth_raw"), b.load(fb, "depth_raw")
        valid += int((da < 2047).sum())
        assert np.array_equal(da, db), (fa.id, int((da != db).sum()))
    # the floor at a grazing angle gives a few hundred pixels a frame (issue 16): something to compare
    assert valid > 100, valid


def _record_renders(sims) -> dict:
    """Wrap each simulated device so every frame it renders is logged with the number of other
    projectors lighting it then: sensor → [(others, array)]."""
    log = {n: [] for n in sims}
    for n, d in sims.items():
        state = {}

        def others(orig=d.other_projectors, state=state):
            out = orig()
            state["others"] = len(out)
            return out

        def read(stream, timeout_s=None, orig=d.read_frame, state=state, n=n):
            f = orig(stream, timeout_s)
            log[n].append((state.get("others"), f.data))
            return f

        d.other_projectors, d.read_frame = others, read
    return log


def test_a_slot_through_the_wall_clock_keeps_a_frame_lit_by_both_projectors(tmp_path, monkeypatch):
    """On the wall clock a device renders from the moment its stream starts — before the slot's
    other device has started — and keeps rendering; the frame kept must be one rendered with
    the other's projector on (found among the renders by its content). Each start here takes
    half a second more, as a real Kinect's (register writes, the projector coming up) may: K1's
    first frame is then rendered before K0's projector is on."""
    import time

    from hardware.pyusb_driver import KinectUSB
    real_start = KinectUSB._start

    def slow_start(self, stream):
        real_start(self, stream)
        time.sleep(0.5)

    monkeypatch.setattr(KinectUSB, "_start", slow_start)
    rig = two_sensor_rig()
    sims = simulated_rig(rig, seed=3)
    log = _record_renders(sims)
    devices = emulated_rig(sims, clock="wall")[0]
    for d in devices.values():
        d.open()
    try:
        out = capture_scan(devices, rig, tmp_path / "scan", [("K1", "K0")], SimulatedOperator(sims, rig, seed=5),
                           streams=("depth",), source="render")
    finally:
        for d in devices.values():
            d.close()
    cap = read_capture_folder(out)
    for f in cap.frames:
        kept = cap.load(f, "depth_raw")
        lit = [o for o, data in log[f.sensor] if np.array_equal(data, kept)]
        assert lit == [1], (f.sensor, lit, [o for o, _ in log[f.sensor]])


def test_a_kinect_unplugged_mid_scan_is_named_and_an_earlier_scan_is_kept(tmp_path):
    slots = (("K1",), ("K0",))
    earlier = _run("sim", "scan", tmp_path / "scan", slots=slots)
    before = {p.name: p.read_bytes() for p in earlier.iterdir() if p.is_file()}
    # K1's slot goes by, then K0 is unplugged half-way through its first frame
    faults = {"K0": Faults(unplug_after=DEPTH_PACKETS // 2)}
    with pytest.raises(CaptureInterrupted) as e:
        _run("usb", "scan", earlier, faults, slots=slots, overwrite=True)
    msg = str(e.value)
    assert "K0" in msg and "disconnected" in msg and "scan.interrupted" in msg, msg
    kept = read_capture_folder(e.value.path)
    assert [f.sensor for f in kept.frames] == ["K1"] and "K0" in kept.scene["interrupted"]
    assert {p.name: p.read_bytes() for p in earlier.iterdir() if p.is_file()} == before


def test_a_stream_that_stalls_on_the_floor_is_named_with_what_arrived(tmp_path):
    # K0 stalls in its second kept frame (two settle frames, one kept, then silence)
    faults = {"K0": Faults(stall_after=DEPTH_PACKETS * 3 + DEPTH_PACKETS // 2)}
    with pytest.raises(CaptureInterrupted) as e:
        # a stall is told by the timeout: a real Kinect's 2 s; here long enough for a render
        # under the suite's load, short enough not to wait the emulated rig's minute
        _run("usb", "floor", tmp_path / "floor", faults, frame_timeout_s=8.0)
    msg = str(e.value)
    assert "K0" in msg and "no whole depth frame" in msg, msg
    kept = read_capture_folder(e.value.path)
    assert [f.sensor for f in kept.frames] == ["K1"] * FRAMES + ["K0"]
