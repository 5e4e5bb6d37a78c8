"""``hp-bag`` (``hp-twin bag``): ``ros2 bag`` for this workspace's rosbag2 MCAP bags.

    hp-twin bag record [OPTIONS] [TOPIC ...]   hp-record (hp_bag.recorder): ros2 bag record's options
    hp-twin bag play BAG [OPTIONS]             hp-play (hp_bag.player): ros2 bag play's options
    hp-twin bag info BAG [-t] [-v] [--sort name|type|count]   the layout of ros2 bag info
    hp-twin bag reindex BAG [-s mcap]          rebuild metadata.yaml; an unfinished file's complete
                                               chunks saved (hp-recover)

An option of ros2 bag that is not run here is refused with its name (exit 2); ``--help`` of each
verb lists what is.
"""

from __future__ import annotations

import datetime
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

__all__ = ["main", "info_text", "BagInfo", "read_info", "VERBS"]

VERBS = ("record", "play", "info", "reindex")
#: ros2 bag's verbs that are not run here.
OTHER_VERBS = ("convert", "list")
#: ros2 bag info's indentation of continuation lines (the longest field name plus one space).
INDENT = 19


@dataclass(frozen=True)
class BagInfo:
    """What ``bag info`` prints: rosbag2's ``BagMetadata`` fields."""

    files: tuple[str, ...]
    bag_size: int
    storage_identifier: str
    ros_distro: str
    start_ns: int
    duration_ns: int
    message_count: int
    topics: tuple[tuple[str, str, int, str], ...]  # name, type, count, serialization format
    sizes: dict[str, int] | None = None  # per topic [bytes], with -v


def read_info(path: Path, verbose: bool = False) -> BagInfo:
    """A bag directory's metadata.yaml (or a single file's summary) as BagInfo; BagError when
    there is none to read."""
    from .reader import BagError, BagReader, bag_files

    files = bag_files(path)
    sizes: dict[str, int] | None = None
    if verbose:
        with BagReader(path, validate=False) as reader:
            sizes = {}
            for msg in reader.messages():
                sizes[msg.topic] = sizes.get(msg.topic, 0) + len(msg.data)
    meta = path / "metadata.yaml"
    if path.is_dir() and meta.is_file():
        try:
            data = yaml.safe_load(meta.read_text(encoding="utf-8"))["rosbag2_bagfile_information"]
            topics = tuple((t["topic_metadata"]["name"], t["topic_metadata"]["type"], int(t["message_count"]),
                            t["topic_metadata"].get("serialization_format", "cdr"))
                           for t in data.get("topics_with_message_count") or [])
            return BagInfo(tuple(str(p) for p in data["relative_file_paths"]), sum(f.stat().st_size for f in files),
                           str(data.get("storage_identifier", "mcap")), str(data.get("ros_distro") or "unknown"),
                           int(data["starting_time"]["nanoseconds_since_epoch"]), int(data["duration"]["nanoseconds"]),
                           int(data["message_count"]), topics, sizes)
        except (yaml.YAMLError, TypeError, KeyError, ValueError) as exc:
            raise BagError(f"{meta}: not a rosbag2 metadata file ({type(exc).__name__}: {exc})") from None
    with BagReader(path, validate=False) as reader:
        topics = tuple((t.name, t.type_name, t.message_count, "cdr") for t in reader.topics.values())
        distro = "unknown"
        record = reader.metadata.get("rosbag2", {}).get("serialized_metadata")
        if record:
            try:
                distro = str(yaml.safe_load(record)["rosbag2_bagfile_information"].get("ros_distro") or "unknown")
            except (yaml.YAMLError, TypeError, KeyError):
                pass
        start, end = reader.start_ns, reader.end_ns
        return BagInfo(tuple(f.name for f in files), sum(f.stat().st_size for f in files), "mcap", distro, start,
                       end - start, reader.message_count, topics, sizes)


def _size(n: int) -> str:
    """rosbag2's file size text: B, KiB, MiB, GiB, TiB (0 or 1 decimal)."""
    size, units, i = float(n), ("B", "KiB", "MiB", "GiB", "TiB"), 0
    while size >= 1024 and i < 4:
        size /= 1024
        i += 1
    return f"{size:.{0 if i == 0 else 1}f} {units[i]}"


def _seconds(ns: int) -> str:
    return f"{ns // 1_000_000_000}.{ns % 1_000_000_000:09d}"


def _time_point(ns: int) -> str:
    """``Mon DD YYYY HH:MM:SS.nnnnnnnnn (s.nnnnnnnnn)`` in local time, as rosbag2 prints it."""
    t = datetime.datetime.fromtimestamp(ns // 1_000_000_000)
    date = f"{t.strftime('%b')} {t.day:2d} {t.year}"
    return f"{date} {t.strftime('%H:%M:%S')}.{ns % 1_000_000_000:09d} ({_seconds(ns)})"


def info_text(info: BagInfo, sort: str = "name", topic_names_only: bool = False) -> str:
    """``ros2 bag info``'s output for ``info`` (rosbag2_py's format_bag_meta_data)."""
    key = {"name": lambda t: t[0], "type": lambda t: t[1], "count": lambda t: t[2]}[sort]
    topics = sorted(info.topics, key=key)
    if topic_names_only:
        return "\n".join(t[0] for t in topics) + "\n"
    pad = " " * INDENT
    out = ["", "Files:             " + (f"\n{pad}".join(info.files) if info.files else "")]
    out.append(f"Bag size:          {_size(info.bag_size)}")
    out.append(f"Storage id:        {info.storage_identifier}")
    out.append(f"ROS Distro:        {info.ros_distro}")
    out.append(f"Duration:          {_seconds(info.duration_ns)}s")
    out.append(f"Start:             {_time_point(info.start_ns)}")
    out.append(f"End:               {_time_point(info.start_ns + info.duration_ns)}")
    out.append(f"Messages:          {info.message_count}")
    lines = []
    for name, type_name, count, fmt in topics:
        size = f"Size Contribution: {_size(info.sizes.get(name, 0))} | " if info.sizes is not None else ""
        lines.append(f"Topic: {name} | Type: {type_name} | Count: {count} | {size}Serialization Format: {fmt}")
    out.append("Topic information: " + (f"\n{pad}".join(lines) if lines else ""))
    out.append("Service:           0")
    out.append("Service information: ")
    return "\n".join(out) + "\n"


def _info(argv: Sequence[str]) -> int:
    from .cli_support import ArgumentParser
    from .reader import BagError

    ap = ArgumentParser(prog="hp-bag info", description="Print information about a bag (the layout of "
                                 "ros2 bag info).")
    ap.add_argument("bag_path", help="bag directory or .mcap file")
    ap.add_argument("-s", "--storage", default="mcap", choices=("mcap",), help="storage plugin: mcap only")
    ap.add_argument("-t", "--topic-name", action="store_true", help="only the topic names")
    ap.add_argument("-v", "--verbose", action="store_true", help="also each topic's size contribution")
    ap.add_argument("--sort", default="name", choices=("name", "type", "count"), help="sort the topics by")
    args = ap.parse_args(list(argv))
    try:
        info = read_info(Path(args.bag_path), verbose=args.verbose)
    except (BagError, OSError) as exc:
        print(f"hp-bag info: error: {exc}", file=sys.stderr)
        return 2
    sys.stdout.write(info_text(info, args.sort, args.topic_name and not args.verbose))
    return 0


def _reindex(argv: Sequence[str]) -> int:
    from . import recover
    from .cli_support import ArgumentParser

    ap = ArgumentParser(prog="hp-bag reindex", description="Rebuild a bag directory's metadata.yaml "
                                 "from its files; the complete chunks of an unfinished file are saved (hp-recover).")
    ap.add_argument("bag_path", help="bag directory")
    ap.add_argument("-s", "--storage", default="mcap", choices=("mcap",), help="storage plugin: mcap only")
    args = ap.parse_args(list(argv))
    if not Path(args.bag_path).is_dir():
        print(f"hp-bag reindex: error: {args.bag_path}: not a bag directory", file=sys.stderr)
        return 2
    return recover.main([args.bag_path])


def main(argv: Sequence[str] | None = None) -> int:
    args: list[Any] = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help"):
        print(__doc__.split("\n\n")[1] if len(__doc__.split("\n\n")) > 1 else __doc__)
        return 0 if args else 2
    verb, rest = args[0], args[1:]
    if verb == "record":
        from .recorder import main as record

        return record(rest)
    if verb == "play":
        from .player import main as play

        return play(rest)
    if verb == "info":
        return _info(rest)
    if verb == "reindex":
        return _reindex(rest)
    if verb in OTHER_VERBS:
        print(f"hp-bag: error: ros2 bag {verb} is not supported here (supported: {', '.join(VERBS)})",
              file=sys.stderr)
        return 2
    print(f"hp-bag: error: unknown verb {verb!r}; allowed: {', '.join(VERBS)}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
