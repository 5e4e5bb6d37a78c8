"""A signal to a simulator process in the middle of an episode (the one behaviour of the
simulator that needs its process: the shutdown on SIGINT). Everything else the simulator does
is tested on the harness (tests/harness/test_simulator_*.py)."""

from __future__ import annotations

import os
import signal
from typing import Any

import pytest
from nodes_support import WAIT_S, Processes, all_alive, send_goal

pytestmark = [pytest.mark.ros, pytest.mark.timeout(120)]


def test_sigint_during_an_episode_aborts_it_and_the_client_gets_the_reason(ros: Any, ros_domain_id: int) -> None:
    """The shutdown lets the running episode answer: aborted, "simulator shutting down after
    N of M samples", then the process exits 0 without a traceback."""
    from action_msgs.msg import GoalStatus
    from rclpy.action import ActionClient

    from hp_msgs.action import RunEpisode
    from hp_msgs.msg import RunSettings, SuspensionParams

    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env.pop("ROS_STATIC_PEERS", None)
    procs = Processes(env)
    try:
        sim = procs.start("hp_ros", "simulator", "-r", "__ns:=/stop", "-p", "episode_chunk_s:=0.05",
                          "-p", "publish_clock:=false")
        client: Any = ActionClient(ros.node("stop_test"), RunEpisode, "/stop/run_episode")
        alive = all_alive(sim)
        ros.spin_until(lambda: alive() and client.server_is_ready(), WAIT_S, "run_episode")
        # ten minutes of road: far from done when the signal comes
        goal = RunEpisode.Goal(params=SuspensionParams(), settings=RunSettings(duration_s=600.0, warmup_s=1.0))
        feedback: list[Any] = []
        handle = send_goal(ros, client, goal, "/stop/run_episode", feedback_callback=feedback.append)
        assert handle.accepted
        ros.spin_until(lambda: alive() and len(feedback) >= 2, WAIT_S, "episode feedback")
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
    finally:
        procs.close()
