"""A bag written by BagWriter opens in Foxglove / Lichtblick: every schema parses and every
message decodes with their own libraries (tests/js, through foxglove_support), to the values
that were serialised.

Every hp_msgs message type (the parts of services and actions too) and the standard types
the twin records, each with messages whose values reach the ends of their ranges; the bag
is split in two files and its chunks are small, so the multi-file and multi-chunk paths of
the reader are used.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import hp_msgs_type_names
from foxglove_support import decode_with_foxglove, differences, dumped_messages, topic_counts, topic_errors
from msgs_support import STANDARD_TYPES, filled_message, to_plain

from hp_bag.messages import message_class
from hp_bag.writer import BagWriter

pytestmark = pytest.mark.ros

TYPES = [*hp_msgs_type_names(), *STANDARD_TYPES]


def topic_of(type_name: str) -> str:
    return "/" + type_name.replace("/", "_")


def test_every_recorded_type_decodes_in_foxglove(tmp_path: Path) -> None:
    from rclpy.serialization import serialize_message

    sent: dict[str, list[object]] = {}
    t_ns = 1_700_000_000_000_000_000
    with BagWriter(tmp_path / "bag", chunk_size_bytes=1024, max_file_bytes=60_000) as w:
        for type_name in TYPES:
            cls = message_class(type_name)
            tid = w.add_topic(topic_of(type_name), type_name)
            msgs = [filled_message(cls, 1, wide=True), filled_message(cls, 40), filled_message(cls, 80, wide=True)]
            sent[topic_of(type_name)] = [to_plain(m) for m in msgs]
            for m in msgs:
                t_ns += 1_000_000
                w.write(tid, serialize_message(m), t_ns)
    files = sorted((tmp_path / "bag").glob("*.mcap"), key=lambda f: int(f.stem.rsplit("_", 1)[1]))  # bag_2 before bag_10
    assert len(files) >= 2

    report = decode_with_foxglove(tmp_path / "bag", dump_topics=sent)
    assert [Path(f["path"]).name for f in report["files"]] == [f.name for f in files]  # via metadata.yaml
    schema_names: set[str] = set()
    for f in report["files"]:
        assert f["reader"] == "indexed" and f["header"]["profile"] == "ros2"
        schemas = {s["name"]: s for s in f["schemas"].values()}
        assert {n: s["encoding"] for n, s in schemas.items() if s["encoding"] != "ros2msg"} == {}
        assert {n: s.get("error") for n, s in schemas.items() if s["parse"] != "ok"} == {}
        schema_names |= set(schemas)
    assert schema_names == set(TYPES) and report["totals"]["schemas_failed"] == 0
    assert topic_errors(report) == {}
    assert topic_counts(report) == {t: (len(v), len(v)) for t, v in sent.items()}
    # CDR of a type without fields holds one placeholder byte, which the reader leaves unread
    empty = {topic_of(t) for t in TYPES if not message_class(t).get_fields_and_field_types()}
    trailing = {topic for f in report["files"] for topic, t in f["topics"].items() if t["trailing_bytes"]}
    assert trailing == empty
    decoded = dumped_messages(report)
    for topic, expected in sent.items():
        assert differences(expected, decoded[topic], topic) == []

    # one file on its own (no metadata.yaml), as Foxglove opens a dropped .mcap
    single = decode_with_foxglove(files[0])
    assert single["kind"] == "file" and single["totals"]["decode_failed"] == 0
    assert single["totals"]["decoded_ok"] == sum(t["message_count"] for t in report["files"][0]["topics"].values())
