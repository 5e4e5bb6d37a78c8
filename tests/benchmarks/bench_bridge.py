"""Benchmark of the Foxglove WebSocket bridge (figures printed, nothing asserted).

    python tests/benchmarks/bench_bridge.py [--seconds 15] [--clients 1,3]

The live twin (road node -> simulator, 1 kHz ride_state, imu, road and /clock) runs in
namespace /bench_bridge throughout. Phases of ``--seconds`` each:

1. the twin alone (no bridge);
2. the twin and the bridge, nobody connected (the bridge subscribes to nothing);
3. for each N in ``--clients``: N clients of the Foxglove protocol (tests/js/ws_client.mjs,
   @foxglove/ws-protocol, no decoding) subscribed to every twin topic.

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


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=15.0)
    ap.add_argument("--clients", default="1,3", help="comma-separated numbers of clients")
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


if __name__ == "__main__":
    main()
