"""The optimiser's simulator dispatch without processes: a fake node's graph, clients and
heartbeat events drive :class:`hp_ros.nodes.dispatch.SimulatorDispatch`; every loss sends
the designs on at once, re-admission follows the evidence, and the log says what happened."""

from __future__ import annotations

import time
from types import SimpleNamespace
from typing import Any

import pytest

from hp_optimizer.optimize import make_optimizer
from hp_optimizer.problem import BOUNDS_SI
from hp_optimizer.run import OptimisationRun
from hp_sim.config import TwinConfig

pytestmark = pytest.mark.ros

A, B = "/a/evaluate_batch", "/b/evaluate_batch"


class _Future:
    def __init__(self) -> None:
        self.callbacks: list[Any] = []
        self.response: Any = None

    def add_done_callback(self, callback: Any) -> None:
        self.callbacks.append(callback)

    def result(self) -> Any:
        return self.response

    def answer(self, response: Any) -> None:
        self.response = response
        for callback in self.callbacks:
            callback(self)


class _Client:
    def __init__(self) -> None:
        self.sent: list[tuple[Any, _Future]] = []

    def service_is_ready(self) -> bool:
        return True

    def call_async(self, request: Any) -> _Future:
        self.sent.append((request, _Future()))
        return self.sent[-1][1]


class _Node:
    """The parts of rclpy's Node the dispatch uses: a graph of services and heartbeats."""

    def __init__(self, services: set[str]) -> None:
        from rclpy.duration import Duration

        self.services = services
        self.clients: dict[str, _Client] = {}
        self.heartbeats: dict[str, Any] = {}  # topic -> the watch's event callbacks
        self.lines: list[str] = []
        self._offer = SimpleNamespace(qos_profile=SimpleNamespace(liveliness_lease_duration=Duration(seconds=2.0)))

    def get_service_names_and_types(self) -> list[tuple[str, list[str]]]:
        return [(name, ["hp_msgs/srv/EvaluateBatch"]) for name in sorted(self.services)]

    def create_client(self, _type: Any, name: str) -> _Client:
        self.clients[name] = _Client()
        return self.clients[name]

    def get_publishers_info_by_topic(self, topic: str) -> list[Any]:
        return [self._offer] if topic.replace("heartbeat", "evaluate_batch") in self.services else []

    def create_subscription(self, _type: Any, topic: str, _callback: Any, _qos: Any, event_callbacks: Any) -> Any:
        self.heartbeats[topic] = event_callbacks
        # (never matched here: a heartbeat is alive by its events alone, not by the dispatch's
        # fallback for a first event that never comes, which counts wall time)
        return SimpleNamespace(topic=topic, get_publisher_count=lambda: 0, qos_profile=self._offer.qos_profile)

    def destroy_subscription(self, _subscription: Any) -> None:
        pass

    def destroy_client(self, _client: Any) -> None:
        pass

    def get_logger(self) -> Any:
        return SimpleNamespace(info=self.lines.append, warning=self.lines.append)

    def now_s(self) -> float:
        return 0.0

    def liveliness(self, service: str, alive: int, died: int = 0) -> None:
        event = SimpleNamespace(alive_count=alive, not_alive_count_change=died)
        self.heartbeats[service.replace("evaluate_batch", "heartbeat")].liveliness(event)


def _dispatch(node: Any) -> tuple[Any, OptimisationRun, list[Any], list[str]]:
    from hp_msgs.msg import RunSettings
    from hp_ros.nodes.dispatch import SimulatorDispatch

    run = OptimisationRun(make_optimizer("koa", BOUNDS_SI, pop_size=4, budget=8, seed=1), TwinConfig())
    answers: list[Any] = []
    warnings: list[str] = []
    d = SimulatorDispatch(node, run, RunSettings(), "", lambda item, response: answers.append((item, response)),
                          warnings.append)
    return d, run, answers, warnings


def test_a_dead_simulators_designs_go_to_an_idle_one_at_once_and_a_restart_is_readmitted() -> None:
    node = _Node({A, B})
    d, run, _, warnings = _dispatch(node)
    d.discover()
    assert node.lines == [f"simulator {A} found; waiting for its heartbeat", f"simulator {B} found; waiting for its heartbeat"]
    assert d.ready() == []  # found is not alive
    node.liveliness(A, 1)
    node.liveliness(B, 1)
    assert d.ready() == [A, B] and node.lines[-1] == f"simulator {B} alive"
    now = time.monotonic()  # (the dispatch's clock: a loss re-submits at once, stamped now)
    run.start(now)
    d.tick(now, 120.0)  # the baseline: one design, to the first simulator
    assert len(node.clients[A].sent) == 1 and not node.clients[B].sent
    node.liveliness(A, 0, died=1)
    assert node.lines[-1] == f"simulator {A} died (liveliness lost) with 1 design in flight; re-submitted to {B}"
    assert len(node.clients[B].sent) == 1 and d.ready() == [B] and run.resubmitted == 1
    assert warnings == [f"simulator {A} died (liveliness lost)"]
    node.liveliness(A, 1)  # restarted under the same name
    assert node.lines[-1] == f"simulator {A} alive again: re-admitted" and d.ready() == [A, B]
    # the other one alive but silent: it loses the designs, and is used again once it answers
    d.tick(now + 121.0, 120.0)
    assert node.lines[-1] == (f"simulator {B} did not answer within 120 s with 1 design in flight; re-submitted to {A}; "
                              "it is used again once it answers")
    assert d.ready() == [A] and len(node.clients[A].sent) == 2
    node.clients[B].sent[0][1].answer("late")
    assert node.lines[-1] == f"simulator {B} answered after all: re-admitted" and d.ready() == [A, B]


def test_with_none_alive_the_designs_wait_and_the_log_says_where_they_went() -> None:
    node = _Node({A})
    d, run, answers, _ = _dispatch(node)
    d.discover()
    node.liveliness(A, 1)
    now = time.monotonic()
    run.start(now)
    d.tick(now, 120.0)
    node.liveliness(A, 0, died=1)
    assert node.lines[-1] == f"simulator {A} died (liveliness lost) with 1 design in flight; its shard waits for a " \
                             "simulator (none alive)"
    node.services.add(B)  # a new simulator
    d.discover()
    d.tick(now + 1.0, 120.0)
    assert not node.clients[B].sent  # not before its heartbeat is alive
    node.liveliness(B, 1)
    d.tick(now + 2.0, 120.0)
    assert node.lines[-1] == f"simulator {B} took over the 1 design of {A}" and len(node.clients[B].sent) == 1
    node.clients[B].sent[0][1].answer("metrics")  # handed to the node (which would deliver it to the run)
    assert [(item.worker, item.previous, response) for item, response in answers] == [(B, A, "metrics")]
    node.services.discard(B)  # a clean stop before the run took that answer: heartbeat, then service, leave the graph
    node.liveliness(B, 0)
    d.discover()
    assert node.lines[-2:] == [f"simulator {B} stopped (its heartbeat left the graph) with 1 design in flight; its "
                               "shard waits for a simulator (none alive)", f"simulator {B} left the ROS graph; it held no work"]
    assert [e["event"] for e in d.events] == ["found", "alive", "lost", "found", "alive", "resubmitted", "lost", "lost"]
