"""Direct lighting on the hits Mitsuba returns: lamps, projectors, ambient light.

Radiometry in image units: a Lambertian surface of albedo ρ lit by a source of intensity I at
distance r, at angle θ from its normal, returns ρ·I·cosθ / r² (the 1/π of a Lambertian BRDF and
the camera's gain are folded into I). The projector's pattern enters as I(direction): intensity
falls as cosθ/r² like any point source, and shadows are real shadow rays, never a rule.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.transforms import invert_T, transform_points
from scenes.scene import Scene
from sim.pattern import DotPattern
from sim.raycast import Hits, MitsubaScene


@dataclass(frozen=True, eq=False)
class Projector:
    """One Kinect's IR projector as a light: its pose, its pattern and its power.

    ``power`` is the value (image units) a white surface facing the projector at 1 m returns
    where a dot of relative intensity 1 falls.
    """

    T_world_proj: np.ndarray
    pattern: DotPattern
    power: float = 350.0
    name: str = "projector"


def albedos(scene: Scene, hits: Hits, band: str) -> np.ndarray:
    """Per-hit diffuse albedo: (N,) for ``nir``, (N, 3) for ``rgb``; 0 where nothing was hit."""
    n = len(hits.t)
    out = np.zeros(n) if band == "nir" else np.zeros((n, 3))
    for i, obj in enumerate(scene.objects):
        sel = np.nonzero(hits.obj == i)[0]
        if sel.size == 0:
            continue
        if obj.texture is not None:
            p_obj = transform_points(invert_T(obj.T_world_obj), hits.p[sel])
            nir, rgb = obj.texture(p_obj)
            out[sel] = nir if band == "nir" else rgb
        else:
            m = obj.material
            out[sel] = m.nir_albedo if band == "nir" else np.asarray(m.rgb_albedo)
    return out


def _specular_weights(scene: Scene, hits: Hits) -> tuple[np.ndarray, np.ndarray]:
    ks = np.zeros(len(hits.t))
    sh = np.ones(len(hits.t))
    for i, obj in enumerate(scene.objects):
        if obj.material.specular > 0:
            sel = hits.obj == i
            ks[sel] = obj.material.specular
            sh[sel] = obj.material.shininess
    return ks, sh


def point_light(mscene: MitsubaScene, hits: Hits, sel: np.ndarray, position: np.ndarray,
                view_origin: np.ndarray, ks: np.ndarray, shininess: np.ndarray):
    """Irradiance factor cosθ/r² (M,) and the specular factor (M,) of a point source at
    ``position`` for the hits ``sel``, shadow rays included."""
    p = hits.p[sel]
    n = hits.n[sel]
    L = np.asarray(position, dtype=np.float64) - p
    r2 = np.sum(L * L, axis=1)
    Ld = L / np.sqrt(r2)[:, None]
    cos = np.sum(n * Ld, axis=1)
    lit = cos > 0
    vis = np.zeros(len(p), dtype=bool)
    if lit.any():
        idx = np.nonzero(lit)[0]
        vis[idx] = ~mscene.occluded(p[idx], n[idx], position)
    diffuse = np.where(vis, cos / r2, 0.0)
    spec = np.zeros(len(p))
    k = ks[sel]
    if np.any(k > 0):
        V = np.asarray(view_origin) - p
        V /= np.linalg.norm(V, axis=1, keepdims=True)
        H = Ld + V
        H /= np.linalg.norm(H, axis=1, keepdims=True)
        nh = np.clip(np.sum(n * H, axis=1), 0, 1)
        # normalised Blinn–Phong lobe
        spec = np.where(vis, k * (shininess[sel] + 8) / 8 * nh ** shininess[sel] / r2, 0.0)
    return diffuse, spec


def shade_nir(mscene: MitsubaScene, hits: Hits, view_origin: np.ndarray, projectors=(),
              lamps=True) -> tuple[np.ndarray, np.ndarray]:
    """Near-IR image values of the hits: (projector part (N,), other light (N,)).

    The parts are returned apart because laser light speckles and lamp light does not.
    """
    scene = mscene.scene
    valid = hits.valid
    sel = np.nonzero(valid)[0]
    rho = albedos(scene, hits, "nir")[sel]
    ks, shin = _specular_weights(scene, hits)
    proj_part = np.zeros(len(hits.t))
    other = np.zeros(len(hits.t))
    other[sel] = rho * scene.ambient_nir
    if lamps:
        for lamp in scene.lamps:
            diff, spec = point_light(mscene, hits, sel, np.asarray(lamp.position_m), view_origin, ks, shin)
            other[sel] += lamp.nir_intensity * (rho * diff + spec)
    for pr in projectors:
        pos = pr.T_world_proj[:3, 3]
        diff, spec = point_light(mscene, hits, sel, pos, view_origin, ks, shin)
        pattern = pr.pattern.sample(transform_points(invert_T(pr.T_world_proj), hits.p[sel]))
        proj_part[sel] += pr.power * pattern * (rho * diff + spec)
    return proj_part, other


def shade_rgb(mscene: MitsubaScene, hits: Hits, view_origin: np.ndarray) -> np.ndarray:
    """Linear RGB values (N, 3) of the hits under the scene's lamps and ambient light."""
    scene = mscene.scene
    sel = np.nonzero(hits.valid)[0]
    rho = albedos(scene, hits, "rgb")[sel]
    ks, shin = _specular_weights(scene, hits)
    out = np.zeros((len(hits.t), 3))
    acc = rho * np.asarray(scene.ambient_rgb)
    for lamp in scene.lamps:
        diff, spec = point_light(mscene, hits, sel, np.asarray(lamp.position_m), view_origin, ks, shin)
        acc += np.asarray(lamp.rgb_intensity) * (rho * diff[:, None] + spec[:, None])
    out[sel] = acc
    return out
