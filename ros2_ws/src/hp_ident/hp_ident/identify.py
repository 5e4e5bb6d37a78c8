"""Identification of a truck's struts from its log: what ``hp-identify`` runs.

Methods, by the signals they need (README, "Identification"):

1. strut level (pressure + stroke per corner, and the gas temperature when the log has it;
   no road, no IMU): p_b, static corner load, sprung mass, CG, payload change, the diagonal
   load skew, p_a V_a at the reference temperature and as measured (and r with
   ``fit_index``); with the strokes' zero at the calibration ride height each strut's static
   point on its sensor, its sag;
2. body level (adds the IMU's vertical specific force): the orifice diameters and seal
   frictions from the heave equation (road-free); with the calibration zero the static loads
   are then placed again with the damper and seal forces these give;
3. output error (adds the road under the wheels): p_a V_a and D_d of every corner by fitting
   the whole twin to pressures, strokes and body acceleration (KOA, then Levenberg-Marquardt),
   the twin running about the identified static loads (not the nominal split) with the
   body-level seal frictions.

The verdicts use the best method the data allow (3, else 2 for D_d and 1 for p_a V_a), on the
charge at the reference temperature (20 C: what the nominal design specifies); a corner
without gas temperatures says that its charge is not temperature-corrected. A log in which no
strut moves (a truck standing still: pressures and strokes are sensor noise) gives the static
loads only: each corner's static pressure and load and the sprung mass and CG from them, with
p_a V_a and D_d not identifiable and no verdicts (``Identification.no_motion``).
:func:`model_assumptions` lists what the model takes for granted that a real truck may break,
and what the log allowed to check of it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from hp_sim.config import CORNER_KEYS, REFERENCE_TEMPERATURE_K, ZERO_CELSIUS_K, ConfigError, StrutGeometry, TwinConfig
from hp_sim.csvtable import read_csv_table
from hp_sim.road import ROAD_CSV_COLUMNS
from hp_sim.roughness import RoughnessEstimate, RoughnessEstimator
from hp_sim.statics import diagonal_skew, static_equilibrium

from .align import AlignedLog, AlignOptions, align, bus_issues
from .corners import NOT_CORRECTED, CornerInputs, corner_inputs, fit_corner
from .fits import (
    FRICTION_MIN_N,
    FRICTION_WALD_LIMIT,
    STATIC_LOAD_LAG,
    DampingFit,
    Estimate,
    NoMotion,
    StrutFit,
    fit_damping,
    static_pressure,
)
from .health import Thresholds, Verdict, verdicts
from .logs import LogError, RawSeries, read_log_report
from .output_error import CHANNELS, OutputErrorFit, fit_output_error
from .quality import FitCheck, fit_checks, scale_mix, swap_suggestion
from .telemetry_map import STROKE_ZEROS, TelemetryMap

__all__ = ["IdentifyOptions", "Identification", "identify", "identify_series", "strut_level", "body_level", "load_road",
           "IDENTIFIABILITY", "lag_samples", "roughness_of", "identified_truck", "mass_and_cg", "CornerReview",
           "review_corners", "NoMotionLog", "load_skew", "predicted_skew", "place_static_loads", "model_assumptions",
           "temperature_topics"]

IDENTIFIABILITY = ("The gas spring depends on p_a and V_a only through their product p_a V_a (the static state is "
                   "p_b, V_b = p_a V_a / p_b): ride data identify p_a V_a, never p_a and V_a apart. identified.yaml keeps "
                   "the configured V_a and sets p_a = (p_a V_a) / V_a.")


class NoMotionLog(LogError):
    """No strut moves in the log: nothing beyond the static loads can be identified from it."""


@dataclass(frozen=True)
class IdentifyOptions:
    thresholds: Thresholds = field(default_factory=Thresholds)
    align: AlignOptions = field(default_factory=AlignOptions)
    fit_index: bool = False
    algorithm: str = "koa"
    budget: int = 240
    pop_size: int = 16
    seed: int = 0
    settle_s: float = 2.0
    output_error: bool = True
    empty_sprung_mass_kg: float | None = None
    #: the truck's speed over the log [m/s]: with it, the road's roughness is estimated too
    speed_m_s: float | None = None
    #: where the map's relative topics are in a bag (default: found in it)
    namespace: str | None = None
    #: DBC files of a CAN log (default: the map's)
    dbc: tuple[str, ...] = ()
    #: where the strokes read zero (:data:`~hp_ident.telemetry_map.STROKE_ZEROS`; None: the telemetry map's)
    stroke_zero: str | None = None
    #: the temperature the charges are referred to [K] (the nominal design's charge is at 20 C)
    reference_temperature_k: float = REFERENCE_TEMPERATURE_K
    #: fit the seal friction at body level (else the struts are taken frictionless)
    fit_friction: bool = True

    def __post_init__(self) -> None:
        if self.stroke_zero is not None and self.stroke_zero not in STROKE_ZEROS:
            raise ConfigError("stroke_zero", self.stroke_zero, "one of " + ", ".join(STROKE_ZEROS))
        t = self.reference_temperature_k
        if not (isinstance(t, (int, float)) and math.isfinite(t) and ZERO_CELSIUS_K - 60.0 <= t <= ZERO_CELSIUS_K + 150.0):
            raise ConfigError("reference_temperature_k", t, f"a temperature in [{ZERO_CELSIUS_K - 60.0:g}, "
                                                            f"{ZERO_CELSIUS_K + 150.0:g}] K (-60 to 150 C)")


@dataclass
class Identification:
    config: TwinConfig  # the nominal truck
    aligned: AlignedLog
    struts: list[StrutFit]
    sprung_mass: Estimate
    cg_to_front: Estimate
    damping: DampingFit | None
    output_error: OutputErrorFit | None
    verdicts: list[Verdict]
    timings_s: dict[str, float]
    log_path: str
    telemetry_source: str
    road_path: str | None
    options: IdentifyOptions
    notes: list[str] = field(default_factory=list)
    roughness: RoughnessEstimate | None = None  # with options.speed_m_s
    #: per corner: how well its pressure follows its stroke (the verdicts rest on it)
    fit_checks: dict[str, FitCheck] = field(default_factory=dict)
    #: corner -> why its checks cannot tell
    doubts: dict[str, str] = field(default_factory=dict)
    #: why only the static loads were identified (no strut moves in the log), else None
    no_motion: str | None = None
    #: each corner's static pressure when ``no_motion`` (else the struts' fits hold it)
    static_only_pressures: list[Estimate] = field(default_factory=list)
    #: what the corners' fits took beside their samples (stroke zero, gas temperatures, the mean damper force)
    inputs: CornerInputs | None = None
    #: the diagonal load skew of the static loads, and what the identified charges make it
    load_skew: Estimate | None = None
    predicted_skew: float | None = None

    @property
    def stroke_zero(self) -> str:
        return self.inputs.zero if self.inputs is not None else "static"

    @property
    def charge_pv_ref(self) -> tuple[list[Estimate], str]:
        """Each corner's charge at the reference temperature, and the method (the output-error
        fit's charge is at the log's temperature: referred by the corner's mean)."""
        pv, method = self.charge_pv
        out = []
        for i, e in enumerate(pv):
            t = self.struts[i].gas_temperature_k
            k = self.options.reference_temperature_k / t if math.isfinite(t) else 1.0
            out.append(Estimate(e.value * k, e.std * k) if self.output_error is not None else self.struts[i].charge_ref)
        return out, method

    @property
    def seal_friction(self) -> list[Estimate] | None:
        """Each corner's seal friction [N] from the body level (None: not fitted)."""
        return list(self.damping.friction_n) if self.damping is not None and self.damping.friction_n is not None else None

    @property
    def static_pressures(self) -> list[Estimate]:
        """Each corner's static pressure p_b [Pa], FL FR RL RR."""
        return [s.static_pressure_pa for s in self.struts] if self.struts else list(self.static_only_pressures)

    @property
    def charge_pv(self) -> tuple[list[Estimate], str]:
        if self.output_error is not None:
            return list(self.output_error.charge_pv_j), "output error"
        return [s.charge_pv_j for s in self.struts], "strut level"

    @property
    def orifice(self) -> tuple[list[Estimate] | None, str]:
        if self.output_error is not None:
            return list(self.output_error.orifice_m), "output error"
        if self.damping is not None:
            return list(self.damping.orifice_m), "body level"
        return None, "none"

    def identified_config(self) -> TwinConfig:
        """The nominal truck with the identified sprung mass, CG, index and design (its charges
        at the reference temperature, as a design's precharge is; its seal frictions)."""
        pv, _ = self.charge_pv_ref
        d, _ = self.orifice
        index = float(np.mean([s.polytropic_index.value for s in self.struts])) if self.options.fit_index else None
        friction = None if self.damping is None else [min(f, 1.0e5) for f in self.damping.seal_friction_n]
        return identified_truck(self.config, self.sprung_mass.value, self.cg_to_front.value, [e.value for e in pv],
                                None if d is None else [e.value for e in d], index, friction)


def identified_truck(config: TwinConfig, sprung_mass_kg: float, cg_to_front_axle_m: float, charge_pv_j: list[float],
                     orifice_diameter_m: list[float] | None = None, polytropic_index: float | None = None,
                     seal_friction_n: list[float] | None = None) -> TwinConfig:
    """``config`` with an identified sprung mass, CG and struts (p_a = p_a V_a / the configured
    V_a; orifices, seal frictions and index kept where not identified)."""
    wheelbase = config.vehicle.wheelbase_m
    vehicle = replace(config.vehicle, sprung_mass_kg=sprung_mass_kg, cg_to_front_axle_m=cg_to_front_axle_m,
                      cg_to_rear_axle_m=wheelbase - cg_to_front_axle_m)
    strut = config.strut if polytropic_index is None else replace(config.strut, polytropic_index=polytropic_index)
    struts = []
    for i, s in enumerate(config.design.struts):
        struts.append(replace(s, charge_pressure_pa=charge_pv_j[i] / s.gas_volume_m3,
                              orifice_diameter_m=s.orifice_diameter_m if orifice_diameter_m is None
                              else orifice_diameter_m[i],
                              seal_friction_n=s.seal_friction_n if seal_friction_n is None else seal_friction_n[i]))
    return replace(config, vehicle=vehicle, strut=strut, design=type(config.design)(*struts))


def load_road(path: str | Path, end_s: float, step_s: float = 1.0e-3) -> np.ndarray:
    """Road CSV (the simulator's format; ``time_s`` from the log's origin) on the twin's grid 0..end."""
    table = read_csv_table(path, ROAD_CSV_COLUMNS, "--road")
    t = table.columns["time_s"]
    if t.size < 2 or (np.diff(t) <= 0).any():
        k = int(np.flatnonzero(np.diff(t) <= 0)[0]) + 1 if t.size >= 2 else 0
        raise ConfigError(f"{table.path}:{table.lines[k] if t.size else 0} time_s", float(t[k]) if t.size else 0.0,
                          "strictly increasing times, at least 2 rows")
    n = int(np.floor(end_s / step_s + 1e-6)) + 3
    grid = np.arange(n) * step_s
    if t[0] > 1e-9 or t[-1] < end_s - step_s:
        raise ConfigError(f"{table.path}: time_s span", (float(t[0]), float(t[-1])),
                          f"covering the log, [0, {end_s:.3f}] s from its first stamp")
    return np.stack([np.interp(grid, t, table.columns[c]) for c in ROAD_CSV_COLUMNS[1:]], axis=1)


def mass_and_cg(pressures: list[Estimate], config: TwinConfig) -> tuple[Estimate, Estimate]:
    area, g = config.strut.piston_area_m2, config.vehicle.gravity_m_s2
    loads = np.array([p.value * area for p in pressures])
    var = np.array([(p.std * area) ** 2 for p in pressures])
    total = loads.sum()
    mass = Estimate(total / g, float(np.sqrt(var.sum())) / g)
    rear = loads[2:].sum()
    wb = config.vehicle.wheelbase_m
    a = wb * rear / total
    # d a / d load_i: front loads wb*(-rear)/total^2, rear loads wb*(total-rear)/total^2
    grad = np.array([-rear, -rear, total - rear, total - rear]) * wb / total**2
    return mass, Estimate(float(a), float(np.sqrt(np.sum(grad**2 * var))))


def lag_samples(rate_hz: float) -> int:
    """The fits' residual-correlation lag: 0.1 s of samples, at least 10."""
    return max(10, int(round(0.1 * rate_hz)))


def strut_level(al: AlignedLog, config: TwinConfig, inputs: CornerInputs, *, fit_index: bool = False,
                lag: int = 50) -> tuple[list[StrutFit], Estimate, Estimate]:
    """Method 1 on an aligned log: each corner's gas spring, then sprung mass and CG (LogError
    when a corner's samples cannot be fitted; :class:`NoMotionLog` when no corner moves)."""
    struts, still = [], []
    for c in CORNER_KEYS:
        try:
            struts.append(fit_corner(al, c, config, inputs, lag=lag, fit_index=fit_index))
        except NoMotion as exc:
            still.append(exc)
        except ValueError as exc:
            raise LogError(f"strut-level fit: {exc}") from None
    if len(still) == len(CORNER_KEYS):
        stds = [e.stroke_std_m * 1e3 for e in still]
        raise NoMotionLog(f"no motion in the log: at no corner does the pressure follow the stroke (a straight line "
                          f"explains at most {max(e.r2 for e in still):.1%} of its variance; stroke std "
                          f"{min(stds):.3f}-{max(stds):.3f} mm, sensor noise): nothing to identify beyond the static loads")
    if still:
        raise LogError(f"strut-level fit: {still[0]}" + (f" (and {len(still) - 1} more corners)" if len(still) > 1 else ""))
    mass, cg = mass_and_cg([s.static_pressure_pa for s in struts], config)
    return struts, mass, cg


@dataclass(frozen=True)
class CornerReview:
    """What the corners' estimates rest on (:func:`review_corners`)."""

    fits: dict[str, StrutFit]  # the strut fits the estimates use, by corner
    checks: dict[str, FitCheck]  # how well each corner's pressure follows its stroke
    doubts: dict[str, str]  # corner -> why its checks cannot tell
    notes: dict[str, str]  # corner -> what else its estimate rests on (a charge changing over the window)


def review_corners(al: AlignedLog, fits: Mapping[str, StrutFit], config: TwinConfig, lag: int,
                   doubts: Mapping[str, str] | None = None, inputs: CornerInputs | None = None) -> CornerReview:
    """Whether each fitted corner's inputs can be trusted (``doubts``: corners already in
    doubt, e.g. two publishers on a topic). In doubt: a pressure at two scales, or a pressure
    and stroke that do not fit one gas spring (:mod:`hp_ident.quality`; with a swap suggested
    when two corners' signals fit each other's). A corner whose fit is bad only because its
    charge changes over the samples (a leak) is refitted with a linear drift of the charge
    (with ``inputs``, the fits' own): its estimate is then the charge at the newest sample,
    and it says so."""
    fits = dict(fits)
    doubt = dict(doubts or {})
    for c in sorted(set(fits) | set(doubt)):  # a pressure at two scales is the likelier cause of a failed fit
        sid = f"pressure_{c}"
        mix = scale_mix(al.values[sid][al.valid[sid]]) if sid in al.values else ""
        if mix:
            doubt[c] = f"{sid} holds samples at two scales: {mix}"
            fits.pop(c, None)
    checks = fit_checks(list(fits.values()))
    notes: dict[str, str] = {}
    strokes, pressures = {}, {}
    for c in fits:
        ok = al.valid[f"pressure_{c}"] & al.valid[f"stroke_{c}"]
        strokes[c] = np.where(ok, al.values[f"stroke_{c}"], np.nan)
        pressures[c] = np.where(ok, al.values[f"pressure_{c}"], np.nan)
    setup = inputs or corner_inputs(al, config, "static", corners=tuple(fits))
    for c, chk in list(checks.items()):
        if chk.good or c in doubt:
            continue
        found = _drifting_fit(al, c, config, setup, lag, chk)
        if found is not None:
            fits[c], checks[c], notes[c] = found
    bad = {c: chk for c, chk in checks.items() if not chk.good and c not in doubt}
    swap = swap_suggestion(strokes, pressures, bad, config.strut) if len(bad) > 1 else ""
    for c, chk in bad.items():
        pair = "; ".join(part for part in swap.split("; ") if part.startswith(f"{c} ") or f" and {c} " in part)
        doubt[c] = chk.reason() + (f"; {pair}" if pair else "")
    return CornerReview(fits, checks, doubt, notes)


#: The knots of a charge drifting other than linearly over a window (a leak that began or ended
#: inside it): the charge piecewise linear in time, knots this far apart [s].
DRIFT_KNOT_S = 1.0


def _drifting_fit(al: AlignedLog, c: str, config: TwinConfig, inputs: CornerInputs, lag: int,
                  chk: FitCheck) -> tuple[StrutFit, FitCheck, str] | None:
    """A corner's fit with its charge drifting linearly over the window, or (when that does not
    fit) piecewise linearly, knots :data:`DRIFT_KNOT_S` apart; the first that fits, with its
    check and note, or None."""
    for knot, what in ((None, "over the window"), (DRIFT_KNOT_S, f"on average over the window (as it comes, "
                                                                 f"every {DRIFT_KNOT_S:g} s)")):
        try:
            fit = fit_corner(al, c, config, inputs, lag=lag, drift=True, drift_knot_s=knot)
        except ValueError:
            continue
        check = FitCheck(c, fit.n_samples, fit.rms_pa, fit.noise_pa, chk.reference_noise_pa, fit.static_pressure_pa.value)
        rate = fit.charge_rate_per_s
        if check.good and rate is not None:
            return fit, check, f"gas charge changing by {100 * rate.value:+.2f} %/s {what}: the estimate is at its newest sample"
    return None


def _geometry(config: TwinConfig, struts: list[StrutFit], fit_index: bool) -> StrutGeometry:
    if not fit_index:
        return config.strut
    return replace(config.strut, polytropic_index=float(np.mean([s.polytropic_index.value for s in struts])))


def body_level(al: AlignedLog, config: TwinConfig, struts: list[StrutFit], mass: Estimate, *, fit_index: bool = False,
               lag: int = 50, friction: bool = True) -> DampingFit:
    """Method 2 on an aligned log: the four orifice diameters (and seal frictions) from the
    heave equation (ValueError when too few samples are usable)."""
    P, okp = al.stack([f"pressure_{c}" for c in CORNER_KEYS])
    Y, oky = al.stack([f"stroke_{c}" for c in CORNER_KEYS])
    ok = okp & oky & al.valid["accel_z"]
    d_nominal = np.array([s.orifice_diameter_m for s in config.design.struts])
    return fit_damping(P, Y, al.values["accel_z"], ok, al.rate_hz, mass.value, _geometry(config, struts, fit_index),
                       d_nominal, lag=lag, friction=friction)


def place_static_loads(al: AlignedLog, config: TwinConfig, struts: list[StrutFit], inputs: CornerInputs,
                       damping: DampingFit) -> tuple[list[StrutFit], CornerInputs]:
    """With the calibration zero: each strut's static point placed again with the mean damper
    and seal force of the body-level orifices and frictions (the static load is the mean strut
    force); with the static zero the fits as they are."""
    if inputs.zero != "calibration":
        return struts, inputs
    friction = damping.seal_friction_n if damping.friction_used else None
    better = corner_inputs(al, config, inputs.zero, reference_temperature_k=inputs.reference_temperature_k,
                           orifice_m=[e.value for e in damping.orifice_m], friction_n=friction)
    better = replace(better, temperature_k=inputs.temperature_k, temperature_notes=inputs.temperature_notes)
    out = []
    for s in struts:
        c = s.corner
        ok = al.valid[f"pressure_{c}"] & al.valid[f"stroke_{c}"]
        force = better.strut_force_n.get(c)
        if force is None or s.stroke_offset_m is None:
            out.append(s)
            continue
        y = al.values[f"stroke_{c}"]
        keep = ok & (np.abs(y - float(np.median(y[ok]))) < 0.95 * config.strut.limit_travel_m)  # the fit's samples
        pb = static_pressure(al.values[f"pressure_{c}"][keep] + force[keep] / config.strut.piston_area_m2,
                             STATIC_LOAD_LAG * lag_samples(al.rate_hz))
        out.append(s.with_static_pressure(pb))
    return out, better


def load_skew(struts: list[StrutFit], area_m2: float) -> Estimate:
    """The diagonal load skew (L_FL + L_RR - L_FR - L_RL) / total of the strut fits' static
    loads (:func:`hp_sim.statics.diagonal_skew`), with its standard error (independent loads)."""
    loads = np.array([s.static_pressure_pa.value for s in struts]) * area_m2
    std = np.array([s.static_pressure_pa.std for s in struts]) * area_m2
    total = loads.sum()
    value = diagonal_skew(loads)
    grad = (np.array([1.0, -1.0, -1.0, 1.0]) - value) / total
    return Estimate(value, float(np.sqrt(np.sum((grad * std) ** 2))))


def predicted_skew(charge_pv_j: list[float], config: TwinConfig, mass: Estimate, cg: Estimate) -> float | None:
    """The diagonal load skew that struts of the charges ``charge_pv_j`` (as measured, at the
    log's temperature) give under the identified body (:func:`hp_sim.statics.static_equilibrium`
    against the nominal struts under the configured load); None when they have no equilibrium."""
    vehicle = replace(config.vehicle, sprung_mass_kg=mass.value, cg_to_front_axle_m=cg.value,
                      cg_to_rear_axle_m=config.vehicle.wheelbase_m - cg.value)
    nominal = np.array([s.charge_pressure_pa * s.gas_volume_m3 for s in config.design.struts])
    try:
        return static_equilibrium(np.asarray(charge_pv_j), vehicle, config.strut, nominal, config.vehicle).diagonal_skew
    except ValueError:
        return None


def _placed_by_twin(fit: StrutFit, static_pressure_pa: float, stroke_level_m: float) -> StrutFit:
    """``fit`` with the output-error fit's static pressure and static point (the stroke level
    the twin found taken off its offset), their intervals the strut level's."""
    if fit.stroke_offset_m is None:
        return fit
    pb = Estimate(static_pressure_pa, fit.static_pressure_pa.std)
    offset = Estimate(fit.stroke_offset_m.value - stroke_level_m, fit.stroke_offset_m.std)
    return replace(fit.with_static_pressure(pb), stroke_offset_m=offset)


def temperature_topics(telemetry: TelemetryMap) -> dict[str, str]:
    """Each corner's gas-temperature topic in ``telemetry`` (for what a note names)."""
    return {c: telemetry.specs[f"temperature_{c}"].topic for c in CORNER_KEYS if f"temperature_{c}" in telemetry.specs}


def identify(log_path: str | Path, *, road: str | Path | None = None, telemetry: TelemetryMap | None = None,
             config: TwinConfig | None = None, options: IdentifyOptions | None = None) -> Identification:
    """The identification of the log at ``log_path`` (see the module docstring)."""
    options = options or IdentifyOptions()
    telemetry = telemetry or TelemetryMap.default()
    t0 = time.perf_counter()
    raw, bus = read_log_report(log_path, telemetry, options.namespace, options.dbc)
    return identify_series(raw, bus, log_path=str(log_path), road=road, telemetry=telemetry, config=config,
                           options=options, started=t0)


def identify_series(raw: Mapping[str, RawSeries], bus: Sequence[Any] = (), *, log_path: str = "(in memory)",
                    road: str | Path | None = None, telemetry: TelemetryMap | None = None,
                    config: TwinConfig | None = None, options: IdentifyOptions | None = None,
                    started: float | None = None) -> Identification:
    """:func:`identify` of signals already read (``raw``: by signal id, as the log readers give
    them; ``bus``: what a CAN log's bus had wrong; ``telemetry``: the map they were read with)."""
    options = options or IdentifyOptions()
    config = config or TwinConfig.default()
    telemetry = telemetry or TelemetryMap.default()
    timings: dict[str, float] = {}
    t0 = time.perf_counter() if started is None else started
    al = align(dict(raw), options.align)
    al.issues[:0] = bus_issues(list(bus), al.origin_s)
    timings["read_and_align"] = time.perf_counter() - t0
    lag = lag_samples(al.rate_hz)
    notes = [IDENTIFIABILITY]
    zero = options.stroke_zero or telemetry.stroke_zero
    # 1. strut level
    t1 = time.perf_counter()
    inputs = corner_inputs(al, config, zero, reference_temperature_k=options.reference_temperature_k,
                           topics=temperature_topics(telemetry))
    try:
        struts, mass, cg = strut_level(al, config, inputs, fit_index=options.fit_index, lag=lag)
    except NoMotionLog as exc:
        return _static_loads(al, config, str(exc), lag, log_path, telemetry.source,
                             None if road is None else str(road), options, timings, t0, inputs)
    review = review_corners(al, {s.corner: s for s in struts}, config, lag, inputs=inputs)
    if review.notes:
        struts = [review.fits.get(s.corner, s) for s in struts]
        mass, cg = mass_and_cg([s.static_pressure_pa for s in struts], config)
    doubts, checks = review.doubts, review.checks
    notes.extend(f"{c}: {note}" for c, note in review.notes.items())
    notes.extend(f"{c}: cannot tell: {why}" for c, why in doubts.items())
    timings["strut_level"] = time.perf_counter() - t1
    # 2. body level
    t2 = time.perf_counter()
    geometry = _geometry(config, struts, options.fit_index)
    d_nominal = np.array([s.orifice_diameter_m for s in config.design.struts])
    try:
        damping: DampingFit | None = body_level(al, config, struts, mass, fit_index=options.fit_index, lag=lag,
                                                friction=options.fit_friction)
    except ValueError as exc:
        damping = None
        notes.append(f"body-level fit not possible: {exc}")
    if damping is not None and zero == "calibration":  # the static loads again, with the damper and seal forces found
        struts, inputs = place_static_loads(al, config, struts, inputs, damping)
        mass, cg = mass_and_cg([s.static_pressure_pa for s in struts], config)
    timings["body_level"] = time.perf_counter() - t2
    # 3. output error
    oe = None
    if road is not None and options.output_error:
        t3 = time.perf_counter()
        road_z = load_road(road, float(al.time_s[-1]))
        vehicle = replace(config.vehicle, sprung_mass_kg=mass.value, cg_to_front_axle_m=cg.value,
                          cg_to_rear_axle_m=config.vehicle.wheelbase_m - cg.value)
        meas = np.stack([al.values[ch] for ch in CHANNELS], axis=1)
        for s in struts:  # the twin's strokes are from its static points
            if s.stroke_offset_m is not None:
                meas[:, CHANNELS.index(f"stroke_{s.corner}")] -= s.stroke_offset_m.value
        okm = np.logical_and.reduce([al.valid[ch] for ch in CHANNELS])
        pv0 = np.array([s.charge_pv_j.value for s in struts])
        d0 = np.array([e.value for e in damping.orifice_m]) if damping is not None else d_nominal
        d0 = np.clip(d0, 0.3 * d_nominal, 3.0 * d_nominal)
        va = np.array([s.gas_volume_m3 for s in config.design.struts])
        loads = np.array([s.static_pressure_pa.value for s in struts]) * config.strut.piston_area_m2
        friction = np.zeros(4) if damping is None else np.clip(damping.seal_friction_n, 0.0, 1.0e5)
        oe = fit_output_error(al.time_s, meas, okm, road_z, vehicle, geometry, va, pv0, d0, algorithm=options.algorithm,
                              budget=options.budget, pop_size=options.pop_size, seed=options.seed,
                              settle_s=options.settle_s, lag=lag, static_loads_n=loads, seal_friction_n=friction)
        if zero == "calibration" and oe.static_pressure_pa is not None and oe.stroke_level_m is not None:
            # the twin's mean levels place the static points (what the ride's rectification adds is in them)
            struts = [_placed_by_twin(s, oe.static_pressure_pa[i], oe.stroke_level_m[i]) for i, s in enumerate(struts)]
            mass, cg = mass_and_cg([s.static_pressure_pa for s in struts], config)
            notes.append("the static pressures and sags are the output-error fit's: the twin's mean pressure and stroke "
                         "on the measured road against the measured ones")
        timings["output_error"] = time.perf_counter() - t3
    ident = Identification(config, al, struts, mass, cg, damping, oe, [], timings, log_path, telemetry.source,
                           None if road is None else str(road), options, notes, fit_checks=checks, doubts=doubts,
                           inputs=inputs)
    ident.load_skew = load_skew(struts, config.strut.piston_area_m2)
    pv_measured, _ = ident.charge_pv
    ident.predicted_skew = predicted_skew([e.value for e in pv_measured], config, mass, cg)
    if skew_agrees(ident.load_skew, ident.predicted_skew) is False:
        notes.append(f"the {_skew_text(ident.load_skew, ident.predicted_skew)}: the charges do not explain how the "
                     "load is shared (uneven ground, a twisted frame, a strut sticking on its seals, or a charge "
                     "estimate that is off)")
    ident.verdicts = identification_verdicts(ident)
    if options.speed_m_s is not None:
        t4 = time.perf_counter()
        ident.roughness = _roughness(ident, options.speed_m_s)
        timings["road_roughness"] = time.perf_counter() - t4
    timings["total"] = time.perf_counter() - t0
    return ident


def _celsius(kelvin: float) -> str:
    return f"{kelvin - ZERO_CELSIUS_K:.1f} C"


def charge_basis(fit: StrutFit, reference_temperature_k: float) -> str:
    """What a corner's charge verdict says of its temperature: the reference it is at and the
    gas temperature measured, or that it is not corrected."""
    if fit.temperature_corrected:
        return f"at {_celsius(reference_temperature_k)} (gas at {_celsius(fit.gas_temperature_k)})"
    return NOT_CORRECTED


def _skew_text(skew: Estimate, predicted: float | None) -> str:
    light = "FR-RL" if skew.value > 0 else "FL-RR"
    text = f"diagonal load skew {100 * skew.value:+.1f} % ± {196 * skew.std:.1f} ({light} diagonal lighter)"
    return text + ("" if predicted is None else f"; the identified charges give {100 * predicted:+.1f} %")


def skew_agrees(skew: Estimate, predicted: float | None) -> bool | None:
    """Whether the measured skew is what the identified charges give (within 3 standard errors
    and 1 % of the load; None when nothing predicts it)."""
    if predicted is None:
        return None
    return abs(skew.value - predicted) <= 3.0 * skew.std + 0.01


def identification_verdicts(ident: Identification) -> list[Verdict]:
    """The verdicts of an identification: on the charges at the reference temperature, with
    what each rests on (its temperature; the sag and the diagonal load skew; the seal friction)."""
    pv, pv_method = ident.charge_pv_ref
    d, d_method = ident.orifice
    ref = ident.options.reference_temperature_k
    charge_notes, evidence = {}, {}
    skew = ident.load_skew
    friction = ident.seal_friction
    for i, s in enumerate(ident.struts):
        c = s.corner
        charge_notes[c] = charge_basis(s, ref)
        parts = []
        if s.stroke_offset_m is not None:
            o = s.stroke_offset_m
            parts.append(f"sag {1e3 * o.value:+.1f} mm ± {1.96e3 * o.std:.1f} from the calibration ride height")
        if skew is not None:
            diagonal = ("fl", "rr") if c in ("fl", "rr") else ("fr", "rl")
            light = (skew.value < 0) == (diagonal == ("fl", "rr"))
            significant = abs(skew.value) > 1.96 * skew.std
            parts.append(_skew_text(skew, ident.predicted_skew) + (
                f"; {c.upper()}'s diagonal is the lighter one" if significant and light else ""))
        evidence[c] = "; ".join(parts)
        if friction is not None and ident.damping is not None:
            f = friction[i]
            evidence[c + ":orifice"] = f"seal friction {f.value / 1e3:.2f} kN ± {1.96 * f.std / 1e3:.2f} (body level" + (
                ")" if ident.damping.friction_used else "; not significant over the four corners: taken as 0)")
    return verdicts(pv, pv_method, d, d_method, ident.config.design, ident.options.thresholds, ident.doubts,
                    charge_notes=charge_notes, evidence=evidence,
                    temperatures_k={s.corner: s.gas_temperature_k for s in ident.struts})


def _static_loads(al: AlignedLog, config: TwinConfig, reason: str, lag: int, log_path: str, source: str,
                  road: str | None, options: IdentifyOptions, timings: dict[str, float], t0: float,
                  inputs: CornerInputs | None = None) -> Identification:
    """The identification of a log in which no strut moves: the static loads alone."""
    try:
        pressures = [static_pressure(al.values[f"pressure_{c}"][al.valid[f"pressure_{c}"]], lag) for c in CORNER_KEYS]
    except ValueError as exc:
        raise LogError(f"static pressures: {exc}") from None
    mass, cg = mass_and_cg(pressures, config)
    notes = [f"{reason}. p_a V_a and D_d are not identifiable from it: no verdicts. The static pressure of each "
             "corner is the mean of its samples."]
    if road is not None:
        notes.append("the road was given, but a truck that does not move has no ride to fit the twin to")
    if options.speed_m_s is not None:
        notes.append("no road roughness: the strokes show no motion")
    timings["total"] = time.perf_counter() - t0
    return Identification(config, al, [], mass, cg, None, None, [], timings, log_path, source, road, options, notes,
                          no_motion=reason, static_only_pressures=pressures, inputs=inputs)


def _roughness(ident: Identification, speed_m_s: float) -> RoughnessEstimate:
    try:
        return roughness_of(ident.aligned, ident.identified_config(), speed_m_s)
    except ValueError as exc:
        raise LogError(f"road roughness: {exc}") from None


def roughness_of(al: AlignedLog, truck: TwinConfig, speed_m_s: float, stroke_noise_m: float = 0.0) -> RoughnessEstimate:
    """The road's G_q(n0) from an aligned log's strokes, with the identified truck ``truck``
    (invalid samples filled linearly: a handful of dropped samples does not move a band
    power); ValueError when the strokes cannot give it."""
    strokes = np.empty((al.time_s.size, 4))
    for i, c in enumerate(CORNER_KEYS):
        ok = al.valid[f"stroke_{c}"]
        strokes[:, i] = np.interp(al.time_s, al.time_s[ok], al.values[f"stroke_{c}"][ok])
    return RoughnessEstimator(truck).estimate(strokes, 1.0 / al.rate_hz, speed_m_s, stroke_noise_m)


def summary_dict(ident: Identification) -> dict[str, Any]:
    """What ``identification.json`` holds."""
    al = ident.aligned
    cfg = ident.config
    area = cfg.strut.piston_area_m2
    pv, pv_method = ident.charge_pv
    pv_ref, _ = ident.charge_pv_ref if ident.struts else ([], "")
    d, d_method = ident.orifice
    friction = ident.seal_friction
    ref_c = ident.options.reference_temperature_k - ZERO_CELSIUS_K
    corners = {}
    for i, c in enumerate(CORNER_KEYS):
        pb = ident.static_pressures[i]
        nominal = cfg.design.struts[i]
        entry: dict[str, Any] = {
            "static_pressure_pa": pb.as_dict("Pa"),
            "static_load_n": Estimate(pb.value * area, pb.std * area).as_dict("N"),
            "nominal": {"charge_pressure_pa": nominal.charge_pressure_pa, "gas_volume_m3": nominal.gas_volume_m3,
                        "charge_pv_j": nominal.charge_pressure_pa * nominal.gas_volume_m3,
                        "orifice_diameter_m": nominal.orifice_diameter_m},
        }
        if ident.no_motion is not None:
            entry |= {"charge_pv_j": None, "orifice_diameter_m": None, "not_identifiable": ["charge_pv_j", "orifice_diameter_m"]}
            corners[c] = entry
            continue
        s = ident.struts[i]
        entry |= {
            # the charge referred to the reference temperature (20 C unless reference_temperature_c says otherwise)
            "charge_pv_20c_j": pv_ref[i].as_dict("J") | {"method": pv_method, "reference_temperature_c": ref_c},
            # as measured: at the mean gas temperature of the log
            "charge_pv_j": pv[i].as_dict("J") | {"method": pv_method},
            "charge_pv_strut_level_j": s.charge_pv_j.as_dict("J"),
            "gas_temperature_c": s.gas_temperature_k - ZERO_CELSIUS_K if s.temperature_corrected else None,
            "temperature_corrected": s.temperature_corrected,
            "temperature_note": charge_basis(s, ident.options.reference_temperature_k),
            "static_stroke_m": None if s.stroke_offset_m is None else s.stroke_offset_m.as_dict("m")
            | {"what": "the strut's static point on its sensor: its sag from the calibration ride height"},
            "charge_pressure_pa": None, "gas_volume_m3": None,
            "polytropic_index": (s.polytropic_index.as_dict("") | {"fitted": True}) if s.index_fitted
            else {"value": s.polytropic_index.value, "fitted": False},
            "strut_fit": {"samples": s.n_samples, "pressure_rms_pa": s.rms_pa}
            | ({"check": ident.fit_checks[c].as_dict()} if c in ident.fit_checks else {}),
            "cannot_tell": ident.doubts.get(c, ""),
        }
        if d is not None:
            entry["orifice_diameter_m"] = d[i].as_dict("m") | {"method": d_method}
        if ident.damping is not None:
            entry["orifice_diameter_body_level_m"] = ident.damping.orifice_m[i].as_dict("m")
        if friction is not None:
            entry["seal_friction_n"] = friction[i].as_dict("N") | {"method": "body level",
                                                                   "used": bool(ident.damping and ident.damping.friction_used)}
        corners[c] = entry
    mass = ident.sprung_mass
    vehicle = {
        "sprung_mass_kg": mass.as_dict("kg"),
        "payload_change_kg": Estimate(mass.value - cfg.vehicle.sprung_mass_kg, mass.std).as_dict("kg"),
        "configured_sprung_mass_kg": cfg.vehicle.sprung_mass_kg,
        "cg_to_front_axle_m": ident.cg_to_front.as_dict("m"),
    }
    if ident.load_skew is not None:
        vehicle["diagonal_load_skew"] = ident.load_skew.as_dict("") | {
            "definition": "(L_FL + L_RR - L_FR - L_RL) / total static load", "from_identified_charges": ident.predicted_skew,
            "agrees": skew_agrees(ident.load_skew, ident.predicted_skew)}
    if ident.options.empty_sprung_mass_kg is not None:
        vehicle["payload_kg"] = Estimate(mass.value - ident.options.empty_sprung_mass_kg, mass.std).as_dict("kg")
    quality: dict[str, Any] = {"strut_level_pressure_rms_pa": {s.corner: s.rms_pa for s in ident.struts}} if ident.struts else {}
    if ident.damping is not None:
        quality["body_level_heave_rms_n"] = ident.damping.rms_n
    if ident.output_error is not None:
        oe = ident.output_error
        quality["output_error_rms"] = oe.rms
        quality["output_error"] = {"samples": oe.n_samples, "evaluations": oe.evaluations, "iterations": oe.iterations,
                                   "global_algorithm": oe.global_algorithm, "seconds": oe.elapsed_s}
    return {
        "log": ident.log_path, "telemetry_map": ident.telemetry_source, "road": ident.road_path,
        "methods": {"static_loads": True, "strut_level": bool(ident.struts), "body_level": ident.damping is not None,
                    "output_error": ident.output_error is not None},
        "no_motion": ident.no_motion,
        "stroke_zero": ident.stroke_zero, "reference_temperature_c": ref_c,
        "assumptions": model_assumptions(ident),
        "data": {"duration_s": float(al.time_s[-1]), "rate_hz": al.rate_hz, "signal_rates_hz": al.rates_hz,
                 "valid_fraction": {k: float(np.mean(v)) for k, v in al.valid.items()},
                 "issues": [i.__dict__ for i in al.issues]},
        "corners": corners, "vehicle": vehicle, "fit_quality": quality,
        "verdicts": [v.as_dict() for v in ident.verdicts],
        "road_roughness": None if ident.roughness is None else {
            **ident.roughness.to_dict(), "speed_m_s": ident.options.speed_m_s,
            "method": "the identified twin's 2-25 Hz stroke response matched (hp_sim.roughness)"},
        "thresholds": ident.options.thresholds.__dict__, "notes": ident.notes, "timings_s": ident.timings_s,
    }


def _hysteresis(al: AlignedLog, fit: StrutFit, area: float, strut: StrutGeometry) -> Estimate:
    """The part of a corner's strut-level residual that follows the sign of its stroke rate [Pa]
    (a loop in pressure against stroke: heat passing between gas and cylinder, a lagging sensor;
    the gas law has none)."""
    from .corners import rate_window, stroke_rates
    from .fits import hac_covariance, smooth_sign

    c = fit.corner
    ok = al.valid[f"pressure_{c}"] & al.valid[f"stroke_{c}"]
    v, whole = stroke_rates(al, c, ok, rate_window(al.rate_hz))
    use = ok & whole
    y, p = al.values[f"stroke_{c}"][use], al.values[f"pressure_{c}"][use]
    resid = p - fit.model(y, area)
    x = np.stack([np.ones(y.size), smooth_sign(v[use], 0.05)], axis=1)
    coef, *_ = np.linalg.lstsq(x, resid, rcond=None)
    cov = hac_covariance(x, resid - x @ coef, lag_samples(al.rate_hz))
    return Estimate(float(coef[1]), float(np.sqrt(cov[1, 1])))


def _halves(al: AlignedLog, ident: Identification, c: str) -> Estimate | None:
    """How much a corner's charge at the reference temperature differs between the log's
    second and first half (relative), or None when a half cannot be fitted."""
    inputs = ident.inputs
    if inputs is None:
        return None
    n = al.time_s.size
    parts = []
    for part in (slice(0, n // 2), slice(n // 2, n)):
        sub = AlignedLog(al.time_s[part], al.origin_s, {k: v[part] for k, v in al.values.items()},
                         {k: v[part] for k, v in al.valid.items()})
        sub_inputs = replace(inputs, temperature_k={k: None if v is None else v[part] for k, v in inputs.temperature_k.items()},
                             strut_force_n={k: None if v is None else v[part] for k, v in inputs.strut_force_n.items()})
        try:
            parts.append(fit_corner(sub, c, ident.config, sub_inputs, lag=lag_samples(al.rate_hz)).charge_ref)
        except ValueError:
            return None
    a, b = parts
    return Estimate(b.value / a.value - 1.0, math.hypot(a.std / a.value, b.std / b.value))


def model_assumptions(ident: Identification) -> list[dict[str, Any]]:
    """What the identification's model takes for granted that a real truck may break (seal
    friction, gas temperature, tyre stiffness, stroke zero, load split), each with what was
    assumed, whether the log allowed a check, how, and what it found."""
    if ident.no_motion is not None or not ident.struts:
        return [{"assumption": "the strut model", "assumed": "nothing identified beyond the static loads", "checked": False,
                 "how": "", "finding": ident.no_motion or ""}]
    cfg, al = ident.config, ident.aligned
    area = cfg.strut.piston_area_m2
    out: list[dict[str, Any]] = []
    friction = ident.seal_friction
    loops = {s.corner: _hysteresis(al, s, area, cfg.strut) for s in ident.struts}
    loop_text = ", ".join(f"{c} {e.value / 1e3:+.1f} ± {1.96 * e.std / 1e3:.1f} kPa" for c, e in loops.items())
    if friction is not None and ident.damping is not None:
        used = ident.damping.friction_used
        out.append({"assumption": "seal friction", "assumed": ("Coulomb friction of the rod seals, F_f s(v), estimated "
                    "per corner at body level" + (" and held in the output-error fit" if ident.output_error else ""))
                    if used else "frictionless seals: the friction fitted at body level is not significant",
                    "checked": True, "how": "estimated (heave equation) with its interval; kept when its Wald statistic "
                    f"over the four corners exceeds {FRICTION_WALD_LIMIT:g} (here {ident.damping.friction_wald:.1f}) and "
                    f"one exceeds {FRICTION_MIN_N:g} N",
                    "finding": ", ".join(f"{c} {e.value / 1e3:.2f} ± {1.96 * e.std / 1e3:.2f} kN"
                                         for c, e in zip(CORNER_KEYS, friction))})
    else:
        out.append({"assumption": "seal friction", "assumed": "none (frictionless seals)", "checked": False,
                    "how": "needs the IMU's vertical force (body level)" if ident.damping is None else "fit without friction",
                    "finding": "friction of a few kN lowers the orifice estimate; the gas charge is not affected"})
    halves = {s.corner: _halves(al, ident, s.corner) for s in ident.struts}
    drift = ", ".join(f"{c} {100 * e.value:+.2f} ± {196 * e.std:.2f} %" for c, e in halves.items() if e is not None)
    corrected = [s.corner for s in ident.struts if s.temperature_corrected]
    temps = ", ".join(f"{s.corner} {s.gas_temperature_k - ZERO_CELSIUS_K:.1f} C" for s in ident.struts if s.temperature_corrected)
    ref = _celsius(ident.options.reference_temperature_k)
    out.append({"assumption": "gas temperature",
                "assumed": (f"the charge referred to {ref} by the gas law with the measured gas temperature (mean {temps})"
                            if corrected else f"the gas at {ref}: the charge is not temperature-corrected")
                + ("" if len(corrected) in (0, 4) else f"; not corrected at {', '.join(c for c in CORNER_KEYS if c not in corrected)}"),
                "checked": bool(drift), "how": "drift of the charge between the log's halves (a warming or cooling gas, "
                "or a leak, moves it)", "finding": drift or "not enough samples in a half"})
    oe = ident.output_error
    if oe is not None:
        ratios = {ch: oe.rms[ch] / max(_white(oe, ch), 1e-30) for ch in ("stroke_fl", "stroke_rl", "accel_z")}
        out.append({"assumption": "tyre stiffness and unsprung masses", "assumed": "the configured ones (tyre "
                    f"{cfg.vehicle.tyre_stiffness_front_n_m / 1e6:.2f} / {cfg.vehicle.tyre_stiffness_rear_n_m / 1e6:.2f} MN/m)",
                    "checked": True, "how": "residual structure of the output-error fit: its RMS over its white part "
                    "(1 when the twin explains all but sensor noise)",
                    "finding": ", ".join(f"{ch} {r:.2f}" for ch, r in ratios.items())})
    else:
        out.append({"assumption": "tyre stiffness and unsprung masses", "assumed": "the configured ones",
                    "checked": False, "how": "needs the road under the wheels (output-error fit)",
                    "finding": "the strut-level and body-level estimates do not use them"})
    if ident.stroke_zero == "calibration":
        sags = ", ".join(f"{s.corner} {1e3 * s.stroke_offset_m.value:+.1f} ± {1.96e3 * s.stroke_offset_m.std:.1f} mm"
                         for s in ident.struts if s.stroke_offset_m is not None)
        out.append({"assumption": "stroke zero", "assumed": "the strokes read zero at the calibration ride height "
                    "(stroke_zero: calibration); each strut's static point estimated from its mean strut force "
                    f"(damper and seal forces from {ident.inputs.force_basis if ident.inputs else 'none'})",
                    "checked": True, "how": "the static point on each sensor (the sag)", "finding": sags})
    else:
        means = ", ".join(f"{c} {1e3 * float(np.nanmean(al.values[f'stroke_{c}'])):+.2f} mm" for c in CORNER_KEYS)
        out.append({"assumption": "stroke zero", "assumed": "the strokes read zero at each strut's static point "
                    "(stroke_zero: static)", "checked": True,
                    "how": "the mean stroke (a zero elsewhere, e.g. a fixed calibration with a sagging strut, shows as "
                    "a mean of several mm)", "finding": means})
    skew = ident.load_skew
    if skew is not None:
        agrees = skew_agrees(skew, ident.predicted_skew)
        out.append({"assumption": "static load split", "assumed": "each corner's static load measured (four struts under "
                    "a rigid body share the weight by their charges, not by the nominal split)", "checked": agrees is not None,
                    "how": "the diagonal load skew against the one the identified charges give",
                    "finding": _skew_text(skew, ident.predicted_skew) + ("" if agrees is None else
                                                                         (": agrees" if agrees else ": does not agree"))})
    out.append({"assumption": "gas law", "assumed": "a polytropic gas spring (r = "
                f"{np.mean([s.polytropic_index.value for s in ident.struts]):.3g}"
                + (", fitted)" if ident.options.fit_index else ", the configured index)"), "checked": True,
                "how": "hysteresis in pressure against stroke: the strut-level residual that follows the stroke rate's sign",
                "finding": loop_text})
    return out


def _white(oe: OutputErrorFit, channel: str) -> float:
    from .fits import white_noise

    i = CHANNELS.index(channel)
    return white_noise(oe.modelled[:, i] - oe.measured[:, i])
