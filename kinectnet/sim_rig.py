"""A simulated rig behind the device interface, and the operator who works it.

``kinectnet capture --simulate`` and the end-to-end tests run the real capture code
(:mod:`kinectnet.rig_capture`) on devices that are simulated (:class:`hardware.sim_device.SimulatedDevice`)
or emulated at the USB level (the PyUSB driver talking to :mod:`hardware.usb_emulator`, which
streams the simulated devices' frames): the same captures, through more or less of the stack.

:class:`SimulatedOperator` does in the simulation what a person does at the rig: it covers a
projector and lights the lamps (on the simulated devices, whichever way the capture reaches them),
and moves the board to poses drawn by the same samplers the renders use (a sensor's views:
``kinectnet.scenarios.BoardScenario``; a pair's placements: ``kinectnet.pair_views.pair_board_poses``).
"""
from __future__ import annotations

import dataclasses

import numpy as np

from calib.rig import Rig
from kinectnet.rig_capture import Operator, depth_view_distance_m, planned_placement_prompt
from scenes.geometry import floor
from scenes.scene import Scene
from scenes.targets import PAPER_BOARD, Checkerboard

__all__ = ["simulated_rig", "emulated_rig", "SimulatedOperator", "WALL_FRAME_TIMEOUT_S"]

#: How long the driver waits for a frame of an emulated Kinect that streams a simulation on the
#: wall clock (:func:`emulated_rig`).
WALL_FRAME_TIMEOUT_S = 60.0
#: A simulated operator who retries a planned placement moves the board up to this much (m, per
#: axis) and turns it up to this much (degrees, yaw and tilt) off it.
RETRY_SHIFT_M = 0.05
RETRY_TURN_DEG = 5.0


def simulated_rig(rig: Rig, scene: Scene | None = None, seed: int = 0, renderers=None) -> dict:
    """One opened-on-use :class:`SimulatedDevice` per sensor, each lit by every other one's
    projector while that one runs (interference as on the real rig)."""
    from hardware.sim_device import simulated_rig_devices
    sims = simulated_rig_devices(rig, scene if scene is not None else Scene((floor(),), ()), seed,
                                 renderers=renderers)
    for name, d in sims.items():
        d.set_other_projectors([o for n, o in sims.items() if n != name])
    return sims


def emulated_rig(sims: dict, faults=None, clock: str = "demand") -> tuple[dict, object]:
    """The simulated devices behind emulated USB Kinects: returns (sensor → KinectUSB, the
    PyUSB backend).

    Parameters
    ----------
    sims : dict str → SimulatedDevice
    faults : dict str → hardware.usb_emulator.Faults, optional
    clock : ``"demand"`` or ``"wall"``
        ``demand``: each frame rendered when the driver's transfer reaches it (a capture through
        USB is then the capture through the simulated devices, bit for bit). ``wall``: the
        devices run on the wall clock — a microframe every 125 µs, a packet with no transfer
        queued lost — and render a frame when the driver waits for one (``paced_by``: a
        renderer cannot keep 30 frames a second, and a frame rendered before the board moved
        must not reach a read after), sent once (``repeat_frames=False``): the same frames in
        the same order as on demand, through the real-time path — what ``kinectnet capture
        --simulate --usb`` runs.
    """
    from hardware.pyusb_driver import KinectUSB
    from hardware.usb_emulator import EmulatedKinect, EmulatorBackend
    faults = faults or {}
    emulated = [EmulatedKinect(d, faults=faults.get(n), hub_port=i + 1, clock=clock, repeat_frames=clock != "wall")
                for i, (n, d) in enumerate(sims.items())]
    backend = EmulatorBackend(emulated)
    devices = {n: KinectUSB(d.serial, backend=backend, sensor=n) for n, d in sims.items()}
    if clock == "wall":
        for emu, d in zip(emulated, devices.values()):
            emu.paced_by = d.host_demand      # a frame rendered when the driver waits for one
            # a frame is rendered when asked for: seconds, with other sensors rendering beside
            # it on a loaded machine — not the 2 s a real Kinect's 30 frames/s allow
            d.frame_timeout_s = WALL_FRAME_TIMEOUT_S
    return devices, backend


class SimulatedOperator(Operator):
    """The operator of a simulated rig.

    Parameters
    ----------
    sims : dict str → SimulatedDevice
        The simulated devices (also when the capture reaches them through the USB emulator).
    rig : Rig
        The true rig (where the board can stand).
    seed : int
        Seeds the board poses.
    board : Checkerboard
    scan_scene : Scene, optional
        What the bay holds for the scan (a vehicle on the floor).
    """

    def __init__(self, sims: dict, rig: Rig, seed: int = 0, board: Checkerboard = PAPER_BOARD,
                 scan_scene: Scene | None = None):
        self.sims, self.rig, self.board, self.scan = sims, rig, board, scan_scene
        self.rng = np.random.default_rng(seed)
        self.messages: list[str] = []
        #: (pair, T_world_board) of every planned placement held (:meth:`place_board_at`), retries included
        self.held: list[tuple] = []

    def _set(self, scene: Scene) -> None:
        for d in self.sims.values():
            d.set_scene(scene)

    def tell(self, message):
        """Append ``message`` to ``self.messages``."""
        self.messages.append(message)

    def prepare_internal(self, sensor, device):
        """Cover ``sensor``'s projector and light its lamps."""
        self.sims[sensor].cover_projector(True)
        self.sims[sensor].set_lamps(True)

    def finish_internal(self, sensor, device):
        """Uncover ``sensor``'s projector and put its lamps out."""
        self.sims[sensor].cover_projector(False)
        self.sims[sensor].set_lamps(False)

    def place_board(self, sensors, view, wanted, attempt):
        """Put the board at a random pose (drawn from the seed) where every one of ``sensors`` sees it
        whole: one sensor's board scene, or a pair's board above the floor.

        Raises
        ------
        PlacementError
            When no such pose is found (for a pair: they share no overlap).
        """
        from kinectnet.scenarios import BoardScenario
        if len(sensors) == 1:
            v = BoardScenario(self.board).views(self.rig, sensors[0], 1, self.rng)[0]
            self._set(Scene(v.objects, ()))
        else:
            from kinectnet.pair_views import pair_board_poses
            T = pair_board_poses(self.rig, sensors[0], sensors[1], 1, self.rng, self.board)[0]
            self._set(Scene((self.board.scene_object(T), floor()), ()))

    def place_board_at(self, pair, placement, view, wanted, attempt):
        """Put the board at a planned placement (:class:`planner.placements.BoardPlacement`) as a
        person following the plan would: exactly there on the first try; on a retry (a sensor
        missed the board) a few cm and degrees off it (up to ``RETRY_SHIFT_M``, ``RETRY_TURN_DEG``,
        drawn from the seed), still where both see it whole. The prompt a console operator gets
        is kept in ``self.messages``.

        Raises
        ------
        PlacementError
            When the placement is not one both sensors see whole on this rig.
        """
        from calib.errors import PlacementError
        from planner.placements import BoardPlacement, placement_failures
        self.messages.append(planned_placement_prompt(pair, placement, view, wanted))
        p = placement
        why = placement_failures(self.rig, [p], self.board)[0]
        if why:
            raise PlacementError(f"pair ({pair[0]}, {pair[1]}), placement {view + 1}: {why}")
        if attempt:
            for _ in range(50):
                q = BoardPlacement(p.pair, tuple(np.asarray(p.centre_m) + self.rng.uniform(-1, 1, 3) * RETRY_SHIFT_M),
                                   p.yaw_deg + self.rng.uniform(-1, 1) * RETRY_TURN_DEG,
                                   p.tilt_deg + self.rng.uniform(-1, 1) * RETRY_TURN_DEG)
                if not placement_failures(self.rig, [q], self.board)[0]:
                    p = q
                    break
        T = p.T_world_board(self.board)
        self.held.append((tuple(pair), T))
        self._set(Scene((self.board.scene_object(T), floor()), ()))

    def place_board_for_depth(self, sensor, view, wanted, attempt):
        """Put the board in front of ``sensor`` at depth view ``view``'s distance (m,
        :func:`kinectnet.rig_capture.depth_view_distance_m`), tilted at most 30°, with the floor and the wall behind.

        Raises
        ------
        PlacementError
            When no such pose keeps the sheet above the floor.
        """
        from kinectnet.scenarios import BoardScenario
        ranges = dataclasses.replace(BoardScenario().ranges, distance_m=depth_view_distance_m(view, wanted),
                                     tilt_deg=30.0)
        v = BoardScenario(self.board, ranges=ranges).views(self.rig, sensor, 1, self.rng)[0]
        self._set(Scene(v.objects, ()))

    def clear_bay(self, what):
        """Show every sensor the scan scene (the vehicle), or the empty floor without one."""
        self._set(self.scan if self.scan is not None else Scene((floor(),), ()))
