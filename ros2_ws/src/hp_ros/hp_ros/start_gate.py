"""When a stream may start: the one rule of every node that streams data (the road, the
virtual truck).

A stream starts once, on every topic it publishes,

* every node named in ``wait_for_nodes`` subscribes (comma-separated names; a relative name
  is in the streaming node's namespace, ``/recorder`` is absolute),
* at least ``wait_for_subscribers`` subscriptions are matched, and
* the writer matched every subscription the graph lists for those nodes, or
  :data:`MATCH_GRACE_S` of the node's clock passed since they all appeared (a match can lag
  the graph).

A count alone cannot say whose subscriptions they are (a page or a Foxglove client would
start a road before its simulator listens), so the twin's launch descriptions name the nodes.
There is no timeout: a stream waits for the nodes it is for.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from typing import Any

from hp_sim.config import ConfigError

__all__ = ["MATCH_GRACE_S", "subscriber_nodes", "StartGate"]

#: After the named nodes all subscribed, start even if not every subscription matched [s].
MATCH_GRACE_S = 1.0
_NODE_NAME = re.compile(r"^/?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*$")


def subscriber_nodes(text: str, namespace: str) -> frozenset[str]:
    """The fully qualified node names of a ``wait_for_nodes`` value (comma-separated; a
    relative name is in ``namespace``), or ConfigError naming the parameter."""
    names = [n.strip() for n in text.split(",") if n.strip()]
    bad = [n for n in names if not _NODE_NAME.match(n)]
    if bad:
        raise ConfigError("wait_for_nodes", text, f"comma-separated node names (e.g. 'simulator,/recorder'); "
                                                  f"{bad[0]!r} is not one")
    ns = namespace.rstrip("/")
    return frozenset(n if n.startswith("/") else f"{ns}/{n}" for n in names)


class StartGate:
    """Whether the streams of ``publishers`` (rclpy publishers of ``node``) may start (see the
    module docstring). ``ready()`` is polled from the node's timer."""

    def __init__(self, node: Any, publishers: Sequence[Any], wait_for_nodes: str = "", wait_for_subscribers: int = 0) -> None:
        self._node = node
        self._publishers = list(publishers)
        self.configure(wait_for_nodes, wait_for_subscribers)

    def configure(self, wait_for_nodes: str, wait_for_subscribers: int) -> None:
        """New settings (ConfigError for a bad ``wait_for_nodes``); the grace starts again."""
        self.named = subscriber_nodes(wait_for_nodes, self._node.get_namespace())
        self.wait_for_subscribers = int(wait_for_subscribers)
        self._named_since_ns: int | None = None

    def ready(self) -> bool:
        matched = [pub.get_subscription_count() for pub in self._publishers]
        if min(matched, default=0) < self.wait_for_subscribers:
            self._named_since_ns = None
            return False
        if not self.named:
            return True
        all_matched = True
        for pub, n in zip(self._publishers, matched):
            subscriptions = self._node.get_subscriptions_info_by_topic(pub.topic_name)
            present = {f"{s.node_namespace.rstrip('/')}/{s.node_name}" for s in subscriptions}
            if not self.named <= present:
                self._named_since_ns = None
                return False
            all_matched = all_matched and n >= len(subscriptions)
        now_ns = self._node.get_clock().now().nanoseconds
        if self._named_since_ns is None:
            self._named_since_ns = now_ns
        return all_matched or now_ns - self._named_since_ns >= MATCH_GRACE_S * 1e9

    def describe(self) -> str:
        """What a stream that starts now started on, for the log."""
        matched = min((pub.get_subscription_count() for pub in self._publishers), default=0)
        named = f" (with {', '.join(sorted(self.named))})" if self.named else ""
        return f"{matched} subscription(s) matched{named}"
