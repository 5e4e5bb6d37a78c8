"""Findings of issue 11 against the road node and the simulator's live path: each bad input
is refused in one line and the node keeps serving (every test ends with a normal request).

One simulator and one CSV road node (namespace /refuse) serve the module.
"""

from __future__ import annotations

import math
import os
from typing import Any

import pytest
from nodes_support import WAIT_S, Processes, all_alive, call, road_samples, wait_service

pytestmark = [pytest.mark.ros, pytest.mark.timeout(300)]

DURATION_S, WARMUP_S, STEP_S = 2.0, 0.5, 1.0e-3
NS = "/refuse"


@pytest.fixture(scope="module")
def nodes(ros_domain_id: int, tmp_path_factory: Any) -> Any:
    from hp_sim.config import RoadConfig, RunConfig, VehicleParams
    from hp_sim.road import iso8608_road, save_road_csv

    csv = tmp_path_factory.mktemp("road") / "road.csv"
    save_road_csv(iso8608_road(RoadConfig(road_seed=2), VehicleParams.preset("paper"), RunConfig(duration_s=DURATION_S, warmup_s=0.0)), csv)
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env.pop("ROS_STATIC_PEERS", None)
    procs = Processes(env)
    sim = procs.start("hp_ros", "simulator", "-r", f"__ns:={NS}", "-p", f"duration_s:={DURATION_S}",
                      "-p", f"warmup_s:={WARMUP_S}", "-p", "publish_clock:=false", "-p", "diagnostics_period_s:=0.2")
    road = procs.start("hp_ros", "road", "-r", f"__ns:={NS}", "-p", "source:=csv", "-p", f"road_csv:={csv}",
                       "-p", f"duration_s:={DURATION_S}", "-p", "autostart:=false", "-p", "rate_factor:=4.0")
    try:
        yield {"sim": sim, "road": road, "csv": csv}
    finally:
        procs.close()


def _set(ros: Any, client: Any, name: str, value: Any) -> Any:
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    request = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
    return call(ros, client, request, f"set {name}").results[0]


def _get(ros: Any, client: Any, name: str) -> Any:
    from rcl_interfaces.srv import GetParameters

    return call(ros, client, GetParameters.Request(names=[name]), f"get {name}").values[0]


def _after(metrics: list[Any], since_ns: int) -> list[Any]:
    """The RunMetrics stamped after ``since_ns`` (wall time of the scoring)."""
    from rclpy.time import Time

    return [m for m in metrics if Time.from_msg(m.header.stamp).nanoseconds > since_ns]


def test_road_csv_typo_at_run_time_is_refused_and_the_road_node_lives(ros: Any, nodes: Any, tmp_path: Any) -> None:
    """A missing file or a directory set through set_parameters used to kill the road node."""
    from rcl_interfaces.srv import GetParameters, SetParameters
    from std_srvs.srv import Trigger

    from hp_msgs.msg import RunMetrics
    from hp_ros.qos import latched_qos

    node = ros.node("csv_typo")
    set_params = node.create_client(SetParameters, f"{NS}/road/set_parameters")
    get_params = node.create_client(GetParameters, f"{NS}/road/get_parameters")
    restart = node.create_client(Trigger, f"{NS}/road/restart")
    for client in (set_params, get_params, restart):
        wait_service(ros, client, [nodes["road"]], client.srv_name)
    good = str(nodes["csv"])
    semicolons = tmp_path / "semi.csv"
    semicolons.write_text(nodes["csv"].read_text().replace(",", ";"))
    for value, allowed in ((str(tmp_path / "missing.csv"), "an existing road CSV file"),
                           (str(tmp_path), "not a directory"),
                           (str(semicolons), "allowed: commas")):
        result = _set(ros, set_params, "road_csv", value)
        assert not result.successful, value
        assert "csv" in result.reason and allowed in result.reason, result.reason
        assert _get(ros, get_params, "road_csv").string_value == good  # state unchanged
    result = _set(ros, set_params, "duration_s", 1.0e5)  # 1e8 samples: refused before allocating anything
    assert not result.successful and "max_run_samples = 2000000" in result.reason, result.reason
    assert _get(ros, get_params, "duration_s").double_value == DURATION_S
    # still serving: the restarted stream drives a whole scored run (so it has ended before the next test)
    metrics: list[Any] = []
    node.create_subscription(RunMetrics, f"{NS}/run_metrics", metrics.append, latched_qos(10))
    since_ns = node.get_clock().now().nanoseconds
    assert call(ros, restart, Trigger.Request(), "restart").success
    ros.spin_until(lambda: all_alive(nodes["road"], nodes["sim"])() and _after(metrics, since_ns) != [], WAIT_S,
                   "the RunMetrics of the restarted CSV stream")


def test_a_nan_road_elevation_is_refused_on_diagnostics_and_the_simulator_lives(ros: Any, nodes: Any) -> None:
    """One RoadExcitation with elevation_m[0] = NaN used to kill the simulator process."""
    from diagnostic_msgs.msg import DiagnosticArray

    from hp_msgs.msg import RoadExcitation, RunMetrics
    from hp_ros.qos import latched_qos, stream_qos

    node = ros.node("nan_road")
    diagnostics: list[Any] = []
    metrics: list[Any] = []
    diag = node.create_subscription(DiagnosticArray, "/diagnostics", diagnostics.append, 100)
    node.create_subscription(RunMetrics, f"{NS}/run_metrics", metrics.append, latched_qos(10))
    pub = node.create_publisher(RoadExcitation, f"{NS}/road", stream_qos())
    alive = all_alive(nodes["sim"])
    # the statuses below go out once (volatile): the road starts only when /diagnostics is matched too
    ros.spin_until(lambda: alive() and pub.get_subscription_count() >= 1
                   and diag.get_publisher_count() >= max(1, node.count_publishers("/diagnostics")), WAIT_S,
                   "the simulator's road subscription and its /diagnostics publisher")

    def errors(text: str) -> list[Any]:
        """ERROR reports of the live run whose newest event holds ``text`` (an event is
        reported, and counted, even when a new stream reset the status before the report)."""
        return [st for a in diagnostics for st in a.status
                if st.name == f"{NS}/simulator: live run" and st.level == b"\x02"
                and any(kv.key == "last_event" and text in kv.value for kv in st.values)]

    first = road_samples(1)[0]
    first.elevation_m[0] = math.nan  # the first sample of a stream
    pub.publish(first)
    ros.spin_until(lambda: alive() and errors("nan, ") and errors("allowed: finite elevations") != [], WAIT_S,
                   "an ERROR status for the NaN stream start")
    samples = road_samples(30)
    samples[20].elevation_m[2] = math.nan  # and one in the middle of a stream
    for msg in samples:
        pub.publish(msg)
    ros.spin_until(lambda: alive() and errors("sample 20 has a non-finite elevation") != [], WAIT_S,
                   "an ERROR status naming sample 20")
    # still alive and serving: a whole clean stream is run and scored
    since_ns = node.get_clock().now().nanoseconds  # (a latched earlier run's metrics may still arrive)
    for msg in road_samples(int(round(DURATION_S / STEP_S)) + 1):
        pub.publish(msg)
    ros.spin_until(lambda: alive() and _after(metrics, since_ns) != [], WAIT_S, "the clean stream's RunMetrics")
    scored = _after(metrics, since_ns)[0]
    assert scored.samples_scored == int(round((DURATION_S - WARMUP_S) / STEP_S))
    assert math.isfinite(scored.objective)


def test_a_read_only_twin_refuses_every_write_and_counts_them(ros: Any, ros_domain_id: int) -> None:
    """Any process on the domain could change a running twin's struts (issue 16, part 3)."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rcl_interfaces.srv import GetParameters, SetParameters

    from hp_msgs.msg import StrutParams, SuspensionParams
    from hp_msgs.srv import EvaluateBatch, GetSuspensionParams, SetSuspensionParams

    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    procs = Processes(env)
    try:
        shadow = procs.start("hp_ros", "simulator", "-r", "__ns:=/shadow", "-p", "read_only:=true",
                             "-p", "publish_clock:=false", "-p", "diagnostics_period_s:=0.2")
        node = ros.node("writer")
        diagnostics: list[Any] = []
        node.create_subscription(DiagnosticArray, "/diagnostics", diagnostics.append, 100)
        clients = {"set": node.create_client(SetSuspensionParams, "/shadow/set_suspension_params"),
                   "get": node.create_client(GetSuspensionParams, "/shadow/get_suspension_params"),
                   "batch": node.create_client(EvaluateBatch, "/shadow/evaluate_batch"),
                   "set_params": node.create_client(SetParameters, "/shadow/simulator/set_parameters"),
                   "get_params": node.create_client(GetParameters, "/shadow/simulator/get_parameters")}
        for client in clients.values():
            wait_service(ros, client, [shadow], client.srv_name)
        design = SuspensionParams(front=StrutParams(charge_pressure_pa=6e6, gas_volume_m3=3e-3, orifice_diameter_m=4e-3),
                                  rear=StrutParams(charge_pressure_pa=6e6, gas_volume_m3=3e-3, orifice_diameter_m=4e-3))
        reply = call(ros, clients["set"], SetSuspensionParams.Request(params=design), "set_suspension_params")
        assert not reply.success and "read-only" in reply.reason and "read_only:=true" in reply.reason
        assert reply.params.front.charge_pressure_pa == 5e6  # the design in effect, unchanged
        for name, value in (("fl.charge_pressure_pa", 6e6), ("duration_s", 10.0), ("publish_decimation", 10)):
            result = _set(ros, clients["set_params"], name, value)
            assert not result.successful and "read-only" in result.reason and name in result.reason, result.reason
        assert _get(ros, clients["get_params"], "duration_s").double_value == 20.0
        assert call(ros, clients["get"], GetSuspensionParams.Request(), "get").params.front.charge_pressure_pa == 5e6
        # reading is not writing: a batch is served
        batch = EvaluateBatch.Request(designs=[design])
        batch.settings.duration_s, batch.settings.warmup_s = 2.0, 0.5
        assert call(ros, clients["batch"], batch, "evaluate_batch").success

        def writes() -> Any:
            return next((st for a in reversed(diagnostics) for st in a.status if st.name == "/shadow/simulator: writes"), None)

        ros.spin_until(lambda: (w := writes()) is not None and "4 write(s) refused" in w.message, WAIT_S,
                       "the refused writes on /diagnostics")
        values = {kv.key: kv.value for kv in writes().values}
        assert values["refused_set_suspension_params"] == "1" and values["refused_set_parameters"] == "3"
        assert writes().level == b"\x01"
    finally:
        procs.close()
