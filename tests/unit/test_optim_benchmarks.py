"""Every optimiser beats uniform random search on shifted 30-D benchmarks at the study's budget."""

from __future__ import annotations

import numpy as np
import pytest

from hp_optimizer.optimize import minimize
from hp_optimizer.testfunctions import TEST_FUNCTIONS

SEEDS = range(5)
BUDGET = 1020  # population 20, 50 generations


def _median_best(fn, algo, **params) -> float:
    return float(np.median([minimize(fn, fn.bounds, algo, budget=BUDGET, seed=s, pop_size=20, **params).f_best
                            for s in SEEDS]))


@pytest.fixture(scope="module")
def random_medians() -> dict[str, float]:
    return {name: _median_best(make(30), "random") for name, make in TEST_FUNCTIONS.items()}


@pytest.mark.parametrize("fname", sorted(TEST_FUNCTIONS))
@pytest.mark.parametrize("algo, params", [("koa", {}), ("koa", {"variant": "paper"}), ("ga", {}), ("pso", {}), ("gwo", {})])
def test_beats_random_search(fname, algo, params, random_medians):
    fn = TEST_FUNCTIONS[fname](30)
    med = _median_best(fn, algo, **params)
    assert med < random_medians[fname], f"{algo}{params} median {med:.4g} vs random {random_medians[fname]:.4g}"


def test_shift_is_documented_and_inside_the_box():
    for make in TEST_FUNCTIONS.values():
        fn = make(30)
        h = fn.bounds[0, 1]
        assert np.allclose(fn.shift, 0.5 * h * np.sin(np.arange(30) + 1.0))
        assert fn.evaluate(fn.shift[None])[0] == 0.0
        assert np.all(fn.evaluate(fn.shift + 1e-3 * np.eye(30)) > 0)
        assert np.abs(fn.shift).max() > 0.4 * h  # far from the origin


def test_functions_match_textbook_forms():
    rng = np.random.default_rng(0)
    for name, make in TEST_FUNCTIONS.items():
        fn = make(7)
        X = fn.bounds[:, 0] + (fn.bounds[:, 1] - fn.bounds[:, 0]) * rng.random((50, 7))
        z = X - fn.shift
        if name == "sphere":
            ref = np.sum(z**2, axis=1)
        elif name == "rastrigin":
            ref = 10 * 7 + np.sum(z**2 - 10 * np.cos(2 * np.pi * z), axis=1)
        else:
            ref = (-20 * np.exp(-0.2 * np.sqrt(np.mean(z**2, axis=1)))
                   - np.exp(np.mean(np.cos(2 * np.pi * z), axis=1)) + 20 + np.e)
        assert np.allclose(fn.evaluate(X), ref, rtol=1e-12, atol=1e-12)
    # near the optimum the precise Ackley form keeps relative accuracy
    ack = TEST_FUNCTIONS["ackley"](30)
    z = np.full(30, 1e-12)
    assert ack.evaluate((ack.shift + z)[None])[0] == pytest.approx(20 * 0.2 * 1e-12, rel=1e-6)
