"""``hp-recover``: save the completed chunks of an MCAP file whose writer died.

A file whose writer never called ``finish()`` has no summary and no footer, so ordinary
readers refuse it. Its data section is still a sequence of records: this tool reads them in
order, keeps every schema, channel and metadata record and every chunk that is complete and
passes its CRC (a damaged chunk whose framing is intact is skipped, the rest kept), stops at
the first record cut short, and writes a new, finished file with the same messages (same
order, times, sequence numbers and bytes).

    hp-recover BAG_DIR            repair a bag directory in place: each unfinished file is
                                  kept as <file>.unfinished and replaced by its recovered
                                  version; metadata.yaml is rewritten for all files
    hp-recover FILE.mcap [-o OUT] write OUT (default FILE.recovered.mcap)

It prints, per file, how many messages and chunks it saved, and exits 0 when the output is
a valid file, 2 when the input is not an MCAP file at all.
"""

from __future__ import annotations

import argparse
import io
import os
import struct
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from mcap.data_stream import ReadDataStream
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, Header, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk

from .mcap_file import MAGIC as MCAP_MAGIC
from .mcap_file import McapFileWriter
from .qos import QosError, parse_offered_qos
from .reader import DAMAGE_ERRORS, BagError, bag_files, check_mcap_file
from .schema import SchemaError, type_description_hash
from .writer import LIBRARY, FileSummary, TopicSummary, bag_metadata_dict, dump_yaml

__all__ = ["RecoveryResult", "recover_file", "recover_bag", "write_bag_metadata", "main"]

_OP = {"header": 0x01, "schema": 0x03, "channel": 0x04, "message": 0x05, "chunk": 0x06, "metadata": 0x0C, "data_end": 0x0F, "footer": 0x02}


@dataclass(frozen=True)
class RecoveryResult:
    """What :func:`recover_file` saved. ``finished``: the source was already a complete file."""

    source: Path
    output: Path
    messages: int
    chunks: int
    damaged_chunks: int
    dropped_bytes: int
    finished: bool

    def describe(self) -> str:
        if self.finished:
            return f"{self.source.name}: finished file, {self.messages} messages (nothing to recover)"
        text = f"{self.source.name}: recovered {self.messages} messages from {self.chunks} complete chunks"
        if self.damaged_chunks:
            text += f", skipped {self.damaged_chunks} damaged chunks"
        if self.dropped_bytes:
            text += f"; dropped {self.dropped_bytes} bytes of an unfinished record at the end"
        return text + f" -> {self.output}"


@dataclass
class _Copy:
    """Records seen so far and the output writer they go to."""

    out: McapFileWriter
    schemas: dict[int, int] = field(default_factory=dict)  # source schema id -> output id
    channels: dict[int, int] = field(default_factory=dict)  # source channel id -> output id
    pending: dict[int, Channel] = field(default_factory=dict)  # channels whose schema is unseen
    schema_records: dict[int, Schema] = field(default_factory=dict)
    channel_records: dict[int, Channel] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)
    messages: int = 0
    start_ns: int = 0
    end_ns: int = 0

    def schema(self, s: Schema) -> None:
        if s.id not in self.schemas:
            self.schema_records[s.id] = s
            self.schemas[s.id] = len(self.schemas) + 1
            self.out.register_schema(self.schemas[s.id], s.name, s.encoding, s.data)
            for cid, ch in list(self.pending.items()):
                if ch.schema_id == s.id:
                    del self.pending[cid]
                    self.channel(ch)

    def channel(self, c: Channel) -> None:
        if c.id in self.channels:
            return
        if c.schema_id and c.schema_id not in self.schemas:
            self.pending[c.id] = c
            return
        self.channel_records[c.id] = c
        self.channels[c.id] = len(self.channels) + 1
        self.out.register_channel(self.channels[c.id], self.schemas.get(c.schema_id, 0), c.topic, c.message_encoding, dict(c.metadata))

    def message(self, m: Message) -> bool:
        cid = self.channels.get(m.channel_id)
        if cid is None:
            return False
        self.out.add_message(cid, m.log_time, m.publish_time, bytes(m.data), m.sequence)
        self.counts[m.channel_id] = self.counts.get(m.channel_id, 0) + 1
        if self.messages == 0:
            self.start_ns = self.end_ns = m.log_time
        else:
            self.start_ns = min(self.start_ns, m.log_time)
            self.end_ns = max(self.end_ns, m.log_time)
        self.messages += 1
        return True


def _read(cls, body: bytes, length: int):
    stream = ReadDataStream(io.BytesIO(body))
    return cls.read(stream, length) if cls is Message else cls.read(stream)


def _topic_summaries(schemas: dict[int, Schema], channels: dict[int, Channel], counts: dict[int, int]) -> list[tuple[TopicSummary, int]]:
    out = []
    for cid, ch in channels.items():
        schema = schemas.get(ch.schema_id)
        type_name = schema.name if schema else ""
        try:
            qos = tuple(parse_offered_qos(ch.metadata.get("offered_qos_profiles", "")))
        except QosError:
            qos = ()
        hash_text = ch.metadata.get("topic_type_hash", "")
        if not hash_text and type_name:
            try:
                hash_text = type_description_hash(type_name)
            except SchemaError:
                hash_text = ""
        out.append((TopicSummary(ch.topic, type_name, counts.get(cid, 0), qos, hash_text), counts.get(cid, 0)))
    return out


def recover_file(source: str | os.PathLike[str], output: str | os.PathLike[str]) -> RecoveryResult:
    """Write ``output`` (must not exist) with every message of every complete chunk of ``source``."""
    src, dst = Path(source), Path(output)
    if dst.exists():
        raise BagError(f"{dst}: output exists; choose another name")
    try:
        check_mcap_file(src)
        finished = True
    except BagError:
        finished = False
    size = src.stat().st_size
    with src.open("rb") as fh:
        if fh.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise BagError(f"{src}: not an MCAP file (bad magic at the start); nothing to recover")
        profile, library = "ros2", f"{LIBRARY} (recovered)"
        head = fh.read(9)
        if len(head) == 9 and head[0] == _OP["header"]:
            length = struct.unpack_from("<Q", head, 1)[0]
            try:
                header = _read(Header, fh.read(length), length)
                profile, library = header.profile or "ros2", f"{LIBRARY} (recovered; was {header.library})"
            except DAMAGE_ERRORS:
                fh.seek(len(MCAP_MAGIC))
        else:
            fh.seek(len(MCAP_MAGIC))
        out = McapFileWriter(dst, profile=profile, library=library)
        try:
            copy = _Copy(out)
            chunks = damaged = 0
            while True:
                good_end = fh.tell()  # everything before this was processed
                head = fh.read(9)
                if len(head) < 9:
                    break
                opcode, length = struct.unpack("<BQ", head)
                if length > size - fh.tell():
                    break  # a record cut short: the writer died while writing it
                body = fh.read(length)
                try:
                    if opcode == _OP["schema"]:
                        copy.schema(_read(Schema, body, length))
                    elif opcode == _OP["channel"]:
                        copy.channel(_read(Channel, body, length))
                    elif opcode == _OP["message"]:
                        copy.message(_read(Message, body, length))
                    elif opcode == _OP["metadata"]:
                        record = _read(Metadata, body, length)
                        if record.name != "rosbag2":  # rewritten below for the recovered file
                            out.add_metadata(record.name, dict(record.metadata))
                    elif opcode == _OP["chunk"]:
                        try:
                            records = breakup_chunk(_read(Chunk, body, length), validate_crc=True)
                        except DAMAGE_ERRORS:
                            damaged += 1
                            continue
                        chunks += 1
                        for r in records:
                            if isinstance(r, Schema):
                                copy.schema(r)
                            elif isinstance(r, Channel):
                                copy.channel(r)
                            elif isinstance(r, Message):
                                copy.message(r)
                    elif opcode in (_OP["data_end"], _OP["footer"]):
                        break  # the summary that follows is rebuilt by the new writer
                except DAMAGE_ERRORS:
                    break  # a record that does not parse: the data ends here
            topics = _topic_summaries(copy.schema_records, copy.channel_records, copy.counts)
            own = bag_metadata_dict(
                [FileSummary(dst, copy.messages, copy.start_ns, copy.end_ns)], topics,
                os.environ.get("ROS_DISTRO") or "kilted",
            )
            out.add_metadata("rosbag2", {"serialized_metadata": dump_yaml(own)})
            out.finish()
        except BaseException:
            out.close()
            dst.unlink(missing_ok=True)
            raise
    dropped = 0 if finished else max(0, size - good_end)
    return RecoveryResult(src, dst, copy.messages, chunks, damaged, dropped, finished)


def write_bag_metadata(bag_dir: str | os.PathLike[str], files: Sequence[Path] | None = None) -> Path:
    """(Re)write ``metadata.yaml`` of a bag directory from its finished files' summaries."""
    directory = Path(bag_dir)
    paths = list(files) if files is not None else bag_files(directory)
    summaries: list[FileSummary] = []
    topics: dict[str, tuple[TopicSummary, int]] = {}
    distro = os.environ.get("ROS_DISTRO") or "kilted"
    for path in paths:
        with path.open("rb") as fh:
            summary = SeekingReader(fh).get_summary()
        if summary is None or summary.statistics is None:
            raise BagError(f"{path}: no summary statistics; cannot describe it in metadata.yaml")
        stats = summary.statistics
        summaries.append(FileSummary(path, stats.message_count, stats.message_start_time, stats.message_end_time))
        for t, count in _topic_summaries(summary.schemas, summary.channels, dict(stats.channel_message_counts)):
            if t.name in topics:
                old, total = topics[t.name]
                topics[t.name] = (old, total + count)
            else:
                topics[t.name] = (t, count)
    info = bag_metadata_dict(summaries, list(topics.values()), distro)
    meta = directory / "metadata.yaml"
    tmp = directory / "metadata.yaml.tmp"
    tmp.write_text(dump_yaml({"rosbag2_bagfile_information": info}), encoding="utf-8")
    os.replace(tmp, meta)
    return meta


def _directory_files(directory: Path) -> list[Path]:
    """Every ``*.mcap`` of a bag directory, in split order (metadata.yaml may be stale)."""
    listed: list[Path] = []
    try:
        listed = bag_files(directory)
    except BagError:
        pass
    extra = sorted(p for p in directory.glob("*.mcap") if p not in listed)
    key = lambda p: (int(p.stem.rsplit("_", 1)[1]) if p.stem.rsplit("_", 1)[-1].isdigit() else 1 << 30, p.name)  # noqa: E731
    return sorted(set(listed) | set(extra), key=key)


def recover_bag(bag_dir: str | os.PathLike[str]) -> list[RecoveryResult]:
    """Repair a bag directory in place (see the module docstring); returns one result per file."""
    directory = Path(bag_dir)
    files = _directory_files(directory)
    if not files:
        raise BagError(f"{directory}: no .mcap files to recover")
    results = []
    for path in files:
        try:
            check_mcap_file(path)
        except BagError:
            kept = path.with_name(path.name + ".unfinished")
            if kept.exists():
                raise BagError(f"{kept} exists already (an earlier recovery?); move it away first") from None
            os.replace(path, kept)
            results.append(recover_file(kept, path))
            continue
        with path.open("rb") as fh:
            summary = SeekingReader(fh).get_summary()
            stats = summary.statistics if summary is not None else None
        results.append(RecoveryResult(path, path, stats.message_count if stats else 0, 0, 0, 0, True))
    write_bag_metadata(directory, files)
    return results


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="hp-recover", description=__doc__.split("\n\n")[0])
    ap.add_argument("path", help="an unfinished .mcap file, or a bag directory")
    ap.add_argument("-o", "--output", help="output file (file input only; default FILE.recovered.mcap)")
    args = ap.parse_args(argv)
    path = Path(args.path)
    try:
        if path.is_dir():
            if args.output:
                raise BagError("--output applies to a single file; a bag directory is repaired in place")
            results = recover_bag(path)
        elif path.is_file():
            output = Path(args.output) if args.output else path.with_name(path.stem + ".recovered.mcap")
            results = [recover_file(path, output)]
        else:
            raise BagError(f"{path}: no such file or directory")
        for r in results:
            print(r.describe())
        # the output must open as a complete file
        for r in results:
            check_mcap_file(r.output)
        total = sum(r.messages for r in results)
        print(f"hp-recover: {total} messages saved in {len(results)} file(s)")
        return 0
    except (BagError, OSError, yaml.YAMLError) as exc:
        print(f"hp-recover: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
