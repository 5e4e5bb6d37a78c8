"""The ros2cli stand-ins (``hp-twin topic|service|param|node``, console script ``hp-ros2``)
against live nodes: a simulator and a road node in /twin (2 s road, looping); a message type
that is not the topic's is refused, a signal ends a command quietly."""

from __future__ import annotations

import os
import queue
import re
import signal
import subprocess
import threading
import time
from typing import Any

import pytest
import yaml
from nodes_support import WAIT_S, Processes, all_alive, call, executable, wait_service

pytestmark = [pytest.mark.ros, pytest.mark.timeout(400)]

DURATION_S = 2.0


@pytest.fixture(scope="module")
def twin(ros_domain_id: int) -> Any:
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env.pop("ROS_STATIC_PEERS", None)
    procs = Processes(env)
    sim = procs.start("hp_ros", "simulator", "-r", "__ns:=/twin", "-p", f"duration_s:={DURATION_S}", "-p", "warmup_s:=0.5")
    # a quarter of real time: the simulator (and this test's subscriber) keep up on a loaded 2-core machine, so
    # its services answer at once
    road = procs.start("hp_ros", "road", "-r", "__ns:=/twin", "-p", f"duration_s:={DURATION_S}", "-p", "loop:=true",
                       "-p", "rate_factor:=0.25")
    try:
        yield {"env": env, "nodes": (sim, road)}
    finally:
        procs.close()


def hp_ros2(twin: Any, *args: str, timeout_s: float = 90.0) -> subprocess.CompletedProcess[str]:
    """hp-ros2 ARGS, with a discovery time long enough for a loaded 2-core machine."""
    return subprocess.run([executable("hp_live", "hp-ros2"), "--spin-time", "4", *args], env=twin["env"], capture_output=True, text=True,
                          timeout=timeout_s)


def plain(value: Any) -> Any:
    """An rclpy message as nested dicts and lists (the test's own conversion)."""
    if hasattr(value, "get_fields_and_field_types"):
        return {name: plain(getattr(value, name)) for name in value.get_fields_and_field_types()}
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, (list, tuple)) or type(value).__name__ == "array":
        return [plain(v) for v in value]
    return value


def test_topic_echo_prints_the_ride_states_rclpy_sees(ros: Any, twin: Any) -> None:
    from hp_msgs.msg import RideState
    from hp_ros.qos import stream_qos

    node = ros.node("echo_test")
    states: list[Any] = []
    node.create_subscription(RideState, "/twin/ride_state", states.append, stream_qos())
    alive = all_alive(*twin["nodes"])
    ros.spin_until(lambda: alive() and len(states) > 10, WAIT_S, "ride states")
    proc = subprocess.Popen([executable("hp_live", "hp-ros2"), "topic", "echo", "/twin/ride_state", "--times", "5"],
                            env=twin["env"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    ros.spin_until(lambda: proc.poll() is not None, 90.0, "hp-ros2 topic echo to print 5 messages")
    out, err = proc.communicate()
    assert proc.returncode == 0, err
    documents = out.split("---\n")
    assert documents[-1] == "" and len(documents) == 6, out[:2000]  # each message followed by a --- line
    seen = {(m.header.stamp.sec, m.header.stamp.nanosec): plain(m) for m in states}
    for text in documents[:-1]:
        printed = yaml.safe_load(text)
        assert list(printed) == list(RideState.get_fields_and_field_types())  # declared order, as ros2cli prints
        key = (printed["header"]["stamp"]["sec"], printed["header"]["stamp"]["nanosec"])
        ros.spin_until(lambda key=key: key in seen or any((m.header.stamp.sec, m.header.stamp.nanosec) == key
                                                          for m in states[-2000:]), 10.0, "the same ride state at rclpy")
        seen.update({(m.header.stamp.sec, m.header.stamp.nanosec): plain(m) for m in states[-2000:]})
        assert printed == seen[key]
    assert "deflection_m:\n- " in documents[0]  # arrays as block lists, like ros2 topic echo


def test_topic_list_info_hz_and_node_and_service_list(ros: Any, twin: Any) -> None:
    from hp_msgs.msg import RideState
    from hp_ros.qos import stream_qos

    listing = hp_ros2(twin, "topic", "list", "-t")
    assert listing.returncode == 0, listing.stderr
    assert "/twin/ride_state [hp_msgs/msg/RideState]" in listing.stdout.splitlines()
    info = hp_ros2(twin, "topic", "info", "/twin/ride_state")
    assert info.stdout.splitlines()[:2] == ["Type: hp_msgs/msg/RideState", "Publisher count: 1"], info.stdout
    nodes = hp_ros2(twin, "node", "list").stdout.splitlines()
    assert {"/twin/simulator", "/twin/road"} <= set(nodes) and not any(n.startswith("/hp_ros2") for n in nodes)
    services = hp_ros2(twin, "service", "list", "-t").stdout.splitlines()
    assert "/twin/set_suspension_params [hp_msgs/srv/SetSuspensionParams]" in services
    assert hp_ros2(twin, "topic", "info", "/no/such/topic").returncode == 1
    # hz: against the rate at which the simulator published while hz ran (the messages' source
    # timestamps, as this test's own subscriber receives them: on a busy machine it may work
    # through a backlog, so its receipt times would not tell the topic's rate)
    node = ros.node("hz_test")
    stamps: list[int] = []
    node.create_subscription(RideState, "/twin/ride_state", lambda _d, info: stamps.append(info["source_timestamp"]),
                             stream_qos(), raw=True)
    ros.spin_until(lambda: len(stamps) > 10, WAIT_S, "ride states at the test's subscriber")
    start_ns = time.time_ns()
    proc = subprocess.Popen([executable("hp_live", "hp-ros2"), "topic", "hz", "/twin/ride_state", "--duration-s", "4"],
                            env=twin["env"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    ros.spin_until(lambda: proc.poll() is not None, 90.0, "hp-ros2 topic hz to finish")
    end_ns = time.time_ns()
    out, _ = proc.communicate()
    rates = [float(r) for r in re.findall(r"^average rate: ([0-9.]+)$", out, re.M)]
    assert rates and re.search(r"^\tmin: [0-9.]+s max: [0-9.]+s std dev: [0-9.]+s window: \d+$", out, re.M), out
    ros.spin_until(lambda: stamps[-1] >= end_ns, WAIT_S, "the test's subscriber to catch up")
    during = [t for t in stamps if start_ns <= t <= end_ns]
    published = (len(during) - 1) / ((during[-1] - during[0]) * 1e-9)
    assert 0.65 * published < rates[-1] < 1.35 * published, (rates, published)


def test_echo_of_another_type_than_the_topics_is_refused_in_one_line(twin: Any) -> None:
    out = hp_ros2(twin, "topic", "echo", "/twin/ride_state", "std_msgs/msg/String", "--once")
    assert out.returncode == 2 and out.stdout == "", out
    assert out.stderr == "hp-ros2: topic /twin/ride_state has type hp_msgs/msg/RideState, not std_msgs/msg/String\n", out.stderr


def test_sigterm_ends_topic_hz_quietly_with_143(twin: Any) -> None:
    proc = subprocess.Popen([executable("hp_live", "hp-ros2"), "topic", "hz", "/twin/ride_state"], env=twin["env"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines: queue.Queue[str] = queue.Queue()
    def read() -> None:
        for line in proc.stdout:  # type: ignore[union-attr]
            lines.put(line)

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        first = lines.get(timeout=90.0)  # hz is counting: its first report
        assert first.startswith(("average rate: ", "no new messages")), first
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=30.0) == 128 + signal.SIGTERM
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    reader.join(timeout=10.0)
    err = proc.stderr.read()  # type: ignore[union-attr]
    assert "Traceback" not in err and all(line.startswith("WARNING: topic [") for line in err.splitlines()), err


def test_service_call_sets_the_design(ros: Any, twin: Any) -> None:
    from hp_msgs.srv import GetSuspensionParams

    node = ros.node("service_test")
    get = node.create_client(GetSuspensionParams, "/twin/get_suspension_params")
    wait_service(ros, get, twin["nodes"], "get_suspension_params")
    values = "{params: {front: {charge_pressure_pa: 6.5e6, gas_volume_m3: 0.003, orifice_diameter_m: 0.0035}, " \
             "rear: {charge_pressure_pa: 6.0e6, gas_volume_m3: 0.0026, orifice_diameter_m: 0.004}}}"
    out = hp_ros2(twin, "service", "call", "/twin/set_suspension_params", "hp_msgs/srv/SetSuspensionParams", values)
    assert out.returncode == 0, out.stderr
    assert "requester: making request: hp_msgs.srv.SetSuspensionParams_Request(params=" in out.stdout
    assert "response:\nhp_msgs.srv.SetSuspensionParams_Response(success=True" in out.stdout, out.stdout
    design = call(ros, get, GetSuspensionParams.Request(), "get_suspension_params").params
    assert (design.fl.charge_pressure_pa, design.rr.charge_pressure_pa) == (6.5e6, 6.0e6)
    assert (design.fr.gas_volume_m3, design.rl.orifice_diameter_m) == (0.003, 0.004)
    bad = hp_ros2(twin, "service", "call", "/twin/set_suspension_params", "hp_msgs/srv/SetSuspensionParams",
                  "{params: {middle: {}}}")
    assert bad.returncode == 2 and "params.middle: no such field" in bad.stderr, bad.stderr


def test_param_get_set_and_a_refused_value_prints_the_nodes_reason(twin: Any) -> None:
    listing = hp_ros2(twin, "param", "list", "/twin/simulator")
    names = listing.stdout.splitlines()
    assert "  duration_s" in names, listing.stderr
    assert "  fl.charge_pressure_pa" in names and names == sorted(names)
    assert hp_ros2(twin, "param", "get", "/twin/simulator", "duration_s").stdout.strip() == "Double value is: 2.0"
    bad = hp_ros2(twin, "param", "set", "/twin/simulator", "duration_s", "-5.0")
    assert bad.returncode == 1
    # the range in the descriptor: rclpy's reason; a value in range that the node refuses: the node's own reason
    assert bad.stdout.strip() == "Setting parameter failed: Parameter duration_s out of range Min: 0.0, Max: 100000.0, " \
        "value: -5.0", bad.stdout
    clash = hp_ros2(twin, "param", "set", "/twin/simulator", "duration_s", "0.0015")
    assert clash.returncode == 1
    assert clash.stdout.startswith("Setting parameter failed: duration_s = 0.0015 clashes with the other parameters: "
                                   "warmup_s = 0.5"), clash.stdout
    road_class = hp_ros2(twin, "param", "set", "/twin/simulator", "road_class", "Z")
    assert road_class.returncode == 1 and "road_class = 'Z'" in road_class.stdout, road_class.stdout
    assert hp_ros2(twin, "param", "get", "/twin/simulator", "duration_s").stdout.strip() == "Double value is: 2.0"
    good = hp_ros2(twin, "param", "set", "/twin/simulator", "publish_decimation", "2")
    assert good.stdout.strip() == "Set parameter successful", good.stdout + good.stderr
    assert hp_ros2(twin, "param", "get", "/twin/simulator", "publish_decimation").stdout.strip() == "Integer value is: 2"
    assert hp_ros2(twin, "param", "set", "/twin/simulator", "publish_decimation", "1").returncode == 0
    assert hp_ros2(twin, "param", "get", "/no/node", "x").stderr.strip() == "hp-ros2: Node not found: /no/node"
