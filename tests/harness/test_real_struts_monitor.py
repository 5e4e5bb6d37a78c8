"""The strut-monitor node on a virtual-truck node whose gas is hot (60 C, its RL strut 22 %
low), in one process on the test clock: with the truck's temperature sensors (1 Hz) the monitor
subscribes to the four gas-temperature topics and puts the charge at 20 C on strut_health, RL
flagged on it and the healthy corners not, though every charge as measured is 13 % higher;
without them (the same truck, no temperature topics) nothing is flagged (RL looks 11 % low)
and every verdict says the charge is not temperature-corrected. Sensors at 100 Hz, stroke
sensors zeroed at the calibration ride height. (A 10-minute warm-up is checked on the monitor
offline, tests/unit/test_ident_monitor_temperature.py: at 100 Hz it would take minutes here.)"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import pytest

pytestmark = pytest.mark.ros

NOMINAL_PV_J = 5.0e6 * 4.5e-3
NOT_CORRECTED = "not temperature-corrected (assumed 20 C)"
HOT_LEAKY = {"rate_hz": 100.0, "duration_s": 30.0, "gas_temperature_c": 60.0, "gas_temperature_end_c": 60.0,
             "fault_corner": "rl", "fault_start_s": 0.0, "fault_rate_per_s": 1.0, "fault_floor": 0.78,
             "wait_for_nodes": "strut_monitor", "noise_seed": 1}


def _drive(twin: Any, **truck: Any) -> tuple[Any, list[Any]]:
    """The monitor and its fresh estimates from 2 s after the first on (the first windows hold
    the leak's first 0.2 s)."""
    from hp_msgs.msg import StrutHealth
    from hp_ros.nodes.strut_monitor_node import StrutMonitorNode
    from hp_ros.nodes.virtual_truck_node import VirtualTruckNode
    from hp_ros.qos import latched_qos

    wall = time.monotonic()
    health = twin.collect(StrutHealth, "/truck_01/strut_health", latched_qos(10))
    monitor = twin.add(StrutMonitorNode, namespace="/truck_01")
    twin.add(VirtualTruckNode, namespace="/truck_01", **(HOT_LEAKY | truck))
    twin.run_for(32.0, step_s=0.05)
    print(f"\n32 s of sim time in {time.monotonic() - wall:.1f} s of wall time")
    fresh = [m for m in health if m.fresh]
    late = [m for m in fresh if m.window_start_s - fresh[0].window_start_s >= 2.0] if fresh else []
    assert len(late) >= 10, f"{len(fresh)} fresh estimates in 30 s"
    return monitor, late


def test_with_gas_temperatures_the_monitor_judges_the_charge_at_20_c(twin: Any) -> None:
    monitor, late = _drive(twin)
    topics = {t for t in monitor._topics if t.endswith("/temperature")}
    assert topics == {f"/truck_01/truck/suspension/{c}/temperature" for c in ("fl", "fr", "rl", "rr")}
    graph = twin.node("graph")
    assert all(graph.count_subscribers(t) >= 1 and graph.count_publishers(t) == 1 for t in topics)
    for m in late:
        ref = np.array(m.charge_pv_20c_j) / NOMINAL_PV_J - 1.0
        measured = np.array(m.charge_pv_j) / NOMINAL_PV_J - 1.0
        assert list(m.temperature_corrected) == [True] * 4 and m.reference_temperature_k == 293.15
        assert np.all(np.abs(np.array(m.gas_temperature_k) - 333.15) < 1.0)
        assert abs(ref[2] + 0.22) < 0.015 and np.all(np.abs(ref[[0, 1, 3]]) < 0.015), ref
        assert abs(measured[2] + 0.114) < 0.015 and np.all(np.abs(measured[[0, 1, 3]] - 0.1365) < 0.015), measured
        assert np.all(np.array(m.charge_pv_20c_low_j) < np.array(m.charge_pv_20c_j))
        assert m.diagonal_load_skew > 0.02 and abs(m.diagonal_load_skew - m.diagonal_load_skew_predicted) < 0.01
        assert np.all(np.isfinite(m.static_stroke_m)) and m.static_stroke_m[2] > m.static_stroke_m[3]
    flagged = [m for m in late if m.level[2] >= 1]
    assert flagged and all(m.verdict[2].startswith("WARN: low gas charge at 20 C (-22 %)") for m in flagged[-3:])
    assert all([m.level[i] for i in (0, 1, 3)] == [0, 0, 0] for m in late), "a healthy corner flagged"


def test_without_gas_temperatures_the_verdicts_say_the_charge_is_not_corrected(twin: Any) -> None:
    monitor, late = _drive(twin, temperature_rate_hz=0.0)
    graph = twin.node("graph")
    assert graph.count_publishers("/truck_01/truck/suspension/rl/temperature") == 0
    assert not monitor.monitor.stale_topics(monitor.now_s()), "a truck without temperature sensors is not silent"
    for m in late:
        assert list(m.temperature_corrected) == [False] * 4 and list(m.level) == [0, 0, 0, 0], list(m.verdict)
        assert all(v.endswith(NOT_CORRECTED) for v in m.verdict), list(m.verdict)
        assert all(NOT_CORRECTED in r for r in m.corner_reason)
        assert list(m.gas_temperature_k) == [293.15] * 4, "the temperature used: the reference"
        np.testing.assert_allclose(m.charge_pv_20c_j, m.charge_pv_j)
        assert abs(m.charge_pv_j[2] / NOMINAL_PV_J - 1.0 + 0.114) < 0.015
