"""``hp-ros2``: stand-ins for the ros2cli commands a ROS user types first (ros2cli has no wheel).

Same syntax and output as ``ros2`` for what they cover (``hp-twin topic ...`` runs
``hp-ros2 topic ...``)::

    topic list [-t]                          topic names (with -t: [type])
    topic echo TOPIC [TYPE] [--once | --times N] [--field F] [--no-arr] [--truncate-length N]
                                             each message as YAML, then ---
    topic hz TOPIC [--window N]              average rate / min / max / std dev / window, every second
                                             (of the receive times, from 1 s after subscribing)
    topic bw TOPIC [--window N]              "<bandwidth>/s from N messages" and the message sizes, every second
    topic info TOPIC [-v]                    Type, Publisher count, Subscription count (-v: the endpoints)
    topic find TYPE [-c]                     the topics of that type (-c: how many)
    topic pub TOPIC TYPE [VALUES] [-r HZ] [-1 | -t N] [-w N] [-p N] [--qos-* ...]
                                             publish VALUES (YAML) at HZ; "publishing #N: <message>"
    service list [-t]                        service names (with -t: [type])
    service type SERVICE                     its type (exit 1, nothing printed, when there is no such service)
    service call SERVICE TYPE [VALUES]       VALUES: the request as YAML ("{params: {fl: {...}}}")
    param list NODE                          the node's parameter names
    param get NODE NAME                      "<Kind> value is: <value>"
    param set NODE NAME VALUE                "Set parameter successful" or "Setting parameter failed: <reason>"
    param dump NODE                          every parameter as a parameter file ({NODE: {ros__parameters: ...}})
    param load NODE FILE [--no-use-wildcard] set the file's parameters: "Set parameter NAME successful" each
    node list                                fully qualified node names
    node info NODE                           its subscribers, publishers, service servers and clients, actions
    interface show TYPE [--all-comments | --no-comments]   the definition, nested types expanded (tab-indented)

Exit codes: 0, 1 when the service or node does not answer / a parameter is refused, 2 for bad
arguments (one line: a value or request that is not YAML or does not fit its type, a message
type that does not exist or is not the topic's), 128 + the signal's number when SIGINT or
SIGTERM stops it (130, 143; quietly, as the shell reports a process a signal ended). Arguments
are checked before ROS starts. The graph is discovered for ``--spin-time`` seconds (default 2)
before listing; a node's parameter services are waited for up to 15 s. ``param load`` exits 1
when the node refused a parameter (ros2cli prints the refusal and exits 0).
"""

from __future__ import annotations

import argparse
import importlib
import math
import signal
import statistics
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

from hp_bag.cli_support import ArgumentParser, refuse_options
from hp_bag.discovery import qos_from_rclpy, rclpy_qos
from hp_bag.messages import message_class
from hp_bag.qos import QosProfile, adapt_to_offers

from .yamlmsg import TRUNCATE_LENGTH, load_yaml, message_to_dict, message_to_yaml, set_message_fields

__all__ = ["main"]

#: Parameter types of rcl_interfaces/ParameterType, as ``ros2 param get`` names them.
KINDS = {1: "Boolean", 2: "Integer", 3: "Double", 4: "String", 5: "Byte array", 6: "Boolean array", 7: "Integer array",
         8: "Double array", 9: "String array"}
VALUE_FIELDS = {1: "bool_value", 2: "integer_value", 3: "double_value", 4: "string_value", 5: "byte_array_value",
                6: "bool_array_value", 7: "integer_array_value", 8: "double_array_value", 9: "string_array_value"}


class CliError(Exception):
    """A one-line error; ``code`` is the exit code."""

    def __init__(self, text: str, code: int = 1) -> None:
        super().__init__(text)
        self.code = code


class Stopped(BaseException):
    """SIGINT or SIGTERM arrived: the command ends (exit code 128 + ``signum``)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


#: a stop signal ends a command that spins for a while (``topic hz``, ``topic bw``) within this
#: long [s]
STOP_LATENCY_S = 0.1


class StopSignals:
    """SIGINT and SIGTERM for the command: the first one is noted and ends the command at the
    next return from the executor (``check``), never inside a subscription or service callback
    the executor is running, where an exception would reach rclpy instead of ``main``; a second
    one ends it at once."""

    def __init__(self) -> None:
        self.signum: int | None = None

    def on_signal(self, signum: int, _frame: Any) -> None:
        if self.signum is not None:
            raise Stopped(signum)
        self.signum = signum

    def check(self) -> None:
        if self.signum is not None:
            raise Stopped(self.signum)


def _yaml_error(exc: yaml.YAMLError) -> str:
    """A YAML error in one line: what is wrong and where."""
    if isinstance(exc, yaml.MarkedYAMLError) and exc.problem:
        mark = exc.problem_mark
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        return f"{exc.problem}{where}"
    return " ".join(str(exc).split())


def _load_yaml_arg(what: str, text: str) -> Any:
    try:
        return load_yaml(text)
    except yaml.YAMLError as exc:
        raise CliError(f"{what} {text!r} is not YAML: {_yaml_error(exc)}", 2) from None


def _message_type(type_name: str) -> Any:
    try:
        return message_class(type_name)
    except (ImportError, AttributeError, ValueError):
        raise CliError(f"The message type '{type_name}' is invalid", 2) from None


def _service_request(a: argparse.Namespace) -> tuple[Any, Any]:
    """(service class, filled request) of ``service call``'s arguments."""
    service_type = a.service_type
    if service_type.count("/") == 1:
        service_type = service_type.replace("/", "/srv/")
    package, _, name = service_type.partition("/srv/")
    try:
        srv = getattr(importlib.import_module(f"{package}.srv"), name)
    except (ImportError, AttributeError, ValueError):
        raise CliError(f"The passed service type is invalid: {a.service_type}", 2) from None
    values = _load_yaml_arg("the request", a.values)
    try:
        return srv, set_message_fields(srv.Request(), values or {}, message_class)
    except ValueError as exc:
        raise CliError(f"Failed to populate field: {exc}", 2) from None


def parameter_value(text: str) -> Any:
    """``param set``'s VALUE as an rcl_interfaces ParameterValue, typed as ros2cli types it
    (YAML: a bool, integer, double or string, or a list of one of them; anything else is the
    text as a string); a list of integers and doubles is a double array."""
    from rcl_interfaces.msg import ParameterValue

    value = _load_yaml_arg("the value", text)
    pv = ParameterValue()
    scalars = {bool: (1, "bool_value"), int: (2, "integer_value"), float: (3, "double_value"), str: (4, "string_value")}
    if type(value) in scalars:
        pv.type = scalars[type(value)][0]
        setattr(pv, scalars[type(value)][1], value)
        return pv
    if isinstance(value, list):
        kinds = {type(v) for v in value}
        if kinds <= {bool}:
            pv.type, pv.bool_array_value = 6, value
        elif kinds <= {int}:
            pv.type, pv.integer_array_value = 7, value
        elif kinds <= {int, float}:
            pv.type, pv.double_array_value = 8, [float(v) for v in value]
        elif kinds <= {str}:
            pv.type, pv.string_array_value = 9, value
        else:
            pv.type, pv.string_value = 4, text
        return pv
    pv.type, pv.string_value = 4, text
    return pv


def prepare(a: argparse.Namespace) -> None:
    """The checks that need no ROS, before it starts: a message type, a service request, a
    parameter value (one-line CliError, exit code 2)."""
    if a.command == "topic" and a.verb == "echo" and a.message_type:
        _message_type(a.message_type)
    if a.command == "service" and a.verb == "call":
        a.srv, a.request = _service_request(a)
    if a.command == "param" and a.verb == "set":
        a.parameter_value = parameter_value(a.value)
    if a.command == "topic" and a.verb == "pub":
        a.msg_class = _message_type(a.message_type)
        values = _load_yaml_arg("the values", a.values)
        if values is not None and not isinstance(values, dict):
            raise CliError("The passed value needs to be a dictionary in YAML format", 2)
        try:
            a.message = set_message_fields(a.msg_class(), values or {}, message_class)
        except ValueError as exc:
            raise CliError(f"Failed to populate field: {exc}", 2) from None
        for name, value, low in (("-r/--rate", a.rate, None), ("-t/--times", a.times, 0), ("--qos-depth", a.qos_depth, 1),
                                 ("-p/--print", a.print, 0)):
            if (low is None and not value > 0) or (low is not None and value < low):
                raise CliError(f"{name} {value}: expected {'a rate > 0' if low is None else f'an integer >= {low}'}", 2)
        times = 1 if a.once else a.times
        wait = a.wait_matching_subscriptions if a.wait_matching_subscriptions is not None else int(times != 0)
        if wait == 0 and a.max_wait_time_secs is not None:
            raise CliError("--max-wait-time-secs option is only effective with --wait-matching-subscriptions, --once "
                           "or --times", 2)
    if a.command == "topic" and a.verb == "bw" and a.window < 1:
        raise CliError(f"--window {a.window}: expected an integer >= 1", 2)
    if a.command == "interface":
        a.lines = interface_lines(a.type, not a.no_comments, a.all_comments)
    if a.command == "param" and a.verb == "load":
        a.parameters = parameters_of_file(a.parameter_file, a.node_name, not a.no_use_wildcard)


def _parser() -> argparse.ArgumentParser:
    ap = ArgumentParser(prog="hp-ros2", description="ros2cli stand-ins: topic, service, param, node, interface.")
    ap.add_argument("--spin-time", type=float, default=2.0, help="seconds to discover the graph before listing")
    sub = ap.add_subparsers(dest="command", required=True)
    topic = sub.add_parser("topic").add_subparsers(dest="verb", required=True)
    t = topic.add_parser("list")
    t.add_argument("-t", "--show-types", action="store_true")
    t = topic.add_parser("echo")
    t.add_argument("topic_name")
    t.add_argument("message_type", nargs="?")
    t.add_argument("--once", action="store_true", help="print the first message and exit")
    t.add_argument("--times", type=int, default=0, help="print this many messages and exit (0: until Ctrl-C)")
    t.add_argument("--field", help="print only this field (a.b.c)")
    t.add_argument("--no-arr", action="store_true", help="do not print array fields")
    t.add_argument("--truncate-length", type=int, default=TRUNCATE_LENGTH)
    t.add_argument("--timeout-s", type=float, default=0.0, help="give up after this long without a message (0: never)")
    t = topic.add_parser("hz")
    t.add_argument("topic_name")
    t.add_argument("--window", "-w", type=int, default=10000)
    t.add_argument("--duration-s", type=float, default=0.0, help="stop after this long (0: until Ctrl-C)")
    t = topic.add_parser("info")
    t.add_argument("topic_name")
    t.add_argument("-v", "--verbose", action="store_true")
    t = topic.add_parser("bw")
    t.add_argument("topic")
    t.add_argument("--window", "-w", type=int, default=100, help="maximum window size, in messages (default 100)")
    t.add_argument("--duration-s", type=float, default=0.0, help="stop after this long (0: until Ctrl-C)")
    t = topic.add_parser("find")
    t.add_argument("topic_type")
    t.add_argument("-c", "--count-topics", action="store_true", help="only the number of topics")
    t.add_argument("--include-hidden-topics", action="store_true")
    t = topic.add_parser("pub")
    t.add_argument("topic_name")
    t.add_argument("message_type")
    t.add_argument("values", nargs="?", default="{}", help="the message as YAML (default: the type's defaults)")
    t.add_argument("-r", "--rate", type=float, default=1.0, help="publishing rate [Hz] (default 1)")
    t.add_argument("-p", "--print", type=int, default=1, metavar="N", help="print every N-th message (default 1)")
    once = t.add_mutually_exclusive_group()
    once.add_argument("-1", "--once", action="store_true", help="publish one message and exit")
    once.add_argument("-t", "--times", type=int, default=0, help="publish this many times and exit")
    t.add_argument("-w", "--wait-matching-subscriptions", type=int, default=None,
                   help="wait for this many matching subscriptions (default 1 with --once/--times, else 0)")
    t.add_argument("--max-wait-time-secs", type=float, default=None, help="give up waiting for them after this long")
    t.add_argument("--keep-alive", type=float, default=0.1, help="stay this long after the last message [s]")
    t.add_argument("-n", "--node-name", help="name of the publishing node")
    t.add_argument("--qos-depth", type=int, default=10)
    t.add_argument("--qos-history", choices=("keep_last", "keep_all"), default="keep_last")
    t.add_argument("--qos-reliability", choices=("reliable", "best_effort"), default="reliable")
    t.add_argument("--qos-durability", choices=("volatile", "transient_local"), default="volatile")
    refuse_options(t, {("--stdin",): "reading the values from standard input",
                       ("--qos-profile",): "a named QoS preset (give --qos-reliability and the others)",
                       ("--qos-liveliness",): "a liveliness policy",
                       ("--qos-liveliness-lease-duration-seconds",): "a liveliness lease"}, "hp-ros2 topic pub")
    service = sub.add_parser("service").add_subparsers(dest="verb", required=True)
    s = service.add_parser("list")
    s.add_argument("-t", "--show-types", action="store_true")
    s = service.add_parser("type")
    s.add_argument("service_name")
    s = service.add_parser("call")
    s.add_argument("service_name")
    s.add_argument("service_type")
    s.add_argument("values", nargs="?", default="{}")
    s.add_argument("--timeout-s", type=float, default=30.0)
    param = sub.add_parser("param").add_subparsers(dest="verb", required=True)
    p = param.add_parser("list")
    p.add_argument("node_name")
    p = param.add_parser("get")
    p.add_argument("node_name")
    p.add_argument("parameter_name")
    p = param.add_parser("set")
    p.add_argument("node_name")
    p.add_argument("parameter_name")
    p.add_argument("value")
    p = param.add_parser("dump")
    p.add_argument("node_name")
    p.add_argument("--timeout", type=int, default=15, metavar="N", help="wait N s for the node (default 15)")
    p.add_argument("--include-hidden-nodes", action="store_true")
    p = param.add_parser("load")
    p.add_argument("node_name")
    p.add_argument("parameter_file")
    p.add_argument("--no-use-wildcard", action="store_true", help="do not load the '/**' section")
    p.add_argument("--timeout", type=int, default=15, metavar="N", help="wait N s for the node (default 15)")
    p.add_argument("--include-hidden-nodes", action="store_true")
    node = sub.add_parser("node").add_subparsers(dest="verb", required=True)
    node.add_parser("list")
    n = node.add_parser("info")
    n.add_argument("node_name")
    n.add_argument("--include-hidden", action="store_true")
    interface = sub.add_parser("interface").add_subparsers(dest="verb", required=True)
    i = interface.add_parser("show")
    i.add_argument("type")
    comments = i.add_mutually_exclusive_group()
    comments.add_argument("--all-comments", action="store_true", help="also the nested definitions' comments")
    comments.add_argument("--no-comments", action="store_true", help="no comments or blank lines")
    return ap


class Graph:
    """One rclpy node that looks at the graph and talks to it (on ``context``, else on rclpy's
    default context, initialised here)."""

    def __init__(self, spin_time_s: float, context: Any = None, node_name: str | None = None,
                 signals: StopSignals | None = None) -> None:
        import rclpy
        from rclpy.experimental import EventsExecutor
        from rclpy.signals import SignalHandlerOptions

        self._own_context = context is None
        if context is None:
            rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)  # main's handlers end the command
        self.node = rclpy.create_node(node_name or f"hp_ros2_{int(time.time() * 1000) % 10**9}", context=context,
                                      start_parameter_services=False)
        # (the executor of the twin's nodes: a SingleThreadedExecutor handles one message per
        # spin_once, a few ms each on a loaded machine, too few for `topic hz` of a 1 kHz topic)
        self.executor = EventsExecutor(context=context)
        self.executor.add_node(self.node)
        self.spin_time_s = spin_time_s
        self.signals = signals or StopSignals()

    def spin_once(self, timeout_s: float) -> None:
        """One turn of the executor; a stop signal that came meanwhile ends the command here."""
        self.executor.spin_once(timeout_sec=timeout_s)
        self.signals.check()

    def spin_for(self, future: Any, timeout_s: float) -> None:
        """The executor until ``future`` is done or ``timeout_s`` has passed (many messages in one
        call: one message per ``spin_once`` waits a scheduler tick on a busy machine); a stop
        signal ends the command within ``STOP_LATENCY_S``."""
        self.executor.spin_until_future_complete(future, timeout_sec=min(STOP_LATENCY_S, max(0.0, timeout_s)))
        self.signals.check()

    def settle(self) -> None:
        self.spin(self.spin_time_s)

    def spin(self, seconds: float) -> None:
        self.signals.check()
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.spin_once(min(0.05, max(0.0, end - time.monotonic())))

    def wait(self, future: Any, timeout_s: float, what: str) -> Any:
        end = time.monotonic() + timeout_s
        while not future.done():
            if time.monotonic() > end:
                raise CliError(f"{what}: no answer within {timeout_s:g} s")
            self.spin_once(0.05)
        return future.result()

    def close(self) -> None:
        import rclpy

        self.executor.remove_node(self.node)
        self.node.destroy_node()
        if self._own_context:
            rclpy.try_shutdown()
        else:
            self.executor.shutdown()


def _check_type(g: Graph, topic: str, given: str) -> None:
    """CliError (2) when ``topic`` has publishers and none of type ``given`` (a subscription of
    another type would never match and never print)."""
    types = sorted({info.topic_type for info in g.node.get_publishers_info_by_topic(topic)})
    if types and given not in types:
        raise CliError(f"topic {topic} has type {', '.join(types)}, not {given}", 2)


def _type_of(g: Graph, topic: str, given: str | None, wait_s: float) -> str:
    end = time.monotonic() + wait_s
    warned = False
    while True:
        types = dict(g.node.get_topic_names_and_types()).get(topic)
        if given:
            _check_type(g, topic, given)
            return given
        if types:
            if len(types) > 1:
                raise CliError(f"topic {topic} has several types ({', '.join(types)}): give one", 2)
            return str(types[0])
        if not warned:
            print(f"WARNING: topic [{topic}] does not appear to be published yet", file=sys.stderr, flush=True)
            warned = True
        if wait_s and time.monotonic() > end:
            raise CliError(f"topic {topic}: no publisher within {wait_s:g} s")
        g.spin(0.1)


def _subscribe(g: Graph, topic: str, type_name: str, callback: Any, raw: bool = False) -> Any:
    offers = [qos_from_rclpy(i.qos_profile) for i in g.node.get_publishers_info_by_topic(topic)]
    adapted = adapt_to_offers(offers, 100)
    qos = QosProfile(history="keep_last", depth=1000, reliability=adapted.reliability, durability=adapted.durability)
    return g.node.create_subscription(message_class(type_name), topic, callback, rclpy_qos(qos), raw=raw)


def _field(value: Any, path: str | None) -> Any:
    for part in (path or "").split(".") if path else []:
        if not isinstance(value, dict) or part not in value:
            raise CliError(f"--field {path}: no field {part!r} here", 2)
        value = value[part]
    return value


def topic_echo(g: Graph, a: argparse.Namespace) -> int:
    type_name = _type_of(g, a.topic_name, a.message_type, a.timeout_s)
    want = 1 if a.once else a.times
    got: list[Any] = []
    _subscribe(g, a.topic_name, type_name, got.append)
    printed, last = 0, time.monotonic()
    checked = last
    while want == 0 or printed < want:
        g.spin_once(0.05)
        if a.message_type and not printed and time.monotonic() - checked > 0.5:  # a publisher of another type
            checked = time.monotonic()
            _check_type(g, a.topic_name, type_name)
        while got and (want == 0 or printed < want):
            msg = got.pop(0)
            truncate = a.truncate_length if a.truncate_length > 0 else None
            d = _field(message_to_dict(msg, truncate), a.field)
            if a.no_arr and isinstance(d, dict):
                d = {k: v for k, v in d.items() if not isinstance(v, list)}
            text = message_to_yaml(msg, truncate) if a.field is None and not a.no_arr else yaml.dump(
                d, allow_unicode=True, width=sys.maxsize, default_flow_style=False, sort_keys=False)
            sys.stdout.write(text + "---\n")
            sys.stdout.flush()
            printed, last = printed + 1, time.monotonic()
        if a.timeout_s and time.monotonic() - last > a.timeout_s:
            raise CliError(f"topic {a.topic_name}: no message within {a.timeout_s:g} s")
    return 0


#: ``topic hz`` counts the messages taken from this long after it subscribed [s]: the first
#: spin takes the messages that queued up while the process got going in one burst, and their
#: receive times would tell a rate the topic never had.
HZ_WARMUP_S = 1.0


def hz_lines(stamps: Sequence[float]) -> str:
    """``ros2 topic hz``'s report of receive times ``stamps`` [s] (at least two)."""
    periods = [b - a for a, b in zip(stamps, stamps[1:])]
    mean = sum(periods) / len(periods)
    std = statistics.pstdev(periods) if len(periods) > 1 else 0.0
    rate = 1.0 / mean if mean > 0 else math.inf
    return (f"average rate: {rate:.3f}\n\tmin: {min(periods):.3f}s max: {max(periods):.3f}s std dev: {std:.5f}s "
            f"window: {len(stamps)}")


def topic_hz(g: Graph, a: argparse.Namespace) -> int:
    type_name = _type_of(g, a.topic_name, None, 0.0)
    stamps: list[float] = []
    counted_from = time.monotonic() + HZ_WARMUP_S

    def on_message(_: bytes) -> None:
        now = time.monotonic()
        if now < counted_from:
            return
        stamps.append(now)
        if len(stamps) > a.window + 1:
            del stamps[0]

    _subscribe(g, a.topic_name, type_name, on_message, raw=True)
    from rclpy.task import Future

    never: Any = Future()
    begin = time.monotonic()
    next_print = counted_from + 1.0
    while not a.duration_s or time.monotonic() < begin + a.duration_s:
        g.spin_for(never, next_print - time.monotonic())
        if time.monotonic() >= next_print:
            next_print += 1.0
            print(hz_lines(stamps) if len(stamps) > 2 else "no new messages", flush=True)
    return 0


def topic_info(g: Graph, a: argparse.Namespace) -> int:
    types = dict(g.node.get_topic_names_and_types()).get(a.topic_name)
    if not types:
        raise CliError(f"Unknown topic '{a.topic_name}'")
    pubs = g.node.get_publishers_info_by_topic(a.topic_name)
    subs = g.node.get_subscriptions_info_by_topic(a.topic_name)
    print(f"Type: {', '.join(types)}")
    print(f"Publisher count: {len(pubs)}")
    if a.verbose:
        for info in pubs:
            print(_endpoint(info))
    print(f"Subscription count: {len(subs)}")
    if a.verbose:
        for info in subs:
            print(_endpoint(info))
    return 0


def _endpoint(info: Any) -> str:
    q = qos_from_rclpy(info.qos_profile)
    return (f"\nNode name: {info.node_name}\nNode namespace: {info.node_namespace}\nTopic type: {info.topic_type}\n"
            f"Endpoint type: {info.endpoint_type.name}\nQoS profile:\n  Reliability: {q.reliability.upper()}\n"
            f"  History (Depth): {q.history.upper()} ({q.depth})\n  Durability: {q.durability.upper()}")


def service_call(g: Graph, a: argparse.Namespace) -> int:
    request = a.request
    client: Any = g.node.create_client(a.srv, a.service_name)
    end = time.monotonic() + a.timeout_s
    if not client.service_is_ready():
        print("waiting for service to become available...", flush=True)
    while not client.service_is_ready():
        if time.monotonic() > end:
            raise CliError(f"service {a.service_name}: not available within {a.timeout_s:g} s")
        g.spin(0.1)
    print(f"requester: making request: {request}\n", flush=True)
    response = g.wait(client.call_async(request), a.timeout_s, f"service {a.service_name}")
    print(f"response:\n{response}\n")
    return 0


def _param_client(g: Graph, node_name: str, service: str, srv: Any) -> Any:
    name = node_name if node_name.startswith("/") else f"/{node_name}"
    client: Any = g.node.create_client(srv, f"{name}/{service}")
    end = time.monotonic() + max(15.0, g.spin_time_s)
    while not client.service_is_ready():
        if time.monotonic() > end:
            raise CliError(f"Node not found: {name}")
        g.spin(0.1)
    return client


def _value(value: Any) -> Any:
    v = getattr(value, VALUE_FIELDS[value.type])
    return list(v) if value.type >= 5 else v


def param_command(g: Graph, a: argparse.Namespace) -> int:
    from rcl_interfaces.msg import Parameter
    from rcl_interfaces.srv import GetParameters, ListParameters, SetParameters

    if a.verb == "list":
        client = _param_client(g, a.node_name, "list_parameters", ListParameters)
        result = g.wait(client.call_async(ListParameters.Request()), 10.0, "list_parameters").result
        for name in sorted(result.names):
            print(f"  {name}")
        return 0
    if a.verb == "get":
        client = _param_client(g, a.node_name, "get_parameters", GetParameters)
        values = g.wait(client.call_async(GetParameters.Request(names=[a.parameter_name])), 10.0, "get_parameters").values
        if not values or values[0].type == 0:
            print("Parameter not set.")
            return 1
        print(f"{KINDS[values[0].type]} value is: {_value(values[0])}")
        return 0
    client = _param_client(g, a.node_name, "set_parameters", SetParameters)
    request = SetParameters.Request(parameters=[Parameter(name=a.parameter_name, value=a.parameter_value)])
    result = g.wait(client.call_async(request), 10.0, "set_parameters").results[0]
    if result.successful:
        print("Set parameter successful")
        return 0
    print(f"Setting parameter failed: {result.reason}" if result.reason else "Setting parameter failed")
    return 1


def _hidden(name: str) -> bool:
    """ros2cli's rule: a name with a part starting with '_' is hidden."""
    return any(part.startswith("_") for part in name.split("/"))


# ----------------------------------------------------------------------------- topic pub, bw, find

def topic_pub(g: Graph, a: argparse.Namespace) -> int:
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    qos = QoSProfile(depth=a.qos_depth, history=HistoryPolicy[a.qos_history.upper()],
                     reliability=ReliabilityPolicy[a.qos_reliability.upper()],
                     durability=DurabilityPolicy[a.qos_durability.upper()])
    pub = g.node.create_publisher(a.msg_class, a.topic_name, qos)
    times = 1 if a.once else a.times
    wait = a.wait_matching_subscriptions if a.wait_matching_subscriptions is not None else int(times != 0)
    began, told = time.monotonic(), -1
    while pub.get_subscription_count() < wait:
        waited = time.monotonic() - began
        if int(waited) != told:
            told = int(waited)
            print(f"Waiting for at least {wait} matching subscription(s)...", flush=True)
        if a.max_wait_time_secs is not None and waited >= a.max_wait_time_secs:
            raise CliError(f"Timed out waiting for subscribers: Expected {wait} subscribers but only got "
                           f"{pub.get_subscription_count()} subscribers")
        g.spin(0.1)
    print("publisher: beginning loop", flush=True)
    period, count = 1.0 / a.rate, 0
    due = time.monotonic()
    while times == 0 or count < times:
        g.spin(max(0.0, due - time.monotonic()))
        pub.publish(a.message)
        count += 1
        if a.print and count % a.print == 0:
            print(f"publishing #{count}: {a.message!r}\n", flush=True)
        due += period
    g.spin(a.keep_alive)  # the last messages reach the wire
    return 0


def bw_line(times_s: Sequence[float], sizes: Sequence[int], now_s: float) -> str | None:
    """``ros2 topic bw``'s report of the messages of the window (receive times [s], sizes
    [bytes]) at ``now_s``; None with fewer than two messages."""
    if len(times_s) < 2 or now_s <= times_s[0]:
        return None
    total = sum(sizes)
    rate, mean = total / (now_s - times_s[0]), total / len(sizes)

    def unit(value: float) -> str:
        if rate < 1000:
            return f"{value:.0f} B"
        if rate < 1_000_000:
            return f"{value / 1000:.2f} KB"
        return f"{value / 1000 / 1000:.2f} MB"

    return (f"{unit(rate)}/s from {len(sizes)} messages\n\tMessage size mean: {unit(mean)} min: {unit(min(sizes))} "
            f"max: {unit(max(sizes))}")


def topic_bw(g: Graph, a: argparse.Namespace) -> int:
    type_name = _type_of(g, a.topic, None, 0.0)
    times: list[float] = []
    sizes: list[int] = []

    def on_message(data: bytes) -> None:
        times.append(time.monotonic())
        sizes.append(len(data))
        if len(times) > a.window:
            del times[0], sizes[0]

    _subscribe(g, a.topic, type_name, on_message, raw=True)
    print(f"Subscribed to [{a.topic}]", flush=True)
    from rclpy.task import Future

    never: Any = Future()
    begin = time.monotonic()
    next_print = begin + 1.0
    while not a.duration_s or time.monotonic() < begin + a.duration_s:
        g.spin_for(never, next_print - time.monotonic())
        if time.monotonic() >= next_print:
            next_print += 1.0
            line = bw_line(times, sizes, time.monotonic())
            if line is not None:
                print(line, flush=True)
    return 0


def topic_find(g: Graph, a: argparse.Namespace) -> int:
    found = [name for name, types in g.node.get_topic_names_and_types()
             if a.topic_type in types and (a.include_hidden_topics or not _hidden(name))]
    if a.count_topics:
        print(len(found))
    else:
        for name in found:
            print(name)
    return 0


# ----------------------------------------------------------------------------- interface show

def _interface_file(type_name: str) -> tuple[str, str, Path]:
    parts = type_name.split("/")
    if len(parts) != 3:
        raise CliError(f"Invalid name '{type_name}'. Expected three parts separated by '/'", 2)
    package, kind, name = parts
    if kind not in ("msg", "srv", "action"):
        raise CliError(f"Invalid name '{type_name}': the middle part is msg, srv or action", 2)
    try:
        from ament_index_python.packages import get_package_share_directory

        path = Path(get_package_share_directory(package)) / kind / f"{name}.{kind}"
    except (ImportError, LookupError, ValueError, OSError):
        raise CliError(f"Unknown package '{package}'", 2) from None
    if not path.is_file():
        raise CliError(f"Could not find the interface '{path}'", 2)
    return package, name, path


def interface_lines(type_name: str, show_comments: bool = True, nested_comments: bool = False,
                    indent: int = 0) -> list[str]:
    """``ros2 interface show``'s lines: the definition file's lines (comments and blank lines
    unless hidden), each nested message type's definition after its field, one tab deeper."""
    from rosidl_adapter.parser import (
        ACTION_REQUEST_RESPONSE_SEPARATOR,
        SERVICE_REQUEST_RESPONSE_SEPARATOR,
        parse_message_string,
    )

    package, name, path = _interface_file(type_name)
    out: list[str] = []
    for raw in path.read_text(encoding="utf-8").splitlines():
        text = raw.rstrip()
        spec = None
        if text not in (SERVICE_REQUEST_RESPONSE_SEPARATOR, ACTION_REQUEST_RESPONSE_SEPARATOR):
            spec = parse_message_string(pkg_name=package, msg_name=name, message_string=text)
        field = spec.fields[0] if spec is not None and spec.fields else None
        constant = spec.constants[0] if spec is not None and spec.constants else None
        trailing = (field.annotations.get("comment") if field is not None
                    else constant.annotations.get("comment") if constant is not None else None)
        if not show_comments:
            if not text or (spec is not None and spec.annotations.get("comment") and field is None and constant is None):
                continue
            if trailing:
                text = text[:text.find(trailing[0]) - 1].strip()
        out.append("\t" * indent + text if text else "")
        if field is not None and "/" in str(field.type):
            nested = str(field.type)
            nested = nested[:nested.find("[")] if field.type.is_array else nested
            out += interface_lines(nested.replace("/", "/msg/"), nested_comments, nested_comments, indent + 1)
    return out


# ----------------------------------------------------------------------------- service type, node info

def service_type(g: Graph, a: argparse.Namespace) -> int:
    for name, types in g.node.get_service_names_and_types():
        if name == a.service_name:
            for t in types:
                print(t)
            return 0
    return 1


def _names_and_types(items: Any, hidden: bool) -> list[str]:
    return [f"    {n}: {', '.join(t)}" for n, t in sorted(items) if hidden or not _hidden(n)]


def node_info(g: Graph, a: argparse.Namespace) -> int:
    from rclpy.action import get_action_client_names_and_types_by_node, get_action_server_names_and_types_by_node

    full = [f"{ns.rstrip('/')}/{n}" for n, ns in g.node.get_node_names_and_namespaces()
            if a.include_hidden or not n.startswith("_")]
    count = full.count(a.node_name)
    if count == 0:
        raise CliError(f"Unable to find node '{a.node_name}'")
    if count > 1:
        print(f'There are {count} nodes in the graph with the exact name "{a.node_name}". You are seeing '
              "information about only one of them.", file=sys.stderr)
    namespace, _, name = a.node_name.rpartition("/")
    namespace = namespace or "/"
    node = g.node
    sections = (("Subscribers", node.get_subscriber_names_and_types_by_node(name, namespace)),
                ("Publishers", node.get_publisher_names_and_types_by_node(name, namespace)),
                ("Service Servers", node.get_service_names_and_types_by_node(name, namespace)),
                ("Service Clients", node.get_client_names_and_types_by_node(name, namespace)),
                ("Action Servers", get_action_server_names_and_types_by_node(node, name, namespace)),
                ("Action Clients", get_action_client_names_and_types_by_node(node, name, namespace)))
    print(a.node_name)
    for title, items in sections:
        print(f"  {title}:")
        print("\n".join(_names_and_types(items, a.include_hidden)))
    return 0


# ----------------------------------------------------------------------------- param dump, load

def dump_text(node_name: str, values: dict[str, Any]) -> str:
    """``ros2 param dump``'s YAML: ``{node: {ros__parameters: ...}}``, dotted names nested."""
    tree: dict[str, Any] = {}
    for name in sorted(values):
        here = tree
        *parents, leaf = name.split(".")
        for part in parents:
            here = here.setdefault(part, {})
        here[leaf] = values[name]
    return yaml.dump({node_name: {"ros__parameters": tree}}, default_flow_style=False)


def parameters_of_file(path: str, node_name: str, use_wildcard: bool) -> list[Any]:
    """The rcl_interfaces Parameters a parameter file sets on ``node_name`` (checked before ROS starts)."""
    from rclpy.parameter import parameter_dict_from_yaml_file

    name = node_name if node_name.startswith("/") else f"/{node_name}"
    if not Path(path).is_file():
        raise CliError(f"parameter file {path}: no such file", 2)
    try:
        return list(parameter_dict_from_yaml_file(path, use_wildcard, target_nodes=[name]).values())
    except (RuntimeError, ValueError, TypeError, yaml.YAMLError) as exc:
        raise CliError(f"parameter file {path}: {' '.join(str(exc).split())}", 2) from None


def _wait_for_node(g: Graph, node_name: str, timeout_s: float, hidden: bool) -> str:
    name = node_name if node_name.startswith("/") else f"/{node_name}"
    end = time.monotonic() + timeout_s
    while True:
        nodes = {f"{ns.rstrip('/')}/{n}" for n, ns in g.node.get_node_names_and_namespaces()
                 if hidden or not n.startswith("_")}
        if name in nodes:
            return name
        if time.monotonic() > end:
            raise CliError("Node not found")
        g.spin(0.1)


def param_dump(g: Graph, a: argparse.Namespace) -> int:
    from rcl_interfaces.srv import GetParameters, ListParameters

    name = _wait_for_node(g, a.node_name, a.timeout, a.include_hidden_nodes)
    client = _param_client(g, name, "list_parameters", ListParameters)
    names = sorted(g.wait(client.call_async(ListParameters.Request()), 10.0, "list_parameters").result.names)
    client = _param_client(g, name, "get_parameters", GetParameters)
    values = g.wait(client.call_async(GetParameters.Request(names=names)), 10.0, "get_parameters").values
    print(dump_text(name, {n: _value(v) for n, v in zip(names, values)}))
    return 0


def param_load(g: Graph, a: argparse.Namespace) -> int:
    from rcl_interfaces.srv import SetParameters

    name = _wait_for_node(g, a.node_name, a.timeout, a.include_hidden_nodes)
    client = _param_client(g, name, "set_parameters", SetParameters)
    results = g.wait(client.call_async(SetParameters.Request(parameters=a.parameters)), 10.0, "set_parameters").results
    failed = 0
    for parameter, result in zip(a.parameters, results):
        if result.successful:
            print(f"Set parameter {parameter.name} successful" + (f": {result.reason}" if result.reason else ""))
        else:
            failed += 1
            print(f"Set parameter {parameter.name} failed" + (f": {result.reason}" if result.reason else ""),
                  file=sys.stderr)
    return 1 if failed else 0


def run(a: argparse.Namespace, context: Any = None, signals: StopSignals | None = None) -> int:
    if a.command == "interface":
        print("\n".join(a.lines))
        return 0
    g = Graph(a.spin_time, context, getattr(a, "node_name", None) if a.verb == "pub" else None, signals)
    try:
        if a.command == "topic" and a.verb == "echo":
            return topic_echo(g, a)
        if a.command == "topic" and a.verb == "hz":
            return topic_hz(g, a)
        if a.command == "topic" and a.verb == "bw":
            return topic_bw(g, a)
        if a.command == "topic" and a.verb == "pub":
            return topic_pub(g, a)
        if a.command == "param" and a.verb == "dump":
            return param_dump(g, a)
        if a.command == "param" and a.verb == "load":
            return param_load(g, a)
        g.settle()
        if a.command == "topic" and a.verb == "find":
            return topic_find(g, a)
        if a.command == "service" and a.verb == "type":
            return service_type(g, a)
        if a.command == "node" and a.verb == "info":
            return node_info(g, a)
        if a.command == "topic" and a.verb == "list":
            for name, types in sorted(g.node.get_topic_names_and_types()):
                print(f"{name} [{', '.join(types)}]" if a.show_types else name)
            return 0
        if a.command == "topic":
            return topic_info(g, a)
        if a.command == "service" and a.verb == "list":
            for name, types in sorted(g.node.get_service_names_and_types()):
                print(f"{name} [{', '.join(types)}]" if a.show_types else name)
            return 0
        if a.command == "service":
            return service_call(g, a)
        if a.command == "param":
            return param_command(g, a)
        own = g.node.get_fully_qualified_name()
        names = {f"{ns.rstrip('/')}/{n}" for n, ns in g.node.get_node_names_and_namespaces()} - {own}
        for name in sorted(names):
            print(name)
        return 0
    finally:
        g.close()


def main(argv: Sequence[str] | None = None, context: Any = None) -> int:
    """The command line ``argv``; ``context``: an rclpy context to run on (default: rclpy's
    own, initialised and shut down here)."""
    args = _parser().parse_args(list(sys.argv[1:] if argv is None else argv))
    signals = StopSignals()
    main_thread = threading.current_thread() is threading.main_thread()  # (signal handlers can only be set there)
    previous = ({sig: signal.signal(sig, signals.on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
                if main_thread else {})
    try:
        prepare(args)
        return run(args, context, signals)
    except CliError as exc:
        print(f"hp-ros2: {exc}", file=sys.stderr)
        return exc.code
    except Stopped as stop:
        return 128 + stop.signum
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


if __name__ == "__main__":
    sys.exit(main())
