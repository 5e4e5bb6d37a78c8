"""The ros2cli stand-ins (``hp-ros2``: :func:`hp_live.ros2cli.main`) in this process, against the
twin in the harness and on its clock: the command's graph node is a node of the harness, and
every wait of the command (discovery, replies, ``topic hz``'s receive times) is in sim time, so
the commands run in the time the twin takes, and ``topic hz`` measures the twin's rate.
The commands as processes (the graph across processes, signals) are
tests/process/test_live_cli.py.
"""

from __future__ import annotations

import re
import time
import types
from typing import Any

import pytest
import yaml
from twin_harness import live_twin, plain

pytestmark = pytest.mark.ros

DURATION_S = 2.0


@pytest.fixture
def cli(twin: Any, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> Any:
    """``cli(*argv)`` -> (exit code, stdout, stderr) of hp-ros2 ARGV run on the harness."""
    from hp_live import ros2cli

    class Stepper:
        """The command's executor: a wait of up to ``timeout_sec`` steps the twin that long."""

        def spin_once(self, timeout_sec: float = 0.05) -> None:
            twin.step(max(timeout_sec, 0.001))

        def spin_until_future_complete(self, future: Any, timeout_sec: float = 0.0) -> None:
            end = twin.now_s + timeout_sec
            while True:  # at least one step: the clock moves on every call
                twin.step(min(0.01, max(end - twin.now_s, 0.001)))
                if future.done() or twin.now_s >= end - 1e-9:
                    return

    class HarnessGraph(ros2cli.Graph):
        """ros2cli's graph node, made in the harness instead of a context of its own."""

        count = 0

        def __init__(self, spin_time_s: float, context: Any = None, node_name: str | None = None,
                     signals: Any = None) -> None:
            HarnessGraph.count += 1
            self.node = twin.node(f"hp_ros2_{HarnessGraph.count}")
            self.executor = Stepper()  # type: ignore[assignment]
            self.spin_time_s = spin_time_s
            self.signals = signals

        def close(self) -> None:  # the harness destroys its nodes
            pass

    monkeypatch.setattr(ros2cli, "Graph", HarnessGraph)
    monkeypatch.setattr(ros2cli, "time", types.SimpleNamespace(monotonic=lambda: twin.now_s, time=time.time))

    def run(*argv: str) -> tuple[int, str, str]:
        capsys.readouterr()
        code = ros2cli.main(["--spin-time", "0.5", *argv])
        out = capsys.readouterr()
        return code, out.out, out.err

    return run


def test_topic_commands_list_inform_echo_and_count_the_live_twin(twin: Any, cli: Any) -> None:
    from hp_msgs.msg import RideState
    from hp_ros.qos import stream_qos

    live_twin(twin, DURATION_S, publish_decimation=10)  # ride states at 25 Hz of sim time
    states: dict[tuple[int, int], list[Any]] = {}
    twin.node("cli_test").create_subscription(RideState, "/twin/ride_state", lambda m: states.setdefault(
        (m.header.stamp.sec, m.header.stamp.nanosec), []).append(m), stream_qos())
    twin.until(lambda: len(states) > 10, sim_s=5.0, what="ride states at the test's subscriber")

    code, out, _ = cli("topic", "list", "-t")
    assert code == 0 and "/twin/ride_state [hp_msgs/msg/RideState]" in out.splitlines()
    code, out, _ = cli("topic", "info", "/twin/ride_state")
    assert code == 0 and out.splitlines()[:3] == ["Type: hp_msgs/msg/RideState", "Publisher count: 1",
                                                  "Subscription count: 1"]
    code, out, _ = cli("topic", "info", "-v", "/twin/ride_state")
    assert "Node name: simulator\nNode namespace: /twin\n" in out and "  Reliability: RELIABLE\n" in out, out
    code, _, err = cli("topic", "info", "/no/such/topic")
    assert code == 1 and err == "hp-ros2: Unknown topic '/no/such/topic'\n"
    # echo: five ride states, each the very message rclpy received (by stamp), as ros2 topic echo prints it
    code, out, _ = cli("topic", "echo", "/twin/ride_state", "--times", "5")
    documents = out.split("---\n")
    assert code == 0 and documents[-1] == "" and len(documents) == 6, out[:2000]  # each message followed by ---
    for text in documents[:-1]:
        printed = yaml.safe_load(text)
        assert list(printed) == list(RideState.get_fields_and_field_types())  # declared order, as ros2cli prints
        same_stamp = states[(printed["header"]["stamp"]["sec"], printed["header"]["stamp"]["nanosec"])]
        assert printed in [plain(m) for m in same_stamp]  # (the looping road sends each stamp once a stream)
    assert "deflection_m:\n- " in documents[0]  # arrays as block lists, like ros2 topic echo
    code, out, _ = cli("topic", "echo", "/twin/ride_state", "--field", "header.stamp", "--once")
    assert code == 0 and set(yaml.safe_load(out.split("---\n")[0])) == {"sec", "nanosec"}
    code, out, err = cli("topic", "echo", "/twin/ride_state", "std_msgs/msg/String", "--once")
    assert (code, out) == (2, "") and err == ("hp-ros2: topic /twin/ride_state has type hp_msgs/msg/RideState, "
                                              "not std_msgs/msg/String\n")
    # hz, on the twin's clock: every second of it a report in ros2cli's form, at the rate the simulator publishes
    code, out, _ = cli("topic", "hz", "/twin/ride_state", "--duration-s", "3")
    rates = [float(r) for r in re.findall(r"^average rate: ([0-9.]+)$", out, re.M)]
    assert code == 0 and len(rates) == 2, out  # counted from 1 s after subscribing: reports at 2 s and 3 s
    assert re.search(r"^\tmin: [0-9.]+s max: [0-9.]+s std dev: [0-9.]+s window: \d+$", out, re.M), out
    assert abs(rates[-1] - 25.0) <= 1.0, rates  # 25 Hz, in steps of 10 ms of the test clock


def test_node_and_service_commands_list_and_call_the_live_twin(twin: Any, cli: Any) -> None:
    from hp_msgs.srv import GetSuspensionParams

    live_twin(twin, DURATION_S, publish_decimation=10)
    code, out, _ = cli("node", "list")
    nodes = out.splitlines()
    assert code == 0 and {"/twin/simulator", "/twin/road"} <= set(nodes)
    assert not any(n.startswith("/hp_ros2") for n in nodes)  # not the command's own
    code, out, _ = cli("service", "list", "-t")
    assert code == 0 and "/twin/set_suspension_params [hp_msgs/srv/SetSuspensionParams]" in out.splitlines()
    values = "{params: {front: {charge_pressure_pa: 6.5e6, gas_volume_m3: 0.003, orifice_diameter_m: 0.0035}, " \
             "rear: {charge_pressure_pa: 6.0e6, gas_volume_m3: 0.0026, orifice_diameter_m: 0.004}}}"
    code, out, err = cli("service", "call", "/twin/set_suspension_params", "hp_msgs/srv/SetSuspensionParams", values)
    assert code == 0, err
    assert "requester: making request: hp_msgs.srv.SetSuspensionParams_Request(params=" in out
    assert "response:\nhp_msgs.srv.SetSuspensionParams_Response(success=True" in out, out
    get = twin.node("service_test").create_client(GetSuspensionParams, "/twin/get_suspension_params")
    twin.until(get.service_is_ready, sim_s=5.0, what="get_suspension_params")
    design = twin.wait_future(get.call_async(GetSuspensionParams.Request()), 5.0, "get_suspension_params").params
    assert (design.fl.charge_pressure_pa, design.rr.charge_pressure_pa) == (6.5e6, 6.0e6)
    assert (design.fr.gas_volume_m3, design.rl.orifice_diameter_m) == (0.003, 0.004)
    code, _, err = cli("service", "call", "/twin/set_suspension_params", "hp_msgs/srv/SetSuspensionParams",
                       "{params: {middle: {}}}")
    assert code == 2 and "params.middle: no such field" in err, err


def test_param_get_set_and_a_refused_value_prints_the_nodes_reason(twin: Any, cli: Any) -> None:
    live_twin(twin, DURATION_S, publish_decimation=10)
    sim = "/twin/simulator"
    code, out, _ = cli("param", "list", sim)
    names = out.splitlines()
    assert code == 0 and "  duration_s" in names and "  fl.charge_pressure_pa" in names and names == sorted(names)
    assert cli("param", "get", sim, "duration_s")[1].strip() == "Double value is: 2.0"
    # the range in the descriptor: rclpy's reason; a value in range that the node refuses: the node's own reason
    code, out, _ = cli("param", "set", sim, "duration_s", "-5.0")
    assert code == 1 and out.strip() == ("Setting parameter failed: Parameter duration_s out of range Min: 0.0, "
                                         "Max: 100000.0, value: -5.0"), out
    code, out, _ = cli("param", "set", sim, "duration_s", "0.0015")
    assert code == 1 and out.startswith("Setting parameter failed: duration_s = 0.0015 clashes with the other "
                                        "parameters: warmup_s = 0.5"), out
    code, out, _ = cli("param", "set", sim, "road_class", "Z")
    assert code == 1 and "road_class = 'Z'" in out, out
    assert cli("param", "get", sim, "duration_s")[1].strip() == "Double value is: 2.0"
    assert cli("param", "set", sim, "publish_decimation", "2")[1].strip() == "Set parameter successful"
    assert cli("param", "get", sim, "publish_decimation")[1].strip() == "Integer value is: 2"
    assert cli("param", "get", sim, "no_such_parameter")[1].strip() == "Parameter not set."


def test_a_node_that_is_not_there_is_not_found(twin: Any, cli: Any) -> None:
    start = twin.now_s
    code, _, err = cli("param", "get", "/no/node", "x")
    assert code == 1 and err == "hp-ros2: Node not found: /no/node\n"
    assert twin.now_s - start >= 15.0  # after waiting 15 s for its parameter services


def test_a_sigterm_during_a_subscription_callback_lets_the_callback_finish_and_ends_with_143(
        twin: Any, cli: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    # the signal arrives inside the command's own subscription callback, which the executor runs:
    # the handler only notes it (an exception there would reach the executor, not main), the
    # callback runs to its end, and the command ends at the executor's next return
    import os
    import signal

    from hp_live import ros2cli

    finished: list[int] = []
    subscribe = ros2cli._subscribe

    def subscribe_and_signal(g: Any, topic: str, type_name: str, callback: Any, raw: bool = False) -> Any:
        def on_message(msg: Any) -> None:
            callback(msg)
            if len(finished) == 2:
                os.kill(os.getpid(), signal.SIGTERM)
                for _ in range(1000):  # bytecode after the kill: the handler runs in here
                    pass
            finished.append(len(finished))

        return subscribe(g, topic, type_name, on_message, raw)

    live_twin(twin, DURATION_S, publish_decimation=10)
    twin.until(lambda: twin.node("probe").count_publishers("/twin/ride_state") > 0, sim_s=5.0,
               what="the simulator's ride states")
    monkeypatch.setattr(ros2cli, "_subscribe", subscribe_and_signal)
    code, out, err = cli("topic", "echo", "/twin/ride_state", "--times", "100", "--timeout-s", "5")
    assert code == 128 + signal.SIGTERM and err == ""
    assert finished[:3] == [0, 1, 2]  # the third callback, the one the signal came in, ran to its end
    assert 2 <= out.count("---\n") <= len(finished) < 100
