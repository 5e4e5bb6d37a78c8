"""What the nodes rely on, without processes: message conversions, the constraint table,
the ranking the simulator reports, Imu frames."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pytest

from hp_sim.config import ConfigError, CornerDesign, RunConfig, StrutDesign, StrutGeometry, SuspensionDesign, TwinConfig
from hp_sim.constraints import CONSTRAINT_NAMES, constraint_rows, margins_from_rows, ranked_fitness, topped_out_fitness
from hp_sim.metrics import evaluate_designs, objective
from hp_sim.road import iso8608_road

SHORT = TwinConfig(run=RunConfig(duration_s=3.0, warmup_s=1.0))
#: 30 mm limit travel: the deflection constraint (10 mm) bites for some designs
TIGHT = dataclasses.replace(SHORT, strut=StrutGeometry(limit_travel_m=0.03))


@pytest.fixture(scope="module")
def scored() -> dict[str, Any]:
    """Random Table 2 designs (feasible and not) scored on one short road, with the baseline."""
    rng = np.random.default_rng(11)
    lo = np.array([2.5e6, 2.29e-3, 2.5e-3] * 2)
    hi = np.array([7.5e6, 6.87e-3, 7.5e-3] * 2)
    x = lo + (hi - lo) * rng.random((12, 6))
    c = TIGHT
    road = iso8608_road(c.road, c.vehicle, c.run)
    metrics = evaluate_designs(x, road.elevation_m, c.vehicle, c.strut, c.run)
    baseline = evaluate_designs(SuspensionDesign(), road.elevation_m, c.vehicle, c.strut, c.run)
    assert 0 < metrics.feasible.sum() < len(metrics)  # both kinds present
    return {"x": x, "metrics": metrics, "baseline": baseline, "config": c, "road": road}


# ------------------------------------------------------------------------------ pure cores


def test_constraint_rows_give_back_the_metric_margins_bit_for_bit(scored: dict) -> None:
    m, c = scored["metrics"], scored["config"]
    for i in range(len(m)):
        rows = constraint_rows(m, i, scored["x"][i], c.vehicle, c.strut)
        assert tuple(r.name for r in rows) == CONSTRAINT_NAMES
        margins = margins_from_rows(rows)
        for name, value in margins.items():
            assert value == getattr(m, name)[i], name  # exactly, not approximately
        assert all(r.satisfied for r in rows[:4]) == bool(m.feasible[i])
        assert rows[0].value == m.deflection_rms_m[i].max() and rows[0].limit == pytest.approx(0.01)
        assert rows[4].satisfied and rows[5].satisfied  # Table 2 precharges are below p_b


def test_margins_need_every_eq20_row() -> None:
    with pytest.raises(ValueError, match="rms_deflection"):
        margins_from_rows([])


def test_the_simulators_ranking_is_the_optimisers_fitness(scored: dict) -> None:
    from hp_optimizer.problem import SuspensionProblem
    from hp_sim.scoring import fitness

    m, base = scored["metrics"], scored["baseline"]
    np.testing.assert_array_equal(ranked_fitness(objective(m, base), m), fitness(m, base))
    # topped-out struts (a 20 000 mm^2 piston puts p_b front at 6 MPa): the library's encoding
    cfg = dataclasses.replace(SHORT, strut=StrutGeometry(piston_area_m2=0.02))
    x = np.array([[7.0e6, 4.5e-3, 5e-3, 5e6, 4.5e-3, 5e-3], [6.5e6, 3e-3, 3e-3, 7.4e6, 3e-3, 3e-3]])
    problem = SuspensionProblem(cfg)
    assert not problem.assess(x).simulated.any()
    np.testing.assert_array_equal(topped_out_fitness(x, cfg.vehicle, cfg.strut), problem.evaluate(x))


# ------------------------------------------------------------------------------ messages

ros = pytest.mark.ros


@ros
def test_design_messages_round_trip_and_bad_values_name_the_field() -> None:
    from hp_msgs.msg import StrutParams, SuspensionParams
    from hp_ros.convert import design_from_msg, design_to_msg, params_unset

    assert params_unset(SuspensionParams())
    d = SuspensionDesign.from_vector([7.0e6, 2.85e-3, 3.0e-3, 7.2e6, 2.31e-3, 3.69e-3])
    msg = design_to_msg(d)  # an axle-symmetric design: both forms filled
    assert msg.fl == msg.fr == msg.front and msg.rl == msg.rr == msg.rear and msg.front.charge_pressure_pa == 7.0e6
    assert design_from_msg(msg) == d.corners() and not params_unset(msg)
    # the axle form of earlier releases: front -> FL, FR; rear -> RL, RR
    old = SuspensionParams(front=msg.front, rear=msg.rear)
    assert design_from_msg(old) == d
    for value in (math.nan, math.inf, 0.0, -1.0):
        old.rear.gas_volume_m3 = value
        with pytest.raises(ConfigError) as err:
            design_from_msg(old, "designs[3].")
        assert err.value.field == "designs[3].rear.gas_volume_m3"
    # one strut losing gas: per corner, and the axle fields of the reply stay zero
    leak = CornerDesign(d.front, d.front, StrutDesign(3.5e6, 2.31e-3, 3.69e-3), d.rear)
    msg = design_to_msg(leak)
    assert msg.rl.charge_pressure_pa == 3.5e6 and msg.front == StrutParams() and msg.rear == StrutParams()
    assert design_from_msg(msg) == leak
    msg.rl.gas_volume_m3 = math.nan
    with pytest.raises(ConfigError) as err:
        design_from_msg(msg, "params.")
    assert err.value.field == "params.rl.gas_volume_m3"
    # both forms, disagreeing: refused, naming the axle field
    both = design_to_msg(leak)
    both.rear = StrutParams(charge_pressure_pa=7.2e6, gas_volume_m3=2.31e-3, orifice_diameter_m=3.69e-3)
    with pytest.raises(ConfigError) as err:
        design_from_msg(both)
    assert err.value.field == "rear.charge_pressure_pa" and "rl.charge_pressure_pa = 3500000.0" in str(err.value)


@ros
def test_run_settings_fill_defaults_and_name_bad_fields() -> None:
    from hp_msgs.msg import RunSettings
    from hp_ros.convert import config_to_settings, settings_to_config

    base = TwinConfig.default("realistic")
    c = settings_to_config(RunSettings(), base)  # all "default"
    assert c.run == base.run and c.vehicle == base.vehicle and c.road == dataclasses.replace(base.road, road_seed=0)
    s = config_to_settings(SHORT, vehicle_preset="paper")
    assert settings_to_config(s, base) == dataclasses.replace(SHORT, design=base.design)
    for field_name, value, named in (("duration_s", -1.0, "settings.duration_s"), ("step_s", 0.01, "settings.step_s"),
                                     ("road_class", "Z", "settings.road_class"), ("vehicle_preset", "van", "settings.vehicle_preset")):
        bad = config_to_settings(SHORT)
        setattr(bad, field_name, value)
        with pytest.raises(ConfigError) as err:
            settings_to_config(bad, base)
        assert err.value.field == named


@ros
def test_run_metrics_messages_give_back_the_same_metrics_and_fitness(scored: dict) -> None:
    import dataclasses as dc

    from hp_ros.convert import is_simulated, metrics_from_msgs, metrics_to_msg, unsimulated_metrics_msg
    from hp_sim.scoring import fitness

    m, base, c, x = scored["metrics"], scored["baseline"], scored["config"], scored["x"]
    j = objective(m, base)
    msgs = [metrics_to_msg(m, i, SuspensionDesign.from_vector(x[i]), c, float(j[i])) for i in range(len(m))]
    back = metrics_from_msgs(msgs)
    for f in dc.fields(m):
        np.testing.assert_array_equal(getattr(back, f.name), getattr(m, f.name), err_msg=f.name)
    np.testing.assert_array_equal(fitness(back, base), fitness(m, base))
    assert [msg.feasible for msg in msgs] == m.feasible.tolist()
    assert all(msg.samples_scored == 2000 for msg in msgs)
    # a design that was not simulated has no metrics to give back
    none = unsimulated_metrics_msg(SuspensionDesign(), c)
    assert not is_simulated(none) and not none.feasible and math.isnan(none.objective)
    with pytest.raises(ValueError, match="metrics\\[1\\]"):
        metrics_from_msgs([msgs[0], none])


@ros
def test_params_file_sets_the_twelve_corner_parameters() -> None:
    import yaml

    from hp_ros.convert import DESIGN_PARAMETERS
    from hp_sim.config import params_file_text

    d = SuspensionDesign.from_vector([7.0e6, 2.85e-3, 3.0e-3, 7.2e6, 2.31e-3, 3.69e-3])
    data = yaml.safe_load(params_file_text(d, comment="best of a run"))
    flat = {f"{corner}.{k}": v for corner, fields in data["/**"]["ros__parameters"].items() for k, v in fields.items()}
    assert tuple(flat) == DESIGN_PARAMETERS and tuple(flat.values()) == d.corners().to_vector()


@ros
def test_imu_frames_follow_rep103() -> None:
    from hp_ros.convert import body_angular_velocity, body_specific_force, rep103_attitude, rpy_quaternion

    a, d = 2.8, 1.15
    for pitch, roll in ((0.02, 0.0), (0.0, -0.03), (-0.01, 0.025)):
        r, p = rep103_attitude(pitch, roll)
        x, y, z, w = rpy_quaternion(r, p)
        rot = np.array([
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ])
        # the front-left body point: -a sin(theta) + d sin(phi), to first order as in eq. 17 (paper angles)
        front_left = rot @ np.array([a, d, 0.0])
        assert front_left[2] == pytest.approx(-a * math.sin(pitch) + d * math.sin(roll) * math.cos(pitch), abs=1e-15)
        # an accelerometer at rest reads g "up" in the body frame, and |f| = g + a_z
        f = np.array(body_specific_force(r, p, 0.7, 9.81))
        np.testing.assert_allclose(rot @ f, [0.0, 0.0, 9.81 + 0.7], atol=1e-12)
    assert body_angular_velocity(0.0, 0.1, -0.2) == (0.1, -0.2, -0.0)
