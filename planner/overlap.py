"""Where the calibration board can stand for a pair of sensors: the one definition of "a pair
sees the board", used by the planner (:func:`board_positions`, the overlap graph it calibrates
along) and by the network capture (``kinectnet.pair_views``: the poses a board is rendered or
held at), so what the planner promises is what the calibration gets.

A sensor sees the board when the whole sheet is in its IR image (``BOARD_MARGIN_PX`` inside),
every corner of the sheet lies within ``BOARD_RANGE_M`` along its optical axis, and the sheet
faces it within ``BOARD_MAX_ANGLE_DEG`` (its normal against the ray to its centre); the sheet's
lower edge clears the floor by ``BOARD_MIN_LOW_EDGE_M``.
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from calib.camera import CameraModel
from calib.rig import Rig
from calib.transforms import invert_T, transform_points
from scenes.targets import PAPER_BOARD, Checkerboard

__all__ = ["BOARD_RANGE_M", "BOARD_MARGIN_PX", "BOARD_MAX_ANGLE_DEG", "BOARD_MIN_LOW_EDGE_M", "BOARD_HEIGHTS_M",
           "BOARD_GRID_M", "BOARD_MIN_POSITIONS", "SheetChecks", "sheet_failures", "sees_whole", "BoardPositions",
           "board_positions"]

#: The sheet's corners between these distances (m, z along the optical axis) from each camera:
#: beyond 3.5 m the 9 × 7 board's 36 mm squares are under 6 px in the IR image (f ≈ 580 px) and
#: its corners' depth σ (1.425e-3·z²) over 17 mm; nearer than 0.7 m its corners crowd the image
#: edge and the depth's near limit (≈ 0.5 m) is close. Real units keep depth on the whole board
#: interior from 0.6 to 3.3 m (docs/fidelity.md).
BOARD_RANGE_M = (0.7, 3.5)
#: Sheet corners this far inside the image (px).
BOARD_MARGIN_PX = 12.0
#: The sheet's normal within this angle of each camera's ray to its centre (degrees).
BOARD_MAX_ANGLE_DEG = 60.0
#: The sheet's lower edge at least this high above the floor (m).
BOARD_MIN_LOW_EDGE_M = 0.05
#: The planner's board positions: centres at these heights (m, a person holding it) on a grid
#: with this step (m); a pair is calibratable with at least ``BOARD_MIN_POSITIONS`` of them.
BOARD_HEIGHTS_M = (0.6, 0.9, 1.2, 1.5)
BOARD_GRID_M = 0.1
BOARD_MIN_POSITIONS = 3


class SheetChecks:
    """The checks of "a camera sees the whole sheet" for a set of cameras, made once (their
    inverse poses, the reasons' words) for callers that ask about many placements.

    Parameters
    ----------
    cameras : sequence of (str, CameraModel, (4, 4) float64)
        Each sensor's name, IR camera and world pose of that camera (``T_world_ir``).
    range_m, margin_px, max_angle_deg
        The limits (module docstring); defaults :data:`BOARD_RANGE_M`, :data:`BOARD_MARGIN_PX`,
        :data:`BOARD_MAX_ANGLE_DEG`.
    """

    def __init__(self, cameras: Sequence[tuple[str, CameraModel, np.ndarray]], range_m=BOARD_RANGE_M,
                 margin_px: float = BOARD_MARGIN_PX, max_angle_deg: float = BOARD_MAX_ANGLE_DEG):
        self.cameras = [(cam, np.asarray(T, dtype=np.float64), invert_T(T)) for _, cam, T in cameras]
        # each camera's z of a world point: the third row of its T_ir_world
        self._Rz = np.array([Ti[2, :3] for _, _, Ti in self.cameras]).reshape(-1, 3)
        self._tz = np.array([Ti[2, 3] for _, _, Ti in self.cameras])
        self.range_m = tuple(float(r) for r in range_m)
        self.margin_px = float(margin_px)
        self.cos_max = float(np.cos(np.radians(max_angle_deg)))
        #: the words of each failure code (0: none), in the order the checks run
        self.reasons = ["", "the sheet would touch the floor"]
        for name, _, _ in cameras:
            self.reasons += [f"nearer than {self.range_m[0]:g} m to {name}",
                             f"beyond {self.range_m[1]:g} m from {name}",
                             f"not whole in {name}'s image", f"more than {max_angle_deg:g}° oblique to {name}"]

    def codes(self, corners_world: np.ndarray, centres_world: np.ndarray, facing_world: np.ndarray) -> np.ndarray:
        """(M,) int: 0 where every camera sees the sheet whole, else the index in
        :attr:`reasons` of the first check failed (arguments as :func:`sheet_failures`')."""
        corners = np.asarray(corners_world, dtype=np.float64).reshape(-1, 4, 3)
        m, c = len(corners), len(self.cameras)
        # every camera's range check at once (one product: most placements a caller tries fail here)
        z = (corners.reshape(-1, 3) @ self._Rz.T + self._tz).reshape(m, 4, c)
        near = (z < self.range_m[0]).any(1)                                       # (M, C)
        far = (z > self.range_m[1]).any(1)
        code = np.where(corners[:, :, 2].min(1) < BOARD_MIN_LOW_EDGE_M, 1, 0)
        centres = facing = None
        for i, (cam, T_world_ir, T_ir_world) in enumerate(self.cameras):
            first = 2 + 4 * i
            code = np.where(code != 0, code, np.where(near[:, i], first, np.where(far[:, i], first + 1, 0)))
            todo = np.flatnonzero(code == 0)
            if not len(todo):
                break
            if centres is None:
                centres = np.asarray(centres_world, dtype=np.float64).reshape(-1, 3)
                facing = np.asarray(facing_world, dtype=np.float64).reshape(-1, 3)
            # the lens model is the costly part: projected only where nothing failed yet
            pc = transform_points(T_ir_world, corners[todo].reshape(-1, 3))
            with np.errstate(invalid="ignore"):
                inside = np.all(cam.contains(cam.project(pc), self.margin_px).reshape(-1, 4), axis=1)
            ray = T_world_ir[:3, 3] - centres[todo]
            ray /= np.linalg.norm(ray, axis=1, keepdims=True)
            facing_ok = np.einsum("ij,ij->i", facing[todo], ray) >= self.cos_max
            code[todo] = np.where(~inside, first + 2, np.where(~facing_ok, first + 3, 0))
        return code

    def failures(self, corners_world: np.ndarray, centres_world: np.ndarray, facing_world: np.ndarray) -> np.ndarray:
        """:meth:`codes` in words: (M,) object array of str, "" where seen whole."""
        return np.asarray(self.reasons, dtype=object)[self.codes(corners_world, centres_world, facing_world)]


def sheet_failures(cameras: Sequence[tuple[str, CameraModel, np.ndarray]], corners_world: np.ndarray,
                   centres_world: np.ndarray, facing_world: np.ndarray, range_m=BOARD_RANGE_M,
                   margin_px: float = BOARD_MARGIN_PX, max_angle_deg: float = BOARD_MAX_ANGLE_DEG) -> np.ndarray:
    """Why each of M board placements is not seen whole by every camera: the first check it fails.

    Parameters
    ----------
    cameras : sequence of (str, CameraModel, (4, 4) float64)
        Each sensor's name, IR camera and world pose of that camera (``T_world_ir``).
    corners_world : (M, 4, 3) float64
        The sheet's four corners (m, world frame).
    centres_world : (M, 3) float64
        The sheet's centre (m, world frame).
    facing_world : (M, 3) float64
        The sheet's unit normal on its printed side (toward the cameras).
    range_m, margin_px, max_angle_deg
        The limits (module docstring); defaults :data:`BOARD_RANGE_M`, :data:`BOARD_MARGIN_PX`,
        :data:`BOARD_MAX_ANGLE_DEG`.

    Returns
    -------
    (M,) object array of str
        "" where every camera sees the sheet whole; else the first failed check in words (the
        floor first, then per camera in order: too near, too far, not whole in the image, too
        oblique).
    """
    return SheetChecks(cameras, range_m, margin_px, max_angle_deg).failures(corners_world, centres_world, facing_world)


def sees_whole(rig: Rig, sensors: str | Sequence[str], board: Checkerboard, T_world_board: np.ndarray) -> bool:
    """Whether ``sensors`` (one name or several) all see the whole sheet of ``board`` at world
    pose ``T_world_board`` (4, 4) (the board frame's z points away from its printed side)."""
    sensors = [sensors] if isinstance(sensors, str) else list(sensors)
    T = np.asarray(T_world_board, dtype=np.float64)
    corners = transform_points(T, board.sheet_outline())[None]
    centre = transform_points(T, board.center_m)[None]
    cams = [(s, rig.kinect(s).ir, rig.T_world_sensor(s)) for s in sensors]
    return bool(sheet_failures(cams, corners, centre, -T[None, :3, 2])[0] == "")


@dataclass(frozen=True, eq=False)
class BoardPositions:
    """Where the calibration board can stand for a pair (empty bay).

    Attributes
    ----------
    a, b : str
    tried : int
        Board positions tried (grid × heights; facing both sensors).
    centres : ndarray (K, 3)
        World centres (m) of the positions where both see the whole sheet in range and not
        grazing.
    reasons : tuple of (str, int)
        For the positions that failed, the first failed check and how many failed on it,
        most frequent first.
    """

    a: str
    b: str
    tried: int
    centres: np.ndarray
    reasons: tuple

    @property
    def calibratable(self) -> bool:
        """True when the board fits in at least ``BOARD_MIN_POSITIONS`` positions for the pair."""
        return len(self.centres) >= BOARD_MIN_POSITIONS

    @property
    def why_not(self) -> str | None:
        """None when calibratable; else the reasons, in words."""
        if self.calibratable:
            return None
        if self.tried == 0:
            return (f"no board position faces both {self.a} and {self.b} within {BOARD_RANGE_M[1]:g} m of "
                    f"both (they look away from each other or stand too far apart)")
        top = ", ".join(f"{why} ({100.0 * n / self.tried:.0f} %)" for why, n in self.reasons[:3])
        return (f"the board fits at {len(self.centres)} of {self.tried} positions (need {BOARD_MIN_POSITIONS}); "
                f"the others fail: {top}")


def board_positions(rig: Rig, a: str, b: str, board: Checkerboard = PAPER_BOARD, range_m=BOARD_RANGE_M,
                    max_angle_deg: float = BOARD_MAX_ANGLE_DEG, margin_px: float = BOARD_MARGIN_PX,
                    heights_m=BOARD_HEIGHTS_M, grid_m: float = BOARD_GRID_M) -> BoardPositions:
    """Where the board (held upright, facing half-way between the two sensors) lets both
    sensors of pair (a, b) see the whole sheet within ``range_m``, with the sheet's normal within
    ``max_angle_deg`` of each camera's ray: a grid of centres (``grid_m`` apart, at
    ``heights_m``) over the floor both could reach; the checks are :func:`sheet_failures`'.

    Returns
    -------
    BoardPositions
        The centres that pass, and the first failed check of the others, counted.
    """
    Ta, Tb = rig.T_world_sensor(a), rig.T_world_sensor(b)
    pa, pb = Ta[:3, 3], Tb[:3, 3]
    far = range_m[1]
    lo = np.maximum(pa[:2], pb[:2]) - far
    hi = np.minimum(pa[:2], pb[:2]) + far
    if np.any(hi <= lo):
        return BoardPositions(a, b, 0, np.zeros((0, 3)), ())
    xs = np.arange(lo[0], hi[0] + 1e-9, grid_m)
    ys = np.arange(lo[1], hi[1] + 1e-9, grid_m)
    X, Y, Z = np.meshgrid(xs, ys, np.asarray(heights_m, dtype=np.float64), indexing="ij")
    c = np.stack([X.ravel(), Y.ravel(), Z.ravel()], 1)
    ua, ub = pa - c, pb - c
    da, db = np.linalg.norm(ua, axis=1), np.linalg.norm(ub, axis=1)
    # only centres within reach of both and in front of both
    fa = np.einsum("ij,j->i", -ua, Ta[:3, 2]) > 0
    fb = np.einsum("ij,j->i", -ub, Tb[:3, 2]) > 0
    keep = (da <= far + 0.3) & (db <= far + 0.3) & fa & fb
    c, ua, ub, da, db = c[keep], ua[keep], ub[keep], da[keep], db[keep]
    ua, ub = ua / da[:, None], ub / db[:, None]
    nrm = ua + ub
    nn = np.linalg.norm(nrm, axis=1)
    ok = nn > 1e-3
    c, nrm = c[ok], nrm[ok] / nn[ok, None]
    tried = len(c)
    if tried == 0:
        return BoardPositions(a, b, 0, np.zeros((0, 3)), ())
    # board frame: z away from the sensors, x horizontal, y = z × x (as kinectnet.pair_views draws it)
    zb = -nrm
    xb = np.cross(np.array([0.0, 0.0, -1.0]), zb)
    xn = np.linalg.norm(xb, axis=1)
    xb = np.where(xn[:, None] > 1e-6, xb / np.maximum(xn, 1e-12)[:, None], np.array([1.0, 0.0, 0.0]))
    yb = np.cross(zb, xb)
    outline = board.sheet_outline() - board.center_m                      # (4, 3), board frame
    corners = (c[:, None, :] + outline[None, :, 0:1] * xb[:, None, :] + outline[None, :, 1:2] * yb[:, None, :]
               + outline[None, :, 2:3] * zb[:, None, :])                  # (M, 4, 3)
    cams = [(s, rig.kinect(s).ir, T) for s, T in ((a, Ta), (b, Tb))]
    fail = sheet_failures(cams, corners, c, nrm, range_m, margin_px, max_angle_deg)
    good = fail == ""
    reasons = tuple(sorted(Counter(fail[~good]).items(), key=lambda kv: (-kv[1], kv[0])))
    return BoardPositions(a, b, tried, c[good], reasons)


