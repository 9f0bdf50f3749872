"""The seeds of the suite's statistical tests, and how to run those tests on other seeds.

A test that asserts an estimate against the truth draws its noise (and its board poses, and its
placements) from seeds written in the test. Its tolerance must hold for seeds it was not written
with, so every such seed goes through :func:`seed`: with ``KINECTNET_SEED_OFFSET`` unset (the
suite as it runs in ``make test``) it returns the seed as written; with ``KINECTNET_SEED_OFFSET=k``
every seed moves to a set of its own, disjoint from every other offset's, and the same tests run
on other noise, other poses and other placements. ``bench/seed_spread.py`` runs the suite's
statistical modules that way over ≥ 10 offsets and prints each assert's spread against its bound
(the table each tolerance's comment quotes).
"""
from __future__ import annotations

import os

import numpy as np

#: Seeds in the tests are below this (frame seeds such as 1000 + 10·k + i included), so an offset
#: times the stride never lands one offset's seeds on another's.
SEED_STRIDE = 1_000_003


def seed_offset() -> int:
    """The offset this run draws its seeds with (``KINECTNET_SEED_OFFSET``, default 0)."""
    text = os.environ.get("KINECTNET_SEED_OFFSET", "0").strip() or "0"
    try:
        value = int(text)
    except ValueError:
        raise ValueError(f"KINECTNET_SEED_OFFSET: expected a whole number ≥ 0, found {text!r}") from None
    if value < 0:
        raise ValueError(f"KINECTNET_SEED_OFFSET: expected a whole number ≥ 0, found {value}")
    return value


def seed(base: int) -> int:
    """The seed to use where a test writes ``base`` (``base`` itself without an offset)."""
    return int(base) + seed_offset() * SEED_STRIDE


def rng(base: int) -> np.random.Generator:
    """``numpy.random.default_rng(seed(base))``."""
    return np.random.default_rng(seed(base))
