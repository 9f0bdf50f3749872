"""kinectnet.experiment.stages, with depth views (issue 16 item 5): the internal capture gets
projector-lit depth frames, its ``rig.yaml`` holds the units' factory depth models (what the
pipeline starts from), and ``calibrate internal`` finds each unit's own; the units of
``paper-real-units`` differ from the factory model as Herrera's does.

Here the first two stages on K1 and K2 of ``paper-real-units`` (12 lamp-lit views, 4 of them with
depth): each unit's dc within 0.01–0.59 % of its truth over seed offsets 0–4 (bound 1.5 %), where
the factory model is 0.5–2.6 % off at 2.5 m. ``kinectnet demo --quick --rig paper-real-units --depth-views 10
--vehicle car`` (docs/experiment.md) gives Table 3 with and without the calibration.
"""
import json

import numpy as np
import pytest

from calib.rig import Rig
from hardware.capture_folder import read_capture_folder
from kinectnet.experiment import stages as st
from kinectnet.experiment import ExperimentSettings
from scenes.paper_rig import paper_kinect, real_units_rig
from tests import seeds

DC_TOL_PCT = 1.5


def test_the_factory_model_of_a_real_unit_is_the_nominal_one():
    rig = real_units_rig()
    nominal = st.nominal_depth_rig(rig)
    for s in rig:
        d, n, p = s.kinect.depth, nominal.kinect(s.name).depth, paper_kinect(s.name).depth
        assert d.distortion is not None and (d.fb, d.doff) != (p.fb, p.doff)
        assert n.distortion is None and n.fb == pytest.approx(p.fb) and n.doff == p.doff
        assert np.array_equal(nominal.sensor(s.name).T_ref_sensor, s.T_ref_sensor)
        # at 2.5 m the unit's raw means another depth through the factory model
        raw = np.full((480, 640), float(d.raw_from_z(2.5)))
        assert abs(np.median(n.z_from_raw(raw)) - 2.5) > 0.01


def test_the_internal_stages_calibrate_each_units_depth_from_its_depth_views(tmp_path):
    full = real_units_rig()
    rig = Rig(tuple(full.sensor(n) for n in ("K1", "K2")), "K1", full.T_world_ref, name="real-units-K1-K2")
    settings = ExperimentSettings(internal_views=12, depth_views=4, seed=seeds.seed(0), keep_internal_capture=True)
    ctx = st.Context(tmp_path, rig, settings, [], note=lambda *a, **k: None)
    st.internal_capture(ctx)
    cap = read_capture_folder(ctx.internal_capture_dir)
    for s in rig.names:
        depth = [f for f in cap.frames_of(s) if "depth_raw" in f.files]
        assert len({f.view for f in depth}) == 4
        assert cap.rig.kinect(s).depth.distortion is None          # the factory model, not the unit's
    st.internal_calibration(ctx)
    report = json.loads((ctx.internal_dir / "internal_report.json").read_text())
    for entry in report["sensors"]:
        d = entry["depth"]
        assert d is not None, entry["depth_skipped"]
        true = rig.kinect(entry["sensor"]).depth
        print(f"\n{entry['sensor']}: dc {np.round(d['error_percent'], 3)} % of the unit's truth")
        assert d["truth"]["doff_kdu"] == pytest.approx(true.doff)     # against the unit, not the factory
        assert np.all(np.abs(d["error_percent"]) < DC_TOL_PCT), d


def test_an_internal_capture_not_kept_holds_the_colour_as_its_mosaic_and_calibrates_alike(tmp_path):
    """A folder removed after the calibration read it has no ``_rgb.png``: the calibration
    demosaics the Bayer mosaic into the very bytes a kept folder holds (12 views of K1 each way).
    Made to fail with the colour written either way, and with the mosaic left out instead."""
    from kinectnet.calibrate.internal import _load_rgb
    from scenes.rigs import get_rig
    full = get_rig("paper")
    rig = Rig((full.sensor("K1"),), "K1", full.T_world_ref, name="paper-K1")
    caps = {}
    for keep in (True, False):
        settings = ExperimentSettings(internal_views=12, seed=seeds.seed(0), keep_internal_capture=keep)
        ctx = st.Context(tmp_path / str(keep), rig, settings, [], note=lambda *a, **k: None)
        st.internal_capture(ctx)
        caps[keep] = read_capture_folder(ctx.internal_capture_dir)
    kept, removed = caps[True], caps[False]
    assert all("rgb" in f.files and "rgb_bayer" in f.files for f in kept.frames)
    assert all("rgb" not in f.files and "rgb_bayer" in f.files for f in removed.frames)
    assert not list(removed.path.rglob("*_rgb.png")) and len(removed.frames) == len(kept.frames) == 12
    for a, b in zip(kept.frames, removed.frames):
        assert np.array_equal(_load_rgb(removed, b), kept.load(a, "rgb"))
        assert np.array_equal(removed.load(b, "ir"), kept.load(a, "ir"))
