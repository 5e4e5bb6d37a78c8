"""Helpers shared by the tests that need filled-in ROS messages (rclpy and the built hp_msgs).

:func:`filled_message` gives a message whose every field differs from its default, the salt
making fields (and messages) differ from each other; ``wide=True`` also takes integers to
the ends of their ranges (uint64 above 2**53, negative int64), floats off round values and
strings beyond ASCII, for tests of other decoders. :func:`to_plain` turns an rclpy message
into plain Python values, shaped as tests/js/decode_mcap.mjs dumps what Foxglove decodes.
"""

from __future__ import annotations

import array
import importlib
import math
import struct
from typing import Any

#: Largest integer a JavaScript number holds exactly; Foxglove's int64/uint64 beyond it are
#: dumped as decimal strings.
JS_SAFE_INTEGER = 2**53 - 1

#: The standard message types the twin records beside hp_msgs (``hp-record``'s defaults).
STANDARD_TYPES = ("diagnostic_msgs/msg/DiagnosticArray", "sensor_msgs/msg/Imu", "rosgraph_msgs/msg/Clock")

#: Integer types by rosidl BasicType name: (minimum, maximum).
_INTEGER_RANGES = {
    "int8": (-(2**7), 2**7 - 1), "uint8": (0, 2**8 - 1), "int16": (-(2**15), 2**15 - 1),
    "uint16": (0, 2**16 - 1), "int32": (-(2**31), 2**31 - 1), "uint32": (0, 2**32 - 1),
    "int64": (-(2**63), 2**63 - 1), "uint64": (0, 2**64 - 1),
}


def _float32(value: float) -> float:
    """``value`` rounded to the nearest float32."""
    return float(struct.unpack("<f", struct.pack("<f", value))[0])


def _message_class(namespaced_type: Any) -> Any:
    module = importlib.import_module(".".join(namespaced_type.namespaces))
    return getattr(module, namespaced_type.name)


def sample_value(slot_type: Any, salt: int, wide: bool = False) -> Any:
    """A value of ``slot_type`` that differs from the field default (salt makes fields differ)."""
    from rosidl_parser import definition as d

    if isinstance(slot_type, d.BasicType):
        name = slot_type.typename
        if name == "boolean":
            return True
        if name in ("double", "long double"):
            return salt + 1.0 / 3.0 if wide else 0.25 + salt
        if name == "float":
            return _float32(salt + 1.0 / 3.0) if wide else 0.25 + salt  # exact in float32
        if name == "octet":
            return bytes([salt % 255 + 1])
        if name in ("char", "wchar"):
            return chr(ord("a") + salt % 26)
        if wide and name in _INTEGER_RANGES:
            low, high = _INTEGER_RANGES[name]
            return low + salt % 100 if low < 0 else high - salt % 100
        return salt % 100 + 1  # every integer type holds 1..100
    if isinstance(slot_type, d.AbstractGenericString):
        text = f"text-{salt} ünï ✓" if wide else f"text-{salt}"
        if isinstance(slot_type, (d.BoundedString, d.BoundedWString)) and isinstance(slot_type.maximum_size, int):
            text = text[: slot_type.maximum_size]
        return text
    if isinstance(slot_type, d.NamespacedType):
        return filled_message(_message_class(slot_type), salt, wide)
    if isinstance(slot_type, d.Array):
        return [sample_value(slot_type.value_type, salt + i, wide) for i in range(slot_type.size)]
    if isinstance(slot_type, d.AbstractSequence):
        n = 3 if wide else 2
        if isinstance(slot_type, d.BoundedSequence):
            n = min(n, int(slot_type.maximum_size))
        return [sample_value(slot_type.value_type, salt + i, wide) for i in range(n)]
    raise TypeError(f"no sample value for slot type {slot_type!r}")


def filled_message(cls: Any, salt: int = 1, wide: bool = False) -> Any:
    """An instance of ``cls`` with every field set to a non-default value."""
    msg = cls()
    for index, (field_name, slot_type) in enumerate(zip(cls.get_fields_and_field_types(), cls.SLOT_TYPES)):
        setattr(msg, field_name, sample_value(slot_type, salt + 7 * index, wide))
    return msg


def to_plain(value: Any) -> Any:
    """An rclpy message (or field value) as plain values: messages -> dicts by field name,
    arrays and sequences -> lists, ``byte`` -> int, integers beyond 2**53 -> decimal strings,
    NaN and infinities -> "NaN" / "Infinity" / "-Infinity"."""
    import numpy as np

    if hasattr(value, "get_fields_and_field_types"):
        return {name: to_plain(getattr(value, name)) for name in value.get_fields_and_field_types()}
    if isinstance(value, (bytes, bytearray)):  # rclpy's octet: bytes of length 1
        return value[0] if len(value) == 1 else list(value)
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, bool) or isinstance(value, str):
        return value
    if isinstance(value, int):
        return value if abs(value) <= JS_SAFE_INTEGER else str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "NaN"
        return value if math.isfinite(value) else ("Infinity" if value > 0 else "-Infinity")
    if isinstance(value, (list, tuple, np.ndarray, array.array)):
        return [to_plain(v) for v in value]
    raise TypeError(f"to_plain: no plain form for {type(value).__name__} {value!r}")
