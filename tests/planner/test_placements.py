"""planner.placements: the recommended board placements per calibrated pair — each one seen whole
by both sensors of its pair (the overlap's own checks), 8–16 of them, spread over the overlap and
turned, better conditioned than as many random placements; in the report, plan.json and the top
view; and a plan file read back, a bad one refused naming the file and the key."""
import json

import numpy as np
import pytest

from calib.errors import KinectnetError
from calib.transforms import transform_points
from kinectnet.pair_views import pair_board_poses
from planner.analysis import analyse_layout, vehicle_geometry
from planner.overlap import board_positions, sees_whole
from planner.placements import (COUNT_RANGE, MIN_SQUARE_PX, BoardPlacement, PlacementsFileError,
                                check_placements_for_rig, facing_from_yaw_tilt, format_placement, placement_failures,
                                placement_information, pose_information, predicted_sigma, read_placements,
                                recommend_placements, square_size_px)
from planner.report import format_analysis
from scenes.paper_rig import paper_rig
from scenes.targets import PAPER_BOARD as B

PAPER_TREE = [("K1", "K0"), ("K1", "K2"), ("K2", "K3"), ("K0", "K4")]


@pytest.fixture(scope="module")
def rig():
    return paper_rig()


@pytest.fixture(scope="module")
def recommended(rig):
    return {p: recommend_placements(rig, p) for p in PAPER_TREE}


@pytest.fixture(scope="module")
def analysis(rig):
    return analyse_layout(rig, vehicle_geometry("car", 0.06), interference=False)


def test_every_recommended_placement_is_seen_whole_by_both_sensors_of_its_pair(rig, recommended):
    for pair, pls in recommended.items():
        assert pls, pair
        # the overlap's own checks (planner.overlap.sheet_failures: range, image, obliquity, floor)
        assert placement_failures(rig, pls) == [""] * len(pls), pair
        for p in pls:
            assert p.pair == pair
            assert sees_whole(rig, pair, B, p.T_world_board(B)), (pair, p)
        # squares large enough for the corner finder in both colour images
        c = np.array([p.centre_m for p in pls])
        f = np.array([p.facing_world for p in pls])
        assert np.all(square_size_px(rig, pair, c, f) >= MIN_SQUARE_PX), pair


def test_the_count_is_8_to_16_where_the_pair_has_enough_positions_and_as_asked(rig, recommended):
    for pair, pls in recommended.items():
        assert len(board_positions(rig, *pair).centres) >= 100, pair      # enough room on the paper's rig
        assert COUNT_RANGE[0] <= len(pls) <= COUNT_RANGE[1], (pair, len(pls))
    assert len(recommend_placements(rig, ("K1", "K0"), count=8)) == 8
    assert len(recommend_placements(rig, ("K1", "K0"), count=16)) == 16
    # picked greedily: a count of 8 is the first 8 of the default's
    assert recommend_placements(rig, ("K1", "K0"), count=8) == recommended[("K1", "K0")][:8]


def test_the_default_count_is_the_fewest_within_the_returns_of_sixteen(rig, recommended):
    from planner.placements import RETURNS
    for pair in (("K1", "K0"), ("K2", "K3")):
        n = len(recommended[pair])
        full = recommend_placements(rig, pair, count=16)
        assert full[:n] == recommended[pair]
        top = predicted_sigma(rig, full)
        mine = predicted_sigma(rig, full[:n])
        assert mine[0] <= (1 + RETURNS) * top[0] and mine[1] <= (1 + RETURNS) * top[1], (pair, mine, top)
        if n > COUNT_RANGE[0]:
            fewer = predicted_sigma(rig, full[:n - 1])
            assert fewer[0] > (1 + RETURNS) * top[0] or fewer[1] > (1 + RETURNS) * top[1], (pair, fewer, top)


def test_the_placements_are_spread_over_the_overlap_and_turned(recommended):
    for pair, pls in recommended.items():
        c = np.array([p.centre_m for p in pls])
        d = np.linalg.norm(c[:, None] - c[None], axis=2)[np.triu_indices(len(c), 1)]
        assert d.min() > 0.05, pair                                    # no two at one place
        assert np.ptp(c[:, 0]) > 0.5 and np.ptp(c[:, 1]) > 0.5, pair     # across the overlap
        assert len(set(np.round(c[:, 2], 2))) >= 3, pair               # at several heights
        tilts = [round(p.tilt_deg) for p in pls]
        assert len(set(tilts)) >= 4, pair                              # tilted, not all upright
        assert max(tilts.count(t) for t in set(tilts)) <= len(pls) / 3, pair   # no tilt dominates
        assert np.ptp([p.yaw_deg for p in pls]) > 5.0, pair


def test_planned_placements_tell_the_pair_pose_better_than_as_many_random_ones(rig, recommended):
    rng = np.random.default_rng(3)
    for pair in (("K1", "K0"), ("K2", "K3")):
        planned = predicted_sigma(rig, recommended[pair][:8])
        random = []
        for _ in range(10):
            Ts = pair_board_poses(rig, *pair, 8, rng, tilt_deg=35.0)
            pls = [BoardPlacement(pair, tuple(transform_points(T, B.center_m)), 0.0, 0.0) for T in Ts]
            info = placement_information(rig, pair, np.array([p.centre_m for p in pls]),
                                         np.array([-T[:3, 2] for T in Ts])).sum(0)
            C = np.linalg.inv(pose_information(info))
            random.append((1e3 * np.sqrt(np.trace(C[3:, 3:])), np.degrees(np.sqrt(np.trace(C[:3, :3])))))
        # the D-optimal pick beats the median random set of 8 in both parts
        assert planned[0] < np.median([r[0] for r in random]), (pair, planned, random)
        assert planned[1] < np.median([r[1] for r in random]), (pair, planned, random)


def test_the_board_pose_follows_from_centre_yaw_and_tilt():
    p = BoardPlacement(("K1", "K0"), (0.5, -1.0, 1.2), 0.0, 0.0)
    T = p.T_world_board(B)
    assert np.allclose(transform_points(T, B.center_m), [0.5, -1.0, 1.2])
    assert np.allclose(-T[:3, 2], [0.0, 1.0, 0.0])          # yaw 0: the printed side faces +y
    assert abs(T[2, 0]) < 1e-12                               # its edges level (x horizontal)
    assert np.allclose(facing_from_yaw_tilt(90.0, 0.0), [-1.0, 0.0, 0.0], atol=1e-12)   # 90°: faces −x
    up = BoardPlacement(("K1", "K0"), (0.0, 0.0, 1.0), 180.0, 30.0).T_world_board(B)
    assert np.allclose(-up[:3, 2], [0.0, -np.cos(np.radians(30)), 0.5], atol=1e-12)    # tilt +30: looks up
    assert np.allclose(up[:3, :3].T @ up[:3, :3], np.eye(3)) and np.isclose(np.linalg.det(up[:3, :3]), 1.0)


def test_a_pair_without_room_for_the_board_gets_none_and_bad_pairs_are_refused(rig):
    assert recommend_placements(rig, ("K3", "K4")) == []          # opposite ends: no common view
    with pytest.raises(KinectnetError, match=r"pair \(K1, K1\): expected two different sensors"):
        recommend_placements(rig, ("K1", "K1"))
    with pytest.raises(KinectnetError, match="K9"):
        recommend_placements(rig, ("K1", "K9"))
    with pytest.raises(KinectnetError, match="count"):
        recommend_placements(rig, ("K1", "K0"), count=0)


def test_the_report_plan_json_and_prompt_give_where_to_hold_the_board(analysis, recommended):
    text = format_analysis(analysis)
    assert "**Board placements** for the network calibration" in text
    assert f"Pair (K1, K0): {len(recommended[('K1', 'K0')])} placements; predicted 1σ" in text
    assert "| # | x | y | height | yaw | tilt |" in text
    first = recommended[("K1", "K0")][0]
    assert f"| 1 | {first.centre_m[0]:.2f} m | {first.centre_m[1]:.2f} m | {first.centre_m[2]:.2f} m |" in text
    summary = analysis.summary()["board_placements"]
    assert [tuple(e["pair"]) for e in summary] == PAPER_TREE
    for e in summary:
        assert len(e["placements"]) == len(recommended[tuple(e["pair"])])
        assert set(e["placements"][0]) == {"x_m", "y_m", "height_m", "yaw_deg", "tilt_deg"}
        assert e["predicted_sigma_mm"] > 0 and e["predicted_sigma_deg"] > 0
    json.dumps(summary)                                              # plain numbers
    words = format_placement(first)
    assert words.startswith(f"hold the board at x={first.centre_m[0]:.2f} m y={first.centre_m[1]:.2f} m, its centre "
                            f"{first.centre_m[2]:.2f} m high, facing yaw {first.yaw_deg:.0f}°")


def test_the_top_view_draws_each_pairs_placements(analysis):
    from planner.figures import _draw_placements, pyplot
    plt = pyplot()
    fig, ax = plt.subplots()
    handles = _draw_placements(ax, analysis, plt)
    n = sum(len(v) for v in analysis.board_placements.values())
    assert [h.get_label() for h in handles] == [f"board placements ({a}, {b}), empty bay" for a, b in PAPER_TREE]
    assert len(ax.lines) == 2 * n                                    # a bar and a tick each
    numbers = sorted(int(k) for t in ax.texts for k in t.get_text().split(","))
    per_pair = [len(v) for v in analysis.board_placements.values()]
    assert numbers == sorted(k for m in per_pair for k in range(1, m + 1))   # each numbered once
    plt.close(fig)


def _plan_file(tmp_path, analysis, edit=None):
    data = {"analysis": {"board_placements": analysis.summary()["board_placements"]}}
    if edit is not None:
        edit(data["analysis"])
    f = tmp_path / "plan.json"
    f.write_text(json.dumps(data))
    return f


def test_a_plan_file_is_read_back_as_its_placements(tmp_path, analysis, rig):
    f = _plan_file(tmp_path, analysis)
    for source in (f, tmp_path):                                     # the file, or the plan folder
        got = read_placements(source)
        assert list(got) == PAPER_TREE
        for pair, pls in got.items():
            want = analysis.board_placements[pair]
            assert len(pls) == len(want)
            for p, q in zip(pls, want):
                assert np.allclose(p.centre_m, q.centre_m, atol=5e-4) and abs(p.yaw_deg - q.yaw_deg) <= 0.05
    check_placements_for_rig(got, rig, f)                            # the plan's own rig: accepted


@pytest.mark.parametrize("edit, key, what", [
    (lambda a: a.pop("board_placements"), "analysis.board_placements", "no 'analysis.board_placements' key"),
    (lambda a: a["board_placements"][1]["placements"][3].__setitem__("tilt_deg", "steep"),
     "board_placements[1].placements[3].tilt_deg", "expected a finite number (degrees)"),
    (lambda a: a["board_placements"][0]["placements"][0].__setitem__("height_mm", 1200),
     "board_placements[0].placements[0].height_mm", "unknown key"),
    (lambda a: a["board_placements"][2]["placements"][1].__setitem__("height_m", 1200.0),
     "board_placements[2].placements[1].height_m", "in metres"),
    (lambda a: a["board_placements"][0].__setitem__("pair", ["K1"]), "board_placements[0].pair",
     "two different sensor names"),
    (lambda a: a["board_placements"][3].__setitem__("placements", []), "board_placements[3].placements",
     "non-empty list"),
])
def test_a_bad_plan_file_is_refused_naming_the_file_and_the_key(tmp_path, analysis, edit, key, what):
    f = _plan_file(tmp_path, analysis, edit)
    with pytest.raises(PlacementsFileError) as e:
        read_placements(f)
    assert str(f) in str(e.value) and key in str(e.value) and what in str(e.value), str(e.value)


def test_an_unreadable_or_missing_plan_file_is_refused_naming_it(tmp_path):
    bad = tmp_path / "plan.json"
    bad.write_text("{not json")
    with pytest.raises(PlacementsFileError, match=f"{bad}: not a readable JSON file"):
        read_placements(bad)
    with pytest.raises(PlacementsFileError, match=f"{tmp_path / 'nope'}: no such file"):
        read_placements(tmp_path / "nope")


def test_a_plan_of_another_layout_is_refused_for_this_rig(tmp_path, analysis, rig):
    def shift(a):                                   # the plan of a rig standing 4 m further along x
        for q in a["board_placements"][2]["placements"]:
            q["x_m"] += 4.0
    f = _plan_file(tmp_path, analysis, shift)
    with pytest.raises(PlacementsFileError, match=r"board_placements\[2\]\.placements\[0\]: pair \(K2, K3\) would "
                                                  r"not see the board there on the rig 'paper'") as e:
        check_placements_for_rig(read_placements(f), rig, f)
    assert str(f) in str(e.value)

    def rename(a):
        a["board_placements"][0]["pair"] = ["K1", "K7"]
    f = _plan_file(tmp_path, analysis, rename)
    with pytest.raises(PlacementsFileError, match=r"board_placements\[0\]\.pair: sensor\(s\) \['K7'\] are not in "
                                                  r"the rig 'paper'"):
        check_placements_for_rig(read_placements(f), rig, f)
