"""Algorithm registry, the :func:`minimize` driver and checkpoint loading.

``minimize(objective, bounds, algorithm, budget, seed)`` runs any registered
optimiser on a *batch* objective ``f(X (n, D)) -> (n,)``::

    from hp_optimizer.optimize import minimize
    res = minimize(f, bounds, "koa", budget=1020, seed=0)
    res.x_best, res.f_best, res.history.best_fitness
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .base import Optimizer, OptimizeResult, OptimizerInputError
from .ga import GA
from .gwo import GWO
from .koa import KOA
from .pso import PSO
from .random_search import RandomSearch

__all__ = ["ALGORITHMS", "PAPER_ALGORITHMS", "Progress", "get_algorithm", "make_optimizer", "minimize", "run",
           "load_optimizer"]

ALGORITHMS: Mapping[str, type[Optimizer]] = {
    "koa": KOA,
    "ga": GA,
    "pso": PSO,
    "gwo": GWO,
    "random": RandomSearch,
}
#: The four algorithms of the paper's comparison, in its order.
PAPER_ALGORITHMS = ("koa", "ga", "pso", "gwo")


@dataclass(frozen=True)
class Progress:
    """What a callback sees after each generation.

    Attributes:
        algorithm: registry name.
        generation: generations completed after the initial population (0 = initial).
        evaluations: evaluations spent so far.
        budget: total evaluation budget.
        f_best: best fitness so far.
        x_best: (D,) best candidate so far (a copy).
    """

    algorithm: str
    generation: int
    evaluations: int
    budget: int
    f_best: float
    x_best: np.ndarray


def get_algorithm(algorithm: str | type[Optimizer]) -> type[Optimizer]:
    """The optimiser class for a registry name ('koa', 'ga', 'pso', 'gwo', 'random') or a class."""
    if isinstance(algorithm, type) and issubclass(algorithm, Optimizer):
        return algorithm
    if isinstance(algorithm, str) and algorithm.lower() in ALGORITHMS:
        return ALGORITHMS[algorithm.lower()]
    raise OptimizerInputError(f"algorithm: unknown {algorithm!r}; choose one of {sorted(ALGORITHMS)} or an Optimizer class")


def make_optimizer(algorithm: str | type[Optimizer], bounds: Any, *, pop_size: int, budget: int,
                   seed: int | np.random.SeedSequence, **params: Any) -> Optimizer:
    """A fresh optimiser, seeded with ``np.random.default_rng(seed)`` (what :func:`minimize`
    and the ROS optimiser node both run)."""
    return get_algorithm(algorithm)(bounds, pop_size=pop_size, rng=np.random.default_rng(seed), budget=budget, **params)


def run(opt: Optimizer, objective: Callable[[np.ndarray], Any],
        callback: Callable[[Progress], Any] | None = None) -> OptimizeResult:
    """Drive ``opt`` (fresh or restored) to the end of its budget with a batch objective."""
    while not opt.done:
        X = opt.ask()
        opt.tell(objective(X))
        if callback is not None:
            callback(Progress(opt.name, opt.generation, opt.evaluations, opt.budget, opt.f_best, opt.x_best.copy()))
    return opt.result()


def minimize(
    objective: Callable[[np.ndarray], Any],
    bounds: Any,
    algorithm: str | type[Optimizer] = "koa",
    budget: int = 1020,
    seed: int | np.random.SeedSequence | None = 0,
    callback: Callable[[Progress], Any] | None = None,
    pop_size: int = 20,
    **params: Any,
) -> OptimizeResult:
    """Minimise a batch objective within ``bounds`` (D, 2) using ``budget`` evaluations.

    ``seed`` seeds ``np.random.default_rng``; ``params`` are the algorithm's
    parameters (e.g. ``variant='paper'`` for KOA). ``callback(Progress)`` is called
    after every generation, the initial population included.
    """
    if seed is None:
        raise OptimizerInputError("seed: an explicit seed is required for a reproducible run, got None")
    return run(make_optimizer(algorithm, bounds, pop_size=pop_size, budget=budget, seed=seed, **params), objective, callback)


def load_optimizer(source: str | Path | Mapping[str, Any]) -> Optimizer:
    """Restore any registered optimiser from a file written by ``Optimizer.save``
    or from a ``state_dict()`` mapping."""
    state = json.loads(Path(source).read_text()) if isinstance(source, (str, Path)) else dict(source)
    name = str(state.get("algorithm"))
    if name not in ALGORITHMS:
        raise OptimizerInputError(f"state.algorithm: unknown {name!r}; known {sorted(ALGORITHMS)}")
    return ALGORITHMS[name].from_state(state)
