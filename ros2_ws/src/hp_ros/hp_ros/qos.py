"""QoS profiles of the twin's topics.

* :func:`stream_qos`: the sample streams (road excitation, ride state): reliable, in order,
  and deep enough that a subscriber that falls behind for a while loses nothing
  (:data:`STREAM_DEPTH` samples, about a minute at 1 kHz).
* :func:`latched_qos`: reliable, transient-local: a late subscriber still gets the last
  ``depth`` messages (run metrics, optimiser progress).
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ["STREAM_DEPTH", "stream_qos", "latched_qos"]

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
