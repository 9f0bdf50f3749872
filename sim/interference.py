"""Interference between Kinects whose projectors are on together (paper §4.4).

Every Kinect projects the same dot pattern at the same 830 nm; where another unit's dots fall on
a surface that this unit sees, its correlation window holds two patterns and depth is lost
("small holes over the depth maps of overlapping sensors"). The renderer already lights the
scene with every projector that is on (``KinectRenderer.render(..., other_projectors=...)``);
this module says where that can happen and how much depth it costs:

* :func:`overlap_region` — the pixels of one sensor whose surface point another projector
  lights: inside that projector's field (its pattern's frustum), on the side facing it, and not
  in its shadow (a ray from the projector reaches the point first);
* :func:`depth_loss` — in a region, the pixels with depth when the sensor is alone that have
  none with the others on. Both frames must have the same seed, so their noise is the same and
  the difference is the other projectors' light alone;
* :class:`InterferenceReport` — per sensor and pooled over the sensors.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.checks import check_raw_depth
from calib.errors import ImageInputError
from calib.kinect import RAW_INVALID, KinectModel
from calib.transforms import invert_T
from scenes.scene import Scene
from sim.kernels import Projector
from sim.raycast import MitsubaScene, camera_rays

__all__ = ["lit_by", "overlap_region", "DepthLoss", "depth_loss", "InterferenceReport"]

# A point is lit when the ray from the projector meets nothing this much (m, plus a relative
# part) before it: float32 hit distances at a few metres are good to well under a millimetre.
_SHADOW_SLACK_M = 1e-3
_SHADOW_SLACK_REL = 1e-4
# A changed depth: one pixel of disparity (8 raw codes of 1/8 px).
MOVED_RAW = 8


def lit_by(mscene: MitsubaScene, points: np.ndarray, normals: np.ndarray, projector: Projector) -> np.ndarray:
    """Which points a projector lights.

    Parameters
    ----------
    mscene : MitsubaScene
        The scene in the ``nir`` band (what blocks the projector's light).
    points, normals : (N, 3) float
        Surface points in the world (m) and their unit normals turned toward the viewer (as
        :meth:`MitsubaScene.cast` returns them); NaN points are never lit.
    projector : Projector

    Returns
    -------
    (N,) bool
        Inside the pattern's frustum, facing the projector and not in its shadow.
    """
    p = np.asarray(points, dtype=np.float64)
    n = np.asarray(normals, dtype=np.float64)
    out = np.zeros(len(p), dtype=bool)
    ok = np.isfinite(p).all(axis=1)
    if not ok.any():
        return out
    T_proj_world = invert_T(projector.T_world_proj)
    q = p[ok] @ T_proj_world[:3, :3].T + T_proj_world[:3, 3]
    w, h = projector.pattern.size
    cx, cy = projector.pattern.principal_point
    f = projector.pattern.focal_px
    with np.errstate(divide="ignore", invalid="ignore"):
        u = f * q[:, 0] / q[:, 2] + cx
        v = f * q[:, 1] / q[:, 2] + cy
    inside = (q[:, 2] > 1e-6) & (u >= -0.5) & (u <= w - 0.5) & (v >= -0.5) & (v <= h - 0.5)
    origin = projector.T_world_proj[:3, 3]
    to_p = p[ok] - origin
    dist = np.linalg.norm(to_p, axis=1)
    # the projector on the viewer's side of the surface: a thin sheet (the floor, a panel) lit
    # from behind is dark where the camera looks
    facing = np.einsum("ij,ij->i", n[ok], -to_p) > 0
    lit = inside & facing
    if lit.any():
        idx = np.nonzero(lit)[0]
        hits = mscene.cast(origin, to_p[idx] / dist[idx, None])
        reached = hits.t >= dist[idx] - (_SHADOW_SLACK_M + _SHADOW_SLACK_REL * dist[idx])
        lit[idx] = reached
    out[np.nonzero(ok)[0]] = lit
    return out


def overlap_region(renderer, scene: Scene, T_world_ir: np.ndarray, other_projectors) -> np.ndarray:
    """Pixels (480, 640) bool of one sensor whose surface point (what its IR pixel-centre ray
    reaches, through clear glass) one of ``other_projectors`` lights (:func:`lit_by`).

    Parameters
    ----------
    renderer : sim.renderer.KinectRenderer
        The sensor (its IR camera, and its Mitsuba scenes).
    scene : Scene
    T_world_ir : (4, 4)
        The sensor's IR camera pose.
    other_projectors : sequence of Projector
        Projectors of other sensors that are on at the same time.
    """
    cam = renderer.kinect.ir
    region = np.zeros(cam.height * cam.width, dtype=bool)
    projectors = list(other_projectors)
    if not projectors:
        return region.reshape(cam.height, cam.width)
    ms = renderer.mitsuba_scene(scene, "nir")
    rays, ok = camera_rays(cam, 1)
    T = np.asarray(T_world_ir, dtype=np.float64)
    hits = ms.cast(T[:3, 3], rays[0].astype(np.float64) @ T[:3, :3].T)
    seen = hits.valid & ok[0]
    p = np.where(seen[:, None], hits.p, np.nan)
    for pr in projectors:
        region |= lit_by(ms, p, hits.n, pr)
    return region.reshape(cam.height, cam.width)


@dataclass(frozen=True)
class DepthLoss:
    """Depth lost to other projectors in one sensor's region.

    Attributes
    ----------
    sensor : str
    region_px : int
        Pixels in the region.
    valid_alone_px : int
        Of those, pixels with depth when the sensor's projector is the only one on.
    lost_px : int
        Of those, pixels with no depth with the other projectors on.
    moved_px : int
        Pixels with depth both ways whose raw value moved by more than one pixel of disparity
        (``MOVED_RAW`` codes): wrong matches rather than holes.
    gained_px : int
        Pixels of the region with depth only with the others on.
    """

    sensor: str
    region_px: int
    valid_alone_px: int
    lost_px: int
    moved_px: int
    gained_px: int

    @property
    def lost_fraction(self) -> float:
        """lost_px / valid_alone_px; NaN when the region holds no depth."""
        return self.lost_px / self.valid_alone_px if self.valid_alone_px else float("nan")


def depth_loss(kinect: KinectModel, raw_alone: np.ndarray, raw_with: np.ndarray, region: np.ndarray,
               sensor: str = "") -> DepthLoss:
    """Compare one sensor's raw depth alone and with other projectors on, inside a region.

    Parameters
    ----------
    kinect : KinectModel
        The sensor (its depth offset aligns the raw depth with the IR grid the region is on).
    raw_alone, raw_with : (480, 640) uint16
        Raw depth as the sensor outputs it (with the (5, 4) px offset), same frame seed, its
        projector alone and with the others on.
    region : (480, 640) bool
        On the IR image's grid (:func:`overlap_region`, or all True for the whole frame).
    sensor : str

    Raises
    ------
    calib.errors.ImageInputError
        Raw depth that is not 11-bit integers of the IR camera's size, or a region of another
        shape; the message names the sensor.
    """
    shape, where = (kinect.ir.height, kinect.ir.width), f"sensor {sensor}" if sensor else ""
    raw_alone = check_raw_depth(np.asarray(raw_alone), shape, "raw depth alone", where)
    raw_with = check_raw_depth(np.asarray(raw_with), shape, "raw depth with the others", where)
    a = kinect.undo_depth_offset(raw_alone).astype(np.int32)
    b = kinect.undo_depth_offset(raw_with).astype(np.int32)
    region = np.asarray(region, dtype=bool)
    if a.shape != region.shape or b.shape != region.shape:
        raise ImageInputError(f"sensor {sensor}: raw depth {a.shape} / {b.shape} and region {region.shape} "
                              f"differ in shape")
    va, vb = (a != RAW_INVALID) & region, (b != RAW_INVALID) & region
    both = va & vb
    return DepthLoss(sensor, int(region.sum()), int(va.sum()), int((va & ~vb).sum()),
                     int((np.abs(a - b) > MOVED_RAW)[both].sum()), int((vb & ~va).sum()))


@dataclass(frozen=True)
class InterferenceReport:
    """Depth lost per sensor and pooled (sums of pixels over the sensors)."""

    losses: tuple[DepthLoss, ...]

    @property
    def by_sensor(self) -> dict[str, DepthLoss]:
        """The losses keyed by sensor name."""
        return {d.sensor: d for d in self.losses}

    @property
    def region_px(self) -> int:
        """Pixels in the regions, summed over the sensors."""
        return sum(d.region_px for d in self.losses)

    @property
    def valid_alone_px(self) -> int:
        """Region pixels with depth when each sensor's projector is alone, summed over the sensors."""
        return sum(d.valid_alone_px for d in self.losses)

    @property
    def lost_px(self) -> int:
        """Region pixels that lost their depth with the other projectors on, summed over the sensors."""
        return sum(d.lost_px for d in self.losses)

    @property
    def lost_fraction(self) -> float:
        """Lost over valid-alone pixels of every sensor's region; NaN when they hold no depth."""
        v = self.valid_alone_px
        return self.lost_px / v if v else float("nan")

    def table(self) -> str:
        """A plain-text table: one row per sensor and the total (lost % of the depth the
        region had with the sensor alone)."""
        rows = [f"{'sensor':<8}{'region px':>11}{'depth alone':>13}{'lost':>9}{'lost %':>9}{'moved':>8}"]
        for d in self.losses + (DepthLoss("all", self.region_px, self.valid_alone_px, self.lost_px,
                                          sum(d.moved_px for d in self.losses),
                                          sum(d.gained_px for d in self.losses)),):
            pct = "—" if not d.valid_alone_px else f"{100 * d.lost_fraction:.2f}"
            rows.append(f"{d.sensor:<8}{d.region_px:>11}{d.valid_alone_px:>13}{d.lost_px:>9}{pct:>9}{d.moved_px:>8}")
        return "\n".join(rows)
