"""ROS 2 YAML launch files (``*.launch.yaml``), the subset hp-launch runs.

A file is what ``ros2 launch`` reads with its YAML front end (``launch_yaml``)::

    launch:
      - arg: {name: port, default: "8765", description: "Foxglove WebSocket port"}
      - group:
          - push-ros-namespace: {namespace: twin}
          - node:
              pkg: hp_ros
              exec: road
              name: road
              param:
                - {name: road_class, value: C}
                - {name: road_seed, value: $(var seed)}
              remap:
                - {from: /diagnostics, to: /twin/diagnostics}

Understood here (anything else is refused with one line naming it):

* actions ``arg`` (name, default, description, choice), ``let`` (name, value),
  ``group`` (its children; ``scoped``), ``push-ros-namespace`` (namespace), ``set_remap``
  (from, to) and ``node`` (pkg, exec, name, namespace, param with name/value, nested param
  or from, remap, args, ros_args, env, launch-prefix, on_exit); ``if`` / ``unless`` on every
  action;
* substitutions ``$(var NAME [DEFAULT])``, ``$(env NAME [DEFAULT])``, ``$(equals A B)``,
  ``$(not-equals A B)``, ``$(find-pkg-share PKG)``, ``$(find-pkg-prefix PKG)``,
  ``$(dirname)``, ``$(filename)``.

Values follow launch_yaml and launch_ros: a YAML scalar is kept with its YAML type; a string
holding a substitution is substituted and then read as YAML (``$(var seed)`` with seed 3 is the
integer 3); text outside a substitution has backslash escapes removed (``\\$`` is ``$``).

What ros2 launch has no word for is said in two ways that it runs as well:

* standard attributes that mean the same there: ``launch-prefix: nice -n N`` (the node at a
  lower CPU priority; hp-launch sets the niceness itself, the only prefix it takes) and
  ``on_exit: shutdown`` (the node's end ends the launch);
* the launch configuration ``hp_launch``, set by a ``let`` whose value is a YAML mapping, which
  ros2 launch sets and nothing reads:

  ``stop_order: {NAME: N}``
      nodes (by name, or fully qualified) stopped after every node of a lower order (0 .. 9,
      default 0): a recorder of order 1 holds what the others sent. ros2 launch stops every
      node at once.
  ``optional: [NAME, ...]``
      nodes whose failure does not stop the others (hp-launch stops everything when any
      other node exits with an error; ros2 launch lets the rest run on).
  ``fleet: {count: ARG, truck: ARG, index: ARG}``
      every ``group`` whose ``push-ros-namespace`` is exactly ``$(var TRUCK)`` is one truck,
      repeated for truck_01 .. truck_NN (N = the launch argument ``COUNT``) with ``TRUCK`` and
      ``INDEX`` set per copy (``truck_02``, ``2``). ros2 launch starts the one truck that the
      arguments ``TRUCK`` and ``INDEX`` name.
"""

from __future__ import annotations

import copy
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

__all__ = ["LaunchConfigError", "LaunchArgument", "LaunchFile", "read_launch_file", "parse_arguments",
           "ACTIONS", "SUBSTITUTIONS", "EXTENSION", "NODE_ATTRIBUTES"]

#: The launch configuration that holds hp-launch's extension (a YAML mapping).
EXTENSION = "hp_launch"
ACTIONS = ("arg", "let", "group", "push-ros-namespace", "push_ros_namespace", "set_remap", "node")
SUBSTITUTIONS = ("var", "env", "equals", "not-equals", "find-pkg-share", "find-pkg-prefix", "dirname", "filename")
NODE_ATTRIBUTES = ("pkg", "exec", "name", "namespace", "param", "remap", "args", "ros_args", "env", "launch-prefix",
                   "on_exit", "if", "unless")
_ATTRIBUTES = {
    "arg": ("name", "default", "description", "choice", "if", "unless"),
    "let": ("name", "value", "if", "unless"),
    "group": ("children", "scoped", "if", "unless"),
    "push-ros-namespace": ("namespace", "if", "unless"),
    "push_ros_namespace": ("namespace", "if", "unless"),
    "set_remap": ("from", "to", "if", "unless"),
    "node": NODE_ATTRIBUTES,
}
_EXTENSION_KEYS = ("stop_order", "optional", "fleet")
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_NICE = re.compile(r"^\s*nice\s+-n\s*(\d+)\s*$")
MAX_TRUCKS = 99


class LaunchConfigError(ValueError):
    """A launch file hp-launch cannot run: names the place (``launch[2].node.param[0]``), the
    value and what is allowed."""

    def __init__(self, where: str, value: Any, allowed: str) -> None:
        self.field = where
        super().__init__(f"{where} = {value!r} is invalid; allowed: {allowed}")


@dataclass(frozen=True)
class LaunchArgument:
    """A declared launch argument (``arg``)."""

    name: str
    default: str | None
    description: str
    choices: tuple[str, ...] = ()


@dataclass
class NodeEntry:
    """One node as the file gives it, substitutions done (hp_bringup.launch turns it into a NodeSpec)."""

    where: str
    package: str
    executable: str
    name: str
    namespace: str
    parameters: list[dict[str, Any] | Path]
    remappings: list[tuple[str, str]]
    args: list[str]
    ros_args: list[str]
    env: dict[str, str]
    nice: int
    exit_stops_all: bool

    @property
    def fully_qualified_name(self) -> str:
        return f"{self.namespace.rstrip('/')}/{self.name}"


@dataclass
class LaunchFile:
    """What a launch file starts with the given arguments: its nodes in order, the declared
    arguments, the extension's stop orders and optional nodes."""

    path: Path
    nodes: list[NodeEntry]
    arguments: list[LaunchArgument]
    stop_order: dict[str, int] = field(default_factory=dict)
    optional: tuple[str, ...] = ()
    description: str = ""


# ----------------------------------------------------------------------------- substitutions

@dataclass(frozen=True)
class _Sub:
    name: str
    args: tuple[tuple[Any, ...], ...]  # each argument: a sequence of parts (str or _Sub)


def _unescape(text: str) -> str:
    return re.sub(r"\\(.)", r"\1", text)


class _SubstitutionParser:
    """A reader of the substitution syntax of launch's front end (``$(name arg ...)``, nested,
    arguments split by single spaces, quoted with ' or ")."""

    def __init__(self, text: str, where: str) -> None:
        self.text, self.where, self.i = text, where, 0

    def error(self, why: str) -> LaunchConfigError:
        return LaunchConfigError(self.where, self.text, f"a valid substitution ({why} at character {self.i})")

    def template(self) -> list[Any]:
        parts: list[Any] = []
        buf = ""
        while self.i < len(self.text):
            if self.text.startswith("$(", self.i) and not (self.i and self.text[self.i - 1] == "\\"):
                if buf:
                    parts.append(_unescape(buf))
                    buf = ""
                parts.append(self.substitution())
            else:
                buf += self.text[self.i]
                self.i += 1
        if buf:
            parts.append(_unescape(buf))
        return parts

    def substitution(self) -> _Sub:
        self.i += 2
        m = re.compile(r"[A-Za-z][A-Za-z0-9_-]*").match(self.text, self.i)
        if m is None:
            raise self.error("a substitution name expected")
        self.i = m.end()
        args: list[tuple[Any, ...]] = []
        while self.i < len(self.text) and self.text[self.i] == " ":
            self.i += 1
            args.append(tuple(self.value()))
        if self.i >= len(self.text) or self.text[self.i] != ")":
            raise self.error("')' expected")
        self.i += 1
        return _Sub(m.group(0), tuple(args))

    def value(self) -> list[Any]:
        if self.i < len(self.text) and self.text[self.i] in "'\"":
            quote = self.text[self.i]
            self.i += 1
            parts = self._parts(quote)
            if self.i >= len(self.text):
                raise self.error(f"closing {quote} expected")
            self.i += 1
            return parts
        parts = self._parts(" ()'\"")
        if not parts:
            raise self.error("an argument expected")
        return parts

    def _parts(self, stop: str) -> list[Any]:
        """Plain strings and substitutions up to a character of ``stop`` (not taken) or the end;
        a backslash escapes the character after it."""
        parts: list[Any] = []
        buf = ""
        while self.i < len(self.text) and self.text[self.i] not in stop:
            if self.text.startswith("$(", self.i):
                if buf:
                    parts.append(_unescape(buf))
                    buf = ""
                parts.append(self.substitution())
                continue
            if self.text[self.i] == "\\" and self.i + 1 < len(self.text):
                buf += self.text[self.i:self.i + 2]
                self.i += 2
                continue
            buf += self.text[self.i]
            self.i += 1
        if buf:
            parts.append(_unescape(buf))
        return parts


def parse_substitutions(text: str, where: str) -> list[Any]:
    """The parts of ``text``: plain strings and substitutions (an empty text is one empty part)."""
    if not text:
        return [""]
    return _SubstitutionParser(text, where).template()


def _has_substitution(parts: Sequence[Any]) -> bool:
    return any(isinstance(p, _Sub) for p in parts)


def _bool_text(text: str) -> bool:
    return text.strip().lower() in ("true", "false", "1", "0")


def _float_text(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


# ----------------------------------------------------------------------------- reading

class _Context:
    def __init__(self, path: Path, given: Mapping[str, str]) -> None:
        self.path = path
        self.given = dict(given)
        self.declared: list[LaunchArgument] = []
        self.configs: dict[str, str] = {}
        self.namespace: str | None = None
        self.remaps: list[tuple[str, str]] = []
        self.nodes: list[NodeEntry] = []

    def perform(self, parts: Sequence[Any], where: str) -> str:
        return "".join(p if isinstance(p, str) else self._sub(p, where) for p in parts)

    def _sub(self, sub: _Sub, where: str) -> str:
        args = [self.perform(a, where) for a in sub.args]

        def arity(low: int, high: int) -> None:
            if not low <= len(args) <= high:
                want = f"{low}" if low == high else f"{low} or {high}"
                raise LaunchConfigError(where, f"$({sub.name} {' '.join(args)})".replace(" )", ")"),
                                      f"$({sub.name}) with {want} argument(s)")

        if sub.name == "var":
            arity(1, 2)
            if args[0] in self.configs:
                return self.configs[args[0]]
            if len(args) == 2:
                return args[1]
            raise LaunchConfigError(where, f"$(var {args[0]})",
                                  "a launch configuration that exists (declared: "
                                  + (", ".join(sorted(self.configs)) or "none") + ")")
        if sub.name == "env":
            arity(1, 2)
            if args[0] in os.environ:
                return os.environ[args[0]]
            if len(args) == 2:
                return args[1]
            raise LaunchConfigError(where, f"$(env {args[0]})", f"a set environment variable {args[0]}, or a default")
        if sub.name in ("equals", "not-equals"):
            arity(2, 2)
            left, right = args
            if _bool_text(left) and _bool_text(right):
                same = (left.strip().lower() in ("true", "1")) == (right.strip().lower() in ("true", "1"))
            elif _float_text(left) and _float_text(right):
                same = abs(float(left) - float(right)) <= 1e-9 * max(abs(float(left)), abs(float(right)))
            else:
                same = left == right
            return str(same if sub.name == "equals" else not same).lower()
        if sub.name in ("find-pkg-share", "find-pkg-prefix"):
            arity(1, 1)
            try:
                from ament_index_python.packages import get_package_prefix, get_package_share_directory

                return (get_package_share_directory if sub.name == "find-pkg-share" else get_package_prefix)(args[0])
            except (ImportError, LookupError, ValueError, OSError) as exc:
                raise LaunchConfigError(where, f"$({sub.name} {args[0]})", f"an installed package ({exc})") from None
        if sub.name == "dirname":
            arity(0, 0)
            return str(self.path.resolve().parent)
        if sub.name == "filename":
            arity(0, 0)
            return str(self.path.resolve())
        raise LaunchConfigError(where, f"$({sub.name})",
                              "the substitutions hp-launch runs: " + ", ".join(SUBSTITUTIONS))

    def text(self, value: Any, where: str) -> str:
        """An attribute that is text (substitutions done)."""
        if not isinstance(value, str):
            raise LaunchConfigError(where, value, "a string")
        return self.perform(parse_substitutions(value, where), where)


def _attrs(element: Any, action: str, where: str) -> dict[str, Any]:
    if action == "group" and isinstance(element, list):
        return {"children": element}
    if not isinstance(element, dict):
        raise LaunchConfigError(where, element, f"a mapping of the attributes of '{action}'")
    allowed = _ATTRIBUTES[action]
    for key in element:
        if key not in allowed:
            raise LaunchConfigError(f"{where}.{key}", element[key],
                                  f"the attributes of '{action}' hp-launch runs: " + ", ".join(allowed))
    return element


def _entities(items: Any, where: str) -> list[tuple[str, str, Any]]:
    """(place, action, element) of a list of entities (each a mapping with one key)."""
    if not isinstance(items, list):
        raise LaunchConfigError(where, items, "a list of actions (each a mapping with one key: the action)")
    out = []
    for i, item in enumerate(items):
        place = f"{where}[{i}]"
        if not isinstance(item, dict) or len(item) != 1:
            raise LaunchConfigError(place, item, "a mapping with one key, the action")
        action = next(iter(item))
        if action not in ACTIONS:
            raise LaunchConfigError(f"{place}.{action}", "...", "the actions hp-launch runs: " + ", ".join(ACTIONS))
        out.append((f"{place}.{action}", action, item[action]))
    return out


def _condition(ctx: _Context, attrs: Mapping[str, Any], where: str) -> bool:
    if "if" in attrs and "unless" in attrs:
        raise LaunchConfigError(where, "if and unless", "one of 'if' and 'unless'")
    for key, want in (("if", True), ("unless", False)):
        if key in attrs:
            text = ctx.text(attrs[key], f"{where}.{key}").strip().lower()
            if text not in ("true", "1", "false", "0"):
                raise LaunchConfigError(f"{where}.{key}", text, "true, false, 1 or 0 (after substitution)")
            return (text in ("true", "1")) == want
    return True


def _entity_list(value: Any, where: str) -> list[dict[str, Any]]:
    """An attribute that is a list of entities (param, remap, env, choice): non-empty, mappings."""
    if not isinstance(value, list) or not value or not all(isinstance(v, dict) for v in value):
        raise LaunchConfigError(where, value, "a non-empty list of mappings")
    return value


def _make_absolute(ns: str) -> str:
    return ns if ns.startswith("/") else "/" + ns


def _prefix_namespace(base: str | None, ns: str | None) -> str | None:
    """launch_ros's rule: ``ns`` when absolute or without a base, else base/ns."""
    if ns is None:
        return base
    if not base or ns.startswith("/"):
        return ns
    return ("" if base == "/" else base) + "/" + ns


def _param_value(ctx: _Context, value: Any, where: str) -> Any:
    """A parameter's value as launch_ros makes it: YAML scalars as they are, a substituted
    string read as YAML, a list item by item."""
    if isinstance(value, list):
        return [_param_value(ctx, v, f"{where}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, bool) or isinstance(value, (int, float)):
        return value
    if not isinstance(value, str):
        raise LaunchConfigError(where, value, "a bool, integer, float, string or a list of one of them")
    parts = parse_substitutions(value, where)
    text = ctx.perform(parts, where)
    if not _has_substitution(parts):
        return text
    loaded = yaml.safe_load(text) if text else ""
    if isinstance(loaded, (bool, int, float, str)):
        return loaded
    if isinstance(loaded, list) and loaded and len({type(v) for v in loaded}) == 1 \
            and isinstance(loaded[0], (bool, int, float, str)):
        return loaded
    raise LaunchConfigError(where, text, "a value that reads as a bool, integer, float, string or uniform list")


def _params(ctx: _Context, items: Any, where: str) -> list[dict[str, Any] | Path]:
    """``param`` entries: consecutive inline values in one mapping (nested ``param`` entries
    as nested mappings), ``from`` files as paths (relative to the launch file)."""
    out: list[dict[str, Any] | Path] = []
    inline: dict[str, Any] = {}

    def one(entry: dict[str, Any], here: str, keys: tuple[str, ...]) -> tuple[str, Any]:
        for key in entry:
            if key not in keys:
                raise LaunchConfigError(f"{here}.{key}", entry[key],
                                      "the attributes of 'param' hp-launch runs: " + ", ".join(keys))
        name = ctx.text(entry.get("name"), f"{here}.name")
        if ("value" in entry) == ("param" in entry):
            raise LaunchConfigError(here, entry, "either 'value' or nested 'param' entries")
        if "value" in entry:
            return name, _param_value(ctx, entry["value"], f"{here}.value")
        nested = _entity_list(entry["param"], f"{here}.param")
        return name, dict(one(e, f"{here}.param[{k}]", ("name", "value", "param")) for k, e in enumerate(nested))

    for j, entry in enumerate(_entity_list(items, where)):
        here = f"{where}[{j}]"
        if "from" in entry:
            if set(entry) != {"from"}:
                raise LaunchConfigError(here, entry, "'from' alone (a parameter file), or name with value or param")
            if inline:
                out.append(inline)
                inline = {}
            path = Path(ctx.text(entry["from"], f"{here}.from"))
            out.append(path if path.is_absolute() else ctx.path.parent / path)
            continue
        name, value = one(entry, here, ("name", "value", "param", "from"))
        inline[name] = value
    if inline:
        out.append(inline)
    return out


def _cmdline(ctx: _Context, value: Any, where: str) -> list[str]:
    """``args`` / ``ros_args``: one string, split as a shell would (after substitution)."""
    import shlex

    text = ctx.text(value, where)
    try:
        return shlex.split(text)
    except ValueError as exc:
        raise LaunchConfigError(where, text, f"a command line a shell can split ({exc})") from None


def _node(ctx: _Context, attrs: dict[str, Any], where: str) -> NodeEntry:
    for key in ("pkg", "exec", "name"):
        if key not in attrs:
            raise LaunchConfigError(f"{where}.{key}", None, "a string (hp-launch needs pkg, exec and name)")
    pkg, exe, name = (ctx.text(attrs[k], f"{where}.{k}") for k in ("pkg", "exec", "name"))
    if not _NAME.match(name):
        raise LaunchConfigError(f"{where}.name", name, "a ROS node name (letters, digits, _; not starting with a digit)")
    ns_given = ctx.text(attrs["namespace"], f"{where}.namespace") if "namespace" in attrs else None
    combined = _prefix_namespace(ctx.namespace, ns_given or None)
    namespace = _make_absolute(combined).rstrip("/") if combined else ""
    if namespace and not all(_NAME.match(p) for p in namespace.strip("/").split("/")):
        raise LaunchConfigError(f"{where}.namespace", namespace, "a ROS namespace such as /truck_01")
    remaps = list(ctx.remaps)
    if "remap" in attrs:
        for j, r in enumerate(_entity_list(attrs["remap"], f"{where}.remap")):
            if set(r) != {"from", "to"}:
                raise LaunchConfigError(f"{where}.remap[{j}]", r, "a mapping with 'from' and 'to'")
            remaps.append((ctx.text(r["from"], f"{where}.remap[{j}].from"), ctx.text(r["to"], f"{where}.remap[{j}].to")))
    env: dict[str, str] = {}
    if "env" in attrs:
        for j, e in enumerate(_entity_list(attrs["env"], f"{where}.env")):
            if set(e) != {"name", "value"}:
                raise LaunchConfigError(f"{where}.env[{j}]", e, "a mapping with 'name' and 'value'")
            env[ctx.text(e["name"], f"{where}.env[{j}].name")] = ctx.text(e["value"], f"{where}.env[{j}].value")
    nice = 0
    if "launch-prefix" in attrs:
        prefix = ctx.text(attrs["launch-prefix"], f"{where}.launch-prefix")
        m = _NICE.match(prefix)
        if m is None or not 0 <= int(m.group(1)) <= 19:
            raise LaunchConfigError(f"{where}.launch-prefix", prefix, "'nice -n N' with N in [0, 19] (the only prefix "
                                  "hp-launch runs)")
        nice = int(m.group(1))
    exit_stops_all = False
    if "on_exit" in attrs:
        on_exit = ctx.text(attrs["on_exit"], f"{where}.on_exit")
        if on_exit != "shutdown":
            raise LaunchConfigError(f"{where}.on_exit", on_exit, "shutdown")
        exit_stops_all = True
    return NodeEntry(
        where=where, package=pkg, executable=exe, name=name, namespace=namespace,
        parameters=_params(ctx, attrs["param"], f"{where}.param") if "param" in attrs else [],
        remappings=remaps,
        args=_cmdline(ctx, attrs["args"], f"{where}.args") if "args" in attrs else [],
        ros_args=_cmdline(ctx, attrs["ros_args"], f"{where}.ros_args") if "ros_args" in attrs else [],
        env=env, nice=nice, exit_stops_all=exit_stops_all)


def _run(ctx: _Context, items: Any, where: str, fleet: dict[str, Any] | None) -> None:
    for place, action, element in _entities(items, where):
        attrs = _attrs(element, action, place)
        if not _condition(ctx, attrs, place):
            continue
        if action == "arg":
            name = attrs.get("name")
            if not isinstance(name, str) or not _NAME.match(name):
                raise LaunchConfigError(f"{place}.name", name, "an argument name (letters, digits, _)")
            default = ctx.text(attrs["default"], f"{place}.default") if "default" in attrs else None
            description = attrs.get("description", "no description given")
            if not isinstance(description, str):
                raise LaunchConfigError(f"{place}.description", description, "a string")
            choices: tuple[str, ...] = ()
            if "choice" in attrs:
                entries = _entity_list(attrs["choice"], f"{place}.choice")
                if not all(set(c) == {"value"} and isinstance(c["value"], str) for c in entries):
                    raise LaunchConfigError(f"{place}.choice", attrs["choice"], "a list of {value: TEXT}")
                choices = tuple(c["value"] for c in entries)
            if name not in (a.name for a in ctx.declared):
                ctx.declared.append(LaunchArgument(name, default, description, choices))
            if name in ctx.given:
                value = ctx.given[name]
            elif name in ctx.configs:
                value = ctx.configs[name]
            elif default is not None:
                value = default
            else:
                raise LaunchConfigError(f"launch argument {name}", None, f"a value: the launch argument '{name}' has no default "
                                      f"({description})")
            if choices and value not in choices:
                raise LaunchConfigError(f"launch argument {name}", value, ", ".join(choices))
            ctx.configs[name] = value
        elif action == "let":
            name = ctx.text(attrs.get("name"), f"{place}.name")
            ctx.configs[name] = ctx.text(attrs.get("value"), f"{place}.value")
        elif action in ("push-ros-namespace", "push_ros_namespace"):
            ns = ctx.text(attrs.get("namespace"), f"{place}.namespace")
            ctx.namespace = _make_absolute(_prefix_namespace(ctx.namespace, ns) or "/")
        elif action == "set_remap":
            ctx.remaps.append((ctx.text(attrs.get("from"), f"{place}.from"), ctx.text(attrs.get("to"), f"{place}.to")))
        elif action == "group":
            scoped = attrs.get("scoped", True)
            if not isinstance(scoped, bool):
                raise LaunchConfigError(f"{place}.scoped", scoped, "true or false")
            children = attrs.get("children")
            copies = _fleet_copies(ctx, children, place, fleet)
            for bindings in copies:
                saved = (dict(ctx.configs), ctx.namespace, list(ctx.remaps))
                ctx.configs.update(bindings)
                _run(ctx, copy.deepcopy(children), f"{place}.children" if isinstance(element, dict) else place, fleet)
                if scoped or len(copies) > 1:
                    ctx.configs, ctx.namespace, ctx.remaps = saved
        elif action == "node":
            ctx.nodes.append(_node(ctx, attrs, place))


def _fleet_copies(ctx: _Context, children: Any, where: str, fleet: dict[str, Any] | None) -> list[dict[str, str]]:
    """The launch configurations of each copy of a group: one copy (no change) unless the
    group is the fleet's truck (see the module docstring)."""
    if fleet is None or not isinstance(children, list):
        return [{}]
    first = children[0] if children else None
    pushed = None
    if isinstance(first, dict) and len(first) == 1:
        key = next(iter(first))
        if key in ("push-ros-namespace", "push_ros_namespace") and isinstance(first[key], dict):
            pushed = first[key].get("namespace")
    if pushed != f"$(var {fleet['truck']})":
        return [{}]
    text = ctx.configs.get(fleet["count"])
    if text is None or not text.isdigit() or not 1 <= int(text) <= MAX_TRUCKS:
        raise LaunchConfigError(f"launch argument {fleet['count']}", text, f"an integer in [1, {MAX_TRUCKS}]")
    return [{fleet["truck"]: f"truck_{i:02d}", fleet["index"]: str(i)} for i in range(1, int(text) + 1)]


def _extension(ctx: _Context, where: str) -> dict[str, Any]:
    text = ctx.configs.get(EXTENSION)
    if text is None:
        return {}
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise LaunchConfigError(where, text, f"a YAML mapping ({' '.join(str(exc).split())})") from None
    if not isinstance(data, dict):
        raise LaunchConfigError(where, text, "a YAML mapping with keys " + ", ".join(_EXTENSION_KEYS))
    for key in data:
        if key not in _EXTENSION_KEYS:
            raise LaunchConfigError(f"{where}.{key}", data[key], "one of " + ", ".join(_EXTENSION_KEYS))
    orders = data.get("stop_order", {})
    if not isinstance(orders, dict) or not all(isinstance(k, str) and isinstance(v, int) and not isinstance(v, bool)
                                               and 0 <= v <= 9 for k, v in orders.items()):
        raise LaunchConfigError(f"{where}.stop_order", orders, "a mapping of node names to integers in [0, 9]")
    optional = data.get("optional", [])
    if not isinstance(optional, list) or not all(isinstance(n, str) for n in optional):
        raise LaunchConfigError(f"{where}.optional", optional, "a list of node names")
    fleet = data.get("fleet")
    if fleet is not None and (not isinstance(fleet, dict) or set(fleet) != {"count", "truck", "index"}
                              or not all(isinstance(v, str) for v in fleet.values())):
        raise LaunchConfigError(f"{where}.fleet", fleet, "a mapping {count: ARG, truck: ARG, index: ARG}")
    return data


def parse_arguments(items: Sequence[str]) -> dict[str, str]:
    """``name:=value`` launch arguments (the last of duplicates wins), as ros2 launch takes them."""
    out: dict[str, str] = {}
    for item in items:
        name, sep, value = item.partition(":=")
        if not sep or not name:
            raise LaunchConfigError("launch argument", item, "'<name>:=<value>'")
        out[name] = value
    return out


def read_launch_file(path: Path, arguments: Mapping[str, str] | None = None) -> LaunchFile:
    """The nodes a launch file starts with ``arguments``; LaunchConfigError naming the place."""
    try:
        tree = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise LaunchConfigError("launch file", str(path), f"a readable file ({exc.strerror})") from None
    except yaml.YAMLError as exc:
        raise LaunchConfigError(str(path), "unparsable YAML", f"valid YAML ({' '.join(str(exc).split())})") from None
    if not isinstance(tree, dict) or list(tree) != ["launch"]:
        raise LaunchConfigError(f"{path.name}: root", list(tree) if isinstance(tree, dict) else tree,
                              "one root key, 'launch' (as ros2 launch requires)")
    root = tree["launch"]
    ctx = _Context(path, arguments or {})
    # the extension is a top-level `let` with a literal value: read first, for the fleet's expansion
    for place, action, element in _entities(root, "launch"):
        if action == "let" and isinstance(element, dict) and element.get("name") == EXTENSION:
            ctx.configs[EXTENSION] = ctx.text(element.get("value"), f"{place}.value")
    fleet = _extension(ctx, f"let {EXTENSION}").get("fleet")
    _run(ctx, root, "launch", fleet)
    undeclared = sorted(set(ctx.given) - {a.name for a in ctx.declared})
    if undeclared:
        raise LaunchConfigError(f"launch argument {undeclared[0]}", ctx.given[undeclared[0]],
                              "an argument the file declares: " + (", ".join(a.name for a in ctx.declared) or "none"))
    ext = _extension(ctx, f"let {EXTENSION}")
    seen: dict[str, str] = {}
    for node in ctx.nodes:
        fqn = node.fully_qualified_name
        if fqn in seen:
            raise LaunchConfigError(node.where, fqn, f"a namespace/name not used before ({seen[fqn]})")
        seen[fqn] = node.where
    return LaunchFile(path, ctx.nodes, ctx.declared, dict(ext.get("stop_order", {})), tuple(ext.get("optional", [])),
                      header_comment(path))


def header_comment(path: Path) -> str:
    """The comment lines at the top of a launch file, as one paragraph (its description)."""
    lines = []
    for line in path.read_text(encoding="utf-8").splitlines():
        if not line.startswith("#"):
            break
        lines.append(line.lstrip("#").strip())
    return " ".join(t for t in lines if t)
