"""A bag recorded by ``hp-record`` opens in Foxglove / Lichtblick, message for message.

This process publishes messages of every hp_msgs type (the parts of services and actions
too) and of the standard types the twin records (DiagnosticArray, Imu, Clock), several
distinct ones per type with values at the ends of their ranges; ``hp-record`` (a separate
process) records them; Foxglove's own libraries (tests/js, through foxglove_support) must
parse every schema, decode every message, and give back, field by field, what rclpy
published (floats exactly, uint64 beyond 2**53, UTF-8 strings, fixed and unbounded arrays,
arrays of messages).
"""

from __future__ import annotations

import signal
from pathlib import Path
from typing import Any

import pytest
from conftest import hp_msgs_type_names
from foxglove_support import decode_with_foxglove, differences, dumped_messages, topic_counts, topic_errors
from msgs_support import STANDARD_TYPES, filled_message, to_plain
from nodes_support import WAIT_S, Processes, source_env

from hp_bag.messages import message_class

pytestmark = [pytest.mark.ros, pytest.mark.timeout(300)]

TYPES = [*hp_msgs_type_names(), *STANDARD_TYPES]
#: Messages per type: wide values, plain salted values, wide again (all distinct).
SALTS = ((1, True), (40, False), (80, True))


def topic_of(type_name: str) -> str:
    return "/clock" if type_name == "rosgraph_msgs/msg/Clock" else "/fox/" + type_name.replace("/", "_")


def test_recorded_bag_decodes_in_foxglove_to_what_was_published(ros: Any, tmp_path: Path) -> None:
    from rclpy.duration import Duration
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
    node = ros.node("foxglove_pub")
    pubs = {topic_of(t): node.create_publisher(message_class(t), topic_of(t), qos) for t in TYPES}
    sent = {topic_of(t): [filled_message(message_class(t), salt, wide) for salt, wide in SALTS] for t in TYPES}
    for msgs in sent.values():  # distinct messages, except of a type without fields
        assert len({str(to_plain(m)) for m in msgs}) == (len(SALTS) if to_plain(msgs[0]) else 1)

    bag = tmp_path / "bag"
    procs = Processes(source_env(ros.env))
    try:
        rec = procs.start("hp_bag", "hp-record", args=["-o", str(bag), "--discovery-period-s", "0.1",
                                                       "--topics", *pubs])
        ros.spin_until(lambda: rec.check_alive() and all(p.get_subscription_count() >= 1 for p in pubs.values()),
                       WAIT_S, f"hp-record to subscribe to all {len(pubs)} topics")
        for topic, msgs in sent.items():
            for m in msgs:
                pubs[topic].publish(m)
        for topic, pub in pubs.items():
            assert pub.wait_for_all_acked(Duration(seconds=20)), f"hp-record did not acknowledge {topic}"
        assert rec.stop(signal.SIGINT, timeout_s=30) == 0, rec.output
    finally:
        procs.close()

    report = decode_with_foxglove(bag, dump_topics=sent)
    schemas = {s["name"]: s for f in report["files"] for s in f["schemas"].values()}
    assert set(schemas) == set(TYPES)
    assert {n: s.get("error") for n, s in schemas.items() if (s["encoding"], s["parse"]) != ("ros2msg", "ok")} == {}
    assert topic_errors(report) == {}
    counts = topic_counts(report)
    print("decoded/total per topic:", {t: f"{ok}/{n}" for t, (ok, n) in counts.items()})
    assert counts == {t: (len(SALTS), len(SALTS)) for t in sent}
    decoded = dumped_messages(report)
    for topic, msgs in sent.items():  # one publisher per topic: the recorded order is the published one
        assert differences([to_plain(m) for m in msgs], decoded[topic], topic) == []
