"""The optimisation run state object (no ROS): driven by in-process workers, with a worker that
dies and late answers, it ends with exactly the library's minimize() result."""

from __future__ import annotations

import numpy as np
import pytest

from hp_optimizer.optimize import make_optimizer, minimize
from hp_optimizer.problem import BOUNDS_SI, SuspensionProblem
from hp_optimizer.run import OptimisationRun, WorkItem
from hp_sim.config import RunConfig, SuspensionDesign, TwinConfig
from hp_sim.metrics import evaluate_designs
from hp_sim.model import topped_out
from hp_sim.road import iso8608_road

CFG = TwinConfig(run=RunConfig(duration_s=2.0, warmup_s=0.5))
POP, GENS = 6, 3


@pytest.fixture(scope="module")
def road():
    return iso8608_road(CFG.road, CFG.vehicle, CFG.run)


def _answer(item: WorkItem, road) -> list:
    """What a simulator returns for a work item: metrics per design (None if topped out)."""
    top = np.asarray(topped_out(item.designs, CFG.vehicle, CFG.strut).any(axis=1), dtype=bool)
    rows = []
    for x, t in zip(item.designs, top):
        rows.append((None, "topped") if t else
                    (evaluate_designs(x, road.elevation_m, CFG.vehicle, CFG.strut, CFG.run), tuple(x)))
    return rows


def _run() -> OptimisationRun:
    return OptimisationRun(make_optimizer("koa", BOUNDS_SI, pop_size=POP, budget=POP * (1 + GENS), seed=3), CFG)


def test_a_run_over_two_workers_with_a_failure_equals_minimize(road) -> None:
    run = _run()
    assert run.assign(["A", "B"], 0.0) == []  # nothing before start
    run.start(0.0)
    outcomes, now, failed_once = [], 0.0, False
    late: WorkItem | None = None
    while not run.done:
        now += 1.0
        items = run.assign(["A", "B"], now)
        if run.phase == "generations" and not failed_once and len(items) == 2:
            failed_once = True
            lost = run.worker_failed("A")  # its shard goes back to the queue ...
            late = items[0]
            assert lost is late.shard and run.worker_failed("A") is None  # (once)
            items = run.assign(["B2"], now) + items[1:]  # ... and to another worker, which is told whose it was
            assert [(i.worker, i.previous) for i in items] == [("B2", "A"), ("B", "")]
            np.testing.assert_array_equal(items[0].designs, late.designs)
        for item in items:
            out = run.deliver(item, _answer(item, road))
            if out is not None:
                outcomes.append(out)
        if failed_once and late is not None:
            assert run.deliver(late, _answer(late, road)) is None  # a late duplicate changes nothing
            late = None
    problem = SuspensionProblem(CFG, road)
    lib = minimize(problem.evaluate, BOUNDS_SI, "koa", budget=POP * (1 + GENS), seed=3, pop_size=POP)
    res = run.optimizer.result()
    np.testing.assert_array_equal(res.x_best, lib.x_best)
    assert res.f_best == lib.f_best and res.history.best_fitness.tolist() == lib.history.best_fitness.tolist()
    assert [o.generation for o in outcomes] == [-1, *range(GENS + 1)]
    assert outcomes[0].best_fitness == pytest.approx(1.0, abs=1e-12)  # the baseline against itself
    assert run.resubmitted == 1 and sum(run.served.values()) == 1 + POP * (1 + GENS)
    assert run.best_payload == tuple(res.x_best)  # the best design's own answer is kept


def test_a_baseline_that_cannot_be_simulated_aborts_the_run(road) -> None:
    run = _run()
    run.start(0.0)
    (item,) = run.assign(["A"], 0.0)
    assert np.array_equal(item.designs[0], SuspensionDesign().to_vector())
    assert run.deliver(item, [(None, "topped")]) is None
    assert run.done and "baseline" in run.failure
    with pytest.raises(RuntimeError, match="already in phase"):
        run.start(1.0)


def test_an_overdue_worker_is_named_and_stale_tokens_are_ignored(road) -> None:
    run = _run()
    run.start(0.0)
    (item,) = run.assign(["A", "B"], 0.0)  # the baseline is one design: one shard
    assert run.overdue(10.0, 5.0) == ["A"] and run.busy_since("A") == 0.0 and run.busy_since("B") is None
    assert run.pending_rows == 1 and run.is_current(item.token)
    run.deliver(item, _answer(item, road))
    assert not run.is_current(item.token) and run.phase == "generations"
    assert run.deliver(item, _answer(item, road)) is None
