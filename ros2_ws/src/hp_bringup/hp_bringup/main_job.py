"""The main job: the study reproduced through ROS, logged to MCAP, with a report.

``hp-twin main`` runs this on its built-in defaults::

    python -m hp_bringup.main_job [--out runs/twin-...] [--algorithms koa,ga,pso,gwo]
        [--population-size 20] [--generations 50] [--seed 0] [--road-seed 0] ...

Steps (all nodes are separate processes, started with :mod:`hp_bringup.launch`):

1. start the recorder (every hp topic, /clock, /diagnostics, Imu -> ``bag/``), the
   simulator and the road node (the configured ISO 8608 road streamed once in real time,
   which the simulator runs live) in namespace ``/twin``;
2. run the optimiser node once per algorithm, one after the other, on the same road
   and seed, each scoring its designs through the simulator's EvaluateBatch service;
   progress (algorithm, generation, best fitness, time left) comes from their
   ``optimizer_progress`` topic;
3. re-run the baseline and the overall optimum as RunEpisode goals with full-rate
   telemetry (recorded in the bag as two runs of ``/twin/episode/ride_state``);
4. stop every node (the recorder finishes its file), write ``results.json`` and
   ``best_params.yaml``, re-score both runs from the bag, and write ``report/``.

The run folder's path is printed at the end.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shutil
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from hp_ros.telemetry.run_config import RUN_CONFIG_RECORD, run_config_metadata
from hp_sim.config import RoadConfig, RunConfig, SuspensionDesign, TwinConfig, VehicleParams, dump_yaml
from hp_sim.metrics import ride_metrics
from hp_sim.scoring import fitness

from .analysis import inputs_from_logs
from .launch import Launcher, LaunchSpec, NodeSpec
from .report import write_report

NAMESPACE = "twin"
EPISODE_TOPIC = f"/{NAMESPACE}/episode/ride_state"
RESCORE_TOLERANCE = 1e-9


def _config(args: argparse.Namespace) -> TwinConfig:
    return TwinConfig(
        vehicle=VehicleParams.preset(args.preset),
        road=RoadConfig(road_class=args.road_class, road_seed=args.road_seed),
        run=RunConfig(duration_s=args.duration_s),
    )


def _persistent_nodes(cfg: TwinConfig, run_dir: Path, preset: str) -> LaunchSpec:
    dump_yaml(cfg, run_dir / "twin.yaml")
    record = run_dir / "run_config.json"
    record.write_text(json.dumps(run_config_metadata(cfg), indent=2) + "\n")
    return LaunchSpec(nodes=(
        NodeSpec(name="recorder", package="hp_bag", executable="hp-record",
                 args=("-o", str(run_dir / "bag"), "--metadata", f"{RUN_CONFIG_RECORD}={record}")),
        NodeSpec(name="simulator", package="hp_ros", executable="simulator", namespace=NAMESPACE,
                 parameters=({"vehicle_preset": preset, "duration_s": cfg.run.duration_s, "warmup_s": cfg.run.warmup_s,
                              "road_class": cfg.road.road_class},)),
        NodeSpec(name="road", package="hp_ros", executable="road", namespace=NAMESPACE,
                 parameters=({"source": "iso8608", "road_class": cfg.road.road_class, "road_seed": cfg.road.road_seed,
                              "vehicle_preset": preset, "duration_s": cfg.run.duration_s, "rate_factor": 1.0,
                              "loop": False},)),
    ), description="hp-twin main job: recorder, simulator, road")


def _optimizer_node(args: argparse.Namespace, algorithm: str, out: Path) -> LaunchSpec:
    params = {"algorithm": algorithm, "population_size": args.population_size, "generations": args.generations,
              "seed": args.seed, "duration_s": args.duration_s, "warmup_s": 2.0, "road_class": args.road_class,
              "road_seed": args.road_seed, "vehicle_preset": args.preset, "output_dir": str(out),
              "simulator_filter": f"^/{NAMESPACE}/", "wait_for_simulators_s": 60.0}
    return LaunchSpec(nodes=(NodeSpec(name=f"optimizer_{algorithm}", package="hp_ros", executable="optimizer",
                                      namespace=NAMESPACE, parameters=(params,), exit_stops_all=True),))


class _Background:
    """A Launcher running in a thread, its prefixed node output going to a log file."""

    def __init__(self, spec: LaunchSpec, log_dir: Path, name: str) -> None:
        log_dir.mkdir(parents=True, exist_ok=True)
        self._log = (log_dir / f"{name}.log").open("w")
        self.launcher = Launcher(spec, out=self._log, log_dir=log_dir)
        self.code: int | None = None
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        try:
            self.code = self.launcher.run()
        finally:
            self._log.flush()

    def stop(self) -> int:
        self.launcher.request_stop()
        self.thread.join()
        self._log.close()
        return self.code if self.code is not None else 1


class _Monitor:
    """rclpy side of the job: progress lines from optimizer_progress, and the two episodes."""

    def __init__(self, total_evaluations: int) -> None:
        import rclpy
        from rclpy.action import ActionClient

        from hp_msgs.action import RunEpisode
        from hp_msgs.msg import OptimizerProgress
        from hp_ros.qos import latched_qos

        self._rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("main_job", context=self.context)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._total = total_evaluations
        self._done_before = 0
        self._started = time.monotonic()
        self._last_print = 0.0
        # transient local, like the publisher: a late match still delivers the last generations
        self.node.create_subscription(OptimizerProgress, f"/{NAMESPACE}/optimizer_progress", self._on_progress,
                                      latched_qos(100))
        self.finished: set[str] = set()
        self._episodes: Any = ActionClient(self.node, RunEpisode, f"/{NAMESPACE}/run_episode")
        self._goal_type = RunEpisode.Goal

    def algorithm_finished(self, evaluations: int) -> None:
        self._done_before += evaluations

    def _on_progress(self, msg) -> None:
        done = self._done_before + msg.evaluations
        elapsed = time.monotonic() - self._started
        left = elapsed / done * (self._total - done) if done else float("nan")
        final = msg.evaluations >= msg.budget
        if final:
            if msg.algorithm in self.finished:
                return  # a repeat from the publisher's history
            self.finished.add(msg.algorithm)
        if final or time.monotonic() - self._last_print > 1.0:
            self._last_print = time.monotonic()
            self._line(msg.algorithm, msg.generation, msg.evaluations, msg.budget, msg.best_fitness, elapsed, left)

    @staticmethod
    def _line(algorithm, generation, evaluations, budget, best, elapsed, left) -> None:
        print(f"  {algorithm.upper():4s} generation {generation:3d}  evaluations {evaluations:5d}/{budget}"
              f"  best fitness {best:.6f}  elapsed {elapsed:5.0f} s  time left ~{left:4.0f} s", flush=True)

    def final_line(self, result: dict) -> None:
        """The last progress line from the optimiser's result when its topic was missed
        (a run so short that it ended before discovery matched us)."""
        if result["algorithm"] in self.finished:
            return
        self.finished.add(result["algorithm"])
        done = self._done_before + result["evaluations"]
        elapsed = time.monotonic() - self._started
        self._line(result["algorithm"], result["generations"], result["evaluations"], result["budget"],
                   result["best"]["fitness"], elapsed, elapsed / done * (self._total - done))

    def spin_while(self, alive) -> None:
        while alive():
            self.executor.spin_once(timeout_sec=0.1)

    def drain(self, algorithm: str, timeout_s: float = 3.0) -> None:
        """Spin until the final progress message of ``algorithm`` was printed (bounded)."""
        deadline = time.monotonic() + timeout_s
        while algorithm not in self.finished and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)

    def run_episode(self, design: SuspensionDesign, cfg: TwinConfig, preset: str, timeout_s: float = 300.0):
        from hp_ros.convert import config_to_settings, design_to_msg

        if not self._episodes.wait_for_server(timeout_sec=30.0):
            raise RuntimeError(f"no RunEpisode server on /{NAMESPACE}/run_episode")
        goal = self._goal_type()
        goal.params = design_to_msg(design)
        goal.settings = config_to_settings(cfg, preset, publish_telemetry=True)
        deadline = time.monotonic() + timeout_s
        sent = self._episodes.send_goal_async(goal)
        while not sent.done() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.1)
        handle = sent.result()
        if handle is None or not handle.accepted:
            raise RuntimeError("the simulator rejected the episode goal")
        res = handle.get_result_async()
        while not res.done() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.1)
        answer = res.result() if res.done() else None
        if answer is None or not answer.result.success:
            raise RuntimeError(f"episode failed: {answer.result.reason if answer is not None else 'timeout'}")
        return answer.result

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self._rclpy.shutdown(context=self.context)


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="hp-twin main", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, help="run folder (default runs/twin-YYYYmmdd-HHMMSS)")
    ap.add_argument("--algorithms", default="koa,ga,pso,gwo")
    ap.add_argument("--population-size", type=int, default=20)
    ap.add_argument("--generations", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0, help="seed of every algorithm")
    ap.add_argument("--road-class", default="C")
    ap.add_argument("--road-seed", type=int, default=0)
    ap.add_argument("--duration-s", type=float, default=20.0)
    ap.add_argument("--preset", default="paper", choices=("paper", "realistic"))
    ap.add_argument("--robustness-seeds", type=int, default=10)
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    started = time.monotonic()
    cfg = _config(args)
    algorithms = [a.strip().lower() for a in args.algorithms.split(",") if a.strip()]
    run_dir = args.out or Path("runs") / time.strftime("twin-%Y%m%d-%H%M%S")
    run_dir.mkdir(parents=True, exist_ok=False)
    budget = args.population_size * (args.generations + 1)
    print(f"hp-twin main: {', '.join(a.upper() for a in algorithms)}, population {args.population_size}, "
          f"{args.generations} iterations ({budget} evaluations each) on ISO 8608 class {args.road_class} "
          f"(seed {args.road_seed}), {args.duration_s:g} s runs, preset {args.preset}; run folder {run_dir}", flush=True)
    nodes = _Background(_persistent_nodes(cfg, run_dir, args.preset), run_dir / "logs", "nodes")
    monitor = _Monitor(budget * len(algorithms))
    results: dict = {"config": cfg.to_dict(), "algorithms": {}, "telemetry_runs": {}}
    ok = False
    try:
        for algo in algorithms:
            out = run_dir / "optimizer" / algo
            job = _Background(_optimizer_node(args, algo, out), run_dir / "logs", f"optimizer_{algo}")
            monitor.spin_while(job.thread.is_alive)
            code = job.stop()
            monitor.drain(algo)
            if code != 0 or not (out / "result.json").exists():
                raise RuntimeError(f"the {algo} optimiser failed (exit {code}); see {run_dir / 'logs'}")
            r = json.loads((out / "result.json").read_text())
            results["algorithms"][algo] = r
            monitor.final_line(r)
            monitor.algorithm_finished(r["evaluations"])
        winner = min(results["algorithms"], key=lambda a: results["algorithms"][a]["best"]["fitness"])
        best = results["algorithms"][winner]["best"]
        print(f"hp-twin main: best {winner.upper()} fitness {best['fitness']:.6f}; re-running baseline and optimum "
              "with full telemetry", flush=True)
        for label, x in (("baseline", SuspensionDesign().to_vector()), ("optimum", best["x"])):
            monitor.run_episode(SuspensionDesign.from_vector(x), cfg, args.preset)
            results["telemetry_runs"][label] = {"x": [float(v) for v in x]}
        results["best"] = {"algorithm": winner, **best}
        ok = True
    finally:
        monitor.close()
        node_code = nodes.stop()
    if not ok:
        return 1
    if node_code != 0:
        print(f"hp-twin main: a node failed (exit {node_code}); see {run_dir / 'logs'}", file=sys.stderr)
        return 1
    shutil.copy(run_dir / "optimizer" / results["best"]["algorithm"] / "best_params.yaml", run_dir / "best_params.yaml")
    # re-score the two recorded runs from the bag with the same metric code
    inp = inputs_from_logs(run_dir / "bag", 0, -1, results=results, topic=EPISODE_TOPIC)
    mb = ride_metrics(inp.before.signals, cfg.vehicle, cfg.strut, cfg.run)
    ma = ride_metrics(inp.after.signals, cfg.vehicle, cfg.strut, cfg.run)
    rescored = float(fitness(ma, mb)[0])
    rel = abs(rescored - results["best"]["fitness"]) / abs(results["best"]["fitness"])
    results["best"]["rescored_from_bag"] = {"fitness": rescored, "relative_difference": rel, "agree": rel <= RESCORE_TOLERANCE}
    results["wall_time_s"] = time.monotonic() - started
    seeds = [s for s in range(1, 10_000) if s != cfg.road.road_seed][: args.robustness_seeds]
    inp = dataclasses.replace(inp, robustness_seeds=tuple(seeds), wall_time_s=results["wall_time_s"])
    paths = write_report(inp, run_dir / "report")
    (run_dir / "results.json").write_text(json.dumps(results, indent=2, allow_nan=False) + "\n")
    if not results["best"]["rescored_from_bag"]["agree"]:
        print(f"hp-twin main: re-scored fitness {rescored!r} differs from the optimiser's {results['best']['fitness']!r}",
              file=sys.stderr)
        return 1
    print(f"hp-twin main: done in {time.monotonic() - started:.0f} s. Best: {winner.upper()} fitness "
          f"{best['fitness']:.6f} (re-scored from the bag: {rescored:.6f}).")
    print(f"hp-twin main: run folder {run_dir.resolve()}")
    print(f"  bag/ (MCAP), results.json, best_params.yaml, report/{paths['markdown'].name}, report/figures/, logs/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
