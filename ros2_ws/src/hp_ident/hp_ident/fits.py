"""Road-free fits: the gas spring of each strut from pressure and stroke, and the orifices and
seal friction from the body's heave equation.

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

*Where the stroke reads zero* (``zero``). ``static``: at the strut's own static point, as
above. ``calibration``: at a fixed ride height (a sensor calibrated on the nominal truck), so
the strut's static point sits at an unknown offset y_0 on it (its sag). One curve of pressure
against stroke cannot tell where on it the strut rests: the curve fitted with the zero at the
calibration, p = p_0 (1 - A_2 p_0 y / Q)^(-r) (p_0 the pressure at the sensor's zero, Q / p_0 the
gas volume there), holds every static state of the adiabat. The rest point comes from the load:
the mean strut force over a ride is the static load (the body's and wheels' accelerations
average out), so p_b = mean(p + (F_c + F_f) / A_2) (``strut_force_n``: the damper and seal
force at each sample, from the body-level estimates or the nominal orifice). Then V_b = (Q / p_0)(p_0 /
p_b)^(1/r), p_a V_a = p_b V_b and the offset y_0 = (Q / p_0 - V_b) / A_2.

*Gas temperature.* With the struts' gas temperature T(t) (``temperature_k``, K, per sample)
the charge is p_a V_a(T) = p_a V_a(T_ref) T / T_ref (the gas enclosed at the accumulator's
volume): the fit's unknown is the charge at the reference temperature (20 C), the one the
verdicts compare with the nominal design; ``charge_pv_j`` is it at the samples' mean
temperature, as measured. Without temperatures the gas is taken at T_ref (not corrected).

*A charge drifting* (``time_s``): p_a V_a (1 + k (t - t_last)) over the samples (a leak), the
estimate at the newest sample and ``charge_rate_per_s`` = k. With the zero at the static point
the static point moves with the charge (the curve's volume changes); with the calibration zero
the gas volume at a reading is fixed and the pressure scales by the charge's change^r.

**Body level** (adds the IMU). The heave equation with measured gas pressures,

    m_s a_z = sum_i (p_i A_2 + F_c(v_i; D_i) + F_f,i s(v_i)) + F_0,

(a_z the accelerometer's specific force, gravity included; F_0 absorbs an accelerometer
bias; s the strut law's smooth sign of the stroke rate, hp_sim.model.strut_law), is fitted for
the four orifice diameters D_i and seal frictions F_f,i, with the strut rates v_i from a
Savitzky-Golay derivative of the strokes and m_s from the strut-level loads. The damper grows
with v|v|, the friction with the sign of v: a ride with rates over the smoothing scale tells
them apart.

Uncertainties: the parameter covariance is the sandwich (J'J)^-1 J' Omega J (J'J)^-1 with a
Bartlett (Newey-West) estimate of Omega over ``lag`` samples, so coloured residuals widen the
intervals instead of being mistaken for independent evidence.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import least_squares

from hp_sim.config import REFERENCE_TEMPERATURE_K, StrutGeometry
from hp_sim.virtual_truck import STROKE_ZEROS  # where a stroke signal reads zero

__all__ = ["Estimate", "StrutFit", "DampingFit", "UndeterminedDamping", "fit_strut",
           "fit_damping", "hac_covariance", "Z95", "orifice_force",
           "white_noise", "NoMotion", "MIN_MOTION_R2", "static_pressure", "STROKE_ZEROS", "smooth_sign", "strut_rates",
           "savgol_slope",
           "strut_force"]

#: Two-sided 95 % normal quantile.
Z95 = 1.959963984540054
#: The share of the pressure's variance a straight line in the stroke must explain for the gas
#: spring to be fitted (a moving truck: > 0.99; one standing still: about 0).
MIN_MOTION_R2 = 0.1
#: The static load is a mean over the ride's slow body motion: its standard error is the
#: sandwich over this many times the fits' lag (2 s at the usual 0.1 s; conservative: about twice
#: the spread of 10 s windows in tests).
STATIC_LOAD_LAG = 20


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
    # sum over t, s of w(t - s) g_t g_s^T, the Bartlett weights w(l) = 1 - |l| / (lag + 1) up to
    # |l| = lag: each column of g convolved with the weights, then one product
    top = min(lag, n - 1)
    w = 1.0 - np.abs(np.arange(-top, top + 1)) / (lag + 1.0)
    wg = np.stack([np.convolve(g[:, j], w)[top : top + n] for j in range(k)], axis=1)
    meat = g.T @ wg
    meat = 0.5 * (meat + meat.T)
    return bread @ meat @ bread * (n / max(n - k, 1))


@dataclass(frozen=True)
class _Curve:
    """A calibration-zero fit's curve, to place the static point on it once the static load is
    known better: ln p_c, ln Q, r (p_c the pressure at the stroke ``centre``, Q / p_c the gas
    volume there, at the reference temperature) and their covariance, the mean temperature's
    ratio to the reference, the piston area."""

    theta: np.ndarray
    cov: np.ndarray
    ratio: float
    area: float
    centre: float


@dataclass(frozen=True)
class StrutFit:
    corner: str
    static_pressure_pa: Estimate
    #: the gas charge p_a V_a as measured: at the samples' mean gas temperature
    charge_pv_j: Estimate
    polytropic_index: Estimate
    n_samples: int
    rms_pa: float
    index_fitted: bool
    #: the white part of the residual (its first differences / sqrt 2): the pressure sensor's noise
    noise_pa: float = math.nan
    #: relative change of the charge per second over the samples, when fitted (else None)
    charge_rate_per_s: Estimate | None = None
    #: the charge at the reference temperature (the samples' gas temperatures taken out; the
    #: same as charge_pv_j when they were not measured)
    charge_pv_ref_j: Estimate | None = None
    #: the samples' mean gas temperature [K] (NaN: not measured, the gas taken at the reference)
    gas_temperature_k: float = math.nan
    reference_temperature_k: float = REFERENCE_TEMPERATURE_K
    #: where the stroke reads zero (:data:`STROKE_ZEROS`)
    zero: str = "static"
    #: with the calibration zero: the strut's static point on its sensor (its sag) [m]
    stroke_offset_m: Estimate | None = None
    _curve: _Curve | None = None

    @property
    def temperature_corrected(self) -> bool:
        return math.isfinite(self.gas_temperature_k)

    @property
    def charge_ref(self) -> Estimate:
        """The charge at the reference temperature (what the verdicts compare)."""
        return self.charge_pv_ref_j if self.charge_pv_ref_j is not None else self.charge_pv_j

    def model(self, y: np.ndarray, area_m2: float) -> np.ndarray:
        """The fitted pressure at strokes ``y`` (the window's mean state)."""
        r = self.polytropic_index.value
        if self._curve is not None:
            lp0, lq, ratio = self._curve.theta[0], self._curve.theta[1], self._curve.ratio
            return gas_pressure(np.asarray(y) - self._curve.centre, math.exp(lp0) * ratio**r, math.exp(lq) * ratio**r, r,
                                area_m2)
        return gas_pressure(y, self.static_pressure_pa.value, self.charge_pv_j.value, r, area_m2)

    def with_static_pressure(self, pb: Estimate) -> StrutFit:
        """This fit with the static pressure ``pb`` (a better estimate of the static load):
        with the calibration zero the charge and the offset follow it; with the static zero
        the curve itself gives p_b and nothing changes."""
        if self._curve is None:
            return self
        return _place(self, self._curve, pb)


def gas_pressure(y: np.ndarray, pb: float, pv: float | np.ndarray, r: float, area: float) -> np.ndarray:
    u = np.maximum(1.0 - area * pb * y / pv, 1e-6)
    return pb * u ** (-r)


def _place(fit: StrutFit, curve: _Curve, pb: Estimate) -> StrutFit:
    """``fit`` with its static point placed on its calibration curve at the static pressure ``pb``."""
    area, ratio = curve.area, curve.ratio
    k = curve.theta.size

    def derived(theta: np.ndarray, ln_pb: float) -> np.ndarray:
        lp0, lq, r = theta[0], theta[1], theta[2]
        w = math.exp(lq - lp0)  # gas volume at the stroke centre
        ln_pv = lq + (1.0 / r - 1.0) * lp0 + (1.0 - 1.0 / r) * ln_pb
        offset = curve.centre + (w - math.exp(ln_pv) * ratio / math.exp(ln_pb)) / area
        return np.array([ln_pv, offset])

    ln_pb = math.log(pb.value)
    base = derived(curve.theta, ln_pb)
    jac = np.empty((2, k + 1))
    for j in range(k + 1):
        h = 1e-6
        th, lb = curve.theta.copy(), ln_pb
        if j < k:
            th[j] += h
        else:
            lb += h
        jac[:, j] = (derived(th, lb) - base) / h
    cov = np.zeros((k + 1, k + 1))
    cov[:k, :k] = curve.cov
    cov[k, k] = (pb.std / pb.value) ** 2
    var = np.diag(jac @ cov @ jac.T)
    pv_ref = math.exp(base[0])
    sd = math.sqrt(max(var[0], 0.0))
    return replace(fit, static_pressure_pa=pb, charge_pv_ref_j=Estimate(pv_ref, pv_ref * sd),
                   charge_pv_j=Estimate(pv_ref * ratio, pv_ref * ratio * sd),
                   stroke_offset_m=Estimate(float(base[1]), math.sqrt(max(var[1], 0.0))))


def fit_strut(corner: str, y: np.ndarray, p: np.ndarray, strut: StrutGeometry, *, fit_index: bool = False,
              lag: int = 50, time_s: np.ndarray | None = None, temperature_k: np.ndarray | None = None,
              reference_temperature_k: float = REFERENCE_TEMPERATURE_K, zero: str = "static",
              strut_force_n: np.ndarray | None = None, drift_knot_s: float | None = None) -> StrutFit:
    """Gas-spring fit of one corner from valid samples ``y`` [m], ``p`` [Pa] (see module doc).

    ``time_s`` (the samples' stamps [s]): the charge may change linearly over the samples,
    p_a V_a (1 + k (t - t_last)) (a leak): ``charge_pv_j`` is then its value at the last
    sample and ``charge_rate_per_s`` = k. ``temperature_k`` (the samples' gas temperatures
    [K], finite): the charge is referred to ``reference_temperature_k``. ``zero``: where the
    stroke reads zero (:data:`STROKE_ZEROS`); with ``calibration`` the static pressure is the
    mean of p + ``strut_force_n`` / A_2 over the samples (the damper and seal force at each
    [N]; None: none). ``drift_knot_s``: the drift is piecewise linear in time with knots this
    far apart from the newest sample back (a leak that starts or stops within the samples;
    ``charge_rate_per_s`` is then the mean rate over them) instead of linear."""
    if zero not in STROKE_ZEROS:
        raise ValueError(f"zero = {zero!r}: one of {', '.join(STROKE_ZEROS)}")
    area = strut.piston_area_m2
    r0 = strut.polytropic_index
    # samples on a stop carry no gas-law information: keep the travel inside both stops (from
    # the calibration, about the strokes' median: the static point is not known yet)
    centre = float(np.median(y[np.isfinite(y)])) if zero == "calibration" and np.isfinite(y).any() else 0.0
    keep = np.isfinite(y) & np.isfinite(p) & (np.abs(y - centre) < 0.95 * strut.limit_travel_m)
    drift = time_s is not None
    tau = (np.asarray(time_s, dtype=float)[keep] - float(np.max(np.asarray(time_s)[keep]))) if drift and keep.any() \
        else np.zeros(int(keep.sum()))
    basis = _drift_basis(tau, drift_knot_s) if drift else np.zeros((tau.size, 0))  # g = 1 + basis @ c
    n_drift = basis.shape[1]
    measured = temperature_k is not None
    ratio_t = np.asarray(temperature_k, dtype=float)[keep] / reference_temperature_k if measured else None
    force = np.zeros(int(keep.sum())) if strut_force_n is None else np.asarray(strut_force_n, dtype=float)[keep]
    if ratio_t is not None and not np.isfinite(ratio_t).all():
        raise ValueError(f"{corner}: non-finite gas temperatures among the samples")
    y, p = y[keep] - centre, p[keep]  # with the calibration zero: about the strokes' median (the fit's start is there)
    if y.size < 50:
        raise ValueError(f"{corner}: {y.size} usable pressure/stroke samples (need at least 50)")
    # does the pressure follow the stroke? (about a straight line in sample order: a strut
    # sagging over the samples, a leak read from a fixed zero, is no motion of the ride)
    order = np.arange(y.size, dtype=float)
    yd = y - np.polyval(np.polyfit(order, y, 1), order)
    pd = p - np.polyval(np.polyfit(order, p, 1), order)
    r2 = float(np.corrcoef(yd, pd)[0, 1] ** 2) if np.std(yd) > 0 and np.std(pd) > 0 else 0.0
    if np.std(yd) < 1e-5 or not r2 >= MIN_MOTION_R2:
        raise NoMotion(f"{corner}: the pressure does not follow the stroke (a straight line explains {r2:.1%} of its "
                       f"variance, at least {MIN_MOTION_R2:.0%} needed; stroke std {np.std(yd) * 1e3:.3f} mm): no motion "
                       f"beyond sensor noise to fit the gas spring to", r2, float(np.std(yd)))
    slope = float(np.polyfit(yd, pd, 1)[0])  # the gas spring's slope, from the ride's motion (a drift taken off)
    pb0 = float(np.mean(p) - slope * np.mean(y))
    pv0 = r0 * pb0**2 * area / max(slope, 1e3)
    mean_ratio = float(np.mean(ratio_t)) if ratio_t is not None else 1.0
    if ratio_t is not None:  # start at the reference temperature
        pb0, pv0 = (pb0 / mean_ratio**r0, pv0 / mean_ratio**r0) if zero == "calibration" else (pb0, pv0 / mean_ratio)
    scale = float(np.std(p)) or 1.0
    k_at = 2 + int(fit_index)
    calibration = zero == "calibration"

    def parts(theta: np.ndarray) -> tuple[float, float, float, np.ndarray]:
        return (math.exp(theta[0]), math.exp(theta[1]), (theta[2] if fit_index else r0), theta[k_at : k_at + n_drift])

    def drifted(c: np.ndarray) -> np.ndarray:
        return np.maximum(1.0 + basis @ c, 1e-3)

    def growth(c: np.ndarray) -> np.ndarray:
        g = drifted(c)
        return g * ratio_t if ratio_t is not None else g

    def resid(theta: np.ndarray) -> np.ndarray:
        pb, pv, r, c = parts(theta)
        g = growth(c)
        if calibration:
            return (gas_pressure(y, pb, pv, r, area) * g**r - p) / scale
        return (gas_pressure(y, pb, pv * g, r, area) - p) / scale

    def jac(theta: np.ndarray) -> np.ndarray:
        pb, pv, r, c = parts(theta)
        grow = drifted(c)
        g = growth(c)
        s = area * pb * y / (pv if calibration else pv * g)
        u = np.maximum(1.0 - s, 1e-6)
        model = pb * u ** (-r) * (g**r if calibration else 1.0)
        cols = [model * (1.0 + r * s / u), -model * r * s / u]
        if fit_index:
            cols.append(model * (np.log(g) - np.log(u)) if calibration else -model * np.log(u))
        for j in range(n_drift):
            b = basis[:, j]
            cols.append(model * r * b / grow if calibration else -model * r * s / u * b / grow)
        return np.stack(cols, axis=1) / scale

    try:
        theta0 = np.array([math.log(pb0), math.log(pv0)] + ([r0] if fit_index else []) + [0.0] * n_drift)
        sol = least_squares(resid, theta0, jac=jac, method="lm", xtol=1e-12, ftol=1e-12)
        J, res = jac(sol.x) * scale, resid(sol.x) * scale
        cov = hac_covariance(J, res, lag)
        pb, pv, r, k = parts(sol.x)
    except (OverflowError, ValueError, FloatingPointError, np.linalg.LinAlgError) as exc:
        raise ValueError(f"{corner}: the gas-spring fit diverged ({type(exc).__name__}: {exc})") from None
    sd = np.sqrt(np.diag(cov))
    if not (np.isfinite(sd).all() and math.isfinite(pb) and math.isfinite(pv)):
        raise ValueError(f"{corner}: the gas-spring fit gave no finite estimate (p_b {pb:.4g} Pa, p_a V_a {pv:.4g} J)")
    temperature = mean_ratio * reference_temperature_k if measured else math.nan
    rate = None
    if drift:  # the mean rate over the samples: g(first) = 1 + rate * tau(first)
        first = int(np.argmin(tau))
        w = basis[first] / tau[first] if tau[first] < 0 else np.zeros(n_drift)
        block = cov[k_at : k_at + n_drift, k_at : k_at + n_drift]
        rate = Estimate(float(w @ k), float(np.sqrt(max(float(w @ block @ w), 0.0))))
    index = Estimate(r, float(sd[2]) if fit_index else 0.0)
    rms, noise = float(np.sqrt(np.mean(res**2))), white_noise(res)
    if calibration:
        idx = [0, 1] + ([2] if fit_index else [])
        curve_cov = np.zeros((3, 3))
        curve_cov[np.ix_(range(len(idx)), range(len(idx)))] = cov[np.ix_(idx, idx)]
        curve = _Curve(np.array([sol.x[0], sol.x[1], r]), curve_cov, mean_ratio, area, centre)
        pb_static = static_pressure(p + force / area, STATIC_LOAD_LAG * lag)
        fit = StrutFit(corner, pb_static, Estimate(math.nan, math.nan), index, int(y.size), rms, fit_index, noise, rate,
                       None, temperature, reference_temperature_k, zero, None, curve)
        return _place(fit, curve, pb_static)
    ref = Estimate(pv, pv * sd[1])
    return StrutFit(corner, Estimate(pb, pb * sd[0]), Estimate(pv * mean_ratio, pv * mean_ratio * sd[1]), index,
                    int(y.size), rms, fit_index, noise, rate, ref, temperature, reference_temperature_k, zero)


def _drift_basis(tau: np.ndarray, knot_s: float | None) -> np.ndarray:
    """(n, m) the drift's basis over the samples' times ``tau`` (<= 0, the newest at 0): tau itself
    (linear), or with ``knot_s`` the hat functions of knots every ``knot_s`` back from 0 (the
    charge's relative change at each knot; 0 at the newest sample; constant before the oldest knot)."""
    if knot_s is None:
        return tau[:, None]
    span = float(-tau.min()) if tau.size else 0.0
    m = max(1, int(math.ceil(span / knot_s - 1e-9)))
    knots = -knot_s * np.arange(m + 1)  # 0, -k, -2k, ...: knot 0 is the newest sample's
    out = np.empty((tau.size, m))
    for j in range(1, m + 1):
        unit = np.zeros(m + 1)
        unit[j] = 1.0
        out[:, j - 1] = np.interp(tau, knots[::-1], unit[::-1])  # (np.interp holds the ends)
    return out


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
    e = p - mean
    n, lag = e.size, min(lag, e.size - 1)
    # hac_covariance of a mean (one column of ones), its autocovariances through the FFT
    size = 1 << (2 * n - 1).bit_length()  # zero-padded past 2n: no wrap-around
    spectrum = np.fft.rfft(e, size)
    acov = np.fft.irfft(spectrum * np.conj(spectrum), size)[: lag + 1]
    weights = 1.0 - np.arange(1, lag + 1) / (lag + 1.0)
    meat = acov[0] + 2.0 * float(np.sum(weights * acov[1:]))
    return Estimate(mean, float(np.sqrt(max(meat, 0.0) / n**2 * (n / max(n - 1, 1)))))


def orifice_force(v: np.ndarray, d: float, strut: StrutGeometry) -> tuple[np.ndarray, np.ndarray]:
    """Damper force of paper eq. 14 at rates v for orifice diameter d, and its derivative in ln d."""
    cda = strut.discharge_coefficient * math.pi / 4.0 * d * d
    valve = strut.check_valve_coefficient * strut.check_valve_area_m2
    half = 0.5 * strut.oil_density_kg_m3 * strut.annulus_area_m2**3
    flow = np.where(v >= 0.0, cda + valve, cda)
    k = half / flow**2
    f = k * v * np.abs(v)
    return f, -4.0 * f * cda / flow


def smooth_sign(v: np.ndarray, scale_m_s: float) -> np.ndarray:
    """The seal friction's sign of the strut law (hp_sim.model.strut_law): q / sqrt(1 + q^2), q = v / scale."""
    q = np.clip(np.asarray(v, dtype=float) / scale_m_s, -1e6, 1e6)
    return q / np.sqrt(1.0 + q * q)


def _cubic_slopes(window: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Weights (per sample of a window) of the least-squares cubic's slope over ``window``
    samples one sample apart: at its centre (window,), and at the first and the last
    window // 2 samples of a window at the signal's start and end (window // 2, window) each."""
    j = np.arange(window, dtype=float)
    fit = np.linalg.pinv(np.vander(j - window // 2, 4, increasing=True))  # (4, window): the cubic's coefficients
    slope_at = np.vander(j - window // 2, 3, increasing=True) * np.array([1.0, 2.0, 3.0])  # d/dx of 1, x, x^2, x^3
    m = window // 2
    return fit[1], slope_at[:m] @ fit[1:], slope_at[window - m:] @ fit[1:]


def savgol_slope(x: np.ndarray, window: int, rate_hz: float) -> np.ndarray:
    """The Savitzky-Golay derivative of ``x`` (n,) or (n, k) along its first axis: the slope of
    the cubic fitted by least squares over ``window`` (odd) samples about each sample, and at
    the first and last window // 2 samples that of the cubic fitted to the first or last
    window (as scipy.signal.savgol_filter(x, window, 3, deriv=1, mode="interp") gives; that
    module takes a second to import, which every node and CLI that fits would wait for)."""
    x = np.asarray(x, dtype=float)
    if window % 2 != 1 or window < 5 or x.shape[0] < window:
        raise ValueError(f"window = {window}: an odd number of samples, at least 5 and at most {x.shape[0]}")
    centre, first, last = _cubic_slopes(window)
    m = window // 2
    out = np.empty_like(x)
    out[m : x.shape[0] - m] = np.lib.stride_tricks.sliding_window_view(x, window, axis=0) @ centre  # (the window axis is last)
    out[:m] = np.tensordot(first, x[:window], axes=(1, 0))
    out[x.shape[0] - m :] = np.tensordot(last, x[x.shape[0] - window :], axes=(1, 0))
    return out * rate_hz


def strut_rates(stroke: np.ndarray, ok: np.ndarray, rate_hz: float, window: int) -> tuple[np.ndarray, np.ndarray]:
    """(rates (n, k) [m/s], usable (n,)): the strokes' Savitzky-Golay derivative (cubic over
    ``window`` samples, :func:`savgol_slope`) and where its whole window was valid."""
    filled = np.where(ok[:, None], stroke, 0.0) if stroke.ndim == 2 else np.where(ok, stroke, 0.0)
    v = savgol_slope(filled, window, rate_hz)
    bad = np.convolve((~ok).astype(float), np.ones(window), mode="same") > 0
    return v, ~bad


def strut_force(v: np.ndarray, orifice_m: float, friction_n: float, strut: StrutGeometry) -> np.ndarray:
    """The damper and seal force at rates ``v`` [N] (the mean strut force is the static load:
    this is what the gas force misses of it)."""
    f, _ = orifice_force(v, orifice_m, strut)
    return f + friction_n * smooth_sign(v, strut.seal_friction_velocity_m_s)


#: The seal frictions are kept in the heave fit when their Wald statistic exceeds this (the
#: chi-square quantile of 4 degrees of freedom at 0.999) and one of them exceeds
#: :data:`FRICTION_MIN_N`: else they are taken as zero, since the friction's regressor (the
#: smooth sign of a noisy, smoothed rate) and the damper's trade up to about 100 N between them
#: on a frictionless strut (significant over a long log), which would bias D_d beyond its interval.
FRICTION_WALD_LIMIT = 18.47
FRICTION_MIN_N = 250.0
#: A heave fit whose orifice leaves the nominal diameter by more than this factor (either way)
#: has diverged: the window's strut rates did not determine the damping (ValueError).
ORIFICE_FIT_RANGE = 10.0


class UndeterminedDamping(ValueError):
    """The heave fit ran off: the window's motion does not determine the damping."""


@dataclass(frozen=True)
class DampingFit:
    orifice_m: tuple[Estimate, Estimate, Estimate, Estimate]
    offset_n: Estimate
    n_samples: int
    rms_n: float
    window: int
    #: each strut's seal friction [N] as fitted, when asked for (see ``friction_used``)
    friction_n: tuple[Estimate, Estimate, Estimate, Estimate] | None = None
    #: whether the orifices are those of the fit with friction (it was significant: ``friction_wald``
    #: above :data:`FRICTION_WALD_LIMIT`); else of the fit without, and the seals count as frictionless
    friction_used: bool = False
    friction_wald: float = math.nan

    @property
    def seal_friction_n(self) -> list[float]:
        """The seal frictions the estimates use [N] (0 where not used, never negative)."""
        if self.friction_n is None or not self.friction_used:
            return [0.0] * 4
        return [max(0.0, e.value) for e in self.friction_n]


def fit_damping(pressure: np.ndarray, stroke: np.ndarray, accel_z: np.ndarray, ok: np.ndarray, rate_hz: float,
                sprung_mass_kg: float, strut: StrutGeometry, d0: np.ndarray, *, lag: int = 50,
                window_s: float = 0.02, friction: bool = True) -> DampingFit:
    """Heave-equation fit of the four orifice diameters and (``friction``) seal frictions (see
    module doc); arrays (n, 4), (n, 4), (n,) on a uniform time base with mask ``ok``; ``d0`` the
    starting diameters [m].

    The strut rates come from a smoothing derivative, and the damper law is nonlinear in them,
    so the smoothing biases D_d slightly; the fit is repeated with a window 1.6 times longer and
    the change is added (in quadrature) to each standard error as the method's own uncertainty."""
    w = max(5, int(round(window_s * rate_hz)) | 1)
    w_wide = int(1.6 * w) | 1

    rates: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def fit(width: int, with_friction: bool) -> DampingFit:
        if width not in rates:
            rates[width] = strut_rates(stroke, ok, rate_hz, width)
        return _fit_damping(pressure, stroke, accel_z, ok, rate_hz, sprung_mass_kg, strut, d0, lag, width, with_friction,
                            rates[width])

    try:
        first = fit(w, friction)
    except UndeterminedDamping:
        if not friction:
            raise
        # the window's rates cannot tell the seal friction from the damper apart (one runs off
        # while the other takes its force): the damper alone, as without friction
        friction = False
        first = fit(w, False)
    fs = None
    wald = math.nan
    used = False
    if friction and first.friction_n is not None:  # kept when significant (its test on the first window's fit)
        wald = float(sum((e.value / e.std) ** 2 for e in first.friction_n if e.std > 0))
        used = wald > FRICTION_WALD_LIMIT and max(e.value for e in first.friction_n) > FRICTION_MIN_N
        if used:
            wide = fit(w_wide, True)
            assert wide.friction_n is not None
            fs = tuple(Estimate(a.value, math.hypot(a.std, a.value - b.value)) for a, b in zip(first.friction_n, wide.friction_n))
        else:
            fs = first.friction_n
            first, wide = fit(w, False), fit(w_wide, False)
    else:
        wide = fit(w_wide, False)
    ds = tuple(Estimate(a.value, math.hypot(a.std, a.value - b.value)) for a, b in zip(first.orifice_m, wide.orifice_m))
    return DampingFit(ds, first.offset_n, first.n_samples, first.rms_n, w, fs,  # type: ignore[arg-type]
                      friction_used=bool(friction and fs is not None and used), friction_wald=wald)


def _fit_damping(pressure: np.ndarray, stroke: np.ndarray, accel_z: np.ndarray, ok: np.ndarray, rate_hz: float,
                 sprung_mass_kg: float, strut: StrutGeometry, d0: np.ndarray, lag: int, w: int,
                 friction: bool, rates: tuple[np.ndarray, np.ndarray]) -> DampingFit:
    v, whole = rates  # the strokes' rates over this window (strut_rates)
    # a sample is usable when its whole filter window was valid and no strut is near a stop
    # (about its median: with the calibration zero the static point is off the sensor's zero)
    centre = np.nanmedian(np.where(ok[:, None], stroke, np.nan), axis=0)
    use = whole & (np.abs(stroke - centre) < 0.9 * strut.limit_travel_m).all(axis=1) & np.isfinite(accel_z)
    lhs = sprung_mass_kg * accel_z[use] - strut.piston_area_m2 * pressure[use].sum(axis=1)
    v = v[use]
    if lhs.size < 100:
        raise ValueError(f"{lhs.size} usable samples for the heave equation (need at least 100)")
    scale = float(np.std(lhs)) or 1.0
    signs = smooth_sign(v, strut.seal_friction_velocity_m_s) if friction else None
    n_par = 5 + (4 if friction else 0)

    def model(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        f = np.full(lhs.size, theta[4] * 1e3)
        jcols = []
        for i in range(4):
            fi, dfi = orifice_force(v[:, i], float(np.exp(theta[i])), strut)
            f += fi
            jcols.append(dfi)
        jcols.append(np.full(lhs.size, 1e3))
        if signs is not None:
            for i in range(4):
                f += theta[5 + i] * 1e3 * signs[:, i]
                jcols.append(signs[:, i] * 1e3)
        return f, np.stack(jcols, axis=1)

    theta0 = np.concatenate([np.log(d0), [float(np.mean(lhs)) / 1e3], np.zeros(n_par - 5)])
    with np.errstate(over="ignore", invalid="ignore"):  # (a step to an absurd diameter: caught below)
        sol = least_squares(lambda th: (lhs - model(th)[0]) / scale, theta0, jac=lambda th: -model(th)[1] / scale,
                            method="lm", xtol=1e-12, ftol=1e-12)
        f, J = model(sol.x)
        res = lhs - f
        cov = hac_covariance(J, res, lag)
        sd = np.sqrt(np.diag(cov))
    if not (np.all(np.isfinite(sol.x)) and np.all(np.isfinite(sd))
            and np.all(np.abs(sol.x[:4] - np.log(d0)) < math.log(ORIFICE_FIT_RANGE))):
        raise UndeterminedDamping("the heave equation's fit diverged (orifice diameters "
                         f"{', '.join(f'{float(np.exp(t)) * 1e3:.3g}' for t in sol.x[:4])} mm, nominal within a factor "
                         f"{ORIFICE_FIT_RANGE:g}): the window's motion does not determine the damping")
    ds = tuple(Estimate(math.exp(sol.x[i]), math.exp(sol.x[i]) * sd[i]) for i in range(4))
    fs = tuple(Estimate(float(sol.x[5 + i] * 1e3), float(sd[5 + i] * 1e3)) for i in range(4)) if friction else None
    return DampingFit(ds, Estimate(sol.x[4] * 1e3, sd[4] * 1e3), int(lhs.size), float(np.sqrt(np.mean(res**2))), w,  # type: ignore[arg-type]
                      fs)  # type: ignore[arg-type]
