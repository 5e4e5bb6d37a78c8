"""Foxglove WebSocket bridge node: the ROS graph, raw, in Foxglove Studio and Lichtblick.

``hp-twin run hp_live foxglove_bridge [--ros-args -p port:=8765 -p address:=127.0.0.1]``, then
open ``ws://127.0.0.1:8765`` in Foxglove or Lichtblick ("Open connection" -> "Foxglove
WebSocket"). What ``foxglove_bridge`` (C++, no wheel here) does, on the ``foxglove-sdk``
package's WebSocket server:

* every topic of the graph that ``allow_topics`` / ``deny_topics`` select
  (:class:`hp_live.selection.TopicFilter`) is advertised as a channel with encoding ``cdr``,
  schema encoding ``ros2msg`` and the full schema text as rosbag2 stores it
  (:func:`hp_bag.schema.ros2msg_schema`); topics are found at run time
  (:class:`hp_bag.discovery.TopicDiscovery`, every ``discovery_period_s``), and a topic whose
  last publisher left is unadvertised;
* a topic is subscribed on the ROS side (``raw=True``: the CDR bytes are forwarded as they
  came, never deserialised) only while a client is subscribed to its channel; QoS adapted to
  the publishers (reliable only if all are, transient-local only if all are: a late client
  still gets the latched run metrics), but always KEEP_LAST ``ros_queue_depth``, so a bridge
  that falls behind never holds a publisher back;
* a client that subscribes to a transient-local channel the bridge already reads gets its
  latched messages too: the ROS subscription is made anew, and the publishers send their
  history again (``foxglove_bridge`` gives every client a subscription of its own; the SDK's
  Python API cannot send to one client, so the clients already there see those messages again);
* each client has its own bounded queue of ``max_queue_messages`` messages in the SDK
  (``message_backlog_size``): when a slow client's queue is full the oldest message is
  dropped, so a slow client never stalls the bridge, the twin or the recorder;
* with ``use_sim_time:=true`` the server advertises the ``time`` capability and broadcasts
  the ``/clock`` time (at most every ``time_period_s`` of it), and messages carry the sim time
  as their receive time; otherwise the wall-clock receive time.

The server binds to ``address`` (default 127.0.0.1: this computer only; ``0.0.0.0`` opens it to
the network, without authentication). Once a second the bridge reports on ``/diagnostics``
(``hp_twin/<truck>/<node>/server``: the clients watching, topics advertised and subscribed,
messages forwarded; and its count report).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from hp_bag.discovery import TopicDiscovery, rclpy_qos
from hp_bag.messages import message_class
from hp_bag.qos import QosProfile, adapt_to_offers
from hp_bag.schema import SchemaError, ros2msg_schema
from hp_ros.diagnostics import PublishCounter, status_path
from hp_ros.params import ParameterSpec, declare, refuse_unknown
from hp_ros.runtime import run_node
from hp_ros.twin_node import TwinNode
from hp_sim.status import OK, Status

from .bridge import Demand, Listener
from .selection import TopicFilter

__all__ = ["PARAMETERS", "BridgeNode", "main"]

PARAMETERS = (
    ParameterSpec.local("port", 8765, "TCP port of the Foxglove WebSocket server (0: any free port)", "", 0, 65535,
                        read_only=True),
    ParameterSpec.local("address", "127.0.0.1", "Address the server binds to: 127.0.0.1 = this computer only, "
                        "0.0.0.0 = every network interface (anyone on the network can watch)", read_only=True),
    ParameterSpec.local("allow_topics", "", "Regular expression: forward only matching topics ('' = every topic but "
                        "/rosout, /parameter_events and hidden ones)", read_only=True),
    ParameterSpec.local("deny_topics", "", "Regular expression: never forward matching topics ('' = none)",
                        read_only=True),
    ParameterSpec.local("max_queue_messages", 1024, "Messages queued per client; when a slow client's queue is full "
                        "its oldest message is dropped", "", 1, 1_000_000, read_only=True),
    ParameterSpec.local("ros_queue_depth", 1000, "History depth of the bridge's ROS subscriptions (KEEP_LAST)", "",
                        1, 100_000, read_only=True),
    ParameterSpec.local("discovery_period_s", 0.5, "How often the bridge looks for new and vanished topics", "s",
                        0.05, 60.0, read_only=True),
    ParameterSpec.local("time_period_s", 0.01, "With use_sim_time: broadcast the /clock time at most this often "
                        "(in sim time)", "s", 0.0, 10.0, read_only=True),
)
#: How often the bridge applies the clients' (un)subscriptions [s].
DEMAND_PERIOD_S = 0.05


@dataclass
class Forwarded:
    """One topic advertised as a channel."""

    topic: str
    type_name: str
    qos: QosProfile  # of its ROS subscription, adapted to the publishers' offers
    channel: Any
    subscription: Any = None
    clients: frozenset[int] = frozenset()  # the clients the subscription was made for
    count: int = 0


class BridgeNode(TwinNode):
    """Advertises the selected topics as Foxglove channels and forwards their CDR bytes."""

    def __init__(self, **node_options: Any) -> None:
        super().__init__("foxglove_bridge", **node_options)
        self._p = declare(self, PARAMETERS)
        refuse_unknown(self)
        self._filter = TopicFilter(self._p["allow_topics"], self._p["deny_topics"])
        import foxglove
        from foxglove.websocket import Capability

        self._foxglove = foxglove
        self._sim_time = bool(self.get_parameter("use_sim_time").value)
        self._fox_context = foxglove.Context()
        self.demand = Demand()
        try:
            self._server = foxglove.start_server(
                name="hp-twin", host=self._p["address"], port=self._p["port"], context=self._fox_context,
                capabilities=[Capability.Time] if self._sim_time else [], server_listener=Listener(self.demand),
                message_backlog_size=self._p["max_queue_messages"])
        except Exception as exc:  # the SDK raises its own error type when it cannot bind
            raise ValueError(f"port = {self._p['port']}, address = {self._p['address']!r}: cannot listen there "
                             f"({exc})") from None
        self.url = f"ws://{self._p['address']}:{self._server.port}"
        self._forwarded: dict[str, Forwarded] = {}
        self._discovery = TopicDiscovery(self, self._filter.wants, self._warn_skip)
        self.create_timer(self._p["discovery_period_s"], self.discover)
        self.create_timer(DEMAND_PERIOD_S, self.apply_demand)
        self._last_time_ns = -1
        if self._sim_time:
            self.create_subscription(Clock, "/clock", self._on_clock,
                                     QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
        self.counter = PublishCounter()
        self._diag_pub = self.counter.create(self, DiagnosticArray, "/diagnostics", 10)
        self.create_timer(1.0, self._on_diagnostics_timer)
        self.get_logger().info(f"Foxglove WebSocket server on {self.url} (open it in Foxglove or Lichtblick)")
        self.discover()

    @property
    def forwarded(self) -> dict[str, int]:
        """Messages forwarded per advertised topic so far."""
        return {t: f.count for t, f in self._forwarded.items()}

    @property
    def channels(self) -> dict[str, int]:
        """The channel id of every advertised topic (what a client subscribes to)."""
        return {t: int(f.channel.id()) for t, f in self._forwarded.items()}

    def _warn_skip(self, topic: str, why: str) -> None:
        self.get_logger().warning(f"not forwarding {topic}: {why}")

    def discover(self) -> None:
        """Advertise new selected topics; unadvertise those whose last publisher left."""
        for found in self._discovery.poll():
            try:
                message_class(found.type_name)
                schema = ros2msg_schema(found.type_name)
            except (ImportError, AttributeError, ValueError, SchemaError) as exc:
                self._discovery.skip(found.topic, f"type {found.type_name} is not available here ({exc})")
                continue
            fox = self._foxglove
            channel = fox.Channel(found.topic, message_encoding="cdr", context=self._fox_context, schema=fox.Schema(
                name=found.type_name, encoding="ros2msg", data=schema.encode()))
            adapted = adapt_to_offers(list(found.offers), self._p["ros_queue_depth"])
            qos = QosProfile(history="keep_last", depth=self._p["ros_queue_depth"], reliability=adapted.reliability,
                             durability=adapted.durability)
            self._forwarded[found.topic] = Forwarded(found.topic, found.type_name, qos, channel)
            self.get_logger().info(f"advertising {found.topic} [{found.type_name}]")
        for topic in [t for t in self._forwarded if not self._discovery.publishers(t)]:
            self._drop(topic)
            self.get_logger().info(f"unadvertised {topic} (no publisher left)")

    def _drop(self, topic: str) -> None:
        fwd = self._forwarded.pop(topic)
        if fwd.subscription is not None:
            self.destroy_subscription(fwd.subscription)
        self.demand.forget_channel(fwd.channel.id())
        fwd.channel.close()
        self._discovery.forget(topic)

    def apply_demand(self) -> None:
        """Subscribe to the topics clients watch, drop the subscriptions of those nobody does."""
        if not self.demand.take_changed():
            return
        for fwd in self._forwarded.values():
            clients = self.demand.clients(fwd.channel.id())
            latched = fwd.qos.durability == "transient_local"
            if fwd.subscription is not None and (not clients or (latched and not clients <= fwd.clients)):
                self.destroy_subscription(fwd.subscription)  # nobody watches, or a newcomer needs the history
                fwd.subscription = None
            if clients and fwd.subscription is None:
                fwd.subscription = self.create_subscription(message_class(fwd.type_name), fwd.topic,
                                                            self._forwarder(fwd), rclpy_qos(fwd.qos), raw=True)
            fwd.clients = clients

    def _forwarder(self, fwd: Forwarded) -> Callable[[bytes], None]:
        log = fwd.channel.base.log  # the SDK's native call: bytes, log time [ns], sink (None: all)
        if self._sim_time:
            now = self.get_clock().now

            def stamp() -> int:
                return int(now().nanoseconds)
        else:
            stamp = time.time_ns

        def on_message(data: bytes) -> None:
            log(data, stamp(), None)
            fwd.count += 1

        return on_message

    def _on_clock(self, msg: Clock) -> None:
        ns = msg.clock.sec * 1_000_000_000 + msg.clock.nanosec
        if self._last_time_ns < 0 or ns < self._last_time_ns or ns - self._last_time_ns >= self._p["time_period_s"] * 1e9:
            self._server.broadcast_time(ns)
            self._last_time_ns = ns

    def status(self) -> Status:
        """The server's status: clients watching, topics advertised and subscribed, messages forwarded."""
        clients = set().union(*(self.demand.clients(f.channel.id()) for f in self._forwarded.values()))
        subscribed = sum(1 for f in self._forwarded.values() if f.subscription is not None)
        forwarded = sum(self.forwarded.values())
        return Status(f"{status_path(self)}/server", OK,
                      f"{self.url}: {len(clients)} client(s) watching {subscribed} of {len(self._forwarded)} topics",
                      {"url": self.url, "clients_watching": len(clients), "topics_advertised": len(self._forwarded),
                       "topics_subscribed": subscribed, "messages_forwarded": forwarded})

    def _on_diagnostics_timer(self) -> None:
        self.counter.report(self, self._diag_pub, [self.status()])

    def final_report(self) -> None:
        self.counter.final_report(self, self._diag_pub)

    def close(self) -> None:
        """Stop the server (called by run_node on every exit path)."""
        total = sum(self.forwarded.values())
        self.get_logger().info(f"forwarded {total} messages on {len(self._forwarded)} topics; stopping the server")
        self._server.stop()


#: Every parameter of the node (its --help; the generated reference, docs/reference/parameters.md).
NODE_PARAMETERS = PARAMETERS


def main(args: Sequence[str] | None = None) -> int:
    """Console script ``foxglove_bridge``."""
    return run_node(BridgeNode, args, "foxglove_bridge", parameters=NODE_PARAMETERS)


if __name__ == "__main__":
    raise SystemExit(main())
