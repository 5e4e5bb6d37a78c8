"""The Foxglove WebSocket bridge node (:class:`hp_live.bridge_node.BridgeNode`) in the harness,
beside the twin's nodes, on the test clock: which topics it advertises (found at run time,
``allow_topics`` / ``deny_topics``), that it reads a topic only while a client watches it,
that a newcomer to a latched topic gets its history, that a topic that goes is unadvertised,
and the refusal of bad parameters. The clients here are the bridge's own record of them
(:class:`hp_live.bridge.Demand`, what the SDK's server listener fills), so no socket is
needed; the real Foxglove client over the socket is tests/process/test_live_bridge.py.
"""

from __future__ import annotations

from typing import Any

import pytest

pytestmark = pytest.mark.ros

#: The twin's topics the bridge advertises (the episode ones carry data only during an episode).
TWIN_TOPICS = ("/twin/ride_state", "/twin/imu", "/twin/road", "/twin/run_metrics", "/diagnostics", "/twin/heartbeat",
               "/twin/episode/ride_state", "/twin/episode/road")


def readers(node: Any, topic: str) -> set[str]:
    """The names of the nodes subscribed to ``topic``."""
    return {i.node_name for i in node.get_subscriptions_info_by_topic(topic)}


def test_the_bridge_advertises_the_twins_topics_and_reads_one_only_while_a_client_watches(twin: Any) -> None:
    from hp_live.bridge_node import BridgeNode
    from hp_msgs.msg import RideState
    from hp_ros.nodes.road_node import RoadNode
    from hp_ros.nodes.simulator_node import SimulatorNode
    from hp_ros.qos import stream_qos

    bridge = twin.add(BridgeNode, port=0, discovery_period_s=0.2)  # first: every twin topic is found at run time
    twin.add(SimulatorNode, namespace="/twin", duration_s=1.0, warmup_s=0.2)
    twin.add(RoadNode, namespace="/twin", duration_s=1.0, loop=True, wait_for_nodes="simulator")
    test = twin.node("bridge_test")
    states = twin.collect(RideState, "/twin/ride_state", stream_qos())
    twin.until(lambda: set(TWIN_TOPICS) <= set(bridge.channels) and len(states) > 100, sim_s=5.0,
               what="the twin's topics advertised and the stream under way")
    assert not {"/rosout", "/parameter_events"} & set(bridge.channels)  # left out by default
    assert bridge.url.startswith("ws://127.0.0.1:") and not bridge.url.endswith(":0")
    assert "foxglove_bridge" not in readers(test, "/twin/ride_state") and bridge.forwarded["/twin/ride_state"] == 0

    bridge.demand.subscribe(1, bridge.channels["/twin/ride_state"])  # a client subscribes to the channel
    twin.until(lambda: "foxglove_bridge" in readers(test, "/twin/ride_state"), sim_s=0.2,
               what="the bridge to read /twin/ride_state")
    before = len(states)
    twin.run_for(0.5, step_s=0.02)
    forwarded = bridge.forwarded["/twin/ride_state"]
    assert forwarded >= len(states) - before >= 400  # what the stream sent meanwhile, and what was queued
    assert {t for t, n in bridge.forwarded.items() if n} == {"/twin/ride_state"}  # only the channel watched
    bridge.demand.unsubscribe(1, bridge.channels["/twin/ride_state"])
    twin.until(lambda: "foxglove_bridge" not in readers(test, "/twin/ride_state"), sim_s=0.2,
               what="the bridge to stop reading /twin/ride_state")
    stopped_at = bridge.forwarded["/twin/ride_state"]
    twin.run_for(0.2, step_s=0.02)
    assert bridge.forwarded["/twin/ride_state"] == stopped_at


def test_a_client_that_comes_later_still_gets_the_latched_messages(twin: Any) -> None:
    """The heartbeat is published once, latched. A second client subscribing while the bridge
    already reads the topic for a first one gets it too: the bridge subscribes anew, so the
    publisher sends its history again (the first client sees it a second time). A client that
    leaves does not make it read the history again."""
    from hp_live.bridge_node import BridgeNode
    from hp_ros.nodes.simulator_node import SimulatorNode

    bridge = twin.add(BridgeNode, port=0, discovery_period_s=0.2)
    twin.add(SimulatorNode, namespace="/twin", duration_s=1.0, warmup_s=0.2)
    twin.until(lambda: "/twin/heartbeat" in bridge.channels, sim_s=2.0, what="the heartbeat advertised")
    channel = bridge.channels["/twin/heartbeat"]
    bridge.demand.subscribe(1, channel)
    # the bridge subscribes on its next discovery tick; the match and the history sent take the
    # middleware's (wall) time meanwhile: a bound in sim time that is generous (only a hang fails it)
    twin.until(lambda: bridge.forwarded["/twin/heartbeat"] == 1, sim_s=30.0, what="the heartbeat for the first client",
               step_s=0.05)
    bridge.demand.subscribe(2, channel)
    twin.until(lambda: bridge.forwarded["/twin/heartbeat"] == 2, sim_s=30.0, what="the heartbeat again for the second",
               step_s=0.05)
    bridge.demand.unsubscribe(1, channel)
    twin.run_for(0.5, step_s=0.05)
    assert bridge.forwarded["/twin/heartbeat"] == 2


def test_a_topic_that_appears_later_is_advertised_and_one_that_goes_is_unadvertised(twin: Any) -> None:
    from std_msgs.msg import String

    from hp_live.bridge_node import BridgeNode

    bridge = twin.add(BridgeNode, port=0, discovery_period_s=0.2)
    node = twin.node("late_publisher")
    twin.run_for(0.5, step_s=0.05)
    assert "/late/news" not in bridge.channels
    pub = node.create_publisher(String, "/late/news", 10)
    twin.until(lambda: "/late/news" in bridge.channels, sim_s=0.5, what="the late topic advertised")
    bridge.demand.subscribe(7, bridge.channels["/late/news"])
    twin.until(lambda: pub.get_subscription_count() >= 1, sim_s=0.2, what="the bridge to read the late topic")
    for k in range(20):
        pub.publish(String(data=f"news {k}"))
        twin.step(0.01)
    assert bridge.forwarded["/late/news"] == 20
    node.destroy_publisher(pub)
    twin.until(lambda: "/late/news" not in bridge.channels, sim_s=0.5, what="the late topic unadvertised")
    assert not bridge.demand.wanted(7)  # (the channel's client record went with it)


def test_allow_and_deny_lists_choose_the_channels(twin: Any) -> None:
    from hp_live.bridge_node import BridgeNode
    from hp_ros.nodes.simulator_node import SimulatorNode

    twin.add(SimulatorNode, namespace="/twin", duration_s=1.0, warmup_s=0.2)
    bridge = twin.add(BridgeNode, port=0, discovery_period_s=0.2, allow_topics="^/twin/|^/clock$",
                      deny_topics="imu$|^/twin/episode/")
    twin.run_for(0.5, step_s=0.05)
    # (an allow list that matches a hidden topic, the action's status here, forwards it too)
    assert set(bridge.channels) == {"/twin/ride_state", "/twin/run_metrics", "/twin/heartbeat", "/clock",
                                    "/twin/run_episode/_action/status"}


def test_bad_parameters_are_refused_at_start(twin: Any) -> None:
    from hp_live.bridge_node import BridgeNode

    with pytest.raises(ValueError, match=r"deny_topics = '\(imu': not a regular expression"):
        twin.add(BridgeNode, name="bad_bridge", port=0, deny_topics="(imu")
    first = twin.add(BridgeNode, port=0)
    busy = first.url.rsplit(":", 1)[1]
    with pytest.raises(ValueError, match=rf"port = {busy}.*cannot listen"):
        twin.add(BridgeNode, name="second_bridge", port=int(busy))
