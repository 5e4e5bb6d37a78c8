"""Ride metrics of a run (paper eqs. 19-20) from telemetry arrays, and the objective.

One function, :func:`ride_metrics`, scores telemetry whatever produced it: the batch
integrator, a live run's published ride states, or a recorded log.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from .config import RunConfig, StrutGeometry, VehicleParams
from .integrator import SimulationError, simulate
from .lanemath import KERNEL
from .model import seal_friction_of, validate_designs
from .signals import N_METRIC, RideSignals, group_start

#: Objective weights of eq. 19: acceleration, deflection, wheel load.
OBJECTIVE_WEIGHTS = (0.5, 0.3, 0.2)
ROLL_LIMIT_RAD = math.radians(6.0)
PITCH_LIMIT_RAD = math.radians(3.0)

# Where the model holds (hp_sim/MODEL.md, "Where the model holds"); a run beyond any of these
# is flagged (RideMetrics.model_valid, validity_violations) and never ranks as feasible.
#: Largest |pitch| and |roll| [rad]: the struts act vertically and the levers are constant.
VALID_ANGLE_RAD = 0.3
#: Largest total wheel load as a multiple of the static one: the tyre's linear range.
VALID_WHEEL_LOAD_FACTOR = 4.0
#: Largest fraction of the scored samples with a tyre in tension (total load < 0): the
#: model's tyre pulls the wheel down where a real one leaves the ground.
VALID_LIFT_OFF_FRACTION = 0.01
#: Deepest a strut may go into its bump or rebound stop [m] (10 MN/m: 0.5 MN at 5 cm).
VALID_STOP_PENETRATION_M = 0.05


@dataclass(frozen=True)
class RideMetrics:
    """Metrics of N runs (arrays with leading axis N; per-corner ones are (N, 4)).

    RMS values are over the samples after the warm-up.  Constraint margins are
    1 - value/limit (>= 0 means satisfied); the deflection and load constraints of
    eq. 20 are applied to every corner (the worst corner sets the margin).  The last four
    say whether the run stayed where the model holds (:func:`validity_violations`): the
    largest total (static + dynamic) wheel load, the largest |deflection|, the fraction of
    samples with a tyre in tension, per corner, and ``model_valid``.
    """

    accel_cg_rms_m_s2: np.ndarray
    accel_front_rms_m_s2: np.ndarray
    accel_rear_rms_m_s2: np.ndarray
    accel_cg_wk_rms_m_s2: np.ndarray
    deflection_rms_m: np.ndarray
    deflection_rms_pooled_m: np.ndarray
    wheel_load_rms_n: np.ndarray
    wheel_load_rms_pooled_n: np.ndarray
    pitch_max_abs_rad: np.ndarray
    roll_max_abs_rad: np.ndarray
    stop_contact_time_s: np.ndarray
    deflection_margin: np.ndarray
    wheel_load_margin: np.ndarray
    roll_margin: np.ndarray
    pitch_margin: np.ndarray
    feasible: np.ndarray
    wheel_load_max_n: np.ndarray
    deflection_max_abs_m: np.ndarray
    lift_off_fraction: np.ndarray
    model_valid: np.ndarray

    def __len__(self) -> int:
        return int(self.accel_cg_rms_m_s2.shape[0])

    def row(self, i: int) -> dict:
        """Plain-Python values of run i (JSON-ready)."""
        out = {}
        for f in dataclasses.fields(self):
            v = np.asarray(getattr(self, f.name))[i]
            out[f.name] = v.tolist() if np.ndim(v) else (bool(v) if v.dtype == bool else float(v))
        return out

    def select(self, rows) -> RideMetrics:
        return RideMetrics(**{f.name: np.asarray(getattr(self, f.name))[rows] for f in dataclasses.fields(self)})

    @staticmethod
    def concatenate(parts: list[RideMetrics]) -> RideMetrics:
        return RideMetrics(**{f.name: np.concatenate([getattr(p, f.name) for p in parts]) for f in dataclasses.fields(RideMetrics)})


def wk_weighting(f_hz: np.ndarray) -> np.ndarray:
    """|W_k(f)| of ISO 2631-1 (vertical, seated): band limits 0.4-100 Hz, a-v transition
    12.5 Hz (Q 0.63), upward step 2.37/3.35 Hz (Q 0.91), from the standard's analog form."""
    s = 2j * math.pi * np.asarray(f_hz, dtype=float)

    def w(fh):
        return 2.0 * math.pi * fh

    q1 = q2 = 1.0 / math.sqrt(2.0)
    w1, w2, w3, w4, w5, w6 = w(0.4), w(100.0), w(12.5), w(12.5), w(2.37), w(3.35)
    q4, q5, q6 = 0.63, 0.91, 0.91
    hh = s**2 / (s**2 + w1 / q1 * s + w1**2)
    hl = w2**2 / (s**2 + w2 / q2 * s + w2**2)
    ht = (1.0 + s / w3) / (1.0 + s / (q4 * w4) + (s / w4) ** 2)
    hs = (1.0 + s / (q5 * w5) + (s / w5) ** 2) / (1.0 + s / (q6 * w6) + (s / w6) ** 2) * (w5 / w6) ** 2
    return np.abs(hh * hl * ht * hs)


def weighted_rms(x: np.ndarray, step_s: float) -> np.ndarray:
    """RMS of x (…, n) after frequency weighting with W_k, by Parseval on its DFT."""
    n = x.shape[-1]
    spec = np.fft.rfft(x, axis=-1)
    gain = wk_weighting(np.fft.rfftfreq(n, d=step_s))
    weights = np.full(gain.shape, 2.0)
    weights[0] = 1.0
    if n % 2 == 0:
        weights[-1] = 1.0
    power = ((spec.real**2 + spec.imag**2) * (weights * gain**2)).sum(axis=-1)  # (row by row: the same for any N)
    return np.sqrt(power) / n


def comfort_reading(wk_rms_m_s2: float) -> str:
    """ISO 2631-1 Annex C reading of a weighted RMS acceleration (overlapping bands)."""
    a = float(wk_rms_m_s2)
    bands = [
        (0.315, "not uncomfortable"),
        (0.63, "a little uncomfortable"),
        (1.0, "fairly uncomfortable"),
        (1.6, "uncomfortable"),
        (2.5, "very uncomfortable"),
    ]
    for limit, text in bands:
        if a < limit:
            return text
    return "extremely uncomfortable"


@njit(**KERNEL)
def _moments(d, kl, floor):
    """One pass over the samples of d (N, n, C): per run and channel the
    sum of squares, the largest and the smallest value (NaN wherever a sample is NaN, as in
    numpy's max), and, for the four channels from kl, how many samples lie below floor (4,)."""
    n_run, n, n_ch = d.shape
    sq = np.zeros((n_run, n_ch))
    hi = np.empty((n_run, n_ch))
    lo = np.empty((n_run, n_ch))
    below = np.zeros((n_run, 4))
    for i in range(n_run):
        s = np.zeros(n_ch)
        h = d[i, 0, :].copy()
        m = d[i, 0, :].copy()
        cnt = np.zeros(4)
        for k in range(n):
            for c in range(n_ch):
                x = d[i, k, c]
                s[c] += x * x
                h[c] = max(h[c], x)
                m[c] = min(m[c], x)
            for c in range(4):
                cnt[c] += 1.0 if d[i, k, kl + c] < floor[c] else 0.0
        for c in range(n_ch):
            nan = s[c] != s[c]  # (a sum of squares is NaN only where a sample is)
            sq[i, c] = s[c]
            hi[i, c] = math.nan if nan else h[c]
            lo[i, c] = math.nan if nan else m[c]
        for c in range(4):
            below[i, c] = cnt[c]
    return sq, hi, lo, below


def ride_metrics(signals: RideSignals, vehicle: VehicleParams, strut: StrutGeometry, run: RunConfig) -> RideMetrics:
    """Score telemetry: RMS after ``run.warmup_s``, maxima, contact time, eq. 20 constraints."""
    k0 = int(np.searchsorted(signals.time_s, run.warmup_s - 1e-9 * run.step_s))
    if k0 >= signals.time_s.size:
        raise ValueError(f"no samples after the warm-up of {run.warmup_s} s (run has {signals.time_s.size} samples)")
    d = signals.data[:, k0:, :]
    n = d.shape[1]
    kd, kl, kc = group_start("deflection"), group_start("wheel_load"), group_start("contact")
    static_load = np.asarray(vehicle.static_wheel_load_n(), dtype=float)
    # one pass for every mean square and extreme; the samples with a tyre in tension
    sq, hi, lo, in_tension = _moments(d, kl, -static_load)
    ms = sq / n
    rms = np.sqrt(ms)
    defl_rms = rms[:, kd : kd + 4]
    load_rms = rms[:, kl : kl + 4]
    angles = np.maximum(hi[:, 3:5], -lo[:, 3:5])  # max |angle|
    pitch, roll = angles[:, 0], angles[:, 1]
    defl_margin = 1.0 - np.max(defl_rms, axis=1) / (strut.limit_travel_m / 3.0)
    load_margin = 1.0 - np.max(load_rms / (static_load / 3.0), axis=1)
    roll_margin = 1.0 - roll / ROLL_LIMIT_RAD
    pitch_margin = 1.0 - pitch / PITCH_LIMIT_RAD
    feasible = (defl_margin >= 0) & (load_margin >= 0) & (roll_margin >= 0) & (pitch_margin >= 0)
    load_max = hi[:, kl : kl + 4] + static_load
    lift_off = in_tension / n
    defl_max = np.maximum(hi[:, kd : kd + 4], -lo[:, kd : kd + 4])
    valid = ((pitch <= VALID_ANGLE_RAD) & (roll <= VALID_ANGLE_RAD)
             & (load_max <= VALID_WHEEL_LOAD_FACTOR * static_load).all(axis=1)
             & (lift_off <= VALID_LIFT_OFF_FRACTION).all(axis=1)
             & (defl_max <= strut.limit_travel_m + VALID_STOP_PENETRATION_M).all(axis=1)
             & np.isfinite(ms).all(axis=1))
    return RideMetrics(
        accel_cg_rms_m_s2=rms[:, 0],
        accel_front_rms_m_s2=rms[:, 1],
        accel_rear_rms_m_s2=rms[:, 2],
        accel_cg_wk_rms_m_s2=weighted_rms(d[:, :, 0], run.step_s),
        deflection_rms_m=defl_rms,
        deflection_rms_pooled_m=np.sqrt(ms[:, kd : kd + 4].mean(axis=1)),
        wheel_load_rms_n=load_rms,
        wheel_load_rms_pooled_n=np.sqrt(ms[:, kl : kl + 4].mean(axis=1)),
        pitch_max_abs_rad=pitch,
        roll_max_abs_rad=roll,
        stop_contact_time_s=ms[:, kc : kc + 4] * n * run.step_s,
        deflection_margin=defl_margin,
        wheel_load_margin=load_margin,
        roll_margin=roll_margin,
        pitch_margin=pitch_margin,
        feasible=feasible,
        wheel_load_max_n=load_max,
        deflection_max_abs_m=defl_max,
        lift_off_fraction=lift_off,
        model_valid=valid,
    )


def validity_violations(metrics: RideMetrics, i: int, vehicle: VehicleParams, strut: StrutGeometry) -> list[str]:
    """One line per limit of the model's validity that run ``i`` exceeds (empty when
    ``metrics.model_valid[i]``), worst corner first in each."""
    corners = ("FL", "FR", "RL", "RR")
    static = np.asarray(vehicle.static_wheel_load_n())
    out = []
    for name, value in (("pitch", float(metrics.pitch_max_abs_rad[i])), ("roll", float(metrics.roll_max_abs_rad[i]))):
        if not value <= VALID_ANGLE_RAD:
            out.append(f"max |{name}| = {value:.3g} rad > {VALID_ANGLE_RAD:g} rad (the model's strut geometry is "
                       "small-angle)")
    ratio = np.asarray(metrics.wheel_load_max_n)[i] / static
    if not (ratio <= VALID_WHEEL_LOAD_FACTOR).all():
        c = int(np.nanargmax(np.where(np.isfinite(ratio), ratio, np.inf)))
        out.append(f"wheel load {corners[c]} = {np.asarray(metrics.wheel_load_max_n)[i][c] / 1e3:.4g} kN > "
                   f"{VALID_WHEEL_LOAD_FACTOR:g} x its static {static[c] / 1e3:.4g} kN (beyond a tyre's linear range)")
    lift = np.asarray(metrics.lift_off_fraction)[i]
    if not (lift <= VALID_LIFT_OFF_FRACTION).all():
        c = int(np.argmax(lift))
        out.append(f"tyre {corners[c]} in tension (lifted off) {100 * lift[c]:.3g} % of the time > "
                   f"{100 * VALID_LIFT_OFF_FRACTION:g} % (the model's tyre pulls where a real one leaves the ground)")
    defl = np.asarray(metrics.deflection_max_abs_m)[i]
    limit = strut.limit_travel_m + VALID_STOP_PENETRATION_M
    if not (defl <= limit).all():
        c = int(np.nanargmax(np.where(np.isfinite(defl), defl, np.inf)))
        out.append(f"strut {corners[c]} deflection {defl[c]:.3g} m > {limit:g} m ({100 * VALID_STOP_PENETRATION_M:g} cm "
                   "into its stop)")
    if not out and not bool(metrics.model_valid[i]):
        out.append("non-finite metrics")
    return out


def objective(metrics: RideMetrics, baseline: RideMetrics) -> np.ndarray:
    """Eq. 19: 0.5 a/a0 + 0.3 f/f0 + 0.2 F/F0 (CG acceleration, pooled deflection and
    pooled wheel load), against a one-run ``baseline`` on the same road."""
    w1, w2, w3 = OBJECTIVE_WEIGHTS
    return (
        w1 * metrics.accel_cg_rms_m_s2 / baseline.accel_cg_rms_m_s2[0]
        + w2 * metrics.deflection_rms_pooled_m / baseline.deflection_rms_pooled_m[0]
        + w3 * metrics.wheel_load_rms_pooled_n / baseline.wheel_load_rms_pooled_n[0]
    )


def evaluate_designs(
    designs,
    road_m: np.ndarray,
    vehicle: VehicleParams,
    strut: StrutGeometry,
    run: RunConfig,
    max_bytes: int = 256 * 2**20,
    *,
    seal_friction_n=None,
) -> RideMetrics:
    """Simulate and score many designs on one road, in groups of bounded memory
    (``seal_friction_n`` (4,) or (N, 4): the struts' seal friction; default: the design
    objects' own, frictionless for design vectors)."""
    x = validate_designs(designs)
    friction = np.asarray(seal_friction_of(designs) if seal_friction_n is None else seal_friction_n, dtype=float)
    group = min(x.shape[0], max(1, int(max_bytes // (run.n_steps * N_METRIC * 8))))
    buffer = np.empty((group, run.n_steps, N_METRIC))
    parts = []
    for i in range(0, x.shape[0], group):
        rows = x[i : i + group]
        try:
            f = friction if friction.ndim == 1 else friction[i : i + group]
            sig = simulate(rows, road_m, vehicle, strut, run, out=buffer[: rows.shape[0]],
                           seal_friction_n=f if f.any() else None)  # (frictionless: exactly the paper's strut)
        except SimulationError as err:  # rows of this group -> rows of ``designs``
            raise SimulationError(tuple(i + r for r in err.rows), err.samples) from None
        parts.append(ride_metrics(sig, vehicle, strut, run))
    return RideMetrics.concatenate(parts)
