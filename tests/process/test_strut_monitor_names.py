"""The strut monitor resolves its telemetry topics as ROS names: in a namespace with a telemetry
map, the map's relative topics and the signals the map leaves out (the convention's, relative)
are watched in the monitor's namespace, the map's absolute topics as they are; nothing at
``/truck/...`` outside the namespace."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from nodes_support import WAIT_S, Processes

pytestmark = [pytest.mark.ros, pytest.mark.timeout(300)]

STACK = """signals:
  - {signal: pressure, corner: fl, topic: hyd/fl, type: sensor_msgs/msg/FluidPressure, field: fluid_pressure}
  - {signal: accel_z, topic: /ins/imu, type: sensor_msgs/msg/Imu, field: linear_acceleration.z}
"""


def test_a_maps_relative_topics_resolve_in_the_monitors_namespace(ros: Any, ros_env: dict[str, str],
                                                                  tmp_path: Path) -> None:
    stack = tmp_path / "stack.yaml"
    stack.write_text(STACK)
    expected = {"/truck_07/hyd/fl", "/truck_07/truck/suspension/fr/pressure", "/truck_07/truck/suspension/rl/pressure",
                "/truck_07/truck/suspension/rr/pressure", "/truck_07/truck/suspension/joint_states", "/ins/imu"}
    procs = Processes(ros_env)
    node = ros.node("names_probe")
    subscribed: set[str] = set()

    def all_subscribed() -> bool:
        found = {(n, ns) for n, ns in node.get_node_names_and_namespaces()}
        if ("strut_monitor", "/truck_07") in found:
            subscribed.clear()
            subscribed.update(t for t, _ in node.get_subscriber_names_and_types_by_node("strut_monitor", "/truck_07"))
        return monitor.check_alive() and expected <= subscribed

    try:
        monitor = procs.start("hp_ros", "strut_monitor", "-r", "__ns:=/truck_07", "-p", f"telemetry_map:={stack}")
        ros.spin_until(all_subscribed, WAIT_S, f"the monitor's subscriptions {sorted(expected)}")
        assert not any(t.startswith("/truck/") for t in subscribed), sorted(subscribed)
        assert "strut monitor on 6 telemetry topics" in monitor.output, monitor.output
    finally:
        procs.close()
