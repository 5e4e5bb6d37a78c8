"""The player (:class:`hp_bag.player.Player`) on a node of the harness: a live run of the
twin's nodes (road, simulator) recorded, replayed and recorded again (the same bytes in the
same per-topic order); what the player selects, renames, skips, clocks and loops; damaged logs
refused by ``hp-play`` before it starts ROS. The player's timing against the wall clock (its
lateness at rate 1, ``--fast`` against the recorded pace) is measured by
tests/benchmarks/bench_recorder.py."""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hp_bag.reader import BagReader

pytestmark = pytest.mark.ros


def reliable(depth: int = 1000) -> Any:
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def by_topic(path: Path) -> dict[str, list[tuple[int, int, bytes]]]:
    """(log time, publish time, payload) per topic, in recorded order."""
    out: dict[str, list[tuple[int, int, bytes]]] = {}
    with BagReader(path) as r:
        for m in r.messages():
            out.setdefault(m.topic, []).append((m.log_time_ns, m.publish_time_ns, m.data))
    return out


def ride_payloads(n: int, seed: int = 0) -> list[bytes]:
    """n distinct RideState messages (serialised), sample_index 0..n-1, stamp k ms."""
    from rclpy.serialization import serialize_message

    from hp_ros.telemetry.ride_codec import ride_state_message

    rng = np.random.default_rng(seed)
    rows = rng.normal(size=(n, 33))
    rows[:, 13:17] = rng.integers(0, 2, size=(n, 4))
    return [serialize_message(ride_state_message(rows[k], sample_index=k, stamp_ns=k * 1_000_000,
                                                 static_strut_load_n=(1.0, 2.0, 3.0, 4.0))) for k in range(n)]


def test_a_live_run_recorded_replayed_and_recorded_again_is_the_same_log(twin: Any, tmp_path: Path) -> None:
    from hp_bag.player import Player, PlayOptions
    from hp_bag.recorder import Recorder, TopicSelection
    from hp_bag.writer import BagWriter
    from hp_msgs.msg import RunMetrics
    from hp_ros.nodes.road_node import RoadNode
    from hp_ros.nodes.simulator_node import SimulatorNode
    from hp_ros.qos import latched_qos

    topics = ("/twin/ride_state", "/twin/road", "/twin/imu")
    twin.add(SimulatorNode, namespace="/twin", duration_s=1.0, warmup_s=0.2)
    metrics = twin.collect(RunMetrics, "/twin/run_metrics", latched_qos())
    first = BagWriter(tmp_path / "first")
    recorder = Recorder(twin.node("hp_recorder"), first, TopicSelection(topics=topics))
    twin.add(RoadNode, namespace="/twin", duration_s=1.0, wait_for_nodes="simulator,/hp_recorder")
    twin.settle()
    recorder.discover()
    twin.until(lambda: metrics, sim_s=10.0, what="the stream's run metrics", step_s=0.02)
    recorder.finish(twin.executor)
    recorder.close()
    first.finish()
    for node in list(twin.twin_nodes):  # the twin goes: the player alone publishes on its topics
        twin.remove(node)
    a = by_topic(tmp_path / "first")
    assert set(a) == set(topics) and all(len(a[t]) >= 1000 for t in topics)

    second = BagWriter(tmp_path / "second")
    recorder = Recorder(twin.node("hp_recorder_second"), second, TopicSelection(topics=topics))
    with BagReader(tmp_path / "first") as reader:
        player = Player(twin.node("hp_player"), reader, PlayOptions(fast=True, wait_for_subscribers=1))
        twin.settle()
        recorder.discover()
        result = player.play()  # as fast as the recorder acknowledges (it keeps all)
    assert result.published == {t: len(a[t]) for t in topics} and result.loops == 1 and result.stopped_by == "end"
    twin.settle()
    recorder.finish(twin.executor)
    recorder.close()
    second.finish()
    b = by_topic(tmp_path / "second")
    for topic in topics:
        assert [p for _, _, p in b[topic]] == [p for _, _, p in a[topic]], topic  # same bytes, same per-topic order
    with BagReader(tmp_path / "first") as ra, BagReader(tmp_path / "second") as rb:
        assert {t: (i.type_name, i.message_count) for t, i in ra.topics.items()} == {
            t: (i.type_name, i.message_count) for t, i in rb.topics.items()}
        assert [q.reliability for q in rb.topics["/twin/road"].offered_qos] == ["reliable"]  # the player's offer


def test_player_selects_remaps_offsets_clocks_and_loops(twin: Any, tmp_path: Path) -> None:
    from rosgraph_msgs.msg import Clock

    from hp_bag.player import Player, PlayOptions
    from hp_bag.writer import BagWriter
    from hp_msgs.msg import RideState

    payloads = ride_payloads(100, seed=2)
    with BagWriter(tmp_path / "src") as w:  # /ride_state every 1 ms from t = 5 s, /other beside it
        ride = w.add_topic("/ride_state", "hp_msgs/msg/RideState")
        other = w.add_topic("/other", "hp_msgs/msg/RideState")
        for k, data in enumerate(payloads):
            w.write(ride, data, 5 * 10**9 + k * 1_000_000)
            w.write(other, data, 5 * 10**9 + k * 1_000_000 + 1)
    node = twin.node("bag_test_play")
    got: list[bytes] = []
    clocks: list[int] = []
    node.create_subscription(RideState, "/replayed", got.append, reliable(), raw=True)
    # (the player's /clock is the log time; the nodes of the harness follow the test clock, which
    # sets their time again at every step)
    node.create_subscription(Clock, "/clock", lambda m: clocks.append(m.clock.sec * 10**9 + m.clock.nanosec),
                             reliable(depth=100))

    opts = PlayOptions(fast=True, topics=("/ride_state",), remap=(("/ride_state", "/replayed"),), start_offset_s=0.05,
                       clock=True, wait_for_subscribers=1)
    with BagReader(tmp_path / "src") as reader:
        player = Player(twin.node("hp_player"), reader, opts)
        twin.settle()
        result = player.play()
        publishers = {i.node_name for i in node.get_publishers_info_by_topic("/other")}
    twin.until(lambda: len(got) >= 50 and len(clocks) >= 50, sim_s=1.0, what="the replayed messages and clock")
    assert got == payloads[50:]  # selected, remapped, from the offset on, bytes as recorded
    assert result.published == {"/replayed": 50} and result.loops == 1
    assert clocks == [5 * 10**9 + k * 1_000_000 for k in range(50, 100)]  # /clock = log time, once per time
    assert "hp_player" not in publishers  # a topic not selected is not offered

    got.clear()
    stop = threading.Event()
    out: dict[str, Any] = {}
    with BagReader(tmp_path / "src") as reader:
        player = Player(twin.node("hp_player_loop"), reader, PlayOptions(
            # (at the recorded rate, 1 kHz: at 20 times it a loop floods the keep-last queue of the
            # recorded QoS faster than a loaded machine's harness takes the messages)
            rate=1.0, topics=("/ride_state",), remap=(("/ride_state", "/replayed"),), loop=True, wait_for_subscribers=1),
            stop)
        twin.settle()
        thread = threading.Thread(target=lambda: out.setdefault("result", player.play()), daemon=True)
        thread.start()  # a loop plays until stopped: here in a thread while the harness takes what it sends
        twin.until(lambda: len(got) >= 150, sim_s=60.0, what="one and a half passes of the loop")
        stop.set()
        thread.join(timeout=10.0)
    assert not thread.is_alive()
    assert out["result"].loops >= 1 and out["result"].stopped_by == "stopped"
    assert got[:150] == payloads + payloads[:50]


def test_player_refuses_damaged_logs_in_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``hp-play`` on a cut, a corrupted or a missing file: one line on stderr and exit code 2,
    before ROS starts (so this runs its main in this process)."""
    from hp_bag import player as player_module
    from hp_bag.writer import BagWriter

    with BagWriter(tmp_path / "ok") as w:
        tid = w.add_topic("/ride_state", "hp_msgs/msg/RideState")
        for k, data in enumerate(ride_payloads(200)):
            w.write(tid, data, k)
    data = (tmp_path / "ok" / "ok_0.mcap").read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[: len(data) * 2 // 3])
    (tmp_path / "flip.mcap").write_bytes(data[:300] + bytes([data[300] ^ 0x10]) + data[301:])
    for name in ("cut.mcap", "flip.mcap", "missing.mcap"):
        assert player_module.main([str(tmp_path / name)]) == 2, name
        captured = capsys.readouterr()
        lines = captured.err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("hp-play: error: ") and captured.out == "", (name, captured)
