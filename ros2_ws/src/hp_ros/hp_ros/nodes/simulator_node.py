"""Simulator node: the 7-DOF truck with hydro-pneumatic struts, live and episode modes.

``ros2 run hp_ros simulator --ros-args -p publish_decimation:=10 --params-file best.yaml``

Wiring only; the logic is in the cores: the live run is :class:`hp_sim.live.LiveTwin` (fed
one ``road`` sample at a time), an episode is :class:`hp_sim.episode.Episode` (a chunk
generator), batches and baselines are :class:`hp_sim.scoring.Scorer`, diagnostics are
:meth:`hp_sim.live.LiveTwin.statuses`; messages are :mod:`hp_ros.convert` and
:mod:`hp_ros.telemetry.ride_codec`.

* Live mode (``road``, hp_msgs/RoadExcitation, from sample 0): every
  ``publish_decimation``-th sample goes out on ``ride_state`` (hp_msgs/RideState), ``imu``
  (sensor_msgs/Imu at the CG, REP-103 body frame) and, with ``publish_clock``, ``/clock``;
  the first ``duration_s`` of each stream is scored into ``run_metrics`` (latched). An
  episode or batch with the same design and road gives the same metrics, bit for bit.
* Episodes (action ``run_episode``): one run in chunks of ``episode_chunk_s`` (feedback
  after each, a cancel honoured between chunks); with ``settings.publish_telemetry`` every
  sample goes out on ``episode/road`` and ``episode/ride_state``. Batches (service
  ``evaluate_batch``): many designs on the same settings. Params all zero = the design in
  effect.
* The design: services ``set_suspension_params`` / ``get_suspension_params`` and the
  twelve parameters ``fl.charge_pressure_pa`` ... ``rr.orifice_diameter_m``. A bad design is
  refused with a reason naming the field and range, and the design in effect stays.
* ``/diagnostics`` every ``diagnostics_period_s``.
* ``heartbeat`` (std_msgs/Header, :mod:`hp_ros.heartbeat`): liveliness AUTOMATIC with lease
  ``heartbeat_lease_s``, by which an optimiser notices within a lease that this process died.
  A second simulator in the same namespace (its ride states would interleave with the
  first's) is refused: it exits 2, "cannot start: a node named /X already runs on domain N".

Threads: the live path runs on rclpy's EventsExecutor (the one executor of this rclpy that
keeps up with 1 kHz in Python); episodes, batches and their publishers belong to a second
node, ``<name>_worker``, spun by a MultiThreadedExecutor in its own thread
(:func:`hp_ros.runtime.run_node`), so a long run never blocks the parameter services.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numba
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu

from hp_msgs.msg import RideState, RoadExcitation, RunMetrics
from hp_msgs.srv import GetSuspensionParams, SetSuspensionParams
from hp_sim.config import VEHICLE_PRESETS, AnyDesign, RoadConfig, RunConfig, StrutDesign, SuspensionDesign, TwinConfig, design_bounds
from hp_sim.live import LiveStep, LiveTwin
from hp_sim.model import check_design
from hp_sim.road import check_road_csv
from hp_sim.scoring import CostLimits, Scorer
from hp_sim.status import ERROR

from ..access import WriteGuard
from ..convert import (
    DESIGN_PARAMETERS,
    design_from_msg,
    design_from_parameters,
    design_parameters,
    design_to_msg,
    fill_imu,
    metrics_to_msg,
    with_seal_friction,
)
from ..diagnostics import PublishCounter, status_path
from ..heartbeat import Heartbeat
from ..params import CONFIG_SPEC, ParameterSpec, check_parameters, clash_reason, declare, refuse_unknown, truck_config, values_of
from ..qos import latched_qos, stream_qos
from ..runtime import run_node
from ..telemetry.ride_codec import fill_ride_state, road_sample
from ..twin_node import TwinNode
from .simulator_worker import SimulatorWorker

COMMON = (
    ParameterSpec.local("vehicle_preset", "paper", "Vehicle preset (paper Table 1, or realistic inertias)",
                        choices=VEHICLE_PRESETS, read_only=True),
    CONFIG_SPEC,
    ParameterSpec.local("enforce_table2", True, "Refuse designs outside the paper's Table 2 box", read_only=True),
    ParameterSpec.of(RunConfig, "duration_s"),
    ParameterSpec.of(RunConfig, "warmup_s"),
    ParameterSpec.of(RunConfig, "step_s"),
    ParameterSpec.of(RoadConfig, "road_class"),
    ParameterSpec.of(RoadConfig, "speed_m_s"),
    ParameterSpec.local("road_csv", "", "Road CSV of episodes and batches instead of the ISO 8608 road ('' = none)"),
    ParameterSpec.local("max_run_samples", CostLimits.max_run_samples, "Longest run (duration_s / step_s) of an episode, "
                        "a batch or the defaults; about 0.2 kB of memory per sample", "", 2, 100_000_000),
    ParameterSpec.local("max_batch_samples", CostLimits.max_batch_samples, "Largest batch: designs x duration_s / step_s "
                        "(about 1 us of CPU each)", "", 2, 10**12),
    ParameterSpec.local("publish_decimation", 1, "Publish ride_state, imu and /clock every N-th live sample", "", 1, 100000),
    ParameterSpec.local("publish_clock", True, "Publish the live simulation time on /clock"),
    ParameterSpec.local("frame_id", "base_link", "Body frame of ride_state and imu"),
    ParameterSpec.local("diagnostics_period_s", 1.0, "Period of /diagnostics", "s", 0.05, 60.0),
    ParameterSpec.local("episode_chunk_s", 0.5, "Episode chunk between feedback and cancel checks", "s", 1.0e-3, 100.0),
    ParameterSpec.local("num_threads", 0, "Threads for batch evaluation (0 = all numba threads)", "", 0, 256),
    ParameterSpec.local("read_only", False, "Refuse set_suspension_params and every parameter change (a shadow "
                        "twin of a real truck)", read_only=True),
    ParameterSpec.local("heartbeat_lease_s", 2.0, "Liveliness lease of heartbeat: an optimiser counts this simulator "
                        "dead this long after its process stopped", "s", 0.2, 600.0, read_only=True),
)
RUN_PARAMETERS = ("duration_s", "warmup_s", "step_s", "road_class", "speed_m_s")


def design_specs(table2: bool, design: AnyDesign | None = None) -> tuple[ParameterSpec, ...]:
    """The twelve design parameters (``fl.charge_pressure_pa`` ...), checked against the Table 2
    box or the physical ranges, defaults from ``design`` (the baseline)."""
    bounds, default = design_bounds(table2), design_parameters(design or SuspensionDesign())
    return tuple(ParameterSpec.of(StrutDesign, name.split(".")[1], name=name, default=default[name],
                                  lo=bounds[name.split(".")[1]][0], hi=bounds[name.split(".")[1]][1])
                 for name in DESIGN_PARAMETERS)


class SimulatorNode(TwinNode):
    """Live twin driven by a road topic; episode action, batch service, parameter services."""

    worker: SimulatorWorker  # the episodes and batches, served by the runtime's worker executor

    def __init__(self, **node_options: Any) -> None:
        super().__init__("simulator", **node_options)
        self.p = declare(self, COMMON)
        self.writes = WriteGuard(self.p["read_only"])
        self.table2 = bool(self.p["enforce_table2"])
        self.truck = truck_config(self, self.p)  # vehicle and strut geometry; its design is the default
        self._specs = COMMON + design_specs(self.table2, self.truck.design)
        design = design_from_parameters(declare(self, self._specs[len(COMMON):]), self.truck.design)
        refuse_unknown(self)
        self.vehicle = self.truck.vehicle
        self.base = self._run_defaults(self.p)
        self.limits = self._limits(self.p)
        check_road_csv(self.p["road_csv"])
        self.design = self.checked(design)
        self.scorer = Scorer(self.p["road_csv"] or None)
        self.live = LiveTwin(self.base, self.design, self.scorer, self.p["publish_decimation"])
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._on_parameters_set)

        c = self.counter = PublishCounter()  # what this node and its worker publish, for the record
        self._state_pub = c.create(self, RideState, "ride_state", stream_qos())
        self._imu_pub = c.create(self, Imu, "imu", stream_qos())
        self._clock_pub = c.create(self, Clock, "/clock", stream_qos())  # deep: a busy recorder must not lose it
        self._metrics_pub = c.create(self, RunMetrics, "run_metrics", latched_qos(10))
        self._diag_pub = c.create(self, DiagnosticArray, "/diagnostics", 10)
        self.create_subscription(RoadExcitation, "road", self._on_road, stream_qos())
        self.create_service(SetSuspensionParams, "set_suspension_params", self._on_set_params)
        self.create_service(GetSuspensionParams, "get_suspension_params", self._on_get_params)
        self._diag_timer = self.create_timer(self.p["diagnostics_period_s"], self._on_diagnostics_timer)
        self.worker = SimulatorWorker(self)
        self.heartbeat = Heartbeat(self, self.p["heartbeat_lease_s"], self._refuse)  # after the worker's service
        self._msgs = (RideState(), Imu(), Clock())  # reused on the live path: publish() serialises at once
        self._last_diag = self.now_s()
        self.get_logger().info(f"ready: live on {self.resolve_topic_name('road')}, episodes on "
                               f"{self.resolve_topic_name('run_episode')}; design {self.design.to_vector()}")

    # ------------------------------------------------------------------ parameters

    def _run_defaults(self, p: dict[str, Any]) -> TwinConfig:
        """Vehicle, run and road defaults of parameter values ``p`` (ConfigError if they clash,
        or exceed the cost limits)."""
        run = RunConfig(step_s=p["step_s"], duration_s=p["duration_s"], warmup_s=p["warmup_s"])
        road = RoadConfig(road_class=p["road_class"], speed_m_s=p["speed_m_s"])
        self._limits(p).check(run, prefix="")
        return dataclasses.replace(self.truck, run=run, road=road)

    @staticmethod
    def _limits(p: dict[str, Any]) -> CostLimits:
        return CostLimits(p["max_run_samples"], p["max_batch_samples"])

    def checked(self, design: AnyDesign, prefix: str = "", topped_out_ok: bool = False) -> AnyDesign:
        """``design`` if this simulator accepts it (with this truck's seal friction), else
        ConfigError naming field, value and range."""
        return with_seal_friction(check_design(design, self.vehicle, self.base.strut, table2=self.table2, prefix=prefix,
                                               topped_out_ok=topped_out_ok), self.truck.design)

    def _proposed(self, parameters: list[Parameter]) -> tuple[dict[str, Any], AnyDesign]:
        changed = values_of(self._specs, parameters)
        p = {**self.p, **changed}
        design = self.design
        if any(name in DESIGN_PARAMETERS for name in changed):
            design = design_from_parameters({**design_parameters(self.design),
                                             **{k: v for k, v in changed.items() if k in DESIGN_PARAMETERS}}, self.design)
        return p, design

    def _on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        refused = self.writes.refusal("set_parameters", ", ".join(p.name for p in parameters))
        if refused:
            return SetParametersResult(successful=False, reason=refused)
        result = check_parameters(self._specs, parameters)
        if result.successful:
            try:
                p, design = self._proposed(parameters)
                self.checked(design)
                self._run_defaults(p)
                if "road_csv" in (q.name for q in parameters):
                    check_road_csv(p["road_csv"])
            except ValueError as err:
                return SetParametersResult(successful=False, reason=clash_reason(err, parameters))
        return result

    def _on_parameters_set(self, parameters: list[Parameter]) -> None:
        p, design = self._proposed(parameters)
        if design != self.design:
            self.get_logger().info(f"design for the next run: {design.to_vector()}")
        self.p, self.design = {k: p[k] for k in self.p}, design
        self.base, self.limits = self._run_defaults(self.p), self._limits(self.p)
        self.live.design, self.live.base, self.live.decimation = design, self.base, self.p["publish_decimation"]
        self.scorer.road_csv = self.p["road_csv"] or None
        self._diag_timer.timer_period_ns = int(self.p["diagnostics_period_s"] * 1e9)

    def _on_set_params(self, request: SetSuspensionParams.Request, response: SetSuspensionParams.Response):
        try:
            refused = self.writes.refusal("set_suspension_params")
            if refused:
                raise ValueError(refused)
            design = self.checked(design_from_msg(request.params))
        except ValueError as err:
            response.success, response.reason = False, str(err)
        else:
            values = design_parameters(design)
            result = self.set_parameters_atomically([Parameter(name, value=values[name]) for name in DESIGN_PARAMETERS])
            response.success, response.reason = bool(result.successful), result.reason
        response.params = design_to_msg(self.design)
        return response

    def _on_get_params(self, request: GetSuspensionParams.Request, response: GetSuspensionParams.Response):
        response.success, response.reason = True, ""
        response.params = design_to_msg(self.design)
        return response

    # ------------------------------------------------------------------ live mode

    def _on_road(self, msg: RoadExcitation) -> None:
        try:
            k, period_s, z = road_sample(msg)
            step = self.live.feed(k, period_s, z)
        except ValueError as err:  # a malformed sample: refused like a bad stream, the node lives
            step = LiveStep(event=self.live.record_event(ERROR, f"road sample refused: {err}"))
        try:
            self._publish_live(step)
        except RuntimeError:  # RCLError: SIGINT/SIGTERM shut the context down while publishing
            if rclpy.ok(context=self.context):
                raise

    def _publish_live(self, step: LiveStep) -> None:
        if step.event is not None:
            level, text = step.event
            if level == ERROR:  # (rclpy wants one severity per call site)
                self.get_logger().error(f"road stream: {text}")
            else:
                self.get_logger().warning(f"road stream: {text}")
        s = step.sample
        if s is not None and s.publish:
            state_msg, imu_msg, clock_msg = self._msgs
            state = fill_ride_state(state_msg, s.row, sample_index=s.sample_index, stamp_ns=s.stamp_ns,
                                    static_strut_load_n=self.vehicle.static_strut_load_n(), frame_id=self.p["frame_id"])
            self._state_pub.publish(state)
            self._imu_pub.publish(fill_imu(imu_msg, s.row, state.header, self.vehicle.gravity_m_s2))
            if self.p["publish_clock"]:
                clock_msg.clock = state.header.stamp
                self._clock_pub.publish(clock_msg)
        if step.score is not None:
            sc = step.score
            msg = metrics_to_msg(sc.metrics, 0, sc.design, sc.config, sc.objective)
            msg.settings.road_class = ""  # the road came from the topic: its class and seed are the road node's
            msg.settings.speed_m_s = 0.0
            msg.header.stamp = self.get_clock().now().to_msg()
            self._metrics_pub.publish(msg)
            self.get_logger().info(f"live run scored: objective {msg.objective:.6f}, accel RMS "
                                   f"{msg.rms_body_accel_cg_m_s2:.6f} m/s^2, feasible {msg.feasible}")

    def _on_diagnostics_timer(self) -> None:
        now = self.now_s()
        path = status_path(self)
        statuses = [*self.live.statuses(path, now - self._last_diag), self.writes.status(path)]
        self._last_diag = now
        self.counter.report(self, self._diag_pub, statuses)

    # ------------------------------------------------------------------ shutdown

    def _refuse(self, why: str) -> None:
        """Another simulator runs in this namespace: stop at once, exit 2."""
        self.get_logger().error(f"cannot start: {why}")
        self.exit_code, self.finished = 2, True

    def stopping(self) -> None:
        """A signal arrived: running episodes abort at their next chunk ("simulator
        shutting down"), while the executors still deliver their results."""
        self.worker.closing = True

    def busy(self) -> bool:
        return self.worker.active > 0

    def final_report(self) -> None:
        self.counter.final_report(self, self._diag_pub)

    def close(self) -> None:
        """Destroy the worker's entities (after its executor stopped, before the node itself)."""
        self.worker.close()


#: Every parameter of the node (its --help; the generated reference, docs/reference/parameters.md).
NODE_PARAMETERS = COMMON + design_specs(True)


def main(args: Sequence[str] | None = None) -> int:
    """Console script ``simulator`` (``ros2 run hp_ros simulator``); returns the exit code."""
    numba.set_num_threads(1)  # the live path steps one design: a parallel launch only adds overhead
    return run_node(SimulatorNode, args, "simulator", workers=3, parameters=NODE_PARAMETERS)


if __name__ == "__main__":
    raise SystemExit(main())
