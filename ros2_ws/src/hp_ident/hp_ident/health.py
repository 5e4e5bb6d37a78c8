"""Health verdicts per corner, each with its evidence (estimate, 95 % interval, threshold).

* **low gas charge**: p_a V_a at the reference temperature (20 C, the nominal design's) more
  than ``low_charge_fraction`` (default 15 %) below the nominal design's; the verdict says
  what temperature the charge is referred from (``basis``: "at 20 C (gas at 61.2 C)", or
  that it is not temperature-corrected);
* **orifice out of spec**: D_d differs from nominal by more than ``orifice_fraction``
  (default 20 %).

The verdict goes by the estimate; ``confident`` says whether the whole 95 % interval lies
beyond the threshold (else the data cannot rule the other side out). A check whose inputs are
inconsistent (a corner whose pressure and stroke do not fit one gas spring, a pressure at two
scales: :mod:`hp_ident.quality`) is neither ok nor a fault: its state is "cannot tell", with
the reason (``cannot_tell``), and it is never counted as a fault. ``evidence`` is what else the
check rests on (a strut's sag and the diagonal load skew; its seal friction).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from hp_sim.config import CORNER_KEYS, ConfigError, CornerDesign

from .fits import Estimate
from .quality import CANNOT_TELL

__all__ = ["Thresholds", "Verdict", "verdicts"]


@dataclass(frozen=True)
class Thresholds:
    low_charge_fraction: float = 0.15
    orifice_fraction: float = 0.20

    def __post_init__(self) -> None:
        for name in ("low_charge_fraction", "orifice_fraction"):
            v = getattr(self, name)
            if not 0.0 < v < 1.0:
                raise ConfigError(name, v, "a fraction in (0, 1)")


@dataclass(frozen=True)
class Verdict:
    corner: str
    check: str
    fault: bool
    confident: bool
    estimate: Estimate
    nominal: float
    threshold: str
    method: str
    unit: str
    #: why this check cannot tell ('' when its verdict stands)
    cannot_tell: str = ""
    #: the charge's temperature basis ('' for the orifice check)
    basis: str = ""
    #: what else the verdict rests on ('' if nothing)
    evidence: str = ""
    #: the gas temperature the charge was referred from [K] (NaN: not measured; the orifice check: NaN)
    gas_temperature_k: float = math.nan

    @property
    def state(self) -> str:
        """"ok", "fault" or "cannot tell"."""
        return CANNOT_TELL if self.cannot_tell else ("fault" if self.fault else "ok")

    def as_dict(self) -> dict[str, Any]:
        out = {"corner": self.corner, "check": self.check, "state": self.state, "fault": self.fault,
               "confident": self.confident, "cannot_tell": self.cannot_tell,
               "estimate": self.estimate.as_dict(self.unit), "nominal": self.nominal, "threshold": self.threshold,
               "method": self.method, "evidence": self.evidence}
        if self.basis:
            out |= {"basis": self.basis, "temperature_corrected": math.isfinite(self.gas_temperature_k),
                    "gas_temperature_k": self.gas_temperature_k if math.isfinite(self.gas_temperature_k) else None}
        return out

    def line(self) -> str:
        lo, hi = self.estimate.ci95
        if self.cannot_tell:
            state = f"CANNOT TELL ({self.cannot_tell});"
        else:
            state = ("FAULT" if self.fault else "ok") + ("" if self.confident or not self.fault else " (not certain)")
        basis = f" {self.basis}" if self.basis else ""
        return (f"{self.corner} {self.check}: {state} "
                f"estimate{basis} {self.estimate.value:.5g} {self.unit} [95 %: {lo:.5g}, {hi:.5g}], nominal {self.nominal:.5g}, "
                f"fault if {self.threshold} ({self.method})" + (f"; {self.evidence}" if self.evidence else ""))


def verdicts(pv: list[Estimate], pv_method: str, d: list[Estimate] | None, d_method: str, nominal: CornerDesign,
             thresholds: Thresholds, cannot_tell: Mapping[str, str] | None = None, *,
             charge_notes: Mapping[str, str] | None = None, evidence: Mapping[str, str] | None = None,
             temperatures_k: Mapping[str, float] | None = None) -> list[Verdict]:
    """Both checks of every corner; ``pv``: the charges at the reference temperature;
    ``cannot_tell``: corner -> why its inputs cannot be trusted (both its checks then say so,
    and neither is a fault); ``charge_notes``: corner -> its charge's temperature basis;
    ``evidence``: corner (``corner:orifice`` for the orifice check) -> what else it rests on;
    ``temperatures_k``: corner -> the gas temperature its charge was referred from (NaN: none)."""
    out = []
    doubt = cannot_tell or {}
    notes, more, temps = charge_notes or {}, evidence or {}, temperatures_k or {}
    for i, c in enumerate(CORNER_KEYS):
        s = nominal.struts[i]
        why = doubt.get(c, "")
        pv_nom = s.charge_pressure_pa * s.gas_volume_m3
        limit = (1.0 - thresholds.low_charge_fraction) * pv_nom
        e = pv[i]
        out.append(Verdict(c, "low gas charge", e.value < limit and not why, e.ci95[1] < limit and not why, e, pv_nom,
                           f"p_a V_a < {limit:.5g} J ({thresholds.low_charge_fraction:.0%} below nominal)", pv_method, "J",
                           why, notes.get(c, ""), more.get(c, ""), float(temps.get(c, math.nan))))
        if d is not None:
            dn = s.orifice_diameter_m
            lo, hi = dn * (1 - thresholds.orifice_fraction), dn * (1 + thresholds.orifice_fraction)
            e = d[i]
            fault = not lo <= e.value <= hi and not why
            confident = (e.ci95[1] < lo or e.ci95[0] > hi) and not why
            out.append(Verdict(c, "orifice out of spec", fault, confident, e, dn,
                               f"D_d outside [{lo:.5g}, {hi:.5g}] m ({thresholds.orifice_fraction:.0%} of nominal)", d_method,
                               "m", why, "", more.get(f"{c}:orifice", "")))
    return out
