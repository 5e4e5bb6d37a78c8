"""The optimiser node with real simulator processes: same result as the library, spread and failover.

A small problem (population 6, 3 generations, a few seconds of class C road) is run through
ROS and compared, bit for bit, with ``hp_optimizer.optimize.minimize`` on the library's
``SuspensionProblem`` with the same seed and road. Then the findings of issue 11 ("a dead
simulator noticed only after two minutes"), at the default ``request_timeout_s``: one of two
simulators is killed (SIGKILL) mid-run, and the single simulator of a run is killed and
restarted under its name; both runs end with the library's result, within seconds of the
kill, and the optimiser's log says who died and where the designs went. A second simulator
of the same name is refused at start.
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
from nodes_support import WAIT_S, Processes, all_alive, call, wait_service

pytestmark = [pytest.mark.ros, pytest.mark.timeout(400)]

POP, GENS, SEED, ROAD_SEED, WARMUP_S = 6, 3, 7, 2, 1.0
#: The kill test: long enough a run that the death notice (a few seconds) is a fraction of it;
#: shards of 4 designs, 2 threads each, on 2 cores. The kill lands after 60 % of the run: the
#: rest, on the survivor alone, takes up to twice as long when other work shares the cores.
KILL_POP, KILL_GENS, KILL_DURATION_S, KILL_AFTER_GENERATION = 8, 24, 60.0, 14


def _env(domain_id: int) -> dict[str, str]:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env.pop("ROS_STATIC_PEERS", None)
    return env


def _library(duration_s: float, pop: int = POP, gens: int = GENS) -> Any:
    from hp_optimizer.optimize import minimize
    from hp_optimizer.problem import SuspensionProblem
    from hp_sim.config import RoadConfig, RunConfig, TwinConfig

    problem = SuspensionProblem(TwinConfig(run=RunConfig(duration_s=duration_s, warmup_s=WARMUP_S),
                                           road=RoadConfig(road_seed=ROAD_SEED)))
    return minimize(problem.evaluate, problem.bounds, "koa", budget=pop * (1 + gens), seed=SEED, pop_size=pop)


def _optimizer(procs: Processes, out: Path, duration_s: float, *extra: str, pop: int = POP, gens: int = GENS) -> Any:
    return procs.start("hp_ros", "optimizer", "-p", f"population_size:={pop}", "-p", f"generations:={gens}",
                       "-p", f"seed:={SEED}", "-p", f"road_seed:={ROAD_SEED}", "-p", f"duration_s:={duration_s}",
                       "-p", f"warmup_s:={WARMUP_S}", "-p", f"output_dir:={out}", *extra)


def _simulator(procs: Processes, ns: str, threads: str = "num_threads:=1") -> Any:
    return procs.start("hp_ros", "simulator", "-r", f"__ns:={ns}", "-p", threads, "-p", "publish_clock:=false")


def _wait_exit(ros: Any, process: Any, what: str, timeout_s: float = 3 * WAIT_S) -> int:
    ros.spin_until(lambda: process.process.poll() is not None, timeout_s, what)
    return process.process.returncode


def _assert_library_result(result: dict, library: Any, pop: int = POP, gens: int = GENS) -> None:
    assert result["algorithm"] == "koa" and result["evaluations"] == pop * (1 + gens)
    np.testing.assert_array_equal(np.array(result["best"]["x"]), library.x_best)  # the very same design
    assert result["best"]["fitness"] == library.f_best
    assert result["history"]["best_fitness"] == library.history.best_fitness.tolist()
    assert result["history"]["evaluations"] == library.history.evaluations.tolist()


def _progress_listener(ros: Any, name: str) -> tuple[Any, list, list]:
    from diagnostic_msgs.msg import DiagnosticArray

    from hp_msgs.msg import OptimizerProgress
    from hp_ros.qos import latched_qos

    node = ros.node(name)
    progress: list[Any] = []
    diagnostics: list[Any] = []
    node.create_subscription(OptimizerProgress, "/optimizer_progress", progress.append, latched_qos(10))
    node.create_subscription(DiagnosticArray, "/diagnostics", diagnostics.append, 100)
    return node, progress, diagnostics


def _wait_matched(ros: Any, node: Any, opt: Any) -> None:
    alive = all_alive(opt)
    ros.spin_until(lambda: alive() and node.count_publishers("/optimizer_progress") >= 1
                   and node.count_publishers("/diagnostics") >= 1, WAIT_S, "the optimiser's publishers")


def test_small_optimisation_through_ros_equals_library_minimize(ros: Any, ros_domain_id: int, tmp_path: Path) -> None:
    from hp_msgs.srv import GetSuspensionParams

    duration_s = 3.0
    library = _library(duration_s)
    procs = Processes(_env(ros_domain_id))
    try:
        node, progress, _ = _progress_listener(ros, "optimizer_watch")
        sims = [_simulator(procs, "/opt_a"), _simulator(procs, "/opt_b")]
        opt = _optimizer(procs, tmp_path, duration_s, "-p", "min_simulators:=2", "-p", "record_best:=true")
        alive = all_alive(*sims)
        ros.spin_until(lambda: alive() and opt.process.poll() is not None, 3 * WAIT_S, "the optimiser to finish")
        assert opt.process.returncode == 0, opt.output
        result = json.loads((tmp_path / "result.json").read_text())
        _assert_library_result(result, library)
        # the generations were spread over both simulators
        served = result["evaluations_by_simulator"]
        assert set(served) == {"/opt_a/evaluate_batch", "/opt_b/evaluate_batch"} and min(served.values()) > 0
        assert sum(served.values()) == POP * (1 + GENS) + 1  # and the baseline
        # progress after every generation, ending at the best
        ros.spin_until(lambda: len(progress) >= GENS + 1, WAIT_S, "progress of every generation")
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
        # the best parameters file is one a simulator loads
        loaded = procs.start("hp_ros", "simulator", "-r", "__ns:=/loaded", "--params-file", str(tmp_path / "best_params.yaml"))
        client = node.create_client(GetSuspensionParams, "/loaded/get_suspension_params")
        wait_service(ros, client, [loaded], "the simulator started with best_params.yaml")
        params = call(ros, client, GetSuspensionParams.Request(), "get_suspension_params").params
        got = [getattr(getattr(params, a), f) for a in ("front", "rear")
               for f in ("charge_pressure_pa", "gas_volume_m3", "orifice_diameter_m")]
        assert got == library.x_best.tolist()
    finally:
        procs.close()


def test_killed_simulator_is_noticed_within_seconds(ros: Any, ros_domain_id: int, tmp_path: Path) -> None:
    """Issue 11: a SIGKILLed simulator's service stays in the graph for a minute and more, and
    request_timeout_s (120 s) used to be the only way its work got back. Its heartbeat's
    liveliness (2 s lease) gives it away within seconds: its designs go to the other simulator,
    the result is the library's, and the run takes less than twice the undisturbed run."""
    pop, gens, duration_s = KILL_POP, KILL_GENS, KILL_DURATION_S
    library = _library(duration_s, pop, gens)
    procs = Processes(_env(ros_domain_id))
    try:
        victim, survivor = (_simulator(procs, ns, "num_threads:=2") for ns in ("/ka", "/kb"))  # either uses both cores
        args = ("-p", "min_simulators:=2")  # request_timeout_s: the default
        undisturbed = _optimizer(procs, tmp_path / "undisturbed", duration_s, *args, pop=pop, gens=gens)
        assert _wait_exit(ros, undisturbed, "the undisturbed run") == 0, undisturbed.output
        calm = json.loads((tmp_path / "undisturbed" / "result.json").read_text())
        _assert_library_result(calm, library, pop, gens)
        assert calm["resubmitted_shards"] == 0 and min(calm["evaluations_by_simulator"].values()) > 0

        node, progress, diagnostics = _progress_listener(ros, "failover_watch")  # (after the first run's progress)
        opt = _optimizer(procs, tmp_path / "killed", duration_s, *args, pop=pop, gens=gens)
        _wait_matched(ros, node, opt)
        ros.spin_until(lambda: all_alive(victim, survivor, opt)() and len(progress) > KILL_AFTER_GENERATION,
                       3 * WAIT_S, f"generation {KILL_AFTER_GENERATION}")
        victim.kill()  # SIGKILL: no goodbye on the graph, its pending request never answered
        killed_at = time.monotonic()
        died = "simulator /ka/evaluate_batch died (liveliness lost)"
        noticed_s = ros.spin_until(lambda: opt.check_alive() and died in opt.output, 3 * WAIT_S, "the death notice")
        assert _wait_exit(ros, opt, "the optimiser to finish without the killed simulator") == 0, opt.output
        result = json.loads((tmp_path / "killed" / "result.json").read_text())
        _assert_library_result(result, library, pop, gens)
        print(f"undisturbed {calm['wall_time_s']:.2f} s, killed {result['wall_time_s']:.2f} s, death noticed "
              f"{noticed_s:.2f} s after SIGKILL ({time.monotonic() - killed_at:.2f} s to the end)")
        assert noticed_s < 5 * 2.0  # five leases: seconds, not request_timeout_s
        assert result["wall_time_s"] < 2 * calm["wall_time_s"], (calm["wall_time_s"], result["wall_time_s"])
        # the log tells what happened: who died, with how many designs, where they went
        line = next(ln for ln in opt.output.splitlines() if died in ln)
        held = re.search(r"with (\d+) designs in flight; (.*)$", line)
        assert held and 0 < int(held[1]) <= pop, line
        if "re-submitted to /kb/evaluate_batch" not in held[2]:
            assert "waits for a simulator (busy: /kb/evaluate_batch)" in held[2], line
            assert f"simulator /kb/evaluate_batch took over the {held[1]} designs of /ka/evaluate_batch" in opt.output
        assert "none alive" not in opt.output and "did not answer" not in opt.output
        assert result["resubmitted_shards"] == 1
        served = result["evaluations_by_simulator"]
        assert served["/kb/evaluate_batch"] > served.get("/ka/evaluate_batch", 0)
        assert any(e["event"] == "lost" and e["simulator"] == "/ka/evaluate_batch" and "died" in e["detail"]
                   for e in result["simulator_events"])
        warned = [st for a in diagnostics for st in a.status
                  if st.name == "/optimizer: simulators" and st.level == b"\x01" and died in st.message]
        assert warned, "the optimiser did not report the dead simulator on /diagnostics"
    finally:
        procs.close()


def test_restarted_simulator_is_readmitted(ros: Any, ros_domain_id: int, tmp_path: Path) -> None:
    """Issue 11: the only simulator, killed and restarted under the same name, used to be
    quarantined silently for 3 x request_timeout_s; it is used again as soon as it is alive."""
    duration_s = 20.0
    library = _library(duration_s)
    procs = Processes(_env(ros_domain_id))
    try:
        node, progress, diagnostics = _progress_listener(ros, "readmit_watch")
        opt = _optimizer(procs, tmp_path, duration_s)  # request_timeout_s: the default
        _wait_matched(ros, node, opt)
        first = _simulator(procs, "/ra")
        ros.spin_until(lambda: all_alive(first, opt)() and len(progress) >= 1, 3 * WAIT_S, "generation 0")
        first.kill()
        ros.spin_until(lambda: opt.check_alive() and "simulator /ra/evaluate_batch died (liveliness lost)" in opt.output,
                       3 * WAIT_S, "the death notice")
        diagnostics.clear()  # (it said "waiting" before the first simulator came, too)
        # with no simulator left the optimiser waits and says so
        assert re.search(r"/ra/evaluate_batch died \(liveliness lost\) with \d+ designs in flight; its shard waits "
                         r"for a simulator \(none alive\)", opt.output), opt.output
        ros.spin_until(lambda: opt.check_alive() and any(
            st.name == "/optimizer: simulators" and "waiting for a simulator" in st.message
            for a in diagnostics for st in a.status), WAIT_S, "the optimiser to report it is waiting")
        again = _simulator(procs, "/ra")  # the same name
        # used again as soon as it is alive: the run ends well before request_timeout_s
        assert _wait_exit(ros, opt, "the optimiser to finish on the restarted simulator", WAIT_S) == 0, opt.output
        again.check_alive()
        assert "simulator /ra/evaluate_batch alive again: re-admitted" in opt.output
        assert "cannot start" not in again.output  # a dead predecessor does not count as a duplicate
        result = json.loads((tmp_path / "result.json").read_text())
        _assert_library_result(result, library)
        assert result["evaluations_by_simulator"] == {"/ra/evaluate_batch": POP * (1 + GENS) + 1}
    finally:
        procs.close()


def test_second_simulator_with_the_same_name_is_refused(ros: Any, ros_domain_id: int) -> None:
    """Issue 11: two simulators named /X used to run side by side, their ride states
    interleaved on one topic. The second is refused: exit 2, one line "cannot start: ..."."""
    from hp_msgs.srv import GetSuspensionParams

    procs = Processes(_env(ros_domain_id))
    try:
        node = ros.node("duplicate_watch")
        first = _simulator(procs, "/dup")
        client = node.create_client(GetSuspensionParams, "/dup/get_suspension_params")
        wait_service(ros, client, [first], "the first simulator")
        second = _simulator(procs, "/dup")
        assert _wait_exit(ros, second, "the second simulator to be refused", WAIT_S) == 2, second.output
        refused = [line for line in second.output.splitlines() if "cannot start" in line]
        assert len(refused) == 1, second.output
        assert refused[0].endswith(f"cannot start: a node named /dup/simulator already runs on domain {ros_domain_id} "
                                   f"(pid {first.pid} on {socket.gethostname()})"), refused[0]
        assert "Traceback" not in second.output
        # the first runs on, unaware
        first.check_alive()
        assert call(ros, client, GetSuspensionParams.Request(), "get_suspension_params").success
        assert "cannot start" not in first.output
    finally:
        procs.close()


def test_a_simulator_killed_during_a_recording_episode_loses_it_at_once(ros: Any, ros_domain_id: int,
                                                                         tmp_path: Path) -> None:
    """record_best's episode on a simulator that died used to wait out request_timeout_s
    (120 s): the recording now moves to a live simulator as soon as the heartbeat is lost,
    and every recording still re-scores to its batch fitness."""
    duration_s = 60.0  # an episode long enough to be killed in the middle of
    procs = Processes(_env(ros_domain_id))
    try:
        sims = {ns: _simulator(procs, ns, "num_threads:=1") for ns in ("/rec_a", "/rec_b")}
        opt = _optimizer(procs, tmp_path, duration_s, "-p", "min_simulators:=2", "-p", "record_best:=true",
                         pop=4, gens=0)
        opened = re.compile(r"recording baseline: episode on (/rec_[ab])")
        ros.spin_until(lambda: opt.check_alive() and opened.search(opt.output) is not None, 3 * WAIT_S,
                       "the baseline recording to start")
        found = opened.search(opt.output)
        assert found is not None
        victim = found[1]
        survivor = next(ns for ns in sims if ns != victim)
        ros.spin_until(lambda: (tmp_path / "recordings" / "baseline").exists(), WAIT_S, "the recording's bag")
        time.sleep(1.0)  # the goal is out (0.5 s after the match) and the episode runs
        sims[victim].kill()
        moved = f"recording baseline: simulator {victim} died (liveliness lost) during the episode"
        noticed_s = ros.spin_until(lambda: opt.check_alive() and moved in opt.output, 3 * WAIT_S,
                                   "the recording to give up the dead simulator")
        assert _wait_exit(ros, opt, "the optimiser to finish") == 0, opt.output
        result = json.loads((tmp_path / "result.json").read_text())
        print(f"recording moved {noticed_s:.2f} s after SIGKILL")
        assert noticed_s < 5 * 2.0  # a few heartbeat leases, not request_timeout_s
        recordings = result["recordings"]
        assert recordings[0]["label"] == "baseline" and recordings[0]["simulator"] == survivor, recordings[0]
        for rec in recordings:
            assert "error" not in rec and rec["agree"], rec
            assert rec["samples"] == int(round(duration_s / 1e-3))
    finally:
        procs.close()
