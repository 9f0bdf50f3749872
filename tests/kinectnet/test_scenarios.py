"""kinectnet.scenarios: what each run puts in front of the sensors, and its list of renders."""
import numpy as np
import pytest

from calib.errors import KinectnetError, ModelError
from calib.rig import Rig, RigSensor
from calib.transforms import invert_T, look_at, transform_points
from kinectnet.scenarios import (STREAMS, WALL_DISTANCE_M, BoardScenario, FloorScenario, PlaneScenario,
                                 board_world_poses, frames_of_view, make_scenario, parse_streams, plan_shots)
from scenes.paper_rig import paper_kinect, paper_rig
from scenes.targets import PAPER_BOARD

RIG = paper_rig()


def test_parse_streams():
    assert parse_streams("rgb, ir_lamps") == ("ir_lamps", "rgb"), "put in the canonical order"
    assert parse_streams(["depth"]) == ("depth",)
    with pytest.raises(ModelError, match="'bogus'"):
        parse_streams("ir_lamps,bogus")
    with pytest.raises(ModelError, match="none"):
        parse_streams(" , ")


@pytest.mark.parametrize("streams, frames", [
    (STREAMS, [(("ir_lamps", "rgb"), True), (("ir_projector", "depth"), False)]),
    (("ir_projector", "depth", "rgb"), [(("ir_projector", "depth", "rgb"), True)]),
    (("ir_lamps", "ir_projector"), [(("ir_lamps",), True), (("ir_projector",), False)]),
    (("depth",), [(("depth",), False)]),
    (("rgb",), [(("rgb",), True)]),
])
def test_frames_of_view(streams, frames):
    assert frames_of_view(streams) == frames


def test_board_poses_are_held_above_the_floor_in_front_of_the_wall():
    poses = board_world_poses(RIG, "K3", 12, np.random.default_rng(1))
    T_ir_world = invert_T(RIG.T_world_sensor("K3"))
    for T in poses:
        sheet = transform_points(T, PAPER_BOARD.sheet_outline())
        assert sheet[:, 2].min() >= 0.05
        assert transform_points(T_ir_world, sheet)[:, 2].max() < WALL_DISTANCE_M - 0.5


def test_sensor_looking_down_finds_no_board_pose():
    low = look_at([0.0, 0.0, 0.3], [0.0, 1.0, -1.0])
    rig = Rig((RigSensor("S", paper_kinect("K1")),), "S", low)
    with pytest.raises(KinectnetError, match="sensor S: found only 0 of 2 .* height 0.30 m"):
        board_world_poses(rig, "S", 2, np.random.default_rng(0), max_rounds=2)


def test_plan_is_deterministic_and_per_sensor_stable():
    a = plan_shots(RIG, ["K1"], 2, 7, STREAMS, BoardScenario())
    b = plan_shots(RIG, ["K0", "K1"], 2, 7, STREAMS, BoardScenario())
    b_k1 = [s for s in b if s.sensor == "K1"]
    assert len(a) == 4 and len(b) == 8
    assert [s.seed for s in a] == [s.seed for s in b_k1], "adding a sensor changes no other sensor's frames"
    assert all(np.array_equal(x.T_world_board, y.T_world_board) for x, y in zip(a, b_k1))
    assert len({s.seed for s in b}) == len(b), "every frame has its own noise"
    # The two frames of a view show the same board pose, lamp-lit then projector-lit.
    assert np.array_equal(a[0].T_world_board, a[1].T_world_board) and a[0].view == a[1].view == 0
    assert a[0].scene.lamps and not a[1].scene.lamps
    c = plan_shots(RIG, ["K1"], 2, 8, STREAMS, BoardScenario())
    assert not np.array_equal(c[0].T_world_board, a[0].T_world_board), "another seed, other poses"


def test_plan_rejects_bad_input():
    with pytest.raises(ModelError, match="no sensor 'K9'"):
        plan_shots(RIG, ["K9"], 1, 0, STREAMS, BoardScenario())
    with pytest.raises(ModelError, match="positive integer"):
        plan_shots(RIG, ["K1"], 0, 0, STREAMS, BoardScenario())
    with pytest.raises(ModelError, match="unknown scene"):
        make_scenario("forest")
    with pytest.raises(ModelError, match="positive"):
        PlaneScenario(-1.0)


def test_plane_and_floor_scenes():
    T = RIG.T_world_sensor("K4")
    (shot,) = plan_shots(RIG, ["K4"], 1, 0, ("depth",), PlaneScenario(2.0))
    (plane,) = shot.scene.objects
    # The plane is square to the optical axis, 2 m along it.
    np.testing.assert_allclose(plane.T_world_obj[:3, 3], T[:3, 3] + 2.0 * T[:3, 2], atol=1e-12)
    np.testing.assert_allclose(plane.T_world_obj[:3, 2], -T[:3, 2], atol=1e-12)
    assert shot.board is None and not shot.scene.lamps
    (shot,) = plan_shots(RIG, ["K4"], 1, 0, ("rgb",), FloorScenario())
    assert [o.name for o in shot.scene.objects] == ["floor"] and shot.scene.lamps
