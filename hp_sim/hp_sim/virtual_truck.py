"""A virtual truck's sensors, live: the twin driven over its road in real time, read out as a
truck's telemetry stack reads a real one (no ROS; the ``virtual_truck`` node publishes it).

:func:`truck_signals` turns full telemetry rows into what a truck measures: per corner the
gas pressure (absolute) and the strut's compression from its own static point or from the
nominal truck's ride height (a sagging strut shows; :data:`STROKE_REFERENCES`), the body IMU
at the CG in the REP-103 body frame (vertical specific force with gravity, +g at rest; roll
rate; pitch rate). :class:`TruckStream` runs a truck
(a TwinConfig, its road, :mod:`hp_sim.faults` developing while it drives) chunk by chunk
and returns those signals with white sensor noise, at a rate that divides the integrator's.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .config import CORNER_KEYS, ConfigError, CornerDesign, TwinConfig, as_corner_design
from .faults import StrutFault, design_at, static_stroke_m
from .integrator import BatchStepper
from .model import pack_parameters
from .road import RoadProfile, iso8608_road
from .signals import ALL_CHANNELS, group_start

#: The signals of a truck, in order (the telemetry convention's, see the README).
TRUCK_SIGNALS = (*(f"pressure_{c}" for c in CORNER_KEYS), *(f"stroke_{c}" for c in CORNER_KEYS),
                 "accel_z", "roll_rate", "pitch_rate")
_P, _Y = group_start("gas_pressure"), group_start("deflection")
_AZ, _ROLL, _PITCH = (ALL_CHANNELS.index(n) for n in ("accel_cg_m_s2", "roll_rad", "pitch_rad"))
_WX, _WY = ALL_CHANNELS.index("roll_rate_rad_s"), ALL_CHANNELS.index("pitch_rate_rad_s")
#: Where the stroke sensor reads zero: ``static``, the strut's own static point (a stack that
#: zeroes its sensors at rest under load; what hp-identify's strut fit assumes), or
#: ``nominal``, the nominal truck's static ride height (a fixed calibration: a leaking strut
#: shows its sag).
STROKE_REFERENCES = ("static", "nominal")
#: How often the faults' design is refreshed while driving [s].
FAULT_UPDATE_S = 0.1


def truck_signals(rows: np.ndarray, gravity_m_s2: float, sag_m: np.ndarray | None = None) -> np.ndarray:
    """(n, 11) :data:`TRUCK_SIGNALS` of full telemetry ``rows`` (n, ALL_CHANNELS); ``sag_m``
    (4,): each strut's static compression beyond the nominal design's."""
    roll, pitch = rows[:, _ROLL], rows[:, _PITCH]
    out = np.empty((rows.shape[0], len(TRUCK_SIGNALS)))
    out[:, 0:4] = rows[:, _P : _P + 4]
    out[:, 4:8] = rows[:, _Y : _Y + 4] + (0.0 if sag_m is None else sag_m)
    out[:, 8] = np.cos(roll) * np.cos(pitch) * (rows[:, _AZ] + gravity_m_s2)  # body-frame specific force
    out[:, 9] = rows[:, _WX]
    out[:, 10] = np.cos(roll) * rows[:, _WY]
    return out


@dataclass(frozen=True)
class SensorNoise:
    """White noise (1 sigma, SI) of each kind of sensor."""

    pressure_pa: float = 20.0e3
    stroke_m: float = 0.1e-3
    accel_m_s2: float = 0.05
    gyro_rad_s: float = 0.002

    def sigmas(self) -> np.ndarray:
        return np.array([self.pressure_pa] * 4 + [self.stroke_m] * 4 + [self.accel_m_s2] + [self.gyro_rad_s] * 2)


class TruckStream:
    """A truck driven live: :meth:`advance_to` integrates up to a sample and returns the
    sensor samples due since the last call (every ``decimation``-th integrator sample)."""

    def __init__(self, config: TwinConfig, faults: Sequence[StrutFault] = (), noise: SensorNoise | None = None,
                 rate_hz: float = 500.0, seed: int = 0, road: RoadProfile | None = None,
                 stroke_reference: str = "static") -> None:
        step = config.run.step_s
        ratio = 1.0 / (rate_hz * step)
        if not math.isfinite(ratio) or abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ConfigError("rate_hz", rate_hz, f"a rate that divides the integrator's {1.0 / step:g} Hz (e.g. 500, 250)")
        if stroke_reference not in STROKE_REFERENCES:
            raise ConfigError("stroke_reference", stroke_reference, "one of " + ", ".join(STROKE_REFERENCES))
        self.config, self.faults, self.stroke_reference = config, tuple(faults), stroke_reference
        self.nominal = as_corner_design(config.design)
        self.decimation = int(round(ratio))
        self.road = road if road is not None else iso8608_road(config.road, config.vehicle, config.run)
        self.noise = noise or SensorNoise()
        self._rng = np.random.default_rng(seed)
        self._stepper = BatchStepper([self.nominal], config.vehicle, config.strut, step, full=True)
        self._base_stroke = static_stroke_m(self.nominal, config.vehicle, config.strut)
        self._sag = np.zeros(4)
        self._every = max(1, int(round(FAULT_UPDATE_S / step)))

    @property
    def sample(self) -> int:
        """The next integrator sample to be recorded."""
        return self._stepper.sample

    @property
    def samples(self) -> int:
        """Integrator samples the road holds (the stream ends there)."""
        return self.road.elevation_m.shape[0] - 1

    def design_now(self) -> CornerDesign:
        """The design in effect (the faults applied at the current drive time)."""
        return design_at(self.nominal, self.faults, self.sample * self.config.run.step_s)

    def advance_to(self, sample: int) -> tuple[np.ndarray, np.ndarray]:
        """(integrator sample indices (m,), noisy signals (m, 11)) of the sensor samples in
        [self.sample, sample), the faults refreshed every FAULT_UPDATE_S."""
        sample = min(int(sample), self.samples)
        rows, index = [], []
        while self.sample < sample:
            if self.faults:
                self._apply_faults()
            end = min(sample, (self.sample // self._every + 1) * self._every) if self.faults else sample
            k0 = self.sample
            out = self._stepper.advance(self.road.elevation_m[k0 : end + 1])[0]
            first = (-k0) % self.decimation
            rows.append(truck_signals(out[first :: self.decimation], self.config.vehicle.gravity_m_s2, self._sag))
            index.append(np.arange(k0 + first, end, self.decimation))
        if not rows:
            return np.zeros(0, dtype=np.int64), np.zeros((0, len(TRUCK_SIGNALS)))
        signals = np.concatenate(rows)
        signals += self._rng.standard_normal(signals.shape) * self.noise.sigmas()
        return np.concatenate(index), signals

    def _apply_faults(self) -> None:
        cfg = self.config
        design = design_at(self.nominal, self.faults, self.sample * cfg.run.step_s)
        self._stepper.params = pack_parameters([design], cfg.vehicle, cfg.strut)
        if self.stroke_reference == "nominal":
            self._sag = static_stroke_m(design, cfg.vehicle, cfg.strut) - self._base_stroke
