"""One optimisation run over remote evaluators, as an explicit state object (no ROS).

The ROS optimiser node (:mod:`hp_ros.nodes.optimizer_node`) only wires this to services:
it reports which evaluators are ready, sends the work items :meth:`OptimisationRun.assign`
hands out, and delivers each answer. The run decides everything else::

    run = OptimisationRun(optimizer, config)
    run.start(now)                                  # phase "baseline": the baseline design first
    for item in run.assign(ready_workers, now):     # WorkItem: worker, token, shard, designs
        send(item)
    ...
    outcome = run.deliver(item, rows)               # rows: (RideMetrics of one run | None, payload)
    if outcome is not None: ...                     # a batch completed: progress, a new best
    run.worker_failed(worker)                       # its shard goes to another worker (item.previous)

Phases: ``waiting`` -> ``baseline`` -> ``generations`` -> ``done``. Every fitness is
:func:`hp_sim.scoring.assess` of the metrics the evaluators returned against the baseline
run's metrics, so with the same seed and road the result equals the library's
:func:`hp_optimizer.optimize.minimize` on :class:`hp_optimizer.problem.SuspensionProblem`,
however the work was spread.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hp_sim.config import SuspensionDesign, TwinConfig
from hp_sim.metrics import RideMetrics
from hp_sim.scoring import BASELINE, assess

from .base import Optimizer
from .dispatch import GenerationDispatch, Shard
from .problem import describe_design

PHASES = ("waiting", "baseline", "generations", "done")


@dataclass(frozen=True)
class WorkItem:
    """Rows ``shard.rows`` of the current batch (``designs``, (m, 6) SI) for ``worker``;
    ``token`` identifies the batch (an answer to an older batch is ignored); ``previous``:
    the worker that held this shard before and failed ('' for a first assignment)."""

    worker: str
    token: int
    shard: Shard
    designs: np.ndarray
    previous: str = ""


@dataclass(frozen=True)
class BatchOutcome:
    """A completed batch: the baseline (``generation`` -1) or a generation."""

    generation: int
    fitness: np.ndarray
    feasible: np.ndarray
    improved: bool
    best_x: np.ndarray
    best_fitness: float


@dataclass
class OptimisationRun:
    """See the module docstring. ``optimizer`` is a fresh ask/tell optimiser over the
    six-variable box; ``config`` the run and road every evaluation uses."""

    optimizer: Optimizer
    config: TwinConfig
    phase: str = "waiting"
    baseline: RideMetrics | None = None
    baseline_payload: Any = None
    best_payload: Any = None
    best_feasible: bool = False
    resubmitted: int = 0
    served: dict[str, int] = field(default_factory=dict)
    started_s: float | None = None
    failure: str = ""
    _dispatch: GenerationDispatch | None = None
    _x: np.ndarray | None = None
    _token: int = 0

    @property
    def done(self) -> bool:
        return self.phase == "done"

    @property
    def pending_rows(self) -> int:
        """Designs in the batch being evaluated (0 between batches)."""
        return 0 if self._x is None else int(self._x.shape[0])

    def start(self, now_s: float) -> None:
        """Leave ``waiting``: evaluate the baseline design first."""
        if self.phase != "waiting":
            raise RuntimeError(f"start: the run is already in phase {self.phase!r}")
        self.phase = "baseline"
        self.started_s = now_s
        self._start_batch(np.array([BASELINE.to_vector()]))

    def _start_batch(self, x: np.ndarray) -> None:
        self._token += 1
        self._x = x
        self._dispatch = None  # split when it is first assigned, over the workers ready then

    def assign(self, ready: list[str], now_s: float) -> list[WorkItem]:
        """Work for every ready worker that holds none (each holds at most one shard). A new
        batch is split into one shard per worker ready when it is first assigned."""
        items: list[WorkItem] = []
        if self._x is None or not ready:
            return items
        if self._dispatch is None:
            self._dispatch = GenerationDispatch(self._x.shape[0], len(ready))
        d = self._dispatch
        for worker in ready:
            if d.busy(worker):
                continue
            shard = d.next_shard()
            if shard is None:
                break
            d.assign(shard, worker, now_s)
            items.append(WorkItem(worker, self._token, shard, self._x[shard.rows], d.lost_by.get(shard.index, "")))
        return items

    def is_current(self, token: int) -> bool:
        return token == self._token and self._x is not None

    def worker_failed(self, worker: str) -> Shard | None:
        """``worker`` will not answer (it died, timed out, or its request failed): its
        shard goes back to the front of the queue. Returns that shard (None if it held none)."""
        shard = None if self._dispatch is None else self._dispatch.fail(worker)
        if shard is not None:
            self.resubmitted += 1
        return shard

    def busy_since(self, worker: str) -> float | None:
        """When ``worker`` was given its shard (None if it holds none)."""
        if self._dispatch is None:
            return None
        assignment = self._dispatch.in_flight.get(worker)
        return None if assignment is None else assignment.since_s

    def overdue(self, now_s: float, timeout_s: float) -> list[str]:
        return [] if self._dispatch is None else self._dispatch.overdue(now_s, timeout_s)

    def deliver(self, item: WorkItem, rows: list[tuple[RideMetrics | None, Any]]) -> BatchOutcome | None:
        """The answer to ``item``: per design, its metrics (one row; None when it was not
        simulated, a topped-out strut) and an opaque payload kept for the best design.
        Returns the outcome when this completed the batch (None otherwise, or for an
        answer to a batch already completed)."""
        d = self._dispatch
        if d is None or item.token != self._token:
            return None
        if not d.complete(item.shard.index, item.worker, rows):
            return None
        self.served[item.worker] = self.served.get(item.worker, 0) + len(rows)
        if not d.done:
            return None
        results, x = d.results(), self._x
        self._dispatch, self._x = None, None
        assert x is not None
        return self._finish_batch(x, results)

    def abort(self, why: str) -> None:
        self.failure = why
        self.phase = "done"
        self._dispatch, self._x = None, None

    def _finish_batch(self, x: np.ndarray, results: list[tuple[RideMetrics | None, Any]]) -> BatchOutcome | None:
        simulated = [m for m, _ in results if m is not None]
        metrics = RideMetrics.concatenate(simulated) if simulated else None
        if self.phase == "baseline":
            if metrics is None:
                self.abort("the baseline design could not be simulated (topped-out strut with this geometry)")
                return None
            self.baseline, self.baseline_payload = metrics, results[0][1]
            a = assess(x, metrics, metrics, self.config)
            self.phase = "generations"
            self._next_batch()
            return BatchOutcome(-1, a.fitness, np.asarray(metrics.feasible) & np.asarray(metrics.model_valid), False, x[0],
                                float(a.fitness[0]))
        assert self.baseline is not None
        a = assess(x, metrics, self.baseline, self.config)
        feasible = np.zeros(x.shape[0], dtype=bool)
        if metrics is not None:
            feasible[a.simulated] = np.asarray(metrics.feasible, dtype=bool) & np.asarray(metrics.model_valid, dtype=bool)
        o = self.optimizer
        before = o.f_best
        o.tell(a.fitness)
        k = int(np.argmin(a.fitness))
        improved = o.generation == 0 or a.fitness[k] < before
        if improved:
            self.best_payload = results[k][1]
            self.best_feasible = bool(feasible[k])
        outcome = BatchOutcome(o.generation, a.fitness, feasible, improved, o.x_best.copy(), float(o.f_best))
        self._next_batch()
        return outcome

    def _next_batch(self) -> None:
        if self.optimizer.done:
            self.phase = "done"
        else:
            self._start_batch(self.optimizer.ask())

    def best_design(self) -> SuspensionDesign:
        return SuspensionDesign.from_vector(self.optimizer.x_best)

    def result_record(self, now_s: float, **extra: Any) -> dict[str, Any]:
        """The run's outcome as JSON-ready data (non-finite floats as text): algorithm, budget,
        best design and fitness, history, evaluations per worker, re-submissions, wall time;
        ``extra`` entries are added as given (settings, metrics, events ...)."""
        o, res = self.optimizer, self.optimizer.result()
        record: dict[str, Any] = {
            "algorithm": res.algorithm, "population_size": o.pop_size, "generations": res.generations,
            "budget": res.budget, "evaluations": res.evaluations,
            "best": {"x": [float(v) for v in res.x_best], "names": list(SuspensionDesign.VECTOR_NAMES),
                     "design": describe_design(res.x_best), "fitness": res.f_best, "feasible": self.best_feasible},
            "history": {"evaluations": res.history.evaluations.tolist(), "best_fitness": res.history.best_fitness.tolist()},
            "evaluations_by_simulator": dict(sorted(self.served.items())),
            "resubmitted_shards": self.resubmitted,
            "wall_time_s": now_s - (self.started_s if self.started_s is not None else now_s),
        }
        for key, value in extra.items():
            if isinstance(value, dict) and isinstance(record.get(key), dict):
                record[key] = {**record[key], **value}
            else:
                record[key] = value
        return _finite(record)


def _finite(value: Any) -> Any:
    """Strict JSON: a non-finite float becomes its text ('inf', 'nan')."""
    if isinstance(value, float) and not math.isfinite(value):
        return repr(value)
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value
