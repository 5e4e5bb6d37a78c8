"""hp_msgs: every interface type round-trips through rclpy's CDR serialisation, and the
definitions follow the project's conventions (Header on stamped messages, SI unit-suffixed
float fields, fixed FL/FR/RL/RR corner arrays)."""

from __future__ import annotations

import importlib
import re
from pathlib import Path
from typing import Any

import pytest
from msgs_support import filled_message

pytestmark = pytest.mark.ros

HP_MSGS_SRC = Path(__file__).resolve().parents[2] / "hp_msgs"

#: Messages published on topics (they carry a std_msgs/Header first).
STAMPED = {"RoadExcitation", "RideState", "RunMetrics", "OptimizerProgress", "StrutHealth"}

#: Suffixes that name a field's SI unit.
UNIT_SUFFIXES = ("_pa", "_m3", "_m", "_m_s", "_m_s2", "_rad", "_rad_s", "_n", "_s", "_hz", "_j", "_kg", "_k")

#: Float fields that are dimensionless by design, or whose unit another field names.
DIMENSIONLESS = {
    "objective", "fitness", "best_fitness", "progress_fraction", "tyre_lift_off_fraction",
    "population_fitness_min", "population_fitness_mean",
    "population_fitness_max", "population_fitness_std",
    "value", "limit", "margin",  # ConstraintResult: the unit is in its 'unit' field
    "diagonal_load_skew", "diagonal_load_skew_std", "diagonal_load_skew_predicted",  # StrutHealth: a load ratio
}


def _differs(a: Any, b: Any) -> bool:
    try:
        return bool(a != b)
    except ValueError:  # numpy arrays: elementwise comparison
        return bool((a != b).any())


def test_every_source_interface_is_built() -> None:
    """Each .msg/.srv/.action file of hp_msgs/ has a generated class (the build is current)."""
    files = sorted(HP_MSGS_SRC.glob("msg/*.msg")) + sorted(HP_MSGS_SRC.glob("srv/*.srv")) + sorted(
        HP_MSGS_SRC.glob("action/*.action")
    )
    n_msg, n_srv, n_action = (sum(1 for f in files if f.suffix == s) for s in (".msg", ".srv", ".action"))
    assert (n_msg, n_srv, n_action) >= (8, 3, 1), "hp_msgs lost some of its interfaces"
    for path in files:
        module = importlib.import_module(f"hp_msgs.{path.parent.name}")
        assert hasattr(module, path.stem), f"{path.name} has no generated class: rebuild (hp-twin bootstrap)"


def test_serialise_round_trip(hp_msgs_type: str, hp_msgs_class: Any) -> None:
    from rclpy.serialization import deserialize_message, serialize_message

    type_name, cls = hp_msgs_type, hp_msgs_class
    msg = filled_message(cls)
    default = cls()
    for field_name in cls.get_fields_and_field_types():
        assert _differs(getattr(msg, field_name), getattr(default, field_name)), (
            f"{type_name}.{field_name}: the sample equals the default, the round trip would prove nothing"
        )
    data = serialize_message(msg)
    assert isinstance(data, bytes) and len(data) > 0
    back = deserialize_message(data, cls)
    assert back == msg
    if cls.get_fields_and_field_types():
        assert back != default
    # (Re-serialising need not give the same bytes: CDR alignment padding is not zeroed.)
    assert deserialize_message(serialize_message(back), cls) == msg


def test_corner_arrays_are_fixed_length_four() -> None:
    from hp_msgs.msg import RideState

    # rclpy checks field values only with check_fields=True or ROS_PYTHON_CHECK_FIELDS=1
    # (hp-twin test sets it); unchecked, a 3-element array serialises a garbage 4th corner.
    state = RideState(check_fields=True)
    assert len(state.deflection_m) == 4
    state.deflection_m = [0.01, -0.02, 0.03, -0.04]
    assert list(state.deflection_m) == [0.01, -0.02, 0.03, -0.04]
    with pytest.raises(AssertionError, match="length 4"):
        state.deflection_m = [0.0, 0.0, 0.0]
    with pytest.raises(AssertionError, match="length 4"):
        state.bump_stop_contact = [True] * 5


def test_run_settings_default_means_simulator_defaults() -> None:
    """A default RunSettings asks for every default: zero numbers, empty strings, warm-up < 0."""
    from hp_msgs.msg import RunSettings

    settings = RunSettings()
    assert settings.duration_s == 0.0 and settings.step_s == 0.0 and settings.speed_m_s == 0.0
    assert settings.warmup_s < 0.0
    assert settings.road_class == "" and settings.vehicle_preset == ""


def test_float_fields_name_their_unit(hp_msgs_type: str, hp_msgs_class: Any) -> None:
    type_name, cls = hp_msgs_type, hp_msgs_class
    for field_name, field_type in cls.get_fields_and_field_types().items():
        if re.match(r"^(sequence<)?(double|float)(\[\d+\])?>?$", field_type) is None:
            continue
        assert field_name.endswith(UNIT_SUFFIXES) or field_name in DIMENSIONLESS, (
            f"{type_name}.{field_name} ({field_type}) names no SI unit suffix {UNIT_SUFFIXES}"
        )


@pytest.mark.parametrize("name", sorted(STAMPED))
def test_stamped_messages_start_with_header(name: str) -> None:
    module = importlib.import_module("hp_msgs.msg")
    fields = list(getattr(module, name).get_fields_and_field_types().items())
    assert fields[0] == ("header", "std_msgs/Header")


def test_corner_order_is_documented_where_corner_arrays_are() -> None:
    with_corners = []
    for path in sorted(HP_MSGS_SRC.glob("*/*.*")):
        if path.suffix not in (".msg", ".srv", ".action"):
            continue
        text = path.read_text()
        if re.search(r"^\s*\w+\[4\]\s", text, re.MULTILINE):
            with_corners.append(path.name)
            assert "FL, FR, RL, RR" in text, f"{path.name} has [4] corner arrays but no corner order comment"
    assert set(with_corners) == {"RoadExcitation.msg", "RideState.msg", "RunMetrics.msg", "StrutHealth.msg"}


def test_every_field_has_a_comment() -> None:
    """Every field line of a .msg/.srv/.action is preceded by a comment or carries one."""
    for path in sorted(HP_MSGS_SRC.glob("*/*.*")):
        if path.suffix not in (".msg", ".srv", ".action"):
            continue
        previous = ""
        for number, raw in enumerate(path.read_text().splitlines(), start=1):
            line = raw.strip()
            if line and not line.startswith("#") and line != "---":
                has_comment = "#" in line or previous.startswith("#") or _is_field(previous)
                assert has_comment, f"{path.name}:{number}: field without a comment: {line!r}"
            previous = line


def _is_field(line: str) -> bool:
    # A field directly under another field shares that field's comment block.
    return bool(line) and not line.startswith("#") and line != "---"
