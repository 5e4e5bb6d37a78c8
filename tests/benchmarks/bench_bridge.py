"""Benchmark of the Foxglove WebSocket bridge (figures printed, nothing asserted).

    python tests/benchmarks/bench_bridge.py [--seconds 15] [--clients 1,3]

The live twin (road node -> simulator, 1 kHz ride_state, imu, road and /clock) runs in
namespace /bench_bridge throughout. Phases of ``--seconds`` each:

1. the twin alone (no bridge);
2. the twin and the bridge, nobody connected (the bridge subscribes to nothing);
3. for each N in ``--clients``: N clients of the Foxglove protocol (tests/js/ws_client.mjs,
   @foxglove/ws-protocol, no decoding) subscribed to every twin topic;
4. a slow client (``--slow-client-s``, 0 to skip): with a bridge whose clients' queues hold
   32 messages and a 10 MB/s topic beside the twin's (what an unbounded queue would pile
   up), one client reads everything throughout while a second subscribes and then reads
   nothing for that long. Reported: the simulator's publish period (99th percentile of its
   deviation from 1 ms, from the DDS source timestamps) and rate, with the reading client
   alone and with the slow one beside it; the longest gap in the stream meanwhile; the
   reading client's rate; the bridge's memory (RSS) over the pause, against what an
   unbounded queue would have held; and whether the slow client was served again afterwards.

For each phase: the CPU of the simulator + road node and of the bridge (user + system time
from /proc over the phase, in % of one core) and, with clients, the messages/s and MB/s the
clients received (summed over them) against the rate the simulator published. Run inside the
environment: ``ros2_ws/hp-twin exec python tests/benchmarks/bench_bridge.py``. Uses
ROS_DOMAIN_ID (default 91 here) with localhost discovery.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/ (nodes_support, foxglove_support)

from foxglove_support import JS_DIR, bridge_client_command  # noqa: E402
from nodes_support import executable  # noqa: E402

TOPICS = "^/bench_bridge/(ride_state|imu|road)$|^/clock$"
TICKS = os.sysconf("SC_CLK_TCK")


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env.setdefault("ROS_DOMAIN_ID", "91")
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_PYTHON_CHECK_FIELDS", None)
    return env


def _start(package: str, name: str, *ros_args: str) -> subprocess.Popen[bytes]:
    return subprocess.Popen([executable(package, name), "--ros-args", *ros_args], env=_env(), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)


def _stop(processes: list[subprocess.Popen[bytes]]) -> None:
    for p in processes:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    for p in processes:
        try:
            p.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()


def cpu_s(pid: int) -> float:
    """User + system CPU time of a process so far [s]."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICKS


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _phase(label: str, seconds: float, twin: list[int], bridge: int | None, clients: int, url: str,
           tmp: Path) -> dict[str, float | str]:
    procs = []
    outs = []
    for k in range(clients):
        out = open(tmp / f"{label}-{k}.json", "w+")  # noqa: SIM115
        outs.append(out)
        procs.append(subprocess.Popen(bridge_client_command(url, "--topics", TOPICS, "--no-decode", "--count-s", str(seconds),
                                                            "--timeout-s", "120", "--require", "/bench_bridge/ride_state"),
                                      cwd=JS_DIR, stdout=out, stderr=subprocess.DEVNULL, text=True))
    if clients:
        time.sleep(3.0)  # connected and subscribed before the phase is timed (the window starts at the first messages)
    t0 = time.monotonic()
    c0 = sum(cpu_s(p) for p in twin), (cpu_s(bridge) if bridge else 0.0)
    if clients:
        for p in procs:
            p.wait(timeout=seconds + 150)
    else:
        time.sleep(seconds)
    wall = time.monotonic() - t0
    c1 = sum(cpu_s(p) for p in twin), (cpu_s(bridge) if bridge else 0.0)
    row: dict[str, float | str] = {"phase": label, "clients": float(clients), "twin_cpu_pct": 100 * (c1[0] - c0[0]) / wall,
                                   "bridge_cpu_pct": 100 * (c1[1] - c0[1]) / wall, "msg_s": 0.0, "mb_s": 0.0}
    for out in outs:
        out.seek(0)
        report = json.loads(out.read())
        w = report["window"] or {"messages": 0, "bytes": 0, "seconds": 1.0}
        row["msg_s"] = float(row["msg_s"]) + w["messages"] / w["seconds"]
        row["mb_s"] = float(row["mb_s"]) + w["bytes"] / w["seconds"] / 2**20
        out.close()
    return row


def rss_bytes(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) * 1024
    raise RuntimeError(f"no VmRSS for {pid}")


def period_p99_ms(stamps: list[int]) -> tuple[float, float]:
    """(p99 of |publish period - 1 ms| [ms], rate [Hz]) of DDS source timestamps [ns]."""
    import numpy as np

    t = np.array(stamps, dtype=np.int64)
    dev = np.abs(np.diff(t) * 1e-6 - 1.0)
    return float(np.percentile(dev, 99)), (len(t) - 1) / ((t[-1] - t[0]) * 1e-9)


def slow_client(pause_s: float, tmp: Path) -> dict[str, float]:
    """Phase 4 (see the module docstring), with a bridge of its own."""
    import numpy as np
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import String

    from hp_msgs.msg import RideState
    from hp_ros.qos import stream_qos

    port = _free_port()
    url = f"ws://127.0.0.1:{port}"
    bridge = _start("hp_live", "foxglove_bridge", "-r", "__node:=slow_bench_bridge", "-p", f"port:={port}",
                    "-p", "max_queue_messages:=32")
    os.environ.update({k: v for k, v in _env().items() if k.startswith("ROS_")})  # this process's node: the twin's domain
    rclpy.init()
    node = rclpy.create_node("bench_bridge_watch")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    stamps: list[int] = []
    node.create_subscription(RideState, "/bench_bridge/ride_state", lambda _d, info: stamps.append(info["source_timestamp"]),
                             stream_qos(), raw=True)
    blob = node.create_publisher(String, "/load/blob", 10)
    payload = String(data="x" * 200_000)
    node.create_timer(0.02, lambda: blob.publish(payload))

    def spin(seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)

    topics = "^/bench_bridge/(ride_state|imu|road)$|^/clock$|^/load/blob$"

    def client(name: str, *options: str) -> tuple[subprocess.Popen[str], Any]:
        out = open(tmp / f"{name}.json", "w+")  # noqa: SIM115
        return subprocess.Popen(bridge_client_command(url, "--topics", topics, "--no-decode", "--timeout-s", "120", *options),
                                cwd=JS_DIR, stdout=out, stderr=subprocess.DEVNULL, text=True), out

    def report(proc: subprocess.Popen[str], out: Any) -> dict[str, Any]:
        while proc.poll() is None:
            spin(0.2)
        out.seek(0)
        return dict(json.loads(out.read()))

    try:
        spin(5.0)  # the bridge up, the stream arriving here
        fast, fast_out = client("fast", "--count-s", str(2 * pause_s), "--require", "/bench_bridge/ride_state")
        spin(3.0)
        before = len(stamps)
        spin(pause_s - 1.5)
        alone = stamps[before:]
        slow, slow_out = client("slow", "--pause-s", str(pause_s), "--count-s", "3")
        spin(1.5)
        rss = [rss_bytes(bridge.pid)]
        before = len(stamps)
        start = time.monotonic()
        while time.monotonic() - start < pause_s - 1.5:
            spin(0.5)
            rss.append(rss_bytes(bridge.pid))
        with_slow = stamps[before:]
        fast_report, slow_report = report(fast, fast_out), report(slow, slow_out)
    finally:
        _stop([bridge])
        node.destroy_node()
        rclpy.shutdown()
    p99_alone, rate_alone = period_p99_ms(alone)
    p99_slow, rate_slow = period_p99_ms(with_slow)
    window = fast_report["window"]
    return {"p99_alone_ms": p99_alone, "p99_slow_ms": p99_slow, "rate_alone_hz": rate_alone, "rate_slow_hz": rate_slow,
            "max_gap_s": float(np.max(np.diff(np.array(with_slow, dtype=np.int64))) * 1e-9),
            "reading_client_hz": fast_report["topics"]["/bench_bridge/ride_state"]["count"] / fast_report["elapsed_s"],
            "reading_client_mb_s": window["bytes"] / window["seconds"] / 2**20,
            "unbounded_mb": window["bytes"] / window["seconds"] * pause_s / 2**20,
            "rss_min_mb": min(rss) / 2**20, "rss_max_mb": max(rss) / 2**20, "rss_growth_mb": (max(rss) - rss[0]) / 2**20,
            "slow_served_after": float(slow_report["window"]["messages"])}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=15.0)
    ap.add_argument("--clients", default="1,3", help="comma-separated numbers of clients")
    ap.add_argument("--slow-client-s", type=float, default=10.0, help="how long the slow client reads nothing (0: skip)")
    args = ap.parse_args(argv)
    counts = [int(c) for c in args.clients.split(",") if c]
    seconds = float(args.seconds)
    twin = [_start("hp_ros", "simulator", "-r", "__ns:=/bench_bridge", "-p", "duration_s:=20.0", "-p", "warmup_s:=1.0"),
            _start("hp_ros", "road", "-r", "__ns:=/bench_bridge", "-p", "duration_s:=20.0", "-p", "loop:=true")]
    port = _free_port()
    url = f"ws://127.0.0.1:{port}"
    started: list[subprocess.Popen[bytes]] = list(twin)
    rows = []
    try:
        time.sleep(8.0)  # both up, the stream running
        with tempfile.TemporaryDirectory() as tmp:
            rows.append(_phase("twin alone", seconds, [p.pid for p in twin], None, 0, url, Path(tmp)))
            bridge = _start("hp_live", "foxglove_bridge", "-p", f"port:={port}")
            started.append(bridge)
            time.sleep(5.0)
            rows.append(_phase("+ bridge, no client", seconds, [p.pid for p in twin], bridge.pid, 0, url, Path(tmp)))
            for n in counts:
                rows.append(_phase(f"+ bridge, {n} client{'s' if n > 1 else ''}", seconds, [p.pid for p in twin], bridge.pid,
                                   n, url, Path(tmp)))
            slow = slow_client(args.slow_client_s, Path(tmp)) if args.slow_client_s > 0 else None
    finally:
        _stop(started)
    print(f"{'phase':<24} {'sim+road CPU %':>15} {'bridge CPU %':>13} {'msg/s to clients':>17} {'per client':>11} "
          f"{'MB/s to clients':>16}")
    for r in rows:
        per = float(r["msg_s"]) / float(r["clients"]) if float(r["clients"]) else 0.0
        print(f"{r['phase']:<24} {r['twin_cpu_pct']:>15.1f} {r['bridge_cpu_pct']:>13.1f} {r['msg_s']:>17.0f} {per:>11.0f} "
              f"{r['mb_s']:>16.2f}")
    print("(CPU in % of one core over each phase; the twin publishes ride_state, imu, road and /clock at 1 kHz each, "
          "4000 msg/s when the simulator keeps real time)")
    if slow is not None:
        print(f"a client reading nothing for {args.slow_client_s:g} s beside one reading everything (queues of 32 messages, "
              f"a 10 MB/s topic beside the twin's):")
        print(f"  simulator publish period p99 |dev from 1 ms|: {slow['p99_alone_ms']:.3f} ms with the reading client alone, "
              f"{slow['p99_slow_ms']:.3f} ms with the slow one beside it; rate {slow['rate_alone_hz']:.1f} / "
              f"{slow['rate_slow_hz']:.1f} Hz; longest gap in the stream {slow['max_gap_s'] * 1000:.1f} ms")
        print(f"  the reading client meanwhile: {slow['reading_client_hz']:.0f} ride states/s, "
              f"{slow['reading_client_mb_s']:.2f} MB/s; bridge RSS {slow['rss_min_mb']:.1f} .. {slow['rss_max_mb']:.1f} MB "
              f"(grew {slow['rss_growth_mb']:.1f} MB; an unbounded queue would have held {slow['unbounded_mb']:.0f} MB); "
              f"the slow client got {slow['slow_served_after']:.0f} messages in its 3 s after the pause")


if __name__ == "__main__":
    main()
