"""The Foxglove WebSocket bridge (hp_live foxglove_bridge) on the live twin, watched by an
independent client of the protocol (@foxglove/ws-protocol under Node, tests/js/ws_client.mjs,
a process) that decodes every message with Foxglove's own @foxglove/rosmsg2-serialization.

The twin runs in this process (the harness: two bridges, simulator and road on the test
clock; the test publishes the test clock on /clock, as a simulator process does, so that the
bridges broadcast it as the server time). The bridges' logic without a socket is
tests/harness/test_bridge_node.py; what a client that reads nothing does to the twin is
measured by tests/benchmarks/bench_bridge.py.
"""

from __future__ import annotations

import array
import math
import subprocess
import time
from pathlib import Path
from typing import Any

import pytest
from foxglove_support import JS_DIR, bridge_client_command, parse_client_report

pytestmark = [pytest.mark.ros, pytest.mark.timeout(120)]

#: The twin's topics the bridge must advertise and forward (the episode ones carry data only during an episode).
TWIN_TOPICS = ("/twin/ride_state", "/twin/imu", "/twin/road", "/clock", "/twin/run_metrics", "/diagnostics",
               "/twin/heartbeat", "/twin/episode/ride_state", "/twin/episode/road")
#: The state topics among them (a regular expression): latched, or slow.
STATE_TOPICS = "(/diagnostics|/twin/heartbeat|/twin/run_metrics)"
#: The topics the fenced bridge (allow and deny lists) must advertise.
FENCED = ("/twin/ride_state", "/twin/road", "/twin/run_metrics", "/twin/heartbeat", "/clock")
STEP_S = 0.01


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

    def __init__(self, url: str, out_dir: Path, name: str, *options: str) -> None:
        self.out = open(out_dir / f"{name}.json", "w+")  # noqa: SIM115 (closed in report())
        self.err = open(out_dir / f"{name}.stderr", "w+")  # noqa: SIM115
        self.process = subprocess.Popen(bridge_client_command(url, *options), cwd=JS_DIR, stdout=self.out,
                                        stderr=self.err, text=True)

    def done(self) -> bool:
        return self.process.poll() is not None

    def report(self, timeout_s: float = 10.0) -> dict[str, Any]:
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


@pytest.mark.slow(seconds=6)
def test_every_twin_topic_reaches_a_foxglove_client_with_the_values_rclpy_sees(twin: Any, tmp_path: Path) -> None:
    """Three clients: one reads the streams (kHz), one the state topics (latched, diagnostics):
    a client that falls behind loses its oldest queued messages by design, and a latched
    message sent once must not be among them; the third reads /clock from a bridge with allow
    and deny lists (and gets the time broadcasts)."""
    from rclpy.action import ActionClient
    from rclpy.time import Time
    from rosgraph_msgs.msg import Clock

    from hp_live.bridge_node import BridgeNode
    from hp_msgs.action import RunEpisode
    from hp_msgs.msg import RideState
    from hp_ros.nodes.road_node import RoadNode
    from hp_ros.nodes.simulator_node import SimulatorNode
    from hp_ros.qos import stream_qos

    wall = time.monotonic()
    bridge = twin.add(BridgeNode, port=0, discovery_period_s=0.2)  # first: every twin topic is found at run time
    fenced = twin.add(BridgeNode, name="fenced_bridge", port=0, discovery_period_s=0.2, allow_topics="^/twin/|^/clock$",
                      deny_topics="imu$|^/twin/episode/")
    twin.add(SimulatorNode, namespace="/twin", duration_s=2.0, warmup_s=0.5, diagnostics_period_s=0.25)
    node = twin.node("bridge_test")
    states: dict[tuple[int, int], Any] = {}
    node.create_subscription(RideState, "/twin/ride_state",
                             lambda m: states.__setitem__((m.header.stamp.sec, m.header.stamp.nanosec), plain(m)), stream_qos())
    clock = node.create_publisher(Clock, "/clock", stream_qos())
    # the road starts once the simulator and the bridge read it: the bridge reads it once a client asks
    twin.add(RoadNode, namespace="/twin", duration_s=2.0, wait_for_nodes="simulator,/foxglove_bridge")

    def until(predicate: Any, sim_s: float, what: str) -> None:
        """Step the test clock until ``predicate()``, publishing each reading on /clock (then
        settling, so every node has taken it before the clock moves on)."""
        end = twin.now_s + sim_s
        while not predicate():
            if twin.now_s >= end:
                pytest.fail(f"not within {sim_s:g} s of sim time: {what}")
            twin.step(STEP_S)
            clock.publish(Clock(clock=Time(nanoseconds=int(round(twin.now_s * 1e9))).to_msg()))
            twin.settle()

    common = ("--require", *TWIN_TOPICS, "--timeout-s", "60")
    streams = Client(bridge.url, tmp_path, "streams", *common, "--min-messages", "200", "--topics",
                     f"^(?!{STATE_TOPICS}$)", "--dump", "/twin/ride_state", "--max-dump", "500")
    state = Client(bridge.url, tmp_path, "state", *common, "--topics", f"^{STATE_TOPICS}$")
    fence = Client(fenced.url, tmp_path, "fenced", "--require", *FENCED, "--topics", "^/clock$", "--min-messages", "200",
                   "--timeout-s", "60", "--dump", "/clock")
    clients = (streams, state, fence)
    try:
        # one short episode (its telemetry goes out on episode/ride_state and episode/road) once the bridge reads
        # those topics (the client asked for them)
        episode: Any = ActionClient(node, RunEpisode, "/twin/run_episode")
        until(lambda: episode.server_is_ready() and all(
            "foxglove_bridge" in {i.node_name for i in node.get_subscriptions_info_by_topic(f"/twin/episode/{t}")}
            for t in ("ride_state", "road")), 60.0, "the bridge to read the episode topics")
        goal = RunEpisode.Goal()
        s = goal.settings
        s.duration_s, s.warmup_s, s.step_s, s.speed_m_s, s.road_class, s.road_seed = 1.0, 0.2, 1.0e-3, 20.0, "C", 0
        s.publish_telemetry = True
        sent = episode.send_goal_async(goal)
        until(sent.done, 10.0, "the episode accepted")
        assert sent.result().accepted
        result = sent.result().get_result_async()
        until(result.done, 30.0, "the episode's result")
        until(lambda: all(c.done() for c in clients), 60.0, "the Foxglove clients to see every topic")
    finally:
        reports = [c.report() for c in clients]
    print(f"\nsim {twin.now_s - 100.0:.1f} s in {time.monotonic() - wall:.1f} s of wall time; {len(states)} ride states")
    report = {"channels": reports[0]["channels"], "topics": {**reports[0]["topics"], **reports[1]["topics"]}}
    missing = sorted(set(TWIN_TOPICS) - {c["topic"] for c in report["channels"]})
    silent = sorted(t for t, v in report["topics"].items() if not v["count"])
    assert not any(r["timed_out"] for r in reports), (
        f"not advertised: {missing}; advertised, no message: {silent}; unadvertised: {[r['unadvertised'] for r in reports]}")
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
    assert "time" in reports[0]["server"]["capabilities"]  # (every node of the harness runs on sim time)
    # the same ride states, field for field, as the rclpy subscriber saw (matched by stamp)
    dumped = [d["message"] for d in report["topics"]["/twin/ride_state"]["dump"]]
    assert len(dumped) >= 200
    for m in dumped:
        assert m == states[(m["header"]["stamp"]["sec"], m["header"]["stamp"]["nanosec"])]
    assert any(abs(v) > 1e-4 for m in dumped for v in m["deflection_m"])  # not all zeros: the road moves the body
    # the fenced bridge: what the lists allow, nothing they deny; /clock broadcast as the server time, every
    # 10 ms of sim time at most (time_period_s)
    fenced_report = reports[2]
    topics = {c["topic"] for c in fenced_report["channels"]}
    assert set(FENCED) <= topics
    assert not any(t.endswith("imu") or t.startswith("/twin/episode/") or not (t.startswith("/twin/") or t == "/clock")
                   for t in topics), topics
    assert "time" in fenced_report["server"]["capabilities"]
    time_info = fenced_report["time"]
    assert time_info["count"] >= 10
    assert time_info["count"] <= (time_info["last_ns"] - time_info["first_ns"]) / 10e6 + 2
    last_clock = fenced_report["topics"]["/clock"]["dump"][-1]["message"]["clock"]
    assert abs(time_info["last_ns"] - (last_clock["sec"] * 1_000_000_000 + last_clock["nanosec"])) <= 0.2e9
