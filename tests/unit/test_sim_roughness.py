"""Road roughness from the truck's response (hp_sim.roughness): the ISO 8608 class bands,
exact proportionality in the linear limit, classes B to E recovered from a truck's strokes,
sensor noise taken off, bad input refused."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from hp_sim.config import ISO8608_GQ_M3, RoadConfig, RunConfig, StrutGeometry, TwinConfig, VehicleParams
from hp_sim.integrator import simulate
from hp_sim.road import iso8608_road
from hp_sim.roughness import RoughnessEstimator, band_mean_square, iso8608_class

SPEED_M_S = 15.0
TELEMETRY_PERIOD_S = 2e-3  # 500 Hz


def _strokes(cfg: TwinConfig, road_class: str, seed: int, duration_s: float) -> np.ndarray:
    """A truck's measured strokes: the twin on its own road, sampled at 500 Hz after 2 s."""
    run = RunConfig(duration_s=duration_s + 2.0, warmup_s=0.0)
    road = iso8608_road(RoadConfig(road_class=road_class, road_seed=seed, speed_m_s=SPEED_M_S), cfg.vehicle, run)
    signals = simulate([cfg.design], road.elevation_m, cfg.vehicle, cfg.strut, run)
    return signals.group("deflection")[0, 2000::2]


def test_iso_classes_are_bands_of_a_factor_four_around_their_means() -> None:
    for c, g in ISO8608_GQ_M3.items():
        assert iso8608_class(g) == c
        assert iso8608_class(g * 1.99) == c and iso8608_class(g / 1.99) == c
    assert iso8608_class(ISO8608_GQ_M3["C"] * 2.01) == "D" and iso8608_class(ISO8608_GQ_M3["C"] / 2.01) == "B"
    assert iso8608_class(1e-9) == "A" and iso8608_class(1.0) == "H"
    with pytest.raises(ValueError, match="roughness_m3 = nan"):
        iso8608_class(math.nan)


def test_a_linear_truck_responds_in_proportion_to_the_roughness_and_is_inverted_in_one_step() -> None:
    geom = StrutGeometry(spring_law="linear", damping_law="linear", linear_damping_n_s_m=5.0e4)
    cfg = TwinConfig(strut=geom)
    est = RoughnessEstimator(cfg, realisations=2)
    # four times the roughness, four times the mean square, up to the model's small-angle
    # kinematics (a deviation that grows with the amplitude: 1e-5 at class A, 2e-4 at C)
    for road_class, rtol in (("A", 3e-5), ("C", 5e-4)):
        base = est.model_mean_square(ISO8608_GQ_M3[road_class], SPEED_M_S, 10.0)
        quadruple = est.model_mean_square(4 * ISO8608_GQ_M3[road_class], SPEED_M_S, 10.0)
        np.testing.assert_allclose(quadruple, 4 * base, rtol=rtol)
    # a class D truck: the first step lands on the answer, the second confirms it
    stroke = _strokes(cfg, "D", 3, 10.0)
    result = est.estimate(stroke, TELEMETRY_PERIOD_S, SPEED_M_S)
    measured = band_mean_square(stroke, TELEMETRY_PERIOD_S, est.band_hz).sum()
    first = ISO8608_GQ_M3["C"] * measured / est.model_mean_square(ISO8608_GQ_M3["C"], SPEED_M_S, 10.0).mean(axis=0).sum()
    assert result.iterations == 2
    assert result.roughness_m3 == pytest.approx(first, rel=1e-3)
    assert result.road_class == "D"


@pytest.mark.parametrize("road_class", ["B", "C", "D", "E"])
def test_the_road_class_is_recovered_from_the_strokes_of_the_truck(road_class: str) -> None:
    cfg = TwinConfig.default()
    result = RoughnessEstimator(cfg, realisations=3).estimate(_strokes(cfg, road_class, 123, 30.0),
                                                              TELEMETRY_PERIOD_S, SPEED_M_S)
    truth = ISO8608_GQ_M3[road_class]
    print(f"class {road_class}: G_q {result.roughness_m3:.4g} m^3 (truth {truth:.4g}, ratio "
          f"{result.roughness_m3 / truth:.3f}), 90 % [{result.interval_m3[0]:.4g}, {result.interval_m3[1]:.4g}], "
          f"{result.iterations} iterations")
    assert result.road_class == road_class
    assert 1 / 1.15 < result.roughness_m3 / truth < 1.15  # the issue asks for a factor 1.5
    lo, hi = result.interval_m3
    assert lo < result.roughness_m3 < hi and hi / lo < 1.5


def test_a_lighter_truck_is_judged_with_its_own_twin() -> None:
    light = TwinConfig(vehicle=dataclasses.replace(VehicleParams(), sprung_mass_kg=30000.0))
    stroke = _strokes(light, "D", 5, 30.0)
    right = RoughnessEstimator(light, realisations=3).estimate(stroke, TELEMETRY_PERIOD_S, SPEED_M_S)
    assert right.road_class == "D" and 1 / 1.15 < right.roughness_m3 / ISO8608_GQ_M3["D"] < 1.15


def test_known_sensor_noise_is_taken_off_and_unknown_noise_shows_as_roughness() -> None:
    cfg = TwinConfig.default()
    stroke = _strokes(cfg, "C", 9, 30.0)
    noisy = stroke + np.random.default_rng(1).normal(0.0, 5e-3, stroke.shape)
    est = RoughnessEstimator(cfg, realisations=3)
    clean = est.estimate(stroke, TELEMETRY_PERIOD_S, SPEED_M_S).roughness_m3
    corrected = est.estimate(noisy, TELEMETRY_PERIOD_S, SPEED_M_S, stroke_noise_m=5e-3).roughness_m3
    ignored = est.estimate(noisy, TELEMETRY_PERIOD_S, SPEED_M_S).roughness_m3
    assert corrected == pytest.approx(clean, rel=0.05)
    assert ignored > 1.1 * clean


@pytest.mark.parametrize("change, match", [
    ({"stroke_m": np.zeros((5000, 3))}, r"stroke_m shape \(5000, 3\)"),
    ({"speed_m_s": 0.0}, r"speed_m_s = 0.0: expected \[0.5, 100\] m/s"),
    ({"sample_period_s": -1.0}, "sample_period_s = -1.0"),
    ({"sample_period_s": 0.05}, "Nyquist frequency must be above the band's 25 Hz"),
    ({"stroke_m": np.zeros((1000, 4))}, r"window = 2 s: expected >= 5 s"),
    ({"stroke_noise_m": 1.0}, "not above the sensor noise"),
])
def test_bad_input_is_refused_naming_it(change: dict, match: str) -> None:
    stroke = np.random.default_rng(0).normal(0.0, 1e-3, (5000, 4))
    args = {"stroke_m": stroke, "sample_period_s": TELEMETRY_PERIOD_S, "speed_m_s": SPEED_M_S, **change}
    with pytest.raises(ValueError, match=match):
        RoughnessEstimator(TwinConfig.default()).estimate(**args)
    gap = stroke.copy()
    gap[1234, 2] = math.nan
    with pytest.raises(ValueError, match=r"stroke_m\[1234\] is not finite"):
        RoughnessEstimator(TwinConfig.default()).estimate(gap, TELEMETRY_PERIOD_S, SPEED_M_S)
