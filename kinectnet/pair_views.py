"""The board in the overlap of two sensors, seen by both with both projectors on (paper §3.2,
§4.3): poses a person would hold it at, and the two sensors' frames of it.
"""
from __future__ import annotations

import numpy as np

from calib.errors import PlacementError
from calib.rig import Rig
from calib.transforms import R_from_euler_xyz_deg, make_T, transform_points
from planner.overlap import SheetChecks
from scenes.geometry import floor
from scenes.scene import Scene
from scenes.targets import PAPER_BOARD, Checkerboard
from sim.batch import FrameJob, render_frames
from sim.renderer import KinectFrame, KinectRenderer, RenderSettings


def pair_board_poses(rig: Rig, a: str, b: str, n: int, rng: np.random.Generator,
                     board: Checkerboard = PAPER_BOARD, tilt_deg: float = 20.0,
                     max_tries: int = 4000) -> list[np.ndarray]:
    """``n`` world poses of the board standing where both sensors see it whole, as the planner
    has it (:class:`planner.overlap.SheetChecks`: one definition, one range).

    The board's centre is drawn between the two sensors' lines of sight, facing the mean of
    their viewing directions, tilted up to ``tilt_deg``; the floor and the range limit the rest.

    Raises
    ------
    KinectnetError
        When the pair shares no place where a board fits (names the pair).
    """
    Ta, Tb = rig.T_world_sensor(a), rig.T_world_sensor(b)
    view = Ta[:3, 2] + Tb[:3, 2]
    if np.linalg.norm(view) < 1e-6:
        raise PlacementError(f"pair ({a}, {b}): the two sensors face each other head on; a board cannot face "
                             f"both of them")
    view /= np.linalg.norm(view)
    mid = (Ta[:3, 3] + Tb[:3, 3]) / 2
    # what every draw shares, made once (the draws themselves, and so the poses, are unchanged)
    lateral = np.cross([0.0, 0.0, 1.0], view)
    z = view
    x = np.cross([0.0, 0.0, -1.0], z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    facing = np.stack([x, y, z], 1)
    outline = board.sheet_outline()
    checks = SheetChecks([(s, rig.kinect(s).ir, rig.T_world_sensor(s)) for s in (a, b)])
    out = []
    for _ in range(max_tries):
        if len(out) == n:
            break
        d = rng.uniform(1.2, 3.2)
        c = mid + view * d + lateral * rng.uniform(-0.4, 0.4) + np.array([0, 0, rng.uniform(-0.25, 0.25)])
        R = facing @ R_from_euler_xyz_deg(*rng.uniform(-tilt_deg, tilt_deg, 2), rng.uniform(-10, 10))
        T = make_T(R, c - R @ board.center_m)
        corners = transform_points(T, outline)
        # seen whole by both as the planner has it (planner.overlap), the floor included
        if checks.codes(corners[None], transform_points(T, board.center_m)[None], -T[None, :3, 2])[0] == 0:
            out.append(T)
    if len(out) < n:
        raise PlacementError(f"pair ({a}, {b}): found {len(out)} of {n} board poses seen whole by both sensors "
                             f"within range after {max_tries} draws; the pair may share no overlap")
    return out


def render_pair(rig: Rig, a: str, b: str, T_world_board: np.ndarray, seed: int = 0,
                board: Checkerboard = PAPER_BOARD, settings: RenderSettings = RenderSettings(),
                renderers: dict | None = None) -> dict[str, KinectFrame]:
    """Both sensors' projector-on IR + raw depth of the board (and the floor), each with the
    other's projector on as well — external calibration never covers a projector."""
    renderers = renderers if renderers is not None else {}
    for s in (a, b):
        if s not in renderers:
            renderers[s] = KinectRenderer(rig.kinect(s), settings, name=s)
    scene = Scene((board.scene_object(T_world_board), floor()))
    jobs = [FrameJob(renderers[s], scene, rig.T_world_sensor(s), ("ir_projector", "depth"), seed * 2 + i,
                     (renderers[other].projector(rig.T_world_sensor(other)),))
            for i, (s, other) in enumerate(((a, b), (b, a)))]
    return dict(zip((a, b), render_frames(jobs)))
