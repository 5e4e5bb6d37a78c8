"""The twin's nodes in one process, on one context, on a test clock the test steps.

    twin = TwinHarness(domain_id)                     # (the ``twin`` fixture of conftest.py)
    road = twin.add(RoadNode, namespace="/twin", duration_s=2.0, wait_for_nodes="simulator")
    sim = twin.add(SimulatorNode, namespace="/twin", duration_s=2.0, warmup_s=0.5)
    metrics = twin.collect(RunMetrics, "/twin/run_metrics", latched_qos())
    twin.until(lambda: metrics, sim_s=5.0, what="the stream's metrics")

Every node of the twin (a :class:`hp_ros.twin_node.TwinNode`) is built as it builds itself in
its own process, with ``use_sim_time`` set: its clock is the harness's **test clock**, which
moves only when the test steps it (:meth:`TwinHarness.step`, :meth:`TwinHarness.until`).
Between steps the harness runs every callback that is ready, waits while a node says it is
:meth:`~hp_ros.twin_node.TwinNode.busy` (a strut monitor's update in its worker thread), and
returns once the executor's queue is known to be empty (:meth:`TwinHarness.settle`): time
stands still while the nodes compute, so a 20 s road stream or a 5-minute drive takes as
long as its computation, and what the nodes do depends on the twin's time, not on how loaded
the machine is. Waits are stated in sim seconds; a wall-clock bound (:data:`WALL_LIMIT_S` a
step) only catches a hang.

The clock is set on each node directly (``ROSClock.set_ros_time_override``); nothing is
published on ``/clock`` (a simulator in the harness runs with ``publish_clock`` false; every
node follows ``/clock`` too, so a message there would set their clocks). Messages between the
nodes go through DDS, as between processes, in one participant; :meth:`TwinHarness.add_apart`
gives a node a participant of its own where the middleware's own behaviour between
participants matters (liveliness).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest

#: Wall-clock bound of one step's settling: only a hang takes this long [s].
WALL_LIMIT_S = 60.0
#: A recorder's own executor is done after this many turns in a row took nothing ...
QUIET_WAITS = 2
#: ... and every wait for an event lasts at most this long [s].
QUIET_WAIT_S = 0.001
#: :meth:`TwinHarness.settle` is done after this many rounds in a row found the queue empty.
EXACT_ROUNDS = 3


class TwinHarness:
    """See the module docstring. ``start_s``: the test clock's first reading [s]."""

    def __init__(self, domain_id: int, start_s: float = 100.0) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.experimental import EventsExecutor

        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.executor = EventsExecutor(context=self.context)
        self.domain_id = domain_id
        self._now_ns = int(round(start_s * 1e9))
        self.twin_nodes: list[Any] = []  # TwinNodes (with their hooks)
        self.nodes: list[Any] = []  # every node spun here, workers and the test's own included

    # ------------------------------------------------------------------ nodes

    def add(self, node_class: type, *, namespace: str = "", name: str | None = None, parameter_services: bool = False,
            **parameters: Any) -> Any:
        """A twin node, made as its process makes it (``parameters``: its start-up values),
        on the test clock; its worker node (if any) is spun here too. ``parameter_services``:
        offer rclpy's parameter services (``ros2 param``), off by default: every service is
        one more entity each executor turn waits on."""
        from rclpy.parameter import Parameter

        overrides = [Parameter("use_sim_time", value=True), Parameter("start_type_description_service", value=False)]
        overrides += [Parameter(k, value=v) for k, v in parameters.items()]
        if node_class.__name__ == "SimulatorNode":
            overrides.append(Parameter("publish_clock", value=False))  # the test clock is the time
        cli = ["--ros-args", "-r", f"__node:={name}"] if name else None
        node = node_class(context=self.context, namespace=namespace, parameter_overrides=overrides, cli_args=cli,
                          start_parameter_services=parameter_services)
        self.twin_nodes.append(node)
        self._spin(node)
        if node.worker is not None:
            self._spin(node.worker)
        return node

    def node(self, name: str, **options: Any) -> Any:
        """A plain node of the test's own (subscribers, clients), on the test clock."""
        from rclpy.node import Node
        from rclpy.parameter import Parameter

        overrides = [Parameter("use_sim_time", value=True), Parameter("start_type_description_service", value=False)]
        options.setdefault("start_parameter_services", False)
        node = Node(name, context=self.context, parameter_overrides=overrides, **options)
        self._spin(node)
        return node

    def remove(self, node: Any) -> None:
        """Take a twin node (and its worker) out of the twin at once, as if its process died:
        destroyed without its stop hooks (its DDS entities go, so its heartbeat's liveliness
        is lost)."""
        gone = (node, node.worker) if getattr(node, "worker", None) is not None else (node,)
        for n in gone:
            self.executor.remove_node(n)
            self.nodes.remove(n)
        self.settle()  # (the events executor lets go of a removed node's entities in its next turn)
        for n in gone:
            n.destroy_node()
        if node in self.twin_nodes:
            self.twin_nodes.remove(node)
            node.close()

    @contextmanager
    def worker_thread(self, node: Any, threads: int = 3) -> Iterator[None]:
        """Inside the ``with``, the worker of twin node ``node`` is spun by its own
        MultiThreadedExecutor in a thread, as its process spins it (:func:`hp_ros.runtime.run_node`):
        a long callback there (an episode) runs while the other nodes are served, so that a
        request can reach it on the way (a cancel between its chunks). The test clock still
        moves only by the test's steps, and a step waits while ``node.busy()``."""
        import threading

        from rclpy.executors import MultiThreadedExecutor

        worker = node.worker
        pool = MultiThreadedExecutor(num_threads=threads, context=self.context)
        done = threading.Event()

        def serve() -> None:
            while not done.is_set():
                pool.spin_once(timeout_sec=0.01)

        self.executor.remove_node(worker)
        # the events executor lets go of the worker's entities (their middleware callbacks) on
        # its next turn; an event of an entity it no longer holds would crash it
        self.settle()
        pool.add_node(worker)
        thread = threading.Thread(target=serve, name=f"{worker.get_name()}-harness", daemon=True)
        thread.start()
        try:
            yield
        finally:
            done.set()
            thread.join(timeout=WALL_LIMIT_S)
            pool.remove_node(worker)
            pool.shutdown()
            self.executor.add_node(worker)

    def add_apart(self, node_class: type, *, namespace: str = "", name: str | None = None, **parameters: Any) -> Any:
        """:meth:`add`, the node (and its worker) on an rclpy context of its own: a DDS
        participant of its own, as the node has in its own process; spun here, on the test
        clock, like the others. Liveliness is kept between participants: a heartbeat
        (liveliness AUTOMATIC) gives a reader in its own participant no liveliness event at
        all, so the simulators an optimiser watches are added apart. :meth:`remove` then
        deletes the node's writers: the reader's event counts one writer fewer (alive count
        down, "not alive" unchanged; a killed process is counted "not alive" one lease later,
        which only a process boundary shows)."""
        import rclpy
        from rclpy.context import Context

        context = Context()
        rclpy.init(context=context, domain_id=self.domain_id)
        self.context.on_shutdown(lambda: rclpy.try_shutdown(context=context))  # (close() shuts this one down)
        cli = ["--ros-args", "-r", f"__node:={name}"] if name else []
        return self._add_twin_node(node_class, context, namespace, cli, parameters)

    def _add_twin_node(self, node_class: type, context: Any, namespace: str, cli: list[str],
                       parameters: dict[str, Any]) -> Any:
        """A twin node as :meth:`add` makes it, on ``context``, with command-line ``cli``."""
        from rclpy.parameter import Parameter

        overrides = [Parameter("use_sim_time", value=True), Parameter("start_type_description_service", value=False)]
        overrides += [Parameter(k, value=v) for k, v in parameters.items()]
        if node_class.__name__ == "SimulatorNode":
            overrides.append(Parameter("publish_clock", value=False))  # the test clock is the time
        node = node_class(context=context, namespace=namespace, parameter_overrides=overrides, cli_args=cli or None,
                          start_parameter_services=False)
        self.twin_nodes.append(node)
        self._spin(node)
        if node.worker is not None:
            self._spin(node.worker)
        return node

    #: The twin node class of each console script a launch description may name.
    NODE_CLASSES = {("hp_ros", "road"): "hp_ros.nodes.road_node:RoadNode",
                    ("hp_ros", "simulator"): "hp_ros.nodes.simulator_node:SimulatorNode",
                    ("hp_ros", "optimizer"): "hp_ros.nodes.optimizer_node:OptimizerNode",
                    ("hp_ros", "virtual_truck"): "hp_ros.nodes.virtual_truck_node:VirtualTruckNode",
                    ("hp_ros", "strut_monitor"): "hp_ros.nodes.strut_monitor_node:StrutMonitorNode"}

    def launch(self, spec: Any, **parameters: Any) -> dict[str, Any]:
        """The nodes of a launch description (:class:`hp_bringup.launch.LaunchSpec`) as
        hp-launch starts them, in its order: each with its namespace, name, start-up
        parameters (inline values, parameter files) and remappings; a twin node by the class
        of its console script (:data:`NODE_CLASSES`), an ``hp-record`` entry as
        :meth:`add_recorder` with hp-record's arguments. All on this harness's context (one
        participant: discovery at once): the remappings are the node's own arguments, not
        global ones as in its process, so a node it makes itself (a simulator's worker) does
        not get them. ``parameters``: values that replace
        the description's where a node has them (e.g. a shorter road). Returns
        {fully qualified name: twin node or Recorder}."""
        import importlib

        from rclpy.parameter import Parameter, parameter_dict_from_yaml_file

        from hp_bag.recorder import record_settings

        made: dict[str, Any] = {}
        for entry in spec.nodes:
            fqn = entry.fully_qualified_name
            namespace = "/" + entry.namespace.strip("/") if entry.namespace.strip("/") else ""
            if (entry.package, entry.executable) == ("hp_bag", "hp-record"):
                settings = record_settings(list(entry.args))
                made[fqn] = self.add_recorder(settings.output, settings.selection, namespace=namespace, name=entry.name,
                                              remappings=entry.remappings)
                continue
            module, _, cls = self.NODE_CLASSES[(entry.package, entry.executable)].partition(":")
            values: dict[str, Any] = {}
            for item in entry.parameters:
                if isinstance(item, Path):
                    values.update({k: Parameter.from_parameter_msg(m).value for k, m in parameter_dict_from_yaml_file(
                        str(item), use_wildcard=True, target_nodes=[fqn]).items()})
                else:
                    values.update(item)
            values.update({k: v for k, v in parameters.items() if k in values})
            cli = ["--ros-args", "-r", f"__node:={entry.name}", *(a for src, dst in entry.remappings
                                                                  for a in ("-r", f"{src}:={dst}"))]
            made[fqn] = self._add_twin_node(getattr(importlib.import_module(module), cls), self.context, namespace,
                                            cli, values)
        return made

    def hold(self, node: Any) -> None:
        """Run none of ``node``'s callbacks until :meth:`release` (its process is busy with
        something else, e.g. a simulator's worker thread with a long batch): what it is sent
        from now on waits in DDS. What was already queued for it runs first (the executor runs
        an event queued before the node left it, and would after the node was destroyed too,
        raising InvalidHandle): hold a node, and its worker, before :meth:`remove` if anything
        may be on its way to it. Its clock still follows the test clock."""
        self.executor.remove_node(node)
        self.drain()

    def add_recorder(self, output: Any, selection: Any, *, namespace: str = "", name: str = "recorder",
                     remappings: Any = (), **writer_options: Any) -> Any:
        """hp-record's recorder (:class:`hp_bag.recorder.Recorder`, writing a
        :class:`hp_bag.writer.BagWriter` at ``output``) on a node of the test clock named
        like hp-record's (``namespace``, ``name``, ``remappings`` (from, to) pairs), spun as
        hp-record spins it: by a SingleThreadedExecutor of its own (rclpy's EventsExecutor
        cannot call a subscription callback that takes the message info, which the
        recorder's accounting reads). That executor is run from a timer of the test clock
        on this harness's executor, every step, until the recorder takes nothing more (and
        by :meth:`finish_recorder`). Returns the Recorder (``.node``, ``.writer``)."""
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.parameter import Parameter

        from hp_bag.recorder import Recorder
        from hp_bag.writer import BagWriter

        cli = ["--ros-args", "-r", f"__node:={name}", *(a for src, dst in remappings for a in ("-r", f"{src}:={dst}"))]
        node = Node("hp_recorder", context=self.context, namespace=namespace, cli_args=cli,
                    parameter_overrides=[Parameter("use_sim_time", value=True)], start_parameter_services=False)
        self.nodes.append(node)  # (its clock follows the test clock; close() destroys it)
        self._set_clock(node)
        executor = SingleThreadedExecutor(context=self.context)
        executor.add_node(node)
        recorder = Recorder(node, BagWriter(output, **writer_options), selection)
        if not hasattr(self, "_recorders"):
            self._recorders: list[tuple[Any, Any]] = []
            self._pump = self.node("harness_recorders").create_timer(1e-3, self._pump_recorders)
        self._recorders.append((recorder, executor))
        return recorder

    def _pump_recorders(self) -> None:
        for recorder, executor in getattr(self, "_recorders", ()):
            _pump(recorder, executor)

    def finish_recorder(self, recorder: Any) -> str:
        """What hp-record does when stopped: its last status, a drain, the accounting into the
        bag, the bag finished; returns the accounting line ("nothing lost" or what is
        missing). Call after :meth:`stop` (the publishers' final count reports)."""
        executor = next(e for r, e in self._recorders if r is recorder)
        self.settle()
        _pump(recorder, executor)
        line = recorder.finish(executor, limit_s=5.0)
        recorder.close()
        recorder.writer.finish()
        self._recorders = [(r, e) for r, e in self._recorders if r is not recorder]
        executor.remove_node(recorder.node)
        executor.shutdown()
        return line

    def drain(self) -> int:
        """Run every event already in the executor's queue (first in, first out), the test
        clock standing still: a marker message sent now is taken after them. Returns the
        events run, the marker's included (1: the queue was empty)."""
        from std_msgs.msg import Empty

        if not hasattr(self, "_drain_pub"):
            node = self.node("harness_drain")
            self._drained = [0]
            node.create_subscription(Empty, "/_harness/drain", lambda _: self._drained.append(0), 10)
            self._drain_pub = node.create_publisher(Empty, "/_harness/drain", 10)
        start = time.monotonic()
        while self._drain_pub.get_subscription_count() < 1:  # (one participant: at once)
            if time.monotonic() - start > WALL_LIMIT_S:
                pytest.fail("the harness's drain topic did not match")
            self.executor.spin_once(timeout_sec=QUIET_WAIT_S)
        seen = len(self._drained)
        self._drain_pub.publish(Empty())
        ran = 0
        while len(self._drained) == seen:
            if time.monotonic() - start > WALL_LIMIT_S:
                pytest.fail(f"the executor's queue did not drain within {WALL_LIMIT_S:g} s of wall time (a hang?)")
            self.executor.spin_once(timeout_sec=QUIET_WAIT_S)
            ran += 1
        return ran

    def settle(self) -> None:
        """Run every ready callback, the test clock standing still, until the executor's queue
        is empty and no node is busy. Emptiness is known, not inferred from short waits (a
        callback longer than a wait would look like one, what is left queued would run in the
        next step, and the EventsExecutor's timers manager would queue every ready timer once
        more: a timer would fire twice, then skip periods): the queue is run (:meth:`drain`)
        until, a few times in a row, its marker is the only callback run and no node is busy
        (the executor's own events, such as its timers manager's update after a clock change,
        run without a callback of their own and may queue one: the next round runs it)."""
        deadline = time.monotonic() + WALL_LIMIT_S
        clean = 0
        while clean < EXACT_ROUNDS:
            if time.monotonic() > deadline:
                pytest.fail(f"the nodes did not settle within {WALL_LIMIT_S:g} s of wall time at sim time "
                            f"{self.now_s:.3f} s (a hang?)")
            if any(n.busy() for n in self.twin_nodes):
                clean = 0
                self.executor.spin_once(timeout_sec=QUIET_WAIT_S)
            else:
                clean = clean + 1 if self.drain() == 1 else 0

    def release(self, node: Any) -> None:
        """Run ``node``'s callbacks again after :meth:`hold`."""
        self.executor.add_node(node)

    def settle_until(self, predicate: Callable[[], Any], what: str) -> float:
        """Run callbacks, the test clock standing still, until ``predicate()`` is true: for
        what the middleware does in its own (wall) time between participants, such as
        discovery and a heartbeat's first liveliness assertion, so that the sim time the
        nodes see does not depend on it. Fails after :data:`WALL_LIMIT_S`; returns the wall
        time waited [s]."""
        start = time.monotonic()
        while not predicate():
            if time.monotonic() - start > WALL_LIMIT_S:
                pytest.fail(f"not within {WALL_LIMIT_S:g} s of wall time (the test clock at {self.now_s:.3f} s): {what}")
            self.executor.spin_once(timeout_sec=QUIET_WAIT_S)
        self.settle()
        return time.monotonic() - start

    def _spin(self, node: Any) -> None:
        self.nodes.append(node)
        self.executor.add_node(node)
        self._set_clock(node)

    def collect(self, msg_type: Any, topic: str, qos: Any, into: list[Any] | None = None) -> list[Any]:
        """Every message of ``topic`` from now on, in a list (a subscription of a test node)."""
        got: list[Any] = [] if into is None else into
        if not hasattr(self, "_listener"):
            self._listener = self.node("harness_listener")
        self._listener.create_subscription(msg_type, topic, got.append, qos)
        return got

    # ------------------------------------------------------------------ time

    @property
    def now_s(self) -> float:
        """The test clock [s]."""
        return self._now_ns * 1e-9

    def _set_clock(self, node: Any) -> None:
        from rclpy.time import Time

        node.get_clock().set_ros_time_override(Time(nanoseconds=self._now_ns))

    def step(self, dt_s: float) -> None:
        """Move the test clock by ``dt_s`` and run what becomes ready (see the module docstring)."""
        self._now_ns += int(round(dt_s * 1e9))
        for node in self.nodes:
            self._set_clock(node)
        self.settle()

    def until(self, predicate: Callable[[], Any], sim_s: float, what: str, step_s: float = 0.01) -> float:
        """Step the clock by ``step_s`` until ``predicate()`` is true; fail after ``sim_s`` of
        sim time. Returns the sim time waited [s]."""
        start = self._now_ns
        self.settle()
        while not predicate():
            if (self._now_ns - start) * 1e-9 >= sim_s:
                pytest.fail(f"not within {sim_s:g} s of sim time: {what}")
            self.step(step_s)
        return (self._now_ns - start) * 1e-9

    def run_for(self, sim_s: float, step_s: float = 0.01) -> None:
        """Step the clock through ``sim_s``."""
        end = self._now_ns + int(round(sim_s * 1e9))
        while self._now_ns < end:
            self.step(min(step_s, (end - self._now_ns) * 1e-9))

    def wait_future(self, future: Any, sim_s: float, what: str) -> Any:
        """Step until an rclpy future is done; its result."""
        self.until(future.done, sim_s, what)
        return future.result()

    # ------------------------------------------------------------------ the end

    def stop(self) -> None:
        """Stop every twin node as its process would after a signal (stopping, busy, final
        report), without the wall-clock waits; then close them."""
        for node in self.twin_nodes:
            node.stopping()
        self.settle()
        for node in self.twin_nodes:
            node.final_report()
        self.settle()

    def close(self) -> None:
        import rclpy

        for node in self.twin_nodes:
            node.close()
        for node in reversed(self.nodes):
            self.executor.remove_node(node)
            node.destroy_node()
        self.executor.shutdown()
        rclpy.try_shutdown(context=self.context)


@contextmanager
def twin_harness(domain_id: int, start_s: float = 100.0) -> Iterator[TwinHarness]:
    harness = TwinHarness(domain_id, start_s)
    try:
        yield harness
    finally:
        harness.close()


def _pump(recorder: Any, executor: Any) -> None:
    """Run a recorder's executor until it takes nothing more for a few turns."""
    idle = 0
    while idle < QUIET_WAITS:
        before = sum(recorder.counts.values())
        executor.spin_once(timeout_sec=0)
        idle = idle + 1 if sum(recorder.counts.values()) == before else 0


# ---------------------------------------------------------------------------- twins the tests share


def live_twin(twin: TwinHarness, duration_s: float = 2.0, **simulator: Any) -> Any:
    """Simulator and road in /twin (a ``duration_s`` road, looping, at a quarter of the twin's
    real time: 250 road samples a second of sim time); the simulator."""
    from hp_ros.nodes.road_node import RoadNode
    from hp_ros.nodes.simulator_node import SimulatorNode

    sim = twin.add(SimulatorNode, namespace="/twin", parameter_services=True, duration_s=duration_s, warmup_s=0.5,
                   **simulator)
    twin.add(RoadNode, namespace="/twin", duration_s=duration_s, loop=True, rate_factor=0.25, wait_for_nodes="simulator")
    return sim


def made_up_ride_state(k: int, stamp_ns: int, contact: tuple[bool, bool, bool, bool] = (False,) * 4) -> Any:
    """Ride state ``k`` of a smooth made-up ride at ``stamp_ns`` (for what shows whatever the
    topic carries: the page)."""
    import math

    from hp_msgs.msg import RideState

    t = stamp_ns * 1e-9
    m = RideState()
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    m.sample_index = k
    m.body_accel_cg_m_s2 = 0.8 * math.sin(2 * math.pi * 0.9 * t)
    m.deflection_m = [0.02 * math.sin(2 * math.pi * 0.5 * t + i) for i in range(4)]
    m.gas_pressure_pa = [5.0e6 + 1.0e6 * math.sin(2 * math.pi * 0.5 * t + i) for i in range(4)]
    m.strut_force_n = [4.0e4 * math.sin(2 * math.pi * 0.5 * t + i) for i in range(4)]
    m.wheel_dynamic_load_n = [3.0e4 * math.sin(2 * math.pi * 0.7 * t + i) for i in range(4)]
    m.bump_stop_contact = list(contact)
    return m


def plain(value: Any) -> Any:
    """An rclpy message as nested dicts and lists (the tests' own conversion, to compare with
    what a command printed)."""
    import array

    if hasattr(value, "get_fields_and_field_types"):
        return {name: plain(getattr(value, name)) for name in value.get_fields_and_field_types()}
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, (list, tuple, array.array)):
        return [plain(v) for v in value]
    return value
