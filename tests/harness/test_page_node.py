"""The strut-health page node (:class:`hp_live.page_node.PageNode`) in the harness, on the test
clock, without a browser: what its snapshots hold (:attr:`PageNode.state`, the JSON the page
gets): the corners of the newest ride state of the topic, no monitor until one publishes on
``strut_health`` and then its message, the road's ISO 8608 class from the road profile; and
that it serves the page and its configuration over HTTP. The page in a browser is
tests/process/test_live_page.py.
"""

from __future__ import annotations

import json
import math
import urllib.request
from typing import Any

import pytest
from twin_harness import made_up_ride_state

pytestmark = pytest.mark.ros

CORNERS = ("FL", "FR", "RL", "RR")


def test_the_page_node_shows_the_ride_state_the_road_class_and_the_monitor_once_there_is_one(twin: Any) -> None:
    from hp_live.page_node import PageNode
    from hp_live.yamlmsg import message_to_dict
    from hp_msgs.msg import RideState, StrutHealth
    from hp_ros.nodes.road_node import RoadNode
    from hp_ros.qos import latched_qos, stream_qos

    page = twin.add(PageNode, namespace="/twin", http_port=0, ws_port=0)
    twin.add(RoadNode, namespace="/twin", duration_s=8.0, wait_for_nodes="strut_health_page")  # class C, 20 m/s
    node = twin.node("page_test")
    rides = node.create_publisher(RideState, "/twin/ride_state", stream_qos())
    sent: dict[int, Any] = {}

    def publish_ride_state() -> None:  # 50 Hz of the test clock
        stamp_ns = node.get_clock().now().nanoseconds
        sent[stamp_ns] = made_up_ride_state(len(sent), stamp_ns, (False, False, True, False))
        rides.publish(sent[stamp_ns])

    node.create_timer(0.02, publish_ride_state)
    # the page's own roughness estimate needs 100 m of road under the front-left wheel: 5 s at 20 m/s
    twin.until(lambda: page.state.snapshot()["road"] is not None, sim_s=8.0, what="the road's roughness", step_s=0.02)
    snap = page.state.snapshot()
    assert snap["road"]["road_class"] == "C" and 256e-6 / 2 < snap["road"]["roughness_m3"] < 256e-6 * 2, snap["road"]
    assert snap["monitor"] is None and snap["monitor_topic"] == "/twin/strut_health"  # the page says "no monitor"
    # a ride state of the topic, number for number: the newest at the page's last snapshot (every 0.1 s),
    # whatever the decimation of the plot samples
    shown = sent[snap["ride"]["stamp_ns"]]
    assert max(sent) - snap["ride"]["stamp_ns"] <= 100_000_000 and snap["ride"]["sample_index"] == shown.sample_index
    assert snap["ride"]["body_accel_cg_m_s2"] == shown.body_accel_cg_m_s2
    for i, corner in enumerate(snap["corners"]):
        assert corner["corner"] == CORNERS[i]
        assert (corner["deflection_m"], corner["gas_pressure_pa"], corner["strut_force_n"],
                corner["wheel_dynamic_load_n"], corner["bump_stop_contact"]) == (
            shown.deflection_m[i], shown.gas_pressure_pa[i], shown.strut_force_n[i], shown.wheel_dynamic_load_n[i],
            shown.bump_stop_contact[i])
    accel = [s.body_accel_cg_m_s2 for t, s in sent.items() if t > max(sent) - 1e9 and s.sample_index % 10 == 0]
    rms = math.sqrt(sum(a * a for a in accel) / len(accel))
    assert abs(snap["ride"]["rms_body_accel_cg_m_s2"] - rms) <= 0.1 * rms  # over the last second (every 10th sample)

    # a monitor appears: found within its 1 s period, its message shown as it is
    health = StrutHealth(verdict=["OK", "OK", "ERROR: low gas charge (-40 %)", "OK"], level=[0, 0, 2, 0],
                         charge_pv_j=[22.5e3, 22.4e3, 13.5e3, 22.5e3], road_class="C", fresh=True)
    node.create_publisher(StrutHealth, "/twin/strut_health", latched_qos()).publish(health)
    twin.until(lambda: page.state.snapshot()["monitor"] is not None, sim_s=1.5, what="the page to find the monitor")
    assert page.state.snapshot()["monitor"] == message_to_dict(health, None)

    # the page and its configuration (the port of its data) over HTTP
    with urllib.request.urlopen(page.url, timeout=10) as r:
        assert "<title>hp-twin: strut health</title>" in r.read().decode()
    with urllib.request.urlopen(page.url + "config.json", timeout=10) as r:
        ws_port = json.loads(r.read())["ws_port"]
    assert page.url.startswith("http://127.0.0.1:") and ws_port > 0
