"""``hp-sim-run``: simulate one design on one road and print or write its metrics.

Examples::

    hp-sim-run                                   # baseline design, paper preset, class C, seed 0
    hp-sim-run --front-pa-mpa 7 --front-va-l 2.85 --front-dd-mm 3 --json out.json
    hp-sim-run --rl-pa-mpa 3.25                  # one strut (rear left) with a lower precharge
    hp-sim-run --config twin.yaml --road-csv road.csv

The design flags are in MPa, L and mm (presentation units); everything inside is SI.  An
axle flag (``--front-...``, ``--rear-...``) sets both struts of its axle (front -> FL and
FR, rear -> RL and RR); a corner flag (``--fl-...``, ``--fr-...``, ``--rl-...``,
``--rr-...``) then sets one strut, so ``--front-pa-mpa 7 --fl-pa-mpa 6`` gives FL 6 and
FR 7 MPa.  Flags change the design of ``--config`` (default: the baseline on every strut).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

from .config import (
    AXLE_CORNERS,
    AXLES,
    CORNER_KEYS,
    CORNERS,
    VEHICLE_PRESETS,
    AnyDesign,
    ConfigError,
    CornerDesign,
    RunConfig,
    SuspensionDesign,
    TwinConfig,
    VehicleParams,
    as_corner_design,
    load_yaml,
    strut_design,
)
from .integrator import SimulationError
from .metrics import comfort_reading, evaluate_designs, objective, validity_violations
from .road import RoadProfile, iso8608_road, load_road_csv


def road_for(config: TwinConfig, csv_path: str | Path | None = None) -> RoadProfile:
    """The road a run of ``config`` drives: a CSV file if given, else its ISO 8608 road."""
    if csv_path is not None:
        return load_road_csv(csv_path, config.run, "--road-csv")
    return iso8608_road(config.road, config.vehicle, config.run)


def run_design(config: TwinConfig, road: RoadProfile, baseline: AnyDesign | None = None) -> dict:
    """Metrics of ``config.design`` on ``road`` and its eq. 19 objective against ``baseline``
    (default: the baseline design on every strut); both designs are reported per corner."""
    base = baseline or SuspensionDesign()
    m = evaluate_designs([config.design, base], road.elevation_m, config.vehicle, config.strut, config.run)
    j = objective(m.select([0]), m.select([1]))[0]
    row = m.row(0)
    row["validity_violations"] = validity_violations(m, 0, config.vehicle, config.strut)
    return {
        "design": config.design.to_dict(),
        "baseline": as_corner_design(base).to_dict(),
        "metrics": row,
        "objective": float(j),
        "comfort": comfort_reading(row["accel_cg_wk_rms_m_s2"]),
    }


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="hp-sim-run", description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", help="TwinConfig YAML (vehicle, strut, design, road, run)")
    ap.add_argument("--preset", choices=VEHICLE_PRESETS, help="vehicle preset (default: paper)")
    for axle in AXLES:
        ap.add_argument(f"--{axle}-pa-mpa", type=float, help=f"{axle} precharge pressure (both struts of the axle), MPa")
        ap.add_argument(f"--{axle}-va-l", type=float, help=f"{axle} precharge gas volume (both struts), L")
        ap.add_argument(f"--{axle}-dd-mm", type=float, help=f"{axle} orifice diameter (both struts), mm")
    for key, corner in zip(CORNER_KEYS, CORNERS):
        ap.add_argument(f"--{key}-pa-mpa", type=float, help=f"{corner} strut precharge pressure (after the axle flags), MPa")
        ap.add_argument(f"--{key}-va-l", type=float, help=f"{corner} strut precharge gas volume, L")
        ap.add_argument(f"--{key}-dd-mm", type=float, help=f"{corner} strut orifice diameter, mm")
    ap.add_argument("--road-class", help="ISO 8608 class A..H")
    ap.add_argument("--road-seed", type=int, help="seed of the road realisation")
    ap.add_argument("--speed-m-s", type=float, help="vehicle speed, m/s")
    ap.add_argument("--correlated-tracks", action="store_true", help="correlated left/right tracks")
    ap.add_argument("--road-csv", help="road from CSV: time_s, z_fl_m, z_fr_m, z_rl_m, z_rr_m")
    ap.add_argument("--duration-s", type=float)
    ap.add_argument("--step-s", type=float)
    ap.add_argument("--warmup-s", type=float)
    ap.add_argument("--enforce-table2", action="store_true", help="reject designs outside Table 2")
    ap.add_argument("--json", help="write the result as JSON to this file ('-' for stdout)")
    return ap


#: Design flag suffix, the StrutDesign field it sets and the factor to SI.
_FLAGS = (("pa_mpa", "charge_pressure_pa", 1e6), ("va_l", "gas_volume_m3", 1e-3), ("dd_mm", "orifice_diameter_m", 1e-3))


def config_from_args(args: argparse.Namespace) -> TwinConfig:
    cfg = load_yaml(args.config) if args.config else TwinConfig()
    if args.preset:
        cfg = dataclasses.replace(cfg, vehicle=VehicleParams.preset(args.preset))
    struts = list(cfg.design.struts)
    # the axle flags first (each sets both corners of its axle), then the corner flags
    for part, corners in [*((axle, AXLE_CORNERS[axle]) for axle in AXLES), *((key, (c,)) for c, key in enumerate(CORNER_KEYS))]:
        changes = {}
        for flag, field, scale in _FLAGS:
            val = getattr(args, f"{part}_{flag}")
            if val is not None:
                changes[field] = val * scale
        if changes:
            for c in corners:
                struts[c] = strut_design(part, **{**struts[c].to_dict(), **changes})
    design = CornerDesign(*struts)
    if args.enforce_table2:
        design.check_table2()
    road_changes = {k: v for k, v in (("road_class", args.road_class), ("road_seed", args.road_seed),
                                       ("speed_m_s", args.speed_m_s)) if v is not None}
    if args.correlated_tracks:
        road_changes["correlated_tracks"] = True
    run_changes = {k: v for k, v in (("duration_s", args.duration_s), ("step_s", args.step_s),
                                      ("warmup_s", args.warmup_s)) if v is not None}
    return dataclasses.replace(
        cfg,
        design=design,
        road=dataclasses.replace(cfg.road, **road_changes) if road_changes else cfg.road,
        run=RunConfig(**{**cfg.run.to_dict(), **run_changes}) if run_changes else cfg.run,
    )


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        cfg = config_from_args(args)
        result = run_design(cfg, road_for(cfg, args.road_csv))
        if args.json:
            text = json.dumps(result, indent=2)
            if args.json == "-":
                print(text)
            else:
                Path(args.json).write_text(text + "\n")
    except (ConfigError, ValueError) as err:
        print(f"hp-sim-run: error: {err}", file=sys.stderr)
        return 2
    except SimulationError as err:
        print(f"hp-sim-run: error: the run diverged ({err}); try a smaller --step-s, a smoother road or a design "
              f"inside Table 2 (--enforce-table2)", file=sys.stderr)
        return 2
    except OSError as err:
        print(f"hp-sim-run: error: --json {args.json}: {err.strerror}", file=sys.stderr)
        return 2
    m = result["metrics"]
    if args.json != "-":
        print(f"objective J (eq. 19 vs baseline)   {result['objective']:.4f}")
        print(f"body accel RMS CG / front / rear   {m['accel_cg_rms_m_s2']:.4f} / {m['accel_front_rms_m_s2']:.4f} / "
              f"{m['accel_rear_rms_m_s2']:.4f} m/s^2")
        print(f"Wk-weighted accel RMS              {m['accel_cg_wk_rms_m_s2']:.4f} m/s^2 ({result['comfort']})")
        print("deflection RMS FL FR RL RR         " + " ".join(f"{v * 1e3:.2f}" for v in m["deflection_rms_m"]) + " mm")
        print("wheel dynamic load RMS FL FR RL RR " + " ".join(f"{v / 1e3:.2f}" for v in m["wheel_load_rms_n"]) + " kN")
        print(f"max |pitch| / |roll|               {m['pitch_max_abs_rad']:.5f} / {m['roll_max_abs_rad']:.5f} rad")
        print(f"feasible (eq. 20)                  {m['feasible']}")
        print(f"model valid                        {m['model_valid']}"
              + "".join(f"\n  outside the model: {text}" for text in m["validity_violations"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
