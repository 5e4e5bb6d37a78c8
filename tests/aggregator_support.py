"""diagnostic_aggregator's grouping of ``/diagnostics``, in plain Python, for the tests.

Written from the aggregator's sources (read, not copied), ros/diagnostics branch ros2-jazzy
(31372a2, 4.0.0), package diagnostic_aggregator:

* ``src/aggregator.cpp``: the parameter ``path`` is the base path (``/`` + path when it is
  not empty); every status of a DiagnosticArray goes to the analyzers of the top group that
  match its name, and to the "Other" analyzer when none does;
* ``src/analyzer_group.cpp``: a sub-analyzer whose type ends with ``Group`` gets the path
  ``<group path>/<its path>``, any other the group's path; ``match`` is true when any
  sub-analyzer matches, and every matching one analyzes the status;
* ``src/generic_analyzer.cpp``: ``init`` reads ``path`` (the analyzer's name), ``startswith``,
  ``contains``, ``expected`` (items added up front, reported until a status of that name
  comes), ``regex``, ``remove_prefix``, ``find_and_remove_prefix`` (both a startswith and a
  prefix to remove), ``timeout``, ``num_items``, ``discard_stale``; it does not read ``name``.
  ``match``: a regex matching the whole name (``std::regex_match``), a name starting with a
  ``startswith`` entry, or containing a ``contains`` entry. The prefixes to remove are turned
  into output form (``getOutputName``) before use;
* ``include/diagnostic_aggregator/generic_analyzer_base.hpp``: the analyzer's path is
  ``<parent path>/<its path>``; ``report`` gives a header status named by that path (the worst
  level of its items, their messages as values), then each item's latest status;
* ``include/diagnostic_aggregator/status_item.hpp`` / ``src/status_item.cpp``: an item's output
  name is its status name with every ``/`` replaced by a space (``getOutputName``), its status
  message ``<path>/<output name>`` with the hardware_id, level, message and values of the last
  status received; ``removeLeadingNameChaff`` removes a prefix right after the last ``/``, then
  a ``:`` and any spaces there.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any

__all__ = ["Grouped", "Aggregator"]


def output_name(name: str) -> str:
    return name.replace("/", " ")


def remove_leading_chaff(name: str, chaff: str) -> str:
    if not chaff:
        return name
    last = name.rfind("/")
    start = name[:last] + "/"
    if name.find(chaff) == last + 1:
        name = name[:last + 1] + name[last + 1 + len(chaff):]
    if name.find(":", last) == last + 1:
        name = start + name[last + 2:]
    while name.find(" ", last) == last + 1:
        name = start + name[last + 2:]
    return name


@dataclass
class Grouped:
    """One status as the aggregator outputs it."""

    name: str
    level: int
    message: str
    hardware_id: str
    values: dict[str, str]


@dataclass
class GenericAnalyzer:
    path: str  # the parent's path + "/" + its own
    startswith: list[str]
    contains: list[str]
    regex: list[re.Pattern[str]]
    chaff: list[str]
    expected: list[str]
    items: dict[str, Any] = field(default_factory=dict)

    def match(self, name: str) -> bool:
        return (any(r.fullmatch(name) for r in self.regex) or any(name.startswith(s) for s in self.startswith)
                or any(c in name for c in self.contains))

    def analyze(self, status: Any) -> None:
        self.items[status.name] = status

    def report(self) -> list[Grouped]:
        out = []
        worst = 0
        for name in sorted(set(self.items) | set(self.expected)):
            status = self.items.get(name)
            if status is None:  # an expected item that never came: stale
                level, message, hw, values = 3, "No message received", "", {}
            else:
                level = status.level if isinstance(status.level, int) else status.level[0]
                message, hw = status.message, status.hardware_id
                values = {kv.key: kv.value for kv in status.values}
            worst = max(worst, level)
            shown = f"{self.path}/{output_name(name)}"
            for chaff in self.chaff:
                shown = remove_leading_chaff(shown, chaff)
            out.append(Grouped(shown, level, message, hw, values))
        return [Grouped(self.path, worst, "", "", {}), *out]


class Aggregator:
    """The analyzers of a parameter file (``analyzers: ros__parameters: ...``)."""

    def __init__(self, parameters: dict[str, Any]) -> None:
        params = parameters["analyzers"]["ros__parameters"]
        base = params.get("path", "")
        self.base = f"/{base}" if base else ""
        self.analyzers: list[GenericAnalyzer] = []
        self.other: list[Any] = []
        for name, spec in params.items():
            if isinstance(spec, dict):
                self._add(name, spec, self.base)

    def _add(self, name: str, spec: dict[str, Any], parent: str) -> None:
        kind = spec["type"]
        if kind.endswith("Group"):
            path = f"{parent}/{spec['path']}"
            for sub_name, sub in spec.get("analyzers", {}).items():
                self._add(sub_name, sub, path)
            return
        assert kind == "diagnostic_aggregator/GenericAnalyzer", kind
        assert "name" not in spec, "GenericAnalyzer does not read 'name'"
        find_and_remove = list(spec.get("find_and_remove_prefix", []))
        chaff = find_and_remove or list(spec.get("remove_prefix", []))
        self.analyzers.append(GenericAnalyzer(
            path=f"{parent}/{spec['path']}", startswith=find_and_remove or list(spec.get("startswith", [])),
            contains=list(spec.get("contains", [])), regex=[re.compile(r) for r in spec.get("regex", [])],
            chaff=[output_name(c) for c in chaff], expected=list(spec.get("expected", []))))

    def add(self, status: Any) -> list[str]:
        """Give one status to every analyzer that matches it (else to "Other"); the paths of
        those analyzers."""
        matched = [a for a in self.analyzers if a.match(status.name)]
        for a in matched:
            a.analyze(status)
        if not matched:
            self.other.append(status)
        return [a.path for a in matched]

    def report(self) -> dict[str, list[Grouped]]:
        """Analyzer path -> its header status and items."""
        return {a.path: a.report() for a in self.analyzers}
