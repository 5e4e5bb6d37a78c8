"""What a verdict rests on: whether a corner's pressure and stroke fit one gas spring, and
whether a signal is what it claims to be.

A corner's strut-level fit (:func:`hp_ident.fits.fit_strut`) explains its gas pressure by
its stroke through the gas law. When the two signals belong to one strut, what is left is
the sensors' white noise: the RMS residual equals the residual's white part, and it is of the
size the other corners show (their sensors are of one kind). When they do not (a telemetry
map with two corners' topics swapped, a stroke sensor mounted on another strut, a pressure
in the wrong unit), the residual carries the ride's own motion, many times the noise.

:func:`fit_checks` says, per corner, how large the residual is against

* the **sensor noise**, estimated as the residual's white part
  (:func:`hp_ident.fits.white_noise`), and the **reference noise**, the smallest of the
  corners' (the sensors are alike);

and calls a fit bad when its residual exceeds :data:`RESIDUAL_NOISE_RATIO` times the
reference noise and :data:`RESIDUAL_FLOOR_FRACTION` of the static pressure (so a noise-free
log does not make a 1 Pa residual suspicious), or :data:`RESIDUAL_LIMIT_FRACTION` of it in
any case. A bad fit makes that corner's checks "cannot tell", with the reason;
:func:`swap_suggestion` tries the bad corners' pressures against each other's strokes and
says so when swapping fits.

:func:`scale_mix` finds samples of one pressure signal at another scale than the rest (two
publishers, one in kPa), which a gas spring cannot produce.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from hp_sim.config import StrutGeometry

from .fits import StrutFit, fit_strut

__all__ = ["RESIDUAL_NOISE_RATIO", "RESIDUAL_FLOOR_FRACTION", "RESIDUAL_LIMIT_FRACTION", "CANNOT_TELL", "NOT_ASSESSED",
           "FitCheck", "fit_checks", "swap_suggestion", "scale_mix"]

#: A residual more than this many times the reference sensor noise ...
RESIDUAL_NOISE_RATIO = 4.0
#: ... and more than this fraction of the static pressure is a bad fit ...
RESIDUAL_FLOOR_FRACTION = 0.005
#: ... as is any residual above this fraction of the static pressure.
RESIDUAL_LIMIT_FRACTION = 0.05
#: A pressure sample this many times off the window's median is at another scale (a gas
#: spring's pressure stays within a factor of a few of its static value between the stops).
SCALE_FACTOR = 20.0
#: The state of a check whose inputs are inconsistent or fit badly ...
CANNOT_TELL = "cannot tell"
#: ... and of one an input it needs is missing for.
NOT_ASSESSED = "not assessed"
#: Unit factors a mis-scaled pressure is likely off by (name: Pa per unit).
_PRESSURE_UNITS = {"kPa": 1.0e3, "bar": 1.0e5, "MPa": 1.0e6, "psi": 6894.757293168, "mbar": 1.0e2}


@dataclass(frozen=True)
class FitCheck:
    """How well one corner's pressure follows its stroke (SI)."""

    corner: str
    samples: int
    residual_pa: float  # RMS of the strut-level fit's residual
    noise_pa: float  # its white part: this corner's sensor noise
    reference_noise_pa: float  # the smallest of the corners' noise
    static_pressure_pa: float

    @property
    def limit_pa(self) -> float:
        """The largest residual that still counts as a good fit."""
        floor = RESIDUAL_FLOOR_FRACTION * self.static_pressure_pa
        return min(max(RESIDUAL_NOISE_RATIO * self.reference_noise_pa, floor),
                   RESIDUAL_LIMIT_FRACTION * self.static_pressure_pa)

    @property
    def good(self) -> bool:
        return bool(np.isfinite(self.residual_pa)) and self.residual_pa <= self.limit_pa

    def reason(self) -> str:
        """Why the fit is bad ('' when it is good)."""
        if self.good:
            return ""
        ref = self.reference_noise_pa
        times = f" = {self.residual_pa / ref:.0f} x the sensor noise {_pa(ref)}" if ref > 0 else ""
        return (f"pressure and stroke do not fit one gas spring: residual {_pa(self.residual_pa)}{times} "
                f"(a good fit stays below {_pa(self.limit_pa)})")

    def as_dict(self) -> dict[str, float | int | bool]:
        return {"samples": self.samples, "residual_pa": self.residual_pa, "noise_pa": self.noise_pa,
                "reference_noise_pa": self.reference_noise_pa, "limit_pa": self.limit_pa, "good": self.good}


def _pa(value: float) -> str:
    return f"{value / 1e6:.2f} MPa" if abs(value) >= 1e5 else f"{value / 1e3:.1f} kPa"


def fit_checks(fits: Sequence[StrutFit]) -> dict[str, FitCheck]:
    """:class:`FitCheck` of every fitted corner, by corner name."""
    finite = [f.noise_pa for f in fits if math.isfinite(f.noise_pa)]
    ref = min(finite) if finite else math.nan
    return {f.corner: FitCheck(f.corner, f.n_samples, f.rms_pa, f.noise_pa, ref, f.static_pressure_pa.value) for f in fits}


def swap_suggestion(strokes: Mapping[str, np.ndarray], pressures: Mapping[str, np.ndarray],
                    checks: Mapping[str, FitCheck], strut: StrutGeometry) -> str:
    """For corners whose fits are bad: the pairs whose pressures fit each other's strokes
    well ('' when none does). ``strokes`` and ``pressures``: each corner's samples (one time
    base, valid samples only where both are)."""
    bad = [c for c, chk in checks.items() if not chk.good]
    found = []
    for a, b in itertools.combinations(bad, 2):
        ok = True
        residuals = []
        for y_of, p_of in ((a, b), (b, a)):
            y, p = strokes[y_of], pressures[p_of]
            keep = np.isfinite(y) & np.isfinite(p)
            try:
                fit = fit_strut(y_of, y[keep], p[keep], strut, zero="calibration")  # the residual alone counts here
            except ValueError:
                ok = False
                break
            limit = FitCheck(y_of, fit.n_samples, fit.rms_pa, math.nan, checks[y_of].reference_noise_pa,
                             fit.static_pressure_pa.value).limit_pa
            ok = ok and fit.rms_pa <= limit
            residuals.append(fit.rms_pa)
        if ok:
            found.append(f"{a} and {b} look swapped: {a}'s stroke fits {b}'s pressure and {b}'s stroke {a}'s "
                         f"(residuals {_pa(residuals[0])}, {_pa(residuals[1])}); check the telemetry map's topics")
    return "; ".join(found)


def scale_mix(values: Sequence[float] | np.ndarray) -> str:
    """Why a window of one pressure signal holds samples at two scales ('' when it does not):
    e.g. "41 of 1000 samples at 1/1000 of the others (kPa among Pa?)"."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v) & (v > 0)]
    if v.size < 10:
        return ""
    median = float(np.median(v))
    low = v < median / SCALE_FACTOR
    high = v > median * SCALE_FACTOR
    odd = low if low.sum() >= high.sum() else high
    if not odd.any():
        return ""
    ratio = median / float(np.median(v[odd]))
    factor = ratio if ratio >= 1 else 1.0 / ratio
    unit = min(_PRESSURE_UNITS, key=lambda u: abs(math.log(factor / _PRESSURE_UNITS[u])))
    guess = ""
    if abs(math.log(factor / _PRESSURE_UNITS[unit])) < 0.3:  # within 35 % of a unit's factor
        guess, factor = (f" ({unit} among Pa?)" if ratio >= 1 else f" (Pa among {unit}?)"), _PRESSURE_UNITS[unit]
    scale = f"1/{factor:.6g}" if ratio >= 1 else f"{factor:.6g} x"
    return f"{int(odd.sum())} of {v.size} samples at {scale} of the others{guess}"
