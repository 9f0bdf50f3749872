"""Progress reports: the one way every long-running function tells its caller how far it is.

A function that reports progress takes ``progress: ProgressCallback | None`` and calls it with a
:class:`Progress` (``stage``, ``done`` of ``total`` steps, a ``message``); ``total`` 0 makes it a
message alone. The front ends turn the reports into what the user sees (``kinectnet.cli`` and
``kinectnet.plan_cli``: tqdm bars or ``command: message`` lines on stderr; the experiment's
``Context``: its stages' reports under the stage's name).

:func:`notify` sends one report to a callback that may be None; :func:`within` makes the callback
for a sub-task whose steps are part of a larger count (the experiment's scan stage: the
interference measurement, then three captures, as one bar).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, TypeAlias

__all__ = ["Progress", "ProgressCallback", "notify", "within"]


@dataclass(frozen=True)
class Progress:
    """One progress report: ``stage`` with ``done`` of ``total`` steps (total 0: a message)."""

    stage: str
    done: int
    total: int
    message: str = ""


ProgressCallback: TypeAlias = Callable[[Progress], None]


def notify(progress: ProgressCallback | None, stage: str, done: int = 0, total: int = 0,
           message: str = "") -> None:
    """Call ``progress`` (if not None) with ``Progress(stage, done, total, message)``."""
    if progress is not None:
        progress(Progress(stage, done, total, message))


def within(progress: ProgressCallback | None, start: int = 0, total: int | None = None, *,
           stage: str | None = None, prefix: str = "") -> ProgressCallback | None:
    """The callback for a sub-task whose steps are steps ``start + 1 …`` of ``progress``'s count.

    Parameters
    ----------
    progress : ProgressCallback or None
        The parent's callback; None gives None (the sub-task reports nothing).
    start : int
        Parent steps done before the sub-task's first.
    total : int or None
        The parent's total; None: the sub-task's own (``start`` then ought to be 0).
    stage : str, optional
        The parent's stage name the reports take; None: the sub-task's own.
    prefix : str
        Put before each report's message.

    Returns
    -------
    ProgressCallback or None
        Maps ``Progress(s, d, t, m)`` to ``Progress(stage or s, start + d, total or t, prefix + m)``;
        a message alone (t 0) stays one.
    """
    if progress is None:
        return None

    def sub(p: Progress) -> None:
        counted = p.total != 0
        progress(Progress(p.stage if stage is None else stage, start + p.done if counted else p.done,
                          (p.total if total is None else total) if counted else 0, prefix + p.message))
    return sub
