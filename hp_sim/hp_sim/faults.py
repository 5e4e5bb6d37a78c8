"""Strut faults that develop during a run: a strut losing nitrogen, an orifice clogging; and
the gas temperature of the struts, which changes their charge as a leak does.

A :class:`StrutFault` scales one corner's design variable from ``start_s`` on, linearly in
time, down to a floor: a **leak** scales the precharge p_a (gas lost at a constant volume
V_a, so the charge p_a*V_a falls by ``rate_per_s`` of its nominal value each second); a
**clog** scales the orifice diameter D_d. :func:`design_at` gives the design in effect at a
time, for a run advanced in chunks short enough that the fault moves its variable by at most
0.1 % of nominal in one (:func:`hp_sim.virtual_truck.fault_refresh_s`).

The model's states are deviations from the static equilibrium of the design in effect, so
a leak does not move them; what moves is that equilibrium. A strut that lost gas sits lower
under the same load: in the model's charge convention its static gas volume is
V_b = p_a*V_a/p_b at the static pressure p_b (set by the load, not by the charge), its stroke
from full extension (V_a - V_b)/A_2; a leak of charge dP sags the strut by dP/(m_i*g).
:func:`static_stroke_m` gives it, so that a virtual truck can report the stroke from the
nominal ride height as a real sensor does. (The model's stops stay
``limit_travel_m`` from the static point in effect: a sagging strut keeps its full travel.)

**Gas temperature.** A design's precharge p_a is the pressure at 20 C
(:data:`hp_sim.config.REFERENCE_TEMPERATURE_K`); the nitrogen, enclosed at the accumulator's
volume, holds p_a V_a T / 293.15 K at absolute temperature T. A :class:`GasTemperature` gives
the struts' gas temperature over the drive (constant, or a ramp from one temperature to
another), and :func:`design_at` applies it to the precharge in effect, after the faults (a leak
loses a share of the charge at 20 C). The temperature is an input: the gas is taken at the
temperature given, uniformly, and compressed polytropically about it (no heat from the damper,
no exchange with the cylinder over a stroke; hp_sim/MODEL.md).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .config import CORNER_KEYS, REFERENCE_TEMPERATURE_K, ZERO_CELSIUS_K, ConfigError, CornerDesign, StrutGeometry, VehicleParams
from .model import static_gas_pressure_pa

FAULT_KINDS = {"leak": "charge_pressure_pa", "clog": "orifice_diameter_m"}
#: Gas temperatures a strut may be given [C]: an arctic morning to a strut hot after a shift.
GAS_TEMPERATURE_RANGE_C = (-60.0, 150.0)


@dataclass(frozen=True)
class StrutFault:
    """One corner's fault: ``kind`` leak or clog, from ``start_s``, ``rate_per_s`` of the
    nominal value lost per second, never below ``floor`` of it."""

    corner: str
    kind: str = "leak"
    start_s: float = 0.0
    rate_per_s: float = 0.0
    floor: float = 0.1

    def __post_init__(self) -> None:
        if self.corner not in CORNER_KEYS:
            raise ConfigError("fault.corner", self.corner, "one of " + ", ".join(CORNER_KEYS))
        if self.kind not in FAULT_KINDS:
            raise ConfigError("fault.kind", self.kind, "one of " + ", ".join(FAULT_KINDS))
        for name, lo, hi in (("start_s", 0.0, 1e9), ("rate_per_s", 0.0, 1.0), ("floor", 0.01, 1.0)):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or not lo <= value <= hi:
                raise ConfigError(f"fault.{name}", value, f"a number in [{lo:g}, {hi:g}]")

    def factor(self, time_s: float) -> float:
        """The fraction of the nominal value left at ``time_s``."""
        return max(self.floor, 1.0 - self.rate_per_s * max(0.0, time_s - self.start_s))


@dataclass(frozen=True)
class GasTemperature:
    """The gas temperature of the struts ``corners`` over a drive [C]: ``start_c`` until
    ``ramp_start_s``, then linearly to ``end_c`` over ``ramp_s`` (0: a step), ``end_c``
    after; ``end_c`` None: constant at ``start_c``."""

    start_c: float = 20.0
    end_c: float | None = None
    ramp_start_s: float = 0.0
    ramp_s: float = 0.0
    corners: tuple[str, ...] = CORNER_KEYS

    def __post_init__(self) -> None:
        lo, hi = GAS_TEMPERATURE_RANGE_C
        checks = [("start_c", self.start_c, lo, hi), ("ramp_start_s", self.ramp_start_s, 0.0, 1e9),
                  ("ramp_s", self.ramp_s, 0.0, 1e9)]
        if self.end_c is not None:
            checks.append(("end_c", self.end_c, lo, hi))
        for name, value, a, b in checks:
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or not a <= value <= b:
                raise ConfigError(f"gas_temperature.{name}", value, f"a number in [{a:g}, {b:g}]")
        bad = [c for c in self.corners if c not in CORNER_KEYS]
        if bad or not self.corners or len(set(self.corners)) != len(self.corners):
            raise ConfigError("gas_temperature.corners", self.corners, "corners among " + ", ".join(CORNER_KEYS) +
                              ", each once")

    def celsius(self, time_s: float) -> float:
        """The temperature at drive time ``time_s`` [C]."""
        end = self.start_c if self.end_c is None else self.end_c
        if time_s <= self.ramp_start_s:
            return float(self.start_c)
        if time_s >= self.ramp_start_s + self.ramp_s:
            return float(end)
        return float(self.start_c + (end - self.start_c) * (time_s - self.ramp_start_s) / self.ramp_s)


def gas_temperatures_k(temperatures: Sequence[GasTemperature], time_s: float) -> np.ndarray:
    """(4,) gas temperature of each strut at ``time_s`` [K]: 20 C where none is given; a
    corner given twice is refused."""
    out = np.full(4, REFERENCE_TEMPERATURE_K)
    seen: set[str] = set()
    for temp in temperatures:
        twice = seen & set(temp.corners)
        if twice:
            raise ConfigError("gas_temperature.corners", temp.corners, f"each corner in one temperature ({min(twice)} twice)")
        seen |= set(temp.corners)
        for c in temp.corners:
            out[CORNER_KEYS.index(c)] = ZERO_CELSIUS_K + temp.celsius(time_s)
    return out


def design_at(nominal: CornerDesign, faults: Sequence[StrutFault], time_s: float,
              temperatures: Sequence[GasTemperature] = ()) -> CornerDesign:
    """The design in effect at ``time_s``: ``nominal`` with every fault applied, and its
    precharges at the gas temperatures (a precharge is the pressure at 20 C)."""
    struts = list(nominal.struts)
    for fault in faults:
        c = CORNER_KEYS.index(fault.corner)
        name = FAULT_KINDS[fault.kind]
        struts[c] = dataclasses.replace(struts[c], **{name: getattr(struts[c], name) * fault.factor(time_s)})
    if temperatures:
        kelvin = gas_temperatures_k(temperatures, time_s)
        for c in range(4):
            struts[c] = dataclasses.replace(struts[c], charge_pressure_pa=struts[c].charge_pressure_pa * float(
                kelvin[c] / REFERENCE_TEMPERATURE_K))
    return CornerDesign(*struts)


def static_stroke_m(design: CornerDesign, vehicle: VehicleParams, strut: StrutGeometry) -> np.ndarray:
    """(4,) stroke of each strut from full extension at static load [m] (compression positive)."""
    pb = static_gas_pressure_pa(vehicle, strut)
    pa = np.array([s.charge_pressure_pa for s in design.struts])
    va = np.array([s.gas_volume_m3 for s in design.struts])
    vb = pa * va / pb
    return (va - vb) / strut.piston_area_m2
