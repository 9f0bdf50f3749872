"""The whole experiment (issue 5's `make demo`), small: one run interrupted half-way, then resumed;
its files, its results.json schema, its figures; bad input before any work."""
import json

import pytest

from calib.errors import KinectnetError, ModelError, OutputError, RigFileError
from kinectnet.cli import main
from kinectnet.experiment import (STAGES_FILE, ExperimentSettings, resolve_vehicle, run_experiment)
from tests import seeds
from tests.scenes.test_vehicles import GLASS_MAX_DEPTH

pytestmark = pytest.mark.slow

# The smallest run that exercises every stage: 12 views per sensor, 2 placements per pair, the car.
SMALL = ExperimentSettings(internal_views=12, per_pair=2, paper_tries=2, floor_frames=2, mesh=False,
                           seed=seeds.seed(0))
FINISHED_BEFORE_STOP = ["internal_capture", "internal_calibration", "network_capture", "network_calibration", "floor"]


class Stop(Exception):
    pass


def box_mesh(folder) -> str:
    """A plain mesh, no named parts (issue 20: the demo failed on one): a 4.0 × 1.7 × 1.5 m box."""
    import trimesh
    path = folder / "box.obj"
    trimesh.creation.box(extents=(4.0, 1.7, 1.5)).export(path)
    return str(path)


@pytest.fixture(scope="module")
def interrupted_then_resumed(tmp_path_factory):
    base = tmp_path_factory.mktemp("experiment")
    out = base / "run"
    vehicles = ("car", box_mesh(base))

    def stop_at_scan(p):
        if p.stage == "scan_car":
            raise Stop()

    with pytest.raises(Stop):
        run_experiment(out, vehicles=vehicles, settings=SMALL, progress=stop_at_scan)
    after_stop = {p.relative_to(out): p.read_bytes() for p in (out / "calibration").rglob("*") if p.is_file()}
    stages_after_stop = json.loads((out / STAGES_FILE).read_text())["done"]
    # a user's files in the run's folder survive every resume (issue 20)
    (out / "notes.txt").write_text("mine")
    (out / "calibration" / "mine.txt").write_text("mine too")
    res = run_experiment(out, vehicles=vehicles, settings=SMALL, resume=True)
    return out, res, after_stop, stages_after_stop, vehicles


def test_an_interrupted_run_keeps_its_finished_stages_and_resumes(interrupted_then_resumed):
    from calib.calibration_files import load_kinect_calibration
    from calib.rig_yaml import load_rig
    out, res, after_stop, stages, _ = interrupted_then_resumed
    assert list(stages) == FINISHED_BEFORE_STOP
    # what was written before the stop is whole and readable, and no partial file was left
    assert load_rig(out / "calibration" / "rig_exact.yaml").reference == "K1"
    for s in ("K0", "K1", "K2", "K3", "K4"):
        load_kinect_calibration(out / "calibration" / "internal" / f"{s}.yaml")
    assert not [p for p in out.rglob("*") if "partial" in p.name or p.name.startswith(".")]
    # the resumed run reused them untouched and did the rest
    assert res.stages_reused == FINISHED_BEFORE_STOP
    assert res.stages_run == ["scan_car", "fusion_car", "scan_box", "fusion_box", "report"]
    for rel, data in after_stop.items():
        assert (out / rel).read_bytes() == data, rel
    assert (out / "notes.txt").read_text() == "mine" and (out / "calibration" / "mine.txt").read_text() == "mine too"


def test_resume_runs_again_a_stage_whose_file_is_gone_and_keeps_the_users_files(interrupted_then_resumed, capsys):
    """Issue 20: --resume trusted stages.json; now a stage counts as done only if every file it
    recorded is there, unchanged. The box's cloud deleted: its fusion and the report run again,
    nothing before them; --overwrite refuses the folder while it holds the user's notes."""
    out, _, _, _, vehicles = interrupted_then_resumed
    (out / "box.ply").unlink()
    said = []
    res = run_experiment(out, vehicles=vehicles, settings=SMALL, resume=True, progress=said.append)
    assert res.stages_run == ["fusion_box", "report"] and (out / "box.ply").is_file()
    why = next(p.message for p in said if p.stage == "fusion_box" and "again" in p.message)
    assert "box.ply is missing" in why, why
    assert (out / "notes.txt").read_text() == "mine"
    box = vehicles[1]
    assert main(["demo", "--quick", "--vehicle", "car", "--vehicle", box, "--seed", str(SMALL.seed),
                 "--overwrite", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "kinectnet did not write (calibration/mine.txt, notes.txt)" in err, err
    assert (out / "notes.txt").read_text() == "mine" and (out / "report.md").is_file()


def test_a_mesh_without_named_parts_is_scanned_fused_and_measured(interrupted_then_resumed):
    """Issue 20: a plain mesh (no glass, tyres or lamps named) failed after the scan; now those
    parts are absent and the report says so, and the box is measured like the car."""
    out, _, _, _, _ = interrupted_then_resumed
    r = json.loads((out / "results.json").read_text())
    assert r["parts_absent"]["box"] == ["windshield", "side windows", "rear window", "lamps", "tyres", "body"]
    assert r["parts_absent"]["car"] == []
    box = r["table3"]["exact"]["box"]
    assert box["height"]["truth_mm"] == pytest.approx(1500.0) and box["wheelbase"]["truth_mm"] is None
    # 7 seeds (bench/seed_spread.py, offsets 0–6): height 1.33–2.04 % (its flat top, 1.5 m up, is
    # out of sight of sensors 1 m high: the height comes from the side's top edge), length 0.10–0.44 %
    assert box["height"]["error_pct"] < 3.0 and box["length"]["error_pct"] < 1.0, box
    assert "the mesh names no windshield" in (out / "report.md").read_text()


def test_results_json_holds_tables_1_to_3(interrupted_then_resumed):
    out, res, _, _, _ = interrupted_then_resumed
    r = json.loads((out / "results.json").read_text())
    assert set(r["table1"]) == {"K0", "K1", "K2", "K3", "K4"}
    for s, c in r["render_check"]["sensors"].items():   # the renders' corners against their truth
        for cam in ("ir", "rgb"):
            assert c[cam]["found"] >= 8 and c[cam]["rms_px"] < 0.3, (s, cam, c[cam])
    for s, t in r["table1"].items():
        for cam in ("ir", "rgb"):
            assert abs(t[cam]["error"]["fx_px"]) < 6.0, (s, cam)        # px, 12 views (11 seeds: ≤ 4.5 px)
            assert t[cam]["paper_rms_px"] > 0.1
    for s, t in r["table2"].items():
        assert abs(t["error"]["Tx_cm"]) < 0.5, s                      # cm
    assert set(r["table3"]) == {"exact", "paper"}
    car = r["table3"]["exact"]["car"]
    assert car["height"]["truth_mm"] == pytest.approx(1460.0)
    assert car["length"]["truth_mm"] == pytest.approx(4300.0)
    assert car["wheelbase"]["truth_mm"] == pytest.approx(2550.0)
    for d in ("height", "length", "wheelbase"):
        e = car[d]
        assert e["error_pct"] == pytest.approx(100 * abs(e["model_mm"] - e["truth_mm"]) / e["truth_mm"])
        # a small run's calibration is rough (a few mm, a few tenths of a degree), yet the car
        # comes out within a few per cent
        assert e["error_pct"] < 3.0, (d, e)
    # the paper's method's figures are this run's own, computed like the exact method's (the
    # paper's real-hardware Table 3 beside them is checked against the paper's text in
    # tests/kinectnet/experiment/test_report.py)
    paper = r["table3"]["paper"]["car"]
    for d in ("height", "length", "wheelbase"):
        e = paper[d]
        assert e["truth_mm"] == car[d]["truth_mm"], (d, e)
        if e["model_mm"] is None:           # its misaligned cloud gave no such dimension: no error either
            assert e["error_pct"] is None, (d, e)
        else:
            assert e["error_pct"] == pytest.approx(100 * abs(e["model_mm"] - e["truth_mm"]) / e["truth_mm"])
    # with 2 placements per pair the paper's method may calibrate too few sensors, or too coarsely,
    # for the car to be measured at all (with issue 16's sensor it found no board with depth in
    # both views of (K1, K0) here): then the run says which sensors and why, rather than a number
    fused = r["fused"]["paper"]["car"]
    if all(paper[d]["model_mm"] is None for d in ("height", "length", "wheelbase")):
        assert fused["measurement_error"] and isinstance(fused["sensors_missing"], list), fused
    i = r["interference"]["car"]
    assert i["all_on_lost_fraction"] >= 0.05                        # every projector on: ≥ 5 % lost
    # this run's slots: ≤ 2 % (the slot partners' glow reaches a little of each other's view;
    # 0.00 % in the full run, ≈ 1 % in this small one, 0.5 % was the bound before issue 16's glow)
    assert i["slotted_lost_fraction"] <= 0.02, i
    parts = r["depth_on_parts_fraction"]["car"]
    assert parts["windshield"] <= GLASS_MAX_DEPTH and parts["side windows"] <= GLASS_MAX_DEPTH, parts
    assert parts["tyres"] >= 0.5
    # rough calibration: ≥ 85 % (11 seeds, bench/seed_spread.py: 88.4–96.1 %, the test's own 91.7 %;
    # the full run's issue-5 figure is ≥ 95 %)
    assert r["surface"]["car"]["within_3sigma_fraction"] >= 0.85
    # the heights are measured from the empty bay's floor, which lies on the true floor
    fl = r["floor"]["methods"]["exact"]
    assert r["fused"]["exact"]["car"]["floor"] == "empty bay"
    assert fl["points"] >= 1000 and fl["tilt_error_deg"] < 1.0     # 2 frames per sensor: ≥ 1000 points, < 1°
    assert abs(fl["offset_error_at_origin_mm"]) < 15.0             # mm


def test_files_and_report(interrupted_then_resumed):
    from fusion.open3d_backend import open3d
    out, res, _, _, _ = interrupted_then_resumed
    pcd = open3d().io.read_point_cloud(str(out / "car.ply"))
    assert len(pcd.points) > 50000 and pcd.has_colors()
    assert (out / "car_paper.ply").is_file()
    md = (out / "report.md").read_text()
    assert "Table 3" in md and "Table 1" in md and "Table 2" in md
    import re
    pics = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md)
    assert {"figures/rig_from_above.png", "figures/reprojection_errors.png", "figures/car_fused.png",
            "figures/car_measurement.png"} <= set(pics)
    for p in pics:
        assert (out / p).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", p
    from hardware.capture_folder import read_capture_folder
    assert len(read_capture_folder(out / "capture" / "scan_car").frames) == 5


# --- bad input: before anything is written ---------------------------------------------------
def test_bad_names_files_and_folders(tmp_path, capsys):
    with pytest.raises(ModelError, match=r"unknown vehicle 'bus': expected one of \['car', 'van'\]"):
        resolve_vehicle("bus")
    with pytest.raises(ModelError, match=r"vehicle mesh file .*nosuch.obj' does not exist"):
        resolve_vehicle(str(tmp_path / "nosuch.obj"))
    # a rig file naming an unknown sensor as its reference
    from calib.rig_yaml import save_rig
    from scenes.paper_rig import paper_rig
    good = tmp_path / "rig.yaml"
    save_rig(paper_rig(), good)
    bad = tmp_path / "bad_rig.yaml"
    bad.write_text(good.read_text().replace("reference: K1", "reference: K9"))
    with pytest.raises(RigFileError, match="K9"):
        run_experiment(tmp_path / "run", rig=str(bad), settings=SMALL)
    assert main(["demo", "--rig", str(bad), "--out", str(tmp_path / "run")]) == 2
    assert "K9" in capsys.readouterr().err
    # a folder that is not an experiment's is never deleted, even with --overwrite
    other = tmp_path / "mine"
    other.mkdir()
    (other / "thesis.tex").write_text("keep me")
    with pytest.raises(OutputError, match="not a folder kinectnet wrote"):
        run_experiment(other, settings=SMALL, overwrite=True)
    with pytest.raises(OutputError, match="exists and is not empty"):
        run_experiment(other, settings=SMALL)
    assert (other / "thesis.tex").read_text() == "keep me"
    with pytest.raises(KinectnetError, match="internal_views must be ≥ 12"):
        ExperimentSettings(internal_views=5)
