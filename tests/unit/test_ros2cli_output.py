"""The ros2cli stand-ins' output and argument checks that need no running graph: ``interface
show`` (comments, nested types tab-indented), ``topic bw``'s report, ``param dump``'s YAML, and
one-line refusals (exit 2) before ROS starts."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
import yaml

from hp_live.ros2cli import bw_line, dump_text, interface_lines, main

pytestmark = pytest.mark.ros


def test_interface_show_prints_the_definition_with_nested_types_indented() -> None:
    lines = interface_lines("hp_msgs/srv/SetSuspensionParams")
    assert "SuspensionParams params" in lines and "---" in lines and "bool success" in lines
    nested = lines.index("SuspensionParams params")
    assert lines[nested + 1].startswith("\t") and "\tStrutParams fl" in lines
    assert "\t\tfloat64 charge_pressure_pa" in lines
    assert not any(line.startswith("\t\t#") for line in lines)  # nested comments only with --all-comments
    assert any(line.startswith("\t\t#") for line in interface_lines("hp_msgs/srv/SetSuspensionParams", True, True))
    bare = interface_lines("hp_msgs/msg/StrutParams", show_comments=False)
    assert bare == ["float64 charge_pressure_pa", "float64 gas_volume_m3", "float64 orifice_diameter_m"]
    with_comments = interface_lines("hp_msgs/msg/StrutParams")
    assert with_comments[0].startswith("# ") and "" in with_comments


@pytest.mark.parametrize("argv, message", [
    (["interface", "show", "hp_msgs/StrutParams"], "Invalid name 'hp_msgs/StrutParams'. Expected three parts"),
    (["interface", "show", "hp_msgs/msg/Nope"], "Could not find the interface"),
    (["interface", "show", "no_pkg/msg/X"], "Unknown package 'no_pkg'"),
    (["topic", "pub", "/x", "std_msgs/msg/String", "{dat: 1}"], "Failed to populate field: dat: no such field"),
    (["topic", "pub", "/x", "std_msgs/msg/String", "[1]"], "The passed value needs to be a dictionary in YAML format"),
    (["topic", "pub", "/x", "std_msgs/msg/Nope"], "The message type 'std_msgs/msg/Nope' is invalid"),
    (["topic", "pub", "/x", "std_msgs/msg/String", "-r", "0"], "-r/--rate 0.0: expected a rate > 0"),
    (["topic", "pub", "/x", "std_msgs/msg/String", "--max-wait-time-secs", "2"],
     "--max-wait-time-secs option is only effective with --wait-matching-subscriptions"),
    (["topic", "pub", "/x", "std_msgs/msg/String", "--qos-profile", "sensor_data"],
     "--qos-profile (a named QoS preset (give --qos-reliability and the others)) is not supported here"),
    (["topic", "bw", "/x", "-w", "0"], "--window 0: expected an integer >= 1"),
    (["param", "load", "/n", "missing.yaml"], "parameter file missing.yaml: no such file"),
])
def test_bad_arguments_are_one_line_and_exit_2_before_ros_starts(capsys: Any, argv: list[str], message: str) -> None:
    try:
        code = main(argv)
    except SystemExit as exc:
        code = int(exc.code or 0)
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1, err


def test_param_load_reads_the_node_s_section_and_the_wildcard(tmp_path: Path, capsys: Any) -> None:
    from hp_live.ros2cli import parameters_of_file

    path = tmp_path / "p.yaml"
    path.write_text(yaml.safe_dump({"/twin/simulator": {"ros__parameters": {"duration_s": 6.0, "fl": {"x": 1}}},
                                    "/**": {"ros__parameters": {"use_sim_time": True}}}))
    names = sorted(p.name for p in parameters_of_file(str(path), "/twin/simulator", True))
    assert names == ["duration_s", "fl.x", "use_sim_time"]
    assert sorted(p.name for p in parameters_of_file(str(path), "twin/simulator", False)) == ["duration_s", "fl.x"]


def test_topic_bw_reports_as_ros2cli_does() -> None:
    assert bw_line([0.0], [100], 1.0) is None
    assert bw_line([0.0, 0.5], [100, 300], 1.0) == "400 B/s from 2 messages\n\tMessage size mean: 200 B min: 100 B max: 300 B"
    assert bw_line([0.0, 0.5], [1000, 3000], 1.0) == (
        "4.00 KB/s from 2 messages\n\tMessage size mean: 2.00 KB min: 1.00 KB max: 3.00 KB")
    assert bw_line([0.0, 1.0], [2_000_000, 2_000_000], 2.0) == (
        "2.00 MB/s from 2 messages\n\tMessage size mean: 2.00 MB min: 2.00 MB max: 2.00 MB")


def test_param_dump_is_a_parameter_file_with_dotted_names_nested() -> None:
    text = dump_text("/twin/simulator", {"fl.charge_pressure_pa": 5e6, "duration_s": 20.0, "road_class": "C",
                                         "fl.gas_volume_m3": 0.0045})
    assert yaml.safe_load(text) == {"/twin/simulator": {"ros__parameters": {
        "duration_s": 20.0, "fl": {"charge_pressure_pa": 5e6, "gas_volume_m3": 0.0045}, "road_class": "C"}}}
    assert text.startswith("/twin/simulator:\n  ros__parameters:\n    duration_s: 20.0\n")
