"""hp-launch's descriptions: bad ones rejected naming the field, values expanded, the shipped ones
resolved to commands, found with and without an ament index (no processes)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import pytest
import yaml

from hp_bringup.launch import LaunchConfigError, find_description, load_launch, node_command, parse_launch

# ------------------------------------------------------------------------------ descriptions


@pytest.mark.parametrize("bad, field", [
    ({"nodes": []}, "nodes"),
    ({"nodes": [{"name": "a", "package": "hp_sim"}]}, "nodes[0].executable"),
    ({"nodes": [{"name": "a", "package": "hp_ros", "executable": "road", "colour": 1}]}, "nodes[0].colour"),
    ({"nodes": [{"name": "a", "package": "hp_ros", "executable": "road", "remappings": 3}]}, "nodes[0].remappings"),
    ({"nodes": [{"name": "a", "package": "hp_ros", "executable": "road", "required": "yes"}]}, "nodes[0].required"),
    ({"nodes": [{"name": "a", "package": "hp_ros", "executable": "road", "namespace": "/x"},
                {"name": "a", "package": "hp_ros", "executable": "road", "namespace": "x"}]}, "nodes[1]"),
    ({"nodez": []}, "nodez"),
])
def test_a_bad_description_is_rejected_naming_the_field(bad: dict, field: str) -> None:
    with pytest.raises(LaunchConfigError) as err:
        parse_launch(bad, Path("."))
    assert err.value.field == field


def test_the_same_name_in_two_namespaces_is_allowed_and_values_are_expanded(monkeypatch: Any, tmp_path: Path) -> None:
    monkeypatch.setenv("HP_TEST_SEED", "11")
    spec = parse_launch({"nodes": [
        {"name": "road", "package": "hp_ros", "executable": "road", "namespace": "/t1", "parameters": [{"road_seed": "${HP_TEST_SEED}"}]},
        {"name": "road", "package": "hp_ros", "executable": "road", "namespace": "/t2", "parameters": [{"file": "p.yaml"}],
         "remappings": ["road:=/shared/road"]},
    ]}, tmp_path)
    assert [n.fully_qualified_name for n in spec.nodes] == ["/t1/road", "/t2/road"]
    assert spec.nodes[0].parameters[0] == {"road_seed": "11"}
    assert spec.nodes[1].parameters[0] == tmp_path / "p.yaml"  # relative to the description
    assert spec.nodes[1].remappings == (("road", "/shared/road"),)


@pytest.mark.ros
@pytest.mark.parametrize("name", ["live_twin", "optimization", "two_trucks", "can_shadow"])
def test_shipped_configurations_resolve_to_commands(name: str, tmp_path: Path) -> None:
    spec = load_launch(name)
    assert spec.description
    for node in spec.nodes:
        cmd = node_command(node, tmp_path)
        assert os.access(cmd[0], os.X_OK) and cmd[0].endswith(f"/lib/{node.package}/{node.executable}")
        assert cmd[cmd.index("--ros-args") + 2] == f"__node:={node.name}"
        for i, arg in enumerate(cmd):
            if arg == "--params-file":  # inline parameters written for exactly this node
                data = yaml.safe_load(Path(cmd[i + 1]).read_text())
                assert list(data) == [node.fully_qualified_name] and "ros__parameters" in data[node.fully_qualified_name]
    assert find_description(name).name == f"{name}.yaml"


def test_an_unknown_description_lists_the_shipped_ones() -> None:
    with pytest.raises(LaunchConfigError, match="live_twin"):
        find_description("no_such_configuration")


def test_shipped_descriptions_are_found_in_the_source_tree_without_an_ament_index(monkeypatch: Any) -> None:
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)  # the index lookup then raises OSError
    path = find_description("live_twin")
    assert path.name == "live_twin.yaml" and path.parent.parent.name == "hp_bringup"
