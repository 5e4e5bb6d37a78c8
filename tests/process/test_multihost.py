"""Simulators on two "hosts" and the optimiser on a third, over DDS across real network
stacks (issue 16): three Linux network namespaces on one bridge (tests/netlab.py),
discovery by multicast with ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``, data over UDP only.

The paper's budget (KOA, 20 x 50, 20 s of class C road) ends with the library's result, bit
for bit; so does a run in which one host's simulator is killed mid-run. Skips, saying why,
where the machine does not allow network namespaces.
"""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from netlab import UDP_ONLY, LabUnavailable, NetLab
from nodes_support import executable

pytestmark = [pytest.mark.ros, pytest.mark.timeout(600)]

POP, GENS, SEED = 20, 50, 0  # the paper's budget: 1 020 evaluations


@pytest.fixture(scope="module")
def library() -> Any:
    from hp_optimizer.optimize import minimize
    from hp_optimizer.problem import SuspensionProblem
    from hp_sim.config import TwinConfig

    problem = SuspensionProblem(TwinConfig())
    return minimize(problem.evaluate, problem.bounds, "koa", budget=POP * (1 + GENS), seed=SEED, pop_size=POP)


@pytest.fixture
def lab() -> Any:
    try:
        with NetLab(3) as net:
            yield net
    except LabUnavailable as err:
        pytest.skip(f"no network namespaces on this machine: {err}")


def _env() -> dict[str, str]:
    env = dict(os.environ, ROS_DOMAIN_ID="17", ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET", **UDP_ONLY)
    for name in ("ROS_STATIC_PEERS", "ROS_LOCALHOST_ONLY", "ROS_DISCOVERY_SERVER"):
        env.pop(name, None)
    return env


def _study(lab: NetLab, out: Path, kill_at_generation: int | None = None) -> tuple[dict, str, float]:
    env = _env()
    sims = [lab.start(h, [executable("hp_ros", "simulator"), "--ros-args", "-r", f"__ns:=/host{h + 1}",
                          "-p", "num_threads:=1", "-p", "publish_clock:=false"], env, out / f"sim{h + 1}.log")
            for h in (0, 1)]
    log = out / "optimizer.log"
    opt = lab.start(2, [executable("hp_ros", "optimizer"), "--ros-args", "-p", f"population_size:={POP}",
                        "-p", f"generations:={GENS}", "-p", f"seed:={SEED}", "-p", "min_simulators:=2",
                        "-p", f"output_dir:={out / 'opt'}"], env, log)
    t0 = time.monotonic()
    killed = kill_at_generation is None
    while opt.poll() is None:
        assert time.monotonic() - t0 < 400, "the study did not end:\n" + log.read_text()[-3000:]
        if not killed and f"generation {kill_at_generation}:" in log.read_text():
            os.killpg(sims[0].pid, signal.SIGKILL)
            killed = True
        time.sleep(0.1)
    took = time.monotonic() - t0
    text = log.read_text()
    assert opt.returncode == 0, text[-3000:]
    return json.loads((out / "opt" / "result.json").read_text()), text, took


def _assert_library(result: dict, library: Any) -> None:
    assert result["evaluations"] == POP * (1 + GENS)
    np.testing.assert_array_equal(np.array(result["best"]["x"]), library.x_best)
    assert result["best"]["fitness"] == library.f_best
    assert result["history"]["best_fitness"] == library.history.best_fitness.tolist()


def test_paper_budget_over_three_hosts_equals_the_library(lab: NetLab, library: Any, tmp_path: Path) -> None:
    result, log, _ = _study(lab, tmp_path)
    _assert_library(result, library)
    assert "simulator /host1/evaluate_batch alive" in log and "simulator /host2/evaluate_batch alive" in log
    sent = [lab.bytes(h)[1] for h in range(3)]
    # both simulator hosts answered over the wire: 1 020 RunMetrics replies are ~1 MB in all
    assert min(sent[0], sent[1]) > 100_000, sent


def test_killing_one_hosts_simulator_mid_run_gives_the_library_result(lab: NetLab, library: Any, tmp_path: Path) -> None:
    result, log, _ = _study(lab, tmp_path, kill_at_generation=10)
    _assert_library(result, library)
    after = log.split("generation 10:")[1]
    assert "simulator /host1/evaluate_batch died (liveliness lost)" in after, after[-2000:]
    assert "re-submitted to /host2/evaluate_batch" in after or "its shard waits" in after, after[-2000:]


@pytest.fixture
def lab_without_multicast() -> Any:
    try:
        with NetLab(3, multicast=False) as net:
            yield net
    except LabUnavailable as err:
        pytest.skip(f"no network namespaces on this machine: {err}")


def test_without_multicast_a_discovery_server_joins_the_hosts(lab_without_multicast: NetLab, tmp_path: Path) -> None:
    """Fast DDS's discovery server (shipped with the wheels) on host 3: the simulators and the
    optimiser find each other through it; without it, on this network, nothing is found."""
    import shutil

    from hp_optimizer.optimize import minimize
    from hp_optimizer.problem import SuspensionProblem
    from hp_sim.config import RunConfig, TwinConfig

    lab = lab_without_multicast
    small = ["-p", "population_size:=6", "-p", "generations:=3", "-p", "duration_s:=4.0", "-p", "warmup_s:=1.0"]

    def study(env: dict[str, str], out: Path) -> tuple[int, str]:
        lab.start(0, [executable("hp_ros", "simulator"), "--ros-args", "-r", "__ns:=/host1", "-p", "num_threads:=1",
                      "-p", "publish_clock:=false"], env, out / "sim.log")
        opt = lab.start(2, [executable("hp_ros", "optimizer"), "--ros-args", *small, "-p", "wait_for_simulators_s:=10.0",
                            "-p", f"output_dir:={out / 'opt'}"], env, out / "optimizer.log")
        opt.wait(timeout=120)
        return opt.returncode, (out / "optimizer.log").read_text()

    (tmp_path / "alone").mkdir()
    code, log = study(_env(), tmp_path / "alone")
    assert code == 1 and "no live simulator offering" in log, log[-2000:]  # the control: no multicast, no discovery
    lab.close_processes()

    server = shutil.which("fast-discovery-server")
    assert server is not None, "Fast DDS's fast-discovery-server is not in the environment"
    env = dict(_env(), ROS_DISCOVERY_SERVER=f"{lab.address(2)}:11811",
               ROS_SUPER_CLIENT="TRUE")  # a super client sees the whole graph (the optimiser searches it)
    lab.start(2, [server, "42", "-i", "0", "-l", lab.address(2), "-p", "11811"], env, tmp_path / "server.log")
    (tmp_path / "served").mkdir()
    code, log = study(env, tmp_path / "served")
    assert code == 0, log[-2000:]
    problem = SuspensionProblem(TwinConfig(run=RunConfig(duration_s=4.0, warmup_s=1.0)))
    library = minimize(problem.evaluate, problem.bounds, "koa", budget=24, seed=0, pop_size=6)
    result = json.loads((tmp_path / "served" / "opt" / "result.json").read_text())
    np.testing.assert_array_equal(np.array(result["best"]["x"]), library.x_best)
