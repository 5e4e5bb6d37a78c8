"""The strut-health page in headless Chromium (Debian package ``chromium``) against a running
twin: the four corners with the numbers of the ROS topic, "no monitor" while there is none,
the road's roughness class; the screenshot is kept as a test artefact
(``ros2_ws/log/test-artifacts/strut_health_page.png``)."""

from __future__ import annotations

import html
import json
import os
import re
import shutil
import socket
import subprocess
import tempfile
from pathlib import Path
from typing import Any

import pytest
from foxglove_support import JS_DIR
from nodes_support import REPO, WAIT_S, Processes, all_alive

pytestmark = [pytest.mark.ros, pytest.mark.timeout(300)]

ARTEFACTS = REPO / "ros2_ws" / "log" / "test-artifacts"
CORNERS = ("FL", "FR", "RL", "RR")


def chromium() -> str:
    path = shutil.which("chromium") or shutil.which("chromium-browser")
    if path is None:
        pytest.skip("headless Chromium is not installed (Debian package 'chromium': ros2_ws/bootstrap.sh installs it "
                    "with apt-get when run as root with apt; else apt-get install chromium)")
    return path


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def open_page(ros: Any, browser: str, http_port: int, until: str, shot: Path, what: str) -> dict[str, Any]:
    """Open the page in headless Chromium until the JavaScript condition ``until`` holds (at most
    90 s), spinning ``ros`` meanwhile; the browser script's report (ok, dom), the screenshot in ``shot``.
    The browser's temporary files go to a directory of its own, empty again once it exited
    (short, in /tmp: Chromium's socket path there must fit a Unix socket address)."""
    scratch = Path(tempfile.mkdtemp(prefix="hp-page-"))
    proc = subprocess.Popen(["node", str(JS_DIR / "browser.mjs"), browser, f"http://127.0.0.1:{http_port}/", "--until", until,
                             "--screenshot", str(shot), "--timeout-s", "90"], cwd=JS_DIR, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=dict(os.environ, TMPDIR=str(scratch)))
    ros.spin_until(lambda: proc.poll() is not None, 150.0, what)
    out, err = proc.communicate()
    assert proc.returncode in (0, 1) and out, err
    left = sorted(p.name for p in scratch.iterdir())
    shutil.rmtree(scratch)
    assert left == [], f"the browser left temporary files behind: {left}"
    return dict(json.loads(out))


def keep_screenshot(shot: Path) -> None:
    """The screenshot as a test artefact (ARTEFACTS), whatever the test's outcome."""
    ARTEFACTS.mkdir(parents=True, exist_ok=True)
    if shot.exists():
        shutil.copy(shot, ARTEFACTS / shot.name)


def test_the_page_shows_the_corners_of_the_ride_state_topic(ros: Any, ros_domain_id: int, tmp_path: Path) -> None:
    browser = chromium()
    from hp_msgs.msg import RideState, RoadExcitation
    from hp_ros.qos import stream_qos

    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    procs = Processes(env)
    http_port = free_port()
    try:
        sim = procs.start("hp_ros", "simulator", "-r", "__ns:=/twin", "-p", "duration_s:=2.0", "-p", "warmup_s:=0.5")
        # one 6 s stream (120 m of road): when it has ended, the page keeps showing the last ride state, which this
        # test has too
        road = procs.start("hp_ros", "road", "-r", "__ns:=/twin", "-p", "duration_s:=6.0", "-p", "wait_for_subscribers:=3")
        page = procs.start("hp_live", "strut_health_page", "-r", "__ns:=/twin", "-p", f"http_port:={http_port}",
                           "-p", "ws_port:=0")
        node = ros.node("page_test")
        states: dict[int, Any] = {}
        ride = node.create_subscription(RideState, "/twin/ride_state",
                                        lambda m: states.__setitem__(m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec, m),
                                        stream_qos())
        alive = all_alive(sim, road, page)
        # the road starts once the simulator, the page and this test subscribe to it; this test subscribes to the road
        # only once its ride-state subscription has matched the simulator's publisher, so no ride state is missed
        ros.spin_until(lambda: alive() and ride.get_publisher_count() >= 1, WAIT_S, "the simulator's ride_state publisher")
        node.create_subscription(RoadExcitation, "/twin/road", lambda _: None, stream_qos())
        ros.spin_until(lambda: alive() and len(states) >= 6000, 2 * WAIT_S, "the stream's ride states")
        ros.spin_until(lambda: "strut-health page on" in page.output, WAIT_S, "the page node")
        shot = tmp_path / "strut_health_page.png"
        # the data in the DOM: snapshots arriving, the four corners filled, the roughness estimated (100 m of road needed)
        until = ("Number(document.body.dataset.snapshots || 0) >= 10 && document.getElementById('corner-RR').dataset.deflectionM"
                 " !== undefined && document.getElementById('road-class').textContent.startsWith('class')")
        last_ns = max(states)
        # (spinning meanwhile: the ride state the page shows is received here too)
        result = open_page(ros, browser, http_port, until, shot, "headless Chromium to show live data")
        match = re.search(r'id="stamp" data-stamp-ns="(\d+)"', result["dom"])
        stamp_ns = int(match.group(1)) if match else -1
    finally:
        procs.close()
    keep_screenshot(shot)
    assert result["ok"], f"the page showed no live data within 90 s; screenshot: {ARTEFACTS / shot.name}"
    dom = result["dom"]
    assert stamp_ns == last_ns == max(states), "the page does not show the stream's last ride state"
    shown = states[stamp_ns]
    for i, name in enumerate(CORNERS):
        tag = re.search(rf'<div class="corner" id="corner-{name}"([^>]*)>(.*?)</table>', dom, re.S)
        assert tag, name
        attrs = dict(re.findall(r'data-([a-z-]+)="([^"]*)"', tag.group(1)))
        assert attrs["verdict"] == "no monitor"
        assert float(attrs["deflection-m"]) == shown.deflection_m[i]  # the very number of the topic
        assert float(attrs["gas-pressure-pa"]) == shown.gas_pressure_pa[i]
        assert float(attrs["wheel-dynamic-load-n"]) == shown.wheel_dynamic_load_n[i]
        text = html.unescape(tag.group(2))
        assert f"{shown.deflection_m[i] * 1000:.2f} mm" in text and f"{shown.gas_pressure_pa[i] / 1e6:.3f} MPa" in text
    assert re.search(r'id="road-class">class C \(G_q\(n0\) [0-9.]+e-4 m³\)', html.unescape(dom))  # the class C road
    assert 'id="monitor-status">no monitor<' in dom and 'id="connection" class="badge on">live<' in dom
    assert (ARTEFACTS / shot.name).stat().st_size > 10_000  # a real picture was kept


def test_the_page_shows_the_monitors_verdicts(ros: Any, ros_domain_id: int, tmp_path: Path) -> None:
    """A virtual truck whose RL strut has lost 40 % of its charge, the strut monitor on its
    telemetry and the page in its namespace: RL shows the monitor's ERROR, the other corners
    OK, with the very numbers of one StrutHealth message; payload and road class come from
    the monitor."""
    browser = chromium()
    from hp_msgs.msg import StrutHealth
    from hp_ros.qos import latched_qos

    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    procs = Processes(env)
    http_port = free_port()
    ns = "/truck_01"
    try:
        truck = procs.start("hp_ros", "virtual_truck", "-r", f"__ns:={ns}", "-p", "duration_s:=120.0", "-p", "rate_hz:=250.0",
                            "-p", "fault_corner:=rl", "-p", "fault_rate_per_s:=1.0", "-p", "fault_floor:=0.6")
        monitor = procs.start("hp_ros", "strut_monitor", "-r", f"__ns:={ns}", "-p", "speed_m_s:=20.0",
                              "-p", "roughness_period_s:=3.0", "-p", "roughness_window_s:=8.0")
        page = procs.start("hp_live", "strut_health_page", "-r", f"__ns:={ns}", "-p", f"http_port:={http_port}",
                           "-p", "ws_port:=0")
        node = ros.node("page_monitor_test")
        seen: list[Any] = []
        node.create_subscription(StrutHealth, f"{ns}/strut_health", seen.append, latched_qos(10))
        alive = all_alive(truck, monitor, page)
        ros.spin_until(lambda: alive() and any(m.fresh and m.level[2] == 2 and m.road_class for m in seen), 2 * WAIT_S,
                       "the monitor's ERROR on RL and a road estimate")
        shot = tmp_path / "strut_health_page_monitor.png"
        until = ("document.getElementById('corner-RL').dataset.verdict.startsWith('ERROR') && "
                 "document.getElementById('road-class').textContent.startsWith('class')")
        result = open_page(ros, browser, http_port, until, shot, "headless Chromium to show the monitor")
    finally:
        procs.close()
    keep_screenshot(shot)
    assert result["ok"], f"the page did not show the monitor's verdicts within 90 s; screenshot: {ARTEFACTS / shot.name}"
    dom = html.unescape(result["dom"])
    shown = {}
    for name in CORNERS:
        tag = re.search(rf'<div class="corner" id="corner-{name}"([^>]*)>', dom, re.S)
        assert tag, name
        shown[name] = dict(re.findall(r'data-([a-z0-9-]+)="([^"]*)"', tag.group(1)))
    # the page shows one message of the topic, number for number
    pv = [float(shown[n]["monitor-charge-pv-j"]) for n in CORNERS]
    match = [m for m in seen if list(m.charge_pv_j) == pv]
    assert match, f"no StrutHealth message had p_a V_a {pv}"
    msg = match[-1]
    assert [shown[n]["verdict"] for n in CORNERS] == list(msg.verdict)
    assert msg.verdict[2].startswith("ERROR: low gas charge") and list(msg.verdict[:2]) + [msg.verdict[3]] == ["OK"] * 3
    assert [float(shown[n]["monitor-orifice-diameter-m"]) for n in CORNERS] == list(msg.orifice_diameter_m)
    assert re.search(r'id="payload">-?[0-9.]+ ± [0-9.]+ t<', dom), "the monitor's payload"
    assert re.search(r'id="road-class">class [A-H] \(G_q\(n0\) [0-9.]+e-[0-9] m³\)', dom)
    assert 'id="monitor-status">live<' in dom
