"""planner.overlap: the one definition of "a pair sees the board" — each check on a placement built
to fail it, the planner's board positions and the network capture's board poses under the same
range (the calibration's, not the coverage's working range)."""
from __future__ import annotations

import numpy as np
import pytest

from calib.transforms import R_from_euler_xyz_deg, make_T, transform_points
from kinectnet.pair_views import pair_board_poses
from planner.analysis import WORKING_RANGE_M
from planner.overlap import BOARD_RANGE_M, board_positions, sees_whole, sheet_failures
from scenes.paper_rig import paper_rig
from scenes.targets import PAPER_BOARD


@pytest.fixture(scope="module")
def rig():
    return paper_rig()


def _square_on(rig, sensor: str, distance_m: float, sideways_m: float = 0.0, drop_m: float = 0.0,
               yaw_deg: float = 0.0) -> np.ndarray:
    """The board's world pose centred ``distance_m`` along ``sensor``'s optical axis (moved
    ``sideways_m`` along its x, ``drop_m`` down along its y), facing it, turned ``yaw_deg`` about
    the camera's y axis."""
    T = rig.T_world_sensor(sensor)
    R = T[:3, :3] @ R_from_euler_xyz_deg(0.0, yaw_deg, 0.0)
    c = T[:3, 3] + T[:3, :3] @ np.array([sideways_m, drop_m, distance_m])
    return make_T(R, c - R @ PAPER_BOARD.center_m)


def _why(rig, sensor: str, T: np.ndarray) -> str:
    corners = transform_points(T, PAPER_BOARD.sheet_outline())[None]
    centre = transform_points(T, PAPER_BOARD.center_m)[None]
    cams = [(sensor, rig.kinect(sensor).ir, rig.T_world_sensor(sensor))]
    return sheet_failures(cams, corners, centre, -T[None, :3, 2])[0]


@pytest.mark.parametrize("placement, why", [
    (dict(distance_m=2.0), ""),
    (dict(distance_m=3.3), ""),                                    # beyond the paper's 3 m, within the board's
    (dict(distance_m=3.7), "beyond 3.5 m from K1"),
    (dict(distance_m=0.5), "nearer than 0.7 m to K1"),
    (dict(distance_m=2.0, sideways_m=1.0), "not whole in K1's image"),
    (dict(distance_m=2.0, yaw_deg=65.0), "more than 60° oblique to K1"),
    (dict(distance_m=1.2, drop_m=0.9), "the sheet would touch the floor"),
])
def test_each_check_refuses_what_it_guards(rig, placement, why):
    assert _why(rig, "K1", _square_on(rig, "K1", **placement)) == why


def test_sees_whole_takes_one_sensor_or_several(rig):
    T = _square_on(rig, "K1", 2.0)
    assert sees_whole(rig, "K1", PAPER_BOARD, T)
    assert not sees_whole(rig, ["K1", "K3"], PAPER_BOARD, T)      # K3 stands on the other side


def test_the_planner_places_the_board_within_the_calibrations_range(rig):
    """The planner's board positions used the coverage's working range (0.8–3 m) while the network
    capture accepted boards to 3.5 m: a pair the calibration could calibrate could be refused by
    the planner. Now both take ``BOARD_RANGE_M``: positions beyond the working range's far limit
    are found, and the refusals name the board's range."""
    bp = board_positions(rig, "K0", "K1")
    T_inv = {s: np.linalg.inv(rig.T_world_sensor(s)) for s in ("K0", "K1")}
    far = [max(transform_points(T_inv[s], c[None])[0, 2] for s in ("K0", "K1")) for c in bp.centres]
    assert bp.calibratable and max(far) > WORKING_RANGE_M[1]
    assert any(f"beyond {BOARD_RANGE_M[1]:g} m" in why for why, _ in bp.reasons)
    assert not any(f"beyond {WORKING_RANGE_M[1]:g} m" in why for why, _ in bp.reasons)


def test_the_network_captures_board_poses_pass_the_planners_checks(rig):
    """The poses the network capture renders (or a technician is told to hold) are placements the
    planner counts: some lie beyond the working range's 3 m, which the planner used to refuse."""
    poses = pair_board_poses(rig, "K0", "K1", 6, np.random.default_rng(3))
    far = []
    for T in poses:
        assert sees_whole(rig, ("K0", "K1"), PAPER_BOARD, T)
        corners = transform_points(T, PAPER_BOARD.sheet_outline())
        far.append(max(transform_points(np.linalg.inv(rig.T_world_sensor(s)), corners)[:, 2].max()
                       for s in ("K0", "K1")))
    assert WORKING_RANGE_M[1] < max(far) <= BOARD_RANGE_M[1]
