"""The ros2cli stand-ins (``hp-twin topic|service|param|node``, console script ``hp-ros2``, each a
process as a user runs it) against a twin that runs in this process (the harness: simulator
and road in /twin on the test clock, stepped while the commands run); a signal ends a command
quietly. Every command's output and refusals, on the twin's clock, are tested in
tests/harness/test_ros2cli_commands.py; ``topic hz``'s figure against the published rate is measured
by tests/benchmarks/bench_nodes.py (``live``).
"""

from __future__ import annotations

import queue
import re
import signal
import subprocess
import threading
from typing import Any

import pytest
import yaml
from nodes_support import executable
from twin_harness import live_twin, plain

pytestmark = [pytest.mark.ros, pytest.mark.timeout(120)]

DURATION_S = 2.0


def hp_ros2(env: dict[str, str], *args: str, spin_time_s: float = 3.0) -> subprocess.Popen[str]:
    """hp-ros2 ARGS, started (a discovery time long enough for a loaded 2-core machine)."""
    return subprocess.Popen([executable("hp_live", "hp-ros2"), "--spin-time", f"{spin_time_s:g}", *args], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def run_all(twin: Any, commands: dict[str, subprocess.Popen[str]]) -> dict[str, tuple[int, str, str]]:
    """Step the twin until every command exited; (exit code, stdout, stderr) of each."""
    twin.until(lambda: all(p.poll() is not None for p in commands.values()), sim_s=300.0, what="the hp-ros2 commands",
               step_s=0.02)
    return {name: (p.returncode, *p.communicate()) for name, p in commands.items()}


@pytest.mark.slow(seconds=18)
def test_the_commands_echo_count_call_set_and_list_the_live_twin_and_sigterm_ends_them_quietly(
        twin: Any, ros_env: dict[str, str]) -> None:
    """Each verb as a process of its own (discovery of the graph across processes, the reply of
    a service and of the parameter services of a node in another process); SIGTERM ends a
    command that runs until stopped, quietly, with 143."""
    from hp_msgs.msg import RideState
    from hp_msgs.srv import GetSuspensionParams
    from hp_ros.qos import stream_qos

    live_twin(twin, DURATION_S, publish_decimation=10)  # ride states at 25 Hz of sim time
    states: dict[tuple[int, int], list[Any]] = {}
    node = twin.node("cli_test")
    node.create_subscription(RideState, "/twin/ride_state", lambda m: states.setdefault(
        (m.header.stamp.sec, m.header.stamp.nanosec), []).append(m), stream_qos())
    twin.until(lambda: len(states) > 10, sim_s=5.0, what="ride states at the test's subscriber")
    values = "{params: {front: {charge_pressure_pa: 6.5e6, gas_volume_m3: 0.003, orifice_diameter_m: 0.0035}, " \
             "rear: {charge_pressure_pa: 6.0e6, gas_volume_m3: 0.0026, orifice_diameter_m: 0.004}}}"
    sim = "/twin/simulator"
    first = run_all(twin, {name: hp_ros2(ros_env, *args) for name, args in {
        "echo": ("topic", "echo", "/twin/ride_state", "--times", "5"),
        "hz": ("topic", "hz", "/twin/ride_state", "--duration-s", "2"),
        "call": ("service", "call", "/twin/set_suspension_params", "hp_msgs/srv/SetSuspensionParams", values),
        "set": ("param", "set", sim, "publish_decimation", "2"),
    }.items()})
    then = run_all(twin, {"get": hp_ros2(ros_env, "param", "get", sim, "publish_decimation"),
                          # (a list has nothing to wait for but the time: in one CI run the twin's
                          # participants were not yet discovered after 3 s, the other command's was)
                          "nodes": hp_ros2(ros_env, "node", "list", spin_time_s=8.0)})

    def out(name: str) -> str:
        code, stdout, stderr = first[name] if name in first else then[name]
        assert code == 0, (name, stdout, stderr)
        return stdout

    # echo: five ride states, each the very message rclpy received (by stamp), as ros2 topic echo prints it
    documents = out("echo").split("---\n")
    assert documents[-1] == "" and len(documents) == 6, documents[:2]  # each message followed by a --- line
    for text in documents[:-1]:
        printed = yaml.safe_load(text)
        same_stamp = states[(printed["header"]["stamp"]["sec"], printed["header"]["stamp"]["nanosec"])]
        assert printed in [plain(m) for m in same_stamp]  # (the looping road sends each stamp once a stream)
    # hz reports a rate in ros2cli's form (its figure against the published rate: a benchmark)
    rates = [float(r) for r in re.findall(r"^average rate: ([0-9.]+)$", out("hz"), re.M)]
    assert rates and rates[-1] > 0, out("hz")
    # service call: the design is set (as the simulator's own get service says)
    assert "response:\nhp_msgs.srv.SetSuspensionParams_Response(success=True" in out("call"), out("call")
    get = node.create_client(GetSuspensionParams, "/twin/get_suspension_params")
    twin.until(get.service_is_ready, sim_s=5.0, what="get_suspension_params")
    design = twin.wait_future(get.call_async(GetSuspensionParams.Request()), 5.0, "get_suspension_params").params
    assert (design.fl.charge_pressure_pa, design.rr.charge_pressure_pa) == (6.5e6, 6.0e6)
    assert out("set").strip() == "Set parameter successful"
    assert out("get").strip() == "Integer value is: 2"
    nodes = out("nodes").splitlines()
    assert {"/twin/simulator", "/twin/road", "/cli_test"} <= set(nodes)
    assert len([n for n in nodes if n.startswith("/hp_ros2_")]) <= 1  # the other command's, not its own

    # SIGTERM ends a `topic hz` that would count forever: quietly, with 128 + 15
    proc = subprocess.Popen([executable("hp_live", "hp-ros2"), "topic", "hz", "/twin/ride_state"], env=ros_env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines: queue.Queue[str] = queue.Queue()

    def read() -> None:
        for line in proc.stdout:  # type: ignore[union-attr]
            lines.put(line)

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        twin.until(lambda: not lines.empty() or proc.poll() is not None, sim_s=300.0, what="hz's first report",
                   step_s=0.02)
        first_line = lines.get_nowait()
        assert first_line.startswith(("average rate: ", "no new messages")), first_line  # hz is counting
        proc.send_signal(signal.SIGTERM)
        twin.until(lambda: proc.poll() is not None, sim_s=300.0, what="hz to stop", step_s=0.02)
        assert proc.returncode == 128 + signal.SIGTERM
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    reader.join(timeout=10.0)
    err = proc.stderr.read()  # type: ignore[union-attr]
    assert "Traceback" not in err and all(line.startswith("WARNING: topic [") for line in err.splitlines()), err
