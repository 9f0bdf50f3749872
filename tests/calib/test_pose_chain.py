"""The pose chain: covariances of composed and inverted pairs against Monte Carlo, the chain
along a spanning tree, and loop residuals around a ring."""
import numpy as np
import pytest

from calib.board_network import pose_error_vector
from calib.pose_chain import PairPose, chain_poses, compose, fundamental_cycles, invert_pair, loop_residuals
from calib.transforms import R_from_rotvec, invert_T, make_T, pose_error
from tests import seeds


def _random_pair(rng, scale=1e-4):
    A = rng.normal(size=(6, 6))
    return make_T(R_from_rotvec(rng.normal(size=3) * 0.6), rng.normal(size=3)), A @ A.T * scale


def _perturb(T, x):
    return make_T(R_from_rotvec(x[:3]) @ T[:3, :3], T[:3, 3] + x[3:])


def test_composition_and_inversion_covariances_match_monte_carlo():
    rng = seeds.rng(0)
    (T1, C1), (T2, C2) = _random_pair(rng), _random_pair(rng)
    e_comp, e_inv = [], []
    for _ in range(20000):
        x1, x2 = rng.multivariate_normal(np.zeros(6), C1), rng.multivariate_normal(np.zeros(6), C2)
        e_comp.append(pose_error_vector(_perturb(T1, x1) @ _perturb(T2, x2), T1 @ T2))
        e_inv.append(pose_error_vector(invert_T(_perturb(T1, x1)), invert_T(T1)))
    _, C = compose(T1, C1, T2, C2)
    Ci = invert_pair(PairPose("a", "b", T1, C1)).covariance
    assert np.abs(np.cov(np.array(e_comp).T) - C).max() < 0.04 * np.abs(C).max()
    assert np.abs(np.cov(np.array(e_inv).T) - Ci).max() < 0.04 * np.abs(Ci).max()


def test_chain_follows_the_tree_and_a_ring_has_one_loop_that_closes_when_exact():
    from scenes.ring_rig import ring_rig
    rig = ring_rig()
    names = rig.names
    edges = [(names[i], names[(i + 1) % 6]) for i in range(6)]
    pairs = {(a, b): PairPose(a, b, rig.T_a_b(a, b), np.eye(6) * 1e-8) for a, b in edges}
    T, C, paths = chain_poses(pairs, "R0", names)
    assert paths["R3"] in (["R0", "R1", "R2", "R3"], ["R0", "R5", "R4", "R3"])
    for s in names:
        assert pose_error(T[s], rig.T_a_b("R0", s))[0] < 1e-12
    cycles = fundamental_cycles(names, edges, "R0")
    assert len(cycles) == 1 and len(cycles[0]) == 7 and cycles[0][0] == cycles[0][-1]
    (loop,) = loop_residuals(pairs, cycles)
    assert loop.translation_mm < 1e-9 and loop.rotation_deg < 1e-9
    # a 1 mm error on one pair shows as a 1 mm residual
    a, b = edges[2]
    bad = dict(pairs)
    bad[(a, b)] = PairPose(a, b, rig.T_a_b(a, b) @ make_T(np.eye(3), [0.001, 0, 0]), np.eye(6) * 1e-8)
    (loop,) = loop_residuals(bad, cycles)
    assert loop.translation_mm == pytest.approx(1.0, abs=1e-6)
