"""Optimiser node: tunes the six strut parameters by calling simulators over ROS.

``ros2 run hp_ros optimizer --ros-args -p algorithm:=koa -p population_size:=20 -p generations:=50``

Wiring only: the run is :class:`hp_optimizer.run.OptimisationRun` (phases, the spreading of
each batch over simulators, every fitness through :func:`hp_sim.scoring.assess`), the
optimiser is built by :func:`hp_optimizer.optimize.make_optimizer` exactly as ``minimize``
builds it, so with the same seed and road the result equals the library's ``minimize`` on
a :class:`~hp_optimizer.problem.SuspensionProblem`.

* Simulators (:mod:`.dispatch`) are discovered at run time (every service of type
  hp_msgs/srv/EvaluateBatch, any namespace, optionally filtered by ``simulator_filter``) and
  used while their ``heartbeat`` is alive; the run starts once ``min_simulators`` are ready.
  One that dies (noticed within its heartbeat's lease), leaves the graph or does not answer
  within ``request_timeout_s`` is reported on /diagnostics and its shard re-submitted at
  once to an idle one; with none left the node waits (and says so) until one is alive again.
* Progress: hp_msgs/OptimizerProgress on ``optimizer_progress`` (latched) after every
  generation.
* The run starts by itself (``autostart``), or, with ``autostart`` false, when ``~/start``
  (std_srvs/Trigger) is called: a job starts its optimisers ahead of time (their start-up
  and discovery then overlap other work) and runs them one after the other.
* With ``record_best`` the baseline and every new best design are run again as episodes,
  recorded to MCAP and re-scored offline (:mod:`.recording`); both scores are in the result.
* Output (``output_dir``): ``result.json`` (settings, best design and fitness, its metrics,
  history, evaluations per simulator, re-submissions, recordings) and ``best_params.yaml``,
  a ``--params-file`` for a simulator. Exit 0 when done, 1 when the run cannot go on (a
  simulator refuses the settings; no simulator within ``wait_for_simulators_s``).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, KeyValue
from rclpy.action import ActionClient
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger

from hp_msgs.msg import OptimizerProgress, RunMetrics
from hp_optimizer.optimize import PAPER_ALGORITHMS, make_optimizer
from hp_optimizer.problem import BOUNDS_SI
from hp_optimizer.run import BatchOutcome, OptimisationRun, WorkItem
from hp_sim.config import VEHICLE_PRESETS, RoadConfig, RunConfig, SuspensionDesign, TwinConfig, params_file_text
from hp_sim.status import ERROR, OK, WARN, Status

from ..convert import config_to_settings, design_to_msg, is_simulated, metrics_from_msgs, metrics_to_dict
from ..diagnostics import PublishCounter, status_path
from ..params import CONFIG_SPEC, ParameterSpec, check_parameters, declare, refuse_unknown, truck_config, values_of
from ..qos import latched_qos
from ..runtime import run_node
from ..twin_node import TwinNode
from .dispatch import SERVICE_TYPE, SimulatorDispatch
from .recording import EpisodeRecording

PARAMETERS = (
    ParameterSpec.local("algorithm", "koa", "Optimisation algorithm", choices=PAPER_ALGORITHMS, read_only=True),
    ParameterSpec.local("population_size", 20, "Candidates per generation", "", 1, 100000, read_only=True),
    ParameterSpec.local("generations", 50, "Generations after the initial population", "", 0, 1000000, read_only=True),
    ParameterSpec.local("seed", 0, "Seed of the algorithm's random generator", "", 0, 2**31 - 1, read_only=True),
    ParameterSpec.local("koa_variant", "code", "KOA: the authors' program ('code') or the paper's text ('paper')",
                        choices=("code", "paper"), read_only=True),
    *(ParameterSpec.of(RunConfig, name, read_only=True) for name in ("duration_s", "warmup_s", "step_s")),
    ParameterSpec.of(RoadConfig, "speed_m_s", read_only=True),
    *(ParameterSpec.of(RoadConfig, name, read_only=True) for name in ("road_class", "road_seed", "correlated_tracks")),
    ParameterSpec.local("vehicle_preset", "paper", "Vehicle preset", choices=VEHICLE_PRESETS, read_only=True),
    CONFIG_SPEC,
    ParameterSpec.local("output_dir", "optimizer_output", "Directory of result.json, best_params.yaml, recordings/",
                        read_only=True),
    ParameterSpec.local("record_best", False, "Record and re-score the baseline and every new best design",
                        read_only=True),
    ParameterSpec.local("simulator_filter", "", "Regular expression the EvaluateBatch service name must match ('' = any)",
                        read_only=True),
    ParameterSpec.local("min_simulators", 1, "Simulators to wait for before the first evaluation", "", 1, 1000),
    ParameterSpec.local("autostart", True, "Start the run by itself once min_simulators can take work (else on "
                        "~/start: a job starts its optimisers ahead and runs them one after the other)", read_only=True),
    ParameterSpec.local("wait_for_subscribers", 0, "Start once optimizer_progress and /diagnostics have this many "
                        "subscribers (e.g. a recorder, so that it holds the whole run)", "", 0, 100, read_only=True),
    ParameterSpec.local("wait_for_simulators_s", 0.0, "Give up when no live simulator (or too few subscribers) for this "
                        "long (0 = forever)", "s", 0.0, 1.0e6),
    ParameterSpec.local("request_timeout_s", 120.0, "A simulator alive but silent this long on a request loses it "
                        "(a dead one is noticed within its heartbeat_lease_s)", "s", 0.1, 1.0e6),
    ParameterSpec.local("discovery_period_s", 0.5, "Period of the search for simulators", "s", 0.05, 60.0),
)


class OptimizerNode(TwinNode):
    """Runs one optimisation through simulators' EvaluateBatch services (see the module docstring)."""

    def __init__(self, **node_options: Any) -> None:
        super().__init__("optimizer", **node_options)
        p = self._p = declare(self, PARAMETERS)
        refuse_unknown(self)
        self.add_on_set_parameters_callback(lambda params: check_parameters(PARAMETERS, params))
        self.add_post_set_parameters_callback(self._on_parameters_set)
        base = truck_config(self, p)  # with a config file, the simulators must be started with the same one
        self._preset = "" if p["config"] else p["vehicle_preset"]  # RunSettings.vehicle_preset: "" = theirs
        self._config = TwinConfig(
            vehicle=base.vehicle, strut=base.strut,
            run=RunConfig(step_s=p["step_s"], duration_s=p["duration_s"], warmup_s=p["warmup_s"]),
            road=RoadConfig(road_class=p["road_class"], speed_m_s=p["speed_m_s"], road_seed=p["road_seed"],
                            correlated_tracks=p["correlated_tracks"]))
        settings = config_to_settings(self._config, vehicle_preset=self._preset)
        self._algo_params = {"variant": p["koa_variant"]} if p["algorithm"] == "koa" else {}
        pop, gens = p["population_size"], p["generations"]
        self.run = OptimisationRun(make_optimizer(p["algorithm"], BOUNDS_SI, pop_size=pop, budget=pop * (1 + gens),
                                                  seed=p["seed"], **self._algo_params), self._config)
        self._out = Path(p["output_dir"])
        self._out.mkdir(parents=True, exist_ok=True)
        self.counter = PublishCounter()
        self._progress_pub = self.counter.create(self, OptimizerProgress, "optimizer_progress", latched_qos(1000))
        self._diag_pub = self.counter.create(self, DiagnosticArray, "/diagnostics", 10)
        self.sims = SimulatorDispatch(self, self.run, settings, p["simulator_filter"], self._on_response,
                                      lambda text: self._publish_status(Status(self._status_name(), WARN, text)))
        self._discovery = self.create_timer(p["discovery_period_s"], self.sims.discover)
        self.create_timer(0.02, self._tick)
        self._start_requested = bool(p["autostart"])
        self.create_service(Trigger, "~/start", self._on_start)
        self.create_timer(1.0, self._on_status_timer)
        self._recordings: list[EpisodeRecording] = []
        self._action_clients: dict[str, ActionClient] = {}
        # the waits count from the first tick (sim time reads 0 before its first /clock)
        self._started: float | None = None
        self._no_sim_since: float | None = None
        self.get_logger().info(
            f"{p['algorithm']} population {pop}, {gens} generations (budget {self.run.optimizer.budget}), seed "
            f"{p['seed']}; {p['duration_s']:g} s class {p['road_class']} road seed {p['road_seed']}; waiting for "
            f"{p['min_simulators']} simulator(s) offering {SERVICE_TYPE}")

    def _on_parameters_set(self, parameters: list[Parameter]) -> None:
        self._p.update(values_of(PARAMETERS, parameters))
        self._discovery.timer_period_ns = int(self._p["discovery_period_s"] * 1e9)

    # ------------------------------------------------------------------ the run

    def _tick(self) -> None:
        if self.finished:
            return
        now, run = self.now_s(), self.run
        self._started = now if self._started is None else self._started
        self._no_sim_since = now if self._no_sim_since is None else self._no_sim_since
        if self.sims.alive():
            self._no_sim_since = now
        elif 0 < self._p["wait_for_simulators_s"] < now - self._no_sim_since:
            return self._abort(f"no live simulator offering {SERVICE_TYPE} for {self._p['wait_for_simulators_s']:g} s")
        if run.phase == "waiting" and self._start_requested and len(self.sims.ready()) >= self._p["min_simulators"]:
            if self._listened():
                run.start(now)
            elif 0 < self._p["wait_for_simulators_s"] < now - self._started:
                return self._abort(f"fewer than {self._p['wait_for_subscribers']} subscribers on optimizer_progress "
                                   f"and /diagnostics after {self._p['wait_for_simulators_s']:g} s")
        self.sims.tick(now, self._p["request_timeout_s"])
        recording = next((r for r in self._recordings if r.outcome is None), None)  # one at a time
        if recording is not None and run.baseline is not None:
            namespaces = [name.rsplit("/", 1)[0] for name in self.sims.ready()]
            alive = [name.rsplit("/", 1)[0] for name in self.sims.alive()]
            recording.advance(now, namespaces, self._action_clients, run.baseline, alive)
        if run.done and all(r.outcome is not None for r in self._recordings):
            if run.failure:
                return self._abort(run.failure)
            self._finish()

    def _on_start(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        if self._start_requested:
            response.success, response.message = False, f"already started ({self.run.phase})"
        else:
            self._start_requested = True
            self._started = self.now_s()  # (the subscribers' wait counts from here)
            response.success, response.message = True, "starting once the simulators are ready"
        return response

    def _listened(self) -> bool:
        need = self._p["wait_for_subscribers"]
        return need == 0 or (self._progress_pub.get_subscription_count() >= need
                             and self._diag_pub.get_subscription_count() >= 1)

    def _on_response(self, item: WorkItem, response: Any) -> None:
        if not self.run.is_current(item.token):
            return  # an answer to a batch already completed elsewhere
        if not response.success:
            return self._abort(f"simulator {item.worker} refused the batch: {response.reason}")
        rows = [(metrics_from_msgs([m]) if is_simulated(m) else None, m) for m in response.metrics]
        outcome = self.run.deliver(item, rows)
        if outcome is not None:
            self._after_batch(outcome)

    def _after_batch(self, outcome: BatchOutcome) -> None:
        if outcome.improved or outcome.generation < 0:
            label = "baseline" if outcome.generation < 0 else f"generation_{outcome.generation:04d}_best"
            if self._p["record_best"]:
                self._recordings.append(EpisodeRecording(
                    self, label, outcome.best_x.copy(), outcome.best_fitness, self._out / "recordings" / label,
                    self._config, self._preset, self._p["request_timeout_s"]))
        if outcome.generation >= 0:
            self._publish_progress(outcome)

    def _publish_progress(self, outcome: BatchOutcome) -> None:
        o, f = self.run.optimizer, outcome.fitness
        msg = OptimizerProgress()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.algorithm = o.name
        settings = {"population_size": o.pop_size, "generations": self._p["generations"], "seed": self._p["seed"],
                    "budget": o.budget, **self._algo_params}
        msg.settings = [KeyValue(key=k, value=str(v)) for k, v in settings.items()]
        msg.generation, msg.evaluations, msg.budget, msg.population_size = o.generation, o.evaluations, o.budget, o.pop_size
        msg.best_fitness = float(o.f_best)
        msg.best_params = design_to_msg(SuspensionDesign.from_vector(o.x_best))
        msg.best_feasible = self.run.best_feasible
        finite = f[np.isfinite(f)]
        stats = (finite.min(), finite.mean(), finite.max(), finite.std()) if finite.size else (math.inf,) * 3 + (0.0,)
        (msg.population_fitness_min, msg.population_fitness_mean, msg.population_fitness_max,
         msg.population_fitness_std) = (float(v) for v in stats)
        msg.population_feasible_count = int(np.count_nonzero(outcome.feasible))
        self._progress_pub.publish(msg)
        self.get_logger().info(f"generation {o.generation}: best fitness {o.f_best:.6f} after {o.evaluations} evaluations")

    # ------------------------------------------------------------------ end

    def _finish(self) -> None:
        run, p = self.run, self._p
        best: RunMetrics | None = run.best_payload
        result = run.result_record(
            self.now_s(), algorithm_params=self._algo_params, seed=p["seed"],
            settings={"vehicle_preset": p["vehicle_preset"], "config": p["config"], "road": self._config.road.to_dict(),
                      "run": self._config.run.to_dict()},
            best={"metrics": metrics_to_dict(best) if best is not None else None},
            baseline={"metrics": metrics_to_dict(run.baseline_payload)},
            simulator_events=self.sims.events, recordings=[r.outcome for r in self._recordings],
            params_file=str(self._out / "best_params.yaml"))
        # best_params.yaml first, result.json last, each whole at once (a new file renamed into
        # place): a reader that waits for result.json finds both complete
        _write_whole(self._out / "best_params.yaml", params_file_text(
            run.best_design(), comment=f"Best design of {result['algorithm']} (seed {p['seed']}, fitness "
                                       f"{run.optimizer.f_best:.6g}).\nLoad with: ros2 run hp_ros simulator --ros-args "
                                       "--params-file best_params.yaml"))
        _write_whole(self._out / "result.json", json.dumps(result, indent=2, allow_nan=False) + "\n")
        self.get_logger().info(f"done: best fitness {run.optimizer.f_best:.6f}; wrote {self._out / 'result.json'}")
        self.finished = True

    def _abort(self, why: str) -> None:
        self.get_logger().error(f"optimisation stopped: {why}")
        self._publish_status(Status(self._status_name(), ERROR, why))
        self.run.abort(why)
        self.exit_code = 1
        self.finished = True

    def _status_name(self) -> str:
        return f"{status_path(self)}/simulators"

    def _on_status_timer(self) -> None:
        self._publish_status()

    def _publish_status(self, status: Status | None = None) -> None:
        run = self.run
        if status is None:
            if run.phase in ("waiting", "baseline", "generations") and not self.sims.ready():
                status = Status(self._status_name(), WARN, "waiting for a simulator offering " + SERVICE_TYPE)
            else:
                status = Status(self._status_name(), OK, f"{run.phase}: generation {max(run.optimizer.generation, 0)}")
        status.values.update({"phase": run.phase, "simulators": ",".join(sorted(self.sims.simulators)),
                              "alive": len(self.sims.alive()), "ready": len(self.sims.ready()),
                              "designs_in_batch": run.pending_rows, "resubmitted_shards": run.resubmitted,
                              "evaluations": run.optimizer.evaluations})
        self.counter.report(self, self._diag_pub, [status])

    def final_report(self) -> None:
        self.counter.final_report(self, self._diag_pub)

    def close(self) -> None:
        for rec in self._recordings:
            rec.close()


def _write_whole(path: Path, text: str) -> None:
    """``text`` into ``path`` so that nobody ever reads it in part."""
    part = path.with_name(path.name + ".part")
    part.write_text(text)
    os.replace(part, path)


#: Every parameter of the node (its --help; the generated reference, docs/reference/parameters.md).
NODE_PARAMETERS = PARAMETERS


def main(args: Sequence[str] | None = None) -> int:
    """Console script ``optimizer`` (``ros2 run hp_ros optimizer``)."""
    return run_node(OptimizerNode, args, "optimizer", parameters=NODE_PARAMETERS)


if __name__ == "__main__":
    raise SystemExit(main())
