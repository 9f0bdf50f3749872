"""The demo run (issue 2's size): the paper's five sensors, each looking at a board held in
front of it in a few views; the capture folder, and a summary of how close the renders come to
the truth (board corners found by OpenCV in lamp-lit IR and in colour, depth on the board).
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from hardware.capture_folder import CaptureWriter
from kinectnet.accuracy import OUTLIER_PX, board_mask, corner_accuracy, depth_accuracy, pooled_rms
from kinectnet.scenarios import STREAMS, BoardScenario, ShotRenderer, plan_shots
from scenes.paper_rig import paper_rig

__all__ = ["DEMO_VIEWS", "QUICK_VIEWS", "SensorSummary", "DemoResult", "run_demo", "format_table",
           "summary_markdown"]

DEMO_VIEWS = 3
QUICK_VIEWS = 1
#: The issue's bound on corner accuracy (px RMS), shown beside the figures.
CORNER_RMS_GOAL_PX = 0.15


@dataclass
class SensorSummary:
    """One sensor's figures in the demo (NaN where nothing could be measured)."""

    sensor: str
    views: int
    ir_found: int
    ir_images: int
    ir_rms_px: float
    ir_outliers: int
    rgb_found: int
    rgb_images: int
    rgb_rms_px: float
    rgb_outliers: int
    depth_board_pixels: int
    depth_valid_fraction: float
    depth_median_abs_error_mm: float
    frames: int
    render_s_median: float
    render_s_first: float
    reference_s: float


@dataclass
class DemoResult:
    out: Path
    rig: str
    seed: int
    views_per_sensor: int
    sensors: list[SensorSummary]
    total_s: float


def _summarise(sensor, views, ir_res, rgb_res, depth_res, times, reference_s) -> SensorSummary:
    n = sum(d.n_pixels for d in depth_res)
    valid = sum(d.valid_fraction * d.n_pixels for d in depth_res if d.n_pixels)
    errs = np.concatenate([d.abs_errors_m for d in depth_res]) if depth_res else np.zeros(0)
    return SensorSummary(
        sensor, views,
        sum(r.found for r in ir_res), len(ir_res), pooled_rms(ir_res), sum(r.n_outliers(OUTLIER_PX) for r in ir_res),
        sum(r.found for r in rgb_res), len(rgb_res), pooled_rms(rgb_res), sum(r.n_outliers(OUTLIER_PX) for r in rgb_res),
        n, valid / n if n else float("nan"),
        float(np.median(errs) * 1e3) if errs.size else float("nan"),
        # The first frame of a sensor also pays one-off set-up; the steady rate is the rest's.
        len(times), float(np.median(times[1:] or times)) if times else float("nan"),
        times[0] if times else float("nan"),
        reference_s)


def run_demo(out, *, quick: bool = False, overwrite: bool = False, seed: int = 0,
             progress: Callable[[int, int], None] | None = None) -> DemoResult:
    """Render the demo, write its capture folder with ``summary.md`` and ``summary.json``.

    Parameters
    ----------
    out : str or os.PathLike
        The capture folder (written all at once; see :class:`hardware.capture_folder.CaptureWriter`).
    quick : bool
        One view per sensor instead of three.
    overwrite : bool
        Replace an existing non-empty folder.
    seed : int
    progress : callable, optional
        ``progress(done, total)`` after each frame.

    Raises
    ------
    OutputError
        If ``out`` cannot be written or exists and ``overwrite`` is False.
    """
    t_start = time.perf_counter()
    rig = paper_rig()
    views = QUICK_VIEWS if quick else DEMO_VIEWS
    scenario = BoardScenario()
    board = scenario.board
    shots = plan_shots(rig, rig.names, views, seed, STREAMS, scenario)
    renderer = ShotRenderer(rig)
    acc = {s: {"ir": [], "rgb": [], "depth": [], "t": []} for s in rig.names}
    with CaptureWriter(out, rig, overwrite=overwrite, scene=scenario.describe()) as writer:
        for i, shot in enumerate(shots):
            frame, seconds = renderer.render(shot)
            entry = writer.add_kinect_frame(frame, seed=shot.seed, view=shot.view, board=board,
                                            T_world_board=shot.T_world_board)
            a = acc[shot.sensor]
            a["t"].append(seconds)
            truth = entry.truth.board
            if frame.ir is not None and not frame.ir_projector:
                a["ir"].append(corner_accuracy(frame.ir, truth.corners_ir_px, board.pattern_size))
            if frame.rgb is not None:
                a["rgb"].append(corner_accuracy(frame.rgb, truth.corners_rgb_px, board.pattern_size))
            if frame.raw_depth is not None:
                k = rig.kinect(shot.sensor)
                mask = board_mask(k.ir, shot.T_ir_board, board, frame.z_true)
                a["depth"].append(depth_accuracy(k, frame.raw_depth, frame.z_true, mask))
            if progress is not None:
                progress(i + 1, len(shots))
        sensors = [_summarise(s, views, a["ir"], a["rgb"], a["depth"], a["t"], renderer.reference_s.get(s, float("nan")))
                   for s, a in acc.items()]
        result = DemoResult(Path(out), rig.name, seed, views, sensors, time.perf_counter() - t_start)
        writer.add_file("summary.md", summary_markdown(result))
        writer.add_file("summary.json", summary_json(result))
    result.total_s = time.perf_counter() - t_start
    return result


# --- reports -----------------------------------------------------------------------------------
_COLUMNS = ("sensor", "IR found", "IR RMS px", "IR >1 px", "RGB found", "RGB RMS px", "RGB >1 px", "depth valid", "median |dz| mm",
            "s/frame", "1st s", "ref s")


def _fmt(v: float, digits: int) -> str:
    return "—" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.{digits}f}"


def _rows(result: DemoResult) -> list[list[str]]:
    return [[s.sensor, f"{s.ir_found}/{s.ir_images}", _fmt(s.ir_rms_px, 3), str(s.ir_outliers),
             f"{s.rgb_found}/{s.rgb_images}", _fmt(s.rgb_rms_px, 3), str(s.rgb_outliers),
             "—" if math.isnan(s.depth_valid_fraction) else f"{100 * s.depth_valid_fraction:.1f} %",
             _fmt(s.depth_median_abs_error_mm, 2), _fmt(s.render_s_median, 2), _fmt(s.render_s_first, 1),
             _fmt(s.reference_s, 1)]
            for s in result.sensors]


def format_table(result: DemoResult) -> str:
    """The per-sensor figures as a plain-text table."""
    rows = [list(_COLUMNS)] + _rows(result)
    widths = [max(len(r[i]) for r in rows) for i in range(len(_COLUMNS))]
    lines = ["  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths)))
             for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def summary_markdown(result: DemoResult) -> str:
    """``summary.md``: the table and what its columns mean."""
    head = "| " + " | ".join(c.replace("|", "\\|") for c in _COLUMNS) + " |"
    sep = "|" + "|".join("---" if i == 0 else "---:" for i in range(len(_COLUMNS))) + "|"
    body = "\n".join("| " + " | ".join(r) + " |" for r in _rows(result))
    return f"""# kinectnet demo

Rig `{result.rig}` (paper Tables 1–2, Fig. 5 layout), {result.views_per_sensor} board view(s) per
sensor, seed {result.seed}; every view is rendered twice: lamp-lit IR with colour, and projector
IR with raw depth. Total run time {result.total_s:.1f} s.

{head}
{sep}
{body}

* **IR found / RGB found**: images in which the 9×7-square board (8×6 inner corners) was found,
  of those rendered; lamp-lit IR (projector blocked) and colour. Detection:
  `calib.corners.find_board_corners` (`cv2.findChessboardCorners`, retried on the image upscaled
  2×, then `cv2.cornerSubPix`).
* **IR RMS px / RGB RMS px**: RMS distance of the detected corners from the true
  corners projected through the exact lens model (distortion included), over all found images;
  the corner order is matched as given or reversed (the board looks the same turned 180°).
  Goal (issue 2): ≤ {CORNER_RMS_GOAL_PX} px.
* **IR >1 px / RGB >1 px**: corners more than {OUTLIER_PX:g} px from the truth (counted in the RMS):
  the detector seeded them on the wrong side of an edge and `cornerSubPix` could not pull them
  back; one such corner is enough to lift a sensor's RMS well above the goal.
* **depth valid**: share of the board's pixels (4 px in from the sheet's edge, on the IR grid,
  after undoing the (5, 4) px offset) that have depth (raw ≠ 2047).
* **median |dz| mm**: median |z(raw) − z_true| over those valid pixels.
* **s/frame**: median render time of the sensor's frames after its first (wall clock, this
  machine; lamp-lit and projector frames together); **1st s**: the
  sensor's first frame, which also computes its cameras' rays once (all sub-pixel samples through
  the lens model); **ref s**: the one-off time to render the depth chip's reference pattern.
"""


def summary_json(result: DemoResult) -> str:
    """``summary.json``: the same figures, machine-readable (NaN written as null)."""
    def clean(v):
        if isinstance(v, float) and math.isnan(v):
            return None
        return v
    doc = {"rig": result.rig, "seed": result.seed, "views_per_sensor": result.views_per_sensor,
           "total_s": result.total_s, "corner_rms_goal_px": CORNER_RMS_GOAL_PX,
           "sensors": {s.sensor: {k: clean(v) for k, v in asdict(s).items() if k != "sensor"}
                       for s in result.sensors}}
    return json.dumps(doc, indent=2) + "\n"
