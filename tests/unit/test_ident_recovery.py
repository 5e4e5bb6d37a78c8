"""Identification recovers known struts from telemetry the simulator made: trucks with one
strut leaking, one orifice partly blocked, a lighter payload, and a healthy one; sensor noise,
late stamps and dropped messages; logs as a bare MCAP in the default convention, as CSV, and
through a non-default telemetry map. Tolerances:
sprung mass 2 %, p_b 1 %, p_a V_a 2 %, D_d 5 % (with the road known); every corner's verdict
right, none on the healthy truck. ``-s`` prints the numbers."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hp_ident.identify import Identification, IdentifyOptions, identify
from hp_ident.synth import SensorModel, VirtualTruck, truck_config, write_csv, write_mcap, write_road_csv
from hp_ident.telemetry_map import TelemetryMap
from hp_sim.config import CORNER_KEYS, TwinConfig

REPO = Path(__file__).resolve().parents[2]
OTHER_MAP = REPO / "ros2_ws/src/hp_ident/maps/other_stack.yaml"
DURATION_S = 10.0

CASES: dict[str, tuple[dict[str, Any], str, Path | None, set[tuple[str, str]]]] = {
    # name: (truck changes, log form, telemetry map, expected faults {(corner, check)})
    "healthy": ({}, "mcap", None, set()),
    "leak_rl_35pct": ({"charge_loss": {"rl": 0.35}}, "mcap", None, {("rl", "low gas charge")}),
    "orifice_fr_3.5mm": ({"orifice_m": {"fr": 3.5e-3}}, "csv", None, {("fr", "orifice out of spec")}),
    "light_payload_leak_fl_30pct": ({"sprung_mass_kg": 40_000.0, "charge_loss": {"fl": 0.30}}, "mcap", OTHER_MAP,
                                    {("fl", "low gas charge")}),
}


def _make(tmp: Path, name: str, seed: int) -> tuple[TwinConfig, Path, Path, TelemetryMap | None]:
    changes, form, map_path, _ = CASES[name]
    cfg = truck_config(TwinConfig.default(), duration_s=DURATION_S, road_seed=seed, **changes)
    telemetry = TelemetryMap.load(map_path) if map_path else None
    # every log has its dropped messages; each also loses one signal for 0.2 s
    outage = (["pressure_rl", "stroke_fl", "accel_z", "pressure_fr"][seed % 4], 4.0, 0.2)
    log = VirtualTruck(cfg, SensorModel(seed=seed, outage=outage)).log(telemetry)
    path = tmp / f"{name}.{form}"
    if form == "mcap":
        write_mcap(log, path, telemetry)
    else:
        write_csv(log, path)
    road = write_road_csv(log, tmp / f"{name}_road.csv")
    return cfg, path, road, telemetry


def _check(name: str, cfg: TwinConfig, ident: Identification, with_road: bool) -> None:
    area = cfg.strut.piston_area_m2
    pb_true = np.asarray(cfg.vehicle.static_strut_load_n()) / area
    pv_true = np.array([s.charge_pressure_pa * s.gas_volume_m3 for s in cfg.design.struts])
    d_true = np.array([s.orifice_diameter_m for s in cfg.design.struts])
    ms_err = ident.sprung_mass.value / cfg.vehicle.sprung_mass_kg - 1.0
    pb_err = np.array([s.static_pressure_pa.value for s in ident.struts]) / pb_true - 1.0
    pv, pv_method = ident.charge_pv
    d, d_method = ident.orifice
    assert d is not None
    pv_err = np.array([e.value for e in pv]) / pv_true - 1.0
    d_err = np.array([e.value for e in d]) / d_true - 1.0
    print(f"\n{name} ({'road known' if with_road else 'road-free'}; p_a V_a by {pv_method}, D_d by {d_method}): "
          f"m_s {ms_err:+.4%}, p_b {np.array2string(pb_err * 100, precision=4)} %, "
          f"p_a V_a {np.array2string(pv_err * 100, precision=3)} %, D_d {np.array2string(d_err * 100, precision=3)} %; "
          f"{len(ident.aligned.issues)} data issues; {ident.timings_s['total']:.1f} s")
    assert abs(ms_err) < 0.02
    assert np.all(np.abs(pb_err) < 0.01)
    assert np.all(np.abs(pv_err) < 0.02)
    assert np.all(np.abs(d_err) < 0.05)
    faults = {(v.corner, v.check) for v in ident.verdicts if v.fault}
    assert faults == CASES[name][3], [v.line() for v in ident.verdicts]
    assert len(ident.verdicts) == 8


@pytest.mark.parametrize("name", list(CASES))
def test_known_struts_are_recovered_with_the_road_known(tmp_path: Path, name: str) -> None:
    seed = list(CASES).index(name) + 1
    cfg, path, road, telemetry = _make(tmp_path, name, seed)
    ident = identify(path, road=road, telemetry=telemetry, options=IdentifyOptions(budget=160))
    assert ident.output_error is not None
    _check(name, cfg, ident, True)
    # the log's defects were seen and counted, not hidden: the outage is a gap of 0.2 s, and
    # single dropped messages are counted (MCAP) or empty CSV fields (NaN)
    gaps = [i for i in ident.aligned.issues if i.kind == "gap" and i.first_value > 0.19]
    assert gaps and all(abs(i.first_time_s - 4.0) < 0.01 for i in gaps), ident.aligned.issues
    assert {i.kind for i in ident.aligned.issues} & {"dropped", "nan"}
    # the fit reproduces the log to within its sensor noise (white noise of SensorModel's sigmas)
    s = SensorModel()
    rms = ident.output_error.rms
    assert max(rms[f"pressure_{c}"] for c in CORNER_KEYS) < 1.3 * s.pressure_noise_pa
    assert max(rms[f"stroke_{c}"] for c in CORNER_KEYS) < 1.3 * s.stroke_noise_m
    assert rms["accel_z"] < 1.3 * s.accel_noise_m_s2


def test_road_free_methods_alone_find_the_leak_and_the_blocked_orifice(tmp_path: Path) -> None:
    cfg = truck_config(TwinConfig.default(), duration_s=DURATION_S, road_seed=7, charge_loss={"rr": 0.4},
                       orifice_m={"fl": 3.6e-3})
    log = VirtualTruck(cfg, SensorModel(seed=7)).log()
    path = write_mcap(log, tmp_path / "log.mcap")
    ident = identify(path)
    assert ident.output_error is None and ident.damping is not None
    CASES["road_free"] = ({}, "mcap", None, {("rr", "low gas charge"), ("fl", "orifice out of spec")})
    try:
        _check("road_free", cfg, ident, False)
    finally:
        del CASES["road_free"]


@pytest.mark.parametrize("road_class", ["B", "E"])
def test_the_road_roughness_is_read_from_a_leaking_trucks_strokes(tmp_path: Path, road_class: str) -> None:
    """hp-identify --speed-m-s: the identified truck (a strut down 35 %, noise, drops) gives the
    road's class and G_q(n0) (the issue asks for a factor 1.5; the estimate is far closer)."""
    from hp_sim.config import ISO8608_GQ_M3

    cfg = truck_config(TwinConfig.default(), duration_s=30.0, road_seed=11, road_class=road_class,
                       charge_loss={"rl": 0.35})
    log = VirtualTruck(cfg, SensorModel(seed=5)).log()
    path = write_mcap(log, tmp_path / "truck.mcap")
    ident = identify(path, options=IdentifyOptions(speed_m_s=cfg.road.speed_m_s))
    assert ident.roughness is not None
    ratio = ident.roughness.roughness_m3 / ISO8608_GQ_M3[road_class]
    print(f"\nclass {road_class}: G_q {ident.roughness.roughness_m3:.4g} m^3 (ratio {ratio:.3f}), "
          f"class {ident.roughness.road_class}, {ident.timings_s['road_roughness']:.1f} s")
    assert ident.roughness.road_class == road_class and 1 / 1.2 < ratio < 1.2
