"""One complete run (an episode) as a generator of chunks, so a caller can report progress,
publish telemetry and honour a cancel between chunks (no ROS).

    episode = Episode(design, config, road, chunk_steps=500, full=True)
    for chunk in episode:          # EpisodeChunk: samples start .. start + m - 1
        publish(chunk.rows)        # (m, channels) telemetry of those samples
    metrics = episode.metrics()    # after the last chunk; same as one long simulate() call

Stepping in chunks is bit-identical to one call (see :class:`hp_sim.integrator.BatchStepper`).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from .config import AnyDesign, TwinConfig
from .integrator import BatchStepper
from .metrics import RideMetrics, ride_metrics
from .road import RoadProfile
from .signals import N_METRIC, RideSignals


@dataclass(frozen=True)
class EpisodeChunk:
    """Samples ``start .. start + len(rows) - 1`` of the run (``rows``: (m, channels))."""

    start: int
    rows: np.ndarray
    n_steps: int

    @property
    def done(self) -> int:
        """Samples done after this chunk."""
        return self.start + self.rows.shape[0]


class Episode:
    """A run of ``design`` (either form: axle or per corner) with ``config`` on ``road``
    (n_steps + 1 samples), in chunks of ``chunk_steps`` samples; ``full``: chunks carry
    every telemetry channel (else the metric channels only)."""

    def __init__(self, design: AnyDesign, config: TwinConfig, road: RoadProfile, chunk_steps: int,
                 full: bool = False) -> None:
        n = config.run.n_steps
        if road.elevation_m.shape != (n + 1, 4):
            raise ValueError(f"road shape {road.elevation_m.shape}: expected ({n + 1}, 4) for the run")
        if chunk_steps < 1:
            raise ValueError(f"chunk_steps = {chunk_steps}: expected >= 1")
        self.design, self.config, self.road = design, config, road
        self.chunk_steps = int(chunk_steps)
        self._stepper = BatchStepper(design, config.vehicle, config.strut, config.run.step_s, full=full)
        self._rows = np.empty((1, n, N_METRIC))
        self._done = 0

    @property
    def n_steps(self) -> int:
        return self.config.run.n_steps

    @property
    def done(self) -> int:
        return self._done

    def __iter__(self) -> Iterator[EpisodeChunk]:
        n = self.n_steps
        z = self.road.elevation_m
        while self._done < n:
            start = self._done
            m = min(self.chunk_steps, n - start)
            out = self._stepper.advance(z[start : start + m + 1])
            self._rows[0, start : start + m] = out[0, :, :N_METRIC]
            self._done = start + m
            yield EpisodeChunk(start, out[0], n)

    def metrics(self) -> RideMetrics:
        """Metrics of the complete run (ValueError before the last chunk)."""
        if self._done < self.n_steps:
            raise ValueError(f"episode incomplete: {self._done} of {self.n_steps} samples")
        run = self.config.run
        return ride_metrics(RideSignals(np.arange(run.n_steps) * run.step_s, self._rows),
                            self.config.vehicle, self.config.strut, run)
