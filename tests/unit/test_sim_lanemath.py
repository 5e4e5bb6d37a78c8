"""The kernels' own sin, cos and x**y against the C library's, and against the reference kernel."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest
from numba import njit

from hp_sim.lanemath import exp_, log_, pow_, sin_cos

REFERENCE = Path(__file__).parent / "data" / "kernel_reference_0688000.npz"


@njit(cache=True)
def _apply(x, y, out):
    for i in range(x.shape[0]):
        out[0, i] = log_(x[i])
        out[1, i] = exp_(y[i])
        out[2, i] = pow_(x[i], -1.4)
        out[3, i], out[4, i] = sin_cos(y[i])


def _ulp(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b) / np.spacing(np.abs(b))))


def test_within_a_few_ulp_of_the_c_library_over_the_ranges_the_model_meets() -> None:
    rng = np.random.default_rng(0)
    x = np.exp(rng.uniform(-5.0, 5.0, 200_000))  # 1 - y/y_c of any strut: 0.2 at the bump stop, larger in rebound
    y = rng.uniform(-3.0, 3.0, 200_000)  # angles far past the model's 0.3 rad validity
    out = np.empty((5, x.size))
    _apply(x, y, out)
    assert _ulp(out[0], np.log(x)) <= 2
    assert _ulp(out[1], np.exp(y)) <= 2
    assert _ulp(out[2], x**-1.4) <= 8  # exp(-1.4 log x): the exponent's rounding, times |log x| <= 7
    assert _ulp(out[3], np.sin(y)) <= 2
    assert _ulp(out[4], np.cos(y)) <= 2


def test_non_finite_arguments_stay_non_finite() -> None:
    special = np.array([np.nan, np.inf, -np.inf, -1.0, 0.0])
    out = np.empty((5, special.size))
    _apply(special, special, out)
    assert not np.isfinite(out[2]).any()  # pow of NaN, inf, a negative or zero base
    assert not np.isfinite(out[3, :3]).any() and not np.isfinite(out[4, :3]).any()
    assert not np.isfinite(out[1, [0, 1]]).any()


def _accuracy_cases():
    spec = importlib.util.spec_from_file_location("bench_sim", Path(__file__).parents[1] / "benchmarks" / "bench_sim.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.accuracy_cases()


@pytest.mark.slow
def test_every_metric_within_0_05_percent_of_the_c_library_kernel() -> None:
    """The reference: the metrics of bench_sim.py's accuracy cases (100 designs spanning Table 2,
    box corners included, both presets on class C for 20 s; class E stop contacts; the class H
    hard stop impacts at 100 m/s with sub-steps) from the kernel of commit 0688000, which
    called the C library's sin, cos and pow design by design."""
    reference = np.load(REFERENCE)
    now = _accuracy_cases()
    assert sorted(now) == sorted(reference.files)
    for key in reference.files:
        np.testing.assert_allclose(now[key], reference[key], rtol=5e-4, atol=1e-12, err_msg=key)
