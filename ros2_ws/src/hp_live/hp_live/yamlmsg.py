"""ROS messages to and from YAML the way ros2cli prints and reads them (no rosidl_runtime_py here).

* :func:`message_to_yaml`: what ``ros2 topic echo`` prints for one message: the fields in
  their declared order, nested messages as mappings, arrays as block lists, strings and
  arrays longer than ``truncate_length`` cut with ``...`` (ros2cli's default 128), floats
  in Python's repr;
* :func:`set_message_fields`: fill a message from the mapping of a YAML text such as
  ``ros2 service call`` takes (``"{params: {fl: {charge_pressure_pa: 6.0e6}}}"``): nested
  mappings fill nested messages, lists of mappings fill sequences of messages; an unknown
  field, or a value of another type than its field's (a number for a list of strings, an
  integer out of the field's range, a list of the wrong length), is a ValueError naming it.

Duck-typed on the generated classes (``get_fields_and_field_types``), so it imports no ROS;
the element class of a sequence of messages is found with ``message_class``.
"""

from __future__ import annotations

import re
import sys
from collections.abc import Callable, Mapping
from typing import Any

import yaml

__all__ = ["TRUNCATE_LENGTH", "load_yaml", "message_to_dict", "message_to_yaml", "set_message_fields"]

#: ros2cli's default ``--truncate-length``.
TRUNCATE_LENGTH = 128


def _is_message(value: Any) -> bool:
    return hasattr(value, "get_fields_and_field_types")


def _plain(value: Any, truncate: int | None) -> Any:
    if _is_message(value):
        return message_to_dict(value, truncate)
    if hasattr(value, "tolist") and not isinstance(value, (int, float)):  # numpy arrays and scalars
        value = value.tolist()
    if isinstance(value, (bytes, bytearray)):
        value = list(value)
    if isinstance(value, (list, tuple)) or type(value).__name__ == "array":
        items = [_plain(v, truncate) for v in value]
        if truncate is not None and len(items) > truncate:
            return [*items[:truncate], "..."]
        return items
    if isinstance(value, str) and truncate is not None and len(value) > truncate:
        return value[:truncate] + "..."
    return value


def message_to_dict(msg: Any, truncate: int | None = TRUNCATE_LENGTH) -> dict[str, Any]:
    """The message as nested dicts and lists, fields in declared order."""
    return {name: _plain(getattr(msg, name), truncate) for name in msg.get_fields_and_field_types()}


def message_to_yaml(msg: Any, truncate: int | None = TRUNCATE_LENGTH) -> str:
    """One message as ``ros2 topic echo`` prints it (without the ``---`` line)."""
    return yaml.dump(message_to_dict(msg, truncate), allow_unicode=True, width=sys.maxsize, default_flow_style=False,
                     sort_keys=False)


class _Yaml12Loader(yaml.SafeLoader):
    """SafeLoader with YAML 1.2 floats: ``6.5e6`` and ``1e-3`` are numbers (YAML 1.1 reads strings)."""


_Yaml12Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?$|^[-+]?\.(?:inf|Inf|INF)$|^\.(?:nan|NaN|NAN)$"),
    list("-+0123456789."),
)


def load_yaml(text: str) -> Any:
    """``text`` as YAML with YAML 1.2 numbers (integers stay integers)."""
    return yaml.load(text, Loader=_Yaml12Loader)


_ELEMENT = re.compile(r"^(?:sequence<([\w/]+)(?:, \d+)?>|([\w/]+)\[\d*\])$")


def _element_class(type_text: str, message_class: Callable[[str], Any]) -> Any:
    """The class of the elements of a sequence/array-of-messages field type, or None."""
    m = _ELEMENT.match(type_text)
    name = m and (m.group(1) or m.group(2))
    if not name or "/" not in name:
        return None
    package, _, rest = name.partition("/")
    return message_class(f"{package}/msg/{rest}")


_INTEGERS = {"octet": (0, 2**8 - 1), "char": (0, 2**8 - 1), "byte": (0, 2**8 - 1), "uint8": (0, 2**8 - 1),
             "int8": (-(2**7), 2**7 - 1), "uint16": (0, 2**16 - 1), "int16": (-(2**15), 2**15 - 1),
             "uint32": (0, 2**32 - 1), "int32": (-(2**31), 2**31 - 1), "uint64": (0, 2**64 - 1),
             "int64": (-(2**63), 2**63 - 1)}
_FLOATS = {"float", "double", "long double"}
_SEQUENCE = re.compile(r"^sequence<(.+?)(?:, (\d+))?>$")
_ARRAY = re.compile(r"^(.+)\[(\d+)\]$")
_STRING = re.compile(r"^w?string(?:<(\d+)>)?$")


def _checked(type_text: str, value: Any, path: str) -> Any:
    """``value`` for a field of ROS type ``type_text`` (``double``, ``sequence<string>``,
    ``int32[4]``, ...), converted where a ROS setter would (int -> float); ValueError when it
    cannot be one."""
    seq, arr = _SEQUENCE.match(type_text), _ARRAY.match(type_text)
    if seq or arr:
        element, size = (seq.group(1), seq.group(2)) if seq else (arr.group(1), arr.group(2))  # type: ignore[union-attr]
        if element in ("octet", "byte", "uint8", "char") and isinstance(value, (bytes, bytearray)):
            value = list(value)
        if not isinstance(value, list):
            raise ValueError(f"{path} = {value!r}: expected a list ({type_text})")
        if size is not None and (len(value) != int(size) if arr else len(value) > int(size)):
            raise ValueError(f"{path}: {len(value)} items, expected {'exactly' if arr else 'at most'} {size} ({type_text})")
        return [_checked(element, v, f"{path}[{i}]") for i, v in enumerate(value)]
    if type_text == "boolean":
        if not isinstance(value, bool):
            raise ValueError(f"{path} = {value!r}: expected true or false")
    elif type_text in _FLOATS:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{path} = {value!r}: expected a number")
        value = float(value)
    elif type_text in _INTEGERS:
        lo, hi = _INTEGERS[type_text]
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"{path} = {value!r}: expected an integer")
        if not lo <= value <= hi:
            raise ValueError(f"{path} = {value!r}: expected an integer in [{lo}, {hi}] ({type_text})")
    elif (string := _STRING.match(type_text)) is not None:
        if not isinstance(value, str):
            raise ValueError(f"{path} = {value!r}: expected a string")
        if string.group(1) is not None and len(value) > int(string.group(1)):
            raise ValueError(f"{path}: {len(value)} characters, expected at most {string.group(1)} ({type_text})")
    return value


def set_message_fields(msg: Any, values: Mapping[str, Any], message_class: Callable[[str], Any] | None = None,
                       where: str = "") -> Any:
    """Fill ``msg`` from ``values`` (see the module docstring); returns ``msg``."""
    if not isinstance(values, Mapping):
        raise ValueError(f"{where or 'message'}: expected a mapping of field names, got {values!r}")
    fields = msg.get_fields_and_field_types()
    for name, value in values.items():
        path = f"{where}.{name}" if where else str(name)
        if name not in fields:
            raise ValueError(f"{path}: no such field (fields here: {', '.join(fields)})")
        current = getattr(msg, name)
        if _is_message(current):
            set_message_fields(current, value, message_class, path)
            continue
        element = _element_class(fields[name], message_class) if message_class and isinstance(value, list) else None
        if element is not None:
            value = [set_message_fields(element(), v, message_class, f"{path}[{i}]") for i, v in enumerate(value)]
        else:
            value = _checked(fields[name], value, path)
        try:
            setattr(msg, name, value)
        except (TypeError, ValueError, AssertionError) as exc:
            raise ValueError(f"{path} = {value!r}: {exc}") from None
    return msg
