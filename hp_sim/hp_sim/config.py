"""Typed, immutable configuration of the twin: vehicle, strut, design, road and run.

Every quantity is SI and every field name carries its unit.  Each field's description,
unit and allowed range are written once, as field metadata (:func:`quantity`): the
dataclass checks itself against it on construction, the ROS nodes generate their
parameter descriptors and checks from it (:mod:`hp_ros.params`), and the messages cite it.
A bad value raises :class:`ConfigError` naming the field, the value and the allowed range,
and, when the value looks like a unit slip (``charge_pressure_pa: 5.0``), the likely one.

``to_dict`` / ``from_dict`` (and the YAML helpers at the bottom) round-trip every config
exactly; an unknown field name is refused with the known ones.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, TypeVar

import numpy as np
import yaml

#: Corner order used everywhere (index 0..3).
CORNERS = ("FL", "FR", "RL", "RR")
#: The corners as design sections, vector names and flags (``rl.charge_pressure_pa``).
CORNER_KEYS = ("fl", "fr", "rl", "rr")
#: 0 degrees Celsius [K].
ZERO_CELSIUS_K = 273.15
#: The temperature a strut's gas charge p_a is specified at (20 C, as service manuals charge): at
#: absolute temperature T the same gas holds p_a V_a T / REFERENCE_TEMPERATURE_K (the gas law at
#: constant volume) [K].
REFERENCE_TEMPERATURE_K = ZERO_CELSIUS_K + 20.0
#: The axles, and the corners of each (the paper's design gives one strut set per axle).
AXLES = ("front", "rear")
AXLE_CORNERS = {"front": (0, 1), "rear": (2, 3)}
#: Axle of each corner, in corner order.
CORNER_AXLE = ("front", "front", "rear", "rear")


class ConfigError(ValueError):
    """A configuration value is invalid; the message names field, value and allowed range."""

    def __init__(self, field_name: str, value: Any, allowed: str) -> None:
        self.field = field_name
        self.value = value
        self.allowed = allowed
        super().__init__(f"{field_name} = {value!r} is invalid; allowed: {allowed}")


# --------------------------------------------------------------------------- quantities


def _interval(lo: float, hi: float, lo_open: bool, hi_open: bool, integer: bool = False) -> str:
    def f(v: float) -> str:
        return f"{int(v)}" if integer else f"{v:g}"

    if math.isinf(hi):
        return f"> {f(lo)}" if lo_open else f">= {f(lo)}"
    if math.isinf(lo):
        return f"< {f(hi)}" if hi_open else f"<= {f(hi)}"
    return f"in {'(' if lo_open else '['}{f(lo)}, {f(hi)}{')' if hi_open else ']'}"


@dataclass(frozen=True)
class Quantity:
    """What a field may hold: its meaning, SI unit and allowed values (field metadata).

    ``kind`` is float, int, bool or str.  Numbers have a range ``lo .. hi`` (closed unless
    ``lo_open`` / ``hi_open``); an int is accepted where a float is meant.  Strings may list
    ``choices``.  ``slips``: (factor, unit) pairs of likely unit mistakes: a value outside
    the range that would be inside once multiplied by ``factor`` gets "did you mean
    <value> <unit>?" in its error (``5.0`` Pa with ``(1e6, "MPa")``).
    """

    description: str
    kind: type
    unit: str = ""
    lo: float = -math.inf
    hi: float = math.inf
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple[str, ...] = ()
    slips: tuple[tuple[float, str], ...] = ()

    def allowed(self) -> str:
        if self.choices:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        if self.kind is bool:
            return "true or false"
        if self.kind is str:
            return "a string"
        what = "an integer" if self.kind is int else "a finite number"
        unit = f" {self.unit}" if self.unit else ""
        if math.isinf(self.lo) and math.isinf(self.hi):
            return what + unit
        return f"{what} {_interval(self.lo, self.hi, self.lo_open, self.hi_open, self.kind is int)}{unit}"

    def inside(self, v: float) -> bool:
        return not (v < self.lo or v > self.hi or (self.lo_open and v == self.lo) or (self.hi_open and v == self.hi))

    def check(self, name: str, value: Any) -> Any:
        """``value`` converted to ``kind`` (int -> float), or ConfigError naming ``name``."""
        if self.kind is bool:
            if not isinstance(value, (bool, np.bool_)):
                raise ConfigError(name, value, self.allowed())
            return bool(value)
        if self.kind is str:
            if not isinstance(value, str) or (self.choices and value not in self.choices):
                raise ConfigError(name, value, self.allowed())
            return value
        integral = isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))
        if self.kind is int:
            ok = integral
        else:
            ok = integral or isinstance(value, (float, np.floating))
        if not ok:
            raise ConfigError(name, value, self.allowed())
        v = int(value) if self.kind is int else float(value)
        if not math.isfinite(v) or not self.inside(v):
            raise ConfigError(name, value, self.allowed() + self._slip_hint(v))
        return v

    def _slip_hint(self, v: float) -> str:
        if not math.isfinite(v):
            return ""
        for factor, unit in self.slips:
            if self.inside(v * factor):
                return f" (did you mean {v:g} {unit} = {v * factor:g} {self.unit}?)"
        return ""


def quantity(default: Any, description: str, unit: str = "", lo: float = -math.inf, hi: float = math.inf, *,
             lo_open: bool = False, hi_open: bool = False, choices: tuple[str, ...] = (),
             slips: tuple[tuple[float, str], ...] = ()) -> Any:
    """A dataclass field with its :class:`Quantity` (kind taken from the default)."""
    kind = type(default) if isinstance(default, (bool, int, float, str)) else float
    q = Quantity(description, kind, unit, float(lo), float(hi), lo_open, hi_open, choices, slips)
    return field(default=default, metadata={"quantity": q})


def field_quantity(cls: type, name: str) -> Quantity:
    """The :class:`Quantity` of field ``name`` of config class ``cls`` (KeyError if none)."""
    for f in dataclasses.fields(cls):
        if f.name == name and "quantity" in f.metadata:
            return f.metadata["quantity"]
    raise KeyError(f"{cls.__name__} has no quantity field {name!r}")


def check_range(name: str, value: Any, lo: float = -math.inf, hi: float = math.inf, *,
                lo_open: bool = False, hi_open: bool = False, unit: str = "") -> float:
    """``value`` as float if it is a finite real inside the interval, else ConfigError."""
    return Quantity("", float, unit, lo, hi, lo_open, hi_open).check(name, value)


def check_choice(name: str, value: Any, choices: tuple[str, ...]) -> str:
    if value not in choices:
        raise ConfigError(name, value, "one of " + ", ".join(repr(c) for c in choices))
    return value


C = TypeVar("C", bound="_Config")


class _Config:
    """Mixin: field checks from the metadata, and the dict round trip (flat or nested)."""

    #: Nested config sections: field name -> class.
    SECTIONS: ClassVar[dict[str, type]] = {}

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            q = f.metadata.get("quantity")
            if q is not None:
                object.__setattr__(self, f.name, q.check(f.name, getattr(self, f.name)))
            elif f.name in self.SECTIONS and not isinstance(getattr(self, f.name), self.SECTIONS[f.name]):
                raise ConfigError(f.name, getattr(self, f.name), f"a {self.SECTIONS[f.name].__name__}")
        self._check()

    def _check(self) -> None:
        """Checks that involve several fields (subclasses)."""

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            v = getattr(self, f.name)
            out[f.name] = v.to_dict() if isinstance(v, _Config) else v
        return out

    @classmethod
    def from_dict(cls: type[C], data: Mapping[str, Any], prefix: str = "") -> C:
        if not isinstance(data, Mapping):
            raise ConfigError(prefix or cls.__name__, data, "a mapping of field names to values")
        known = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
        kwargs: dict[str, Any] = {}
        for key, value in data.items():
            name = str(key)
            if name not in known:
                raise ConfigError(prefix + name, value, "known fields: " + ", ".join(sorted(known)))
            sub = cls.SECTIONS.get(name)
            kwargs[name] = sub.from_dict(value, prefix + name + ".") if sub else value  # type: ignore[attr-defined]
        try:
            return cls(**kwargs)
        except ConfigError as err:
            if prefix and not err.field.startswith(prefix):
                raise ConfigError(prefix + err.field, err.value, err.allowed) from None
            raise


# --------------------------------------------------------------------------- vehicle

_MASS = ((1e3, "t"),)
_LENGTH = ((1e-3, "mm"), (1e-2, "cm"))


@dataclass(frozen=True)
class VehicleParams(_Config):
    """Rigid body + four unsprung masses (paper Table 1).  Use :meth:`preset`."""

    sprung_mass_kg: float = quantity(51_200.0, "Sprung (body) mass m_s", "kg", 500.0, 1.0e6, slips=_MASS)
    pitch_inertia_kg_m2: float = quantity(2_440.0, "Body pitch inertia I_p about the CG", "kg m^2", 10.0, 1.0e8)
    roll_inertia_kg_m2: float = quantity(3_800.0, "Body roll inertia I_r about the CG", "kg m^2", 10.0, 1.0e8)
    unsprung_mass_front_kg: float = quantity(280.0, "Unsprung mass of one front wheel", "kg", 1.0, 2.0e4, slips=_MASS)
    unsprung_mass_rear_kg: float = quantity(475.0, "Unsprung mass of one rear wheel", "kg", 1.0, 2.0e4, slips=_MASS)
    tyre_stiffness_front_n_m: float = quantity(1.86e6, "Vertical stiffness of one front tyre", "N/m", 1.0e4, 1.0e9,
                                               slips=((1e3, "kN/m"), (1e6, "MN/m")))
    tyre_stiffness_rear_n_m: float = quantity(1.86e6, "Vertical stiffness of one rear tyre", "N/m", 1.0e4, 1.0e9,
                                              slips=((1e3, "kN/m"), (1e6, "MN/m")))
    cg_to_front_axle_m: float = quantity(2.8, "Horizontal distance a from the CG to the front axle", "m", 0.05, 20.0,
                                         slips=_LENGTH)
    cg_to_rear_axle_m: float = quantity(2.6, "Horizontal distance b from the CG to the rear axle", "m", 0.05, 20.0,
                                        slips=_LENGTH)
    track_width_m: float = quantity(2.3, "Track width 2d (left to right wheel centre)", "m", 0.1, 20.0, slips=_LENGTH)
    gravity_m_s2: float = quantity(9.81, "Gravitational acceleration g", "m/s^2", 0.0, 100.0, lo_open=True)

    @staticmethod
    def preset(name: str) -> VehicleParams:
        """``paper``: Table 1 as published.  ``realistic``: same truck with plausible
        pitch/roll inertias (the paper's imply radii of gyration of 0.2-0.3 m)."""
        check_choice("vehicle.preset", name, VEHICLE_PRESETS)
        if name == "paper":
            return VehicleParams()
        return VehicleParams(pitch_inertia_kg_m2=3.0e5, roll_inertia_kg_m2=8.0e4)

    @property
    def wheelbase_m(self) -> float:
        return self.cg_to_front_axle_m + self.cg_to_rear_axle_m

    @property
    def half_track_m(self) -> float:
        return 0.5 * self.track_width_m

    def static_strut_load_n(self) -> tuple[float, float, float, float]:
        """Sprung weight carried by each strut at rest, FL FR RL RR (N)."""
        w = self.sprung_mass_kg * self.gravity_m_s2 / (2.0 * self.wheelbase_m)
        front, rear = w * self.cg_to_rear_axle_m, w * self.cg_to_front_axle_m
        return (front, front, rear, rear)

    def static_wheel_load_n(self) -> tuple[float, float, float, float]:
        """Static tyre load (strut load plus unsprung weight), FL FR RL RR (N)."""
        s = self.static_strut_load_n()
        g = self.gravity_m_s2
        mf, mr = self.unsprung_mass_front_kg * g, self.unsprung_mass_rear_kg * g
        return (s[0] + mf, s[1] + mf, s[2] + mr, s[3] + mr)


VEHICLE_PRESETS = ("paper", "realistic")


# --------------------------------------------------------------------------- strut

_AREA = ((1e-6, "mm^2"), (1e-4, "cm^2"))


@dataclass(frozen=True)
class StrutGeometry(_Config):
    """Strut constants the paper does not give (defaults of the model page), shared by all struts.

    ``spring_law``/``damping_law`` switch the strut to its linear limit (spring K0 at
    the static point, viscous damper) for cross-checks against linear theory.
    """

    piston_area_m2: float = quantity(math.pi / 4.0 * 0.110**2, "Piston (gas) area A_2", "m^2", 1.0e-5, 1.0,
                                     slips=_AREA)
    annulus_area_m2: float = quantity(math.pi / 4.0 * (0.110**2 - 0.090**2), "Annulus (oil) area A_3", "m^2", 1.0e-6,
                                      1.0, slips=_AREA)
    discharge_coefficient: float = quantity(0.7, "Orifice discharge coefficient C_d", "", 0.0, 1.0, lo_open=True)
    check_valve_coefficient: float = quantity(0.6, "Check-valve discharge coefficient C_f", "", 0.0, 1.0)
    check_valve_area_m2: float = quantity(1.41e-5, "Check-valve flow area A_f", "m^2", 0.0, 1.0e-2, slips=_AREA)
    polytropic_index: float = quantity(1.4, "Polytropic index r of the gas", "", 1.0, 1.67)
    oil_density_kg_m3: float = quantity(860.0, "Oil density rho", "kg/m^3", 100.0, 2000.0)
    limit_travel_m: float = quantity(0.10, "Travel [f_d] from static to the bump and rebound stops", "m", 0.0, 1.0,
                                     lo_open=True, slips=_LENGTH)
    stop_stiffness_n_m: float = quantity(1.0e7, "Stiffness of the bump and rebound stops", "N/m", 0.0, 1.0e9,
                                         lo_open=True)
    gas_stop_fraction: float = quantity(0.8, "Bump stop at this fraction of the travel that collapses the gas", "",
                                        0.0, 1.0, lo_open=True, hi_open=True)
    spring_law: str = quantity("gas", "Spring: the polytropic gas ('gas') or its linear limit ('linear')",
                               choices=("gas", "linear"))
    damping_law: str = quantity("orifice", "Damper: the orifice law ('orifice') or a viscous one ('linear')",
                                choices=("orifice", "linear"))
    linear_damping_n_s_m: float = quantity(0.0, "Viscous damping of damping_law 'linear'", "N s/m", 0.0, 1.0e8)
    seal_friction_velocity_m_s: float = quantity(0.01, "Stroke rate over which the seal friction changes sign: "
                                                 "F = F_s v / sqrt(v^2 + v_s^2)", "m/s", 1.0e-5, 1.0)

    def _check(self) -> None:
        if self.annulus_area_m2 >= self.piston_area_m2:
            raise ConfigError("annulus_area_m2", self.annulus_area_m2,
                              f"below piston_area_m2 = {self.piston_area_m2:g} m^2 (the annulus is the piston minus the rod)")


#: Paper Table 2 box, per strut: (low, high) in SI.
TABLE2_BOUNDS = {
    "charge_pressure_pa": (2.5e6, 7.5e6),
    "gas_volume_m3": (2.29e-3, 6.87e-3),
    "orifice_diameter_m": (2.5e-3, 7.5e-3),
}
#: The three design variables of one strut, in vector order.
STRUT_FIELDS = tuple(TABLE2_BOUNDS)


@dataclass(frozen=True)
class StrutDesign(_Config):
    """The three design variables of one strut (paper Table 2), and its seals' friction.

    The ranges are what a hydro-pneumatic strut of a haul truck can physically be (a
    precharge of 1 to 300 bar at 20 C, 10 mL to 100 L of gas, a 0.1 to 50 mm orifice); the
    paper's optimisation box is :data:`TABLE2_BOUNDS` (:meth:`check_table2`). The precharge is
    the pressure at :data:`REFERENCE_TEMPERATURE_K`. ``seal_friction_n`` is not a design
    variable (not in the vectors, :data:`STRUT_FIELDS`): the Coulomb friction of a real strut's
    rod seals, which the paper's model has not (0: the paper's strut).
    """

    charge_pressure_pa: float = quantity(5.0e6, "Gas precharge pressure p_a (absolute, at 20 C)", "Pa", 1.0e5, 3.0e7,
                                         slips=((1e6, "MPa"), (1e5, "bar"), (1e3, "kPa")))
    gas_volume_m3: float = quantity(4.5e-3, "Gas volume V_a at precharge", "m^3", 1.0e-5, 0.1,
                                    slips=((1e-3, "L"), (1e-6, "mL")))
    orifice_diameter_m: float = quantity(5.0e-3, "Damping orifice diameter D_d", "m", 1.0e-4, 0.05,
                                         slips=((1e-3, "mm"),))
    seal_friction_n: float = quantity(0.0, "Coulomb friction of the rod seals (opposes the stroke rate)", "N", 0.0,
                                      1.0e5)

    def check_table2(self, prefix: str = "") -> None:
        """Raise unless every variable lies inside the paper's Table 2 box."""
        for name, (lo, hi) in TABLE2_BOUNDS.items():
            check_range(prefix + name, getattr(self, name), lo, hi, unit=field_quantity(StrutDesign, name).unit)


def design_bounds(table2: bool) -> dict[str, tuple[float, float]]:
    """(low, high) of each strut variable: the paper's box when ``table2``, else the physical
    ranges of :class:`StrutDesign`."""
    if table2:
        return dict(TABLE2_BOUNDS)
    return {name: (field_quantity(StrutDesign, name).lo, field_quantity(StrutDesign, name).hi) for name in STRUT_FIELDS}


def strut_design(part: str, charge_pressure_pa: Any, gas_volume_m3: Any, orifice_diameter_m: Any,
                 seal_friction_n: Any = 0.0) -> StrutDesign:
    """StrutDesign whose validation errors name the axle or corner ``part``
    (``front.gas_volume_m3``, ``rl.charge_pressure_pa``)."""
    try:
        return StrutDesign(charge_pressure_pa, gas_volume_m3, orifice_diameter_m, seal_friction_n)
    except ConfigError as err:
        raise ConfigError(f"{part}.{err.field}", err.value, err.allowed) from None


def _vector_values(x: Any, names: tuple[str, ...], what: str) -> list[Any]:
    vals = list(x)
    if len(vals) != len(names):
        raise ConfigError(f"{what} vector", vals, f"{len(names)} values " + ", ".join(names))
    return vals


@dataclass(frozen=True)
class SuspensionDesign(_Config):
    """Front and rear strut designs: the axle form, the paper's six optimisation variables.

    The physics runs per corner; :meth:`corners` is the one mapping onto the four struts
    (front -> FL and FR, rear -> RL and RR).  Everything that accepts a design accepts
    this form or :class:`CornerDesign`.
    """

    SECTIONS: ClassVar[dict[str, type]] = {"front": StrutDesign, "rear": StrutDesign}

    front: StrutDesign = field(default_factory=StrutDesign)
    rear: StrutDesign = field(default_factory=StrutDesign)

    #: Order of :meth:`to_vector`.
    VECTOR_NAMES: ClassVar[tuple[str, ...]] = tuple(f"{axle}.{name}" for axle in AXLES for name in STRUT_FIELDS)

    def to_vector(self) -> tuple[float, ...]:
        return tuple(float(getattr(getattr(self, axle), name)) for axle in AXLES for name in STRUT_FIELDS)

    @staticmethod
    def from_vector(x: Any) -> SuspensionDesign:
        vals = _vector_values(x, SuspensionDesign.VECTOR_NAMES, "design")
        return SuspensionDesign(strut_design("front", *vals[:3]), strut_design("rear", *vals[3:]))

    def corners(self) -> CornerDesign:
        """The per-corner design: the front set on FL and FR, the rear set on RL and RR."""
        return CornerDesign(self.front, self.front, self.rear, self.rear)

    def check_table2(self) -> None:
        self.front.check_table2("front.")
        self.rear.check_table2("rear.")


@dataclass(frozen=True)
class CornerDesign(_Config):
    """One strut design per corner, FL, FR, RL, RR (twelve variables): what a real truck
    has, where one strut can leak while the other three are fine.

    :meth:`SuspensionDesign.corners` maps the paper's axle form onto it; ``from_dict`` reads
    either a per-corner mapping (``{fl: ..., fr: ..., rl: ..., rr: ...}``, a missing corner
    takes the default strut) or an axle-form one (``{front: ..., rear: ...}``, the study's six
    variables).  Errors name the corner (``rl.charge_pressure_pa``).
    """

    SECTIONS: ClassVar[dict[str, type]] = {key: StrutDesign for key in CORNER_KEYS}

    fl: StrutDesign = field(default_factory=StrutDesign)
    fr: StrutDesign = field(default_factory=StrutDesign)
    rl: StrutDesign = field(default_factory=StrutDesign)
    rr: StrutDesign = field(default_factory=StrutDesign)

    #: Order of :meth:`to_vector`: corner by corner (FL, FR, RL, RR), STRUT_FIELDS within.
    VECTOR_NAMES: ClassVar[tuple[str, ...]] = tuple(f"{key}.{name}" for key in CORNER_KEYS for name in STRUT_FIELDS)

    @property
    def struts(self) -> tuple[StrutDesign, StrutDesign, StrutDesign, StrutDesign]:
        """The four strut designs in corner order."""
        return (self.fl, self.fr, self.rl, self.rr)

    def to_vector(self) -> tuple[float, ...]:
        return tuple(float(getattr(strut, name)) for strut in self.struts for name in STRUT_FIELDS)

    @staticmethod
    def from_vector(x: Any) -> CornerDesign:
        vals = _vector_values(x, CornerDesign.VECTOR_NAMES, "corner design")
        return CornerDesign(*(strut_design(key, *vals[3 * i : 3 * i + 3]) for i, key in enumerate(CORNER_KEYS)))

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], prefix: str = "") -> CornerDesign:
        if isinstance(data, Mapping) and data and set(map(str, data)) <= set(AXLES):
            return SuspensionDesign.from_dict(data, prefix).corners()
        if isinstance(data, Mapping) and set(map(str, data)) & set(AXLES):
            key = next(k for k in data if str(k) in AXLES)
            raise ConfigError(f"{prefix}{key}", data[key], "either the corners " + ", ".join(CORNER_KEYS) +
                              " or the axles " + ", ".join(AXLES) + ", not both")
        return super().from_dict(data, prefix)

    def axle_symmetric(self) -> bool:
        """True when FL equals FR and RL equals RR (an axle-form design)."""
        return self.fl == self.fr and self.rl == self.rr

    def axles(self) -> SuspensionDesign:
        """The axle form of an axle-symmetric design; ConfigError naming the first corner
        variable that differs from its axle partner otherwise."""
        for first, second in ((0, 1), (2, 3)):
            a, b = self.struts[first], self.struts[second]
            for name in STRUT_FIELDS:
                if getattr(a, name) != getattr(b, name):
                    raise ConfigError(f"{CORNER_KEYS[second]}.{name}", getattr(b, name),
                                      f"equal to {CORNER_KEYS[first]}.{name} = {getattr(a, name)!r} "
                                      "(an axle-form design has one strut set per axle)")
        return SuspensionDesign(self.fl, self.rl)

    def check_table2(self) -> None:
        for key, strut in zip(CORNER_KEYS, self.struts):
            strut.check_table2(key + ".")


#: A design in either form; every physics function accepts both.
AnyDesign = SuspensionDesign | CornerDesign


def as_corner_design(design: AnyDesign) -> CornerDesign:
    """``design`` in the per-corner form (an axle form through :meth:`SuspensionDesign.corners`)."""
    if isinstance(design, SuspensionDesign):
        return design.corners()
    if isinstance(design, CornerDesign):
        return design
    raise ConfigError("design", design, "a SuspensionDesign or a CornerDesign")


#: Column of each design variable in a design vector (SuspensionDesign.VECTOR_NAMES).
DESIGN_COLUMNS = {name: k for k, name in enumerate(SuspensionDesign.VECTOR_NAMES)}
#: Column of the precharge pressure of each axle.
PRECHARGE_COLUMNS = {axle: DESIGN_COLUMNS[f"{axle}.charge_pressure_pa"] for axle in AXLES}


# --------------------------------------------------------------------------- road and run

#: ISO 8608 class geometric-mean G_q(n0), m^3 (n0 = 0.1 1/m).
ISO8608_GQ_M3 = {
    "A": 16e-6,
    "B": 64e-6,
    "C": 256e-6,
    "D": 1024e-6,
    "E": 4096e-6,
    "F": 16384e-6,
    "G": 65536e-6,
    "H": 262144e-6,
}
ROAD_CLASSES = tuple(ISO8608_GQ_M3)


@dataclass(frozen=True)
class RoadConfig(_Config):
    """ISO 8608 random road (paper eq. 18) driven at constant speed."""

    road_class: str = quantity("C", "ISO 8608 road class", choices=ROAD_CLASSES)
    speed_m_s: float = quantity(20.0, "Vehicle forward speed u", "m/s", 0.1, 100.0, slips=((1 / 3.6, "km/h"),))
    road_seed: int = quantity(0, "Seed of the road realisation (same seed, same road)", "", 0, 2**31 - 1)
    correlated_tracks: bool = quantity(False, "Left and right tracks of one isotropic surface (else independent)")
    reference_frequency_1_m: float = quantity(0.1, "Reference spatial frequency n_0", "1/m", 0.0, 10.0, lo_open=True)
    lowest_frequency_1_m: float = quantity(0.01, "Lowest spatial frequency n_1 of the road model", "1/m", 0.0, 10.0,
                                           lo_open=True)

    def _check(self) -> None:
        if self.lowest_frequency_1_m > self.reference_frequency_1_m:
            raise ConfigError("lowest_frequency_1_m", self.lowest_frequency_1_m,
                              f"<= reference_frequency_1_m = {self.reference_frequency_1_m:g} 1/m")

    @property
    def roughness_m3(self) -> float:
        return ISO8608_GQ_M3[self.road_class]

    @property
    def std_m(self) -> float:
        """Stationary standard deviation of the elevation, sqrt(pi n0^2 Gq / (2 n1))."""
        n0, n1 = self.reference_frequency_1_m, self.lowest_frequency_1_m
        return math.sqrt(math.pi * n0**2 * self.roughness_m3 / (2.0 * n1))


@dataclass(frozen=True)
class RunConfig(_Config):
    """Integrator step, run length and the warm-up excluded from every metric."""

    step_s: float = quantity(1.0e-3, "Integrator step (and sample period)", "s", 1.0e-6, 5.0e-3, slips=((1e-3, "ms"),))
    duration_s: float = quantity(20.0, "Run length (a whole number of steps)", "s", 0.0, 1.0e5, lo_open=True)
    warmup_s: float = quantity(2.0, "Initial part of a run left out of every metric", "s", 0.0, 1.0e5)

    def _check(self) -> None:
        if self.warmup_s >= self.duration_s:
            raise ConfigError("warmup_s", self.warmup_s, f"below duration_s = {self.duration_s:g} s")
        steps = self.duration_s / self.step_s
        if abs(steps - round(steps)) > 1e-6 + 1e-12 * steps:
            raise ConfigError("duration_s", self.duration_s, f"a whole number of steps of step_s = {self.step_s:g} s")
        if round(steps) < 2:
            raise ConfigError("duration_s", self.duration_s, f"at least 2 steps of step_s = {self.step_s:g} s")

    @property
    def n_steps(self) -> int:
        return int(round(self.duration_s / self.step_s))

    @property
    def warmup_steps(self) -> int:
        return int(math.ceil(self.warmup_s / self.step_s - 1e-9))


@dataclass(frozen=True)
class TwinConfig(_Config):
    """Everything one simulated run needs; the unit of YAML config files.

    ``design`` is per corner (:class:`CornerDesign`), as on a real truck; the axle form
    (a ``{front: ..., rear: ...}`` section, or a :class:`SuspensionDesign` given to the
    constructor) is read as its :meth:`SuspensionDesign.corners`.
    """

    SECTIONS: ClassVar[dict[str, type]] = {"vehicle": VehicleParams, "strut": StrutGeometry,
                                           "design": CornerDesign, "road": RoadConfig, "run": RunConfig}

    vehicle: VehicleParams = field(default_factory=VehicleParams)
    strut: StrutGeometry = field(default_factory=StrutGeometry)
    design: CornerDesign = field(default_factory=CornerDesign)
    road: RoadConfig = field(default_factory=RoadConfig)
    run: RunConfig = field(default_factory=RunConfig)

    def __post_init__(self) -> None:
        if isinstance(self.design, SuspensionDesign):
            object.__setattr__(self, "design", self.design.corners())
        super().__post_init__()

    @staticmethod
    def default(preset: str = "paper") -> TwinConfig:
        return TwinConfig(vehicle=VehicleParams.preset(preset))


# --------------------------------------------------------------------------- YAML

class _Loader(yaml.SafeLoader):
    """YAML 1.2 numbers: ``1e-3`` and ``5e6`` are floats (YAML 1.1 reads them as strings)."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                    |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                    |[-+]?\.(?:inf|Inf|INF)
                    |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."),
)


def read_yaml(path: str | Path) -> Any:
    """A YAML file with YAML 1.2 numbers (``1e-3`` is a float); ConfigError naming the file
    when it cannot be read or parsed."""
    p = Path(path)
    try:
        return yaml.load(p.read_text(encoding="utf-8"), Loader=_Loader)  # noqa: S506 (a SafeLoader)
    except OSError as exc:
        raise ConfigError(str(p), "(unreadable)", f"a readable YAML file ({exc.strerror or exc})") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"{p}:{mark.line + 1}" if mark is not None else str(p)
        raise ConfigError(where, "(not YAML)", f"valid YAML ({getattr(exc, 'problem', None) or exc})") from None


def load_yaml(path: str | Path) -> TwinConfig:
    """Read a :class:`TwinConfig` from YAML; missing sections take their defaults.

    A top-level ``preset: paper|realistic`` selects the vehicle preset that the
    ``vehicle`` section then overrides field by field.
    """
    data = read_yaml(path) or {}
    if not isinstance(data, dict):
        raise ConfigError(str(path), data, "a YAML mapping")
    data = dict(data)
    preset = data.pop("preset", "paper")
    base = VehicleParams.preset(preset).to_dict()
    base.update(data.get("vehicle") or {})
    data["vehicle"] = base
    return TwinConfig.from_dict(data)


def dump_yaml(config: TwinConfig, path: str | Path) -> None:
    Path(path).write_text(yaml.safe_dump(config.to_dict(), sort_keys=False))


def params_file_text(design: AnyDesign, extra: Mapping[str, Any] | None = None, node: str = "/**",
                     comment: str = "") -> str:
    """A ROS 2 ``--params-file`` YAML for a simulator node: its twelve per-corner design
    parameters (``fl.charge_pressure_pa`` ... ``rr.orifice_diameter_m``, nested per corner)
    after the ``extra`` parameters (e.g. ``config``: a TwinConfig file). ``node`` is the node
    the file applies to (``/**``: any node in any namespace); ``comment`` heads the file."""
    params: dict[str, Any] = dict(extra or {})
    for key, strut in zip(CORNER_KEYS, as_corner_design(design).struts):
        params[key] = {name: float(getattr(strut, name)) for name in STRUT_FIELDS}
    header = "".join(f"# {line}\n" for line in comment.splitlines())
    return header + yaml.safe_dump({node: {"ros__parameters": params}}, sort_keys=False)
