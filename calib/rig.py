"""A rig: named Kinects, each with its pose ``T_ref_sensor`` in the reference sensor's frame.

The sensor frame is the Kinect's IR camera frame. ``T_world_ref`` places the reference sensor in
the world (z up, floor at z = 0); the simulator needs it, calibration does not.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from calib.errors import ModelError
from calib.kinect import KinectModel
from calib.transforms import check_T, invert_T


@dataclass(frozen=True, eq=False)
class RigSensor:
    """One sensor of a rig.

    Parameters
    ----------
    name : str
        The sensor's name in the rig ("K0").
    kinect : KinectModel
        Its intrinsics, RGB↔IR extrinsics and depth model.
    T_ref_sensor : ndarray (4, 4)
        Maps points in this sensor's IR frame to the reference sensor's IR frame (metres).
    serial : str or None
        The device serial a real rig maps this name to.
    """

    name: str
    kinect: KinectModel
    T_ref_sensor: np.ndarray = field(default_factory=lambda: np.eye(4))
    serial: str | None = None

    def __post_init__(self):
        object.__setattr__(self, "T_ref_sensor", check_T(self.T_ref_sensor, f"sensor {self.name}: T_ref_sensor"))


@dataclass(frozen=True, eq=False)
class Rig:
    """Named sensors with their poses relative to ``reference``.

    Parameters
    ----------
    sensors : list of RigSensor
        In a fixed order (the order of the rig file).
    reference : str
        Name of the reference sensor; its ``T_ref_sensor`` must be the identity.
    T_world_ref : ndarray (4, 4)
        Pose of the reference sensor in the world frame.
    name : str
        A label for reports.
    """

    sensors: tuple[RigSensor, ...]
    reference: str
    T_world_ref: np.ndarray = field(default_factory=lambda: np.eye(4))
    name: str = "rig"

    def __post_init__(self):
        sensors = tuple(self.sensors)
        object.__setattr__(self, "sensors", sensors)
        if not sensors:
            raise ModelError(f"rig '{self.name}' has no sensors")
        names = [s.name for s in sensors]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ModelError(f"rig '{self.name}': sensor names must be unique, repeated: {dup}")
        if self.reference not in names:
            raise ModelError(f"rig '{self.name}': reference sensor '{self.reference}' is not one of {names}")
        T_ref = self.sensor(self.reference).T_ref_sensor
        if np.abs(T_ref - np.eye(4)).max() > 1e-9:
            raise ModelError(f"rig '{self.name}': the reference sensor '{self.reference}' must have "
                             f"T_ref_sensor = identity")
        object.__setattr__(self, "T_world_ref", check_T(self.T_world_ref, f"rig '{self.name}': T_world_ref"))

    @property
    def names(self) -> list[str]:
        return [s.name for s in self.sensors]

    def __len__(self) -> int:
        return len(self.sensors)

    def __iter__(self):
        return iter(self.sensors)

    def sensor(self, name: str) -> RigSensor:
        for s in self.sensors:
            if s.name == name:
                return s
        raise ModelError(f"rig '{self.name}' has no sensor '{name}'; its sensors are {self.names}")

    def kinect(self, name: str) -> KinectModel:
        return self.sensor(name).kinect

    def T_world_sensor(self, name: str) -> np.ndarray:
        """Pose of a sensor's IR camera in the world."""
        return self.T_world_ref @ self.sensor(name).T_ref_sensor

    def T_a_b(self, a: str, b: str) -> np.ndarray:
        """Maps points in sensor b's IR frame to sensor a's IR frame."""
        return invert_T(self.sensor(a).T_ref_sensor) @ self.sensor(b).T_ref_sensor

    def with_sensor(self, sensor: RigSensor) -> "Rig":
        """A copy with one sensor replaced (by name)."""
        return Rig(tuple(sensor if s.name == sensor.name else s for s in self.sensors),
                   self.reference, self.T_world_ref, self.name)
