"""Bad logs: a missing topic, a topic of the wrong type, NaNs, values out of range,
a truncated MCAP, stamps out of order, repeated messages, a clock jump, a CSV without data rows
or with its time in milliseconds: each is a clear error naming topic, time and value, or a
counted warning with a result that stays right; never a wrong answer without a word. A truck
standing still gives its static loads alone, saying why."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hp_ident.align import align
from hp_ident.cli import identify_main
from hp_ident.identify import identify
from hp_ident.logs import LogError, read_log
from hp_ident.synth import SensorModel, TruckLog, VirtualTruck, raw_series, truck_config, write_csv, write_mcap
from hp_ident.telemetry_map import TelemetryMap
from hp_sim.config import ConfigError, TwinConfig


@pytest.fixture(scope="module")
def truck() -> tuple[TwinConfig, VirtualTruck, tuple]:
    cfg = truck_config(TwinConfig.default(), duration_s=5.0, charge_loss={"fr": 0.35})
    vt = VirtualTruck(cfg, SensorModel(rate_hz=250.0, seed=3, drop_fraction=0.0))
    return cfg, vt, vt.truth()


def _log(truck: tuple) -> TruckLog:
    cfg, vt, truth = truck
    return vt.log(truth=truth)


def _copy(log: TruckLog, **changes: dict) -> TruckLog:
    out = TruckLog(log.config, log.road, dict(log.time_ns), dict(log.value), dict(log.index), log.rate_hz)
    for name, d in changes.items():
        getattr(out, name).update(d)
    return out


def _pv_fr(path: Path) -> float:
    return identify(path).struts[1].charge_pv_j.value


def test_missing_topic_is_an_error_naming_it_and_what_was_recorded(truck: tuple, tmp_path: Path) -> None:
    log = _log(truck)
    for sid in ("accel_z", "roll_rate", "pitch_rate"):
        del log.value[sid], log.time_ns[sid], log.index[sid]
    path = write_mcap(log, tmp_path / "no_imu.mcap")
    with pytest.raises(LogError, match=r"no topic '/truck/imu' for signal accel_z .*recorded: /truck/suspension/fl/pressure"):
        read_log(path)


def test_wrong_type_is_an_error_naming_topic_and_both_types(truck: tuple, tmp_path: Path) -> None:
    path = write_mcap(_log(truck), tmp_path / "log.mcap")
    bad_map = tmp_path / "map.yaml"
    bad_map.write_text("signals:\n  - {signal: accel_z, topic: /truck/suspension/fl/pressure, type: sensor_msgs/msg/Imu, "
                       "field: linear_acceleration.z}\n")
    with pytest.raises(LogError, match=r"topic '/truck/suspension/fl/pressure' has type sensor_msgs/msg/FluidPressure, "
                                       r"expected sensor_msgs/msg/Imu for signal accel_z"):
        read_log(path, TelemetryMap.load(bad_map))


def test_bad_map_entries_name_the_entry_and_the_allowed_values(tmp_path: Path) -> None:
    bad = tmp_path / "map.yaml"
    bad.write_text("signals:\n  - {signal: pressure, corner: fl, unit: mm}\n")
    with pytest.raises(ConfigError, match=r"signals\[0\]\.unit = 'mm' is invalid; allowed: a unit of pressure"):
        TelemetryMap.load(bad)
    bad.write_text("signals:\n  - {signal: stroke, corner: xl}\n")
    with pytest.raises(ConfigError, match=r"signals\[0\]\.corner = 'xl'.*one of fl, fr, rl, rr"):
        TelemetryMap.load(bad)


def test_a_few_nans_and_spikes_are_counted_and_skipped_many_are_an_error(truck: tuple, tmp_path: Path) -> None:
    clean = _log(truck)
    ref = _pv_fr(write_mcap(clean, tmp_path / "clean.mcap"))
    p = clean.value["pressure_fr"].copy()
    p[100:112] = np.nan  # 1 %
    p[500] = 0.0  # a dead reading: below the plausible range
    few = write_mcap(_copy(clean, value={"pressure_fr": p}), tmp_path / "few.mcap")
    al = align(read_log(few))
    kinds = {(i.signal, i.kind): i for i in al.issues}
    assert kinds[("pressure_fr", "nan")].count == 12 and kinds[("pressure_fr", "nan")].severity == "warning"
    assert abs(kinds[("pressure_fr", "nan")].first_time_s - 100 / 250) < 1e-3
    assert kinds[("pressure_fr", "out_of_range")].count == 1
    assert _pv_fr(few) == pytest.approx(ref, rel=2e-3)  # the result stays right
    p[1000:1150] = np.nan  # 13 %: too much to skip
    many = write_mcap(_copy(clean, value={"pressure_fr": p}), tmp_path / "many.mcap")
    with pytest.raises(LogError, match=r"/truck/suspension/fr/pressure: 162 of 1250 samples of pressure_fr are nan "
                                       r"\(first at t = 0\.400\d s, value nan\); at most 5% can be skipped"):
        identify(many)
    # the same through CSV: empty fields are missing samples
    csv = write_csv(_copy(clean, value={"pressure_fr": p}), tmp_path / "many.csv")
    with pytest.raises(LogError, match=r"many\.csv:p_fr_pa: 162 of 1250 samples of pressure_fr are nan"):
        identify(csv)


def test_stamps_out_of_order_and_repeats_are_counted_and_sorted_a_clock_jump_is_an_error(truck: tuple, tmp_path: Path) -> None:
    clean = _log(truck)
    ref = _pv_fr(write_mcap(clean, tmp_path / "clean.mcap"))
    t = clean.time_ns["pressure_fr"].copy()
    for k in range(50, 1200, 100):  # 12 pairs: the later sample's stamp arrives first
        t[k], t[k + 1] = t[k + 1], t[k]
    swapped = _copy(clean, time_ns={"pressure_fr": t})
    v = swapped.value["pressure_fr"].copy()
    for k in range(50, 1200, 100):
        v[k], v[k + 1] = v[k + 1], v[k]
    swapped.value["pressure_fr"] = v
    path = write_mcap(swapped, tmp_path / "swapped.mcap")
    issues = {(i.signal, i.kind): i for i in align(read_log(path)).issues}
    assert issues[("pressure_fr", "out_of_order")].count == 12
    assert _pv_fr(path) == pytest.approx(ref, rel=1e-9)  # sorted back: the very same samples
    # a message recorded twice: the repeat is counted and dropped
    idx = np.sort(np.concatenate([np.arange(1250), [300, 301, 302]]))
    dup = _copy(clean, time_ns={"pressure_fr": clean.time_ns["pressure_fr"][idx]}, value={"pressure_fr": clean.value["pressure_fr"][idx]},
                index={"pressure_fr": clean.index["pressure_fr"][idx]})
    issues = {(i.signal, i.kind): i for i in align(read_log(write_mcap(dup, tmp_path / "dup.mcap"))).issues}
    assert issues[("pressure_fr", "duplicate")].count == 3
    # the stamp clock jumps back 3 s: no sorting can mend that
    jump = clean.time_ns["pressure_fr"].copy()
    jump[700:] -= 3_000_000_000
    with pytest.raises(LogError, match=r"stamp of pressure_fr jumps back by 2\.99\d s at t = .*a clock reset"):
        identify(write_mcap(_copy(clean, time_ns={"pressure_fr": jump}), tmp_path / "jump.mcap"))


def test_truncated_mcap_is_refused_with_one_line_and_exit_2(truck: tuple, tmp_path: Path,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    path = write_mcap(_log(truck), tmp_path / "log.mcap")
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    assert identify_main([str(cut), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "cut.mcap" in err and "truncated" in err, err
    assert not (tmp_path / "out").exists()
    assert identify_main([str(tmp_path / "nothing.mcap"), "--out", str(tmp_path / "out")]) == 2
    assert "error: " in (err := capsys.readouterr().err) and "no such log" in err


def test_a_csv_with_only_its_header_is_refused_naming_the_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    header = tmp_path / "header.csv"
    header.write_text("time_s,p_fl_pa,p_fr_pa,p_rl_pa,p_rr_pa,y_fl_m,y_fr_m,y_rl_m,y_rr_m,imu_az_m_s2,imu_wx_rad_s,imu_wy_rad_s\n")
    assert identify_main([str(header), "--out", str(tmp_path / "out")]) == 2
    captured = capsys.readouterr()
    assert captured.err == f"hp-identify: error: {header}: no data rows, only the header line\n", captured.err
    assert captured.out == "" and not (tmp_path / "out").exists()


def test_a_csv_whose_time_is_in_milliseconds_is_refused_in_one_line(truck: tuple, tmp_path: Path,
                                                                    capsys: pytest.CaptureFixture[str]) -> None:
    lines = write_csv(_log(truck), tmp_path / "s.csv").read_text().splitlines()
    ms = tmp_path / "ms.csv"
    ms.write_text("\n".join([lines[0]] + [f"{float(t) * 1e3:.6f},{rest}" for t, rest in (r.split(",", 1) for r in lines[1:])]))
    assert identify_main([str(ms), "--out", str(tmp_path / "out")]) == 2
    captured = capsys.readouterr()
    assert captured.err == ("hp-identify: error: ms.csv: time_s: median sample period 4 s (0.25 Hz): a truck's telemetry "
                            "runs at >= 10 Hz; is time_s in milliseconds?\n"), captured.err
    assert captured.out == "" and not (tmp_path / "out").exists()


def test_a_slow_log_is_refused_naming_the_topic(truck: tuple, tmp_path: Path) -> None:
    log = _log(truck)
    every = np.arange(0, log.time_ns["accel_z"].size, 50)  # the IMU at 5 Hz
    slow = _copy(log, **{k: {s: getattr(log, k)[s][every] for s in ("accel_z", "roll_rate", "pitch_rate")}
                         for k in ("time_ns", "value", "index")})
    with pytest.raises(LogError, match=r"^/truck/imu: median sample period 0\.2 s \(5 Hz\): a truck's telemetry runs at "
                                       r">= 10 Hz; a log this slow cannot show the struts' motion$"):
        identify(write_mcap(slow, tmp_path / "slow.mcap"))


def _standing(truck: tuple) -> TruckLog:
    """The truck of ``truck`` standing still: every signal its first true value plus sensor noise."""
    cfg, vt, (t, road, true) = truck
    return vt.log(truth=(t, road, np.repeat(true[:1], t.size, axis=0)))


def test_a_truck_standing_still_gives_its_static_loads_and_says_nothing_else_is_identifiable(
        truck: tuple, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg, _, (_, _, true) = truck
    out = tmp_path / "out"
    assert identify_main([str(write_csv(_standing(truck), tmp_path / "still.csv")), "--out", str(out), "--no-figures",
                          "--speed-m-s", "10"]) == 0
    captured = capsys.readouterr()
    lines = captured.out.splitlines()
    assert captured.err == ""
    assert lines[0].startswith("hp-identify: no motion in the log: at no corner does the pressure follow the stroke "
                               "(a straight line explains at most "), lines[0]
    assert lines[0].endswith("mm, sensor noise): nothing to identify beyond the static loads; p_a V_a and D_d not "
                             "identifiable, no verdicts"), lines[0]
    assert [ln.split()[0] for ln in lines[1:5]] == ["fl", "fr", "rl", "rr"] and "static pressure" in lines[1]
    assert lines[5].startswith("sprung mass ") and not any("FAULT" in ln or " ok " in ln for ln in lines)
    assert sorted(p.name for p in out.iterdir()) == ["identification.json", "report.md"]  # no struts to simulate
    result = json.loads((out / "identification.json").read_text())
    assert result["no_motion"] == lines[0].removeprefix("hp-identify: ").split("; p_a V_a")[0]
    assert result["verdicts"] == [] and result["road_roughness"] is None
    assert result["methods"] == {"static_loads": True, "strut_level": False, "body_level": False, "output_error": False}
    area = cfg.strut.piston_area_m2
    for i, c in enumerate(("fl", "fr", "rl", "rr")):
        corner = result["corners"][c]
        assert corner["charge_pv_j"] is None and corner["orifice_diameter_m"] is None
        pb = corner["static_pressure_pa"]
        assert abs(pb["value"] - true[0, i]) < 4 * pb["std"] and pb["std"] < 2e3  # 20 kPa noise over 1250 samples
        assert corner["static_load_n"]["value"] == pytest.approx(pb["value"] * area, rel=1e-12)
    mass = result["vehicle"]["sprung_mass_kg"]
    assert abs(mass["value"] - cfg.vehicle.sprung_mass_kg) < 4 * mass["std"] + 0.02 * cfg.vehicle.sprung_mass_kg
    assert "not identifiable" in (out / "report.md").read_text()


def test_one_stroke_sensor_that_shows_no_motion_on_a_moving_truck_is_an_error_naming_its_corner(
        truck: tuple, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    log = _log(truck)
    still = _standing(truck)
    stuck = write_mcap(_copy(log, value={"stroke_rl": still.value["stroke_rl"]}), tmp_path / "stuck.mcap")
    assert identify_main([str(stuck), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and err.startswith("hp-identify: error: strut-level fit: rl: the pressure does not "
                                                         "follow the stroke (a straight line explains "), err
    assert "no motion beyond sensor noise" in err


@pytest.mark.filterwarnings("error::RuntimeWarning")
def test_an_imu_upside_down_or_in_g_gives_no_damping_and_says_the_fit_diverged(truck: tuple) -> None:
    """The heave equation with the body's acceleration flipped (an IMU mounted upside down) or
    in g instead of m/s^2 has no physical orifice: the fit runs off to diameters of metres. That
    is a ValueError naming them (the monitor reports "no heave fit: ..."), never an estimate
    with a NaN or infinite interval and never an overflow warning."""
    from hp_ident.fits import ORIFICE_FIT_RANGE, fit_damping
    from hp_sim.config import CORNER_KEYS

    cfg, vt, truth = truck
    al = align(raw_series(vt.log(truth=truth, sensors=SensorModel(seed=5))))
    P, okp = al.stack([f"pressure_{c}" for c in CORNER_KEYS])
    Y, oky = al.stack([f"stroke_{c}" for c in CORNER_KEYS])
    ok = okp & oky & al.valid["accel_z"]
    d0 = np.array([s.orifice_diameter_m for s in cfg.design.struts])
    mass = float(np.sum(cfg.vehicle.static_strut_load_n())) / cfg.vehicle.gravity_m_s2
    accel = al.values["accel_z"]
    good = fit_damping(P, Y, accel, ok, al.rate_hz, mass, cfg.strut, d0)
    for e, d in zip(good.orifice_m, d0):  # the same window, right side up: each diameter within 4 sigma + 1 %
        assert abs(e.value - d) < 4 * e.std + 0.01 * d, (e, d)
    for slip in (-accel, accel / cfg.vehicle.gravity_m_s2):
        with pytest.raises(ValueError, match=rf"heave equation's fit diverged \(orifice diameters .* mm, nominal within a "
                                             rf"factor {ORIFICE_FIT_RANGE:g}\)"):
            fit_damping(P, Y, slip, ok, al.rate_hz, mass, cfg.strut, d0)
