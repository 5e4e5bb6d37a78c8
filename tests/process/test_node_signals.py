"""A node process and its stop signal, the behaviours that need the process: a simulator that
gets SIGINT in the middle of an episode lets the episode answer (aborted, with the reason) and
exits 0; a node whose ROS shutdown hangs after the signal is ended by its own watchdog
(STOP_WATCHDOG_S) with its threads' stacks. The two processes run side by side (the watchdog's
wait overlaps the episode). Everything else the simulator does is tested on the harness
(tests/harness/test_simulator_*.py); hp-launch's stop sequence in test_nodes_launch.py."""

from __future__ import annotations

import datetime
import math
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from nodes_support import WAIT_S, Processes, all_alive, hang_forever_in, send_goal

pytestmark = [pytest.mark.ros, pytest.mark.timeout(120)]


@pytest.mark.slow(seconds=20)
def test_sigint_aborts_a_running_episode_with_its_reason_and_a_hung_shutdown_is_ended_by_the_watchdog(
        ros: Any, tmp_path: Path) -> None:
    """The simulator: aborted, "simulator shutting down after N of M samples", exit 0 without a
    traceback. The road node whose destroy_node never returns: ended STOP_WATCHDOG_S after the
    signal with exit code 0 (only the ROS teardown hung: its work was done) and the stacks; a
    watchdog whose process's work did not finish exits with STUCK_EXIT_CODE (the watchdog
    alone, with a short bound), and one whose main thread holds the GIL is ended by faulthandler's
    timer."""
    from action_msgs.msg import GoalStatus
    from rclpy.action import ActionClient

    from hp_bag.process import BACKSTOP_S, STUCK_EXIT_CODE
    from hp_msgs.action import RunEpisode
    from hp_msgs.msg import RunSettings, SuspensionParams
    from hp_ros.runtime import STOP_WATCHDOG_S

    hang_forever_in(tmp_path, "rclpy.node.Node.destroy_node")
    hanging = Processes(dict(ros.env, PYTHONPATH=os.pathsep.join([str(tmp_path), ros.env.get("PYTHONPATH", "")])))
    procs = Processes(ros.env)
    try:
        road = hanging.start("hp_ros", "road", "-r", "__ns:=/hang", "-p", "loop:=true", "-p", "duration_s:=1.0")
        sim = procs.start("hp_ros", "simulator", "-r", "__ns:=/stop", "-p", "episode_chunk_s:=0.05",
                          "-p", "publish_clock:=false")
        node = ros.node("stop_test")
        client: Any = ActionClient(node, RunEpisode, "/stop/run_episode")
        ros.spin_until(lambda: all_alive(road, sim)() and node.count_publishers("/hang/road") >= 1
                       and client.server_is_ready(), WAIT_S, "the road node and run_episode")
        exited: dict[str, float] = {}
        waiter = threading.Thread(target=lambda: (road.process.wait(), exited.setdefault("at", time.monotonic())),
                                  daemon=True)
        signalled = time.monotonic()
        road.process.send_signal(signal.SIGINT)  # its watchdog's wait runs while the episode does
        waiter.start()

        # ten minutes of road: far from done when the signal comes
        goal = RunEpisode.Goal(params=SuspensionParams(), settings=RunSettings(duration_s=600.0, warmup_s=1.0))
        feedback: list[Any] = []
        handle = send_goal(ros, client, goal, "/stop/run_episode", feedback_callback=feedback.append)
        assert handle.accepted
        ros.spin_until(lambda: all_alive(sim)() and len(feedback) >= 2, WAIT_S, "episode feedback")
        result_future = handle.get_result_async()
        sim.process.send_signal(signal.SIGINT)
        answer = ros.wait_future(result_future, WAIT_S, "the aborted episode's result")
        assert answer.status == GoalStatus.STATUS_ABORTED
        reason = answer.result.reason
        assert not answer.result.success and reason.startswith("simulator shutting down after "), reason
        done = int(reason.split("after ")[1].split(" of")[0])
        assert reason.endswith(" of 600000 samples") and 0 < done < 600000 and done % 50 == 0, reason
        assert sim.stop(timeout_s=WAIT_S) == 0
        assert "Traceback" not in sim.output and "ERROR" not in sim.output, sim.output

        waiter.join(timeout=STOP_WATCHDOG_S + 15.0)
        code = road.process.poll()
        took = exited.get("at", math.inf) - signalled
        road._reader.join(timeout=5)
    finally:
        procs.close()
        hanging.close()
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

    # a main thread that holds the GIL in native code (a C call through ctypes.PyDLL keeps it, as
    # rclpy's node teardown does) leaves the watchdog's thread no turn: faulthandler's timer, which
    # needs no GIL, ends the process BACKSTOP_S later, with the stacks and exit code 1
    held = subprocess.run([sys.executable, "-c", textwrap.dedent("""
        import ctypes, os, signal, time
        from hp_bag.process import StopWatchdog, stop_signals
        with stop_signals():
            dog = StopWatchdog(0.5, "held")
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.1)  # (the watchdog's thread sees the signal)
            ctypes.PyDLL(None).sleep(30)  # the GIL held for 30 s
        """)], capture_output=True, text=True, timeout=30, env=ros.env)
    assert held.returncode == 1, held.stderr
    assert f"Timeout ({datetime.timedelta(seconds=0.5 + BACKSTOP_S)})!" in held.stderr, held.stderr
    assert "most recent call first" in held.stderr and "held: not stopped" not in held.stderr, held.stderr
