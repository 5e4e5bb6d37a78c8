"""The one place where ride metrics become a fitness, for a batch of designs.

Fitness of a design = the eq. 19 objective J (0.5/0.3/0.2 against the baseline design on
the same road) when it meets every eq. 20 constraint and its run stayed where the model holds
(:attr:`hp_sim.metrics.RideMetrics.model_valid`); otherwise ``INFEASIBLE_OFFSET * (1 +
violation)``, far above any feasible J, so an infeasible design never ranks above a
feasible one and, among infeasible designs, the smaller violation ranks higher.  A design
with a topped-out strut (p_a >= p_b) is never simulated and ranks above every simulated
one (:func:`hp_sim.constraints.topped_out_fitness`).

* :func:`fitness`: metrics of simulated runs -> ranked fitness (with the guard that the
  infeasible encoding still separates them);
* :func:`assess`: a batch of designs and the metrics of its simulated rows -> an
  :class:`Assessment` (fitness of every row, objective, which rows were simulated);
* :func:`evaluate_batch`: simulate the rows that can be simulated, then :func:`assess`;
* :class:`Scorer`: the roads and baseline metrics of repeated settings (bounded caches)
  around :func:`evaluate_batch` -- what the simulator's batch service and episodes use;
* :class:`CostLimits`: the largest run and batch one request may ask for, checked before
  anything is allocated;
* :func:`divergence_reason`: what a caller is told when a design's integration diverged.

Designs come in either form, mixed or not: the axle form (SuspensionDesign, (N, 6) SI
arrays, the paper's six variables) or per corner (CornerDesign, (N, 12) SI arrays); an
axle-form design scores bit for bit like its :meth:`~hp_sim.config.SuspensionDesign.corners`.

The library problem (:class:`hp_optimizer.problem.SuspensionProblem`), the simulator node,
the optimiser node (scoring the metrics simulators return) and the log scorer all call
these; nothing else turns metrics into fitness.
"""

from __future__ import annotations

import os
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .config import ConfigError, CornerDesign, RunConfig, StrutDesign, SuspensionDesign, TwinConfig, design_bounds, field_quantity
from .constraints import INFEASIBLE_OFFSET, ranked_fitness, topped_out_fitness
from .integrator import SimulationError
from .metrics import RideMetrics, evaluate_designs, objective
from .model import design_matrix, seal_friction_of, topped_out, validate_designs
from .road import RoadProfile, iso8608_road, load_road_csv

#: Baseline design of the objective (paper Table 2 level 2: 5 MPa, 4.5 L, 5 mm).
BASELINE = SuspensionDesign()


def fitness(metrics: RideMetrics, baseline: RideMetrics) -> np.ndarray:
    """Ranked fitness of simulated runs: J when feasible, the infeasible encoding otherwise."""
    j = objective(metrics, baseline)
    feasible = np.asarray(metrics.feasible, dtype=bool) & np.asarray(metrics.model_valid, dtype=bool) & np.isfinite(j)
    if np.any(j[feasible] >= INFEASIBLE_OFFSET):
        raise ValueError(f"objective J >= {INFEASIBLE_OFFSET:g} for a feasible design: "
                         "the infeasible encoding no longer separates them")
    return ranked_fitness(j, metrics)


@dataclass(frozen=True)
class Assessment:
    """Everything known about a batch: fitness for all rows, metrics for the simulated ones."""

    fitness: np.ndarray
    simulated: np.ndarray  # bool (n,): False for topped-out designs
    metrics: RideMetrics | None  # rows of the simulated designs, in order
    objective: np.ndarray  # eq. 19 J (NaN where not simulated)

    def metrics_row(self, i: int) -> int | None:
        """Row of design ``i`` in :attr:`metrics` (None when it was not simulated)."""
        if not self.simulated[i]:
            return None
        return int(np.count_nonzero(self.simulated[:i]))


def assess(designs: Any, metrics: RideMetrics | None, baseline: RideMetrics, config: TwinConfig) -> Assessment:
    """Fitness of a batch (n designs: (n, 6) or (n, 12) SI, or design objects of either
    form) given ``metrics``, one row per design that is not topped out, in order (None
    when every design is)."""
    x = validate_designs(designs)
    top = np.asarray(topped_out(x, config.vehicle, config.strut).any(axis=1), dtype=bool)
    simulated = ~top
    n_sim = int(np.count_nonzero(simulated))
    if (metrics is None and n_sim) or (metrics is not None and len(metrics) != n_sim):
        got = 0 if metrics is None else len(metrics)
        raise ValueError(f"assess: {got} metric rows for {n_sim} simulated designs")
    fit = np.empty(x.shape[0])
    jay = np.full(x.shape[0], np.nan)
    if n_sim:
        assert metrics is not None
        fit[simulated] = fitness(metrics, baseline)
        jay[simulated] = objective(metrics, baseline)
    if top.any():
        fit[top] = topped_out_fitness(x[top], config.vehicle, config.strut)
    return Assessment(fit, simulated, metrics, jay)


def evaluate_batch(designs: Any, road: RoadProfile, config: TwinConfig, baseline: RideMetrics, *,
                   seal_friction_n: Any = None) -> Assessment:
    """Simulate every design of the batch (either form, see :func:`assess`) that is not
    topped out on ``road`` and assess them (``seal_friction_n`` (4,): the struts' seal
    friction; default: the design objects' own, frictionless for design vectors)."""
    x = validate_designs(designs)
    friction = np.asarray(seal_friction_of(designs) if seal_friction_n is None else seal_friction_n, dtype=float)
    simulated = ~topped_out(x, config.vehicle, config.strut).any(axis=1)
    metrics = None
    if simulated.any():
        try:
            metrics = evaluate_designs(x[simulated], road.elevation_m, config.vehicle, config.strut, config.run,
                                       seal_friction_n=friction if friction.ndim == 1 else friction[simulated])
        except SimulationError as err:  # rows of the simulated designs -> rows of the batch
            raise SimulationError(tuple(int(np.flatnonzero(simulated)[r]) for r in err.rows), err.samples) from None
    return assess(x, metrics, baseline, config)


def divergence_reason(err: SimulationError, designs: Any, run: RunConfig, names: list[str] | None = None) -> str:
    """One line for a caller whose run diverged: which design (``names[row]``, default
    ``designs[row]``), its values, where, and what to change (the Table 2 box, which the
    integrator is verified on, or a smaller step)."""
    x = design_matrix(designs)
    row = err.rows[0] if err.rows else 0
    name = names[row] if names else f"designs[{row}]"
    values = ", ".join(f"{n} = {v:.4g}" for n, v in zip(CornerDesign.VECTOR_NAMES, x[row]))
    box = ", ".join(f"{n} in [{lo:.4g}, {hi:.4g}] {field_quantity(StrutDesign, n).unit}"
                    for n, (lo, hi) in design_bounds(True).items())
    more = f" (and {len(err.rows) - 1} more design(s))" if len(err.rows) > 1 else ""
    return (f"{name} diverged{more}: the integration gave a non-finite state between samples {err.samples[0]} and "
            f"{err.samples[1]} of {run.n_steps} ({values}); change it towards the paper's Table 2 box ({box}), "
            f"or give a smaller step_s than {run.step_s:g} s or a smoother road")


def failure_reason(err: BaseException, designs: Any = None, run: RunConfig | None = None,
                   names: list[str] | None = None) -> str:
    """The one-line reason a request that raised ``err`` is answered with: a refusal's own
    message (ConfigError names the field, the value and the allowed range), a divergence
    with :func:`divergence_reason` (given the request's ``designs`` and ``run``), anything
    else as its type and message (its type alone when the message is empty)."""
    if isinstance(err, SimulationError) and designs is not None and run is not None:
        return divergence_reason(err, designs, run, names)
    text = str(err).strip()
    if isinstance(err, MemoryError):
        return (f"MemoryError{': ' + text if text else ''}: the request does not fit in this computer's memory "
                "(a shorter duration_s, fewer designs, or smaller max_run_samples / max_batch_samples)")
    if isinstance(err, ValueError):
        return text or type(err).__name__
    return f"{type(err).__name__}: {text}" if text else type(err).__name__


@dataclass(frozen=True)
class CostLimits:
    """The largest request a simulator serves: ``max_run_samples`` integrator steps in one
    run (its road and telemetry take about 0.2 kB per sample, so 2 000 000 is about 0.4 GB),
    ``max_batch_samples`` steps x designs in one batch (about 1 us of CPU each)."""

    max_run_samples: int = 2_000_000
    max_batch_samples: int = 200_000_000

    def check(self, run: RunConfig, n_designs: int = 1, prefix: str = "settings.") -> None:
        """ConfigError naming ``prefix`` + ``duration_s``, the value and the limit when a
        run of ``run`` (``n_designs`` designs) is larger than these limits."""
        n = run.n_steps
        if n > self.max_run_samples:
            raise ConfigError(f"{prefix}duration_s", run.duration_s,
                              f"<= {self.max_run_samples * run.step_s:g} s at step_s = {run.step_s:g} s: "
                              f"{n} samples > max_run_samples = {self.max_run_samples} (a shorter duration_s, "
                              f"a longer step_s, or a larger max_run_samples)")
        if n * n_designs > self.max_batch_samples:
            raise ConfigError(f"{prefix}duration_s", run.duration_s,
                              f"<= {self.max_batch_samples // n_designs * run.step_s:g} s for {n_designs} designs: "
                              f"{n_designs} designs x {n} samples = {n * n_designs} > max_batch_samples = "
                              f"{self.max_batch_samples} (fewer designs per request, a shorter duration_s, "
                              f"or a larger max_batch_samples)")


def baseline_metrics(road: RoadProfile, config: TwinConfig) -> RideMetrics:
    """Metrics of the baseline design (:data:`BASELINE`) on ``road``."""
    return evaluate_designs(BASELINE, road.elevation_m, config.vehicle, config.strut, config.run)


@dataclass
class Scorer:
    """Roads and baseline metrics for repeated settings (``cache_size`` of each), and the
    batch evaluation over them.  ``road_csv``: runs drive this CSV road instead of their
    ISO 8608 road.  Thread-safe (a node may score from several threads)."""

    road_csv: str | Path | None = None
    cache_size: int = 4
    _roads: dict[Any, RoadProfile] = field(default_factory=dict, init=False, repr=False)
    _baselines: dict[Any, RideMetrics] = field(default_factory=dict, init=False, repr=False)
    _lock: threading.Lock = field(default_factory=threading.Lock, init=False, repr=False)

    def _cached(self, cache: dict[Any, Any], key: Any, make: Any) -> Any:
        with self._lock:
            value = cache.get(key)
        if value is None:
            value = make()
            with self._lock:
                if len(cache) >= self.cache_size:
                    cache.pop(next(iter(cache)))
                cache[key] = value
        return value

    def road(self, config: TwinConfig) -> RoadProfile:
        """The road a run of ``config`` drives (the CSV road, else its ISO 8608 road). The
        CSV file is looked at on every call: one that disappeared is refused (ConfigError
        naming ``road_csv``), one that changed is read again."""
        csv = str(self.road_csv) if self.road_csv else ""
        key: tuple[Any, ...] = (config.road, config.vehicle, config.run, csv)
        if csv:
            try:
                stat = os.stat(csv)
            except OSError as err:
                raise ConfigError("road_csv", csv, f"an existing road CSV file ({err.strerror})") from None
            key += (stat.st_mtime_ns, stat.st_size)
            return self._cached(self._roads, key, lambda: load_road_csv(csv, config.run))
        return self._cached(self._roads, key, lambda: iso8608_road(config.road, config.vehicle, config.run))

    def baseline(self, config: TwinConfig, road: RoadProfile) -> RideMetrics:
        key = (config.vehicle, config.strut, config.run, road.elevation_m.tobytes())
        return self._cached(self._baselines, key, lambda: baseline_metrics(road, config))

    def evaluate(self, designs: Any, config: TwinConfig) -> Assessment:
        """:func:`evaluate_batch` of ``designs`` on the road of ``config``."""
        road = self.road(config)
        return evaluate_batch(designs, road, config, self.baseline(config, road))

    def objective(self, metrics: RideMetrics, config: TwinConfig, road: RoadProfile) -> np.ndarray:
        """Eq. 19 J of runs of ``config`` on ``road`` against the baseline there."""
        return objective(metrics, self.baseline(config, road))
