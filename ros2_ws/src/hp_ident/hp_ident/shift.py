"""Shift-long logs (8-12 h): read and align in chunks with bounded memory, fit on windows, and
report the drift over the shift.

:func:`iter_chunks` streams a log's mapped signals (a bag's fast sensor topics batch by batch, a
CAN log frame batch by frame batch); :func:`iter_windows` cuts them into consecutive windows of
``window_s`` (samples are assigned by stamp; a window is handed on once every signal has passed
its end by ``LATE_S``, and a sample stamped later than that into a window already handed on is
counted as late and dropped), so memory holds a window and a chunk, not the log. Each window is
aligned (:func:`hp_ident.align.align`; its issues summed over the shift) and fitted at the strut
level (:func:`hp_ident.identify.strut_level`, the strokes' zero as the map says); a window in which the truck stands (at the shovel,
at the dump) gives its static pressures alone. A window in which the load changes (a shovel
pass, the dump) is one truck before and another after: it is fitted over its longest steady
part (:func:`steady_parts`), and says so.

The drift report (:class:`ShiftReport`):

* **charge at 20 C** per corner: p_a V_a of each window taken to 20 C by the gas law at constant
  gas mass (p_a V_a is proportional to the gas temperature), with the window's gas temperatures
  when the log has them (else the gas is taken to be at 20 C, and the report says
  so); its trend over the shift (least squares over the windows, each weighted by its inverse
  variance; %/h with a 95 % interval, widened where the windows scatter more than their own
  intervals say);
* **static pressure** per corner and window, and the **sprung mass** of each window;
Windows are aligned at :data:`WINDOW_RATE_HZ` unless a rate is given.

* **haul cycles**: when the sprung mass of the windows falls into two levels more than
  ``MIN_PAYLOAD_KG`` apart (loaded and dumped), each loaded run of windows is one cycle, and its
  payload is its median sprung mass less the median of the empty windows around it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from hp_sim.config import CORNER_KEYS, TwinConfig

from .align import AlignedLog, AlignOptions, Issue, align, bus_issues
from .corners import corner_inputs
from .fits import Estimate, static_pressure
from .identify import NoMotionLog, lag_samples, mass_and_cg, strut_level
from .logs import LogError, RawSeries, _read_csv, can_decoder, resolve_topics
from .sensor_cdr import FAST_TYPES, CdrError, decode_columns
from .telemetry_map import TelemetryMap

__all__ = ["WindowEstimate", "ShiftReport", "iter_chunks", "iter_windows", "identify_shift",
           "steady_parts", "MIN_PAYLOAD_KG", "LATE_S", "WINDOW_RATE_HZ", "LOAD_STEP_FRACTION", "LOAD_MARGIN_S",
           "MIN_STEADY_S", "LOAD_CHANGED"]

#: Two load levels at least this far apart are loaded and empty [kg].
MIN_PAYLOAD_KG = 5000.0
#: The windows' time base [Hz] (unless given): the strut-level fit relates pressure to stroke,
#: which 100 Hz samples as well as 500 Hz at a fifth of the cost over a shift.
WINDOW_RATE_HZ = 100.0
#: A window is handed on once every signal is this far past its end [s].
LATE_S = 1.0
_BATCH = 100_000
#: A change of the total strut load within a window larger than this fraction of it (a shovel
#: pass, the dump) splits the window (:func:`steady_parts`).
LOAD_STEP_FRACTION = 0.05
#: The shortest span either side of a load step, and what is dropped either side of one [s]
#: (the body's ride modes are near 1-2 Hz).
LOAD_MARGIN_S = 2.0
#: The shortest steady part of a window that is fitted [s] (half the window if that is shorter).
MIN_STEADY_S = 20.0
#: How a window's note begins when the load changed within it.
LOAD_CHANGED = "the load changed within the window"

Chunk = dict[str, tuple[np.ndarray, np.ndarray]]


def iter_chunks(path: str | Path, telemetry: TelemetryMap | None = None, dbc: Sequence[str] = (),
                namespace: str | None = None, bus: list[Any] | None = None) -> Iterator[Chunk]:
    """The log's mapped signals as chunks {signal id: (stamps [s], SI values)} in log order;
    ``bus``: receives the CAN decoder's report (to be read once the chunks are consumed)."""
    from hp_bag.reader import BagError, BagReader

    from .can_logs import is_can_log
    from .logs import _frames_of

    p = Path(path)
    if is_can_log(p) or dbc or (telemetry is not None and telemetry.is_can):
        decoder = can_decoder(telemetry, dbc)
        if bus is not None:
            bus.append(decoder.report)
        for batch in _frames_of(p):
            yield decoder.decode(batch)
        return
    telemetry = telemetry or TelemetryMap.default()
    if p.suffix.lower() == ".csv":
        raw = _read_csv(p, telemetry)
        yield {sid: (r.time_s, r.value) for sid, r in raw.items()}
        return
    try:
        with BagReader(p) as bag:
            mapped, _ = resolve_topics(telemetry, sorted(bag.topics), namespace, str(bag.path))
            by_topic: dict[str, list[Any]] = {}
            for spec in mapped.specs.values():
                if spec.topic not in bag.topics and spec.optional:  # (a log without gas temperatures)
                    continue
                if spec.topic not in bag.topics:
                    raise LogError(f"{bag.path}: no topic {spec.topic!r} for signal {spec.id}")
                if spec.type_name not in FAST_TYPES:
                    raise LogError(f"{bag.path}: {spec.topic!r}: windowed reading takes the sensor types "
                                   f"({', '.join(FAST_TYPES)}), not {spec.type_name}")
                by_topic.setdefault(spec.topic, []).append(spec)
            pending: dict[str, list[bytes]] = {t: [] for t in by_topic}
            count = 0
            for topic, data in bag.raw_messages(list(by_topic)):
                pending[topic].append(data)
                count += 1
                if count >= _BATCH:
                    yield _decode(pending, by_topic, bag.path)
                    count = 0
            yield _decode(pending, by_topic, bag.path)
    except BagError as exc:
        raise LogError(str(exc)) from None


def _decode(pending: dict[str, list[bytes]], by_topic: dict[str, list[Any]], where: Path) -> Chunk:
    out: Chunk = {}
    for topic, datas in pending.items():
        if not datas:
            continue
        specs = by_topic[topic]
        try:
            cols = decode_columns(specs[0].type_name, datas)
        except CdrError as exc:
            raise LogError(f"{where}: topic {topic!r}: {exc}") from None
        t = cols["header.stamp_ns"] * 1e-9
        for s in specs:
            if s.column not in cols:
                raise LogError(f"{where}: topic {topic!r}: no {s.column} (signal {s.id})")
            out[s.id] = (t, cols[s.column] * s.factor + s.si_offset)
        datas.clear()
    return out


def iter_windows(chunks: Iterator[Chunk], window_s: float, late: dict[str, int]) -> Iterator[tuple[float, Chunk]]:
    """(window start [s], {signal id: (stamps, values)}) of consecutive windows (see the module
    docstring); ``late`` counts, per signal, samples stamped into a window already handed on."""
    buf: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
    newest: dict[str, float] = {}
    start: float | None = None

    def cut(end: float) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        out = {}
        for sid, parts in buf.items():
            t = np.concatenate([a for a, _ in parts])
            v = np.concatenate([b for _, b in parts])
            m = t < end
            out[sid] = (t[m], v[m])
            buf[sid] = [(t[~m], v[~m])]
        return out

    for chunk in chunks:
        for sid, (t, v) in chunk.items():
            if start is not None and t.size:
                old = t < start
                if old.any():
                    late[sid] = late.get(sid, 0) + int(old.sum())
                    t, v = t[~old], v[~old]
            buf.setdefault(sid, []).append((t, v))
            if t.size:
                newest[sid] = max(newest.get(sid, -math.inf), float(t.max()))
        if start is None and newest:
            start = min(float(parts[0][0].min()) for parts in buf.values() if parts and parts[0][0].size)
        while start is not None and newest and len(newest) == len(buf) and min(newest.values()) >= start + window_s + LATE_S:
            yield start, cut(start + window_s)
            start += window_s
    if start is not None:
        rest = cut(math.inf)
        if rest and min(t.size for t, _ in rest.values()) > 1:
            yield start, rest


@dataclass
class WindowEstimate:
    """One window: its span from the log's first stamp [s], per corner the static pressure,
    p_a V_a and p_a V_a at 20 C (None where the truck stood), the mean gas temperature [K]
    (None without one), the sprung mass; ``note`` why a window has no strut fit."""

    start_s: float
    end_s: float
    static_pressure_pa: list[Estimate]
    charge_pv_j: list[Estimate] | None
    charge_pv_20c_j: list[Estimate] | None
    gas_temperature_k: list[float] | None
    sprung_mass_kg: Estimate
    note: str = ""

    def as_dict(self) -> dict[str, Any]:
        def ests(es: list[Estimate] | None, unit: str) -> Any:
            return None if es is None else {c: e.as_dict(unit) for c, e in zip(CORNER_KEYS, es)}

        return {"start_s": self.start_s, "end_s": self.end_s, "static_pressure_pa": ests(self.static_pressure_pa, "Pa"),
                "charge_pv_j": ests(self.charge_pv_j, "J"), "charge_pv_20c_j": ests(self.charge_pv_20c_j, "J"),
                "gas_temperature_k": None if self.gas_temperature_k is None else dict(zip(CORNER_KEYS, self.gas_temperature_k)),
                "sprung_mass_kg": self.sprung_mass_kg.as_dict("kg"), "note": self.note}


@dataclass
class ShiftReport:
    """The windows, the drift over the shift, the haul cycles, the data-quality report."""

    log_path: str
    window_s: float
    windows: list[WindowEstimate]
    issues: list[Issue]
    timings_s: dict[str, float]
    cycles: list[dict[str, float]] = field(default_factory=list)
    charge_drift: dict[str, dict[str, float]] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    def lines(self) -> list[str]:
        out = [i.line() for i in self.issues]
        span_h = (self.windows[-1].end_s - self.windows[0].start_s) / 3600.0 if self.windows else 0.0
        out.append(f"shift: {len(self.windows)} windows of {self.window_s:g} s over {span_h:.2f} h")
        split = sum(LOAD_CHANGED in w.note for w in self.windows)
        if split:
            out.append(f"{split} windows held a load change (a shovel pass, the dump): each fitted over its longest steady part")
        for c, d in self.charge_drift.items():
            out.append(f"{c} charge at 20 C: {d['first_j']:.6g} J -> {d['last_j']:.6g} J, drift {d['percent_per_h']:+.3f} %/h "
                       f"[95 %: {d['low_percent_per_h']:+.3f}, {d['high_percent_per_h']:+.3f}]")
        for k, cyc in enumerate(self.cycles, 1):
            out.append(f"haul cycle {k}: loaded {cyc['start_s']:.0f}-{cyc['end_s']:.0f} s, payload {cyc['payload_kg']:.0f} kg "
                       f"± {1.96 * cyc['payload_std_kg']:.0f}")
        out.extend(f"note: {n}" for n in self.notes)
        return out

    def as_dict(self) -> dict[str, Any]:
        return {"log": self.log_path, "window_s": self.window_s, "windows": [w.as_dict() for w in self.windows],
                "charge_at_20c_drift": self.charge_drift, "haul_cycles": self.cycles,
                "issues": [i.__dict__ for i in self.issues], "notes": self.notes, "timings_s": self.timings_s}


def identify_shift(path: str | Path, *, telemetry: TelemetryMap | None = None, dbc: Sequence[str] = (),
                   config: TwinConfig | None = None, window_s: float = 60.0, namespace: str | None = None,
                   rate_hz: float | None = None) -> ShiftReport:
    """The windowed identification of a long log (see the module docstring)."""
    config = config or TwinConfig.default()
    t0 = time.perf_counter()
    late: dict[str, int] = {}
    bus: list[Any] = []
    windows: list[WindowEstimate] = []
    counts: dict[tuple[str, str, str], Issue] = {}
    origin: float | None = None
    opts = AlignOptions(rate_hz=rate_hz or WINDOW_RATE_HZ, min_duration_s=min(2.0, 0.5 * window_s))
    temperature = False
    from .can_logs import is_can_log

    can = is_can_log(path) or bool(dbc) or (telemetry is not None and telemetry.is_can)
    mapped = can_decoder(telemetry, dbc).telemetry if can else telemetry or TelemetryMap.default()
    spec_of = mapped.specs
    for start, sig in iter_windows(iter_chunks(path, telemetry, dbc, namespace, bus), window_s, late):
        origin = start if origin is None else origin
        raw = {sid: RawSeries(spec_of[sid], t, v) for sid, (t, v) in sig.items() if sid in spec_of and t.size > 1}
        if any(f"{k}_{c}" not in raw for k in ("pressure", "stroke") for c in CORNER_KEYS):
            continue
        try:
            al = align(raw, opts)
        except LogError as exc:
            windows.append(_empty(start - origin, window_s, f"not aligned: {exc}"))
            continue
        for i in al.issues:  # summed over the shift, first occurrence kept
            key = (i.signal, i.where, i.kind)
            if key in counts:
                old = counts[key]
                counts[key] = Issue(old.signal, old.where, old.kind, old.count + i.count, old.first_time_s, old.first_value,
                                    old.severity, old.detail)
            else:
                counts[key] = Issue(i.signal, i.where, i.kind, i.count, i.first_time_s + al.origin_s - origin,
                                    i.first_value, i.severity, i.detail)
        temps = None
        if all(f"temperature_{c}" in al.values for c in CORNER_KEYS):
            temps = [float(np.nanmean(al.values[f"temperature_{c}"])) for c in CORNER_KEYS]
            temperature = True
        windows.append(_window(al, config, start - origin, temps, mapped.stroke_zero))
    timings = {"read_align_fit": time.perf_counter() - t0}
    issues = (bus_issues(bus[0].issues(), bus[0].first_time_s) if bus else []) + list(counts.values())
    issues += [Issue(sid, sid, "late samples", n, math.nan, math.nan, detail="(stamped into a window already fitted; dropped)")
               for sid, n in late.items()]
    if bus and bus[0].errors():
        raise LogError(f"{Path(path).name}: " + bus[0].errors()[0].line(bus[0].first_time_s).removeprefix("error: "))
    if not windows:
        raise LogError(f"{path}: no window of {window_s:g} s with every pressure and stroke")
    report = ShiftReport(str(path), window_s, windows, issues, timings)
    if not temperature:
        report.notes.append("no gas temperature in the log: the charge at 20 C assumes the gas at 20 C")
    report.charge_drift = _drift(windows)
    report.cycles = _cycles(windows)
    report.timings_s["total"] = time.perf_counter() - t0
    return report


def _empty(start: float, window_s: float, note: str) -> WindowEstimate:
    nan = Estimate(math.nan, math.nan)
    return WindowEstimate(start, start + window_s, [nan] * 4, None, None, None, nan, note)


def steady_parts(al: AlignedLog) -> list[tuple[int, int]]:
    """(first, end) sample ranges of ``al`` over which the truck's load holds. The load is the
    total strut pressure; it stepped (a shovel pass, the dump) where the means before and after
    some sample, each over at least :data:`LOAD_MARGIN_S`, differ by more than
    :data:`LOAD_STEP_FRACTION` of its median (the ride's motion averages out of both). A range
    that stepped is split where they differ most, :data:`LOAD_MARGIN_S` dropped either side,
    and each side looked at again; parts shorter than :data:`MIN_STEADY_S` (or half the log,
    if that is shorter) are left out (the whole, when it holds, is kept however short)."""
    p, ok = al.stack([f"pressure_{c}" for c in CORNER_KEYS])
    if not ok.any():
        return []
    total = np.interp(np.arange(ok.size), np.flatnonzero(ok), p[ok].sum(axis=1))
    margin = max(1, int(round(LOAD_MARGIN_S * al.rate_hz)))
    min_n = max(int(round(min(MIN_STEADY_S, 0.5 * ok.size / al.rate_hz) * al.rate_hz)), 2 * margin + 1)
    out: list[tuple[int, int]] = []

    def split(lo: int, hi: int) -> None:
        if hi - lo < 2 * margin + 1 or (hi - lo < min_n and (lo, hi) != (0, total.size)):
            return
        seg = total[lo:hi]
        cum = np.cumsum(seg)
        k = np.arange(margin, seg.size - margin)
        step = np.abs(cum[k - 1] / k - (cum[-1] - cum[k - 1]) / (seg.size - k))
        best = int(np.argmax(step))
        if step[best] <= LOAD_STEP_FRACTION * abs(float(np.median(seg))):
            out.append((lo, hi))
            return
        cut = lo + int(k[best])
        split(lo, cut - margin)
        split(cut + margin, hi)

    split(0, total.size)
    return out


def _window(al: AlignedLog, config: TwinConfig, start: float, temps: list[float] | None, zero: str) -> WindowEstimate:
    parts = steady_parts(al)
    if not parts:
        return _empty(start, float(al.time_s[-1]), "the load changed throughout (no steady part long enough to fit)")
    if parts == [(0, al.time_s.size)]:
        return _fit_window(al, config, start, temps, zero)
    lo, hi = max(parts, key=lambda r: r[1] - r[0])  # a shovel pass or the dump within the window
    note = f"{LOAD_CHANGED}: fitted its steady part {al.time_s[lo]:.1f}-{al.time_s[hi - 1]:.1f} s"
    w = _fit_window(al.part(lo, hi), config, start + float(al.time_s[lo]), temps, zero)
    return replace(w, note=f"{w.note}; {note}" if w.note else note)


def _fit_window(al: AlignedLog, config: TwinConfig, start: float, temps: list[float] | None, zero: str) -> WindowEstimate:
    end = start + float(al.time_s[-1])
    lag = lag_samples(al.rate_hz)
    try:
        struts, mass, _ = strut_level(al, config, corner_inputs(al, config, zero), lag=lag)
    except NoMotionLog as exc:
        pressures = [static_pressure(al.values[f"pressure_{c}"][al.valid[f"pressure_{c}"]], lag) for c in CORNER_KEYS]
        return WindowEstimate(start, end, pressures, None, None, temps, mass_and_cg(pressures, config)[0],
                              f"standing: {str(exc).split(':')[0]}")
    except LogError as exc:
        return _empty(start, end - start, str(exc))
    pv = [s.charge_pv_j for s in struts]
    pv20 = [s.charge_ref for s in struts]  # at 20 C where the window has the gas temperatures
    return WindowEstimate(start, end, [s.static_pressure_pa for s in struts], pv, pv20, temps, mass)


def _drift(windows: list[WindowEstimate]) -> dict[str, dict[str, float]]:
    """Per corner, the straight line through the windows' charges at 20 C, each weighted by its
    inverse variance; its interval widened by the scatter about the line where that exceeds
    what the windows' own intervals say (the Birge ratio)."""
    out: dict[str, dict[str, float]] = {}
    fitted = [w for w in windows if w.charge_pv_20c_j is not None]
    t_h = np.array([0.5 * (w.start_s + w.end_s) for w in fitted]) / 3600.0
    for i, c in enumerate(CORNER_KEYS):
        est = [w.charge_pv_20c_j[i] for w in fitted if w.charge_pv_20c_j is not None]
        y = np.array([e.value for e in est])
        sd = np.array([e.std for e in est])
        use = np.isfinite(y) & np.isfinite(sd) & (sd > 0)
        if use.sum() < 3:
            continue
        t, y, w = t_h[use], y[use], 1.0 / sd[use] ** 2
        tc = t - float(np.sum(w * t) / np.sum(w))
        level = float(np.sum(w * y) / np.sum(w))
        sxx = float(np.sum(w * tc**2))
        slope = float(np.sum(w * tc * y) / sxx)
        resid = y - level - slope * tc
        birge = max(1.0, float(np.sum(w * resid**2)) / (len(y) - 2))
        se = math.sqrt(birge / sxx)
        out[c] = {"first_j": float(y[0]), "last_j": float(y[-1]), "mean_j": level,
                  "percent_per_h": 100 * slope / level, "low_percent_per_h": 100 * (slope - 1.96 * se) / level,
                  "high_percent_per_h": 100 * (slope + 1.96 * se) / level, "windows": float(len(y)),
                  "scatter_ratio": math.sqrt(birge)}
    return out


def _cycles(windows: list[WindowEstimate]) -> list[dict[str, float]]:
    masses = np.array([w.sprung_mass_kg.value for w in windows])
    ok = np.isfinite(masses)
    if ok.sum() < 3 or float(np.nanmax(masses) - np.nanmin(masses)) < MIN_PAYLOAD_KG:
        return []
    threshold = 0.5 * (float(np.nanmax(masses)) + float(np.nanmin(masses)))
    loaded = ok & (masses > threshold)
    empty = ok & ~loaded
    out = []
    k = 0
    n = len(windows)
    while k < n:
        if not loaded[k]:
            k += 1
            continue
        j = k
        while j < n and loaded[j]:
            j += 1
        around = [m for m in range(max(0, k - 3), min(n, j + 3)) if empty[m]]
        if around:
            full = masses[k:j]
            base = masses[around]
            std = float(np.std(full) / math.sqrt(len(full)) + np.std(base) / math.sqrt(len(base))) if len(full) > 1 else math.nan
            out.append({"start_s": windows[k].start_s, "end_s": windows[j - 1].end_s,
                        "loaded_sprung_mass_kg": float(np.median(full)), "empty_sprung_mass_kg": float(np.median(base)),
                        "payload_kg": float(np.median(full) - np.median(base)), "payload_std_kg": std})
        k = j
    return out
