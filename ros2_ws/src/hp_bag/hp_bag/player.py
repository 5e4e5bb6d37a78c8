"""Player node (``hp-play``): publish a bag's topics again, with their recorded QoS.

* Timing: message k goes out at ``t0 + (log_time_k - log_time_start) / rate`` (wall
  clock), or with ``--fast`` as fast as the subscribers take them: publishers are then
  reliable and keep-all, so DDS resends until every reliable keep-all subscriber has every
  message (a keep-last subscriber needs a queue deep enough for the burst). Before it
  exits at the end of the log, the player waits (bounded) for the reliable subscribers'
  acknowledgements, so nothing is still in flight when it stops.
* QoS: each topic is offered with what its publishers offered when recorded (reliability,
  durability; history keep-last with the recorded depth, at least 10).
* ``--clock [HZ]``: publish ``/clock`` (rosgraph_msgs/Clock) at HZ (40 without a value) with
  the playback time (the log time now being played), so that nodes with ``use_sim_time``
  follow the log; ``--clock-topics-all``: ``/clock`` = the log time of each message just before
  it (once per distinct time). A recorded ``/clock`` topic is then not replayed.
* ``--topics``, ``-e/--regex`` select, ``-x/--exclude-regex`` drops, ``--remap FROM:=TO``
  renames, ``--start-offset`` skips the first seconds of the log, ``-d/--delay`` waits before
  each pass, ``--loop`` repeats until stopped, ``-p/--start-paused`` waits for ``~/resume``
  (std_srvs/Trigger; also ``~/pause``, ``~/toggle_paused``, ``~/is_paused``: rosbag2's service
  names, rosbag2_interfaces having no wheel here), ``--wait-for-subscribers N`` waits (bounded
  by ``--wait-timeout-s``) until every publisher has N matched subscriptions.

A damaged, truncated or unfinished bag is refused before anything is published: one line on
stderr and exit code 2 (``hp-recover`` repairs an unfinished one).
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from .messages import message_class
from .process import ros_process, split_ros_args
from .qos import QosProfile
from .reader import BagError, BagReader

__all__ = ["PlayOptions", "PlayResult", "Player", "parse_remaps", "main"]


@dataclass(frozen=True)
class PlayOptions:
    """How to play a bag (see the module docstring)."""

    rate: float = 1.0
    fast: bool = False
    topics: tuple[str, ...] = ()
    remap: tuple[tuple[str, str], ...] = ()
    start_offset_s: float = 0.0
    loop: bool = False
    clock: bool = False  # /clock before every message with a new log time
    clock_hz: float = 0.0  # /clock at this rate with the playback time (0: not)
    delay_s: float = 0.0
    start_paused: bool = False
    regex: str | None = None
    exclude_regex: str | None = None
    wait_for_subscribers: int = 0
    wait_timeout_s: float = 10.0
    ack_timeout_s: float = 10.0

    def __post_init__(self) -> None:
        import re

        if not (self.rate > 0 and self.rate <= 1e6):
            raise ValueError(f"rate = {self.rate!r}: expected a factor in (0, 1e6]")
        if not self.start_offset_s >= 0:
            raise ValueError(f"start_offset_s = {self.start_offset_s!r}: expected >= 0 s")
        if not 0 <= self.clock_hz <= 10000:
            raise ValueError(f"clock_hz = {self.clock_hz!r}: expected a rate in (0, 10000] Hz")
        if not self.delay_s >= 0:
            raise ValueError(f"delay_s = {self.delay_s!r}: expected >= 0 s")
        for name, pattern in (("regex", self.regex), ("exclude_regex", self.exclude_regex)):
            if pattern is not None:
                try:
                    re.compile(pattern)
                except re.error as exc:
                    raise ValueError(f"{name} = {pattern!r}: not a regular expression ({exc})") from None
        if not 0 <= self.wait_for_subscribers <= 1000:
            raise ValueError(f"wait_for_subscribers = {self.wait_for_subscribers!r}: expected 0 .. 1000")
        if not self.wait_timeout_s > 0 or not self.ack_timeout_s > 0:
            raise ValueError("wait_timeout_s and ack_timeout_s must be > 0 s")


@dataclass
class PlayResult:
    """What a play published: messages per (output) topic, loops completed, and why it stopped."""

    published: dict[str, int] = field(default_factory=dict)
    loops: int = 0
    stopped_by: str = "end"

    @property
    def total(self) -> int:
        return sum(self.published.values())


def parse_remaps(items: Sequence[str]) -> tuple[tuple[str, str], ...]:
    out = []
    for item in items:
        src, sep, dst = item.partition(":=")
        if not sep or not src.startswith("/") or not dst.startswith("/"):
            raise ValueError(f"remap {item!r}: expected /from:=/to (absolute names)")
        out.append((src, dst))
    return tuple(out)


def _publisher_qos(offers: Sequence[QosProfile], fast: bool) -> Any:
    """rclpy QoS that every original subscriber could have matched, from the recorded offers."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    reliable = fast or not offers or all(p.reliability == "reliable" for p in offers)
    transient = bool(offers) and all(p.durability == "transient_local" for p in offers)
    depth = max([10] + [p.depth for p in offers if p.history == "keep_last"])
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL if fast else HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if transient else DurabilityPolicy.VOLATILE,
    )


class Player:
    """Publishes the messages of ``reader`` on ``node`` (see the module docstring).

    ``stop`` is an Event: setting it ends :meth:`play` at the next message. The node needs no
    executor (publishing only).
    """

    def __init__(self, node: Any, reader: BagReader, options: PlayOptions, stop: threading.Event | None = None) -> None:
        self.node = node
        self.reader = reader
        self.options = options
        self.stop = stop or threading.Event()
        import re

        remap = dict(options.remap)
        chosen = list(options.topics) or list(reader.topics)
        unknown = [t for t in chosen if t not in reader.topics]
        if unknown:
            raise BagError(f"{reader.path}: no topic {', '.join(unknown)} to play (recorded: {', '.join(sorted(reader.topics))})")
        if options.regex is not None:
            chosen = [t for t in chosen if re.search(options.regex, t)]
        if options.exclude_regex is not None:
            chosen = [t for t in chosen if not re.search(options.exclude_regex, t)]
        if not chosen:
            raise BagError(f"{reader.path}: no recorded topic is selected (recorded: {', '.join(sorted(reader.topics))})")
        if (options.clock or options.clock_hz) and "/clock" in chosen and "/clock" not in remap:
            chosen.remove("/clock")  # the player's own clock replaces the recorded one
        self._topics = chosen
        self._publishers: dict[str, Any] = {}
        self._names: dict[str, str] = {}
        for topic in chosen:
            info = reader.topics[topic]
            try:
                msg_class = message_class(info.type_name)
            except (ImportError, AttributeError, ValueError) as exc:
                raise BagError(f"topic {topic}: message type {info.type_name} is not available here ({exc})") from None
            out = remap.get(topic, topic)
            self._names[topic] = out
            self._publishers[topic] = node.create_publisher(msg_class, out, _publisher_qos(info.offered_qos, options.fast))
        self._clock_pub = None
        self._resumed = threading.Event()
        if not options.start_paused:
            self._resumed.set()
        self._now_ns: int | None = None  # the playback time, once playing
        self._clock_lock = threading.Lock()
        if options.clock or options.clock_hz:
            from rclpy.qos import QoSProfile
            from rosgraph_msgs.msg import Clock

            self._clock_pub = node.create_publisher(Clock, "/clock", QoSProfile(depth=100))
            self._clock_msg = Clock()

    @property
    def paused(self) -> bool:
        return not self._resumed.is_set()

    def pause(self) -> None:
        self._resumed.clear()

    def resume(self) -> None:
        self._resumed.set()

    def _wait_resumed(self) -> float:
        """While paused, wait (until resumed or stopped); the seconds it waited."""
        if self._resumed.is_set():
            return 0.0
        began = time.monotonic()
        while not self._resumed.wait(0.05):
            if self.stop.is_set():
                break
        return time.monotonic() - began

    def _clock_loop(self) -> None:
        """--clock HZ: /clock with the playback time at HZ, until stopped."""
        period = 1.0 / self.options.clock_hz
        while not self.stop.wait(period) and not self._done.is_set():
            with self._clock_lock:
                now = self._playback_ns()
            if now is not None:
                self._publish_clock(now)

    def _playback_ns(self) -> int | None:
        if self._now_ns is None:
            return None
        if self.options.fast or self.paused or self._t0 is None:
            return self._now_ns
        return self._start_ns + int((time.monotonic() - self._t0) * self.options.rate * 1e9)

    def wait_for_subscribers(self) -> bool:
        """Wait (bounded) until every publisher has the requested number of subscriptions."""
        need = self.options.wait_for_subscribers
        if need <= 0:
            return True
        deadline = time.monotonic() + self.options.wait_timeout_s
        while not self.stop.is_set():
            if all(p.get_subscription_count() >= need for p in self._publishers.values()):
                return True
            if time.monotonic() >= deadline:
                return False
            self.stop.wait(0.02)
        return False

    def _publish_clock(self, time_ns: int) -> None:
        c = self._clock_msg.clock
        c.sec, c.nanosec = divmod(time_ns, 1_000_000_000)
        assert self._clock_pub is not None
        self._clock_pub.publish(self._clock_msg)

    def _wait_acked(self) -> None:
        from rclpy.duration import Duration

        timeout = Duration(nanoseconds=int(self.options.ack_timeout_s * 1e9))
        for topic, pub in self._publishers.items():
            if not pub.wait_for_all_acked(timeout):
                raise TimeoutError(
                    f"subscribers of {self._names[topic]} did not acknowledge within {self.options.ack_timeout_s} s"
                )

    def play(self) -> PlayResult:
        """Publish the log once (or until stopped with ``loop``); returns what was published."""
        opts = self.options
        result = PlayResult({self._names[t]: 0 for t in self._topics})
        if not self.wait_for_subscribers():
            result.stopped_by = "stopped" if self.stop.is_set() else "no subscribers"
            return result
        self._done = threading.Event()
        self._t0: float | None = None
        self._start_ns = self.reader.start_ns + int(round(opts.start_offset_s * 1e9))
        ticker = None
        if opts.clock_hz:
            ticker = threading.Thread(target=self._clock_loop, name="player-clock", daemon=True)
            ticker.start()
        try:
            return self._play(result)
        finally:
            self._done.set()
            if ticker is not None:
                ticker.join(timeout=2.0)

    def _play(self, result: PlayResult) -> PlayResult:
        opts = self.options
        start_ns = self._start_ns
        while True:
            if opts.delay_s and self.stop.wait(opts.delay_s):
                result.stopped_by = "stopped"
                return result
            self._now_ns = start_ns
            self._wait_resumed()
            t0 = self._t0 = time.monotonic()
            last_clock = None
            for msg in self.reader.messages(self._topics):
                if self.stop.is_set():
                    result.stopped_by = "stopped"
                    return result
                if msg.log_time_ns < start_ns:
                    continue
                waited = self._wait_resumed()
                if waited:
                    with self._clock_lock:
                        t0 = self._t0 = t0 + waited
                if not opts.fast:
                    due = t0 + (msg.log_time_ns - start_ns) / 1e9 / opts.rate
                    delay = due - time.monotonic()
                    if delay > 0 and self.stop.wait(delay):
                        result.stopped_by = "stopped"
                        return result
                self._now_ns = msg.log_time_ns
                if opts.clock and self._clock_pub is not None and msg.log_time_ns != last_clock:
                    self._publish_clock(msg.log_time_ns)
                    last_clock = msg.log_time_ns
                self._publishers[msg.topic].publish(msg.data)
                result.published[self._names[msg.topic]] += 1
            result.loops += 1
            if not opts.loop:
                self._wait_acked()  # reliable subscribers have everything before we exit
                return result


def pause_services(node: Any, player: Player) -> list[Any]:
    """rosbag2's pause services on ``node`` (std_srvs/Trigger here): ``~/pause``,
    ``~/resume``, ``~/toggle_paused``, ``~/is_paused`` (success = paused)."""
    from std_srvs.srv import Trigger

    def answer(action: Any) -> Any:
        def callback(_request: Any, response: Any) -> Any:
            action()
            response.success = player.paused
            response.message = "paused" if player.paused else "playing"
            return response
        return callback

    return [node.create_service(Trigger, f"~/{name}", answer(action)) for name, action in (
        ("pause", player.pause), ("resume", player.resume),
        ("toggle_paused", lambda: player.resume() if player.paused else player.pause()), ("is_paused", lambda: None))]


#: ``ros2 bag play``'s options that this player does not run: refused naming them.
REFUSED_OPTIONS: dict[tuple[str, ...], str] = {
    ("--read-ahead-queue-size",): "the read-ahead queue",
    ("--services",): "playing services",
    ("--exclude-topics",): "excluding topics by name (use -x/--exclude-regex)",
    ("--exclude-services",): "excluding services",
    ("--qos-profile-overrides-path",): "publisher QoS overrides (the recorded QoS is offered)",
    ("--storage-config-file",): "the storage plugin's options",
    ("--clock-topics",): "/clock updates before chosen topics (use --clock-topics-all)",
    ("--playback-duration",): "a playback duration",
    ("--playback-until-sec",): "playing until a time",
    ("--playback-until-nsec",): "playing until a time",
    ("--disable-loan-message",): "loaned messages",
    ("--publish-service-requests",): "service requests",
    ("--service-requests-source",): "service requests",
    ("--log-level",): "the player's log level",
    ("--progress-bar-update-rate",): "the progress bar",
    ("--progress-bar-separation-lines",): "the progress bar",
}


def _parser() -> argparse.ArgumentParser:
    from .cli_support import ArgumentParser, refuse_options

    ap = ArgumentParser(prog="hp-play",
                                 description="Publish the topics of a rosbag2 MCAP bag (ros2 bag play's options; the "
                                             "ones marked hp: are this player's own).")
    ap.add_argument("bag", help="bag directory or .mcap file")
    ap.add_argument("-s", "--storage", default="mcap", choices=("mcap",), help="storage plugin: mcap only")
    ap.add_argument("-r", "--rate", type=float, default=1.0, help="playback speed factor (default 1)")
    ap.add_argument("--topics", nargs="+", default=(), metavar="TOPIC", help="play only these topics")
    ap.add_argument("-e", "--regex", help="play only topics whose name contains a match")
    ap.add_argument("-x", "--exclude-regex", help="do not play topics whose name contains a match")
    ap.add_argument("--remap", "-m", nargs="+", default=(), metavar="FROM:=TO", help="publish FROM's messages on TO")
    ap.add_argument("-l", "--loop", action="store_true", help="play again and again until stopped")
    ap.add_argument("--clock", type=float, nargs="?", const=40.0, default=0.0, metavar="HZ",
                    help="publish /clock at HZ (default 40) with the playback time")
    ap.add_argument("--clock-topics-all", action="store_true",
                    help="publish /clock before every message with a new log time")
    ap.add_argument("-d", "--delay", type=float, default=0.0, metavar="SECONDS",
                    help="wait this long before playing (each loop) [s]")
    ap.add_argument("--start-offset", type=float, default=0.0, metavar="SECONDS",
                    help="start this many seconds into the bag [s]")
    ap.add_argument("-p", "--start-paused", action="store_true",
                    help="start paused; ~/resume (std_srvs/srv/Trigger) starts playing")
    ap.add_argument("--wait-for-all-acked", type=int, default=10000, metavar="MS",
                    help="at the end, wait this long at most for every reliable subscriber's acknowledgements [ms] "
                         "(default 10000; an unacknowledged end is an error)")
    ap.add_argument("--disable-keyboard-controls", action="store_true",
                    help="(there are none here: accepted for ros2 bag's command lines)")
    refuse_options(ap, REFUSED_OPTIONS, "hp-play")
    hp = ap.add_argument_group("hp: this player's own options")
    hp.add_argument("--fast", action="store_true", help="as fast as the subscribers take them (ignores --rate)")
    hp.add_argument("--wait-for-subscribers", type=int, default=0, metavar="N",
                    help="before playing, wait until every topic has N subscriptions")
    hp.add_argument("--wait-timeout-s", type=float, default=10.0, help="how long to wait for them [s]")
    return ap


def play_options(argv: Sequence[str]) -> tuple[str, PlayOptions]:
    """(the bag, the PlayOptions) of a play command line (without ``--ros-args``); ValueError
    naming the option."""
    args = _parser().parse_args(list(argv))
    if args.clock and not args.clock > 0:
        raise ValueError(f"--clock {args.clock}: expected a rate > 0 Hz")
    if args.delay < 0:
        raise ValueError(f"-d/--delay {args.delay}: expected seconds >= 0")
    if args.start_offset < 0:
        raise ValueError(f"--start-offset {args.start_offset}: expected seconds >= 0")
    if not 1 <= args.wait_for_all_acked <= 3_600_000:
        raise ValueError(f"--wait-for-all-acked {args.wait_for_all_acked}: expected milliseconds in [1, 3600000]")
    if not 0 < args.rate <= 1e6:
        raise ValueError(f"-r/--rate {args.rate}: expected a factor in (0, 1000000]")
    try:
        options = PlayOptions(
            rate=args.rate, fast=args.fast, topics=tuple(args.topics), remap=parse_remaps(args.remap),
            start_offset_s=args.start_offset, loop=args.loop, clock=args.clock_topics_all, clock_hz=args.clock,
            delay_s=args.delay, start_paused=args.start_paused, regex=args.regex, exclude_regex=args.exclude_regex,
            wait_for_subscribers=args.wait_for_subscribers, wait_timeout_s=args.wait_timeout_s,
            ack_timeout_s=args.wait_for_all_acked / 1000.0)
    except ValueError as exc:
        text = str(exc)
        for name, option in (("regex = ", "-e/--regex "), ("exclude_regex = ", "-x/--exclude-regex "),
                              ("wait_for_subscribers = ", "--wait-for-subscribers "), ("clock_hz = ", "--clock ")):
            text = text.replace(name, option) if text.startswith(name) else text
        raise ValueError(text) from None
    return args.bag, options


def main(argv: Sequence[str] | None = None) -> int:
    args_in = list(sys.argv if argv is None else ["hp-play", *argv])
    try:
        bag, options = play_options(split_ros_args(args_in)[0][1:])
        reader = BagReader(bag)
    except (BagError, ValueError, OSError) as exc:
        print(f"hp-play: error: {exc}", file=sys.stderr)
        return 2

    try:
        with ros_process(args_in, "hp_player") as (node, stop):
            from rclpy.executors import SingleThreadedExecutor

            player = Player(node, reader, options, stop)
            pause_services(node, player)
            executor = SingleThreadedExecutor()
            executor.add_node(node)
            serving = threading.Thread(target=_serve, args=(executor, stop), name="player-services", daemon=True)
            serving.start()
            try:
                if options.start_paused:
                    node.get_logger().info(f"paused: call {node.get_fully_qualified_name()}/resume to play")
                result = player.play()
            finally:
                stop.set()
                serving.join(timeout=2.0)
        print(f"hp-play: published {result.total} messages on {len(result.published)} topics "
              f"({result.loops} full passes; {stop.reason or result.stopped_by})", file=sys.stderr, flush=True)
        if result.stopped_by == "no subscribers":
            print(f"hp-play: error: fewer than {options.wait_for_subscribers} subscribers within "
                  f"{options.wait_timeout_s} s", file=sys.stderr)
            return 3
        return 0
    except (BagError, TimeoutError) as exc:
        print(f"hp-play: error: {exc}", file=sys.stderr)
        return 2
    finally:
        reader.close()


def _serve(executor: Any, stop: threading.Event) -> None:
    """Spin the player's services until the play ends."""
    while not stop.is_set():
        try:
            executor.spin_once(timeout_sec=0.05)
        except Exception:  # noqa: BLE001 (the context went down at shutdown)
            return


if __name__ == "__main__":
    sys.exit(main())
