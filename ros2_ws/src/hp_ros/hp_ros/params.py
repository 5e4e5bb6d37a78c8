"""ROS parameters of the hp-twin nodes, generated from the configs' field metadata.

A :class:`ParameterSpec` is one node parameter: its name, default, the
:class:`hp_sim.config.Quantity` it holds (description, unit, allowed values) and whether it
can change at run time. :meth:`ParameterSpec.of` takes the quantity from a config field
(``RunConfig.duration_s``), so the range a node enforces is the config's, written once;
:meth:`ParameterSpec.local` describes a node-only parameter.

* :func:`declare` declares specs on a :class:`~hp_ros.twin_node.TwinNode` with descriptors
  (description with the unit, range or choices, read-only) and returns the values in
  effect. Every spec is declared with dynamic typing and checked here, so ``-p
  duration_s:=20`` (an integer for a float) is accepted and a value of the wrong type is
  refused with the same one-line reason as an out-of-range one (ValueError: the node exits 2
  with "cannot start"). A twin node declares its start-up values as they come
  (``automatically_declare_parameters_from_overrides``), so a spec already declared was
  given at start-up (:attr:`~hp_ros.twin_node.TwinNode.given_parameters`).
* :func:`refuse_unknown` refuses a start-up value the node has no spec for.
* :func:`check_parameters` is the on-set-parameters verdict: the first reason wins.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.parameter import Parameter

from hp_sim.config import ConfigError, Quantity, TwinConfig, field_quantity, load_yaml
from hp_sim.csvtable import check_readable_file

from .twin_node import TwinNode

__all__ = ["ParameterSpec", "declare", "refuse_unknown", "check_parameters", "values_of", "clash_reason", "CONFIG_SPEC",
           "truck_config"]


@dataclass(frozen=True)
class ParameterSpec:
    """One node parameter (see the module docstring)."""

    name: str
    default: Any
    quantity: Quantity
    read_only: bool = False

    @staticmethod
    def of(cls: type, field_name: str, *, name: str | None = None, default: Any = None, read_only: bool = False,
           lo: float | None = None, hi: float | None = None) -> ParameterSpec:
        """The parameter of config field ``cls.field_name`` (named ``name``, default the
        field's default); ``lo`` / ``hi`` narrow its range."""
        q = field_quantity(cls, field_name)
        if lo is not None or hi is not None:
            q = dataclasses.replace(q, lo=q.lo if lo is None else float(lo), hi=q.hi if hi is None else float(hi),
                                    lo_open=q.lo_open and lo is None, hi_open=q.hi_open and hi is None)
        f = next(f for f in dataclasses.fields(cls) if f.name == field_name)
        return ParameterSpec(name or field_name, f.default if default is None else default, q, read_only)

    @staticmethod
    def local(name: str, default: Any, description: str, unit: str = "", lo: float = -math.inf,
              hi: float = math.inf, *, choices: tuple[str, ...] = (), read_only: bool = False) -> ParameterSpec:
        """A node-only parameter (kind from the default)."""
        kind = type(default) if isinstance(default, (bool, int, float, str)) else float
        q = Quantity(description, kind, unit, float(lo), float(hi), choices=choices)
        return ParameterSpec(name, default, q, read_only)

    def description(self) -> str:
        text = self.quantity.description + (f" [{self.quantity.unit}]" if self.quantity.unit else "")
        return f"{text}; allowed: {self.quantity.allowed()}"

    def descriptor(self) -> ParameterDescriptor:
        d = ParameterDescriptor(description=self.description(), read_only=self.read_only, dynamic_typing=True)
        q = self.quantity
        if q.kind is int and math.isfinite(q.lo) and math.isfinite(q.hi):
            d.integer_range = [IntegerRange(from_value=int(q.lo), to_value=int(q.hi), step=1)]
        elif q.kind is float and math.isfinite(q.lo) and math.isfinite(q.hi):
            d.floating_point_range = [FloatingPointRange(from_value=q.lo, to_value=q.hi, step=0.0)]
        if q.choices:
            d.additional_constraints = "one of: " + ", ".join(q.choices)
        return d

    def convert(self, value: Any) -> Any:
        """``value`` as this parameter's type, or ConfigError naming the parameter."""
        return self.quantity.check(self.name, value)

    def check(self, value: Any) -> str:
        """'' when ``value`` is allowed, else the reason (naming the parameter and range)."""
        try:
            self.convert(value)
        except ConfigError as err:
            return str(err)
        return ""


def declare(node: TwinNode, specs: Sequence[ParameterSpec]) -> dict[str, Any]:
    """Declare every spec on ``node``; returns the values in effect (start-up values applied,
    converted to the spec's type). A start-up value the spec refuses raises ValueError
    naming it (the node then cannot start).

    The value is checked here before the full descriptor (ranges, read-only) is applied,
    so a bad value is reported with the spec's reason, not as an rclpy exception."""
    values = {}
    for spec in specs:
        if node.has_parameter(spec.name):  # declared from a start-up value
            node.given_parameters.add(spec.name)
            value = node.get_parameter(spec.name).value
        else:
            plain = ParameterDescriptor(description=spec.description(), dynamic_typing=True)
            value = node.declare_parameter(spec.name, spec.default, plain).value
        node.declared_parameters.add(spec.name)
        values[spec.name] = spec.convert(value)
        node.set_descriptor(spec.name, spec.descriptor())
    return values


#: Parameters every rclpy node has (rclpy declares them itself).
RCLPY_PARAMETERS = frozenset({"use_sim_time", "start_type_description_service"})


def refuse_unknown(node: TwinNode) -> None:
    """ValueError (the node cannot start) when a start-up value (``-p``, ``--params-file``,
    ``parameter_overrides``) names a parameter the node has no spec for: a typo would
    otherwise be ignored silently."""
    names = node.list_parameters([], 0).names
    known = node.declared_parameters | RCLPY_PARAMETERS
    unknown = sorted(n for n in names if n not in known and not n.startswith("qos_overrides."))
    if unknown:
        hint = difflib.get_close_matches(unknown[0], sorted(node.declared_parameters), n=1)
        raise ValueError(f"parameter {unknown[0]!r} is not a parameter of this node"
                         + (f" (did you mean {hint[0]!r}?)" if hint else "")
                         + (f"; also unknown: {', '.join(unknown[1:])}" if unknown[1:] else "")
                         + f"; `{node.get_name()} --help` lists them")


def check_parameters(specs: Sequence[ParameterSpec], parameters: list[Parameter]) -> SetParametersResult:
    """The on-set-parameters verdict for the specs' ranges and choices (first reason wins)."""
    by_name = {s.name: s for s in specs}
    for parameter in parameters:
        spec = by_name.get(parameter.name)
        if spec is None:
            continue
        reason = spec.check(parameter.value)
        if reason:
            return SetParametersResult(successful=False, reason=reason)
    return SetParametersResult(successful=True)


def values_of(specs: Sequence[ParameterSpec], parameters: list[Parameter]) -> dict[str, Any]:
    """The converted values of the parameters that belong to ``specs`` (others ignored)."""
    by_name = {s.name: s for s in specs}
    return {p.name: by_name[p.name].convert(p.value) for p in parameters if p.name in by_name}


def clash_reason(err: ValueError, parameters: list[Parameter]) -> str:
    """The refusal of a run-time change whose values are each allowed but clash with the
    node's other parameters: it names what was being set, then the rule it breaks
    (``duration_s = 0.0015 clashes with the other parameters: warmup_s = 2.0 is invalid ...``)."""
    names = [p.name for p in parameters]
    if getattr(err, "field", None) in names or not names:
        return str(err)
    setting = ", ".join(f"{p.name} = {p.value!r}" for p in parameters)
    return f"{setting} clashes with the other parameters: {err}"


#: The truck's configuration file, shared by the nodes that model a truck.
CONFIG_SPEC = ParameterSpec.local(
    "config", "", "TwinConfig YAML of the truck: vehicle (masses, inertias, axle positions, tyres), strut geometry "
    "(piston and annulus areas, valve constants) and design; replaces vehicle_preset ('' = the preset)", read_only=True)


def truck_config(node: TwinNode, values: dict[str, Any]) -> TwinConfig:
    """The truck a node models: its ``config`` file, else its ``vehicle_preset``. ConfigError
    (the node cannot start) for an unreadable or invalid file, or when both are given."""
    if not values["config"]:
        return TwinConfig.default(values["vehicle_preset"])
    if "vehicle_preset" in node.given_parameters:
        raise ConfigError("vehicle_preset", values["vehicle_preset"], "not given with config (the file holds the vehicle)")
    check_readable_file("config", values["config"], "TwinConfig YAML file")
    return load_yaml(values["config"])
