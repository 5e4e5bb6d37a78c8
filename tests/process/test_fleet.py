"""A fleet (issue 16, part 2): three trucks in their own namespaces, a bag per truck or one
for the fleet; no topic crosses from one truck to another, each bag holds its own truck only."""

from __future__ import annotations

import re
import signal
import subprocess
import threading
import uuid
from pathlib import Path
from typing import Any

import pytest
import yaml
from nodes_support import executable, marked_processes

from hp_bringup.fleet import FleetOptions, expand_fleet
from hp_bringup.launch import LaunchConfigError, find_description, load_launch

TRUCKS = ("truck_01", "truck_02", "truck_03")
WAIT_S = 90.0


# ------------------------------------------------------------------------------ the expansion


def test_the_fleet_description_expands_into_namespaced_trucks_and_their_recorders(tmp_path: Path) -> None:
    spec = load_launch("fleet", FleetOptions(bag_dir=str(tmp_path), optimize="truck_02"))
    by_fqn = {n.fully_qualified_name: n for n in spec.nodes}
    assert sorted(by_fqn) == sorted([f"/{t}/{n}" for t in TRUCKS for n in ("road", "simulator", "recorder")]
                                    + ["/truck_02/optimizer"])
    for fqn, node in by_fqn.items():
        truck = fqn.split("/")[1]
        assert dict(node.remappings)["/diagnostics"] == f"/{truck}/diagnostics"
        assert dict(node.remappings)["/clock"] == f"/{truck}/clock"
    seeds = [next(p for p in by_fqn[f"/{t}/road"].parameters if isinstance(p, dict))["road_seed"] for t in TRUCKS]
    assert seeds == [1, 2, 3]  # "{index}" became the number
    waits = {next(p for p in n.parameters if isinstance(p, dict))["wait_for_nodes"] for n in spec.nodes
             if n.name == "road"}
    assert waits == {"simulator,recorder"}  # the truck's simulator and recorder (in its namespace)
    assert by_fqn["/truck_03/recorder"].args == ("-o", f"{tmp_path}/truck_03/bag", "--all", "--regex", "^/truck_03/")
    assert {n.stop_order for n in spec.nodes if n.name == "recorder"} == {1}  # they hold what the trucks sent
    assert {n.stop_order for n in spec.nodes if n.name != "recorder"} == {0}
    optimizer = {k: v for p in by_fqn["/truck_02/optimizer"].parameters if isinstance(p, dict) for k, v in p.items()}
    assert optimizer["simulator_filter"] == "^/truck_02/" and optimizer["road_seed"] == 2
    assert optimizer["output_dir"] == f"{tmp_path}/truck_02/optimizer"

    one_bag = load_launch("fleet", FleetOptions(trucks=5, recording="fleet", bag_dir=str(tmp_path)))
    recorders = [n for n in one_bag.nodes if n.executable == "hp-record"]
    assert len(one_bag.nodes) == 11 and [r.fully_qualified_name for r in recorders] == ["/fleet_recorder"]
    assert recorders[0].args[-1] == r"^/truck_\d{2}/"
    unrecorded = load_launch("fleet", FleetOptions(recording="none")).nodes
    assert not any(n.executable == "hp-record" for n in unrecorded)
    assert {next(p for p in n.parameters if isinstance(p, dict))["wait_for_nodes"] for n in unrecorded
            if n.name == "road"} == {"simulator,"}


@pytest.mark.parametrize("options, field", [
    (FleetOptions(trucks=0), "fleet.trucks"),
    (FleetOptions(trucks=100), "fleet.trucks"),
    (FleetOptions(recording="per_axle"), "fleet.recording"),
    (FleetOptions(optimize="truck_04"), "--optimize"),
    (FleetOptions(optimize="lorry_01"), "--optimize"),
])
def test_bad_fleet_options_are_refused_naming_the_field(options: FleetOptions, field: str) -> None:
    with pytest.raises(LaunchConfigError) as err:
        load_launch("fleet", options)
    assert err.value.field == field


def test_fleet_options_on_a_description_without_a_fleet_are_refused() -> None:
    with pytest.raises(LaunchConfigError, match="--trucks.*only with a description that has a 'fleet' block"):
        load_launch("live_twin", FleetOptions(trucks=2))
    data = {"fleet": {"truck": [{"name": "road", "package": "hp_ros", "executable": "road", "namespace": "/x"}]}}
    with pytest.raises(LaunchConfigError, match=r"fleet.truck\[0\].namespace"):
        expand_fleet(data)
    assert find_description("fleet").name == "fleet.yaml"


# ------------------------------------------------------------------------------ three live trucks


def _run_fleet(ros: Any, tmp_path: Path, recording: str,
               shadow: bool = False) -> tuple[Path, dict[str, list[tuple[str, str]]], str]:
    """Start three trucks, wait until every simulator streams (``shadow``: every monitor has
    fresh estimates), take the graph, stop (SIGINT)."""
    from hp_msgs.msg import RideState, StrutHealth
    from hp_ros.qos import latched_qos, stream_qos

    marker = uuid.uuid4().hex
    bags = tmp_path / "fleet"
    # the shipped fleet, its roads at a quarter of real time: nine 1 kHz streams and three
    # recorders would not fit the two cores of the test machine beside the rest of the suite
    data = yaml.safe_load(find_description("shadow_fleet" if shadow else "fleet").read_text())
    for node in data["fleet"]["truck"]:
        if node["name"] == "road":
            node["parameters"][0]["rate_factor"] = 0.25
    description = tmp_path / "fleet.yaml"
    description.write_text(yaml.safe_dump(data))
    process = subprocess.Popen([executable("hp_bringup", "hp-launch"), str(description), "--recording", recording,
                                "--bag-dir", str(bags), "--log-dir", str(tmp_path / "logs"), "--sigint-timeout", "20"],
                               env=dict(ros.env, HP_LAUNCH_TEST=marker), stdout=subprocess.PIPE,
                               stderr=subprocess.STDOUT, text=True, start_new_session=True)
    lines: list[str] = []
    assert process.stdout is not None
    stdout = process.stdout
    reader = threading.Thread(target=lambda: lines.extend(stdout), daemon=True)
    reader.start()
    graph: dict[str, list[tuple[str, str]]] = {}
    waited = ""
    try:
        node = ros.node(f"fleet_watch_{recording}")
        seen: dict[str, int] = dict.fromkeys(TRUCKS, 0)
        for truck in TRUCKS:
            def count(msg: Any, t: str = truck) -> None:
                seen[t] += 1 if not shadow or msg.fresh else 0
            if shadow:
                node.create_subscription(StrutHealth, f"/{truck}/strut_health", count, latched_qos())
            else:
                node.create_subscription(RideState, f"/{truck}/ride_state", count, stream_qos(100))

        def running() -> bool:
            if process.poll() is not None:
                pytest.fail(f"hp-launch exited {process.returncode} before every truck ran; seen {seen}")
            return min(seen.values()) >= (3 if shadow else 200)

        try:
            ros.spin_until(running, WAIT_S,
                           "every truck's monitor estimating" if shadow else "every truck's simulator streaming ride_state")
        except pytest.fail.Exception as err:
            waited = f"{err}; seen {seen}"
        for name, _types in node.get_topic_names_and_types() if not waited else ():
            ends = [("pub", f"{i.node_namespace.rstrip('/')}/{i.node_name}")
                    for i in node.get_publishers_info_by_topic(name)]
            ends += [("sub", f"{i.node_namespace.rstrip('/')}/{i.node_name}")
                     for i in node.get_subscriptions_info_by_topic(name)]
            graph[name] = ends
    finally:
        process.send_signal(signal.SIGINT)
        code = process.wait(timeout=WAIT_S)
        reader.join(timeout=10)
    text = "".join(lines)
    if waited:  # what the nodes said, to tell which one held the fleet up
        logs = "".join(f"--- {f.name}\n{f.read_text()[-1500:]}" for f in sorted((tmp_path / "logs").glob("*.log")))
        pytest.fail(f"{waited}\nhp-launch (exit {code}):\n{text[-2000:]}\n{logs}")
    assert code == 0, text[-4000:]
    assert marked_processes("HP_LAUNCH_TEST", marker) == []
    return bags, graph, text


def _truck_of(name: str) -> str | None:
    match = re.match(r"^/(truck_\d{2})/", name)
    return match.group(1) if match else None


def _assert_no_topic_crosses(graph: dict[str, list[tuple[str, str]]], watcher_prefix: str) -> None:
    for topic, ends in graph.items():
        if topic in ("/rosout", "/parameter_events"):
            continue  # ROS's own, one per domain
        truck = _truck_of(topic)
        for kind, node in ends:
            if node.startswith(watcher_prefix) or node == "/fleet_recorder":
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


def _bag_topics(bag: Path, lost_fraction: float = 0.0) -> dict[str, int]:
    """Messages per topic in ``bag``; at most ``lost_fraction`` of what the publishers sent is
    missing (counted by the recorder's accounting)."""
    from hp_bag.accounting import read_summary
    from hp_bag.reader import BagReader

    with BagReader(bag) as reader:
        counts = {t: i.message_count for t, i in reader.topics.items()}
        summary = read_summary(reader.custom_data)
    lost = {t: a.lost for t, a in summary.items() if a.lost}
    print(f"{bag}: lost {lost or 'nothing'}")
    assert all(a.lost <= lost_fraction * (a.published or 0) for a in summary.values()), f"{bag}: lost {lost}"
    return counts


@pytest.mark.ros
@pytest.mark.timeout(300)
def test_three_trucks_keep_to_their_namespaces_and_each_bag_holds_its_own_truck(ros: Any, tmp_path: Path) -> None:
    bags, graph, _text = _run_fleet(ros, tmp_path, "per_truck")
    _assert_no_topic_crosses(graph, "/fleet_watch")
    for truck in TRUCKS:
        counts = _bag_topics(bags / truck / "bag")
        assert all(_truck_of(t) == truck for t in counts), (truck, sorted(counts))
        for topic in ("ride_state", "imu", "road", "diagnostics", "clock"):
            assert counts.get(f"/{truck}/{topic}", 0) > 0, (truck, topic, counts)


@pytest.mark.ros
@pytest.mark.timeout(300)
def test_one_bag_for_the_fleet_holds_every_truck_apart(ros: Any, tmp_path: Path) -> None:
    bags, graph, _text = _run_fleet(ros, tmp_path, "fleet")
    _assert_no_topic_crosses(graph, "/fleet_watch")
    # one recorder for three trucks (3 x 1 kHz roads and their twins) on a shared 2-core machine
    # may fall behind; what it misses is counted in the bag, and it stays under 1 %
    counts = _bag_topics(bags / "fleet_bag", lost_fraction=0.01)
    assert {_truck_of(t) for t in counts} == set(TRUCKS), sorted(counts)
    for truck in TRUCKS:
        assert counts[f"/{truck}/ride_state"] > 0 and counts[f"/{truck}/road"] > 0


def test_the_shadow_fleet_expands_into_telemetry_monitor_and_recorder_per_truck(tmp_path: Path) -> None:
    spec = load_launch("shadow_fleet", FleetOptions(bag_dir=str(tmp_path)))
    by_fqn = {n.fully_qualified_name: n for n in spec.nodes}
    assert sorted(by_fqn) == sorted(f"/{t}/{n}" for t in TRUCKS for n in ("virtual_truck", "strut_monitor", "recorder"))
    truck = {k: v for p in by_fqn["/truck_02/virtual_truck"].parameters if isinstance(p, dict) for k, v in p.items()}
    monitor = {k: v for p in by_fqn["/truck_02/strut_monitor"].parameters if isinstance(p, dict) for k, v in p.items()}
    assert truck["road_seed"] == 2 and truck["wait_for_subscribers"] == 2  # its monitor and its recorder
    assert monitor["speed_m_s"] == truck["speed_m_s"]  # the road estimate needs the truck's speed


@pytest.mark.ros
@pytest.mark.timeout(300)
def test_a_shadow_fleet_monitors_each_truck_in_its_namespace_and_records_it_whole(ros: Any, tmp_path: Path) -> None:
    bags, graph, _text = _run_fleet(ros, tmp_path, "per_truck", shadow=True)
    _assert_no_topic_crosses(graph, "/fleet_watch")
    for truck in TRUCKS:
        counts = _bag_topics(bags / truck / "bag")  # nothing lost
        assert all(_truck_of(t) == truck for t in counts), (truck, sorted(counts))
        for topic in ("truck/imu", "truck/suspension/joint_states", "truck/suspension/rl/pressure", "strut_health",
                      "diagnostics"):
            assert counts.get(f"/{truck}/{topic}", 0) > 0, (truck, topic, counts)
