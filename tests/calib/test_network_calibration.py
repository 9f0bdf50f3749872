"""Network calibration on a ring (issue 4): its joint solve is surer than the chain at the far
sensor, both are honest about it, and the loop is reported; on the paper's rig, a board one
sensor of a pair misses, placements that leave sensors unlinked and corners without depth are
named. (The paper rig's accuracy and honest uncertainties: tests/kinectnet/test_network.py, on
its capture.)"""
import numpy as np
import pytest

from calib.board_network import NetworkGraphError
from calib.errors import BoardNotFoundError, ImageInputError
from calib.network_calibration import PlacementView, calibrate_network, paper_pair
from calib.transforms import pose_error
from kinectnet.network import overlap_pairs, placement_views, render_placements
from scenes.paper_rig import paper_rig
from scenes.targets import PAPER_BOARD as B
from tests import seeds

pytestmark = pytest.mark.slow


def _views(placements):
    return placement_views(placements)


def test_ring_joint_solve_is_surer_than_the_chain_at_the_far_sensor_and_reports_the_loop():
    from scenes.ring_rig import ring_rig
    rig = ring_rig()
    kinects = {s: rig.kinect(s) for s in rig.names}
    errs_joint, errs_chain, sig_joint, sig_chain = [], [], [], []
    pairs = overlap_pairs(rig)
    assert len(pairs) == 6, pairs  # the ring's six neighbours, one cycle
    # one seed (issue 4's closing note gives seed 1 too: joint 3.21 mm, chain 2.14 mm — the chain
    # can be the luckier; its σ never is): the suite's time
    for seed in range(1):
        pl = render_placements(rig, 4, seeds.seed(seed), pairs=pairs, streams=("rgb",))
        views = _views(pl)
        # colour only: the paper's method needs IR and depth and is skipped with its reason
        cal = calibrate_network(views, kinects, "R0", B.pattern_size, B.square_size_m)
        assert len(cal.loops) == 1 and len(cal.loops[0].cycle) == 7
        L = cal.loops[0]
        print(f"\nseed {seed}: loop {' → '.join(L.cycle)} residual {L.translation_mm:.2f} mm {L.rotation_deg:.4f}° "
              f"(1σ {L.sigma_mm:.2f} mm {L.sigma_deg:.4f}°)")
        assert L.translation_mm < 4 * L.sigma_mm and L.rotation_deg < 4 * L.sigma_deg
        far = "R3"
        T_true = rig.T_a_b("R0", far)
        errs_joint.append(1000 * pose_error(cal.joint.T_ref_sensor[far], T_true)[0])
        errs_chain.append(1000 * pose_error(cal.chain_T[far], T_true)[0])
        sig_joint.append(1000 * np.sqrt(np.trace(cal.joint.covariance[far][3:, 3:])))
        sig_chain.append(1000 * np.sqrt(np.trace(cal.chain_cov[far][3:, 3:])))
        print(f"  R3: joint {errs_joint[-1]:.2f} mm (σ {sig_joint[-1]:.2f}), chain {' → '.join(cal.chain_paths[far])} "
              f""
              f"{errs_chain[-1]:.2f} mm (σ {sig_chain[-1]:.2f})")
    # What closing the loop buys is certainty: the joint solve's σ at the far sensor is below the
    # chain's, and each is honest (its error within 3× its stated σ). Which of the two errors is
    # smaller on one seed is a draw (11 seeds, bench/seed_spread.py: the chain was the nearer on
    # seed offset 1 — joint 3.50 mm, chain 2.53 mm; issue 4's note: joint 3.21, chain 2.14 on its
    # seed 1), so it is not asserted.
    assert all(j < c for j, c in zip(sig_joint, sig_chain))
    assert all(e <= 3 * s for e, s in zip(errs_joint, sig_joint)), (errs_joint, sig_joint)
    assert all(e <= 3 * s for e, s in zip(errs_chain, sig_chain)), (errs_chain, sig_chain)


# --- bad input ---------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def small_views():
    """Two placements of (K0, K1) and two of (K1, K2) on the paper's rig, both projectors on (a
    render of their own, 000–001 and 002–003: tests/kinectnet/test_network.py's capture is 64)."""
    rig = paper_rig()
    return rig, _views(render_placements(rig, 2, seeds.seed(0), pairs=[("K0", "K1"), ("K1", "K2")]))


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


def test_pairs_calibrated_on_two_threads_give_what_one_thread_gives(small_views, monkeypatch):
    """The paper's method runs its pairs on every core and the colour images are searched at
    once (calib.parallel): on two threads both methods' results are those of one thread, bit for
    bit, with the same placements skipped for the same reasons. (The suite's workers run one
    thread each, so this is where the threads are exercised.)"""
    import calib.parallel
    from calib.corners import forget_board_searches
    rig, views = small_views
    kin = {s: rig.kinect(s) for s in ("K0", "K1", "K2")}
    cals = {}
    for n in (1, 2):
        monkeypatch.setattr(calib.parallel, "serial_work_threads", lambda n=n: n)
        forget_board_searches()          # searched again on these threads, not answered from the memo
        cals[n] = calibrate_network(views, kin, "K1", B.pattern_size, B.square_size_m, paper_max_tried=1)
    one, two = cals[1], cals[2]
    assert list(one.paper) == list(two.paper)
    for k in one.paper:
        p, q = one.paper[k], two.paper[k]
        assert p.skipped == q.skipped and list(p.per_placement) == list(q.per_placement), k
        for T, U in zip(p.per_placement.values(), q.per_placement.values()):
            np.testing.assert_array_equal(T[0], U[0])
    for s in kin:
        np.testing.assert_array_equal(one.joint.T_ref_sensor[s], two.joint.T_ref_sensor[s], err_msg=s)
