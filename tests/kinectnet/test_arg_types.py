"""kinectnet.arg_types: each argument type takes what it says and turns anything else into a usage
error (argparse's ArgumentTypeError) saying what was expected and what was found."""
import argparse

import pytest

from kinectnet import arg_types as at


@pytest.mark.parametrize("fn, text, value", [
    (at.positive_int, "3", 3), (at.count, "0", 0), (at.seed, "0", 0), (at.seed, str(2 ** 63 - 1), 2 ** 63 - 1),
    (at.positive_float, "0.25", 0.25), (at.positive_float, "1e-3", 0.001), (at.corners, "8x6", (8, 6)),
    (at.streams, "rgb, ir_lamps", ("ir_lamps", "rgb")), (at.replay, " K1 = rec/K1 ", ("K1", "rec/K1")),
])
def test_good_values(fn, text, value):
    assert fn(text) == value


@pytest.mark.parametrize("fn, text, message", [
    (at.positive_int, "0", "expected a positive integer, found 0"),
    (at.positive_int, "2.5", "expected a positive integer, found '2.5'"),
    (at.count, "-1", "expected an integer ≥ 0, found -1"),
    (at.seed, "-1", "expected a seed, an integer from 0 to 2**63 - 1, found -1"),
    (at.seed, str(2 ** 63), f"expected a seed, an integer from 0 to 2**63 - 1, found {2 ** 63}"),
    (at.seed, "one", "expected a seed, an integer ≥ 0, found 'one'"),
    (at.positive_float, "0", "expected a positive number, found 0"),
    (at.positive_float, "-2", "expected a positive number, found -2"),
    (at.positive_float, "nan", "expected a positive number, found nan"),
    (at.positive_float, "inf", "expected a positive number, found inf"),
    (at.positive_float, "36mm", "expected a positive number, found '36mm'"),
    # the library's messages without their subject: argparse names the argument
    (at.corners, "2x6", "expected at least 3 inner corners along each side, found 2x6"),
    (at.streams, "ir,depth", "expected a comma-separated list of ir_lamps, ir_projector, depth, rgb, found "
                             "unknown 'ir'"),
    (at.replay, "K1", "expected SENSOR=RECORDING_DIR (e.g. K1=rec/K1), found 'K1'"),
    (at.replay, "=rec", "expected SENSOR=RECORDING_DIR (e.g. K1=rec/K1), found '=rec'"),
    (at.replay, "K1= ", "expected SENSOR=RECORDING_DIR (e.g. K1=rec/K1), found 'K1= '"),
])
def test_bad_values_say_what_was_expected_and_found(fn, text, message):
    with pytest.raises(argparse.ArgumentTypeError) as e:
        fn(text)
    assert str(e.value) == message


def test_a_bad_value_is_a_one_line_usage_error_naming_the_argument(capsys):
    ap = argparse.ArgumentParser(prog="kinectnet")
    ap.add_argument("--seed", type=at.seed)
    with pytest.raises(SystemExit) as e:
        ap.parse_args(["--seed", "-1"])
    assert e.value.code == 2
    assert capsys.readouterr().err.splitlines()[-1] == ("kinectnet: error: argument --seed: expected a seed, an "
                                                        "integer from 0 to 2**63 - 1, found -1")


def test_file_inputs_are_the_values_that_exist(tmp_path):
    rig, mesh = tmp_path / "rig.yaml", tmp_path / "meshes"
    rig.write_text("sensors: []\n")
    mesh.mkdir()
    assert at.file_inputs(str(rig), "paper", None, mesh, str(tmp_path / "missing.ply"), "car") == [str(rig), mesh]
