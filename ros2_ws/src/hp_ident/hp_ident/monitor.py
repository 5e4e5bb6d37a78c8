"""Shadow mode: a rolling estimate of a truck's struts from its live telemetry, and their health
with hysteresis (no ROS: the ``strut_monitor`` node feeds it and publishes what it returns).

Samples come in per signal of the telemetry map (:meth:`StrutMonitor.add`: header stamps in s,
SI values, and the monotonic time they were received). Telemetry from outside is untrusted;
what is wrong is counted in :attr:`StrutMonitor.events`, never silently used:

* a non-finite stamp or value, or a value outside its kind's plausible range, is dropped;
* a stamp more than ``max_backstep_s`` older than the newest of its signal is a clock jump
  (a replay restarted, a sim clock reset): that signal's buffer starts again from it;
* a silence of more than ``gap_s`` in a signal's stamps (a topic stopped, a publisher
  restarted, a forward clock jump) ends a window: estimates use the data after the newest gap;
* stamps out of order or repeated inside the window are sorted or dropped by
  :func:`hp_ident.align.align`, as offline.

Every :meth:`StrutMonitor.update` fits the newest ``window_s`` that all pressure and stroke
signals share (at least ``min_window_s``) with the same methods ``hp-identify`` runs on a log
(:func:`hp_ident.identify.strut_level`, and :func:`~hp_ident.identify.body_level` when the
IMU is there): per corner the static pressure p_b and corner load, p_a V_a, the orifice
diameter D_d, each with its standard error; the sprung mass and the payload. A topic whose
last sample arrived more than ``stale_after_s`` ago is stale: the update says so, and the
estimate it returns carries its age (``data_age_s``, from the newest sample it used), never
shown as fresh.

Health per corner (:class:`HealthTracker`), from the estimates relative to the nominal design:
low gas charge (p_a V_a below nominal by ``warn_fraction`` = WARN, by ``error_fraction`` =
ERROR) and orifice out of spec (D_d off nominal by ``orifice_warn_fraction`` /
``orifice_error_fraction``). A level is raised after ``confirm_updates`` consecutive updates
beyond its threshold and lowered only after as many updates back inside it by
``clear_margin`` (a recharge clears a leak alarm; noise at the threshold does not flap).

:meth:`StrutMonitor.roughness` estimates the haul road's ISO 8608 G_q(n0) from the newest
``roughness_window_s`` of strokes with the identified truck (:mod:`hp_sim.roughness`): slower
(seconds), so the node runs it less often.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hp_sim.config import CORNER_KEYS, ConfigError, TwinConfig
from hp_sim.roughness import RoughnessEstimate
from hp_sim.status import ERROR, LEVEL_NAMES, OK, STALE, WARN, Status

from .align import AlignedLog, AlignOptions, align
from .fits import Estimate, StrutFit, fit_strut
from .identify import body_level, identified_truck, lag_samples, mass_and_cg, review_corners, roughness_of
from .logs import LogError, RawSeries
from .quality import CANNOT_TELL, NOT_ASSESSED, FitCheck
from .telemetry_map import SIGNAL_RANGES, TelemetryMap

__all__ = ["OK", "WARN", "ERROR", "STALE", "LEVEL_NAMES", "MonitorOptions", "HealthTracker", "CornerHealth",
           "MonitorEstimate", "StrutMonitor", "strut_statuses"]

#: The signals every estimate needs (the IMU adds the orifices).
REQUIRED = tuple(f"{k}_{c}" for k in ("pressure", "stroke") for c in CORNER_KEYS)


@dataclass(frozen=True)
class MonitorOptions:
    """The monitor's settings (SI); ConfigError naming the field for a value out of range."""

    window_s: float = 10.0
    min_window_s: float = 5.0
    stale_after_s: float = 2.0
    gap_s: float = 0.5
    max_backstep_s: float = 1.0
    warn_fraction: float = 0.15
    error_fraction: float = 0.30
    orifice_warn_fraction: float = 0.20
    orifice_error_fraction: float = 0.40
    clear_margin: float = 0.05
    confirm_updates: int = 2
    roughness_window_s: float = 30.0
    #: sprung mass of the empty truck [kg]; None: the payload is the change from the configured sprung mass
    empty_sprung_mass_kg: float | None = None

    def __post_init__(self) -> None:
        def need(name: str, ok: bool, allowed: str) -> None:
            if not ok:
                raise ConfigError(name, getattr(self, name), allowed)

        for name in ("window_s", "min_window_s", "stale_after_s", "gap_s", "max_backstep_s", "roughness_window_s"):
            v = getattr(self, name)
            need(name, isinstance(v, (int, float)) and math.isfinite(v) and v > 0, "a finite time > 0 s")
        need("min_window_s", 2.0 <= self.min_window_s <= self.window_s, f"[2, window_s = {self.window_s:g}] s")
        need("roughness_window_s", self.roughness_window_s >= 5.0, ">= 5 s (the roughness estimate's shortest window)")
        for name in ("warn_fraction", "error_fraction", "orifice_warn_fraction", "orifice_error_fraction"):
            v = getattr(self, name)
            need(name, isinstance(v, (int, float)) and 0.0 < v < 1.0, "a fraction in (0, 1)")
        need("error_fraction", self.error_fraction > self.warn_fraction, f"> warn_fraction = {self.warn_fraction:g}")
        need("orifice_error_fraction", self.orifice_error_fraction > self.orifice_warn_fraction,
             f"> orifice_warn_fraction = {self.orifice_warn_fraction:g}")
        need("clear_margin", 0.0 <= self.clear_margin < self.warn_fraction, f"[0, warn_fraction = {self.warn_fraction:g})")
        need("confirm_updates", isinstance(self.confirm_updates, int) and 1 <= self.confirm_updates <= 100, "[1, 100]")
        m = self.empty_sprung_mass_kg
        need("empty_sprung_mass_kg", m is None or (math.isfinite(m) and m > 0), "a mass > 0 kg, or not given")


class HealthTracker:
    """One check of one corner: the level of a deviation (relative to nominal; negative =
    below), raised after ``confirm`` updates beyond a threshold, lowered after ``confirm``
    updates inside it by ``margin``. ``sign`` -1: only deviations below count (a leak);
    0: both ways (an orifice)."""

    def __init__(self, warn: float, error: float, margin: float, confirm: int, sign: int) -> None:
        self.warn, self.error, self.margin, self.confirm, self.sign = warn, error, margin, confirm, sign
        self.level = OK
        self._run, self._rising, self._pending = 0, True, OK

    def _raw(self, deviation: float, shift: float) -> int:
        d = -deviation if self.sign < 0 else abs(deviation)
        if d > self.error - shift:
            return ERROR
        if d > self.warn - shift:
            return WARN
        return OK

    def update(self, deviation: float) -> int:
        """The level after one more estimate's ``deviation``."""
        up, down = self._raw(deviation, 0.0), self._raw(deviation, self.margin)
        target = up if up > self.level else (down if down < self.level else self.level)
        if target == self.level:
            self._run = 0
            return self.level
        rising = target > self.level
        if self._run and self._rising == rising:
            self._run += 1
            self._pending = min(self._pending, target) if rising else max(self._pending, target)
        else:
            self._run, self._rising, self._pending = 1, rising, target
        if self._run >= self.confirm:
            self.level, self._run = self._pending, 0
        return self.level


@dataclass(frozen=True)
class CornerHealth:
    """One corner's estimate and verdict, and what they rest on.

    ``level``: the diagnostic level (OK, WARN, ERROR; WARN also when a check cannot tell or
    is not assessed: such a corner is not vouched for). ``charge_state`` / ``orifice_state``:
    "ok", "warn", "error", :data:`~hp_ident.quality.CANNOT_TELL` (its inputs are inconsistent
    or fit badly) or :data:`~hp_ident.quality.NOT_ASSESSED` (an input it needs is missing);
    ``reason`` says why for those. ``fresh``: from this update's window; otherwise it is the
    corner's last estimate and ``data_age_s`` (the age of its newest sample) grows."""

    corner: str
    level: int
    verdict: str
    static_pressure_pa: Estimate
    corner_load_n: Estimate
    charge_pv_j: Estimate
    charge_pv_nominal_j: float
    orifice_diameter_m: Estimate | None
    orifice_diameter_nominal_m: float
    charge_state: str = "ok"
    orifice_state: str = "ok"
    reason: str = ""
    fit: FitCheck | None = None
    fresh: bool = True
    data_age_s: float = 0.0

    @property
    def charge_deviation(self) -> float:
        return self.charge_pv_j.value / self.charge_pv_nominal_j - 1.0

    @property
    def orifice_deviation(self) -> float | None:
        d = self.orifice_diameter_m
        return None if d is None else d.value / self.orifice_diameter_nominal_m - 1.0

    def evidence(self) -> dict[str, str]:
        """The key-values of this corner's diagnostic status."""
        e = self.charge_pv_j
        out = {"charge_state": self.charge_state, "orifice_state": self.orifice_state,
               "charge_pv_j": f"{e.value:.6g}", "charge_pv_std_j": f"{e.std:.3g}",
               "charge_pv_nominal_j": f"{self.charge_pv_nominal_j:.6g}",
               "charge_change_percent": f"{100 * self.charge_deviation:+.2f}",
               "static_pressure_pa": f"{self.static_pressure_pa.value:.6g}",
               "static_pressure_std_pa": f"{self.static_pressure_pa.std:.3g}",
               "corner_load_n": f"{self.corner_load_n.value:.6g}", "data_age_s": f"{self.data_age_s:.2f}"}
        if self.reason:
            out["reason"] = self.reason
        if self.fit is not None:
            out |= {"samples": str(self.fit.samples), "pressure_fit_rms_pa": f"{self.fit.residual_pa:.4g}",
                    "pressure_noise_pa": f"{self.fit.noise_pa:.4g}", "pressure_fit_limit_pa": f"{self.fit.limit_pa:.4g}"}
        if self.orifice_diameter_m is not None:
            out |= {"orifice_diameter_m": f"{self.orifice_diameter_m.value:.6g}",
                    "orifice_diameter_std_m": f"{self.orifice_diameter_m.std:.3g}",
                    "orifice_change_percent": f"{100 * (self.orifice_deviation or 0.0):+.2f}"}
        return out


@dataclass(frozen=True)
class MonitorEstimate:
    """One update's result. ``corners``: per corner its newest estimate, fresh or not (see
    :class:`CornerHealth`; state "none" before its first); None before any corner had one.
    ``fresh``: every corner is fresh. ``data_age_s``: the oldest corner's data age.
    ``stale`` lists every topic silent for longer than ``stale_after_s``; ``reason`` why the
    estimate is not fresh ('' when it is)."""

    fresh: bool
    corners: tuple[CornerHealth, ...] | None
    sprung_mass_kg: Estimate | None
    payload_kg: Estimate | None
    window_start_s: float
    window_end_s: float
    data_age_s: float
    stale: tuple[str, ...]
    reason: str
    events: dict[str, int]


@dataclass
class _Buffer:
    """One signal's samples: stamps, values, receipt times; chunks joined and sorted on use."""

    chunks: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = field(default_factory=list)
    newest_s: float = -math.inf

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if not self.chunks:
            return np.zeros(0), np.zeros(0), np.zeros(0)
        if len(self.chunks) > 1:
            t, v, r = (np.concatenate(parts) for parts in zip(*self.chunks))
            if np.any(np.diff(t) < 0):
                order = np.argsort(t, kind="stable")
                t, v, r = t[order], v[order], r[order]
            self.chunks = [(t, v, r)]
        return self.chunks[0]

    def trim(self, keep_from_s: float) -> None:
        t, v, r = self.arrays()
        k = int(np.searchsorted(t, keep_from_s, side="left"))
        if k:
            self.chunks = [(t[k:], v[k:], r[k:])]


class StrutMonitor:
    """Rolling strut estimates and health of one truck (see the module docstring)."""

    def __init__(self, config: TwinConfig, telemetry: TelemetryMap | None = None,
                 options: MonitorOptions | None = None) -> None:
        self.config = config
        # topics name the signals in statuses: relative ones the caller left (the node resolves
        # them in its namespace) are named as in the root namespace
        self.telemetry = (telemetry or TelemetryMap.default()).in_namespace("/")
        self.options = options or MonitorOptions()
        o = self.options
        #: the signals the monitor reads (pressures and strokes, and the IMU's vertical force when mapped)
        self.signals = REQUIRED + (("accel_z",) if "accel_z" in self.telemetry.specs else ())
        self._buffers = {sid: _Buffer() for sid in self.signals}
        self.events: dict[str, int] = {}
        self._charge = [HealthTracker(o.warn_fraction, o.error_fraction, o.clear_margin, o.confirm_updates, -1)
                        for _ in CORNER_KEYS]
        self._orifice = [HealthTracker(o.orifice_warn_fraction, o.orifice_error_fraction, o.clear_margin,
                                       o.confirm_updates, 0) for _ in CORNER_KEYS]
        self._last_received: dict[str, float] = {}
        self.last: MonitorEstimate | None = None
        self._last_identified: TwinConfig | None = None
        self._last_corner: list[tuple[CornerHealth, float] | None] = [None] * len(CORNER_KEYS)  # (estimate, received)
        self._last_mass: tuple[Estimate, Estimate] | None = None  # (sprung mass, payload) of the last whole estimate
        self._publishers: dict[str, int] = {}
        self._last_used_received = -math.inf
        self._last_window_end = -math.inf
        self._required_topics = {self.telemetry.specs[s].topic for s in REQUIRED}

    # ---- input -------------------------------------------------------------------------
    def count(self, key: str, n: int = 1) -> None:
        """Add ``n`` to the event ``key`` (what was wrong with the input, reported with every estimate)."""
        if n:
            self.events[key] = self.events.get(key, 0) + n

    def add(self, signal: str, time_s: Any, value: Any, received_s: float) -> None:
        """Samples of one signal (stamps [s], SI values; arrays of one length) received at
        monotonic time ``received_s``. KeyError for a signal the telemetry map does not have."""
        buf = self._buffers[signal]
        spec = self.telemetry.specs[signal]
        t = np.atleast_1d(np.asarray(time_s, dtype=float))
        v = np.atleast_1d(np.asarray(value, dtype=float))
        if t.shape != v.shape:
            raise ValueError(f"{signal}: {t.size} stamps for {v.size} values")
        self._last_received[spec.topic] = max(received_s, self._last_received.get(spec.topic, -math.inf))
        lo, hi = SIGNAL_RANGES[spec.kind]
        bad_t = ~np.isfinite(t)
        bad_v = ~np.isfinite(v)
        out = ~bad_v & ((v < lo) | (v > hi))
        self.count(f"{signal}: non-finite stamp", int(np.count_nonzero(bad_t)))
        self.count(f"{signal}: non-finite value", int(np.count_nonzero(bad_v & ~bad_t)))
        self.count(f"{signal}: value outside [{lo:g}, {hi:g}]", int(np.count_nonzero(out & ~bad_t)))
        keep = ~(bad_t | bad_v | out)
        t, v = t[keep], v[keep]
        if not t.size:
            return
        back = t < buf.newest_s - self.options.max_backstep_s
        if back.any():  # a clock jump: this signal starts again from the first sample after it
            k = int(np.flatnonzero(back)[0])
            self.count(f"{signal}: clock jumped back (buffer restarted)")
            self._last_window_end = -math.inf
            buf.chunks, buf.newest_s = [], -math.inf
            t, v = t[k:], v[k:]
        buf.chunks.append((t, v, np.full(t.size, float(received_s))))
        buf.newest_s = max(buf.newest_s, float(t.max()))

    # ---- windows -----------------------------------------------------------------------
    def _segment(self, signal: str, keep_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The signal's samples after its newest gap, at most ``keep_s`` back from its newest."""
        buf = self._buffers[signal]
        t, v, r = buf.arrays()
        k = int(np.searchsorted(t, buf.newest_s - keep_s - self.options.gap_s, side="left"))
        t, v, r = t[k:], v[k:], r[k:]
        gaps = np.flatnonzero(np.diff(t) > self.options.gap_s)
        if gaps.size:
            g = int(gaps[-1]) + 1
            t, v, r = t[g:], v[g:], r[g:]
        return t, v, r

    def _window(self, window_s: float, signals: tuple[str, ...]) -> tuple[dict[str, RawSeries], float, float, float] | str:
        """RawSeries of ``signals`` over their newest common span (at most ``window_s``), its
        start and end stamps and the newest receipt time used; or why there is none."""
        segs = {s: self._segment(s, window_s) for s in signals}
        empty = [s for s, seg in segs.items() if seg[0].size < 2]
        if empty:
            return f"no samples yet of {', '.join(self.telemetry.specs[s].topic for s in empty[:3])}" + (
                f" and {len(empty) - 3} more" if len(empty) > 3 else "")
        end = min(float(seg[0][-1]) for seg in segs.values())
        start = max(max(float(seg[0][0]) for seg in segs.values()), end - window_s)
        span = end - start
        if span < self.options.min_window_s:
            return f"collecting data: {max(span, 0.0):.1f} s of the {self.options.min_window_s:g} s an estimate needs"
        raw, received = {}, -math.inf
        for s, (t, v, r) in segs.items():
            m = (t >= start - 1e-9) & (t <= end + 1e-9)
            raw[s] = RawSeries(self.telemetry.specs[s], t[m], v[m])
            if r[m].size:
                received = max(received, float(r[m].max()))
        return raw, start, end, received

    def _align(self, raw: dict[str, RawSeries]) -> AlignedLog:
        return align(raw, AlignOptions(min_duration_s=self.options.min_window_s - 0.5, gap_factor=1e9,
                                       max_backstep_s=self.options.max_backstep_s))

    def stale_topics(self, now_s: float) -> tuple[str, ...]:
        """Topics of the map whose newest sample arrived more than ``stale_after_s`` before
        monotonic time ``now_s`` (or never)."""
        topics = sorted({self.telemetry.specs[s].topic for s in self.signals})
        return tuple(t for t in topics if now_s - self._last_received.get(t, -math.inf) > self.options.stale_after_s)

    # ---- estimates ---------------------------------------------------------------------
    def note_publishers(self, topic: str, count: int) -> None:
        """How many publishers the ROS graph lists for ``topic`` now: more than one on a
        signal's topic (two sources, perhaps in different units) makes its corners "cannot tell"."""
        self._publishers[topic] = int(count)

    def _corner_topics(self, corner: str) -> tuple[str, str]:
        specs = self.telemetry.specs
        return specs[f"pressure_{corner}"].topic, specs[f"stroke_{corner}"].topic

    def update(self, now_s: float) -> MonitorEstimate:
        """Estimates and health over the newest window, at time ``now_s`` (the clock of the
        receipt times)."""
        keep = max(self.options.window_s, self.options.roughness_window_s) + 2 * self.options.gap_s
        for buf in self._buffers.values():
            buf.trim(buf.newest_s - keep)
        stale = self.stale_topics(now_s)
        live = tuple(c for c in CORNER_KEYS if not set(self._corner_topics(c)) & set(stale))
        if not live:
            never = sorted(t for t in self._required_topics if t not in self._last_received)
            return self._no_estimate(now_s, stale, f"no samples yet of {', '.join(never[:3])}"
                                     + (f" and {len(never) - 3} more" if len(never) > 3 else "") if never
                                     else "no corner has live pressure and stroke data")
        imu_topic = self.telemetry.specs["accel_z"].topic if "accel_z" in self._buffers else None
        with_imu = imu_topic is not None and imu_topic not in stale and len(live) == len(CORNER_KEYS)
        strut_signals = tuple(f"{k}_{c}" for k in ("pressure", "stroke") for c in live)
        signals = strut_signals + (("accel_z",) if with_imu else ())
        win = self._window(self.options.window_s, signals)
        if isinstance(win, str) and with_imu:  # the strut level needs no IMU
            with_imu, signals = False, strut_signals
            win = self._window(self.options.window_s, signals)
        if isinstance(win, str):
            return self._no_estimate(now_s, stale, win)
        raw, start, end, received = win
        if end <= self._last_window_end + 1e-9:
            return self._no_estimate(now_s, stale, "no new samples since the last estimate")
        try:
            al = self._align(raw)
        except (LogError, ValueError) as exc:
            self.count("window without an estimate")
            return self._no_estimate(now_s, stale, f"no estimate from the window {start:.3f}-{end:.3f} s: {exc}")
        lag = lag_samples(al.rate_hz)
        fits: dict[str, StrutFit] = {}
        doubts: dict[str, str] = {}
        for c in live:
            ok = al.valid[f"pressure_{c}"] & al.valid[f"stroke_{c}"]
            try:
                fits[c] = fit_strut(c, al.values[f"stroke_{c}"][ok], al.values[f"pressure_{c}"][ok], self.config.strut,
                                    lag=lag)
            except ValueError as exc:
                doubts[c] = f"no strut fit: {exc}"
        for c in live:
            many = [t for t in self._corner_topics(c) if self._publishers.get(t, 1) > 1]
            if many:
                doubts[c] = "; ".join(f"{self._publishers[t]} publishers on {t} (two sources of one signal)" for t in many)
        review = review_corners(al, fits, self.config, lag, doubts)
        fits, checks, doubts = review.fits, review.checks, review.doubts
        whole = len(fits) == len(CORNER_KEYS) and not doubts
        mass = cg = damping = None
        orifice_why = ""
        if whole:
            struts = [fits[c] for c in CORNER_KEYS]
            mass, cg = mass_and_cg([s.static_pressure_pa for s in struts], self.config)
            if with_imu and "accel_z" in raw:
                try:
                    damping = body_level(al, self.config, struts, mass, lag=lag)
                except ValueError as exc:
                    orifice_why = f"no heave fit: {exc}"
            elif imu_topic is None:
                orifice_why = "no IMU in the telemetry map"
            else:
                orifice_why = f"{imu_topic} silent" if imu_topic in stale else f"no IMU samples in the window ({imu_topic})"
        else:
            missing = [c for c in CORNER_KEYS if c not in live]
            unsure = [c for c in CORNER_KEYS if c in doubts]
            orifice_why = "the heave equation needs all four corners: " + "; ".join(
                part for part in (f"{', '.join(missing)} silent" if missing else "",
                                  f"{', '.join(unsure)} cannot tell" if unsure else "") if part)
        area = self.config.strut.piston_area_m2
        corners: list[CornerHealth] = []
        for i, c in enumerate(CORNER_KEYS):
            nominal = self.config.design.struts[i]
            pv_nom = nominal.charge_pressure_pa * nominal.gas_volume_m3
            if c not in live:
                corners.append(self._stale_corner(i, now_s))
                continue
            fit = fits.get(c)
            pb = fit.static_pressure_pa if fit is not None else Estimate(math.nan, math.nan)
            pv = fit.charge_pv_j if fit is not None else Estimate(math.nan, math.nan)
            d = damping.orifice_m[i] if damping is not None else None
            corner = CornerHealth(c, OK, "", pb, Estimate(pb.value * area, pb.std * area), pv, pv_nom, d,
                                  nominal.orifice_diameter_m, fit=checks.get(c), fresh=True,
                                  data_age_s=max(0.0, now_s - received))
            if c in doubts:
                corner = dataclasses.replace(corner, level=WARN, charge_state=CANNOT_TELL, orifice_state=CANNOT_TELL,
                                             reason=doubts[c], verdict=f"CANNOT TELL: {doubts[c]}")
            else:
                charge = self._charge[i].update(pv.value / pv_nom - 1.0)
                orifice = self._orifice[i].update(d.value / nominal.orifice_diameter_m - 1.0) if d is not None else None
                corner = _with_verdict(corner, charge, orifice, orifice_why)
                if c in review.notes:
                    corner = dataclasses.replace(corner, reason="; ".join(filter(None, (corner.reason, review.notes[c]))))
            self._last_corner[i] = (corner, received)
            corners.append(corner)
        if mass is not None and cg is not None:
            empty = self.options.empty_sprung_mass_kg or self.config.vehicle.sprung_mass_kg
            self._last_identified = identified_truck(self.config, mass.value, cg.value,
                                                     [fits[c].charge_pv_j.value for c in CORNER_KEYS],
                                                     None if damping is None else [e.value for e in damping.orifice_m])
            self._last_mass = (mass, Estimate(mass.value - empty, mass.std))
        self._last_used_received, self._last_window_end = received, end
        missing = [t for t in stale if t in self._required_topics]
        reasons = ([f"silent: {', '.join(missing)}"] if missing else []) + \
            [f"{c}: cannot tell" for c in CORNER_KEYS if c in doubts]
        fresh = len(live) == len(CORNER_KEYS)
        payload = self._last_mass[1] if mass is not None and self._last_mass is not None else None
        est = MonitorEstimate(fresh, tuple(corners), mass, payload, start, end, max(c.data_age_s for c in corners), stale,
                              "; ".join(reasons) if not fresh else "", dict(self.events))
        self.last = est
        return est

    def _stale_corner(self, i: int, now_s: float) -> CornerHealth:
        """Corner ``i``'s last estimate, not fresh, aged to ``now_s`` (before its first: one
        with no numbers, state "none")."""
        last = self._last_corner[i]
        if last is None:
            nominal = self.config.design.struts[i]
            none = Estimate(math.nan, math.nan)
            return CornerHealth(CORNER_KEYS[i], STALE, "no estimate yet", none, none, none,
                                nominal.charge_pressure_pa * nominal.gas_volume_m3, None, nominal.orifice_diameter_m,
                                charge_state="none", orifice_state="none", fresh=False, data_age_s=math.inf)
        corner, received = last
        return dataclasses.replace(corner, fresh=False, data_age_s=max(0.0, now_s - received))

    def _no_estimate(self, now_s: float, stale: tuple[str, ...], reason: str) -> MonitorEstimate:
        """No new estimate: every corner's last one (if any) comes back with its age, not
        fresh; a silent pressure or stroke topic comes first in the reason."""
        required_stale = [t for t in stale if t in self._required_topics]
        if required_stale:
            reason = f"silent: {', '.join(required_stale)}; {reason}"
        corners = tuple(self._stale_corner(i, now_s) for i in range(len(CORNER_KEYS)))
        last = self.last
        if all(c is None for c in self._last_corner) or last is None:
            est = MonitorEstimate(False, None, None, None, math.nan, math.nan, math.inf, stale, reason, dict(self.events))
        else:
            est = MonitorEstimate(False, corners, last.sprung_mass_kg, last.payload_kg, last.window_start_s,
                                  last.window_end_s, max(c.data_age_s for c in corners), stale, reason, dict(self.events))
        self.last = est
        return est

    @property
    def corner_names(self) -> tuple[str, ...]:
        return CORNER_KEYS

    def last_received(self, topic: str) -> float:
        """Monotonic time the newest sample of ``topic`` arrived (-inf: never)."""
        return self._last_received.get(topic, -math.inf)

    def identified_config(self) -> TwinConfig | None:
        """The truck as the last estimate identified it (None before the first)."""
        return self._last_identified

    def roughness_input(self) -> tuple[AlignedLog, TwinConfig] | str:
        """The newest ``roughness_window_s`` of strokes (aligned) and the identified truck to
        estimate the road with (:func:`hp_ident.identify.roughness_of`, seconds of CPU: the
        node runs it beside the updates), or why there are none."""
        truck = self._last_identified
        if truck is None:
            return "no strut estimate yet (the road estimate uses the identified truck)"
        win = self._window(self.options.roughness_window_s, tuple(f"stroke_{c}" for c in CORNER_KEYS))
        if isinstance(win, str):
            return win
        raw, start, end, _ = win
        try:
            return self._align(raw), truck
        except LogError as exc:
            return f"no road estimate: {exc}"

    def roughness(self, speed_m_s: float, stroke_noise_m: float = 0.0) -> RoughnessEstimate | str:
        """The road's G_q(n0) over the newest ``roughness_window_s`` of strokes, or why not."""
        got = self.roughness_input()
        if isinstance(got, str):
            return got
        try:
            return roughness_of(got[0], got[1], speed_m_s, stroke_noise_m)
        except ValueError as exc:
            return f"no road estimate: {exc}"


def strut_statuses(est: MonitorEstimate, prefix: str, hardware_id: Callable[[str], str]) -> list[Status]:
    """One status per corner, ``<prefix>/<corner>`` with ``hardware_id(corner)``: its verdict and
    evidence while fresh, STALE with its last verdict and the data's age once not."""
    out = []
    for i, c in enumerate(CORNER_KEYS):
        corner = est.corners[i] if est.corners is not None else None
        name, hw = f"{prefix}/{c}", hardware_id(c)
        if corner is None or corner.charge_state == "none":
            out.append(Status(name, STALE, f"no estimate yet: {est.reason}", hardware_id=hw))
        elif not corner.fresh:
            out.append(Status(name, STALE, f"no fresh estimate for {corner.data_age_s:.1f} s: {est.reason}",
                              {"last_verdict": corner.verdict} | corner.evidence(), hardware_id=hw))
        else:
            out.append(Status(name, corner.level, corner.verdict, corner.evidence(), hardware_id=hw))
    return out


def _with_verdict(corner: CornerHealth, charge_level: int, orifice_level: int | None, orifice_why: str) -> CornerHealth:
    """The corner's verdict from its checks' levels (``orifice_level`` None: that check was
    not assessed, ``orifice_why`` says why; the corner is then at least WARN)."""
    parts = []
    if charge_level > OK:
        parts.append(f"{LEVEL_NAMES[charge_level]}: low gas charge ({100 * corner.charge_deviation:+.0f} %)")
    if orifice_level is not None and orifice_level > OK and corner.orifice_deviation is not None:
        parts.append(f"{LEVEL_NAMES[orifice_level]}: orifice out of spec ({100 * corner.orifice_deviation:+.0f} %)")
    level = max(charge_level, OK if orifice_level is None else orifice_level)
    if orifice_level is None:
        parts.append(f"orifice {NOT_ASSESSED}: {orifice_why}")
        level = max(level, WARN)
    verdict = "; ".join(parts) if parts else "OK"
    if orifice_level is None and charge_level == OK:
        verdict = f"gas charge OK; {verdict}"
    return dataclasses.replace(corner, level=level, verdict=verdict, charge_state=LEVEL_NAMES[charge_level].lower(),
                               orifice_state=NOT_ASSESSED if orifice_level is None else LEVEL_NAMES[orifice_level].lower(),
                               reason="" if orifice_level is not None else f"orifice: {orifice_why}")
