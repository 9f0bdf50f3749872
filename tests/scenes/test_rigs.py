"""Rigs by name or file: the built-in ones by name, a rig file and a layout file by path, and an
unknown name refused, listing the built-in rigs."""
import pytest

from scenes.paper_rig import SENSOR_NAMES
from scenes.rigs import get_rig


def test_get_rig_by_name_and_unknown():
    assert get_rig("paper").names == list(SENSOR_NAMES)
    from calib.errors import RigFileError
    with pytest.raises(RigFileError, match="unknown rig 'nosuch'.*paper"):
        get_rig("nosuch")


def test_a_rig_file_by_its_path_and_a_missing_one_named(tmp_path):
    from calib.errors import RigFileError
    from calib.rig_yaml import save_rig
    ring = get_rig("ring")
    assert ring.names == [f"R{i}" for i in range(6)] and ring.reference == "R0"
    path = save_rig(ring, tmp_path / "mine.yaml")
    back = get_rig(str(path))
    assert back.names == ring.names and back.T_a_b("R0", "R3") == pytest.approx(ring.T_a_b("R0", "R3"), abs=1e-12)
    with pytest.raises(RigFileError, match=r"gone\.yaml: no such rig file"):
        get_rig(tmp_path / "gone.yaml")
