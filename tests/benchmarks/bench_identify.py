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

Shift-long logs (``--hours H``): a truck hauling (4 min loaded at 51.2 t sprung, 2:40 min dumped at
31.2 t, class C road, its RL strut leaking 2 % of its charge an hour, its stroke sensors zeroed
once on the nominal truck; ``shift_support.write_hauling_logs``) is written for 10 min and
for H hours at 500 Hz, each as an MCAP of the convention and as a BLF through the project's DBC
(``hp_strut_ecu.dbc``: 3000 frames/s); then ``hp_ident.shift.identify_shift`` (60 s windows) runs
on each in a process of its own, and its wall time and peak RSS are printed side by side
(target for 1 h: <= 60 s and <= 1.5 GB).

    python tests/benchmarks/bench_identify.py --hours 1
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from hp_ident.identify import IdentifyOptions, identify
from hp_ident.synth import SensorModel, VirtualTruck, truck_config, write_csv, write_mcap, write_road_csv
from hp_sim.config import CORNER_KEYS, TwinConfig
from hp_sim.faults import GasTemperature

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/ (shift_support)
from shift_support import write_hauling_logs  # noqa: E402


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration-s", type=float, default=60.0)
    ap.add_argument("--rate-hz", type=float, default=500.0)
    ap.add_argument("--budget", type=int, default=240)
    ap.add_argument("--form", choices=("mcap", "csv"), default="mcap")
    ap.add_argument("--hours", type=float, default=None, help="the shift-long benchmark over this many hours")
    ap.add_argument("--identify-shift", default=None, help=argparse.SUPPRESS)  # (the child process of --hours)
    ap.add_argument("--real-struts", action="store_true", help="gas at 50 C, 3 kN seal friction, calibration stroke zero")
    args = ap.parse_args(argv)
    if args.identify_shift:
        return _identify_child(args.identify_shift)
    if args.hours is not None:
        return _shift_benchmark(args.hours, args.rate_hz)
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


def _identify_child(spec: str) -> None:
    from hp_ident.shift import identify_shift

    path = Path(spec)
    t0 = time.perf_counter()
    report = identify_shift(path, window_s=60.0)
    wall = time.perf_counter() - t0
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    charge = report.charge_drift.get("rl", {})
    print(json.dumps({"wall_s": wall, "rss_mb": rss, "windows": len(report.windows), "cycles": len(report.cycles),
                      "rl_percent_per_h": charge.get("percent_per_h"),
                      "rl_interval_percent_per_h": [charge.get("low_percent_per_h"), charge.get("high_percent_per_h")],
                      "healthy_percent_per_h": [report.charge_drift[c]["percent_per_h"] for c in ("fl", "fr", "rr")
                                                if c in report.charge_drift],
                      "payloads_kg": [c["payload_kg"] for c in report.cycles]}))


def _shift_benchmark(hours: float, rate_hz: float) -> None:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for duration in (600.0, hours * 3600.0):
            d = Path(tmp) / f"{duration:.0f}"
            d.mkdir()
            t0 = time.perf_counter()
            n = write_hauling_logs(duration, rate_hz, d / "truck.mcap", d / "truck.blf")
            sizes = {f: (d / f"truck.{f}").stat().st_size / 1e6 for f in ("mcap", "blf")}
            print(f"log of {duration / 60:g} min at {rate_hz:g} Hz: {n / 1e6:.1f} M numbers, MCAP {sizes['mcap']:.0f} MB, "
                  f"BLF {sizes['blf']:.0f} MB, written in {time.perf_counter() - t0:.0f} s (not timed below)", flush=True)
            for form in ("mcap", "blf"):
                proc = subprocess.run([sys.executable, __file__, "--identify-shift", str(d / f"truck.{form}")],
                                      capture_output=True, text=True, check=True)
                got = json.loads(proc.stdout.strip().splitlines()[-1])
                rows.append((duration, form, got))
                print(f"  {form}: {got}", flush=True)
            for f in ("mcap", "blf"):
                (d / f"truck.{f}").unlink()
    print(f"\n{'log':>8} {'form':>5} {'wall s':>8} {'peak RSS MB':>12} {'windows':>8} {'cycles':>7} {'RL charge %/h [95 %]':>24}")
    for duration, form, got in rows:
        drift, (low, high) = got["rl_percent_per_h"], got["rl_interval_percent_per_h"]
        text = "none" if drift is None else f"{drift:+.2f} [{low:+.2f}, {high:+.2f}]"
        print(f"{duration / 60:>6g} m {form:>5} {got['wall_s']:>8.1f} {got['rss_mb']:>12.0f} {got['windows']:>8d} "
              f"{got['cycles']:>7d} {text:>24}")
    print("targets for 1 h: <= 60 s, <= 1536 MB; the truth: RL charge -2 %/h, payload 20000 kg a cycle")


if __name__ == "__main__":
    main()
