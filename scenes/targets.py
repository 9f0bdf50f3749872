"""Calibration targets: the paper's 9×7-square checkerboard on A3, and the 60×25 cm plane.

Board frame (OpenCV's object frame): origin at the first inner corner, x along the 9-square
side, y along the 7-square side, z into the board, so a board facing a camera squarely has the
camera's orientation. Inner corners are (i·s, j·s, 0), i = 0..7, j = 0..5, in OpenCV's row-major
order (x fastest) for a pattern size of (8, 6).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.corners import board_object_points
from calib.transforms import make_T
from scenes.errors import TargetError
from scenes.geometry import CheckerTexture, Rectangle, SceneObject
from scenes.materials import FOAM_BOARD, PAPER, TONER, Material

A3_MM = (420.0, 297.0)


@dataclass(frozen=True)
class Checkerboard:
    """A printed checkerboard.

    Parameters
    ----------
    squares : (int, int)
        Number of squares along x and y: (9, 7) for the paper's board.
    square_size_m : float
        Side of one square. 36 mm on A3: the pattern is 324 × 252 mm, leaving white margins of
        48 mm and 22.5 mm on the 420 × 297 mm sheet (a white border is what lets OpenCV find the
        outer corners).
    sheet_m : (float, float)
        Size of the paper sheet (x, y), centred on the pattern.
    """

    squares: tuple[int, int] = (9, 7)
    square_size_m: float = 0.036
    sheet_m: tuple[float, float] = (A3_MM[0] / 1000, A3_MM[1] / 1000)
    paper: Material = PAPER
    ink: Material = TONER

    def __post_init__(self):
        nx, ny = self.squares
        if nx < 3 or ny < 3:
            raise TargetError(f"a checkerboard needs at least 3×3 squares, found {self.squares}")
        if nx * self.square_size_m > self.sheet_m[0] or ny * self.square_size_m > self.sheet_m[1]:
            raise TargetError(f"{nx}×{ny} squares of {self.square_size_m * 1000:.1f} mm do not fit on a "
                              f"{self.sheet_m[0] * 1000:.0f}×{self.sheet_m[1] * 1000:.0f} mm sheet")

    @property
    def pattern_size(self) -> tuple[int, int]:
        """Inner corners (columns, rows) as OpenCV's ``patternSize``: (8, 6)."""
        return (self.squares[0] - 1, self.squares[1] - 1)

    @property
    def center_m(self) -> np.ndarray:
        """Centre of the printed pattern (and of the sheet) in the board frame."""
        nx, ny = self.pattern_size
        return np.array([(nx - 1) * self.square_size_m / 2, (ny - 1) * self.square_size_m / 2, 0.0])

    def corners(self) -> np.ndarray:
        """Inner corners (N, 3) in the board frame, OpenCV order (x fastest), metres."""
        return board_object_points(self.pattern_size, self.square_size_m)

    def sheet_outline(self) -> np.ndarray:
        """The sheet's 4 corners (4, 3) in the board frame."""
        c = self.center_m
        w, h = self.sheet_m
        return c + np.array([[-w / 2, -h / 2, 0], [w / 2, -h / 2, 0], [w / 2, h / 2, 0], [-w / 2, h / 2, 0]])

    def texture(self) -> CheckerTexture:
        """The print, in board coordinates."""
        return CheckerTexture(self.squares, self.square_size_m, (0.0, 0.0), self.ink, self.paper)

    def is_ink(self, points_board: np.ndarray) -> np.ndarray:
        """True where a board-frame point (N, 3) lies on a black square. The square at the
        origin's upper-left (x < 0, y < 0) is black, so all four corner squares are."""
        return self.texture().is_ink(points_board)

    def scene_object(self, T_world_board: np.ndarray, name: str = "board") -> SceneObject:
        """The sheet as a scene object (the object frame is the board frame)."""
        c = self.center_m
        # The rectangle is centred on its own origin, the pattern centre: the board origin sits
        # at −c in the rectangle's frame.
        T_board_rect = make_T(np.eye(3), c)
        tex = CheckerTexture(self.squares, self.square_size_m, (-c[0], -c[1]), self.ink, self.paper)
        return SceneObject(name, Rectangle(*self.sheet_m), self.paper, T_world_board @ T_board_rect, tex)


@dataclass(frozen=True)
class PlanarTarget:
    """The paper's 60 × 25 cm flat target (§4.2): width along x, height along y, centred on its
    origin, z into the target (same convention as the board)."""

    width_m: float = 0.60
    height_m: float = 0.25
    material: Material = FOAM_BOARD

    def outline(self) -> np.ndarray:
        """The target's 4 corners (4, 3) in its own frame, metres."""
        w, h = self.width_m / 2, self.height_m / 2
        return np.array([[-w, -h, 0], [w, -h, 0], [w, h, 0], [-w, h, 0]])

    def scene_object(self, T_world_target: np.ndarray, name: str = "planar_target") -> SceneObject:
        """The target as a scene object placed by ``T_world_target`` (4, 4)."""
        return SceneObject(name, Rectangle(self.width_m, self.height_m), self.material, T_world_target)


PAPER_BOARD = Checkerboard()
