"""Network calibration on a ring (issue 4): its joint solve is surer than the chain at the far
sensor, both are honest about it, and the loop is reported. (The paper rig's honest uncertainties:
tests/kinectnet/test_network.py, on its capture.)"""
import numpy as np
import pytest

from calib.network_calibration import calibrate_network
from calib.transforms import pose_error
from kinectnet.network import overlap_pairs, placement_views, render_placements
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
