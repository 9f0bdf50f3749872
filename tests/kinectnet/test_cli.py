"""kinectnet.cli: the command line, run in-process.

Each bad input gives exit status 2, one ``kinectnet: error:`` line naming the bad thing, and no
output folder (nor a hidden partial one) behind.
"""
import os
from pathlib import Path

import numpy as np
import pytest
import yaml

from calib.rig import Rig, RigSensor
from calib.rig_yaml import save_rig
from calib.transforms import look_at
from calib.output_policy import MARKER
from hardware.capture_folder import INDEX_NAME, RIG_NAME, read_capture_folder
from kinectnet.cli import main
from scenes.paper_rig import paper_kinect
from tests.cli_errors import error_line


def nothing_written(tmp_path: Path, out: Path) -> bool:
    return not out.exists() and not [p for p in tmp_path.rglob("*") if ".partial-" in p.name]


def test_render_one_view(tmp_path, capsys):
    out = tmp_path / "cap"
    assert main(["render", "--sensor", "K1", "--views", "1", "--seed", "3", "--out", str(out)]) == 0
    assert "wrote 2 frames" in capsys.readouterr().out
    assert sorted(os.listdir(out)) == ["K1", INDEX_NAME, MARKER, RIG_NAME]
    index = yaml.safe_load((out / INDEX_NAME).read_text())
    assert index["scene"]["kind"] == "board" and len(index["frames"]) == 2
    lamp, proj = index["frames"]
    assert (lamp["ir_projector"], lamp["lamps"], proj["ir_projector"], proj["lamps"]) == (False, True, True, False)
    assert set(lamp["files"]) == {"ir", "rgb_bayer", "rgb", "z_true"}
    assert set(proj["files"]) == {"ir", "depth_raw", "z_true"}
    assert lamp["view"] == proj["view"] == 0 and lamp["seed"] != proj["seed"]
    assert lamp["truth"]["board"]["T_world_board"] == proj["truth"]["board"]["T_world_board"]
    c = read_capture_folder(out)  # every file there, with the right shapes
    assert c.rig.name == "paper" and [f.sensor for f in c.frames] == ["K1", "K1"]
    board = c.frames[0].truth.board
    assert board.squares == (9, 7) and board.corners_ir_px.shape == (48, 2)
    ir = c.load(c.frames[0], "ir")
    # The lamp-lit board is in view where its truth says: bright paper around the corners.
    u, v = np.round(board.corners_ir_px.mean(0)).astype(int)
    assert ir[v - 40:v + 40, u - 40:u + 40].max() > 400
    raw = c.load(c.frames[1], "depth_raw")
    assert (raw < 2047).mean() > 0.3


def write_rig(path: Path, T_world_ref) -> Path:
    save_rig(Rig((RigSensor("UP", paper_kinect("K1")),), "UP", T_world_ref, name="sky"), path)
    return path


def test_sensor_that_sees_nothing(tmp_path, capsys):
    # A sensor 1 m up looking straight at the sky: the floor is behind it.
    rig = write_rig(tmp_path / "sky.yaml", look_at([0.0, 0.0, 1.0], [0.0, 0.0, 5.0], up=(0.0, 1.0, 0.0)))
    out = tmp_path / "cap"
    assert main(["render", "--rig", str(rig), "--scene", "floor", "--views", "1", "--streams", "rgb",
                 "--out", str(out)]) == 2
    line = error_line(capsys)
    assert line.startswith("kinectnet: error: sensor UP sees nothing")
    assert nothing_written(tmp_path, out)


def malformed_rig(tmp_path: Path) -> Path:
    good = write_rig(tmp_path / "good.yaml", np.eye(4))
    text = good.read_text().replace("fx_px:", "fx:")
    bad = tmp_path / "bad.yaml"
    bad.write_text(text)
    return bad


@pytest.mark.parametrize("args, names", [
    (["--rig", "nosuchrig"], ["unknown rig 'nosuchrig'"]),
    (["--rig", "{bad}"], ["bad.yaml", "sensors.UP.ir.fx", "fx_px"]),
    (["--rig", "{missing}"], ["missing.yaml"]),
    (["--sensor", "K1", "K9"], ["no sensor 'K9'", "K0"]),
    (["--streams", "ir_lamps,bogus"], ["--streams", "'bogus'"]),
    (["--views", "0"], ["--views", "positive integer"]),
    (["--scene", "plane", "--distance", "-1"], ["--distance", "positive"]),
    (["--scene", "forest"], ["--scene", "forest"]),
])
def test_bad_input_is_named_and_nothing_written(tmp_path, capsys, args, names):
    args = [a.replace("{bad}", str(malformed_rig(tmp_path))).replace("{missing}", str(tmp_path / "missing.yaml"))
            for a in args]
    out = tmp_path / "cap"
    assert main(["render", "--views", "1", "--out", str(out)] + args) == 2
    line = error_line(capsys)
    for n in names:
        assert n in line, line
    assert nothing_written(tmp_path, out)


def test_unwritable_output_folder(tmp_path, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    out = blocker / "cap"
    assert main(["render", "--sensor", "K1", "--views", "1", "--out", str(out)]) == 2
    assert str(blocker) in error_line(capsys)
    assert nothing_written(tmp_path, out) and os.listdir(tmp_path) == ["a_file"]
    if Path("/proc/self").is_dir():  # not writable even for root
        assert main(["render", "--sensor", "K1", "--views", "1", "--out", "/proc/kinectnet-test"]) == 2
        assert "/proc" in error_line(capsys)


def test_existing_output_needs_overwrite(tmp_path, capsys):
    out = tmp_path / "cap"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    assert main(["render", "--sensor", "K1", "--views", "1", "--out", str(out)]) == 2
    line = error_line(capsys)
    assert str(out) in line and "not empty" in line
    assert os.listdir(out) == ["keep.txt"]


def test_interrupt_leaves_nothing(tmp_path, capsys, monkeypatch):
    from kinectnet import scenarios

    def interrupted(self, shot):
        raise KeyboardInterrupt
    monkeypatch.setattr(scenarios.ShotRenderer, "render", interrupted)
    out = tmp_path / "new" / "cap"
    assert main(["render", "--sensor", "K1", "--views", "1", "--out", str(out)]) == 130
    assert "interrupted" in error_line(capsys)
    assert nothing_written(tmp_path, out) and not (tmp_path / "new").exists()


def test_usage(capsys):
    assert main(["--help"]) == 0
    assert "render" in capsys.readouterr().out
    assert main([]) == 2
    assert main(["render"]) == 2 and "--out" in capsys.readouterr().err


RENDERING = {"doctor": [], "render": ["--out", "x"], "demo": ["--out", "x"],
             "capture": ["internal", "--rig", "r.yaml", "--out", "x"], "plan": ["--rig", "paper"]}


@pytest.mark.parametrize("command", sorted(RENDERING))
def test_every_command_that_renders_takes_variant(command):
    from kinectnet.cli import build_parser
    parser = build_parser()
    assert parser.parse_args([command, *RENDERING[command], "--variant", "cuda_ad_rgb"]).variant == "cuda_ad_rgb"
    assert parser.parse_args([command, *RENDERING[command]]).variant is None     # unset: KINECTNET_VARIANT rules


def test_variant_sets_the_environment_before_the_command_runs(monkeypatch, tmp_path):
    from kinectnet import cli
    from sim.mitsuba_backend import VARIANT_ENV, variant
    assert variant() == "llvm_ad_rgb"
    monkeypatch.setenv(VARIANT_ENV, "auto")
    seen = []
    monkeypatch.setattr(cli, "_cmd_render", lambda args: seen.append(os.environ[VARIANT_ENV]) or 0)
    assert main(["render", "--out", str(tmp_path / "x"), "--variant", "llvm_ad_rgb"]) == 0
    assert seen == ["llvm_ad_rgb"]
    assert main(["render", "--out", str(tmp_path / "x")]) == 0       # no --variant: the variable as it was
    assert seen == ["llvm_ad_rgb", "llvm_ad_rgb"]


def test_a_variant_this_process_cannot_switch_to_is_refused_before_the_command_runs(monkeypatch, capsys):
    from kinectnet import cli
    from sim.mitsuba_backend import VARIANT_ENV, variant
    assert variant() == "llvm_ad_rgb"                      # chosen once, on the first render
    monkeypatch.setenv(VARIANT_ENV, "llvm_ad_rgb")
    monkeypatch.setattr(cli, "_cmd_doctor", lambda args: pytest.fail("the command ran"))
    assert main(["doctor", "--variant", "cuda_ad_rgb"]) == 2
    assert error_line(capsys).startswith("kinectnet: error: --variant cuda_ad_rgb: this process already renders on "
                                         "llvm_ad_rgb")
    assert os.environ[VARIANT_ENV] == "llvm_ad_rgb"


def test_an_unknown_variant_is_a_usage_error_listing_the_choices(capsys):
    assert main(["render", "--out", "x", "--variant", "gpu"]) == 2
    assert "invalid choice: 'gpu' (choose from 'auto', 'llvm_ad_rgb', 'cuda_ad_rgb')" in capsys.readouterr().err
    assert main(["fuse", "s", "--rig", "r", "--floor", "f", "--out", "o", "--variant", "auto"]) == 2   # renders nothing
    assert "unrecognized arguments: --variant auto" in capsys.readouterr().err
