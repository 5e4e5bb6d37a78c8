"""The process frame of the recorder and the player: signals, rclpy, one node, clean exit.

    with ros_process(argv, "hp_recorder") as (node, stop):
        while not stop.is_set():
            ...
    # the node is destroyed and rclpy shut down on every exit path; stop.reason says why

SIGINT and SIGTERM set ``stop`` (and ``stop.reason``, the signal's name) instead of
interrupting the process, so the caller finishes its file (or its pass) and exits 0.
rclpy is imported when the frame is entered, so the modules that use it import without ROS.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any

__all__ = ["Stop", "split_ros_args", "ros_process"]


def split_ros_args(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """(the program's own arguments, the ROS arguments) of a command line.

    The ROS arguments are every ``--ros-args ... [--]`` section (what ``ros2 run`` passes on);
    everything else is the program's, ``FROM:=TO`` tokens included (rclpy would otherwise
    take those for legacy remapping rules)."""
    ours: list[str] = []
    ros: list[str] = []
    inside = False
    for token in argv:
        if token == "--ros-args":
            inside = True
            ros.append(token)
        elif inside and token == "--":
            inside = False
            ros.append(token)
        elif inside:
            ros.append(token)
        else:
            ours.append(token)
    return ours, ros


class Stop(threading.Event):
    """An Event with the reason it was set (a signal name, "duration", ...)."""

    reason: str = ""

    def set_because(self, reason: str) -> None:
        self.reason = self.reason or reason
        self.set()


@contextmanager
def ros_process(argv: Sequence[str], node_name: str) -> Iterator[tuple[Any, Stop]]:
    """rclpy initialised with the ``--ros-args`` of ``argv``, one node, signal handling."""
    import rclpy
    from rclpy.node import Node
    from rclpy.signals import SignalHandlerOptions

    stop = Stop()

    def on_signal(signum: int, _frame: Any) -> None:
        stop.set_because(signal.Signals(signum).name)

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    ours, ros = split_ros_args(argv)
    rclpy.init(args=[*ours[:1], *ros], signal_handler_options=SignalHandlerOptions.NO)
    node = None
    try:
        node = Node(node_name)
        yield node, stop
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        for s, handler in previous.items():
            signal.signal(s, handler)
