"""A rig with a loop: six Kinects in a ring around a vehicle, each facing the ring's centre.

Neighbours are 60° apart around a circle of 3.2 m radius (3.2 m apart), so each pair overlaps in
front of the vehicle's side between them and the overlap graph is one cycle of six: what the
network's joint solve can close and a chain from the reference cannot. The models are the
paper's Kinects (Tables 1, 2), reused around the ring (R5 has K0's).
"""
from __future__ import annotations

import numpy as np

from calib.rig import Rig, RigSensor
from calib.transforms import invert_T, look_at
from scenes.paper_rig import MOUNT_HEIGHT_M, SENSOR_NAMES, paper_kinect

RING_SENSORS = tuple(f"R{i}" for i in range(6))
RING_RADIUS_M = 3.2


def T_world_ring_sensor(index: int, n: int = 6, radius_m: float = RING_RADIUS_M) -> np.ndarray:
    """World pose of ring sensor ``index``: on the circle at angle −90° + index·360°/n (R0 on
    the −y side, like the paper's K1), looking at the centre, level, at the paper's height."""
    a = np.radians(-90.0 + index * 360.0 / n)
    eye = np.array([radius_m * np.cos(a), radius_m * np.sin(a), MOUNT_HEIGHT_M])
    return look_at(eye, np.array([0.0, 0.0, MOUNT_HEIGHT_M]), up=(0.0, 0.0, 1.0))


def ring_rig(n: int = 6, radius_m: float = RING_RADIUS_M) -> Rig:
    """``n`` sensors R0… in a ring, R0 the reference."""
    names = [f"R{i}" for i in range(n)]
    T_world_ref = T_world_ring_sensor(0, n, radius_m)
    T_ref_world = invert_T(T_world_ref)
    sensors = [RigSensor(name, paper_kinect(SENSOR_NAMES[i % len(SENSOR_NAMES)]),
                         T_ref_world @ T_world_ring_sensor(i, n, radius_m)) for i, name in enumerate(names)]
    return Rig(tuple(sensors), names[0], T_world_ref, name="ring")
