"""The spreading of one generation over evaluators (pure bookkeeping, no ROS)."""

from __future__ import annotations

import numpy as np
import pytest

from hp_optimizer.dispatch import GenerationDispatch, split_rows


def test_split_rows_covers_every_row_once_in_order() -> None:
    for n in (1, 5, 20):
        for k in (1, 2, 3, 7, 50):
            parts = split_rows(n, k)
            assert len(parts) == min(n, k) and all(p.size for p in parts)
            assert np.concatenate(parts).tolist() == list(range(n))
            assert max(p.size for p in parts) - min(p.size for p in parts) <= 1
    with pytest.raises(ValueError):
        split_rows(0, 2)


def test_a_lost_workers_shard_is_resubmitted_and_results_come_back_in_row_order() -> None:
    d = GenerationDispatch(n_rows=5, n_shards=2)
    a = d.next_shard()
    assert a is not None
    d.assign(a, "A", now_s=0.0)
    b = d.next_shard()
    assert b is not None
    d.assign(b, "B", now_s=0.0)
    assert d.next_shard() is None and d.busy("A")
    with pytest.raises(ValueError):
        d.assign(b, "A", now_s=0.0)
    assert d.overdue(now_s=10.0, timeout_s=5.0) == ["A", "B"]
    assert d.fail("A") is a and d.resubmitted == 1 and d.lost_by == {a.index: "A"}  # who lost it, for the log
    assert d.next_shard() is a  # back at the front of the queue
    d.assign(a, "B2", now_s=1.0)
    assert d.complete(b.index, "B", [f"row{i}" for i in b.rows])
    assert not d.done
    assert d.complete(a.index, "B2", [f"row{i}" for i in a.rows])
    assert not d.complete(a.index, "A", ["late"] * a.rows.size)  # a late duplicate is ignored
    assert d.done and d.results() == [f"row{i}" for i in range(5)]
    assert d.fail("A") is None  # nothing left to resubmit
    with pytest.raises(ValueError, match="results for"):
        GenerationDispatch(2, 1).complete(0, "A", [1])
