"""Package boundaries: dependencies run one way, the cores import without ROS, nodes stay thin.

Layers (lowest first): the physics core ``hp_sim``; the optimiser core ``hp_optimizer`` (on
hp_sim); the generic logging tools ``hp_bag`` (on nothing of ours); the identification from vehicle logs ``hp_ident`` (on
those three, without ROS); the ROS adapters ``hp_ros`` (on all four and hp_msgs); the live view ``hp_live`` (bridge, page,
terminal tools: on hp_sim, hp_bag, hp_msgs and hp_ros's node runtime); the bring-up ``hp_bringup`` (on everything).
"""

from __future__ import annotations

import ast
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from nodes_support import REPO, source_env

PACKAGES = {
    "hp_sim": REPO / "hp_sim",
    "hp_optimizer": REPO / "hp_optimizer",
    "hp_bag": REPO / "ros2_ws/src/hp_bag",
    "hp_ident": REPO / "ros2_ws/src/hp_ident",
    "hp_ros": REPO / "ros2_ws/src/hp_ros",
    "hp_live": REPO / "ros2_ws/src/hp_live",
    "hp_bringup": REPO / "ros2_ws/src/hp_bringup",
}
#: Which of our packages each package may import.
ALLOWED = {
    "hp_sim": set(),
    "hp_optimizer": {"hp_sim"},
    "hp_bag": set(),
    "hp_ident": {"hp_sim", "hp_optimizer", "hp_bag"},
    "hp_ros": {"hp_sim", "hp_optimizer", "hp_bag", "hp_ident", "hp_msgs"},
    "hp_live": {"hp_sim", "hp_bag", "hp_msgs", "hp_ros"},
    "hp_bringup": {"hp_sim", "hp_optimizer", "hp_bag", "hp_ident", "hp_ros", "hp_live", "hp_msgs"},
}
OURS = set(PACKAGES) | {"hp_msgs"}
#: What the pure layers must never import (at module level or inside a function).
ROS = {"rclpy", "rcl_interfaces", "ament_index_python", "hp_msgs", "std_msgs", "sensor_msgs", "diagnostic_msgs",
       "rosgraph_msgs", "std_srvs", "builtin_interfaces", "action_msgs"}
#: Modules that import without ROS: the cores, the generic bag tools (their nodes import rclpy
#: only when they run), the identification and the twin's log code.
PURE = ["hp_sim", "hp_optimizer", "hp_bag", "hp_ident", "hp_ros.telemetry"]
NODE_MODULE_LINES = 320


def _modules(package: str) -> list[tuple[str, Path]]:
    root = PACKAGES[package]
    out = []
    for path in sorted((root / package).rglob("*.py")):
        rel = path.relative_to(root).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out.append((".".join(parts), path))
    return out


def _imports(path: Path, module: str) -> set[str]:
    """Absolute names of every module ``path`` imports (relative imports resolved)."""
    tree = ast.parse(path.read_text(), str(path))
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                names.add(".".join(base + ([node.module] if node.module else [])))
            else:
                names.add(node.module or "")
    return names


@pytest.mark.parametrize("package", list(PACKAGES))
def test_no_package_imports_one_above_it(package: str) -> None:
    bad = []
    for module, path in _modules(package):
        for name in _imports(path, module):
            top = name.split(".")[0]
            if top in OURS and top != package and top not in ALLOWED[package]:
                bad.append(f"{module} imports {name}")
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("prefix", PURE)
def test_the_pure_layers_import_no_ros_even_lazily(prefix: str) -> None:
    package = prefix.split(".")[0]
    bad = [f"{module} imports {name}" for module, path in _modules(package) if module.startswith(prefix)
           for name in _imports(path, module) if name.split(".")[0] in ROS
           and not (package == "hp_bag" and module in ("hp_bag.recorder", "hp_bag.player", "hp_bag.process",
                                                        "hp_bag.messages", "hp_bag.discovery"))
           and not (module == "hp_ros.telemetry.ride_codec" and name == "hp_msgs.msg")]
    assert not bad, "\n".join(bad)


def test_every_pure_module_imports_with_ros_unimportable() -> None:
    """In a fresh interpreter where rclpy, hp_msgs and ament_index_python cannot be imported."""
    modules = [m for prefix in PURE for m, _ in _modules(prefix.split(".")[0]) if m.startswith(prefix)]
    blocked = sorted(ROS)
    code = (
        "import importlib, sys\n"
        f"for name in {blocked!r}:\n    sys.modules[name] = None\n"
        f"for module in {modules!r}:\n    importlib.import_module(module)\n"
        "print('imported', len(sys.modules))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], env=source_env({"PATH": "/usr/bin:/bin"}), capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert len(modules) > 30


@pytest.mark.parametrize("package", list(PACKAGES))
def test_package_xml_declares_every_package_it_imports(package: str) -> None:
    root = ET.parse(PACKAGES[package] / "package.xml").getroot()
    declared = {e.text for e in root.iter("exec_depend")}
    used = {name.split(".")[0] for module, path in _modules(package) for name in _imports(path, module)}
    missing = sorted((used & (OURS - {package})) - declared)
    assert not missing, f"{package}/package.xml lacks exec_depend {missing}"


def test_node_modules_stay_thin() -> None:
    for path in sorted((PACKAGES["hp_ros"] / "hp_ros" / "nodes").glob("*.py")):
        lines = len(path.read_text().splitlines())
        assert lines <= NODE_MODULE_LINES, f"{path.name}: {lines} lines (a node wires; logic belongs in a core class)"
