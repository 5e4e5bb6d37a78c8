"""Which topics the live bridge forwards: an allow-list and a deny-list of regular expressions.

Plain Python (no ROS), used by :mod:`hp_live.bridge_node`. A topic is forwarded when it
matches ``allow`` (an empty pattern allows every topic) and does not match ``deny``;
``re.search`` semantics, so anchor with ``^...$`` for whole names. ``/rosout`` and
``/parameter_events`` and hidden topics (a name part starting with ``_``: action feedback
and status) are left out unless ``allow`` names them (matches them while not being empty).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

__all__ = ["ALWAYS_LEFT_OUT", "TopicFilter"]

#: Graph topics of no interest to a viewer (forwarded only when ``allow`` matches them).
ALWAYS_LEFT_OUT = ("/rosout", "/parameter_events")


def _compile(name: str, pattern: str) -> re.Pattern[str] | None:
    if not pattern:
        return None
    try:
        return re.compile(pattern)
    except re.error as exc:
        raise ValueError(f"{name} = {pattern!r}: not a regular expression ({exc}); allowed: a Python regular "
                         "expression, or '' for none") from None


@dataclass(frozen=True)
class TopicFilter:
    """The bridge's topic selection (see the module docstring). A bad pattern raises
    ValueError naming the parameter (``allow_topics`` / ``deny_topics``) and the value."""

    allow: str = ""
    deny: str = ""
    _allow: re.Pattern[str] | None = field(init=False, repr=False, compare=False)
    _deny: re.Pattern[str] | None = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_allow", _compile("allow_topics", self.allow))
        object.__setattr__(self, "_deny", _compile("deny_topics", self.deny))

    def wants(self, topic: str, type_name: str = "") -> bool:
        """Whether ``topic`` is forwarded (``type_name`` is not used, for the discovery's signature)."""
        if self._deny is not None and self._deny.search(topic):
            return False
        hidden = topic in ALWAYS_LEFT_OUT or any(part.startswith("_") for part in topic.split("/"))
        if self._allow is None:
            return not hidden
        return bool(self._allow.search(topic))
