"""The strut-monitor node on live telemetry (issue 14, part 2), as separate processes:

* two virtual trucks, each in its namespace with its monitor: /truck_01's RL strut leaks 35 %
  of its charge in 60 s from t = 30 s, /truck_02 drives 5 minutes healthy. RL is flagged WARN
  then ERROR, first within 20 s of the charge crossing -15 % (the truth: the virtual truck's
  own /diagnostics), nothing else is ever flagged, the estimates hold the truth within their
  uncertainty, the road class is right;
* telemetry faults, with this test as the truck: a topic silent for 10 s, publishers
  restarting, a burst at 10x the rate, the clock jumping forward and back; the node keeps
  running, says what happened, and the estimates come back as soon as the data allow;
* replay with sim time: a log through ``hp-play --clock`` gives the estimates ``hp-identify``
  gives on that log, within their uncertainty."""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from nodes_support import WAIT_S, Processes

pytestmark = [pytest.mark.ros, pytest.mark.timeout(900)]

CORNERS = ("fl", "fr", "rl", "rr")
NOMINAL_PV_J = 5.0e6 * 4.5e-3  # the paper design's p_a V_a (every corner)
LEAK_RATE = 0.35 / 60.0


def _stamp_s(stamp: Any) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


class Watch:
    """StrutHealth of some namespaces and every /diagnostics status, with their stamps."""

    def __init__(self, ros: Any, namespaces: list[str]) -> None:
        from diagnostic_msgs.msg import DiagnosticArray

        from hp_msgs.msg import StrutHealth
        from hp_ros.qos import latched_qos

        self.health: dict[str, list[Any]] = {ns: [] for ns in namespaces}
        self.status: list[tuple[float, Any]] = []
        node = ros.node("monitor_watch")
        for ns in namespaces:
            node.create_subscription(StrutHealth, f"{ns}/strut_health", self.health[ns].append, latched_qos(10))
        node.create_subscription(DiagnosticArray, "/diagnostics",
                                 lambda m: self.status.extend((_stamp_s(m.header.stamp), s) for s in m.status), 100)

    def statuses(self, name: str) -> list[tuple[float, Any]]:
        return [(t, s) for t, s in self.status if s.name == name]


def test_a_leak_is_flagged_on_its_corner_and_a_healthy_truck_never(ros: Any, ros_env: dict[str, str]) -> None:
    procs = Processes(ros_env)
    watch = Watch(ros, ["/truck_01", "/truck_02"])
    common = ["-p", "rate_hz:=250.0", "-p", "road_class:=D", "-p", "speed_m_s:=10.0"]
    try:
        for ns in ("/truck_01", "/truck_02"):
            procs.start("hp_ros", "strut_monitor", "-r", f"__ns:={ns}", "-p", "speed_m_s:=10.0",
                        "-p", "stroke_noise_m:=0.0001")
        time.sleep(3.0)  # the monitors are up before the trucks drive
        leaky = procs.start("hp_ros", "virtual_truck", "-r", "__ns:=/truck_01", *common, "-p", "duration_s:=110.0",
                            "-p", "fault_corner:=rl", "-p", "fault_start_s:=30.0", "-p", f"fault_rate_per_s:={LEAK_RATE}",
                            "-p", "fault_floor:=0.65", "-p", "noise_seed:=1")
        healthy = procs.start("hp_ros", "virtual_truck", "-r", "__ns:=/truck_02", *common, "-p", "duration_s:=300.0",
                              "-p", "road_seed:=5", "-p", "noise_seed:=2")
        ros.spin_until(lambda: all(p.check_alive() for p in procs.started) and "road ended" in healthy.output,
                       420.0, "the healthy truck's 5 minutes")
        assert "road ended" in leaky.output
    finally:
        procs.close()
    for p in procs.started:
        assert p.process.returncode == 0, p.output

    # the truth: the leaky truck's charge in effect, from its own /diagnostics
    truth = [(t, float(dict((kv.key, kv.value) for kv in s.values)["rl.charge_pressure_pa"]))
             for t, s in watch.statuses("/truck_01/virtual_truck: truck")]
    assert truth, "the virtual truck reports its charge"
    crossing = next(t for t, p in truth if p < 0.85 * 5.0e6)
    crossing_error = next(t for t, p in truth if p < 0.70 * 5.0e6)

    h1 = [m for m in watch.health["/truck_01"] if m.fresh]
    h2 = [m for m in watch.health["/truck_02"] if m.fresh]
    assert len(h2) >= 280, f"{len(h2)} fresh estimates of the healthy truck in 5 minutes"
    assert all(list(m.level) == [0, 0, 0, 0] and list(m.verdict) == ["OK"] * 4 for m in h2), "healthy truck flagged"
    for i in (0, 1, 3):
        assert all(m.level[i] == 0 for m in h1), f"{CORNERS[i]} of the leaky truck flagged"
    rl = [(_stamp_s(m.header.stamp), int(m.level[2]), m.verdict[2]) for m in h1]
    first_warn = next(t for t, lv, _ in rl if lv >= 1)
    first_error = next(t for t, lv, _ in rl if lv == 2)
    print(f"\nRL flagged WARN {first_warn - crossing:+.1f} s after its charge crossed -15 %, "
          f"ERROR {first_error - crossing_error:+.1f} s after -30 %")
    assert crossing < first_warn <= crossing + 20.0
    assert first_warn < first_error <= crossing_error + 20.0
    levels = [lv for _, lv, _ in rl]
    assert all(b >= a for a, b in zip(levels, levels[1:])), f"RL's level went down while it leaked: {levels}"
    assert rl[-1][2].startswith("ERROR: low gas charge"), rl[-1]
    # /diagnostics says the same, per strut
    diag = [s.level[0] for _, s in watch.statuses("/truck_01/strut_monitor: strut rl")]
    assert 1 in diag and 2 in diag and diag.index(1) < diag.index(2)
    for c in ("fl", "fr", "rr"):
        assert {s.level[0] for _, s in watch.statuses(f"/truck_01/strut_monitor: strut {c}")} <= {0, 3}

    # within the stated uncertainty: healthy corners against nominal, RL after its leak stopped
    def share_inside(rows: list[Any], i: int, truth_pv: float) -> float:
        z = np.array([(m.charge_pv_j[i] - truth_pv) / m.charge_pv_std_j[i] for m in rows])
        assert np.max(np.abs(z)) < 4.5, (CORNERS[i], z.round(2))
        return float(np.mean(np.abs(z) < 1.96))

    for i in range(4):
        assert share_inside(h2[10:], i, NOMINAL_PV_J) >= 0.75
    leak_start = crossing - 0.15 / LEAK_RATE
    late = [m for m in h1 if m.window_start_s >= leak_start + 60.0 + 2.0]  # windows after the leak stopped
    assert len(late) >= 5
    assert share_inside(late, 2, 0.65 * NOMINAL_PV_J) >= 0.6
    m_s = np.array([m.sprung_mass_kg for m in h2])
    assert np.abs(m_s / 51200.0 - 1.0).max() < 2e-3
    # the road: class D (G_q 1024e-6 m^3) within a factor of 1.5
    road = [m for m in watch.health["/truck_02"] if m.road_class]
    assert road, "no road estimate"
    g = np.array([m.roughness_m3 for m in road[3:]])
    assert road[-1].road_class == "D" and np.all((g > 1024e-6 / 1.5) & (g < 1024e-6 * 1.5)), g


class FakeTruck:
    """This test as a truck's telemetry stack: samples of a TruckStream (1 kHz) published at
    100 Hz (every 10th) or 1 kHz in a burst, with faults switched on by drive time."""

    def __init__(self, ros: Any, duration_s: float) -> None:
        from hp_sim.config import RunConfig, TwinConfig
        from hp_sim.virtual_truck import TruckStream

        cfg = TwinConfig.default()
        cfg = dataclasses.replace(cfg, run=RunConfig(step_s=1e-3, duration_s=duration_s, warmup_s=0.0))
        stream = TruckStream(cfg, rate_hz=1000, seed=7)
        self.index, self.rows = stream.advance_to(stream.samples)
        self.node = ros.node("fake_truck")
        self.publishers: dict[str, Any] = {}
        self.make_publishers()
        self.next = 0
        self.origin_ns = time.time_ns()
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

        end = min(int(drive_s * 1000), self.rows.shape[0])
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


def test_the_monitor_survives_silence_restarts_bursts_and_clock_jumps(ros: Any, ros_env: dict[str, str]) -> None:
    procs = Processes(ros_env)
    watch = Watch(ros, [""])
    truck = FakeTruck(ros, 100.0)
    try:
        monitor = procs.start("hp_ros", "strut_monitor")
        ros.spin_until(lambda: monitor.check_alive() and truck.publishers["joints"].get_subscription_count() > 0,
                       WAIT_S, "the monitor subscribed")
        start = time.monotonic()
        truck.origin_ns = time.time_ns()
        marks: dict[str, float] = {}

        def drive(until_s: float) -> None:
            while (now := time.monotonic() - start) < until_s:
                truck.publish_until(now)
                ros.executor.spin_once(timeout_sec=0.005)
                monitor.check_alive()

        drive(15.0)
        truck.silent = {"rl"}  # RL's pressure topic stops for 10 s
        marks["silent"] = time.time()
        drive(25.0)
        truck.silent = set()
        marks["resumed"] = time.time()
        drive(35.0)
        truck.make_publishers()  # the stack restarts its publishers (new writers, same topics)
        marks["restarted"] = time.time()
        drive(45.0)
        truck.burst = True  # 10x the rate for 5 s
        marks["burst"] = time.time()
        drive(50.0)
        truck.burst = False
        drive(60.0)
        truck.clock_offset_ns = 3600 * 10**9  # the stack's clock jumps an hour ahead
        marks["forward"] = time.time()
        drive(75.0)
        truck.clock_offset_ns = 0  # and back
        marks["back"] = time.time()
        drive(92.0)
        marks["end"] = time.time()
    finally:
        code = procs.started[0].stop() if procs.started else 0
        procs.close()
    assert code == 0, procs.started[0].output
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
    telemetry = [s for t, s in watch.statuses("/strut_monitor: telemetry") if marks["silent"] + 3 <= t < marks["resumed"]]
    assert telemetry and all(s.level[0] == 1 and "/truck/suspension/rl/pressure" in s.message for s in telemetry)
    assert any(kv.key == "/truck/suspension/rl/pressure age_s" for kv in telemetry[-1].values)
    # and back as soon as a window of data exists again (5 s), and after each later fault
    for mark, allowed_s in (("resumed", 5.0 + 3.0), ("restarted", 3.0), ("burst", 3.0), ("forward", 5.0 + 3.0),
                            ("back", 5.0 + 3.0)):
        after = [t for t, _ in fresh if t >= marks[mark]]
        assert after and after[0] - marks[mark] <= allowed_s, (mark, after[:3])
    # estimates for every second the data support: between the faults' recovery times
    supported = [("start", 6.0, "silent"), ("resumed", 8.0, "restarted"), ("restarted", 2.0, "forward"),
                 ("forward", 8.0, "back"), ("back", 8.0, "end")]
    for a, skip, b in supported:
        t0 = (marks[a] if a != "start" else marks["silent"] - 15.0) + skip
        n = len(fresh_between(t0, marks[b]))
        assert n >= 0.85 * (marks[b] - t0) - 1, (a, b, n, marks[b] - t0)
    for _, m in fresh:
        assert list(m.level) == [0, 0, 0, 0], m.verdict
        assert np.all(np.abs(np.array(m.charge_pv_j) / NOMINAL_PV_J - 1.0) < 0.02)
    final = [s for _, s in watch.statuses("/strut_monitor: telemetry")][-1]
    events = {kv.key: kv.value for kv in final.values}
    assert any("clock jumped back" in k for k in events), events


def test_a_replayed_log_gives_the_estimates_of_hp_identify(ros: Any, ros_env: dict[str, str], tmp_path: Path) -> None:
    """A 20 s log (FR 20 % low) played with ``hp-play --clock`` to a monitor on sim time
    (window longer than the log): its last fresh estimate equals hp-identify's on the log
    within their uncertainty."""
    from hp_ident.synth import SensorModel, VirtualTruck, truck_config, write_mcap
    from hp_sim.config import TwinConfig

    cfg = truck_config(TwinConfig.default(), duration_s=20.0, charge_loss={"fr": 0.2})
    log = VirtualTruck(cfg, SensorModel(seed=3)).log()
    bag = write_mcap(log, tmp_path / "truck.mcap")
    out = tmp_path / "identified"
    ident = subprocess.run(["hp-identify", str(bag), "--out", str(out), "--no-figures"], env=ros_env,
                           capture_output=True, text=True, timeout=240)
    assert ident.returncode == 0, ident.stdout + ident.stderr
    result = json.loads((out / "identification.json").read_text())

    procs = Processes(ros_env)
    watch = Watch(ros, [""])
    try:
        monitor = procs.start("hp_ros", "strut_monitor", "-p", "use_sim_time:=true", "-p", "window_s:=30.0",
                              "-p", "stale_after_s:=30.0")
        player = procs.start("hp_bag", "hp-play", args=[str(bag), "--clock", "--wait-for-subscribers", "1",
                                                         "--wait-timeout-s", "60"])
        ros.spin_until(lambda: monitor.check_alive() and player.process.poll() is not None, 120.0, "the replay")
        assert player.process.returncode == 0, player.output
        ros.spin_until(lambda: any(m.fresh and m.window_end_s - m.window_start_s > 15.0 for m in watch.health[""]),
                       WAIT_S, "an estimate over most of the log")
    finally:
        procs.close()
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


def test_a_silent_topic_with_a_publisher_is_reported_with_the_graph_and_subscribed_anew(ros: Any,
                                                                                        ros_env: dict[str, str]) -> None:
    """A publisher the monitor's subscription can never match (best effort, against the
    monitor's reliable subscription) stands in for a DDS match that delivers nothing: the
    telemetry status shows the graph's publisher and no match, and the monitor subscribes anew
    every resubscribe_after_s; a topic without any publisher is only reported silent."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import FluidPressure

    procs = Processes(ros_env)
    watch = Watch(ros, ["/deaf"])
    node = ros.node("deaf_truck")
    pub = node.create_publisher(FluidPressure, "/deaf/truck/suspension/fl/pressure",
                                QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
    fl, rl = "/deaf/truck/suspension/fl/pressure", "/deaf/truck/suspension/rl/pressure"
    key = f"{fl}: subscribed anew (silent with a publisher)"

    def latest() -> dict[str, str]:
        found = watch.statuses("/deaf/strut_monitor: telemetry")
        return {kv.key: kv.value for kv in found[-1][1].values} if found else {}

    try:
        monitor = procs.start("hp_ros", "strut_monitor", "-r", "__ns:=/deaf", "-p", "resubscribe_after_s:=3.0")
        ros.spin_until(lambda: monitor.check_alive() and node.count_subscribers("/deaf/truck/suspension/fl/pressure") > 0,
                       WAIT_S, "the monitor's subscriptions")

        def publish_and_check() -> bool:
            pub.publish(FluidPressure(fluid_pressure=3.0e6))
            return monitor.check_alive() and int(latest().get(key, "0")) >= 2

        ros.spin_until(publish_and_check, WAIT_S, "two new subscriptions to the silent fl topic")
        values = latest()
        assert values[f"{fl} publishers"] == "1" and values[f"{fl} matched"] == "0", values
        assert values[f"{rl} publishers"] == "0" and f"{rl}: subscribed anew (silent with a publisher)" not in values, values
        assert "/deaf/truck/suspension/fl/pressure: nothing for" in monitor.output
        assert "subscribing anew" in monitor.output and monitor.output.count("subscribing anew") == int(values[key])
    finally:
        procs.close()
