"""``hp-twin bag record -a -s mcap --storage-preset-profile zstd_fast -d 10`` in one process on
the test clock: the recorder made from that command line records a live twin (road and
simulator in /twin) for 25 s of sim time; the bag splits into files of 10 s of log time (the
recorder's clock: sim time), every file opens in rosbags and in Foxglove's libraries message
for message, its chunks are zstd at mcap's fastest level, and ``bag info`` prints the layout of
``ros2 bag info`` with each topic's count."""

from __future__ import annotations

import re
import threading
from pathlib import Path
from typing import Any

import pytest
from foxglove_support import decode_with_foxglove, topic_counts, topic_errors

pytestmark = pytest.mark.ros

COMMAND = ["-a", "-s", "mcap", "--storage-preset-profile", "zstd_fast", "-d", "10"]
SIM_S = 25.0


@pytest.mark.slow(seconds=20)
def test_a_recording_on_sim_time_splits_every_10_s_and_opens_in_rosbags_foxglove_and_bag_info(
        twin: Any, tmp_path: Path, capsys: Any) -> None:
    from mcap.reader import make_reader
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rosbags.highlevel import AnyReader

    from hp_bag.cli import main as bag_main
    from hp_bag.recorder import Recorder, record_settings
    from hp_ros.nodes.road_node import RoadNode
    from hp_ros.nodes.simulator_node import SimulatorNode

    settings = record_settings([*COMMAND, "-o", str(tmp_path / "bag")])
    assert settings.writer_options["max_file_duration_s"] == 10.0 and settings.selection.all_topics
    writer = settings.writer()
    # the recorder's node as hp-record runs it, on a SingleThreadedExecutor (its callback takes
    # what else is waiting itself) in a thread of its own, on the test clock
    recorder_node = Node("recorder", context=twin.context, start_parameter_services=False,
                         parameter_overrides=[Parameter("use_sim_time", value=True)])
    twin.nodes.append(recorder_node)  # (the harness sets its clock at every step)
    recorder = Recorder(recorder_node, writer, settings.selection, discovery_period_s=0.05, writer_lock=threading.Lock())
    executor = SingleThreadedExecutor(context=twin.context)
    executor.add_node(recorder_node)
    done = threading.Event()

    def spin() -> None:
        while not done.is_set():
            executor.spin_once(timeout_sec=0.01)

    spinning = threading.Thread(target=spin, daemon=True)
    spinning.start()
    twin.add(SimulatorNode, namespace="/twin", duration_s=20.0, warmup_s=1.0, publish_decimation=10)
    twin.add(RoadNode, namespace="/twin", duration_s=20.0, loop=True, wait_for_nodes="simulator,/recorder")
    start = twin.now_s
    # the recorder discovers in its own thread, in wall time: the clock stands still until it
    # reads every streaming topic, so that its first message of each is the first one sent
    streams = {"/twin/road", "/twin/ride_state", "/twin/imu", "/diagnostics"}
    twin.settle_until(lambda: streams <= set(recorder.topics), "the recorder to subscribe to the twin's streams")
    twin.run_for(SIM_S - (twin.now_s - start), step_s=0.01)
    twin.stop()
    done.set()
    spinning.join(timeout=10)
    recorder.drain(executor, limit_s=5.0)
    recorder.store_accounting()
    recorder.close()
    twin.nodes.remove(recorder_node)
    executor.remove_node(recorder_node)
    recorder_node.destroy_node()
    summary = writer.finish()

    # files of 10 s of sim time each: [100, 110), [110, 120), [120, 125]
    assert len(summary.files) == 3, summary.files
    for f in summary.files:
        assert f.message_count and f.end_ns - f.start_ns < 10 * 10**9
    assert summary.files[1].start_ns - summary.files[0].start_ns == pytest.approx(10e9, abs=0.02e9)
    assert all(100e9 <= f.start_ns <= 126e9 for f in summary.files)  # the test clock's time, not the wall clock's
    counts = {t.name: t.message_count for t in summary.topics}
    assert counts["/twin/road"] >= 23_000 and counts["/twin/ride_state"] >= 2_000
    for f in summary.files:
        with f.path.open("rb") as fh:
            chunks = list(make_reader(fh).get_summary().chunk_indexes)
        assert chunks and {c.compression for c in chunks} == {"zstd"}

    # rosbags reads the directory, Foxglove's libraries every file
    with AnyReader([tmp_path / "bag"]) as reader:
        seen: dict[str, int] = {}
        for connection, _, raw in reader.messages():
            reader.deserialize(raw, connection.msgtype)
            seen[connection.topic] = seen.get(connection.topic, 0) + 1
    assert seen == {t: n for t, n in counts.items() if n}
    report = decode_with_foxglove(tmp_path / "bag")
    assert not topic_errors(report)
    assert {t: ok for t, (ok, _) in topic_counts(report).items() if ok} == {t: n for t, n in counts.items() if n}

    # ros2 bag info's layout, with each topic's count
    assert bag_main(["info", str(tmp_path / "bag")]) == 0
    out = capsys.readouterr().out
    lines = out.splitlines()
    assert lines[0] == "" and lines[1] == f"Files:             {summary.files[0].path.name}"
    assert lines[2:4] == [f"                   {f.path.name}" for f in summary.files[1:]]
    assert re.match(r"Bag size:          \d+\.\d (KiB|MiB)$", lines[4])
    assert lines[5:7] == ["Storage id:        mcap", "ROS Distro:        kilted"]
    assert re.match(r"Duration:          2[45]\.\d{9}s$", lines[7]), lines[7]
    assert re.match(r"Start:             \w{3} [ \d]\d \d{4} \d\d:\d\d:\d\d\.\d{9} \(1\d\d\.\d{9}\)$", lines[8])
    assert lines[10] == f"Messages:          {summary.message_count}"
    topic_lines = [line.strip().removeprefix("Topic information: ") for line in lines[11:-2]]
    assert topic_lines == [f"Topic: {t} | Type: {next(x.type_name for x in summary.topics if x.name == t)} | "
                           f"Count: {counts[t]} | Serialization Format: cdr" for t in sorted(counts)]
    assert lines[-2:] == ["Service:           0", "Service information: "]
