"""hp-launch with real processes: the stop sequence (SIGINT, SIGTERM, SIGABRT with the stacks,
SIGKILL; stop order, a recorder last; no orphan left), a real twin started and stopped cleanly,
a node that fails to start failing the launch, and a node process whose ROS shutdown hangs ended
by its own watchdog."""

from __future__ import annotations

import io
import os
import re
import signal
import subprocess
import sys
import textwrap
import threading
import time
import uuid
from pathlib import Path
from typing import Any

import pytest
import yaml
from nodes_support import marked_processes

from hp_bringup.launch import LaunchConfigError, Launcher, LaunchSpec, NodeSpec
from hp_bringup.launch_file import read_launch_file

WAIT_S = 60.0


def _marked_processes(marker: str) -> list[int]:
    return marked_processes("HP_LAUNCH_TEST", marker)


# ------------------------------------------------------------------------------ escalation


def _every_executable_runs(monkeypatch: Any, script: Path) -> None:
    """Make every node's executable the Python ``script`` (its arguments passed on)."""
    wrapper = script.with_suffix("")
    wrapper.write_text(f"#!/bin/sh\nexec {sys.executable} {script} \"$@\"\n")
    wrapper.chmod(0o755)
    monkeypatch.setattr("hp_bringup.launch.executable_path", lambda package, executable: wrapper)


def _stop_when_ready(launcher: Launcher, out: io.StringIO, nodes: int) -> None:
    """Ask ``launcher`` to stop (from a thread) once ``nodes`` of its nodes printed "ready"."""
    def stop() -> None:
        deadline = time.monotonic() + WAIT_S
        while out.getvalue().count("] ready") < nodes and time.monotonic() < deadline:
            time.sleep(0.05)
        launcher.request_stop()

    threading.Thread(target=stop, daemon=True).start()


def test_the_stop_sequence_escalates_keeps_the_stop_order_and_leaves_no_orphans(monkeypatch: Any,
                                                                               tmp_path: Path) -> None:
    """Nodes that ignore SIGINT (and SIGTERM, and SIGABRT) are stopped by the next signal; the
    one stopped by SIGABRT printed where it hung first; a child they started in their process
    group does not survive them. A node of stop_order 1 is signalled only once every node of
    order 0 has exited."""
    marker = uuid.uuid4().hex
    script = tmp_path / "stubborn.py"
    script.write_text(textwrap.dedent("""
        import signal, subprocess, sys, time
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        if "--ignore-term" in sys.argv:
            signal.signal(signal.SIGTERM, signal.SIG_IGN)
        if "--ignore-abort" in sys.argv:
            signal.signal(signal.SIGABRT, signal.SIG_IGN)
        subprocess.Popen([sys.executable, "-c", "import time; time.sleep(300)"])  # a grandchild
        print("ready", flush=True)
        time.sleep(300)
    """))
    _every_executable_runs(monkeypatch, script)
    monkeypatch.setenv("HP_LAUNCH_TEST", marker)
    spec = LaunchSpec(nodes=(NodeSpec("soft", "x", "stubborn"), NodeSpec("hard", "x", "stubborn", args=("--ignore-term",)),
                             NodeSpec("harder", "x", "stubborn", args=("--ignore-term", "--ignore-abort"))))
    out = io.StringIO()
    launcher = Launcher(spec, out=out, sigint_timeout_s=0.5, sigterm_timeout_s=0.5)
    _stop_when_ready(launcher, out, 3)
    start = time.monotonic()
    code = launcher.run()
    log = out.getvalue()
    assert code == 1, log  # none stopped cleanly
    assert "still running after SIGINT + 0.5 s: soft, hard, harder; sending SIGTERM" in log, log
    assert "still running after SIGTERM + 0.5 s: hard, harder; sending SIGABRT" in log, log
    assert "still running after SIGABRT + 2 s: harder; sending SIGKILL" in log, log
    assert re.search(r"failed: soft \(exit -15 when stopped\), hard \(exit -6 when stopped\), "
                     r"harder \(exit -9 when stopped\)", log), log
    # the aborted node's stack, where it hung (faulthandler), is in its output
    assert re.search(r"\[hard\] Current thread .*most recent call first", log), log
    assert re.search(r"\[hard\]   File .*stubborn.py\", line \d+ in <module>", log), log
    assert time.monotonic() - start < WAIT_S
    assert _marked_processes(marker) == []  # grandchildren included

    stops = tmp_path / "stops.log"
    script = tmp_path / "logger.py"
    script.write_text(textwrap.dedent(f"""
        import signal, sys, time
        def stop(*_):
            time.sleep(0.3)  # a node that takes a moment to stop
            with open({str(stops)!r}, "a") as f:
                f.write(sys.argv[1] + "\\n")
            sys.exit(0)
        signal.signal(signal.SIGINT, stop)
        print("ready", flush=True)
        time.sleep(300)
    """))
    _every_executable_runs(monkeypatch, script)
    spec = LaunchSpec(nodes=(NodeSpec("recorder", "x", "logger", args=("recorder",), stop_order=1),
                             NodeSpec("a", "x", "logger", args=("a",)), NodeSpec("b", "x", "logger", args=("b",))))
    out = io.StringIO()
    launcher = Launcher(spec, out=out, sigint_timeout_s=5.0, sigterm_timeout_s=1.0)
    _stop_when_ready(launcher, out, 3)
    assert launcher.run() == 0, out.getvalue()
    order = stops.read_text().split()
    assert sorted(order[:2]) == ["a", "b"] and order[2] == "recorder", order
    bad = tmp_path / "bad.launch.yaml"
    bad.write_text("launch:\n  - let: {name: hp_launch, value: '{stop_order: {a: 10}}'}\n"
                   "  - node: {pkg: x, exec: y, name: a}\n")
    with pytest.raises(LaunchConfigError) as err:
        read_launch_file(bad)
    assert err.value.field == "let hp_launch.stop_order"


# ------------------------------------------------------------------------------ real nodes


def _launch(description: Path, env: dict[str, str], log_dir: Path) -> subprocess.Popen:
    from nodes_support import executable

    return subprocess.Popen([executable("hp_bringup", "hp-launch"), str(description), "--log-dir", str(log_dir),
                             "--sigint-timeout", "15"], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, start_new_session=True)


def _collect(process: subprocess.Popen) -> tuple[list[str], threading.Thread]:
    lines: list[str] = []
    assert process.stdout is not None
    stdout = process.stdout
    thread = threading.Thread(target=lambda: lines.extend(stdout), daemon=True)
    thread.start()
    return lines, thread


@pytest.mark.ros
@pytest.mark.timeout(240)
def test_a_real_twin_starts_and_stops_cleanly_and_a_node_that_cannot_start_fails_the_launch(ros: Any,
                                                                                          tmp_path: Path) -> None:
    marker = uuid.uuid4().hex
    description = tmp_path / "twin.launch.yaml"
    description.write_text(yaml.safe_dump({"launch": [
        {"node": {"pkg": "hp_ros", "exec": "road", "name": "road", "namespace": "/lt",
                  "param": [{"name": "duration_s", "value": 2.0}, {"name": "loop", "value": True},
                            {"name": "rate_factor", "value": 2.0}]}},
        {"node": {"pkg": "hp_ros", "exec": "simulator", "name": "simulator", "namespace": "/lt",
                  "param": [{"name": "duration_s", "value": 2.0}, {"name": "warmup_s", "value": 0.5},
                            {"name": "publish_decimation", "value": 20}],
                  "remap": [{"from": "run_metrics", "to": "/lt/metrics_remapped"}]}},
    ]}))
    env = dict(ros.env, HP_LAUNCH_TEST=marker)
    process = _launch(description, env, tmp_path / "logs")
    lines, reader = _collect(process)
    try:
        from hp_msgs.msg import RunMetrics
        from hp_ros.qos import latched_qos

        node = ros.node("launch_watch")
        metrics: list[Any] = []
        node.create_subscription(RunMetrics, "/lt/metrics_remapped", metrics.append, latched_qos(10))
        ros.spin_until(lambda: process.poll() is None and len(metrics) >= 1, WAIT_S, "a live run of the launched twin")
        assert metrics[0].samples_scored == 1500
        pids = [int(p) for p in re.findall(r"started /lt/\w+ \(pid (\d+)\)", "".join(lines))]
        assert len(pids) == 2 and set(pids) <= set(_marked_processes(marker))
    finally:
        process.send_signal(signal.SIGINT)  # what Ctrl-C does
        code = process.wait(timeout=WAIT_S)
        reader.join(timeout=10)
    text = "".join(lines)
    assert code == 0, text
    assert "[lt/road]" in text and "[lt/simulator]" in text and "all nodes stopped cleanly" in text
    assert "ready: live on /lt/road" in (tmp_path / "logs" / "lt_simulator.log").read_text()  # per-node log file
    assert _marked_processes(marker) == []

    marker = uuid.uuid4().hex
    description = tmp_path / "broken.launch.yaml"
    description.write_text(yaml.safe_dump({"launch": [
        {"node": {"pkg": "hp_ros", "exec": "road", "name": "road", "namespace": "/lf"}},
        {"node": {"pkg": "hp_ros", "exec": "simulator", "name": "simulator", "namespace": "/lf",  # warm-up longer
                  "param": [{"name": "duration_s", "value": 2.0}, {"name": "warmup_s", "value": 3.0}]}},  # than the run
    ]}))
    process = _launch(description, dict(ros.env, HP_LAUNCH_TEST=marker), tmp_path / "logs")
    lines, reader = _collect(process)
    try:
        code = process.wait(timeout=2 * WAIT_S)
    finally:
        if process.poll() is None:
            process.kill()
        reader.join(timeout=10)
    text = "".join(lines)
    assert code == 1, text
    assert re.search(r"\[lf/simulator\] .*cannot start: warmup_s = 3\.0", text), text
    assert "lf/simulator exited with 2: stopping every node" in text and "failed: lf/simulator (exit 2)" in text
    assert _marked_processes(marker) == []  # the road node was stopped too


@pytest.mark.ros
@pytest.mark.timeout(120)
def test_a_node_that_hangs_after_a_stop_signal_is_ended_by_its_watchdog_with_its_stacks(ros: Any, tmp_path: Path) -> None:
    """Every node process ends itself STOP_WATCHDOG_S after the stop signal and prints its
    threads' stacks: with its own exit code 0 when only the ROS teardown hung (a road node whose
    destroy_node never returns: its work was done); a watchdog whose process's work did not
    finish exits with STUCK_EXIT_CODE (the watchdog alone, with a short bound)."""
    from nodes_support import Processes, all_alive, hang_forever_in

    from hp_bag.process import STUCK_EXIT_CODE
    from hp_ros.runtime import STOP_WATCHDOG_S

    hang_forever_in(tmp_path, "rclpy.node.Node.destroy_node")
    env = dict(ros.env, PYTHONPATH=os.pathsep.join([str(tmp_path), ros.env.get("PYTHONPATH", "")]))
    procs = Processes(env)
    try:
        road = procs.start("hp_ros", "road", "-r", "__ns:=/hang", "-p", "loop:=true", "-p", "duration_s:=1.0")
        node = ros.node("hang_watch")
        ros.spin_until(lambda: all_alive(road)() and node.count_publishers("/hang/road") >= 1, WAIT_S, "the road node")
        start = time.monotonic()
        road.process.send_signal(signal.SIGINT)
        code = road.process.wait(timeout=STOP_WATCHDOG_S + 15.0)
        took = time.monotonic() - start
        road._reader.join(timeout=5)
    finally:
        procs.close()
    out = road.output
    assert STOP_WATCHDOG_S <= took <= STOP_WATCHDOG_S + 5.0, (took, out)
    assert f"road: not stopped {STOP_WATCHDOG_S:g} s after the stop signal (ROS shutdown hangs)" in out, out
    assert "in hang_for_good" in out and "in run_node" in out, out  # the stacks say where
    assert code == 0, out
    assert "road: its work was done; only the ROS teardown hung: exiting with 0" in out, out

    unfinished = subprocess.run([sys.executable, "-c", textwrap.dedent("""
        import os, signal, threading, time
        from hp_bag.process import StopWatchdog, stop_signals
        with stop_signals():
            dog = StopWatchdog(0.5, "stuck")
            print("ready", flush=True)
            os.kill(os.getpid(), signal.SIGINT)
            threading.Event().wait(30)  # the work that never finishes
        """)], capture_output=True, text=True, timeout=30, env=ros.env)
    assert unfinished.returncode == STUCK_EXIT_CODE, unfinished.stderr
    assert "stuck: not stopped 0.5 s after the stop signal" in unfinished.stderr, unfinished.stderr
    assert "only the ROS teardown hung" not in unfinished.stderr
