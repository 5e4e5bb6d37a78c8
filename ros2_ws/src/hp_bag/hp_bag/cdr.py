"""Reading CDR-serialized ROS 2 messages without deserialising them with rclpy.

* :func:`header_stamp_ns` reads ``header.stamp`` of a message whose first field is a
  ``std_msgs/Header`` straight from its bytes (the recorder and the optimiser's episode
  recorder use it on raw subscriptions);
* :func:`fixed_layout` / :func:`decode_fixed` decode many messages of a "Header, then
  fixed-size primitives and fixed arrays" type into numpy columns at once (the fast path of
  the ride-log readers; anything else goes through the generic ``mcap_ros2`` decoder).

Little-endian CDR (what every ROS 2 middleware here writes) is decoded; anything else
returns None so the caller can fall back.
"""

from __future__ import annotations

import re
import struct
from collections.abc import Sequence

import numpy as np

from .schema import DELIMITER

__all__ = ["HEADER_TYPES", "header_stamp_ns", "fixed_layout", "decode_fixed"]

#: How a std_msgs/Header field may be spelled in a .msg file.
HEADER_TYPES = frozenset({"std_msgs/Header", "std_msgs/msg/Header"})


def header_stamp_ns(data: bytes) -> int | None:
    """``header.stamp`` of a CDR message whose first field is a Header, in ns (None if unreadable)."""
    if len(data) < 12 or data[0] != 0:
        return None
    fmt = "<iI" if data[1] & 1 else ">iI"  # encapsulation 0x0001/0x0003 little-endian, 0x0000/0x0002 big
    sec, nanosec = struct.unpack_from(fmt, data, 4)
    if sec < 0 or nanosec >= 1_000_000_000:
        return None
    return sec * 1_000_000_000 + nanosec


_CDR_PRIMITIVES = {
    "float64": "<f8", "float32": "<f4", "int64": "<i8", "uint64": "<u8", "int32": "<i4", "uint32": "<u4",
    "int16": "<i2", "uint16": "<u2", "int8": "i1", "uint8": "u1", "byte": "u1", "char": "u1", "bool": "u1",
}
_FIXED_ARRAY = re.compile(r"^([a-z0-9]+)(?:\[(\d+)\])?$")


def fixed_layout(schema_text: str) -> list[tuple[str, str, int]] | None:
    """(name, numpy format, count) of the fields after a leading Header, when the root message
    is a Header followed by fixed-size primitives and fixed arrays only; else None."""
    root = schema_text.split(f"\n{DELIMITER}\n", 1)[0]
    fields: list[tuple[str, str, int]] = []
    first = True
    for raw in root.splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        if "=" in line:
            continue  # a constant: not serialised
        parts = line.split()  # type, name[, default value]
        if len(parts) < 2:
            return None
        type_token, name = parts[0], parts[1]
        if first:
            if type_token not in HEADER_TYPES:
                return None
            first = False
            continue
        match = _FIXED_ARRAY.match(type_token)
        if match is None or match.group(1) not in _CDR_PRIMITIVES:
            return None
        fields.append((name, _CDR_PRIMITIVES[match.group(1)], int(match.group(2) or 1)))
    return None if first else fields


def decode_fixed(datas: Sequence[bytes], layout: list[tuple[str, str, int]]) -> dict[str, np.ndarray] | None:
    """Vectorised CDR (little-endian) decode of messages with a :func:`fixed_layout`.

    Returns column arrays by field name, plus ``header.stamp_ns``; None when a message is not
    little-endian CDR (the caller then uses the generic decoder)."""
    groups: dict[tuple[int, int], list[int]] = {}
    for i, d in enumerate(datas):
        if len(d) < 16 or d[0] != 0 or d[1] != 1:
            return None
        groups.setdefault((int.from_bytes(d[12:16], "little"), len(d)), []).append(i)
    n = len(datas)
    out: dict[str, np.ndarray] = {"header.stamp_ns": np.empty(n, dtype=np.int64)}
    for name, fmt, count in layout:
        out[name] = np.empty((n, count) if count > 1 else n, dtype=np.dtype(fmt))
    for (frame_len, size), members in groups.items():
        cursor = 8 + 4 + frame_len  # after encapsulation: stamp, string length, string bytes
        names, offsets = ["sec", "nanosec"], [4, 8]
        formats: list[str | tuple[str, tuple[int]]] = ["<i4", "<u4"]
        for name, fmt, count in layout:
            width = np.dtype(fmt).itemsize
            cursor = -(-cursor // width) * width
            names.append(name)
            formats.append((fmt, (count,)) if count > 1 else fmt)
            offsets.append(4 + cursor)
            cursor += width * count
        if 4 + cursor > size or size - (4 + cursor) > 8:
            return None  # not the layout we computed: leave it to the generic decoder
        dtype = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": size})
        block = np.frombuffer(b"".join(datas[i] for i in members), dtype=dtype)
        idx = np.asarray(members)
        out["header.stamp_ns"][idx] = block["sec"].astype(np.int64) * 1_000_000_000 + block["nanosec"]
        for name, _fmt, _count in layout:
            out[name][idx] = block[name]
    return out
