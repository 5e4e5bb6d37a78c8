"""Recorder node (``hp-record``): chosen topics, received raw, into a rosbag2 MCAP bag.

* Topics: by default every topic whose type is ``hp_msgs/*``, one of the telemetry
  convention's ``sensor_msgs`` types (``Imu``, ``FluidPressure``, ``JointState``,
  ``Temperature``), ``diagnostic_msgs/msg/DiagnosticArray`` or ``rosgraph_msgs/msg/Clock``,
  and ``/clock`` whatever its type; or the topics named; or all; ``--regex`` keeps only matching names. They
  are discovered at run time (a topic that appears later is picked up within one discovery
  period) and subscribed with ``raw=True``: the CDR bytes go to the file as received, never
  deserialised.
* QoS: the subscription adapts to what the topic's publishers offer (reliable only if all
  are, transient-local only if all are; see :func:`hp_bag.qos.adapt_to_offers`), and the
  offered profiles are stored in the channel metadata.
* Times: log time = receive time (when the recorder takes the message, in the node's clock:
  sim time when ``use_sim_time`` is set; kept non-decreasing, so log-time order is arrival
  order); publish time = when the publisher sent it (the DDS source timestamp, as rosbag2
  stores it; with sim time, where the sender's clock is not known, the receive time).
* Accounting (:mod:`hp_bag.accounting`): the recorder follows every writer's sequence
  numbers (a gap is a lost sample) and the publishers' count reports on ``/diagnostics``
  (statuses named ``<node>: published messages``). It reports what it holds against what was
  sent on ``/diagnostics`` (``<recorder>: recorded messages``, WARN while messages are
  outstanding) and, when it finishes, in the bag's ``custom_data``
  (:data:`hp_bag.accounting.CUSTOM_DATA_KEY`) and in its last line: "nothing lost" or the
  topics and counts.
* The bag is finished on every exit path: SIGINT, SIGTERM, ``--duration-s`` elapsed, or an
  exception (which is then re-raised); and when the ROS shutdown after a stop signal hangs
  (``--stuck-after-s``), a watchdog thread
  prints every thread's stack, finishes the bag without ROS and exits: 0 if the recording had
  finished (drained and accounted; only the ROS teardown hung), else 3
  (:data:`hp_bag.process.STUCK_EXIT_CODE`).

Usage::

    hp-record -o runs/my_bag [--topics /ride_state /road ...] [--all]
              [--metadata NAME=FILE.yaml] [--meta NAME:KEY=VALUE] [--max-file-size-mb 512] [--max-file-duration-s 60]
              [--ros-args -p use_sim_time:=true]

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
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .accounting import CUSTOM_DATA_KEY, Accounting
from .discovery import TopicDiscovery, rclpy_qos
from .messages import message_class
from .process import ros_process, split_ros_args
from .qos import QosProfile, adapt_to_offers
from .schema import SchemaError, ros2msg_schema
from .writer import BagWriter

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
    messages). ``close()`` removes the subscriptions (it does not finish the writer).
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

    def __post_init__(self) -> None:
        if not 0.01 <= self.discovery_period_s <= 60.0:
            raise ValueError(f"discovery_period_s = {self.discovery_period_s}: expected 0.01 .. 60 s")
        if not 1 <= self.queue_depth <= 1_000_000:
            raise ValueError(f"queue_depth = {self.queue_depth}: expected 1 .. 1000000")
        self._recorded: dict[str, _Recorded] = {}
        self._discovery = TopicDiscovery(self.node, self.selection.wants, self._warn_skip)
        self._last_log_ns = [0]  # latest log time written (shared by all topics)
        self._clock = self.node.get_clock()
        self._log = self.log or (lambda text: self.node.get_logger().info(text))
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.clock import Clock, ClockType
        from rclpy.qos import DurabilityPolicy, QoSProfile

        self.accounting = Accounting()
        self._diagnostics_class = DiagnosticArray
        self._own_prefix = f"{self.node.get_fully_qualified_name()}: "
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
        qos = adapt_to_offers(offers, self.queue_depth)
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

        def store(data: bytes, info: Any, sim: bool) -> int:
            """Write one message; 1 when written, 0 when skipped."""
            if reports is not None and not reports(data):
                return 0  # this recorder's own status: reported live, not recorded
            # receive time = when the recorder takes the message, in the node's clock, kept
            # non-decreasing so that log-time order is arrival order (DDS's own reception
            # stamps are not: a resent sample is delivered in order but stamped late)
            log_ns = clock.now().nanoseconds if sim else time.time_ns()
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

        name = self.node.get_fully_qualified_name()
        summary = self.summary()
        outstanding = {t: a.lost for t, a in summary.items() if a.lost}
        recorded = DiagnosticStatus(name=f"{name}: recorded messages", hardware_id="hp_bag")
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
def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="hp-record", description="Record ROS 2 topics into a rosbag2 MCAP bag directory.")
    ap.add_argument("-o", "--output", help="bag directory to create (default: rosbag2_<date>-<time>)")
    ap.add_argument("--topics", nargs="+", default=(), metavar="TOPIC", help="record only these topics")
    ap.add_argument("--all", action="store_true", help="record every topic (except /rosout, /parameter_events)")
    ap.add_argument("--exclude", help="regular expression: do not record matching topic names")
    ap.add_argument("-e", "--regex", help="regular expression: record only matching topic names (of those selected)")
    ap.add_argument("--metadata", action="append", default=[], metavar="NAME=FILE",
                    help="store the mapping in FILE (YAML or JSON; non-text values JSON-encoded) as the MCAP "
                         "metadata record NAME of every file")
    ap.add_argument("--meta", action="append", default=[], metavar="NAME:KEY=VALUE",
                    help="add one entry KEY=VALUE to the metadata record NAME (e.g. hp_twin.run_config:seed=3)")
    ap.add_argument("--max-file-size-mb", type=float, default=0.0, help="split files at this size (0: no limit)")
    ap.add_argument("--max-file-duration-s", type=float, default=0.0, help="split files at this log-time span (0: no limit)")
    ap.add_argument("--chunk-size-kb", type=int, default=256, help="uncompressed chunk size (KiB)")
    ap.add_argument("--chunk-interval-s", type=float, default=1.0, help="close a chunk after this wall time")
    ap.add_argument("--discovery-period-s", type=float, default=0.2, help="how often to look for new topics")
    ap.add_argument("--queue-depth", type=int, default=10000, help="history depth of best-effort subscriptions")
    ap.add_argument("--duration-s", type=float, default=0.0, help="stop after this wall time (0: until SIGINT/SIGTERM)")
    ap.add_argument("--drain-timeout-s", type=float, default=5.0,
                    help="when stopping, wait this long at most for messages still in flight")
    ap.add_argument("--stuck-after-s", type=float, default=4.0,
                    help="when the ROS shutdown hangs this long after the drain, finish the bag without it and exit "
                         "(0 if the drain and the accounting were done, else 3)")
    return ap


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
    args = _parser().parse_args(split_ros_args(args_in)[0][1:])
    output = Path(args.output or time.strftime("rosbag2_%Y_%m_%d-%H_%M_%S"))
    try:
        metadata = metadata_records(args.metadata, args.meta)
        selection = TopicSelection(tuple(args.topics), args.all, args.exclude, args.regex)
        writer = BagWriter(
            output, chunk_size_bytes=args.chunk_size_kb * 1024, chunk_interval_s=args.chunk_interval_s,
            max_file_bytes=int(args.max_file_size_mb * 2**20), max_file_duration_s=args.max_file_duration_s,
            metadata=metadata,
        )
    except ValueError as exc:
        print(f"hp-record: error: {exc}", file=sys.stderr)
        return 2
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
        with ros_process(args_in, "hp_recorder", on_stuck=finish_without_ros,
                         stuck_after_s=args.drain_timeout_s + args.stuck_after_s) as (node, stop):
            run.stop = stop
            executor = SingleThreadedExecutor()
            executor.add_node(node)
            run.recorder = recorder = Recorder(node, writer, selection, args.discovery_period_s, args.queue_depth,
                                               writer_lock=lock)
            try:
                node.get_logger().info(f"recording into {output}")
                deadline = time.monotonic() + args.duration_s if args.duration_s > 0 else None
                while not stop.is_set():
                    executor.spin_once(timeout_sec=0.05)
                    if deadline is not None and time.monotonic() >= deadline:
                        stop.set_because("duration")
                run.accounting = recorder.finish(executor, limit_s=args.drain_timeout_s)
                run.stop_reason = stop.reason
            finally:
                recorder.close()
        return 0
    finally:
        with lock:
            final_line(writer.finish())


if __name__ == "__main__":
    sys.exit(main())
