"""Shared pytest fixtures of hp-twin.

ROS 2 tests (marked ``@pytest.mark.ros``) use the ``ros`` fixture: a private rclpy Context
per test, in a ROS_DOMAIN_ID that no other test module on this machine holds at the same
time, with localhost-only discovery, plus bounded waiting helpers (no bare sleeps).

Without rclpy and the built hp_msgs (a python outside ``ros2_ws/env.sh``) the ros-marked
tests are skipped;
``ros2_ws/hp-twin test`` sets HP_TWIN_REQUIRE_ROS=1, and then they fail instead.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]



def _ros_import_error() -> str | None:
    """Why rclpy or the workspace's hp_msgs does not import here, or None when both do."""
    try:
        import rclpy  # noqa: F401

        from hp_msgs.msg import StrutParams  # noqa: F401  (a class: hp_msgs/ alone is a namespace package)
    except Exception as exc:  # ImportError, or a missing shared library (OSError)
        return f"{type(exc).__name__}: {exc}"
    return None


def _expected_s(item: pytest.Item) -> float:
    """The seconds a ``slow`` test takes here (its ``seconds``; 10 if it does not say), else 0."""
    mark = item.get_closest_marker("slow")
    return 0.0 if mark is None else float(mark.kwargs.get("seconds", 10.0))


def _longest_first(items: list[pytest.Item], workers: int) -> None:
    """Order ``items`` for ``workers`` workers of pytest-xdist's worksteal scheduling, which
    hands each worker a contiguous share of the collection and lets an idle one take the tail
    of another's: the modules with slow tests go to the front of the shares, longest first
    (their slow seconds summed), each to the share with the least slow time so far, so that no
    slow test is left for the end. A module's tests stay together and in order: its
    module-scoped fixtures are then set up once."""
    modules: dict[Path, list[pytest.Item]] = {}
    for item in items:
        modules.setdefault(item.path, []).append(item)
    seconds = {path: sum(_expected_s(i) for i in group) for path, group in modules.items()}
    slow = sorted((path for path in modules if seconds[path] > 0), key=lambda path: -seconds[path])
    if workers < 2 or not slow:
        return
    rest = [i for path, group in modules.items() if seconds[path] == 0 for i in group]
    shares: list[list[pytest.Item]] = [[] for _ in range(workers)]
    load = [0.0] * workers
    for path in slow:
        k = load.index(min(load))
        shares[k] += modules[path]
        load[k] += seconds[path]
    ordered: list[pytest.Item] = []
    for k in range(workers):
        size = (len(items) - len(ordered)) // (workers - k)  # what the scheduler sends this worker
        take = max(0, size - len(shares[k]))
        ordered += shares[k] + rest[:take]
        rest = rest[take:]
    items[:] = ordered + rest


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Put the slow tests where the workers share them (:func:`_longest_first`); skip
    ros-marked tests when rclpy or hp_msgs is missing, unless HP_TWIN_REQUIRE_ROS=1."""
    # The items a worker collects are the ones the controller schedules, in this order; xdist
    # sets a worker's own dist and numprocesses options to "no" and None, so its worker count
    # and the controller's command line say how the tests are shared.
    workerinput = getattr(config, "workerinput", None)
    if workerinput is not None and any("worksteal" in arg for arg in workerinput.get("mainargv", ())):
        _longest_first(items, int(workerinput["workercount"]))
    ros_items = [item for item in items if item.get_closest_marker("ros") is not None]
    if not ros_items or os.environ.get("HP_TWIN_REQUIRE_ROS") == "1":
        return  # required: a missing rclpy or hp_msgs then fails those tests at their import
    error = _ros_import_error()
    if error is None:
        return
    skip = pytest.mark.skip(reason=f"needs rclpy and the built hp_msgs ({error}); run ros2_ws/hp-twin test")
    for item in ros_items:
        item.add_marker(skip)


@pytest.fixture(scope="module")
def ros_domain_id(request: pytest.FixtureRequest) -> Iterator[int]:
    """A ROS_DOMAIN_ID held by this test module alone (on this machine) while it runs."""
    from hp_bringup.domain import TEST_DOMAINS, DomainLease

    lease = DomainLease(TEST_DOMAINS, request.module.__name__)
    try:
        yield lease.domain_id
    finally:
        lease.release()


@pytest.fixture
def ros_env(ros_domain_id: int, monkeypatch: pytest.MonkeyPatch) -> dict[str, str]:
    """Set the isolating ROS variables in os.environ; returns a copy for child processes."""
    monkeypatch.setenv("ROS_DOMAIN_ID", str(ros_domain_id))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.delenv("ROS_STATIC_PEERS", raising=False)
    monkeypatch.delenv("ROS_LOCALHOST_ONLY", raising=False)
    monkeypatch.setenv("RMW_IMPLEMENTATION", os.environ.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp"))
    return dict(os.environ)


@dataclass
class RosHarness:
    """One test's private rclpy world: a Context, an executor and the nodes made with it."""

    context: Any  # rclpy.context.Context
    domain_id: int
    env: dict[str, str]
    executor: Any  # rclpy.executors.SingleThreadedExecutor
    nodes: list[Any] = field(default_factory=list)

    def node(self, name: str, **kwargs: Any) -> Any:
        """Create a node in this test's context and add it to the executor."""
        from rclpy.node import Node

        node = Node(name, context=self.context, **kwargs)
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def spin_until(self, predicate: Callable[[], bool], timeout_s: float, what: str) -> float:
        """Spin the executor until ``predicate()`` is true; fail after ``timeout_s`` seconds.

        Returns the time waited [s]. ``what`` describes the awaited condition in the failure.
        """
        start = time.monotonic()
        if not self.spin_for(predicate, timeout_s):
            pytest.fail(f"timed out after {timeout_s:.1f} s waiting for {what}")
        return time.monotonic() - start

    def spin_for(self, predicate: Callable[[], bool], timeout_s: float) -> bool:
        """Spin the executor until ``predicate()`` is true or ``timeout_s`` passed; returns ``predicate()``."""
        deadline = time.monotonic() + timeout_s
        while not predicate():
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return False
            self.executor.spin_once(timeout_sec=min(0.05, remaining))
        return True

    def wait_future(self, future: Any, timeout_s: float, what: str) -> Any:
        """Spin until an rclpy future is done and return its result (bounded)."""
        self.spin_until(future.done, timeout_s, what)
        return future.result()


@pytest.fixture
def ros(ros_env: dict[str, str], ros_domain_id: int) -> Iterator[RosHarness]:
    """A private rclpy Context (initialised in this module's domain) for one test."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    context = Context()
    rclpy.init(context=context, domain_id=ros_domain_id)
    executor = SingleThreadedExecutor(context=context)
    harness = RosHarness(context=context, domain_id=ros_domain_id, env=ros_env, executor=executor)
    try:
        yield harness
    finally:
        for node in harness.nodes:
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=context)


@pytest.fixture
def twin(ros_env: dict[str, str], ros_domain_id: int) -> Iterator[Any]:
    """The twin's nodes in this process on a test clock (:class:`twin_harness.TwinHarness`)."""
    from twin_harness import twin_harness

    with twin_harness(ros_domain_id) as harness:
        yield harness


# ----------------------------------------------------------------------------- hp_msgs types
HP_MSGS_SRC = REPO_ROOT / "hp_msgs"
#: Part names of service and action types (rclpy: Interface.Request, ...; ros2msg: Name_Request).
INTERFACE_PARTS = {"srv": ("Request", "Response"), "action": ("Goal", "Result", "Feedback")}


def hp_msgs_type_names() -> list[str]:
    """Every message type of hp_msgs, from its source files: ``hp_msgs/msg/Type`` for each
    .msg and ``hp_msgs/srv/Name_Request`` ... / ``hp_msgs/action/Name_Goal`` ... for the
    parts of each .srv / .action."""
    names = [f"hp_msgs/msg/{p.stem}" for p in sorted(HP_MSGS_SRC.glob("msg/*.msg"))]
    for namespace, parts in INTERFACE_PARTS.items():
        for path in sorted(HP_MSGS_SRC.glob(f"{namespace}/*.{namespace}")):
            names.extend(f"hp_msgs/{namespace}/{path.stem}_{part}" for part in parts)
    return names


def pytest_generate_tests(metafunc: pytest.Metafunc) -> None:
    """A test taking ``hp_msgs_type`` runs once per hp_msgs message type (by name)."""
    if "hp_msgs_type" in metafunc.fixturenames:
        names = hp_msgs_type_names()
        metafunc.parametrize("hp_msgs_type", names, ids=names)


@pytest.fixture
def hp_msgs_class(hp_msgs_type: str) -> Any:
    """The generated rclpy class of the parametrised ``hp_msgs_type``."""
    from hp_bag.messages import message_class

    return message_class(hp_msgs_type)
