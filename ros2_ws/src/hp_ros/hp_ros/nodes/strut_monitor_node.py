"""Strut-monitor node: a truck's struts and its haul road, estimated live from its telemetry.

``ros2 run hp_ros strut_monitor --ros-args -p speed_m_s:=10.0 [-p telemetry_map:=stack.yaml]``

Subscribes (raw bytes, no work in the callbacks) to the telemetry topics of the default
convention (relative names, so ``-r __ns:=/truck_01`` watches that truck) or of a
``telemetry_map`` YAML (relative or absolute names). Every ``update_period_s`` the pending samples
are decoded and :class:`hp_ident.monitor.StrutMonitor` estimates, over the newest
``window_s``, each corner's static pressure and load, p_a V_a and orifice diameter with their
standard errors, the sprung mass and payload, and each strut's health (hysteresis: a level is
raised or cleared after ``confirm_updates`` updates). That work runs in a worker thread,
never in the executor's; with ``speed_m_s`` > 0 the road's ISO 8608 roughness is estimated
every ``roughness_period_s`` in a second one.

Publishes ``strut_health`` (hp_msgs/StrutHealth, latched) and ``/diagnostics``: one status per
strut, ``hp_twin/<truck>/struts/<corner>`` with hardware_id ``strut_<corner>`` (OK / WARN / ERROR
with the estimates as evidence, STALE while no fresh estimate exists),
``hp_twin/<truck>/telemetry/signals`` (WARN naming each silent topic and its age; the counts of
dropped, non-finite, out-of-range samples and clock jumps; for a silent topic also how many
publishers the graph lists and how many this monitor's subscription matched) and
``hp_twin/<truck>/telemetry/road_roughness``. A topic that the graph gives a publisher but that
sent nothing for ``resubscribe_after_s`` is subscribed anew (counted, logged): a subscription
can stay deaf to a publisher that other subscriptions of the same topic hear. Every parameter
is read-only: a monitor is restarted to be changed.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import threading
from collections.abc import Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.serialization import deserialize_message

from hp_bag.messages import message_class
from hp_ident.identify import roughness_of
from hp_ident.logs import signal_columns
from hp_ident.monitor import MonitorEstimate, MonitorOptions, StrutMonitor, strut_statuses
from hp_ident.telemetry_map import SignalSpec, TelemetryMap
from hp_msgs.msg import StrutHealth
from hp_sim.config import VEHICLE_PRESETS
from hp_sim.csvtable import check_readable_file
from hp_sim.roughness import RoughnessEstimate
from hp_sim.status import OK, STALE, WARN, Status

from ..convert import design_from_parameters, strut_health_msg
from ..diagnostics import PublishCounter, strut_hardware_id, truck_path
from ..params import CONFIG_SPEC, ParameterSpec, declare, refuse_unknown, truck_config
from ..qos import latched_qos, stream_qos
from ..runtime import run_node
from ..twin_node import TwinNode
from .simulator_node import design_specs

_DEFAULTS = MonitorOptions()

PARAMETERS = (
    ParameterSpec.local("vehicle_preset", "paper", "Vehicle preset of the nominal truck", choices=VEHICLE_PRESETS,
                        read_only=True),
    CONFIG_SPEC,
    ParameterSpec.local("telemetry_map", "", "Telemetry map YAML of the truck's stack ('' = the default convention; "
                        "relative topics resolve in the node's namespace)", read_only=True),
    ParameterSpec.local("window_s", _DEFAULTS.window_s, "Window of each estimate", "s", 2.0, 600.0, read_only=True),
    ParameterSpec.local("min_window_s", _DEFAULTS.min_window_s, "Shortest data span that gives an estimate", "s", 2.0,
                        600.0, read_only=True),
    ParameterSpec.local("update_period_s", 1.0, "How often the estimate is updated", "s", 0.1, 60.0, read_only=True),
    ParameterSpec.local("stale_after_s", _DEFAULTS.stale_after_s, "A topic silent for longer is reported stale", "s",
                        0.1, 600.0, read_only=True),
    ParameterSpec.local("gap_s", _DEFAULTS.gap_s, "A longer silence in a signal's stamps starts a new window", "s",
                        0.01, 60.0, read_only=True),
    ParameterSpec.local("warn_fraction", _DEFAULTS.warn_fraction, "Low gas charge WARN: p_a V_a below nominal by",
                        "", 0.01, 0.99, read_only=True),
    ParameterSpec.local("error_fraction", _DEFAULTS.error_fraction, "Low gas charge ERROR: p_a V_a below nominal by",
                        "", 0.01, 0.99, read_only=True),
    ParameterSpec.local("orifice_warn_fraction", _DEFAULTS.orifice_warn_fraction,
                        "Orifice WARN: D_d off nominal by", "", 0.01, 0.99, read_only=True),
    ParameterSpec.local("orifice_error_fraction", _DEFAULTS.orifice_error_fraction,
                        "Orifice ERROR: D_d off nominal by", "", 0.01, 0.99, read_only=True),
    ParameterSpec.local("clear_margin", _DEFAULTS.clear_margin, "An alarm clears this far inside its threshold", "",
                        0.0, 0.5, read_only=True),
    ParameterSpec.local("confirm_updates", _DEFAULTS.confirm_updates, "Updates in a row that raise or clear a level",
                        "", 1, 100, read_only=True),
    ParameterSpec.local("speed_m_s", 0.0, "The truck's speed for the road roughness (0 = no road estimate)", "m/s",
                        0.0, 100.0, read_only=True),
    ParameterSpec.local("roughness_period_s", 10.0, "How often the road roughness is estimated", "s", 1.0, 3600.0,
                        read_only=True),
    ParameterSpec.local("roughness_window_s", _DEFAULTS.roughness_window_s, "Window of the road estimate", "s", 5.0,
                        600.0, read_only=True),
    ParameterSpec.local("stroke_noise_m", 0.0, "Known stroke sensor noise (1 sigma), taken off the road estimate", "m",
                        0.0, 0.1, read_only=True),
    ParameterSpec.local("resubscribe_after_s", 15.0, "A topic with a publisher in the graph that sent nothing for "
                        "this long is subscribed anew (0 = never)", "s", 0.0, 3600.0, read_only=True),
    ParameterSpec.local("empty_sprung_mass_kg", 0.0, "Sprung mass of the empty truck (0 = the configured sprung mass: "
                        "the payload is then the change from it)", "kg", 0.0, 1.0e7, read_only=True),
)


class StrutMonitorNode(TwinNode):
    """Feeds a :class:`StrutMonitor` from telemetry topics and publishes what it finds."""

    def __init__(self, **node_options: Any) -> None:
        super().__init__("strut_monitor", **node_options)
        p = self._p = declare(self, PARAMETERS)
        truck = truck_config(self, p)
        design = design_from_parameters(declare(self, design_specs(False, truck.design)), truck.design)
        refuse_unknown(self)
        if p["telemetry_map"]:
            check_readable_file("telemetry_map", p["telemetry_map"], "telemetry map YAML file")
            telemetry = TelemetryMap.load(p["telemetry_map"])
        else:
            telemetry = TelemetryMap.default()
        telemetry = telemetry.in_namespace(self.get_namespace())
        options = MonitorOptions(
            window_s=p["window_s"], min_window_s=p["min_window_s"], stale_after_s=p["stale_after_s"], gap_s=p["gap_s"],
            warn_fraction=p["warn_fraction"], error_fraction=p["error_fraction"],
            orifice_warn_fraction=p["orifice_warn_fraction"], orifice_error_fraction=p["orifice_error_fraction"],
            clear_margin=p["clear_margin"], confirm_updates=p["confirm_updates"],
            roughness_window_s=p["roughness_window_s"],
            empty_sprung_mass_kg=p["empty_sprung_mass_kg"] or None)
        self.monitor = StrutMonitor(dataclasses.replace(truck, design=design), telemetry, options)
        by_topic: dict[str, list[SignalSpec]] = {}
        for sid in self.monitor.signals:
            spec = telemetry.specs[sid]
            by_topic.setdefault(spec.topic, []).append(spec)
        self._topics = by_topic
        self._pending: dict[str, list[tuple[bytes, float]]] = {t: [] for t in by_topic}
        self._lock = threading.Lock()
        self._classes = {t: message_class(specs[0].type_name) for t, specs in by_topic.items()}
        # when each topic last delivered and was subscribed: from the first check on (the clock
        # may start only then: sim time before its first /clock reads 0)
        self._heard: dict[str, float | None] = dict.fromkeys(by_topic, None)
        self._subscribed_at: dict[str, float | None] = dict.fromkeys(by_topic, None)
        self._resubscribed: dict[str, int] = {}
        self._graph: dict[str, tuple[int, int]] = {}  # silent topic -> (publishers in the graph, matched)
        self._publisher_counts: dict[str, int] = {}  # topic -> publishers in the graph (executor thread writes)
        self._telemetry_subs = {topic: self._subscribe(topic) for topic in by_topic}
        c = self.counter = PublishCounter()
        self._health_pub = c.create(self, StrutHealth, "strut_health", latched_qos())
        self._diag_pub = c.create(self, DiagnosticArray, "/diagnostics", 10)
        self._updates = ThreadPoolExecutor(max_workers=1, thread_name_prefix="strut-monitor")
        self._road_pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="strut-monitor-road")
        self._update_job: Future[Any] | None = None
        self._road_job: Future[Any] | None = None
        self._road: RoughnessEstimate | None = None
        self._road_received = math.inf
        self._road_reason = "no road estimate yet" if p["speed_m_s"] > 0 else "off (speed_m_s = 0)"
        self._road_due: float | None = None  # the first update sets it (see _heard)
        self._skipped = 0
        self._stopped = False
        self.create_timer(p["update_period_s"], self._on_update_timer)
        self.get_logger().info(f"strut monitor on {len(by_topic)} telemetry topics ({telemetry.source}), "
                               f"{options.window_s:g} s window every {p['update_period_s']:g} s"
                               + (f", road at {p['speed_m_s']:g} m/s" if p["speed_m_s"] > 0 else ""))

    def _subscribe(self, topic: str) -> Any:
        return self.create_subscription(self._classes[topic], topic, self._receiver(topic), stream_qos(), raw=True)

    def _receiver(self, topic: str) -> Any:
        pending = self._pending[topic]
        lock = self._lock
        heard = self._heard

        def on_message(data: bytes) -> None:
            now = self.now_s()
            with lock:
                pending.append((data, now))
                heard[topic] = now

        return on_message

    def _check_silent_topics(self, now: float) -> None:
        """Note what the graph says of each silent topic; subscribe anew to one that has a
        publisher but delivered nothing for resubscribe_after_s (executor thread)."""
        after = self._p["resubscribe_after_s"]
        for topic, sub in list(self._telemetry_subs.items()):
            publishers = self._publisher_counts[topic] = self.count_publishers(sub.topic_name)
            with self._lock:
                heard = self._heard[topic] = self._heard[topic] or now
            self._subscribed_at[topic] = self._subscribed_at[topic] or now
            if now - heard < self._p["stale_after_s"]:
                self._graph.pop(topic, None)
                continue
            matched = sub.get_publisher_count()
            self._graph[topic] = (publishers, matched)
            if after <= 0 or publishers == 0 or now - max(heard, self._subscribed_at[topic] or now) < after:
                continue
            self.get_logger().warning(f"{sub.topic_name}: nothing for {now - heard:.0f} s though the graph lists "
                                      f"{publishers} publisher(s) ({matched} matched): subscribing anew")
            self.destroy_subscription(sub)
            self._telemetry_subs[topic] = self._subscribe(topic)
            self._subscribed_at[topic] = now
            self._resubscribed[topic] = self._resubscribed.get(topic, 0) + 1

    def _on_update_timer(self) -> None:
        if self._stopped:
            return
        self._check_silent_topics(self.now_s())
        if self._update_job is not None and not self._update_job.done():
            self._skipped += 1  # the last update is still running: this one is skipped (counted)
            return
        self._update_job = self._updates.submit(self._update)

    # ---- worker thread -----------------------------------------------------------------
    def _take(self) -> dict[str, list[tuple[bytes, float]]]:
        with self._lock:
            taken = {t: list(v) for t, v in self._pending.items() if v}
            for v in self._pending.values():
                v.clear()
        return taken

    def _update(self) -> None:
        try:
            for topic, items in self._take().items():
                specs = self._topics[topic]
                cls = self._classes[topic]
                stamps, values, bad = signal_columns(specs[0].type_name, [d for d, _ in items], specs,
                                                     functools.partial(_deserialize, cls=cls))
                self.monitor.count(f"{topic}: undecodable messages", bad)
                received = max(r for _, r in items)
                for sid, v in values.items():
                    self.monitor.add(sid, stamps, v, received)
            for topic, n in dict(self._publisher_counts).items():
                self.monitor.note_publishers(topic, n)
            now = self.now_s()
            est = self.monitor.update(now)
            self._maybe_start_road(now)
            self._publish(est, now)
        except Exception as exc:  # noqa: BLE001 (a worker must report, not die silently)
            if rclpy.ok(context=self.context):
                self.get_logger().error(f"strut monitor update failed: {type(exc).__name__}: {exc}")

    def _maybe_start_road(self, now: float) -> None:
        speed = self._p["speed_m_s"]
        if self._road_due is None:
            self._road_due = now + self._p["roughness_period_s"]
        if speed <= 0 or now < self._road_due or (self._road_job is not None and not self._road_job.done()):
            return
        got = self.monitor.roughness_input()
        if isinstance(got, str):
            self._road_reason = got
            return
        self._road_due = now + self._p["roughness_period_s"]
        aligned, truck = got
        end_received = now

        def run() -> None:
            try:
                self._road = roughness_of(aligned, truck, speed, self._p["stroke_noise_m"])
                self._road_received = end_received
                self._road_reason = ""
            except ValueError as exc:
                self._road_reason = f"no road estimate: {exc}"

        self._road_job = self._road_pool.submit(run)

    def _publish(self, est: MonitorEstimate, now: float) -> None:
        stamp = self.get_clock().now().to_msg()
        road = self._road
        road_age = now - self._road_received if road is not None else math.inf
        self._health_pub.publish(strut_health_msg(est, self.monitor.corner_names, road, road_age, stamp))
        truck = truck_path(self)
        statuses = strut_statuses(est, f"{truck}/struts", strut_hardware_id)
        stale_values = {f"{t} age_s": f"{now - self.monitor.last_received(t):.1f}" for t in est.stale}
        graph = dict(self._graph)  # (updated by the executor's thread)
        for t in est.stale:
            if t in graph:
                stale_values[f"{t} publishers"], stale_values[f"{t} matched"] = map(str, graph[t])
        events = dict(est.events) | ({"updates skipped (last still running)": self._skipped} if self._skipped else {})
        events |= {f"{t}: subscribed anew (silent with a publisher)": n for t, n in dict(self._resubscribed).items()}
        statuses.append(Status(f"{truck}/telemetry/signals", WARN if est.stale else OK,
                               ("silent: " + ", ".join(est.stale)) if est.stale else
                               (est.reason or f"window {est.window_end_s - est.window_start_s:.1f} s"),
                               stale_values | {k: str(v) for k, v in sorted(events.items())}))
        roughness = f"{truck}/telemetry/road_roughness"
        statuses.append(Status(roughness, OK, f"ISO 8608 class {road.road_class}", {
            "roughness_m3": road.roughness_m3, "roughness_low_m3": road.interval_m3[0],
            "roughness_high_m3": road.interval_m3[1], "age_s": road_age}) if road is not None else
            Status(roughness, OK if self._p["speed_m_s"] <= 0 else STALE, self._road_reason))
        self.counter.report(self, self._diag_pub, statuses, stamp)

    def busy(self) -> bool:
        """An update or a road estimate is being computed."""
        return any(job is not None and not job.done() for job in (self._update_job, self._road_job))

    def stopping(self) -> None:
        self._stopped = True
        self._updates.shutdown(wait=True, cancel_futures=True)
        self._road_pool.shutdown(wait=False, cancel_futures=True)

    def final_report(self) -> None:
        self.counter.final_report(self, self._diag_pub)


def _deserialize(data: bytes, cls: Any) -> Any:
    return deserialize_message(data, cls)


#: Every parameter of the node (its --help; the generated reference, docs/reference/parameters.md).
NODE_PARAMETERS = PARAMETERS + design_specs(False)


def main(args: Sequence[str] | None = None) -> int:
    """Console script ``strut_monitor`` (``ros2 run hp_ros strut_monitor``)."""
    return run_node(StrutMonitorNode, args, "strut_monitor", parameters=NODE_PARAMETERS)


if __name__ == "__main__":
    raise SystemExit(main())
