"""The ring: six sensors 60° apart on a 3.2 m circle at the paper's mounting height, each level
and looking at the centre, neighbours 3.2 m apart, R0 on the −y side and the reference."""
import numpy as np
import pytest

from calib.transforms import rotation_angle_deg
from scenes.paper_rig import MOUNT_HEIGHT_M
from scenes.ring_rig import RING_RADIUS_M, RING_SPACING_M, T_world_ring_sensor, ring_radius_m, ring_rig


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


@pytest.mark.parametrize("n", [12, 24])
def test_larger_rings_keep_the_six_ring_spacing_and_overlap_only_neighbours(n):
    """ring_radius_m: neighbours 3.2 m apart (±0.5 mm of rounding) at every size, so R0 shares a
    board with R1 and R(n−1) and with no one else: the overlap graph stays one cycle of n."""
    from calib.errors import KinectnetError
    from kinectnet.pair_views import pair_board_poses
    assert ring_radius_m(6) == RING_RADIUS_M
    rig = ring_rig(n)
    assert len(rig) == n
    for i in range(n):
        gap_m = np.linalg.norm(rig.T_a_b(f"R{i}", f"R{(i + 1) % n}")[:3, 3])
        assert gap_m == pytest.approx(RING_SPACING_M, abs=5e-4)
    overlapping = []
    for k in range(1, n):
        try:
            pair_board_poses(rig, "R0", f"R{k}", 3, np.random.default_rng(0), max_tries=1500)
        except KinectnetError:
            continue
        overlapping.append(k)
    assert overlapping == [1, n - 1]


def test_ring_radius_rejects_a_ring_of_fewer_than_three_and_a_bad_spacing():
    from calib.errors import ModelError
    with pytest.raises(ModelError, match="n must be an integer ≥ 3"):
        ring_radius_m(2)
    with pytest.raises(ModelError, match="spacing_m must be positive"):
        ring_radius_m(6, spacing_m=0.0)
