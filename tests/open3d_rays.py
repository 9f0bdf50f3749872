"""Rays against a triangle soup with Open3D: the checker of the tests of fusion.open3d_backend
and of scenes.triangles."""
import numpy as np


def cast(o3d, vertices, faces, origins, dirs) -> np.ndarray:
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.asarray(vertices, np.float32)), o3d.core.Tensor(np.asarray(faces,
                                                                                                      np.uint32)))
    rays = np.hstack([np.asarray(origins, np.float32), np.asarray(dirs, np.float32)])
    return scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
