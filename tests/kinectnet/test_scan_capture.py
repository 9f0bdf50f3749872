"""Slotted capture of a vehicle (paper §4.4): frames per sensor and the schedule; the depth the
slots save against every projector on."""
import numpy as np
import pytest

from calib.rig import Rig
from kinectnet.acquisition import DeviceTiming, SlotError
from kinectnet.network import overlap_pairs
from kinectnet.scan_capture import (capture_all_on, capture_alone, capture_scan, depth_fraction,
                                    scan_interference, scan_renderers)
from scenes.geometry import wall
from scenes.paper_rig import paper_rig
from scenes.scene import Scene
from scenes.vehicles import CAR, scan_scene
from tests import seeds as test_seeds
from tests.scenes.test_vehicles import GLASS_MAX_DEPTH
from sim.seeds import derive_seed

PAPER_SLOTS = (("K0", "K2"), ("K1", "K3", "K4"))
# Depth lost in the sensors' overlap regions (pixels another projector lights), pooled over
# K0–K4, against each sensor alone with the same frame seed:
ALL_ON_MIN_LOST = 0.05       # the figure (measured on the car ≈ 20 %, van ≈ 18 %)
ALL_ON_MIN_LOST_EACH = 0.03  # every sensor loses some (measured 7–54 %)
# The paper's slots keep neighbours apart, but non-neighbours K1 and K3 / K4 of the second slot
# still light a little of each other's view from 4–5 m, and with issue 16's sensor each projector
# lights it with its glow too (the diffuse light under its dots, which speckles and adds its
# shot noise to the other's pattern): 2.75–2.94 % of the regions' depth over 4 seeds (0.7 %
# before the glow), 14–15 % of what every projector on loses.
SLOTTED_MAX_LOST = 0.04
SLOTTED_MAX_SHARE_OF_ALL_ON = 0.2


@pytest.fixture(scope="module")
def paper():
    rig = paper_rig()
    edges = overlap_pairs(rig)
    calls = []
    res = scan_interference(rig, scan_scene(CAR), edges=edges, seed=test_seeds.seed(3),
                            progress=lambda p: calls.append((p.done, p.total, p.message)))
    print("\ncar, all projectors on:\n" + res.all_on.table())
    print("car, the paper's slots (same regions):\n" + res.slotted.table())
    print("car, the paper's slots (whole frames):\n" + res.slotted_frame.table())
    return rig, edges, res, calls


def test_all_on_loses_depth_where_projectors_overlap(paper):
    _, _, res, _ = paper
    assert res.all_on.lost_fraction >= ALL_ON_MIN_LOST, f"all on: {res.all_on.lost_fraction:.1%} lost"
    for d in res.all_on.losses:
        assert d.valid_alone_px > 5000, f"{d.sensor}: overlap region holds only {d.valid_alone_px} px of depth"
        assert d.lost_fraction >= ALL_ON_MIN_LOST_EACH, f"{d.sensor}: {d.lost_fraction:.1%} lost"


def test_the_papers_slots_keep_almost_all_of_it(paper):
    rig, _, res, _ = paper
    assert res.slotted_capture.slots == PAPER_SLOTS
    s = res.slotted.lost_fraction
    assert s <= SLOTTED_MAX_LOST and s <= SLOTTED_MAX_SHARE_OF_ALL_ON * res.all_on.lost_fraction, \
        f"slotted: {s:.2%} lost, all on {res.all_on.lost_fraction:.2%}"
    assert res.slotted_frame.lost_fraction <= SLOTTED_MAX_LOST
    # K0 and K2 share a slot, but their projectors light nothing of each other's view: their
    # slotted frames are their frames alone, bit for bit
    for a in ("K0", "K2"):
        np.testing.assert_array_equal(res.slotted_capture.frames[a].raw_depth, res.alone.frames[a].raw_depth)


def test_depth_fraction_on_the_vehicle(paper):
    rig, _, res, _ = paper
    px, glass = depth_fraction(res.alone, rig, ("car_windshield", "car_window_", "car_rear_window"))
    assert px > 50000 and glass <= GLASS_MAX_DEPTH  # clear glass: no depth but its rim (tests/scenes/test_vehicles.py)
    px_body, body = depth_fraction(res.alone, rig, "car_body")
    assert px_body > 300000 and body > 0.75
    # all on, the body keeps less of its depth than alone
    assert depth_fraction(res.all_on_capture, rig, "car_body")[1] < body
    from sim.errors import RenderRequestError
    with pytest.raises(RenderRequestError, match="'van_'"):
        depth_fraction(res.alone, rig, "van_")


def test_captures_share_seeds_and_record_who_was_on(paper):
    rig, _, res, calls = paper
    names = rig.names
    seeds = {n: derive_seed(test_seeds.seed(3), i) for i, n in enumerate(names)}
    for cap in (res.alone, res.all_on_capture, res.slotted_capture):
        assert cap.seeds == seeds and list(cap.frames) == names
        assert all(cap.frames[n].raw_depth is not None and cap.frames[n].rgb is None for n in names)
    assert res.all_on_capture.all_on and res.all_on_capture.slots == (tuple(names),)
    assert res.all_on_capture.projectors_on["K1"] == ("K0", "K2", "K3", "K4")
    assert res.slotted_capture.projectors_on == {"K0": ("K2",), "K2": ("K0",), "K1": ("K3", "K4"),
                                                 "K3": ("K1", "K4"), "K4": ("K1", "K3")}
    assert res.alone.projectors_on == {n: () for n in names}
    assert [c[:2] for c in calls] == [(i + 1, 15) for i in range(15)]
    assert "K3" in calls[-2][2] and "with K1, K4 on" in calls[-2][2]


def test_schedule_follows_the_slots(paper):
    _, _, res, _ = paper
    sch = res.slotted_capture.schedule
    assert sch.slots == PAPER_SLOTS and len(sch.events) == 5
    stopped_1 = max(e.stopped_s for e in sch.events if e.slot == 0)
    begin_2, _ = sch.capture_window(1)
    assert begin_2 > stopped_1                          # slot 2 captures once slot 1's projectors are off
    # the device model (1–2 s to start, 1–2 s to stop each, in turn): 5 starts and two slots' stops
    assert 5 * 1.0 + 2 * 1.0 <= res.slotted_capture.total_s <= 5 * 2.0 + 2 * 2.0 + 1.0
    assert len(res.all_on_capture.schedule.slots) == 1


def two_sensor_rig():
    rig = paper_rig()
    return Rig(tuple(rig.sensor(n) for n in ("K0", "K1")), "K1", rig.T_world_ref, name="two")


def test_depth_and_colour_per_sensor_with_a_fixed_timing():
    rig = two_sensor_rig()
    sc = Scene((wall([0.0, -0.5, 1.0], [0, -1, 0], 8, 4),))          # 2.6 m in front of both
    timing = DeviceTiming(start_s=(1.5, 1.5), stop_s=(1.0, 1.0), frames=3)
    cap = capture_scan(rig, sc, [["K0"], ["K1"]], edges=[("K0", "K1")], timing=timing, seed=1)
    for n in ("K0", "K1"):
        f = cap.frames[n]
        assert f.raw_depth.shape == f.rgb.shape[:2] == (480, 640) and f.sensor == n
        assert np.mean(f.raw_depth != 2047) > 0.5
    assert cap.total_s == pytest.approx(2 * (1.5 + 3 / 30 + 1.0))
    together = capture_all_on(rig, sc, timing=timing, seed=1, streams=("depth",))
    assert together.total_s == pytest.approx(2 * 1.5 + 3 / 30 + 1.0)   # one slot: two starts in turn, one stop
    assert together.projectors_on == {"K0": ("K1",), "K1": ("K0",)}


@pytest.mark.parametrize("slots, match", [
    ([["K0", "K1"], ["K2", "K3", "K4"]], r"slot 1 \['K0', 'K1'\]: sensors K0 and K1 overlap"),
    ([["K0", "K2"], ["K1", "K3"]], r"sensors \['K4'\] are in no slot"),
    ([["K0", "K9"], ["K1", "K3", "K4", "K2"]], r"slot 1 names sensor 'K9'"),
])
def test_bad_slots_are_refused_before_rendering(paper, slots, match):
    rig, edges, _, _ = paper
    calls = []
    with pytest.raises(SlotError, match=match):
        capture_scan(rig, Scene(), slots, edges=edges, progress=calls.append)
    assert calls == []


def test_missing_renderer_and_streams_without_depth_are_refused(paper):
    from calib.errors import KinectnetError
    rig, edges, _, _ = paper
    renderers = scan_renderers(rig)
    del renderers["K3"]
    with pytest.raises(SlotError, match=r"no renderer for sensor\(s\) \['K3'\]"):
        capture_alone(rig, Scene(), renderers=renderers)
    with pytest.raises(KinectnetError, match="streams must include 'depth'"):
        scan_interference(rig, Scene(), edges=edges, streams=("rgb",))


def test_measured_interference_is_each_pairs_depth_lost_against_the_sensor_alone(paper):
    """Every ordered pair's share, the frames rendered two at a time in one batch: b's depth alone
    (the alone capture's frame, the same seed) lost with a's projector on, rendered here one frame
    at a time."""
    from calib.kinect import RAW_INVALID
    from kinectnet.scan_capture import measured_interference, scan_renderers
    rig, _, res, _ = paper
    scene = scan_scene(CAR)
    got = measured_interference(rig, scene, seed=test_seeds.seed(3))
    assert sorted(got) == sorted((a, b) for a in rig.names for b in rig.names if a != b)
    rend = scan_renderers(rig, None)
    for a, b in (("K1", "K0"), ("K3", "K2"), ("K0", "K4")):
        alone = res.alone.frames[b].raw_depth != RAW_INVALID
        with_a = rend[b].render(scene, rig.T_world_sensor(b), ("depth",), seed=res.alone.seeds[b],
                                other_projectors=[rend[a].projector(rig.T_world_sensor(a))])
        want = float((alone & (with_a.raw_depth == RAW_INVALID)).sum() / alone.sum())
        assert got[(a, b)] == want, (a, b)
        assert want > 0.01, (a, b)       # pairs that do interfere (measured 5–15 %)
