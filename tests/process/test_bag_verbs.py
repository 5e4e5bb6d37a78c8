"""``hp-twin bag`` end to end, as a ROS user types it: ``record --use-sim-time -d 1`` of a topic
and the test's /clock, stopped by Ctrl-C; ``info``; ``play -p`` (paused until ``~/resume``,
std_srvs/Trigger) with ``--remap`` to a subscriber that gets every message; ``reindex``."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import time
from pathlib import Path
from typing import Any

import pytest
from nodes_support import REPO, WAIT_S

pytestmark = pytest.mark.ros

HP_TWIN = str(REPO / "ros2_ws" / "hp-twin")


def _start(args: list[str], env: dict[str, str], cwd: Path, log: Path) -> subprocess.Popen:
    with log.open("w") as sink:
        return subprocess.Popen([HP_TWIN, "bag", *args], env=env, cwd=cwd, stdout=sink, stderr=subprocess.STDOUT,
                                text=True, start_new_session=True)


@pytest.mark.slow(seconds=11)
@pytest.mark.timeout(180)
def test_record_info_play_and_reindex_through_hp_twin_bag(ros: Any, tmp_path: Path) -> None:
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import String
    from std_srvs.srv import Trigger

    from hp_ros.qos import stream_qos

    node = ros.node("bag_cli_test")
    chatter = node.create_publisher(String, "/chatter", stream_qos(1000))
    clock = node.create_publisher(Clock, "/clock", 10)
    log = tmp_path / "record.log"
    rec = _start(["record", "-o", "bag", "--topics", "/chatter", "/clock", "--use-sim-time", "-d", "1",
                  "--storage-preset-profile", "zstd_small"], ros.env, tmp_path, log)
    try:
        ros.spin_until(lambda: chatter.get_subscription_count() >= 1 and clock.get_subscription_count() >= 1, WAIT_S,
                       "hp-twin bag record to subscribe")
        sent = 0
        for k in range(300):  # 3 s of sim time from t = 1000 s, 100 messages a second
            c = Clock()
            c.clock.sec, c.clock.nanosec = 1000 + k // 100, (k % 100) * 10_000_000
            clock.publish(c)
            chatter.publish(String(data=f"m{k}"))
            sent += 1
            ros.spin_for(lambda: False, 0.005)
        time.sleep(1.0)
    finally:
        os.killpg(rec.pid, signal.SIGINT)
        code = rec.wait(timeout=WAIT_S)
    out = log.read_text()
    assert code == 0, out
    assert re.search(r"hp-record: \d+ messages on 2 topics in [345] file\(s\)", out), out

    info = subprocess.run([HP_TWIN, "bag", "info", "bag"], cwd=tmp_path, env=ros.env, capture_output=True, text=True,
                          timeout=WAIT_S)
    assert info.returncode == 0, info.stderr
    assert f"Topic: /chatter | Type: std_msgs/msg/String | Count: {sent} | Serialization Format: cdr" in info.stdout
    start = re.search(r"Start: .*\((\d+)\.\d{9}\)", info.stdout)
    assert start and 999 <= int(start.group(1)) <= 1001, info.stdout  # sim time, not the wall clock

    got: list[str] = []
    node.create_subscription(String, "/replayed", lambda m: got.append(m.data), stream_qos(1000))
    resume = node.create_client(Trigger, "/hp_player/resume")
    play = _start(["play", "bag", "--topics", "/chatter", "--remap", "/chatter:=/replayed", "-r", "10", "-p"],
                  ros.env, tmp_path, tmp_path / "play.log")
    try:
        ros.spin_until(resume.service_is_ready, WAIT_S, "the player's ~/resume service")
        ros.spin_for(lambda: False, 1.0)
        assert got == []  # paused
        answer = ros.wait_future(resume.call_async(Trigger.Request()), WAIT_S, "~/resume")
        assert answer.success is False and answer.message == "playing"  # success = paused
        ros.spin_until(lambda: len(got) >= sent, WAIT_S, "every replayed message")
        assert play.wait(timeout=WAIT_S) == 0, (tmp_path / "play.log").read_text()
    finally:
        if play.poll() is None:
            os.killpg(play.pid, signal.SIGKILL)
    assert got == [f"m{k}" for k in range(sent)]

    (tmp_path / "bag" / "metadata.yaml").unlink()
    reindex = subprocess.run([HP_TWIN, "bag", "reindex", "bag"], cwd=tmp_path, env=ros.env, capture_output=True,
                             text=True, timeout=WAIT_S)
    assert reindex.returncode == 0 and (tmp_path / "bag" / "metadata.yaml").is_file(), reindex.stderr
