"""kinectnet.calibrate.results: what a run holds. A board is a value (compared, hashed, never
changed: the run's board is the one every sensor was calibrated against); a sensor's pairs and
its calibration start with nothing unused or skipped, each its own, and a render's truth only
when said; a run's time is not a number until it is measured."""
import dataclasses
import math
from pathlib import Path

import pytest

from kinectnet.calibrate.results import Board, InternalRun, SensorCalibration, SensorPairs


def test_a_board_is_a_value():
    a = Board((8, 6), 0.036, "truth")
    assert a == Board((8, 6), 0.036, "truth") and a != Board((8, 6), 0.036, "options")
    assert len({a, Board((8, 6), 0.036, "truth")}) == 1
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.square_size_m = 0.03


def test_pairs_and_calibrations_start_with_nothing_unused_skipped_or_true():
    p, q = SensorPairs("K0", {}), SensorPairs("K1", {})
    p.unused["f0"] = "projector-lit IR"
    assert q.unused == {} and p.has_truth is False is q.has_truth
    s, t = (SensorCalibration(n, None, None, None, [0, i], 1.0) for i, n in enumerate(("K0", "K1")))
    s.depth_skipped["f0"] = "no board"
    assert t.depth_skipped == {} and s.depth is None is t.depth
    run = InternalRun(Path("cap"), Path("out"), "robust", 0, Board((8, 6), 0.036, "truth"), None, "render", [], {}, [])
    assert math.isnan(run.total_s)
