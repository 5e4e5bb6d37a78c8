"""CAN logs in and out as :class:`~hp_ident.can_decode.FrameBatch` es, in bounded chunks.

Formats (by suffix): Vector BLF ``.blf``, Vector ASC ``.asc``, ``candump -L`` ``.log``, ASAM MDF4
bus logging ``.mf4`` (python-can's readers and writers; MDF4 through asammdf), and MCAP /
rosbag2 with raw frames (``can_msgs/msg/Frame``, as ros2_socketcan publishes them; stamps from
``header.stamp``).

A BLF's uniform runs of classic CAN message objects (what loggers and python-can write) are
parsed in bulk with numpy, object by object where the run breaks (error frames, other
objects, a container's end); the result is python-can's ``BLFReader``'s (a test holds them
equal). Other objects (CAN FD, markers) are skipped and counted.
"""

from __future__ import annotations

import os
import struct
import zlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from .can_decode import FrameBatch

__all__ = ["CAN_SUFFIXES", "FRAME_TYPE", "FRAME_SCHEMA", "iter_frames", "write_frames", "encode_frame_cdr",
           "decode_frame_cdr", "is_can_log", "blf_span_s"]

#: Suffixes of the CAN log formats.
CAN_SUFFIXES = (".blf", ".asc", ".log", ".mf4")
#: The ROS type of a raw frame, and its definition (ros2msg, with its dependencies).
FRAME_TYPE = "can_msgs/msg/Frame"
FRAME_SCHEMA = """std_msgs/Header header
uint32 id
bool is_rtr
bool is_extended
bool is_error
uint8 dlc
uint8[8] data

================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id

================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""
_CHUNK = 200_000
_OBJ = np.dtype([("sig", "S4"), ("hsize", "<u2"), ("hver", "<u2"), ("osize", "<u4"), ("otype", "<u4"),
                 ("flags", "<u4"), ("client", "<u2"), ("over", "<u2"), ("ts", "<u8"),
                 ("channel", "<u2"), ("mflags", "u1"), ("dlc", "u1"), ("id", "<u4"), ("data", "u1", (8,))])
_CAN_MESSAGE, _CAN_MESSAGE2, _CAN_ERROR_EXT, _LOG_CONTAINER = 1, 86, 73, 10
_CAN_MSG_EXT = 0x80000000


def is_can_log(path: str | os.PathLike[str]) -> bool:
    return Path(path).suffix.lower() in CAN_SUFFIXES


def iter_frames(path: str | os.PathLike[str], chunk: int = _CHUNK, skipped: dict[str, int] | None = None) -> Iterator[FrameBatch]:
    """The frames of a CAN log file, in chunks of about ``chunk`` frames (``skipped``: counts
    of the objects that are not classic CAN frames, by kind)."""
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix == ".blf":
        yield from _blf_frames(p, chunk, skipped if skipped is not None else {})
        return
    import can

    if suffix == ".mf4":
        yield from _mf4_frames(p, chunk, skipped if skipped is not None else {})
        return
    if suffix == ".asc":
        reader: Any = can.ASCReader(str(p), relative_timestamp=False)
    elif suffix == ".log":
        reader = can.CanutilsLogReader(str(p))
    else:
        raise ValueError(f"{p}: not a CAN log ({', '.join(CAN_SUFFIXES)})")
    try:
        pending: list[Any] = []
        for msg in reader:
            if msg.is_fd:
                if skipped is not None:
                    skipped["CAN FD frames"] = skipped.get("CAN FD frames", 0) + 1
                continue
            pending.append(msg)
            if len(pending) >= chunk:
                yield FrameBatch.from_messages(pending)
                pending = []
        if pending:
            yield FrameBatch.from_messages(pending)
    finally:
        reader.stop()


def blf_span_s(path: str | os.PathLike[str]) -> float:
    """The span of a BLF from its header (start and stop times) [s]."""
    import can

    reader = can.BLFReader(str(path))
    try:
        return float(reader.stop_timestamp - reader.start_timestamp) if reader.stop_timestamp else 0.0
    finally:
        reader.stop()


def _blf_frames(path: Path, chunk: int, skipped: dict[str, int]) -> Iterator[FrameBatch]:
    import can
    from can.io.blf import LOG_CONTAINER_STRUCT, OBJ_HEADER_BASE_STRUCT, BLFParseError

    reader = can.BLFReader(str(path))  # the header: start time, and a file check
    start = float(reader.start_timestamp)
    stream = reader.file
    parts: list[FrameBatch] = []
    pending = 0
    tail = b""
    try:
        while True:
            head = stream.read(OBJ_HEADER_BASE_STRUCT.size)
            if len(head) < OBJ_HEADER_BASE_STRUCT.size:
                break
            signature, _, _, obj_size, obj_type = OBJ_HEADER_BASE_STRUCT.unpack(head)
            if signature != b"LOBJ":
                raise BLFParseError(f"{path}: no object signature at byte {stream.tell() - len(head)}")
            body = stream.read(obj_size - OBJ_HEADER_BASE_STRUCT.size)
            stream.read(obj_size % 4)
            if obj_type != _LOG_CONTAINER:
                skipped["BLF objects outside containers"] = skipped.get("BLF objects outside containers", 0) + 1
                continue
            method, _ = LOG_CONTAINER_STRUCT.unpack_from(body)
            payload = body[LOG_CONTAINER_STRUCT.size :]
            data = tail + (zlib.decompress(payload) if method == 2 else payload)
            batch, used = _blf_objects(data, start, skipped)
            tail = data[used:]
            if batch.size:
                parts.append(batch)
                pending += batch.size
            if pending >= chunk:
                yield FrameBatch.concat(parts)
                parts, pending = [], 0
        if parts:
            yield FrameBatch.concat(parts)
    finally:
        reader.stop()


def _blf_objects(data: bytes, start: float, skipped: dict[str, int]) -> tuple[FrameBatch, int]:
    """The classic CAN frames of the whole objects in ``data`` (decompressed container
    contents), and the bytes used (an object cut at the end waits for the next container)."""
    size = _OBJ.itemsize
    buf = np.frombuffer(data, np.uint8)
    pos, end = 0, len(data)
    runs: list[np.ndarray] = []
    singles: list[tuple[int, int, int, int, bytes, bool, bool, int]] = []
    while pos + 16 <= end:
        k = (end - pos) // size
        if k:
            objs = np.frombuffer(buf, _OBJ, count=k, offset=pos)
            good = ((objs["sig"] == b"LOBJ") & (objs["osize"] == size) & (objs["hver"] == 1) & (objs["hsize"] == 32)
                    & ((objs["otype"] == _CAN_MESSAGE) | (objs["otype"] == _CAN_MESSAGE2)))
            run = k if good.all() else int(np.argmin(good))
            if run:
                runs.append(objs[:run])
                pos += run * size
                continue
        at = data.find(b"LOBJ", pos, pos + 8)
        if at < 0:
            break
        pos = at
        _, hsize, hver, osize, otype = struct.unpack_from("<4sHHLL", data, pos)
        if pos + osize > end:
            break
        flags, _, _, ts = struct.unpack_from("<LHHQ" if hver == 1 else "<LBxHQ8x", data, pos + 16)
        factor = 1e-5 if flags == 1 else 1e-9
        body = pos + hsize
        if otype in (_CAN_MESSAGE, _CAN_MESSAGE2):
            _, mflags, dlc, can_id, payload = struct.unpack_from("<HBBL8s", data, body)
            singles.append((ts, 1 if factor == 1e-5 else 0, can_id, dlc, payload, False, bool(mflags & 0x80), 0))
        elif otype == _CAN_ERROR_EXT:
            members = struct.unpack_from("<HHLBBBxLLH2x8s", data, body)
            singles.append((ts, 1 if factor == 1e-5 else 0, members[7], members[5], members[9], True, False, 0))
        else:
            skipped[f"BLF objects of type {otype}"] = skipped.get(f"BLF objects of type {otype}", 0) + 1
        pos += osize  # (padding, if any, is skipped by the search for the next object)
    batches = []
    for r in runs:
        ts = r["ts"].astype(np.float64) * np.where(r["flags"] == 1, 1e-5, 1e-9) + start
        ids = r["id"]
        batches.append(FrameBatch(ts, (ids & 0x1FFFFFFF).astype(np.uint32), (ids & _CAN_MSG_EXT) != 0,
                                  np.minimum(r["dlc"], 8).astype(np.uint8), _masked(r["data"], r["dlc"]),
                                  np.zeros(r.size, bool), (r["mflags"] & 0x80) != 0))
    if singles:
        n = len(singles)
        data8 = np.zeros((n, 8), np.uint8)
        for i, s in enumerate(singles):
            data8[i] = np.frombuffer(s[4], np.uint8)
        dlc = np.array([min(s[3], 8) for s in singles], np.uint8)
        ids = np.array([s[2] for s in singles], np.uint64)
        batches.append(FrameBatch(np.array([s[0] * (1e-5 if s[1] else 1e-9) + start for s in singles]),
                                  (ids & 0x1FFFFFFF).astype(np.uint32), (ids & _CAN_MSG_EXT) != 0, dlc, _masked(data8, dlc),
                                  np.array([s[5] for s in singles]), np.array([s[6] for s in singles])))
    out = FrameBatch.concat(batches)
    return (out.take(np.argsort(out.time_s, kind="stable")) if singles and runs else out), pos


def _mf4_frames(path: Path, chunk: int, skipped: dict[str, int]) -> Iterator[FrameBatch]:
    """ASAM MDF4 bus logging (the CAN_DataFrame channel groups, as python-can's MF4Reader
    reads them), in bulk through asammdf; error frames (CAN_ErrorFrame) as error frames."""
    from asammdf import MDF

    mdf = MDF(str(path))
    try:
        start = mdf.header.start_time.timestamp()
        groups: list[Any] = list(mdf.groups)
        for gi, group in enumerate(groups):
            names = {ch.name for ch in group.channels}
            kind = "CAN_DataFrame" if "CAN_DataFrame" in names else "CAN_ErrorFrame" if "CAN_ErrorFrame" in names else None
            if kind is None:
                continue
            total = group.channel_group.cycles_nr
            for offset in range(0, total, chunk):
                sig = mdf.get(kind, gi, record_offset=offset, record_count=min(chunk, total - offset), raw=False)
                rows = sig.samples
                n = rows.size
                if not n:
                    continue
                size = rows[f"{kind}.DataLength"].astype(np.uint8)
                if kind == "CAN_DataFrame" and "CAN_DataFrame.EDL" in rows.dtype.names:
                    fd = rows["CAN_DataFrame.EDL"].astype(bool)
                    if fd.any():
                        skipped["CAN FD frames"] = skipped.get("CAN FD frames", 0) + int(fd.sum())
                else:
                    fd = np.zeros(n, bool)
                data = np.asarray(rows[f"{kind}.DataBytes"], np.uint8).reshape(n, -1)[:, :8]
                ids = rows[f"{kind}.ID"].astype(np.uint32)
                ide = rows[f"{kind}.IDE"].astype(bool) if f"{kind}.IDE" in rows.dtype.names else ids > 0x7FF
                dlc = np.minimum(size, 8)
                batch = FrameBatch(np.asarray(sig.timestamps, float) + start, ids & np.uint32(0x1FFFFFFF), ide, dlc,
                                   _masked(data, dlc), np.full(n, kind == "CAN_ErrorFrame"), np.zeros(n, bool))
                yield batch.take(np.flatnonzero(~fd)) if fd.any() else batch
    finally:
        mdf.close()


def _write_mf4(frames: FrameBatch, out: Path) -> None:
    """``frames`` as python-can's MF4Writer lays them out (CAN_DataFrame, CAN_ErrorFrame), in bulk."""
    from can.io.mf4 import ERR_DTYPE, STD_DTYPE, MF4Writer

    writer = MF4Writer(str(out))
    try:
        start = writer._start_time
        for group, kind, dtype in ((0, "CAN_DataFrame", STD_DTYPE), (1, "CAN_ErrorFrame", ERR_DTYPE)):
            sel = np.flatnonzero(frames.error if kind == "CAN_ErrorFrame" else ~frames.error)
            if not sel.size:
                continue
            rows = np.zeros(sel.size, dtype=dtype)
            rows[f"{kind}.ID"] = frames.can_id[sel]
            rows[f"{kind}.IDE"] = frames.extended[sel]
            rows[f"{kind}.DLC"] = frames.dlc[sel]
            rows[f"{kind}.DataLength"] = frames.dlc[sel]
            rows[f"{kind}.DataBytes"][:, :8] = frames.data[sel]
            rows[f"{kind}.BusChannel"] = 1
            writer._mdf.extend(group, [(frames.time_s[sel] - start, None), (rows, None)])
    finally:
        writer.stop()


def _masked(data: np.ndarray, dlc: np.ndarray) -> np.ndarray:
    """Data bytes past each frame's DLC zeroed (as python-can's ``data[:dlc]`` leaves them)."""
    out = np.array(data, dtype=np.uint8).reshape(-1, 8)
    short = dlc < 8
    if short.any():
        out[short] *= (np.arange(8)[None, :] < dlc[short, None]).astype(np.uint8)
    return out


def write_frames(frames: FrameBatch, path: str | os.PathLike[str], topic: str = "/from_can_bus") -> Path:
    """``frames`` (in time order) as a CAN log at ``path`` (format by suffix, or ``.mcap``:
    can_msgs/msg/Frame on ``topic``, stamped with the frames' times)."""
    import can

    out = Path(path)
    suffix = out.suffix.lower()
    if suffix == ".mcap":
        return _write_mcap(frames, out, topic)
    if suffix not in CAN_SUFFIXES:
        raise ValueError(f"{out}: a CAN log is one of {', '.join((*CAN_SUFFIXES, '.mcap'))}")
    if suffix == ".mf4":
        _write_mf4(frames, out)
        return out
    writer: Any
    if suffix == ".blf":
        writer = can.BLFWriter(str(out))
    elif suffix == ".asc":
        writer = can.ASCWriter(str(out))
    else:
        writer = can.CanutilsLogWriter(str(out), channel="can0")
    try:
        step = 50_000
        for i in range(0, frames.size, step):
            for msg in frames.take(np.arange(i, min(i + step, frames.size))).messages():
                writer.on_message_received(msg)
    finally:
        writer.stop()
    return out


def encode_frame_cdr(stamp_ns: int, frame_id: str, can_id: int, extended: bool, dlc: int, data: bytes,
                     error: bool = False, remote: bool = False) -> bytes:
    """One can_msgs/msg/Frame in CDR."""
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    name = frame_id.encode() + b"\x00"
    buf = bytearray(b"\x00\x01\x00\x00") + struct.pack("<iII", sec, nsec, len(name)) + name
    buf += b"\x00" * (-(len(buf) - 4) % 4)
    buf += struct.pack("<I???B8s", can_id, remote, extended, error, dlc, bytes(data).ljust(8, b"\x00"))
    return bytes(buf)


def decode_frame_cdr(datas: list[bytes]) -> tuple[np.ndarray, FrameBatch]:
    """can_msgs/msg/Frame messages: (header stamps [ns], the frames with those stamps as
    times); ValueError for a message that does not parse."""
    n = len(datas)
    stamps = np.empty(n, np.int64)
    ids = np.empty(n, np.uint32)
    flags = np.empty((n, 3), bool)
    dlc = np.empty(n, np.uint8)
    data = np.zeros((n, 8), np.uint8)
    for i, d in enumerate(datas):
        if len(d) < 16 or d[:2] != b"\x00\x01":
            raise ValueError(f"message {i} is not little-endian CDR")
        sec, nsec, flen = struct.unpack_from("<iII", d, 4)
        pos = 16 + flen
        pos += -(pos - 4) % 4
        if pos + 16 > len(d):
            raise ValueError(f"message {i} is {len(d)} bytes, too short for a can_msgs/msg/Frame")
        can_id, rtr, ext, err, length = struct.unpack_from("<I???B", d, pos)
        stamps[i] = sec * 1_000_000_000 + nsec
        ids[i] = can_id
        flags[i] = (rtr, ext, err)
        dlc[i] = min(length, 8)
        data[i] = np.frombuffer(d, np.uint8, 8, pos + 8)
    batch = FrameBatch(stamps * 1e-9, ids & np.uint32(0x1FFFFFFF), flags[:, 1], dlc, _masked(data, dlc), flags[:, 2], flags[:, 0])
    return stamps, batch


def _write_mcap(frames: FrameBatch, out: Path, topic: str) -> Path:
    import shutil
    import tempfile

    from hp_bag.writer import BagWriter

    if out.exists():
        raise FileExistsError(f"{out} exists")
    with tempfile.TemporaryDirectory(dir=out.parent) as tmp:
        bag_dir = Path(tmp) / "bag"
        with BagWriter(bag_dir) as writer:
            tid = writer.add_topic(topic, FRAME_TYPE, schema_text=FRAME_SCHEMA, type_hash="")
            stamps = np.round(frames.time_s * 1e9).astype(np.int64)
            for k in range(frames.size):
                data = encode_frame_cdr(int(stamps[k]), "can0", int(frames.can_id[k]), bool(frames.extended[k]),
                                        int(frames.dlc[k]), frames.data[k].tobytes(), bool(frames.error[k]),
                                        bool(frames.remote[k]))
                writer.write(tid, data, int(stamps[k]))
        shutil.move(str(sorted(bag_dir.glob("*.mcap"))[0]), out)
    return out
