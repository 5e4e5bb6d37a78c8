"""The main loop of every hp-twin node process: init, spin, clean shutdown, exit code.

:func:`run_node` is the body of every console script's ``main``:

* SIGINT and SIGTERM are handled here, not by rclpy: a signal asks the loop to stop, and the
  ROS context stays up until the node has wound down, so work in progress can still answer
  (an episode aborted by the shutdown sends its "simulator shutting down" result; nothing is
  published into a dead context);
* the node spins on rclpy's EventsExecutor (one thread, the lowest overhead per callback,
  for kHz streams); a node with a ``worker`` node gets a MultiThreadedExecutor for it in a
  second thread (``workers`` threads), for callbacks that run long;
* shutdown, on every exit path: ``node.stopping()`` (if it has one), then up to
  ``STOP_GRACE_S`` while ``node.busy()`` says work is still finishing, then
  ``node.final_report()`` (its last count of what it published, and a bounded wait until its
  subscribers acknowledged everything, so a recorder holds all of it), then the executors
  stop and their threads are joined, then ``node.close()``, the node is destroyed and rclpy
  shut down;
* exit code: 0 after a signal or a clean finish (the node sets ``finished``), 2 when the
  node refused its start-up parameters ("cannot start: <reason>" on one line), or the node's
  own ``exit_code``.
"""

from __future__ import annotations

import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

import rclpy
import rclpy.logging
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

__all__ = ["STOP_GRACE_S", "spin_once", "run_node"]

#: Longest wait for a node's work in progress to wind down after a signal [s].
STOP_GRACE_S = 5.0


def spin_once(executor: Any, timeout_s: float) -> None:
    """One executor turn. A callback interrupted by an external shutdown may make the
    EventsExecutor raise RuntimeError; that is the end of spinning, not an error."""
    try:
        executor.spin_once(timeout_sec=timeout_s)
    except RuntimeError:
        if rclpy.ok():
            raise


def run_node(make_node: Callable[[], Node], args: Sequence[str] | None, name: str, workers: int = 3) -> int:
    """Run one node process (see the module docstring); returns the exit code."""
    stop = threading.Event()

    def on_signal(signum: int, _frame: Any) -> None:
        stop.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    rclpy.init(args=list(sys.argv if args is None else args), signal_handler_options=SignalHandlerOptions.NO)
    node: Any = None
    code = 0
    try:
        try:
            node = make_node()
        except ValueError as err:  # a parameter or configuration the node refuses (ConfigError included)
            rclpy.logging.get_logger(name).error(f"cannot start: {err}")
            return 2
        code = _spin(node, stop, workers)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            close = getattr(node, "close", None)
            if close is not None:
                close()
            code = code or int(getattr(node, "exit_code", 0))
            node.destroy_node()
        rclpy.try_shutdown()
        for s, handler in previous.items():
            signal.signal(s, handler)
    return code


def _spin(node: Any, stop: threading.Event, workers: int) -> int:
    live = EventsExecutor()
    live.add_node(node)
    worker = getattr(node, "worker", None)
    pool = thread = None
    if isinstance(worker, Node):
        pool = MultiThreadedExecutor(num_threads=workers)
        pool.add_node(worker)
        thread = threading.Thread(target=pool.spin, name=f"{node.get_name()}-worker", daemon=True)
        thread.start()
    try:
        while not stop.is_set() and rclpy.ok() and not getattr(node, "finished", False):
            spin_once(live, 0.1)
        stopping = getattr(node, "stopping", None)
        if stopping is not None:
            stopping()
        busy = getattr(node, "busy", None)
        deadline = time.monotonic() + STOP_GRACE_S
        while busy is not None and busy() and time.monotonic() < deadline and rclpy.ok():
            spin_once(live, 0.05)
        final = getattr(node, "final_report", None)
        if final is not None and rclpy.ok():
            final()
    finally:
        if pool is not None:
            pool.shutdown(timeout_sec=STOP_GRACE_S)
        if thread is not None:
            thread.join(timeout=2 * STOP_GRACE_S)  # no executor thread may touch the entities destroyed next
        live.shutdown()
    return int(getattr(node, "exit_code", 0))
