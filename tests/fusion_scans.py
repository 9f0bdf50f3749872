"""Rendered scans of the car and the van with the paper's true rig, shared by the fusion tests.

Each sensor is rendered alone (its own projector, no interference: the paper's time slots),
with the true rig, so any error in a fused measurement is the fusion's and the sensor's, not a
calibration's. Rendered once per test session (functools.lru_cache): ≈ 1 s per frame.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from calib.rig import Rig
from fusion.cloud import FusedCloud, fuse_frames
from fusion.open3d_backend import open3d
from scenes.paper_rig import paper_rig
from scenes.scene import Scene
from scenes.triangles import object_triangles
from scenes.vehicles import VEHICLES, VehicleSpec, scan_scene
from tests import seeds

# Seeds of the sensors' noise, per vehicle: the figures in docs/measuring.md are for these.
SEEDS = {"car": 0, "van": 0}


@dataclass(frozen=True, eq=False)
class Scan:
    rig: Rig
    spec: VehicleSpec
    scene: Scene
    frames: dict          # sensor → KinectFrame (raw_depth, rgb, z_true)
    cloud: FusedCloud


@functools.lru_cache(maxsize=1)
def renderers():
    """The true rig and one renderer per sensor (their correlation reference renders once)."""
    from sim.renderer import KinectRenderer, RenderSettings
    rig = paper_rig()
    return rig, {s: KinectRenderer(rig.kinect(s), RenderSettings(), s) for s in rig.names}


@functools.lru_cache(maxsize=None)
def scan(vehicle: str) -> Scan:
    """The scan of ``vehicle`` ("car" or "van") by all five sensors, fused with the true rig."""
    rig, rend = renderers()
    spec = VEHICLES[vehicle]
    scene = scan_scene(spec)
    frames = {s: rend[s].render(scene, rig.T_world_sensor(s), ("depth", "rgb"), seed=seeds.seed(SEEDS[vehicle] + i))
              for i, s in enumerate(rig.names)}
    return Scan(rig, spec, scene, frames, fuse_frames(frames, rig))


EMPTY_BAY_FRAMES = 3     # depth frames per sensor of the empty bay (the experiment's --quick)


@functools.lru_cache(maxsize=1)
def empty_bay() -> dict:
    """Raw depth frames of the bay with nothing in it but the floor: sensor → list of
    ``EMPTY_BAY_FRAMES`` (480, 640) uint16, each frame with its own noise seed."""
    rig, rend = renderers()
    scene = scan_scene([])
    return {s: [rend[s].render(scene, rig.T_world_sensor(s), ("depth",), seed=seeds.seed(1000 + 10 * k + i)).raw_depth
                for k in range(EMPTY_BAY_FRAMES)] for i, s in enumerate(rig.names)}


def nearest_object(points_world: np.ndarray, scene: Scene) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """For points (N, 3) in the world: (index of the nearest scene object (N,), the distance to
    it (N,) m, the objects' names), distances by Open3D's RaycastingScene."""
    o3d = open3d()
    q = o3d.core.Tensor(np.ascontiguousarray(points_world, dtype=np.float32))
    dist = []
    for obj in scene.objects:
        v, f = object_triangles(obj)
        rs = o3d.t.geometry.RaycastingScene()
        rs.add_triangles(o3d.core.Tensor(v.astype(np.float32)), o3d.core.Tensor(f.astype(np.uint32)))
        dist.append(rs.compute_distance(q).numpy())
    D = np.stack(dist, 1)
    return D.argmin(1), D.min(1), [o.name for o in scene.objects]
