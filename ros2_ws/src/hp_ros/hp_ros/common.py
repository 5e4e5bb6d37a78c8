"""What every hp-twin node shares: QoS profiles, parameter declaration, the main loop.

* :func:`stream_qos` is the QoS of the sample streams (road excitation, ride state):
  reliable, in order, and deep enough that a subscriber that falls behind for a while
  loses nothing (:data:`STREAM_DEPTH` samples, about a minute at 1 kHz).
* :class:`ParameterSpec` declares a parameter with a descriptor (description, range or
  choices) and checks a proposed value, with a reason naming the parameter and its range.
* :func:`run_node` is the body of every console script's ``main``: init (rclpy's own
  SIGINT/SIGTERM handling), spin, destroy and shut down on every exit path, exit code.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import rclpy
import rclpy.logging
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

#: History depth of the sample streams [samples].
STREAM_DEPTH = 65536


def stream_qos(depth: int = STREAM_DEPTH) -> QoSProfile:
    """Reliable, volatile, KEEP_LAST ``depth``: no sample lost or reordered while the
    subscriber is less than ``depth`` samples behind."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
    )


def latched_qos(depth: int = 1) -> QoSProfile:
    """Reliable, transient-local: a late subscriber still gets the last ``depth`` messages."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )


@dataclass(frozen=True)
class ParameterSpec:
    """One node parameter: default, description (with unit), and its allowed values.

    Floats and ints get a descriptor range ``[lo, hi]``; strings may list ``choices``.
    ``read_only`` parameters can be set at start-up only (command line, --params-file).
    """

    name: str
    default: Any
    description: str
    lo: float | None = None
    hi: float | None = None
    choices: tuple[str, ...] = ()
    read_only: bool = False

    def descriptor(self) -> ParameterDescriptor:
        text = self.description
        if self.choices:
            text += " (one of: " + ", ".join(repr(c) for c in self.choices) + ")"
        d = ParameterDescriptor(description=text, read_only=self.read_only)
        if isinstance(self.default, bool):
            return d
        if isinstance(self.default, int) and self.lo is not None:
            d.integer_range = [IntegerRange(from_value=int(self.lo), to_value=int(self.hi), step=1)]
        elif isinstance(self.default, float) and self.lo is not None:
            d.floating_point_range = [FloatingPointRange(from_value=float(self.lo), to_value=float(self.hi), step=0.0)]
        return d

    def allowed(self) -> str:
        if self.choices:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        if isinstance(self.default, bool):
            return "true or false"
        if self.lo is not None:
            kind = "an integer" if isinstance(self.default, int) else "a finite number"
            return f"{kind} in [{self.lo:g}, {self.hi:g}]"
        return f"a {type(self.default).__name__}"

    def check(self, value: Any) -> str:
        """'' when ``value`` is allowed, else the reason (naming the parameter and range)."""
        ok = True
        if isinstance(self.default, bool):
            ok = isinstance(value, bool)
        elif isinstance(self.default, int):
            ok = isinstance(value, int) and not isinstance(value, bool)
            ok = ok and (self.lo is None or self.lo <= value <= self.hi)
        elif isinstance(self.default, float):
            ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
            ok = ok and (self.lo is None or self.lo <= value <= self.hi)
        elif isinstance(self.default, str):
            ok = isinstance(value, str) and (not self.choices or value in self.choices)
        return "" if ok else f"{self.name} = {value!r} is invalid; allowed: {self.allowed()}"


def declare(node: Node, specs: Sequence[ParameterSpec]) -> dict[str, Any]:
    """Declare every spec on ``node``; returns the values in effect (overrides applied).

    A start-up value outside its range or choices raises ValueError naming it.
    """
    values = {}
    for spec in specs:
        value = node.declare_parameter(spec.name, spec.default, spec.descriptor()).value
        reason = spec.check(value)
        if reason:
            raise ValueError(reason)
        values[spec.name] = value
    return values


def check_parameters(specs: Sequence[ParameterSpec], parameters: list[Parameter]) -> SetParametersResult:
    """The on-set-parameters verdict for the specs' ranges and choices (first reason wins)."""
    by_name = {s.name: s for s in specs}
    for parameter in parameters:
        spec = by_name.get(parameter.name)
        if spec is None:
            continue
        reason = spec.check(parameter.value)
        if reason:
            return SetParametersResult(successful=False, reason=reason)
    return SetParametersResult(successful=True)


def spin_once(executor: Any, timeout_s: float) -> None:
    """One executor turn. A callback interrupted by the shutdown (SIGINT/SIGTERM) may make
    the EventsExecutor raise RuntimeError; that is the end of spinning, not an error."""
    try:
        executor.spin_once(timeout_sec=timeout_s)
    except RuntimeError:
        if rclpy.ok():
            raise


def run_node(make_node: Callable[[], Node], args: Sequence[str] | None, name: str, num_threads: int = 0) -> int:
    """Init rclpy with ``args`` (or sys.argv), build the node, spin it until SIGINT/SIGTERM
    (rclpy's handlers) or until the node sets ``finished``, then clean up.

    ``num_threads`` 0: rclpy's EventsExecutor (one thread, the lowest overhead per
    callback, for kHz streams); else a MultiThreadedExecutor with that many threads
    (for nodes whose callbacks wait on futures). Returns the process exit code: the
    node's ``exit_code`` attribute (0 by default), 2 when the node could not be built
    (a parameter it refuses)."""
    rclpy.init(args=list(sys.argv if args is None else args))
    node = None
    code = 0
    try:
        try:
            node = make_node()
        except ValueError as err:  # a parameter or configuration the node refuses (ConfigError included)
            rclpy.logging.get_logger(name).error(f"cannot start: {err}")
            return 2
        executor = EventsExecutor() if num_threads == 0 else MultiThreadedExecutor(num_threads=num_threads)
        executor.add_node(node)
        try:
            while rclpy.ok() and not getattr(node, "finished", False):
                spin_once(executor, 0.2)
        finally:
            executor.shutdown()
        code = int(getattr(node, "exit_code", 0))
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
    return code
