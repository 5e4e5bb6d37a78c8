"""Real-coded elitist genetic algorithm (Deb's operators).

Each generation builds ``n`` offspring (``n = pop_size`` except for the last,
truncated generation) from the current population:

* binary tournament selection (``tournament`` contestants, drawn with
  replacement; the fitter wins, the first drawn on a tie);
* simulated binary crossover, SBX (Deb & Agrawal 1995), applied to a pair with
  probability ``p_crossover``, then to each variable with probability 1/2,
  distribution index ``eta_c``; children are clipped into the bounds;
* polynomial mutation (Deb & Goyal 1996, the bounded form used in NSGA-II) of
  each variable with probability ``p_mutation`` (default 1/D), distribution
  index ``eta_m``; the bounded form never leaves the box.

Survival (elitism): the ``elites`` best parents always survive; the remaining
``pop_size - elites`` slots are filled with the offspring, best first, and,
when a truncated generation has too few offspring, with the next best parents.
So the best fitness of the population never gets worse.

Defaults are the usual ones for real-coded GAs: tournament 2, p_c = 0.9,
eta_c = 15, p_m = 1/D, eta_m = 20, 2 elites.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from .base import Optimizer, OptimizerInputError, clip_to_bounds

__all__ = ["GAParams", "GA", "tournament_select", "sbx_crossover", "polynomial_mutation", "ga_offspring", "elitist_survival"]


@dataclass(frozen=True)
class GAParams:
    """GA parameters.

    Attributes:
        tournament: contestants per tournament, >= 1.
        p_crossover: probability that a parent pair is recombined, in [0, 1].
        eta_c: SBX distribution index, >= 0 (larger -> children nearer the parents).
        p_mutation: per-variable mutation probability in [0, 1]; None -> 1/D.
        eta_m: polynomial-mutation distribution index, >= 0.
        elites: parents that always survive, >= 0 (must be < pop_size).
    """

    tournament: int = 2
    p_crossover: float = 0.9
    eta_c: float = 15.0
    p_mutation: float | None = None
    eta_m: float = 20.0
    elites: int = 2

    def __post_init__(self) -> None:
        if isinstance(self.tournament, bool) or not isinstance(self.tournament, int) or self.tournament < 1:
            raise OptimizerInputError(f"GA tournament: must be an integer >= 1, got {self.tournament!r}")
        if isinstance(self.elites, bool) or not isinstance(self.elites, int) or self.elites < 0:
            raise OptimizerInputError(f"GA elites: must be an integer >= 0, got {self.elites!r}")
        for name in ("p_crossover", "p_mutation"):
            v = getattr(self, name)
            if v is None and name == "p_mutation":
                continue
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and 0.0 <= v <= 1.0):
                raise OptimizerInputError(f"GA {name}: must be a probability in [0, 1], got {v!r}")
        for name in ("eta_c", "eta_m"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v >= 0.0):
                raise OptimizerInputError(f"GA {name}: must be a finite number >= 0, got {v!r}")


def tournament_select(f: np.ndarray, k: int, size: int, rng: np.random.Generator) -> np.ndarray:
    """Indices of ``k`` winners of ``size``-way tournaments on fitness ``f`` (lower wins)."""
    contestants = rng.integers(0, f.size, size=(k, size))
    winner_col = np.argmin(f[contestants], axis=1)  # first drawn wins a tie
    return contestants[np.arange(k), winner_col]


def sbx_crossover(p1: np.ndarray, p2: np.ndarray, eta_c: float, p_c: float, lb: np.ndarray, ub: np.ndarray,
                  rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """SBX children of parent rows p1, p2 (m, D), clipped into [lb, ub]."""
    m, D = p1.shape
    u = rng.random((m, D))
    pair = rng.random((m,)) < p_c
    var = rng.random((m, D)) < 0.5
    beta = np.where(u <= 0.5, (2.0 * u) ** (1.0 / (eta_c + 1.0)), (1.0 / (2.0 * (1.0 - u))) ** (1.0 / (eta_c + 1.0)))
    apply = pair[:, None] & var
    c1 = np.where(apply, 0.5 * ((1.0 + beta) * p1 + (1.0 - beta) * p2), p1)
    c2 = np.where(apply, 0.5 * ((1.0 - beta) * p1 + (1.0 + beta) * p2), p2)
    return clip_to_bounds(c1, lb, ub), clip_to_bounds(c2, lb, ub)


def polynomial_mutation(X: np.ndarray, eta_m: float, p_m: float, lb: np.ndarray, ub: np.ndarray,
                        rng: np.random.Generator) -> np.ndarray:
    """Bounded polynomial mutation of each entry of X (m, D) with probability p_m."""
    span = ub - lb
    u = rng.random(X.shape)
    mutate = rng.random(X.shape) < p_m
    d1 = (X - lb) / span
    d2 = (ub - X) / span
    p = 1.0 / (eta_m + 1.0)
    lo = (2.0 * u + (1.0 - 2.0 * u) * (1.0 - d1) ** (eta_m + 1.0)) ** p - 1.0
    hi = 1.0 - (2.0 * (1.0 - u) + 2.0 * (u - 0.5) * (1.0 - d2) ** (eta_m + 1.0)) ** p
    dq = np.where(u < 0.5, lo, hi)
    return clip_to_bounds(np.where(mutate, X + dq * span, X), lb, ub)


def ga_offspring(X: np.ndarray, f: np.ndarray, n: int, params: GAParams, lb: np.ndarray, ub: np.ndarray,
                 rng: np.random.Generator) -> np.ndarray:
    """``n`` offspring (n, D) of population X (N, D) with fitness f (N,)."""
    D = X.shape[1]
    pairs = (n + 1) // 2
    idx = tournament_select(f, 2 * pairs, params.tournament, rng)
    c1, c2 = sbx_crossover(X[idx[:pairs]], X[idx[pairs:]], params.eta_c, params.p_crossover, lb, ub, rng)
    children = np.empty((2 * pairs, D))
    children[0::2], children[1::2] = c1, c2
    p_m = 1.0 / D if params.p_mutation is None else params.p_mutation
    return polynomial_mutation(children[:n], params.eta_m, p_m, lb, ub, rng)


def elitist_survival(X: np.ndarray, f: np.ndarray, Xo: np.ndarray, fo: np.ndarray, elites: int
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Next population (N rows): ``elites`` best parents, then offspring best first,
    then the next best parents if slots remain. Stable sorts, so ties keep order."""
    N = X.shape[0]
    e = min(elites, N)
    po = np.argsort(f, kind="stable")
    oo = np.argsort(fo, kind="stable")
    take_o = oo[: N - e]
    rest = N - e - take_o.size
    parents = po[: e + rest]
    Xn = np.concatenate([X[parents[:e]], Xo[take_o], X[parents[e:]]])
    fn = np.concatenate([f[parents[:e]], fo[take_o], f[parents[e:]]])
    return Xn, fn


class GA(Optimizer):
    """Real-coded elitist GA, ask/tell; parameters in :class:`GAParams`."""

    name: ClassVar[str] = "ga"
    Params: ClassVar[type] = GAParams
    min_pop_size: ClassVar[int] = 2

    params: GAParams

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        if self.params.elites >= self.pop_size:
            raise OptimizerInputError(f"GA elites: must be < pop_size ({self.pop_size}), got {self.params.elites}")

    def _init_state(self) -> None:
        pass

    def _propose(self, n: int) -> np.ndarray:
        return ga_offspring(self.X, self.f, n, self.params, self.lb, self.ub, self.rng)

    def _accept(self, X: np.ndarray, f: np.ndarray) -> None:
        self.X, self.f = elitist_survival(self.X, self.f, X, f, self.params.elites)

    def _get_state(self) -> dict[str, Any]:
        return {}

    def _set_state(self, state: dict[str, Any]) -> None:
        pass
