"""External calibration of a Kinect network from board placements (paper §3.2, §4.3), by the
paper's best-fit-plane method and by this project's bundle adjustment, side by side.

Input: for each board *placement* (the board stood still), the images of every sensor that saw
it — the projector-on IR image and the raw depth taken with it (the paper's method), and the
colour image (the exact method; the projectors' dots are invisible to it, and a Kinect streams
colour and depth together, so nothing is covered and nothing moves).

* **Pairs.** Every pair of sensors that saw placements together is calibrated alone: by the
  paper's method on each placement (:mod:`calib.external_plane`: normals only, Eqs. 11–15, and
  the full-frame completion of Fig. 4b), combined over the placements by a rotation mean and
  median translation; and by the bundle adjustment of the pair's corners
  (:func:`calib.board_network.solve_board_network` with two sensors), with its covariance.
* **Chain.** The pair poses composed outward from the reference along the breadth-first tree
  of the overlap graph (the paper's chain on its rig), uncertainty propagated.
* **Joint.** One bundle adjustment over every placement of every sensor: extra pairs are used,
  loops close.
* **Loops.** Each independent cycle of the overlap graph composed from the pair poses.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from calib.board_network import (BoardObservation, NetworkGraphError, NetworkSolution, check_connected, mean_pose,
                                 overlap_edges,
                                 solve_board_network)
from calib.corners import board_object_points, canonical_order, find_boards_corners
from calib.errors import BoardNotFoundError, ImageInputError
from calib.external_plane import (board_points_3d, odr_plane, plane_frame_paper, relative_pose_paper_frame,
                                  relative_pose_paper_normals)
from calib.kinect import KinectModel
from calib.parallel import ordered_map
from calib.progress import ProgressCallback, notify
from calib.pose_chain import (LoopResidual, PairPose, chain_poses, compose_path, fundamental_cycles, loop_residuals,
                              spanning_tree)

__all__ = ["PlacementView", "PaperPair", "NetworkCalibration", "find_placement_corners", "detect_colour_observations",
           "paper_pair", "calibrate_network"]


@dataclass(frozen=True)
class PlacementView:
    """What one sensor captured of one placement.

    ``rgb`` (H, W, 3) uint8 colour (RGB order), ``ir`` (H, W) projector-on IR, ``raw_depth``
    (H, W) uint16 raw 11-bit depth as the sensor outputs it; any may be None. ``source`` names
    the files for messages. ``rgb_corners`` (N, 2): the board's corners already found in
    ``rgb`` by :func:`calib.corners.find_board_corners` (a capture's live check), used as they
    are instead of searching again."""

    sensor: str
    placement: str
    rgb: np.ndarray | None = None
    ir: np.ndarray | None = None
    raw_depth: np.ndarray | None = None
    source: str = ""
    rgb_corners: np.ndarray | None = None


def _where(v: PlacementView) -> str:
    return f" ({v.source})" if v.source else ""


def find_placement_corners(images, pattern_size: tuple[int, int]) -> list[np.ndarray | None]:
    """The board's corners (N, 2) or None in each of a network placement's colour images, as
    every part of the network calibration searches them — a capture's live check, the search of
    a folder read back, the real rig's capture — so that all find the same corners: SB alone
    (:func:`calib.corners.find_board_corners`' ``far_board``; the boards stand 1.2–3.2 m away,
    their squares 3–9 px), the images on every core at once."""
    return find_boards_corners(images, pattern_size, far_board=True)


def detect_colour_observations(views, pattern_size: tuple[int, int]) -> list[BoardObservation]:
    """The board's corners in every view's colour image.

    Raises
    ------
    BoardNotFoundError
        When a sensor missed the board another sensor of the same placement saw, naming the
        pair, the placement and the sensor that missed it (and its file); or when nobody saw it.
    ImageInputError
        A view without a colour image.
    """
    views = list(views)
    by_placement: dict[str, list[PlacementView]] = {}
    for v in views:
        by_placement.setdefault(v.placement, []).append(v)
    # every image not searched yet, searched on every core at once (OpenCV's search uses one)
    unsearched = [v for v in views if v.rgb is not None and v.rgb_corners is None]
    searched = dict(zip(map(id, unsearched), find_placement_corners([v.rgb for v in unsearched], pattern_size)))
    out = []
    for p, vs in by_placement.items():
        found, missed = [], []
        for v in vs:
            if v.rgb is None:
                raise ImageInputError(f"placement {p}, sensor {v.sensor}: no colour image{_where(v)}; the exact "
                                      f"method finds the board's corners in the colour image")
            c = v.rgb_corners if v.rgb_corners is not None else searched[id(v)]
            if c is None:
                missed.append(v)
            else:
                found.append(v.sensor)
                out.append(BoardObservation(v.sensor, p, "rgb", canonical_order(c, pattern_size)))
        if missed:
            names = [v.sensor for v in vs]
            pair = f"pair ({', '.join(names)})" if len(names) == 2 else f"sensors {names}"
            who = (f"the board was found by {', '.join(found)} but not by "
                   if found else "the board was found by none of them: not by ")
            raise BoardNotFoundError(f"{pair}, placement {p}: {who}"
                                     + ", ".join(f"{v.sensor}{_where(v)}" for v in missed)
                                     + f" (no {pattern_size[0]}×{pattern_size[1]} board in its colour image); "
                                     f"move the board where both sensors see it whole, or leave the placement out")
    return out


@dataclass
class PaperPair:
    """The paper's method on one pair, over its placements.

    ``T_frame`` / ``T_normals``: T_a_b combined over the usable placements (None if none);
    ``per_placement``: placement → (T_frame, T_normals); ``skipped``: placement → reason."""

    a: str
    b: str
    T_frame: np.ndarray | None
    T_normals: np.ndarray | None
    per_placement: dict[str, tuple[np.ndarray, np.ndarray]]
    skipped: dict[str, str]


def paper_pair(views_a: dict[str, PlacementView], views_b: dict[str, PlacementView], a: str, b: str,
               kinects: dict[str, KinectModel], pattern_size: tuple[int, int], strict: bool = False,
               max_used: int = 5, max_tried: int = 10, square_size_m: float | None = None,
               max_scale_error: float = 0.15) -> PaperPair:
    """The paper's §3.2 on the placements both sensors saw (dicts placement → view), in name
    order, until ``max_used`` have been used (the paper needs one; a few show its spread) or
    ``max_tried`` tried (a failed board search in a projector-lit image costs 0.1–0.9 s, up to
    3 s unbounded: ``bench/bench_board_search.py``).

    A placement where either sensor's IR image shows no board or its corners have no depth is
    skipped with the reason, or, with ``strict``, raises that error (naming the pair, the
    placement and the sensor). With ``square_size_m``, a board whose corners' 3D spacing is off
    the printed square by more than ``max_scale_error`` (a fraction) is refused too: its depth
    is a wrong match at another distance (the other projector's copy of the same dot pattern can
    fit a whole board), which the plane test alone cannot see."""
    per, skipped = {}, {}
    for p in sorted(set(views_a) & set(views_b)):
        if len(per) == max_used or len(per) + len(skipped) == max_tried:
            break
        try:
            frames = []
            for s, v in ((a, views_a[p]), (b, views_b[p])):
                if v.ir is None or v.raw_depth is None:
                    raise ImageInputError(f"sensor {s}: the paper's method needs the projector-on IR image and "
                                          f"the depth image{_where(v)}")
                P, _ = board_points_3d(v.ir, v.raw_depth, kinects[s], pattern_size, f"{s}{_where(v)}")
                # Not in the paper: a board whose corner depths do not lie on a plane to within
                # 3× the depth noise there is mostly wrong matches (two projectors), not a board.
                rms, sz = odr_plane(P).rms_m, float(kinects[s].depth.sigma_z_m(np.median(P[:, 2])))
                if rms > 3.0 * sz:
                    raise ImageInputError(f"depth image of sensor {s}{_where(v)}: the corners' depths are "
                                          f"{1000 * rms:.0f} mm RMS off their best-fit plane, expected about "
                                          f"{1000 * sz:.0f} mm (the depth noise at {np.median(P[:, 2]):.2f} m): "
                                          f"wrong matches")
                if square_size_m is not None:
                    g = P.reshape(pattern_size[1], pattern_size[0], 3)
                    spacing = np.median(np.r_[np.linalg.norm(np.diff(g, axis=1), axis=-1).ravel(),
                                              np.linalg.norm(np.diff(g, axis=0), axis=-1).ravel()])
                    if abs(spacing / square_size_m - 1.0) > max_scale_error:
                        raise ImageInputError(f"depth image of sensor {s}{_where(v)}: the corners are "
                                              f"{1000 * spacing:.1f} mm apart in 3D, the board's squares are "
                                              f"{1000 * square_size_m:.1f} mm: its depth "
                                              f"({np.median(P[:, 2]):.2f} m) is a wrong match")
                frames.append(plane_frame_paper(P, pattern_size))
            F1, F2 = frames
            per[p] = (relative_pose_paper_frame(F1, F2), relative_pose_paper_normals(F1.n, F1.O, F2.n, F2.O))
        except (BoardNotFoundError, ImageInputError) as e:
            if strict:
                raise type(e)(f"pair ({a}, {b}), placement {p}: {e}") from None
            skipped[p] = " ".join(str(e).split())
    T_frame = mean_pose([T for T, _ in per.values()]) if per else None
    T_normals = mean_pose([T for _, T in per.values()]) if per else None
    return PaperPair(a, b, T_frame, T_normals, per, skipped)


@dataclass
class NetworkCalibration:
    """Everything :func:`calibrate_network` found.

    Attributes
    ----------
    reference : str
    pairs : dict (a, b) → PairPose
        The exact method per pair (bundle adjustment of that pair's placements alone).
    pair_solutions : dict (a, b) → NetworkSolution
    pair_placements : dict (a, b) → list of placement names
    paper : dict (a, b) → PaperPair
    chain_T, chain_cov : dict sensor → (4, 4), (6, 6)
        Pair poses composed along ``chain_paths`` from the reference.
    chain_paths : dict sensor → list of names
    paper_chain_T : dict sensor → (4, 4) or None
        The paper's full-frame pair poses along the same chain (None where a pair had none).
    joint : NetworkSolution
    loops : list of LoopResidual
    """

    reference: str
    pairs: dict[tuple[str, str], PairPose]
    pair_solutions: dict[tuple[str, str], NetworkSolution]
    pair_placements: dict[tuple[str, str], list[str]]
    paper: dict[tuple[str, str], PaperPair]
    chain_T: dict[str, np.ndarray]
    chain_cov: dict[str, np.ndarray]
    chain_paths: dict[str, list[str]]
    paper_chain_T: dict[str, np.ndarray | None]
    joint: NetworkSolution
    loops: list[LoopResidual] = field(default_factory=list)


def _oriented_edges(edges, sensors, reference) -> list[tuple[str, str]]:
    """Edges as (a, b) with a nearer the reference (breadth-first), so pair poses read outward."""
    depth = {s: len(p) for s, p in spanning_tree(sensors, list(edges), reference).items()}
    out = []
    for a, b in edges:
        out.append((a, b) if (depth[a], sensors.index(a)) <= (depth[b], sensors.index(b)) else (b, a))
    return out


def calibrate_network(views, kinects: dict[str, KinectModel], reference: str, pattern_size: tuple[int, int],
                      square_size_m: float, paper_strict: bool = False, intrinsics_sigma: dict | None = None,
                      paper_max_tried: int = 10, progress: ProgressCallback | None = None) -> NetworkCalibration:
    """Calibrate every sensor's pose in the reference's frame (see the module's docstring).

    Parameters
    ----------
    views : iterable of PlacementView
    kinects : dict name → KinectModel
        Every sensor of the network with its internal calibration.
    reference : str
    pattern_size : (columns, rows) of inner corners; square_size_m : float
    paper_strict : bool
        Make a placement the paper's method cannot use an error instead of a skip.
    paper_max_tried : int
        Placements the paper's method tries per pair (:func:`paper_pair`).
    intrinsics_sigma : dict (sensor, "rgb") → (σ_fx, σ_fy, σ_cx, σ_cy) px, optional
        The internal calibration's uncertainty of the colour cameras: they are then refined
        under that prior in every solve, and the poses' covariances include it
        (:func:`calib.board_network.solve_board_network`).
    progress : ProgressCallback, optional
        Messages (:class:`calib.progress.Progress`, stage ``network_calibration``, total 0) as the
        corners are found, per pair, and before the joint solve.

    Raises
    ------
    NetworkGraphError
        The placements leave the network disconnected (lists the components), or name
        sensors that are not in ``kinects``.
    BoardNotFoundError
        A sensor of a placement missed the board (names pair, placement, sensor).
    """
    def say(message: str) -> None:
        notify(progress, "network_calibration", message=message)

    views = list(views)
    sensors = list(kinects)
    unknown = sorted({v.sensor for v in views} - set(sensors))
    if unknown:
        raise NetworkGraphError(f"views of sensors {unknown}, which are not in the network {sensors}")
    P = board_object_points(pattern_size, square_size_m)
    say(f"corners in {len(views)} colour images")
    obs = detect_colour_observations(views, pattern_size)
    edges = overlap_edges(obs)
    check_connected(sensors, edges)
    oriented = _oriented_edges(list(edges), sensors, reference)
    by_sensor = {s: {v.placement: v for v in views if v.sensor == s} for s in sensors}
    pairs, sols, placements = {}, {}, {}
    for a, b in oriented:
        ps = edges[tuple(sorted((a, b)))]
        say(f"pair ({a}, {b}): {len(ps)} placements")
        sel = [o for o in obs if o.placement in ps and o.sensor in (a, b)]
        isig = {g: v for g, v in (intrinsics_sigma or {}).items() if g[0] in (a, b)}
        sol = solve_board_network({a: kinects[a], b: kinects[b]}, sel, P, a, intrinsics_sigma=isig or None)
        pairs[(a, b)] = PairPose(a, b, sol.T_ref_sensor[b], sol.covariance[b])
        sols[(a, b)], placements[(a, b)] = sol, sorted(ps)

    def paper_of(ab):
        a, b = ab
        ps = placements[ab]
        return paper_pair({p: by_sensor[a][p] for p in ps}, {p: by_sensor[b][p] for p in ps}, a, b, kinects,
                          pattern_size, strict=paper_strict, square_size_m=square_size_m, max_tried=paper_max_tried)

    # The paper's method, pair by pair on every core at once: its board searches in the
    # projector-lit IR images run on one core each and are most of this function's time. Each
    # pair's result is its own; with ``paper_strict`` the first pair in order that fails raises.
    say(f"the paper's method on {len(oriented)} pairs")
    paper = dict(zip(oriented, ordered_map(paper_of, oriented)))
    chain_T, chain_cov, paths = chain_poses(pairs, reference, sensors)
    # The paper's full-frame pair poses along the same chain (no covariance: zeros); a sensor
    # behind a pair the paper's method could not calibrate has none.
    paper_pairs = {k: PairPose(k[0], k[1], pp.T_frame, np.zeros((6, 6))) for k, pp in paper.items()
                   if pp.T_frame is not None}
    paper_chain = {s: (compose_path(paper_pairs, path)[0]
                       if all((u, v) in paper_pairs or (v, u) in paper_pairs for u, v in zip(path[:-1], path[1:]))
                       else None) for s, path in paths.items()}
    say(f"joint solve: {len(sensors)} sensors, {len({o.placement for o in obs})} placements")
    joint = solve_board_network(kinects, obs, P, reference, intrinsics_sigma=intrinsics_sigma)
    loops = loop_residuals(pairs, fundamental_cycles(sensors, oriented, reference))
    return NetworkCalibration(reference, pairs, sols, placements, paper, chain_T, chain_cov, paths, paper_chain,
                              joint, loops)
