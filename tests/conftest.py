"""Shared fixtures: renderers are costly to build (their reference image), so share them."""
import numpy as np
import pytest

from scenes.paper_rig import paper_kinect


@pytest.fixture(scope="session")
def k1():
    return paper_kinect("K1")


@pytest.fixture(scope="session")
def renderer_k1(k1):
    from sim.renderer import KinectRenderer
    r = KinectRenderer(k1, name="K1")
    r.matcher  # render the chip's reference once
    return r


def centroid(mask: np.ndarray) -> np.ndarray:
    ys, xs = np.nonzero(mask)
    return np.array([xs.mean(), ys.mean()])

