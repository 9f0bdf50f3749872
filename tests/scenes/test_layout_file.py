"""Layout files: a layout round-trips and get_rig finds it, a bad one names the file and the key;
mounts and their poses; a rig built from mounts refuses no sensors and an unknown reference."""
import numpy as np
import pytest

from calib.errors import ModelError, RigFileError
from scenes.layout_file import (SensorMount, T_world_sensor_from_mount, is_layout_file, load_layout,
                                mount_from_T_world_sensor, mounts_from_rig, rig_from_mounts, save_layout)
from scenes.paper_rig import LAYOUT, paper_rig
from scenes.rigs import get_rig


def test_a_layout_file_round_trips_and_is_found_by_get_rig(tmp_path):
    rig = paper_rig()
    p = save_layout(tmp_path / "layout.yaml", rig)
    back = get_rig(p)
    assert back.names == rig.names and back.reference == rig.reference
    for n in rig.names:
        assert np.abs(back.T_world_sensor(n) - rig.T_world_sensor(n)).max() < 1e-9
    assert [m.yaw_deg for m in mounts_from_rig(back)] == pytest.approx([LAYOUT[n][1] for n in rig.names], abs=1e-9)


@pytest.mark.parametrize("text, match", [
    ("kinectnet_layout: 1\nsensors:\n  K0: {yaw_deg: 0.0}\n", r"sensors\.K0.*position_m"),
    ("kinectnet_layout: 1\nsensors:\n  K0: {position_m: [0.0, 1.0], yaw_deg: 0.0}\n",
     r"sensors\.K0\.position_m.*3 numbers"),
    ("kinectnet_layout: 1\nsensors:\n  K0: {position_m: [0.0, 1.0, 1.0], pitch_deg: 95.0}\n", r"pitch_deg.*89"),
    ("kinectnet_layout: 1\nreference: K7\nsensors:\n  K0: {position_m: [0.0, 1.0, 1.0]}\n", r"reference.*K7"),
    ("kinectnet_layout: 2\nsensors:\n  K0: {position_m: [0.0, 1.0, 1.0]}\n", r"schema version 1, found 2"),
    ("kinectnet_layout: 1\nsensors: {}\n", r"at least one sensor"),
])
def test_a_bad_layout_file_names_the_file_and_the_key(tmp_path, text, match):
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    with pytest.raises(RigFileError, match=match) as e:
        load_layout(p)
    assert "bad.yaml" in str(e.value)


@pytest.mark.parametrize("yaw, pitch, forward", [
    (0.0, 0.0, [0.0, 1.0, 0.0]),              # yaw 0 looks along +y
    (90.0, 0.0, [-1.0, 0.0, 0.0]),            # … turning from +y towards −x
    (180.0, 30.0, [0.0, -np.cos(np.radians(30)), 0.5]),
])
def test_a_mount_looks_where_its_yaw_and_pitch_say_and_round_trips(yaw, pitch, forward):
    T = T_world_sensor_from_mount([1.0, 2.0, 0.8], yaw, pitch)
    assert T[:3, 2] == pytest.approx(forward, abs=1e-12) and T[:3, 3] == pytest.approx([1.0, 2.0, 0.8])
    assert T[2, 1] < 0                         # image y (down) has world z's opposite sign: level, upright
    m = mount_from_T_world_sensor("K9", T)
    assert (m.name, m.yaw_deg, m.pitch_deg) == ("K9", pytest.approx(yaw), pytest.approx(pitch))


def test_looking_straight_up_and_mountless_rigs_and_unknown_references_are_refused():
    with pytest.raises(ModelError, match=r"pitch 89.5°: a Kinect looking \(nearly\) straight up or down has no "
                                         r"defined yaw; expected \|pitch\| < 89°"):
        T_world_sensor_from_mount([0, 0, 1], 0.0, 89.5)
    with pytest.raises(ModelError, match=r"layout 'hall': no sensors \(expected at least one mount\)"):
        rig_from_mounts([], name="hall")
    mounts = [SensorMount("A", (0.0, 0.0, 1.0)), SensorMount("B", (1.0, 0.0, 1.0), 90.0)]
    with pytest.raises(ModelError, match=r"layout 'hall': reference sensor 'C' is not one of \['A', 'B'\]"):
        rig_from_mounts(mounts, reference="C", name="hall")
    rig = rig_from_mounts(mounts, reference="B")
    assert rig.reference == "B" and rig.T_world_sensor("A") == pytest.approx(mounts[0].T_world_sensor, abs=1e-12)


def test_a_layout_file_is_told_from_a_rig_file_by_its_top_key(tmp_path):
    (tmp_path / "layout.yaml").write_text("# a layout\nkinectnet_layout: 1  # schema\nsensors: {}\n")
    (tmp_path / "rig.yaml").write_text("kinectnet_rig: 1\nsensors: {}\n")
    assert is_layout_file(tmp_path / "layout.yaml")
    assert not is_layout_file(tmp_path / "rig.yaml") and not is_layout_file(tmp_path / "none.yaml")
    assert not is_layout_file(tmp_path)


def test_a_written_layout_is_rounded_and_carries_what_it_was_searched_under(tmp_path):
    mounts = [SensorMount("K0", (1.23456789, -2.0000004, 0.9999996), 12.3456, -0.04),
              SensorMount("K1", (-0.0000001, -3.1, 1.0), 0.0)]
    p = save_layout(tmp_path / "l.yaml", mounts, "K0", "bay",
                    searched_under={"vehicle": "van.stl", "constraints": {"sensors": 2, "pitch_deg": [0.0, 0.0],
                                                                          "max_slots": None}})
    text = p.read_text()
    assert "  K0: {position_m: [1.235, -2.0, 1.0], yaw_deg: 12.3, pitch_deg: 0.0}\n" in text   # -0.0 written as 0.0
    assert "  K1: {position_m: [0.0, -3.1, 1.0], yaw_deg: 0.0, pitch_deg: 0.0}\n" in text
    assert 'searched_under:\n  vehicle: "van.stl"\n  constraints:\n    sensors: 2\n    pitch_deg: [0.0, 0.0]\n' \
           "    max_slots: null\n" in text
    rig = load_layout(p)
    assert rig.names == ["K0", "K1"] and rig.T_world_sensor("K0")[:3, 3] == pytest.approx([1.235, -2.0, 1.0])
    bad = tmp_path / "bad.yaml"
    bad.write_text(text.split("searched_under:")[0] + "searched_under: 3\n")
    with pytest.raises(RigFileError, match=r"bad\.yaml: searched_under: expected a mapping"):
        load_layout(bad)
