"""calib.atomic: atomic writes and output folders."""
import json
import os
import stat
from pathlib import Path

import numpy as np
import pytest

from calib.atomic import atomic_write_bytes, atomic_write_json, atomic_write_text, ensure_writable_dir
from calib.errors import OutputError

IS_ROOT = hasattr(os, "geteuid") and os.geteuid() == 0
HAS_PROC = Path("/proc/self").is_dir()


def test_write_new_and_replace(tmp_path):
    target = tmp_path / "a.txt"
    assert atomic_write_text(target, "first\n") == target
    assert target.read_text() == "first\n"
    atomic_write_bytes(target, b"\x00second")
    assert target.read_bytes() == b"\x00second"
    assert os.listdir(tmp_path) == ["a.txt"], "no temporary file left behind"


def test_text_is_utf8_without_newline_translation(tmp_path):
    target = tmp_path / "u.txt"
    atomic_write_text(target, "µm\r\nend")
    assert target.read_bytes() == "µm\r\nend".encode("utf-8")


def test_keeps_permissions_of_replaced_file(tmp_path):
    target = tmp_path / "p.txt"
    target.write_text("old")
    os.chmod(target, 0o640)
    atomic_write_text(target, "new")
    assert stat.S_IMODE(os.stat(target).st_mode) == 0o640


def test_missing_folder(tmp_path):
    target = tmp_path / "nope" / "a.txt"
    with pytest.raises(OutputError, match="does not exist") as e:
        atomic_write_text(target, "x")
    assert str(target) in str(e.value)


def test_target_is_a_folder(tmp_path):
    with pytest.raises(OutputError, match="folder"):
        atomic_write_text(tmp_path, "x")


def _failing_replace(exc):
    def replace(src, dst):
        raise exc
    return replace


@pytest.mark.parametrize("exc, raised", [(OSError(28, "No space left on device"), OutputError),
                                         (KeyboardInterrupt(), KeyboardInterrupt)])
def test_failed_replace_leaves_old_file(tmp_path, monkeypatch, exc, raised):
    target = tmp_path / "c.yaml"
    target.write_bytes(b"old content")
    monkeypatch.setattr(os, "replace", _failing_replace(exc))
    with pytest.raises(raised) as e:
        atomic_write_text(target, "new content")
    monkeypatch.undo()
    assert target.read_bytes() == b"old content", "existing file untouched"
    assert os.listdir(tmp_path) == ["c.yaml"], "temporary file removed"
    if raised is OutputError:
        assert str(target) in str(e.value) and "No space left" in str(e.value)


def test_ensure_writable_dir_creates_parents(tmp_path):
    d = tmp_path / "a" / "b" / "c"
    assert ensure_writable_dir(d) == d
    assert d.is_dir() and os.listdir(d) == [], "the write probe is removed"
    assert ensure_writable_dir(d) == d, "an existing folder is fine"


def test_ensure_writable_dir_parent_is_file(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(OutputError) as e:
        ensure_writable_dir(f / "sub")
    assert str(f / "sub") in str(e.value)
    with pytest.raises(OutputError, match="is a file"):
        ensure_writable_dir(f)


@pytest.mark.skipif(not HAS_PROC, reason="needs Linux /proc (not writable even for root)")
def test_unwritable_system_folder():
    with pytest.raises(OutputError, match="/proc"):
        ensure_writable_dir("/proc/kinectnet-test")
    with pytest.raises(OutputError, match="/proc"):
        ensure_writable_dir("/proc")
    with pytest.raises(OutputError, match="/proc"):
        atomic_write_text("/proc/kinectnet-test.txt", "x")


@pytest.mark.skipif(IS_ROOT, reason="root ignores folder permissions")
def test_read_only_folder(tmp_path):
    d = tmp_path / "ro"
    d.mkdir()
    (d / "f.txt").write_text("old")
    os.chmod(d, 0o555)
    try:
        with pytest.raises(OutputError, match="not writable"):
            ensure_writable_dir(d)
        with pytest.raises(OutputError) as e:
            atomic_write_text(d / "f.txt", "new")
        assert str(d / "f.txt") in str(e.value)
        assert (d / "f.txt").read_text() == "old"
    finally:
        os.chmod(d, 0o755)


def test_json_files_are_strict_json_with_nan_as_null(tmp_path):
    """Every result file of ours (the experiment's, the planner's, calibrate internal's) goes
    through atomic_write_json: a figure that could not be measured (NaN, inf) is null, numpy
    values are plain numbers, and a strict reader takes it."""
    doc = {"height_mm": np.float64(1460.25), "n": np.int64(3), "nan": float("nan"), "inf": np.float32(np.inf),
           "per_sensor": (np.array([1.5, np.nan]), [np.nan, 2])}
    path = atomic_write_json(tmp_path / "r.json", doc)
    text = path.read_text()
    assert text.endswith("}\n")

    def refuse(name):
        raise AssertionError(f"non-strict JSON constant {name}")
    back = json.loads(text, parse_constant=refuse)
    assert back == {"height_mm": 1460.25, "n": 3, "nan": None, "inf": None, "per_sensor": [[1.5, None], [None, 2]]}
