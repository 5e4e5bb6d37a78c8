"""``hp-score``: score a recorded run offline, with the simulator's own metric code.

Reads the ride-state topic of a log (no ROS needed) and the run configuration stored in it
(or given with ``--config``), checks that the run is complete (every sample from 0 to
``run.n_steps - 1``, none repeated), and computes :func:`hp_sim.metrics.ride_metrics`.
Given a baseline run (``--baseline BAG``, or ``--baseline-topic TOPIC`` / ``--baseline-run N``
of the same log, on the same road), it adds the eq. 19 objective and the ranked fitness
(:func:`hp_sim.scoring.assess`). A topic that holds several successive runs (each starting
again at sample 0, like the main job's ``/twin/episode/ride_state``: baseline, then
optimum) is scored run by run with ``--run`` and ``--baseline-run``.

    hp-score BAG [--topic /ride_state] [--run N] [--baseline BAG2 | --baseline-topic T]
                 [--baseline-run N] [--config twin.yaml] [--json OUT.json]

Prints the result as JSON (or writes it to ``--json``). A damaged, truncated or incomplete
log is an error: one line on stderr, exit code 2, no result.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hp_bag.reader import BagError, BagReader
from hp_sim.config import ConfigError, TwinConfig, load_yaml

from .ride_log import RideLog, read_ride_signals, read_run_config

if TYPE_CHECKING:  # hp_sim.metrics loads the integrator (numba): imported once a log has been read
    from hp_sim.metrics import RideMetrics

__all__ = ["ScoredRun", "score_log", "score_bag", "main"]


@dataclass(frozen=True)
class ScoredRun:
    """Metrics of one recorded run and the log it came from."""

    source: Path
    topic: str
    samples: int
    config: TwinConfig
    metrics: RideMetrics


def _config(reader: BagReader, override: TwinConfig | None) -> TwinConfig:
    if override is not None:
        return override
    try:
        return read_run_config(reader).require("vehicle", "strut", "run")
    except (BagError, ConfigError) as exc:
        raise BagError(f"{exc}; give the run's configuration with --config") from None


def score_log(reader: BagReader, topic: str | None = None, config: TwinConfig | None = None,
              run: int | None = None) -> ScoredRun:
    """Score the ride-state topic of an open log (``run``: one of several successive runs on
    it, as :func:`hp_ros.telemetry.ride_log.read_ride_signals` counts them); BagError unless
    the run is complete."""
    cfg = _config(reader, config)
    log: RideLog = read_ride_signals(reader, topic, vehicle=cfg.vehicle, step_s=cfg.run.step_s, run=run)
    if not log.complete:
        raise BagError(f"{reader.path}: topic {log.topic!r}: {log.describe_problems()}; refusing to score a partial run")
    n_expected = cfg.run.n_steps
    n = int(log.sample_index.size)
    if n != n_expected:
        raise BagError(
            f"{reader.path}: topic {log.topic!r} has samples 0..{n - 1} ({n}) but the run has {n_expected} "
            f"({cfg.run.duration_s:g} s at {cfg.run.step_s:g} s); refusing to score a partial run"
        )
    from hp_sim.metrics import ride_metrics

    try:
        metrics = ride_metrics(log.signals, cfg.vehicle, cfg.strut, cfg.run)
    except ValueError as exc:
        raise BagError(f"{reader.path}: {exc}") from None
    return ScoredRun(reader.path, log.topic, n, cfg, metrics)


def score_bag(
    path: str | os.PathLike[str],
    *,
    topic: str | None = None,
    baseline: str | os.PathLike[str] | None = None,
    baseline_topic: str | None = None,
    config: TwinConfig | None = None,
    run: int | None = None,
    baseline_run: int | None = None,
) -> dict[str, Any]:
    """The JSON-ready result of ``hp-score`` (see the module docstring)."""
    if baseline is not None and Path(baseline) == Path(path):
        baseline = None
        baseline_topic = baseline_topic or topic
    with BagReader(path) as reader:
        scored = score_log(reader, topic, config, run)
        base = None
        if baseline is None and (baseline_topic is not None or baseline_run is not None):
            base = score_log(reader, baseline_topic or topic, config, baseline_run)
    if baseline is not None:
        with BagReader(baseline) as reader:
            base = score_log(reader, baseline_topic, config, baseline_run)
    from hp_sim.metrics import comfort_reading
    from hp_sim.scoring import assess

    run_ = scored

    row = run_.metrics.row(0)
    out: dict[str, Any] = {
        "bag": str(run_.source),
        "topic": run_.topic,
        "run": run,
        "samples": run_.samples,
        "config": {name: getattr(run_.config, name).to_dict() for name in ("vehicle", "strut", "design", "road", "run")},
        "metrics": row,
        "comfort": comfort_reading(row["accel_cg_wk_rms_m_s2"]),
        "feasible": row["feasible"],
    }
    if base is not None:
        out["baseline"] = {"bag": str(base.source), "topic": base.topic, "run": baseline_run, "samples": base.samples,
                           "metrics": base.metrics.row(0)}
        assessed = assess([run_.config.design], run_.metrics, base.metrics, run_.config)
        out["objective"] = float(assessed.objective[0])
        out["fitness"] = float(assessed.fitness[0])
    return out


def _finite(value: Any) -> Any:
    """Strict JSON: NaN or inf never appear silently (they become null, and are reported)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_finite(v) for v in value]
    return value


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="hp-score", description=__doc__.split("\n\n")[0])
    ap.add_argument("bag", help="bag directory or .mcap file of the run")
    ap.add_argument("--topic", help="ride-state topic (default: the log's one hp_msgs/msg/RideState topic)")
    ap.add_argument("--baseline", help="log of the baseline design's run on the same road")
    ap.add_argument("--baseline-topic", help="ride-state topic of the baseline run (in --baseline, or in BAG)")
    ap.add_argument("--run", type=int, help="when the topic holds several successive runs: score this one "
                                            "(0 = first, -1 = last)")
    ap.add_argument("--baseline-run", type=int, help="the baseline's run on its topic (e.g. 0 for the main job's bag, "
                                                     "whose episode topic holds the baseline then the optimum)")
    ap.add_argument("--config", help="TwinConfig YAML to use instead of the configuration stored in the log")
    ap.add_argument("--json", help="write the result to this file instead of stdout")
    args = ap.parse_args(argv)
    try:
        config = load_yaml(args.config) if args.config else None
        result = score_bag(args.bag, topic=args.topic, baseline=args.baseline, baseline_topic=args.baseline_topic, config=config,
                            run=args.run, baseline_run=args.baseline_run)
        clean = _finite(result)
        if clean != result:
            raise BagError("the metrics contain NaN or infinite values; the log does not hold a valid run")
        text = json.dumps(clean, indent=2, allow_nan=False)
        if args.json:
            Path(args.json).write_text(text + "\n", encoding="utf-8")
        else:
            print(text)
        return 0
    except (BagError, ConfigError, OSError) as exc:
        print(f"hp-score: error: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:  # never a traceback for a bad input file
        if os.environ.get("HP_TWIN_DEBUG"):
            raise
        print(f"hp-score: error: {type(exc).__name__}: {exc} (set HP_TWIN_DEBUG=1 for the traceback)", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
