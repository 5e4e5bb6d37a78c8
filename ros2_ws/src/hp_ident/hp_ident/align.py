"""Signals at their own rates and with jitter onto one time base, with a data-quality report.

Per signal, in this order: non-finite values and values outside the plausible range of their
kind are dropped; stamps out of order are sorted; repeated stamps keep their first sample;
intervals longer than ``gap_factor`` times the signal's median period are gaps, shorter ones
above 1.5 periods dropped samples. Each of those
is an :class:`Issue` with a count; while the share of samples lost stays at most
``max_bad_fraction`` it is a warning, beyond that (or when a stamp jumps back by more than
``max_backstep_s``) a :class:`~hp_ident.logs.LogError` names the topic, the time and the value.

The time base: uniform at ``rate_hz`` (default: the median rate of the stroke signals), time 0
= the earliest stamp of any ride signal (the log's origin, to which a road CSV's ``time_s``
refers). Each signal is interpolated linearly onto it; a sample is valid for a signal only inside
that signal's span and outside its gaps (nothing is interpolated across a gap). A signal with
fewer than two samples, or a ride signal sampled more slowly than ``min_rate_hz``, is a LogError.

Slow signals (:data:`SLOW_KINDS`: the gas temperatures, which change over minutes and come at
any rate) are cleaned and counted alike but do not set the time base, the origin or the span:
each of their samples holds for ``gap_factor`` of their own periods either side (a 1 Hz
temperature is valid up to 2.5 s beyond its newest sample).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .can_decode import BusIssue
from .logs import MIN_RATE_HZ, LogError, RawSeries, slow_log_error
from .telemetry_map import SIGNAL_RANGES

__all__ = ["AlignOptions", "Issue", "AlignedLog", "align", "bus_issues", "SLOW_KINDS"]

#: Signal kinds that change slowly and may come at any rate (see the module docstring).
SLOW_KINDS = ("temperature",)


@dataclass(frozen=True)
class AlignOptions:
    rate_hz: float | None = None
    gap_factor: float = 2.5
    max_bad_fraction: float = 0.05
    max_backstep_s: float = 1.0
    min_duration_s: float = 2.0
    #: a signal sampled less often (median period) is refused
    min_rate_hz: float = MIN_RATE_HZ


@dataclass(frozen=True)
class Issue:
    """Something wrong with one signal: ``kind`` nan / out_of_range / out_of_order / duplicate /
    dropped (one or two samples missing: interpolated) / gap (longer: not interpolated)."""

    signal: str
    where: str
    kind: str
    count: int
    first_time_s: float
    first_value: float
    severity: str = "warning"
    detail: str = ""

    def line(self) -> str:
        if self.first_time_s != self.first_time_s:  # (NaN) no single first occurrence
            return f"{self.severity}: {self.where} [{self.signal}]: {self.count} {self.kind}{' ' + self.detail if self.detail else ''}"
        what = (f"interval {self.first_value:.4f} s" if self.kind in ("gap", "dropped") else f"value {self.first_value:.6g}")
        return (f"{self.severity}: {self.where} [{self.signal}]: {self.count} {self.kind} "
                f"(first at t = {self.first_time_s:.4f} s, {what}){' ' + self.detail if self.detail else ''}")


def bus_issues(issues: list[BusIssue], origin_s: float) -> list[Issue]:
    """What a CAN bus had wrong (:class:`hp_ident.can_decode.BusReport`) as issues of the report,
    times from the log's origin ``origin_s``."""
    out = []
    for b in issues:
        kind = f"{b.kind} in {b.of} {b.unit}" if b.unit else b.kind
        out.append(Issue("can", b.where, kind, b.count, b.first_time_s - origin_s, b.first_value, b.severity, b.detail))
    return out


@dataclass
class AlignedLog:
    """Signals on one time base: ``time_s`` (n,) from the log's origin, ``values[id]`` (n,),
    ``valid[id]`` (n,) bool; ``origin_s`` the origin's stamp; ``issues`` the report."""

    time_s: np.ndarray
    origin_s: float
    values: dict[str, np.ndarray]
    valid: dict[str, np.ndarray]
    issues: list[Issue] = field(default_factory=list)
    rates_hz: dict[str, float] = field(default_factory=dict)
    #: what was computed from the signals, by a key of its own (the signals do not change)
    derived: dict[Any, Any] = field(default_factory=dict, repr=False, compare=False)

    @property
    def rate_hz(self) -> float:
        return 1.0 / float(self.time_s[1] - self.time_s[0])

    def part(self, lo: int, hi: int) -> AlignedLog:
        """Samples ``lo:hi`` as a log of their own: its time from their first sample, the origin
        moved with it (the issues not repeated)."""
        t0 = float(self.time_s[lo])
        return AlignedLog(self.time_s[lo:hi] - t0, self.origin_s + t0, {k: v[lo:hi] for k, v in self.values.items()},
                          {k: v[lo:hi] for k, v in self.valid.items()}, [], dict(self.rates_hz))

    def stack(self, ids: list[str]) -> tuple[np.ndarray, np.ndarray]:
        """(n, k) values and (n,) mask valid for all of ``ids``."""
        v = np.stack([self.values[i] for i in ids], axis=1)
        ok = np.logical_and.reduce([self.valid[i] for i in ids])
        return v, ok


def _relative(origin: float, t: float) -> float:
    return float(t - origin)


def _clean(series: RawSeries, origin: float, opts: AlignOptions, issues: list[Issue]) -> tuple[np.ndarray, np.ndarray, float]:
    """(times, values, median period) of one signal after dropping and sorting, issues appended."""
    s = series
    t, v = np.asarray(s.time_s, float), np.asarray(s.value, float)
    n0 = t.size

    def note(kind: str, mask: np.ndarray, detail: str = "") -> None:
        k = int(np.count_nonzero(mask))
        if not k:
            return
        i = int(np.flatnonzero(mask)[0])
        issue = Issue(s.spec.id, s.where, kind, k, _relative(origin, t[i]), float(v[i]), detail=detail)
        if k > opts.max_bad_fraction * n0:
            raise LogError(f"{s.where}: {k} of {n0} samples of {s.spec.id} are {kind.replace('_', ' ')} "
                           f"(first at t = {issue.first_time_s:.4f} s, value {issue.first_value:.6g}{detail}); "
                           f"at most {opts.max_bad_fraction:.0%} can be skipped")
        issues.append(issue)

    bad_t = ~np.isfinite(t)
    if bad_t.any():
        i = int(np.flatnonzero(bad_t)[0])
        raise LogError(f"{s.where}: stamp of sample {i} of {s.spec.id} is {t[i]}")
    nan = ~np.isfinite(v)
    note("nan", nan)
    lo, hi = SIGNAL_RANGES[s.spec.kind]
    out = np.isfinite(v) & ((v < lo) | (v > hi))
    note("out_of_range", out, f"; plausible {s.spec.kind} range [{lo:g}, {hi:g}] SI")
    keep = ~(nan | out)
    t, v = t[keep], v[keep]
    back = np.diff(t) < 0
    if back.any():
        jump = float(np.max(-np.diff(t)))
        if jump > opts.max_backstep_s:
            i = int(np.argmax(-np.diff(t))) + 1
            raise LogError(f"{s.where}: stamp of {s.spec.id} jumps back by {jump:.3f} s at t = {_relative(origin, t[i]):.4f} s "
                           f"(after {_relative(origin, t[i - 1]):.4f} s): a clock reset, not jitter; split the log")
        mask = np.zeros(t.size, bool)
        mask[1:] = back
        note("out_of_order", mask, " (sorted)")
        order = np.argsort(t, kind="stable")
        t, v = t[order], v[order]
    dup = np.zeros(t.size, bool)
    dup[1:] = np.diff(t) == 0
    note("duplicate", dup, " (first kept)")
    t, v = t[~dup], v[~dup]
    dt = np.diff(t)
    period = float(np.median(dt))
    if not period > 0:
        raise LogError(f"{s.where}: {s.spec.id} has no increasing stamps")
    return t, v, period


def align(raw: dict[str, RawSeries], opts: AlignOptions | None = None) -> AlignedLog:
    """All of ``raw`` on one time base (see the module docstring)."""
    opts = opts or AlignOptions()
    for r in raw.values():
        if np.asarray(r.time_s).size < 2:
            raise LogError(f"{r.where}: {np.asarray(r.time_s).size} samples of {r.spec.id} (need a recorded signal)")
    ride = [sid for sid, r in raw.items() if r.spec.kind not in SLOW_KINDS]
    origin = min(float(np.nanmin(raw[sid].time_s)) for sid in ride or list(raw))
    issues: list[Issue] = []
    cleaned = {sid: _clean(r, origin, opts, issues) for sid, r in raw.items()}
    for sid in ride:
        if cleaned[sid][2] * opts.min_rate_hz > 1.0:
            raise slow_log_error(raw[sid].where, cleaned[sid][2])
    rates = {sid: 1.0 / c[2] for sid, c in cleaned.items()}
    rate = opts.rate_hz or float(np.median([rates[s] for s in ride if s.startswith("stroke")] or [rates[s] for s in ride]))
    end = min(cleaned[s][0][-1] for s in ride)
    start = max(cleaned[s][0][0] for s in ride)
    if end - start < opts.min_duration_s:
        raise LogError(f"the signals overlap for {max(end - start, 0.0):.3f} s only (from t = {start - origin:.3f} s "
                       f"to {end - origin:.3f} s); at least {opts.min_duration_s:g} s needed")
    n = int(np.floor((max(cleaned[s][0][-1] for s in ride) - origin) * rate + 1e-6)) + 1
    grid_rel = np.arange(n) / rate
    grid = origin + grid_rel
    values, valid = {}, {}
    for sid, (t, v, period) in cleaned.items():
        values[sid] = np.interp(grid, t, v)
        hold = opts.gap_factor * period if sid not in ride else 0.0  # a slow signal's sample holds about it
        ok = (grid >= t[0] - hold - 1e-9) & (grid <= t[-1] + hold + 1e-9)
        dt = np.diff(t)
        short = np.flatnonzero((dt > 1.5 * period) & (dt <= opts.gap_factor * period))
        if short.size:  # a sample or two missing: interpolated over, but counted
            missing = int(np.sum(np.round(dt[short] / period) - 1))
            k0 = int(short[0])
            issues.append(Issue(sid, raw[sid].where, "dropped", missing, float(t[k0] - origin), float(dt[k0]),
                                detail="(missing samples between neighbours; interpolated)"))
        gaps = np.flatnonzero(dt > opts.gap_factor * period)
        if gaps.size:
            lost = float(np.sum(np.diff(t)[gaps] - period))
            g0 = int(gaps[0])
            issues.append(Issue(sid, raw[sid].where, "gap", int(gaps.size), float(t[g0] - origin), float(t[g0 + 1] - t[g0]),
                                detail=f"(longest {np.max(np.diff(t)[gaps]):.4f} s, {lost:.3f} s in all; not interpolated)"))
            if lost > opts.max_bad_fraction * (t[-1] - t[0]):
                raise LogError(f"{raw[sid].where}: {sid} has {gaps.size} gaps, {lost:.3f} s of {t[-1] - t[0]:.3f} s "
                               f"(first at t = {t[g0] - origin:.4f} s, {t[g0 + 1] - t[g0]:.4f} s long); at most "
                               f"{opts.max_bad_fraction:.0%} can be skipped")
            lo = np.searchsorted(grid, t[gaps], side="right")
            hi = np.searchsorted(grid, t[gaps + 1], side="left")
            for a, b in zip(lo, hi):
                ok[a:b] = False
        values[sid][~ok] = np.nan
        valid[sid] = ok
    return AlignedLog(grid_rel, origin, values, valid, issues, rates)
