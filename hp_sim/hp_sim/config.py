"""Typed, immutable configuration of the twin: vehicle, strut, design, road and run.

Every quantity is SI and every field name carries its unit.  Each dataclass validates
itself on construction and raises :class:`ConfigError` naming the field, the value and
the allowed range, so a bad value never reaches the integrator.  ``to_dict`` /
``from_dict`` (and the YAML helpers at the bottom) round-trip every config exactly.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import yaml

#: Corner order used everywhere (index 0..3).
CORNERS = ("FL", "FR", "RL", "RR")


class ConfigError(ValueError):
    """A configuration value is invalid; the message names field, value and allowed range."""

    def __init__(self, field_name: str, value: Any, allowed: str) -> None:
        self.field = field_name
        self.value = value
        self.allowed = allowed
        super().__init__(f"{field_name} = {value!r} is invalid; allowed: {allowed}")


def check_range(
    name: str,
    value: Any,
    lo: float = -math.inf,
    hi: float = math.inf,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
) -> float:
    """Return ``value`` as float if it is a finite real inside the interval, else raise."""
    lb = "(" if lo_open else "["
    rb = ")" if hi_open else "]"
    allowed = f"a finite number in {lb}{lo:g}, {hi:g}{rb}"
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ConfigError(name, value, allowed)
    v = float(value)
    if not math.isfinite(v):
        raise ConfigError(name, value, allowed)
    if v < lo or v > hi or (lo_open and v == lo) or (hi_open and v == hi):
        raise ConfigError(name, value, allowed)
    return v


def check_choice(name: str, value: Any, choices: tuple[str, ...]) -> str:
    if value not in choices:
        raise ConfigError(name, value, "one of " + ", ".join(repr(c) for c in choices))
    return value


class _Config:
    """Mixin: dict round trip for flat or nested frozen dataclasses."""

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            v = getattr(self, f.name)
            out[f.name] = v.to_dict() if isinstance(v, _Config) else v
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], prefix: str = ""):
        if not isinstance(data, Mapping):
            raise ConfigError(prefix or cls.__name__, data, "a mapping of field names to values")
        known = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
        for key in data:
            if key not in known:
                raise ConfigError(prefix + str(key), data[key], "known fields: " + ", ".join(known))
        kwargs: dict[str, Any] = {}
        for key, value in data.items():
            sub = _NESTED.get((cls.__name__, key))
            kwargs[key] = sub.from_dict(value, prefix + key + ".") if sub else value
        try:
            return cls(**kwargs)
        except ConfigError as err:
            if prefix and not err.field.startswith(prefix):
                raise ConfigError(prefix + err.field, err.value, err.allowed) from None
            raise


# --------------------------------------------------------------------------- vehicle


@dataclass(frozen=True)
class VehicleParams(_Config):
    """Rigid body + four unsprung masses (paper Table 1).  Use :meth:`preset`."""

    sprung_mass_kg: float = 51_200.0
    pitch_inertia_kg_m2: float = 2_440.0
    roll_inertia_kg_m2: float = 3_800.0
    unsprung_mass_front_kg: float = 280.0
    unsprung_mass_rear_kg: float = 475.0
    tyre_stiffness_front_n_m: float = 1.86e6
    tyre_stiffness_rear_n_m: float = 1.86e6
    cg_to_front_axle_m: float = 2.8
    cg_to_rear_axle_m: float = 2.6
    track_width_m: float = 2.3
    gravity_m_s2: float = 9.81

    def __post_init__(self) -> None:
        for name in (
            "sprung_mass_kg",
            "pitch_inertia_kg_m2",
            "roll_inertia_kg_m2",
            "unsprung_mass_front_kg",
            "unsprung_mass_rear_kg",
            "tyre_stiffness_front_n_m",
            "tyre_stiffness_rear_n_m",
            "cg_to_front_axle_m",
            "cg_to_rear_axle_m",
            "track_width_m",
        ):
            check_range(name, getattr(self, name), 0.0, lo_open=True)
        check_range("gravity_m_s2", self.gravity_m_s2, 0.0, 100.0, lo_open=True)

    @staticmethod
    def preset(name: str) -> "VehicleParams":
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


@dataclass(frozen=True)
class StrutGeometry(_Config):
    """Strut constants the paper does not give (model.md defaults), shared by all struts.

    ``spring_law``/``damping_law`` switch the strut to its linear limit (spring K0 at
    the static point, viscous damper) for cross-checks against linear theory.
    """

    piston_area_m2: float = math.pi / 4.0 * 0.110**2
    annulus_area_m2: float = math.pi / 4.0 * (0.110**2 - 0.090**2)
    discharge_coefficient: float = 0.7
    check_valve_coefficient: float = 0.6
    check_valve_area_m2: float = 1.41e-5
    polytropic_index: float = 1.4
    oil_density_kg_m3: float = 860.0
    limit_travel_m: float = 0.10
    stop_stiffness_n_m: float = 1.0e7
    gas_stop_fraction: float = 0.8
    spring_law: str = "gas"
    damping_law: str = "orifice"
    linear_damping_n_s_m: float = 0.0

    def __post_init__(self) -> None:
        check_range("piston_area_m2", self.piston_area_m2, 0.0, 1.0, lo_open=True)
        check_range("annulus_area_m2", self.annulus_area_m2, 0.0, 1.0, lo_open=True)
        check_range("discharge_coefficient", self.discharge_coefficient, 0.0, 1.0, lo_open=True)
        check_range("check_valve_coefficient", self.check_valve_coefficient, 0.0, 1.0)
        check_range("check_valve_area_m2", self.check_valve_area_m2, 0.0, 1.0)
        check_range("polytropic_index", self.polytropic_index, 1.0, 1.67)
        check_range("oil_density_kg_m3", self.oil_density_kg_m3, 100.0, 2000.0)
        check_range("limit_travel_m", self.limit_travel_m, 0.0, 1.0, lo_open=True)
        check_range("stop_stiffness_n_m", self.stop_stiffness_n_m, 0.0, 1e9, lo_open=True)
        check_range("gas_stop_fraction", self.gas_stop_fraction, 0.0, 1.0, lo_open=True, hi_open=True)
        check_choice("spring_law", self.spring_law, ("gas", "linear"))
        check_choice("damping_law", self.damping_law, ("orifice", "linear"))
        check_range("linear_damping_n_s_m", self.linear_damping_n_s_m, 0.0, 1e8)


#: Paper Table 2 box, per strut: (low, high) in SI.
TABLE2_BOUNDS = {
    "charge_pressure_pa": (2.5e6, 7.5e6),
    "gas_volume_m3": (2.29e-3, 6.87e-3),
    "orifice_diameter_m": (2.5e-3, 7.5e-3),
}


@dataclass(frozen=True)
class StrutDesign(_Config):
    """The three design variables of one strut (paper Table 2)."""

    charge_pressure_pa: float = 5.0e6
    gas_volume_m3: float = 4.5e-3
    orifice_diameter_m: float = 5.0e-3

    def __post_init__(self) -> None:
        check_range("charge_pressure_pa", self.charge_pressure_pa, 0.0, 1e9, lo_open=True)
        check_range("gas_volume_m3", self.gas_volume_m3, 0.0, 1.0, lo_open=True)
        check_range("orifice_diameter_m", self.orifice_diameter_m, 0.0, 0.1, lo_open=True)

    def check_table2(self, prefix: str = "") -> None:
        """Raise unless every variable lies inside the paper's Table 2 box."""
        for name, (lo, hi) in TABLE2_BOUNDS.items():
            check_range(prefix + name, getattr(self, name), lo, hi)


def strut_design(axle: str, charge_pressure_pa, gas_volume_m3, orifice_diameter_m) -> StrutDesign:
    """StrutDesign whose validation errors name the axle (``front.gas_volume_m3``)."""
    try:
        return StrutDesign(charge_pressure_pa, gas_volume_m3, orifice_diameter_m)
    except ConfigError as err:
        raise ConfigError(f"{axle}.{err.field}", err.value, err.allowed) from None


@dataclass(frozen=True)
class SuspensionDesign(_Config):
    """Front and rear strut designs (the six optimisation variables)."""

    front: StrutDesign = field(default_factory=StrutDesign)
    rear: StrutDesign = field(default_factory=StrutDesign)

    def __post_init__(self) -> None:
        for name in ("front", "rear"):
            if not isinstance(getattr(self, name), StrutDesign):
                raise ConfigError(name, getattr(self, name), "a StrutDesign")

    #: Order of :meth:`to_vector`.
    VECTOR_NAMES = (
        "front.charge_pressure_pa",
        "front.gas_volume_m3",
        "front.orifice_diameter_m",
        "rear.charge_pressure_pa",
        "rear.gas_volume_m3",
        "rear.orifice_diameter_m",
    )

    def to_vector(self) -> tuple[float, ...]:
        f, r = self.front, self.rear
        return (
            f.charge_pressure_pa,
            f.gas_volume_m3,
            f.orifice_diameter_m,
            r.charge_pressure_pa,
            r.gas_volume_m3,
            r.orifice_diameter_m,
        )

    @staticmethod
    def from_vector(x) -> "SuspensionDesign":
        vals = [float(v) for v in x]
        if len(vals) != 6:
            raise ConfigError("design vector", list(x), "6 values " + ", ".join(SuspensionDesign.VECTOR_NAMES))
        return SuspensionDesign(strut_design("front", *vals[:3]), strut_design("rear", *vals[3:]))

    def check_table2(self) -> None:
        self.front.check_table2("front.")
        self.rear.check_table2("rear.")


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


@dataclass(frozen=True)
class RoadConfig(_Config):
    """ISO 8608 random road (paper eq. 18) driven at constant speed."""

    iso_class: str = "C"
    speed_m_s: float = 20.0
    seed: int = 0
    correlated: bool = False
    reference_frequency_1_m: float = 0.1
    lowest_frequency_1_m: float = 0.01

    def __post_init__(self) -> None:
        check_choice("iso_class", self.iso_class, tuple(ISO8608_GQ_M3))
        check_range("speed_m_s", self.speed_m_s, 0.0, 100.0, lo_open=True)
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError("seed", self.seed, "an integer >= 0")
        if not isinstance(self.correlated, bool):
            raise ConfigError("correlated", self.correlated, "true or false")
        check_range("reference_frequency_1_m", self.reference_frequency_1_m, 0.0, 10.0, lo_open=True)
        check_range("lowest_frequency_1_m", self.lowest_frequency_1_m, 0.0, self.reference_frequency_1_m, lo_open=True)

    @property
    def roughness_m3(self) -> float:
        return ISO8608_GQ_M3[self.iso_class]

    @property
    def std_m(self) -> float:
        """Stationary standard deviation of the elevation, sqrt(pi n0^2 Gq / (2 n1))."""
        n0, n1 = self.reference_frequency_1_m, self.lowest_frequency_1_m
        return math.sqrt(math.pi * n0**2 * self.roughness_m3 / (2.0 * n1))


@dataclass(frozen=True)
class RunConfig(_Config):
    """Integrator step, run length and the warm-up excluded from every metric."""

    step_s: float = 1.0e-3
    duration_s: float = 20.0
    warmup_s: float = 2.0

    def __post_init__(self) -> None:
        check_range("step_s", self.step_s, 1e-6, 5e-3)
        check_range("duration_s", self.duration_s, 0.0, 1e5, lo_open=True)
        check_range("warmup_s", self.warmup_s, 0.0, self.duration_s, hi_open=True)
        steps = self.duration_s / self.step_s
        if abs(steps - round(steps)) > 1e-6 * max(1.0, steps):
            raise ConfigError("duration_s", self.duration_s, f"a whole number of steps of step_s = {self.step_s:g} s")

    @property
    def n_steps(self) -> int:
        return int(round(self.duration_s / self.step_s))

    @property
    def warmup_steps(self) -> int:
        return int(math.ceil(self.warmup_s / self.step_s - 1e-9))


@dataclass(frozen=True)
class TwinConfig(_Config):
    """Everything one simulated run needs; the unit of YAML config files."""

    vehicle: VehicleParams = field(default_factory=VehicleParams)
    strut: StrutGeometry = field(default_factory=StrutGeometry)
    design: SuspensionDesign = field(default_factory=SuspensionDesign)
    road: RoadConfig = field(default_factory=RoadConfig)
    run: RunConfig = field(default_factory=RunConfig)

    @staticmethod
    def default(preset: str = "paper") -> "TwinConfig":
        return TwinConfig(vehicle=VehicleParams.preset(preset))


_NESTED: dict[tuple[str, str], type] = {
    ("SuspensionDesign", "front"): StrutDesign,
    ("SuspensionDesign", "rear"): StrutDesign,
    ("TwinConfig", "vehicle"): VehicleParams,
    ("TwinConfig", "strut"): StrutGeometry,
    ("TwinConfig", "design"): SuspensionDesign,
    ("TwinConfig", "road"): RoadConfig,
    ("TwinConfig", "run"): RunConfig,
}


def load_yaml(path: str | Path) -> TwinConfig:
    """Read a :class:`TwinConfig` from YAML; missing sections take their defaults.

    A top-level ``preset: paper|realistic`` selects the vehicle preset that the
    ``vehicle`` section then overrides field by field.
    """
    data = yaml.safe_load(Path(path).read_text()) or {}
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
