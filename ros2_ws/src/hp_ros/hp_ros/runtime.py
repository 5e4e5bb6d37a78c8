"""The main loop of every hp-twin node process: init, spin, clean shutdown, exit code.

:func:`run_node` is the body of every console script's ``main``; the node is a
:class:`hp_ros.twin_node.TwinNode`, whose hooks it calls:

* SIGINT and SIGTERM are handled here (:func:`hp_bag.process.stop_signals`), not by rclpy: a
  signal asks the loop to stop, and the ROS context stays up until the node has wound down,
  so work in progress can still answer (an episode aborted by the shutdown sends its
  "simulator shutting down" result; nothing is published into a dead context);
* the node spins on rclpy's EventsExecutor (one thread, the lowest overhead per callback,
  for kHz streams); a node with a ``worker`` node gets a MultiThreadedExecutor for it in a
  second thread (``workers`` threads), for callbacks that run long; a callback that raises
  is logged and that thread goes on serving (:func:`serve`), it never dies silently;
* shutdown, on every exit path: ``node.stopping()``, then up to ``STOP_GRACE_S`` while
  ``node.busy()`` says work is still finishing, then ``node.final_report()`` (its last count
  of what it published, and a bounded wait until its subscribers acknowledged everything, so
  a recorder holds all of it), then the executors stop and their threads are joined, then
  ``node.close()``, the node is destroyed and rclpy shut down;
* a stop watchdog (:class:`hp_bag.process.StopWatchdog`) ends a process still alive
  ``STOP_WATCHDOG_S`` after the first signal, with the stacks of its threads in its log: with
  the node's own exit code if only the ROS teardown (destroying the node, shutting rclpy
  down) was left, its work, final report and ``close()`` done (the log says so), else with
  :data:`hp_bag.process.STUCK_EXIT_CODE`;
* a process started behind a launching job's start gate (:func:`hp_bag.process.pass_start_gate`)
  waits there, its modules loaded, before rclpy.init, and ends with 0 if the job refuses;
* ``--help`` (before any ``--ros-args``) prints the node's description and its parameter
  table (name, default, unit, allowed values, read-only) and exits 0 without starting ROS;
* exit code: 0 after a signal or a clean finish (the node sets ``finished``), 2 when the node
  cannot start ("<name>: cannot start: <reason>" on one line: an argument rclpy cannot parse,
  a missing or malformed ``--params-file``, a parameter value the node refuses, a parameter
  given that the node does not have), or the node's own ``exit_code``.

Times here are wall-clock bounds on the process's own shutdown (a grace, a watchdog): they
are not the twin's time, which every node keeps by its ROS clock.
"""

from __future__ import annotations

import inspect
import os
import re
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

import rclpy
import rclpy.logging
import yaml
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from hp_bag.process import StopWatchdog, pass_start_gate, split_ros_args, stop_signals

from .params import ParameterSpec
from .twin_node import TwinNode

__all__ = ["STOP_GRACE_S", "STOP_WATCHDOG_S", "spin_once", "serve", "run_node"]

#: Longest wait for a node's work in progress to wind down after a signal [s].
STOP_GRACE_S = 5.0
#: A node process still alive this long after its first stop signal is ended by its watchdog
#: [s]: past the grace and the final report's acknowledgement wait (5 s each), before
#: hp-launch's SIGABRT (18 s) and the tests' bound (20 s).
STOP_WATCHDOG_S = 14.0


def spin_once(executor: Any, timeout_s: float) -> None:
    """One executor turn. A callback interrupted by an external shutdown may make the
    EventsExecutor raise RuntimeError; that is the end of spinning, not an error."""
    try:
        executor.spin_once(timeout_sec=timeout_s)
    except RuntimeError:
        if rclpy.ok():
            raise


def serve(executor: Any, node: Node, done: threading.Event) -> None:
    """Spin ``executor`` until ``done`` is set or the context shuts down; an exception a
    callback let out (each should answer its request itself) is logged as an error of
    ``node`` and spinning goes on, so one bad request cannot leave the node's services
    unanswered for good."""
    while rclpy.ok(context=node.context) and not done.is_set():
        try:
            executor.spin_once(timeout_sec=0.1)
        except Exception as err:  # the callback's request is lost; the next ones are served
            if not rclpy.ok(context=node.context) or done.is_set():
                return
            node.get_logger().error(f"a callback raised {type(err).__name__}: {err}; still serving")


def help_text(make_node: Callable[[], TwinNode], name: str, parameters: Sequence[ParameterSpec]) -> str:
    """What ``<node> --help`` prints: the node's description and its parameter table."""
    module = sys.modules.get(getattr(make_node, "__module__", ""))
    about = (inspect.getdoc(module) or inspect.getdoc(make_node) or "").split("\n\n")[0].replace("\n", " ")
    lines = [f"usage: {name} [--help] [--ros-args [-p NAME:=VALUE]... [--params-file FILE]... [-r FROM:=TO]...]", "",
             about, "", "parameters (-p NAME:=VALUE or a --params-file at start; `ros2 param set` at run time unless "
             "read-only):"]
    for spec in parameters:
        flags = " (read-only)" if spec.read_only else ""
        lines.append(f"  {spec.name} = {spec.default!r}{flags}")
        lines.append(f"      {spec.description()}")
    return "\n".join(lines)


def _rcl_reason(err: Exception) -> str:
    """An rcl error without the C source locations (``, at /path/file.c:123``)."""
    text = re.sub(r",? at \S+\.c:\d+", "", str(err)).strip()
    return text.removeprefix("failed to initialize rcl: ")


def _init_quietly(argv: list[str]) -> None:
    """rclpy.init; what rcl writes to stderr on the way is passed on only if init succeeds
    (on an argument error rcl logs its own line before raising: the reason we print suffices)."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as captured:
        os.dup2(captured.fileno(), 2)
        try:
            rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        captured.seek(0)
        text = captured.read()
    if text:
        sys.stderr.buffer.write(text)
        sys.stderr.flush()


def _params_files(argv: Sequence[str]) -> list[str]:
    _, ros = split_ros_args(argv)
    return [ros[i + 1] for i, token in enumerate(ros[:-1]) if token == "--params-file"]


def _check_params_file(path: str) -> None:
    """A --params-file rcl could not read, as one reason (rcl itself would also log an error)."""
    try:
        with open(path) as fh:
            content = yaml.safe_load(fh)
    except OSError as err:
        raise ValueError(f"--params-file {path}: {err.strerror}") from None
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f" line {mark.line + 1}" if mark is not None else ""
        raise ValueError(f"--params-file {path}:{where} not YAML ({getattr(err, 'problem', err)})") from None
    if not isinstance(content, dict):
        raise ValueError(f"--params-file {path}: expected NODE_NAME: {{ros__parameters: {{NAME: VALUE, ...}}}} sections")


def run_node(make_node: Callable[[], TwinNode], args: Sequence[str] | None, name: str, workers: int = 3,
             parameters: Sequence[ParameterSpec] = ()) -> int:
    """Run one node process (see the module docstring); returns the exit code.
    ``parameters``: the node's parameters, for ``--help``."""
    argv = list(sys.argv if args is None else args)
    ours, _ = split_ros_args(argv[1:])
    if "--help" in ours or "-h" in ours:
        print(help_text(make_node, name, parameters))
        return 0
    if ours:
        print(f"{name}: cannot start: unknown argument {ours[0]!r} (node arguments go after --ros-args, "
              f"e.g. --ros-args -p NAME:=VALUE; --help lists the parameters)", file=sys.stderr)
        return 2
    try:
        for path in _params_files(argv):
            _check_params_file(path)
        if not pass_start_gate():  # the launching job refused to start: end without joining ROS
            return 0
        _init_quietly(argv)
    except Exception as err:  # an rcl argument error: malformed --ros-args, unreadable --params-file
        print(f"{name}: cannot start: {_rcl_reason(err)}", file=sys.stderr)
        return 2
    with stop_signals() as stop:
        watchdog = StopWatchdog(STOP_WATCHDOG_S, name)
        try:
            return _run(make_node, name, stop, workers, watchdog)
        finally:
            rclpy.try_shutdown()
            watchdog.close()


def _run(make_node: Callable[[], TwinNode], name: str, stop: threading.Event, workers: int,
         watchdog: StopWatchdog) -> int:
    node: TwinNode | None = None
    code = 0
    finished = False
    try:
        try:
            node = make_node()
        except ValueError as err:  # a parameter or configuration the node refuses (ConfigError included)
            rclpy.logging.get_logger(name).error(f"cannot start: {err}")
            code, finished = 2, True
            return code
        except Exception as err:  # rclpy refused a start-up value (e.g. of a type its descriptor does not allow)
            if type(err).__module__.split(".")[0] != "rclpy":
                raise
            rclpy.logging.get_logger(name).error(f"cannot start: {err}")
            code, finished = 2, True
            return code
        code = _spin(node, stop, workers)
        finished = True
    except (KeyboardInterrupt, ExternalShutdownException):
        finished = True
    finally:
        if node is not None:
            node.close()
            code = code or node.exit_code
        if finished:
            watchdog.work_done(code)
        if node is not None:
            node.destroy_node()
    return code


def _spin(node: TwinNode, stop: threading.Event, workers: int) -> int:
    live = EventsExecutor()
    live.add_node(node)
    pool = thread = None
    done = threading.Event()
    if node.worker is not None:
        pool = MultiThreadedExecutor(num_threads=workers)
        pool.add_node(node.worker)
        thread = threading.Thread(target=serve, args=(pool, node.worker, done), name=f"{node.get_name()}-worker",
                                  daemon=True)
        thread.start()
    try:
        while not stop.is_set() and rclpy.ok() and not node.finished:
            spin_once(live, 0.1)
        node.stopping()
        deadline = time.monotonic() + STOP_GRACE_S
        while node.busy() and time.monotonic() < deadline and rclpy.ok():
            spin_once(live, 0.05)
        if rclpy.ok():
            node.final_report()
    finally:
        done.set()
        if pool is not None:
            pool.shutdown(timeout_sec=STOP_GRACE_S)
        if thread is not None:
            thread.join(timeout=2 * STOP_GRACE_S)  # no executor thread may touch the entities destroyed next
        # (the node out of the events executor before it stops, so that no executor holds its
        # entities when destroy_node runs)
        live.remove_node(node)
        live.shutdown()
    return node.exit_code
