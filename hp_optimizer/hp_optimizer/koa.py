"""Kepler Optimization Algorithm (Abdel-Basset et al., Knowledge-Based Systems 268, 2023).

Implemented with batch (synchronous) generations: every
candidate of a generation is built from the population, the Sun and the
control values at the start of that generation, then the whole batch is
evaluated and elitism (eq. 30) is applied slot by slot.

Notation follows the paper: N planets (``pop_size``), D variables, the Sun is the
best solution so far, ``t`` counts evaluations after the initial population
(0 ... T_max) with ``T_max = budget - pop_size``. Candidate i of a generation that
starts at ``t`` has evaluation index ``t_i = t + i`` (used by the sawtooth a_2).

Two behaviours, chosen by ``variant``:

``'code'`` (default) -- the authors' published MATLAB program, which produced the
    published results:

    * one variable holds both mu(t) and M of eq. (16): once a planet of a sweep
      takes the near-Sun velocity branch, every later planet of that sweep
      computes its vis-viva speed L (eq. 15) with that planet's M instead of
      mu(t). (Fg and the semi-major axis are computed before the sweep, with
      mu(t).) mu(t) is restored at the start of the next generation.
    * eq. (20) uses a scalar random number: M_ddot = r * (1 - rd) + rd.
    * boundary handling, per candidate: with probability 1/2 every violating
      coordinate is re-drawn uniformly in [lb, ub], otherwise the candidate is
      clipped.

``'paper'`` -- our reading of the paper's text: mu(t) from eq. (12) everywhere (no
    reuse), eq. (20) with a random vector (element-wise r_3 * (1 - r_4) + r_4), and,
    since the text gives no boundary rule, clipping only.

Guards the authors' code leaves open (both variants):

* non-finite fitness is +inf for ranking and elitism; inside the mass formulas
  it is replaced by the largest finite fitness of the population (the "worst"),
  so such a planet gets mass 0 and the formulas never see inf/NaN. If no
  fitness is finite, all are treated as equal.
* all fitnesses equal (Sigma = 0): each planet gets m_i = 1/N and the Sun
  MS_i = r / N (the uniform limit), instead of 0/0.
* min-max normalisation of a vector with zero range gives 0 for every entry.

KOA is invariant to f -> a f + b (a > 0) for the same seed: all fitness values
enter through ratios of differences, computed so that an exactly representable
affine map gives a bit-identical trajectory. It is not invariant to shifting x
(eq. 13b uses r*ub - lb).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from .base import Optimizer, OptimizerInputError, clip_to_bounds

__all__ = [
    "KOAParams",
    "KOA",
    "koa_mu",
    "koa_a2",
    "koa_masses",
    "minmax_normalise",
    "koa_candidates",
    "koa_speed_mu",
    "koa_handle_bounds",
]

EPS = float(np.finfo(float).eps)  # MATLAB's eps, used as in the authors' code
VARIANTS = ("code", "paper")


@dataclass(frozen=True)
class KOAParams:
    """KOA control parameters (defaults: the paper's and the study's values).

    Attributes:
        t_c: number of cycles of the sawtooth a_2 over the run (T_c, eq. 29), > 0.
        mu0: initial gravitational parameter mu_0 (eq. 12), > 0.
        gamma: decay rate of mu(t) (eq. 12), >= 0.
        variant: 'code' (authors' program, default) or 'paper' (the text).
    """

    t_c: float = 3.0
    mu0: float = 0.1
    gamma: float = 15.0
    variant: str = "code"

    def __post_init__(self) -> None:
        for name, lo, strict in (("t_c", 0.0, True), ("mu0", 0.0, True), ("gamma", 0.0, False)):
            v = getattr(self, name)
            ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            ok = ok and (v > lo if strict else v >= lo)
            if not ok:
                rel = ">" if strict else ">="
                raise OptimizerInputError(f"KOA {name}: must be a finite number {rel} {lo}, got {v!r}")
        if self.variant not in VARIANTS:
            raise OptimizerInputError(f"KOA variant: must be one of {VARIANTS}, got {self.variant!r}")


# ---------------------------------------------------------------------------
# pure building blocks
# ---------------------------------------------------------------------------


def koa_mu(t: Any, t_max: float, mu0: float = 0.1, gamma: float = 15.0) -> Any:
    """Gravitational parameter mu(t) = mu0 * exp(-gamma * t / T_max) (eq. 12)."""
    return mu0 * np.exp(-gamma * np.asarray(t, dtype=float) / t_max)


def koa_a2(t: Any, t_max: float, t_c: float = 3.0) -> Any:
    """Cyclic control a_2 = -1 - (t mod (T_max/T_c)) / (T_max/T_c) (eq. 29).

    Falls from -1 towards -2 and jumps back to -1 at the start of each of the
    T_c cycles of a run.
    """
    period = t_max / t_c
    return -1.0 - np.mod(np.asarray(t, dtype=float), period) / period


def _finite_standin(f: np.ndarray) -> np.ndarray:
    """Fitness with non-finite entries replaced by the largest finite one (0 if none)."""
    f = np.asarray(f, dtype=float)
    finite = np.isfinite(f)
    if finite.all():
        return f
    worst = float(np.max(f[finite])) if finite.any() else 0.0
    return np.where(finite, f, worst)


def koa_masses(fitness: np.ndarray, sun_fitness: float, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Masses of the Sun as seen by each planet and of each planet (eqs. 8, 9).

    With worst = max f and Sigma = sum_k (f_k - worst):
    MS_i = r_i * (f_S - worst) / Sigma, m_i = (f_i - worst) / Sigma.
    Both are >= 0, the m_i sum to 1 and the best planet is the heaviest.

    Args:
        fitness: (N,) population fitness; non-finite entries count as the worst.
        sun_fitness: fitness of the Sun (best so far); non-finite -> the worst.
        r: (N,) U(0,1) draws, one per planet.

    Returns:
        (MS, m), each (N,).
    """
    f = _finite_standin(fitness)
    worst = float(np.max(f))
    fs = float(sun_fitness)
    fs = fs if math.isfinite(fs) else worst
    d = f - worst  # <= 0
    total = float(np.sum(d))
    if total < 0.0:
        m = d / total
        ms = np.asarray(r, dtype=float) * ((fs - worst) / total)
    else:  # all equal: the uniform limit
        n = f.size
        m = np.full(n, 1.0 / n)
        ms = np.asarray(r, dtype=float) / n
    return ms, m


def minmax_normalise(v: np.ndarray) -> np.ndarray:
    """(v - min v) / (max v - min v) (eq. 24); all zeros when the range is 0."""
    v = np.asarray(v, dtype=float)
    lo, hi = float(np.min(v)), float(np.max(v))
    if hi > lo:
        return (v - lo) / (hi - lo)
    return np.zeros_like(v)


def _sign(u: np.ndarray) -> np.ndarray:
    """+1 where u < 0.5 else -1 (eq. 18)."""
    return np.where(u < 0.5, 1.0, -1.0)


def koa_candidates(
    X: np.ndarray,
    f: np.ndarray,
    sun_x: np.ndarray,
    sun_f: float,
    e: np.ndarray,
    T: np.ndarray,
    t: int,
    t_max: int,
    lb: np.ndarray,
    ub: np.ndarray,
    n: int,
    params: KOAParams,
    rng: np.random.Generator,
) -> np.ndarray:
    """One synchronous KOA generation: new positions for planets 0..n-1.

    Pure apart from consuming ``rng``. Every candidate is built from the
    generation's starting state (population ``X`` (N, D) with fitness ``f`` (N,),
    Sun ``sun_x``/``sun_f``, orbital eccentricities ``e`` (N,) and periods ``T``
    (N,)), at evaluation count ``t`` of ``t_max``. Returns (n, D) inside [lb, ub].
    Elitism (eq. 30) is the caller's job once the candidates are evaluated.
    """
    N, D = X.shape
    code = params.variant == "code"
    mu = float(koa_mu(t, t_max, params.mu0, params.gamma))

    # --- per-generation quantities over the whole population (step 2) ---
    R = np.sqrt(np.sum((sun_x - X) ** 2, axis=1))  # eq. 7
    MS, m = koa_masses(f, sun_f, rng.random((N,)))  # eqs. 8, 9
    Rn, MSn, mn = minmax_normalise(R), minmax_normalise(MS), minmax_normalise(m)  # eq. 24
    Fg = e * mu * (MSn * mn) / (Rn * Rn + EPS) + rng.random(N)  # eq. 6
    a1 = rng.random(N) * (T**2 * (mu * (MS + m) / (4.0 * math.pi**2))) ** (1.0 / 3.0)  # eq. 23

    # --- per-candidate draws (fixed order, all drawn whichever branch is taken) ---
    ti = t + np.arange(n)
    a2 = koa_a2(ti, t_max, params.t_c)  # eq. 29
    eta = (a2 - 1.0) * rng.random(n) + 1.0  # eq. 28
    ia = rng.integers(0, N, size=n)
    ib = rng.integers(0, N, size=n)
    rd = rng.random((n, D))
    r1 = rng.random(n)
    U1 = (rd < r1[:, None]).astype(float)  # eq. 21
    exploit = rng.random(n) < rng.random(n)  # "update the distance to the Sun" with prob. 1/2
    z_h = rng.standard_normal(n)
    F1 = _sign(rng.random(n))  # eq. 18
    U = (rd > rng.random((n, D))).astype(float)
    r_m = rng.random(n)  # eq. 16
    r_mv = rng.random(n)[:, None] if code else rng.random((n, D))  # eq. 20: scalar (code) / vector (paper)
    r_2x = rng.random(n)
    r_13a = rng.random((n, D))
    U2 = (rng.random(n) > rng.random(n)).astype(float)  # eq. 22
    r_13b_L = rng.random(n)
    r_13b = rng.random((n, D))
    r_13b_ub = rng.random(n)
    F2 = _sign(rng.random(n))  # eq. 18, escaping local optima
    z_esc = np.abs(rng.standard_normal(n))
    redraw = rng.random(n) < rng.random(n)
    redraw_val = rng.random((n, D))

    Xi = X[:n]
    Xa, Xb = X[ia], X[ib]
    Rn_i, R_i, ms_m = Rn[:n], R[:n], MS[:n] + m[:n]

    # --- exploitation: update the distance to the Sun (eqs. 26, 27) ---
    h = np.exp(-eta * z_h)[:, None]
    Xm = (Xi + sun_x + Xb) / 3.0
    X_exploit = Xi * U1 + (Xm + h * (Xm - Xa)) * (1.0 - U1)

    # --- velocity (eqs. 13-20) ---
    near = Rn_i < 0.5
    M_near = r_m * (1.0 - r1) + r1  # eq. 16
    mu_L = koa_speed_mu(mu, M_near, near & ~exploit, reuse=code)
    L = np.sqrt(mu_L * ms_m * np.abs(2.0 / (R_i + EPS) - 1.0 / (a1[:n] + EPS)))  # eq. 15
    span = ub - lb
    ell = (L * M_near)[:, None] * U  # eq. 14
    M_dd = r_mv * (1.0 - rd) + rd  # eq. 20
    ell_dd = L[:, None] * M_dd * (1.0 - U)  # eq. 19
    V_near = (
        ell * (2.0 * r_2x[:, None] * Xi - Xa)
        + ell_dd * (Xb - Xa)
        + ((1.0 - Rn_i) * F1)[:, None] * U1 * r_13a * span
    )  # eq. 13a
    V_far = (r_13b_L * L)[:, None] * (Xa - Xi) + ((1.0 - Rn_i) * F1 * U2)[:, None] * r_13b * (
        r_13b_ub[:, None] * ub - lb
    )  # eq. 13b
    V = np.where(near[:, None], V_near, V_far)
    X_move = Xi + V * F2[:, None] + (Fg[:n] + z_esc)[:, None] * U * (sun_x - Xi)  # eq. 25

    Xn = np.where(exploit[:, None], X_exploit, X_move)

    return koa_handle_bounds(Xn, lb, ub, redraw if code else np.zeros(n, dtype=bool), redraw_val)


def koa_speed_mu(mu: float, M_near: np.ndarray, took_near: np.ndarray, reuse: bool) -> np.ndarray:
    """The value each planet of a sweep uses as mu in the vis-viva speed L (eq. 15).

    Without reuse (paper) it is mu(t) for everyone. With reuse (the authors' code,
    where one variable holds mu(t) and M of eq. 16), planet i uses the M_near of
    the last planet j < i of the sweep that took the near-Sun velocity branch
    (``took_near[j]``), and mu(t) if there is none.
    """
    n = M_near.size
    if not reuse or n == 0:
        return np.full(n, float(mu))
    idx = np.where(took_near, np.arange(n), -1)
    last = np.maximum.accumulate(idx)
    prior = np.concatenate(([-1], last[:-1]))
    return np.where(prior >= 0, M_near[np.maximum(prior, 0)], float(mu))


def koa_handle_bounds(X: np.ndarray, lb: np.ndarray, ub: np.ndarray, redraw: np.ndarray,
                      redraw_val: np.ndarray) -> np.ndarray:
    """Bring candidates X (n, D) back into [lb, ub].

    Rows with ``redraw[i]`` re-draw each violating coordinate as
    lb + redraw_val * (ub - lb) (redraw_val ~ U(0,1), shape (n, D)); the other
    rows are clipped. (A non-finite coordinate, impossible from finite inputs,
    is re-drawn too.)
    """
    fresh = lb + redraw_val * (ub - lb)
    out = (X < lb) | (X > ub)
    X = np.where(redraw[:, None] & out, fresh, X)
    X = np.where(np.isfinite(X), X, fresh)
    return clip_to_bounds(X, lb, ub)


# ---------------------------------------------------------------------------
# the optimiser (state only)
# ---------------------------------------------------------------------------


class KOA(Optimizer):
    """Kepler Optimization Algorithm, ask/tell, batch generations.

    ``KOA(bounds, pop_size=20, rng=np.random.default_rng(seed), budget=1020,
    t_c=3, mu0=0.1, gamma=15, variant='code')``; see the module docstring for
    the two variants and the guards. State: population and fitness, Sun,
    eccentricities e_i = r and periods T_i = |z| drawn once per run.
    """

    name: ClassVar[str] = "koa"
    Params: ClassVar[type] = KOAParams
    min_pop_size: ClassVar[int] = 2

    params: KOAParams

    def _init_state(self) -> None:
        self.e = self.rng.random(self.pop_size)  # eq. 4
        self.T = np.abs(self.rng.standard_normal(self.pop_size))  # eq. 5
        k = int(np.argmin(self.f))
        self.sun_x = self.X[k].copy()
        self.sun_f = float(self.f[k])

    def _propose(self, n: int) -> np.ndarray:
        return koa_candidates(
            self.X, self.f, self.sun_x, self.sun_f, self.e, self.T,
            self.t, self.t_max, self.lb, self.ub, n, self.params, self.rng,
        )

    def _accept(self, X: np.ndarray, f: np.ndarray) -> None:
        n = X.shape[0]
        better = f < self.f[:n]  # eq. 30
        self.X[:n][better] = X[better]
        self.f[:n][better] = f[better]
        k = int(np.argmin(self.f))
        if self.f[k] < self.sun_f:
            self.sun_f = float(self.f[k])
            self.sun_x = self.X[k].copy()

    def _get_state(self) -> dict[str, Any]:
        return {"e": self.e.copy(), "T": self.T.copy(), "sun_x": self.sun_x.copy(), "sun_f": self.sun_f}

    def _set_state(self, state: dict[str, Any]) -> None:
        self.e = np.asarray(state["e"], dtype=float)
        self.T = np.asarray(state["T"], dtype=float)
        self.sun_x = np.asarray(state["sun_x"], dtype=float)
        self.sun_f = float(state["sun_f"])
