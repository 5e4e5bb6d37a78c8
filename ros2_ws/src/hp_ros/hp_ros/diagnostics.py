"""``/diagnostics`` from the cores' plain status reports (:class:`hp_sim.status.Status`)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from hp_sim.status import Status

__all__ = ["HARDWARE_ID", "diagnostic_status", "diagnostic_array"]

#: hardware_id of every status the twin reports.
HARDWARE_ID = "hp_twin"


def diagnostic_status(status: Status) -> DiagnosticStatus:
    msg = DiagnosticStatus()
    msg.level = bytes([status.level])
    msg.name, msg.message, msg.hardware_id = status.name, status.message, HARDWARE_ID
    msg.values = [KeyValue(key=k, value=v) for k, v in status.text_values()]
    return msg


def diagnostic_array(statuses: Sequence[Status], stamp: Any) -> DiagnosticArray:
    """A DiagnosticArray of ``statuses`` stamped ``stamp`` (builtin_interfaces/Time)."""
    array = DiagnosticArray()
    array.header.stamp = stamp
    array.status = [diagnostic_status(s) for s in statuses]
    return array
