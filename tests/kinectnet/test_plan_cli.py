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
    # with it, the earlier plan (kinectnet's, nothing else in it) is replaced whole
    assert main(["plan", "--rig", "paper", "--vehicle", "car", "--no-predict", "--spacing", "0.08",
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


def test_a_layout_whose_pair_shares_no_overlap_is_warned_about(tmp_path, capsys):
    p = tmp_path / "apart.yaml"
    p.write_text("kinectnet_layout: 1\nsensors:\n  K0: {position_m: [0.0, -3.1, 1.0]}\n"
                 "  K1: {position_m: [-4.5, 0.0, 1.0], yaw_deg: -90.0}\n")
    assert main(["plan", "--rig", str(p), "--spacing", "0.06"]) == 0
    text = capsys.readouterr().out
    assert "sensor K1 shares no overlap with any other sensor" in text
    assert "no predicted errors: sensors ['K1'] are not linked" in text


@pytest.mark.parametrize("argv, match", [
    (["plan", "search", "--sensors", "0", "--serial"], "empty budget"),
    (["plan", "search", "--serial"], "expected --sensors N"),
    (["plan"], "expected --rig"),
    (["plan", "--rig", "paper", "--vehicle", "lorry", "--no-predict"], "built-in vehicles"),
    (["plan", "search", "--sensors", "4", "--area", "1", "0", "-4", "0", "--serial"], "floor_area_m"),
])
def test_bad_plan_input_is_one_clear_error(argv, match, capsys):
    assert main(argv) == 2
    assert match in error_line(capsys)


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
    rig = get_rig(out / "layout.yaml")
    assert rig.names == ["K0", "K1", "K2"]
    assert get_rig(out / "rig.yaml").names == rig.names
    for s in rig.names:
        T = rig.T_world_sensor(s)
        x, y, z = T[:3, 3]
        assert area[0] <= x <= area[1] and area[2] <= y <= area[3] and 0.8 <= z <= 1.2, (s, T[:3, 3])
        pitch = np.degrees(np.arcsin(np.clip(-T[2, 2], -1.0, 1.0)))   # the optical axis below the horizon
        assert -10.0 - 1e-6 <= pitch <= 10.0 + 1e-6, (s, pitch)
    m = re.search(r"Against the layout 'clustered': its coverage is ([0-9.]+) %", text)
    assert m, text
    assert 100 * ranked[0]["coverage"] > 1.5 * float(m.group(1))     # seed 0: 14.6 % against 7.9 %
