"""The strut-monitor node on a virtual truck's telemetry, in one process on the test clock:
two trucks, each in its namespace with its monitor, 110 s each, sensors at 100 Hz:
/truck_01's RL strut leaks 35 % of its charge in 60 s from t = 30 s, /truck_02 is healthy.
RL is flagged WARN then ERROR, first within 20 s of sim time of the charge crossing -15 % and
-30 % (the truth: the virtual truck's own /diagnostics), nothing else is ever flagged, the
estimates hold the truth within their uncertainty, the road class is right (estimated every
50 s on /truck_02). Delays are in sim seconds. Five healthy minutes without a flag are
tests/unit/test_ident_monitor.py::test_a_healthy_truck_is_not_flagged_in_five_minutes."""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import pytest

pytestmark = pytest.mark.ros


CORNERS = ("fl", "fr", "rl", "rr")
NOMINAL_PV_J = 5.0e6 * 4.5e-3  # the paper design's p_a V_a (every corner)
LEAK_RATE = 0.35 / 60.0
DRIVE_S = 110.0


def _stamp_s(stamp: Any) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


@pytest.mark.slow(seconds=35)
def test_a_leak_is_flagged_on_its_corner_and_a_healthy_truck_never(twin: Any) -> None:
    from diagnostic_msgs.msg import DiagnosticArray

    from hp_msgs.msg import StrutHealth
    from hp_ros.nodes.strut_monitor_node import StrutMonitorNode
    from hp_ros.nodes.virtual_truck_node import VirtualTruckNode
    from hp_ros.qos import latched_qos

    wall = time.monotonic()
    health = {ns: twin.collect(StrutHealth, f"{ns}/strut_health", latched_qos(10)) for ns in ("/truck_01", "/truck_02")}
    status: list[tuple[float, Any]] = []
    twin.node("watch").create_subscription(
        DiagnosticArray, "/diagnostics", lambda m: status.extend((_stamp_s(m.header.stamp), s) for s in m.status), 100)
    # the road estimate (about 1.3 s of CPU each) on the healthy truck only, every 50 s
    twin.add(StrutMonitorNode, namespace="/truck_01", stroke_noise_m=0.0001)
    twin.add(StrutMonitorNode, namespace="/truck_02", speed_m_s=10.0, stroke_noise_m=0.0001, roughness_period_s=50.0)
    common = {"rate_hz": 100.0, "road_class": "D", "speed_m_s": 10.0, "duration_s": DRIVE_S,
              "wait_for_nodes": "strut_monitor"}
    twin.add(VirtualTruckNode, namespace="/truck_01", fault_corner="rl", fault_start_s=30.0,
             fault_rate_per_s=LEAK_RATE, fault_floor=0.65, noise_seed=1, **common)
    twin.add(VirtualTruckNode, namespace="/truck_02", road_seed=5, noise_seed=2, **common)
    twin.run_for(DRIVE_S + 2.0, step_s=0.1)
    print(f"\n{DRIVE_S + 2.0:g} s of sim time in {time.monotonic() - wall:.1f} s of wall time")

    def statuses(name: str) -> list[tuple[float, Any]]:
        return [(t, s) for t, s in status if s.name == name]

    truth = [(t, float(dict((kv.key, kv.value) for kv in s.values)["rl.charge_pressure_pa"]))
             for t, s in statuses("hp_twin/truck_01/virtual_truck/drive")]
    assert truth, "the virtual truck reports its charge"
    crossing = next(t for t, p in truth if p < 0.85 * 5.0e6)
    crossing_error = next(t for t, p in truth if p < 0.70 * 5.0e6)
    h1 = [m for m in health["/truck_01"] if m.fresh]
    h2 = [m for m in health["/truck_02"] if m.fresh]
    assert len(h2) >= DRIVE_S - 10.0, f"{len(h2)} fresh estimates of the healthy truck in {DRIVE_S:g} s"
    # the healthy truck: never a fault; a window whose motion does not determine the damping (its
    # first few: nothing assessed yet to hold) says so, and then the orifice is not assessed
    faults = [(m.header.stamp.sec, list(m.verdict)) for m in h2
              if {*m.charge_state, *m.orifice_state} & {"warn", "error"}]
    assert not faults, f"healthy truck flagged: {faults[:3]}"
    unsure = [m for m in h2 if list(m.level) != [0, 0, 0, 0]]
    print(f"the healthy truck: {len(unsure)} of {len(h2)} fresh estimates with the orifice not assessed")
    assert len(unsure) <= 0.1 * len(h2), [m.verdict[0] for m in unsure]
    assert all(list(m.orifice_state) == ["not assessed"] * 4 and "does not determine the damping" in m.corner_reason[0]
               for m in unsure), [m.verdict[0] for m in unsure]
    for i in (0, 1, 3):
        assert all(m.level[i] == 0 for m in h1), f"{CORNERS[i]} of the leaky truck flagged"
    rl = [(_stamp_s(m.header.stamp), int(m.level[2]), m.verdict[2]) for m in h1]
    first_warn = next(t for t, lv, _ in rl if lv >= 1)
    first_error = next(t for t, lv, _ in rl if lv == 2)
    print(f"RL flagged WARN {first_warn - crossing:+.1f} s after its charge crossed -15 %, "
          f"ERROR {first_error - crossing_error:+.1f} s after -30 % (sim time)")
    assert crossing < first_warn <= crossing + 20.0
    assert first_warn < first_error <= crossing_error + 20.0
    levels = [lv for _, lv, _ in rl]
    assert all(b >= a for a, b in zip(levels, levels[1:])), f"RL's level went down while it leaked: {levels}"
    assert rl[-1][2].startswith("ERROR: low gas charge"), rl[-1]
    diag = [s.level[0] for _, s in statuses("hp_twin/truck_01/struts/rl")]
    assert 1 in diag and 2 in diag and diag.index(1) < diag.index(2)
    for c in ("fl", "fr", "rr"):
        assert {s.level[0] for _, s in statuses(f"hp_twin/truck_01/struts/{c}")} <= {0, 3}

    def share_inside(rows: list[Any], i: int, truth_pv: float) -> float:
        z = np.array([(m.charge_pv_j[i] - truth_pv) / m.charge_pv_std_j[i] for m in rows])
        assert np.max(np.abs(z)) < 4.5, (CORNERS[i], z.round(2))
        return float(np.mean(np.abs(z) < 1.96))

    for i in range(4):
        assert share_inside(h2[10:], i, NOMINAL_PV_J) >= 0.75
    leak_start = crossing - 0.15 / LEAK_RATE
    late = [m for m in h1 if m.window_start_s >= leak_start + 60.0 + 2.0]
    assert len(late) >= 5
    assert share_inside(late, 2, 0.65 * NOMINAL_PV_J) >= 0.6
    m_s = np.array([m.sprung_mass_kg for m in h2])
    z_m = (m_s - 51200.0) / np.array([m.sprung_mass_std_kg for m in h2])
    # within its interval, and within 0.5 % (the strokes read zero at the calibration ride height:
    # the static points are estimated too)
    assert np.abs(z_m).max() < 4.5 and np.mean(np.abs(z_m) < 1.96) >= 0.75, z_m.round(2)
    assert np.abs(m_s / 51200.0 - 1.0).max() < 5e-3
    road = [m for m in health["/truck_02"] if m.road_class]
    assert road, "no road estimate"
    g = np.array([m.roughness_m3 for m in road[3:]])
    assert road[-1].road_class == "D" and np.all((g > 1024e-6 / 1.5) & (g < 1024e-6 * 1.5)), g
    assert not [m for m in health["/truck_01"] if m.road_class]  # (its monitor has no speed: no road estimate)
