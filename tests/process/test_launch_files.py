"""Every shipped launch file runs under ``hp-twin launch``: all its nodes come up, each node's
output is also in its own log file (``--log-dir``), and Ctrl-C (SIGINT) stops every one of them
cleanly (exit 0, no process left). Two lanes of files one after the other, each lane in a ROS
domain of its own; fleets with one truck, servers on free ports."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import threading
import time
import uuid
from pathlib import Path
from typing import Any

import pytest
from nodes_support import REPO, marked_processes

pytestmark = pytest.mark.ros

LAUNCH_DIR = REPO / "ros2_ws" / "src" / "hp_bringup" / "launch"
UP_WITHIN_S = 45.0


def _arguments(name: str, tmp: Path) -> list[str]:
    return {
        "live_view.launch.yaml": [f"bag:={tmp}/live/bag", "port:=0", "page_port:=0", "page_data_port:=0"],
        "optimization.launch.yaml": [f"output_dir:={tmp}/optimizer"],
        "fleet.launch.yaml": ["trucks:=1", f"bag_dir:={tmp}/fleet"],
        "shadow_fleet.launch.yaml": ["trucks:=1", f"bag_dir:={tmp}/shadow"],
        # no CAN socket on a test machine: python-can's in-process bus
        "can_shadow.launch.yaml": ["interface:=virtual", "channel:=hp_twin_test", "page_port:=0", "page_data_port:=0"],
    }.get(name, [])


def _up(text: str) -> bool:
    started = re.findall(r"\[hp-launch\] started (\S+) \(pid", text)
    return bool(started) and all(f"[{n.lstrip('/')}] " in text for n in started)


#: The files, in two lanes that run side by side (the heavier ones apart).
LANES = (("two_trucks.launch.yaml", "live_twin.launch.yaml", "optimization.launch.yaml", "can_shadow.launch.yaml"),
         ("live_view.launch.yaml", "shadow_fleet.launch.yaml", "fleet.launch.yaml"))


def _run(name: str, env: dict[str, str], tmp: Path) -> tuple[float, str | None]:
    """(seconds, None or what went wrong) of one launch file started and stopped by SIGINT."""
    marker = uuid.uuid4().hex
    log = tmp / f"{name}.log"
    began = time.monotonic()
    with log.open("w") as sink:
        p = subprocess.Popen([str(REPO / "ros2_ws" / "hp-twin"), "launch", "hp_bringup", name, *_arguments(name, tmp),
                              "--sigint-timeout", "15", "--log-dir", str(tmp / f"{name}.nodes")],
                             env=dict(env, HP_LAUNCH_TEST=marker), cwd=tmp, stdout=sink,
                             stderr=subprocess.STDOUT, text=True, start_new_session=True)
    deadline = time.monotonic() + UP_WITHIN_S
    while p.poll() is None and not _up(log.read_text()) and time.monotonic() < deadline:
        time.sleep(0.1)
    up = _up(log.read_text())
    os.killpg(p.pid, signal.SIGINT)  # what Ctrl-C does
    try:
        code = p.wait(timeout=60)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        code = p.wait()
    text = log.read_text()
    left = marked_processes("HP_LAUNCH_TEST", marker)
    # each node's output also in its own file, <log-dir>/<namespace>_<name>.log
    started = re.findall(r"\[hp-launch\] started (\S+) \(pid", text)
    files = {n: tmp / f"{name}.nodes" / f"{n.strip('/').replace('/', '_')}.log" for n in started}
    unlogged = [n for n, f in files.items() if not (f.is_file() and f.read_text().strip())]
    if not up or code != 0 or "all nodes stopped cleanly" not in text or left or unlogged:
        return (time.monotonic() - began,
                f"{name}: up {up}, exit {code}, left {left}, no log file: {unlogged}\n{text[-3000:]}")
    return time.monotonic() - began, None


@pytest.mark.slow(seconds=45)
@pytest.mark.timeout(240)
def test_every_shipped_launch_file_starts_every_node_and_stops_cleanly_on_ctrl_c(ros: Any, tmp_path: Path) -> None:
    from hp_bringup.domain import TEST_DOMAINS, DomainLease

    assert sorted(n for lane in LANES for n in lane) == sorted(p.name for p in LAUNCH_DIR.glob("*.launch.yaml"))
    results: dict[str, tuple[float, str | None]] = {}
    with DomainLease(TEST_DOMAINS, "test_launch_files second lane") as second:
        envs = (ros.env, dict(ros.env, ROS_DOMAIN_ID=str(second.domain_id)))

        def lane(files: tuple[str, ...], env: dict[str, str]) -> None:
            for name in files:
                results[name] = _run(name, env, tmp_path)

        threads = [threading.Thread(target=lane, args=(files, env)) for files, env in zip(LANES, envs)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    print("\n" + "\n".join(f"{t:5.1f} s  {n}" for n, (t, _) in sorted(results.items())))
    failures = [why for _, why in results.values() if why]
    assert len(results) == 7 and not failures, "\n\n".join(failures)
