"""Bad input to the road node and the simulator, on the harness: each bad request, parameter
or road sample is refused in one line naming the field, the value and the limit, the state
stays as it was, and the node keeps serving (every test ends with a normal request, whose
result equals the library's where it is a batch or an episode).

Parameters are set in-process (``node.set_parameters``: the on-set callbacks a ``ros2 param
set`` reaches); the designs, batches and episodes go through their services and action.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from simulator_support import (
    SIM_WAIT_S,
    Clients,
    axle_design,
    design_msg,
    road_samples,
    set_parameter,
    settings,
    statuses,
    the_library_fitness,
    values,
    vector,
)

pytestmark = pytest.mark.ros

DURATION_S, WARMUP_S, STEP_S = 2.0, 0.5, 1.0e-3
BASELINE = axle_design(5e6, 4.5e-3, 5e-3)


def _sim(twin: Any, ns: str, **parameters: Any) -> tuple[Any, Clients]:
    """A simulator (2 s runs, 0.5 s warm-up) in ``ns`` and the test's clients of it."""
    from hp_ros.nodes.simulator_node import SimulatorNode

    sim = twin.add(SimulatorNode, namespace=ns, **{"duration_s": DURATION_S, "warmup_s": WARMUP_S, **parameters})
    return sim, Clients(twin, twin.node(f"client{ns.replace('/', '_')}"), ns)


def _settings(**changes: Any) -> Any:
    run = {"duration_s": DURATION_S, "warmup_s": WARMUP_S, "road_seed": 3, **changes}
    return settings(**run)


def _still_equals_the_library(c: Clients) -> None:
    """A normal batch and a normal episode after a refusal: the library's fitness, bit for bit."""
    x = (6.5e6, 3e-3, 3.5e-3, 6.5e6, 3e-3, 3.5e-3)
    expected = the_library_fitness(x, DURATION_S, WARMUP_S, road_seed=3)
    reply = c.batch([axle_design(*x[:3])], _settings())
    assert reply.success, reply.reason
    np.testing.assert_allclose(reply.fitness, expected.fitness, rtol=1e-12)
    result, _ = c.episode(axle_design(*x[:3]), _settings())
    assert result.success, result.reason
    assert result.metrics.objective == pytest.approx(float(expected.objective[0]), rel=1e-12)


BAD_REQUESTS = [
    ("front.charge_pressure_pa", math.nan, "front.charge_pressure_pa"),
    ("front.gas_volume_m3", math.inf, "front.gas_volume_m3"),
    ("rear.orifice_diameter_m", -math.inf, "rear.orifice_diameter_m"),
    ("rear.gas_volume_m3", 0.0, "rear.gas_volume_m3"),
    ("front.orifice_diameter_m", -3.0e-3, "front.orifice_diameter_m"),
    ("rear.charge_pressure_pa", 8.0e6, "[2.5e+06, 7.5e+06] Pa"),  # above the Table 2 box
    ("front.gas_volume_m3", 2.0e-3, "[0.00229, 0.00687] m^3"),  # below the Table 2 box
    ("rear.orifice_diameter_m", 0.02, "[0.0025, 0.0075] m"),
]


def test_every_kind_of_bad_request_is_rejected_and_leaves_state_unchanged(twin: Any) -> None:
    from hp_msgs.srv import SetSuspensionParams
    from hp_ros.convert import DESIGN_PARAMETERS
    from hp_sim.config import SuspensionDesign

    sim, clients = _sim(twin, "/twin")
    wide_sim, wide = _sim(twin, "/wide", enforce_table2=False)
    current = vector(clients.design())

    def ros_parameters() -> tuple[float, ...]:  # the twelve corner parameters, as the six of the axle form
        corners = [p.value for p in sim.get_parameters(list(DESIGN_PARAMETERS))]
        assert corners[0:3] == corners[3:6] and corners[6:9] == corners[9:12], corners
        return tuple(corners[0:3] + corners[6:9])

    assert ros_parameters() == current
    for field_name, value, expected in BAD_REQUESTS:
        x = dict(zip(SuspensionDesign.VECTOR_NAMES, current))
        x[field_name] = value
        request = SetSuspensionParams.Request()
        for axle in ("front", "rear"):  # set the raw value: the message carries NaN / inf as they are
            for f in ("charge_pressure_pa", "gas_volume_m3", "orifice_diameter_m"):
                setattr(getattr(request.params, axle), f, x[f"{axle}.{f}"])
        reply = clients.call(clients.set, request, f"set with {field_name} = {value}")
        assert not reply.success, (field_name, value)
        assert field_name in reply.reason and expected in reply.reason, reply.reason
        assert vector(reply.params) == current
        assert vector(clients.design()) == current
        assert ros_parameters() == current
        # the same value as a ROS parameter (a corner of that axle) is refused too
        corner = field_name.replace("front.", "fr.").replace("rear.", "rl.")
        result = set_parameter(sim, corner, value)
        assert not result.successful and corner in result.reason, result.reason
        assert ros_parameters() == current

    # a topped-out strut (precharge above the static gas pressure, ~12.7 MPa front) on the
    # simulator that does not enforce Table 2
    wide_current = vector(wide.design())
    topped = list(SuspensionDesign().to_vector())
    topped[0] = 13.0e6
    reply = wide.put(design_msg(topped))
    assert not reply.success and "fl.charge_pressure_pa" in reply.reason and "static gas pressure" in reply.reason
    assert vector(wide.design()) == wide_current
    assert wide_sim.get_parameter("fl.charge_pressure_pa").value == wide_current[0]
    # ... an episode of it is refused, a batch reports it as not simulated and ranks it last
    result, _ = wide.episode(design_msg(topped), _settings())
    assert not result.success and "fl.charge_pressure_pa" in result.reason
    designs = [design_msg(topped), design_msg(SuspensionDesign().to_vector())]
    scored = wide.batch(designs, _settings())
    assert scored.success, scored.reason
    assert scored.metrics[0].samples_scored == 0 and not scored.metrics[0].feasible
    assert [c.name for c in scored.metrics[0].constraints if not c.satisfied] == ["precharge_fl", "precharge_fr"]
    assert scored.fitness[0] > 2e6 > 1.0 == pytest.approx(scored.fitness[1])
    # and a batch with a NaN is refused as a whole, naming the design and field
    designs[1].rear.gas_volume_m3 = math.nan
    scored = wide.batch(designs, _settings())
    assert not scored.success and "designs[1].rear.gas_volume_m3" in scored.reason and not scored.metrics
    _still_equals_the_library(clients)


def test_road_csv_typo_at_run_time_is_refused_and_the_road_node_lives(twin: Any, tmp_path: Any) -> None:
    """A missing file, a directory or a CSV of semicolons set at run time is refused, and the
    road node keeps its road and serves the next stream."""
    from std_srvs.srv import Trigger

    from hp_msgs.msg import RunMetrics
    from hp_ros.nodes.road_node import RoadNode
    from hp_ros.qos import latched_qos
    from hp_sim.config import RoadConfig, RunConfig, VehicleParams
    from hp_sim.road import iso8608_road, save_road_csv

    good = tmp_path / "road.csv"
    save_road_csv(iso8608_road(RoadConfig(road_seed=2), VehicleParams.preset("paper"),
                               RunConfig(duration_s=DURATION_S, warmup_s=0.0)), good)
    metrics = twin.collect(RunMetrics, "/refuse/run_metrics", latched_qos(10))
    _, clients = _sim(twin, "/refuse")
    road = twin.add(RoadNode, namespace="/refuse", source="csv", road_csv=str(good), duration_s=DURATION_S,
                    autostart=False)
    semicolons = tmp_path / "semi.csv"
    semicolons.write_text(good.read_text().replace(",", ";"))
    for value, allowed in ((str(tmp_path / "missing.csv"), "an existing road CSV file"),
                           (str(tmp_path), "not a directory"),
                           (str(semicolons), "allowed: commas")):
        result = set_parameter(road, "road_csv", value)
        assert not result.successful, value
        assert "csv" in result.reason and allowed in result.reason, result.reason
        assert road.get_parameter("road_csv").value == str(good)  # state unchanged
    result = set_parameter(road, "duration_s", 1.0e5)  # 1e8 samples: refused before allocating anything
    assert not result.successful and "max_run_samples = 2000000" in result.reason, result.reason
    assert road.get_parameter("duration_s").value == DURATION_S
    # still serving: the restarted stream drives a whole scored run
    assert clients.call(clients.restart, Trigger.Request(), "road restart").success
    twin.until(lambda: metrics, SIM_WAIT_S, "the RunMetrics of the restarted CSV stream", step_s=0.05)
    assert metrics[0].samples_scored == int(round((DURATION_S - WARMUP_S) / STEP_S))


def test_a_nan_road_elevation_is_refused_on_diagnostics_and_the_simulator_lives(twin: Any) -> None:
    from diagnostic_msgs.msg import DiagnosticArray

    from hp_msgs.msg import RoadExcitation, RunMetrics
    from hp_ros.qos import latched_qos, stream_qos

    diagnostics = twin.collect(DiagnosticArray, "/diagnostics", 100)
    metrics = twin.collect(RunMetrics, "/refuse/run_metrics", latched_qos(10))
    _sim(twin, "/refuse", diagnostics_period_s=0.2)
    pub = twin.node("road_source").create_publisher(RoadExcitation, "/refuse/road", stream_qos())
    twin.until(lambda: pub.get_subscription_count() >= 1, SIM_WAIT_S, "the simulator's road subscription")

    def errors(text: str) -> list[Any]:
        """ERROR reports of the live run whose newest event holds ``text``."""
        return [st for st in statuses(diagnostics, "hp_twin/refuse/simulator/live_run")
                if st.level == b"\x02" and text in values(st)["last_event"]]

    first = road_samples(1)[0]
    first.elevation_m[0] = math.nan  # the first sample of a stream
    pub.publish(first)
    twin.until(lambda: errors("allowed: finite elevations"), SIM_WAIT_S, "an ERROR status for the NaN stream start")
    assert "elevation_m = [nan, " in values(errors("allowed: finite elevations")[0])["last_event"]
    samples = road_samples(30)
    samples[20].elevation_m[2] = math.nan  # and one in the middle of a stream
    for msg in samples:
        pub.publish(msg)
    twin.until(lambda: errors("sample 20 has a non-finite elevation"), SIM_WAIT_S, "an ERROR status naming sample 20")
    assert int(values(errors("sample 20")[-1])["errors_total"]) == 2
    # still alive and serving: a whole clean stream is run and scored
    for msg in road_samples(int(round(DURATION_S / STEP_S)) + 1):
        pub.publish(msg)
    twin.until(lambda: metrics, SIM_WAIT_S, "the clean stream's RunMetrics", step_s=0.05)
    assert metrics[0].samples_scored == int(round((DURATION_S - WARMUP_S) / STEP_S))
    assert math.isfinite(metrics[0].objective)


def test_a_read_only_twin_refuses_every_write_and_counts_them(twin: Any) -> None:
    """A shadow twin of a real truck: no client on the domain may change its struts."""
    from diagnostic_msgs.msg import DiagnosticArray

    from hp_msgs.msg import StrutParams, SuspensionParams

    diagnostics = twin.collect(DiagnosticArray, "/diagnostics", 100)
    sim, clients = _sim(twin, "/shadow", read_only=True, diagnostics_period_s=0.2)
    design = SuspensionParams(front=StrutParams(charge_pressure_pa=6e6, gas_volume_m3=3e-3, orifice_diameter_m=4e-3),
                              rear=StrutParams(charge_pressure_pa=6e6, gas_volume_m3=3e-3, orifice_diameter_m=4e-3))
    reply = clients.put(design)
    assert not reply.success and "read-only" in reply.reason and "read_only:=true" in reply.reason
    assert reply.params.front.charge_pressure_pa == 5e6  # the design in effect, unchanged
    for name, value in (("fl.charge_pressure_pa", 6e6), ("duration_s", 10.0), ("publish_decimation", 10)):
        result = set_parameter(sim, name, value)
        assert not result.successful and "read-only" in result.reason and name in result.reason, result.reason
    assert sim.get_parameter("duration_s").value == DURATION_S
    assert sim.get_parameter("fl.charge_pressure_pa").value == 5e6
    assert clients.design().front.charge_pressure_pa == 5e6
    # reading is not writing: a batch is served
    assert clients.batch([design], _settings()).success

    def writes() -> Any:
        found = statuses(diagnostics, "hp_twin/shadow/simulator/writes")
        return found[-1] if found else None

    twin.until(lambda: (w := writes()) is not None and "4 write(s) refused" in w.message, SIM_WAIT_S,
               "the refused writes on /diagnostics")
    counts = values(writes())
    assert counts["refused_set_suspension_params"] == "1" and counts["refused_set_parameters"] == "3"
    assert writes().level == b"\x01"


# ------------------------------------------------------------------ requests a run cannot serve: answered, the worker serves on


def test_class_h_at_100_m_s_is_answered_and_the_worker_lives(twin: Any) -> None:
    """road_class H at 100 m/s (enforce_table2 true): the integrator survives the stop impacts
    (2 s of road 0: the paper preset's body rolls over, the run is scored and ranked
    infeasible, outside the model); on road 2 over 3 s the body diverges at 2.4 s: refused,
    with the design named, and the worker serves the next request."""
    from hp_sim.constraints import INFEASIBLE_OFFSET

    _, c = _sim(twin, "/answer", num_threads=1)
    run = _settings(road_class="H", speed_m_s=100.0, duration_s=2.0, road_seed=0)
    reply = c.batch([BASELINE], run)
    assert reply.success, reply.reason
    assert reply.fitness[0] >= INFEASIBLE_OFFSET and not reply.metrics[0].feasible  # never ranked as a result
    m = reply.metrics[0]  # and said to be outside the model, with the limits it broke
    assert not m.model_valid and m.max_abs_roll_rad > 1.0 and max(m.max_wheel_load_n) > 4e5
    assert any(v.startswith("max |roll| = ") and v.endswith("> 0.3 rad (the model's strut geometry is small-angle)")
               for v in m.validity_violations), m.validity_violations
    result, _ = c.episode(BASELINE, run)
    assert result.success and result.metrics.objective == reply.metrics[0].objective
    run.duration_s, run.road_seed = 3.0, 2
    for _ in range(2):  # a second request is answered as the first
        reply = c.batch([BASELINE], run)
        assert not reply.success and reply.metrics == [] and list(reply.fitness) == []
        assert reply.reason.startswith("designs[0] diverged: the integration gave a non-finite state between samples")
        assert "Table 2 box" in reply.reason and "a smaller step_s than 0.001 s" in reply.reason, reply.reason
        result, _ = c.episode(BASELINE, run)
        assert not result.success and result.reason.startswith("params diverged"), result.reason
    _still_equals_the_library(c)


def test_a_missing_road_csv_is_refused_at_start_on_set_and_when_it_vanishes(twin: Any, tmp_path: Any) -> None:
    from hp_ros.nodes.simulator_node import SimulatorNode
    from hp_sim.config import RoadConfig, RunConfig, VehicleParams
    from hp_sim.road import iso8608_road, save_road_csv

    missing = tmp_path / "missing.csv"
    with pytest.raises(ValueError) as refused:  # the process says "cannot start: <this>" and exits 2
        twin.add(SimulatorNode, namespace="/nocsv", road_csv=str(missing))
    assert f"road_csv = '{missing}' is invalid; allowed: an existing road CSV file" in str(refused.value)
    sim, c = _sim(twin, "/answer", num_threads=1)
    result = set_parameter(sim, "road_csv", str(missing))
    assert not result.successful and f"road_csv = '{missing}' is invalid; allowed: an existing road CSV file" \
        in result.reason, result.reason
    assert sim.get_parameter("road_csv").value == ""  # state unchanged
    path = tmp_path / "road.csv"
    road = iso8608_road(RoadConfig(road_seed=2), VehicleParams.preset("paper"), RunConfig(duration_s=DURATION_S, warmup_s=0.0))
    save_road_csv(road, path)
    assert set_parameter(sim, "road_csv", str(path)).successful
    assert c.batch([BASELINE], _settings()).success
    path.unlink()  # the file disappears while the simulator runs
    reply = c.batch([BASELINE], _settings())
    assert not reply.success and reply.reason.startswith(f"road_csv = '{path}' is invalid; allowed: an existing "
                                                         "road CSV file"), reply.reason
    result, _ = c.episode(BASELINE, _settings())
    assert not result.success and result.reason == reply.reason
    assert set_parameter(sim, "road_csv", "").successful
    _still_equals_the_library(c)


def test_duration_1e5_is_refused_by_the_cost_limits_before_anything_is_allocated(twin: Any) -> None:
    """duration_s = 1e5 (allowed by RunConfig) would make the road generator allocate 1.49 GiB."""
    sim, c = _sim(twin, "/answer", num_threads=1)
    limit = "allowed: <= 2000 s at step_s = 0.001 s: 100000000 samples > max_run_samples = 2000000"
    reply = c.batch([BASELINE], _settings(duration_s=1.0e5))
    assert not reply.success and reply.reason.startswith(f"settings.duration_s = 100000.0 is invalid; {limit}"), reply.reason
    result, _ = c.episode(BASELINE, _settings(duration_s=1.0e5))
    assert not result.success and result.reason == reply.reason
    result = set_parameter(sim, "duration_s", 1.0e5)  # the defaults too
    assert not result.successful and f"duration_s = 100000.0 is invalid; {limit}" in result.reason, result.reason
    assert sim.get_parameter("duration_s").value == DURATION_S
    # samples x designs: three designs of 2000 samples over a limit of 5000
    assert set_parameter(sim, "max_batch_samples", 5000).successful
    reply = c.batch([BASELINE] * 3, _settings())
    assert not reply.success and "3 designs x 2000 samples = 6000 > max_batch_samples = 5000" in reply.reason, reply.reason
    assert c.batch([BASELINE] * 2, _settings()).success
    assert set_parameter(sim, "max_batch_samples", 200_000_000).successful
    _still_equals_the_library(c)


def test_a_diverging_design_the_wide_bounds_allow_is_named_with_what_to_change(twin: Any) -> None:
    """With enforce_table2:=false a 0.1 mm orifice (a rebound damping coefficient 6 x 10^6 times
    the baseline's) diverges at 1 ms: refused, the design named; 10 mL of gas at 1 bar behind a
    3 mm orifice is integrated through its stop impacts (sub-steps) and scored, ranked infeasible."""
    from hp_sim.constraints import INFEASIBLE_OFFSET

    _, c = _sim(twin, "/wide", enforce_table2=False, num_threads=1)
    bad = (5e6, 4.5e-3, 1e-4)
    reply = c.batch([BASELINE, axle_design(*bad)], _settings())
    assert not reply.success, f"{bad} no longer diverges: pick another design for this test"
    assert reply.reason.startswith("designs[1] diverged: the integration gave a non-finite state between samples")
    assert f"fl.charge_pressure_pa = {bad[0]:.4g}, fl.gas_volume_m3 = {bad[1]:.4g}, fl.orifice_diameter_m = " \
           f"{bad[2]:.4g}" in reply.reason, reply.reason
    assert "change it towards the paper's Table 2 box (charge_pressure_pa in [2.5e+06, 7.5e+06] Pa" in reply.reason
    result, _ = c.episode(axle_design(*bad), _settings())
    assert not result.success and result.reason.startswith("params diverged"), result.reason
    # (a 3 mm orifice: with 5 mm this run's repeated impacts make its lift-off time, 1.2 % against
    # the limit of 1 %, move with the rounding of the arithmetic; with 3 mm it is 1.33 % either way)
    reply = c.batch([BASELINE, axle_design(1e5, 1e-5, 3e-3)], _settings())
    assert reply.success, reply.reason
    assert reply.fitness[0] == 1.0 and reply.fitness[1] >= INFEASIBLE_OFFSET
    assert reply.metrics[0].model_valid and list(reply.metrics[0].validity_violations) == []
    assert not reply.metrics[1].model_valid and reply.metrics[1].validity_violations, reply.metrics[1]
    _still_equals_the_library(c)
