"""Particle swarm optimisation with a linearly decreasing inertia weight.

Global-best PSO of Shi & Eberhart (1998):

    v <- w v + c1 r1 (p_best - x) + c2 r2 (g_best - x),   r1, r2 ~ U(0,1)^D
    x <- x + v

with the inertia weight falling linearly from ``w_start`` = 0.9 to ``w_end`` = 0.4
over the evaluation budget (w = w_start - (w_start - w_end) t / T_max, t the
evaluations spent after the initial population at the start of the generation)
and c1 = c2 = 2. Each velocity component is clamped to
|v_j| <= ``v_max_fraction`` * (ub_j - lb_j) (default 0.2). Initial velocities are
uniform in that range. A position leaving the box is clipped onto the bound and
that velocity component is set to 0 (absorbing wall). g_best is the best point
evaluated so far, p_best each particle's own best.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from .base import Optimizer, OptimizerInputError

__all__ = ["PSOParams", "PSO", "pso_inertia", "pso_move"]


@dataclass(frozen=True)
class PSOParams:
    """PSO parameters.

    Attributes:
        w_start, w_end: inertia weight at the start and the end of the budget.
        c1: cognitive acceleration (towards the particle's own best), >= 0.
        c2: social acceleration (towards the swarm's best), >= 0.
        v_max_fraction: velocity clamp as a fraction of each variable's range, > 0.
    """

    w_start: float = 0.9
    w_end: float = 0.4
    c1: float = 2.0
    c2: float = 2.0
    v_max_fraction: float = 0.2

    def __post_init__(self) -> None:
        for name in ("w_start", "w_end", "c1", "c2", "v_max_fraction"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v >= 0.0):
                raise OptimizerInputError(f"PSO {name}: must be a finite number >= 0, got {v!r}")
        if self.v_max_fraction <= 0.0:
            raise OptimizerInputError(f"PSO v_max_fraction: must be > 0, got {self.v_max_fraction!r}")


def pso_inertia(t: float, t_max: float, w_start: float = 0.9, w_end: float = 0.4) -> float:
    """Inertia weight after ``t`` of ``t_max`` evaluations (linear)."""
    return w_start - (w_start - w_end) * (t / t_max)


def pso_move(X: np.ndarray, V: np.ndarray, p_best: np.ndarray, g_best: np.ndarray, w: float,
             params: PSOParams, lb: np.ndarray, ub: np.ndarray, rng: np.random.Generator
             ) -> tuple[np.ndarray, np.ndarray]:
    """New positions and velocities (each (n, D)) of the particles X, V (n, D)."""
    n, D = X.shape
    v_max = params.v_max_fraction * (ub - lb)
    r1 = rng.random((n, D))
    r2 = rng.random((n, D))
    Vn = w * V + params.c1 * r1 * (p_best - X) + params.c2 * r2 * (g_best - X)
    Vn = np.clip(Vn, -v_max, v_max)
    Xn = X + Vn
    out = (Xn < lb) | (Xn > ub)
    Xn = np.minimum(np.maximum(Xn, lb), ub)
    Vn = np.where(out, 0.0, Vn)
    return Xn, Vn


class PSO(Optimizer):
    """Inertia-weight PSO, ask/tell; parameters in :class:`PSOParams`."""

    name: ClassVar[str] = "pso"
    Params: ClassVar[type] = PSOParams
    min_pop_size: ClassVar[int] = 1

    params: PSOParams

    def _init_state(self) -> None:
        v_max = self.params.v_max_fraction * (self.ub - self.lb)
        self._V_pending: np.ndarray | None = None
        self.V = -v_max + 2.0 * v_max * self.rng.random((self.pop_size, self.dim))
        self.p_best = self.X.copy()
        self.p_best_f = self.f.copy()
        k = int(np.argmin(self.f))
        self.g_best = self.X[k].copy()
        self.g_best_f = float(self.f[k])

    def _propose(self, n: int) -> np.ndarray:
        w = pso_inertia(self.t, self.t_max, self.params.w_start, self.params.w_end)
        Xn, Vn = pso_move(self.X[:n], self.V[:n], self.p_best[:n], self.g_best, w, self.params,
                          self.lb, self.ub, self.rng)
        self._V_pending = Vn
        return Xn

    def _accept(self, X: np.ndarray, f: np.ndarray) -> None:
        n = X.shape[0]
        self.X[:n] = X
        self.f[:n] = f
        self.V[:n] = self._V_pending
        self._V_pending = None
        better = f < self.p_best_f[:n]
        self.p_best[:n][better] = X[better]
        self.p_best_f[:n][better] = f[better]
        k = int(np.argmin(f))
        if f[k] < self.g_best_f:
            self.g_best_f = float(f[k])
            self.g_best = X[k].copy()

    def _get_state(self) -> dict[str, Any]:
        return {
            "V": self.V.copy(), "V_pending": None if self._V_pending is None else self._V_pending.copy(),
            "p_best": self.p_best.copy(), "p_best_f": self.p_best_f.copy(),
            "g_best": self.g_best.copy(), "g_best_f": self.g_best_f,
        }

    def _set_state(self, state: dict[str, Any]) -> None:
        self.V = np.asarray(state["V"], dtype=float)
        vp = state.get("V_pending")
        self._V_pending = None if vp is None else np.asarray(vp, dtype=float)
        self.p_best = np.asarray(state["p_best"], dtype=float)
        self.p_best_f = np.asarray(state["p_best_f"], dtype=float)
        self.g_best = np.asarray(state["g_best"], dtype=float)
        self.g_best_f = float(state["g_best_f"])
