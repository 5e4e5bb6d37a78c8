"""The main job end to end with a tiny budget: real processes, a real bag, a real report."""

import json
import re
import subprocess
import sys

import numpy as np
import pytest

pytestmark = pytest.mark.ros

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory, ros_domain_id):
    import os

    out = tmp_path_factory.mktemp("main") / "run"
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    cmd = [sys.executable, "-m", "hp_bringup.main_job", "--out", str(out), "--population-size", "6",
           "--generations", "3", "--duration-s", "4", "--robustness-seeds", "3"]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert f"run folder {out.resolve()}" in proc.stdout
    assert re.search(r"KOA\s+generation\s+3\s+evaluations\s+24/24", proc.stdout)  # progress was shown
    return out


def test_bag_opens_in_rosbags_and_holds_the_twin_topics(run_folder):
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


def test_best_fitness_equals_the_one_rescored_from_the_bag(run_folder):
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


def test_figures_are_valid_pngs_and_report_numbers_equal_the_json(run_folder):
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


def test_report_command_reproduces_the_report_from_the_log_alone(run_folder, tmp_path):
    from hp_bringup.analysis import main

    assert main([str(run_folder / "bag"), "--topic", "/twin/episode/ride_state", "--robustness-seeds", "0",
                 "--out", str(tmp_path / "r")]) == 0
    again = json.loads((tmp_path / "r" / "report.json").read_text())
    first = json.loads((run_folder / "report" / "report.json").read_text())
    assert again["table3"] == first["table3"]
    assert main([str(tmp_path / "nope"), "--out", str(tmp_path / "x")]) == 2
