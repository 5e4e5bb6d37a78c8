"""Findings of issue 11, part 2 ("a deaf simulator"): requests that used to kill the
simulator's worker thread (after which batches and episodes were never answered again,
while the parameter services still were) are answered with success false and a reason
naming the field, the value and the limit, and the simulator keeps serving: after every
refusal a normal batch equals the library's.

Two simulators serve the module: /answer (the defaults, enforce_table2 true) and /wide
(enforce_table2:=false, the physical design ranges).
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np
import pytest
from nodes_support import WAIT_S, Processes, all_alive, call, send_goal, wait_service

pytestmark = [pytest.mark.ros, pytest.mark.timeout(400)]

DURATION_S, WARMUP_S = 2.0, 0.5


@pytest.fixture(scope="module")
def sims(ros_domain_id: int) -> Any:
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env.pop("ROS_STATIC_PEERS", None)
    procs = Processes(env)
    common = ("-p", f"duration_s:={DURATION_S}", "-p", f"warmup_s:={WARMUP_S}", "-p", "publish_clock:=false",
              "-p", "num_threads:=1")
    answer = procs.start("hp_ros", "simulator", "-r", "__ns:=/answer", *common)
    wide = procs.start("hp_ros", "simulator", "-r", "__ns:=/wide", "-p", "enforce_table2:=false", *common)
    try:
        yield {"answer": answer, "wide": wide, "env": env, "procs": procs}
    finally:
        procs.close()


def _clients(ros: Any, sims: Any, ns: str) -> dict[str, Any]:
    from rcl_interfaces.srv import GetParameters, SetParameters
    from rclpy.action import ActionClient

    from hp_msgs.action import RunEpisode
    from hp_msgs.srv import EvaluateBatch, SetSuspensionParams

    node = ros.node(f"client{ns.replace('/', '_')}")
    c = {"batch": node.create_client(EvaluateBatch, f"{ns}/evaluate_batch"),
         "set": node.create_client(SetSuspensionParams, f"{ns}/set_suspension_params"),
         "set_params": node.create_client(SetParameters, f"{ns}/simulator/set_parameters"),
         "get_params": node.create_client(GetParameters, f"{ns}/simulator/get_parameters"),
         "episode": ActionClient(node, RunEpisode, f"{ns}/run_episode")}
    proc = sims[ns.strip("/")]
    for name, client in c.items():
        if name != "episode":
            wait_service(ros, client, [proc], client.srv_name)
    alive = all_alive(proc)
    ros.spin_until(lambda: alive() and c["episode"].server_is_ready(), WAIT_S, "run_episode")
    return c


def _settings(**fields: Any) -> Any:
    from hp_msgs.msg import RunSettings

    msg = RunSettings(duration_s=DURATION_S, warmup_s=WARMUP_S, road_class="C", road_seed=3)
    for name, value in fields.items():
        setattr(msg, name, value)
    return msg


def _design(pa: float, va: float, dd: float) -> Any:
    from hp_msgs.msg import StrutParams, SuspensionParams

    strut = StrutParams(charge_pressure_pa=pa, gas_volume_m3=va, orifice_diameter_m=dd)
    return SuspensionParams(front=strut, rear=strut)


def _batch(ros: Any, c: dict[str, Any], designs: list[Any], settings: Any) -> Any:
    from hp_msgs.srv import EvaluateBatch

    return call(ros, c["batch"], EvaluateBatch.Request(designs=designs, settings=settings), "evaluate_batch", 120.0)


def _episode(ros: Any, c: dict[str, Any], params: Any, settings: Any) -> Any:
    from hp_msgs.action import RunEpisode

    handle = send_goal(ros, c["episode"], RunEpisode.Goal(params=params, settings=settings), "run_episode")
    assert handle.accepted
    return ros.wait_future(handle.get_result_async(), 120.0, "episode result").result


def _set(ros: Any, c: dict[str, Any], name: str, value: Any) -> Any:
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    request = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
    return call(ros, c["set_params"], request, f"set {name}").results[0]


def _get(ros: Any, c: dict[str, Any], name: str) -> Any:
    from rcl_interfaces.srv import GetParameters

    return call(ros, c["get_params"], GetParameters.Request(names=[name]), f"get {name}").values[0]


def _still_equals_the_library(ros: Any, c: dict[str, Any]) -> None:
    """A normal batch and a normal episode after a refusal: the library's fitness, bit for bit."""
    from hp_sim.config import RoadConfig, RunConfig, SuspensionDesign, TwinConfig
    from hp_sim.scoring import Scorer

    x = (6.5e6, 3e-3, 3.5e-3, 6.5e6, 3e-3, 3.5e-3)
    reply = _batch(ros, c, [_design(*x[:3])], _settings())
    assert reply.success, reply.reason
    config = TwinConfig(run=RunConfig(duration_s=DURATION_S, warmup_s=WARMUP_S), road=RoadConfig(road_seed=3))
    expected = Scorer().evaluate([SuspensionDesign.from_vector(x)], config)
    np.testing.assert_allclose(reply.fitness, expected.fitness, rtol=1e-12)
    result = _episode(ros, c, _design(*x[:3]), _settings())
    assert result.success, result.reason
    assert result.metrics.objective == pytest.approx(float(expected.objective[0]), rel=1e-12)


def test_class_h_at_100_m_s_is_answered_and_the_worker_lives(ros: Any, sims: Any) -> None:
    """road_class H at 100 m/s (enforce_table2 true) raised SimulationError and killed the worker.
    The integrator now survives the stop impacts (5 s); over 20 s the paper preset's body, rolled
    over since its first second, still diverges at 6.8 s: refused, with the design named."""
    from hp_sim.constraints import INFEASIBLE_OFFSET

    c = _clients(ros, sims, "/answer")
    settings = _settings(road_class="H", speed_m_s=100.0, duration_s=5.0, road_seed=0)
    reply = _batch(ros, c, [_design(5e6, 4.5e-3, 5e-3)], settings)
    assert reply.success, reply.reason
    assert reply.fitness[0] >= INFEASIBLE_OFFSET and not reply.metrics[0].feasible  # never ranked as a result
    m = reply.metrics[0]  # and said to be outside the model, with the limits it broke
    assert not m.model_valid and m.max_abs_roll_rad > 1.0 and max(m.max_wheel_load_n) > 4e5
    assert any(v.startswith("max |roll| = ") and v.endswith("> 0.3 rad (the model's strut geometry is small-angle)")
               for v in m.validity_violations), m.validity_violations
    result = _episode(ros, c, _design(5e6, 4.5e-3, 5e-3), settings)
    assert result.success and result.metrics.objective == reply.metrics[0].objective
    settings.duration_s = 20.0
    for _ in range(2):  # the second request used to be the last one ever answered
        reply = _batch(ros, c, [_design(5e6, 4.5e-3, 5e-3)], settings)
        assert not reply.success and reply.metrics == [] and list(reply.fitness) == []
        assert reply.reason.startswith("designs[0] diverged: the integration gave a non-finite state between samples")
        assert "Table 2 box" in reply.reason and "a smaller step_s than 0.001 s" in reply.reason, reply.reason
        result = _episode(ros, c, _design(5e6, 4.5e-3, 5e-3), settings)
        assert not result.success and result.reason.startswith("params diverged"), result.reason
    _still_equals_the_library(ros, c)


def test_a_missing_road_csv_is_refused_at_start_on_set_and_when_it_vanishes(ros: Any, sims: Any, tmp_path: Any) -> None:
    """road_csv was accepted unchecked; a batch then raised FileNotFoundError and killed the worker."""
    from hp_sim.config import RoadConfig, RunConfig, VehicleParams
    from hp_sim.road import iso8608_road, save_road_csv

    missing = tmp_path / "missing.csv"
    start = sims["procs"].start("hp_ros", "simulator", "-r", "__ns:=/nocsv", "-p", f"road_csv:={missing}")
    code = start.process.wait(timeout=WAIT_S)
    assert code == 2 and f"cannot start: road_csv = '{missing}' is invalid; allowed: an existing road CSV file" \
        in start.output, start.output
    c = _clients(ros, sims, "/answer")
    result = _set(ros, c, "road_csv", str(missing))
    assert not result.successful and f"road_csv = '{missing}' is invalid; allowed: an existing road CSV file" \
        in result.reason, result.reason
    assert _get(ros, c, "road_csv").string_value == ""  # state unchanged
    path = tmp_path / "road.csv"
    road = iso8608_road(RoadConfig(road_seed=2), VehicleParams.preset("paper"), RunConfig(duration_s=DURATION_S, warmup_s=0.0))
    save_road_csv(road, path)
    assert _set(ros, c, "road_csv", str(path)).successful
    try:
        assert _batch(ros, c, [_design(5e6, 4.5e-3, 5e-3)], _settings()).success
        path.unlink()  # the file disappears while the simulator runs
        reply = _batch(ros, c, [_design(5e6, 4.5e-3, 5e-3)], _settings())
        assert not reply.success and reply.reason.startswith(f"road_csv = '{path}' is invalid; allowed: an existing "
                                                             "road CSV file"), reply.reason
        result = _episode(ros, c, _design(5e6, 4.5e-3, 5e-3), _settings())
        assert not result.success and result.reason == reply.reason
    finally:
        assert _set(ros, c, "road_csv", "").successful
    _still_equals_the_library(ros, c)


def test_duration_1e5_is_refused_by_the_cost_limits_before_anything_is_allocated(ros: Any, sims: Any) -> None:
    """duration_s = 1e5 (allowed by RunConfig) made the road generator allocate 1.49 GiB: MemoryError."""
    c = _clients(ros, sims, "/answer")
    limit = "allowed: <= 2000 s at step_s = 0.001 s: 100000000 samples > max_run_samples = 2000000"
    reply = _batch(ros, c, [_design(5e6, 4.5e-3, 5e-3)], _settings(duration_s=1.0e5))
    assert not reply.success and reply.reason.startswith(f"settings.duration_s = 100000.0 is invalid; {limit}"), reply.reason
    result = _episode(ros, c, _design(5e6, 4.5e-3, 5e-3), _settings(duration_s=1.0e5))
    assert not result.success and result.reason == reply.reason
    result = _set(ros, c, "duration_s", 1.0e5)  # the defaults too
    assert not result.successful and f"duration_s = 100000.0 is invalid; {limit}" in result.reason, result.reason
    assert _get(ros, c, "duration_s").double_value == DURATION_S
    # samples x designs: three designs of 2000 samples over a limit of 5000
    assert _set(ros, c, "max_batch_samples", 5000).successful
    try:
        reply = _batch(ros, c, [_design(5e6, 4.5e-3, 5e-3)] * 3, _settings())
        assert not reply.success and "3 designs x 2000 samples = 6000 > max_batch_samples = 5000" in reply.reason, \
            reply.reason
        assert _batch(ros, c, [_design(5e6, 4.5e-3, 5e-3)] * 2, _settings()).success
    finally:
        assert _set(ros, c, "max_batch_samples", 200_000_000).successful
    _still_equals_the_library(ros, c)


def test_a_diverging_design_the_wide_bounds_allow_is_named_with_what_to_change(ros: Any, sims: Any) -> None:
    """With enforce_table2:=false a 0.1 mm orifice (a rebound damping coefficient 6 x 10^6 times the
    baseline's) or 10 mL of gas at 1 bar made the integration diverge: SimulationError, the worker
    died. The orifice still diverges at 1 ms: refused, the design named; the gas spring is now
    integrated through its stop impacts (sub-steps) and scored, ranked infeasible."""
    from hp_sim.constraints import INFEASIBLE_OFFSET

    c = _clients(ros, sims, "/wide")
    bad = (5e6, 4.5e-3, 1e-4)
    reply = _batch(ros, c, [_design(5e6, 4.5e-3, 5e-3), _design(*bad)], _settings())
    assert not reply.success, f"{bad} no longer diverges: pick another design for this test"
    assert reply.reason.startswith("designs[1] diverged: the integration gave a non-finite state between samples")
    assert f"fl.charge_pressure_pa = {bad[0]:.4g}, fl.gas_volume_m3 = {bad[1]:.4g}, fl.orifice_diameter_m = " \
           f"{bad[2]:.4g}" in reply.reason, reply.reason
    assert "change it towards the paper's Table 2 box (charge_pressure_pa in [2.5e+06, 7.5e+06] Pa" in reply.reason
    result = _episode(ros, c, _design(*bad), _settings())
    assert not result.success and result.reason.startswith("params diverged"), result.reason
    reply = _batch(ros, c, [_design(5e6, 4.5e-3, 5e-3), _design(1e5, 1e-5, 5e-3)], _settings())
    assert reply.success, reply.reason
    assert reply.fitness[0] == 1.0 and reply.fitness[1] >= INFEASIBLE_OFFSET
    assert reply.metrics[0].model_valid and list(reply.metrics[0].validity_violations) == []
    assert not reply.metrics[1].model_valid and reply.metrics[1].validity_violations, reply.metrics[1]
    _still_equals_the_library(ros, c)
