"""hp-identify on trucks whose struts do what real ones do (the virtual truck, noise on): the
gas at another temperature than 20 C, stroke sensors zeroed at the calibration ride height, seal
friction. A strut 22 % low at 60 C is flagged (uncorrected it looks 11 % low: not flagged); a
healthy truck at -35 C is not (uncorrected all four look 19 % low); the same logs without the
temperature topics give the uncorrected verdicts and say so, on the verdict line and in the
report; a 30 % leak read with stroke_zero: calibration reports its sag within 10 %, and the
diagonal load skew it causes; with 3 kN of seal friction on every strut p_a V_a is within 2 %
and D_d within 10 % with and without the road, and the verdicts are right. The telemetry pieces
too: the map's stroke_zero and temperature units, the CSV form's temperature columns, the
Temperature message's CDR. ``-s`` prints the numbers."""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hp_ident.cli import identify_main
from hp_ident.identify import Identification, IdentifyOptions, identify
from hp_ident.logs import read_log
from hp_ident.outputs import write_outputs
from hp_ident.sensor_cdr import decode_columns, encode_temperature
from hp_ident.synth import SensorModel, VirtualTruck, truck_config, write_csv, write_mcap, write_road_csv
from hp_ident.telemetry_map import TelemetryMap
from hp_sim.config import CORNER_KEYS, ConfigError, TwinConfig
from hp_sim.faults import GasTemperature
from hp_sim.virtual_truck import TRUCK_SIGNALS

BASE = TwinConfig.default()
NOMINAL_PV_J = 5.0e6 * 4.5e-3
NOT_CORRECTED = "not temperature-corrected (assumed 20 C)"


def _log(tmp: Path, name: str, *, temperature_c: float = 20.0, temperature_topics: bool = True, duration_s: float = 10.0,
         road_seed: int = 3, form: str = "mcap", **changes: Any) -> tuple[TwinConfig, VirtualTruck, Path, Path]:
    """A virtual truck's log (its stroke sensors calibrated on the nominal truck) and its road."""
    cfg = truck_config(BASE, duration_s=duration_s, road_seed=road_seed, **changes)
    temps = (GasTemperature(temperature_c),) if temperature_c != 20.0 else ()
    sensors = SensorModel(seed=road_seed, temperature_rate_hz=1.0 if temperature_topics else 0.0)
    truck = VirtualTruck(cfg, sensors, temperatures=temps, calibration=dataclasses.replace(BASE, run=cfg.run))
    log = truck.log()
    path = tmp / f"{name}.{form}"
    (write_mcap if form == "mcap" else write_csv)(log, path)
    return cfg, truck, path, write_road_csv(log, tmp / f"{name}_road.csv")


def _charges(ident: Identification) -> tuple[np.ndarray, np.ndarray]:
    """(charges at 20 C, as measured) relative to nominal, minus 1."""
    ref, _ = ident.charge_pv_ref
    measured, _ = ident.charge_pv
    return (np.array([e.value for e in ref]) / NOMINAL_PV_J - 1.0, np.array([e.value for e in measured]) / NOMINAL_PV_J - 1.0)


def _low(ident: Identification) -> set[str]:
    return {v.corner for v in ident.verdicts if v.check == "low gas charge" and v.fault}


def test_a_strut_22_percent_low_at_60_c_is_flagged_and_uncorrected_it_would_look_11_percent_low(tmp_path: Path) -> None:
    _, _, with_t, _ = _log(tmp_path, "hot", temperature_c=60.0, charge_loss={"rl": 0.22})
    _, _, without, _ = _log(tmp_path, "hot_no_t", temperature_c=60.0, temperature_topics=False, charge_loss={"rl": 0.22})
    a, b = identify(with_t), identify(without)
    ref, measured = _charges(a)
    uncorrected, _ = _charges(b)
    print(f"\n22 % low at 60 C: at 20 C {np.round(100 * ref, 2)} %; as measured {np.round(100 * measured, 2)} %; "
          f"without temperatures {np.round(100 * uncorrected, 2)} %")
    assert _low(a) == {"rl"} and abs(ref[2] + 0.22) < 0.01 and np.all(np.abs(ref[[0, 1, 3]]) < 0.01)
    assert [s.gas_temperature_k for s in a.struts] == pytest.approx([333.15] * 4, abs=0.3)
    assert abs(uncorrected[2] + 0.114) < 0.01 and _low(b) == set(), "uncorrected it looks about 11 % low: not flagged"
    assert np.all(np.abs(uncorrected[[0, 1, 3]] - 0.1365) < 0.01), "uncorrected the healthy struts look 14 % over"
    rl = next(v for v in a.verdicts if v.corner == "rl" and v.check == "low gas charge")
    assert re.search(r"FAULT estimate at 20\.0 C \(gas at (59\.\d|60\.\d) C\) 17\d\d\d J", rl.line()), rl.line()
    assert all(NOT_CORRECTED in v.line() for v in b.verdicts if v.check == "low gas charge")


def test_a_healthy_truck_at_minus_35_c_is_not_flagged_and_without_temperatures_says_it_is_not_corrected(
        tmp_path: Path) -> None:
    _, _, with_t, _ = _log(tmp_path, "cold", temperature_c=-35.0)
    _, _, without, _ = _log(tmp_path, "cold_no_t", temperature_c=-35.0, temperature_topics=False)
    a, b = identify(with_t), identify(without)
    ref, _ = _charges(a)
    uncorrected, _ = _charges(b)
    print(f"\nhealthy at -35 C: at 20 C {np.round(100 * ref, 2)} %; without temperatures {np.round(100 * uncorrected, 2)} %")
    assert _low(a) == set() and np.all(np.abs(ref) < 0.01)
    assert np.all(np.abs(uncorrected + 0.1876) < 0.01) and _low(b) == set(CORNER_KEYS), "all four look 19 % low"
    lines = [v.line() for v in b.verdicts if v.check == "low gas charge"]
    assert all(NOT_CORRECTED in line for line in lines), lines
    out = write_outputs(b, tmp_path / "out_b", figures=False)
    report = out["report"].read_text()
    summary = json.loads(out["json"].read_text())
    assert NOT_CORRECTED in report and "## Model assumptions" in report
    assert all(summary["corners"][c]["temperature_corrected"] is False for c in CORNER_KEYS)
    assert all(summary["corners"][c]["temperature_note"] == NOT_CORRECTED for c in CORNER_KEYS)
    gas = next(x for x in summary["assumptions"] if x["assumption"] == "gas temperature")
    assert "not temperature-corrected" in gas["assumed"]
    summary_a = json.loads(write_outputs(a, tmp_path / "out_a", figures=False)["json"].read_text())
    fl = summary_a["corners"]["fl"]
    assert fl["temperature_corrected"] is True and fl["gas_temperature_c"] == pytest.approx(-35.0, abs=0.3)
    assert fl["charge_pv_20c_j"]["value"] == pytest.approx(NOMINAL_PV_J, rel=0.01)
    assert fl["charge_pv_j"]["value"] == pytest.approx(NOMINAL_PV_J * 238.15 / 293.15, rel=0.01)
    assert fl["charge_pv_20c_j"]["reference_temperature_c"] == 20.0
    assert {x["assumption"] for x in summary_a["assumptions"]} >= {"seal friction", "gas temperature",
                                                                   "tyre stiffness and unsprung masses", "stroke zero",
                                                                   "static load split"}


def test_a_30_percent_leak_read_from_the_calibration_reports_its_sag_within_10_percent(tmp_path: Path) -> None:
    """The sag against the virtual truck's own static equilibrium (four struts: the leaking one
    sheds load onto the other diagonal, so it sinks less than if it carried its share); the
    diagonal load skew is what the identified charges give; read as if zeroed at each strut's
    static point the same log's static loads are off."""
    cfg, truck, path, _ = _log(tmp_path, "leak", charge_loss={"rl": 0.30})
    stream = truck.stream()
    truth = stream.static_now()
    ident = identify(path)
    assert ident.load_skew is not None
    sag = np.array([s.stroke_offset_m.value for s in ident.struts if s.stroke_offset_m is not None])
    sag_std = np.array([s.stroke_offset_m.std for s in ident.struts if s.stroke_offset_m is not None])
    print(f"\nsag {np.round(1e3 * sag, 2)} mm ± {np.round(1.96e3 * sag_std, 2)} (truth {np.round(1e3 * truth.stroke_m, 2)}); "
          f"skew {100 * ident.load_skew.value:+.2f} % (truth {100 * truth.diagonal_skew:+.2f} %, "
          f"the charges give {100 * (ident.predicted_skew or 0):+.2f} %)")
    assert sag[2] == pytest.approx(truth.stroke_m[2], rel=0.10)
    assert np.all(np.abs(sag - truth.stroke_m) < 2e-3)
    assert ident.load_skew.value == pytest.approx(truth.diagonal_skew, abs=0.005)
    assert ident.predicted_skew is not None and abs(ident.predicted_skew - truth.diagonal_skew) < 0.005
    loads = np.array([s.static_pressure_pa.value for s in ident.struts]) * cfg.strut.piston_area_m2
    np.testing.assert_allclose(loads, truth.loads_n, rtol=0.01)
    assert _low(ident) == {"rl"}
    rl = next(v for v in ident.verdicts if v.corner == "rl" and v.check == "low gas charge")
    assert "sag +4" in rl.evidence and "RL's diagonal is the lighter one" in rl.evidence, rl.evidence
    static = identify(path, options=IdentifyOptions(stroke_zero="static"))
    mass_error = static.sprung_mass.value / cfg.vehicle.sprung_mass_kg - 1.0
    print(f"read with stroke_zero: static, the sprung mass is {100 * mass_error:+.1f} % off, "
          f"{len(static.doubts)} corners cannot tell")
    assert abs(mass_error) > 0.02 or static.doubts, "the wrong zero shows"


@pytest.mark.parametrize("road", [False, True], ids=["road-free", "road known"])
def test_3_kn_of_seal_friction_on_every_strut_keeps_the_charge_within_2_and_the_orifice_within_10_percent(
        tmp_path: Path, road: bool) -> None:
    friction = {c: 3000.0 for c in CORNER_KEYS}
    cfg, _, path, road_csv = _log(tmp_path, "friction", seal_friction_n=friction, charge_loss={"rl": 0.30},
                                  orifice_m={"fr": 3.5e-3})
    ident = identify(path, road=road_csv if road else None, options=IdentifyOptions(budget=120))
    pv, pv_method = ident.charge_pv_ref
    d, d_method = ident.orifice
    assert d is not None and ident.damping is not None and ident.damping.friction_n is not None
    pv_true = np.array([s.charge_pressure_pa * s.gas_volume_m3 for s in cfg.design.struts])
    d_true = np.array([s.orifice_diameter_m for s in cfg.design.struts])
    pv_err = np.array([e.value for e in pv]) / pv_true - 1.0
    d_err = np.array([e.value for e in d]) / d_true - 1.0
    f_est = np.array([e.value for e in ident.damping.friction_n])
    print(f"\n3 kN friction ({'road known' if road else 'road-free'}; {pv_method}, {d_method}): p_a V_a "
          f"{np.round(100 * pv_err, 2)} %, D_d {np.round(100 * d_err, 2)} %, friction {np.round(f_est / 1e3, 2)} kN")
    assert np.all(np.abs(pv_err) < 0.02) and np.all(np.abs(d_err) < 0.10)
    assert ident.damping.friction_used and np.all(np.abs(f_est - 3000.0) < 600.0)
    faults = {(v.corner, v.check) for v in ident.verdicts if v.fault}
    assert faults == {("rl", "low gas charge"), ("fr", "orifice out of spec")}, [v.line() for v in ident.verdicts]
    friction_note = next(x for x in ident_assumptions(ident, tmp_path) if x["assumption"] == "seal friction")
    assert friction_note["checked"] and "estimated per corner at body level" in friction_note["assumed"]


def ident_assumptions(ident: Identification, tmp: Path) -> list[dict[str, Any]]:
    return json.loads(write_outputs(ident, tmp / "out", figures=False)["json"].read_text())["assumptions"]


def test_without_the_friction_fit_3_kn_biases_the_orifice_low(tmp_path: Path) -> None:
    """What the friction fit is for: taken as frictionless, the same log's orifices come out
    10-15 % small (a clogged orifice beside them is then missed or a healthy one flagged)."""
    friction = {c: 3000.0 for c in CORNER_KEYS}
    cfg, _, path, _ = _log(tmp_path, "friction", seal_friction_n=friction)
    ident = identify(path, options=IdentifyOptions(fit_friction=False))
    d, _ = ident.orifice
    assert d is not None
    d_err = np.array([e.value for e in d]) / 5.0e-3 - 1.0
    print(f"\nwithout the friction fit: D_d {np.round(100 * d_err, 1)} %")
    assert np.all(d_err < -0.05)


def test_the_telemetry_pieces_of_temperature_and_stroke_zero(tmp_path: Path) -> None:
    stack = tmp_path / "stack.yaml"
    stack.write_text("stroke_zero: static\nsignals:\n"
                     "  - {signal: temperature, corner: rl, topic: /gas/rl, type: std_msgs/msg/Float64, field: data, unit: F}\n")
    m = TelemetryMap.load(stack)
    assert m.stroke_zero == "static" and TelemetryMap.default().stroke_zero == "calibration"
    spec = m.specs["temperature_rl"]
    assert 140.0 * spec.factor + spec.si_offset == pytest.approx(333.15)  # 140 F = 60 C
    default = TelemetryMap.default().specs["temperature_fl"]
    assert (default.topic, default.type_name, default.unit) == ("truck/suspension/fl/temperature",
                                                                "sensor_msgs/msg/Temperature", "C")
    assert 20.0 * default.factor + default.si_offset == pytest.approx(293.15)
    for text, field in (("stroke_zero: nominal\nsignals: []\n", "stroke_zero"), ("zero: static\nsignals: []\n", "zero"),
                        ("signals:\n  - {signal: temperature, corner: fl, unit: bar}\n", "unit")):
        bad = tmp_path / "bad.yaml"
        bad.write_text(text)
        with pytest.raises(ConfigError, match=field):
            TelemetryMap.load(bad)
    cols = decode_columns("sensor_msgs/msg/Temperature", [encode_temperature(1_000_000_123, "strut_fl", 61.5, 0.04)])
    assert cols["temperature"][0] == 61.5 and cols["variance"][0] == 0.04 and cols["header.stamp_ns"][0] == 1_000_000_123
    # the CSV form: temp_*_c columns (Celsius), at their own rate, read as kelvin; a log without them has none
    _, _, csv_path, _ = _log(tmp_path, "csv", temperature_c=45.0, form="csv", duration_s=4.0)
    header = csv_path.read_text().splitlines()[0]
    assert header.endswith("temp_fl_c,temp_fr_c,temp_rl_c,temp_rr_c")
    raw = read_log(csv_path)
    assert raw["temperature_rr"].value.mean() == pytest.approx(318.15, abs=0.3) and raw["temperature_rr"].time_s.size == 4
    _, _, plain, _ = _log(tmp_path, "plain", temperature_topics=False, duration_s=4.0)
    assert not any(k.startswith("temperature") for k in read_log(plain))
    assert TRUCK_SIGNALS[-4:] == tuple(f"temperature_{c}" for c in CORNER_KEYS)


def test_hp_identify_refers_to_another_temperature_and_names_bad_ones(tmp_path: Path, capsys: Any) -> None:
    _, _, path, _ = _log(tmp_path, "cli", temperature_c=60.0, duration_s=6.0)
    assert identify_main([str(path), "--out", str(tmp_path / "o"), "--no-figures", "--reference-temperature-c", "60"]) == 0
    out = capsys.readouterr().out
    assert re.search(r"estimate at 60\.0 C \(gas at (59\.\d|60\.\d) C\)", out), out
    summary = json.loads((tmp_path / "o" / "identification.json").read_text())
    ref = summary["corners"]["fl"]["charge_pv_20c_j"]
    assert ref["reference_temperature_c"] == 60.0 and ref["value"] == pytest.approx(NOMINAL_PV_J * 333.15 / 293.15, rel=0.01)
    assert identify_main([str(path), "--out", str(tmp_path / "p"), "--reference-temperature-c", "200"]) == 2
    assert "--reference-temperature-c = 200.0 is invalid; allowed: a temperature in [-60, 150] C" in capsys.readouterr().err
