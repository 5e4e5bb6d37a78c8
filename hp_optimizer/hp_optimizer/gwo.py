"""Grey wolf optimiser (Mirjalili, Mirjalili & Lewis, Adv. Eng. Software 69, 2014).

The three best points found so far lead the pack: alpha, beta, delta. Every
wolf X moves to the mean of three points, one per leader P:

    A = 2 a r1 - a,  C = 2 r2,  D = |C * P - X|,  X_P = P - A * D,
    X <- (X_alpha + X_beta + X_delta) / 3

with r1, r2 ~ U(0,1)^D drawn afresh for every wolf and leader, and
a = 2 (1 - t / T_max) falling linearly from 2 to 0 over the evaluation budget
(t = evaluations spent after the initial population at the start of the
generation). New positions are clipped into the box and always replace the old
ones (no elitism in the pack itself; the leaders keep the best).

Leaders are the three best of (previous leaders U evaluated batch), a stable
ranking. (The authors' reference program compares each new wolf with the
stored leader scores one at a time and does not demote the old alpha to beta
when a better one appears; the ranking here keeps the three best, as the paper
describes.) GWO has no tunable parameter beyond the population size.

GWO is drawn towards the origin (the mean of three leader-centred points with
|A| < 1 contracts), which flatters it on functions centred at 0; test it on
shifted ones.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from .base import Optimizer, clip_to_bounds

__all__ = ["GWOParams", "GWO", "gwo_a", "gwo_move", "gwo_leaders"]


@dataclass(frozen=True)
class GWOParams:
    """GWO has no parameters besides the population size and budget."""


def gwo_a(t: float, t_max: float) -> float:
    """a = 2 (1 - t / T_max): 2 at the start, 0 at the end of the budget."""
    return 2.0 * (1.0 - t / t_max)


def gwo_move(X: np.ndarray, leaders: np.ndarray, a: float, lb: np.ndarray, ub: np.ndarray,
             rng: np.random.Generator) -> np.ndarray:
    """New positions (n, D) of the wolves X (n, D) led by ``leaders`` (3, D)."""
    n, D = X.shape
    acc = np.zeros((n, D))
    for P in leaders:
        r1 = rng.random((n, D))
        r2 = rng.random((n, D))
        A = 2.0 * a * r1 - a
        C = 2.0 * r2
        acc += P - A * np.abs(C * P - X)
    return clip_to_bounds(acc / 3.0, lb, ub)


def gwo_leaders(lx: np.ndarray, lf: np.ndarray, X: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Three best of previous leaders (lx (k, D), lf (k,)) and the batch (X, f), stable."""
    allx = np.concatenate([lx, X])
    allf = np.concatenate([lf, f])
    order = np.argsort(allf, kind="stable")[:3]
    return allx[order].copy(), allf[order].copy()


class GWO(Optimizer):
    """Grey wolf optimiser, ask/tell."""

    name: ClassVar[str] = "gwo"
    Params: ClassVar[type] = GWOParams
    min_pop_size: ClassVar[int] = 3

    def _init_state(self) -> None:
        self.leaders_x, self.leaders_f = gwo_leaders(np.empty((0, self.dim)), np.empty(0), self.X, self.f)

    def _propose(self, n: int) -> np.ndarray:
        return gwo_move(self.X[:n], self.leaders_x, gwo_a(self.t, self.t_max), self.lb, self.ub, self.rng)

    def _accept(self, X: np.ndarray, f: np.ndarray) -> None:
        n = X.shape[0]
        self.X[:n] = X
        self.f[:n] = f
        self.leaders_x, self.leaders_f = gwo_leaders(self.leaders_x, self.leaders_f, X, f)

    def _get_state(self) -> dict[str, Any]:
        return {"leaders_x": self.leaders_x.copy(), "leaders_f": self.leaders_f.copy()}

    def _set_state(self, state: dict[str, Any]) -> None:
        self.leaders_x = np.asarray(state["leaders_x"], dtype=float).reshape(3, self.dim)
        self.leaders_f = np.asarray(state["leaders_f"], dtype=float)
