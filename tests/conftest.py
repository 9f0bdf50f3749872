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


#: The modules that take minutes (`pytest --durations=0`, 2026-12-13, seconds on two workers):
#: run first, so that `make test`'s two pytest-xdist workers (--dist loadfile: a module each)
#: do not end with one long module running alone.
HEAVY_MODULES_FIRST = (
    "test_kinectnet_network.py",              # ≈ 350 (the paper rig's network capture)
    "test_kinectnet_network_uncertainty.py",  # ≈ 205
    "test_calib_internal.py",                 # ≈ 180
    "test_kinectnet_experiment.py",           # ≈ 160
    "test_kinectnet_plan_search.py",          # ≈ 100
    "test_kinectnet_layout_prediction.py",    # ≈ 90
)


def pytest_collection_modifyitems(session, config, items):
    rank = {name: i for i, name in enumerate(HEAVY_MODULES_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))    # stable: the rest keep their order
