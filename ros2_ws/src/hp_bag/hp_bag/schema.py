"""Self-describing ``ros2msg`` schema text for ROS 2 message types, with no rclpy.

An MCAP file in the ROS 2 profile stores, for every channel's type, the complete message
definition in the ``ros2msg`` encoding. :func:`ros2msg_schema` writes it byte for byte as
rosbag2 does (``LocalMessageDefinitionSource::get_full_text`` of rosbag2_cpp), because
readers depend on the details: Foxglove and Lichtblick (``@foxglove/rosmsg``) look a field
type up by the exact name of a ``MSG:`` block, so a field ``std_msgs/Header header`` needs a
block ``MSG: std_msgs/Header``, not ``MSG: std_msgs/msg/Header``.

* The type's own ``.msg`` text comes first, as it is in the file (comments, blank lines and
  its final newline kept).
* The dependencies of a text are the types of its fields, taken by rosbag2's pattern
  (:data:`FIELD_TYPE_RE`: the first word of a line, minus an array suffix) less the
  primitive types, each spelled as the field spells it (``std_msgs/Header``, or
  ``std_msgs/msg/Header`` if a file writes that); a bare name ``Foo`` is ``pkg/Foo`` with
  ``pkg`` the package of the file it is in. Each text's set is sorted (byte order).
* They are appended depth first, in that order: for each name not written before (the
  root's own name is not counted), ``"\n"``, a line of 80 ``=``, a line ``MSG: <name>``,
  then that type's file text and, recursively, its own dependencies. Files end with a
  newline, so a blank line precedes each delimiter; nothing follows the last file text.

One deliberate difference: ``wstring`` counts as primitive here. rosbag2's list lacks it,
so for a type with a ``wstring`` field it looks for a ``wstring.msg``, fails, and writes the
whole topic as ``ros2idl`` instead; this module only writes ``ros2msg``.

The ``.msg`` files are found through the ament resource index, the way ROS 2 tools find
them: a package ``pkg`` is installed under the first prefix ``P`` of ``AMENT_PREFIX_PATH``
that has the marker file ``P/share/ament_index/resource_index/packages/pkg``, and its
interface files are ``P/share/pkg/msg/Type.msg``, ``P/share/pkg/srv/Type.srv`` and
``P/share/pkg/action/Type.action``. This module reads that index itself, so it works in
any Python process whose ``AMENT_PREFIX_PATH`` is set (``ros2_ws/env.sh`` sets it).

Besides ``pkg/msg/Type``, the parts of services and actions have schemas too, named like
rclpy's generated classes: ``pkg/srv/Name_Request``, ``pkg/srv/Name_Response``,
``pkg/action/Name_Goal``, ``pkg/action/Name_Result``, ``pkg/action/Name_Feedback``; their
text is the section of the ``.srv`` / ``.action`` file between its ``---`` separators, and
their dependencies follow the same rules (rosbag2 itself has no schema for these parts).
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

#: Built-in field types of the ROS 2 interface language (no dependency). rosbag2's list is
#: the same without ``wstring`` (see the module docstring).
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
#: rosbag2's pattern of a field's type in a .msg text (``MSG_FIELD_TYPE_REGEX``): the first
#: word of a line, without its array suffix. ``^`` is the start of the text only, and a
#: bounded string (``string<=8``) does not match (it is primitive anyway).
FIELD_TYPE_RE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+", re.ASCII)
#: Largest nesting of message types followed before giving up (rosbag2's limit).
MAX_DEPTH = 50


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
    """The message types that the fields of one definition use, as rosbag2 lists them.

    Each name as the field spells it (``std_msgs/Header``, ``std_msgs/msg/Header``), a bare
    name ``Foo`` as ``package/Foo``; primitive types (and so constants) give none. Sorted
    and each once (rosbag2 keeps them in a ``std::set<std::string>``).
    """
    found: set[str] = set()
    for match in FIELD_TYPE_RE.finditer(text):
        base = match.group(1)
        if base in PRIMITIVE_TYPES:
            continue
        found.add(base if "/" in base else f"{package}/{base}")
    return sorted(found)


def ros2msg_schema(
    type_name: str, prefixes: Iterable[os.PathLike[str] | str] | None = None
) -> str:
    """The complete ``ros2msg`` definition of ``type_name``, exactly as rosbag2 stores it in MCAP.

    ``type_name``: ``pkg/msg/Type`` (or ``pkg/Type``), or a service/action part such as
    ``hp_msgs/srv/EvaluateBatch_Request``. ``prefixes``: install prefixes to search
    (default: ``AMENT_PREFIX_PATH``). Raises SchemaError when a type cannot be resolved.
    """
    search = ament_prefixes(prefixes)
    root = parse_interface_name(type_name)
    seen: set[str] = set()  # dependency names as spelled; rosbag2 does not put the root in
    cache: dict[InterfaceName, str] = {}

    def definition(name: InterfaceName) -> str:
        if name not in cache:
            cache[name] = read_definition(name, search)
        return cache[name]

    def append_recursive(name: InterfaceName, depth: int, out: list[str]) -> None:
        if depth <= 0:
            raise SchemaError(f"type {root}: message types nest deeper than {MAX_DEPTH} levels")
        text = definition(name)
        out.append(text)
        for dep in field_type_dependencies(text, name.package):
            if dep in seen:
                continue
            seen.add(dep)
            out.append(f"\n{DELIMITER}\nMSG: {dep}\n")
            append_recursive(parse_interface_name(dep), depth - 1, out)

    parts: list[str] = []
    append_recursive(root, MAX_DEPTH, parts)
    return "".join(parts)


def split_ros2msg_schema(schema: str) -> tuple[str, dict[str, str]]:
    """Inverse of :func:`ros2msg_schema`: the root text and ``{dependency name: text}``.

    The names are as the ``MSG:`` lines spell them, in the schema's order.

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
