"""The simulator's worker node: episodes (action ``run_episode``) and batches (service
``evaluate_batch``), spun by their own executor thread so a long run never blocks the
simulator's live path or its parameter services (see :mod:`.simulator_node`).

It reads the simulator's design, run defaults, cost limits and scorer; it owns the episode
publishers (``episode/road``, ``episode/ride_state``) and counts the work in progress, so that
a shutdown can let a running episode abort with "simulator shutting down" and answer first.

Every request is answered: whatever a run raises (a refused setting, a request above the cost
limits, a diverged design, a vanished road CSV, a MemoryError) becomes success false with a
reason (:func:`hp_sim.scoring.failure_reason`), and the worker goes on serving.
"""

from __future__ import annotations

import dataclasses
import threading
from typing import TYPE_CHECKING, Any

import numba
import numpy as np
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.parameter import Parameter

from hp_msgs.action import RunEpisode
from hp_msgs.msg import RideState, RoadExcitation
from hp_msgs.srv import EvaluateBatch
from hp_sim.config import TwinConfig, as_corner_design
from hp_sim.episode import Episode
from hp_sim.scoring import failure_reason

from ..convert import design_from_msg, metrics_to_msg, params_unset, settings_to_config, unsimulated_metrics_msg
from ..qos import stream_qos
from ..telemetry.ride_codec import ride_state_cdr, road_excitation_cdr

if TYPE_CHECKING:
    from .simulator_node import SimulatorNode


class SimulatorWorker(Node):
    """Episodes and batches of ``sim`` (a node ``<name>_worker`` in the simulator's namespace)."""

    def __init__(self, sim: SimulatorNode) -> None:
        super().__init__(f"{sim.get_name()}_worker", namespace=sim.get_namespace(), context=sim.context,
                         cli_args=["--ros-args", "-r", f"__node:={sim.get_name()}_worker"],
                         parameter_overrides=[Parameter("use_sim_time", value=sim.get_parameter("use_sim_time").value)])
        self._sim = sim
        self.closing = False
        self.active = 0  # episodes and batches in progress
        self._lock = threading.Lock()
        self._episode_state_pub = sim.counter.create(self, RideState, "episode/ride_state", stream_qos())
        self._episode_road_pub = sim.counter.create(self, RoadExcitation, "episode/road", stream_qos())
        self.create_service(EvaluateBatch, "evaluate_batch", self._on_evaluate_batch,
                            callback_group=MutuallyExclusiveCallbackGroup())
        self._episodes = ActionServer(
            self, RunEpisode, "run_episode", self._execute_episode, callback_group=ReentrantCallbackGroup(),
            goal_callback=lambda goal: GoalResponse.ACCEPT, cancel_callback=lambda goal: CancelResponse.ACCEPT)

    def _set_threads(self) -> None:
        n = int(self._sim.p["num_threads"])
        numba.set_num_threads(n if 0 < n <= numba.config.NUMBA_NUM_THREADS else numba.config.NUMBA_NUM_THREADS)

    def _episode_config(self, params: Any, settings: Any) -> TwinConfig:
        design = self._sim.design if params_unset(params) else self._sim.checked(design_from_msg(params, "params."),
                                                                                 "params.")
        return dataclasses.replace(settings_to_config(settings, self._sim.base), design=as_corner_design(design))

    def _work(self, delta: int) -> None:
        with self._lock:
            self.active += delta

    def _execute_episode(self, goal_handle: Any) -> RunEpisode.Result:
        self._work(+1)
        try:
            return self._run_episode(goal_handle)
        finally:
            self._work(-1)

    def _run_episode(self, goal_handle: Any) -> RunEpisode.Result:
        config = None
        try:
            config = self._episode_config(goal_handle.request.params, goal_handle.request.settings)
            self._sim.limits.check(config.run)
            return self._episode(goal_handle, config)
        except Exception as err:  # every goal is answered, the worker lives on
            result = RunEpisode.Result()
            result.success = False
            result.reason = failure_reason(err, None if config is None else config.design,
                                           None if config is None else config.run, ["params"])
            if not isinstance(err, ValueError):
                self.get_logger().warning(f"run_episode refused: {result.reason}")
            if goal_handle.is_active:
                goal_handle.abort()
            return result

    def _episode(self, goal_handle: Any, config: TwinConfig) -> RunEpisode.Result:
        goal, result = goal_handle.request, RunEpisode.Result()
        road = self._sim.scorer.road(config)
        publish = bool(goal.settings.publish_telemetry)
        episode = Episode(config.design, config, road, max(1, round(self._sim.p["episode_chunk_s"] / config.run.step_s)),
                          full=publish)
        self._set_threads()
        feedback, rates = RunEpisode.Feedback(), road.elevation_rate_m_s
        for chunk in episode:
            if goal_handle.is_cancel_requested or self.closing:
                cancelled = goal_handle.is_cancel_requested
                goal_handle.canceled() if cancelled else goal_handle.abort()
                result.success = False
                result.reason = f"{'cancelled' if cancelled else 'simulator shutting down'} after {chunk.start} of " \
                                f"{chunk.n_steps} samples"
                return result
            if publish:
                self._publish_episode(range(chunk.start, chunk.done), chunk.rows, road, rates, config)
            feedback.samples_done = chunk.done
            feedback.sim_time_s = chunk.done * config.run.step_s
            feedback.progress_fraction = chunk.done / chunk.n_steps
            goal_handle.publish_feedback(feedback)
        if publish:  # the road's last sample (the run reads n + 1)
            self._publish_episode(range(episode.n_steps, episode.n_steps + 1), None, road, rates, config)
        metrics = episode.metrics()
        result.metrics = metrics_to_msg(metrics, 0, config.design, config,
                                        float(self._sim.scorer.objective(metrics, config, road)[0]), goal.settings)
        result.metrics.header.stamp = self.get_clock().now().to_msg()
        result.success, result.reason = True, ""
        goal_handle.succeed()
        return result

    def _publish_episode(self, samples: range, rows: np.ndarray | None, road: Any, rates: np.ndarray,
                         config: TwinConfig) -> None:
        """Publish road samples ``samples`` and, with ``rows`` (telemetry from ``samples[0]``
        on), their ride states, serialized in bulk (:func:`~hp_ros.telemetry.ride_codec.ride_state_cdr`);
        a topic nobody subscribes to is skipped (checked per chunk)."""
        k = np.arange(samples.start, samples.stop, dtype=np.uint64)
        step_s = config.run.step_s
        stamps = np.round(k.astype(float) * step_s * 1e9).astype(np.int64)
        if self._episode_road_pub.get_subscription_count() > 0:
            for raw in road_excitation_cdr(road.elevation_m[samples.start:samples.stop], rates[samples.start:samples.stop],
                                           k, stamps, step_s, config.road.speed_m_s):
                self._episode_road_pub.publish(raw)
        if rows is not None and self._episode_state_pub.get_subscription_count() > 0:
            for raw in ride_state_cdr(rows[: len(samples)], k, stamps, self._sim.vehicle.static_strut_load_n(),
                                      self._sim.p["frame_id"]):
                self._episode_state_pub.publish(raw)

    def _on_evaluate_batch(self, request: EvaluateBatch.Request, response: EvaluateBatch.Response):
        self._work(+1)
        try:
            return self._evaluate_batch(request, response)
        finally:
            self._work(-1)

    def _evaluate_batch(self, request: EvaluateBatch.Request, response: EvaluateBatch.Response):
        designs, config = None, None
        try:
            if len(request.designs) == 0:
                raise ValueError("designs = [] is invalid; allowed: at least one design")
            designs = [self._sim.design if params_unset(d) else self._sim.checked(
                design_from_msg(d, f"designs[{i}]."), f"designs[{i}].", topped_out_ok=True)
                for i, d in enumerate(request.designs)]
            config = settings_to_config(request.settings, self._sim.base)
            self._sim.limits.check(config.run, len(designs))
            return self._batch_response(request, response, designs, config)
        except Exception as err:  # every request is answered, the worker lives on
            response.success = False
            response.reason = failure_reason(err, designs, None if config is None else config.run)
            response.metrics, response.fitness = [], []
            if not isinstance(err, ValueError):
                self.get_logger().warning(f"evaluate_batch refused: {response.reason}")
            return response

    def _batch_response(self, request: EvaluateBatch.Request, response: EvaluateBatch.Response, designs: list[Any],
                        config: TwinConfig) -> EvaluateBatch.Response:
        self._set_threads()
        assessed = self._sim.scorer.evaluate(designs, config)
        stamp = self.get_clock().now().to_msg()
        for i, design in enumerate(designs):
            row = assessed.metrics_row(i)
            if row is None or assessed.metrics is None:
                msg = unsimulated_metrics_msg(design, config, request.settings)
            else:
                msg = metrics_to_msg(assessed.metrics, row, design, config, float(assessed.objective[i]), request.settings)
            msg.header.stamp = stamp
            response.metrics.append(msg)
        response.success, response.reason = True, ""
        response.fitness = [float(f) for f in assessed.fitness]
        return response

    def close(self) -> None:
        self.closing = True
        self._episodes.destroy()
        self.destroy_node()
