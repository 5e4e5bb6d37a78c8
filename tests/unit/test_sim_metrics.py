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


# ---------------------------------------------------------------- where the model holds

def _flat_run(n: int = 1000) -> tuple[RunConfig, np.ndarray]:
    """A 1 s run without warm-up and telemetry of one design at rest (every channel 0)."""
    return RunConfig(duration_s=n * 1e-3, warmup_s=0.0), np.zeros((1, n, N_METRIC))


def test_each_validity_limit_is_flagged_with_its_value_and_limit():
    from hp_sim.metrics import validity_violations

    run, rest = _flat_run()
    assert ride_metrics(RideSignals(np.arange(1000) * 1e-3, rest), PAPER, GEOM, run).model_valid.tolist() == [True]
    static = np.asarray(PAPER.static_wheel_load_n())
    kl, kd = group_start("wheel_load"), group_start("deflection")
    cases = {
        "roll": (4, 0, 0.31, "max |roll| = 0.31 rad > 0.3 rad"),
        "pitch": (3, 0, -0.4, "max |pitch| = 0.4 rad > 0.3 rad"),
        "load": (kl + 2, 0, 3.5 * static[2], f"wheel load RL = {4.5 * static[2] / 1e3:.4g} kN > 4 x its static"),
        "stop": (kd + 1, 0, -0.16, "strut FR deflection 0.16 m > 0.15 m (5 cm into its stop)"),
    }
    for name, (channel, _, value, text) in cases.items():
        data = rest.copy()
        data[0, 500, channel] = value  # one sample beyond the limit is enough
        m = ride_metrics(RideSignals(np.arange(1000) * 1e-3, data), PAPER, GEOM, run)
        assert m.model_valid.tolist() == [False], name
        assert [v for v in validity_violations(m, 0, PAPER, GEOM) if v.startswith(text)], (name, validity_violations(m, 0, PAPER, GEOM))
    # the tyre in tension: 10 samples of 1000 (1 %) are allowed, 11 are not
    for k, valid in ((10, True), (11, False)):
        data = rest.copy()
        data[0, :k, kl] = -1.01 * static[0]
        m = ride_metrics(RideSignals(np.arange(1000) * 1e-3, data), PAPER, GEOM, run)
        assert m.lift_off_fraction[0, 0] == pytest.approx(k / 1000) and bool(m.model_valid[0]) is valid
    assert validity_violations(m, 0, PAPER, GEOM) == [
        "tyre FL in tension (lifted off) 1.1 % of the time > 1 % (the model's tyre pulls where a real one leaves the ground)"]
    np.testing.assert_allclose(m.wheel_load_max_n[0], static)  # the largest total load: the static one


def test_the_paper_road_over_the_table2_box_stays_inside_the_model():
    """The study's road (class C, seed 0, 20 s) on every corner of the box: all valid, so no
    result of the study changes."""
    import itertools

    lo, hi = np.array([2.5e6, 2.29e-3, 2.5e-3] * 2), np.array([7.5e6, 6.87e-3, 7.5e-3] * 2)
    x = lo + (hi - lo) * np.array(list(itertools.product([0.0, 1.0], repeat=6)))
    for preset in ("paper", "realistic"):
        vehicle = VehicleParams.preset(preset)
        road = iso8608_road(RoadConfig(), vehicle, RunConfig())
        m = evaluate_designs(x, road.elevation_m, vehicle, GEOM, RunConfig())
        assert m.model_valid.all(), preset


def test_class_h_at_100_m_s_is_reported_outside_the_model_and_never_ranked_feasible():
    """Class H at 100 m/s: roll beyond 1 rad, wheel loads of several MN. The run is scored, and
    flagged; an eq. 20-feasible run outside the model ranks as infeasible."""
    import dataclasses

    from hp_sim.config import TwinConfig
    from hp_sim.constraints import INFEASIBLE_OFFSET
    from hp_sim.metrics import validity_violations
    from hp_sim.scoring import Scorer, fitness

    config = TwinConfig(road=RoadConfig(road_class="H", speed_m_s=100.0), run=RunConfig(duration_s=5.0, warmup_s=1.0))
    a = Scorer().evaluate([SuspensionDesign()], config)
    m = a.metrics
    assert m is not None and not m.model_valid[0] and m.roll_max_abs_rad[0] > 1.0
    texts = validity_violations(m, 0, config.vehicle, config.strut)
    assert texts[0].startswith("max |pitch|") or texts[0].startswith("max |roll|")
    assert any(t.startswith("wheel load") for t in texts) and any(t.startswith("tyre") for t in texts), texts
    assert a.fitness[0] >= INFEASIBLE_OFFSET
    # a run that meets eq. 20 but left the model: infeasible, not its objective J
    c = TwinConfig(run=RunConfig(duration_s=2.0, warmup_s=0.5))
    good = Scorer().evaluate([SuspensionDesign()], c).metrics
    assert good is not None and good.feasible[0] and good.model_valid[0]
    outside = dataclasses.replace(good, model_valid=np.array([False]))
    assert fitness(good, good)[0] == pytest.approx(1.0)
    assert fitness(outside, good)[0] == INFEASIBLE_OFFSET


def test_hp_sim_run_says_when_a_run_leaves_the_model(capsys):
    assert cli_main(["--road-class", "H", "--speed-m-s", "100", "--duration-s", "5", "--warmup-s", "1"]) == 0
    out = capsys.readouterr().out
    assert "model valid                        False" in out and "  outside the model: max |" in out


def test_the_one_pass_moments_equal_numpys_with_nan_and_infinities():
    """ride_metrics' single pass (sum of squares, extremes, samples with a tyre in tension) against
    numpy's reductions on the same samples: a NaN sample makes its channel's RMS and extremes NaN
    (and the run invalid), an infinity is kept as it is."""
    run = RunConfig(duration_s=1.0, warmup_s=0.25)
    n = run.n_steps
    rng = np.random.default_rng(5)
    data = rng.standard_normal((4, n, N_METRIC)) * 1e-3
    kl = group_start("wheel_load")
    static = np.asarray(PAPER.static_wheel_load_n())
    data[:, :, kl:kl + 4] = rng.standard_normal((4, n, 4)) * static  # a sixth of the samples in tension
    data[1, 600, 3] = math.nan  # pitch
    data[2, 700, kl + 1] = math.inf
    data[3, 400, 0] = -math.inf
    with np.errstate(invalid="ignore"):  # (the weighted RMS of an infinite sample)
        m = ride_metrics(RideSignals(np.arange(n) * run.step_s, data), PAPER, StrutGeometry(), run)
    d = data[:, 250:, :]
    with np.errstate(invalid="ignore", over="ignore"):
        rms = np.sqrt((d * d).mean(axis=1))
    np.testing.assert_allclose(m.accel_cg_rms_m_s2, rms[:, 0], rtol=1e-12)
    np.testing.assert_allclose(m.wheel_load_rms_n, rms[:, kl:kl + 4], rtol=1e-12)
    assert m.wheel_load_rms_n[2, 1] == math.inf and math.isnan(m.pitch_max_abs_rad[1])
    assert m.accel_cg_rms_m_s2[3] == math.inf
    np.testing.assert_array_equal(m.pitch_max_abs_rad[[0, 2, 3]], np.abs(d[[0, 2, 3], :, 3]).max(axis=1))
    np.testing.assert_array_equal(m.wheel_load_max_n, d[:, :, kl:kl + 4].max(axis=1) + static)
    np.testing.assert_array_equal(m.lift_off_fraction, (d[:, :, kl:kl + 4] < -static).mean(axis=1))
    assert 0.1 < m.lift_off_fraction.min() and list(m.model_valid) == [False] * 4
