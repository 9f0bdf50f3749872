"""The search on Dask: a local cluster of two workers ranks exactly as the serial run, an
unreachable scheduler and a cluster of no workers are clear errors, and the evaluator scatters
the problem once and gives the results in the candidates' order."""
from __future__ import annotations

import pytest

from planner.errors import SchedulerError
from planner.search import SearchConstraints, SearchProblem, evaluate_candidate, evaluations, search_layouts

CAR = SearchProblem("car", SearchConstraints(5))      # as in test_search.py


def test_a_local_dask_cluster_of_two_workers_ranks_exactly_as_the_serial_run():
    from planner.dask_search import dask_evaluator, local_client
    serial = search_layouts(CAR, population=8, generations=3, seed=3)
    client = local_client(2)
    try:
        assert len(client.scheduler_info()["workers"]) == 2
        dask = search_layouts(CAR, evaluate=dask_evaluator(client, CAR), population=8, generations=3, seed=3)
    finally:
        client.close()
        client.cluster.close()
    assert serial.evaluated == dask.evaluated == evaluations(8, 3)
    assert [r.index for r in serial.ranked] == [r.index for r in dask.ranked]
    assert [r.coverage for r in serial.ranked] == [r.coverage for r in dask.ranked]
    assert [r.violations for r in serial.ranked] == [r.violations for r in dask.ranked]


def test_an_unreachable_scheduler_is_a_clear_error():
    from planner import dask_search
    old = dask_search.CONNECT_TIMEOUT_S
    dask_search.CONNECT_TIMEOUT_S = 2
    try:
        with pytest.raises(dask_search.SchedulerError, match="cannot reach the Dask scheduler at 'tcp://127.0.0.1:9'"):
            dask_search.connect("tcp://127.0.0.1:9")
    finally:
        dask_search.CONNECT_TIMEOUT_S = old


def test_a_cluster_of_no_workers_is_refused_before_it_starts():
    from planner.dask_search import local_client
    with pytest.raises(SchedulerError, match=r"^local Dask cluster: expected at least 1 worker, found 0$"):
        local_client(0)


class _Client:
    """What dask_evaluator asks of a client, recorded; results as the candidates' names."""

    def __init__(self):
        self.calls = []

    def scatter(self, obj, broadcast, hash):
        self.calls.append(("scatter", obj, broadcast))
        return "future of the problem"

    def map(self, func, problems, cands, pure):
        self.calls.append(("map", func, list(problems), list(cands), pure))
        return [f"future of {c}" for c in cands]

    def gather(self, futures):
        return [f.removeprefix("future of ") for f in futures]


def test_the_evaluator_scatters_the_problem_once_and_keeps_the_candidates_order():
    from planner.dask_search import dask_evaluator
    client = _Client()
    evaluate = dask_evaluator(client, CAR)
    assert evaluate(["c2", "c0", "c1"]) == ["c2", "c0", "c1"] and evaluate(["c3"]) == ["c3"]
    assert client.calls[0] == ("scatter", CAR, True)
    assert [c[0] for c in client.calls] == ["scatter", "map", "map"]          # once, not per generation
    assert client.calls[1] == ("map", evaluate_candidate, ["future of the problem"] * 3, ["c2", "c0", "c1"], False)
