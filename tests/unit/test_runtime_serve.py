"""A node's worker executor goes on serving after a callback let an exception out: the error is
logged naming the exception, and the next callback runs (hp_ros.runtime.serve)."""

from __future__ import annotations

import threading
from typing import Any

import pytest

pytestmark = pytest.mark.ros


def test_a_callback_that_raises_is_logged_and_serving_goes_on(ros: Any) -> None:
    from rclpy.executors import MultiThreadedExecutor

    from hp_ros.runtime import serve

    node = ros.node("serve_test")
    lines: list[str] = []
    node.get_logger().error = lines.append
    done = threading.Event()
    calls: list[int] = []

    def callback() -> None:
        calls.append(1)
        if len(calls) == 1:
            guard.trigger()  # the next turn's work
            raise ValueError("a bad request")
        done.set()

    guard = node.create_guard_condition(callback)
    executor = MultiThreadedExecutor(num_threads=2, context=ros.context)
    ros.executor.remove_node(node)
    executor.add_node(node)
    guard.trigger()
    worker = threading.Thread(target=serve, args=(executor, node, done), daemon=True)
    worker.start()
    worker.join(timeout=30)
    executor.shutdown()
    assert not worker.is_alive() and len(calls) == 2
    assert lines == ["a callback raised ValueError: a bad request; still serving"]
