"""External calibration of two Kinects by the paper's best-fit-plane method (§3.2, Eqs. 9–15, Fig. 4).

The board stands still where both sensors see it, both projectors on. Per sensor:

1. :func:`board_points_3d` — 3×3 median filter on the projector-on IR image, the corners with
   OpenCV, and the 3D position of every corner from the depth image (Eq. 2, then Eqs. 3–5).
2. :func:`odr_plane` — the plane of Eq. 9 fitted by orthogonal distance regression (not the
   ordinary least squares of Eq. 10, which minimises the error in z only).
3. :func:`plane_frame_paper` — the corners projected onto that plane, the centre O as the point
   closest to the lines through opposite corners (Fig. 4a), the normal n = OX × OY.

Between the two sensors:

* :func:`relative_pose_paper_normals` — Eqs. 11–15 exactly: the rotation taking n2 onto n1
  about n1 × n2, then T = O1 − R·O2. Two normals fix only two of the three rotation angles: the
  rotation *about* the normal is left at whatever makes the rotation smallest, so its error is the
  true relative rotation's component about the normal (see :func:`twist_about_deg`).
* :func:`relative_pose_paper_frame` — the completion Fig. 4b implies: the in-plane axes OX, OY
  give a full frame (O, OX, OY, n) of the board in each camera, and the rigid transform between
  the two frames is the relative pose.

Both return ``T_1_2``: the 4×4 transform mapping points in sensor 2's IR frame into sensor 1's.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from calib.camera import CameraModel
from calib.checks import check_image, check_points, check_raw_depth
from calib.corners import QUAD_FLAGS, SB_FLAGS, canonical_order, find_board_corners
from calib.errors import BoardNotFoundError, ImageInputError
from calib.kinect import DepthModel, KinectModel
from calib.transforms import make_T, quaternion_from_R

__all__ = ["Plane", "BoardFrame", "ir_to_u8", "find_projector_lit_corners", "board_points_3d", "corners_3d_from_depth",
           "odr_plane", "plane_frame_paper",
           "R_eq14", "relative_pose_paper_normals", "relative_pose_paper_frame", "twist_about_deg"]


# --- step 1: corners in 3D ------------------------------------------------------------------
def ir_to_u8(ir_image: np.ndarray) -> np.ndarray:
    """An 8-bit image of a (10-bit) IR image: scaled so that the 99.5th percentile is 255.

    The projector's dots are the brightest pixels; a plain min–max stretch would let a few of
    them set the scale and squeeze the board into a few grey levels."""
    img = check_image(np.asarray(ir_image), channels=1, what="a grey IR image")
    if img.dtype == np.uint8:
        return img
    f = img.astype(np.float64)
    hi = np.percentile(f, 99.5) if f.size else 1.0
    hi = hi if hi > 0 else 1.0
    return np.clip(np.rint(f * (255.0 / hi)), 0, 255).astype(np.uint8)


_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-4)


def _stretch(img: np.ndarray, q: float = 99.5) -> np.ndarray:
    f = img.astype(np.float32)
    hi = float(np.percentile(f, q)) or 1.0
    return np.clip(f * (255.0 / hi), 0, 255).astype(np.uint8)


def _find_corners_in_bright_region(g: np.ndarray, pattern_size: tuple[int, int],
                                   max_kink: float = 0.6, smallest_first: bool = True,
                                   stop_where_located: bool = True, located_grids=()) -> np.ndarray | None:
    """Fallback detector for a small board under the projector (not in the paper).

    At 2.5–3 m a 36 mm square is ≈ 7 px in the IR image and the projector's dots break its
    edges up even after the median filter; OpenCV then finds no grid in the whole image. The
    board's white paper is the brightest large region of a projector-on IR image, so: the largest
    bright blobs (Otsu threshold of a heavily smoothed copy) are cropped with a margin, smoothed
    (σ = 1–2 px, which joins the dots), upscaled 3× (also 2×, 4×) and searched with
    ``findChessboardCorners`` (then ``findChessboardCornersSB``); the corners are refined with
    ``cornerSubPix`` there and mapped back. Corners stay noisy (≈ 1 px here), so the grid check
    is looser than :func:`calib.corners.grid_is_regular`'s default.

    The three largest blobs are searched ``smallest_first`` (by the crop's pixels; otherwise
    largest first, as it was): a search costs about its crop's size, and the largest blob is often
    the floor just in front of the sensor — a strip across the image, seconds of failed searches
    before the board's blob is searched at all. Every blob is still searched until one gives a
    board, so the order changes the result only where two blobs each give one (in the demo's 152
    projector-lit images at most one did).

    ``stop_where_located`` (with ``smallest_first``): once a crop has given the pattern's whole
    grid of corners — all of them, in rows and columns, so the board is there — but none regular
    enough, a later crop is searched only if it holds the box of every such grid's corners. There
    is one board (the paper's procedure): a crop that does not hold where its corners are cannot
    show all of them, and a board found there would be a second one. That is the search that
    cannot succeed: the floor's strip below a board whose corners the dots leave too noisy,
    1.4–2.2 s of such an image's 1.8–2.7 s. ``located_grids``: such grids found before this
    search (the whole image's, :func:`calib.corners.find_board_corners`' ``refused``)."""
    from calib.corners import grid_is_regular
    h, w = g.shape
    big = cv2.GaussianBlur(g.astype(np.float32), (0, 0), 4)
    _, th = cv2.threshold(_stretch(big, 100), 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    n, _, st, _ = cv2.connectedComponentsWithStats(th)
    if n < 2:
        return None
    mg = 12
    crops = []
    for j in 1 + np.argsort(-st[1:, cv2.CC_STAT_AREA])[:3]:
        x, y, bw, bh = st[j, :4]
        crops.append((max(x - mg, 0), max(y - mg, 0), min(x + bw + mg, w), min(y + bh + mg, h)))
    if smallest_first:
        crops.sort(key=lambda r: (r[2] - r[0]) * (r[3] - r[1]))   # stable: equal sizes keep the area order
    locating = stop_where_located and smallest_first
    # the whole grids found but not regular: where the board is
    located = [np.asarray(c, dtype=np.float64).reshape(-1, 2) for c in located_grids] if locating else []
    for x0, y0, x1, y1 in crops:
        if located:
            corners = np.concatenate(located)
            if not (np.all(corners >= [x0, y0]) and np.all(corners <= [x1 - 1, y1 - 1])):
                continue
        crop = g[y0:y1, x0:x1].astype(np.float32)
        for sigma in (1.0, 1.5, 2.0):
            sm = _stretch(cv2.GaussianBlur(crop, (0, 0), sigma))
            for f in (3, 2, 4):
                up = cv2.resize(sm, None, fx=f, fy=f, interpolation=cv2.INTER_CUBIC)
                ok, c = cv2.findChessboardCorners(up, pattern_size, flags=QUAD_FLAGS)
                if not ok:
                    ok, c = cv2.findChessboardCornersSB(up, pattern_size, flags=SB_FLAGS)
                if not ok:
                    continue
                c = cv2.cornerSubPix(up, c.astype(np.float32), (2 * f + 1, 2 * f + 1), (-1, -1), _CRITERIA)
                c = (c.reshape(-1, 2).astype(np.float64) + 0.5) / f - 0.5 + [x0, y0]
                if grid_is_regular(c, pattern_size, max_kink=max_kink):
                    return c
                if locating:
                    located.append(c)
    return None


def find_projector_lit_corners(ir_image: np.ndarray, pattern_size: tuple[int, int],
                               bounded: bool = True) -> np.ndarray | None:
    """The board's inner corners (N, 2) px, OpenCV's order, in a projector-lit IR image, or None:
    the search of :func:`board_points_3d` (before the corners are numbered).

    The image is brought to 8 bits (:func:`ir_to_u8`) and median filtered 3×3, then searched
    whole (:func:`calib.corners.find_board_corners`), then in its bright regions
    (:func:`_find_corners_in_bright_region`).

    ``bounded`` (the default) bounds the cost in three ways, none changing what is found on the
    demo's 152 projector-lit images (quick and full settings, every sensor):

    * the quad detector (``findChessboardCorners``, on the image and on it upscaled 2×) is left
      out of the whole-image search, where it cannot succeed: the projector's dots break the
      outline of every square, so that no binarisation of the image holds the board's quads (it
      gave a board in none of the 152, at ≈ 0.35 s each, found or not). The smoothed crops of
      the bright-region search, where the dots are joined, keep it;
    * the bright regions are searched smallest first, so that the floor's strip (seconds of failed
      searches) is searched only when the board's blob gave nothing;
    * a bright region is not searched when the whole image or an earlier region showed where the
      board is (its whole grid, too noisy to keep) and it does not hold that place
      (``stop_where_located``).

    ``bounded=False``: the search as it was (``bench/bench_board_search.py`` and
    ``tests/calib/test_external_plane.py`` check that both find the same corners, bit for bit)."""
    g = cv2.medianBlur(ir_to_u8(ir_image), 3)
    refused = []
    c = find_board_corners(g, pattern_size, quads=not bounded, refused=refused)
    if c is None:
        c = _find_corners_in_bright_region(g, pattern_size, smallest_first=bounded, stop_where_located=bounded,
                                           located_grids=refused)
    return c


def _local_z(z: np.ndarray, uv: np.ndarray, radii: tuple[int, ...], min_pixels: int = 5) -> np.ndarray:
    """z at sub-pixel positions ``uv`` (N, 2): the median of the valid depth pixels of the
    (2r+1)² window around each position (a local plane fit extrapolates badly from the few
    white-quadrant pixels that carry depth; the median is within a quantisation step). r is the
    first of ``radii`` whose window holds ``min_pixels`` valid pixels — the board's black squares
    often return no depth, so at a corner only its white quadrants may carry any. Wrong matches of
    the structured-light decoder (depth far off the board, made worse by the other sensor's
    projector) are rejected first: values further than 3 robust σ (MAD) — at least 0.4 % of z — from
    the window's median. NaN where even the largest window has too few."""
    h, w = z.shape
    out = np.full(len(uv), np.nan)
    for k, (u, v) in enumerate(uv):
        cu, cv_ = int(round(u)), int(round(v))
        for radius in radii:
            u0, u1 = max(cu - radius, 0), min(cu + radius + 1, w)
            v0, v1 = max(cv_ - radius, 0), min(cv_ + radius + 1, h)
            if u0 >= u1 or v0 >= v1:
                break
            win = z[v0:v1, u0:u1]
            vv, uu = np.nonzero(np.isfinite(win) & (win > 0))
            if len(vv) < min_pixels:
                continue
            zs = win[vv, uu]
            med = np.median(zs)
            keep = np.abs(zs - med) <= max(3.0 * 1.4826 * np.median(np.abs(zs - med)), 0.004 * med)
            if keep.sum() < min_pixels:
                continue
            out[k] = np.median(zs[keep])
            break
    return out


def _board_region_points(z: np.ndarray, uv: np.ndarray, camera: CameraModel,
                         margin_px: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The valid depth pixels within ``margin_px`` of the corners' convex hull: their rows,
    columns (K,) and back-projected points (K, 3) in the IR frame (m)."""
    h, w = z.shape
    mask = np.zeros((h, w), np.uint8)
    cv2.fillConvexPoly(mask, cv2.convexHull(np.rint(uv).astype(np.int32)), 1)
    mask = cv2.dilate(mask, np.ones((2 * margin_px + 1, 2 * margin_px + 1), np.uint8)).astype(bool)
    with np.errstate(invalid="ignore"):
        v, u = np.nonzero(mask & np.isfinite(z) & (z > 0))
    P = camera.backproject(np.stack([u, v], 1).astype(np.float64), z[v, u], undistort=True) if len(v) \
        else np.zeros((0, 3))
    return v, u, P


def _z_on_board_plane(z: np.ndarray, uv: np.ndarray, camera: CameraModel, margin_px: int) -> np.ndarray:
    """z (N,) where each corner's ray meets the total-least-squares plane of the valid depth
    pixels within ``margin_px`` of the corners' hull (NaN if fewer than 50 pixels)."""
    _, _, P = _board_region_points(z, uv, camera, margin_px)
    if len(P) < 50:
        return np.full(len(uv), np.nan)
    pl = odr_plane(P)
    rays = camera.backproject(np.asarray(uv, np.float64), np.ones(len(uv)), undistort=True)  # z = 1
    with np.errstate(divide="ignore", invalid="ignore"):
        return (pl.normal @ pl.centroid) / (rays @ pl.normal)


def _gate_wrong_matches(z: np.ndarray, uv: np.ndarray, camera: CameraModel, margin_px: int,
                        iterations: int = 300) -> np.ndarray:
    """z with the depth decoder's wrong matches on the board set to NaN (not in the paper).

    Under two projectors, a third of the board's depth pixels at 2.5 m can be wrong by metres
    (mostly on the black squares, which return little IR), often several in one corner's
    neighbourhood. The pixels within ``margin_px`` of the corners' convex hull are back-projected
    and a plane is found by RANSAC (fixed seed: deterministic; candidate planes passing within
    0.3 m of the camera centre are refused — they would contain whole rays of wrong depths); pixels further than
    max(1 cm, 4·σ_z) from it are dropped. Only a gate: each corner's depth is still its own
    local fit (:func:`_local_z`)."""
    v, u, P = _board_region_points(z, uv, camera, margin_px)
    if len(v) < 3:
        return z
    tol = max(0.01, 4.0 * float(DepthModel.sigma_z_m(np.median(P[:, 2]))))
    rng = np.random.default_rng(0)
    best, best_n = None, -1
    for _ in range(iterations):
        a, b, c = P[rng.choice(len(P), 3, replace=False)]
        n = np.cross(b - a, c - a)
        nn = np.linalg.norm(n)
        if nn < 1e-12 or abs(a @ n) / nn < 0.3:
            continue  # a plane through (near) the camera centre contains whole rays of wrong depths
        inl = np.abs((P - a) @ (n / nn)) < tol
        if inl.sum() > best_n:
            best, best_n = inl, int(inl.sum())
    if best is None:
        return z
    out = z.copy()
    out[v[~best], u[~best]] = np.nan
    return out


def board_points_3d(ir_image: np.ndarray, raw_o: np.ndarray, kinect: KinectModel, pattern_size: tuple[int, int],
                    sensor: str | None = None,
                    depth_radii_px: tuple[int, ...] = (4, 8, 12, 16),
                    max_filled: float = 0.25) -> tuple[np.ndarray, np.ndarray]:
    """The board's inner corners in 3D in the IR camera frame (m), from one projector-on IR image
    and the raw depth image taken with it (paper §3.2, Eqs. 2–5).

    The IR image is brought to 8 bits (:func:`ir_to_u8`) and median filtered 3×3 — the projector's
    dots are salt-and-pepper noise to the corner detector — then the corners are found
    (:func:`find_projector_lit_corners`) and numbered by :func:`calib.corners.canonical_order`.
    The raw depth is aligned with the IR image (Eq. 2), turned into z, and z at each corner's
    sub-pixel position is estimated robustly (median) from the valid depth pixels in a
    (2r + 1)² window, r the first of ``depth_radii_px`` with enough valid pixels (black squares
    often have no depth; wrong matches are gated out first by a RANSAC plane of the board region). Each corner
    is then back-projected along its undistorted ray (Eqs. 3–5). Up to ``max_filled`` of the
    corners (a fraction) with no depth around them take it from the plane of the board's depth
    pixels instead (interpolation, as the paper's §1 allows); more than that is an error.

    Returns
    -------
    points : (N, 3) float64, corners in the IR frame, canonical order (x fastest).
    pixels : (N, 2) float64, their IR pixels.

    Raises
    ------
    BoardNotFoundError : no board in the IR image (names ``sensor``).
    ImageInputError : some corners have no depth around them (names how many and which).
    """
    where = f" of sensor {sensor}" if sensor else ""
    cam = kinect.ir
    ir = np.asarray(ir_image)
    if ir.shape[:2] != (cam.height, cam.width):
        raise ImageInputError(f"IR image{where}: expected ({cam.height}, {cam.width}), found {ir.shape}")
    c = find_projector_lit_corners(ir, pattern_size)
    if c is None:
        raise BoardNotFoundError(f"no {pattern_size[0]}×{pattern_size[1]} board found in the "
                                 f"projector-on IR image{where}")
    uv = canonical_order(c, pattern_size)
    raw_o = check_raw_depth(raw_o, (cam.height, cam.width), where=f"sensor {sensor}" if sensor else "")
    raw = kinect.undo_depth_offset(raw_o)
    z = kinect.depth.z_from_raw(raw)
    return corners_3d_from_depth(z, uv, cam, pattern_size, where, depth_radii_px, max_filled), uv


def corners_3d_from_depth(z: np.ndarray, uv: np.ndarray, camera: CameraModel, pattern_size: tuple[int, int],
                          where: str = "", depth_radii_px: tuple[int, ...] = (4, 8, 12, 16),
                          max_filled: float = 0.25) -> np.ndarray:
    """The board's corners in 3D (the depth step of :func:`board_points_3d`, Eqs. 3–5), from
    their pixels and a depth image on the same camera's grid.

    Wrong matches are gated out by a RANSAC plane of the board region, z at each corner is the
    robust median of the valid pixels around it (the first radius of ``depth_radii_px`` with
    enough), up to ``max_filled`` of the corners without depth take it from the plane of the
    board's depth pixels, and each corner is back-projected along its undistorted ray.
    :mod:`kinectnet.fidelity` runs this same step on real and rendered views of known pose.

    Parameters
    ----------
    z : (H, W) float
        Depth (m) along the camera's optical axis; NaN or ≤ 0 = no data.
    uv : (N, 2) float
        The corners' pixels (canonical order), px.
    camera : CameraModel
        The camera of ``z``'s grid (its distortion undone on back-projection).
    pattern_size : (int, int)
        Inner corners (columns, rows), for the message naming corners without depth.
    where : str
        Appended to "depth image" in messages (e.g. " of sensor K1").

    Returns
    -------
    (N, 3) float64, the corners in the camera frame (m).

    Raises
    ------
    ImageInputError : some corners have no depth around them (names how many and which).
    """
    z = _gate_wrong_matches(z, uv, camera, max(depth_radii_px))
    zc = _local_z(z, uv, depth_radii_px)
    bad = np.flatnonzero(~np.isfinite(zc) | (zc <= 0))
    if 0 < len(bad) <= max_filled * len(uv):
        # The paper's §1: missing depth "can be approximated by filtering or interpolation". A
        # corner with no depth near it (a black square, the other projector's dots) takes the z
        # where its ray meets the plane of the board's (gated) depth pixels.
        zp = _z_on_board_plane(z, uv, camera, max(depth_radii_px))
        zc[bad] = zp[bad]
        bad = np.flatnonzero(~np.isfinite(zc) | (zc <= 0))
    if len(bad):
        nx = pattern_size[0]
        which = ", ".join(f"#{i} (row {i // nx}, col {i % nx})" for i in bad[:12])
        more = f" and {len(bad) - 12} more" if len(bad) > 12 else ""
        raise ImageInputError(f"depth image{where}: {len(bad)} of {len(uv)} board corners have no depth "
                              f"(2047) within {max(depth_radii_px)} px: {which}{more}")
    return camera.backproject(uv, zc, undistort=True)


# --- step 2: the plane of Eq. 9 -------------------------------------------------------------
@dataclass(frozen=True)
class Plane:
    """A plane n·(p − centroid) = 0; ``normal`` is a unit vector pointing toward the camera
    (n·centroid < 0). ``A, B, C`` are Eq. 9's z = A·x + B·y + C of the same plane."""
    normal: np.ndarray
    centroid: np.ndarray
    A: float
    B: float
    C: float
    rms_m: float

    def project(self, points: np.ndarray) -> np.ndarray:
        """Points (N, 3) (m) moved along the normal onto the plane."""
        p = np.asarray(points, dtype=np.float64)
        return p - np.outer((p - self.centroid) @ self.normal, self.normal)


def odr_plane(points: np.ndarray) -> Plane:
    """The plane minimising the sum of squared *orthogonal* distances to ``points`` (N ≥ 3, 3):
    through the centroid, normal = the right singular vector of the centred points with the
    smallest singular value. (Ordinary least squares on Eq. 10 would minimise the z residuals
    only, biased for a tilted board.)"""
    p = check_points(points, what="at least 3 points")
    if len(p) < 3:
        raise ImageInputError(f"expected at least 3 points (N, 3), found shape {p.shape}")
    c = p.mean(axis=0)
    _, s, vt = np.linalg.svd(p - c, full_matrices=False)
    n = vt[-1]
    if n @ c > 0:
        n = -n
    with np.errstate(divide="ignore", invalid="ignore"):
        A, B, C = -n[0] / n[2], -n[1] / n[2], (n @ c) / n[2]
    return Plane(n, c, float(A), float(B), float(C), float(s[-1] / np.sqrt(len(p))))


# --- step 3: centre and axes (Fig. 4a) ------------------------------------------------------
@dataclass(frozen=True)
class BoardFrame:
    """The board's frame in one camera: centre ``O``, unit in-plane axes ``x`` (along the board's
    rows, OX) and ``y`` (perpendicular to x in the plane, along the columns, OY), and the unit
    normal ``n`` toward the camera. ``R`` = [x, y, x × y] is right-handed (x × y = −n: the board's
    z points away from the camera, as OpenCV's board frame does)."""
    O: np.ndarray
    x: np.ndarray
    y: np.ndarray
    n: np.ndarray
    plane: Plane

    @property
    def R(self) -> np.ndarray:
        """(3, 3) rotation whose columns are the frame's x, y and normal (x × y)."""
        return np.stack([self.x, self.y, np.cross(self.x, self.y)], axis=1)


def _closest_point_to_lines(p: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Least-squares point closest to the lines p_k + t·d_k (d unit): Σ (I − d dᵀ)(x − p) = 0."""
    M = np.zeros((3, 3))
    b = np.zeros(3)
    for pk, dk in zip(p, d):
        P = np.eye(3) - np.outer(dk, dk)
        M += P
        b += P @ pk
    return np.linalg.lstsq(M, b, rcond=None)[0]


def _mean_direction(lines: np.ndarray) -> np.ndarray:
    """Mean unit direction of the line fits through each row of ``lines`` (L, M, 3), each
    oriented from its first point to its last."""
    acc = np.zeros(3)
    for pts in lines:
        d = np.linalg.svd(pts - pts.mean(0), full_matrices=False)[2][0]
        if d @ (pts[-1] - pts[0]) < 0:
            d = -d
        acc += d
    return acc / np.linalg.norm(acc)


def plane_frame_paper(points: np.ndarray, pattern_size: tuple[int, int]) -> BoardFrame:
    """The board's centre, in-plane axes and normal from its 3D corners (paper Fig. 4a).

    ``points`` are the corners (N, 3) in canonical order (x fastest, ``pattern_size`` =
    (columns, rows)). They are projected onto the ODR plane (P'). The lines used for the centre
    are those through every pair of point-symmetric corners, (i, j) and (nx−1−i, ny−1−j): the two
    board diagonals, the lines through corners symmetric about the centre along rows and columns,
    and the rest — each passes through the board's centre, and O is the point closest to all of
    them in least squares (for a board with a corner at its centre, that corner is left out).
    X and Y: O plus the mean direction of the line fits through the projected rows (OX, along
    the board's x) and through the projected columns (OY). The normal n = OX × OY / |OX × OY|,
    flipped to point toward the camera; the frame's y axis is OY made perpendicular to OX within
    the plane.
    """
    nx, ny = pattern_size
    p = check_points(points, (nx * ny, 3), what=f"the {nx}×{ny} pattern's corners")
    plane = odr_plane(p)
    g = plane.project(p).reshape(ny, nx, 3)
    starts, dirs = [], []
    for j in range(ny):
        for i in range(nx):
            jj, ii = ny - 1 - j, nx - 1 - i
            if (j, i) >= (jj, ii):
                continue  # each pair once; the centre corner itself (odd × odd) is skipped
            d = g[jj, ii] - g[j, i]
            starts.append(g[j, i])
            dirs.append(d / np.linalg.norm(d))
    O = _closest_point_to_lines(np.array(starts), np.array(dirs))
    O = plane.project(O[None])[0]
    ex = _mean_direction(g)                       # along the rows
    ey = _mean_direction(g.transpose(1, 0, 2))    # along the columns
    OX, OY = ex, ey                               # X = O + ex, Y = O + ey
    n = np.cross(OX, OY)
    n /= np.linalg.norm(n)
    if n @ O > 0:
        n = -n
    x = ex
    y = np.cross(-n, x)                            # in-plane, ⟂ x, on OY's side
    if y @ ey < 0:                                 # left-handed numbering: keep y along OY
        y = -y
    return BoardFrame(O, x, y / np.linalg.norm(y), n, plane)


# --- step 4: the relative pose --------------------------------------------------------------
def R_eq14(q) -> np.ndarray:
    """Eq. 14 exactly as printed, for q = (q0, q1, q2, q3) = (w, x, y, z), normalised.

    Its convention: Eq. 14 is the *transpose* of the usual (active, Hamilton) quaternion matrix
    :func:`calib.transforms.R_from_quaternion` — element (0, 1) is 2q1q2 + 2q0q3 where the active
    matrix has 2q1q2 − 2q0q3. So Eq. 14 rotates a vector by −θ about the axis (the passive, or
    frame, rotation). With the axis V = n1 × n2 of Eq. 12 and θ of Eq. 11, the active rotation
    by +θ about n1 × n2 takes n1 onto n2; Eq. 14 therefore takes **n2 onto n1**: R·n2 = n1, i.e.
    R maps directions of camera 2's frame into camera 1's — R is R_1_2, consistent with
    T = O1 − R·O2 (Eq. 15)."""
    q0, q1, q2, q3 = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * q2 ** 2 - 2 * q3 ** 2, 2 * q1 * q2 + 2 * q0 * q3, 2 * q1 * q3 - 2 * q0 * q2],
        [2 * q1 * q2 - 2 * q0 * q3, 1 - 2 * q1 ** 2 - 2 * q3 ** 2, 2 * q2 * q3 + 2 * q0 * q1],
        [2 * q1 * q3 + 2 * q0 * q2, 2 * q2 * q3 - 2 * q0 * q1, 1 - 2 * q1 ** 2 - 2 * q2 ** 2]])


def relative_pose_paper_normals(n1, O1, n2, O2) -> np.ndarray:
    """T_1_2 from the board's normal and centre in both cameras, Eqs. 11–15 as printed.

    θ = acos(n1·n2) (Eq. 11), axis n1 × n2 normalised (Eq. 12; the paper leaves it unnormalised
    but the quaternion of Eq. 13 needs a unit axis), q = (cos θ/2, V sin θ/2) (Eq. 13), R by
    Eq. 14 (:func:`R_eq14`: R·n2 = n1), T = O1 − R·O2 (Eq. 15).

    Two normals fix two of the three rotation angles only: this is the *smallest* rotation taking
    n2 onto n1, so the relative rotation's component about the normal is set to zero. The result
    is exact only when the true relative rotation has no component about the board's normal; its
    rotation error is that component (:func:`twist_about_deg`), and T inherits it through O2.
    Parallel normals (θ ≈ 0) give R = I."""
    n1 = np.asarray(n1, dtype=np.float64) / np.linalg.norm(n1)
    n2 = np.asarray(n2, dtype=np.float64) / np.linalg.norm(n2)
    theta = float(np.arccos(np.clip(n1 @ n2, -1.0, 1.0)))
    V = np.cross(n1, n2)
    s = np.linalg.norm(V)
    if s < 1e-12:
        R = np.eye(3)
    else:
        V /= s
        R = R_eq14(np.r_[np.cos(theta / 2), V * np.sin(theta / 2)])
    return make_T(R, np.asarray(O1, dtype=np.float64) - R @ np.asarray(O2, dtype=np.float64))


def relative_pose_paper_frame(F1: BoardFrame, F2: BoardFrame) -> np.ndarray:
    """T_1_2 from the board's full frame (O, OX, OY, n) in both cameras (Fig. 4b's completion):
    T_1_board = [R1 | O1], T_2_board = [R2 | O2], so T_1_2 = T_1_board · T_2_board⁻¹:
    R = R1·R2ᵀ, T = O1 − R·O2 (Eq. 15 with the full rotation). Both frames must come from the same
    corner numbering (:func:`calib.corners.canonical_order` in both images)."""
    R = F1.R @ F2.R.T
    U, _, Vt = np.linalg.svd(R)  # re-orthonormalise against rounding
    R = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
    return make_T(R, F1.O - R @ F2.O)


def twist_about_deg(R_est: np.ndarray, R_true: np.ndarray, axis) -> float:
    """The signed angle (degrees) about ``axis`` (in frame 1) of the error rotation
    R_true·R_estᵀ: its twist in the swing–twist decomposition — for the normals-only method, the
    part of the relative rotation that two normals cannot see."""
    E = np.asarray(R_true)[:3, :3] @ np.asarray(R_est)[:3, :3].T
    a = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
    q = quaternion_from_R(E)  # (w, x, y, z), w ≥ 0
    return float(np.degrees(2 * np.arctan2(q[1:] @ a, q[0])))
