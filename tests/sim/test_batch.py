"""sim.batch: frames rendered on several threads are the frames rendered one by one, bit for bit
and in the jobs' order; a job that fails raises at its place, after the frames before it; the
jobs are read a bounded way ahead."""
import itertools

import numpy as np
import pytest

from calib.transforms import make_T
from scenes.geometry import wall
from scenes.scene import Scene, lamps_beside
from scenes.targets import PAPER_BOARD
from sim.batch import FrameJob, render_frames
from sim.errors import NothingInViewError
from tests import seeds

STREAMS = ("ir_projector", "depth", "rgb")


@pytest.fixture(scope="module")
def scenes():
    """Two board scenes (a frame's depth needs a textured, lit surface in view)."""
    walls = wall([0, 0, 2.5], [0, 0, -1], 6, 6)
    return [Scene((PAPER_BOARD.scene_object(make_T(np.eye(3), [x, -0.1, 1.1])), walls), lamps_beside(np.eye(4)))
            for x in (-0.2, -0.05)]


def _jobs(renderer, scenes, n):
    return [FrameJob(renderer, scenes[i % 2], np.eye(4), STREAMS, seed=seeds.seed(40 + i)) for i in range(n)]


def test_threads_render_the_frames_one_by_one_renders(renderer_k1, k1, scenes):
    # Made to fail: with one OpenCV block matcher shared by the threads, 2 of 6 frames lost or
    # moved depth on 1 800–4 800 pixels. Each run on a new renderer (the same matcher, shared by
    # the sensor's renderers): one renderer would answer the second run's depth from the depths
    # it keeps by IR image (KinectRenderer.render_depth), not match it on the threads.
    from sim.renderer import KinectRenderer
    one_by_one = [j() for j in _jobs(renderer_k1, scenes, 6)]
    for workers in (2, 3):
        fresh = KinectRenderer(k1, name="K1")
        assert fresh.matcher is renderer_k1.matcher
        frames = list(render_frames(_jobs(fresh, scenes, 6), workers=workers))
        assert len(frames) == 6
        for i, (a, b) in enumerate(zip(one_by_one, frames)):
            for name in ("ir", "raw_depth", "bayer", "rgb", "z_true"):
                np.testing.assert_array_equal(getattr(a, name), getattr(b, name),
                                              err_msg=f"frame {i}, {name}, {workers} threads")


def test_one_worker_renders_on_the_calling_thread(renderer_k1, scenes):
    jobs = _jobs(renderer_k1, scenes, 2)
    frames = list(render_frames(jobs, workers=1))
    np.testing.assert_array_equal(frames[1].raw_depth, jobs[1]().raw_depth)


def test_a_failing_job_raises_after_the_frames_before_it(renderer_k1, scenes):
    behind = Scene((wall([0, 0, -3.0], [0, 0, 1], 4, 4),))
    jobs = _jobs(renderer_k1, scenes, 2) + [FrameJob(renderer_k1, behind, np.eye(4), ("depth",))]
    got = []
    with pytest.raises(NothingInViewError, match="K1 sees nothing"):
        for f in render_frames(jobs, workers=2):
            got.append(f)
    assert len(got) == 2


def test_jobs_are_read_a_bounded_way_ahead(renderer_k1, scenes):
    read = []

    def endless():
        for i in itertools.count():
            read.append(i)
            yield FrameJob(renderer_k1, scenes[0], np.eye(4), ("ir_projector",), seed=i)

    frames = render_frames(endless(), workers=2)
    next(frames)
    assert len(read) <= 2 * 2 + 1
    frames.close()
