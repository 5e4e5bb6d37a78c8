"""Benchmark: identification of a 60 s log at 500 Hz.

A virtual truck (RL strut 35 % of its charge lost, FR orifice 3.5 mm, 45 t sprung mass; sensor
noise, late stamps, dropped messages) writes a bare MCAP and its road; then hp_ident times
reading + alignment, the strut-level fit (target <= 5 s), the body-level fit and the full
output-error fit with the road known (target <= 60 s), and prints the errors against the truth.

    python tests/benchmarks/bench_identify.py [--duration-s 60] [--rate-hz 500] [--budget 240] [--form mcap|csv]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from hp_ident.identify import IdentifyOptions, identify
from hp_ident.synth import SensorModel, VirtualTruck, truck_config, write_csv, write_mcap, write_road_csv
from hp_sim.config import TwinConfig


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration-s", type=float, default=60.0)
    ap.add_argument("--rate-hz", type=float, default=500.0)
    ap.add_argument("--budget", type=int, default=240)
    ap.add_argument("--form", choices=("mcap", "csv"), default="mcap")
    args = ap.parse_args(argv)
    cfg = truck_config(TwinConfig.default(), duration_s=args.duration_s, charge_loss={"rl": 0.35},
                       orifice_m={"fr": 3.5e-3}, sprung_mass_kg=45_000.0, road_seed=3)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        log = VirtualTruck(cfg, SensorModel(rate_hz=args.rate_hz, seed=5)).log()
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
    pb = np.asarray(cfg.vehicle.static_strut_load_n()) / area
    pv = np.array([s.charge_pressure_pa * s.gas_volume_m3 for s in cfg.design.struts])
    dd = np.array([s.orifice_diameter_m for s in cfg.design.struts])
    print(f"errors: m_s {ident.sprung_mass.value / cfg.vehicle.sprung_mass_kg - 1:+.4%}; p_b % "
          f"{np.array2string((np.array([s.static_pressure_pa.value for s in ident.struts]) / pb - 1) * 100, precision=4)}; "
          f"p_a V_a % {np.array2string((np.array([e.value for e in oe.charge_pv_j]) / pv - 1) * 100, precision=3)}; "
          f"D_d % {np.array2string((np.array([e.value for e in oe.orifice_m]) / dd - 1) * 100, precision=3)}")
    print("verdicts: " + "; ".join(f"{v.corner} {v.check}" for v in ident.verdicts if v.fault))


if __name__ == "__main__":
    main()
