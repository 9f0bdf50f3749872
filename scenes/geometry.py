"""Scene objects: a shape, a material (optionally textured) and a pose in the world.

Shapes are described in their own frame; ``T_world_obj`` places them. The renderer turns them
into Mitsuba shapes. A texture maps points in the object frame to albedos, so a printed target
is exact at any resolution (no bitmap).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Union

import numpy as np

from calib.errors import ModelError
from calib.transforms import check_T, make_T
from scenes.materials import Material



@dataclass(frozen=True)
class CheckerTexture:
    """A printed checkerboard in an object's x–y plane (the renderer evaluates it exactly, at
    any resolution, both here in numpy and inside its Dr.Jit kernels).

    Square (i, j), i = 0..nx−1, j = 0..ny−1, covers x ∈ [(i−1)·s, i·s] + origin_x (same in y);
    it is ink when i + j is even, so the square at the board origin's upper left is black.

    Parameters
    ----------
    squares : (int, int)
    square_size_m : float
    origin_m : (float, float)
        Position of the board origin (its first inner corner) in the object frame.
    ink, paper : Material
    """

    squares: tuple[int, int]
    square_size_m: float
    origin_m: tuple[float, float]
    ink: Material
    paper: Material

    def is_ink(self, points_obj: np.ndarray) -> np.ndarray:
        """True where an object-frame point lies on a black square.

        Parameters
        ----------
        points_obj : ndarray (N, 3)
            Points in the object frame, metres (z is ignored).

        Returns
        -------
        ndarray (N,) bool
            False outside the printed squares.
        """
        s = self.square_size_m
        x = points_obj[:, 0] - self.origin_m[0]
        y = points_obj[:, 1] - self.origin_m[1]
        i = np.floor(x / s) + 1
        j = np.floor(y / s) + 1
        nx, ny = self.squares
        inside = (i >= 0) & (i < nx) & (j >= 0) & (j < ny)
        return inside & ((i + j) % 2 == 0)

    def __call__(self, points_obj: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(nir (N,), rgb (N, 3)) albedo at object-frame points (N, 3)."""
        ink = self.is_ink(points_obj)
        nir = np.where(ink, self.ink.nir_albedo, self.paper.nir_albedo)
        rgb = np.where(ink[:, None], np.asarray(self.ink.rgb_albedo), np.asarray(self.paper.rgb_albedo))
        return nir, rgb


Texture = CheckerTexture


@dataclass(frozen=True)
class Rectangle:
    """A flat rectangle in the object's x–y plane, centred on the origin, seen from both sides.

    width_m along x, height_m along y.
    """

    width_m: float
    height_m: float


@dataclass(frozen=True)
class Box:
    """An axis-aligned box centred on the object origin, sizes (x, y, z) in metres."""

    size_m: tuple[float, float, float]


@dataclass(frozen=True, eq=False)
class TriangleMesh:
    """Vertices (V, 3) in metres and faces (F, 3) int indices, in the object frame."""

    vertices: np.ndarray
    faces: np.ndarray

    def __post_init__(self):
        v = np.asarray(self.vertices, dtype=np.float64)
        f = np.asarray(self.faces, dtype=np.int64)
        if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
            raise ModelError(f"triangle mesh needs vertices (V, 3) and faces (F, 3), found "
                             f"{v.shape} and {f.shape}")
        if len(f) and (f.min() < 0 or f.max() >= len(v)):
            raise ModelError(f"triangle mesh faces index vertices 0..{len(v) - 1}, found {f.min()}..{f.max()}")
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "faces", f)


Shape = Union[Rectangle, Box, TriangleMesh]


@dataclass(frozen=True, eq=False)
class SceneObject:
    """One thing in the scene.

    Parameters
    ----------
    name : str
        Unique within a scene (reports and masks refer to it).
    shape : Rectangle | Box | TriangleMesh
    material : Material
        Its reflectance; a ``texture`` overrides the albedos point by point.
    T_world_obj : ndarray (4, 4)
        Maps object-frame points to the world.
    texture : CheckerTexture or None
        Albedo that varies over the surface (object frame).
    """

    name: str
    shape: Shape
    material: Material
    T_world_obj: np.ndarray = field(default_factory=lambda: np.eye(4))
    texture: Texture | None = None

    def __post_init__(self):
        object.__setattr__(self, "T_world_obj", check_T(self.T_world_obj, f"object '{self.name}': T_world_obj"))

    def moved(self, T_world_obj: np.ndarray) -> "SceneObject":
        """The same object (shape, material, texture) at a new pose ``T_world_obj`` (4, 4)."""
        return SceneObject(self.name, self.shape, self.material, T_world_obj, self.texture)


def floor(size_m: float = 20.0, material: Material | None = None, name: str = "floor") -> SceneObject:
    """The floor: the plane z = 0 of the world, ``size_m`` square."""
    from scenes.materials import CONCRETE
    return SceneObject(name, Rectangle(size_m, size_m), material or CONCRETE, np.eye(4))


def wall(center, normal, width_m: float, height_m: float, material: Material | None = None,
         name: str = "wall") -> SceneObject:
    """A vertical or arbitrary flat wall centred at ``center`` facing along ``normal``."""
    from scenes.materials import WALL_PAINT
    n = np.asarray(normal, dtype=np.float64)
    n /= np.linalg.norm(n)
    up = np.array([0.0, 0.0, 1.0]) if abs(n[2]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(up, n)
    x /= np.linalg.norm(x)
    y = np.cross(n, x)
    return SceneObject(name, Rectangle(width_m, height_m), material or WALL_PAINT,
                       make_T(np.stack([x, y, n], 1), center))
