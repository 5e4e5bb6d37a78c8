"""Benchmarks of the ROS 2 nodes (figures printed, nothing asserted).

    python tests/benchmarks/bench_nodes.py paper   [--generations 50] [--population 20] [--simulators 1]
    python tests/benchmarks/bench_nodes.py live    [--seconds 60] [--decimation 1]
    python tests/benchmarks/bench_nodes.py scaling [--designs 20] [--repeats 3] [--processes 1,2,4]

``paper``: the paper's budget (KOA, population 20, 50 iterations, one 20 s class C road)
through ROS (simulator process(es) + optimiser process) and, in the same run, the
library-only ``minimize`` on the same road; prints both times, their ratio (target <= 1.5)
and whether the two best designs are identical.

``live``: road node -> simulator at 1 kHz in real time for ``--seconds``; a subscriber in
this process takes every ride state (raw, with its DDS timestamps) and prints the achieved rate
and the p50 / p99 / max deviation of the publish period (DDS source timestamps) and of
the receive period from the nominal 1 ms; and ``hp-ros2 topic hz`` run meanwhile (for half
the stream, at most 5 s): its last average rate against the rate the simulator published
while it counted (the source timestamps).

``scaling``: one generation batch (``--designs`` designs, 20 s road) through EvaluateBatch
on one simulator process with all numba threads, and split over 1, 2, 4 ... processes of one
thread each (``--processes``): the generation time, the scaling efficiency against one
process (t1 / (n tn)) and the bytes a generation puts on the wire (requests and replies, as
serialised), to size a study over several machines.

Run inside the environment: ``ros2_ws/hp-twin exec python tests/benchmarks/bench_nodes.py live``.
Uses ROS_DOMAIN_ID (default 90 here) with localhost discovery.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/ (nodes_support)

from nodes_support import executable  # noqa: E402

WAIT_S = 120.0


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env.setdefault("ROS_DOMAIN_ID", "90")
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_PYTHON_CHECK_FIELDS", None)
    os.environ.update(env)
    return env


def _start(package: str, name: str, *ros_args: str) -> subprocess.Popen:
    return subprocess.Popen([executable(package, name), "--ros-args", *ros_args], env=_env(), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)


def _stop(processes: list[subprocess.Popen]) -> None:
    for p in processes:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    for p in processes:
        try:
            p.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()


def _spin_until(executor: Any, predicate: Any, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise SystemExit(f"timed out waiting for {what}")
        executor.spin_once(timeout_sec=0.05)


# ------------------------------------------------------------------------------ paper budget


def bench_paper(args: argparse.Namespace) -> None:
    from hp_optimizer.optimize import minimize
    from hp_optimizer.problem import SuspensionProblem
    from hp_sim.config import TwinConfig

    pop, gens = args.population, args.generations
    t0 = time.perf_counter()
    problem = SuspensionProblem(TwinConfig())
    lib = minimize(problem.evaluate, problem.bounds, "koa", budget=pop * (1 + gens), seed=0, pop_size=pop)
    t_lib = time.perf_counter() - t0
    print(f"library minimize: KOA population {pop}, {gens} generations, 20 s class C road: {t_lib:.2f} s "
          f"(best fitness {lib.f_best:.6f})")

    threads = "0" if args.simulators == 1 else "1"
    sims = [_start("hp_ros", "simulator", "-r", f"__ns:=/bench_{i}", "-p", f"num_threads:={threads}",
                   "-p", "publish_clock:=false") for i in range(args.simulators)]
    with tempfile.TemporaryDirectory() as out:
        try:
            t0 = time.perf_counter()
            opt = subprocess.run([executable("hp_ros", "optimizer"), "--ros-args", "-p", f"population_size:={pop}",
                                  "-p", f"generations:={gens}", "-p", f"min_simulators:={args.simulators}",
                                  "-p", f"output_dir:={out}", "-p", f"record_best:={str(args.record_best).lower()}"],
                                 env=_env(), capture_output=True, text=True, timeout=3600)
            t_total = time.perf_counter() - t0
        finally:
            _stop(sims)
        if opt.returncode != 0:
            raise SystemExit(f"optimiser failed ({opt.returncode}):\n{opt.stdout}\n{opt.stderr}")
        result = json.loads(Path(out, "result.json").read_text())
    t_ros = result["wall_time_s"]
    same = np.array_equal(np.array(result["best"]["x"]), lib.x_best) and result["best"]["fitness"] == lib.f_best
    print(f"through ROS ({args.simulators} simulator process(es), record_best={args.record_best}): "
          f"{t_ros:.2f} s from the first request to the result ({t_total:.2f} s including process start-up)")
    print(f"ratio ROS / library: {t_ros / t_lib:.2f} (target <= 1.5); with start-up {t_total / t_lib:.2f}")
    print(f"same best design and fitness as the library: {same}; evaluations per simulator: "
          f"{result['evaluations_by_simulator']}")


# ------------------------------------------------------------------------------ live rate


def bench_live(args: argparse.Namespace) -> None:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from hp_msgs.msg import RideState
    from hp_ros.qos import stream_qos

    seconds = float(args.seconds)
    procs = [_start("hp_ros", "simulator", "-r", "__ns:=/bench_live", "-p", f"duration_s:={seconds}",
                    "-p", f"publish_decimation:={args.decimation}", "-p", "warmup_s:=0.0")]
    rclpy.init()
    node = Node("bench_live")
    source: list[int] = []
    received: list[int] = []

    def on_state(msg: Any, info: Any) -> None:
        source.append(info["source_timestamp"])
        received.append(info["received_timestamp"])

    node.create_subscription(RideState, "/bench_live/ride_state", on_state, stream_qos(), raw=True)
    executor = SingleThreadedExecutor()  # the EventsExecutor does not pass MessageInfo (the DDS timestamps)
    executor.add_node(node)
    try:
        _spin_until(executor, lambda: node.count_publishers("/bench_live/ride_state") >= 1, WAIT_S, "the simulator")
        procs.append(_start("hp_ros", "road", "-r", "__ns:=/bench_live", "-p", f"duration_s:={seconds}",
                            "-p", "rate_factor:=1.0", "-p", "wait_for_subscribers:=1"))
        n = int(round(seconds / 1e-3)) // args.decimation
        _spin_until(executor, lambda: len(source) >= 1, WAIT_S, "the stream")
        hz_s = min(5.0, seconds / 2)
        hz_from = time.time_ns()
        hz = subprocess.run([executable("hp_live", "hp-ros2"), "topic", "hz", "/bench_live/ride_state", "--duration-s",
                             f"{hz_s:g}"], env=_env(), capture_output=True, text=True, timeout=hz_s + WAIT_S)
        hz_until = time.time_ns()
        _spin_until(executor, lambda: len(source) >= n, seconds + WAIT_S, f"{n} ride states")
    finally:
        _stop(procs)
        node.destroy_node()
        rclpy.try_shutdown()
    rates = re.findall(r"^average rate: ([0-9.]+)$", hz.stdout, re.M)
    # hz counts from 1 s after it subscribed (a start-up burst would tell a rate the topic never had)
    during = [t for t in source if hz_until - int((hz_s - 1.0) * 1e9) <= t <= hz_until]
    published = (len(during) - 1) / ((during[-1] - during[0]) * 1e-9) if len(during) > 1 else float("nan")
    print(f"hp-ros2 topic hz over {hz_s:g} s ({(hz_until - hz_from) * 1e-9:.1f} s with its start-up): last average rate "
          f"{rates[-1] if rates else 'none'} Hz; the simulator published {published:.1f} Hz over its counting window")
    nominal_ms = 1.0 * args.decimation
    skip = int(round(args.settle_s / (nominal_ms * 1e-3)))
    print(f"the first {args.settle_s:g} s of ride states went out in {(source[skip] - source[0]) * 1e-9:.3f} s "
          f"(a start-up lag caught up); the figures below leave that part out")
    for label, stamps in (("publish (source timestamps)", source[skip:]), ("receive", received[skip:])):
        t = np.array(stamps, dtype=np.int64)
        span_s = (t[-1] - t[0]) * 1e-9
        dev_ms = np.abs(np.diff(t) * 1e-6 - nominal_ms)
        print(f"{label}: {len(t)} ride states in {span_s:.3f} s = {(len(t) - 1) / span_s:.1f} Hz "
              f"(nominal {1000.0 / nominal_ms:.0f} Hz); |period - {nominal_ms:g} ms| p50 {np.percentile(dev_ms, 50):.3f} ms, "
              f"p99 {np.percentile(dev_ms, 99):.3f} ms, max {dev_ms.max():.3f} ms")


# ------------------------------------------------------------------------------ scaling


def bench_scaling(args: argparse.Namespace) -> None:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.serialization import serialize_message

    from hp_msgs.msg import RunSettings
    from hp_msgs.srv import EvaluateBatch
    from hp_ros.convert import design_to_msg
    from hp_sim.config import SuspensionDesign

    rng = np.random.default_rng(0)
    lo, hi = np.array([2.5e6, 2.29e-3, 2.5e-3] * 2), np.array([7.5e6, 6.87e-3, 7.5e-3] * 2)
    designs = [design_to_msg(SuspensionDesign.from_vector(x)) for x in lo + (hi - lo) * rng.random((args.designs, 6))]
    rclpy.init()
    node = Node("bench_scaling")
    executor = SingleThreadedExecutor()
    executor.add_node(node)

    def timed(clients: list[Any]) -> float:
        parts = np.array_split(np.arange(len(designs)), len(clients))
        warm = EvaluateBatch.Request(designs=designs[:1], settings=RunSettings())
        for c in clients:  # warm: road and baseline cached, code loaded
            f = c.call_async(warm)
            _spin_until(executor, f.done, WAIT_S, "warm-up")
        times = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            futures = [c.call_async(EvaluateBatch.Request(designs=[designs[i] for i in p], settings=RunSettings()))
                       for c, p in zip(clients, parts)]
            _spin_until(executor, lambda fs=futures: all(f.done() for f in fs), WAIT_S, "the batch")
            times.append(time.perf_counter() - t0)
            assert all(f.result().success for f in futures)
        wire[0] = sum(len(serialize_message(EvaluateBatch.Request(designs=[designs[i] for i in p], settings=RunSettings())))
                      for p in parts)
        wire[1] = sum(len(serialize_message(f.result())) for f in futures)
        return float(np.median(times))

    wire = [0, 0]
    counts = [int(v) for v in args.processes.split(",")]
    setups = [("1 simulator, all numba threads", ["0"])] + [
        (f"{n} simulator{'s' if n > 1 else ''}, 1 thread each", ["1"] * n) for n in counts]
    one = None
    try:
        print(f"one generation: {len(designs)} designs x 20 s of road; median of {args.repeats}; "
              f"{os.cpu_count()} CPUs")
        for setup, threads in setups:
            procs = [_start("hp_ros", "simulator", "-r", f"__ns:=/scale_{i}", "-p", f"num_threads:={n}",
                            "-p", "publish_clock:=false") for i, n in enumerate(threads)]
            clients: list[Any] = []
            try:
                clients = [node.create_client(EvaluateBatch, f"/scale_{i}/evaluate_batch") for i in range(len(procs))]
                _spin_until(executor, lambda cs=clients: all(c.service_is_ready() for c in cs), WAIT_S, "the simulators")
                t = timed(clients)
            finally:
                for c in clients:
                    node.destroy_client(c)
                _stop(procs)
            line = f"  {setup:32s} {t:7.3f} s per generation = {len(designs) / t:6.1f} designs/s"
            if threads[0] == "1":
                one = one or t
                line += f"   efficiency {one / (len(threads) * t):.2f}"
            print(line, flush=True)
        print(f"  on the wire per generation: requests {wire[0]} B, replies {wire[1]} B "
              f"({(wire[0] + wire[1]) / len(designs):.0f} B per design)")
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="which", required=True)
    p = sub.add_parser("paper")
    p.add_argument("--population", type=int, default=20)
    p.add_argument("--generations", type=int, default=50)
    p.add_argument("--simulators", type=int, default=1)
    p.add_argument("--record-best", action="store_true")
    p = sub.add_parser("live")
    p.add_argument("--seconds", type=float, default=60.0)
    p.add_argument("--decimation", type=int, default=1)
    p.add_argument("--settle-s", type=float, default=1.0, help="start of the stream left out of the figures [s]")
    p = sub.add_parser("scaling")
    p.add_argument("--designs", type=int, default=20)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--processes", default="1,2,4", help="comma-separated simulator process counts")
    args = ap.parse_args(argv)
    _env()
    {"paper": bench_paper, "live": bench_live, "scaling": bench_scaling}[args.which](args)


if __name__ == "__main__":
    main()
