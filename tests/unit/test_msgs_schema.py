"""Full ``ros2msg`` schema text (with dependencies) for MCAP, from hp_bag.schema.

The text must be rosbag2's, byte for byte (Foxglove finds a field's type by the exact name
of a ``MSG:`` block). Checked against hand-built ament prefixes (pure Python, exact expected
text, including rosbag2's own test case), against the installed sensor_msgs/Imu and
diagnostic_msgs/DiagnosticArray (expected text assembled here from the .msg files in
rosbag2's order), and for every hp_msgs type against the built workspace, cross-checked
with the generated rclpy classes (dependency closure), with Foxglove's name rule, and with
an independent parser (rosbags) that must read the text and decode rclpy's CDR bytes with it.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import pytest

from hp_bag.schema import (
    DELIMITER,
    SchemaError,
    field_type_dependencies,
    parse_interface_name,
    read_definition,
    ros2msg_schema,
    split_ros2msg_schema,
)

HP_MSGS_SRC = Path(__file__).resolve().parents[2] / "hp_msgs"


# --------------------------------------------------------------------- synthetic prefixes
def make_prefix(root: Path, packages: dict[str, dict[str, str]]) -> Path:
    """An install prefix with an ament index: ``{pkg: {"msg/Type.msg": text, ...}}``."""
    index = root / "share" / "ament_index" / "resource_index" / "packages"
    index.mkdir(parents=True, exist_ok=True)
    for package, files in packages.items():
        (index / package).write_text("")
        for relative, text in files.items():
            path = root / "share" / package / relative
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text)
    return root


OUTER = (
    "# outer\nstd_like/Stamp stamp\nInner[] inners\nstring<=8 tag\nint32 K=3\nfloat64[4] corners_m\n"
    "demo_msgs/Inner[<=2] more\n"
)
INNER = "std_like/msg/Stamp first\nstd_like/Stamp again\nuint8[<=2] small\n"
STAMP = "# a time\nint32 sec\nuint32 nanosec\n"


@pytest.fixture
def prefix(tmp_path: Path) -> Path:
    return make_prefix(
        tmp_path / "install",
        {
            "demo_msgs": {
                "msg/Outer.msg": OUTER,
                "msg/Inner.msg": INNER,
                "msg/Loop.msg": "demo_msgs/Back back\n",
                "msg/Back.msg": "Loop[] loops\n",
                "srv/Ask.srv": "Inner question\n---\nbool ok\nstring reason\n",
                "action/Go.action": "float64 target_m\n---\nbool done\n---\nfloat64 progress_fraction\n",
            },
            "std_like": {"msg/Stamp.msg": STAMP},
        },
    )


def block(name: str, text: str) -> str:
    """One dependency block of a ros2msg schema, as rosbag2 appends it."""
    return f"\n{DELIMITER}\nMSG: {name}\n{text}"


def test_dependencies_are_spelled_as_the_fields_and_sorted() -> None:
    # a bare name gets the file's package (no /msg/); each spelling is its own entry, once
    assert field_type_dependencies(OUTER, "demo_msgs") == ["demo_msgs/Inner", "std_like/Stamp"]
    assert field_type_dependencies(INNER, "demo_msgs") == ["std_like/Stamp", "std_like/msg/Stamp"]
    assert field_type_dependencies("# only a comment\n\nint64 A=1\nstring<=3 s\n", "x") == []
    assert field_type_dependencies("wstring w\n", "x") == []  # rosbag2 would look for x/wstring
    # std::set order is byte order: upper case, then '_', then lower case
    text = "p/b b\np/_a a\np/B c\n  p/a[3] d # indented\n"
    assert field_type_dependencies(text, "x") == ["p/B", "p/_a", "p/a", "p/b"]


def test_rosbag2s_own_expected_text(tmp_path: Path) -> None:
    """rosbag2_cpp's test_local_message_definition_source.cpp, can_find_msg_deps."""
    prefix = make_prefix(tmp_path / "install", {"rosbag2_test_msgdefs": {
        "msg/ComplexMsg.msg": "rosbag2_test_msgdefs/BasicMsg b\n", "msg/BasicMsg.msg": "float32 c\n"}})
    assert ros2msg_schema("rosbag2_test_msgdefs/ComplexMsg", [prefix]) == (
        "rosbag2_test_msgdefs/BasicMsg b\n"
        "\n"
        "================================================================================\n"
        "MSG: rosbag2_test_msgdefs/BasicMsg\n"
        "float32 c\n"
    )


def test_schema_text_is_depth_first_in_sorted_order(prefix: Path) -> None:
    schema = ros2msg_schema("demo_msgs/msg/Outer", [prefix])
    # Inner's own dependencies come right after it, before the root's next one (std_like/Stamp,
    # already written by then); the two spellings of Stamp are two blocks, as in rosbag2.
    expected = (
        OUTER
        + block("demo_msgs/Inner", INNER)
        + block("std_like/Stamp", STAMP)
        + block("std_like/msg/Stamp", STAMP)
    )
    assert schema == expected
    root, deps = split_ros2msg_schema(schema)
    assert root == OUTER
    assert deps == {"demo_msgs/Inner": INNER, "std_like/Stamp": STAMP, "std_like/msg/Stamp": STAMP}


def test_short_name_means_msg_namespace(prefix: Path) -> None:
    assert ros2msg_schema("demo_msgs/Outer", [prefix]) == ros2msg_schema("demo_msgs/msg/Outer", [prefix])


def test_cycle_terminates_and_lists_each_block_once(prefix: Path) -> None:
    schema = ros2msg_schema("demo_msgs/msg/Loop", [prefix])
    root, deps = split_ros2msg_schema(schema)
    assert root == "demo_msgs/Back back\n"
    # rosbag2 does not count the root as written, so it comes once more as a block
    assert list(deps) == ["demo_msgs/Back", "demo_msgs/Loop"]


def test_service_and_action_parts_are_their_sections(prefix: Path) -> None:
    assert read_definition("demo_msgs/srv/Ask_Request", [prefix]) == "Inner question\n"
    assert read_definition("demo_msgs/srv/Ask_Response", [prefix]) == "bool ok\nstring reason\n"
    assert read_definition("demo_msgs/action/Go_Goal", [prefix]) == "float64 target_m\n"
    assert read_definition("demo_msgs/action/Go_Result", [prefix]) == "bool done\n"
    assert read_definition("demo_msgs/action/Go_Feedback", [prefix]) == "float64 progress_fraction\n"
    _, deps = split_ros2msg_schema(ros2msg_schema("demo_msgs/srv/Ask_Request", [prefix]))
    assert list(deps) == ["demo_msgs/Inner", "std_like/Stamp", "std_like/msg/Stamp"]  # bare name = pkg/Name


def test_first_prefix_in_the_path_wins(tmp_path: Path, prefix: Path) -> None:
    overlay = make_prefix(tmp_path / "overlay", {"std_like": {"msg/Stamp.msg": "int64 nanoseconds\n"}})
    _, deps = split_ros2msg_schema(ros2msg_schema("demo_msgs/msg/Outer", [overlay, prefix]))
    assert deps["std_like/Stamp"] == deps["std_like/msg/Stamp"] == "int64 nanoseconds\n"


def test_prefixes_default_to_ament_prefix_path(prefix: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("AMENT_PREFIX_PATH", f"/nonexistent/prefix:{prefix}")
    assert ros2msg_schema("demo_msgs/msg/Outer").startswith(OUTER)


def test_unknown_package_names_it_and_the_prefixes(prefix: Path) -> None:
    with pytest.raises(SchemaError, match=r"'nope_msgs'.*install"):
        ros2msg_schema("nope_msgs/msg/Thing", [prefix])


def test_missing_dependency_file_is_reported(tmp_path: Path) -> None:
    broken = make_prefix(tmp_path / "broken", {"a_msgs": {"msg/A.msg": "a_msgs/Missing m\n"}})
    with pytest.raises(SchemaError, match=r"a_msgs/msg/Missing.*Missing\.msg"):
        ros2msg_schema("a_msgs/msg/A", [broken])


@pytest.mark.parametrize(
    "bad", ["", "Outer", "demo_msgs/srv/Ask", "demo_msgs/action/Go_Request", "a/b/c/d", "9pkg/Type"]
)
def test_malformed_type_names_are_rejected(bad: str) -> None:
    with pytest.raises(SchemaError, match="type name"):
        parse_interface_name(bad)


def test_split_rejects_a_repeated_dependency() -> None:
    text = f"int32 a\n\n{DELIMITER}\nMSG: p/msg/T\nint32 b\n\n{DELIMITER}\nMSG: p/msg/T\nint32 b\n"
    with pytest.raises(SchemaError, match="twice"):
        split_ros2msg_schema(text)


# --------------------------------------------------------------------- the built hp_msgs
def _class_closure(cls: Any) -> set[str]:
    """Message types reachable from an rclpy class's fields (its SLOT_TYPES), as ``pkg/msg/Type``."""
    import importlib

    from rosidl_parser import definition as d

    found: set[str] = set()
    stack = [cls]
    while stack:
        for slot in stack.pop().SLOT_TYPES:
            if isinstance(slot, d.AbstractNestedType):
                slot = slot.value_type  # arrays and sequences: their element type
            if not isinstance(slot, d.NamespacedType):
                continue
            full = "/".join([*slot.namespaces, slot.name])
            if full not in found:
                found.add(full)
                stack.append(getattr(importlib.import_module(".".join(slot.namespaces)), slot.name))
    return found


def _source_text(type_name: str) -> str:
    """The type's definition read straight from the repository's hp_msgs/ sources."""
    _, namespace, name = type_name.split("/")
    if namespace == "msg":
        return (HP_MSGS_SRC / "msg" / f"{name}.msg").read_text()
    stem, _, part = name.rpartition("_")
    text = (HP_MSGS_SRC / namespace / f"{stem}.{namespace}").read_text()
    sections = re.split(r"^---[ \t]*\n", text, flags=re.MULTILINE)
    order = {"Request": 0, "Response": 1, "Goal": 0, "Result": 1, "Feedback": 2}
    return sections[order[part]]


def _complex_field_types(text: str) -> list[str]:
    """Non-primitive field types of one definition, as written (a plain line parser)."""
    primitive = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
                 "int32", "uint32", "int64", "uint64", "string", "wstring"}
    found = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            base = re.split(r"[\[<]", line.split()[0], maxsplit=1)[0]
            if base not in primitive:
                found.append(base)
    return found


@pytest.mark.ros
def test_hp_msgs_schema_structure(hp_msgs_type: str, hp_msgs_class: Any) -> None:
    schema = ros2msg_schema(hp_msgs_type)
    root, deps = split_ros2msg_schema(schema)
    assert root == _source_text(hp_msgs_type)
    # Every dependency exactly once: as many MSG lines as distinct names, each after a delimiter.
    msg_lines = re.findall(r"^MSG: (\S+)$", schema, flags=re.MULTILINE)
    assert len(msg_lines) == len(set(msg_lines)) == len(deps)
    assert schema.count(f"\n{DELIMITER}\nMSG: ") == len(deps)
    full_names = {str(parse_interface_name(name)) for name in deps}
    assert len(full_names) == len(deps)  # hp_msgs and its dependencies spell each type one way
    assert full_names == _class_closure(hp_msgs_class)
    for name, text in deps.items():
        assert text == read_definition(name)
    # Foxglove's rule: a qualified field type is a block's name exactly, a bare one is the
    # enclosing block's package + name (the root's package is the type's own).
    for block_name, text in [(hp_msgs_type, root), *deps.items()]:
        package = block_name.split("/", 1)[0]
        for field_type in _complex_field_types(text):
            assert (field_type if "/" in field_type else f"{package}/{field_type}") in deps, (block_name, field_type)


@pytest.mark.ros
def test_ride_state_schema_recurses_into_header_time() -> None:
    _, deps = split_ros2msg_schema(ros2msg_schema("hp_msgs/msg/RideState"))
    assert list(deps) == ["std_msgs/Header", "builtin_interfaces/Time"]
    assert "builtin_interfaces/Time stamp" in deps["std_msgs/Header"]


@pytest.mark.ros
def test_run_metrics_schema_lists_nested_types_once_in_rosbag2_order() -> None:
    _, deps = split_ros2msg_schema(ros2msg_schema("hp_msgs/msg/RunMetrics"))
    # root: ConstraintResult, RunSettings, SuspensionParams (-> StrutParams), std_msgs/Header (-> Time)
    assert list(deps) == [
        "hp_msgs/ConstraintResult", "hp_msgs/RunSettings", "hp_msgs/SuspensionParams",
        "hp_msgs/StrutParams", "std_msgs/Header", "builtin_interfaces/Time",
    ]


def _installed_msg(type_name: str) -> str:
    """A .msg file read through ament_index_python (not through hp_bag.schema)."""
    from ament_index_python.packages import get_package_share_directory

    package, name = type_name.split("/")
    return (Path(get_package_share_directory(package)) / "msg" / f"{name}.msg").read_text()


#: rosbag2's block order, worked out by hand from its algorithm: each text's field types
#: as spelled, sorted, depth first, each once; e.g. Imu's fields give Quaternion, Vector3
#: (used three times), std_msgs/Header, and Header's own field gives Time.
ROSBAG2_ORDER = {
    "sensor_msgs/msg/Imu": [
        "geometry_msgs/Quaternion", "geometry_msgs/Vector3", "std_msgs/Header", "builtin_interfaces/Time",
    ],
    "diagnostic_msgs/msg/DiagnosticArray": [  # bare DiagnosticStatus, KeyValue: this package's
        "diagnostic_msgs/DiagnosticStatus", "diagnostic_msgs/KeyValue", "std_msgs/Header", "builtin_interfaces/Time",
    ],
}


@pytest.mark.ros
@pytest.mark.parametrize("type_name", sorted(ROSBAG2_ORDER))
def test_exact_text_of_standard_types(type_name: str) -> None:
    package, _, name = type_name.split("/")
    expected = _installed_msg(f"{package}/{name}") + "".join(
        block(dep, _installed_msg(dep)) for dep in ROSBAG2_ORDER[type_name])
    schema = ros2msg_schema(type_name)
    assert schema == expected
    # the blank lines: one before each delimiter (two after DiagnosticStatus.msg's own blank end)
    assert schema.count(f"\n\n{DELIMITER}\nMSG: ") == 4 and not schema.endswith("\n\n")
    if type_name.endswith("DiagnosticArray"):
        assert f"\n\n\n{DELIMITER}\nMSG: diagnostic_msgs/KeyValue\n" in schema


@pytest.mark.ros
def test_rosbags_parses_every_hp_msgs_schema(hp_msgs_type: str, hp_msgs_class: Any) -> None:
    from rosbags.typesys import get_types_from_msg

    schema = ros2msg_schema(hp_msgs_type)
    types = get_types_from_msg(schema, hp_msgs_type)
    _, deps = split_ros2msg_schema(schema)
    assert {str(parse_interface_name(name)) for name in deps} <= set(types)  # rosbags says pkg/msg/Type
    short = hp_msgs_type.rsplit("/", 1)[1]
    (root_key,) = [k for k in types if k.endswith("/" + short)]  # rosbags renames srv/action parts
    _, fields = types[root_key][:2]
    assert [name for name, _ in fields] == list(hp_msgs_class.get_fields_and_field_types())


@pytest.mark.ros
@pytest.mark.parametrize("type_name", ["hp_msgs/msg/RideState", "hp_msgs/msg/RunMetrics", "hp_msgs/msg/OptimizerProgress"])
def test_schema_decodes_rclpy_bytes_in_rosbags(type_name: str) -> None:
    """The schema alone (as an MCAP reader has it) decodes what rclpy serialised."""
    from diagnostic_msgs.msg import KeyValue
    from rclpy.serialization import serialize_message
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    from hp_msgs import msg as hp

    msg = getattr(hp, type_name.rsplit("/", 1)[1])()
    msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id = 12, 345_000_000, "base_link"
    if type_name.endswith("RideState"):
        msg.sample_index = 2**40 + 3
        msg.deflection_m = [0.011, -0.012, 0.013, -0.014]
        msg.bump_stop_contact = [False, True, False, True]
        msg.pitch_rad = -0.02
    elif type_name.endswith("RunMetrics"):
        msg.params.rear.orifice_diameter_m = 3.69e-3
        msg.settings.road_class = "C"
        msg.constraints = [hp.ConstraintResult(name="max_abs_roll", unit="rad", value=0.05, limit=0.1047, margin=0.0547, satisfied=True)]
        msg.rms_wheel_dynamic_load_n = [8850.0, 9100.0, 10500.0, 9900.0]
        msg.objective = 0.87
    else:
        msg.algorithm = "koa"
        msg.settings = [KeyValue(key="population_size", value="20"), KeyValue(key="seed", value="1")]
        msg.best_params.front.charge_pressure_pa = 7.0e6
        msg.best_fitness = 0.41
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(ros2msg_schema(type_name), type_name))
    decoded = store.deserialize_cdr(serialize_message(msg), type_name)
    assert decoded.header.stamp.sec == 12 and decoded.header.stamp.nanosec == 345_000_000
    assert decoded.header.frame_id == "base_link"
    if type_name.endswith("RideState"):
        assert decoded.sample_index == 2**40 + 3
        assert list(decoded.deflection_m) == [0.011, -0.012, 0.013, -0.014]
        assert list(decoded.bump_stop_contact) == [False, True, False, True]
        assert decoded.pitch_rad == -0.02
    elif type_name.endswith("RunMetrics"):
        assert decoded.params.rear.orifice_diameter_m == 3.69e-3
        assert decoded.settings.road_class == "C" and decoded.settings.warmup_s == -1.0
        assert [(c.name, c.margin, c.satisfied) for c in decoded.constraints] == [("max_abs_roll", 0.0547, True)]
        assert list(decoded.rms_wheel_dynamic_load_n) == [8850.0, 9100.0, 10500.0, 9900.0]
        assert decoded.objective == 0.87
    else:
        assert decoded.algorithm == "koa"
        assert [(kv.key, kv.value) for kv in decoded.settings] == [("population_size", "20"), ("seed", "1")]
        assert decoded.best_params.front.charge_pressure_pa == 7.0e6 and decoded.best_fitness == 0.41
