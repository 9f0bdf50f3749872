"""The planner's report: the predicted errors' table and a search's outcome with their figures as
written, and a plan folder that holds the analysis as text and numbers, put in place whole and
replaced only when asked."""
import json
from types import SimpleNamespace

import pytest

from calib.errors import OutputError
from planner.analysis import analyse_layout, vehicle_geometry
from planner.report import format_alternatives, format_analysis, format_prediction, format_search, write_plan
from planner.search import SearchConstraints
from scenes.layout_file import SensorMount
from scenes.paper_rig import paper_rig


def _quantity(name, failed=0, why=""):
    return SimpleNamespace(name=name, truth_mm=4512.0, rms_mm=3.21, rms_percent=0.0711, mean_mm=-1.26, sd_mm=2.96,
                           interval_mm=(-6.04, 3.52), failed=failed, why_failed=why)


def test_the_predicted_errors_table_has_a_row_per_dimension_with_its_figures():
    quantities = {"length": _quantity("length"), "wheelbase": _quantity("wheelbase", 3, "no arch")}
    pred = SimpleNamespace(link_sigma=None, trials=20, quantities=quantities)
    text = format_prediction(pred)
    assert text.startswith("**Predicted measurement errors** (20 trials of the σ(z) scan; true sensor poses")
    assert "the interval holds 80 % of full simulations' outcomes" in text
    assert "| length | 4512 mm | -1.3 mm | -6.0 … +3.5 mm | 3.2 mm (0.07 %) | 3.0 mm | 0 |" in text
    assert "| wheelbase | 4512 mm | -1.3 mm | -6.0 … +3.5 mm | 3.2 mm (0.07 %) | 3.0 mm | 3: no arch |" in text
    # what the analysis says the layout cannot measure has its reason and no figure beside it
    an = SimpleNamespace(measurement_problems=["the wheelbase cannot be measured: no side has both wheel arches "
                                               "seen face-on (within 45°, ≥ 50 % of each arch's lip): …"])
    row = [r for r in format_prediction(pred, an).splitlines() if r.startswith("| wheelbase |")]
    assert row == ["| wheelbase | 4512 mm | — | — | — | — | cannot be measured: no side has both wheel arches seen "
                   "face-on (within 45°, ≥ 50 % of each arch's lip): … |"]
    none = SimpleNamespace(link_sigma=None, trials=2, quantities={"height": SimpleNamespace(
        **{**_quantity("height", 2, "no floor").__dict__, "mean_mm": float("nan")})})
    assert "| height | 4512 mm | — | — | — | — | cannot be measured: no trial measured it (no floor) |" in \
        format_prediction(none)
    linked = SimpleNamespace(link_sigma=SimpleNamespace(translation_mm=2.0, rotation_deg=0.1), trials=5, quantities={})
    assert "a calibration error of 2 mm and 0.1° (1σ) per calibrated pair" in format_prediction(linked)


def _result(feasible):
    best = SimpleNamespace(feasible=feasible, index=7, coverage=0.2346, violations=["K3 too near", "K4 alone"],
                           tree_overlaps_m=[("K0", "K1", 0.754)])
    return SimpleNamespace(problem=SimpleNamespace(vehicle="car", constraints=SearchConstraints(5)), best=best,
                           evaluated=96, seconds=12.0, generations=[0.1, float("nan"), 0.2346],
                           mounts=lambda: [SensorMount("K0", (1.0, -2.5, 1.0), 10.0, 0.0)],
                           why_runner_up_lost=lambda: "it covers 0.5 % less")


def test_a_searchs_outcome_says_what_was_searched_and_what_won_or_broke():
    ok = format_search(_result(True))
    assert ok.startswith("## Layout search: 5 sensors around the car")
    assert "96 layouts evaluated in 12.0 s (8.0 per second); best coverage per generation: 10.0 %, –, 23.5 %." in ok
    assert "**Best: candidate 7, coverage 23.46 %**, every constraint met." in ok
    assert "| K0 | (1.00, -2.50, 1.00) | 10.0° | 0.0° |" in ok
    assert "Calibrated pairs and their overlaps: (K0, K1) 0.75 m." in ok and "Runner-up: it covers 0.5 % less." in ok
    bad = format_search(_result(False))
    assert ("**No layout met every constraint.** The nearest, candidate 7 (coverage 23.46 %), breaks: K3 too near; "
            "K4 alone") in bad


@pytest.fixture(scope="module")
def analysis():
    """The paper's layout around the car, sampled 10 cm apart (the report's figures, not the
    analysis's accuracy, are under test)."""
    return analyse_layout(paper_rig(), vehicle_geometry("car", 0.10))


def test_a_plan_folder_holds_the_report_and_its_numbers_and_is_replaced_only_when_asked(analysis, tmp_path):
    out = tmp_path / "plan"
    paths = write_plan(out, analysis, figures=False)
    names = {p.name for p in out.iterdir()}
    assert set(paths) == {"plan.json", "report.md"} and set(paths) <= names      # and the folder's own record
    assert not any(n.endswith(".png") for n in names) and paths["report.md"] == out / "report.md"
    text = (out / "report.md").read_text()
    assert text == format_analysis(analysis)
    assert f"**Coverage: {100 * analysis.coverage:.1f} %**" in text and text.startswith("## Layout 'paper' around")
    plan = json.loads((out / "plan.json").read_text())
    assert plan["analysis"]["coverage"] == pytest.approx(analysis.coverage) and plan["prediction"] is None
    # every coverage figure in m² and in % of the reachable surface, the denominators stated
    vg, a = analysis.vehicle, plan["analysis"]
    assert a["reachable_area_m2"] == pytest.approx(vg.total_area_m2 - a["face_area_m2"]["underside"])
    assert f"of the reachable surface ({a['reachable_area_m2']:.1f} m²: the {vg.total_area_m2:.1f} m²" in text
    wheels, wheels_area = a["face_seen_m2"]["wheels"], a["face_area_m2"]["wheels"]
    assert (f"| wheels | {wheels_area:.2f} m² | {wheels:.2f} m² | {100 * wheels / wheels_area:.1f} % | "
            f"{100 * wheels / a['reachable_area_m2']:.1f} % |") in text
    assert f"| underside | {a['face_area_m2']['underside']:.2f} m² |" in text and "| unreachable |" in text
    with pytest.raises(OutputError, match=r"plan"):
        write_plan(out, analysis, figures=False)
    (out / "report.md").write_text("stale")
    write_plan(out, analysis, figures=False, overwrite=True)
    assert (out / "report.md").read_text() == text


def test_a_searchs_constraints_read_as_one_value_where_both_ends_are_one():
    text = format_search(_result(True))
    assert "Constraints: mounted at 1 m, pitch 0°, on the floor x -6…6, y -4…0 m" in text   # was "1–1 m", "0…0°"
    r = _result(True)
    r.problem.constraints = SearchConstraints(5, mount_height_m=(0.8, 1.6), pitch_deg=(-10.0, 10.0), max_slots=2)
    text = format_search(r)
    assert "mounted at 0.8–1.6 m, pitch -10…10°," in text and "at most 2 time slots." in text


def test_the_verdict_says_meets_every_constraint_or_lists_what_it_misses(analysis):
    paper = analyse_layout(paper_rig(), vehicle_geometry("car", 0.05))   # (at 10 cm (K0, K4) overlaps 0.49 m)
    text = format_analysis(paper)
    assert paper.meets_every_constraint
    assert "**Verdict: meets every constraint** (every sensor sees the vehicle within 0.8–3 m" in text
    mounts = [SensorMount("K0", (0.0, -3.1, 1.0), 0.0), SensorMount("K1", (-4.5, 0.0, 1.0), -90.0)]
    from scenes.layout_file import rig_from_mounts
    apart = analyse_layout(rig_from_mounts(mounts, "K0"), analysis.vehicle)
    text = format_analysis(apart)
    n = len(apart.problems)
    assert n >= 2 and f"**Verdict: misses {n} constraints:**\n\n" in text
    assert all(f"- {p}" in text for p in apart.problems) and "meets every constraint" not in text


def test_a_sensor_that_sees_nothing_has_dashes_not_nan(analysis):
    mounts = [SensorMount("K0", (0.0, -3.1, 1.0), 0.0), SensorMount("K1", (0.0, -3.1, 1.0), 180.0)]
    from scenes.layout_file import rig_from_mounts
    an = analyse_layout(rig_from_mounts(mounts), analysis.vehicle)
    text = format_analysis(an)
    assert "nan" not in text
    row = [line for line in text.splitlines() if line.startswith("| K1 |")][0]
    assert row == "| K1 | (0.00, -3.10, 1.00) | — | — | — | 0 % | 0.00 m² (0.0 %) | 0.00 m² | — |"


def test_a_quantity_without_a_truth_is_a_row_that_says_it_cannot_be_measured():
    pred = SimpleNamespace(link_sigma=None, trials=2, quantities={"height": _quantity("height")})
    text = format_prediction(pred)
    assert ("| wheelbase | — | — | — | — | — | cannot be measured: no true value to compare with (a mesh file gives "
            "no wheel positions) |") in text
    assert "| length | — |" in text


def _search_result(feasible):
    from planner.search import SearchProblem
    best = SimpleNamespace(feasible=feasible, coverage=0.23456789, index=3, penalty=0.0, violations=(),
                           genes=((0.1, 1.0, 0.0, 1.0, 0.0),))
    return SimpleNamespace(problem=SearchProblem("car", SearchConstraints(5), 0.1), best=best, ranked=[best],
                           evaluated=1, seconds=1.0, generations=[0.2])


@pytest.mark.parametrize("feasible, name, other", [(True, "layout.yaml", "best_infeasible.yaml"),
                                                    (False, "best_infeasible.yaml", "layout.yaml")])
def test_a_search_writes_its_layout_rounded_with_what_it_was_searched_under(analysis, tmp_path, feasible, name, other):
    from scenes.layout_file import load_layout, mounts_from_rig, rig_from_mounts
    from planner.report import write_search
    # a layout with 16-digit coordinates, as the search's contour gives them
    rig = rig_from_mounts([SensorMount(m.name, (m.position_m[0] + 0.123456789, *m.position_m[1:]), m.yaw_deg + 1e-9)
                           for m in mounts_from_rig(analysis.rig)], "K1")
    an = SimpleNamespace(rig=rig, summary=analysis.summary)
    out = tmp_path / "s"
    paths = write_search(out, _search_result(feasible), an, "text\n", figures=False)
    assert name in paths and not (out / other).exists()
    assert (out / ("rig.yaml" if feasible else "best_infeasible_rig.yaml")).is_file()
    text = (out / name).read_text()
    assert "K1: {position_m: [0.123, -3.1, 1.0], yaw_deg: 0.0, pitch_deg: 0.0}" in text
    assert "K3: {position_m: [4.543, -1.95, 1.0], yaw_deg: 65.0, pitch_deg: 0.0}" in text
    back = load_layout(out / name)                 # the reader accepts its own output
    assert back.names == rig.names
    import yaml
    su = yaml.safe_load(text)["searched_under"]
    assert su["vehicle"] == "car" and su["mesh_units"] == "m" and su["spacing_m"] == 0.1
    assert su["constraints"]["sensors"] == 5 and su["constraints"]["floor_area_m"] == [-6.0, 6.0, -4.0, 0.0]
    assert su["feasible"] is feasible and su["coverage"] == 0.2346


def _alternatives(analysis, feasible=(True, True, False)):
    """The paper's layout as a search's winner and two alternatives: K3 1 m further along +x, K4
    turned 20°; ``feasible`` per rank."""
    from planner.search import Alternative, layout_distance
    from scenes.layout_file import mounts_from_rig
    base = mounts_from_rig(analysis.rig)
    moved = [SensorMount(m.name, (m.position_m[0] + (1.0 if m.name == "K3" else 0.0), *m.position_m[1:]), m.yaw_deg)
             for m in base]
    turned = [SensorMount(m.name, m.position_m, m.yaw_deg + (20.0 if m.name == "K4" else 0.0)) for m in base]
    alts = []
    for rank, (mounts, ok) in enumerate(zip((base, moved, turned), feasible), start=1):
        r = SimpleNamespace(index=10 * rank, feasible=ok, coverage=0.25 - 0.01 * rank,
                            violations=() if ok else ("K4 alone",), tree_overlaps_m=())
        alts.append(Alternative(rank, r, tuple(mounts), None if rank == 1 else layout_distance(base, mounts)))
    return alts


def test_the_alternatives_section_says_how_each_differs_and_its_verdict(analysis):
    alts = _alternatives(analysis)
    text = format_alternatives(alts, {2: analysis, 3: analysis}, 444, analysis)
    assert text.startswith("## Alternatives: the next best layouts that differ meaningfully")
    assert "from all 444 layouts evaluated" in text and "moved ≥ 0.5 m or turned ≥ 15°" in text
    assert f"### Alternative 2: candidate 20, coverage {100 * analysis.coverage:.2f} % (the best layout:" in text
    assert "File: `alternative_2.yaml`." in text and "File: `alternative_3_infeasible.yaml`." in text
    assert "Differs from the best layout: K3 1.00 m further along +x; largest move 1.00 m" in text
    assert "Differs from the best layout: K4 turned 20.0° (yaw +20.0°); largest move 0.00 m" in text
    assert "Only 1 of the 2 alternatives meets every constraint" in text
    from planner.report import format_verdict
    assert text.count(format_verdict(analysis)[0]) == 2 and "distinct layouts were evaluated" not in text
    few = format_alternatives(alts[:2], {2: analysis}, 444)
    assert "**Only 2 distinct layouts were evaluated** (of the 3 wanted)" in few


def test_a_search_writes_each_alternative_as_a_layout_file_and_lists_them(analysis, tmp_path):
    import yaml
    from planner.report import write_search
    from scenes.layout_file import load_layout, rig_from_mounts
    alts = _alternatives(analysis)
    rigs = {a.rank: rig_from_mounts([SensorMount(m.name, (m.position_m[0] + 0.0001234, *m.position_m[1:]), m.yaw_deg)
                                     for m in a.mounts], "K1", name=f"alternative {a.rank}") for a in alts[1:]}
    ans = {k: SimpleNamespace(rig=r, summary=analysis.summary) for k, r in rigs.items()}
    out = tmp_path / "s"
    paths = write_search(out, _search_result(True), analysis, "text\n", figures=False, alternatives=alts,
                         alternative_analyses=ans)
    assert {"alternative_2.yaml", "alternative_3_infeasible.yaml"} <= set(paths)
    two = load_layout(out / "alternative_2.yaml")
    assert two.names == analysis.rig.names and two.name == "alternative 2"
    assert two.T_world_sensor("K3")[0, 3] == pytest.approx(analysis.rig.T_world_sensor("K3")[0, 3] + 1.0, abs=5e-4)
    text = (out / "alternative_2.yaml").read_text()
    assert "K3: {position_m: [5.42, -1.95, 1.0], yaw_deg: 65.0, pitch_deg: 0.0}" in text          # rounded to 1 mm
    su = yaml.safe_load(text)["searched_under"]
    assert su["feasible"] is True and su["coverage"] == 0.23 and su["constraints"]["sensors"] == 5
    assert yaml.safe_load((out / "alternative_3_infeasible.yaml").read_text())["searched_under"]["feasible"] is False
    listed = json.loads((out / "search.json").read_text())["alternatives"]
    assert [(e["rank"], e["file"]) for e in listed] == [(1, "layout.yaml"), (2, "alternative_2.yaml"),
                                                        (3, "alternative_3_infeasible.yaml")]
    assert listed[1]["from_winner"]["max_position_m"] == pytest.approx(1.0)
    assert listed[2]["from_winner"]["max_angle_deg"] == pytest.approx(20.0)
    assert listed[2]["differs"].startswith("K4 turned 20.0°")
