"""Simulators on two "hosts" and the optimiser on a third, over DDS across real network
stacks: three Linux network namespaces on one bridge (tests/netlab.py), data over UDP only.

A study (KOA, the paper's road: 20 s of class C; a small budget, 6 x (1 + 3)) ends with the
library's result, bit for bit, each simulator host answering over the wire: found by
multicast discovery (``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``), and, on a network without
multicast, through Fast DDS's discovery server on the optimiser's host (an optimiser beside it
without the server finds no simulator there: the control). The budget does not
change what crosses the wire (EvaluateBatch requests and replies, heartbeats): the paper's
1 020 evaluations are a benchmark's business. A simulator killed mid-run is
tests/process/test_optimizer_failover.py (liveliness does not depend on the network).
Skips, saying why, where the machine does not allow network namespaces.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from netlab import UDP_ONLY, LabUnavailable, NetLab
from nodes_support import executable

pytestmark = [pytest.mark.ros, pytest.mark.timeout(120)]

POP, GENS, SEED = 6, 3, 0
#: Bound of one study's wall time (start-up included) on a loaded 2-core machine [s].
STUDY_BOUND_S = 60.0


def _library() -> Any:
    from hp_optimizer.optimize import minimize
    from hp_optimizer.problem import SuspensionProblem
    from hp_sim.config import TwinConfig

    problem = SuspensionProblem(TwinConfig())
    return minimize(problem.evaluate, problem.bounds, "koa", budget=POP * (1 + GENS), seed=SEED, pop_size=POP)


def _env(**extra: str) -> dict[str, str]:
    env = dict(os.environ, ROS_DOMAIN_ID="17", ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET", **UDP_ONLY, **extra)
    for name in ("ROS_STATIC_PEERS", "ROS_LOCALHOST_ONLY", "ROS_DISCOVERY_SERVER", "ROS_SUPER_CLIENT"):
        if name not in extra:
            env.pop(name, None)
    return env


def _study(lab: NetLab, out: Path, env: dict[str, str], others: dict[str, tuple[Any, Path]] | None = None
           ) -> tuple[dict, str, float]:
    """The study over the lab; ``others``: processes already running for it (named, with their
    logs), reported with the simulators' when the study does not end."""
    procs = dict(others or {})
    for h in (0, 1):
        log = out / f"sim{h + 1}.log"
        procs[f"simulator on host {h + 1}"] = (
            lab.start(h, [executable("hp_ros", "simulator"), "--ros-args", "-r", f"__ns:=/host{h + 1}",
                          "-p", "num_threads:=1", "-p", "publish_clock:=false"], env, log), log)
    log = out / "optimizer.log"
    opt = lab.start(2, [executable("hp_ros", "optimizer"), "--ros-args", "-p", f"population_size:={POP}",
                        "-p", f"generations:={GENS}", "-p", f"seed:={SEED}", "-p", "min_simulators:=2",
                        "-p", f"output_dir:={out / 'opt'}"], env, log)
    t0 = time.monotonic()
    while opt.poll() is None:
        assert time.monotonic() - t0 < STUDY_BOUND_S, "the study did not end:\n" + log.read_text()[-3000:] + "".join(
            f"\n--- {name} ({'running' if p.poll() is None else f'exit {p.returncode}'}):\n{path.read_text()[-1500:]}"
            for name, (p, path) in procs.items())
        time.sleep(0.1)  # (the processes run in their own namespaces: nothing of ours to spin)
    took = time.monotonic() - t0
    text = log.read_text()
    assert opt.returncode == 0, text[-3000:]
    return json.loads((out / "opt" / "result.json").read_text()), text, took


def _discovery_server(lab: NetLab, host: int, env: dict[str, str], log: Path) -> Any:
    """Fast DDS's discovery server on ``host``, once it says it runs (its port is open)."""
    server = shutil.which("fast-discovery-server")
    assert server is not None, "Fast DDS's fast-discovery-server is not in the environment"
    proc = lab.start(host, [server, "42", "-i", "0", "-l", lab.address(host), "-p", "11811"], env, log)
    deadline = time.monotonic() + 20.0
    while "Server started" not in log.read_text():
        assert proc.poll() is None, f"the discovery server exited with {proc.returncode}:\n{log.read_text()}"
        assert time.monotonic() < deadline, f"the discovery server did not start in 20 s:\n{log.read_text()}"
        time.sleep(0.05)  # (a process in the lab's namespace: nothing of ours to spin)
    return proc


def _assert_over_the_wire(lab: NetLab, result: dict, log: str, library: Any) -> None:
    assert result["evaluations"] == POP * (1 + GENS)
    np.testing.assert_array_equal(np.array(result["best"]["x"]), library.x_best)
    assert result["best"]["fitness"] == library.f_best
    assert result["history"]["best_fitness"] == library.history.best_fitness.tolist()
    assert "simulator /host1/evaluate_batch alive" in log and "simulator /host2/evaluate_batch alive" in log
    served = result["evaluations_by_simulator"]
    assert min(served.get(f"/host{h}/evaluate_batch", 0) for h in (1, 2)) > 0, served
    # each simulator host's replies crossed its interface: a RunMetrics reply is about 1 kB
    sent = [lab.bytes(h)[1] for h in (0, 1)]
    for h, n in enumerate(sent):
        assert n > 1000 * served[f"/host{h + 1}/evaluate_batch"], (sent, served)


@pytest.mark.slow(seconds=15)
def test_a_study_over_three_hosts_equals_the_library_by_multicast_and_by_a_discovery_server(tmp_path: Path) -> None:
    library = _library()
    try:
        with NetLab(3) as lab:
            (tmp_path / "multicast").mkdir()
            result, log, took = _study(lab, tmp_path / "multicast", _env())
            _assert_over_the_wire(lab, result, log, library)
            print(f"\nmulticast discovery: the study took {took:.1f} s of wall time")
        with NetLab(3, multicast=False) as lab:
            # a super client sees the whole graph (the optimiser searches it for simulators)
            env = _env(ROS_DISCOVERY_SERVER=f"{lab.address(2)}:11811", ROS_SUPER_CLIENT="TRUE")
            server = _discovery_server(lab, 2, env, tmp_path / "server.log")
            control = lab.start(2, [executable("hp_ros", "optimizer"), "--ros-args", "-r", "__node:=control",
                                    "-p", "wait_for_simulators_s:=2.0", "-p", f"output_dir:={tmp_path / 'control'}"],
                                _env(), tmp_path / "control.log")
            (tmp_path / "served").mkdir()
            result, log, took = _study(lab, tmp_path / "served", env,
                                       {"discovery server": (server, tmp_path / "server.log")})
            _assert_over_the_wire(lab, result, log, library)
            assert control.wait(timeout=STUDY_BOUND_S) == 1  # (it ran beside the study)
            control_log = (tmp_path / "control.log").read_text()
            assert "no live simulator offering" in control_log, control_log[-2000:]
            print(f"discovery server (no multicast on this network): the study took {took:.1f} s of wall time")
    except LabUnavailable as err:
        pytest.skip(f"no network namespaces on this machine: {err}")
