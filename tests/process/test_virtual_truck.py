"""The virtual-truck node (issue 14, part 1): the telemetry convention at its rate, stamps on
the sensor grid, gravity on the IMU, the static pressure of the load; a leaking strut, recorded
by hp-record and read back by hp-identify, is found on its corner only."""

from __future__ import annotations

import json
import os
import subprocess
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from nodes_support import WAIT_S, Processes

pytestmark = [pytest.mark.ros, pytest.mark.timeout(300)]

CORNERS = ("fl", "fr", "rl", "rr")


def _env(domain_id: int) -> dict[str, str]:
    return dict(os.environ, ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")


def test_the_virtual_truck_publishes_the_telemetry_convention(ros: Any, ros_domain_id: int) -> None:
    from sensor_msgs.msg import FluidPressure, Imu, JointState

    from hp_ros.qos import stream_qos
    from hp_sim.config import StrutGeometry, VehicleParams
    from hp_sim.model import static_gas_pressure_pa

    procs = Processes(_env(ros_domain_id))
    try:
        truck = procs.start("hp_ros", "virtual_truck", "-p", "duration_s:=30.0")
        node = ros.node("truck_watch")
        got: dict[str, list[Any]] = {k: [] for k in (*CORNERS, "joints", "imu")}
        for c in CORNERS:
            node.create_subscription(FluidPressure, f"/truck/suspension/{c}/pressure", got[c].append, stream_qos())
        node.create_subscription(JointState, "/truck/suspension/joint_states", got["joints"].append, stream_qos())
        node.create_subscription(Imu, "/truck/imu", got["imu"].append, stream_qos())
        ros.spin_until(lambda: truck.check_alive() and min(len(v) for v in got.values()) >= 3000, 3 * WAIT_S,
                       "6 s of every topic")
    finally:
        procs.close()
    stamps = np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in got["joints"]])
    steps = np.diff(stamps)
    assert np.all(steps % 2_000_000 == 0) and np.all(steps > 0), "stamps on the 500 Hz sensor grid, in order"
    assert np.count_nonzero(steps != 2_000_000) == 0, "no sample lost"
    assert got["joints"][0].name == [f"strut_{c}" for c in CORNERS]
    az = np.array([m.linear_acceleration.z for m in got["imu"]])
    assert az.mean() == pytest.approx(9.81, rel=0.01) and got["imu"][0].orientation_covariance[0] == -1.0
    pb = static_gas_pressure_pa(VehicleParams(), StrutGeometry())
    for i, c in enumerate(CORNERS):
        p = np.array([m.fluid_pressure for m in got[c]])
        assert p.mean() == pytest.approx(pb[i], rel=0.03), c


def test_a_leak_recorded_from_the_virtual_truck_is_found_by_hp_identify(ros_domain_id: int, tmp_path: Path) -> None:
    env = _env(ros_domain_id)
    procs = Processes(env)
    bag = tmp_path / "bag"
    try:
        recorder = procs.start("hp_bag", "hp-record", args=["-o", str(bag), "--all", "--regex", "^/truck/"])
        time.sleep(2.0)  # the recorder is up before the truck drives (else its first seconds are not in the log)
        # RL loses 40 % of its charge at once (from 0 s, 1/s down to the 0.6 floor)
        truck = procs.start("hp_ros", "virtual_truck", "-p", "duration_s:=14.0", "-p", "fault_corner:=rl",
                            "-p", "fault_rate_per_s:=1.0", "-p", "fault_floor:=0.6", "-p", "noise_seed:=3")
        deadline = time.monotonic() + 120.0
        while "road ended" not in truck.output and time.monotonic() < deadline:
            truck.check_alive()
            recorder.check_alive()
            time.sleep(0.2)
        assert "road ended" in truck.output, truck.output
    finally:
        procs.close()
    out = tmp_path / "identified"
    proc = subprocess.run(["hp-identify", str(bag), "--out", str(out), "--no-figures"], env=env, capture_output=True,
                          text=True, timeout=240)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    result = json.loads((out / "identification.json").read_text())
    faults = {(v["corner"], v["check"]) for v in result["verdicts"] if v["fault"]}
    assert faults == {("rl", "low gas charge")}, proc.stdout
    pv = result["corners"]["rl"]["charge_pv_j"]["value"]
    assert pv == pytest.approx(0.6 * 5.0e6 * 4.5e-3, rel=0.03)  # 40 % of the nominal charge lost

