"""Fleets: one launch description that starts N trucks, each in its own namespace.

A description with a ``fleet`` block (``hp-launch fleet``, shipped) is expanded into plain
node entries before it is checked like any other::

    fleet:
      trucks: 3               # /truck_01 ... /truck_03              (hp-launch --trucks N)
      recording: per_truck    # per_truck: one recorder and bag per truck, BAG_DIR/truck_NN/bag (every topic of the truck)
                              # fleet: one recorder, one bag BAG_DIR/fleet_bag; none  (--recording)
      bag_dir: runs/fleet     # default runs/fleet-<date>-<time>                     (--bag-dir)
      truck:                  # the nodes of one truck; in every string {truck} is truck_NN and
        - name: road          # {index} is N (a string that is exactly "{index}" becomes the number);
          ...                 # {recorder} is the name of the recorder that records the truck ("recorder",
                              # "/fleet_recorder", or "" without one): for wait_for_nodes (hp_ros.start_gate)
          ...
      optimizer:              # one optimiser node, started with --optimize truck_NN for that truck
        ...
    nodes: []                 # nodes shared by the fleet (optional)

Every node of a truck runs in the truck's namespace with ``/diagnostics`` and ``/clock``
remapped to ``/truck_NN/diagnostics`` and ``/truck_NN/clock`` (each truck has its own
simulation time), so no topic of one truck reaches another truck's nodes or bag.
Recorders stop after the other nodes (``stop_order`` 1), so that they hold everything the
trucks sent. The optimiser is given ``simulator_filter`` ``^/truck_NN/`` (it evaluates on that truck's
simulator only) and ``output_dir`` BAG_DIR/truck_NN/optimizer.
"""

from __future__ import annotations

import copy
import re
import time
from dataclasses import dataclass
from typing import Any

from .launch import LaunchConfigError

RECORDING_MODES = ("per_truck", "fleet", "none")
MAX_TRUCKS = 99
#: Topics a node publishes at the root, remapped into the truck's namespace for a fleet.
SHARED_TOPICS = ("/diagnostics", "/clock")
_TRUCK_NAME = re.compile(r"^truck_(\d{2})$")


@dataclass(frozen=True)
class FleetOptions:
    """Command-line overrides of a description's ``fleet`` block (None: keep the file's)."""

    trucks: int | None = None
    recording: str | None = None
    bag_dir: str | None = None
    optimize: str | None = None


def truck_name(index: int) -> str:
    return f"truck_{index:02d}"


def _error(field_name: str, value: Any, allowed: str) -> LaunchConfigError:
    return LaunchConfigError(field_name, value, allowed)


def _substitute(value: Any, truck: str, index: int, recorder: str) -> Any:
    if isinstance(value, str):
        if value == "{index}":
            return index
        return value.replace("{truck}", truck).replace("{index}", str(index)).replace("{recorder}", recorder)
    if isinstance(value, list):
        return [_substitute(v, truck, index, recorder) for v in value]
    if isinstance(value, dict):
        return {_substitute(k, truck, index, recorder): _substitute(v, truck, index, recorder) for k, v in value.items()}
    return value


def _own_topics(namespace: str) -> dict[str, str]:
    """The remappings that keep a truck's status and clock in its namespace."""
    return {topic: f"{namespace}{topic}" for topic in SHARED_TOPICS}


def _in_namespace(entry: Any, where: str, truck: str) -> dict[str, Any]:
    if not isinstance(entry, dict):
        raise _error(where, entry, "a node entry (a mapping with name, package, executable)")
    if entry.get("namespace"):
        raise _error(f"{where}.namespace", entry["namespace"], "unset: a truck's nodes run in /truck_NN")
    node = dict(entry, namespace=f"/{truck}")
    remaps = node.get("remappings") or {}
    if not isinstance(remaps, dict):
        raise _error(f"{where}.remappings", remaps, "a mapping from: to")
    node["remappings"] = {**_own_topics(f"/{truck}"), **remaps}
    return node


def _recorder(name: str, namespace: str, output: str, regex: str) -> dict[str, Any]:
    node: dict[str, Any] = {"name": name, "package": "hp_bag", "executable": "hp-record",
                            "args": ["-o", output, "--all", "--regex", regex], "stop_order": 1}
    if namespace:
        node["namespace"] = namespace
        node["remappings"] = _own_topics(namespace)
    return node


def expand_fleet(data: dict[str, Any], options: FleetOptions | None = None) -> dict[str, Any]:
    """The plain description (``nodes`` only) of a description with a ``fleet`` block; the
    others unchanged. Raises LaunchConfigError naming the bad field."""
    options = options or FleetOptions()
    if "fleet" not in data:
        given = [f"--{k.replace('_', '-')}" for k, v in vars(options).items() if v is not None]
        if given:
            raise _error(" ".join(given), data.get("description", "")[:60],
                         "only with a description that has a 'fleet' block (e.g. fleet)")
        return data
    block = data["fleet"]
    if not isinstance(block, dict):
        raise _error("fleet", block, "a mapping with trucks, recording, bag_dir, truck, optimizer")
    known = {"trucks", "recording", "bag_dir", "truck", "optimizer"}
    for key in block:
        if key not in known:
            raise _error(f"fleet.{key}", block[key], "one of " + ", ".join(sorted(known)))
    trucks = options.trucks if options.trucks is not None else block.get("trucks", 1)
    if isinstance(trucks, bool) or not isinstance(trucks, int) or not 1 <= trucks <= MAX_TRUCKS:
        raise _error("fleet.trucks", trucks, f"an integer in [1, {MAX_TRUCKS}]")
    recording = options.recording if options.recording is not None else block.get("recording", "per_truck")
    if recording not in RECORDING_MODES:
        raise _error("fleet.recording", recording, "one of " + ", ".join(RECORDING_MODES))
    bag_dir = options.bag_dir or block.get("bag_dir") or time.strftime("runs/fleet-%Y%m%d-%H%M%S")
    if not isinstance(bag_dir, str):
        raise _error("fleet.bag_dir", bag_dir, "a directory path")
    template = block.get("truck")
    if not isinstance(template, list) or not template:
        raise _error("fleet.truck", template, "a non-empty list of node entries (one truck)")

    recorder = {"per_truck": "recorder", "fleet": "/fleet_recorder", "none": ""}[recording]
    nodes: list[Any] = list(copy.deepcopy(data.get("nodes") or []))
    for index in range(1, trucks + 1):
        truck = truck_name(index)
        if recording == "per_truck":  # (first: it is listening when the truck starts)
            nodes.append(_recorder("recorder", f"/{truck}", f"{bag_dir}/{truck}/bag", f"^/{truck}/"))
        for k, entry in enumerate(template):
            nodes.append(_in_namespace(_substitute(copy.deepcopy(entry), truck, index, recorder), f"fleet.truck[{k}]",
                                       truck))
    if recording == "fleet":
        nodes.insert(0, _recorder("fleet_recorder", "", f"{bag_dir}/fleet_bag", r"^/truck_\d{2}/"))
    if options.optimize is not None:
        match = _TRUCK_NAME.match(options.optimize.strip("/"))
        if match is None or not 1 <= int(match.group(1)) <= trucks:
            raise _error("--optimize", options.optimize, f"a truck of this fleet: truck_01 ... {truck_name(trucks)}")
        truck = match.group(0)
        entry = block.get("optimizer")
        if not isinstance(entry, dict):
            raise _error("fleet.optimizer", entry, "a node entry (needed by --optimize)")
        node = _in_namespace(_substitute(copy.deepcopy(entry), truck, int(match.group(1)), recorder), "fleet.optimizer",
                             truck)
        params = list(node.get("parameters") or [])
        node["parameters"] = [*params, {"simulator_filter": f"^/{truck}/", "output_dir": f"{bag_dir}/{truck}/optimizer"}]
        nodes.append(node)
    return {key: value for key, value in data.items() if key != "fleet"} | {"nodes": nodes}
