"""The ring: six sensors 60° apart on a 3.2 m circle at the paper's mounting height, each level
and looking at the centre, neighbours 3.2 m apart, R0 on the −y side and the reference."""
import numpy as np
import pytest

from calib.transforms import rotation_angle_deg
from scenes.paper_rig import MOUNT_HEIGHT_M
from scenes.ring_rig import RING_RADIUS_M, T_world_ring_sensor, ring_rig


def test_each_sensor_stands_on_the_circle_and_looks_at_its_centre():
    for i in range(6):
        T = T_world_ring_sensor(i)
        a = np.radians(-90.0 + 60.0 * i)
        assert T[:3, 3] == pytest.approx([3.2 * np.cos(a), 3.2 * np.sin(a), MOUNT_HEIGHT_M], abs=1e-12)
        assert T[:3, 2] == pytest.approx([-np.cos(a), -np.sin(a), 0.0], abs=1e-12)   # optical axis inwards
        assert T[2, 1] == pytest.approx(-1.0, abs=1e-12)                            # image y is down
    assert T_world_ring_sensor(0)[:3, 3] == pytest.approx([0.0, -RING_RADIUS_M, MOUNT_HEIGHT_M], abs=1e-12)


def test_neighbours_are_a_radius_apart_and_turned_60_degrees():
    rig = ring_rig()
    assert rig.names == [f"R{i}" for i in range(6)] and rig.reference == "R0"
    assert rig.T_world_sensor("R0") == pytest.approx(T_world_ring_sensor(0), abs=1e-12)
    for i in range(6):
        a, b = f"R{i}", f"R{(i + 1) % 6}"
        T = rig.T_a_b(a, b)
        assert np.linalg.norm(T[:3, 3]) == pytest.approx(RING_RADIUS_M, abs=1e-9)   # a hexagon's side
        assert rotation_angle_deg(T[:3, :3], np.eye(3)) == pytest.approx(60.0, abs=1e-9)
    four = ring_rig(4, radius_m=2.0)
    assert len(four) == 4 and rotation_angle_deg(four.T_a_b("R0", "R1")[:3, :3], np.eye(3)) == pytest.approx(90.0)
