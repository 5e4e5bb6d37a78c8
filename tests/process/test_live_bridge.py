"""The Foxglove WebSocket bridge (hp_live foxglove_bridge) against the live twin, watched by an
independent client of the protocol (@foxglove/ws-protocol under Node, tests/js/ws_client.mjs)
that decodes every message with Foxglove's own @foxglove/rosmsg2-serialization.

One bridge, simulator and road node (namespace /twin, a 2 s road looping at real time) serve
the module; the bridge starts first, so every twin topic is found at run time.
"""

from __future__ import annotations

import array
import math
import os
import socket
import subprocess
import time
from functools import partial
from typing import Any

import pytest
from foxglove_support import JS_DIR, bridge_client_command, parse_client_report, watch_bridge
from nodes_support import WAIT_S, Processes, all_alive, send_goal

pytestmark = [pytest.mark.ros, pytest.mark.timeout(400)]

DURATION_S, WARMUP_S = 2.0, 0.5
#: The twin's topics the bridge must advertise (the episode ones carry data only during an episode).
TWIN_TOPICS = ("/twin/ride_state", "/twin/imu", "/twin/road", "/clock", "/twin/run_metrics", "/diagnostics",
               "/twin/heartbeat", "/twin/episode/ride_state", "/twin/episode/road")
#: The state topics among them (a regular expression): latched, or slow.
STATE_TOPICS = "(/diagnostics|/twin/heartbeat|/twin/run_metrics)"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def start_bridge(procs: Processes, *ros_args: str) -> tuple[Any, str]:
    """A bridge process on a free port, once its server listens; returns it and its URL."""
    port = free_port()
    bridge = procs.start("hp_live", "foxglove_bridge", "-p", f"port:={port}", *ros_args)
    deadline = time.monotonic() + WAIT_S
    while "Foxglove WebSocket server on" not in bridge.output:
        bridge.check_alive()
        assert time.monotonic() < deadline, f"the bridge did not start:\n{bridge.output}"
        time.sleep(0.1)
    return bridge, f"ws://127.0.0.1:{port}"


@pytest.fixture(scope="module")
def twin(ros_domain_id: int) -> Any:
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env.pop("ROS_STATIC_PEERS", None)
    procs = Processes(env)
    bridge, url = start_bridge(procs, "-p", "discovery_period_s:=0.2")
    sim = procs.start("hp_ros", "simulator", "-r", "__ns:=/twin", "-p", f"duration_s:={DURATION_S}",
                      "-p", f"warmup_s:={WARMUP_S}", "-p", "diagnostics_period_s:=0.25")
    road = procs.start("hp_ros", "road", "-r", "__ns:=/twin", "-p", f"duration_s:={DURATION_S}", "-p", "loop:=true",
                       "-p", "wait_for_subscribers:=1")
    try:
        yield {"url": url, "procs": procs, "nodes": (bridge, sim, road), "bridge": bridge}
    finally:
        procs.close()


def plain(value: Any) -> Any:
    """An rclpy message as the JSON the JS client prints (nested dicts, lists, numbers)."""
    if hasattr(value, "get_fields_and_field_types"):
        return {name: plain(getattr(value, name)) for name in value.get_fields_and_field_types()}
    if isinstance(value, (list, tuple, array.array)) or type(value).__name__ == "ndarray":
        return [plain(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    return value


class Client:
    """ws_client.mjs running in the background; its report goes to a file (a pipe would fill)."""

    def __init__(self, url: str, out_dir: Any, *options: str) -> None:
        self.out = open(out_dir / f"client-{time.monotonic_ns()}.json", "w+")  # noqa: SIM115 (closed in report())
        self.err = open(f"{self.out.name}.stderr", "w+")  # noqa: SIM115
        self.process = subprocess.Popen(bridge_client_command(url, *options), cwd=JS_DIR, stdout=self.out,
                                        stderr=self.err, text=True)

    def done(self) -> bool:
        return self.process.poll() is not None

    def report(self, timeout_s: float = 120.0) -> dict[str, Any]:
        try:
            self.process.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        self.out.seek(0)
        self.err.seek(0)
        try:
            return parse_client_report(self.process.returncode, self.out.read(), self.err.read())
        finally:
            self.out.close()
            self.err.close()


def run_episode(ros: Any, node: Any, nodes: Any) -> None:
    """One short episode (its telemetry goes out on episode/ride_state and episode/road)."""
    from rclpy.action import ActionClient

    from hp_msgs.action import RunEpisode

    client: Any = ActionClient(node, RunEpisode, "/twin/run_episode")
    alive = all_alive(*nodes)
    ros.spin_until(lambda: alive() and client.server_is_ready(), WAIT_S, "the run_episode action")
    goal = RunEpisode.Goal()
    s = goal.settings
    s.duration_s, s.warmup_s, s.step_s, s.speed_m_s, s.road_class, s.road_seed = 1.0, 0.2, 1.0e-3, 20.0, "C", 0
    s.publish_telemetry = True
    handle = send_goal(ros, client, goal, "run_episode")
    assert handle.accepted
    ros.wait_future(handle.get_result_async(), WAIT_S, "the episode result")


def test_every_twin_topic_reaches_a_foxglove_client_with_the_values_rclpy_sees(ros: Any, twin: Any, tmp_path: Any) -> None:
    """Two clients: one reads the streams (kHz), one the state topics (latched, diagnostics).
    A client that falls behind loses its oldest queued messages by design (the slow-client
    test); a latched message sent once must not be among them, so the state topics have a
    client the streams do not flood."""
    from hp_msgs.msg import RideState
    from hp_ros.qos import stream_qos

    node = ros.node("bridge_test")
    states: list[Any] = []
    received: set[tuple[int, int]] = set()

    def on_state(m: Any) -> None:
        states.append(m)
        received.add((m.header.stamp.sec, m.header.stamp.nanosec))

    node.create_subscription(RideState, "/twin/ride_state", on_state, stream_qos())
    alive = all_alive(*twin["nodes"])
    # the clients start once the rclpy subscriber receives, so the ride states dumped are ones that one saw too
    ros.spin_until(lambda: alive() and len(states) > 500, WAIT_S, "ride states at the rclpy subscriber")
    common = ("--require", *TWIN_TOPICS, "--min-messages", "1", "--timeout-s", "150", "--max-dump", "3000")
    streams = Client(twin["url"], tmp_path, *common, "--topics", f"^(?!{STATE_TOPICS}$)", "--dump", "/twin/ride_state",
                     "--count-s", "3")  # 3 s more of ride states to compare
    state = Client(twin["url"], tmp_path, *common, "--topics", f"^{STATE_TOPICS}$")
    try:
        # the episode runs once the bridge reads its topics (a client asked for them)
        ros.spin_until(lambda: alive() and all(node.count_subscribers(f"/twin/episode/{t}") for t in ("ride_state", "road")),
                       WAIT_S, "the bridge to subscribe to the episode topics")
        run_episode(ros, node, twin["nodes"])
        ros.spin_until(lambda: streams.done() and state.done(), 160.0, "the Foxglove clients to see every topic")
    finally:
        reports = [streams.report(timeout_s=5.0), state.report(timeout_s=5.0)]
    report = {"channels": reports[0]["channels"], "topics": {**reports[0]["topics"], **reports[1]["topics"]}}
    missing = sorted(set(TWIN_TOPICS) - {c["topic"] for c in report["channels"]})
    silent = sorted(t for t, v in report["topics"].items() if not v["count"])
    assert not any(r["timed_out"] for r in reports), (
        f"not advertised: {missing}; advertised, no message: {silent}; unadvertised: "
        f"{[r['unadvertised'] for r in reports]}; bridge:\n{twin['bridge'].output[-3000:]}")
    assert {c["topic"] for c in reports[1]["channels"]} == {c["topic"] for c in report["channels"]}
    channels = {c["topic"]: c for c in report["channels"]}
    assert set(TWIN_TOPICS) <= set(channels)
    assert not {"/rosout", "/parameter_events"} & set(channels)  # left out by default
    for topic, ch in channels.items():
        assert (ch["encoding"], ch["schemaEncoding"]) == ("cdr", "ros2msg"), topic
        t = report["topics"][topic]
        assert t["count"] >= 1 and t["decoded_ok"] == t["count"] and t["first_error"] is None, (topic, t)
    assert channels["/twin/ride_state"]["schemaName"] == "hp_msgs/msg/RideState"
    assert channels["/twin/imu"]["schemaName"] == "sensor_msgs/msg/Imu"
    # the same ride states, field for field, as the rclpy subscriber saw (matched by stamp)
    dumped = [d["message"] for d in report["topics"]["/twin/ride_state"]["dump"]]
    stamps = {(m["header"]["stamp"]["sec"], m["header"]["stamp"]["nanosec"]) for m in dumped}
    # on a busy machine the rclpy subscriber works through a backlog: let it reach what the client got
    ros.spin_until(lambda: stamps <= received, WAIT_S, "the rclpy subscriber to receive the ride states the client dumped")
    seen = {(m.header.stamp.sec, m.header.stamp.nanosec): plain(m) for m in states}
    matched = [m for m in dumped if (m["header"]["stamp"]["sec"], m["header"]["stamp"]["nanosec"]) in seen]
    assert len(matched) >= 200, (len(dumped), len(matched))
    for m in matched:
        assert m == seen[(m["header"]["stamp"]["sec"], m["header"]["stamp"]["nanosec"])]
    # a ride state is not all zeros: the road moves the body
    assert any(abs(v) > 1e-4 for m in matched for v in m["deflection_m"])


def test_a_client_that_comes_later_still_gets_the_latched_messages(ros: Any, twin: Any, tmp_path: Any) -> None:
    """The heartbeat is published once, latched. A second client subscribing while the bridge
    already reads the topic for a first one gets it too (the bridge subscribes anew, so the
    publisher sends its history again: the first client sees it a second time)."""
    node = ros.node("latched_test")
    readers = partial(node.count_subscribers, "/twin/heartbeat")
    # the simulator's own subscription only: the bridge reads it for no earlier client
    ros.spin_until(lambda: readers() == 1, WAIT_S, "the bridge to drop its earlier clients' subscriptions")
    first = Client(twin["url"], tmp_path, "--require", "/twin/heartbeat", "--topics", "^/twin/heartbeat$",
                   "--timeout-s", "60", "--count-s", "20")
    try:
        ros.spin_until(lambda: readers() >= 2 and not first.done(), WAIT_S,
                       "the bridge to subscribe to /twin/heartbeat for the first client")
        second = watch_bridge(twin["url"], "--require", "/twin/heartbeat", "--topics", "^/twin/heartbeat$",
                              "--timeout-s", "30", "--dump", "/twin/heartbeat")
        assert not first.done(), "the first client left before the second came"
    finally:
        report = first.report(timeout_s=30.0)
    assert not second["timed_out"], f"the late client got no heartbeat; bridge:\n{twin['bridge'].output[-2000:]}"
    beat = second["topics"]["/twin/heartbeat"]["dump"][0]["message"]
    assert beat["frame_id"].startswith("/twin/simulator pid "), beat
    assert not report["timed_out"] and report["topics"]["/twin/heartbeat"]["count"] == 2, report["topics"]


def test_allow_and_deny_lists_and_sim_time(ros: Any, twin: Any) -> None:
    bridge, url = start_bridge(twin["procs"], "-p", "allow_topics:=^/twin/|^/clock$", "-p", "deny_topics:=imu$|^/twin/episode/",
                               "-p", "use_sim_time:=true")
    expected = ("/twin/ride_state", "/twin/road", "/twin/run_metrics", "/twin/heartbeat", "/clock")
    report = watch_bridge(url, "--require", *expected, "--topics", "^/clock$",
                          "--min-messages", "200", "--timeout-s", "60", "--dump", "/clock")
    bridge.stop()
    topics = {c["topic"] for c in report["channels"]}
    assert not report["timed_out"] and set(expected) <= topics
    assert not any(t.endswith("imu") or t.startswith("/twin/episode/") or not (t.startswith("/twin/") or t == "/clock")
                   for t in topics), topics
    assert "time" in report["server"]["capabilities"]
    # /clock broadcast as the server time, every 10 ms of sim time at most (time_period_s)
    time_info = report["time"]
    assert time_info["count"] >= 10
    assert time_info["count"] <= (time_info["last_ns"] - time_info["first_ns"]) / 10e6 + 2
    last_clock = report["topics"]["/clock"]["dump"][-1]["message"]["clock"]
    last_clock_ns = last_clock["sec"] * 1_000_000_000 + last_clock["nanosec"]
    assert abs(time_info["last_ns"] - last_clock_ns) <= 0.2e9, (time_info, last_clock)


def test_a_topic_that_appears_later_is_advertised_and_one_that_goes_is_unadvertised(ros: Any, twin: Any, tmp_path: Any) -> None:
    from rclpy.duration import Duration
    from std_msgs.msg import String

    client = Client(twin["url"], tmp_path, "--require", "/late/news", "--require-gone", "/late/news", "--timeout-s", "60",
                          "--topics", "^/late/", "--dump", "/late/news")
    node = ros.node("late_publisher")
    try:
        time.sleep(1.0)  # the client is connected and has seen the first advertisements
        pub = node.create_publisher(String, "/late/news", 10)
        sent, matched_at = 0, -1

        def got_it() -> bool:  # the bridge subscribes once the client asks: 20 more after that
            nonlocal sent, matched_at
            pub.publish(String(data=f"news {sent}"))
            sent += 1
            if matched_at < 0 and pub.get_subscription_count() >= 1:
                matched_at = sent
            return "advertising /late/news" in twin["bridge"].output and matched_at >= 0 and sent > matched_at + 20

        ros.spin_until(got_it, WAIT_S, "the late topic to be forwarded")
        assert pub.wait_for_all_acked(Duration(seconds=10)), "the bridge did not take the late topic's messages"
        node.destroy_publisher(pub)
        ros.spin_until(client.done, WAIT_S, "the late topic to be unadvertised")
    finally:
        report = client.report(timeout_s=5.0)
    assert not report["timed_out"], report
    assert "/late/news" in report["unadvertised"]
    dump = report["topics"]["/late/news"]["dump"]
    assert dump and all(d["message"]["data"].startswith("news ") for d in dump)


def test_bad_parameters_are_refused_at_start(twin: Any) -> None:
    bad = twin["procs"].start("hp_live", "foxglove_bridge", "-p", "deny_topics:=(imu", "-p", "port:=0")
    assert bad.process.wait(timeout=WAIT_S) == 2, bad.output
    assert "deny_topics = '(imu': not a regular expression" in bad.output
    busy = twin["url"].rsplit(":", 1)[1]
    clash = twin["procs"].start("hp_live", "foxglove_bridge", "-p", f"port:={busy}", "-r", "__node:=second_bridge")
    clash.process.wait(timeout=WAIT_S)
    assert clash.process.returncode == 2, clash.output
    assert f"port = {busy}" in clash.output and "cannot listen" in clash.output
