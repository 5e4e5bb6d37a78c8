"""The fleet descriptions expand into trucks in their own namespaces (hp_bringup.fleet): each
truck's nodes in /truck_NN with its status and clock kept there, a recorder per truck or one
for the fleet, the optimiser on one truck's simulators; bad fleet options are refused naming
the field. Pure parsing: no ROS, no process."""

from __future__ import annotations

from pathlib import Path

import pytest

from hp_bringup.fleet import FleetOptions, expand_fleet
from hp_bringup.launch import LaunchConfigError, find_description, load_launch

TRUCKS = ("truck_01", "truck_02", "truck_03")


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


def test_the_shadow_fleet_expands_into_telemetry_monitor_and_recorder_per_truck(tmp_path: Path) -> None:
    spec = load_launch("shadow_fleet", FleetOptions(bag_dir=str(tmp_path)))
    by_fqn = {n.fully_qualified_name: n for n in spec.nodes}
    assert sorted(by_fqn) == sorted(f"/{t}/{n}" for t in TRUCKS for n in ("virtual_truck", "strut_monitor", "recorder"))
    truck = {k: v for p in by_fqn["/truck_02/virtual_truck"].parameters if isinstance(p, dict) for k, v in p.items()}
    monitor = {k: v for p in by_fqn["/truck_02/strut_monitor"].parameters if isinstance(p, dict) for k, v in p.items()}
    assert truck["road_seed"] == 2 and truck["wait_for_nodes"] == "strut_monitor,recorder"  # its monitor and recorder
    assert monitor["speed_m_s"] == truck["speed_m_s"]  # the road estimate needs the truck's speed
