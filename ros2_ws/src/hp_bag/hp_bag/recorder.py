"""Recorder node (``hp-record``): chosen topics, received raw, into a rosbag2 MCAP bag.

* Topics: by default every topic whose type is ``hp_msgs/*``, one of the telemetry
  convention's ``sensor_msgs`` types (``Imu``, ``FluidPressure``, ``JointState``,
  ``Temperature``), ``diagnostic_msgs/msg/DiagnosticArray`` or ``rosgraph_msgs/msg/Clock``,
  and ``/clock`` whatever its type; or the topics named; or all (``-a``); ``-e/--regex`` keeps
  only matching names, ``-x/--exclude-regex`` drops matching ones. They
  are discovered at run time (a topic that appears later is picked up within one discovery
  period) and subscribed with ``raw=True``: the CDR bytes go to the file as received, never
  deserialised.
* QoS: the subscription adapts to what the topic's publishers offer (reliable only if all
  are, transient-local only if all are; see :func:`hp_bag.qos.adapt_to_offers`), and the
  offered profiles are stored in the channel metadata; ``--qos-profile-overrides-path`` sets a
  topic's subscription QoS instead.
* Times: log time = receive time (when the recorder takes the message, in the node's clock:
  sim time when ``use_sim_time`` is set; kept non-decreasing, so log-time order is arrival
  order; with sim time, messages that come before the first ``/clock`` are written at its
  first time, where rosbag2 drops them); publish time = when the publisher sent it (the DDS source timestamp, as rosbag2
  stores it; with sim time, where the sender's clock is not known, the receive time).
* Accounting (:mod:`hp_bag.accounting`): the recorder follows every writer's sequence
  numbers (a gap is a lost sample) and the publishers' count reports on ``/diagnostics``
  (statuses named ``.../<node>/published_messages``). It reports what it holds against what
  was sent on ``/diagnostics`` (``hp_twin/<ns>/<recorder>/recorded_messages``, WARN while
  messages are outstanding) and, when it finishes, in the bag's ``custom_data``
  (:data:`hp_bag.accounting.CUSTOM_DATA_KEY`) and in its last line: "nothing lost" or the
  topics and counts.
* The bag is finished on every exit path: SIGINT, SIGTERM, ``--duration-s`` elapsed, or an
  exception (which is then re-raised); and when the ROS shutdown after a stop signal hangs
  (``--stuck-after-s``), a watchdog thread
  prints every thread's stack, finishes the bag without ROS and exits: 0 if the recording had
  finished (drained and accounted; only the ROS teardown hung), else 3
  (:data:`hp_bag.process.STUCK_EXIT_CODE`).

Usage (``ros2 bag record``'s options, ``hp-twin bag record`` runs it; ``--help`` lists them all)::

    hp-record -o runs/my_bag [TOPIC ... | --topics TOPIC ... | -a] [-e REGEX] [-x REGEX]
              [-s mcap] [--storage-preset-profile none|fastwrite|zstd_fast|zstd_small]
              [-b BYTES] [-d SECONDS] [--max-cache-size BYTES] [--qos-profile-overrides-path FILE]
              [--use-sim-time] [--metadata NAME=FILE.yaml] [--meta NAME:KEY=VALUE]

:class:`Recorder` is the same logic attached to an existing node (for in-process use).
"""

from __future__ import annotations

import argparse
import inspect
import json
import re
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .accounting import CUSTOM_DATA_KEY, RECORDED_SUFFIX, Accounting, node_status_path, truck_name
from .discovery import TopicDiscovery, rclpy_qos
from .messages import message_class
from .process import pass_start_gate, ros_process, split_ros_args
from .qos import QosError, QosProfile, adapt_to_offers, apply_override, parse_qos_overrides
from .schema import SchemaError, ros2msg_schema
from .writer import ZSTD_MIN_LEVEL, BagWriter

__all__ = [
    "DEFAULT_TYPE_PREFIXES",
    "DEFAULT_TOPICS",
    "TopicSelection",
    "Recorder",
    "metadata_records",
    "main",
]

#: Types recorded by default (prefix match) ...
DEFAULT_TYPE_PREFIXES = ("hp_msgs/", "sensor_msgs/msg/Imu", "sensor_msgs/msg/FluidPressure",
                         "sensor_msgs/msg/JointState", "sensor_msgs/msg/Temperature",
                         "diagnostic_msgs/msg/DiagnosticArray", "rosgraph_msgs/msg/Clock")
#: ... and topics recorded by default whatever their type.
DEFAULT_TOPICS = ("/clock",)
#: Messages taken from one subscription per wake-up before other work gets a turn ...
DRAIN_LIMIT = 5000
#: ... and the longest such a turn lasts [s]; a turn ends after LINGER_IDLE_S without a
#: message (polled every LINGER_POLL_S).
LINGER_MAX_S = 0.005
LINGER_IDLE_S = 0.0005
LINGER_POLL_S = 0.0001


@dataclass(frozen=True)
class TopicSelection:
    """Which topics to record: ``topics`` by name (absolute), else all (``all_topics``), else
    the defaults; ``regex`` (a regular expression searched in the name) keeps only matches
    (``ros2 bag record --regex``), ``exclude`` drops matches."""

    topics: tuple[str, ...] = ()
    all_topics: bool = False
    exclude: str | None = None
    regex: str | None = None

    def __post_init__(self) -> None:
        for name, pattern in (("exclude", self.exclude), ("regex", self.regex)):
            if pattern is not None:
                try:
                    re.compile(pattern)
                except re.error as exc:
                    raise ValueError(f"{name} = {pattern!r}: not a regular expression ({exc})") from None
        bad = [t for t in self.topics if not t.startswith("/")]
        if bad:
            raise ValueError(f"topics {bad!r}: expected absolute names (starting with '/')")

    def wants(self, topic: str, type_name: str) -> bool:
        if self.exclude is not None and re.search(self.exclude, topic):
            return False
        if self.regex is not None and not re.search(self.regex, topic):
            return False
        if any(part.startswith("_") for part in topic.split("/")) and topic not in self.topics:
            return False  # hidden topics (action feedback and status) only when named, as rosbag2 does
        if self.topics:
            return topic in self.topics
        if self.all_topics:
            return topic not in ("/rosout", "/parameter_events")
        return topic in DEFAULT_TOPICS or type_name.startswith(DEFAULT_TYPE_PREFIXES)


DIAGNOSTICS_TYPE = "diagnostic_msgs/msg/DiagnosticArray"


@dataclass
class _Recorded:
    topic: str
    type_name: str
    topic_id: int
    subscription: Any = None
    count: int = 0


@dataclass
class Recorder:
    """Records the selected topics of the ROS graph that ``node`` sees into ``writer``.

    Creating it starts a discovery timer on ``node`` (period ``discovery_period_s``) that
    subscribes to new matching topics and closes chunks that have been open too long; the
    node's executor must spin. ``queue_depth``: history depth of best-effort subscriptions
    (reliable ones keep all, so a slow recorder slows the publisher instead of losing
    messages). ``qos_overrides``: topic -> the QoS policies its subscription is made with
    instead (:func:`hp_bag.qos.parse_qos_overrides`). ``close()`` removes the subscriptions (it
    does not finish the writer).
    Every use of ``writer`` holds ``writer_lock``, so another thread may finish the bag.
    Any rclpy executor may spin the node: rclpy's EventsExecutor calls a callback that takes
    the message info with one argument, the tuple (message, info); the callbacks here take
    either form.
    """

    node: Any
    writer: BagWriter
    selection: TopicSelection = field(default_factory=TopicSelection)
    discovery_period_s: float = 0.2
    queue_depth: int = 10000
    log: Callable[[str], None] | None = None
    status_period_s: float = 1.0
    writer_lock: threading.Lock = field(default_factory=threading.Lock)
    qos_overrides: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not 0.01 <= self.discovery_period_s <= 60.0:
            raise ValueError(f"discovery_period_s = {self.discovery_period_s}: expected 0.01 .. 60 s")
        if not 1 <= self.queue_depth <= 1_000_000:
            raise ValueError(f"queue_depth = {self.queue_depth}: expected 1 .. 1000000")
        self._recorded: dict[str, _Recorded] = {}
        self._waiting: list[tuple[_Recorded, bytes, Any]] = []  # with sim time, before the clock runs
        self._discovery = TopicDiscovery(self.node, self.selection.wants, self._warn_skip)
        self._last_log_ns = [0]  # latest log time written (shared by all topics)
        self._clock = self.node.get_clock()
        self._log = self.log or (lambda text: self.node.get_logger().info(text))
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.clock import Clock, ClockType
        from rclpy.qos import DurabilityPolicy, QoSProfile

        self.accounting = Accounting()
        self._diagnostics_class = DiagnosticArray
        self._path = node_status_path(self.node.get_namespace(), self.node.get_name())
        self._own_prefix = f"{self._path}/"
        # volatile, as every /diagnostics publisher: a second recorder that sees this one's offer
        # first then subscribes volatile too, and hears the twin's reports (a transient-local
        # subscription matches no volatile publisher); the report is sent again every period
        self._status_pub = self.node.create_publisher(
            DiagnosticArray, "/diagnostics", QoSProfile(depth=10, durability=DurabilityPolicy.VOLATILE))
        # steady clock: with use_sim_time the node clock stands still until /clock arrives
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._timer = self.node.create_timer(self.discovery_period_s, self._tick, clock=steady)
        self._status_timer = self.node.create_timer(self.status_period_s, self.publish_status, clock=steady)
        self.discover()

    @property
    def counts(self) -> dict[str, int]:
        """Messages recorded per topic so far."""
        return {name: r.count for name, r in self._recorded.items()}

    @property
    def topics(self) -> list[str]:
        return list(self._recorded)

    def _tick(self) -> None:
        self.discover()
        with self.writer_lock:
            self.writer.flush_if_due()

    def discover(self) -> None:
        """Subscribe to every matching topic that has a publisher and is not recorded yet."""
        for found in self._discovery.poll():
            self._subscribe(found.topic, found.type_name, list(found.offers))

    def _warn_skip(self, topic: str, why: str) -> None:
        self.node.get_logger().warning(f"not recording {topic}: {why}")

    def _subscribe(self, topic: str, type_name: str, offers: list[QosProfile]) -> None:
        try:
            msg_class = message_class(type_name)
            schema = ros2msg_schema(type_name)
        except (ImportError, AttributeError, ValueError, SchemaError) as exc:
            self._discovery.skip(topic, f"type {type_name} is not available here ({exc})")
            return
        with self.writer_lock:
            tid = self.writer.add_topic(topic, type_name, offers, schema_text=schema)
        rec = _Recorded(topic, type_name, tid)
        qos = apply_override(adapt_to_offers(offers, self.queue_depth), self.qos_overrides.get(topic))
        rec.subscription = self.node.create_subscription(
            msg_class, topic, self._callback(rec), rclpy_qos(qos), raw=True
        )
        self._recorded[topic] = rec
        self._log(f"recording {topic} [{type_name}] ({qos.reliability}, {qos.durability}, {qos.history})")

    def _callback(self, rec: _Recorded) -> Callable[[bytes, Any], None]:
        write = self.writer.write
        lock = self.writer_lock
        clock = self._clock
        tid = rec.topic_id
        topic = rec.topic
        last = self._last_log_ns
        see = self.accounting.sequences.see
        reports = self._read_reports if rec.type_name == DIAGNOSTICS_TYPE else None

        waiting = self._waiting

        def store(data: bytes, info: Any, sim: bool) -> int:
            """Write one message; 1 when written, 0 when skipped (or held until the sim clock runs)."""
            if reports is not None and not reports(data):
                return 0  # this recorder's own status: reported live, not recorded
            # receive time = when the recorder takes the message, in the node's clock, kept
            # non-decreasing so that log-time order is arrival order (DDS's own reception
            # stamps are not: a resent sample is delivered in order but stamped late)
            log_ns = clock.now().nanoseconds if sim else time.time_ns()
            if sim and log_ns == 0:  # no /clock yet: held, written at the clock's first time
                waiting.append((rec, data, info))
                return 0
            if waiting:
                self._write_waiting(log_ns)
            if log_ns < last[0]:
                log_ns = last[0]
            last[0] = log_ns
            sent_ns = info.get("source_timestamp") or 0
            with lock:
                write(tid, data, log_ns, log_ns if sim or not sent_ns else sent_ns)
            seq, gid = info.get("publication_sequence_number"), info.get("publisher_gid")
            if seq is not None and gid:
                see(topic, bytes(gid["data"]), int(seq))
            return 1

        def on_message(data: Any, info: Any = None) -> None:
            # Take what else is waiting without a trip through the executor (a wake-up there
            # costs more than several messages), and linger briefly while messages keep
            # coming; return within LINGER_MAX_S so timers and /clock get their turn.
            if info is None:  # rclpy's EventsExecutor passes (data, info) as one argument
                data, info = data
            sim = clock.ros_time_is_active
            written = store(data, info, sim)
            n = 1
            sub = rec.subscription
            take = sub.handle.take_message
            msg_type = sub.msg_type
            now = time.perf_counter
            deadline = now() + LINGER_MAX_S
            idle_since = None
            with sub.handle:
                while n < DRAIN_LIMIT:
                    taken = take(msg_type, True)
                    if taken is None:
                        t = now()
                        if t >= deadline:
                            break
                        if idle_since is None:
                            idle_since = t
                        elif t - idle_since >= LINGER_IDLE_S:
                            break
                        time.sleep(LINGER_POLL_S)
                        continue
                    idle_since = None
                    written += store(taken[0], taken[1], sim)
                    n += 1
            rec.count += written

        # a callback taking the message info: rclpy tells by the signature
        on_message.__signature__ = inspect.signature(lambda data, info: None)  # type: ignore[attr-defined]
        return on_message

    def _write_waiting(self, log_ns: int) -> None:
        """Write the messages that came before the sim clock ran, at ``log_ns``."""
        held, self._waiting[:] = list(self._waiting), []
        log_ns = max(log_ns, self._last_log_ns[0])
        self._last_log_ns[0] = log_ns
        for rec, data, info in held:
            with self.writer_lock:
                self.writer.write(rec.topic_id, data, log_ns, log_ns)
            rec.count += 1
            seq, gid = info.get("publication_sequence_number"), info.get("publisher_gid")
            if seq is not None and gid:
                self.accounting.sequences.see(rec.topic, bytes(gid["data"]), int(seq))

    def _read_reports(self, data: bytes) -> bool:
        """Publishers' count reports in a /diagnostics message (low rate: deserialised);
        False for this recorder's own status, which is not recorded."""
        from rclpy.serialization import deserialize_message

        try:
            array = deserialize_message(data, self._diagnostics_class)
        except Exception:  # a malformed message from outside: recorded as it came, not read
            return True
        if array.status and all(s.name.startswith(self._own_prefix) for s in array.status):
            return False
        for status in array.status:
            if Accounting.is_report(status.name):
                self.accounting.report(status.name, ((kv.key, kv.value) for kv in status.values))
        return True

    def summary(self) -> dict[str, Any]:
        """The accounting of every topic so far (see :mod:`hp_bag.accounting`)."""
        return self.accounting.summary(self.counts, self._discovery.unwanted)

    def publish_status(self) -> None:
        """This recorder's report on /diagnostics: recorded against sent, and its own count."""
        from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

        summary = self.summary()
        outstanding = {t: a.lost for t, a in summary.items() if a.lost}
        recorded = DiagnosticStatus(name=f"{self._path}{RECORDED_SUFFIX}",
                                    hardware_id=truck_name(self.node.get_namespace()))
        recorded.level = DiagnosticStatus.WARN if outstanding else DiagnosticStatus.OK
        recorded.message = Accounting.describe(summary) if outstanding else (
            f"{sum(self.counts.values())} messages on {len(summary)} topics; none outstanding")
        recorded.values = [KeyValue(key=f"{t}:{k}", value=str(v)) for t, a in summary.items()
                           for k, v in a.to_dict().items() if k in ("recorded", "published", "lost")]
        array = self._diagnostics_class()
        array.header.stamp = self._clock.now().to_msg()
        array.status = [recorded]
        self._status_pub.publish(array)

    def outstanding(self) -> dict[str, int]:
        """Topics with messages their publishers reported and the bag does not hold (yet)."""
        return {t: a.lost for t, a in self.summary().items() if a.lost and a.published is not None}

    def drain(self, executor: Any, quiet_s: float = 0.2, limit_s: float = 5.0) -> None:
        """Take what has already arrived: spin until nothing came for ``quiet_s`` and no
        reported message is outstanding, for at most ``limit_s``."""
        end = time.monotonic() + limit_s
        total, quiet_since = sum(self.counts.values()), time.monotonic()
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)
            now_total = sum(self.counts.values())
            if now_total != total:
                total, quiet_since = now_total, time.monotonic()
            elif time.monotonic() - quiet_since >= quiet_s and not self.outstanding():
                break

    def finish(self, executor: Any, limit_s: float = 5.0) -> str:
        """The last status on /diagnostics, a drain (see :meth:`drain`), the accounting into
        the bag's custom_data; returns the accounting line. The writer is not finished here."""
        self.publish_status()
        self.drain(executor, limit_s=limit_s)
        if self._waiting:  # the sim clock never ran: they keep the time it had
            self._write_waiting(self._clock.now().nanoseconds)
        outstanding = self.outstanding()
        if outstanding:
            self.node.get_logger().warning(f"still outstanding after {limit_s:g} s: {outstanding}")
        with self.writer_lock:
            return self.store_accounting()

    def store_accounting(self) -> str:
        """The accounting so far into the bag's custom_data (the caller holds writer_lock);
        returns its line."""
        summary = self.summary()
        self.writer.set_custom_data(CUSTOM_DATA_KEY, json.dumps({t: a.to_dict() for t, a in summary.items()},
                                                                 sort_keys=True))
        return Accounting.describe(summary)

    def close(self) -> None:
        self.node.destroy_timer(self._timer)
        self.node.destroy_timer(self._status_timer)
        for rec in self._recorded.values():
            if rec.subscription is not None:
                self.node.destroy_subscription(rec.subscription)
                rec.subscription = None


# --------------------------------------------------------------------------- CLI
#: ``--storage-preset-profile``: rosbag2's MCAP presets as this writer's chunk settings. rosbag2:
#: none = its defaults (uncompressed chunks), fastwrite = no chunks and no CRCs, zstd_fast = zstd
#: at mcap's Fastest level (ZSTD_minCLevel), zstd_small = zstd at Slowest (ZSTD_maxCLevel) with
#: 4 MiB chunks. Here the chunks stay (hp-recover saves them from a killed recorder) with CRCs.
PRESET_PROFILES: dict[str, dict[str, Any]] = {
    "none": {"compression": "zstd", "zstd_level": 3},
    "fastwrite": {"compression": ""},
    "zstd_fast": {"compression": "zstd", "zstd_level": ZSTD_MIN_LEVEL},
    "zstd_small": {"compression": "zstd", "zstd_level": 22, "chunk_size_bytes": 4 * 2**20},
}
#: ``ros2 bag record``'s options that this recorder does not run: refused naming them.
REFUSED_OPTIONS: dict[tuple[str, ...], str] = {
    ("--services",): "recording services",
    ("--all-services",): "recording every service",
    ("--topic-types",): "recording topics by type",
    ("--exclude-topic-types",): "excluding topics by type",
    ("--exclude-topics",): "excluding topics by name (use -x/--exclude-regex)",
    ("--exclude-services",): "excluding services",
    ("--include-unpublished-topics",): "recording topics without a publisher",
    ("--include-hidden-topics",): "recording every hidden topic (name them with --topics)",
    ("--no-discovery",): "recording only the topics present at start-up",
    ("--ignore-leaf-topics",): "ignoring topics without a subscription",
    ("-f", "--serialization-format"): "another serialization than cdr",
    ("--start-paused",): "starting paused",
    ("--snapshot-mode",): "snapshot mode",
    ("--log-level",): "the recorder's log level",
    ("--storage-config-file",): "the MCAP writer's own options (use --storage-preset-profile)",
    ("--compression-mode",): "file or message compression (chunks are zstd-compressed: --storage-preset-profile)",
    ("--compression-format",): "file or message compression (chunks are zstd-compressed: --storage-preset-profile)",
    ("--compression-queue-size",): "file or message compression",
    ("--compression-threads",): "file or message compression",
    ("--compression-threads-priority",): "file or message compression",
}


def _parser() -> argparse.ArgumentParser:
    from .cli_support import ArgumentParser, refuse_options

    ap = ArgumentParser(prog="hp-record",
                                 description="Record ROS 2 topics into a rosbag2 MCAP bag directory (ros2 bag record's "
                                             "options; the ones marked hp: are this recorder's own).")
    ap.add_argument("-o", "--output", help="bag directory to create (default: rosbag2_<date>-<time>)")
    ap.add_argument("-s", "--storage", default="mcap", choices=("mcap",), help="storage plugin: mcap only")
    ap.add_argument("topics_positional", nargs="*", default=[], metavar="TOPIC", help="topics to record")
    ap.add_argument("--topics", nargs="+", default=[], metavar="TOPIC", help="topics to record")
    ap.add_argument("-a", "--all", action="store_true",
                    help="record every topic (not /rosout, /parameter_events, hidden ones; services are not recorded)")
    ap.add_argument("--all-topics", action="store_true", help="the same as --all")
    ap.add_argument("-e", "--regex", help="record only topics whose name contains a match of this regular expression")
    ap.add_argument("-x", "--exclude-regex", help="do not record topics whose name contains a match")
    ap.add_argument("--qos-profile-overrides-path", metavar="FILE",
                    help="YAML: topic -> QoS (history, depth, reliability, durability) of its subscription")
    ap.add_argument("-b", "--max-bag-size", type=int, default=0, metavar="BYTES",
                    help="split the bag into a new file at this size [bytes] (0: no split)")
    ap.add_argument("-d", "--max-bag-duration", type=int, default=0, metavar="SECONDS",
                    help="split the bag into a new file after this much log time [s] (0: no split)")
    ap.add_argument("--max-cache-size", type=int, default=256 * 1024, metavar="BYTES",
                    help="messages held in memory before they are written [bytes]: the open chunk, written when it "
                         "reaches this size or after --chunk-interval-s (default 262144; at least 1024)")
    ap.add_argument("--storage-preset-profile", default="none", choices=tuple(PRESET_PROFILES),
                    help="none: zstd level 3; fastwrite: uncompressed chunks; zstd_fast: zstd fastest; "
                         "zstd_small: zstd slowest, 4 MiB chunks")
    ap.add_argument("--use-sim-time", action="store_true", help="log times in the /clock time (use_sim_time)")
    ap.add_argument("--node-name", default="hp_recorder", help="the recorder node's name (default hp_recorder)")
    ap.add_argument("--custom-data", nargs="+", default=[], metavar="KEY=VALUE",
                    help="store KEY=VALUE in the bag's custom_data (metadata.yaml)")
    ap.add_argument("-p", "--polling-interval", type=int, default=200, metavar="MS",
                    help="how often to look for new topics [ms] (default 200)")
    ap.add_argument("--disable-keyboard-controls", action="store_true",
                    help="(there are none here: accepted for ros2 bag's command lines)")
    refuse_options(ap, REFUSED_OPTIONS, "hp-record")
    hp = ap.add_argument_group("hp: this recorder's own options")
    hp.add_argument("--metadata", action="append", default=[], metavar="NAME=FILE",
                    help="store the mapping in FILE (YAML or JSON; non-text values JSON-encoded) as the MCAP "
                         "metadata record NAME of every file")
    hp.add_argument("--meta", action="append", default=[], metavar="NAME:KEY=VALUE",
                    help="add one entry KEY=VALUE to the metadata record NAME (e.g. hp_twin.run_config:seed=3)")
    hp.add_argument("--chunk-interval-s", type=float, default=1.0,
                    help="write the open chunk after this much wall time [s] (a killed recorder loses at most this)")
    hp.add_argument("--queue-depth", type=int, default=10000, help="history depth of best-effort subscriptions")
    hp.add_argument("--duration-s", type=float, default=0.0, help="stop after this wall time [s] (0: until SIGINT/SIGTERM)")
    hp.add_argument("--drain-timeout-s", type=float, default=5.0,
                    help="when stopping, wait this long at most for messages still in flight [s]")
    hp.add_argument("--stuck-after-s", type=float, default=4.0,
                    help="when the ROS shutdown hangs this long after the drain, finish the bag without it and exit "
                         "(0 if the drain and the accounting were done, else 3) [s]")
    return ap


@dataclass(frozen=True)
class RecordSettings:
    """What a ``hp-twin bag record`` command line asks for, checked (see :func:`record_settings`)."""

    output: Path
    selection: TopicSelection
    writer_options: dict[str, Any]
    qos_overrides: dict[str, dict[str, Any]]
    custom_data: dict[str, str]
    metadata: dict[str, dict[str, str]]
    node_name: str
    use_sim_time: bool
    discovery_period_s: float
    queue_depth: int
    duration_s: float
    drain_timeout_s: float
    stuck_after_s: float

    def writer(self) -> BagWriter:
        """The bag's writer (the custom data stored)."""
        writer = BagWriter(self.output, metadata=self.metadata, **self.writer_options)
        for key, value in self.custom_data.items():
            writer.set_custom_data(key, value)
        return writer


def record_settings(argv: Sequence[str]) -> RecordSettings:
    """The settings of a record command line (without ``--ros-args``). ValueError: one line
    naming the option, the value and what is allowed (argparse's own errors exit 2)."""
    args = _parser().parse_args(list(argv))
    topics = tuple(args.topics_positional) + tuple(args.topics)
    if args.max_bag_size < 0:
        raise ValueError(f"-b/--max-bag-size {args.max_bag_size}: expected bytes >= 0 (0: no split)")
    if args.max_bag_duration < 0:
        raise ValueError(f"-d/--max-bag-duration {args.max_bag_duration}: expected seconds >= 0 (0: no split)")
    if not 1024 <= args.max_cache_size <= 2**30:
        raise ValueError(f"--max-cache-size {args.max_cache_size}: expected bytes in [1024, 1073741824] (the open "
                         "chunk is the cache, written whole)")
    if not 10 <= args.polling_interval <= 60000:
        raise ValueError(f"-p/--polling-interval {args.polling_interval}: expected milliseconds in [10, 60000]")
    if not 0.0 < args.chunk_interval_s <= 3600.0:
        raise ValueError(f"--chunk-interval-s {args.chunk_interval_s}: expected seconds in (0, 3600]")
    custom: dict[str, str] = {}
    for item in args.custom_data:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValueError(f"--custom-data {item!r}: expected KEY=VALUE")
        custom[key] = value
    overrides: dict[str, dict[str, Any]] = {}
    if args.qos_profile_overrides_path:
        path = Path(args.qos_profile_overrides_path)
        try:
            overrides = parse_qos_overrides(path.read_text(encoding="utf-8"), f"--qos-profile-overrides-path {path}")
        except OSError as exc:
            raise ValueError(f"--qos-profile-overrides-path {path}: cannot read it ({exc.strerror})") from None
        except QosError as exc:
            raise ValueError(str(exc)) from None
    try:
        selection = TopicSelection(topics, args.all or args.all_topics, args.exclude_regex, args.regex)
    except ValueError as exc:
        raise ValueError(str(exc).replace("exclude = ", "-x/--exclude-regex ").replace("regex = ", "-e/--regex ")) \
            from None
    writer_options = {"chunk_size_bytes": args.max_cache_size, "chunk_interval_s": args.chunk_interval_s,
                      "max_file_bytes": args.max_bag_size, "max_file_duration_s": float(args.max_bag_duration),
                      **PRESET_PROFILES[args.storage_preset_profile]}
    return RecordSettings(
        output=Path(args.output or time.strftime("rosbag2_%Y_%m_%d-%H_%M_%S")), selection=selection,
        writer_options=writer_options, qos_overrides=overrides, custom_data=custom,
        metadata=metadata_records(args.metadata, args.meta), node_name=args.node_name, use_sim_time=args.use_sim_time,
        discovery_period_s=args.polling_interval / 1000.0, queue_depth=args.queue_depth, duration_s=args.duration_s,
        drain_timeout_s=args.drain_timeout_s, stuck_after_s=args.stuck_after_s)


def metadata_records(files: Sequence[str], entries: Sequence[str]) -> dict[str, dict[str, str]]:
    """The metadata records of ``--metadata NAME=FILE`` and ``--meta NAME:KEY=VALUE`` options.

    Raises ValueError naming the option and what is wrong with it."""
    import yaml

    records: dict[str, dict[str, str]] = {}
    for item in files:
        name, sep, path = item.partition("=")
        if not sep or not name or not path:
            raise ValueError(f"--metadata {item!r}: expected NAME=FILE")
        try:
            data = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
        except (OSError, yaml.YAMLError) as exc:
            raise ValueError(f"--metadata {item!r}: cannot read {path}: {exc}") from None
        if not isinstance(data, dict):
            raise ValueError(f"--metadata {item!r}: {path} does not hold a mapping")
        records.setdefault(name, {}).update(
            {str(k): v if isinstance(v, str) else json.dumps(v, sort_keys=True) for k, v in data.items()})
    for item in entries:
        name, sep, rest = item.partition(":")
        key, sep2, value = rest.partition("=")
        if not sep or not sep2 or not name or not key:
            raise ValueError(f"--meta {item!r}: expected NAME:KEY=VALUE")
        records.setdefault(name, {})[key] = value
    return records


@dataclass
class _Run:
    """What hp-record's final line says, shared with the watchdog's thread."""

    stop_reason: str = "an error"
    accounting: str | None = None  # the accounting line, once stored in the bag
    recorder: Recorder | None = None
    stop: Any = None  # the frame's Stop, once entered


def main(argv: Sequence[str] | None = None) -> int:
    from rclpy.executors import SingleThreadedExecutor
    args_in = list(sys.argv if argv is None else ["hp-record", *argv])
    ours = split_ros_args(args_in)[0][1:]
    try:
        settings = record_settings(ours)
        if not pass_start_gate():  # the launching job refused to start: no bag, no ROS
            return 0
        writer = settings.writer()
    except ValueError as exc:
        print(f"hp-record: error: {exc}", file=sys.stderr)
        return 2
    if settings.use_sim_time:
        args_in += ["--ros-args", "-p", "use_sim_time:=true"]
    output = settings.output
    run = _Run()
    lock = threading.Lock()

    def final_line(summary: Any) -> None:
        accounting = run.accounting if run.accounting is not None else "accounting not finished"
        print(f"hp-record: {summary.message_count} messages on {len(summary.topics)} topics in {len(summary.files)} "
              f"file(s) -> {output} (stopped by {run.stop_reason}); {accounting}", file=sys.stderr, flush=True)

    def finish_without_ros() -> int | None:
        # the watchdog's thread, while the main thread hangs in the ROS shutdown: the exit code
        # is 0 if the recording itself had finished (drained, accounted), else STUCK_EXIT_CODE
        if not lock.acquire(timeout=5.0):
            print(f"hp-record: the writer stays busy: {output} is unfinished (hp-recover saves its complete chunks)",
                  file=sys.stderr, flush=True)
            return None
        drained = run.accounting is not None
        if run.recorder is not None and run.accounting is None:
            run.accounting = run.recorder.store_accounting()
        reason = run.stop.reason if run.stop is not None and run.stop.reason else "a stop signal"
        run.stop_reason = f"{reason}; the ROS shutdown hung, the bag was finished without it"
        final_line(writer.finish())
        return 0 if drained else None

    try:
        with ros_process(args_in, settings.node_name, on_stuck=finish_without_ros,
                         stuck_after_s=settings.drain_timeout_s + settings.stuck_after_s) as (node, stop):
            run.stop = stop
            executor = SingleThreadedExecutor()
            executor.add_node(node)
            run.recorder = recorder = Recorder(node, writer, settings.selection, settings.discovery_period_s,
                                               settings.queue_depth, writer_lock=lock,
                                               qos_overrides=settings.qos_overrides)
            try:
                node.get_logger().info(f"recording into {output}")
                deadline = time.monotonic() + settings.duration_s if settings.duration_s > 0 else None
                while not stop.is_set():
                    executor.spin_once(timeout_sec=0.05)
                    if deadline is not None and time.monotonic() >= deadline:
                        stop.set_because("duration")
                run.accounting = recorder.finish(executor, limit_s=settings.drain_timeout_s)
                run.stop_reason = stop.reason
            finally:
                recorder.close()
        return 0
    finally:
        with lock:
            final_line(writer.finish())


if __name__ == "__main__":
    sys.exit(main())
