"""Re-scoring one design from a recording: an episode with full telemetry -> a bag -> a score.

The optimiser node (``record_best``) checks each new best design this way: it runs the
design again as a RunEpisode goal on a simulator, records that simulator's
``episode/ride_state`` raw into an MCAP bag (:class:`hp_bag.writer.BagWriter`), and scores
the bag offline (:func:`hp_ros.telemetry.score.score_log`, :func:`hp_sim.scoring.assess`);
the score must equal the batch fitness. :class:`EpisodeRecording` holds the ROS entities
of one such check and advances it one step per call of :meth:`EpisodeRecording.advance`.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
from rclpy.action import ActionClient
from rclpy.node import Node

from hp_bag.cdr import header_stamp_ns
from hp_bag.reader import BagReader
from hp_bag.writer import BagWriter
from hp_msgs.action import RunEpisode
from hp_msgs.msg import RideState
from hp_sim.config import SuspensionDesign, TwinConfig
from hp_sim.metrics import RideMetrics
from hp_sim.scoring import assess

from ..convert import config_to_settings, design_to_msg, metrics_from_msgs
from ..qos import stream_qos
from ..telemetry.run_config import RUN_CONFIG_RECORD, run_config_metadata
from ..telemetry.score import score_log

#: Relative difference allowed between a batch fitness and its recording's re-score.
RESCORE_TOLERANCE = 1e-9
#: Wait after the recording's subscription matched before the goal is sent (the episode
#: publisher must match it too) [s].
MATCH_SETTLE_S = 0.5


@dataclass
class EpisodeRecording:
    """One design (``x``, its batch fitness) to run again, record to ``path`` and re-score."""

    node: Node
    label: str
    x: np.ndarray
    batch_fitness: float
    path: Path
    config: TwinConfig
    vehicle_preset: str
    timeout_s: float
    simulator: str = ""
    outcome: dict[str, Any] | None = None

    def __post_init__(self) -> None:
        self._writer: BagWriter | None = None
        self._topic_id = 0
        self._subscription: Any = None
        self._client: ActionClient | None = None
        self._matched_since: float | None = None
        self._goal_sent = False
        self._result: Any = None
        self._received = 0
        self._deadline = 0.0
        self._attempt = 0

    @property
    def design_config(self) -> TwinConfig:
        return replace(self.config, design=SuspensionDesign.from_vector(self.x).corners())

    def advance(self, now: float, namespaces: list[str], clients: dict[str, ActionClient],
                baseline: RideMetrics, alive: list[str] | None = None) -> None:
        """One step: pick a simulator (the first of ``namespaces``), subscribe, send the goal
        once the topic matched, score once the episode's samples are in (or time out). A
        simulator that is no longer ``alive`` (its heartbeat lost) loses the episode at once:
        the recording starts again on another one."""
        if self.outcome is not None:
            return
        if self.simulator and alive is not None and self.simulator not in alive:
            self._abandon(f"simulator {self.simulator} died (liveliness lost) during the episode; "
                          "running it again on another simulator")
        if not self.simulator:
            if not namespaces:
                return
            self._open(namespaces[0], clients, now)
        client = self._client
        assert client is not None
        if not self._goal_sent:
            if self._subscription.get_publisher_count() >= 1 and client.server_is_ready():
                self._matched_since = self._matched_since or now
            if self._matched_since is not None and now - self._matched_since >= MATCH_SETTLE_S:
                goal = RunEpisode.Goal()
                goal.params = design_to_msg(SuspensionDesign.from_vector(self.x))
                goal.settings = config_to_settings(self.config, self.vehicle_preset, publish_telemetry=True)
                client.send_goal_async(goal).add_done_callback(partial(self._on_goal_response, self._attempt))
                self._goal_sent = True
                self._deadline = now + self.timeout_s
        elif self._result is not None and (self._received >= self.config.run.n_steps or now > self._deadline):
            self._score(baseline)
        if self.outcome is None and now > self._deadline:
            self.close({"error": f"no complete episode within {self.timeout_s:g} s"})

    def _abandon(self, why: str) -> None:
        """Drop the attempt on the current simulator: its partial bag, subscription and any
        late answer (callbacks of an old attempt are ignored)."""
        self.node.get_logger().warning(f"recording {self.label}: {why}")
        if self._writer is not None and not self._writer.finished:
            self._writer.finish()
        if self._subscription is not None:
            self.node.destroy_subscription(self._subscription)
        shutil.rmtree(self.path, ignore_errors=True)
        self._writer, self._subscription, self._client = None, None, None
        self.simulator, self._matched_since, self._goal_sent = "", None, False
        self._result, self._received, self._attempt = None, 0, self._attempt + 1

    def _open(self, namespace: str, clients: dict[str, ActionClient], now: float) -> None:
        self.simulator = namespace
        self.node.get_logger().info(f"recording {self.label}: episode on {namespace}")
        topic = f"{namespace}/episode/ride_state"
        self._writer = BagWriter(self.path, metadata={RUN_CONFIG_RECORD: run_config_metadata(self.design_config)})
        self._topic_id = self._writer.add_topic(topic, "hp_msgs/msg/RideState")
        self._subscription = self.node.create_subscription(RideState, topic, self._on_recorded, stream_qos(), raw=True)
        if namespace not in clients:
            clients[namespace] = ActionClient(self.node, RunEpisode, f"{namespace}/run_episode")
        self._client = clients[namespace]
        self._deadline = now + self.timeout_s

    def _on_recorded(self, data: bytes) -> None:
        if self._writer is None or self._writer.finished:
            return
        stamp = header_stamp_ns(data) or 0
        self._writer.write(self._topic_id, data, stamp, stamp)
        self._received += 1

    def _on_goal_response(self, attempt: int, future: Any) -> None:
        if attempt != self._attempt:
            return  # the answer of a simulator given up on
        handle = future.result()
        if handle is None or not handle.accepted:
            self.close({"error": "episode goal rejected"})
            return
        handle.get_result_async().add_done_callback(partial(self._on_episode_result, attempt))

    def _on_episode_result(self, attempt: int, future: Any) -> None:
        if attempt != self._attempt:
            return
        result = future.result().result
        if not result.success:
            self.close({"error": f"episode failed: {result.reason}"})
            return
        self._result = result

    def _score(self, baseline: RideMetrics) -> None:
        assert self._writer is not None
        self._writer.finish()
        cfg = self.design_config
        try:
            with BagReader(self.path) as reader:
                scored = score_log(reader, config=cfg)
            rescored = float(assess([cfg.design], scored.metrics, baseline, cfg).fitness[0])
        except ValueError as err:  # BagError: an incomplete or unreadable recording
            self.close({"error": str(err)})
            return
        episode = float(assess([cfg.design], metrics_from_msgs([self._result.metrics]), baseline, cfg).fitness[0])
        rel = abs(rescored - self.batch_fitness) / max(abs(self.batch_fitness), 1e-300)
        if rel > RESCORE_TOLERANCE:
            self.node.get_logger().error(f"recording {self.label}: re-scored fitness {rescored!r} != batch "
                                         f"{self.batch_fitness!r}")
        self.close({"batch_fitness": self.batch_fitness, "episode_fitness": episode, "rescored_fitness": rescored,
                    "relative_difference": rel, "agree": rel <= RESCORE_TOLERANCE, "samples": scored.samples})

    def close(self, outcome: dict[str, Any] | None = None) -> None:
        """Finish the bag, drop the subscription, keep the outcome (default: not finished)."""
        if self._writer is not None and not self._writer.finished:
            self._writer.finish()
        if self._subscription is not None:
            self.node.destroy_subscription(self._subscription)
            self._subscription = None
        if self.outcome is None:
            outcome = outcome or {"error": "the optimiser stopped before this recording was scored"}
            self.outcome = {"label": self.label, "bag": str(self.path), "simulator": self.simulator, **outcome}
            if "error" in outcome:
                self.node.get_logger().error(f"recording {self.label}: {outcome['error']}")
