"""Read MCAP logs of the twin without ROS: messages, telemetry arrays, road, run configuration.

Pure Python (``mcap`` + its ``mcap_ros2`` decoder + numpy); never imports rclpy, so the
optimiser's re-scoring, the reports and any analysis script can use it anywhere.

* :class:`BagReader` opens a bag directory (``metadata.yaml`` + ``*.mcap``) or one ``.mcap``
  file, checks every file in full before handing out anything (footer, summary CRC,
  data-section CRC, every chunk's CRC on reading), and iterates messages in recorded order
  (file by file, chunk by chunk: the order the recorder received them).
* :func:`read_ride_signals` turns the ride-state topic into
  :class:`hp_sim.signals.RideSignals` (all channels, in ``sample_index`` order) and reports
  missing, repeated and reordered samples; :func:`read_road_profile` turns the road topic
  into a :class:`hp_sim.road.RoadProfile`; :func:`read_run_config` reads the run
  configuration record back.

A corrupted, truncated or unfinished file raises :class:`BagError` (a ValueError) whose
message names the file and what is wrong, never a partial result.
"""

from __future__ import annotations

import io
import os
import re
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterable, Iterator, Sequence

import numpy as np
import yaml
from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Chunk, Message
from mcap.stream_reader import CRCValidationError, breakup_chunk
from mcap.data_stream import ReadDataStream
from mcap_ros2.decoder import DecoderFactory

from ..config import ConfigError, VehicleParams
from ..signals import RideSignals
from .qos import QosError, QosProfile, parse_offered_qos
from .ride_codec import RIDE_STATE_TYPE, ROAD_EXCITATION_TYPE, ride_state_rows, road_sample, rows_from_fields
from .schema import DELIMITER
from .run_config import RUN_CONFIG_RECORD, RunConfigRecord, parse_run_config

if TYPE_CHECKING:  # hp_sim.road pulls in scipy: imported where a road is read
    from ..road import RoadProfile

__all__ = [
    "BagError",
    "MCAP_MAGIC",
    "TopicInfo",
    "BagMessage",
    "BagReader",
    "SampleGap",
    "RideLog",
    "bag_files",
    "check_mcap_file",
    "count_ride_runs",
    "read_ride_signals",
    "read_road_profile",
    "read_run_config",
]

MCAP_MAGIC = b"\x89MCAP0\r\n"
_FOOTER_LEN = 1 + 8 + 20  # opcode, record length, summary_start, summary_offset_start, crc
_DATA_END_LEN = 1 + 8 + 4
_OP_FOOTER, _OP_DATA_END = 0x02, 0x0F
_SPLIT_INDEX = re.compile(r"_(\d+)\.mcap$")
#: Errors of the mcap stack that mean "this file is damaged".
_DAMAGE = (McapError, CRCValidationError, struct.error, EOFError, KeyError, IndexError, ValueError, UnicodeDecodeError)
try:  # zstandard raises its own error type on corrupt frames
    import zstandard

    _DAMAGE = _DAMAGE + (zstandard.ZstdError,)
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

    def __enter__(self) -> "BagReader":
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
        except _DAMAGE as exc:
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
            except _DAMAGE as exc:
                raise BagError(f"{f.path}: damaged metadata record ({type(exc).__name__}: {exc})") from None
        return out

    # ------------------------------------------------------------------ queries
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

    def run_config(self) -> RunConfigRecord:
        """The run configuration record; BagError if the bag has none or it is malformed."""
        record = self.metadata.get(RUN_CONFIG_RECORD)
        if record is None:
            raise BagError(f"{self.path}: no '{RUN_CONFIG_RECORD}' metadata record (the run configuration was not recorded)")
        try:
            return parse_run_config(record)
        except ConfigError as exc:
            raise BagError(f"{self.path}: {exc}") from None

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
        """Messages in recorded order (file, chunk, position), optionally of some topics only."""
        wanted = None if topics is None else set(topics)
        if wanted is not None:
            unknown = sorted(wanted - set(self.topics))
            if unknown:
                raise BagError(f"{self.path}: no topic {', '.join(map(repr, unknown))} (recorded: {', '.join(sorted(self.topics)) or 'none'})")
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
                    records = breakup_chunk(chunk, validate_crc=True)
                except _DAMAGE as exc:
                    raise BagError(
                        f"{f.path}: damaged chunk at byte {index.chunk_start_offset} ({type(exc).__name__}: {exc})"
                    ) from None
                for record in records:
                    if not isinstance(record, Message):
                        continue
                    ch = channels.get(record.channel_id)
                    if ch is None:
                        raise BagError(f"{f.path}: message on unknown channel {record.channel_id}")
                    if wanted is not None and ch.topic not in wanted:
                        continue
                    yield BagMessage(
                        ch.topic, types[record.channel_id], record.log_time, record.publish_time,
                        record.sequence, bytes(record.data),
                    )

    def decoded_messages(self, topics: Iterable[str] | None = None) -> Iterator[tuple[BagMessage, Any]]:
        """(message, decoded object) pairs; objects from the ``mcap_ros2`` decoder (attribute access)."""
        decoders: dict[str, Any] = {}
        for msg in self.messages(topics):
            decode = decoders.get(msg.type_name)
            if decode is None:
                decode = decoders[msg.type_name] = self._decoder(msg.topic)
            try:
                yield msg, decode(msg.data)
            except _DAMAGE as exc:
                raise BagError(
                    f"{self.path}: message on {msg.topic!r} at log time {msg.log_time_ns} ns does not decode "
                    f"as {msg.type_name} ({type(exc).__name__}: {exc})"
                ) from None

    def _decoder(self, topic: str) -> Any:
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


# --------------------------------------------------------------------------- telemetry
_CDR_PRIMITIVES = {
    "float64": "<f8", "float32": "<f4", "int64": "<i8", "uint64": "<u8", "int32": "<i4", "uint32": "<u4",
    "int16": "<i2", "uint16": "<u2", "int8": "i1", "uint8": "u1", "byte": "u1", "char": "u1", "bool": "u1",
}
_FIXED_ARRAY = re.compile(r"^([a-z0-9]+)(?:\[(\d+)\])?$")


def _fixed_layout(schema_text: str) -> list[tuple[str, str, int]] | None:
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
            if type_token not in ("std_msgs/Header", "std_msgs/msg/Header"):
                return None
            first = False
            continue
        match = _FIXED_ARRAY.match(type_token)
        if match is None or match.group(1) not in _CDR_PRIMITIVES:
            return None
        fields.append((name, _CDR_PRIMITIVES[match.group(1)], int(match.group(2) or 1)))
    return None if first else fields


def _decode_fixed(datas: Sequence[bytes], layout: list[tuple[str, str, int]]) -> dict[str, np.ndarray] | None:
    """Vectorised CDR (little-endian) decode of messages with a :func:`_fixed_layout`.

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
        names, formats, offsets = ["sec", "nanosec"], ["<i4", "<u4"], [4, 8]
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


@dataclass(frozen=True)
class SampleGap:
    """Samples ``first .. last`` (inclusive) of a run that are not in the log."""

    first: int
    last: int

    @property
    def count(self) -> int:
        return self.last - self.first + 1


@dataclass(frozen=True)
class RideLog:
    """The ride-state topic of a log as telemetry arrays, in ``sample_index`` order.

    ``signals``: one design, all channels (strut force absolute, as the integrator's);
    ``time_s = sample_index * step_s``. ``gaps``: missing samples (from 0 to the last
    seen); ``duplicates``: sample indices received more than once (first kept);
    ``reordered``: messages that arrived after a later sample.
    """

    topic: str
    signals: RideSignals
    sample_index: np.ndarray
    stamp_ns: np.ndarray
    log_time_ns: np.ndarray
    step_s: float
    gaps: tuple[SampleGap, ...]
    duplicates: tuple[int, ...]
    reordered: int

    @property
    def complete(self) -> bool:
        """No sample missing or repeated from 0 to the last one."""
        return not self.gaps and not self.duplicates

    def describe_problems(self) -> str:
        parts = []
        if self.gaps:
            missing = sum(g.count for g in self.gaps)
            first = self.gaps[0]
            parts.append(f"{missing} samples missing in {len(self.gaps)} gaps (first: {first.first}..{first.last})")
        if self.duplicates:
            parts.append(f"{len(self.duplicates)} samples repeated (first: {self.duplicates[0]})")
        if self.reordered:
            parts.append(f"{self.reordered} samples out of order")
        return "; ".join(parts) or "complete"


def _source(source: BagReader | str | os.PathLike[str]) -> tuple[BagReader, bool]:
    if isinstance(source, BagReader):
        return source, False
    return BagReader(source), True


def read_run_config(source: BagReader | str | os.PathLike[str]) -> RunConfigRecord:
    """The run configuration stored in a log (BagError when absent)."""
    reader, own = _source(source)
    try:
        return reader.run_config()
    finally:
        if own:
            reader.close()


def read_ride_signals(
    source: BagReader | str | os.PathLike[str],
    topic: str | None = None,
    *,
    vehicle: VehicleParams | None = None,
    step_s: float | None = None,
    run: int | None = None,
) -> RideLog:
    """The ride-state topic as :class:`RideLog`.

    ``topic``: default the one ``hp_msgs/msg/RideState`` topic of the log. ``vehicle``
    (static strut loads, to restore the absolute strut force) and ``step_s`` (sample
    period) default to the log's run configuration; BagError if neither is available.
    ``run``: when the topic holds several runs one after the other (each starting again
    at sample 0, e.g. successive episodes), read only run ``run`` (negative counts from the
    end; see :func:`count_ride_runs`); None reads the whole topic as one run.
    """
    reader, own = _source(source)
    try:
        name = reader.single_topic(RIDE_STATE_TYPE, topic)
        if vehicle is None or step_s is None:
            try:
                cfg = reader.run_config().require(*(["vehicle"] if vehicle is None else []), *(["run"] if step_s is None else []))
            except (BagError, ConfigError) as exc:
                raise BagError(f"{exc}; pass vehicle= and step_s= to read the ride state without it") from None
            vehicle = vehicle or cfg.vehicle
            step_s = step_s if step_s is not None else cfg.run.step_s
        if not (isinstance(step_s, (int, float)) and step_s > 0):
            raise BagError(f"step_s = {step_s!r}: expected a sample period > 0 s")
        raw = list(reader.messages([name]))
        if not raw:
            raise BagError(f"{reader.path}: topic {name!r} has no messages")
        if run is not None:
            runs = _split_runs(reader, name, raw)
            if not -len(runs) <= run < len(runs):
                raise BagError(f"{reader.path}: topic {name!r} holds {len(runs)} runs; run = {run} is out of range")
            raw = runs[run]
        log_times = np.array([m.log_time_ns for m in raw], dtype=np.int64)
        layout = _fixed_layout(reader.topics[name].schema_text)
        columns = _decode_fixed([m.data for m in raw], layout) if layout is not None else None
        try:
            if columns is not None:  # fast path: one numpy view per frame_id length
                index = columns["sample_index"].astype(np.uint64)
                stamps = columns["header.stamp_ns"]
                rows = rows_from_fields(columns, vehicle.static_strut_load_n())
            else:
                decode = reader._decoder(name)
                decoded = (decode(m.data) for m in raw)
                index, stamps, rows = ride_state_rows(decoded, vehicle.static_strut_load_n())
        except (ValueError, TypeError, AttributeError, KeyError) as exc:
            raise BagError(f"{reader.path}: topic {name!r}: {exc}") from None
    finally:
        if own:
            reader.close()
    reordered = int(np.count_nonzero(index[1:] < np.maximum.accumulate(index)[:-1])) if index.size > 1 else 0
    order = np.argsort(index, kind="stable")
    index, stamps, rows, log_times = index[order], stamps[order], rows[order], log_times[order]
    repeated = np.flatnonzero(index[1:] == index[:-1]) + 1
    duplicates = tuple(int(i) for i in np.unique(index[repeated]))
    keep = np.ones(index.size, dtype=bool)
    keep[repeated] = False
    index, stamps, rows, log_times = index[keep], stamps[keep], rows[keep], log_times[keep]
    gaps = []
    if index[0] > 0:
        gaps.append(SampleGap(0, int(index[0]) - 1))
    jumps = np.flatnonzero(np.diff(index) > 1)
    gaps.extend(SampleGap(int(index[j]) + 1, int(index[j + 1]) - 1) for j in jumps)
    signals = RideSignals(index.astype(float) * float(step_s), rows[np.newaxis])
    return RideLog(name, signals, index, stamps, log_times, float(step_s), tuple(gaps), duplicates, reordered)


def _split_runs(reader: BagReader, name: str, raw: list) -> list[list]:
    """Messages of a ride-state topic in log order, cut wherever sample_index falls back to 0."""
    layout = _fixed_layout(reader.topics[name].schema_text)
    columns = _decode_fixed([m.data for m in raw], layout) if layout is not None else None
    if columns is not None:
        index = columns["sample_index"].astype(np.int64)
    else:
        decode = reader._decoder(name)
        index = np.array([int(decode(m.data).sample_index) for m in raw], dtype=np.int64)
    starts = [0] + [int(k) for k in np.flatnonzero((index[1:] == 0) & (index[:-1] != 0)) + 1]
    return [raw[a:b] for a, b in zip(starts, starts[1:] + [len(raw)])]


def count_ride_runs(source: BagReader | str | os.PathLike[str], topic: str | None = None) -> int:
    """How many runs (each starting at sample 0) the ride-state topic holds, in log order."""
    reader, own = _source(source)
    try:
        name = reader.single_topic(RIDE_STATE_TYPE, topic)
        raw = list(reader.messages([name]))
        return len(_split_runs(reader, name, raw)) if raw else 0
    finally:
        if own:
            reader.close()


def read_road_profile(source: BagReader | str | os.PathLike[str], topic: str | None = None) -> "RoadProfile":
    """The road topic (``hp_msgs/msg/RoadExcitation``) as a RoadProfile on its sample grid.

    Samples must run 0, 1, 2, ... without a gap or a repeat (in any arrival order) and share
    one sample period; otherwise BagError names the problem.
    """
    reader, own = _source(source)
    try:
        name = reader.single_topic(ROAD_EXCITATION_TYPE, topic)
        samples = []
        for msg, obj in reader.decoded_messages([name]):
            try:
                samples.append(road_sample(obj))
            except (ValueError, TypeError, AttributeError) as exc:
                raise BagError(f"{reader.path}: topic {name!r} at log time {msg.log_time_ns} ns: {exc}") from None
    finally:
        if own:
            reader.close()
    if not samples:
        raise BagError(f"{reader.path}: road topic {name!r} has no messages")
    samples.sort(key=lambda s: s[0])
    index = np.array([s[0] for s in samples])
    periods = {s[1] for s in samples}
    if len(periods) != 1:
        raise BagError(f"{reader.path}: road topic {name!r} changes sample_period_s ({sorted(periods)[:4]} ...)")
    expected = np.arange(index.size)
    if not np.array_equal(index, expected):
        k = int(np.flatnonzero(index != expected)[0])
        raise BagError(
            f"{reader.path}: road topic {name!r} is not a complete sample sequence: "
            f"position {k} holds sample {int(index[k])} (missing or repeated samples)"
        )
    period = periods.pop()
    from ..road import RoadProfile

    return RoadProfile(index * period, np.stack([s[2] for s in samples]))

