"""Result files as strict JSON: NaN as null, numpy values as plain Python, written atomically.

Used by the experiment's stages and its report (:mod:`kinectnet.experiment_stages`,
:mod:`kinectnet.experiment_report`), kept apart so that neither imports the other for it.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from calib.atomic import atomic_write_text

__all__ = ["write_json"]


def _finite(doc):
    """NaN → None throughout (JSON has no NaN), numpy scalars and arrays → Python."""
    if isinstance(doc, dict):
        return {k: _finite(v) for k, v in doc.items()}
    if isinstance(doc, (list, tuple)):
        return [_finite(v) for v in doc]
    if isinstance(doc, np.ndarray):
        return _finite(doc.tolist())
    if isinstance(doc, np.generic):
        doc = doc.item()
    if isinstance(doc, float) and not np.isfinite(doc):
        return None
    return doc


def write_json(path: Path, doc) -> Path:
    """Write ``doc`` as JSON atomically, NaN as null."""
    return atomic_write_text(path, json.dumps(_finite(doc), indent=2, allow_nan=False) + "\n")
