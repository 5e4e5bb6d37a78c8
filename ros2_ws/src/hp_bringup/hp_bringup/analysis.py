"""``hp-report``: the study report from any log of the twin's topics (no ROS needed).

    hp-report runs/twin-.../bag --results runs/twin-.../results.json --out report/
    hp-report before.mcap --after-log after.mcap --out report/

The ride-state topic of a log may hold several runs one after the other (each starts
again at sample 0, e.g. the baseline and the optimum episodes): ``--before-run`` and
``--after-run`` pick them (defaults: the first and the last).  ``--after-log`` takes the
after-run from a second log instead.  The run configuration (vehicle, strut, road, run)
comes from the log's run-configuration record.  ``--results`` (the main job's
results.json) adds the convergence curves, the best designs and the designs of the
recorded runs; without it the designs are the log's.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from hp_bag.reader import BagError, BagReader
from hp_ros.telemetry.ride_log import read_ride_runs, read_run_config
from hp_sim.config import ConfigError, SuspensionDesign, TwinConfig

from .report import ReportInputs, RunRecord, write_report


def load_runs(log: str | Path, runs: Sequence[int] | None, topic: str | None = None) -> tuple[TwinConfig, list[RunRecord]]:
    """Runs of a log's ride-state topic (one read of the log; None: the whole topic as one
    run), with the log's configuration."""
    with BagReader(log) as reader:
        cfg = read_run_config(reader).require("vehicle", "strut", "run")
        rides = read_ride_runs(reader, runs, topic, vehicle=cfg.vehicle, step_s=cfg.run.step_s)
    records = []
    for run, ride in zip(runs or (None,), rides):
        if not ride.complete:
            raise BagError(f"{log}: run {run} of {ride.topic}: {ride.describe_problems()}")
        if ride.signals.time_s.size < cfg.run.n_steps:
            raise BagError(f"{log}: run {run} of {ride.topic} has {ride.signals.time_s.size} samples; "
                           f"the run needs {cfg.run.n_steps}")
        records.append(RunRecord(cfg.design, ride.signals))
    return cfg, records


def inputs_from_logs(log: str | Path, before_run: int = 0, after_run: int = -1, after_log: str | Path | None = None,
                     results: dict | None = None, robustness_seeds: Sequence[int] = (), topic: str | None = None) -> ReportInputs:
    if after_log is None:
        cfg, (before, after) = load_runs(log, (before_run, after_run), topic)
    else:
        cfg, (before,) = load_runs(log, (before_run,), topic)
        _, (after,) = load_runs(after_log, None, topic)
    curves, best, wall = {}, {}, None
    if results:
        runs = results.get("telemetry_runs", {})
        if "baseline" in runs:
            before = dataclasses.replace(before, design=SuspensionDesign.from_vector(runs["baseline"]["x"]))
        if "optimum" in runs:
            after = dataclasses.replace(after, design=SuspensionDesign.from_vector(runs["optimum"]["x"]))
        for name, r in results.get("algorithms", {}).items():
            curves[name] = np.atleast_2d(np.asarray(r["history"]["best_fitness"], dtype=float))
            best[name] = {"x": r["best"]["x"], "fitness": r["best"]["fitness"]}
        wall = results.get("wall_time_s")
    return ReportInputs(cfg, before, after, curves, best, tuple(robustness_seeds), wall)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="hp-report", description=__doc__.split("\n\n")[0])
    ap.add_argument("log", help="bag directory or .mcap file with the twin's ride-state topic")
    ap.add_argument("--topic", help="ride-state topic (default: the log's only hp_msgs/msg/RideState topic)")
    ap.add_argument("--before-run", type=int, default=0, help="index of the before run on the topic (default 0)")
    ap.add_argument("--after-run", type=int, default=-1, help="index of the after run (default -1, the last)")
    ap.add_argument("--after-log", help="take the after run from this log instead")
    ap.add_argument("--results", help="results.json of the main job (curves, best designs, run designs)")
    ap.add_argument("--robustness-seeds", type=int, default=10, help="re-check on this many other road seeds (0: skip)")
    ap.add_argument("--out", default="report", help="output directory (default: report)")
    args = ap.parse_args(argv)
    try:
        results = json.loads(Path(args.results).read_text()) if args.results else None
        inp = inputs_from_logs(args.log, args.before_run, args.after_run, args.after_log, results, topic=args.topic)
        seeds = [s for s in range(1, 10_000) if s != inp.config.road.road_seed][: args.robustness_seeds]
        paths = write_report(dataclasses.replace(inp, robustness_seeds=tuple(seeds)), args.out)
    except (BagError, ConfigError, ValueError, OSError) as err:
        print(f"hp-report: error: {err}", file=sys.stderr)
        return 2
    print(f"hp-report: wrote {paths['markdown']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
