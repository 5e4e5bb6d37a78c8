"""Player node (``hp-play``): publish a bag's topics again, with their recorded QoS.

* Timing: message k goes out at ``t0 + (log_time_k - log_time_start) / rate`` (wall
  clock), or with ``--fast`` as fast as the subscribers take them: publishers are then
  reliable and keep-all, so DDS resends until every reliable keep-all subscriber has every
  message (a keep-last subscriber needs a queue deep enough for the burst). Before it
  exits at the end of the log, the player waits (bounded) for the reliable subscribers'
  acknowledgements, so nothing is still in flight when it stops.
* QoS: each topic is offered with what its publishers offered when recorded (reliability,
  durability; history keep-last with the recorded depth, at least 10).
* ``--clock``: publish ``/clock`` (rosgraph_msgs/Clock) = the log time of each message just
  before it (once per distinct time), so that nodes with ``use_sim_time`` follow the log; a
  recorded ``/clock`` topic is then not replayed.
* ``--topics`` selects, ``--remap FROM:=TO`` renames, ``--start-offset-s`` skips the first
  seconds of the log, ``--loop`` repeats until stopped, ``--wait-for-subscribers N`` waits
  (bounded by ``--wait-timeout-s``) until every publisher has N matched subscriptions.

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
    clock: bool = False
    wait_for_subscribers: int = 0
    wait_timeout_s: float = 10.0
    ack_timeout_s: float = 10.0

    def __post_init__(self) -> None:
        if not (self.rate > 0 and self.rate <= 1e6):
            raise ValueError(f"rate = {self.rate!r}: expected a factor in (0, 1e6]")
        if not self.start_offset_s >= 0:
            raise ValueError(f"start_offset_s = {self.start_offset_s!r}: expected >= 0 s")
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
        remap = dict(options.remap)
        chosen = list(options.topics) or list(reader.topics)
        unknown = [t for t in chosen if t not in reader.topics]
        if unknown:
            raise BagError(f"{reader.path}: no topic {', '.join(unknown)} to play (recorded: {', '.join(sorted(reader.topics))})")
        if options.clock and "/clock" in chosen and "/clock" not in remap:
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
        if options.clock:
            from rclpy.qos import QoSProfile
            from rosgraph_msgs.msg import Clock

            self._clock_pub = node.create_publisher(Clock, "/clock", QoSProfile(depth=100))
            self._clock_msg = Clock()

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
        start_ns = self.reader.start_ns + int(round(opts.start_offset_s * 1e9))
        while True:
            t0 = time.monotonic()
            last_clock = None
            for msg in self.reader.messages(self._topics):
                if self.stop.is_set():
                    result.stopped_by = "stopped"
                    return result
                if msg.log_time_ns < start_ns:
                    continue
                if not opts.fast:
                    due = t0 + (msg.log_time_ns - start_ns) / 1e9 / opts.rate
                    delay = due - time.monotonic()
                    if delay > 0 and self.stop.wait(delay):
                        result.stopped_by = "stopped"
                        return result
                if self._clock_pub is not None and msg.log_time_ns != last_clock:
                    self._publish_clock(msg.log_time_ns)
                    last_clock = msg.log_time_ns
                self._publishers[msg.topic].publish(msg.data)
                result.published[self._names[msg.topic]] += 1
            result.loops += 1
            if not opts.loop:
                self._wait_acked()  # reliable subscribers have everything before we exit
                return result


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="hp-play", description="Publish the topics of a rosbag2 MCAP bag.")
    ap.add_argument("bag", help="bag directory or .mcap file")
    ap.add_argument("-r", "--rate", type=float, default=1.0, help="playback speed factor (default 1)")
    ap.add_argument("--fast", action="store_true", help="as fast as the subscribers take them (ignores --rate)")
    ap.add_argument("--topics", nargs="+", default=(), metavar="TOPIC", help="play only these topics")
    ap.add_argument("--remap", nargs="+", default=(), metavar="FROM:=TO", help="publish FROM's messages on TO")
    ap.add_argument("--start-offset-s", type=float, default=0.0, help="skip this much of the log's start")
    ap.add_argument("-l", "--loop", action="store_true", help="play again and again until stopped")
    ap.add_argument("--clock", action="store_true", help="publish /clock from the log times")
    ap.add_argument("--wait-for-subscribers", type=int, default=0, metavar="N",
                    help="before playing, wait until every topic has N subscriptions")
    ap.add_argument("--wait-timeout-s", type=float, default=10.0, help="how long to wait for them")
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    args_in = list(sys.argv if argv is None else ["hp-play", *argv])
    try:
        args = _parser().parse_args(split_ros_args(args_in)[0][1:])
        options = PlayOptions(
            rate=args.rate, fast=args.fast, topics=tuple(args.topics), remap=parse_remaps(args.remap),
            start_offset_s=args.start_offset_s, loop=args.loop, clock=args.clock,
            wait_for_subscribers=args.wait_for_subscribers, wait_timeout_s=args.wait_timeout_s,
        )
        reader = BagReader(args.bag)
    except (BagError, ValueError, OSError) as exc:
        print(f"hp-play: error: {exc}", file=sys.stderr)
        return 2

    try:
        with ros_process(args_in, "hp_player") as (node, stop):
            result = Player(node, reader, options, stop).play()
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


if __name__ == "__main__":
    sys.exit(main())
