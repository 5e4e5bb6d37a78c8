"""The strut monitor (hp_ident.monitor, offline, fed second by second as the node feeds it) on
a virtual truck whose gas warms from 20 to 60 C over 10 minutes of drive time: no flag; the
same warm-up with the rear-left strut leaking 30 % of its charge: flagged within 20 s (sim
time) of its charge at 20 C crossing -15 %, though the warming gas hides half the loss from
the charge as measured. The truck's sensors at 100 Hz, its gas temperatures at 1 Hz, its stroke
sensors zeroed at the calibration ride height; an update every 2 s (the node's
``update_period_s`` 2: half the CPU of the default). ``-s`` prints the delays."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest

from hp_ident.monitor import OK, WARN, StrutMonitor
from hp_sim.config import CORNER_KEYS, RunConfig, TwinConfig
from hp_sim.faults import GasTemperature, StrutFault
from hp_sim.virtual_truck import TRUCK_SIGNALS, TruckStream

DRIVE_S = 610
RATE_HZ = 100.0
WARMING = GasTemperature(20.0, 60.0, ramp_start_s=0.0, ramp_s=600.0)
#: RL loses 30 % of its (20 C) charge between 120 s and 360 s.
LEAK = StrutFault("rl", "leak", 120.0, 0.30 / 240.0, 0.70)
CROSS_WARN_S = 120.0 + 0.15 / LEAK.rate_per_s
UPDATE_S = 2


def _drive(faults: tuple[StrutFault, ...], seed: int) -> list[tuple[int, Any]]:
    cfg = TwinConfig.default()
    cfg = dataclasses.replace(cfg, run=RunConfig(step_s=1e-3, duration_s=float(DRIVE_S), warmup_s=0.0))
    stream = TruckStream(cfg, faults, rate_hz=RATE_HZ, seed=seed, temperatures=[WARMING])
    monitor = StrutMonitor(cfg)
    assert all(f"temperature_{c}" in monitor.signals for c in CORNER_KEYS)
    every = int(round(1.0 / cfg.run.step_s))  # the gas temperatures at 1 Hz
    out = []
    for sec in range(DRIVE_S):
        index, rows = stream.advance_to((sec + 1) * every)
        t = index * cfg.run.step_s
        slow = index % every == 0
        for j, name in enumerate(TRUCK_SIGNALS):
            if name.startswith("temperature"):
                monitor.add(name, t[slow], rows[slow, j], received_s=sec + 1.0)
            elif name in monitor.signals:
                monitor.add(name, t, rows[:, j], received_s=sec + 1.0)
        if (sec + 1) % UPDATE_S == 0:
            out.append((sec + 1, monitor.update(sec + 1.0)))
    return out


@pytest.mark.slow(seconds=55)
def test_a_truck_whose_gas_warms_from_20_to_60_c_raises_no_flag() -> None:
    run = [(t, e) for t, e in _drive((), seed=21) if e.fresh]
    assert len(run) >= (DRIVE_S - 12) // UPDATE_S
    levels = {c.level for _, e in run for c in e.corners}
    assert levels == {OK}, [(t, c.corner, c.verdict) for t, e in run for c in e.corners if c.level != OK][:5]
    last = run[-1][1].corners
    ref = np.array([c.charge_ref.value / c.charge_pv_nominal_j - 1.0 for c in last])
    measured = np.array([c.charge_pv_j.value / c.charge_pv_nominal_j - 1.0 for c in last])
    temps = np.array([c.gas_temperature_k for c in last])
    print(f"\nwarm at the end ({np.round(temps - 273.15, 1)} C): charge at 20 C {np.round(100 * ref, 2)} %, "
          f"as measured {np.round(100 * measured, 2)} %")
    assert np.all(np.abs(ref) < 0.01) and np.all(np.abs(measured - 40.0 / 293.15) < 0.015)
    assert np.all(np.abs(temps - 333.15) < 0.6) and all(c.temperature_corrected for c in last)


@pytest.mark.slow(seconds=30)
def test_a_30_percent_leak_during_the_warm_up_is_flagged_in_time() -> None:
    run = [(t, e) for t, e in _drive((LEAK,), seed=22) if e.fresh]
    rl = [(t, e.corners[2]) for t, e in run]
    first_warn = next(t for t, c in rl if c.level >= WARN)
    measured_at_warn = next(c.charge_pv_j.value / c.charge_pv_nominal_j - 1.0 for t, c in rl if t == first_warn)
    print(f"\nRL flagged {first_warn - CROSS_WARN_S:+.1f} s (sim) after its charge at 20 C crossed -15 % (at "
          f"{CROSS_WARN_S:.0f} s); its charge as measured then {100 * measured_at_warn:+.1f} %")
    assert CROSS_WARN_S < first_warn <= CROSS_WARN_S + 20.0
    assert measured_at_warn > -0.15, "uncorrected, the warming gas would still hide the loss"
    assert all(c.level == OK for t, e in run for c in e.corners if c.corner != "rl")
    verdict = rl[-1][1].verdict
    assert verdict.startswith(("WARN: low gas charge at 20 C (-30 %)", "ERROR: low gas charge at 20 C (-30 %)")), verdict
