"""A rig with a loop: six Kinects in a ring around a vehicle, each facing the ring's centre.

Neighbours are 60° apart around a circle of 3.2 m radius (3.2 m apart), so each pair overlaps in
front of the vehicle's side between them and the overlap graph is one cycle of six: what the
network's joint solve can close and a chain from the reference cannot. The models are the
paper's Kinects (Tables 1, 2), reused around the ring (R5 has K0's).

Rings of other sizes keep that spacing (:func:`ring_radius_m`): neighbours stay 3.2 m apart, so
each pair overlaps as the six-ring's do and the overlap graph stays one cycle of ``n``. On a
3.2 m circle instead, 24 sensors stand 0.84 m apart and each overlaps its seven nearest on either
side (168 pairs, not 24): the graph, and the calibration's work, would grow as n², not n.
"""
from __future__ import annotations

import numpy as np

from calib.errors import ModelError
from calib.rig import Rig, RigSensor
from calib.transforms import invert_T, look_at
from scenes.paper_rig import MOUNT_HEIGHT_M, SENSOR_NAMES, paper_kinect

RING_SENSORS = tuple(f"R{i}" for i in range(6))
RING_RADIUS_M = 3.2
#: Neighbours' distance (m) on the six-ring (a hexagon's side is its radius).
RING_SPACING_M = RING_RADIUS_M


def ring_radius_m(n: int, spacing_m: float = RING_SPACING_M) -> float:
    """Radius (m, rounded to the mm a layout is measured in) of a ring of ``n`` sensors whose
    neighbours stand ``spacing_m`` apart: ``spacing / (2 sin(π/n))``; 3.2 m for six.

    Raises
    ------
    ModelError
        ``n`` below 3 (no ring) or a spacing that is not positive.
    """
    if int(n) != n or n < 3:
        raise ModelError(f"ring rig: n must be an integer ≥ 3 (sensors around the ring), found {n!r}")
    if not spacing_m > 0:
        raise ModelError(f"ring rig: spacing_m must be positive (m between neighbours), found {spacing_m!r}")
    return round(spacing_m / (2.0 * np.sin(np.pi / n)), 3)


def T_world_ring_sensor(index: int, n: int = 6, radius_m: float = RING_RADIUS_M) -> np.ndarray:
    """World pose of ring sensor ``index``: on the circle at angle −90° + index·360°/n (R0 on
    the −y side, like the paper's K1), looking at the centre, level, at the paper's height."""
    a = np.radians(-90.0 + index * 360.0 / n)
    eye = np.array([radius_m * np.cos(a), radius_m * np.sin(a), MOUNT_HEIGHT_M])
    return look_at(eye, np.array([0.0, 0.0, MOUNT_HEIGHT_M]), up=(0.0, 0.0, 1.0))


def ring_rig(n: int = 6, radius_m: float | None = None) -> Rig:
    """``n`` sensors R0… in a ring, R0 the reference; ``radius_m`` by default
    :func:`ring_radius_m` (neighbours 3.2 m apart, as on the six-ring)."""
    if radius_m is None:
        radius_m = ring_radius_m(n)
    names = [f"R{i}" for i in range(n)]
    T_world_ref = T_world_ring_sensor(0, n, radius_m)
    T_ref_world = invert_T(T_world_ref)
    sensors = [RigSensor(name, paper_kinect(SENSOR_NAMES[i % len(SENSOR_NAMES)]),
                         T_ref_world @ T_world_ring_sensor(i, n, radius_m)) for i, name in enumerate(names)]
    return Rig(tuple(sensors), names[0], T_world_ref, name="ring")
