"""Wheel centres from the wheel arches in the side of a scanned vehicle (for fusion.measure).

A wheel arch is cut concentric with its wheel, and its edge is a sharp outline in the flat,
bright side panel; the tyre inside it is dark rubber, 3–4 cm behind the panel, whose depth
scatters by centimetres (and which returns no depth at all where the rubber is too dark). So
the arch's circle gives the wheel centre, tyre or no tyre (for the wheelbase only the centre's
position along the vehicle counts). docs/measuring.md says why each step is there.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.optimize import least_squares

from fusion.errors import MeasurementError

__all__ = ["Arch", "wheel_arches", "fit_circle", "tyre_circle"]

ARCH_CELL_M = 0.01           # raster of the side points
ARCH_MAX_HEIGHT = 0.5        # arches lie below half the vehicle's height (the windows above)
ARCH_MIN_SPAN_M = 0.20       # an arch spans at least this along the vehicle (a dropout does not)
ARCH_EDGE_SKIP_M = 0.04      # an arch is looked for from 4 cm above the underside's lower edge
MIN_PANEL_CELLS = 400        # parts of the panel raster this large (4 dm²) are panel
MIN_ARCH_POINTS = 50
MIN_CELL_POINTS = 5          # points in a cell and its neighbours to call it anything
BODY_DEPTH_M = 0.015         # panel cells lie less than this behind the side plane, on average
SIDE_BAND_M = 0.025          # an edge point of the panel lies this close to the side plane


@dataclass(frozen=True)
class Arch:
    """One wheel arch in the side plane's (u along the vehicle, h above the floor) coordinates.

    Attributes
    ----------
    u_m, h_m : float
        Centre (m).
    radius_m : float
        Radius (m): the tyre's plus the clearance to the body.
    rms_mm : float
        RMS distance of the edge points from the circle (mm).
    edge_uh : ndarray (K, 2)
        The edge points (u, h) the circle was fitted to (m).
    """

    u_m: float
    h_m: float
    radius_m: float
    rms_mm: float
    edge_uh: np.ndarray


def fit_circle(x: np.ndarray, y: np.ndarray) -> tuple[float, float, float]:
    """Circle (cx, cy, r), m, through points (x, y) (K,): an algebraic (Kåsa) start, then a
    geometric fit with a soft-L1 loss (5 mm scale) so that a few stray points do not pull it."""
    A = np.column_stack([2 * x, 2 * y, np.ones_like(x)])
    sol, *_ = np.linalg.lstsq(A, x * x + y * y, rcond=None)
    r0 = np.sqrt(max(sol[2] + sol[0] ** 2 + sol[1] ** 2, 1e-12))
    fit = least_squares(lambda p: np.hypot(x - p[0], y - p[1]) - p[2], [sol[0], sol[1], r0],
                        loss="soft_l1", f_scale=0.005)
    return float(fit.x[0]), float(fit.x[1]), float(abs(fit.x[2]))


def _body_cells(iu, ih, w, shape) -> np.ndarray:
    """(rows, cols) bool: raster cells of the side panel. A cell is panel where the points of
    it and its 8 neighbours lie, on average, less than ``BODY_DEPTH_M`` behind the side plane
    (depths clipped to −3..+8 cm so that a stray point does not decide). A tyre's face, 3–4 cm
    recessed, is not panel, though its dark rubber's depth scatters by ±3 cm per point."""
    count = np.zeros(shape)
    depth = np.zeros(shape)
    np.add.at(count, (ih, iu), 1.0)
    np.add.at(depth, (ih, iu), np.clip(w, -0.03, 0.08))
    box = np.ones((3, 3))
    count = ndimage.convolve(count, box, mode="constant")
    depth = ndimage.convolve(depth, box, mode="constant")
    return (count >= MIN_CELL_POINTS) & (depth < BODY_DEPTH_M * np.maximum(count, 1.0))


def wheel_arches(u: np.ndarray, w: np.ndarray, h: np.ndarray, height_m: float) -> list[Arch]:
    """The wheel arches along the vehicle's side, sorted by u.

    The side points are rasterised on a 1 cm grid up to half the vehicle's height; a cell is
    side panel when its neighbourhood's points lie in the side plane (:func:`_body_cells`), and
    the panel is the largest connected part of those. An arch is space that is not panel,
    enclosed by the panel on both sides along its row and open to below (the tyre inside it is
    part of that space; a dropout inside the panel is not open to below), spanning ≥ 20 cm
    along u, looked for from 4 cm above the underside's lower edge (whose cells are ragged). Its
    edge is the panel points (within ``SIDE_BAND_M`` of the side plane) in the panel cells that
    touch it; a circle is fitted to them (:func:`fit_circle`).

    Parameters
    ----------
    u, w, h : ndarray (N,)
        Points near the side (m): along the vehicle, behind the side plane (into the vehicle),
        above the floor. Face-on views only: an oblique view puts its depth error along the
        side, into the outline.
    height_m : float
        The vehicle's height (m).

    Returns
    -------
    list of Arch
    """
    keep = (h >= 0) & (h < ARCH_MAX_HEIGHT * height_m)
    u, w, h = u[keep], w[keep], h[keep]
    if len(u) < MIN_ARCH_POINTS:
        return []
    iu = np.floor((u - u.min()) / ARCH_CELL_M).astype(np.intp)
    ih = np.floor(h / ARCH_CELL_M).astype(np.intp)
    shape = (ih.max() + 2, iu.max() + 1)                        # row 0 at the floor
    square = np.ones((3, 3), bool)
    parts, n = ndimage.label(_body_cells(iu, ih, w, shape), square)
    if n == 0:
        return []
    # the panel: its large parts (a blob of tyre that looks like panel is small)
    size = np.bincount(parts.ravel())
    size[0] = 0                                                 # label 0: not panel
    body = np.isin(parts, np.nonzero(size >= MIN_PANEL_CELLS)[0])
    if not body.any():
        return []
    left = np.maximum.accumulate(body, axis=1)
    right = np.maximum.accumulate(body[:, ::-1], axis=1)[:, ::-1]
    free, _ = ndimage.label(~body)
    below = np.unique(free[0][free[0] > 0])                     # the space under the body
    # the underside's level: the median lowest panel row; the ragged cells along it are no arch
    lowest = np.argmax(body, axis=0)[body.any(axis=0)]
    cut = int(np.median(lowest)) + int(round(ARCH_EDGE_SKIP_M / ARCH_CELL_M))
    enclosed = ~body & left & right & np.isin(free, below)
    enclosed[:cut] = False
    holes, n_holes = ndimage.label(enclosed)
    panel = np.abs(w) < SIDE_BAND_M
    arches = []
    for k in range(1, n_holes + 1):
        hole = holes == k
        cols = np.nonzero(hole.any(axis=0))[0]
        if (cols[-1] - cols[0] + 1) * ARCH_CELL_M < ARCH_MIN_SPAN_M:
            continue
        edge = ndimage.binary_dilation(hole, square) & body
        on = edge[ih, iu] & panel
        if on.sum() < MIN_ARCH_POINTS:
            continue
        eu, eh = u[on], h[on]
        cx, cy, r = fit_circle(eu, eh)
        rms = float(np.sqrt(np.mean((np.hypot(eu - cx, eh - cy) - r) ** 2)) * 1e3)
        arches.append(Arch(cx, cy, r, rms, np.column_stack([eu, eh])))
    return sorted(arches, key=lambda a: a.u_m)


TYRE_BIN_DEG = 5.0           # angular bins of the tyre's outline about the arch's centre
TYRE_MIN_BIN_POINTS = 5      # a bin with fewer tyre points has no outline point
TYRE_FLOOR_GAP_M = 0.03      # tyre points this close to the floor are the floor's noise too
TYRE_DEPTH_M = (-0.02, 0.40)  # tyre points lie this far behind the side plane (its face is recessed)


def tyre_circle(u: np.ndarray, w: np.ndarray, h: np.ndarray, arch: Arch) -> tuple[float, float, float, int]:
    """The tyre inside an arch, from its own points: (u, h) of its centre, its radius (m) and
    the outline points used.

    The points inside the arch's circle (less 1 cm), above the floor's noise and behind the side
    plane are the tyre's; in each 5° sector about the arch's centre the farthest of them is on
    its outline; a circle fitted to the outline is the tyre. A cross-check of the arch's centre
    from the tyre points alone: dark rubber's depth scatters by centimetres and the floor cuts
    off its lowest sector, so it is the less precise of the two (docs/measuring.md).

    Raises
    ------
    MeasurementError
        (a ``ValueError``) Fewer than 12 outline sectors with points.
    """
    d = np.hypot(u - arch.u_m, h - arch.h_m)
    sel = (d < arch.radius_m - 0.01) & (w > TYRE_DEPTH_M[0]) & (w < TYRE_DEPTH_M[1]) & (h > TYRE_FLOOR_GAP_M)
    du, dh = u[sel] - arch.u_m, h[sel] - arch.h_m
    r = np.hypot(du, dh)
    sector = np.floor((np.arctan2(dh, du) + np.pi) / np.radians(TYRE_BIN_DEG)).astype(int)
    outline = []
    for b in np.unique(sector):
        k = np.nonzero(sector == b)[0]
        if len(k) >= TYRE_MIN_BIN_POINTS:
            j = k[np.argmax(r[k])]
            outline.append((du[j], dh[j]))
    if len(outline) < 12:
        raise MeasurementError(f"tyre in the arch at u = {arch.u_m:.3f} m: {len(outline)} outline sectors with points, "
                               f"expected ≥ 12")
    o = np.array(outline)
    cx, cy, rad = fit_circle(o[:, 0], o[:, 1])
    return arch.u_m + cx, arch.h_m + cy, rad, len(o)
