"""Status reports as plain data: what a node puts on ``/diagnostics``, without ROS.

A :class:`Status` is one named check with a level, a one-line message and its evidence as
key-values; the ROS adapters turn a list of them into a ``diagnostic_msgs/DiagnosticArray``
(:func:`hp_ros.diagnostics.diagnostic_array`). The levels are those of
``diagnostic_msgs/DiagnosticStatus``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

OK, WARN, ERROR, STALE = 0, 1, 2, 3
LEVEL_NAMES = {OK: "OK", WARN: "WARN", ERROR: "ERROR", STALE: "STALE"}


@dataclass(frozen=True)
class Status:
    """One check: ``name`` (a path, e.g. ``hp_twin/twin/simulator/live_run``), ``level``
    (OK .. STALE), ``message`` (one line), ``values`` (the evidence, each key with its unit as
    a suffix, ``_pa``, ``_m``, ``_s``; floats keep 9 significant digits when shown) and
    ``hardware_id`` (what the check is about, e.g. ``strut_fl``; empty: the reporter's own)."""

    name: str
    level: int
    message: str
    values: dict[str, Any] = field(default_factory=dict)
    hardware_id: str = ""

    def __post_init__(self) -> None:
        if self.level not in LEVEL_NAMES:
            raise ValueError(f"Status.level = {self.level!r}: expected one of {sorted(LEVEL_NAMES)}")

    def text_values(self) -> list[tuple[str, str]]:
        """The values as (key, text) pairs, as diagnostics carry them."""
        return [(k, f"{v:.9g}" if isinstance(v, float) else str(v)) for k, v in self.values.items()]
