"""``hp-record`` as a process, as a user starts it, on the topics of a twin that runs in this
process (the harness: road and simulator on the test clock). What needs the process
boundary, with three recorders at once: one stops on SIGINT with exit code 0 and a finished
bag that holds the twin's messages and their accounting; a SIGKILLed one leaves a file whose
complete chunks ``hp-recover`` saves; one whose drain hangs after SIGTERM (injected by a
sitecustomize) is ended by its watchdog, exit code 3, with the bag finished. Recording, playing and the accounting themselves are tested in
tests/harness/test_bag_*.py.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pytest
import yaml
from bag_support import complete_chunk_messages
from nodes_support import REPO, hang_forever_in, source_env
from rosbags.highlevel import AnyReader

from hp_bag.accounting import CUSTOM_DATA_KEY
from hp_bag.reader import BagReader

pytestmark = [pytest.mark.ros, pytest.mark.timeout(120)]


def _script(name: str) -> str:
    """A console script of the workspace by name."""
    found = sorted((REPO / "ros2_ws" / "install").glob(f"*/lib/*/{name}"))
    assert len(found) == 1, f"console script {name}: found {found}"
    return str(found[0])


class RecorderProcess:
    """One ``hp-record`` process (node name ``name``, bag ``tmp/name``) with its output in files."""

    def __init__(self, env: dict[str, str], tmp: Path, name: str, args: Sequence[str], hang_in: str | None = None) -> None:
        env = source_env(env)
        if hang_in is not None:  # a sitecustomize first on the path makes ``hang_in`` never return
            hang = tmp / f"hang-{name}"
            hang.mkdir()
            hang_forever_in(hang, hang_in)
            env["PYTHONPATH"] = os.pathsep.join([str(hang), env["PYTHONPATH"]])
        self.name, self.bag = name, tmp / name
        self.err = tmp / f"{name}.err"
        with self.err.open("w") as e:
            self.p = subprocess.Popen([_script("hp-record"), "-o", str(self.bag), *args, "--ros-args", "-r", f"__node:={name}"],
                                      stdout=subprocess.DEVNULL, stderr=e, env=env, cwd=tmp)

    @property
    def stderr(self) -> str:
        return self.err.read_text()

    def wait(self, timeout_s: float = 30.0) -> int:
        try:
            return self.p.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.p.kill()
            self.p.wait()
            pytest.fail(f"{self.name} did not exit within {timeout_s} s; stderr:\n{self.stderr}")


@pytest.mark.slow(seconds=12)
def test_hp_record_stops_on_signals_with_its_accounting_and_a_killed_ones_chunks_are_recovered(
        twin: Any, ros_env: dict[str, str], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from hp_bag import recover
    from hp_bag.process import STUCK_EXIT_CODE
    from hp_msgs.msg import RideState, RunMetrics
    from hp_ros.nodes.road_node import RoadNode
    from hp_ros.nodes.simulator_node import SimulatorNode
    from hp_ros.qos import latched_qos, stream_qos
    from hp_ros.telemetry.ride_log import read_run_config

    twin.add(SimulatorNode, namespace="/twin", duration_s=1.0, warmup_s=0.2)
    test = twin.node("bag_test")
    rides: list[bytes] = []
    test.create_subscription(RideState, "/twin/ride_state", rides.append, stream_qos(), raw=True)
    metrics = twin.collect(RunMetrics, "/twin/run_metrics", latched_qos())
    # the road starts once the simulator and every recorder read it
    twin.add(RoadNode, namespace="/twin", duration_s=1.0,
             wait_for_nodes="simulator,/rec_int,/rec_kill,/rec_drain")
    common = ["-p", "100"]
    two = ["--topics", "/twin/ride_state", "/twin/road", *common]
    # the recorder of the default topics first: it adapts its QoS on /diagnostics to the twin's publishers
    # (volatile); another recorder's status publisher (transient local), found first, would make it
    # subscribe transient local, and the twin's volatile counts would not reach it
    recorders = {"rec_int": RecorderProcess(ros_env, tmp_path, "rec_int", common)}
    # a process starting takes wall time: the test clock stands still meanwhile
    twin.settle_until(lambda: "rec_int" in {i.node_name for i in test.get_subscriptions_info_by_topic("/diagnostics")},
                      what="rec_int to subscribe to /diagnostics")
    recorders |= {
        "rec_kill": RecorderProcess(ros_env, tmp_path, "rec_kill", [*two, "--max-cache-size", "16384", "--chunk-interval-s", "0.2",
                                                              "--meta", "hp_twin.run_config:seed=4"]),
        # its drain never ends: the watchdog finishes the bag 1 + 2 s after the signal
        "rec_drain": RecorderProcess(ros_env, tmp_path, "rec_drain", [*two, "--drain-timeout-s", "1", "--stuck-after-s", "2"],
                                     hang_in="hp_bag.recorder.Recorder.finish"),
    }

    def alive() -> bool:
        exited = {n: r.p.poll() for n, r in recorders.items() if r.p.poll() is not None}
        assert not exited, f"exited early: {exited}; {[recorders[n].stderr for n in exited]}"
        return True

    twin.settle_until(lambda: alive() and {"rec_kill", "rec_drain"} <= {
        i.node_name for i in test.get_subscriptions_info_by_topic("/twin/ride_state")}, what="rec_kill and rec_drain to subscribe")
    started_ns = time.time_ns()
    twin.until(lambda: alive() and metrics, sim_s=300.0, what="the stream's run metrics", step_s=0.02)
    live = tmp_path / "rec_kill" / "rec_kill_0.mcap"
    # the chunk interval closes the open chunk: every ride state reaches the file
    twin.until(lambda: alive() and set(rides) <= set(complete_chunk_messages(live)), sim_s=300.0,
               what="every ride state in rec_kill's complete chunks", step_s=0.05)
    twin.stop()  # the twin's last counts on /diagnostics (its final report waits for the readers' acknowledgements)
    twin.settle()
    recorders["rec_kill"].p.send_signal(signal.SIGKILL)
    stopped_ns = time.time_ns()
    infos = {i.node_name: i.qos_profile for i in test.get_subscriptions_info_by_topic("/twin/run_metrics")}
    assert infos["rec_int"].durability.name == "TRANSIENT_LOCAL"  # as the latched topic's publisher offers
    for name, sig in (("rec_int", signal.SIGINT), ("rec_drain", signal.SIGTERM)):
        recorders[name].p.send_signal(sig)
    codes = {n: r.wait() for n, r in recorders.items()}

    # SIGINT: exit 0, the bag finished, with everything the twin sent and the accounting of it
    rec = recorders["rec_int"]
    err = rec.stderr
    assert codes["rec_int"] == 0 and "(stopped by SIGINT); nothing lost" in err, err
    with AnyReader([rec.bag]) as r:  # the independent reader
        assert {"/twin/ride_state", "/twin/road", "/twin/imu", "/twin/run_metrics", "/diagnostics"} <= {
            c.topic for c in r.connections}
        conns = [c for c in r.connections if c.topic == "/twin/ride_state"]
        assert [bytes(raw) for _, _, raw in r.messages(connections=conns)] == rides
    info = yaml.safe_load((rec.bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    accounting = json.loads(info["custom_data"][CUSTOM_DATA_KEY])
    for topic in ("/twin/ride_state", "/twin/road", "/twin/imu", "/twin/run_metrics"):
        a = accounting[topic]
        assert a["published"] == a["recorded"] and a["lost"] == 0 and a["before_subscription"] == 0, (topic, a)
    assert accounting["/twin/ride_state"]["recorded"] == len(rides)
    # without sim time: log time = the system clock's receive time, publish time = when the simulator sent it
    # (the DDS source timestamp, as rosbag2 stores it), not the header stamp (the twin's time)
    with BagReader(rec.bag) as r:
        times = [(m.log_time_ns, m.publish_time_ns) for m in r.messages(["/twin/ride_state"])]
    assert all(started_ns <= pt <= lt <= stopped_ns for lt, pt in times)
    assert [lt for lt, _ in times] == sorted(lt for lt, _ in times)

    # SIGKILL: the bag is unfinished; hp-recover saves every complete chunk, and the metadata record
    kill = recorders["rec_kill"]
    assert codes["rec_kill"] == -signal.SIGKILL
    with pytest.raises(Exception, match="hp-recover"):
        BagReader(kill.bag)
    assert recover.main([str(kill.bag)]) == 0
    saved = complete_chunk_messages(live)
    assert f"{len(saved)} messages saved" in capsys.readouterr().out
    for source in (kill.bag, live):
        with AnyReader([source]) as r:
            conns = [c for c in r.connections if c.topic == "/twin/ride_state"]
            assert [bytes(raw) for _, _, raw in r.messages(connections=conns)] == rides
    with BagReader(kill.bag) as r:
        assert read_run_config(r).raw["seed"] == "4"

    # a drain that hangs (after SIGTERM): the watchdog prints where, finishes the bag without ROS (with what had
    # arrived) and exits with 3
    err = recorders["rec_drain"].stderr
    assert codes["rec_drain"] == STUCK_EXIT_CODE, err
    assert "not stopped 3 s after the stop signal (ROS shutdown hangs)" in err and "in hang_for_good" in err, err
    assert "(stopped by SIGTERM; the ROS shutdown hung, the bag was finished without it);" in err, err
    with BagReader(recorders["rec_drain"].bag) as r:  # finished
        held = [m.data for m in r.messages(["/twin/ride_state"])]
    assert held and held == rides[:len(held)]
