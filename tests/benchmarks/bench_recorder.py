"""Benchmark: recorder throughput for ride-state messages, and offline scoring time.

1. A publisher in another process sends N distinct ``hp_msgs/msg/RideState`` messages and
   ``hp-record`` records them, in several scenarios: best-effort publisher paced at a fixed
   rate (does the recorder keep up without a drop?), best-effort as fast as possible (the
   most it can take; the surplus is dropped by DDS), and reliable keep-all as fast as
   possible (nothing can be dropped; DDS flow control sets the pace). Reported per
   scenario: messages sent and recorded, drops (missing sample indices), order, the
   recorder's sustained rate (messages over the span of their receive times) in messages/s
   and payload MB/s, and the bag's size on disk.
2. A 1 kHz, 20 s run (20 000 ride states from the integrator, full telemetry) is written
   as a bag; reported: the time to read and score it in-process (``score_bag``) and with
   the ``hp-score`` command (process start included).
3. The player's timing: a log of /ride_state at 200 Hz and /road at 100 Hz (``--replay-s``
   long) is played by ``hp-play`` at rate 1 and recorded again by ``hp-record``; reported:
   how far from its schedule (its time since the start of the log) the player sent each
   message (the second log's publish times, the DDS source timestamps: median, 95th
   percentile, largest, in ms), and how long the same log takes with ``--fast`` against its
   recorded span.

    ros2_ws/hp-twin exec python tests/benchmarks/bench_recorder.py [--messages 200000] [--scenarios ...]

The machine is shared: run it when it is quiet, and read the numbers with that in mind.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "tests"))  # nodes_support
from nodes_support import source_env  # noqa: E402

#: History depth of the best-effort benchmark publisher (the reliable one keeps all: it never
#: discards what the recorder has not acknowledged, it waits).
DEPTH = 1000


def _env(domain: int) -> dict[str, str]:
    env = source_env(dict(os.environ))
    env["ROS_DOMAIN_ID"] = str(domain)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    return env


def _template() -> tuple[bytes, int]:
    """A serialised RideState and the byte offset of its sample_index."""
    from rclpy.serialization import serialize_message

    from hp_msgs.msg import RideState

    msg = RideState()
    msg.header.frame_id = "base_link"
    msg.body_accel_cg_m_s2 = 0.5
    a = serialize_message(msg)
    msg.sample_index = 0x0102030405060708
    b = serialize_message(msg)
    at = next(i for i in range(len(a)) if a[i] != b[i])
    return a, at


def publisher(n: int, reliability: str, rate: float) -> None:
    """Child process: publish n ride states with sample_index 0..n-1 (at ``rate`` msg/s, or as
    fast as possible when 0: bursts every millisecond), report JSON on stdout."""
    import rclpy
    from rclpy.duration import Duration
    from rclpy.node import Node
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.subscription import RCLError  # rclpy's re-export of the C extension's error

    from hp_msgs.msg import RideState

    rclpy.init()
    node = Node("bench_publisher")
    pub = node.create_publisher(RideState, "/ride_state", QoSProfile(
        history=HistoryPolicy.KEEP_ALL if reliability == "reliable" else HistoryPolicy.KEEP_LAST, depth=DEPTH,
        reliability=ReliabilityPolicy[reliability.upper()]))
    template, at = _template()
    payloads = []
    buf = bytearray(template)
    for k in range(n):
        struct.pack_into("<Q", buf, at, k)
        payloads.append(bytes(buf))
    deadline = time.monotonic() + 30
    while pub.get_subscription_count() < 1:
        if time.monotonic() > deadline:
            raise SystemExit("no recorder subscribed within 30 s")
        rclpy.spin_once(node, timeout_sec=0.05)
    blocked = 0

    def send(data: bytes) -> None:
        # a reliable writer whose history is full of unacknowledged samples blocks, and
        # after its max blocking time refuses: wait and send the same message again
        nonlocal blocked
        while True:
            try:
                pub.publish(data)
                return
            except RCLError:
                blocked += 1
                time.sleep(0.001)

    t0 = time.perf_counter()
    if rate <= 0:
        for data in payloads:
            send(data)
    else:
        per_tick = max(1, int(round(rate / 1000.0)))
        tick = per_tick / rate
        for start in range(0, n, per_tick):
            for data in payloads[start:start + per_tick]:
                send(data)
            due = t0 + (start // per_tick + 1) * tick
            wait = due - time.perf_counter()
            if wait > 0:
                time.sleep(wait)
    t_pub = time.perf_counter() - t0
    acked = pub.wait_for_all_acked(Duration(seconds=60))
    t_ack = time.perf_counter() - t0
    print(json.dumps({"sent": n, "publish_s": t_pub, "acked_s": t_ack, "acked": acked, "bytes": len(template),
                      "blocked": blocked}), flush=True)
    node.destroy_node()
    rclpy.shutdown()


def bench_recorder(n: int, domain: int, workdir: Path, reliability: str, rate: float) -> dict:
    from hp_bag.reader import BagReader

    env = _env(domain)
    bag = workdir / f"rec_{n}_{time.time_ns()}"
    rec = subprocess.Popen([sys.executable, "-m", "hp_bag.recorder", "-o", str(bag), "--topics", "/ride_state"],
                           env=env, stderr=subprocess.PIPE, text=True)
    pub = subprocess.run([sys.executable, __file__, "--publisher", str(n), "--reliability", reliability, "--rate", str(rate)],
                         env=env, capture_output=True, text=True, timeout=600)
    if pub.returncode != 0:
        rec.kill()
        raise SystemExit(f"publisher failed: {pub.stderr}")
    sent = json.loads(pub.stdout.strip().splitlines()[-1])
    rec.send_signal(signal.SIGINT)
    _, rec_err = rec.communicate(timeout=120)
    with BagReader(bag) as r:
        msgs = list(r.messages(["/ride_state"]))
    at = _template()[1]
    index = np.array([struct.unpack_from("<Q", m.data, at)[0] for m in msgs], dtype=np.int64)
    log = np.array([m.log_time_ns for m in msgs], dtype=np.int64)
    missing = n - np.unique(index).size
    span = (log[-1] - log[0]) / 1e9 if len(log) > 1 else float("nan")
    size = sum(p.stat().st_size for p in bag.glob("*.mcap"))
    payload = sum(len(m.data) for m in msgs)
    return {
        "sent": sent["sent"], "recorded": len(msgs), "missing": int(missing),
        "in_order": bool(np.all(np.diff(index) > 0)),
        "publisher_msg_s": sent["sent"] / sent["publish_s"],
        "recorder_msg_s": (len(msgs) - 1) / span, "recorder_payload_mb_s": payload / span / 1e6,
        "message_bytes": sent["bytes"], "blocked": sent["blocked"], "bag_mb": size / 1e6, "compression": payload / size,
    }


def bench_score(workdir: Path) -> dict:
    from rclpy.serialization import serialize_message

    from hp_bag.writer import BagWriter
    from hp_ros.telemetry.ride_codec import ride_state_message
    from hp_ros.telemetry.run_config import RUN_CONFIG_RECORD, run_config_metadata
    from hp_ros.telemetry.score import score_bag
    from hp_sim.config import RunConfig, TwinConfig
    from hp_sim.integrator import simulate
    from hp_sim.metrics import ride_metrics
    from hp_sim.road import iso8608_road

    cfg = TwinConfig(run=RunConfig(step_s=1e-3, duration_s=20.0))
    road = iso8608_road(cfg.road, cfg.vehicle, cfg.run)
    sig = simulate(cfg.design, road.elevation_m, cfg.vehicle, cfg.strut, cfg.run, full=True)
    core = ride_metrics(sig, cfg.vehicle, cfg.strut, cfg.run)
    sl = cfg.vehicle.static_strut_load_n()
    bag = workdir / f"score_{time.time_ns()}"
    t0 = time.perf_counter()
    with BagWriter(bag, metadata={RUN_CONFIG_RECORD: run_config_metadata(cfg)}) as w:
        tid = w.add_topic("/ride_state", "hp_msgs/msg/RideState")
        for k in range(cfg.run.n_steps):
            msg = ride_state_message(sig.data[0, k], sample_index=k, stamp_ns=k * 1_000_000, static_strut_load_n=sl)
            w.write(tid, serialize_message(msg), k * 1_000_000)
    t_write = time.perf_counter() - t0
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        result = score_bag(bag)
        times.append(time.perf_counter() - t0)
    rel = abs(result["metrics"]["accel_cg_rms_m_s2"] / core.accel_cg_rms_m_s2[0] - 1.0)
    t0 = time.perf_counter()
    cli = subprocess.run([sys.executable, "-m", "hp_ros.telemetry.score", str(bag), "--json", str(workdir / "s.json")],
                         env=_env(0), capture_output=True, text=True)
    t_cli = time.perf_counter() - t0
    if cli.returncode != 0:
        raise SystemExit(f"hp-score failed: {cli.stderr}")
    return {"samples": cfg.run.n_steps, "write_s": t_write, "score_s_best": min(times), "score_s_all": times,
            "cli_s": t_cli, "accel_rms_rel_diff": rel}


def _record_play(env: dict[str, str], workdir: Path, src: Path, name: str, play_args: list[str]) -> Path:
    """``hp-record`` of /ride_state and /road while ``hp-play SRC PLAY_ARGS`` runs; the new bag."""
    out = workdir / name
    rec = subprocess.Popen([sys.executable, "-m", "hp_bag.recorder", "-o", str(out), "--topics", "/ride_state", "/road"],
                           env=env, stderr=subprocess.PIPE, text=True)
    play = subprocess.run([sys.executable, "-m", "hp_bag.player", str(src), "--wait-for-subscribers", "1", *play_args],
                          env=env, capture_output=True, text=True, timeout=600)
    rec.send_signal(signal.SIGINT)
    _, rec_err = rec.communicate(timeout=120)
    if play.returncode != 0 or rec.returncode != 0:
        raise SystemExit(f"hp-play {play.returncode}: {play.stderr}\nhp-record {rec.returncode}: {rec_err}")
    return out


def bench_replay(seconds: float, domain: int, workdir: Path) -> dict:
    from rclpy.serialization import serialize_message

    from hp_bag.reader import BagReader
    from hp_bag.writer import BagWriter
    from hp_msgs.msg import RoadExcitation
    from hp_ros.telemetry.ride_codec import fill_road_excitation, ride_state_message

    env = _env(domain)
    src = workdir / f"replay_src_{time.time_ns()}"
    rng = np.random.default_rng(3)
    t0 = 1_000_000_000_000
    with BagWriter(src) as w:
        ride = w.add_topic("/ride_state", "hp_msgs/msg/RideState")
        road = w.add_topic("/road", "hp_msgs/msg/RoadExcitation")
        for k in range(int(seconds * 200)):  # 200 Hz and 100 Hz, interleaved in log-time order
            row = rng.normal(size=33)
            row[13:17] = 0.0
            w.write(ride, serialize_message(ride_state_message(row, sample_index=k, stamp_ns=k * 5_000_000,
                                                               static_strut_load_n=(1.0, 2.0, 3.0, 4.0))), t0 + k * 5_000_000)
            if k % 2 == 0:
                msg = fill_road_excitation(RoadExcitation(), [k * 1e-4] * 4, [0.0] * 4, sample_index=k // 2,
                                           stamp_ns=k * 5_000_000, sample_period_s=0.01, speed_m_s=20.0)
                w.write(road, serialize_message(msg), t0 + k * 5_000_000)

    def per_topic(path: Path) -> dict[str, list[tuple[int, int]]]:
        out: dict[str, list[tuple[int, int]]] = {}
        with BagReader(path) as r:
            for m in r.messages():
                out.setdefault(m.topic, []).append((m.log_time_ns, m.publish_time_ns))
        return out

    a = per_topic(src)
    b = per_topic(_record_play(env, workdir, src, f"replay_rate1_{time.time_ns()}", []))
    start_a = min(v[0][0] for v in a.values())
    start_b = min(v[0][1] for v in b.values())
    errors = [abs((pb - start_b) - (ta - start_a)) for t in a for (ta, _), (_, pb) in zip(a[t], b.get(t, []))]
    c = per_topic(_record_play(env, workdir, src, f"replay_fast_{time.time_ns()}", ["--fast"]))
    span = lambda d, i: (max(v[-1][i] for v in d.values()) - min(v[0][i] for v in d.values())) / 1e9  # noqa: E731
    ms = np.array(errors) / 1e6
    return {"messages": sum(len(v) for v in a.values()), "replayed": sum(len(v) for v in b.values()),
            "median_ms": float(np.median(ms)), "p95_ms": float(np.percentile(ms, 95)), "max_ms": float(ms.max()),
            "recorded_span_s": span(a, 0), "fast_span_s": span(c, 1), "fast_messages": sum(len(v) for v in c.values())}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--messages", type=int, default=200_000, help="ride states per recorder run")
    ap.add_argument("--scenarios", default="best_effort@20000,best_effort@30000,best_effort@0,reliable@0",
                    help="comma list of RELIABILITY@RATE (msg/s; 0 = as fast as possible)")
    ap.add_argument("--replay-s", type=float, default=5.0, help="length of the log the player's timing is measured on")
    ap.add_argument("--domain", type=int, default=90 + os.getpid() % 10, help="ROS_DOMAIN_ID to use")
    ap.add_argument("--reliability", choices=("reliable", "best_effort"), default="best_effort", help=argparse.SUPPRESS)
    ap.add_argument("--rate", type=float, default=0.0, help=argparse.SUPPRESS)
    ap.add_argument("--publisher", type=int, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.publisher is not None:
        publisher(args.publisher, args.reliability, args.rate)
        return
    with tempfile.TemporaryDirectory(prefix="bench_recorder_") as tmp:
        work = Path(tmp)
        for scenario in args.scenarios.split(","):
            reliability, _, rate_text = scenario.partition("@")
            rate = float(rate_text or 0)
            r = bench_recorder(args.messages, args.domain, work, reliability, rate)
            pace = f"paced at {rate:,.0f} msg/s" if rate > 0 else "as fast as possible"
            print(f"recorder, {reliability} publisher {pace}: sent {r['sent']}, recorded {r['recorded']}, "
                  f"dropped {r['missing']}, order kept {r['in_order']}, publisher blocked {r['blocked']} times")
            print(f"  recorder sustained {r['recorder_msg_s']:,.0f} msg/s = {r['recorder_payload_mb_s']:.2f} MB/s payload "
                  f"({r['message_bytes']} B/msg); publisher sent at {r['publisher_msg_s']:,.0f} msg/s; "
                  f"bag {r['bag_mb']:.2f} MB on disk (zstd x{r['compression']:.1f})", flush=True)
        s = bench_score(work)
        print(f"score a 1 kHz 20 s run ({s['samples']} ride states): read+score {s['score_s_best']:.3f} s "
              f"(runs {', '.join(f'{t:.3f}' for t in s['score_s_all'])}); hp-score command {s['cli_s']:.2f} s "
              f"incl. process start; writing the bag took {s['write_s']:.2f} s; |rel diff| vs core {s['accel_rms_rel_diff']:.1e}")
        p = bench_replay(args.replay_s, args.domain, work)
        print(f"player at rate 1 ({p['messages']} messages, {p['recorded_span_s']:.1f} s; {p['replayed']} recorded again): "
              f"sent {p['median_ms']:.2f} ms from its schedule (median), {p['p95_ms']:.2f} ms (95 %), {p['max_ms']:.1f} ms "
              f"(largest); --fast: {p['fast_messages']} messages in {p['fast_span_s']:.2f} s against the "
              f"{p['recorded_span_s']:.1f} s recorded", flush=True)


if __name__ == "__main__":
    main()
