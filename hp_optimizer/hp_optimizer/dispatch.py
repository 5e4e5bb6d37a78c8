"""Spreading one generation's candidates over several evaluators (pure bookkeeping).

The ROS optimiser node sends a generation to every simulator it has found; this module
decides who gets which rows and what to re-send when one disappears, and knows nothing
about ROS::

    d = GenerationDispatch(n_rows=20, n_shards=2)
    shard = d.next_shard()              # rows 0..9
    d.assign(shard, "/sim_a/evaluate_batch", now_s)
    ...
    d.fail("/sim_a/evaluate_batch")     # its shard goes back to the queue (lost_by remembers who)
    d.complete(shard.index, "/sim_b/evaluate_batch", results)   # results: one per row
    if d.done: rows = d.results()       # in row order

Each worker holds at most one shard at a time. Results are accepted once per shard (a
late answer from a worker given up on is ignored if another already delivered it);
since an evaluation does not depend on which worker ran it or with which other rows, the
assembled generation is the same however the work was spread.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np


def split_rows(n_rows: int, n_shards: int) -> list[np.ndarray]:
    """``n_shards`` contiguous, nearly equal index ranges covering 0..n_rows-1 (none empty)."""
    if n_rows < 1:
        raise ValueError(f"n_rows = {n_rows}: expected >= 1")
    if n_shards < 1:
        raise ValueError(f"n_shards = {n_shards}: expected >= 1")
    k = min(n_shards, n_rows)
    return [part for part in np.array_split(np.arange(n_rows), k)]


@dataclass(frozen=True)
class Shard:
    """Rows ``rows`` of the generation, the ``index``-th piece."""

    index: int
    rows: np.ndarray


@dataclass
class _Assignment:
    shard: Shard
    since_s: float


@dataclass
class GenerationDispatch:
    """Which worker evaluates which shard of one generation; see the module docstring."""

    n_rows: int
    n_shards: int
    shards: list[Shard] = field(init=False)
    queue: list[int] = field(init=False)
    in_flight: dict[str, _Assignment] = field(init=False, default_factory=dict)
    resubmitted: int = field(init=False, default=0)
    served: dict[str, int] = field(init=False, default_factory=dict)
    lost_by: dict[int, str] = field(init=False, default_factory=dict)  # shard index -> the worker that failed it last

    def __post_init__(self) -> None:
        self.shards = [Shard(i, rows) for i, rows in enumerate(split_rows(self.n_rows, self.n_shards))]
        self.queue = [s.index for s in self.shards]
        self._results: dict[int, list[Any]] = {}

    @property
    def done(self) -> bool:
        return len(self._results) == len(self.shards)

    def busy(self, worker: str) -> bool:
        return worker in self.in_flight

    def next_shard(self) -> Shard | None:
        """The next shard waiting for a worker (None when every shard is out or done)."""
        while self.queue:
            index = self.queue[0]
            if index in self._results:
                self.queue.pop(0)
                continue
            return self.shards[index]
        return None

    def assign(self, shard: Shard, worker: str, now_s: float) -> None:
        if worker in self.in_flight:
            raise ValueError(f"worker {worker!r} already evaluates shard {self.in_flight[worker].shard.index}")
        if self.queue and self.queue[0] == shard.index:
            self.queue.pop(0)
        elif shard.index in self.queue:
            self.queue.remove(shard.index)
        self.in_flight[worker] = _Assignment(shard, now_s)

    def complete(self, shard_index: int, worker: str, results: Sequence[Any]) -> bool:
        """Record the results of a shard (one per row, in row order). Returns False when
        that shard was already complete (a duplicate answer) and ignores it."""
        assignment = self.in_flight.get(worker)
        if assignment is not None and assignment.shard.index == shard_index:
            del self.in_flight[worker]
        if shard_index in self._results:
            return False
        rows = self.shards[shard_index].rows
        if len(results) != rows.size:
            raise ValueError(f"shard {shard_index}: {len(results)} results for {rows.size} rows")
        self._results[shard_index] = list(results)
        self.served[worker] = self.served.get(worker, 0) + rows.size
        return True

    def fail(self, worker: str) -> Shard | None:
        """The worker will not answer (it died, timed out, or refused): its shard goes back
        to the front of the queue. Returns that shard, if it had one."""
        assignment = self.in_flight.pop(worker, None)
        if assignment is None or assignment.shard.index in self._results:
            return None
        self.queue.insert(0, assignment.shard.index)
        self.resubmitted += 1
        self.lost_by[assignment.shard.index] = worker
        return assignment.shard

    def overdue(self, now_s: float, timeout_s: float) -> list[str]:
        """Workers whose shard has been out longer than ``timeout_s``."""
        return [w for w, a in self.in_flight.items() if now_s - a.since_s > timeout_s]

    def results(self) -> list[Any]:
        """Every row's result, in row order (only when :attr:`done`)."""
        if not self.done:
            raise ValueError(f"generation incomplete: {len(self._results)} of {len(self.shards)} shards")
        out: list[Any] = [None] * self.n_rows
        for index, values in self._results.items():
            for row, value in zip(self.shards[index].rows, values):
                out[int(row)] = value
        return out
