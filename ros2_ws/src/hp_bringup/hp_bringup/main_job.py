"""The main job: the study reproduced through ROS, logged to MCAP, with a report.

``hp-twin main`` runs this on its built-in defaults (``--help`` lists the options). Every
node is a separate process (:mod:`hp_bringup.launch`), in namespace ``/twin`` of a ROS domain
of its own; phases, in order:

1. the recorder (every hp topic, /clock, /diagnostics, Imu -> ``bag/``), then the simulator
   and the road node: their processes load while the job makes sure no other twin is in its
   ROS domain, and join it only then (:class:`hp_bringup.launch.LaunchGate`);
2. the live run: once the simulator and the recorder are subscribed, the road streams the
   configured ISO 8608 road once in real time and the simulator runs it live (ride state,
   Imu and /clock at 1 kHz, its scored metrics on ``run_metrics``);
3. the optimiser node once per algorithm (KOA, GA, PSO, GWO), one after the other, at a
   lower CPU priority than the recorder and the simulator's live path, each scoring its
   designs through the simulator's EvaluateBatch service; a progress line per second;
4. the baseline and the best design again as RunEpisode goals with full-rate telemetry;
5. the simulator and road node stop (each reports its last count of what it published and
   waits until the recorder acknowledged everything), then the recorder, which writes its
   account of every topic (sent against recorded) into the bag;
6. both episodes re-scored from the bag, ``results.json``, ``best_params.yaml``, ``report/``.

ROS domain: ``ROS_DOMAIN_ID`` if set (the job refuses to start when another twin is already
in it), else a free one that this machine's other jobs do not hold (printed at the start).

Exit codes: 0 the study succeeded and the record is complete (a node that failed after its
work was recorded is reported as a warning); 1 the study failed; 2 bad options or the job
could not start (nothing was run); 3 the study succeeded but messages are missing from the
record (the final line names the topics and counts); 130 / 143 stopped by SIGINT / SIGTERM
(every node is stopped, the bag is finished).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shutil
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from hp_bag.accounting import Accounting, read_summary
from hp_bag.process import Stop, stop_signals
from hp_bag.reader import BagReader
from hp_optimizer.optimize import PAPER_ALGORITHMS
from hp_ros.convert import metrics_to_dict
from hp_ros.telemetry.run_config import RUN_CONFIG_RECORD, run_config_metadata
from hp_sim.config import (
    ROAD_CLASSES,
    VEHICLE_PRESETS,
    ConfigError,
    RoadConfig,
    RunConfig,
    SuspensionDesign,
    TwinConfig,
    VehicleParams,
    dump_yaml,
)
from hp_sim.metrics import ride_metrics
from hp_sim.scoring import fitness

from .analysis import inputs_from_logs
from .domain import JOB_DOMAINS, DomainLease
from .job_ros import Interrupted, JobNode
from .launch import Launcher, LaunchGate, LaunchSpec, NodeSpec
from .report import write_report

NAMESPACE = "twin"
EPISODE_TOPIC = f"/{NAMESPACE}/episode/ride_state"
RESCORE_TOLERANCE = 1e-9
EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INCOMPLETE = 0, 1, 2, 3
#: CPU priority of the optimiser processes (the recorder and the live path come first).
OPTIMIZER_NICE = 10


class PhaseClock:
    """Where the job's wall time goes: consecutive phases, each timed from the end of the one
    before (so that the phases add up to the whole run); a phase may name the part of it that
    was simulation (an optimiser's own run)."""

    def __init__(self, started: float) -> None:
        self._last = started
        self.phases: list[dict[str, Any]] = []

    def mark(self, phase: str, simulation_s: float | None = None) -> None:
        """End ``phase`` now."""
        now = time.monotonic()
        entry: dict[str, Any] = {"phase": phase, "wall_s": round(now - self._last, 3)}
        if simulation_s is not None:
            entry["simulation_s"] = round(min(simulation_s, now - self._last), 3)
        self.phases.append(entry)
        self._last = now

    def totals(self) -> dict[str, float]:
        """Seconds of simulation (the optimisers' runs, the report's roads and runs), of the live
        run, and of everything else."""
        simulation = sum(p.get("simulation_s", 0.0) for p in self.phases)
        live = sum(p["wall_s"] for p in self.phases if p["phase"] == "live run")
        total = sum(p["wall_s"] for p in self.phases)
        return {"total_s": round(total, 3), "simulation_s": round(simulation, 3), "live_run_s": round(live, 3),
                "other_s": round(total - simulation - live, 3)}

    def table(self) -> list[str]:
        """The phase table as text lines (the job's final lines and the report)."""
        lines = [f"  {'phase':34s} {'wall [s]':>9s} {'of it simulation [s]':>21s}"]
        for p in self.phases:
            sim = f"{p['simulation_s']:21.1f}" if "simulation_s" in p else f"{'':21s}"
            lines.append(f"  {p['phase']:34s} {p['wall_s']:9.1f} {sim}")
        t = self.totals()
        lines.append(f"  {'total':34s} {t['total_s']:9.1f} {t['simulation_s']:21.1f}")
        lines.append(f"  outside the simulation and the live run: {t['other_s']:.1f} s")
        return lines


# ----------------------------------------------------------------------------- options

def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="hp-twin main", description=__doc__.split("\n\n")[0],
                                 epilog="Exit codes: 0 done, 1 the study failed, 2 bad options, 3 messages missing "
                                        "from the record, 130/143 stopped by SIGINT/SIGTERM.",
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("--out", type=Path, help="run folder to create (default: runs/twin-YYYYmmdd-HHMMSS)")
    ap.add_argument("--algorithms", default=",".join(PAPER_ALGORITHMS),
                    help="comma-separated, run in this order, from: " + ", ".join(PAPER_ALGORITHMS))
    ap.add_argument("--population-size", type=int, default=20, help="candidates per generation")
    ap.add_argument("--generations", type=int, default=50, help="generations after the initial population")
    ap.add_argument("--seed", type=int, default=0, help="seed of every algorithm")
    ap.add_argument("--road-class", default="C", help="ISO 8608 road class, one of " + ", ".join(ROAD_CLASSES))
    ap.add_argument("--road-seed", type=int, default=0, help="seed of the one road every design drives")
    ap.add_argument("--duration-s", type=float, default=20.0, help="simulated length of every run [s]")
    ap.add_argument("--preset", default="paper", choices=VEHICLE_PRESETS, help="vehicle preset")
    ap.add_argument("--robustness-seeds", type=int, default=10, help="other road seeds the report re-checks on")
    return ap


@dataclasses.dataclass(frozen=True)
class JobOptions:
    run_dir: Path
    algorithms: tuple[str, ...]
    population_size: int
    generations: int
    seed: int
    robustness_seeds: int
    preset: str
    config: TwinConfig

    @property
    def budget(self) -> int:
        return self.population_size * (self.generations + 1)


def parse_options(argv: Sequence[str] | None) -> JobOptions:
    """The job's options, checked before anything starts (ValueError: one line naming the option)."""
    args = _parser().parse_args(argv)
    algorithms = tuple(a.strip().lower() for a in args.algorithms.split(",") if a.strip())
    unknown = [a for a in algorithms if a not in PAPER_ALGORITHMS]
    if not algorithms or unknown:
        raise ValueError(f"--algorithms {args.algorithms!r}: expected a comma-separated list of "
                         f"{', '.join(PAPER_ALGORITHMS)}" + (f" (unknown: {', '.join(unknown)})" if unknown else ""))
    for name, value, lo in (("--population-size", args.population_size, 1), ("--generations", args.generations, 0),
                            ("--seed", args.seed, 0), ("--robustness-seeds", args.robustness_seeds, 0)):
        if value < lo:
            raise ValueError(f"{name} {value}: expected an integer >= {lo}")
    try:
        config = TwinConfig(vehicle=VehicleParams.preset(args.preset),
                            road=RoadConfig(road_class=args.road_class, road_seed=args.road_seed),
                            run=RunConfig(duration_s=args.duration_s))
    except ConfigError as err:
        flag = {"road_class": "--road-class", "road_seed": "--road-seed", "duration_s": "--duration-s",
                "warmup_s": "--duration-s"}.get(err.field, err.field)
        raise ValueError(f"{flag}: {err}") from None
    run_dir = args.out or Path("runs") / time.strftime("twin-%Y%m%d-%H%M%S")
    if run_dir.exists() and (not run_dir.is_dir() or any(run_dir.iterdir())):  # an empty folder is taken
        raise ValueError(f"--out {run_dir}: already exists (choose a new run folder)")
    return JobOptions(run_dir, algorithms, args.population_size, args.generations, args.seed, args.robustness_seeds,
                      args.preset, config)


# ----------------------------------------------------------------------------- processes

class _Background:
    """A Launcher running in a thread, its prefixed node output going to a log file."""

    def __init__(self, spec: LaunchSpec, log_dir: Path, name: str, gate: LaunchGate | None = None) -> None:
        log_dir.mkdir(parents=True, exist_ok=True)
        self._log = (log_dir / f"{name}.log").open("w")
        self.launcher = Launcher(spec, out=self._log, log_dir=log_dir, gate=gate)
        self.code: int | None = None
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        try:
            self.code = self.launcher.run()
        finally:
            self._log.flush()

    def stop(self) -> int:
        """Stop every node (SIGINT, then SIGTERM, then SIGKILL) and wait; the launcher's exit code."""
        self.launcher.request_stop()
        self.thread.join()
        self._log.close()
        return self.code if self.code is not None else 1


def _recorder(opts: JobOptions) -> LaunchSpec:
    record = opts.run_dir / "run_config.json"
    record.write_text(json.dumps(run_config_metadata(opts.config), indent=2) + "\n")
    return LaunchSpec(nodes=(NodeSpec(name="recorder", package="hp_bag", executable="hp-record",
                                      args=("-o", str(opts.run_dir / "bag"), "--metadata", f"{RUN_CONFIG_RECORD}={record}",
                                            "--drain-timeout-s", "8")),))


def _twin(opts: JobOptions) -> LaunchSpec:
    cfg = opts.config
    return LaunchSpec(nodes=(
        NodeSpec(name="simulator", package="hp_ros", executable="simulator", namespace=NAMESPACE,
                 parameters=({"vehicle_preset": opts.preset, "duration_s": cfg.run.duration_s,
                              "warmup_s": cfg.run.warmup_s, "road_class": cfg.road.road_class},)),
        NodeSpec(name="road", package="hp_ros", executable="road", namespace=NAMESPACE,
                 parameters=({"source": "iso8608", "road_class": cfg.road.road_class, "road_seed": cfg.road.road_seed,
                              "vehicle_preset": opts.preset, "duration_s": cfg.run.duration_s, "rate_factor": 1.0,
                              "loop": False, "autostart": False, "wait_for_nodes": "simulator,/recorder"},)),
    ), description="hp-twin main job: simulator and road")


def _optimizer(opts: JobOptions, algorithm: str, out: Path) -> LaunchSpec:
    cfg = opts.config
    params = {"algorithm": algorithm, "population_size": opts.population_size, "generations": opts.generations,
              "seed": opts.seed, "duration_s": cfg.run.duration_s, "warmup_s": cfg.run.warmup_s,
              "road_class": cfg.road.road_class, "road_seed": cfg.road.road_seed, "vehicle_preset": opts.preset,
              "output_dir": str(out), "simulator_filter": f"^/{NAMESPACE}/", "wait_for_simulators_s": 60.0,
              "wait_for_subscribers": 2,  # the job's progress lines and the recorder
              "autostart": False}  # started ahead, run when the job calls its ~/start
    return LaunchSpec(nodes=(NodeSpec(name=f"optimizer_{algorithm}", package="hp_ros", executable="optimizer",
                                      namespace=NAMESPACE, parameters=(params,), exit_stops_all=True,
                                      nice=OPTIMIZER_NICE),))


# ----------------------------------------------------------------------------- the job

class Job:
    """One run of the main job (see the module docstring)."""

    def __init__(self, opts: JobOptions, stop: threading.Event, clock: PhaseClock) -> None:
        self.opts = opts
        self.stop = stop
        self.clock = clock
        self.logs = opts.run_dir / "logs"
        self.results: dict[str, Any] = {"config": opts.config.to_dict(), "algorithms": {}, "telemetry_runs": {}}
        self.recorder: _Background | None = None
        self.twin: _Background | None = None
        self.optimizers: dict[str, _Background] = {}  # started ahead, each moved on once it wrote its result
        self.finished_optimizers: list[_Background] = []  # winding down
        self._running = ""  # the algorithm whose optimiser runs now
        self.ros: JobNode | None = None
        self.gate = LaunchGate()  # the recorder's and the twin's processes wait there to join ROS
        self.warnings: list[str] = []

    def run(self) -> None:
        """Phases 1-4 (the caller stops the processes: :meth:`stop_all`)."""
        opts, cfg = self.opts, self.opts.config
        self.ros = ros = JobNode(NAMESPACE, opts.budget * len(opts.algorithms), self.stop)
        ros.watch = self._dead
        dump_yaml(cfg, opts.run_dir / "twin.yaml")
        # the recorder and the twin start together (the road's stream waits for the simulator
        # and the recorder by name), behind a gate while the job looks for another twin in its
        # domain: they load meanwhile, and join ROS only if there is none; the optimisers start
        # (at a lower priority) while the live run streams, each waits until the job starts it
        recorder, twin = _recorder(opts), _twin(opts)
        self.recorder = _Background(recorder, self.logs, "recorder", self.gate)
        self.twin = _Background(twin, self.logs, "twin", self.gate)
        other = ros.other_twin()
        if other is not None:
            raise _Refused(f"another twin is running in this ROS domain (node {other}); set another ROS_DOMAIN_ID, or "
                           "unset it to let the job pick a free domain")
        self.gate.open(len(recorder.nodes) + len(twin.nodes))
        ros.start_live_run()
        for algo in opts.algorithms:
            self.optimizers[algo] = _Background(_optimizer(opts, algo, self._optimizer_dir(algo)), self.logs,
                                                f"optimizer_{algo}")
        self.clock.mark("start-up")
        print(f"hp-twin main: live run: {cfg.run.duration_s:g} s of ISO 8608 class {cfg.road.road_class} road "
              "streaming in real time", flush=True)
        live = ros.live_run_metrics(cfg.run.duration_s)
        self.clock.mark("live run")
        self.results["live_run"] = metrics_to_dict(live)
        print(f"  live run scored: objective {live.objective:.6f} (baseline design), body acceleration RMS "
              f"{live.rms_body_accel_cg_m_s2:.4f} m/s^2, feasible {live.feasible}", flush=True)
        for algo in opts.algorithms:
            self._optimise(algo)
        algos = self.results["algorithms"]
        winner = min(algos, key=lambda a: algos[a]["best"]["fitness"])
        best = algos[winner]["best"]
        print(f"hp-twin main: best {winner.upper()} fitness {best['fitness']:.6f}; re-running baseline and optimum "
              "with full telemetry", flush=True)
        for label, x in (("baseline", SuspensionDesign().to_vector()), ("optimum", best["x"])):
            ros.run_episode(SuspensionDesign.from_vector(x), cfg, opts.preset)
            self.results["telemetry_runs"][label] = {"x": [float(v) for v in x]}
        self.clock.mark("final episodes (full telemetry)")
        self.results["best"] = {"algorithm": winner, **best}

    def _dead(self) -> str:
        """'' while the recorder, the twin and the optimisers waiting for their turn run, else
        which of them stopped and why (the optimiser at work ends by itself: :meth:`_optimise`)."""
        waiting = {f"optimizer_{a}": bg for a, bg in self.optimizers.items() if a != self._running}
        for name, background in {"recorder": self.recorder, "twin": self.twin, **waiting}.items():
            if background is not None and not background.thread.is_alive():
                why = ", ".join(background.launcher.failed) or f"exit {background.code}"
                return f"the {name} processes stopped ({why}; see {self.logs})"
        return ""

    def _optimizer_dir(self, algo: str) -> Path:
        return self.opts.run_dir / "optimizer" / algo

    def _optimise(self, algo: str) -> None:
        assert self.ros is not None
        out = self._optimizer_dir(algo)
        job = self.optimizers[algo]
        self._running = algo
        self.ros.start_optimizer(f"optimizer_{algo}")
        # its result is written before its process winds down: the next one starts meanwhile
        self.ros.spin_while(lambda: job.thread.is_alive() and not (out / "result.json").exists())
        self._running = ""
        if not (out / "result.json").exists():
            code = job.stop()
            del self.optimizers[algo]
            raise RuntimeError(f"the {algo} optimiser failed (exit {code}); see {self.logs}")
        self.finished_optimizers.append(self.optimizers.pop(algo))
        self.ros.drain(algo)
        r = json.loads((out / "result.json").read_text())
        self.results["algorithms"][algo] = r
        self.ros.final_line(r)
        self.ros.algorithm_finished(r["evaluations"])
        self.clock.mark(f"{algo.upper()} optimiser (start, run, stop)", simulation_s=float(r.get("wall_time_s", 0.0)))

    def stop_all(self) -> None:
        """Phase 5, on every exit path: optimiser, then simulator and road, then the recorder."""
        if self.ros is not None:
            self.ros.close()
            self.ros = None
        for algo in list(self.optimizers):
            code = self.optimizers.pop(algo).stop()
            if code != 0:
                self.warnings.append(f"the optimizer_{algo} process exited with {code} while stopping (see {self.logs})")
        for background in self.finished_optimizers:  # (each ends by itself after its run)
            code = background.stop()
            if code != 0:
                self.warnings.append(f"an optimiser exited with {code} after its run (see {self.logs})")
        self.finished_optimizers = []
        for name in ("twin", "recorder"):
            background = getattr(self, name)
            if background is None:
                continue
            code = background.stop()
            setattr(self, name, None)
            if code != 0:
                self.warnings.append(f"the {name} processes exited with {code} while stopping (see {self.logs})")
        self.gate.close()

    def account(self) -> dict[str, Any]:
        """The recorder's account of every topic, from the finished bag."""
        with BagReader(self.opts.run_dir / "bag") as reader:
            summary = read_summary(reader.custom_data)
        if not summary:
            raise RuntimeError(f"{self.opts.run_dir / 'bag'}: the recorder wrote no message accounting")
        self.results["record"] = {t: a.to_dict() for t, a in summary.items()}
        return {"summary": summary, "line": Accounting.describe(summary),
                "lost": {t: a.lost for t, a in summary.items() if a.lost},
                "messages": sum(a.recorded for a in summary.values())}

    def report(self, started: float) -> float:
        """Phase 6: the re-score from the bag, the report, results.json; the re-scored fitness."""
        opts, cfg, best = self.opts, self.opts.config, self.results["best"]
        shutil.copy(opts.run_dir / "optimizer" / best["algorithm"] / "best_params.yaml", opts.run_dir / "best_params.yaml")
        inp = inputs_from_logs(opts.run_dir / "bag", 0, -1, results=self.results, topic=EPISODE_TOPIC)
        mb = ride_metrics(inp.before.signals, cfg.vehicle, cfg.strut, cfg.run)
        ma = ride_metrics(inp.after.signals, cfg.vehicle, cfg.strut, cfg.run)
        rescored = float(fitness(ma, mb)[0])
        rel = abs(rescored - best["fitness"]) / abs(best["fitness"])
        best["rescored_from_bag"] = {"fitness": rescored, "relative_difference": rel, "agree": rel <= RESCORE_TOLERANCE}
        self.clock.mark("re-score from the bag")
        self.results["wall_time_s"] = time.monotonic() - started
        seeds = [s for s in range(1, 10_000) if s != cfg.road.road_seed][: opts.robustness_seeds]
        paths = write_report(dataclasses.replace(inp, robustness_seeds=tuple(seeds), wall_time_s=self.results["wall_time_s"]),
                             opts.run_dir / "report")
        self.clock.mark("report (robustness seeds, figures)",
                        simulation_s=float(json.loads(paths["json"].read_text())["simulation_s"]))
        self.results["wall_time_s"] = time.monotonic() - started
        self.results["phases"] = {"table": self.clock.phases, **self.clock.totals()}
        with (opts.run_dir / "report" / "report.md").open("a") as report:
            report.write("\n## Where the job's time went\n\n" + "\n".join(
                ["| phase | wall [s] | of it simulation [s] |", "|---|---:|---:|"]
                + [f"| {p['phase']} | {p['wall_s']:.1f} | {p.get('simulation_s', '')} |" for p in self.clock.phases]
                + [f"| total | {self.results['phases']['total_s']:.1f} | {self.results['phases']['simulation_s']:.1f} |"])
                + f"\n\nOutside the simulation and the live run: {self.results['phases']['other_s']:.1f} s.\n")
        (opts.run_dir / "results.json").write_text(json.dumps(self.results, indent=2, allow_nan=False) + "\n")
        return rescored


class _Refused(Exception):
    """The job cannot start (nothing was run)."""


def _domain(env: dict[str, str]) -> tuple[int, DomainLease | None]:
    """ROS_DOMAIN_ID if the user set it, else a free one leased for this job."""
    text = env.get("ROS_DOMAIN_ID", "").strip()
    if text:
        if not text.isdigit() or not 0 <= int(text) <= 232:
            raise ValueError(f"ROS_DOMAIN_ID = {text!r}: expected an integer in [0, 232]")
        return int(text), None
    lease = DomainLease(JOB_DOMAINS, "main_job")
    return lease.domain_id, lease


def _latest_link(run_dir: Path) -> None:
    """runs/latest -> the newest run folder (the README's commands use it)."""
    if run_dir.parent.name != "runs":
        return
    link = run_dir.parent / "latest"
    try:
        if link.is_symlink() or link.exists():
            link.unlink()
        link.symlink_to(run_dir.name)
    except OSError:
        pass


def main(argv: Sequence[str] | None = None) -> int:
    try:
        opts = parse_options(argv)
        domain, lease = _domain(dict(os.environ))
    except (ValueError, RuntimeError) as err:
        print(f"hp-twin main: error: {err}", file=sys.stderr)
        return EXIT_USAGE
    os.environ["ROS_DOMAIN_ID"] = str(domain)  # for this process and every node it starts
    with stop_signals() as stop:
        return _run_job(opts, lease, domain, stop)


def _run_job(opts: JobOptions, lease: DomainLease | None, domain: int, stop: Stop) -> int:
    started = time.monotonic()
    opts.run_dir.mkdir(parents=True, exist_ok=True)
    cfg = opts.config
    print(f"hp-twin main: {', '.join(a.upper() for a in opts.algorithms)}, population {opts.population_size}, "
          f"{opts.generations} iterations ({opts.budget} evaluations each) on ISO 8608 class {cfg.road.road_class} "
          f"(seed {cfg.road.road_seed}), {cfg.run.duration_s:g} s runs, preset {opts.preset}; run folder {opts.run_dir}; "
          f"ROS domain {domain} (to watch: export ROS_DOMAIN_ID={domain})", flush=True)
    clock = PhaseClock(started)
    job = Job(opts, stop, clock)
    failure = None
    try:
        job.run()
    except Interrupted:
        pass
    except _Refused as err:
        job.stop_all()
        shutil.rmtree(opts.run_dir, ignore_errors=True)
        print(f"hp-twin main: error: {err}", file=sys.stderr)
        return EXIT_USAGE
    except (RuntimeError, ValueError, OSError) as err:
        failure = str(err)
    finally:
        job.stop_all()
        if lease is not None:
            lease.release()
    if stop.signum is not None:
        print(f"hp-twin main: stopped by {stop.reason}; every node stopped, the bag is finished: {opts.run_dir / 'bag'}",
              file=sys.stderr)
        return 128 + stop.signum
    if failure is not None:
        print(f"hp-twin main: the study failed: {failure}", file=sys.stderr)
        return EXIT_FAILED
    clock.mark("shutdown (nodes stop, bag finished)")
    for text in job.warnings:
        print(f"hp-twin main: warning: {text}; the study's work was recorded", file=sys.stderr)
    record = job.account()
    rescored = job.report(started)
    best = job.results["best"]
    _latest_link(opts.run_dir)
    if not best["rescored_from_bag"]["agree"]:
        print(f"hp-twin main: re-scored fitness {rescored!r} differs from the optimiser's {best['fitness']!r}",
              file=sys.stderr)
        return EXIT_FAILED
    print("hp-twin main: where the time went:")
    print("\n".join(clock.table()))
    print(f"hp-twin main: done in {time.monotonic() - started:.0f} s. Best: {best['algorithm'].upper()} fitness "
          f"{best['fitness']:.6f} (re-scored from the bag: {rescored:.6f}). Record: {record['messages']} messages on "
          f"{len(record['summary'])} topics, {record['line']}.")
    print(f"hp-twin main: run folder {opts.run_dir.resolve()}")
    print("  bag/ (MCAP), results.json, best_params.yaml, report/report.md, report/figures/, logs/")
    return EXIT_INCOMPLETE if record["lost"] else EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
