"""The live twin on the harness: road node -> simulator node -> topics, services, action.

A road node and a simulator (namespace /twin) per test, on the test clock; runs are short
(3 s of road at 1 ms, the road paced in sim time). Every stream's outcome depends on the
samples alone, so the checks are exact where the physics is (the library's road bit for bit,
live metrics equal to an episode's and a batch's).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from simulator_support import (
    SIM_WAIT_S,
    Clients,
    assert_same_metrics,
    design_msg,
    road_samples,
    set_parameter,
    settings,
    stamp_ns,
    statuses,
    values,
    vector,
)

pytestmark = pytest.mark.ros

DURATION_S, WARMUP_S, STEP_S, SEED, DECIMATION = 3.0, 1.0, 1.0e-3, 4, 5
N_STEPS = int(round(DURATION_S / STEP_S))
B_DESIGN = (6.5e6, 3.0e-3, 3.5e-3, 6.0e6, 2.6e-3, 4.0e-3)  # inside Table 2, far from the baseline


class Listener:
    """The live topics of namespace ``ns``, collected from now on."""

    def __init__(self, twin: Any, ns: str = "/twin") -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import Imu

        from hp_msgs.msg import RideState, RoadExcitation, RunMetrics
        from hp_ros.qos import latched_qos, stream_qos

        self.states = twin.collect(RideState, f"{ns}/ride_state", stream_qos())
        self.imu = twin.collect(Imu, f"{ns}/imu", stream_qos())
        self.metrics = twin.collect(RunMetrics, f"{ns}/run_metrics", latched_qos(10))
        self.road = twin.collect(RoadExcitation, f"{ns}/road", stream_qos())
        self.diagnostics = twin.collect(DiagnosticArray, "/diagnostics", 100)


def _live_twin(twin: Any, ns: str = "/twin", road: dict[str, Any] | None = None, **sim: Any) -> tuple[Any, Any]:
    """A simulator and a road node (3 s of ISO 8608 road, seed 4) in ``ns``; the road starts
    once the simulator and the test's listener subscribe."""
    from hp_ros.nodes.road_node import RoadNode
    from hp_ros.nodes.simulator_node import SimulatorNode

    simulator = twin.add(SimulatorNode, namespace=ns, duration_s=DURATION_S, warmup_s=WARMUP_S, **sim)
    road_params = {"duration_s": DURATION_S, "road_seed": SEED, "wait_for_nodes": "simulator", "wait_for_subscribers": 2}
    road_node = twin.add(RoadNode, namespace=ns, **{**road_params, **(road or {})})
    return simulator, road_node


def _run(twin: Any, listener: Listener, runs: int = 1) -> Any:
    """The RunMetrics of live run number ``runs`` (counted from the listener's start)."""
    twin.until(lambda: len(listener.metrics) >= runs, SIM_WAIT_S, f"the RunMetrics of live run {runs}", step_s=0.05)
    return listener.metrics[runs - 1]


def _settings(**changes: Any) -> Any:
    run = {"duration_s": DURATION_S, "warmup_s": WARMUP_S, "road_seed": SEED, **changes}
    return settings(**run)


def test_live_topics_have_the_right_types_and_plausible_values(twin: Any) -> None:
    from hp_sim.config import RoadConfig, RunConfig, VehicleParams
    from hp_sim.road import iso8608_road

    listener = Listener(twin)
    _live_twin(twin, publish_decimation=DECIMATION, diagnostics_period_s=0.25)
    metrics = _run(twin, listener)
    expected = list(range(0, N_STEPS, DECIMATION))
    twin.until(lambda: len(listener.states) >= len(expected) and len(listener.imu) >= len(expected), SIM_WAIT_S,
               "every decimated ride state and Imu sample of the run")
    twin.until(lambda: any(st.message != "no run scored yet"
                           for st in statuses(listener.diagnostics, "hp_twin/twin/simulator/constraints")),
               SIM_WAIT_S, "diagnostics after the run", step_s=0.05)

    types = dict(twin.node("types").get_topic_names_and_types())
    assert types["/twin/ride_state"] == ["hp_msgs/msg/RideState"]
    assert types["/twin/imu"] == ["sensor_msgs/msg/Imu"]
    assert types["/diagnostics"] == ["diagnostic_msgs/msg/DiagnosticArray"]
    assert types["/twin/run_metrics"] == ["hp_msgs/msg/RunMetrics"]
    assert types["/twin/road"] == ["hp_msgs/msg/RoadExcitation"]

    # ride states: every decimated sample of the run, in order, stamped with its simulation time
    states = listener.states[: len(expected)]
    assert [s.sample_index for s in states] == expected
    t0 = stamp_ns(states[0].header.stamp)
    assert t0 == 0  # the first stream's time starts at 0
    for s in states:
        assert stamp_ns(s.header.stamp) - t0 == s.sample_index * 1_000_000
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
        assert fwd_z == pytest.approx(-math.sin(s.pitch_rad), abs=1e-12)  # nose down for pitch > 0
        assert left_z == pytest.approx(math.sin(s.roll_rad) * math.cos(s.pitch_rad), abs=1e-12)  # left up for roll > 0
        assert imu.angular_velocity.x == pytest.approx(s.roll_rate_rad_s)
        f = np.array([imu.linear_acceleration.x, imu.linear_acceleration.y, imu.linear_acceleration.z])
        assert np.linalg.norm(f) == pytest.approx(9.81 + s.body_accel_cg_m_s2, rel=1e-12)

    # /diagnostics: the four statuses of the simulator
    last = {st.name: st for a in listener.diagnostics for st in a.status}
    corners = ("fl", "fr", "rl", "rr")
    for part in ("live_run", "bump_stops", "constraints", *(f"struts/{k}" for k in corners)):
        assert f"hp_twin/twin/simulator/{part}" in last, sorted(last)
    for k in corners:  # one status per strut, keyed as the diagnostics tools group them
        strut = last[f"hp_twin/twin/simulator/struts/{k}"]
        assert strut.level == b"\x00" and strut.hardware_id == f"strut_{k}"  # OK: precharge below static pressure
        strut_values = {name: float(v) for name, v in values(strut).items()}
        assert strut_values["charge_pressure_pa"] < strut_values["static_pressure_pa"]
    assert metrics.feasible == last["hp_twin/twin/simulator/constraints"].message.startswith("last scored run meets")

    # the road node's samples are the library's ISO 8608 road for its seed, bit for bit
    road = iso8608_road(RoadConfig(road_seed=SEED), VehicleParams(), RunConfig(duration_s=DURATION_S, warmup_s=0.0))
    assert [r.sample_index for r in listener.road] == list(range(N_STEPS + 1))
    np.testing.assert_array_equal([r.elevation_m for r in listener.road], road.elevation_m)

    # run metrics: the baseline scores objective 1 on its own road
    assert metrics.samples_scored == N_STEPS - int(WARMUP_S / STEP_S)
    assert metrics.objective == pytest.approx(1.0, abs=1e-15)


def test_with_publish_clock_the_simulator_publishes_its_live_time_on_clock(twin: Any) -> None:
    """/clock carries the stamp of every published ride state (the road comes from the test:
    the harness's nodes take /clock as their time between the test's steps, which a paced
    road would follow)."""
    from rosgraph_msgs.msg import Clock

    from hp_msgs.msg import RideState, RoadExcitation
    from hp_ros.nodes.simulator_node import SimulatorNode
    from hp_ros.qos import stream_qos

    sim = twin.add(SimulatorNode, namespace="/twin", duration_s=DURATION_S, warmup_s=WARMUP_S,
                   publish_decimation=DECIMATION)
    assert set_parameter(sim, "publish_clock", True).successful
    states = twin.collect(RideState, "/twin/ride_state", stream_qos())
    clocks = twin.collect(Clock, "/clock", stream_qos())
    pub = twin.node("road_source").create_publisher(RoadExcitation, "/twin/road", stream_qos())
    twin.until(lambda: pub.get_subscription_count() >= 1, SIM_WAIT_S, "the simulator's road subscription")
    for msg in road_samples(201):
        pub.publish(msg)
    twin.until(lambda: len(states) >= 40 and len(clocks) >= 40, SIM_WAIT_S, "40 ride states and their clocks")
    twin.settle()
    assert [s.sample_index for s in states] == list(range(0, 200, DECIMATION))
    assert [stamp_ns(c.clock) for c in clocks] == [stamp_ns(s.header.stamp) for s in states]
    assert set_parameter(sim, "publish_clock", False).successful
    for msg in road_samples(101):  # a new stream: ride states, no clock
        pub.publish(msg)
    twin.until(lambda: len(states) >= 60, SIM_WAIT_S, "the second stream's ride states")
    assert len(clocks) == 40


def test_live_and_episode_metrics_agree(twin: Any) -> None:
    from hp_msgs.msg import SuspensionParams

    listener = Listener(twin)
    _live_twin(twin, publish_decimation=DECIMATION)
    live = _run(twin, listener)
    feedback: list[Any] = []
    result, _ = Clients(twin, twin.node("client"), "/twin").episode(SuspensionParams(), _settings(), feedback)
    assert result.success, result.reason
    assert_same_metrics(live, result.metrics)
    # feedback is lossy (a shallow topic of its own): what arrives is in order and in range
    assert feedback and [f.samples_done for f in feedback] == sorted(f.samples_done for f in feedback)
    assert all(0 < f.progress_fraction <= 1 and f.sim_time_s == pytest.approx(f.samples_done * STEP_S) for f in feedback)


def test_set_parameters_take_effect_for_the_next_run(twin: Any) -> None:
    from std_srvs.srv import Trigger

    from hp_msgs.msg import SuspensionParams

    listener = Listener(twin)
    _live_twin(twin, publish_decimation=DECIMATION)
    clients = Clients(twin, twin.node("client"), "/twin")
    baseline_run = _run(twin, listener)
    reply = clients.put(design_msg(B_DESIGN))
    assert reply.success, reply.reason
    assert vector(reply.params) == B_DESIGN
    assert vector(clients.design()) == B_DESIGN
    assert clients.call(clients.restart, Trigger.Request(), "road restart").success
    b_run = _run(twin, listener, runs=2)
    assert vector(b_run.params) == B_DESIGN
    assert abs(b_run.objective - 1.0) > 1e-3 and b_run.rms_body_accel_cg_m_s2 != baseline_run.rms_body_accel_cg_m_s2
    # the new design's live run is what an episode and a batch give for it
    episode, _ = clients.episode(SuspensionParams(), _settings())
    assert_same_metrics(b_run, episode.metrics)
    scored = clients.batch([design_msg(B_DESIGN), SuspensionParams()], _settings())
    assert scored.success, scored.reason
    assert_same_metrics(b_run, scored.metrics[0])
    assert_same_metrics(b_run, scored.metrics[1])  # all-zero params = the design in effect
    assert scored.fitness[0] == pytest.approx(b_run.objective, rel=1e-12) if b_run.feasible else scored.fitness[0] > 1e6


def test_episode_feedback_telemetry_and_cancel(twin: Any) -> None:
    """A cancel reaches a running episode between its chunks (the worker spun in its own
    thread, as in its process): the result says how far it got, and the telemetry holds
    every sample up to there, in order, and none after."""
    from action_msgs.msg import GoalStatus
    from action_msgs.srv import CancelGoal

    from hp_msgs.action import RunEpisode
    from hp_msgs.msg import RideState, SuspensionParams
    from hp_ros.nodes.simulator_node import SimulatorNode
    from hp_ros.qos import stream_qos

    sim = twin.add(SimulatorNode, namespace="/twin", episode_chunk_s=0.1)
    node = twin.node("client")
    states: list[Any] = []
    telemetry = node.create_subscription(RideState, "/twin/episode/ride_state", states.append, stream_qos())
    clients = Clients(twin, node, "/twin")
    twin.until(lambda: telemetry.get_publisher_count() >= 1, SIM_WAIT_S, "the episode telemetry, matched")
    feedback: list[Any] = []
    cancels: list[Any] = []

    def on_feedback(msg: Any) -> None:
        """Cancel at the first feedback after the acceptance (a step waits while the episode
        runs; the callbacks of the test's nodes, like this one, still run meanwhile)."""
        feedback.append(msg.feedback)
        goal_handle = sent.result() if sent.done() else None
        if goal_handle is not None and not cancels:
            cancels.append(goal_handle.cancel_goal_async())

    twin.until(clients.episode_client.server_is_ready, SIM_WAIT_S, "the run_episode action")
    goal = RunEpisode.Goal(params=SuspensionParams(), settings=_settings(duration_s=60.0, publish_telemetry=True))
    with twin.worker_thread(sim):
        sent = clients.episode_client.send_goal_async(goal, feedback_callback=on_feedback)
        handle = twin.wait_future(sent, SIM_WAIT_S, "the goal's acceptance")
        assert handle.accepted
        answer = twin.wait_future(handle.get_result_async(), SIM_WAIT_S, "the cancelled episode's result")
    assert cancels and cancels[0].result().return_code == CancelGoal.Response.ERROR_NONE
    result = answer.result
    assert answer.status == GoalStatus.STATUS_CANCELED
    assert not result.success and result.reason.startswith("cancelled after ") and result.reason.endswith(" of 60000 samples")
    assert 0 < feedback[0].progress_fraction < 1 and feedback[0].samples_done > 0
    done = int(result.reason.split("after ")[1].split(" of")[0])
    assert feedback[0].samples_done <= done < 60000 and done % 100 == 0  # stopped at a chunk's end
    # every sample was published before the result: what is still on its way is the
    # middleware's to deliver, in its own (wall) time when the reader fell behind the burst
    twin.settle_until(lambda: len(states) >= done, f"the cancelled episode's telemetry ({done} samples)")
    assert [s.sample_index for s in states] == list(range(done))  # every sample, in order, none after the cancel
    assert stamp_ns(states[0].header.stamp) == 0 and stamp_ns(states[1].header.stamp) == 1_000_000


def test_a_road_from_csv_drives_the_simulator(twin: Any, tmp_path: Any) -> None:
    from hp_msgs.msg import SuspensionParams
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

    listener = Listener(twin, "/csv")
    _live_twin(twin, "/csv", road={"source": "csv", "road_csv": str(path)}, road_csv=str(path),
               publish_decimation=DECIMATION, diagnostics_period_s=0.25)
    live = _run(twin, listener)
    assert [r.sample_index for r in listener.road] == list(range(N_STEPS + 1))
    np.testing.assert_array_equal([r.elevation_m for r in listener.road], expected.elevation_m)  # the CSV, resampled
    result, _ = Clients(twin, twin.node("client"), "/csv").episode(SuspensionParams(), _settings())  # episodes read road_csv
    assert result.success, result.reason
    assert_same_metrics(live, result.metrics)
    assert live.rms_deflection_pooled_m > 1e-4  # the waves moved the struts
    assert sum(live.bump_stop_contact_time_s) > 0.0  # the block put struts on their stops ...

    def warned() -> list[Any]:
        return [st for st in statuses(listener.diagnostics, "hp_twin/csv/simulator/bump_stops") if st.level == b"\x01"]

    twin.until(lambda: warned(), SIM_WAIT_S, "a bump-stop WARN on /diagnostics", step_s=0.05)
    assert sum(int(v) for v in values(warned()[0]).values()) > 0  # ... and that was reported


def test_a_road_waits_for_the_nodes_named_not_for_whoever_subscribes_first(twin: Any, capfd: Any) -> None:
    """wait_for_nodes: a stream does not start for a quicker subscriber (here: the test's
    "early" node, as a recorder or a bridge would be) while the named node is missing; it
    starts once that node subscribes, which then gets the stream from sample 0. A bad name is
    refused with the parameter's name, and the setting stays."""
    from hp_msgs.msg import RoadExcitation
    from hp_ros.nodes.road_node import RoadNode
    from hp_ros.qos import stream_qos

    early_got = twin.collect(RoadExcitation, "/named/road", stream_qos())
    road = twin.add(RoadNode, namespace="/named", duration_s=0.5, wait_for_subscribers=1, wait_for_nodes="simulator")
    twin.until(lambda: road.count_subscribers("/named/road") >= 1, SIM_WAIT_S, "the early subscription")
    twin.run_for(2.0, step_s=0.05)  # the early subscription matched at once; the named node never came
    assert early_got == [] and road.streams_done == 0, "the stream started without the named node"
    assert "stream 1 starts" not in capfd.readouterr().err

    result = set_parameter(road, "wait_for_nodes", "simulator,9lives")
    assert not result.successful and "wait_for_nodes" in result.reason and "'9lives'" in result.reason, result.reason
    assert road.get_parameter("wait_for_nodes").value == "simulator"

    named = twin.node("simulator", namespace="/named")  # the node the road waits for
    named_got: list[Any] = []
    named.create_subscription(RoadExcitation, "/named/road", named_got.append, stream_qos())
    twin.until(lambda: len(named_got) >= 501 and len(early_got) >= 501, SIM_WAIT_S,
               "the stream, for the named node and the early one", step_s=0.05)
    assert [m.sample_index for m in named_got] == list(range(501))
    assert [m.sample_index for m in early_got] == list(range(501))
    assert "stream 1 starts: 2 subscription(s) matched (with /named/simulator)" in capfd.readouterr().err


def test_a_lost_road_sample_stops_the_live_run_and_is_reported(twin: Any, capfd: Any) -> None:
    from diagnostic_msgs.msg import DiagnosticArray

    from hp_msgs.msg import RoadExcitation, RunMetrics
    from hp_ros.nodes.simulator_node import SimulatorNode
    from hp_ros.qos import latched_qos, stream_qos

    twin.add(SimulatorNode, namespace="/twin", duration_s=DURATION_S, warmup_s=WARMUP_S, diagnostics_period_s=0.25)
    diagnostics = twin.collect(DiagnosticArray, "/diagnostics", 100)
    metrics = twin.collect(RunMetrics, "/twin/run_metrics", latched_qos(10))
    pub = twin.node("road_source").create_publisher(RoadExcitation, "/twin/road", stream_qos())
    twin.until(lambda: pub.get_subscription_count() >= 1, SIM_WAIT_S, "the simulator's road subscription")
    samples = road_samples(N_STEPS + 1)
    for msg in samples[:21] + samples[22:]:  # sample 21 never sent
        pub.publish(msg)

    def errors() -> list[Any]:
        return [st for st in statuses(diagnostics, "hp_twin/twin/simulator/live_run") if st.level == b"\x02"]

    twin.until(lambda: errors(), SIM_WAIT_S, "an ERROR status naming the lost sample", step_s=0.05)
    status = values(errors()[0])
    assert status["lost_or_reordered_total"] == "1"
    assert status["last_event"] == "ERROR: stopped: sample 22 arrived, expected 21 (lost or reordered)"
    assert "road stream: stopped: sample 22 arrived, expected 21" in capfd.readouterr().err
    twin.run_for(0.5, step_s=0.05)
    assert metrics == []  # the stopped run is never scored


def test_the_road_node_relays_a_replayed_road_topic_in_order(twin: Any, capfd: Any) -> None:
    from hp_msgs.msg import RoadExcitation
    from hp_ros.nodes.road_node import RoadNode
    from hp_ros.qos import stream_qos

    twin.add(RoadNode, namespace="/relay", source="topic")
    node = twin.node("replay")
    got: list[Any] = []
    relayed = node.create_subscription(RoadExcitation, "/relay/road", got.append, stream_qos())
    pub = node.create_publisher(RoadExcitation, "/relay/road_in", stream_qos())
    twin.until(lambda: pub.get_subscription_count() >= 1 and relayed.get_publisher_count() >= 1, SIM_WAIT_S,
               "the relay's endpoints, matched")
    samples = road_samples(500)
    for msg in samples:
        pub.publish(msg)
    twin.until(lambda: len(got) >= len(samples), SIM_WAIT_S, "every relayed sample")
    assert [m.sample_index for m in got] == list(range(len(samples)))
    np.testing.assert_array_equal([m.elevation_m for m in got], [m.elevation_m for m in samples])
    assert got[7].header.stamp == samples[7].header.stamp
    assert "arrived, expected" not in capfd.readouterr().err
    pub.publish(samples[3])  # out of order: relayed, and reported
    twin.until(lambda: len(got) > len(samples), SIM_WAIT_S, "the reordered sample, relayed")
    assert got[-1].sample_index == 3
    assert "road_in: sample 3 arrived, expected 500: lost or reordered" in capfd.readouterr().err
