"""kinectnet.fidelity_cli: ``kinectnet fidelity``'s arguments, and its table's columns, one per
source (what the figures are: tests/kinectnet/test_fidelity.py)."""
import argparse
from types import SimpleNamespace

import pytest

from calib.errors import ModelError


def test_fidelity_command_needs_a_source():
    import argparse
    from kinectnet.fidelity_cli import add_fidelity_parser
    ap = argparse.ArgumentParser()
    add_fidelity_parser(ap.add_subparsers())
    args = ap.parse_args(["fidelity", "--square-mm", "36"])
    # the board's corners default to the set's own (its depth_results.mat), else 8 × 6
    assert args.square_mm == 36 and args.corners is None
    with pytest.raises(ModelError, match="nothing to measure"):
        args.func(args)


def parser():
    from kinectnet.fidelity_cli import add_fidelity_parser
    ap = argparse.ArgumentParser(prog="kinectnet")
    add_fidelity_parser(ap.add_subparsers())
    return ap


def test_a_bad_number_is_a_usage_error_naming_the_argument(capsys):
    for argv, says in ((["--corners", "8", "0"], "argument --corners: expected a positive integer, found 0"),
                       (["--square-mm", "-40"], "argument --square-mm: expected a positive number, found -40"),
                       (["--sheet-mm", "480"], "argument --sheet-mm: expected 2 arguments")):
        with pytest.raises(SystemExit) as e:
            parser().parse_args(["fidelity", "--real", "set", *argv])
        assert e.value.code == 2 and capsys.readouterr().err.splitlines()[-1] == f"kinectnet fidelity: error: {says}"


def test_each_source_is_a_column_named_by_its_kind_and_by_its_path_where_a_kind_has_several(monkeypatch, capsys):
    import hardware.capture_folder
    import hardware.herrera_set
    import kinectnet.fidelity as kf
    given = []

    def views(source, *options):
        given.append((source, options))
        return [source], [SimpleNamespace(name="0003", reason="board not found")]
    monkeypatch.setattr(hardware.herrera_set, "read_herrera_set", lambda path: f"set {path}")
    monkeypatch.setattr(hardware.capture_folder, "read_capture_folder", lambda path: f"capture {path}")
    monkeypatch.setattr(kf, "views_from_herrera_set", views)
    monkeypatch.setattr(kf, "views_from_capture_folder", views)
    monkeypatch.setattr(kf, "view_figures", lambda v: f"figures of {v}")
    monkeypatch.setattr(kf, "band_table", lambda figs: figs)
    monkeypatch.setattr(kf, "format_table", lambda columns: repr(columns))
    args = parser().parse_args(["fidelity", "--real", "R", "--sim", "S1", "--sim", "S2", "--square-mm", "36",
                                "--sheet-mm", "480", "400", "--no-undistort"])
    assert args.func(args) == 0
    out, err = capsys.readouterr()
    assert out.strip() == repr({"real": ["figures of set R"], "sim S1": ["figures of capture S1"],
                                "sim S2": ["figures of capture S2"]})
    # a real set's options in metres; the published disparity correction off
    assert given[0] == ("set R", (None, 0.036, False, (0.48, 0.4)))
    assert err.splitlines() == [f"{p}: skipped 0003: board not found" for p in ("R", "S1", "S2")]
