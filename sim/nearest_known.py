"""Each pixel without a shift given its nearest matched pixel's: OpenCV's labelled distance
transform and the gather of the labelled pixels' values, computed again, compiled, to the same
values.

The definition (:func:`opencv_nearest_known`): ``cv2.distanceTransformWithLabels`` of the pixels
without a value (``DIST_L2``, ``DIST_LABEL_PIXEL``) numbers the others in raster order and labels
each pixel with its nearest's number, found by a two-pass 5 × 5 chamfer in integer steps (OpenCV
takes the 5 × 5 mask whenever labels are asked for); the value is then the labelled pixel's. The
compiled loop (:func:`sim.matcher_loops.nearest_known_values`) runs the same two passes with the
same steps, in the same order, and carries each pixel's value where OpenCV carries its label —
integer distances and strict comparisons, so the same picks on every machine
(``tests/sim/test_nearest_known.py`` compares the two on holes of every size; ``kinectnet
doctor`` on a test image).

Why not OpenCV's own: in the matcher's albedo pass it was 1.6 ms of a board frame (the labels
1.1, the gather 0.5), on one core, where the matched pixels — most of an image — need no work.
"""
from __future__ import annotations

import cv2
import numpy as np

__all__ = ["CHAMFER_STEPS", "differences_from_opencv", "nearest_known", "opencv_nearest_known"]

#: OpenCV's chamfer steps for ``DIST_L2`` with the 5 × 5 mask (getDistanceTransformMask: 1, 1.4,
#: 2.1969 as float32), in its fixed point of 16 fractional bits (cvRound): a step to a 4-neighbour,
#: a diagonal one and a knight's move.
CHAMFER_STEPS = tuple(int(np.rint(np.float32(m) * np.float32(1 << 16))) for m in (1.0, 1.4, 2.1969))


def nearest_known(sh: np.ndarray) -> np.ndarray | None:
    """``sh`` (H, W) float32 with each NaN replaced by the nearest finite pixel's value as
    :func:`opencv_nearest_known` picks it; ``sh`` itself where every pixel is finite, None
    where none is."""
    from sim.matcher_loops import nearest_known_values
    known = np.isfinite(sh)
    if not known.any():
        return None
    if known.all():
        return sh
    h, w = sh.shape
    out = np.empty((h, w), np.float32)
    nearest_known_values(np.ascontiguousarray(sh, dtype=np.float32), known, *CHAMFER_STEPS,
                         np.empty((h + 4, w + 4), np.int32), np.empty((h + 4, w + 4), np.float32), out)
    return out


def opencv_nearest_known(sh: np.ndarray) -> np.ndarray | None:
    """The definition :func:`nearest_known` computes: OpenCV's labels of the finite pixels of
    ``sh`` (H, W) float32 (numbered from 1 in raster order) and each pixel's labelled value."""
    known = np.isfinite(sh)
    if not known.any():
        return None
    if known.all():
        return sh
    _, label = cv2.distanceTransformWithLabels((~known).view(np.uint8), cv2.DIST_L2, 3,
                                               labelType=cv2.DIST_LABEL_PIXEL)
    return np.asarray(sh, dtype=np.float32)[known][label - 1]


def differences_from_opencv(rng: np.random.Generator) -> int:
    """How many pixels of :func:`nearest_known` differ (in their bits) from OpenCV's on a small
    image with holes of several sizes (``kinectnet doctor``: an OpenCV that picks another way is
    named there)."""
    sh = rng.uniform(-20.0, 40.0, (40, 56)).astype(np.float32)
    holes = cv2.resize((rng.random((5, 7)) < 0.4).astype(np.uint8), (56, 40), interpolation=cv2.INTER_NEAREST)
    sh[(holes > 0) | (rng.random(sh.shape) < 0.15)] = np.nan
    return int(np.count_nonzero(nearest_known(sh).view(np.uint32) != opencv_nearest_known(sh).view(np.uint32)))
