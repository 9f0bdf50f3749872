"""The network bundle adjustment on synthetic corners (exact truth, white noise of known σ):
exactness, honest covariances, corner numbering, graph errors (the pose chain: test_pose_chain.py)."""
import numpy as np
import pytest

from calib.board_network import (BoardObservation, NetworkGraphError, mahalanobis2, pose_error_vector,
                                 solve_board_network)
from calib.corners import board_object_points
from calib.transforms import invert_T, pose_error, transform_points
from kinectnet.network import TWO_SIGMA_CHI2_6
from kinectnet.pair_views import pair_board_poses
from scenes.paper_rig import PAPER_PAIRS, paper_rig
from scenes.targets import PAPER_BOARD as B
from tests import seeds

P = board_object_points(B.pattern_size, B.square_size_m)
RIG = paper_rig()
KINECTS = {s: RIG.kinect(s) for s in RIG.names}


def _placements(per_pair=6, seed=0, pairs=PAPER_PAIRS, rig=RIG):
    rng = seeds.rng(seed)
    out = []
    for a, b in pairs:
        for T in pair_board_poses(rig, a, b, per_pair, rng, tilt_deg=35.0):
            out.append(((a, b), T))
    return out


def _observations(placements, sigma_px, rng, rig=RIG):
    obs = []
    for i, ((a, b), T_world_board) in enumerate(placements):
        for s in (a, b):
            k = rig.kinect(s)
            T_rgb_board = k.T_rgb_ir @ invert_T(rig.T_world_sensor(s)) @ T_world_board
            uv = k.rgb.project(transform_points(T_rgb_board, P))
            obs.append(BoardObservation(s, f"{i:03d}", "rgb", uv + rng.normal(scale=sigma_px, size=uv.shape)))
    return obs


def test_exact_corners_give_the_exact_network():
    obs = _observations(_placements(3), 0.0, seeds.rng(0))
    sol = solve_board_network(KINECTS, obs, P, "K1")
    for s in RIG.names:
        dt, dr = pose_error(sol.T_ref_sensor[s], RIG.T_a_b("K1", s))
        assert dt < 1e-8 and dr < 1e-5, (s, dt, dr)  # arccos resolves ~1e-6°
    assert max(sol.rms_px.values()) < 1e-6


def test_covariance_is_honest_for_white_corner_noise():
    """Over 25 noise draws, the 6-D error of each sensor pose is within the reported 2σ
    (χ²₆ ≤ 12.85, 95.45 % if honest) for ≥ 90 % of the 100 poses (issue 4's figure), and σ_px is
    recovered. (11 seeds, bench/seed_spread.py: 91–99 %, the test's own 96 %: every seed within
    it; a binomial 2σ below 95.45 % is 91.3 %.)"""
    pl = _placements(5, seed=1)
    within, sig = [], []
    for seed in range(25):
        sol = solve_board_network(KINECTS, _observations(pl, 0.12, seeds.rng(seed)), P, "K1")
        sig.append(sol.sigma_px["rgb"])
        for s in RIG.names:
            if s != "K1":
                e = pose_error_vector(sol.T_ref_sensor[s], RIG.T_a_b("K1", s))
                within.append(mahalanobis2(e, sol.covariance[s]) <= TWO_SIGMA_CHI2_6)
    frac = np.mean(within)
    print(f"within 2σ: {frac:.1%} of {len(within)}; σ_px {np.mean(sig):.4f} (true 0.12)")
    assert frac >= 0.90
    assert np.mean(sig) == pytest.approx(0.12, rel=0.03)


def test_a_sensor_numbering_the_corners_from_the_other_end_is_handled():
    pl = _placements(3, seed=2)
    obs = _observations(pl, 0.05, seeds.rng(3))
    ref = solve_board_network(KINECTS, obs, P, "K1")
    # K3 numbers every board from the other end (as a detector may on a sensor mounted upside down)
    flipped = [BoardObservation(o.sensor, o.placement, o.camera, o.corners_px[::-1]) if o.sensor == "K3" else o
               for o in obs]
    sol = solve_board_network(KINECTS, flipped, P, "K1")
    dt, dr = pose_error(sol.T_ref_sensor["K3"], ref.T_ref_sensor["K3"])
    assert dt < 1e-6 and dr < 1e-5


def test_a_disconnected_overlap_graph_lists_its_components():
    pl = [p for p in _placements(2, seed=4) if p[0] != ("K2", "K3")]
    obs = _observations(pl, 0.1, seeds.rng(0))
    with pytest.raises(NetworkGraphError, match=r"2 components \[K0, K1, K2, K4\]; \[K3\]"):
        solve_board_network(KINECTS, obs, P, "K1")


def test_wrong_corner_count_names_sensor_and_placement():
    obs = _observations(_placements(1, seed=5), 0.1, seeds.rng(0))
    bad = [BoardObservation(obs[0].sensor, obs[0].placement, "rgb", obs[0].corners_px[:40])] + obs[1:]
    with pytest.raises(Exception,
                       match=rf"sensor {obs[0].sensor}, placement {obs[0].placement}.*expected 48 corners, found 40"):
        solve_board_network(KINECTS, bad, P, "K1")


def test_intrinsics_refined_under_their_prior_carry_the_internal_calibrations_uncertainty():
    """Colour intrinsics as an internal calibration gives them (off by N(0, 0.6 px) in fx, fy,
    cx, cy): held fixed, the poses' covariance is far too small; refined under a 0.6 px prior,
    the error is within the reported 2σ for ≥ 85 % of the poses and smaller on average."""
    import dataclasses
    pl = _placements(8, seed=6)
    sig = 0.6
    within_fixed, within_ref, err_fixed, err_ref = [], [], [], []
    for seed in range(8):
        rng = seeds.rng(100 + seed)
        obs = _observations(pl, 0.1, rng)
        kin = {}
        for s, k in KINECTS.items():
            c = k.rgb
            d = rng.normal(scale=sig, size=4)
            kin[s] = dataclasses.replace(k, rgb=type(c)(c.width, c.height, c.fx + d[0], c.fy + d[1], c.cx + d[2],
                                                        c.cy + d[3], c.dist))
        fixed = solve_board_network(kin, obs, P, "K1")
        ref = solve_board_network(kin, obs, P, "K1", intrinsics_sigma={(s, "rgb"): (sig,) * 4 for s in kin})
        for s in RIG.names:
            if s == "K1":
                continue
            T_true = RIG.T_a_b("K1", s)
            for sol, within, err in ((fixed, within_fixed, err_fixed), (ref, within_ref, err_ref)):
                e = pose_error_vector(sol.T_ref_sensor[s], T_true)
                within.append(mahalanobis2(e, sol.covariance[s]) <= TWO_SIGMA_CHI2_6)
                err.append(1000 * np.linalg.norm(e[3:]))
    print(f"within 2σ: fixed {np.mean(within_fixed):.0%}, refined {np.mean(within_ref):.0%}; mean error "
          f"fixed {np.mean(err_fixed):.2f} mm, refined {np.mean(err_ref):.2f} mm")
    assert np.mean(within_ref) >= 0.85
    assert np.mean(within_fixed) < 0.6
    assert np.mean(err_ref) < np.mean(err_fixed)


#: Relative difference allowed between the sparse and the dense solve (poses, boards, σ, covariances):
#: over 16 seed offsets (KINECTNET_SEED_OFFSET 0–15, both parametrisations) at most 2.8e-9 in a pose,
#: 1.4e-9 in a board, 4.8e-9 in a covariance, 4.8e-10 in a camera's σ, 6.8e-11 in σ_px; 4 × the
#: largest. (It was 1e-9, the spread of the seeds as written; offsets 1, 3, 5, 6, 10 and 11 failed.)
SPARSE_DENSE_REL = 2e-8


def _relative(a, b):
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b)) / np.linalg.norm(b))


@pytest.mark.parametrize("refine", [False, True], ids=["poses", "poses+intrinsics"])
def test_the_sparse_normal_equations_give_the_dense_solution(monkeypatch, refine):
    """The Schur-complement step and covariance blocks against the dense solve and the dense
    pseudo-inverse they replaced, on the paper's rig (colour and IR corners, 0.12 / 0.5 px noise;
    with the colour intrinsics refined too): poses, boards, σ and covariances agree within
    SPARSE_DENSE_REL relative (the two Levenberg–Marquardt paths part at round-off and stop within
    the solve's tolerance: the same solution, not another one)."""
    import calib.board_network as bn
    rng = seeds.rng(31)
    pl = _placements(3, seed=5)
    obs = _observations(pl, 0.12, rng)
    for i, ((a, _), T_world_board) in enumerate(pl[::2]):   # IR corners of some placements too
        k = RIG.kinect(a)
        uv = k.ir.project(transform_points(invert_T(RIG.T_world_sensor(a)) @ T_world_board, P))
        obs.append(BoardObservation(a, f"{2 * i:03d}", "ir", uv + rng.normal(scale=0.5, size=uv.shape)))
    isig = {(s, "rgb"): (0.6,) * 4 for s in KINECTS} if refine else None
    sparse = solve_board_network(KINECTS, obs, P, "K1", intrinsics_sigma=isig)
    monkeypatch.setattr(bn, "_damped_step", bn.dense_step)
    monkeypatch.setattr(bn, "_inverse_blocks", bn.dense_inverse_blocks)
    dense = solve_board_network(KINECTS, obs, P, "K1", intrinsics_sigma=isig)
    for s in RIG.names:
        assert _relative(sparse.T_ref_sensor[s], dense.T_ref_sensor[s]) < SPARSE_DENSE_REL, s
        if s != "K1":
            assert _relative(sparse.covariance[s], dense.covariance[s]) < SPARSE_DENSE_REL, s
    for p, T in dense.T_ref_board.items():
        assert _relative(sparse.T_ref_board[p], T) < SPARSE_DENSE_REL, p
    for cam, v in dense.sigma_px.items():
        assert sparse.sigma_px[cam] == pytest.approx(v, rel=SPARSE_DENSE_REL)
    assert sorted(sparse.camera_sigma) == sorted(dense.camera_sigma) == (sorted(isig) if refine else [])
    for g, v in dense.camera_sigma.items():
        assert _relative(sparse.camera_sigma[g], v) < SPARSE_DENSE_REL, g


def test_the_sparse_step_is_the_dense_step_at_every_damping():
    """A normal matrix shaped as the solve's (4 sensor poses, 7 board poses, 3 cameras' intrinsics;
    each board's rows touch only that board, and some of the sensors and intrinsics): the Schur
    step equals the dense solve for λ from 10⁻⁹ to 10⁶, and the covariance blocks the dense
    pseudo-inverse's."""
    import calib.board_network as bn
    from scipy.sparse import csr_matrix
    rng = seeds.rng(32)
    n_boards = 7
    boards = slice(24, 24 + 6 * n_boards)
    n = boards.stop + 12
    blocks = []
    for k in range(n_boards):
        blk = np.zeros((40, n))
        blk[:, boards.start + 6 * k:boards.start + 6 * k + 6] = rng.normal(size=(40, 6))
        others = np.r_[0:boards.start, boards.stop:n]
        blk[:, others] = rng.normal(size=(40, len(others))) * (rng.uniform(size=len(others)) < 0.3)
        blocks.append(blk)
    J = csr_matrix(np.vstack(blocks))
    H, g = (J.T @ J).tocsr(), J.T @ rng.normal(size=J.shape[0])
    for lam in (1e-9, 1e-3, 1.0, 1e6):
        assert _relative(bn._damped_step(H, g, lam, boards), bn.dense_step(H, g, lam, boards)) < 1e-9, lam
    at, inv = bn._inverse_blocks(H, boards)
    at_dense, inv_dense = bn.dense_inverse_blocks(H, boards)
    assert np.array_equal(at, at_dense) and _relative(inv, inv_dense) < 1e-9
