"""What the bridge's WebSocket clients ask for (plain Python, no ROS).

The Foxglove SDK's server calls its listener from its own thread whenever a client
subscribes to or unsubscribes from a channel. :class:`Demand` keeps, under a lock, which
clients want which channel and whether anything changed since the node last looked; the
node's executor thread then subscribes to (or drops) the ROS topics accordingly, so rclpy
is only ever called from the executor, and a topic nobody watches costs nothing.
:class:`Listener` is the object handed to ``foxglove.start_server(server_listener=...)``.
"""

from __future__ import annotations

import threading
from typing import Any

__all__ = ["Demand", "Listener"]


class Demand:
    """Clients per channel id (thread-safe); ``changed`` until :meth:`take_changed`."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._clients: dict[int, set[int]] = {}
        self._changed = False

    def subscribe(self, client_id: int, channel_id: int) -> None:
        with self._lock:
            self._clients.setdefault(channel_id, set()).add(client_id)
            self._changed = True

    def unsubscribe(self, client_id: int, channel_id: int) -> None:
        with self._lock:
            clients = self._clients.get(channel_id)
            if clients is not None:
                clients.discard(client_id)
                if not clients:
                    del self._clients[channel_id]
            self._changed = True

    def forget_channel(self, channel_id: int) -> None:
        """The channel was closed: its subscriptions are gone with it."""
        with self._lock:
            self._clients.pop(channel_id, None)

    def wanted(self, channel_id: int) -> bool:
        with self._lock:
            return bool(self._clients.get(channel_id))

    def clients(self, channel_id: int) -> frozenset[int]:
        """The ids of the clients subscribed to the channel now."""
        with self._lock:
            return frozenset(self._clients.get(channel_id, ()))

    def take_changed(self) -> bool:
        """True once after any (un)subscription."""
        with self._lock:
            changed, self._changed = self._changed, False
            return changed


class Listener:
    """The SDK server's listener: forwards (un)subscriptions to a :class:`Demand`."""

    def __init__(self, demand: Demand) -> None:
        self.demand = demand

    def on_subscribe(self, client: Any, channel: Any) -> None:
        self.demand.subscribe(int(client.id), int(channel.id))

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        self.demand.unsubscribe(int(client.id), int(channel.id))
