"""calib.output_folder: a folder put in place whole or not at all, with a minimal writer."""
import os
from pathlib import Path

import pytest

from calib.errors import OutputError
from calib.output_folder import PartialFolderWriter
from calib.output_policy import MARKER, read_marker


class NotesWriter(PartialFolderWriter):
    """Writes ``a.txt`` on opening and ``b.txt`` on closing; ``fail`` makes one hook raise."""

    _what = "notes folder"
    _folder = "notes folder"
    _a_what = "a notes folder"
    _writer = "notes writer"

    def __init__(self, path, *, overwrite=False, fail=None):
        super().__init__(path, overwrite=overwrite)
        self.fail = fail

    def _fill(self, partial: Path) -> None:
        (partial / "a.txt").write_text("a")
        if self.fail == "fill":
            raise OSError(28, "No space left on device")

    def _finish(self, partial: Path) -> None:
        (partial / "b.txt").write_text("b")
        if self.fail == "finish":
            raise KeyboardInterrupt


def test_writes_the_folder_whole_and_leaves_nothing_beside_it(tmp_path):
    out = tmp_path / "deep" / "notes"
    with NotesWriter(out) as w:
        assert w.partial_path.name.startswith(".notes.partial-") and not out.exists()
    assert sorted(os.listdir(out)) == ["a.txt", "b.txt", MARKER] and w.partial_path is None
    assert read_marker(out)["files"] == {"a.txt": 1, "b.txt": 1} and read_marker(out)["kind"] == "output"
    assert os.listdir(tmp_path / "deep") == ["notes"]


@pytest.mark.parametrize("fail", ["fill", "finish"])
def test_a_failing_hook_removes_the_partial_folder_and_created_parents(tmp_path, fail):
    with pytest.raises((OSError, KeyboardInterrupt)):
        with NotesWriter(tmp_path / "deep" / "notes", fail=fail):
            pass
    assert os.listdir(tmp_path) == []


def test_an_existing_folder_is_refused_or_replaced_only_when_complete(tmp_path):
    out = tmp_path / "notes"
    out.mkdir()
    (out / "old.txt").write_text("old")
    with pytest.raises(OutputError, match=r"notes folder .* exists and is not empty \(1 entries\)"):
        NotesWriter(out).open()
    with pytest.raises(OutputError, match=r"--overwrite: notes folder .* is not a folder kinectnet wrote"):
        NotesWriter(out, overwrite=True).open()       # someone else's folder: never replaced
    assert os.listdir(out) == ["old.txt"]
    out.rename(tmp_path / "theirs")
    with NotesWriter(out):
        pass
    with pytest.raises(KeyboardInterrupt):
        with NotesWriter(out, overwrite=True, fail="finish"):
            pass
    assert sorted(os.listdir(out)) == ["a.txt", "b.txt", MARKER]
    (out / "a.txt").write_text("edited")              # a file kinectnet wrote, edited: still ours
    with NotesWriter(out, overwrite=True):
        pass
    assert (out / "a.txt").read_text() == "a" and sorted(os.listdir(tmp_path)) == ["notes", "theirs"]


def test_close_beside_keeps_an_interrupted_folder_next_to_an_earlier_one(tmp_path):
    out = tmp_path / "notes"
    w = NotesWriter(out)
    w.open()
    assert w.close_beside() == out                    # nothing there: in place
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    for name in ["notes.interrupted", "notes.interrupted-2"]:
        w = NotesWriter(out, overwrite=True)
        w.open()
        assert w.close_beside() == tmp_path / name
        assert {p.name: p.read_bytes() for p in out.iterdir()} == before, "the earlier folder is untouched"
    assert sorted(os.listdir(tmp_path)) == ["notes", "notes.interrupted", "notes.interrupted-2"]


def test_messages_use_the_writers_words(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputError, match="notes folder .* is a file, expected a folder"):
        NotesWriter(tmp_path / "file").open()
    with pytest.raises(OutputError, match="cannot write a notes folder at /: expected a folder name"):
        NotesWriter("/").open()
    w = NotesWriter(tmp_path / "notes")
    with pytest.raises(OutputError, match="notes writer for .* is not open .use it in a with statement"):
        w.close()
    w.open()
    w.abort()
    with pytest.raises(OutputError, match="notes writer for .* is not open .already closed"):
        w.close()


def test_no_free_temporary_name_removes_created_parents(tmp_path, monkeypatch):
    real_mkdir = Path.mkdir

    def mkdir(self, *args, **kwargs):   # every partial-folder name the writer tries is taken
        if ".partial-" in self.name:
            raise FileExistsError(17, "File exists", str(self))
        return real_mkdir(self, *args, **kwargs)
    monkeypatch.setattr(Path, "mkdir", mkdir)
    with pytest.raises(OutputError, match="no free temporary name"):
        NotesWriter(tmp_path / "deep" / "notes").open()
    assert os.listdir(tmp_path) == []
