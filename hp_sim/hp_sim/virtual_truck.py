"""A virtual truck's sensors, live: the twin driven over its road in real time, read out as a
truck's telemetry stack reads a real one (no ROS; the ``virtual_truck`` node publishes it).

:func:`truck_signals` turns full telemetry rows into what a truck measures: per corner the
gas pressure (absolute), the strut's compression and the gas temperature, the body IMU at the
CG in the REP-103 body frame (vertical specific force with gravity, +g at rest; roll rate;
pitch rate). :class:`TruckStream` runs a truck (a TwinConfig, its road, :mod:`hp_sim.faults`
and gas temperatures developing while it drives, seal friction from its design) chunk by chunk
and returns those signals with white sensor noise, at a rate that divides the integrator's.

The truck stands as four struts under a rigid body stand (:mod:`hp_sim.statics`): a strut
with less charge than its neighbours, leaking or colder, stands lower and sheds load onto the
other diagonal, so the static loads the twin runs about are the equilibrium's, refreshed with
the faults and temperatures. The stroke sensor reads zero at the calibration ride height (the
nominal struts under the configured load at 20 C: a fixed point, so a sagging strut shows its
sag; ``stroke_zero`` ``calibration``) or at the strut's own static point in effect (a
stack that zeroes its sensors at rest; ``static``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .config import CORNER_KEYS, REFERENCE_TEMPERATURE_K, ConfigError, CornerDesign, TwinConfig, as_corner_design
from .faults import GasTemperature, StrutFault, design_at, gas_temperatures_k
from .integrator import BatchStepper
from .model import pack_parameters
from .road import RoadProfile, iso8608_road
from .signals import ALL_CHANNELS, group_start
from .statics import StaticState, static_equilibrium

#: The signals of a truck, in order (the telemetry convention's, see the README); SI (the
#: temperatures in K).
TRUCK_SIGNALS = (*(f"pressure_{c}" for c in CORNER_KEYS), *(f"stroke_{c}" for c in CORNER_KEYS),
                 "accel_z", "roll_rate", "pitch_rate", *(f"temperature_{c}" for c in CORNER_KEYS))
_N_RIDE = 11  # the signals before the temperatures
_P, _Y = group_start("gas_pressure"), group_start("deflection")
_AZ, _ROLL, _PITCH = (ALL_CHANNELS.index(n) for n in ("accel_cg_m_s2", "roll_rad", "pitch_rad"))
_WX, _WY = ALL_CHANNELS.index("roll_rate_rad_s"), ALL_CHANNELS.index("pitch_rate_rad_s")
#: Where the stroke sensor reads zero: ``calibration``, the calibration ride height (the
#: nominal struts under the configured load at 20 C; a fixed point: a leaking or cold strut
#: shows its sag), or ``static``, the strut's own static point in effect (a stack that zeroes
#: its sensors at rest under load).
STROKE_ZEROS = ("calibration", "static")
#: While driving, the design of the faults and temperatures in effect is refreshed often enough
#: that one refresh moves a strut's charge or orifice by at most this share of its nominal
#: value ...
FAULT_REFRESH_CHANGE = 1e-3
#: ... and at least this often [s]. Each refresh solves the truck's static equilibrium anew,
#: the stream's main cost after the ride model. A 30 % leak over 4 minutes and a warm-up of
#: 40 K in 10 minutes are refreshed every 0.5 s; a leak of 1 % a second every 0.1 s; a fault at
#: its floor, or a temperature that holds, every 0.5 s.
FAULT_REFRESH_MAX_S = 0.5


def fault_refresh_s(faults: Sequence[StrutFault], temperatures: Sequence[GasTemperature], time_s: float,
                    step_s: float) -> float:
    """How long the design in effect at drive time ``time_s`` holds before the next refresh
    [s]: :data:`FAULT_REFRESH_CHANGE` at the rate of the fastest fault or temperature ramp that
    changes within :data:`FAULT_REFRESH_MAX_S`, ending on the next fault start, temperature step
    or ramp end; at least one integrator step ``step_s``."""
    horizon = time_s + FAULT_REFRESH_MAX_S
    rates = [f.rate_per_s for f in faults if f.start_s < horizon and f.factor(time_s) > f.floor]
    events = [f.start_s for f in faults]
    for g in temperatures:
        if g.end_c is None:
            continue
        events += [g.ramp_start_s, g.ramp_start_s + g.ramp_s]
        if g.ramp_s > 0 and g.ramp_start_s < horizon and time_s < g.ramp_start_s + g.ramp_s:
            rates.append(abs(g.end_c - g.start_c) / g.ramp_s / (min(g.start_c, g.end_c) + 273.15))
    fastest = max(rates, default=0.0)
    period = FAULT_REFRESH_MAX_S if fastest <= 0 else min(FAULT_REFRESH_MAX_S, FAULT_REFRESH_CHANGE / fastest)
    period = min([period] + [e - time_s for e in events if e > time_s + 0.5 * step_s])
    return max(step_s, period)


def truck_signals(rows: np.ndarray, gravity_m_s2: float, stroke_offset_m: np.ndarray | None = None,
                  temperature_k: np.ndarray | None = None) -> np.ndarray:
    """(n, 15) :data:`TRUCK_SIGNALS` of full telemetry ``rows`` (n, ALL_CHANNELS);
    ``stroke_offset_m`` (4,): where each strut's static point reads on its sensor (its
    compression from the calibration ride height); ``temperature_k`` (4,): the gas
    temperatures (default 20 C)."""
    roll, pitch = rows[:, _ROLL], rows[:, _PITCH]
    out = np.empty((rows.shape[0], len(TRUCK_SIGNALS)))
    out[:, 0:4] = rows[:, _P : _P + 4]
    out[:, 4:8] = rows[:, _Y : _Y + 4] + (0.0 if stroke_offset_m is None else stroke_offset_m)
    out[:, 8] = np.cos(roll) * np.cos(pitch) * (rows[:, _AZ] + gravity_m_s2)  # body-frame specific force
    out[:, 9] = rows[:, _WX]
    out[:, 10] = np.cos(roll) * rows[:, _WY]
    out[:, 11:15] = REFERENCE_TEMPERATURE_K if temperature_k is None else temperature_k
    return out


@dataclass(frozen=True)
class SensorNoise:
    """White noise (1 sigma, SI) of each kind of sensor."""

    pressure_pa: float = 20.0e3
    stroke_m: float = 0.1e-3
    accel_m_s2: float = 0.05
    gyro_rad_s: float = 0.002
    temperature_k: float = 0.2

    def sigmas(self) -> np.ndarray:
        return np.array([self.pressure_pa] * 4 + [self.stroke_m] * 4 + [self.accel_m_s2] + [self.gyro_rad_s] * 2
                        + [self.temperature_k] * 4)


class TruckStream:
    """A truck driven live: :meth:`advance_to` integrates up to a sample and returns the
    sensor samples due since the last call (every ``decimation``-th integrator sample).

    ``temperatures``: the struts' gas temperatures (:class:`~hp_sim.faults.GasTemperature`;
    20 C where none is given); ``stroke_zero``: :data:`STROKE_ZEROS`;
    ``calibration``: the truck the stroke sensors were calibrated on (its design at 20 C under
    its vehicle; default ``config`` itself: a truck whose struts are its nominal ones)."""

    def __init__(self, config: TwinConfig, faults: Sequence[StrutFault] = (), noise: SensorNoise | None = None,
                 rate_hz: float = 500.0, seed: int = 0, road: RoadProfile | None = None,
                 stroke_zero: str = "calibration", temperatures: Sequence[GasTemperature] = (),
                 calibration: TwinConfig | None = None) -> None:
        step = config.run.step_s
        ratio = 1.0 / (rate_hz * step)
        if not math.isfinite(ratio) or abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ConfigError("rate_hz", rate_hz, f"a rate that divides the integrator's {1.0 / step:g} Hz (e.g. 500, 250)")
        if stroke_zero not in STROKE_ZEROS:
            raise ConfigError("stroke_zero", stroke_zero, "one of " + ", ".join(STROKE_ZEROS))
        self.config, self.faults, self.stroke_zero = config, tuple(faults), stroke_zero
        self.temperatures = tuple(temperatures)
        gas_temperatures_k(self.temperatures, 0.0)  # a corner given twice is refused here
        self.nominal = as_corner_design(config.design)
        self.decimation = int(round(ratio))
        self.road = road if road is not None else iso8608_road(config.road, config.vehicle, config.run)
        self.noise = noise or SensorNoise()
        self._rng = np.random.default_rng(seed)
        self._rng_temperature = np.random.default_rng([seed, 1])  # its own draws: the ride signals' noise is as without
        cal = calibration or config
        self._calibration_vehicle = cal.vehicle
        self._calibration_pv = np.array([s.charge_pressure_pa * s.gas_volume_m3 for s in as_corner_design(cal.design).struts])
        self._next_refresh = 0  # the integrator sample of the next refresh of the design
        self._changing = bool(self.faults or self.temperatures)
        self._stepper = BatchStepper([self.nominal], config.vehicle, config.strut, step, full=True)
        self._static = StaticState(np.asarray(config.vehicle.static_strut_load_n(), dtype=float), np.zeros(4), 0.0, 0.0,
                                   0.0)
        self._temperature_k = np.full(4, REFERENCE_TEMPERATURE_K)
        if self._changing or calibration is not None:
            self._apply_faults()

    @property
    def sample(self) -> int:
        """The next integrator sample to be recorded."""
        return self._stepper.sample

    @property
    def samples(self) -> int:
        """Integrator samples the road holds (the stream ends there)."""
        return self.road.elevation_m.shape[0] - 1

    def design_now(self) -> CornerDesign:
        """The design in effect (the faults and gas temperatures applied at the current drive
        time; its precharges are at the gas temperature)."""
        return design_at(self.nominal, self.faults, self.sample * self.config.run.step_s, self.temperatures)

    def static_now(self) -> StaticState:
        """The static state the twin runs about now (loads, strokes from the calibration ride height)."""
        return self._static

    def temperatures_now_k(self) -> np.ndarray:
        """(4,) the struts' gas temperatures in effect [K]."""
        return self._temperature_k.copy()

    def advance_to(self, sample: int) -> tuple[np.ndarray, np.ndarray]:
        """(integrator sample indices (m,), noisy signals (m, 15)) of the sensor samples in
        [self.sample, sample), the faults and temperatures refreshed as :func:`fault_refresh_s` says
        (at the same samples however the calls divide the drive)."""
        sample = min(int(sample), self.samples)
        rows, index = [], []
        while self.sample < sample:
            if self._changing and self.sample >= self._next_refresh:
                self._apply_faults()
            end = min(sample, self._next_refresh) if self._changing else sample
            k0 = self.sample
            out = self._stepper.advance(self.road.elevation_m[k0 : end + 1])[0]
            first = (-k0) % self.decimation
            offset = self._static.stroke_m if self.stroke_zero == "calibration" else None
            rows.append(truck_signals(out[first :: self.decimation], self.config.vehicle.gravity_m_s2, offset,
                                      self._temperature_k))
            index.append(np.arange(k0 + first, end, self.decimation))
        if not rows:
            return np.zeros(0, dtype=np.int64), np.zeros((0, len(TRUCK_SIGNALS)))
        signals = np.concatenate(rows)
        sigmas = self.noise.sigmas()
        signals[:, :_N_RIDE] += self._rng.standard_normal((signals.shape[0], _N_RIDE)) * sigmas[:_N_RIDE]
        signals[:, _N_RIDE:] += self._rng_temperature.standard_normal((signals.shape[0], 4)) * sigmas[_N_RIDE:]
        return np.concatenate(index), signals

    def _apply_faults(self) -> None:
        cfg = self.config
        time_s = self.sample * cfg.run.step_s
        design = design_at(self.nominal, self.faults, time_s, self.temperatures)
        pv = np.array([s.charge_pressure_pa * s.gas_volume_m3 for s in design.struts])
        self._static = static_equilibrium(pv, cfg.vehicle, cfg.strut, self._calibration_pv, self._calibration_vehicle)
        self._temperature_k = gas_temperatures_k(self.temperatures, time_s)
        self._stepper.params = pack_parameters([design], cfg.vehicle, cfg.strut, static_loads_n=self._static.loads_n)
        period = fault_refresh_s(self.faults, self.temperatures, time_s, cfg.run.step_s)
        self._next_refresh = self.sample + max(1, int(round(period / cfg.run.step_s)))
