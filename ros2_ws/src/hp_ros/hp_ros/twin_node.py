"""The base of every node of the twin: an rclpy Node with the hooks its process loop calls.

A twin node is built like any rclpy node, ``RoadNode(**node_options)``: the keyword options
go to :class:`rclpy.node.Node` (``context``, ``namespace``, ``parameter_overrides``,
``cli_args``), so the same class runs as its own process (:func:`hp_ros.runtime.run_node`)
and, beside other nodes, in one process on one context (the tests' harness). Start-up values
(``-p``, ``--params-file`` or ``parameter_overrides``) are declared as they come and checked
by :func:`hp_ros.params.declare` against the node's specs; :func:`hp_ros.params.refuse_unknown`
refuses any the node does not have.

The hooks, in the order :func:`~hp_ros.runtime.run_node` calls them on the way out (each
does nothing unless the node overrides it):

* :meth:`stopping` once a stop signal arrived (work in progress should wind down and answer);
* :meth:`busy`, polled for up to ``STOP_GRACE_S`` while it is true;
* :meth:`final_report`: the last count of what the node published (so a recorder can show
  that nothing went missing);
* :meth:`close`: the node's own resources (servers, files, threads), after the executors stopped.

``finished`` (the node's work is done: the process ends), ``exit_code`` and ``worker`` (a
second node whose callbacks run long, spun by its own executor) are attributes.
"""

from __future__ import annotations

from typing import Any

from rclpy.node import Node

__all__ = ["TwinNode"]


class TwinNode(Node):
    """See the module docstring."""

    def __init__(self, node_name: str, **node_options: Any) -> None:
        node_options.setdefault("automatically_declare_parameters_from_overrides", True)
        super().__init__(node_name, **node_options)
        #: parameters declared through hp_ros.params.declare, and those given at start-up
        self.declared_parameters: set[str] = set()
        self.given_parameters: set[str] = set()
        self.finished = False
        self.exit_code = 0
        self.worker: Node | None = None

    def now_s(self) -> float:
        """The node's clock [s]: the twin's time (sim time with ``use_sim_time``, else the
        system's). Every node paces its streams and measures its timeouts by it."""
        return self.get_clock().now().nanoseconds * 1e-9

    def stopping(self) -> None:
        """A stop signal arrived."""

    def busy(self) -> bool:
        """Whether work in progress is still finishing."""
        return False

    def final_report(self) -> None:
        """The node's last report before it goes."""

    def close(self) -> None:
        """Release the node's own resources."""
