"""What a run puts in front of each sensor, and the list of renders that run makes.

A *scenario* says what one sensor sees in each *view* (a board held somewhere in front of it, a
flat wall, the bare floor). A view is rendered as one or two *frames* (``Shot``), because a
Kinect cannot light its IR image with the projector and with lamps at once:

* the lamp-lit frame: the projector blocked, lamps lit beside the sensor — the IR image for
  intrinsic calibration (paper §3.1.1, Fig. 1c), and the colour image, which the lamps light too;
* the projector frame: the projector on, lamps off (incandescent lamps are bright in the near-IR
  and would wash out the dot pattern) — the IR dot image and the raw depth made from it.

If no lamp-lit IR image is asked for, colour comes with the projector frame and the lamps are
lit for it. Every frame gets its own seed, derived from the run's seed, the sensor's index in the
rig, the view and the frame, so one sensor's frames do not change when others are added.

Board scenes are the board, the floor and a wall behind, square to the sensor's optical axis at
``wall_distance_m`` (3.5 m by default: inside the Kinect's 4 m working range, so depth frames
have a background, and beyond the farthest board pose, 2.5 m).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Iterable, Protocol

import numpy as np

from calib.errors import ModelError, PlacementError
from calib.rig import Rig
from calib.transforms import invert_T, transform_points
from scenes.board_poses import PoseRanges, sample_board_poses
from scenes.geometry import SceneObject, floor, wall
from scenes.materials import MATTE_WHITE
from scenes.scene import Scene, lamps_beside
from scenes.targets import PAPER_BOARD, Checkerboard
from sim.seeds import derive_seed

if TYPE_CHECKING:  # the renderer is imported when first needed: planning a run does not need it
    from sim.renderer import KinectFrame, KinectRenderer, RenderSettings

__all__ = [
    "STREAMS", "WALL_DISTANCE_M", "FLOOR_CLEARANCE_M", "parse_streams", "frames_of_view",
    "board_world_poses", "board_scene_objects", "plane_scene_objects", "wall_facing", "View", "Shot",
    "Scenario", "SCENARIOS", "BoardScenario", "PlaneScenario", "FloorScenario", "make_scenario",
    "plan_shots", "ShotRenderer",
]

#: Stream names a run can ask for (those of ``KinectRenderer.render``).
STREAMS = ("ir_lamps", "ir_projector", "depth", "rgb")
WALL_DISTANCE_M = 3.5
#: A held board's lowest point stays this far above the floor (a person does not push it in).
FLOOR_CLEARANCE_M = 0.05


def parse_streams(text: str | Iterable[str]) -> tuple[str, ...]:
    """Streams from ``"ir_lamps,depth"`` (or a sequence), in :data:`STREAMS` order.

    Raises
    ------
    ModelError
        For an unknown or empty list, naming the unknown names.
    """
    names = [s.strip() for s in (text.split(",") if isinstance(text, str) else text)]
    names = [s for s in names if s]
    unknown = [s for s in names if s not in STREAMS]
    if unknown or not names:
        raise ModelError(f"streams: expected a comma-separated list of {', '.join(STREAMS)}, found "
                         f"{'unknown ' + ', '.join(repr(s) for s in unknown) if unknown else 'none'}")
    return tuple(s for s in STREAMS if s in names)


def frames_of_view(streams: Iterable[str]) -> list[tuple[tuple[str, ...], bool]]:
    """The frames one view is rendered as: a list of (streams of the frame, lamps lit).

    See the module docstring: lamp-lit IR (+ colour) in one frame, projector IR + depth in
    another.
    """
    s = set(streams)
    out = []
    if "ir_lamps" in s:
        out.append((("ir_lamps",) + (("rgb",) if "rgb" in s else ()), True))
    projector = tuple(x for x in ("ir_projector", "depth") if x in s)
    colour_here = "rgb" in s and "ir_lamps" not in s
    if projector:
        out.append((projector + (("rgb",) if colour_here else ()), colour_here))
    elif colour_here:
        out.append((("rgb",), True))
    return out


# --- scenes -----------------------------------------------------------------------------------
def board_world_poses(rig: Rig, sensor: str, n: int, rng: np.random.Generator,
                      board: Checkerboard = PAPER_BOARD, ranges: PoseRanges = PoseRanges(),
                      floor_clearance_m: float = FLOOR_CLEARANCE_M, max_rounds: int = 20) -> list[np.ndarray]:
    """``n`` world poses ``T_world_board`` of a board held in front of one sensor.

    Poses come from :func:`scenes.board_poses.sample_board_poses` in the sensor's IR frame
    (whole sheet inside both images), turned into the world with the rig's ``T_world_sensor``;
    poses whose sheet would dip below ``floor_clearance_m`` above the floor are drawn again.

    Raises
    ------
    KinectnetError
        If ``max_rounds`` rounds of draws give fewer than ``n`` poses above the floor (a sensor
        mounted too low or looking down), or no pose fits the images at all.
    """
    k = rig.kinect(sensor)
    T_world_ir = rig.T_world_sensor(sensor)
    outline = board.sheet_outline()
    poses: list[np.ndarray] = []
    for _ in range(max_rounds):
        for T_ir_board in sample_board_poses(max(n - len(poses), 1), board, k.ir, rng, k.T_ir_rgb, k.rgb, ranges):
            T = T_world_ir @ T_ir_board
            if transform_points(T, outline)[:, 2].min() >= floor_clearance_m and len(poses) < n:
                poses.append(T)
        if len(poses) >= n:
            return poses
    raise PlacementError(f"sensor {sensor}: found only {len(poses)} of {n} board poses whose sheet stays "
                         f"{floor_clearance_m} m above the floor after {max_rounds} rounds of draws; "
                         f"the sensor is at height {T_world_ir[2, 3]:.2f} m — is it mounted too low or "
                         f"looking down?")


def wall_facing(T_world_ir: np.ndarray, distance_m: float, material=None, name: str = "wall") -> SceneObject:
    """A wall square to the sensor's optical axis, ``distance_m`` along it, large enough to fill
    the view."""
    axis = T_world_ir[:3, 2]
    # 4·d on a side covers ±63° around the axis, beyond any Kinect lens.
    size = 4.0 * distance_m + 1.0
    return wall(T_world_ir[:3, 3] + distance_m * axis, -axis, size, size, material=material, name=name)


def board_scene_objects(T_world_ir: np.ndarray, T_world_board: np.ndarray, board: Checkerboard = PAPER_BOARD,
                        wall_distance_m: float = WALL_DISTANCE_M) -> tuple[SceneObject, ...]:
    """The board, the floor and a wall ``wall_distance_m`` along the sensor's optical axis,
    square to it."""
    return (board.scene_object(T_world_board), floor(), wall_facing(T_world_ir, wall_distance_m))


def plane_scene_objects(T_world_ir: np.ndarray, distance_m: float) -> tuple[SceneObject, ...]:
    """A matte white wall square to the optical axis at z = ``distance_m`` (for depth checks)."""
    if not distance_m > 0:
        raise ModelError(f"plane distance must be positive metres, found {distance_m}")
    return (wall_facing(T_world_ir, distance_m, MATTE_WHITE, "plane"),)


@dataclass(frozen=True, eq=False)
class View:
    """What one sensor has in front of it in one view (lamps are added per frame)."""

    objects: tuple[SceneObject, ...]
    board: Checkerboard | None = None
    T_world_board: np.ndarray | None = None


class Scenario(Protocol):
    name: str

    def views(self, rig: Rig, sensor: str, n: int, rng: np.random.Generator) -> list[View]:
        """``n`` views of what ``sensor`` of ``rig`` has in front of it, random draws from ``rng``."""

    def describe(self) -> dict:
        """The scene's kind and settings as a JSON-safe dict (written into the capture folder)."""


@dataclass(frozen=True)
class BoardScenario:
    """A board held in front of each sensor in each view, the floor and a wall behind."""

    board: Checkerboard = PAPER_BOARD
    wall_distance_m: float = WALL_DISTANCE_M
    ranges: PoseRanges = PoseRanges()
    name: str = "board"

    def views(self, rig, sensor, n, rng):
        """``n`` views of ``sensor`` of ``rig``: the board at a random pose drawn with ``rng`` (within
        ``ranges``), the floor and the wall.

        Raises
        ------
        PlacementError
            When too few board poses keep the sheet above the floor (a sensor mounted too low or looking down).
        ModelError
            An unknown sensor.
        """
        T_world_ir = rig.T_world_sensor(sensor)
        return [View(board_scene_objects(T_world_ir, T, self.board, self.wall_distance_m), self.board, T)
                for T in board_world_poses(rig, sensor, n, rng, self.board, self.ranges)]

    def describe(self) -> dict:
        """The scene's settings (board, wall and pose ranges, metres and degrees) as a JSON-safe dict."""
        return {"kind": self.name, "board_squares": list(self.board.squares),
                "board_square_size_m": self.board.square_size_m, "wall_distance_m": self.wall_distance_m,
                "board_distance_m": list(self.ranges.distance_m), "board_tilt_deg": self.ranges.tilt_deg}


@dataclass(frozen=True)
class PlaneScenario:
    """A flat matte white wall square to each sensor's optical axis at ``distance_m``."""

    distance_m: float = 1.5
    name: str = "plane"

    def __post_init__(self):
        if not self.distance_m > 0:
            raise ModelError(f"plane distance must be positive metres, found {self.distance_m}")

    def views(self, rig, sensor, n, rng):
        """``n`` identical views of ``sensor`` of ``rig``: the plane at ``distance_m`` (``rng`` is unused).

        Raises
        ------
        ModelError
            An unknown sensor.
        """
        return [View(plane_scene_objects(rig.T_world_sensor(sensor), self.distance_m))] * n

    def describe(self) -> dict:
        """The scene's settings (kind, ``distance_m``) as a JSON-safe dict."""
        return {"kind": self.name, "distance_m": self.distance_m}


@dataclass(frozen=True)
class FloorScenario:
    """Nothing but the floor: checks a sensor's mounting (height, tilt) sees the ground."""

    name: str = "floor"

    def views(self, rig, sensor, n, rng):
        """``n`` identical views of the floor alone (the rig, sensor and ``rng`` are unused)."""
        return [View((floor(),))] * n

    def describe(self) -> dict:
        """The scene's settings (its kind) as a JSON-safe dict."""
        return {"kind": self.name}


SCENARIOS = ("board", "plane", "floor")


def make_scenario(name: str, distance_m: float = 1.5) -> Scenario:
    """The scenario called ``name`` (one of :data:`SCENARIOS`)."""
    if name == "board":
        return BoardScenario()
    if name == "plane":
        return PlaneScenario(distance_m)
    if name == "floor":
        return FloorScenario()
    raise ModelError(f"unknown scene {name!r}; expected one of {list(SCENARIOS)}")


# --- the renders of a run ----------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Shot:
    """One render: one sensor, one view, one frame of it.

    Attributes
    ----------
    sensor : str
    view : int
        Index of the view within the sensor's views.
    streams : tuple of str
    lamps : bool
    seed : int
        Seeds the frame's noise.
    scene : Scene
    T_world_ir : (4, 4)
    board, T_world_board
        The board in the scene and its pose, or None.
    """

    sensor: str
    view: int
    streams: tuple[str, ...]
    lamps: bool
    seed: int
    scene: Scene
    T_world_ir: np.ndarray
    board: Checkerboard | None = None
    T_world_board: np.ndarray | None = None

    @property
    def T_ir_board(self) -> np.ndarray | None:
        """The board's pose (4, 4) in the IR camera's frame; None without a board."""
        return None if self.T_world_board is None else invert_T(self.T_world_ir) @ self.T_world_board


def plan_shots(rig: Rig, sensors: Iterable[str], n_views: int, seed: int, streams: Iterable[str],
               scenario: Scenario) -> list[Shot]:
    """Every render of a run, in order (sensor by sensor, view by view).

    Sampling the board poses happens here, before anything is rendered, so a run that cannot
    be made fails before it writes anything.

    Raises
    ------
    ModelError
        For an unknown sensor or stream, or ``n_views`` < 1.
    KinectnetError
        If the scenario cannot place its views (no board pose fits).
    """
    streams = parse_streams(streams)
    if int(n_views) != n_views or n_views < 1:
        raise ModelError(f"number of views must be a positive integer, found {n_views!r}")
    shots = []
    for sensor in sensors:
        rig.sensor(sensor)  # names an unknown sensor
        si = rig.names.index(sensor)
        T_world_ir = rig.T_world_sensor(sensor)
        rng = np.random.default_rng([int(seed), si])
        for v, view in enumerate(scenario.views(rig, sensor, int(n_views), rng)):
            for k, (frame_streams, lamps) in enumerate(frames_of_view(streams)):
                scene = Scene(view.objects, lamps_beside(T_world_ir) if lamps else ())
                shots.append(Shot(sensor, v, frame_streams, lamps, derive_seed(seed, si, v, k), scene,
                                  T_world_ir, view.board, view.T_world_board))
    return shots


@dataclass
class ShotRenderer:
    """Renders shots with one :class:`sim.renderer.KinectRenderer` per sensor, timing each.

    Attributes
    ----------
    reference_s : dict of str → float
        Per sensor, the one-off time to render the depth chip's reference image (made before
        the sensor's first depth frame, and not counted in that frame's time).
    """

    rig: Rig
    settings: RenderSettings | None = None
    reference_s: dict = field(default_factory=dict)
    _renderers: dict = field(default_factory=dict, repr=False)

    def renderer(self, sensor: str) -> KinectRenderer:
        """The sensor's renderer, made on first use."""
        from sim.renderer import KinectRenderer, RenderSettings
        r = self._renderers.get(sensor)
        if r is None:
            r = KinectRenderer(self.rig.kinect(sensor), self.settings or RenderSettings(), name=sensor)
            self._renderers[sensor] = r
        return r

    def render(self, shot: Shot) -> tuple[KinectFrame, float]:
        """(frame, render wall time in seconds) of one shot.

        Raises
        ------
        NothingInViewError
            If the sensor sees nothing of the shot's scene.
        """
        r = self.renderer(shot.sensor)
        if "depth" in shot.streams and shot.sensor not in self.reference_s:
            t0 = time.perf_counter()
            r.matcher  # noqa: B018 — built on first use; time it apart from the frame
            self.reference_s[shot.sensor] = time.perf_counter() - t0
        t0 = time.perf_counter()
        frame = r.render(shot.scene, shot.T_world_ir, shot.streams, seed=shot.seed)
        return frame, time.perf_counter() - t0
