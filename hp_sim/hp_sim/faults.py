"""Strut faults that develop during a run: a strut losing nitrogen, an orifice clogging.

A :class:`StrutFault` scales one corner's design variable from ``start_s`` on, linearly in
time, down to a floor: a **leak** scales the precharge p_a (gas lost at a constant volume
V_a, so the charge p_a*V_a falls by ``rate_per_s`` of its nominal value each second); a
**clog** scales the orifice diameter D_d. :func:`design_at` gives the design in effect at a
time, for a run advanced in short chunks (the fault changes slowly against the 1 ms step, so
holding it for a chunk of 0.1 s changes the charge by 0.1 * rate: below 0.1 % for the
fastest leak the tests use).

The model's states are deviations from the static equilibrium of the design in effect, so
a leak does not move them; what moves is that equilibrium. A strut that lost gas sits lower
under the same load: in the model's charge convention its static gas volume is
V_b = p_a*V_a/p_b at the static pressure p_b (set by the load, not by the charge), its stroke
from full extension (V_a - V_b)/A_2; a leak of charge dP sags the strut by dP/(m_i*g).
:func:`static_stroke_m` gives it, so that a virtual truck can report the stroke from the
nominal ride height as a real sensor does. (The model's stops stay
``limit_travel_m`` from the static point in effect: a sagging strut keeps its full travel.)
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .config import CORNER_KEYS, ConfigError, CornerDesign, StrutGeometry, VehicleParams
from .model import static_gas_pressure_pa

FAULT_KINDS = {"leak": "charge_pressure_pa", "clog": "orifice_diameter_m"}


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


def design_at(nominal: CornerDesign, faults: Sequence[StrutFault], time_s: float) -> CornerDesign:
    """The design in effect at ``time_s``: ``nominal`` with every fault applied."""
    struts = list(nominal.struts)
    for fault in faults:
        c = CORNER_KEYS.index(fault.corner)
        name = FAULT_KINDS[fault.kind]
        struts[c] = dataclasses.replace(struts[c], **{name: getattr(struts[c], name) * fault.factor(time_s)})
    return CornerDesign(*struts)


def static_stroke_m(design: CornerDesign, vehicle: VehicleParams, strut: StrutGeometry) -> np.ndarray:
    """(4,) stroke of each strut from full extension at static load [m] (compression positive)."""
    pb = static_gas_pressure_pa(vehicle, strut)
    pa = np.array([s.charge_pressure_pa for s in design.struts])
    va = np.array([s.gas_volume_m3 for s in design.struts])
    vb = pa * va / pb
    return (va - vb) / strut.piston_area_m2
