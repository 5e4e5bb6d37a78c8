"""Optimiser node: tunes the six strut parameters by calling simulators over ROS.

``ros2 run hp_optimizer optimizer --ros-args -p algorithm:=koa -p population_size:=20 -p generations:=50``

A thin adapter over the pure cores: the algorithm is :mod:`hp_optimizer.optimize`'s
ask/tell optimiser (KOA, GA, PSO or GWO) built exactly as :func:`~hp_optimizer.optimize.minimize`
builds it, every fitness is :func:`hp_optimizer.problem.fitness` of the metrics the
simulators return (RunMetrics -> RideMetrics by :mod:`hp_ros.convert`, exactly), and
the spreading of a generation over simulators is :mod:`hp_optimizer.dispatch`. So with the
same seed and road the result equals the library's ``minimize`` on a
:class:`~hp_optimizer.problem.SuspensionProblem`.

Run: discovers simulators at run time (every service of type hp_msgs/srv/EvaluateBatch,
any namespace, optionally filtered by ``simulator_filter``), waits for
``min_simulators``, scores the baseline design (Table 2 level 2) first, then each
generation, split into one shard per ready simulator. A simulator that disappears from
the graph or does not answer within ``request_timeout_s`` is reported on /diagnostics and
its shard re-submitted to another one; with none left the node waits (and says so) until
one returns. Progress: hp_msgs/OptimizerProgress on ``optimizer_progress`` after every
generation. With ``record_best`` the baseline and every new best design are run again as
an episode (RunEpisode, full-rate telemetry), their ``episode/ride_state`` recorded to an
MCAP bag (:class:`hp_bag.writer.BagWriter`) and the bag re-scored offline
(:func:`hp_ros.telemetry.score.score_log` -> fitness); both scores are in the result.

Output (``output_dir``): ``result.json`` (settings, best design and fitness, its metrics,
history, evaluations per simulator, re-submissions, recordings) and ``best_params.yaml``,
a ``--params-file`` that sets a simulator's design parameters. The node exits 0 when done,
1 when the run cannot go on (a simulator refuses the settings; no simulator within
``wait_for_simulators_s``).
"""

from __future__ import annotations

import json
import math
import re
import time
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.action import ActionClient
from rclpy.node import Node
from rclpy.parameter import Parameter

from hp_msgs.action import RunEpisode
from hp_msgs.msg import OptimizerProgress, RideState, RunMetrics, RunSettings
from hp_msgs.srv import EvaluateBatch

from hp_bag.reader import BagReader
from hp_bag.cdr import header_stamp_ns
from hp_bag.writer import BagWriter
from hp_sim.config import ISO8608_GQ_M3, VEHICLE_PRESETS, SuspensionDesign, TwinConfig
from ..common import ParameterSpec, check_parameters, declare, latched_qos, run_node, stream_qos
from ..convert import (
    config_to_settings,
    design_to_msg,
    is_simulated,
    metrics_from_msgs,
    metrics_to_dict,
    params_file_text,
    settings_to_config,
)

from hp_optimizer.dispatch import GenerationDispatch
from hp_optimizer.optimize import get_algorithm
from hp_optimizer.problem import BOUNDS_SI, describe_design, fitness

from ..telemetry.run_config import RUN_CONFIG_RECORD, run_config_metadata
from ..telemetry.score import score_log

SERVICE_TYPE = "hp_msgs/srv/EvaluateBatch"
ALGORITHMS = ("koa", "ga", "pso", "gwo")
#: Relative difference allowed between a batch fitness and its recording's re-score.
RESCORE_TOLERANCE = 1e-9

PARAMETERS = (
    ParameterSpec("algorithm", "koa", "Optimisation algorithm", choices=ALGORITHMS, read_only=True),
    ParameterSpec("population_size", 20, "Candidates per generation", 1, 100000, read_only=True),
    ParameterSpec("generations", 50, "Generations after the initial population", 0, 1000000, read_only=True),
    ParameterSpec("seed", 0, "Seed of the algorithm's random generator", 0, 2**31 - 1, read_only=True),
    ParameterSpec("koa_variant", "code", "KOA: the authors' program ('code') or the paper's text ('paper')",
                  choices=("code", "paper"), read_only=True),
    ParameterSpec("duration_s", 20.0, "Simulated duration of every run [s]", 1.0e-3, 1.0e5, read_only=True),
    ParameterSpec("warmup_s", 2.0, "Warm-up left out of every metric [s]", 0.0, 1.0e5, read_only=True),
    ParameterSpec("step_s", 1.0e-3, "Integrator step [s]", 1.0e-6, 5.0e-3, read_only=True),
    ParameterSpec("speed_m_s", 20.0, "Vehicle speed [m/s]", 0.1, 100.0, read_only=True),
    ParameterSpec("road_class", "C", "ISO 8608 road class", choices=tuple(ISO8608_GQ_M3), read_only=True),
    ParameterSpec("road_seed", 0, "Seed of the one road every design drives", 0, 2**31 - 1, read_only=True),
    ParameterSpec("correlated_tracks", False, "Correlated left/right tracks", read_only=True),
    ParameterSpec("vehicle_preset", "paper", "Vehicle preset", choices=VEHICLE_PRESETS, read_only=True),
    ParameterSpec("output_dir", "optimizer_output", "Directory of result.json, best_params.yaml, recordings/",
                  read_only=True),
    ParameterSpec("record_best", False, "Record and re-score the baseline and every new best design", read_only=True),
    ParameterSpec("simulator_filter", "", "Regular expression the EvaluateBatch service name must match ('' = any)",
                  read_only=True),
    ParameterSpec("min_simulators", 1, "Simulators to wait for before the first evaluation", 1, 1000),
    ParameterSpec("wait_for_simulators_s", 0.0, "Give up when no simulator is found for this long (0 = wait forever) [s]",
                  0.0, 1.0e6),
    ParameterSpec("request_timeout_s", 120.0, "A simulator silent this long on a request counts as lost [s]", 0.1, 1.0e6),
    ParameterSpec("discovery_period_s", 0.5, "Period of the search for simulators [s]", 0.05, 60.0),
)


@dataclass
class _Simulator:
    """One EvaluateBatch server, by its service name."""

    service: str
    client: Any
    namespace: str
    futures: dict[int, Any] = field(default_factory=dict)  # shard index -> pending future


@dataclass
class _Recording:
    """Re-scoring of one design: episode with telemetry -> bag -> score."""

    label: str
    x: np.ndarray
    batch_fitness: float
    path: Path
    simulator: str = ""
    writer: BagWriter | None = None
    topic_id: int = 0
    subscription: Any = None
    matched_since: float | None = None
    goal_sent: bool = False
    result: Any = None
    received: int = 0
    deadline: float = 0.0
    outcome: dict[str, Any] | None = None


class OptimizerNode(Node):
    """Runs one optimisation through simulators' EvaluateBatch services (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__("optimizer")
        self._p = declare(self, PARAMETERS)
        self.add_on_set_parameters_callback(lambda params: check_parameters(PARAMETERS, params))
        self.add_post_set_parameters_callback(self._on_parameters_set)
        p = self._p
        settings = RunSettings()
        settings.duration_s, settings.warmup_s, settings.step_s = p["duration_s"], p["warmup_s"], p["step_s"]
        settings.speed_m_s, settings.road_class = p["speed_m_s"], p["road_class"]
        settings.road_seed, settings.correlated_tracks = p["road_seed"], p["correlated_tracks"]
        settings.vehicle_preset = p["vehicle_preset"]
        self._config = settings_to_config(settings, TwinConfig.default(p["vehicle_preset"]))
        self._settings = config_to_settings(self._config, vehicle_preset=p["vehicle_preset"])
        self._filter = re.compile(p["simulator_filter"]) if p["simulator_filter"] else None
        pop, gens = p["population_size"], p["generations"]
        self._algo_params = {"variant": p["koa_variant"]} if p["algorithm"] == "koa" else {}
        cls = get_algorithm(p["algorithm"])
        # exactly as hp_optimizer.optimize.minimize builds it
        self._opt = cls(BOUNDS_SI, pop_size=pop, rng=np.random.default_rng(p["seed"]), budget=pop * (1 + gens),
                        **self._algo_params)
        self._out = Path(p["output_dir"])
        self._out.mkdir(parents=True, exist_ok=True)

        self._progress_pub = self.create_publisher(OptimizerProgress, "optimizer_progress", latched_qos(10))
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self._discovery = self.create_timer(p["discovery_period_s"], self._discover)
        self.create_timer(0.02, self._tick)
        self.create_timer(1.0, self._on_status_timer)

        self._sims: dict[str, _Simulator] = {}
        self._quarantine: dict[str, float] = {}  # service name -> monotonic time it may be used again
        self._events: list[dict[str, Any]] = []
        self._phase = "waiting"  # waiting -> baseline -> generations -> finishing -> done
        self._dispatch: GenerationDispatch | None = None
        self._batch_x: np.ndarray | None = None
        self._token = 0
        self._baseline_msg: RunMetrics | None = None
        self._baseline = None
        self._best_msg: RunMetrics | None = None
        self._best_feasible = False
        self._served: dict[str, int] = {}
        self._resubmitted = 0
        self._recordings: list[_Recording] = []
        self._action_clients: dict[str, ActionClient] = {}
        self._started = time.monotonic()
        self._run_started: float | None = None
        self._no_sim_since = time.monotonic()
        self.finished = False
        self.exit_code = 0
        self.get_logger().info(
            f"{p['algorithm']} population {pop}, {gens} generations (budget {self._opt.budget}), seed {p['seed']}; "
            f"{p['duration_s']:g} s class {p['road_class']} road seed {p['road_seed']}; waiting for "
            f"{p['min_simulators']} simulator(s) offering {SERVICE_TYPE}"
        )

    def _on_parameters_set(self, parameters: list[Parameter]) -> None:
        self._p.update({q.name: q.value for q in parameters if q.name in self._p})
        if any(q.name == "discovery_period_s" for q in parameters):
            self._discovery.timer_period_ns = int(self._p["discovery_period_s"] * 1e9)

    # ------------------------------------------------------------------ simulators

    def _discover(self) -> None:
        found = {name for name, types in self.get_service_names_and_types()
                 if SERVICE_TYPE in types and (self._filter is None or self._filter.search(name))}
        for name in sorted(found - set(self._sims)):
            namespace = name.rsplit("/", 1)[0]
            self._sims[name] = _Simulator(name, self.create_client(EvaluateBatch, name), namespace)
            self._event("found", name)
        for name in sorted(set(self._sims) - found):
            self._lose(name, "left the ROS graph")

    def _ready(self) -> list[_Simulator]:
        now = time.monotonic()
        return [s for s in self._sims.values()
                if self._quarantine.get(s.service, 0.0) <= now and s.client.service_is_ready()]

    def _lose(self, name: str, why: str) -> None:
        sim = self._sims.pop(name, None)
        if sim is None:
            return
        pending = len(sim.futures)
        for future in sim.futures.values():
            sim.client.remove_pending_request(future)
        sim.futures.clear()
        if self._dispatch is not None:
            shard = self._dispatch.fail(name)
            if shard is not None:
                self._resubmitted += 1
        self.destroy_client(sim.client)
        self._event("lost", name, f"{why}; {pending} request(s) pending, re-submitted to another simulator")
        self._publish_status(level=DiagnosticStatus.WARN, message=f"simulator {name} {why}")

    def _event(self, kind: str, name: str, detail: str = "") -> None:
        self._events.append({"time_s": round(time.monotonic() - self._started, 3), "event": kind, "simulator": name,
                             "detail": detail})
        text = f"simulator {name}: {kind}{': ' + detail if detail else ''}"
        if kind == "found":
            self.get_logger().info(text)
        else:
            self.get_logger().warning(text)

    # ------------------------------------------------------------------ the run

    def _tick(self) -> None:
        if self._phase == "done":
            return
        now = time.monotonic()
        ready = self._ready()
        if self._sims:
            self._no_sim_since = now
        elif self._p["wait_for_simulators_s"] > 0 and now - self._no_sim_since > self._p["wait_for_simulators_s"]:
            self._abort(f"no simulator offering {SERVICE_TYPE} for {self._p['wait_for_simulators_s']:g} s")
            return
        if self._phase == "waiting":
            if len(ready) < self._p["min_simulators"]:
                return
            self._phase = "baseline"
            self._run_started = now
            self._start_batch(np.array([SuspensionDesign().to_vector()]))
        if self._dispatch is not None:
            for name in self._dispatch.overdue(now, self._p["request_timeout_s"]):
                # not used again for a while, even while its service is still announced
                self._quarantine[name] = now + 3.0 * self._p["request_timeout_s"]
                if name in self._sims:
                    self._lose(name, f"did not answer within {self._p['request_timeout_s']:g} s")
                elif self._dispatch.fail(name) is not None:
                    self._resubmitted += 1
            ready = self._ready()
            self._send_work(ready)
        self._advance_recordings(now, ready)
        if self._phase == "finishing" and all(r.outcome is not None for r in self._recordings):
            self._finish()

    def _start_batch(self, x: np.ndarray) -> None:
        self._token += 1
        self._batch_x = x
        self._dispatch = GenerationDispatch(x.shape[0], max(1, len(self._ready())))

    def _send_work(self, ready: list[_Simulator]) -> None:
        d = self._dispatch
        for sim in ready:
            if d.busy(sim.service):
                continue
            shard = d.next_shard()
            if shard is None:
                return
            request = EvaluateBatch.Request()
            request.designs = [design_to_msg(SuspensionDesign.from_vector(self._batch_x[i])) for i in shard.rows]
            request.settings = self._settings
            d.assign(shard, sim.service, time.monotonic())
            future = sim.client.call_async(request)
            sim.futures[shard.index] = future
            future.add_done_callback(partial(self._on_response, sim.service, self._token, shard.index))

    def _on_response(self, service: str, token: int, shard_index: int, future: Any) -> None:
        sim = self._sims.get(service)
        if sim is not None:
            sim.futures.pop(shard_index, None)
        if token != self._token or self._dispatch is None:
            return  # an answer to a batch already completed elsewhere
        try:
            response = future.result()
        except Exception as err:  # the request failed in the middleware
            self._dispatch.fail(service)
            self._resubmitted += 1
            self._event("error", service, f"request failed: {err}")
            return
        if response is None:
            return
        if not response.success:
            self._abort(f"simulator {service} refused the batch: {response.reason}")
            return
        results = list(zip(response.metrics, response.fitness))
        if self._dispatch.complete(shard_index, service, results):
            self._served[service] = self._served.get(service, 0) + len(results)
        if self._dispatch.done:
            rows = self._dispatch.results()
            self._dispatch = None
            self._finish_batch(rows)

    def _finish_batch(self, rows: list[tuple[RunMetrics, float]]) -> None:
        msgs = [m for m, _ in rows]
        if self._phase == "baseline":
            if not is_simulated(msgs[0]):
                self._abort("the baseline design could not be simulated (topped-out strut with this geometry)")
                return
            self._baseline_msg = msgs[0]
            self._baseline = metrics_from_msgs(msgs)
            baseline_fitness = float(fitness(self._baseline, self._baseline)[0])
            self._queue_recording("baseline", np.array(SuspensionDesign().to_vector()), baseline_fitness)
            self._phase = "generations"
        else:
            simulated = np.array([is_simulated(m) for m in msgs])
            f = np.array([srv_fitness for _, srv_fitness in rows], dtype=float)  # topped-out rows: no metrics
            if simulated.any():
                f[simulated] = fitness(metrics_from_msgs([m for m, s in zip(msgs, simulated) if s]), self._baseline)
            before = self._opt.f_best
            self._opt.tell(f)
            k = int(np.argmin(f))
            if self._opt.generation == 0 or f[k] < before:
                self._best_msg = msgs[k]
                self._best_feasible = bool(msgs[k].feasible)
                self._queue_recording(f"generation_{self._opt.generation:04d}_best", self._opt.x_best.copy(),
                                      float(self._opt.f_best))
            self._publish_progress(f, [bool(m.feasible) for m in msgs])
        if self._opt.done:
            self._phase = "finishing"
        else:
            self._start_batch(self._opt.ask())

    def _publish_progress(self, f: np.ndarray, feasible: list[bool]) -> None:
        o = self._opt
        msg = OptimizerProgress()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.algorithm = o.name
        settings = {"population_size": o.pop_size, "generations": self._p["generations"], "seed": self._p["seed"],
                    "budget": o.budget, **self._algo_params}
        msg.settings = [KeyValue(key=k, value=str(v)) for k, v in settings.items()]
        msg.generation, msg.evaluations, msg.budget = o.generation, o.evaluations, o.budget
        msg.population_size = o.pop_size
        msg.best_fitness = float(o.f_best)
        msg.best_params = design_to_msg(SuspensionDesign.from_vector(o.x_best))
        msg.best_feasible = self._best_feasible
        finite = f[np.isfinite(f)]
        stats = (finite.min(), finite.mean(), finite.max(), finite.std()) if finite.size else (math.inf,) * 3 + (0.0,)
        (msg.population_fitness_min, msg.population_fitness_mean, msg.population_fitness_max,
         msg.population_fitness_std) = (float(v) for v in stats)
        msg.population_feasible_count = int(sum(feasible))
        self._progress_pub.publish(msg)
        self.get_logger().info(f"generation {o.generation}: best fitness {o.f_best:.6f} after {o.evaluations} evaluations")

    # ------------------------------------------------------------------ recordings

    def _queue_recording(self, label: str, x: np.ndarray, batch_fitness: float) -> None:
        if self._p["record_best"]:
            self._recordings.append(_Recording(label, x, batch_fitness, self._out / "recordings" / label))

    def _advance_recordings(self, now: float, ready: list[_Simulator]) -> None:
        rec = next((r for r in self._recordings if r.outcome is None), None)
        if rec is None:
            return
        if not rec.simulator:
            if not ready:
                return
            sim = ready[0]
            rec.simulator = sim.namespace
            topic = f"{sim.namespace}/episode/ride_state"
            rec.writer = BagWriter(rec.path, metadata={RUN_CONFIG_RECORD: run_config_metadata(self._design_config(rec.x))})
            rec.topic_id = rec.writer.add_topic(topic, "hp_msgs/msg/RideState")
            rec.subscription = self.create_subscription(RideState, topic, partial(self._on_recorded, rec),
                                                        stream_qos(), raw=True)
            if sim.namespace not in self._action_clients:
                self._action_clients[sim.namespace] = ActionClient(self, RunEpisode, f"{sim.namespace}/run_episode")
            rec.deadline = now + self._p["request_timeout_s"]
        client = self._action_clients[rec.simulator]
        if not rec.goal_sent:
            if rec.subscription.get_publisher_count() >= 1 and client.server_is_ready():
                rec.matched_since = rec.matched_since or now
            if rec.matched_since is not None and now - rec.matched_since >= 0.5:  # let the writer match us too
                goal = RunEpisode.Goal()
                goal.params = design_to_msg(SuspensionDesign.from_vector(rec.x))
                goal.settings = config_to_settings(self._config, self._p["vehicle_preset"], publish_telemetry=True)
                client.send_goal_async(goal).add_done_callback(partial(self._on_goal_response, rec))
                rec.goal_sent = True
                rec.deadline = now + self._p["request_timeout_s"]
        elif rec.result is not None and (rec.received >= self._config.run.n_steps or now > rec.deadline):
            self._score_recording(rec)
        if rec.outcome is None and now > rec.deadline:
            self._close_recording(rec, {"error": f"no complete episode within {self._p['request_timeout_s']:g} s"})

    def _design_config(self, x: np.ndarray) -> TwinConfig:
        from dataclasses import replace

        return replace(self._config, design=SuspensionDesign.from_vector(x))

    def _on_recorded(self, rec: _Recording, data: bytes) -> None:
        if rec.writer is None or rec.writer.finished:
            return
        stamp = header_stamp_ns(data) or 0
        rec.writer.write(rec.topic_id, data, stamp, stamp)
        rec.received += 1

    def _on_goal_response(self, rec: _Recording, future: Any) -> None:
        handle = future.result()
        if handle is None or not handle.accepted:
            self._close_recording(rec, {"error": "episode goal rejected"})
            return
        handle.get_result_async().add_done_callback(partial(self._on_episode_result, rec))

    def _on_episode_result(self, rec: _Recording, future: Any) -> None:
        result = future.result().result
        if not result.success:
            self._close_recording(rec, {"error": f"episode failed: {result.reason}"})
            return
        rec.result = result

    def _score_recording(self, rec: _Recording) -> None:
        rec.writer.finish()
        try:
            with BagReader(rec.path) as reader:
                scored = score_log(reader, config=self._design_config(rec.x))
            rescored = float(fitness(scored.metrics, self._baseline)[0])
        except ValueError as err:  # BagError: an incomplete or unreadable recording
            self._close_recording(rec, {"error": str(err)})
            return
        episode = float(fitness(metrics_from_msgs([rec.result.metrics]), self._baseline)[0])
        rel = abs(rescored - rec.batch_fitness) / max(abs(rec.batch_fitness), 1e-300)
        outcome = {"batch_fitness": rec.batch_fitness, "episode_fitness": episode, "rescored_fitness": rescored,
                   "relative_difference": rel, "agree": rel <= RESCORE_TOLERANCE, "samples": scored.samples}
        if rel > RESCORE_TOLERANCE:
            self.get_logger().error(f"recording {rec.label}: re-scored fitness {rescored!r} != batch {rec.batch_fitness!r}")
        self._close_recording(rec, outcome)

    def _close_recording(self, rec: _Recording, outcome: dict[str, Any]) -> None:
        if rec.writer is not None and not rec.writer.finished:
            rec.writer.finish()
        if rec.subscription is not None:
            self.destroy_subscription(rec.subscription)
            rec.subscription = None
        rec.outcome = {"label": rec.label, "bag": str(rec.path), "simulator": rec.simulator, **outcome}
        if "error" in outcome:
            self.get_logger().error(f"recording {rec.label}: {outcome['error']}")

    # ------------------------------------------------------------------ end

    def _finish(self) -> None:
        o = self._opt
        res = o.result()
        best = SuspensionDesign.from_vector(res.x_best)
        result = {
            "algorithm": res.algorithm,
            "algorithm_params": self._algo_params,
            "population_size": o.pop_size,
            "generations": res.generations,
            "budget": res.budget,
            "evaluations": res.evaluations,
            "seed": self._p["seed"],
            "settings": {"vehicle_preset": self._p["vehicle_preset"], "road": self._config.road.to_dict(),
                         "run": self._config.run.to_dict()},
            "best": {
                "x": [float(v) for v in res.x_best],
                "names": list(SuspensionDesign.VECTOR_NAMES),
                "design": describe_design(res.x_best),
                "fitness": res.f_best,
                "feasible": self._best_feasible,
                "metrics": metrics_to_dict(self._best_msg) if self._best_msg is not None else None,
            },
            "baseline": {"metrics": metrics_to_dict(self._baseline_msg)},
            "history": {"evaluations": res.history.evaluations.tolist(), "best_fitness": res.history.best_fitness.tolist()},
            "evaluations_by_simulator": dict(sorted(self._served.items())),
            "resubmitted_shards": self._resubmitted,
            "simulator_events": self._events,
            "recordings": [r.outcome for r in self._recordings],
            "wall_time_s": time.monotonic() - (self._run_started or self._started),
            "params_file": str(self._out / "best_params.yaml"),
        }
        (self._out / "result.json").write_text(json.dumps(_finite(result), indent=2, allow_nan=False) + "\n")
        (self._out / "best_params.yaml").write_text(params_file_text(
            best, comment=f"Best design of {res.algorithm} (seed {self._p['seed']}, fitness {res.f_best:.6g}).\n"
                          f"Load with: ros2 run hp_sim simulator --ros-args --params-file best_params.yaml"))
        self.get_logger().info(f"done: best fitness {res.f_best:.6f}; wrote {self._out / 'result.json'}")
        self._phase = "done"
        self.finished = True

    def _abort(self, why: str) -> None:
        self.get_logger().error(f"optimisation stopped: {why}")
        self._publish_status(level=DiagnosticStatus.ERROR, message=why)
        self._phase = "done"
        self.exit_code = 1
        self.finished = True

    def _on_status_timer(self) -> None:
        self._publish_status()

    def _publish_status(self, level: bytes | None = None, message: str = "") -> None:
        pending = 0 if self._dispatch is None else self._dispatch.n_rows
        if level is None:
            if self._phase in ("waiting", "baseline", "generations") and not self._ready():
                level, message = DiagnosticStatus.WARN, "waiting for a simulator offering " + SERVICE_TYPE
            else:
                level, message = DiagnosticStatus.OK, f"{self._phase}: generation {max(self._opt.generation, 0)}"
        status = DiagnosticStatus(level=level, name=f"{self.get_fully_qualified_name()}: simulators", message=message,
                                  hardware_id="hp_twin")
        values = {"phase": self._phase, "simulators": ",".join(sorted(self._sims)), "ready": len(self._ready()),
                  "designs_in_batch": pending, "resubmitted_shards": self._resubmitted,
                  "evaluations": self._opt.evaluations}
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        array.status = [status]
        self._diag_pub.publish(array)

    def close(self) -> None:
        for rec in self._recordings:
            if rec.writer is not None and not rec.writer.finished:
                rec.writer.finish()


def _finite(value: Any) -> Any:
    """Strict JSON: a non-finite float becomes its text ('inf', 'nan')."""
    if isinstance(value, float) and not math.isfinite(value):
        return repr(value)
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value


def main(args: Sequence[str] | None = None) -> int:
    """Console script ``optimizer`` (``ros2 run hp_optimizer optimizer``)."""
    return run_node(OptimizerNode, args, "optimizer")


if __name__ == "__main__":
    raise SystemExit(main())
