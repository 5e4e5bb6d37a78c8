"""The twin's /diagnostics as diagnostic_aggregator and Foxglove group it, on the test clock: a
live twin in /twin (road, simulator, a virtual truck with the strut monitor on it, the Foxglove
bridge) recorded by the recorder until the monitor's first estimate, and 2 s more. Grouped by
the shipped analyzers (hp_bringup/config/diagnostics_analyzers.yaml, with the aggregator's
rules: aggregator_support),
every status falls into exactly one of the truck's three groups: ``struts`` holds one status per
strut (hardware_id ``strut_fl`` ...) with the estimates as key-values whose keys carry their
units, ``telemetry`` the monitor's view of the telemetry, ``twin`` every node's own statuses,
the recorder's included; the publishers' count reports reach the recorder's accounting."""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Any

import pytest
import yaml
from aggregator_support import Aggregator
from nodes_support import REPO

pytestmark = pytest.mark.ros

ANALYZERS = REPO / "ros2_ws" / "src" / "hp_bringup" / "config" / "diagnostics_analyzers.yaml"
CORNERS = ("fl", "fr", "rl", "rr")


@pytest.mark.slow(seconds=7)
def test_a_recorded_diagnostics_groups_per_truck_into_struts_telemetry_and_twin(twin: Any, tmp_path: Path) -> None:
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter

    from hp_bag.reader import BagReader
    from hp_bag.recorder import Recorder, TopicSelection
    from hp_bag.writer import BagWriter
    from hp_live.bridge_node import BridgeNode
    from hp_msgs.msg import StrutHealth
    from hp_ros.nodes.road_node import RoadNode
    from hp_ros.nodes.simulator_node import SimulatorNode
    from hp_ros.nodes.strut_monitor_node import StrutMonitorNode
    from hp_ros.nodes.virtual_truck_node import VirtualTruckNode
    from hp_ros.qos import latched_qos

    live: list[Any] = twin.collect(DiagnosticArray, "/diagnostics", 100)
    health: list[Any] = twin.collect(StrutHealth, "/twin/strut_health", latched_qos(10))
    recorder_node = Node("recorder", namespace="/twin", context=twin.context, start_parameter_services=False,
                         parameter_overrides=[Parameter("use_sim_time", value=True)])
    twin.nodes.append(recorder_node)
    writer = BagWriter(tmp_path / "bag")
    recorder = Recorder(recorder_node, writer, TopicSelection(topics=("/diagnostics",)), discovery_period_s=0.05,
                        writer_lock=threading.Lock())
    executor = SingleThreadedExecutor(context=twin.context)
    executor.add_node(recorder_node)
    done = threading.Event()

    def spin() -> None:
        while not done.is_set():
            executor.spin_once(timeout_sec=0.01)

    spinning = threading.Thread(target=spin, daemon=True)
    spinning.start()
    try:
        twin.add(SimulatorNode, namespace="/twin", duration_s=10.0, warmup_s=1.0, publish_decimation=10)
        twin.add(RoadNode, namespace="/twin", duration_s=10.0, loop=True, wait_for_nodes="simulator")
        twin.add(StrutMonitorNode, namespace="/twin")
        twin.add(VirtualTruckNode, namespace="/twin", rate_hz=100.0, duration_s=60.0, wait_for_nodes="strut_monitor")
        twin.add(BridgeNode, port=0)
        twin.until(lambda: any(m.fresh for m in health), sim_s=60.0, what="the strut monitor's first estimate",
                   step_s=0.02)
        twin.run_for(2.0, step_s=0.02)  # (a report of it on /diagnostics)
        twin.stop()
    finally:
        done.set()
        spinning.join(timeout=10)
    recorder.drain(executor, limit_s=5.0)
    recorder.publish_status()
    twin.settle()
    recorder.store_accounting()
    summary = recorder.summary()
    recorder.close()
    twin.nodes.remove(recorder_node)
    executor.remove_node(recorder_node)
    recorder_node.destroy_node()
    writer.finish()

    with BagReader(tmp_path / "bag") as reader:
        statuses = [s for _, msg in reader.decoded_messages(["/diagnostics"]) for s in msg.status]
    assert not any(s.name.startswith("hp_twin/twin/recorder/") for s in statuses)  # its own: reported, not recorded
    statuses += [s for a in live for s in a.status if s.name.startswith("hp_twin/twin/recorder/")]

    aggregator = Aggregator(yaml.safe_load(ANALYZERS.read_text()))
    for status in statuses:
        assert len(aggregator.add(status)) == 1, status.name  # each in exactly one group
    assert aggregator.other == []
    groups = {a.path: {g.name: g for g in a.report()[1:]} for a in aggregator.analyzers if a.items}
    # (the bridge runs at the root: its truck is "truck")
    assert set(groups) == {"/hp_twin/twin/struts", "/hp_twin/twin/telemetry", "/hp_twin/twin/twin",
                           "/hp_twin/truck/twin"}

    struts = groups["/hp_twin/twin/struts"]
    assert sorted(struts) == [f"/hp_twin/twin/struts/{c}" for c in CORNERS]
    for c in CORNERS:
        strut = struts[f"/hp_twin/twin/struts/{c}"]
        assert strut.hardware_id == f"strut_{c}"
        levels = [s.level if isinstance(s.level, int) else s.level[0] for s in statuses
                  if s.name == f"hp_twin/twin/struts/{c}"]
        assert 0 in levels, levels  # an estimate: OK (STALE before the first and once the telemetry stopped)
        assert {"charge_pv_j", "charge_pv_std_j", "static_pressure_pa", "corner_load_n", "data_age_s"} <= set(strut.values)
    assert sorted(groups["/hp_twin/twin/telemetry"]) == ["/hp_twin/twin/telemetry/road_roughness",
                                                         "/hp_twin/twin/telemetry/signals"]
    own = groups["/hp_twin/twin/twin"]
    expected = {"simulator live_run", "simulator bump_stops", "simulator constraints", "simulator writes",
                "simulator published_messages", "road published_messages", "strut_monitor published_messages",
                "virtual_truck drive", "virtual_truck published_messages", "recorder recorded_messages",
                *(f"simulator struts {c}" for c in CORNERS)}
    assert {name.removeprefix("/hp_twin/twin/twin/") for name in own} == expected
    assert {own[f"/hp_twin/twin/twin/simulator struts {c}"].hardware_id for c in CORNERS} == {
        f"strut_{c}" for c in CORNERS}
    assert own["/hp_twin/twin/twin/simulator live_run"].hardware_id == "twin"
    assert "charge_pressure_pa" in own["/hp_twin/twin/twin/simulator struts fl"].values
    # the bridge, at the root, reports as the root's truck
    bridge = [s for s in statuses if s.name == "hp_twin/truck/foxglove_bridge/server"]
    assert bridge and bridge[-1].hardware_id == "truck" and "clients_watching" in {kv.key for kv in bridge[-1].values}
    # the count reports reached the recorder: the publishers' totals are known
    assert summary["/diagnostics"].published is not None and summary["/diagnostics"].lost == 0
