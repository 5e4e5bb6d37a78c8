"""CDR (little-endian XCDR1) encoding and fast decoding of the four standard sensor types
of the telemetry convention, without rclpy: ``sensor_msgs/msg/FluidPressure``,
``sensor_msgs/msg/Temperature``, ``sensor_msgs/msg/Imu`` and ``sensor_msgs/msg/JointState``.

Decoding gives flat columns keyed by field path (``fluid_pressure``,
``linear_acceleration.z``, ``position`` ...) plus ``header.stamp_ns``; a message that does not
parse raises :class:`CdrError` naming its index, so the caller can name topic and time.
Any other type goes through the generic decoder of :mod:`hp_bag.reader`.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence

import numpy as np

from hp_bag.cdr import decode_fixed

__all__ = ["CdrError", "FAST_TYPES", "encode_fluid_pressure", "encode_temperature", "encode_imu", "encode_joint_state",
           "decode_columns", "IMU_FIELDS"]

_ENCAPSULATION = b"\x00\x01\x00\x00"


class CdrError(ValueError):
    """A message that does not parse as the type its topic declares."""


def _pad(buf: bytearray, align: int) -> None:
    """Pad ``buf`` (encapsulation included) to ``align`` relative to the CDR body start."""
    body = len(buf) - 4
    buf.extend(b"\x00" * (-body % align))


def _header(stamp_ns: int, frame_id: str) -> bytearray:
    buf = bytearray(_ENCAPSULATION)
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    name = frame_id.encode() + b"\x00"
    buf += struct.pack("<iII", sec, nsec, len(name)) + name
    return buf


def encode_fluid_pressure(stamp_ns: int, frame_id: str, pressure_pa: float, variance: float = 0.0) -> bytes:
    buf = _header(stamp_ns, frame_id)
    _pad(buf, 8)
    buf += struct.pack("<dd", pressure_pa, variance)
    return bytes(buf)


def encode_temperature(stamp_ns: int, frame_id: str, temperature_c: float, variance: float = 0.0) -> bytes:
    """A sensor_msgs/Temperature (degrees Celsius, as the message defines)."""
    buf = _header(stamp_ns, frame_id)
    _pad(buf, 8)
    buf += struct.pack("<dd", temperature_c, variance)
    return bytes(buf)


#: Imu fields after the header, in wire order (all float64): field path -> count.
IMU_FIELDS = (("orientation", 4), ("orientation_covariance", 9), ("angular_velocity", 3),
              ("angular_velocity_covariance", 9), ("linear_acceleration", 3), ("linear_acceleration_covariance", 9))
_VECTOR_PARTS = {"orientation": "xyzw", "angular_velocity": "xyz", "linear_acceleration": "xyz"}


def encode_imu(stamp_ns: int, frame_id: str, angular_velocity: Sequence[float], linear_acceleration: Sequence[float],
               orientation: Sequence[float] | None = None, variances: tuple[float, float] = (0.0, 0.0)) -> bytes:
    """An Imu; ``orientation`` None = absent (orientation_covariance[0] = -1, REP-145)."""
    buf = _header(stamp_ns, frame_id)
    _pad(buf, 8)
    ocov = [0.0] * 9
    if orientation is None:
        orientation = (0.0, 0.0, 0.0, 1.0)
        ocov[0] = -1.0
    wv, av = variances
    wcov = [wv, 0, 0, 0, wv, 0, 0, 0, wv]
    acov = [av, 0, 0, 0, av, 0, 0, 0, av]
    buf += struct.pack("<37d", *orientation, *ocov, *angular_velocity, *wcov, *linear_acceleration, *acov)
    return bytes(buf)


def encode_joint_state(stamp_ns: int, frame_id: str, names: Sequence[str], position: Sequence[float],
                       velocity: Sequence[float] = (), effort: Sequence[float] = ()) -> bytes:
    buf = _header(stamp_ns, frame_id)
    _pad(buf, 4)
    buf += struct.pack("<I", len(names))
    for n in names:
        b = n.encode() + b"\x00"
        _pad(buf, 4)
        buf += struct.pack("<I", len(b)) + b
    for arr in (position, velocity, effort):
        _pad(buf, 4)
        buf += struct.pack("<I", len(arr))
        if len(arr):
            _pad(buf, 8)
            buf += struct.pack(f"<{len(arr)}d", *arr)
    return bytes(buf)


def _imu_columns(datas: Sequence[bytes]) -> dict[str, np.ndarray]:
    layout = [(name, "<f8", count) for name, count in IMU_FIELDS]
    cols = decode_fixed(datas, layout)
    if cols is None:
        raise CdrError("Imu messages that are not little-endian CDR of the standard layout")
    out = {"header.stamp_ns": cols["header.stamp_ns"]}
    for name, count in IMU_FIELDS:
        block = cols[name]
        parts = _VECTOR_PARTS.get(name)
        if parts:
            for j, p in enumerate(parts):
                out[f"{name}.{p}"] = block[:, j]
        for j in range(count):
            out[f"{name}[{j}]"] = block[:, j]
    return out


def _fluid_columns(datas: Sequence[bytes]) -> dict[str, np.ndarray]:
    cols = decode_fixed(datas, [("fluid_pressure", "<f8", 1), ("variance", "<f8", 1)])
    if cols is None:
        raise CdrError("FluidPressure messages that are not little-endian CDR of the standard layout")
    return cols


def _temperature_columns(datas: Sequence[bytes]) -> dict[str, np.ndarray]:
    cols = decode_fixed(datas, [("temperature", "<f8", 1), ("variance", "<f8", 1)])
    if cols is None:
        raise CdrError("Temperature messages that are not little-endian CDR of the standard layout")
    return cols


def _joint_state(data: bytes, offsets: dict[str, int] | None = None) -> tuple[int, list[str], dict[str, list[float]]]:
    if len(data) < 16 or data[:2] != b"\x00\x01":
        raise ValueError("not little-endian CDR")
    body = memoryview(data)[4:]
    sec, nsec, flen = struct.unpack_from("<iII", body, 0)
    pos = 12 + flen

    def align(p: int, a: int) -> int:
        return p + (-p % a)

    pos = align(pos, 4)
    (count,) = struct.unpack_from("<I", body, pos)
    pos += 4
    names = []
    for _ in range(count):
        pos = align(pos, 4)
        (n,) = struct.unpack_from("<I", body, pos)
        pos += 4
        names.append(bytes(body[pos:pos + n - 1]).decode())
        pos += n
    arrays: dict[str, list[float]] = {}
    for field in ("position", "velocity", "effort"):
        pos = align(pos, 4)
        (n,) = struct.unpack_from("<I", body, pos)
        pos += 4
        if n:
            pos = align(pos, 8)
        if offsets is not None:
            offsets[field] = 4 + pos  # in the message, encapsulation included
        arrays[field] = list(struct.unpack_from(f"<{n}d", body, pos))
        pos += 8 * n
    if pos > len(body):
        raise ValueError("message shorter than its arrays")
    return sec * 1_000_000_000 + nsec, names, arrays


def _joint_uniform(datas: Sequence[bytes]) -> dict[str, np.ndarray] | None:
    """The fast path: every message has the first one's frame, joint names and array sizes
    (what one driver publishes), so the arrays sit at the same offsets in each."""
    first = datas[0]
    offsets: dict[str, int] = {}
    try:
        _, names, arrays = _joint_state(first, offsets)
    except (struct.error, ValueError, UnicodeDecodeError):
        return None
    size, n = len(first), len(names)
    if not n or len(arrays["position"]) != n or any(len(d) != size for d in datas):
        return None
    start, stop = offsets["position"], offsets["position"] + 8 * n
    prefix, suffix = first[12:start], first[stop:]  # frame id, names, counts; and whatever follows
    if any(d[12:start] != prefix or d[stop:] != suffix for d in datas):
        return None
    block = np.frombuffer(b"".join(datas), dtype=np.uint8).reshape(len(datas), size)
    sec = block[:, 4:8].copy().view("<i4")[:, 0].astype(np.int64)
    nsec = block[:, 8:12].copy().view("<u4")[:, 0].astype(np.int64)
    pos = block[:, start:stop].copy().view("<f8")
    out = {f"position[name={name}]": pos[:, j].copy() for j, name in enumerate(names)}
    for field in ("velocity", "effort"):
        if len(arrays[field]) == n:  # same layout, arrays of the same length: read them too
            a = offsets[field]
            vals = block[:, a : a + 8 * n].copy().view("<f8")
            out.update({f"{field}[name={name}]": vals[:, j].copy() for j, name in enumerate(names)})
    out["header.stamp_ns"] = sec * 1_000_000_000 + nsec
    return out


def _joint_columns(datas: Sequence[bytes]) -> dict[str, np.ndarray]:
    """Columns ``position[name=strut_fl]`` ... (NaN where a message lacks that joint)."""
    if datas:
        fast = _joint_uniform(datas)
        if fast is not None:
            return fast
    stamps = np.empty(len(datas), dtype=np.int64)
    values: dict[str, np.ndarray] = {}
    for i, d in enumerate(datas):
        try:
            stamps[i], names, arrays = _joint_state(d)
        except (struct.error, ValueError, UnicodeDecodeError) as exc:
            raise CdrError(f"message {i} does not parse as sensor_msgs/msg/JointState ({exc})") from None
        for field, arr in arrays.items():
            for j, name in enumerate(names[: len(arr)]):
                key = f"{field}[name={name}]"
                col = values.get(key)
                if col is None:
                    col = values[key] = np.full(len(datas), np.nan)
                col[i] = arr[j]
    values["header.stamp_ns"] = stamps
    return values


#: Types decoded here (the rest go through the generic decoder).
FAST_TYPES = {
    "sensor_msgs/msg/FluidPressure": _fluid_columns,
    "sensor_msgs/msg/Temperature": _temperature_columns,
    "sensor_msgs/msg/Imu": _imu_columns,
    "sensor_msgs/msg/JointState": _joint_columns,
}


def decode_columns(type_name: str, datas: Sequence[bytes]) -> dict[str, np.ndarray]:
    """Flat columns of many messages of one of :data:`FAST_TYPES` (CdrError when they do not parse)."""
    return FAST_TYPES[type_name](datas)
