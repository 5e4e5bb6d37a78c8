"""List the topics of the running ROS graph with their types and endpoint counts.

What ``ros2 topic list -t`` shows (ros2cli is not available as wheels): a short-lived node
waits, within a bounded time, until the required topics have publishers, optionally
receives one message on each, and prints the graph. ``python -m hp_sim.nodes.graph_info
--require /heartbeat --sample /heartbeat``. Exit code 1 when a required topic did not show
up in time.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import rclpy
from rclpy.node import Node


@dataclass(frozen=True)
class TopicInfo:
    """One topic of the graph: name, type names, and how many publishers/subscribers."""

    name: str
    types: tuple[str, ...]
    publishers: int
    subscribers: int


def message_class(type_name: str) -> Any:
    """The rclpy class of ``pkg/msg/Type``."""
    package, namespace, name = type_name.split("/")
    return getattr(importlib.import_module(f"{package}.{namespace}"), name)


def snapshot(node: Node) -> list[TopicInfo]:
    """The graph's topics as this node sees them now (its own endpoints excluded)."""
    own = node.get_fully_qualified_name()
    topics = []
    for name, types in node.get_topic_names_and_types():
        pubs = [e for e in node.get_publishers_info_by_topic(name) if f"{e.node_namespace.rstrip('/')}/{e.node_name}" != own]
        subs = [e for e in node.get_subscriptions_info_by_topic(name) if f"{e.node_namespace.rstrip('/')}/{e.node_name}" != own]
        if pubs or subs:
            topics.append(TopicInfo(name, tuple(types), len(pubs), len(subs)))
    return sorted(topics, key=lambda t: t.name)


def format_topics(topics: Sequence[TopicInfo]) -> str:
    """One line per topic: name, type(s), publisher and subscriber counts."""
    if not topics:
        return "  (no topics)"
    width = max(len(t.name) for t in topics)
    type_width = max(len(", ".join(t.types)) for t in topics)
    return "\n".join(
        f"  {t.name:<{width}}  {', '.join(t.types):<{type_width}}  publishers: {t.publishers}  subscribers: {t.subscribers}"
        for t in topics
    )


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--require", action="append", default=[], metavar="TOPIC",
                        help="wait until TOPIC has a publisher (repeatable)")
    parser.add_argument("--sample", action="append", default=[], metavar="TOPIC",
                        help="receive and print one message of TOPIC (repeatable; implies --require)")
    parser.add_argument("--timeout-s", type=float, default=20.0, help="bound of every wait [s] (default 20)")
    parser.add_argument("--settle-s", type=float, default=1.0,
                        help="extra discovery time after the required topics appeared [s] (default 1)")
    parser.add_argument("--output", type=Path, help="also write the topic list to this file")
    args = parser.parse_args(argv)
    if args.timeout_s <= 0:
        parser.error(f"--timeout-s = {args.timeout_s}: must be > 0")
    required = list(dict.fromkeys(args.require + args.sample))

    rclpy.init()
    node = Node("hp_graph_info")
    samples: dict[str, Any] = {}
    try:
        deadline = time.monotonic() + args.timeout_s
        missing = required
        while missing and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.1)
            present = {t.name for t in snapshot(node) if t.publishers}
            missing = [name for name in required if name not in present]
        if missing:
            print(f"graph_info: no publisher on {', '.join(missing)} within {args.timeout_s:g} s", file=sys.stderr)
            print(format_topics(snapshot(node)), file=sys.stderr)
            return 1
        types = {t.name: t.types for t in snapshot(node)}
        for name in args.sample:
            node.create_subscription(message_class(types[name][0]), name,
                                     lambda msg, name=name: samples.setdefault(name, msg), 10)
        settle_until = time.monotonic() + args.settle_s
        while time.monotonic() < deadline and (len(samples) < len(args.sample) or time.monotonic() < settle_until):
            rclpy.spin_once(node, timeout_sec=0.1)
        topics = snapshot(node)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()

    text = format_topics(topics)
    print(text)
    if args.output is not None:
        args.output.write_text(text + "\n")
    for name in args.sample:
        if name not in samples:
            print(f"graph_info: no message on {name} within {args.timeout_s:g} s", file=sys.stderr)
            return 1
        print(f"  one message on {name}: {samples[name]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
