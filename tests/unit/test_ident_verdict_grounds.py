"""Verdicts never surer than their data: the strut monitor and hp-identify on inputs that do
not support a verdict. A silent topic makes the corners it feeds STALE on strut_health with
their data's age (within stale_after_s), all of them when everything is silent, and they are
estimated again when the data come back; a silent IMU leaves the orifice check "not
assessed"; two corners' topics swapped, two publishers on one topic, a pressure partly in
kPa make the corners concerned "cannot tell", with the reason (and a swap suggested when
swapping fits), never OK and never a fault."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hp_ident.identify import IdentifyOptions, identify
from hp_ident.monitor import ERROR, OK, STALE, WARN, MonitorOptions, StrutMonitor
from hp_ident.synth import SensorModel, VirtualTruck, truck_config, write_mcap
from hp_ident.telemetry_map import TelemetryMap
from hp_sim.config import CORNER_KEYS, RunConfig, TwinConfig
from hp_sim.faults import StrutFault
from hp_sim.virtual_truck import TRUCK_SIGNALS, TruckStream

OPTIONS = MonitorOptions()


def _truck(duration_s: float) -> TwinConfig:
    cfg = TwinConfig.default()
    return dataclasses.replace(cfg, run=RunConfig(step_s=1e-3, duration_s=duration_s, warmup_s=0.0))


class Drive:
    """A virtual truck's stream fed into a monitor second by second (an update after each),
    with some signals silenced or altered on the way."""

    def __init__(self, monitor: StrutMonitor, stream: TruckStream) -> None:
        self.monitor, self.stream, self.t = monitor, stream, 0

    def seconds(self, n: int, silent: tuple[str, ...] = (), alter: dict[str, Any] | None = None) -> list[Any]:
        out = []
        for _ in range(n):
            self.t += 1
            index, rows = self.stream.advance_to(int(round(self.t / self.stream.config.run.step_s)))
            stamps = index * self.stream.config.run.step_s
            for j, name in enumerate(TRUCK_SIGNALS):
                if name in self.monitor.signals and name not in silent:
                    values = rows[:, j] if alter is None or name not in alter else alter[name](rows[:, j])
                    self.monitor.add(name, stamps, values, received_s=float(self.t))
            out.append((self.t, self.monitor.update(float(self.t))))
        return out


@pytest.mark.ros
def test_silent_topics_make_their_corners_stale_on_strut_health_with_their_age() -> None:
    """FL's pressure silent for 6 s, then every topic for 6 s, then all back: on strut_health
    FL is STALE from the first update after stale_after_s of silence, with the age of its
    newest sample, while the other corners are fresh (until then the window waits for FL's
    samples: no corner has a new estimate, none is shown as fresh); then all four are STALE with growing
    ages; back, every corner is fresh again within one minimum window."""
    from builtin_interfaces.msg import Time

    from hp_ros.convert import strut_health_msg

    def msg(est: Any) -> Any:
        return strut_health_msg(est, CORNER_KEYS, None, math.inf, Time())

    cfg = _truck(60.0)
    drive = Drive(StrutMonitor(cfg), TruckStream(cfg, rate_hz=250, seed=3))
    warm = drive.seconds(12)
    assert msg(warm[-1][1]).fresh and list(msg(warm[-1][1]).level) == [OK] * 4
    fl_silent = [(t, msg(e)) for t, e in drive.seconds(6, silent=("pressure_fl",))]
    for t, m in fl_silent:
        silence = t - 12
        if silence > OPTIONS.stale_after_s:  # the newest sample arrived at 12 s
            assert m.level[0] == STALE and m.verdict[0].startswith("STALE (last: OK") and m.charge_state[0] == "stale"
            assert m.corner_data_age_s[0] == pytest.approx(silence), "the age of FL's newest sample"
            assert not m.fresh and "silent: /truck/suspension/fl/pressure" in m.reason
            assert list(m.charge_state[1:]) == ["ok"] * 3 and max(m.corner_data_age_s[1:]) <= 1.0, "the others are fresh"
            # their orifices need the heave equation, which needs all four corners
            assert list(m.orifice_state[1:]) == ["not assessed"] * 3 and list(m.level[1:]) == [WARN] * 3
            assert m.corner_reason[1] == "orifice: the heave equation needs all four corners: fl silent"
    all_silent = [(t, msg(e)) for t, e in drive.seconds(6, silent=TRUCK_SIGNALS)]
    stale_now = [(t, m) for t, m in all_silent if t - 18 > OPTIONS.stale_after_s]
    assert stale_now and all(list(m.level) == [STALE] * 4 and not m.fresh for _, m in stale_now)
    ages = [m.corner_data_age_s[1] for _, m in stale_now]
    assert ages == sorted(ages) and ages[-1] == pytest.approx(24 - 18), "the ages grow from the newest sample"
    assert all(m.corner_data_age_s[0] > m.corner_data_age_s[1] for _, m in stale_now), "FL's data are older"
    back = [(t, msg(e)) for t, e in drive.seconds(int(OPTIONS.min_window_s) + 3)]
    fresh = [t for t, m in back if m.fresh and list(m.level) == [OK] * 4]
    assert fresh and fresh[0] <= 24 + OPTIONS.min_window_s + 1, back[-1][1].reason


def test_a_silent_imu_leaves_the_orifice_check_not_assessed() -> None:
    cfg = _truck(30.0)
    drive = Drive(StrutMonitor(cfg), TruckStream(cfg, rate_hz=250, seed=4))
    drive.seconds(12)
    _, est = drive.seconds(4, silent=("accel_z",))[-1]
    for c in est.corners:
        assert c.fresh and c.charge_state == "ok" and c.orifice_state == "not assessed"
        assert c.level == WARN, "a corner whose check could not run is not vouched for"
        assert c.verdict == "gas charge OK; orifice not assessed: /truck/imu silent", c.verdict
        assert c.orifice_diameter_m is None


def _swapped_map(tmp_path: Path) -> TelemetryMap:
    path = tmp_path / "swapped.yaml"
    path.write_text("signals:\n"
                    "  - {signal: pressure, corner: fl, topic: /truck/suspension/rl/pressure, "
                    "type: sensor_msgs/msg/FluidPressure, field: fluid_pressure}\n"
                    "  - {signal: pressure, corner: rl, topic: /truck/suspension/fl/pressure, "
                    "type: sensor_msgs/msg/FluidPressure, field: fluid_pressure}\n")
    return TelemetryMap.load(path)


def test_swapped_pressure_topics_cannot_tell_and_the_swap_is_suggested(tmp_path: Path) -> None:
    """The leaking RL strut's pressure is read as FL's and FL's as RL's: neither corner gives
    a verdict (today's would call the leaking strut ok); the two healthy corners are OK."""
    cfg = _truck(20.0)
    monitor = StrutMonitor(cfg, _swapped_map(tmp_path))
    stream = TruckStream(cfg, [StrutFault("rl", "leak", 0.0, 1.0, 0.7)], rate_hz=250, seed=5)
    swap = {"pressure_fl": 2, "pressure_rl": 0}
    est = None
    for sec in range(12):
        index, rows = stream.advance_to((sec + 1) * 1000)
        for j, name in enumerate(TRUCK_SIGNALS):
            if name in monitor.signals:
                col = swap.get(name, j)
                monitor.add(name, index * 1e-3, rows[:, col], received_s=sec + 1.0)
        est = monitor.update(sec + 1.0)
    assert est is not None and est.corners is not None
    fl, fr, rl, rr = est.corners
    for c in (fl, rl):
        assert c.charge_state == c.orifice_state == "cannot tell" and c.level == WARN
        assert c.verdict.startswith("CANNOT TELL: pressure and stroke do not fit one gas spring"), c.verdict
        assert "fl and rl look swapped" in c.reason, c.reason
        assert c.fit is not None and c.fit.residual_pa > 10 * c.fit.reference_noise_pa
    assert fr.verdict == rr.verdict == "gas charge OK; orifice not assessed: the heave equation needs all four corners: " \
        "fl, rl cannot tell"
    assert est.sprung_mass_kg is None, "the sprung mass needs four trusted corners"


def test_two_publishers_on_a_pressure_topic_cannot_tell() -> None:
    cfg = _truck(20.0)
    monitor = StrutMonitor(cfg)
    drive = Drive(monitor, TruckStream(cfg, rate_hz=250, seed=6))
    drive.seconds(11)
    monitor.note_publishers("/truck/suspension/fr/pressure", 2)
    _, est = drive.seconds(1)[-1]
    fr = est.corners[1]
    assert fr.charge_state == "cannot tell"
    assert fr.reason == "2 publishers on /truck/suspension/fr/pressure (two sources of one signal)"
    assert [c.charge_state for i, c in enumerate(est.corners) if i != 1] == ["ok"] * 3


def test_a_pressure_partly_in_kpa_cannot_tell() -> None:
    """Every tenth sample of FR's pressure in kPa (a second publisher with another unit): a
    healthy strut is not called low on gas, it cannot tell, and the reason names the scale."""
    cfg = _truck(20.0)
    drive = Drive(StrutMonitor(cfg), TruckStream(cfg, rate_hz=250, seed=7))

    def in_kpa(v: np.ndarray) -> np.ndarray:
        out = v.copy()
        out[::10] /= 1000.0
        return out

    results = drive.seconds(12, alter={"pressure_fr": in_kpa})
    fr = results[-1][1].corners[1]
    assert fr.charge_state == "cannot tell" and fr.level not in (OK, ERROR)
    assert "at 1/1000 of the others (kPa among Pa?)" in fr.reason, fr.reason


def test_hp_identify_on_a_swapped_map_cannot_tell_and_suggests_the_swap(tmp_path: Path) -> None:
    cfg = truck_config(TwinConfig.default(), duration_s=10.0, road_seed=1, charge_loss={"rl": 0.35})
    log = VirtualTruck(cfg, SensorModel(seed=1)).log()
    path = write_mcap(log, tmp_path / "truck.mcap")
    ident = identify(path, telemetry=_swapped_map(tmp_path), config=TwinConfig.default(),
                     options=IdentifyOptions(output_error=False))
    by = {(v.corner, v.check): v for v in ident.verdicts}
    for corner in ("fl", "rl"):
        for check in ("low gas charge", "orifice out of spec"):
            v = by[(corner, check)]
            assert v.state == "cannot tell" and not v.fault
            assert "fl and rl look swapped" in v.cannot_tell and v.line().startswith(f"{corner} {check}: CANNOT TELL (")
    assert all(by[(c, "low gas charge")].state == "ok" for c in ("fr", "rr"))
    chk = ident.fit_checks["fl"]
    assert chk.residual_pa > 0.5e6 and ident.fit_checks["fr"].residual_pa < 30e3
    # read with the right map, the leak is found
    right = identify(path, config=TwinConfig.default(), options=IdentifyOptions(output_error=False))
    assert {(v.corner, v.check) for v in right.verdicts if v.fault} == {("rl", "low gas charge")}
