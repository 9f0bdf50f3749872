"""The paper's best-fit-plane external calibration (calib.external_plane, §3.2, Eqs. 9–15)."""
import numpy as np
import pytest

from calib.corners import board_object_points
from calib.errors import BoardNotFoundError, ImageInputError
from calib.evaluation import transform_errors
from calib.external_plane import (R_eq14, odr_plane, plane_frame_paper, relative_pose_paper_frame,
                                  relative_pose_paper_normals, twist_about_deg)
from calib.transforms import (R_from_axis_angle, R_from_euler_xyz_deg, R_from_quaternion, invert_T, make_T,
                              transform_points)
from tests import seeds

PS = (8, 6)
BOARD = board_object_points(PS, 0.036)


def _cam2_board():
    # board 2 m in front of camera 2, tilted, facing it (board z away from the camera)
    return make_T(R_from_euler_xyz_deg(15, -20, 5), [0.1, -0.05, 2.0])


def test_eq14_is_the_transpose_of_the_active_quaternion_matrix_and_maps_n2_onto_n1():
    rng = seeds.rng(0)
    q = rng.normal(size=4)
    assert np.allclose(R_eq14(q), R_from_quaternion(q).T)
    n1, n2 = np.array([0.0, 0.0, -1.0]), np.array([0.3, 0.1, -0.9])
    n2 /= np.linalg.norm(n2)
    T = relative_pose_paper_normals(n1, np.zeros(3), n2, np.zeros(3))
    assert np.allclose(T[:3, :3] @ n2, n1)


def test_odr_plane_is_orthogonal_not_ols():
    rng = seeds.rng(1)
    n = np.array([-0.6, 0.0, -0.8])  # −(board z) after 37° about y
    P = transform_points(make_T(R_from_euler_xyz_deg(0, 37, 0), [0, 0, 2.0]), BOARD)
    P += rng.normal(scale=0.003, size=P.shape)  # isotropic noise
    pl = odr_plane(P)
    # 48 points, 3 mm noise: the normal's error over 11 seeds (bench/seed_spread.py) 0.13–1.19°,
    # the test's own 0.33°; was < 1.0°
    assert np.degrees(np.arccos(min(1.0, abs(pl.normal @ n)))) < 1.5
    assert pl.normal @ pl.centroid < 0  # toward the camera
    assert np.allclose(pl.A * P[:, 0] + pl.B * P[:, 1] + pl.C, P[:, 2], atol=0.02)


@pytest.mark.parametrize("twist_deg", [0.0, 10.0])
def test_synthetic_exact_corners(twist_deg):
    T2b = _cam2_board()
    P2 = transform_points(T2b, BOARD)
    n2 = -T2b[:3, 2]
    # true relative rotation: about an axis ⟂ the normal (what two normals can see) ...
    axis = np.cross(n2, [0.0, 1.0, 0.0])
    R = R_from_axis_angle(axis, np.radians(25))
    # ... then optionally a twist about the board's normal (what they cannot)
    R = R @ R_from_axis_angle(n2, np.radians(twist_deg))
    T12 = make_T(R, [0.8, 0.02, -0.3])
    P1 = transform_points(invert_T(T12), P2)
    F1, F2 = plane_frame_paper(P1, PS), plane_frame_paper(P2, PS)
    centre = BOARD.mean(0)
    assert np.allclose(F2.O, transform_points(T2b, centre), atol=1e-9)
    assert np.allclose(F2.n, n2, atol=1e-9)
    T_true = invert_T(T12)  # maps camera 2's points into camera 1 (P1 = T_true · P2)
    e_frame = transform_errors(relative_pose_paper_frame(F1, F2), T_true)
    assert e_frame["translation_mm"] < 1e-6 and e_frame["rotation_deg"] < 1e-6
    Tn = relative_pose_paper_normals(F1.n, F1.O, F2.n, F2.O)
    e_norm = transform_errors(Tn, T_true)
    tw = twist_about_deg(Tn, T_true, F1.n)
    print(f"twist {twist_deg}°: normals-only {e_norm['translation_mm']:.3f} mm {e_norm['rotation_deg']:.3f}° "
          f"(about the normal {tw:.3f}°), full frame {e_frame['translation_mm']:.2e} mm "
          f"{e_frame['rotation_deg']:.2e}°")
    if twist_deg == 0:
        assert e_norm["translation_mm"] < 1e-6 and e_norm["rotation_deg"] < 1e-6
    else:
        assert e_norm["rotation_deg"] == pytest.approx(twist_deg, abs=1e-6)
        assert abs(tw) == pytest.approx(twist_deg, abs=1e-6)
        assert e_norm["translation_mm"] > 10  # the twist carries O2 with it


def test_corners_without_depth_name_them():
    from scenes.paper_rig import paper_kinect
    from calib.external_plane import board_points_3d
    k = paper_kinect("K1")
    with pytest.raises(BoardNotFoundError, match="K1"):
        board_points_3d(np.zeros((480, 640), np.uint16), np.full((480, 640), 2047, np.uint16), k, PS, "K1")


# --- rendered pairs of the paper's rig -----------------------------------------------------
def _rendered_errors(a, b, seed, want=2, candidates=6):
    from calib.external_plane import board_points_3d
    from kinectnet.pair_views import pair_board_poses, render_pair
    from scenes.paper_rig import paper_rig
    rig = paper_rig()
    T_true = rig.T_a_b(a, b)
    poses = pair_board_poses(rig, a, b, candidates, seeds.rng(seed))
    dist = [max(np.linalg.norm(transform_points(invert_T(rig.T_world_sensor(s)) @ T, BOARD.mean(0))) for s in (a, b))
            for T in poses]
    renderers, rows, skipped = {}, [], []
    for i in np.argsort(dist):
        f = render_pair(rig, a, b, poses[i], seed=seeds.seed(int(i)), renderers=renderers)
        try:
            P = [board_points_3d(f[s].ir, f[s].raw_depth, rig.kinect(s), PS, s)[0] for s in (a, b)]
        except (BoardNotFoundError, ImageInputError) as e:
            skipped.append(str(e))
            continue
        F1, F2 = (plane_frame_paper(p, PS) for p in P)
        Tn = relative_pose_paper_normals(F1.n, F1.O, F2.n, F2.O)
        Tf = relative_pose_paper_frame(F1, F2)
        rows.append((dist[i], transform_errors(Tn, T_true), twist_about_deg(Tn, T_true, F1.n),
                     transform_errors(Tf, T_true), Tn, Tf))
        if len(rows) == want:
            break
    return rows, skipped


PAIR_MM, PAIR_DEG = 30.0, 1.5   # a loose bound for one board placement, paper's method


@pytest.mark.xfail(strict=True, reason="issue 16 item 4, not yet: on rendered pairs at 2.4-2.9 m, both projectors "
                   "on, the paper's method is 228-1047 mm, 5-19 deg off per placement. Per view with one projector "
                   "the renders are within three real units' spread (board normal from depth 0.85-3.7 deg at "
                   "2-2.5 m on real units, 1.1 deg rendered: docs/fidelity.md, figure (e)); the excess is the "
                   "other projector's, unchecked against real data. Strict: when it starts to pass, remove this "
                   "mark.")
# (K2, K3), the far pair at 3.3 m, is left out: none of its 6 candidate placements gives the board
# with depth in both sensors on these renders, so it skipped after 28 s of failed board searches.
@pytest.mark.parametrize("a,b,seed", [("K1", "K0", 0)])
def test_rendered_pair_errors_are_reported(a, b, seed, capsys):
    rows, skipped = _rendered_errors(a, b, seed)
    with capsys.disabled():
        print(f"\n({a}, {b}): {len(rows)} placements used, {len(skipped)} skipped")
        for s in skipped:
            print("   skipped:", s[:110])
        for d, en, tw, ef, _, _ in rows:
            print(f"   board at {d:.2f} m: normals-only {en['translation_mm']:7.1f} mm {en['rotation_deg']:6.2f}° "
                  f"(about the normal {tw:+6.2f}°) | full frame {ef['translation_mm']:7.1f} mm "
                  f"{ef['rotation_deg']:6.2f}°")
    if not rows:  # the projector-on board at 2.5–3.3 m is often not found at all: report, don't hide it
        pytest.skip(f"({a}, {b}): no placement gave corners with depth in both sensors: {skipped[:3]}")
    for _, en, tw, ef, Tn, Tf in rows:
        for T in (Tn, Tf):
            assert np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-9) and np.linalg.det(T[:3, :3]) > 0
        assert np.isfinite([en["translation_mm"], en["rotation_deg"], tw, ef["translation_mm"],
                            ef["rotation_deg"]]).all()
        assert ef["translation_mm"] <= PAIR_MM and ef["rotation_deg"] <= PAIR_DEG, \
            f"({a}, {b}) full frame {ef['translation_mm']:.1f} mm {ef['rotation_deg']:.2f}°"


# --- the bounded board search ----------------------------------------------------------------
def test_bounded_board_search_finds_what_the_full_search_finds():
    """The paper method's board search in projector-lit IR, bounded (the quad detector left out of
    the whole-image search, where it cannot succeed; the bright regions searched smallest first)
    and as it was, on two rendered placements of the pair (K0, K1), the demo's first pair: the
    K0 view of the fifth has no findable board, and both views of the eleventh have the board
    behind the floor's bright strip, the largest blob, which the search as it was searched first.
    The same corners, bit for bit, and None both. Fixed seeds, not :mod:`tests.seeds`: the test
    needs views of these kinds, not noise (``bench/bench_board_search.py`` compares the two on
    every image of the demo)."""
    from calib.external_plane import find_projector_lit_corners
    from kinectnet.network import PLACEMENT_TILT_DEG
    from kinectnet.pair_views import pair_board_poses, render_pair
    from scenes.paper_rig import paper_rig
    rig = paper_rig()
    poses = pair_board_poses(rig, "K0", "K1", 11, np.random.default_rng(0), tilt_deg=PLACEMENT_TILT_DEG)
    found = {}
    for i, sensors in ((4, ("K0",)), (10, ("K0", "K1"))):
        frames = render_pair(rig, "K0", "K1", poses[i], seed=i)
        for s in sensors:
            bounded = find_projector_lit_corners(frames[s].ir, PS)
            full = find_projector_lit_corners(frames[s].ir, PS, bounded=False)
            found[(i, s)] = full is not None
            assert (bounded is None) == (full is None), (i, s)
            if full is not None:
                assert bounded.dtype == full.dtype and np.array_equal(bounded, full), (i, s)
    # views of each kind, or the test checks less than it says
    assert found == {(4, "K0"): False, (10, "K0"): True, (10, "K1"): True}


def test_bright_region_search_stops_where_the_board_was_located():
    """The bright-region search leaves out a region that does not hold the board's place once an
    earlier region gave the board's whole grid, too noisy to keep (``stop_where_located``): the
    K1 view of the demo's first pair's second placement, where the board's blob gives such grids
    at every scale and the floor's strip, the largest region, used to be searched after it. All
    find nothing; without the bound the strip is searched (its upscaled crops are the largest
    images the search sees), with it not, and nothing the bound searches is new. The whole
    image's search refuses such a grid too (``find_board_corners``' ``refused``): handed on, it
    leaves out the small region searched before the board's as well, and still searches the
    board's."""
    import cv2
    import calib.external_plane as ep
    from calib.corners import find_board_corners
    from kinectnet.network import PLACEMENT_TILT_DEG
    from kinectnet.pair_views import pair_board_poses, render_pair
    from scenes.paper_rig import paper_rig
    rig = paper_rig()
    poses = pair_board_poses(rig, "K0", "K1", 2, np.random.default_rng(0), tilt_deg=PLACEMENT_TILT_DEG)
    g = cv2.medianBlur(ep.ir_to_u8(render_pair(rig, "K0", "K1", poses[1], seed=1)["K1"].ir), 3)
    whole = []
    assert find_board_corners(g, PS, quads=False, refused=whole) is None and len(whole) == 1
    searched = {}
    for stop in (False, True, "whole"):
        sizes = []

        def sb(img, *args, _sb=cv2.findChessboardCornersSB, _sizes=sizes, **kw):
            _sizes.append(img.shape)
            return _sb(img, *args, **kw)
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(cv2, "findChessboardCornersSB", sb)
            assert ep._find_corners_in_bright_region(g, PS, stop_where_located=bool(stop),
                                                     located_grids=whole if stop == "whole" else ()) is None, stop
        searched[stop] = set(sizes)
    left_out = searched[False] - searched[True]
    assert searched[True] < searched[False]
    assert max(searched[False], key=lambda s: s[0] * s[1]) in left_out
    board = max(searched[True], key=lambda s: s[0] * s[1])       # the board's region, upscaled 4 ×
    assert board in searched["whole"] and searched["whole"] < searched[True]
