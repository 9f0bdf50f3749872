"""The time slots' timing (the slots themselves: tests/sim/test_time_slots.py)."""
import pytest

from kinectnet.acquisition import DeviceTiming, slot_schedule
from kinectnet.network import overlap_pairs
from scenes.paper_rig import paper_rig


def test_schedule_times_follow_the_device_model():
    slots = [["K0", "K2"], ["K1", "K3", "K4"]]
    fixed = DeviceTiming(start_s=(1.5, 1.5), stop_s=(1.0, 1.0), sequential=True, frames=3, fps=30.0)
    sch = slot_schedule(slots, fixed)
    # slot 1: two starts in turn (3 s), 0.1 s of frames, 1 s stop; slot 2: three starts (4.5 s), 0.1 s, 1 s
    assert sch.total_s == pytest.approx(3.0 + 0.1 + 1.0 + 4.5 + 0.1 + 1.0)
    b1, e1 = sch.capture_window(0)
    b2, _ = sch.capture_window(1)
    assert e1 - b1 == pytest.approx(0.1) and b2 > e1 + 1.0  # slot 2 captures only after slot 1 is off
    par = slot_schedule(slots, DeviceTiming(start_s=(1.5, 1.5), stop_s=(1.0, 1.0), sequential=False))
    assert par.total_s == pytest.approx(2 * (1.5 + 1 / 30 + 1.0))
    drawn = slot_schedule(slots, DeviceTiming(), seed=3)
    assert 2 * (2 * 1.0) + 3 * 1.0 <= drawn.total_s <= 2 * 2.0 + 3 * 2.0 + 2 * 2.0 + 2 / 30


def test_device_timing_rejects_bad_ranges():
    with pytest.raises(Exception, match="start_s"):
        DeviceTiming(start_s=(2.0, 1.0))


def test_the_overlap_graph_is_kept_per_rig_geometry_not_per_name(paper_overlaps):
    """overlap_pairs keeps its answer per rig geometry in the process: the same rig made again
    gets it at once, a rig with a sensor turned away gets its own (K4 no longer overlaps K0)."""
    import dataclasses

    from calib.transforms import R_from_euler_xyz_deg, make_T
    rig, pairs = paper_overlaps
    assert overlap_pairs(paper_rig()) == pairs
    s = rig.sensor("K4")
    about = make_T(R_from_euler_xyz_deg(0, 180, 0), [0, 0, 0])
    turned = rig.with_sensor(dataclasses.replace(s, T_ref_sensor=s.T_ref_sensor @ about))
    assert ("K0", "K4") in pairs and ("K0", "K4") not in overlap_pairs(turned)
