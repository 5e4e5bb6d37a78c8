"""``hp-identify`` and ``hp-virtual-truck`` (no ROS needed).

Exit codes: 0 done (also for a log in which no strut moves: ``hp-identify`` then says so in
its first line and gives the static loads alone), 2 a bad option or a log that cannot be used
(one line naming what and why), 1 an unexpected failure. An output's folder is created when
its parent folder exists (and is not the filesystem root); otherwise that is a bad option.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from collections.abc import Sequence
from pathlib import Path

from hp_sim.config import (
    CORNER_KEYS,
    ROAD_CLASSES,
    ZERO_CELSIUS_K,
    ConfigError,
    StrutDesign,
    TwinConfig,
    field_quantity,
    load_yaml,
)
from hp_sim.faults import GAS_TEMPERATURE_RANGE_C

from .align import AlignOptions
from .health import Thresholds
from .logs import LogError
from .telemetry_map import STROKE_ZEROS, TelemetryMap

__all__ = ["identify_main", "virtual_truck_main"]


def _fail(prog: str, msg: str) -> int:
    print(f"{prog}: error: {msg}", file=sys.stderr)
    return 2


def _config(path: str | None) -> TwinConfig:
    return load_yaml(path) if path else TwinConfig.default()


def _output(option: str, path: str, *, folder: bool = False) -> Path:
    """``path`` (a file, or with ``folder`` a folder) checked to be creatable: its folder exists
    or is new directly under an existing folder other than the filesystem root."""
    p = Path(path)
    where = p if folder else p.parent
    if where.is_dir():
        return p
    if where.exists():
        raise ConfigError(option, path, f"{'a folder' if folder else 'a path in a folder'} ({where} is a file)")
    parent = where.parent
    if not parent.is_dir():
        reason = f"{parent} does not exist"
    elif parent.resolve() == Path(parent.resolve().anchor):
        reason = f"{where} does not exist, and no folder is made in the filesystem root"
    else:
        return p
    raise ConfigError(option, path, f"a path in an existing folder, or in a new folder directly under an existing one "
                                    f"({reason})")


def identify_main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="hp-identify", description="Identify a truck's struts from its log (README, Identification).")
    ap.add_argument("log", help="rosbag2 directory, bare .mcap file, .csv (the CSV form), or a CAN log (.blf, .asc, "
                                ".log candump -L, .mf4; or an .mcap of can_msgs/msg/Frame) with --dbc")
    ap.add_argument("--road", help="road CSV under the wheels (time_s from the log's first stamp): enables the output-error fit")
    ap.add_argument("--map", dest="map_path", help="telemetry map YAML (default: the default convention; of a CAN log "
                                                   "the project's strut ECU, maps/can_strut_ecu.yaml)")
    ap.add_argument("--dbc", action="append", default=[], metavar="FILE.dbc",
                    help="DBC file of the CAN bus (repeatable; default: the map's dbc list)")
    ap.add_argument("--namespace", help="the namespace of the map's relative topics in the bag, e.g. /truck_01 "
                                        "(default: the one namespace that holds them all)")
    ap.add_argument("--config", help="TwinConfig YAML of the truck's nominal design and geometry (default: Table 1, Table 2 level 2)")
    ap.add_argument("--out", required=True, help="output directory")
    ap.add_argument("--low-charge-fraction", type=float, default=0.15)
    ap.add_argument("--orifice-fraction", type=float, default=0.20)
    ap.add_argument("--fit-polytropic-index", action="store_true", help="fit r per strut too (weakly identified)")
    ap.add_argument("--algorithm", default="koa", choices=["koa", "ga", "pso", "gwo", "random"])
    ap.add_argument("--budget", type=int, default=240, help="evaluations of the global stage (default 240)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--rate-hz", type=float, default=None, help="time base rate (default: the strokes' median rate)")
    ap.add_argument("--empty-sprung-mass-kg", type=float, default=None, help="unladen sprung mass: report the payload")
    ap.add_argument("--speed-m-s", type=float, default=None,
                    help="the truck's speed over the log: estimate the road's ISO 8608 roughness too")
    ap.add_argument("--reference-temperature-c", type=float, default=20.0,
                    help="the gas temperature the charges are referred to (default 20: the nominal design's)")
    ap.add_argument("--stroke-zero", choices=STROKE_ZEROS, default=None,
                    help="where the strokes read zero: the calibration ride height or each strut's static point "
                         "(default: the telemetry map's stroke_zero, calibration)")
    ap.add_argument("--no-friction", action="store_true", help="take the seals frictionless (no friction fit)")
    ap.add_argument("--no-figures", action="store_true")
    ap.add_argument("--window-s", type=float, default=None,
                    help="a shift-long log: read it in chunks, fit windows of this length and report the drift over the "
                         "shift (charge at 20 C, static pressure, payload per haul cycle) in shift.json")
    args = ap.parse_args(argv)
    if args.window_s is not None:
        return _shift_main(args)
    from .identify import IdentifyOptions, identify
    from .outputs import write_outputs

    try:
        telemetry = TelemetryMap.load(args.map_path) if args.map_path else TelemetryMap.default()
        if args.budget < 1:
            raise ConfigError("--budget", args.budget, "an integer >= 1")
        if args.rate_hz is not None and not 1.0 <= args.rate_hz <= 10000.0:
            raise ConfigError("--rate-hz", args.rate_hz, "[1, 10000] Hz")
        _output("--out", args.out, folder=True)
        if not (math.isfinite(args.reference_temperature_c) and -60.0 <= args.reference_temperature_c <= 150.0):
            raise ConfigError("--reference-temperature-c", args.reference_temperature_c, "a temperature in [-60, 150] C")
        opts = IdentifyOptions(thresholds=Thresholds(args.low_charge_fraction, args.orifice_fraction),
                               align=AlignOptions(rate_hz=args.rate_hz), fit_index=args.fit_polytropic_index,
                               algorithm=args.algorithm, budget=args.budget, seed=args.seed,
                               empty_sprung_mass_kg=args.empty_sprung_mass_kg, speed_m_s=args.speed_m_s,
                               namespace=args.namespace, dbc=tuple(args.dbc), stroke_zero=args.stroke_zero,
                               reference_temperature_k=ZERO_CELSIUS_K + args.reference_temperature_c,
                               fit_friction=not args.no_friction)
        ident = identify(args.log, road=args.road, telemetry=telemetry, config=_config(args.config), options=opts)
        paths = write_outputs(ident, args.out, figures=not args.no_figures)
    except (ConfigError, LogError, OSError) as exc:
        return _fail("hp-identify", str(exc))
    if ident.no_motion is not None:
        print(f"hp-identify: {ident.no_motion}; p_a V_a and D_d not identifiable, no verdicts")
    for issue in ident.aligned.issues:
        print(issue.line())
    for v in ident.verdicts:
        print(v.line())
    if ident.no_motion is not None:
        area = ident.config.strut.piston_area_m2
        for c, pb in zip(CORNER_KEYS, ident.static_pressures):
            print(f"{c} static pressure {pb.value * 1e-6:.4f} MPa ± {1.96 * pb.std * 1e-6:.4f}, "
                  f"load {pb.value * area * 1e-3:.2f} kN ± {1.96 * pb.std * area * 1e-3:.2f}")
    if ident.roughness is not None:
        r = ident.roughness
        print(f"road roughness G_q(n0) {r.roughness_m3:.4g} m^3 (90 % {r.interval_m3[0]:.4g} .. {r.interval_m3[1]:.4g}), "
              f"ISO 8608 class {r.road_class}")
    m = ident.sprung_mass
    wrote = ", ".join(str(paths[k]) for k in ("params", "json", "report") if k in paths)
    print(f"sprung mass {m.value:.1f} kg ± {1.96 * m.std:.1f}; wrote {wrote} ({ident.timings_s['total']:.1f} s)")
    return 0


def _shift_main(args: argparse.Namespace) -> int:
    """``hp-identify --window-s``: the windowed identification of a long log (hp_ident.shift)."""
    import json

    from .shift import identify_shift

    try:
        if not 10.0 <= args.window_s <= 3600.0:
            raise ConfigError("--window-s", args.window_s, "[10, 3600] s")
        telemetry = TelemetryMap.load(args.map_path) if args.map_path else None
        out = _output("--out", args.out, folder=True)
        report = identify_shift(args.log, telemetry=telemetry, dbc=tuple(args.dbc), config=_config(args.config),
                                window_s=args.window_s, namespace=args.namespace, rate_hz=args.rate_hz)
        out.mkdir(exist_ok=True)
        (out / "shift.json").write_text(json.dumps(report.as_dict(), indent=1, default=float))
    except (ConfigError, LogError, OSError) as exc:
        return _fail("hp-identify", str(exc))
    for line in report.lines():
        print(line)
    print(f"wrote {out / 'shift.json'} ({report.timings_s['total']:.1f} s)")
    return 0


def _corner_values(flag: str, items: Sequence[str], scale: float, metavar: str, what: str, lo: float, hi: float,
                   hi_open: bool = False) -> dict[str, float]:
    """``CORNER=VALUE`` items as {corner: VALUE x scale}; VALUE in [lo, hi] (or [lo, hi))."""
    allowed = (f"CORNER={metavar} with CORNER one of {', '.join(CORNER_KEYS)} and {metavar} ({what}) in "
               f"[{lo:g}, {hi:g}{')' if hi_open else ']'}")
    out = {}
    for item in items:
        corner, _, text = item.partition("=")
        if corner not in CORNER_KEYS:
            raise ConfigError(flag, item, allowed)
        if corner in out:
            raise ConfigError(flag, item, f"{allowed}, each corner once ({corner} is given twice)")
        try:
            value = float(text)
        except ValueError:
            raise ConfigError(flag, item, allowed) from None
        if not (lo <= value < hi if hi_open else lo <= value <= hi):
            raise ConfigError(flag, item, allowed)
        out[corner] = value * scale
    return out


def virtual_truck_main(argv: Sequence[str] | None = None) -> int:
    orifice = field_quantity(StrutDesign, "orifice_diameter_m")
    ap = argparse.ArgumentParser(prog="hp-virtual-truck",
                                 description="Telemetry of a truck with known struts, from the simulator (default convention).")
    ap.add_argument("--config", help="TwinConfig YAML of the nominal truck (default: Table 1, Table 2 level 2)")
    ap.add_argument("--duration-s", type=float, default=20.0)
    ap.add_argument("--sprung-mass-kg", type=float, default=None, help="the payload, as the sprung mass")
    ap.add_argument("--charge-loss", nargs="*", default=[], metavar="CORNER=FRACTION",
                    help="e.g. rl=0.35: 35 %% of p_a V_a lost (a fraction in [0, 1))")
    ap.add_argument("--orifice-mm", nargs="*", default=[], metavar="CORNER=MM",
                    help=f"e.g. fr=3.5: a partly blocked orifice (the diameter, in [{orifice.lo * 1e3:g}, "
                         f"{orifice.hi * 1e3:g}] mm)")
    lo, hi = GAS_TEMPERATURE_RANGE_C
    ap.add_argument("--gas-temperature-c", type=float, default=20.0,
                    help=f"the struts' gas temperature (default 20; in [{lo:g}, {hi:g}] C): the charges are at 20 C")
    ap.add_argument("--seal-friction-n", nargs="*", default=[], metavar="CORNER=N",
                    help="e.g. rl=3000: Coulomb friction of that strut's rod seals (in [0, 100000] N); all=N for every strut")
    ap.add_argument("--stroke-zero", choices=("calibration", "static"), default="calibration",
                    help="where the stroke sensors read zero: the configured truck's ride height (default; a leaking or "
                         "cold strut shows its sag) or each strut's own static point")
    ap.add_argument("--no-temperature", action="store_true", help="a truck without gas temperature sensors")
    ap.add_argument("--road-class", choices=ROAD_CLASSES, default=None)
    ap.add_argument("--road-seed", type=int, default=None)
    ap.add_argument("--rate-hz", type=float, default=500.0)
    ap.add_argument("--noise-seed", type=int, default=0)
    ap.add_argument("--ideal", action="store_true", help="no noise, no jitter, no dropped messages")
    ap.add_argument("--map", dest="map_path", help="write the MCAP in this telemetry map's convention")
    ap.add_argument("--mcap", help="write a bare .mcap here")
    ap.add_argument("--csv", help="write the CSV form here")
    ap.add_argument("--can", help="write what the truck's ECU sends on its CAN bus here: .blf, .asc, .log (candump -L), "
                                  ".mf4, or .mcap (can_msgs/msg/Frame); with --dbc and a CAN --map")
    ap.add_argument("--dbc", action="append", default=[], metavar="FILE.dbc",
                    help="DBC file(s) of the ECU for --can (default: the map's dbc list)")
    ap.add_argument("--source-address", type=lambda v: int(v, 0), default=None,
                    help="J1939 source address of the ECU for --can (default: the DBC's), e.g. 0x2F")
    ap.add_argument("--road-csv", help="write the road under the wheels here")
    args = ap.parse_args(argv)
    from hp_sim.faults import GasTemperature

    from .synth import SensorModel, VirtualTruck, truck_config, write_csv, write_mcap, write_road_csv

    try:
        if not (args.mcap or args.csv or args.can):
            raise ConfigError("--mcap/--csv/--can", "none", "at least one output")
        if args.can and Path(args.can).suffix.lower() not in (".blf", ".asc", ".log", ".mf4", ".mcap"):
            raise ConfigError("--can", args.can, "a file ending in .blf, .asc, .log, .mf4 or .mcap")
        if args.source_address is not None and not 0 <= args.source_address <= 0xFD:
            raise ConfigError("--source-address", args.source_address, "a J1939 source address in [0, 0xFD]")
        for option, p in (("--mcap", args.mcap), ("--csv", args.csv), ("--can", args.can), ("--road-csv", args.road_csv)):
            if p and Path(p).is_dir():
                raise ConfigError(option, p, "a file path, not a directory")
            if p:
                _output(option, p)
        if not (math.isfinite(args.rate_hz) and args.rate_hz > 0):
            raise ConfigError("--rate-hz", args.rate_hz, "a rate that divides the simulator's 1000 Hz (e.g. 500, 250, 1000)")
        if args.noise_seed < 0:
            raise ConfigError("--noise-seed", args.noise_seed, "an integer >= 0")
        telemetry = TelemetryMap.load(args.map_path) if args.map_path else TelemetryMap.default()
        decoder = None
        if args.can:
            from .logs import can_decoder

            decoder = can_decoder(telemetry if telemetry.is_can else None, args.dbc)
            if telemetry.is_can:
                telemetry = TelemetryMap.default()  # the topics the truck's samples are drawn per (one per message)
        if not (math.isfinite(args.gas_temperature_c) and lo <= args.gas_temperature_c <= hi):
            raise ConfigError("--gas-temperature-c", args.gas_temperature_c, f"a temperature in [{lo:g}, {hi:g}] C")
        friction = [f"{c}={item.partition('=')[2]}" for item in args.seal_friction_n if item.startswith("all=")
                    for c in CORNER_KEYS] + [item for item in args.seal_friction_n if not item.startswith("all=")]
        base = _config(args.config)
        cfg = truck_config(base, duration_s=args.duration_s, sprung_mass_kg=args.sprung_mass_kg,
                           seal_friction_n=_corner_values("--seal-friction-n", friction, 1.0, "N",
                                                          "the seal friction in N", 0.0, 1.0e5),
                           charge_loss=_corner_values("--charge-loss", args.charge_loss, 1.0, "FRACTION",
                                                      "the share of p_a V_a lost", 0.0, 1.0, hi_open=True),
                           orifice_m=_corner_values("--orifice-mm", args.orifice_mm, 1e-3, "MM", "the orifice diameter in mm",
                                                    orifice.lo * 1e3, orifice.hi * 1e3),
                           road_class=args.road_class, road_seed=args.road_seed)
        sensors = SensorModel.ideal(args.rate_hz) if args.ideal else SensorModel(rate_hz=args.rate_hz, seed=args.noise_seed)
        if args.no_temperature:
            sensors = dataclasses.replace(sensors, temperature_rate_hz=0.0)
        temperatures = (GasTemperature(args.gas_temperature_c),) if args.gas_temperature_c != 20.0 else ()
        calibration = dataclasses.replace(base, run=cfg.run)
        log = VirtualTruck(cfg, sensors, temperatures=temperatures, calibration=calibration,
                           stroke_zero=args.stroke_zero).log(telemetry)
        for p in (args.mcap, args.csv, args.can, args.road_csv):  # generated files: written afresh
            if p:
                Path(p).parent.mkdir(exist_ok=True)  # checked above: its parent exists
                Path(p).unlink(missing_ok=True)
        if args.mcap:
            write_mcap(log, args.mcap, telemetry)
        if args.csv:
            write_csv(log, args.csv)
        if args.road_csv:
            write_road_csv(log, args.road_csv)
        if args.can and decoder is not None:
            from .synth import write_can

            write_can(log, args.can, decoder.db, decoder.telemetry, args.source_address)
    except (ConfigError, ValueError, OSError) as exc:
        return _fail("hp-virtual-truck", str(exc))
    outputs = ", ".join(p for p in (args.mcap, args.csv, args.can, args.road_csv) if p)
    print(f"wrote {outputs}: {args.duration_s:g} s at {args.rate_hz:g} Hz")
    return 0
