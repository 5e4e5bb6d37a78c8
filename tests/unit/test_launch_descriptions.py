"""hp-launch's reading of ROS 2 YAML launch files (no processes): what it does not run is
refused naming the construct, substitutions and values as launch_ros makes them, the extension
(stop order, optional nodes, the fleet), the shipped files resolved to commands, found with and
without an ament index."""

from __future__ import annotations

import os
import textwrap
from pathlib import Path
from typing import Any

import pytest
import yaml

from hp_bringup.launch import (
    LaunchConfigError,
    find_launch_file,
    load_launch,
    main,
    node_command,
    show_arguments,
    spec_of,
)
from hp_bringup.launch_file import read_launch_file


def _inline(node: Any) -> dict[str, Any]:
    """A node's first parameter entry: its inline values."""
    values = node.parameters[0]
    assert isinstance(values, dict)
    return values


SHIPPED_ARGS = {"live_view.launch.yaml": {"bag": "/tmp/never-written"}}


def _file(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "t.launch.yaml"
    path.write_text(textwrap.dedent(text))
    return path


NODE = "{pkg: hp_ros, exec: road, name: road}"


@pytest.mark.parametrize("text, field", [
    ("nodes: []", "t.launch.yaml: root"),
    ("launch: []\nhp: {}", "t.launch.yaml: root"),
    ("launch:\n  - include: {file: x.launch.yaml}", "launch[0].include"),
    ("launch:\n  - executable: {cmd: ls}", "launch[0].executable"),
    ("launch:\n  - node: {pkg: hp_ros, exec: road, name: road, respawn: 'true'}", "launch[0].node.respawn"),
    ("launch:\n  - node: {pkg: hp_ros, exec: road}", "launch[0].node.name"),
    ("launch:\n  - node: {pkg: hp_ros, exec: road, name: road, launch-prefix: gdb -ex run}",
     "launch[0].node.launch-prefix"),
    ("launch:\n  - node: {pkg: hp_ros, exec: road, name: road, on_exit: restart}", "launch[0].node.on_exit"),
    ("launch:\n  - node: {pkg: hp_ros, exec: road, name: road, args: '$(eval 1)'}", "launch[0].node.args"),
    ("launch:\n  - node: {pkg: hp_ros, exec: road, name: road, param: [{name: a, value: 1, type: str}]}",
     "launch[0].node.param[0].type"),
    ("launch:\n  - group: {forwarding: false, children: []}", "launch[0].group.forwarding"),
    ("launch:\n  - node: {pkg: hp_ros, exec: road, name: road, if: 'maybe'}", "launch[0].node.if"),
    (f"launch:\n  - node: {NODE}\n  - node: {NODE}", "launch[1].node"),
    ("launch:\n  - let: {name: hp_launch, value: '{stop_order: {road: 10}}'}\n  - node: " + NODE,
     "let hp_launch.stop_order"),
    ("launch:\n  - let: {name: hp_launch, value: '{colour: 1}'}\n  - node: " + NODE, "let hp_launch.colour"),
    ("launch:\n  - node: {pkg: hp_ros, exec: road, name: road, namespace: $(var ns)}", "launch[0].node.namespace"),
])
def test_what_hp_launch_does_not_run_is_refused_naming_it(tmp_path: Path, text: str, field: str) -> None:
    with pytest.raises(LaunchConfigError) as err:
        read_launch_file(_file(tmp_path, text))
    assert err.value.field == field, str(err.value)


def test_arguments_substitutions_namespaces_and_values_as_launch_ros_makes_them(tmp_path: Path, monkeypatch: Any) -> None:
    monkeypatch.setenv("HP_TEST_SEED", "11")
    path = _file(tmp_path, """\
        # A test launch: two roads.
        launch:
          - arg: {name: ns, default: t1, description: "the first namespace"}
          - arg: {name: mode, default: a, choice: [{value: a}, {value: b}]}
          - let: {name: rate, value: "2.5"}
          - node:
              pkg: hp_ros
              exec: road
              name: road
              namespace: $(var ns)
              param:
                - {name: road_seed, value: $(env HP_TEST_SEED)}
                - {name: rate_factor, value: $(var rate)}
                - {name: road_class, value: "3"}
                - {name: source, value: 'topic\\$x'}
                - name: front
                  param: [{name: charge_pressure_pa, value: 7.0e+6}]
                - from: p.yaml
              remap: [{from: road, to: /shared/road}]
              args: "-x '$(var ns) y' $(dirname)"
          - group:
              - push-ros-namespace: {namespace: outer}
              - set_remap: {from: /diagnostics, to: /outer/diagnostics}
              - group:
                  scoped: true
                  children:
                    - push-ros-namespace: {namespace: inner}
                    - node: {pkg: hp_ros, exec: road, name: road, launch-prefix: nice -n 7, on_exit: shutdown}
              - node: {pkg: hp_ros, exec: road, name: road, unless: "$(equals $(var mode) a)"}
              - node: {pkg: hp_ros, exec: road, name: other, if: "$(not-equals $(var mode) b)"}
          - node: {pkg: hp_ros, exec: road, name: road, namespace: /abs}
    """)
    launch = read_launch_file(path, {"ns": "t2"})
    assert launch.description == "A test launch: two roads."
    by = {n.fully_qualified_name: n for n in launch.nodes}
    assert list(by) == ["/t2/road", "/outer/inner/road", "/outer/other", "/abs/road"]
    first = by["/t2/road"]
    assert first.parameters == [{"road_seed": 11, "rate_factor": 2.5, "road_class": "3", "source": "topic$x",
                                 "front": {"charge_pressure_pa": 7.0e6}}, tmp_path / "p.yaml"]
    assert first.remappings == [("road", "/shared/road")]
    assert first.args == ["-x", "t2 y", str(tmp_path)]
    inner = by["/outer/inner/road"]
    assert inner.nice == 7 and inner.exit_stops_all and inner.remappings == [("/diagnostics", "/outer/diagnostics")]
    assert by["/abs/road"].remappings == []  # the group's remap stayed in the group
    with pytest.raises(LaunchConfigError, match="launch argument mode = 'c' is invalid; allowed: a, b"):
        read_launch_file(path, {"mode": "c"})
    with pytest.raises(LaunchConfigError, match="an argument the file declares: ns, mode"):
        read_launch_file(path, {"nss": "x"})
    text = show_arguments(launch)
    assert "Arguments (pass arguments as '<name>:=<value>'):\n\n    'ns':\n        the first namespace\n" \
           "        (default: 't1')" in text and "Valid choices are: ['a', 'b']" in text


def test_the_extension_sets_stop_orders_optional_nodes_and_repeats_the_fleet_truck(tmp_path: Path) -> None:
    path = _file(tmp_path, """\
        launch:
          - arg: {name: trucks, default: "2"}
          - arg: {name: truck, default: truck_01}
          - arg: {name: index, default: "1"}
          - let:
              name: hp_launch
              value: "{stop_order: {recorder: 1}, optional: [/shared], fleet: {count: trucks, truck: truck, index: index}}"
          - node: {pkg: hp_ros, exec: road, name: shared}
          - group:
              - push-ros-namespace: {namespace: $(var truck)}
              - node: {pkg: hp_bag, exec: hp-record, name: recorder, args: "-o bags/$(var truck) -a"}
              - node: {pkg: hp_ros, exec: road, name: road, param: [{name: road_seed, value: $(var index)}]}
    """)
    spec = spec_of(read_launch_file(path, {"trucks": "3"}))
    by = {n.fully_qualified_name: n for n in spec.nodes}
    assert list(by) == ["/shared", *(f"/truck_0{i}/{n}" for i in (1, 2, 3) for n in ("recorder", "road"))]
    assert [_inline(by[f"/truck_0{i}/road"])["road_seed"] for i in (1, 2, 3)] == [1, 2, 3]
    assert by["/truck_03/recorder"].args == ("-o", "bags/truck_03", "-a")
    assert {n.stop_order for n in spec.nodes if n.name == "recorder"} == {1}
    assert {n.stop_order for n in spec.nodes if n.name != "recorder"} == {0}
    assert [n.fully_qualified_name for n in spec.nodes if not n.required] == ["/shared"]


def test_the_shipped_fleet_expands_into_namespaced_trucks_their_recorders_and_one_optimiser(tmp_path: Path) -> None:
    spec = load_launch("hp_bringup", "fleet.launch.yaml", {"bag_dir": str(tmp_path), "optimize": "truck_02"})
    by = {n.fully_qualified_name: n for n in spec.nodes}
    trucks = ("truck_01", "truck_02", "truck_03")
    assert sorted(by) == sorted([f"/{t}/{n}" for t in trucks for n in ("road", "simulator", "recorder")]
                                + ["/truck_02/optimizer"])
    for fqn, node in by.items():
        truck = fqn.split("/")[1]
        assert dict(node.remappings) == {"/diagnostics": f"/{truck}/diagnostics", "/clock": f"/{truck}/clock"}
    assert [_inline(by[f"/{t}/road"])["road_seed"] for t in trucks] == [1, 2, 3]
    assert {_inline(by[f"/{t}/road"])["wait_for_nodes"] for t in trucks} == {"simulator,recorder"}
    assert by["/truck_03/recorder"].args == ("-o", f"{tmp_path}/truck_03/bag", "-a", "-e", "^/truck_03/")
    assert {n.stop_order for n in spec.nodes if n.name == "recorder"} == {1}
    optimizer = by["/truck_02/optimizer"]
    assert optimizer.nice == 10 and _inline(optimizer)["simulator_filter"] == "^/truck_02/"
    assert _inline(optimizer)["output_dir"] == f"{tmp_path}/truck_02/optimizer"
    assert _inline(optimizer)["road_seed"] == 2

    one_bag = load_launch("hp_bringup", "fleet.launch.yaml", {"trucks": "5", "recording": "fleet"})
    recorders = [n for n in one_bag.nodes if n.executable == "hp-record"]
    assert len(one_bag.nodes) == 11 and [r.fully_qualified_name for r in recorders] == ["/fleet_recorder"]
    assert recorders[0].args[-1] == "^/truck_[0-9][0-9]/" and recorders[0].stop_order == 1
    assert {_inline(n)["wait_for_nodes"] for n in one_bag.nodes if n.name == "road"} == {"simulator,/fleet_recorder"}
    unrecorded = load_launch("hp_bringup", "fleet.launch.yaml", {"recording": "none"}).nodes
    assert not any(n.executable == "hp-record" for n in unrecorded)
    assert {_inline(n)["wait_for_nodes"] for n in unrecorded if n.name == "road"} == {"simulator,"}
    for bad, field in (({"trucks": "0"}, "launch argument trucks"), ({"trucks": "100"}, "launch argument trucks"),
                       ({"recording": "per_axle"}, "launch argument recording")):
        with pytest.raises(LaunchConfigError) as err:
            load_launch("hp_bringup", "fleet.launch.yaml", bad)
        assert err.value.field == field


def test_the_shipped_shadow_fleet_expands_into_telemetry_monitor_and_recorder_per_truck(tmp_path: Path) -> None:
    spec = load_launch("hp_bringup", "shadow_fleet.launch.yaml", {"bag_dir": str(tmp_path)})
    by = {n.fully_qualified_name: n for n in spec.nodes}
    trucks = ("truck_01", "truck_02", "truck_03")
    assert sorted(by) == sorted(f"/{t}/{n}" for t in trucks for n in ("virtual_truck", "strut_monitor", "recorder"))
    truck, monitor = _inline(by["/truck_02/virtual_truck"]), _inline(by["/truck_02/strut_monitor"])
    assert truck["road_seed"] == 2 and truck["wait_for_nodes"] == "strut_monitor,recorder"  # its monitor and recorder
    assert monitor["speed_m_s"] == truck["speed_m_s"]  # the road estimate needs the truck's speed


@pytest.mark.ros
@pytest.mark.parametrize("name", ["live_twin.launch.yaml", "live_view.launch.yaml", "optimization.launch.yaml",
                                  "two_trucks.launch.yaml", "fleet.launch.yaml", "shadow_fleet.launch.yaml",
                                  "can_shadow.launch.yaml"])
def test_shipped_launch_files_resolve_to_commands(name: str, tmp_path: Path) -> None:
    spec = load_launch("hp_bringup", name, SHIPPED_ARGS.get(name))
    assert spec.description
    for node in spec.nodes:
        cmd = node_command(node, tmp_path)
        assert os.access(cmd[0], os.X_OK) and cmd[0].endswith(f"/lib/{node.package}/{node.executable}")
        assert cmd[cmd.index("--ros-args") + 2] == f"__node:={node.name}"
        for i, arg in enumerate(cmd):
            if arg == "--params-file":  # inline parameters written for exactly this node
                data = yaml.safe_load(Path(cmd[i + 1]).read_text())
                assert list(data) == [node.fully_qualified_name] and "ros__parameters" in data[node.fully_qualified_name]
    assert find_launch_file("hp_bringup", name).name == name


def test_an_unknown_launch_file_lists_the_shipped_ones() -> None:
    with pytest.raises(LaunchConfigError, match="live_twin.launch.yaml"):
        find_launch_file("hp_bringup", "no_such.launch.yaml")


def test_shipped_launch_files_are_found_in_the_source_tree_without_an_ament_index(monkeypatch: Any) -> None:
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)  # the index lookup then raises OSError
    path = find_launch_file("hp_bringup", "live_twin.launch.yaml")
    assert path.name == "live_twin.launch.yaml" and path.parent.parent.name == "hp_bringup"


def test_the_command_line_prints_refuses_and_shows_arguments(capsys: Any) -> None:
    assert main(["hp_bringup", "fleet.launch.yaml", "-s"]) == 0
    assert "'trucks':" in capsys.readouterr().out
    assert main(["hp_bringup", "live_twin.launch.yaml", "--print"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert len(out) == 2 and out[0].split()[0].endswith("/lib/hp_ros/road")
    assert main(["hp_bringup", "live_view.launch.yaml", "-p"]) == 2
    assert "launch argument bag = None is invalid" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_:
        main(["--launch-prefix", "gdb", "hp_bringup", "live_twin.launch.yaml"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert err.strip().splitlines() == ["hp-launch: error: --launch-prefix (a prefix command before every executable) "
                                        "is not supported here"]
