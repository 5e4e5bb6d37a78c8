"""A bag recorded by the recorder opens in Foxglove / Lichtblick, message for message.

A node of the harness publishes messages of every hp_msgs type (the parts of services and
actions too) and of the standard types the twin records (DiagnosticArray, Imu, Clock),
several distinct ones per type with values at the ends of their ranges; the recorder
(:class:`hp_bag.recorder.Recorder`, on another node of the harness) subscribes to them as it
finds them, raw, and writes the schemas it makes for them; Foxglove's own libraries
(tests/js, through foxglove_support, a Node.js process) must parse every schema, decode
every message, and give back, field by field, what rclpy published (floats exactly, uint64
beyond 2**53, UTF-8 strings, fixed and unbounded arrays, arrays of messages).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from conftest import hp_msgs_type_names
from foxglove_support import decode_with_foxglove, differences, dumped_messages, topic_counts, topic_errors
from msgs_support import STANDARD_TYPES, filled_message, to_plain

from hp_bag.messages import message_class

pytestmark = pytest.mark.ros

TYPES = [*hp_msgs_type_names(), *STANDARD_TYPES]
#: Messages per type: wide values, plain salted values, wide again (all distinct).
SALTS = ((1, True), (40, False), (80, True))


def topic_of(type_name: str) -> str:
    """A topic of its own per type (Clock too: the nodes of the harness would take /clock for their time)."""
    return "/fox/" + type_name.replace("/", "_")


def test_recorded_bag_decodes_in_foxglove_to_what_was_published(twin: Any, tmp_path: Path) -> None:
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    from hp_bag.recorder import Recorder, TopicSelection
    from hp_bag.writer import BagWriter

    qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
    node = twin.node("foxglove_pub")
    pubs = {topic_of(t): node.create_publisher(message_class(t), topic_of(t), qos) for t in TYPES}
    sent = {topic_of(t): [filled_message(message_class(t), salt, wide) for salt, wide in SALTS] for t in TYPES}
    for msgs in sent.values():  # distinct messages, except of a type without fields
        assert len({str(to_plain(m)) for m in msgs}) == (len(SALTS) if to_plain(msgs[0]) else 1)

    bag = tmp_path / "bag"
    writer = BagWriter(bag)
    recorder = Recorder(twin.node("hp_recorder"), writer, TopicSelection(topics=tuple(pubs)))
    twin.settle()
    recorder.discover()
    assert sorted(recorder.topics) == sorted(pubs)
    for topic, msgs in sent.items():
        for m in msgs:
            pubs[topic].publish(m)
    twin.settle()
    recorder.finish(twin.executor)
    recorder.close()
    writer.finish()

    report = decode_with_foxglove(bag, dump_topics=sent)
    schemas = {s["name"]: s for f in report["files"] for s in f["schemas"].values()}
    assert set(schemas) == set(TYPES)
    assert {n: s.get("error") for n, s in schemas.items() if (s["encoding"], s["parse"]) != ("ros2msg", "ok")} == {}
    assert topic_errors(report) == {}
    counts = topic_counts(report)
    assert counts == {t: (len(SALTS), len(SALTS)) for t in sent}
    decoded = dumped_messages(report)
    for topic, msgs in sent.items():  # one publisher per topic: the recorded order is the published one
        assert differences([to_plain(m) for m in msgs], decoded[topic], topic) == []
