"""Joint calibration of a network of Kinects from a still board seen by several at once.

The exact method of this project (not the paper's): a bundle adjustment on the checkerboard's
corner reprojection residuals. Unknowns are every sensor's pose ``T_ref_sensor`` (the reference
sensor is fixed at the identity: that is the gauge) and every board placement's pose
``T_ref_board``; the data are the board's inner corners found in any of the sensors' cameras,
each through that camera's calibrated intrinsics and, for the colour camera, the sensor's
``T_rgb_ir``. Solving two sensors at a time gives a pair's relative pose; solving all at once is
the network's joint solve, which uses every pair that saw a board together and closes the loops
of the overlap graph.

Why corners and not depth: at the 2–3.3 m where neighbouring Kinects overlap, one depth value
is ±15–25 mm (quantisation z²/8fb) and biased by a few mm, while a corner in the colour image —
which the projectors' dots do not reach — is ±0.12 px, i.e. ±0.6 mm across the line of sight.
Two sensors look at the board from directions 20–65° apart, so each one's precise lateral
measurement pins the other's weak one (the distance along its line of sight): the relative pose
comes out far better than either sensor's depth would give it.

Uncertainty: the covariance of the estimate is ``σ² (JᵀJ)⁻¹`` at the solution, with σ the
corner noise estimated from the residuals (``RSS / (m − n)``, per camera kind), so it scales
with what the images actually gave. It is expressed as a perturbation of each pose about its
estimate: ``R = Exp(δr) R̂`` (δr a rotation vector in the reference frame, radians) and
``t = t̂ + δt`` (metres, reference frame), the order (δr, δt). It is conditional on the
intrinsics and ``T_rgb_ir`` unless the cameras' intrinsics are refined under their calibrated
σ (``intrinsics_sigma``): then their uncertainty is in it too (priors weighted so that the
corner noise's scale does not rescale them). ``T_rgb_ir``'s is not.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy.sparse import bsr_matrix, coo_matrix
from scipy.special import erf
from scipy.stats import chi2

from calib.camera import CameraModel
from calib.errors import ModelError, NetworkGraphError, PoseNotFoundError
from calib.extrinsics_rgb_ir import rotation_mean
from calib.kinect import KinectModel
from calib.transforms import R_from_rotvec, invert_T, make_T, rotation_angle_deg, rotvec_from_R

__all__ = ["CAMERAS", "TWO_SIGMA_CHI2_6", "BoardObservation", "NetworkSolution", "NetworkGraphError", "overlap_edges",
           "connected_components", "check_connected", "mean_pose", "solve_board_network", "pose_error_vector",
           "mahalanobis2"]

#: χ² (6 degrees of freedom) at the probability of ±2σ in one dimension (95.45 %): a pose's true
#: error is "within its reported 2σ" when eᵀΣ⁻¹e is below this (≈ 12.85).
TWO_SIGMA_CHI2_6 = float(chi2.ppf(erf(2.0 / np.sqrt(2.0)), 6))

#: The cameras of a Kinect a board can be seen in.
CAMERAS = ("rgb", "ir")


@dataclass(frozen=True)
class BoardObservation:
    """The board's inner corners as one camera of one sensor saw them at one placement.

    Parameters
    ----------
    sensor : str
    placement : str
        Names the board placement (the board stood still while every sensor that saw it looked).
    camera : str
        ``"rgb"`` or ``"ir"``: which of the sensor's cameras the corners are in.
    corners_px : (N, 2) float
        Inner corners in OpenCV's order for the board's pattern size, distorted pixels.
    """

    sensor: str
    placement: str
    camera: str
    corners_px: np.ndarray

    def __post_init__(self):
        if self.camera not in CAMERAS:
            raise ModelError(f"sensor {self.sensor}, placement {self.placement}: camera must be one of "
                                 f"{CAMERAS}, found {self.camera!r}")
        c = np.asarray(self.corners_px, dtype=np.float64).reshape(-1, 2)
        object.__setattr__(self, "corners_px", c)


@dataclass
class NetworkSolution:
    """Result of :func:`solve_board_network`.

    Attributes
    ----------
    reference : str
    T_ref_sensor : dict name → (4, 4)
        Each sensor's IR frame in the reference sensor's IR frame (m).
    covariance : dict name → (6, 6)
        Covariance of (δr [rad], δt [m]) of each pose (see the module's docstring); zero for the
        reference.
    T_ref_board : dict placement → (4, 4)
    sigma_px : dict camera → float
        Corner noise estimated from the residuals (px), per camera kind used.
    rms_px : dict (sensor, placement, camera) → float
        RMS reprojection residual of each observation (px).
    n_residuals, n_parameters : int
    initial_T_ref_sensor : dict name → (4, 4)
        The start of the solve (chained per-view PnP poses), for reports.
    cameras, camera_sigma : dict (sensor, camera) → CameraModel, (4,) px
        The refined cameras (with ``intrinsics_sigma``) and the 1σ of their fx, fy, cx, cy.
    """

    reference: str
    T_ref_sensor: dict[str, np.ndarray]
    covariance: dict[str, np.ndarray]
    T_ref_board: dict[str, np.ndarray]
    sigma_px: dict[str, float]
    rms_px: dict[tuple[str, str, str], float]
    n_residuals: int
    n_parameters: int
    initial_T_ref_sensor: dict[str, np.ndarray] = field(default_factory=dict)
    cameras: dict[tuple[str, str], CameraModel] = field(default_factory=dict)
    camera_sigma: dict[tuple[str, str], np.ndarray] = field(default_factory=dict)

    def sigma(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """1σ per axis of a sensor's pose: (rotation (3,) degrees, translation (3,) mm), in the
        reference frame's axes."""
        d = np.sqrt(np.clip(np.diag(self.covariance[name]), 0, None))
        return np.degrees(d[:3]), 1000.0 * d[3:]

    def T_a_b(self, a: str, b: str) -> np.ndarray:
        """Maps points in sensor b's IR frame into sensor a's."""
        return invert_T(self.T_ref_sensor[a]) @ self.T_ref_sensor[b]


# --- the graph ---------------------------------------------------------------------------
def overlap_edges(observations) -> dict[tuple[str, str], list[str]]:
    """Pairs of sensors (sorted names) → the placements both saw, from the observations."""
    seen: dict[str, set[str]] = {}
    for o in observations:
        seen.setdefault(o.placement, set()).add(o.sensor)
    edges: dict[tuple[str, str], list[str]] = {}
    for p, sensors in seen.items():
        s = sorted(sensors)
        for i in range(len(s)):
            for j in range(i + 1, len(s)):
                edges.setdefault((s[i], s[j]), []).append(p)
    return edges


def connected_components(nodes, edges) -> list[list[str]]:
    """Connected components (lists of names, in the order of ``nodes``) of an undirected graph."""
    nodes = list(nodes)
    adj = {n: set() for n in nodes}
    for a, b in edges:
        adj.setdefault(a, set()).add(b)
        adj.setdefault(b, set()).add(a)
    seen, comps = set(), []
    for n in nodes:
        if n in seen:
            continue
        comp, queue = [], deque([n])
        seen.add(n)
        while queue:
            m = queue.popleft()
            comp.append(m)
            for k in sorted(adj[m]):
                if k not in seen:
                    seen.add(k)
                    queue.append(k)
        comps.append([x for x in nodes if x in comp])
    return comps


def check_connected(nodes, edges) -> None:
    """Raise :class:`NetworkGraphError` listing the components if the graph is not connected."""
    comps = connected_components(nodes, edges)
    if len(comps) > 1:
        desc = "; ".join("[" + ", ".join(c) + "]" for c in comps)
        raise NetworkGraphError(f"the overlap graph is disconnected: {len(comps)} components {desc}; no board "
                                f"placement was seen by sensors of two different components, so their "
                                f"relative pose is unknown — place the board where they overlap")


# --- per-view start ----------------------------------------------------------------------
def _camera(kinect: KinectModel, camera: str):
    return kinect.rgb if camera == "rgb" else kinect.ir


def _T_cam_ir(kinect: KinectModel, camera: str) -> np.ndarray:
    return kinect.T_rgb_ir if camera == "rgb" else np.eye(4)


def _pnp_T_ir_board(kinect: KinectModel, obs: BoardObservation, object_points: np.ndarray) -> np.ndarray:
    cam = _camera(kinect, obs.camera)
    ok, rvec, tvec = cv2.solvePnP(object_points, obs.corners_px, cam.K, cam.dist, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        raise PoseNotFoundError(f"sensor {obs.sensor}, placement {obs.placement} ({obs.camera}): the board's "
                             f"pose could not be found from its {len(obs.corners_px)} corners (PnP failed)")
    T_cam_board = make_T(R_from_rotvec(rvec.ravel()), tvec.ravel())
    return invert_T(_T_cam_ir(kinect, obs.camera)) @ T_cam_board


def mean_pose(Ts: list[np.ndarray]) -> np.ndarray:
    """A robust mean of poses (M, 4, 4): the rotations' geodesic mean, the translations' median."""
    Ts = np.asarray(Ts)
    return make_T(rotation_mean(Ts[:, :3, :3]), np.median(Ts[:, :3, 3], axis=0))


def _flip_transform(object_points: np.ndarray) -> np.ndarray:
    """The board's half turn about its normal through the pattern's centre: the pose a detector
    reports when it numbers the corners from the other end (a board of odd × odd squares looks
    the same both ways round)."""
    c = object_points.mean(0)
    return make_T(np.diag([-1.0, -1.0, 1.0]), [2 * c[0], 2 * c[1], 0.0])


def _closest(T_ref: np.ndarray, candidates) -> int:
    return int(np.argmin([rotation_angle_deg(T_ref, T) for T in candidates]))


def _initial_poses(kinects, observations, object_points, reference, sensors):
    """Chain per-view PnP poses outward from the reference: boards seen by placed sensors,
    then sensors that saw placed boards (each a robust mean over what it saw).

    Corner numbering is made consistent on the way: where a sensor numbered a board's corners
    from the other end than the sensors already placed did, that observation's corners are
    reversed. Returns the poses and the (possibly reversed) observations."""
    F = _flip_transform(object_points)
    per = {}
    for o in observations:
        per.setdefault((o.sensor, o.placement), []).append(_pnp_T_ir_board(kinects[o.sensor], o, object_points))
    T_s_board = {k: mean_pose(v) for k, v in per.items()}
    flipped: set[tuple[str, str]] = set()
    placements = sorted({p for _, p in T_s_board})
    T_sensor = {reference: np.eye(4)}
    T_board: dict[str, np.ndarray] = {}

    while True:
        grew = False
        for p in placements:
            if p in T_board:
                continue
            seen = [s for (s, q) in T_s_board if q == p and s in T_sensor]
            if not seen:
                continue
            # a board not yet placed has no flipped observation: its first viewer's numbering is the anchor
            anchor = T_sensor[seen[0]] @ T_s_board[(seen[0], p)]
            est = []
            for s in seen:
                cands = [T_sensor[s] @ T_s_board[(s, p)], T_sensor[s] @ T_s_board[(s, p)] @ F]
                k = _closest(anchor, cands)
                if k:
                    flipped.add((s, p))
                est.append(cands[k])
            T_board[p], grew = mean_pose(est), True
        for s in sensors:
            if s in T_sensor:
                continue
            seen = [q for (r, q) in T_s_board if r == s and q in T_board]
            if not seen:
                continue
            # Both numberings of the first board are tried as the anchor: with two or more boards
            # the right one is the one they agree with; with one, the sensor whose y axis (image
            # down) is nearer the reference's (mounted the same way up) is taken.
            best = None
            for flip0 in (False, True):
                anchor = T_board[seen[0]] @ invert_T(T_s_board[(s, seen[0])] @ (F if flip0 else np.eye(4)))
                est, flips, spread = [], set(), 0.0
                for q in seen:
                    cands = [T_board[q] @ invert_T(T_s_board[(s, q)]), T_board[q] @ invert_T(T_s_board[(s, q)] @ F)]
                    k = _closest(anchor, cands)
                    spread += rotation_angle_deg(anchor, cands[k])
                    if k:
                        flips.add((s, q))
                    est.append(cands[k])
                score = (round(spread / 10.0), -float(anchor[:3, 1] @ np.array([0.0, 1.0, 0.0])))
                if best is None or score < best[0]:
                    best = (score, est, flips)
            _, est, flips = best
            flipped |= flips
            T_sensor[s], grew = mean_pose(est), True
        if not grew:
            break
    out = [BoardObservation(o.sensor, o.placement, o.camera, o.corners_px[::-1].copy())
           if (o.sensor, o.placement) in flipped else o for o in observations]
    return T_sensor, T_board, out


# --- the normal equations, sparse --------------------------------------------------------
def _board_blocks(H, boards: slice) -> np.ndarray:
    """The board poses' diagonal 6 × 6 blocks of H (B, 6, 6): a board pose's parameters couple
    with no other board's, so that part of H is block diagonal."""
    Hbb = H[boards, boards].tocoo()
    if np.any(Hbb.row // 6 != Hbb.col // 6):
        raise ModelError("the board poses' part of the normal matrix is not block diagonal: two board "
                         "placements share a residual")
    blocks = np.zeros(((boards.stop - boards.start) // 6, 6, 6))
    np.add.at(blocks, (Hbb.row // 6, Hbb.row % 6, Hbb.col % 6), Hbb.data)
    return blocks


def _schur(H, boards: slice, damping: np.ndarray | None = None):
    """The normal matrix H (n, n, sparse) split at the board poses' parameters (slice ``boards``
    of 6·B) and their part eliminated.

    Returns the other parameters' indices ``c`` (n_c,), the Schur complement
    ``S = H_cc − H_cb H_bb⁻¹ H_bc`` (n_c, n_c, dense), ``H_cb`` (n_c, 6B, sparse) and ``H_bb⁻¹``
    (6B, 6B, sparse block diagonal). ``damping`` (n,), added to H's diagonal first."""
    n = H.shape[0]
    c = np.r_[0:boards.start, boards.stop:n]
    blocks = _board_blocks(H, boards)
    H_cc = H[c][:, c].toarray()
    if damping is not None:
        db = damping[boards].reshape(-1, 6)
        blocks[:, np.arange(6), np.arange(6)] += db
        H_cc[np.diag_indices_from(H_cc)] += damping[c]
    B_inv = bsr_matrix((np.linalg.inv(blocks), np.arange(len(blocks)), np.arange(len(blocks) + 1)),
                       shape=(boards.stop - boards.start,) * 2).tocsr()
    H_cb = H[c][:, boards]
    S = H_cc - (H_cb @ B_inv @ H_cb.T).toarray()
    return c, S, H_cb, B_inv


def _damped_step(H, g: np.ndarray, lam: float, boards: slice) -> np.ndarray:
    """The Levenberg–Marquardt step ``−(H + λ·diag(diag H + 10⁻¹²))⁻¹ g`` (n,) for the sparse
    normal matrix H (n, n) and gradient g (n,): the board poses (slice ``boards``) eliminated
    by their 6 × 6 blocks, the sensors' and intrinsics' reduced system (a few hundred unknowns
    for tens of sensors) solved dense, the boards' steps back-substituted."""
    c, S, H_cb, B_inv = _schur(H, boards, lam * (H.diagonal() + 1e-12))
    g_b = g[boards]
    x = np.empty_like(g)
    x[c] = np.linalg.solve(S, g[c] - H_cb @ (B_inv @ g_b)) if len(c) else np.zeros(0)
    x[boards] = B_inv @ (g_b - H_cb.T @ x[c])
    return -x


def _inverse_blocks(H, boards: slice) -> tuple[np.ndarray, np.ndarray]:
    """H⁻¹'s rows and columns of every parameter but the board poses' (the sensors' poses and
    the refined intrinsics), without inverting H: that part of H⁻¹ is the inverse of the Schur
    complement over the board poses (taken as a pseudo-inverse, as the whole H's was before).

    Returns ``at`` (n,), each parameter's row in the result (−1 for the boards'), and the
    (n_c, n_c) block."""
    c, S, _, _ = _schur(H, boards)
    at = np.full(H.shape[0], -1)
    at[c] = np.arange(len(c))
    return at, np.linalg.pinv(S) if len(c) else np.zeros((0, 0))


def dense_step(H, g: np.ndarray, lam: float, boards: slice) -> np.ndarray:
    """:func:`_damped_step` as the solve took it before its normal equations stayed sparse: H made
    dense and solved whole. The reference the sparse step is checked against
    (tests/calib/test_board_network.py) and timed against (bench/bench_scale.py)."""
    H = H.toarray()
    return -np.linalg.solve(H + lam * np.diag(np.diag(H) + 1e-12), g)


def dense_inverse_blocks(H, boards: slice) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_inverse_blocks` as before: the same rows and columns, from the pseudo-inverse of the
    whole dense H (the reference, as :func:`dense_step`)."""
    n = H.shape[0]
    c = np.r_[0:boards.start, boards.stop:n]
    at = np.full(n, -1)
    at[c] = np.arange(len(c))
    return at, np.linalg.pinv(H.toarray())[np.ix_(c, c)]


# --- the solve ---------------------------------------------------------------------------
def _apply(T0: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The pose T0 perturbed by x = (δr, δt): R = Exp(δr)·R0, t = t0 + δt."""
    return make_T(R_from_rotvec(x[:3]) @ T0[:3, :3], T0[:3, 3] + x[3:])


def solve_board_network(kinects: dict[str, KinectModel], observations, object_points: np.ndarray,
                        reference: str, sigma_prior_px: dict[str, float] | None = None,
                        intrinsics_sigma: dict | None = None, max_iterations: int = 100) -> NetworkSolution:
    """Bundle adjustment of sensor and board poses on corner reprojection residuals.

    Parameters
    ----------
    kinects : dict name → KinectModel
        Every sensor to place (intrinsics and T_rgb_ir fixed). Observations of other sensors
        are an error.
    observations : iterable of BoardObservation
    object_points : (N, 3)
        The board's inner corners in its frame (m), in the observations' corner order.
    reference : str
        The sensor whose IR frame is the result's frame.
    sigma_prior_px : dict camera → float, optional
        Relative weights of the camera kinds (default rgb 0.15, ir 1.0 px: the IR image is
        lit by the projectors' dots); the covariance's scale comes from the residuals.
    intrinsics_sigma : dict (sensor, camera) → (σ_fx, σ_fy, σ_cx, σ_cy) px, optional
        Refine those cameras' focal lengths and principal point too, each held to its internal
        calibration by a prior of that σ: the poses' covariance then carries the internal
        calibration's uncertainty (a focal length off by δf/f scales every distance the
        camera measures by as much), and the network's data may improve them. The distortion
        and T_rgb_ir stay fixed.

    Raises
    ------
    NetworkGraphError
        If the placements do not connect every sensor to the reference (lists the components),
        or a sensor has no observation.
    """
    observations = list(observations)
    sensors = list(kinects)
    if reference not in kinects:
        raise NetworkGraphError(f"reference sensor {reference!r} is not one of {sensors}")
    unknown = sorted({o.sensor for o in observations} - set(sensors))
    if unknown:
        raise NetworkGraphError(f"observations of sensors {unknown}, which are not in the network {sensors}")
    P = np.asarray(object_points, dtype=np.float64).reshape(-1, 3)
    for o in observations:
        if len(o.corners_px) != len(P):
            raise ModelError(f"sensor {o.sensor}, placement {o.placement} ({o.camera}): expected "
                                 f"{len(P)} corners, found {len(o.corners_px)}")
    check_connected(sensors, overlap_edges(observations))
    T_sensor0, T_board0, observations = _initial_poses(kinects, observations, P, reference, sensors)
    placements = sorted(T_board0)
    observations = [o for o in observations if o.placement in T_board0]
    free = [s for s in sensors if s != reference]
    s_idx = {s: i for i, s in enumerate(free)}
    b_idx = {p: len(free) + i for i, p in enumerate(placements)}
    boards = slice(6 * len(free), 6 * (len(free) + len(placements)))    # the board poses' parameters
    n_par = 6 * (len(free) + len(placements))
    prior = {"rgb": 0.15, "ir": 1.0, **(sigma_prior_px or {})}
    groups = sorted({(o.sensor, o.camera) for o in observations})
    cams0 = {g: _camera(kinects[g[0]], g[1]) for g in groups}
    isig = {g: np.asarray(v, dtype=np.float64) for g, v in (intrinsics_sigma or {}).items() if g in cams0}
    for g, v in isig.items():
        if v.shape != (4,) or not np.all(np.isfinite(v)) or np.any(v <= 0):
            raise ModelError(f"sensor {g[0]} {g[1]}: intrinsics σ must be 4 positive numbers (fx, fy, cx, cy "
                                 f"px), found {v.tolist()}")
    refined = sorted(isig)
    i_idx = {g: n_par + 4 * i for i, g in enumerate(refined)}
    n_pose = n_par
    n_par += 4 * len(refined)
    n = len(P)
    Ph = np.c_[P, np.ones(n)]
    o_sensor = np.array([sensors.index(o.sensor) for o in observations])
    o_board = np.array([placements.index(o.placement) for o in observations])
    o_group = np.array([groups.index((o.sensor, o.camera)) for o in observations])
    T_cam_ir = np.stack([_T_cam_ir(kinects[g[0]], g[1]) for g in groups])
    weights = np.array([prior[o.camera] for o in observations])
    measured = np.stack([o.corners_px for o in observations])

    def project(Ts, Tb, cams):
        """Corners through every observation's camera: uv (K, N, 2), the points in the
        reference frame (K, N, 3) and in the cameras' frames (K, N, 3)."""
        inv = np.stack([invert_T(Ts[s]) for s in sensors])
        boards = np.stack([Tb[p] for p in placements])
        X_ref = np.einsum("kij,nj->kni", boards[o_board][:, :3, :], Ph)
        T = T_cam_ir[o_group] @ inv[o_sensor]                          # camera ← reference
        X_cam = np.einsum("kij,knj->kni", T[:, :3, :3], X_ref) + T[:, None, :3, 3]
        uv = np.empty(X_cam.shape[:2] + (2,))
        for g, cam in enumerate(groups):
            sel = o_group == g
            uv[sel] = cams[cam].project(X_cam[sel].reshape(-1, 3)).reshape(-1, n, 2)
        return uv, X_ref, X_cam

    def jacobian(Ts, Tb, cams, uv, X_ref, X_cam, s2):
        """d(residuals)/d(perturbations) as a sparse matrix, weighted: the poses' chain
        analytically, the lens's d(uv)/dX by central differences in the camera frame, the
        intrinsics' (u = fx·x_d + cx) analytically; then the priors' rows."""
        A = np.empty(X_cam.shape[:2] + (2, 3))
        for g, cam in enumerate(groups):
            sel = o_group == g
            X = X_cam[sel].reshape(-1, 3)
            h = 1e-6 * np.maximum(np.abs(X[:, 2:3]), 1e-3)
            cols = []
            for j in range(3):
                e = np.zeros(3)
                e[j] = 1.0
                cols.append((cams[cam].project(X + h * e) - cams[cam].project(X - h * e)) / (2 * h))
            A[sel] = np.stack(cols, -1).reshape(-1, n, 2, 3)
        R_cam_ref = T_cam_ir[o_group][:, :3, :3] @ np.stack([Ts[s][:3, :3].T for s in sensors])[o_sensor]
        M = np.einsum("knij,kjl->knil", A, R_cam_ref) / weights[:, None, None, None]   # d(uv)/dX_ref
        q = X_ref - np.stack([Tb[p][:3, 3] for p in placements])[o_board][:, None, :]    # R_b·P
        v = X_ref - np.stack([Ts[s][:3, 3] for s in sensors])[o_sensor][:, None, :]      # X_ref − t_s
        d_board = np.concatenate([-np.cross(M, q[:, :, None, :]), M], -1)                # (K, N, 2, 6)
        d_sensor = np.concatenate([np.cross(M, v[:, :, None, :]), -M], -1)
        rows = np.arange(2 * n * len(observations)).reshape(len(observations), n, 2)
        r_idx, c_idx, vals = [], [], []
        for k, o in enumerate(observations):
            rk = np.repeat(rows[k].reshape(-1, 1), 6, 1)
            cb = 6 * b_idx[o.placement] + np.arange(6)
            r_idx.append(rk.ravel()), c_idx.append(np.tile(cb, 2 * n)), vals.append(d_board[k].reshape(-1))
            if o.sensor != reference:
                cs = 6 * s_idx[o.sensor] + np.arange(6)
                r_idx.append(rk.ravel()), c_idx.append(np.tile(cs, 2 * n)), vals.append(d_sensor[k].reshape(-1))
            g = (o.sensor, o.camera)
            if g in i_idx:
                c = cams[g]
                ru, rv = rows[k][:, 0], rows[k][:, 1]
                j0 = i_idx[g]
                w = weights[k]
                r_idx += [ru, rv, ru, rv]
                c_idx += [np.full(n, j0), np.full(n, j0 + 1), np.full(n, j0 + 2), np.full(n, j0 + 3)]
                vals += [(uv[k, :, 0] - c.cx) / c.fx / w, (uv[k, :, 1] - c.cy) / c.fy / w,
                         np.full(n, 1.0 / w), np.full(n, 1.0 / w)]
        m = rows.size
        for j, g in enumerate(refined):
            r_idx.append(m + 4 * j + np.arange(4))
            c_idx.append(i_idx[g] + np.arange(4))
            vals.append(np.sqrt(s2) / isig[g])
        return coo_matrix((np.concatenate(vals), (np.concatenate(r_idx), np.concatenate(c_idx))),
                          shape=(m + 4 * len(refined), n_par)).tocsr()

    def residual(uv, cams, s2):
        r = np.nan_to_num(((uv - measured) / weights[:, None, None]).ravel(), nan=1e3)
        if not refined:
            return r
        # Priors weighted by √s2: the corners' weights are relative, s2 their scale, so the
        # cost Σ r_c² + s2·Σ r_p² is s2 times the properly weighted one.
        pr = [(np.array([cams[g].fx, cams[g].fy, cams[g].cx, cams[g].cy])
               - np.array([cams0[g].fx, cams0[g].fy, cams0[g].cx, cams0[g].cy])) / isig[g] for g in refined]
        return np.r_[r, np.sqrt(s2) * np.concatenate(pr)]

    def update(Ts, Tb, cams, x):
        Ts = {s: (T if s == reference else _apply(T, x[6 * s_idx[s]:6 * s_idx[s] + 6])) for s, T in Ts.items()}
        Tb = {p: _apply(T, x[6 * b_idx[p]:6 * b_idx[p] + 6]) for p, T in Tb.items()}
        cams = dict(cams)
        for g in refined:
            d = x[i_idx[g]:i_idx[g] + 4]
            c = cams[g]
            cams[g] = CameraModel(c.width, c.height, c.fx + d[0], c.fy + d[1], c.cx + d[2], c.cy + d[3], c.dist)
        return Ts, Tb, cams

    def corner_s2(r):
        m = 2 * n * len(observations)
        return float(r[:m] @ r[:m]) / max(m - n_pose, 1)

    # Levenberg–Marquardt on the normal equations; every step re-centres the perturbations on
    # the current estimate, so the final Jacobian (and the covariance) is about the solution.
    # The normal equations stay sparse: each board pose couples only with the sensors that saw
    # it, so they are solved by the Schur complement over the board poses (_damped_step).
    # With priors, two passes: the second with the corner noise the first measured.
    Ts, Tb, cams = dict(T_sensor0), dict(T_board0), dict(cams0)
    s2 = 1.0
    for _ in range(2 if refined else 1):
        uv, X_ref, X_cam = project(Ts, Tb, cams)
        r = residual(uv, cams, s2)
        cost, lam = float(r @ r), 1e-3
        for _ in range(max_iterations):
            J = jacobian(Ts, Tb, cams, uv, X_ref, X_cam, s2)
            H = (J.T @ J).tocsr()
            g = J.T @ r
            improved = False
            while lam < 1e12:
                step = _damped_step(H, g, lam, boards)
                Ts_new, Tb_new, cams_new = update(Ts, Tb, cams, step)
                uv_new, Xr_new, Xc_new = project(Ts_new, Tb_new, cams_new)
                r_new = residual(uv_new, cams_new, s2)
                cost_new = float(r_new @ r_new)
                if cost_new < cost:
                    improved = True
                    break
                lam *= 10.0
            if not improved:
                break
            done = cost - cost_new < 1e-12 * cost or np.abs(step).max() < 1e-12
            Ts, Tb, cams, uv, X_ref, X_cam, r, cost = Ts_new, Tb_new, cams_new, uv_new, Xr_new, Xc_new, r_new, cost_new
            lam = max(lam / 10.0, 1e-9)
            if done:
                break
        s2 = corner_s2(r)  # variance factor: the corner weights' scale from the data
    r = residual(uv, cams, s2)
    J = jacobian(Ts, Tb, cams, uv, X_ref, X_cam, s2)
    at, H_inv = _inverse_blocks((J.T @ J).tocsr(), boards)   # (H⁻¹)'s sensor and intrinsics rows and columns
    cov_all = s2 * H_inv
    raw = (uv - measured)
    rms = {(o.sensor, o.placement, o.camera): float(np.sqrt(np.nanmean((raw[k] ** 2).sum(-1))))
           for k, o in enumerate(observations)}
    sigma_px = {cam: float(prior[cam] * np.sqrt(s2)) for cam in sorted({o.camera for o in observations})}
    cov = {reference: np.zeros((6, 6))}
    for s in free:
        i = at[6 * s_idx[s]]
        cov[s] = cov_all[i:i + 6, i:i + 6]
    cam_sigma = {g: np.sqrt(np.clip(np.diag(cov_all)[at[i_idx[g]]:at[i_idx[g]] + 4], 0, None)) for g in refined}
    return NetworkSolution(reference, Ts, cov, Tb, sigma_px, rms, len(r), n_par, T_sensor0,
                           {g: cams[g] for g in refined}, cam_sigma)


# --- judging against truth -----------------------------------------------------------------
def pose_error_vector(T_est: np.ndarray, T_true: np.ndarray) -> np.ndarray:
    """(δr [rad], δt [m]) with T_est = (Exp(δr)·R_true, t_true + δt): the error in the
    perturbation the covariance is expressed in."""
    dr = rotvec_from_R(T_est[:3, :3] @ T_true[:3, :3].T)
    return np.r_[dr, T_est[:3, 3] - T_true[:3, 3]]


def mahalanobis2(error6: np.ndarray, cov6: np.ndarray) -> float:
    """eᵀ Σ⁻¹ e of a 6-vector pose error under its covariance (χ² with 6 degrees of freedom
    when the covariance is honest)."""
    return float(error6 @ np.linalg.solve(cov6, error6))
