"""``device.json``: the device's depth parameters as fakenect's ``record`` writes them and its
player reads them back (docs/hardware.md, "Recordings").
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from calib import yaml_checks as yc
from hardware.errors import RecordingError
from hardware.protocol import DepthParameters
from hardware.recording.names import DEVICE_NAME


# --- device.json: the device's depth parameters, as fakenect's record writes them -------------
# JSON key in reg_info.zero_plane_info → DepthParameters field (units: cm, cm, mm, mm, as the
# firmware reports them and libfreenect_registration.h documents them).
_ZERO_PLANE_KEYS = (("dcmos_emitter_distance", "dcmos_emitter_dist_cm"),
                    ("dcmos_rcmos_distance", "dcmos_rcmos_dist_cm"),
                    ("reference_distance", "reference_distance_mm"),
                    ("reference_pixel_size", "reference_pixel_size_mm"))
# Those that raw → mm divides by (or scales everything with): zero would give nonsense depth.
_POSITIVE = ("dcmos_emitter_dist_cm", "reference_distance_mm", "reference_pixel_size_mm")
_U16_MAX = 65535


def _checked_depth_parameters(values: dict, const_shift, source: str, key_of) -> DepthParameters:
    """DepthParameters from field → value, each checked; messages name ``source`` and ``key_of(field)``."""
    for name, v in values.items():
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)) \
                or not math.isfinite(v):
            raise RecordingError(f"{source}: {key_of(name)}: expected a finite number, found {yc.describe(v)}")
        if name in _POSITIVE and not v > 0:
            raise RecordingError(f"{source}: {key_of(name)}: expected a number > 0 (raw → mm divides by it), "
                                 f"found {yc.describe(v)}")
    cs = const_shift
    if isinstance(cs, (bool, np.bool_)) or not isinstance(cs, (int, float, np.integer, np.floating)) \
            or not math.isfinite(cs) or cs != int(cs) or not 0 <= cs <= _U16_MAX:
        raise RecordingError(f"{source}: {key_of('const_shift')}: expected an integer 0..{_U16_MAX} (the "
                             f"firmware's u16 const shift), found {yc.describe(cs)}")
    return DepthParameters(**{k: float(v) for k, v in values.items()}, const_shift=int(cs))


def _device_json(p: DepthParameters) -> bytes:
    """device.json's text for ``p``: record.c's structure, only the keys whose values we know."""
    doc = {"reg_info": {"zero_plane_info": {key: float(getattr(p, field)) for key, field in _ZERO_PLANE_KEYS}},
           "const_shift": int(p.const_shift)}
    # 4-space indentation, as parson's pretty printer (record.c) writes; repr-exact floats.
    return (json.dumps(doc, indent=4) + "\n").encode("ascii")


def _refuse_duplicates(pairs):
    d = {}
    for k, v in pairs:
        if k in d:   # parson refuses such a file too (and fakenect then reads zeros)
            raise ValueError(f"duplicate key {k!r}")  # builtin: json.loads' hook; _read_device_json names the file
        d[k] = v
    return d


def _refuse_constant(name):
    raise ValueError(f"{name} is not a JSON number")  # builtin: json.loads' hook; _read_device_json names the file


def _read_device_json(folder: Path) -> DepthParameters | None:
    """The depth parameters in ``folder/device.json``; None where there is no such file."""
    p = folder / DEVICE_NAME
    if not p.exists():
        return None   # older recordings (ours too, before device.json was written) have none: fakenect goes on too
    try:
        raw = p.read_bytes()
    except OSError as e:
        raise RecordingError(f"{p}: cannot read ({e.strerror or e})") from e
    try:
        doc = json.loads(raw.decode("utf-8"), object_pairs_hook=_refuse_duplicates,
                         parse_constant=_refuse_constant)
    except UnicodeDecodeError as e:
        raise RecordingError(f"{p}: expected UTF-8 JSON text, found undecodable bytes at byte {e.start}") from e
    except json.JSONDecodeError as e:
        raise RecordingError(f"{p}: not valid JSON at line {e.lineno}, column {e.colno}: {e.msg}") from e
    except ValueError as e:
        raise RecordingError(f"{p}: not valid JSON: {e}") from e
    want = ("expected libfreenect's record layout {\"reg_info\": {\"zero_plane_info\": {"
            + ", ".join(k for k, _ in _ZERO_PLANE_KEYS) + "}, …}, \"const_shift\": …}")

    def obj(v, key: str) -> dict:
        if not isinstance(v, dict):
            raise RecordingError(f"{p}: {key}: expected a JSON object, found {yc.describe(v)}; {want}")
        return v

    def get(d: dict, key: str, path: str):
        if key not in d:
            raise RecordingError(f"{p}: {path}: missing; {want}")
        return d[key]

    top = obj(doc, "(top level)")
    zp = obj(get(obj(get(top, "reg_info", "reg_info"), "reg_info"), "zero_plane_info",
                 "reg_info.zero_plane_info"), "reg_info.zero_plane_info")
    values = {field: get(zp, key, f"reg_info.zero_plane_info.{key}") for key, field in _ZERO_PLANE_KEYS}
    const_shift = get(top, "const_shift", "const_shift")
    json_key = {field: f"reg_info.zero_plane_info.{key}" for key, field in _ZERO_PLANE_KEYS}
    json_key["const_shift"] = "const_shift"
    return _checked_depth_parameters(values, const_shift, str(p), json_key.__getitem__)


def depth_parameters_of(device) -> DepthParameters | None:
    """The depth parameters a device reports, to write into its recording's ``device.json``.

    Parameters
    ----------
    device : hardware.device.Device
        A Kinect on USB (:class:`hardware.pyusb_driver.KinectUSB`, open: it reads them when it
        opens), a :class:`ReplayDevice` (its recording's), or a simulated device
        (:class:`hardware.sim_device.SimulatedDevice`: the parameters that reproduce its true
        depth model exactly, :meth:`DepthParameters.from_depth_model`, as the emulated USB
        Kinect reports for it).

    Returns
    -------
    DepthParameters or None
        None where the device reports none (a KinectUSB not opened yet, a recording without
        ``device.json``, a device of another kind).
    """
    p = getattr(device, "depth_parameters", None)
    if p is not None:
        return p
    k = getattr(device, "kinect", None)
    if k is not None and hasattr(k, "depth") and hasattr(k, "T_ir_rgb"):
        # The IR → RGB distance is the firmware's dcmos_rcmos_dist: the rig model's own.
        return DepthParameters.from_depth_model(k.depth.focal_px, k.depth.baseline_m, k.depth.doff,
                                                float(np.linalg.norm(np.asarray(k.T_ir_rgb)[:3, 3])))
    return None
