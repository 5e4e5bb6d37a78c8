"""Road excitation at the four wheels: ISO 8608 random road (paper eq. 18) or a CSV file.

The random road is the Ornstein-Uhlenbeck process of eq. 18, sampled *exactly* (its
transition over any interval is Gaussian with known mean and variance), so the
spectrum is right for any step and the rear wheels see the front track delayed by
exactly wheelbase / speed, whatever the step: the track is sampled on the union of the
front and the delayed rear time grids, built directly (no sort) and walked in blocks, so a
road takes about 60 bytes per sample at its peak (a whole-step delay), 110 otherwise.

Scaling (hp_sim/MODEL.md, "The road"): with q' = -2 pi n1 u q + 2 pi n0 sqrt(Gq u) w and w of two-sided
PSD 1/2, the one-sided spatial PSD is Gq n0^2 / (n^2 + n1^2), i.e. ISO 8608's
Gq (n/n0)^-2 above n1, and the variance is pi n0^2 Gq / (2 n1).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numba import njit

from .config import ConfigError, RoadConfig, RunConfig, VehicleParams
from .csvtable import check_readable_file, read_csv_table


@dataclass(frozen=True)
class RoadProfile:
    """Wheel elevations on the integrator grid: ``elevation_m[k, corner]`` at ``time_s[k]``.

    k = 0 .. n_steps (one sample more than a run records).  ``elevation_rate_m_s`` is
    the central finite difference (the random road has no derivative of its own).
    """

    time_s: np.ndarray
    elevation_m: np.ndarray

    def __post_init__(self) -> None:
        if self.elevation_m.ndim != 2 or self.elevation_m.shape[1] != 4:
            raise ValueError(f"elevation_m shape {self.elevation_m.shape}: expected (n, 4)")
        if self.time_s.shape != (self.elevation_m.shape[0],):
            raise ValueError("time_s and elevation_m lengths differ")
        if not np.isfinite(self.elevation_m).all():
            raise ValueError("elevation_m contains non-finite values")

    @property
    def elevation_rate_m_s(self) -> np.ndarray:
        if len(self.time_s) < 2:
            return np.zeros_like(self.elevation_m)
        return np.gradient(self.elevation_m, self.time_s, axis=0)


#: Samples per block of the OU transition coefficients (bounds their memory, not the result's).
OU_BLOCK = 1 << 16


def ou_path(times_s: np.ndarray, rate_1_s: float, std: float, rng: np.random.Generator) -> np.ndarray:
    """Exact samples of a stationary OU process (mean 0, std ``std``) at sorted times.

    Memory: the path and a block of :data:`OU_BLOCK` samples (the transition noise is
    kept in the path's own array until the recursion overwrites it; the normal draws come
    in the order of one draw of the whole path, so the path is the same bit for bit)."""
    m = times_s.size
    x = np.empty(m)
    for a in range(0, m - 1, OU_BLOCK):
        b = min(a + OU_BLOCK, m - 1)
        dt = times_s[a + 1 : b + 1] - times_s[a:b]
        if (dt <= 0).any():
            raise ValueError("ou_path needs strictly increasing times")
        x[a + 1 : b + 1] = std * np.sqrt(-np.expm1(-2.0 * rate_1_s * dt)) * rng.standard_normal(b - a)
    x[0] = std * rng.standard_normal()
    for a in range(0, m - 1, OU_BLOCK):
        b = min(a + OU_BLOCK, m - 1)
        _ou_recursion(x, np.exp(-rate_1_s * (times_s[a + 1 : b + 1] - times_s[a:b])), a)
    return x


@njit(cache=True, error_model="numpy")
def _ou_recursion(x, phi, a):
    """x_{k+1} = phi_k x_k + noise_k for k = a .. a + len(phi) - 1, in place (x[k + 1] holds
    noise_k until then): a first-order recursion with varying coefficient."""
    for j in range(phi.size):
        x[a + j + 1] = phi[j] * x[a + j] + x[a + j + 1]


def _track_grid(n: int, delay: float) -> tuple[np.ndarray, slice | np.ndarray, slice | np.ndarray]:
    """The sorted union of the front times k = 0..n and the rear times k - delay (in steps),
    and where the front and the rear times sit in it (slices or index arrays): the values
    ``np.union1d`` gives, without its copies and sort. A whole-step delay d shares every
    time but the first d: n + 1 + d times, the front ones from d on, the rear ones from 0."""
    if delay == round(delay):
        d = int(delay)
        return np.arange(-d, n + 1, dtype=float), slice(d, n + 1 + d), slice(0, n + 1)
    k = np.arange(n + 1, dtype=float)
    rear_t = k - delay
    # front time k comes after every rear time below it, rear time k - delay after every front time below it
    front = np.arange(n + 1) + np.searchsorted(rear_t, k, side="left")
    rear = np.arange(n + 1) + np.searchsorted(k, rear_t, side="left")
    grid = np.empty(2 * (n + 1))
    grid[front] = k
    grid[rear] = rear_t
    return grid, front, rear


def iso8608_road(road: RoadConfig, vehicle: VehicleParams, run: RunConfig) -> RoadProfile:
    """The random road of ``road`` on the grid of ``run`` (n_steps + 1 samples)."""
    n = run.n_steps
    # work in units of the step; a delay within 1e-9 step of a whole number is whole
    delay = vehicle.wheelbase_m / road.speed_m_s / run.step_s
    if abs(delay - round(delay)) < 1e-9:
        delay = float(round(delay))
    grid, front, rear = _track_grid(n, delay)
    alpha = 2.0 * math.pi * road.lowest_frequency_1_m * road.speed_m_s * run.step_s
    rng = np.random.default_rng(road.road_seed)
    left = ou_path(grid, alpha, road.std_m, rng)
    right = ou_path(grid, alpha, road.std_m, rng)
    if road.correlated_tracks:
        right = _correlate(left, right, grid * run.step_s, road, vehicle)
    del grid
    z = np.empty((n + 1, 4))
    z[:, 0], z[:, 1], z[:, 2], z[:, 3] = left[front], right[front], left[rear], right[rear]
    return RoadProfile(np.arange(n + 1, dtype=float) * run.step_s, z)


def coherence(n_1_m: np.ndarray, track_width_m: float) -> np.ndarray:
    """Left-right coherence of an isotropic road, x K1(x) with x = 2 pi n track (Dodds & Robson)."""
    from scipy.special import k1  # (here: scipy.special takes a fifth of a second to import, every node would wait)

    x = 2.0 * math.pi * np.abs(n_1_m) * track_width_m
    out = np.ones_like(x, dtype=float)
    nz = x > 0
    out[nz] = x[nz] * k1(x[nz])
    return out


def _correlate(left, other, grid, road: RoadConfig, vehicle: VehicleParams) -> np.ndarray:
    """Right track with the isotropic coherence to ``left`` (spectral mixing).

    The grid may be non-uniform near the start only where it holds both front and rear
    times; mixing is done on a uniform resampling of the track and interpolated back.
    """
    m = grid.size
    tu = np.linspace(grid[0], grid[-1], m)
    lu, ou = np.interp(tu, grid, left), np.interp(tu, grid, other)
    freq_hz = np.fft.rfftfreq(m, d=tu[1] - tu[0])
    coh = coherence(freq_hz / road.speed_m_s, vehicle.track_width_m)
    mixed = np.fft.irfft(np.sqrt(coh) * np.fft.rfft(lu) + np.sqrt(1.0 - coh) * np.fft.rfft(ou), n=m)
    return np.interp(grid, tu, mixed)


#: Columns of a road CSV, in this order when written (read by name, in any order).
ROAD_CSV_COLUMNS = ("time_s", "z_fl_m", "z_fr_m", "z_rl_m", "z_rr_m")
#: Largest wheel elevation a road CSV may hold [m]: a profile about its mean, not a survey.
MAX_ROAD_ELEVATION_M = 10.0


def load_road_csv(path: str | Path, run: RunConfig, field_name: str = "road_csv") -> RoadProfile:
    """Road from a CSV with the columns :data:`ROAD_CSV_COLUMNS` (by header name, any
    order, extra columns ignored), linearly resampled onto the run's grid.  The file must
    cover [0, duration] with strictly increasing times; errors name the file line (and
    ``field_name`` for a path that is no readable file)."""
    table = read_csv_table(path, ROAD_CSV_COLUMNS, field_name)
    t, lines = table.columns["time_s"], table.lines
    if t.size < 2:
        raise ConfigError(f"{table.path}: data rows", int(t.size), "at least 2 rows")
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        k = int(bad[0]) + 1
        raise ConfigError(f"{table.path}:{lines[k]} time_s", float(t[k]),
                          f"strictly increasing times (line {lines[k - 1]} has {t[k - 1]:g})")
    z = np.stack([table.columns[name] for name in ROAD_CSV_COLUMNS[1:]], axis=1)
    big = np.argwhere(np.abs(z) > MAX_ROAD_ELEVATION_M)
    if big.size:
        k, c = (int(v) for v in big[0])
        raise ConfigError(f"{table.path}:{lines[k]} {ROAD_CSV_COLUMNS[1 + c]}", float(z[k, c]),
                          f"|z| <= {MAX_ROAD_ELEVATION_M:g} m (elevations in metres about the mean: mm given as m?)")
    grid = np.arange(run.n_steps + 1) * run.step_s
    if t[0] > 1e-12 or t[-1] < grid[-1] - 1e-9:
        raise ConfigError(f"{table.path}: time_s span", (float(t[0]), float(t[-1])), f"covering [0, {grid[-1]:g}] s")
    return RoadProfile(grid, np.stack([np.interp(grid, t, z[:, i]) for i in range(4)], axis=1))


def check_road_csv(path: str | Path, field_name: str = "road_csv") -> None:
    """Nothing when ``path`` is '' (no CSV road) or a readable road CSV (header and rows as
    :func:`load_road_csv` wants them; whether it covers a run is checked per run), else
    ConfigError naming ``field_name``, the file line or the reason."""
    if not str(path):
        return
    try:
        check_readable_file(field_name, path, "road CSV file")
        read_csv_table(path, ROAD_CSV_COLUMNS, field_name)
    except OSError as err:  # unreadable: permissions, I/O
        raise ConfigError(field_name, str(path), f"a readable road CSV file ({err.strerror})") from None


def save_road_csv(profile: RoadProfile, path: str | Path) -> None:
    with Path(path).open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(ROAD_CSV_COLUMNS)
        for t, z in zip(profile.time_s, profile.elevation_m):
            w.writerow([repr(float(t))] + [repr(float(v)) for v in z])


def road_at_roughness(road: RoadConfig, vehicle: VehicleParams, run: RunConfig, roughness_m3: float) -> RoadProfile:
    """The random road of ``road`` (its seed, speed, tracks) at G_q(n0) = ``roughness_m3``
    instead of its class's: the process is linear in its amplitude, so the elevation scales
    with sqrt(G_q) and any roughness between the classes is reached exactly."""
    if not math.isfinite(roughness_m3) or roughness_m3 <= 0.0:
        raise ConfigError("roughness_m3", roughness_m3, "a finite G_q(n0) > 0 m^3 (class C: 256e-6)")
    base = iso8608_road(road, vehicle, run)
    return RoadProfile(base.time_s, base.elevation_m * math.sqrt(roughness_m3 / road.roughness_m3))
