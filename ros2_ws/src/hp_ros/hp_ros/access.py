"""Writes only where allowed: a node with ``read_only`` set refuses every change from outside.

A shadow twin mirrors a real truck; nothing on the domain may retune it behind the
maintainers' backs. :class:`WriteGuard` is the one place a node asks "may this write
happen?": with ``read_only`` it answers with the refusal (naming the parameter that makes
the node read-only) and counts it, per kind of write, for ``/diagnostics``.
"""

from __future__ import annotations

from collections import Counter

from hp_sim.status import OK, WARN, Status

__all__ = ["WriteGuard"]


class WriteGuard:
    """Refuses and counts writes while ``read_only`` (see the module docstring)."""

    def __init__(self, read_only: bool) -> None:
        self.read_only = bool(read_only)
        self.refused: Counter[str] = Counter()

    def refusal(self, what: str, detail: str = "") -> str:
        """'' when the write ``what`` (e.g. "set_suspension_params"; ``detail``: of what)
        may happen, else the reason it is refused (and it is counted under ``what``)."""
        if not self.read_only:
            return ""
        self.refused[what] += 1
        return (f"{what}{' of ' + detail if detail else ''} refused: this node is read-only (started with "
                "read_only:=true; it mirrors a real truck)")

    def status(self, name: str) -> Status:
        """The ``<name>/writes`` status (``name``: the node's status path): the node's mode and the
        writes refused so far."""
        total = sum(self.refused.values())
        mode = "read-only" if self.read_only else "writable"
        message = f"{mode}; {total} write(s) refused" if self.read_only else "writable"
        values = {"read_only": self.read_only, "refused_total": total,
                  **{f"refused_{k}": v for k, v in sorted(self.refused.items())}}
        return Status(f"{name}/writes", WARN if total else OK, message, values)
