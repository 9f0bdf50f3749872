"""Layout analysis: what a rig of Kinects would see of a vehicle, before anything is mounted.

For a rig (poses and lens models) and a vehicle (built in or a mesh), on points sampled evenly
over the vehicle's surface:

* **views** — which surface points each sensor sees: inside its IR image, not hidden by the
  vehicle itself (a Mitsuba ray from the camera reaches the point), not at a grazing angle
  (≤ ``MAX_INCIDENCE_DEG``), and whether its depth z lies in the working range (paper §4.1:
  0.8–3 m, where the Kinect "performs properly");
* **coverage** — the share of the reachable surface seen in range by at least one sensor, per
  face of the vehicle (its sides, ends, top and wheels; the underside, facing the floor, is
  reported apart as unreachable) and per number of sensors;
* **overlaps** — for each pair, the surface both see in range: its area and its size (extent
  along its longest horizontal direction; the paper wants 0.5–1 m between neighbours);
* **board positions** — where the calibration board can stand (empty bay) so that both sensors
  of a pair see the whole sheet, and if nowhere, why (:func:`planner.overlap.board_positions`:
  the calibration's own definition and range, not the working range above);
* **interference** — the share of what one sensor measures that another's projector lights; the
  graph of pairs above ``INTERFERENCE_SHARE`` and its time slots (:mod:`sim.time_slots`);
* **depth noise** — σ(z) (:meth:`calib.kinect.DepthModel.sigma_z_m`) on each point from the best
  sensor that sees it; the predicted measurement errors are built on it
  (``planner.prediction``).

Surface: what can return depth. Clear glass and lamp lenses pass the IR (no depth: paper §4.4),
and what lies behind them, with an IR albedo under ``MIN_DEPTH_ALBEDO``, returns too little, so
both are left out of the surface (they stay in the ray caster, which hides what is behind them).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from calib.kinect import DepthModel
from calib.rig import Rig
from calib.transforms import invert_T, transform_points
from scenes.geometry import SceneObject
from scenes.targets import PAPER_BOARD, Checkerboard
from scenes.triangles import object_triangles
from planner.errors import LayoutError
from planner.overlap import board_positions
from sim.time_slots import time_slots
from calib.errors import ModelError
from planner.placements import placements_summary, recommend_placements
from scenes.scene import Scene
from scenes.vehicles import (ARCH_GAP_M, MESH_UNITS_M, VEHICLES, VehicleSpec, build_vehicle, load_vehicle_mesh,
                             vehicle_truth)
from sim.raycast import IR_PASS_TRANSMISSION, MitsubaScene

__all__ = ["WORKING_RANGE_M", "OVERLAP_WANTED_M", "MAX_INCIDENCE_DEG", "SAMPLE_SPACING_M", "FACES",
           "UNREACHABLE_FACES",
           "VehicleGeometry", "vehicle_geometry", "SensorView", "sensor_views",
           "PairOverlap", "InView", "SensorReport", "LayoutAnalysis",
           "analyse_layout"]

#: Paper §4.1: depth readings in 0.8–3 m, "the range where Kinect performs properly".
WORKING_RANGE_M = (0.8, 3.0)
#: Paper §4.1: "an overlapping area of 0.5 m to 1 m between contiguous sensors".
OVERLAP_WANTED_M = (0.5, 1.0)
#: A surface seen more obliquely than this (angle between ray and normal) gives no usable depth:
#: the projected dots stretch beyond the correlation window.
MAX_INCIDENCE_DEG = 75.0
#: Surface samples are this far apart (m) on average.
SAMPLE_SPACING_M = 0.03
#: Surfaces with less IR albedo than this return no depth (the cabin behind glass, 0.01).
MIN_DEPTH_ALBEDO = 0.05
#: A sample is visible when the ray from the camera hits nothing this much (m, + 1e-4·distance)
#: before it (float32 ray distances).
VISIBILITY_TOL_M = 0.004
#: Two sensors interfere when one's projector lights at least this share of what the other
#: measures (area of its in-range surface).
INTERFERENCE_SHARE = 0.01
#: A projector's dots are taken to reach this far (m): the scan measured depth lost to a pattern
#: from 4–5 m away (docs/experiment.md, K1 on K3 and K4).
PROJECTOR_REACH_M = 5.0
#: A pair's overlap counts (the two are neighbours) from this area (m²).
MIN_OVERLAP_AREA_M2 = 0.01
#: What the measurement needs (fusion.measure): each end seen on at least this share of its area;
#: a wheel arch's lip (``ARCH_LIP_M`` beyond the tyre) seen face-on (ray within ``FACE_ON_DEG`` of
#: the normal) on at least this share, front and rear on one side, for the wheelbase.
MIN_END_SHARE = 0.10
MIN_ARCH_SHARE = 0.5
ARCH_LIP_M = 0.12
FACE_ON_DEG = 45.0
WHEEL_NAMES = ("front left", "front right", "rear left", "rear right")
#: Faces of the vehicle: the wheels (tyres, and the arch interiors around them) by where they are,
#: the rest by the direction of the surface normal in the vehicle's frame (within 45° of ±y, ±x,
#: +z; "underside" within 45° of −z; "other" the oblique rest).
FACES = ("side −y", "side +y", "end +x", "end −x", "top", "wheels", "underside", "other")
#: Faces no sensor standing on the floor can see: facing it. Coverage counts the rest, the
#: reachable surface, and reports these apart.
UNREACHABLE_FACES = ("underside",)
#: A body sample within this distance (m) of a wheel's axis beyond the arch's radius (tyre radius
#: + ``scenes.vehicles.ARCH_GAP_M``), and not facing sideways, is the arch's interior.
ARCH_INTERIOR_MARGIN_M = 0.03
#: A vehicle mesh's longest side must lie in this (m): a car in millimetres is 4300 "m" long.
PLAN_VEHICLE_LENGTH_M = (0.5, 20.0)
#: Half the width of a Kinect v1's housing (m; it is 28 cm wide): another sensor whose centre
#: comes within this of a ray hides what lies behind it on that ray.
KINECT_HALF_WIDTH_M = 0.14


# --------------------------------------------------------------------------- the vehicle


@dataclass(eq=False)
class VehicleGeometry:
    """A vehicle for planning: its objects, its surface samples and its true dimensions.

    Attributes
    ----------
    name : str
    objects : tuple of SceneObject
        Every object of the vehicle (glass included: the ray caster needs it).
    points, normals : ndarray (N, 3)
        Surface samples in the world (m) and their unit normals (as the mesh orients them).
    area_m2 : ndarray (N,)
        Surface area each sample stands for (m²).
    face : ndarray (N,) int8
        Index into :data:`FACES`.
    reachable : ndarray (N,) bool
        Not on a face of :data:`UNREACHABLE_FACES` (property).
    height_m, length_m, width_m : float
        Height above the floor (z = 0), length and width: a spec's (bumper to bumper), a mesh's
        extents along z, x and y.
    wheelbase_m : float
        The spec's wheelbase; NaN for a mesh file (unknown).
    x_range_m : (float, float)
        Its lowest and highest world x (the ends).
    footprint_xy : ndarray (K, 2)
        Convex hull of the vehicle seen from above (closed polygon's vertices, world x, y).
    wheel_centres_m : ndarray (4, 3) or None
        A spec's wheel centres in the world (front left, front right, rear left, rear right);
        None for a mesh file. ``wheel_radius_m`` their radius (NaN for a mesh).
    two_sided : ndarray (N,) bool or None
        Samples whose normal cannot be trusted to point out of the vehicle (an open mesh: a
        sheet has no inside), so they count as seen from either side; None: none (every
        depth-returning mesh closed, its normals turned outward).
    """

    name: str
    objects: tuple
    points: np.ndarray
    normals: np.ndarray
    area_m2: np.ndarray
    face: np.ndarray
    height_m: float
    length_m: float
    width_m: float
    wheelbase_m: float
    x_range_m: tuple
    footprint_xy: np.ndarray
    spacing_m: float = SAMPLE_SPACING_M
    wheel_centres_m: np.ndarray | None = None
    wheel_radius_m: float = float("nan")
    two_sided: np.ndarray | None = None
    _mscene: object = field(default=None, repr=False)

    def __len__(self) -> int:
        return len(self.points)

    def __getstate__(self):
        # the Mitsuba scene does not pickle (a Dask worker builds its own)
        d = dict(self.__dict__)
        d["_mscene"] = None
        return d

    @property
    def total_area_m2(self) -> float:
        """The sampled surface's area (m²), the sum of the samples' areas."""
        return float(self.area_m2.sum())

    @property
    def reachable(self) -> np.ndarray:
        """(N,) bool: samples on a face a sensor on the floor can see (not :data:`UNREACHABLE_FACES`)."""
        return ~np.isin(self.face, [FACES.index(f) for f in UNREACHABLE_FACES])

    @property
    def reachable_area_m2(self) -> float:
        """The reachable surface's area (m²): the denominator of every coverage share."""
        return float(self.area_m2[self.reachable].sum())

    def face_area_m2(self) -> dict:
        """Face → its area (m²), the faces that have samples, in :data:`FACES` order."""
        return {f: float(self.area_m2[self.face == i].sum()) for i, f in enumerate(FACES)
                if np.any(self.face == i)}

    def mitsuba_scene(self):
        """The vehicle in Mitsuba's IR band (built on first use, once per process)."""
        if self._mscene is None:
            self._mscene = MitsubaScene(Scene(tuple(self.objects), ()), "nir")
        return self._mscene

    def inside(self, p: np.ndarray, clearance_m: float = 0.0) -> bool:
        """Whether world point ``p`` (3,) stands within the footprint (grown by ``clearance_m``)
        and not above the vehicle's top."""
        if p[2] > self.height_m + clearance_m:
            return False
        return _distance_outside_polygon(self.footprint_xy, p[:2]) <= clearance_m


def _distance_outside_polygon(poly: np.ndarray, q: np.ndarray) -> float:
    """Distance (m) from ``q`` (2,) to a convex polygon (K, 2, counter-clockwise); 0 inside."""
    a, b = poly, np.roll(poly, -1, axis=0)
    e = b - a
    cross = e[:, 0] * (q[1] - a[:, 1]) - e[:, 1] * (q[0] - a[:, 0])
    if np.all(cross >= 0):
        return 0.0
    t = np.clip(np.einsum("ij,ij->i", q - a, e) / np.maximum(np.einsum("ij,ij->i", e, e), 1e-18), 0, 1)
    return float(np.min(np.linalg.norm(a + t[:, None] * e - q, axis=1)))


def _depth_surface(obj: SceneObject) -> bool:
    m = obj.material
    return m.nir_transmission < IR_PASS_TRANSMISSION and m.nir_albedo >= MIN_DEPTH_ALBEDO


def _sample_triangles(V: np.ndarray, F: np.ndarray, spacing_m: float, rng: np.random.Generator):
    """Points spread over triangles at ≈ one per spacing² (stratified by triangle), their face
    normals and the area each stands for."""
    A, B, C = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    cr = np.cross(B - A, C - A)
    area = 0.5 * np.linalg.norm(cr, axis=1)
    keep = area > 1e-12
    A, B, C, cr, area = A[keep], B[keep], C[keep], cr[keep], area[keep]
    n = np.floor(area / spacing_m ** 2 + rng.random(len(area))).astype(np.int64)
    tri = np.repeat(np.arange(len(area)), n)
    r1, r2 = np.sqrt(rng.random(len(tri))), rng.random(len(tri))
    p = (1 - r1)[:, None] * A[tri] + (r1 * (1 - r2))[:, None] * B[tri] + (r1 * r2)[:, None] * C[tri]
    nrm = cr[tri] / (2 * area[tri])[:, None]
    w = np.full(len(tri), area.sum() / max(len(tri), 1))
    return p, nrm, w


def _outward(V: np.ndarray, F: np.ndarray) -> bool | None:
    """Whether a mesh's triangles wind so that their normals point out of it: True, False
    (wound inward), or None when it is not closed (no inside to point away from)."""
    import trimesh
    m = trimesh.Trimesh(V, F, process=True)
    if not m.is_watertight:
        return None
    A, B, C = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    return bool(np.einsum("ij,ij->i", A, np.cross(B, C)).sum() >= 0.0)   # signed volume


def _faces(normals: np.ndarray, R_world_vehicle: np.ndarray, wheel: np.ndarray) -> np.ndarray:
    """Face index (:data:`FACES`) of each sample: ``wheel`` (N,) bool first, the rest by normal."""
    n = normals @ R_world_vehicle            # into the vehicle's frame
    face = np.full(len(n), FACES.index("other"), np.int8)
    cos45 = np.cos(np.radians(45.0))
    face[n[:, 2] >= cos45] = FACES.index("top")
    face[n[:, 2] <= -cos45] = FACES.index("underside")
    face[n[:, 1] <= -cos45] = FACES.index("side −y")
    face[n[:, 1] >= cos45] = FACES.index("side +y")
    face[n[:, 0] >= cos45] = FACES.index("end +x")
    face[n[:, 0] <= -cos45] = FACES.index("end −x")
    face[wheel] = FACES.index("wheels")
    return face


def _arch_interior(points: np.ndarray, normals: np.ndarray, centres: np.ndarray, axis: np.ndarray,
                   arch_radius_m: float) -> np.ndarray:
    """(N,) bool: samples (world, m) within ``arch_radius_m`` + :data:`ARCH_INTERIOR_MARGIN_M` of a
    wheel's axis (``centres`` (4, 3), ``axis`` (3,) the vehicle's y in the world) whose normal is
    not within 45° of the axis: the arch's liner and the body's underside over the tyre, not the
    side panel around the arch."""
    out = np.zeros(len(points), bool)
    cos45 = np.cos(np.radians(45.0))
    sideways = np.abs(normals @ axis) >= cos45
    for c in centres:
        d = points - c
        radial = d - np.outer(d @ axis, axis)
        out |= (np.linalg.norm(radial, axis=1) <= arch_radius_m + ARCH_INTERIOR_MARGIN_M) & ~sideways
    return out


def _check_mesh_size(path, ext_m: np.ndarray, units: str) -> None:
    """Refuse a mesh whose longest side (``ext_m`` (3,), m after scaling by ``units``) is outside
    :data:`PLAN_VEHICLE_LENGTH_M`, naming the units that would fit."""
    size = float(np.max(ext_m))
    lo, hi = PLAN_VEHICLE_LENGTH_M
    if np.isfinite(size) and lo <= size <= hi:
        return
    raw = size / MESH_UNITS_M[units]
    fits = [u for u, f in MESH_UNITS_M.items() if u != units and lo <= raw * f <= hi]
    what = {"mm": "millimetres", "cm": "centimetres", "m": "metres"}
    hint = f": is the mesh in {what[fits[0]]}? use --mesh-units {fits[0]}" if fits else ""
    dims = " × ".join(f"{e:.4g}" for e in ext_m)
    raise LayoutError(f"vehicle mesh file '{path}' (--mesh-units {units}): expected a vehicle {lo:g}–{hi:g} m long, "
                      f"found {size:.4g} m long ({dims} m along x, y, z){hint}")


def vehicle_geometry(vehicle, spacing_m: float = SAMPLE_SPACING_M, T_world_vehicle: np.ndarray | None = None,
                     seed: int = 0, mesh_units: str = "m") -> VehicleGeometry:
    """The vehicle for planning, with surface samples ``spacing_m`` apart.

    Parameters
    ----------
    vehicle : str, VehicleSpec, path or sequence of SceneObject
        ``"car"`` / ``"van"`` (built in), a :class:`scenes.vehicles.VehicleSpec`, the path of a
        mesh file (metres, x along the vehicle, z up, standing on z = 0) or objects already built.
    spacing_m : float
        Mean distance between samples (m).
    T_world_vehicle : ndarray (4, 4) or None
        Where a built-in or spec vehicle (or a mesh) stands; None: centred on the world origin.
    seed : int
        Seeds the sampling (the same seed, the same samples).
    mesh_units : str
        A mesh file's length unit: "m", "cm" or "mm" (``scenes.vehicles.MESH_UNITS_M``).

    Raises
    ------
    LayoutError
        An unknown vehicle name, an unreadable mesh, a mesh whose size is no vehicle's in its
        units (:data:`PLAN_VEHICLE_LENGTH_M`, with a hint of the units that fit), or no surface
        that returns depth.
    """
    from pathlib import Path

    if not spacing_m > 0:
        raise LayoutError(f"surface sample spacing: expected a positive distance (m), found {spacing_m}")
    T = np.eye(4) if T_world_vehicle is None else np.asarray(T_world_vehicle, dtype=np.float64)
    wheelbase, spec = float("nan"), None
    if isinstance(vehicle, str) and vehicle in VEHICLES:
        vehicle = VEHICLES[vehicle]
    if isinstance(vehicle, VehicleSpec):
        spec = vehicle
        name, objects, wheelbase = vehicle.name, build_vehicle(vehicle, T), float(vehicle.wheelbase)
    elif isinstance(vehicle, (str, Path)):
        p = Path(vehicle)
        if not p.suffix:
            raise LayoutError(f"vehicle '{vehicle}': expected one of the built-in vehicles {sorted(VEHICLES)} "
                              f"or the path of a mesh file (OBJ, PLY, STL, GLB)")
        try:
            obj, dims = load_vehicle_mesh(p, T=T, units=mesh_units, length_range_m=None)
        except ModelError as e:
            raise LayoutError(str(e)) from e
        _check_mesh_size(p, np.array([dims.length_m, dims.width_m, dims.height_m]), mesh_units)
        name, objects = obj.name, [obj]
    else:
        objects = list(vehicle)
        if not objects or not all(isinstance(o, SceneObject) for o in objects):
            raise LayoutError(f"vehicle: expected a name, a VehicleSpec, a mesh path or scene objects, found "
                              f"{type(vehicle).__name__}")
        name = objects[0].name.split("_")[0]
    rng = np.random.default_rng(seed)
    pts, nrm, area, allv, tyre, open_ = [], [], [], [], [], []
    for obj in objects:
        V, F = object_triangles(obj)
        allv.append(V)
        if not _depth_surface(obj):
            continue
        p, n, w = _sample_triangles(V, F, spacing_m, rng)
        # a sample counts as seen only from the side its normal faces: normals out of a closed
        # mesh (turned if it winds inward); an open mesh's samples are seen from both sides
        out = _outward(V, F)
        pts.append(p), nrm.append(n if out is not False else -n), area.append(w)
        open_.append(np.full(len(p), out is None))
        # a built-in vehicle's tyres are objects of their own ("<name>_tyre_fl", ...)
        tyre.append(np.full(len(p), spec is not None and "_tyre_" in obj.name))
    if not pts or sum(len(p) for p in pts) == 0:
        raise LayoutError(f"vehicle '{name}': no surface that returns depth (every object is glass or "
                          f"darker than IR albedo {MIN_DEPTH_ALBEDO})")
    P, N, W = np.concatenate(pts), np.concatenate(nrm), np.concatenate(area)
    two_sided = np.concatenate(open_)
    Vall = np.concatenate(allv)
    from scipy.spatial import ConvexHull
    hull = ConvexHull(Vall[:, :2])
    lo, hi = Vall.min(0), Vall.max(0)
    # a spec's dimensions are the truth a measurement is held to (its lamp lenses stand a few mm
    # proud of the bumpers, outside the bumper-to-bumper length); a mesh's are its extents
    dims = (float(spec.height), float(spec.length), float(spec.width)) if spec is not None else \
        (float(hi[2]), float(hi[0] - lo[0]), float(hi[1] - lo[1]))
    wheels = vehicle_truth(spec, T).wheel_centres_world if spec is not None else None
    # the wheels: a spec's tyres and arch interiors; a mesh's are not told apart (no face of its own)
    wheel = np.concatenate(tyre)
    if wheels is not None:
        wheel |= _arch_interior(P, N, wheels, T[:3, 1], float(spec.wheel_radius) + ARCH_GAP_M)
    return VehicleGeometry(name, tuple(objects), P, N, W, _faces(N, T[:3, :3], wheel), *dims, wheelbase,
                           (float(lo[0]), float(hi[0])), Vall[hull.vertices, :2].copy(), spacing_m, wheels,
                           float(spec.wheel_radius) if spec is not None else float("nan"),
                           two_sided if two_sided.any() else None)


# --------------------------------------------------------------------------- what each sensor sees


@dataclass(eq=False)
class SensorView:
    """What one sensor sees of the surface samples (N,).

    Attributes
    ----------
    name : str
    seen : (N,) bool
        In its IR image, unhidden, not grazing (any depth).
    z_m : (N,) float
        Depth along its optical axis (m); NaN where not ``seen``.
    in_range : (N,) bool
        ``seen`` with z inside the working range.
    incidence_deg : (N,) float
        Angle between its ray and the surface normal (degrees); NaN where not ``seen``.
    """

    name: str
    seen: np.ndarray
    z_m: np.ndarray
    in_range: np.ndarray
    incidence_deg: np.ndarray


def _facing_cos(vg: VehicleGeometry, dirs: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """cos of the angle between the rays ``dirs`` (M, 3, unit, from the viewer to the samples
    ``idx``) reversed and the samples' normals: negative for a sample facing away from the
    viewer (its back: never seen), as its absolute value for a two-sided sample."""
    cos = -np.einsum("ij,ij->i", dirs, vg.normals[idx])
    if vg.two_sided is not None:
        ts = vg.two_sided[idx]
        cos[ts] = np.abs(cos[ts])
    return cos


def _visible_from(vg: VehicleGeometry, origins: list, candidates: list) -> list:
    """Per viewpoint ``origins[i]`` (3,), which of the samples ``candidates[i]`` (indices) a ray
    from it reaches unhidden, and the cos of the incidence angle (negative: the sample faces
    away): one Mitsuba cast for all."""
    if not candidates:
        return []
    sizes = [len(c) for c in candidates]
    idx = np.concatenate(candidates).astype(np.int64)
    O = np.repeat(np.asarray(origins, dtype=np.float64), sizes, axis=0)
    d = vg.points[idx] - O
    dist = np.linalg.norm(d, axis=1)
    dirs = d / np.maximum(dist, 1e-12)[:, None]
    cos = _facing_cos(vg, dirs, idx)
    vis = np.zeros(len(idx), bool)
    if len(idx):
        hits = vg.mitsuba_scene().cast(O, dirs)
        vis = hits.t >= dist - (VISIBILITY_TOL_M + 1e-4 * dist)
    cuts = np.cumsum(sizes)[:-1]
    return list(zip(np.split(vis, cuts), np.split(cos, cuts)))


def sensor_views(rig: Rig, vg: VehicleGeometry, range_m=WORKING_RANGE_M,
                 max_incidence_deg: float = MAX_INCIDENCE_DEG) -> dict[str, SensorView]:
    """Per sensor of ``rig``, what it sees of ``vg``'s surface (see :class:`SensorView`)."""
    out = {}
    cos_max = np.cos(np.radians(max_incidence_deg))
    n = len(vg)
    cams, origins, cands = [], [], []
    for name in rig.names:
        k = rig.kinect(name).ir
        T = rig.T_world_sensor(name)
        pc = transform_points(invert_T(T), vg.points)
        with np.errstate(invalid="ignore"):
            in_img = (pc[:, 2] > 0) & k.contains(k.project(pc))
        # grazing and back-facing samples are out whatever hides them: test them before casting rays
        d = vg.points - T[:3, 3]
        in_img &= _facing_cos(vg, d / np.linalg.norm(d, axis=1)[:, None], np.arange(n)) >= cos_max
        cams.append(pc)
        origins.append(T[:3, 3])
        cands.append(np.nonzero(in_img)[0])
    for name, pc, idx, (vis, cos) in zip(rig.names, cams, cands, _visible_from(vg, origins, cands)):
        ok = vis & (cos >= cos_max)
        seen = np.zeros(n, bool)
        seen[idx[ok]] = True
        z = np.full(n, np.nan)
        z[seen] = pc[seen, 2]
        inc = np.full(n, np.nan)
        inc[idx[ok]] = np.degrees(np.arccos(np.clip(cos[ok], -1, 1)))
        with np.errstate(invalid="ignore"):
            in_range = seen & (z >= range_m[0]) & (z <= range_m[1])
        out[name] = SensorView(name, seen, z, in_range, inc)
    return out


# --------------------------------------------------------------------------- pairs


@dataclass(frozen=True)
class PairOverlap:
    """The surface two sensors both see within range.

    ``size_m``: its extent along its longest horizontal direction (m); ``area_m2`` its area."""

    a: str
    b: str
    area_m2: float
    size_m: float

    @property
    def neighbours(self) -> bool:
        """True when the overlap is large enough (``MIN_OVERLAP_AREA_M2``) for the pair to be calibrated together."""
        return self.area_m2 >= MIN_OVERLAP_AREA_M2


def _overlap(vg: VehicleGeometry, a: SensorView, b: SensorView) -> PairOverlap:
    both = a.in_range & b.in_range
    area = float(vg.area_m2[both].sum())
    if both.sum() < 3:
        return PairOverlap(a.name, b.name, area, 0.0)
    xy = vg.points[both, :2]
    xy = xy - xy.mean(0)
    w, v = np.linalg.eigh(xy.T @ xy)
    u = xy @ v[:, -1]
    return PairOverlap(a.name, b.name, area, float(u.max() - u.min()))


@dataclass(frozen=True)
class InView:
    """Sensor ``sensor`` stands in the field of view of ``viewer``, ``z_m`` in front of it (its
    depth along ``viewer``'s optical axis, within the working range's far end) and not hidden
    from it by the vehicle; ``hidden_m2``: the surface ``viewer`` sees in range that ``sensor``'s
    housing stands in front of."""

    viewer: str
    sensor: str
    z_m: float
    hidden_m2: float

    def __str__(self) -> str:
        return (f"{self.sensor} stands in {self.viewer}'s view at {self.z_m:.2f} m"
                + (f" (in front of {self.hidden_m2:.2f} m² of what {self.viewer} sees)" if self.hidden_m2 >= 0.005
                   else ""))


def _sensors_in_view(rig: Rig, vg: VehicleGeometry, views: dict, range_m) -> list[InView]:
    """Every (viewer, sensor) where the sensor's housing stands in the viewer's image within the
    working range's far end, with nothing of the vehicle between them."""
    names = rig.names
    pos = {n: rig.T_world_sensor(n)[:3, 3] for n in names}
    pairs = []
    for a in names:
        k = rig.kinect(a).ir
        T_a_world = invert_T(rig.T_world_sensor(a))
        for b in names:
            if b == a:
                continue
            pc = transform_points(T_a_world, pos[b][None])[0]
            if not 0 < pc[2] <= range_m[1]:
                continue
            margin = -k.fx * KINECT_HALF_WIDTH_M / pc[2]      # the housing's edge may reach in
            with np.errstate(invalid="ignore"):
                if k.contains(k.project(pc[None]), margin_px=margin)[0]:
                    pairs.append((a, b, float(pc[2])))
    if not pairs:
        return []
    O = np.array([pos[a] for a, _, _ in pairs])
    d = np.array([pos[b] for _, b, _ in pairs]) - O
    dist = np.linalg.norm(d, axis=1)
    hits = vg.mitsuba_scene().cast(O, d / dist[:, None])
    out = []
    for (a, b, z), t, r in zip(pairs, hits.t, dist):
        if t < r:                     # the vehicle stands between them
            continue
        seen = views[a].in_range
        ray = vg.points[seen] - pos[a]
        L = np.linalg.norm(ray, axis=1)
        along = ray @ (pos[b] - pos[a]) / L
        off = np.sqrt(np.maximum(np.sum((pos[b] - pos[a]) ** 2) - along ** 2, 0.0))
        hid = (along > 0) & (along < L) & (off < KINECT_HALF_WIDTH_M)
        out.append(InView(a, b, z, float(vg.area_m2[seen][hid].sum())))
    return out


# --------------------------------------------------------------------------- interference


def _lit_share(rig: Rig, vg: VehicleGeometry, views: dict[str, SensorView]) -> dict[tuple[str, str], float]:
    """(a, b) → share of a's in-range surface area that b's projector lights."""
    origins, cands = [], []
    for b in rig.names:
        k = rig.kinect(b)
        T_proj = rig.T_world_sensor(b) @ k.T_ir_projector
        pc = transform_points(invert_T(T_proj), vg.points)
        with np.errstate(invalid="ignore"):
            cand = (pc[:, 2] > 0) & k.ir.contains(k.ir.project(pc)) & (np.linalg.norm(pc, axis=1) <= PROJECTOR_REACH_M)
        origins.append(T_proj[:3, 3])
        cands.append(np.nonzero(cand)[0])
    lit = {}
    for b, idx, (vis, cos) in zip(rig.names, cands, _visible_from(vg, origins, cands)):
        m = np.zeros(len(vg), bool)
        m[idx[vis & (cos > 0)]] = True          # a projector lights no surface from behind
        lit[b] = m
    out = {}
    for a in rig.names:
        ra = views[a].in_range
        total = float(vg.area_m2[ra].sum())
        for b in rig.names:
            if a != b:
                out[(a, b)] = float(vg.area_m2[ra & lit[b]].sum()) / total if total > 0 else 0.0
    return out


# --------------------------------------------------------------------------- the analysis


@dataclass(frozen=True)
class SensorReport:
    """One sensor's part: where it stands, the depths it sees, what it adds."""

    name: str
    position_m: tuple
    z_min_m: float            # nearest / median (of its pixels) / farthest depth it sees (NaN: none)
    z_median_m: float
    z_max_m: float
    in_range_share: float     # share of its depth readings (pixels) on the vehicle within the working range
    area_in_range_m2: float
    coverage: float           # share of the vehicle's reachable surface it sees in range
    only_here_m2: float       # surface no other sensor sees in range
    sigma_z_median_mm: float  # median σ(z) over what it sees in range


@dataclass(eq=False)
class LayoutAnalysis:
    """Everything :func:`analyse_layout` finds; ``problems`` lists warnings naming the sensors."""

    rig: Rig
    vehicle: VehicleGeometry
    range_m: tuple
    overlap_wanted_m: tuple
    views: dict
    sensors: dict                     # name → SensorReport
    overlaps: dict                    # (a, b) → PairOverlap, every pair in rig order
    boards: dict                      # (a, b) → BoardPositions, the neighbour pairs
    calibration_pairs: list           # the spanning tree (parent, child) from the reference
    unlinked: list                    # sensors no calibratable chain links to the reference
    lit_share: dict                   # (a, b) → share of a's surface b's projector lights
    interference_pairs: list
    slots: list
    count: np.ndarray                 # (N,) sensors that see each sample in range
    sigma_z_m: np.ndarray             # (N,) σ(z) of the best sensor; NaN where unseen
    coverage: float                   # share of the reachable surface's area seen (vehicle.reachable_area_m2)
    coverage_by_face: dict            # face → share of that face's area seen
    problems: list = field(default_factory=list)
    in_view: list = field(default_factory=list)          # InView: a sensor standing in another's view
    arches_face_on: dict = field(default_factory=dict)   # wheel → share of its arch lip seen face-on
    measurement_problems: list = field(default_factory=list)  # what the layout cannot measure, and why
    notes: list = field(default_factory=list)          # what the analysis cannot check (not a miss)
    min_coverage: float | None = None                  # the coverage wanted (share), if any
    _board_placements: dict | None = field(default=None, repr=False)

    @property
    def meets_every_constraint(self) -> bool:
        """True when the analysis found no problem (``problems``: every miss, in words)."""
        return not self.problems

    def face_seen_m2(self) -> dict:
        """Face → its area seen in range by at least one sensor (m²), in :data:`FACES` order."""
        return _seen_by_face_m2(self.vehicle, self.count > 0)

    @property
    def board_placements(self) -> dict:
        """(parent, child) → the recommended board placements (:class:`planner.placements.BoardPlacement`)
        for every pair of the calibration tree (:func:`planner.placements.recommend_placements`),
        worked out on first use (≈ 0.4 s a pair: a search's evaluations never ask)."""
        if self._board_placements is None:
            self._board_placements = {tuple(p): recommend_placements(self.rig, p) for p in self.calibration_pairs}
        return self._board_placements

    def overlap(self, a: str, b: str) -> PairOverlap:
        """The overlap of sensors ``a`` and ``b``, in either order."""
        return self.overlaps[(a, b)] if (a, b) in self.overlaps else self.overlaps[(b, a)]

    @property
    def neighbour_pairs(self) -> list[tuple[str, str]]:
        """The sensor pairs (a, b) whose overlap makes them neighbours, in rig order."""
        return [k for k, o in self.overlaps.items() if o.neighbours]

    def summary(self) -> dict:
        """The figures as plain numbers (for JSON and for comparing runs)."""
        return {
            "rig": self.rig.name, "vehicle": self.vehicle.name, "range_m": list(self.range_m),
            "coverage": self.coverage, "coverage_by_face": dict(self.coverage_by_face),
            "surface_area_m2": self.vehicle.total_area_m2,
            "reachable_area_m2": self.vehicle.reachable_area_m2,
            "unreachable_faces": list(UNREACHABLE_FACES),
            "face_area_m2": self.vehicle.face_area_m2(),
            "face_seen_m2": self.face_seen_m2(),
            "sensors": {n: {k: (list(v) if isinstance(v, tuple) else v) for k, v in s.__dict__.items()}
                        for n, s in self.sensors.items()},
            "overlaps": [{"pair": [o.a, o.b], "area_m2": o.area_m2, "size_m": o.size_m}
                         for o in self.overlaps.values() if o.neighbours],
            "boards": [{"pair": [p.a, p.b], "calibratable": p.calibratable, "positions": int(len(p.centres)),
                        "tried": p.tried, "why_not": p.why_not} for p in self.boards.values()],
            "calibration_pairs": [list(p) for p in self.calibration_pairs],
            "unlinked": list(self.unlinked),
            "interference_pairs": [list(p) for p in self.interference_pairs],
            "slots": [list(s) for s in self.slots],
            "sigma_z_median_mm": float(np.nanmedian(self.sigma_z_m) * 1e3) if np.any(self.count) else float("nan"),
            "problems": list(self.problems),
            "in_view": [{"viewer": v.viewer, "sensor": v.sensor, "z_m": v.z_m, "hidden_m2": v.hidden_m2}
                        for v in self.in_view],
            "arches_face_on": dict(self.arches_face_on),
            "measurement_problems": list(self.measurement_problems),
            "notes": list(self.notes), "min_coverage": self.min_coverage,
            "meets_every_constraint": self.meets_every_constraint,
            "board_placements": placements_summary(self.board_placements, self.rig),
        }


def _seen_by_face_m2(vg: VehicleGeometry, seen: np.ndarray) -> dict:
    """Face → the area (m²) of its samples ``seen`` ((N,) bool), the faces that have samples."""
    return {f: float(vg.area_m2[(vg.face == i) & seen].sum()) for i, f in enumerate(FACES) if np.any(vg.face == i)}


def _weighted_quantiles(values: np.ndarray, weights: np.ndarray, qs) -> list[float]:
    """Quantiles ``qs`` of ``values`` weighted by ``weights`` (NaN for no values); 0 and 1 give
    the smallest and the largest value."""
    if len(values) == 0:
        return [float("nan")] * len(qs)
    o = np.argsort(values)
    v, c = values[o], np.cumsum(weights[o])
    out = []
    for q in qs:
        if q <= 0:
            out.append(float(v[0]))
        elif q >= 1:
            out.append(float(v[-1]))
        else:
            out.append(float(v[min(np.searchsorted(c, q * c[-1]), len(v) - 1)]))
    return out


def _measurability(vg: VehicleGeometry, views: dict, by_face: dict) -> tuple[dict, list]:
    """Whether the layout sees what the measurement needs (``fusion.measure``): both ends, and for
    the wheelbase the front and rear wheel arches of one side face-on. Returns (wheel → share of
    its arch lip seen face-on, problems in words)."""
    problems = []
    for end in ("end +x", "end −x"):
        if by_face.get(end, 0.0) < MIN_END_SHARE:
            problems.append(f"the length cannot be measured: the {end} is seen on {100 * by_face.get(end, 0.0):.0f} % "
                            f"of its area (needs {100 * MIN_END_SHARE:.0f} %)")
    arches = {}
    if vg.wheel_centres_m is None:
        return arches, problems
    cos_on = np.cos(np.radians(FACE_ON_DEG))
    face_on = np.zeros(len(vg), bool)
    for v in views.values():
        with np.errstate(invalid="ignore"):
            face_on |= v.in_range & (np.cos(np.radians(v.incidence_deg)) >= cos_on)
    sides = (vg.face == FACES.index("side −y")) | (vg.face == FACES.index("side +y"))
    for name, c in zip(WHEEL_NAMES, vg.wheel_centres_m):
        r = np.hypot(vg.points[:, 0] - c[0], vg.points[:, 2] - c[2])
        lip = sides & (np.sign(vg.points[:, 1]) == np.sign(c[1])) & (r > vg.wheel_radius_m) \
            & (r < vg.wheel_radius_m + ARCH_LIP_M)
        arches[name] = float(vg.area_m2[lip & face_on].sum() / vg.area_m2[lip].sum()) if lip.any() else 0.0
    ok = [s for s in ("left",
                      "right") if arches[f"front {s}"] >= MIN_ARCH_SHARE and arches[f"rear {s}"] >= MIN_ARCH_SHARE]
    if not ok:
        problems.append("the wheelbase cannot be measured: no side has both wheel arches seen face-on (within "
                        f"{FACE_ON_DEG:g}°, ≥ {100 * MIN_ARCH_SHARE:.0f} % of each arch's lip): "
                        + ", ".join(f"{w} {100 * v:.0f} %" for w, v in arches.items()))
    return arches, problems


def _check_sensors_outside(rig: Rig, vg: VehicleGeometry) -> None:
    """Refuse sensors below the floor or inside the vehicle (naming them and where they stand)."""
    below = [n for n in rig.names if rig.T_world_sensor(n)[2, 3] < 0.0]
    if below:
        where = ", ".join(f"{n} at z = {rig.T_world_sensor(n)[2, 3]:.2f} m" for n in below)
        raise LayoutError(f"sensor(s) {below} stand below the floor ({where}): expected heights z ≥ 0 m, the floor "
                          f"is z = 0 (a sensor there would see the {vg.name} through the floor)")
    inside = [n for n in rig.names if vg.inside(rig.T_world_sensor(n)[:3, 3])]
    if inside:
        where = ", ".join(f"{n} at ({', '.join(f'{v:.2f}' for v in rig.T_world_sensor(n)[:3, 3])}) m"
                          for n in inside)
        raise LayoutError(f"sensor(s) {inside} stand inside the {vg.name} ({where}; the vehicle's footprint spans "
                          f"x {vg.x_range_m[0]:.2f}…{vg.x_range_m[1]:.2f} m, its top is at {vg.height_m:.2f} m): "
                          f"move them out of the vehicle")


def _calibration_tree(rig: Rig, overlaps: dict, boards: dict, wanted_m=OVERLAP_WANTED_M) -> tuple[list, list]:
    """Prim's tree from the reference over calibratable pairs: first the pairs whose overlap
    has the wanted size (the largest first), then the others (the nearest to that size first)."""
    ok = {k: overlaps[k].size_m for k, p in boards.items() if p.calibratable}
    linked, tree = {rig.reference}, []

    def preference(size):
        off = max(wanted_m[0] - size, size - wanted_m[1], 0.0)
        return (off == 0.0, size if off == 0.0 else -off)

    while True:
        best = None
        for (a, b), size in ok.items():
            if (a in linked) != (b in linked):
                key = (preference(size), -rig.names.index(b if a in linked else a))
                if best is None or key > best[0]:
                    best = (key, (a, b) if a in linked else (b, a))
        if best is None:
            break
        tree.append(best[1])
        linked.add(best[1][1])
    return tree, [n for n in rig.names if n not in linked]


def analyse_layout(rig: Rig, vg: VehicleGeometry, range_m=WORKING_RANGE_M, overlap_wanted_m=OVERLAP_WANTED_M,
                   board: Checkerboard = PAPER_BOARD, max_incidence_deg: float = MAX_INCIDENCE_DEG,
                   interference: bool = True, min_coverage: float | None = None) -> LayoutAnalysis:
    """Analyse a rig around a vehicle (module docstring).

    Parameters
    ----------
    rig : Rig
        Sensors placed in the world (``T_world_ref`` and the poses).
    vg : VehicleGeometry
        From :func:`vehicle_geometry`.
    range_m : (float, float)
        Working range of depth z (m).
    overlap_wanted_m : (float, float)
        The overlap size wanted between the pairs that are calibrated (m); pairs outside it are
        reported in ``problems``.
    board : Checkerboard
        The calibration board.
    interference : bool
        Compute the projectors' lit shares, the interference graph and the slots (a third of
        the time); False leaves them empty (a search that does not constrain the slots).
    min_coverage : float or None
        The share of the surface wanted seen (0–1); less is a problem. None: any.

    Raises
    ------
    LayoutError
        A sensor stands below the floor or inside the vehicle (names it), the range is empty, or
        ``min_coverage`` is outside 0–1.
    """
    if not (0 < range_m[0] < range_m[1]):
        raise LayoutError(f"working range: expected 0 < near < far (m), found {tuple(range_m)}")
    if min_coverage is not None and not 0 <= min_coverage <= 1:
        raise LayoutError(f"coverage wanted: expected a share 0–1, found {min_coverage}")
    _check_sensors_outside(rig, vg)
    views = sensor_views(rig, vg, range_m, max_incidence_deg)
    names = rig.names
    A = vg.area_m2
    reach = vg.reachable
    total = vg.reachable_area_m2          # every share's denominator: what a sensor could see
    count = np.sum([views[n].in_range for n in names], axis=0).astype(np.int64)
    sig = np.full(len(vg), np.inf)
    for n in names:
        v = views[n]
        s = np.where(v.in_range, DepthModel.sigma_z_m(np.nan_to_num(v.z_m, nan=0.0)), np.inf)
        sig = np.minimum(sig, s)
    sig[~np.isfinite(sig)] = np.nan
    covered = count > 0
    face_area = vg.face_area_m2()
    by_face = {f: seen / face_area[f] for f, seen in _seen_by_face_m2(vg, covered).items()}
    problems = []
    sensors = {}
    for n in names:
        v = views[n]
        # a sensor's depth readings: each sample weighs as many pixels as it covers in its image
        f = rig.kinect(n).ir.fx
        pix = np.zeros(len(vg))
        zs = v.z_m[v.seen]
        pix[v.seen] = A[v.seen] * np.cos(np.radians(v.incidence_deg[v.seen])) * (f / zs) ** 2
        only = v.in_range & (count == 1)
        q = _weighted_quantiles(zs, pix[v.seen], (0.0, 0.5, 1.0))
        sensors[n] = SensorReport(
            n, tuple(float(x) for x in rig.T_world_sensor(n)[:3, 3]), *q,
            float(pix[v.in_range].sum() / pix.sum()) if pix.sum() > 0 else 0.0,
            float(A[v.in_range].sum()), float(A[v.in_range & reach].sum() / total), float(A[only].sum()),
            float(np.median(DepthModel.sigma_z_m(v.z_m[v.in_range])) * 1e3) if v.in_range.any() else float("nan"))
        r = sensors[n]
        if not v.seen.any():
            problems.append(f"sensor {n} sees none of the {vg.name}: it looks past it")
        elif not v.in_range.any():
            problems.append(f"sensor {n} sees the {vg.name} only outside the working range {range_m[0]:g}–"
                            f"{range_m[1]:g} m (depths {r.z_min_m:.2f}–{r.z_max_m:.2f} m)")
        elif r.z_min_m < range_m[0]:
            problems.append(f"sensor {n} is {r.z_min_m:.2f} m from the {vg.name}, nearer than the working range's "
                            f"{range_m[0]:g} m: its nearest part gets no reliable depth")
    overlaps = {}
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            overlaps[(a, b)] = _overlap(vg, views[a], views[b])
    boards = {k: board_positions(rig, *k, board=board)
              for k, o in overlaps.items() if o.neighbours}
    tree, unlinked = _calibration_tree(rig, overlaps, boards, overlap_wanted_m)
    for n in unlinked:
        partners = [b if a == n else a for (a, b), o in overlaps.items() if n in (a, b) and o.neighbours]
        if not partners:
            problems.append(f"sensor {n} shares no overlap with any other sensor (no part of the {vg.name} is seen "
                            f"by it and another within {range_m[0]:g}–{range_m[1]:g} m): it cannot be calibrated "
                            f"to the reference {rig.reference}")
        else:
            whys = "; ".join(f"({p.a}, {p.b}): {p.why_not}" for k, p in boards.items() if n in k and p.why_not)
            ok = [b if a == n else a for (a, b), p in boards.items() if n in (a, b) and p.calibratable]
            why = "; ".join(w for w in (
                whys and f"no board position for {whys}",
                ok and f"its calibratable partners {ok} are not linked to the reference either") if w)
            problems.append(f"sensor {n} is linked to the reference {rig.reference} by no calibratable pair "
                            f"(it overlaps {partners}, but {why})")
    for a, b in tree:
        key = (a, b) if (a, b) in overlaps else (b, a)
        size = overlaps[key].size_m
        if not (overlap_wanted_m[0] <= size <= overlap_wanted_m[1]):
            problems.append(f"pair ({key[0]}, {key[1]}) overlaps by {size:.2f} m, outside the wanted "
                            f"{overlap_wanted_m[0]:g}–{overlap_wanted_m[1]:g} m")
    arches, measure_problems = _measurability(vg, views, by_face)
    problems += measure_problems
    in_view = _sensors_in_view(rig, vg, views, range_m)
    problems += [str(v) for v in in_view]
    coverage = float(A[covered & reach].sum() / total)
    if min_coverage is not None and coverage < min_coverage:
        problems.append(f"the coverage {100 * coverage:.1f} % is below the {100 * min_coverage:g} % wanted")
    notes = []
    if vg.wheel_centres_m is None:
        notes.append(f"the wheelbase cannot be measured or predicted: the mesh '{vg.name}' gives no wheel positions "
                     f"(a mesh file carries none; the built-in car and van do)")
    lit = _lit_share(rig, vg, views) if interference else {}
    inter = [(a, b) for i, a in enumerate(names) for b in names[i + 1:]
             if max(lit[(a, b)], lit[(b, a)]) >= INTERFERENCE_SHARE] if interference else []
    return LayoutAnalysis(rig, vg, tuple(range_m), tuple(overlap_wanted_m), views, sensors, overlaps, boards, tree,
                          unlinked, lit, inter, time_slots(names, inter) if interference else [], count, sig,
                          coverage, by_face, problems, in_view=in_view, arches_face_on=arches,
                          measurement_problems=measure_problems, notes=notes, min_coverage=min_coverage)
