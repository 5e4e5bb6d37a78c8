"""The virtual-truck node in one process on the test clock: the telemetry convention at its
rate, stamps on the sensor grid, gravity on the IMU, the static pressure of the load; a
leaking strut, recorded by the recorder (hp-record's class) and read back by hp-identify, is
found on its corner only."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytestmark = pytest.mark.ros


CORNERS = ("fl", "fr", "rl", "rr")


def test_the_virtual_truck_publishes_the_telemetry_convention(twin: Any) -> None:
    from sensor_msgs.msg import FluidPressure, Imu, JointState

    from hp_ros.nodes.virtual_truck_node import VirtualTruckNode
    from hp_ros.qos import stream_qos
    from hp_sim.config import StrutGeometry, VehicleParams
    from hp_sim.model import static_gas_pressure_pa

    got: dict[str, list[Any]] = {c: twin.collect(FluidPressure, f"/truck/suspension/{c}/pressure", stream_qos())
                                 for c in CORNERS}
    got["joints"] = twin.collect(JointState, "/truck/suspension/joint_states", stream_qos())
    got["imu"] = twin.collect(Imu, "/truck/imu", stream_qos())
    twin.add(VirtualTruckNode, duration_s=30.0, wait_for_subscribers=1)
    wall = time.monotonic()
    twin.run_for(3.02, step_s=0.02)  # (the drive starts at the first tick, 0.02 s)
    print(f"\n3 s of sim time in {time.monotonic() - wall:.1f} s of wall time")
    assert min(len(v) for v in got.values()) >= 1500, {k: len(v) for k, v in got.items()}  # 500 Hz
    stamps = np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in got["joints"]])
    steps = np.diff(stamps)
    assert np.all(steps % 2_000_000 == 0) and np.all(steps > 0), "stamps on the 500 Hz sensor grid, in order"
    assert np.count_nonzero(steps != 2_000_000) == 0, "no sample lost"
    assert abs(stamps[-1] * 1e-9 - twin.now_s) < 0.05  # stamped by the node's clock: the twin's time
    assert got["joints"][0].name == [f"strut_{c}" for c in CORNERS]
    az = np.array([m.linear_acceleration.z for m in got["imu"]])
    assert az.mean() == pytest.approx(9.81, rel=0.01) and got["imu"][0].orientation_covariance[0] == -1.0
    pb = static_gas_pressure_pa(VehicleParams(), StrutGeometry())
    for i, c in enumerate(CORNERS):
        p = np.array([m.fluid_pressure for m in got[c]])
        assert p.mean() == pytest.approx(pb[i], rel=0.03), c


def test_a_leak_recorded_from_the_virtual_truck_is_found_by_hp_identify(twin: Any, tmp_path: Path) -> None:
    from hp_bag.recorder import TopicSelection
    from hp_ident.cli import identify_main
    from hp_ros.nodes.virtual_truck_node import VirtualTruckNode

    bag = tmp_path / "bag"
    recorder = twin.add_recorder(bag, TopicSelection(all_topics=True, regex="^/truck/"))
    # RL has lost 35 % of its charge (its strokes read zero at the nominal truck's ride height: it
    # sags); sensors at 250 Hz; the drive starts once the recorder subscribed to every telemetry topic
    truck = twin.add(VirtualTruckNode, duration_s=14.0, noise_seed=3, rate_hz=250.0, wait_for_subscribers=1,
                     **{"rl.charge_pressure_pa": 0.65 * 5.0e6})

    def recording_all() -> bool:
        recorder.discover()
        return len(recorder.topics) == 10  # pressure x4, joint states, IMU, gas temperature x4

    twin.settle_until(recording_all, "the recorder on the ten telemetry topics")
    wall = time.monotonic()
    twin.until(lambda: truck.stream.sample >= truck.stream.samples, sim_s=20.0, what="the end of the road", step_s=0.1)
    print(f"\n14 s drive recorded in {time.monotonic() - wall:.1f} s of wall time")
    twin.stop()
    assert twin.finish_recorder(recorder).startswith("nothing lost")  # (by sequence numbers)
    fast = {t: n for t, n in recorder.counts.items() if not t.endswith("/temperature")}
    slow = {t: n for t, n in recorder.counts.items() if t.endswith("/temperature")}
    assert set(fast.values()) == {14 * 250} and set(slow.values()) == {14}, recorder.counts  # 250 Hz; 1 Hz
    out = tmp_path / "identified"
    assert identify_main([str(bag), "--out", str(out), "--no-figures"]) == 0
    result = json.loads((out / "identification.json").read_text())
    faults = {(v["corner"], v["check"]) for v in result["verdicts"] if v["fault"]}
    assert faults == {("rl", "low gas charge")}, result["verdicts"]
    pv = result["corners"]["rl"]["charge_pv_j"]["value"]
    assert pv == pytest.approx(0.65 * 5.0e6 * 4.5e-3, rel=0.03)  # 35 % of the nominal charge lost
