"""Scenes: objects by name (an unknown one refused, listing them), names unique, objects and lamps
added and taken away, and the calibration lamps where an operator sets them."""
import numpy as np
import pytest

from calib.errors import ModelError
from calib.transforms import R_from_euler_xyz_deg, make_T
from scenes.geometry import wall
from scenes.scene import Lamp, Scene, lamps_beside

A, B = wall([0, 0, 2], [0, 0, -1], 1, 1, name="a"), wall([0, 0, 3], [0, 0, -1], 1, 1, name="b")


def test_objects_by_name_added_and_taken_away():
    s = Scene((A,), (Lamp((0, 0, 0)),), ambient_nir=0.2)
    t = s.with_objects(B)
    assert [o.name for o in t.objects] == ["a", "b"] and t.object("b") is B and t.ambient_nir == 0.2
    assert [o.name for o in t.without("a").objects] == ["b"] and t.without("a").lamps == s.lamps
    assert t.with_lamps([]).lamps == () and len(t.objects) == 2
    with pytest.raises(ModelError, match=r"^scene has no object 'c'; it has \['a', 'b'\]$"):
        t.object("c")


def test_repeated_object_names_are_refused():
    with pytest.raises(ModelError, match=r"^scene object names must be unique, repeated: \['a'\]$"):
        Scene((A, B, A))
    with pytest.raises(ModelError, match=r"repeated: \['b'\]"):
        Scene((B,)).with_objects(B)


def test_the_lamps_stand_either_side_of_the_camera_a_little_above_and_behind_it():
    """In the camera's frame (x right, y down, z forward): (∓0.6, −0.25, −0.1) m."""
    T = make_T(R_from_euler_xyz_deg(0, 0, 90), [1.0, 2.0, 3.0])
    left, right = lamps_beside(T, spread_m=0.5, nir_intensity=2.0)
    R = T[:3, :3]
    assert left.position_m == pytest.approx(R @ [-0.5, -0.25, -0.1] + [1.0, 2.0, 3.0])
    assert right.position_m == pytest.approx(R @ [0.5, -0.25, -0.1] + [1.0, 2.0, 3.0])
    assert (left.name, right.name, left.nir_intensity) == ("lamp_left", "lamp_right", 2.0)
    assert np.linalg.norm(np.subtract(right.position_m, left.position_m)) == pytest.approx(1.0)
