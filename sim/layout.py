"""Layout analysis: what each sensor of a rig sees of an object, at what range, and where
neighbours overlap. (The seed of the planning tools; here for boxes standing in for vehicles.)
"""
from __future__ import annotations

import numpy as np

from calib.rig import Rig
from calib.transforms import invert_T, transform_points


def box_surface_samples(length_m: float, width_m: float, height_m: float, spacing_m: float = 0.05,
                        center_xy=(0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """Points (N, 3) and outward normals (N, 3) on the four vertical faces and the top of a box
    standing on the floor (z = 0), length along x, centred on ``center_xy``."""
    L, W, H = length_m, width_m, height_m
    pts, nrm = [], []

    def grid(a0, a1, b0, b1):
        a = np.arange(a0 + spacing_m / 2, a1, spacing_m)
        b = np.arange(b0 + spacing_m / 2, b1, spacing_m)
        return np.meshgrid(a, b)

    x, z = grid(-L / 2, L / 2, 0, H)
    for sy in (-1, 1):
        pts.append(np.stack([x.ravel(), np.full(x.size, sy * W / 2), z.ravel()], 1))
        nrm.append(np.tile([0, sy, 0], (x.size, 1)))
    y, z = grid(-W / 2, W / 2, 0, H)
    for sx in (-1, 1):
        pts.append(np.stack([np.full(y.size, sx * L / 2), y.ravel(), z.ravel()], 1))
        nrm.append(np.tile([sx, 0, 0], (y.size, 1)))
    x, y = grid(-L / 2, L / 2, -W / 2, W / 2)
    pts.append(np.stack([x.ravel(), y.ravel(), np.full(x.size, H)], 1))
    nrm.append(np.tile([0, 0, 1], (x.size, 1)))
    p = np.concatenate(pts) + [center_xy[0], center_xy[1], 0.0]
    return p, np.concatenate(nrm).astype(np.float64)


def seen_by(rig: Rig, name: str, points: np.ndarray, normals: np.ndarray, max_range_m: float | None = None):
    """For one sensor: mask (N,) of points inside its IR image and facing it (a convex object
    hides nothing else from itself), and their z (N,) in its IR frame (m)."""
    k = rig.kinect(name)
    T = rig.T_world_sensor(name)
    p_cam = transform_points(invert_T(T), points)
    uv = k.ir.project(p_cam)
    facing = np.sum((T[:3, 3] - points) * normals, axis=1) > 0
    inside = k.ir.contains(uv) & (p_cam[:, 2] > 0)
    mask = facing & inside
    if max_range_m is not None:
        mask &= p_cam[:, 2] <= max_range_m
    return mask, p_cam[:, 2]


def overlap_extent_m(points: np.ndarray, mask_a: np.ndarray, mask_b: np.ndarray, axis: int = 0) -> float:
    """Length (m) along ``axis`` of the region seen by both sensors (0 if none)."""
    both = mask_a & mask_b
    if not both.any():
        return 0.0
    v = points[both, axis]
    return float(v.max() - v.min())
