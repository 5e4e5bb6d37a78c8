"""Haul-road roughness: from a truck's response, the ISO 8608 G_q(n0) that makes the twin's
strut strokes as large as the measured ones (:class:`RoughnessEstimator`); from a measured
road profile, its displacement spectrum (:class:`ProfileRoughness`).

The twin's road is a random process whose elevation scales with sqrt(G_q) (see
:mod:`hp_sim.road`), and the strut stroke responds to it through the truck's own dynamics.
The estimate inverts that path with the twin itself, not with a linearisation:

1. measure the mean-square stroke per corner over the window in the band ``band_hz``
   (default 2-25 Hz: above the body modes, whose response to a smooth road is lightly and
   nonlinearly damped and varies by +-15 % between road realisations of a minute, against
   +-3 % for the wheel-hop band; the mean is removed, as a load change shifts it);
2. simulate the truck (its identified vehicle, struts and load) at the same speed over
   ``realisations`` independent roads at a trial roughness G, and take the same statistic;
3. G <- G * (measured / simulated)^(1/s), s = 1 at first (exact for a linear truck, whose
   mean-square response is proportional to G), then the secant slope of log(response) over
   log(G) from the last two trials, until G changes by less than ``tolerance``: the strut's
   nonlinear spring and damper make the response grow slower than G.

The 90 % interval combines the scatter of the statistic between road realisations of the
window's length (the measured window is one more realisation) with the simulations' own.
Known sensor noise on the stroke (``stroke_noise_m``, its standard deviation) is taken off
the measured mean square. Inputs are SI; a bad input raises ValueError naming it.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from .config import ISO8608_GQ_M3, ROAD_CLASSES, RoadConfig, RunConfig, TwinConfig
from .integrator import simulate
from .road import road_at_roughness

#: ISO 8608 class limits: a class spans a factor 4 of G_q(n0) around its geometric mean.
CLASS_LOWER_LIMITS_M3 = {c: g / 2.0 for c, g in ISO8608_GQ_M3.items()}
#: z of a two-sided 90 % interval.
Z90 = 1.6448536269514722
#: The shortest window the estimate accepts [s] (a few body periods and many wheel-hop periods).
MIN_WINDOW_S = 5.0


def iso8608_class(roughness_m3: float) -> str:
    """The ISO 8608 class whose band holds G_q(n0) (A below 32e-6 m^3, H above 131 072e-6)."""
    if not math.isfinite(roughness_m3) or roughness_m3 <= 0.0:
        raise ValueError(f"roughness_m3 = {roughness_m3!r}: expected a finite value > 0")
    found = ROAD_CLASSES[0]
    for c in ROAD_CLASSES:
        if roughness_m3 >= CLASS_LOWER_LIMITS_M3[c]:
            found = c
    return found


@dataclass(frozen=True)
class RoughnessEstimate:
    """G_q(n0) [m^3] with its 90 % interval, the ISO class (and the classes the interval
    spans), the measured and modelled RMS stroke in the band per corner [m], the iterations used."""

    roughness_m3: float
    interval_m3: tuple[float, float]
    road_class: str
    class_range: tuple[str, str]
    measured_rms_m: tuple[float, ...]
    modelled_rms_m: tuple[float, ...]
    iterations: int
    window_s: float

    def to_dict(self) -> dict[str, object]:
        return dataclasses.asdict(self)


def band_mean_square(stroke_m: np.ndarray, sample_period_s: float, band_hz: tuple[float, float]) -> np.ndarray:
    """Per-corner mean square of the stroke's content in ``band_hz`` (a periodogram sum)."""
    n = stroke_m.shape[0]
    spectrum = np.fft.rfft(stroke_m - stroke_m.mean(axis=0), axis=0)
    f = np.fft.rfftfreq(n, sample_period_s)
    inside = (f >= band_hz[0]) & (f <= band_hz[1])
    return 2.0 * np.sum(np.abs(spectrum[inside]) ** 2, axis=0) / n**2


class RoughnessEstimator:
    """Estimates G_q(n0) from measured strut strokes with the twin ``config`` (its vehicle,
    struts, design and integrator step; its road section is not used)."""

    def __init__(self, config: TwinConfig, *, realisations: int = 4, seed: int = 0, tolerance: float = 0.02,
                 max_iterations: int = 6, max_simulated_s: float = 60.0,
                 band_hz: tuple[float, float] = (2.0, 25.0)) -> None:
        if realisations < 2:
            raise ValueError(f"realisations = {realisations}: expected >= 2 (the interval needs a scatter)")
        if not 0.0 < tolerance < 1.0:
            raise ValueError(f"tolerance = {tolerance!r}: expected a value in (0, 1)")
        self.config = config
        self.realisations = realisations
        self.seed = seed
        self.tolerance = tolerance
        self.max_iterations = max_iterations
        self.max_simulated_s = max_simulated_s
        if not 0.0 < band_hz[0] < band_hz[1] < 0.5 / config.run.step_s:
            raise ValueError(f"band_hz = {band_hz!r}: expected 0 < low < high < {0.5 / config.run.step_s:g} Hz")
        self.band_hz = band_hz

    def model_mean_square(self, roughness_m3: float, speed_m_s: float, duration_s: float) -> np.ndarray:
        """(realisations, 4) mean-square stroke of the twin at G_q(n0) = ``roughness_m3``."""
        cfg = self.config
        run = RunConfig(step_s=cfg.run.step_s, duration_s=duration_s, warmup_s=0.0)
        warmup = int(round(min(2.0, duration_s / 4.0) / run.step_s))  # settle from the static state
        out = np.empty((self.realisations, 4))
        for r in range(self.realisations):
            road = RoadConfig(road_class="C", speed_m_s=speed_m_s, road_seed=self.seed + 7919 * (r + 1),
                              correlated_tracks=cfg.road.correlated_tracks)
            profile = road_at_roughness(road, cfg.vehicle, run, roughness_m3)
            signals = simulate([cfg.design], profile.elevation_m, cfg.vehicle, cfg.strut, run)
            out[r] = band_mean_square(signals.group("deflection")[0, warmup:], run.step_s, self.band_hz)
        return out

    def estimate(self, stroke_m: np.ndarray, sample_period_s: float, speed_m_s: float,
                 stroke_noise_m: float = 0.0) -> RoughnessEstimate:
        """The estimate from ``stroke_m`` (n, 4) FL FR RL RR compression [m], sampled every
        ``sample_period_s``, driven at ``speed_m_s``."""
        stroke = np.asarray(stroke_m, dtype=float)
        if stroke.ndim != 2 or stroke.shape[1] != 4:
            raise ValueError(f"stroke_m shape {stroke.shape}: expected (n, 4), corners FL FR RL RR")
        if not math.isfinite(sample_period_s) or sample_period_s <= 0.0:
            raise ValueError(f"sample_period_s = {sample_period_s!r}: expected a finite value > 0")
        speed_lo, speed_hi = 0.5, 100.0
        if not math.isfinite(speed_m_s) or not speed_lo <= speed_m_s <= speed_hi:
            raise ValueError(f"speed_m_s = {speed_m_s!r}: expected [{speed_lo:g}, {speed_hi:g}] m/s "
                             "(the road's spatial frequencies need the speed; below walking pace they are not seen)")
        if not np.isfinite(stroke).all():
            bad = int(np.argwhere(~np.isfinite(stroke))[0, 0])
            raise ValueError(f"stroke_m[{bad}] is not finite: drop or fill the gap before estimating")
        window_s = stroke.shape[0] * sample_period_s
        if window_s < MIN_WINDOW_S:
            raise ValueError(f"window = {window_s:g} s: expected >= {MIN_WINDOW_S:g} s of stroke")
        if not math.isfinite(stroke_noise_m) or stroke_noise_m < 0.0:
            raise ValueError(f"stroke_noise_m = {stroke_noise_m!r}: expected a finite value >= 0")
        if self.band_hz[1] >= 0.5 / sample_period_s:
            raise ValueError(f"sample_period_s = {sample_period_s:g}: its Nyquist frequency must be above the band's "
                             f"{self.band_hz[1]:g} Hz")
        # white sensor noise of std sigma puts sigma^2 * (band width / Nyquist) into the band
        noise = stroke_noise_m**2 * (self.band_hz[1] - self.band_hz[0]) * 2.0 * sample_period_s
        measured = band_mean_square(stroke, sample_period_s, self.band_hz) - noise
        if not (measured > 0.0).all():
            raise ValueError(f"measured stroke mean square {measured.tolist()} m^2 is not above the sensor noise "
                             f"({stroke_noise_m:g} m): the truck is standing still or the noise is overstated")
        step = self.config.run.step_s
        duration = math.floor(min(window_s, self.max_simulated_s) / step + 1e-9) * step  # whole steps
        g, slope, last, iterations = ISO8608_GQ_M3["C"], 1.0, None, 0
        while iterations < self.max_iterations:
            iterations += 1
            model = self.model_mean_square(g, speed_m_s, duration)
            total = float(model.mean(axis=0).sum())
            if last is not None and abs(math.log(g / last[0])) > 1e-6:  # secant on log(response) vs log(G)
                slope = min(1.5, max(0.3, math.log(total / last[1]) / math.log(g / last[0])))
            new = g * (float(measured.sum()) / total) ** (1.0 / slope)
            converged = abs(new / g - 1.0) < self.tolerance
            last, g = (g, total), new
            if converged:
                break
        # log-scatter of one window's statistic between road realisations (scaled to the
        # measured window's length) plus that of the simulations' mean
        scatter = float(np.var(np.log(model.sum(axis=1)), ddof=1))
        half = Z90 * math.sqrt(scatter * duration / window_s + scatter / self.realisations)
        lo, hi = g * math.exp(-half), g * math.exp(half)
        return RoughnessEstimate(
            roughness_m3=g, interval_m3=(lo, hi), road_class=iso8608_class(g),
            class_range=(iso8608_class(lo), iso8608_class(hi)),
            measured_rms_m=tuple(float(v) for v in np.sqrt(measured)),
            modelled_rms_m=tuple(float(v) for v in np.sqrt(model.mean(axis=0))),
            iterations=iterations, window_s=window_s)


@dataclass
class ProfileRoughness:
    """G_q(n0) of a road measured directly (a profiled track, or the road a twin is driven
    on), from elevation samples at a fixed spacing: the displacement PSD over the distance
    (Hann-windowed half-overlapping segments of ``segment_m``, averaged, over the last
    ``window_m``), fitted with ISO 8608's waviness 2 as G_q(n0) (n/n0)^-2 over ``band_1_m``
    (a log-mean, robust to the periodogram's scatter); the class is :func:`iso8608_class`."""

    window_m: float = 400.0
    segment_m: float = 50.0
    band_1_m: tuple[float, float] = (0.05, 1.0)
    reference_frequency_1_m: float = 0.1
    _z: deque[float] = field(default_factory=deque, init=False, repr=False)
    _dx: float = field(default=0.0, init=False)

    def add(self, elevation_m: float, spacing_m: float) -> None:
        """One sample, ``spacing_m`` after the previous one (a non-finite one is skipped; a
        change of spacing starts again)."""
        if not (math.isfinite(elevation_m) and math.isfinite(spacing_m) and spacing_m > 0):
            return
        if self._dx and abs(spacing_m - self._dx) > 1e-9 * self._dx:
            self._z.clear()
        self._dx = spacing_m
        self._z.append(elevation_m)
        while len(self._z) * spacing_m > self.window_m:
            self._z.popleft()

    def estimate(self) -> tuple[float, str] | None:
        """(G_q(n0) [m^3], class) once two segments of road are in, else None."""
        n_seg = int(round(self.segment_m / self._dx)) if self._dx else 0
        if n_seg < 16 or len(self._z) < 2 * n_seg:
            return None
        z = np.asarray(self._z)
        window = np.hanning(n_seg)
        scale = 2.0 * self._dx / float(np.sum(window**2))  # one-sided PSD [m^2 / (1/m)]
        psd = np.mean([np.abs(np.fft.rfft((z[i:i + n_seg] - z[i:i + n_seg].mean()) * window)) ** 2 * scale
                       for i in range(0, len(z) - n_seg + 1, n_seg // 2)], axis=0)
        n = np.fft.rfftfreq(n_seg, self._dx)
        inside = (n >= self.band_1_m[0]) & (n <= self.band_1_m[1])
        if not np.any(inside):
            return None
        g = float(np.exp(np.mean(np.log(psd[inside] * (n[inside] / self.reference_frequency_1_m) ** 2))))
        return g, iso8608_class(g)
