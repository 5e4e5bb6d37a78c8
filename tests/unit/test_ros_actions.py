"""hp_ros.actions.send_goal with a fake action client: an unanswered goal is sent again as a
new goal, a late acceptance of an earlier attempt is cancelled, and giving up names the action."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import pytest

from hp_ros.actions import send_goal


@dataclass
class FakeHandle:
    accepted: bool
    cancelled: int = 0

    def cancel_goal_async(self) -> None:
        self.cancelled += 1


@dataclass
class FakeFuture:
    """Done once ``answer`` is set; done callbacks run then (or at once if already done)."""

    answer: FakeHandle | None = None
    callbacks: list[Callable[[Any], None]] = field(default_factory=list)

    def done(self) -> bool:
        return self.answer is not None

    def result(self) -> FakeHandle | None:
        return self.answer

    def add_done_callback(self, callback: Callable[[Any], None]) -> None:
        if self.done():
            callback(self)
        else:
            self.callbacks.append(callback)

    def complete(self, handle: FakeHandle) -> None:
        self.answer = handle
        for callback in self.callbacks:
            callback(self)


class FakeClient:
    """Answers the goals whose attempt number (1-based) is in ``answered``, at once."""

    def __init__(self, answered: set[int]) -> None:
        self.answered = answered
        self.sent: list[tuple[Any, Any]] = []
        self.futures: list[FakeFuture] = []

    def send_goal_async(self, goal: Any, feedback_callback: Any = None) -> FakeFuture:
        self.sent.append((goal, feedback_callback))
        future = FakeFuture()
        if len(self.sent) in self.answered:
            future.complete(FakeHandle(accepted=True))
        self.futures.append(future)
        return future


def _wait(waited: list[float]) -> Callable[[FakeFuture, float], bool]:
    def wait(future: FakeFuture, timeout_s: float) -> bool:
        waited.append(timeout_s)
        return future.done()
    return wait


def test_an_answered_goal_is_sent_once() -> None:
    client = FakeClient({1})
    waited: list[float] = []
    said: list[str] = []
    handle = send_goal(client, "goal", "/sim/run_episode", _wait(waited), feedback_callback=print, log=said.append)
    assert handle.accepted and client.sent == [("goal", print)] and waited == [10.0] and said == []


def test_an_unanswered_goal_is_sent_again_and_a_late_acceptance_of_it_is_cancelled() -> None:
    client = FakeClient({3})
    waited: list[float] = []
    said: list[str] = []
    handle = send_goal(client, "goal", "/sim/run_episode", _wait(waited), answer_within_s=2.0, log=said.append)
    in_use = client.futures[2].answer
    assert in_use is not None and handle is in_use and len(client.sent) == 3 and waited == [2.0, 2.0, 2.0]
    assert said == [f"no answer to the goal on /sim/run_episode within 2 s (attempt {k} of 3); sending it again"
                    for k in (1, 2)]
    late_accepted, late_rejected = FakeHandle(accepted=True), FakeHandle(accepted=False)
    client.futures[0].complete(late_accepted)
    client.futures[1].complete(late_rejected)
    assert late_accepted.cancelled == 1 and late_rejected.cancelled == 0
    assert in_use.cancelled == 0  # the goal in use runs on


def test_no_answer_at_all_raises_naming_the_action_and_the_attempts() -> None:
    client = FakeClient(set())
    with pytest.raises(TimeoutError, match=r"no answer to the goal on /sim/run_episode in 2 attempts of 5 s each"):
        send_goal(client, "goal", "/sim/run_episode", _wait([]), attempts=2, answer_within_s=5.0)
    assert len(client.sent) == 2


def test_attempts_below_one_are_refused() -> None:
    with pytest.raises(ValueError, match=r"attempts = 0: must be at least 1"):
        send_goal(FakeClient({1}), "goal", "/sim/run_episode", _wait([]), attempts=0)
