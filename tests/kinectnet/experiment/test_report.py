"""kinectnet.experiment.report: the paper's figures it reports beside ours enter once, as typed
from the paper, and are checked here against the paper's own table."""
import math
import re
from pathlib import Path

import pytest

from kinectnet.experiment.report import DIMENSIONS, PAPER_TABLE3
from scenes.vehicles import CAR, VAN, vehicle_truth

PAPER_TEXT = Path(__file__).resolve().parents[4] / "shared" / "paper" / "000_8a6aaadd82fd54c1.txt"


def test_paper_table3_agrees_with_its_own_arithmetic_and_our_vehicles():
    """The paper's error column is |model − actual| / actual, truncated to 0.01 % (71/3030 =
    2.343 % is printed 2.34, 91/4300 = 2.116 % is printed 2.11): each typed row must satisfy it,
    and its actual sizes are the vehicles the simulator builds."""
    for vehicle, spec in (("car", CAR), ("van", VAN)):
        truth = vehicle_truth(spec)
        for d in DIMENSIONS:
            actual, model, err = PAPER_TABLE3[vehicle][d]
            assert math.floor(10000 * abs(model - actual) / actual) / 100 == err, (vehicle, d)
            assert actual == pytest.approx(getattr(truth, f"{d}_mm"), abs=0.5), (vehicle, d)


@pytest.mark.skipif(not PAPER_TEXT.is_file(), reason="the paper's text (../shared/paper) is not beside this checkout")
def test_paper_table3_is_the_papers_table():
    text = PAPER_TEXT.read_text(encoding="utf-8")
    block = text[text.index("TABLE 3"):text.index("5. Conclusion")]
    rows = {}
    vehicle = None
    for line in block.splitlines():
        cells = [c.strip() for c in line.split("\t") if c.strip()]
        if cells and cells[0] in ("Car", "Van"):
            vehicle = cells[0].lower()
            cells = cells[1:]
        if vehicle and cells and re.match(r"(Actual|Model|Error)", cells[0]):
            rows[(vehicle, cells[0].split()[0])] = [float(c) for c in cells[1:4]]
    assert len(rows) == 6, rows
    for vehicle in ("car", "van"):
        for k, d in enumerate(DIMENSIONS):
            assert PAPER_TABLE3[vehicle][d] == (rows[(vehicle, "Actual")][k], rows[(vehicle, "Model")][k],
                                                 rows[(vehicle, "Error")][k]), (vehicle, d)
