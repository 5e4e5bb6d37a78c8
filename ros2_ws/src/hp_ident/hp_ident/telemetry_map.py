"""Which topic, type and field carries each signal the identification reads: the telemetry map.

Signals (SI after the map's scale and offset): ``pressure``, ``stroke`` and ``temperature`` per
corner (fl, fr, rl, rr; gas pressure absolute [Pa], strut compression [m], gas temperature [K],
optional: a stack without temperature sensors leaves it out), ``accel_z`` (body vertical
specific force at the CG, gravity included [m/s^2]), ``roll_rate`` and ``pitch_rate`` (REP-103
body rates [rad/s]). :meth:`TelemetryMap.default` is the default convention (README, "Telemetry
convention"); a YAML file adapts another stack without code::

    stroke_zero: calibration          # or static (see below)
    signals:
      - {signal: pressure, corner: fl, topic: /hyd/fl, type: sensor_msgs/msg/FluidPressure,
         field: fluid_pressure, unit: bar}
      - {signal: stroke, corner: fl, topic: /susp/js, type: sensor_msgs/msg/JointState,
         field: position, key: susp_fl, unit: mm, scale: -1}   # extension positive there
      - {signal: accel_z, topic: /ins/imu, type: sensor_msgs/msg/Imu, field: linear_acceleration.z}

value_SI = (raw * unit_factor + unit_offset) * scale + offset (the unit offset: Celsius and
Fahrenheit to kelvin). ``field`` is a path of attributes and indices
(``linear_acceleration.z``, ``data[2]``); ``key`` picks the element of an array field whose
entry in the array ``key_field`` (default ``name``) equals it (JointState). Signals the file
leaves out keep the default convention's entry. Errors name the file, the entry and the value.

CAN entries name a DBC message and signal instead of a field (:mod:`hp_ident.can_decode` decodes
them); the DBC gives the scaling and, unless the entry's ``unit`` says otherwise, the unit;
``source_address`` picks one ECU of several sending the same J1939 PGN::

      - {signal: pressure, corner: fl, can: {message: HPS_StrutFL, signal: StrutPressFL}}
      - {signal: stroke, corner: fl, can: {message: ASC3, signal: RelLevelFrontAxleLeft, source_address: 0x2F},
         scale: -1}

``stroke_zero``: where the stroke sensors read zero: ``calibration`` (the default: a fixed ride
height, the nominal struts' under the configured load at 20 C; the identification estimates
each strut's static point on it, its sag) or ``static`` (each strut's own static point: a stack
that zeroes its sensors at rest).

Topic names are ROS names: absolute (``/ins/imu``) or relative (``truck/imu``, as the default
convention's are). :meth:`TelemetryMap.in_namespace` resolves the relative ones in a namespace,
as ROS resolves a node's relative names (the strut monitor: in its own namespace); offline,
:func:`hp_ident.logs.read_log` finds the namespace the log recorded them under.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from hp_sim.config import CORNER_KEYS, ConfigError, read_yaml
from hp_sim.virtual_truck import STROKE_ZEROS  # where the stroke sensors read zero (the module docstring)

__all__ = ["SignalSpec", "TelemetryMap", "SIGNALS", "UNITS", "UNIT_OFFSETS", "signal_id", "SIGNAL_RANGES", "in_namespace",
           "check_namespace", "OPTIONAL_KINDS", "STROKE_ZEROS"]

#: Signal kinds: (per corner?, SI unit).
SIGNALS = {"pressure": (True, "Pa"), "stroke": (True, "m"), "temperature": (True, "K"), "accel_z": (False, "m/s^2"),
           "roll_rate": (False, "rad/s"), "pitch_rate": (False, "rad/s")}
#: Kinds a log may lack (the identification then says what it could not correct for).
OPTIONAL_KINDS = ("temperature",)
#: Plausible SI range of each kind: a value outside is a sensor fault (counted, or an error).
SIGNAL_RANGES = {"pressure": (1.0e3, 1.0e8), "stroke": (-1.0, 1.0), "temperature": (173.15, 473.15),
                 "accel_z": (-200.0, 200.0), "roll_rate": (-50.0, 50.0), "pitch_rate": (-50.0, 50.0)}
#: Unit names a map may give, and their SI factor ...
UNITS = {"Pa": 1.0, "kPa": 1e3, "MPa": 1e6, "bar": 1e5, "mbar": 1e2, "psi": 6894.757293168,
         "m": 1.0, "cm": 1e-2, "mm": 1e-3, "m/s^2": 1.0, "g": 9.80665, "rad/s": 1.0, "deg/s": 0.017453292519943295,
         "K": 1.0, "C": 1.0, "F": 5.0 / 9.0}
#: ... and offset (SI = raw * factor + offset).
UNIT_OFFSETS = {"C": 273.15, "F": 273.15 - 32.0 * 5.0 / 9.0}
_UNIT_KIND = {"Pa": "pressure", "kPa": "pressure", "MPa": "pressure", "bar": "pressure", "mbar": "pressure",
              "psi": "pressure", "m": "stroke", "cm": "stroke", "mm": "stroke", "m/s^2": "accel_z", "g": "accel_z",
              "rad/s": "rate", "deg/s": "rate", "K": "temperature", "C": "temperature", "F": "temperature"}
_PATH = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\[\d+\])?(\.[A-Za-z_][A-Za-z0-9_]*(\[\d+\])?)*$")
#: A ROS topic name without substitutions: tokens of letters, digits and underscores, not
#: starting with a digit, joined by '/'; a leading '/' makes it absolute.
_TOPIC = re.compile(r"^/?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*$")
#: The shipped maps and DBC files.
MAPS_DIR = Path(__file__).resolve().parent.parent / "maps"
#: The map of the project's strut ECU over CAN (the default of a CAN log).
CAN_DEFAULT_MAP = MAPS_DIR / "can_strut_ecu.yaml"
_KEYS = {"signal", "corner", "topic", "type", "field", "key", "key_field", "unit", "scale", "offset", "can"}
_CAN_KEYS = {"message", "signal", "source_address"}
_MAP_KEYS = {"signals", "stroke_zero", "dbc"}


def signal_id(kind: str, corner: str | None) -> str:
    return f"{kind}_{corner}" if corner else kind


def check_namespace(name: str, namespace: str) -> str:
    """``namespace`` as a ROS namespace ('/', '/truck_01', '/site/truck_01'), or ConfigError
    naming ``name``."""
    if namespace != "/" and not (namespace.startswith("/") and _TOPIC.match(namespace)):
        raise ConfigError(name, namespace, "a ROS namespace such as '/' or '/truck_01'")
    return namespace


def in_namespace(topic: str, namespace: str) -> str:
    """``topic`` resolved in ``namespace``: a relative name goes under it, an absolute one stays."""
    if topic.startswith("/"):
        return topic
    return f"{namespace.rstrip('/')}/{topic}"


@dataclass(frozen=True)
class SignalSpec:
    """Where one signal is: topic, type, field path (+ key), and its conversion to SI."""

    kind: str
    corner: str | None
    topic: str
    type_name: str
    field: str
    key: str | None = None
    key_field: str = "name"
    unit: str | None = None
    scale: float = 1.0
    offset: float = 0.0
    #: a CAN entry: the DBC message and signal (then ``field`` is unused), and the J1939
    #: source address of the ECU to read (None: any)
    can_message: str | None = None
    can_signal: str | None = None
    source_address: int | None = None

    @property
    def id(self) -> str:
        return signal_id(self.kind, self.corner)

    @property
    def column(self) -> str:
        """The column name of the fast decoders (:mod:`hp_ident.sensor_cdr`)."""
        return f"{self.field}[{self.key_field}={self.key}]" if self.key is not None else self.field

    @property
    def factor(self) -> float:
        return UNITS[self.unit] * self.scale if self.unit else self.scale

    @property
    def si_offset(self) -> float:
        """What is added after :attr:`factor`: the unit's offset (Celsius to kelvin) scaled, and the map's offset."""
        return (UNIT_OFFSETS.get(self.unit, 0.0) if self.unit else 0.0) * self.scale + self.offset

    @property
    def is_can(self) -> bool:
        return self.can_message is not None

    @property
    def optional(self) -> bool:
        """A log may lack this signal (:data:`OPTIONAL_KINDS`)."""
        return self.kind in OPTIONAL_KINDS


def _default_specs() -> dict[str, SignalSpec]:
    specs = {}
    for c in CORNER_KEYS:
        specs[signal_id("pressure", c)] = SignalSpec("pressure", c, f"truck/suspension/{c}/pressure",
                                                     "sensor_msgs/msg/FluidPressure", "fluid_pressure")
        specs[signal_id("stroke", c)] = SignalSpec("stroke", c, "truck/suspension/joint_states",
                                                   "sensor_msgs/msg/JointState", "position", key=f"strut_{c}")
        specs[signal_id("temperature", c)] = SignalSpec("temperature", c, f"truck/suspension/{c}/temperature",
                                                        "sensor_msgs/msg/Temperature", "temperature", unit="C")
    specs["accel_z"] = SignalSpec("accel_z", None, "truck/imu", "sensor_msgs/msg/Imu", "linear_acceleration.z")
    specs["roll_rate"] = SignalSpec("roll_rate", None, "truck/imu", "sensor_msgs/msg/Imu", "angular_velocity.x")
    specs["pitch_rate"] = SignalSpec("pitch_rate", None, "truck/imu", "sensor_msgs/msg/Imu", "angular_velocity.y")
    return specs


@dataclass(frozen=True)
class TelemetryMap:
    """Every signal's :class:`SignalSpec`, keyed by signal id (``pressure_fl`` ... ``pitch_rate``),
    and where the strokes read zero (:data:`STROKE_ZEROS`)."""

    specs: dict[str, SignalSpec]
    source: str = "default convention"
    #: DBC files the map's CAN entries refer to (the map's ``dbc`` list, relative to the map file)
    dbc: tuple[str, ...] = ()
    stroke_zero: str = "calibration"

    @staticmethod
    def default() -> TelemetryMap:
        return TelemetryMap(_default_specs())

    @staticmethod
    def load(path: str | Path) -> TelemetryMap:
        data = read_yaml(path)
        where = str(path)
        if not isinstance(data, dict) or not isinstance(data.get("signals"), list):
            raise ConfigError(where, type(data).__name__, "a YAML mapping with a list 'signals' of entries")
        unknown = sorted(set(map(str, data)) - _MAP_KEYS)
        if unknown:
            raise ConfigError(f"{where}: {unknown[0]}", data[unknown[0]], f"one of the keys {', '.join(sorted(_MAP_KEYS))}")
        zero = data.get("stroke_zero", "calibration")
        if zero not in STROKE_ZEROS:
            raise ConfigError(f"{where}: stroke_zero", zero, "one of " + ", ".join(STROKE_ZEROS))
        specs = _default_specs()
        for i, entry in enumerate(data["signals"]):
            spec = _parse_entry(f"{where}: signals[{i}]", entry, specs)
            specs[spec.id] = spec
        dbc = data.get("dbc", [])
        if not isinstance(dbc, list) or not all(isinstance(d, str) and d for d in dbc):
            raise ConfigError(f"{where}: dbc", dbc, "a list of DBC file names (relative to the map file)")
        return TelemetryMap(specs, where, tuple(str(Path(path).parent / d) for d in dbc), zero)

    def with_stroke_zero(self, zero: str) -> TelemetryMap:
        """The map with the strokes' zero ``zero`` (ConfigError naming ``stroke_zero`` for another value)."""
        if zero not in STROKE_ZEROS:
            raise ConfigError("stroke_zero", zero, "one of " + ", ".join(STROKE_ZEROS))
        return replace(self, stroke_zero=zero)

    def in_namespace(self, namespace: str) -> TelemetryMap:
        """The map with its relative topics resolved in ``namespace`` (absolute ones kept)."""
        check_namespace("namespace", namespace)
        return TelemetryMap({k: replace(s, topic=in_namespace(s.topic, namespace)) for k, s in self.specs.items()},
                            self.source, self.dbc, self.stroke_zero)

    def relative_topics(self, required: bool = False) -> list[str]:
        """The map's relative topic names, sorted (``required``: those of signals a log must have)."""
        return sorted({s.topic for s in self.specs.values() if not s.topic.startswith("/") and not (required and s.optional)})

    def topics(self) -> dict[str, str]:
        """topic -> type, of every signal."""
        return {s.topic: s.type_name for s in self.specs.values()}

    @property
    def is_can(self) -> bool:
        """Whether the map reads a CAN bus (any CAN entry)."""
        return any(s.is_can for s in self.specs.values())


def _parse_entry(where: str, entry: Any, defaults: dict[str, SignalSpec]) -> SignalSpec:
    if not isinstance(entry, dict):
        raise ConfigError(where, entry, "a mapping with signal, topic, type, field")
    unknown = sorted(set(entry) - _KEYS)
    if unknown:
        raise ConfigError(f"{where}.{unknown[0]}", entry[unknown[0]], f"one of the keys {', '.join(sorted(_KEYS))}")
    kind = entry.get("signal")
    if kind not in SIGNALS:
        raise ConfigError(f"{where}.signal", kind, f"one of {', '.join(SIGNALS)}")
    per_corner = SIGNALS[kind][0]
    corner = entry.get("corner")
    if per_corner and corner not in CORNER_KEYS:
        raise ConfigError(f"{where}.corner", corner, f"one of {', '.join(CORNER_KEYS)} for a {kind} signal")
    if not per_corner and corner is not None:
        raise ConfigError(f"{where}.corner", corner, f"absent: {kind} is a body signal")
    sid = signal_id(kind, corner)
    base = defaults[sid]
    spec = replace(base, key=None, unit=None, scale=1.0, offset=0.0)
    topic = entry.get("topic", base.topic)
    if not isinstance(topic, str) or not _TOPIC.match(topic):
        raise ConfigError(f"{where}.topic", topic, "a ROS topic name, absolute ('/ins/imu') or relative to the "
                                                    "truck's namespace ('truck/imu')")
    type_name = entry.get("type", base.type_name)
    if not isinstance(type_name, str) or type_name.count("/") != 2:
        raise ConfigError(f"{where}.type", type_name, "a ROS 2 type name pkg/msg/Type")
    field = entry.get("field", base.field)
    if not isinstance(field, str) or not _PATH.match(field):
        raise ConfigError(f"{where}.field", field, "a field path such as 'fluid_pressure', 'linear_acceleration.z' or 'data[2]'")
    key = entry.get("key", base.key if field == base.field and type_name == base.type_name else None)
    if key is not None and not isinstance(key, str):
        raise ConfigError(f"{where}.key", key, "a string (the element's name in key_field)")
    # a message of the convention's own type and field keeps its unit (sensor_msgs/Temperature: Celsius)
    # (a CAN entry's unit is the DBC's unless it gives one)
    own = field == base.field and type_name == base.type_name and "can" not in entry
    unit = entry.get("unit", base.unit if own else None)
    if unit is not None:
        check_unit(f"{where}.unit", kind, unit)
    numbers = {}
    for name, default in (("scale", 1.0), ("offset", 0.0)):
        v = entry.get(name, default)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or v != v or abs(v) == float("inf"):
            raise ConfigError(f"{where}.{name}", v, "a finite number")
        numbers[name] = float(v)
    if numbers["scale"] == 0.0:
        raise ConfigError(f"{where}.scale", 0.0, "a non-zero number")
    key_field = entry.get("key_field", "name")
    if not isinstance(key_field, str) or not _PATH.match(key_field):
        raise ConfigError(f"{where}.key_field", key_field, "a field name")
    if unit is None and "unit" not in entry and "can" not in entry and base.unit is not None:
        unit = base.unit  # the convention's unit of an optional signal (degrees C)
    can = _can_entry(f"{where}.can", entry["can"]) if "can" in entry else (None, None, None)
    if can[0] is not None:
        for name in ("type", "field", "key", "key_field"):
            if name in entry:
                raise ConfigError(f"{where}.{name}", entry[name], "absent in a CAN entry (the DBC says where the signal is)")
    return replace(spec, topic=topic, type_name=type_name, field=field, key=key, key_field=key_field, unit=unit,
                   scale=numbers["scale"], offset=numbers["offset"], can_message=can[0], can_signal=can[1],
                   source_address=can[2])


def check_unit(where: str, kind: str, unit: str) -> None:
    """ConfigError naming ``where`` unless ``unit`` is one of :data:`UNITS` for a signal of ``kind``."""
    if unit not in UNITS:
        raise ConfigError(where, unit, f"one of {', '.join(UNITS)}")
    want = "rate" if kind.endswith("_rate") else kind
    if _UNIT_KIND[unit] != want:
        raise ConfigError(where, unit, f"a unit of {kind} (SI: {SIGNALS[kind][1]})")


def _can_entry(where: str, can: Any) -> tuple[str | None, str | None, int | None]:
    if not isinstance(can, dict):
        raise ConfigError(where, can, "a mapping {message: NAME, signal: NAME, source_address: 0x00-0xFD (optional)}")
    unknown = sorted(set(can) - _CAN_KEYS)
    if unknown:
        raise ConfigError(f"{where}.{unknown[0]}", can[unknown[0]], f"one of the keys {', '.join(sorted(_CAN_KEYS))}")
    for name in ("message", "signal"):
        if not isinstance(can.get(name), str) or not can[name]:
            raise ConfigError(f"{where}.{name}", can.get(name), "the name of a DBC message and of its signal")
    sa = can.get("source_address")
    if sa is not None and (isinstance(sa, bool) or not isinstance(sa, int) or not 0 <= sa <= 0xFD):
        raise ConfigError(f"{where}.source_address", sa, "a J1939 source address, an integer in [0, 0xFD]")
    return can["message"], can["signal"], sa

