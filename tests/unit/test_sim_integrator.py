"""Batch integrator: equilibrium, chunked stepping, convergence and stability over the box."""

import itertools

import numpy as np
import pytest

from hp_sim.config import RoadConfig, RunConfig, StrutGeometry, SuspensionDesign, VehicleParams
from hp_sim.integrator import BatchStepper, SimulationError, simulate
from hp_sim.metrics import evaluate_designs, ride_metrics
from hp_sim.road import iso8608_road
from hp_sim.signals import RideSignals

GEOM = StrutGeometry()
LO = np.array([2.5e6, 2.29e-3, 2.5e-3] * 2)
HI = np.array([7.5e6, 6.87e-3, 7.5e-3] * 2)


def box_corners_and_centre() -> np.ndarray:
    corners = np.array(list(itertools.product([0.0, 1.0], repeat=6)))
    return np.vstack([LO + (HI - LO) * corners, 0.5 * (LO + HI)])


@pytest.mark.parametrize("preset", ["paper", "realistic"])
def test_zero_road_stays_at_static_equilibrium(preset):
    vehicle = VehicleParams.preset(preset)
    run = RunConfig(duration_s=10.0, warmup_s=0.0)
    stepper = BatchStepper(box_corners_and_centre()[::8], vehicle, GEOM, run.step_s, full=True)
    out = stepper.advance(np.zeros((run.n_steps + 1, 4)))
    assert np.abs(stepper.state).max() < 1e-9
    # every dynamic output stays zero; strut force equals the static load
    assert np.abs(out[:, :, :17]).max() < 1e-9
    force = out[:, :, 25:29]
    np.testing.assert_allclose(force, np.broadcast_to(vehicle.static_strut_load_n(), force.shape), rtol=1e-12)


def test_chunked_stepping_is_bit_identical_to_one_call():
    vehicle = VehicleParams.preset("paper")
    run = RunConfig(duration_s=3.0, warmup_s=0.0)
    road = iso8608_road(RoadConfig(road_seed=9), vehicle, run).elevation_m
    x = box_corners_and_centre()[::13]
    whole = simulate(x, road, vehicle, GEOM, run, full=True).data
    stepper = BatchStepper(x, vehicle, GEOM, run.step_s, full=True)
    parts, k = [], 0
    for m in [1, 7, 250, 1, 1000, run.n_steps - 1259]:
        parts.append(stepper.advance(road[k : k + m + 1]))
        k += m
    assert k == run.n_steps and stepper.sample == run.n_steps
    np.testing.assert_array_equal(np.concatenate(parts, axis=1), whole)


def test_non_finite_road_is_rejected_and_state_kept():
    vehicle = VehicleParams.preset("paper")
    stepper = BatchStepper(SuspensionDesign(), vehicle, GEOM, 1e-3)
    stepper.advance(np.full((11, 4), 0.01))
    before = stepper.state.copy()
    bad = np.zeros((5, 4))
    bad[2, 1] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        stepper.advance(bad)
    np.testing.assert_array_equal(stepper.state, before)
    assert stepper.sample == 10


def test_divergence_is_reported_not_returned():
    # a 0.5 mm orifice (outside the paper's box) with 5 ms steps and a violent road
    vehicle = VehicleParams.preset("paper")
    design = SuspensionDesign.from_vector([5e6, 4.5e-3, 0.1e-3, 5e6, 4.5e-3, 0.1e-3])
    stepper = BatchStepper(design, vehicle, StrutGeometry(stop_stiffness_n_m=1e9), 5e-3)
    road = np.zeros((400, 4))
    road[1::2, :] = 0.5
    before = stepper.state.copy()
    with pytest.raises(SimulationError, match="non-finite state for design rows \\[0\\] between samples") as caught:
        stepper.advance(road)
    first, last = caught.value.samples  # the step in which the state stopped being finite
    assert last == first + 1 and 0 <= first < 399 and caught.value.rows == (0,)
    finite = BatchStepper(design, vehicle, StrutGeometry(stop_stiffness_n_m=1e9), 5e-3)
    finite.advance(road[: last])  # up to the state before it: every recorded sample finite
    assert np.isfinite(finite.state).all() and finite.sample == first
    with pytest.raises(SimulationError):
        finite.advance(road[first : last + 1])  # and the next step is the one that diverges
    np.testing.assert_array_equal(stepper.state, before)  # the state stays at the last finite one
    assert stepper.sample == 0


@pytest.mark.slow
@pytest.mark.parametrize("preset", ["paper", "realistic"])
def test_default_step_within_half_percent_of_one_eighth_step_over_the_box(preset):
    """Same road input (piecewise linear between the default-grid samples), two steps."""
    vehicle = VehicleParams.preset(preset)
    coarse = RunConfig()
    fine = RunConfig(step_s=coarse.step_s / 8)
    road_c = iso8608_road(RoadConfig(road_seed=1), vehicle, coarse).elevation_m
    tc = np.arange(coarse.n_steps + 1) * coarse.step_s
    tf = np.arange(fine.n_steps + 1) * fine.step_s
    road_f = np.stack([np.interp(tf, tc, road_c[:, i]) for i in range(4)], axis=1)
    x = box_corners_and_centre()
    mc = evaluate_designs(x, road_c, vehicle, GEOM, coarse)
    mf = evaluate_designs(x, road_f, vehicle, GEOM, fine)
    for name in ("accel_cg_rms_m_s2", "accel_front_rms_m_s2", "accel_rear_rms_m_s2", "accel_cg_wk_rms_m_s2",
                 "deflection_rms_m", "wheel_load_rms_n", "deflection_rms_pooled_m", "wheel_load_rms_pooled_n"):
        np.testing.assert_allclose(getattr(mc, name), getattr(mf, name), rtol=5e-3, err_msg=name)


@pytest.mark.parametrize("preset", ["paper", "realistic"])
@pytest.mark.parametrize("road_class", ["C", "E"])
def test_finite_everywhere_in_the_box(preset, road_class):
    vehicle = VehicleParams.preset(preset)
    run = RunConfig(duration_s=6.0, warmup_s=1.0)
    rng = np.random.default_rng(0)
    x = np.vstack([box_corners_and_centre(), LO + (HI - LO) * rng.random((60, 6))])
    road = iso8608_road(RoadConfig(road_class=road_class, road_seed=2), vehicle, run).elevation_m
    sig = simulate(x, road, vehicle, GEOM, run, full=True)
    assert np.isfinite(sig.data).all()
    if road_class == "E":  # a rough road drives the stiff corners onto their stops
        assert sig.group("contact").max() == 1.0


# ---------------------------------------------------------------- hard stop impacts

def _same_road(vehicle, road, run, step_s):
    """The road of ``run`` (1 ms) piecewise linear on a grid of ``step_s``: one input, two steps."""
    coarse = iso8608_road(road, vehicle, run)
    fine = RunConfig(duration_s=run.duration_s, warmup_s=run.warmup_s, step_s=step_s)
    t = np.arange(fine.n_steps + 1) * step_s
    return fine, np.stack([np.interp(t, coarse.time_s, coarse.elevation_m[:, i]) for i in range(4)], axis=1)


@pytest.mark.parametrize("preset", ["paper", "realistic"])
@pytest.mark.parametrize("road_class", ["C", "E"])
def test_runs_on_the_table2_box_never_need_sub_steps(preset, road_class):
    """No step of a Table 2 design on class C or E meets the sub-step criterion, so these runs
    are the plain ROS2 scheme's bit for bit (the paper's results are unchanged)."""
    vehicle = VehicleParams.preset(preset)
    run = RunConfig(duration_s=6.0, warmup_s=1.0)
    rng = np.random.default_rng(0)
    x = np.vstack([box_corners_and_centre(), LO + (HI - LO) * rng.random((60, 6))])
    road = iso8608_road(RoadConfig(road_class=road_class, road_seed=2), vehicle, run).elevation_m
    stepper = BatchStepper(x, vehicle, GEOM, run.step_s)
    out = stepper.advance(road)
    assert stepper.substepped.tolist() == [0] * len(x)
    if road_class == "E":
        assert out[:, :, 13:17].max() == 1.0  # stop contacts happen: they alone do not trigger sub-steps


def test_hard_stop_impacts_on_class_h_at_100_m_s_survive_the_default_step():
    """The paper preset on class H at 100 m/s (elevation rates up to 280 m/s between samples)
    made the state non-finite within 5 s; the steps of the impacts are now redone in sub-steps."""
    vehicle = VehicleParams.preset("paper")
    run = RunConfig(duration_s=5.0, warmup_s=1.0)
    road = iso8608_road(RoadConfig(road_class="H", speed_m_s=100.0), vehicle, run).elevation_m
    stepper = BatchStepper(SuspensionDesign(), vehicle, GEOM, run.step_s, full=True)
    out = stepper.advance(road)
    assert np.isfinite(out).all() and np.isfinite(stepper.state).all()
    assert 0 < stepper.substepped[0] < run.n_steps  # sub-steps where needed, not everywhere
    assert out[0, :, 13:17].mean() > 0.1  # on the stops more than a tenth of the time


def test_halving_the_step_through_hard_stop_impacts_changes_the_metrics_by_under_half_a_percent():
    """Class H at 100 m/s (realistic preset, 5 s): at 1 ms about a quarter of the steps are redone
    in sub-steps; at 0.5 and 0.25 ms none. Every RMS metric and maximum agrees with the
    0.25 ms run within 0.5 %, the bound the default step meets on the Table 2 box against
    1/8 ms (measured here: at most 0.19 %, the front acceleration). The body rolls over in
    this run (the model is far outside its validity, which the metrics flag): what is tested
    is the integration of the equations through the impacts, not the truck."""
    vehicle = VehicleParams.preset("realistic")
    road, base = RoadConfig(road_class="H", speed_m_s=100.0), RunConfig(duration_s=5.0, warmup_s=1.0)
    metrics, redone = {}, {}
    for step_s in (1e-3, 5e-4, 2.5e-4):
        run, z = _same_road(vehicle, road, base, step_s)
        stepper = BatchStepper(SuspensionDesign(), vehicle, GEOM, step_s)
        out = stepper.advance(z)
        metrics[step_s] = ride_metrics(RideSignals(np.arange(run.n_steps) * step_s, out), vehicle, GEOM, run)
        redone[step_s] = int(stepper.substepped[0])
    assert redone[1e-3] > 0.1 * base.n_steps  # the sub-steps are what is being tested
    for name in ("accel_cg_rms_m_s2", "accel_front_rms_m_s2", "accel_rear_rms_m_s2", "deflection_rms_m",
                 "wheel_load_rms_n", "deflection_rms_pooled_m", "wheel_load_rms_pooled_n", "roll_max_abs_rad",
                 "pitch_max_abs_rad"):
        for step_s in (1e-3, 5e-4):
            np.testing.assert_allclose(getattr(metrics[step_s], name), getattr(metrics[2.5e-4], name), rtol=5e-3,
                                       err_msg=f"{name} at {step_s} s")
