"""Road-profile node: publishes the road under the four wheels, one sample per integrator step.

``ros2 run hp_ros road --ros-args -p source:=iso8608 -p road_seed:=3 -p rate_factor:=1.0``

Sources (parameter ``source``):

* ``iso8608``: the ISO 8608 random road of :func:`hp_sim.road.iso8608_road` for
  ``road_class``, ``speed_m_s``, ``road_seed``, ``correlated_tracks`` and the vehicle's wheelbase
  (``vehicle_preset``), ``duration_s`` long on a grid of ``step_s``. Deterministic: the
  same parameters give the same samples, bit for bit, as the library (and as the
  simulator's episodes with the same settings).
* ``csv``: a CSV file (``road_csv``: time_s, z_fl_m, z_fr_m, z_rl_m, z_rr_m), resampled
  onto the grid by :func:`hp_sim.road.load_road_csv`.
* ``topic``: relays ``road_in`` (e.g. a road topic replayed from a log) to ``road``,
  checking that no sample is lost or reordered.

Topic ``road`` (hp_msgs/RoadExcitation, relative, remappable): a stream of samples
0..n (n = duration_s / step_s; one more than a run of n steps records), ``sample_index``
counting from 0 in every stream, ``header.stamp`` = stream time (continuing across
restarts, so it never runs backwards). Paced by the node's clock at ``rate_factor`` x its
rate (real time; sim time with ``use_sim_time``): a timer publishes every sample that is
due, so the average rate is exact and a late tick catches up. Reliable, deep KEEP_LAST QoS
(:func:`hp_ros.qos.stream_qos`). A stream starts (with ``autostart``, else on ``~/restart``)
by the rule of :mod:`hp_ros.start_gate`: ``wait_for_subscribers`` matched and every node
named in ``wait_for_nodes`` subscribed. At its end a stream starts again if
``loop`` is true. Service ``~/restart`` (std_srvs/Trigger) starts a new stream at once, with
the road parameters then in effect.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger

from hp_msgs.msg import RoadExcitation
from hp_sim.config import VEHICLE_PRESETS, ConfigError, RoadConfig, RunConfig, VehicleParams
from hp_sim.csvtable import check_readable_file
from hp_sim.road import RoadProfile, iso8608_road, load_road_csv

from ..diagnostics import PublishCounter
from ..params import CONFIG_SPEC, ParameterSpec, check_parameters, clash_reason, declare, refuse_unknown, truck_config, values_of
from ..qos import stream_qos
from ..runtime import run_node
from ..start_gate import StartGate, subscriber_nodes
from ..telemetry.ride_codec import fill_road_excitation
from ..twin_node import TwinNode

SOURCES = ("iso8608", "csv", "topic")
#: Most samples one timer tick publishes (keeps the executor responsive when catching up).
MAX_BURST = 2000
#: Stream states of RoadNode._next besides a sample index.
WAITING, IDLE = -1, -2
#: Timer period while no stream runs [s].
IDLE_PERIOD_S = 0.02
PARAMETERS = (
    ParameterSpec.local("source", "iso8608", "Where the road comes from", choices=SOURCES, read_only=True),
    ParameterSpec.of(RoadConfig, "road_class"),
    ParameterSpec.of(RoadConfig, "speed_m_s"),
    ParameterSpec.of(RoadConfig, "road_seed"),
    ParameterSpec.of(RoadConfig, "correlated_tracks"),
    ParameterSpec.local("vehicle_preset", "paper", "Vehicle whose wheelbase sets the front-to-rear delay",
                        choices=VEHICLE_PRESETS),
    CONFIG_SPEC,
    ParameterSpec.of(RunConfig, "step_s"),
    ParameterSpec.of(RunConfig, "duration_s"),
    ParameterSpec.local("road_csv", "", "Road CSV file for source 'csv' (columns time_s, z_fl_m, z_fr_m, z_rl_m, z_rr_m)"),
    ParameterSpec.local("rate_factor", 1.0, "Publish at real time x this factor", "", 0.01, 1000.0),
    ParameterSpec.local("loop", False, "Start a new stream when one ends"),
    ParameterSpec.local("autostart", True, "Start the first stream by itself (else on ~/restart)", read_only=True),
    ParameterSpec.local("wait_for_subscribers", 1, "Start a stream once this many subscriptions are matched", "", 0, 100),
    ParameterSpec.local("wait_for_nodes", "", "Start a stream only once these nodes subscribe to road (comma-separated "
                        "node names, relative ones in this node's namespace; '' = none)"),
    ParameterSpec.local("frame_id", "road", "header.frame_id of the samples"),
    ParameterSpec.local("max_run_samples", 2_000_000, "Longest stream (duration_s / step_s) this node generates "
                        "or loads", "", 2, 100_000_000),
)
#: Parameters that define the road (take effect at the next stream).
ROAD_PARAMETERS = ("road_class", "speed_m_s", "road_seed", "correlated_tracks", "vehicle_preset", "step_s", "duration_s",
                   "road_csv", "max_run_samples")


_NO_ROAD = RoadProfile(np.zeros(1), np.zeros((1, 4)))


class RoadNode(TwinNode):
    """Publishes RoadExcitation samples from a generated road, a CSV file, or a relayed topic."""

    def __init__(self, **node_options: Any) -> None:
        super().__init__("road", **node_options)
        self._p = declare(self, PARAMETERS)
        refuse_unknown(self)
        self._truck = truck_config(self, self._p)  # the wheelbase: of the config file, else of the preset
        # (a relay has no road of its own; an empty profile stands in)
        self._profile = self._make_profile(self._p) if self._p["source"] != "topic" else _NO_ROAD
        self._proposed_profile: RoadProfile | None = None
        self.counter = PublishCounter()
        self._publisher = self.counter.create(self, RoadExcitation, "road", stream_qos())
        self._gate = StartGate(self, [self._publisher], self._p["wait_for_nodes"], self._p["wait_for_subscribers"])
        self._diag_pub = self.counter.create(self, DiagnosticArray, "/diagnostics", 10)
        self.create_timer(1.0, self._on_diagnostics_timer)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._on_parameters_set)
        self._stream_offset = 0  # samples of the streams before this one (for the stamps)
        self._next = 0  # next sample index to publish, or WAITING / IDLE
        self._start_ns = 0
        self._step = float(self._p["step_s"])  # step and speed of the stream being published
        self._speed = float(self._p["speed_m_s"])
        self.streams_done = 0
        self._msg = RoadExcitation()
        if self._p["source"] == "topic":
            self._relay_expected = 0
            self.create_subscription(RoadExcitation, "road_in", self._relay, stream_qos())
            self.get_logger().info(f"relaying {self.resolve_topic_name('road_in')} -> {self._publisher.topic}")
        else:
            self._next = WAITING if self._p["autostart"] else IDLE
            self._timer = self.create_timer(self._period_s(), self._tick)
            self.create_service(Trigger, "~/restart", self._on_restart)
            n = self._profile.elevation_m.shape[0]
            self.get_logger().info(
                f"{self._p['source']} road, {n} samples of {self._p['step_s']:g} s on {self._publisher.topic} "
                f"at {self._p['rate_factor']:g} x real time"
            )

    # ------------------------------------------------------------------ road

    def _make_profile(self, p: dict[str, Any]) -> RoadProfile:
        run = RunConfig(step_s=p["step_s"], duration_s=p["duration_s"], warmup_s=0.0)
        if run.n_steps > p["max_run_samples"]:
            raise ConfigError("duration_s / step_s", run.n_steps,
                              f"<= max_run_samples = {p['max_run_samples']} (a shorter duration_s, a longer step_s, "
                              f"or a larger max_run_samples)")
        if p["source"] == "csv":
            try:
                check_readable_file("road_csv", p["road_csv"], "road CSV file")
                return load_road_csv(p["road_csv"], run)
            except OSError as err:  # unreadable: permissions, I/O
                raise ConfigError("road_csv", p["road_csv"], f"a readable road CSV file ({err.strerror})") from None
        road = RoadConfig(road_class=p["road_class"], speed_m_s=p["speed_m_s"], road_seed=p["road_seed"],
                          correlated_tracks=p["correlated_tracks"])
        vehicle = self._truck.vehicle if p["config"] else VehicleParams.preset(p["vehicle_preset"])
        return iso8608_road(road, vehicle, run)

    def _sample(self, k: int, z: np.ndarray, rate: np.ndarray) -> RoadExcitation:
        """Sample k of the current stream (a reused message: publish() serialises it at once)."""
        return fill_road_excitation(
            self._msg, z, rate, sample_index=k, stamp_ns=int(round((self._stream_offset + k) * self._step * 1e9)),
            sample_period_s=self._step, speed_m_s=self._speed, frame_id=self._p["frame_id"],
        )

    # ------------------------------------------------------------------ streaming

    def _period_s(self) -> float:
        """Timer period: one sample per tick at real time, never below 1 ms (ticks catch
        up); 20 ms while no stream runs."""
        if self._next < 0:
            return IDLE_PERIOD_S
        return min(max(self._p["step_s"] / self._p["rate_factor"], 1.0e-3), 5.0e-3)

    def _set_state(self, next_sample: int) -> None:
        self._next = next_sample
        self._timer.timer_period_ns = int(self._period_s() * 1e9)

    def _tick(self) -> None:
        if self._next == IDLE:
            return
        if self._next == WAITING:
            if not self._gate.ready():
                return
            self.get_logger().info(f"stream {self.streams_done + 1} starts: {self._gate.describe()}")
            # the stream's road is fixed when it starts; parameter changes apply to the next one
            self._z, self._rates = self._profile.elevation_m, self._profile.elevation_rate_m_s
            self._step, self._speed = float(self._p["step_s"]), float(self._p["speed_m_s"])
            self._set_state(0)
            self._start_ns = self.get_clock().now().nanoseconds
        n = self._z.shape[0]
        elapsed_s = (self.get_clock().now().nanoseconds - self._start_ns) * 1e-9
        due = min(n, int(elapsed_s * self._p["rate_factor"] / self._step) + 1, self._next + MAX_BURST)
        try:
            for k in range(self._next, due):
                self._publisher.publish(self._sample(k, self._z[k], self._rates[k]))
        except RuntimeError:  # RCLError: the context went down (SIGINT/SIGTERM) during this tick
            if rclpy.ok(context=self.context):
                raise
            return
        self._next = max(self._next, due)
        if self._next >= n:
            self._stream_offset += n
            self.streams_done += 1
            self.get_logger().info(f"stream {self.streams_done} complete: {n} samples")
            self._set_state(WAITING if self._p["loop"] else IDLE)

    def _on_diagnostics_timer(self) -> None:
        self.counter.report(self, self._diag_pub, [])

    def final_report(self) -> None:
        self.counter.final_report(self, self._diag_pub)

    def _on_restart(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        if self._next > 0:
            self._stream_offset += self._next
        self._set_state(WAITING)
        response.success = True
        response.message = f"new stream of {self._profile.elevation_m.shape[0]} samples"
        return response

    def _relay(self, msg: RoadExcitation) -> None:
        if msg.sample_index != self._relay_expected and msg.sample_index != 0:
            self.get_logger().error(
                f"road_in: sample {msg.sample_index} arrived, expected {self._relay_expected}: lost or reordered"
            )
        self._relay_expected = msg.sample_index + 1
        self._publisher.publish(msg)

    # ------------------------------------------------------------------ parameters

    def _on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        result = check_parameters(PARAMETERS, parameters)
        if not result.successful:
            return result
        proposed = {**self._p, **values_of(PARAMETERS, parameters)}
        try:
            subscriber_nodes(proposed["wait_for_nodes"], self.get_namespace())
        except ValueError as err:
            return SetParametersResult(successful=False, reason=str(err))
        if self._p["config"] and any(p.name == "vehicle_preset" for p in parameters):
            return SetParametersResult(successful=False, reason=f"vehicle_preset: the vehicle is {self._p['config']}'s")
        if self._p["source"] != "topic" and any(p.name in ROAD_PARAMETERS for p in parameters):
            try:
                proposed_profile = self._make_profile(proposed)
            except ValueError as err:
                return SetParametersResult(successful=False, reason=clash_reason(err, parameters))
            except MemoryError:
                return SetParametersResult(successful=False, reason="this road does not fit in memory: a shorter "
                                           "duration_s, a longer step_s or a smaller max_run_samples")
            self._proposed_profile = proposed_profile
        return SetParametersResult(successful=True)

    def _on_parameters_set(self, parameters: list[Parameter]) -> None:
        self._p.update(values_of(PARAMETERS, parameters))
        self._gate.configure(self._p["wait_for_nodes"], self._p["wait_for_subscribers"])
        if any(p.name in ROAD_PARAMETERS for p in parameters) and self._proposed_profile is not None:
            self._profile = self._proposed_profile  # used from the next stream on
            self._proposed_profile = None
        if any(p.name in ("rate_factor", "step_s") for p in parameters) and self._p["source"] != "topic":
            self._timer.timer_period_ns = int(self._period_s() * 1e9)
            if self._next > 0:  # keep the stream's position: restart the pacing from here
                self._start_ns = self.get_clock().now().nanoseconds - int(self._next * self._step / self._p["rate_factor"] * 1e9)


#: Every parameter of the node (its --help; the generated reference, docs/reference/parameters.md).
NODE_PARAMETERS = PARAMETERS


def main(args: Sequence[str] | None = None) -> int:
    """Console script ``road`` (``ros2 run hp_sim road``)."""
    return run_node(RoadNode, args, "road", parameters=NODE_PARAMETERS)


if __name__ == "__main__":
    raise SystemExit(main())
