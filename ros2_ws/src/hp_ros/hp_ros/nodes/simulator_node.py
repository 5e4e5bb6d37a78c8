"""Simulator node: the 7-DOF truck with hydro-pneumatic struts, live and episode modes.

``ros2 run hp_sim simulator --ros-args -p publish_decimation:=10 --params-file best.yaml``

A thin adapter: stepping is :class:`hp_sim.integrator.BatchStepper`, scoring
:func:`hp_sim.metrics.ride_metrics` / :func:`hp_sim.metrics.evaluate_designs`, roads
:mod:`hp_sim.road`, messages :mod:`hp_ros.telemetry.ride_codec` and :mod:`hp_ros.convert`.

Live mode (driven by ``road``, hp_msgs/RoadExcitation): a sample with ``sample_index`` 0
starts a run from static equilibrium with the design in effect; each next sample k steps
the integrator from k-1 to k (the step is the road's ``sample_period_s``) and yields the
ride state of sample k-1. Every ``publish_decimation``-th sample is published on
``ride_state`` (hp_msgs/RideState), ``imu`` (sensor_msgs/Imu of the body at the CG) and,
if ``publish_clock``, ``/clock`` (rosgraph_msgs/Clock: the simulation time, so other nodes
can run with use_sim_time). When the stream reaches ``duration_s`` the run is scored
(warm-up ``warmup_s`` left out) and its RunMetrics published on ``run_metrics`` (latched);
an episode with the same design and road gives the same metrics, bit for bit, because
chunked stepping equals one long call. The twin keeps integrating while the stream goes
on. A lost or reordered sample stops the run (reported on /diagnostics) until the next
stream starts.

Imu conventions: REP-103 body frame (x forward, y left, z up). The paper's pitch
(positive nose down) and roll (positive left side up) are already right-hand rotations
about +y and +x, so :func:`hp_ros.convert.rep103_attitude` converts them with the
identity (it documents and tests why); orientation = roll-pitch quaternion with zero yaw,
angular velocity = body rates, linear acceleration = specific force (vertical body
acceleration plus g, rotated into the body frame). Covariances are unknown (zeros).

Threads: the live path runs on rclpy's EventsExecutor (the only executor of this rclpy
that keeps up with 1 kHz in Python); the episode action, the batch service and the episode
publishers belong to a second node, ``<name>_worker`` in the same namespace, spun by a
MultiThreadedExecutor in its own thread, so a long episode or batch never blocks the
parameter services. (The integrator holds the GIL while it steps, so a big batch does delay
live samples; they queue and are caught up, none is lost.)

Episode mode: action ``run_episode`` (hp_msgs/RunEpisode) runs one complete run as fast as
possible in chunks of ``episode_chunk_s`` (feedback after each; a cancel is honoured
between chunks); with ``settings.publish_telemetry`` every sample goes out on
``episode/road`` and ``episode/ride_state`` for recording. Service ``evaluate_batch``
(hp_msgs/EvaluateBatch) scores many designs in one call. A goal or batch whose params are
all zero uses the design in effect.

Parameters: services ``set_suspension_params`` / ``get_suspension_params`` and the six
ROS parameters ``front.charge_pressure_pa`` ... ``rear.orifice_diameter_m`` (a
``--params-file`` written by the optimiser sets these). A bad design (NaN or inf, out of
range -- the Table 2 box when ``enforce_table2`` --, a topped-out strut) is rejected with a
reason naming the field and range, and the design in effect is unchanged; a good one
takes effect for the next run.

/diagnostics (diagnostic_msgs/DiagnosticArray, every ``diagnostics_period_s``): live run
state (samples, lost or reordered samples, real-time factor), bump/rebound stop contact
per corner, the struts' precharge against their static pressure (topped-out check), and
the constraints of the last scored run plus the running pitch/roll maxima.
"""

from __future__ import annotations

import dataclasses
import sys
import threading
import time
from dataclasses import dataclass
from typing import Any, Sequence

import numba
import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.action import ActionServer, CancelResponse, GoalResponse
import rclpy
import rclpy.logging
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu

from hp_msgs.action import RunEpisode
from hp_msgs.msg import RideState, RoadExcitation, RunMetrics
from hp_msgs.srv import EvaluateBatch, GetSuspensionParams, SetSuspensionParams

from ..telemetry.ride_codec import fill_ride_state, fill_road_excitation, road_sample
from hp_sim.config import (
    ISO8608_GQ_M3,
    TABLE2_BOUNDS,
    VEHICLE_PRESETS,
    ConfigError,
    RunConfig,
    SuspensionDesign,
    TwinConfig,
    VehicleParams,
)
from hp_sim.constraints import ranked_fitness, topped_out_fitness
from hp_sim.integrator import BatchStepper, SimulationError
from hp_sim.metrics import PITCH_LIMIT_RAD, ROLL_LIMIT_RAD, RideMetrics, evaluate_designs, objective, ride_metrics
from hp_sim.model import pack_parameters, static_gas_pressure_pa, topped_out
from hp_sim.road import RoadProfile, iso8608_road, load_road_csv
from hp_sim.signals import ALL_CHANNELS, N_METRIC, RideSignals, group_start
from ..common import ParameterSpec, check_parameters, declare, latched_qos, spin_once, stream_qos
from ..convert import (
    DESIGN_PARAMETERS,
    DESIGN_UNITS,
    body_angular_velocity,
    body_specific_force,
    design_from_msg,
    design_from_parameters,
    design_parameters,
    design_to_msg,
    metrics_to_msg,
    params_unset,
    rep103_attitude,
    rpy_quaternion,
    settings_to_config,
    unsimulated_metrics_msg,
)

#: Baseline design of the objective (paper Table 2 level 2).
BASELINE = SuspensionDesign()
#: Physical bounds of the design parameters when Table 2 is not enforced (SI).
WIDE_BOUNDS = {"charge_pressure_pa": (1.0e3, 1.0e9), "gas_volume_m3": (1.0e-6, 1.0), "orifice_diameter_m": (1.0e-5, 0.1)}
#: How many roads (and their baseline metrics) the node keeps for repeated settings.
CACHE_SIZE = 4

_DEFL = group_start("deflection")
_CONTACT = group_start("contact")
_PITCH, _ROLL = ALL_CHANNELS.index("pitch_rad"), ALL_CHANNELS.index("roll_rad")
_HEAVE_ACC = ALL_CHANNELS.index("accel_cg_m_s2")
_ROLL_RATE = ALL_CHANNELS.index("roll_rate_rad_s")
_PITCH_RATE = ALL_CHANNELS.index("pitch_rate_rad_s")

COMMON_PARAMETERS = (
    ParameterSpec("vehicle_preset", "paper", "Vehicle preset (paper Table 1, or realistic inertias)",
                  choices=VEHICLE_PRESETS, read_only=True),
    ParameterSpec("enforce_table2", True, "Reject designs outside the paper's Table 2 box", read_only=True),
    ParameterSpec("duration_s", 20.0, "Run length: live runs are scored over it; episode default [s]", 1.0e-3, 1.0e5),
    ParameterSpec("warmup_s", 2.0, "Initial part of a run left out of every metric [s]", 0.0, 1.0e5),
    ParameterSpec("step_s", 1.0e-3, "Integrator step of episodes and batches by default [s]", 1.0e-6, 5.0e-3),
    ParameterSpec("road_class", "C", "Default ISO 8608 class of episodes and batches", choices=tuple(ISO8608_GQ_M3)),
    ParameterSpec("speed_m_s", 20.0, "Default vehicle speed of episodes and batches [m/s]", 0.1, 100.0),
    ParameterSpec("road_csv", "", "Road CSV for episodes and batches instead of the ISO 8608 generator ('' = none)"),
    ParameterSpec("publish_decimation", 1, "Publish ride_state, imu and /clock every N-th live sample", 1, 100000),
    ParameterSpec("publish_clock", True, "Publish the live simulation time on /clock"),
    ParameterSpec("frame_id", "base_link", "Body frame of ride_state and imu"),
    ParameterSpec("diagnostics_period_s", 1.0, "Period of /diagnostics [s]", 0.05, 60.0),
    ParameterSpec("episode_chunk_s", 0.5, "Episode chunk between feedback and cancel checks [s]", 1.0e-3, 100.0),
    ParameterSpec("num_threads", 0, "Threads for batch evaluation (0 = all numba threads)", 0, 256),
)
RUN_PARAMETERS = ("duration_s", "warmup_s", "step_s", "road_class", "speed_m_s")


def design_specs(enforce_table2: bool) -> tuple[ParameterSpec, ...]:
    """The six design parameters with the box they are checked against."""
    bounds = TABLE2_BOUNDS if enforce_table2 else WIDE_BOUNDS
    defaults = design_parameters(BASELINE)
    specs = []
    for name in DESIGN_PARAMETERS:
        field_name = name.split(".")[1]
        lo, hi = bounds[field_name]
        specs.append(ParameterSpec(name, defaults[name], f"{name} of the design in effect [{DESIGN_UNITS[field_name]}]", lo, hi))
    return tuple(specs)


@dataclass
class _Live:
    """State of the live run of the current road stream."""

    config: TwinConfig
    design: SuspensionDesign
    stepper: BatchStepper
    road: np.ndarray  # (n + 1, 4) samples of the scored window
    metric_rows: np.ndarray  # (1, n, N_METRIC)
    clock_offset_ns: int
    expected: int = 1
    scored: bool = False


@dataclass
class _Counters:
    """Live statistics between two diagnostics messages."""

    samples: int = 0
    lost: int = 0
    bump: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(4, dtype=int))
    rebound: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(4, dtype=int))


class SimulatorNode(Node):
    """Live twin driven by a road topic; episode action, batch service, parameter services."""

    def __init__(self) -> None:
        super().__init__("simulator")
        self._p = declare(self, COMMON_PARAMETERS)
        self._design_specs = design_specs(bool(self._p["enforce_table2"]))
        values = declare(self, self._design_specs)
        self._vehicle = VehicleParams.preset(self._p["vehicle_preset"])
        self._base = TwinConfig(vehicle=self._vehicle)
        self._base = self._run_defaults(self._p)
        self._design = self._checked_design(design_from_parameters(values))
        self._lock = threading.Lock()  # guards the road / baseline caches
        self._roads: dict[Any, RoadProfile] = {}
        self._baselines: dict[Any, RideMetrics] = {}
        self._closing = threading.Event()
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._on_parameters_set)

        # Live path on this node (spun by an EventsExecutor: it must keep up with 1 kHz);
        # the long-running episode action and batch service on a worker node in the same
        # namespace, spun by a MultiThreadedExecutor in its own thread (see main()).
        self.worker = Node(f"{self.get_name()}_worker", namespace=self.get_namespace(), context=self.context,
                           cli_args=["--ros-args", "-r", f"__node:={self.get_name()}_worker"])
        self._state_pub = self.create_publisher(RideState, "ride_state", stream_qos())
        self._imu_pub = self.create_publisher(Imu, "imu", stream_qos(1000))
        self._clock_pub = self.create_publisher(Clock, "/clock", 10)
        self._metrics_pub = self.create_publisher(RunMetrics, "run_metrics", latched_qos(10))
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_subscription(RoadExcitation, "road", self._on_road, stream_qos())
        self.create_service(SetSuspensionParams, "set_suspension_params", self._on_set_params)
        self.create_service(GetSuspensionParams, "get_suspension_params", self._on_get_params)
        self._diag_timer = self.create_timer(self._p["diagnostics_period_s"], self._publish_diagnostics)
        w = self.worker
        self._episode_state_pub = w.create_publisher(RideState, "episode/ride_state", stream_qos())
        self._episode_road_pub = w.create_publisher(RoadExcitation, "episode/road", stream_qos())
        w.create_service(EvaluateBatch, "evaluate_batch", self._on_evaluate_batch,
                         callback_group=MutuallyExclusiveCallbackGroup())
        self._episodes = ActionServer(
            w, RunEpisode, "run_episode", self._execute_episode, callback_group=ReentrantCallbackGroup(),
            goal_callback=lambda goal: GoalResponse.ACCEPT, cancel_callback=lambda goal: CancelResponse.ACCEPT,
        )
        # reused messages of the live path (publish() serialises at once)
        self._state_msg, self._imu_msg, self._clock_msg = RideState(), Imu(), Clock()

        self._live: _Live | None = None
        self._live_status = "waiting for a road stream (sample_index 0)"
        self._clock_offset_ns = 0
        self._counters = _Counters()
        self._total_lost = 0
        self._last_diag = time.monotonic()
        self._last_constraints: list[tuple[str, bool, float, float]] = []
        self._running_max = np.zeros(2)  # |pitch|, |roll| of the current stream
        self._pair = np.empty((2, 4))
        self._static_load = self._vehicle.static_strut_load_n()
        self.get_logger().info(
            f"ready: live on {self.resolve_topic_name('road')}, episodes on {self.resolve_topic_name('run_episode')}; "
            f"design {self._design.to_vector()}"
        )

    # ------------------------------------------------------------------ configuration

    def _run_defaults(self, p: dict[str, Any]) -> TwinConfig:
        """The base configuration with the run and road defaults of parameters ``p``."""
        run = RunConfig(step_s=float(p["step_s"]), duration_s=float(p["duration_s"]), warmup_s=float(p["warmup_s"]))
        road = dataclasses.replace(self._base.road, road_class=p["road_class"], speed_m_s=float(p["speed_m_s"]))
        return dataclasses.replace(self._base, run=run, road=road)

    def _checked_design(self, design: SuspensionDesign, prefix: str = "", topped_out_ok: bool = False) -> SuspensionDesign:
        """``design`` if this simulator accepts it, else ConfigError naming field, value, range and unit.

        ``topped_out_ok``: accept a topped-out strut (a batch reports it as not simulated).
        """
        for axle in ("front", "rear"):
            for field_name, unit in DESIGN_UNITS.items():
                spec = next(s for s in self._design_specs if s.name == f"{axle}.{field_name}")
                value = getattr(getattr(design, axle), field_name)
                if not spec.lo <= value <= spec.hi:
                    raise ConfigError(f"{prefix}{spec.name}", value, f"[{spec.lo:g}, {spec.hi:g}] {unit}")
        if topped_out_ok:
            return design
        try:
            pack_parameters(design, self._vehicle, self._base.strut)
        except ConfigError as err:  # InfeasibleDesignError: a topped-out strut
            raise ConfigError(prefix + err.field.split("].", 1)[-1], err.value, err.allowed) from None
        return design

    def _on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        result = check_parameters(COMMON_PARAMETERS + self._design_specs, parameters)
        if not result.successful:
            return result
        changed = {p.name: p.value for p in parameters}
        try:
            if any(name in DESIGN_PARAMETERS for name in changed):
                values = {**design_parameters(self._design), **{k: v for k, v in changed.items() if k in DESIGN_PARAMETERS}}
                self._checked_design(design_from_parameters(values))
            if any(name in RUN_PARAMETERS for name in changed):
                self._run_defaults({**self._p, **changed})
        except ValueError as err:
            return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def _on_parameters_set(self, parameters: list[Parameter]) -> None:
        changed = {p.name: p.value for p in parameters}
        if any(name in DESIGN_PARAMETERS for name in changed):
            values = {**design_parameters(self._design), **{k: v for k, v in changed.items() if k in DESIGN_PARAMETERS}}
            self._design = design_from_parameters(values)
            self.get_logger().info(f"design for the next run: {self._design.to_vector()}")
        self._p.update({k: v for k, v in changed.items() if k in self._p})
        if any(name in RUN_PARAMETERS for name in changed):
            self._base = self._run_defaults(self._p)
        if "diagnostics_period_s" in changed:
            self._diag_timer.timer_period_ns = int(self._p["diagnostics_period_s"] * 1e9)

    # ------------------------------------------------------------------ parameter services

    def _on_set_params(self, request: SetSuspensionParams.Request, response: SetSuspensionParams.Response):
        try:
            design = self._checked_design(design_from_msg(request.params))
        except ValueError as err:
            response.success, response.reason = False, str(err)
        else:
            values = design_parameters(design)
            result = self.set_parameters_atomically([Parameter(name, value=values[name]) for name in DESIGN_PARAMETERS])
            response.success, response.reason = bool(result.successful), result.reason
        response.params = design_to_msg(self._design)
        return response

    def _on_get_params(self, request: GetSuspensionParams.Request, response: GetSuspensionParams.Response):
        response.success, response.reason = True, ""
        response.params = design_to_msg(self._design)
        return response

    # ------------------------------------------------------------------ roads and baselines

    def _road_for(self, config: TwinConfig) -> RoadProfile:
        key = (config.road, config.vehicle, config.run, self._p["road_csv"])
        with self._lock:
            road = self._roads.get(key)
        if road is None:
            if self._p["road_csv"]:
                road = load_road_csv(self._p["road_csv"], config.run)
            else:
                road = iso8608_road(config.road, config.vehicle, config.run)
            with self._lock:
                if len(self._roads) >= CACHE_SIZE:
                    self._roads.pop(next(iter(self._roads)))
                self._roads[key] = road
        return road

    def _baseline_for(self, config: TwinConfig, road: RoadProfile) -> RideMetrics:
        key = (config.vehicle, config.strut, config.run, road.elevation_m.tobytes())
        with self._lock:
            base = self._baselines.get(key)
        if base is None:
            base = evaluate_designs(BASELINE, road.elevation_m, config.vehicle, config.strut, config.run)
            with self._lock:
                if len(self._baselines) >= CACHE_SIZE:
                    self._baselines.pop(next(iter(self._baselines)))
                self._baselines[key] = base
        return base

    def _set_threads(self) -> None:
        n = int(self._p["num_threads"])
        numba.set_num_threads(n if 0 < n <= numba.config.NUMBA_NUM_THREADS else numba.config.NUMBA_NUM_THREADS)

    # ------------------------------------------------------------------ live mode

    def _on_road(self, msg: RoadExcitation) -> None:
        try:
            self._step_live(msg)
        except RuntimeError:  # RCLError: SIGINT/SIGTERM shut the context down while publishing
            if rclpy.ok(context=self.context):
                raise

    def _step_live(self, msg: RoadExcitation) -> None:
        k, period_s, z = road_sample(msg)
        if k == 0:
            self._start_live(period_s, z)
            return
        live = self._live
        if live is None:
            return  # waiting for a stream to start
        if k != live.expected:
            self._counters.lost += 1
            self._total_lost += 1
            self._end_live(f"stopped: sample {k} arrived, expected {live.expected} (lost or reordered)")
            return
        n = live.road.shape[0] - 1
        self._pair[0] = self._pair[1]
        self._pair[1] = z
        try:
            row = live.stepper.advance(self._pair)[0, 0]
        except SimulationError as err:
            self._end_live(f"stopped: {err}")
            return
        sample = k - 1
        if k <= n:
            live.road[k] = z
            live.metric_rows[0, sample] = row[:N_METRIC]
        live.expected = k + 1
        self._count(row)
        if sample % self._p["publish_decimation"] == 0:
            self._publish_live(row, sample, live)
        if k == n:
            self._score_live(live)

    def _end_live(self, status: str | None = None) -> None:
        """Close the live run (if any); the next stream's time continues after its last sample.
        ``status``: why it stopped (an error, logged and reported)."""
        live, self._live = self._live, None
        if live is not None:
            self._clock_offset_ns += int(round((live.expected - 1) * live.config.run.step_s * 1e9))
        if status is not None:
            self._live_status = status
            self.get_logger().error(f"road stream: {status}")

    def _start_live(self, period_s: float, z: np.ndarray) -> None:
        if self._live is not None and not self._live.scored:
            self.get_logger().warning(f"new road stream: the unfinished run stops after {self._live.expected - 1} samples")
        self._end_live()
        try:
            run = RunConfig(step_s=period_s, duration_s=self._base.run.duration_s, warmup_s=self._base.run.warmup_s)
            stepper = BatchStepper(self._design, self._vehicle, self._base.strut, period_s, full=True)
        except ValueError as err:
            self._end_live(f"cannot run this stream: {err}")
            return
        config = dataclasses.replace(self._base, run=run, design=self._design)
        road = np.empty((run.n_steps + 1, 4))
        road[0] = z
        self._pair[1] = z
        self._live = _Live(config, self._design, stepper, road, np.empty((1, run.n_steps, N_METRIC)), self._clock_offset_ns)
        self._running_max[:] = 0.0
        self._live_status = f"running: {run.n_steps} samples of {period_s:g} s to score"

    def _count(self, row: np.ndarray) -> None:
        c = self._counters
        c.samples += 1
        contact = row[_CONTACT : _CONTACT + 4] != 0.0
        if contact.any():
            defl = row[_DEFL : _DEFL + 4]
            c.bump += contact & (defl > 0.0)
            c.rebound += contact & (defl <= 0.0)
        np.maximum(self._running_max, np.abs(row[_PITCH : _ROLL + 1]), out=self._running_max)

    def _publish_live(self, row: np.ndarray, sample: int, live: _Live) -> None:
        stamp_ns = live.clock_offset_ns + int(round(sample * live.config.run.step_s * 1e9))
        state = fill_ride_state(self._state_msg, row, sample_index=sample, stamp_ns=stamp_ns,
                                static_strut_load_n=self._static_load, frame_id=self._p["frame_id"])
        self._state_pub.publish(state)
        self._imu_pub.publish(self._imu(row, state))
        if self._p["publish_clock"]:
            self._clock_msg.clock = state.header.stamp
            self._clock_pub.publish(self._clock_msg)

    def _imu(self, row: np.ndarray, state: RideState) -> Imu:
        roll, pitch = rep103_attitude(row[_PITCH], row[_ROLL])
        imu = self._imu_msg
        imu.header = state.header
        q = imu.orientation
        q.x, q.y, q.z, q.w = rpy_quaternion(roll, pitch)
        w = imu.angular_velocity
        w.x, w.y, w.z = body_angular_velocity(roll, row[_ROLL_RATE], row[_PITCH_RATE])
        a = imu.linear_acceleration
        a.x, a.y, a.z = body_specific_force(roll, pitch, row[_HEAVE_ACC], self._vehicle.gravity_m_s2)
        return imu

    def _score_live(self, live: _Live) -> None:
        c = live.config
        signals = RideSignals(np.arange(c.run.n_steps) * c.run.step_s, live.metric_rows)
        metrics = ride_metrics(signals, c.vehicle, c.strut, c.run)
        road = RoadProfile(np.arange(c.run.n_steps + 1) * c.run.step_s, live.road)
        baseline = evaluate_designs(BASELINE, road.elevation_m, c.vehicle, c.strut, c.run)
        msg = metrics_to_msg(metrics, 0, live.design, c, float(objective(metrics, baseline)[0]))
        msg.settings.road_class = ""  # the road came from the topic: its class and seed are the road node's
        msg.settings.speed_m_s = 0.0
        msg.header.stamp = self.get_clock().now().to_msg()
        self._metrics_pub.publish(msg)
        live.scored = True
        self._last_constraints = [(r.name, r.satisfied, r.value, r.limit) for r in msg.constraints]
        self._live_status = f"scored the first {c.run.duration_s:g} s (objective {msg.objective:.6f}); still integrating"
        self.get_logger().info(
            f"live run scored: objective {msg.objective:.6f}, accel RMS {msg.rms_body_accel_cg_m_s2:.6f} m/s^2, "
            f"feasible {msg.feasible}"
        )

    # ------------------------------------------------------------------ diagnostics

    def _publish_diagnostics(self) -> None:
        now = time.monotonic()
        wall = max(now - self._last_diag, 1e-9)
        self._last_diag = now
        c, self._counters = self._counters, _Counters()
        name = self.get_fully_qualified_name()
        live = self._live
        step = live.config.run.step_s if live is not None else 0.0
        statuses = []

        lost_level = DiagnosticStatus.ERROR if c.lost else DiagnosticStatus.OK
        statuses.append(_status(f"{name}: live run", lost_level if live is not None or c.lost else DiagnosticStatus.OK,
                                self._live_status, {
                                    "samples_in_period": c.samples,
                                    "lost_or_reordered_in_period": c.lost,
                                    "lost_or_reordered_total": self._total_lost,
                                    "real_time_factor": c.samples * step / wall,
                                    "step_s": step,
                                }))

        corners = ("FL", "FR", "RL", "RR")
        contact = int(c.bump.sum() + c.rebound.sum())
        values = {f"bump_stop_samples_{k}": int(v) for k, v in zip(corners, c.bump)}
        values.update({f"rebound_stop_samples_{k}": int(v) for k, v in zip(corners, c.rebound)})
        statuses.append(_status(f"{name}: bump stops", DiagnosticStatus.WARN if contact else DiagnosticStatus.OK,
                                f"{contact} corner-samples on a stop in the last {wall:.2f} s" if contact else "no stop contact",
                                values))

        design = live.design if live is not None else self._design
        pb = static_gas_pressure_pa(self._vehicle, self._base.strut)
        top = topped_out(design, self._vehicle, self._base.strut)[0]
        statuses.append(_status(f"{name}: struts", DiagnosticStatus.ERROR if top.any() else DiagnosticStatus.OK,
                                "topped out: " + ", ".join(k for k, t in zip(corners, top) if t) if top.any()
                                else "precharge below static pressure on every strut", {
                                    "front_charge_pressure_pa": design.front.charge_pressure_pa,
                                    "front_static_pressure_pa": float(pb[0]),
                                    "rear_charge_pressure_pa": design.rear.charge_pressure_pa,
                                    "rear_static_pressure_pa": float(pb[2]),
                                }))

        broken = [n for n, ok, _, _ in self._last_constraints if not ok]
        over = []
        if self._running_max[0] > PITCH_LIMIT_RAD:
            over.append("pitch")
        if self._running_max[1] > ROLL_LIMIT_RAD:
            over.append("roll")
        values = {f"{n}_value": v for n, _, v, _ in self._last_constraints}
        values.update({f"{n}_limit": lim for n, _, _, lim in self._last_constraints})
        values.update({"running_max_abs_pitch_rad": float(self._running_max[0]),
                       "running_max_abs_roll_rad": float(self._running_max[1])})
        message = ("last scored run violates: " + ", ".join(broken)) if broken else (
            "last scored run meets every constraint" if self._last_constraints else "no run scored yet")
        if over:
            message += "; this stream exceeds the " + " and ".join(over) + " limit"
        statuses.append(_status(f"{name}: constraints", DiagnosticStatus.WARN if broken or over else DiagnosticStatus.OK,
                                message, values))

        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        array.status = statuses
        try:
            self._diag_pub.publish(array)
        except RuntimeError:  # the context went down (SIGINT/SIGTERM) during this callback
            if rclpy.ok(context=self.context):
                raise

    # ------------------------------------------------------------------ episodes and batches

    def _episode_inputs(self, params: Any, settings: Any) -> tuple[SuspensionDesign, TwinConfig, RoadProfile]:
        design = self._design if params_unset(params) else self._checked_design(design_from_msg(params, "params."), "params.")
        config = dataclasses.replace(settings_to_config(settings, self._base), design=design)
        return design, config, self._road_for(config)

    def _execute_episode(self, goal_handle: Any) -> RunEpisode.Result:
        goal = goal_handle.request
        result = RunEpisode.Result()
        try:
            design, config, road = self._episode_inputs(goal.params, goal.settings)
        except ValueError as err:
            goal_handle.abort()
            result.success, result.reason = False, str(err)
            return result
        self._set_threads()
        run = config.run
        n = run.n_steps
        publish = bool(goal.settings.publish_telemetry)
        stepper = BatchStepper(design, config.vehicle, config.strut, run.step_s, full=publish)
        rows = np.empty((1, n, N_METRIC))
        chunk = max(1, int(round(self._p["episode_chunk_s"] / run.step_s)))
        rates = road.elevation_rate_m_s if publish else None
        msgs = (RoadExcitation(), RideState())  # reused: publish() serialises at once
        feedback = RunEpisode.Feedback()
        for start in range(0, n, chunk):
            if goal_handle.is_cancel_requested or self._closing.is_set():
                cancelled = goal_handle.is_cancel_requested
                if cancelled:
                    goal_handle.canceled()
                else:
                    goal_handle.abort()
                result.success = False
                result.reason = f"{'cancelled' if cancelled else 'simulator shutting down'} after {start} of {n} samples"
                return result
            m = min(chunk, n - start)
            out = stepper.advance(road.elevation_m[start : start + m + 1])
            rows[0, start : start + m] = out[0, :, :N_METRIC]
            if publish:
                self._publish_episode_samples(range(start, start + m), out[0], road, rates, run.step_s, config, msgs)
            feedback.samples_done = start + m
            feedback.sim_time_s = (start + m) * run.step_s
            feedback.progress_fraction = (start + m) / n
            goal_handle.publish_feedback(feedback)
        if publish:  # the road's last sample (the run reads n + 1)
            self._publish_episode_samples(range(n, n + 1), None, road, rates, run.step_s, config, msgs)
        metrics = ride_metrics(RideSignals(np.arange(n) * run.step_s, rows), config.vehicle, config.strut, run)
        baseline = self._baseline_for(config, road)
        result.metrics = metrics_to_msg(metrics, 0, design, config, float(objective(metrics, baseline)[0]), goal.settings)
        result.metrics.header.stamp = self.get_clock().now().to_msg()
        result.success, result.reason = True, ""
        goal_handle.succeed()
        return result

    def _publish_episode_samples(self, samples: range, rows: np.ndarray | None, road: RoadProfile, rates: np.ndarray,
                                 step_s: float, config: TwinConfig, msgs: tuple[RoadExcitation, RideState]) -> None:
        """Publish road samples ``samples`` and, with ``rows`` (telemetry from ``samples[0]``
        on), their ride states; a topic nobody subscribes to is skipped (checked per chunk)."""
        road_msg, state_msg = msgs
        to_road = self._episode_road_pub.get_subscription_count() > 0
        to_state = rows is not None and self._episode_state_pub.get_subscription_count() > 0
        for j, k in enumerate(samples):
            stamp_ns = int(round(k * step_s * 1e9))
            if to_road:
                self._episode_road_pub.publish(fill_road_excitation(
                    road_msg, road.elevation_m[k], rates[k], sample_index=k, stamp_ns=stamp_ns, sample_period_s=step_s,
                    speed_m_s=config.road.speed_m_s))
            if to_state:
                self._episode_state_pub.publish(fill_ride_state(
                    state_msg, rows[j], sample_index=k, stamp_ns=stamp_ns, static_strut_load_n=self._static_load,
                    frame_id=self._p["frame_id"]))

    def _on_evaluate_batch(self, request: EvaluateBatch.Request, response: EvaluateBatch.Response):
        try:
            if len(request.designs) == 0:
                raise ValueError("designs = [] is invalid; allowed: at least one design")
            designs = [self._design if params_unset(d) else design_from_msg(d, f"designs[{i}].")
                       for i, d in enumerate(request.designs)]
            config = settings_to_config(request.settings, self._base)
            for i, d in enumerate(designs):
                self._checked_design(d, f"designs[{i}].", topped_out_ok=True)
            x = np.array([d.to_vector() for d in designs])
            top = topped_out(x, config.vehicle, config.strut).any(axis=1)
            road = self._road_for(config)
        except ValueError as err:
            response.success, response.reason = False, str(err)
            return response
        self._set_threads()
        baseline = self._baseline_for(config, road)
        fitness = np.empty(len(designs))
        messages: list[RunMetrics | None] = [None] * len(designs)
        if (~top).any():
            metrics = evaluate_designs(x[~top], road.elevation_m, config.vehicle, config.strut, config.run)
            j = objective(metrics, baseline)
            fitness[~top] = ranked_fitness(j, metrics)
            for row, i in enumerate(np.flatnonzero(~top)):
                messages[i] = metrics_to_msg(metrics, row, designs[i], config, float(j[row]), request.settings)
        if top.any():
            fitness[top] = topped_out_fitness(x[top], config.vehicle, config.strut)
            for i in np.flatnonzero(top):
                messages[i] = unsimulated_metrics_msg(designs[i], config, request.settings)
        stamp = self.get_clock().now().to_msg()
        for msg in messages:
            msg.header.stamp = stamp
        response.success, response.reason = True, ""
        response.metrics = messages
        response.fitness = [float(f) for f in fitness]
        return response

    def close_episodes(self) -> None:
        """Make running episodes stop at their next chunk."""
        self._closing.set()

    def close(self) -> None:
        """Destroy the worker node's entities (before the node itself is destroyed)."""
        self._closing.set()
        self._episodes.destroy()
        self.worker.destroy_node()


def _status(name: str, level: bytes, message: str, values: dict[str, Any]) -> DiagnosticStatus:
    status = DiagnosticStatus()
    status.level, status.name, status.message = level, name, message
    status.hardware_id = "hp_twin"
    status.values = [KeyValue(key=k, value=f"{v:.9g}" if isinstance(v, float) else str(v)) for k, v in values.items()]
    return status


def main(args: Sequence[str] | None = None) -> int:
    """Console script ``simulator`` (``ros2 run hp_sim simulator``); returns the exit code.

    The node spins on rclpy's EventsExecutor in this thread, its worker node on a
    MultiThreadedExecutor in a second thread; SIGINT/SIGTERM (rclpy's handlers) stop both.
    """
    rclpy.init(args=list(sys.argv if args is None else args))
    node = None
    try:
        try:
            node = SimulatorNode()
        except ValueError as err:  # a parameter the node refuses (ConfigError included)
            rclpy.logging.get_logger("simulator").error(f"cannot start: {err}")
            return 2
        numba.set_num_threads(1)  # this thread steps one design: a parallel launch only adds overhead
        worker = MultiThreadedExecutor(num_threads=3)
        worker.add_node(node.worker)
        thread = threading.Thread(target=worker.spin, name="simulator-worker", daemon=True)
        thread.start()
        live = EventsExecutor()
        live.add_node(node)
        try:
            while rclpy.ok():
                spin_once(live, 0.2)
        finally:
            node.close_episodes()
            worker.shutdown(timeout_sec=5.0)
            thread.join(timeout=10.0)  # no executor thread may touch the entities destroyed below
            live.shutdown()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.close()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
