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
(:func:`hp_ident.corners.fit_corner`, and :func:`~hp_ident.identify.body_level` when the
IMU is there): per corner the static pressure p_b and corner load, p_a V_a at the reference
temperature (20 C) and as measured, the orifice diameter D_d and the seal friction, each with
its standard error, and with the strokes' zero at the calibration ride height (the telemetry
map's ``stroke_zero``) the strut's sag; the sprung mass, the payload and the diagonal load
skew. The gas temperatures (slow topics, any rate) are not part of the window's common span:
their samples within ``temperature_hold_s`` of it are used; a corner without them is not
temperature-corrected, and says so. A topic whose
last sample arrived more than ``stale_after_s`` ago is stale: the update says so, and the
estimate it returns carries its age (``data_age_s``, from the newest sample it used), never
shown as fresh.

Health per corner (:class:`HealthTracker`), from the estimates relative to the nominal design:
low gas charge (p_a V_a at the reference temperature below nominal by ``warn_fraction`` = WARN, by ``error_fraction`` =
ERROR) and orifice out of spec (D_d off nominal by ``orifice_warn_fraction`` /
``orifice_error_fraction``). A level is raised after ``confirm_updates`` consecutive updates
beyond its threshold and lowered only after as many updates back inside it by
``clear_margin`` (a recharge clears a leak alarm; noise at the threshold does not flap). A
window whose motion does not determine the damping (the heave fit runs off to an absurd
diameter: two corners' rates moved together and only their sum is seen) keeps each corner's
last orifice assessment for ``orifice_hold_s``, saying its age; after that, or when the IMU is
missing or silent, the orifice is not assessed (WARN, with the reason).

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

from hp_sim.config import CORNER_KEYS, REFERENCE_TEMPERATURE_K, ConfigError, TwinConfig
from hp_sim.roughness import RoughnessEstimate
from hp_sim.status import ERROR, LEVEL_NAMES, OK, STALE, WARN, Status

from .align import AlignedLog, AlignOptions, align
from .corners import NOT_CORRECTED, corner_inputs, fit_corner
from .fits import Estimate, StrutFit, UndeterminedDamping
from .identify import (
    body_level,
    identified_truck,
    lag_samples,
    load_skew,
    mass_and_cg,
    place_static_loads,
    predicted_skew,
    review_corners,
    roughness_of,
)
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
    #: the temperature the charges are referred to [K]
    reference_temperature_k: float = REFERENCE_TEMPERATURE_K
    #: a gas-temperature sample counts this long beyond a window's ends [s] (the topics are slow)
    temperature_hold_s: float = 5.0
    #: a window whose motion does not determine the damping (the heave fit runs off: two corners'
    #: rates moved together) keeps each corner's last orifice assessment this long, its age said [s]
    orifice_hold_s: float = 30.0

    def __post_init__(self) -> None:
        def need(name: str, ok: bool, allowed: str) -> None:
            if not ok:
                raise ConfigError(name, getattr(self, name), allowed)

        for name in ("window_s", "min_window_s", "stale_after_s", "gap_s", "max_backstep_s", "roughness_window_s",
                     "temperature_hold_s", "orifice_hold_s"):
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
        t = self.reference_temperature_k
        need("reference_temperature_k", isinstance(t, (int, float)) and math.isfinite(t) and 213.15 <= t <= 423.15,
             "a temperature in [213.15, 423.15] K (-60 to 150 C)")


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
    corner's last estimate and ``data_age_s`` (the age of its newest sample) grows.
    ``charge_pv_ref_j``: the charge at the reference temperature (what the verdict compares;
    ``charge_pv_j`` is it as measured, at ``gas_temperature_k``, NaN when not measured: then
    both are the same and ``temperature_note`` says so); ``stroke_offset_m``: with the
    calibration zero, the static point on the strut's sensor (its sag); ``seal_friction_n``:
    from the body level."""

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
    charge_pv_ref_j: Estimate | None = None
    gas_temperature_k: float = math.nan
    temperature_note: str = ""
    stroke_offset_m: Estimate | None = None
    seal_friction_n: Estimate | None = None

    @property
    def charge_ref(self) -> Estimate:
        return self.charge_pv_ref_j if self.charge_pv_ref_j is not None else self.charge_pv_j

    @property
    def temperature_corrected(self) -> bool:
        return math.isfinite(self.gas_temperature_k)

    @property
    def charge_deviation(self) -> float:
        """The charge at the reference temperature relative to nominal, minus 1."""
        return self.charge_ref.value / self.charge_pv_nominal_j - 1.0

    @property
    def orifice_deviation(self) -> float | None:
        d = self.orifice_diameter_m
        return None if d is None else d.value / self.orifice_diameter_nominal_m - 1.0

    def evidence(self) -> dict[str, str]:
        """The key-values of this corner's diagnostic status."""
        e = self.charge_pv_j
        ref = self.charge_ref
        out = {"charge_state": self.charge_state, "orifice_state": self.orifice_state,
               "charge_pv_20c_j": f"{ref.value:.6g}", "charge_pv_20c_std_j": f"{ref.std:.3g}",
               "gas_temperature_k": f"{self.gas_temperature_k:.2f}" if self.temperature_corrected else "not measured",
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
        if self.stroke_offset_m is not None:
            out |= {"static_stroke_m": f"{self.stroke_offset_m.value:.5g}",
                    "static_stroke_std_m": f"{self.stroke_offset_m.std:.3g}"}
        if self.seal_friction_n is not None:
            out |= {"seal_friction_n": f"{self.seal_friction_n.value:.5g}",
                    "seal_friction_std_n": f"{self.seal_friction_n.std:.3g}"}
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
    #: the diagonal load skew of the static loads (None without a whole estimate), and what the
    #: identified charges make it
    load_skew: Estimate | None = None
    predicted_skew: float | None = None
    reference_temperature_k: float = REFERENCE_TEMPERATURE_K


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
        #: the signals the monitor reads (pressures and strokes, the IMU's vertical force and the
        #: gas temperatures when mapped)
        self.temperatures = tuple(f"temperature_{c}" for c in CORNER_KEYS if f"temperature_{c}" in self.telemetry.specs)
        self.signals = REQUIRED + (("accel_z",) if "accel_z" in self.telemetry.specs else ()) + self.temperatures
        self._buffers = {sid: _Buffer() for sid in self.signals}
        self.events: dict[str, int] = {}
        self._charge = [HealthTracker(o.warn_fraction, o.error_fraction, o.clear_margin, o.confirm_updates, -1)
                        for _ in CORNER_KEYS]
        self._orifice = [HealthTracker(o.orifice_warn_fraction, o.orifice_error_fraction, o.clear_margin,
                                       o.confirm_updates, 0) for _ in CORNER_KEYS]
        self._last_received: dict[str, float] = {}
        self._orifice_assessed: list[tuple[float, Estimate] | None] = [None] * len(CORNER_KEYS)  # (time, diameter)
        self.last: MonitorEstimate | None = None
        self._last_identified: TwinConfig | None = None
        self._last_corner: list[tuple[CornerHealth, float] | None] = [None] * len(CORNER_KEYS)  # (estimate, received)
        self._last_mass: tuple[Estimate, Estimate] | None = None  # (sprung mass, payload) of the last whole estimate
        self._publishers: dict[str, int] = {}
        self._last_used_received = -math.inf
        self._last_window_end = -math.inf
        self._required_topics = {self.telemetry.specs[s].topic for s in REQUIRED}
        self._optional_topics = {self.telemetry.specs[s].topic for s in self.temperatures} - self._required_topics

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
        monotonic time ``now_s`` (or never; a gas-temperature topic only once it was heard: a
        truck may have no temperature sensors)."""
        topics = sorted({self.telemetry.specs[s].topic for s in self.signals})
        return tuple(t for t in topics if now_s - self._last_received.get(t, -math.inf) > self.options.stale_after_s
                     and not (t in self._optional_topics and t not in self._last_received))

    def _temperature_series(self, start: float, end: float) -> dict[str, RawSeries]:
        """The gas-temperature samples within ``temperature_hold_s`` of the window [start, end]."""
        hold = self.options.temperature_hold_s
        out = {}
        for sid in self.temperatures:
            t, v, _ = self._buffers[sid].arrays()
            m = (t >= start - hold) & (t <= end + hold)
            if np.count_nonzero(m) >= 1:
                tt, vv = t[m], v[m]
                if tt.size == 1:  # one sample holds for the window
                    tt, vv = np.array([tt[0] - 1e-3, tt[0] + 1e-3]), np.repeat(vv, 2)
                out[sid] = RawSeries(self.telemetry.specs[sid], tt, vv)
        return out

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
        raw |= self._temperature_series(start, end)
        try:
            al = self._align(raw)
        except (LogError, ValueError) as exc:
            self.count("window without an estimate")
            return self._no_estimate(now_s, stale, f"no estimate from the window {start:.3f}-{end:.3f} s: {exc}")
        lag = lag_samples(al.rate_hz)
        o = self.options
        topics = {c: self.telemetry.specs[f"temperature_{c}"].topic for c in CORNER_KEYS
                  if f"temperature_{c}" in self.telemetry.specs}
        inputs = corner_inputs(al, self.config, self.telemetry.stroke_zero, corners=live,
                               reference_temperature_k=o.reference_temperature_k, topics=topics)
        fits: dict[str, StrutFit] = {}
        doubts: dict[str, str] = {}
        for c in live:
            try:
                fits[c] = fit_corner(al, c, self.config, inputs, lag=lag)
            except ValueError as exc:
                doubts[c] = f"no strut fit: {exc}"
        for c in live:
            many = [t for t in self._corner_topics(c) if self._publishers.get(t, 1) > 1]
            if many:
                doubts[c] = "; ".join(f"{self._publishers[t]} publishers on {t} (two sources of one signal)" for t in many)
        review = review_corners(al, fits, self.config, lag, doubts, inputs=inputs)
        fits, checks, doubts = review.fits, review.checks, review.doubts
        whole = len(fits) == len(CORNER_KEYS) and not doubts
        mass = cg = damping = None
        orifice_why = ""
        undetermined = ""  # why the heave fit ran but the window's motion did not determine the damping
        skew: Estimate | None = None
        skew_given: float | None = None
        if whole:
            struts = [fits[c] for c in CORNER_KEYS]
            mass, cg = mass_and_cg([s.static_pressure_pa for s in struts], self.config)
            if with_imu and "accel_z" in raw:
                try:
                    damping = body_level(al, self.config, struts, mass, lag=lag)
                    if inputs.zero == "calibration":  # the static loads again, with the damper and seal forces found
                        struts, inputs = place_static_loads(al, self.config, struts, inputs, damping)
                        fits = {s.corner: s for s in struts}
                        mass, cg = mass_and_cg([s.static_pressure_pa for s in struts], self.config)
                except UndeterminedDamping as exc:
                    orifice_why, undetermined = f"no heave fit: {exc}", str(exc)
                except ValueError as exc:
                    orifice_why = f"no heave fit: {exc}"
            elif imu_topic is None:
                orifice_why = "no IMU in the telemetry map"
            else:
                orifice_why = f"{imu_topic} silent" if imu_topic in stale else f"no IMU samples in the window ({imu_topic})"
            skew = load_skew(struts, self.config.strut.piston_area_m2)
            skew_given = predicted_skew([s.charge_pv_j.value for s in struts], self.config, mass, cg)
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
            none = Estimate(math.nan, math.nan)
            pb = fit.static_pressure_pa if fit is not None else none
            pv = fit.charge_pv_j if fit is not None else none
            d = damping.orifice_m[i] if damping is not None else None
            friction = damping.friction_n[i] if damping is not None and damping.friction_n is not None else None
            corner = CornerHealth(c, OK, "", pb, Estimate(pb.value * area, pb.std * area), pv, pv_nom, d,
                                  nominal.orifice_diameter_m, fit=checks.get(c), fresh=True,
                                  data_age_s=max(0.0, now_s - received),
                                  charge_pv_ref_j=fit.charge_ref if fit is not None else none,
                                  gas_temperature_k=fit.gas_temperature_k if fit is not None else math.nan,
                                  temperature_note=inputs.temperature_note(c),
                                  stroke_offset_m=fit.stroke_offset_m if fit is not None else None,
                                  seal_friction_n=friction)
            if c in doubts:
                corner = dataclasses.replace(corner, level=WARN, charge_state=CANNOT_TELL, orifice_state=CANNOT_TELL,
                                             reason=doubts[c], verdict=f"CANNOT TELL: {doubts[c]}")
            else:
                charge = self._charge[i].update(corner.charge_deviation)
                held = self._orifice_assessed[i]
                hold_note = ""
                if d is not None:
                    orifice: int | None = self._orifice[i].update(d.value / nominal.orifice_diameter_m - 1.0)
                    self._orifice_assessed[i] = (now_s, d)
                elif undetermined and held is not None and now_s - held[0] <= o.orifice_hold_s:
                    orifice = self._orifice[i].level  # the last assessment stands, with its age
                    corner = dataclasses.replace(corner, orifice_diameter_m=held[1])
                    hold_note = f"orifice as assessed {now_s - held[0]:.0f} s ago (this window's heave fit: {undetermined})"
                else:
                    orifice = None
                corner = _with_verdict(corner, charge, orifice, orifice_why, o.reference_temperature_k)
                extra = [hold_note, review.notes.get(c, ""), corner.temperature_note]
                corner = dataclasses.replace(corner, reason="; ".join(filter(None, (corner.reason, *extra))))
            self._last_corner[i] = (corner, received)
            corners.append(corner)
        if mass is not None and cg is not None:
            empty = self.options.empty_sprung_mass_kg or self.config.vehicle.sprung_mass_kg
            friction_n = None if damping is None else [min(f, 1.0e5) for f in damping.seal_friction_n]
            self._last_identified = identified_truck(self.config, mass.value, cg.value,
                                                     [fits[c].charge_ref.value for c in CORNER_KEYS],
                                                     None if damping is None else [e.value for e in damping.orifice_m],
                                                     seal_friction_n=friction_n)
            self._last_mass = (mass, Estimate(mass.value - empty, mass.std))
        self._last_used_received, self._last_window_end = received, end
        missing = [t for t in stale if t in self._required_topics]
        reasons = ([f"silent: {', '.join(missing)}"] if missing else []) + \
            [f"{c}: cannot tell" for c in CORNER_KEYS if c in doubts]
        fresh = len(live) == len(CORNER_KEYS)
        payload = self._last_mass[1] if mass is not None and self._last_mass is not None else None
        est = MonitorEstimate(fresh, tuple(corners), mass, payload, start, end, max(c.data_age_s for c in corners), stale,
                              "; ".join(reasons) if not fresh else "", dict(self.events), skew, skew_given,
                              o.reference_temperature_k)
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


def _with_verdict(corner: CornerHealth, charge_level: int, orifice_level: int | None, orifice_why: str,
                  reference_temperature_k: float = REFERENCE_TEMPERATURE_K) -> CornerHealth:
    """The corner's verdict from its checks' levels (``orifice_level`` None: that check was
    not assessed, ``orifice_why`` says why; the corner is then at least WARN). The charge is
    the one at the reference temperature; a charge that is not temperature-corrected says so."""
    parts = []
    ref = f"{reference_temperature_k - 273.15:g} C"
    if charge_level > OK:
        parts.append(f"{LEVEL_NAMES[charge_level]}: low gas charge at {ref} ({100 * corner.charge_deviation:+.0f} %)")
    if orifice_level is not None and orifice_level > OK and corner.orifice_deviation is not None:
        parts.append(f"{LEVEL_NAMES[orifice_level]}: orifice out of spec ({100 * corner.orifice_deviation:+.0f} %)")
    level = max(charge_level, OK if orifice_level is None else orifice_level)
    if orifice_level is None:
        parts.append(f"orifice {NOT_ASSESSED}: {orifice_why}")
        level = max(level, WARN)
    verdict = "; ".join(parts) if parts else "OK"
    if orifice_level is None and charge_level == OK:
        verdict = f"gas charge OK; {verdict}"
    if not corner.temperature_corrected:
        verdict = f"{verdict}; {NOT_CORRECTED}"
    return dataclasses.replace(corner, level=level, verdict=verdict, charge_state=LEVEL_NAMES[charge_level].lower(),
                               orifice_state=NOT_ASSESSED if orifice_level is None else LEVEL_NAMES[orifice_level].lower(),
                               reason="" if orifice_level is not None else f"orifice: {orifice_why}")
