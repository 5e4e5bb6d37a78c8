"""Configuration: presets, validation errors naming field, value and range; YAML round trip."""

import math

import numpy as np
import pytest

from hp_sim.config import (
    ConfigError,
    RoadConfig,
    RunConfig,
    StrutDesign,
    StrutGeometry,
    SuspensionDesign,
    TwinConfig,
    VehicleParams,
    dump_yaml,
    load_yaml,
)
from hp_sim.model import validate_designs


def test_presets_differ_only_in_inertias():
    paper, real = VehicleParams.preset("paper"), VehicleParams.preset("realistic")
    assert paper.pitch_inertia_kg_m2 == 2440 and paper.roll_inertia_kg_m2 == 3800
    assert real.pitch_inertia_kg_m2 == 3.0e5 and real.roll_inertia_kg_m2 == 8.0e4
    diff = {k for k, v in paper.to_dict().items() if real.to_dict()[k] != v}
    assert diff == {"pitch_inertia_kg_m2", "roll_inertia_kg_m2"}
    assert paper.wheelbase_m == pytest.approx(5.4) and paper.half_track_m == pytest.approx(1.15)


@pytest.mark.parametrize(
    "make, field, value",
    [
        (lambda: VehicleParams(sprung_mass_kg=-1.0), "sprung_mass_kg", -1.0),
        (lambda: VehicleParams(pitch_inertia_kg_m2=float("nan")), "pitch_inertia_kg_m2", "nan"),
        (lambda: VehicleParams(track_width_m=float("inf")), "track_width_m", "inf"),
        (lambda: VehicleParams.preset("heavy"), "vehicle.preset", "heavy"),
        (lambda: StrutDesign(charge_pressure_pa=0.0), "charge_pressure_pa", 0.0),
        (lambda: StrutDesign(gas_volume_m3="4.5"), "gas_volume_m3", "4.5"),  # type: ignore[arg-type]
        (lambda: StrutGeometry(polytropic_index=2.0), "polytropic_index", 2.0),
        (lambda: StrutGeometry(damping_law="magic"), "damping_law", "magic"),
        (lambda: RoadConfig(road_class="Z"), "road_class", "Z"),
        (lambda: RoadConfig(road_seed=-3), "road_seed", -3),
        (lambda: RoadConfig(speed_m_s=0.0), "speed_m_s", 0.0),
        (lambda: RunConfig(step_s=0.0), "step_s", 0.0),
        (lambda: RunConfig(duration_s=1.0, warmup_s=2.0), "warmup_s", 2.0),
        (lambda: RunConfig(step_s=7e-4, duration_s=1.0, warmup_s=0.0), "duration_s", 1.0),
        (lambda: SuspensionDesign.from_vector([5e6, 4.5e-3, 5e-3, 5e6, -1.0, 5e-3]), "rear.gas_volume_m3", -1.0),
        (lambda: SuspensionDesign(StrutDesign(8e6), StrutDesign()).check_table2(), "front.charge_pressure_pa", 8e6),
        (lambda: SuspensionDesign(StrutDesign(), StrutDesign(orifice_diameter_m=2e-3)).check_table2(), "rear.orifice_diameter_m", 2e-3),
        (lambda: validate_designs(np.array([[5e6, 4.5e-3, 5e-3, np.nan, 4.5e-3, 5e-3]])), "designs[0].rear.charge_pressure_pa", "nan"),
        (lambda: TwinConfig.from_dict({"road": {"iso_klass": "C"}}), "road.iso_klass", "C"),
        (lambda: TwinConfig.from_dict({"run": {"step_s": -1}}), "run.step_s", -1),
    ],
)
def test_bad_values_raise_naming_field_value_and_range(make, field, value):
    with pytest.raises(ConfigError) as err:
        make()
    assert err.value.field == field
    assert str(value) in str(err.value)
    assert "allowed" in str(err.value) and err.value.allowed


def test_table2_bounds_are_enforced_only_when_asked():
    d = SuspensionDesign(StrutDesign(charge_pressure_pa=9e6), StrutDesign())
    assert d.front.charge_pressure_pa == 9e6  # a legal strut outside the paper's box
    with pytest.raises(ConfigError, match=r"\[2\.5e\+06, 7\.5e\+06\]"):
        d.check_table2()
    SuspensionDesign().check_table2()


def test_design_vector_round_trip():
    d = SuspensionDesign(StrutDesign(7e6, 2.85e-3, 3e-3), StrutDesign(7.2e6, 2.31e-3, 3.69e-3))
    assert SuspensionDesign.from_vector(d.to_vector()) == d
    assert len(SuspensionDesign.VECTOR_NAMES) == 6


def test_yaml_round_trip_every_field(tmp_path):
    cfg = TwinConfig(
        vehicle=VehicleParams.preset("realistic"),
        strut=StrutGeometry(limit_travel_m=0.12, damping_law="linear", linear_damping_n_s_m=3e4),
        design=SuspensionDesign(StrutDesign(7e6, 2.85e-3, 3e-3), StrutDesign(7.2e6, 2.31e-3, 3.69e-3)),
        road=RoadConfig(road_class="D", road_seed=7, correlated_tracks=True, speed_m_s=12.5),
        run=RunConfig(step_s=5e-4, duration_s=30.0, warmup_s=3.0),
    )
    path = tmp_path / "twin.yaml"
    dump_yaml(cfg, path)
    assert load_yaml(path) == cfg


def test_yaml_preset_then_overrides(tmp_path):
    path = tmp_path / "t.yaml"
    path.write_text("preset: realistic\nvehicle:\n  sprung_mass_kg: 40000\nroad:\n  road_class: B\n")
    cfg = load_yaml(path)
    assert cfg.vehicle.pitch_inertia_kg_m2 == 3.0e5 and cfg.vehicle.sprung_mass_kg == 40000
    assert cfg.road.road_class == "B" and cfg.run == RunConfig()
    path.write_text("vehicle:\n  sprung_mass_kg: .nan\n")
    with pytest.raises(ConfigError, match="vehicle.sprung_mass_kg"):
        load_yaml(path)


def test_run_grid_counts():
    run = RunConfig()
    assert run.step_s == 1e-3 and run.n_steps == 20_000 and run.warmup_steps == 2000
    assert RoadConfig().std_m == pytest.approx(math.sqrt(math.pi * 0.01 * 256e-6 / 0.02))
