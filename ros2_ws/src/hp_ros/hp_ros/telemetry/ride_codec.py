"""The one mapping between ``hp_msgs/msg/RideState`` messages and telemetry rows.

A telemetry row is one sample of :class:`hp_sim.signals.RideSignals` in the channel layout
:data:`hp_sim.signals.ALL_CHANNELS` (what ``hp_sim.integrator.simulate(..., full=True)``
produces). The simulator node builds messages from rows with :func:`fill_ride_state` /
:func:`ride_state_message`; the log reader turns decoded messages back into rows with
:func:`ride_state_row`. The functions only use attribute access, so they work on rclpy
message objects and on the objects that the ``mcap_ros2`` decoder returns alike.

Two conventions differ between the row and the message, and are converted here only:

* strut force: the row holds the absolute strut force (static share m_i*g included), the
  message the force minus the static share; so the conversion needs the vehicle's static
  strut loads (``VehicleParams.static_strut_load_n()``). Row -> message -> row returns the
  force to within one rounding of the static load (~1e-11 N); no metric uses it.
* bump-stop contact: 0.0 / 1.0 in the row, bool in the message (exact both ways).

``hp_msgs/msg/RoadExcitation`` samples map to wheel elevations with
:func:`fill_road_excitation` / :func:`road_sample`.

No rclpy import at module level: :func:`ride_state_message` imports the generated class
lazily, everything else is plain Python + numpy.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from hp_sim.signals import ALL_CHANNELS, N_ALL, N_METRIC, group_start

__all__ = [
    "RIDE_STATE_TYPE",
    "ROAD_EXCITATION_TYPE",
    "RIDE_STATE_SCALARS",
    "RIDE_STATE_CORNER_ARRAYS",
    "stamp_ns",
    "set_stamp",
    "ride_state_row",
    "ride_state_rows",
    "rows_from_fields",
    "fill_ride_state",
    "ride_state_message",
    "fill_road_excitation",
    "road_sample",
    "ride_state_cdr",
    "road_excitation_cdr",
]

RIDE_STATE_TYPE = "hp_msgs/msg/RideState"
ROAD_EXCITATION_TYPE = "hp_msgs/msg/RoadExcitation"

#: RideState float64 fields -> ALL_CHANNELS index.
RIDE_STATE_SCALARS: tuple[tuple[str, int], ...] = tuple(
    (msg_field, ALL_CHANNELS.index(channel))
    for msg_field, channel in (
        ("body_accel_cg_m_s2", "accel_cg_m_s2"),
        ("body_accel_front_m_s2", "accel_front_m_s2"),
        ("body_accel_rear_m_s2", "accel_rear_m_s2"),
        ("pitch_rad", "pitch_rad"),
        ("roll_rad", "roll_rad"),
        ("heave_m", "heave_m"),
        ("heave_rate_m_s", "heave_rate_m_s"),
        ("pitch_rate_rad_s", "pitch_rate_rad_s"),
        ("roll_rate_rad_s", "roll_rate_rad_s"),
    )
)
#: RideState [4] fields (FL FR RL RR) -> index of the FL channel of the group.
RIDE_STATE_CORNER_ARRAYS: tuple[tuple[str, int], ...] = (
    ("deflection_m", group_start("deflection")),
    ("wheel_dynamic_load_n", group_start("wheel_load")),
    ("bump_stop_contact", group_start("contact")),
    ("deflection_rate_m_s", group_start("deflection_rate")),
    ("strut_force_n", group_start("strut_force")),
    ("gas_pressure_pa", group_start("gas_pressure")),
)
_CONTACT = group_start("contact")
_FORCE = group_start("strut_force")
_SCALAR_FIELDS = tuple(f for f, _ in RIDE_STATE_SCALARS)
_SCALAR_INDEX = np.array([k for _, k in RIDE_STATE_SCALARS])
_ARRAY_FIELDS = tuple(f for f, _ in RIDE_STATE_CORNER_ARRAYS)
_ARRAY_INDEX = np.array([k + i for _, k in RIDE_STATE_CORNER_ARRAYS for i in range(4)])
if sorted(_SCALAR_INDEX.tolist() + _ARRAY_INDEX.tolist()) != list(range(N_ALL)):
    raise RuntimeError("ride_codec does not map every channel of hp_sim.signals.ALL_CHANNELS exactly once")


def _static_load(static_strut_load_n: Sequence[float]) -> np.ndarray:
    sl = np.asarray(static_strut_load_n, dtype=float)
    if sl.shape != (4,) or not np.isfinite(sl).all():
        raise ValueError(f"static_strut_load_n = {static_strut_load_n!r}: expected 4 finite forces [N], FL FR RL RR")
    return sl


def stamp_ns(header: Any) -> int:
    """Nanoseconds of a ``std_msgs/Header`` (or anything with ``.stamp.sec/.nanosec``)."""
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def set_stamp(header: Any, time_ns: int) -> None:
    """Set ``header.stamp`` to ``time_ns`` (>= 0) nanoseconds."""
    t = int(time_ns)
    if t < 0:
        raise ValueError(f"stamp time_ns = {time_ns}: expected >= 0")
    header.stamp.sec, header.stamp.nanosec = divmod(t, 1_000_000_000)


def ride_state_row(msg: Any, static_strut_load_n: Sequence[float], out: np.ndarray | None = None) -> np.ndarray:
    """One RideState message -> a telemetry row (N_ALL,) in ALL_CHANNELS order."""
    row = np.empty(N_ALL) if out is None else out
    row[_SCALAR_INDEX] = [getattr(msg, f) for f in _SCALAR_FIELDS]
    flat: list[float] = []
    for f in _ARRAY_FIELDS:
        values = getattr(msg, f)
        if len(values) != 4:
            raise ValueError(f"RideState.{f} has {len(values)} values: expected 4 (FL FR RL RR)")
        flat.extend(values)
    row[_ARRAY_INDEX] = flat
    row[_FORCE : _FORCE + 4] += _static_load(static_strut_load_n)
    return row


def ride_state_rows(
    msgs: Iterable[Any], static_strut_load_n: Sequence[float]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Many RideState messages -> (sample_index (n,) uint64, stamp_ns (n,) int64, rows (n, N_ALL)).

    In the order given; the caller sorts and checks for gaps.
    """
    sl = _static_load(static_strut_load_n)
    index: list[int] = []
    stamps: list[int] = []
    scalars: list[list[float]] = []
    arrays: list[list[float]] = []
    for msg in msgs:
        index.append(int(msg.sample_index))
        stamps.append(stamp_ns(msg.header))
        scalars.append([getattr(msg, f) for f in _SCALAR_FIELDS])
        flat: list[float] = []
        for f in _ARRAY_FIELDS:
            values = getattr(msg, f)
            if len(values) != 4:
                raise ValueError(f"RideState.{f} of sample {index[-1]} has {len(values)} values: expected 4")
            flat.extend(values)
        arrays.append(flat)
    n = len(index)
    rows = np.empty((n, N_ALL))
    if n:
        rows[:, _SCALAR_INDEX] = np.asarray(scalars, dtype=float)
        rows[:, _ARRAY_INDEX] = np.asarray(arrays, dtype=float)
        rows[:, _FORCE : _FORCE + 4] += sl
    return np.asarray(index, dtype=np.uint64), np.asarray(stamps, dtype=np.int64), rows


def rows_from_fields(fields: Mapping[str, np.ndarray], static_strut_load_n: Sequence[float]) -> np.ndarray:
    """Telemetry rows (n, N_ALL) from column arrays of RideState fields.

    ``fields[name]``: (n,) for the float64 fields, (n, 4) for the [4] fields (contact as
    bool or 0/1), keyed by RideState field name (what a vectorised CDR decoder yields).
    """
    sl = _static_load(static_strut_load_n)
    n = int(np.asarray(fields[RIDE_STATE_SCALARS[0][0]]).shape[0])
    rows = np.empty((n, N_ALL))
    for f, k in RIDE_STATE_SCALARS:
        rows[:, k] = fields[f]
    for f, k in RIDE_STATE_CORNER_ARRAYS:
        values = np.asarray(fields[f])
        if values.shape != (n, 4):
            raise ValueError(f"RideState.{f} columns have shape {values.shape}: expected ({n}, 4)")
        rows[:, k : k + 4] = values
    rows[:, _FORCE : _FORCE + 4] += sl
    return rows


def fill_ride_state(
    msg: Any,
    row: np.ndarray,
    *,
    sample_index: int,
    stamp_ns: int,
    static_strut_load_n: Sequence[float],
    frame_id: str = "base_link",
) -> Any:
    """Set every field of a RideState ``msg`` from a full telemetry row; returns ``msg``.

    ``row``: (N_ALL,) in ALL_CHANNELS order (one sample of ``simulate(..., full=True)``).
    """
    r = np.asarray(row, dtype=float)
    if r.shape != (N_ALL,):
        detail = " (a metrics-only row; simulate with full=True)" if r.shape == (N_METRIC,) else ""
        raise ValueError(f"telemetry row shape {r.shape}: expected ({N_ALL},){detail}")
    if sample_index < 0:
        raise ValueError(f"sample_index = {sample_index}: expected >= 0")
    sl = _static_load(static_strut_load_n)
    set_stamp(msg.header, stamp_ns)
    msg.header.frame_id = frame_id
    msg.sample_index = int(sample_index)
    for f, k in RIDE_STATE_SCALARS:
        setattr(msg, f, float(r[k]))
    for f, k in RIDE_STATE_CORNER_ARRAYS:
        if k == _CONTACT:
            setattr(msg, f, [bool(v != 0.0) for v in r[k : k + 4]])
        elif k == _FORCE:
            setattr(msg, f, [float(v) for v in r[k : k + 4] - sl])
        else:
            setattr(msg, f, [float(v) for v in r[k : k + 4]])
    return msg


def ride_state_message(
    row: np.ndarray,
    *,
    sample_index: int,
    stamp_ns: int,
    static_strut_load_n: Sequence[float],
    frame_id: str = "base_link",
) -> Any:
    """A new ``hp_msgs.msg.RideState`` (needs the built workspace) filled from ``row``."""
    from hp_msgs.msg import RideState  # lazy: the generated class needs the ROS environment

    return fill_ride_state(
        RideState(), row, sample_index=sample_index, stamp_ns=stamp_ns,
        static_strut_load_n=static_strut_load_n, frame_id=frame_id,
    )


def fill_road_excitation(
    msg: Any,
    elevation_m: Iterable[float],
    elevation_rate_m_s: Iterable[float],
    *,
    sample_index: int,
    stamp_ns: int,
    sample_period_s: float,
    speed_m_s: float,
    frame_id: str = "road",
) -> Any:
    """Set every field of a RoadExcitation ``msg`` (one road sample); returns ``msg``."""
    z = [float(v) for v in elevation_m]
    dz = [float(v) for v in elevation_rate_m_s]
    if len(z) != 4 or len(dz) != 4:
        raise ValueError(f"road sample {sample_index}: expected 4 elevations and 4 rates (FL FR RL RR)")
    if not sample_period_s > 0:
        raise ValueError(f"sample_period_s = {sample_period_s}: expected > 0")
    set_stamp(msg.header, stamp_ns)
    msg.header.frame_id = frame_id
    msg.sample_index = int(sample_index)
    msg.sample_period_s = float(sample_period_s)
    msg.speed_m_s = float(speed_m_s)
    msg.elevation_m = z
    msg.elevation_rate_m_s = dz
    return msg


def road_sample(msg: Any) -> tuple[int, float, np.ndarray]:
    """One RoadExcitation -> (sample_index, sample_period_s, elevation_m (4,))."""
    z = np.asarray(msg.elevation_m, dtype=float)
    if z.shape != (4,):
        raise ValueError(f"RoadExcitation.elevation_m has shape {z.shape}: expected (4,)")
    return int(msg.sample_index), float(msg.sample_period_s), z


# ----------------------------------------------------------------------------- CDR in bulk
#
# A stream's messages as serialized CDR (little endian, the 4-byte encapsulation header
# first), many at a time with numpy: what ``rclpy.serialization.serialize_message`` makes
# of each filled message, byte for byte (tests/unit/test_ride_codec_cdr.py checks it), at a
# fraction of the cost. A publisher takes these bytes as they are (``publish(bytes)``).
# Field order and types are the .msg files'; a field's offset is aligned to its size,
# counted from the end of the encapsulation header.

_CDR_LE = b"\x00\x01\x00\x00"


def _align(offset: int, size: int) -> int:
    return (offset + size - 1) // size * size


def _header_layout(frame_id: str) -> tuple[int, bytes]:
    """(offset after std_msgs/Header, the header's bytes after the stamp) for ``frame_id``."""
    text = frame_id.encode() + b"\x00"
    return 8 + 4 + len(text), len(text).to_bytes(4, "little") + text


def _stream_dtype(frame_id: str, fields: Sequence[tuple[str, str, int]]) -> tuple[np.dtype, bytes]:
    """The packed record of one message whose Header carries ``frame_id``, then ``fields``
    ((name, numpy type, count), each aligned to its item size); and the frame_id's bytes."""
    end, frame = _header_layout(frame_id)
    names: list[str] = ["sec", "nanosec", "frame"]
    formats: list[Any] = ["<i4", "<u4", f"V{len(frame)}"]
    offsets = [0, 4, 8]
    offset = end
    for name, kind, count in fields:
        size = np.dtype(kind).itemsize
        offset = _align(offset, size)
        names.append(name)
        formats.append((kind, (count,)) if count > 1 else kind)
        offsets.append(offset)
        offset += size * count
    return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": offset}), frame


_RIDE_FIELDS = (("sample_index", "<u8", 1), *((f, "<f8", 1) for f in (
    "body_accel_cg_m_s2", "body_accel_front_m_s2", "body_accel_rear_m_s2", "heave_m", "heave_rate_m_s", "pitch_rad",
    "pitch_rate_rad_s", "roll_rad", "roll_rate_rad_s")), *((f, "<f8", 4) for f in (
    "deflection_m", "deflection_rate_m_s", "wheel_dynamic_load_n", "strut_force_n", "gas_pressure_pa")),
    ("bump_stop_contact", "u1", 4))
_ROAD_FIELDS = (("sample_index", "<u8", 1), ("sample_period_s", "<f8", 1), ("speed_m_s", "<f8", 1),
                ("elevation_m", "<f8", 4), ("elevation_rate_m_s", "<f8", 4))


def _serialized(records: np.ndarray) -> list[bytes]:
    raw = records.tobytes()
    size = records.dtype.itemsize
    return [_CDR_LE + raw[i * size:(i + 1) * size] for i in range(records.shape[0])]


def _set_stamps(records: np.ndarray, frame: bytes, stamps_ns: np.ndarray) -> None:
    sec, nsec = np.divmod(np.asarray(stamps_ns, dtype=np.int64), 1_000_000_000)
    records["sec"], records["nanosec"] = sec, nsec
    records["frame"] = np.frombuffer(frame, dtype=records.dtype["frame"])[0]


def ride_state_cdr(rows: np.ndarray, sample_index: np.ndarray, stamps_ns: np.ndarray,
                   static_strut_load_n: Sequence[float], frame_id: str = "base_link") -> list[bytes]:
    """RideState messages of telemetry ``rows`` (n, N_ALL), serialized: the bytes
    :func:`fill_ride_state` + ``serialize_message`` give for each row."""
    r = np.asarray(rows, dtype=float)
    if r.ndim != 2 or r.shape[1] != N_ALL:
        raise ValueError(f"telemetry rows shape {r.shape}: expected (n, {N_ALL})")
    dtype, frame = _stream_dtype(frame_id, _RIDE_FIELDS)
    out = np.zeros(r.shape[0], dtype=dtype)
    _set_stamps(out, frame, stamps_ns)
    out["sample_index"] = sample_index
    for f, k in RIDE_STATE_SCALARS:
        out[f] = r[:, k]
    sl = _static_load(static_strut_load_n)
    for f, k in RIDE_STATE_CORNER_ARRAYS:
        block = r[:, k:k + 4]
        out[f] = block != 0.0 if k == _CONTACT else (block - sl if k == _FORCE else block)
    return _serialized(out)


def road_excitation_cdr(elevation_m: np.ndarray, elevation_rate_m_s: np.ndarray, sample_index: np.ndarray,
                        stamps_ns: np.ndarray, sample_period_s: float, speed_m_s: float,
                        frame_id: str = "road") -> list[bytes]:
    """RoadExcitation messages of road samples (n, 4) and rates (n, 4), serialized as
    :func:`fill_road_excitation` + ``serialize_message`` give them."""
    z = np.asarray(elevation_m, dtype=float)
    if z.ndim != 2 or z.shape[1] != 4:
        raise ValueError(f"road samples shape {z.shape}: expected (n, 4)")
    dtype, frame = _stream_dtype(frame_id, _ROAD_FIELDS)
    out = np.zeros(z.shape[0], dtype=dtype)
    _set_stamps(out, frame, stamps_ns)
    out["sample_index"], out["sample_period_s"], out["speed_m_s"] = sample_index, sample_period_s, speed_m_s
    out["elevation_m"], out["elevation_rate_m_s"] = z, elevation_rate_m_s
    return _serialized(out)
