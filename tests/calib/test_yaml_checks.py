"""The checks every YAML file of ours is read with, called directly: each refusal names the file,
the key's path and what was found; a typo gets the key it meant; a quoted number gets its hint; a
repeated key its two lines; bad bytes and bad syntax their place."""
import math

import numpy as np
import pytest

from calib.errors import CalibrationFileError, RigFileError
from calib.yaml_checks import (check_keys, closest, integer, mapping, number, numbers, optional_string,
                               parse_yaml_bytes, raising)

SRC = "rigs/lab.yaml"


def test_a_typo_is_refused_before_a_missing_key_and_gets_the_key_it_meant():
    with pytest.raises(RigFileError, match=r"^rigs/lab.yaml: sensors.K1.ir.fx: unknown key \(did you mean 'fx_px'\?\); "
                                           r"allowed keys in sensors.K1.ir: fx_px, fy_px, width$"):
        check_keys({"fx": 1, "fy_px": 2}, SRC, "sensors.K1.ir", ["fx_px", "fy_px", "width"])
    with pytest.raises(RigFileError, match=r"^rigs/lab.yaml: width: required key is missing from the top level "
                                           r"\(expected keys: fx_px, width\)$"):
        check_keys({"fx_px": 1}, SRC, "", ["fx_px", "width"])
    with pytest.raises(RigFileError, match=r"sensors.1: unknown key \(YAML read this key as a non-string; quote it\)"):
        check_keys({1: "K1"}, SRC, "sensors", ["K1"])
    check_keys({"fx_px": 1, "serial": "A"}, SRC, "", ["fx_px"], optional=["serial"])   # all known: no error


def test_closest_prefers_a_prefix_then_the_most_similar_and_else_nothing():
    assert closest("fx", ["fy_px", "fx_px"]) == "fx_px"
    assert closest("baseline", ["doff", "baseline_m"]) == "baseline_m"
    assert closest("refrence", ["name", "reference", "sensors"]) == "reference"
    assert closest("zzz", ["name", "reference"]) is None


@pytest.mark.parametrize("value, found", [
    (True, "found the boolean true$"),
    ("1.5", r"found the string '1.5' \(remove the quotes\)$"),
    ("1e-5", r"found the string '1e-5' \(YAML 1.1 reads an exponent without a decimal point, like 1e-5, as a "
             r"string: write 1.0e-5\)$"),
    ("fast", "found the string 'fast'$"),
    (None, "found null$"),
    ([1.0], "found a list of 1 item$"),
])
def test_a_number_that_is_not_one_says_what_was_found(value, found):
    with pytest.raises(RigFileError, match=r"^rigs/lab.yaml: depth.doff: expected a number, " + found):
        number(value, SRC, "depth.doff")


def test_numbers_are_floats_finite_and_counted_and_each_item_is_named():
    assert number(3, SRC, "k") == 3.0 and isinstance(number(np.int64(3), SRC, "k"), float)
    for inf in (math.inf, 10 ** 400):                 # 10**400 overflows a float
        with pytest.raises(RigFileError, match=r"^rigs/lab.yaml: k: expected a finite number, found"):
            number(inf, SRC, "k")
    assert numbers(np.array([1, 2, 3]), 3, SRC, "t") == [1.0, 2.0, 3.0]
    with pytest.raises(RigFileError, match=r"^rigs/lab.yaml: t: expected a list of 3 numbers, found a list of 2$"):
        numbers([1.0, 2.0], 3, SRC, "t")
    with pytest.raises(RigFileError, match=r"^rigs/lab.yaml: t\[1\]: expected a number, found the string 'y'$"):
        numbers([1.0, "y", 3.0], 3, SRC, "t")
    with pytest.raises(RigFileError, match=r"^rigs/lab.yaml: t: expected a list of 3 numbers, found the number 1.0$"):
        numbers(1.0, 3, SRC, "t")


def test_integers_mappings_and_strings_refuse_the_wrong_kind():
    assert integer(np.int32(640), SRC, "width") == 640
    with pytest.raises(RigFileError, match=r"^rigs/lab.yaml: width: expected an integer, found the number 640.0$"):
        integer(640.0, SRC, "width")
    with pytest.raises(RigFileError, match=r"width: expected an integer, found the boolean false$"):
        integer(False, SRC, "width")
    with pytest.raises(RigFileError, match=r"^rigs/lab.yaml: \(top level\): expected a mapping \(a rig\), "
                                           r"found a list of 2 items$"):
        mapping([1, 2], SRC, "", "a rig")
    assert optional_string(None, SRC, "serial") is None and optional_string("A00", SRC, "serial") == "A00"
    with pytest.raises(RigFileError, match=r"serial: expected a string or null, found the integer 12 \(quote"):
        optional_string(12, SRC, "serial")


def test_a_repeated_key_names_its_path_and_both_lines():
    text = b"sensors:\n  K1:\n    serial: A\n  K2:\n    serial: B\n  K1:\n    serial: C\n"
    with pytest.raises(RigFileError, match=r"^rigs/lab.yaml: sensors.K1: duplicate key: first at line 2, "
                                           r"again at line 6$"):
        parse_yaml_bytes(text, SRC)
    data, _ = parse_yaml_bytes(text.replace(b"  K1:\n    serial: C\n", b""), SRC)
    assert data == {"sensors": {"K1": {"serial": "A"}, "K2": {"serial": "B"}}}


def test_bad_bytes_and_bad_syntax_are_placed_and_raised_as_the_callers_type():
    with pytest.raises(CalibrationFileError, match=r"^cal.yaml: expected UTF-8 YAML text, found undecodable "
                                                   r"bytes at byte 6$"):
        parse_yaml_bytes(b"name: \xff\xfe", "cal.yaml", CalibrationFileError)
    with pytest.raises(CalibrationFileError, match=r"^cal.yaml: not valid YAML at line 2, column 5: mapping values "
                                                   r"are not allowed here$"):    # the second ':' of 'b: c: d'
        parse_yaml_bytes(b"a: 1\nb: c: d\n", "cal.yaml", CalibrationFileError)
    with pytest.raises(CalibrationFileError, match=r"a: duplicate key: first at line 1, again at line 2"):
        parse_yaml_bytes(b"a: 1\na: 2\n", "cal.yaml", CalibrationFileError)


def test_raising_turns_the_checks_errors_into_the_loaders_type_with_the_same_message():
    @raising(CalibrationFileError)
    def load(v):
        return number(v, "cal.yaml", "rms_px")

    with pytest.raises(CalibrationFileError, match=r"^cal.yaml: rms_px: expected a number, found null$") as e:
        load(None)
    assert isinstance(e.value.__cause__, RigFileError) and load(0.5) == 0.5


def test_safe_dump_writes_what_pyyaml_writes():
    """libyaml's emitter (``yaml_checks.safe_dump``) gives the capture index's text byte for byte
    as PyYAML's own: floats, nested flow lists, None, quoted strings, unicode."""
    import yaml
    from calib.yaml_checks import safe_dump
    doc = {"kinectnet_capture": 1, "rig": "rig.yaml", "source": "render",
           "scene": {"kind": "network", "pairs": [["K0", "K1"]]},
           "frames": [{"id": "00000", "sensor": "K0", "files": {"ir": "K0/00000_ir.png"}, "ir_projector": None,
                       "truth": {"T_world_ir": [[1.0, 0.0, 1e-17, -0.1234567890123], [0.5, 2.5e-05, -3.0, 7.0]],
                                 "corners": [[float(i) / 7, -float(i) * 1e6] for i in range(20)]},
                       "note": "yes", "µ": "1: x #", "empty": [], "flag": True}] * 3}
    opts = dict(sort_keys=False, default_flow_style=None, width=100)
    assert safe_dump(doc, **opts) == yaml.safe_dump(doc, **opts)
    assert yaml.safe_load(safe_dump(doc, **opts)) == doc
