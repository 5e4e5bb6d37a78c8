"""A SIGKILLed simulator process, noticed by its heartbeat's liveliness: the optimiser and two
simulators as processes; one simulator is killed (SIGKILL: no goodbye on the graph, its
pending request never answered) after the first generation. Its service stays in the ROS
graph for a minute or more; its heartbeat's liveliness (2 s lease, asserted by the
middleware's own thread) gives it away within seconds: the log says "died (liveliness lost)",
its designs go to the other simulator, and the run ends with the library's result, long
before ``request_timeout_s`` (the default, 120 s). The wall seconds from the kill to the
notice are printed. The optimiser's behaviour around a simulator's loss (re-submission, the
log, /diagnostics, re-admission, recordings) is tested on the harness:
tests/harness/test_optimizer.py."""

from __future__ import annotations

import json
import re
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from nodes_support import Processes, all_alive

pytestmark = [pytest.mark.ros, pytest.mark.timeout(120)]

POP, GENS, SEED, ROAD_SEED, DURATION_S, WARMUP_S = 6, 10, 7, 2, 10.0, 1.0
#: Bound of the waits for start-up and for the end of the run on a loaded 2-core machine [s].
WAIT_S = 60.0
#: Bound of the wait for the death notice [s]: a few heartbeat leases, far below request_timeout_s.
NOTICE_BOUND_S = 30.0


def _library() -> Any:
    from hp_optimizer.optimize import minimize
    from hp_optimizer.problem import SuspensionProblem
    from hp_sim.config import RoadConfig, RunConfig, TwinConfig

    problem = SuspensionProblem(TwinConfig(run=RunConfig(duration_s=DURATION_S, warmup_s=WARMUP_S),
                                           road=RoadConfig(road_seed=ROAD_SEED)))
    return minimize(problem.evaluate, problem.bounds, "koa", budget=POP * (1 + GENS), seed=SEED, pop_size=POP)


@pytest.mark.slow(seconds=10)
def test_a_killed_simulator_process_is_noticed_by_liveliness_and_the_run_ends_as_the_library(
        ros: Any, tmp_path: Path) -> None:
    from diagnostic_msgs.msg import DiagnosticArray

    from hp_msgs.msg import OptimizerProgress
    from hp_ros.qos import latched_qos

    library = _library()
    procs = Processes(ros.env)
    node = ros.node("failover_watch")
    progress: list[Any] = []
    diagnostics: list[Any] = []
    node.create_subscription(OptimizerProgress, "/optimizer_progress", progress.append, latched_qos(10))
    node.create_subscription(DiagnosticArray, "/diagnostics", diagnostics.append, 100)
    try:
        victim, survivor = (procs.start("hp_ros", "simulator", "-r", f"__ns:={ns}", "-p", "num_threads:=1",
                                        "-p", "publish_clock:=false") for ns in ("/ka", "/kb"))
        opt = procs.start("hp_ros", "optimizer", "-p", f"population_size:={POP}", "-p", f"generations:={GENS}",
                          "-p", f"seed:={SEED}", "-p", f"road_seed:={ROAD_SEED}", "-p", f"duration_s:={DURATION_S}",
                          "-p", f"warmup_s:={WARMUP_S}", "-p", "min_simulators:=2", "-p", f"output_dir:={tmp_path}")
        alive = all_alive(victim, survivor, opt)
        ros.spin_until(lambda: alive() and len(progress) >= 1, WAIT_S, "generation 0")
        victim.kill()  # SIGKILL
        killed_at = time.monotonic()
        died = "simulator /ka/evaluate_batch died (liveliness lost)"
        noticed_s = ros.spin_until(lambda: opt.check_alive() and died in opt.output, NOTICE_BOUND_S, "the death notice")
        ros.spin_until(lambda: opt.process.poll() is not None, WAIT_S, "the optimiser to finish without /ka")
        assert opt.process.returncode == 0, opt.output
        print(f"\ndeath noticed {noticed_s:.2f} s (wall) after SIGKILL; the run ended "
              f"{time.monotonic() - killed_at:.2f} s after it")
    finally:
        procs.close()
    result = json.loads((tmp_path / "result.json").read_text())
    assert result["evaluations"] == POP * (1 + GENS)
    np.testing.assert_array_equal(np.array(result["best"]["x"]), library.x_best)  # the very same design
    assert result["best"]["fitness"] == library.f_best
    assert result["history"]["best_fitness"] == library.history.best_fitness.tolist()
    # the log tells what happened: who died, with how many designs, where they went
    line = next(ln for ln in opt.output.splitlines() if died in ln)
    held = re.search(r"with (\d+) designs in flight; (.*)$", line)
    assert held and 0 < int(held[1]) <= POP, line
    if "re-submitted to /kb/evaluate_batch" not in held[2]:
        assert "waits for a simulator (busy: /kb/evaluate_batch)" in held[2], line
        assert f"simulator /kb/evaluate_batch took over the {held[1]} designs of /ka/evaluate_batch" in opt.output
    assert "none alive" not in opt.output and "did not answer" not in opt.output
    assert result["resubmitted_shards"] == 1
    served = result["evaluations_by_simulator"]
    assert served["/kb/evaluate_batch"] > served.get("/ka/evaluate_batch", 0)
    assert any(e["event"] == "lost" and e["simulator"] == "/ka/evaluate_batch" and "died (liveliness lost)" in e["detail"]
               for e in result["simulator_events"])
    warned = [st for a in diagnostics for st in a.status
              if st.name == "hp_twin/truck/optimizer/simulators" and st.level == b"\x01" and died in st.message]
    assert warned, "the optimiser did not report the dead simulator on /diagnostics"
