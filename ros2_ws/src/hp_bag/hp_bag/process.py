"""The process frame of the recorder and the player: signals, rclpy, one node, clean exit.

    with ros_process(argv, "hp_recorder") as (node, stop):
        while not stop.is_set():
            ...
    # the node is destroyed and rclpy shut down on every exit path; stop.reason says why

SIGINT and SIGTERM set ``stop`` (and ``stop.reason``, the signal's name) instead of
interrupting the process, so the caller finishes its file (or its pass) and exits 0.
:func:`stop_signals` is that mechanism on its own: every process of the twin that stops on a
signal uses it (node processes, the recorder and the player, hp-launch, ``hp-twin main`` and
``hp-twin live``). rclpy is imported when the frame is entered, so the modules that use it
import without ROS.

A :class:`StopWatchdog` thread learns of the first stop signal at once (through
``signal.set_wakeup_fd``: also when the main thread is held inside rclpy or DDS and Python's
handler cannot run) and, if the process is still alive ``stuck_after_s`` later, prints the
stack of every thread, calls ``on_stuck`` if given (the recorder finishes its bag there) and
ends the process: with the code ``on_stuck`` returns, or 0 when the frame's body had finished
and only the ROS teardown hung, else :data:`STUCK_EXIT_CODE`. Every node process has one
(:func:`hp_ros.runtime.run_node` too): a ROS shutdown that hangs never hangs the process, and
the stacks say where it hung. The watchdog is a Python thread: when the main thread hangs in
rclpy or DDS code that holds the GIL (a middleware teardown was seen to), it cannot run, so
it also arms faulthandler's own timer, which needs no GIL, for ``BACKSTOP_S`` later: that
prints the stacks and exits with 1.
"""

from __future__ import annotations

import faulthandler
import os
import select
import signal
import socket
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any

__all__ = ["Stop", "StopWatchdog", "split_ros_args", "stop_signals", "ros_process", "STUCK_EXIT_CODE",
           "START_GATE_ENV", "pass_start_gate"]

#: Exit code of a process whose ROS shutdown hung and whose watchdog ended it.
STUCK_EXIT_CODE = 3
#: After the watchdog's own bound, faulthandler's timer ends a process whose GIL is held [s].
BACKSTOP_S = 2.0
#: The inherited pipe a launching job holds a process at before it joins ROS (:func:`pass_start_gate`).
START_GATE_ENV = "HP_START_GATE_FD"


def pass_start_gate() -> bool:
    """Wait for the go of the job that launched this process, if it set a start gate.

    The job (:class:`hp_bringup.launch.LaunchGate`) starts its node processes early, so that
    they load Python and their libraries while it makes its own checks, and lets them join
    ROS only once those passed: ``HP_START_GATE_FD`` names the read end of a pipe the process
    inherited, and one byte on it is the go. Without the variable this returns True at once.
    False (the process should end, exit 0, without having joined ROS) when the job closed the
    pipe without a go (it refused to start, or it died) or SIGINT came meanwhile; SIGTERM
    ends the waiting process by its default action. Call it before :func:`stop_signals`."""
    text = os.environ.pop(START_GATE_ENV, None)
    if text is None:
        return True
    try:
        fd = int(text)
    except ValueError:
        raise ValueError(f"{START_GATE_ENV} = {text!r}: expected the number of an inherited file descriptor") from None
    try:
        return os.read(fd, 1) != b""
    except KeyboardInterrupt:
        return False
    except OSError as err:
        raise ValueError(f"{START_GATE_ENV} = {text!r}: {err.strerror}") from None
    finally:
        try:
            os.close(fd)
        except OSError:
            pass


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
    """An Event with the reason it was set (a signal name, "duration", ...) and, when a
    signal set it, the signal's number (``signum``; None otherwise)."""

    reason: str = ""
    signum: int | None = None

    def set_because(self, reason: str) -> None:
        self.reason = self.reason or reason
        self.set()


@contextmanager
def stop_signals(stop: Stop | None = None) -> Iterator[Stop]:
    """While inside, SIGINT and SIGTERM set ``stop`` (a new :class:`Stop` if None is given)
    with the first signal's name and number, instead of interrupting the process; the
    previous handlers are restored on the way out. Enter it in the main thread."""
    stop = stop if stop is not None else Stop()

    def on_signal(signum: int, _frame: Any) -> None:
        if stop.signum is None:
            stop.signum = signum
        stop.set_because(signal.Signals(signum).name)

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield stop
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


class StopWatchdog:
    """Ends a process still alive ``after_s`` after the first SIGINT or SIGTERM (see the
    module docstring). Create and close it in the main thread, while a Python handler of
    those signals is installed (``set_wakeup_fd`` needs one).

    The exit code: what ``on_stuck`` returns; if it returns None (or there is none), the code
    given to :meth:`work_done` when that was called (the hang was in the ROS teardown alone),
    else :data:`STUCK_EXIT_CODE`."""

    def __init__(self, after_s: float, name: str, on_stuck: Callable[[], int | None] | None = None) -> None:
        self._on_stuck, self._after_s, self._name = on_stuck, after_s, name
        self._work_done_code: int | None = None
        self._done = threading.Event()
        self._read, self._write = socket.socketpair()
        self._read.setblocking(False)
        self._write.setblocking(False)
        self._previous_fd = signal.set_wakeup_fd(self._write.fileno(), warn_on_full_buffer=False)
        self._thread = threading.Thread(target=self._watch, name="stop-watchdog", daemon=True)
        self._thread.start()

    def work_done(self, code: int) -> None:
        """The process's work is done (exit code ``code``); only its ROS teardown is left."""
        self._work_done_code = code

    def _watch(self) -> None:
        while not self._done.is_set():
            if select.select([self._read], [], [], 0.2)[0]:
                break
        else:
            return
        faulthandler.dump_traceback_later(self._after_s + BACKSTOP_S, exit=True, file=sys.stderr)
        if self._done.wait(self._after_s):
            return
        faulthandler.cancel_dump_traceback_later()
        sys.stderr.write(f"{self._name}: not stopped {self._after_s:g} s after the stop signal (ROS shutdown hangs); "
                         f"the stacks of its threads:\n")
        sys.stderr.flush()
        faulthandler.dump_traceback(file=sys.stderr, all_threads=True)
        code = STUCK_EXIT_CODE
        try:
            chosen = self._on_stuck() if self._on_stuck is not None else None
            if chosen is None and self._work_done_code is not None:
                chosen = self._work_done_code
                sys.stderr.write(f"{self._name}: its work was done; only the ROS teardown hung: exiting with {chosen}\n")
            code = STUCK_EXIT_CODE if chosen is None else chosen
        finally:
            sys.stderr.flush()
            os._exit(code)

    def close(self) -> None:
        self._done.set()
        signal.set_wakeup_fd(self._previous_fd)
        self._thread.join()
        faulthandler.cancel_dump_traceback_later()  # (after the thread: it may have armed it last)
        self._read.close()
        self._write.close()


@contextmanager
def ros_process(argv: Sequence[str], node_name: str, on_stuck: Callable[[], int | None] | None = None,
                stuck_after_s: float = 8.0) -> Iterator[tuple[Any, Stop]]:
    """rclpy initialised with the ``--ros-args`` of ``argv``, one node, signal handling;
    ``on_stuck``: see the module docstring."""
    import rclpy
    from rclpy.node import Node
    from rclpy.signals import SignalHandlerOptions

    ours, ros = split_ros_args(argv)
    program = os.path.basename(ours[0]) if ours else node_name
    with stop_signals() as stop:
        watchdog = StopWatchdog(stuck_after_s, program, on_stuck)
        node = None
        try:
            rclpy.init(args=[*ours[:1], *ros], signal_handler_options=SignalHandlerOptions.NO)
            try:
                node = Node(node_name)
                yield node, stop
                watchdog.work_done(0)
            finally:
                if node is not None:
                    node.destroy_node()
                rclpy.try_shutdown()
        finally:
            watchdog.close()
