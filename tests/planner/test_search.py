"""The layout search: its constraints and bad input, the contour it places sensors on, and the
search for the car with the paper's five sensors, confirmed by the full simulation. (The same
ranking on a local Dask cluster: test_dask_search.py.)"""
from __future__ import annotations

import re

import numpy as np
import pytest

from scenes.paper_rig import paper_rig
from planner.analysis import analyse_layout
from planner.errors import LayoutError
from planner.search import (SearchConstraints, SearchProblem, evaluations, layout_violations, mounts_on_contour,
                               search_layouts)
from tests import seeds

CAR = SearchProblem("car", SearchConstraints(5))


@pytest.mark.parametrize("budget, match", [(0, "empty budget"), (1, "at least 2 sensors"), (-3, "found -3")])
def test_an_empty_or_too_small_budget_is_refused(budget, match):
    with pytest.raises(LayoutError, match=match):
        SearchConstraints(budget)


@pytest.mark.parametrize("kw, match", [
    (dict(mount_height_m=(1.5, 1.0)), "mount_height_m"),
    (dict(floor_area_m=(2.0, 1.0, -4.0, 0.0)), "floor_area_m"),
    (dict(range_m=(0.0, 3.0)), "near limit"),
])
def test_bad_bounds_are_refused(kw, match):
    with pytest.raises(LayoutError, match=match):
        SearchConstraints(5, **kw)


def test_sensors_stand_on_the_contour_at_their_standoff_looking_at_the_vehicle():
    vg = CAR.geometry()
    lo, hi = vg.footprint_xy.min(0), vg.footprint_xy.max(0)
    genes = np.array([[0.5, 2.0, 0.0, 1.0, 0.0],     # middle of the −y side, straight at it
                      [0.25, 1.5, 0.0, 1.2, 5.0],    # middle of the +x end
                      [0.0, 1.0, 20.0, 0.9, 0.0]])   # middle of the +y side, aimed 20° off
    m = {mm.position_m: mm for mm in mounts_on_contour(vg, genes)}
    side = [mm for mm in m.values() if mm.position_m[1] < lo[1]][0]
    assert side.position_m[1] == pytest.approx(lo[1] - 2.0) and side.yaw_deg == pytest.approx(0.0, abs=1e-9)
    end = [mm for mm in m.values() if mm.position_m[0] > hi[0]][0]
    assert end.position_m[0] == pytest.approx(hi[0] + 1.5) and end.yaw_deg == pytest.approx(90.0)
    assert end.position_m[2] == 1.2 and end.pitch_deg == 5.0
    far = [mm for mm in m.values() if mm.position_m[1] > hi[1]][0]
    assert far.position_m[1] == pytest.approx(hi[1] + 1.0) and abs(abs(far.yaw_deg) - 160.0) < 1e-6


def test_the_papers_layout_meets_the_papers_constraints():
    an = analyse_layout(paper_rig(), CAR.geometry())
    assert layout_violations(an, CAR.constraints) == []
    # and a tighter floor or overlap band names what it breaks
    tight = SearchConstraints(5, floor_area_m=(-4.0, 4.0, -4.0, 0.0), overlap_m=(0.6, 1.0))
    v = [m for m, _ in layout_violations(an, tight)]
    assert any(m.startswith("K3 at (4.42, -1.95) m stands outside the floor area") for m in v)
    assert any(m.startswith("pair (K0, K4) overlaps by 0.5") for m in v)


#: The search in the tests: the default 48 candidates and seed, 8 generations instead of 12 (the
#: suite's time; seed 0 passes the paper's coverage from generation 7; `kinectnet plan search`
#: runs 12, docs/planning.md).
GENERATIONS = 8


@pytest.fixture(scope="module")
def car_search():
    return search_layouts(CAR, generations=GENERATIONS, seed=seeds.seed(1))


def test_the_search_beats_the_papers_coverage_for_the_car_with_five_sensors(car_search):
    """Over 11 search seeds the best layout covers 21.5–26.1 % against the paper's 19.8 %; it
    meets every constraint on 7 of the 11 at this budget (48 × 8): offsets 0 and 8 overlap one
    pair by 1.01 / 1.13 m where 1 m is the most, offset 5 also overlaps (K2, K4) by 0.48 m, offset
    6 sees no side's arches face-on. (9 of 11 before the planner's board positions took the
    calibration's range, planner.overlap: 0.7–3.5 m, not the working range's 0.8–3 m.) A search is
    a heuristic: its own seed is one that succeeds (1; seed 0, the spread's offset 0, overlaps
    (K0, K1) by 1.01 m), and a change that makes it fail fails here, naming the violations."""
    paper = analyse_layout(paper_rig(), CAR.geometry())
    best = car_search.best
    assert best.coverage >= paper.coverage
    assert best.feasible, best.violations
    assert car_search.runner_up is not None and car_search.why_runner_up_lost()
    assert car_search.evaluated == evaluations(48, GENERATIONS)


def test_the_found_layout_is_confirmed_by_the_full_simulation(car_search):
    from planner.dask_search import confirm_layout
    from scenes.layout_file import rig_from_mounts
    vg = CAR.geometry()
    mounts = car_search.mounts()
    found = confirm_layout(rig_from_mounts(mounts, mounts[len(mounts) // 2].name), vg, seed=seeds.seed(0),
                           floor_frames=1)
    paper = confirm_layout(paper_rig(), vg, seed=seeds.seed(0), floor_frames=1)
    assert found.coverage >= paper.coverage
    # and the vehicle can be measured from its scan (both ends, both arches of a side)
    for q in ("height", "length", "wheelbase"):
        assert np.isfinite(found.measured_mm[q]), (q, found.notes)
    assert abs(found.errors_mm["length"]) < 0.005 * vg.length_m * 1e3


def test_a_bound_on_the_time_slots_is_a_constraint():
    an = analyse_layout(paper_rig(), CAR.geometry())
    assert len(an.slots) == 3
    v = [m for m, _ in layout_violations(an, SearchConstraints(5, max_slots=2))]
    assert v == ["its projectors need 3 time slots (['K0', 'K2'] then ['K1'] then ['K3', 'K4']), more than 2"]
    assert layout_violations(an, SearchConstraints(5, max_slots=3)) == []


@pytest.mark.parametrize("pitch", [(-95.0, 0.0), (0.0, 89.0)])
def test_a_pitch_beyond_89_degrees_is_refused(pitch):
    with pytest.raises(LayoutError, match=r"^pitch_deg: expected elevations within ±89° .*found "
                                          + re.escape(str(pitch))):
        SearchConstraints(5, pitch_deg=pitch)


def test_a_floor_area_no_sensor_can_reach_is_refused_up_front():
    from planner.search import check_floor_area
    check_floor_area(CAR)                              # the default: the −y side and the ends
    far = SearchProblem("car", SearchConstraints(5, floor_area_m=(20.0, 30.0, 20.0, 30.0)))
    with pytest.raises(LayoutError, match=r"^floor_area_m: no sensor can stand in x 20…30, y 20…30 m: expected an "
                                          r"area that meets the contour 0\.8–2 m around the car"):
        check_floor_area(far)
    inside = SearchProblem("car", SearchConstraints(5, floor_area_m=(-0.5, 0.5, -0.3, 0.3)))   # under the car
    with pytest.raises(LayoutError, match="no sensor can stand"):
        check_floor_area(inside)


def test_a_sensor_in_anothers_view_is_a_violation():
    from scenes.layout_file import SensorMount, rig_from_mounts
    mounts = [SensorMount("K0", (0.0, -3.1, 1.0), 0.0), SensorMount("K1", (0.4, -2.4, 1.0), 0.0)]
    an = analyse_layout(rig_from_mounts(mounts), CAR.geometry())
    v = dict(layout_violations(an, SearchConstraints(2)))
    key = str(an.in_view[0])
    assert key.startswith("K1 stands in K0's view at 0.70 m")
    assert v[key] == pytest.approx(0.5 + (3.0 - 0.7) / 3.0)


def test_the_searchs_own_constraints_are_the_ones_the_analysis_does_not_check():
    an = analyse_layout(paper_rig(), CAR.geometry())
    tight = SearchConstraints(5, floor_area_m=(-4.0, 4.0, -4.0, 0.0), overlap_m=(0.6, 1.0), max_slots=2)
    own = [m for m, _ in layout_violations(an, tight, search_only=True)]
    every = [m for m, _ in layout_violations(an, tight)]
    # the floor area (K3, K4 beyond x ±4 m) and the slots are the search's; the overlap band is in both
    assert len(own) == 3 and all(m in every for m in own)
    assert sum("outside the floor area" in m for m in own) == 2 and "time slots" in own[-1]
    assert any(m.startswith("pair (K0, K4) overlaps by 0.5") for m in every)
    assert not any("overlaps" in m for m in own)


def test_the_winners_verdict_holds_the_searchs_own_constraints():
    from planner.report import format_analysis
    from planner.search import add_search_constraints
    an = analyse_layout(paper_rig(), CAR.geometry())
    assert an.meets_every_constraint
    tight = SearchConstraints(5, floor_area_m=(-4.0, 4.0, -4.0, 0.0))
    add_search_constraints(an, tight)
    assert not an.meets_every_constraint and len(an.problems) == 2
    text = format_analysis(an)
    assert "**Verdict: misses 2 constraints:**" in text
    assert "- K3 at (4.42, -1.95) m stands outside the floor area" in text


# --- distinct alternatives ---------------------------------------------------------------------

def _mounts(*moves):
    """Three hand-made mounts (K0, K1 on the −y side, K2 at the +x end), ``moves`` (name, dx, dyaw)
    applied."""
    from scenes.layout_file import SensorMount
    base = {"K0": ((-1.5, -3.0, 1.0), 0.0), "K1": ((1.5, -3.0, 1.0), 10.0), "K2": ((4.2, -1.9, 1.0), 65.0)}
    out = []
    for n, (p, yaw) in base.items():
        for name, dx, dyaw in moves:
            if name == n:
                p, yaw = (p[0] + dx, *p[1:]), yaw + dyaw
        out.append(SensorMount(n, p, yaw))
    return out


def test_a_layout_permuted_and_renamed_is_at_distance_0_and_one_sensor_moved_1_m_at_1_m():
    from scenes.layout_file import SensorMount
    from planner.search import layout_distance
    a = _mounts()
    renamed = [SensorMount(f"S{k}", m.position_m, m.yaw_deg, m.pitch_deg) for k, m in enumerate(reversed(a))]
    d = layout_distance(a, renamed)
    assert d.max_position_m == pytest.approx(0.0, abs=1e-12) and d.max_angle_deg == pytest.approx(0.0, abs=1e-5)
    assert [(p.a, p.b) for p in d.pairs] == [("K0", "S2"), ("K1", "S1"), ("K2", "S0")] and not d.distinct()
    moved = layout_distance(a, _mounts(("K1", 1.0, 0.0)))
    assert moved.max_position_m == pytest.approx(1.0) and moved.mean_position_m == pytest.approx(1.0 / 3.0)
    assert moved.max_angle_deg == pytest.approx(0.0, abs=1e-5) and moved.distinct()
    assert moved.describe().startswith("K1 1.00 m further along +x; largest move 1.00 m (mean 0.33 m)")
    turned = layout_distance(a, _mounts(("K2", 0.0, 20.0)))
    assert turned.max_angle_deg == pytest.approx(20.0) and turned.distinct()
    assert turned.describe().startswith("K2 turned 20.0° (yaw +20.0°)")


def test_layouts_differ_meaningfully_by_a_threshold_another_tree_or_another_count():
    from planner.search import MIN_ANGLE_DEG, MIN_POSITION_M, layout_distance
    a = _mounts()
    assert MIN_POSITION_M == 0.5 and MIN_ANGLE_DEG == 15.0
    # just under both thresholds, in two sensors: the same layout, nudged
    near = layout_distance(a, _mounts(("K0", 0.49, 0.0), ("K2", 0.0, 14.9)))
    assert not near.distinct()
    assert layout_distance(a, _mounts(("K0", 0.5, 0.0))).distinct()
    assert layout_distance(a, _mounts(("K2", 0.0, -15.0))).distinct()
    tree = [("K1", "K0"), ("K1", "K2")]
    same = layout_distance(a, _mounts(("K0", 0.1, 0.0)), tree, [("K0", "K1"), ("K2", "K1")])
    assert not same.another_tree and not same.distinct()
    other = layout_distance(a, _mounts(("K0", 0.1, 0.0)), tree, [("K1", "K0"), ("K0", "K2")])
    assert other.another_tree and other.distinct()
    assert other.tree_only_a == (("K1", "K2"),) and other.tree_only_b == (("K0", "K2"),)
    assert "another calibration tree: (K0, K2) calibrated instead of (K1, K2)" in other.describe()
    fewer = layout_distance(a, a[:2])
    assert fewer.distinct() and fewer.max_position_m == float("inf") and fewer.unmatched_a == ("K2",)


@pytest.fixture(scope="module")
def small_search():
    """A small search (3 sensors, 8 × 3, 10 cm samples): the alternatives' rules, not its coverage."""
    return search_layouts(SearchProblem("car", SearchConstraints(3), 0.1), population=8, generations=3,
                          seed=seeds.seed(0))


def test_the_alternatives_are_the_best_that_differ_from_every_better_one(small_search):
    from planner.search import ALTERNATIVES, distinct_alternatives, layout_distance
    alts = distinct_alternatives(small_search)
    assert len(alts) == ALTERNATIVES == 3 and [a.rank for a in alts] == [1, 2, 3]
    assert alts[0].result is small_search.best and alts[0].from_winner is None
    pos = [small_search.ranked.index(a.result) for a in alts]
    assert pos == sorted(pos)                                         # in rank order
    for i, a in enumerate(alts):
        for b in alts[:i]:                                            # distinct from every better one
            assert layout_distance(b.mounts, a.mounts, b.result.tree_overlaps_m, a.result.tree_overlaps_m).distinct()
    # every candidate passed over lies within the thresholds of a better alternative
    for r in small_search.ranked[:pos[-1]]:
        if r in [a.result for a in alts]:
            continue
        better = [a for a in alts if small_search.ranked.index(a.result) < small_search.ranked.index(r)]
        m = small_search.mounts(r)
        assert any(not layout_distance(b.mounts, m, b.result.tree_overlaps_m, r.tree_overlaps_m).distinct()
                   for b in better), r.index
    d = alts[1].from_winner
    assert d.max_position_m >= 0.5 or d.max_angle_deg >= 15.0 or d.another_tree


def test_fewer_distinct_alternatives_than_wanted_are_fewer(small_search):
    from dataclasses import replace
    from planner.search import SearchResult, distinct_alternatives
    best = small_search.best
    # the winner's twins: every sensor 1 mm further along the contour's parameter
    twins = [replace(best, index=best.index + k, genes=tuple((g[0] + 1e-4 * k, *g[1:]) for g in best.genes))
             for k in range(1, 4)]
    alone = SearchResult(small_search.problem, [best, *twins])
    assert [a.result for a in distinct_alternatives(alone)] == [best]
