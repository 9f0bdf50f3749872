"""The checks every YAML file of ours is read with, called directly: each refusal names the file,
the key's path and what was found; a typo gets the key it meant; a quoted number gets its hint; a
repeated key its two lines; bad bytes and bad syntax their place."""
import math

import numpy as np
import pytest
import yaml

import calib.yaml_checks as yc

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


# --- documents written by this process, read back without parsing ------------------------------
_TRICKY = {
    "kinectnet_capture": 1, "none": None, "yes": True,
    "floats": [1.5, -0.0, 1e17, 1e-300, 0.1 + 0.2, float("inf"), -float("inf")],
    "strings": ["yes", "no", "on", "1e3", "0x10", "", " lead", "trail ", "two  spaces", "multi\nline\n", "tab\tx",
                "é ü", "#c", "a: b", "- x", "~", "null", "True", "12:30", "2026-12-24", "=", "'q'", '"dq"',
                "x" * 250 + " y" * 80],
    "nested": {"k": {"z": [[]], "e": {}, "frames": [{"id": "K0/00000", "view": 3, "T": [[1.0, 0.0], [0.0, 1.0]]}]}},
    "zeta": 1, "alpha": 2,      # not in sorted order: the order must come back as written
}


def _same(a, b) -> bool:
    """Equal with types and key order (NaN-free documents)."""
    if type(a) is not type(b):
        return False
    if isinstance(a, dict):
        return list(a) == list(b) and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return a == b and (not isinstance(a, float) or math.copysign(1, a) == math.copysign(1, b))


def test_a_document_this_process_wrote_is_read_back_as_parsing_its_text_gives_it(monkeypatch):
    text = yc.safe_dump_remembered(_TRICKY, sort_keys=False, default_flow_style=None, width=100)
    parsed = []
    monkeypatch.setattr(yc, "safe_load", lambda t: parsed.append(t) or yaml.load(t, Loader=yaml.SafeLoader))
    kept, _ = yc.parse_yaml_bytes(text.encode("utf-8"), "index.yaml")
    assert parsed == [] and _same(kept, _TRICKY)            # from the memo, as written
    yc.forget_written_documents()
    fresh, _ = yc.parse_yaml_bytes(text.encode("utf-8"), "index.yaml")
    assert len(parsed) == 1 and _same(fresh, kept)          # the text parses to the same document


def test_a_remembered_document_is_a_copy_each_time():
    text = yc.safe_dump_remembered({"frames": [{"view": 1}]}, sort_keys=False).encode("utf-8")
    first, _ = yc.parse_yaml_bytes(text, "index.yaml")
    first["frames"][0]["view"] = 99
    again, _ = yc.parse_yaml_bytes(text, "index.yaml")
    assert again == {"frames": [{"view": 1}]}


@pytest.mark.parametrize("doc, options", [({"b": 1, "a": 2}, {}),                     # sorted on the way out
                                          ({1: "an int key"}, {"sort_keys": False})])
def test_documents_whose_text_may_parse_otherwise_are_parsed(monkeypatch, doc, options):
    yc.forget_written_documents()
    text = yc.safe_dump_remembered(doc, **options)
    parsed = []
    real = yc.safe_load
    monkeypatch.setattr(yc, "safe_load", lambda t: parsed.append(t) or real(t))
    back, _ = yc.parse_yaml_bytes(text.encode("utf-8"), "x.yaml")
    assert len(parsed) == 1 and back == doc
