"""A Foxglove client that reads nothing for 10 s neither delays the simulator's 1 kHz stream nor
makes the bridge's memory grow without bound (each client's queue holds at most
``max_queue_messages`` messages; the oldest are dropped)."""

from __future__ import annotations

import os
import socket
import subprocess
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from foxglove_support import JS_DIR, bridge_client_command, parse_client_report
from nodes_support import WAIT_S, Processes, all_alive

pytestmark = [pytest.mark.ros, pytest.mark.timeout(400)]

PAUSE_S = 10.0
QUEUE = 32  # the bridge's max_queue_messages here
BLOB_BYTES, BLOB_PERIOD_S = 200_000, 0.02  # a 10 MB/s topic beside the twin's: what an unbounded queue would pile up


def rss_bytes(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) * 1024
    raise AssertionError(f"no VmRSS for {pid}")


def period_p99_ms(stamps: list[int]) -> tuple[float, float]:
    """(p99 of |publish period - 1 ms| [ms], rate [Hz]) of DDS source timestamps [ns]."""
    t = np.array(stamps, dtype=np.int64)
    dev = np.abs(np.diff(t) * 1e-6 - 1.0)
    return float(np.percentile(dev, 99)), (len(t) - 1) / ((t[-1] - t[0]) * 1e-9)


def test_a_client_that_reads_nothing_for_10_s_delays_nothing_and_stays_bounded(ros: Any, ros_domain_id: int,
                                                                                tmp_path: Path) -> None:
    from hp_msgs.msg import RideState
    from hp_ros.qos import stream_qos

    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    procs = Processes(env)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    url = f"ws://127.0.0.1:{port}"
    try:
        bridge = procs.start("hp_live", "foxglove_bridge", "-p", f"port:={port}", "-p", f"max_queue_messages:={QUEUE}")
        sim = procs.start("hp_ros", "simulator", "-r", "__ns:=/twin", "-p", "duration_s:=5.0", "-p", "warmup_s:=0.5")
        road = procs.start("hp_ros", "road", "-r", "__ns:=/twin", "-p", "duration_s:=5.0", "-p", "loop:=true")
        node = ros.node("slow_client_test")
        stamps: list[int] = []
        node.create_subscription(RideState, "/twin/ride_state", lambda _d, info: stamps.append(info["source_timestamp"]),
                                 stream_qos(), raw=True)
        from std_msgs.msg import String

        blob = node.create_publisher(String, "/load/blob", 10)
        payload = String(data="x" * BLOB_BYTES)
        node.create_timer(BLOB_PERIOD_S, lambda: blob.publish(payload))
        alive = all_alive(bridge, sim, road)
        ros.spin_until(lambda: alive() and "Foxglove WebSocket server on" in bridge.output and len(stamps) > 3000,
                       2 * WAIT_S, "the live stream")
        topics = "^/twin/(ride_state|imu|road)$|^/clock$|^/load/blob$"

        def client(name: str, *options: str) -> tuple[subprocess.Popen[str], Any]:
            out = open(tmp_path / f"{name}.json", "w+")  # noqa: SIM115
            return subprocess.Popen(bridge_client_command(url, "--topics", topics, "--no-decode", "--timeout-s", "90", *options),
                                    cwd=JS_DIR, stdout=out, stderr=subprocess.PIPE, text=True), out

        def report(proc: subprocess.Popen[str], out: Any) -> dict[str, Any]:
            ros.spin_until(lambda: proc.poll() is not None, 2 * WAIT_S, "a client to finish")
            _, err = proc.communicate()
            out.seek(0)
            return parse_client_report(proc.returncode, out.read(), err)

        def wait(seconds: float) -> None:
            end = time.monotonic() + seconds
            ros.spin_until(lambda: time.monotonic() > end, seconds + 5.0, f"{seconds} s")

        # the baseline: the stream with a reading client (the bridge's work for it loads the
        # 2-core machine too), so that the comparison below isolates the slow client
        fast, fast_out = client("fast", "--count-s", str(2 * PAUSE_S), "--require", "/twin/ride_state")
        wait(3.0)
        before = len(stamps)
        wait(PAUSE_S - 1.5)
        alone = stamps[before:]
        # then a slow client beside it (reads nothing for PAUSE_S after subscribing)
        slow, slow_out = client("slow", "--pause-s", str(PAUSE_S), "--count-s", "3")
        wait(1.5)
        rss = [rss_bytes(bridge.pid)]
        before = len(stamps)
        start = time.monotonic()
        while time.monotonic() - start < PAUSE_S - 1.5:
            wait(0.5)
            rss.append(rss_bytes(bridge.pid))
        with_slow = stamps[before:]
        span_s = time.monotonic() - start
        fast_report = report(fast, fast_out)
        slow_report = report(slow, slow_out)
        alive()
    finally:
        procs.close()
    p99_alone, rate_alone = period_p99_ms(alone)
    p99_slow, rate_slow = period_p99_ms(with_slow)
    window = fast_report["window"]
    fast_rate = fast_report["topics"]["/twin/ride_state"]["count"] / fast_report["elapsed_s"]
    rate_bytes_s = window["bytes"] / window["seconds"]  # what the slow client would have piled up per second
    print(f"publish period p99 |dev|: {p99_alone:.3f} ms with a reading client, {p99_slow:.3f} ms with a client reading "
          f"nothing beside it; "
          f"rates {rate_alone:.1f} / {rate_slow:.1f} Hz (over {span_s:.1f} s); the reading client meanwhile: "
          f"{window['messages'] / window['seconds']:.0f} msg/s, {rate_bytes_s / 2**20:.2f} MB/s; bridge RSS "
          f"{min(rss) / 2**20:.1f} .. {max(rss) / 2**20:.1f} MB")
    # the twin's stream is not held up: a publisher blocked by the slow client would stop for its
    # 10 s pause; on a loaded 2-core machine the bridge's CPU for the clients slows it (measured
    # 929 -> 647 Hz and 365 -> 131 Hz under the suite's load), which is not a stall
    gaps_s = np.diff(np.array(with_slow, dtype=np.int64)) * 1e-9
    assert gaps_s.max() < 2.0, f"the stream stopped for {gaps_s.max():.2f} s while the slow client read nothing"
    assert rate_slow > 0.25 * rate_alone, (rate_alone, rate_slow)
    # a stalled publisher would show a p99 of the 10 s pause; on this shared 2-core machine the
    # bridge's own work for the other client moves the p99 by a few ms (measured 1.6 -> 5.7 ms)
    assert p99_slow <= 3.0 * p99_alone + 5.0, (p99_alone, p99_slow)
    # nor is the bridge: the reading client gets the ride states at the stream's rate all along
    assert fast_rate > 0.5 * rate_slow, (fast_rate, rate_slow)
    # the bridge's memory stays bounded: far less than the data an unbounded queue would hold after PAUSE_S
    unbounded = rate_bytes_s * PAUSE_S
    assert unbounded > 50 * 2**20, unbounded  # the test can tell a bounded queue from an unbounded one
    assert max(rss) - rss[0] < 0.25 * unbounded, (rss, unbounded)
    # and the slow client is served again afterwards (not disconnected)
    assert slow_report["window"]["messages"] > 100, slow_report["window"]
