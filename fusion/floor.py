"""The floor under a scanned vehicle, from the fused cloud (the first step of fusion.measure).

A rig of Kinects mounted level at 1 m sees little floor: with ±22° of vertical view the floor
enters the image only beyond ≈ 2.5 m, which is behind the vehicle's side for the sensors along
it. It shows in small patches, through the gap under the body and beyond the ends, a few hundred
points at 2.5–4 m, each patch a staircase of depth levels 2–3 cm apart (the floor is seen at a
grazing angle). :func:`floor_plane` is built for that: see its docstring and docs/measuring.md.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial import ConvexHull, QhullError

from calib.kinect import DepthModel
from fusion.cloud import FusedCloud
from fusion.errors import MeasurementError

__all__ = ["Plane", "floor_plane", "up_hint", "MAX_TILT_DEG", "FLOOR_PRIOR_DEG"]

MAX_TILT_DEG = 15.0          # a floor candidate's normal is at most this far from "up"
FLOOR_PRIOR_DEG = 1.0        # 1σ of how level the sensors are mounted: the prior on the floor's tilt
FLOOR_CELL_M = 0.05          # grid cell (in the plane ⊥ up) the floor is looked for in
FLAT_CELL_M = 0.08           # a cell whose points span less than this in height holds a flat surface
MIN_CELL_POINTS = 3          # ... and at least this many points (a lone stray point is no surface)
FLOOR_CELL_SIGMA_M = 0.012   # scatter of floor cells' centroids about the floor (rendered scans: 6–14 mm)
FLOOR_SUPPORT_FRACTION = 0.5  # candidates holding this share of the best one's points compete on tilt
MIN_FLOOR_POINTS = 30


@dataclass(frozen=True)
class Plane:
    """A plane n·p + d = 0 in the reference frame.

    Attributes
    ----------
    normal : ndarray (3,)
        Unit normal (the floor's points up, towards the vehicle; the side's into the vehicle).
    d : float
        Offset (m): n·p + d is the signed distance of a point p (m).
    inliers : int
        Points the plane was fitted to.
    rms_m : float
        RMS distance of those points from it (m).
    """

    normal: np.ndarray
    d: float
    inliers: int = 0
    rms_m: float = float("nan")

    def distance(self, points) -> np.ndarray:
        """(N,) signed distances (m) of points (N, 3) in the reference frame (m)."""
        return np.asarray(points) @ self.normal + self.d


def unit(v) -> np.ndarray:
    """``v`` scaled to length 1."""
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors (3,) that span the plane ⊥ the unit vector ``n``."""
    a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 0.0, 1.0])
    e1 = unit(np.cross(n, a))
    return e1, np.cross(n, e1)


def up_hint(cloud: FusedCloud) -> np.ndarray:
    """(3,) "up" in the reference frame as the sensors' mounting suggests: the mean of their
    −y axes (a Kinect mounted level has its image's y pointing down). A hint: the floor decides.
    """
    ups = [np.asarray(T)[:3, :3] @ np.array([0.0, -1.0, 0.0]) for T in cloud.T_ref_sensor.values()]
    return unit(np.mean(ups, axis=0)) if ups else np.array([0.0, -1.0, 0.0])


def _flat_cells(points: np.ndarray, up: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cells of a ``FLOOR_CELL_M`` grid in the plane ⊥ ``up`` that hold a flat surface (points
    spanning < ``FLAT_CELL_M`` along ``up``, at least ``MIN_CELL_POINTS``): (index of each such
    cell's lowest point, (N,) bool mask of their points, (N,) cell number of every point)."""
    e1, e2 = basis(up)
    h = points @ up
    key = (np.floor(points @ e1 / FLOOR_CELL_M).astype(np.int64) * 1_000_003
           + np.floor(points @ e2 / FLOOR_CELL_M).astype(np.int64))
    _, cell = np.unique(key, return_inverse=True)
    lo = np.full(cell.max() + 1, np.inf)
    hi = np.full(cell.max() + 1, -np.inf)
    np.minimum.at(lo, cell, h)
    np.maximum.at(hi, cell, h)
    flat = (((hi - lo) < FLAT_CELL_M) & (np.bincount(cell) >= MIN_CELL_POINTS))[cell]
    lowest = np.nonzero(flat & (h == lo[cell]))[0]
    _, first = np.unique(cell[lowest], return_index=True)   # one per cell, even on a tie
    return lowest[first], flat, cell


def _map_plane(points: np.ndarray, sigma: np.ndarray, up: np.ndarray, normal: np.ndarray, d: float,
               prior_rad: float) -> tuple[np.ndarray, float]:
    """The plane that best agrees with ``points`` (K, 3) m, each with noise ``sigma`` (K,) m,
    and with the prior that its normal is ``up`` within ``prior_rad`` (1σ): least squares of
    the distances / σ and of the normal's two tilt components / prior σ, from (``normal``, ``d``).
    A Cauchy loss (scale 1σ) on the distances keeps the odd wrong cell from pulling; the prior
    stays Gaussian. (A Cauchy loss on the prior too, as ``least_squares(loss=...)`` would put
    it, lets a few cells tilt the floor by many σ of the prior at a cost that grows only as the
    log of the tilt: 2.9° from seven cells against a 1° prior, seen on a van's scan.)"""
    e1, e2 = basis(up)

    def plane(x):
        return unit(up + x[0] * e1 + x[1] * e2), x[2]

    def residuals(x):
        n, dd = plane(x)
        r = (points @ n + dd) / sigma
        # sign(r)·√log(1 + r²) squares to the Cauchy cost of r
        return np.concatenate([np.sign(r) * np.sqrt(np.log1p(r * r)), x[:2] / prior_rad])

    n0 = normal / (normal @ up)                     # written as up + a·e1 + b·e2
    fit = least_squares(residuals, [n0 @ e1, n0 @ e2, d], x_scale=[0.01, 0.01, 0.01])
    return plane(fit.x)


def floor_plane(cloud: FusedCloud, up=None, max_tilt_deg: float = MAX_TILT_DEG,
                prior_tilt_deg: float = FLOOR_PRIOR_DEG) -> tuple[Plane, np.ndarray]:
    """The floor: the lowest flat surface, its normal nearest "up".

    1. Flat cells: a 5 cm grid in the plane ⊥ ``up``; a cell whose ≥ 3 points span less than
       8 cm along ``up`` holds a flat surface (a cell on the vehicle's side holds a wall).
    2. Nothing lies under the floor, so the floor is a face of the lower convex hull of the
       flat cells' lowest points; a plane through the body's lower edges or the bonnet is not.
       Every lower face within ``max_tilt_deg`` of ``up`` is a candidate.
    3. Each candidate is refined, three times, on the flat cells whose centroid lies within
       3σ of it, by least squares of the centroids' distances / σ together with a prior: the
       normal is ``up`` within ``prior_tilt_deg`` (1σ). Centroids, not points: a staircase of
       depth levels would tilt a fit to its points; its centroid lies on the floor whichever
       steps it holds. σ of a centroid: the points' σ(z) averaged, and ``FLOOR_CELL_SIGMA_M``
       that averaging does not remove. Where the patches span the floor the data set its
       tilt; where they lie along a line (floor seen only under the vehicle) they cannot, and
       the level mounting does.
    4. Of the refined candidates holding at least half as many points as the best one, the
       one nearest ``up`` is the floor: a few stray points beside the vehicle can hold up a
       tilted plane through the patches with as many points as the floor.

    Parameters
    ----------
    cloud : FusedCloud
    up : array_like (3,) or None
        "Up" in the reference frame as the mounting suggests; None: :func:`up_hint`.
    max_tilt_deg : float
        Largest angle between a candidate's normal and ``up`` (degrees).
    prior_tilt_deg : float
        1σ of the prior on the floor's normal (degrees).

    Returns
    -------
    plane : Plane
        Normal pointing up (towards the cloud's bulk).
    inliers : ndarray (N,) bool
        The floor points (those of the flat cells on the plane).

    Raises
    ------
    MeasurementError
        If no flat cells are found, or no lower hull face within ``max_tilt_deg`` of ``up``
        with at least ``MIN_FLOOR_POINTS`` points on it.
    """
    up = up_hint(cloud) if up is None else unit(up)
    P = cloud.points
    low, flat, cell = _flat_cells(P, up)
    if len(low) < 4:
        raise MeasurementError(f"floor: expected patches of flat floor (5 cm cells whose points span "
                               f"< {FLAT_CELL_M * 100:g} cm in height), found {len(low)} such cells")
    try:
        hull = ConvexHull(P[low])
    except QhullError as e:
        raise MeasurementError(f"floor: the {len(low)} lowest flat points are degenerate (in a line or "
                               f"a plane too thin to tell apart): {e}") from e
    # qhull's equations are outward normals (n·p + d ≤ 0 inside): a lower face's points down,
    # so the floor's (up) normal is its negative
    normals, offsets = -hull.equations[:, :3], -hull.equations[:, 3]
    keep = normals @ up >= np.cos(np.radians(max_tilt_deg))
    if not keep.any():
        raise MeasurementError(f"floor: expected a lower face of the flat patches within {max_tilt_deg:g}° "
                               f"of up {np.round(up, 3).tolist()}, found none among {len(normals)} hull "
                               f"faces (is the floor in view?)")
    cells, cell_of = np.unique(cell[flat], return_inverse=True)
    count = np.bincount(cell_of).astype(np.float64)
    C = np.stack([np.bincount(cell_of, P[flat][:, k]) for k in range(3)], 1) / count[:, None]
    var = np.bincount(cell_of, DepthModel.sigma_z_m(cloud.z_sensor_m[flat]) ** 2) / count
    sigma = np.sqrt(var / count + FLOOR_CELL_SIGMA_M ** 2)
    tol = 3.0 * sigma
    prior = np.radians(prior_tilt_deg)
    found = []                                  # (points on it, tilt (rad), normal, d, inlier cells)
    for n, d in zip(normals[keep], offsets[keep]):
        for _ in range(3):
            on = np.abs(C @ n + d) < tol
            if count[on].sum() < MIN_FLOOR_POINTS or on.sum() < 3:
                break
            n, d = _map_plane(C[on], sigma[on], up, n, d, prior)
        on = np.abs(C @ n + d) < tol
        if count[on].sum() >= MIN_FLOOR_POINTS:
            found.append((count[on].sum(), float(np.arccos(np.clip(n @ up, -1.0, 1.0))), n, float(d), on))
    if not found:
        raise MeasurementError(f"floor: expected a lower face within {max_tilt_deg:g}° of up with at least "
                               f"{MIN_FLOOR_POINTS} points on it, found none ({int(flat.sum())} points in "
                               f"{len(low)} flat cells)")
    most = max(f[0] for f in found)
    _, _, n, d, on = min((f for f in found if f[0] >= FLOOR_SUPPORT_FRACTION * most), key=lambda f: f[1])
    mask = flat & np.isin(cell, cells[on])
    r = P[mask] @ n + d
    return Plane(n, d, int(mask.sum()), float(np.sqrt(np.mean(r * r)))), mask
