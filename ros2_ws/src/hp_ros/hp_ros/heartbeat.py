"""A simulator's heartbeat: its liveliness for the optimiser, and one simulator per namespace.

``heartbeat`` (std_msgs/Header, in the simulator's namespace next to ``evaluate_batch``)
carries QoS liveliness AUTOMATIC with a lease of ``heartbeat_lease_s``: the middleware
(Fast DDS) asserts it from its own thread every 2/3 of the lease while the process lives,
whatever Python is doing, so no timer of the node has to keep up during a long batch. A
reader requesting a finite lease gets liveliness-changed events: the writer "not alive" one
lease after its process died. That is the optimiser's death notice; the ROS graph is not
one: a SIGKILLed server's service stays in it for a minute or more.

One message is published, latched: ``stamp`` = when this simulator started (wall clock),
``frame_id`` = ``"<node FQN> pid <pid> on <host>"`` (:func:`instance`).

* :class:`Heartbeat` (the simulator): the publisher, and a subscription to its own topic. A
  message from an instance that started earlier (ties: the smaller ``frame_id``) means a
  simulator already runs in this namespace: ``on_refused`` is called with the reason (the
  simulator then exits 2, "cannot start: ..."). A killed predecessor sends nothing, so a
  simulator restarted under the same name starts normally.
* :func:`watch` (the optimiser): a subscription to the heartbeat of the simulator behind an
  EvaluateBatch service, requesting the lease its publishers offer, with liveliness and
  incompatible-QoS event callbacks.
"""

from __future__ import annotations

import os
import socket
import time
from collections.abc import Callable
from typing import Any

from rclpy.duration import Duration
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy
from std_msgs.msg import Header

from .qos import heartbeat_qos

__all__ = ["HEARTBEAT_TOPIC", "heartbeat_topic", "instance", "Heartbeat", "watch"]

#: The heartbeat topic, relative to the simulator's namespace.
HEARTBEAT_TOPIC = "heartbeat"


def heartbeat_topic(service_name: str) -> str:
    """The heartbeat of the simulator serving ``service_name`` (``/a/evaluate_batch`` -> ``/a/heartbeat``)."""
    return f"{service_name.rsplit('/', 1)[0]}/{HEARTBEAT_TOPIC}"


def instance(msg: Header) -> tuple[int, int, str]:
    """A heartbeat's instance, ordered by start time (earlier first), then ``frame_id``."""
    return msg.stamp.sec, msg.stamp.nanosec, msg.frame_id


class Heartbeat:
    """The heartbeat of simulator ``node`` (see the module docstring)."""

    def __init__(self, node: Node, lease_s: float, on_refused: Callable[[str], None]) -> None:
        self._node, self._on_refused, self.refused = node, on_refused, False
        self._me = Header(frame_id=f"{node.get_fully_qualified_name()} pid {os.getpid()} on {socket.gethostname()}")
        self._me.stamp.sec, self._me.stamp.nanosec = divmod(time.time_ns(), 1_000_000_000)
        self._publisher = node.create_publisher(Header, HEARTBEAT_TOPIC, heartbeat_qos(Duration(seconds=lease_s)))
        node.create_subscription(Header, HEARTBEAT_TOPIC, self._on_heartbeat, heartbeat_qos(None))  # any lease
        self._publisher.publish(self._me)

    def _on_heartbeat(self, msg: Header) -> None:
        if self.refused or instance(msg) >= instance(self._me):
            return  # its own, or a later instance (which refuses itself)
        self.refused = True
        other, _, where = msg.frame_id.partition(" pid ")
        domain = self._node.context.get_domain_id()
        mine = self._node.get_fully_qualified_name()
        if other == mine:
            why = f"a node named {mine} already runs on domain {domain} (pid {where})"
        else:
            why = (f"simulator {other} already runs in namespace {self._node.get_namespace()} on domain {domain} "
                   f"(pid {where}): {mine} would share its topics and services")
        self._on_refused(why)


def watch(node: Node, service_name: str, on_liveliness: Callable[[Any], None],
          on_incompatible: Callable[[Any], None]) -> Any:
    """A subscription to the heartbeat of the simulator serving ``service_name``, requesting
    the longest lease its publishers offer (so it matches them all and its events come one
    lease after a death); None while no publisher of it is in the graph. Volatile: the
    first "alive" comes with the middleware's first assertion after matching (within 2/3 of
    the lease), not at once with the latched message, which leaves the simulator's other
    endpoints (its service, created before the heartbeat) time to be matched too."""
    topic = heartbeat_topic(service_name)
    leases = [info.qos_profile.liveliness_lease_duration for info in node.get_publishers_info_by_topic(topic)]
    if not leases:
        return None
    lease = max(leases, key=lambda d: d.nanoseconds)
    return node.create_subscription(Header, topic, lambda msg: None, heartbeat_qos(lease, DurabilityPolicy.VOLATILE),
                                    event_callbacks=SubscriptionEventCallbacks(liveliness=on_liveliness,
                                                                               incompatible_qos=on_incompatible))
