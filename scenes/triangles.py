"""Scene objects as plain triangles, for ray casters other than Mitsuba (Open3D, trimesh).

Mitsuba gets analytic rectangles and cubes from ``sim.raycast``; another caster needs the same
surfaces as triangles. Rectangles and boxes are flat-faced, so their triangles are exact (the
same surfaces, not an approximation).
"""
from __future__ import annotations

import numpy as np

from calib.errors import ModelError
from calib.transforms import transform_points
from scenes.geometry import Box, Rectangle, SceneObject, TriangleMesh
from scenes.scene import Scene

__all__ = ["object_triangles", "scene_triangles"]

# A unit cube's 8 corners (±1) and its 12 triangles, two per face.
_CUBE_CORNERS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float64)
_CUBE_FACES = np.array([
    [0, 1, 3], [0, 3, 2],  # x = −1
    [4, 6, 7], [4, 7, 5],  # x = +1
    [0, 4, 5], [0, 5, 1],  # y = −1
    [2, 3, 7], [2, 7, 6],  # y = +1
    [0, 2, 6], [0, 6, 4],  # z = −1
    [1, 5, 7], [1, 7, 3],  # z = +1
], dtype=np.int64)


def object_triangles(obj: SceneObject) -> tuple[np.ndarray, np.ndarray]:
    """The surface of one scene object as triangles in the world.

    Parameters
    ----------
    obj : SceneObject
        A Rectangle, Box or TriangleMesh placed by ``obj.T_world_obj``.

    Returns
    -------
    vertices : (V, 3) float64
        World coordinates in metres.
    faces : (F, 3) int64
        Indices into ``vertices``.

    Raises
    ------
    ModelError
        For a shape type this module does not know.
    """
    shape = obj.shape
    if isinstance(shape, Rectangle):
        w, h = shape.width_m / 2, shape.height_m / 2
        v = np.array([[-w, -h, 0.0], [w, -h, 0.0], [w, h, 0.0], [-w, h, 0.0]])
        f = np.array([[0, 1, 2], [0, 2, 3]], dtype=np.int64)
    elif isinstance(shape, Box):
        v = _CUBE_CORNERS * (np.asarray(shape.size_m, dtype=np.float64) / 2)
        f = _CUBE_FACES.copy()
    elif isinstance(shape, TriangleMesh):
        v, f = shape.vertices, shape.faces.copy()
    else:
        raise ModelError(f"object '{obj.name}': cannot make triangles of a {type(shape).__name__}; "
                         f"expected Rectangle, Box or TriangleMesh")
    return transform_points(obj.T_world_obj, v), f


def scene_triangles(scene: Scene) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All objects of a scene as one triangle soup.

    Returns
    -------
    vertices : (V, 3) float64
        World coordinates in metres.
    faces : (F, 3) int64
    object_index : (F,) int64
        Index in ``scene.objects`` of the object each triangle belongs to.
    """
    vs, fs, ids = [], [], []
    base = 0
    for i, obj in enumerate(scene.objects):
        v, f = object_triangles(obj)
        vs.append(v)
        fs.append(f + base)
        ids.append(np.full(len(f), i, dtype=np.int64))
        base += len(v)
    if not vs:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64), np.zeros(0, np.int64)
    return np.concatenate(vs), np.concatenate(fs), np.concatenate(ids)
