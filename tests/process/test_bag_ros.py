"""Recorder and player nodes with real processes (hp-record, hp-play, hp-recover, hp-score).

Each test publishes from this process (the ``ros`` fixture's private context and domain)
and runs the recorder / player as separate processes, as a user would. Messages are
published as pre-serialised CDR bytes, so "what was published" is known to the byte.

Stated tolerances: replay at rate 1 sends each message at its time since the start of the
log within 5 ms (median) and 30 ms (95 % of messages), measured by the publish times
(DDS source timestamps) of a second recording, on this shared 2-core machine; per-topic order is
exact at any rate (order across different topics is not defined by DDS and not claimed).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from bag_support import complete_chunk_messages
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from nodes_support import hang_forever_in, source_env
from rosbags.highlevel import AnyReader

from hp_bag.qos import parse_offered_qos
from hp_bag.reader import BagReader
from hp_ros.telemetry.ride_codec import fill_road_excitation, ride_state_message
from hp_ros.telemetry.ride_log import read_road_profile, read_run_config
from hp_ros.telemetry.run_config import RUN_CONFIG_RECORD, run_config_metadata
from hp_sim.config import RunConfig, SuspensionDesign, TwinConfig
from hp_sim.integrator import simulate
from hp_sim.metrics import objective, ride_metrics
from hp_sim.road import iso8608_road

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parents[2]


# ------------------------------------------------------------------------------ helpers
def _script(name: str) -> str:
    """A console script of the workspace by name (hp-record in hp_bag, hp-score in hp_ros)."""
    found = sorted((REPO / "ros2_ws" / "install").glob(f"*/lib/*/{name}"))
    assert len(found) == 1, f"console script {name}: found {found}"
    return str(found[0])


class Proc:
    """A child process (hp_bag module or console script) with its output in files; every one
    still running when its test ends is killed (:func:`_no_process_outlives_its_test`)."""

    started: list[subprocess.Popen] = []

    def __init__(self, ros: Any, tmp: Path, name: str, args: Sequence[str], script: bool = False,
                 python_path: Path | None = None) -> None:
        env = source_env(ros.env)
        if python_path is not None:  # first on the path (a sitecustomize there runs at start-up)
            env["PYTHONPATH"] = os.pathsep.join([str(python_path), *filter(None, [env.get("PYTHONPATH")])])
        self.out, self.err = tmp / f"{name}.out", tmp / f"{name}.err"
        cmd = [_script(name)] if script else [sys.executable, "-m", f"hp_bag.{name.split('.')[0]}"]
        with self.out.open("w") as o, self.err.open("w") as e:
            self.p = subprocess.Popen([*cmd, *args], stdout=o, stderr=e, env=env, cwd=tmp)
        Proc.started.append(self.p)

    def signal(self, sig: int) -> None:
        self.p.send_signal(sig)

    def wait(self, timeout_s: float = 30.0) -> int:
        try:
            return self.p.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.p.kill()
            self.p.wait()
            pytest.fail(f"process did not exit within {timeout_s} s; stderr:\n{self.stderr}")

    @property
    def stderr(self) -> str:
        return self.err.read_text()



@pytest.fixture(autouse=True)
def _no_process_outlives_its_test() -> Any:
    yield
    while Proc.started:
        p = Proc.started.pop()
        if p.poll() is None:
            p.kill()
            p.wait(timeout=10)


def reliable(depth: int = 1000, transient: bool = False, best_effort: bool = False) -> Any:
    """Reliable publishers keep all (a writer then never drops what a reader has not acknowledged)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST if best_effort or transient else HistoryPolicy.KEEP_ALL, depth=depth,
        reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if transient else DurabilityPolicy.VOLATILE,
    )


def wait_matched(ros: Any, pubs: Sequence[Any], what: str, n: int = 1) -> None:
    ros.spin_until(lambda: all(p.get_subscription_count() >= n for p in pubs), 30.0, what)


def publish_all(ros: Any, pub: Any, payloads: Sequence[bytes]) -> None:
    """Publish raw CDR payloads as fast as possible; return once the subscribers acknowledged all."""
    from rclpy.duration import Duration

    for data in payloads:
        pub.publish(data)
    assert pub.wait_for_all_acked(Duration(seconds=20)), "subscriber did not acknowledge"


def ride_payloads(n: int, seed: int = 0) -> list[bytes]:
    """n distinct RideState messages (serialised), sample_index 0..n-1, stamp k ms."""
    from rclpy.serialization import serialize_message

    rng = np.random.default_rng(seed)
    rows = rng.normal(size=(n, 33))
    rows[:, 13:17] = rng.integers(0, 2, size=(n, 4))
    sl = (1.0, 2.0, 3.0, 4.0)
    return [serialize_message(ride_state_message(rows[k], sample_index=k, stamp_ns=k * 1_000_000, static_strut_load_n=sl))
            for k in range(n)]


def by_topic(path: Path) -> dict[str, list[tuple[int, int, bytes]]]:
    """(log time, publish time, payload) per topic, in recorded order, read by our reader."""
    out: dict[str, list[tuple[int, int, bytes]]] = {}
    with BagReader(path) as r:
        for m in r.messages():
            out.setdefault(m.topic, []).append((m.log_time_ns, m.publish_time_ns, m.data))
    return out


# ------------------------------------------------------------------------------ tests
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_record_default_topics_raw_and_finish_on_signal(ros: Any, tmp_path: Path, sig: int) -> None:
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import Imu
    from std_msgs.msg import String

    from hp_msgs.msg import RideState

    node = ros.node("bag_test_pub")
    ride = node.create_publisher(RideState, "/ride_state", reliable())
    diag = node.create_publisher(DiagnosticArray, "/diagnostics", reliable(depth=50, transient=True))
    chatter = node.create_publisher(String, "/chatter", reliable())  # not a default topic
    rec = Proc(ros, tmp_path, "hp-record", ["-o", "bag", "--discovery-period-s", "0.1"], script=True)
    wait_matched(ros, [ride, diag], "the recorder to subscribe to /ride_state and /diagnostics")
    imu = node.create_publisher(Imu, "/truck/imu", reliable(best_effort=True, depth=50))  # appears later
    wait_matched(ros, [imu], "the recorder to discover /truck/imu while running")

    rides = ride_payloads(1500)  # 500 before the signal, then a 1 kHz stream during it
    diags = []
    for k in range(20):
        d = DiagnosticArray()
        d.header.stamp.sec = 100 + k
        d.status = [DiagnosticStatus(level=DiagnosticStatus.WARN, name=f"strut {k % 4}", message="bump stop")]
        diags.append(serialize_message(d))
    imus = []
    for k in range(30):
        m = Imu()
        m.header.stamp.sec, m.linear_acceleration.z = 200 + k, 9.81 + k
        imus.append(serialize_message(m))
    t_start = time.time_ns()
    publish_all(ros, ride, rides[:500])
    publish_all(ros, diag, diags)
    for data in imus:  # best effort: published at a pace the recorder keeps up with
        imu.publish(data)
        ros.executor.spin_once(timeout_sec=0.002)
    chatter.publish(String(data="not recorded"))
    t_end = time.time_ns()
    # the recorder subscribed with what the publishers offer
    infos = {i.topic_type: i.qos_profile for t in ("/diagnostics", "/truck/imu")
             for i in node.get_subscriptions_info_by_topic(t) if i.node_name == "hp_recorder"}
    assert infos["diagnostic_msgs/msg/DiagnosticArray"].durability.name == "TRANSIENT_LOCAL"
    assert infos["sensor_msgs/msg/Imu"].reliability.name == "BEST_EFFORT"
    sent = {"n": 500}

    def stream() -> None:
        if sent["n"] < len(rides):
            ride.publish(rides[sent["n"]])
            sent["n"] += 1

    timer = node.create_timer(0.001, stream)
    ros.spin_until(lambda: sent["n"] >= 600, 20.0, "the stream to be under way")
    rec.signal(sig)  # while messages are still arriving
    ros.spin_until(lambda: rec.p.poll() is not None, 30.0, "the recorder to stop")
    node.destroy_timer(timer)
    assert rec.wait() == 0, rec.stderr
    assert "hp-record: " in rec.stderr and f"stopped by {signal.Signals(sig).name}" in rec.stderr

    bag = tmp_path / "bag"
    got = by_topic(bag)
    assert set(got) == {"/ride_state", "/diagnostics", "/truck/imu"}
    n_ride = len(got["/ride_state"])
    assert [p for _, _, p in got["/ride_state"]] == rides[:n_ride]  # order and bytes, no gap
    assert 600 <= n_ride <= sent["n"]  # everything before the signal, and what came during it
    assert [p for _, _, p in got["/diagnostics"]] == diags
    imu_got = [p for _, _, p in got["/truck/imu"]]
    positions = [imus.index(p) for p in imu_got]
    assert positions == sorted(positions) and len(imu_got) >= 27  # best effort: in order, (almost) all
    # times: receive time on the system clock; publish time = when the publisher sent it (as
    # rosbag2 stores it: the DDS source timestamp), not the header stamp
    log_times = [t for t, _, _ in got["/ride_state"]]
    assert t_start <= log_times[0] <= t_end and log_times == sorted(log_times) and log_times[-1] <= time.time_ns()
    for topic in ("/ride_state", "/diagnostics"):
        sent_times = [pt for _, pt, _ in got[topic]]
        assert sent_times == sorted(sent_times) and t_start <= sent_times[0], topic
        assert all(pt <= lt for lt, pt, _ in got[topic]), topic  # sent before received
    assert [pt for _, pt, _ in got["/diagnostics"]] != [(100 + k) * 10**9 for k in range(20)]  # not the stamps

    expected = {"/ride_state": ("hp_msgs/msg/RideState", rides[:n_ride]), "/diagnostics": ("diagnostic_msgs/msg/DiagnosticArray", diags),
                "/truck/imu": ("sensor_msgs/msg/Imu", imu_got)}
    (mcap_file,) = sorted(bag.glob("*.mcap"))
    for source in (bag, mcap_file):  # the independent reader, as a directory and as a file
        with AnyReader([source]) as r:
            assert {c.topic: c.msgtype for c in r.connections} == {t: v[0] for t, v in expected.items()}
            for topic, (_, payloads) in expected.items():
                conns = [c for c in r.connections if c.topic == topic]
                assert [bytes(raw) for _, _, raw in r.messages(connections=conns)] == payloads
            (dconn,) = [c for c in r.connections if c.topic == "/diagnostics"]
            assert dconn.ext.offered_qos_profiles[0].durability.name == "TRANSIENT_LOCAL"
            msg = r.deserialize(bytes(next(r.messages(connections=[dconn]))[2]), "diagnostic_msgs/msg/DiagnosticArray")
            assert msg.status[0].message == "bump stop"
    with mcap_file.open("rb") as fh:  # the mcap ros2 decoder
        mcap_reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        channels = mcap_reader.get_summary().channels.values()
        assert all(c.metadata["topic_type_hash"].startswith("RIHS01_") for c in channels)
        decoded = [(c.topic, d) for _, c, _, d in mcap_reader.iter_decoded_messages(log_time_order=False)]
    assert [d.sample_index for t, d in decoded if t == "/ride_state"] == list(range(n_ride))
    assert [d.linear_acceleration.z for t, d in decoded if t == "/truck/imu"] == [9.81 + imus.index(p) for p in imu_got]
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    assert counts == {t: len(v[1]) for t, v in expected.items()}
    qos = {t["topic_metadata"]["name"]: parse_offered_qos(t["topic_metadata"]["offered_qos_profiles"])
           for t in meta["topics_with_message_count"]}
    assert qos["/truck/imu"][0].reliability == "best_effort" and qos["/ride_state"][0].reliability == "reliable"
    assert all(t["topic_metadata"]["type_description_hash"].startswith("RIHS01_") for t in meta["topics_with_message_count"])


def test_an_exception_while_recording_still_finishes_the_bag(ros: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import threading

    from hp_bag import recorder as recorder_module
    from hp_bag.writer import BagWriter
    from hp_msgs.msg import RideState

    original = BagWriter.write
    calls = {"n": 0}

    def failing_write(self, *args, **kwargs):  # the 51st message hits a fault (disk, bug, ...)
        calls["n"] += 1
        if calls["n"] > 50:
            raise RuntimeError("injected fault while writing")
        return original(self, *args, **kwargs)

    monkeypatch.setattr(BagWriter, "write", failing_write)
    node = ros.node("bag_test_fault")
    pub = node.create_publisher(RideState, "/ride_state", reliable())
    payloads = ride_payloads(100, seed=9)

    def publish_when_matched() -> None:
        deadline = time.monotonic() + 30
        while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
            time.sleep(0.01)  # a helper thread polling the match (bounded)
        for data in payloads:
            pub.publish(data)

    thread = threading.Thread(target=publish_when_matched, daemon=True)
    thread.start()
    with pytest.raises(RuntimeError, match="injected fault"):
        recorder_module.main(["-o", str(tmp_path / "bag"), "--topics", "/ride_state", "--duration-s", "30"])
    thread.join(timeout=10)
    with BagReader(tmp_path / "bag") as r:  # finished: footer, summary, metadata.yaml
        assert [m.data for m in r.messages()] == payloads[:50]
    with AnyReader([tmp_path / "bag"]) as r:
        assert r.message_count == 50


def test_sigkill_leaves_a_file_that_recover_repairs(ros: Any, tmp_path: Path) -> None:
    from hp_msgs.msg import RideState

    node = ros.node("bag_test_kill")
    pub = node.create_publisher(RideState, "/ride_state", reliable())
    rec = Proc(ros, tmp_path, "recorder", ["-o", "bag", "--chunk-size-kb", "16", "--chunk-interval-s", "0.2",
                                           "--meta", "hp_twin.run_config:seed=4"])
    wait_matched(ros, [pub], "the recorder to subscribe")
    payloads = ride_payloads(3000, seed=1)
    publish_all(ros, pub, payloads[:2900])
    live = tmp_path / "bag" / "bag_0.mcap"
    # the chunk interval closes the open chunk: everything published so far reaches the file
    ros.spin_until(lambda: len(complete_chunk_messages(live)) == 2900, 10.0, "2900 messages in complete chunks")
    for data in payloads[2900:]:
        pub.publish(data)
    rec.signal(signal.SIGKILL)
    rec.wait()
    saved = complete_chunk_messages(live)
    assert 2900 <= len(saved) <= 3000 and saved == payloads[: len(saved)]
    with pytest.raises(Exception, match="hp-recover"):
        BagReader(tmp_path / "bag")

    fix = Proc(ros, tmp_path, "hp-recover", [str(tmp_path / "bag")], script=True)
    assert fix.wait() == 0, fix.stderr
    assert f"{len(saved)} messages saved" in fix.out.read_text()
    for source in (tmp_path / "bag", live):
        with AnyReader([source]) as r:
            assert [bytes(raw) for _, _, raw in r.messages()] == saved
    with BagReader(tmp_path / "bag") as r:
        assert read_run_config(r).raw["seed"] == "4"


@pytest.mark.parametrize("where", ["destroy_node", "drain"])
def test_a_hung_ros_shutdown_still_finishes_the_bag(ros: Any, tmp_path: Path, where: str) -> None:
    """CI once saw hp-record print nothing for 15 s after SIGINT (and SIGTERM), until it was
    killed with its bag unfinished. Here its stop hangs for good (injected by a sitecustomize):
    the watchdog prints where it hangs and finishes the bag; when only the ROS teardown hung
    (``destroy_node``, after the drain) with every message and the accounting, exit 0; when the
    drain itself never ended (``Recorder.finish``), exit 3."""
    from hp_bag.accounting import CUSTOM_DATA_KEY
    from hp_bag.process import STUCK_EXIT_CODE
    from hp_msgs.msg import RideState

    hang = tmp_path / "hang"
    hang.mkdir()
    hang_forever_in(hang, {"destroy_node": "rclpy.node.Node.destroy_node", "drain": "hp_bag.recorder.Recorder.finish"}[where])
    node = ros.node("bag_test_hang")
    pub = node.create_publisher(RideState, "/ride_state", reliable())
    rec = Proc(ros, tmp_path, "hp-record", ["-o", "bag", "--topics", "/ride_state", "--drain-timeout-s", "1",
                                            "--stuck-after-s", "2"], script=True, python_path=hang)
    wait_matched(ros, [pub], "the recorder to subscribe")
    payloads = ride_payloads(300, seed=5)
    publish_all(ros, pub, payloads)
    start = time.monotonic()
    rec.signal(signal.SIGINT)
    code = rec.wait(timeout_s=30.0)
    took = time.monotonic() - start
    err = rec.stderr
    assert 2.5 <= took <= 15.0, took  # 1 s drain + 2 s, and the watchdog acted (not a kill)
    assert "not stopped 3 s after the stop signal (ROS shutdown hangs)" in err, err
    assert "in hang_for_good" in err, err  # where it hung
    assert "(stopped by SIGINT; the ROS shutdown hung, the bag was finished without it);" in err, err
    if where == "drain":
        assert code == STUCK_EXIT_CODE, err
        with AnyReader([tmp_path / "bag"]) as r:  # finished, with what had arrived
            assert 0 < r.message_count <= 300
        return
    assert code == 0, err
    assert "in ros_process" in err and "); nothing lost" in err, err
    with BagReader(tmp_path / "bag") as r:  # finished: summary, footer, metadata.yaml
        assert [m.data for m in r.messages()] == payloads
    with AnyReader([tmp_path / "bag"]) as r:
        assert r.message_count == 300
    info = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    accounting = json.loads(info["custom_data"][CUSTOM_DATA_KEY])
    assert accounting["/ride_state"]["recorded"] == 300 and accounting["/ride_state"]["lost"] == 0


def _record_live(ros: Any, tmp: Path, name: str, seconds: float) -> tuple[Path, dict]:
    """Record /ride_state at 200 Hz and /road at 100 Hz, published on timers for ``seconds``."""
    from rclpy.serialization import serialize_message

    from hp_msgs.msg import RideState, RoadExcitation

    node = ros.node(f"bag_live_{name}")
    ride = node.create_publisher(RideState, "/ride_state", reliable())
    road = node.create_publisher(RoadExcitation, "/road", reliable())
    rec = Proc(ros, tmp, f"recorder.{name}", ["-o", name, "--topics", "/ride_state", "/road"])
    wait_matched(ros, [ride, road], f"recorder {name} to subscribe")
    rides = ride_payloads(int(seconds * 200), seed=3)
    roads = [serialize_message(fill_road_excitation(RoadExcitation(), [k * 1e-3] * 4, [0.0] * 4, sample_index=k,
                                                    stamp_ns=k * 10_000_000, sample_period_s=0.01, speed_m_s=20.0))
             for k in range(int(seconds * 100))]
    sent = {"ride": 0, "road": 0}

    def send(kind: str, pub: Any, payloads: list[bytes]) -> None:
        if sent[kind] < len(payloads):
            pub.publish(payloads[sent[kind]])
            sent[kind] += 1

    timers = [node.create_timer(0.005, lambda: send("ride", ride, rides)), node.create_timer(0.01, lambda: send("road", road, roads))]
    ros.spin_until(lambda: sent["ride"] == len(rides) and sent["road"] == len(roads), seconds + 20, "the live publishing")
    for t in timers:
        node.destroy_timer(t)
    from rclpy.duration import Duration

    assert ride.wait_for_all_acked(Duration(seconds=10)) and road.wait_for_all_acked(Duration(seconds=10))
    rec.signal(signal.SIGINT)
    assert rec.wait() == 0, rec.stderr
    node.destroy_publisher(ride)
    node.destroy_publisher(road)
    return tmp / name, {"/ride_state": rides, "/road": roads}


def _replay(ros: Any, tmp: Path, src: Path, name: str, play_args: Sequence[str]) -> Path:
    rec = Proc(ros, tmp, f"recorder.{name}", ["-o", name, "--topics", "/ride_state", "/road"])
    player = Proc(ros, tmp, f"player.{name}", [str(src), "--wait-for-subscribers", "1", *play_args])
    assert player.wait(60) == 0, player.stderr
    rec.signal(signal.SIGINT)
    assert rec.wait() == 0, rec.stderr
    return tmp / name


def test_record_replay_record_again(ros: Any, tmp_path: Path) -> None:
    first, sent = _record_live(ros, tmp_path, "first", 1.5)
    a = by_topic(first)
    assert {t: [p for _, _, p in v] for t, v in a.items()} == sent

    second = _replay(ros, tmp_path, first, "second", [])  # recorded timing, rate 1
    b = by_topic(second)
    with BagReader(first) as ra, BagReader(second) as rb:
        assert {t: (i.type_name, i.message_count) for t, i in ra.topics.items()} == {
            t: (i.type_name, i.message_count) for t, i in rb.topics.items()}
        assert [q.reliability for q in rb.topics["/road"].offered_qos] == ["reliable"]  # the player's offer
    start_a = min(v[0][0] for v in a.values())
    start_b = min(v[0][1] for v in b.values())
    errors: list[float] = []
    for topic in sent:
        assert [p for _, _, p in b[topic]] == sent[topic]  # same bytes, same per-topic order
        assert all(pb > pa for (_, pa, _), (_, pb, _) in zip(a[topic], b[topic]))  # sent again, later
        # The player's schedule is the first log's times; when it sent each message is the
        # second log's publish time (the DDS source timestamp). The second log's receive
        # times would add the transport: a sample DDS has to resend arrives, with the few
        # behind it, a few hundred ms late (seen in CI: 95th percentile 254 ms).
        errors.extend(abs((pb - start_b) - (ta - start_a)) for (ta, _, _), (_, pb, _) in zip(a[topic], b[topic]))
    errors_ms = np.array(errors) / 1e6
    # The player's own lateness on a shared 2-core machine: median 5 ms, 95 % within 30 ms;
    # a player whose timing drifts or is scaled fails both.
    assert np.median(errors_ms) <= 5.0 and np.percentile(errors_ms, 95) <= 30.0, (
        np.median(errors_ms), np.percentile(errors_ms, 95), np.max(errors_ms))

    third = _replay(ros, tmp_path, second, "third", ["--fast"])  # as fast as acknowledged
    c = by_topic(third)
    for topic in sent:
        assert [p for _, _, p in c[topic]] == sent[topic]
    duration_a = max(v[-1][0] for v in a.values()) - start_a
    duration_c = max(v[-1][0] for v in c.values()) - min(v[0][0] for v in c.values())
    assert duration_c < duration_a / 2  # it really was faster than recorded


def test_scoring_a_recorded_run_and_replaying_its_road(ros: Any, tmp_path: Path) -> None:
    import json

    from rclpy.serialization import serialize_message

    from hp_msgs.msg import RideState, RoadExcitation

    cfg = TwinConfig(run=RunConfig(duration_s=2.5, warmup_s=0.5))
    record = run_config_metadata(cfg, seed=0)
    (tmp_path / "run_config.yaml").write_text(yaml.safe_dump(record))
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
    node = ros.node("bag_test_score")
    pubs = {t: node.create_publisher(c, t, reliable()) for t, c in
            (("/ride_state", RideState), ("/baseline/ride_state", RideState), ("/road", RoadExcitation))}
    rec = Proc(ros, tmp_path, "recorder", ["-o", "run", "--metadata", f"{RUN_CONFIG_RECORD}=run_config.yaml"])
    wait_matched(ros, list(pubs.values()), "the recorder to subscribe")
    publish_all(ros, pubs["/road"], roads)
    publish_all(ros, pubs["/ride_state"], states(0))
    publish_all(ros, pubs["/baseline/ride_state"], states(1))
    rec.signal(signal.SIGINT)
    assert rec.wait() == 0, rec.stderr

    score = Proc(ros, tmp_path, "hp-score", [str(tmp_path / "run"), "--topic", "/ride_state",
                                             "--baseline-topic", "/baseline/ride_state", "--json", "score.json"], script=True)
    assert score.wait(60) == 0, score.stderr
    result = json.loads((tmp_path / "score.json").read_text())
    assert result["samples"] == n
    for name, value in core.row(0).items():
        got, want = np.asarray(result["metrics"][name], float), np.asarray(value, float)
        assert np.all(np.abs(got - want) <= 1e-9 * np.abs(want)), name
    j = objective(core.select([0]), core.select([1]))[0]
    assert abs(result["objective"] - j) <= 1e-9 * abs(j)

    # the road, replayed from the log and recorded again, is the original road to the bit,
    # so it drives the simulator exactly as the original did
    # (renamed on the way with the README's form of --remap: FROM:=TO, a separate argument)
    rec2 = Proc(ros, tmp_path, "recorder.again", ["-o", "again", "--topics", "/road_again"])
    player = Proc(ros, tmp_path, "player", [str(tmp_path / "run"), "--topics", "/road", "--remap", "/road:=/road_again",
                                            "--fast", "--wait-for-subscribers", "1"])
    assert player.wait(60) == 0, player.stderr
    rec2.signal(signal.SIGINT)
    assert rec2.wait() == 0, rec2.stderr
    replayed = read_road_profile(tmp_path / "again", "/road_again")
    assert np.array_equal(replayed.elevation_m, road.elevation_m) and np.array_equal(replayed.time_s, road.time_s)
    again = simulate([design], replayed.elevation_m, cfg.vehicle, cfg.strut, cfg.run, full=True)
    assert np.array_equal(again.data[0], sig.data[0])


def test_log_times_follow_sim_time(ros: Any, tmp_path: Path) -> None:
    from rclpy.duration import Duration
    from rosgraph_msgs.msg import Clock

    from hp_msgs.msg import RideState

    node = ros.node("bag_test_clock")
    clock = node.create_publisher(Clock, "/clock", reliable(depth=10))
    ride = node.create_publisher(RideState, "/ride_state", reliable())
    rec = Proc(ros, tmp_path, "recorder", ["-o", "sim", "--chunk-interval-s", "0.2", "--ros-args", "-p", "use_sim_time:=true"])
    wait_matched(ros, [clock, ride], "the recorder to subscribe")
    ros.spin_until(lambda: clock.get_subscription_count() >= 2, 20.0, "the recorder's time source on /clock")
    tick = {"k": 0}
    c = Clock()

    def publish_clock() -> None:  # sim time runs from 1000 s in 10 ms steps
        c.clock.sec, c.clock.nanosec = divmod(1000 * 10**9 + tick["k"] * 10_000_000, 10**9)
        clock.publish(c)
        tick["k"] += 1

    timer = node.create_timer(0.01, publish_clock)
    live = tmp_path / "sim" / "sim_0.mcap"

    def clock_recorded() -> bool:  # the recorder has taken /clock ticks, so its time source has too
        return len(complete_chunk_messages(live)) >= 5

    ros.spin_until(clock_recorded, 20.0, "the recorder to record /clock ticks")
    payloads = ride_payloads(50, seed=5)
    for data in payloads:
        ride.publish(data)
        ros.executor.spin_once(timeout_sec=0.0)  # keep the clock ticking in between
    assert ride.wait_for_all_acked(Duration(seconds=10))
    node.destroy_timer(timer)
    last_tick_ns = 1000 * 10**9 + (tick["k"] - 1) * 10_000_000
    rec.signal(signal.SIGINT)
    assert rec.wait() == 0, rec.stderr
    got = by_topic(tmp_path / "sim")
    assert [p for _, _, p in got["/ride_state"]] == payloads and "/clock" in got
    log_times = np.array([t for t, _, _ in got["/ride_state"]])
    # receive times in sim time: inside the clock's range (not the wall clock's ~1.8e18 ns)
    assert np.all(log_times >= 1000 * 10**9 + 40_000_000) and np.all(log_times <= last_tick_ns)
    clock_times = [t for t, _, _ in got["/clock"]]
    assert clock_times == sorted(clock_times) and clock_times[-1] <= last_tick_ns


def test_player_selects_remaps_offsets_clocks_and_loops(ros: Any, tmp_path: Path) -> None:
    import threading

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
    node = ros.node("bag_test_play")
    got: list[bytes] = []
    clocks: list[int] = []
    node.create_subscription(RideState, "/replayed", lambda m: got.append(m), reliable(), raw=True)
    node.create_subscription(Clock, "/clock", lambda m: clocks.append(m.clock.sec * 10**9 + m.clock.nanosec), reliable(depth=100))

    def play(options: PlayOptions, stop: threading.Event | None = None) -> tuple[threading.Thread, dict]:
        out: dict = {"reader": BagReader(tmp_path / "src")}
        player = Player(ros.node(f"player_{len(ros.nodes)}"), out["reader"], options, stop)
        thread = threading.Thread(target=lambda: out.setdefault("result", player.play()), daemon=True)
        thread.start()
        return thread, out

    opts = PlayOptions(rate=5.0, topics=("/ride_state",), remap=(("/ride_state", "/replayed"),),
                       start_offset_s=0.05, clock=True, wait_for_subscribers=1)
    thread, out = play(opts)
    ros.spin_until(lambda: not thread.is_alive(), 30.0, "the player to finish")
    ros.spin_until(lambda: len(got) >= 50 and len(clocks) >= 50, 10.0, "the replayed messages and clock")
    out["reader"].close()
    assert got == payloads[50:]  # selected, remapped, from the offset on, bytes as recorded
    assert out["result"].published == {"/replayed": 50} and out["result"].loops == 1
    assert clocks == [5 * 10**9 + k * 1_000_000 for k in range(50, 100)]  # /clock = log time
    assert not [i for i in node.get_publishers_info_by_topic("/other") if i.node_name.startswith("player_")]

    got.clear()
    stop = threading.Event()
    thread, out = play(PlayOptions(rate=20.0, topics=("/ride_state",), remap=(("/ride_state", "/replayed"),),
                                   loop=True, wait_for_subscribers=1), stop)
    ros.spin_until(lambda: len(got) >= 150, 30.0, "one and a half passes of the loop")
    stop.set()
    ros.spin_until(lambda: not thread.is_alive(), 10.0, "the player to stop")
    out["reader"].close()
    assert out["result"].loops >= 1 and out["result"].stopped_by == "stopped"
    assert got[:150] == payloads + payloads[:50]


def test_player_refuses_damaged_logs(ros: Any, tmp_path: Path) -> None:
    from hp_bag.writer import BagWriter

    with BagWriter(tmp_path / "ok") as w:
        tid = w.add_topic("/ride_state", "hp_msgs/msg/RideState")
        for k, data in enumerate(ride_payloads(200)):
            w.write(tid, data, k)
    data = (tmp_path / "ok" / "ok_0.mcap").read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[: len(data) * 2 // 3])
    (tmp_path / "flip.mcap").write_bytes(data[:300] + bytes([data[300] ^ 0x10]) + data[301:])
    for name in ("cut.mcap", "flip.mcap", "missing.mcap"):
        p = Proc(ros, tmp_path, f"player.{name}", [str(tmp_path / name)])
        assert p.wait() == 2
        lines = p.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("hp-play: error: ") and "Traceback" not in p.stderr, p.stderr
