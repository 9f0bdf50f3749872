"""kinectnet.experiment.records: every measured field names its unit, a record survives its JSON,
and a stage file that is not its record is refused by name."""
import inspect
import json
import math
import typing

import numpy as np
import pytest

from calib.atomic import json_text
from calib.transforms import make_T
from kinectnet.experiment import records as rec
from kinectnet.experiment.records import (DIMENSIONLESS, UNIT_SUFFIXES, Dimension, FusedMethod, FusionRecord,
                                          NetworkRecord, PoseError, RecordError, SurfaceRecord, VehicleTruth,
                                          read_record, write_record)


def _records():
    return [c for _, c in inspect.getmembers(rec, inspect.isclass)
            if issubclass(c, rec.Record) and c is not rec.Record and c.__module__ == rec.__name__]


def _holds_float(tp) -> bool:
    """Whether a field's type holds measured floats (float, float | None, dict[str, float], list[float])."""
    if tp is float:
        return True
    return any(_holds_float(a) for a in typing.get_args(tp) if a is not str)


def test_every_float_field_names_its_unit():
    bad = []
    for cls in _records():
        for name, tp in typing.get_type_hints(cls).items():
            if _holds_float(tp) and name not in DIMENSIONLESS and not name.endswith(UNIT_SUFFIXES):
                bad.append(f"{cls.__name__}.{name}")
    assert len(_records()) >= 30
    assert not bad, f"float fields without a unit in their name: {bad}"


def _fusion() -> FusionRecord:
    dims = {"height": Dimension.of(1471.0, 1460.0), "length": Dimension.of(4391.0, 4300.0),
            "wheelbase": Dimension.of(float("nan"), 2550.0)}
    return FusionRecord("car", {"exact": FusedMethod(dims, "empty bay", "car.ply", 12345, ["K0", "K1"], [],
                                                     Dimension.of(2551.0, 2550.0), None)},
                        SurfaceRecord("car_body", 1000, 950, 0.95, 1.2, 4.5))


def test_a_record_survives_its_json_file(tmp_path):
    f = _fusion()
    write_record(tmp_path / "fusion_car.json", f)
    doc = json.loads((tmp_path / "fusion_car.json").read_text())
    assert doc["methods"]["exact"]["dimensions"]["wheelbase"] == {"truth_mm": 2550.0, "model_mm": None,
                                                                  "error_pct": None}    # NaN written as null
    back = read_record(FusionRecord, tmp_path / "fusion_car.json")
    assert json_text(back.to_json()) == json_text(f.to_json())
    assert back.methods["exact"].dimensions["height"].error_pct == pytest.approx(100 * 11 / 1460)
    assert math.isnan(back.methods["exact"].dimensions["wheelbase"].model_mm)
    assert back.icp is None and back.mesh is None
    assert read_record(FusionRecord, tmp_path / "fusion_van.json") is None     # a stage that did not run


def test_a_file_that_is_not_its_record_is_refused_by_name(tmp_path):
    path = tmp_path / "fusion_car.json"
    doc = _fusion().to_json()
    del doc["methods"]["exact"]["ply"]
    path.write_text(json.dumps(doc))
    with pytest.raises(RecordError, match=r"fusion_car\.json\.methods\.exact: the field 'ply' is missing"):
        read_record(FusionRecord, path)
    doc = _fusion().to_json()
    doc["methods"]["exact"]["points"] = "many"
    path.write_text(json.dumps(doc))
    with pytest.raises(RecordError, match=r"fusion_car\.json\.methods\.exact\.points: expected a whole number, "
                                          r"found str 'many'"):
        read_record(FusionRecord, path)
    path.write_text("{not json")
    with pytest.raises(RecordError, match="expected the JSON of a FusionRecord"):
        read_record(FusionRecord, path)
    with pytest.raises(RecordError, match=r"NetworkRecord: expected an object \(NetworkRecord\), found list"):
        NetworkRecord.from_json([])


def test_pose_error_and_dimension_against_hand_values():
    c, s = np.cos(np.radians(1.0)), np.sin(np.radians(1.0))
    T = make_T(np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]), [0.010, 0.0, 0.0])
    e = PoseError.of(T, np.eye(4))
    assert e.translation_mm == pytest.approx(10.0) and e.rotation_deg == pytest.approx(1.0)
    assert math.isnan(PoseError.of(None, np.eye(4)).translation_mm)
    d = Dimension.of(2603.0, 2550.0)
    assert d.error_pct == pytest.approx(100 * 53 / 2550)
    assert math.isnan(Dimension.of(2603.0, None).error_pct) and math.isnan(Dimension.of(2603.0, None).truth_mm)


def test_vehicle_truth_is_in_mm_and_unknown_is_none():
    t = VehicleTruth(1748.0, 5093.0, float("nan"))
    assert t.mm("height") == 1748.0 and t.mm("wheelbase") is None
    assert t.by_dimension() == {"height": 1748.0, "length": 5093.0, "wheelbase": None}
