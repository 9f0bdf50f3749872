"""Shared fixtures: renderers are costly to build (their reference image), so share them.

Also the recorder that ``bench/seed_spread.py`` reads: with ``KINECTNET_MARGINS=DIR`` every
passing assert's explanation (the values pytest shows for a failing one) is appended to
``DIR/margins-<worker>.jsonl``, so the spread of each asserted figure over seeds can be tabled
against its bound without a second copy of the tests.
"""
import json
import os

# A pytest-xdist worker shares the cores with the others: one thread each per core share, set
# before the libraries start their pools (calib.cpu_dispatch.THREADS_ENV).
if os.environ.get("PYTEST_XDIST_WORKER_COUNT") and "KINECTNET_THREADS" not in os.environ:
    os.environ["KINECTNET_THREADS"] = str(max(1, (os.cpu_count() or 1) // int(os.environ["PYTEST_XDIST_WORKER_COUNT"])))

# The suite renders on the CPU, where a GPU is present too: its fingerprints and bounds are the LLVM
# variant's (sim.mitsuba_backend; KINECTNET_VARIANT=cuda_ad_rgb runs it on the GPU on purpose).
os.environ.setdefault("KINECTNET_VARIANT", "llvm_ad_rgb")

import calib  # noqa: E402,F401  (before NumPy: it pins the libraries' CPU dispatch, calib.cpu_dispatch)
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from scenes.paper_rig import paper_kinect, paper_rig  # noqa: E402
from tests.seeds import seed_offset  # noqa: E402


#: The modules that hold a worker longest (seconds under `make test`, this machine, 2026-12-17),
#: sent to the workers first: `--dist loadfile` hands out whole modules in collection order, and
#: a long one that starts last keeps one worker busy while the other has nothing left to do.
#: (The real-time streaming checks run after, alone: the Makefile's `test`.)
SLOW_FIRST = ("tests/kinectnet/test_network.py",              # ≈ 300
              "tests/kinectnet/test_technician_path.py",      # ≈ 170
              "tests/kinectnet/test_experiment.py",           # ≈ 180
              "tests/calib/test_internal.py",                 # ≈ 150
              "tests/calib/test_network_calibration.py",      # ≈ 100
              "tests/planner/test_prediction.py",    # ≈ 80
              "tests/kinectnet/test_rig_capture.py",          # ≈ 70
              "tests/planner/test_search.py")          # ≈ 50


def pytest_collection_modifyitems(session, config, items):
    rank = {m: i for i, m in enumerate(SLOW_FIRST)}
    items.sort(key=lambda item: rank.get(item.nodeid.split("::", 1)[0], len(rank)))   # stable: the rest as collected


def pytest_report_header(config):
    off = seed_offset()
    return [f"kinectnet: seed offset {off} (KINECTNET_SEED_OFFSET)"] if off else []


def _record(rec: dict) -> None:
    folder = os.environ.get("KINECTNET_MARGINS")
    worker = os.environ.get("PYTEST_XDIST_WORKER", "main")
    with open(os.path.join(folder, f"margins-{worker}.jsonl"), "a", encoding="utf-8") as f:
        f.write(json.dumps({**rec, "offset": seed_offset()}) + "\n")


def pytest_assertion_pass(item, lineno, orig, expl):
    if os.environ.get("KINECTNET_MARGINS"):
        _record({"nodeid": item.nodeid, "lineno": lineno, "orig": orig, "expl": expl[:4000]})


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item, call):
    """A failing assert's values too (the pass hook sees only those that pass)."""
    report = yield
    exc = call.excinfo
    if os.environ.get("KINECTNET_MARGINS") and exc is not None and exc.errisinstance(AssertionError):
        entries = [e for e in exc.traceback if str(e.path).endswith(".py") and "/tests/" in str(e.path)]
        lines = str(exc.value).splitlines()
        expl = next((ln[len("assert "):] for ln in lines if ln.startswith("assert ")), "")
        if entries and expl:
            _record({"nodeid": item.nodeid, "lineno": entries[-1].lineno + 1,
                     "orig": entries[-1].statement.getsource().strip()
                     if hasattr(entries[-1].statement, "getsource") else str(entries[-1].statement).strip(),
                     "expl": expl, "failed": True})
    return report


@pytest.fixture(scope="session")
def k1():
    return paper_kinect("K1")


@pytest.fixture(scope="session")
def paper_overlaps():
    """The paper's rig and its overlap graph (found once: ≈ 6 s of board draws)."""
    from kinectnet.network import overlap_pairs
    rig = paper_rig()
    return rig, overlap_pairs(rig)


@pytest.fixture(scope="session")
def renderer_k1(k1):
    from sim.renderer import KinectRenderer
    r = KinectRenderer(k1, name="K1")
    _ = r.matcher  # render the chip's reference once
    return r


def centroid(mask: np.ndarray) -> np.ndarray:
    ys, xs = np.nonzero(mask)
    return np.array([xs.mean(), ys.mean()])
