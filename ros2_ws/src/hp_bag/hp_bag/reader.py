"""Read rosbag2 MCAP logs without ROS: files checked in full, messages in recorded order.

Pure Python (``mcap`` + its ``mcap_ros2`` decoder); never imports rclpy and knows nothing
of what the messages mean, so any analysis can use it anywhere.

* :class:`BagReader` opens a bag directory (``metadata.yaml`` + ``*.mcap``) or one ``.mcap``
  file, checks every file in full before handing out anything (footer, summary CRC,
  data-section CRC, every chunk's CRC on reading), and iterates messages in recorded order
  (file by file, chunk by chunk: the order the recorder received them), raw or decoded.
* ``reader.metadata`` holds the files' MCAP metadata records (name -> str mapping).

A corrupted, truncated or unfinished file raises :class:`BagError` (a ValueError) whose
message names the file and what is wrong, never a partial result.
"""

from __future__ import annotations

import io
import os
import re
import struct
import zlib
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Chunk, Message
from mcap.stream_reader import CRCValidationError, breakup_chunk
from mcap_ros2.decoder import DecoderFactory

from .mcap_file import MAGIC as MCAP_MAGIC
from .qos import QosError, QosProfile, parse_offered_qos

__all__ = [
    "BagError",
    "TopicInfo",
    "BagMessage",
    "BagReader",
    "DAMAGE_ERRORS",
    "bag_files",
    "check_mcap_file",
]

_FOOTER_LEN = 1 + 8 + 20  # opcode, record length, summary_start, summary_offset_start, crc
_DATA_END_LEN = 1 + 8 + 4
_OP_FOOTER, _OP_DATA_END = 0x02, 0x0F
_SPLIT_INDEX = re.compile(r"_(\d+)\.mcap$")
#: Errors of the mcap stack that mean "this file is damaged" (caught by every reader of logs).
DAMAGE_ERRORS: tuple[type[BaseException], ...] = (
    McapError, CRCValidationError, struct.error, EOFError, KeyError, IndexError, ValueError, UnicodeDecodeError)
try:  # zstandard raises its own error type on corrupt frames
    import zstandard

    DAMAGE_ERRORS = (*DAMAGE_ERRORS, zstandard.ZstdError)
except ImportError:  # pragma: no cover - zstandard is a dependency of the writer
    pass


class BagError(ValueError):
    """A log that cannot be read as asked: missing, damaged, unfinished, or lacking a topic."""


# --------------------------------------------------------------------------- files
def bag_files(path: str | os.PathLike[str]) -> list[Path]:
    """The ``.mcap`` files of a bag directory (``metadata.yaml`` order), or ``[path]`` for a file."""
    p = Path(path)
    if p.is_file():
        return [p]
    if not p.is_dir():
        raise BagError(f"{p}: no such bag directory or .mcap file")
    meta = p / "metadata.yaml"
    if meta.is_file():
        try:
            info = yaml.safe_load(meta.read_text(encoding="utf-8"))["rosbag2_bagfile_information"]
            names = [str(n) for n in info["relative_file_paths"]]
        except (yaml.YAMLError, TypeError, KeyError, UnicodeDecodeError) as exc:
            raise BagError(f"{meta}: not a rosbag2 metadata file ({type(exc).__name__}: {exc})") from None
        files = [p / Path(n).name for n in names]
        missing = [str(f) for f in files if not f.is_file()]
        if missing:
            raise BagError(f"{meta} lists files that do not exist: {', '.join(missing)}")
        if not files:
            raise BagError(f"{meta} lists no storage files")
        return files
    files = sorted(p.glob("*.mcap"), key=lambda f: (int(m.group(1)) if (m := _SPLIT_INDEX.search(f.name)) else -1, f.name))
    if not files:
        raise BagError(f"{p}: a directory with neither metadata.yaml nor .mcap files")
    return files


def check_mcap_file(path: str | os.PathLike[str]) -> None:
    """Check that ``path`` is a complete MCAP file: magic at both ends, a footer, and the
    summary and data-section CRCs (when the writer stored them). Raises BagError."""
    p = Path(path)
    try:
        size = p.stat().st_size
        with p.open("rb") as fh:
            head = fh.read(len(MCAP_MAGIC))
            if head != MCAP_MAGIC:
                raise BagError(f"{p}: not an MCAP file (bad magic at the start)")
            if size < 2 * len(MCAP_MAGIC) + _FOOTER_LEN + _DATA_END_LEN:
                raise BagError(f"{p}: truncated MCAP file ({size} bytes, no footer); try hp-recover")
            fh.seek(size - len(MCAP_MAGIC))
            if fh.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
                raise BagError(
                    f"{p}: unfinished or truncated MCAP file (no closing magic: its writer did not "
                    "finish it); hp-recover saves its completed chunks"
                )
            footer_at = size - len(MCAP_MAGIC) - _FOOTER_LEN
            fh.seek(footer_at)
            footer = fh.read(_FOOTER_LEN)
            opcode, length, summary_start, _summary_offsets, summary_crc = struct.unpack("<BQQQI", footer)
            if opcode != _OP_FOOTER or length != 20 or summary_start > footer_at:
                raise BagError(f"{p}: damaged MCAP footer")
            if summary_crc:
                start = summary_start or footer_at
                fh.seek(start)
                crc = zlib.crc32(fh.read(footer_at + _FOOTER_LEN - 4 - start))
                if crc != summary_crc:
                    raise BagError(f"{p}: damaged MCAP summary (CRC {crc:#010x} != stored {summary_crc:#010x})")
            data_end_at = (summary_start or footer_at) - _DATA_END_LEN
            if data_end_at < len(MCAP_MAGIC):
                raise BagError(f"{p}: damaged MCAP file (no data-end record)")
            fh.seek(data_end_at)
            opcode, length, data_crc = struct.unpack("<BQI", fh.read(_DATA_END_LEN))
            if opcode != _OP_DATA_END or length != 4:
                raise BagError(f"{p}: damaged MCAP file (no data-end record before the summary)")
            if data_crc:
                fh.seek(0)
                crc, left = 0, data_end_at
                while left:
                    block = fh.read(min(left, 1 << 22))
                    if not block:
                        raise BagError(f"{p}: truncated while reading")
                    crc = zlib.crc32(block, crc)
                    left -= len(block)
                if crc != data_crc:
                    raise BagError(f"{p}: damaged MCAP data (CRC {crc:#010x} != stored {data_crc:#010x})")
    except OSError as exc:
        raise BagError(f"{p}: cannot read: {exc}") from None


# --------------------------------------------------------------------------- reader
@dataclass(frozen=True)
class TopicInfo:
    """One recorded topic (counts summed over the bag's files)."""

    name: str
    type_name: str
    message_count: int
    offered_qos: tuple[QosProfile, ...]
    schema_text: str


@dataclass(frozen=True)
class BagMessage:
    """One recorded message: CDR bytes as received, times in ns of the run's clock."""

    topic: str
    type_name: str
    log_time_ns: int
    publish_time_ns: int
    sequence: int
    data: bytes


@dataclass
class _File:
    path: Path
    stream: io.BufferedReader
    reader: SeekingReader
    summary: Any
    decoders: DecoderFactory


_MESSAGE_OPCODE = 0x05


def _chunk_messages(chunk: Chunk) -> list[tuple[int, int, int, int, bytes]]:
    """(channel id, sequence, log time, publish time, data) of every message record of a chunk,
    its CRC checked. A direct parse of the decompressed records (several times faster than
    ``breakup_chunk`` on many small messages); compressions other than zstd and none go
    through ``breakup_chunk``."""
    if chunk.compression not in ("zstd", ""):
        return [(r.channel_id, r.sequence, r.log_time, r.publish_time, bytes(r.data))
                for r in breakup_chunk(chunk, validate_crc=True) if isinstance(r, Message)]
    data = zstandard.decompress(chunk.data, chunk.uncompressed_size) if chunk.compression == "zstd" else bytes(chunk.data)
    if chunk.uncompressed_crc:
        crc = zlib.crc32(data)
        if crc != chunk.uncompressed_crc:
            raise CRCValidationError(expected=chunk.uncompressed_crc, actual=crc, record=chunk)
    out = []
    pos, end = 0, len(data)
    unpack = struct.unpack_from
    while pos < end:
        if pos + 9 > end:
            raise McapError(f"chunk record header cut at byte {pos} of {end}")
        opcode, length = unpack("<BQ", data, pos)
        pos += 9
        if pos + length > end:
            raise McapError(f"chunk record of {length} bytes overruns the chunk at byte {pos} of {end}")
        if opcode == _MESSAGE_OPCODE:
            if length < 22:
                raise McapError(f"message record of {length} bytes (at least 22)")
            channel_id, sequence, log_time, publish_time = unpack("<HIQQ", data, pos)
            out.append((channel_id, sequence, log_time, publish_time, data[pos + 22 : pos + length]))
        pos += length
    return out


class BagReader:
    """Messages and metadata of a bag directory or a single ``.mcap`` file (see module doc)."""

    def __init__(self, path: str | os.PathLike[str], *, validate: bool = True) -> None:
        self.path = Path(path)
        self.files = bag_files(self.path)
        self._files: list[_File] = []
        self._decoded: dict[tuple[int, int], Any] = {}
        try:
            for f in self.files:
                if validate:
                    check_mcap_file(f)
                self._files.append(self._open(f))
            self.topics = self._collect_topics()
            self.metadata = self._collect_metadata()
        except BaseException:
            self.close()
            raise

    def __enter__(self) -> BagReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        for f in self._files:
            f.stream.close()
        self._files = []

    @staticmethod
    def _open(path: Path) -> _File:
        stream = path.open("rb")
        try:
            reader = SeekingReader(stream, validate_crcs=True)
            header = reader.get_header()
            if header.profile != "ros2":
                raise BagError(f"{path}: MCAP profile {header.profile!r}, expected 'ros2'")
            summary = reader.get_summary()
            if summary is None:
                raise BagError(f"{path}: MCAP file without a summary section (not written by a finished writer)")
        except BagError:
            stream.close()
            raise
        except DAMAGE_ERRORS as exc:
            stream.close()
            raise BagError(f"{path}: damaged MCAP file ({type(exc).__name__}: {exc})") from None
        return _File(path, stream, reader, summary, DecoderFactory())

    def _collect_topics(self) -> dict[str, TopicInfo]:
        topics: dict[str, TopicInfo] = {}
        for f in self._files:
            counts = f.summary.statistics.channel_message_counts if f.summary.statistics else {}
            for cid, ch in sorted(f.summary.channels.items()):
                schema = f.summary.schemas.get(ch.schema_id)
                if schema is None or ch.message_encoding != "cdr" or schema.encoding != "ros2msg":
                    raise BagError(
                        f"{f.path}: channel {ch.topic!r} is not a ROS 2 channel "
                        f"(encoding {ch.message_encoding!r}, schema {getattr(schema, 'encoding', None)!r})"
                    )
                try:
                    qos = tuple(parse_offered_qos(ch.metadata.get("offered_qos_profiles", "")))
                except QosError as exc:
                    raise BagError(f"{f.path}: topic {ch.topic!r}: {exc}") from None
                old = topics.get(ch.topic)
                if old is not None and old.type_name != schema.name:
                    raise BagError(f"{f.path}: topic {ch.topic!r} has type {schema.name!r} here but {old.type_name!r} before")
                count = int(counts.get(cid, 0)) + (old.message_count if old else 0)
                topics[ch.topic] = TopicInfo(
                    ch.topic, schema.name, count, old.offered_qos if old else qos,
                    old.schema_text if old else schema.data.decode("utf-8"),
                )
        return topics

    def _collect_metadata(self) -> dict[str, dict[str, str]]:
        out: dict[str, dict[str, str]] = {}
        for f in self._files:
            try:
                for record in f.reader.iter_metadata():
                    out[record.name] = dict(record.metadata)
            except DAMAGE_ERRORS as exc:
                raise BagError(f"{f.path}: damaged metadata record ({type(exc).__name__}: {exc})") from None
        return out

    # ------------------------------------------------------------------ queries
    @property
    def custom_data(self) -> dict[str, str]:
        """rosbag2's ``custom_data`` of the bag (from ``metadata.yaml``, else from the last
        file's ``rosbag2`` metadata record); {} when there is none."""
        meta = self.path / "metadata.yaml"
        text = None
        if self.path.is_dir() and meta.is_file():
            text = meta.read_text(encoding="utf-8")
        elif "rosbag2" in self.metadata:
            text = self.metadata["rosbag2"].get("serialized_metadata")
        if not text:
            return {}
        try:
            info = yaml.safe_load(text)["rosbag2_bagfile_information"]
        except (yaml.YAMLError, TypeError, KeyError) as exc:
            raise BagError(f"{self.path}: unreadable rosbag2 metadata ({type(exc).__name__}: {exc})") from None
        data = info.get("custom_data") or {}
        return {str(k): str(v) for k, v in data.items()}

    @property
    def message_count(self) -> int:
        return sum(t.message_count for t in self.topics.values())

    @property
    def start_ns(self) -> int:
        """Earliest log time of any message (0 for an empty bag)."""
        times = [f.summary.statistics.message_start_time for f in self._files
                 if f.summary.statistics and f.summary.statistics.message_count]
        return min(times, default=0)

    @property
    def end_ns(self) -> int:
        """Latest log time of any message (0 for an empty bag)."""
        times = [f.summary.statistics.message_end_time for f in self._files
                 if f.summary.statistics and f.summary.statistics.message_count]
        return max(times, default=0)

    def topics_of_type(self, type_name: str) -> list[str]:
        return [t.name for t in self.topics.values() if t.type_name == type_name]

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
        """Messages in recorded order (file, chunk, position), optionally of some topics only."""
        wanted = None if topics is None else set(topics)
        if wanted is not None:
            unknown = sorted(wanted - set(self.topics))
            if unknown:
                recorded = ", ".join(sorted(self.topics)) or "none"
                raise BagError(f"{self.path}: no topic {', '.join(map(repr, unknown))} (recorded: {recorded})")
        for f in self._files:
            summary = f.summary
            channels = summary.channels
            types = {cid: summary.schemas[ch.schema_id].name for cid, ch in channels.items()}
            for index in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
                if wanted is not None and index.message_index_offsets and not any(
                    channels[cid].topic in wanted for cid in index.message_index_offsets
                ):
                    continue
                try:
                    f.stream.seek(index.chunk_start_offset + 1 + 8)
                    chunk = Chunk.read(ReadDataStream(f.stream))
                    records = _chunk_messages(chunk)
                except DAMAGE_ERRORS as exc:
                    raise BagError(
                        f"{f.path}: damaged chunk at byte {index.chunk_start_offset} ({type(exc).__name__}: {exc})"
                    ) from None
                for channel_id, sequence, log_time, publish_time, data in records:
                    ch = channels.get(channel_id)
                    if ch is None:
                        raise BagError(f"{f.path}: message on unknown channel {channel_id}")
                    if wanted is not None and ch.topic not in wanted:
                        continue
                    yield BagMessage(ch.topic, types[channel_id], log_time, publish_time, sequence, data)

    def raw_messages(self, topics: Iterable[str]) -> Iterator[tuple[str, bytes]]:
        """(topic, CDR bytes) of the messages of ``topics`` in recorded order: :meth:`messages`
        without the per-message record (for bulk readers of long bags)."""
        wanted = set(topics)
        for f in self._files:
            channels = f.summary.channels
            names = {cid: ch.topic for cid, ch in channels.items()}
            keep = {cid for cid, name in names.items() if name in wanted}
            for index in sorted(f.summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
                if index.message_index_offsets and not keep & set(index.message_index_offsets):
                    continue
                try:
                    f.stream.seek(index.chunk_start_offset + 1 + 8)
                    records = _chunk_messages(Chunk.read(ReadDataStream(f.stream)))
                except DAMAGE_ERRORS as exc:
                    raise BagError(
                        f"{f.path}: damaged chunk at byte {index.chunk_start_offset} ({type(exc).__name__}: {exc})"
                    ) from None
                for channel_id, _, _, _, data in records:
                    if channel_id in keep:
                        yield names[channel_id], data

    def decoded_messages(self, topics: Iterable[str] | None = None) -> Iterator[tuple[BagMessage, Any]]:
        """(message, decoded object) pairs; objects from the ``mcap_ros2`` decoder (attribute access)."""
        decoders: dict[str, Any] = {}
        for msg in self.messages(topics):
            decode = decoders.get(msg.type_name)
            if decode is None:
                decode = decoders[msg.type_name] = self.decoder(msg.topic)
            try:
                yield msg, decode(msg.data)
            except DAMAGE_ERRORS as exc:
                raise BagError(
                    f"{self.path}: message on {msg.topic!r} at log time {msg.log_time_ns} ns does not decode "
                    f"as {msg.type_name} ({type(exc).__name__}: {exc})"
                ) from None

    def decoder(self, topic: str) -> Any:
        """The ``mcap_ros2`` decoding function of ``topic`` (bytes -> object with attribute access)."""
        info = self.topics[topic]
        for f in self._files:
            for ch in f.summary.channels.values():
                if ch.topic == topic:
                    schema = f.summary.schemas[ch.schema_id]
                    try:
                        decode = f.decoders.decoder_for("cdr", schema)
                    except Exception as exc:  # the decoder's schema parser raises assorted types
                        raise BagError(f"{f.path}: cannot parse the schema of {info.type_name}: {exc}") from None
                    if decode is None:
                        raise BagError(f"{f.path}: no ROS 2 decoder for topic {topic!r}")
                    return decode
        raise BagError(f"{self.path}: no channel for topic {topic!r}")  # pragma: no cover

    def single_topic(self, type_name: str, topic: str | None = None) -> str:
        """``topic`` checked to exist with ``type_name``, or the one topic of that type."""
        if topic is not None:
            info = self.topics.get(topic)
            if info is None:
                raise BagError(f"{self.path}: no topic {topic!r} (recorded: {', '.join(sorted(self.topics)) or 'none'})")
            if info.type_name != type_name:
                raise BagError(f"{self.path}: topic {topic!r} has type {info.type_name}, expected {type_name}")
            return topic
        found = self.topics_of_type(type_name)
        if len(found) != 1:
            what = "no topic" if not found else f"{len(found)} topics ({', '.join(found)})"
            raise BagError(f"{self.path}: {what} of type {type_name}; name the topic")
        return found[0]
