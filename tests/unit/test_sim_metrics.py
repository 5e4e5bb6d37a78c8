"""Ride metrics, ISO 2631-1 weighting, objective and the hp-sim-run command."""

import json
import math

import numpy as np
import pytest

from hp_sim.cli import main as cli_main
from hp_sim.config import CornerDesign, RoadConfig, RunConfig, StrutDesign, StrutGeometry, SuspensionDesign, VehicleParams
from hp_sim.metrics import comfort_reading, evaluate_designs, objective, ride_metrics, weighted_rms, wk_weighting
from hp_sim.road import iso8608_road
from hp_sim.signals import N_METRIC, RideSignals, group_start

PAPER = VehicleParams.preset("paper")
GEOM = StrutGeometry()


# ISO 2631-1:1997 Table 3, W_k x 1000 (band-limited, at third-octave centre frequencies)
WK_TABLE = {1.0: 482, 2.0: 531, 4.0: 967, 5.0: 1039, 8.0: 1036, 16.0: 768, 31.5: 405, 63.0: 186}


def test_wk_weighting_matches_the_standard_table():
    for f, w in WK_TABLE.items():
        assert wk_weighting(np.array([f]))[0] == pytest.approx(w / 1000, rel=0.03), f


def test_weighted_rms_of_a_sinusoid_is_gain_times_rms():
    step, n = 1e-3, 20_000
    t = np.arange(n) * step
    for f in (1.0, 5.0, 20.0):
        x = 0.8 * np.sin(2 * math.pi * f * t)
        assert weighted_rms(x, step) == pytest.approx(wk_weighting(np.array([f]))[0] * 0.8 / math.sqrt(2), rel=1e-9)


def test_comfort_scale_reading():
    assert comfort_reading(0.2) == "not uncomfortable"
    assert comfort_reading(0.4) == "a little uncomfortable"
    assert comfort_reading(3.0) == "extremely uncomfortable"


def _synthetic(n=5000, step=1e-3):
    t = np.arange(n) * step
    data = np.zeros((1, n, N_METRIC))
    data[0, :, 0] = 2.0 * np.sin(2 * math.pi * 3 * t)  # CG accel RMS sqrt(2)
    data[0, :, 3] = np.radians(1.0)  # pitch 1 deg
    data[0, :, 4] = -np.radians(7.0) * (t > 4.0)  # roll 7 deg at the end
    k = group_start("deflection")
    data[0, :, k : k + 4] = [0.01, -0.02, 0.03, 0.04]
    k = group_start("contact")
    data[0, t >= 3.0, k] = 1.0
    return RideSignals(t, data)


def test_ride_metrics_on_synthetic_telemetry():
    run = RunConfig(duration_s=5.0, warmup_s=1.0)
    m = ride_metrics(_synthetic(), PAPER, GEOM, run)
    assert m.accel_cg_rms_m_s2[0] == pytest.approx(math.sqrt(2), rel=1e-3)
    np.testing.assert_allclose(m.deflection_rms_m[0], [0.01, 0.02, 0.03, 0.04])
    assert m.deflection_rms_pooled_m[0] == pytest.approx(math.sqrt((1 + 4 + 9 + 16) / 4) * 0.01)
    assert m.pitch_max_abs_rad[0] == pytest.approx(math.radians(1))
    assert m.stop_contact_time_s[0, 0] == pytest.approx(2.0) and m.stop_contact_time_s[0, 1] == 0
    # deflection limit f_d/3 = 33.3 mm: the 40 mm RR corner breaks it; roll 7 deg > 6 deg
    assert m.deflection_margin[0] == pytest.approx(1 - 0.04 / (0.1 / 3))
    assert m.roll_margin[0] == pytest.approx(1 - 7 / 6)
    assert m.pitch_margin[0] == pytest.approx(2 / 3)
    assert not m.feasible[0]


def test_objective_of_the_baseline_is_exactly_one_and_weights_add_up():
    run = RunConfig(duration_s=6.0)
    road = iso8608_road(RoadConfig(road_seed=0), PAPER, run).elevation_m
    x = np.array([SuspensionDesign().to_vector(), [7e6, 2.85e-3, 3e-3, 7.2e6, 2.31e-3, 3.69e-3]])
    m = evaluate_designs(x, road, PAPER, GEOM, run)
    j = objective(m, m.select([0]))
    assert j[0] == 1.0
    expected = (0.5 * m.accel_cg_rms_m_s2[1] / m.accel_cg_rms_m_s2[0]
                + 0.3 * m.deflection_rms_pooled_m[1] / m.deflection_rms_pooled_m[0]
                + 0.2 * m.wheel_load_rms_pooled_n[1] / m.wheel_load_rms_pooled_n[0])
    assert j[1] == pytest.approx(expected, rel=1e-14)


def test_grouped_evaluation_equals_one_batch():
    run = RunConfig(duration_s=3.0, warmup_s=1.0)
    road = iso8608_road(RoadConfig(road_seed=1), PAPER, run).elevation_m
    rng = np.random.default_rng(1)
    lo, hi = np.array([2.5e6, 2.29e-3, 2.5e-3] * 2), np.array([7.5e6, 6.87e-3, 7.5e-3] * 2)
    x = lo + (hi - lo) * rng.random((7, 6))
    one = evaluate_designs(x, road, PAPER, GEOM, run)
    grouped = evaluate_designs(x, road, PAPER, GEOM, run, max_bytes=3 * run.n_steps * N_METRIC * 8)
    for row in range(7):
        assert one.row(row) == grouped.row(row)


def test_cli_prints_and_writes_json(tmp_path, capsys):
    out = tmp_path / "m.json"
    assert cli_main(["--duration-s", "4", "--front-pa-mpa", "7", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    # the axle flag sets both struts of its axle; the design is reported per corner
    assert data["design"]["fl"]["charge_pressure_pa"] == data["design"]["fr"]["charge_pressure_pa"] == 7e6
    assert data["design"]["rl"]["charge_pressure_pa"] == data["baseline"]["rl"]["charge_pressure_pa"] == 5e6
    assert data["metrics"]["feasible"] in (True, False)
    assert 0 < data["objective"] < 2
    assert "objective J" in capsys.readouterr().out
    assert cli_main(["--duration-s", "4", "--front-va-l", "-1"]) == 2
    assert "front.gas_volume_m3" in capsys.readouterr().err
    assert cli_main(["--duration-s", "4", "--rr-dd-mm", "0"]) == 2
    assert "rr.orifice_diameter_m" in capsys.readouterr().err


def test_cli_corner_flags_set_one_strut_after_the_axle_flags(tmp_path):
    out = tmp_path / "m.json"
    assert cli_main(["--duration-s", "4", "--front-pa-mpa", "7", "--fl-pa-mpa", "6", "--rl-va-l", "3", "--json", str(out)]) == 0
    design = CornerDesign.from_dict(json.loads(out.read_text())["design"])
    assert design == CornerDesign(StrutDesign(6e6), StrutDesign(7e6), StrutDesign(gas_volume_m3=3e-3), StrutDesign())
