"""Sensor layouts for planning: where each Kinect stands and where it looks, before any is bought.

A planner does not know intrinsics yet, so a layout file gives only the mounts; every sensor gets
the nominal Kinect v1 model (:func:`nominal_kinect`) unless the caller gives another. The full
rig YAML (``calib.rig_yaml``, ``docs/rig-yaml.md``) is what a calibration writes; ``kinectnet plan
search`` writes both. Schema version 1::

    kinectnet_layout: 1          # required
    name: bay-3                  # optional, default "layout"
    reference: K1                # optional, default: the first sensor
    searched_under: {...}        # optional: what a search wrote it under (vehicle, constraints); not read
    sensors:                     # required mapping name -> mount; file order is the rig's order
      K0: {position_m: [-1.7, -3.1, 1.0], yaw_deg: 0.0, pitch_deg: 0.0}
      K3: {position_m: [4.42, -1.95, 1.0], yaw_deg: 65.0}

World frame: z up, floor z = 0. ``yaw_deg`` is the angle of the optical axis from +y towards −x
(the paper's K3 at the +x end turns 65° towards the vehicle), ``pitch_deg`` its elevation above
the horizontal (positive: looking up; default 0, the paper's "parallel to the floor"). The
image's up stays as close to world up as the direction allows (no roll).
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from calib import yaml_checks as yc
from calib.atomic import atomic_write_text
from calib.camera import CameraModel
from calib.errors import ModelError, RigFileError
from calib.kinect import DepthModel, KinectModel
from calib.rig import Rig, RigSensor
from calib.transforms import invert_T, look_at

__all__ = ["LAYOUT_SCHEMA_VERSION", "SensorMount", "nominal_kinect", "T_world_sensor_from_mount",
           "mount_from_T_world_sensor", "rig_from_mounts", "mounts_from_rig", "is_layout_file",
           "load_layout", "save_layout", "rounded_mounts"]

LAYOUT_SCHEMA_VERSION = 1
#: Nominal Kinect v1 intrinsics (px): IR 580 (57° × 45° field of view), colour 525; no distortion.
NOMINAL_IR_FOCAL_PX = 580.0
NOMINAL_RGB_FOCAL_PX = 525.0


@dataclass(frozen=True)
class SensorMount:
    """Where one sensor stands and looks (world frame, metres and degrees; module docstring)."""

    name: str
    position_m: tuple[float, float, float]
    yaw_deg: float = 0.0
    pitch_deg: float = 0.0

    @property
    def T_world_sensor(self) -> np.ndarray:
        """World pose (4, 4) of the sensor's IR camera (``T_world_sensor_from_mount``)."""
        return T_world_sensor_from_mount(self.position_m, self.yaw_deg, self.pitch_deg)


def nominal_kinect() -> KinectModel:
    """A Kinect v1 with nominal intrinsics (no unit's own calibration yet)."""
    ir = CameraModel(640, 480, NOMINAL_IR_FOCAL_PX, NOMINAL_IR_FOCAL_PX, 319.5, 239.5)
    rgb = CameraModel(640, 480, NOMINAL_RGB_FOCAL_PX, NOMINAL_RGB_FOCAL_PX, 319.5, 239.5)
    return KinectModel(ir=ir, rgb=rgb, depth=DepthModel(focal_px=NOMINAL_IR_FOCAL_PX))


def T_world_sensor_from_mount(position_m, yaw_deg: float, pitch_deg: float = 0.0) -> np.ndarray:
    """World pose (4, 4) of an IR camera at ``position_m`` (3,) whose optical axis has yaw
    ``yaw_deg`` (from +y towards −x) and elevation ``pitch_deg``; image up as near world up."""
    eye = np.asarray(position_m, dtype=np.float64).reshape(3)
    yaw, pitch = np.radians(yaw_deg), np.radians(pitch_deg)
    if abs(pitch_deg) >= 89.0:
        raise ModelError(f"pitch {pitch_deg}°: a Kinect looking (nearly) straight up or down has no defined "
                         f"yaw; expected |pitch| < 89°")
    forward = np.array([-np.sin(yaw) * np.cos(pitch), np.cos(yaw) * np.cos(pitch), np.sin(pitch)])
    return look_at(eye, eye + forward, up=(0.0, 0.0, 1.0))


def mount_from_T_world_sensor(name: str, T_world_sensor: np.ndarray) -> SensorMount:
    """The mount (position, yaw, pitch) of a pose; roll is dropped (a planner's mounts have none)."""
    T = np.asarray(T_world_sensor, dtype=np.float64)
    z = T[:3, 2]
    yaw = float(np.degrees(np.arctan2(-z[0], z[1])))
    pitch = float(np.degrees(np.arcsin(np.clip(z[2], -1.0, 1.0))))
    return SensorMount(name, tuple(float(v) for v in T[:3, 3]), yaw, pitch)


def rig_from_mounts(mounts, reference: str | None = None, kinects: dict | None = None,
                    name: str = "layout") -> Rig:
    """A rig from mounts: each sensor's pose relative to ``reference`` (default: the first).

    Parameters
    ----------
    mounts : sequence of SensorMount
    reference : str or None
    kinects : dict of str → KinectModel, optional
        Models per sensor; missing ones are :func:`nominal_kinect`.
    name : str
    """
    mounts = list(mounts)
    if not mounts:
        raise ModelError(f"layout '{name}': no sensors (expected at least one mount)")
    kinects = kinects or {}
    ref = reference or mounts[0].name
    T_world = {m.name: m.T_world_sensor for m in mounts}
    if ref not in T_world:
        raise ModelError(f"layout '{name}': reference sensor '{ref}' is not one of {list(T_world)}")
    T_ref_world = invert_T(T_world[ref])
    sensors = [RigSensor(m.name, kinects.get(m.name) or nominal_kinect(), T_ref_world @ T_world[m.name])
               for m in mounts]
    return Rig(tuple(sensors), ref, T_world[ref], name=name)


def mounts_from_rig(rig: Rig) -> list[SensorMount]:
    """Each sensor's mount in the world (from ``T_world_ref`` and its pose)."""
    return [mount_from_T_world_sensor(n, rig.T_world_sensor(n)) for n in rig.names]


def is_layout_file(path) -> bool:
    """Whether ``path`` is a YAML file whose top level has ``kinectnet_layout`` (cheap peek)."""
    p = Path(path)
    if not p.is_file():
        return False
    try:
        head = p.read_text(errors="replace")[:4096]
    except OSError:
        return False
    return any(line.split("#")[0].strip().startswith("kinectnet_layout:") for line in head.splitlines())


@yc.raising(RigFileError)
def load_layout(path, kinects: dict | None = None) -> Rig:
    """Read a layout file (module docstring) as a rig of nominal Kinects.

    Raises
    ------
    calib.errors.RigFileError
        Missing file; not YAML; a missing, unknown or duplicate key; a position that is not 3
        finite numbers; a reference that is not a sensor. The message names the file and key.
    """
    path = Path(path)
    source = str(path)
    if not path.is_file():
        raise RigFileError(f"{path}: no such layout file ({'a folder' if path.is_dir() else 'not found'})")
    data, _ = yc.parse_yaml_bytes(path.read_bytes(), source, RigFileError)
    d = yc.mapping(data, source, "", "a layout mapping")
    yc.check_keys(d, source, "", ("kinectnet_layout", "sensors"), ("name", "reference", "searched_under"))
    if "searched_under" in d:
        yc.mapping(d["searched_under"], source, "searched_under", "what the layout was searched under")
    version = yc.integer(d["kinectnet_layout"], source, "kinectnet_layout")
    if version != LAYOUT_SCHEMA_VERSION:
        raise yc.err(source, "kinectnet_layout", f"expected schema version {LAYOUT_SCHEMA_VERSION}, found {version}")
    name = yc.optional_string(d.get("name"), source, "name") or "layout"
    sensors = yc.mapping(d["sensors"], source, "sensors", "a mapping of sensor name to mount")
    if not sensors:
        raise yc.err(source, "sensors", "expected at least one sensor, found none")
    mounts = []
    for sname, sd in sensors.items():
        key = yc.join("sensors", sname)
        sd = yc.mapping(sd, source, key, "a mount mapping (position_m, yaw_deg, pitch_deg)")
        yc.check_keys(sd, source, key, ("position_m",), ("yaw_deg", "pitch_deg"))
        pos = yc.numbers(sd["position_m"], 3, source, yc.join(key, "position_m"))
        yaw = yc.number(sd.get("yaw_deg", 0.0), source, yc.join(key, "yaw_deg"))
        pitch = yc.number(sd.get("pitch_deg", 0.0), source, yc.join(key, "pitch_deg"))
        if abs(pitch) >= 89.0:
            raise yc.err(source, yc.join(key, "pitch_deg"), f"expected |pitch| < 89°, found {pitch}")
        mounts.append(SensorMount(str(sname), tuple(pos), yaw, pitch))
    ref = d.get("reference")
    if ref is not None and str(ref) not in sensors:
        raise yc.err(source, "reference", f"expected one of the sensors {list(sensors)}, found {ref!r}")
    return rig_from_mounts(mounts, None if ref is None else str(ref), kinects, name)


#: A written layout's precision: positions to the millimetre, angles to a tenth of a degree (what
#: a tape measure and an inclinometer give; more digits would promise what no mount holds).
POSITION_DECIMALS = 3
ANGLE_DECIMALS = 1


def rounded_mounts(mounts) -> list[SensorMount]:
    """The mounts as a layout file holds them: positions to 1 mm, angles to 0.1°."""
    return [SensorMount(m.name, tuple(round(float(v), POSITION_DECIMALS) + 0.0 for v in m.position_m),
                        round(float(m.yaw_deg), ANGLE_DECIMALS) + 0.0, round(float(m.pitch_deg), ANGLE_DECIMALS) + 0.0)
            for m in mounts]


def _yaml_scalar(v) -> str:
    if isinstance(v, bool) or v is None:
        return {True: "true", False: "false", None: "null"}[v]
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        if not np.isfinite(v):
            return ".nan" if np.isnan(v) else ".inf" if v > 0 else "-.inf"
        return repr(float(v))
    return json.dumps(str(v), ensure_ascii=False)        # a JSON string is a YAML double-quoted one


def _yaml_lines(d: dict, indent: int) -> list[str]:
    out = []
    for k, v in d.items():
        if isinstance(v, dict):
            out += [f"{' ' * indent}{k}:"] + _yaml_lines(v, indent + 2)
        elif isinstance(v, (list, tuple)):
            out.append(f"{' ' * indent}{k}: [{', '.join(_yaml_scalar(x) for x in v)}]")
        else:
            out.append(f"{' ' * indent}{k}: {_yaml_scalar(v)}")
    return out


def save_layout(path, rig_or_mounts, reference: str | None = None, name: str | None = None,
                searched_under: dict | None = None) -> Path:
    """Write a layout file (atomically) from a rig or a list of mounts; returns the path.

    Positions are rounded to 1 mm and angles to 0.1° (``POSITION_DECIMALS``, ``ANGLE_DECIMALS``).
    ``searched_under``: a mapping (of numbers, strings, lists and mappings) written under that key,
    e.g. the vehicle and constraints a search found it for; :func:`load_layout` accepts and skips it.
    """
    if isinstance(rig_or_mounts, Rig):
        mounts = mounts_from_rig(rig_or_mounts)
        reference = reference or rig_or_mounts.reference
        name = name or rig_or_mounts.name
    else:
        mounts = list(rig_or_mounts)
    lines = [f"kinectnet_layout: {LAYOUT_SCHEMA_VERSION}", f"name: {name or 'layout'}"]
    if reference:
        lines.append(f"reference: {reference}")
    lines.append("sensors:")
    for m in rounded_mounts(mounts):
        x, y, z = (repr(v) for v in m.position_m)
        yaw, pitch = repr(m.yaw_deg), repr(m.pitch_deg)
        lines.append(f"  {m.name}: {{position_m: [{x}, {y}, {z}], yaw_deg: {yaw}, pitch_deg: {pitch}}}")
    if searched_under:
        lines += ["searched_under:"] + _yaml_lines(searched_under, 2)
    p = Path(path)
    atomic_write_text(p, "\n".join(lines) + "\n")
    return p
