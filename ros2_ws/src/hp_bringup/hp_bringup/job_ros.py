"""The main job's own ROS side: it watches the graph, starts the live run, prints progress and
runs the two telemetry episodes (one node, spun only by the job's own thread).

Every wait is bounded and returns early when the job is asked to stop (``stop`` is set by
the job's SIGINT/SIGTERM handler); :class:`Interrupted` then unwinds the phase.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from typing import Any

from hp_sim.config import SuspensionDesign, TwinConfig

__all__ = ["Interrupted", "JobNode"]


#: How long the job watches the graph for another twin before its own nodes join it [s]:
#: three participant announcement periods (0.5 s, ros2_ws/fastdds.xml). A participant whose
#: first announcements did not lead to a match is found at the next periodic one; at Fast
#: DDS's default period (3 s) a 1 s watch missed a twin (tests/process/test_main_job.py).
#: The job's nodes load behind the start gate meanwhile.
DISCOVERY_SETTLE_S = 1.5


class Interrupted(Exception):
    """The job was asked to stop (a signal) while it waited."""


class JobNode:
    """rclpy context, node and executor of the main job (see the module docstring)."""

    def __init__(self, namespace: str, total_evaluations: int, stop: threading.Event) -> None:
        import rclpy
        from rclpy.action import ActionClient
        from rclpy.signals import SignalHandlerOptions
        from std_srvs.srv import Trigger

        from hp_msgs.action import RunEpisode
        from hp_msgs.msg import OptimizerProgress, RunMetrics
        from hp_ros.qos import latched_qos

        self._rclpy = rclpy
        self.ns = namespace
        self.stop = stop
        self.context = rclpy.Context()
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("main_job", context=self.context)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._total = total_evaluations
        self._done_before = 0
        self._started = time.monotonic()
        self._last_print = 0.0
        self.finished: set[str] = set()
        #: Why the job cannot go on ('' while it can): a node process it needs has exited.
        self.watch: Callable[[], str] = lambda: ""
        self.live_metrics: list[Any] = []
        # transient local, like the publishers: a late match still delivers what was sent
        self.node.create_subscription(OptimizerProgress, f"/{namespace}/optimizer_progress", self._on_progress,
                                      latched_qos(100))
        self.node.create_subscription(RunMetrics, f"/{namespace}/run_metrics", self.live_metrics.append, latched_qos(10))
        self._episodes: Any = ActionClient(self.node, RunEpisode, f"/{namespace}/run_episode")
        self._restart: Any = self.node.create_client(Trigger, f"/{namespace}/road/restart")
        self._goal_type, self._trigger_type, self._trigger_cls = RunEpisode.Goal, Trigger.Request, Trigger

    # ------------------------------------------------------------------ waiting

    def spin_until(self, done: Callable[[], bool], timeout_s: float, what: str) -> None:
        """Spin until ``done()``; RuntimeError naming ``what`` after ``timeout_s``; Interrupted on stop."""
        if not self.spin_for(done, timeout_s, what):
            raise RuntimeError(f"timed out after {timeout_s:g} s waiting for {what}")

    def spin_for(self, done: Callable[[], bool], timeout_s: float, what: str) -> bool:
        """Spin until ``done()`` or ``timeout_s`` passed; returns ``done()``. Interrupted on stop,
        RuntimeError naming ``what`` when a node of the job died."""
        deadline = time.monotonic() + timeout_s
        while not done():
            if self.stop.is_set():
                raise Interrupted(what)
            dead = self.watch()
            if dead:
                raise RuntimeError(f"{dead}, while waiting for {what}")
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.05)
        return True

    def spin_while(self, alive: Callable[[], bool]) -> None:
        while alive():
            if self.stop.is_set():
                raise Interrupted("an optimiser")
            dead = self.watch()
            if dead:
                raise RuntimeError(f"{dead}, while an optimiser ran")
            self.executor.spin_once(timeout_sec=0.1)

    def node_names(self) -> set[str]:
        return {f"{ns.rstrip('/')}/{name}" for name, ns in self.node.get_node_names_and_namespaces()}

    def subscribed_by(self, topic: str, node_fqn: str) -> bool:
        return any(f"{i.node_namespace.rstrip('/')}/{i.node_name}" == node_fqn
                   for i in self.node.get_subscriptions_info_by_topic(topic))

    def other_twin(self, settle_s: float = DISCOVERY_SETTLE_S) -> str | None:
        """The name of a simulator already in this namespace (another twin), after discovery settled."""
        deadline = time.monotonic() + settle_s
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.1)
        found = sorted(n for n in self.node_names() if n.startswith(f"/{self.ns}/"))
        return found[0] if found else None

    # ------------------------------------------------------------------ the live run

    def start_live_run(self) -> None:
        """Start the road stream once the simulator and the recorder are subscribed."""
        self.spin_until(lambda: self._restart.service_is_ready(), 60.0, "the road node's ~/restart service")
        topics = [f"/{self.ns}/road", f"/{self.ns}/ride_state", f"/{self.ns}/imu", "/clock", f"/{self.ns}/run_metrics"]
        self.spin_until(lambda: self.subscribed_by(f"/{self.ns}/road", f"/{self.ns}/simulator")
                        and all(self.subscribed_by(t, "/recorder") for t in topics), 60.0,
                        "the simulator and the recorder to subscribe to the live topics")
        answer = self.call(self._restart, self._trigger_type(), "the road stream to start")
        if not answer.success:
            raise RuntimeError(f"the road node did not start its stream: {answer.message}")

    def start_optimizer(self, name: str, timeout_s: float = 60.0) -> None:
        """Call the ``~/start`` of the optimiser node ``name`` (started ahead with autostart off)."""
        client: Any = self.node.create_client(self._trigger_cls, f"/{self.ns}/{name}/start")
        try:
            self.spin_until(client.service_is_ready, timeout_s, f"the {name} node's ~/start service")
            answer = self.call(client, self._trigger_type(), f"{name} to start")
        finally:
            self.node.destroy_client(client)
        if not answer.success:
            raise RuntimeError(f"{name} did not start: {answer.message}")

    def live_run_metrics(self, duration_s: float) -> Any:
        """Wait for the scored metrics of the live run :meth:`start_live_run` started."""
        self.spin_until(lambda: bool(self.live_metrics), duration_s * 3.0 + 60.0, "the live run's metrics")
        return self.live_metrics[-1]

    def call(self, client: Any, request: Any, what: str, timeout_s: float = 30.0) -> Any:
        future = client.call_async(request)
        self.spin_until(future.done, timeout_s, what)
        return future.result()

    # ------------------------------------------------------------------ progress

    def algorithm_finished(self, evaluations: int) -> None:
        self._done_before += evaluations

    def _on_progress(self, msg: Any) -> None:
        done = self._done_before + msg.evaluations
        elapsed = time.monotonic() - self._started
        left = elapsed / done * (self._total - done) if done else math.nan
        final = msg.evaluations >= msg.budget
        if final:
            if msg.algorithm in self.finished:
                return  # a repeat from the publisher's history
            self.finished.add(msg.algorithm)
        if final or time.monotonic() - self._last_print > 1.0:
            self._last_print = time.monotonic()
            self._line(msg.algorithm, msg.generation, msg.evaluations, msg.budget, msg.best_fitness, elapsed, left)

    @staticmethod
    def _line(algorithm: str, generation: int, evaluations: int, budget: int, best: float, elapsed: float,
              left: float) -> None:
        print(f"  {algorithm.upper():4s} generation {generation:3d}  evaluations {evaluations:5d}/{budget}"
              f"  best fitness {best:.6f}  elapsed {elapsed:5.0f} s  time left ~{left:4.0f} s", flush=True)

    def final_line(self, result: dict[str, Any]) -> None:
        """The last progress line from the optimiser's result when its topic was missed."""
        if result["algorithm"] in self.finished:
            return
        self.finished.add(result["algorithm"])
        done = self._done_before + result["evaluations"]
        elapsed = time.monotonic() - self._started
        self._line(result["algorithm"], result["generations"], result["evaluations"], result["budget"],
                   result["best"]["fitness"], elapsed, elapsed / done * (self._total - done))

    def drain(self, algorithm: str, timeout_s: float = 3.0) -> None:
        """Spin until the final progress message of ``algorithm`` was printed (bounded)."""
        deadline = time.monotonic() + timeout_s
        while algorithm not in self.finished and time.monotonic() < deadline and not self.stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    # ------------------------------------------------------------------ episodes

    def run_episode(self, design: SuspensionDesign, cfg: TwinConfig, preset: str, timeout_s: float = 300.0) -> Any:
        from hp_ros.actions import send_goal
        from hp_ros.convert import config_to_settings, design_to_msg

        self.spin_until(lambda: self._episodes.server_is_ready(), 30.0, f"the RunEpisode server /{self.ns}/run_episode")
        goal = self._goal_type()
        goal.params = design_to_msg(design)
        goal.settings = config_to_settings(cfg, preset, publish_telemetry=True)
        try:
            handle = send_goal(self._episodes, goal, f"/{self.ns}/run_episode",
                               lambda f, t: self.spin_for(f.done, t, "the episode goal's answer"),
                               log=self.node.get_logger().warning)
        except TimeoutError as err:
            raise RuntimeError(str(err)) from None
        if handle is None or not handle.accepted:
            raise RuntimeError("the simulator rejected the episode goal")
        result = handle.get_result_async()
        self.spin_until(result.done, timeout_s, "the episode")
        answer = result.result()
        if answer is None or not answer.result.success:
            raise RuntimeError(f"episode failed: {answer.result.reason if answer is not None else 'no result'}")
        return answer.result

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.context)
