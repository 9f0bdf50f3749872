"""kinectnet.rig_capture: capturing a rig's devices, and the calibration through the USB stack.

The issue: "the whole internal + network calibration run once end-to-end through the emulated
devices (drivers and USB protocol in the loop), giving the same calibration as through the
simulated device". Here on two sensors of the paper's rig (K1, K0): K1's internal calibration
(12 views, the robust calibration's minimum) and the network calibration of the pair (2
placements), once with the simulated devices and once with the same devices behind emulated USB
Kinects and the PyUSB driver. Every frame is bit-identical, hence so is the calibration (bench/
bench_hardware.py --end-to-end runs all five sensors).
"""
import re

import numpy as np
import pytest

from calib.calibration_files import load_kinect_calibration
from calib.rig import Rig, RigSensor
from hardware.capture_folder import read_capture_folder
from hardware.errors import NoDeviceError
from hardware.usb_emulator import Faults
from kinectnet.rig_capture import CaptureInterrupted, capture_internal, capture_network, capture_scan, rig_serials
from kinectnet.sim_rig import SimulatedOperator, emulated_rig, simulated_rig
from scenes.paper_rig import paper_rig

VIEWS = 12
PLACEMENTS = 2


def two_sensor_rig() -> Rig:
    full = paper_rig()
    return Rig(tuple(full.sensor(n) for n in ("K1", "K0")), "K1", full.T_world_ref, name="paper-K1-K0")


def capture(path: str, out, faults=None):
    rig = two_sensor_rig()
    sims = simulated_rig(rig, seed=4)
    devices = sims if path == "sim" else emulated_rig(sims, faults)[0]
    op = SimulatedOperator(sims, rig, seed=9)
    for d in devices.values():
        d.open()
    try:
        capture_internal(devices, rig, out / "internal", VIEWS, op, sensors=["K1"])
        capture_network(devices, rig, out / "network", [("K1", "K0")], PLACEMENTS, op)
    finally:
        for d in devices.values():
            d.close()
    return rig, op


@pytest.fixture(scope="module")
def both(tmp_path_factory):
    out = {}
    for path in ("sim", "usb"):
        d = tmp_path_factory.mktemp(path)
        rig, op = capture(path, d)
        out[path] = (d, rig, op)
    return out


def test_the_usb_stack_delivers_the_simulated_frames_bit_for_bit(both):
    for part, streams in (("internal", ("ir", "rgb_bayer")), ("network", ("ir", "depth_raw", "rgb_bayer"))):
        a, b = (read_capture_folder(both[p][0] / part) for p in ("sim", "usb"))
        assert len(a.frames) == len(b.frames) > 0, part
        for fa, fb in zip(a.frames, b.frames):
            assert (fa.sensor, fa.view, fa.ir_projector, fa.lamps) == (fb.sensor, fb.view, fb.ir_projector, fb.lamps)
            for k in streams:
                assert np.array_equal(a.load(fa, k), b.load(fb, k)), (part, fa.id, k)
    internal = read_capture_folder(both["usb"][0] / "internal")
    assert all(f.ir_projector is False and f.lamps for f in internal.frames)      # the operator covered it
    # the capture's rig carries the depth model the device's firmware reports (through USB: the
    # emulator reports the parameters of the simulated sensor, to float32)
    true_k1 = paper_rig().kinect("K1").depth
    got = internal.rig.kinect("K1").depth
    assert got.doff == pytest.approx(true_k1.doff, abs=1e-3) and got.fb == pytest.approx(true_k1.fb, rel=1e-6)
    # every frame carries the accelerometer, read through the motor device: a level Kinect, ≈ 1 g down
    for f in internal.frames:
        assert abs(f.accel_counts[0]) <= 3 and abs(f.accel_counts[1] - 819) <= 3 and abs(f.accel_counts[2]) <= 3
    assert len({f.view for f in internal.frames}) == VIEWS


def test_the_calibration_through_usb_is_the_calibration_through_the_simulated_device(both, tmp_path):
    from kinectnet.calibrate import run_internal
    from kinectnet.network import read_network_views, run_network
    results = {}
    for path in ("sim", "usb"):
        d, rig, _ = both[path]
        run_internal(d / "internal", tmp_path / path / "cal", sensors=["K1"])
        k1, _ = load_kinect_calibration(tmp_path / path / "cal" / "K1.yaml")
        views, _, (pattern, square) = read_network_views(d / "network")
        net = run_network(views, {"K1": k1, "K0": rig.kinect("K0")}, "K1", pattern, square, rig)
        results[path] = (k1, net.rig)
    (k_sim, r_sim), (k_usb, r_usb) = results["sim"], results["usb"]
    assert k_sim.ir.K.tolist() == k_usb.ir.K.tolist() and k_sim.rgb.K.tolist() == k_usb.rgb.K.tolist()
    assert k_sim.ir.dist.tolist() == k_usb.ir.dist.tolist()
    assert np.array_equal(k_sim.T_rgb_ir, k_usb.T_rgb_ir)
    assert np.array_equal(r_sim.sensor("K0").T_ref_sensor, r_usb.sensor("K0").T_ref_sensor)
    # and it is a calibration: K1's IR focal within 2 px of the truth from 12 views
    assert abs(k_usb.ir.K[0, 0] - paper_rig().kinect("K1").ir.K[0, 0]) < 2.0


def test_a_device_unplugged_mid_capture_keeps_the_frames_before_it(tmp_path):
    rig = two_sensor_rig()
    sims = simulated_rig(rig, seed=4)
    # K0's camera goes half-way through its fourth depth frame (two settle frames, then the one kept)
    devices, _ = emulated_rig(sims, faults={"K0": Faults(unplug_after=242 * 3 + 100)})
    for d in devices.values():
        d.open()
    op = SimulatedOperator(sims, rig, seed=9)
    try:
        with pytest.raises(CaptureInterrupted, match=r"K0.*disconnected.*the 1 frames captured before it are saved"):
            capture_scan(devices, rig, tmp_path / "scan", [["K1"], ["K0"]], op)
    finally:
        for d in devices.values():
            d.close()
    saved = read_capture_folder(tmp_path / "scan")
    assert [f.sensor for f in saved.frames] == ["K1"]
    assert "disconnected" in saved.scene["interrupted"]
    assert saved.load(saved.frames[0], "depth_raw").shape == (480, 640)


def test_a_full_disk_on_the_last_frame_keeps_the_frames_before_it(tmp_path, monkeypatch):
    """The capture's files are written behind it: the last frame's file that cannot be written
    is found when the capture ends, and the frames before it are kept, the lost one named."""
    from calib.errors import OutputError
    from hardware.capture_folder import CaptureWriter
    real = CaptureWriter._write

    def write(self, rel, data):
        if rel == "K0/00001_depth_raw.png":
            raise OutputError(f"cannot write {rel} of the output folder {self.path}: No space left on device")
        real(self, rel, data)
    monkeypatch.setattr(CaptureWriter, "_write", write)
    rig = two_sensor_rig()
    sims = simulated_rig(rig, seed=4)
    for d in sims.values():
        d.open()
    with pytest.raises(CaptureInterrupted, match=r"cannot write K0/00001_depth_raw.png .*No space left.* — "
                                                 r"the 1 frames captured before it are saved"):
        try:
            capture_scan(sims, rig, tmp_path / "scan", [["K1"], ["K0"]], SimulatedOperator(sims, rig, seed=9))
        finally:
            for d in sims.values():
                d.close()
    saved = read_capture_folder(tmp_path / "scan")
    assert [f.sensor for f in saved.frames] == ["K1"] and "No space left" in saved.scene["interrupted"]
    assert not (tmp_path / "scan" / "K0").exists() or not any((tmp_path / "scan" / "K0").iterdir())


def test_an_operator_who_stops_keeps_the_views_accepted(tmp_path):
    from kinectnet.rig_capture import ConsoleOperator
    rig = two_sensor_rig()
    sims = simulated_rig(rig, seed=4)
    sim_op = SimulatedOperator(sims, rig, seed=9)
    answers = iter(["", "", "", "q"])            # covered + lamps, view 1, view 2, then stop

    class Operator(ConsoleOperator):             # the console's prompts, the simulation's hands
        def prepare_internal(self, sensor, device):
            super().prepare_internal(sensor, device)
            sim_op.prepare_internal(sensor, device)

        def place_board(self, sensors, view, wanted, attempt):
            super().place_board(sensors, view, wanted, attempt)
            sim_op.place_board(sensors, view, wanted, attempt)

    prompts = []
    op = Operator(ask=lambda p: (prompts.append(p), next(answers))[1], say=lambda m: None)
    with sims["K1"], pytest.raises(CaptureInterrupted, match=r"stopped by the operator — the 2 frames captured "
                                                             r"before it are saved"):
        capture_internal(sims, rig, tmp_path / "internal", 5, op, sensors=["K1"])
    assert "cover its projector window" in prompts[0] and "view 3/5: move the board" in prompts[3]
    saved = read_capture_folder(tmp_path / "internal")
    assert [f.view for f in saved.frames] == [0, 1] and saved.scene["interrupted"] == "stopped by the operator"


def test_rig_sensors_are_mapped_to_attached_serials_or_named():
    from hardware.device import DeviceInfo
    full = paper_rig()
    rig = Rig(tuple(RigSensor(s.name, s.kinect, s.T_ref_sensor, f"SER{i}") for i, s in enumerate(full)),
              full.reference, full.T_world_ref, name="serials")
    attached = [DeviceInfo(f"SER{i}", "1414") for i in range(5)]
    assert rig_serials(rig, attached) == {f"K{i}": f"SER{i}" for i in range(5)}
    with pytest.raises(NoDeviceError, match=r"no attached Kinect for K3 \(SER3\), K4 \(SER4\); attached: "
                                            r"\['SER0', 'SER1', 'SER2'\]"):
        rig_serials(rig, attached[:3])
    with pytest.raises(NoDeviceError, match=r"sensor\(s\) \['K0', 'K1', 'K2', 'K3', 'K4'\] have no serial"):
        rig_serials(full, attached)
    # a rig file naming one Kinect for two sensors would open it twice, its frames written as both
    import dataclasses
    twice = rig.with_sensor(dataclasses.replace(rig.sensor("K4"), serial="SER2"))
    with pytest.raises(NoDeviceError, match=r"sensors \['K2', 'K4'\] all name the Kinect with serial 'SER2'"):
        rig_serials(twice, attached)


def test_kinectnet_devices_says_plainly_when_there_are_none(monkeypatch, capsys):
    import hardware.pyusb_driver as drv
    from hardware.usb_emulator import ArrayDevice, EmulatedKinect, EmulatorBackend
    from kinectnet.cli import main
    monkeypatch.setattr(drv, "default_backend", lambda: EmulatorBackend([]))
    assert main(["devices"]) == 1
    assert "no Kinect attached" in capsys.readouterr().out
    frames = {"depth": [np.zeros((480, 640), np.uint16)]}
    be = EmulatorBackend([EmulatedKinect(ArrayDevice(frames, serial="A00366A08793039A")),
                          EmulatedKinect(ArrayDevice(frames, serial="B00367707435043B"), hub_port=2)])
    monkeypatch.setattr(drv, "default_backend", lambda: be)
    assert main(["devices"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in out] == ["A00366A08793039A", "B00367707435043B"]
    assert "model 1414" in out[0] and "bus 001" in out[0]


#: dc0, dc1 of K1 from 16 lamp-lit + 8 depth views through the colour poses: −0.09 … +0.17 % of
#: the truth over seeds 0–5 (the calibrated colour focal's error carries into the board's
#: distance); the bound is ≈ 3 × the widest.
DEPTH_VIEWS_DC_TOL = 0.005


def test_capture_internal_takes_depth_views_that_calibrate_the_depth_model(tmp_path):
    from kinectnet.calibrate import run_internal
    from kinectnet.rig_capture import depth_view_distance_m
    rig = two_sensor_rig()
    sims = simulated_rig(rig, seed=1)
    op = SimulatedOperator(sims, rig, seed=101)
    with sims["K1"]:
        capture_internal(sims, rig, tmp_path / "internal", 16, op, sensors=["K1"], depth_views=8)
    cap = read_capture_folder(tmp_path / "internal")
    depth = [f for f in cap.frames if "depth_raw" in f.files]
    assert [f.view for f in depth] == list(range(16, 24))           # numbered on after the lamp-lit views
    assert all("ir" not in f.files and "rgb" in f.files and not f.lamps for f in depth)
    # the boards stand near to far as asked (the board's median depth: a capture has no truth)
    from calib.corners import find_board_corners
    k = rig.kinect("K1")
    for i, f in enumerate(depth):
        c = find_board_corners(cap.load(f, "rgb"), (8, 6)).reshape(-1, 2)
        u0, v0 = np.rint(c.min(axis=0)).astype(int)
        u1, v1 = np.rint(c.max(axis=0)).astype(int)
        zi = np.nanmedian(k.depth.z_from_raw(cap.load(f, "depth_raw"))[v0:v1, u0:u1])
        lo, hi = depth_view_distance_m(i, 8)
        assert lo - 0.15 <= zi <= hi + 0.15, (i, zi, lo, hi)
    run = run_internal(tmp_path / "internal", tmp_path / "cal", sensors=["K1"])
    d = run.sensors[0].depth
    assert d is not None and len(d.views) == 8, run.sensors[0].depth_skipped
    rel = np.asarray(d.dc) / np.asarray(rig.kinect("K1").depth.dc) - 1
    print(f"depth views: dc {np.round(rel * 100, 3)} % of the truth, bootstrap σ "
          f"{np.round(np.asarray(d.dc_sigma) / np.abs(d.dc) * 100, 3)} %, residual {d.residual_kdu:.2f} kdu")
    assert np.all(np.abs(rel) < DEPTH_VIEWS_DC_TOL), rel
    k1, _ = load_kinect_calibration(tmp_path / "cal" / "K1.yaml")
    assert np.allclose(k1.depth.dc, d.dc) and (k1.depth.distortion is None) == (d.distortion is None)


def test_a_depth_view_without_depth_is_refused_and_says_why(tmp_path):
    from calib.errors import KinectnetError
    rig = two_sensor_rig()
    sims = simulated_rig(rig, seed=1)

    class Forgetful(SimulatedOperator):        # leaves the projector covered for the depth views
        def finish_internal(self, sensor, device):
            self.sims[sensor].set_lamps(False)

    op = Forgetful(sims, rig, seed=101)
    with sims["K1"], pytest.raises(KinectnetError, match=r"K1: depth view 1: not accepted in 2 tries .* is the "
                                                          r"projector uncovered"):
        capture_internal(sims, rig, tmp_path / "internal", 12, op, sensors=["K1"], depth_views=3, max_attempts=2)
    assert any(re.search(r"K1: depth view 1 not accepted: depth on only 0% of the board \(at least 60% wanted\)", m)
               for m in op.messages), op.messages
