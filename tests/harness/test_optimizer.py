"""The optimiser node with simulator nodes, in one process on the test clock: the library's
result, spread, failover, re-admission, refusal, recordings.

A small problem (population 6, 3 generations, 1.5 s of class C road) is run through ROS and
compared, bit for bit, with ``hp_optimizer.optimize.minimize`` on the library's
``SuspensionProblem`` with the same seed and road. (Short episodes: each recording is a new
reader of its simulator's ``episode/ride_state``, and Fast DDS's intra-process delivery gives
a reader that matches a writer after the writer sent 5000 samples none of them.) Each
simulator is added on a DDS participant of its own (:meth:`TwinHarness.add_apart`, as in its
own process), so the optimiser watches its heartbeat's liveliness as between processes. A
simulator's death is :meth:`TwinHarness.remove` (its writers deleted: the optimiser's event is
"its heartbeat left the graph"; a SIGKILLed process is noticed as "died (liveliness lost)" one
lease later: tests/process/test_optimizer_failover.py); a simulator busy with a batch or an
episode is its worker node held (:meth:`TwinHarness.hold`: what it is sent waits,
unanswered). Times are sim seconds; ``request_timeout_s`` is the default (120 s) throughout,
so nothing here is recovered by a timeout.
"""

from __future__ import annotations

import json
import os
import re
import socket
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytestmark = pytest.mark.ros


POP, GENS, SEED, ROAD_SEED, WARMUP_S = 6, 3, 7, 2, 1.0
#: Bound of the waits for a run to end [s of sim time].
WAIT_SIM_S = 60.0


def _library(duration_s: float, pop: int = POP, gens: int = GENS) -> Any:
    from hp_optimizer.optimize import minimize
    from hp_optimizer.problem import SuspensionProblem
    from hp_sim.config import RoadConfig, RunConfig, TwinConfig

    problem = SuspensionProblem(TwinConfig(run=RunConfig(duration_s=duration_s, warmup_s=WARMUP_S),
                                           road=RoadConfig(road_seed=ROAD_SEED)))
    return minimize(problem.evaluate, problem.bounds, "koa", budget=pop * (1 + gens), seed=SEED, pop_size=pop)


def _optimizer(twin: Any, out: Path, duration_s: float, pop: int = POP, gens: int = GENS, **extra: Any) -> Any:
    from hp_ros.nodes.optimizer_node import OptimizerNode

    return twin.add(OptimizerNode, population_size=pop, generations=gens, seed=SEED, road_seed=ROAD_SEED,
                    duration_s=duration_s, warmup_s=WARMUP_S, output_dir=str(out), **extra)


def _simulator(twin: Any, ns: str) -> Any:
    from hp_ros.nodes.simulator_node import SimulatorNode

    return twin.add_apart(SimulatorNode, namespace=ns, num_threads=1)


def _assert_library_result(result: dict, library: Any, pop: int = POP, gens: int = GENS) -> None:
    assert result["algorithm"] == "koa" and result["evaluations"] == pop * (1 + gens)
    np.testing.assert_array_equal(np.array(result["best"]["x"]), library.x_best)  # the very same design
    assert result["best"]["fitness"] == library.f_best
    assert result["history"]["best_fitness"] == library.history.best_fitness.tolist()
    assert result["history"]["evaluations"] == library.history.evaluations.tolist()


class Watch:
    """The optimiser's progress, every /diagnostics array and every node's log (/rosout)."""

    def __init__(self, twin: Any) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rcl_interfaces.msg import Log
        from rclpy.qos import QoSProfile

        from hp_msgs.msg import OptimizerProgress
        from hp_ros.qos import latched_qos

        self.progress = twin.collect(OptimizerProgress, "/optimizer_progress", latched_qos(10))
        self.diagnostics = twin.collect(DiagnosticArray, "/diagnostics", QoSProfile(depth=100))
        self.logs = twin.collect(Log, "/rosout", latched_qos(1000))

    def said(self, text: str) -> list[str]:
        """Log lines holding ``text``."""
        return [m.msg for m in self.logs if text in m.msg]

    def heard(self, twin: Any, text: str) -> list[str]:
        """Log lines holding ``text``, once there is one (the clock standing still while
        /rosout delivers)."""
        twin.settle_until(lambda: self.said(text), f"a log line with {text!r}")
        return self.said(text)

    def warned(self, text: str) -> list[Any]:
        return [st for a in self.diagnostics for st in a.status
                if st.name == "hp_twin/truck/optimizer/simulators" and st.level == b"\x01" and text in st.message]


def _recorded(twin: Any, opt: Any, text: str) -> list[str]:
    """The optimiser's lines about its simulators holding ``text``, once there is one, from its
    record of simulator events (``result.json``'s ``simulator_events``; it logs each line word
    for word): in this process that needs no /rosout delivery, which can come late or not at
    all under load (rcl gives /rosout a 10 s lifespan)."""
    def lines() -> list[str]:
        said = (f"simulator {e['simulator']} {e['detail']}" for e in opt.sims.events)
        return [line for line in said if text in line]

    twin.settle_until(lines, f"the optimiser's record of a line with {text!r}")
    return lines()


#: How long (wall time, the test clock standing still) a simulator's first liveliness event is
#: waited for before the optimiser's discovery timer is let run [s]: the event comes within 2/3
#: of the 2 s lease.
FIRST_EVENT_WAIT_S = 3.0


def _ready(twin: Any, opt: Any, *services: str) -> None:
    """The optimiser sees each of ``services`` alive and matched. What the middleware does
    between participants in wall time (discovery; a heartbeat's first liveliness assertion,
    within 2/3 of its 2 s lease) happens with the test clock standing still; the optimiser
    finds the services on its discovery timer (``discovery_period_s``, sim time)."""
    names = set(services)

    def in_graph() -> bool:
        found = dict(opt.get_service_names_and_types())
        return all(s in found and opt.count_publishers(s.rsplit("/", 1)[0] + "/heartbeat") == 1 for s in names)

    twin.settle_until(in_graph, f"{', '.join(sorted(names))} in the optimiser's graph")
    twin.until(lambda: names <= set(opt.sims.simulators), sim_s=5.0, what="the optimiser to find them", step_s=0.05)
    # should the middleware never send a heartbeat's first liveliness event (seen under load),
    # the optimiser admits a heartbeat matched for two leases (wall time) on its discovery
    # timer (sim time): after FIRST_EVENT_WAIT_S of wall time the clock moves on by one
    # discovery period every 2 s of wall time
    began = stepped = time.monotonic()

    def alive() -> bool:
        nonlocal stepped
        if names <= set(opt.sims.ready()):
            return True
        now = time.monotonic()
        if now - began > FIRST_EVENT_WAIT_S and now - stepped > 2.0:
            twin.step(opt.get_parameter("discovery_period_s").value)
            stepped = now
        return False

    twin.settle_until(alive, f"{', '.join(sorted(names))} alive")


def _gone(twin: Any, opt: Any, service: str) -> None:
    """The optimiser has taken in that ``service``'s heartbeat went (the clock standing still)."""
    twin.settle_until(lambda: service not in opt.sims.alive(), f"{service} not alive")


def _run(twin: Any, opt: Any, sims: dict[str, Any], predicate: Any, what: str) -> None:
    """Step until ``predicate()``. A recording sends its episode's goal MATCH_SETTLE_S (sim time)
    after its subscription matched: the time the simulator's episode publisher is given to
    match it too. That matching is the middleware's, between participants, in wall time: it
    is let happen with the clock standing still."""
    def episode_publisher_matched() -> bool:
        for rec in opt._recordings:
            if rec.simulator in sims and rec.outcome is None and not rec._goal_sent:
                if sims[rec.simulator].worker._episode_state_pub.get_subscription_count() < 1:
                    return False
        return True

    start = twin.now_s
    while not predicate():
        if twin.now_s - start >= WAIT_SIM_S:
            pytest.fail(f"not within {WAIT_SIM_S:g} s of sim time: {what}")
        twin.settle_until(episode_publisher_matched, "the episode publisher to match its recording")
        twin.step(0.02)


def _finish(twin: Any, opt: Any, sims: dict[str, Any], what: str = "the optimiser to finish") -> dict:
    _run(twin, opt, sims, lambda: opt.finished, what)
    assert opt.exit_code == 0
    return json.loads((Path(opt.get_parameter("output_dir").value) / "result.json").read_text())


def _holding(opt: Any, service: str) -> bool:
    return opt.run.busy_since(service) is not None


def _hold(twin: Any, opt: Any, sim: Any) -> None:
    """Hold ``sim``'s worker (busy: what it is sent from now on is not answered), idle: what it
    was sent before is answered first."""
    service = f"{sim.get_namespace()}/evaluate_batch"
    twin.settle_until(lambda: not _holding(opt, service), f"{service} to answer")
    twin.hold(sim.worker)
    twin.settle_until(lambda: not _holding(opt, service), f"{service} to answer")


def _kill(twin: Any, opt: Any, sim: Any) -> None:
    """``sim`` goes as if its process died (nothing queued for it runs), and the optimiser
    has taken in that its heartbeat went."""
    service = f"{sim.get_namespace()}/evaluate_batch"
    twin.hold(sim)
    twin.remove(sim)
    _gone(twin, opt, service)


def test_small_optimisation_through_ros_equals_library_minimize(twin: Any, tmp_path: Path) -> None:
    from rclpy.parameter import Parameter, parameter_dict_from_yaml_file

    from hp_msgs.srv import GetSuspensionParams
    from hp_ros.nodes.simulator_node import SimulatorNode

    wall = time.monotonic()
    duration_s = 1.5
    library = _library(duration_s)
    watch = Watch(twin)
    sims = {ns: _simulator(twin, ns) for ns in ("/opt_a", "/opt_b")}
    opt = _optimizer(twin, tmp_path, duration_s, min_simulators=2, record_best=True)
    _ready(twin, opt, "/opt_a/evaluate_batch", "/opt_b/evaluate_batch")
    result = _finish(twin, opt, sims)
    _assert_library_result(result, library)
    # the generations were spread over both simulators
    served = result["evaluations_by_simulator"]
    assert set(served) == {"/opt_a/evaluate_batch", "/opt_b/evaluate_batch"} and min(served.values()) > 0
    assert sum(served.values()) == POP * (1 + GENS) + 1  # and the baseline
    assert result["resubmitted_shards"] == 0
    # progress after every generation, ending at the best
    progress = watch.progress
    assert [p.generation for p in progress] == list(range(GENS + 1))
    assert progress[-1].best_fitness == library.f_best and progress[-1].evaluations == POP * (1 + GENS)
    assert all(b.best_fitness <= a.best_fitness for a, b in zip(progress, progress[1:]))
    # the baseline and every new best were recorded at full rate, and the recordings re-score the same
    recordings = result["recordings"]
    assert recordings[0]["label"] == "baseline" and len(recordings) >= 2
    for rec in recordings:
        assert "error" not in rec, rec
        assert rec["agree"] and rec["relative_difference"] <= 1e-9, rec
        assert rec["samples"] == int(round(duration_s / 1e-3))
        assert Path(rec["bag"], "metadata.yaml").exists()
    assert recordings[-1]["batch_fitness"] == library.f_best
    # the best parameters file is one a simulator loads (as its --params-file)
    values = {name: Parameter.from_parameter_msg(msg).value for name, msg in
              parameter_dict_from_yaml_file(str(tmp_path / "best_params.yaml"), use_wildcard=True).items()}
    twin.add(SimulatorNode, namespace="/loaded", **values)
    client = twin.node("params_client").create_client(GetSuspensionParams, "/loaded/get_suspension_params")
    twin.settle_until(client.service_is_ready, "the simulator started with best_params.yaml")
    params = twin.wait_future(client.call_async(GetSuspensionParams.Request()), 1.0, "get_suspension_params").params
    got = [getattr(getattr(params, a), f) for a in ("front", "rear")
           for f in ("charge_pressure_pa", "gas_volume_m3", "orifice_diameter_m")]
    assert got == library.x_best.tolist()
    print(f"\n{time.monotonic() - wall:.1f} s of wall time")


def test_a_simulator_destroyed_mid_batch_loses_its_shard_to_the_other(twin: Any, tmp_path: Path) -> None:
    """One of two simulators goes while it holds a shard of a generation: its designs go to
    the other at once, the result is the library's, and the loss is logged and reported on
    /diagnostics."""
    duration_s = 1.5
    library = _library(duration_s)
    watch = Watch(twin)
    sims = {ns: _simulator(twin, ns) for ns in ("/ka", "/kb")}
    opt = _optimizer(twin, tmp_path, duration_s, min_simulators=2)
    _ready(twin, opt, "/ka/evaluate_batch", "/kb/evaluate_batch")
    _run(twin, opt, sims, lambda: len(watch.progress) >= 1, "generation 0")
    _hold(twin, opt, sims["/ka"])  # busy with its next shard: it will not answer
    _run(twin, opt, sims, lambda: _holding(opt, "/ka/evaluate_batch"), "a shard for /ka")
    _kill(twin, opt, sims["/ka"])
    result = _finish(twin, opt, sims, "the optimiser to finish without /ka")
    _assert_library_result(result, library)
    lost = next(e for e in result["simulator_events"] if e["event"] == "lost" and e["simulator"] == "/ka/evaluate_batch")
    held = re.fullmatch(r"stopped \(its heartbeat left the graph\) with (\d+) designs in flight; "
                        r"re-submitted to /kb/evaluate_batch", lost["detail"])
    assert held and 0 < int(held[1]) < POP, lost
    assert result["resubmitted_shards"] == 1
    assert not any("did not answer" in e["detail"] for e in result["simulator_events"])
    served = result["evaluations_by_simulator"]
    assert served["/kb/evaluate_batch"] > served["/ka/evaluate_batch"] > 0
    assert _recorded(twin, opt, "simulator /ka/evaluate_batch stopped (its heartbeat left the graph) with")
    assert watch.warned("simulator /ka/evaluate_batch stopped"), "the loss is not on /diagnostics"


def test_restarted_simulator_is_readmitted(twin: Any, tmp_path: Path) -> None:
    """The only simulator goes while it holds a shard and is started again under its name: the
    optimiser says its shard waits (none alive) and that it is waiting for a simulator, and
    uses the new one as soon as its heartbeat is alive: no quarantine, no request_timeout_s."""
    from rclpy.parameter import Parameter

    duration_s = 1.5
    library = _library(duration_s)
    watch = Watch(twin)
    opt = _optimizer(twin, tmp_path, duration_s)
    sims = {"/ra": _simulator(twin, "/ra")}
    _ready(twin, opt, "/ra/evaluate_batch")
    _run(twin, opt, sims, lambda: len(watch.progress) >= 1, "generation 0")
    _hold(twin, opt, sims["/ra"])
    _run(twin, opt, sims, lambda: _holding(opt, "/ra/evaluate_batch"), "a shard for /ra")
    _kill(twin, opt, sims["/ra"])
    waits = _recorded(twin, opt, "simulator /ra/evaluate_batch stopped (its heartbeat left the graph) with")
    assert waits and waits[0].endswith("in flight; its shard waits for a simulator (none alive)"), waits
    # with none alive the optimiser waits and says so
    watch.diagnostics.clear()  # (it said "waiting" before the first simulator came, too)
    twin.until(lambda: any(st.name == "hp_twin/truck/optimizer/simulators" and "waiting for a simulator" in st.message
                           for a in watch.diagnostics for st in a.status), sim_s=3.0,
               what="the optimiser to report it is waiting (every 1 s)", step_s=0.05)
    # the same name again, before the optimiser looks at the graph again (a killed process's
    # service stays in the graph for a minute or more; a removed node's leaves at once)
    opt.set_parameters([Parameter("discovery_period_s", value=30.0)])
    sims["/ra"] = again = _simulator(twin, "/ra")
    twin.settle_until(lambda: "/ra/evaluate_batch" in opt.sims.ready(), "the restarted simulator alive")
    restarted_at = twin.now_s
    result = _finish(twin, opt, sims, "the optimiser to finish on the restarted simulator")
    print(f"\nthe run ended {twin.now_s - restarted_at:.2f} s of sim time after the restarted simulator was alive")
    assert _recorded(twin, opt, "simulator /ra/evaluate_batch alive again: re-admitted")
    assert again.exit_code == 0 and not again.heartbeat.refused  # a dead predecessor is not a duplicate
    _assert_library_result(result, library)
    assert result["evaluations_by_simulator"] == {"/ra/evaluate_batch": POP * (1 + GENS) + 1}
    assert twin.now_s - restarted_at < 1.0  # used at once: no request_timeout_s (120 s) and no quarantine


def test_second_simulator_with_the_same_name_is_refused(twin: Any) -> None:
    """Two simulators named /X would run side by side, their ride states interleaved on one
    topic. The second is refused: exit code 2, one line "cannot start: ..."."""
    from hp_msgs.srv import GetSuspensionParams

    watch = Watch(twin)
    first = _simulator(twin, "/dup")
    client = twin.node("duplicate_watch").create_client(GetSuspensionParams, "/dup/get_suspension_params")
    twin.settle_until(client.service_is_ready, "the first simulator")
    second = _simulator(twin, "/dup")
    twin.settle_until(lambda: second.finished, "the second simulator to be refused")
    assert second.exit_code == 2
    refused = watch.heard(twin, "cannot start")
    assert len(refused) == 1, refused
    assert refused[0] == (f"cannot start: a node named /dup/simulator already runs on domain {twin.domain_id} "
                          f"(pid {os.getpid()} on {socket.gethostname()})"), refused[0]
    # the first runs on, unaware
    twin.run_for(1.0, step_s=0.1)
    assert not first.finished and not first.heartbeat.refused
    assert twin.wait_future(client.call_async(GetSuspensionParams.Request()), 1.0, "get_suspension_params").success


def test_a_simulator_killed_during_a_recording_episode_loses_it_at_once(twin: Any, tmp_path: Path) -> None:
    """The baseline's recording episode is out on a simulator busy with it when that simulator
    goes: the recording moves to the other one at once (not after request_timeout_s), and
    every recording still re-scores to its batch fitness."""
    duration_s = 1.5
    watch = Watch(twin)
    sims = {ns: _simulator(twin, ns) for ns in ("/rec_a", "/rec_b")}
    opt = _optimizer(twin, tmp_path, duration_s, pop=4, gens=0, min_simulators=2, record_best=True)
    _ready(twin, opt, "/rec_a/evaluate_batch", "/rec_b/evaluate_batch")
    _run(twin, opt, sims, lambda: opt._recordings and opt._recordings[0].simulator, "the baseline recording to start")
    recording = opt._recordings[0]
    victim = recording.simulator
    survivor = next(ns for ns in sims if ns != victim)
    assert watch.heard(twin, f"recording baseline: episode on {victim}")
    _hold(twin, opt, sims[victim])  # its worker runs the episode: no result until it is done
    _run(twin, opt, sims, lambda: recording._goal_sent, "the episode's goal")
    _kill(twin, opt, sims.pop(victim))
    killed_at = twin.now_s
    moved = f"recording baseline: simulator {victim} died (liveliness lost) during the episode"
    _run(twin, opt, sims, lambda: recording.simulator != victim, "the recording to give up the dead simulator")
    assert watch.heard(twin, moved)
    print(f"\nrecording moved {twin.now_s - killed_at:.2f} s of sim time after the simulator went")
    assert twin.now_s - killed_at <= 0.05  # at its next step: not request_timeout_s (120 s)
    result = _finish(twin, opt, sims)
    recordings = result["recordings"]
    assert recordings[0]["label"] == "baseline" and recordings[0]["simulator"] == survivor, recordings[0]
    for rec in recordings:
        assert "error" not in rec and rec["agree"], rec
        assert rec["samples"] == int(round(duration_s / 1e-3))


def test_a_simulator_whose_first_liveliness_event_never_comes_is_admitted_once_matched_for_two_leases(
        twin: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The middleware's first "alive" event of a heartbeat was seen to never come under load.
    With every liveliness event dropped here, the optimiser admits the simulator once its
    heartbeat publisher has been matched for two leases (wall time), says so, and the run ends
    with the library's result."""
    from hp_ros.nodes.dispatch import SimulatorDispatch

    monkeypatch.setattr(SimulatorDispatch, "_on_liveliness", lambda self, name, event: None)
    duration_s = 1.5
    library = _library(duration_s)
    opt = _optimizer(twin, tmp_path, duration_s, discovery_period_s=0.5)
    sims = {"/la": _simulator(twin, "/la")}
    began = time.monotonic()
    twin.until(lambda: "/la/evaluate_batch" in opt.sims.ready(), sim_s=600.0, what="the simulator admitted", step_s=0.05)
    waited = time.monotonic() - began
    lease_s = sims["/la"].get_parameter("heartbeat_lease_s").value
    assert waited >= 2 * lease_s  # not before two leases of being matched
    result = _finish(twin, opt, sims)
    _assert_library_result(result, library)
    # the admission in the run's record of its simulators (what the log line says too)
    admitted = [e["detail"] for e in result["simulator_events"] if e["event"] == "alive"]
    assert len(admitted) == 1 and re.fullmatch(r"alive \(its heartbeat matched for \d+\.\d s; the middleware's first "
                                                r"liveliness event did not come\)", admitted[0]), admitted
