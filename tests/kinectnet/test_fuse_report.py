"""kinectnet.fuse_report: ``measurement.json``'s numbers from a measurement (errors against the
truth a rendered scan records, hand-computed), and the table the command prints from them. (The
report and its pictures of a real fusion: tests/kinectnet/test_technician_path.py.)"""
from types import SimpleNamespace

import numpy as np
import pytest

from kinectnet.fuse_report import measurement_doc, measurement_lines

TRUTH_MM = {"height": 1480.0, "length": 4000.0, "wheelbase": 2600.0}
INPUTS = {"scan": "cap/scan", "rig": "cal/rig.yaml", "floor": "cap/floor"}


class Cloud:
    def __len__(self):
        return 5

    def counts(self):
        return {"K0": 3, "K1": 2}


def measurement():
    """Height and wheelbase measured, the length not (NaN: an end not seen)."""
    return SimpleNamespace(height_mm=1500.0, length_mm=float("nan"), wheelbase_mm=2600.0, tyre_wheelbase_mm=None,
                           notes=["length: the rear end is not seen"],
                           vehicle_mask=np.array([True, False, True, True, False]))


def doc(source="render", spread=None, draws=0):
    plane = SimpleNamespace(normal=np.array([0.0, 0.0, 1.0]), d=-0.25, inliers=1234, rms_m=0.0021)
    floor = SimpleNamespace(described="the empty bay cap/floor", calibration=SimpleNamespace(plane=plane))
    return measurement_doc("car", measurement(), Cloud(), SimpleNamespace(name="paper", reference="K1"),
                           SimpleNamespace(source=source, scene={"truth_mm": TRUTH_MM}), floor, spread, ["K0"], draws,
                           None, INPUTS)


def test_errors_against_the_truth_of_a_rendered_scan():
    d = doc()["dimensions"]
    assert d["height"]["error_mm"] == pytest.approx(20.0) and d["height"]["error_pct"] == pytest.approx(2000 / 1480)
    assert d["wheelbase"]["error_mm"] == 0.0 and d["wheelbase"]["error_pct"] == 0.0
    # not measured: no number, no error (NaN is no number in JSON)
    assert d["length"] == {"mm": None, "sigma_mm": None, "outlier_draws": None, "truth_mm": 4000.0,
                           "error_mm": None, "error_pct": None}


def test_a_real_scan_has_no_truth_and_the_counts_and_floor_are_the_inputs():
    r = doc(source="kinect")
    assert all("truth_mm" not in v for v in r["dimensions"].values())
    assert r["points"] == {"total": 5, "vehicle": 3, "per_sensor": {"K0": 3, "K1": 2}}
    assert r["floor"] == {"from": "the empty bay cap/floor", "normal": [0.0, 0.0, 1.0], "d_m": -0.25, "points": 1234,
                          "rms_mm": pytest.approx(2.1)}
    assert r["not_measured"] == ["length: the rear end is not seen"] and r["wheelbase_from_tyres_mm"] is None


def test_why_there_is_no_uncertainty():
    assert doc(draws=0)["uncertainty"] == {"method": None, "why_none": "--draws 0"}
    why = doc(draws=50)["uncertainty"]["why_none"]
    assert why.startswith("the rig file cal/rig.yaml holds no pose covariance (T_ref_sensor_covariance)"), why


def test_the_printed_table_holds_the_numbers_and_says_what_is_unstable():
    spread = {q: {"sigma_mm": s, "outlier_draws": k, "values_mm": []}
              for q, s, k in (("height", 1.26, 0), ("length", None, 0), ("wheelbase", 3.04, 2))} | {"failed": [7]}
    lines = measurement_lines(doc(spread=spread, draws=40))
    header = lines[0].split()
    assert header == ["measured", "mm", "±1σ", "mm", "truth", "mm", "error", "mm", "error", "%"]
    rows = {ln.split()[0]: ln.split()[1:] for ln in lines[1:] if ln.split() and ln.split()[0] in TRUTH_MM}
    assert rows == {"height": ["1500.0", "1.3", "1480.0", "20.0", "1.35"],
                    "length": ["—", "—", "4000.0", "—", "—"],
                    "wheelbase": ["2600.0", "3.0", "2600.0", "0.0", "0.00"]}
    assert "±1σ: from the rig's pose covariance, 40 draws (1 measured nothing)" in lines
    assert ("wheelbase: 2 of 40 draws more than 5σ from the others (not in its σ): the measurement is unstable "
            "under the calibration's uncertainty") in lines
    assert not any(ln.startswith("height:") for ln in lines)
    assert lines[-1] == "not measured: length: the rear end is not seen"
