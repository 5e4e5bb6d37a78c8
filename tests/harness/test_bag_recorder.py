"""The recorder (:class:`hp_bag.recorder.Recorder`) on a node of the harness, recording the
twin's nodes (road, simulator) on the test clock into a :class:`hp_bag.writer.BagWriter`.

What it records by default and how (raw bytes, QoS adapted to the publishers, the accounting
of what the publishers sent against what the bag holds, log times on the node's clock), a
recorded run scored by ``hp-score`` and its road replayed to the bit, and ``hp-record``'s exit
path when writing fails. Its discovery timer runs on the steady clock; the tests call
``discover()`` where a topic is to be picked up.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader

from hp_bag.accounting import CUSTOM_DATA_KEY, read_summary
from hp_bag.qos import parse_offered_qos
from hp_bag.reader import BagReader

pytestmark = pytest.mark.ros


def reliable(depth: int = 1000, transient: bool = False, best_effort: bool = False) -> Any:
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST if best_effort or transient else HistoryPolicy.KEEP_ALL, depth=depth,
        reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if transient else DurabilityPolicy.VOLATILE,
    )


def by_topic(path: Path) -> dict[str, list[tuple[int, int, bytes]]]:
    """(log time, publish time, payload) per topic, in recorded order."""
    out: dict[str, list[tuple[int, int, bytes]]] = {}
    with BagReader(path) as r:
        for m in r.messages():
            out.setdefault(m.topic, []).append((m.log_time_ns, m.publish_time_ns, m.data))
    return out


def raw_collect(twin: Any, node: Any, msg_type: Any, topic: str, qos: Any) -> list[bytes]:
    """Every message of ``topic`` as its CDR bytes, in arrival order."""
    got: list[bytes] = []
    node.create_subscription(msg_type, topic, got.append, qos, raw=True)
    return got


def test_the_twins_topics_are_recorded_raw_with_their_qos_on_the_nodes_clock_and_accounted(twin: Any, tmp_path: Path) -> None:
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import Imu
    from std_msgs.msg import String

    from hp_bag.recorder import Recorder, TopicSelection
    from hp_bag.writer import BagWriter
    from hp_msgs.msg import RideState, RoadExcitation, RunMetrics
    from hp_ros.nodes.road_node import RoadNode
    from hp_ros.nodes.simulator_node import SimulatorNode
    from hp_ros.qos import latched_qos, stream_qos

    wall = time.monotonic()
    twin.add(SimulatorNode, namespace="/twin", duration_s=1.0, warmup_s=0.2)
    test = twin.node("bag_test")
    chatter = test.create_publisher(String, "/chatter", reliable())  # not a default type: not recorded
    rides = raw_collect(twin, test, RideState, "/twin/ride_state", stream_qos())
    roads = raw_collect(twin, test, RoadExcitation, "/twin/road", stream_qos())
    metrics = twin.collect(RunMetrics, "/twin/run_metrics", latched_qos())
    writer = BagWriter(tmp_path / "bag", chunk_size_bytes=16 * 1024)
    recorder = Recorder(twin.node("hp_recorder"), writer, TopicSelection())
    twin.settle()
    recorder.discover()
    assert "/twin/ride_state" in recorder.topics and "/twin/road" not in recorder.topics  # no road node yet
    start_ns = int(round(twin.now_s * 1e9))
    # the road appears later: picked up by the next discovery; its stream starts once the recorder reads it
    twin.add(RoadNode, namespace="/twin", duration_s=1.0, wait_for_nodes="simulator,/hp_recorder")
    imu = test.create_publisher(Imu, "/truck/imu", reliable(best_effort=True, depth=50))  # best effort, later too
    twin.settle()
    recorder.discover()
    imus = []
    for k in range(30):
        m = Imu()
        m.header.stamp.sec, m.linear_acceleration.z = 200 + k, 9.81 + k
        imus.append(serialize_message(m))
    for data in imus:
        imu.publish(data)
        twin.step(0.001)
    chatter.publish(String(data="not recorded"))
    twin.until(lambda: metrics, sim_s=10.0, what="the stream's run metrics", step_s=0.02)
    twin.stop()  # the nodes' last counts on /diagnostics
    twin.settle()
    line = recorder.finish(twin.executor)
    end_ns = int(round(twin.now_s * 1e9))
    # the recorder subscribed with what the publishers offer (transient local: a latched topic; best effort)
    infos = {t: i.qos_profile for t in ("/twin/run_metrics", "/truck/imu", "/twin/ride_state")
             for i in test.get_subscriptions_info_by_topic(t) if i.node_name == "hp_recorder"}
    assert infos["/twin/run_metrics"].durability.name == "TRANSIENT_LOCAL"
    assert infos["/truck/imu"].reliability.name == "BEST_EFFORT"
    assert infos["/twin/ride_state"].reliability.name == "RELIABLE"
    recorder.close()
    writer.finish()
    print(f"\n{len(rides)} ride states recorded in {time.monotonic() - wall:.1f} s of wall time")

    got = by_topic(tmp_path / "bag")
    with BagReader(tmp_path / "bag") as r:
        types = {t: i.type_name for t, i in r.topics.items()}
        accounting = read_summary(r.custom_data)
    # every twin topic of a default type (hp_msgs, sensor_msgs Imu, diagnostics), nothing else
    assert {"/twin/ride_state", "/twin/imu", "/twin/road", "/twin/run_metrics", "/diagnostics",
            "/truck/imu"} <= set(types)
    assert all(t.startswith(("hp_msgs/", "sensor_msgs/msg/Imu", "diagnostic_msgs/", "rosgraph_msgs/msg/Clock"))
               for t in types.values()), types
    graph = dict(test.get_topic_names_and_types())
    assert graph["/twin/heartbeat"] == ["std_msgs/msg/Header"] and graph["/chatter"] == ["std_msgs/msg/String"]
    assert not {"/chatter", "/twin/heartbeat", "/rosout", "/parameter_events"} & set(types)
    # the bytes as published, in order, none missing: the ride states and road samples a subscriber of the test got
    assert len(rides) >= 1000 and [p for _, _, p in got["/twin/ride_state"]] == rides
    assert len(roads) >= 1000 and [p for _, _, p in got["/twin/road"]] == roads
    imu_got = [p for _, _, p in got["/truck/imu"]]
    positions = [imus.index(p) for p in imu_got]
    assert positions == sorted(positions) and len(imu_got) >= 27  # best effort: in order, (almost) all
    # log time = when the recorder took the message, on its node's clock (here the test clock); with sim time
    # the publish time is the log time (the sender's clock is not known)
    for topic, rows in got.items():
        log_times = [t for t, _, _ in rows]
        assert log_times == sorted(log_times), topic
        assert all(pt == lt for lt, pt, _ in rows), topic
    ride_times = [t for t, _, _ in got["/twin/ride_state"]]
    assert start_ns <= ride_times[0] and ride_times[-1] <= end_ns  # the test clock's readings (not the wall clock's)
    assert ride_times[-1] - ride_times[0] >= 0.9e9  # the 1 s stream, paced by the test clock
    # the accounting: each twin publisher's last count against the bag, nothing lost
    for topic in ("/twin/ride_state", "/twin/imu", "/twin/road", "/twin/run_metrics"):
        a = accounting[topic]
        assert a.published == a.recorded == len(got[topic]) and a.lost == 0 and a.before_subscription == 0, (topic, a)
    assert accounting["/truck/imu"].published is None  # the test's publisher reports no count
    assert line.startswith("nothing lost"), line

    # the independent readers, as a directory and as a file
    bag = tmp_path / "bag"
    (mcap_file,) = sorted(bag.glob("*.mcap"))
    for source in (bag, mcap_file):
        with AnyReader([source]) as r:
            assert {c.topic: c.msgtype for c in r.connections} == types
            for topic in ("/twin/ride_state", "/truck/imu"):
                conns = [c for c in r.connections if c.topic == topic]
                assert [bytes(raw) for _, _, raw in r.messages(connections=conns)] == [p for _, _, p in got[topic]]
            (mconn,) = [c for c in r.connections if c.topic == "/twin/run_metrics"]
            assert mconn.ext.offered_qos_profiles[0].durability.name == "TRANSIENT_LOCAL"
            metric = r.deserialize(bytes(next(r.messages(connections=[mconn]))[2]), "hp_msgs/msg/RunMetrics")
            assert metric.objective == metrics[-1].objective
    with mcap_file.open("rb") as fh:  # the mcap ros2 decoder
        mcap_reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        channels = mcap_reader.get_summary().channels.values()
        assert all(c.metadata["topic_type_hash"].startswith("RIHS01_") for c in channels)
        decoded = [(c.topic, d) for _, c, _, d in mcap_reader.iter_decoded_messages(log_time_order=False)]
    indices = [d.sample_index for t, d in decoded if t == "/twin/ride_state"]
    assert indices == list(range(indices[0], indices[0] + len(rides)))
    assert [d.linear_acceleration.z for t, d in decoded if t == "/truck/imu"] == [9.81 + k for k in positions]
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    assert counts == {t: len(got.get(t, ())) for t in types}  # a topic without messages too (the episode's)
    qos = {t["topic_metadata"]["name"]: parse_offered_qos(t["topic_metadata"]["offered_qos_profiles"])
           for t in meta["topics_with_message_count"]}
    assert qos["/truck/imu"][0].reliability == "best_effort" and qos["/twin/ride_state"][0].reliability == "reliable"
    assert all(t["topic_metadata"]["type_description_hash"].startswith("RIHS01_") for t in meta["topics_with_message_count"])
    assert json.loads(meta["custom_data"][CUSTOM_DATA_KEY])["/twin/ride_state"]["lost"] == 0


def ride_payloads(n: int, seed: int = 0) -> list[bytes]:
    """n distinct RideState messages (serialised), sample_index 0..n-1, stamp k ms."""
    from rclpy.serialization import serialize_message

    from hp_ros.telemetry.ride_codec import ride_state_message

    rng = np.random.default_rng(seed)
    rows = rng.normal(size=(n, 33))
    rows[:, 13:17] = rng.integers(0, 2, size=(n, 4))
    sl = (1.0, 2.0, 3.0, 4.0)
    return [serialize_message(ride_state_message(rows[k], sample_index=k, stamp_ns=k * 1_000_000, static_strut_load_n=sl))
            for k in range(n)]


def test_hp_record_finishes_the_bag_when_writing_fails_and_stamps_by_the_wall_clock(
        twin: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """``hp-record``'s main (in this process: no spin of the harness is needed, the test's
    publisher is transient local, so the recorder gets its history when it subscribes) hits a
    fault at its 51st write: the exception comes out, and the bag is finished with the 50
    messages before it. Without sim time a message's log time is the system clock's receive
    time and its publish time the DDS source timestamp (when the publisher sent it, not its
    header stamp)."""
    from hp_bag import recorder as recorder_module
    from hp_bag.writer import BagWriter
    from hp_msgs.msg import RideState

    original = BagWriter.write
    calls = {"n": 0}

    def failing_write(self: BagWriter, *args: Any, **kwargs: Any) -> None:  # the 51st message hits a fault
        calls["n"] += 1
        if calls["n"] > 50:
            raise RuntimeError("injected fault while writing")
        original(self, *args, **kwargs)

    monkeypatch.setattr(BagWriter, "write", failing_write)
    pub = twin.node("bag_test_fault").create_publisher(RideState, "/ride_state", reliable(depth=100, transient=True))
    payloads = ride_payloads(100, seed=9)
    sent_from = time.time_ns()
    for data in payloads:
        pub.publish(data)
    sent_until = time.time_ns()
    with pytest.raises(RuntimeError, match="injected fault"):
        recorder_module.main(["-o", str(tmp_path / "bag"), "--topics", "/ride_state", "--duration-s", "30",
                              "-p", "50"])
    done = time.time_ns()
    got = by_topic(tmp_path / "bag")  # finished: footer, summary, metadata.yaml
    assert [p for _, _, p in got["/ride_state"]] == payloads[:50]
    with AnyReader([tmp_path / "bag"]) as r:
        assert r.message_count == 50
    for log_ns, publish_ns, _ in got["/ride_state"]:
        assert sent_from <= publish_ns <= sent_until <= log_ns <= done  # sent, then received (later, on subscribing)
    publish_times = [pt for _, pt, _ in got["/ride_state"]]
    assert publish_times == sorted(publish_times) and publish_times[-1] > publish_times[0]
    assert publish_times[0] != 0  # not the header stamp (sample k at k ms)


def test_a_recorded_run_scores_as_the_simulator_and_its_road_replays_to_the_bit(twin: Any, tmp_path: Path,
                                                                                capsys: pytest.CaptureFixture[str]) -> None:
    """A run and its baseline (simulated here) and its road, published and recorded with the run
    configuration as metadata; ``hp-score`` of the bag gives the simulator's metrics and the
    eq. 19 objective; the road, replayed by the player with ``--topics /road --remap
    /road:=/road_again`` (the README's form) and recorded again, is the original road to the
    bit, so it drives the simulator exactly as the original did."""
    from rclpy.serialization import serialize_message

    from hp_bag import player as player_module
    from hp_bag.player import Player, PlayOptions, parse_remaps
    from hp_bag.process import split_ros_args
    from hp_bag.recorder import Recorder, TopicSelection, metadata_records
    from hp_bag.writer import BagWriter
    from hp_msgs.msg import RideState, RoadExcitation
    from hp_ros.telemetry import score
    from hp_ros.telemetry.ride_codec import fill_road_excitation, ride_state_message
    from hp_ros.telemetry.ride_log import read_road_profile
    from hp_ros.telemetry.run_config import RUN_CONFIG_RECORD, run_config_metadata
    from hp_sim.config import RunConfig, SuspensionDesign, TwinConfig
    from hp_sim.integrator import simulate
    from hp_sim.metrics import objective, ride_metrics
    from hp_sim.road import iso8608_road

    cfg = TwinConfig(run=RunConfig(duration_s=2.5, warmup_s=0.5))
    (tmp_path / "run_config.yaml").write_text(yaml.safe_dump(run_config_metadata(cfg, seed=0)))
    road = iso8608_road(cfg.road, cfg.vehicle, cfg.run)
    design = SuspensionDesign.from_vector([7.0e6, 2.85e-3, 3.0e-3, 7.2e6, 2.31e-3, 3.69e-3])
    sig = simulate([design, cfg.design], road.elevation_m, cfg.vehicle, cfg.strut, cfg.run, full=True)
    core = ride_metrics(sig, cfg.vehicle, cfg.strut, cfg.run)
    sl = cfg.vehicle.static_strut_load_n()
    n = cfg.run.n_steps
    step_ns = int(round(cfg.run.step_s * 1e9))

    def states(d: int) -> list[bytes]:
        return [serialize_message(ride_state_message(sig.data[d, k], sample_index=k, stamp_ns=k * step_ns, static_strut_load_n=sl))
                for k in range(n)]

    rate = road.elevation_rate_m_s
    roads = [serialize_message(fill_road_excitation(RoadExcitation(), road.elevation_m[k], rate[k], sample_index=k, stamp_ns=k * step_ns,
                                                    sample_period_s=cfg.run.step_s, speed_m_s=cfg.road.speed_m_s))
             for k in range(n + 1)]
    node = twin.node("bag_test_score")
    sent = {"/road": roads, "/ride_state": states(0), "/baseline/ride_state": states(1)}
    pubs = {t: node.create_publisher(RideState if t.endswith("ride_state") else RoadExcitation, t, reliable()) for t in sent}
    metadata = metadata_records([f"{RUN_CONFIG_RECORD}={tmp_path / 'run_config.yaml'}"], [])
    writer = BagWriter(tmp_path / "run", metadata=metadata)
    recorder = Recorder(twin.node("hp_recorder"), writer, TopicSelection())
    twin.settle()
    recorder.discover()
    assert set(sent) <= set(recorder.topics)
    for topic, payloads in sent.items():
        for k in range(0, len(payloads), 500):
            for data in payloads[k:k + 500]:
                pubs[topic].publish(data)
            twin.settle()
    recorder.finish(twin.executor)
    recorder.close()
    writer.finish()

    assert score.main([str(tmp_path / "run"), "--topic", "/ride_state", "--baseline-topic", "/baseline/ride_state",
                       "--json", str(tmp_path / "score.json")]) == 0, capsys.readouterr().err
    result = json.loads((tmp_path / "score.json").read_text())
    assert result["samples"] == n
    for name, value in core.row(0).items():
        got, want = np.asarray(result["metrics"][name], float), np.asarray(value, float)
        assert np.all(np.abs(got - want) <= 1e-9 * np.abs(want)), name
    j = objective(core.select([0]), core.select([1]))[0]
    assert abs(result["objective"] - j) <= 1e-9 * abs(j)

    argv = ["hp-play", str(tmp_path / "run"), "--topics", "/road", "--remap", "/road:=/road_again", "--fast",
            "--wait-for-subscribers", "1"]
    args = player_module._parser().parse_args(split_ros_args(argv)[0][1:])  # as hp-play reads its command line
    options = PlayOptions(fast=args.fast, topics=tuple(args.topics), remap=parse_remaps(args.remap),
                          wait_for_subscribers=args.wait_for_subscribers)
    again = BagWriter(tmp_path / "again")
    recorder = Recorder(twin.node("hp_recorder_again"), again, TopicSelection(topics=("/road_again",)))
    with BagReader(tmp_path / "run") as reader:
        player = Player(twin.node("hp_player"), reader, options)
        twin.settle()
        recorder.discover()
        result_play = player.play()  # as fast as acknowledged (the recorder's subscription keeps all)
    assert result_play.published == {"/road_again": n + 1}
    twin.settle()
    recorder.finish(twin.executor)
    recorder.close()
    again.finish()
    replayed = read_road_profile(tmp_path / "again", "/road_again")
    assert np.array_equal(replayed.elevation_m, road.elevation_m) and np.array_equal(replayed.time_s, road.time_s)
    rerun = simulate([design], replayed.elevation_m, cfg.vehicle, cfg.strut, cfg.run, full=True)
    assert np.array_equal(rerun.data[0], sig.data[0])
