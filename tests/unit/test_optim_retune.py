"""Re-tuning a truck's charges (hp_optimizer.retune): the truck's own struts score exactly 1
on every case, charges are the only variables, a small KOA run improves on the truck and is
reproducible; roads at any roughness are the class road scaled exactly."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from hp_optimizer.problem import PAPER_KOA
from hp_optimizer.retune import ChargeRetuneProblem, LoadCase, main, retune
from hp_sim.config import ISO8608_GQ_M3, ConfigError, RoadConfig, RunConfig, TwinConfig, VehicleParams
from hp_sim.road import iso8608_road, road_at_roughness

LOADS = (LoadCase("loaded", VehicleParams().sprung_mass_kg), LoadCase("empty", 0.6 * VehicleParams().sprung_mass_kg))


def _problem(**kw: object) -> ChargeRetuneProblem:
    args: dict = {"truck": TwinConfig.default(), "roughness_m3": 1.5 * ISO8608_GQ_M3["C"], "load_cases": LOADS,
                  "roads": 2, "duration_s": 6.0, "warmup_s": 1.0, **kw}
    return ChargeRetuneProblem(**args)


def test_a_road_at_any_roughness_is_the_class_road_scaled_exactly() -> None:
    vehicle, run = VehicleParams(), RunConfig(duration_s=2.0, warmup_s=0.5)
    road = RoadConfig(road_class="C", road_seed=4)
    base = iso8608_road(road, vehicle, run).elevation_m
    np.testing.assert_array_equal(road_at_roughness(road, vehicle, run, 4 * ISO8608_GQ_M3["C"]).elevation_m, 2.0 * base)
    with pytest.raises(ConfigError, match="roughness_m3"):
        road_at_roughness(road, vehicle, run, math.nan)


def test_the_trucks_own_charges_score_one_on_every_case_and_only_charges_move() -> None:
    problem = _problem()
    assert len(problem.cases) == 4 and problem.names[0] == "fl.charge_pressure_pa"
    current = np.array([s.charge_pressure_pa for s in problem.truck.design.struts])
    np.testing.assert_allclose(problem.case_fitness(current[None, :])[:, 0], 1.0, rtol=1e-12)  # eq. 19 of itself
    rows = problem.designs([[3e6, 4e6, 5e6, 6e6]])
    truck = np.asarray(problem.truck.design.to_vector())
    np.testing.assert_array_equal(rows[0, 0::3], [3e6, 4e6, 5e6, 6e6])
    np.testing.assert_array_equal(rows[0, 1::3], truck[1::3])
    np.testing.assert_array_equal(rows[0, 2::3], truck[2::3])
    with pytest.raises(ValueError, match=r"charges shape \(1, 6\)"):
        problem.designs(np.zeros((1, 6)))


def test_a_small_koa_retune_improves_on_the_truck_for_both_loads_and_repeats() -> None:
    problem = _problem()
    first = retune(problem, budget=60, pop_size=10, seed=3, reference=PAPER_KOA["design"].corners())
    print(f"recommended {[round(c / 1e6, 3) for c in first.charges_pa]} MPa, fitness {first.fitness:.4f}, "
          f"by load {first.by_load_case}, paper's single-road optimum {first.reference}")
    assert first.evaluations == 60 and first.cases == 4
    assert first.fitness < 1.0 and all(v < 1.0 for v in first.by_load_case.values())
    assert first.fitness == pytest.approx(np.mean(list(first.by_load_case.values())), rel=1e-12)
    again = retune(problem, budget=60, pop_size=10, seed=3)
    assert again.charges_pa == first.charges_pa and again.fitness == first.fitness
    assert set(first.reference["by_load_case"]) == {"loaded", "empty"}


def test_bad_problem_settings_are_refused_naming_them() -> None:
    with pytest.raises(ConfigError, match="load_cases"):
        _problem(load_cases=())
    with pytest.raises(ConfigError, match="roads"):
        _problem(roads=0)
    with pytest.raises(ConfigError, match="sprung_mass_kg = 1.0"):
        _problem(load_cases=(LoadCase("absurd", 1.0),))


def test_an_empty_truck_heavier_than_the_loaded_one_is_refused_naming_both(tmp_path: Path,
                                                                          capsys: pytest.CaptureFixture[str]) -> None:
    truck = tmp_path / "truck.yaml"
    truck.write_text("vehicle:\n  sprung_mass_kg: 51200.0\n")
    out = tmp_path / "out"
    assert main(["--config", str(truck), "--road-class", "C", "--empty-sprung-mass-kg", "60000", "--out", str(out)]) == 2
    captured = capsys.readouterr()
    assert captured.err == ("hp-retune: error: --empty-sprung-mass-kg = 60000.0 is invalid; allowed: at most the loaded "
                            f"truck's sprung mass, vehicle.sprung_mass_kg = 51200 kg in --config {truck}\n"), captured.err
    assert captured.out == "" and not out.exists()


def test_the_retune_step_of_2_ms_keeps_the_objective_terms_within_2_percent_of_1_ms() -> None:
    """Why the re-tune may run at 2 ms: on the same road (every other sample), the terms of
    eq. 19 move far less than between road realisations (6-17 %)."""
    from hp_sim.config import TABLE2_BOUNDS
    from hp_sim.metrics import evaluate_designs

    cfg = TwinConfig.default()
    lo, hi = (np.array([TABLE2_BOUNDS[n][i] for n in TABLE2_BOUNDS] * 2) for i in (0, 1))
    x = lo + (hi - lo) * np.random.default_rng(0).random((12, 6))
    fine, coarse = RunConfig(step_s=1e-3, duration_s=20.0), RunConfig(step_s=2e-3, duration_s=20.0)
    road = iso8608_road(cfg.road, cfg.vehicle, fine).elevation_m
    m1 = evaluate_designs(x, road, cfg.vehicle, cfg.strut, fine)
    m2 = evaluate_designs(x, road[::2], cfg.vehicle, cfg.strut, coarse)
    for name in ("accel_cg_rms_m_s2", "deflection_rms_pooled_m", "wheel_load_rms_pooled_n"):
        a, b = getattr(m1, name), getattr(m2, name)
        rel = np.abs(b - a) / a
        print(f"{name}: 2 ms vs 1 ms, median {np.median(rel):.4f}, max {rel.max():.4f}")
        assert rel.max() < 0.02


def test_the_charges_are_at_20_c_whatever_the_gas_temperature_in_service(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Scored with the gas at 60 C in service: the truck's own charges (at 20 C) still score
    exactly 1 (its current struts run at 60 C too), a charge at 20 C is simulated as the gas
    holds it at 60 C (x 333.15 / 293.15: the same as 20 C with that much more charge), and
    hp-retune says the charges it recommends are at 20 C. The truck's seal frictions are in."""
    hot = _problem(gas_temperature_k=333.15)
    current = np.array([s.charge_pressure_pa for s in hot.truck.design.struts])
    np.testing.assert_allclose(hot.case_fitness(current[None, :])[:, 0], 1.0, rtol=1e-12)
    warm = ChargeRetuneProblem(TwinConfig.default(), 1.5 * ISO8608_GQ_M3["C"], LOADS, roads=2, duration_s=6.0,
                               warmup_s=1.0)
    k = 333.15 / 293.15
    np.testing.assert_array_equal(hot.in_service(hot.designs([[4e6] * 4]))[0, 0::3], [4e6 * k] * 4)
    np.testing.assert_array_equal(warm.in_service(warm.designs([[4e6] * 4])), warm.designs([[4e6] * 4]))
    with pytest.raises(ConfigError, match="gas_temperature_k"):
        _problem(gas_temperature_k=100.0)
    cfg = tmp_path / "truck.yaml"
    from hp_sim.config import dump_yaml

    dump_yaml(TwinConfig.default(), cfg)
    out = tmp_path / "out"
    assert main(["--config", str(cfg), "--road-class", "C", "--empty-sprung-mass-kg", "30000", "--roads", "1",
                 "--budget", "20", "--gas-temperature-c", "60", "--out", str(out)]) == 0
    assert "recommended charges at 20 C" in capsys.readouterr().out
    report = (out / "retune.md").read_text()
    assert "**The charge pressures are at 20 C**" in report and "in service at 60 C [MPa]" in report
    import json

    summary = json.loads((out / "retune.json").read_text())
    assert summary["charges_at_temperature_c"] == 20.0 and summary["gas_temperature_in_service_c"] == 60.0
    assert "charge pressures at 20 C" in (out / "retuned.yaml").read_text()
