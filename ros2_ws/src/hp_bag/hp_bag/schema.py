"""Self-describing ``ros2msg`` schema text for ROS 2 message types, with no rclpy.

An MCAP file in the ROS 2 profile stores, for every channel's type, the complete message
definition in the ``ros2msg`` encoding (the format rosbag2 writes):

* the type's own ``.msg`` text first, as it is in the file;
* then every type it depends on, recursively, exactly once each, every one preceded by a
  line of 80 ``=`` and a line ``MSG: pkg/msg/Type``.

The ``.msg`` files are found through the ament resource index, the way ROS 2 tools find
them: a package ``pkg`` is installed under the first prefix ``P`` of ``AMENT_PREFIX_PATH``
that has the marker file ``P/share/ament_index/resource_index/packages/pkg``, and its
interface files are ``P/share/pkg/msg/Type.msg``, ``P/share/pkg/srv/Type.srv`` and
``P/share/pkg/action/Type.action``. This module reads that index itself, so it works in
any Python process whose ``AMENT_PREFIX_PATH`` is set (``ros2_ws/env.sh`` sets it).

Besides ``pkg/msg/Type``, the parts of services and actions have schemas too, named like
rclpy's generated classes: ``pkg/srv/Name_Request``, ``pkg/srv/Name_Response``,
``pkg/action/Name_Goal``, ``pkg/action/Name_Result``, ``pkg/action/Name_Feedback``; their
text is the section of the ``.srv`` / ``.action`` file between its ``---`` separators.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

__all__ = [
    "DELIMITER",
    "SchemaError",
    "InterfaceName",
    "parse_interface_name",
    "ament_prefixes",
    "find_package_share",
    "read_definition",
    "field_type_dependencies",
    "ros2msg_schema",
    "split_ros2msg_schema",
    "type_description_hash",
]

#: The line that separates the definitions in a ``ros2msg`` schema (80 ``=``).
DELIMITER = "=" * 80

#: Built-in field types of the ROS 2 interface language (no dependency).
PRIMITIVE_TYPES = frozenset(
    {
        "bool", "byte", "char", "float32", "float64",
        "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64",
        "string", "wstring",
    }
)

#: Sections of a .srv / .action file, in file order, by the suffix of the part's name.
_SECTIONS = {
    "srv": ("Request", "Response"),
    "action": ("Goal", "Result", "Feedback"),
}
_EXTENSIONS = {"msg": ".msg", "srv": ".srv", "action": ".action"}
_NAME = r"[A-Za-z][A-Za-z0-9_]*"
_FULL_NAME_RE = re.compile(rf"^({_NAME})/(msg|srv|action)/({_NAME})$")
_SHORT_NAME_RE = re.compile(rf"^({_NAME})/({_NAME})$")
_SEPARATOR_RE = re.compile(r"^---[ \t]*$", re.MULTILINE)
#: Largest nesting of message types followed before giving up (a cycle guard).
MAX_DEPTH = 64


class SchemaError(ValueError):
    """A type name that is malformed, or whose definition cannot be found or read."""


@dataclass(frozen=True)
class InterfaceName:
    """A parsed type name ``package/namespace/name`` (namespace ``msg``, ``srv`` or ``action``).

    For a part of a service or action, ``name`` keeps the part suffix (``EvaluateBatch_Request``)
    and ``file_stem`` / ``section`` say where its text is.
    """

    package: str
    namespace: str
    name: str

    def __str__(self) -> str:
        return f"{self.package}/{self.namespace}/{self.name}"

    @property
    def file_stem(self) -> str:
        """Stem of the interface file that holds this type's text."""
        if self.namespace == "msg":
            return self.name
        return self.name.rsplit("_", 1)[0]

    @property
    def section(self) -> int | None:
        """Index of this type's ``---`` section in its file, or None for a whole .msg."""
        if self.namespace == "msg":
            return None
        return _SECTIONS[self.namespace].index(self.name.rsplit("_", 1)[1])


def parse_interface_name(type_name: str, *, context_package: str | None = None) -> InterfaceName:
    """Parse ``pkg/msg/Type``, ``pkg/Type`` (a message), or a bare ``Type`` of ``context_package``.

    Raises SchemaError naming the value and the accepted forms.
    """
    text = type_name.strip()
    match = _FULL_NAME_RE.match(text)
    if match:
        package, namespace, name = match.groups()
        if namespace != "msg":
            stem, _, part = name.rpartition("_")
            if not stem or part not in _SECTIONS[namespace]:
                raise SchemaError(
                    f"type name {type_name!r}: a {namespace} type has no message of its own; "
                    f"name one of its parts, {namespace} name + one of "
                    + ", ".join(f"_{p}" for p in _SECTIONS[namespace])
                )
        return InterfaceName(package, namespace, name)
    match = _SHORT_NAME_RE.match(text)
    if match:
        return InterfaceName(match.group(1), "msg", match.group(2))
    if context_package is not None and re.fullmatch(_NAME, text):
        return InterfaceName(context_package, "msg", text)
    raise SchemaError(
        f"type name {type_name!r} is not of the form 'pkg/msg/Type', 'pkg/Type', "
        "'pkg/srv/Name_Request|_Response' or 'pkg/action/Name_Goal|_Result|_Feedback'"
    )


def ament_prefixes(prefixes: Iterable[os.PathLike[str] | str] | None = None) -> list[Path]:
    """The install prefixes to search: ``prefixes`` if given, else ``AMENT_PREFIX_PATH``."""
    if prefixes is None:
        raw = os.environ.get("AMENT_PREFIX_PATH", "")
        return [Path(p) for p in raw.split(os.pathsep) if p]
    return [Path(p) for p in prefixes]


def find_package_share(package: str, prefixes: Sequence[Path]) -> Path:
    """Share directory of ``package``: the first prefix whose ament index lists it."""
    for prefix in prefixes:
        if (prefix / "share" / "ament_index" / "resource_index" / "packages" / package).is_file():
            return prefix / "share" / package
    searched = ", ".join(str(p) for p in prefixes) or "(none: AMENT_PREFIX_PATH is empty or unset)"
    raise SchemaError(
        f"package {package!r} is not in the ament index of any prefix searched: {searched}. "
        "Source ros2_ws/env.sh (or pass the install prefixes)."
    )


def read_definition(
    type_name: str | InterfaceName, prefixes: Iterable[os.PathLike[str] | str] | None = None
) -> str:
    """The ``.msg`` text of one type (for a service/action part: its section of the file)."""
    name = type_name if isinstance(type_name, InterfaceName) else parse_interface_name(type_name)
    share = find_package_share(name.package, ament_prefixes(prefixes))
    path = share / name.namespace / (name.file_stem + _EXTENSIONS[name.namespace])
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise SchemaError(f"type {name}: cannot read its definition file {path}: {exc}") from exc
    if name.section is None:
        return text
    sections = _SEPARATOR_RE.split(text)
    expected = len(_SECTIONS[name.namespace])
    if len(sections) != expected:
        raise SchemaError(
            f"type {name}: {path} has {len(sections)} sections separated by '---', "
            f"expected {expected}"
        )
    # The split drops each separator line but keeps the newlines around it: a section
    # after a separator starts with that separator's line end.
    section = sections[name.section]
    if name.section > 0 and section.startswith("\n"):
        section = section[1:]
    return section


def field_type_dependencies(text: str, package: str) -> list[str]:
    """The message types that the fields of one definition use, as ``pkg/msg/Type``.

    In order of first use, each once; primitive types (and so constants) give none.
    ``package`` resolves bare type names (a bare name means a message of the same package).
    """
    found: list[str] = []
    for raw_line in text.splitlines():
        line = raw_line.strip()
        if not line or line.startswith("#"):
            continue
        type_token = line.split(None, 1)[0]
        base = type_token.split("[", 1)[0]  # drop "[4]", "[]", "[<=8]"
        base = base.split("<=", 1)[0]  # drop the bound of "string<=32"
        if base in PRIMITIVE_TYPES:
            continue
        name = str(parse_interface_name(base, context_package=package))
        if name not in found:
            found.append(name)
    return found


def ros2msg_schema(
    type_name: str, prefixes: Iterable[os.PathLike[str] | str] | None = None
) -> str:
    """The complete ``ros2msg`` definition of ``type_name``, as rosbag2 stores it in MCAP.

    ``type_name``: ``pkg/msg/Type`` (or ``pkg/Type``), or a service/action part such as
    ``hp_msgs/srv/EvaluateBatch_Request``. ``prefixes``: install prefixes to search
    (default: ``AMENT_PREFIX_PATH``). Raises SchemaError when a type cannot be resolved.
    """
    search = ament_prefixes(prefixes)
    root = parse_interface_name(type_name)
    seen: set[str] = {str(root)}
    cache: dict[str, str] = {}

    def definition(name: InterfaceName) -> str:
        key = str(name)
        if key not in cache:
            cache[key] = read_definition(name, search)
        return cache[key]

    def append_dependencies(name: InterfaceName, depth: int, out: list[str]) -> None:
        if depth > MAX_DEPTH:
            raise SchemaError(f"type {root}: message types nest deeper than {MAX_DEPTH} levels")
        for dep in field_type_dependencies(definition(name), name.package):
            if dep in seen:
                continue
            seen.add(dep)
            dep_name = parse_interface_name(dep)
            out.append(f"\n{DELIMITER}\nMSG: {dep}\n")
            out.append(definition(dep_name))
            append_dependencies(dep_name, depth + 1, out)

    parts = [definition(root)]
    append_dependencies(root, 1, parts)
    return "".join(parts)


def split_ros2msg_schema(schema: str) -> tuple[str, dict[str, str]]:
    """Inverse of :func:`ros2msg_schema`: the root text and ``{dependency name: text}``.

    Raises SchemaError on a malformed schema (a delimiter without a ``MSG:`` line, or a
    dependency given twice).
    """
    blocks = schema.split(f"\n{DELIMITER}\n")
    root, deps = blocks[0], {}
    for block in blocks[1:]:
        header, _, body = block.partition("\n")
        if not header.startswith("MSG: "):
            raise SchemaError(f"schema block after the delimiter starts with {header!r}, not 'MSG: '")
        name = header[len("MSG: "):].strip()
        if name in deps:
            raise SchemaError(f"schema lists dependency {name!r} twice")
        deps[name] = body
    return root, deps


def type_description_hash(
    type_name: str, prefixes: Iterable[os.PathLike[str] | str] | None = None
) -> str:
    """The ``RIHS01_...`` type hash of a message type, as rosbag2 stores it per topic.

    Read from the ``share/pkg/<namespace>/<File>.json`` type description that rosidl
    installs next to each interface file. Returns ``""`` (rosbag2's "unknown") when the
    package is found but has no such file (interfaces built by an older rosidl); raises
    SchemaError for a malformed name or a package that is not installed.
    """
    import json

    name = parse_interface_name(type_name)
    share = find_package_share(name.package, ament_prefixes(prefixes))
    path = share / name.namespace / (name.file_stem + ".json")
    try:
        description = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return ""
    except (OSError, ValueError) as exc:
        raise SchemaError(f"type {name}: cannot read its type description {path}: {exc}") from exc
    for entry in description.get("type_hashes", []):
        if entry.get("type_name") == str(name):
            return str(entry.get("hash_string", ""))
    return ""
