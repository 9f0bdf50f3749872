"""A scene: objects, lamps and ambient light."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.errors import ModelError
from scenes.geometry import SceneObject


@dataclass(frozen=True)
class Lamp:
    """An incandescent lamp, modelled as a point source.

    Intensities are in image units: a white Lambertian surface (albedo 1) facing the lamp at
    1 m receives ``nir_intensity`` (IR camera) or ``rgb_intensity`` (colour camera) before the
    camera's exposure. Incandescent light is rich in near-IR (paper §3.1.1), so nir > rgb.
    """

    position_m: tuple[float, float, float]
    nir_intensity: float = 1.0
    rgb_intensity: tuple[float, float, float] = (0.55, 0.45, 0.30)
    name: str = "lamp"


@dataclass(frozen=True)
class Scene:
    """Everything the sensors can see.

    Parameters
    ----------
    objects : tuple of SceneObject
        Names must be unique.
    lamps : tuple of Lamp
        Lit lamps (an empty tuple: lamps off).
    ambient_nir : float
        Uniform near-IR irradiance from the room (same units as lamp intensities at 1 m).
    ambient_rgb : (3,) floats
        Uniform visible irradiance from the room.
    """

    objects: tuple[SceneObject, ...] = ()
    lamps: tuple[Lamp, ...] = ()
    ambient_nir: float = 0.01
    ambient_rgb: tuple[float, float, float] = (0.25, 0.25, 0.25)

    def __post_init__(self):
        object.__setattr__(self, "objects", tuple(self.objects))
        object.__setattr__(self, "lamps", tuple(self.lamps))
        names = [o.name for o in self.objects]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ModelError(f"scene object names must be unique, repeated: {dup}")

    def object(self, name: str) -> SceneObject:
        """The object called ``name``.

        Raises
        ------
        ModelError
            If the scene has no such object.
        """
        for o in self.objects:
            if o.name == name:
                return o
        raise ModelError(f"scene has no object '{name}'; it has {[o.name for o in self.objects]}")

    def with_objects(self, *objects: SceneObject) -> "Scene":
        """A copy of the scene with ``objects`` added.

        Raises
        ------
        ModelError
            If an added object's name is already taken.
        """
        return Scene(self.objects + tuple(objects), self.lamps, self.ambient_nir, self.ambient_rgb)

    def with_lamps(self, lamps) -> "Scene":
        """A copy of the scene lit by ``lamps`` (an iterable of Lamp) instead of its own."""
        return Scene(self.objects, tuple(lamps), self.ambient_nir, self.ambient_rgb)

    def without(self, name: str) -> "Scene":
        """A copy of the scene without the object called ``name`` (none missing is no error)."""
        return Scene(tuple(o for o in self.objects if o.name != name), self.lamps, self.ambient_nir, self.ambient_rgb)


def lamps_beside(T_world_cam: np.ndarray, spread_m: float = 0.6, nir_intensity: float = 1.0) -> tuple[Lamp, ...]:
    """Two lamps either side of a camera, a little above it, as an operator sets them up for
    internal calibration (paper Fig. 1c)."""
    out = []
    for side, name in ((-1, "lamp_left"), (1, "lamp_right")):
        p = T_world_cam[:3, :3] @ np.array([side * spread_m, -0.25, -0.1]) + T_world_cam[:3, 3]
        out.append(Lamp(tuple(p), nir_intensity=nir_intensity, name=name))
    return tuple(out)
