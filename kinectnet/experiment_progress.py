"""The experiment's progress reports (:func:`kinectnet.experiment.run_experiment`), in a module of
their own: the stages send them and the run receives them, without importing each other."""
from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Progress"]


@dataclass(frozen=True)
class Progress:
    """One progress report: ``stage`` with ``done`` of ``total`` steps (total 0: a message)."""

    stage: str
    done: int
    total: int
    message: str = ""
