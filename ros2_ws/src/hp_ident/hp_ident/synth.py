"""A virtual truck: telemetry of a truck whose struts are known, from the project's simulator.

:class:`VirtualTruck` is a plain class (the ``virtual_truck`` node publishes the same truck
live): give it a :class:`~hp_sim.config.TwinConfig` (vehicle incl. payload, strut geometry,
per-corner design with its seal friction, road), a :class:`SensorModel`, and optionally the
struts' gas temperatures and the truck its stroke sensors were calibrated on;
:meth:`VirtualTruck.log` simulates the run (1 ms steps, :class:`hp_sim.virtual_truck.TruckStream`:
the static loads shared as four struts under a rigid body share them) and returns a
:class:`TruckLog`: per signal the sensor samples at the log rate (the gas temperatures at
``temperature_rate_hz``), with white noise, late stamps (jitter) and dropped messages.
:func:`write_mcap` writes it as a bare ``.mcap`` in the default convention (or any
:class:`~hp_ident.telemetry_map.TelemetryMap` whose signals sit in FluidPressure, Temperature,
JointState and Imu messages), :func:`write_csv` in the CSV form, and :func:`write_road_csv` the
road under the wheels (the simulator's road format; time 0 = the log's first stamp, the run's
start).
"""

from __future__ import annotations

import math
import os
import shutil
import tempfile
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from hp_bag.writer import BagWriter
from hp_sim.config import CORNER_KEYS, ZERO_CELSIUS_K, RunConfig, TwinConfig
from hp_sim.faults import GasTemperature
from hp_sim.road import RoadProfile, save_road_csv
from hp_sim.virtual_truck import TRUCK_SIGNALS, SensorNoise, TruckStream

from .logs import CSV_COLUMNS, CSV_OPTIONAL_COLUMNS, RawSeries
from .sensor_cdr import encode_fluid_pressure, encode_imu, encode_joint_state, encode_temperature
from .telemetry_map import SignalSpec, TelemetryMap

__all__ = ["SensorModel", "TruckLog", "VirtualTruck", "raw_series", "write_mcap", "write_csv", "write_road_csv", "ORIGIN_NS",
           "can_frames", "write_can"]

#: Stamp of the first sample (2025-06-15 15:06:40 UTC): a plausible wall-clock time.
ORIGIN_NS = 1_750_000_000 * 1_000_000_000


@dataclass(frozen=True)
class SensorModel:
    """Noise (1 sigma, SI), stamp jitter (late by up to ``jitter_s``), message drop rate, rate;
    the gas temperatures at ``temperature_rate_hz`` (0: the truck has no temperature sensors)."""

    rate_hz: float = 500.0
    pressure_noise_pa: float = 20.0e3
    stroke_noise_m: float = 0.1e-3
    accel_noise_m_s2: float = 0.05
    gyro_noise_rad_s: float = 0.002
    jitter_s: float = 0.1e-3
    drop_fraction: float = 0.005
    seed: int = 0
    #: an outage: (signal id, start [s], length [s]): that signal's topic sends nothing meanwhile
    outage: tuple[str, float, float] | None = None
    #: the gas temperature topics' rate [Hz] (0: none) and their noise [K]; a CAN strut ECU sends
    #: the temperature with each pressure instead (:func:`can_frames`)
    temperature_rate_hz: float = 1.0
    temperature_noise_k: float = 0.2

    @staticmethod
    def ideal(rate_hz: float = 500.0) -> SensorModel:
        return SensorModel(rate_hz, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, temperature_noise_k=0.0)


@dataclass
class TruckLog:
    """Sensor samples per signal id: ``time_ns[id]`` (stamps) and ``value[id]`` (SI), plus
    what is true: ``config`` (the truck) and ``road``. Signals of one topic share stamps."""

    config: TwinConfig
    road: RoadProfile
    time_ns: dict[str, np.ndarray] = field(default_factory=dict)
    value: dict[str, np.ndarray] = field(default_factory=dict)
    #: index of each sample on the nominal grid (k / rate_hz from the origin)
    index: dict[str, np.ndarray] = field(default_factory=dict)
    rate_hz: float = 500.0
    #: the struts' true gas temperature per corner at each of its pressure samples [K] (what a CAN
    #: strut ECU reports with each pressure), the sensors' temperature noise [K] and the seed of that noise
    gas_temperature_k: dict[str, np.ndarray] = field(default_factory=dict)
    temperature_noise_k: float = 0.0
    seed: int = 0


class VirtualTruck:
    """Simulate a known truck and sample its sensors (see the module docstring).

    ``temperatures``: the struts' gas temperatures (20 C where none is given);
    ``calibration``: the truck the stroke sensors were calibrated on (its ride height is their
    zero; default ``config``: a truck whose struts are the nominal ones); ``stroke_zero``:
    ``calibration`` or ``static`` (:data:`hp_sim.virtual_truck.STROKE_ZEROS`)."""

    def __init__(self, config: TwinConfig, sensors: SensorModel | None = None, *,
                 temperatures: tuple[GasTemperature, ...] = (), calibration: TwinConfig | None = None,
                 stroke_zero: str = "calibration") -> None:
        self.config = config
        self.sensors = sensors or SensorModel()
        self.temperatures, self.calibration, self.stroke_zero = tuple(temperatures), calibration, stroke_zero
        step = config.run.step_s
        ratio = 1.0 / (self.sensors.rate_hz * step)
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError(f"rate_hz = {self.sensors.rate_hz:g}: the log rate must divide the simulator's "
                             f"{1.0 / step:g} Hz (e.g. 500, 250, 1000)")
        self.decimation = int(round(ratio))

    def stream(self) -> TruckStream:
        """The noise-free :class:`~hp_sim.virtual_truck.TruckStream` of this truck at the log rate."""
        cfg = self.config
        return TruckStream(cfg, noise=SensorNoise(0.0, 0.0, 0.0, 0.0, 0.0), rate_hz=self.sensors.rate_hz,
                           stroke_zero=self.stroke_zero, temperatures=self.temperatures,
                           calibration=self.calibration)

    def truth(self) -> tuple[np.ndarray, RoadProfile, np.ndarray]:
        """(times from the start [s], road, (n, 15) true signals: p x4, y x4, a_z incl. g, roll
        rate, pitch rate, gas temperature x4 [K])."""
        stream = self.stream()
        index, out = stream.advance_to(stream.samples)
        return index * self.config.run.step_s, stream.road, out

    def log(self, telemetry: TelemetryMap | None = None, truth: tuple[np.ndarray, RoadProfile, np.ndarray] | None = None,
            sensors: SensorModel | None = None) -> TruckLog:
        """Sensor samples of the run (``truth``: a :meth:`truth` computed before, to draw many
        noisy logs of one run; ``sensors``: another sensor model at the same rate)."""
        telemetry = telemetry or TelemetryMap.default()
        t, road, true = truth if truth is not None else self.truth()
        s = sensors or self.sensors
        rng = np.random.default_rng(s.seed)
        noise = [s.pressure_noise_pa] * 4 + [s.stroke_noise_m] * 4 + [s.accel_noise_m_s2] + [s.gyro_noise_rad_s] * 2
        order = [f"pressure_{c}" for c in CORNER_KEYS] + [f"stroke_{c}" for c in CORNER_KEYS] + ["accel_z", "roll_rate", "pitch_rate"]
        log = TruckLog(self.config, road, rate_hz=s.rate_hz, temperature_noise_k=s.temperature_noise_k, seed=s.seed)
        topics: dict[str, list[str]] = {}
        for sid in order:
            topics.setdefault(telemetry.specs[sid].topic, []).append(sid)
        base_ns = ORIGIN_NS + np.round(t * 1e9).astype(np.int64)
        for sids in topics.values():
            n = t.size
            keep = rng.random(n) >= s.drop_fraction
            if s.outage is not None and s.outage[0] in sids:
                keep &= ~((t >= s.outage[1]) & (t < s.outage[1] + s.outage[2]))
            keep[0] = True  # the first stamp is the log's origin: keep it exact
            late = np.round(rng.uniform(0.0, s.jitter_s, n) * 1e9).astype(np.int64)
            late[0] = 0
            stamps = (base_ns + late)[keep]
            for sid in sids:
                j = order.index(sid)
                log.time_ns[sid] = stamps
                log.index[sid] = np.flatnonzero(keep)
                log.value[sid] = (true[:, j] + noise[j] * rng.standard_normal(n))[keep]
        for c in CORNER_KEYS:  # the true gas temperature with each pressure sample
            log.gas_temperature_k[c] = true[log.index[f"pressure_{c}"], TRUCK_SIGNALS.index(f"temperature_{c}")]
        if s.temperature_rate_hz > 0:  # the gas temperatures: slow topics of their own (their own draws)
            every = max(1, int(round(s.rate_hz / s.temperature_rate_hz)))
            trng = np.random.default_rng([s.seed, 2])
            k = np.arange(0, t.size, every)
            for c in CORNER_KEYS:
                sid = f"temperature_{c}"
                log.time_ns[sid] = base_ns[k]
                log.index[sid] = k
                log.value[sid] = true[k, TRUCK_SIGNALS.index(sid)] + s.temperature_noise_k * trng.standard_normal(k.size)
        return log


def raw_series(log: TruckLog, telemetry: TelemetryMap | None = None) -> dict[str, RawSeries]:
    """``log`` as the log readers give it (in memory: no file between the truck and the fit;
    relative topics named as in the root namespace)."""
    telemetry = (telemetry or TelemetryMap.default()).in_namespace("/")
    return {sid: RawSeries(telemetry.specs[sid], log.time_ns[sid] * 1e-9, log.value[sid].copy()) for sid in log.value}


def _raw(spec: SignalSpec, value: np.ndarray) -> np.ndarray:
    """SI -> what the map's sensor reports (inverse of the map's conversion)."""
    return (value - spec.si_offset) / spec.factor


def write_mcap(log: TruckLog, path: str | os.PathLike[str], telemetry: TelemetryMap | None = None) -> Path:
    """``log`` as a bare ``.mcap`` file (rosbag2's storage format; no ``metadata.yaml``), the
    map's relative topics in the root namespace."""
    telemetry = (telemetry or TelemetryMap.default()).in_namespace("/")
    out = Path(path)
    if out.exists():
        raise FileExistsError(f"{out} exists")
    by_topic: dict[str, list[SignalSpec]] = {}
    for sid in log.value:
        spec = telemetry.specs[sid]
        by_topic.setdefault(spec.topic, []).append(spec)
    with tempfile.TemporaryDirectory(dir=out.parent if out.parent.exists() else None) as tmp:
        bag_dir = Path(tmp) / "bag"
        with BagWriter(bag_dir) as writer:
            streams = []
            for topic, specs in by_topic.items():
                tid = writer.add_topic(topic, specs[0].type_name)
                streams.append((tid, specs, log.time_ns[specs[0].id], [_raw(s, log.value[s.id]) for s in specs]))
            messages = []
            for tid, specs, stamps, raws in streams:
                encode = _encoder(specs)
                # received 1 ms after the sample was due (the stamp may be off: jitter, faults)
                index = log.index.get(specs[0].id)
                received = (ORIGIN_NS + np.round((index / log.rate_hz + 1e-3) * 1e9).astype(np.int64)
                            if index is not None and index.size == stamps.size else stamps)
                for k in range(stamps.size):
                    messages.append((int(received[k]), tid, encode(int(stamps[k]), [float(r[k]) for r in raws])))
            messages.sort(key=lambda m: m[0])
            for stamp, tid, data in messages:
                writer.write(tid, data, stamp)
        files = sorted(bag_dir.glob("*.mcap"))
        shutil.move(str(files[0]), out)
    return out


def _encoder(specs: list[SignalSpec]):
    type_name = specs[0].type_name
    if type_name == "sensor_msgs/msg/FluidPressure":
        if len(specs) != 1 or specs[0].field != "fluid_pressure":
            raise ValueError(f"{specs[0].topic}: one FluidPressure signal in field fluid_pressure per topic")
        return lambda stamp, v: encode_fluid_pressure(stamp, "strut", v[0])
    if type_name == "sensor_msgs/msg/Temperature":
        if len(specs) != 1 or specs[0].field != "temperature":
            raise ValueError(f"{specs[0].topic}: one Temperature signal in field temperature per topic")
        return lambda stamp, v: encode_temperature(stamp, "strut", v[0])
    if type_name == "sensor_msgs/msg/JointState":
        if any(s.field != "position" or s.key is None or s.key_field != "name" for s in specs):
            raise ValueError(f"{specs[0].topic}: JointState signals must be position selected by name")
        names = [str(s.key) for s in specs]
        return lambda stamp, v: encode_joint_state(stamp, "base_link", names, v)
    if type_name == "sensor_msgs/msg/Imu":
        slots = {"angular_velocity.x": 0, "angular_velocity.y": 1, "angular_velocity.z": 2,
                 "linear_acceleration.x": 3, "linear_acceleration.y": 4, "linear_acceleration.z": 5}
        idx = []
        for s in specs:
            if s.field not in slots:
                raise ValueError(f"{s.topic}: Imu field {s.field!r} cannot be written (one of {', '.join(slots)})")
            idx.append(slots[s.field])

        def imu(stamp: int, v: list[float]) -> bytes:
            vec = [0.0] * 6
            for i, x in zip(idx, v):
                vec[i] = x
            return encode_imu(stamp, "imu_link", vec[:3], vec[3:])
        return imu
    raise ValueError(f"{specs[0].topic}: the virtual truck writes FluidPressure, Temperature, JointState and Imu, not "
                     f"{type_name}")


def write_csv(log: TruckLog, path: str | os.PathLike[str]) -> Path:
    """``log`` in the CSV form: one row per nominal sample time (what an exporter that puts all
    signals on one clock writes); a sample that was not received is an empty field."""
    ids = [f"pressure_{c}" for c in CORNER_KEYS] + [f"stroke_{c}" for c in CORNER_KEYS] + ["accel_z", "roll_rate", "pitch_rate"]
    temps = [f"temperature_{c}" for c in CORNER_KEYS if f"temperature_{c}" in log.value]
    n = 1 + max(int(log.index[i].max()) for i in ids)
    cols = np.full((n, len(ids) + len(temps)), np.nan)
    for j, sid in enumerate(ids + temps):
        cols[log.index[sid], j] = log.value[sid] - (ZERO_CELSIUS_K if sid in temps else 0.0)  # temperatures in Celsius
    header = list(CSV_COLUMNS) + [CSV_OPTIONAL_COLUMNS[CORNER_KEYS.index(sid.split("_")[1])] for sid in temps]
    out = Path(path)
    with out.open("w") as fh:
        fh.write(",".join(header) + "\n")
        for k in range(n):
            fh.write(f"{k / log.rate_hz:.9f}," + ",".join("" if math.isnan(x) else repr(float(x)) for x in cols[k]) + "\n")
    return out


def can_frames(log: TruckLog, db: Any, telemetry: TelemetryMap, source_address: int | None = None) -> Any:
    """The frames the truck's ECU sends (:class:`hp_ident.can_decode.FrameBatch`, in time
    order): per message of the map's CAN entries one frame per sample, stamped when the
    sample was taken (the log's stamps, jitter included); a dropped sample is a frame lost
    (its counter value skipped). The gas temperature rides with each corner's pressure."""
    from .can_decode import CanEncoder

    times = {sid: log.time_ns[sid] * 1e-9 for sid in log.value}
    values = dict(log.value)
    index = dict(log.index)
    rng = np.random.default_rng(log.seed + 7919)
    for c in CORNER_KEYS:
        sid, p = f"temperature_{c}", f"pressure_{c}"
        if sid in telemetry.specs and telemetry.specs[sid].is_can:
            times[sid], index[sid] = times[p], index[p]
            values[sid] = log.gas_temperature_k[c] + log.temperature_noise_k * rng.standard_normal(times[p].size)
    return CanEncoder(db, telemetry, source_address).encode(times, values, index)


def write_can(log: TruckLog, path: str | os.PathLike[str], db: Any, telemetry: TelemetryMap,
              source_address: int | None = None) -> Path:
    """``log`` as a CAN log at ``path`` (``.blf``, ``.asc``, ``.log`` candump -L, ``.mf4``, or
    ``.mcap`` with can_msgs/msg/Frame): what the ECU described by the DBC ``db`` and the map
    sends (:func:`can_frames`)."""
    from .can_logs import write_frames

    out = Path(path)
    if out.exists():
        raise FileExistsError(f"{out} exists")
    return write_frames(can_frames(log, db, telemetry, source_address), out)


def write_road_csv(log: TruckLog, path: str | os.PathLike[str]) -> Path:
    save_road_csv(log.road, Path(path))
    return Path(path)


def truck_config(base: TwinConfig, *, duration_s: float, sprung_mass_kg: float | None = None,
                 charge_loss: dict[str, float] | None = None, orifice_m: dict[str, float] | None = None,
                 road_class: str | None = None, road_seed: int | None = None,
                 seal_friction_n: dict[str, float] | None = None) -> TwinConfig:
    """``base`` with a payload (sprung mass), leaking struts (fraction of p_a V_a lost, taken
    off p_a), orifices of other diameters and seal frictions; the run lasts ``duration_s``."""
    struts = list(base.design.struts)
    for corner, loss in (charge_loss or {}).items():
        i = CORNER_KEYS.index(corner)
        struts[i] = replace(struts[i], charge_pressure_pa=struts[i].charge_pressure_pa * (1.0 - loss))
    for corner, d in (orifice_m or {}).items():
        i = CORNER_KEYS.index(corner)
        struts[i] = replace(struts[i], orifice_diameter_m=d)
    for corner, f in (seal_friction_n or {}).items():
        i = CORNER_KEYS.index(corner)
        struts[i] = replace(struts[i], seal_friction_n=f)
    design = type(base.design)(*struts)
    vehicle = base.vehicle if sprung_mass_kg is None else replace(base.vehicle, sprung_mass_kg=sprung_mass_kg)
    road = base.road
    if road_class is not None:
        road = replace(road, road_class=road_class)
    if road_seed is not None:
        road = replace(road, road_seed=road_seed)
    run = RunConfig(step_s=base.run.step_s, duration_s=duration_s, warmup_s=min(base.run.warmup_s, 0.5 * duration_s))
    return replace(base, vehicle=vehicle, design=design, road=road, run=run)
