"""Two OS processes talk hp_msgs over DDS: topics both ways and two services.

The test process publishes RoadExcitation samples; a peer process (this file run as a
script) answers each with a RideState and serves SetSuspensionParams /
GetSuspensionParams. Both run in the test module's own ROS_DOMAIN_ID with localhost-only
discovery (tests/conftest.py); every wait is bounded.
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import subprocess
import sys
import time
import uuid
from typing import Any

import pytest

N_SAMPLES = 25
WAIT_S = 30.0  # bound for discovery and replies on a loaded 2-core machine
PEER_MAX_LIFETIME_S = 120.0

# ---------------------------------------------------------------------------- the peer


def _reliable_latched_qos(depth: int) -> Any:
    """Reliable, transient-local: a sample sent before the match still arrives."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )


def _validate(params: Any) -> str:
    """'' if every strut parameter is finite and positive, else the reason naming the field."""
    for corner in ("front", "rear"):
        strut = getattr(params, corner)
        for field_name in ("charge_pressure_pa", "gas_volume_m3", "orifice_diameter_m"):
            value = getattr(strut, field_name)
            if not (math.isfinite(value) and value > 0.0):
                return f"{corner}.{field_name} = {value!r}: must be finite and > 0"
    return ""


def run_peer(road_topic: str, state_topic: str, service_prefix: str) -> int:
    """The peer process: answer road samples with ride states, serve the parameter services."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.node import Node

    from hp_msgs.msg import RideState, RoadExcitation, SuspensionParams
    from hp_msgs.srv import GetSuspensionParams, SetSuspensionParams

    rclpy.init()
    node = Node("ipc_peer")
    current = SuspensionParams()
    current.front.charge_pressure_pa = current.rear.charge_pressure_pa = 5.0e6
    current.front.gas_volume_m3 = current.rear.gas_volume_m3 = 4.5e-3
    current.front.orifice_diameter_m = current.rear.orifice_diameter_m = 5.0e-3
    state_pub = node.create_publisher(RideState, state_topic, _reliable_latched_qos(N_SAMPLES * 2))

    def on_road(sample: RoadExcitation) -> None:
        state = RideState()
        state.header = sample.header
        state.sample_index = sample.sample_index
        state.deflection_m = [-x for x in sample.elevation_m]
        state.deflection_rate_m_s = [-v for v in sample.elevation_rate_m_s]
        # Python bools: a numpy.bool_ here aborts the process in the C converter.
        state.bump_stop_contact = [bool(abs(x) > 0.1) for x in sample.elevation_m]
        state_pub.publish(state)

    def on_set(request: Any, response: Any) -> Any:
        nonlocal current
        reason = _validate(request.params)
        response.success = reason == ""
        response.reason = reason
        if response.success:
            current = request.params
        response.params = current
        return response

    def on_get(request: Any, response: Any) -> Any:
        response.success, response.reason, response.params = True, "", current
        return response

    node.create_subscription(RoadExcitation, road_topic, on_road, _reliable_latched_qos(N_SAMPLES * 2))
    node.create_service(SetSuspensionParams, f"{service_prefix}/set_suspension_params", on_set)
    node.create_service(GetSuspensionParams, f"{service_prefix}/get_suspension_params", on_get)
    print(
        f"peer ready pid={os.getpid()} domain_id={node.context.get_domain_id()} "
        f"range={os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')}",
        flush=True,
    )
    deadline = time.monotonic() + PEER_MAX_LIFETIME_S  # never outlive a crashed test
    try:
        while rclpy.ok() and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        # SIGINT can shut the context down inside spin_once (RCLError "context is not
        # valid"); that is the requested stop. Anything while the context is valid is real.
        if node.context.ok():
            raise
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    print("peer stopped", flush=True)
    return 0


# ---------------------------------------------------------------------------- the test


@pytest.fixture
def peer(ros: Any) -> Any:
    """Start the peer process with unique names in the test's ROS domain; stop it after."""
    suffix = uuid.uuid4().hex[:8]
    names = {"road": f"ipc_road_{suffix}", "state": f"ipc_state_{suffix}", "services": f"ipc_{suffix}"}
    process = subprocess.Popen(
        [sys.executable, os.path.abspath(__file__), "--peer", names["road"], names["state"], names["services"]],
        env=ros.env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        yield process, names
    finally:
        if process.poll() is None:
            process.send_signal(signal.SIGINT)
            try:
                process.wait(timeout=15)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait(timeout=5)


def _stop_and_collect(process: subprocess.Popen[str]) -> tuple[int, str]:
    process.send_signal(signal.SIGINT)
    try:
        output, _ = process.communicate(timeout=15)
    except subprocess.TimeoutExpired:
        process.kill()
        output, _ = process.communicate(timeout=5)
        return -9, output
    return process.returncode, output


def _design(p_front: float, d_rear: float) -> Any:
    from hp_msgs.msg import SuspensionParams

    design = SuspensionParams()
    design.front.charge_pressure_pa, design.front.gas_volume_m3, design.front.orifice_diameter_m = p_front, 2.85e-3, 3.0e-3
    design.rear.charge_pressure_pa, design.rear.gas_volume_m3, design.rear.orifice_diameter_m = 7.2e6, 2.31e-3, d_rear
    return design


@pytest.mark.ros
@pytest.mark.timeout(120)
def test_two_processes_exchange_topics_and_services(ros: Any, peer: Any) -> None:
    from hp_msgs.msg import RideState, RoadExcitation
    from hp_msgs.srv import GetSuspensionParams, SetSuspensionParams

    process, names = peer
    node = ros.node("ipc_test")
    received: list[RideState] = []
    road_pub = node.create_publisher(RoadExcitation, names["road"], _reliable_latched_qos(N_SAMPLES * 2))
    state_sub = node.create_subscription(
        RideState, names["state"], received.append, _reliable_latched_qos(N_SAMPLES * 2)
    )
    set_client = node.create_client(SetSuspensionParams, f"{names['services']}/set_suspension_params")
    get_client = node.create_client(GetSuspensionParams, f"{names['services']}/get_suspension_params")

    def peer_alive() -> bool:
        if process.poll() is not None:
            pytest.fail(f"peer exited early ({process.returncode}):\n{process.stdout.read()}")
        return True

    ros.spin_until(
        lambda: peer_alive() and road_pub.get_subscription_count() >= 1 and state_sub.get_publisher_count() >= 1,
        WAIT_S,
        "the peer's subscription and publisher to match ours",
    )
    ros.spin_until(lambda: peer_alive() and set_client.service_is_ready() and get_client.service_is_ready(),
                   WAIT_S, "the peer's services")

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
    ros.spin_until(lambda: peer_alive() and len(received) >= N_SAMPLES, WAIT_S, f"{N_SAMPLES} ride states")
    assert [s.sample_index for s in received] == list(range(N_SAMPLES))
    for sample, state in zip(sent, received):
        assert state.header == sample.header
        assert list(state.deflection_m) == [-x for x in sample.elevation_m]
        assert list(state.deflection_rate_m_s) == [-v for v in sample.elevation_rate_m_s]
        assert list(state.bump_stop_contact) == [abs(x) > 0.1 for x in sample.elevation_m]
    assert any(any(s.bump_stop_contact) for s in received) and not all(any(s.bump_stop_contact) for s in received)

    # --- services: a good request takes effect, a bad one is rejected and changes nothing
    good = _design(7.0e6, 3.69e-3)
    reply = ros.wait_future(set_client.call_async(SetSuspensionParams.Request(params=good)), WAIT_S, "set reply")
    assert reply.success and reply.reason == "" and reply.params == good
    got = ros.wait_future(get_client.call_async(GetSuspensionParams.Request()), WAIT_S, "get reply")
    assert got.success and got.params == good

    bad = _design(6.0e6, float("nan"))
    reply = ros.wait_future(set_client.call_async(SetSuspensionParams.Request(params=bad)), WAIT_S, "set reply")
    assert not reply.success
    assert "rear.orifice_diameter_m" in reply.reason and "nan" in reply.reason
    assert reply.params == good
    got = ros.wait_future(get_client.call_async(GetSuspensionParams.Request()), WAIT_S, "get reply")
    assert got.params == good

    # --- the peer was a separate process in our domain, with localhost discovery, and stops cleanly
    returncode, output = _stop_and_collect(process)
    assert f"domain_id={ros.domain_id} range=LOCALHOST" in output, output
    assert f"pid={os.getpid()} " not in output
    assert returncode == 0 and "peer stopped" in output, output


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description="peer process of test_ros_ipc.py")
    parser.add_argument("--peer", nargs=3, metavar=("ROAD_TOPIC", "STATE_TOPIC", "SERVICE_PREFIX"), required=True)
    args = parser.parse_args()
    sys.exit(run_peer(*args.peer))
