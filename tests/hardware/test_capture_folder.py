"""hardware.capture_folder: the capture folder format, written all at once and read back checked."""
import os
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from calib.camera import CameraModel
from calib.errors import OutputError, RigFileError
from calib.kinect import KinectModel
from calib.rig import Rig, RigSensor
from calib.transforms import make_T
from calib.output_policy import MARKER, read_marker
from hardware.capture_folder import (INDEX_NAME, RIG_NAME, BoardTruth, CaptureWriter, FrameTruth,
                                     read_capture_folder)
from hardware.errors import CaptureFolderError
from scenes.targets import PAPER_BOARD
from sim.renderer import KinectFrame

# Small cameras keep the files small; IR and colour of different sizes catch a mix-up of the two.
IR_HW = (24, 32)
RGB_HW = (30, 40)


def small_rig() -> Rig:
    ir = CameraModel(IR_HW[1], IR_HW[0], 30.0, 30.0, 15.5, 11.5, [-0.1, 0.2, 0.001, -0.002, 0.0])
    rgb = CameraModel(RGB_HW[1], RGB_HW[0], 28.0, 28.0, 19.5, 14.5)
    k = KinectModel(ir, rgb)
    return Rig((RigSensor("K0", k), RigSensor("K1", k, make_T(np.eye(3), [1.0, 0.0, 0.0]))), "K0", name="small")


def arrays(seed: int) -> dict:
    rng = np.random.default_rng(seed)
    z = rng.uniform(0.5, 4.0, IR_HW).astype(np.float32)
    z[0, :5] = np.nan
    return {
        "ir": rng.integers(0, 1024, IR_HW, dtype=np.uint16),
        "depth_raw": rng.integers(0, 2048, IR_HW, dtype=np.uint16),
        "rgb_bayer": rng.integers(0, 256, RGB_HW, dtype=np.uint8),
        "rgb": rng.integers(0, 256, RGB_HW + (3,), dtype=np.uint8),
        "z_true": z,
    }


def board_truth(rng) -> BoardTruth:
    return BoardTruth((9, 7), 0.036, make_T(np.eye(3), [0.1, 0.2, 1.5]), rng.uniform(0, 30, (48, 2)),
                      rng.uniform(0, 40, (48, 2)))


def leftovers(folder: Path) -> list[str]:
    """Hidden partial or old folders the writer might have left."""
    return [p.name for p in folder.iterdir() if ".partial-" in p.name or ".old-" in p.name]


def write_two(out: Path, rig: Rig, **kw):
    a0, a1 = arrays(0), arrays(1)
    rng = np.random.default_rng(2)
    truth = FrameTruth(make_T(np.eye(3), [0.0, 0.0, 1.0]), make_T(np.eye(3), [0.025, 0.0, 1.0]), board_truth(rng))
    with CaptureWriter(out, rig, scene={"kind": "test"}, **kw) as w:
        f0 = w.add("K0", ir=a0["ir"], ir_projector=True, depth_raw=a0["depth_raw"], rgb_bayer=a0["rgb_bayer"],
                   rgb=a0["rgb"], z_true=a0["z_true"], seed=11, view=0, truth=truth)
        f1 = w.add("K1", ir=a1["ir"], ir_projector=False, lamps=True, seed=12, view=0)
    return (f0, a0, truth), (f1, a1)


def test_round_trip_gives_identical_arrays_and_index(tmp_path):
    rig = small_rig()
    out = tmp_path / "cap"
    (f0, a0, truth), (f1, a1) = write_two(out, rig)
    assert sorted(os.listdir(out)) == ["K0", "K1", INDEX_NAME, MARKER, RIG_NAME]
    assert leftovers(tmp_path) == []
    # the marker lists every file the writer wrote (what --overwrite may later replace)
    assert set(read_marker(out)["files"]) == {p.relative_to(out).as_posix() for p in out.rglob("*")
                                              if p.is_file() and p.name != MARKER}

    c = read_capture_folder(out)
    assert c.rig.names == ["K0", "K1"] and c.rig.kinect("K0").ir == rig.kinect("K0").ir
    assert [f.id for f in c.frames] == [f0.id, f1.id] and c.scene == {"kind": "test"}
    g0, g1 = c.frames
    assert (g0.sensor, g0.seed, g0.view, g0.ir_projector, g0.lamps) == ("K0", 11, 0, True, False)
    assert (g1.sensor, g1.seed, g1.ir_projector, g1.lamps) == ("K1", 12, False, True)
    assert set(g0.streams) == {"ir", "depth_raw", "rgb_bayer", "rgb", "z_true"} and g1.streams == ("ir",)
    assert g0.files["ir"] == f"K0/{g0.id}_ir.png" and g0.files["z_true"] == f"K0/{g0.id}_z_true.npy"
    for name in ("ir", "depth_raw", "rgb_bayer", "rgb"):
        back = c.load(g0, name)
        assert back.dtype == a0[name].dtype and np.array_equal(back, a0[name]), name
    assert np.array_equal(c.load(g0.id, "z_true"), a0["z_true"], equal_nan=True)
    assert np.array_equal(c.loader(g1, "ir")(), a1["ir"])
    # Truth comes back bit for bit (floats are written with full precision).
    assert np.array_equal(g0.truth.T_world_rgb, truth.T_world_rgb)
    assert np.array_equal(g0.truth.board.corners_ir_px, truth.board.corners_ir_px)
    assert np.array_equal(g0.truth.board.T_world_board, truth.board.T_world_board)
    assert g0.truth.board.squares == (9, 7) and g0.truth.board.square_size_m == 0.036
    assert g1.truth is None
    assert [f.id for f in c.frames_of("K1")] == [g1.id]


def test_files_are_what_the_format_says(tmp_path):
    """16-bit PNG for IR and raw depth, 8-bit grey Bayer, colour as an ordinary RGB PNG."""
    out = tmp_path / "cap"
    (f0, a0, _), _ = write_two(out, small_rig())
    ir = cv2.imread(str(out / f0.files["ir"]), cv2.IMREAD_UNCHANGED)
    assert ir.dtype == np.uint16 and np.array_equal(ir, a0["ir"])
    depth = cv2.imread(str(out / f0.files["depth_raw"]), cv2.IMREAD_UNCHANGED)
    assert depth.dtype == np.uint16 and np.array_equal(depth, a0["depth_raw"])
    bayer = cv2.imread(str(out / f0.files["rgb_bayer"]), cv2.IMREAD_UNCHANGED)
    assert bayer.dtype == np.uint8 and bayer.shape == RGB_HW
    bgr = cv2.imread(str(out / f0.files["rgb"]), cv2.IMREAD_UNCHANGED)
    # Any other reader sees R, G, B: OpenCV reads B, G, R, so its channels come reversed.
    assert np.array_equal(bgr[..., ::-1], a0["rgb"])
    assert np.load(out / f0.files["z_true"]).dtype == np.float32


def test_add_kinect_frame_writes_render_truth(tmp_path):
    from calib.transforms import invert_T
    from sim.truth import board_corners_truth
    rig = small_rig()
    a = arrays(3)
    T_world_ir = make_T(np.eye(3), [0.0, 0.0, 1.0])
    frame = KinectFrame("K0", ir=a["ir"], ir_projector=False, lamps=True, bayer=a["rgb_bayer"], rgb=a["rgb"],
                        z_true=a["z_true"], T_world_ir=T_world_ir, T_world_rgb=T_world_ir @ rig.kinect("K0").T_ir_rgb)
    T_world_board = T_world_ir @ make_T(np.eye(3), [-0.126, -0.09, 1.2])
    with CaptureWriter(tmp_path / "cap", rig) as w:
        w.add_kinect_frame(frame, seed=5, view=2, board=PAPER_BOARD, T_world_board=T_world_board)
    f = read_capture_folder(tmp_path / "cap").frames[0]
    assert f.streams == ("ir", "rgb_bayer", "rgb", "z_true") and f.ir_projector is False and f.lamps
    expect = board_corners_truth(PAPER_BOARD, T_world_board, rig.kinect("K0"), T_world_ir)
    assert np.array_equal(f.truth.board.corners_ir_px, expect["corners_ir_px"])
    assert np.array_equal(f.truth.board.corners_rgb_px, expect["corners_rgb_px"])
    assert np.array_equal(invert_T(f.truth.T_world_ir) @ f.truth.T_world_rgb, rig.kinect("K0").T_ir_rgb)


def test_refuses_non_empty_folder_unless_overwrite(tmp_path):
    out = tmp_path / "cap"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    with pytest.raises(OutputError, match="not empty.*pass --overwrite") as e:
        write_two(out, small_rig())
    assert str(out) in str(e.value)
    assert os.listdir(out) == ["keep.txt"] and leftovers(tmp_path) == []
    # --overwrite replaces only a folder kinectnet wrote (issue 20: it emptied this one)
    with pytest.raises(OutputError, match="not a folder kinectnet wrote"):
        write_two(out, small_rig(), overwrite=True)
    assert os.listdir(out) == ["keep.txt"] and leftovers(tmp_path) == []

    new = tmp_path / "cap2"
    write_two(new, small_rig())
    write_two(new, small_rig(), overwrite=True)           # an earlier capture: replaced
    assert INDEX_NAME in os.listdir(new) and leftovers(tmp_path) == []
    (new / "K0" / "notes.txt").write_text("mine")        # …but not once it holds something of the user's
    with pytest.raises(OutputError, match=r"holds 1 entry kinectnet did not write \(K0/notes.txt\)"):
        write_two(new, small_rig(), overwrite=True)
    assert (new / "K0" / "notes.txt").read_text() == "mine"


def test_empty_existing_folder_is_used(tmp_path):
    out = tmp_path / "cap"
    out.mkdir()
    write_two(out, small_rig())
    assert len(read_capture_folder(out).frames) == 2


def test_interrupted_write_leaves_nothing(tmp_path):
    out = tmp_path / "new" / "cap"
    with pytest.raises(KeyboardInterrupt):
        with CaptureWriter(out, small_rig()) as w:
            w.add("K0", ir=arrays(0)["ir"], ir_projector=True)
            raise KeyboardInterrupt
    assert not out.exists() and not (tmp_path / "new").exists(), "created parents are removed too"
    assert leftovers(tmp_path) == []


def test_interrupted_overwrite_keeps_the_old_folder(tmp_path):
    out = tmp_path / "cap"
    write_two(out, small_rig())
    before = sorted(p.relative_to(out) for p in out.rglob("*"))
    with pytest.raises(RuntimeError, match="boom"):
        with CaptureWriter(out, small_rig(), overwrite=True) as w:
            w.add("K1", ir=arrays(5)["ir"], ir_projector=True)
            raise RuntimeError("boom")
    assert sorted(p.relative_to(out) for p in out.rglob("*")) == before
    assert len(read_capture_folder(out).frames) == 2 and leftovers(tmp_path) == []


def test_failed_rename_keeps_the_old_folder(tmp_path, monkeypatch):
    out = tmp_path / "cap"
    write_two(out, small_rig())

    def fail(src, dst):
        raise OSError(28, "No space left on device")
    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(OutputError, match="No space left"):
        with CaptureWriter(out, small_rig(), overwrite=True) as w:
            w.add("K1", ir=arrays(5)["ir"], ir_projector=True)
    monkeypatch.undo()
    assert len(read_capture_folder(out).frames) == 2 and leftovers(tmp_path) == []


def test_bad_targets(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(OutputError, match="is a file"):
        CaptureWriter(f, small_rig()).open()
    with pytest.raises(OutputError) as e:
        CaptureWriter(f / "cap", small_rig()).open()
    assert str(f) in str(e.value)
    if Path("/proc/self").is_dir():  # not writable even for root
        with pytest.raises(OutputError, match="/proc"):
            CaptureWriter("/proc/kinectnet-test/cap", small_rig()).open()
    assert os.listdir(tmp_path) == ["file"]


@pytest.mark.parametrize("kwargs, match", [
    (dict(sensor="K9", ir=np.zeros(IR_HW, np.uint16), ir_projector=True), "K9"),
    (dict(sensor="K0", ir=np.zeros(RGB_HW, np.uint16), ir_projector=True), r"shape \(24, 32\)"),
    (dict(sensor="K0", ir=np.zeros(IR_HW, np.uint8), ir_projector=True), "uint16"),
    (dict(sensor="K0", ir=np.full(IR_HW, 1024, np.uint16), ir_projector=True), "≤ 1023"),
    (dict(sensor="K0", ir=np.zeros(IR_HW, np.uint16)), "ir_projector"),
    (dict(sensor="K0", rgb=np.zeros(RGB_HW, np.uint8)), r"shape \(30, 40, 3\)"),
    (dict(sensor="K0", z_true=np.zeros(IR_HW, np.float64)), "float32"),
    (dict(sensor="K0"), "no image"),
])
def test_writer_rejects_bad_frames_and_leaves_nothing(tmp_path, kwargs, match):
    out = tmp_path / "cap"
    with pytest.raises(CaptureFolderError, match=match):
        with CaptureWriter(out, small_rig()) as w:
            w.add(kwargs.pop("sensor"), **kwargs)
    assert os.listdir(tmp_path) == []


def test_add_file_and_reserved_names(tmp_path):
    out = tmp_path / "cap"
    with CaptureWriter(out, small_rig()) as w:
        w.add("K0", ir=arrays(0)["ir"], ir_projector=True)
        w.add_file("summary.md", "# hello\n")
        for bad in (INDEX_NAME, RIG_NAME, "K0", "../x", "summary.md"):
            with pytest.raises(CaptureFolderError):
                w.add_file(bad, "x")
    assert (out / "summary.md").read_text() == "# hello\n"


# --- reading: every defect named ---------------------------------------------------------------
@pytest.fixture
def folder(tmp_path):
    out = tmp_path / "cap"
    (f0, _, _), (f1, _) = write_two(out, small_rig())
    return out, f0, f1


def test_missing_file_is_named(folder):
    out, f0, _ = folder
    (out / f0.files["depth_raw"]).unlink()
    with pytest.raises(CaptureFolderError, match="missing") as e:
        read_capture_folder(out)
    assert f0.files["depth_raw"] in str(e.value)


@pytest.mark.parametrize("stream, image, match", [
    ("ir", np.zeros((10, 10), np.uint16), r"shape \(24, 32\) uint16, found shape \(10, 10\) uint16"),
    ("ir", np.zeros(IR_HW, np.uint8), "uint16, found shape .* uint8"),
    ("rgb", np.zeros(RGB_HW, np.uint8), r"\(30, 40, 3\) uint8, found shape \(30, 40\)"),
    ("depth_raw", np.zeros(RGB_HW, np.uint16), r"found shape \(30, 40\)"),
])
def test_wrong_shaped_file_is_named(folder, stream, image, match):
    out, f0, _ = folder
    cv2.imwrite(str(out / f0.files[stream]), image)
    with pytest.raises(CaptureFolderError, match=match) as e:
        read_capture_folder(out)
    assert f0.files[stream] in str(e.value)


def test_wrong_npy_and_garbage_png(folder):
    out, f0, f1 = folder
    np.save(out / f0.files["z_true"], np.zeros(IR_HW, np.float64))
    with pytest.raises(CaptureFolderError, match="float32, found shape .* float64"):
        read_capture_folder(out)
    np.save(out / f0.files["z_true"], np.zeros(IR_HW, np.float32))
    (out / f1.files["ir"]).write_bytes(b"not a png at all, really not")
    with pytest.raises(CaptureFolderError, match="PNG") as e:
        read_capture_folder(out)
    assert f1.files["ir"] in str(e.value)


def test_out_of_range_values_found_on_loading(folder):
    out, f0, _ = folder
    cv2.imwrite(str(out / f0.files["depth_raw"]), np.full(IR_HW, 4000, np.uint16))
    c = read_capture_folder(out)  # the header is right
    with pytest.raises(CaptureFolderError, match="≤ 2047") as e:
        c.load(f0.id, "depth_raw")
    assert f0.files["depth_raw"] in str(e.value)
    with pytest.raises(CaptureFolderError, match="has no 'rgb'"):
        c.load(c.frames[1], "rgb")
    with pytest.raises(CaptureFolderError, match="no frame with id"):
        c.frame("99999")


def edit_index(out: Path, fn):
    doc = yaml.safe_load((out / INDEX_NAME).read_text())
    fn(doc)
    (out / INDEX_NAME).write_text(yaml.safe_dump(doc, sort_keys=False))


@pytest.mark.parametrize("edit, match", [
    (lambda d: d["frames"][1].update(sensor="K7"), r"frames\[1\]\.sensor: expected one of the rig's sensors"),
    (lambda d: d["frames"][0]["files"].update(thermal="K0/x.png"), r"frames\[0\]\.files: unknown key"),
    (lambda d: d["frames"][0]["files"].update(ir="../../etc/passwd"),
     r"frames\[0\]\.files\.ir: expected a file path inside"),
    (lambda d: d["frames"][1].update(id=d["frames"][0]["id"]), r"frames\[1\]\.id: frame id .* used twice"),
    (lambda d: d["frames"][0]["truth"]["board"].update(corners_ir_px=[[0, 0]]),
     r"corners_ir_px: expected an array 48 × 2"),
    (lambda d: d["frames"][0]["truth"].update(T_world_ir=[[2, 0, 0, 0]] * 4), r"T_world_ir: expected"),
    (lambda d: d["frames"][1].update(ir_projector=None), r"frames\[1\]\.ir_projector: expected true or false"),
    (lambda d: d["frames"][1].update(seed="7"), r"frames\[1\]\.seed: expected an integer"),
    (lambda d: d.update(kinectnet_capture=2), "kinectnet_capture: expected format version 1"),
    (lambda d: d.pop("frames"), "missing key"),
])
def test_malformed_index_names_the_key(folder, edit, match):
    out, _, _ = folder
    edit_index(out, edit)
    with pytest.raises(CaptureFolderError, match=match) as e:
        read_capture_folder(out)
    assert INDEX_NAME in str(e.value)


def test_index_that_repeats_a_key_or_is_not_yaml_is_refused(folder):
    """The index is read by the reader every file of ours has (calib.yaml_checks): a repeated
    key was kept silently (the last one won), dropping what the first said."""
    out, _, _ = folder
    text = (out / INDEX_NAME).read_text()
    first = text.index("  sensor: ")
    (out / INDEX_NAME).write_text(text[:first] + "  sensor: K1\n" + text[first:])
    with pytest.raises(CaptureFolderError, match=r"frames\[0\]\.sensor: duplicate key: first at line \d+, "
                                                 r"again at line \d+") as e:
        read_capture_folder(out)
    assert INDEX_NAME in str(e.value)
    (out / INDEX_NAME).write_text(text.replace("frames:", "frames: [", 1))
    with pytest.raises(CaptureFolderError, match=r"frames\.yaml: not valid YAML at line \d+, column \d+"):
        read_capture_folder(out)
    (out / INDEX_NAME).write_bytes(b"\xff\xfe" + text.encode())
    with pytest.raises(CaptureFolderError, match="expected UTF-8 YAML text"):
        read_capture_folder(out)


def test_missing_index_or_rig(folder, tmp_path):
    out, _, _ = folder
    with pytest.raises(CaptureFolderError, match="does not exist"):
        read_capture_folder(tmp_path / "nope")
    (out / RIG_NAME).unlink()
    with pytest.raises(RigFileError):
        read_capture_folder(out)
    (out / INDEX_NAME).unlink()
    with pytest.raises(CaptureFolderError, match="frames.yaml: missing"):
        read_capture_folder(out)


# --- files written behind the caller ----------------------------------------------------------
def _failing_writes(monkeypatch, failing: str):
    """Make the writer's write of the file ``failing`` (relative name) fail as a full disk does."""
    real = CaptureWriter._write

    def write(self, rel, data):
        if rel == failing:
            raise OutputError(f"cannot write {rel} of the output folder {self.path}: No space left on device")
        real(self, rel, data)
    monkeypatch.setattr(CaptureWriter, "_write", write)


def test_a_failed_write_is_raised_and_leaves_nothing(tmp_path, monkeypatch):
    """A frame's file that cannot be written is reported by a later add (the files are written
    while the caller goes on), and the folder is not put in place."""
    _failing_writes(monkeypatch, "K0/00001_ir.png")
    out = tmp_path / "cap"
    with pytest.raises(OutputError, match="K0/00001_ir.png .*No space left"):
        with CaptureWriter(out, small_rig()) as w:
            for i in range(6):
                w.add("K0", ir=arrays(i)["ir"], ir_projector=True)
    assert i <= 1 + CaptureWriter.PENDING_FRAMES, f"reported only at frame {i}"
    assert not out.exists() and leftovers(tmp_path) == []


def test_a_failed_write_of_the_last_frame_is_raised_on_closing(tmp_path, monkeypatch):
    _failing_writes(monkeypatch, "K1/00001_ir.png")
    out = tmp_path / "cap"
    with pytest.raises(OutputError, match="K1/00001_ir.png"):
        with CaptureWriter(out, small_rig()) as w:
            w.add("K0", ir=arrays(0)["ir"], ir_projector=True)
            w.add("K1", ir=arrays(1)["ir"], ir_projector=True)
    assert not out.exists() and leftovers(tmp_path) == []


def test_closing_with_what_was_written_leaves_out_a_failed_frame(tmp_path, monkeypatch):
    """close_beside (an interrupted capture) keeps every frame whose files are on disk; the one
    that could not be written is not in the index, its other files are gone, and it is named."""
    _failing_writes(monkeypatch, "K0/00002_depth_raw.png")
    out = tmp_path / "cap"
    w = CaptureWriter(out, small_rig())
    w.open()
    for i in range(4):
        a = arrays(i)
        w.add("K0", ir=a["ir"], ir_projector=True, depth_raw=a["depth_raw"])
    path = w.close_beside()
    cap = read_capture_folder(path)
    assert [f.id for f in cap.frames] == ["00000", "00001", "00003"]
    assert not (path / "K0" / "00002_ir.png").exists()
    assert len(w.dropped) == 1 and "frame 00002 of sensor K0" in w.dropped[0] and "No space left" in w.dropped[0]
    np.testing.assert_array_equal(cap.load(cap.frames[2], "ir"), arrays(3)["ir"])


def test_the_images_are_those_given_even_if_the_caller_reuses_its_buffer(tmp_path):
    out = tmp_path / "cap"
    buf = arrays(0)["ir"].copy()
    with CaptureWriter(out, small_rig()) as w:
        for i in range(3):
            buf[...] = arrays(i)["ir"]
            w.add("K0", ir=buf, ir_projector=True)
        buf[...] = 0
    cap = read_capture_folder(out)
    for i, f in enumerate(cap.frames):
        np.testing.assert_array_equal(cap.load(f, "ir"), arrays(i)["ir"])


def test_the_writer_leaves_no_thread_behind(tmp_path):
    """Closed, aborted or closed with what it has, the writer's threads are gone."""
    import threading

    def writer_threads():
        return [t.name for t in threading.enumerate() if t.name.startswith("kinectnet-capture")]
    with CaptureWriter(tmp_path / "a", small_rig()) as w:
        w.add("K0", ir=arrays(0)["ir"], ir_projector=True)
        assert writer_threads()
    assert writer_threads() == []
    with pytest.raises(RuntimeError):
        with CaptureWriter(tmp_path / "b", small_rig()) as w:
            w.add("K0", ir=arrays(0)["ir"], ir_projector=True)
            raise RuntimeError("stop")
    assert writer_threads() == []
    w = CaptureWriter(tmp_path / "c", small_rig())
    w.open()
    w.add("K0", ir=arrays(0)["ir"], ir_projector=True)
    w.close_beside()
    assert writer_threads() == []
