"""Issue 20's catalogue: each bad input or fault that lost data, passed silently or gave a
traceback, tried again through the command line — one line, exit 2 (130 for Ctrl-C), naming what
was expected and what was found, and nothing of the user's lost. (The resume cases are in
tests/kinectnet/experiment/test_run.py and tests/kinectnet/test_experiment.py, the IR/colour
mix in tests/kinectnet/calibrate/test_image_set.py, every command's --overwrite against a foreign
file in tests/calib/test_output_policy.py.)"""
import os
import subprocess
import sys
from pathlib import Path

import pytest

from calib.calibration_files import save_kinect_calibration
from calib.errors import CalibrationFileError
from hardware.capture_folder import read_capture_folder
from kinectnet.cli import main
from kinectnet.network import load_internal_calibrations
from scenes.paper_rig import paper_rig
from tests.cli_errors import error_line

ROOT = Path(__file__).resolve().parents[2]


def users_folder(path: Path) -> dict:
    path.mkdir(parents=True, exist_ok=True)
    (path / "mine.txt").write_text("mine")
    (path / "sub").mkdir()
    (path / "sub" / "notes.txt").write_text("notes")
    return {p.relative_to(path).as_posix(): p.read_bytes() if p.is_file() else None for p in path.rglob("*")}


def same(path: Path, before: dict) -> bool:
    return {p.relative_to(path).as_posix(): p.read_bytes() if p.is_file() else None for p in path.rglob("*")} == before


RENDER = ["render", "--sensor", "K1", "--views", "1", "--streams", "depth"]


@pytest.fixture(scope="module")
def small_capture(tmp_path_factory) -> Path:
    """One depth frame of K1: a capture folder kinectnet wrote."""
    out = tmp_path_factory.mktemp("cap") / "cap"
    assert main([*RENDER, "--out", str(out)]) == 0
    return out


# --- 1, 2: --overwrite deleted folders kinectnet did not write ------------------------------------
def test_1_render_overwrite_never_replaces_the_current_folder_or_a_users_folder(tmp_path, capsys, monkeypatch):
    here = tmp_path / "here"
    before = users_folder(here)
    monkeypatch.chdir(here)
    for argv in ([*RENDER, "--overwrite", "--out", "."], ["capture", "internal", "--rig", "paper", "--simulate",
                                                          "--overwrite", "--out", "."]):
        assert main(argv) == 2
        assert "is the current folder; kinectnet never replaces it" in error_line(capsys)
        assert same(here, before)
    monkeypatch.chdir(tmp_path)
    assert main([*RENDER, "--overwrite", "--out", "here"]) == 2
    line = error_line(capsys)
    assert "--overwrite: output folder here is not a folder kinectnet wrote" in line and "mine.txt" in line
    assert same(here, before)


def test_2_demo_overwrite_never_replaces_a_capture(small_capture, capsys):
    before = {p.name: p.read_bytes() for p in small_capture.rglob("*") if p.is_file()}
    assert main(["demo", "--quick", "--vehicle", "car", "--overwrite", "--out", str(small_capture)]) == 2
    assert "holds kinectnet's capture, not an earlier experiment" in error_line(capsys)
    assert {p.name: p.read_bytes() for p in small_capture.rglob("*") if p.is_file()} == before


# --- 3: an interrupted capture --overwrite left 5 views in place of 10 ------------------------------
def test_3_an_interrupted_capture_is_kept_beside_the_earlier_one(tmp_path, capsys, monkeypatch):
    from kinectnet import sim_rig
    out = tmp_path / "internal"
    argv = ["capture", "internal", "--rig", "paper", "--simulate", "--sensor", "K1", "--views", "3", "--depth-views",
            "0",
            "--out", str(out)]
    assert main(argv) == 0
    before = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    real = sim_rig.SimulatedOperator.place_board
    calls = []

    def ctrl_c_at_the_third_view(self, sensors, view, wanted, attempt):
        calls.append(view)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(self, sensors, view, wanted, attempt)
    monkeypatch.setattr(sim_rig.SimulatedOperator, "place_board", ctrl_c_at_the_third_view)
    assert main([*argv, "--overwrite"]) == 130
    err = capsys.readouterr().err
    kept = tmp_path / "internal.interrupted"
    assert f"the 2 frames captured before it are saved in {kept} (beside {out}, which is unchanged)" in err, err
    assert {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()} == before
    assert len(read_capture_folder(out).frames) == 3
    saved = read_capture_folder(kept)
    assert len(saved.frames) == 2 and saved.scene["interrupted"] == "KeyboardInterrupt"


# --- 5: calibrate intrinsics overwrote a file without asking: tests/calib/test_output_policy.py and
# tests/kinectnet/calibrate/test_image_set.py::test_intrinsics_from_png_files

# --- 6: an unknown vehicle scanned nothing, exit 0 ----------------------------------------------------
def test_6_unknown_vehicles_are_refused_everywhere(tmp_path, capsys):
    for argv in (["capture", "scan", "--rig", "paper", "--simulate", "--vehicle", "bus", "--out", str(tmp_path / "s")],
                 ["demo", "--quick", "--vehicle", "bus", "--out", str(tmp_path / "d")],
                 ["plan", "--rig", "paper", "--vehicle", "bus", "--no-predict"]):
        assert main(argv) == 2
        line = error_line(capsys)
        assert "bus" in line and "car" in line and "van" in line, line
    assert os.listdir(tmp_path) == []


# --- 7: another sensor's calibration used without a word ----------------------------------------------
def test_7_a_calibration_file_must_be_its_sensors(tmp_path):
    rig = paper_rig()
    folder = tmp_path / "internal"
    for s in rig.names:
        save_kinect_calibration(folder / f"{s}.yaml", rig.kinect(s), name=s)
    kinects, _ = load_internal_calibrations(folder, rig)
    assert set(kinects) == set(rig.names)
    save_kinect_calibration(folder / "K0.yaml", rig.kinect("K1"), name="K1")
    with pytest.raises(CalibrationFileError,
                       match=r"sensor K0: .*K0.yaml is the calibration of sensor 'K1', not of K0"):
        load_internal_calibrations(folder, rig)
    from calib.rig import Rig, RigSensor
    with_serials = Rig(tuple(RigSensor(s.name, s.kinect, s.T_ref_sensor, f"SER{i}") for i, s in enumerate(rig)),
                       rig.reference, rig.T_world_ref, name="serials")
    save_kinect_calibration(folder / "K0.yaml", rig.kinect("K0"), name="K0", serial="SER9")
    with pytest.raises(CalibrationFileError, match="Kinect with serial SER9, but the rig maps K0 to serial SER0"):
        load_internal_calibrations(folder, with_serials)
    with pytest.raises(CalibrationFileError, match=r"--internal .*K0.yaml is a file; expected the folder"):
        load_internal_calibrations(folder / "K0.yaml", rig)


# --- 9: tracebacks for user input ---------------------------------------------------------------------
@pytest.mark.parametrize("argv", [[*RENDER, "--out", "OUT"], ["plan", "--rig", "paper", "--no-predict"],
                                  ["demo", "--quick", "--out", "OUT"],
                                  ["capture", "internal", "--rig", "paper", "--simulate", "--out", "OUT"]])
def test_9_negative_seeds_are_usage_errors(tmp_path, capsys, argv):
    argv = [str(tmp_path / "o") if a == "OUT" else a for a in argv]
    assert main([*argv, "--seed", "-1"]) == 2
    assert "expected a seed, an integer from 0 to 2**63 - 1, found -1" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_9_names_too_long_are_named(tmp_path, capsys):
    for n in (245, 300):
        assert main([*RENDER, "--out", str(tmp_path / ("a" * n))]) == 2
        line = error_line(capsys)
        assert f"is {n} bytes long; at most" in line and "choose a shorter name" in line, line
    assert main(["demo", "--quick", "--out", str(tmp_path / ("d" * 300))]) == 2
    assert "300 bytes long" in error_line(capsys)
    assert os.listdir(tmp_path) == []


def test_9_a_mesh_in_millimetres_is_named(tmp_path, capsys):
    import trimesh
    mm = tmp_path / "car_mm.stl"
    trimesh.creation.box(extents=(4300.0, 1800.0, 1460.0)).export(mm)
    assert main(["demo", "--quick", "--vehicle", str(mm), "--out", str(tmp_path / "run")]) == 2
    line = error_line(capsys)
    assert "is 4300 × 1800 × 1460 units" in line and "scale it by 0.001" in line, line
    assert not (tmp_path / "run").exists()
    # the planner, which takes --mesh-units, names that flag (tests/kinectnet/test_plan_cli.py)
    assert main(["plan", "--rig", "paper", "--vehicle", str(mm), "--no-predict"]) == 2
    line = error_line(capsys)
    assert "found 4300 m long" in line and "use --mesh-units mm" in line, line


# --- 11: smaller ones ---------------------------------------------------------------------------------
def test_11_flags_that_do_not_apply_are_refused(tmp_path, capsys):
    out = str(tmp_path / "o")
    cases = [([*RENDER, "--scene", "board", "--distance", "2", "--out", out],
              "--distance applies to --scene plane only"),
             ([*RENDER, "--scene", "plane", "--distance", "1e6", "--out", out],
              "--distance 1e+06 m: outside sensor K1's depth range (0.5–4 m)"),
             (["capture", "network", "--rig", "paper", "--simulate", "--sensor", "K1", "--out", out],
              "--sensor applies to capture internal and floor only"),
             (["capture", "scan", "--rig", "paper", "--simulate", "--frames", "3", "--out", out],
              "--frames applies to capture floor only"),
             (["capture", "floor", "--rig", "paper", "--simulate", "--replay", "K1=rec", "--out", out],
              "--replay and --simulate exclude each other"),
             (["capture", "floor", "--rig", "paper", "--replay", "K9=rec", "--out", out], "K9"),
             (["capture", "floor", "--rig", "paper", "--replay", "K1=a", "--replay", "K1=b", "--sensor", "K1",
               "--out", out], "--replay K1: given twice (a and b)"),
             (["capture", "scan", "--rig", "paper", "--simulate", "--views", "3", "--out", out],
              "--views applies to capture internal only"),
             (["capture", "internal", "--rig", "paper", "--simulate", "--per-pair", "3", "--out", out],
              "--per-pair applies to capture network only"),
             (["capture", "internal", "--rig", "paper", "--simulate", "--vehicle", "van", "--out", out],
              "--vehicle applies to capture scan only"),
             (["capture", "internal", "--rig", "paper", "--usb", "--out", out], "--usb applies to a simulated rig"),
             (["demo", "--quick", "--overwrite", "--resume", "--out", out], "not allowed with argument")]
    for argv, says in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert says in err, (argv, err)
    assert os.listdir(tmp_path) == []
    # the sensor filter of capture internal still works, and names an unknown sensor
    assert main(["capture", "internal", "--rig", "paper", "--simulate", "--sensor", "K7", "--out", out]) == 2
    assert "K7" in error_line(capsys)


def test_11_a_board_capture_is_not_a_network_capture(tmp_path, capsys):
    board = tmp_path / "board"
    assert main(["render", "--sensor", "K1", "K0", "--views", "1", "--streams", "ir_lamps,rgb", "--out",
                 str(board)]) == 0
    assert main(["calibrate", "network", str(board), "--out", str(tmp_path / "rig.yaml")]) == 2
    assert "this capture has no network placements (its scene is 'board'" in error_line(capsys)
    assert main(["calibrate", "network", str(board), "--internal", str(board / "rig.yaml"),
                 "--out", str(tmp_path / "rig.yaml")]) == 2
    assert f"--internal {board / 'rig.yaml'} is a file; expected the folder" in error_line(capsys)
    # the rig file a capture holds is its input: never replaced by --out
    assert main(["calibrate", "network", str(board), "--out", str(board / "rig.yaml"), "--overwrite"]) == 2
    assert "is this run's input" in error_line(capsys)


def test_11_doctor_blames_a_broken_drjit_libllvm_path(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "KINECTNET_LIBLLVM_FOUND"}
    env["DRJIT_LIBLLVM_PATH"] = str(tmp_path / "libLLVM.so")
    r = subprocess.run([sys.executable, "-m", "kinectnet", "doctor"], cwd=ROOT, env=env, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 1, r.stdout + r.stderr
    line = next(ln for ln in r.stdout.splitlines() if "mitsuba" in ln)
    assert f"DRJIT_LIBLLVM_PATH={tmp_path / 'libLLVM.so'} is no such file; unset it" in line, line
