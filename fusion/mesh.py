"""Optional TSDF mesh of a fused cloud (Open3D's VoxelBlockGrid), and its PLY file.

A TSDF integrates depth images through a pinhole camera. The Kinect's IR camera has lens
distortion, and the fused cloud's points were back-projected along their *undistorted* rays
(calib.registration.depth_points), so each sensor's points are projected again with the IR
camera's fx, fy, cx, cy alone: the undistorted (pinhole) depth image of that sensor, with a
z-buffer where two points fall on one pixel. Integrated with the sensor's pose, the volume gives
a triangle mesh (marching cubes) with the points' colours, in the reference sensor's frame.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.atomic import atomic_write_bytes
from calib.rig import Rig
from calib.transforms import invert_T
from fusion.cloud import FusedCloud
from fusion.errors import EmptyCloudError, FusionInputError
from fusion.open3d_backend import open3d

__all__ = ["Mesh", "pinhole_depth_image", "tsdf_mesh", "write_mesh_ply"]

TSDF_VOXEL_M = 0.015          # 1.5 cm voxels: a car in a few seconds; the depth noise at 2–3 m
                              # (σ 6–13 mm, levels 1–3 cm apart) is no finer
TSDF_TRUNCATION_M = 0.05      # ± 5 cm about each surface: a few depth levels at 3 m
TSDF_DEPTH_MAX_M = 4.5        # the Kinect's range ends at 4 m
TSDF_BLOCK_VOXELS = 16        # voxels per block side (Open3D's hashed blocks)
TSDF_HASH_ROOM = 2            # blocks allocated per block the views touch (the hash map's room)
TSDF_MIN_WEIGHT = 0.5         # above it: voxels seen by one sensor (weight 1) or more


@dataclass(frozen=True, eq=False)
class Mesh:
    """A triangle mesh in the reference sensor's IR frame.

    Attributes
    ----------
    vertices : ndarray (V, 3) float64
        Metres.
    faces : ndarray (F, 3) int64
        Vertex indices, counter-clockwise seen from outside (Open3D's marching cubes).
    colours : ndarray (V, 3) uint8
        R, G, B of each vertex (0 where no sensor's colour camera saw it).
    """

    vertices: np.ndarray
    faces: np.ndarray
    colours: np.ndarray

    def __len__(self) -> int:
        return len(self.faces)


def pinhole_depth_image(points_ir: np.ndarray, colours: np.ndarray, fx: float, fy: float, cx: float, cy: float,
                        width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """The undistorted depth image of points in a camera's frame: each point at its pinhole
    pixel (rounded), the nearest where several share one.

    Parameters
    ----------
    points_ir : ndarray (N, 3)
        Points in the camera frame (m), z > 0 forward.
    colours : ndarray (N, 3) uint8
        Their colours.
    fx, fy, cx, cy : float
        Pinhole intrinsics (px).
    width, height : int
        Image size (px).

    Returns
    -------
    depth : ndarray (height, width) float32
        z (m) along the optical axis; 0 where no point falls (Open3D's "no data").
    colour : ndarray (height, width, 3) uint8
        The colour of the point kept at each pixel.
    """
    p = np.asarray(points_ir, dtype=np.float64)
    z = p[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.rint(fx * p[:, 0] / z + cx)
        v = np.rint(fy * p[:, 1] / z + cy)
    ok = (z > 0) & (u >= 0) & (u < width) & (v >= 0) & (v < height)
    idx = (v[ok] * width + u[ok]).astype(np.int64)
    zs, cs = z[ok], np.asarray(colours)[ok]
    order = np.lexsort((zs, idx))                    # per pixel, nearest first
    first = np.ones(len(order), bool)
    first[1:] = idx[order][1:] != idx[order][:-1]
    keep = order[first]
    depth = np.zeros(width * height, np.float32)
    colour = np.zeros((width * height, 3), np.uint8)
    depth[idx[keep]] = zs[keep]
    colour[idx[keep]] = cs[keep]
    return depth.reshape(height, width), colour.reshape(height, width, 3)


def tsdf_mesh(cloud: FusedCloud, rig: Rig, voxel_m: float = TSDF_VOXEL_M, truncation_m: float = TSDF_TRUNCATION_M,
              depth_max_m: float = TSDF_DEPTH_MAX_M) -> Mesh:
    """A TSDF mesh of the fused cloud: each sensor's pinhole depth image integrated at its pose.

    Parameters
    ----------
    cloud : FusedCloud
    rig : Rig
        The rig the cloud was fused with (for each sensor's IR intrinsics); the poses are the
        cloud's (``cloud.T_ref_sensor``, e.g. after ICP).
    voxel_m, truncation_m : float
        Voxel size and truncation distance of the TSDF (m).
    depth_max_m : float
        Depth beyond which pixels are not integrated (m).

    Returns
    -------
    Mesh

    Raises
    ------
    FusionInputError
        If the cloud has a sensor the rig does not, or a parameter is not a positive length.
    EmptyCloudError
        If the volume holds no surface.
    """
    if not isinstance(cloud, FusedCloud):
        raise FusionInputError(f"tsdf_mesh expects a FusedCloud, found {type(cloud).__name__}")
    missing = [s for s in cloud.sensor_names if s not in rig.names]
    if missing:
        raise FusionInputError(f"tsdf_mesh: sensor(s) {missing} of the cloud are not in rig '{rig.name}' "
                               f"({rig.names}); expected the rig the cloud was fused with")
    for name, v in (("voxel_m", voxel_m), ("truncation_m", truncation_m), ("depth_max_m", depth_max_m)):
        if not (np.isfinite(v) and v > 0):
            raise FusionInputError(f"tsdf_mesh: {name} must be a length > 0 (m), found {v!r}")
    o3d = open3d()
    core = o3d.core

    def voxel_block_grid(blocks: int):
        # the tensor VoxelBlockGrid: the legacy ScalableTSDFVolume of this Open3D build integrates
        # nothing (an empty mesh even from a flat wall)
        return o3d.t.geometry.VoxelBlockGrid(
            attr_names=("tsdf", "weight", "color"), attr_dtypes=(core.float32, core.float32, core.float32),
            attr_channels=(1, 1, 3), voxel_size=float(voxel_m), block_resolution=TSDF_BLOCK_VOXELS,
            block_count=int(blocks), device=core.Device("CPU:0"))

    trunc_voxels = float(truncation_m) / float(voxel_m)
    views, probe = [], voxel_block_grid(1)
    for s in cloud.sensor_names:
        cam = rig.kinect(s).ir
        m = cloud.sensor_mask(s)
        depth, colour = pinhole_depth_image(cloud.sensor_points(s), cloud.colours[m], cam.fx, cam.fy, cam.cx, cam.cy,
                                            cam.width, cam.height)
        d_img = o3d.t.geometry.Image(core.Tensor(depth))
        c_img = o3d.t.geometry.Image(core.Tensor(colour.astype(np.float32) / 255.0))
        K = core.Tensor(np.array([[cam.fx, 0.0, cam.cx], [0.0, cam.fy, cam.cy], [0.0, 0.0, 1.0]]), core.float64)
        # Open3D's extrinsic maps the volume's frame (here the reference's) into the camera's
        E = core.Tensor(invert_T(cloud.T_ref_sensor[s]), core.float64)
        # the blocks this view touches (a function of the view alone: no grid state)
        blocks = probe.compute_unique_block_coordinates(d_img, K, E, 1.0, float(depth_max_m), trunc_voxels)
        views.append((blocks, d_img, c_img, K, E))
    # The grid is made as large as the views need (every block any view touches, with room for
    # the hash map), not at a fixed size: 40 000 blocks (a 6 × 3 × 2 m scan touches ≈ 10⁴) took
    # 4.5 s to allocate, of a car's 4.8 s mesh.
    touched = np.unique(np.concatenate([v[0].numpy() for v in views]), axis=0) if views else []   # (M, 3) each
    grid = voxel_block_grid(max(64, TSDF_HASH_ROOM * len(touched)))
    for blocks, d_img, c_img, K, E in views:
        grid.integrate(blocks, d_img, c_img, K, K, E, 1.0, float(depth_max_m), trunc_voxels)
    # one sensor's view gives each voxel a weight of 1: keep what any one sensor saw
    tm = grid.extract_triangle_mesh(weight_threshold=TSDF_MIN_WEIGHT)
    if "positions" not in tm.vertex or len(tm.triangle.indices) == 0:
        raise EmptyCloudError(f"tsdf_mesh: the volume holds no surface (voxel {voxel_m} m, truncation "
                              f"{truncation_m} m, {len(cloud)} points); expected at least one triangle")
    vertices = tm.vertex.positions.numpy().astype(np.float64)
    faces = tm.triangle.indices.numpy().astype(np.int64)
    colours = np.clip(np.rint(tm.vertex.colors.numpy() * 255.0), 0, 255).astype(np.uint8)
    return Mesh(vertices, faces, colours)


def write_mesh_ply(path, mesh: Mesh):
    """Write a mesh as binary little-endian PLY, atomically: vertices ``x y z`` float32 (m,
    reference IR frame) with ``red green blue`` uchar, faces as ``vertex_indices`` lists
    (uchar count, int32 indices).

    Returns
    -------
    Path

    Raises
    ------
    FusionInputError
        If ``mesh`` is not a Mesh.
    calib.errors.OutputError
        If the file cannot be written (an old file is left as it was).
    """
    if not isinstance(mesh, Mesh):
        raise FusionInputError(f"write_mesh_ply expects a Mesh, found {type(mesh).__name__}")
    header = "\n".join([
        "ply", "format binary_little_endian 1.0", "comment kinectnet TSDF mesh, reference IR frame, metres",
        f"element vertex {len(mesh.vertices)}", "property float x", "property float y", "property float z",
        "property uchar red", "property uchar green", "property uchar blue",
        f"element face {len(mesh.faces)}", "property list uchar int vertex_indices", "end_header"]) + "\n"
    vert = np.empty(len(mesh.vertices), dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"),
                                               ("r", "u1"), ("g", "u1"), ("b", "u1")])
    vert["x"], vert["y"], vert["z"] = mesh.vertices.T.astype(np.float32)
    vert["r"], vert["g"], vert["b"] = mesh.colours.T
    face = np.empty(len(mesh.faces), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    face["n"] = 3
    face["i"] = mesh.faces.astype(np.int32)
    return atomic_write_bytes(path, header.encode("ascii") + vert.tobytes() + face.tobytes())
