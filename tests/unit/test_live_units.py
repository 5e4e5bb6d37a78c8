"""hp_live's plain parts: the bridge's topic filter and demand, YAML of messages, the layouts,
the ros2cli stand-ins' refusals of bad arguments (before ROS starts)."""

from __future__ import annotations

import json
import re
import threading
from pathlib import Path

import pytest
from nodes_support import REPO

from hp_live.bridge import Demand
from hp_live.selection import TopicFilter
from hp_live.yamlmsg import load_yaml

LAYOUTS = REPO / "ros2_ws" / "src" / "hp_live" / "layouts"
MSG_DIR = REPO / "hp_msgs" / "msg"


def test_topic_filter_defaults_allow_and_deny() -> None:
    every = TopicFilter()
    assert every.wants("/twin/ride_state") and every.wants("/clock")
    assert not every.wants("/rosout") and not every.wants("/parameter_events")
    assert not every.wants("/twin/run_episode/_action/status")  # hidden
    twin = TopicFilter(allow=r"^/twin/|^/clock$", deny=r"imu$")
    assert twin.wants("/twin/road") and twin.wants("/clock") and not twin.wants("/twin/imu")
    assert not twin.wants("/diagnostics")
    assert TopicFilter(allow="_action").wants("/twin/run_episode/_action/status")  # named: forwarded
    with pytest.raises(ValueError, match=r"allow_topics = '\[': not a regular expression"):
        TopicFilter(allow="[")
    with pytest.raises(ValueError, match=r"deny_topics = '\(imu': not a regular expression"):
        TopicFilter(deny="(imu")


def test_demand_counts_clients_per_channel_across_threads() -> None:
    demand = Demand()
    assert not demand.take_changed() and not demand.wanted(1)

    def client(cid: int) -> None:
        for _ in range(200):
            demand.subscribe(cid, 1)
            demand.unsubscribe(cid, 1)
        demand.subscribe(cid, 1)

    threads = [threading.Thread(target=client, args=(c,)) for c in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert demand.clients(1) == {0, 1, 2, 3} and demand.take_changed() and not demand.take_changed()
    for c in range(3):
        demand.unsubscribe(c, 1)
    assert demand.wanted(1) and demand.clients(1) == {3}
    demand.unsubscribe(3, 1)
    assert not demand.wanted(1) and demand.take_changed()
    demand.subscribe(9, 2)
    demand.forget_channel(2)
    assert not demand.wanted(2)


def test_yaml_reads_numbers_as_yaml_1_2() -> None:
    data = load_yaml("{a: 6.5e6, b: 1e-3, c: 2, d: .5, e: true, f: C, g: '6e6'}")
    assert data == {"a": 6.5e6, "b": 1e-3, "c": 2, "d": 0.5, "e": True, "f": "C", "g": "6e6"}
    assert isinstance(data["c"], int) and isinstance(data["a"], float)


def _fields(type_name: str) -> dict[str, str]:
    """Field name -> type of an hp_msgs message, from its .msg file."""
    out = {}
    for line in (MSG_DIR / f"{type_name}.msg").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line and "=" not in line:
            kind, name = line.split()[:2]
            out[name] = kind
    return out


@pytest.mark.parametrize("name", ["live_twin.json", "health_monitor.json"])
def test_layouts_name_real_fields_and_every_panel_they_place(name: str) -> None:
    layout = json.loads((LAYOUTS / name).read_text())
    configs = layout["configById"]
    placed: list[str] = []

    def walk(node: object) -> None:
        if isinstance(node, str):
            placed.append(node)
        else:
            assert isinstance(node, dict) and node["direction"] in ("row", "column")
            walk(node["first"])
            walk(node["second"])

    walk(layout["layout"])
    assert sorted(placed) == sorted(configs)  # every panel placed once, none missing
    types = {"/twin/ride_state": "RideState", "/twin/road": "RoadExcitation", "/twin/run_metrics": "RunMetrics",
             "/twin/strut_health": "StrutHealth"}
    paths = [p["value"] for c in configs.values() for p in c.get("paths", [])]
    paths += [c["xAxisPath"]["value"] for c in configs.values() if "xAxisPath" in c]
    checked = 0
    for path in paths:
        m = re.fullmatch(r"(/[\w/]+)\.(\w+)(?:\[(\d)\])?", path)
        assert m, path
        topic, field, index = m.groups()
        if topic in types:
            kind = _fields(types[topic])[field]  # KeyError: a field the message does not have
            assert (index is not None) == kind.endswith("[4]"), path
            checked += 1
    assert checked >= (10 if name == "live_twin.json" else 8)
    for c in configs.values():
        if "topicPath" in c:
            assert c["topicPath"] in types


def test_the_layouts_are_installed_by_setup_py() -> None:
    assert 'glob("layouts/*.json")' in (REPO / "ros2_ws/src/hp_live/setup.py").read_text()
    assert sorted(p.name for p in LAYOUTS.glob("*.json")) == ["health_monitor.json", "live_twin.json"]
    assert Path(LAYOUTS).is_dir()


@pytest.mark.parametrize("road_class", list("ABCDE"))
def test_roughness_estimate_finds_the_iso_8608_class_of_a_generated_road(road_class: str) -> None:
    from hp_sim.config import RoadConfig, RunConfig, VehicleParams
    from hp_sim.road import iso8608_road
    from hp_sim.roughness import ProfileRoughness

    k = "ABCDEFGH".index(road_class)
    mean_roughness_m3 = 16e-6 * 4.0**k  # ISO 8608: the class's geometric mean Gd(n0), n0 = 0.1 cycle/m
    for seed in (3, 4):
        profile = iso8608_road(RoadConfig(road_class=road_class, road_seed=seed, speed_m_s=20.0), VehicleParams(),
                               RunConfig(duration_s=25.0, warmup_s=0.0, step_s=1e-3))
        estimator = ProfileRoughness()
        assert estimator.estimate() is None  # nothing yet
        for z in profile.elevation_m[::10, 0]:  # every 10th sample, as the page node takes them: 0.2 m apart
            estimator.add(float(z), 0.2)
        estimate = estimator.estimate()
        assert estimate is not None
        gd, letter = estimate
        assert letter == road_class and abs(gd / mean_roughness_m3 - 1.0) < 0.15, (seed, gd, mean_roughness_m3)


def test_page_state_snapshot_corners_rms_and_plot_samples() -> None:
    import math

    from hp_live.page_state import PageState, json_safe
    from hp_sim.roughness import iso8608_class

    state = PageState()
    assert state.snapshot()["ride"] is None and state.snapshot()["corners"] == []
    for k in range(2001):  # 2 s of a 1 Hz sine of amplitude 1 m/s^2 at 1 kHz
        t = k * 1e-3
        state.add_ride_state({"header": {"stamp": {"sec": int(t), "nanosec": round((t - int(t)) * 1e9)}}, "sample_index": k,
                              "body_accel_cg_m_s2": math.sin(2 * math.pi * t), "pitch_rad": 0.0, "roll_rad": 0.0, "heave_m": 0.0,
                              "deflection_m": [0.01, 0.02, 0.03, 0.04], "gas_pressure_pa": [5e6] * 4, "strut_force_n": [1.0] * 4,
                              "wheel_dynamic_load_n": [2.0] * 4, "bump_stop_contact": [False, True, False, False]})
    snap = state.snapshot()
    assert abs(snap["ride"]["rms_body_accel_cg_m_s2"] - 1 / math.sqrt(2)) < 0.01  # RMS over the last 1 s
    assert [c["corner"] for c in snap["corners"]] == ["FL", "FR", "RL", "RR"]
    assert snap["corners"][3]["deflection_m"] == 0.04 and snap["corners"][1]["bump_stop_contact"] is True
    assert len(snap["series"]) == 2001 and state.snapshot()["series"] == []  # plot samples go out once
    assert snap["monitor"] is None
    assert [iso8608_class(x) for x in (1e-6, 31.9e-6, 32e-6, 300e-6, 1.0)] == ["A", "A", "B", "C", "H"]
    assert json_safe({"a": [float("nan"), 1.0], "b": float("inf")}) == {"a": [None, 1.0], "b": None}


@pytest.mark.ros
def test_message_yaml_round_trip_and_refusals_name_the_field() -> None:
    from hp_bag.messages import message_class
    from hp_live.yamlmsg import message_to_dict, message_to_yaml, set_message_fields
    from hp_msgs.msg import RideState
    from hp_msgs.srv import SetSuspensionParams

    msg = RideState()
    msg.header.stamp.sec, msg.header.frame_id, msg.deflection_m = 3, "body", [0.01, -0.02, 0.5e-3, 1e-9]
    text = message_to_yaml(msg)
    assert text.startswith("header:\n  stamp:\n    sec: 3\n    nanosec: 0\n  frame_id: body\nsample_index: 0\n")
    assert "deflection_m:\n- 0.01\n- -0.02\n- 0.0005\n- 1.0e-09\n" in text  # block lists, repr floats
    assert load_yaml(text) == message_to_dict(msg)
    request = set_message_fields(SetSuspensionParams.Request(), load_yaml(
        "{params: {fl: {charge_pressure_pa: 6e6, gas_volume_m3: 3.0e-3, orifice_diameter_m: 4}}}"), message_class)
    assert (request.params.fl.charge_pressure_pa, request.params.fl.orifice_diameter_m) == (6e6, 4.0)
    for values, error in (({"params": {"fl": {"charge_pressure_pa": "high"}}}, "params.fl.charge_pressure_pa = 'high': expected a number"),
                          ({"params": {"middle": {}}}, "params.middle: no such field (fields here: front, rear, fl, fr, rl, rr)"),
                          ({"params": 5}, "params: expected a mapping of field names, got 5")):
        with pytest.raises(ValueError) as info:
            set_message_fields(SetSuspensionParams.Request(), values, message_class)
        assert str(info.value) == error


@pytest.mark.ros
def test_a_request_of_the_wrong_shape_is_refused_naming_the_field() -> None:
    from rcl_interfaces.srv import GetParameters

    from hp_bag.messages import message_class
    from hp_live.yamlmsg import set_message_fields
    from hp_msgs.srv import EvaluateBatch

    assert list(set_message_fields(GetParameters.Request(), {"names": ["a", "b"]}).names) == ["a", "b"]
    for request, values, error in (
            (GetParameters.Request(), {"names": 5}, "names = 5: expected a list (sequence<string>)"),
            (GetParameters.Request(), {"names": ["a", 5]}, "names[1] = 5: expected a string"),
            (EvaluateBatch.Request(), {"designs": 5}, "designs = 5: expected a list (sequence<hp_msgs/SuspensionParams>)"),
            (EvaluateBatch.Request(), {"settings": {"road_seed": -1}}, "settings.road_seed = -1: expected an integer in "
                                                                     "[0, 18446744073709551615] (uint64)")):
        with pytest.raises(ValueError) as info:
            set_message_fields(request, values, message_class)
        assert str(info.value) == error


@pytest.mark.ros
@pytest.mark.parametrize(("argv", "error"), [
    (["param", "set", "/twin/simulator", "road_class", "[1, 2"],
     "hp-ros2: the value '[1, 2' is not YAML: expected ',' or ']', but got '<stream end>' at line 1, column 6"),
    (["service", "call", "/n/get_parameters", "rcl_interfaces/srv/GetParameters", "{names: 5}"],
     "hp-ros2: Failed to populate field: names = 5: expected a list (sequence<string>)"),
    (["service", "call", "/n/get_parameters", "rcl_interfaces/srv/GetParameters", "{names: [a"],
     "hp-ros2: the request '{names: [a' is not YAML: expected ',' or ']', but got '<stream end>' at line 1, column 11"),
    (["service", "call", "/n/x", "nopkg/srv/Nope", "{}"], "hp-ros2: The passed service type is invalid: nopkg/srv/Nope"),
    (["topic", "echo", "/twin/ride_state", "nopkg/msg/Nope"], "hp-ros2: The message type 'nopkg/msg/Nope' is invalid"),
    (["topic", "echo", "/twin/ride_state", "std_msgs/msg/Nope"], "hp-ros2: The message type 'std_msgs/msg/Nope' is invalid"),
])
def test_ros2cli_bad_arguments_are_one_line_and_exit_2_before_ros_starts(argv: list[str], error: str,
                                                                         monkeypatch: pytest.MonkeyPatch,
                                                                         capsys: pytest.CaptureFixture[str]) -> None:
    from hp_live import ros2cli

    def no_ros(*_: object) -> None:
        raise AssertionError("ROS started for arguments that were bad")

    monkeypatch.setattr(ros2cli, "Graph", no_ros)
    assert ros2cli.main(argv) == 2
    captured = capsys.readouterr()
    assert captured.err == error + "\n" and captured.out == "", captured.err


@pytest.mark.ros
def test_param_set_types_its_value_as_ros2cli_does() -> None:
    from hp_live.ros2cli import parameter_value

    def typed(text: str) -> tuple[int, object]:
        pv = parameter_value(text)
        field = {1: "bool_value", 2: "integer_value", 3: "double_value", 4: "string_value", 6: "bool_array_value",
                 7: "integer_array_value", 8: "double_array_value", 9: "string_array_value"}[pv.type]
        value = getattr(pv, field)
        return pv.type, value if pv.type < 5 else list(value)

    assert typed("true") == (1, True) and typed("3") == (2, 3) and typed("2.5e-3") == (3, 0.0025) and typed("D") == (4, "D")
    assert typed("[1, 2]") == (7, [1, 2]) and typed("[1, 2.5]") == (8, [1.0, 2.5]) and typed("[a, b]") == (9, ["a", "b"])
    assert typed("[true, false]") == (6, [True, False]) and typed("{a: 1}") == (4, "{a: 1}") and typed("[1, a]") == (4, "[1, a]")
