"""hp_msgs between two nodes over DDS, in one process: topics both ways and two services.

The test publishes RoadExcitation samples; a peer node answers each with a RideState and
serves SetSuspensionParams / GetSuspensionParams (a good design takes effect, a bad one is
refused naming the field and changes nothing). Every sample is answered, none lost, none
reordered, values carried exactly. Between processes (and hosts) the same middleware carries
the twin's services and topics in tests/process/test_multihost.py.
"""

from __future__ import annotations

import math
from typing import Any

import pytest

pytestmark = pytest.mark.ros


N_SAMPLES = 25


def _reliable_latched_qos(depth: int) -> Any:
    """Reliable, transient-local: a sample sent before the match still arrives."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _validate(params: Any) -> str:
    """'' if every strut parameter is finite and positive, else the reason naming the field."""
    for corner in ("front", "rear"):
        strut = getattr(params, corner)
        for field_name in ("charge_pressure_pa", "gas_volume_m3", "orifice_diameter_m"):
            value = getattr(strut, field_name)
            if not (math.isfinite(value) and value > 0.0):
                return f"{corner}.{field_name} = {value!r}: must be finite and > 0"
    return ""


def _peer(twin: Any) -> None:
    """The peer: answers road samples with ride states, serves the parameter services."""
    from hp_msgs.msg import RideState, RoadExcitation, SuspensionParams
    from hp_msgs.srv import GetSuspensionParams, SetSuspensionParams

    node = twin.node("ipc_peer")
    current = SuspensionParams()
    current.front.charge_pressure_pa = current.rear.charge_pressure_pa = 5.0e6
    current.front.gas_volume_m3 = current.rear.gas_volume_m3 = 4.5e-3
    current.front.orifice_diameter_m = current.rear.orifice_diameter_m = 5.0e-3
    state_pub = node.create_publisher(RideState, "ipc_state", _reliable_latched_qos(N_SAMPLES * 2))

    def on_road(sample: RoadExcitation) -> None:
        state = RideState()
        state.header = sample.header
        state.sample_index = sample.sample_index
        state.deflection_m = [-x for x in sample.elevation_m]
        state.deflection_rate_m_s = [-v for v in sample.elevation_rate_m_s]
        state.bump_stop_contact = [bool(abs(x) > 0.1) for x in sample.elevation_m]
        state_pub.publish(state)

    def on_set(request: Any, response: Any) -> Any:
        nonlocal current
        reason = _validate(request.params)
        response.success, response.reason = reason == "", reason
        if response.success:
            current = request.params
        response.params = current
        return response

    def on_get(request: Any, response: Any) -> Any:
        response.success, response.reason, response.params = True, "", current
        return response

    node.create_subscription(RoadExcitation, "ipc_road", on_road, _reliable_latched_qos(N_SAMPLES * 2))
    node.create_service(SetSuspensionParams, "ipc/set_suspension_params", on_set)
    node.create_service(GetSuspensionParams, "ipc/get_suspension_params", on_get)


def _design(p_front: float, d_rear: float) -> Any:
    from hp_msgs.msg import SuspensionParams

    design = SuspensionParams()
    design.front.charge_pressure_pa, design.front.gas_volume_m3, design.front.orifice_diameter_m = p_front, 2.85e-3, 3.0e-3
    design.rear.charge_pressure_pa, design.rear.gas_volume_m3, design.rear.orifice_diameter_m = 7.2e6, 2.31e-3, d_rear
    return design


def test_two_nodes_exchange_topics_and_services(twin: Any) -> None:
    from hp_msgs.msg import RideState, RoadExcitation
    from hp_msgs.srv import GetSuspensionParams, SetSuspensionParams

    _peer(twin)
    node = twin.node("ipc_test")
    received = twin.collect(RideState, "/ipc_state", _reliable_latched_qos(N_SAMPLES * 2))
    road_pub = node.create_publisher(RoadExcitation, "/ipc_road", _reliable_latched_qos(N_SAMPLES * 2))
    set_client = node.create_client(SetSuspensionParams, "/ipc/set_suspension_params")
    get_client = node.create_client(GetSuspensionParams, "/ipc/get_suspension_params")
    twin.settle_until(lambda: road_pub.get_subscription_count() >= 1 and set_client.service_is_ready()
                      and get_client.service_is_ready(), "the peer's subscription and services")

    # --- topics: every sample answered, none lost, none reordered, values carried exactly
    sent = []
    for k in range(N_SAMPLES):
        sample = RoadExcitation()
        sample.header.stamp.sec, sample.header.stamp.nanosec = 100 + k // 4, (k % 4) * 250_000_000
        sample.header.frame_id = "road"
        sample.sample_index = k
        sample.sample_period_s = 0.25
        sample.speed_m_s = 20.0
        sample.elevation_m = [0.001 * k, -0.002 * k, 0.003 * k, 0.05 + 0.01 * k]
        sample.elevation_rate_m_s = [0.1, 0.2 * k, -0.3, 1e-3 * k]
        road_pub.publish(sample)
        sent.append(sample)
    twin.settle_until(lambda: len(received) >= N_SAMPLES, f"{N_SAMPLES} ride states")
    assert [s.sample_index for s in received] == list(range(N_SAMPLES))
    for sample, state in zip(sent, received):
        assert state.header == sample.header
        assert list(state.deflection_m) == [-x for x in sample.elevation_m]
        assert list(state.deflection_rate_m_s) == [-v for v in sample.elevation_rate_m_s]
        assert list(state.bump_stop_contact) == [abs(x) > 0.1 for x in sample.elevation_m]
    assert any(any(s.bump_stop_contact) for s in received) and not all(any(s.bump_stop_contact) for s in received)

    # --- services: a good request takes effect, a bad one is rejected and changes nothing
    def call(client: Any, request: Any) -> Any:
        return twin.wait_future(client.call_async(request), 1.0, f"{client.srv_name} reply")

    good = _design(7.0e6, 3.69e-3)
    reply = call(set_client, SetSuspensionParams.Request(params=good))
    assert reply.success and reply.reason == "" and reply.params == good
    got = call(get_client, GetSuspensionParams.Request())
    assert got.success and got.params == good
    bad = _design(6.0e6, float("nan"))
    reply = call(set_client, SetSuspensionParams.Request(params=bad))
    assert not reply.success
    assert "rear.orifice_diameter_m" in reply.reason and "nan" in reply.reason
    assert reply.params == good
    assert call(get_client, GetSuspensionParams.Request()).params == good


def test_a_reader_far_behind_a_burst_loses_nothing_of_a_stream(twin: Any) -> None:
    """A stream's depth holds between nodes of one process: a burst of 20 000 samples (an
    episode's telemetry) published while the reader takes none arrives whole and in order.
    Fast DDS's default resource limit (5000 samples) would cut the history below the depth;
    ros2_ws/fastdds.xml raises it."""
    from hp_msgs.msg import RideState
    from hp_ros.qos import stream_qos

    n = 20_000
    received = twin.collect(RideState, "/ipc_burst", stream_qos())
    pub = twin.node("ipc_burst").create_publisher(RideState, "/ipc_burst", stream_qos())
    twin.settle_until(lambda: pub.get_subscription_count() >= 1, "the burst's reader")
    state = RideState()
    for k in range(n):  # the executor runs no callback meanwhile: the reader falls n behind
        state.sample_index = k
        pub.publish(state)
    twin.settle_until(lambda: len(received) >= n, f"{n} samples of the burst")
    assert [s.sample_index for s in received] == list(range(n))
