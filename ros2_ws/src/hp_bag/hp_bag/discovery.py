"""Topic discovery at run time, shared by the recorder and the live bridge (``hp_live``).

:class:`TopicDiscovery` looks at the ROS graph a node sees and returns, once each, every topic
that a caller's predicate wants and that has at least one publisher (other than the node
itself), with its type and the QoS profiles its publishers offer (:class:`hp_bag.qos.QosProfile`,
from which :func:`hp_bag.qos.adapt_to_offers` makes a subscription that matches them all).
A topic with several types is reported once as skipped. The caller polls it from a timer, so
a topic that appears later is picked up within one period.

:func:`qos_from_rclpy` and :func:`rclpy_qos` convert between rclpy's QoS profiles and
:class:`QosProfile`. rclpy is imported only inside the functions that need it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from .qos import QosProfile

__all__ = ["qos_from_rclpy", "rclpy_qos", "DiscoveredTopic", "TopicDiscovery"]


def qos_from_rclpy(q: Any) -> QosProfile:
    """An rclpy ``QoSProfile`` (e.g. a publisher's, from ``get_publishers_info_by_topic``)."""

    def t(d: Any) -> dict[str, int]:
        ns = int(d.nanoseconds)
        return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}

    return QosProfile.from_dict({
        "history": int(q.history), "depth": int(q.depth), "reliability": int(q.reliability),
        "durability": int(q.durability), "deadline": t(q.deadline), "lifespan": t(q.lifespan),
        "liveliness": int(q.liveliness), "liveliness_lease_duration": t(q.liveliness_lease_duration),
        "avoid_ros_namespace_conventions": bool(q.avoid_ros_namespace_conventions),
    })


def rclpy_qos(p: QosProfile) -> Any:
    """The rclpy ``QoSProfile`` of a subscription with ``p``'s history, depth, reliability and
    durability."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(
        history=HistoryPolicy[p.history.upper()],
        depth=max(1, p.depth),
        reliability=ReliabilityPolicy[p.reliability.upper()],
        durability=DurabilityPolicy[p.durability.upper()],
    )


@dataclass(frozen=True)
class DiscoveredTopic:
    """A topic found in the graph: its name, its one type, what its publishers offer."""

    topic: str
    type_name: str
    offers: tuple[QosProfile, ...]


@dataclass
class TopicDiscovery:
    """New wanted topics of the graph ``node`` sees (see the module docstring).

    ``wants(topic, type_name)``: whether the caller takes the topic. ``on_skip(topic, why)``:
    called once for a wanted topic that cannot be taken (several types). Publishers of
    ``node`` itself are not counted (a node's own status topic does not make it a topic to
    follow, nor downgrade the QoS it adapts to).
    """

    node: Any
    wants: Callable[[str, str], bool]
    on_skip: Callable[[str, str], None] | None = None
    taken: set[str] = field(default_factory=set)
    skipped: set[str] = field(default_factory=set)
    #: topics seen in the graph that ``wants`` declined (not recorded by choice, not lost)
    unwanted: set[str] = field(default_factory=set)

    def __post_init__(self) -> None:
        self._own = (self.node.get_name(), self.node.get_namespace())

    def skip(self, topic: str, why: str) -> None:
        """Never report ``topic`` again (``on_skip`` is told why)."""
        self.skipped.add(topic)
        if self.on_skip is not None:
            self.on_skip(topic, why)

    def forget(self, topic: str) -> None:
        """Report ``topic`` again when it next has publishers (after its last one left)."""
        self.taken.discard(topic)

    def poll(self) -> list[DiscoveredTopic]:
        """The wanted topics with a publisher that were not reported before (now marked taken)."""
        found = []
        for topic, types in self.node.get_topic_names_and_types():
            if topic in self.taken or topic in self.skipped:
                continue
            if len(types) != 1:
                if any(self.wants(topic, t) for t in types):
                    self.skip(topic, f"it has several types ({', '.join(types)})")
                else:
                    self.unwanted.add(topic)
                continue
            type_name = types[0]
            if not self.wants(topic, type_name):
                self.unwanted.add(topic)
                continue
            offers = tuple(qos_from_rclpy(i.qos_profile) for i in self.node.get_publishers_info_by_topic(topic)
                           if (i.node_name, i.node_namespace) != self._own)
            if not offers:
                continue  # wait for a publisher: its QoS decides ours
            self.taken.add(topic)
            found.append(DiscoveredTopic(topic, type_name, offers))
        return found

    def publishers(self, topic: str) -> int:
        """How many publishers (other than ``node``'s) ``topic`` has now."""
        return sum(1 for i in self.node.get_publishers_info_by_topic(topic) if (i.node_name, i.node_namespace) != self._own)
