"""The live twin with real processes: road node -> simulator node -> topics, services, action.

One road node and one simulator (namespace /twin) serve the whole module; a second
simulator (namespace /wide) does not enforce the Table 2 box, so that a topped-out strut
can be asked for. Every test starts its own road stream (``~/restart``) and waits, bounded,
for what it needs. Runs are short (3 s of road at 1 ms, streamed at 3 x real time).
"""

from __future__ import annotations

import math
import os
import signal
import time
from typing import Any

import numpy as np
import pytest
from nodes_support import WAIT_S, Processes, all_alive, call, road_samples, send_goal, wait_service

pytestmark = [pytest.mark.ros, pytest.mark.timeout(300)]

DURATION_S, WARMUP_S, STEP_S, SEED, DECIMATION = 3.0, 1.0, 1.0e-3, 4, 5
N_STEPS = int(round(DURATION_S / STEP_S))
B_DESIGN = (6.5e6, 3.0e-3, 3.5e-3, 6.0e6, 2.6e-3, 4.0e-3)  # inside Table 2, far from the baseline


@pytest.fixture(scope="module")
def twin(ros_domain_id: int) -> Any:
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env.pop("ROS_STATIC_PEERS", None)
    procs = Processes(env)
    run = ["-p", f"duration_s:={DURATION_S}", "-p", f"warmup_s:={WARMUP_S}"]
    sim = procs.start("hp_ros", "simulator", "-r", "__ns:=/twin", *run, "-p", f"publish_decimation:={DECIMATION}",
                      "-p", "diagnostics_period_s:=0.25", "-p", "episode_chunk_s:=0.1")
    wide = procs.start("hp_ros", "simulator", "-r", "__ns:=/wide", *run, "-p", "enforce_table2:=false",
                       "-p", "publish_clock:=false")
    road = procs.start("hp_ros", "road", "-r", "__ns:=/twin", "-p", f"duration_s:={DURATION_S}", "-p", f"road_seed:={SEED}",
                       "-p", "rate_factor:=3.0", "-p", "autostart:=false",
                       "-p", "wait_for_subscribers:=2")  # the simulator and the test's Listener
    try:
        yield {"sim": sim, "wide": wide, "road": road}
    finally:
        procs.close()


class Listener:
    """Subscriptions of one test to the live topics, collecting what arrives."""

    def __init__(self, ros: Any) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import Imu

        from hp_msgs.msg import RideState, RoadExcitation, RunMetrics
        from hp_ros.qos import latched_qos, stream_qos

        self.node = ros.node("live_test")
        self.states: list[Any] = []
        self.imu: list[Any] = []
        self.clock: list[Any] = []
        self.diagnostics: list[Any] = []
        self.metrics: list[Any] = []
        self.road: list[Any] = []
        n = self.node
        n.create_subscription(RideState, "/twin/ride_state", self.states.append, stream_qos())
        n.create_subscription(Imu, "/twin/imu", self.imu.append, stream_qos(1000))
        n.create_subscription(Clock, "/clock", self.clock.append, 1000)
        n.create_subscription(DiagnosticArray, "/diagnostics", self.diagnostics.append, 100)
        n.create_subscription(RunMetrics, "/twin/run_metrics", self.metrics.append, latched_qos(10))
        n.create_subscription(RoadExcitation, "/twin/road", self.road.append, stream_qos())


def _clients(ros: Any, node: Any, ns: str) -> dict[str, Any]:
    from rclpy.action import ActionClient
    from std_srvs.srv import Trigger

    from hp_msgs.action import RunEpisode
    from hp_msgs.srv import EvaluateBatch, GetSuspensionParams, SetSuspensionParams

    return {
        "set": node.create_client(SetSuspensionParams, f"{ns}/set_suspension_params"),
        "get": node.create_client(GetSuspensionParams, f"{ns}/get_suspension_params"),
        "batch": node.create_client(EvaluateBatch, f"{ns}/evaluate_batch"),
        "restart": node.create_client(Trigger, f"{ns}/road/restart"),
        "episode": ActionClient(node, RunEpisode, f"{ns}/run_episode"),
    }


def _ready(ros: Any, clients: dict[str, Any], twin: Any, names: tuple[str, ...]) -> None:
    for name in names:
        wait_service(ros, clients[name], list(twin.values()), f"service {name}")
    alive = all_alive(*twin.values())
    ros.spin_until(lambda: alive() and clients["episode"].server_is_ready(), WAIT_S, "the run_episode action")


def _settings(**changes: Any) -> Any:
    from hp_msgs.msg import RunSettings

    s = RunSettings()
    s.duration_s, s.warmup_s, s.step_s = DURATION_S, WARMUP_S, STEP_S
    s.speed_m_s, s.road_class, s.road_seed = 20.0, "C", SEED
    for k, v in changes.items():
        setattr(s, k, v)
    return s


def _design_msg(x: Any) -> Any:
    from hp_ros.convert import design_to_msg
    from hp_sim.config import SuspensionDesign

    return design_to_msg(SuspensionDesign.from_vector(x))


def _vector(msg: Any) -> tuple[float, ...]:
    return tuple(getattr(getattr(msg, a), f) for a in ("front", "rear")
                 for f in ("charge_pressure_pa", "gas_volume_m3", "orifice_diameter_m"))


def _run_stream(ros: Any, listener: Listener, clients: dict[str, Any], twin: Any) -> Any:
    """Start a road stream and return the RunMetrics of the live run it drives: the first one
    stamped after the restart (the topic is latched, so a new subscription may still be
    receiving an earlier run's metrics, late on a busy machine)."""
    from std_srvs.srv import Trigger

    started_ns = time.time_ns()  # the simulator stamps its metrics with the same (system) clock
    reply = call(ros, clients["restart"], Trigger.Request(), "road restart")
    assert reply.success, reply.message
    alive = all_alive(*twin.values())
    deadline = time.monotonic() + WAIT_S

    def fresh() -> list[Any]:
        return [m for m in listener.metrics if m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec > started_ns]

    while alive() and not fresh():
        if time.monotonic() > deadline:
            pytest.fail("no RunMetrics of the live run within the bound; simulator:\n" + twin["sim"].output[-3000:]
                        + "\nroad:\n" + twin["road"].output[-2000:])
        ros.executor.spin_once(timeout_sec=0.05)
    got = fresh()
    assert got, "a twin process stopped during the live run; simulator:\n" + twin["sim"].output[-3000:]
    return got[0]


def _episode(ros: Any, client: Any, params: Any, settings: Any, cancel_after_feedback: bool = False) -> tuple[Any, list, Any]:
    from hp_msgs.action import RunEpisode

    goal = RunEpisode.Goal()
    goal.params, goal.settings = params, settings
    feedback: list[Any] = []
    handle = send_goal(ros, client, goal, "run_episode", feedback_callback=lambda m: feedback.append(m.feedback))
    assert handle.accepted
    if cancel_after_feedback:
        ros.spin_until(lambda: len(feedback) > 0, WAIT_S, "episode feedback")
        ros.wait_future(handle.cancel_goal_async(), WAIT_S, "cancel response")
    result = ros.wait_future(handle.get_result_async(), WAIT_S, "episode result")
    return result.result, feedback, result.status


def _assert_same_metrics(a: Any, b: Any, rel: float = 1e-9) -> None:
    from hp_ros.convert import METRIC_FIELDS

    for name in (*METRIC_FIELDS, "objective"):
        x, y = np.atleast_1d(getattr(a, name)), np.atleast_1d(getattr(b, name))
        np.testing.assert_allclose(x, y, rtol=rel, atol=0.0, err_msg=name)
    assert a.samples_scored == b.samples_scored
    assert a.feasible == b.feasible
    assert [(c.name, c.satisfied) for c in a.constraints] == [(c.name, c.satisfied) for c in b.constraints]


# ------------------------------------------------------------------------------------ tests


def test_live_topics_have_the_right_types_and_plausible_values(ros: Any, twin: Any) -> None:
    from hp_sim.config import VehicleParams

    listener = Listener(ros)
    clients = _clients(ros, listener.node, "/twin")
    _ready(ros, clients, twin, ("restart",))
    ros.spin_until(lambda: all_alive(*twin.values())() and listener.node.count_publishers("/twin/ride_state") >= 1
                   and listener.node.count_publishers("/clock") >= 1, WAIT_S, "the simulator's publishers")
    metrics = _run_stream(ros, listener, clients, twin)
    expected = list(range(0, N_STEPS, DECIMATION))
    ros.spin_until(lambda: len(listener.states) >= len(expected) and len(listener.imu) >= len(expected), WAIT_S,
                   "every decimated ride state and Imu sample of the run")
    ros.spin_until(lambda: any(st.name == "/twin/simulator: constraints" and st.message != "no run scored yet"
                               for a in listener.diagnostics for st in a.status), WAIT_S, "diagnostics after the run")

    types = dict(listener.node.get_topic_names_and_types())
    assert types["/twin/ride_state"] == ["hp_msgs/msg/RideState"]
    assert types["/twin/imu"] == ["sensor_msgs/msg/Imu"]
    assert types["/clock"] == ["rosgraph_msgs/msg/Clock"]
    assert types["/diagnostics"] == ["diagnostic_msgs/msg/DiagnosticArray"]
    assert types["/twin/run_metrics"] == ["hp_msgs/msg/RunMetrics"]

    # ride states: every decimated sample of the run, in order, stamped with its simulation time
    states = listener.states[: len(expected)]
    assert [s.sample_index for s in states] == expected
    t0 = states[0].header.stamp.sec * 10**9 + states[0].header.stamp.nanosec
    for s in states:
        t = s.header.stamp.sec * 10**9 + s.header.stamp.nanosec
        assert t - t0 == s.sample_index * 1_000_000
        assert s.header.frame_id == "base_link"
    defl = np.array([s.deflection_m for s in states])
    load = np.array([s.wheel_dynamic_load_n for s in states])
    gas = np.array([s.gas_pressure_pa for s in states])
    assert np.all(np.abs(defl) < 0.1)  # inside the limit travel on a class C road
    assert 1e3 < np.sqrt(np.mean(load**2)) < 1e5  # RMS wheel dynamic load of order 1e4 N
    pb = np.array(VehicleParams().static_strut_load_n()) / (np.pi / 4 * 0.110**2)
    assert np.all(np.abs(np.median(gas, axis=0) / pb - 1) < 0.1)  # about the static gas pressure
    # the decimated RMS after the warm-up is close to the run's full-rate RMS
    late = [i for i, s in enumerate(states) if s.sample_index * STEP_S >= WARMUP_S]
    np.testing.assert_allclose(np.sqrt(np.mean(defl[late] ** 2, axis=0)), metrics.rms_deflection_m, rtol=0.05)

    # Imu: the same samples; unit quaternion of the ride state's roll and pitch (REP-103)
    for s, imu in zip(states, listener.imu[: len(expected)]):
        assert imu.header.stamp == s.header.stamp and imu.header.frame_id == "base_link"
        q = np.array([imu.orientation.x, imu.orientation.y, imu.orientation.z, imu.orientation.w])
        assert abs(np.linalg.norm(q) - 1.0) < 1e-12
        x, y, z, w = q
        # R e_x and R e_y: where the body's forward and left axes point
        fwd_z = 2 * (x * z - w * y)
        left_z = 2 * (y * z + w * x)
        assert fwd_z == pytest.approx(-math.sin(s.pitch_rad) * math.cos(0.0), abs=1e-12)  # nose down for pitch > 0
        assert left_z == pytest.approx(math.sin(s.roll_rad) * math.cos(s.pitch_rad), abs=1e-12)  # left up for roll > 0
        assert imu.angular_velocity.x == pytest.approx(s.roll_rate_rad_s)
        f = np.array([imu.linear_acceleration.x, imu.linear_acceleration.y, imu.linear_acceleration.z])
        assert np.linalg.norm(f) == pytest.approx(9.81 + s.body_accel_cg_m_s2, rel=1e-12)

    # /clock: the ride states' simulation time (a slow subscriber may miss some: only the
    # latest time matters, so the publisher keeps a shallow history)
    state_times = [s.header.stamp.sec * 10**9 + s.header.stamp.nanosec for s in states]
    ros.spin_until(lambda: listener.clock and listener.clock[-1].clock == states[-1].header.stamp, WAIT_S,
                   "/clock to reach the last ride state's time")
    clocks = [c.clock.sec * 10**9 + c.clock.nanosec for c in listener.clock]
    assert set(clocks) <= set(state_times) and len(clocks) >= 10
    assert all(b > a for a, b in zip(clocks, clocks[1:]))

    # /diagnostics: the four statuses of the simulator
    statuses = {st.name: st for a in listener.diagnostics for st in a.status}
    for part in ("live run", "bump stops", "struts", "constraints"):
        assert f"/twin/simulator: {part}" in statuses, sorted(statuses)
    struts = statuses["/twin/simulator: struts"]
    assert struts.level == b"\x00"  # OK: precharge below static pressure
    values = {kv.key: float(kv.value) for kv in struts.values}
    assert all(values[f"{k}_charge_pressure_pa"] < values[f"{k}_static_pressure_pa"] for k in ("fl", "fr", "rl", "rr"))
    assert metrics.feasible == (statuses["/twin/simulator: constraints"].message.startswith("last scored run meets"))

    # the road node's samples are the library's ISO 8608 road for its seed, bit for bit
    from hp_sim.config import RoadConfig, RunConfig
    from hp_sim.road import iso8608_road

    road = iso8608_road(RoadConfig(road_seed=SEED), VehicleParams(), RunConfig(duration_s=DURATION_S, warmup_s=0.0))
    ros.spin_until(lambda: len(listener.road) >= N_STEPS + 1, WAIT_S, "the road stream")
    stream = listener.road[-(N_STEPS + 1):]
    assert [r.sample_index for r in stream] == list(range(N_STEPS + 1))
    np.testing.assert_array_equal([r.elevation_m for r in stream], road.elevation_m)

    # run metrics: the baseline scores objective 1 on its own road
    assert metrics.samples_scored == N_STEPS - int(WARMUP_S / STEP_S)
    assert metrics.objective == pytest.approx(1.0, abs=1e-15)


def test_live_and_episode_metrics_agree(ros: Any, twin: Any) -> None:
    from hp_msgs.msg import SuspensionParams

    listener = Listener(ros)
    clients = _clients(ros, listener.node, "/twin")
    _ready(ros, clients, twin, ("restart", "get"))
    live = _run_stream(ros, listener, clients, twin)
    result, feedback, _ = _episode(ros, clients["episode"], SuspensionParams(), _settings())
    assert result.success, result.reason
    _assert_same_metrics(live, result.metrics)
    # feedback is lossy (a shallow topic of its own): what arrives is in order and in range
    assert feedback and [f.samples_done for f in feedback] == sorted(f.samples_done for f in feedback)
    assert all(0 < f.progress_fraction <= 1 and f.sim_time_s == pytest.approx(f.samples_done * STEP_S) for f in feedback)


def test_set_parameters_take_effect_for_the_next_run(ros: Any, twin: Any) -> None:
    from hp_msgs.msg import SuspensionParams
    from hp_msgs.srv import EvaluateBatch, GetSuspensionParams, SetSuspensionParams
    from hp_sim.config import SuspensionDesign

    listener = Listener(ros)
    clients = _clients(ros, listener.node, "/twin")
    _ready(ros, clients, twin, ("restart", "set", "get", "batch"))
    baseline_run = _run_stream(ros, listener, clients, twin)
    request = SetSuspensionParams.Request()
    request.params = _design_msg(B_DESIGN)
    try:
        reply = call(ros, clients["set"], request, "set_suspension_params")
        assert reply.success, reply.reason
        assert _vector(reply.params) == B_DESIGN
        assert _vector(call(ros, clients["get"], GetSuspensionParams.Request(), "get").params) == B_DESIGN
        b_run = _run_stream(ros, listener, clients, twin)
        assert _vector(b_run.params) == B_DESIGN
        assert abs(b_run.objective - 1.0) > 1e-3 and b_run.rms_body_accel_cg_m_s2 != baseline_run.rms_body_accel_cg_m_s2
        # the new design's live run is what an episode and a batch give for it
        episode, _, _ = _episode(ros, clients["episode"], SuspensionParams(), _settings())
        _assert_same_metrics(b_run, episode.metrics)
        batch = EvaluateBatch.Request()
        batch.designs, batch.settings = [_design_msg(B_DESIGN), SuspensionParams()], _settings()
        scored = call(ros, clients["batch"], batch, "evaluate_batch")
        assert scored.success, scored.reason
        _assert_same_metrics(b_run, scored.metrics[0])
        _assert_same_metrics(b_run, scored.metrics[1])  # all-zero params = the design in effect
        assert scored.fitness[0] == pytest.approx(b_run.objective, rel=1e-12) if b_run.feasible else scored.fitness[0] > 1e6
    finally:
        request.params = _design_msg(SuspensionDesign().to_vector())
        assert call(ros, clients["set"], request, "restore the baseline").success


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


def test_every_kind_of_bad_request_is_rejected_and_leaves_state_unchanged(ros: Any, twin: Any) -> None:
    from rcl_interfaces.msg import Parameter as ParameterMsg
    from rcl_interfaces.msg import ParameterType, ParameterValue
    from rcl_interfaces.srv import GetParameters, SetParameters

    from hp_msgs.srv import GetSuspensionParams, SetSuspensionParams
    from hp_ros.convert import DESIGN_PARAMETERS
    from hp_sim.config import SuspensionDesign

    node = ros.node("bad_requests")
    clients = _clients(ros, node, "/twin")
    wide = _clients(ros, node, "/wide")
    get_params = node.create_client(GetParameters, "/twin/simulator/get_parameters")
    set_params = node.create_client(SetParameters, "/twin/simulator/set_parameters")
    for client in (clients["set"], clients["get"], wide["set"], wide["get"], wide["batch"], get_params, set_params):
        wait_service(ros, client, list(twin.values()), client.srv_name)
    current = _vector(call(ros, clients["get"], GetSuspensionParams.Request(), "get").params)

    def ros_parameters() -> tuple[float, ...]:  # the twelve corner parameters, as the six of the axle form
        reply = call(ros, get_params, GetParameters.Request(names=list(DESIGN_PARAMETERS)), "get_parameters")
        corners = [v.double_value for v in reply.values]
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
        reply = call(ros, clients["set"], request, f"set with {field_name} = {value}")
        assert not reply.success, (field_name, value)
        assert field_name in reply.reason and expected in reply.reason, reply.reason
        assert _vector(reply.params) == current
        assert _vector(call(ros, clients["get"], GetSuspensionParams.Request(), "get").params) == current
        assert ros_parameters() == current
        # the same value through the ROS parameter service (a corner of that axle) is refused too
        corner = field_name.replace("front.", "fr.").replace("rear.", "rl.")
        msg = ParameterMsg(name=corner, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value))
        result = call(ros, set_params, SetParameters.Request(parameters=[msg]), "set_parameters").results[0]
        assert not result.successful and corner in result.reason, result.reason
        assert ros_parameters() == current

    # a topped-out strut (precharge above the static gas pressure, ~12.7 MPa front) on the
    # simulator that does not enforce Table 2
    wide_current = _vector(call(ros, wide["get"], GetSuspensionParams.Request(), "get").params)
    topped = list(SuspensionDesign().to_vector())
    topped[0] = 13.0e6
    request = SetSuspensionParams.Request()
    request.params = _design_msg(topped)
    reply = call(ros, wide["set"], request, "set a topped-out design")
    assert not reply.success and "fl.charge_pressure_pa" in reply.reason and "static gas pressure" in reply.reason
    assert _vector(call(ros, wide["get"], GetSuspensionParams.Request(), "get").params) == wide_current
    # ... an episode of it is refused, a batch reports it as not simulated and ranks it last
    result, _, _ = _episode(ros, wide["episode"], _design_msg(topped), _settings())
    assert not result.success and "fl.charge_pressure_pa" in result.reason
    from hp_msgs.srv import EvaluateBatch

    batch = EvaluateBatch.Request()
    batch.designs, batch.settings = [_design_msg(topped), _design_msg(SuspensionDesign().to_vector())], _settings()
    scored = call(ros, wide["batch"], batch, "batch with a topped-out design")
    assert scored.success, scored.reason
    assert scored.metrics[0].samples_scored == 0 and not scored.metrics[0].feasible
    assert [c.name for c in scored.metrics[0].constraints if not c.satisfied] == ["precharge_fl", "precharge_fr"]
    assert scored.fitness[0] > 2e6 > 1.0 == pytest.approx(scored.fitness[1])
    # and a batch with a NaN is refused as a whole, naming the design and field
    batch.designs[1].rear.gas_volume_m3 = math.nan
    scored = call(ros, wide["batch"], batch, "batch with a NaN")
    assert not scored.success and "designs[1].rear.gas_volume_m3" in scored.reason and not scored.metrics


def test_episode_feedback_telemetry_and_cancel(ros: Any, twin: Any) -> None:
    from action_msgs.msg import GoalStatus

    from hp_msgs.msg import RideState, SuspensionParams
    from hp_ros.qos import stream_qos

    node = ros.node("cancel_test")
    clients = _clients(ros, node, "/twin")
    _ready(ros, clients, twin, ())
    states: list[Any] = []
    node.create_subscription(RideState, "/twin/episode/ride_state", states.append, stream_qos())
    alive = all_alive(*twin.values())
    ros.spin_until(lambda: alive() and node.count_publishers("/twin/episode/ride_state") >= 1, WAIT_S,
                   "the episode telemetry publisher")
    # a long run with full-rate telemetry to a subscriber: slow enough to be cancelled after its first chunk
    result, feedback, status = _episode(ros, clients["episode"], SuspensionParams(),
                                        _settings(duration_s=60.0, publish_telemetry=True), cancel_after_feedback=True)
    assert status == GoalStatus.STATUS_CANCELED
    assert not result.success and "cancelled" in result.reason
    assert 0 < feedback[0].progress_fraction < 1 and feedback[0].samples_done > 0
    done = int(result.reason.split("after ")[1].split(" of")[0])
    assert 0 < done < 60000
    ros.spin_until(lambda: len(states) >= done, WAIT_S, "the cancelled episode's telemetry")
    assert [s.sample_index for s in states] == list(range(done))  # every sample, in order, none after the cancel
    assert states[0].header.stamp.sec == 0 and states[1].header.stamp.nanosec == 1_000_000


def test_a_road_from_csv_drives_the_simulator(ros: Any, ros_domain_id: int, tmp_path: Any) -> None:
    from diagnostic_msgs.msg import DiagnosticArray

    from hp_msgs.msg import RoadExcitation, RunMetrics, SuspensionParams
    from hp_ros.qos import latched_qos, stream_qos
    from hp_sim.config import RunConfig
    from hp_sim.road import load_road_csv

    # a road of waves, coarser than the integrator grid (linearly resampled), with a 0.6 m
    # block under the front-left wheel at 2 s that drives the struts onto their stops
    t = np.linspace(0.0, DURATION_S, 301)
    kerb = 0.6 * ((t >= 2.0) & (t < 2.2))
    z = np.stack([0.02 * np.sin(2 * np.pi * 1.3 * t) + kerb, 0.015 * np.sin(2 * np.pi * 0.9 * t + 1),
                  0.02 * np.sin(2 * np.pi * 1.3 * (t - 0.27)), -0.01 * np.cos(2 * np.pi * 2.1 * t)], axis=1)
    path = tmp_path / "road.csv"
    path.write_text("time_s,z_fl_m,z_fr_m,z_rl_m,z_rr_m\n" + "".join(
        ",".join(repr(float(v)) for v in (ti, *zi)) + "\n" for ti, zi in zip(t, z)))
    expected = load_road_csv(path, RunConfig(duration_s=DURATION_S, warmup_s=0.0))

    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    procs = Processes(env)
    try:
        sim = procs.start("hp_ros", "simulator", "-r", "__ns:=/csv", "-p", f"duration_s:={DURATION_S}",
                          "-p", f"warmup_s:={WARMUP_S}", "-p", f"road_csv:={path}", "-p", "publish_clock:=false")
        node = ros.node("csv_test")
        metrics: list[Any] = []
        road: list[Any] = []
        diagnostics: list[Any] = []
        node.create_subscription(DiagnosticArray, "/diagnostics", diagnostics.append, 100)
        node.create_subscription(RunMetrics, "/csv/run_metrics", metrics.append, latched_qos(10))
        node.create_subscription(RoadExcitation, "/csv/road", road.append, stream_qos())
        alive = all_alive(sim)
        ros.spin_until(lambda: alive() and node.count_subscribers("/csv/road") >= 1, WAIT_S, "the simulator's road subscription")
        # the road node starts once both the simulator and this test subscribe
        road_node = procs.start("hp_ros", "road", "-r", "__ns:=/csv", "-p", "source:=csv", "-p", f"road_csv:={path}",
                                "-p", f"duration_s:={DURATION_S}", "-p", "rate_factor:=3.0", "-p", "wait_for_subscribers:=2")
        alive = all_alive(sim, road_node)
        ros.spin_until(lambda: alive() and metrics and len(road) >= N_STEPS + 1, WAIT_S, "the CSV road's live run")
        got = np.array([r.elevation_m for r in road])
        assert [r.sample_index for r in road] == list(range(N_STEPS + 1))
        np.testing.assert_array_equal(got, expected.elevation_m)  # the CSV, resampled, carried exactly
        clients = _clients(ros, node, "/csv")
        ros.spin_until(lambda: alive() and clients["episode"].server_is_ready(), WAIT_S, "run_episode")
        result, _, _ = _episode(ros, clients["episode"], SuspensionParams(), _settings())  # episodes read road_csv
        assert result.success, result.reason
        _assert_same_metrics(metrics[-1], result.metrics)
        assert metrics[-1].rms_deflection_pooled_m > 1e-4  # the waves moved the struts
        assert sum(metrics[-1].bump_stop_contact_time_s) > 0.0  # the block put struts on their stops ...
        ros.spin_until(lambda: alive() and any(
            st.name == "/csv/simulator: bump stops" and st.level == b"\x01"
            for a in diagnostics for st in a.status), WAIT_S, "a bump-stop WARN on /diagnostics")
        status = next(st for a in diagnostics for st in a.status
                      if st.name == "/csv/simulator: bump stops" and st.level == b"\x01")
        values = {kv.key: int(kv.value) for kv in status.values}
        assert sum(values.values()) > 0  # ... and that was reported
    finally:
        procs.close()


def test_a_road_waits_for_the_nodes_named_not_for_whoever_subscribes_first(ros: Any, ros_domain_id: int) -> None:
    """wait_for_nodes: a stream does not start for a quicker subscriber (here: the test's
    "early" node, as a recorder or a bridge would be) while the named node is missing; it
    starts once that node subscribes, which then gets the stream from sample 0. A bad name is
    refused with the parameter's name, and the setting stays."""
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import GetParameters, SetParameters

    from hp_msgs.msg import RoadExcitation
    from hp_ros.qos import stream_qos

    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    procs = Processes(env)
    try:
        road = procs.start("hp_ros", "road", "-r", "__ns:=/named", "-p", "duration_s:=0.5", "-p", "wait_for_subscribers:=1",
                           "-p", "wait_for_nodes:=simulator")
        early = ros.node("early")
        early_got: list[Any] = []
        early.create_subscription(RoadExcitation, "/named/road", early_got.append, stream_qos())
        alive = all_alive(road)
        set_params = early.create_client(SetParameters, "/named/road/set_parameters")
        get_params = early.create_client(GetParameters, "/named/road/get_parameters")
        wait_service(ros, set_params, [road], "the road's set_parameters")
        wait_service(ros, get_params, [road], "the road's get_parameters")
        ros.spin_until(lambda: alive() and early.count_publishers("/named/road") >= 1, WAIT_S, "the road's publisher")
        # matched at once; with a count alone the stream would start within one 20 ms tick
        waited_since = time.monotonic()
        ros.spin_until(lambda: not alive() or time.monotonic() - waited_since > 2.0, WAIT_S, "2 s")
        assert alive() and early_got == [], "the stream started without the named node"
        assert "stream 1 starts" not in road.output

        bad = SetParameters.Request(parameters=[Parameter(name="wait_for_nodes", value=ParameterValue(
            type=ParameterType.PARAMETER_STRING, string_value="simulator,9lives"))])
        result = call(ros, set_params, bad, "set_parameters").results[0]
        assert not result.successful and "wait_for_nodes" in result.reason and "'9lives'" in result.reason, result.reason
        value = call(ros, get_params, GetParameters.Request(names=["wait_for_nodes"]), "get_parameters").values[0]
        assert value.string_value == "simulator"

        named = ros.node("simulator", namespace="/named")  # the node the road waits for
        named_got: list[Any] = []
        named.create_subscription(RoadExcitation, "/named/road", named_got.append, stream_qos())
        ros.spin_until(lambda: alive() and len(named_got) >= 501 and len(early_got) >= 501, WAIT_S,
                       "the stream, for the named node and the early one")
        assert [m.sample_index for m in named_got] == list(range(501))
        assert [m.sample_index for m in early_got] == list(range(501))
        assert "stream 1 starts: 2 subscription(s) matched (with /named/simulator)" in road.output, road.output
    finally:
        procs.close()


def test_a_lost_road_sample_stops_the_live_run_and_is_reported(ros: Any, twin: Any) -> None:
    from diagnostic_msgs.msg import DiagnosticArray

    from hp_msgs.msg import RoadExcitation
    from hp_ros.qos import stream_qos

    node = ros.node("gap_test")
    diagnostics: list[Any] = []
    node.create_subscription(DiagnosticArray, "/diagnostics", diagnostics.append, 100)
    pub = node.create_publisher(RoadExcitation, "/twin/road", stream_qos())
    alive = all_alive(*twin.values())
    ros.spin_until(lambda: alive() and pub.get_subscription_count() >= 1, WAIT_S, "the simulator's road subscription")
    samples = road_samples(40)
    for msg in samples[:21] + samples[22:]:  # sample 21 never sent
        pub.publish(msg)

    def reported() -> bool:
        return any(st.name == "/twin/simulator: live run" and st.level == b"\x02" and "expected 21" in st.message
                   for a in diagnostics for st in a.status)

    ros.spin_until(lambda: alive() and reported(), WAIT_S, "an ERROR status naming the lost sample")
    status = next(st for a in diagnostics for st in a.status if st.name == "/twin/simulator: live run" and st.level == b"\x02")
    values = {kv.key: kv.value for kv in status.values}
    assert int(values["lost_or_reordered_total"]) >= 1
    assert "road stream: stopped: sample 22 arrived, expected 21" in twin["sim"].output


def test_the_road_node_relays_a_replayed_road_topic_in_order(ros: Any, ros_domain_id: int) -> None:
    from hp_msgs.msg import RoadExcitation
    from hp_ros.qos import stream_qos

    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    procs = Processes(env)
    try:
        relay = procs.start("hp_ros", "road", "-r", "__ns:=/relay", "-p", "source:=topic")
        node = ros.node("relay_test")
        got: list[Any] = []
        node.create_subscription(RoadExcitation, "/relay/road", got.append, stream_qos())
        pub = node.create_publisher(RoadExcitation, "/relay/road_in", stream_qos())
        alive = all_alive(relay)
        ros.spin_until(lambda: alive() and pub.get_subscription_count() >= 1 and node.count_publishers("/relay/road") >= 1,
                       WAIT_S, "the relay's endpoints")
        samples = road_samples(500)
        for msg in samples:
            pub.publish(msg)
        ros.spin_until(lambda: alive() and len(got) >= len(samples), WAIT_S, "every relayed sample")
        assert [m.sample_index for m in got] == list(range(len(samples)))
        np.testing.assert_array_equal([m.elevation_m for m in got], [m.elevation_m for m in samples])
        assert got[7].header.stamp == samples[7].header.stamp
        pub.publish(samples[3])  # out of order: relayed, and reported
        ros.spin_until(lambda: alive() and len(got) > len(samples) and "arrived, expected 500" in relay.output,
                       WAIT_S, "the relay to report the reordered sample")
    finally:
        procs.close()


def test_sigint_during_an_episode_aborts_it_and_the_client_gets_the_reason(ros: Any, ros_domain_id: int) -> None:
    """The shutdown lets the running episode answer: aborted, "simulator shutting down",
    then the process exits 0 without a traceback."""
    from action_msgs.msg import GoalStatus

    from hp_msgs.action import RunEpisode
    from hp_msgs.msg import SuspensionParams

    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    procs = Processes(env)
    try:
        sim = procs.start("hp_ros", "simulator", "-r", "__ns:=/stop", "-p", "episode_chunk_s:=0.05",
                          "-p", "publish_clock:=false")
        node = ros.node("stop_test")
        clients = _clients(ros, node, "/stop")
        alive = all_alive(sim)
        ros.spin_until(lambda: alive() and clients["episode"].server_is_ready(), WAIT_S, "run_episode")
        goal = RunEpisode.Goal()
        goal.params, goal.settings = SuspensionParams(), _settings(duration_s=600.0)  # ten minutes: far from done
        feedback: list[Any] = []
        handle = send_goal(ros, clients["episode"], goal, "/stop/run_episode", feedback_callback=feedback.append)
        assert handle.accepted
        ros.spin_until(lambda: len(feedback) >= 2, WAIT_S, "episode feedback")
        result_future = handle.get_result_async()
        sim.process.send_signal(signal.SIGINT)
        answer = ros.wait_future(result_future, WAIT_S, "the aborted episode's result")
        assert answer.status == GoalStatus.STATUS_ABORTED
        assert not answer.result.success and answer.result.reason.startswith("simulator shutting down after ")
        assert sim.stop(timeout_s=WAIT_S) == 0
        assert "Traceback" not in sim.output and "ERROR" not in sim.output, sim.output
    finally:
        procs.close()
