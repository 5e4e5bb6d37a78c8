"""ROS parameters of the hp-twin nodes, generated from the configs' field metadata.

A :class:`ParameterSpec` is one node parameter: its name, default, the
:class:`hp_sim.config.Quantity` it holds (description, unit, allowed values) and whether it
can change at run time. :meth:`ParameterSpec.of` takes the quantity from a config field
(``RunConfig.duration_s``), so the range a node enforces is the config's, written once;
:meth:`ParameterSpec.local` describes a node-only parameter.

* :func:`declare` declares specs on a node with descriptors (description with the unit,
  range or choices, read-only) and returns the values in effect. Every spec is declared
  with dynamic typing and checked here, so ``-p duration_s:=20`` (an integer for a float)
  is accepted and a value of the wrong type is refused with the same one-line reason as an
  out-of-range one (ValueError: the node exits 2 with "cannot start").
* A spec's ``aliases`` are deprecated names of the parameter (earlier releases): given at
  start-up (command line, ``--params-file``) they set the parameter, with a warning; set
  at run time they are refused with a reason naming the new name. One alias may stand for
  several parameters (the simulator's ``front.charge_pressure_pa`` sets ``fl.`` and ``fr.``).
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
from rclpy.node import Node
from rclpy.parameter import Parameter

from hp_sim.config import ConfigError, Quantity, TwinConfig, field_quantity, load_yaml
from hp_sim.csvtable import check_readable_file

__all__ = ["ParameterSpec", "declare", "refuse_unknown", "check_parameters", "values_of", "clash_reason", "CONFIG_SPEC",
           "truck_config"]


@dataclass(frozen=True)
class ParameterSpec:
    """One node parameter (see the module docstring)."""

    name: str
    default: Any
    quantity: Quantity
    read_only: bool = False
    aliases: tuple[str, ...] = ()

    @staticmethod
    def of(cls: type, field_name: str, *, name: str | None = None, default: Any = None, read_only: bool = False,
           lo: float | None = None, hi: float | None = None, aliases: tuple[str, ...] = ()) -> ParameterSpec:
        """The parameter of config field ``cls.field_name`` (named ``name``, default the
        field's default); ``lo`` / ``hi`` narrow its range; ``aliases``: the parameter's
        deprecated names on this node."""
        q = field_quantity(cls, field_name)
        if lo is not None or hi is not None:
            q = dataclasses.replace(q, lo=q.lo if lo is None else float(lo), hi=q.hi if hi is None else float(hi),
                                    lo_open=q.lo_open and lo is None, hi_open=q.hi_open and hi is None)
        f = next(f for f in dataclasses.fields(cls) if f.name == field_name)
        return ParameterSpec(name or field_name, f.default if default is None else default, q, read_only, aliases)

    @staticmethod
    def local(name: str, default: Any, description: str, unit: str = "", lo: float = -math.inf,
              hi: float = math.inf, *, choices: tuple[str, ...] = (), read_only: bool = False,
              aliases: tuple[str, ...] = ()) -> ParameterSpec:
        """A node-only parameter (kind from the default)."""
        kind = type(default) if isinstance(default, (bool, int, float, str)) else float
        q = Quantity(description, kind, unit, float(lo), float(hi), choices=choices)
        return ParameterSpec(name, default, q, read_only, aliases)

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


def declare(node: Node, specs: Sequence[ParameterSpec]) -> dict[str, Any]:
    """Declare every spec on ``node``; returns the values in effect (overrides applied,
    converted to the spec's type). A start-up value the spec refuses raises ValueError
    naming it (the node then cannot start).

    The value is checked here before the full descriptor (ranges, read-only) is applied,
    so a bad value is reported with the spec's reason, not as an rclpy exception."""
    values = {}
    for spec in specs:
        alias_value = None
        for alias in spec.aliases:
            if node.has_parameter(alias):  # an alias of several parameters (an axle name of two corners)
                old = node.get_parameter(alias).value
            else:
                targets = [s.name for s in specs if alias in s.aliases]
                old = node.declare_parameter(alias, None, ParameterDescriptor(
                    description=f"deprecated name of {', '.join(targets)}", dynamic_typing=True)).value
            if old is not None:
                node.get_logger().warning(f"parameter {alias} is deprecated: use {spec.name} (taking {alias} = {old!r})")
                alias_value = old
        plain = ParameterDescriptor(description=spec.description(), dynamic_typing=True)
        if alias_value is not None and spec.name not in getattr(node, "_parameter_overrides", {}):  # the new name wins
            value = node.declare_parameter(spec.name, alias_value, plain, ignore_override=True).value
        else:
            value = node.declare_parameter(spec.name, spec.default, plain).value
        values[spec.name] = spec.convert(value)
        node.set_descriptor(spec.name, spec.descriptor())
    return values


def refuse_unknown(node: Node) -> None:
    """ValueError (the node cannot start) when a start-up value (``-p``, ``--params-file``)
    names a parameter the node did not declare: a typo would otherwise be ignored silently."""
    overrides = getattr(node, "_parameter_overrides", {})  # rclpy's start-up values for this node
    unknown = sorted(n for n in overrides if not node.has_parameter(n))
    if unknown:
        hint = difflib.get_close_matches(unknown[0], list(node._parameters), n=1)
        raise ValueError(f"parameter {unknown[0]!r} is not a parameter of this node"
                         + (f" (did you mean {hint[0]!r}?)" if hint else "")
                         + (f"; also unknown: {', '.join(unknown[1:])}" if unknown[1:] else "")
                         + f"; `{node.get_name()} --help` lists them")


def check_parameters(specs: Sequence[ParameterSpec], parameters: list[Parameter]) -> SetParametersResult:
    """The on-set-parameters verdict for the specs' ranges and choices (first reason wins)."""
    by_name = {s.name: s for s in specs}
    aliases: dict[str, list[str]] = {}
    for s in specs:
        for a in s.aliases:
            aliases.setdefault(a, []).append(s.name)
    for parameter in parameters:
        if parameter.name in aliases:
            return SetParametersResult(successful=False, reason=(
                f"{parameter.name} is a deprecated name read at start-up only; set {' and '.join(aliases[parameter.name])}"))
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


def truck_config(node: Node, values: dict[str, Any]) -> TwinConfig:
    """The truck a node models: its ``config`` file, else its ``vehicle_preset``. ConfigError
    (the node cannot start) for an unreadable or invalid file, or when both are given."""
    if not values["config"]:
        return TwinConfig.default(values["vehicle_preset"])
    if "vehicle_preset" in getattr(node, "_parameter_overrides", {}):
        raise ConfigError("vehicle_preset", values["vehicle_preset"], "not given with config (the file holds the vehicle)")
    check_readable_file("config", values["config"], "TwinConfig YAML file")
    return load_yaml(values["config"])
