"""Argument types of the command line: each turns a bad value into a usage error (argparse's
``ArgumentTypeError``: one line, exit 2) that says what was expected and what was found."""
from __future__ import annotations

import argparse

from calib.errors import ModelError

__all__ = ["streams", "positive_int", "count", "positive_float", "seed", "corners", "replay", "file_inputs"]


def streams(text: str):
    """A comma-separated list of streams (:func:`kinectnet.scenarios.parse_streams`)."""
    from kinectnet.scenarios import parse_streams
    try:
        return parse_streams(text)
    except ModelError as e:
        raise argparse.ArgumentTypeError(str(e).removeprefix("streams: ")) from None


def _integer(text: str, minimum: int, expected: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {expected}, found {text!r}") from None
    if v < minimum:
        raise argparse.ArgumentTypeError(f"expected {expected}, found {v}")
    return v


def positive_int(text: str) -> int:
    """An integer ≥ 1."""
    return _integer(text, 1, "a positive integer")


def count(text: str) -> int:
    """An integer ≥ 0 (0: none)."""
    return _integer(text, 0, "an integer ≥ 0")


#: NumPy's generators take seeds in [0, 2**64): a larger or negative one is refused here, not
#: as a traceback from deep inside a render.
SEED_MAX = 2 ** 63 - 1


def seed(text: str) -> int:
    """A seed: an integer 0 ≤ seed < 2⁶³."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a seed, an integer ≥ 0, found {text!r}") from None
    if not 0 <= v <= SEED_MAX:
        raise argparse.ArgumentTypeError(f"expected a seed, an integer from 0 to 2**63 - 1, found {v}")
    return v


def positive_float(text: str) -> float:
    """A finite number > 0."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, found {text!r}") from None
    if not v > 0 or v == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a positive number, found {text}")
    return v


def corners(text: str) -> tuple[int, int]:
    """Inner corners ``CxR`` (:func:`kinectnet.calibrate.parse_corners`)."""
    from kinectnet.calibrate import parse_corners
    try:
        return parse_corners(text)
    except ModelError as e:
        raise argparse.ArgumentTypeError(str(e).removeprefix("board corners: ")) from None


def replay(text: str) -> tuple[str, str]:
    """``SENSOR=DIR``: a rig sensor played from a recording folder."""
    name, sep, folder = text.partition("=")
    if not sep or not name.strip() or not folder.strip():
        raise argparse.ArgumentTypeError(f"expected SENSOR=RECORDING_DIR (e.g. K1=rec/K1), found {text!r}")
    return name.strip(), folder.strip()


def file_inputs(*values) -> list:
    """Those of ``values`` that name existing files or folders (a rig file, a mesh; not 'paper' or
    'car'): the run's inputs, which its output may never replace (:mod:`calib.output_policy`)."""
    from pathlib import Path
    return [v for v in values if v is not None and Path(str(v)).exists()]
