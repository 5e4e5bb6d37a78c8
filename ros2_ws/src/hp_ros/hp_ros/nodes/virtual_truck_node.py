"""Virtual-truck node: the twin driving its own road in real time, published as a truck's
telemetry stack publishes a real one (the telemetry convention of the README).

``ros2 run hp_ros virtual_truck --ros-args -p fault_corner:=rl -p fault_start_s:=30.0 -p fault_rate_per_s:=0.00583``

Topics (relative, so a namespace such as ``/truck_01`` keeps a fleet apart; at the root they
are the convention's): ``truck/suspension/{fl,fr,rl,rr}/pressure`` (sensor_msgs/FluidPressure,
absolute gas pressure [Pa]), ``truck/suspension/joint_states`` (sensor_msgs/JointState,
``strut_fl`` ... ``strut_rr`` compression [m]), ``truck/imu``
(sensor_msgs/Imu at the CG, REP-103 body frame: linear_acceleration.z with gravity, roll and
pitch rates; no orientation), all at ``rate_hz``; ``truck/suspension/{fl,fr,rl,rr}/temperature``
(sensor_msgs/Temperature, the gas temperature in degrees Celsius) at ``temperature_rate_hz``
(0: none). The stroke reads zero at the calibration ride height (``stroke_zero``
``calibration``: the configured truck's struts, ``config`` or ``vehicle_preset``, under its load
at 20 C; a leaking, cold or overloaded strut shows its sag) or at the strut's own static point
(``static``). Paced and stamped by the node's clock (sim time with ``use_sim_time``);
the drive starts by the rule of :mod:`hp_ros.start_gate` (``wait_for_nodes``,
``wait_for_subscribers``); ``/diagnostics`` (the struts' charge and
orifice in effect, the drive's position, and the publish counts).
The physics and the sensors are :class:`hp_sim.virtual_truck.TruckStream`: the truck
(``config`` or ``vehicle_preset``, the twelve corner design parameters), its ISO 8608 road
(``road_class``, ``road_seed``, ``speed_m_s``, ``duration_s`` long: the stream ends there),
white sensor noise, one fault (``fault_corner`` '' = none) that develops from
``fault_start_s``, the gas temperature of every strut (``gas_temperature_c``, to
``gas_temperature_end_c`` over ``gas_temperature_ramp_s`` from ``gas_temperature_ramp_start_s``)
and each strut's seal friction (``fl.seal_friction_n`` ...). Every parameter is read-only: a
truck is restarted to be changed.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import FluidPressure, Imu, JointState, Temperature

from hp_ident.telemetry_map import TelemetryMap
from hp_sim.config import CORNER_KEYS, VEHICLE_PRESETS, ZERO_CELSIUS_K, CornerDesign, RoadConfig, RunConfig, StrutDesign
from hp_sim.faults import FAULT_KINDS, GAS_TEMPERATURE_RANGE_C, GasTemperature, StrutFault
from hp_sim.status import OK, Status
from hp_sim.virtual_truck import STROKE_ZEROS, TRUCK_SIGNALS, SensorNoise, TruckStream

from ..convert import design_from_parameters
from ..diagnostics import PublishCounter, status_path
from ..params import CONFIG_SPEC, ParameterSpec, declare, refuse_unknown, truck_config
from ..qos import stream_qos
from ..runtime import run_node
from ..start_gate import StartGate
from ..twin_node import TwinNode
from .simulator_node import design_specs

#: Most sensor samples one tick publishes (keeps the executor responsive when catching up).
MAX_BURST = 500
PERIOD_S = 0.02
_TEMPERATURES = slice(TRUCK_SIGNALS.index("temperature_fl"), TRUCK_SIGNALS.index("temperature_rr") + 1)


def friction_specs(design: CornerDesign) -> tuple[ParameterSpec, ...]:
    """``fl.seal_friction_n`` ... ``rr.seal_friction_n`` (defaults from ``design``), read-only."""
    return tuple(ParameterSpec.of(StrutDesign, "seal_friction_n", name=f"{c}.seal_friction_n",
                                  default=float(strut.seal_friction_n), read_only=True)
                 for c, strut in zip(CORNER_KEYS, design.struts))

PARAMETERS = (
    ParameterSpec.local("vehicle_preset", "paper", "Vehicle preset", choices=VEHICLE_PRESETS, read_only=True),
    CONFIG_SPEC,
    ParameterSpec.of(RoadConfig, "road_class", read_only=True),
    ParameterSpec.of(RoadConfig, "road_seed", read_only=True),
    ParameterSpec.of(RoadConfig, "speed_m_s", read_only=True),
    ParameterSpec.local("duration_s", 600.0, "Length of the drive (its road is generated at start)", "s", 1.0, 7200.0,
                        read_only=True),
    ParameterSpec.local("rate_hz", 500.0, "Sensor rate (divides the 1 kHz integrator: 1000, 500, 250, ...)", "Hz",
                        1.0, 1000.0, read_only=True),
    ParameterSpec.local("pressure_noise_pa", 20.0e3, "Pressure sensor noise (1 sigma)", "Pa", 0.0, 1.0e6, read_only=True),
    ParameterSpec.local("stroke_noise_m", 0.1e-3, "Stroke sensor noise (1 sigma)", "m", 0.0, 0.1, read_only=True),
    ParameterSpec.local("accel_noise_m_s2", 0.05, "Accelerometer noise (1 sigma)", "m/s^2", 0.0, 10.0, read_only=True),
    ParameterSpec.local("gyro_noise_rad_s", 0.002, "Gyro noise (1 sigma)", "rad/s", 0.0, 1.0, read_only=True),
    ParameterSpec.local("stroke_zero", "calibration", "Where the stroke reads zero: the calibration ride height "
                        "('calibration': the configured truck's struts under its load at 20 C; a leaking, cold or "
                        "overloaded strut shows its sag) or the strut's own static point ('static')",
                        choices=STROKE_ZEROS, read_only=True),
    ParameterSpec.local("gas_temperature_c", 20.0, "Gas temperature of every strut at the start (the charges are at "
                        "20 C)", "C", *GAS_TEMPERATURE_RANGE_C, read_only=True),
    ParameterSpec.local("gas_temperature_end_c", 20.0, "Gas temperature after the ramp (equal to gas_temperature_c: "
                        "constant)", "C", *GAS_TEMPERATURE_RANGE_C, read_only=True),
    ParameterSpec.local("gas_temperature_ramp_start_s", 0.0, "Drive time the gas temperature starts to change at", "s",
                        0.0, 1.0e6, read_only=True),
    ParameterSpec.local("gas_temperature_ramp_s", 0.0, "Time the gas temperature takes from start to end (0: a step)",
                        "s", 0.0, 1.0e6, read_only=True),
    ParameterSpec.local("temperature_rate_hz", 1.0, "Rate of the gas temperature topics (0: a truck without gas "
                        "temperature sensors)", "Hz", 0.0, 1000.0, read_only=True),
    ParameterSpec.local("temperature_noise_k", 0.2, "Gas temperature sensor noise (1 sigma)", "K", 0.0, 10.0,
                        read_only=True),
    ParameterSpec.local("noise_seed", 0, "Seed of the sensor noise", "", 0, 2**31 - 1, read_only=True),
    ParameterSpec.local("wait_for_subscribers", 0, "Start driving once every telemetry topic has this many "
                        "subscriptions matched (0 = at once)", "", 0, 100, read_only=True),
    ParameterSpec.local("wait_for_nodes", "", "Start driving only once these nodes subscribe to every telemetry "
                        "topic (comma-separated node names, relative ones in this node's namespace; '' = none)",
                        read_only=True),
    ParameterSpec.local("fault_corner", "", "Corner of the fault ('' = a healthy truck)", choices=("", *CORNER_KEYS),
                        read_only=True),
    ParameterSpec.local("fault_kind", "leak", "leak: the precharge falls; clog: the orifice narrows",
                        choices=tuple(FAULT_KINDS), read_only=True),
    ParameterSpec.local("fault_start_s", 0.0, "Drive time the fault starts at", "s", 0.0, 1.0e6, read_only=True),
    ParameterSpec.local("fault_rate_per_s", 0.0, "Fraction of the nominal value lost per second", "1/s", 0.0, 1.0,
                        read_only=True),
    ParameterSpec.local("fault_floor", 0.1, "Fraction of the nominal value the fault stops at", "", 0.01, 1.0,
                        read_only=True),
)


class VirtualTruckNode(TwinNode):
    """Publishes a :class:`TruckStream` at real time in the telemetry convention."""

    def __init__(self, **node_options: Any) -> None:
        super().__init__("virtual_truck", **node_options)
        p = self._p = declare(self, PARAMETERS)
        truck = truck_config(self, p)
        design = design_from_parameters(declare(self, design_specs(False, truck.design)))
        friction = declare(self, friction_specs(truck.design))
        design = CornerDesign(*(dataclasses.replace(s, seal_friction_n=friction[f"{c}.seal_friction_n"])
                                for c, s in zip(CORNER_KEYS, design.struts)))
        refuse_unknown(self)
        run = RunConfig(step_s=1.0e-3, duration_s=p["duration_s"], warmup_s=0.0)
        road = RoadConfig(road_class=p["road_class"], road_seed=p["road_seed"], speed_m_s=p["speed_m_s"])
        faults = [StrutFault(p["fault_corner"], p["fault_kind"], p["fault_start_s"], p["fault_rate_per_s"],
                             p["fault_floor"])] if p["fault_corner"] else []
        noise = SensorNoise(p["pressure_noise_pa"], p["stroke_noise_m"], p["accel_noise_m_s2"], p["gyro_noise_rad_s"],
                            p["temperature_noise_k"])
        temperature = GasTemperature(p["gas_temperature_c"], p["gas_temperature_end_c"], p["gas_temperature_ramp_start_s"],
                                     p["gas_temperature_ramp_s"])
        self.stream = TruckStream(dataclasses.replace(truck, design=design, run=run, road=road), faults, noise, p["rate_hz"],
                                  p["noise_seed"], stroke_zero=p["stroke_zero"],
                                  temperatures=[temperature] if p["gas_temperature_c"] != 20.0 or
                                  p["gas_temperature_end_c"] != 20.0 else [],
                                  calibration=dataclasses.replace(truck, run=run, road=road))
        self._variance = noise.sigmas() ** 2
        self._temperature_every = 0 if p["temperature_rate_hz"] <= 0 else max(
            1, int(round(1.0 / (p["temperature_rate_hz"] * run.step_s))))
        spec = TelemetryMap.default().specs
        c = self.counter = PublishCounter()
        qos = stream_qos()
        self._pressure = [c.create(self, FluidPressure, spec[f"pressure_{k}"].topic.lstrip("/"), qos) for k in CORNER_KEYS]
        self._temperature = [c.create(self, Temperature, spec[f"temperature_{k}"].topic.lstrip("/"), qos)
                             for k in CORNER_KEYS] if self._temperature_every else []
        self._joints = c.create(self, JointState, spec["stroke_fl"].topic.lstrip("/"), qos)
        self._imu = c.create(self, Imu, spec["accel_z"].topic.lstrip("/"), qos)
        self._diag_pub = c.create(self, DiagnosticArray, "/diagnostics", 10)
        self._names = [str(spec[f"stroke_{k}"].key) for k in CORNER_KEYS]
        self._gate = StartGate(self, [*self._pressure, self._joints, self._imu], p["wait_for_nodes"],
                               p["wait_for_subscribers"])
        self._ended = False
        self._t0_ns: int | None = None  # node-clock time the drive started (at the first tick the gate opens)
        self.create_timer(PERIOD_S, self._tick)
        self.create_timer(1.0, self._on_diagnostics_timer)
        self.get_logger().info(f"virtual truck: {p['duration_s']:g} s of class {p['road_class']} road at "
                               f"{p['speed_m_s']:g} m/s, sensors at {p['rate_hz']:g} Hz on "
                               f"{self._joints.topic} and its siblings"
                               + (f"; {p['fault_kind']} on {p['fault_corner']} from {p['fault_start_s']:g} s"
                                  if faults else ""))

    def _tick(self) -> None:
        now_ns = self.get_clock().now().nanoseconds
        if self._t0_ns is None:
            if not self._gate.ready():
                return
            self._t0_ns = now_ns
            self.get_logger().info(f"driving: {self._gate.describe()}")
        due = int((now_ns - self._t0_ns) * 1e-9 / self.stream.config.run.step_s)
        limit = self.stream.sample + MAX_BURST * self.stream.decimation
        index, values = self.stream.advance_to(min(due, limit))
        step_ns = int(round(self.stream.config.run.step_s * 1e9))
        for k, row in zip(index, values):
            self._publish(self._t0_ns + int(k) * step_ns, row)
            if self._temperature_every and int(k) % self._temperature_every == 0:
                self._publish_temperature(self._t0_ns + int(k) * step_ns, row)
        if self.stream.sample >= self.stream.samples and not self._ended:
            self._ended = True
            self.get_logger().info(f"road ended after {self.stream.samples * self.stream.config.run.step_s:g} s")

    def _publish(self, stamp_ns: int, row: np.ndarray) -> None:
        sec, nsec = divmod(stamp_ns, 1_000_000_000)
        for i, pub in enumerate(self._pressure):
            msg = FluidPressure()
            msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nsec
            msg.header.frame_id = f"strut_{CORNER_KEYS[i]}"
            msg.fluid_pressure, msg.variance = float(row[i]), float(self._variance[i])
            pub.publish(msg)
        joints = JointState()
        joints.header.stamp.sec, joints.header.stamp.nanosec = sec, nsec
        joints.name = self._names
        joints.position = [float(v) for v in row[4:8]]
        self._joints.publish(joints)
        imu = Imu()
        imu.header.stamp.sec, imu.header.stamp.nanosec = sec, nsec
        imu.header.frame_id = "base_link"
        imu.orientation_covariance[0] = -1.0  # no orientation estimate
        imu.linear_acceleration.z = float(row[TRUCK_SIGNALS.index("accel_z")])
        imu.angular_velocity.x = float(row[TRUCK_SIGNALS.index("roll_rate")])
        imu.angular_velocity.y = float(row[TRUCK_SIGNALS.index("pitch_rate")])
        imu.linear_acceleration_covariance[8] = float(self._variance[8])
        imu.angular_velocity_covariance[0] = imu.angular_velocity_covariance[4] = float(self._variance[9])
        self._imu.publish(imu)

    def _publish_temperature(self, stamp_ns: int, row: np.ndarray) -> None:
        sec, nsec = divmod(stamp_ns, 1_000_000_000)
        for i, (pub, kelvin) in enumerate(zip(self._temperature, row[_TEMPERATURES])):
            msg = Temperature()
            msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nsec
            msg.header.frame_id = f"strut_{CORNER_KEYS[i]}"
            msg.temperature = float(kelvin - ZERO_CELSIUS_K)  # the message is in degrees Celsius
            msg.variance = float(self._variance[_TEMPERATURES][i])
            pub.publish(msg)

    def _on_diagnostics_timer(self) -> None:
        s = self.stream
        design = s.design_now()
        values = {f"{k}.charge_pressure_pa": f"{d.charge_pressure_pa:.6g}" for k, d in zip(CORNER_KEYS, design.struts)}
        values |= {f"{k}.orifice_diameter_m": f"{d.orifice_diameter_m:.6g}" for k, d in zip(CORNER_KEYS, design.struts)}
        values |= {f"{k}.gas_temperature_c": f"{t - ZERO_CELSIUS_K:.2f}" for k, t in zip(CORNER_KEYS, s.temperatures_now_k())}
        static = s.static_now()
        values |= {f"{k}.static_stroke_m": f"{y:.6g}" for k, y in zip(CORNER_KEYS, static.stroke_m)}
        values |= {f"{k}.static_load_n": f"{f:.6g}" for k, f in zip(CORNER_KEYS, static.loads_n)}
        drive_s = s.sample * s.config.run.step_s
        state = ("road ended" if s.sample >= s.samples else "driving") if self._t0_ns is not None else \
            "waiting for subscribers"
        status = Status(f"{status_path(self)}/drive", OK, f"{state} at {drive_s:.1f} s", values)
        self.counter.report(self, self._diag_pub, [status])

    def final_report(self) -> None:
        self.counter.final_report(self, self._diag_pub)


#: Every parameter of the node (its --help; the generated reference, docs/reference/parameters.md).
NODE_PARAMETERS = PARAMETERS + design_specs(False) + friction_specs(CornerDesign())


def main(args: Sequence[str] | None = None) -> int:
    """Console script ``virtual_truck`` (``ros2 run hp_ros virtual_truck``)."""
    return run_node(VirtualTruckNode, args, "virtual_truck", parameters=NODE_PARAMETERS)


if __name__ == "__main__":
    raise SystemExit(main())
