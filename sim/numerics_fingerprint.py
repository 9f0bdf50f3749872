"""A fixed small scene rendered with fixed seeds, summed up in a few figures: the fingerprint of
the numerics this machine computes with.

With the libraries pinned to one instruction set (``calib.cpu_dispatch``), every machine with
AVX2 was meant to render these frames bit for bit alike; three CPU models measured render them a
few counts apart (docs/numerics.md), so each model keeps its own. ``tests/sim/test_numerics_fingerprint.py``
compares the fingerprint with the one stored for this CPU's model,
``tests/data/numerics_fingerprint_<model>.json``, so a change in
the numerics — a library update, a pin that did not take, a new CPU target — fails there, by
name, rather than as a tolerance missed somewhere else; ``bench/bench_numerics.py`` prints it on
each CPU target this machine can compile for, to measure how far results move
(docs/numerics.md).

The scene: sensor K1 of the paper's rig (Tables 1–2), its own IR frame as the world.

* ``plane``: a matte white wall square to the optical axis 1.5 m away, raw depth (seed 1);
* ``board``: the 9×7 board where ``scenes.board_poses`` puts it for seed 5, the floor 1 m
  below, a wall at 3.5 m: lamp-lit IR and colour (seed 2), and the projector-on IR with its raw
  depth (seed 3).

Rectangles only: triangle meshes are intersected by Embree, whose code Mitsuba picks by the CPU
and nothing here can pin.
"""
from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

from calib.corners import find_board_corners
from calib.cpu_dispatch import dispatch_report
from scenes.board_poses import sample_board_poses
from scenes.geometry import wall
from scenes.materials import MATTE_WHITE
from scenes.paper_rig import paper_kinect
from scenes.scene import Scene, lamps_beside
from scenes.targets import PAPER_BOARD
from sim.mitsuba_backend import drjit_target
from sim.renderer import KinectRenderer

__all__ = ["fingerprint", "EXACT_KEYS", "CORNER_KEYS", "compare", "cpu_model", "stored_fingerprint_file"]

#: Integer figures: equal, or the numerics changed.
EXACT_KEYS = ("plane_raw_valid_px", "plane_raw_sum", "board_ir_lamps_sum", "board_rgb_sum",
              "board_ir_projector_sum", "board_raw_valid_px", "board_raw_sum")
#: Corner positions (px): each within ``CORNER_TOL_PX`` of the stored ones.
CORNER_KEYS = ("board_ir_corners_px", "board_rgb_corners_px")
CORNER_TOL_PX = 1e-4


def cpu_model() -> str:
    """This CPU's model as LLVM names it (``znver3``, ``znver5``, ``skylake-avx512``…), the key of
    its stored fingerprint; ``"?"`` where Dr.Jit does not say.

    The pins keep NumPy, OpenBLAS, OpenCV and Dr.Jit off AVX-512 code, yet the fixed scene renders
    a few counts apart on each model measured (AMD Zen 3, Intel Skylake-X, AMD Zen 5:
    docs/numerics.md), two of them with AVX-512 and apart from each other too: something below the
    pins (Embree, which Mitsuba sets up per CPU model, or code in Mitsuba's and Dr.Jit's binaries)
    picks its code by the CPU's model, not only by its instruction sets. Each model keeps its own
    stored fingerprint, so a change in the numerics is still caught on each.
    """
    return str(drjit_target().get("host") or "?")


def stored_fingerprint_file(folder, model: str | None = None) -> Path:
    """The stored fingerprint of CPU ``model`` (this CPU's by default) in ``folder``:
    ``numerics_fingerprint_<model>.json``."""
    return Path(folder) / f"numerics_fingerprint_{model or cpu_model()}.json"


def _digest(a: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()[:16]


def fingerprint() -> dict:
    """Render the fixed scenes and sum them up.

    Returns
    -------
    dict
        The integer figures of :data:`EXACT_KEYS`, the corners of :data:`CORNER_KEYS` (list of
        [u, v] px, 48 each), ``digests`` (first 16 hex digits of each image's SHA-256), and
        ``numerics``: the Dr.Jit target and the libraries' dispatch this ran with.
    """
    k = paper_kinect("K1")
    r = KinectRenderer(k, name="K1")
    eye = np.eye(4)
    out: dict = {}
    plane = Scene((wall([0.0, 0.0, 1.5], [0.0, 0.0, -1.0], 7.0, 7.0, material=MATTE_WHITE, name="plane"),))
    raw = r.render(plane, eye, ("depth",), seed=1).raw_depth
    valid = raw != 2047
    out["plane_raw_valid_px"] = int(valid.sum())
    out["plane_raw_sum"] = int(raw[valid].sum(dtype=np.int64))
    # the board where the sampler puts it for seed 5 (about 1.3 m ahead, tilted), the floor 1 m
    # below the sensor, a wall at 3.5 m
    T_board = sample_board_poses(1, PAPER_BOARD, k.ir, np.random.default_rng(5), k.T_ir_rgb, k.rgb)[0]
    objects = (PAPER_BOARD.scene_object(T_board), wall([0.0, 1.0, 2.0], [0.0, -1.0, 0.0], 10.0, 10.0, name="floor"),
               wall([0.0, 0.0, 3.5], [0.0, 0.0, -1.0], 14.0, 14.0))
    lit = r.render(Scene(objects, lamps_beside(eye)), eye, ("ir_lamps", "rgb"), seed=2)
    proj = r.render(Scene(objects), eye, ("ir_projector", "depth"), seed=3)
    out["board_ir_lamps_sum"] = int(lit.ir.sum(dtype=np.int64))
    out["board_rgb_sum"] = int(lit.rgb.sum(dtype=np.int64))
    out["board_ir_projector_sum"] = int(proj.ir.sum(dtype=np.int64))
    bvalid = proj.raw_depth != 2047
    out["board_raw_valid_px"] = int(bvalid.sum())
    out["board_raw_sum"] = int(proj.raw_depth[bvalid].sum(dtype=np.int64))
    for key, img in (("board_ir_corners_px", lit.ir), ("board_rgb_corners_px", lit.rgb)):
        c = find_board_corners(img, PAPER_BOARD.pattern_size)
        out[key] = None if c is None else np.round(c, 6).tolist()
    out["digests"] = {"plane_raw": _digest(raw), "board_ir_lamps": _digest(lit.ir), "board_rgb": _digest(lit.rgb),
                      "board_ir_projector": _digest(proj.ir), "board_raw": _digest(proj.raw_depth)}
    rep = dispatch_report()
    out["numerics"] = {"drjit": drjit_target(), "numpy": rep["numpy"], "openblas": rep["openblas"],
                       "opencv": rep["opencv"]}
    return out


def compare(now: dict, stored: dict) -> list[str]:
    """What moved between two fingerprints: one line per figure that differs (empty: none). A
    figure the stored fingerprint does not hold is not compared (:func:`not_compared`)."""
    lines = []
    for key in EXACT_KEYS:
        if key in stored and now.get(key) != stored[key]:
            lines.append(f"{key}: {now.get(key)} now, {stored[key]} stored")
    stored_digests = stored.get("digests") or {}
    for key, d in (now.get("digests") or {}).items():
        if key in stored_digests and d != stored_digests[key]:
            lines.append(f"image {key}: its SHA-256 begins {d} now, {stored_digests[key]} stored")
    for key in CORNER_KEYS:
        if key not in stored:
            continue
        a, b = now.get(key), stored[key]
        if (a is None) != (b is None):
            lines.append(f"{key}: {'no board found' if a is None else 'found'} now, "
                         f"{'no board found' if b is None else 'found'} stored")
        elif a is not None:
            d = float(np.max(np.abs(np.asarray(a) - np.asarray(b))))
            if d > CORNER_TOL_PX:
                lines.append(f"{key}: moved by up to {d:.2g} px (tolerance {CORNER_TOL_PX:g} px)")
    return lines


def not_compared(now: dict, stored: dict) -> list[str]:
    """The figures of ``now`` that ``stored`` does not hold: a fingerprint renewed on one CPU
    model after a meant change keeps the other models' unchanged figures and drops the moved
    ones until a machine of that model stores them again (its ``not_stored`` says why)."""
    missing = [k for k in (*EXACT_KEYS, *CORNER_KEYS) if k in now and k not in stored]
    digests = stored.get("digests") or {}
    missing += [f"digest {k}" for k in (now.get("digests") or {}) if k not in digests]
    return missing
