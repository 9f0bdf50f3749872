"""How close a fused cloud of a rendered scan lies to the true surfaces (simulation only).

A fused cloud is in the reference sensor's frame; the truth is in the world. The true pose of
the reference (``T_world_ref`` of the rig the scan was rendered with) takes the points to the
world, where their unsigned distance to each true object is computed with Open3D's
``RaycastingScene`` (exact point–triangle distance). A point "on the body" is one whose nearest
true object is the body; it "agrees" when its distance is within ``k``·σ(z), σ(z) the Kinect's
random depth error at the point's own depth (``calib.kinect.DepthModel.sigma_z_m``).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from calib.errors import ArgumentError
from calib.kinect import DepthModel
from calib.transforms import transform_points
from fusion.open3d_backend import open3d
from scenes.triangles import object_triangles

__all__ = ["ObjectDistances", "SurfaceAgreement", "distances_to_objects", "surface_agreement"]


@dataclass(frozen=True, eq=False)
class ObjectDistances:
    """What :func:`distances_to_objects` found, kept for a second query of mostly the same
    points: the fused cloud after ICP, whose unmoved sensors' points are the same numbers.

    Attributes
    ----------
    points_world : ndarray (N, 3) float32
        The points as queried (m).
    objects : tuple
        The objects queried (the same objects, by identity, are needed to reuse the rest).
    index, distance : ndarray (N,) int64, (N,) float64
        Each point's nearest object and its distance (m).
    """

    points_world: np.ndarray
    objects: tuple
    index: np.ndarray
    distance: np.ndarray


@dataclass(frozen=True)
class SurfaceAgreement:
    """Points on one true object and how many lie within k·σ(z) of it.

    Attributes
    ----------
    object_prefix : str
    k_sigma : float
    points : int
        Fused points whose nearest true object is the one named.
    within : int
        Of those, points within ``k_sigma``·σ(z) of its surface.
    median_mm, p95_mm : float
        Their distances' median and 95th percentile (mm).
    """

    object_prefix: str
    k_sigma: float
    points: int
    within: int
    median_mm: float
    p95_mm: float
    #: every point's nearest object and distance (:class:`ObjectDistances`), for ``earlier``
    distances: "ObjectDistances | None" = field(default=None, repr=False, compare=False)

    @property
    def fraction(self) -> float:
        """Share of the points within ``k_sigma``·σ(z) of the surface; NaN when there are none."""
        return self.within / self.points if self.points else float("nan")


#: Margin (m) on the nearest surface's distance within which an object's bounding box makes it
#: a candidate: covers the last bits between Open3D's distance to all triangles at once and to
#: one object's.
_CANDIDATE_MARGIN_M = 1e-4
#: Slack (m) on that margin for the float32 box distances (their rounding is ~1e-7 m).
_CANDIDATE_SLACK_M = 1e-6


def distances_to_objects(points_world: np.ndarray, objects,
                         earlier: ObjectDistances | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(nearest object index (N,) int, distance to it (N,) m) of world points (N, 3).

    The distance to every object's triangles at once first; then each object's own distance only
    for the points whose distance to its bounding box is within that (a box is never farther than
    the object in it): the others cannot be nearest. The same indices and distances as querying
    every point against every object (a vehicle scene's 19 objects: a nineteenth of the queries),
    ties going to the first object as before.

    ``earlier``: an earlier query's :class:`ObjectDistances` of the same objects; a point equal
    (as float32) to the earlier point in its row takes that row's answer, and only the others are
    queried. Each point's answer depends on that point alone, so the result is the same as
    querying every point: after ICP moved one sensor of five, a fifth of the queries."""
    p = np.asarray(points_world, dtype=np.float32)
    objects = tuple(objects)
    if (earlier is not None and earlier.points_world.shape == p.shape and len(earlier.objects) == len(objects)
            and all(a is b for a, b in zip(earlier.objects, objects))):
        todo = np.flatnonzero(~np.all(p == earlier.points_world, axis=1))
        idx, dist = earlier.index.copy(), earlier.distance.copy()
        if todo.size:
            idx[todo], dist[todo] = _distances_to_objects(np.ascontiguousarray(p[todo]), objects)
        return idx, dist
    return _distances_to_objects(p, objects)


def _distances_to_objects(p: np.ndarray, objects) -> tuple[np.ndarray, np.ndarray]:
    """:func:`distances_to_objects` of every point of ``p`` (N, 3) float32."""
    o3d = open3d()
    tris = [object_triangles(obj) for obj in objects]
    union = o3d.t.geometry.RaycastingScene()
    for v, f in tris:
        union.add_triangles(o3d.core.Tensor(v.astype(np.float32)), o3d.core.Tensor(f.astype(np.uint32)))
    nearest = union.compute_distance(o3d.core.Tensor(p)).numpy().astype(np.float64)
    # the nearest so far, object by object in order: a strictly nearer one replaces it, so ties
    # go to the first (what argmin over every object's distance gives)
    best = np.full(len(p), np.inf, dtype=np.float32)
    idx = np.zeros(len(p), dtype=np.int64)
    # squared box distances in float32 against a bound a little wider than the margin: a
    # superset of the candidates (float32's rounding, ~1e-7 m here, is far inside the slack), and
    # a candidate more changes nothing (its distance is never below its box's, so it is never
    # nearest); 2.3 × faster than the float64 norms
    reach2 = (np.square(nearest + _CANDIDATE_MARGIN_M + _CANDIDATE_SLACK_M) * (1.0 + 1e-5)).astype(np.float32)
    for i, (v, f) in enumerate(tris):
        lo, hi = v.min(0).astype(np.float32), v.max(0).astype(np.float32)
        out = np.maximum(lo - p, p - hi)
        np.maximum(out, 0.0, out=out)
        near = np.flatnonzero(np.einsum("ij,ij->i", out, out) <= reach2)
        if near.size:
            s = o3d.t.geometry.RaycastingScene()
            s.add_triangles(o3d.core.Tensor(v.astype(np.float32)), o3d.core.Tensor(f.astype(np.uint32)))
            di = s.compute_distance(o3d.core.Tensor(np.ascontiguousarray(p[near]))).numpy()
            nearer = di < best[near]
            best[near[nearer]] = di[nearer]
            idx[near[nearer]] = i
    return idx, best.astype(np.float64)


def surface_agreement(points_ref: np.ndarray, z_sensor_m: np.ndarray, T_world_ref: np.ndarray, objects,
                      object_prefix: str, k_sigma: float = 3.0,
                      earlier: SurfaceAgreement | None = None) -> SurfaceAgreement:
    """How many fused points on the true object named ``object_prefix…`` lie within
    ``k_sigma``·σ(z) of it.

    Parameters
    ----------
    points_ref : ndarray (N, 3)
        Fused points in the reference sensor's frame (m).
    z_sensor_m : ndarray (N,)
        Each point's depth in its own sensor (m).
    T_world_ref : ndarray (4, 4)
        The true pose of the reference sensor.
    objects : sequence of SceneObject
        Every true object the points may lie on (floor included), so that a point of the floor
        or a tyre is not counted against the body.
    object_prefix : str
    k_sigma : float
    earlier : SurfaceAgreement, optional
        An earlier agreement of the same objects: its points that are the same numbers here are
        not queried again (:func:`distances_to_objects`' ``earlier``).
    """
    objects = list(objects)
    target = [i for i, o in enumerate(objects) if o.name.startswith(object_prefix)]
    if not target:
        raise ArgumentError(f"no true object named {object_prefix!r}…; objects are {[o.name for o in objects]}")
    world = transform_points(T_world_ref, points_ref).astype(np.float32)
    idx, dist = distances_to_objects(world, objects, earlier.distances if earlier is not None else None)
    on = np.isin(idx, target)
    d = dist[on]
    sig = DepthModel.sigma_z_m(np.asarray(z_sensor_m)[on])
    within = int(np.sum(d <= k_sigma * sig))
    med, p95 = (float(np.median(d) * 1e3), float(np.percentile(d, 95) * 1e3)) if d.size else (float("nan"),) * 2
    return SurfaceAgreement(object_prefix, k_sigma, int(on.sum()), within, med, p95,
                            ObjectDistances(world, tuple(objects), idx, dist))
