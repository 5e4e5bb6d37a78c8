"""Shifted benchmark functions (batch-vectorised) for testing the optimisers.

Each function is f(x) = g(x - o) with its minimum f = 0 at x = o, the shift.
The default shift is o_j = 0.5 * h * sin(j + 1), j = 0 ... D-1, where h is the
half-width of the (symmetric) search box: irregular, away from the origin and
from the box centre, and well inside the box. (An optimum at the origin flatters
origin-biased methods such as GWO.)

Search boxes (the usual ones): Sphere [-100, 100]^D, Rastrigin [-5.12, 5.12]^D,
Ackley [-32.768, 32.768]^D; D = 30 by default.

Rastrigin and Ackley are evaluated in forms that are algebraically equal to the
textbook ones but keep full relative precision near the optimum
(1 - cos(2 pi z) = 2 sin^2(pi z), and expm1 for the exponentials), so a value of
1e-12 means the point is that close, not a cancellation residue (the textbook
Ackley has a floor of about 4e-16 at the exact optimum).

A :class:`ShiftedFunction` also satisfies the study's problem interface
(``bounds``, ``names``, ``evaluate``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .base import OptimizerInputError, validate_bounds

__all__ = ["ShiftedFunction", "default_shift", "shifted_sphere", "shifted_rastrigin", "shifted_ackley", "TEST_FUNCTIONS"]


def default_shift(dim: int, half_width: float) -> np.ndarray:
    """o_j = 0.5 * half_width * sin(j + 1), shape (dim,)."""
    return 0.5 * half_width * np.sin(np.arange(dim) + 1.0)


def _sphere(z: np.ndarray) -> np.ndarray:
    return np.sum(z * z, axis=1)


def _rastrigin(z: np.ndarray) -> np.ndarray:
    # sum(z^2 - 10 cos(2 pi z) + 10) written with 1 - cos(2a) = 2 sin^2(a)
    s = np.sin(math.pi * z)
    return np.sum(z * z + 20.0 * s * s, axis=1)


def _ackley(z: np.ndarray) -> np.ndarray:
    # -20 exp(-0.2 sqrt(mean z^2)) - exp(mean cos(2 pi z)) + 20 + e, rewritten as
    # -20 expm1(-0.2 rms) - e expm1(mean cos(2 pi z) - 1), mean cos - 1 = -2 mean sin^2(pi z)
    rms = np.sqrt(np.mean(z * z, axis=1))
    s = np.sin(math.pi * z)
    return -20.0 * np.expm1(-0.2 * rms) - math.e * np.expm1(-2.0 * np.mean(s * s, axis=1))


@dataclass(frozen=True, eq=False)
class ShiftedFunction:
    """A shifted benchmark f(x) = g(x - shift), minimum 0 at x = shift.

    Attributes:
        name: 'sphere', 'rastrigin' or 'ackley'.
        bounds: (D, 2) search box.
        shift: (D,) location of the minimum.
        names: variable names ('x0', 'x1', ...).
    """

    __test__ = False  # not a pytest test class

    name: str
    bounds: np.ndarray
    shift: np.ndarray
    _g: Callable[[np.ndarray], np.ndarray] = field(repr=False)
    names: tuple[str, ...] = ()
    f_min: float = 0.0

    def __post_init__(self) -> None:
        b = validate_bounds(self.bounds)
        o = np.array(self.shift, dtype=float)
        if o.shape != (b.shape[0],):
            raise OptimizerInputError(f"shift: expected shape ({b.shape[0]},), got {o.shape}")
        if np.any(o < b[:, 0]) or np.any(o > b[:, 1]):
            raise OptimizerInputError("shift: the minimum must lie inside the bounds")
        o.setflags(write=False)
        object.__setattr__(self, "bounds", b)
        object.__setattr__(self, "shift", o)
        if not self.names:
            object.__setattr__(self, "names", tuple(f"x{j}" for j in range(b.shape[0])))

    @property
    def dim(self) -> int:
        return int(self.bounds.shape[0])

    def evaluate(self, X: np.ndarray) -> np.ndarray:
        """f for each row of X (n, D) -> (n,). A single point (D,) gives shape (1,)."""
        X = np.atleast_2d(np.asarray(X, dtype=float))
        if X.shape[1] != self.dim:
            raise OptimizerInputError(f"X: expected {self.dim} columns, got shape {X.shape}")
        return self._g(X - self.shift)

    __call__ = evaluate

    def describe(self, x: np.ndarray) -> dict[str, float]:
        """Presentation of a design: its coordinates and distance to the optimum."""
        x = np.asarray(x, dtype=float)
        d = {n: float(v) for n, v in zip(self.names, x)}
        d["distance_to_optimum"] = float(np.linalg.norm(x - self.shift))
        return d


def _make(name: str, g: Callable[[np.ndarray], np.ndarray], half_width: float, dim: int, shift: np.ndarray | None) -> ShiftedFunction:
    if isinstance(dim, bool) or not isinstance(dim, (int, np.integer)) or dim < 1:
        raise OptimizerInputError(f"dim: must be an integer >= 1, got {dim!r}")
    bounds = np.tile([-half_width, half_width], (int(dim), 1))
    o = default_shift(int(dim), half_width) if shift is None else shift
    return ShiftedFunction(name=name, bounds=bounds, shift=o, _g=g)


def shifted_sphere(dim: int = 30, shift: np.ndarray | None = None) -> ShiftedFunction:
    """sum (x - o)^2 on [-100, 100]^dim."""
    return _make("sphere", _sphere, 100.0, dim, shift)


def shifted_rastrigin(dim: int = 30, shift: np.ndarray | None = None) -> ShiftedFunction:
    """Rastrigin of (x - o) on [-5.12, 5.12]^dim."""
    return _make("rastrigin", _rastrigin, 5.12, dim, shift)


def shifted_ackley(dim: int = 30, shift: np.ndarray | None = None) -> ShiftedFunction:
    """Ackley (a=20, b=0.2, c=2 pi) of (x - o) on [-32.768, 32.768]^dim."""
    return _make("ackley", _ackley, 32.768, dim, shift)


TEST_FUNCTIONS: dict[str, Callable[..., ShiftedFunction]] = {
    "sphere": shifted_sphere,
    "rastrigin": shifted_rastrigin,
    "ackley": shifted_ackley,
}
