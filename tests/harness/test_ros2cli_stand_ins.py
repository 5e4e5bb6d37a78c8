"""``hp-twin topic pub | bw | find``, ``service type``, ``node info``, ``param dump | load`` against a
twin in this process (road and simulator in /twin, on the test clock), with ros2cli's syntax
and output shape: the command runs on the harness's context in a thread while the test clock
moves on."""

from __future__ import annotations

import re
import threading
from pathlib import Path
from typing import Any

import pytest
import yaml

pytestmark = pytest.mark.ros


@pytest.fixture
def running(twin: Any) -> Any:
    from hp_ros.nodes.road_node import RoadNode
    from hp_ros.nodes.simulator_node import SimulatorNode

    twin.add(SimulatorNode, namespace="/twin", parameter_services=True, duration_s=5.0, warmup_s=0.5,
             publish_decimation=10)
    twin.add(RoadNode, namespace="/twin", duration_s=5.0, loop=True, wait_for_nodes="simulator")
    twin.run_for(0.5)
    return twin


def cli(twin: Any, capfd: Any, *argv: str, step_s: float = 0.01) -> tuple[int, str, str]:
    """Run ``hp-ros2 ARGV`` on the harness's context; (exit code, stdout, stderr)."""
    from hp_live.ros2cli import main

    capfd.readouterr()
    result: dict[str, int] = {}
    thread = threading.Thread(target=lambda: result.setdefault("code", main(["--spin-time", "0.5", *argv],
                                                                            context=twin.context)))
    thread.start()
    while thread.is_alive():
        twin.step(step_s)
    out = capfd.readouterr()
    return result["code"], out.out, out.err


def test_node_info_service_type_and_topic_find(running: Any, capfd: Any) -> None:
    code, out, _ = cli(running, capfd, "node", "info", "/twin/simulator")
    assert code == 0
    lines = out.splitlines()
    assert lines[:2] == ["/twin/simulator", "  Subscribers:"]
    assert "    /twin/road: hp_msgs/msg/RoadExcitation" in lines
    titles = [line.strip() for line in lines if re.fullmatch(r"  \w[\w ]*:", line)]
    assert titles == ["Subscribers:", "Publishers:", "Service Servers:", "Service Clients:", "Action Servers:",
                      "Action Clients:"]
    assert "    /twin/ride_state: hp_msgs/msg/RideState" in lines
    assert "    /twin/set_suspension_params: hp_msgs/srv/SetSuspensionParams" in lines
    assert lines[-2:] == ["  Action Clients:", ""]  # an empty section is an empty line, as ros2cli prints it
    worker = running.twin_nodes[0].worker.get_fully_qualified_name()  # the simulator's batches and episodes
    code, out, _ = cli(running, capfd, "node", "info", worker)
    lines = out.splitlines()
    assert "    /twin/evaluate_batch: hp_msgs/srv/EvaluateBatch" in lines
    assert lines[lines.index("  Action Servers:") + 1] == "    /twin/run_episode: hp_msgs/action/RunEpisode"
    assert not any("/_action/" in line for line in lines)  # hidden
    code, _, err = cli(running, capfd, "node", "info", "/twin/nobody")
    assert code == 1 and "Unable to find node '/twin/nobody'" in err

    assert cli(running, capfd, "service", "type", "/twin/evaluate_batch")[:2] == (0, "hp_msgs/srv/EvaluateBatch\n")
    assert cli(running, capfd, "service", "type", "/twin/nothing")[:2] == (1, "")

    code, out, _ = cli(running, capfd, "topic", "find", "hp_msgs/msg/RideState")
    assert code == 0 and set(out.split()) == {"/twin/ride_state", "/twin/episode/ride_state"}
    assert cli(running, capfd, "topic", "find", "hp_msgs/msg/RideState", "-c")[1] == "2\n"


def test_param_dump_and_load(running: Any, capfd: Any, tmp_path: Path) -> None:
    code, out, _ = cli(running, capfd, "param", "dump", "/twin/simulator")
    assert code == 0
    dumped = yaml.safe_load(out)
    params = dumped["/twin/simulator"]["ros__parameters"]
    assert params["duration_s"] == 5.0 and params["fl"]["charge_pressure_pa"] == 5.0e6
    assert params["use_sim_time"] is True
    (tmp_path / "dump.yaml").write_text(out)

    (tmp_path / "p.yaml").write_text(yaml.safe_dump({"/twin/simulator": {"ros__parameters": {
        "duration_s": 6.0, "fl": {"charge_pressure_pa": 6.0e6}, "heartbeat_lease_s": 3.0}}}))
    code, out, err = cli(running, capfd, "param", "load", "/twin/simulator", str(tmp_path / "p.yaml"))
    assert code == 1  # one refused
    assert "Set parameter duration_s successful" in out and "Set parameter fl.charge_pressure_pa successful" in out
    assert re.search(r"Set parameter heartbeat_lease_s failed: .*read-only", err), err
    params = yaml.safe_load(cli(running, capfd, "param", "dump", "/twin/simulator")[1])["/twin/simulator"]
    assert params["ros__parameters"]["duration_s"] == 6.0
    assert cli(running, capfd, "param", "load", "/twin/simulator", str(tmp_path / "dump.yaml"))[0] == 1  # read-only ones


def test_topic_pub_and_bw(running: Any, capfd: Any) -> None:
    from std_msgs.msg import String

    got: list[Any] = running.collect(String, "/twin/said", 10)
    code, out, _ = cli(running, capfd, "topic", "pub", "/twin/said", "std_msgs/msg/String", "{data: hi}", "-t", "3",
                       "-r", "20")
    assert code == 0 and [m.data for m in got] == ["hi", "hi", "hi"]
    lines = [line for line in out.splitlines() if line]
    assert lines[0] == "Waiting for at least 1 matching subscription(s)..." or lines[0] == "publisher: beginning loop"
    assert lines[-3:] == [f"publishing #{k}: std_msgs.msg.String(data='hi')" for k in (1, 2, 3)]

    code, out, _ = cli(running, capfd, "topic", "bw", "/twin/road", "--duration-s", "2.5", step_s=0.005)
    assert code == 0
    assert out.startswith("Subscribed to [/twin/road]\n")
    assert re.search(r"\d+\.\d\d KB/s from \d+ messages\n\tMessage size mean: \d+\.\d\d KB min: \d+\.\d\d KB "
                     r"max: \d+\.\d\d KB", out), out
