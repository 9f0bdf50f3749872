"""The board in the overlap of two sensors, seen by both with both projectors on (paper §3.2,
§4.3): poses a person would hold it at, and the two sensors' frames of it.
"""
from __future__ import annotations

import numpy as np

from calib.errors import ArgumentError, PlacementError
from calib.rig import Rig
from calib.transforms import R_from_euler_xyz_deg, make_T, transform_points
from planner.overlap import SheetChecks
from scenes.geometry import floor
from scenes.scene import Scene
from scenes.targets import PAPER_BOARD, Checkerboard
from sim.batch import FrameJob, render_frames
from sim.renderer import KinectFrame, KinectRenderer, RenderSettings


#: Draws :func:`pair_board_poses` checks at once: a pair that shares no overlap tries all of its
#: ``max_tries`` draws (the paper rig's overlap graph, at every demo's start: 1.08 s one draw at a time, 0.18 s so).
POSE_DRAW_CHUNK = 64


def pair_board_poses(rig: Rig, a: str, b: str, n: int, rng: np.random.Generator,
                     board: Checkerboard = PAPER_BOARD, tilt_deg: float = 20.0,
                     max_tries: int = 4000, chunk: int | None = None) -> list[np.ndarray]:
    """``n`` world poses of the board standing where both sensors see it whole, as the planner
    has it (:class:`planner.overlap.SheetChecks`: one definition, one range).

    The board's centre is drawn between the two sensors' lines of sight, facing the mean of
    their viewing directions, tilted up to ``tilt_deg``; the floor and the range limit the rest.
    ``chunk``: draws checked at once (default :data:`POSE_DRAW_CHUNK`; 1 checks each draw alone);
    the poses, and the state ``rng`` is left in, do not depend on it.

    Raises
    ------
    KinectnetError
        When the pair shares no place where a board fits (names the pair).
    """
    chunk = POSE_DRAW_CHUNK if chunk is None else int(chunk)
    if chunk < 1:
        raise ArgumentError(f"pair_board_poses: chunk must be at least 1 draw, found {chunk}")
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
    # A draw is six uniform variates in this order: distance, lateral offset, height offset, the
    # two tilts, the roll. They are drawn and checked POSE_DRAW_CHUNK at a time (the checks are
    # vectorised; one draw at a time spent a pair's time in their calls), and the generator is
    # left where drawing one at a time would leave it: the same poses, and the same draws for
    # whoever draws from ``rng`` next.
    lows = np.array([1.2, -0.4, -0.25, -tilt_deg, -tilt_deg, -10.0])
    highs = np.array([3.2, 0.4, 0.25, tilt_deg, tilt_deg, 10.0])
    out = []
    tried = 0
    while len(out) < n and tried < max_tries:
        k = min(chunk, max_tries - tried)
        state = rng.bit_generator.state
        u = rng.uniform(lows, highs, (k, 6))
        Ts = []
        # the tilts and roll of the chunk at once: each row's matrix is the one of its own
        for (d, lat, up), R_tilt in zip(u[:, :3], R_from_euler_xyz_deg(u[:, 3], u[:, 4], u[:, 5])):
            c = mid + view * d + lateral * lat + np.array([0, 0, up])
            R = facing @ R_tilt
            Ts.append(make_T(R, c - R @ board.center_m))
        T = np.stack(Ts)
        corners = np.stack([transform_points(t, outline) for t in T])
        centres = np.stack([transform_points(t, board.center_m) for t in T])
        # seen whole by both as the planner has it (planner.overlap), the floor included
        seen = np.flatnonzero(checks.codes(corners, centres, -T[:, :3, 2]) == 0)[:n - len(out)]
        out += [T[i] for i in seen]
        used = int(seen[-1]) + 1 if len(out) == n else k
        if used < k:      # the draws after the last pose kept were never made
            rng.bit_generator.state = state
            rng.uniform(lows, highs, (used, 6))
        tried += used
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
