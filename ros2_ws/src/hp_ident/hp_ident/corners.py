"""What a corner's strut fit takes beside its pressure and stroke samples, and the fit itself.

:func:`corner_inputs` collects, per corner of an aligned log:

* where its stroke reads zero (the telemetry map's ``stroke_zero``);
* its gas temperature on the fit's samples, when the log has it for (nearly) all of them
  (:data:`MIN_TEMPERATURE_COVER`); else why the charge is not temperature-corrected;
* the mean damper and seal force over its samples (the static load is the mean strut force;
  with the calibration zero it places the static point on the pressure curve: see
  :mod:`hp_ident.fits`), from the orifice and friction estimates once the body-level fit has
  them, before that from the nominal orifice without friction.

:func:`fit_corner` runs :func:`hp_ident.fits.fit_strut` with them; ``hp-identify`` and the strut
monitor fit every corner through it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hp_sim.config import CORNER_KEYS, REFERENCE_TEMPERATURE_K, TwinConfig

from .align import AlignedLog
from .fits import StrutFit, fit_strut, strut_force, strut_rates

__all__ = ["CornerInputs", "corner_inputs", "fit_corner", "MIN_TEMPERATURE_COVER", "NOT_CORRECTED", "rate_window"]

#: The share of a corner's fit samples its gas temperature must cover to correct its charge.
MIN_TEMPERATURE_COVER = 0.9
#: What a verdict says of a charge that was not corrected for the gas temperature.
NOT_CORRECTED = "not temperature-corrected (assumed 20 C)"


def rate_window(rate_hz: float, window_s: float = 0.02) -> int:
    """Samples of the strut-rate derivative (odd, at least 5): what the body-level fit uses."""
    return max(5, int(round(window_s * rate_hz)) | 1)


@dataclass(frozen=True)
class CornerInputs:
    """Per corner (by name): the gas temperature on the aligned grid [K] (None: not
    measured, ``temperature_notes`` says why), the damper and seal force on the grid [N] and
    what it was computed with (``force_basis``); where the strokes read zero, the reference
    temperature [K]."""

    zero: str
    reference_temperature_k: float
    temperature_k: dict[str, np.ndarray | None]
    temperature_notes: dict[str, str]
    strut_force_n: dict[str, np.ndarray | None]
    force_basis: str

    def mean_force_n(self, corner: str, ok: np.ndarray) -> float:
        """The mean damper and seal force of ``corner`` over the samples ``ok`` [N]."""
        f = self.strut_force_n.get(corner)
        return float(np.mean(f[ok])) if f is not None and ok.any() else 0.0

    def temperature_note(self, corner: str) -> str:
        """'' when ``corner``'s charge is temperature-corrected, else why not."""
        return self.temperature_notes.get(corner, "")


def _temperature(al: AlignedLog, corner: str, ok: np.ndarray, topic: str) -> tuple[np.ndarray | None, str]:
    sid = f"temperature_{corner}"
    if sid not in al.values:
        return None, f"{NOT_CORRECTED}: no gas temperature in the log ({topic})"
    valid = al.valid[sid]
    cover = float(np.mean(valid[ok])) if ok.any() else 0.0
    if cover < MIN_TEMPERATURE_COVER:
        return None, f"{NOT_CORRECTED}: the gas temperature covers {cover:.0%} of the samples ({topic})"
    t = al.time_s
    values = np.interp(t, t[valid], al.values[sid][valid])  # the few samples beyond its span: its nearest
    return values, ""


def corner_inputs(al: AlignedLog, config: TwinConfig, zero: str, *, corners: Sequence[str] = CORNER_KEYS,
                  reference_temperature_k: float = REFERENCE_TEMPERATURE_K, orifice_m: Sequence[float] | None = None,
                  friction_n: Sequence[float] | None = None, topics: dict[str, str] | None = None) -> CornerInputs:
    """See the module docstring. ``orifice_m``, ``friction_n`` (FL FR RL RR): the body-level
    estimates (default: the nominal orifices, no friction); ``topics``: the temperature topic
    of each corner, to name in a note."""
    temps: dict[str, np.ndarray | None] = {}
    notes: dict[str, str] = {}
    forces: dict[str, np.ndarray | None] = {}
    window = rate_window(al.rate_hz)
    nominal = [s.orifice_diameter_m for s in config.design.struts]
    for c in corners:
        i = CORNER_KEYS.index(c)
        ok = al.valid[f"pressure_{c}"] & al.valid[f"stroke_{c}"]
        temps[c], note = _temperature(al, c, ok, (topics or {}).get(c, f"temperature_{c}"))
        if note:
            notes[c] = note
        if zero == "calibration" and ok.sum() > window:
            v, whole = stroke_rates(al, c, ok, window)
            use = ok & whole
            d = nominal[i] if orifice_m is None else orifice_m[i]
            f = 0.0 if friction_n is None else max(0.0, friction_n[i])
            force = strut_force(v, d, f, config.strut)
            # where the derivative's window was not all valid: the mean over the rest
            forces[c] = np.where(use, force, float(np.mean(force[use])) if use.any() else 0.0)
        else:
            forces[c] = None
    basis = ("the nominal orifices, no seal friction" if orifice_m is None else
             "the body-level orifices" + (" and seal frictions" if friction_n is not None else ""))
    return CornerInputs(zero, reference_temperature_k, temps, notes, forces, basis)


def stroke_rates(al: AlignedLog, corner: str, ok: np.ndarray, window: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`hp_ident.fits.strut_rates` of ``corner``'s stroke over the samples ``ok``, once
    per aligned log, mask and window."""
    key = ("stroke_rates", corner, window, ok.tobytes())
    if key not in al.derived:
        al.derived[key] = strut_rates(al.values[f"stroke_{corner}"], ok, al.rate_hz, window)
    return al.derived[key]


def fit_corner(al: AlignedLog, corner: str, config: TwinConfig, inputs: CornerInputs, *, lag: int,
               fit_index: bool = False, drift: bool = False, drift_knot_s: float | None = None) -> StrutFit:
    """:func:`hp_ident.fits.fit_strut` of ``corner``'s valid samples with ``inputs``
    (``drift``: the charge may change over them, linearly or, with ``drift_knot_s``, piecewise
    linearly with knots that far apart)."""
    ok = al.valid[f"pressure_{corner}"] & al.valid[f"stroke_{corner}"]
    temp = inputs.temperature_k.get(corner)
    force = inputs.strut_force_n.get(corner)
    return fit_strut(corner, al.values[f"stroke_{corner}"][ok], al.values[f"pressure_{corner}"][ok], config.strut,
                     fit_index=fit_index, lag=lag, time_s=al.time_s[ok] if drift else None,
                     temperature_k=None if temp is None else temp[ok],
                     reference_temperature_k=inputs.reference_temperature_k, zero=inputs.zero,
                     strut_force_n=None if force is None else force[ok], drift_knot_s=drift_knot_s)
