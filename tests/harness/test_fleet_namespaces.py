"""A fleet in one process on the test clock: the nodes of the shipped fleet descriptions, each
as hp-launch starts it (its namespace, name, parameters, remappings: :meth:`TwinHarness.launch`),
three trucks side by side. No topic crosses from one truck to another and each truck is wired
within itself; one bag for the fleet holds every truck apart, whole; a shadow fleet's monitors
estimate each truck in its namespace and each truck's bag holds its own truck, whole. (hp-launch
starting a fleet as processes, a bag per truck: tests/process/test_fleet.py.)"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import pytest

pytestmark = pytest.mark.ros

TRUCKS = ("truck_01", "truck_02", "truck_03")


def _truck_of(name: str) -> str | None:
    match = re.match(r"^/(truck_\d{2})/", name)
    return match.group(1) if match else None


def _graph(twin: Any) -> dict[str, list[tuple[str, str]]]:
    """Every topic's publishers and subscriptions, by node (fully qualified)."""
    probe = twin.node("fleet_watch")
    graph = {}
    for name, _types in probe.get_topic_names_and_types():
        ends = [("pub", f"{i.node_namespace.rstrip('/')}/{i.node_name}") for i in probe.get_publishers_info_by_topic(name)]
        ends += [("sub", f"{i.node_namespace.rstrip('/')}/{i.node_name}")
                 for i in probe.get_subscriptions_info_by_topic(name)]
        graph[name] = ends
    return graph


def _assert_no_topic_crosses(graph: dict[str, list[tuple[str, str]]]) -> None:
    for topic, ends in graph.items():
        if topic in ("/rosout", "/parameter_events"):
            continue  # ROS's own, one per domain
        truck = _truck_of(topic)
        for kind, node in ends:
            if node.startswith(("/harness", "/fleet_watch")) or node == "/fleet_recorder":
                continue  # the test's own, and the fleet's recorder
            if topic == "/clock" and kind == "sub":
                # every node here subscribes to a clock for its sim time (the fleet's processes, on
                # the wall clock, do not), a simulator's worker to /clock itself: a process's
                # remappings are global arguments, here they are the node's own
                continue
            assert _truck_of(node + "/") == truck, f"{node} ({kind}) on {topic}"
    for truck in TRUCKS:  # and each truck is wired within itself
        if f"/{truck}/road" in graph:
            assert ("pub", f"/{truck}/road") in graph[f"/{truck}/road"]
            assert ("sub", f"/{truck}/simulator") in graph[f"/{truck}/road"]
            assert ("pub", f"/{truck}/simulator") in graph[f"/{truck}/diagnostics"]
        else:  # a shadow twin: the truck's telemetry into its monitor
            assert ("pub", f"/{truck}/virtual_truck") in graph[f"/{truck}/truck/imu"]
            assert ("sub", f"/{truck}/strut_monitor") in graph[f"/{truck}/truck/imu"]
            assert ("pub", f"/{truck}/strut_monitor") in graph[f"/{truck}/diagnostics"]


def _bag_topics(bag: Path) -> dict[str, int]:
    """Messages per topic in ``bag``; nothing its publishers reported sending is missing."""
    from hp_bag.accounting import read_summary
    from hp_bag.reader import BagReader

    with BagReader(bag) as reader:
        counts = {t: i.message_count for t, i in reader.topics.items()}
        summary = read_summary(reader.custom_data)
    lost = {t: a.lost for t, a in summary.items() if a.lost}
    assert not lost, f"{bag}: lost {lost}"
    return counts


def test_three_trucks_keep_to_their_namespaces_and_one_bag_for_the_fleet_holds_every_truck_apart(
        twin: Any, tmp_path: Path) -> None:
    from hp_bringup.launch import load_launch
    from hp_msgs.msg import RideState
    from hp_ros.qos import stream_qos

    nodes = twin.launch(load_launch("hp_bringup", "fleet.launch.yaml", {"recording": "fleet", "bag_dir": str(tmp_path)}),
                        duration_s=4.0)
    states = {t: twin.collect(RideState, f"/{t}/ride_state", stream_qos()) for t in TRUCKS}
    recorder = nodes["/fleet_recorder"]
    twin.until(lambda: min(len(v) for v in states.values()) >= 200, sim_s=10.0,
               what="every truck's simulator streaming ride_state (2 s at 100 Hz)", step_s=0.02)
    _assert_no_topic_crosses(_graph(twin))
    twin.stop()
    assert twin.finish_recorder(recorder).startswith("nothing lost")  # (a heartbeat: by sequence numbers only)
    counts = _bag_topics(tmp_path / "fleet_bag")
    assert {_truck_of(t) for t in counts} == set(TRUCKS), sorted(counts)
    for truck in TRUCKS:
        assert counts[f"/{truck}/ride_state"] >= 200 and counts[f"/{truck}/road"] >= 2000, counts


def test_a_shadow_fleet_monitors_each_truck_in_its_namespace_and_records_it_whole(twin: Any, tmp_path: Path) -> None:
    from hp_bringup.launch import load_launch
    from hp_msgs.msg import StrutHealth
    from hp_ros.qos import latched_qos

    nodes = twin.launch(load_launch("hp_bringup", "shadow_fleet.launch.yaml", {"recording": "per_truck", "bag_dir": str(tmp_path)}),
                        duration_s=60.0)
    health = {t: twin.collect(StrutHealth, f"/{t}/strut_health", latched_qos()) for t in TRUCKS}
    twin.until(lambda: all(sum(m.fresh for m in health[t]) >= 3 for t in TRUCKS), sim_s=20.0,
               what="every truck's monitor estimating", step_s=0.1)
    _assert_no_topic_crosses(_graph(twin))
    for truck in TRUCKS:  # each monitor estimates its own truck: the nominal design, its own road's seed
        fresh = [m for m in health[truck] if m.fresh]
        assert all(list(m.level) == [0, 0, 0, 0] for m in fresh), (truck, [m.verdict for m in fresh])
    twin.stop()
    for truck in TRUCKS:
        assert twin.finish_recorder(nodes[f"/{truck}/recorder"]).startswith("nothing lost")
        counts = _bag_topics(tmp_path / truck / "bag")
        assert all(_truck_of(t) == truck for t in counts), (truck, sorted(counts))
        for topic in ("truck/imu", "truck/suspension/joint_states", "truck/suspension/rl/pressure", "strut_health",
                      "diagnostics"):
            assert counts.get(f"/{truck}/{topic}", 0) > 0, (truck, topic, counts)
