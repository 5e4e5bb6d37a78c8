"""The CAN bridge node on python-can's virtual bus, in one process on the test clock: frames of a
virtual truck's ECU sent at their sim times feed the strut monitor, which flags the leaking
strut as a monitor fed the same truck's ROS samples does; the bridge's /diagnostics count the
frames, the bad ones and a silence; a recorded BLF replayed onto the bus gives hp-identify's
identification of the file; a Linux vcan bus, where the kernel allows one, carries frames too."""

from __future__ import annotations

import itertools
import socket
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytestmark = pytest.mark.ros

_channels = itertools.count()


def _truck(duration_s: float, **faults: Any) -> Any:
    from hp_ident.synth import SensorModel, VirtualTruck, truck_config
    from hp_sim.config import TwinConfig

    cfg = truck_config(TwinConfig.default(), duration_s=duration_s, **faults)
    return VirtualTruck(cfg, SensorModel(rate_hz=250.0, seed=4)).log()


def _frames(log: Any) -> Any:
    from hp_ident.logs import can_decoder
    from hp_ident.synth import can_frames

    dec = can_decoder(None)
    return can_frames(log, dec.db, dec.telemetry)


def _replay(twin: Any, sender: Any, frames: Any, sim_s: float, step_s: float = 0.02) -> None:
    """Send ``frames`` onto the bus at their times from now on (sim time), stepping the clock."""
    t0, start = float(frames.time_s[0]), twin.now_s
    msgs = frames.messages()
    k = 0
    while twin.now_s - start < sim_s:
        due = twin.now_s - start
        while k < len(msgs) and msgs[k].timestamp - t0 <= due:
            sender.send(msgs[k])
            k += 1
        twin.step(step_s)


def _bus(channel: str) -> Any:
    import can

    return can.Bus(interface="virtual", channel=channel, preserve_timestamps=True)


def _stamp(m: Any) -> float:
    return m.header.stamp.sec + m.header.stamp.nanosec * 1e-9


@pytest.mark.slow(seconds=10)
def test_the_bridge_feeds_the_monitor_which_flags_the_leak_as_from_ros_topics(twin: Any) -> None:
    from diagnostic_msgs.msg import DiagnosticArray

    from hp_ident.monitor import StrutMonitor
    from hp_ident.synth import raw_series
    from hp_msgs.msg import StrutHealth
    from hp_ros.nodes.can_bridge_node import CanBridgeNode
    from hp_ros.nodes.strut_monitor_node import StrutMonitorNode
    from hp_ros.qos import latched_qos
    from hp_sim.config import TwinConfig

    log = _truck(16.0, charge_loss={"rl": 0.35})
    channel = f"hp_twin_can_{next(_channels)}"
    health = twin.collect(StrutHealth, "/strut_health", latched_qos(10))
    diag: list[Any] = []
    twin.node("watch").create_subscription(DiagnosticArray, "/diagnostics",
                                           lambda m: diag.extend(s for s in m.status if s.name.endswith("can bus")), 100)
    twin.add(StrutMonitorNode)
    bridge = twin.add(CanBridgeNode, interface="virtual", channel=channel)
    sender = _bus(channel)
    try:
        _replay(twin, sender, _frames(log), 16.0)
        # the same truck's samples as ROS topics carry them, fed to the monitor's core at the same pace
        ros = StrutMonitor(TwinConfig.default())
        raw = raw_series(log)
        t0 = min(float(r.time_s[0]) for r in raw.values())
        for second in range(1, 17):
            for sid in ros.signals:
                r = raw[sid]
                m = (r.time_s >= t0 + second - 1) & (r.time_s < t0 + second)
                ros.add(sid, r.time_s[m], r.value[m], float(second))
            expected = ros.update(float(second))
        fresh = [m for m in health if m.fresh]
        assert len(fresh) >= 8, f"{len(fresh)} fresh estimates in 16 s"
        last = fresh[-1]
        assert expected.corners is not None
        assert list(last.level) == [c.level for c in expected.corners] == [0, 0, 2, 0], list(last.level)
        assert last.verdict[2].startswith("ERROR: low gas charge") and expected.corners[2].verdict.startswith("ERROR")
        for i, c in enumerate(expected.corners):  # the same estimate within its interval
            assert abs(last.charge_pv_j[i] - c.charge_pv_j.value) < 1.96 * c.charge_pv_j.std, (i, last.charge_pv_j[i])
        assert len(diag) >= 14 and all(s.level[0] == 0 for s in diag[2:14]), [(s.level, s.message) for s in diag]
        rates = [float({kv.key: kv.value for kv in s.values}["frames_per_s"]) for s in diag[2:14]]
        assert 1400.0 < float(np.median(rates)) < 1600.0, rates  # 6 messages at 250 Hz
        # bad frames and then a silent bus: counted, then WARN naming the silence
        import can

        sender.send(can.Message(timestamp=float(log.time_ns["accel_z"][-1]) * 1e-9, arbitration_id=0x18FEF100, data=b"\0" * 8))
        bad = _frames(_truck(0.2)).take(np.arange(6))
        bad.data[:, 0] ^= 0x55  # CRC no longer matches
        for msg in bad.messages():
            sender.send(msg)
        twin.run_for(3.0, step_s=0.05)
        last_diag = diag[-1]
        values = {kv.key: kv.value for kv in last_diag.values}
        assert last_diag.level[0] == 1 and last_diag.message.startswith("silent for "), last_diag.message
        assert values["bus: unknown identifier"] == "1" and int(values["HPS_StrutFL: frames failing their CRC"]) >= 1, values
        assert bridge.resyncs >= 0
    finally:
        sender.shutdown()


@pytest.mark.slow(seconds=8)
def test_a_recorded_blf_replayed_onto_the_bus_gives_hp_identifys_identification(twin: Any, tmp_path: Path) -> None:
    from sensor_msgs.msg import FluidPressure, Imu, JointState, Temperature

    from hp_ident.can_decode import FrameBatch
    from hp_ident.can_logs import iter_frames, write_frames
    from hp_ident.identify import identify, identify_series
    from hp_ident.logs import RawSeries
    from hp_ident.telemetry_map import TelemetryMap
    from hp_ros.nodes.can_bridge_node import CanBridgeNode
    from hp_ros.qos import stream_qos
    from hp_sim.config import CORNER_KEYS

    log = _truck(10.0, charge_loss={"rl": 0.35}, orifice_m={"fr": 3.5e-3})
    blf = write_frames(_frames(log), tmp_path / "truck.blf")
    offline = identify(blf)
    channel = f"hp_twin_can_{next(_channels)}"
    got = {c: twin.collect(FluidPressure, f"/truck/suspension/{c}/pressure", stream_qos()) for c in CORNER_KEYS}
    temps = {c: twin.collect(Temperature, f"/truck/suspension/{c}/temperature", stream_qos()) for c in CORNER_KEYS}
    joints = twin.collect(JointState, "/truck/suspension/joint_states", stream_qos())
    imu = twin.collect(Imu, "/truck/imu", stream_qos())
    twin.add(CanBridgeNode, interface="virtual", channel=channel)
    sender = _bus(channel)
    try:
        _replay(twin, sender, FrameBatch.concat(list(iter_frames(blf))), 10.5)
    finally:
        sender.shutdown()
    specs = TelemetryMap.default().in_namespace("/").specs
    raw = {f"pressure_{c}": RawSeries(specs[f"pressure_{c}"], np.array([_stamp(m) for m in got[c]]),
                                      np.array([m.fluid_pressure for m in got[c]])) for c in CORNER_KEYS}
    for c in CORNER_KEYS:
        raw[f"stroke_{c}"] = RawSeries(specs[f"stroke_{c}"], np.array([_stamp(m) for m in joints]),
                                       np.array([m.position[m.name.index(f"strut_{c}")] for m in joints]))
        raw[f"temperature_{c}"] = RawSeries(specs[f"temperature_{c}"], np.array([_stamp(m) for m in temps[c]]),
                                            np.array([m.temperature + 273.15 for m in temps[c]]))  # degrees C -> K
    raw["accel_z"] = RawSeries(specs["accel_z"], np.array([_stamp(m) for m in imu]),
                               np.array([m.linear_acceleration.z for m in imu]))
    assert len(imu) == log.time_ns["accel_z"].size, "every IMU frame bridged"
    bridged = identify_series(raw)  # what hp-identify does with the file, on what the bridge published
    assert offline.damping is not None and bridged.damping is not None
    for i, c in enumerate(CORNER_KEYS):  # the same numbers, to a small fraction of their intervals
        a, b = bridged.struts[i].charge_pv_j, offline.struts[i].charge_pv_j
        assert abs(a.value - b.value) < 0.01 * b.std, (c, a.value, b.value, b.std)
        a, b = bridged.damping.orifice_m[i], offline.damping.orifice_m[i]
        assert abs(a.value - b.value) < 0.01 * b.std, (c, a.value, b.value, b.std)
    assert abs(bridged.sprung_mass.value - offline.sprung_mass.value) < 0.01 * offline.sprung_mass.std
    assert [v.line() for v in bridged.verdicts] == [v.line() for v in offline.verdicts]


def _vcan_unavailable() -> str:
    """Why no vcan interface can be had here ('' when one can)."""
    if not hasattr(socket, "AF_CAN"):
        return "this Python has no AF_CAN sockets"
    try:
        socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW).close()
    except OSError as exc:
        return f"the kernel offers no CAN sockets here ({exc.strerror})"
    proc = subprocess.run(["ip", "link", "add", "dev", "hpvcan0", "type", "vcan"], capture_output=True, text=True,
                          timeout=10)
    if proc.returncode != 0:
        return f"`ip link add dev hpvcan0 type vcan` is not allowed: {proc.stderr.strip()}"
    subprocess.run(["ip", "link", "set", "up", "hpvcan0"], capture_output=True, timeout=10, check=False)
    return ""


def test_a_linux_vcan_bus_carries_the_frames_to_the_bridge(twin: Any) -> None:
    why = _vcan_unavailable()
    if why:
        pytest.skip(why)
    import can
    from sensor_msgs.msg import FluidPressure

    from hp_ros.nodes.can_bridge_node import CanBridgeNode
    from hp_ros.qos import stream_qos

    try:
        got = twin.collect(FluidPressure, "/truck/suspension/fl/pressure", stream_qos())
        twin.add(CanBridgeNode, interface="socketcan", channel="hpvcan0")
        with can.Bus(interface="socketcan", channel="hpvcan0") as sender:
            for msg in _frames(_truck(0.5)).messages():
                sender.send(msg)
            twin.until(lambda: len(got) >= 100, sim_s=2.0, what="pressures over vcan")
    finally:
        subprocess.run(["ip", "link", "delete", "hpvcan0"], capture_output=True, timeout=10, check=False)
