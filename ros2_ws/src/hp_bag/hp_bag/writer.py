"""rosbag2-compatible MCAP bag writer (no rclpy): serialized CDR bytes in, a bag directory out.

A bag is a directory ``name/`` holding ``name_0.mcap``, ``name_1.mcap``, ... and a rosbag2
``metadata.yaml`` (format version 9), so that ``ros2 bag info/play``, rosbags, Foxglove and
the ``mcap`` tools open it as a directory or file by file. Every file has

* header profile ``ros2``; one schema per type, ``ros2msg`` encoding, the full definition
  with its dependencies (:func:`hp_bag.schema.ros2msg_schema`);
* channels with message encoding ``cdr`` and the metadata ``offered_qos_profiles`` (the
  rosbag2 YAML string) and ``topic_type_hash`` (``RIHS01_...``);
* messages in zstd-compressed (or uncompressed) chunks of modest size; a chunk is also closed once it has been
  open for ``chunk_interval_s`` of wall time, so a killed writer loses at most that much;
* a data-section CRC and a summary, and MCAP metadata records: the caller's records
  (``metadata``: name -> str mapping, e.g. the twin's run configuration) at the start of
  every file, and ``rosbag2`` / ``serialized_metadata`` (that file's rosbag2 metadata) at
  the end, as the rosbag2 MCAP plugin writes it.

Files are written unbuffered: each completed chunk is in the operating system's hands as
soon as it is closed, so ``hp-recover`` can save every completed chunk of a file whose
writer was killed. Use the writer as a context manager: ``finish()`` runs on every exit
path (it is idempotent), then ``metadata.yaml`` is written (atomically, also after every
split).

Not thread-safe: one thread writes.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from .mcap_file import McapFileWriter
from .qos import QosProfile, parse_offered_qos, qos_to_dicts, qos_to_yaml
from .schema import ros2msg_schema, type_description_hash

__all__ = [
    "BagWriterError",
    "BagWriter",
    "BagSummary",
    "FileSummary",
    "TopicSummary",
    "METADATA_VERSION",
    "DEFAULT_CHUNK_SIZE_BYTES",
    "bag_metadata_dict",
    "dump_yaml",
    "LIBRARY",
]

#: rosbag2 metadata format version written (Jazzy and later).
METADATA_VERSION = 9
#: Uncompressed chunk size: small enough that a killed writer loses little, large enough
#: for zstd to compress well.
DEFAULT_CHUNK_SIZE_BYTES = 256 * 1024
LIBRARY = "hp-twin hp_bag.writer"
#: zstd's lowest (fastest) compression level (ZSTD_minCLevel).
ZSTD_MIN_LEVEL = -131072


class BagWriterError(ValueError):
    """A bad argument to the writer (the message names it) or a write after finish()."""


@dataclass(frozen=True)
class TopicSummary:
    name: str
    type_name: str
    message_count: int
    offered_qos: tuple[QosProfile, ...]
    type_description_hash: str


@dataclass(frozen=True)
class FileSummary:
    path: Path
    message_count: int
    start_ns: int
    end_ns: int


@dataclass(frozen=True)
class BagSummary:
    """What a finished bag holds (as written to ``metadata.yaml``)."""

    path: Path
    files: tuple[FileSummary, ...]
    topics: tuple[TopicSummary, ...]

    @property
    def message_count(self) -> int:
        return sum(f.message_count for f in self.files)


@dataclass
class _Topic:
    name: str
    type_name: str
    qos_text: str
    qos: tuple[QosProfile, ...]
    schema_text: str
    type_hash: str
    count: int = 0


@dataclass
class _OpenFile:
    path: Path
    mcap: McapFileWriter
    schema_ids: dict[str, int] = field(default_factory=dict)
    channel_ids: list[int] = field(default_factory=list)  # by topic id; 0 = not registered
    topic_counts: list[int] = field(default_factory=list)
    message_count: int = 0
    start_ns: int = 0
    end_ns: int = 0


def bag_metadata_dict(
    files: Sequence[FileSummary],
    topics: Sequence[tuple[TopicSummary, int]],
    ros_distro: str,
    custom_data: Mapping[str, str] | None = None,
) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` mapping (version 9) for files and (topic, count)."""
    counted = [f for f in files if f.message_count]
    start = min((f.start_ns for f in counted), default=0)
    end = max((f.end_ns for f in counted), default=0)
    return {
        "version": METADATA_VERSION,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": end - start},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": sum(f.message_count for f in files),
        "topics_with_message_count": [
            {
                "topic_metadata": {
                    "name": t.name,
                    "type": t.type_name,
                    "serialization_format": "cdr",
                    "offered_qos_profiles": qos_to_dicts(t.offered_qos),
                    "type_description_hash": t.type_description_hash,
                },
                "message_count": count,
            }
            for t, count in topics
        ],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [f.path.name for f in files],
        "files": [
            {
                "path": f.path.name,
                "starting_time": {"nanoseconds_since_epoch": f.start_ns if f.message_count else 0},
                "duration": {"nanoseconds": (f.end_ns - f.start_ns) if f.message_count else 0},
                "message_count": f.message_count,
            }
            for f in files
        ],
        "custom_data": dict(custom_data or {}),
        "ros_distro": ros_distro,
    }


def dump_yaml(data: Any) -> str:
    return yaml.safe_dump(data, default_flow_style=False, sort_keys=False, allow_unicode=True)


class BagWriter:
    """Write a rosbag2 MCAP bag directory; see the module docstring for the format.

    ``path``: the bag directory to create (must not exist, or be empty); files are
    ``<name>_<i>.mcap`` with ``name`` its base name. ``max_file_bytes`` /
    ``max_file_duration_s`` (0 = unlimited) start a new file once the current one has grown
    past that size on disk, or once a message's log time is that far past the file's first
    (log times are the recorder's clock: sim time when it runs on one). ``compression``:
    ``"zstd"`` (at ``zstd_level``, :data:`ZSTD_MIN_LEVEL` .. 22) or ``""`` for uncompressed chunks.
    ``metadata``: MCAP metadata records (name -> str -> str mapping) written at the start of
    every file. ``prefixes``: ament prefixes for
    the message definitions (default ``AMENT_PREFIX_PATH``). ``clock``: monotonic wall clock
    for the chunk interval (a test hook).
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        chunk_size_bytes: int = DEFAULT_CHUNK_SIZE_BYTES,
        chunk_interval_s: float = 1.0,
        max_file_bytes: int = 0,
        max_file_duration_s: float = 0.0,
        compression: str = "zstd",
        zstd_level: int = 3,
        metadata: Mapping[str, Mapping[str, str]] | None = None,
        ros_distro: str | None = None,
        prefixes: Sequence[str | os.PathLike[str]] | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if isinstance(chunk_size_bytes, bool) or not isinstance(chunk_size_bytes, int) or not 1024 <= chunk_size_bytes <= 2**30:
            raise BagWriterError(f"chunk_size_bytes = {chunk_size_bytes!r}: expected an integer in [1024, 2**30]")
        if not (isinstance(chunk_interval_s, (int, float)) and 0.0 < chunk_interval_s <= 3600.0):
            raise BagWriterError(f"chunk_interval_s = {chunk_interval_s!r}: expected a number in (0, 3600] s")
        if isinstance(max_file_bytes, bool) or not isinstance(max_file_bytes, int) or max_file_bytes < 0:
            raise BagWriterError(f"max_file_bytes = {max_file_bytes!r}: expected an integer >= 0 (0 = no limit)")
        if not (isinstance(max_file_duration_s, (int, float)) and 0.0 <= max_file_duration_s < 1e9):
            raise BagWriterError(f"max_file_duration_s = {max_file_duration_s!r}: expected a number >= 0 s (0 = no limit)")
        if compression not in ("zstd", ""):
            raise BagWriterError(f"compression = {compression!r}: expected 'zstd' or '' (uncompressed chunks)")
        if isinstance(zstd_level, bool) or not isinstance(zstd_level, int) or not ZSTD_MIN_LEVEL <= zstd_level <= 22:
            raise BagWriterError(f"zstd_level = {zstd_level!r}: expected an integer in [{ZSTD_MIN_LEVEL}, 22]")
        self.path = Path(path)
        if self.path.exists() and (not self.path.is_dir() or any(self.path.iterdir())):
            raise BagWriterError(f"bag path {str(self.path)!r} already exists (choose a new directory)")
        self.path.mkdir(parents=True, exist_ok=True)
        self._name = self.path.resolve().name
        self._chunk_size = chunk_size_bytes
        self._compression = compression
        self._zstd_level = zstd_level
        self._chunk_interval = float(chunk_interval_s)
        self._max_bytes = max_file_bytes
        self._max_duration_ns = int(round(max_file_duration_s * 1e9))
        self._prefixes = list(prefixes) if prefixes is not None else None
        self._clock = clock
        self._distro = ros_distro or os.environ.get("ROS_DISTRO") or "kilted"
        self._topics: list[_Topic] = []
        self._by_name: dict[str, int] = {}
        self._metadata: dict[str, dict[str, str]] = {}
        self._custom_data: dict[str, str] = {}
        self._done: list[FileSummary] = []
        self._done_counts: list[list[int]] = []
        self._file: _OpenFile | None = None
        self._chunk_opened: float | None = None
        self._finished: BagSummary | None = None
        for name, record in (metadata or {}).items():
            self._metadata[name] = self._check_mapping(name, record)
        self._open_file()

    # ------------------------------------------------------------------ public API
    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.finish()

    @property
    def finished(self) -> bool:
        return self._finished is not None

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self._topics)

    @property
    def current_file(self) -> Path | None:
        return self._file.path if self._file else None

    def add_topic(
        self,
        name: str,
        type_name: str,
        offered_qos: Sequence[QosProfile] | str = (),
        *,
        schema_text: str | None = None,
        type_hash: str | None = None,
    ) -> int:
        """Register a topic; returns its id for :meth:`write`.

        ``type_name``: ``pkg/msg/Type``. ``offered_qos``: the publishers' profiles, or the
        rosbag2 YAML string of them. ``schema_text`` / ``type_hash`` default to the
        installed definition (``ros2msg_schema``) and ``RIHS01`` hash. Adding the same
        topic with the same type again returns the existing id.
        """
        self._check_open()
        if not isinstance(name, str) or not name.startswith("/") or any(c.isspace() for c in name):
            raise BagWriterError(f"topic name {name!r}: expected an absolute ROS name such as '/ride_state'")
        if name in self._by_name:
            tid = self._by_name[name]
            if self._topics[tid].type_name != type_name:
                raise BagWriterError(
                    f"topic {name!r} is already recorded with type {self._topics[tid].type_name!r}, not {type_name!r}"
                )
            return tid
        profiles = tuple(parse_offered_qos(offered_qos)) if isinstance(offered_qos, str) else tuple(offered_qos)
        if schema_text is None:
            schema_text = ros2msg_schema(type_name, self._prefixes)
        if type_hash is None:
            type_hash = type_description_hash(type_name, self._prefixes)
        topic = _Topic(name, type_name, qos_to_yaml(profiles), profiles, schema_text, type_hash)
        self._topics.append(topic)
        tid = len(self._topics) - 1
        self._by_name[name] = tid
        assert self._file is not None
        self._file.channel_ids.append(0)
        self._file.topic_counts.append(0)
        self._register(self._file, tid)
        return tid

    def write(self, topic_id: int, data: bytes, log_time_ns: int, publish_time_ns: int | None = None) -> None:
        """Append one serialized (CDR) message. Times are integer ns in the run's clock."""
        f = self._file
        if f is None:
            self._check_open()
        assert f is not None
        if log_time_ns < 0:
            raise BagWriterError(f"log_time_ns = {log_time_ns}: expected >= 0")
        if f.message_count:
            if self._max_duration_ns and log_time_ns - f.start_ns >= self._max_duration_ns:
                f = self._split()
            elif self._max_bytes and f.mcap.size >= self._max_bytes:
                f = self._split()
        topic = self._topics[topic_id]
        closed = f.mcap.add_message(
            f.channel_ids[topic_id], log_time_ns, log_time_ns if publish_time_ns is None else publish_time_ns,
            data, topic.count & 0xFFFFFFFF,
        )
        topic.count += 1
        f.topic_counts[topic_id] += 1
        if f.message_count == 0:
            f.start_ns = f.end_ns = log_time_ns
        elif log_time_ns < f.start_ns:
            f.start_ns = log_time_ns
        elif log_time_ns > f.end_ns:
            f.end_ns = log_time_ns
        f.message_count += 1
        if closed:  # the chunk reached its size
            self._chunk_opened = None
        elif self._chunk_opened is None:
            self._chunk_opened = self._clock()
        elif self._clock() - self._chunk_opened >= self._chunk_interval:
            self.flush()

    def flush(self) -> None:
        """Close the open chunk now (it reaches the file at once)."""
        if self._file is not None:
            self._file.mcap.flush()
        self._chunk_opened = None

    def flush_if_due(self) -> None:
        """Close the open chunk if it has been open for ``chunk_interval_s`` (call from a timer)."""
        if self._chunk_opened is not None and self._clock() - self._chunk_opened >= self._chunk_interval:
            self.flush()

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Store a metadata record (str -> str) in the current file and every later one."""
        self._check_open()
        record = self._check_mapping(name, data)
        self._metadata[name] = record
        assert self._file is not None
        self._file.mcap.add_metadata(name, record)

    def set_custom_data(self, key: str, value: str) -> None:
        """An entry of rosbag2's ``custom_data`` (metadata.yaml and each file's rosbag2
        record): a free str -> str mapping, e.g. a recorder's message accounting."""
        self._check_open()
        if not isinstance(key, str) or not key or not isinstance(value, str):
            raise BagWriterError(f"custom_data {key!r}: expected a non-empty str key and a str value")
        self._custom_data[key] = value

    def finish(self) -> BagSummary:
        """Finish the current file and write ``metadata.yaml``. Idempotent."""
        if self._finished is not None:
            return self._finished
        try:
            self._close_file()
        finally:
            summary = self._summary()
            self._finished = summary
            self._write_bag_metadata()
        return summary

    # ------------------------------------------------------------------ internals
    def _check_open(self) -> None:
        if self._finished is not None:
            raise BagWriterError(f"bag {str(self.path)!r} is finished; no more writes")

    @staticmethod
    def _check_mapping(name: str, data: Mapping[str, str]) -> dict[str, str]:
        if not isinstance(name, str) or not name:
            raise BagWriterError(f"metadata record name {name!r}: expected a non-empty string")
        out = dict(data)
        bad = [k for k, v in out.items() if not isinstance(k, str) or not isinstance(v, str)]
        if bad:
            raise BagWriterError(f"metadata record {name!r}: keys {bad!r} are not str -> str")
        return out

    def _open_file(self) -> None:
        index = len(self._done)
        path = self.path / f"{self._name}_{index}.mcap"
        mcap = McapFileWriter(path, profile="ros2", library=LIBRARY, chunk_size=self._chunk_size,
                              compression=self._compression, zstd_level=self._zstd_level)
        f = _OpenFile(path, mcap)
        self._file = f
        for name, record in self._metadata.items():
            mcap.add_metadata(name, record)
        for tid in range(len(self._topics)):
            f.channel_ids.append(0)
            f.topic_counts.append(0)
            self._register(f, tid)

    def _register(self, f: _OpenFile, tid: int) -> None:
        topic = self._topics[tid]
        schema_id = f.schema_ids.get(topic.type_name)
        if schema_id is None:
            schema_id = len(f.schema_ids) + 1
            f.mcap.register_schema(schema_id, topic.type_name, "ros2msg", topic.schema_text.encode("utf-8"))
            f.schema_ids[topic.type_name] = schema_id
        channel_id = sum(1 for c in f.channel_ids if c) + 1
        metadata = {"offered_qos_profiles": topic.qos_text}
        if topic.type_hash:
            metadata["topic_type_hash"] = topic.type_hash  # as rosbag2's MCAP plugin stores it
        f.mcap.register_channel(channel_id, schema_id, topic.name, "cdr", metadata)
        f.channel_ids[tid] = channel_id

    def _file_summary(self, f: _OpenFile) -> FileSummary:
        return FileSummary(f.path, f.message_count, f.start_ns, f.end_ns)

    def _topic_summaries(self) -> list[TopicSummary]:
        return [TopicSummary(t.name, t.type_name, t.count, t.qos, t.type_hash) for t in self._topics]

    def _close_file(self) -> None:
        f, self._file = self._file, None
        self._chunk_opened = None
        if f is None:
            return
        try:
            topics = self._topic_summaries()
            counts = f.topic_counts + [0] * (len(topics) - len(f.topic_counts))
            own = bag_metadata_dict([self._file_summary(f)], list(zip(topics, counts)), self._distro, self._custom_data)
            f.mcap.add_metadata("rosbag2", {"serialized_metadata": dump_yaml(own)})
            f.mcap.finish()
        finally:
            f.mcap.close()
        self._done.append(self._file_summary(f))
        self._done_counts.append(list(f.topic_counts))

    def _split(self) -> _OpenFile:
        self._close_file()
        self._write_bag_metadata()
        self._open_file()
        assert self._file is not None
        return self._file

    def _summary(self) -> BagSummary:
        return BagSummary(self.path, tuple(self._done), tuple(self._topic_summaries()))

    def _write_bag_metadata(self) -> None:
        topics = self._topic_summaries()
        totals = [0] * len(topics)
        for counts in self._done_counts:
            for i, c in enumerate(counts):
                totals[i] += c
        info = bag_metadata_dict(self._done, list(zip(topics, totals)), self._distro, self._custom_data)
        text = dump_yaml({"rosbag2_bagfile_information": info})
        tmp = self.path / "metadata.yaml.tmp"
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, self.path / "metadata.yaml")
