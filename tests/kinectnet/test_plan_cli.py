"""``kinectnet plan`` and ``kinectnet plan search`` on the command line, run in-process: the report
and its files, and bad input (exit 2, one line naming the problem, nothing written)."""
from __future__ import annotations

import json
import re

import numpy as np
import pytest

from kinectnet.cli import main
from scenes.rigs import get_rig
from tests.cli_errors import error_line


def test_plan_analyses_the_papers_layout_and_writes_its_report(tmp_path, capsys):
    out = tmp_path / "plan"
    assert main(["plan", "--rig", "paper", "--vehicle", "car", "--no-predict", "--spacing", "0.06",
                 "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "**Coverage:" in text and "| (K1, K2) |" in text and "Time slots:" in text
    assert "**Verdict: meets every constraint**" in text          # exit 0
    assert {p.name for p in out.iterdir()} >= {"report.md", "plan.json", "layout_from_above.png", "coverage_views.png",
                                              "sensor_views.png", "noise_map.png"}
    raw = (out / "plan.json").read_text()
    assert "NaN" not in raw and "Infinity" not in raw           # strict JSON
    plan = json.loads(raw)
    assert plan["analysis"]["calibration_pairs"] == [["K1", "K0"], ["K1", "K2"], ["K2", "K3"], ["K0", "K4"]]
    assert "![layout_from_above](layout_from_above.png)" in (out / "report.md").read_text()
    # a second run into the same folder needs --overwrite
    assert main(["plan", "--rig", "paper", "--no-predict", "--out", str(out)]) == 2
    assert "--overwrite" in error_line(capsys)
    # with it, the earlier plan (kinectnet's, nothing else in it) is replaced whole (at 8 cm samples
    # (K0, K4) overlaps by 0.499 m, under the 0.5 m wanted: exit 1, a verdict that misses one)
    assert main(["plan", "--rig", "paper", "--vehicle", "car", "--no-predict", "--spacing", "0.05",
                 "--out", str(out), "--overwrite"]) == 0
    assert json.loads((out / "plan.json").read_text())["analysis"] != plan["analysis"]
    assert sorted(p.name for p in out.parent.iterdir()) == ["plan"]


def test_plan_with_predicted_errors_prints_them(capsys):
    assert main(["plan", "--rig", "paper", "--vehicle", "van", "--trials", "1", "--spacing", "0.08"]) == 0
    text = capsys.readouterr().out
    assert "**Predicted measurement errors**" in text and "| wheelbase | 3030 mm |" in text


def test_a_layout_with_a_sensor_inside_the_vehicle_names_it(tmp_path, capsys):
    p = tmp_path / "inside.yaml"
    p.write_text("kinectnet_layout: 1\nsensors:\n  K0: {position_m: [-1.7, -3.1, 1.0]}\n"
                 "  K1: {position_m: [0.2, 0.0, 0.9]}\n")
    out = tmp_path / "plan"
    assert main(["plan", "--rig", str(p), "--no-predict", "--out", str(out)]) == 2
    line = error_line(capsys)
    assert "['K1']" in line and "inside the car" in line
    assert not out.exists()


def test_a_layout_whose_pair_shares_no_overlap_misses_a_constraint_and_exits_1(tmp_path, capsys):
    p = tmp_path / "apart.yaml"
    p.write_text("kinectnet_layout: 1\nsensors:\n  K0: {position_m: [0.0, -3.1, 1.0]}\n"
                 "  K1: {position_m: [-4.5, 0.0, 1.0], yaw_deg: -90.0}\n")
    out = tmp_path / "plan"
    assert main(["plan", "--rig", str(p), "--spacing", "0.06", "--out", str(out)]) == 1   # was 0
    text = capsys.readouterr().out
    assert "**Verdict: misses" in text and "- sensor K1 shares no overlap with any other sensor" in text
    assert (out / "report.md").is_file()                      # the report is written all the same
    assert json.loads((out / "plan.json").read_text())["analysis"]["meets_every_constraint"] is False
    assert "no predicted errors: sensors ['K1'] are not linked" in text


@pytest.mark.parametrize("argv, match", [
    (["plan", "search", "--sensors", "0", "--serial"], "empty budget"),
    (["plan", "search", "--serial"], "expected --sensors N"),
    (["plan"], "expected --rig"),
    (["plan", "--rig", "paper", "--vehicle", "lorry", "--no-predict"], "built-in vehicles"),
    (["plan", "search", "--sensors", "4", "--area", "1", "0", "-4", "0", "--serial"],
     "--area 1 0 -4 0: expected X_MIN < X_MAX and Y_MIN < Y_MAX"),
    (["plan", "search", "--sensors", "3", "--pitch", "-95", "0"],
     "--pitch -95 0: expected values within ±89° (a Kinect looking straight up or down has no yaw), found -95"),
    (["plan", "search", "--sensors", "3", "--pitch", "10", "-10"], "--pitch 10 -10: expected LOW ≤ HIGH"),
    (["plan", "search", "--sensors", "3", "--height", "1.6", "0.8"], "--height 1.6 0.8: expected LOW ≤ HIGH"),
    (["plan", "search", "--sensors", "3", "--area", "20", "30", "20", "30", "--spacing", "0.1"],
     "--area 20 30 20 30: no sensor can stand in x 20…30, y 20…30 m: expected an area that meets the contour"),
    (["plan", "--rig", "paper", "--compare", "nosuch", "--no-predict"], "unknown rig 'nosuch'"),
    (["plan", "--rig", "paper", "--compare", "paper", "--confirm", "--no-predict"],
     "plan: --confirm applies to `kinectnet plan search` only"),
    (["plan", "--rig", "paper", "--pitch", "-10", "10", "--no-predict"],
     "plan: --pitch applies to `kinectnet plan search` only"),
    (["plan", "--rig", "paper", "--range", "3", "0.8", "--no-predict"], "--range 3 0.8: expected LOW ≤ HIGH"),
    (["plan", "--rig", "paper", "--min-coverage", "120", "--no-predict"],
     "--min-coverage 120: expected a percentage 0–100"),
])
def test_bad_plan_input_is_one_clear_error(argv, match, capsys):
    assert main(argv) == 2
    assert match in error_line(capsys)


@pytest.mark.parametrize("search", [False, True])
def test_an_out_that_is_a_file_is_refused_before_any_work(tmp_path, capsys, monkeypatch, search):
    import planner.analysis
    f = tmp_path / "notes.txt"
    f.write_text("mine")

    def no_work(*a, **k):
        raise AssertionError("the vehicle was built before --out was checked")
    monkeypatch.setattr(planner.analysis, "vehicle_geometry", no_work)
    monkeypatch.setattr("planner.search.vehicle_geometry", no_work)
    argv = (["plan", "search", "--sensors", "3", "--serial"] if search else ["plan", "--rig", "paper", "--no-predict"])
    assert main([*argv, "--out", str(f)]) == 2
    assert error_line(capsys) == f"kinectnet: error: --out: output folder {f} is a file, expected a folder"
    assert f.read_text() == "mine"


def test_a_misspelt_top_key_is_an_unknown_key_with_a_did_you_mean(tmp_path, capsys):
    p = tmp_path / "typo.yaml"
    p.write_text("kinectnet_layot: 1\nsensors:\n  K0: {position_m: [-1.7, -3.1, 1.0]}\n")
    assert main(["plan", "--rig", str(p), "--no-predict"]) == 2
    line = error_line(capsys)
    assert f"{p}: kinectnet_layot: unknown key (did you mean 'kinectnet_layout'?)" in line, line
    assert "required key is missing" not in line


def test_a_mesh_in_millimetres_is_refused_with_a_units_hint_and_read_with_mesh_units(tmp_path, capsys):
    import trimesh
    box = trimesh.creation.box(extents=(4300.0, 1800.0, 1460.0))
    box.apply_translation((0.0, 0.0, 730.0))
    mm = tmp_path / "van_mm.stl"
    box.export(mm)
    assert main(["plan", "--rig", "paper", "--vehicle", str(mm), "--no-predict"]) == 2
    line = error_line(capsys)
    assert "found 4300 m long" in line and line.endswith("is the mesh in millimetres? use --mesh-units mm"), line
    rc = main(["plan", "--rig", "paper", "--vehicle", str(mm), "--mesh-units", "mm", "--no-predict",
               "--spacing", "0.1"])
    text = capsys.readouterr().out
    assert rc in (0, 1) and "Vehicle: 4300 × 1800 × 1460 mm" in text
    # the wheelbase is said to be out of reach, not dropped without a word
    assert "Not checked: the wheelbase cannot be measured or predicted: the mesh 'van_mm' gives no wheel" in text


def test_a_search_that_finds_nothing_feasible_writes_best_infeasible_not_layout(tmp_path, capsys):
    out = tmp_path / "search"
    # two sensors cannot see both ends and a side's two arches: nothing meets every constraint
    rc = main(["plan", "search", "--sensors", "2", "--serial", "--population", "4", "--generations", "1",
               "--spacing", "0.1", "--compare", "none", "--out", str(out)])
    text = capsys.readouterr().out
    assert rc == 1
    assert (out / "best_infeasible.yaml").is_file() and (out / "best_infeasible_rig.yaml").is_file()
    assert not (out / "layout.yaml").exists() and not (out / "rig.yaml").exists()
    assert f"the nearest is {out}/best_infeasible.yaml, not layout.yaml" in text
    assert "Its layout is written as `best_infeasible.yaml`" in text
    # the analysis's verdict says so too, never "meets every constraint" beside "No layout met …"
    assert "**Verdict: misses" in text and "**Verdict: meets every constraint**" not in text
    assert get_rig(out / "best_infeasible.yaml").names == ["K0", "K1"]
    for line in (out / "best_infeasible.yaml").read_text().splitlines():
        for num in re.findall(r"-?\d+\.\d+", line.split("#")[0]) if "position_m" in line else []:
            assert len(num.split(".")[1]) <= 3, line


def test_the_search_picks_serial_evaluation_on_two_cores_and_dask_on_more(tmp_path, capsys, monkeypatch):
    from kinectnet import plan_cli
    import planner.dask_search
    started = []

    def fake_client(workers):
        started.append(workers)
        raise planner.dask_search.SchedulerError("no cluster in this test")
    monkeypatch.setattr(planner.dask_search, "local_client", fake_client)
    argv = ["plan", "search", "--sensors", "2", "--population", "4", "--generations", "1", "--spacing", "0.1",
            "--compare", "none"]
    monkeypatch.setattr(plan_cli, "_cores", lambda: 2)
    assert main(argv) == 1
    assert "evaluating serially in this process: on 2 cores a local Dask cluster is slower" in capsys.readouterr().err
    assert started == []
    monkeypatch.setattr(plan_cli, "_cores", lambda: 8)
    assert main(argv) == 2 and started == [plan_cli.DEFAULT_WORKERS]
    assert main([*argv, "--workers", "3"]) == 2 and started[-1] == 3       # asked for: a cluster on any machine
    monkeypatch.setattr(plan_cli, "_cores", lambda: 2)
    assert main([*argv, "--workers", "1"]) == 2 and started[-1] == 1


CLUSTERED_LAYOUT = """kinectnet_layout: 1
name: clustered
reference: K1
sensors:
  K0: {position_m: [-0.15, -2.6, 1.0], yaw_deg: 0.0}
  K1: {position_m: [0.0, -2.6, 1.0], yaw_deg: 0.0}
  K2: {position_m: [0.15, -2.6, 1.0], yaw_deg: 0.0}
"""


def test_plan_search_writes_a_layout_that_loads_as_a_rig(tmp_path, capsys):
    """A small search (6 × 2) whose outcome is known without running it: its layout keeps to the
    bounds it was given (height, pitch, floor area), and three sensors spread by the search see
    more of the car than the same three bunched together 15 cm apart, all facing the same way."""
    out = tmp_path / "search"
    clustered = tmp_path / "clustered.yaml"
    clustered.write_text(CLUSTERED_LAYOUT)
    area = (-5.0, 5.0, -3.5, -1.5)
    rc = main(["plan", "search", "--vehicle", "car", "--sensors", "3", "--serial", "--population", "6",
               "--generations", "2", "--spacing", "0.1", "--height", "0.8", "1.2", "--pitch", "-10", "10",
               "--area", *map(str, area), "--compare", str(clustered), "--out", str(out)])
    text = capsys.readouterr().out
    ranked = json.loads((out / "search.json").read_text())["ranked"]
    # the exit status says whether the winner meets every constraint
    assert rc == (0 if ranked[0]["feasible"] else 1)
    assert "## Layout search: 3 sensors around the car" in text and "Runner-up:" in text
    layout, rig_file = ("layout.yaml", "rig.yaml") if rc == 0 else ("best_infeasible.yaml", "best_infeasible_rig.yaml")
    rig = get_rig(out / layout)
    assert rig.names == ["K0", "K1", "K2"]
    assert get_rig(out / rig_file).names == rig.names
    for s in rig.names:
        T = rig.T_world_sensor(s)
        x, y, z = T[:3, 3]
        assert area[0] <= x <= area[1] and area[2] <= y <= area[3] and 0.8 <= z <= 1.2, (s, T[:3, 3])
        pitch = np.degrees(np.arcsin(np.clip(-T[2, 2], -1.0, 1.0)))   # the optical axis below the horizon
        assert -10.0 - 1e-6 <= pitch <= 10.0 + 1e-6, (s, pitch)
    # the next best layouts that differ meaningfully, each a layout file of its own
    from scenes.layout_file import load_layout
    alternatives = json.loads((out / "search.json").read_text())["alternatives"]
    assert alternatives[0] == {**alternatives[0], "rank": 1, "file": layout}
    assert "## Alternatives: the next best layouts that differ meaningfully" in text
    assert len(alternatives) == 3                # 11 layouts evaluated: three distinct among them
    for alt in alternatives[1:]:
        assert alt["file"] == f"alternative_{alt['rank']}{'' if alt['feasible'] else '_infeasible'}.yaml"
        assert load_layout(out / alt["file"]).names == rig.names
        assert f"### Alternative {alt['rank']}: candidate {alt['index']}" in text and alt["differs"] in text
        d = alt["from_winner"]
        assert d["max_position_m"] >= 0.5 or d["max_angle_deg"] >= 15.0 or d["another_tree"], d
    m = re.search(r"Against the layout 'clustered': its coverage is ([0-9.]+) %", text)
    assert m, text
    assert 100 * ranked[0]["coverage"] > 1.5 * float(m.group(1))     # seed 0: 14.6 % against 7.9 %


def test_plan_compare_analyses_both_layouts_and_tables_them(tmp_path, capsys):
    from scenes.layout_file import SensorMount, mounts_from_rig, save_layout
    moved = [SensorMount(m.name, (m.position_m[0] + (1.0 if m.name == "K3" else 0.0), *m.position_m[1:]), m.yaw_deg)
             for m in mounts_from_rig(get_rig("paper"))]
    b = save_layout(tmp_path / "moved.yaml", moved, reference="K1", name="moved")
    out = tmp_path / "plan"
    rc = main(["plan", "--rig", "paper", "--compare", str(b), "--no-predict", "--spacing", "0.06", "--out", str(out)])
    text = capsys.readouterr().out
    assert rc == 0                                                    # A's verdict: the paper's meets them all
    assert f"## Comparison: A paper against B {b} (the same vehicle, samples and range)" in text
    assert f"|   | A: paper ('paper') | B: {b} ('moved') |" in text
    assert "| sensors | 5: K0, K1, K2, K3, K4 | 5: K0, K1, K2, K3, K4 |" in text
    assert "| calibration tree | (K1, K0), (K1, K2), (K2, K3), (K0, K4) |" in text
    assert re.search(r"\| coverage \(reachable surface\) \| \d+\.\d % \| \d+\.\d % \|", text)
    assert re.search(r"\| end \+x \(% of the face\) \| \d+\.\d % \|", text)
    assert "| verdict | meets every constraint |" in text
    # K3 1 m further out sees the car only beyond 3 m: B no longer calibrates (K2, K3)
    assert ("How B differs from A: K3 1.00 m further along +x; another calibration tree: (K2, K3) no longer "
            "calibrated; largest move 1.00 m (mean 0.20 m)") in text
    assert "B misses:\n- sensor K3 sees the car only outside the working range" in text
    report = (out / "report.md").read_text()
    assert "## Comparison: A paper against B" in report and "How B differs from A: K3 1.00 m" in report
    plan = json.loads((out / "plan.json").read_text())
    assert plan["compared_with"]["layout"] == str(b) and plan["compared_with"]["analysis"]["rig"] == "moved"
    assert plan["compared_with"]["distance"]["max_position_m"] == pytest.approx(1.0)
