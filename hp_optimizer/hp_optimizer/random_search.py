"""Uniform random search: the baseline every optimiser must beat.

Each generation draws ``n`` points uniformly in the box; row k replaces
population slot k (so the history's population fitness holds the latest sample
per slot). The best point ever evaluated is the result.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from .base import Optimizer, uniform_in_bounds

__all__ = ["RandomSearchParams", "RandomSearch"]


@dataclass(frozen=True)
class RandomSearchParams:
    """Random search has no parameters."""


class RandomSearch(Optimizer):
    """Uniform random sampling with the ask/tell protocol."""

    name: ClassVar[str] = "random"
    Params: ClassVar[type] = RandomSearchParams
    min_pop_size: ClassVar[int] = 1

    def _init_state(self) -> None:
        pass

    def _propose(self, n: int) -> np.ndarray:
        return uniform_in_bounds(self.rng, self.lb, self.ub, n)

    def _accept(self, X: np.ndarray, f: np.ndarray) -> None:
        n = X.shape[0]
        self.X[:n] = X
        self.f[:n] = f

    def _get_state(self) -> dict[str, Any]:
        return {}

    def _set_state(self, state: dict[str, Any]) -> None:
        pass
