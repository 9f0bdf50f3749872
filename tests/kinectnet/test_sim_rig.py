"""kinectnet.sim_rig: the simulated rig behind the device interface — each device lit by every
other one's projector, behind emulated USB Kinects on demand or on the wall clock — and the
operator who works it: a projector covered and lamps lit for a sensor's internal views, the board
placed where the capture asks, the bay cleared. No frame is rendered here (captures through the
simulated rig: tests/kinectnet/test_rig_capture.py and test_capture_floor.py)."""
import numpy as np
import pytest

from calib.rig import Rig
from calib.transforms import invert_T
from hardware.device import Device
from kinectnet.rig_capture import depth_view_distance_m
from kinectnet.sim_rig import WALL_FRAME_TIMEOUT_S, SimulatedOperator, emulated_rig, simulated_rig
from scenes.geometry import floor
from scenes.paper_rig import paper_rig
from scenes.scene import Scene

NAMES = ("K0", "K1", "K2")


def three_sensors() -> Rig:
    rig = paper_rig()
    return Rig(tuple(rig.sensor(n) for n in NAMES), "K1", rig.T_world_sensor("K1"), name="three")


@pytest.fixture(scope="module")
def renderers():
    """The three sensors' renderers, built once (each makes its reference image)."""
    return {n: d.renderer for n, d in simulated_rig(three_sensors()).items()}


def test_each_simulated_device_is_lit_by_every_other_ones_projector(renderers):
    sims = simulated_rig(three_sensors(), seed=2, renderers=renderers)
    assert list(sims) == list(NAMES) and all(sims[n].renderer is renderers[n] for n in NAMES)
    for n, d in sims.items():
        assert d._others == [sims[m] for m in NAMES if m != n], n          # the devices themselves
        assert [o.name for o in d.scene.objects] == ["floor"] and not d.projector_covered


def test_the_emulated_rig_on_the_wall_clock_is_paced_by_the_driver_and_waits_longer(renderers):
    sims = simulated_rig(three_sensors(), seed=2, renderers=renderers)
    for clock in ("demand", "wall"):
        devices, backend = emulated_rig(sims, clock=clock)
        cameras = [u.kinect for u in backend.devices if u.role == "camera"]
        assert list(devices) == list(NAMES)
        assert [(k.source, k.hub_port, k.clock) for k in cameras] == [(sims[n], i + 1, clock)
                                                                       for i, n in enumerate(NAMES)]
        assert [d.serial for d in devices.values()] == [sims[n].serial for n in NAMES]
        if clock == "wall":
            assert [d.frame_timeout_s for d in devices.values()] == [WALL_FRAME_TIMEOUT_S] * 3 == [60.0] * 3
            assert [k.paced_by for k in cameras] == [d.host_demand for d in devices.values()]
            assert not any(k.repeat_frames for k in cameras)
        else:
            assert [d.frame_timeout_s for d in devices.values()] == [Device.frame_timeout_s] * 3 == [2.0] * 3
            assert all(k.paced_by is None and k.repeat_frames for k in cameras)


def test_the_operator_covers_one_projector_places_the_board_as_asked_and_clears_the_bay(renderers):
    rig = three_sensors()
    sims = simulated_rig(rig, seed=2, renderers=renderers)
    scan = Scene((floor(name="bay floor"),), ())
    op = SimulatedOperator(sims, rig, seed=9, scan_scene=scan)
    op.prepare_internal("K0", None)
    assert [(sims[n].projector_covered, sims[n].lamps) for n in NAMES] == [(True, True), (False, None), (False, None)]
    op.finish_internal("K0", None)
    assert (sims["K0"].projector_covered, sims["K0"].lamps) == (False, False)

    def board_in(sensor):
        scene = sims["K0"].scene
        assert all(d.scene is scene for d in sims.values())                 # one bay: every sensor sees it
        board, = [o for o in scene.objects if o.name == "board"]
        return [o.name for o in scene.objects], (invert_T(rig.T_world_sensor(sensor)) @ board.T_world_obj)[:3, 3]
    op.place_board(["K0"], 0, 1, 0)                  # a sensor's view: board, floor, wall; 0.6–2.5 m (see below)
    names, centre = board_in("K0")
    assert names == ["board", "floor", "wall"] and 0.6 * np.cos(np.radians(36)) <= centre[2] <= 2.5
    op.place_board(["K1", "K0"], 0, 1, 0)                                   # a pair's placement
    assert board_in("K0")[0] == ["board", "floor"]
    # depth views, nearest first: the pattern's centre drawn at the view's distance along a ray at
    # most 36° off the optical axis (the image's corners: atan(400 px / 584 px) ≈ 34°), then slid
    # parallel to the image plane: its depth between lo·cos 36° and hi
    for view in range(4):
        op.place_board_for_depth("K0", view, 4, 0)
        lo, hi = depth_view_distance_m(view, 4)
        z = board_in("K0")[1][2]
        assert lo * np.cos(np.radians(36)) <= z <= hi, (view, z, lo, hi)
    op.clear_bay("the scan")
    assert all(d.scene is scan for d in sims.values())
    SimulatedOperator(sims, rig).clear_bay("the floor")
    assert all([o.name for o in d.scene.objects] == ["floor"] for d in sims.values())
    op.tell("move the board")
    assert op.messages == ["move the board"]
