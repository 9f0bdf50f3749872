"""bench/fetch_real_kinect.py: it copies a set's subset into its own folder, and never deletes a
folder it did not write (issue 14's rule: nothing lost)."""
import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def fetch():
    spec = importlib.util.spec_from_file_location("fetch_real_kinect", ROOT / "bench" / "fetch_real_kinect.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod            # its dataclass looks itself up there
    try:
        spec.loader.exec_module(mod)
        yield mod
    finally:
        sys.modules.pop(spec.name, None)


def fake_source(tmp_path, fetch, name="dataset_xw1120"):
    """A set folder whose files are the real set's names (their contents are not: no blob matches)."""
    src = tmp_path / "clone" / name
    src.mkdir(parents=True)
    for f in fetch.files_of_subset(fetch.SETS[name]):
        (src / f).write_bytes(b"x")
    return src


def test_a_folder_it_did_not_write_is_refused_and_kept(tmp_path, fetch, capsys):
    src = fake_source(tmp_path, fetch)
    out = tmp_path / "mine"
    out.mkdir()
    (out / "precious.txt").write_text("the user's")
    assert fetch.main([str(src.parent), "--set", "dataset_xw1120", "--out", str(out)]) == 1
    assert (out / "precious.txt").read_text() == "the user's"
    assert "not a folder this script wrote" in capsys.readouterr().err
    # nor is one with our README but a file of someone else's beside it
    (out / "README.md").write_text(fetch.README_TITLE + " something)\n")
    assert fetch.main([str(src.parent), "--set", "dataset_xw1120", "--out", str(out)]) == 1
    assert (out / "precious.txt").is_file()


def test_files_that_are_not_the_sets_are_refused_before_anything_is_written(tmp_path, fetch, capsys):
    src = fake_source(tmp_path, fetch, "dataset_pjinkim_02")
    out = tmp_path / "new"
    assert fetch.main([str(src), "--set", "dataset_pjinkim_02", "--out", str(out)]) == 1
    assert "content differs from the file at commit" in capsys.readouterr().err
    assert not out.exists() and not list(tmp_path.glob(".new.partial-*"))


def test_every_set_names_its_files_and_hashes(fetch):
    for name, real in fetch.SETS.items():
        files = fetch.files_of_subset(real)
        assert set(files) == set(real.blobs), name
        assert all(len(h) == 40 for h in real.blobs.values())
        assert real.calibration in files
