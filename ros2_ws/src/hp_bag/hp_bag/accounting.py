"""Message accounting: what the publishers sent against what the recorder holds, per topic.

A log is a record: nothing published on a recorded topic may go missing silently. Two
independent sources say what was sent:

* every DDS writer numbers its samples 1, 2, 3, ...; the recorder sees each message's
  publication sequence number and writer id, so a gap means lost samples, and a first
  number above 1 means samples published before the recorder subscribed
  (:class:`SequenceTracker`);
* publishers that count what they send report it on ``/diagnostics``: a
  ``diagnostic_msgs/DiagnosticStatus`` whose name ends with :data:`PUBLISHED_SUFFIX`
  (``"hp_twin/twin/simulator/published_messages"``: :func:`node_status_path` of the node, then
  the suffix) and whose values are topic -> count. The last
  report of every publisher, summed over publishers, is what was sent; the difference to
  what the bag holds is what was lost, the tail included (:class:`Accounting`).

Both are plain Python; the recorder feeds them and writes :meth:`Accounting.summary` into
the bag's ``custom_data`` (:data:`CUSTOM_DATA_KEY`), as JSON.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

__all__ = ["PUBLISHED_SUFFIX", "RECORDED_SUFFIX", "CUSTOM_DATA_KEY", "STATUS_ROOT", "ROOT_TRUCK", "truck_name",
           "node_status_path", "TopicAccount", "SequenceTracker", "Accounting", "read_summary"]

#: First part of every status name on /diagnostics: ``hp_twin/<truck>/<node>/<check>``.
STATUS_ROOT = "hp_twin"
#: The truck of a node in the root namespace.
ROOT_TRUCK = "truck"
#: Name suffix of a publisher's count report on /diagnostics ...
PUBLISHED_SUFFIX = "/published_messages"
#: ... and of a recorder's report of what it holds against what was sent.
RECORDED_SUFFIX = "/recorded_messages"


def truck_name(namespace: str) -> str:
    """The truck a node's namespace stands for: the namespace without its slashes
    (``/truck_01`` -> ``truck_01``; nested parts joined by ``_``), :data:`ROOT_TRUCK` at the root."""
    return namespace.strip("/").replace("/", "_") or ROOT_TRUCK


def node_status_path(namespace: str, node_name: str) -> str:
    """``hp_twin/<truck>/<node>``: where a node's own statuses go on /diagnostics."""
    return f"{STATUS_ROOT}/{truck_name(namespace)}/{node_name}"
#: rosbag2 custom_data key of the accounting summary (JSON: topic -> TopicAccount fields).
CUSTOM_DATA_KEY = "hp_bag.message_accounting"


@dataclass
class _Writer:
    first: int
    last: int
    received: int = 1
    gaps: int = 0
    out_of_order: int = 0


@dataclass(frozen=True)
class TopicAccount:
    """One topic: ``recorded`` in the bag, ``published`` as its publishers reported (None if
    one did not report), and what the sequence numbers say: ``before_subscription`` (samples
    a writer had sent before the recorder received its first), ``gaps`` (samples skipped
    while recording), ``out_of_order`` (repeated or late samples)."""

    recorded: int
    published: int | None
    writers: int
    before_subscription: int
    gaps: int
    out_of_order: int

    @property
    def lost(self) -> int:
        """Messages published while the recorder was subscribed and not in the bag: from the
        publishers' counts when every publisher reported (so the tail counts too), else what
        the sequence numbers show (a lower bound). Messages sent before the recorder
        subscribed are :attr:`before_subscription`, not lost from the record."""
        if self.published is not None:
            return max(0, self.published - self.before_subscription - self.recorded)
        return self.gaps

    def to_dict(self) -> dict[str, int | None]:
        return {"recorded": self.recorded, "published": self.published, "lost": self.lost, "writers": self.writers,
                "before_subscription": self.before_subscription, "gaps": self.gaps, "out_of_order": self.out_of_order}


class SequenceTracker:
    """Per (topic, writer) sequence numbers of the received messages."""

    def __init__(self) -> None:
        self._writers: dict[tuple[str, bytes], _Writer] = {}

    def see(self, topic: str, writer: bytes, seq: int) -> None:
        key = (topic, writer)
        w = self._writers.get(key)
        if w is None:
            self._writers[key] = _Writer(seq, seq)
            return
        w.received += 1
        if seq == w.last + 1:
            w.last = seq
        elif seq > w.last:
            w.gaps += seq - w.last - 1
            w.last = seq
        else:
            w.out_of_order += 1

    def of(self, topic: str) -> list[_Writer]:
        return [w for (t, _), w in self._writers.items() if t == topic]


@dataclass
class Accounting:
    """Publisher reports and sequence numbers, compared with the recorded counts."""

    sequences: SequenceTracker = field(default_factory=SequenceTracker)
    reports: dict[str, dict[str, int]] = field(default_factory=dict)  # status name -> topic -> count

    def report(self, status_name: str, values: Iterable[tuple[str, str]]) -> None:
        """A publisher's count report (a status named ``hp_twin/<truck>/<node>/published_messages``)."""
        counts = {}
        for key, value in values:
            try:
                counts[key] = int(value)
            except ValueError:
                continue
        self.reports[status_name] = counts

    @staticmethod
    def is_report(status_name: str) -> bool:
        return status_name.endswith(PUBLISHED_SUFFIX)

    def published(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for counts in self.reports.values():
            for topic, n in counts.items():
                out[topic] = out.get(topic, 0) + n
        return out

    def summary(self, recorded: Mapping[str, int], not_selected: Iterable[str] = ()) -> dict[str, TopicAccount]:
        """Every recorded topic (and every reported one) with its account; a reported topic
        in ``not_selected`` (one the recorder saw and was not asked to record) has none: it
        is not part of the record, so nothing of it is lost from the record."""
        published = self.published()
        skip = set(not_selected) - set(recorded)
        out = {}
        for topic in sorted((set(recorded) | set(published)) - skip):
            writers = self.sequences.of(topic)
            # a writer that published but reported no count makes the publishers' total unknown
            reported_writers = sum(1 for counts in self.reports.values() if topic in counts)
            known = topic in published and reported_writers >= len(writers)
            out[topic] = TopicAccount(
                recorded=int(recorded.get(topic, 0)),
                published=published[topic] if known else None,
                writers=len(writers),
                before_subscription=sum(w.first - 1 for w in writers),
                gaps=sum(w.gaps for w in writers),
                out_of_order=sum(w.out_of_order for w in writers),
            )
        return out

    @staticmethod
    def describe(summary: Mapping[str, TopicAccount]) -> str:
        """One line: "nothing lost" or the topics with losses and their counts, and the
        messages that went out before the recorder subscribed."""
        lost = {t: a for t, a in summary.items() if a.lost}
        early = {t: a.before_subscription for t, a in summary.items() if a.before_subscription}
        unknown = sorted(t for t, a in summary.items() if a.published is None and a.recorded)
        text = "nothing lost" if not lost else "LOST " + ", ".join(
            f"{t} {a.lost} of {a.published if a.published is not None else '?'}" for t, a in lost.items())
        if early:
            text += "; sent before the recorder subscribed: " + ", ".join(f"{t} {n}" for t, n in early.items())
        if unknown:
            text += f"; no publisher count for {', '.join(unknown)} (sequence numbers only)"
        return text


def read_summary(custom_data: Mapping[str, str]) -> dict[str, TopicAccount]:
    """The accounting a recorder stored in a bag's custom_data ({} when there is none)."""
    text = custom_data.get(CUSTOM_DATA_KEY)
    if not text:
        return {}
    data = json.loads(text)
    return {t: TopicAccount(**{k: v for k, v in d.items() if k != "lost"}) for t, d in data.items()}
