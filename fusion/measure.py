"""Measuring a vehicle from the fused cloud alone: height, length, wheelbase (paper §4.4, Table 3).

Nothing here knows the truth or the world frame: every step works in the reference sensor's
frame from the points, with the sensors' poses as a hint of "up" and of where the sensors
stand. docs/measuring.md gives the method and the reasons; in short:

1. **Floor**: the floor calibration's plane where one is given (``floor=``, fitted to the empty
   bay: :mod:`fusion.floor_file`), else :func:`fusion.floor.floor_plane` on the scan itself,
   the lowest flat surface, its normal nearest the sensors' "up".
2. **Near side and long axis**: the vertical plane (normal ⊥ the floor's) holding the most
   vehicle points is the side the sensors face; the long axis is its horizontal direction.
   From here a point has coordinates (u along the axis, w across it into the vehicle, h above
   the floor); :attr:`VehicleMeasurement.T_ref_measure` maps them to the reference frame.
3. **Height**: the height below which all but one in 10⁴ vehicle points lie.
4. **Length**: the two end faces, points near each end of the u range whose surface normal
   lies along the axis; each end is their median u.
5. **Wheelbase**: the wheel centres from the wheel arches (:func:`fusion.arches.wheel_arches`),
   whose edge is cut concentric with the wheel.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from calib.kinect import DepthModel
from fusion.arches import Arch, tyre_circle, wheel_arches
from fusion.cloud import FusedCloud
from fusion.errors import FusionInputError, MeasurementError
from fusion.floor import Plane, floor_plane, unit
from fusion.open3d_backend import open3d

__all__ = ["VehicleMeasurement", "measure_vehicle"]

VEHICLE_CLEARANCE_M = 0.03   # vehicle points stand at least this (and 4σ(z)) above the floor
MIN_VEHICLE_POINTS = 1000
SIDE_HYPOTHESES = 500        # RANSAC tries for the side plane (it holds ≈ half the points)
SIDE_SAMPLE = 5000
SIDE_INLIER_M = 0.02         # side-plane inlier distance (≈ 2σ(z) at 2.5 m, with quantisation)
SIDE_BAND_M = 0.025          # a "side" point lies this close to the side plane
ARCH_NEAR_M = 0.05           # points for the arches: from 5 cm in front of the side plane ...
ARCH_FAR_M = 0.15            # ... to 15 cm behind it (the tyres' faces, not the far side)
FACE_ON_DEG = 45.0           # arch edges from points whose ray is this close to the side's normal
TOP_QUANTILE = 0.9999        # the top: all but one in 10⁴ vehicle points lie below it
TOP_BAND_M = 0.01            # points this close under the top are drawn as "the top"
END_QUANTILE = 0.0005        # the ends are looked for inside these u quantiles (0.05 %, 99.95 %)
END_WINDOW_M = 0.10          # ... within this of them
END_NORMAL_DEG = 30.0        # ... among points whose normal is this close to the axis
END_NEIGHBOURS = 30          # points per local normal
MIN_END_POINTS = 10


@dataclass(frozen=True, eq=False)
class VehicleMeasurement:
    """A vehicle's dimensions measured from a fused cloud, and what they were measured from.

    Attributes
    ----------
    height_mm, length_mm, wheelbase_mm : float
        The results (mm).
    floor : Plane
        The floor in the reference frame, normal up.
    side : Plane
        The vehicle's near side, normal pointing into the vehicle (away from the sensors).
    axis_ref : ndarray (3,)
        Unit long axis in the reference frame: horizontal, along the side, w × up (to the right
        of sensors that face the side).
    T_ref_measure : ndarray (4, 4)
        Maps measurement coordinates (u along the axis, w across it into the vehicle, h up; m)
        to the reference frame. Origin: on the floor, in the side plane, midway between the
        two ends.
    uwh : ndarray (N, 3)
        Every point of the cloud in measurement coordinates (m).
    floor_mask, vehicle_mask, side_mask, top_mask : ndarray (N,) bool
        The floor points; the points above the floor (the vehicle); the vehicle points within
        ``SIDE_BAND_M`` of the side plane; those within ``TOP_BAND_M`` under the top.
    end_masks : tuple of two ndarray (N,) bool
        The end-face points at the low and at the high end of u.
    ends_u_m : (float, float)
        The two ends along u (m).
    wheels : tuple of two Arch
        The wheel arches, sorted by u (their u_m, h_m in measurement coordinates).
    wheel_centres_ref : ndarray (2, 3)
        The wheel centres (the arches' centres) in the reference frame (m), in the side plane.
    tyre_wheelbase_mm : float
        The wheelbase from the tyres' own outlines (:func:`fusion.arches.tyre_circle`), a
        cross-check of ``wheelbase_mm``; NaN when a tyre had too few points.
    tyres : tuple of two ((u, h, radius) m, or None)
        The tyre circles, in measurement coordinates as ``wheels``.
    notes : tuple of str
        What could not be measured (``require_wheelbase=False``), with the reason.
    """

    height_mm: float
    length_mm: float
    wheelbase_mm: float
    floor: Plane
    side: Plane
    axis_ref: np.ndarray
    T_ref_measure: np.ndarray
    uwh: np.ndarray
    floor_mask: np.ndarray
    vehicle_mask: np.ndarray
    side_mask: np.ndarray
    top_mask: np.ndarray
    end_masks: tuple
    ends_u_m: tuple
    wheels: tuple
    wheel_centres_ref: np.ndarray
    tyre_wheelbase_mm: float = float("nan")
    tyres: tuple = ()
    notes: tuple = ()


CLUSTER_CELL_M = 0.05        # voxels of the vehicle's connected part


def _main_cluster(P: np.ndarray, mask: np.ndarray, cell_m: float = CLUSTER_CELL_M) -> np.ndarray:
    """``mask`` kept only on its largest 26-connected part of ``cell_m`` voxels: the vehicle,
    without stray points (a flying pixel at a depth edge, the patch of floor a slightly
    miscalibrated sensor puts above the others' floor) that would set its length."""
    idx = np.nonzero(mask)[0]
    if idx.size == 0:
        return mask
    q = np.floor(P[idx] / cell_m).astype(np.int64)
    lo = np.percentile(q, 0.5, axis=0).astype(np.int64) - 20
    hi = np.percentile(q, 99.5, axis=0).astype(np.int64) + 20
    inside = np.all((q >= lo) & (q <= hi), axis=1)
    g = q[inside] - lo
    occ = np.zeros(tuple(hi - lo + 1), dtype=bool)
    occ[tuple(g.T)] = True
    labels, n = ndimage.label(occ, structure=np.ones((3, 3, 3), bool))
    if n <= 1:
        out = np.zeros_like(mask)
        out[idx[inside]] = True
        return out
    lab = labels[tuple(g.T)]
    biggest = np.argmax(np.bincount(lab, minlength=n + 1)[1:]) + 1
    out = np.zeros_like(mask)
    out[idx[inside][lab == biggest]] = True
    return out


def _side_plane(points: np.ndarray, up: np.ndarray, sensors: np.ndarray, seed: int) -> Plane:
    """The vertical plane (normal ⊥ ``up``) holding the most of ``points`` (N, 3): RANSAC on
    two points (with ``up`` they span a vertical plane), counted on 5000 of them, then a line
    fit in the floor plane to its inliers' horizontal positions (so it stays vertical). Its
    normal points away from ``sensors`` (S, 3)."""
    rng = np.random.default_rng(seed)
    sub = points[rng.choice(len(points), size=min(len(points), SIDE_SAMPLE), replace=False)]
    pairs = rng.integers(0, len(sub), size=(SIDE_HYPOTHESES, 2))
    n = np.cross(sub[pairs[:, 1]] - sub[pairs[:, 0]], up)
    norm = np.linalg.norm(n, axis=1)
    ok = norm > 1e-6
    n, p0 = n[ok] / norm[ok, None], sub[pairs[ok, 0]]
    best, best_count = None, -1
    for k in range(0, len(n), 256):              # (hypotheses × points) in pieces: bounded memory
        nn, pp = n[k:k + 256], p0[k:k + 256]
        count = (np.abs(sub @ nn.T - np.einsum("ij,ij->i", nn, pp)) < SIDE_INLIER_M).sum(0)
        i = int(np.argmax(count))
        if count[i] > best_count:
            best_count, best = count[i], (nn[i], -float(nn[i] @ pp[i]))
    normal, d = best
    for _ in range(3):
        on = np.abs(points @ normal + d) < SIDE_INLIER_M
        q = points[on] - np.outer(points[on] @ up, up)
        c = q.mean(0)
        along = np.linalg.svd(q - c, full_matrices=False)[2][0]
        normal = unit(np.cross(along - (along @ up) * up, up))
        d = -float(normal @ c)
    if np.mean(sensors @ normal + d) > 0:
        normal, d = -normal, -d
    on = np.abs(points @ normal + d) < SIDE_INLIER_M
    return Plane(normal, d, int(on.sum()), float(np.sqrt(np.mean((points[on] @ normal + d) ** 2))))


def _end_faces(P: np.ndarray, u: np.ndarray, axis: np.ndarray) -> list[tuple[float, np.ndarray]]:
    """The two ends along u of the vehicle points ``P`` (N, 3) with coordinates ``u`` (N,):
    per end (low, high), the median u of the points within 10 cm inside the extreme whose
    normal (from their 30 nearest neighbours) is within 30° of ``axis``, and their indices.
    The extremes are the 0.05 % and 99.95 % quantiles, so that a few stray points beyond an
    end do not move the window."""
    o3d = open3d()
    ends = []
    for name, sign, extreme in (("low", -1.0, np.quantile(u, END_QUANTILE)),
                                ("high", 1.0, np.quantile(u, 1.0 - END_QUANTILE))):
        near = np.nonzero(sign * (u - extreme) > -END_WINDOW_M)[0]
        face = near[:0]
        if len(near) >= END_NEIGHBOURS:
            pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(P[near]))
            pc.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(END_NEIGHBOURS))
            face = near[np.abs(np.asarray(pc.normals) @ axis) >= np.cos(np.radians(END_NORMAL_DEG))]
        if len(face) < MIN_END_POINTS:
            raise MeasurementError(f"length: expected an end face (≥ {MIN_END_POINTS} points whose normal is "
                                   f"within {END_NORMAL_DEG:g}° of the long axis) at the {name} end, found "
                                   f"{len(face)} among {len(near)} points there")
        ends.append((float(np.median(u[face])), face))
    return ends


FLOOR_BAND_M = 0.03           # with a given floor plane, the points this close to it are "the floor"


def measure_vehicle(cloud: FusedCloud, up=None, seed: int = 0, require_wheelbase: bool = True,
                    floor: Plane | None = None) -> VehicleMeasurement:
    """Height, length and wheelbase of the vehicle in a fused cloud (no truth used).

    Parameters
    ----------
    cloud : FusedCloud
        The fused scan: the floor and one vehicle, the sensors along one side of it and beyond
        its ends (other objects in view are not told apart from the vehicle).
    up : array_like (3,) or None
        "Up" in the reference frame as the mounting suggests; None: from the sensors' poses
        (:func:`fusion.floor.up_hint`). The floor's fit refines it.
    seed : int
        Seed of the side plane's RANSAC (the same seed, the same result).
    require_wheelbase : bool
        Raise when the two wheel arches are not found (default); False: return the height and
        length with the wheelbase NaN, no wheels, and the reason in ``notes`` (a badly
        calibrated cloud can still be measured in part).
    floor : fusion.floor.Plane or None
        The floor in the cloud's reference frame, normal up: the floor calibration's
        (:class:`fusion.floor_file.FloorCalibration` ``.plane``, fitted to the empty bay with
        the same rig). None: the floor is fitted to the scan's own floor points (``up`` is the
        hint for that; with a plane given, ``up`` is not used).

    Returns
    -------
    VehicleMeasurement

    Raises
    ------
    FusionInputError
        If ``cloud`` is not a FusedCloud.
    MeasurementError
        When a step finds nothing to measure: no floor, too few points above it, no end face,
        fewer than two wheel arches; the message names the step and what it found.
    """
    if not isinstance(cloud, FusedCloud):
        raise FusionInputError(f"measure_vehicle expects a FusedCloud, found {type(cloud).__name__}")
    P = cloud.points
    if floor is None:
        floor, floor_mask = floor_plane(cloud, up)
    elif isinstance(floor, Plane):
        floor_mask = np.abs(floor.distance(P)) < FLOOR_BAND_M
    else:
        raise FusionInputError(f"floor: expected a fusion.floor.Plane in the cloud's reference frame "
                               f"({cloud.reference}) or None, found {type(floor).__name__}")
    n_up = floor.normal
    h = floor.distance(P)
    vehicle = h > np.maximum(VEHICLE_CLEARANCE_M, 4.0 * DepthModel.sigma_z_m(cloud.z_sensor_m))
    if vehicle.sum() < MIN_VEHICLE_POINTS:
        raise MeasurementError(f"vehicle: expected at least {MIN_VEHICLE_POINTS} points above the floor, "
                               f"found {int(vehicle.sum())}")
    vehicle = _main_cluster(P, vehicle)
    sensors = np.array([np.asarray(cloud.T_ref_sensor[s])[:3, 3] for s in cloud.sensor_names])
    side = _side_plane(P[vehicle], n_up, sensors, seed)
    w_dir = side.normal
    axis = unit(np.cross(w_dir, n_up))   # (u, w, h) right-handed: u to the sensors' right
    # origin: the reference camera's foot on the floor, moved into the side plane (then to the
    # middle of the length, below)
    o = -floor.d * n_up
    o = o - side.distance(o) * side.normal

    def coords(X):
        return np.column_stack([(X - o) @ axis, (X - o) @ w_dir, floor.distance(X)])

    uwh = coords(P)
    side_mask = vehicle & (np.abs(side.distance(P)) < SIDE_BAND_M)
    vi = np.nonzero(vehicle)[0]
    height_m = float(np.quantile(uwh[vi, 2], TOP_QUANTILE))
    (u_lo, f_lo), (u_hi, f_hi) = _end_faces(P[vi], uwh[vi, 0], axis)

    # the arches' edges from face-on views only: a point is placed across its ray by its pixel
    # (≈ 4 mm at 2.3 m) and along it by its depth (σ ≈ 1 cm, levels 1–3 cm apart); an oblique
    # view (the end sensors) puts that depth error along the side, into the arch's outline
    rays = P - sensors[cloud.sensor_index]
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    face_on = np.abs(rays @ side.normal) >= np.cos(np.radians(FACE_ON_DEG))
    depth = side.distance(P)                      # behind the side plane, into the vehicle
    si = np.nonzero(vehicle & face_on & (depth > -ARCH_NEAR_M) & (depth < ARCH_FAR_M))[0]
    arches = wheel_arches(uwh[si, 0], depth[si], uwh[si, 2], height_m)
    notes = []
    if len(arches) < 2:
        why = (f"wheelbase: expected two wheel arches along the side, found {len(arches)} "
               f"({len(si)} face-on side points)")
        if require_wheelbase:
            raise MeasurementError(why)
        notes.append(why)
        arches = []
    if len(arches) > 2:              # the two with the longest edges (a gap in the panel is smaller)
        arches = sorted(sorted(arches, key=lambda a: -len(a.edge_uh))[:2], key=lambda a: a.u_m)

    mid = 0.5 * (u_lo + u_hi)
    o = o + mid * axis
    uwh[:, 0] -= mid
    wheels = tuple(Arch(a.u_m - mid, a.h_m, a.radius_m, a.rms_mm, a.edge_uh - [mid, 0.0]) for a in arches)
    # the cross-check from the tyres' own points (None where a tyre has too few)
    tyres = []
    for a in wheels:
        try:
            tyres.append(tyre_circle(uwh[:, 0], depth, uwh[:, 2], a)[:3])
        except ValueError:
            tyres.append(None)
    tyre_wb = abs(tyres[1][0] - tyres[0][0]) * 1e3 if len(tyres) == 2 and all(tyres) else float("nan")
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = axis, w_dir, n_up, o

    def mask(idx):
        m = np.zeros(len(P), bool)
        m[idx] = True
        return m

    return VehicleMeasurement(
        height_mm=height_m * 1e3, length_mm=(u_hi - u_lo) * 1e3,
        wheelbase_mm=abs(wheels[1].u_m - wheels[0].u_m) * 1e3 if wheels else float("nan"),
        tyre_wheelbase_mm=tyre_wb, tyres=tuple(tyres), notes=tuple(notes),
        floor=floor, side=side, axis_ref=axis, T_ref_measure=T, uwh=uwh,
        floor_mask=floor_mask, vehicle_mask=vehicle, side_mask=side_mask,
        top_mask=vehicle & (uwh[:, 2] >= height_m - TOP_BAND_M),
        end_masks=(mask(vi[f_lo]), mask(vi[f_hi])), ends_u_m=(u_lo - mid, u_hi - mid), wheels=wheels,
        wheel_centres_ref=np.array([o + a.u_m * axis + a.h_m * n_up for a in wheels]).reshape(-1, 3))
