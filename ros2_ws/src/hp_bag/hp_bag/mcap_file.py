"""A lean MCAP file writer (format version 0, https://mcap.dev/spec), for the recorder's hot path.

The ``mcap`` package's writer costs ~13 us per message in Python; a recorder that must keep
up with 20 000+ messages/s cannot spend that. This writer appends a message to the open
chunk with one ``struct`` pack and keeps the message index as a flat list, so a message
costs ~2 us; everything else (reading, validation in the tests) uses the ``mcap`` package
and ``rosbags``, which are independent checks of this file layout.

What it writes: magic, Header; Schema and Channel records in the data section (outside
chunks, before the first message that uses them); zstd (or uncompressed) Chunks, each followed by its Message
Index records; Metadata records; Data End with the CRC of the whole data section; a summary
(schemas, channels, chunk indexes, metadata indexes, statistics, summary offsets); Footer
with the summary CRC; magic. Each chunk (with its indexes) reaches the file in one write.
"""

from __future__ import annotations

import os
import struct
import sys
import zlib
from array import array
from collections.abc import Mapping
from pathlib import Path

import zstandard

__all__ = ["MAGIC", "McapFileWriter"]

MAGIC = b"\x89MCAP0\r\n"
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE = 0x01, 0x02, 0x03, 0x04, 0x05
_OP_CHUNK, _OP_MESSAGE_INDEX, _OP_CHUNK_INDEX = 0x06, 0x07, 0x08
_OP_STATISTICS, _OP_METADATA, _OP_METADATA_INDEX, _OP_SUMMARY_OFFSET, _OP_DATA_END = 0x0B, 0x0C, 0x0D, 0x0E, 0x0F
_RECORD = struct.Struct("<BQ")
_MESSAGE = struct.Struct("<BQHIQQ")  # record head + channel, sequence, log time, publish time
_MESSAGE_FIXED = 2 + 4 + 8 + 8


def _str(text: str) -> bytes:
    raw = text.encode("utf-8")
    return struct.pack("<I", len(raw)) + raw


def _map(data: Mapping[str, str]) -> bytes:
    entries = b"".join(_str(k) + _str(v) for k, v in data.items())
    return struct.pack("<I", len(entries)) + entries


def _record(opcode: int, body: bytes) -> bytes:
    return _RECORD.pack(opcode, len(body)) + body


class McapFileWriter:
    """Write one MCAP file at ``path`` (created, must not exist). Not thread-safe.

    Every write goes straight to the operating system (no user-space buffer), so the file
    on disk always ends at a record boundary of the last completed chunk or record, except
    while a write is in progress.
    """

    def __init__(self, path: str | os.PathLike[str], *, profile: str, library: str,
                 chunk_size: int = 256 * 1024, compression: str = "zstd", zstd_level: int = 3) -> None:
        if compression not in ("zstd", ""):
            raise ValueError(f"compression = {compression!r}: expected 'zstd' or '' (none)")
        self.path = Path(path)
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        self._pos = 0
        self._crc = 0
        self._chunk_size = chunk_size
        self._compression = compression
        self._zstd = zstandard.ZstdCompressor(level=zstd_level)
        self._schemas: dict[int, bytes] = {}
        self._channels: dict[int, bytes] = {}
        self._chunk_indexes: list[bytes] = []
        self._metadata_indexes: list[bytes] = []
        self._channel_counts: dict[int, int] = {}
        self._message_count = 0
        self._start = self._end = 0
        self._metadata_count = 0
        self._chunk = bytearray()
        self._index: dict[int, list[int]] = {}
        self._chunk_start = self._chunk_end = 0
        self._finished = False
        self._write(MAGIC + _record(_OP_HEADER, _str(profile) + _str(library)))

    # ------------------------------------------------------------------ low level
    def _write(self, data: bytes) -> None:
        self._crc = zlib.crc32(data, self._crc)
        view = memoryview(data)
        while view:
            n = os.write(self._fd, view)
            view = view[n:]
        self._pos += len(data)

    @property
    def size(self) -> int:
        """Bytes in the file so far (the open chunk not included)."""
        return self._pos

    @property
    def pending_bytes(self) -> int:
        """Uncompressed bytes of the open chunk."""
        return len(self._chunk)

    @property
    def message_count(self) -> int:
        return self._message_count

    # ------------------------------------------------------------------ records
    def register_schema(self, schema_id: int, name: str, encoding: str, data: bytes) -> None:
        if not 1 <= schema_id <= 0xFFFF or schema_id in self._schemas:
            raise ValueError(f"schema id {schema_id}: expected a new id in 1..65535")
        body = struct.pack("<H", schema_id) + _str(name) + _str(encoding) + struct.pack("<I", len(data)) + data
        self._schemas[schema_id] = body
        self._write(_record(_OP_SCHEMA, body))

    def register_channel(self, channel_id: int, schema_id: int, topic: str, message_encoding: str,
                         metadata: Mapping[str, str]) -> None:
        if not 0 <= channel_id <= 0xFFFF or channel_id in self._channels:
            raise ValueError(f"channel id {channel_id}: expected a new id in 0..65535")
        if schema_id and schema_id not in self._schemas:
            raise ValueError(f"channel {topic!r}: schema id {schema_id} is not registered")
        body = struct.pack("<HH", channel_id, schema_id) + _str(topic) + _str(message_encoding) + _map(metadata)
        self._channels[channel_id] = body
        self._channel_counts[channel_id] = 0
        self._write(_record(_OP_CHANNEL, body))

    def add_message(self, channel_id: int, log_time: int, publish_time: int, data: bytes, sequence: int = 0) -> bool:
        """Append a message to the open chunk; returns True when that closed the chunk."""
        chunk = self._chunk
        offset = len(chunk)
        chunk += _MESSAGE.pack(_OP_MESSAGE, _MESSAGE_FIXED + len(data), channel_id, sequence, log_time, publish_time)
        chunk += data
        index = self._index.get(channel_id)
        if index is None:
            if channel_id not in self._channels:
                del chunk[offset:]
                raise ValueError(f"channel id {channel_id} is not registered")
            index = self._index[channel_id] = []
        index += (log_time, offset)
        if offset == 0:
            self._chunk_start = self._chunk_end = log_time
        elif log_time < self._chunk_start:
            self._chunk_start = log_time
        elif log_time > self._chunk_end:
            self._chunk_end = log_time
        self._channel_counts[channel_id] += 1
        self._message_count += 1
        if len(chunk) >= self._chunk_size:
            self.flush()
            return True
        return False

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        body = _str(name) + _map(data)
        offset = self._pos
        record = _record(_OP_METADATA, body)
        self._write(record)
        self._metadata_count += 1
        self._metadata_indexes.append(struct.pack("<QQ", offset, len(record)) + _str(name))

    def flush(self) -> None:
        """Close the open chunk (if it holds messages): it and its indexes go to the file in one write."""
        if not self._chunk:
            return
        raw = bytes(self._chunk)
        compressed = self._zstd.compress(raw) if self._compression else raw
        body = (struct.pack("<QQQI", self._chunk_start, self._chunk_end, len(raw), zlib.crc32(raw))
                + _str(self._compression) + struct.pack("<Q", len(compressed)) + compressed)
        chunk_record = _record(_OP_CHUNK, body)
        chunk_offset = self._pos
        parts = [chunk_record]
        index_offsets = []
        at = chunk_offset + len(chunk_record)
        for channel_id, pairs in self._index.items():
            packed = array("Q", pairs)
            if sys.byteorder != "little":
                packed.byteswap()
            entries = packed.tobytes()
            record = _record(_OP_MESSAGE_INDEX, struct.pack("<HI", channel_id, len(entries)) + entries)
            index_offsets.append(struct.pack("<HQ", channel_id, at))
            parts.append(record)
            at += len(record)
        index_length = at - chunk_offset - len(chunk_record)
        offsets = b"".join(index_offsets)
        self._chunk_indexes.append(
            struct.pack("<QQQQ", self._chunk_start, self._chunk_end, chunk_offset, len(chunk_record))
            + struct.pack("<I", len(offsets)) + offsets + struct.pack("<Q", index_length)
            + _str(self._compression) + struct.pack("<QQ", len(compressed), len(raw))
        )
        if len(self._chunk_indexes) == 1:
            self._start, self._end = self._chunk_start, self._chunk_end
        else:
            self._start = min(self._start, self._chunk_start)
            self._end = max(self._end, self._chunk_end)
        self._write(b"".join(parts))
        self._chunk = bytearray()
        self._index = {}

    def finish(self) -> None:
        """Close the open chunk, write the data end, the summary and the footer; close the file."""
        if self._finished:
            return
        try:
            self.flush()
            self._write(_record(_OP_DATA_END, struct.pack("<I", self._crc)))
            summary_start = self._pos
            summary_crc = 0
            groups = []
            for opcode, bodies in (
                (_OP_SCHEMA, list(self._schemas.values())),
                (_OP_CHANNEL, list(self._channels.values())),
                (_OP_CHUNK_INDEX, self._chunk_indexes),
                (_OP_METADATA_INDEX, self._metadata_indexes),
            ):
                if bodies:
                    block = b"".join(_record(opcode, b) for b in bodies)
                    groups.append((opcode, self._pos, len(block)))
                    summary_crc = zlib.crc32(block, summary_crc)
                    self._write(block)
            counts = b"".join(struct.pack("<HQ", cid, n) for cid, n in sorted(self._channel_counts.items()))
            stats = _record(_OP_STATISTICS, struct.pack(
                "<QHIIIIQQ", self._message_count, len(self._schemas), len(self._channels), 0,
                self._metadata_count, len(self._chunk_indexes), self._start, self._end,
            ) + struct.pack("<I", len(counts)) + counts)
            groups.append((_OP_STATISTICS, self._pos, len(stats)))
            summary_crc = zlib.crc32(stats, summary_crc)
            self._write(stats)
            summary_offset_start = self._pos
            offsets = b"".join(_record(_OP_SUMMARY_OFFSET, struct.pack("<BQQ", op, start, length)) for op, start, length in groups)
            footer_head = _RECORD.pack(_OP_FOOTER, 20) + struct.pack("<QQ", summary_start, summary_offset_start)
            summary_crc = zlib.crc32(offsets + footer_head, summary_crc)
            self._write(offsets + footer_head + struct.pack("<I", summary_crc) + MAGIC)
            self._finished = True
        finally:
            self.close()

    def close(self) -> None:
        """Close the file descriptor (without finishing: the file is then unfinished)."""
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1
