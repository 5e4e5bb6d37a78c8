"""The strut-monitor node in one process on the test clock, with this test as the truck:

* telemetry faults: a topic silent for 10 s, publishers restarting, a burst at 10x the rate,
  the stack's clock jumping forward and back; the node keeps running, says what happened, and
  the estimates come back as soon as the data allow (times in sim seconds);
* a topic whose publisher the graph lists but which delivers nothing is reported with the
  graph's counts and subscribed anew;
* a replayed log (its messages published in log-time order, the test clock following the
  log's time, as ``hp-play --clock`` drives a monitor on sim time) gives the estimates
  ``hp-identify`` gives on that log, within their uncertainty;
* a telemetry map's relative topics resolve in the monitor's namespace.

(The leak on a virtual truck's live telemetry: tests/harness/test_monitor_live.py.)"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytestmark = pytest.mark.ros

CORNERS = ("fl", "fr", "rl", "rr")
NOMINAL_PV_J = 5.0e6 * 4.5e-3  # the paper design's p_a V_a (every corner)


def _stamp_s(stamp: Any) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


class Watch:
    """StrutHealth of some namespaces, every /diagnostics status with its stamp, every log line."""

    def __init__(self, twin: Any, namespaces: list[str]) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rcl_interfaces.msg import Log

        from hp_msgs.msg import StrutHealth
        from hp_ros.qos import latched_qos

        self.twin = twin
        self.health = {ns: twin.collect(StrutHealth, f"{ns}/strut_health", latched_qos(10)) for ns in namespaces}
        self.status: list[tuple[float, Any]] = []
        twin.node("monitor_watch").create_subscription(
            DiagnosticArray, "/diagnostics", lambda m: self.status.extend((_stamp_s(m.header.stamp), s) for s in m.status),
            100)
        self.logs = twin.collect(Log, "/rosout", latched_qos(1000))

    def statuses(self, name: str) -> list[tuple[float, Any]]:
        return [(t, s) for t, s in self.status if s.name == name]

    def said(self, text: str) -> list[str]:
        return [m.msg for m in self.logs if text in m.msg]


class FakeTruck:
    """This test as a truck's telemetry stack: samples of a TruckStream (1 kHz) published at
    100 Hz (every 10th) or 1 kHz in a burst, stamped by the test clock from the drive's start
    (plus ``clock_offset_ns``: the stack's own clock), with faults switched on by drive time."""

    def __init__(self, twin: Any, duration_s: float) -> None:
        from hp_sim.config import RunConfig, TwinConfig
        from hp_sim.virtual_truck import TruckStream

        cfg = TwinConfig.default()
        cfg = dataclasses.replace(cfg, run=RunConfig(step_s=1e-3, duration_s=duration_s, warmup_s=0.0))
        stream = TruckStream(cfg, rate_hz=1000, seed=7)
        self.index, self.rows = stream.advance_to(stream.samples)
        self.node = twin.node("fake_truck")
        self.publishers: dict[str, Any] = {}
        self.make_publishers()
        self.next = 0
        self.origin_ns = 0
        self.clock_offset_ns = 0
        self.silent: set[str] = set()
        self.burst = False

    def make_publishers(self) -> None:
        from sensor_msgs.msg import FluidPressure, Imu, JointState

        from hp_ros.qos import stream_qos

        for pub in self.publishers.values():
            self.node.destroy_publisher(pub)
        self.publishers = {c: self.node.create_publisher(FluidPressure, f"/truck/suspension/{c}/pressure", stream_qos())
                           for c in CORNERS}
        self.publishers["joints"] = self.node.create_publisher(JointState, "/truck/suspension/joint_states", stream_qos())
        self.publishers["imu"] = self.node.create_publisher(Imu, "/truck/imu", stream_qos())

    def publish_until(self, drive_s: float) -> None:
        from sensor_msgs.msg import FluidPressure, Imu, JointState

        end = min(int(round(drive_s * 1000)), self.rows.shape[0])
        while self.next < end:
            k = self.next
            self.next += 1
            if k % 10 and not self.burst:
                continue
            row = self.rows[k]
            ns = self.origin_ns + int(self.index[k]) * 1_000_000 + self.clock_offset_ns
            sec, nsec = divmod(ns, 1_000_000_000)
            for i, c in enumerate(CORNERS):
                if c in self.silent:
                    continue
                msg = FluidPressure(fluid_pressure=float(row[i]))
                msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nsec
                self.publishers[c].publish(msg)
            js = JointState(name=[f"strut_{c}" for c in CORNERS], position=[float(v) for v in row[4:8]])
            js.header.stamp.sec, js.header.stamp.nanosec = sec, nsec
            self.publishers["joints"].publish(js)
            imu = Imu()
            imu.header.stamp.sec, imu.header.stamp.nanosec = sec, nsec
            imu.linear_acceleration.z = float(row[8])
            self.publishers["imu"].publish(imu)


@pytest.mark.slow(seconds=13)
def test_the_monitor_survives_silence_restarts_bursts_and_clock_jumps(twin: Any) -> None:
    from hp_ros.nodes.strut_monitor_node import StrutMonitorNode

    watch = Watch(twin, [""])
    truck = FakeTruck(twin, 100.0)
    twin.add(StrutMonitorNode)
    twin.settle_until(lambda: truck.publishers["joints"].get_subscription_count() > 0, "the monitor subscribed")
    start = twin.now_s
    truck.origin_ns = int(round(start * 1e9))
    marks: dict[str, float] = {}

    def drive(until_s: float) -> None:  # drive time [s]
        while twin.now_s - start < until_s - 1e-9:
            twin.step(0.1)
            truck.publish_until(twin.now_s - start)

    drive(15.0)
    truck.silent = {"rl"}  # RL's pressure topic stops for 10 s
    marks["silent"] = twin.now_s
    drive(25.0)
    truck.silent = set()
    marks["resumed"] = twin.now_s
    drive(35.0)
    truck.make_publishers()  # the stack restarts its publishers (new writers, same topics)
    marks["restarted"] = twin.now_s
    drive(45.0)
    truck.burst = True  # 10x the rate for 5 s
    marks["burst"] = twin.now_s
    drive(50.0)
    truck.burst = False
    drive(60.0)
    truck.clock_offset_ns = 3600 * 10**9  # the stack's clock jumps an hour ahead
    marks["forward"] = twin.now_s
    drive(75.0)
    truck.clock_offset_ns = 0  # and back
    marks["back"] = twin.now_s
    drive(92.0)
    marks["end"] = twin.now_s
    twin.stop()
    h = watch.health[""]
    fresh = [(_stamp_s(m.header.stamp), m) for m in h if m.fresh]

    def fresh_between(a: float, b: float) -> list[Any]:
        return [m for t, m in fresh if a <= t < b]

    # silence: no fresh estimate presented while RL's pressure is silent, its age grows, the topic is named
    silent = [m for m in h if marks["silent"] + 3.0 <= _stamp_s(m.header.stamp) < marks["resumed"]]
    assert silent and not any(m.fresh for m in silent)
    assert all("/truck/suspension/rl/pressure" in m.reason for m in silent)
    ages = [m.data_age_s for m in silent]
    assert ages == sorted(ages) and ages[-1] > 5.0
    telemetry = [s for t, s in watch.statuses("hp_twin/truck/telemetry/signals") if marks["silent"] + 3 <= t < marks["resumed"]]
    assert telemetry and all(s.level[0] == 1 and "/truck/suspension/rl/pressure" in s.message for s in telemetry)
    assert any(kv.key == "/truck/suspension/rl/pressure age_s" for kv in telemetry[-1].values)
    # and back as soon as a window of data exists again (5 s), and after each later fault
    for mark, allowed_s in (("resumed", 5.0 + 3.0), ("restarted", 3.0), ("burst", 3.0), ("forward", 5.0 + 3.0),
                            ("back", 5.0 + 3.0)):
        after = [t for t, _ in fresh if t > marks[mark]]  # (an update at the mark's step ran on what came before)
        print(f"fresh again {after[0] - marks[mark]:.1f} s (sim time) after {mark}")
        assert after and after[0] - marks[mark] <= allowed_s, (mark, after[:3])
    # estimates for every second the data support: between the faults' recovery times
    supported = [("start", 6.0, "silent"), ("resumed", 8.0, "restarted"), ("restarted", 2.0, "forward"),
                 ("forward", 8.0, "back"), ("back", 8.0, "end")]
    for a, skip, b in supported:
        t0 = (marks[a] if a != "start" else start) + skip
        n = len(fresh_between(t0, marks[b]))
        assert n >= 0.85 * (marks[b] - t0) - 1, (a, b, n, marks[b] - t0)
    for _, m in fresh:
        assert list(m.level) == [0, 0, 0, 0], m.verdict
        assert np.all(np.abs(np.array(m.charge_pv_j) / NOMINAL_PV_J - 1.0) < 0.02)
    final = [s for _, s in watch.statuses("hp_twin/truck/telemetry/signals")][-1]
    events = {kv.key: kv.value for kv in final.values}
    assert any("clock jumped back" in k for k in events), events
    assert not watch.said("strut monitor update failed")


def test_a_silent_topic_with_a_publisher_is_reported_with_the_graph_and_subscribed_anew(twin: Any) -> None:
    """A publisher the monitor's subscription can never match (best effort, against the
    monitor's reliable subscription) stands in for a DDS match that delivers nothing: the
    telemetry status shows the graph's publisher and no match, and the monitor subscribes anew
    every resubscribe_after_s; a topic without any publisher is only reported silent."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import FluidPressure

    from hp_ros.nodes.strut_monitor_node import StrutMonitorNode

    watch = Watch(twin, ["/deaf"])
    node = twin.node("deaf_truck")
    fl, rl = "/deaf/truck/suspension/fl/pressure", "/deaf/truck/suspension/rl/pressure"
    pub = node.create_publisher(FluidPressure, fl, QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
    key = f"{fl}: subscribed anew (silent with a publisher)"

    def latest() -> dict[str, str]:
        found = watch.statuses("hp_twin/deaf/telemetry/signals")
        return {kv.key: kv.value for kv in found[-1][1].values} if found else {}

    twin.add(StrutMonitorNode, namespace="/deaf", resubscribe_after_s=3.0)
    twin.settle_until(lambda: node.count_subscribers(fl) > 0, "the monitor's subscriptions")

    def publish_and_check() -> bool:
        pub.publish(FluidPressure(fluid_pressure=3.0e6))
        return int(latest().get(key, "0")) >= 2

    waited = twin.until(publish_and_check, sim_s=30.0, what="two new subscriptions to the silent fl topic", step_s=0.1)
    values = latest()
    assert values[f"{fl} publishers"] == "1" and values[f"{fl} matched"] == "0", values
    assert values[f"{rl} publishers"] == "0" and f"{rl}: subscribed anew (silent with a publisher)" not in values, values
    # first after resubscribe_after_s of silence from the start, then every resubscribe_after_s
    assert 2 * 3.0 <= waited <= 3 * 3.0 + 2.0, waited
    twin.settle_until(lambda: len(watch.said("subscribing anew")) >= int(values[key]), "the log lines")
    assert watch.said(f"{fl}: nothing for")
    assert len(watch.said("subscribing anew")) == int(values[key])


@pytest.mark.slow(seconds=6)
def test_a_replayed_log_gives_the_estimates_of_hp_identify(ros_env: dict[str, str], ros_domain_id: int,
                                                            tmp_path: Path) -> None:
    """A 20 s log (FR 20 % low) replayed to a monitor on sim time (window longer than the log):
    its last fresh estimate equals hp-identify's on the log within their uncertainty."""
    from twin_harness import twin_harness

    from hp_bag.messages import message_class
    from hp_bag.reader import BagReader
    from hp_ident.cli import identify_main
    from hp_ident.synth import SensorModel, VirtualTruck, truck_config, write_mcap
    from hp_ros.nodes.strut_monitor_node import StrutMonitorNode
    from hp_ros.qos import stream_qos
    from hp_sim.config import TwinConfig

    cfg = truck_config(TwinConfig.default(), duration_s=20.0, charge_loss={"fr": 0.2})
    log = VirtualTruck(cfg, SensorModel(seed=3)).log()
    bag = write_mcap(log, tmp_path / "truck.mcap")
    out = tmp_path / "identified"
    assert identify_main([str(bag), "--out", str(out), "--no-figures"]) == 0
    result = json.loads((out / "identification.json").read_text())

    with BagReader(bag) as reader, twin_harness(ros_domain_id, start_s=reader.start_ns * 1e-9) as twin:
        watch = Watch(twin, [""])
        twin.add(StrutMonitorNode, window_s=30.0, stale_after_s=30.0)
        player = twin.node("player")
        pubs = {t: player.create_publisher(message_class(i.type_name), t, stream_qos()) for t, i in reader.topics.items()}
        twin.settle_until(lambda: all(p.get_subscription_count() >= 1 for p in pubs.values()), "the monitor subscribed")
        for msg in reader.messages():  # the clock follows the log, in steps of 50 ms
            while msg.log_time_ns * 1e-9 > twin.now_s:
                twin.step(0.05)
            pubs[msg.topic].publish(msg.data)
        twin.until(lambda: any(m.fresh and m.window_end_s - m.window_start_s > 15.0 for m in watch.health[""]),
                   sim_s=5.0, what="an estimate over most of the log", step_s=0.05)
        twin.stop()
    last = [m for m in watch.health[""] if m.fresh][-1]
    assert last.window_end_s - last.window_start_s > 15.0
    for i, c in enumerate(CORNERS):
        ref = result["corners"][c]
        for key, std_key, field in (("charge_pv_strut_level_j", "charge_pv_std_j", "charge_pv_j"),
                                    ("static_pressure_pa", "static_pressure_std_pa", "static_pressure_pa"),
                                    ("orifice_diameter_body_level_m", "orifice_diameter_std_m", "orifice_diameter_m")):
            mine, mine_std = getattr(last, field)[i], getattr(last, std_key)[i]
            theirs, theirs_std = ref[key]["value"], ref[key]["std"]
            assert abs(mine - theirs) <= 2.0 * math.hypot(mine_std, theirs_std), (c, field, mine, theirs)
    assert list(last.level) == [0, 1, 0, 0], list(last.verdict)


STACK = """signals:
  - {signal: pressure, corner: fl, topic: hyd/fl, type: sensor_msgs/msg/FluidPressure, field: fluid_pressure}
  - {signal: accel_z, topic: /ins/imu, type: sensor_msgs/msg/Imu, field: linear_acceleration.z}
"""


def test_a_maps_relative_topics_resolve_in_the_monitors_namespace(twin: Any, tmp_path: Path) -> None:
    """In a namespace with a telemetry map, the map's relative topics and the signals the map
    leaves out (the convention's, relative) are watched in the monitor's namespace, the map's
    absolute topics as they are; nothing at ``/truck/...`` outside the namespace."""
    from hp_ros.nodes.strut_monitor_node import StrutMonitorNode

    stack = tmp_path / "stack.yaml"
    stack.write_text(STACK)
    expected = {"/truck_07/hyd/fl", "/truck_07/truck/suspension/fr/pressure", "/truck_07/truck/suspension/rl/pressure",
                "/truck_07/truck/suspension/rr/pressure", "/truck_07/truck/suspension/joint_states", "/ins/imu",
                *(f"/truck_07/truck/suspension/{c}/temperature" for c in ("fl", "fr", "rl", "rr"))}  # (optional)
    watch = Watch(twin, [])
    probe = twin.node("names_probe")
    twin.add(StrutMonitorNode, namespace="/truck_07", telemetry_map=str(stack))

    def subscribed() -> set[str]:
        return {t for t, _ in probe.get_subscriber_names_and_types_by_node("strut_monitor", "/truck_07")}

    twin.settle_until(lambda: expected <= subscribed(), f"the monitor's subscriptions {sorted(expected)}")
    assert not any(t.startswith("/truck/") for t in subscribed()), sorted(subscribed())
    twin.settle_until(lambda: watch.said("strut monitor on"), "the monitor's first log line")
    assert watch.said("strut monitor on 10 telemetry topics")
