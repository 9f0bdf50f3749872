"""How a Kinect's depth sees a printed checkerboard: the same figures from real image sets and
from renders, per distance band (docs/fidelity.md).

A *board depth view* is a depth image z (metres along the depth camera's optical axis, NaN =
no data) on the pixel grid of a camera model, with the board's pose in that camera's frame.
From it, :func:`view_figures` computes

(a) ``interior_share``: the share of the board interior with depth. The interior is the
    printed pattern's outer rectangle (all squares, ``squares · square_size``) shrunk about its
    centre to ``interior_scale`` (0.7) of its side lengths (so 49 % of its area): it stays clear
    of the sheet's edge, where the depth edge's own errors live;
(b) ``median_plane_error_mm``: the median |z − z_board| over the interior pixels with depth,
    where z_board is where the pixel's ray meets the board plane (``signed_plane_error_mm``: the
    median of z − z_board: a scale error of the depth model shows there);
(c) ``plane_sigma_mm``: σ of z about a plane fitted to the interior's depth points (the noise,
    free of the pose's and the depth model's errors), and ``plane_sigma_ratio``: that σ over
    the project's depth noise model :meth:`calib.kinect.DepthModel.sigma_z_m` (1.425e-3·z²) at
    the view's distance;
(d) ``edge_offset_px``: how far (pixels, across the outline) the depth silhouette of the
    sheet stands outside the sheet's true outline, where the sheet's size is known: for every
    1-px stretch along each side, where the outermost pixel within ``edge_band_px`` of the
    outline with depth on the board plane ends; the median over the side's stretches
    (``edge_offsets_px``) and over all sides. A silhouette grown by k px on every side gives k
    on every side; one shifted by k px along the image x gives −k on one side, +k on the
    other and 0 on the two others. Holes inside the silhouette do not count (that is (a));
(e) ``paper_normal_error_deg`` and ``paper_centre_error_mm``: the depth step of the paper's
    external calibration (§3.2) on this view — every inner corner's z from the depth around
    its true pixel (:func:`calib.external_plane.corners_3d_from_depth`, the code
    :func:`calib.external_plane.board_points_3d` runs after finding the corners), the board's
    normal and centre from those points (Fig. 4a, :func:`calib.external_plane.plane_frame_paper`)
    — against the normal and centre of the known pose. A pair's relative pose by that method
    carries both views' normal errors into its rotation, and its rotation error times the
    board's distance into its translation. The corners are the pattern's (origin at the
    first inner corner, :func:`pattern_corners`); NaN when one falls outside the image or too
    many have no depth, or for a view without ``pattern_size``.

The view's *distance* is the z of the pattern's centre. :func:`band_table` collects the views'
figures per band (:data:`BANDS_M`), :func:`format_table` prints real against simulated.

Sources of views — the figures are computed by the same :func:`view_figures` for both:

- :func:`views_from_herrera_set`: real Kinect v1 views (:mod:`hardware.herrera_set`). The
  board's pose comes from its colour corners (OpenCV, the published colour intrinsics), moved
  into the depth camera with the published ``dR``, ``dt``; z from the published depth model
  *with* its disparity distortion correction by default (``undistort_disparity``): the
  published ``dc`` was fitted jointly with that correction, so z without it is not the model
  the authors published, and the correction is what a calibrated real unit delivers. Figure
  (b) without it (``undistort_disparity=False``) is the "before depth calibration" figure of
  item 5. In that set the printed sheet is fixed to a large grey panel on a tripod, so the
  depth silhouette is the panel's, whose outline is not published and often runs out of the
  image: (d) is left out there (``sheet_m`` takes an outline centred on the pattern, which
  that panel's is not). The renders' board is a free A3 sheet; their (d) is the sheet's.
- :func:`views_from_capture_folder`: renders with truth (``kinectnet render --scene board``):
  the board pose from ``truth``, z from the rig's depth model on the raw depth after undoing the
  (5, 4) px offset (the IR camera is then the depth image's camera).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Iterable, Sequence

import numpy as np

from calib.camera import CameraModel
from calib.corners import board_object_points, find_board_corners
from calib.errors import ImageInputError, ModelError
from calib.internal import board_pose
from calib.kinect import DepthModel
from calib.tables import MISSING, Table
from calib.transforms import invert_T, transform_points

__all__ = ["BANDS_M", "INTERIOR_SCALE", "BoardDepthView", "ViewFigures", "BandFigures", "view_figures",
           "band_table", "format_table", "views_from_herrera_set", "views_from_capture_folder", "pattern_rect",
           "pattern_corners", "sheet_rect", "interior_rect"]

BANDS_M: tuple[tuple[float, float], ...] = ((0.5, 1.0), (1.0, 1.5), (1.5, 2.0), (2.0, 2.5), (2.5, 3.5))
INTERIOR_SCALE = 0.7
EDGE_BAND_PX = 8
# Depth within this of the board plane counts as "on the board" at the edge: the board's own
# error (figure (b), up to ~20 mm at 3 m on a real unit) plus 5 σ of noise, well short of the
# background a real board is held in front of (tens of cm).
_EDGE_TOL_M = 0.03
_EDGE_TOL_SIGMAS = 5.0


def pattern_rect(squares: Sequence[int], square_size_m: float) -> tuple[float, float, float, float]:
    """(x_min, x_max, y_min, y_max), metres in the board frame (origin at the first inner corner),
    of a checkerboard's printed pattern: ``squares`` squares of ``square_size_m``."""
    nx, ny = int(squares[0]), int(squares[1])
    s = float(square_size_m)
    return (-s, (nx - 1) * s, -s, (ny - 1) * s)


def interior_rect(pattern: tuple[float, float, float, float],
                  scale: float = INTERIOR_SCALE) -> tuple[float, float, float, float]:
    """The pattern's rectangle shrunk about its centre to ``scale`` of its side lengths: the
    board interior of figure (a), clear of the sheet's edge (board frame, metres)."""
    x0, x1, y0, y1 = pattern
    cx, cy, hx, hy = (x0 + x1) / 2, (y0 + y1) / 2, (x1 - x0) / 2 * scale, (y1 - y0) / 2 * scale
    return (cx - hx, cx + hx, cy - hy, cy + hy)


def sheet_rect(pattern: tuple[float, float, float, float], sheet_m) -> tuple[float, float, float, float] | None:
    """The sheet's rectangle, centred on the pattern (as scenes.targets.Checkerboard lays it)."""
    if sheet_m is None:
        return None
    cx, cy = (pattern[0] + pattern[1]) / 2, (pattern[2] + pattern[3]) / 2
    w, h = float(sheet_m[0]), float(sheet_m[1])
    return (cx - w / 2, cx + w / 2, cy - h / 2, cy + h / 2)


@dataclass(frozen=True, eq=False)
class BoardDepthView:
    """A depth image with a board of known pose in it.

    Attributes
    ----------
    name : str
        Where it comes from (e.g. ``herrera:0007``, ``render:K1/00003``).
    z : (H, W) float64
        Depth in metres along the camera's optical axis, NaN = no data.
    camera : CameraModel
        The camera on whose pixel grid ``z`` lies (its size is ``z``'s).
    T_cam_board : (4, 4) float64
        Maps board-frame points to the camera frame (metres).
    pattern_rect_m : (x_min, x_max, y_min, y_max)
        The printed pattern's outline in the board frame (metres), see :func:`pattern_rect`.
    sheet_rect_m : (x_min, x_max, y_min, y_max) or None
        The sheet's physical outline (metres), None when unknown (no edge figure).
    sigma_z_m : callable
        Depth noise model z (m) → σ (m), for ``plane_sigma_ratio``.
    pattern_size : (int, int) or None
        The checkerboard's inner corners (columns, rows) within ``pattern_rect_m``, for figure
        (e); None for a plain plane (no figure (e)).
    """

    name: str
    z: np.ndarray
    camera: CameraModel
    T_cam_board: np.ndarray
    pattern_rect_m: tuple[float, float, float, float]
    sheet_rect_m: tuple[float, float, float, float] | None = None
    sigma_z_m: Callable = DepthModel.sigma_z_m
    pattern_size: tuple[int, int] | None = None

    def __post_init__(self):
        z = np.asarray(self.z, dtype=np.float64)
        if z.shape != (self.camera.height, self.camera.width):
            raise ImageInputError(f"{self.name}: depth image of shape {z.shape} does not match its camera "
                                  f"({self.camera.height}, {self.camera.width}) (rows, cols)")
        object.__setattr__(self, "z", z)
        T = np.asarray(self.T_cam_board, dtype=np.float64)
        if T.shape != (4, 4):
            raise ModelError(f"{self.name}: T_cam_board must be 4×4, found shape {T.shape}")
        object.__setattr__(self, "T_cam_board", T)
        if self.pattern_size is not None:
            pattern_corners(self.pattern_rect_m, self.pattern_size)  # raises if they disagree

    @property
    def distance_m(self) -> float:
        """z (m) of the pattern's centre in the camera frame."""
        x0, x1, y0, y1 = self.pattern_rect_m
        c = self.T_cam_board @ np.array([(x0 + x1) / 2, (y0 + y1) / 2, 0.0, 1.0])
        return float(c[2])


@dataclass(frozen=True)
class ViewFigures:
    """The figures of one view (NaN where a figure cannot be computed; see the module docstring).

    Attributes
    ----------
    name : str
    distance_m : float
    interior_px : int
        Interior pixels inside the image.
    interior_share : float
        (a), 0..1.
    median_plane_error_mm, signed_plane_error_mm : float
        (b), mm.
    plane_sigma_mm, plane_sigma_ratio : float
        (c): mm, and over the noise model at ``distance_m``.
    edge_offset_px : float
        (d), px, mean over the visible sides; NaN without a sheet outline.
    edge_offsets_px : tuple of 4 float
        (d) per side of the sheet: board −x, +x, −y, +y (NaN for a side not in view).
    """

    name: str
    distance_m: float
    interior_px: int
    interior_share: float
    median_plane_error_mm: float
    signed_plane_error_mm: float
    plane_sigma_mm: float
    plane_sigma_ratio: float
    edge_offset_px: float = math.nan
    edge_offsets_px: tuple = (math.nan,) * 4
    paper_normal_error_deg: float = math.nan
    paper_centre_error_mm: float = math.nan


def pattern_corners(pattern: tuple[float, float, float, float], pattern_size: tuple[int, int]) -> np.ndarray:
    """The inner corners (N, 3), board frame (metres, canonical order: x fastest) of the
    checkerboard whose printed rectangle is ``pattern`` (:func:`pattern_rect`) and whose inner
    corners are ``pattern_size`` (columns, rows): the first at the origin, one square in from
    the rectangle's corner."""
    x0, x1, y0, y1 = (float(v) for v in pattern)
    nx, ny = int(pattern_size[0]), int(pattern_size[1])
    s = (x1 - x0) / (nx + 1)
    if not (s > 0 and math.isclose(-x0, s, rel_tol=1e-6) and math.isclose(y1 - y0, (ny + 1) * s, rel_tol=1e-6)):
        raise ModelError(f"a pattern of {nx}×{ny} inner corners spans {nx + 1}×{ny + 1} squares from one square "
                         f"before its first corner; its rectangle (x {x0:g}…{x1:g}, y {y0:g}…{y1:g} m) does not")
    return board_object_points((nx, ny), s)


def _paper_frame_errors(view: BoardDepthView) -> tuple[float, float]:
    """Figure (e): (normal error in degrees, centre error in mm) of the paper's board frame
    from this view's depth at the true corner pixels; NaN where it cannot be made."""
    from calib.external_plane import corners_3d_from_depth, plane_frame_paper
    if view.pattern_size is None:
        return math.nan, math.nan
    size, cam = view.pattern_size, view.camera
    P_true = transform_points(view.T_cam_board, pattern_corners(view.pattern_rect_m, size))
    if (P_true[:, 2] <= 0).any():
        return math.nan, math.nan
    uv = cam.project(P_true)
    if not ((uv >= 0) & (uv <= [cam.width - 1, cam.height - 1])).all():
        return math.nan, math.nan
    try:
        P = corners_3d_from_depth(view.z, uv, cam, size, f" of {view.name}")
    except ImageInputError:
        return math.nan, math.nan
    est, true = plane_frame_paper(P, size), plane_frame_paper(P_true, size)
    angle = math.degrees(math.acos(float(np.clip(est.n @ true.n, -1.0, 1.0))))
    return angle, float(np.linalg.norm(est.O - true.O) * 1000)


def _board_coordinates(view: BoardDepthView):
    """Per pixel: z where its ray meets the board plane, and the meeting point's board-frame
    (x, y); NaN where the ray misses the plane (parallel, or behind the camera)."""
    from calib.depth_calibration import board_plane_depth
    return board_plane_depth(view.camera, view.T_cam_board)


def _robust_plane_sigma(points: np.ndarray, z: np.ndarray, rays: np.ndarray, err: np.ndarray) -> float:
    """σ (m) of z about the least-squares plane through ``points`` (N, 3), rejecting residuals
    beyond 4 robust σ (1.4826·MAD): stray pixels at a hole's edge, or the wall seen through a
    hole, would otherwise stand for noise. The first rejection uses ``err`` (N,), z minus the
    known board plane, so that outliers cannot tilt the first fit. The robust σ is taken no
    smaller than one raw step at the points' depth: beyond ≈ 2.5 m most residuals of a board
    square to the sensor fall on one or two levels, their MAD reads ≈ 0, and a 4-MAD cut would
    keep a single level and read σ 0."""
    # the factory model's f·b is near enough any unit's for the size of a step
    step = float(DepthModel().quantization_step_m(np.median(z)))
    med = np.median(err)
    mad = max(1.4826 * np.median(np.abs(err - med)), step)
    keep = np.abs(err - med) <= 4.0 * mad
    if keep.sum() < 3:
        return math.nan
    res = None
    for _ in range(3):
        p = points[keep]
        c = p.mean(axis=0)
        nrm = np.linalg.svd(p - c, full_matrices=False)[2][2]
        with np.errstate(divide="ignore", invalid="ignore"):
            z_fit = (nrm @ c) / (rays @ nrm)
        res = z - z_fit
        mad = max(1.4826 * np.median(np.abs(res[keep] - np.median(res[keep]))), step)
        keep = np.abs(res - np.median(res[keep])) <= 4.0 * mad
        if keep.sum() < 3:
            return math.nan
    return float(np.std(res[keep]))


def view_figures(view: BoardDepthView, interior_scale: float = INTERIOR_SCALE,
                 edge_band_px: int = EDGE_BAND_PX) -> ViewFigures:
    """The figures (a)–(d) of one view (module docstring).

    Parameters
    ----------
    view : BoardDepthView
    interior_scale : float
        Side length of the interior over the pattern's, 0 < scale ≤ 1.
    edge_band_px : int
        Width (px) of the bands inside and outside the sheet's outline that figure (d) counts.

    Returns
    -------
    ViewFigures
        NaN figures where the view has too few interior pixels with depth (fewer than 20).

    Raises
    ------
    ModelError
        For an interior_scale outside (0, 1] or a band width < 1.
    """
    if not 0 < interior_scale <= 1:
        raise ModelError(f"interior_scale must be in (0, 1], found {interior_scale}")
    if not edge_band_px >= 1:
        raise ModelError(f"edge_band_px must be ≥ 1, found {edge_band_px}")
    z_board, xb, yb, rays = _board_coordinates(view)
    z = view.z
    x0, x1, y0, y1 = interior_rect(view.pattern_rect_m, interior_scale)
    with np.errstate(invalid="ignore"):
        interior = (xb >= x0) & (xb <= x1) & (yb >= y0) & (yb <= y1)
    n_int = int(interior.sum())
    has = interior & np.isfinite(z)
    share = float(has.sum() / n_int) if n_int else math.nan
    dist = view.distance_m
    err = z[has] - z_board[has]
    if has.sum() >= 20:
        med_abs = float(np.median(np.abs(err)) * 1000)
        med_signed = float(np.median(err) * 1000)
        pts = rays[has] * z[has][:, None]
        sig = _robust_plane_sigma(pts, z[has], rays[has], err)
        sig_mm = sig * 1000
        ratio = sig / float(view.sigma_z_m(dist))
    else:
        med_abs = med_signed = sig_mm = ratio = math.nan
    edge, per_side = _edge_offsets(view, z_board, xb, yb, edge_band_px)
    normal_deg, centre_mm = _paper_frame_errors(view)
    return ViewFigures(view.name, dist, n_int, share, med_abs, med_signed, sig_mm, ratio, edge, per_side,
                       normal_deg, centre_mm)


def _edge_offsets(view: BoardDepthView, z_board, xb, yb, band: int):
    """Figure (d): mean and per-side (−x, +x, −y, +y) outward offset of the depth silhouette."""
    if view.sheet_rect_m is None:
        return math.nan, (math.nan,) * 4
    sx0, sx1, sy0, sy1 = view.sheet_rect_m
    z = view.z
    with np.errstate(invalid="ignore"):
        tol = _EDGE_TOL_M + _EDGE_TOL_SIGMAS * view.sigma_z_m(np.nan_to_num(z_board, nan=1.0))
        on_plane = np.isfinite(z) & (np.abs(z - z_board) <= tol)
    # metres of board coordinate per pixel, along the image: the board-x (or y) field's
    # gradient turns a metric distance to a side into pixels (lens distortion included).
    gx = np.hypot(*np.gradient(xb))
    gy = np.hypot(*np.gradient(yb))
    sides = (((sx0 - xb) / gx, yb, gy, sy0, sy1), ((xb - sx1) / gx, yb, gy, sy0, sy1),
             ((sy0 - yb) / gy, xb, gx, sx0, sx1), ((yb - sy1) / gy, xb, gx, sx0, sx1))
    offsets, pooled = [], []
    with np.errstate(invalid="ignore"):
        for d_px, along, g_along, lo, hi in sides:
            # Per 1-px stretch along the side: where the silhouette ends, i.e. the outermost
            # pixel (within the band) with board-plane depth, plus half a pixel (its centre is
            # half a pixel inside its outer border). Holes further in (toner squares without
            # depth) do not move it; a silhouette grown by k px puts it at +k, shrunk at −k.
            # Only the stretch ``band`` px clear of the side's ends: at the corners the other
            # side's silhouette would be measured too.
            a_px = (along - lo) / g_along
            beside = ((a_px >= band) & ((hi - along) / g_along >= band) & np.isfinite(d_px)
                      & (np.abs(d_px) <= band))
            if not beside.any():
                offsets.append(math.nan)
                continue
            bins, inv = np.unique(np.floor(a_px[beside]).astype(np.int64), return_inverse=True)
            d, onp = d_px[beside], on_plane[beside]
            outer = np.full(len(bins), -np.inf)
            np.maximum.at(outer, inv[onp], d[onp])
            n_out = np.bincount(inv, weights=(d > 0), minlength=len(bins))
            n_in = np.bincount(inv, weights=(d <= 0), minlength=len(bins))
            # a stretch whose band runs out of the image (or off the ray-plane map) on either
            # side of the outline cannot say where the silhouette ends
            whole = (n_out >= 0.75 * band) & (n_in >= 0.75 * band)
            if whole.sum() < 2 * band:          # side (nearly) out of view
                offsets.append(math.nan)
                continue
            edge = np.where(np.isfinite(outer), outer + 0.5, -float(band))[whole]
            offsets.append(float(np.median(edge)))
            pooled.append(edge)
    mean = float(np.median(np.concatenate(pooled))) if pooled else math.nan
    return mean, tuple(offsets)


# --- per band ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class BandFigures:
    """The figures of the views in one distance band.

    ``interior_share`` is the mean over views; the others the median of the views' figures.
    NaN (and ``views`` 0) for a band without views.
    """

    band_m: tuple[float, float]
    views: int
    interior_share: float
    median_plane_error_mm: float
    signed_plane_error_mm: float
    plane_sigma_mm: float
    plane_sigma_ratio: float
    edge_offset_px: float
    paper_normal_error_deg: float = math.nan
    paper_centre_error_mm: float = math.nan


def _nanmedian(v) -> float:
    v = np.asarray([x for x in v if np.isfinite(x)], dtype=float)
    return float(np.median(v)) if v.size else math.nan


def band_table(figures: Iterable[ViewFigures], bands=BANDS_M) -> list[BandFigures]:
    """Collect views' figures per distance band (a view in [lo, hi) of its distance; the last
    band includes its upper end). Views outside every band are left out."""
    figures = list(figures)
    out = []
    for i, (lo, hi) in enumerate(bands):
        last = i == len(bands) - 1
        fs = [f for f in figures if lo <= f.distance_m < hi or (last and f.distance_m == hi)]
        shares = [f.interior_share for f in fs if np.isfinite(f.interior_share)]
        out.append(BandFigures((lo, hi), len(fs), float(np.mean(shares)) if shares else math.nan,
                               _nanmedian(f.median_plane_error_mm for f in fs),
                               _nanmedian(f.signed_plane_error_mm for f in fs),
                               _nanmedian(f.plane_sigma_mm for f in fs),
                               _nanmedian(f.plane_sigma_ratio for f in fs),
                               _nanmedian(f.edge_offset_px for f in fs),
                               _nanmedian(f.paper_normal_error_deg for f in fs),
                               _nanmedian(f.paper_centre_error_mm for f in fs)))
    return out


def format_table(columns: dict[str, list[BandFigures]]) -> str:
    """A Markdown table: one row per figure and band, one column per source (e.g. real, sim)."""
    names = list(columns)
    rows = [("board interior with depth", "interior_share", "{:.3f}"),
            ("median |z − board plane|, mm", "median_plane_error_mm", "{:.1f}"),
            ("median z − board plane, mm", "signed_plane_error_mm", "{:+.1f}"),
            ("plane-fit σ, mm", "plane_sigma_mm", "{:.2f}"),
            ("plane-fit σ / 1.425e-3·z²", "plane_sigma_ratio", "{:.2f}"),
            ("depth edge offset outside the sheet, px", "edge_offset_px", "{:+.2f}"),
            ("paper's board normal from depth, error °", "paper_normal_error_deg", "{:.2f}"),
            ("paper's board centre from depth, error mm", "paper_centre_error_mm", "{:.1f}")]
    table = Table("", ["figure", "band, m", *names])
    n_bands = len(next(iter(columns.values()))) if columns else 0
    for label, attr, fmt in rows:
        for b in range(n_bands):
            cells = []
            for nm in names:
                bf = columns[nm][b]
                v = getattr(bf, attr)
                cells.append(MISSING if not np.isfinite(v) else f"{fmt.format(v)} ({bf.views})")
            lo, hi = columns[names[0]][b].band_m
            table.rows.append([label, f"{lo:g}–{hi:g}", *cells])
    lines = table.markdown()
    return "\n".join(lines)


# --- sources of views --------------------------------------------------------------------------
@dataclass(frozen=True)
class SkippedView:
    """A view a source could not use, and why."""

    name: str
    reason: str


def views_from_herrera_set(hset, pattern_size=None, square_size_m: float | None = None,
                           undistort_disparity: bool = True, sheet_m=None,
                           view_ids: Iterable[str] | None = None):
    """Board depth views of a real image set in Herrera's layout.

    Parameters
    ----------
    hset : hardware.herrera_set.HerreraSet
    pattern_size : (int, int), optional
        Inner corners (columns, rows); default: the set's board (``HerreraSet.board``, from its
        ``depth_results.mat``), else the sample set's (8, 6).
    square_size_m : float, optional
        Default: the set's board's, else the sample set's 0.04.
    undistort_disparity : bool
        z with the published disparity distortion correction (module docstring).
    sheet_m : (float, float), optional
        The sheet's size, centred on the pattern, for figure (d); unknown for the sample set.
    view_ids : iterable of str, optional
        Only these views.

    Returns
    -------
    (list of BoardDepthView, list of SkippedView)
        Views without a colour image or whose board OpenCV does not find are skipped, with why.
    """
    cal = hset.calibration
    known_size, known_square = hset.board_or_sample
    pattern_size = tuple(known_size if pattern_size is None else pattern_size)
    square_size_m = float(known_square if square_size_m is None else square_size_m)
    T_depth_rgb = invert_T(cal.T_rgb_depth)
    squares = (pattern_size[0] + 1, pattern_size[1] + 1)
    prect = pattern_rect(squares, square_size_m)
    srect = sheet_rect(prect, sheet_m)
    wanted = None if view_ids is None else set(view_ids)
    views, skipped = [], []
    for v in hset.views:
        if wanted is not None and v.view_id not in wanted:
            continue
        name = f"herrera:{v.view_id}"
        if v.colour_path is None:
            skipped.append(SkippedView(name, "no colour image"))
            continue
        corners = find_board_corners(v.colour(cal.rgb.size), tuple(pattern_size))
        if corners is None:
            skipped.append(SkippedView(name, f"board of {pattern_size[0]}×{pattern_size[1]} inner corners not "
                                             f"found in {v.colour_path.name}"))
            continue
        T_rgb_board = board_pose(corners, cal.rgb, board_object_points(pattern_size, square_size_m))
        if T_rgb_board is None:
            skipped.append(SkippedView(name,
                                       f"the board's pose could not be solved from {v.colour_path.name}'s corners"))
            continue
        z = cal.z_from_raw(v.raw(), undistort=undistort_disparity)
        views.append(BoardDepthView(name, z, cal.depth_camera, T_depth_rgb @ T_rgb_board, prect, srect,
                                    pattern_size=tuple(pattern_size)))
    return views, skipped


def views_from_capture_folder(folder, sheet_m="default"):
    """Board depth views of a capture folder whose frames carry board truth (renders).

    Parameters
    ----------
    folder : hardware.capture_folder.CaptureFolder
    sheet_m : (float, float), None or "default"
        The sheet's size for figure (d). ``"default"``: that of
        :class:`scenes.targets.Checkerboard` (A3), which ``kinectnet render --scene board``
        renders (the capture folder does not record it); None: no figure (d).

    Returns
    -------
    (list of BoardDepthView, list of SkippedView)
        Frames without raw depth or without board truth are skipped.
    """
    if isinstance(sheet_m, str):
        from scenes.targets import Checkerboard
        sheet_m = Checkerboard().sheet_m
    views, skipped = [], []
    for f in folder.frames:
        name = f"{folder.source}:{f.sensor}/{f.id}"
        if "depth_raw" not in f.files:
            continue
        if f.truth is None or f.truth.board is None:
            skipped.append(SkippedView(name, "no board truth"))
            continue
        k = folder.rig.kinect(f.sensor)
        raw = k.undo_depth_offset(folder.load(f, "depth_raw"))
        z = k.depth.z_from_raw(raw)
        b = f.truth.board
        prect = pattern_rect(b.squares, b.square_size_m)
        T = invert_T(f.truth.T_world_ir) @ b.T_world_board
        views.append(BoardDepthView(name, z, k.ir, T, prect, sheet_rect(prect, sheet_m),
                                    pattern_size=(b.squares[0] - 1, b.squares[1] - 1)))
    return views, skipped
