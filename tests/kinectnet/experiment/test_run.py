"""kinectnet.experiment.run: the run's bookkeeping (issue 20): --resume reuses a stage only if every
file it recorded is there and unchanged, --overwrite replaces a run only once the new one is
complete, stages.json of the wrong shape is refused. The stages are stand-ins that write small files
the way the real ones do (the internal calibration removes the capture it calibrated from): what is
under test is the bookkeeping; tests/kinectnet/test_experiment.py runs the real stages. And a vehicle
no sensor sees is refused before any work."""
import json

import numpy as np
import pytest

import kinectnet.experiment.run as ke
from calib.atomic import atomic_write_text
from calib.errors import ModelError, OutputError
from calib.output_policy import MARKER
from kinectnet.experiment import stages as st
from kinectnet.cli import main
from kinectnet.experiment import (STAGES_FILE, ExperimentSettings, VehicleNotVisibleError, check_vehicle_visible,
                                  resolve_vehicle, run_experiment)

SETTINGS = ExperimentSettings(internal_views=12, per_pair=2, paper_tries=2, floor_frames=2, mesh=False)
ORDER = ["internal_capture", "internal_calibration", "network_capture", "network_calibration", "floor",
         "scan_car", "fusion_car", "report"]
RUN_TAG = {"tag": "first"}     # what the stand-ins write: tells one run's files from another's


def _write(ctx, rel: str) -> None:
    p = ctx.out / rel
    p.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(p, f"{rel} of the {RUN_TAG['tag']} run\n")


@pytest.fixture
def stand_ins(monkeypatch):
    ran = []

    def stage(name, *files, removes=None):
        def fn(ctx, *rest):
            ran.append(name)
            if removes:
                import shutil
                shutil.rmtree(ctx.out / removes)
            for f in files:
                _write(ctx, f)
        return fn
    monkeypatch.setattr(st, "internal_capture", stage("internal_capture", "capture/internal/K0/00000.png"))
    monkeypatch.setattr(st, "internal_calibration", stage("internal_calibration", "calibration/internal/K0.yaml",
                                                          removes="capture/internal"))
    monkeypatch.setattr(st, "network_capture", stage("network_capture", "capture/network/frames.yaml"))
    monkeypatch.setattr(st, "network_calibration", stage("network_calibration", "calibration/rig_exact.yaml",
                                                         "calibration/network.json"))
    monkeypatch.setattr(st, "floor_calibration", stage("floor", "floor.json"))
    monkeypatch.setattr(st, "scan", stage("scan_car", "scan_car.json"))
    monkeypatch.setattr(st, "fusion", stage("fusion_car", "car.ply"))

    def report(ctx):
        ran.append("report")
        atomic_write_text(ctx.out / "results.json", json.dumps({"vehicles": ["car"], "tag": RUN_TAG["tag"]}))
        _write(ctx, "report.md")
    monkeypatch.setattr(st, "report", report)
    monkeypatch.setattr(ke, "check_vehicle_visible", lambda rig, v: {})
    RUN_TAG["tag"] = "first"
    return ran


def run(out, **kw):
    return run_experiment(out, vehicles=("car",), settings=SETTINGS, **kw)


def test_resume_runs_again_the_stage_whose_file_was_deleted_and_every_stage_after_it(tmp_path, stand_ins):
    """Issue 20, case 4: calibration/rig_exact.yaml deleted, --resume exited 0 without it."""
    out = tmp_path / "run"
    run(out)
    assert stand_ins == ORDER
    (out / "calibration" / "rig_exact.yaml").unlink()
    (out / "calibration" / "notes.txt").write_text("the user's")
    said = []
    stand_ins.clear()
    res = run(out, resume=True, progress=said.append)
    assert res.stages_reused == ORDER[:3]            # the internal capture, removed on purpose, is not missed
    assert stand_ins == res.stages_run == ORDER[3:]
    why = next(p.message for p in said if p.stage == "network_calibration" and "again" in p.message)
    assert why == ("done in an earlier run, but calibration/rig_exact.yaml is missing: running it again, and floor, "
                   "scan_car, fusion_car after it")
    assert (out / "calibration" / "rig_exact.yaml").is_file()
    # nothing to do: every stage's files as they were (the report is always made again)
    stand_ins.clear()
    assert run(out, resume=True).stages_run == ["report"]
    # the user's file, there while the run went on, is still not kinectnet's: no --overwrite
    with pytest.raises(OutputError, match=r"holds 1 entry kinectnet did not write \(calibration/notes.txt\)"):
        run(out, overwrite=True)
    assert (out / "calibration" / "notes.txt").read_text() == "the user's"


def test_a_file_changed_in_place_is_noticed(tmp_path, stand_ins):
    out = tmp_path / "run"
    run(out)
    p = out / "floor.json"
    p.write_text(p.read_text().replace("first", "FIRST"))      # same size, other bytes
    stand_ins.clear()
    said = []
    res = run(out, resume=True, progress=said.append)
    assert res.stages_run == ["floor", "scan_car", "fusion_car", "report"]
    assert any("floor.json was changed since it was written (its SHA-256 differs)" in p.message for p in said)


def test_stages_json_of_the_wrong_shape_is_refused_with_the_file_named(tmp_path, stand_ins):
    out = tmp_path / "run"
    run(out)
    path = out / STAGES_FILE
    good = path.read_text()
    for text, says in (("[]", r"stages.json: expected a JSON object with 'meta' and 'done' .*found list"),
                       ("{not json", "stages.json: cannot read the stages of the earlier run"),
                       (json.dumps({"meta": json.loads(good)["meta"], "done": {"internal_capture": 5}}),
                        r"stages.json: stage 'internal_capture': expected an object with 'seconds' and 'outputs', "
                        r"found 5")):
        path.write_text(text)
        with pytest.raises(OutputError, match=says):
            run(out, resume=True)
    path.write_text(good)
    with pytest.raises(OutputError, match="the earlier run was made with other settings"):
        run_experiment(out, vehicles=("car",), settings=ExperimentSettings(internal_views=13), resume=True)


def test_overwrite_replaces_the_earlier_run_only_once_the_new_one_is_complete(tmp_path, stand_ins):
    out = tmp_path / "run"
    run(out)
    before = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    RUN_TAG["tag"] = "second"

    class Stop(Exception):
        pass

    def stop_at_scan(p):
        if p.stage == "scan_car":
            raise Stop()
    with pytest.raises(Stop) as e:
        run(out, overwrite=True, progress=stop_at_scan)
    assert "holds the earlier run, unchanged" in e.value.kinectnet_note
    assert {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()} == before
    staging = tmp_path / ".run.replacing"
    assert (staging / STAGES_FILE).is_file() and (staging / MARKER).is_file()
    # --resume goes on with the new run, and puts it in place when it is complete
    stand_ins.clear()
    res = run(out, resume=True)
    assert stand_ins == ["scan_car", "fusion_car", "report"] and res.results["tag"] == "second"
    assert "second run" in (out / "floor.json").read_text() and not staging.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_overwrite_and_resume_together_are_refused(tmp_path, stand_ins, capsys):
    with pytest.raises(ModelError, match="--overwrite and --resume: choose one"):
        run(tmp_path / "run", overwrite=True, resume=True)
    assert main(["demo", "--out", str(tmp_path / "run"), "--overwrite", "--resume"]) == 2
    assert "not allowed with argument" in capsys.readouterr().err
    with pytest.raises(OutputError, match="--resume: .* holds no stages.json of an earlier run"):
        run(tmp_path / "run", resume=True)


# --- bad input: before anything is written ---------------------------------------------------
def test_a_vehicle_no_sensor_sees_is_refused_before_any_work(tmp_path):
    from calib.rig import Rig, RigSensor
    from calib.transforms import make_T
    from scenes.paper_rig import paper_rig
    rig = paper_rig()
    # the whole rig turned round: every sensor looks away from the vehicle
    turn = make_T(np.diag([-1.0, -1.0, 1.0]), [0.0, -6.2, 0.0])
    away = Rig(tuple(RigSensor(s.name, s.kinect, s.T_ref_sensor) for s in rig), rig.reference,
               turn @ rig.T_world_ref, name="away")
    with pytest.raises(VehicleNotVisibleError, match=r"vehicle 'car': no sensor of rig 'away' sees it .*K0: "):
        check_vehicle_visible(away, resolve_vehicle("car"))
    with pytest.raises(VehicleNotVisibleError):
        run_experiment(tmp_path / "run", rig=away, vehicles=("car",), settings=SETTINGS)
    assert not (tmp_path / "run").exists()
