"""calib.tables: the one table and number format of the reports (calibrate internal, demo, the
planner, fuse, fidelity)."""
import math

from calib.tables import MISSING, Table, num


def test_num_writes_what_could_not_be_measured_and_no_negative_zero():
    assert num(None) == MISSING and num(math.nan, 3) == MISSING and num(math.inf) == MISSING
    assert num(-0.00004, 3) == "0.000" and num(-0.00004, 3, sign=True) == "+0.000"
    assert num(1.25, 1) == "1.2" and num(-1.26, 1) == "-1.3" and num(0.5, 2, sign=True) == "+0.50"
    assert num(3, 0) == "3"


def test_text_aligns_numbers_right_and_names_left():
    t = Table("Table 1", ["sensor", "f_x", "verdict"], [["K0", "590.12", "ok"], ["K10 truth", "-5.1 (+0.30)", "OVER"],
                                                        ["K2", MISSING, "ok"]], note="px")
    lines = t.text(rule=True)
    assert lines[0] == "Table 1" and lines[-1] == "(px)"
    assert lines[1] == "sensor              f_x  verdict"
    assert set(lines[2].replace(" ", "")) == {"-"}
    assert lines[3] == "K0               590.12  ok"
    assert lines[4] == "K10 truth  -5.1 (+0.30)  OVER"
    assert lines[5].startswith("K2") and lines[5].endswith(f"{MISSING}  ok")
    assert len(Table("", ["a"], [["1"]]).text()) == 2          # no title line, no rule


def test_markdown_marks_number_columns_and_escapes_bars():
    md = Table("Title", ["pair", "overlap", "why"], [["(K0, K1)", "1.20 m", "no: a|b"]], note="n").markdown()
    assert md[:2] == ["**Title**", ""]
    assert md[2] == "| pair | overlap | why |" and md[3] == "|---|---:|---|"
    assert md[4] == "| (K0, K1) | 1.20 m | no: a\\|b |"
    assert md[-1] == "_n_"
