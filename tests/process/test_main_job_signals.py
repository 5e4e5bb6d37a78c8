"""The main job under a signal, main jobs side by side, and a node of the job dying.

A signal stops every node within seconds (none is left behind, whatever process group it
runs in), the bag is finished with its metadata, and the exit code is 128 + the signal.
Two jobs on one machine pick different ROS domains and record only their own twin.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path

import pytest
from nodes_support import marked_processes

pytestmark = pytest.mark.ros

TINY = ["--population-size", "6", "--generations", "3", "--duration-s", "4", "--robustness-seeds", "0"]
#: generations of 10 designs x 4 s: the optimiser phase lasts a few seconds, time to signal it
LONGER = ["--population-size", "10", "--generations", "40", "--duration-s", "4", "--robustness-seeds", "0"]


class Job:
    """A main job in its own process group, its output collected, its processes marked."""

    def __init__(self, out: Path, args: list[str], env: dict[str, str]) -> None:
        self.marker = uuid.uuid4().hex
        self.out = out
        self.lines: list[str] = []
        env = dict(env, HP_JOB_TEST=self.marker, PYTHONUNBUFFERED="1")
        self.p = subprocess.Popen([sys.executable, "-m", "hp_bringup.main_job", "--out", str(out), *args], env=env,
                                  stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
        self._reader = threading.Thread(target=self._pump, daemon=True)
        self._reader.start()

    def _pump(self) -> None:
        assert self.p.stdout is not None
        for line in self.p.stdout:
            self.lines.append(line)

    @property
    def output(self) -> str:
        return "".join(self.lines)

    def wait_for(self, text: str, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while text not in self.output:
            if self.p.poll() is not None or time.monotonic() > deadline:
                pytest.fail(f"the job never printed {text!r} (exit {self.p.poll()}):\n{self.output[-4000:]}")
            time.sleep(0.05)

    def wait(self, timeout_s: float) -> int:
        try:
            return self.p.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            pytest.fail(f"the job did not exit within {timeout_s} s:\n{self.output[-4000:]}")
        finally:
            self._reader.join(timeout=5)

    def kill_everything(self) -> None:
        for pid in marked_processes("HP_JOB_TEST", self.marker):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass


def _env(ros_domain_id: int | None) -> dict[str, str]:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env.pop("ROS_DOMAIN_ID", None)
    if ros_domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(ros_domain_id)
    return env


def _road_pids(job: Job) -> list[int]:
    """The pids of ``job``'s road node processes."""
    out = []
    for pid in marked_processes("HP_JOB_TEST", job.marker):
        try:
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if any(part.endswith(b"/road") for part in cmd):
            out.append(pid)
    return out


@pytest.mark.slow(seconds=45)
def test_jobs_side_by_side_keep_to_themselves_a_signal_stops_one_cleanly_and_a_dead_node_ends_one(
        tmp_path: Path) -> None:
    """Main jobs started side by side pick different ROS domains. One is stopped by SIGINT
    in its optimiser phase: every node of it stops within seconds (none is left behind), its
    bag is finished, it exits 130 and says so; then one whose road node dies ends at once
    (exit 1), naming it, its record finished; the first runs to its end and records only its
    own twin, whole. (SIGTERM takes the same path: hp_bag.process.stop_signals, unit-tested.)"""
    from hp_bag.reader import BagReader

    whole = Job(tmp_path / "whole", TINY, _env(None))
    stopped = Job(tmp_path / "stopped", LONGER, _env(None))
    dying: Job | None = None
    try:
        stopped.wait_for("KOA  generation   0", 180.0)
        assert stopped.p.poll() is None, "the job ended before its optimiser phase could be signalled"
        sent = time.monotonic()
        stopped.p.send_signal(signal.SIGINT)
        code = stopped.wait(60.0)
        took = time.monotonic() - sent
        assert code == 128 + signal.SIGINT, stopped.output[-4000:]
        assert "stopped by SIGINT" in stopped.output and "Traceback" not in stopped.output, stopped.output[-4000:]
        assert took < 30.0, f"{took:.1f} s to stop"
        deadline = time.monotonic() + 5.0
        while marked_processes("HP_JOB_TEST", stopped.marker) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert marked_processes("HP_JOB_TEST", stopped.marker) == [], "a node outlived the job"
        assert (tmp_path / "stopped" / "bag" / "metadata.yaml").is_file()
        with BagReader(tmp_path / "stopped" / "bag") as reader:  # checks every file in full
            assert reader.message_count > 0

        # a third job beside the whole one, whose road node dies: the job ends at once (exit 1),
        # naming it, and its record is finished
        dying = Job(tmp_path / "dying", TINY, _env(None))
        dying.wait_for("live run: ", 120.0)
        deadline = time.monotonic() + 30.0
        while not _road_pids(dying) and time.monotonic() < deadline:
            time.sleep(0.05)
        pids = _road_pids(dying)
        assert pids, "the road node never started"
        killed = time.monotonic()
        for pid in pids:
            os.kill(pid, signal.SIGKILL)
        code = dying.wait(60.0)
        assert code == 1, dying.output[-4000:]
        assert time.monotonic() - killed < 30.0
        assert "the twin processes stopped" in dying.output and "road (exit -9)" in dying.output, dying.output[-4000:]
        assert "Traceback" not in dying.output
        assert (tmp_path / "dying" / "bag" / "metadata.yaml").is_file()  # the record is finished all the same
        BagReader(tmp_path / "dying" / "bag").close()  # opening checks every file in full (BagError if damaged)

        assert whole.wait(300.0) == 0, whole.output[-4000:]
        domains = [next(line for line in job.lines if "ROS domain" in line).split("ROS domain ")[1].split()[0]
                   for job in (whole, stopped, dying)]
        assert len(set(domains)) == 3, domains
        assert "nothing lost" in whole.output
        with BagReader(whole.out / "bag") as reader:
            counts = {t: i.message_count for t, i in reader.topics.items()}
        assert counts["/twin/episode/ride_state"] == 2 * 4000 and counts["/twin/ride_state"] == 4000, counts
        assert counts["/twin/optimizer_progress"] == 4 * 4, counts
    finally:
        for job in (whole, stopped, dying):
            if job is not None:
                job.kill_everything()
