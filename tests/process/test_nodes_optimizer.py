"""The optimiser node with real simulator processes: same result as the library, spread and failover.

A small problem (population 6, 3 generations, a few seconds of class C road) is run through
ROS and compared, bit for bit, with ``hp_optimizer.optimize.minimize`` on the library's
``SuspensionProblem`` with the same seed and road. Then one of two simulators is killed
(SIGKILL) mid-run, and the single simulator of a run is killed and replaced: both runs
still end with the library's result.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from nodes_support import WAIT_S, Processes, all_alive, call, wait_service

pytestmark = [pytest.mark.ros, pytest.mark.timeout(400)]

POP, GENS, SEED, ROAD_SEED, WARMUP_S = 6, 3, 7, 2, 1.0


def _env(domain_id: int) -> dict[str, str]:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env.pop("ROS_STATIC_PEERS", None)
    return env


def _library(duration_s: float) -> Any:
    from hp_optimizer.optimize import minimize
    from hp_optimizer.problem import SuspensionProblem
    from hp_sim.config import RoadConfig, RunConfig, TwinConfig

    problem = SuspensionProblem(TwinConfig(run=RunConfig(duration_s=duration_s, warmup_s=WARMUP_S),
                                           road=RoadConfig(road_seed=ROAD_SEED)))
    return minimize(problem.evaluate, problem.bounds, "koa", budget=POP * (1 + GENS), seed=SEED, pop_size=POP)


def _optimizer(procs: Processes, out: Path, duration_s: float, *extra: str) -> Any:
    return procs.start("hp_ros", "optimizer", "-p", f"population_size:={POP}", "-p", f"generations:={GENS}",
                       "-p", f"seed:={SEED}", "-p", f"road_seed:={ROAD_SEED}", "-p", f"duration_s:={duration_s}",
                       "-p", f"warmup_s:={WARMUP_S}", "-p", f"output_dir:={out}", *extra)


def _simulator(procs: Processes, ns: str) -> Any:
    return procs.start("hp_ros", "simulator", "-r", f"__ns:={ns}", "-p", "num_threads:=1", "-p", "publish_clock:=false")


def _wait_exit(ros: Any, process: Any, what: str, timeout_s: float = 3 * WAIT_S) -> int:
    ros.spin_until(lambda: process.process.poll() is not None, timeout_s, what)
    return process.process.returncode


def _assert_library_result(result: dict, library: Any) -> None:
    assert result["algorithm"] == "koa" and result["evaluations"] == POP * (1 + GENS)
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


def test_killing_one_of_two_simulators_mid_run_gives_the_same_result(ros: Any, ros_domain_id: int, tmp_path: Path) -> None:
    duration_s = 20.0  # a generation takes long enough that the run is far from over when the kill lands
    library = _library(duration_s)  # first: the test must react to generation 0 at once
    procs = Processes(_env(ros_domain_id))
    try:
        node, progress, diagnostics = _progress_listener(ros, "failover_watch")
        victim = _simulator(procs, "/fo_a")
        opt = _optimizer(procs, tmp_path, duration_s, "-p", "min_simulators:=2", "-p", "request_timeout_s:=3.0")
        _wait_matched(ros, node, opt)  # so that generation 0's progress reaches this test at once
        survivor = _simulator(procs, "/fo_b")  # the run starts with the second simulator
        ros.spin_until(lambda: all_alive(victim, survivor, opt)() and len(progress) >= 1, 3 * WAIT_S, "generation 0")
        victim.kill()  # SIGKILL: no goodbye on the graph, its pending request never answered
        assert _wait_exit(ros, opt, "the optimiser to finish without the killed simulator") == 0, opt.output
        result = json.loads((tmp_path / "result.json").read_text())
        _assert_library_result(result, library)
        assert result["resubmitted_shards"] >= 1
        assert any(e["event"] == "lost" and e["simulator"] == "/fo_a/evaluate_batch" for e in result["simulator_events"])
        assert result["evaluations_by_simulator"]["/fo_b/evaluate_batch"] > result["evaluations_by_simulator"].get(
            "/fo_a/evaluate_batch", 0)
        warned = [st for a in diagnostics for st in a.status
                  if st.name == "/optimizer: simulators" and st.level == b"\x01" and "/fo_a/evaluate_batch" in st.message]
        assert warned, "the optimiser did not report the lost simulator on /diagnostics"
    finally:
        procs.close()


def test_the_optimiser_waits_for_a_simulator_to_return(ros: Any, ros_domain_id: int, tmp_path: Path) -> None:
    duration_s = 20.0
    library = _library(duration_s)
    procs = Processes(_env(ros_domain_id))
    try:
        node, progress, diagnostics = _progress_listener(ros, "return_watch")
        opt = _optimizer(procs, tmp_path, duration_s, "-p", "request_timeout_s:=3.0")
        _wait_matched(ros, node, opt)
        first = _simulator(procs, "/ret_a")
        ros.spin_until(lambda: all_alive(first, opt)() and len(progress) >= 1, 3 * WAIT_S, "generation 0")
        first.kill()
        # with no simulator left the optimiser waits and says so
        ros.spin_until(lambda: opt.check_alive() and any(
            st.name == "/optimizer: simulators" and "waiting for a simulator" in st.message
            for a in diagnostics for st in a.status), 3 * WAIT_S, "the optimiser to report it is waiting")
        assert opt.process.poll() is None
        second = _simulator(procs, "/ret_b")
        assert _wait_exit(ros, opt, "the optimiser to finish on the new simulator") == 0, opt.output
        second.check_alive()
        result = json.loads((tmp_path / "result.json").read_text())
        _assert_library_result(result, library)
        assert result["evaluations_by_simulator"]["/ret_b/evaluate_batch"] > 0
    finally:
        procs.close()
