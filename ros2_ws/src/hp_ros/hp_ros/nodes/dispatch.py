"""The optimiser's simulators: discovery, liveliness, requests and failover.

:class:`SimulatorDispatch` is the part of the optimiser node (:mod:`.optimizer_node`) that
talks to simulators. The run (:class:`hp_optimizer.run.OptimisationRun`) decides what is
evaluated; this decides who is fit to evaluate it, sends it, and says what happened:

* a simulator is an EvaluateBatch service (any namespace, optionally filtered), watched
  through its ``heartbeat`` (:func:`hp_ros.heartbeat.watch`) and given work only while that
  is alive. A SIGKILLed simulator's service stays in the ROS graph for a minute or more;
  its heartbeat's liveliness goes within one lease (``heartbeat_lease_s``, 2 s);
* a simulator that dies (liveliness lost), stops (its heartbeat or its service leaves the
  graph), whose request fails, or that does not answer within ``request_timeout_s`` loses
  its shard at once: to an idle simulator, or the shard waits for one. The log names the
  simulator, the designs it held and where they went;
* re-admission: a dead simulator as soon as its heartbeat is alive again (restarted under
  the same name), one that timed out as soon as it answers;
* a simulator whose heartbeat publisher has been matched for two leases (wall time: the
  middleware asserts liveliness in wall time) without any liveliness event is admitted as
  alive, and the log says so: under load the middleware was seen to never deliver the first
  "alive" event of a heartbeat, and the job waited for it until it gave up. A death after that
  still comes as "not alive" (its lease missed).

The result stays the undisturbed run's: an evaluation does not depend on who ran it, and
the first answer per shard counts (a late one is ignored).
"""

from __future__ import annotations

import re
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from typing import Any

from hp_msgs.srv import EvaluateBatch
from hp_optimizer.run import OptimisationRun, WorkItem
from hp_sim.config import SuspensionDesign

from ..convert import design_to_msg
from ..heartbeat import watch
from ..twin_node import TwinNode

SERVICE_TYPE = "hp_msgs/srv/EvaluateBatch"


@dataclass
class _Simulator:
    client: Any
    heartbeat: Any = None  # the subscription, once the heartbeat's publisher is in the graph
    alive: bool = False  # its heartbeat's liveliness
    answering: bool = True  # False from a request timeout until it answers
    was_alive: bool = False
    matched_since: float | None = None  # wall time its heartbeat publisher was first seen matched, no event yet
    heard: bool = False  # a liveliness event came for it


class SimulatorDispatch:
    """The simulators of ``node``'s run (see the module docstring). ``on_response(item,
    response)`` gets every answer; ``on_warning(text)`` every loss (for /diagnostics)."""

    def __init__(self, node: TwinNode, run: OptimisationRun, settings: Any, pattern: str,
                 on_response: Callable[[WorkItem, Any], None], on_warning: Callable[[str], None]) -> None:
        self._node, self._run, self._settings = node, run, settings
        self._filter = re.compile(pattern) if pattern else None
        self._on_response, self._on_warning = on_response, on_warning
        self.simulators: dict[str, _Simulator] = {}  # EvaluateBatch service name -> its state
        self.events: list[dict[str, Any]] = []
        self._started = self._node.now_s()

    def alive(self) -> list[str]:
        return [name for name, s in self.simulators.items() if s.alive]

    def ready(self) -> list[str]:
        """Simulators that may be given work (alive, answering, service matched)."""
        return [name for name, s in self.simulators.items()
                if s.alive and s.answering and s.client.service_is_ready()]

    # ------------------------------------------------------------------ discovery and liveliness

    def discover(self) -> None:
        found = {name for name, types in self._node.get_service_names_and_types()
                 if SERVICE_TYPE in types and (self._filter is None or self._filter.search(name))}
        for name in sorted(found - set(self.simulators)):
            self.simulators[name] = _Simulator(self._node.create_client(EvaluateBatch, name))
            self._event("found", name, "found; waiting for its heartbeat")
        for name in sorted(set(self.simulators) - found):
            self._forget(name)
            self._lose(name, "left the ROS graph")
        for name, sim in self.simulators.items():
            if sim.heartbeat is None:
                sim.heartbeat = watch(self._node, name, partial(self._on_liveliness, name),
                                      partial(self._on_incompatible, name))
            self._admit_if_matched(name, sim, time.monotonic())

    def _admit_if_matched(self, name: str, sim: _Simulator, now: float) -> None:
        """Alive without its first liveliness event: matched for two leases, no event at all."""
        if sim.alive or sim.heard or sim.heartbeat is None or sim.heartbeat.get_publisher_count() < 1:
            sim.matched_since = None
            return
        if sim.matched_since is None:
            sim.matched_since = now
            return
        lease_s = sim.heartbeat.qos_profile.liveliness_lease_duration.nanoseconds * 1e-9
        if now - sim.matched_since >= 2.0 * lease_s:
            sim.alive, sim.answering, sim.was_alive = True, True, True
            self._event("alive", name, f"alive (its heartbeat matched for {now - sim.matched_since:.1f} s; the "
                                       "middleware's first liveliness event did not come)")

    def _forget(self, name: str) -> None:
        sim = self.simulators.pop(name)
        if sim.heartbeat is not None:
            self._node.destroy_subscription(sim.heartbeat)
        self._node.destroy_client(sim.client)

    def _on_liveliness(self, name: str, event: Any) -> None:
        sim = self.simulators.get(name)
        if sim is None:
            return
        sim.heard = True
        was, sim.alive = sim.alive, event.alive_count > 0
        if sim.alive and not was:
            sim.answering = True  # a new process (or the old one heard again): a clean slate
            self._event("alive", name, "alive again: re-admitted" if sim.was_alive else "alive")
            sim.was_alive = True
        if event.not_alive_count_change > 0:  # a writer missed its lease: its process, and what it held, is gone
            self._lose(name, "died (liveliness lost)", "; another process of that name is alive" if sim.alive else "")
        elif was and not sim.alive:
            self._lose(name, "stopped (its heartbeat left the graph)")

    def _on_incompatible(self, name: str, event: Any) -> None:
        sim = self.simulators.get(name)
        if sim is not None and sim.heartbeat is not None:  # a publisher with a longer lease: watch again
            self._node.destroy_subscription(sim.heartbeat)
            sim.heartbeat, sim.alive, sim.heard, sim.matched_since = None, False, False, None
            kind = event.last_policy_kind.name.removeprefix("RMW_QOS_POLICY_")
            self._event("incompatible", name, f"offers a heartbeat its watch does not match ({kind}); watching it "
                                              "again with the lease offered now")

    # ------------------------------------------------------------------ work

    def tick(self, now: float, timeout_s: float) -> None:
        """Give up on requests older than ``timeout_s``, then send work to every idle simulator."""
        for name in self._run.overdue(now, timeout_s):
            sim = self.simulators.get(name)
            if sim is not None:
                sim.answering = False
            self._lose(name, f"did not answer within {timeout_s:g} s", "; it is used again once it answers")
        self._send(now)

    def _send(self, now: float, reported: int = -1) -> list[WorkItem]:
        """Assign and send; a re-submitted shard is logged unless it is shard ``reported``."""
        items = self._run.assign(self.ready(), now)
        for item in items:
            request = EvaluateBatch.Request()
            request.designs = [design_to_msg(SuspensionDesign.from_vector(x)) for x in item.designs]
            request.settings = self._settings
            self.simulators[item.worker].client.call_async(request).add_done_callback(partial(self._on_done, item))
            if item.previous and item.shard.index != reported:
                n = _designs(item.shard.rows.size)
                self._event("resubmitted", item.worker, f"took over the {n} of {item.previous}"
                            if item.previous != item.worker else f"was given back the {n} it held before")
        return items

    def _lose(self, name: str, why: str, then: str = "") -> None:
        """``name`` will not answer: its shard goes to an idle simulator at once, or waits."""
        shard = self._run.worker_failed(name)
        if shard is None:
            self._event("lost", name, f"{why}; it held no work{then}")
        else:
            taken = [i.worker for i in self._send(self._node.now_s(), shard.index) if i.shard.index == shard.index]
            others = [n for n in self.alive() if n != name]
            where = f"re-submitted to {taken[0]}" if taken else \
                f"its shard waits for a simulator ({'busy: ' + ', '.join(others) if others else 'none alive'})"
            self._event("lost", name, f"{why} with {_designs(shard.rows.size)} in flight; {where}{then}")
        self._on_warning(f"simulator {name} {why}")

    def _on_done(self, item: WorkItem, future: Any) -> None:
        try:
            response = future.result()
        except Exception as err:  # the request failed in the middleware
            if self._run.is_current(item.token):
                self._lose(item.worker, f"request failed ({err})")
            return
        sim = self.simulators.get(item.worker)
        if sim is not None and not sim.answering:
            sim.answering = True
            self._event("answered", item.worker, "answered after all: re-admitted")
        if response is not None:
            self._on_response(item, response)

    def _event(self, kind: str, name: str, detail: str) -> None:
        self.events.append({"time_s": round(self._node.now_s() - self._started, 3), "event": kind, "simulator": name,
                            "detail": detail})
        text = f"simulator {name} {detail}"
        if kind in ("lost", "incompatible"):  # (rclpy wants one severity per call site)
            self._node.get_logger().warning(text)
        else:
            self._node.get_logger().info(text)


def _designs(n: int) -> str:
    return f"{n} design{'' if n == 1 else 's'}"
