"""The main job end to end with a tiny budget: real processes, a real bag, a real report.

One run, six checks: the bag opens in rosbags with the twin's topics; the live run ran and the
record misses nothing; Foxglove's libraries decode every message to what rosbags reads; the
best fitness equals its re-score from the bag; the figures are PNGs and the report's numbers
its JSON's; hp-report reproduces the report from the log alone."""

import json
import re
import subprocess
import sys

import numpy as np
import pytest

pytestmark = pytest.mark.ros

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow(seconds=30)
def test_a_tiny_main_job_end_to_end(tmp_path, ros_domain_id):
    run_folder = _run_job(tmp_path / "main", ros_domain_id)
    bag_opens_in_rosbags_and_holds_the_twin_topics(run_folder)
    the_live_run_really_ran_and_the_record_misses_nothing(run_folder)
    every_message_of_the_bag_decodes_with_foxglove(run_folder)
    best_fitness_equals_the_one_rescored_from_the_bag(run_folder)
    figures_are_valid_pngs_and_report_numbers_equal_the_json(run_folder)
    report_command_reproduces_the_report_from_the_log_alone(run_folder, tmp_path)


@pytest.mark.slow(seconds=8)
def test_a_job_refuses_a_domain_with_another_twin_and_its_nodes_never_join_it(tmp_path, ros_env):
    """Another twin's simulator in the domain: exit 2 naming it, the run folder gone, and the
    job's recorder and twin, started behind the gate, never appeared in the ROS graph."""
    import time

    import rclpy

    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        other = rclpy.create_node("simulator", namespace="/twin", context=context)
        out = tmp_path / "run"
        cmd = [sys.executable, "-m", "hp_bringup.main_job", "--out", str(out), "--population-size", "6",
               "--generations", "3", "--duration-s", "4"]
        job = subprocess.Popen(cmd, env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        seen = set()
        deadline = time.monotonic() + 60.0
        while job.poll() is None and time.monotonic() < deadline:  # (the job is a process: we watch its graph)
            seen |= {f"{ns.rstrip('/')}/{name}" for name, ns in other.get_node_names_and_namespaces()}
            time.sleep(0.05)
        stdout, stderr = job.communicate(timeout=30)
    finally:
        rclpy.try_shutdown(context=context)
    assert job.returncode == 2, stdout[-2000:] + stderr[-2000:]
    assert "another twin is running in this ROS domain (node /twin/simulator)" in stderr
    assert not out.exists()
    assert "/main_job" in seen  # (the graph was watched while the job looked)
    assert not seen & {"/recorder", "/twin/road"}, seen


def _run_job(folder, ros_domain_id):
    import os

    out = folder / "run"
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    cmd = [sys.executable, "-m", "hp_bringup.main_job", "--out", str(out), "--population-size", "6",
           "--generations", "3", "--duration-s", "4", "--robustness-seeds", "3"]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert f"run folder {out.resolve()}" in proc.stdout
    assert re.search(r"KOA\s+generation\s+3\s+evaluations\s+24/24", proc.stdout)  # progress was shown
    return out


def bag_opens_in_rosbags_and_holds_the_twin_topics(run_folder):
    from rosbags.highlevel import AnyReader

    with AnyReader([run_folder / "bag"]) as reader:
        topics = {c.topic: c.msgtype for c in reader.connections}
        counts = {}
        for conn, _, raw in reader.messages(connections=[c for c in reader.connections if c.topic == "/twin/episode/ride_state"]):
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            last = reader.deserialize(raw, conn.msgtype)
    assert topics["/twin/episode/ride_state"] == "hp_msgs/msg/RideState"
    assert topics["/twin/road"] == "hp_msgs/msg/RoadExcitation"
    assert topics["/twin/optimizer_progress"] == "hp_msgs/msg/OptimizerProgress"
    assert counts["/twin/episode/ride_state"] == 2 * 4000  # baseline and optimum, 4 s at 1 ms each
    assert last.sample_index == 3999


def the_live_run_really_ran_and_the_record_misses_nothing(run_folder):
    """Every message a publisher reported sending is in the bag, topic by topic, and the
    live run's 4 s at 1 kHz are there (ride state, Imu, /clock, its scored metrics)."""
    from hp_bag.accounting import read_summary
    from hp_bag.reader import BagReader

    with BagReader(run_folder / "bag") as reader:
        summary = read_summary(reader.custom_data)
        counts = {t: i.message_count for t, i in reader.topics.items()}
    for topic in ("/twin/ride_state", "/twin/imu", "/clock"):
        assert counts[topic] == 4000, topic
    assert counts["/twin/road"] == 4001 and counts["/twin/run_metrics"] == 1
    assert counts["/twin/optimizer_progress"] == 4 * 4  # four algorithms, generations 0..3
    assert set(summary) == set(counts)
    for topic, account in summary.items():
        assert account.published == account.recorded == counts[topic], (topic, account)
        assert account.lost == account.gaps == account.before_subscription == 0, (topic, account)
    results = json.loads((run_folder / "results.json").read_text())
    assert results["live_run"]["samples_scored"] == 4000 - 2000  # 4 s, the first 2 s are the warm-up
    assert results["record"]["/twin/road"]["lost"] == 0
    phases = results["phases"]  # where the time went: consecutive phases that add up to the whole
    names = [p["phase"] for p in phases["table"]]
    assert names[:2] == ["start-up", "live run"] and names[-2:] == ["re-score from the bag", "report (robustness seeds, figures)"]
    assert abs(sum(p["wall_s"] for p in phases["table"]) - phases["total_s"]) < 0.01 * len(names)
    assert all(0.0 <= p.get("simulation_s", 0.0) <= p["wall_s"] + 0.01 for p in phases["table"]), phases
    assert phases["other_s"] == pytest.approx(phases["total_s"] - phases["simulation_s"] - phases["live_run_s"], abs=0.01)


def every_message_of_the_bag_decodes_with_foxglove(run_folder):
    """Foxglove's own libraries decode all of it; the values equal rosbags' reading."""
    from foxglove_support import decode_with_foxglove, dumped_messages, topic_counts, topic_errors
    from rosbags.highlevel import AnyReader

    report = decode_with_foxglove(run_folder / "bag", ["/twin/optimizer_progress", "/twin/run_metrics"])
    assert topic_errors(report) == {}
    counts = topic_counts(report)
    assert all(ok == total for ok, total in counts.values()), counts
    assert sum(total for _, total in counts.values()) > 30_000
    with AnyReader([run_folder / "bag"]) as reader:
        want = {c.topic: [reader.deserialize(raw, c.msgtype) for _, _, raw in reader.messages(connections=[c])]
                for c in reader.connections if c.topic in ("/twin/optimizer_progress", "/twin/run_metrics")}
    dumped = dumped_messages(report)
    got = {t: dumped[t] for t in want}
    assert [m["best_fitness"] for m in got["/twin/optimizer_progress"]] == [
        m.best_fitness for m in want["/twin/optimizer_progress"]]
    assert [m["generation"] for m in got["/twin/optimizer_progress"]] == [m.generation for m in want["/twin/optimizer_progress"]]
    live = got["/twin/run_metrics"][0]
    assert live["objective"] == want["/twin/run_metrics"][0].objective
    assert live["rms_deflection_m"] == list(want["/twin/run_metrics"][0].rms_deflection_m)
    assert [c["name"] for c in live["constraints"]] == [c.name for c in want["/twin/run_metrics"][0].constraints]


def best_fitness_equals_the_one_rescored_from_the_bag(run_folder):
    from hp_ros.telemetry.ride_log import read_ride_signals
    from hp_sim.config import TwinConfig, load_yaml
    from hp_sim.metrics import ride_metrics
    from hp_sim.scoring import fitness

    results = json.loads((run_folder / "results.json").read_text())
    cfg: TwinConfig = load_yaml(run_folder / "twin.yaml")
    runs = [read_ride_signals(run_folder / "bag", "/twin/episode/ride_state", run=k) for k in (0, 1)]
    assert all(r.complete for r in runs)
    m = [ride_metrics(r.signals, cfg.vehicle, cfg.strut, cfg.run) for r in runs]
    rescored = fitness(m[1], m[0])[0]
    best = results["best"]
    assert best["fitness"] == min(a["best"]["fitness"] for a in results["algorithms"].values())
    assert rescored == pytest.approx(best["fitness"], rel=1e-9)
    assert best["rescored_from_bag"]["agree"]
    assert set(results["algorithms"]) == {"koa", "ga", "pso", "gwo"}
    assert all(a["evaluations"] == 24 for a in results["algorithms"].values())
    params = (run_folder / "best_params.yaml").read_text()
    assert f"{best['x'][0]!r}" in params or f"{best['x'][0]}" in params


def figures_are_valid_pngs_and_report_numbers_equal_the_json(run_folder):
    report = run_folder / "report"
    data = json.loads((report / "report.json").read_text())
    md = (report / "report.md").read_text()
    figures = sorted((report / "figures").glob("*.png"))
    assert len(figures) == 5
    for f in figures:
        assert f.read_bytes()[:8] == PNG and f.stat().st_size > 10_000
        assert f"](figures/{f.name})" in md
    for r in data["table3"]:
        line = next(li for li in md.splitlines() if li.startswith(f"| {r['quantity']} ("))
        cells = [c.strip() for c in line.strip("|").split("|")]
        prec = {"m": 5, "N": 0}.get(r["unit"], 4)
        assert float(cells[1]) == pytest.approx(r["before"], abs=10 ** -prec / 2 + 1e-12)
        assert float(cells[2]) == pytest.approx(r["after"], abs=10 ** -prec / 2 + 1e-12)
        assert float(cells[3]) == pytest.approx(r["improvement_pct"], abs=0.005 + 1e-12)
    results = json.loads((run_folder / "results.json").read_text())
    assert data["objective_after"] == pytest.approx(results["best"]["fitness"], rel=1e-9)
    assert len(data["robustness"]["seeds"]) == 3
    assert np.isfinite(data["robustness"]["objective"]["mean"])


def report_command_reproduces_the_report_from_the_log_alone(run_folder, tmp_path):
    from hp_bringup.analysis import main

    assert main([str(run_folder / "bag"), "--topic", "/twin/episode/ride_state", "--robustness-seeds", "0",
                 "--out", str(tmp_path / "r")]) == 0
    again = json.loads((tmp_path / "r" / "report.json").read_text())
    first = json.loads((run_folder / "report" / "report.json").read_text())
    assert again["table3"] == first["table3"]
    assert main([str(tmp_path / "nope"), "--out", str(tmp_path / "x")]) == 2
