"""``kinectnet capture network --placements PLAN``: the board held where the planner recommends
(planner.placements) — the console operator told where ("pair (K1, K2), placement 3/12: hold the
board at x=… y=… …"), the simulated rig rendering the board exactly there — and a bad plan refused
before anything is opened, naming the file and the key."""
import json

import numpy as np
import pytest

from hardware.capture_folder import read_capture_folder
from kinectnet.cli import main
from kinectnet.rig_capture import ConsoleOperator, capture_network
from kinectnet.sim_rig import RETRY_SHIFT_M, RETRY_TURN_DEG, SimulatedOperator, simulated_rig
from planner.placements import BoardPlacement, placements_summary, recommend_placements
from scenes.paper_rig import paper_rig
from tests.cli_errors import error_line
from tests.kinectnet.test_rig_capture import two_sensor_rig


@pytest.fixture(scope="module")
def planned():
    """Two recommended placements of the paper rig's pair (K1, K0)."""
    return recommend_placements(paper_rig(), ("K1", "K0"), count=2)


def _plan(path, placements_by_pair):
    path.write_text(json.dumps({"analysis": {"board_placements": placements_summary(placements_by_pair)}}))
    return path


def test_the_console_operator_is_told_where_to_hold_the_board():
    asked = []
    op = ConsoleOperator(ask=lambda m: asked.append(m) or "", say=print)
    p = BoardPlacement(("K1", "K2"), (0.8, -0.9, 1.2), -179.0, 15.0)
    op.place_board_at(("K1", "K2"), p, 2, 12, 0)
    op.place_board_at(("K1", "K2"), p, 2, 12, 1)
    assert asked[0] == ("pair (K1, K2), placement 3/12: hold the board at x=0.80 m y=-0.90 m, its centre 1.20 m high, "
                        "facing yaw -179°, tilted 15° face up, and hold it still — Enter when done, q to stop: ")
    assert "(try 2: move it a few cm, or turn it a few degrees, until both see it whole)" in asked[1]


def test_a_simulated_capture_holds_the_board_at_each_planned_placement(tmp_path, planned):
    rig = two_sensor_rig()
    sims = simulated_rig(rig, seed=4)
    op = SimulatedOperator(sims, rig, seed=9)
    for d in sims.values():
        d.open()
    try:
        capture_network(sims, rig, tmp_path / "net", None, None, op, placements={("K1", "K0"): planned})
    finally:
        for d in sims.values():
            d.close()
    cap = read_capture_folder(tmp_path / "net")
    assert cap.scene["pairs"] == [["K1", "K0"]]
    assert sorted({f.view for f in cap.frames}) == [0, 1] and len(cap.frames) == 4
    # the board stood exactly where the plan said (first tries: both saw it)
    assert len(op.held) == 2
    for (pair, T), p in zip(op.held, planned):
        assert pair == ("K1", "K0") and np.array_equal(T, p.T_world_board())
    assert op.messages[0].startswith("pair (K1, K0), placement 1/2: hold the board at x=")


def test_a_retry_moves_the_board_a_little_and_keeps_it_seen_by_both(planned):
    from calib.transforms import transform_points
    from planner.overlap import sees_whole
    from scenes.targets import PAPER_BOARD as B
    rig = paper_rig()
    sims = simulated_rig(rig, seed=0)
    op = SimulatedOperator(sims, rig, seed=2)
    p = planned[0]
    op.place_board_at(("K1", "K0"), p, 0, 2, 0)
    assert np.array_equal(op.held[-1][1], p.T_world_board())          # first try: exactly there
    op.place_board_at(("K1", "K0"), p, 0, 2, 1)
    T = op.held[-1][1]
    assert not np.array_equal(T, p.T_world_board())                    # a retry: moved
    centre = transform_points(T, B.center_m)
    assert np.all(np.abs(centre - np.array(p.centre_m)) <= RETRY_SHIFT_M + 1e-9)
    turn = np.degrees(np.arccos(np.clip(-T[:3, 2] @ p.facing_world, -1, 1)))
    assert turn <= np.hypot(RETRY_TURN_DEG, RETRY_TURN_DEG) + 1e-6
    assert sees_whole(rig, ("K1", "K0"), B, T)                          # still seen whole by both


def test_capture_network_simulate_with_a_plan_captures_its_pairs_at_its_placements(tmp_path, planned, capsys):
    plan = _plan(tmp_path / "plan.json", {("K1", "K0"): planned})
    out = tmp_path / "cap"
    assert main(["capture", "network", "--rig", "paper", "--simulate", "--placements", str(plan), "--per-pair", "1",
                 "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "capture: K1-K0: 1/1 placement kept" in err
    cap = read_capture_folder(out)
    assert cap.scene["pairs"] == [["K1", "K0"]] and len(cap.frames) == 2


def test_a_bad_plan_is_refused_naming_the_file_and_the_key_before_anything_is_written(tmp_path, planned, capsys):
    plan = _plan(tmp_path / "plan.json", {("K1", "K0"): planned})
    data = json.loads(plan.read_text())
    data["analysis"]["board_placements"][0]["placements"][1]["yaw_deg"] = None
    plan.write_text(json.dumps(data))
    out = tmp_path / "cap"
    assert main(["capture", "network", "--rig", "paper", "--simulate", "--placements", str(plan), "--out",
                 str(out)]) == 2
    line = error_line(capsys)
    assert f"{plan}: board_placements[0].placements[1].yaw_deg: expected a finite number (degrees)" in line, line
    assert not out.exists()
    # a plan folder without plan.json
    (tmp_path / "empty").mkdir()
    assert main(["capture", "network", "--rig", "paper", "--simulate", "--placements", str(tmp_path / "empty"),
                 "--out", str(out)]) == 2
    assert f"{tmp_path / 'empty' / 'plan.json'}: no such file" in error_line(capsys)


def test_a_plan_of_another_rig_is_refused(tmp_path, planned, capsys):
    far = [BoardPlacement(p.pair, (p.centre_m[0] + 6.0, p.centre_m[1], p.centre_m[2]), p.yaw_deg, p.tilt_deg)
           for p in planned]
    plan = _plan(tmp_path / "plan.json", {("K1", "K0"): far})
    assert main(["capture", "network", "--rig", "paper", "--simulate", "--placements", str(plan), "--out",
                 str(tmp_path / "cap")]) == 2
    line = error_line(capsys)
    assert f"{plan}: board_placements[0].placements[0]: pair (K1, K0) would not see the board there" in line, line


def test_placements_apply_to_capture_network_only(tmp_path, planned, capsys):
    plan = _plan(tmp_path / "plan.json", {("K1", "K0"): planned})
    assert main(["capture", "internal", "--rig", "paper", "--simulate", "--placements", str(plan), "--out",
                 str(tmp_path / "cap")]) == 2
    assert "capture internal: --placements applies to capture network only" in error_line(capsys)
