"""QoS profiles of the twin's topics.

* :func:`stream_qos`: the sample streams (road excitation, ride state): reliable, in order,
  and deep enough that a subscriber that falls behind for a while loses nothing
  (:data:`STREAM_DEPTH` samples, about a minute at 1 kHz).
* :func:`latched_qos`: reliable, transient-local: a late subscriber still gets the last
  ``depth`` messages (run metrics, optimiser progress).
* :func:`heartbeat_qos`: a simulator's ``heartbeat`` (:mod:`hp_ros.heartbeat`): latched,
  liveliness AUTOMATIC with a finite lease.
"""

from __future__ import annotations

from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy

__all__ = ["STREAM_DEPTH", "stream_qos", "latched_qos", "heartbeat_qos"]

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


def heartbeat_qos(lease: Duration | None, durability: DurabilityPolicy = DurabilityPolicy.TRANSIENT_LOCAL) -> QoSProfile:
    """Reliable, KEEP_LAST 10, liveliness AUTOMATIC with lease ``lease``.

    A writer offers the lease (the middleware asserts it every 2/3 of it while the process
    lives); a reader that requests a finite lease gets liveliness-changed events timed by
    *its own* lease (Fast DDS) and matches writers offering at most that; ``None`` (infinite)
    matches any writer and gets no liveliness events."""
    profile = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                         durability=durability, liveliness=LivelinessPolicy.AUTOMATIC)
    if lease is not None:
        profile.liveliness_lease_duration = lease
    return profile
