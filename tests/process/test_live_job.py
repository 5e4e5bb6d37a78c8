"""``hp-twin live`` as a user starts it (the shipped ``live_view`` description), then Ctrl-C.

While it runs: a Foxglove client (Foxglove's own SDK client, tests/js/ws_client.mjs) gets the
ride states and the road; the strut-health page in headless Chromium shows the monitor's
verdicts, number for number those of one StrutHealth message of the bag. After the stop: exit 0,
and the bag's account says for every topic that what the nodes published is what the recorder
received and the bag holds (the virtual truck's telemetry included), and the strut monitor's
last estimates are OK, fresh and of young data."""

from __future__ import annotations

import html
import json
import math
import os
import re
import shutil
import signal
import socket
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Any

import pytest
from foxglove_support import JS_DIR, watch_bridge
from nodes_support import REPO

from hp_bag.accounting import read_summary
from hp_bag.reader import BagReader

pytestmark = [pytest.mark.ros, pytest.mark.timeout(240)]

CORNERS = ("FL", "FR", "RL", "RR")
#: Bound of the waits for hp-twin live's own start-up lines [s of wall time].
START_S = 90.0


def _free_ports(n: int) -> list[int]:
    ports = []
    for _ in range(n):
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            ports.append(s.getsockname()[1])
    return ports


def _wait_in_log(proc: subprocess.Popen, log: Path, texts: tuple[str, ...], bound_s: float) -> None:
    """Poll the launch's log until it holds every text; fail if hp-twin live exits or the bound passes."""
    deadline = time.monotonic() + bound_s
    while not all(t in log.read_text() for t in texts):
        assert proc.poll() is None, log.read_text()[-3000:]
        assert time.monotonic() < deadline, f"not in {bound_s:g} s: {texts}\n" + log.read_text()[-3000:]
        time.sleep(0.2)


def _open_page(url: str, until: str, shot: Path) -> dict[str, Any]:
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        pytest.skip("headless Chromium is not installed (Debian package 'chromium': ros2_ws/bootstrap.sh installs it)")
    scratch = Path(tempfile.mkdtemp(prefix="hp-page-"))
    try:
        proc = subprocess.run(["node", str(JS_DIR / "browser.mjs"), browser, url, "--until", until, "--screenshot",
                               str(shot), "--timeout-s", "60"], cwd=JS_DIR, capture_output=True, text=True, timeout=150,
                              env=dict(os.environ, TMPDIR=str(scratch)))
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    assert proc.returncode in (0, 1) and proc.stdout, proc.stderr
    return dict(json.loads(proc.stdout))


@pytest.mark.slow(seconds=25)
def test_hp_twin_live_records_every_topic_whole_and_its_page_shows_the_monitor(tmp_path: Path,
                                                                              ros_env: dict[str, Any]) -> None:
    from rclpy.serialization import deserialize_message

    from hp_msgs.msg import StrutHealth

    port, page_port, _ = _free_ports(3)
    out = tmp_path / "live"
    log_path = tmp_path / "live.log"
    with open(log_path, "w") as log:
        proc = subprocess.Popen([str(REPO / "ros2_ws" / "hp-twin"), "live", "--port", str(port), "--page-port",
                                 str(page_port), "--out", str(out)],
                                env=ros_env, stdout=log, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        url = f"ws://127.0.0.1:{port}"
        _wait_in_log(proc, log_path, (url, "strut-health page on"), START_S)
        report = watch_bridge(url, "--require", "/twin/ride_state", "/twin/road", "--topics",
                              "^/twin/(ride_state|road)$", "--min-messages", "100", "--timeout-s", "60")
        assert not report["timed_out"] and report["topics"]["/twin/ride_state"]["decoded_ok"] >= 100
        # the page, once the monitor's verdicts on it are fresh estimates
        shot = tmp_path / "hp_twin_live_page.png"
        until = ("document.getElementById('monitor-status').textContent === 'live' && "
                 "['FL','FR','RL','RR'].every(c => (document.getElementById('corner-' + c).dataset.verdict || '')"
                 ".startsWith('OK'))")
        page = _open_page(f"http://127.0.0.1:{page_port}/", until, shot)
        assert page["ok"], f"the page showed no fresh verdicts; screenshot {shot}"
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C does
        code = proc.wait(timeout=60)
    text = log_path.read_text()
    assert code == 0, text[-4000:]
    assert "all nodes stopped cleanly" in text, text[-4000:]

    with BagReader(out / "bag") as reader:
        account = read_summary(reader.custom_data)
        counts = {t: info.message_count for t, info in reader.topics.items()}
        health = [deserialize_message(m.data, StrutHealth) for m in reader.messages(topics=["/twin/strut_health"])]
    # every topic: published = received = in the bag, the truck's telemetry included
    telemetry = [f"/twin/truck/suspension/{c}/pressure" for c in ("fl", "fr", "rl", "rr")]
    telemetry += ["/twin/truck/suspension/joint_states", "/twin/truck/imu"]
    for topic in [*telemetry, "/twin/ride_state", "/twin/road", "/twin/imu", "/twin/strut_health", "/diagnostics"]:
        assert topic in account, (topic, sorted(account))
    for topic, a in account.items():
        assert a.published is not None, f"{topic}: no publisher count"
        assert a.lost == 0 and a.gaps == 0, (topic, a)
        assert a.recorded == counts[topic] == a.published - a.before_subscription, (topic, a, counts[topic])
    assert all(account[t].recorded >= 500 for t in telemetry), {t: account[t].recorded for t in telemetry}
    assert "nothing lost" in text

    # the monitor's last estimates: live, OK, from data a fraction of a second old
    fresh = [m for m in health if m.fresh]
    assert fresh, "no fresh StrutHealth in the bag"
    last = health[-1]
    assert last.fresh and list(last.level) == [0] * 4 and list(last.verdict) == ["OK"] * 4, last
    assert max(last.corner_data_age_s) < 2.0 and last.data_age_s < 2.0
    assert all(abs(pv / nom - 1.0) < 0.05 for pv, nom in zip(last.charge_pv_j, last.charge_pv_nominal_j))

    # the page showed one of those messages, number for number, in words a maintainer reads
    dom = html.unescape(page["dom"])
    shown = {}
    for name in CORNERS:
        tag = re.search(rf'<div class="corner" id="corner-{name}"([^>]*)>(.*?)</table>', dom, re.S)
        assert tag, name
        shown[name] = (dict(re.findall(r'data-([a-z0-9-]+)="([^"]*)"', tag.group(1))), tag.group(2))
    pv = [float(shown[n][0]["monitor-charge-pv-j"]) for n in CORNERS]
    match = [m for m in health if list(m.charge_pv_j) == pv]
    assert match, f"no StrutHealth message of the bag had p_a V_a {pv}"
    msg = match[-1]
    assert [shown[n][0]["verdict"] for n in CORNERS] == list(msg.verdict)
    for i, name in enumerate(CORNERS):
        body = shown[name][1]
        assert f"{msg.static_pressure_pa[i] / 1e6:.2f} MPa ({msg.static_pressure_pa[i] / 1e5:.1f} bar)" in body
        assert f"(nominal {msg.charge_pv_nominal_j[i] / 1000:.2f} kJ," in body
        assert f"{msg.orifice_diameter_m[i] * 1000:.2f}" in body and "mm" in body
        assert not math.isnan(msg.orifice_diameter_m[i])
    assert 'id="monitor-status">live<' in dom
