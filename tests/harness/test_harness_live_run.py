"""First harness test: a road stream drives the simulator on the test clock."""

from __future__ import annotations

import time
from typing import Any

import pytest

pytestmark = pytest.mark.ros


def test_a_road_stream_drives_the_simulator_on_the_test_clock(twin: Any) -> None:
    from hp_msgs.msg import RideState, RunMetrics
    from hp_ros.nodes.road_node import RoadNode
    from hp_ros.nodes.simulator_node import SimulatorNode
    from hp_ros.qos import latched_qos, stream_qos

    t0 = time.monotonic()
    twin.add(SimulatorNode, namespace="/twin", duration_s=4.0, warmup_s=1.0)
    twin.add(RoadNode, namespace="/twin", duration_s=4.0, wait_for_nodes="simulator")
    states = twin.collect(RideState, "/twin/ride_state", stream_qos())
    metrics = twin.collect(RunMetrics, "/twin/run_metrics", latched_qos())
    waited = twin.until(lambda: metrics, sim_s=30.0, what="the stream's metrics", step_s=0.02)
    print(f"\nsim {waited:.2f} s in {time.monotonic() - t0:.2f} s wall; {len(states)} ride states")
    assert len(states) >= 4000
