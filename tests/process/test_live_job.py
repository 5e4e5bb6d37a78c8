"""``hp-twin live``: the live twin with the recorder and the bridge, the URL printed, a clean stop."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import time
from pathlib import Path
from typing import Any

import pytest
from foxglove_support import watch_bridge
from nodes_support import REPO, WAIT_S

from hp_bag.reader import BagReader

pytestmark = [pytest.mark.ros, pytest.mark.timeout(300)]


def _wait_in_log(proc: subprocess.Popen, log: Path, texts: tuple[str, ...], deadline: float) -> None:
    """Poll the launch's log until it holds every text; fail if hp-twin live exits or time runs out."""
    while not all(t in log.read_text() for t in texts):
        assert proc.poll() is None and time.monotonic() < deadline, log.read_text()
        time.sleep(0.2)


def test_hp_twin_live_prints_the_url_streams_to_foxglove_and_records(tmp_path: Path, ros_env: dict[str, Any]) -> None:
    ports = []
    for _ in range(3):
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            ports.append(s.getsockname()[1])
    port, page_port = ports[0], ports[1]
    out = tmp_path / "live"
    log = open(tmp_path / "live.log", "w+")  # noqa: SIM115
    proc = subprocess.Popen([str(REPO / "ros2_ws" / "hp-twin"), "live", "--port", str(port), "--page-port", str(page_port),
                             "--out", str(out)],
                            env=ros_env, stdout=log, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        url = f"ws://127.0.0.1:{port}"
        deadline = time.monotonic() + WAIT_S
        _wait_in_log(proc, Path(log.name), (url,), deadline)
        # the bridge may still be starting when the URL is printed: retry the connection a few times
        for attempt in range(30):
            try:
                report = watch_bridge(url, "--require", "/twin/ride_state", "/twin/road", "--topics", "^/twin/(ride_state|road)$",
                                      "--min-messages", "100", "--timeout-s", "60")
                break
            except pytest.fail.Exception:
                if attempt == 29:
                    raise
                time.sleep(1.0)
        assert not report["timed_out"]
        assert report["topics"]["/twin/ride_state"]["decoded_ok"] >= 100
        # The recorder finds topics as they appear, like the bridge, and may take a moment
        # longer (seen under load: 1.8 s after the stream began): stop only once it has
        # subscribed to both topics and another 2 s of ride states went out.
        _wait_in_log(proc, Path(log.name), ("recording /twin/ride_state ", "recording /twin/road "), deadline + 60)
        more = watch_bridge(url, "--require", "/twin/ride_state", "--topics", "^/twin/ride_state$",
                            "--min-messages", "2000", "--timeout-s", "60")
        assert not more["timed_out"]
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)
        code = proc.wait(timeout=60)
    text = Path(log.name).read_text()
    assert code == 0, text
    assert "layouts to import:" in text and "live_twin.json" in text
    assert f"strut-health page: open http://127.0.0.1:{page_port}/" in text and "strut-health page on" in text
    with BagReader(out / "bag") as reader:  # the bag was finished by the stop, and holds the live run
        assert reader.topics["/twin/ride_state"].message_count >= 100, text
        assert reader.topics["/twin/road"].message_count >= 100
