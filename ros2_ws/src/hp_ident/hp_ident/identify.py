"""Identification of a truck's struts from its log: what ``hp-identify`` runs.

Methods, by the signals they need (README, "Identification"):

1. strut level (pressure + stroke per corner; no road, no IMU): p_b, static corner load,
   sprung mass, CG, payload change, p_a V_a (and r with ``fit_index``);
2. body level (adds the IMU's vertical specific force): the orifice diameters from the heave
   equation (road-free);
3. output error (adds the road under the wheels): p_a V_a and D_d of every corner by fitting
   the whole twin to pressures, strokes and body acceleration (KOA, then Levenberg-Marquardt).

The verdicts use the best method the data allow (3, else 2 for D_d and 1 for p_a V_a). A log
in which no strut moves (a truck standing still: pressures and strokes are sensor noise) gives
the static loads only: each corner's static pressure and load and the sprung mass and CG from
them, with p_a V_a and D_d not identifiable and no verdicts (``Identification.no_motion``).
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from hp_sim.config import CORNER_KEYS, ConfigError, StrutGeometry, TwinConfig
from hp_sim.csvtable import read_csv_table
from hp_sim.road import ROAD_CSV_COLUMNS
from hp_sim.roughness import RoughnessEstimate, RoughnessEstimator

from .align import AlignedLog, AlignOptions, align, bus_issues
from .fits import DampingFit, Estimate, NoMotion, StrutFit, fit_damping, fit_strut, static_pressure
from .health import Thresholds, Verdict, verdicts
from .logs import LogError, read_log_report
from .output_error import CHANNELS, OutputErrorFit, fit_output_error
from .quality import FitCheck, fit_checks, scale_mix, swap_suggestion
from .telemetry_map import TelemetryMap

__all__ = ["IdentifyOptions", "Identification", "identify", "strut_level", "body_level", "load_road",
           "IDENTIFIABILITY", "lag_samples", "roughness_of", "identified_truck", "mass_and_cg", "CornerReview",
           "review_corners", "NoMotionLog"]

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
        """The nominal truck with the identified sprung mass, CG, index and design."""
        pv, _ = self.charge_pv
        d, _ = self.orifice
        index = float(np.mean([s.polytropic_index.value for s in self.struts])) if self.options.fit_index else None
        return identified_truck(self.config, self.sprung_mass.value, self.cg_to_front.value, [e.value for e in pv],
                                None if d is None else [e.value for e in d], index)


def identified_truck(config: TwinConfig, sprung_mass_kg: float, cg_to_front_axle_m: float, charge_pv_j: list[float],
                     orifice_diameter_m: list[float] | None = None, polytropic_index: float | None = None) -> TwinConfig:
    """``config`` with an identified sprung mass, CG and struts (p_a = p_a V_a / the configured
    V_a; orifices and index kept where not identified)."""
    wheelbase = config.vehicle.wheelbase_m
    vehicle = replace(config.vehicle, sprung_mass_kg=sprung_mass_kg, cg_to_front_axle_m=cg_to_front_axle_m,
                      cg_to_rear_axle_m=wheelbase - cg_to_front_axle_m)
    strut = config.strut if polytropic_index is None else replace(config.strut, polytropic_index=polytropic_index)
    struts = []
    for i, s in enumerate(config.design.struts):
        struts.append(replace(s, charge_pressure_pa=charge_pv_j[i] / s.gas_volume_m3,
                              orifice_diameter_m=s.orifice_diameter_m if orifice_diameter_m is None
                              else orifice_diameter_m[i]))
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


def strut_level(al: AlignedLog, config: TwinConfig, *, fit_index: bool = False,
                lag: int = 50) -> tuple[list[StrutFit], Estimate, Estimate]:
    """Method 1 on an aligned log: each corner's gas spring, then sprung mass and CG (LogError
    when a corner's samples cannot be fitted; :class:`NoMotionLog` when no corner moves)."""
    struts, still = [], []
    for c in CORNER_KEYS:
        ok = al.valid[f"pressure_{c}"] & al.valid[f"stroke_{c}"]
        try:
            struts.append(fit_strut(c, al.values[f"stroke_{c}"][ok], al.values[f"pressure_{c}"][ok], config.strut,
                                    fit_index=fit_index, lag=lag))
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
                   doubts: Mapping[str, str] | None = None) -> CornerReview:
    """Whether each fitted corner's inputs can be trusted (``doubts``: corners already in
    doubt, e.g. two publishers on a topic). In doubt: a pressure at two scales, or a pressure
    and stroke that do not fit one gas spring (:mod:`hp_ident.quality`; with a swap suggested
    when two corners' signals fit each other's). A corner whose fit is bad only because its
    charge changes over the samples (a leak, the gas warming) is refitted with a linear drift
    of the charge: its estimate is then the charge at the newest sample, and it says so."""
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
    for c, chk in list(checks.items()):
        if chk.good or c in doubt:
            continue
        ok = np.isfinite(strokes[c])
        try:
            drifting = fit_strut(c, strokes[c][ok], pressures[c][ok], config.strut, lag=lag, time_s=al.time_s[ok])
        except ValueError:
            continue
        refit = FitCheck(c, drifting.n_samples, drifting.rms_pa, drifting.noise_pa, chk.reference_noise_pa,
                         drifting.static_pressure_pa.value)
        if refit.good and drifting.charge_rate_per_s is not None:
            fits[c], checks[c] = drifting, refit
            notes[c] = (f"gas charge changing by {100 * drifting.charge_rate_per_s.value:+.2f} %/s over the window: "
                        f"the estimate is at its newest sample")
    bad = {c: chk for c, chk in checks.items() if not chk.good and c not in doubt}
    swap = swap_suggestion(strokes, pressures, bad, config.strut) if len(bad) > 1 else ""
    for c, chk in bad.items():
        pair = "; ".join(part for part in swap.split("; ") if part.startswith(f"{c} ") or f" and {c} " in part)
        doubt[c] = chk.reason() + (f"; {pair}" if pair else "")
    return CornerReview(fits, checks, doubt, notes)


def _geometry(config: TwinConfig, struts: list[StrutFit], fit_index: bool) -> StrutGeometry:
    if not fit_index:
        return config.strut
    return replace(config.strut, polytropic_index=float(np.mean([s.polytropic_index.value for s in struts])))


def body_level(al: AlignedLog, config: TwinConfig, struts: list[StrutFit], mass: Estimate, *, fit_index: bool = False,
               lag: int = 50) -> DampingFit:
    """Method 2 on an aligned log: the four orifice diameters from the heave equation
    (ValueError when too few samples are usable)."""
    P, okp = al.stack([f"pressure_{c}" for c in CORNER_KEYS])
    Y, oky = al.stack([f"stroke_{c}" for c in CORNER_KEYS])
    ok = okp & oky & al.valid["accel_z"]
    d_nominal = np.array([s.orifice_diameter_m for s in config.design.struts])
    return fit_damping(P, Y, al.values["accel_z"], ok, al.rate_hz, mass.value, _geometry(config, struts, fit_index),
                       d_nominal, lag=lag)


def identify(log_path: str | Path, *, road: str | Path | None = None, telemetry: TelemetryMap | None = None,
             config: TwinConfig | None = None, options: IdentifyOptions | None = None) -> Identification:
    options = options or IdentifyOptions()
    config = config or TwinConfig.default()
    telemetry = telemetry or TelemetryMap.default()
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    raw, bus = read_log_report(log_path, telemetry, options.namespace, options.dbc)
    al = align(raw, options.align)
    al.issues[:0] = bus_issues(bus, al.origin_s)
    timings["read_and_align"] = time.perf_counter() - t0
    lag = lag_samples(al.rate_hz)
    notes = [IDENTIFIABILITY]
    # 1. strut level
    t1 = time.perf_counter()
    try:
        struts, mass, cg = strut_level(al, config, fit_index=options.fit_index, lag=lag)
    except NoMotionLog as exc:
        return _static_loads(al, config, str(exc), lag, str(log_path), telemetry.source,
                             None if road is None else str(road), options, timings, t0)
    review = review_corners(al, {s.corner: s for s in struts}, config, lag)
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
        damping: DampingFit | None = body_level(al, config, struts, mass, fit_index=options.fit_index, lag=lag)
    except ValueError as exc:
        damping = None
        notes.append(f"body-level fit not possible: {exc}")
    timings["body_level"] = time.perf_counter() - t2
    # 3. output error
    oe = None
    if road is not None and options.output_error:
        t3 = time.perf_counter()
        road_z = load_road(road, float(al.time_s[-1]))
        vehicle = replace(config.vehicle, sprung_mass_kg=mass.value, cg_to_front_axle_m=cg.value,
                          cg_to_rear_axle_m=config.vehicle.wheelbase_m - cg.value)
        meas = np.stack([al.values[ch] for ch in CHANNELS], axis=1)
        okm = np.logical_and.reduce([al.valid[ch] for ch in CHANNELS])
        pv0 = np.array([s.charge_pv_j.value for s in struts])
        d0 = np.array([e.value for e in damping.orifice_m]) if damping is not None else d_nominal
        d0 = np.clip(d0, 0.3 * d_nominal, 3.0 * d_nominal)
        va = np.array([s.gas_volume_m3 for s in config.design.struts])
        oe = fit_output_error(al.time_s, meas, okm, road_z, vehicle, geometry, va, pv0, d0, algorithm=options.algorithm,
                              budget=options.budget, pop_size=options.pop_size, seed=options.seed,
                              settle_s=options.settle_s, lag=lag)
        timings["output_error"] = time.perf_counter() - t3
    ident = Identification(config, al, struts, mass, cg, damping, oe, [], timings, str(log_path), telemetry.source,
                           None if road is None else str(road), options, notes, fit_checks=checks, doubts=doubts)
    pv, pv_method = ident.charge_pv
    d, d_method = ident.orifice
    ident.verdicts = verdicts(pv, pv_method, d, d_method, config.design, options.thresholds, doubts)
    if options.speed_m_s is not None:
        t4 = time.perf_counter()
        ident.roughness = _roughness(ident, options.speed_m_s)
        timings["road_roughness"] = time.perf_counter() - t4
    timings["total"] = time.perf_counter() - t0
    return ident


def _static_loads(al: AlignedLog, config: TwinConfig, reason: str, lag: int, log_path: str, source: str,
                  road: str | None, options: IdentifyOptions, timings: dict[str, float], t0: float) -> Identification:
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
                          no_motion=reason, static_only_pressures=pressures)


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
    d, d_method = ident.orifice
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
            "charge_pv_j": pv[i].as_dict("J") | {"method": pv_method},
            "charge_pv_strut_level_j": s.charge_pv_j.as_dict("J"),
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
        corners[c] = entry
    mass = ident.sprung_mass
    vehicle = {
        "sprung_mass_kg": mass.as_dict("kg"),
        "payload_change_kg": Estimate(mass.value - cfg.vehicle.sprung_mass_kg, mass.std).as_dict("kg"),
        "configured_sprung_mass_kg": cfg.vehicle.sprung_mass_kg,
        "cg_to_front_axle_m": ident.cg_to_front.as_dict("m"),
    }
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
