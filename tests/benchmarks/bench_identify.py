"""Benchmark: identification of a 60 s log at 500 Hz.

A virtual truck (RL strut 35 % of its charge lost, FR orifice 3.5 mm, 45 t sprung mass; sensor
noise, late stamps, dropped messages) writes a bare MCAP and its road; then hp_ident times
reading + alignment, the strut-level fit (target <= 5 s), the body-level fit and the full
output-error fit with the road known (target <= 60 s), and prints the errors against the truth.

With ``--real-struts`` the same truck's struts do what real ones do: the gas at 50 C, 3 kN of
seal friction on every strut, the stroke sensors zeroed at the nominal truck's ride height (the
leaking strut shows its sag and sheds load onto the other diagonal); the errors are against the
truth at 20 C.

    python tests/benchmarks/bench_identify.py [--duration-s 60] [--rate-hz 500] [--budget 240] [--form mcap|csv]
                                              [--real-struts]
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
from pathlib import Path

import numpy as np

from hp_ident.identify import IdentifyOptions, identify
from hp_ident.synth import SensorModel, VirtualTruck, truck_config, write_csv, write_mcap, write_road_csv
from hp_sim.config import CORNER_KEYS, TwinConfig
from hp_sim.faults import GasTemperature


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration-s", type=float, default=60.0)
    ap.add_argument("--rate-hz", type=float, default=500.0)
    ap.add_argument("--budget", type=int, default=240)
    ap.add_argument("--form", choices=("mcap", "csv"), default="mcap")
    ap.add_argument("--real-struts", action="store_true", help="gas at 50 C, 3 kN seal friction, calibration stroke zero")
    args = ap.parse_args(argv)
    base = TwinConfig.default()
    cfg = truck_config(base, duration_s=args.duration_s, charge_loss={"rl": 0.35},
                       orifice_m={"fr": 3.5e-3}, sprung_mass_kg=45_000.0, road_seed=3,
                       seal_friction_n={c: 3000.0 for c in CORNER_KEYS} if args.real_struts else None)
    real = {"temperatures": (GasTemperature(50.0),), "calibration": dataclasses.replace(base, run=cfg.run)} \
        if args.real_struts else {}
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        log = VirtualTruck(cfg, SensorModel(rate_hz=args.rate_hz, seed=5), **real).log()  # type: ignore[arg-type]
        path = Path(tmp) / f"truck.{args.form}"
        (write_mcap if args.form == "mcap" else write_csv)(log, path)
        road = write_road_csv(log, Path(tmp) / "road.csv")
        n = sum(v.size for v in log.value.values())
        print(f"log: {args.duration_s:g} s at {args.rate_hz:g} Hz, {path.stat().st_size / 1e6:.1f} MB {args.form} "
              f"({n} samples), made in {time.perf_counter() - t0:.1f} s (not timed below)")
        ident = identify(path, road=road, options=IdentifyOptions(budget=args.budget))
    t = ident.timings_s
    oe = ident.output_error
    assert oe is not None
    print(f"read + align      {t['read_and_align']:6.2f} s")
    print(f"strut level       {t['strut_level']:6.2f} s   (target <= 5 s; with reading {t['read_and_align'] + t['strut_level']:.2f} s)")
    print(f"body level        {t['body_level']:6.2f} s")
    print(f"output error      {t['output_error']:6.2f} s   (target <= 60 s; {oe.evaluations} twin runs of up to "
          f"{args.duration_s:g} s, {oe.global_algorithm} then {oe.iterations} LM iterations)")
    print(f"total             {t['total']:6.2f} s")
    area = cfg.strut.piston_area_m2
    truth = VirtualTruck(cfg, SensorModel(rate_hz=args.rate_hz), **real).stream().static_now()  # type: ignore[arg-type]
    pb = truth.loads_n / area
    pv = np.array([s.charge_pressure_pa * s.gas_volume_m3 for s in cfg.design.struts])
    dd = np.array([s.orifice_diameter_m for s in cfg.design.struts])
    print(f"errors: m_s {ident.sprung_mass.value / cfg.vehicle.sprung_mass_kg - 1:+.4%}; p_b % "
          f"{np.array2string((np.array([s.static_pressure_pa.value for s in ident.struts]) / pb - 1) * 100, precision=4)}; "
          f"p_a V_a at 20 C % {np.array2string((np.array([e.value for e in ident.charge_pv_ref[0]]) / pv - 1) * 100, precision=3)}; "
          f"D_d % {np.array2string((np.array([e.value for e in oe.orifice_m]) / dd - 1) * 100, precision=3)}")
    print("verdicts: " + "; ".join(f"{v.corner} {v.check}" for v in ident.verdicts if v.fault))


if __name__ == "__main__":
    main()
