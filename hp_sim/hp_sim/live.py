"""The live twin: the truck driven by a road stream, fed one sample at a time (no ROS).

A road stream is a sequence of samples ``k = 0, 1, 2, ...`` (wheel elevations, one per
integrator step of ``sample_period_s``). :class:`LiveTwin` turns each sample into what the
simulator node publishes:

* sample 0 starts a run from static equilibrium with the design in effect (a stream whose
  period or length the twin cannot run is refused, with the reason);
* each next sample k steps the integrator from k-1 to k and yields the full telemetry
  row of sample k-1 (:class:`LiveSample`; every ``decimation``-th one is to be published);
* when the stream reaches the run length, the first ``duration_s`` are scored
  (:class:`LiveScore`, warm-up left out) with the same metric code as episodes and batches,
  so a live run and an episode of the same design and road agree bit for bit (chunked
  stepping equals one long call); the twin keeps integrating while the stream goes on;
* a lost or reordered sample (k not the next one) stops the run until a new stream
  starts, and is counted.

Every event (a refused stream or sample, a stopped run) is counted and the newest one kept,
so the diagnostics report it even when a new stream replaced the status it set before the
next report.

:meth:`LiveTwin.statuses` gives the live run's diagnostics (run state, stop contact, the
struts' precharge against their static pressure, the last scored run's constraints).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .config import CORNER_KEYS, CORNERS, AnyDesign, ConfigError, RunConfig, TwinConfig, as_corner_design
from .constraints import ConstraintRow, constraint_rows
from .integrator import BatchStepper, SimulationError
from .metrics import PITCH_LIMIT_RAD, ROLL_LIMIT_RAD, RideMetrics, ride_metrics
from .model import corner_designs, static_gas_pressure_pa, topped_out
from .road import RoadProfile
from .scoring import Scorer
from .signals import ALL_CHANNELS, N_METRIC, RideSignals, group_start
from .status import ERROR, LEVEL_NAMES, OK, WARN, Status

_DEFL = group_start("deflection")
_CONTACT = group_start("contact")
_PITCH, _ROLL = ALL_CHANNELS.index("pitch_rad"), ALL_CHANNELS.index("roll_rad")


@dataclass(frozen=True)
class LiveSample:
    """Telemetry of one live sample: ``row`` (ALL_CHANNELS), its index in the stream and
    its time stamp (ns on the live clock, which never runs backwards across streams)."""

    row: np.ndarray
    sample_index: int
    stamp_ns: int
    publish: bool


@dataclass(frozen=True)
class LiveScore:
    """The scored first ``config.run.duration_s`` of a stream."""

    metrics: RideMetrics
    objective: float
    design: AnyDesign
    config: TwinConfig

    @property
    def constraints(self) -> list[ConstraintRow]:
        return constraint_rows(self.metrics, 0, self.design, self.config.vehicle, self.config.strut)


@dataclass(frozen=True)
class LiveStep:
    """What one road sample gave: a telemetry sample, a score, and/or an event (a one-line
    text with its level: a refused stream, a lost sample, a divergence)."""

    sample: LiveSample | None = None
    score: LiveScore | None = None
    event: tuple[int, str] | None = None


@dataclass
class _Run:
    config: TwinConfig
    design: AnyDesign
    stepper: BatchStepper
    road: np.ndarray  # (n + 1, 4) samples of the scored window
    metric_rows: np.ndarray  # (1, n, N_METRIC)
    clock_offset_ns: int
    expected: int = 1
    scored: bool = False


@dataclass
class LiveCounters:
    """Live statistics since the last :meth:`LiveTwin.statuses`."""

    samples: int = 0
    lost: int = 0
    errors: int = 0
    warnings: int = 0
    bump: np.ndarray = field(default_factory=lambda: np.zeros(4, dtype=int))
    rebound: np.ndarray = field(default_factory=lambda: np.zeros(4, dtype=int))


class LiveTwin:
    """The live run state machine (see the module docstring).

    ``base``: vehicle, strut, run length and warm-up of live runs (the step comes from the
    stream); ``design``: the design the next stream starts with; ``scorer`` gives the
    baseline of the objective; ``decimation``: every n-th sample is marked for publishing.
    A design may be in either form (axle or per corner).
    """

    def __init__(self, base: TwinConfig, design: AnyDesign, scorer: Scorer, decimation: int = 1) -> None:
        self.base = base
        self.design = design
        self.scorer = scorer
        self.decimation = int(decimation)
        self.status = "waiting for a road stream (sample_index 0)"
        self.level = OK  # of ``status``: ERROR from a refused or stopped stream until the next one starts
        self.counters = LiveCounters()
        self.total_lost = 0
        self.total_errors = 0
        self.total_warnings = 0
        self.last_event = ""  # "<LEVEL>: <text>" of the newest event
        self.last_score: LiveScore | None = None
        self.running_max = np.zeros(2)  # |pitch|, |roll| of the current stream
        self.stream_contact = np.zeros((2, 4), dtype=int)  # bump / rebound stop samples of the current stream
        self._run: _Run | None = None
        self._clock_offset_ns = 0
        self._pair = np.empty((2, 4))

    @property
    def running(self) -> bool:
        return self._run is not None

    @property
    def design_in_run(self) -> AnyDesign:
        """The design of the run in progress (else the one the next stream starts with)."""
        return self._run.design if self._run is not None else self.design

    @property
    def step_s(self) -> float:
        return self._run.config.run.step_s if self._run is not None else 0.0

    def feed(self, sample_index: int, sample_period_s: float, elevation_m: np.ndarray) -> LiveStep:
        """Advance by one road sample (see the module docstring)."""
        k = int(sample_index)
        z = np.asarray(elevation_m, dtype=float)
        if k == 0:
            return self._start(float(sample_period_s), z)
        run = self._run
        if run is None:
            return LiveStep()  # waiting for a stream to start
        if k != run.expected:
            self.counters.lost += 1
            self.total_lost += 1
            return self._end(ERROR, f"stopped: sample {k} arrived, expected {run.expected} (lost or reordered)")
        if not np.isfinite(z).all():
            return self._end(ERROR, f"stopped: sample {k} has a non-finite elevation {z.tolist()}")
        self._pair[0] = self._pair[1]
        self._pair[1] = z
        try:
            row = run.stepper.advance(self._pair)[0, 0]
        except SimulationError as err:
            return self._end(ERROR, f"stopped: {err}")
        sample = k - 1
        n = run.road.shape[0] - 1
        if k <= n:
            run.road[k] = z
            run.metric_rows[0, sample] = row[:N_METRIC]
        run.expected = k + 1
        self._count(row)
        stamp_ns = run.clock_offset_ns + int(round(sample * run.config.run.step_s * 1e9))
        live = LiveSample(row, sample, stamp_ns, sample % self.decimation == 0)
        return LiveStep(sample=live, score=self._score(run) if k == n else None)

    def _start(self, period_s: float, z: np.ndarray) -> LiveStep:
        event = None
        if self._run is not None and not self._run.scored:
            event = self.record_event(WARN, f"new road stream: the unfinished run stops after {self._run.expected - 1} samples")
        self._end(None, None)
        try:
            if not np.isfinite(z).all():
                raise ConfigError("elevation_m", z.tolist(), "finite elevations")
            run = RunConfig(step_s=period_s, duration_s=self.base.run.duration_s, warmup_s=self.base.run.warmup_s)
            stepper = BatchStepper(self.design, self.base.vehicle, self.base.strut, period_s, full=True)
        except ValueError as err:
            return self._end(ERROR, f"cannot run this stream: {err}")
        config = dataclasses.replace(self.base, run=run, design=as_corner_design(self.design))
        road = np.empty((run.n_steps + 1, 4))
        road[0] = z
        self._pair[1] = z
        self._run = _Run(config, self.design, stepper, road, np.empty((1, run.n_steps, N_METRIC)), self._clock_offset_ns)
        self.running_max[:] = 0.0
        self.stream_contact[:] = 0
        self.status, self.level = f"running: {run.n_steps} samples of {period_s:g} s to score", OK
        return LiveStep(event=event)

    def _end(self, level: int | None, status: str | None) -> LiveStep:
        """Close the run in progress (if any); the next stream's time continues after its
        last sample. ``status``: why it stopped (an error, reported)."""
        run, self._run = self._run, None
        if run is not None:
            self._clock_offset_ns += int(round((run.expected - 1) * run.config.run.step_s * 1e9))
        if status is None or level is None:
            return LiveStep()
        self.status, self.level = status, level
        return LiveStep(event=self.record_event(level, status))

    def record_event(self, level: int, text: str) -> tuple[int, str]:
        """Count an event (a refusal or a stop, also one the caller found, such as a
        malformed message) for the diagnostics; returns ``(level, text)``."""
        if level == ERROR:
            self.counters.errors += 1
            self.total_errors += 1
        else:
            self.counters.warnings += 1
            self.total_warnings += 1
        self.last_event = f"{LEVEL_NAMES[level]}: {text}"
        return level, text

    def _count(self, row: np.ndarray) -> None:
        c = self.counters
        c.samples += 1
        contact = row[_CONTACT : _CONTACT + 4] != 0.0
        if contact.any():
            defl = row[_DEFL : _DEFL + 4]
            bump, rebound = contact & (defl > 0.0), contact & (defl <= 0.0)
            c.bump += bump
            c.rebound += rebound
            self.stream_contact[0] += bump
            self.stream_contact[1] += rebound
        np.maximum(self.running_max, np.abs(row[_PITCH : _ROLL + 1]), out=self.running_max)

    def _score(self, run: _Run) -> LiveScore:
        c = run.config
        signals = RideSignals(np.arange(c.run.n_steps) * c.run.step_s, run.metric_rows)
        metrics = ride_metrics(signals, c.vehicle, c.strut, c.run)
        road = RoadProfile(np.arange(c.run.n_steps + 1) * c.run.step_s, run.road)
        score = LiveScore(metrics, float(self.scorer.objective(metrics, c, road)[0]), run.design, c)
        run.scored = True
        self.last_score = score
        self.status = f"scored the first {c.run.duration_s:g} s (objective {score.objective:.6f}); still integrating"
        return score

    # ------------------------------------------------------------------ diagnostics

    def statuses(self, name: str, wall_s: float) -> list[Status]:
        """The live diagnostics of the last ``wall_s`` seconds (resets the period counters);
        ``name``: the node's status path (``hp_twin/twin/simulator``), each check a part below it
        (``live_run``, ``bump_stops``, ``struts/fl`` ... ``struts/rr``, ``constraints``)."""
        c, self.counters = self.counters, LiveCounters()
        step = self.step_s
        # an event of this period raises the level even if a new stream has reset the status since
        live_level = max(self.level, ERROR if c.lost or c.errors else WARN if c.warnings else OK)
        out = [Status(f"{name}/live_run", live_level, self.status, {
            "samples_in_period": c.samples,
            "lost_or_reordered_in_period": c.lost,
            "lost_or_reordered_total": self.total_lost,
            "errors_in_period": c.errors,
            "errors_total": self.total_errors,
            "warnings_in_period": c.warnings,
            "warnings_total": self.total_warnings,
            "last_event": self.last_event,
            "real_time_factor": c.samples * step / max(wall_s, 1e-9),
            "step_s": step,
        })]
        # latched over the stream: a late subscriber still sees that the stops were hit
        contact, total = int(c.bump.sum() + c.rebound.sum()), int(self.stream_contact.sum())
        values: dict[str, Any] = {f"bump_stop_samples_{k}": int(v) for k, v in zip(CORNERS, c.bump)}
        values.update({f"rebound_stop_samples_{k}": int(v) for k, v in zip(CORNERS, c.rebound)})
        values.update({f"bump_stop_samples_stream_{k}": int(v) for k, v in zip(CORNERS, self.stream_contact[0])})
        values.update({f"rebound_stop_samples_stream_{k}": int(v) for k, v in zip(CORNERS, self.stream_contact[1])})
        message = (f"{total} corner-samples on a stop in this stream, {contact} in the last {wall_s:.2f} s" if total
                   else "no stop contact in this stream")
        out.append(Status(f"{name}/bump_stops", WARN if total else OK, message, values))
        out.extend(strut_statuses(name, self.design_in_run, self.base))
        out.append(self._constraint_status(name))
        return out

    def _constraint_status(self, name: str) -> Status:
        rows = self.last_score.constraints if self.last_score is not None else []
        broken = [r.name for r in rows if not r.satisfied]
        over = [what for what, v, limit in (("pitch", self.running_max[0], PITCH_LIMIT_RAD),
                                            ("roll", self.running_max[1], ROLL_LIMIT_RAD)) if v > limit]
        values: dict[str, Any] = {f"{r.name}_value": r.value for r in rows}
        values.update({f"{r.name}_limit": r.limit for r in rows})
        values.update({"running_max_abs_pitch_rad": float(self.running_max[0]),
                       "running_max_abs_roll_rad": float(self.running_max[1])})
        message = ("last scored run violates: " + ", ".join(broken)) if broken else (
            "last scored run meets every constraint" if rows else "no run scored yet")
        if over:
            message += "; this stream exceeds the " + " and ".join(over) + " limit"
        return Status(f"{name}/constraints", WARN if broken or over else OK, message, values)


def strut_statuses(name: str, design: AnyDesign, config: TwinConfig) -> list[Status]:
    """One status per strut, ``<name>/struts/<corner>`` with hardware_id ``strut_<corner>``: its
    precharge against its static gas pressure (ERROR when it is topped out); values
    ``charge_pressure_pa``, ``static_pressure_pa``."""
    pb = static_gas_pressure_pa(config.vehicle, config.strut)
    pa = corner_designs(design)[0, :, 0]
    top = topped_out(design, config.vehicle, config.strut)[0]
    out = []
    for c, key in enumerate(CORNER_KEYS):
        message = (f"topped out: precharge {pa[c] / 1e6:.3g} MPa >= static pressure {pb[c] / 1e6:.3g} MPa" if top[c]
                   else f"precharge {pa[c] / 1e6:.3g} MPa below the static pressure {pb[c] / 1e6:.3g} MPa")
        out.append(Status(f"{name}/struts/{key}", ERROR if top[c] else OK, message,
                          {"charge_pressure_pa": float(pa[c]), "static_pressure_pa": float(pb[c])},
                          hardware_id=f"strut_{key}"))
    return out
