"""calib.output_policy: what --overwrite may replace (issue 20), the digests --resume checks, and
a property-style test: every command's --overwrite (and demo's --resume) against a folder of its
own kind that holds one foreign entry, anywhere in it, leaves every byte where it was."""
import os
from pathlib import Path

import numpy as np
import pytest

from calib.errors import OutputError
from calib.output_folder import PartialFolderWriter
from calib.output_policy import (MARKER, TEMP_NAME_EXTRA, check_file_target, check_folder_target, digests,
                                 read_marker, verify_files, write_marker)
from kinectnet.cli import main


def snapshot(folder: Path) -> dict:
    """Every entry under ``folder`` → its bytes (files), its target (links), None (folders)."""
    out = {}
    for p in sorted(folder.rglob("*")):
        rel = p.relative_to(folder).as_posix()
        out[rel] = os.readlink(p) if p.is_symlink() else (p.read_bytes() if p.is_file() else None)
    return out


class KindWriter(PartialFolderWriter):
    """A folder of random files, marked as kinectnet's output of ``kind``."""

    def __init__(self, path, kind, files: dict, **kw):
        super().__init__(path, **kw)
        self._kind = kind
        self.files = files

    def _fill(self, partial: Path) -> None:
        for rel, data in self.files.items():
            (partial / rel).parent.mkdir(parents=True, exist_ok=True)
            (partial / rel).write_bytes(data)


def random_output(rng, folder: Path, kind: str = "capture") -> Path:
    """An output kinectnet could have written: 1–12 files in up to three levels of folders."""
    files = {}
    for _ in range(int(rng.integers(1, 13))):
        depth = int(rng.integers(0, 4))
        parts = [f"d{int(rng.integers(0, 3))}" for _ in range(depth)] + [f"f{int(rng.integers(0, 1000))}.bin"]
        files["/".join(parts)] = rng.bytes(int(rng.integers(0, 64)))
    with KindWriter(folder, kind, files):
        pass
    return folder


def add_foreign(rng, folder: Path) -> str:
    """One entry of the user's, somewhere: a file, a folder or a link, at the top or in a subfolder."""
    dirs = [folder] + sorted(p for p in folder.rglob("*") if p.is_dir())
    where = dirs[int(rng.integers(0, len(dirs)))]
    kind = ["file", "folder", "link"][int(rng.integers(0, 3))]
    p = where / f"users_{kind}"
    if kind == "file":
        p.write_text("mine")
    elif kind == "folder":
        p.mkdir()
        (p / "inside.txt").write_text("mine")
    else:
        p.symlink_to("/etc/hostname")
    return p.relative_to(folder).as_posix() + ("/" if kind == "folder" else "")


@pytest.mark.parametrize("seed", range(24))
def test_a_foreign_entry_anywhere_stops_the_replacement(tmp_path, seed):
    rng = np.random.default_rng(seed)
    out = random_output(rng, tmp_path / "out")
    check_folder_target(out, overwrite=True, kind="capture")        # ours, nothing else: replaceable
    foreign = add_foreign(rng, out)
    before = snapshot(out)
    with pytest.raises(OutputError, match=r"holds 1 entry kinectnet did not write \(" + foreign + r"\)"):
        check_folder_target(out, overwrite=True)
    with pytest.raises(OutputError, match="kinectnet did not write"):
        with KindWriter(out, "capture", {"new.bin": b"new"}, overwrite=True):
            pass
    assert snapshot(out) == before and sorted(os.listdir(tmp_path)) == ["out"]


def test_the_rule(tmp_path, monkeypatch):
    out = random_output(np.random.default_rng(1), tmp_path / "out")
    with pytest.raises(OutputError, match=r"exists and is not empty .* pass --overwrite"):
        check_folder_target(out, overwrite=False)
    # of another kind: a demo run never replaces a capture
    with pytest.raises(OutputError, match="holds kinectnet's capture, not an earlier experiment"):
        check_folder_target(out, overwrite=True, kind="experiment")
    # a marker that is not one
    (out / MARKER).write_text("[]")
    with pytest.raises(OutputError, match="is not a folder kinectnet wrote"):
        check_folder_target(out, overwrite=True)
    # an older kinectnet's output: named as such
    old = tmp_path / "old"
    old.mkdir()
    (old / "stages.json").write_text("{}")
    with pytest.raises(OutputError, match="written by an older kinectnet .it has stages.json but no"):
        check_folder_target(old, overwrite=True)
    # the current folder, a parent of it, an input or a folder holding one: never
    run = random_output(np.random.default_rng(2), tmp_path / "run")
    monkeypatch.chdir(run)
    for path, what in ((".", "is the current folder"), (tmp_path, "is a parent of the current folder")):
        with pytest.raises(OutputError, match=what):
            check_folder_target(path, overwrite=True)
    monkeypatch.chdir(tmp_path)
    with pytest.raises(OutputError, match="holds this run's input"):
        check_folder_target(run, overwrite=True, inputs=[run / "d0"])
    with pytest.raises(OutputError, match="is this run's input"):
        check_folder_target(run, overwrite=True, inputs=[run])
    # kinectnet's own temporary names left by a killed run are not the user's
    (run / ".x.partial-0123abcd").mkdir()
    (run / ".y.yaml.0123456789ab.tmp").write_text("")
    check_folder_target(run, overwrite=True)
    # a symbolic link as the output: refused, not followed
    (tmp_path / "link").symlink_to(run)
    with pytest.raises(OutputError, match="is a symbolic link"):
        check_folder_target(tmp_path / "link", overwrite=True)


def test_names_too_long_for_the_temporary_names_beside_them(tmp_path):
    limit = os.pathconf(tmp_path, "PC_NAME_MAX") - TEMP_NAME_EXTRA
    check_folder_target(tmp_path / ("a" * limit), overwrite=False)
    for n in (limit + 1, 300):
        with pytest.raises(OutputError, match=rf"is {n} bytes long; at most {limit} fit"):
            check_folder_target(tmp_path / ("a" * n), overwrite=False)
        with pytest.raises(OutputError, match=rf"is {n} bytes long"):
            check_file_target(tmp_path / ("a" * n), overwrite=False)


def test_single_files(tmp_path):
    ours = tmp_path / "cam.yaml"
    ours.write_text("# kinectnet camera_info\nimage_width: 640\n")
    theirs = tmp_path / "ros.yaml"
    theirs.write_text("image_width: 640\n")
    check_file_target(tmp_path / "new.yaml", overwrite=False)
    with pytest.raises(OutputError, match=r"exists; refusing to replace it: pass --overwrite"):
        check_file_target(ours, overwrite=False)
    check_file_target(ours, overwrite=True)
    with pytest.raises(OutputError, match="was not written by kinectnet"):
        check_file_target(theirs, overwrite=True)
    with pytest.raises(OutputError, match="is this run's input"):
        check_file_target(ours, overwrite=True, inputs=[tmp_path])
    with pytest.raises(OutputError, match="is a folder, expected a file path"):
        check_file_target(tmp_path, overwrite=True)


def test_digests_say_what_changed(tmp_path):
    (tmp_path / "a").write_bytes(b"abc")
    (tmp_path / "b").write_bytes(b"xyz")
    rec = digests(tmp_path, ["a", "b"])
    assert verify_files(tmp_path, rec) == []
    (tmp_path / "a").write_bytes(b"abd")                      # same size, other bytes
    (tmp_path / "b").unlink()
    assert verify_files(tmp_path, rec) == ["a was changed since it was written (its SHA-256 differs)",
                                           "b is missing"]
    (tmp_path / "a").write_bytes(b"abcd")
    assert verify_files(tmp_path, rec)[0] == "a has 4 bytes, 3 were written"
    write_marker(tmp_path, "test")
    assert read_marker(tmp_path)["files"] == {"a": 4}


# --- every command ----------------------------------------------------------------------------------
def kind_folder(tmp_path: Path, kind: str) -> Path:
    out = random_output(np.random.default_rng(len(kind)), tmp_path / kind.replace(" ", "_"), kind)
    (out / "d0").mkdir(exist_ok=True)
    (out / "d0" / "mine.txt").write_text("the user's")
    return out


def kinectnet_file(tmp_path: Path) -> Path:
    p = tmp_path / "out.yaml"
    p.write_text("# kinectnet rig file\n")
    return p


COMMANDS = {
    # command line (OUT replaced by the folder or file), the kind of output it writes
    "render": (["render", "--sensor", "K1", "--views", "1", "--out", "OUT", "--overwrite"], "capture"),
    "render network": (["render", "--scene", "network", "--views", "1", "--out", "OUT", "--overwrite"], "capture"),
    "capture internal": (["capture", "internal", "--rig", "paper", "--simulate", "--sensor", "K1", "--views", "1",
                          "--depth-views", "0",
                          "--out", "OUT", "--overwrite"], "capture"),
    "capture network": (["capture", "network", "--rig", "paper", "--simulate", "--out", "OUT", "--overwrite"],
                        "capture"),
    "capture scan": (["capture", "scan", "--rig", "paper", "--simulate", "--out", "OUT", "--overwrite"], "capture"),
    "calibrate internal": (["calibrate", "internal", "CAPTURE", "--out", "OUT", "--overwrite"],
                           "internal calibration"),
    "demo": (["demo", "--quick", "--vehicle", "car", "--out", "OUT", "--overwrite"], "experiment"),
    "demo resume": (["demo", "--quick", "--vehicle", "car", "--out", "OUT", "--resume"], "experiment"),
    "plan": (["plan", "--rig", "paper", "--no-predict", "--out", "OUT", "--overwrite"], "plan"),
    "plan search": (["plan", "search", "--sensors", "3", "--serial", "--out", "OUT", "--overwrite"], "plan"),
}


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_every_commands_overwrite_and_resume_keep_a_foreign_file(tmp_path, capsys, command):
    argv, kind = COMMANDS[command]
    out = kind_folder(tmp_path, kind)
    if command == "demo resume":
        (out / "stages.json").write_text('{"meta": {"rig": "another"}, "done": {}}')
    capture = random_output(np.random.default_rng(5), tmp_path / "input_capture", "capture")
    before, before_capture = snapshot(out), snapshot(capture)
    argv = [str(out) if a == "OUT" else str(capture) if a == "CAPTURE" else a for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert ("d0/mine.txt" in err) or command == "demo resume", err
    assert snapshot(out) == before and snapshot(capture) == before_capture
    assert sorted(os.listdir(tmp_path)) == sorted([out.name, "input_capture"]), "nothing left beside them"


@pytest.mark.parametrize("command", ["calibrate intrinsics", "calibrate network"])
def test_single_file_outputs_keep_a_file_kinectnet_did_not_write(tmp_path, capsys, command):
    theirs = tmp_path / "theirs.yaml"
    theirs.write_text("image_width: 640\n")
    if command == "calibrate intrinsics":
        img = tmp_path / "a.png"
        import cv2
        cv2.imwrite(str(img), np.zeros((48, 64), np.uint8))
        argv = ["calibrate", "intrinsics", str(img), "--corners", "8x6", "--square-mm", "36"]
    else:
        cap = random_output(np.random.default_rng(5), tmp_path / "capture", "capture")
        argv = ["calibrate", "network", str(cap)]
    for extra, says in (([], "exists; refusing to replace it: pass --overwrite"),
                        (["--overwrite"], "was not written by kinectnet")):
        assert main(argv + ["--out", str(theirs), *extra]) == 2
        assert says in capsys.readouterr().err
        assert theirs.read_text() == "image_width: 640\n"


# --- prepare_out_dir: the one decision every command makes before its work ----------------------
def test_prepare_out_dir_for_outputs_written_whole(tmp_path):
    from calib.errors import ModelError
    from calib.output_policy import prepare_out_dir
    new = tmp_path / "new"
    assert prepare_out_dir(new, overwrite=False, marker_kind="capture") == new
    assert not new.exists()                       # the writer creates it, whole, at the end
    old = random_output(np.random.default_rng(1), tmp_path / "old", "capture")
    before = snapshot(old)
    with pytest.raises(OutputError, match=r"output folder .*old exists and is not empty .* pass --overwrite"):
        prepare_out_dir(old, overwrite=False, marker_kind="capture")
    assert prepare_out_dir(old, overwrite=True, marker_kind="capture") == old
    with pytest.raises(OutputError, match=r"holds kinectnet's capture, not an earlier plan"):
        prepare_out_dir(old, overwrite=True, marker_kind="plan")
    (old / "notes.txt").write_text("mine")
    with pytest.raises(OutputError, match=r"holds 1 entry kinectnet did not write \(notes.txt\)"):
        prepare_out_dir(old, overwrite=True, marker_kind="capture")
    with pytest.raises(ModelError, match="--resume: a capture is written whole"):
        prepare_out_dir(new, overwrite=False, resume=True, marker_kind="capture")
    assert snapshot(old) == dict(before, **{"notes.txt": b"mine"}) and not new.exists()


def _run_folder(folder: Path, stages: bytes = b"{}") -> Path:
    """A resumable run's folder as kinectnet leaves it: its book and its marker."""
    folder.mkdir(parents=True)
    (folder / "stages.json").write_bytes(stages)
    write_marker(folder, "experiment", files={"stages.json": len(stages)})
    return folder


def test_prepare_out_dir_for_a_resumable_run(tmp_path):
    from calib.errors import ModelError
    from calib.output_policy import prepare_out_dir, staging_dir
    kw = dict(marker_kind="experiment", resume_file="stages.json")
    new = tmp_path / "new"
    assert prepare_out_dir(new, overwrite=False, **kw) == new and new.is_dir()     # new: made, written in place
    with pytest.raises(OutputError, match=r"--resume: .*new holds no stages.json of an earlier run"):
        prepare_out_dir(new, overwrite=False, resume=True, **kw)
    run = _run_folder(tmp_path / "run")
    before = snapshot(run)
    assert prepare_out_dir(run, overwrite=False, resume=True, **kw) == run        # resume: in place
    with pytest.raises(OutputError, match=r"output folder .*run exists and is not empty; pass --overwrite"):
        prepare_out_dir(run, overwrite=False, **kw)
    with pytest.raises(ModelError, match="--overwrite and --resume: choose one"):
        prepare_out_dir(run, overwrite=True, resume=True, **kw)
    # overwrite of kinectnet's run: a staging folder beside it; the earlier run untouched until the swap
    work = prepare_out_dir(run, overwrite=True, **kw)
    assert work == staging_dir(run) == tmp_path / ".run.replacing" and work.is_dir() and not any(work.iterdir())
    assert snapshot(run) == before
    # an interrupted overwrite: resume goes on in the staging folder
    (work / "stages.json").write_text("{}")
    assert prepare_out_dir(run, overwrite=False, resume=True, **kw) == work
    # a foreign entry, or another kind, stops the overwrite; nothing is touched
    (run / "notes.txt").write_text("mine")
    with pytest.raises(OutputError, match=r"holds 1 entry kinectnet did not write \(notes.txt\)"):
        prepare_out_dir(run, overwrite=True, **kw)
    other = random_output(np.random.default_rng(2), tmp_path / "capture", "capture")
    with pytest.raises(OutputError, match=r"holds kinectnet's capture, not an earlier experiment"):
        prepare_out_dir(other, overwrite=True, **kw)
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "thesis.tex").write_text("mine")
    with pytest.raises(OutputError, match=r"--overwrite: output folder .*mine is not a folder kinectnet wrote"):
        prepare_out_dir(foreign, overwrite=True, **kw)
    assert snapshot(foreign) == {"thesis.tex": b"mine"} and not (tmp_path / ".mine.replacing").exists()
    # a staging folder that is not kinectnet's is never removed
    (run / "notes.txt").unlink()
    assert read_marker(work) is None                  # the interrupted run's staging folder, without marker
    with pytest.raises(OutputError, match=r"--overwrite: .*\.run\.replacing \(where the new run is made\) exists "
                                          r"and is not kinectnet's"):
        prepare_out_dir(run, overwrite=True, **kw)
    assert (work / "stages.json").is_file()
    write_marker(work, "experiment", files={"stages.json": 2})    # an abandoned replacement of kinectnet's
    assert prepare_out_dir(run, overwrite=True, **kw) == work and not any(work.iterdir())
    assert snapshot(run) == before
