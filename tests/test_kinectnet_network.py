"""Network calibration on rendered rigs (issue 4): the paper's rig with boards where its layout's
overlaps are (2–3.3 m), both methods side by side; bad input; the command line. (Honest
uncertainties and the ring's loop: tests/test_kinectnet_network_uncertainty.py, a module of its
own so that the two pytest-xdist workers share this file's load.)"""
import numpy as np
import pytest

from calib.errors import BoardNotFoundError, ImageInputError
from calib.network_calibration import PlacementView, calibrate_network, paper_pair
from calib.board_network import NetworkGraphError
from calib.transforms import pose_error
from kinectnet.cli import main
from kinectnet.network import format_network_report, read_network_views, render_placements, run_network
from scenes.paper_rig import paper_rig
from scenes.targets import PAPER_BOARD as B
from tests import seeds

pytestmark = pytest.mark.slow

PAIR_MM, PAIR_DEG = 3.0, 0.1        # the bounds for the exact method, per pair
SENSOR_MM, SENSOR_DEG = 5.0, 0.15   # and per sensor in K1's frame
PER_PAIR = 16                       # placements per pair on the paper's rig (12 leaves (K1, K2) at 4.5 mm)


def _views(placements):
    from kinectnet.network import placement_views
    return placement_views(placements)


@pytest.fixture(scope="module")
def paper_capture(tmp_path_factory):
    """The paper's rig: PER_PAIR placements per overlapping pair, rendered by the command line."""
    out = tmp_path_factory.mktemp("network") / "capture"
    assert main(["render", "--scene", "network", "--rig", "paper", "--views", str(PER_PAIR), "--seed", str(seeds.seed(0)),
                 "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def paper_run(paper_capture, tmp_path_factory):
    views, cap, (pattern, square) = read_network_views(paper_capture)
    rig = cap.rig
    out = tmp_path_factory.mktemp("network_out") / "rig_calibrated.yaml"
    run = run_network(views, {s: rig.kinect(s) for s in rig.names}, rig.reference, pattern, square, rig,
                      truth=rig, out=out)
    print("\n" + format_network_report(run))
    return run, rig


def test_paper_rig_pairs_within_3mm_and_0p1deg(paper_run):
    run, rig = paper_run
    cal = run.calibration
    assert sorted(tuple(sorted(p)) for p in cal.pairs) == [("K0", "K1"), ("K0", "K4"), ("K1", "K2"), ("K2", "K3")]
    for (a, b), pp in cal.pairs.items():
        dt, dr = pose_error(pp.T_a_b, rig.T_a_b(a, b))
        paper = cal.paper[(a, b)]
        pe = pose_error(paper.T_frame, rig.T_a_b(a, b)) if paper.T_frame is not None else (np.nan, np.nan)
        print(f"({a}, {b}): exact {1000 * dt:.2f} mm {dr:.4f}°; paper (full frame, {len(paper.per_placement)} "
              f"placements) {1000 * pe[0]:.1f} mm {pe[1]:.2f}°")
        assert 1000 * dt <= PAIR_MM and dr <= PAIR_DEG, (a, b)
        # the paper's method ran on some placements of every pair, and is far less accurate
        assert paper.T_frame is not None, paper.skipped
        assert 1000 * pe[0] > 1000 * dt


def test_paper_rig_sensors_within_5mm_and_0p15deg_and_the_file_holds_them(paper_run):
    from calib.rig_yaml import load_rig
    run, rig = paper_run
    written = load_rig(run.out)
    for s in rig.names:
        T_true = rig.T_a_b("K1", s)
        for T in (run.calibration.joint.T_ref_sensor[s], run.calibration.chain_T[s], written.sensor(s).T_ref_sensor):
            dt, dr = pose_error(T, T_true)
            assert 1000 * dt <= SENSOR_MM and dr <= SENSOR_DEG, (s, dt, dr)
        if s != "K1":
            assert np.array_equal(written.sensor(s).pose_covariance,
                                  0.5 * (run.calibration.joint.covariance[s] + run.calibration.joint.covariance[s].T))
    assert written.reference == "K1"


# --- bad input ---------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def small_views():
    rig = paper_rig()
    pl = render_placements(rig, 2, seeds.seed(7), pairs=[("K1", "K0"), ("K1", "K2")])
    return rig, _views(pl)


def test_a_board_seen_by_one_sensor_of_a_pair_names_the_pair_and_the_sensor(small_views):
    rig, views = small_views
    v0 = views[1]
    blank = [PlacementView(v.sensor, v.placement, rgb=np.zeros_like(v.rgb), ir=v.ir, raw_depth=v.raw_depth,
                           source="K0/blank.png") if v is v0 else v for v in views]
    other = next(v.sensor for v in views if v.placement == v0.placement and v is not v0)
    with pytest.raises(BoardNotFoundError, match=rf"pair \(.*\), placement {v0.placement}: the board was found by "
                                                 rf"{other} but not by {v0.sensor} \(K0/blank.png\)"):
        calibrate_network(blank, {s: rig.kinect(s) for s in rig.names}, "K1", B.pattern_size, B.square_size_m)


def test_disconnected_placements_list_the_components(small_views):
    rig, views = small_views
    kin = {s: rig.kinect(s) for s in rig.names}
    with pytest.raises(NetworkGraphError, match=r"3 components \[K0, K1, K2\]; \[K3\]; \[K4\]"):
        calibrate_network(views, kin, "K1", B.pattern_size, B.square_size_m)


def test_corners_without_depth_name_pair_placement_and_sensor(small_views):
    rig, views = small_views
    a = {v.placement: v for v in views if v.sensor == "K1" and int(v.placement) < 2}
    b = {v.placement: PlacementView(v.sensor, v.placement, v.rgb, v.ir, np.full_like(v.raw_depth, 2047))
         for v in views if v.sensor == "K0"}
    kin = {s: rig.kinect(s) for s in rig.names}
    res = paper_pair(a, b, "K1", "K0", kin, B.pattern_size)
    assert res.T_frame is None and sorted(res.skipped) == sorted(a)  # skipped, each with its reason
    assert all("K0" in r or "K1" in r for r in res.skipped.values())
    with pytest.raises((ImageInputError, BoardNotFoundError), match=r"pair \(K1, K0\), placement 00[01]: .*K[01]"):
        paper_pair(a, b, "K1", "K0", kin, B.pattern_size, strict=True)


def test_command_line_writes_the_rig_file_and_prints_both_methods(tmp_path, capsys):
    from calib.rig_yaml import load_rig
    from kinectnet.network import write_network_capture
    rig = paper_rig()
    cap = write_network_capture(tmp_path / "cap", rig, render_placements(rig, 2, 11))
    out = tmp_path / "rig.yaml"
    assert main(["calibrate", "network", str(cap), "--out", str(out), "--paper-tries", "2"]) == 0
    text = capsys.readouterr().out
    assert "paper frame error" in text and "exact error" in text and "K4" in text
    assert load_rig(out).sensor("K3").pose_covariance is not None
    # the file is not replaced without --overwrite, and stays as it was
    before = out.read_bytes()
    assert main(["calibrate", "network", str(cap), "--out", str(out), "--paper-tries", "2"]) == 2
    assert "exists" in capsys.readouterr().err and out.read_bytes() == before


def test_command_line_disconnected_capture_writes_nothing(tmp_path, capsys):
    from kinectnet.network import write_network_capture
    rig = paper_rig()
    pl = render_placements(rig, 1, 3, pairs=[("K1", "K0"), ("K2", "K3")], streams=("rgb",))
    cap = write_network_capture(tmp_path / "cap", rig, pl)
    out = tmp_path / "rig.yaml"
    assert main(["calibrate", "network", str(cap), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "disconnected" in err and "[K0, K1]" in err and "[K2, K3]" in err
    assert not out.exists()
