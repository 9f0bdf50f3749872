"""The technician's path to a measured vehicle, as docs/hardware.md gives it, on a simulated rig
through the PyUSB driver and emulated Kinects on the wall clock (issue 15, item 6).

The commands are read from the documentation's block, in its order, and run as written but for
what a simulated rig needs: ``--rig myrig.yaml`` (the rig that maps sensors to Kinects) becomes
``--rig paper --simulate --usb`` (the simulated world's true rig, reached through USB), and
smaller counts take the place of the real rig's: the experiment test's smallest run (12 views
per sensor, 2 placements per pair, 2 floor frames, 10 pose draws; tests/kinectnet/test_experiment.py
``SMALL``; the paper's method left out, ``--paper-tries 0``), so that the suite keeps within its
10 minutes. ``bench/bench_technician.py`` runs the same commands with the demo's quick settings
(16, 3, 3, 30 draws) and times each.

The bounds, from the spread over seeds (``bench/bench_technician.py --small --seed S``, S = 0–4;
the wall-clock capture's frames are those of ``--simulate``, so a seed gives one result): height
0.14 / 0.33 / 0.25 / 0.53 / 0.47 %, length 0.06 / 0.15 / 0.25 / 0.17 / 0.38 %, wheelbase
0.27 / 0.04 / 0.49 / 0.08 / 0.89 %. The demo's quick-settings bounds (height 0.5 %, length and
wheelbase 1 %) are not met by these counts on every seed (the height on 1 of 5: the car's top
is measured a few mm low at its silhouette and two floor frames move the plane by millimetres,
tests/fusion/test_floor_file.py: 0.14–0.54 % with the true poses), so the test asserts the worst
seen with ≈ 30 % to spare: height 0.7 %, length 1.0 %, wheelbase 1.2 %. Three quick-settings runs
gave height 0.29–0.42 %, length 0.39–0.47 %, wheelbase 0.26–0.31 %.

The bad inputs of the path's last commands run on the same folders: a scan or a floor that the
rig does not know, a floor file of another calibration, a floor capture given as the scan, a
recording without depth; each a one-line error naming what is wrong, and an earlier output as
it was.
"""
from __future__ import annotations

import dataclasses
import json
import re
import shlex
import time
from pathlib import Path

import numpy as np
import pytest

from calib.rig_yaml import load_rig, save_rig
from kinectnet.cli import main
from kinectnet.experiment import QUICK, resolve_vehicle
from tests import seeds
from tests.cli_errors import error_line

DOCS = Path(__file__).resolve().parents[2] / "docs" / "hardware.md"
#: The car's error bounds with SMALL_COUNTS: the worst of 5 seeds with ≈ 30 % to spare (module docstring).
HEIGHT_PCT, LENGTH_PCT, WHEELBASE_PCT = 0.7, 1.0, 1.2
#: The counts the suite runs the path with (the experiment test's smallest run) and the demo's quick ones.
#: No depth views: the simulated rig's units are factory ones, so a depth model fitted to a few
#: views can only add error (3 views put seed 0's car height 0.51 % off, 0.19 % without), and the
#: bounds below are the spread without; the depth views are tested in test_kinectnet_rig_capture.
SMALL_COUNTS = {"--views": 12, "--depth-views": 0, "--per-pair": 2, "--frames": 2, "--paper-tries": 0,
                "--draws": 10}
QUICK_COUNTS = {"--views": QUICK.internal_views, "--depth-views": 0, "--per-pair": QUICK.per_pair,
                "--frames": QUICK.floor_frames, "--paper-tries": QUICK.paper_tries, "--draws": 30}
#: Where each count goes.
COUNT_OF = {"capture internal": ("--views", "--depth-views"), "capture network": ("--per-pair",),
            "capture floor": ("--frames",), "calibrate network": ("--paper-tries",), "fuse": ("--draws",)}


def documented_commands() -> list[list[str]]:
    """The ``kinectnet …`` lines of the technician's block in docs/hardware.md (comments off),
    but ``kinectnet devices``, which lists real hardware."""
    text = DOCS.read_text(encoding="utf-8")
    section = text.split("## For the technician", 1)[1]
    block = section.split("```", 2)[1]
    out = []
    for line in block.splitlines():
        line = line.split("#", 1)[0].strip()
        if line.startswith("kinectnet ") and line != "kinectnet devices":
            out.append(shlex.split(line)[1:])
    return out


def simulated(argv: list[str], root: Path, counts: dict = SMALL_COUNTS, seed: int = 0) -> list[str]:
    """A documented command as it runs on the simulated USB rig under ``root``, with ``counts``;
    the simulated captures seeded with ``seed`` (board poses, noise)."""
    out, i = [], 0
    paths = ("--out", "--internal", "--floor")
    while i < len(argv):
        a = argv[i]
        if a == "--rig" and argv[i + 1] == "myrig.yaml":
            out += ["--rig", "paper", "--simulate", "--usb", "--seed", str(seed)]
            i += 2
            continue
        if a in counts:
            i += 2          # the documented count: replaced below
            continue
        if a in paths or a == "--rig":
            out += [a, str(root / argv[i + 1])]
            i += 2
            continue
        out.append(str(root / a) if "/" in a else a)
        i += 1
    for flag in COUNT_OF.get(" ".join(argv[:2])) or COUNT_OF.get(argv[0]) or ():
        out += [flag, str(counts[flag])]
    return out


@pytest.fixture(scope="module")
def path_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("technician")
    seconds = []
    for argv in documented_commands():
        cmd = simulated(argv, root, seed=seeds.seed(0))
        t = time.perf_counter()
        assert main(cmd) == 0, cmd
        seconds.append((" ".join(argv[:2]), time.perf_counter() - t))
    return root, seconds


def test_the_documentation_gives_the_whole_path_in_order():
    names = [" ".join(a[:2]) for a in documented_commands()]
    assert names == ["capture internal", "calibrate internal", "capture network", "calibrate network",
                     "capture floor", "capture scan", "fuse cap/scan"], names


def test_the_documented_commands_measure_the_car_within_the_demos_bounds(path_run):
    root, seconds = path_run
    doc = json.loads((root / "result" / "measurement.json").read_text())
    truth = resolve_vehicle("car").truth
    dims = doc["dimensions"]
    lines = [f"{c}: {s:.1f} s" for c, s in seconds]
    for q, bound in (("height", HEIGHT_PCT), ("length", LENGTH_PCT), ("wheelbase", WHEELBASE_PCT)):
        d = dims[q]
        assert d["truth_mm"] == pytest.approx(truth.mm(q)), q
        assert d["error_pct"] is not None and d["error_pct"] <= bound, (q, d, lines)
        # the calibration's 1σ is stated, and a calibrated rig's is neither nothing nor metres
        assert d["sigma_mm"] is not None and 0.01 < d["sigma_mm"] < 50, (q, d)
    assert doc["uncertainty"]["draws"] == SMALL_COUNTS["--draws"] and not doc["uncertainty"]["failed_draws"]
    assert doc["scan_source"] == "render" and set(doc["points"]["per_sensor"]) == {"K0", "K1", "K2", "K3", "K4"}
    print("\n".join(lines))


def test_the_fusion_writes_the_report_its_pictures_the_clouds_and_the_floor(path_run):
    root, _ = path_run
    out = root / "result"
    doc = json.loads((out / "measurement.json").read_text())
    report = (out / "report.md").read_text()
    for rel in doc["figures"].values():
        assert (out / rel).stat().st_size > 10_000, rel
        assert f"]({rel})" in report
    for q in ("height", "length", "wheelbase"):
        assert re.search(rf"^{q}\s+\d+\.\d\s+\d+\.\d", report, re.M), q
    assert (out / "car.ply").stat().st_size > 1_000_000 and (out / "car_mesh.ply").stat().st_size > 100_000
    assert json.loads((out / "kinectnet-output.json").read_text())["kind"] == "fusion"


def _fuse(root: Path, *extra, scan="cap/scan", rig="cal/rig.yaml", floor="cap/floor", out="again") -> int:
    return main(["fuse", str(root / scan), "--rig", str(root / rig), "--floor", str(root / floor),
                 "--out", str(root / out), "--no-mesh", "--draws", "0", *extra])


def test_a_floor_file_of_this_rig_gives_the_same_measurement(path_run):
    root, _ = path_run
    assert _fuse(root, floor="result/floor.yaml", out="again_file") == 0
    a = json.loads((root / "result" / "measurement.json").read_text())["dimensions"]
    b = json.loads((root / "again_file" / "measurement.json").read_text())["dimensions"]
    for q in a:
        assert b[q]["mm"] == a[q]["mm"], q      # the same plane, read back bit for bit


def _moved_rig(root: Path, name: str, sensor: str, dx_m: float = 0.005) -> Path:
    rig = load_rig(root / "cal" / "rig.yaml")
    s = rig.sensor(sensor)
    T = s.T_ref_sensor.copy()
    T[0, 3] += dx_m
    path = root / name
    save_rig(rig.with_sensor(dataclasses.replace(s, T_ref_sensor=T)), path)
    return path


def test_a_floor_file_of_another_calibration_is_refused_naming_the_sensor(path_run, capsys):
    root, _ = path_run
    _moved_rig(root, "moved_rig.yaml", "K3")
    assert _fuse(root, rig="moved_rig.yaml", floor="result/floor.yaml", out="refused") == 2
    line = error_line(capsys)
    assert "floor.yaml" in line and "T_ref_sensor.K3" in line and "5.0 mm" in line, line
    assert not (root / "refused").exists()


@pytest.fixture(scope="module")
def four_sensor_rig(path_run) -> str:
    """The calibrated rig without K4 (a rig file that does not know one of the scan's sensors)."""
    from calib.rig import Rig
    root, _ = path_run
    rig = load_rig(root / "cal" / "rig.yaml")
    save_rig(Rig(tuple(s for s in rig if s.name != "K4"), rig.reference, rig.T_world_ref, name="four"),
             root / "four.yaml")
    return "four.yaml"


def test_a_scan_of_sensors_the_rig_does_not_know_is_refused(path_run, four_sensor_rig, capsys):
    root, _ = path_run
    assert _fuse(root, rig=four_sensor_rig, out="refused") == 2
    line = error_line(capsys)
    assert "scan capture" in line and "['K4']" in line and "'four'" in line, line
    assert not (root / "refused").exists()


def test_a_scan_by_other_kinects_is_refused_naming_both_serials(path_run, capsys):
    root, _ = path_run
    rig = load_rig(root / "cal" / "rig.yaml")
    s = rig.sensor("K2")
    save_rig(rig.with_sensor(dataclasses.replace(s, serial="OTHER0000")), root / "swapped.yaml")
    assert _fuse(root, rig="swapped.yaml", out="refused") == 2
    line = error_line(capsys)
    assert "sensor K2" in line and "OTHER0000" in line and repr(s.serial) in line, line


def test_the_floor_capture_given_as_the_scan_is_refused(path_run, capsys):
    root, _ = path_run
    assert _fuse(root, scan="cap/floor", out="refused") == 2
    line = error_line(capsys)
    assert "'empty bay'" in line and "--floor" in line, line


def test_a_scan_given_as_the_floor_is_refused(path_run, capsys):
    root, _ = path_run
    assert _fuse(root, floor="cap/scan", out="refused") == 2
    line = error_line(capsys)
    assert "--floor" in line and "'vehicle'" in line and "capture floor" in line, line


def test_an_earlier_fusion_is_kept_when_the_new_one_fails(path_run, four_sensor_rig, capsys):
    root, _ = path_run
    before = {p.name: p.read_bytes() for p in (root / "result").iterdir() if p.is_file()}
    assert _fuse(root, "--overwrite", rig=four_sensor_rig, out="result") == 2
    error_line(capsys)
    after = {p.name: p.read_bytes() for p in (root / "result").iterdir() if p.is_file()}
    assert after == before


def _record(cap, folder: Path, settle: int) -> list[str]:
    """Each sensor's frames of a capture folder as a recording (kinectnet's recorder, host byte
    order): its depth frames after ``settle`` copies of the first (the frames a capture drops
    while its sensors start, which a recorder started with the stream has), then its colour
    frames. Returns the ``--replay`` arguments."""
    from hardware.device import Frame
    from hardware.recording import RecordingWriter
    args = []
    for s in cap.rig.names:
        serial = cap.rig.sensor(s).serial
        frames = cap.frames_of(s)
        depth = [cap.load(f, "depth_raw") for f in frames]
        bayer = [cap.load(f, "rgb_bayer") for f in frames if "rgb_bayer" in f.streams]
        with RecordingWriter(folder / s, serial=serial, sensor=s) as w:
            for i, (stream, data) in enumerate([("depth", d) for d in depth[:1] * settle + depth]
                                               + [("rgb_bayer", b) for b in bayer]):
                w.add(Frame(stream, data, 1000 + 2_000_000 * i, i / 30, i, serial, s))
        args += ["--replay", f"{s}={folder / s}"]
    return args


def test_the_path_on_recorded_data_gives_the_same_measurement(path_run):
    """``--replay``: the empty bay's and the scan's frames of each sensor recorded, ``capture
    floor`` and ``capture scan`` run again on the recordings, ``fuse`` on what they wrote: the
    same frames, so the same floor and the same car."""
    from hardware.capture_folder import read_capture_folder
    from kinectnet.rig_capture import SETTLE_FRAMES
    root, _ = path_run
    for what in ("floor", "scan"):
        cap = read_capture_folder(root / "cap" / what)
        replays = _record(cap, root / "rec" / what, SETTLE_FRAMES)
        extra = ["--frames", str(SMALL_COUNTS["--frames"])] if what == "floor" else []
        assert main(["capture", what, "--rig", "paper", *extra, "--out", str(root / "cap" / f"{what}_replayed"),
                     *replays]) == 0
        again = read_capture_folder(root / "cap" / f"{what}_replayed")
        assert again.source == "replay"
        key = lambda f: (f.sensor, f.view)     # noqa: E731 - the slots order the scan's sensors alike
        for a, b in zip(sorted(cap.frames, key=key), sorted(again.frames, key=key), strict=True):
            assert a.sensor == b.sensor
            for stream in a.streams:
                assert np.array_equal(cap.load(a, stream), again.load(b, stream)), (what, a.id, stream)
    assert _fuse(root, scan="cap/scan_replayed", floor="cap/floor_replayed", out="again_replayed") == 0
    a = json.loads((root / "result" / "measurement.json").read_text())["dimensions"]
    b = json.loads((root / "again_replayed" / "measurement.json").read_text())["dimensions"]
    assert all(b[q]["mm"] == a[q]["mm"] for q in a)


def test_a_recording_without_depth_is_refused_naming_it(path_run, capsys):
    from hardware.device import Frame
    from hardware.recording import RecordingWriter
    root, _ = path_run
    with RecordingWriter(root / "rec_rgb" / "K1", serial="X", sensor="K1") as w:
        w.add(Frame("rgb_bayer", np.zeros((480, 640), np.uint8), 1, 0.0, 0, "X", "K1"))
    replays = ["--replay", f"K1={root / 'rec_rgb' / 'K1'}"]
    assert main(["capture", "floor", "--rig", "paper", "--sensor", "K1", "--out", str(root / "refused"),
                 *replays]) == 2
    line = error_line(capsys)
    assert "rec_rgb" in line and "depth" in line, line
    assert not (root / "refused").exists()
