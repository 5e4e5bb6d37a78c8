"""The strut monitor's core (hp_ident.monitor) fed by the virtual truck's
stream offline, second by second as the node feeds it: a leak is flagged WARN then ERROR on its
corner only and in time, a healthy truck is never flagged, a recharge clears the alarm,
the estimates hold the truth within their stated uncertainty, bad telemetry is counted and
survived, and the estimate over a whole log equals hp-identify's on that log."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hp_ident.identify import IdentifyOptions, identify
from hp_ident.monitor import ERROR, OK, WARN, HealthTracker, MonitorOptions, StrutMonitor
from hp_ident.synth import TruckLog, write_mcap
from hp_sim.config import CORNER_KEYS, RunConfig, TwinConfig
from hp_sim.faults import StrutFault, design_at
from hp_sim.virtual_truck import TRUCK_SIGNALS, TruckStream

#: A leak: 35 % of RL's charge lost in 60 s from t = 30 s (it stops there).
LEAK = StrutFault("rl", "leak", 30.0, 0.35 / 60.0, 0.65)
#: Drive times the leak crosses the WARN (15 %) and ERROR (30 %) thresholds [s].
CROSS_WARN_S, CROSS_ERROR_S = 30.0 + 0.15 / LEAK.rate_per_s, 30.0 + 0.30 / LEAK.rate_per_s


def _truck(duration_s: float, **road: Any) -> TwinConfig:
    cfg = TwinConfig.default()
    return dataclasses.replace(cfg, run=RunConfig(step_s=1e-3, duration_s=duration_s, warmup_s=0.0),
                               road=dataclasses.replace(cfg.road, **road))


def _feed(monitor: StrutMonitor, stream: TruckStream, seconds: range, offset_s: float = 0.0):
    """Drive the stream second by second into the monitor, an update after each; yields
    (drive time, estimate)."""
    for sec in seconds:
        index, rows = stream.advance_to(int(round((sec + 1) / stream.config.run.step_s)))
        t = index * stream.config.run.step_s + offset_s
        for j, name in enumerate(TRUCK_SIGNALS):
            if name in monitor.signals:
                monitor.add(name, t, rows[:, j], received_s=sec + 1 + offset_s)
        yield sec + 1, monitor.update(now_s=sec + 1 + offset_s)


@pytest.fixture(scope="module")
def leak_run() -> list:
    cfg = _truck(110.0)
    stream = TruckStream(cfg, [LEAK], rate_hz=500, seed=4)
    monitor = StrutMonitor(cfg)
    return [(t, e, stream.design_now()) for t, e in _feed(monitor, stream, range(110))]


def test_a_leak_is_flagged_warn_then_error_on_its_corner_only_and_in_time(leak_run: list) -> None:
    levels = {c: [(t, e.corners[i].level) for t, e, _ in leak_run if e.fresh] for i, c in enumerate(CORNER_KEYS)}
    for c in ("fl", "fr", "rr"):
        assert {lv for _, lv in levels[c]} == {OK}, f"{c} was flagged"
    rl = levels["rl"]
    first_warn = next(t for t, lv in rl if lv >= WARN)
    first_error = next(t for t, lv in rl if lv == ERROR)
    print(f"\nRL: WARN at {first_warn} s ({first_warn - CROSS_WARN_S:+.1f} s after the charge crossed -15 %), "
          f"ERROR at {first_error} s ({first_error - CROSS_ERROR_S:+.1f} s after -30 %)")
    assert CROSS_WARN_S < first_warn <= CROSS_WARN_S + 20.0, "first flag within 20 s of the crossing"
    assert first_warn < first_error <= CROSS_ERROR_S + 20.0
    assert not any(lv >= WARN for t, lv in rl if t < CROSS_WARN_S), "no flag before the charge crossed the threshold"
    # no flapping: the level only rises (OK -> WARN -> ERROR) while the charge falls
    seq = [lv for _, lv in rl]
    assert all(b >= a for a, b in zip(seq, seq[1:])), seq
    verdict = leak_run[-1][1].corners[2].verdict
    assert verdict.startswith("ERROR: low gas charge") and "-35 %" in verdict, verdict


def test_the_estimates_hold_the_truth_within_their_stated_uncertainty(leak_run: list) -> None:
    """Healthy corners against the nominal design; RL once the leak has stopped (its window
    entirely after 90 s); the sprung mass against the configured one. Successive windows
    overlap by 90 %, so the share inside the 95 % interval is a noisy figure: >= 75 %."""
    cfg = TwinConfig.default()
    nominal = [s.charge_pressure_pa * s.gas_volume_m3 for s in cfg.design.struts]
    fresh = [(t, e, d) for t, e, d in leak_run if e.fresh and t >= 12]
    for i, c in enumerate(CORNER_KEYS):
        rows = fresh if c != "rl" else [(t, e, d) for t, e, d in fresh if e.window_start_s >= 90.0]
        truth = nominal[i] if c != "rl" else nominal[i] * 0.65
        z = np.array([(e.corners[i].charge_pv_j.value - truth) / e.corners[i].charge_pv_j.std for _, e, _ in rows])
        assert len(z) >= 10
        assert np.mean(np.abs(z) < 1.96) >= 0.75 and np.max(np.abs(z)) < 4.5, (c, z.round(2))
        dz = np.array([(e.corners[i].orifice_diameter_m.value - cfg.design.struts[i].orifice_diameter_m)
                       / e.corners[i].orifice_diameter_m.std for _, e, _ in rows])
        assert np.mean(np.abs(dz) < 1.96) >= 0.75 and np.max(np.abs(dz)) < 4.5, (c, dz.round(2))
    # the static loads: a 10 s window's mean strut forces (the strokes read from the calibration
    # ride height, so the static points are not given): within 0.5 %, and within 3 of their std
    m = np.array([e.sprung_mass_kg.value for _, e, _ in fresh])
    m_std = np.array([e.sprung_mass_kg.std for _, e, _ in fresh])
    assert np.abs(m / cfg.vehicle.sprung_mass_kg - 1).max() < 5e-3
    assert np.abs((m - cfg.vehicle.sprung_mass_kg) / m_std).max() < 3.0
    assert all(abs(e.payload_kg.value) < 300.0 for _, e, _ in fresh), "payload = change from the configured mass"


@pytest.mark.slow(seconds=75)
def test_a_healthy_truck_is_not_flagged_in_five_minutes() -> None:
    cfg = _truck(300.0, road_class="D", road_seed=9)
    stream = TruckStream(cfg, rate_hz=500, seed=11)
    monitor = StrutMonitor(cfg)
    fresh = [e for _, e in _feed(monitor, stream, range(300)) if e.fresh]
    assert len(fresh) >= 290
    assert all(c.level == OK and c.verdict == "OK" for e in fresh for c in e.corners)


@pytest.mark.slow(seconds=20)
def test_a_recharge_clears_the_alarm() -> None:
    """RL leaks to -35 % in 7 s (the charge drifting within the window is fitted as a drift),
    then the strut is recharged at once (the telemetry continues, the truck is healthy):
    ERROR, then OK again, each step once. While the window holds both struts, before and
    after the recharge, RL's pressure and stroke fit no single gas spring: RL "cannot tell"
    (never OK, never a fault), for at most one window."""
    cfg = _truck(100.0)
    monitor = StrutMonitor(cfg)
    fast_leak = StrutFault("rl", "leak", 5.0, 0.05, 0.65)
    seq = [(t, e.corners[2]) for t, e in _feed(monitor, TruckStream(cfg, [fast_leak], seed=1), range(40)) if e.fresh]
    assert seq[-1][1].level == ERROR and all(c.charge_state != "cannot tell" for _, c in seq), "a drift is fitted"
    after = [(t + 40, e.corners[2]) for t, e in _feed(monitor, TruckStream(cfg, seed=2), range(40), offset_s=40.0)
             if e.fresh]
    assert after[-1][1].level == OK
    doubt = [t for t, c in after if c.charge_state == "cannot tell"]
    assert doubt and doubt[-1] <= 40 + MonitorOptions().window_s, doubt
    assert all("do not fit one gas spring" in c.reason for t, c in after if t in doubt)
    levels = [c.level for _, c in seq + after if c.charge_state != "cannot tell"]
    changes = [b for a, b in zip(levels, levels[1:]) if a != b]
    assert changes in ([WARN, ERROR, OK], [WARN, ERROR, WARN, OK]), levels


def test_hysteresis_does_not_flap_at_a_threshold() -> None:
    t = HealthTracker(warn=0.15, error=0.30, margin=0.05, confirm=2, sign=-1)
    noisy = [-0.149, -0.151, -0.152, -0.148, -0.151, -0.149, -0.153, -0.147, -0.152, -0.12, -0.151]
    levels = [t.update(d) for d in noisy]
    assert levels.index(WARN) == 2, "two estimates beyond the threshold raise WARN"
    assert all(lv == WARN for lv in levels[2:]), "back and forth across the threshold does not clear it"
    assert [t.update(-0.09), t.update(-0.08)] == [WARN, OK], "it clears 5 % inside the threshold, after two"
    orifice = HealthTracker(warn=0.2, error=0.4, margin=0.05, confirm=1, sign=0)
    assert [orifice.update(d) for d in (0.25, -0.45, -0.1)] == [WARN, ERROR, OK]


@pytest.mark.slow(seconds=6)
def test_bad_telemetry_is_counted_and_survived() -> None:
    """NaN and out-of-range values are dropped (counted), samples out of order and repeated
    give the estimate of the clean data, a silent topic is stale (the estimate is not fresh,
    its age grows) and the estimates come back when it resumes, a clock jumping back restarts
    the window."""
    cfg = _truck(80.0)
    stream = TruckStream(cfg, rate_hz=500, seed=3)
    clean, dirty = StrutMonitor(cfg), StrutMonitor(cfg)
    before = clean.update(0.5)
    assert not before.fresh and before.corners is None and before.reason.startswith("silent: /truck/")
    assert "no samples yet of /truck/suspension/fl/pressure" in before.reason
    rng = np.random.default_rng(0)
    for sec in range(12):
        index, rows = stream.advance_to((sec + 1) * 1000)
        t = index * 1e-3
        for j, name in enumerate(TRUCK_SIGNALS):
            if name not in clean.signals:
                continue
            clean.add(name, t, rows[:, j], received_s=sec + 1.0)
            v = rows[:, j].copy()
            if name == "pressure_fl":
                v[::97] = np.nan
                v[5] = 1e12
            order = rng.permutation(t.size)  # disorder inside the second, and a repeated sample
            dirty.add(name, np.r_[t[order], t[:1]], np.r_[v[order], v[:1]], received_s=sec + 1.0)
        a, b = clean.update(sec + 1.0), dirty.update(sec + 1.0)
    assert a.fresh and b.fresh and a.corners is not None and b.corners is not None
    for ca, cb in zip(a.corners, b.corners):
        assert cb.charge_pv_j.value == pytest.approx(ca.charge_pv_j.value, rel=2e-3)
        assert abs(cb.charge_pv_j.value - ca.charge_pv_j.value) < 3 * ca.charge_pv_j.std
    assert b.events["pressure_fl: non-finite value"] == 12 * (len(range(0, 500, 97)) + 1)  # the repeat of sample 0 too
    assert b.events["pressure_fl: value outside [1000, 1e+08]"] == 12

    # pressure_rl silent for 10 s (the other topics go on)
    m = clean
    states = []
    for sec in range(12, 40):
        index, rows = stream.advance_to((sec + 1) * 1000)
        for j, name in enumerate(TRUCK_SIGNALS):
            if name in m.signals and not (name == "pressure_rl" and 15 <= sec < 25):
                m.add(name, index * 1e-3, rows[:, j], received_s=sec + 1.0)
        states.append((sec + 1, m.update(sec + 1.0)))
    silent = [e for t, e in states if 18 <= t <= 25]
    assert all(not e.fresh and "/truck/suspension/rl/pressure" in e.stale for e in silent)
    assert [e.data_age_s for e in silent] == sorted(e.data_age_s for e in silent) and silent[-1].data_age_s > 5
    assert all(e.corners is not None for e in silent), "the last estimate stays, marked not fresh"
    back = [t for t, e in states if t > 25 and e.fresh]
    assert back and back[0] <= 25 + cfg.run.step_s + MonitorOptions().min_window_s + 2, back

    # the telemetry's clock jumps back by 1000 s
    for sec in range(40, 52):
        index, rows = stream.advance_to((sec + 1) * 1000)
        for j, name in enumerate(TRUCK_SIGNALS):
            if name in m.signals:
                m.add(name, index * 1e-3 - 1000.0, rows[:, j], received_s=sec + 1.0)
        e = m.update(sec + 1.0)
    assert m.events["pressure_fl: clock jumped back (buffer restarted)"] == 1
    assert e.fresh and e.corners is not None and e.window_end_s < 0 and all(c.level == OK for c in e.corners)


def test_over_a_whole_log_the_monitor_equals_hp_identify(tmp_path: Path) -> None:
    """The same methods on the same samples: a 20 s log through hp-identify (strut and body
    level) and through the monitor with a window longer than the log give the same numbers."""
    cfg = _truck(20.0)
    leaky = dataclasses.replace(cfg, design=design_at(cfg.design, [StrutFault("fr", "leak", 0.0, 1.0, 0.8)], 1.0))
    stream = TruckStream(leaky, rate_hz=500, seed=5, calibration=cfg)
    index, rows = stream.advance_to(stream.samples)
    stamps_ns = 1_700_000_000 * 10**9 + index * 1_000_000
    log = TruckLog(cfg, stream.road, rate_hz=500.0)
    for j, name in enumerate(TRUCK_SIGNALS):
        log.time_ns[name], log.value[name] = stamps_ns, rows[:, j]
    path = write_mcap(log, tmp_path / "truck.mcap")
    ident = identify(path, config=cfg, options=IdentifyOptions(output_error=False))
    monitor = StrutMonitor(cfg, options=MonitorOptions(window_s=60.0, min_window_s=5.0, confirm_updates=1))
    for j, name in enumerate(TRUCK_SIGNALS):
        if name in monitor.signals:
            monitor.add(name, stamps_ns * 1e-9, rows[:, j], received_s=1.0)
    est = monitor.update(1.0)
    assert est.fresh and est.corners is not None and est.sprung_mass_kg is not None and ident.damping is not None
    for i, c in enumerate(est.corners):
        assert c.charge_pv_j.value == pytest.approx(ident.struts[i].charge_pv_j.value, rel=1e-9)
        assert c.charge_pv_j.std == pytest.approx(ident.struts[i].charge_pv_j.std, rel=1e-6)
        assert c.static_pressure_pa.value == pytest.approx(ident.struts[i].static_pressure_pa.value, rel=1e-9)
        assert c.orifice_diameter_m is not None
        assert c.orifice_diameter_m.value == pytest.approx(ident.damping.orifice_m[i].value, rel=1e-9)
    assert est.sprung_mass_kg.value == pytest.approx(ident.sprung_mass.value, rel=1e-9)
    assert [c.level for c in est.corners] == [OK, WARN, OK, OK], "FR at -20 %: WARN (confirmed by one update here)"


def test_a_window_that_does_not_determine_the_damping_keeps_the_last_orifice_verdict_for_a_while(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """From the window of 16 s on the heave fit runs off (as it does when the window's motion does not
    determine the damping): each corner keeps its last orifice verdict and diameter, saying
    their age, for ``orifice_hold_s``; after that the orifice is not assessed (WARN with the
    reason), never a silent OK. Any other failure of the heave fit is not held."""
    import hp_ident.monitor as monitor_module

    real = monitor_module.body_level
    runs_off = "the heave equation's fit diverged (orifice diameters 5, 5, 7e+03, 5 mm, nominal within a factor 10): " \
               "the window's motion does not determine the damping"
    from hp_ident.fits import UndeterminedDamping

    state: dict[str, Any] = {"t": 0.0, "why": UndeterminedDamping(runs_off)}

    def body_level(*args: Any, **kwargs: Any) -> Any:
        if state["t"] >= 15.0:
            raise state["why"]
        return real(*args, **kwargs)

    monkeypatch.setattr(monitor_module, "body_level", body_level)
    cfg = _truck(40.0)
    monitor = StrutMonitor(cfg, options=MonitorOptions(orifice_hold_s=10.0))
    out = []
    for t, e in _feed(monitor, TruckStream(cfg, [], rate_hz=250, seed=2), range(30)):
        state["t"] = t
        if e.fresh:
            out.append((t, e))
    assessed = {t: e for t, e in out if t <= 15}
    last = assessed[max(assessed)]
    assert all(c.level == OK and c.verdict == "OK" for c in last.corners)
    held = [(t, e) for t, e in out if 16 <= t <= 25]
    gone = [(t, e) for t, e in out if t >= 27]
    assert held and gone
    for t, e in held:  # the verdict of 15 s stands, with the diameter then, and says its age
        for c, then in zip(e.corners, last.corners):
            assert c.level == OK and c.orifice_state == "ok" and c.orifice_diameter_m == then.orifice_diameter_m
            assert f"orifice as assessed {t - 15:.0f} s ago (this window's heave fit: the heave equation's fit diverged" \
                   in c.reason, c.reason
    for _, e in gone:  # held no longer: not assessed, WARN, with the reason
        for c in e.corners:
            assert c.level == WARN and c.orifice_state == "not assessed" and "does not determine the damping" in c.reason
            assert c.verdict.startswith("gas charge OK; orifice not assessed: no heave fit:"), c.verdict
    # a failure that is not the motion's (here: too few usable samples) is not held
    state.update(t=0.0, why=ValueError("80 usable samples for the heave equation (need at least 100)"))
    monitor = StrutMonitor(cfg, options=MonitorOptions(orifice_hold_s=10.0))
    late = []
    for t, e in _feed(monitor, TruckStream(cfg, [], rate_hz=250, seed=2), range(18)):
        state["t"] = t
        if e.fresh and t >= 16:
            late.append(e)
    assert late and all(c.level == WARN and c.orifice_state == "not assessed" for e in late for c in e.corners)
