"""The strokes' rates: hp_ident's Savitzky-Golay slope against scipy.signal's, and against the
exact derivative of a cubic (which a cubic fit reproduces everywhere, the log's ends included)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import savgol_filter

from hp_ident.fits import savgol_slope


@pytest.mark.parametrize(("shape", "window"), [((5000,), 5), ((5000,), 17), ((5000, 4), 11), ((11,), 5), ((11,), 11),
                                               ((12, 3), 5), ((12, 3), 11)])
def test_the_slope_is_scipys_savgol_derivative_with_its_edges(shape: tuple[int, ...], window: int) -> None:
    x = np.cumsum(np.random.default_rng(window).normal(size=shape), axis=0) * 1e-3
    ours = savgol_slope(x, window, 500.0)
    theirs = savgol_filter(x, window, 3, deriv=1, delta=1.0 / 500.0, axis=0, mode="interp")
    assert ours.shape == x.shape
    assert np.abs(ours - theirs).max() <= 1e-12 * np.abs(theirs).max()


def test_a_cubic_has_its_exact_slope_at_every_sample() -> None:
    t = np.arange(200) / 250.0
    y = 0.02 - 0.3 * t + 0.5 * t**2 - 0.2 * t**3
    assert np.allclose(savgol_slope(y, 11, 250.0), -0.3 + 1.0 * t - 0.6 * t**2, rtol=0.0, atol=1e-11)


@pytest.mark.parametrize("window", [4, 3, 21])
def test_a_window_that_is_even_too_short_or_too_long_is_refused(window: int) -> None:
    with pytest.raises(ValueError, match=f"window = {window}: an odd number of samples, at least 5 and at most 20"):
        savgol_slope(np.zeros(20), window, 100.0)
