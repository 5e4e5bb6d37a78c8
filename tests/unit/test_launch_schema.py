"""Every shipped launch file is a ROS 2 YAML launch file as ``ros2 launch`` reads it.

The schema below is written from the sources of the YAML front end and of the actions the
files use (read, not copied), at ros2/launch 02595bafc7891d4d287667b6aa9161edf738e9f3 and
ros2/launch_ros f9ab9371824d470bca47602bc7d277eb2217c90d:

* ros2/launch ``launch_yaml/launch_yaml/parser.py`` (``Parser.load``): the document is a mapping
  with exactly one root key ("Expected only one root"); ``launch/launch/frontend/parser.py``
  (``Parser.parse_description``): that key is ``launch`` ("Expected 'launch' as root tag"), whose
  children are its actions;
* ros2/launch ``launch_yaml/launch_yaml/entity.py`` (``Entity.children``, ``Entity.get_attr``,
  ``Entity.assert_entity_completely_parsed``): a list of children holds mappings with one key
  each, the action's name; an entity's element is a mapping of attributes, or (for ``group``)
  a list of children or a mapping with ``children``; an attribute read without a type must be
  a string, a list-of-entities attribute a list of mappings; a key no parse method reads is an
  error ("Unexpected key(s) found");
* ros2/launch ``launch/launch/frontend/expose.py``: every exposed action's parse is followed by
  that check, so an action's attributes are exactly what its ``parse`` reads:
  ``launch/launch/action.py`` (``if``, ``unless`` for all), ``launch/launch/actions/
  declare_launch_argument.py`` (``arg``), ``set_launch_configuration.py`` (``let``),
  ``group_action.py`` (``group``), ``execute_process.py`` (the process attributes of a node);
  ros2/launch_ros ``launch_ros/launch_ros/actions/node.py`` (``node``: also ``param`` with
  ``name``/``value``/``type``, nested ``param`` or ``from``/``allow_substs``), ``push_ros_namespace.py``,
  ``set_remap.py``;
* ros2/launch ``launch/launch/utilities/type_utils.py`` (``is_instance_of``): a parameter value
  is a bool, int, float or str, or a list of one of them (strings may mix in);
* ros2/launch ``launch/share/launch/frontend/grammar.lark``: ``$(NAME ARG ...)`` substitutions,
  NAME one of those exposed with ``expose_substitution`` in ``launch/launch/substitutions/`` and
  ros2/launch_ros ``launch_ros/launch_ros/substitutions/``; ``parse_substitution.py`` removes
  backslash escapes from the text (so a regular expression's ``\\d`` would lose its backslash).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import pytest
import yaml
from nodes_support import REPO

LAUNCH_DIR = REPO / "ros2_ws" / "src" / "hp_bringup" / "launch"
SHIPPED = sorted(LAUNCH_DIR.glob("*.launch.yaml"))

_IF = {"if": "str", "unless": "str"}
#: action -> attribute -> its type: "str", "bool", "float", "int", "entities" (a list of mappings), "children"
ACTIONS: dict[str, dict[str, str]] = {
    "arg": {"name": "str", "default": "str", "description": "str", "choice": "entities", **_IF},
    "let": {"name": "str", "value": "str", **_IF},
    "group": {"scoped": "bool", "forwarding": "bool", "keep": "entities", "children": "children", **_IF},
    "push-ros-namespace": {"namespace": "str", **_IF},
    "push_ros_namespace": {"namespace": "str", **_IF},
    "set_remap": {"from": "str", "to": "str", **_IF},
    "node": {"pkg": "str", "exec": "str", "name": "str", "node-name": "str", "exec_name": "str", "namespace": "str",
             "args": "str", "ros_args": "str", "param": "entities", "remap": "entities", "env": "entities",
             "cwd": "str", "on_exit": "str", "launch-prefix": "str", "output": "str", "respawn": "str",
             "respawn_max_retries": "int", "respawn_delay": "float", "sigkill_timeout": "float",
             "sigterm_timeout": "float", "shell": "bool", "emulate_tty": "bool", **_IF},
}
REQUIRED = {"arg": {"name"}, "let": {"name", "value"}, "push-ros-namespace": {"namespace"},
            "push_ros_namespace": {"namespace"}, "set_remap": {"from", "to"}, "node": {"exec"}}
#: the sub-entities of list attributes: their keys and required keys
SUB_ENTITIES = {"choice": ({"value"}, {"value"}), "remap": ({"from", "to"}, {"from", "to"}),
                "env": ({"name", "value"}, {"name", "value"}), "keep": ({"name", "value"}, {"name", "value"})}
#: the substitutions launch and launch_ros expose
SUBSTITUTIONS = {"anon", "not", "and", "or", "any", "all", "command", "env", "equals", "file-content", "find-exec",
                 "if", "var", "launch_log_dir", "log_dir", "not-equals", "eval", "filename", "dirname", "exec-in-pkg",
                 "find-pkg-prefix", "find-pkg-share", "param"}
ON_EXIT = {"shutdown"}  # execute_process.py: the only on_exit it parses


def _is_type(value: Any, kind: str) -> bool:
    if kind == "str":
        return isinstance(value, str)
    if kind == "bool":  # can_be_str: a substitution text is also taken
        return isinstance(value, (bool, str))
    if kind == "int":
        return isinstance(value, (int, str)) and not isinstance(value, bool)
    if kind == "float":
        return isinstance(value, (float, int, str)) and not isinstance(value, bool)
    if kind == "entities":
        return isinstance(value, list) and bool(value) and isinstance(value[0], dict)
    raise AssertionError(kind)


def _param_value_ok(value: Any) -> bool:
    scalars = (bool, int, float, str)
    if isinstance(value, list):
        kinds = {type(v) for v in value if not isinstance(v, str)}
        return not value or (len(kinds) <= 1 and all(isinstance(v, scalars) for v in value))
    return isinstance(value, scalars)


def _strings(value: Any) -> list[str]:
    if isinstance(value, str):
        return [value]
    if isinstance(value, list):
        return [s for v in value for s in _strings(v)]
    if isinstance(value, dict):
        return [s for v in value.values() for s in _strings(v)]
    return []


def check_params(entries: list[Any], where: str, problems: list[str], nested: bool = False) -> None:
    for i, p in enumerate(entries):
        here = f"{where}[{i}]"
        if not isinstance(p, dict):
            problems.append(f"{here}: not a mapping")
            continue
        allowed = {"name", "value", "type", "param"} | (set() if nested else {"from", "allow_substs"})
        for key in set(p) - allowed:
            problems.append(f"{here}.{key}: not read by launch_ros's Node.parse_nested_parameters")
        if "from" in p:
            if "name" in p:
                problems.append(f"{here}: 'name' and 'from' are mutually exclusive")
            continue
        if "name" not in p:
            problems.append(f"{here}: 'name' or 'from' needed")
        if ("value" in p) == ("param" in p):
            problems.append(f"{here}: either 'value' or nested 'param'")
        if "value" in p:
            if not _param_value_ok(p["value"]):
                problems.append(f"{here}.value = {p['value']!r}: not an allowed parameter value type")
            if isinstance(p["value"], str) and re.fullmatch(r"[-+]?(\d+\.?\d*|\.\d+)[eE]\d+", p["value"]):
                problems.append(f"{here}.value = {p['value']!r}: a string to YAML 1.1 (write the exponent's sign: e+N)")
        if "param" in p:
            if not _is_type(p["param"], "entities"):
                problems.append(f"{here}.param: not a list of mappings")
            else:
                check_params(p["param"], f"{here}.param", problems, nested=True)


def check_actions(children: Any, where: str, problems: list[str]) -> None:
    if not isinstance(children, list):
        problems.append(f"{where}: children must be a list")
        return
    for i, child in enumerate(children):
        here = f"{where}[{i}]"
        if not isinstance(child, dict) or len(child) != 1:
            problems.append(f"{here}: a sub-entity must be a mapping with one key (the entity type)")
            continue
        action, element = next(iter(child.items()))
        here = f"{here}.{action}"
        if action not in ACTIONS:
            problems.append(f"{here}: not an action these files may use ({', '.join(ACTIONS)})")
            continue
        if action == "group" and isinstance(element, list):
            check_actions(element, here, problems)
            continue
        if not isinstance(element, dict):
            problems.append(f"{here}: the attributes must be a mapping")
            continue
        attributes = ACTIONS[action]
        for key, value in element.items():
            if key not in attributes:
                problems.append(f"{here}.{key}: unexpected key (not read by {action}'s parse)")
            elif attributes[key] == "children":
                check_actions(value, f"{here}.children", problems)
            elif not _is_type(value, attributes[key]):
                problems.append(f"{here}.{key} = {value!r}: expected {attributes[key]}")
        for key in REQUIRED.get(action, set()) - set(element):
            problems.append(f"{here}: missing '{key}'")
        if action == "group" and "children" not in element:
            problems.append(f"{here}: a group mapping needs 'children'")
        for key, (keys, required) in SUB_ENTITIES.items():
            for j, sub in enumerate(element.get(key, []) if key in attributes and _is_type(element.get(key), "entities")
                                    else []):
                if not isinstance(sub, dict) or set(sub) - keys or required - set(sub):
                    problems.append(f"{here}.{key}[{j}] = {sub!r}: expected the keys {sorted(keys)}")
                elif not all(isinstance(v, str) for v in sub.values()):
                    problems.append(f"{here}.{key}[{j}] = {sub!r}: values must be strings")
        if action == "node" and "param" in element and _is_type(element["param"], "entities"):
            check_params(element["param"], f"{here}.param", problems)
        if action == "node" and element.get("on_exit") not in (None, *ON_EXIT):
            problems.append(f"{here}.on_exit = {element['on_exit']!r}: only 'shutdown' is parsed")
        for text in _strings(element):
            for name in re.findall(r"\$\(([A-Za-z][A-Za-z0-9_-]*)", text):
                if name not in SUBSTITUTIONS:
                    problems.append(f"{here}: substitution $({name}) is not exposed by launch or launch_ros")
            if "\\" in text:
                problems.append(f"{here}: {text!r}: a backslash is an escape to launch's front end")


def schema_problems(path: Path) -> list[str]:
    tree = yaml.safe_load(path.read_text())
    problems: list[str] = []
    if not isinstance(tree, dict) or len(tree) != 1:
        return [f"{path.name}: expected only one root"]
    if "launch" not in tree:
        return [f"{path.name}: expected 'launch' as root tag"]
    check_actions(tree["launch"], "launch", problems)
    return problems


def test_every_description_is_a_launch_yaml_file_installed_to_share() -> None:
    assert [p.name for p in SHIPPED] == ["can_shadow.launch.yaml", "fleet.launch.yaml", "live_twin.launch.yaml", "live_view.launch.yaml",
                                         "optimization.launch.yaml", "shadow_fleet.launch.yaml",
                                         "two_trucks.launch.yaml"]
    assert sorted(p.name for p in LAUNCH_DIR.iterdir()) == [p.name for p in SHIPPED]  # nothing in another format
    setup = (LAUNCH_DIR.parent / "setup.py").read_text()
    assert '(f"share/{PACKAGE}/launch", sorted(glob("launch/*.launch.yaml")))' in setup


@pytest.mark.parametrize("path", SHIPPED, ids=[p.name for p in SHIPPED])
def test_a_shipped_launch_file_parses_against_launch_yaml(path: Path) -> None:
    assert schema_problems(path) == []


@pytest.mark.parametrize("text, problem", [
    ("launch: []\nhp: {}\n", "expected only one root"),
    ("nodes: []\n", "expected 'launch' as root tag"),
    ("launch:\n  - node: {pkg: a, exec: b, colour: red}\n", "launch[0].node.colour: unexpected key"),
    ("launch:\n  - arg: {name: n, default: 3}\n", "launch[0].arg.default = 3: expected str"),
    ("launch:\n  - include: {file: x}\n", "launch[0].include: not an action"),
    ("launch:\n  - node: {pkg: a, exec: b, param: [{name: p, value: 7.0e6}]}\n", "a string to YAML 1.1"),
    ("launch:\n  - node: {pkg: a, exec: b, args: '$(eval 1+1) -e ^a\\\\d'}\n", "a backslash"),
    ("launch:\n  - node: {pkg: a, exec: b, args: '$(nope x)'}\n", "$(nope) is not exposed"),
])
def test_the_schema_finds_what_ros2_launch_refuses(tmp_path: Path, text: str, problem: str) -> None:
    path = tmp_path / "bad.launch.yaml"
    path.write_text(text)
    assert any(problem in p for p in schema_problems(path)), schema_problems(path)
