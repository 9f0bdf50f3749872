"""What each stage of the experiment writes, one dataclass per JSON file, with the unit in the
name of every measured field.

A stage builds its record and writes it (:func:`write_record`); the report reads the records
back (:func:`read_record`) and nothing else, so a resumed run and a fresh one report alike and
a file an earlier version or a hand wrote wrongly is refused by name (:class:`RecordError`)
rather than read as a missing number.

The naming rule, which ``tests/kinectnet/experiment/test_records.py`` checks on every field: a
float carries its unit as a suffix (:data:`UNIT_SUFFIXES`: ``_mm``, ``_deg``, ``_px``, ``_pct``,
``_fraction``, ``_s`` …) unless it is dimensionless by its model (:data:`DIMENSIONLESS`: the
distortion coefficients); an int is a count of what it names; a str is a name or a text.
"""
from __future__ import annotations

import dataclasses
import json
import math
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

from calib.atomic import atomic_write_json
from calib.evaluation import pose_error
from kinectnet.errors import RecordError

__all__ = ["RecordError", "Record", "write_record", "read_record", "UNIT_SUFFIXES", "DIMENSIONLESS",
           "PoseError", "ExactPoseError", "PaperPairError", "CornerCheck", "RenderCheck", "PairRecord",
           "SensorPoseRecord", "LoopRecord", "NetworkRecord", "FloorFit", "FloorRecord", "SensorDepthLoss",
           "DepthLosses", "InterferenceRecord", "SlotTime", "ScheduleRecord", "ScanRecord", "Dimension",
           "DIMENSIONS", "VehicleTruth", "FusedMethod", "SurfaceRecord", "IcpPair", "IcpPoseErrors", "IcpRecord",
           "MeshRecord", "FusionRecord", "Intrinsics", "Table1Camera", "Table1Sensor", "Table2Row", "Table2Sensor",
           "read_internal_report", "table1_from_internal", "table2_from_internal"]

#: Suffixes that name a float's unit.
UNIT_SUFFIXES = ("_mm", "_m", "_cm", "_px", "_deg", "_pct", "_fraction", "_s", "_kdu", "seconds")
#: Floats without a unit by their model: the Brown–Conrady distortion coefficients.
DIMENSIONLESS = frozenset({"k1", "k2", "p1", "p2", "k3"})


R = TypeVar("R", bound="Record")


class Record:
    """Mixin of the stage records: :meth:`to_json` (plain dicts, lists, numbers; NaN kept for the
    writer to turn into null) and :meth:`from_json` (checks every field, nested records too)."""

    def to_json(self) -> dict:
        """The record as plain dicts, lists and numbers (NaN kept; the JSON writer turns it into null)."""
        return _to_json(self)

    @classmethod
    def from_json(cls: type[R], doc: Any, where: str = "") -> R:
        """The record read from ``doc`` (a parsed JSON value), every field checked, nested records too.

        Parameters
        ----------
        doc : object
            What the record's file holds.
        where : str, optional
            Names the file (or the place in it) in the messages; default: the class's name.

        Raises
        ------
        RecordError
            A field missing or of the wrong kind (names ``where`` and the field).
        """
        return _from_json(cls, doc, where or cls.__name__)


def _to_json(v):
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        return {f.name: _to_json(getattr(v, f.name)) for f in dataclasses.fields(v)}
    if isinstance(v, dict):
        return {str(k): _to_json(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_to_json(x) for x in v]
    return v


def _kind(v) -> str:
    return "null" if v is None else type(v).__name__


def _from_json(tp, v, where: str):
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        if v is None and type(None) in args:
            return None
        (inner,) = [a for a in args if a is not type(None)]
        return _from_json(inner, v, where)
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        if not isinstance(v, dict):
            raise RecordError(f"{where}: expected an object ({tp.__name__}), found {_kind(v)}")
        hints = typing.get_type_hints(tp)
        kw = {}
        for f in dataclasses.fields(tp):
            if f.name in v:
                kw[f.name] = _from_json(hints[f.name], v[f.name], f"{where}.{f.name}")
            elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise RecordError(f"{where}: the field '{f.name}' is missing (found {sorted(v)})")
        return tp(**kw)
    if origin is dict:
        if not isinstance(v, dict):
            raise RecordError(f"{where}: expected an object, found {_kind(v)}")
        return {k: _from_json(args[1], x, f"{where}.{k}") for k, x in v.items()}
    if origin is list:
        if not isinstance(v, list):
            raise RecordError(f"{where}: expected a list, found {_kind(v)}")
        return [_from_json(args[0], x, f"{where}[{i}]") for i, x in enumerate(v)]
    if tp is float:
        if v is None:           # the writer's null for NaN: a value that could not be measured
            return math.nan
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise RecordError(f"{where}: expected a number, found {_kind(v)}")
        return float(v)
    if tp is int:
        if isinstance(v, bool) or not isinstance(v, int):
            raise RecordError(f"{where}: expected a whole number, found {_kind(v)} {v!r}")
        return v
    if tp in (str, bool):
        if not isinstance(v, tp):
            raise RecordError(f"{where}: expected a {tp.__name__}, found {_kind(v)}")
        return v
    return v        # Any


def write_record(path: Path, record: Record) -> None:
    """Write ``record`` to ``path`` atomically as strict JSON (NaN and inf become null)."""
    atomic_write_json(path, record.to_json())


def read_record(cls: type[R], path: Path) -> R | None:
    """The record a stage wrote at ``path``, or None where it wrote none.

    Raises
    ------
    RecordError
        The file is not JSON, or not the record ``cls`` (names the file and the field).
    """
    path = Path(path)
    if not path.is_file():
        return None
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise RecordError(f"{path}: expected the JSON of a {cls.__name__}, found unreadable text ({e})") from None
    return cls.from_json(doc, str(path))


def _nan_if_none(v) -> float:
    return math.nan if v is None else float(v)


# --- poses ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class PoseError(Record):
    """An estimated pose against the truth (NaN: no estimate)."""

    translation_mm: float
    rotation_deg: float

    @classmethod
    def of(cls, T, T_true) -> "PoseError":
        """The error of ``T`` (4×4, or None: no estimate) against ``T_true``."""
        if T is None:
            return cls(math.nan, math.nan)
        dt, dr = pose_error(T, T_true)
        return cls(1000 * float(dt), float(dr))


@dataclass(frozen=True)
class ExactPoseError(PoseError):
    """A sensor's pose by the exact method, with its 1σ (norms of the translation and rotation σ)."""

    sigma_mm: float = math.nan
    sigma_deg: float = math.nan


@dataclass(frozen=True)
class PaperPairError(PoseError):
    """A pair's pose by the paper's method, with the placements it used."""

    placements_used: int = 0


# --- render_check.json ---------------------------------------------------------------------------
@dataclass(frozen=True)
class CornerCheck(Record):
    """The board corners OpenCV found in one camera's first views, against the renders' truth."""

    found: int
    images: int
    rms_px: float
    over_1px: int


@dataclass(frozen=True)
class RenderCheck(Record):
    """``render_check.json``: sensor → ``ir`` / ``rgb`` → :class:`CornerCheck`."""

    views_per_sensor: int
    sensors: dict[str, dict[str, CornerCheck]]


# --- calibration/network.json --------------------------------------------------------------------
@dataclass(frozen=True)
class PairRecord(Record):
    placements: int
    exact: PoseError
    paper: PaperPairError


@dataclass(frozen=True)
class SensorPoseRecord(Record):
    exact: ExactPoseError
    paper: PoseError
    chain: str


@dataclass(frozen=True)
class LoopRecord(Record):
    """A cycle of the overlap graph and how far its poses fail to close."""

    cycle: list[str]
    translation_mm: float
    rotation_deg: float


@dataclass(frozen=True)
class NetworkRecord(Record):
    """``calibration/network.json``: both methods' errors per pair (``"A-B"``) and per sensor."""

    reference: str
    overlap_pairs: list[list[str]]
    pairs: dict[str, PairRecord]
    sensors: dict[str, SensorPoseRecord]
    paper_uncalibrated: list[str]
    loops: list[LoopRecord]
    corner_noise_px: float | None
    seconds: float


# --- floor.json ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class FloorFit(Record):
    """One method's floor of the empty bay against the true floor; ``error`` where none was found."""

    file: str | None = None
    points: int | None = None
    floor_points: dict[str, int] = field(default_factory=dict)
    rms_mm: float = math.nan
    tilt_error_deg: float = math.nan
    #: > 0: the true floor lies above the plane (heights come out that much too large)
    offset_error_at_origin_mm: float = math.nan
    error: str | None = None


@dataclass(frozen=True)
class FloorRecord(Record):
    """``floor.json``."""

    frames_per_sensor: int
    methods: dict[str, FloorFit]


# --- scan_<vehicle>.json -------------------------------------------------------------------------
@dataclass(frozen=True)
class SensorDepthLoss(Record):
    region_px: int
    valid_alone_px: int
    lost_px: int
    moved_px: int


@dataclass(frozen=True)
class DepthLosses(Record):
    """Depth lost in the overlap regions under one way of projecting (pooled and per sensor)."""

    lost_fraction: float
    region_px: int
    per_sensor: dict[str, SensorDepthLoss]
    table: str

    @classmethod
    def of(cls, rep) -> "DepthLosses":
        """From a :class:`sim.interference.InterferenceReport`."""
        return cls(rep.lost_fraction, rep.region_px,
                   {d.sensor: SensorDepthLoss(d.region_px, d.valid_alone_px, d.lost_px, d.moved_px)
                    for d in rep.losses}, rep.table())


@dataclass(frozen=True)
class InterferenceRecord(Record):
    all_on_lost_fraction: float
    slotted_lost_fraction: float
    paper_slots_lost_fraction: float
    slotted_whole_frame_lost_fraction: float
    #: ``"B by A"`` → the share of B's depth A's projector takes
    pair_lost_fraction: dict[str, float]
    interfering_pairs: list[list[str]]
    all_on: DepthLosses
    slotted: DepthLosses
    paper_slots: DepthLosses


@dataclass(frozen=True)
class SlotTime(Record):
    sensors: list[str]
    capture_window_s: list[float]


@dataclass(frozen=True)
class ScheduleRecord(Record):
    total_s: float
    slots: list[SlotTime]


@dataclass(frozen=True)
class ScanRecord(Record):
    """``scan_<vehicle>.json``: the slots, the interference they avoid, the depth on each part."""

    vehicle: str
    slots: list[list[str]]
    paper_slots: list[list[str]]
    interference: InterferenceRecord
    #: part (windshield, tyres, …) → share of the pixels looking at it that have depth
    depth_on_parts_fraction: dict[str, float]
    parts_absent: list[str]
    schedule: ScheduleRecord


# --- fusion_<vehicle>.json -----------------------------------------------------------------------
#: Table 3's dimensions.
DIMENSIONS = ("height", "length", "wheelbase")


@dataclass(frozen=True)
class VehicleTruth(Record):
    """A vehicle's true dimensions (NaN where unknown, e.g. a loaded mesh's wheelbase)."""

    height_mm: float
    length_mm: float
    wheelbase_mm: float

    def mm(self, dimension: str) -> float | None:
        """The truth of ``dimension`` (one of :data:`DIMENSIONS`), None where unknown."""
        v = getattr(self, f"{dimension}_mm")
        return None if not math.isfinite(v) else float(v)

    def by_dimension(self) -> dict[str, float | None]:
        """``{"height": mm, "length": mm, "wheelbase": mm or None}`` (a capture's scene ``truth_mm``)."""
        return {d: self.mm(d) for d in DIMENSIONS}


@dataclass(frozen=True)
class Dimension(Record):
    """One entry of Table 3: the truth, the model's value and the error (NaN: none)."""

    truth_mm: float
    model_mm: float
    error_pct: float

    @classmethod
    def of(cls, model_mm, truth_mm) -> "Dimension":
        """The error |model − truth| / truth in % (NaN where either is unknown)."""
        m, t = _nan_if_none(model_mm), _nan_if_none(truth_mm)
        return cls(t, m, 100 * abs(m - t) / t if math.isfinite(m) and math.isfinite(t) else math.nan)


@dataclass(frozen=True)
class FusedMethod(Record):
    """One method's fused cloud and what was measured from it."""

    dimensions: dict[str, Dimension]
    floor: str
    ply: str
    points: int
    sensors: list[str]
    sensors_missing: list[str]
    wheelbase_from_tyres: Dimension | None = None
    error: str | None = None


@dataclass(frozen=True)
class SurfaceRecord(Record):
    """The fused body points against the true body's surface."""

    object: str
    points: int
    within_3sigma: int
    within_3sigma_fraction: float
    median_mm: float
    p95_mm: float


@dataclass(frozen=True)
class IcpPair(Record):
    target: str
    source: str
    status: str
    overlap_points: int
    median_before_mm: float
    median_after_mm: float
    rms_before_mm: float
    rms_after_mm: float
    translation_mm: float
    rotation_deg: float
    message: str


@dataclass(frozen=True)
class IcpPoseErrors(Record):
    before: PoseError
    after: PoseError


@dataclass(frozen=True)
class IcpRecord(Record):
    """ICP along the overlap graph and its effect on the poses, the surface and Table 3."""

    helped: bool
    verdict: str
    pairs: list[IcpPair]
    pose_errors: dict[str, IcpPoseErrors]
    within_3sigma_after_fraction: float
    dimensions_after: dict[str, Dimension]


@dataclass(frozen=True)
class MeshRecord(Record):
    ply: str
    vertices: int
    triangles: int
    voxel_m: float


@dataclass(frozen=True)
class FusionRecord(Record):
    """``fusion_<vehicle>.json``."""

    vehicle: str
    methods: dict[str, FusedMethod]
    surface: SurfaceRecord
    icp: IcpRecord | None = None
    mesh: MeshRecord | None = None


# --- Tables 1 and 2, from calibrate internal's report ------------------------------------------
@dataclass(frozen=True)
class Intrinsics(Record):
    """A camera's Table 1 parameters (or their errors)."""

    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float
    k1: float
    k2: float
    p1: float
    p2: float
    k3: float


_INTRINSICS = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3")


def _intrinsics(d: dict, rename: dict | None = None) -> Intrinsics:
    rename = rename or {}
    return Intrinsics(*(_nan_if_none(d.get(rename.get(k, k))) for k in _INTRINSICS))


@dataclass(frozen=True)
class Table1Camera(Record):
    estimate: Intrinsics
    truth: Intrinsics | None
    error: Intrinsics | None
    rms_px: float
    views_used: int
    paper_rms_px: float | None


@dataclass(frozen=True)
class Table1Sensor(Record):
    ir: Table1Camera
    rgb: Table1Camera


@dataclass(frozen=True)
class Table2Row(Record):
    """Table 2: the RGB camera's position in the IR frame (cm) and R = Rz·Ry·Rx (degrees)."""

    Tx_cm: float
    Ty_cm: float
    Tz_cm: float
    Rx_deg: float
    Ry_deg: float
    Rz_deg: float


@dataclass(frozen=True)
class Table2Sensor(Record):
    estimate: Table2Row
    truth: Table2Row | None
    error: Table2Row | None
    error_mm_deg: PoseError | None


def read_internal_report(path) -> dict:
    """``calibrate internal``'s ``internal_report.json`` (its own format, docs/outputs.md), or a
    report of no sensor where the internal stage wrote none."""
    path = Path(path)
    return json.loads(path.read_text()) if path.is_file() else {"sensors": []}


def table1_from_internal(report: dict, paper_rms_px: dict) -> dict[str, Table1Sensor]:
    """Table 1 per sensor from ``internal_report.json`` (:mod:`kinectnet.calibrate.report`);
    ``paper_rms_px``: sensor → camera → the paper's RMS (empty for another rig)."""
    out = {}
    for s in report["sensors"]:
        cams = {}
        for cam in ("ir", "rgb"):
            c = s[cam]
            cams[cam] = Table1Camera(
                _intrinsics(c["estimate"]), None if c["truth"] is None else _intrinsics(c["truth"]),
                # the report's errors: fx, fy estimate − truth (px), cx_px, cy_px (px)
                None if c["errors"] is None else _intrinsics(c["errors"], {"cx": "cx_px", "cy": "cy_px"}),
                _nan_if_none(c["rms_px"]), len(c["views_used"]), paper_rms_px.get(s["sensor"], {}).get(cam))
        out[s["sensor"]] = Table1Sensor(**cams)
    return out


def table2_from_internal(report: dict) -> dict[str, Table2Sensor]:
    """Table 2 per sensor from ``internal_report.json``."""
    out = {}
    for s in report["sensors"]:
        t = s["T_rgb_ir"]
        err = t["errors"]
        out[s["sensor"]] = Table2Sensor(
            Table2Row(**{k: _nan_if_none(v) for k, v in t["estimate"]["table2"].items()}),
            None if t["truth"] is None else Table2Row(**t["truth"]["table2"]),
            None if err is None else Table2Row(**err["table2"]),
            None if err is None else PoseError(_nan_if_none(err["final"]["translation_mm"]),
                                               _nan_if_none(err["final"]["rotation_deg"])))
    return out
