"""Road-free fits: the gas spring of each strut from pressure and stroke, and the orifices from
the body's heave equation.

**Strut level** (pressure p and stroke y of one corner, no road, no IMU). The gas is compressed
polytropically from its static state (p_b, V_b = p_a V_a / p_b):

    p(y) = p_b (1 - A_2 p_b y / (p_a V_a))^(-r)

so a least-squares fit of p against y gives p_b (the pressure at the static ride height: the
static corner load is p_b A_2) and the product p_a V_a; p_a and V_a enter only through it, so
they are never separately identifiable from ride data. With ``fit_index`` the polytropic index
r is fitted too (weakly identified: it needs strokes of many mm). The fit needs the strut to
move: when a straight line through pressure against stroke explains less than
:data:`MIN_MOTION_R2` of the pressure's variance (a truck standing still: both are sensor
noise), it raises :class:`NoMotion`; :func:`static_pressure` is then all the corner gives.

**Body level** (adds the IMU). The heave equation with measured gas pressures,

    m_s a_z = sum_i (p_i A_2 + F_c(v_i; D_i)) + F_0,

(a_z the accelerometer's specific force, gravity included; F_0 absorbs an accelerometer
bias), is fitted for the four orifice diameters D_i, with the strut rates v_i from a
Savitzky-Golay derivative of the strokes and m_s from the strut-level loads.

Uncertainties: the parameter covariance is the sandwich (J'J)^-1 J' Omega J (J'J)^-1 with a
Bartlett (Newey-West) estimate of Omega over ``lag`` samples, so coloured residuals widen the
intervals instead of being mistaken for independent evidence.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.signal import savgol_filter

from hp_sim.config import StrutGeometry

__all__ = ["Estimate", "StrutFit", "DampingFit", "fit_strut", "fit_damping", "hac_covariance", "Z95", "orifice_force",
           "white_noise", "NoMotion", "MIN_MOTION_R2", "static_pressure"]

#: Two-sided 95 % normal quantile.
Z95 = 1.959963984540054
#: The share of the pressure's variance a straight line in the stroke must explain for the gas
#: spring to be fitted (a moving truck: > 0.99; one standing still: about 0).
MIN_MOTION_R2 = 0.1


class NoMotion(ValueError):
    """A corner's stroke shows no motion the pressure follows: its gas spring cannot be fitted."""

    def __init__(self, text: str, r2: float, stroke_std_m: float) -> None:
        super().__init__(text)
        self.r2 = r2
        self.stroke_std_m = stroke_std_m


@dataclass(frozen=True)
class Estimate:
    """A value with its standard error (SI)."""

    value: float
    std: float

    @property
    def ci95(self) -> tuple[float, float]:
        return (self.value - Z95 * self.std, self.value + Z95 * self.std)

    def as_dict(self, unit: str) -> dict[str, float | str | list[float]]:
        return {"value": self.value, "std": self.std, "ci95": list(self.ci95), "unit": unit}


def hac_covariance(jac: np.ndarray, resid: np.ndarray, lag: int) -> np.ndarray:
    """Sandwich covariance of least-squares parameters with Bartlett-weighted residual autocovariance."""
    n, k = jac.shape
    bread = np.linalg.pinv(jac.T @ jac)
    g = jac * resid[:, None]
    meat = g.T @ g
    for lag_k in range(1, min(lag, n - 1) + 1):
        w = 1.0 - lag_k / (lag + 1.0)
        c = g[lag_k:].T @ g[:-lag_k]
        meat += w * (c + c.T)
    return bread @ meat @ bread * (n / max(n - k, 1))


@dataclass(frozen=True)
class StrutFit:
    corner: str
    static_pressure_pa: Estimate
    charge_pv_j: Estimate
    polytropic_index: Estimate
    n_samples: int
    rms_pa: float
    index_fitted: bool
    #: the white part of the residual (its first differences / sqrt 2): the pressure sensor's noise
    noise_pa: float = math.nan
    #: relative change of the charge per second over the samples, when fitted (else None)
    charge_rate_per_s: Estimate | None = None

    def model(self, y: np.ndarray, area_m2: float) -> np.ndarray:
        return gas_pressure(y, self.static_pressure_pa.value, self.charge_pv_j.value, self.polytropic_index.value, area_m2)


def gas_pressure(y: np.ndarray, pb: float, pv: float | np.ndarray, r: float, area: float) -> np.ndarray:
    u = np.maximum(1.0 - area * pb * y / pv, 1e-6)
    return pb * u ** (-r)


def fit_strut(corner: str, y: np.ndarray, p: np.ndarray, strut: StrutGeometry, *, fit_index: bool = False,
              lag: int = 50, time_s: np.ndarray | None = None) -> StrutFit:
    """Gas-spring fit of one corner from valid samples ``y`` [m], ``p`` [Pa] (see module doc).

    With ``time_s`` (the samples' stamps [s]) the charge may change linearly over the
    samples, p_a V_a (1 + k (t - t_last)) (a leak, the gas warming): ``charge_pv_j`` is then
    its value at the last sample and ``charge_rate_per_s`` = k."""
    area = strut.piston_area_m2
    r0 = strut.polytropic_index
    # samples on a stop carry no gas-law information: keep the travel inside both stops
    keep = np.isfinite(y) & np.isfinite(p) & (np.abs(y) < 0.95 * strut.limit_travel_m)
    drift = time_s is not None
    tau = (np.asarray(time_s, dtype=float)[keep] - float(np.max(np.asarray(time_s)[keep]))) if drift and keep.any() \
        else np.zeros(int(keep.sum()))
    y, p = y[keep], p[keep]
    if y.size < 50:
        raise ValueError(f"{corner}: {y.size} usable pressure/stroke samples (need at least 50)")
    r2 = float(np.corrcoef(y, p)[0, 1] ** 2) if np.std(y) > 0 and np.std(p) > 0 else 0.0
    if np.std(y) < 1e-5 or not r2 >= MIN_MOTION_R2:
        raise NoMotion(f"{corner}: the pressure does not follow the stroke (a straight line explains {r2:.1%} of its "
                       f"variance, at least {MIN_MOTION_R2:.0%} needed; stroke std {np.std(y) * 1e3:.3f} mm): no motion "
                       f"beyond sensor noise to fit the gas spring to", r2, float(np.std(y)))
    slope, pb0 = np.polyfit(y, p, 1)
    pv0 = r0 * pb0**2 * area / max(slope, 1e3)
    scale = float(np.std(p)) or 1.0
    k_at = 2 + int(fit_index)

    def parts(theta: np.ndarray) -> tuple[float, float, float, float]:
        return (math.exp(theta[0]), math.exp(theta[1]), (theta[2] if fit_index else r0),
                (float(theta[k_at]) if drift else 0.0))

    def resid(theta: np.ndarray) -> np.ndarray:
        pb, pv, r, k = parts(theta)
        pvt = pv * np.maximum(1.0 + k * tau, 1e-3)
        return (gas_pressure(y, pb, pvt, r, area) - p) / scale

    def jac(theta: np.ndarray) -> np.ndarray:
        pb, pv, r, k = parts(theta)
        grow = np.maximum(1.0 + k * tau, 1e-3)
        s = area * pb * y / (pv * grow)
        u = np.maximum(1.0 - s, 1e-6)
        model = pb * u ** (-r)
        cols = [model * (1.0 + r * s / u), -model * r * s / u]
        if fit_index:
            cols.append(-model * np.log(u))
        if drift:
            cols.append(-model * r * s / u * tau / grow)
        return np.stack(cols, axis=1) / scale

    try:
        theta0 = np.array([math.log(pb0), math.log(pv0)] + ([r0] if fit_index else []) + ([0.0] if drift else []))
        sol = least_squares(resid, theta0, jac=jac, method="lm", xtol=1e-12, ftol=1e-12)
        J, res = jac(sol.x) * scale, resid(sol.x) * scale
        cov = hac_covariance(J, res, lag)
        pb, pv, r, k = parts(sol.x)
    except (OverflowError, ValueError, FloatingPointError, np.linalg.LinAlgError) as exc:
        raise ValueError(f"{corner}: the gas-spring fit diverged ({type(exc).__name__}: {exc})") from None
    sd = np.sqrt(np.diag(cov))
    if not (np.isfinite(sd).all() and math.isfinite(pb) and math.isfinite(pv)):
        raise ValueError(f"{corner}: the gas-spring fit gave no finite estimate (p_b {pb:.4g} Pa, p_a V_a {pv:.4g} J)")
    return StrutFit(corner, Estimate(pb, pb * sd[0]), Estimate(pv, pv * sd[1]),
                    Estimate(r, float(sd[2]) if fit_index else 0.0), int(y.size), float(np.sqrt(np.mean(res**2))),
                    fit_index, white_noise(res), Estimate(k, float(sd[k_at])) if drift else None)


def white_noise(residual: np.ndarray) -> float:
    """The white part of a residual (1 sigma): its first differences / sqrt 2 (a ride's motion
    hardly changes from one sample to the next; white noise does)."""
    r = np.asarray(residual, dtype=float)
    return float(np.std(np.diff(r)) / math.sqrt(2.0)) if r.size > 2 else math.nan


def static_pressure(p: np.ndarray, lag: int = 50) -> Estimate:
    """The mean of a corner's valid pressure samples ``p`` [Pa], with the standard error of a
    mean of coloured samples (the sandwich over ``lag`` samples): the static pressure of a
    strut that does not move."""
    p = np.asarray(p, float)
    p = p[np.isfinite(p)]
    if p.size < 50:
        raise ValueError(f"{p.size} usable pressure samples (need at least 50)")
    mean = float(np.mean(p))
    cov = hac_covariance(np.ones((p.size, 1)), p - mean, lag)
    return Estimate(mean, float(np.sqrt(cov[0, 0])))


def orifice_force(v: np.ndarray, d: float, strut: StrutGeometry) -> tuple[np.ndarray, np.ndarray]:
    """Damper force of paper eq. 14 at rates v for orifice diameter d, and its derivative in ln d."""
    cda = strut.discharge_coefficient * math.pi / 4.0 * d * d
    valve = strut.check_valve_coefficient * strut.check_valve_area_m2
    half = 0.5 * strut.oil_density_kg_m3 * strut.annulus_area_m2**3
    flow = np.where(v >= 0.0, cda + valve, cda)
    k = half / flow**2
    f = k * v * np.abs(v)
    return f, -4.0 * f * cda / flow


@dataclass(frozen=True)
class DampingFit:
    orifice_m: tuple[Estimate, Estimate, Estimate, Estimate]
    offset_n: Estimate
    n_samples: int
    rms_n: float
    window: int


def fit_damping(pressure: np.ndarray, stroke: np.ndarray, accel_z: np.ndarray, ok: np.ndarray, rate_hz: float,
                sprung_mass_kg: float, strut: StrutGeometry, d0: np.ndarray, *, lag: int = 50,
                window_s: float = 0.02) -> DampingFit:
    """Heave-equation fit of the four orifice diameters (see module doc); arrays (n, 4), (n, 4), (n,)
    on a uniform time base with mask ``ok``; ``d0`` the starting diameters [m].

    The strut rates come from a smoothing derivative, and the damper law is nonlinear in them,
    so the smoothing biases D_d slightly; the fit is repeated with a window 1.6 times longer and
    the change is added (in quadrature) to each standard error as the method's own uncertainty."""
    w = max(5, int(round(window_s * rate_hz)) | 1)
    first = _fit_damping(pressure, stroke, accel_z, ok, rate_hz, sprung_mass_kg, strut, d0, lag, w)
    wide = _fit_damping(pressure, stroke, accel_z, ok, rate_hz, sprung_mass_kg, strut, d0, lag, int(1.6 * w) | 1)
    ds = tuple(Estimate(a.value, math.hypot(a.std, a.value - b.value)) for a, b in zip(first.orifice_m, wide.orifice_m))
    return DampingFit(ds, first.offset_n, first.n_samples, first.rms_n, w)  # type: ignore[arg-type]


def _fit_damping(pressure: np.ndarray, stroke: np.ndarray, accel_z: np.ndarray, ok: np.ndarray, rate_hz: float,
                 sprung_mass_kg: float, strut: StrutGeometry, d0: np.ndarray, lag: int, w: int) -> DampingFit:
    h = 1.0 / rate_hz
    filled_y = np.where(ok[:, None], stroke, 0.0)
    v = savgol_filter(filled_y, w, 3, deriv=1, delta=h, axis=0)
    # a sample is usable when its whole filter window was valid and no strut is near a stop
    bad = np.convolve((~ok).astype(float), np.ones(w), mode="same") > 0
    use = ~bad & (np.abs(stroke) < 0.9 * strut.limit_travel_m).all(axis=1) & np.isfinite(accel_z)
    lhs = sprung_mass_kg * accel_z[use] - strut.piston_area_m2 * pressure[use].sum(axis=1)
    v = v[use]
    if lhs.size < 100:
        raise ValueError(f"{lhs.size} usable samples for the heave equation (need at least 100)")
    scale = float(np.std(lhs)) or 1.0

    def model(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        f = np.full(lhs.size, theta[4] * 1e3)
        jcols = []
        for i in range(4):
            fi, dfi = orifice_force(v[:, i], math.exp(theta[i]), strut)
            f += fi
            jcols.append(dfi)
        jcols.append(np.full(lhs.size, 1e3))
        return f, np.stack(jcols, axis=1)

    theta0 = np.concatenate([np.log(d0), [float(np.mean(lhs)) / 1e3]])
    sol = least_squares(lambda th: (lhs - model(th)[0]) / scale, theta0, jac=lambda th: -model(th)[1] / scale,
                        method="lm", xtol=1e-12, ftol=1e-12)
    f, J = model(sol.x)
    res = lhs - f
    cov = hac_covariance(J, res, lag)
    sd = np.sqrt(np.diag(cov))
    ds = tuple(Estimate(math.exp(sol.x[i]), math.exp(sol.x[i]) * sd[i]) for i in range(4))
    return DampingFit(ds, Estimate(sol.x[4] * 1e3, sd[4] * 1e3), int(lhs.size), float(np.sqrt(np.mean(res**2))), w)  # type: ignore[arg-type]
