"""Shift-long logs in windows: a truck loaded, dumped and loaded again, its gas warmed by 20 K in
the middle (the same gas mass: p_a V_a up by 313.15 / 293.15), written as BLF through the
project's DBC (with the gas temperatures) and as the convention's MCAP (without): the windows
find both haul cycles and their payloads, the charge at 20 C stays the truth through the
warming where the log has the temperature, and ``hp-identify --window-s`` reports it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hp_ident.align import AlignedLog
from hp_ident.can_decode import FrameBatch
from hp_ident.can_logs import write_frames
from hp_ident.cli import identify_main
from hp_ident.logs import can_decoder
from hp_ident.shift import LOAD_MARGIN_S, identify_shift, iter_chunks, iter_windows, steady_parts
from hp_ident.synth import ORIGIN_NS, SensorModel, TruckLog, VirtualTruck, can_frames, truck_config, write_mcap
from hp_sim.config import CORNER_KEYS, TwinConfig
from hp_sim.faults import GasTemperature

SEGMENT_S = 40.0
#: (sprung mass [kg], gas temperature [K]) of the three segments
SEGMENTS = ((51_200.0, 293.15), (31_200.0, 313.15), (51_200.0, 293.15))
NOMINAL_PV = 5.0e6 * 4.5e-3


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    tmp = tmp_path_factory.mktemp("shift")
    dec = can_decoder(None)
    parts: list[TruckLog] = []
    frames = []
    for k, (mass, temp) in enumerate(SEGMENTS):
        cfg = truck_config(TwinConfig.default(), duration_s=SEGMENT_S, sprung_mass_kg=mass, road_seed=k)
        sensors = SensorModel(rate_hz=250.0, seed=k, drop_fraction=0.0, temperature_rate_hz=0.0, temperature_noise_k=0.05)
        log = VirtualTruck(cfg, sensors, temperatures=(GasTemperature(temp - 273.15),)).log()  # the same gas, warmer
        shift_ns = int(k * SEGMENT_S * 1e9)
        log.time_ns = {sid: t + shift_ns for sid, t in log.time_ns.items()}
        log.index = {sid: i + int(k * SEGMENT_S * 250) for sid, i in log.index.items()}
        parts.append(log)
        frames.append(can_frames(log, dec.db, dec.telemetry))
    blf = write_frames(FrameBatch.concat(frames), tmp / "shift.blf")
    whole = TruckLog(parts[0].config, parts[0].road, rate_hz=250.0)
    for sid in parts[0].value:
        whole.time_ns[sid] = np.concatenate([p.time_ns[sid] for p in parts])
        whole.value[sid] = np.concatenate([p.value[sid] for p in parts])
        whole.index[sid] = np.concatenate([p.index[sid] for p in parts])
    assert whole.time_ns["accel_z"][0] == ORIGIN_NS
    return blf, write_mcap(whole, tmp / "shift.mcap")


def test_windows_find_the_haul_cycles_and_the_charge_at_20c_through_a_warming(logs: tuple[Path, Path]) -> None:
    blf, mcap = logs
    report = identify_shift(blf, window_s=20.0)
    assert len(report.windows) == 6
    assert [round(w.start_s) for w in report.windows] == [0, 20, 40, 60, 80, 100]
    temps = [w.gas_temperature_k for w in report.windows]
    assert all(t is not None for t in temps)
    assert abs(temps[2][0] - 313.15) < 0.01 and abs(temps[0][0] - 293.15) < 0.01  # type: ignore[index]
    for w in report.windows:
        assert w.charge_pv_20c_j is not None
        for e in w.charge_pv_20c_j:  # the truth at 20 C, within the interval, warm or not
            assert abs(e.value - NOMINAL_PV) < 1.96 * e.std + 1e-3 * NOMINAL_PV, (w.start_s, e)
    assert len(report.cycles) == 2
    for cycle in report.cycles:
        assert abs(cycle["payload_kg"] - 20_000.0) < 300.0, cycle
    for c in CORNER_KEYS:  # no leak: no drift beyond the noise of six windows over two minutes
        assert abs(report.charge_drift[c]["percent_per_h"]) < 10.0, report.charge_drift[c]
    # the same log without temperatures: the charge of the warm windows is off by the warming, and it says so
    plain = identify_shift(mcap, window_s=20.0)
    assert any("assumes the gas at 20 C" in n for n in plain.notes)
    warm = plain.windows[2].charge_pv_20c_j
    assert warm is not None and abs(warm[0].value / NOMINAL_PV - 313.15 / 293.15) < 0.01
    assert [c["payload_kg"] // 1000 for c in plain.cycles] == [c["payload_kg"] // 1000 for c in report.cycles]


def test_windows_hold_a_bounded_share_of_the_log(logs: tuple[Path, Path]) -> None:
    late: dict[str, int] = {}
    sizes = [max(t.size for t, _ in w.values()) for _, w in iter_windows(iter_chunks(logs[1]), 20.0, late)]
    assert len(sizes) == 6 and max(sizes) <= 20.0 * 250 + 5 and not late


def test_hp_identify_with_windows_prints_the_drift_and_writes_shift_json(logs: tuple[Path, Path], tmp_path: Path,
                                                                         capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    assert identify_main([str(logs[0]), "--window-s", "20", "--out", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert any(ln.startswith("shift: 6 windows of 20 s over 0.03 h") for ln in lines), lines
    assert sum(ln.startswith("haul cycle ") for ln in lines) == 2
    assert [ln.split()[0] for ln in lines if " charge at 20 C: " in ln] == list(CORNER_KEYS)
    data = json.loads((out / "shift.json").read_text())
    assert len(data["windows"]) == 6 and len(data["haul_cycles"]) == 2
    assert identify_main([str(logs[0]), "--window-s", "5", "--out", str(out)]) == 2
    assert "--window-s = 5.0 is invalid; allowed: [10, 3600] s" in capsys.readouterr().err


LEAK_PER_H = 0.2  # RL's charge lost an hour: 2 % over the six minutes


@pytest.fixture(scope="module")
def hauling(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Six minutes of hauling at 100 Hz (loaded 100 s, dumped 70 s, ...), RL leaking, the
    stroke sensors zeroed once: loads that change inside the windows of 30 s at 100, 170, 340 s."""
    from shift_support import write_hauling_logs

    mcap = tmp_path_factory.mktemp("hauling") / "hauling.mcap"
    write_hauling_logs(360.0, 100.0, mcap, leak_per_h=LEAK_PER_H, loaded_s=100.0, dumped_s=70.0)
    return mcap


@pytest.mark.slow(seconds=12)
def test_a_leak_over_a_hauling_shift_is_its_drift_whatever_the_load_does(hauling: Path) -> None:
    report = identify_shift(hauling, window_s=30.0)
    assert len(report.windows) == 12
    assert "3 windows held a load change (a shovel pass, the dump): each fitted over its longest steady part" in report.lines()
    split = [round(w.start_s) for w in report.windows if "the load changed within the window" in w.note]
    assert [s // 30 * 30 for s in split] == [90, 150, 330], [(w.start_s, w.note) for w in report.windows]
    for w in report.windows:  # every window, the split ones too, at the charge RL had then
        assert w.charge_pv_20c_j is not None, w.note
        mid_h = 0.5 * (w.start_s + w.end_s) / 3600.0
        for c, e in zip(CORNER_KEYS, w.charge_pv_20c_j):
            truth = NOMINAL_PV * (1.0 - LEAK_PER_H * mid_h if c == "rl" else 1.0)
            assert abs(e.value - truth) < 4.0 * e.std + 1e-3 * truth, (w.start_s, c, e, truth)
    rl = report.charge_drift["rl"]
    truth_per_h = -100.0 * LEAK_PER_H * NOMINAL_PV / rl["mean_j"]  # the slope over the mean level
    assert rl["low_percent_per_h"] <= truth_per_h <= rl["high_percent_per_h"], rl
    assert rl["high_percent_per_h"] - rl["low_percent_per_h"] < 0.3 * abs(truth_per_h), rl  # an interval that tells
    for c in ("fl", "fr", "rr"):
        d = report.charge_drift[c]
        assert d["low_percent_per_h"] <= 0.0 <= d["high_percent_per_h"] and abs(d["percent_per_h"]) < 2.0, (c, d)
    assert len(report.cycles) == 3, report.cycles  # loaded at 0, 170 and 340 s
    assert all(abs(c["payload_kg"] - 20_000.0) < 300.0 for c in report.cycles), report.cycles


def _pressures(level_pa: np.ndarray, rate_hz: float = 100.0, seed: int = 0) -> AlignedLog:
    """Four struts' pressures about ``level_pa`` (n,), with a ride's 1.5 Hz motion (±8 %) and noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(level_pa.size) / rate_hz
    values = {f"pressure_{c}": level_pa * (1.0 + 0.08 * np.sin(2 * np.pi * 1.5 * t + i)) + rng.normal(0.0, 5e4, t.size)
              for i, c in enumerate(CORNER_KEYS)}
    return AlignedLog(t, 0.0, values, {k: np.ones(t.size, bool) for k in values})


def test_steady_parts_split_a_window_where_the_load_steps_and_only_there() -> None:
    n, rate = 6000, 100.0
    assert steady_parts(_pressures(np.full(n, 1.0e7))) == [(0, n)]  # the ride's motion is no load change
    margin = int(LOAD_MARGIN_S * rate)
    dumped = np.where(np.arange(n) < 3000, 1.0e7, 0.61e7)  # the dump at 30 s: two parts of 28 s
    parts = steady_parts(_pressures(dumped))
    assert len(parts) == 2 and abs(parts[0][1] - (3000 - margin)) <= 10 and abs(parts[1][0] - (3000 + margin)) <= 10, parts
    late = np.where(np.arange(n) < 4000, 1.0e7, 0.61e7)  # at 40 s: the 18 s after it are too short (20 s)
    assert len(steady_parts(_pressures(late))) == 1
    passes = 1.0e7 * (1.0 + 0.1 * (np.arange(n) // 1500))  # a shovel pass every 15 s: 15 s steady parts, each too short
    assert steady_parts(_pressures(passes)) == []
    small = np.where(np.arange(n) < 3000, 1.0e7, 1.03e7)  # 3 %: below LOAD_STEP_FRACTION, one load
    assert steady_parts(_pressures(small)) == [(0, n)]
