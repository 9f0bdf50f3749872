"""Time slots from the overlap graph (paper §4.4): the paper's rig gets the paper's slots, a ring
two and a triangle three, and bad slots are named (the slots' timing: tests/kinectnet/test_acquisition.py)."""
import pytest

from kinectnet.network import overlap_pairs
from sim.time_slots import SlotError, check_slots, time_slots


def test_paper_rig_gets_the_papers_slots(paper_overlaps):
    rig, edges = paper_overlaps
    slots = time_slots(rig.names, edges)
    assert slots == [["K0", "K2"], ["K1", "K3", "K4"]]  # "K0 and K2 ... Then, sensors K1, K3 and K4"
    check_slots(slots, rig.names, edges)


def test_ring_of_six_needs_two_slots_and_a_triangle_three():
    from scenes.ring_rig import ring_rig
    rig = ring_rig()
    edges = overlap_pairs(rig)
    slots = time_slots(rig.names, edges)
    assert slots == [["R0", "R2", "R4"], ["R1", "R3", "R5"]]
    check_slots(slots, rig.names, edges)
    tri = time_slots(["A", "B", "C", "D"], [("A", "B"), ("B", "C"), ("C", "A")])
    assert len(tri) == 3 and sorted(sum(tri, [])) == ["A", "B", "C", "D"]
    check_slots(tri, ["A", "B", "C", "D"], [("A", "B"), ("B", "C"), ("C", "A")])


@pytest.mark.parametrize("slots, match", [
    ([["K0", "K1"], ["K2", "K3", "K4"]], r"slot 1 \['K0', 'K1'\]: sensors K0 and K1 overlap"),
    ([["K0", "K2"], ["K1", "K3"]], r"sensors \['K4'\] are in no slot"),
    ([["K0", "K2"], ["K1", "K3", "K4", "K0"]], r"sensor K0 is in slot 1 and in slot 2"),
    ([["K0", "K9"], ["K1", "K3", "K4", "K2"]], r"slot 1 names sensor 'K9'"),
])
def test_bad_slots_name_what_is_wrong(slots, match, paper_overlaps):
    rig, edges = paper_overlaps
    with pytest.raises(SlotError, match=match):
        check_slots(slots, rig.names, edges)


def test_an_overlap_pair_naming_an_unknown_sensor_is_refused_naming_it():
    with pytest.raises(SlotError, match=r"overlap pair \(A, Z\) names sensor\(s\) \['Z'\] not in \['A', 'B'\]"):
        time_slots(["A", "B"], [("A", "B"), ("A", "Z")])
    with pytest.raises(SlotError, match=r"overlap pair \(Z, B\) names sensor\(s\) \['Z'\] not in \['A', 'B'\]"):
        check_slots([["A"], ["B"]], ["A", "B"], [("Z", "B")])
