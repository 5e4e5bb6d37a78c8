"""``/diagnostics`` from the cores' plain status reports (:class:`hp_sim.status.Status`), and
the count of what a node publishes (:class:`PublishCounter`), which every node reports there
so that a recorder can show that nothing went missing.

Names are paths (what diagnostic_aggregator's analyzers and Foxglove's diagnostics panels
group by): ``hp_twin/<truck>/<node>/<check>`` for a node's own checks (:func:`status_path`;
the truck is the node's namespace without its slashes, ``truck`` at the root), and, for what
the strut monitor says of the truck itself, ``hp_twin/<truck>/struts/<corner>`` (one status per
strut, hardware_id ``strut_<corner>``) and ``hp_twin/<truck>/telemetry/<check>``. hardware_id
is the strut a status is about, else the truck."""

from __future__ import annotations

import threading
import time
from collections.abc import Sequence
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from hp_bag.accounting import PUBLISHED_SUFFIX, STATUS_ROOT, node_status_path, truck_name
from hp_sim.status import OK, Status

#: Longest single wait for acknowledgements [s] (see PublishCounter.wait_acked).
SLICE_S = 0.1

__all__ = ["STATUS_ROOT", "status_path", "truck_path", "strut_hardware_id", "diagnostic_status", "diagnostic_array",
           "CountedPublisher", "PublishCounter"]


def status_path(node: Any) -> str:
    """``hp_twin/<truck>/<node name>``: the first part of a node's own status names."""
    return node_status_path(node.get_namespace(), node.get_name())


def truck_path(node: Any) -> str:
    """``hp_twin/<truck>``: where the statuses about the truck itself go (struts, telemetry)."""
    return f"{STATUS_ROOT}/{truck_name(node.get_namespace())}"


def strut_hardware_id(corner: str) -> str:
    """The hardware_id of a strut's statuses (``strut_fl`` ...)."""
    return f"strut_{corner}"


def diagnostic_status(status: Status, hardware_id: str = "") -> DiagnosticStatus:
    """The message of one status; its own hardware_id, else ``hardware_id``."""
    msg = DiagnosticStatus()
    msg.level = bytes([status.level])
    msg.name, msg.message, msg.hardware_id = status.name, status.message, status.hardware_id or hardware_id
    msg.values = [KeyValue(key=k, value=v) for k, v in status.text_values()]
    return msg


def diagnostic_array(statuses: Sequence[Status], stamp: Any, hardware_id: str = "") -> DiagnosticArray:
    """A DiagnosticArray of ``statuses`` stamped ``stamp`` (builtin_interfaces/Time); a status
    without a hardware_id of its own gets ``hardware_id``."""
    array = DiagnosticArray()
    array.header.stamp = stamp
    array.status = [diagnostic_status(s, hardware_id) for s in statuses]
    return array


class CountedPublisher:
    """A publisher that counts what it sends (for the recorder's accounting)."""

    __slots__ = ("publisher", "topic", "_counts")

    def __init__(self, publisher: Any, counts: dict[str, int]) -> None:
        self.publisher = publisher
        self.topic = publisher.topic_name
        self._counts = counts
        counts.setdefault(self.topic, 0)

    def publish(self, msg: Any) -> None:
        self.publisher.publish(msg)
        self._counts[self.topic] += 1

    @property
    def topic_name(self) -> str:
        return self.topic

    def get_subscription_count(self) -> int:
        return self.publisher.get_subscription_count()


class PublishCounter:
    """What one node (and its worker) published, per topic; reported on /diagnostics as a
    status named ``hp_twin/<truck>/<node>/published_messages``
    (:data:`hp_bag.accounting.PUBLISHED_SUFFIX`), which the recorder compares with what it holds."""

    def __init__(self) -> None:
        self.counts: dict[str, int] = {}
        self._publishers: list[CountedPublisher] = []

    def create(self, node: Any, msg_type: Any, topic: str, qos: Any) -> CountedPublisher:
        pub = CountedPublisher(node.create_publisher(msg_type, topic, qos), self.counts)
        self._publishers.append(pub)
        return pub

    def status(self, path: str, extra: dict[str, int] | None = None) -> Status:
        """The count report of the node whose statuses go under ``path`` (topic -> messages)."""
        counts = dict(self.counts)
        for topic, n in (extra or {}).items():
            counts[topic] = counts.get(topic, 0) + n
        return Status(f"{path}{PUBLISHED_SUFFIX}", OK, f"{sum(counts.values())} messages on {len(counts)} topics",
                      {topic: n for topic, n in sorted(counts.items())})

    def publish_diagnostics(self, diagnostics: CountedPublisher, path: str, statuses: Sequence[Status], stamp: Any,
                            hardware_id: str = "") -> None:
        """``statuses`` and this node's count report (which counts the message carrying it);
        ``path``: the node's :func:`status_path`, ``hardware_id``: the truck's name.

        Nothing is sent while nobody subscribes to /diagnostics: a report to nobody is no
        report, and a recorder that subscribes later then misses none of them."""
        if diagnostics.get_subscription_count() == 0:
            return
        report = self.status(path, {diagnostics.topic: 1})
        diagnostics.publish(diagnostic_array([*statuses, report], stamp, hardware_id))

    def report(self, node: Any, diagnostics: CountedPublisher, statuses: Sequence[Status], stamp: Any = None) -> None:
        """:meth:`publish_diagnostics` as ``node`` (its path and truck; ``stamp``, default its
        clock's now), from a callback: a context that went down meanwhile (SIGINT/SIGTERM) ends
        it quietly, anything else is raised."""
        import rclpy

        try:
            self.publish_diagnostics(diagnostics, status_path(node), statuses,
                                     stamp if stamp is not None else node.get_clock().now().to_msg(),
                                     truck_name(node.get_namespace()))
        except RuntimeError:
            if rclpy.ok(context=node.context):
                raise

    def final_report(self, node: Any, diagnostics: CountedPublisher, timeout_s: float = 5.0) -> None:
        """At shutdown: the last count report, then wait (bounded) until every reliable
        subscriber acknowledged everything this node sent, so a recorder holds all of it."""
        self.publish_diagnostics(diagnostics, status_path(node), [], node.get_clock().now().to_msg(),
                                 truck_name(node.get_namespace()))
        late = self.wait_acked(timeout_s)
        if late:
            node.get_logger().warning(f"not acknowledged by every subscriber within {timeout_s:g} s: {', '.join(late)}")

    def wait_acked(self, timeout_s: float) -> list[str]:
        """Wait (bounded by ``timeout_s`` of wall time) until every reliable subscriber has
        acknowledged everything sent; returns the topics not known to be acknowledged.

        The waits run in a thread of their own: a DDS writer's wait can overrun the timeout
        it is given while its readers shut down, and a node's shutdown must not hang on it."""
        from rclpy.duration import Duration

        acked: list[str] = []
        done = threading.Event()

        def wait_all() -> None:
            deadline = time.monotonic() + timeout_s
            try:
                for pub in self._publishers:
                    while True:  # in short waits: each holds the publisher, which its destruction waits for
                        left = min(SLICE_S, max(0.0, deadline - time.monotonic()))
                        if pub.publisher.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))):
                            acked.append(pub.topic)
                            break
                        if left <= 0.0 or done.is_set():
                            break
            except Exception:  # noqa: BLE001 (a publisher destroyed meanwhile: not acknowledged)
                pass

        waiter = threading.Thread(target=wait_all, name="wait-acked", daemon=True)
        waiter.start()
        waiter.join(timeout_s + 0.5)
        done.set()
        got = set(acked)
        return [pub.topic for pub in self._publishers if pub.topic not in got]
