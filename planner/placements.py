"""Where to hold the board for each calibrated pair: 8–16 recommended placements per pair, chosen
so that the pair's relative pose is well conditioned.

A placement is the board's centre (x, y and height above the floor, world m), its **yaw** (the
heading of the printed side's normal seen from above, in the layout file's convention: 0° faces
+y, 90° faces −x, counter-clockwise) and its **tilt** (how far the printed side looks up from the
horizontal, degrees; negative: down). The sheet's edges stay level (no roll about its normal), as a
person holds it. :meth:`BoardPlacement.T_world_board` gives the board's world pose in the frame
the renderer and :mod:`planner.overlap` use (z away from the printed side, x horizontal).

How they are chosen (:func:`recommend_placements`):

1. **Candidates**: the pair's board positions (:func:`planner.overlap.board_positions`: a grid of
   centres at a person's heights, where the upright board facing half-way between the two is seen
   whole by both), each turned by yaw offsets and tilts (:data:`YAW_OFFSETS_DEG`,
   :data:`TILTS_DEG`), kept where the board's squares are at least :data:`MIN_SQUARE_PX` in both
   colour images (what the corner finder needs); every candidate kept passes
   :class:`planner.overlap.SheetChecks` for both sensors — the calibration's own definition of
   "the pair sees the board" — first within the planning margins (:data:`PLAN_RANGE_M`,
   :data:`PLAN_MAX_ANGLE_DEG`, :data:`PLAN_MARGIN_PX`: a placement held a few cm or degrees off
   still passes), the overlap's own limits where too few pass those.
2. **Information**: each candidate's Fisher information from its board's inner corners projected
   into both colour cameras (the exact method's bundle adjustment observes those; pinhole
   Jacobians, isotropic corner noise :data:`CORNER_SIGMA_PX`) on the pair's relative pose and,
   as nuisance parameters, both colour cameras' intrinsics (fx, fy, cx, cy; a prior of
   :data:`INTRINSICS_SIGMA_PX` each, what an internal calibration leaves), the board's own pose
   marginalised out (Schur complement): 14×14 blocks, additive over placements. The pose's own
   6×6 information is what is left once the intrinsics are marginalised too
   (:func:`pose_information`). Without the intrinsics a set of boards all square on to the
   cameras looks as good as a turned one; with them it cannot tell a focal length from a
   distance, which is why tilts pay (what the renders show: the paper rig's (K1, K2) came 4.0 mm
   off from 8 mostly upright placements picked without them, 2.4 mm from 8 random tilted ones,
   seed 0 of bench/bench_placements.py).
3. **Pick**: greedy **D-optimal** — each step adds the candidate that most increases the log
   det of the pose's information, among those at least ``min_separation_m`` from every one
   already chosen (halved when none is left) and of the tilt used least so far (round the
   :data:`TILTS_DEG`). D-optimality is the usual design criterion for pose estimation and the one
   that needs no weights: the determinant is invariant (up to a constant) to the units and the
   frame of the pose's rotation and translation, so no mm-against-degrees trade-off is made up;
   log det is submodular, so the greedy pick is within (1 − 1/e) of the best set. A greedy
   max-spread pick would spread the boards but not ask which spread tells the pose; D-optimal
   alone piles them where the board is nearest both — the separation and the tilt rotation spread
   them over the overlap, which also guards against what the model leaves out (lens distortion,
   corners found a little off at a slant).
4. **Count**: greedily up to the top of ``count_range`` (16), then the fewest (at least its
   bottom, 8) whose predicted 1σ, translation and rotation, is within :data:`RETURNS` of the
   top's: more placements would improve it by less. Fewer only where the pair has fewer
   candidates. The predicted 1σ (:func:`predicted_sigma`) is the model's, not a promise:
   bench/bench_placements.py compares it with calibrations of renders.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from calib.rig import Rig
from calib.transforms import make_T
from planner.errors import LayoutError, PlacementsFileError
from planner.overlap import (BOARD_HEIGHTS_M, BOARD_MARGIN_PX, BOARD_MAX_ANGLE_DEG, BOARD_RANGE_M, SheetChecks,
                             board_positions)
from scenes.targets import PAPER_BOARD, Checkerboard
from calib.tables import Table

__all__ = ["YAW_OFFSETS_DEG", "TILTS_DEG", "MIN_SQUARE_PX", "square_size_px", "PLAN_RANGE_M", "PLAN_MAX_ANGLE_DEG",
           "PLAN_MARGIN_PX", "CORNER_SIGMA_PX", "PAIR_BOUND_MM", "PAIR_BOUND_DEG", "RETURNS", "COUNT_RANGE",
           "MIN_SEPARATION_M", "BoardPlacement", "PlacementsFileError", "placement_failures",
           "placement_information", "pose_information", "INTRINSICS_SIGMA_PX", "recommend_placements",
           "predicted_sigma", "placements_summary", "read_placements", "placements_file", "check_placements_for_rig",
           "format_placement", "format_placements", "facing_from_yaw_tilt", "T_world_board_from"]

#: Yaw offsets (degrees) from the heading half-way between the pair, and tilts (degrees), tried
#: at every candidate centre: tilt is what makes the board's orientation, and so the pair's
#: rotation, observable at 2–3 m (docs/network-calibration.md).
YAW_OFFSETS_DEG = (-30.0, -15.0, 0.0, 15.0, 30.0)
TILTS_DEG = (-30.0, -15.0, 0.0, 15.0, 30.0)
#: Planning margins inside the overlap's limits (:mod:`planner.overlap`): corners 0.8–3.3 m along
#: each optical axis (not 0.7–3.5), at most 50° oblique (not 60°), 20 px inside the image (not 12):
#: a board held 10 cm or 5° off the recommendation still passes.
PLAN_RANGE_M = (0.8, 3.3)
PLAN_MAX_ANGLE_DEG = 50.0
PLAN_MARGIN_PX = 20.0
#: The board's squares, foreshortened, at least this many pixels on a side in both colour images:
#: on the paper rig's renders OpenCV missed the board on 6 of 64 planned placements, all of them
#: with squares of 4.1–5.0 px (a slanted board at 2.9–3.3 m), and found it on every one from 5.5 px.
MIN_SQUARE_PX = 5.5
#: Corner noise (px, 1σ) the predicted spread assumes: the colour corners' residual noise the
#: network calibration reports on the paper rig's renders (≈ 0.05–0.1 px), rounded up.
CORNER_SIGMA_PX = 0.1
#: The colour cameras' intrinsics (fx, fy, cx, cy) are nuisance parameters with this prior (px,
#: 1σ each; the order of what an internal calibration reports): a set of boards all square on to
#: the cameras cannot tell a focal length from a distance, so tilts and turns pay.
INTRINSICS_SIGMA_PX = 1.0
#: Issue 4's per-pair bound on the exact method (docs/network-calibration.md, tests/kinectnet/
#: test_network.py: "issue 4 asked for 3 mm and 0.1°").
PAIR_BOUND_MM, PAIR_BOUND_DEG = 3.0, 0.1
#: The count is the smallest whose predicted 1σ is within this share of the largest count's:
#: placements beyond it would improve it by less.
RETURNS = 0.15
COUNT_RANGE = (8, 16)
#: Chosen placements' centres at least this far apart (m), halved when no candidate is left.
MIN_SEPARATION_M = 0.3


@dataclass(frozen=True)
class BoardPlacement:
    """One recommended board placement for a pair.

    Attributes
    ----------
    pair : (str, str)
        The calibrated pair (parent, child in the calibration tree).
    centre_m : (float, float, float)
        The sheet's centre in the world (m): x, y and its height above the floor.
    yaw_deg : float
        Heading of the printed side's normal seen from above (degrees; 0 faces +y, 90 faces −x).
    tilt_deg : float
        Elevation of the printed side's normal (degrees; positive: the face looks up).
    """

    pair: tuple
    centre_m: tuple
    yaw_deg: float
    tilt_deg: float

    @property
    def facing_world(self) -> np.ndarray:
        """(3,) unit normal of the printed side (toward the cameras), world frame."""
        return facing_from_yaw_tilt(self.yaw_deg, self.tilt_deg)

    def T_world_board(self, board: Checkerboard = PAPER_BOARD) -> np.ndarray:
        """(4, 4) float64 world pose of ``board`` (its frame: z away from the printed side, x
        horizontal, y = z × x, as :func:`planner.overlap.board_positions` and the renders have it)."""
        return T_world_board_from(np.asarray(self.centre_m, dtype=np.float64), self.facing_world, board)

    def as_dict(self) -> dict:
        """The placement as ``plan.json`` holds it (units in the keys; mm and 0.1° rounding)."""
        x, y, z = (round(float(v), 3) for v in self.centre_m)
        return {"x_m": x, "y_m": y, "height_m": z, "yaw_deg": round(float(self.yaw_deg), 1),
                "tilt_deg": round(float(self.tilt_deg), 1)}


def facing_from_yaw_tilt(yaw_deg, tilt_deg) -> np.ndarray:
    """(..., 3) unit normals from headings ``yaw_deg`` and elevations ``tilt_deg`` (degrees, the
    :class:`BoardPlacement` convention)."""
    y, t = np.radians(np.asarray(yaw_deg, dtype=np.float64)), np.radians(np.asarray(tilt_deg, dtype=np.float64))
    return np.stack([-np.sin(y) * np.cos(t), np.cos(y) * np.cos(t), np.sin(t)], -1)


def _board_axes(facing: np.ndarray):
    """Board x, y, z axes (..., 3) for printed-side normals ``facing`` (..., 3): z = −facing, x
    horizontal (as planner.overlap), y = z × x."""
    z = -np.asarray(facing, dtype=np.float64)
    x = np.cross(np.array([0.0, 0.0, -1.0]), z)
    n = np.linalg.norm(x, axis=-1, keepdims=True)
    x = np.where(n > 1e-6, x / np.maximum(n, 1e-12), np.array([1.0, 0.0, 0.0]))
    return x, np.cross(z, x), z


def T_world_board_from(centre_m: np.ndarray, facing: np.ndarray, board: Checkerboard = PAPER_BOARD) -> np.ndarray:
    """(4, 4) world pose of ``board`` with its sheet centred at ``centre_m`` (3,) m, the printed side
    facing ``facing`` (3,) (unit, world)."""
    x, y, z = _board_axes(facing)
    R = np.stack([x, y, z], 1)
    return make_T(R, np.asarray(centre_m, dtype=np.float64) - R @ board.center_m)


def _corners_world(centres: np.ndarray, facing: np.ndarray, local: np.ndarray) -> np.ndarray:
    """(M, K, 3) world points of board-frame offsets ``local`` (K, 3; from the sheet's centre) for M
    centres (M, 3) and normals (M, 3)."""
    x, y, z = _board_axes(facing)
    return (centres[:, None, :] + local[None, :, 0:1] * x[:, None, :] + local[None, :, 1:2] * y[:, None, :]
            + local[None, :, 2:3] * z[:, None, :])


def _checks(rig: Rig, pair, range_m, max_angle_deg, margin_px) -> SheetChecks:
    return SheetChecks([(s, rig.kinect(s).ir, rig.T_world_sensor(s)) for s in pair], range_m, margin_px,
                       max_angle_deg)


def placement_failures(rig: Rig, placements, board: Checkerboard = PAPER_BOARD, range_m=BOARD_RANGE_M,
                       max_angle_deg: float = BOARD_MAX_ANGLE_DEG, margin_px: float = BOARD_MARGIN_PX) -> list[str]:
    """Why each placement is not seen whole by both sensors of its pair (the overlap's checks,
    :class:`planner.overlap.SheetChecks`); "" where it is.

    Parameters
    ----------
    rig : Rig
    placements : sequence of BoardPlacement
    board : Checkerboard
    range_m, max_angle_deg, margin_px
        The limits; default the overlap's own.

    Returns
    -------
    list of str
        One per placement, in order.
    """
    placements = list(placements)
    out = [""] * len(placements)
    outline = board.sheet_outline() - board.center_m
    by_pair: dict = {}
    for i, p in enumerate(placements):
        by_pair.setdefault(tuple(p.pair), []).append(i)
    for pair, idx in by_pair.items():          # one set of checks per pair, its placements at once
        c = np.array([placements[i].centre_m for i in idx], dtype=np.float64)
        f = np.array([placements[i].facing_world for i in idx])
        why = _checks(rig, pair, range_m, max_angle_deg, margin_px).failures(_corners_world(c, f, outline), c, f)
        for i, w in zip(idx, why):
            out[i] = str(w)
    return out


def _T_world_rgb(rig: Rig, sensor: str) -> np.ndarray:
    """(4, 4) world pose of ``sensor``'s colour camera (the camera the exact method's corners are in)."""
    return rig.T_world_sensor(sensor) @ rig.kinect(sensor).T_ir_rgb


def _inner_corners_world(centres_m, facing, board: Checkerboard) -> np.ndarray:
    """(M, K, 3) world points of ``board``'s inner corners for M centres (M, 3) m and printed-side
    normals (M, 3)."""
    return _corners_world(np.asarray(centres_m, dtype=np.float64).reshape(-1, 3),
                          np.asarray(facing, dtype=np.float64).reshape(-1, 3), board.corners() - board.center_m)


def _camera_jacobian(K: np.ndarray, T_world_cam: np.ndarray, X: np.ndarray):
    """Pinhole Jacobians of M boards' points X (M, K, 3, world) seen by a camera (3×3 ``K``) at
    ``T_world_cam``: (M, K, 2, 6) on a left perturbation of the board's world pose (δr, δt:
    X → X + δr × X + δt) and (M, K, 2, 4) on the camera's (fx, fy, cx, cy)."""
    R, t = T_world_cam[:3, :3], T_world_cam[:3, 3]
    p = (X - t) @ R                                     # camera frame: R^T (X − t)
    z = p[..., 2]
    fx, fy = K[0, 0], K[1, 1]
    J = np.zeros(p.shape[:-1] + (2, 3))
    J[..., 0, 0] = fx / z
    J[..., 0, 2] = -fx * p[..., 0] / z ** 2
    J[..., 1, 1] = fy / z
    J[..., 1, 2] = -fy * p[..., 1] / z ** 2
    # dp = R^T (−[X]× δr + δt)
    Xx = np.zeros(X.shape + (3,))
    Xx[..., 0, 1], Xx[..., 0, 2] = -X[..., 2], X[..., 1]
    Xx[..., 1, 0], Xx[..., 1, 2] = X[..., 2], -X[..., 0]
    Xx[..., 2, 0], Xx[..., 2, 1] = -X[..., 1], X[..., 0]
    D = np.concatenate([-Xx, np.broadcast_to(np.eye(3), Xx.shape)], -1)   # (M, K, 3, 6)
    JD = np.einsum("mkab,bc,mkcd->mkad", J, R.T, D)                       # (M, K, 2, 6)
    JK = np.zeros(p.shape[:-1] + (2, 4))
    JK[..., 0, 0] = p[..., 0] / z
    JK[..., 1, 1] = p[..., 1] / z
    JK[..., 0, 2] = 1.0
    JK[..., 1, 3] = 1.0
    return JD, JK


#: The parameters of :func:`placement_information`'s blocks: the relative pose (6), then each
#: colour camera's (fx, fy, cx, cy), the pair's first sensor's then its second's.
INFO_SIZE = 14


def placement_information(rig: Rig, pair, centres_m: np.ndarray, facing: np.ndarray,
                          board: Checkerboard = PAPER_BOARD, sigma_px: float = CORNER_SIGMA_PX) -> np.ndarray:
    """Each placement's Fisher information on the pair's relative pose and the two colour cameras'
    intrinsics, its board's own pose marginalised out (module docstring, 2).

    Parameters
    ----------
    rig : Rig
    pair : (str, str)
    centres_m : (M, 3) float64
        Sheet centres (world m).
    facing : (M, 3) float64
        Printed-side unit normals (world).
    board : Checkerboard
    sigma_px : float
        Corner noise (px, 1σ).

    Returns
    -------
    (M, 14, 14) float64
        Information on (δr rad, δt m: a left perturbation, world frame, of the second sensor's pose
        relative to the first's; then fx, fy, cx, cy px of the first's colour camera, then of the
        second's); symmetric, positive semi-definite, additive over placements.
    """
    X = _inner_corners_world(centres_m, facing, board)
    m, k = X.shape[:2]
    J = np.zeros((m, 2 * k, 2, 6 + INFO_SIZE))                     # board (6) | pose (6) | Ka (4) | Kb (4)
    for i, s in enumerate(pair):
        JD, JK = _camera_jacobian(rig.kinect(s).rgb.K, _T_world_rgb(rig, s), X)
        rows = slice(i * k, (i + 1) * k)
        J[:, rows, :, :6] = JD
        if i == 1:
            J[:, rows, :, 6:12] = -JD                              # moving the second camera = the board back
        J[:, rows, :, 12 + 4 * i:16 + 4 * i] = JK
    J = J.reshape(m, 4 * k, 6 + INFO_SIZE)
    H = np.einsum("mki,mkj->mij", J, J) / sigma_px ** 2
    Hbb, Hbr, Hrr = H[:, :6, :6], H[:, :6, 6:], H[:, 6:, 6:]
    M = Hrr - np.einsum("mji,mjk->mik", Hbr, np.linalg.solve(Hbb + 1e-12 * np.eye(6), Hbr))
    return 0.5 * (M + np.transpose(M, (0, 2, 1)))


def _prior(intrinsics_sigma_px: float) -> np.ndarray:
    """(14, 14) the intrinsics' prior information (:data:`INTRINSICS_SIGMA_PX` on each)."""
    P = np.zeros((INFO_SIZE, INFO_SIZE))
    P[6:, 6:] = np.eye(8) / float(intrinsics_sigma_px) ** 2
    return P


def pose_information(info: np.ndarray, intrinsics_sigma_px: float = None) -> np.ndarray:
    """(..., 6, 6) information on the relative pose alone from (..., 14, 14) summed placement
    information (:func:`placement_information`), the intrinsics marginalised under their prior
    (``intrinsics_sigma_px``, default :data:`INTRINSICS_SIGMA_PX`, on each of fx, fy, cx, cy)."""
    T = np.asarray(info) + _prior(INTRINSICS_SIGMA_PX if intrinsics_sigma_px is None else intrinsics_sigma_px)
    A, B, C = T[..., :6, :6], T[..., :6, 6:], T[..., 6:, 6:]
    return A - B @ np.linalg.solve(C, np.swapaxes(B, -1, -2))


def square_size_px(rig: Rig, pair, centres_m: np.ndarray, facing: np.ndarray,
                   board: Checkerboard = PAPER_BOARD) -> np.ndarray:
    """(M,) the smallest side (px) of the board's squares, foreshortened, in either sensor's colour
    image (the distance between neighbouring inner corners), for M placements (centres (M, 3) m,
    printed-side normals (M, 3))."""
    X = _inner_corners_world(centres_m, facing, board)
    nx, ny = board.pattern_size
    out = np.full(len(X), np.inf)
    for s in pair:
        T = _T_world_rgb(rig, s)
        pc = (X - T[:3, 3]) @ T[:3, :3]
        with np.errstate(invalid="ignore"):
            uv = rig.kinect(s).rgb.project(pc).reshape(len(X), ny, nx, 2)
        d = np.minimum(np.linalg.norm(np.diff(uv, axis=1), axis=3).min((1, 2)),
                       np.linalg.norm(np.diff(uv, axis=2), axis=3).min((1, 2)))
        out = np.fmin(out, np.where(np.isfinite(d), d, 0.0))
    return out


def _sigma(info: np.ndarray) -> tuple[float, float]:
    """Predicted 1σ (mm, degrees: the norms of the translation and rotation parts) from a 6×6
    information on (δr, δt); inf where it is singular."""
    try:
        C = np.linalg.inv(info)
    except np.linalg.LinAlgError:
        return float("inf"), float("inf")
    d = np.clip(np.diag(C), 0, None)
    return float(1e3 * np.sqrt(d[3:].sum())), float(np.degrees(np.sqrt(d[:3].sum())))


@dataclass(frozen=True)
class _Candidates:
    centres: np.ndarray      # (M, 3)
    yaw_deg: np.ndarray      # (M,)
    tilt_deg: np.ndarray     # (M,)
    facing: np.ndarray       # (M, 3)


#: The candidates' limits, in the order tried (:func:`_candidates`): the planning margins, then the
#: overlap's own (no margin) where too few pass those.
_LIMITS = ((PLAN_RANGE_M, PLAN_MAX_ANGLE_DEG, PLAN_MARGIN_PX), (BOARD_RANGE_M, BOARD_MAX_ANGLE_DEG, BOARD_MARGIN_PX))


def _candidates(rig: Rig, pair, board: Checkerboard, heights_m, want: int) -> _Candidates:
    """The pair's candidates (module docstring, 1): those within the planning margins, or, where
    fewer than ``want`` pass them (a narrow overlap), within the overlap's own limits."""
    a, b = pair
    bp = board_positions(rig, a, b, board=board, heights_m=heights_m)
    c = np.asarray(bp.centres, dtype=np.float64).reshape(-1, 3)
    if not len(c):
        return _Candidates(c, np.zeros(0), np.zeros(0), np.zeros((0, 3)))
    ua = rig.T_world_sensor(a)[:3, 3] - c
    ub = rig.T_world_sensor(b)[:3, 3] - c
    half = ua / np.linalg.norm(ua, axis=1, keepdims=True) + ub / np.linalg.norm(ub, axis=1, keepdims=True)
    base_yaw = np.degrees(np.arctan2(-half[:, 0], half[:, 1]))
    dy, tt = np.meshgrid(np.asarray(YAW_OFFSETS_DEG), np.asarray(TILTS_DEG), indexing="ij")
    yaw = (base_yaw[:, None] + dy.ravel()[None]).ravel()
    tilt = np.broadcast_to(tt.ravel()[None], (len(c), tt.size)).ravel()
    cc = np.repeat(c, tt.size, axis=0)
    f = facing_from_yaw_tilt(yaw, tilt)
    corners = _corners_world(cc, f, board.sheet_outline() - board.center_m)
    for limits in _LIMITS:
        ok = _checks(rig, pair, *limits).codes(corners, cc, f) == 0
        if ok.any():
            idx = np.flatnonzero(ok)
            ok[idx] = square_size_px(rig, pair, cc[idx], f[idx], board) >= MIN_SQUARE_PX
        if ok.sum() >= want:
            break
    yaw = (yaw + 180.0) % 360.0 - 180.0
    return _Candidates(cc[ok], yaw[ok], tilt[ok], f[ok])


def recommend_placements(rig: Rig, pair, board: Checkerboard = PAPER_BOARD, count: int | None = None,
                         count_range=COUNT_RANGE, min_separation_m: float = MIN_SEPARATION_M,
                         sigma_px: float = CORNER_SIGMA_PX, heights_m=BOARD_HEIGHTS_M) -> list[BoardPlacement]:
    """Recommended board placements for ``pair``: spread over its overlap, turned and tilted, picked
    greedily for the D-optimal information on the pair's relative pose (module docstring).

    Parameters
    ----------
    rig : Rig
        The layout (sensor world poses, their Kinect models).
    pair : (str, str)
        The two sensors (the calibration tree's parent, child).
    board : Checkerboard
        The calibration board.
    count : int, optional
        Exactly this many (fewer only where the pair has fewer candidates); default: chosen in
        ``count_range`` (module docstring, 4).
    count_range : (int, int)
        The fewest and the most placements when ``count`` is not given.
    min_separation_m : float
        Chosen centres at least this far apart (m), halved while no candidate is left.
    sigma_px : float
        Corner noise (px, 1σ) of the information and the predicted spread.
    heights_m : sequence of float
        Heights of the candidates' centres above the floor (m).

    Returns
    -------
    list of BoardPlacement
        In the order picked (the most informative first): a capture that stops early has the best
        of them. Empty when the board fits nowhere for the pair.

    Raises
    ------
    LayoutError
        A pair of one sensor, or a count out of range.
    ModelError
        A sensor not in the rig (``calib.rig.Rig.sensor``).
    """
    a, b = (str(s) for s in pair)
    if a == b:
        raise LayoutError(f"pair ({a}, {b}): expected two different sensors")
    for s in (a, b):
        rig.sensor(s)
    lo, hi = (int(v) for v in count_range)
    if not 1 <= lo <= hi or (count is not None and count < 1):
        raise LayoutError(f"pair ({a}, {b}): expected 1 ≤ count, and 1 ≤ low ≤ high for the count range; found "
                          f"count {count}, range {tuple(count_range)}")
    want = count if count is not None else hi
    cand = _candidates(rig, (a, b), board, heights_m, want)
    if not len(cand.centres):
        return []
    info = placement_information(rig, (a, b), cand.centres, cand.facing, board, sigma_px)
    # the pose's information, the intrinsics marginalised: log det of the Schur complement
    # = log det(total) − log det(its intrinsics block); a tiny ridge keeps the first picks finite
    ridge = 1e-9 * np.trace(info[:, :6, :6].mean(0)) / 6
    total = _prior(INTRINSICS_SIGMA_PX) + ridge * np.diag([1.0] * 6 + [0.0] * 8)
    chosen: list[int] = []
    free = np.ones(len(info), bool)
    sep = float(min_separation_m)
    # each candidate's tilt (an index into the tilts), and how often each tilt is chosen so far
    _, tilt_of = np.unique(np.round(cand.tilt_deg, 6), return_inverse=True)
    used = np.zeros(tilt_of.max() + 1, int)
    sigmas = []
    while len(chosen) < want and free.any():
        ok = free.copy()
        if chosen and sep > 0:
            d = np.linalg.norm(cand.centres[:, None, :] - cand.centres[chosen][None], axis=2).min(1)
            ok &= d >= sep
        if not ok.any():
            sep = sep / 2 if sep > 0.01 else 0.0
            continue
        # varied tilts: among the tilts still open, the least used so far
        ok &= used[tilt_of] == used[tilt_of[ok]].min()
        idx = np.flatnonzero(ok)
        trial = total[None] + info[idx]
        logdet = np.linalg.slogdet(trial)[1] - np.linalg.slogdet(trial[:, 6:, 6:])[1]
        best = int(idx[np.argmax(logdet)])
        chosen.append(best)
        used[tilt_of[best]] += 1
        free[best] = False
        total = total + info[best]
        if count is None:           # for the count (module docstring, 4)
            sigmas.append(_sigma(pose_information(total - _prior(INTRINSICS_SIGMA_PX))))
    if count is None and len(chosen) > lo:
        # diminishing returns: the fewest whose predicted 1σ is within RETURNS of the most's
        mm_hi, deg_hi = sigmas[-1]
        n = next(n for n in range(lo, len(chosen) + 1)
                 if sigmas[n - 1][0] <= (1 + RETURNS) * mm_hi and sigmas[n - 1][1] <= (1 + RETURNS) * deg_hi)
        chosen = chosen[:n]
    return [BoardPlacement((a, b), tuple(float(v) for v in cand.centres[i]), float(cand.yaw_deg[i]),
                           float(cand.tilt_deg[i])) for i in chosen]


def predicted_sigma(rig: Rig, placements, board: Checkerboard = PAPER_BOARD,
                    sigma_px: float = CORNER_SIGMA_PX) -> tuple[float, float]:
    """Predicted 1σ (mm, degrees) of a pair's relative pose from ``placements`` (all of one pair)
    at corner noise ``sigma_px``: the norms of its translation and rotation parts."""
    placements = list(placements)
    if not placements:
        return float("inf"), float("inf")
    c = np.array([p.centre_m for p in placements], dtype=np.float64)
    f = np.array([p.facing_world for p in placements])
    return _sigma(pose_information(placement_information(rig, placements[0].pair, c, f, board, sigma_px).sum(0)))


def format_placement(p: BoardPlacement) -> str:
    """One placement in words for the technician: "hold the board at x=… y=… height … yaw … tilt …"."""
    x, y, z = p.centre_m
    tilt = round(p.tilt_deg)
    how = "upright" if tilt == 0 else f"tilted {abs(tilt):.0f}° face {'up' if tilt > 0 else 'down'}"
    return f"hold the board at x={x:.2f} m y={y:.2f} m, its centre {z:.2f} m high, facing yaw {p.yaw_deg:.0f}°, {how}"


def placements_summary(placements_by_pair: dict, rig: Rig | None = None, board: Checkerboard = PAPER_BOARD) -> list:
    """``plan.json``'s ``board_placements``: per pair its placements (units in the keys) and, with
    ``rig``, their predicted 1σ at :data:`CORNER_SIGMA_PX`."""
    out = []
    for pair, pls in placements_by_pair.items():
        d = {"pair": list(pair), "placements": [p.as_dict() for p in pls]}
        if rig is not None and pls:
            mm, deg = predicted_sigma(rig, pls, board)
            d["predicted_sigma_mm"], d["predicted_sigma_deg"] = round(mm, 4), round(deg, 5)
        out.append(d)
    return out


_KEYS = ("x_m", "y_m", "height_m", "yaw_deg", "tilt_deg")


def placements_file(path) -> Path:
    """The plan file ``path`` names: itself, or ``plan.json`` in it when it is a folder."""
    p = Path(path)
    return p / "plan.json" if p.is_dir() else p


def read_placements(path) -> dict:
    """The board placements of a plan: ``plan.json`` (or the plan folder holding it), its
    ``analysis.board_placements``.

    Returns
    -------
    dict (str, str) → list of BoardPlacement
        Per pair, in the plan's order.

    Raises
    ------
    PlacementsFileError
        Unreadable file, no ``board_placements``, or a malformed entry (names the file and the key,
        e.g. ``board_placements[1].placements[3].tilt_deg``).
    """
    p = placements_file(path)
    try:
        data = json.loads(p.read_text())
    except FileNotFoundError:
        raise PlacementsFileError(f"{p}: no such file; expected a plan.json (or the plan folder holding it) that "
                                  f"kinectnet plan wrote") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise PlacementsFileError(f"{p}: not a readable JSON file ({e})") from None
    root = data.get("analysis", data) if isinstance(data, dict) else None
    if not isinstance(root, dict) or "board_placements" not in root:
        raise PlacementsFileError(f"{p}: no 'analysis.board_placements' key; expected the plan.json of `kinectnet "
                                  f"plan` (it recommends where to hold the board per calibrated pair)")
    entries = root["board_placements"]
    if not isinstance(entries, list) or not entries:
        raise PlacementsFileError(f"{p}: board_placements: expected a non-empty list of pairs, found {entries!r:.60}")
    out: dict = {}
    for i, e in enumerate(entries):
        key = f"board_placements[{i}]"
        if not isinstance(e, dict):
            raise PlacementsFileError(f"{p}: {key}: expected a mapping with 'pair' and 'placements', found {e!r:.60}")
        pair = e.get("pair")
        if not (isinstance(pair, list) and len(pair) == 2 and all(isinstance(s, str) and s for s in pair)
                and pair[0] != pair[1]):
            raise PlacementsFileError(f"{p}: {key}.pair: expected two different sensor names, found {pair!r:.60}")
        pls = e.get("placements")
        if not isinstance(pls, list) or not pls:
            raise PlacementsFileError(f"{p}: {key}.placements: expected a non-empty list of placements, found "
                                      f"{pls!r:.60}")
        if tuple(pair) in out or tuple(pair[::-1]) in out:
            raise PlacementsFileError(f"{p}: {key}.pair: the pair ({pair[0]}, {pair[1]}) is given twice")
        got = []
        for j, q in enumerate(pls):
            k = f"{key}.placements[{j}]"
            if not isinstance(q, dict):
                raise PlacementsFileError(f"{p}: {k}: expected a mapping of {', '.join(_KEYS)}, found {q!r:.60}")
            unknown = sorted(set(q) - set(_KEYS))
            if unknown:
                raise PlacementsFileError(f"{p}: {k}.{unknown[0]}: unknown key; expected {', '.join(_KEYS)}")
            vals = []
            for name in _KEYS:
                v = q.get(name)
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
                    raise PlacementsFileError(f"{p}: {k}.{name}: expected a finite number"
                                              f"{' (m)' if name.endswith('_m') else ' (degrees)'}, found {v!r:.40}")
                vals.append(float(v))
            x, y, h, yaw, tilt = vals
            if not 0 < h < 3.0:
                raise PlacementsFileError(f"{p}: {k}.height_m: expected the board centre's height above the floor "
                                          f"in metres (0–3 m), found {h:g}")
            if not -90.0 < tilt < 90.0:
                raise PlacementsFileError(f"{p}: {k}.tilt_deg: expected an elevation between −90° and 90°, found "
                                          f"{tilt:g}")
            got.append(BoardPlacement((pair[0], pair[1]), (x, y, h), yaw, tilt))
        out[(pair[0], pair[1])] = got
    return out


def check_placements_for_rig(placements_by_pair: dict, rig: Rig, source, board: Checkerboard = PAPER_BOARD) -> None:
    """Refuse placements that are not this rig's: a pair naming a sensor the rig lacks, or a
    placement that fails the overlap's checks for its pair on this rig (a plan of another layout).

    Raises
    ------
    PlacementsFileError
        Names ``source`` (the file), the key and what failed.
    """
    for i, (pair, pls) in enumerate(placements_by_pair.items()):
        missing = [s for s in pair if s not in rig.names]
        if missing:
            raise PlacementsFileError(f"{source}: board_placements[{i}].pair: sensor(s) {missing} are not in the rig "
                                      f"'{rig.name}' (its sensors: {', '.join(rig.names)}); a plan of another layout?")
        for j, why in enumerate(placement_failures(rig, pls, board)):
            if why:
                raise PlacementsFileError(f"{source}: board_placements[{i}].placements[{j}]: pair ({pair[0]}, "
                                          f"{pair[1]}) would not see the board there on the rig '{rig.name}': {why} "
                                          f"(a plan of another layout, or an edited placement?)")


def format_placements(placements_by_pair: dict, rig: Rig | None = None, board: Checkerboard = PAPER_BOARD) -> str:
    """The report's section: per calibrated pair a table of where to hold the board (Markdown)."""
    if not placements_by_pair:
        return ""
    L = ["**Board placements** for the network calibration (`kinectnet capture network --placements plan.json`): "
         "per calibrated pair, hold the board at each row in turn — its centre at x, y (world m) and height above "
         "the floor, the printed side facing yaw (0° faces +y, 90° faces −x) and tilted up (+) or down (−) from "
         "upright, its edges level. Picked for the pair's relative pose (D-optimal on the corners' information, "
         f"spread over the overlap and the tilts; planner/placements.py); the predicted 1σ is the model's, from "
         f"corner noise of {CORNER_SIGMA_PX:g} px and colour intrinsics known to {INTRINSICS_SIGMA_PX:g} px "
         "(docs/planning.md compares it with calibrations of renders).", ""]
    for pair, pls in placements_by_pair.items():
        a, b = pair
        if not pls:
            L += [f"Pair ({a}, {b}): no place where both see the whole board.", ""]
            continue
        how = ""
        if rig is not None:
            mm, deg = predicted_sigma(rig, pls, board)
            how = f"; predicted 1σ {mm:.2f} mm, {deg:.3f}°"
        L += [f"Pair ({a}, {b}): {len(pls)} placements{how}.", ""]
        rows = [[str(i + 1), f"{p.centre_m[0]:.2f} m", f"{p.centre_m[1]:.2f} m", f"{p.centre_m[2]:.2f} m",
                 f"{p.yaw_deg:.0f}°", f"{p.tilt_deg:+.0f}°"] for i, p in enumerate(pls)]
        L += Table("", ["#", "x", "y", "height", "yaw", "tilt"], rows).markdown() + [""]
    return "\n".join(L)
