"""Ask/tell protocol shared by every optimiser in hp_optimizer.

An optimiser proposes candidates and is told their scores; it never calls the
objective itself, so the caller decides how a batch is evaluated (one vectorised
call of the simulator, a process pool, a ROS service ...)::

    opt = KOA(bounds, pop_size=20, rng=np.random.default_rng(seed), budget=1020)
    while not opt.done:
        X = opt.ask()            # (n, D), n <= pop_size
        opt.tell(objective(X))   # (n,)
    res = opt.result()

Conventions (all algorithms):

* Minimisation. ``bounds`` is an array (D, 2) of [lower, upper] per variable, in
  the problem's own (SI) units. Every candidate returned by :meth:`ask` lies
  inside the bounds (inclusive).
* ``budget`` counts objective evaluations, the initial population included: a
  population of 20 run for 50 generations is ``budget = 20 + 50 * 20 = 1020``.
  Generation 0 is the initial population (``pop_size`` uniform samples, drawn
  identically by every algorithm, so for one seed all algorithms start from the
  same points). Each later generation asks for ``pop_size`` candidates, except
  the last one, which is truncated so that exactly ``budget`` evaluations are
  spent. Row k of a batch is the candidate for population slot k.
* Non-finite fitness (NaN, +inf, -inf) counts as the worst possible value: it is
  stored as ``+inf``, so it never ranks above a finite value and never becomes
  the best. Algorithms whose arithmetic uses fitness values (KOA's masses) see a
  finite stand-in instead; see each algorithm's docstring.
* Randomness comes only from the ``numpy.random.Generator`` passed in. The same
  generator state gives a bit-identical run; :meth:`Optimizer.state_dict`
  captures the generator's state as well, so a run restored with
  :meth:`Optimizer.from_state` continues exactly as the uninterrupted one.
"""

from __future__ import annotations

import base64
import dataclasses
import json
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

__all__ = [
    "OptimizerInputError",
    "OptimizerStateError",
    "History",
    "OptimizeResult",
    "Optimizer",
    "validate_bounds",
    "sanitize_fitness",
    "uniform_in_bounds",
    "clip_to_bounds",
]

STATE_FORMAT = "hp_optimizer.state/1"


class OptimizerInputError(ValueError):
    """Bad argument to an optimiser (bounds, budget, parameters, fitness)."""


class OptimizerStateError(RuntimeError):
    """The ask/tell protocol was used out of order (tell before ask, ask when done)."""


# ---------------------------------------------------------------------------
# small pure helpers
# ---------------------------------------------------------------------------


def validate_bounds(bounds: Any) -> np.ndarray:
    """Return ``bounds`` as a read-only float array (D, 2) after checking it.

    Raises :class:`OptimizerInputError` naming the offending entry when the
    shape is not (D, 2) with D >= 1, when a value is not finite, or when a
    lower bound is not strictly below its upper bound.
    """
    try:
        b = np.array(bounds, dtype=float)
    except (TypeError, ValueError) as exc:
        raise OptimizerInputError(f"bounds: cannot convert {bounds!r} to a float array (D, 2): {exc}") from None
    if b.ndim != 2 or b.shape[1] != 2 or b.shape[0] < 1:
        raise OptimizerInputError(f"bounds: shape must be (D, 2) with D >= 1, got {b.shape}")
    for j, (lo, hi) in enumerate(b):
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise OptimizerInputError(f"bounds[{j}]: values must be finite, got [{lo!r}, {hi!r}]")
        if not lo < hi:
            raise OptimizerInputError(f"bounds[{j}]: lower must be < upper, got [{lo!r}, {hi!r}]")
    b.setflags(write=False)
    return b


def sanitize_fitness(fitness: np.ndarray) -> np.ndarray:
    """Copy of ``fitness`` with every non-finite value (NaN, +inf, -inf) set to +inf."""
    f = np.array(fitness, dtype=float)
    f[~np.isfinite(f)] = np.inf
    return f


def uniform_in_bounds(rng: np.random.Generator, lb: np.ndarray, ub: np.ndarray, n: int) -> np.ndarray:
    """``n`` points drawn uniformly in the box [lb, ub], shape (n, D)."""
    return lb + (ub - lb) * rng.random((n, lb.size))


def clip_to_bounds(X: np.ndarray, lb: np.ndarray, ub: np.ndarray) -> np.ndarray:
    """``X`` clipped into [lb, ub] row-wise (new array)."""
    return np.minimum(np.maximum(X, lb), ub)


def _check_int(name: str, value: Any, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise OptimizerInputError(f"{name}: must be an integer >= {minimum}, got {value!r}")
    if value < minimum:
        raise OptimizerInputError(f"{name}: must be >= {minimum}, got {value}")
    return int(value)


# ---------------------------------------------------------------------------
# results
# ---------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class History:
    """Per-generation record of a run; row g is generation g (0 = initial population).

    Attributes:
        evaluations: (G,) int, objective evaluations spent at the end of generation g.
        best_fitness: (G,) float, best fitness found so far at the end of generation g.
        population_fitness: (G, pop_size) float, fitness of the algorithm's current
            population after generation g (for KOA/GA the kept population, for
            PSO/GWO the current positions, for random search the latest sample in
            each slot). Non-finite values are stored as +inf.
    """

    evaluations: np.ndarray
    best_fitness: np.ndarray
    population_fitness: np.ndarray

    def __len__(self) -> int:
        return int(self.evaluations.size)


@dataclass(frozen=True, eq=False)
class OptimizeResult:
    """Outcome of a (possibly still running) optimisation.

    Attributes:
        algorithm: registry name of the algorithm ('koa', 'ga', ...).
        x_best: (D,) best candidate evaluated so far (problem units).
        f_best: its fitness (+inf if no finite fitness was seen).
        evaluations: objective evaluations spent.
        generations: generations completed after the initial population.
        budget: the evaluation budget the run was configured with.
        history: per-generation :class:`History`.
    """

    algorithm: str
    x_best: np.ndarray
    f_best: float
    evaluations: int
    generations: int
    budget: int
    history: History


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a)
    a.setflags(write=False)
    return a


# ---------------------------------------------------------------------------
# JSON-safe encoding of numpy arrays and generator state
# ---------------------------------------------------------------------------


def _encode(value: Any) -> Any:
    """Recursively turn arrays/numpy scalars into strict-JSON values, bit-exactly.

    Arrays become ``{"__ndarray__": base64 of the raw little-endian bytes, "dtype",
    "shape"}``; a non-finite float becomes ``{"__float__": "inf" | "-inf" | "nan"}``;
    finite floats stay floats (json writes a round-trip exact repr). So
    ``json.dumps(state, allow_nan=False)`` works and a reload is bit-identical.
    """
    if isinstance(value, np.ndarray):
        a = np.ascontiguousarray(value)
        a = a.astype(a.dtype.newbyteorder("<"), copy=False)
        return {"__ndarray__": base64.b64encode(a.tobytes()).decode("ascii"), "dtype": a.dtype.str,
                "shape": list(a.shape)}
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return {"__float__": repr(value)}
    if isinstance(value, dict):
        return {str(k): _encode(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_encode(v) for v in value]
    return value


def _decode(value: Any) -> Any:
    if isinstance(value, dict):
        if "__ndarray__" in value:
            raw = base64.b64decode(value["__ndarray__"])
            return np.frombuffer(raw, dtype=np.dtype(value["dtype"])).reshape(value["shape"]).copy()
        if "__float__" in value:
            return float(value["__float__"])
        return {k: _decode(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_decode(v) for v in value]
    return value


def _rng_state(rng: np.random.Generator) -> dict:
    state = rng.bit_generator.state
    return {"bit_generator": type(rng.bit_generator).__name__, "state": state}


def _rng_from_state(spec: dict) -> np.random.Generator:
    name = spec["bit_generator"]
    cls = getattr(np.random, name, None)
    if cls is None or not isinstance(cls, type) or not issubclass(cls, np.random.BitGenerator):
        raise OptimizerInputError(f"state.rng.bit_generator: unknown numpy bit generator {name!r}")
    bg = cls()
    bg.state = spec["state"]
    return np.random.Generator(bg)


# ---------------------------------------------------------------------------
# the protocol
# ---------------------------------------------------------------------------


class Optimizer(ABC):
    """Base class: bookkeeping of the ask/tell protocol, budget, best-so-far and history.

    Subclasses define ``name``, ``Params`` (a frozen dataclass of the algorithm's
    parameters; keyword arguments of the constructor fill it), and the hooks
    :meth:`_init_state`, :meth:`_propose`, :meth:`_accept`, :meth:`_get_state`,
    :meth:`_set_state`. The update rules themselves live in pure module-level
    functions; the class only keeps state.
    """

    name: ClassVar[str] = "base"
    Params: ClassVar[type] = type(None)
    min_pop_size: ClassVar[int] = 1

    def __init__(
        self,
        bounds: Any,
        pop_size: int = 20,
        rng: np.random.Generator | None = None,
        budget: int = 1020,
        **algo_params: Any,
    ) -> None:
        self._bounds = validate_bounds(bounds)
        self.pop_size = _check_int("pop_size", pop_size, self.min_pop_size)
        self.budget = _check_int("budget", budget, self.pop_size)
        if rng is None:
            raise OptimizerInputError("rng: a numpy.random.Generator is required (e.g. np.random.default_rng(seed))")
        if not isinstance(rng, np.random.Generator):
            raise OptimizerInputError(f"rng: must be a numpy.random.Generator, got {type(rng).__name__}")
        self.params = self._make_params(algo_params)
        self.rng = rng
        self.evaluations = 0
        self.generation = -1  # becomes 0 once the initial population is told
        self._pending: np.ndarray | None = None
        self.X = np.empty((0, self.dim))
        self.f = np.empty(0)
        self.x_best = np.full(self.dim, np.nan)
        self.f_best = math.inf
        self._hist_evals: list[int] = []
        self._hist_best: list[float] = []
        self._hist_pop: list[np.ndarray] = []

    # -- configuration ------------------------------------------------------

    @classmethod
    def _make_params(cls, algo_params: dict[str, Any]) -> Any:
        fields = {f.name for f in dataclasses.fields(cls.Params)}
        unknown = sorted(set(algo_params) - fields)
        if unknown:
            raise OptimizerInputError(
                f"{cls.name} parameters: unknown {unknown}; allowed {sorted(fields)}"
            )
        return cls.Params(**algo_params)

    @property
    def bounds(self) -> np.ndarray:
        """(D, 2) read-only [lower, upper]."""
        return self._bounds

    @property
    def lb(self) -> np.ndarray:
        return self._bounds[:, 0]

    @property
    def ub(self) -> np.ndarray:
        return self._bounds[:, 1]

    @property
    def dim(self) -> int:
        return int(self._bounds.shape[0])

    @property
    def t_max(self) -> int:
        """Evaluations available after the initial population (KOA's T_max)."""
        return self.budget - self.pop_size

    @property
    def t(self) -> int:
        """Evaluations spent after the initial population (0 ... t_max)."""
        return max(0, self.evaluations - self.pop_size)

    @property
    def done(self) -> bool:
        return self.evaluations >= self.budget

    # -- protocol -----------------------------------------------------------

    def ask(self) -> np.ndarray:
        """Next batch of candidates, shape (n, D) with 1 <= n <= pop_size.

        Calling ask() again before tell() returns the same batch.
        """
        if self.done:
            raise OptimizerStateError(f"{self.name}: budget of {self.budget} evaluations is spent; nothing to ask")
        if self._pending is None:
            if self.generation < 0:
                X = uniform_in_bounds(self.rng, self.lb, self.ub, self.pop_size)
            else:
                n = min(self.pop_size, self.budget - self.evaluations)
                X = self._propose(n)
                # Safety net: every algorithm keeps candidates inside the box itself;
                # this only removes rounding excursions of the last ulp.
                X = clip_to_bounds(X, self.lb, self.ub)
            self._pending = X
        return self._pending.copy()

    def tell(self, fitness: Any) -> None:
        """Report the fitness of the batch returned by the last ask(), shape (n,)."""
        if self._pending is None:
            raise OptimizerStateError(f"{self.name}: tell() called without a pending ask()")
        X = self._pending
        try:
            f = np.asarray(fitness, dtype=float)
        except (TypeError, ValueError):
            raise OptimizerInputError(f"fitness: cannot convert to a float array, got {fitness!r}") from None
        if f.shape != (X.shape[0],):
            raise OptimizerInputError(f"fitness: expected shape ({X.shape[0]},) for the asked batch, got {f.shape}")
        f = sanitize_fitness(f)
        if self.generation < 0:
            self.X = X.copy()
            self.f = f.copy()
            self._init_state()
        else:
            self._accept(X, f)
        self._pending = None
        self.evaluations += X.shape[0]
        self.generation += 1
        k = int(np.argmin(f))  # first of the best; a tie never replaces the incumbent
        if self.generation == 0 or f[k] < self.f_best:
            self.f_best = float(f[k])
            self.x_best = X[k].copy()
        self._hist_evals.append(self.evaluations)
        self._hist_best.append(self.f_best)
        self._hist_pop.append(self.f.copy())

    def result(self) -> OptimizeResult:
        """Snapshot of the run so far (valid at any time after the first tell)."""
        G = len(self._hist_evals)
        pop = np.array(self._hist_pop) if G else np.empty((0, self.pop_size))
        hist = History(
            evaluations=_readonly(np.array(self._hist_evals, dtype=np.int64)),
            best_fitness=_readonly(np.array(self._hist_best, dtype=float)),
            population_fitness=_readonly(pop),
        )
        return OptimizeResult(
            algorithm=self.name,
            x_best=_readonly(self.x_best),
            f_best=float(self.f_best),
            evaluations=int(self.evaluations),
            generations=max(0, self.generation),
            budget=self.budget,
            history=hist,
        )

    # -- checkpoint / resume ------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        """Complete state as strict-JSON-safe values (see :func:`_encode`); restore with
        :meth:`from_state`. Includes the generator's ``bit_generator.state``."""
        state = {
            "format": STATE_FORMAT,
            "algorithm": self.name,
            "bounds": self._bounds.copy(),
            "pop_size": self.pop_size,
            "budget": self.budget,
            "params": dataclasses.asdict(self.params),
            "rng": _rng_state(self.rng),
            "evaluations": self.evaluations,
            "generation": self.generation,
            "pending": None if self._pending is None else self._pending.copy(),
            "X": self.X.copy(),
            "f": self.f.copy(),
            "x_best": self.x_best.copy(),
            "f_best": self.f_best,
            "history": {
                "evaluations": list(self._hist_evals),
                "best_fitness": list(self._hist_best),
                "population_fitness": [p.copy() for p in self._hist_pop],
            },
            "algo_state": self._get_state() if self.generation >= 0 else {},
        }
        return _encode(state)

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> Optimizer:
        """Rebuild an optimiser from :meth:`state_dict` output (or its JSON reload)."""
        s = _decode(state)
        if s.get("format") != STATE_FORMAT:
            raise OptimizerInputError(f"state.format: expected {STATE_FORMAT!r}, got {s.get('format')!r}")
        if s.get("algorithm") != cls.name:
            raise OptimizerInputError(f"state.algorithm: {s.get('algorithm')!r} cannot be loaded by {cls.__name__} ({cls.name!r})")
        params = s["params"]
        opt = cls(s["bounds"], pop_size=s["pop_size"], rng=_rng_from_state(s["rng"]), budget=s["budget"], **params)
        opt.evaluations = int(s["evaluations"])
        opt.generation = int(s["generation"])
        opt._pending = None if s["pending"] is None else np.asarray(s["pending"], dtype=float)
        opt.X = np.asarray(s["X"], dtype=float).reshape(-1, opt.dim)
        opt.f = np.asarray(s["f"], dtype=float)
        opt.x_best = np.asarray(s["x_best"], dtype=float)
        opt.f_best = float(s["f_best"])
        h = s["history"]
        opt._hist_evals = [int(v) for v in h["evaluations"]]
        opt._hist_best = [float(v) for v in h["best_fitness"]]
        opt._hist_pop = [np.asarray(p, dtype=float) for p in h["population_fitness"]]
        if opt.generation >= 0:
            opt._set_state(s["algo_state"])
        return opt

    def save(self, path: str | Path) -> None:
        """Write :meth:`state_dict` to ``path`` as (strict) JSON."""
        Path(path).write_text(json.dumps(self.state_dict(), allow_nan=False))

    @classmethod
    def load(cls, path: str | Path) -> Optimizer:
        """Read a file written by :meth:`save` (use ``hp_optimizer.optimize.load_optimizer``
        when the algorithm is not known in advance)."""
        return cls.from_state(json.loads(Path(path).read_text()))

    # -- hooks for subclasses -------------------------------------------------

    @abstractmethod
    def _init_state(self) -> None:
        """Set up algorithm state after the initial population (self.X, self.f) is known."""

    @abstractmethod
    def _propose(self, n: int) -> np.ndarray:
        """Candidates (n, D) for population slots 0..n-1 of the next generation."""

    @abstractmethod
    def _accept(self, X: np.ndarray, f: np.ndarray) -> None:
        """Update state with the evaluated batch X (n, D), sanitised fitness f (n,)."""

    @abstractmethod
    def _get_state(self) -> dict[str, Any]:
        """Algorithm-specific state (arrays allowed) beyond self.X / self.f."""

    @abstractmethod
    def _set_state(self, state: dict[str, Any]) -> None:
        """Inverse of :meth:`_get_state`."""
