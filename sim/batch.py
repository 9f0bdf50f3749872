"""Many frames at once: a capture's frames of one sensor, or a rig slot's frames of several.

A frame is Dr.Jit kernels (the ray casts, the lighting, the correlation: they use every core),
OpenCV steps that do too (the block matcher) and NumPy steps between them that run on one core.
:func:`render_frames` renders frames on a few threads, so that one frame's single-threaded steps
can run beside another's kernels. Each frame is still made by
:meth:`sim.renderer.KinectRenderer.render` from its own seed, so the frames are the same bit for
bit as rendered one by one, in any order, on any thread count (``tests/sim/test_batch.py``).

What it gains depends on the cores: on 2, nothing measurable (``bench/bench_render.py``'s batch
rows: 0.99–1.05 × for N = 1, 5, 16; the kernels already fill both cores), so the default there is
one thread (:func:`calib.cpu_dispatch.worker_threads`). Why threads and not one vectorised kernel
over all N views: the kernels are already as wide as the machine (307 200 rays a view); joining
views saves only their tracing (≈ 1 ms a kernel).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Iterable, Iterator, TypeVar

import numpy as np

from calib.cpu_dispatch import worker_threads
from calib.parallel import ordered_imap
from scenes.scene import Scene
from sim.renderer import KinectFrame, KinectRenderer

__all__ = ["FrameJob", "render_frames"]

T = TypeVar("T")


@dataclass(frozen=True, eq=False)
class FrameJob:
    """One frame to render: the arguments of :meth:`KinectRenderer.render`."""

    renderer: KinectRenderer
    scene: Scene
    T_world_ir: np.ndarray
    streams: tuple[str, ...] = ("ir_projector", "depth", "rgb")
    seed: int = 0
    other_projectors: tuple = ()

    def __call__(self) -> KinectFrame:
        """The frame, rendered on the calling thread."""
        return self.renderer.render(self.scene, self.T_world_ir, self.streams, seed=self.seed,
                                    other_projectors=self.other_projectors)


def render_frames(jobs: Iterable[Callable[[], T]], workers: int | None = None) -> Iterator[T]:
    """Render ``jobs``, yielding their frames in the jobs' order.

    Parameters
    ----------
    jobs : iterable of FrameJob, or of any callable without arguments that renders
        (``functools.partial(ShotRenderer.render, shot)``…)
        Read as the frames are yielded, at most ``2·workers`` ahead (a long capture never holds
        more than that many frames).
    workers : int, optional
        Threads rendering at once (default :func:`calib.cpu_dispatch.worker_threads`); 1 renders on the calling
        thread.

    Raises
    ------
    Whatever a job raises (``NothingInViewError``…), when that job's frame is reached: the frames
    before it have been yielded.
    """
    n = worker_threads() if workers is None else int(workers)
    return ordered_imap(lambda job: job(), jobs, n, "kinectnet-render")
